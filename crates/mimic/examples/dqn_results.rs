//! The DQN results table: the rl-baselines3-zoo preset on CartPole-v1 (50k steps), Acrobot-v1
//! (100k) and MountainCar-v0 (120k), several seeds, greedy evaluation over 20 episodes.
//!
//! ```text
//! cargo run --release -p mimic --example dqn_results -- [--env ID]... [--seeds 0,1,2,3,4] [--json]
//! ```
//! Prints one line per run (wall time, env steps/s, gradient steps, mean evaluation return) and a
//! mean ± std table per env, with the issue's threshold and how many seeds reached it. `--json`
//! prints one JSON object per run instead (for bench/sb3_dqn.py).

use std::time::Instant;

use mimic::algos::dqn::{Dqn, DqnConfig};

fn threshold(env: &str) -> f64 {
    match env {
        "CartPole-v1" => 475.0,
        "Acrobot-v1" => -100.0,
        "MountainCar-v0" => -120.0,
        _ => f64::NAN,
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut envs = Vec::new();
    let mut seeds: Vec<u64> = (0..5).collect();
    let mut json = false;
    let mut overrides = Vec::new();
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--env" => {
                envs.push(args[i + 1].clone());
                i += 1;
            }
            "--seeds" => {
                seeds = args[i + 1].split(',').map(|s| s.parse()).collect::<Result<_, _>>()?;
                i += 1;
            }
            "--json" => json = true,
            kv if kv.contains('=') => {
                let (k, v) = kv.split_once('=').unwrap();
                overrides.push((k.to_string(), v.to_string()));
            }
            other => return Err(format!("unknown argument {other}; use --env ID, --seeds 0,1, --json, key=value").into()),
        }
        i += 1;
    }
    if envs.is_empty() {
        envs = vec!["CartPole-v1".into(), "Acrobot-v1".into(), "MountainCar-v0".into()];
    }
    let mut table = Vec::new();
    for env_id in &envs {
        let mut finals = Vec::new();
        for &seed in &seeds {
            let mut o = overrides.clone();
            o.push(("seed".into(), seed.to_string()));
            let cfg = DqnConfig::preset("zoo", env_id)?.with_overrides(&o)?;
            let copies = (0..cfg.n_envs).map(|_| mimic::envs::make(env_id)).collect::<Result<Vec<_>, _>>()?;
            let mut dqn = Dqn::new(cfg.clone(), copies)?;
            let t0 = Instant::now();
            dqn.train(|_| {})?;
            let wall = t0.elapsed().as_secs_f64();
            let mut eval_env = mimic::envs::make(env_id)?;
            let eval = dqn.evaluate(eval_env.as_mut(), 20, 10_000 + seed)?;
            let sps = dqn.timesteps() as f64 / wall;
            if json {
                println!(
                    "{{\"env\":\"{env_id}\",\"seed\":{seed},\"wall_s\":{wall:.3},\"timesteps\":{},\"steps_per_s\":{sps:.1},\"updates\":{},\"mean_return\":{:.3},\"std_return\":{:.3}}}",
                    dqn.timesteps(),
                    dqn.updates(),
                    eval.mean_return,
                    eval.std_return
                );
            } else {
                println!(
                    "{env_id:<15} seed {seed}: {wall:7.1} s, {sps:7.0} env steps/s, {:6} gradient steps, eval {:8.2} ± {:6.2}",
                    dqn.updates(),
                    eval.mean_return,
                    eval.std_return
                );
            }
            finals.push(eval.mean_return);
        }
        table.push((env_id.clone(), finals));
    }
    if !json {
        println!("\n| env | seeds | mean ± std of the mean eval return (20 episodes) | threshold | seeds ≥ threshold |");
        println!("| --- | --- | --- | --- | --- |");
        for (env, f) in &table {
            let m = f.iter().sum::<f64>() / f.len() as f64;
            let s = (f.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / f.len() as f64).sqrt();
            let th = threshold(env);
            let ok = f.iter().filter(|&&x| x >= th).count();
            let each: Vec<String> = f.iter().map(|x| format!("{x:.1}")).collect();
            println!("| {env} | {} | {m:.1} ± {s:.1} ({}) | {th} | {ok}/{} |", f.len(), each.join(", "), f.len());
        }
    }
    Ok(())
}
