//! Racing-v0's unit tests (beside `mod.rs`, which keeps the env).

use super::*;

#[test]
fn cones_are_drawn_per_seed_hit_the_car_and_survive_a_snapshot() {
    let mut env = Racing::new(&"track=oval,obstacles=5".parse().unwrap()).unwrap();
    let mut obs = vec![0.0f32; env.spec().observation_space.flat_dim()];
    env.reset(Some(3), &mut obs).unwrap();
    let cones = env.obstacles().to_vec();
    assert_eq!(cones.len(), 5);
    let len = env.track().length();
    for (i, c) in cones.iter().enumerate() {
        // On the lap, clear of the start, in order, in a lane at 0 or ±0.6 of the half-width.
        assert!(c.s > 8.0 && c.s < len - 4.0, "cone {i} at s = {}", c.s);
        let p = env.track().project_global(c.x, c.y);
        let want = c.lane as f64 * LANE * if c.lane >= 0 { p.w_left } else { p.w_right };
        assert!((p.offset - want).abs() < 0.02, "cone {i}: offset {} vs lane {}", p.offset, c.lane);
    }
    assert!(cones.windows(2).all(|w| w[0].s < w[1].s));
    // The same seed draws the same cones; another seed others; no cones, no draws: the start
    // pose is that of the env without cones.
    env.reset(Some(3), &mut obs).unwrap();
    assert_eq!(env.obstacles(), &cones[..]);
    env.reset(Some(4), &mut obs).unwrap();
    assert_ne!(env.obstacles(), &cones[..]);
    let mut plain = Racing::new(&"track=oval".parse().unwrap()).unwrap();
    plain.reset(Some(4), &mut obs).unwrap();
    assert_eq!(plain.car(), env.car());
    assert!(plain.obstacles().is_empty());
    // A snapshot carries the cones; restoring it into a fresh env brings them back.
    let snap = env.snapshot();
    let mut other = Racing::new(&"track=oval,obstacles=5".parse().unwrap()).unwrap();
    other.restore(&snap).unwrap();
    assert_eq!(other.obstacles(), env.obstacles());
    assert_eq!(other.state(), env.state());
    // Driving straight at a middle-lane cone hits it: a terminated crash flagged as a cone.
    let first_mid = (0..50).find_map(|seed| {
        env.reset(Some(seed), &mut obs).unwrap();
        env.obstacles().first().filter(|c| c.lane == 0).map(|_| seed)
    });
    let seed = first_mid.expect("a seed whose first cone is in the middle lane");
    env.reset(Some(seed), &mut obs).unwrap();
    let c = env.obstacles()[0];
    // Put the car just before the cone, heading along the track, and roll forward.
    let (p, h) = env.track().at(c.s - 0.6);
    let car = VehicleState { x: p[0], y: p[1], yaw: h, v: 2.0, ..VehicleState::default() };
    let mut s = env.snapshot();
    s.state[..7].copy_from_slice(&car.to_array());
    s.state[7] = env.track().project_global(p[0], p[1]).segment as f64;
    env.restore(&s).unwrap();
    let mut hit = false;
    for _ in 0..20 {
        let st = env.step(&Action::continuous(&[0.0, 0.0]), &mut obs).unwrap();
        if st.terminated {
            hit = env.info().hit_obstacle && env.info().crashed;
            break;
        }
    }
    assert!(hit, "driving into a middle cone ends the episode as a cone crash");
    // Bad kwargs name themselves.
    let e = Racing::new(&"obstacles=65".parse().unwrap()).unwrap_err().to_string();
    assert!(e.contains("obstacles") && e.contains("0 to 64"), "{e}");
    let e = Racing::new(&"obstacle_radius=-1".parse().unwrap()).unwrap_err().to_string();
    assert!(e.contains("obstacle_radius"), "{e}");
}

