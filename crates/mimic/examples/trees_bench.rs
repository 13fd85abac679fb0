//! mimic's side of `bench/sklearn_trees.py` (issue 15): extra-trees fit and FQI's max_a Q
//! prediction on a car-on-the-hill batch, timed on data files that scikit-learn reads too.
//!
//! ```text
//! cargo run --release -p mimic --example trees_bench -- --write DIR [--rows 50000] [--iterations 10] [--seed 0]
//! RAYON_NUM_THREADS=1 cargo run --release -p mimic --example trees_bench -- --time DIR [--repeats 3] [--trees 50]
//! ```
//!
//! `--write` draws `rows` one-step transitions of `CarOnHill-v0` as Ernst et al. (2005) do
//! (uniform states, uniform actions: `experiments::car_on_hill::random_batch`), runs
//! `iterations` FQI iterations with 10-tree extra-trees to get realistic Bellman targets
//! `y = r + γ max_a Q̂(s', a)` (γ = 0.95; no bootstrap on terminal `s'`), and writes `x.npy`
//! (`rows × 3` f32: position, speed, action index: trees take the action as an input, as mimic's
//! FQI does), `y.npy` (`rows` f32) and `next.npy` (`2·rows × 3` f32: each `s'` once per action).
//!
//! `--time` reads those files, fits extra-trees with Ernst et al. (2005)'s FQI settings
//! (`ForestConfig::extra_trees`: M = `trees`, K = 3 = all inputs, n_min = 2, no bootstrap) and
//! predicts `max_a Q(s', a)` over the batch (one FQI iteration's prediction), `repeats` times each,
//! and prints one JSON line: median wall seconds of each, mean CPU seconds of each (all threads),
//! node count, mean of max_a Q, threads.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use mimic::value::knn::KdTree;
use mimic::value::regressor::BatchRegressor;
use mimic::value::trees::{Forest, ForestConfig};
use mimic::envs::car_on_hill::GAMMA;
use mimic::experiments::car_on_hill::random_batch;

fn write_npy(path: &Path, shape: &[usize], data: &[f32]) -> std::io::Result<()> {
    assert_eq!(shape.iter().product::<usize>(), data.len());
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_s = if dims.len() == 1 { format!("({},)", dims[0]) } else { format!("({})", dims.join(", ")) };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape_s}, }}");
    // NumPy format 1.0: magic (6) + version (2) + header length (2) + header, padded with spaces
    // to a multiple of 64 and ending in a newline.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let tmp = path.with_extension("npy.tmp");
    let mut f = std::fs::File::create(&tmp)?;
    f.write_all(b"\x93NUMPY\x01\x00")?;
    f.write_all(&(header.len() as u16).to_le_bytes())?;
    f.write_all(header.as_bytes())?;
    let mut bytes = Vec::with_capacity(data.len() * 4);
    for v in data {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    f.write_all(&bytes)?;
    drop(f);
    std::fs::rename(tmp, path)
}

/// Reads the NumPy 1.0 little-endian f32 C-order files that `write_npy` (or `numpy.save`) writes.
fn read_npy(path: &Path) -> Result<(Vec<usize>, Vec<f32>), String> {
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let bad = |why: &str| format!("{}: not a NumPy f32 file ({why})", path.display());
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" || bytes[6] != 1 {
        return Err(bad("magic or version"));
    }
    let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let header = std::str::from_utf8(bytes.get(10..10 + hlen).ok_or_else(|| bad("header"))?)
        .map_err(|_| bad("header"))?;
    if !header.contains("'<f4'") || !header.contains("'fortran_order': False") {
        return Err(bad("dtype must be <f4, C order"));
    }
    let start = header.find("'shape': (").ok_or_else(|| bad("shape"))? + 10;
    let end = start + header[start..].find(')').ok_or_else(|| bad("shape"))?;
    let shape: Vec<usize> = header[start..end]
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().map_err(|_| bad("shape")))
        .collect::<Result<_, _>>()?;
    let body = &bytes[10 + hlen..];
    if body.len() != shape.iter().product::<usize>() * 4 {
        return Err(bad("length"));
    }
    Ok((shape, body.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()))
}

