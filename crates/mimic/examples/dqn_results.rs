//! The DQN results table: the rl-baselines3-zoo preset on CartPole-v1 (50k steps), Acrobot-v1
//! (100k) and MountainCar-v0 (120k), several seeds, greedy evaluation over 20 episodes.
//!
//! ```text
//! cargo run --release -p mimic --example dqn_results -- [--env ID]... [--seeds 0,1,2,3,4] [--preset zoo|cleanrl|sb3] [--untuned] [--json] [key=value ...]
//! cargo run --release -p mimic --example dqn_results -- --speed
//! ```
//! `--speed` times one DQN gradient step (batch 64, 4-256-256-2, Adam, Huber, clipping, target
//! forward included) and single-observation action selection, and prints the achieved FLOP/s
//! against the FLOP/s that the same matrix library (burn-flex's gemm) reaches on one large
//! 1024×1024 product on this core: the practical peak that bounds any speed-up from arithmetic.
//! Run it with `RAYON_NUM_THREADS=1` for one core.
//!
//! Each run evaluates greedily every `eval_freq` steps (the preset's: 2,500 steps for CartPole, 10,000 otherwise; 20 episodes)
//! on the run's selection episodes and keeps the best network, as SB3's `EvalCallback` keeps
//! `best_model.zip`. At the end the final and the best network are both evaluated on the run's
//! first 20 report episodes (`mimic::seeds`, as `mimic train dqn` does), which no periodic
//! evaluation used. The CartPole preset's `eval_freq` of 2,500 was tuned on the episodes then used
//! for reports (see `DqnConfig::cartpole_zoo`); `--untuned` also runs every zoo CartPole seed with
//! the default `eval_freq` 10,000 and prints those rows beside the tuned ones. Prints one line per run (wall
//! time, env steps/s, gradient steps, both returns) and a mean ± std table per env and network,
//! with the issue's threshold and how many seeds reached it. `--json` prints one JSON object per
//! run instead (for bench/sb3_dqn.py).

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
    use mimic::nn::{
        Activation, Loss, Mlp, MlpSpec, Model, ObsEncoder, OptimizerConfig, QNet, QNetwork,
    };
    use mimic::nn::Regressor;
    // The practical peak: one large product through the same library.
    let peak = {
        let n = 1024;
        let a: Vec<f32> = (0..n * n).map(|i| ((i * 31) % 97) as f32 / 97.0).collect();
        let mut c = vec![0.0f32; n * n];
        mimic::nn::square_product(n, &a, &a, &mut c);
        // The practical peak is the best of 20 products (a VM's neighbours only ever slow one
        // down; a mean of 10 moved by 20% between runs a minute apart).
        let reps = 20;
        let mut per = f64::INFINITY;
        for _ in 0..reps {
            let t0 = Instant::now();
            mimic::nn::square_product(n, &a, &a, &mut c);
            std::hint::black_box(&c);
            per = per.min(t0.elapsed().as_secs_f64());
        }
        let gflops = 2.0 * (n * n * n) as f64 / per / 1e9;
        println!(
            "reference: 1024×1024×1024 f32 matmul through gemm (the host passes' call): {:.1} ms, {gflops:.1} GFLOP/s (wall, best of {reps})",
            per * 1e3
        );
        gflops * 1e9
    };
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
            "DQN gradient step, batch {b}, 4-{}-2: {:.3} ms, {:.1} MFLOP, {:.2} GFLOP/s ({:.0}% of the large-matmul rate)",
            hidden.iter().map(|h| h.to_string()).collect::<Vec<_>>().join("-"),
            per * 1e3,
            flops / 1e6,
            flops / per / 1e9,
            100.0 * flops / per / peak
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
    mimic::nn::keep_freed_memory();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut envs = Vec::new();
    let mut seeds: Vec<u64> = (0..5).collect();
    let mut json = false;
    let mut preset = "zoo".to_string();
    let mut overrides = Vec::new();
    let mut untuned = false;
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
            "--untuned" => untuned = true,
            "--preset" => {
                preset = args[i + 1].clone();
                i += 1;
            }
            "--speed" => return speed(),
            kv if kv.contains('=') => {
                let (k, v) = kv.split_once('=').unwrap();
                overrides.push((k.to_string(), v.to_string()));
            }
            other => {
                return Err(format!(
                    "unknown argument {other}; use --env ID, --seeds 0,1, --preset P, --untuned, --json, key=value"
                )
                .into())
            }
        }
        i += 1;
    }
    if envs.is_empty() {
        envs = vec!["CartPole-v1".into(), "Acrobot-v1".into(), "MountainCar-v0".into()];
    }
    // (env, label, extra overrides): the preset as it is, and with --untuned the zoo CartPole
    // preset at the default eval_freq (the setting before it was tuned).
    let mut variants: Vec<(String, String, Vec<(String, String)>)> = Vec::new();
    for env_id in &envs {
        variants.push((env_id.clone(), String::new(), Vec::new()));
        if untuned && preset == "zoo" && env_id == "CartPole-v1" {
            let e = DqnConfig::default().eval_freq;
            variants.push((
                env_id.clone(),
                format!(" (untuned: eval_freq {e})"),
                vec![("eval_freq".into(), e.to_string())],
            ));
        }
    }
    let mut table = Vec::new();
    for (env_id, label, extra) in &variants {
        let mut finals = Vec::new();
        for &seed in &seeds {
            let mut o = overrides.clone();
            o.extend(extra.iter().cloned());
            o.push(("seed".into(), seed.to_string()));
            let cfg = DqnConfig::preset(&preset, env_id)?.with_overrides(&o)?;
            let copies = (0..cfg.n_envs).map(|_| mimic::envs::make(env_id)).collect::<Result<Vec<_>, _>>()?;
            let mut dqn = Dqn::new(cfg.clone(), copies)?;
            // Periodic greedy evaluations (eval_freq, n_eval_episodes of the config) keep the best
            // network, as SB3's EvalCallback does; they count in the wall time.
            if cfg.eval_freq > 0 {
                dqn.set_eval_env(mimic::envs::make(env_id)?);
            }
            let (t0, c0) = (Instant::now(), cpu_seconds());
            dqn.train(|_| {})?;
            let wall = t0.elapsed().as_secs_f64();
            let cpu = match (c0, cpu_seconds()) {
                (Some(a), Some(b)) => b - a,
                _ => wall,
            };
            // Final evaluation on the run's report episodes, which the periodic evaluations (on the
            // selection episodes) did not see; the CLI's report.
            let mut eval_env = mimic::envs::make(env_id)?;
            let report = mimic::eval::EvalEpisodes::of(
                &mimic::seeds::EpisodeSeeds::new(seed)?,
                mimic::seeds::Purpose::Report,
                20,
            )?;
            let eval = dqn.evaluate(eval_env.as_mut(), 20, mimic::seeds::Purpose::Report)?;
            let best = match (dqn.best_eval(), dqn.best_q_network()) {
                (Some(b), Some(q)) => {
                    let e = mimic::algos::dqn::evaluate_greedy(&q, eval_env.as_mut(), report, 0)?;
                    (b.timestep, e.mean_return, e.std_return)
                }
                _ => (0, f64::NAN, f64::NAN),
            };
            let sps = dqn.timesteps() as f64 / wall;
            if json {
                println!(
                    "{{\"env\":\"{env_id}\",\"eval_freq\":{},\"seed\":{seed},\"wall_s\":{wall:.3},\"cpu_s\":{cpu:.3},\"timesteps\":{},\"steps_per_s\":{sps:.1},\"updates\":{},\"mean_return\":{:.3},\"std_return\":{:.3},\"best_step\":{},\"best_return\":{:.3},\"best_std\":{:.3}}}",
                    cfg.eval_freq,
                    dqn.timesteps(),
                    dqn.updates(),
                    eval.mean_return,
                    eval.std_return,
                    best.0,
                    best.1,
                    best.2
                );
            } else {
                println!(
                    "{env_id:<15}{label} seed {seed}: {wall:7.1} s wall, {cpu:7.1} s CPU, {sps:7.0} env steps/s (wall), {:6} gradient steps, final {:8.2} ± {:6.2}, best (step {:6}) {:8.2} ± {:6.2}",
                    dqn.updates(),
                    eval.mean_return,
                    eval.std_return,
                    best.0,
                    best.1,
                    best.2
                );
            }
            finals.push((eval.mean_return, best.1));
        }
        table.push((format!("{env_id}{label}"), env_id.clone(), finals));
    }
    if !json {
        println!("\n| env | network | seeds | mean ± std over seeds of the mean return on 20 report episodes | threshold | seeds ≥ threshold |");
        println!("| --- | --- | --- | --- | --- | --- |");
        for (row, env, runs) in &table {
            for (which, pick) in [("final", 0usize), ("best", 1)] {
                let f: Vec<f64> = runs.iter().map(|r| if pick == 0 { r.0 } else { r.1 }).collect();
                let m = f.iter().sum::<f64>() / f.len() as f64;
                let s = (f.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / f.len() as f64).sqrt();
                let th = threshold(env);
                let ok = f.iter().filter(|&&x| x >= th).count();
                let each: Vec<String> = f.iter().map(|x| format!("{x:.1}")).collect();
                println!(
                    "| {row} | {which} | {} | {m:.1} ± {s:.1} ({}) | {th} | {ok}/{} |",
                    f.len(),
                    each.join(", "),
                    f.len()
                );
            }
        }
    }
    Ok(())
}
