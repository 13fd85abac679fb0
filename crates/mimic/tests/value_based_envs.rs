//! The value-based algorithms on the real toy-text environments, checked against the exact
//! dynamic-programming solutions of their models (`mimic::env::dp`).

use crate::support;

use mimic::algos::common::{Clock, ControlConfig, ValueEpisode};
use mimic::algos::lstd::LstdConfig;
use mimic::algos::mc::McConfig;
use mimic::algos::td::TdConfig;
use mimic::algos::{expected_sarsa, lstd, mc, q_learning, sarsa, td};
use mimic::value::{OneHot, QFunction, TabularQ, TabularV};
use mimic::env::dp;
use mimic::env::{Space, TimeLimit};
use mimic::envs::toytext::{CliffWalking, FrozenLake};
use mimic::numeric::argmax;
use mimic::policy::RandomPolicy;
use mimic::schedule::ScheduleConfig;

fn rng(seed: u64) -> mimic::rng::Rng {
    mimic::rng::split(seed, "test")
}

fn ignore(_: &ValueEpisode) {}

#[test]
fn q_learning_with_alpha_one_recovers_q_star_on_cliff_walking() {
    // Known answer: on a deterministic MDP, Q-learning with α = 1 is asynchronous value
    // iteration; from Q = 0 ≥ q* (rewards are negative, γ = 1) it stays ≥ q* and reaches it
    // exactly once every pair has been backed up along the shortest paths. A uniformly random
    // behaviour (ε = 1: Q-learning is off-policy) visits every non-cliff pair; 2000 episodes of at
    // most 200 steps (truncation bootstraps) are far more than enough. Seed 10.
    let env = CliffWalking::new(false);
    let mdp = env.mdp().clone();
    let star = dp::value_iteration(&mdp, 1.0, &dp::DpConfig::default()).unwrap();
    let mut env = TimeLimit::new(env, 200);
    let mut q = TabularQ::new(48, 4, 0.0).unwrap();
    let cfg = ControlConfig {
        episodes: 2000,
        gamma: 1.0,
        alpha: ScheduleConfig::constant(1.0),
        epsilon: ScheduleConfig::constant(1.0),
        ..ControlConfig::default()
    };
    q_learning::train(&cfg, &mut env, &mut q, &mut rng(10), ignore).unwrap();
    // States 0..=36: the three upper rows and the start (the cliff cells and the goal are never
    // acted in).
    for s in 0..=36 {
        for a in 0..4 {
            assert_eq!(q.row(s).unwrap()[a], star.q(s, a), "Q({s}, {a})");
        }
    }
    assert_eq!(q.row(36).unwrap()[0], -13.0);
}

#[test]
fn example_6_6_on_the_real_cliff_walking() {
    // S&B Example 6.6 (α = 0.5, ε = 0.1, γ = 1, 500 episodes), seed 4; see the same test on the
    // in-file grid in value_based.rs. Q-learning's greedy path is optimal (−13); Sarsa's online
    // returns are better than Q-learning's (S&B Figure 6.4: about −25 vs −50).
    let cfg = ControlConfig::cliff_walking();
    let mut online = Vec::new();
    for algo in 0..3 {
        let mut q = TabularQ::new(48, 4, 0.0).unwrap();
        let mut env = CliffWalking::new(false);
        let log = match algo {
            0 => q_learning::train(&cfg, &mut env, &mut q, &mut rng(4), ignore),
            1 => sarsa::train(&cfg, &mut env, &mut q, &mut rng(4), ignore),
            _ => expected_sarsa::train(&cfg, &mut env, &mut q, &mut rng(4), ignore),
        }
        .unwrap();
        online.push(log.returns[400..].iter().sum::<f64>() / 100.0);
        let (greedy, _, _) = support::greedy(&mut TimeLimit::new(CliffWalking::new(false), 100), &mut q, 0);
        if algo == 0 {
            assert_eq!(greedy, -13.0);
        } else {
            assert!(greedy >= -17.0, "algo {algo}: greedy return {greedy}");
        }
    }
    assert!(online[1] > online[0] + 10.0, "{online:?}");
    assert!(online[2] > online[0] + 10.0, "{online:?}");
}

/// V^π of the uniform random policy on slippery FrozenLake 4x4 at γ, exactly.
fn frozen_lake_random_values(gamma: f64) -> (FrozenLake, Vec<f64>) {
    let env = FrozenLake::v1_4x4(true);
    let mdp = env.mdp();
    let pi = vec![0.25; mdp.n_states() * mdp.n_actions()];
    let v = dp::policy_evaluation(mdp, &pi, gamma, &dp::DpConfig::default()).unwrap();
    (env, v)
}

