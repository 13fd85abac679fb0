//! `Racing-v0`: a 1:10 car on a closed track, driven by steering and throttle, seen through cheap
//! sensors: the lecture's AutoRally example (Pan et al., RSS 2018) made runnable.
//!
//! The car is CommonRoad's single-track model with f1tenth_gym's parameters ([`vehicle`]); the
//! track a closed centreline with widths ([`track`]): the built-in `oval` (AutoRally's elliptical
//! dirt track at half scale) and `circuit`, or a racetrack-database CSV. Each control step
//! (20 Hz by default) runs 5 RK4 sub-steps of 0.01 s (100 Hz).
//!
//! - **Action**: continuous `[steer, throttle] ∈ [−1, 1]²` (see [`vehicle::Controls`]: steering
//!   towards `steer · 0.4189 rad`, acceleration `throttle · 9.51 m/s²`); with `actions=discrete`,
//!   `Discrete(15)`: index `3 i + j` is steer `[−1, −0.5, 0, 0.5, 1][i]` and throttle
//!   `[−1, 0, 1][j]` ([`DISCRETE_STEER`], [`DISCRETE_THROTTLE`]).
//! - **Observation** (`obs=`): `lidar` (default): `beams` distances (m) over `fov` degrees, then the
//!   speed `v` and the rear and front wheel speeds (m/s); `camera`: a `camera × camera` road image
//!   (1 on the track, 0 off; row-major, row 0 farthest) `camera_depth` metres ahead, then the
//!   same three speeds; `camera_fwd`: the forward camera's `W × H` image of the road (1 track,
//!   0.5 kerb, 0 off; row 0 at the top), then the speeds; `state`: `[x, y, δ, v, ψ, ψ̇, β, s, offset, heading error]` (the
//!   privileged state an expert reads, with `ψ` and the heading error wrapped into `[−π, π]`).
//!   See [`sensors`].
//! - **Reward**: progress along the centreline, metres of arc length gained this step (negative
//!   when going backwards).
//! - **Termination**: the car's centre leaves the track (a crash; or its state stops being finite).
//!   **Truncation**: the time limit, `max_steps` control steps (default 1,200 = 60 s, Pan et al.'s
//!   episode length).
//! - **Start**: at the track's first point heading along it, at rest, with a lateral offset
//!   `U(−0.1, 0.1)` m and a heading error `U(−0.05, 0.05)` rad drawn from the env's `GymRng`.
//! - **Obstacles** (`obstacles=N`, default 0; issue 13's weaving task after HG-DAgger, Kelly et
//!   al. 2019): `N` stationary cones of radius `obstacle_radius` (default 0.1 m), drawn at each
//!   reset after the start pose: cone `i` at arc length `s_i = 8 + (i + u_i) (L − 12) / N` m
//!   (`u_i ~ U(0.25, 0.75)`, clear of the start) in a random lane `l_i ∈ {−1, 0, +1}` (uniform),
//!   laterally at `l_i · 0.6 ·` the half-width (left positive). The car hits a cone when its centre
//!   comes within `obstacle_radius +` [`CAR_RADIUS`] of the cone's: a crash (terminated). A cone in
//!   the middle lane can be passed on either side (a multimodal expert); one in a side lane only
//!   on the other. The lidar sees cones (ray–circle intersection), the camera shows them as
//!   off-road pixels, the privileged expert reads them through [`Racing::obstacles`].
//!
//! Kwargs ([`crate::envs::make_with`], e.g. `track=circuit,obs=camera`): see [`KWARGS`] and
//! [`RacingConfig`]. Per-step information (lap, lap time, crash, offset, speed, position) is read
//! with [`Racing::info`]; the expert's privileged access is [`Racing::car`], [`Racing::track`],
//! reached from a `&dyn Simulator` through [`crate::env::Simulator::as_any`] ([`racing_env`]).

pub mod sensors;
pub mod track;
pub mod vehicle;

use std::path::Path;
use std::sync::{Arc, OnceLock};

use crate::env::seeding::GymRng;
use crate::env::{
    check_action, check_obs_buffer, reseed, Action, Env, EnvError, EnvSpec, Simulator, Snapshot, Space, Step,
    TimeLimit,
};
use crate::envs::EnvKwargs;

use track::Track;
use vehicle::{Controls, VehicleParams, VehicleState};

