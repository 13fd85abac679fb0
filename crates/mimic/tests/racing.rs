//! Racing-v0 and its MPPI expert: the expert laps the built-in tracks from the privileged state,
//! deterministically for a seed and for any thread count.

use mimic::env::{Action, Env, Simulator};
use mimic::envs::make_with;
use mimic::envs::racing::racing_env;
use mimic::experts::{build_expert, Expert, ExpertSpec, RacingMppiConfig, RacingMppiExpert};
use mimic::rng::split;

/// What a driven episode did.
#[derive(Debug)]
struct Drive {
    laps: u32,
    crashed: bool,
    steps: usize,
    mean_speed: f64,
    best_lap: Option<f64>,
    ms_per_decision: f64,
}

fn drive(kwargs: &str, expert: &mut dyn Expert, seed: u64, steps: usize) -> Drive {
    let mut env = make_with("Racing-v0", &kwargs.parse().unwrap()).unwrap();
    let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
    env.reset(Some(seed), &mut obs).unwrap();
    expert.reset();
    let mut rng = split(seed, "expert");
    let (mut speed, mut n, mut best_lap) = (0.0, 0usize, None::<f64>);
    let t0 = std::time::Instant::now();
    for _ in 0..steps {
        let a = expert.label(&*env, &obs, &mut rng).unwrap();
        let s = env.step(&a, &mut obs).unwrap();
        n += 1;
        let info = racing_env(&*env).unwrap().info();
        speed += info.speed;
        if let Some(l) = info.last_lap_time {
            best_lap = Some(best_lap.map_or(l, |b: f64| b.min(l)));
        }
        if s.done() {
            break;
        }
    }
    let info = racing_env(&*env).unwrap().info();
    Drive {
        laps: info.lap,
        crashed: info.crashed,
        steps: n,
        mean_speed: speed / n as f64,
        best_lap,
        ms_per_decision: t0.elapsed().as_secs_f64() * 1e3 / n as f64,
    }
}

#[test]
fn mppi_laps_the_oval_and_the_circuit_without_crashing() {
    // Seed 0, the full 60 s episode (1,200 steps at 20 Hz). Thresholds: no crash, and at least
    // 4 laps of the 38 m oval (≥ 2.5 m/s average) and 1 of the 100 m circuit; a random or
    // straight-ahead policy crashes within 2 s (see the env's unit tests).
    for (kw, min_laps) in [("track=oval", 4), ("track=circuit", 1)] {
        let env = make_with("Racing-v0", &kw.parse().unwrap()).unwrap();
        let mut expert = build_expert(&ExpertSpec::RacingMppi, &*env).unwrap();
        let d = drive(kw, &mut expert, 0, 1200);
        let stats = expert.stats().unwrap();
        eprintln!(
            "{kw}: {} laps, best lap {:?} s, mean speed {:.2} m/s (target 5), {:.2} ms per step, {:.2} ms per label (Timed)",
            d.laps,
            d.best_lap,
            d.mean_speed,
            d.ms_per_decision,
            stats.mean_secs() * 1e3
        );
        assert!(!d.crashed, "{kw}: {d:?}");
        // Near the target speed over the whole episode, start from rest included (4.65 m/s on
        // both tracks when written): a cautious planner that crawls does not pass.
        assert!(d.mean_speed > 4.0, "{kw}: {d:?}");
        assert!(d.laps >= min_laps, "{kw}: {d:?}");
        assert_eq!(d.steps, 1200);
    }
}

#[test]
fn mppi_is_deterministic_for_a_seed_and_any_thread_count() {
    let kw = "track=circuit";
    let labels = |threads: usize| -> Vec<Action> {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut env = make_with("Racing-v0", &kw.parse().unwrap()).unwrap();
            let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
            env.reset(Some(3), &mut obs).unwrap();
            let cfg = RacingMppiConfig { samples: 300, ..RacingMppiConfig::default() };
            let mut expert = RacingMppiExpert::new(cfg, &*env).unwrap();
            let mut rng = split(3, "expert");
            let mut out = Vec::new();
            for _ in 0..30 {
                let a = expert.label(&*env, &obs, &mut rng).unwrap();
                env.step(&a, &mut obs).unwrap();
                out.push(a);
            }
            out
        })
    };
    let one = labels(1);
    assert_eq!(one, labels(2));
    assert_eq!(one, labels(3));
    // A different label seed gives different (noisy) plans.
    let mut env = make_with("Racing-v0", &kw.parse().unwrap()).unwrap();
    let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
    env.reset(Some(3), &mut obs).unwrap();
    let cfg = RacingMppiConfig { samples: 300, ..RacingMppiConfig::default() };
    let mut expert = RacingMppiExpert::new(cfg, &*env).unwrap();
    let a = expert.label(&*env, &obs, &mut split(4, "expert")).unwrap();
    assert_ne!(a, one[0]);
}

