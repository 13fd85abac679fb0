//! Tests of the parent module.

use super::*;

fn grid(n: usize) -> (Vec<f32>, Vec<f32>) {
    // y = step function of x0 (x1 is noise-free but irrelevant).
    let mut x = Vec::new();
    let mut y = Vec::new();
    for i in 0..n {
        let a = i as f32 / n as f32;
        let b = ((i * 7919) % n) as f32 / n as f32;
        x.extend([a, b]);
        y.push(if a < 0.3 {
            1.0
        } else if a < 0.7 {
            5.0
        } else {
            -2.0
        });
    }
    (x, y)
}

/// Issue 28 item 8: inputs spanning more than `f32::MAX` (−3e38 to 3e38, an f32 span of
/// infinity) fit without a panic, for both splitters, and the trees still separate the rows.
#[test]
fn inputs_spanning_more_than_f32_max_split() {
    let x = [-3e38f32, -1e38, 1e38, 3e38];
    let y = [0.0f32, 0.0, 1.0, 1.0];
    for cfg in
        [ForestConfig::extra_trees(), ForestConfig { bootstrap: false, ..ForestConfig::random_forest() }]
    {
        let mut f = Forest::new(ForestConfig { n_trees: 5, ..cfg.clone() });
        f.fit_rows(&x, 4, &y, &mut crate::rng::split(3, "wide")).unwrap();
        let mut out = vec![0.0; 4];
        f.predict_rows(&x, 4, &mut out).unwrap();
        assert_eq!(out, y, "{cfg:?}");
    }
    assert!(lerp(-3e38, 3e38, 0.5).is_finite() && lerp(-3e38, 3e38, 0.75) > 0.0);
    assert_eq!(lerp(1.0, 3.0, 0.25).to_bits(), (1.0f32 + 0.25 * 2.0).to_bits());
}

#[test]
fn fully_grown_trees_interpolate_the_training_rows() {
    // n_min = 2 and distinct inputs: every leaf holds one row, so each tree (and the mean)
    // reproduces every training target exactly, for both splitters.
    let (x, y) = grid(300);
    for cfg in
        [ForestConfig::extra_trees(), ForestConfig { bootstrap: false, ..ForestConfig::random_forest() }]
    {
        let mut f = Forest::new(ForestConfig { n_trees: 7, ..cfg });
        f.fit_rows(&x, 300, &y, &mut crate::rng::split(1, "t")).unwrap();
        let mut out = vec![0.0; 300];
        f.predict_rows(&x, 300, &mut out).unwrap();
        assert_eq!(out, y);
    }
}

#[test]
fn a_piecewise_constant_function_generalises_off_the_rows() {
    let (x, y) = grid(1000);
    for cfg in [ForestConfig::extra_trees(), ForestConfig::random_forest()] {
        let mut f = Forest::new(ForestConfig { n_trees: 20, ..cfg.clone() });
        f.fit_rows(&x, 1000, &y, &mut crate::rng::split(2, "t")).unwrap();
        // Midway inside each piece, every tree agrees (a bootstrap tree may miss rows but
        // never a whole piece of ~300 rows).
        assert_eq!(f.predict_one(&[0.15, 0.5]), 1.0, "{cfg:?}");
        assert_eq!(f.predict_one(&[0.5, 0.5]), 5.0, "{cfg:?}");
        assert_eq!(f.predict_one(&[0.85, 0.5]), -2.0, "{cfg:?}");
    }
}

#[test]
fn batched_prediction_is_bit_identical_to_one_row_at_a_time() {
    // predict_rows walks trees over blocks of rows, many walks in flight; the sums must be
    // the same floats in the same order as predict_one's. 2,000 + 13 rows: full blocks, lane
    // groups and a remainder that is not a multiple of the lanes.
    let (x, y) = grid(3000);
    let mut f = Forest::new(ForestConfig { n_trees: 9, ..ForestConfig::extra_trees() });
    f.fit_rows(&x, 3000, &y, &mut crate::rng::split(5, "t")).unwrap();
    // Above SORT_MIN_ROWS, so the rows are walked in Z-order; a NaN and infinities among them.
    let n = BLOCK + 13;
    assert!(n >= SORT_MIN_ROWS);
    let mut q: Vec<f32> = (0..2 * n).map(|i| ((i * 7717) % 1009) as f32 / 1009.0 - 0.1).collect();
    (q[1], q[6], q[9]) = (f32::NAN, f32::INFINITY, f32::NEG_INFINITY);
    let mut out = vec![0.0; n];
    f.predict_rows(&q, n, &mut out).unwrap();
    for (i, o) in out.iter().enumerate() {
        assert_eq!(o.to_bits(), f.predict_one(&q[2 * i..2 * i + 2]).to_bits(), "row {i}");
    }
    // The saved form marks leaves LEAF and reads back to the same packed nodes.
    let a = f.to_arrays();
    assert!(a.feature.iter().any(|&v| v == LEAF));
    assert_eq!(Forest::from_arrays(f.config().clone(), a).unwrap(), f);
}

