//! The vehicle: CommonRoad's single-track ("ST") model exactly as f1tenth_gym implements it
//! (`f1tenth_gym/envs/dynamic_models.py`: `vehicle_dynamics_st`, `vehicle_dynamics_ks`,
//! `steering_constraint`, `accl_constraints`), with f1tenth_gym's 1:10 car parameters.
//!
//! State (7 numbers, [`VehicleState`]): position `x, y` (m), front steering angle `δ` (rad), speed
//! `v` (m/s, of the centre of gravity), yaw `ψ` (rad), yaw rate `ψ̇` (rad/s), slip angle at the
//! centre of gravity `β` (rad). Inputs: steering rate `v_δ` (rad/s) and longitudinal acceleration
//! `a` (m/s²), both passed through f1tenth_gym's constraints: the steering rate is clipped to
//! `±3.2 rad/s` and zeroed at the steering stops `±0.4189 rad`; the acceleration is clipped to
//! `[−a_max, a_max]`, reduced above `v_switch` to `a_max · v_switch / v` (the motor's power limit),
//! and zeroed at the speed limits `v ∈ [−5, 20]`.
//!
//! Below `v < 0.5 m/s` the kinematic single-track model drives (no tyre forces; slip stays put);
//! above it the dynamic model with linear tyres whose cornering stiffnesses `C_Sf, C_Sr` (1/rad, per
//! unit normal load) carry the load transfer `± a h` and the friction coefficient `μ`. f1tenth_gym
//! switches on `|v| < 0.5`, so it also runs the dynamic model in reverse; mimic does not: with
//! `v < 0` the yaw-rate equation's damping term `−μ m (lf² c_f + lr² c_r) ψ̇ / (v I L)` changes sign,
//! the linear tyres (no friction saturation) make the yaw motion grow as `e^{22.7 t}` at −5 m/s,
//! and a learner that held full reverse on the circuit drove the state to a yaw rate of 3e154
//! within 7.5 s (NaN labels after that). Reversing is kinematic here (test
//! `reversing_stays_finite`); forward driving is f1tenth_gym's model unchanged.
//!
//! **Scale.** We drive at f1tenth's 1:10 scale: wheelbase `lf + lr = 0.3302 m`, mass 3.74 kg.
//! The tracks of [`super::track`] are AutoRally's 1:5 test track halved (about 1.5 m wide instead
//! of about 3 m) and the default target speed is 5 m/s: the grip limit `√(μ g R)` in the oval's
//! 3.5 m turns is about 6 m/s.
//!
//! **Integration.** Fixed-step classic Runge–Kutta (RK4; f1tenth_gym's default integrator since
//! v1.0, timestep 0.01 s), with the inputs held over each sub-step. [`step`] runs one control period
//! of `substeps` sub-steps of `h` seconds (the env's default: 20 Hz control, 100 Hz physics, 5
//! sub-steps of 0.01 s). Everything here is a pure function on `Copy` values: no allocation, so the
//! MPPI expert can roll thousands of these per decision.

/// Gravity (m/s²), as f1tenth_gym.
pub const G: f64 = 9.81;

/// The model's parameters (f1tenth_gym's defaults, `F110Env.__init__`, cited per field).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VehicleParams {
    /// Tyre–road friction coefficient μ (f1tenth: 1.0489).
    pub mu: f64,
    /// Front cornering stiffness C_Sf (1/rad; f1tenth: 4.718).
    pub c_sf: f64,
    /// Rear cornering stiffness C_Sr (1/rad; f1tenth: 5.4562).
    pub c_sr: f64,
    /// Centre of gravity to front axle (m; f1tenth: 0.15875).
    pub lf: f64,
    /// Centre of gravity to rear axle (m; f1tenth: 0.17145).
    pub lr: f64,
    /// Height of the centre of gravity (m; f1tenth: 0.074).
    pub h: f64,
    /// Mass (kg; f1tenth: 3.74).
    pub m: f64,
    /// Yaw moment of inertia (kg m²; f1tenth: 0.04712).
    pub i: f64,
    /// Steering stop (rad; f1tenth: s_min = −0.4189, s_max = 0.4189).
    pub steer_max: f64,
    /// Steering-rate limit (rad/s; f1tenth: sv_min = −3.2, sv_max = 3.2).
    pub steer_rate_max: f64,
    /// Speed above which the acceleration limit falls as `a_max v_switch / v` (m/s; f1tenth: 7.319).
    pub v_switch: f64,
    /// Acceleration limit (m/s²; f1tenth: 9.51).
    pub a_max: f64,
    /// Lowest speed (m/s; f1tenth: −5.0).
    pub v_min: f64,
    /// Highest speed (m/s; f1tenth: 20.0).
    pub v_max: f64,
    /// Below this v (and in reverse) the kinematic model drives (m/s; f1tenth_gym: 0.5, on |v|).
    pub v_kinematic: f64,
    /// Car width, for drawing and sensors (m; f1tenth: 0.31).
    pub width: f64,
}

