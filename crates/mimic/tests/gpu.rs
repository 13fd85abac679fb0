//! Issue 11 item 4: the CNN, DQN and FQI train on a GPU, resident there.
//!
//! Built only with `--features cuda` (or `wgpu`): `cargo test --release -p mimic --features wgpu
//! --test integration gpu::`. It runs the same small CNN (16×16 image plus a 2-number vector, conv 8 and 16
//! filters 3×3 stride 2, one hidden layer of 32) on the device and on the CPU: the device gradient
//! must equal the CPU's (relative 1e-3: the device sums in its own order), and 60 Adam steps on
//! the device, with the parameters and moments resident there, must halve the loss of a learnable
//! target and end where the CPU's host passes end. Without those features the file holds no test
//! (the default build and CI have no GPU path); with them, a machine without a usable device
//! fails, with the backend's message: asking for the GPU test and getting none is not a pass.

#![cfg(any(feature = "cuda", feature = "wgpu"))]

use mimic::nn::{
    Activation, Cnn, CnnSpec, ComputeDevice, ConvLayerSpec, Loss, Model, OptimizerConfig, Targets,
};
use mimic::nn::Regressor;

fn spec() -> CnnSpec {
    let conv = |channels| ConvLayerSpec { channels, kernel: 3, stride: 2, padding: 0, pool: 0 };
    CnnSpec {
        image: [1, 16, 16],
        conv: vec![conv(8), conv(16)],
        vector: 2,
        hidden: vec![32],
        output: 2,
        activation: Activation::Tanh,
    }
}

/// A batch whose targets are smooth functions of the image and the vector.
fn batch(n: usize) -> (Vec<f32>, Vec<f32>) {
    let d = 16 * 16 + 2;
    let x: Vec<f32> = (0..n * d).map(|i| (((i * 7919) % 257) as f32 / 257.0) - 0.5).collect();
    let y: Vec<f32> = x
        .chunks_exact(d)
        .flat_map(|r| {
            let left: f32 = r[..128].iter().sum::<f32>() / 128.0;
            [left * 4.0, r[d - 1] - r[d - 2]]
        })
        .collect();
    (x, y)
}

#[allow(dead_code)]
fn run_on(device: ComputeDevice) -> Result<(), String> {
    let n = 32;
    let (x, y) = batch(n);
    let cpu = Cnn::new(spec(), &mut mimic::rng::split(0, "gpu-test")).map_err(|e| e.to_string())?;
    let mut dev = cpu.clone();
    dev.set_device(device).map_err(|e| e.to_string())?;
    let t = Targets::Values(&y);
    let (mut g_cpu, mut g_dev) = (vec![0.0; cpu.params().len()], vec![0.0; cpu.params().len()]);
    let l_cpu = cpu.loss_grad(&x, n, &t, Loss::Mse, &mut g_cpu).map_err(|e| e.to_string())?.loss;
    let l_dev = dev.loss_grad(&x, n, &t, Loss::Mse, &mut g_dev).map_err(|e| e.to_string())?.loss;
    assert!((l_cpu - l_dev).abs() <= 1e-3 * (1.0 + l_cpu.abs()), "loss: CPU {l_cpu}, {device:?} {l_dev}");
    for (j, (a, b)) in g_cpu.iter().zip(&g_dev).enumerate() {
        assert!((a - b).abs() <= 1e-4 + 1e-3 * a.abs(), "θ{j}: CPU {a}, {device:?} {b}");
    }
    // Training on the device keeps the parameters and Adam's moments there between steps (only
    // the batch goes up, the new weights come back for acting): the same 60 steps on the CPU's
    // host passes must end at the same parameters, to the device's summation order.
    let mut reg = Regressor::new(dev, Loss::Mse, OptimizerConfig::adam(), 3e-3).map_err(|e| e.to_string())?;
    let mut host =
        Regressor::new(cpu, Loss::Mse, OptimizerConfig::adam(), 3e-3).map_err(|e| e.to_string())?;
    let first = reg.train_step(&x, n, &t).map_err(|e| e.to_string())?.loss;
    host.train_step(&x, n, &t).map_err(|e| e.to_string())?;
    assert!(reg.is_resident(), "θ not resident: {device:?} did not keep the parameters between steps");
    let mut last = first;
    for _ in 0..60 {
        last = reg.train_step(&x, n, &t).map_err(|e| e.to_string())?.loss;
        host.train_step(&x, n, &t).map_err(|e| e.to_string())?;
    }
    for (j, (a, b)) in host.model().params().iter().zip(reg.model().params()).enumerate() {
        assert!((a - b).abs() <= 1e-3 * (1.0 + a.abs()), "θ{j} after 61 steps: CPU {a}, {device:?} {b}");
    }
    eprintln!(
        "CNN on {device:?}: loss {first:.4} -> {last:.4} after 60 Adam steps with the parameters resident \
         on the device; gradient and final parameters = CPU's"
    );
    assert!(last < 0.5 * first, "{device:?}: loss {first} -> {last}");
    Ok(())
}

#[test]
fn cnn_trains_on_the_gpu_where_one_is_present() {
    #[cfg(any(feature = "cuda", feature = "wgpu"))]
    {
        let device = if cfg!(feature = "cuda") { ComputeDevice::Cuda } else { ComputeDevice::Wgpu };
        run_on_device("GPU test", device, || run_on(device));
    }
}