/// Registered id.
pub const ID: &str = "Racing-v0";
/// The discrete action grid's steering values.
pub const DISCRETE_STEER: [f64; 5] = [-1.0, -0.5, 0.0, 0.5, 1.0];
/// The discrete action grid's throttle values.
pub const DISCRETE_THROTTLE: [f64; 3] = [-1.0, 0.0, 1.0];
/// Start-pose noise: lateral offset half-range (m).
pub const START_OFFSET: f64 = 0.1;
/// Start-pose noise: heading half-range (rad).
pub const START_HEADING: f64 = 0.05;
/// The kwargs `Racing-v0` takes.
pub const KWARGS: [&str; 19] = [
    "track",
    "scale",
    "obs",
    "actions",
    "speed",
    "beams",
    "fov",
    "range",
    "camera",
    "camera_depth",
    "camera_fwd",
    "camera_fov",
    "camera_pitch",
    "camera_height",
    "control_hz",
    "physics_hz",
    "max_steps",
    "obstacles",
    "obstacle_radius",
];
/// The car's collision radius for cones (m): half f1tenth's 0.31 m width, rounded.
pub const CAR_RADIUS: f64 = 0.15;
/// Lateral position of the side lanes, as a fraction of the half-width.
pub const LANE: f64 = 0.6;

/// A stationary cone on the track.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obstacle {
    /// Position (m).
    pub x: f64,
    /// Position (m).
    pub y: f64,
    /// Arc length of its lane position (m).
    pub s: f64,
    /// Its lane: −1 right, 0 middle, +1 left.
    pub lane: i8,
}

/// Which observation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObsKind {
    /// Lidar beams and speeds.
    Lidar,
    /// Road image (top-down) and speeds.
    Camera,
    /// The forward camera's image ([`sensors::camera_fwd`]) and speeds.
    CameraFwd,
    /// The privileged state.
    State,
}

/// The env's settings, from kwargs (defaults in brackets, the kwarg's name first).
#[derive(Clone, Debug, PartialEq)]
pub struct RacingConfig {
    /// `track`: `oval`, `circuit`, or a path to a racetrack-database CSV (default `oval`).
    pub track: String,
    /// `scale`: factor on a CSV track's coordinates and widths (default 1).
    pub scale: f64,
    /// `obs`: `lidar`, `camera`, `camera_fwd` or `state` (default `lidar`).
    pub obs: ObsKind,
    /// `actions`: `continuous` or `discrete` (default `continuous`).
    pub discrete: bool,
    /// `speed`: the target speed (m/s) the MPPI expert drives at [5.0: below the oval's grip limit
    /// √(μ g R) ≈ 6 m/s in its 3.5 m turns, so the expert runs near it].
    pub target_speed: f64,
    /// `beams`: lidar beams (default 32).
    pub beams: usize,
    /// `fov`: lidar arc (degrees) (default 270, as f1tenth's Hokuyo).
    pub fov_deg: f64,
    /// `range`: lidar range (m) (default 10).
    pub range: f64,
    /// `camera`: image side (pixels, 8 to 64) (default 32, ALVINN's 30×32 rounded).
    pub camera: usize,
    /// `camera_depth`: metres the camera sees ahead (and across) (default 6).
    pub camera_depth: f64,
    /// The forward camera (`obs=camera_fwd`): `camera_fwd=WxH` pixels (8 to 160 wide, 8 to 80
    /// high; default 64x32: ALVINN's 30×32 and Pan et al.'s 160×80 are the ends of the range),
    /// `camera_fov` horizontal degrees (default 90), `camera_pitch` degrees down (default 20) and
    /// `camera_height` metres (default 0.4: at 0.2 m the road 1–10 m ahead fell into 7 of 32
    /// rows; at 0.4 m and 20° it spans rows 5–17 of 32, the horizon just above), 0.15 m ahead of
    /// the centre of gravity, seeing the ground up to `range` metres ahead.
    pub camera_fwd: sensors::FwdCamera,
    /// `control_hz`: control rate (Hz) (default 20).
    pub control_hz: usize,
    /// `physics_hz`: integration rate (Hz), a multiple of the control rate (default 100, f1tenth's 0.01 s).
    pub physics_hz: usize,
    /// `max_steps`: the time limit (control steps) (default 60 s at the control rate).
    pub max_steps: usize,
    /// `obstacles`: cones on the track, 0 to 64 (default 0) (module docs).
    pub obstacles: usize,
    /// `obstacle_radius`: the cones' radius (m) [0.1].
    pub obstacle_radius: f64,
}

