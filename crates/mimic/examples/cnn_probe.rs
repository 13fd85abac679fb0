use mimic::approx::nn::*;
use std::time::Instant;
fn main() {
    let conv = |channels| ConvLayerSpec { channels, kernel: 3, stride: 2, padding: 0, pool: 0 };
    let only = std::env::args().nth(1);
    for (name, convs, hidden) in [("full", vec![conv(16), conv(32)], vec![128]), ("conv1", vec![conv(16)], vec![]), ("noconv", vec![], vec![128])] {
        if only.as_deref().is_some_and(|o| o != name) { continue; }
        let spec = CnnSpec { image: [1, 64, 64], conv: convs, vector: 0, hidden, output: 2, activation: Activation::Relu };
        let m = Cnn::new(spec, &mut mimic::rng::split(0, "init")).unwrap();
        let n = 64;
        let x: Vec<f32> = (0..n * 64 * 64).map(|i| ((i * 7919) % 256) as f32 / 255.0).collect();
        let mut out = Vec::new();
        let mut grad = vec![0.0; m.params().len()];
        for _ in 0..3 { m.predict(&x, n, &mut out).unwrap(); }
        let t = Instant::now();
        for _ in 0..20 { m.predict(&x, n, &mut out).unwrap(); }
        let f = t.elapsed().as_secs_f64() / 20.0;
        let t = Instant::now();
        for _ in 0..20 { m.grad_with(&x, n, &mut |o, d| { d.iter_mut().zip(o).for_each(|(d, o)| *d = *o); 1.0 }, &mut grad).unwrap(); }
        let g = t.elapsed().as_secs_f64() / 20.0;
        println!("{name}: forward {:.2} ms, grad {:.2} ms", f * 1e3, g * 1e3);
    }
}
