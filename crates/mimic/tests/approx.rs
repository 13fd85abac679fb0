//! Known-answer tests for approximators, feature maps and schedules.

use mimic::value::{
    build_features, build_q, build_v, ApproxError, BoundsSpec, FeatureBuf, FeatureSpec, FeatureVec, Features,
    Fourier, LinearQ, OneHot, Polynomial, QFunction, Rbf, Scaling, TabularQ, TileCoding, ValueFunction,
};
use mimic::env::Space;
use mimic::schedule::{Schedule, ScheduleConfig};
use rand::Rng as _;

fn unit(d: usize) -> Scaling {
    Scaling::new(vec![0.0; d], vec![1.0; d]).unwrap()
}

fn dense(f: &dyn Features, obs: &[f32]) -> Vec<f64> {
    let mut buf = FeatureBuf::new();
    f.eval(obs, &mut buf).unwrap().to_dense(f.dim())
}

fn active(f: &dyn Features, obs: &[f32]) -> Vec<usize> {
    let mut buf = FeatureBuf::new();
    match f.eval(obs, &mut buf).unwrap() {
        FeatureVec::Sparse(i) => i.to_vec(),
        FeatureVec::Dense(_) => panic!("expected sparse features"),
    }
}

// ---------------------------------------------------------------- Fourier

#[test]
fn fourier_count_is_order_plus_one_to_the_d() {
    for (order, d) in [(0, 1), (1, 1), (3, 2), (2, 4), (5, 3)] {
        let f = Fourier::new(unit(d), order, false).unwrap();
        assert_eq!(f.dim(), (order + 1usize).pow(d as u32), "order {order}, d {d}");
    }
}

#[test]
fn fourier_constant_feature_is_one() {
    let f = Fourier::new(unit(3), 3, false).unwrap();
    let mut rng = mimic::rng::split(0, "test");
    for _ in 0..20 {
        let obs: Vec<f32> = (0..3).map(|_| rng.random::<f32>()).collect();
        assert_eq!(f.coefficients(0), &[0.0, 0.0, 0.0]);
        assert_eq!(dense(&f, &obs)[0], 1.0);
    }
}

#[test]
fn fourier_hand_computed_values() {
    // Bounds [-1,1] x [0,2]; obs (0, 1.5) scales to s = (0.5, 0.75). Order 2, product order:
    // feature k = 3·c_0 + c_1.
    let f = Fourier::new(Scaling::new(vec![-1.0, 0.0], vec![1.0, 2.0]).unwrap(), 2, true).unwrap();
    let x = dense(&f, &[0.0, 1.5]);
    assert_eq!(f.coefficients(5), &[1.0, 2.0]);
    assert!((x[5] - 1.0).abs() < 1e-12); // cos(π(0.5 + 1.5)) = cos 2π
    assert_eq!(f.coefficients(7), &[2.0, 1.0]);
    assert!((x[7] - 0.5f64.sqrt()).abs() < 1e-12); // cos(1.75π) = √2/2
    assert_eq!(f.coefficients(4), &[1.0, 1.0]);
    assert!((x[4] + 0.5f64.sqrt()).abs() < 1e-12); // cos(1.25π) = −√2/2
    assert!((x[1] - (0.75 * std::f64::consts::PI).cos()).abs() < 1e-12);
    // α_i = α/‖c_i‖, α for c = 0
    let s = f.step_scales().unwrap();
    assert_eq!(s[0], 1.0);
    assert!((s[5] - 1.0 / 5f64.sqrt()).abs() < 1e-15);
    assert!((s[4] - 1.0 / 2f64.sqrt()).abs() < 1e-15);
    assert!(Fourier::new(unit(2), 2, false).unwrap().step_scales().is_none());
}

#[test]
fn fourier_scaled_step_update_uses_per_feature_rates() {
    let f = Fourier::new(unit(1), 2, true).unwrap();
    let mut q = LinearQ::new(Box::new(f.clone()), 1).unwrap();
    let obs = [0.25f32];
    let phi = dense(&f, &obs);
    let delta = q.update(&obs, 0, 1.0, 0.1).unwrap();
    assert_eq!(delta, 1.0);
    let scales = f.step_scales().unwrap();
    for i in 0..3 {
        assert!((q.params()[i] - 0.1 * scales[i] * phi[i]).abs() < 1e-15);
    }
}