impl Default for RacingConfig {
    fn default() -> Self {
        Self {
            track: "oval".into(),
            scale: 1.0,
            obs: ObsKind::Lidar,
            discrete: false,
            target_speed: 5.0,
            beams: 32,
            fov_deg: 270.0,
            range: 10.0,
            camera: 32,
            camera_depth: 6.0,
            camera_fwd: sensors::FwdCamera {
                width: 64,
                height_px: 32,
                fov: 90f64.to_radians(),
                pitch: 20f64.to_radians(),
                height: 0.4,
                ahead: 0.15,
                range: 10.0,
            },
            control_hz: 20,
            physics_hz: 100,
            max_steps: 1200,
            obstacles: 0,
            obstacle_radius: 0.1,
        }
    }
}

impl RacingConfig {
    /// Settings from kwargs, validated; errors name the key and list the valid ones.
    pub fn from_kwargs(kw: &EnvKwargs) -> Result<Self, EnvError> {
        kw.check_keys(ID, &KWARGS)?;
        let mut c = RacingConfig::default();
        let bad = |key: &str, v: &str, want: &str| {
            EnvError::Make(format!("{ID}: kwarg {key}={v:?} is invalid: {want}"))
        };
        if let Some(t) = kw.get("track") {
            if t.is_empty() {
                return Err(bad("track", t, "expected oval, circuit or a .csv path"));
            }
            c.track = t.to_string();
        }
        if let Some(o) = kw.get("obs") {
            c.obs = match o {
                "lidar" => ObsKind::Lidar,
                "camera" => ObsKind::Camera,
                "camera_fwd" => ObsKind::CameraFwd,
                "state" => ObsKind::State,
                _ => return Err(bad("obs", o, "expected lidar, camera, camera_fwd or state")),
            };
        }
        if let Some(a) = kw.get("actions") {
            c.discrete = match a {
                "continuous" => false,
                "discrete" => true,
                _ => return Err(bad("actions", a, "expected continuous or discrete")),
            };
        }
        let pos = |key: &str, d: f64| -> Result<f64, EnvError> {
            match kw.get(key) {
                None => Ok(d),
                Some(v) => match v.parse::<f64>() {
                    Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
                    _ => Err(bad(key, v, "expected a positive number")),
                },
            }
        };
        let int = |key: &str, d: usize, lo: usize, hi: usize| -> Result<usize, EnvError> {
            match kw.get(key) {
                None => Ok(d),
                Some(v) => match v.parse::<usize>() {
                    Ok(x) if (lo..=hi).contains(&x) => Ok(x),
                    _ => Err(bad(key, v, &format!("expected an integer from {lo} to {hi}"))),
                },
            }
        };
        c.scale = pos("scale", c.scale)?;
        c.target_speed = pos("speed", c.target_speed)?;
        if c.target_speed > VehicleParams::F1TENTH.v_max {
            return Err(bad("speed", kw.get("speed").unwrap_or(""), "at most the car's 20 m/s"));
        }
        c.beams = int("beams", c.beams, 1, 1080)?;
        c.fov_deg = pos("fov", c.fov_deg)?;
        if c.fov_deg > 360.0 {
            return Err(bad("fov", kw.get("fov").unwrap_or(""), "at most 360 degrees"));
        }
        c.range = pos("range", c.range)?;
        c.camera_fwd.range = c.range;
        c.camera = int("camera", c.camera, 8, 64)?;
        c.camera_depth = pos("camera_depth", c.camera_depth)?;
        if let Some(v) = kw.get("camera_fwd") {
            let size = v.split_once('x').and_then(|(a, b)| Some((a.parse::<usize>().ok()?, b.parse::<usize>().ok()?)));
            match size {
                Some((w, h)) if (8..=160).contains(&w) && (8..=80).contains(&h) => {
                    c.camera_fwd.width = w;
                    c.camera_fwd.height_px = h;
                }
                _ => return Err(bad("camera_fwd", v, "expected WIDTHxHEIGHT, 8 to 160 by 8 to 80 pixels")),
            }
        }
        let deg = |key: &str, d: f64, hi: f64| -> Result<f64, EnvError> {
            let x = pos(key, d.to_degrees())?;
            if x >= hi {
                return Err(bad(key, kw.get(key).unwrap_or(""), &format!("expected degrees in (0, {hi})")));
            }
            Ok(x.to_radians())
        };
        c.camera_fwd.fov = deg("camera_fov", c.camera_fwd.fov, 180.0)?;
        c.camera_fwd.pitch = deg("camera_pitch", c.camera_fwd.pitch, 90.0)?;
        c.camera_fwd.height = pos("camera_height", c.camera_fwd.height)?;
        c.control_hz = int("control_hz", c.control_hz, 1, 1000)?;
        c.physics_hz = int("physics_hz", c.physics_hz, 1, 10_000)?;
        if c.physics_hz % c.control_hz != 0 {
            return Err(bad(
                "physics_hz",
                &c.physics_hz.to_string(),
                &format!("must be a multiple of control_hz = {}", c.control_hz),
            ));
        }
        c.max_steps = int("max_steps", 60 * c.control_hz, 1, usize::MAX)?;
        c.obstacles = int("obstacles", c.obstacles, 0, 64)?;
        c.obstacle_radius = pos("obstacle_radius", c.obstacle_radius)?;
        Ok(c)
    }

