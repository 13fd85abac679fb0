//! Issue 13's claims on the failure envs, each with its seed and threshold (the quick config of
//! `mimic::experiments::failure_modes`; the full sweep is `mimic experiment failure-modes`).


use mimic::experiments::failure_modes::{self, FailureModesConfig};

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = xs.collect();
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn mse_head_collides_where_the_mixture_and_categorical_heads_pass() {
    // Seeds 0–4 of the default config (40 demonstration episodes, 200 BC epochs, 100 report
    // episodes per head: the docs' table, `mimic experiment failure-modes --seeds 5`), 17 s on
    // one core. The reduced config's 60 epochs leave the mixture under-trained (it collided in
    // 0.26 of its episodes there), so this claim is tested where the docs report it.
    let cfg = FailureModesConfig { seeds: (0..5).collect(), ..FailureModesConfig::default() };
    let (heads, routes, _) = failure_modes::run_heads(&cfg, &mut |_, _| {}).unwrap();
    let rate = |h: &str| mean(heads.iter().filter(|x| x.head == h).map(|x| x.collision_rate));
    let goal = |h: &str| mean(heads.iter().filter(|x| x.head == h).map(|x| x.goal_rate));
    eprintln!("{heads:#?}\n{routes:#?}");
    // The MSE head averages left and right into steering ≈ 0 at the swerve point; it escapes only
    // where the demonstrations' side imbalance (40 coin flips) and its own drift tip it early
    // enough, which the expert's late swerve leaves no time for. Measured 0.90 (per seed 1.0 /
    // 1.0 / 1.0 / 0.51 / 1.0); the expert never collides and a head that commits to a side
    // collides in a few percent at most. More than half of its episodes collide.
    assert!(rate("mse") > 0.5, "MSE collision rate {}", rate("mse"));
    // The categorical head over 5 steering values and the mixture (K = 2, acting by the component
    // mean of highest density) commit to one side: measured 0 of 500 episodes each. 0.05 allows
    // a few collisions; an averaging head fails it (above).
    for h in ["categorical", "mixture"] {
        assert!(rate(h) < 0.05 && goal(h) > 0.95, "{h}: collisions {} goals {}", rate(h), goal(h));
    }
    // (Both act by their mode, so each seed's symmetric start goes to one side every time: their
    // left shares are 0.40 ± 0.49 and 0.21 ± 0.22 over seeds, not the expert's 0.5 per seed. The
    // sampled heads on MultiRoute below keep the expert's modes.)
    // On MultiRoute (routes 0.3 / 0.4 / 0.3) the MSE head's mean takes one route in every episode
    // of a seed (which one varies by seed; measured a share of 1.0 on each), while the sampled
    // mixture and categorical heads keep all three: the least taken route's share averages over
    // 0.1 (measured 0.16 and 0.15; the MSE head's is 0).
    let per_seed = |h: &str| routes.iter().filter(|x| x.head == h).map(|x| x.shares).collect::<Vec<_>>();
    let max_share = mean(per_seed("mse").iter().map(|s| s.iter().cloned().fold(0.0, f64::max)));
    assert!(max_share > 0.9, "MSE: the largest route share averages {max_share}");
    for h in ["mixture", "categorical"] {
        let min_share = mean(per_seed(h).iter().map(|s| s.iter().cloned().fold(1.0, f64::min)));
        assert!(min_share > 0.1, "{h}: the least taken route's share averages {min_share}");
    }
}

#[test]
fn categorical_head_commits_to_one_side_of_the_obstacle() {
    // Seeds 0–4 of the quick config (the docs' table), 40 report episodes each. The part of the
    // heads claim that holds on the shared stack under every init measured (PyTorch's, SB3's,
    // the old Glorot ×0.1): the categorical head over 5 steering values never collided (0 of
    // 200 episodes). A constant or averaging policy drives straight into the obstacle (the env's
    // test), so it fails both bounds; 0.05 allows a few collisions in 200 episodes.
    let cfg = FailureModesConfig { seeds: (0..5).collect(), ..FailureModesConfig::quick() };
    let (heads, _, _) = failure_modes::run_heads(&cfg, &mut |_, _| {}).unwrap();
    let cat: Vec<_> = heads.iter().filter(|x| x.head == "categorical").collect();
    assert_eq!(cat.len(), 5);
    let rate = mean(cat.iter().map(|x| x.collision_rate));
    let goal = mean(cat.iter().map(|x| x.goal_rate));
    assert!(rate < 0.05 && goal > 0.95, "categorical: collisions {rate}, goals {goal}: {cat:?}");
}