#[test]
fn observations_outside_bounds_are_clipped() {
    let f = Fourier::new(unit(1), 3, false).unwrap();
    assert_eq!(dense(&f, &[7.0]), dense(&f, &[1.0]));
    assert_eq!(dense(&f, &[-7.0]), dense(&f, &[0.0]));
}

// ---------------------------------------------------------------- tile coding

#[test]
fn tiles_hand_computed_1d() {
    // T = 2 tilings of k = 2 tiles on [0,1]: 3 tiles per tiling. s = 0.3: q = ⌊0.3·2·2⌋ = 1;
    // tiling 0: offset 0, coord ⌊1/2⌋ = 0 -> 0; tiling 1: offset 1, coord ⌊2/2⌋ = 1 -> 3 + 1.
    let t = TileCoding::new(unit(1), 2, vec![2], None).unwrap();
    assert_eq!(t.dim(), 6);
    assert_eq!(active(&t, &[0.3]), vec![0, 4]);
    assert_eq!(active(&t, &[0.0]), vec![0, 3]);
    assert_eq!(active(&t, &[1.0]), vec![2, 5]);
}

#[test]
fn tiles_exactly_t_active_distinct_and_in_range() {
    let mut rng = mimic::rng::split(1, "test");
    for hash in [None, Some(4096), Some(37)] {
        let t = TileCoding::new(unit(3), 8, vec![4, 5, 6], hash).unwrap();
        for _ in 0..500 {
            let obs: Vec<f32> = (0..3).map(|_| rng.random_range(-0.2f32..1.2)).collect();
            let mut a = active(&t, &obs);
            assert_eq!(a.len(), 8);
            assert!(a.iter().all(|&i| i < t.dim()), "{a:?} out of {}", t.dim());
            a.sort();
            a.dedup();
            assert_eq!(a.len(), 8, "active tiles must be distinct (hash {hash:?})");
        }
    }
    // hashed: T · ⌊M/T⌋ weights
    assert_eq!(TileCoding::new(unit(3), 8, vec![4, 5, 6], Some(37)).unwrap().dim(), 32);
}

#[test]
fn tiles_nearby_points_share_most_far_points_none() {
    // MountainCar's box, 8 tilings of 8x8.
    let space = Space::flat_box(vec![-1.2, -0.07], vec![0.6, 0.07]);
    let t = build_features(&"tiles:8x8x8".parse().unwrap(), &space, None).unwrap();
    let shared = |a: &[f32], b: &[f32]| {
        let (x, y) = (active(&*t, a), active(&*t, b));
        x.iter().filter(|i| y.contains(i)).count()
    };
    // One tile is 1.8/8 = 0.225 wide in position; a move by < 1/8 of it in one dimension crosses
    // at most one tiling's boundary (the offsets of the 8 tilings are distinct mod one tile).
    assert!(shared(&[-0.5, 0.0], &[-0.5 + 0.02, 0.0]) >= 7);
    assert!(shared(&[-0.5, 0.0], &[-0.5, 0.001]) >= 7);
    assert_eq!(shared(&[-0.5, 0.0], &[-0.5, 0.0]), 8);
    assert_eq!(shared(&[-1.2, -0.07], &[0.6, 0.07]), 0);
    assert_eq!(shared(&[-1.0, 0.0], &[0.0, 0.0]), 0);
}