/// Largest error over the non-terminal states (holes 5, 7, 11, 12 and the goal 15 are never
/// updated: episodes end on entering them).
fn max_error(v: &[f64], exact: &[f64]) -> f64 {
    (0..16).filter(|s| ![5, 7, 11, 12, 15].contains(s)).map(|s| (v[s] - exact[s]).abs()).fold(0.0, f64::max)
}

#[test]
fn prediction_matches_policy_evaluation_on_frozen_lake() {
    // Learning tests against dp::policy_evaluation, uniform random policy, γ = 0.9, the
    // Gymnasium time limit of 100 steps (truncation bootstraps in TD and LSTD). Seeds 11-13.
    // The values are at most about 0.39 (state 14, rarely visited, so the noisiest). After
    // 100000 episodes the measured largest errors were 0.002-0.014 (LSTD), 0.009-0.015 (TD(0)
    // with α decaying to 0.0005) and 0.002-0.015 (first-visit MC sample averages) over a few
    // seeds; the bounds leave a factor of two or more.
    let gamma = 0.9;
    let (env, exact) = frozen_lake_random_values(gamma);
    let mut policy = RandomPolicy::new(Space::discrete(4));

    let cfg = LstdConfig { episodes: 100_000, gamma, ridge: 1e-3, seed: 1 };
    let (w, _) = lstd::predict(
        &cfg,
        &mut TimeLimit::new(env.clone(), 100),
        &mut policy,
        &OneHot::new(16).unwrap(),
        &mut rng(11),
        ignore,
    )
    .unwrap();
    let err = max_error(&w, &exact);
    assert!(err < 0.03, "LSTD max error {err}");

    let cfg = TdConfig {
        episodes: 100_000,
        gamma,
        alpha: "linear:0.05:0.0005:80000".parse().unwrap(),
        clock: Clock::Episodes,
        seed: 1,
    };
    let mut v = TabularV::new(16, 0.0).unwrap();
    td::predict(&cfg, &mut TimeLimit::new(env.clone(), 100), &mut policy, &mut v, &mut rng(12), ignore)
        .unwrap();
    let err = max_error(v.values(), &exact);
    assert!(err < 0.03, "TD(0) max error {err}");

    let cfg = McConfig { episodes: 100_000, gamma, seed: 1, ..McConfig::default() };
    let mut v = TabularV::new(16, 0.0).unwrap();
    mc::predict(&cfg, &mut TimeLimit::new(env, 100), &mut policy, &mut v, &mut rng(13), ignore).unwrap();
    let err = max_error(v.values(), &exact);
    assert!(err < 0.03, "MC max error {err}");
}

#[test]
fn q_learning_finds_the_optimal_path_on_deterministic_frozen_lake() {
    // Learning test, seed 14: ε decays linearly from 1 to 0.05 over 500 episodes (ties between
    // zero values go to action 0, so early exploration must be random), α = 0.5, γ = 0.9, 1000
    // episodes. The greedy policy from the start must be optimal: V = γ^5 (6 steps to the goal),
    // the value-iteration answer.
    let env = FrozenLake::v1_4x4(false);
    let star = dp::value_iteration(env.mdp(), 0.9, &dp::DpConfig::default()).unwrap();
    assert!((star.v[0] - 0.9f64.powi(5)).abs() < 1e-12);
    let cfg = ControlConfig {
        episodes: 1000,
        gamma: 0.9,
        alpha: ScheduleConfig::constant(0.5),
        epsilon: "linear:1.0:0.05:500".parse().unwrap(),
        clock: Clock::Episodes,
        seed: 0,
    };
    let mut q = TabularQ::new(16, 4, 0.0).unwrap();
    q_learning::train(&cfg, &mut TimeLimit::new(env.clone(), 100), &mut q, &mut rng(14), ignore).unwrap();
    let (ret, len, _) = support::greedy(&mut TimeLimit::new(env.clone(), 100), &mut q, 0);
    assert_eq!((ret, len), (1.0, 6));
    let policy: Vec<usize> = (0..16).map(|s| argmax(q.row(s).unwrap())).collect();
    let v = dp::evaluate_deterministic(env.mdp(), &policy, 0.9, &dp::DpConfig::default()).unwrap();
    assert!((v[0] - star.v[0]).abs() < 1e-12, "{} vs {}", v[0], star.v[0]);
    assert_eq!(q.n_actions(), 4);
}