#[test]
fn markovian_learner_fails_where_history_succeeds() {
    // Seeds 0 and 1; k = 1 (Markovian) against k = 5 (the cue is still in the window at the turn)
    // and against a GRU on single observations.
    let cfg = FailureModesConfig::quick();
    let runs = failure_modes::run_history(&cfg, &mut |_, _| {}).unwrap();
    eprintln!("{runs:#?}");
    let goal = |k: usize| mean(runs.iter().filter(|x| x.k == k && x.learner == "mlp").map(|x| x.goal_rate));
    // Without the cue the learner cannot know the right goal: at best a coin flip (0.5; measured
    // 0.45 and 0.50). 0.65 is 2.7 binomial standard deviations above chance over the 80 report
    // episodes. With history the right goal nearly always.
    assert!(goal(1) < 0.65, "k = 1 right-goal rate {}", goal(1));
    assert!(goal(5) > 0.9, "k = 5 right-goal rate {}", goal(5));
    // The GRU sees one observation per step, as the k = 1 learner, but remembers the cue: the
    // right goal nearly always (measured 1.0 on seeds 0–4).
    let gru = mean(runs.iter().filter(|x| x.learner == "gru").map(|x| x.goal_rate));
    assert!(gru > 0.9, "GRU right-goal rate {gru}");
}

#[test]
fn gated_dagger_asks_for_fewer_labels_than_plain_dagger() {
    // Seeds 0–4 (the docs' reduced-config table, `MIMIC_FAILURE_MODES_QUICK=1 mimic experiment
    // failure-modes --seeds 5`), 4 rounds × 5 episodes after 3 expert episodes, ensemble of 3. Two
    // seeds were too few for a 0.1 margin: a seed's best-round return is a 40-episode mean that
    // moves by 0.1–0.2 with the initial draw (with the env's earlier swerve point x = 3, seeds 0,1
    // alone gave gated 0.825, plain 0.95), while over 5–6 seeds the means agree within 0.1 (seeds 0–4: gated 0.86,
    // plain 0.84; docs/failure-modes.md).
    let cfg = FailureModesConfig { seeds: (0..5).collect(), ..FailureModesConfig::quick() };
    let runs = failure_modes::run_gated(&cfg, &mut |_, _| {}).unwrap();
    eprintln!("{runs:#?}");
    let m = |method: &str, f: &dyn Fn(&failure_modes::GateRun) -> f64| {
        mean(runs.iter().filter(|x| x.method == method).map(f))
    };
    let (plain_lab, gated_lab) = (m("plain", &|x| x.labels as f64), m("gated", &|x| x.labels as f64));
    // The gates ask on at most 60% of the states plain DAgger labels (measured 30%: 232 against 771): a gate
    // that fired everywhere would ask as often as plain DAgger.
    assert!(gated_lab < 0.6 * plain_lab, "labels gated {gated_lab} vs plain {plain_lab}");
    // Equal return, compared as the papers do (at equal performance): each method's round policy
    // with the best return on the selection episodes (the same rule for both, ties to the later
    // round), evaluated on the report episodes, and the labels used up to that round.
    let (plain_ret, gated_ret) = (m("plain", &|x| x.best_return), m("gated", &|x| x.best_return));
    let (plain_bl, gated_bl) = (m("plain", &|x| x.best_labels as f64), m("gated", &|x| x.best_labels as f64));
    eprintln!(
        "best-round return gated {gated_ret} plain {plain_ret}; labels gated {gated_bl} plain {plain_bl}"
    );
    // Within 0.1 of plain DAgger's return (measured over seeds 0–4: gated 0.86, plain 0.84; a
    // 200-episode mean of ±1 returns has a standard error of about 0.04 at these rates) with at
    // most 60% of its labels (measured 35%: 210 against 602): a method that never learned to pass (return ≤ 0, as
    // a constant or random policy: the straight line hits the obstacle) or asked everywhere
    // fails it.
    assert!(gated_ret > plain_ret - 0.1, "best-round return gated {gated_ret} vs plain {plain_ret}");
    assert!(gated_bl < 0.6 * plain_bl, "labels to the best round gated {gated_bl} vs plain {plain_bl}");
}