#[test]
fn tiles_partition_matches_tiles3_offsets() {
    // Sutton's tiles3 computes coord_i = (q_i + t·(2i+1)) // T without reducing the offset modulo
    // T; mimic reduces it (a whole-tile relabelling). The partitions must be the same: two points
    // share a tile in tiling t under one rule iff they do under the other.
    let (tilings, k) = (8usize, [3usize, 4, 5]);
    let t = TileCoding::new(unit(3), tilings, k.to_vec(), None).unwrap();
    let tiles3 = |s: &[f32], tiling: usize| -> Vec<usize> {
        (0..3)
            .map(|i| {
                let q = (s[i] as f64 * (k[i] * tilings) as f64).floor() as usize;
                (q + tiling * (2 * i + 1)) / tilings
            })
            .collect()
    };
    let mut rng = mimic::rng::split(2, "test");
    let mut same = 0;
    for _ in 0..3000 {
        let a: Vec<f32> = (0..3).map(|_| rng.random::<f32>()).collect();
        let b: Vec<f32> = a.iter().map(|x| (x + rng.random_range(-0.15f32..0.15)).clamp(0.0, 1.0)).collect();
        let (ta, tb) = (active(&t, &a), active(&t, &b));
        for tiling in 0..tilings {
            let ours = ta[tiling] == tb[tiling];
            assert_eq!(ours, tiles3(&a, tiling) == tiles3(&b, tiling), "{a:?} {b:?} tiling {tiling}");
            same += ours as usize;
        }
    }
    assert!(same > 1000, "the test must see shared tiles: {same}");
}

// ---------------------------------------------------------------- polynomial, RBF, one-hot

#[test]
fn polynomial_monomials_up_to_total_degree() {
    let p = Polynomial::new(unit(2), 2).unwrap();
    // product order filtered to total degree ≤ 2: (0,0) (0,1) (0,2) (1,0) (1,1) (2,0)
    let x = dense(&p, &[0.5, 0.25]);
    let want = [1.0, 0.25, 0.0625, 0.5, 0.125, 0.25];
    assert_eq!(x, want);
    assert_eq!(p.exponents(4), &[1, 1]);
    // C(n+d, d)
    assert_eq!(Polynomial::new(unit(4), 3).unwrap().dim(), 35);
}

#[test]
fn rbf_values_and_normalisation() {
    let r = Rbf::new(unit(2), 3, None, false).unwrap();
    assert_eq!(r.dim(), 9);
    assert_eq!(r.sigma(), 0.5);
    let x = dense(&r, &[0.0, 0.0]);
    assert_eq!(x[0], 1.0);
    // centre (0, 0.5): exp(−0.25 / (2·0.25))
    assert!((x[1] - (-0.5f64).exp()).abs() < 1e-15);
    let n = Rbf::new(unit(2), 4, Some(0.2), true).unwrap();
    let y = dense(&n, &[0.3, 0.9]);
    assert!((y.iter().sum::<f64>() - 1.0).abs() < 1e-12);
}

#[test]
fn one_hot_linear_equals_tabular() {
    let (n_states, n_actions) = (5, 3);
    let mut tab = TabularQ::new(n_states, n_actions, 0.0).unwrap();
    let mut lin = LinearQ::new(Box::new(OneHot::new(n_states).unwrap()), n_actions).unwrap();
    let mut rng = mimic::rng::split(3, "test");
    for _ in 0..200 {
        let s = [rng.random_range(0..n_states) as f32];
        let a = rng.random_range(0..n_actions);
        let target = rng.random_range(-5.0..5.0);
        let alpha = rng.random_range(0.0..1.0);
        assert_eq!(tab.update(&s, a, target, alpha).unwrap(), lin.update(&s, a, target, alpha).unwrap());
    }
    // layouts differ (state-major table vs action-major heads): compare entry by entry
    for s in 0..n_states {
        for a in 0..n_actions {
            let obs = [s as f32];
            assert_eq!(tab.q(&obs, a).unwrap(), lin.q(&obs, a).unwrap());
            assert_eq!(tab.row(s).unwrap()[a], lin.head(a).unwrap()[s]);
        }
    }
}

// ---------------------------------------------------------------- updates

