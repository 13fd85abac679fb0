//! Vector environments: N copies stepped together, with Gymnasium's next-step autoreset.
//!
//! [`VecEnv`] owns N environments and one batched buffer each for observations (`N × obs_dim`
//! `f32`, row-major), rewards, `terminated` and `truncated`. Stepping writes into those buffers:
//! no allocation per step. Copies can be stepped on threads with rayon ([`VecEnv::set_parallel`]);
//! for cheap environments (CartPole steps in nanoseconds) one thread is faster.
//!
//! ## Autoreset: Gymnasium's `AutoresetMode.NEXT_STEP` (its default)
//! When copy `i` ends (terminated or truncated) at step `t`, step `t` returns that copy's final
//! observation, reward and flags as usual. At step `t + 1` the action given for copy `i` is
//! **ignored**: the copy is reset (with `reset(None)`, continuing its own generator) and the step
//! returns the reset observation with reward 0 and both flags false. So a learner sees every final
//! observation in the ordinary observation buffer, and must not store the transition from a final
//! observation to the next reset observation (use [`VecEnv::autoreset_mask`], true for copies
//! whose step was a reset, to skip them). Adapters that want Gymnasium's `SAME_STEP` mode
//! (Stable-Baselines3's `VecEnv`) call [`VecEnv::reset_ended`] after each step.
//!
//! ## Seeding
//! `reset(Some(s))` seeds copy `i` with `s + i`, as Gymnasium's vector envs do for an integer seed.

use rayon::prelude::*;

use super::{Action, Env, EnvError, EnvSpec};

/// N copies of an environment stepped together (see the module docs).
pub struct VecEnv<E> {
    envs: Vec<E>,
    spec: EnvSpec,
    obs_dim: usize,
    obs: Vec<f32>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    /// Copy ended at the previous step, so its next step is a reset.
    needs_reset: Vec<bool>,
    /// This step was a reset for the copy (its action was ignored).
    autoreset: Vec<bool>,
    parallel: bool,
    started: bool,
}

impl<E: Env> VecEnv<E> {
    /// Wrap `envs` (at least one; all with the same spec).
    pub fn new(envs: Vec<E>) -> Result<Self, EnvError> {
        let first =
            envs.first().ok_or_else(|| EnvError::Make("a vector env needs at least one copy".into()))?;
        let spec = first.spec().clone();
        if let Some(i) = envs.iter().position(|e| e.spec() != &spec) {
            return Err(EnvError::Make(format!(
                "vector env copy {i} is {} but copy 0 is {}",
                envs[i].spec().id,
                spec.id
            )));
        }
        let n = envs.len();
        let obs_dim = spec.observation_space.flat_dim();
        Ok(Self {
            envs,
            spec,
            obs_dim,
            obs: vec![0.0; n * obs_dim],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            needs_reset: vec![false; n],
            autoreset: vec![false; n],
            parallel: false,
            started: false,
        })
    }

    /// Build `n` copies with `make`.
    pub fn from_fn(n: usize, make: impl Fn() -> E) -> Result<Self, EnvError> {
        Self::new((0..n).map(|_| make()).collect())
    }

    /// Step copies on rayon's thread pool (true) or one after another (false, the default).
    pub fn set_parallel(&mut self, parallel: bool) {
        self.parallel = parallel;
    }

