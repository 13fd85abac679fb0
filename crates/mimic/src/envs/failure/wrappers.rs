//! Two wrappers for the failure experiments, general over any [`Simulator`]:
//! - [`FrameStack`]: the observation is the last `k` observations concatenated, oldest first
//!   (Gymnasium's `FrameStackObservation` with `padding_type="reset"`: after `reset` every slot
//!   holds the first observation). History for a Markovian learner: BC and DAgger on the
//!   wrapped env learn from `k` frames with no change to either.
//! - [`Discretized`] with an [`ActionGrid`]: a `Box` action space seen as `Discrete(n)`, a grid
//!   of `per_dim` evenly spaced values per coordinate (index ↔ action); a categorical policy
//!   head is then the discrete BC stack unchanged. [`ActionGrid::nearest`] maps an expert's
//!   continuous label to its grid index.
//!
//! Both pass [`Simulator::state`] through (a privileged expert still reads the inner state) and
//! allocate nothing per step.

use crate::env::{
    check_obs_buffer, Action, ActionVec, Env, EnvError, EnvSpec, Simulator, Snapshot, Space, Step,
};

/// The last `k` observations of an env, concatenated (module docs).
pub struct FrameStack {
    inner: Box<dyn Simulator>,
    spec: EnvSpec,
    k: usize,
    /// `k · d` numbers, oldest frame first.
    frames: Vec<f32>,
    latest: Vec<f32>,
}

impl FrameStack {
    /// Stack `k ≥ 1` frames of `inner` (which must have a `Box` observation space). The id is
    /// `INNER+stackK`.
    pub fn new(inner: Box<dyn Simulator>, k: usize) -> Result<Self, EnvError> {
        let ispec = inner.spec().clone();
        let Space::Box(b) = &ispec.observation_space else {
            return Err(EnvError::Make(format!(
                "FrameStack needs a Box observation space, {} has {}",
                ispec.id, ispec.observation_space
            )));
        };
        if k == 0 {
            return Err(EnvError::Make("FrameStack needs k ≥ 1 frames".into()));
        }
        let d = b.dim();
        let low: Vec<f32> = (0..k).flat_map(|_| b.low().iter().copied()).collect();
        let high: Vec<f32> = (0..k).flat_map(|_| b.high().iter().copied()).collect();
        let spec = EnvSpec {
            id: format!("{}+stack{k}", ispec.id),
            observation_space: Space::flat_box(low, high),
            ..ispec
        };
        Ok(Self { inner, spec, k, frames: vec![0.0; k * d], latest: vec![0.0; d] })
    }
    /// Frames stacked.
    pub fn k(&self) -> usize {
        self.k
    }
}

impl Env for FrameStack {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        check_obs_buffer(&self.spec, obs)?;
        self.inner.reset(seed, &mut self.latest)?;
        let d = self.latest.len();
        for f in self.frames.chunks_exact_mut(d) {
            f.copy_from_slice(&self.latest);
        }
        obs.copy_from_slice(&self.frames);
        Ok(())
    }
    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        check_obs_buffer(&self.spec, obs)?;
        let s = self.inner.step(action, &mut self.latest)?;
        let d = self.latest.len();
        self.frames.copy_within(d.., 0);
        let n = self.frames.len();
        self.frames[n - d..].copy_from_slice(&self.latest);
        obs.copy_from_slice(&self.frames);
        Ok(s)
    }
    fn render_text(&self) -> String {
        self.inner.render_text()
    }
}

