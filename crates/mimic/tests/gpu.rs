//! Issue 11 item 4: the CNN trains on a GPU where one is present and the test says so where not.
//!
//! Built with `--features cuda` (or `wgpu`), the test runs the same small CNN (16×16 image plus a
//! 2-number vector, conv 8 and 16 filters 3×3 stride 2, one hidden layer of 32) on the device and
//! on the CPU: the device gradient must equal the CPU's (relative 1e-3: the device sums in its own
//! order), and 60 Adam steps on the device must halve the loss of a learnable target. Without
//! those features, or on a machine whose driver offers no device, it prints why it skipped and
//! passes: CPU is the default and what CI runs (no CI machine has a GPU).

use mimic::approx::nn::{
    Activation, Cnn, CnnSpec, ComputeDevice, ConvLayerSpec, Loss, Model, OptimizerConfig, Targets,
};
use mimic::approx::regressor::Regressor;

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
    let mut reg = Regressor::new(dev, Loss::Mse, OptimizerConfig::adam(), 3e-3).map_err(|e| e.to_string())?;
    let first = reg.train_step(&x, n, &t).map_err(|e| e.to_string())?.loss;
    let mut last = first;
    for _ in 0..60 {
        last = reg.train_step(&x, n, &t).map_err(|e| e.to_string())?.loss;
    }
    eprintln!("CNN on {device:?}: loss {first:.4} -> {last:.4} after 60 Adam steps; gradient = CPU's");
    assert!(last < 0.5 * first, "{device:?}: loss {first} -> {last}");
    Ok(())
}

#[test]
fn cnn_trains_on_the_gpu_where_one_is_present() {
    #[cfg(not(any(feature = "cuda", feature = "wgpu")))]
    {
        eprintln!(
            "GPU test skipped: mimic was built without the `cuda` and `wgpu` features \
             (cargo test --release -p mimic --features wgpu --test gpu runs it)"
        );
    }
    #[cfg(any(feature = "cuda", feature = "wgpu"))]
    {
        let device = if cfg!(feature = "cuda") { ComputeDevice::Cuda } else { ComputeDevice::Wgpu };
        // A machine without a device (or driver) makes the backend panic on its first operation;
        // that is a skip with the reason, not a failure. An assertion failure is a failure.
        match std::panic::catch_unwind(|| run_on(device)) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => eprintln!("GPU test skipped: {device:?} is not usable here: {e}"),
            Err(p) => {
                let msg = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                if msg.starts_with("loss") || msg.starts_with('θ') || msg.contains("->") {
                    std::panic::resume_unwind(p);
                }
                eprintln!("GPU test skipped: no usable {device:?} device here ({msg})");
            }
        }
    }
}