    /// Physics sub-steps per control step.
    pub fn substeps(&self) -> usize {
        self.physics_hz / self.control_hz
    }
    /// Sub-step length (s).
    pub fn h(&self) -> f64 {
        1.0 / self.physics_hz as f64
    }
    /// Control period (s).
    pub fn dt(&self) -> f64 {
        1.0 / self.control_hz as f64
    }
}

fn builtin(name: &str) -> Option<Arc<Track>> {
    static OVAL: OnceLock<Arc<Track>> = OnceLock::new();
    static CIRCUIT: OnceLock<Arc<Track>> = OnceLock::new();
    match name {
        "oval" => Some(OVAL.get_or_init(|| Arc::new(Track::oval())).clone()),
        "circuit" => Some(CIRCUIT.get_or_init(|| Arc::new(Track::circuit())).clone()),
        _ => None,
    }
}

/// What the learner side can read after each step ([`Racing::info`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RaceInfo {
    /// Laps completed.
    pub lap: u32,
    /// Seconds into the current lap.
    pub lap_time: f64,
    /// Duration of the last completed lap (s), if any.
    pub last_lap_time: Option<f64>,
    /// The car left the track (the episode terminated).
    pub crashed: bool,
    /// Signed lateral offset from the centreline (m, left positive).
    pub offset: f64,
    /// Speed (m/s).
    pub speed: f64,
    /// Position (m).
    pub x: f64,
    /// Position (m).
    pub y: f64,
    /// Arc length of the projection (m).
    pub s: f64,
    /// Arc length travelled since the start (m; laps × length + progress into the lap).
    pub progress: f64,
    /// Seconds since the start.
    pub time: f64,
    /// The crash was a cone (`crashed` is then true too).
    pub hit_obstacle: bool,
}

/// Length of [`Simulator::state`]: 7 vehicle states, then segment hint, progress, laps, time,
/// lap start time, last lap time (−1: none), crashed (0/1).
pub const STATE_LEN: usize = 14;

/// Racing-v0 without its time limit (use [`crate::envs::make_with`] for the registered env).
#[derive(Clone, Debug)]
pub struct Racing {
    spec: EnvSpec,
    cfg: RacingConfig,
    kwargs: EnvKwargs,
    track: Arc<Track>,
    params: VehicleParams,
    car: VehicleState,
    seg: usize,
    s: f64,
    offset: f64,
    heading: f64,
    progress: f64,
    laps: u32,
    time: f64,
    lap_start: f64,
    last_lap: f64,
    crashed: bool,
    hit_obstacle: bool,
    obstacles: Vec<Obstacle>,
    started: bool,
    rng: Option<GymRng>,
    state: [f64; STATE_LEN],
}

/// The registry entry (defaults: the oval, lidar, continuous actions; with its time limit).
pub(super) const ENTRIES: &[super::Registered] = &[super::Registered {
    id: ID,
    description: "race a 1:10 single-track car round a track from lidar/camera/state; reward = metres of progress, leaving the track ends it (kwargs: track, obs, actions, speed, ...)",
    make: || make_with(&EnvKwargs::default()).expect("the default Racing-v0 builds"),
}];

/// `Racing-v0` with kwargs, wrapped in its time limit.
pub fn make_with(kw: &EnvKwargs) -> Result<Box<dyn Simulator>, EnvError> {
    let env = Racing::new(kw)?;
    let limit = env.cfg.max_steps;
    Ok(Box::new(TimeLimit::new(env, limit)))
}

/// The concrete racing env behind a simulator (through any [`TimeLimit`]), if it is one.
pub fn racing_env(sim: &dyn Simulator) -> Option<&Racing> {
    sim.as_any().and_then(|a| a.downcast_ref::<Racing>())
}