/// Runs one device check: an error or a panic is a failure, never a skip. This file is built
/// only with the `cuda` or `wgpu` feature, that is, when the person running it asked for the
/// device, so a missing device or driver fails with the backend's own message.
#[allow(dead_code)]
fn run_on_device(what: &str, device: ComputeDevice, check: impl FnOnce() -> Result<(), String>) {
    if let Err(e) = check() {
        panic!("{what} failed on {device:?}: {e}");
    }
}

/// DQN with `device` set trains its online Q-network resident on the device: a short CartPole run
/// (zoo preset, 3,000 env steps, the first 1,000 of them before learning starts) on the
/// device ends with parameters that moved, stayed resident, and a checkpoint whose Adam moments
/// were read back from the device. Skips as the CNN test does.
#[test]
fn dqn_trains_on_the_gpu_where_one_is_present() {
    #[cfg(any(feature = "cuda", feature = "wgpu"))]
    {
        use mimic::algos::dqn::{Dqn, DqnConfig};
        use mimic::envs::make;
        let device = if cfg!(feature = "cuda") { ComputeDevice::Cuda } else { ComputeDevice::Wgpu };
        let run = || -> Result<(), String> {
            let cfg = DqnConfig {
                total_timesteps: 3000,
                device,
                ..DqnConfig::preset("zoo", "CartPole-v1").map_err(|e| e.to_string())?
            };
            let copies = (0..cfg.n_envs)
                .map(|_| make("CartPole-v1"))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| e.to_string())?;
            let mut dqn = Dqn::new(cfg, copies).map_err(|e| e.to_string())?;
            let before = dqn.q_network().model().params().to_vec();
            dqn.train(|_| {}).map_err(|e| e.to_string())?;
            let reg = dqn.q_network().regressor();
            assert!(reg.is_resident(), "θ not resident: DQN on {device:?}");
            let after = reg.model().params();
            let moved = before.iter().zip(after).filter(|(a, b)| a != b).count();
            assert!(moved > before.len() / 2, "θ barely moved on {device:?}: {moved} of {}", before.len());
            let st = reg.optimizer_state().map_err(|e| e.to_string())?;
            assert!(
                st.step > 0 && st.v.iter().any(|&v| v > 0.0),
                "θ: no Adam state came back from {device:?}"
            );
            dqn.checkpoint().map_err(|e| e.to_string())?;
            eprintln!(
                "DQN on {device:?}: {} updates resident on the device, {moved} of {} parameters moved",
                st.step,
                before.len()
            );
            Ok(())
        };
        run_on_device("GPU DQN test", device, run);
    }
}

/// Fitted Q-iteration's network with `device` set: three iterations on 2,000 random CartPole
/// transitions fit resident on the device (each epoch's minibatch steps there, the `max_a Q` over
/// the batch on the resident parameters) and end at the host run's Q-values to the device's
/// rounding (2e-3 relative: the gradients differ only in summation order).
#[test]
fn fqi_fits_on_the_gpu_where_one_is_present() {
    #[cfg(any(feature = "cuda", feature = "wgpu"))]
    {
        use mimic::algos::fqi::{collect_transitions, fitted_q_iteration, FqiConfig};
        use mimic::nn::QNetwork;
        use mimic::nn::FitConfig;
        let device = if cfg!(feature = "cuda") { ComputeDevice::Cuda } else { ComputeDevice::Wgpu };
        let run = || -> Result<(), String> {
            let mut env = mimic::envs::make("CartPole-v1").map_err(|e| e.to_string())?;
            let space = env.spec().action_space.clone();
            let data = collect_transitions(
                env.as_mut(),
                &mut mimic::policy::RandomPolicy::new(space),
                2000,
                0,
                &mut mimic::rng::split(0, "collect"),
            )
            .map_err(|e| e.to_string())?;
            let fit = FitConfig { epochs: 3, batch_size: 256, learning_rate: 1e-3, ..FitConfig::default() };
            let mut qs = Vec::new();
            for dev in [ComputeDevice::Flex, device] {
                let cfg = FqiConfig { iterations: 3, fit: fit.clone(), device: dev, ..FqiConfig::default() };
                let spec = env.spec().clone();
                let mut q =
                    cfg.q_network(&spec, &mut mimic::rng::split(0, "init")).map_err(|e| e.to_string())?;
                fitted_q_iteration(&mut q, &data, &cfg, &mut mimic::rng::split(0, "fit"), |_| {})
                    .map_err(|e| e.to_string())?;
                assert!(
                    q.regressor().is_resident() == (dev != ComputeDevice::Flex),
                    "θ: residency on {dev:?}"
                );
                let mut out = Vec::new();
                q.q_values_batch(&data.obs, data.len(), &mut out).map_err(|e| e.to_string())?;
                qs.push(out);
            }
            for (j, (a, b)) in qs[0].iter().zip(&qs[1]).enumerate() {
                assert!((a - b).abs() <= 2e-3 * (1.0 + a.abs()), "θ Q[{j}]: CPU {a}, {device:?} {b}");
            }
            eprintln!("FQI on {device:?}: 3 iterations resident on the device; Q over the batch = CPU's");
            Ok(())
        };
        run_on_device("GPU FQI test", device, run);
    }
}
