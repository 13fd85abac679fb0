//! How noisy the `mppi-race` expert's labels are: two experts with independent samples label the
//! same 800 states (expert A drives the circuit at 6 m/s from the seed-7 start) and the rms
//! difference of their controls is printed beside the labels' own rms (docs/racing.md, "The
//! expert's labels"). `NOSMOOTH=1` turns AutoRally's Savitzky–Golay smoothing off; `T=` sets the
//! temperature λ.
//!
//! ```sh
//! cargo run --release -p mimic --example label_noise; NOSMOOTH=1 cargo run --release -p mimic --example label_noise
//! ```
use mimic::env::{Action, Simulator};
use mimic::experts::{Expert, RacingMppiConfig, RacingMppiExpert};
use mimic::rng::split;

fn main() {
    let kw = "track=circuit,obs=lidar,speed=6".parse().unwrap();
    let mut env: Box<dyn Simulator> = mimic::envs::make_with("Racing-v0", &kw).unwrap();
    let t: f64 = std::env::var("T").ok().and_then(|v| v.parse().ok()).unwrap_or(1.0 / 0.12);
    let c = RacingMppiConfig {
        temperature: t,
        smooth: std::env::var("NOSMOOTH").is_err(),
        ..RacingMppiConfig::default()
    };
    let mut a = RacingMppiExpert::new(c.clone(), &*env).unwrap();
    let mut b = RacingMppiExpert::new(c, &*env).unwrap();
    let (mut ra, mut rb) = (split(1, "a"), split(2, "b"));
    let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
    env.reset(Some(7), &mut obs).unwrap();
    let (mut d0, mut d1, mut s0, mut s1, mut n) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for t in 0..800 {
        let x = a.label(&*env, &obs, &mut ra).unwrap();
        let y = b.label(&*env, &obs, &mut rb).unwrap();
        if let (Action::Continuous(x), Action::Continuous(y)) = (&x, &y) {
            d0 += ((x[0] - y[0]) as f64).powi(2);
            d1 += ((x[1] - y[1]) as f64).powi(2);
            s0 += (x[0] as f64).powi(2);
            s1 += (x[1] as f64).powi(2);
            n += 1.0;
        }
        if env.step(&x, &mut obs).unwrap().done() {
            println!("done at {t}");
            break;
        }
    }
    let i = mimic::envs::racing::racing_env(&*env).unwrap().info();
    println!("info: {:?}", i);
    println!(
        "rms diff steer {:.3} throttle {:.3}; rms label steer {:.3} throttle {:.3} over {n}",
        (d0 / n).sqrt(),
        (d1 / n).sqrt(),
        (s0 / n).sqrt(),
        (s1 / n).sqrt()
    );
}