#[test]
fn tabular_update_moves_by_alpha_times_error() {
    let mut q = TabularQ::new(4, 2, 1.5).unwrap();
    let obs = [2.0f32];
    let before = q.q(&obs, 1).unwrap();
    let delta = q.update(&obs, 1, 3.5, 0.25).unwrap();
    assert_eq!(delta, 2.0);
    assert_eq!(q.q(&obs, 1).unwrap(), before + 0.25 * (3.5 - before));
    // untouched entries
    assert_eq!(q.q(&obs, 0).unwrap(), 1.5);
    assert_eq!(q.q(&[1.0], 1).unwrap(), 1.5);
    let mut v = mimic::value::TabularV::new(3, 0.0).unwrap();
    assert_eq!(v.update(&[1.0], 2.0, 0.5).unwrap(), 2.0);
    assert_eq!(v.value(&[1.0]).unwrap(), 1.0);
}

#[test]
fn linear_dense_update_is_semi_gradient() {
    // q̂ = w·φ; after w ← w + α δ φ, q̂ moves by α δ ‖φ‖².
    let f = Polynomial::new(unit(2), 1).unwrap();
    let mut q = LinearQ::new(Box::new(f), 2).unwrap();
    q.params_mut().copy_from_slice(&[0.1, 0.2, 0.3, -1.0, 0.0, 1.0]);
    let obs = [0.5f32, 0.25];
    // φ = (1, 0.25, 0.5), head 0: 0.1 + 0.05 + 0.15 = 0.3
    let q0 = q.q(&obs, 0).unwrap();
    assert!((q0 - 0.3).abs() < 1e-15);
    let delta = q.update(&obs, 0, 1.3, 0.1).unwrap();
    assert!((delta - 1.0).abs() < 1e-15);
    let norm2 = 1.0 + 0.0625 + 0.25;
    assert!((q.q(&obs, 0).unwrap() - (q0 + 0.1 * delta * norm2)).abs() < 1e-15);
    assert_eq!(q.head(1).unwrap(), &[-1.0, 0.0, 1.0]);
    let mut vals = [0.0; 2];
    q.q_values(&obs, &mut vals).unwrap();
    assert_eq!(vals[1], q.q(&obs, 1).unwrap());
    // gradient = features
    let g = q.gradient(&obs).unwrap().to_dense(3);
    assert_eq!(g, vec![1.0, 0.25, 0.5]);
}

#[test]
fn greedy_breaks_ties_by_lowest_index() {
    let mut q =
        build_q(&"tiles:2x2".parse().unwrap(), &Space::flat_box(vec![0.0], vec![1.0]), 4, None).unwrap();
    assert_eq!(q.greedy(&[0.5]).unwrap(), 0);
    q.update(&[0.5], 2, 1.0, 0.5).unwrap();
    q.update(&[0.5], 3, 1.0, 0.5).unwrap();
    assert_eq!(q.greedy(&[0.5]).unwrap(), 2);
    let mut t = TabularQ::new(1, 3, 0.0).unwrap();
    t.params_mut().copy_from_slice(&[1.0, 2.0, 2.0]);
    assert_eq!(t.greedy(&[0.0]).unwrap(), 1);
}

#[test]
fn linear_v_update() {
    let space = Space::flat_box(vec![0.0], vec![1.0]);
    let mut v = build_v(&"fourier:1".parse().unwrap(), &space, None).unwrap();
    // φ(0) = (1, 1): after one step of α = 0.25 to target 1, v = 2 · 0.25 = 0.5
    assert_eq!(v.update(&[0.0], 1.0, 0.25).unwrap(), 1.0);
    assert!((v.value(&[0.0]).unwrap() - 0.5).abs() < 1e-15);
}

