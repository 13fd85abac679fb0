//! Neural-network speed (issue 11's table; the PyTorch side is `bench/torch_nn.py`, same shapes):
//! a supervised Adam step (forward, MSE, backward, Adam) on 4-256-256-2 at batch 64 and on
//! 4-64-64-2 at batch 32, the same step through burn's autodiff (the accelerator path, for
//! comparison; with `--features gpu`), one DQN gradient step (batch 64, Adam, Huber, clipping, target forward) and
//! single-observation action selection on a CartPole-sized network (4 inputs, 2 actions).
//! Results and the machine they came from: `docs/nn.md`.
//!
//! `cargo bench -p mimic --bench nn`. Throughput is reported in FLOP (2 per multiply-add; the
//! gradient step counts the target-network forward, the online forward and backward ≈ 2× forward),
//! so criterion's "elem/s" is FLOP/s. The first group, `reference_matmul`, is what the same matrix
//! library (the `gemm` crate the host passes call, one thread; burn-flex's matmul calls it too) reaches on one
//! 1024³ product on this core: issue 11's "matmul rate", measured in the same run as the steps
//! so that their ratio (docs/nn.md) comes from one run of one machine.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use mimic::nn::{
    Activation, Cnn, CnnSpec, ConvLayerSpec, Loss, Mlp, MlpSpec, Model, ObsEncoder, OptimizerConfig, QNet,
    QNetwork, Targets,
};
use mimic::nn::Regressor;

fn net(hidden: Vec<usize>) -> QNet<Mlp> {
    let spec = MlpSpec { input: 4, hidden, output: 2, activation: Activation::Relu };
    let m = Mlp::new(spec, &mut mimic::rng::split(0, "init")).unwrap();
    let mut reg = Regressor::new(m, Loss::Huber, OptimizerConfig::adam(), 1e-3).unwrap();
    reg.set_max_grad_norm(Some(10.0)).unwrap();
    QNet::new(ObsEncoder::Identity { dim: 4 }, reg).unwrap()
}