fn wrap_angle(a: f64) -> f64 {
    let a = (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
    if a == -std::f64::consts::PI {
        std::f64::consts::PI
    } else {
        a
    }
}

impl Racing {
    /// The env for `kw` (see [`KWARGS`]); errors name the bad kwarg or track file.
    pub fn new(kw: &EnvKwargs) -> Result<Self, EnvError> {
        let cfg = RacingConfig::from_kwargs(kw)?;
        let track = match builtin(&cfg.track) {
            Some(_) if kw.get("scale").is_some() => {
                return Err(EnvError::Make(format!(
                    "{ID}: kwarg scale applies to a .csv track; the built-in track {:?} has a fixed size",
                    cfg.track
                )))
            }
            Some(t) => t,
            None if cfg.track.ends_with(".csv") => Arc::new(
                Track::from_csv(Path::new(&cfg.track), cfg.scale)
                    .map_err(|e| EnvError::Make(format!("{ID}: track: {e}")))?,
            ),
            None => {
                return Err(EnvError::Make(format!(
                    "{ID}: kwarg track={:?} is invalid: expected oval, circuit or a .csv path",
                    cfg.track
                )))
            }
        };
        let params = VehicleParams::F1TENTH;
        let speeds = |lo: &mut Vec<f32>, hi: &mut Vec<f32>| {
            for _ in 0..3 {
                lo.push(-25.0);
                hi.push(25.0);
            }
        };
        let (mut lo, mut hi) = (Vec::new(), Vec::new());
        match cfg.obs {
            ObsKind::Lidar => {
                lo.resize(cfg.beams, 0.0);
                hi.resize(cfg.beams, cfg.range as f32);
                speeds(&mut lo, &mut hi);
            }
            ObsKind::Camera => {
                lo.resize(cfg.camera * cfg.camera, 0.0);
                hi.resize(cfg.camera * cfg.camera, 1.0);
                speeds(&mut lo, &mut hi);
            }
            ObsKind::CameraFwd => {
                let n = cfg.camera_fwd.width * cfg.camera_fwd.height_px;
                lo.resize(n, 0.0);
                hi.resize(n, 1.0);
                speeds(&mut lo, &mut hi);
            }
            ObsKind::State => {
                let b = track.bbox();
                let pi = std::f32::consts::PI;
                let inf = f32::INFINITY;
                lo = vec![
                    (b[0] - 5.0) as f32,
                    (b[1] - 5.0) as f32,
                    -0.42,
                    -25.0,
                    -pi,
                    -inf,
                    -inf,
                    0.0,
                    -inf,
                    -pi,
                ];
                hi = vec![
                    (b[2] + 5.0) as f32,
                    (b[3] + 5.0) as f32,
                    0.42,
                    25.0,
                    pi,
                    inf,
                    inf,
                    track.length() as f32,
                    inf,
                    pi,
                ];
            }
        }
        let action_space = if cfg.discrete {
            Space::discrete(DISCRETE_STEER.len() * DISCRETE_THROTTLE.len())
        } else {
            Space::flat_box(vec![-1.0, -1.0], vec![1.0, 1.0])
        };
        let spec = EnvSpec {
            id: ID.into(),
            observation_space: Space::flat_box(lo, hi),
            action_space,
            max_episode_steps: Some(cfg.max_steps),
            reward_threshold: None,
        };
        let mut env = Racing {
            spec,
            cfg,
            kwargs: kw.clone(),
            track,
            params,
            car: VehicleState::default(),
            seg: 0,
            s: 0.0,
            offset: 0.0,
            heading: 0.0,
            progress: 0.0,
            laps: 0,
            time: 0.0,
            lap_start: 0.0,
            last_lap: -1.0,
            crashed: false,
            hit_obstacle: false,
            obstacles: Vec::new(),
            started: false,
            rng: None,
            state: [0.0; STATE_LEN],
        };
        env.sync_state();
        Ok(env)
    }

    /// The settings.
    pub fn config(&self) -> &RacingConfig {
        &self.cfg
    }
    /// The kwargs it was made with (to record in run folders and datasets).
    pub fn kwargs(&self) -> &EnvKwargs {
        &self.kwargs
    }
    /// The track.
    pub fn track(&self) -> &Arc<Track> {
        &self.track
    }
    /// The vehicle's parameters.
    pub fn params(&self) -> &VehicleParams {
        &self.params
    }
    /// The car's full state (privileged: what the MPPI expert plans from).
    pub fn car(&self) -> VehicleState {
        self.car
    }
    /// The current centreline segment (the projection hint).
    pub fn segment(&self) -> usize {
        self.seg
    }
    /// Lap, lap time, crash, offset, speed and position after the last step.
    pub fn info(&self) -> RaceInfo {
        RaceInfo {
            lap: self.laps,
            lap_time: self.time - self.lap_start,
            last_lap_time: (self.last_lap >= 0.0).then_some(self.last_lap),
            crashed: self.crashed,
            offset: self.offset,
            speed: self.car.v,
            x: self.car.x,
            y: self.car.y,
            s: self.s,
            progress: self.progress,
            time: self.time,
            hit_obstacle: self.hit_obstacle,
        }
    }

    /// The cones of this episode (drawn at reset; empty without `obstacles=`).
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// The distance within which the car's centre hits a cone's (m).
    pub fn hit_radius(&self) -> f64 {
        self.cfg.obstacle_radius + CAR_RADIUS
    }

    /// Whether a car centred at `(x, y)` hits a cone.
    pub fn hits_obstacle(&self, x: f64, y: f64) -> bool {
        let r2 = self.hit_radius().powi(2);
        self.obstacles.iter().any(|o| (o.x - x).powi(2) + (o.y - y).powi(2) < r2)
    }

    /// The controls of an action (already checked against the space).
    pub fn controls(&self, action: &Action) -> Controls {
        match action {
            Action::Discrete(i) => Controls {
                steer: DISCRETE_STEER[i / DISCRETE_THROTTLE.len()],
                throttle: DISCRETE_THROTTLE[i % DISCRETE_THROTTLE.len()],
            },
            Action::Continuous(v) => Controls { steer: v[0] as f64, throttle: v[1] as f64 },
        }
    }

    fn sync_state(&mut self) {
        let c = self.car.to_array();
        self.state[..7].copy_from_slice(&c);
        self.state[7] = self.seg as f64;
        self.state[8] = self.progress;
        self.state[9] = self.laps as f64;
        self.state[10] = self.time;
        self.state[11] = self.lap_start;
        self.state[12] = self.last_lap;
        self.state[13] = self.crashed as u8 as f64;
    }

    fn project(&mut self) {
        let p = self.track.project(self.car.x, self.car.y, self.seg);
        self.seg = p.segment;
        self.s = p.s;
        self.offset = p.offset;
        self.heading = p.heading;
        self.crashed = !p.on_track();
    }

    /// Draw this episode's cones from the env's generator (module docs); none without
    /// `obstacles=`, and then no draws, so episodes without cones are unchanged.
    fn place_obstacles(&mut self) {
        self.obstacles.clear();
        let n = self.cfg.obstacles;
        if n == 0 {
            return;
        }
        let len = self.track.length();
        let rng = self.rng.as_mut().expect("reset seeds the generator first");
        let span = (len - 12.0).max(0.0) / n as f64;
        for i in 0..n {
            let u = rng.uniform(0.25, 0.75);
            let lane = ((rng.random() * 3.0) as i8).min(2) - 1;
            let s = 8.0 + (i as f64 + u) * span;
            let (p, h) = self.track.at(s);
            let q = self.track.project_global(p[0], p[1]);
            let half = if lane >= 0 { q.w_left } else { q.w_right };
            let off = lane as f64 * LANE * half;
            self.obstacles.push(Obstacle { x: p[0] - off * h.sin(), y: p[1] + off * h.cos(), s, lane });
        }
    }

    /// Write the observation of the current state.
    pub fn write_obs(&self, obs: &mut [f32]) {
        let c = &self.car;
        let cfg = &self.cfg;
        let raster = self.track.raster();
        let speeds = |o: &mut [f32]| {
            let (rear, front) = c.wheel_speeds(&self.params);
            o[0] = (c.v as f32).clamp(-25.0, 25.0);
            o[1] = (rear as f32).clamp(-25.0, 25.0);
            o[2] = (front as f32).clamp(-25.0, 25.0);
        };
        match cfg.obs {
            ObsKind::Lidar => {
                let (beams, rest) = obs.split_at_mut(cfg.beams);
                sensors::lidar(raster, c.x, c.y, c.yaw, cfg.fov_deg.to_radians(), cfg.range as f32, beams);
                if !self.obstacles.is_empty() {
                    let fov = cfg.fov_deg.to_radians();
                    sensors::lidar_cones(&self.obstacles, cfg.obstacle_radius, c.x, c.y, c.yaw, fov, beams);
                }
                speeds(rest);
            }
            ObsKind::Camera => {
                let n = cfg.camera * cfg.camera;
                let (img, rest) = obs.split_at_mut(n);
                sensors::camera(raster, c.x, c.y, c.yaw, cfg.camera_depth, cfg.camera, img);
                if !self.obstacles.is_empty() {
                    let r = cfg.obstacle_radius;
                    sensors::camera_cones(
                        &self.obstacles,
                        r,
                        c.x,
                        c.y,
                        c.yaw,
                        cfg.camera_depth,
                        cfg.camera,
                        img,
                    );
                }
                speeds(rest);
            }
            ObsKind::CameraFwd => {
                let cam = &cfg.camera_fwd;
                let (img, rest) = obs.split_at_mut(cam.width * cam.height_px);
                sensors::camera_fwd(raster, c.x, c.y, c.yaw, cam, img);
                if !self.obstacles.is_empty() {
                    sensors::camera_fwd_cones(&self.obstacles, cfg.obstacle_radius, c.x, c.y, c.yaw, cam, img);
                }
                speeds(rest);
            }
            ObsKind::State => {
                let b = self.track.bbox();
                let v = [
                    c.x.clamp(b[0] - 5.0, b[2] + 5.0),
                    c.y.clamp(b[1] - 5.0, b[3] + 5.0),
                    c.steer,
                    c.v.clamp(-25.0, 25.0),
                    wrap_angle(c.yaw),
                    c.yaw_rate,
                    c.slip,
                    self.s.clamp(0.0, self.track.length()),
                    self.offset,
                    wrap_angle(c.yaw - self.heading),
                ];
                for (o, x) in obs.iter_mut().zip(v) {
                    *o = x as f32;
                }
            }
        }
    }
}

impl Env for Racing {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        check_obs_buffer(&self.spec, obs)?;
        reseed(&mut self.rng, seed, ID)?;
        let rng = self.rng.as_mut().expect("reseed leaves a generator");
        let off = rng.uniform(-START_OFFSET, START_OFFSET);
        let dpsi = rng.uniform(-START_HEADING, START_HEADING);
        let (p, h) = self.track.start();
        self.car = VehicleState {
            x: p[0] - off * h.sin(),
            y: p[1] + off * h.cos(),
            yaw: h + dpsi,
            ..VehicleState::default()
        };
        self.seg = 0;
        self.project();
        self.progress = 0.0;
        self.laps = 0;
        self.time = 0.0;
        self.lap_start = 0.0;
        self.last_lap = -1.0;
        self.crashed = false;
        self.hit_obstacle = false;
        self.place_obstacles();
        self.started = true;
        self.sync_state();
        self.write_obs(obs);
        Ok(())
    }

    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        check_action(&self.spec, action)?;
        check_obs_buffer(&self.spec, obs)?;
        if !self.started {
            return Err(EnvError::NeedsReset { env: ID.into(), what: "step() called before reset()" });
        }
        let c = self.controls(action);
        let next = vehicle::step(&self.params, &self.car, c, self.cfg.substeps(), self.cfg.h());
        self.time += self.cfg.dt();
        let s_before = self.s;
        if next.is_finite() {
            self.car = next;
            self.project();
            if !self.crashed && self.hits_obstacle(self.car.x, self.car.y) {
                self.crashed = true;
                self.hit_obstacle = true;
            }
        } else {
            self.crashed = true;
        }
        let len = self.track.length();
        let mut ds = self.s - s_before;
        if ds > len / 2.0 {
            ds -= len;
        } else if ds < -len / 2.0 {
            ds += len;
        }
        self.progress += ds;
        while self.progress >= (self.laps as f64 + 1.0) * len {
            self.laps += 1;
            self.last_lap = self.time - self.lap_start;
            self.lap_start = self.time;
        }
        let terminated = self.crashed;
        if terminated {
            self.started = false;
        }
        self.sync_state();
        self.write_obs(obs);
        Ok(Step { reward: ds, terminated, truncated: false })
    }

    /// The track in characters (`#` road, `@` the car, `>` the point 0.5 m ahead of it), then a
    /// status line.
    fn render_text(&self) -> String {
        const W: usize = 72;
        let b = self.track.bbox();
        let cw = (b[2] - b[0]) / W as f64;
        // Terminal cells are about twice as tall as wide.
        let ch = cw * 2.0;
        let h = (((b[3] - b[1]) / ch).ceil() as usize).max(1);
        let mut grid = vec![vec![' '; W]; h];
        let raster = self.track.raster();
        for (r, row) in grid.iter_mut().enumerate() {
            for (c, cell) in row.iter_mut().enumerate() {
                let x = b[0] + (c as f64 + 0.5) * cw;
                let y = b[3] - (r as f64 + 0.5) * ch;
                if raster.at(x, y) > 0.0 {
                    *cell = '.';
                }
            }
        }
        let mut put = |x: f64, y: f64, ch_: char| {
            let c = ((x - b[0]) / cw).floor();
            let r = ((b[3] - y) / ch).floor();
            if c >= 0.0 && r >= 0.0 && (c as usize) < W && (r as usize) < h {
                grid[r as usize][c as usize] = ch_;
            }
        };
        for o in &self.obstacles {
            put(o.x, o.y, 'o');
        }
        let car = self.car;
        put(car.x + 0.8 * car.yaw.cos(), car.y + 0.8 * car.yaw.sin(), '>');
        put(car.x, car.y, '@');
        let mut out: String = grid.into_iter().map(|r| r.into_iter().collect::<String>() + "\n").collect();
        let i = self.info();
        out.push_str(&format!(
            "lap {} t={:.2}s v={:.2} m/s offset={:+.2} m{}",
            i.lap,
            i.lap_time,
            i.speed,
            i.offset,
            if i.crashed { " CRASHED" } else { "" }
        ));
        out
    }
}

