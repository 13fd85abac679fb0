//! Shared helpers of the integration tests (`use crate::support;` in a test file; declared in `main.rs`).

/// Returns of `n` episodes of `policy`, episode k reset with `first_seed + k`, through the one
/// evaluation loop (`mimic::eval`); the policy's generator is split from `first_seed`.
#[allow(dead_code)]
pub fn evaluate(
    env: &mut dyn mimic::env::Simulator,
    policy: &mut dyn mimic::policy::Policy,
    first_seed: u64,
    n: usize,
) -> Result<Vec<f64>, mimic::eval::EvalError> {
    let ep = mimic::eval::EvalEpisodes::from_seed(first_seed, n);
    Ok(mimic::eval::evaluate(env, policy, ep, &mut mimic::rng::split(first_seed, "evaluate"))?.returns())
}

/// One greedy (ε = 0) episode of a value-based learner's Q, reset with `seed`, through the one
/// capped evaluation loop (`mimic::eval::evaluate_with`): (return, length, how it ended).
#[allow(dead_code)]
pub fn greedy(
    env: &mut dyn mimic::env::Env,
    q: &mut dyn mimic::value::QFunction,
    seed: u64,
) -> (f64, usize, mimic::eval::EpisodeEnd) {
    use mimic::eval::{evaluate_with, EvalEpisodes, EvalError};
    let mut rng = mimic::rng::split(seed, "greedy");
    let act = |obs: &[f32], _: &mut mimic::rng::Rng| {
        q.greedy(obs).map(mimic::env::Action::Discrete).map_err(|e| EvalError::Act(e.to_string()))
    };
    let ev = evaluate_with(env, EvalEpisodes::from_seed(seed, 1), &mut rng, || {}, act, |_| {}).unwrap();
    let e = &ev.episodes[0];
    (e.ret, e.length, e.end)
}