fn bench(c: &mut Criterion) {
    // As the `mimic` binary does at start-up (see `keep_freed_memory`): measure what users run.
    mimic::nn::keep_freed_memory();
    let b = 64;
    let obs: Vec<f32> = (0..b * 4).map(|i| ((i * 7919) % 200) as f32 / 100.0 - 1.0).collect();
    let actions: Vec<usize> = (0..b).map(|i| i % 2).collect();
    let targets: Vec<f32> = (0..b).map(|i| (i % 5) as f32).collect();

    let mut g = c.benchmark_group("reference_matmul");
    {
        // The `gemm` crate itself (what the host passes call, and what burn-flex's matmul calls),
        // one thread, as the host passes run it.
        let n = 1024;
        let a: Vec<f32> = (0..n * n).map(|i| ((i * 31) % 97) as f32 / 97.0).collect();
        let mut out = vec![0.0f32; n * n];
        g.throughput(Throughput::Elements(2 * (n * n * n) as u64));
        g.sample_size(20);
        g.bench_function("1024x1024x1024", |bch| {
            bch.iter(|| {
                mimic::nn::square_product(n, &a, &a, &mut out);
                out[0]
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("train_step_mse_adam");
    for (hidden, n) in [(vec![256, 256], 64usize), (vec![64, 64], 32)] {
        let spec = MlpSpec { input: 4, hidden: hidden.clone(), output: 2, activation: Activation::Relu };
        let m = Mlp::new(spec, &mut mimic::rng::split(0, "init")).unwrap();
        let fwd = m.mlp_spec().forward_flops() as u64;
        let mut reg = Regressor::new(m, Loss::Mse, OptimizerConfig::adam(), 1e-3).unwrap();
        let y: Vec<f32> = (0..n * 2).map(|i| (i % 3) as f32).collect();
        let x = &obs[..n * 4];
        g.throughput(Throughput::Elements(fwd * n as u64 * 3));
        g.bench_function(BenchmarkId::new(format!("batch{n}"), format!("{hidden:?}")), |bch| {
            bch.iter(|| reg.train_step(x, n, &Targets::Values(&y)).unwrap())
        });
        if hidden[0] == 256 {
            // The same step late in a run: past step 17,320 Adam's √(1 − β₂ᵗ) is exactly 1 in f32
            // and its division is skipped (optim.rs); most steps of a long run (DQN's zoo presets
            // take 25k–60k updates) are of this kind. The steps are really taken, not faked.
            let spec = MlpSpec { input: 4, hidden: hidden.clone(), output: 2, activation: Activation::Relu };
            let m = Mlp::new(spec, &mut mimic::rng::split(0, "init")).unwrap();
            let mut late = Regressor::new(m, Loss::Mse, OptimizerConfig::adam(), 1e-3).unwrap();
            while late.optimizer_state().unwrap().step < 17_400 {
                late.train_step(x, n, &Targets::Values(&y)).unwrap();
            }
            g.bench_function(
                BenchmarkId::new(format!("batch{n}_after_17400_steps"), format!("{hidden:?}")),
                |bch| bch.iter(|| late.train_step(x, n, &Targets::Values(&y)).unwrap()),
            );
        }
        // The same forward + backward through burn's autodiff on the CPU (what every step cost
        // before the fused host pass; the cuda/wgpu path runs this code on the device). Needs the
        // `gpu` feature: `cargo bench -p mimic --features gpu --bench nn`.
        #[cfg(feature = "gpu")]
        {
            let m = reg.model().clone();
            let mut grad = vec![0.0; m.params().len()];
            g.bench_function(
                BenchmarkId::new(format!("burn_autodiff_batch{n}"), format!("{hidden:?}")),
                |bch| {
                    bch.iter(|| {
                        let mut head =
                            |o: &[f32], d: &mut [f32]| Loss::Mse.eval(o, n, 2, &Targets::Values(&y), d).0;
                        m.grad_with_burn(mimic::nn::ComputeDevice::Flex, x, n, &mut head, &mut grad)
                            .unwrap()
                    })
                },
            );
        }
    }
    g.finish();

    let mut g = c.benchmark_group("dqn_gradient_step");
    for hidden in [vec![256, 256], vec![64, 64]] {
        let mut q = net(hidden.clone());
        let target = q.model().clone();
        let fwd = q.model().mlp_spec().forward_flops() as u64;
        g.throughput(Throughput::Elements(fwd * b as u64 * 4));
        let mut next_q = Vec::new();
        g.bench_function(BenchmarkId::new("batch64", format!("{hidden:?}")), |bch| {
            bch.iter(|| {
                // target forward on s', then the online train step (forward + backward + Adam).
                target.predict(&obs, b, &mut next_q).unwrap();
                q.train_step(&obs, b, &actions, &targets).unwrap()
            })
        });
    }
    g.finish();

    // The CNN row of the table: 64×64×1, conv 16 3×3 stride 2, ReLU, conv 32 3×3 stride 2, ReLU,
    // flatten, FC 128 (ReLU), FC 2; batch 64, MSE, Adam (bench/torch_nn.py's `cnn`).
    let mut g = c.benchmark_group("cnn_64x64");
    let conv = |channels| ConvLayerSpec { channels, kernel: 3, stride: 2, padding: 0, pool: 0 };
    let spec = CnnSpec {
        image: [1, 64, 64],
        conv: vec![conv(16), conv(32)],
        vector: 0,
        hidden: vec![128],
        output: 2,
        activation: Activation::Relu,
    };
    let fwd = spec.forward_flops() as u64;
    let m = Cnn::new(spec, &mut mimic::rng::split(0, "init")).unwrap();
    let n = 64;
    let x: Vec<f32> = (0..n * 64 * 64).map(|i| ((i * 7919) % 256) as f32 / 255.0).collect();
    let y: Vec<f32> = (0..n * 2).map(|i| (i % 3) as f32).collect();
    let mut reg = Regressor::new(m, Loss::Mse, OptimizerConfig::adam(), 1e-3).unwrap();
    g.throughput(Throughput::Elements(fwd * n as u64 * 3));
    g.sample_size(20);
    g.bench_function("train_step_batch64", |bch| {
        bch.iter(|| reg.train_step(&x, n, &Targets::Values(&y)).unwrap())
    });
    let mut out = [0.0f32; 2];
    g.throughput(Throughput::Elements(fwd));
    g.bench_function("act_single_observation", |bch| {
        bch.iter(|| reg.model().predict_one(std::hint::black_box(&x[..64 * 64]), &mut out))
    });
    g.finish();

    let mut g = c.benchmark_group("act_single_observation");
    for hidden in [vec![256, 256], vec![64, 64]] {
        let q = net(hidden.clone());
        let o = [0.01f32, -0.2, 0.03, 0.1];
        g.bench_function(BenchmarkId::new("plain_loop", format!("{hidden:?}")), |bch| {
            bch.iter(|| q.greedy_action(std::hint::black_box(&o)))
        });
        let mut out = Vec::new();
        g.bench_function(BenchmarkId::new("host_batch1", format!("{hidden:?}")), |bch| {
            bch.iter(|| q.q_values_batch(std::hint::black_box(&o), 1, &mut out).unwrap())
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(std::time::Duration::from_secs(1)).measurement_time(std::time::Duration::from_secs(3));
    targets = bench
}
criterion_main!(benches);
