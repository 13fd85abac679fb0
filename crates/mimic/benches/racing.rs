//! Racing-v0 speed: lidar control steps/s, 64×64 camera frames/s and the forward camera's frames/s
//! (64×64 and 160×80; issue 26's goals ≥ 50k and ≥ 15k) on one core, and the MPPI
//! expert's decision time (1,000 samples, 2 s horizon) on the rayon pool.
//! `cargo bench -p mimic --bench racing` (`RAYON_NUM_THREADS=2` for the 2-core figure).
//! Issue 12's goals: ≥ 200k lidar steps/s, ≥ 50k camera frames/s, MPPI ≤ 10 ms on 2 cores, and the
//! learned policy acting ≥ 1,000× faster than the expert (`racing_policy`: one decision of the
//! experiment's lidar MLP, its camera CNN and the small camera CNN of docs/racing.md, untrained
//! weights of the same shapes).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use mimic::env::{Action, Env};
use mimic::envs::make_with;
use mimic::envs::racing::racing_env;
use mimic::envs::racing::sensors;
use mimic::experts::{Expert, RacingMppiConfig, RacingMppiExpert};

const STEPS: usize = 1_000;

/// A gentle weave that stays on the oval for a while (resets when it leaves).
fn weave() -> Vec<Action> {
    (0..STEPS).map(|k| Action::continuous(&[(k as f32 * 0.05).sin() * 0.3, 0.2])).collect()
}

fn lidar_steps(c: &mut Criterion) {
    let mut g = c.benchmark_group("racing");
    g.throughput(Throughput::Elements(STEPS as u64));
    for kw in ["obs=lidar", "obs=lidar,beams=64", "obs=camera,camera=64"] {
        let mut env = make_with("Racing-v0", &kw.parse().unwrap()).unwrap();
        let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
        env.reset(Some(0), &mut obs).unwrap();
        let acts = weave();
        g.bench_function(format!("step {kw}"), |b| {
            b.iter(|| {
                for a in &acts {
                    if env.step(a, &mut obs).unwrap().done() {
                        env.reset(None, &mut obs).unwrap();
                    }
                }
            })
        });
    }
    // The camera frame alone (64×64), from poses along the track.
    let env = make_with("Racing-v0", &"obs=camera,camera=64".parse().unwrap()).unwrap();
    let track = racing_env(&*env).unwrap().track().clone();
    let poses: Vec<([f64; 2], f64)> = (0..STEPS).map(|k| track.at(k as f64 * 0.037)).collect();
    let mut img = vec![0.0f32; 64 * 64];
    g.bench_function("camera 64x64 frame", |b| {
        b.iter(|| {
            for (p, h) in &poses {
                sensors::camera(track.raster(), p[0], p[1], *h, 6.0, 64, &mut img);
            }
        })
    });
    // The forward camera's frame alone, 64×64 and Pan et al.'s 160×80, from the same poses.
    for (w, h) in [(64, 64), (160, 80)] {
        let kw = format!("obs=camera_fwd,camera_fwd={w}x{h}");
        let env = make_with("Racing-v0", &kw.parse().unwrap()).unwrap();
        let cam = racing_env(&*env).unwrap().config().camera_fwd;
        let mut img = vec![0.0f32; w * h];
        g.bench_function(format!("camera_fwd {w}x{h} frame"), |b| {
            b.iter(|| {
                for (p, yaw) in &poses {
                    sensors::camera_fwd(track.raster(), p[0], p[1], *yaw, &cam, &mut img);
                }
            })
        });
    }
    g.finish();
}

fn mppi(c: &mut Criterion) {
    let mut g = c.benchmark_group("racing_mppi");
    g.sample_size(20);
    let mut env = make_with("Racing-v0", &"track=circuit".parse().unwrap()).unwrap();
    let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
    env.reset(Some(0), &mut obs).unwrap();
    // Drive 2 s so the car is at speed, then time decisions from that state.
    let mut expert = RacingMppiExpert::new(RacingMppiConfig::default(), &*env).unwrap();
    let mut rng = mimic::rng::split(0, "bench");
    for _ in 0..40 {
        let a = expert.label(&*env, &obs, &mut rng).unwrap();
        env.step(&a, &mut obs).unwrap();
    }
    for substeps in [Some(2), None] {
        let cfg = RacingMppiConfig { substeps, ..RacingMppiConfig::default() };
        let mut expert = RacingMppiExpert::new(cfg, &*env).unwrap();
        let name =
            format!("decision K=1000 H=40 substeps={}", substeps.map_or("5 (env)".into(), |s| s.to_string()));
        g.bench_function(name, |b| b.iter(|| expert.label(&*env, &obs, &mut rng).unwrap()));
    }
    g.finish();
}

fn policy_act(c: &mut Criterion) {
    use mimic::nn::ConvLayerSpec;
    use mimic::policy::{LearnedPolicy, Loss, PolicyClass};
    let mut g = c.benchmark_group("racing_policy");
    // The small camera CNN of docs/racing.md's probe (`--conv 8x4s4,16x3s2`).
    let small = PolicyClass::Cnn {
        image: [1, 32, 32],
        conv: vec![
            ConvLayerSpec { channels: 8, kernel: 4, stride: 4, padding: 0, pool: 0 },
            ConvLayerSpec { channels: 16, kernel: 3, stride: 2, padding: 0, pool: 0 },
        ],
        hidden: vec![64],
    };
    for (name, kw, class) in [
        ("lidar mlp32", "track=circuit,obs=lidar", PolicyClass::mlp32()),
        ("camera cnn 16-32", "track=circuit,obs=camera", PolicyClass::camera_cnn(32)),
        ("camera cnn 8x4s4-16x3s2", "track=circuit,obs=camera", small),
    ] {
        let mut env = make_with("Racing-v0", &kw.parse().unwrap()).unwrap();
        let spec = env.spec().clone();
        let mut obs = vec![0.0f32; spec.observation_space.flat_dim()];
        env.reset(Some(0), &mut obs).unwrap();
        let mut pi = LearnedPolicy::new(
            class,
            Loss::Mse,
            &spec.observation_space,
            &spec.action_space,
            &mut mimic::rng::split(0, "bench"),
        )
        .unwrap();
        g.bench_function(format!("act {name} ({kw})"), |b| {
            b.iter(|| pi.act_mode(std::hint::black_box(&obs)))
        });
    }
    g.finish();
}

criterion_group!(benches, lidar_steps, mppi, policy_act);
criterion_main!(benches);