impl Simulator for Racing {
    /// `[x, y, δ, v, ψ, ψ̇, β, segment, progress, laps, time, lap start, last lap (−1: none),
    /// crashed]` ([`STATE_LEN`]).
    fn state(&self) -> &[f64] {
        &self.state
    }

    fn snapshot(&self) -> Snapshot {
        Snapshot {
            env_id: ID.into(),
            state: self.state.to_vec(),
            // The cones (x, y, s, lane each) and whether the crash was one; empty without cones.
            extra: if self.obstacles.is_empty() && !self.hit_obstacle {
                vec![]
            } else {
                let mut e: Vec<f64> =
                    self.obstacles.iter().flat_map(|o| [o.x, o.y, o.s, o.lane as f64]).collect();
                e.push(self.hit_obstacle as u8 as f64);
                e
            },
            rng: self.rng.clone(),
            elapsed_steps: 0,
            started: self.started,
        }
    }

    fn restore(&mut self, snap: &Snapshot) -> Result<(), EnvError> {
        let bad = |why: String| Err(EnvError::BadSnapshot { env: ID.into(), why });
        if snap.env_id != ID {
            return bad(format!("it was made by '{}'", snap.env_id));
        }
        if snap.state.len() != STATE_LEN {
            return bad(format!("state has length {}, expected {STATE_LEN}", snap.state.len()));
        }
        if !snap.extra.is_empty() && (snap.extra.len() % 4 != 1 || snap.extra.iter().any(|v| !v.is_finite()))
        {
            return bad(format!("extra has length {}, expected 4 per cone plus 1", snap.extra.len()));
        }
        if snap.state.iter().any(|v| !v.is_finite()) {
            return bad("state is not finite".into());
        }
        let seg = snap.state[7];
        if seg < 0.0 || seg >= self.track.len() as f64 || seg.fract() != 0.0 {
            return bad(format!(
                "segment {seg} is not a segment of the track ({} segments)",
                self.track.len()
            ));
        }
        self.car = VehicleState::from_array(&snap.state[..7]);
        self.seg = seg as usize;
        self.progress = snap.state[8];
        self.laps = snap.state[9] as u32;
        self.time = snap.state[10];
        self.lap_start = snap.state[11];
        self.last_lap = snap.state[12];
        let p = self.track.project(self.car.x, self.car.y, self.seg);
        self.s = p.s;
        self.offset = p.offset;
        self.heading = p.heading;
        self.crashed = snap.state[13] != 0.0;
        self.obstacles.clear();
        self.hit_obstacle = false;
        if let Some((flag, cones)) = snap.extra.split_last() {
            self.hit_obstacle = *flag != 0.0;
            self.obstacles.extend(cones.chunks_exact(4).map(|c| Obstacle {
                x: c[0],
                y: c[1],
                s: c[2],
                lane: c[3] as i8,
            }));
        }
        self.rng = snap.rng.clone();
        self.started = snap.started;
        self.sync_state();
        Ok(())
    }

    fn boxed_clone(&self) -> Box<dyn Simulator> {
        Box::new(self.clone())
    }

    fn as_any(&self) -> Option<&dyn std::any::Any> {
        Some(self)
    }
}

#[cfg(test)]
mod tests;
