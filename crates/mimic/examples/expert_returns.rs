//! Measure an expert's mean return and its time per label on an env:
//! `cargo run --release --example expert_returns -- CartPole-v1 search:10 20`.

use mimic::env::Simulator;
use mimic::experts::{build_expert, ExpertSpec};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let id = args.get(1).map(String::as_str).unwrap_or("CartPole-v1");
    let spec: ExpertSpec = args.get(2).map(String::as_str).unwrap_or("search").parse()?;
    let episodes: u64 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(10);
    let mut env = mimic::envs::make(id)?;
    let mut expert = build_expert(&spec, &*env)?;
    let mut rng = mimic::rng::split(0, "expert");
    let mut obs = vec![0.0; env.spec().observation_space.flat_dim()];
    let mut returns = Vec::new();
    for ep in 0..episodes {
        env.reset(Some(ep), &mut obs)?;
        expert.reset();
        let mut ret = 0.0;
        loop {
            let a = expert.label(&*env as &dyn Simulator, &obs, &mut rng)?;
            let s = env.step(&a, &mut obs)?;
            ret += s.reward;
            if s.done() {
                break;
            }
        }
        println!("episode {ep}: return {ret:.2}");
        returns.push(ret);
    }
    let mean = returns.iter().sum::<f64>() / returns.len() as f64;
    let stats = expert.stats().unwrap_or_default();
    println!(
        "{id} {spec}: mean return {mean:.2} over {episodes} episodes; {:.1} µs per label",
        stats.mean_secs() * 1e6
    );
    Ok(())
}