/// `max_a Q(s', a)` for rows laid out as `next.npy` is (each `s'` once per action, 2 actions).
fn max_q(forest: &Forest, next: &[f32], q: &mut Vec<f32>, out: &mut Vec<f32>) {
    let rows = next.len() / 3;
    q.resize(rows, 0.0);
    forest.predict_rows(next, rows, q).expect("shapes checked");
    out.clear();
    out.extend(q.chunks_exact(2).map(|p| p[0].max(p[1])));
}

fn write(dir: &Path, rows: usize, iterations: usize, seed: u64) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let b = random_batch(rows, &mut mimic::rng::split(seed, "trees bench batch"));
    let mut x = Vec::with_capacity(rows * 3);
    let mut next = Vec::with_capacity(rows * 6);
    for i in 0..rows {
        x.extend([b.obs[2 * i], b.obs[2 * i + 1], b.actions[i] as f32]);
        for a in 0..2 {
            next.extend([b.next_obs[2 * i], b.next_obs[2 * i + 1], a as f32]);
        }
    }
    let mut y = b.rewards.clone();
    let mut rng = mimic::rng::split(seed, "trees bench targets");
    let cfg = ForestConfig { n_trees: 10, ..ForestConfig::extra_trees() };
    let (mut q, mut m) = (Vec::new(), Vec::new());
    for _ in 1..iterations {
        let mut f = Forest::new(cfg.clone());
        f.fit_rows(&x, rows, &y, &mut rng).map_err(|e| e.to_string())?;
        max_q(&f, &next, &mut q, &mut m);
        for i in 0..rows {
            let boot = if b.terminated[i] { 0.0 } else { GAMMA as f32 * m[i] };
            y[i] = b.rewards[i] + boot;
        }
    }
    let io = |e: std::io::Error| e.to_string();
    write_npy(&dir.join("x.npy"), &[rows, 3], &x).map_err(io)?;
    write_npy(&dir.join("y.npy"), &[rows], &y).map_err(io)?;
    write_npy(&dir.join("next.npy"), &[2 * rows, 3], &next).map_err(io)?;
    println!("wrote {} ({rows} rows, targets of FQI iteration {iterations})", dir.display());
    Ok(())
}

