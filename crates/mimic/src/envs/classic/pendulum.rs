//! Pendulum-v1: swing a pendulum up and hold it inverted with a bounded torque.
//!
//! Gymnasium 1.4.0, `gymnasium/envs/classic_control/pendulum.py`. θ = 0 is upright; with
//! u = clip(a, −2, 2), g = 10, m = l = 1, dt = 0.05:
//!
//! ```text
//! cost = norm(θ)² + 0.1·θ̇² + 0.001·u²            (norm wraps θ to [−π, π))
//! θ̇ ← clip(θ̇ + (3g/(2l)·sin θ + 3/(m l²)·u)·dt, −8, 8);   θ ← θ + θ̇·dt
//! ```
//!
//! reward = −cost (of the state before the step); never terminates (the time limit truncates at
//! 200). The observation is float32 `[cos θ, sin θ, θ̇]`. Under NumPy 2 the action stays float32,
//! so `0.001·u²` and `3/(m l²)·u` are float32 products added to float64
//! (`shared/reference/GYMNASIUM-PARITY.md` §2). `reset(seed)` draws
//! `uniform(low=[−π, −1], high=[π, 1])`.

use std::f64::consts::PI;

use crate::env::seeding::GymRng;
use crate::env::{
    check_obs_buffer, reseed, Action, Env, EnvError, EnvSpec, Simulator, Snapshot, Space, Step,
};

/// Registered id.
pub(super) const ID: &str = "Pendulum-v1";

const MAX_SPEED: f64 = 8.0;
const MAX_TORQUE: f32 = 2.0;
const DT: f64 = 0.05;
const G: f64 = 10.0;
const M: f64 = 1.0;
const L: f64 = 1.0;

/// Python's (and NumPy's) float `%`: the remainder with the sign of the divisor.
fn py_mod(a: f64, b: f64) -> f64 {
    let m = a % b; // C fmod, exact
    if m != 0.0 {
        if (b < 0.0) != (m < 0.0) {
            m + b
        } else {
            m
        }
    } else {
        0.0f64.copysign(b)
    }
}

/// `angle_normalize(x) = ((x + π) % (2π)) − π`, in [−π, π).
pub(crate) fn angle_normalize(x: f64) -> f64 {
    py_mod(x + PI, 2.0 * PI) - PI
}

/// Pendulum-v1 without its time limit (use [`crate::envs::make`] for the registered env).
#[derive(Clone, Debug)]
pub struct Pendulum {
    spec: EnvSpec,
    /// `[θ, θ̇]`.
    state: [f64; 2],
    /// The last clipped torque, for rendering (Gymnasium's `last_u`); NaN before the first step.
    last_u: f32,
    rng: Option<GymRng>,
    has_state: bool,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

impl Pendulum {
    /// A Pendulum (g = 10) with no state yet: call `reset(Some(seed))` first.
    pub fn new() -> Self {
        let high = vec![1.0f32, 1.0, MAX_SPEED as f32];
        let spec = EnvSpec {
            id: ID.into(),
            observation_space: Space::flat_box(high.iter().map(|h| -h).collect(), high),
            action_space: Space::flat_box(vec![-MAX_TORQUE], vec![MAX_TORQUE]),
            max_episode_steps: None,
            reward_threshold: None,
        };
        Self { spec, state: [0.0; 2], last_u: f32::NAN, rng: None, has_state: false }
    }

