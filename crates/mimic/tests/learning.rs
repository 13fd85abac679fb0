//! The learning claims of the docs, run by the README's test command (`cargo test --workspace
//! --release`; each takes seconds to about a minute in release on the 2-core machine). Every
//! test states its seed and a threshold that a random policy fails, with the random policy's
//! measured number. Reported returns are on `mimic::seeds` Report episodes of the run seed
//! (`EpisodeSeeds::new(seed)?.first(Purpose::Report)`), disjoint from the training episodes and
//! from the Select episodes that choose a best round or network.

use crate::support;
use mimic::algos::dagger::{self, DaggerConfig};
use mimic::algos::dqn::{evaluate_greedy, Dqn, DqnConfig};
use mimic::env::Env;
use mimic::envs::make;
use mimic::eval::EvalEpisodes;
use mimic::experts::{build_expert, Expert, ExpertSpec};
use mimic::policy::RandomPolicy;
use mimic::rng::split;
use mimic::seeds::{EpisodeSeeds, Purpose};
use support::evaluate;

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn report_seed(seed: u64) -> u64 {
    EpisodeSeeds::new(seed).unwrap().first(Purpose::Report)
}

/// Mean return of the uniform random policy over `n` Report episodes of seed 0.
fn random_return(env_id: &str, n: usize) -> f64 {
    let mut env = make(env_id).unwrap();
    let mut random = RandomPolicy::new(env.spec().action_space.clone());
    mean(&evaluate(&mut *env, &mut random, report_seed(0), n).unwrap())
}

#[test]
fn dqn_zoo_preset_balances_cartpole() {
    // rl-baselines3-zoo's CartPole-v1 preset (50k steps), seed 0; the best periodic evaluation's
    // network (selected on Select episodes), scored on 20 Report episodes. Threshold 475 =
    // Gymnasium's reward_threshold; random scores about 22.
    let cfg = DqnConfig { seed: 0, ..DqnConfig::preset("zoo", "CartPole-v1").unwrap() };
    let copies = (0..cfg.n_envs).map(|_| make("CartPole-v1")).collect::<Result<Vec<_>, _>>().unwrap();
    let mut dqn = Dqn::new(cfg, copies).unwrap();
    dqn.set_eval_env(make("CartPole-v1").unwrap());
    dqn.train(|_| {}).unwrap();
    let q = dqn.best_q_network().expect("periodic evaluations keep a best network");
    let mut env = make("CartPole-v1").unwrap();
    let e = evaluate_greedy(&q, env.as_mut(), EvalEpisodes::from_seed(report_seed(0), 20), 0).unwrap();
    let random = random_return("CartPole-v1", 20);
    eprintln!("DQN zoo seed 0: best network {:.1} ± {:.1}; random {random:.1}", e.mean_return, e.std_return);
    assert!(random < 100.0, "random {random}");
    assert!(e.mean_return >= 475.0, "DQN best network {} on Report episodes", e.mean_return);
}

#[test]
fn dagger_reaches_475_on_cartpole_with_the_heuristic_expert() {
    // DaggerConfig::cartpole (linear policy), heuristic expert, seed 0; best round chosen on 20
    // Select episodes, scored on 20 Report episodes. Threshold 475 (reward_threshold); random ≈ 22.
    let mut env = make("CartPole-v1").unwrap();
    let mut expert = build_expert(&ExpertSpec::Heuristic, &*env).unwrap();
    let cfg = DaggerConfig { eval_episodes: 20, ..DaggerConfig::cartpole() };
    let out = dagger::train(
        cfg,
        &mut *env,
        &mut *expert,
        None,
        EpisodeSeeds::new(0).unwrap(),
        &mut split(0, "dagger"),
        |_, _| {},
    )
    .unwrap();
    let mut best = out.best;
    let r = mean(&evaluate(&mut *env, &mut best, report_seed(0), 20).unwrap());
    eprintln!("DAgger (heuristic expert) best round {}: {r:.1} on Report episodes", out.best_round);
    assert!(r >= 475.0, "DAgger best round {r}");
}

/// `(expert, learner, random)` mean returns on `n` Report episodes of seed 0, the learner being
/// DAgger's best round (chosen on Select episodes) with `cfg`, seed 0.
fn learner_vs_expert(env_id: &str, spec: &str, cfg: DaggerConfig, n: usize) -> (f64, f64, f64) {
    let mut env = make(env_id).unwrap();
    let mut expert = build_expert(&spec.parse().unwrap(), &*env).unwrap();
    let seed = report_seed(0);
    let mut obs = vec![0.0; env.spec().observation_space.flat_dim()];
    let mut erng = split(9, "expert-eval");
    let mut expert_returns = Vec::new();
    for k in 0..n as u64 {
        env.reset(Some(seed + k), &mut obs).unwrap();
        expert.reset();
        let mut ret = 0.0;
        loop {
            let a = expert.label(&*env, &obs, &mut erng).unwrap();
            let s = env.step(&a, &mut obs).unwrap();
            ret += s.reward;
            if s.done() {
                break;
            }
        }
        expert_returns.push(ret);
    }
    let out = dagger::train(
        cfg,
        &mut *env,
        &mut *expert,
        None,
        EpisodeSeeds::new(0).unwrap(),
        &mut split(0, "dagger"),
        |_, _| {},
    )
    .unwrap();
    let mut learner = out.best;
    let r_learner = mean(&evaluate(&mut *env, &mut learner, seed, n).unwrap());
    let r = (mean(&expert_returns), r_learner, random_return(env_id, n));
    eprintln!("{env_id} {spec}: expert {:.1}, learner {:.1}, random {:.1}", r.0, r.1, r.2);
    r
}

#[test]
fn dagger_learns_the_search_expert_on_cartpole() {
    // search:10 expert, linear learner (DaggerConfig::cartpole), seed 0, 10 Report episodes. The
    // expert balances every episode (500); the learner must too, within 5% (≥ 475; random ≈ 22).
    let (expert, learner, random) = learner_vs_expert("CartPole-v1", "search", DaggerConfig::cartpole(), 10);
    assert_eq!(expert, 500.0);
    assert!(random < 100.0, "random {random}");
    assert!(learner >= 475.0, "learner {learner}");
}

#[test]
fn dagger_learns_the_mpc_expert_on_pendulum() {
    // CEM-MPC expert, 64×64 MLP learner (DaggerConfig::pendulum), seed 0, 10 Report episodes.
    // Random scores about −1200 and zero torque about −1100; the expert about −150. The learner
    // must be within 60 of the expert's return (a normalised score of about 0.95; the old
    // "normalised ≥ 0.9" let −250 pass, 100 worse than the expert).
    let (expert, learner, random) = learner_vs_expert("Pendulum-v1", "mpc:cem", DaggerConfig::pendulum(), 10);
    assert!(random < -900.0, "random {random}");
    assert!(expert > -200.0, "MPC expert {expert}");
    assert!(learner >= expert - 60.0, "learner {learner}, expert {expert}");
}