impl VehicleParams {
    /// f1tenth_gym's 1:10 car.
    pub const F1TENTH: VehicleParams = VehicleParams {
        mu: 1.0489,
        c_sf: 4.718,
        c_sr: 5.4562,
        lf: 0.15875,
        lr: 0.17145,
        h: 0.074,
        m: 3.74,
        i: 0.04712,
        steer_max: 0.4189,
        steer_rate_max: 3.2,
        v_switch: 7.319,
        a_max: 9.51,
        v_min: -5.0,
        v_max: 20.0,
        v_kinematic: 0.5,
        width: 0.31,
    };

    /// The wheelbase `lf + lr` (m).
    pub fn wheelbase(&self) -> f64 {
        self.lf + self.lr
    }
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self::F1TENTH
    }
}

/// The 7 states of the single-track model (see the module docs), or their time derivatives.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VehicleState {
    /// x position of the centre of gravity (m).
    pub x: f64,
    /// y position (m).
    pub y: f64,
    /// Front steering angle δ (rad).
    pub steer: f64,
    /// Speed v (m/s).
    pub v: f64,
    /// Yaw ψ (rad), not wrapped.
    pub yaw: f64,
    /// Yaw rate ψ̇ (rad/s).
    pub yaw_rate: f64,
    /// Slip angle β at the centre of gravity (rad).
    pub slip: f64,
}

impl VehicleState {
    /// As an array `[x, y, δ, v, ψ, ψ̇, β]` (f1tenth_gym's order).
    pub fn to_array(&self) -> [f64; 7] {
        [self.x, self.y, self.steer, self.v, self.yaw, self.yaw_rate, self.slip]
    }
    /// From `[x, y, δ, v, ψ, ψ̇, β]`.
    pub fn from_array(a: &[f64]) -> Self {
        Self { x: a[0], y: a[1], steer: a[2], v: a[3], yaw: a[4], yaw_rate: a[5], slip: a[6] }
    }
    /// All seven are finite.
    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|v| v.is_finite())
    }
    #[inline]
    fn axpy(&self, k: f64, d: &VehicleState) -> VehicleState {
        VehicleState {
            x: self.x + k * d.x,
            y: self.y + k * d.y,
            steer: self.steer + k * d.steer,
            v: self.v + k * d.v,
            yaw: self.yaw + k * d.yaw,
            yaw_rate: self.yaw_rate + k * d.yaw_rate,
            slip: self.slip + k * d.slip,
        }
    }
    /// Longitudinal speeds of the rear and front wheels (m/s): the velocity of each axle projected
    /// on its wheel's heading (rear: `v cos β`; front: `v cos β cos δ + (v sin β + lf ψ̇) sin δ`).
    /// What wheel encoders measure, the learner's cheap speed sensors.
    pub fn wheel_speeds(&self, p: &VehicleParams) -> (f64, f64) {
        let (vx, vy) = (self.v * self.slip.cos(), self.v * self.slip.sin());
        let front = vx * self.steer.cos() + (vy + p.lf * self.yaw_rate) * self.steer.sin();
        (vx, front)
    }
}

/// f1tenth_gym's `steering_constraint`: the steering rate, clipped, zero at the stops.
#[inline]
pub fn steering_constraint(p: &VehicleParams, steer: f64, rate: f64) -> f64 {
    if (steer <= -p.steer_max && rate <= 0.0) || (steer >= p.steer_max && rate >= 0.0) {
        0.0
    } else {
        rate.clamp(-p.steer_rate_max, p.steer_rate_max)
    }
}

/// f1tenth_gym's `accl_constraints`: the acceleration, clipped, power-limited above `v_switch`,
/// zero at the speed limits.
#[inline]
pub fn accel_constraint(p: &VehicleParams, v: f64, accel: f64) -> f64 {
    let pos_limit = if v > p.v_switch { p.a_max * p.v_switch / v } else { p.a_max };
    if (v <= p.v_min && accel <= 0.0) || (v >= p.v_max && accel >= 0.0) {
        0.0
    } else if accel <= -p.a_max {
        -p.a_max
    } else if accel >= pos_limit {
        pos_limit
    } else {
        accel
    }
}