    fn write_obs(&self, obs: &mut [f32]) {
        let [theta, thetadot] = self.state;
        obs[0] = theta.cos() as f32;
        obs[1] = theta.sin() as f32;
        obs[2] = thetadot as f32;
    }
}

impl Env for Pendulum {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        check_obs_buffer(&self.spec, obs)?;
        reseed(&mut self.rng, seed, ID)?;
        let rng = self.rng.as_mut().expect("reseed leaves a generator");
        // high = [DEFAULT_X, DEFAULT_Y] = [π, 1]; self.np_random.uniform(low=-high, high=high)
        let th = rng.uniform(-PI, PI);
        let thdot = rng.uniform(-1.0, 1.0);
        self.state = [th, thdot];
        self.last_u = f32::NAN;
        self.has_state = true;
        self.write_obs(obs);
        Ok(())
    }

    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        let a = super::continuous_scalar(&self.spec, action)?;
        check_obs_buffer(&self.spec, obs)?;
        if !self.has_state {
            return Err(super::needs_reset(&self.spec));
        }
        let [th, thdot] = self.state;
        // u = np.clip(u, -self.max_torque, self.max_torque)[0]: a float32
        let u: f32 = a.clamp(-MAX_TORQUE, MAX_TORQUE);
        self.last_u = u;
        // costs = angle_normalize(th) ** 2 + 0.1 * thdot**2 + 0.001 * (u**2)
        let costs = super::np_square(angle_normalize(th))
            + 0.1 * super::np_square(thdot)
            + (0.001f32 * super::np_square_f32(u)) as f64;
        // newthdot = thdot + (3 * g / (2 * l) * np.sin(th) + 3.0 / (m * l**2) * u) * dt
        let torque_term: f32 = (3.0 / (M * (L * L))) as f32 * u;
        let newthdot = thdot + (3.0 * G / (2.0 * L) * th.sin() + torque_term as f64) * DT;
        let newthdot = newthdot.clamp(-MAX_SPEED, MAX_SPEED);
        let newth = th + newthdot * DT;
        self.state = [newth, newthdot];
        self.write_obs(obs);
        Ok(Step { reward: -costs, terminated: false, truncated: false })
    }

    /// A 9x5 picture of the rod from the pivot `o` (θ = 0 points up), then θ, θ̇ and the torque.
    fn render_text(&self) -> String {
        const W: usize = 9;
        const H: usize = 5;
        let [th, thdot] = self.state;
        let mut grid = vec![vec![' '; W]; H];
        let (cx, cy) = (W / 2, H / 2);
        for k in 1..=4 {
            let r = k as f64 / 4.0;
            let x = (cx as f64 + 2.0 * r * 2.0 * th.sin()).round() as isize;
            let y = (cy as f64 - r * 2.0 * th.cos()).round() as isize;
            if (0..W as isize).contains(&x) && (0..H as isize).contains(&y) {
                grid[y as usize][x as usize] = if k == 4 { '@' } else { '*' };
            }
        }
        grid[cy][cx] = 'o';
        let mut out: Vec<String> = grid.into_iter().map(|r| r.into_iter().collect()).collect();
        out.push(format!(
            "θ={:+.2} θ̇={thdot:+.2} u={:+.2}",
            angle_normalize(th),
            if self.last_u.is_nan() { 0.0 } else { self.last_u }
        ));
        out.join("\n")
    }
}

impl Simulator for Pendulum {
    /// `[θ, θ̇]` in float64 (θ not wrapped, as in Gymnasium).
    fn state(&self) -> &[f64] {
        &self.state
    }

    /// `extra = [last_u]` (NaN before the first step).
    fn snapshot(&self) -> Snapshot {
        Snapshot {
            env_id: ID.into(),
            state: self.state.to_vec(),
            extra: vec![self.last_u as f64],
            rng: self.rng.clone(),
            elapsed_steps: 0,
            started: self.has_state,
        }
    }

    fn restore(&mut self, snapshot: &Snapshot) -> Result<(), EnvError> {
        super::check_snapshot(&self.spec, snapshot, 2, 1)?;
        self.state.copy_from_slice(&snapshot.state);
        self.last_u = snapshot.extra[0] as f32;
        self.rng = snapshot.rng.clone();
        self.has_state = snapshot.started;
        Ok(())
    }

    fn boxed_clone(&self) -> Box<dyn Simulator> {
        Box::new(self.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_normalize_matches_python_modulo() {
        // python: ((x + np.pi) % (2 * np.pi)) - np.pi
        assert_eq!(angle_normalize(0.0), 0.0);
        assert_eq!(angle_normalize(PI), -PI);
        assert!((angle_normalize(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-12);
        assert!((angle_normalize(7.0) - (7.0 - 2.0 * PI)).abs() < 1e-12);
        assert_eq!(py_mod(-1.0, 3.0), 2.0);
        assert_eq!(py_mod(1.0, -3.0), -2.0);
    }
}