/// CPU seconds of this process so far (user + system, all threads), from `/proc/self/stat` in
/// Linux's USER_HZ = 100 ticks; 0 where it cannot be read. On a shared machine CPU time is what
/// other processes' load does not stretch.
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else { return 0.0 };
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let Some(rest) = stat.rfind(')').map(|i| &stat[i + 2..]) else { return 0.0 };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time(dir: &Path, repeats: usize, trees: usize, seed: u64) -> Result<(), String> {
    let (xs, x) = read_npy(&dir.join("x.npy"))?;
    let (_, y) = read_npy(&dir.join("y.npy"))?;
    let (ns, next) = read_npy(&dir.join("next.npy"))?;
    if xs.len() != 2 || xs[1] != 3 || y.len() != xs[0] || ns != [2 * xs[0], 3] {
        return Err(format!("{}: x, y, next shapes disagree", dir.display()));
    }
    let rows = xs[0];
    let cfg = ForestConfig { n_trees: trees, ..ForestConfig::extra_trees() };
    let mut rng = mimic::rng::split(seed, "trees bench fit");
    let (mut fits, mut preds) = (Vec::new(), Vec::new());
    let (mut q, mut m) = (Vec::new(), Vec::new());
    let mut last = None;
    let c0 = cpu_seconds();
    for _ in 0..repeats.max(1) {
        let mut f = Forest::new(cfg.clone());
        let t = Instant::now();
        f.fit_rows(&x, rows, &y, &mut rng).map_err(|e| e.to_string())?;
        fits.push(t.elapsed().as_secs_f64());
        last = Some(f);
    }
    let fit_cpu = (cpu_seconds() - c0) / repeats.max(1) as f64;
    let forest = last.expect("at least one fit");
    // Prediction is short: 5 times as many repeats, so the CPU clock's 10 ms ticks average out.
    let c1 = cpu_seconds();
    for _ in 0..5 * repeats.max(1) {
        let t = Instant::now();
        max_q(&forest, &next, &mut q, &mut m);
        preds.push(t.elapsed().as_secs_f64());
    }
    let predict_cpu = (cpu_seconds() - c1) / (5 * repeats.max(1)) as f64;
    let mean_max_q = m.iter().map(|&v| v as f64).sum::<f64>() / m.len() as f64;

    // The k-d tree of k-NN FQI, as bench/rust-peers times kiddo's: one tree per action over the
    // batch's states (p, s), then the 5 nearest of every next state in each action's tree.
    let mut pts = [Vec::new(), Vec::new()];
    for r in x.chunks_exact(3) {
        pts[r[2] as usize].extend([r[0], r[1]]);
    }
    let (mut builds, mut queries) = (Vec::new(), Vec::new());
    let c2 = cpu_seconds();
    let mut kd = Vec::new();
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        kd = pts.iter().map(|p| KdTree::build(p, p.len() / 2, 2)).collect();
        builds.push(t.elapsed().as_secs_f64());
    }
    let build_cpu = (cpu_seconds() - c2) / repeats.max(1) as f64;
    let c3 = cpu_seconds();
    let mut best = [(0.0f32, 0u32); 5];
    let mut found = 0usize;
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        found = 0;
        for tree in &kd {
            for s in next.chunks_exact(6) {
                tree.nearest(&s[..2], &mut best);
                found += best.iter().filter(|b| b.1 != u32::MAX).count();
            }
        }
        queries.push(t.elapsed().as_secs_f64());
    }
    let query_cpu = (cpu_seconds() - c3) / repeats.max(1) as f64;
    println!(
        "{{\"fit_s\": {}, \"predict_s\": {}, \"fit_cpu_s\": {fit_cpu}, \"predict_cpu_s\": {predict_cpu}, \"nodes\": {}, \"mean_max_q\": {}, \"threads\": {}, \"rows\": {rows}, \"trees\": {trees}, \"kd_build_s\": {}, \"kd_build_cpu_s\": {build_cpu}, \"kd_query_s\": {}, \"kd_query_cpu_s\": {query_cpu}, \"kd_neighbours\": {found}}}",
        median(fits),
        median(preds),
        forest.n_nodes(),
        mean_max_q,
        rayon::current_num_threads(),
        median(builds),
        median(queries)
    );
    Ok(())
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |k: &str| args.iter().position(|a| a == k).and_then(|i| args.get(i + 1)).cloned();
    let num = |k: &str, d: usize| -> usize {
        get(k).map(|v| v.parse().unwrap_or_else(|_| fail(&format!("{k}: not a number: {v}")))).unwrap_or(d)
    };
    let seed = num("--seed", 0) as u64;
    let r = if let Some(dir) = get("--write") {
        write(&PathBuf::from(dir), num("--rows", 50_000), num("--iterations", 10).max(1), seed)
    } else if let Some(dir) = get("--time") {
        time(&PathBuf::from(dir), num("--repeats", 3), num("--trees", 50), seed)
    } else {
        Err("usage: trees_bench --write DIR [--rows N] [--iterations N] [--seed S] | --time DIR [--repeats R] [--trees M]".into())
    };
    if let Err(e) = r {
        fail(&e);
    }
}

fn fail(msg: &str) -> ! {
    eprintln!("trees_bench: {msg}");
    std::process::exit(2)
}