/// The time derivative of the state under steering rate `rate` and acceleration `accel` (before
/// the constraints, which are applied here): f1tenth_gym's `vehicle_dynamics_st`.
#[inline]
pub fn derivatives(p: &VehicleParams, s: &VehicleState, rate: f64, accel: f64) -> VehicleState {
    let sv = steering_constraint(p, s.steer, rate);
    let a = accel_constraint(p, s.v, accel);
    let lwb = p.lf + p.lr;
    // Kinematic below v_kinematic forward and in reverse (see the module docs: f1tenth_gym's
    // |v| < v_kinematic runs the unstable linear-tyre model in reverse).
    if s.v < p.v_kinematic {
        // Kinematic single-track model (vehicle_dynamics_ks), with the yaw rate's derivative
        // d/dt (v tan δ / L) and the slip held, as f1tenth_gym does.
        let (sin_d, cos_d) = s.steer.sin_cos();
        let tan_d = sin_d / cos_d;
        VehicleState {
            x: s.v * s.yaw.cos(),
            y: s.v * s.yaw.sin(),
            steer: sv,
            v: a,
            yaw: s.v / lwb * tan_d,
            yaw_rate: a / lwb * tan_d + s.v / (lwb * cos_d * cos_d) * sv,
            slip: 0.0,
        }
    } else {
        let (mu, m, i, lf, lr, h) = (p.mu, p.m, p.i, p.lf, p.lr, p.h);
        let front_load = G * lr - a * h;
        let rear_load = G * lf + a * h;
        let (c_f, c_r) = (p.c_sf * front_load, p.c_sr * rear_load);
        let (sin, cos) = (s.slip + s.yaw).sin_cos();
        let v = s.v;
        VehicleState {
            x: v * cos,
            y: v * sin,
            steer: sv,
            v: a,
            yaw: s.yaw_rate,
            yaw_rate: -mu * m / (v * i * lwb) * (lf * lf * c_f + lr * lr * c_r) * s.yaw_rate
                + mu * m / (i * lwb) * (lr * c_r - lf * c_f) * s.slip
                + mu * m / (i * lwb) * lf * c_f * s.steer,
            slip: (mu / (v * v * lwb) * (c_r * lr - c_f * lf) - 1.0) * s.yaw_rate
                - mu / (v * lwb) * (c_r + c_f) * s.slip
                + mu / (v * lwb) * c_f * s.steer,
        }
    }
}

/// One RK4 step of `h` seconds with the inputs held.
#[inline]
pub fn rk4(p: &VehicleParams, s: &VehicleState, rate: f64, accel: f64, h: f64) -> VehicleState {
    let k1 = derivatives(p, s, rate, accel);
    let k2 = derivatives(p, &s.axpy(0.5 * h, &k1), rate, accel);
    let k3 = derivatives(p, &s.axpy(0.5 * h, &k2), rate, accel);
    let k4 = derivatives(p, &s.axpy(h, &k3), rate, accel);
    VehicleState {
        x: s.x + h / 6.0 * (k1.x + 2.0 * k2.x + 2.0 * k3.x + k4.x),
        y: s.y + h / 6.0 * (k1.y + 2.0 * k2.y + 2.0 * k3.y + k4.y),
        steer: s.steer + h / 6.0 * (k1.steer + 2.0 * k2.steer + 2.0 * k3.steer + k4.steer),
        v: s.v + h / 6.0 * (k1.v + 2.0 * k2.v + 2.0 * k3.v + k4.v),
        yaw: s.yaw + h / 6.0 * (k1.yaw + 2.0 * k2.yaw + 2.0 * k3.yaw + k4.yaw),
        yaw_rate: s.yaw_rate + h / 6.0 * (k1.yaw_rate + 2.0 * k2.yaw_rate + 2.0 * k3.yaw_rate + k4.yaw_rate),
        slip: s.slip + h / 6.0 * (k1.slip + 2.0 * k2.slip + 2.0 * k3.slip + k4.slip),
    }
}