#[test]
fn bad_inputs_are_errors() {
    let mut q = TabularQ::new(4, 2, 0.0).unwrap();
    assert!(matches!(q.q(&[4.0], 0), Err(ApproxError::ObsIndex { .. })));
    assert!(matches!(q.q(&[1.5], 0), Err(ApproxError::ObsIndex { .. })));
    assert!(matches!(q.q(&[1.0, 2.0], 0), Err(ApproxError::ObsLen { .. })));
    assert!(matches!(q.q(&[1.0], 2), Err(ApproxError::Action { .. })));
    assert!(matches!(q.update(&[1.0], 0, f64::NAN, 0.1), Err(ApproxError::BadNumber { .. })));
    assert!(matches!(q.update(&[1.0], 0, 1.0, -0.1), Err(ApproxError::BadNumber { .. })));
    assert!(matches!(q.q_values(&[1.0], &mut [0.0; 3]), Err(ApproxError::BufLen { .. })));
    let space = Space::flat_box(vec![0.0, 0.0], vec![1.0, 1.0]);
    let mut l = build_q(&"rbf:3".parse().unwrap(), &space, 2, None).unwrap();
    assert!(matches!(l.q(&[0.5], 0), Err(ApproxError::ObsLen { .. })));
    assert!(matches!(l.q(&[0.5, f32::NAN], 0), Err(ApproxError::ObsNotFinite { index: 1, .. })));
    assert!(TileCoding::new(unit(2), 8, vec![8, 8], Some(4)).is_err());
    assert!(Fourier::new(unit(20), 3, false).is_err());
}

// ---------------------------------------------------------------- specs and building

#[test]
fn spec_parser_accepts_good_specs() {
    let cases: &[(&str, FeatureSpec)] = &[
        ("tabular", FeatureSpec::Tabular),
        ("tiles:8x8x8", FeatureSpec::Tiles { tilings: 8, tiles: vec![8, 8], hash_size: None }),
        ("tiles:16x4", FeatureSpec::Tiles { tilings: 16, tiles: vec![4], hash_size: None }),
        ("tiles:8x4x4x4x4:4096", FeatureSpec::Tiles { tilings: 8, tiles: vec![4; 4], hash_size: Some(4096) }),
        ("fourier:3", FeatureSpec::Fourier { order: 3, scaled_step: false }),
        ("fourier:0:scaled", FeatureSpec::Fourier { order: 0, scaled_step: true }),
        ("poly:2", FeatureSpec::Poly { degree: 2 }),
        ("rbf:5", FeatureSpec::Rbf { per_dim: 5, sigma: None, normalize: false }),
        ("rbf:5:sigma=0.1:norm", FeatureSpec::Rbf { per_dim: 5, sigma: Some(0.1), normalize: true }),
    ];
    for (text, want) in cases {
        let got: FeatureSpec = text.parse().unwrap_or_else(|e| panic!("{text}: {e}"));
        assert_eq!(&got, want, "{text}");
        assert_eq!(&got.to_string(), text);
        let json = serde_json::to_string(&got).unwrap();
        assert_eq!(json, format!("\"{text}\""));
        assert_eq!(&serde_json::from_str::<FeatureSpec>(&json).unwrap(), want);
    }
}

#[test]
fn spec_parser_rejects_bad_specs_with_messages() {
    let cases: &[(&str, &str)] = &[
        ("", "unknown approximator ''"),
        ("neural", "unknown approximator 'neural'"),
        ("tabular:3", "tabular takes no parameters"),
        ("tiles", "tiles:TILINGSxK1x...xKd"),
        ("tiles:8", "needs the number of tilings and tiles per dimension"),
        ("tiles:8x0", "tile count '0' is not a positive integer"),
        ("tiles:8xa", "tile count 'a'"),
        ("tiles:8x8:0", "hash size '0'"),
        ("fourier", "fourier:ORDER"),
        ("fourier:-1", "order '-1'"),
        ("fourier:3:fast", "unknown option 'fast'"),
        ("poly:x", "degree 'x'"),
        ("rbf:1", "N >= 2"),
        ("rbf:4:sigma=-1", "sigma '-1'"),
        ("rbf:4:wide", "unknown or repeated option 'wide'"),
    ];
    for (text, needle) in cases {
        let err = text.parse::<FeatureSpec>().unwrap_err().to_string();
        assert!(err.contains(needle), "'{text}': {err}");
        assert!(err.contains("expected one of tabular, tiles:"), "'{text}': {err}");
    }
    assert!(serde_json::from_str::<FeatureSpec>("\"fourier:x\"").is_err());
}

