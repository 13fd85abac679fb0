//! Issue 13's claims on the failure envs, each with its seed and threshold (the quick config of
//! `mimic::experiments::failure_modes`; the full 5-seed sweep behind `MIMIC_SLOW=1`).

mod support;

use mimic::experiments::failure_modes::{self, FailureModesConfig};

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = xs.collect();
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn mse_head_collides_where_mixture_and_categorical_pass() {
    // Seeds 0 and 1, 20 demonstration episodes, 40 report episodes per head.
    let cfg = FailureModesConfig::quick();
    let (heads, routes, _) = failure_modes::run_heads(&cfg, &mut |_, _| {}).unwrap();
    let rate = |h: &str| mean(heads.iter().filter(|x| x.head == h).map(|x| x.collision_rate));
    let goal = |h: &str| mean(heads.iter().filter(|x| x.head == h).map(|x| x.goal_rate));
    eprintln!("{heads:#?}\n{routes:#?}");
    // The MSE head averages left and right into steering ≈ 0, which runs into the obstacle from
    // every start (the env's test): most episodes collide. A policy that passed by chance half the
    // time would be at 0.5.
    assert!(rate("mse") > 0.8, "MSE collision rate {}", rate("mse"));
    // The mixture and the categorical head commit to one side: a few collisions at most.
    for h in ["mixture", "categorical"] {
        assert!(rate(h) < 0.1 && goal(h) > 0.9, "{h}: collisions {}, goals {}", rate(h), goal(h));
    }
    // On MultiRoute the MSE head's mean takes the diagonal (route 1) nearly always; the sampled
    // mixture keeps the side routes (expert 0.3 each): at least 0.15 each.
    let share = |h: &str, k: usize| mean(routes.iter().filter(|x| x.head == h).map(|x| x.shares[k]));
    assert!(share("mse", 1) > 0.9, "MSE diagonal share {}", share("mse", 1));
    assert!(share("mixture", 0) > 0.15 && share("mixture", 2) > 0.15, "mixture shares {routes:?}");
}

#[test]
fn markovian_learner_fails_where_history_succeeds() {
    // Seeds 0 and 1; k = 1 (Markovian) against k = 5 (the cue is still in the window at the turn).
    let cfg = FailureModesConfig::quick();
    let runs = failure_modes::run_history(&cfg, &mut |_, _| {}).unwrap();
    eprintln!("{runs:#?}");
    let goal = |k: usize| mean(runs.iter().filter(|x| x.k == k).map(|x| x.goal_rate));
    // Without the cue the two labels at the turn average to 0: the learner ends between the
    // goals. Guessing a side would reach the right goal half the time, so < 0.2 is a failure
    // worse than a coin; with history the right goal nearly always.
    assert!(goal(1) < 0.2, "k = 1 right-goal rate {}", goal(1));
    assert!(goal(5) > 0.9, "k = 5 right-goal rate {}", goal(5));
}

#[test]
fn gated_dagger_reaches_plain_daggers_return_with_fewer_labels() {
    // Seeds 0 and 1, 4 rounds × 5 episodes after 3 expert episodes, ensemble of 3.
    let cfg = FailureModesConfig::quick();
    let runs = failure_modes::run_gated(&cfg, &mut |_, _| {}).unwrap();
    eprintln!("{runs:#?}");
    let m = |method: &str, f: &dyn Fn(&failure_modes::GateRun) -> f64| {
        mean(runs.iter().filter(|x| x.method == method).map(f))
    };
    let (plain_ret, gated_ret) = (m("plain", &|x| x.final_return), m("gated", &|x| x.final_return));
    let (plain_lab, gated_lab) = (m("plain", &|x| x.labels as f64), m("gated", &|x| x.labels as f64));
    // Equal final return within 0.1 (returns lie in [−1, 1]) ...
    assert!(gated_ret >= plain_ret - 0.1, "gated {gated_ret} vs plain {plain_ret}");
    // ... with at most 60% of plain DAgger's labels (plain labels every visited state).
    assert!(gated_lab < 0.6 * plain_lab, "labels gated {gated_lab} vs plain {plain_lab}");
}

#[test]
fn full_sweep_over_five_seeds() {
    if !support::slow() {
        return;
    }
    let cfg = FailureModesConfig::default();
    let r = failure_modes::run(&cfg, &mut |_, _| {}).unwrap();
    eprintln!("{}", serde_json::to_string_pretty(&r.gates).unwrap());
}