impl Simulator for FrameStack {
    fn state(&self) -> &[f64] {
        self.inner.state()
    }
    /// The inner snapshot, with the frames appended to `extra`.
    fn snapshot(&self) -> Snapshot {
        let mut s = self.inner.snapshot();
        s.extra.extend(self.frames.iter().map(|&v| v as f64));
        s
    }
    fn restore(&mut self, snapshot: &Snapshot) -> Result<(), EnvError> {
        let n = self.frames.len();
        if snapshot.extra.len() < n {
            return Err(EnvError::BadSnapshot {
                env: self.spec.id.clone(),
                why: "no frames in the snapshot".into(),
            });
        }
        let mut inner = snapshot.clone();
        let frames = inner.extra.split_off(inner.extra.len() - n);
        self.inner.restore(&inner)?;
        for (f, v) in self.frames.iter_mut().zip(frames) {
            *f = v as f32;
        }
        Ok(())
    }
    fn boxed_clone(&self) -> Box<dyn Simulator> {
        Box::new(Self {
            inner: self.inner.boxed_clone(),
            spec: self.spec.clone(),
            k: self.k,
            frames: self.frames.clone(),
            latest: self.latest.clone(),
        })
    }
}

/// A grid of `per_dim` evenly spaced values per coordinate of a bounded `Box`; index `i` is
/// row-major over the coordinates (the first coordinate varies slowest).
///
/// ```
/// use mimic::envs::failure::ActionGrid;
/// let g = ActionGrid::new(&[-1.0], &[1.0], 5).unwrap();
/// assert_eq!(g.len(), 5);
/// assert_eq!(g.action(1).as_slice(), &[-0.5]);
/// assert_eq!(g.nearest(&[0.3]), 3);  // 0.3 is nearest 0.5
/// assert_eq!(g.nearest(&[-7.0]), 0);
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct ActionGrid {
    low: Vec<f32>,
    high: Vec<f32>,
    per_dim: usize,
}

impl ActionGrid {
    /// The grid over `[low, high]` (finite, `low < high`), `per_dim ≥ 2` values per coordinate.
    pub fn new(low: &[f32], high: &[f32], per_dim: usize) -> Result<Self, EnvError> {
        let ok = low.len() == high.len()
            && !low.is_empty()
            && per_dim >= 2
            && low.iter().zip(high).all(|(l, h)| l.is_finite() && h.is_finite() && l < h)
            && per_dim.checked_pow(low.len() as u32).is_some();
        if !ok {
            return Err(EnvError::Make(format!(
                "an action grid needs finite bounds low < high and at least 2 values per coordinate (got {low:?}, {high:?}, {per_dim})"
            )));
        }
        Ok(Self { low: low.to_vec(), high: high.to_vec(), per_dim })
    }
    /// The grid over a bounded `Box` space.
    pub fn for_space(space: &Space, per_dim: usize) -> Result<Self, EnvError> {
        match space {
            Space::Box(b) => Self::new(b.low(), b.high(), per_dim),
            Space::Discrete(_) => Err(EnvError::Make("an action grid needs a Box action space".into())),
        }
    }
    /// Number of grid points.
    pub fn len(&self) -> usize {
        self.per_dim.pow(self.low.len() as u32)
    }
    /// Never empty.
    pub fn is_empty(&self) -> bool {
        false
    }
    fn value(&self, j: usize, i: usize) -> f32 {
        let t = i as f32 / (self.per_dim - 1) as f32;
        self.low[j] + t * (self.high[j] - self.low[j])
    }
    /// The continuous action of grid index `i` (`i < len()`).
    pub fn action(&self, i: usize) -> ActionVec {
        let d = self.low.len();
        let mut out = ActionVec::from_elem(0.0, d);
        let mut rest = i;
        for j in (0..d).rev() {
            out[j] = self.value(j, rest % self.per_dim);
            rest /= self.per_dim;
        }
        out
    }
    /// The index of the grid point nearest to `a` (per coordinate, ties to the lower value).
    pub fn nearest(&self, a: &[f32]) -> usize {
        let mut idx = 0;
        for (j, &x) in a.iter().enumerate().take(self.low.len()) {
            let t = ((x - self.low[j]) / (self.high[j] - self.low[j]) * (self.per_dim - 1) as f32)
                .clamp(0.0, (self.per_dim - 1) as f32);
            let k = if t.is_nan() { 0 } else { (t - 0.5).ceil().max(0.0) as usize };
            idx = idx * self.per_dim + k.min(self.per_dim - 1);
        }
        idx
    }
}