#[test]
fn mppi_refuses_other_envs_and_the_env_is_untouched_by_labelling() {
    let cart = mimic::envs::make("Pendulum-v1").unwrap();
    let e = build_expert(&ExpertSpec::RacingMppi, &*cart).err().unwrap().to_string();
    assert!(e.contains("mppi-race") && e.contains("Racing-v0"), "{e}");
    assert_eq!("mppi-race".parse::<ExpertSpec>().unwrap(), ExpertSpec::RacingMppi);
    assert_eq!(ExpertSpec::RacingMppi.to_string(), "mppi-race");

    let mut env = make_with("Racing-v0", &"obs=camera".parse().unwrap()).unwrap();
    let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
    env.reset(Some(1), &mut obs).unwrap();
    let before = env.snapshot();
    let mut expert = build_expert(&"mpc:mppi".parse().unwrap(), &*env).unwrap();
    assert_eq!(expert.name(), "mppi-race", "mpc:mppi on Racing-v0 is the racing MPPI");
    expert.label(&*env, &obs, &mut split(0, "x")).unwrap();
    assert_eq!(env.snapshot(), before);
}

#[test]
fn discrete_actions_get_grid_labels() {
    let mut env = make_with("Racing-v0", &"actions=discrete".parse().unwrap()).unwrap();
    let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
    env.reset(Some(0), &mut obs).unwrap();
    // The default 1,000 samples. With 200 (this test's setting before reversing became
    // kinematic) the discrete expert now dithers at rest between one step of reverse and one of
    // full throttle for the whole second (progress −0.24 m): reversing rollouts used to diverge
    // and so were never chosen; now they are valid, and 200 samples snapped to the 3×3 grid do
    // not separate them from driving off. 1,000 samples (the expert's default, what every run
    // uses) drive off.
    let cfg = RacingMppiConfig::default();
    let mut expert = RacingMppiExpert::new(cfg, &*env).unwrap();
    let mut rng = split(0, "x");
    let mut throttles = Vec::new();
    for _ in 0..20 {
        let a = expert.label(&*env, &obs, &mut rng).unwrap();
        assert!(env.spec().action_space.contains(&a), "{a:?}");
        throttles.push(a.as_discrete().unwrap() % 3);
        env.step(&a, &mut obs).unwrap();
    }
    // From rest the warm-started plan builds up to full throttle (index 3 i + 2) and the car
    // moves off.
    assert!(throttles.contains(&2), "{throttles:?}");
    let info = racing_env(&*env).unwrap().info();
    assert!(info.speed > 0.1 && info.progress > 0.0, "{info:?}");
}

#[test]
fn discrete_expert_pulls_away_from_rest() {
    // A learner that has stopped (it coasts at rest, index 7 = steer 0, throttle 0) asks the
    // discrete expert what to do at each of 10 rest states: full throttle (throttle index 2),
    // every time. Before the grid rollouts integrated as the env does, a full-throttle start
    // diverged in the 2-sub-step rollout (slip to 1e80, still finite) and the expert labelled
    // coasting or reversing at rest (1, 10, 1, 10, 10, 1, 1, 0, 9, 8 on this seed), so DAgger's
    // stopped learners never restarted (docs/failure-modes.md §4).
    let mut env = make_with("Racing-v0", &"track=oval,speed=4,actions=discrete".parse().unwrap()).unwrap();
    let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
    env.reset(Some(5), &mut obs).unwrap();
    let mut expert = RacingMppiExpert::new(RacingMppiConfig::default(), &*env).unwrap();
    let mut rng = split(0, "rest");
    let mut labels = Vec::new();
    for _ in 0..10 {
        labels.push(expert.label(&*env, &obs, &mut rng).unwrap().as_discrete().unwrap());
        env.step(&Action::Discrete(7), &mut obs).unwrap();
    }
    assert_eq!(racing_env(&*env).unwrap().info().speed, 0.0, "the learner stayed at rest");
    assert!(labels.iter().all(|a| a % 3 == 2), "labels at rest: {labels:?}");
}

