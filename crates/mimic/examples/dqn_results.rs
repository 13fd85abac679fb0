//! The DQN results table: the rl-baselines3-zoo preset on CartPole-v1 (50k steps), Acrobot-v1
//! (100k) and MountainCar-v0 (120k), several seeds, greedy evaluation over 20 episodes.
//!
//! ```text
//! cargo run --release -p mimic --example dqn_results -- [--env ID]... [--seeds 0,1,2,3,4] [--json]
//! cargo run --release -p mimic --example dqn_results -- --speed
//! ```
//! `--speed` times one DQN gradient step (batch 64, 4-256-256-2, Adam, Huber, clipping, target
//! forward included) and single-observation action selection, and prints the achieved FLOP/s.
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

/// CPU time of this process, all threads, in seconds (Linux `/proc/self/stat`, 10 ms ticks), so
/// that timings on a loaded machine are not inflated by waiting for a core; `None` elsewhere.
fn cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    // Fields 14 and 15 of stat (utime, stime) are 11 and 12 after the command name and state.
    let ticks = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn speed() -> Result<(), Box<dyn std::error::Error>> {
    use mimic::approx::nn::{
        Activation, Loss, Mlp, MlpSpec, Model, ObsEncoder, OptimizerConfig, QNet, QNetwork,
    };
    use mimic::approx::regressor::Regressor;
    for hidden in [vec![256, 256], vec![64, 64]] {
        let spec = MlpSpec { input: 4, hidden: hidden.clone(), output: 2, activation: Activation::Relu };
        let m = Mlp::new(spec.clone(), &mut mimic::rng::split(0, "init"))?;
        let target = m.clone();
        let mut reg = Regressor::new(m, Loss::Huber, OptimizerConfig::adam(), 1e-4)?;
        reg.set_max_grad_norm(Some(10.0))?;
        let mut q = QNet::new(ObsEncoder::Identity { dim: 4 }, reg)?;
        let b = 64;
        let obs: Vec<f32> = (0..b * 4).map(|i| ((i * 7919) % 200) as f32 / 100.0 - 1.0).collect();
        let actions: Vec<usize> = (0..b).map(|i| i % 2).collect();
        let y: Vec<f32> = (0..b).map(|i| (i % 5) as f32).collect();
        let mut next_q = Vec::new();
        let mut step = |q: &mut QNet<Mlp>| -> Result<(), Box<dyn std::error::Error>> {
            target.predict(&obs, b, &mut next_q)?;
            q.train_step(&obs, b, &actions, &y)?;
            Ok(())
        };
        for _ in 0..100 {
            step(&mut q)?;
        }
        let n = 2000;
        let (t0, c0) = (Instant::now(), cpu_seconds());
        for _ in 0..n {
            step(&mut q)?;
        }
        let wall = t0.elapsed().as_secs_f64() / n as f64;
        let per = match (c0, cpu_seconds()) {
            (Some(a), Some(b)) => (b - a) / n as f64,
            _ => wall,
        };
        println!("  (wall {:.3} ms per step; the figures below use CPU time)", wall * 1e3);
        // target forward + online forward + backward (≈ 2 forwards), 2 FLOP per multiply-add.
        let flops = 4.0 * b as f64 * spec.forward_flops() as f64;
        println!(
            "DQN gradient step, batch {b}, 4-{}-2: {:.3} ms, {:.1} MFLOP, {:.2} GFLOP/s ({:.0}% of one core's ~32 GFLOP/s peak)",
            hidden.iter().map(|h| h.to_string()).collect::<Vec<_>>().join("-"),
            per * 1e3,
            flops / 1e6,
            flops / per / 1e9,
            100.0 * flops / per / 32e9
        );
        let o = [0.01f32, -0.2, 0.03, 0.1];
        let k = 100_000;
        let t0 = Instant::now();
        let mut acc = 0;
        for i in 0..k {
            let mut oi = o;
            oi[0] += (i % 7) as f32 * 1e-3;
            acc += q.greedy_action(std::hint::black_box(&oi));
        }
        let plain = t0.elapsed().as_secs_f64() / k as f64;
        let mut out = Vec::new();
        let t0 = Instant::now();
        for _ in 0..10_000 {
            q.q_values_batch(std::hint::black_box(&o), 1, &mut out)?;
        }
        let burn1 = t0.elapsed().as_secs_f64() / 10_000.0;
        println!("  single-observation greedy action: {:.2} µs (plain loop on the host weights); burn batch-1 forward: {:.2} µs  [{acc}]", plain * 1e6, burn1 * 1e6);
    }
    Ok(())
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
            "--speed" => return speed(),
            kv if kv.contains('=') => {
                let (k, v) = kv.split_once('=').unwrap();
                overrides.push((k.to_string(), v.to_string()));
            }
            other => {
                return Err(
                    format!("unknown argument {other}; use --env ID, --seeds 0,1, --json, key=value").into()
                )
            }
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
            let (t0, c0) = (Instant::now(), cpu_seconds());
            dqn.train(|_| {})?;
            let wall = t0.elapsed().as_secs_f64();
            let cpu = match (c0, cpu_seconds()) {
                (Some(a), Some(b)) => b - a,
                _ => wall,
            };
            let mut eval_env = mimic::envs::make(env_id)?;
            let eval = dqn.evaluate(eval_env.as_mut(), 20, 10_000 + seed)?;
            let sps = dqn.timesteps() as f64 / wall;
            if json {
                println!(
                    "{{\"env\":\"{env_id}\",\"seed\":{seed},\"wall_s\":{wall:.3},\"cpu_s\":{cpu:.3},\"timesteps\":{},\"steps_per_s\":{sps:.1},\"updates\":{},\"mean_return\":{:.3},\"std_return\":{:.3}}}",
                    dqn.timesteps(),
                    dqn.updates(),
                    eval.mean_return,
                    eval.std_return
                );
            } else {
                println!(
                    "{env_id:<15} seed {seed}: {wall:7.1} s wall, {cpu:7.1} s CPU, {sps:7.0} env steps/s (wall), {:6} gradient steps, eval {:8.2} ± {:6.2}",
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
            println!(
                "| {env} | {} | {m:.1} ± {s:.1} ({}) | {th} | {ok}/{} |",
                f.len(),
                each.join(", "),
                f.len()
            );
        }
    }
    Ok(())
}