/// An env with a bounded `Box` action space seen through an [`ActionGrid`] as `Discrete(n)`.
pub struct Discretized {
    inner: Box<dyn Simulator>,
    spec: EnvSpec,
    grid: ActionGrid,
}

impl Discretized {
    /// Wrap `inner` with `per_dim` values per action coordinate. The id is `INNER+gridN`.
    pub fn new(inner: Box<dyn Simulator>, per_dim: usize) -> Result<Self, EnvError> {
        let grid = ActionGrid::for_space(&inner.spec().action_space, per_dim)?;
        let ispec = inner.spec().clone();
        let spec = EnvSpec {
            id: format!("{}+grid{per_dim}", ispec.id),
            action_space: Space::discrete(grid.len()),
            ..ispec
        };
        Ok(Self { inner, spec, grid })
    }
    /// The grid.
    pub fn grid(&self) -> &ActionGrid {
        &self.grid
    }
}

impl Env for Discretized {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        self.inner.reset(seed, obs)
    }
    fn step(&mut self, action: &Action, obs: &mut [f32]) -> Result<Step, EnvError> {
        crate::env::check_action(&self.spec, action)?;
        let i = action.as_discrete().expect("checked: discrete");
        self.inner.step(&Action::Continuous(self.grid.action(i)), obs)
    }
    fn render_text(&self) -> String {
        self.inner.render_text()
    }
}

impl Simulator for Discretized {
    fn state(&self) -> &[f64] {
        self.inner.state()
    }
    fn snapshot(&self) -> Snapshot {
        self.inner.snapshot()
    }
    fn restore(&mut self, snapshot: &Snapshot) -> Result<(), EnvError> {
        self.inner.restore(snapshot)
    }
    fn boxed_clone(&self) -> Box<dyn Simulator> {
        Box::new(Self { inner: self.inner.boxed_clone(), spec: self.spec.clone(), grid: self.grid.clone() })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::check::{check_env, CheckConfig};

    #[test]
    fn frame_stack_shifts_and_fills_with_the_first_observation() {
        let mut env = FrameStack::new(crate::envs::make("Cue-v0").unwrap(), 3).unwrap();
        let mut obs = [0.0f32; 9];
        env.reset(Some(4), &mut obs).unwrap();
        let first = [obs[0], obs[1], obs[2]];
        assert_ne!(first[2], 0.0, "the cue is in the first observation");
        assert_eq!(&obs[3..6], &first);
        assert_eq!(&obs[6..9], &first);
        env.step(&Action::continuous(&[1.0]), &mut obs).unwrap();
        assert_eq!(&obs[0..3], &first);
        assert_eq!(&obs[3..6], &first);
        assert_eq!(&obs[6..9], &[0.25, 0.25, 0.0]);
        env.step(&Action::continuous(&[0.0]), &mut obs).unwrap();
        env.step(&Action::continuous(&[0.0]), &mut obs).unwrap();
        assert_eq!(&obs[0..3], &[0.25, 0.25, 0.0], "the first frame has left the window");
    }

    #[test]
    fn wrappers_satisfy_the_env_contract() {
        for k in [1, 4] {
            let make = move || -> Box<dyn Simulator> {
                Box::new(FrameStack::new(crate::envs::make("Cue-v0").unwrap(), k).unwrap())
            };
            check_env(&make, &CheckConfig::default()).unwrap();
        }
        let make = || -> Box<dyn Simulator> {
            Box::new(Discretized::new(crate::envs::make("MultiRoute-v0").unwrap(), 3).unwrap())
        };
        check_env(&make, &CheckConfig::default()).unwrap();
        let g = ActionGrid::new(&[-1.0, 0.0], &[1.0, 2.0], 3).unwrap();
        for i in 0..g.len() {
            assert_eq!(g.nearest(&g.action(i)), i);
        }
        assert!(ActionGrid::new(&[0.0], &[f32::INFINITY], 3).is_err());
        assert!(FrameStack::new(crate::envs::make("FrozenLake-v1").unwrap(), 2).is_err());
    }
}