    /// Number of copies.
    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }
    /// The shared spec.
    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    /// Flat observation length of one copy.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    /// All observations, `num_envs × obs_dim`, row-major.
    pub fn observations(&self) -> &[f32] {
        &self.obs
    }
    /// Observation of copy `i`.
    pub fn obs(&self, i: usize) -> &[f32] {
        &self.obs[i * self.obs_dim..(i + 1) * self.obs_dim]
    }
    /// Rewards of the last step.
    pub fn rewards(&self) -> &[f64] {
        &self.rewards
    }
    /// `terminated` flags of the last step.
    pub fn terminated(&self) -> &[bool] {
        &self.terminated
    }
    /// `truncated` flags of the last step.
    pub fn truncated(&self) -> &[bool] {
        &self.truncated
    }
    /// True for copies whose last step was an autoreset (action ignored, reward 0).
    pub fn autoreset_mask(&self) -> &[bool] {
        &self.autoreset
    }
    /// The copies themselves.
    pub fn envs(&self) -> &[E] {
        &self.envs
    }

    /// Reset every copy; `Some(s)` seeds copy `i` with `s + i`.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<(), EnvError> {
        let d = self.obs_dim;
        for (i, (env, obs)) in self.envs.iter_mut().zip(self.obs.chunks_mut(d)).enumerate() {
            env.reset(seed.map(|s| s + i as u64), obs)?;
        }
        self.rewards.fill(0.0);
        self.terminated.fill(false);
        self.truncated.fill(false);
        self.needs_reset.fill(false);
        self.autoreset.fill(false);
        self.started = true;
        Ok(())
    }

    /// Step every copy with its action (`actions.len() == num_envs`), with next-step autoreset.
    pub fn step(&mut self, actions: &[Action]) -> Result<(), EnvError> {
        if !self.started {
            return Err(EnvError::NeedsReset {
                env: self.spec.id.clone(),
                what: "VecEnv::step before reset",
            });
        }
        if actions.len() != self.envs.len() {
            return Err(EnvError::Make(format!(
                "{}: got {} actions for {} copies",
                self.spec.id,
                actions.len(),
                self.envs.len()
            )));
        }
        let d = self.obs_dim;
        let one = |(((((env, obs), a), r), (te, tr)), (nr, ar)): (
            ((((&mut E, &mut [f32]), &Action), &mut f64), (&mut bool, &mut bool)),
            (&mut bool, &mut bool),
        )|
         -> Result<(), EnvError> {
            if *nr {
                // Gymnasium NEXT_STEP autoreset: this step resets the copy and ignores its action.
                env.reset(None, obs)?;
                *r = 0.0;
                *te = false;
                *tr = false;
                *nr = false;
                *ar = true;
            } else {
                let s = env.step(a, obs)?;
                *r = s.reward;
                *te = s.terminated;
                *tr = s.truncated;
                *nr = s.done();
                *ar = false;
            }
            Ok(())
        };
        if self.parallel {
            let flags = self.terminated.par_iter_mut().zip(self.truncated.par_iter_mut());
            let resets = self.needs_reset.par_iter_mut().zip(self.autoreset.par_iter_mut());
            self.envs
                .par_iter_mut()
                .zip(self.obs.par_chunks_mut(d))
                .zip(actions.par_iter())
                .zip(self.rewards.par_iter_mut())
                .zip(flags)
                .zip(resets)
                .try_for_each(one)
        } else {
            let flags = self.terminated.iter_mut().zip(self.truncated.iter_mut());
            let resets = self.needs_reset.iter_mut().zip(self.autoreset.iter_mut());
            self.envs
                .iter_mut()
                .zip(self.obs.chunks_mut(d))
                .zip(actions.iter())
                .zip(self.rewards.iter_mut())
                .zip(flags)
                .zip(resets)
                .try_for_each(one)
        }
    }

    /// Gymnasium's `AutoresetMode.SAME_STEP`, for adapters that want it (Stable-Baselines3's
    /// `VecEnv`): reset now every copy whose episode ended at the last step, copying its final
    /// observation into row `i` of `final_obs` (`num_envs × obs_dim`; other rows untouched) and
    /// putting the reset observation in the observation buffer. Rewards and flags keep the ending
    /// step's values; the next [`step`](Self::step) then steps every copy with its action.
    pub fn reset_ended(&mut self, final_obs: &mut [f32]) -> Result<(), EnvError> {
        let d = self.obs_dim;
        if final_obs.len() != self.obs.len() {
            return Err(EnvError::Make(format!(
                "{}: final_obs holds {} numbers, the observations {}",
                self.spec.id,
                final_obs.len(),
                self.obs.len()
            )));
        }
        for (i, env) in self.envs.iter_mut().enumerate() {
            if self.needs_reset[i] {
                let row = i * d..(i + 1) * d;
                final_obs[row.clone()].copy_from_slice(&self.obs[row.clone()]);
                env.reset(None, &mut self.obs[row])?;
                self.needs_reset[i] = false;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{Space, Step};

    /// Counts steps; ends (terminated) after `len` steps; the observation is [count, reset_count].
    struct Counter {
        spec: EnvSpec,
        len: usize,
        t: usize,
        resets: usize,
    }
    impl Counter {
        fn new(len: usize) -> Self {
            let spec = EnvSpec {
                id: "Counter".into(),
                observation_space: Space::flat_box(vec![0.0; 2], vec![1e9; 2]),
                action_space: Space::discrete(2),
                max_episode_steps: None,
                reward_threshold: None,
            };
            Self { spec, len, t: 0, resets: 0 }
        }
    }
    impl Env for Counter {
        fn spec(&self) -> &EnvSpec {
            &self.spec
        }
        fn reset(&mut self, _seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
            self.t = 0;
            self.resets += 1;
            obs.copy_from_slice(&[0.0, self.resets as f32]);
            Ok(())
        }
        fn step(&mut self, a: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
            crate::env::check_action(&self.spec, a)?;
            self.t += 1;
            obs.copy_from_slice(&[self.t as f32, self.resets as f32]);
            Ok(Step { reward: 1.0, terminated: self.t == self.len, truncated: false })
        }
    }

    #[test]
    fn next_step_autoreset_ignores_the_action_and_returns_the_reset_observation() {
        let mut v = VecEnv::new(vec![Counter::new(2), Counter::new(3)]).unwrap();
        v.reset(Some(0)).unwrap();
        let a = vec![Action::Discrete(0); 2];
        v.step(&a).unwrap(); // t = 1, 1
        v.step(&a).unwrap(); // copy 0 terminates at t = 2
        assert_eq!(v.terminated(), &[true, false]);
        assert_eq!(v.obs(0), &[2.0, 1.0]); // the final observation is the ordinary one
                                           // The next step resets copy 0 even though its action is invalid: it is ignored.
        v.step(&[Action::Discrete(7), Action::Discrete(1)]).unwrap();
        assert_eq!(v.autoreset_mask(), &[true, false]);
        assert_eq!(v.rewards(), &[0.0, 1.0]);
        assert_eq!(v.terminated(), &[false, true]);
        assert_eq!(v.obs(0), &[0.0, 2.0]);
        v.step(&a).unwrap();
        assert_eq!(v.autoreset_mask(), &[false, true]);
        assert_eq!(v.obs(0), &[1.0, 2.0]);
    }

    #[test]
    fn same_step_autoreset_resets_ended_copies_at_once() {
        let mut v = VecEnv::new(vec![Counter::new(2), Counter::new(3)]).unwrap();
        v.reset(Some(0)).unwrap();
        let a = vec![Action::Discrete(0); 2];
        let mut fin = vec![-1.0; 4];
        v.step(&a).unwrap();
        v.reset_ended(&mut fin).unwrap();
        assert_eq!(fin, [-1.0; 4]); // nothing ended
        v.step(&a).unwrap(); // copy 0 terminates at t = 2
        v.reset_ended(&mut fin).unwrap();
        assert_eq!(&fin[..2], &[2.0, 1.0]); // its final observation
        assert_eq!(&fin[2..], &[-1.0, -1.0]);
        assert_eq!(v.obs(0), &[0.0, 2.0]); // already reset
        assert_eq!((v.terminated(), v.rewards()), (&[true, false][..], &[1.0, 1.0][..]));
        // The next step acts on the fresh episode: no ignored action, no zero-reward step.
        v.step(&a).unwrap();
        assert_eq!(v.autoreset_mask(), &[false, false]);
        assert_eq!((v.obs(0), v.rewards()), (&[1.0, 2.0][..], &[1.0, 1.0][..]));
        assert!(v.reset_ended(&mut [0.0; 3]).is_err());
    }

    #[test]
    fn parallel_and_sequential_stepping_agree() {
        let run = |parallel: bool| {
            let mut v = VecEnv::from_fn(8, || Counter::new(5)).unwrap();
            v.set_parallel(parallel);
            v.reset(Some(3)).unwrap();
            let mut seen = Vec::new();
            for k in 0..20 {
                let a: Vec<Action> = (0..8).map(|i| Action::Discrete((i + k) % 2)).collect();
                v.step(&a).unwrap();
                seen.extend_from_slice(v.observations());
                seen.extend(v.rewards().iter().map(|&r| r as f32));
            }
            seen
        };
        assert_eq!(run(false), run(true));
    }

    #[test]
    fn errors_instead_of_panics() {
        let mut v = VecEnv::from_fn(2, || Counter::new(5)).unwrap();
        assert!(v.step(&[Action::Discrete(0), Action::Discrete(0)]).is_err());
        v.reset(Some(0)).unwrap();
        assert!(v.step(&[Action::Discrete(0)]).is_err());
        assert!(v.step(&[Action::Discrete(0), Action::Discrete(5)]).is_err());
        assert!(VecEnv::<Counter>::new(vec![]).is_err());
    }
}
