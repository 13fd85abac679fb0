//! The imitation core: experts, behavior cloning, DAgger.
//!
//! Fast tests. The learning claims (DAgger ≥ 475 on CartPole, the search and MPC experts
//! imitated) are in `tests/learning.rs`, run by the README's test command.

use crate::support;
use mimic::algos::bc::{self, BcConfig, BcError, Demos};
use mimic::algos::dagger::{
    self, collect_demos, BetaSchedule, DaggerConfig, DaggerError, DaggerTrainer, RoundReport,
};
use mimic::policy::{Labels, LearnedPolicy, Loss, PolicyClass};
use mimic::env::{Action, Space};
use mimic::envs::make;
use mimic::experts::{build_expert, Expert, ExpertError, ExpertSpec};
use mimic::policy::Policy;
use mimic::rng::split;
use mimic::seeds::{EpisodeSeeds, Purpose};
use support::evaluate;

/// The episode seeds of run seed `r`.
fn seeds(r: u64) -> EpisodeSeeds {
    EpisodeSeeds::new(r).unwrap()
}

/// The first report episode seed of run seed `r` (episodes `k` of the report range: `+ k`).
fn report(r: u64) -> u64 {
    seeds(r).first(Purpose::Report)
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Reports without the wall-clock field, for bit-identity comparisons.
fn untimed(r: &[RoundReport]) -> Vec<RoundReport> {
    r.iter().map(|r| RoundReport { expert_secs_per_label: None, ..r.clone() }).collect()
}

#[test]
fn bc_recovers_a_linear_expert_exactly_on_separable_data() {
    // Expert: a = 1[2x − y + 0.3 > 0]; points within 0.05 of the boundary are dropped (margin), so
    // the data are linearly separable and a linear softmax classifier can fit them with zero error.
    let mut rng = split(11, "points");
    let expert = |p: &[f32]| (2.0 * p[0] - p[1] + 0.3 > 0.0) as usize;
    let mut sample = |n: usize| {
        let mut obs = Vec::new();
        let mut ys = Vec::new();
        while ys.len() < n {
            let p = [
                rand::Rng::random_range(&mut rng, -1.0f32..1.0),
                rand::Rng::random_range(&mut rng, -1.0f32..1.0),
            ];
            if (2.0 * p[0] - p[1] + 0.3).abs() / 5f32.sqrt() < 0.05 {
                continue;
            }
            obs.extend_from_slice(&p);
            ys.push(expert(&p));
        }
        (obs, ys)
    };
    let space = Space::flat_box(vec![-1.0; 2], vec![1.0; 2]);
    let (obs, ys) = sample(400);
    let (test_obs, test_ys) = sample(2000);
    let demos = Demos::from_arrays(&space, &Space::discrete(2), obs, Labels::Discrete(ys)).unwrap();
    let cfg =
        BcConfig { epochs: 300, lr: 0.05, validation_fraction: 0.0, patience: None, ..BcConfig::linear() };
    let mut epochs = 0;
    let (mut pi, report) = bc::train(&cfg, &demos, None, &mut split(0, "bc"), |_| epochs += 1).unwrap();
    assert_eq!(epochs, 300);
    assert_eq!(report.epochs.last().unwrap().train_disagreement, 0.0, "ε on the training data");
    let test = Labels::Discrete(test_ys);
    assert_eq!(pi.disagreement(&test_obs, &test, None, 0.0), 0.0, "ε on fresh points outside the margin");
    // The imitation reward is the mean log-likelihood: minus the cross-entropy loss.
    let ll = pi.mean_log_likelihood(demos.obs(), demos.labels());
    let ce = pi.mean_loss(demos.obs(), demos.labels(), None);
    assert!((ll + ce).abs() < 1e-9 && ll < 0.0 && ll > -0.1, "ll {ll}, ce {ce}");
}

#[test]
fn bc_on_the_distribution_shift_mdp_never_sees_s2() {
    // The expert (optimal: a1 at s0) never leaves s0 towards s2, so BC's data contain s0 and s1
    // only: whatever the learner does at s2 is unconstrained by its training data.
    let mut env = make("DistributionShift-v0").unwrap();
    let mut expert = build_expert(&ExpertSpec::Optimal, &*env).unwrap();
    let (demos, returns) = collect_demos(&mut *env, &mut *expert, 5, 0, None, &mut split(0, "e")).unwrap();
    assert_eq!(demos.len(), 5 * 100);
    assert!(returns.iter().all(|&r| r == 99.0), "{returns:?}");
    let states: Vec<f32> = (0..demos.len()).map(|i| demos.obs_at(i)[0]).collect();
    assert!(states.contains(&0.0) && states.contains(&1.0));
    assert!(!states.contains(&2.0), "BC's data never contain s2");
    assert_eq!(demos.labels().get(0), Action::Discrete(0), "the expert takes a1 at s0");
}

#[test]
fn dagger_with_the_optimal_expert_matches_it_on_frozenlake_8x8() {
    // Slippery FrozenLake 8x8, expert = value iteration (γ = 0.99). A linear policy on one-hot states
    // is a table; DAgger labels every state the learner reaches, so the learned table agrees with π*
    // wherever it matters and the success rate over the same 200 held-out seeds equals π*'s.
    let mut env = make("FrozenLake8x8-v1").unwrap();
    let mut expert = build_expert(&ExpertSpec::Optimal, &*env).unwrap();
    let cfg = DaggerConfig::tabular();
    let out = dagger::train(cfg, &mut *env, &mut *expert, None, seeds(1), &mut split(1, "dagger"), |_, _| {})
        .unwrap();
    let seed = report(1);
    let mut learner = out.best.clone();
    let learned = mean(&evaluate(&mut *env, &mut learner, seed, 200).unwrap());
    let mut expert_env = make("FrozenLake8x8-v1").unwrap();
    let mut obs = [0.0f32];
    let mut expert_success = 0.0;
    for k in 0..200u64 {
        expert_env.reset(Some(seed + k), &mut obs).unwrap();
        loop {
            let a = expert.label(&*expert_env, &obs, &mut split(0, "x")).unwrap();
            let s = expert_env.step(&a, &mut obs).unwrap();
            expert_success += s.reward;
            if s.done() {
                break;
            }
        }
    }
    let expert_rate = expert_success / 200.0;
    assert!(expert_rate > 0.5, "π* succeeds often on 8x8: {expert_rate}");
    println!(
        "FrozenLake8x8-v1: DAgger learner success {learned} (round {}), optimal {expert_rate}",
        out.best_round
    );
    assert!(learned >= expert_rate, "DAgger learner {learned} vs optimal {expert_rate}");
}

#[test]
fn dagger_runs_are_bit_identical_and_resume_exactly() {
    // CartPole-v1 with the heuristic expert, 4 short rounds; same seed twice gives the same data,
    // reports and parameters; stopping after round 2, saving, loading and continuing gives the same
    // result as the uninterrupted run.
    let cfg = DaggerConfig {
        rounds: 4,
        min_episodes: 1,
        min_steps: 200,
        eval_episodes: 2,
        bc: BcConfig { epochs: 5, ..BcConfig::linear() },
        ..DaggerConfig::cartpole()
    };
    let run = |stop_after: Option<usize>| {
        let mut env = make("CartPole-v1").unwrap();
        let mut expert = build_expert(&ExpertSpec::Heuristic, &*env).unwrap();
        let spec = env.spec().clone();
        let mut t = DaggerTrainer::new(cfg.clone(), &spec, None, seeds(5), &mut split(5, "run")).unwrap();
        let dir = tempfile::tempdir().unwrap();
        while t.run_round(&mut *env, &mut *expert).unwrap().is_some() {
            if Some(t.rounds_done()) == stop_after {
                t.save(dir.path()).unwrap();
                t = DaggerTrainer::load(dir.path()).unwrap();
            }
        }
        assert!(dir.path().join("round-002.json").exists() || stop_after.is_none());
        t
    };
    let (a, b, c) = (run(None), run(None), run(Some(2)));
    assert_eq!(a.policy().params(), b.policy().params());
    assert_eq!(a.data(), b.data());
    assert_eq!(untimed(a.reports()), untimed(b.reports()));
    assert_eq!(a.policy().params(), c.policy().params(), "resume gives the uninterrupted result");
    assert_eq!(a.data(), c.data());
    assert_eq!(untimed(a.reports()), untimed(c.reports()));
    // Per-round bookkeeping: sizes add up, labels are counted, β follows the schedule.
    let r = a.reports();
    assert_eq!(r.len(), 4);
    assert_eq!(r.iter().map(|r| r.new_labels).sum::<usize>(), a.data().len());
    assert_eq!(r[3].labels_used, a.data().len());
    assert_eq!(r.iter().map(|r| r.beta).collect::<Vec<_>>(), [1.0, 0.75, 0.5, 0.25]);
    assert_eq!(r[0].expert_action_fraction, 1.0);
    assert!(r[0].online_loss.is_some_and(f64::is_finite) && r.iter().all(|r| r.eval_return.is_some()));
    assert_eq!(a.round_data(2).unwrap().len(), r[1].new_labels);
}

#[test]
fn label_budget_stops_dagger_cleanly() {
    let mut env = make("CartPole-v1").unwrap();
    let mut expert = build_expert(&ExpertSpec::Heuristic, &*env).unwrap();
    let cfg = DaggerConfig {
        max_labels: Some(700),
        min_episodes: 1,
        eval_episodes: 1,
        bc: BcConfig { epochs: 2, ..BcConfig::linear() },
        ..DaggerConfig::cartpole()
    };
    let out =
        dagger::train(cfg, &mut *env, &mut *expert, None, seeds(0), &mut split(0, "b"), |_, _| {}).unwrap();
    let last = out.reports.last().unwrap();
    assert_eq!(last.labels_used, 700);
    assert!(last.budget_exhausted && out.reports.len() == 2, "{:?}", out.reports);
}

#[test]
fn beta_mixing_executes_the_expert_at_rate_beta() {
    // β = 0.3 constant: about 30% of executed actions are the expert's (the coin has its own stream).
    let mut env = make("CartPole-v1").unwrap();
    let mut expert = build_expert(&ExpertSpec::Heuristic, &*env).unwrap();
    let cfg = DaggerConfig {
        rounds: 1,
        beta: BetaSchedule::Constant { beta: 0.3 },
        min_episodes: 1,
        min_steps: 3000,
        eval_episodes: 0,
        bc: BcConfig { epochs: 1, ..BcConfig::linear() },
        ..DaggerConfig::default()
    };
    let out =
        dagger::train(cfg, &mut *env, &mut *expert, None, seeds(2), &mut split(2, "m"), |_, _| {}).unwrap();
    let f = out.reports[0].expert_action_fraction;
    assert!((f - 0.3).abs() < 0.03, "expert fraction {f}");
}

#[test]
fn search_expert_balances_cartpole() {
    // Exhaustive depth-10 lookahead (1024 leaves, zero leaf value, random-continuation tie-break)
    // keeps CartPole-v1 up for the full 500 steps on seeds 0 and 1.
    let mut env = make("CartPole-v1").unwrap();
    let mut expert = build_expert(&"search".parse().unwrap(), &*env).unwrap();
    let (_, returns) = collect_demos(&mut *env, &mut *expert, 2, 0, None, &mut split(0, "s")).unwrap();
    assert_eq!(returns, [500.0, 500.0]);
    assert!(expert.stats().unwrap().labels == 1000);
}

#[test]
fn experts_that_do_not_fit_are_clear_errors() {
    let pendulum = make("Pendulum-v1").unwrap();
    let cartpole = make("CartPole-v1").unwrap();
    let frozen = make("FrozenLake-v1").unwrap();
    let msg = |r: Result<Box<dyn Expert>, ExpertError>| r.err().expect("should not fit").to_string();
    let m = msg(build_expert(&"search:4".parse().unwrap(), &*pendulum));
    assert!(m.contains("search") && m.contains("Pendulum-v1") && m.contains("discrete"), "{m}");
    let m = msg(build_expert(&"mpc".parse().unwrap(), &*cartpole));
    assert!(m.contains("mpc") && m.contains("CartPole-v1") && m.contains("continuous"), "{m}");
    let m = msg(build_expert(&ExpertSpec::Optimal, &*cartpole));
    assert!(m.contains("tabular"), "{m}");
    let m = msg(build_expert(&ExpertSpec::Heuristic, &*frozen));
    assert!(m.contains("scripted"), "{m}");
    assert!(
        "search:0".parse::<ExpertSpec>().is_err()
            && "mpc:xyz".parse::<ExpertSpec>().is_err()
            && "policy:".parse::<ExpertSpec>().is_err()
    );
}

#[test]
fn demos_for_another_env_and_policy_runs_for_another_env_are_errors() {
    // Demonstrations of CartPole given to a DAgger run on Acrobot: the spaces differ.
    let mut cp = make("CartPole-v1").unwrap();
    let mut expert = build_expert(&ExpertSpec::Heuristic, &*cp).unwrap();
    let (demos, _) = collect_demos(&mut *cp, &mut *expert, 1, 0, Some(50), &mut split(0, "d")).unwrap();
    let acrobot = make("Acrobot-v1").unwrap();
    let err = DaggerTrainer::new(
        DaggerConfig::default(),
        acrobot.spec(),
        Some(&demos),
        seeds(0),
        &mut split(0, "x"),
    )
    .err()
    .unwrap();
    assert!(matches!(err, DaggerError::Bc(BcError::SpaceMismatch(_))), "{err}");
    assert!(err.to_string().contains("Acrobot-v1"), "{err}");

    // A recorded dataset of CartPole expert rollouts: fine for CartPole, an error for Acrobot.
    let ds =
        dagger::collect_dataset(&mut *cp, &mut *expert, "cartpole/heuristic-v0", 2, 0, &mut split(0, "c"))
            .unwrap();
    let from_ds = Demos::from_dataset_for(&ds, cp.spec()).unwrap();
    assert_eq!(from_ds.len(), 1000);
    let err = Demos::from_dataset_for(&ds, acrobot.spec()).err().unwrap().to_string();
    assert!(err.contains("cartpole/heuristic-v0") && err.contains("Acrobot-v1"), "{err}");

    // A DAgger run folder for CartPole used as `policy:RUN` on Acrobot and on MountainCar.
    let cfg = DaggerConfig {
        rounds: 1,
        min_steps: 100,
        min_episodes: 1,
        eval_episodes: 1,
        bc: BcConfig { epochs: 2, ..BcConfig::linear() },
        ..DaggerConfig::default()
    };
    let spec = cp.spec().clone();
    let mut t = DaggerTrainer::new(cfg, &spec, Some(&demos), seeds(0), &mut split(0, "y")).unwrap();
    t.run_round(&mut *cp, &mut *expert).unwrap();
    let dir = tempfile::tempdir().unwrap();
    t.save(dir.path()).unwrap();
    let spec_str = format!("policy:{}", dir.path().display());
    let ok = build_expert(&spec_str.parse().unwrap(), &*cp);
    assert!(ok.is_ok(), "the run loads for its own env");
    for other in ["Acrobot-v1", "MountainCar-v0"] {
        let env = make(other).unwrap();
        let m = build_expert(&spec_str.parse().unwrap(), &*env).err().expect("another env").to_string();
        assert!(m.contains("CartPole-v1") && m.contains(other), "{m}");
    }
    let missing = build_expert(&"policy:/nonexistent/run".parse().unwrap(), &*cp).err().unwrap().to_string();
    assert!(missing.contains("/nonexistent/run"), "{missing}");
}

#[test]
fn gaussian_and_mse_bc_fit_a_linear_continuous_expert() {
    // a* = clip(0.5x − y, −2, 2) on the Pendulum action box: a linear regressor (MSE) and the
    // Gaussian-NLL one both fit it to within 0.05.
    let mut rng = split(4, "c");
    let space = Space::flat_box(vec![-1.0; 2], vec![1.0; 2]);
    let act = Space::flat_box(vec![-2.0], vec![2.0]);
    let mut d = Demos::new(&space, &act);
    for _ in 0..500 {
        let p = [
            rand::Rng::random_range(&mut rng, -1.0f32..1.0),
            rand::Rng::random_range(&mut rng, -1.0f32..1.0),
        ];
        d.push(&p, &Action::continuous(&[0.5 * p[0] - p[1]])).unwrap();
    }
    for loss in [Loss::Mse, Loss::GaussianNll] {
        let cfg = BcConfig { loss: Some(loss), epochs: 200, disagreement_tol: 0.05, ..BcConfig::linear() };
        let (mut pi, rep) = bc::train(&cfg, &d, None, &mut split(0, "t"), |_| {}).unwrap();
        assert_eq!(
            rep.epochs[rep.best_epoch - 1].val_disagreement,
            Some(0.0),
            "{loss:?}: {:?}",
            rep.epochs.last()
        );
        let a = pi.act_mode(&[0.4, 0.1]);
        assert!((a.as_continuous().unwrap()[0] - 0.1).abs() < 0.05, "{loss:?}: {a:?}");
    }
}

#[test]
fn policy_classes_have_the_expected_names_and_spaces() {
    let mut rng = split(0, "p");
    let obs = Space::flat_box(vec![-1.0; 4], vec![1.0; 4]);
    let p = LearnedPolicy::new(
        PolicyClass::Mlp { hidden: vec![8] },
        Loss::CrossEntropy,
        &obs,
        &Space::discrete(2),
        &mut rng,
    )
    .unwrap();
    assert_eq!(p.name(), "learned:mlp[8]");
    assert_eq!(p.params().len(), 4 * 8 + 8 + 8 * 2 + 2);
}

#[test]
fn rollouts_on_an_env_without_a_time_limit_stop_at_the_step_cap() {
    // CliffWalking-v0 has no time limit, and an untrained learner's greedy actions usually loop
    // (walking into a wall or the cliff, which sends it back to the start without ending the
    // episode). β = 0 lets that learner act in round 1: each rollout and evaluation episode must
    // end by termination or at the cap of 4 × 48 states, never hang.
    let mut env = make("CliffWalking-v0").unwrap();
    let mut expert = build_expert(&ExpertSpec::Optimal, &*env).unwrap();
    let cfg = DaggerConfig {
        rounds: 1,
        beta: BetaSchedule::Constant { beta: 0.0 },
        min_episodes: 2,
        min_steps: 0,
        eval_episodes: 2,
        bc: BcConfig { epochs: 1, ..BcConfig::linear() },
        ..DaggerConfig::default()
    };
    let out =
        dagger::train(cfg, &mut *env, &mut *expert, None, seeds(4), &mut split(4, "cap"), |_, _| {}).unwrap();
    let r = &out.reports[0];
    assert_eq!(r.episodes, 2);
    assert!(r.new_labels <= 2 * 4 * 48, "{r:?}");
    let (_, returns) =
        dagger::collect_demos(&mut *env, &mut *expert, 1, 0, None, &mut split(0, "x")).unwrap();
    assert_eq!(returns, vec![-13.0], "the optimal expert walks the 13-step cliff path");
}

/// Issue 10 §1: DAgger's training rollouts, the selection episodes that choose the best round and
/// the report episodes of its final numbers come from the three disjoint ranges of the run seed;
/// a resumed run continues the training sequence instead of starting it again.
#[test]
fn dagger_training_selection_and_report_episodes_are_disjoint() {
    let cfg = DaggerConfig {
        rounds: 3,
        min_episodes: 2,
        min_steps: 100,
        eval_episodes: 3,
        bc: BcConfig { epochs: 2, ..BcConfig::linear() },
        ..DaggerConfig::cartpole()
    };
    let mut env = make("CartPole-v1").unwrap();
    let mut expert = build_expert(&ExpertSpec::Heuristic, &*env).unwrap();
    let spec = env.spec().clone();
    let run_seed = 7;
    let mut t =
        DaggerTrainer::new(cfg, &spec, None, seeds(run_seed), &mut split(run_seed, "dagger")).unwrap();
    let mut select = Vec::new();
    let mut train_before = 0;
    while let Some(r) = t.run_round(&mut *env, &mut *expert).unwrap() {
        assert_eq!(t.train_episodes(), train_before + r.episodes as u64, "one training seed per rollout");
        train_before = t.train_episodes();
        let ep = r.eval_episodes.expect("evaluated");
        select.extend((0..ep.episodes).map(|k| ep.seed(k)));
        if r.round == 1 {
            // Save, load, continue: the counter is part of the state.
            let dir = tempfile::tempdir().unwrap();
            t.save(dir.path()).unwrap();
            t = DaggerTrainer::load(dir.path()).unwrap();
            assert_eq!(t.train_episodes(), train_before);
        }
    }
    let train: Vec<u64> =
        (0..t.train_episodes()).map(|k| seeds(run_seed).seed(Purpose::Train, k).unwrap()).collect();
    let rep = t.final_report(&mut *env, 4).unwrap();
    let (last, best) = (rep.last.seeds(), rep.best.seeds());
    assert_eq!(last, best, "both policies are scored on the same report episodes");
    assert_eq!(last.len(), 4);
    for (seeds, purpose) in [(&train, Purpose::Train), (&select, Purpose::Select), (&last, Purpose::Report)] {
        assert!(!seeds.is_empty());
        for &s in seeds {
            assert_eq!(EpisodeSeeds::purpose_of(s), Some(purpose), "seed {s}");
        }
    }
    assert!(select.iter().all(|s| !last.contains(s) && !train.contains(s)));
    assert!(last.iter().all(|s| !train.contains(s)));
    // Every round chose on the same selection episodes.
    assert_eq!(select[..3], select[3..6]);
    // The report numbers are those of the policies on these episodes.
    let mut b = t.outcome().best;
    let again = evaluate(&mut *env, &mut b, rep.episodes.first_seed, 4).unwrap();
    assert_eq!(again, rep.best.returns());
}

/// A DAgger state written before the seed scheme (its config had `eval_seed`, its rollouts drew
/// random seeds) is refused with a message saying why, not resumed on a different sequence.
#[test]
fn an_old_dagger_state_with_eval_seed_is_refused_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("state.json"),
        r#"{"cfg": {"rounds": 2, "eval_seed": 1000000}, "rounds_done": 1}"#,
    )
    .unwrap();
    let err = DaggerTrainer::load(dir.path()).err().unwrap().to_string();
    assert!(
        err.contains("state.json") && err.contains("older mimic") && err.contains("mimic::seeds"),
        "{err}"
    );
}