#[test]
fn kwargs_errors_name_the_key_and_the_valid_ones() {
    let e = Racing::new(&"trak=oval".parse().unwrap()).unwrap_err().to_string();
    assert!(e.contains("trak") && e.contains("track, scale, obs"), "{e}");
    let e = Racing::new(&"obs=radar".parse().unwrap()).unwrap_err().to_string();
    assert!(e.contains("obs=\"radar\"") && e.contains("lidar, camera, camera_fwd or state"), "{e}");
    for (kw, want) in [
        ("camera_fwd=200x10", "camera_fwd=\"200x10\""),
        ("camera_fwd=64", "WIDTHxHEIGHT"),
        ("camera_pitch=90", "camera_pitch"),
        ("camera_fov=0", "camera_fov"),
        ("camera_height=-1", "camera_height"),
    ] {
        let e = Racing::new(&kw.parse().unwrap()).unwrap_err().to_string();
        assert!(e.contains(want), "{kw}: {e}");
    }
    let e = Racing::new(&"camera=128".parse().unwrap()).unwrap_err().to_string();
    assert!(e.contains("camera=\"128\"") && e.contains("8 to 64"), "{e}");
    let e = Racing::new(&"physics_hz=90".parse().unwrap()).unwrap_err().to_string();
    assert!(e.contains("multiple of control_hz = 20"), "{e}");
    let e = Racing::new(&"track=/no/such.csv".parse().unwrap()).unwrap_err().to_string();
    assert!(e.contains("/no/such.csv: cannot read"), "{e}");
    // `scale` shrinks a CSV track; on a built-in track it is refused, not ignored (issue 26).
    for kw in ["scale=2", "track=circuit,scale=1e300", "track=oval,scale=1"] {
        let e = Racing::new(&kw.parse().unwrap()).unwrap_err().to_string();
        assert!(e.contains("scale applies to a .csv track"), "{kw}: {e}");
    }
    let env = Racing::new(&"obs=camera,camera=64,actions=discrete".parse().unwrap()).unwrap();
    assert_eq!(env.spec().observation_space.flat_dim(), 64 * 64 + 3);
    assert_eq!(env.spec().action_space, Space::discrete(15));
}

#[test]
fn the_forward_camera_observation_is_the_image_then_the_speeds() {
    let kw = "track=circuit,obs=camera_fwd,camera_fwd=160x80,camera_pitch=20";
    let mut env = Racing::new(&kw.parse().unwrap()).unwrap();
    let cam = env.config().camera_fwd;
    assert_eq!((cam.width, cam.height_px, cam.pitch), (160, 80, 20f64.to_radians()));
    let n = 160 * 80;
    assert_eq!(env.spec().observation_space.flat_dim(), n + 3);
    let mut obs = vec![0.0; n + 3];
    env.reset(Some(3), &mut obs).unwrap();
    for _ in 0..10 {
        env.step(&Action::continuous(&[0.0, 0.5]), &mut obs).unwrap();
    }
    assert!(obs[..n].iter().all(|&p| p == 0.0 || p == 0.5 || p == 1.0));
    // The car is on the track: the bottom row's middle pixel (just ahead) is road.
    assert_eq!(obs[79 * 160 + 80], 1.0);
    assert_eq!(obs[n], env.car().v as f32, "then v, as the other image observations");
    assert!(env.spec().observation_space.contains_obs(&obs));
}

#[test]
fn render_draws_the_car_on_the_track_and_the_start_is_seeded() {
    let mut env = Racing::new(&EnvKwargs::default()).unwrap();
    let mut obs = vec![0.0; env.spec().observation_space.flat_dim()];
    env.reset(Some(5), &mut obs).unwrap();
    let text = env.render_text();
    assert_eq!(text.matches('@').count(), 1, "{text}");
    assert!(text.contains('.') && text.contains("lap 0 t=0.00s v=0.00 m/s"), "{text}");
    let first = env.car();
    env.reset(Some(5), &mut obs).unwrap();
    assert_eq!(env.car(), first, "same seed, same start pose");
    env.reset(Some(6), &mut obs).unwrap();
    assert_ne!(env.car(), first);
    let info = env.info();
    assert!(info.offset.abs() <= START_OFFSET + 1e-9 && !info.crashed);
}

#[test]
fn full_throttle_straight_ahead_crashes_at_the_first_turn_and_progress_is_the_reward() {
    let mut env = Racing::new(&EnvKwargs::default()).unwrap();
    let mut obs = vec![0.0; env.spec().observation_space.flat_dim()];
    env.reset(Some(0), &mut obs).unwrap();
    let mut total = 0.0;
    let a = Action::continuous(&[0.0, 1.0]);
    let mut steps = 0;
    loop {
        let s = env.step(&a, &mut obs).unwrap();
        total += s.reward;
        steps += 1;
        if s.terminated {
            break;
        }
        assert!(steps < 200);
    }
    let i = env.info();
    assert!(i.crashed && i.lap == 0);
    assert!((total - i.progress).abs() < 1e-9);
    // Half the straight (4 m) and a little of the turn before leaving a 0.75 m half-width.
    assert!(total > 4.0 && total < 8.0, "{total}");
}