#[test]
fn mppi_weaves_between_cones() {
    // The weaving task (issue 13 §1, `obstacles=6`): over 4 episodes (seeds 1000–1003) the
    // privileged MPPI expert laps the oval at 4 m/s past every cone without touching one. A
    // driver that ignored the cones would hit the middle-lane ones, which sit where the centre
    // line runs. Which side it takes round a middle cone depends on its sampled plans: with these
    // label streams 6 left and 0 right (the left is the inside of the anticlockwise oval); with
    // another stream 4 and 2; docs/failure-modes.md §4 reports the expert's share over seeds.
    let kwargs = "track=oval,obstacles=6,speed=4";
    let mut env = make_with("Racing-v0", &kwargs.parse().unwrap()).unwrap();
    let mut ex = RacingMppiExpert::new(RacingMppiConfig::default(), &*env).unwrap();
    let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
    let (mut left, mut right) = (0, 0);
    for e in 0..4u64 {
        env.reset(Some(1000 + e), &mut obs).unwrap();
        ex.reset();
        let mut rng = split(e, "weave");
        let r = racing_env(&*env).unwrap();
        let cones = r.obstacles().to_vec();
        assert_eq!(cones.len(), 6);
        let hit_r = r.hit_radius();
        let mut passed = vec![false; cones.len()];
        let mut lapped = false;
        for _ in 0..400 {
            let a = ex.label(&*env, &obs, &mut rng).unwrap();
            let s = env.step(&a, &mut obs).unwrap();
            let i = racing_env(&*env).unwrap().info();
            assert!(!s.terminated, "episode {e}: crashed (cone: {}) at {:.1} m", i.hit_obstacle, i.progress);
            for (c, p) in cones.iter().zip(passed.iter_mut()) {
                if !*p && i.progress >= c.s + hit_r {
                    *p = true;
                    if c.lane == 0 {
                        if i.offset > 0.0 {
                            left += 1
                        } else {
                            right += 1
                        }
                    }
                }
            }
            if i.lap >= 1 {
                lapped = true;
                break;
            }
        }
        assert!(lapped && passed.iter().all(|&p| p), "episode {e}: lap {lapped}, cones passed {passed:?}");
    }
    assert!(left + right >= 3, "middle cones passed left {left}, right {right}");
    eprintln!("middle cones passed left {left}, right {right}");
}

/// Two experts labelling the same states with independent samples: without AutoRally's
/// Savitzky–Golay smoothing of the plan they disagree by more than the labels' own size (the
/// warm-started plan random-walks); with it (the default) by well under half as much. Measured
/// (seed 7 start, 800 states, `examples/label_noise.rs` in the commit that added this): steer rms
/// difference 0.437 unsmoothed, 0.150 smoothed, the labels' rms 0.34 / 0.21.
#[test]
fn smoothing_makes_two_independent_experts_agree() {
    let rms_diff = |smooth: bool| -> (f64, f64) {
        let mut env = make_with("Racing-v0", &"track=circuit,speed=6".parse().unwrap()).unwrap();
        let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
        env.reset(Some(7), &mut obs).unwrap();
        let cfg = RacingMppiConfig { smooth, ..RacingMppiConfig::default() };
        let mut a = RacingMppiExpert::new(cfg.clone(), &*env).unwrap();
        let mut b = RacingMppiExpert::new(cfg, &*env).unwrap();
        let (mut ra, mut rb) = (split(1, "a"), split(2, "b"));
        let (mut d, mut s, mut n) = (0.0, 0.0, 0.0);
        for _ in 0..200 {
            let x = a.label(&*env, &obs, &mut ra).unwrap();
            let y = b.label(&*env, &obs, &mut rb).unwrap();
            let (Action::Continuous(p), Action::Continuous(q)) = (&x, &y) else { panic!("continuous") };
            d += ((p[0] - q[0]) as f64).powi(2);
            s += (p[0] as f64).powi(2);
            n += 1.0;
            assert!(!env.step(&x, &mut obs).unwrap().done(), "the expert drives on");
        }
        ((d / n).sqrt(), (s / n).sqrt())
    };
    let (raw, raw_size) = rms_diff(false);
    let (smooth, _) = rms_diff(true);
    assert!(raw > raw_size, "unsmoothed: difference {raw:.3} vs labels {raw_size:.3}");
    assert!(smooth < 0.5 * raw, "smoothed {smooth:.3} vs unsmoothed {raw:.3}");
}