#[test]
fn the_avx2_walk_and_the_scalar_walk_add_the_same_leaves() {
    // add_tree_avx2 (packed nodes, 8 lanes × 6 slots) against add_tree_lanes (16-byte
    // nodes) on the same rows, for 1 to 8 inputs (the packed limit), rows not a multiple of
    // 8, and NaN and ±∞ among the inputs (a packed leaf must hold on +∞ and NaN).
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        let mut rng = crate::rng::split(11, "t");
        for d in 1..=PACKED_MAX_DIM {
            let n = 700;
            let x: Vec<f32> = (0..n * d).map(|_| rng.random::<f32>()).collect();
            let y: Vec<f32> = (0..n).map(|i| (x[i * d] * 7.0).sin() + x[i * d + d - 1]).collect();
            let mut f = Forest::new(ForestConfig { n_trees: 4, ..ForestConfig::extra_trees() });
            f.fit_rows(&x, n, &y, &mut rng).unwrap();
            assert!(!f.packed.is_empty());
            let m = 8 * 37 + 5;
            let mut q: Vec<f32> = (0..m * d).map(|_| rng.random::<f32>() * 1.2 - 0.1).collect();
            (q[0], q[d], q[2 * d]) = (f32::NAN, f32::INFINITY, f32::NEG_INFINITY);
            q[3 * d + d - 1] = f32::INFINITY;
            let cols = columns(&q, d);
            for &r in &f.roots {
                let (mut a, mut b) = (vec![0.5f32; m], vec![0.5f32; m]);
                // SAFETY: AVX2 checked above; the nodes are packed.
                unsafe { f.add_tree_avx2_dim(d, r, &q, &cols, &mut a) };
                f.add_tree_lanes(r, &q, d, &mut b);
                assert_eq!(a, b, "d = {d}, tree at {r}");
            }
        }
    }
    // Wider inputs are not packed and take the scalar walk.
    let mut f = Forest::new(ForestConfig { n_trees: 2, ..ForestConfig::extra_trees() });
    let d = PACKED_MAX_DIM + 1;
    let x: Vec<f32> = (0..50 * d).map(|i| ((i * 37) % 101) as f32).collect();
    let y: Vec<f32> = (0..50).map(|i| i as f32).collect();
    f.fit_rows(&x, 50, &y, &mut crate::rng::split(3, "t")).unwrap();
    assert!(f.packed.is_empty());
}

#[test]
fn spread_bits_give_the_bit_by_bit_morton_key() {
    let interleave = |q: &[u64], bits: u32| {
        let mut key = 0u64;
        for b in (0..bits).rev() {
            for qj in q {
                key = (key << 1) | ((qj >> b) & 1);
            }
        }
        key
    };
    let mut rng = crate::rng::split(9, "t");
    for _ in 0..1000 {
        let q: [u64; 3] = std::array::from_fn(|_| rng.random::<u64>() & 0x1f_ffff);
        assert_eq!(spread3(q[0]) << 2 | spread3(q[1]) << 1 | spread3(q[2]), interleave(&q, 21));
        assert_eq!(spread2(q[0]) << 1 | spread2(q[1]), interleave(&q[..2], 21));
    }
}

#[test]
fn same_generator_same_forest_and_saved_arrays_round_trip() {
    let (x, y) = grid(500);
    let fit = |seed| {
        let mut f = Forest::new(ForestConfig { n_trees: 5, ..ForestConfig::extra_trees() });
        f.fit_rows(&x, 500, &y, &mut crate::rng::split(seed, "t")).unwrap();
        f
    };
    let (a, b, c) = (fit(3), fit(3), fit(4));
    assert_eq!(a, b);
    assert_ne!(a.to_arrays(), c.to_arrays());
    let back = Forest::from_arrays(a.config().clone(), a.to_arrays()).unwrap();
    assert_eq!(back, a);
    let mut bad = a.to_arrays();
    bad.left[bad.roots[1] as usize] = 0;
    assert!(Forest::from_arrays(a.config().clone(), bad).unwrap_err().contains("children"));
}

#[test]
fn constant_targets_give_one_leaf_and_bad_input_is_an_error() {
    let mut f = Forest::new(ForestConfig { n_trees: 3, ..ForestConfig::extra_trees() });
    f.fit_rows(&[0.0, 1.0, 2.0], 3, &[4.0; 3], &mut crate::rng::split(0, "t")).unwrap();
    assert_eq!(f.n_nodes(), 3);
    assert_eq!(f.predict_one(&[10.0]), 4.0);
    assert!(f.fit_rows(&[0.0, 1.0], 2, &[1.0, f32::NAN], &mut crate::rng::split(0, "t")).is_err());
    let mut g = Forest::new(ForestConfig { min_samples_split: 1, ..ForestConfig::extra_trees() });
    assert!(g.fit_rows(&[0.0], 1, &[1.0], &mut crate::rng::split(0, "t")).is_err());
}