#[test]
fn semi_gradient_sarsa_with_tiles_on_mountain_car() {
    // S&B §10.1 (Figure 10.1–10.2): episodic semi-gradient Sarsa, 8 tilings of 8x8 tiles,
    // α = 0.5/8, ε = 0 (zero initial values are optimistic for −1 rewards), γ = 1; here on
    // Gymnasium's MountainCar-v0 with its 200-step time limit (truncation bootstraps). Seed 15.
    let mut env = mimic::envs::make("MountainCar-v0").unwrap();
    let space = env.spec().observation_space.clone();
    let mut q = mimic::value::build_q(&"tiles:8x8x8".parse().unwrap(), &space, 3, None).unwrap();
    let cfg = ControlConfig { episodes: 300, ..ControlConfig::mountain_car_tiles() };
    let log = sarsa::train(&cfg, &mut env, &mut *q, &mut rng(15), ignore).unwrap();
    let first = log.returns[..10].iter().sum::<f64>() / 10.0;
    let last = log.returns[250..].iter().sum::<f64>() / 50.0;
    // Measured: the first 10 episodes all time out (−200), the last 50 average about −125
    // (S&B Figure 10.2 shows about 120–150 steps per episode after a few hundred episodes).
    assert_eq!(first, -200.0);
    assert!(last > -160.0, "mean return of the last 50 episodes {last}");
}

#[test]
fn lstd_with_default_config_solves_every_tabular_env() {
    // Issue 10 §2.10: `mimic predict lstd` with the defaults (100 episodes, γ = 1, random policy,
    // one-hot features) failed with a singular A on these three envs: their terminal states (and
    // states a short run never leaves) have zero rows in A. The default ridge (1e-3, regularised
    // LSTD) makes them solve; such states get weight 0. With ridge = 0 the same run is singular,
    // so this test fails on a default of 0.
    for id in ["FrozenLake-v1", "CliffWalking-v0", "GridWorld-v0"] {
        let mut env = mimic::envs::make(id).unwrap();
        let mdp = env.tabular().expect("a tabular env").clone();
        let n = mdp.n_states();
        let f = OneHot::new(n).unwrap();
        let mut policy = RandomPolicy::new(env.spec().action_space.clone());
        let cfg = LstdConfig::default();
        assert_eq!(cfg.ridge, 1e-3);
        let (w, log) = lstd::predict(&cfg, &mut *env, &mut policy, &f, &mut rng(0), ignore)
            .unwrap_or_else(|e| panic!("{id}: {e}"));
        assert_eq!((w.len(), log.returns.len()), (n, 100), "{id}");
        assert!(w.iter().all(|v| v.is_finite()), "{id}: {w:?}");
        // Terminal states (entered only by a terminating transition, never left) have no data:
        // weight 0, their value.
        let terminal: Vec<usize> = (0..n)
            .filter(|&s| {
                (0..n).any(|p| {
                    (0..mdp.n_actions()).any(|a| {
                        mdp.outcomes(p, a).iter().any(|o| o.prob > 0.0 && o.terminated && o.next_state == s)
                    })
                })
            })
            .collect();
        assert!(!terminal.is_empty(), "{id}");
        for &s in &terminal {
            assert_eq!(w[s], 0.0, "{id}: terminal state {s}");
        }
        let exact = LstdConfig { ridge: 0.0, ..cfg };
        let mut env = mimic::envs::make(id).unwrap();
        let r = lstd::predict(&exact, &mut *env, &mut policy, &f, &mut rng(0), ignore);
        assert!(
            matches!(r, Err(mimic::algos::AlgoError::Singular(_))),
            "{id}: exact LSTD should be singular"
        );
    }
}

/// Greedy evaluation of a value-based learner's Q ends even on an env without a time limit: an
/// all-zero Q on CliffWalking-v0 (no `TimeLimit`) always picks action 0 (up) and sits in the top
/// row corner forever. The old `algos::common::greedy_episode` looped here without end; the one
/// evaluation loop (`mimic::eval::evaluate_with`) cuts the episode at `episode_step_cap`
/// (4 × 48 states) and records it as capped.
#[test]
fn greedy_evaluation_of_a_never_ending_policy_is_capped() {
    let mut env = CliffWalking::new(false);
    let cap = mimic::eval::episode_step_cap(mimic::env::Env::spec(&env), mimic::env::Env::tabular(&env));
    assert_eq!(cap, 192);
    let mut q = TabularQ::new(48, 4, 0.0).unwrap();
    let (ret, len, end) = support::greedy(&mut env, &mut q, 0);
    assert_eq!((len, end), (192, mimic::eval::EpisodeEnd::Capped));
    assert_eq!(ret, -192.0);
}