/// The driver's inputs: normalised steering and throttle in `[−1, 1]` (the env's action).
///
/// Steering `u_δ` asks for the angle `δ* = u_δ · steer_max`; a servo turns the wheels towards it
/// at the largest rate that does not overshoot within a sub-step, `v_δ = (δ* − δ) / h`, which
/// the rate limit then clips (f1tenth_gym's PID is bang-bang at the full rate, which chatters).
/// Throttle `u_a` asks for the acceleration `a = u_a · a_max` (negative brakes, then reverses),
/// which the acceleration constraint then clips.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Controls {
    /// Normalised steering in `[−1, 1]` (positive: left).
    pub steer: f64,
    /// Normalised throttle in `[−1, 1]`.
    pub throttle: f64,
}

/// One control period: `substeps` RK4 sub-steps of `h` seconds under `controls` (see
/// [`Controls`]). Inputs outside `[−1, 1]` are clipped.
#[inline]
pub fn step(p: &VehicleParams, s: &VehicleState, c: Controls, substeps: usize, h: f64) -> VehicleState {
    let target = c.steer.clamp(-1.0, 1.0) * p.steer_max;
    let accel = c.throttle.clamp(-1.0, 1.0) * p.a_max;
    let mut s = *s;
    for _ in 0..substeps {
        let rate = (target - s.steer) / h;
        s = rk4(p, &s, rate, accel, h);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: VehicleParams = VehicleParams::F1TENTH;
    const H: f64 = 0.01;

    fn run(s: VehicleState, c: Controls, seconds: f64) -> VehicleState {
        let n = (seconds / 0.05).round() as usize;
        (0..n).fold(s, |s, _| step(&P, &s, c, 5, H))
    }

    #[test]
    fn straight_line_acceleration_is_a_t_up_to_v_switch_then_power_limited() {
        let s = run(VehicleState::default(), Controls { steer: 0.0, throttle: 1.0 }, 0.5);
        // v = a_max t below v_switch (0.5 s · 9.51 = 4.755 m/s), x = a t² / 2, exactly (RK4 is exact
        // on polynomials of degree ≤ 4).
        assert!((s.v - 4.755).abs() < 1e-9, "{s:?}");
        assert!((s.x - 0.5 * 9.51 * 0.25).abs() < 1e-9, "{s:?}");
        assert!(s.y.abs() < 1e-12 && s.yaw.abs() < 1e-12);
        // Above v_switch dv/dt = a_max v_switch / v, so v² grows as 2 a_max v_switch t.
        let s0 = VehicleState { v: 8.0, ..Default::default() };
        let s1 = run(s0, Controls { steer: 0.0, throttle: 1.0 }, 0.5);
        let want = (64.0 + 2.0 * 9.51 * 7.319 * 0.5f64).sqrt();
        assert!((s1.v - want).abs() < 1e-6, "{} vs {want}", s1.v);
        // And the speed limit holds.
        let fast =
            run(VehicleState { v: 19.9, ..Default::default() }, Controls { steer: 0.0, throttle: 1.0 }, 2.0);
        // (RK4's stages may cross v_max within the last sub-step, as in f1tenth_gym: at most h·a.)
        assert!(fast.v <= 20.0 + 0.01 * 9.51 && fast.v > 19.9, "{}", fast.v);
        // Braking: −a_max.
        let b =
            run(VehicleState { v: 4.0, ..Default::default() }, Controls { steer: 0.0, throttle: -1.0 }, 0.2);
        assert!((b.v - (4.0 - 9.51 * 0.2)).abs() < 1e-9, "{}", b.v);
    }

    #[test]
    fn kinematic_cornering_has_yaw_rate_v_tan_delta_over_l() {
        let v = 0.3;
        let s0 = VehicleState { v, ..Default::default() };
        let c = Controls { steer: 0.5, throttle: 0.0 };
        let s = run(s0, c, 1.0);
        let delta = 0.5 * P.steer_max;
        assert!((s.steer - delta).abs() < 1e-12, "steering reached its target: {}", s.steer);
        let want = v * delta.tan() / P.wheelbase();
        // (The yaw-rate state integrates d/dt (v tan δ / L) through the steering ramp: RK4 error.)
        assert!((s.yaw_rate - want).abs() < 1e-7, "{} vs {want}", s.yaw_rate);
        // Yaw over one more second grows by exactly that rate (steady state).
        let s2 = run(s, c, 1.0);
        assert!(((s2.yaw - s.yaw) - want).abs() < 1e-9);
        // And the path is the circle of radius L / tan δ.
        let r = P.wheelbase() / delta.tan();
        let centre = (s.x - r * s.yaw.sin(), s.y + r * s.yaw.cos());
        let d = ((s2.x - centre.0).powi(2) + (s2.y - centre.1).powi(2)).sqrt();
        assert!((d - r).abs() < 1e-6, "{d} vs {r}");
    }

    #[test]
    fn coasting_keeps_speed_and_energy_and_goes_straight() {
        for v in [0.2, 3.0, 12.0] {
            let s = run(VehicleState { v, yaw: 0.7, ..Default::default() }, Controls::default(), 3.0);
            assert!((s.v - v).abs() < 1e-12, "kinetic energy m v²/2 is conserved without inputs");
            assert!(
                (s.x - v * 3.0 * 0.7f64.cos()).abs() < 1e-9 && (s.y - v * 3.0 * 0.7f64.sin()).abs() < 1e-9
            );
        }
        // In the dynamic regime, with the wheels turned the speed stays (no drag in the model),
        // and the yaw rate settles to a finite steady state below the kinematic v tan δ / L
        // (this car understeers) and the lateral acceleration v ψ̇ stays below the grip μ g.
        let s =
            run(VehicleState { v: 5.0, ..Default::default() }, Controls { steer: 0.3, throttle: 0.0 }, 4.0);
        let s2 = run(s, Controls { steer: 0.3, throttle: 0.0 }, 0.5);
        assert!((s2.v - 5.0).abs() < 1e-12);
        assert!((s2.yaw_rate - s.yaw_rate).abs() < 1e-6, "steady state: {} {}", s.yaw_rate, s2.yaw_rate);
        let kin = 5.0 * (0.3 * P.steer_max).tan() / P.wheelbase();
        assert!(s.yaw_rate > 0.0 && s.yaw_rate < kin, "{} vs {kin}", s.yaw_rate);
        assert!(s.v * s.yaw_rate < P.mu * G * 1.05, "{}", s.v * s.yaw_rate);
    }

    #[test]
    fn mirrored_steering_mirrors_the_path() {
        let mut a = VehicleState { v: 1.0, ..Default::default() };
        let mut b = a;
        for k in 0..80 {
            let steer = ((k as f64) * 0.21).sin();
            let throttle = 0.4 + 0.6 * ((k as f64) * 0.13).cos();
            a = step(&P, &a, Controls { steer, throttle }, 5, H);
            b = step(&P, &b, Controls { steer: -steer, throttle }, 5, H);
            assert_eq!(a.x, b.x);
            assert_eq!(a.y, -b.y);
            assert_eq!(a.yaw, -b.yaw);
            assert_eq!(a.slip, -b.slip);
            assert_eq!(a.v, b.v);
        }
        assert!(a.v > P.v_kinematic, "the run reached the dynamic regime: {}", a.v);
    }

    /// Full reverse with the wheels turned for 20 s (what a camera learner did on seed 1 of the
    /// racing experiment): the state stays finite, the speed at its −5 m/s limit, and the yaw
    /// rate at the kinematic `v tan δ / L` (the dynamic model's linear tyres diverge in reverse).
    #[test]
    fn reversing_stays_finite() {
        let mut s = VehicleState { v: 1.0, ..Default::default() };
        for k in 0..400 {
            let steer = if k < 200 { 0.3 } else { -1.0 };
            s = step(&P, &s, Controls { steer, throttle: -1.0 }, 5, H);
            assert!(
                [s.x, s.y, s.v, s.yaw, s.yaw_rate, s.slip, s.steer].iter().all(|v| v.is_finite()),
                "{k}: {s:?}"
            );
        }
        // (The limit zeroes the acceleration from the sub-step where v ≤ v_min: RK4 overshoots it a little.)
        assert!((s.v - P.v_min).abs() < 0.05, "{}", s.v);
        let kin = s.v / (P.lf + P.lr) * s.steer.tan();
        assert!((s.yaw_rate - kin).abs() < 0.01 * kin.abs(), "{} vs {kin}", s.yaw_rate);
    }

    #[test]
    fn constraints_match_f1tenth() {
        assert_eq!(steering_constraint(&P, 0.4189, 1.0), 0.0);
        assert_eq!(steering_constraint(&P, 0.4189, -1.0), -1.0);
        assert_eq!(steering_constraint(&P, 0.0, 10.0), 3.2);
        assert_eq!(accel_constraint(&P, 10.0, 100.0), 9.51 * 7.319 / 10.0);
        assert_eq!(accel_constraint(&P, -5.0, -1.0), 0.0);
        assert_eq!(accel_constraint(&P, 0.0, -100.0), -9.51);
    }
}
