//! The Rust crates issue 15 names, on the files `bench/sklearn_trees.py` writes: smartcore 0.7's
//! `ExtraTreesRegressor` (fit, then FQI's max_a Q prediction) and kiddo 5's k-d tree (build on
//! the batch's states, 5 nearest neighbours of every next state), so that mimic's own trees and
//! k-d tree are measured against the crates they were written instead of.
//!
//! ```text
//! cargo run --release --manifest-path bench/rust-peers/Cargo.toml -- DIR [--repeats 2] [--trees 50]
//! ```
//!
//! Prints one JSON line: median wall seconds and mean CPU seconds (all threads) of each step,
//! smartcore's mean max_a Q (compare with mimic's and scikit-learn's), threads (smartcore and
//! kiddo here run on one).

use std::path::Path;
use std::time::Instant;

use kiddo::{KdTree, SquaredEuclidean};
use smartcore::ensemble::extra_trees_regressor::{ExtraTreesRegressor, ExtraTreesRegressorParameters};
use smartcore::linalg::basic::matrix::DenseMatrix;

/// NumPy 1.0 little-endian f32 C-order files (as mimic's `trees_bench --write` and numpy.save
/// write them).
fn read_npy(path: &Path) -> (Vec<usize>, Vec<f32>) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(bytes.len() >= 10 && &bytes[..6] == b"\x93NUMPY" && bytes[6] == 1, "{}: not .npy 1.0", path.display());
    let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let header = std::str::from_utf8(&bytes[10..10 + hlen]).expect("header");
    assert!(header.contains("'<f4'") && header.contains("'fortran_order': False"), "{}: <f4, C order", path.display());
    let start = header.find("'shape': (").expect("shape") + 10;
    let end = start + header[start..].find(')').expect("shape");
    let shape = header[start..end].split(',').map(str::trim).filter(|s| !s.is_empty()).map(|s| s.parse().unwrap()).collect();
    let data = bytes[10 + hlen..].chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    (shape, data)
}

fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else { return 0.0 };
    let Some(rest) = stat.rfind(')').map(|i| &stat[i + 2..]) else { return 0.0 };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Runs `f` `repeats` times: (median wall seconds, mean CPU seconds, last result).
fn timed<T>(repeats: usize, mut f: impl FnMut() -> T) -> (f64, f64, T) {
    let c0 = cpu_seconds();
    let mut walls = Vec::new();
    let mut last = None;
    for _ in 0..repeats {
        let t = Instant::now();
        last = Some(f());
        walls.push(t.elapsed().as_secs_f64());
    }
    (median(walls), (cpu_seconds() - c0) / repeats as f64, last.expect("repeats ≥ 1"))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let dir = Path::new(args.get(1).expect("usage: rust-peers DIR [--repeats R] [--trees M]"));
    let opt = |name: &str, default: usize| {
        args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).map_or(default, |v| v.parse().expect(name))
    };
    let (repeats, trees) = (opt("--repeats", 2).max(1), opt("--trees", 50));
    let (xs, x) = read_npy(&dir.join("x.npy"));
    let (_, y) = read_npy(&dir.join("y.npy"));
    let (ns, next) = read_npy(&dir.join("next.npy"));
    let (rows, d) = (xs[0], xs[1]);
    assert_eq!((d, ns[0], y.len()), (3, 2 * rows, rows), "x, y, next shapes disagree");

    // smartcore: the paper's settings, as for scikit-learn and mimic (M trees, K = m = 3 = all
    // inputs, n_min = 2, fully grown). Its trees take f32 inputs and f64 targets.
    let xm = DenseMatrix::new(rows, d, x.clone(), false).expect("x");
    let yv: Vec<f64> = y.iter().map(|&v| v as f64).collect();
    let params = ExtraTreesRegressorParameters::default()
        .with_n_trees(trees)
        .with_m(d)
        .with_min_samples_split(2)
        .with_min_samples_leaf(1)
        .with_seed(0);
    let (fit_s, fit_cpu, model) = timed(repeats, || ExtraTreesRegressor::fit(&xm, &yv, params.clone()).expect("fit"));
    let nm = DenseMatrix::new(2 * rows, d, next.clone(), false).expect("next");
    let (pred_s, pred_cpu, q): (f64, f64, Vec<f64>) = timed(repeats, || model.predict(&nm).expect("predict"));
    // next.npy holds each s' once per action, interleaved: (s'_0, 0), (s'_0, 1), (s'_1, 0), …
    let mean_max_q = q.chunks_exact(2).map(|p| p[0].max(p[1])).sum::<f64>() / rows as f64;

    // kiddo: a k-d tree per action over the batch's states (p, s), then the 5 nearest of every
    // next state in each action's tree (what k-NN FQI does per iteration, before averaging).
    let mut pts: [Vec<[f32; 2]>; 2] = [Vec::new(), Vec::new()];
    for r in x.chunks_exact(3) {
        pts[r[2] as usize].push([r[0], r[1]]);
    }
    let (build_s, build_cpu, kd) = timed(repeats, || {
        pts.clone().map(|p| {
            let mut t: KdTree<f32, 2> = KdTree::with_capacity(p.len());
            for (i, q) in p.iter().enumerate() {
                t.add(q, i as u64);
            }
            t
        })
    });
    let k = 5;
    let (query_s, query_cpu, found) = timed(repeats, || {
        let mut n = 0usize;
        for t in &kd {
            for s in next.chunks_exact(6) {
                n += t.nearest_n::<SquaredEuclidean>(&[s[0], s[1]], k).len();
            }
        }
        n
    });
    println!(
        "{{\"smartcore_fit_s\": {fit_s}, \"smartcore_fit_cpu_s\": {fit_cpu}, \"smartcore_predict_s\": {pred_s}, \
         \"smartcore_predict_cpu_s\": {pred_cpu}, \"smartcore_mean_max_q\": {mean_max_q}, \"kiddo_build_s\": {build_s}, \
         \"kiddo_build_cpu_s\": {build_cpu}, \"kiddo_query_s\": {query_s}, \"kiddo_query_cpu_s\": {query_cpu}, \
         \"kiddo_neighbours\": {found}, \"rows\": {rows}, \"trees\": {trees}, \"threads\": 1}}"
    );
}