#[test]
fn approximator_space_mismatch_errors() {
    let discrete = Space::discrete(16);
    let cartpole = Space::flat_box(
        vec![-4.8, f32::NEG_INFINITY, -0.418, f32::NEG_INFINITY],
        vec![4.8, f32::INFINITY, 0.418, f32::INFINITY],
    );
    let err = build_q(&FeatureSpec::Tabular, &cartpole, 2, None).unwrap_err().to_string();
    assert!(
        err.contains("tabular needs a Discrete observation space; use tiles:..., fourier:..., rbf:..."),
        "{err}"
    );
    for spec in ["tiles:8x8", "fourier:2", "rbf:3", "poly:2"] {
        let err = build_q(&spec.parse().unwrap(), &discrete, 4, None).unwrap_err().to_string();
        assert!(err.contains("use tabular"), "{spec}: {err}");
    }
    // unbounded velocities need explicit bounds
    let err = build_q(&"fourier:3".parse().unwrap(), &cartpole, 2, None).unwrap_err().to_string();
    assert!(err.contains("dimension 1 is unbounded"), "{err}");
    assert!(err.contains("_,LOW:HIGH,_,LOW:HIGH"), "{err}");
    let bounds: BoundsSpec = "_,-3:3,_,-3.5:3.5".parse().unwrap();
    let mut q = build_q(&"fourier:3".parse().unwrap(), &cartpole, 2, Some(&bounds)).unwrap();
    assert_eq!(q.params().len(), 2 * 256);
    assert_eq!(q.q(&[0.0, 100.0, 0.0, -100.0], 1).unwrap(), 0.0);
    let short: BoundsSpec = "-3:3".parse().unwrap();
    let err = build_q(&"fourier:3".parse().unwrap(), &cartpole, 2, Some(&short)).unwrap_err().to_string();
    assert!(err.contains("1 bounds given"), "{err}");
    let err = build_q(&"tiles:8x4x4".parse().unwrap(), &cartpole, 2, Some(&bounds)).unwrap_err().to_string();
    assert!(err.contains("2 tile counts given for a 4-dimensional observation"), "{err}");
    let err = build_q(&FeatureSpec::Tabular, &discrete, 4, Some(&bounds)).unwrap_err().to_string();
    assert!(err.contains("bounds apply to Box"), "{err}");
    let mut t = build_q(&FeatureSpec::Tabular, &discrete, 4, None).unwrap();
    assert_eq!(t.params().len(), 64);
    assert_eq!(t.name(), "tabular(16x4)");
    assert!(t.q(&[15.0], 3).is_ok());
}

// ---------------------------------------------------------------- schedules

#[test]
fn schedule_endpoints() {
    let lin: ScheduleConfig = "linear:1.0:0.05:10000".parse().unwrap();
    assert_eq!(lin.value(0), 1.0);
    assert!((lin.value(5000) - 0.525).abs() < 1e-12);
    assert_eq!(lin.value(10_000), 0.05);
    assert_eq!(lin.value(u64::MAX), 0.05);
    let exp: ScheduleConfig = "exp:1.0:0.995:0.01".parse().unwrap();
    assert_eq!(exp.value(0), 1.0);
    assert!((exp.value(100) - 0.995f64.powi(100)).abs() < 1e-15);
    assert_eq!(exp.value(100_000), 0.01);
    assert_eq!(exp.value(u64::MAX), 0.01);
    let c: ScheduleConfig = "const:0.1".parse().unwrap();
    assert_eq!((c.value(0), c.value(1 << 40)), (0.1, 0.1));
    let boxed = lin.build().unwrap();
    assert_eq!(boxed.value(10_000), 0.05);
}

#[test]
fn schedule_parser_rejects_bad_strings() {
    for (text, needle) in [
        ("linear:1.0:0.05", "'linear' takes 3 number(s), got 2"),
        ("linear:1:0:-5", "STEPS '-5'"),
        ("const:x", "VALUE 'x' is not a number"),
        ("const:inf", "must be finite"),
        ("exp:1:0:0.1", "rate = 0: must be > 0"),
        ("cosine:1", "unknown schedule kind 'cosine'"),
    ] {
        let err = text.parse::<ScheduleConfig>().unwrap_err().to_string();
        assert!(err.contains(needle), "'{text}': {err}");
    }
}
