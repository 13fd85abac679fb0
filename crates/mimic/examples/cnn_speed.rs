//! The CNN's CPU passes against burn's (docs/nn.md): one train pass (forward + backward, batch 64)
//! through the host pass (im2col + gemm) and through burn's `conv2d` with autodiff, and one
//! observation's forward, for issue 11's benchmark CNN (64×64, conv 16/32 3×3 stride 2, FC 128)
//! and the racing camera learner (32×32 plus 3 speeds, conv 16/32, FC 64).
//!
//! `RAYON_NUM_THREADS=1 cargo run --release -p mimic --features gpu --example cnn_speed`

use mimic::nn::*;
use std::time::Instant;

fn main() {
    let conv = |channels| ConvLayerSpec { channels, kernel: 3, stride: 2, padding: 0, pool: 0 };
    for (name, side, hidden, vector) in
        [("bench64", 64usize, vec![128usize], 0usize), ("camera32", 32, vec![64], 3)]
    {
        let spec = CnnSpec {
            image: [1, side, side],
            conv: vec![conv(16), conv(32)],
            vector,
            hidden,
            output: 2,
            activation: Activation::Tanh,
        };
        let m = Cnn::new(spec, &mut mimic::rng::split(0, "init")).unwrap();
        let n = 64;
        let d = m.input_dim();
        let x: Vec<f32> = (0..n * d).map(|i| ((i * 7919) % 256) as f32 / 255.0).collect();
        let mut grad = vec![0.0; m.params().len()];
        let mut head = |o: &[f32], d: &mut [f32]| {
            d.iter_mut().zip(o).for_each(|(d, o)| *d = *o);
            1.0
        };
        let reps = 30;
        for _ in 0..3 {
            m.grad_with(&x, n, &mut head, &mut grad).unwrap();
        }
        let t = Instant::now();
        for _ in 0..reps {
            m.grad_with(&x, n, &mut head, &mut grad).unwrap();
        }
        let h = t.elapsed().as_secs_f64() / reps as f64;
        let t = Instant::now();
        for _ in 0..reps {
            m.layout().grad_with_burn(ComputeDevice::Flex, m.params(), &x, n, &mut head, &mut grad).unwrap();
        }
        let b = t.elapsed().as_secs_f64() / reps as f64;
        let t = Instant::now();
        let mut out = [0.0f32; 2];
        for _ in 0..1000 {
            m.predict_one(&x[..d], &mut out);
        }
        let a = t.elapsed().as_secs_f64() / 1000.0;
        println!("{name}: grad host {:.2} ms, burn {:.2} ms; act one {:.1} us", h * 1e3, b * 1e3, a * 1e6);
    }
}
