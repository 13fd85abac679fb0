//! `mimic._core`: the Rust side of mimic's Python package.
//!
//! Thin bindings over the `mimic` library; the Gymnasium classes (`mimic.make`, `mimic.make_vec`)
//! live in Python (`python/mimic/__init__.py`) on top of these:
//! - [`PyEnv`] (`_core.Env`): one environment; `reset`/`step` return fresh NumPy arrays.
//! - [`PyVecEnv`] (`_core.VecEnv`): N copies stepped in Rust with the GIL released (Gymnasium's
//!   next-step autoreset, `mimic::env::vector::VecEnv`), results copied into NumPy arrays that are
//!   allocated once and reused.
//! - `read_dataset` / `write_dataset`: Minari-layout Parquet (a file or a dataset folder) to and
//!   from dicts of NumPy arrays.
//! - [`PyPolicy`] (`_core.Policy`): a mimic run folder (BC, DAgger, DQN, FQI, online-Q, tabular
//!   or linear value runs) acting greedily.
//! - `collect`: expert demonstrations, with the expert either a mimic spec (`"heuristic"`,
//!   `"search:8"`, `"mpc:cem"`, `"policy:RUN"`) or a Python callable `f(obs, state) -> action`.
//!
//! Every error from the library is raised as `mimic.MimicError` with the library's message.

use std::path::PathBuf;
use std::sync::Mutex;

use mimic::algos::dagger::{DaggerConfig, DaggerTrainer};
use mimic::data::{Actions, Dataset, DatasetMeta, Trajectory};
use mimic::env::vector::VecEnv;
use mimic::env::{Action, ActionVec, EnvSpec, Simulator, Space};
use mimic::experts::{Expert, ExpertError, ExpertSpec, PolicyExpert};
use mimic::seeds::EpisodeSeeds;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

create_exception!(_core, MimicError, PyException, "An error reported by the mimic library.");

/// The library's error as a `MimicError`, with every cause in the chain (each printed once).
fn err(e: impl std::error::Error) -> PyErr {
    let mut text = e.to_string();
    let mut src = e.source();
    while let Some(s) = src {
        let t = s.to_string();
        if !text.contains(&t) {
            text.push_str(": ");
            text.push_str(&t);
        }
        src = s.source();
    }
    MimicError::new_err(text)
}

fn msg(m: impl Into<String>) -> PyErr {
    MimicError::new_err(m.into())
}

/// A space as a plain dict: `{"kind": "discrete", "n": n}` or
/// `{"kind": "box", "low": f32 array, "high": f32 array, "shape": tuple}`.
fn space_dict<'py>(py: Python<'py>, space: &Space) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    match space {
        Space::Discrete(s) => {
            d.set_item("kind", "discrete")?;
            d.set_item("n", s.n())?;
        }
        Space::Box(b) => {
            d.set_item("kind", "box")?;
            d.set_item("low", PyArray1::from_slice(py, b.low()))?;
            d.set_item("high", PyArray1::from_slice(py, b.high()))?;
            d.set_item("shape", pyo3::types::PyTuple::new(py, b.shape())?)?;
        }
    }
    Ok(d)
}

fn spec_dict<'py>(py: Python<'py>, spec: &EnvSpec) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("id", &spec.id)?;
    d.set_item("max_episode_steps", spec.max_episode_steps)?;
    d.set_item("reward_threshold", spec.reward_threshold)?;
    d.set_item("observation_space", space_dict(py, &spec.observation_space)?)?;
    d.set_item("action_space", space_dict(py, &spec.action_space)?)?;
    Ok(d)
}

/// One action from Python for `space`: an int (or NumPy integer, or 0-d/1-element array) for
/// `Discrete`, a sequence or array of floats for `Box`.
fn to_action(space: &Space, a: &Bound<'_, PyAny>) -> PyResult<Action> {
    match space {
        Space::Discrete(_) => {
            if let Ok(i) = a.extract::<i64>() {
                return usize::try_from(i)
                    .map(Action::Discrete)
                    .map_err(|_| msg(format!("action {i} is negative")));
            }
            // A one-element array, e.g. `np.array([1])`.
            let v: Vec<i64> = a
                .call_method0("ravel")
                .and_then(|r| r.call_method0("tolist"))
                .and_then(|l| l.extract())
                .map_err(|_| msg(format!("a Discrete action must be an integer, got {a}")))?;
            match v.as_slice() {
                [i] if *i >= 0 => Ok(Action::Discrete(*i as usize)),
                _ => Err(msg(format!("a Discrete action must be one non-negative integer, got {a}"))),
            }
        }
        Space::Box(b) => {
            let v: Vec<f32> = if let Ok(arr) = a.cast::<PyArray1<f32>>() {
                arr.readonly()
                    .as_slice()
                    .map(|s| s.to_vec())
                    .unwrap_or_else(|_| arr.to_vec().unwrap_or_default())
            } else if let Ok(x) = a.extract::<f32>() {
                vec![x]
            } else {
                a.call_method0("ravel")
                    .ok()
                    .and_then(|r| r.call_method0("tolist").ok())
                    .unwrap_or_else(|| a.clone())
                    .extract()
                    .map_err(|_| msg(format!("a Box action must be a sequence of floats, got {a}")))?
            };
            if v.len() != b.dim() {
                return Err(msg(format!(
                    "action has {} numbers, the action space {} has {}",
                    v.len(),
                    space,
                    b.dim()
                )));
            }
            Ok(Action::Continuous(ActionVec::from_vec(v)))
        }
    }
}

/// An action as Python: an int, or a float32 array.
fn action_to_py(py: Python<'_>, a: &Action) -> PyResult<Py<PyAny>> {
    Ok(match a {
        Action::Discrete(i) => i.into_pyobject(py)?.into_any().unbind(),
        Action::Continuous(v) => PyArray1::from_slice(py, v).into_any().unbind(),
    })
}

/// `mimic::envs::make_with(id, kwargs)` with `kwargs` parsed as `--env-kwargs` parses them.
fn make_with_kwargs(id: &str, kwargs: &str) -> PyResult<Box<dyn Simulator>> {
    let kw: mimic::envs::EnvKwargs = kwargs.parse().map_err(err)?;
    mimic::envs::make_with(id, &kw).map_err(err)
}

/// One mimic environment (`mimic.envs.make(id)`, with its time limit), as `_core.Env`.
#[pyclass(name = "Env", module = "mimic._core")]
pub struct PyEnv {
    env: Mutex<Box<dyn Simulator>>,
    spec: EnvSpec,
    obs: Mutex<Vec<f32>>,
}

#[pymethods]
impl PyEnv {
    /// Make a registered environment by id (`mimic.env_ids()` lists them), with `kwargs` as
    /// `--env-kwargs` takes them (`key=value,...`, e.g. `track=circuit,obs=camera` for
    /// Racing-v0; an env that takes none refuses any).
    #[new]
    #[pyo3(signature = (id, kwargs=""))]
    fn new(id: &str, kwargs: &str) -> PyResult<Self> {
        let env = make_with_kwargs(id, kwargs)?;
        let spec = env.spec().clone();
        let dim = spec.observation_space.flat_dim();
        Ok(Self { env: Mutex::new(env), spec, obs: Mutex::new(vec![0.0; dim]) })
    }

    /// The spec: id, time limit, reward threshold, spaces (as dicts).
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        spec_dict(py, &self.spec)
    }

    /// Reset (Gymnasium's `reset(seed=seed)`; `None` continues the generator) and return the
    /// first observation as a float32 array.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let mut obs = self.obs.lock().unwrap();
        self.env.lock().unwrap().reset(seed, &mut obs).map_err(err)?;
        Ok(PyArray1::from_slice(py, &obs))
    }

    /// Apply `action`; returns `(observation, reward, terminated, truncated)`.
    fn step<'py>(
        &self,
        py: Python<'py>,
        action: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, f64, bool, bool)> {
        let a = to_action(&self.spec.action_space, action)?;
        let mut obs = self.obs.lock().unwrap();
        let s = self.env.lock().unwrap().step(&a, &mut obs).map_err(err)?;
        Ok((PyArray1::from_slice(py, &obs), s.reward, s.terminated, s.truncated))
    }

    /// The text frame of the current state (`render_mode="ansi"`).
    fn render(&self) -> String {
        self.env.lock().unwrap().render_text()
    }

    /// The simulator's full (privileged) state, float64.
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.env.lock().unwrap().state())
    }
}

/// Actions of every copy from one NumPy array (ints for `Discrete`, `(n, k)` floats for `Box`),
/// written into `out` without allocating when the dtype already matches.
fn fill_actions(space: &Space, n: usize, actions: &Bound<'_, PyAny>, out: &mut Vec<Action>) -> PyResult<()> {
    out.clear();
    match space {
        Space::Discrete(_) => {
            if let Ok(a) = actions.extract::<PyReadonlyArray1<i64>>() {
                let s = a.as_slice().map_err(|e| msg(e.to_string()))?;
                if s.len() != n {
                    return Err(msg(format!("got {} actions for {n} copies", s.len())));
                }
                for &i in s {
                    out.push(Action::Discrete(
                        usize::try_from(i).map_err(|_| msg(format!("action {i} is negative")))?,
                    ));
                }
            } else {
                let v: Vec<i64> = actions
                    .extract()
                    .or_else(|_| {
                        actions.call_method1("astype", ("int64",))?.call_method0("tolist")?.extract()
                    })
                    .map_err(|_| msg("Discrete actions must be a sequence of integers".to_string()))?;
                if v.len() != n {
                    return Err(msg(format!("got {} actions for {n} copies", v.len())));
                }
                for i in v {
                    out.push(Action::Discrete(
                        usize::try_from(i).map_err(|_| msg(format!("action {i} is negative")))?,
                    ));
                }
            }
        }
        Space::Box(b) => {
            let k = b.dim();
            let arr = match actions.extract::<PyReadonlyArray2<f32>>() {
                Ok(a) => a,
                Err(_) => {
                    let np = actions.py().import("numpy")?;
                    let conv =
                        np.call_method1("asarray", (actions, "float32"))?.call_method1("reshape", (n, k))?;
                    conv.extract::<PyReadonlyArray2<f32>>()?
                }
            };
            if arr.shape() != [n, k] {
                return Err(msg(format!("actions have shape {:?}, expected ({n}, {k})", arr.shape())));
            }
            let s = arr.as_slice().map_err(|e| msg(e.to_string()))?;
            for row in s.chunks(k) {
                out.push(Action::Continuous(ActionVec::from_slice(row)));
            }
        }
    }
    Ok(())
}

/// N copies of an environment stepped in Rust, as `_core.VecEnv`.
#[pyclass(name = "VecEnv", module = "mimic._core")]
pub struct PyVecEnv {
    venv: Mutex<VecEnv<Box<dyn Simulator>>>,
    spec: EnvSpec,
    actions: Vec<Action>,
    obs: Py<PyArray2<f32>>,
    rewards: Py<PyArray1<f64>>,
    terminated: Py<PyArray1<bool>>,
    truncated: Py<PyArray1<bool>>,
    autoreset: Py<PyArray1<bool>>,
    /// `SAME_STEP` autoreset: ended copies are reset within the step that ends them.
    same_step: bool,
    final_obs_host: Vec<f32>,
    final_obs: Py<PyArray2<f32>>,
}

impl PyVecEnv {
    fn publish(&self, py: Python<'_>) -> PyResult<()> {
        let v = self.venv.lock().unwrap();
        let copy = |dst: &Bound<'_, PyArray1<bool>>, src: &[bool]| -> PyResult<()> {
            dst.readwrite().as_slice_mut().map_err(|e| msg(e.to_string()))?.copy_from_slice(src);
            Ok(())
        };
        self.obs
            .bind(py)
            .readwrite()
            .as_slice_mut()
            .map_err(|e| msg(e.to_string()))?
            .copy_from_slice(v.observations());
        self.rewards
            .bind(py)
            .readwrite()
            .as_slice_mut()
            .map_err(|e| msg(e.to_string()))?
            .copy_from_slice(v.rewards());
        copy(self.terminated.bind(py), v.terminated())?;
        copy(self.truncated.bind(py), v.truncated())?;
        copy(self.autoreset.bind(py), v.autoreset_mask())?;
        if self.same_step {
            self.final_obs
                .bind(py)
                .readwrite()
                .as_slice_mut()
                .map_err(|e| msg(e.to_string()))?
                .copy_from_slice(&self.final_obs_host);
        }
        Ok(())
    }
}

#[pymethods]
impl PyVecEnv {
    /// `num_envs` copies of env `id`; `parallel` steps them on rayon's threads; `same_step`
    /// resets an ended copy within the step that ends it (its final observation goes to
    /// `final_obs()`), as Gymnasium's `AutoresetMode.SAME_STEP` and Stable-Baselines3 do.
    #[new]
    #[pyo3(signature = (id, num_envs, parallel=false, same_step=false, kwargs=""))]
    fn new(
        py: Python<'_>,
        id: &str,
        num_envs: usize,
        parallel: bool,
        same_step: bool,
        kwargs: &str,
    ) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(msg("num_envs must be at least 1"));
        }
        let envs = (0..num_envs).map(|_| make_with_kwargs(id, kwargs)).collect::<PyResult<Vec<_>>>()?;
        let mut venv = VecEnv::new(envs).map_err(err)?;
        venv.set_parallel(parallel);
        let spec = venv.spec().clone();
        let d = venv.obs_dim();
        Ok(Self {
            venv: Mutex::new(venv),
            spec,
            actions: Vec::with_capacity(num_envs),
            obs: PyArray2::zeros(py, [num_envs, d], false).unbind(),
            rewards: PyArray1::zeros(py, num_envs, false).unbind(),
            terminated: PyArray1::zeros(py, num_envs, false).unbind(),
            truncated: PyArray1::zeros(py, num_envs, false).unbind(),
            autoreset: PyArray1::zeros(py, num_envs, false).unbind(),
            same_step,
            final_obs_host: vec![0.0; num_envs * d],
            final_obs: PyArray2::zeros(py, [num_envs, d], false).unbind(),
        })
    }

    /// The spec of one copy.
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        spec_dict(py, &self.spec)
    }

    /// The buffers `(obs, rewards, terminated, truncated, autoreset)` that `reset` and `step`
    /// overwrite in place.
    #[allow(clippy::type_complexity)]
    fn buffers<'py>(
        &self,
        py: Python<'py>,
    ) -> (
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
    ) {
        (
            self.obs.bind(py).clone(),
            self.rewards.bind(py).clone(),
            self.terminated.bind(py).clone(),
            self.truncated.bind(py).clone(),
            self.autoreset.bind(py).clone(),
        )
    }

    /// Reset every copy; `seed` seeds copy i with `seed + i` (Gymnasium's vector envs).
    #[pyo3(signature = (seed=None))]
    fn reset(&self, py: Python<'_>, seed: Option<u64>) -> PyResult<()> {
        py.detach(|| self.venv.lock().unwrap().reset(seed)).map_err(err)?;
        self.publish(py)
    }

    /// Step every copy (next-step autoreset), with the GIL released while Rust steps.
    fn step(&mut self, py: Python<'_>, actions: &Bound<'_, PyAny>) -> PyResult<()> {
        let n = self.venv.lock().unwrap().num_envs();
        let mut acts = std::mem::take(&mut self.actions);
        let filled = fill_actions(&self.spec.action_space, n, actions, &mut acts);
        let (same_step, fin) = (self.same_step, &mut self.final_obs_host);
        let res = filled.and_then(|_| {
            py.detach(|| {
                let mut v = self.venv.lock().unwrap();
                v.step(&acts)?;
                if same_step {
                    v.reset_ended(fin)?;
                }
                Ok::<(), mimic::env::EnvError>(())
            })
            .map_err(err)
        });
        self.actions = acts;
        res?;
        self.publish(py)
    }

    /// With `same_step`: row `i` is the final observation of copy `i` if its episode ended at the
    /// last step (the observation buffer already holds its reset observation); other rows are
    /// stale. Overwritten in place by `step`.
    fn final_obs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        self.final_obs.bind(py).clone()
    }

    /// The text frame of copy `i`.
    fn render(&self, i: usize) -> PyResult<String> {
        let v = self.venv.lock().unwrap();
        v.envs()
            .get(i)
            .map(|e| e.render_text())
            .ok_or_else(|| msg(format!("no copy {i}: there are {}", v.num_envs())))
    }
}

/// A mimic run folder acting greedily (`policy:RUN`), as `_core.Policy`.
#[pyclass(name = "Policy", module = "mimic._core")]
pub struct PyPolicy {
    inner: Mutex<PolicyExpert>,
    spec: EnvSpec,
}

#[pymethods]
impl PyPolicy {
    /// Load the policy of run folder `run` for env `env_id` (the run must be of that env).
    #[new]
    fn new(run: PathBuf, env_id: &str) -> PyResult<Self> {
        let env = mimic::envs::make(env_id).map_err(err)?;
        let spec = env.spec().clone();
        let inner = PolicyExpert::load(&run, &spec).map_err(err)?;
        Ok(Self { inner: Mutex::new(inner), spec })
    }

    /// The action for one flat observation (int, or float32 array).
    fn act(&self, py: Python<'_>, obs: Vec<f32>) -> PyResult<Py<PyAny>> {
        let d = self.spec.observation_space.flat_dim();
        if obs.len() != d {
            return Err(msg(format!("observation has {} numbers, {} expects {d}", obs.len(), self.spec.id)));
        }
        let a = self.inner.lock().unwrap().act(&obs).map_err(err)?;
        action_to_py(py, &a)
    }
}

/// A Python callable `f(observation, state) -> action` as a mimic expert.
struct CallableExpert {
    f: Py<PyAny>,
    name: String,
    action_space: Space,
}

impl Expert for CallableExpert {
    fn label(
        &mut self,
        sim: &dyn Simulator,
        obs: &[f32],
        _rng: &mut mimic::rng::Rng,
    ) -> Result<Action, ExpertError> {
        Python::attach(|py| {
            let act_err = |why: String| ExpertError::Act { expert: self.name.clone(), why };
            let o = PyArray1::from_slice(py, obs);
            let s = PyArray1::from_slice(py, sim.state());
            let r = self.f.call1(py, (o, s)).map_err(|e| act_err(e.to_string()))?;
            let a = to_action(&self.action_space, r.bind(py)).map_err(|e| act_err(e.to_string()))?;
            if !self.action_space.contains(&a) {
                return Err(act_err(format!(
                    "returned {a:?}, outside the action space {}",
                    self.action_space
                )));
            }
            Ok(a)
        })
    }

    fn name(&self) -> String {
        self.name.clone()
    }
}

fn build_expert(py: Python<'_>, expert: &Bound<'_, PyAny>, env: &dyn Simulator) -> PyResult<Box<dyn Expert>> {
    if let Ok(s) = expert.extract::<String>() {
        let spec: ExpertSpec = s.parse().map_err(err)?;
        return mimic::experts::build_expert(&spec, env).map_err(err);
    }
    if expert.is_callable() {
        let name = expert
            .getattr("__name__")
            .and_then(|n| n.extract::<String>())
            .unwrap_or_else(|_| "python".to_string());
        return Ok(Box::new(CallableExpert {
            f: expert.clone().unbind(),
            name: format!("python:{name}"),
            action_space: env.spec().action_space.clone(),
        }));
    }
    let _ = py;
    Err(msg(format!("an expert is a spec string (heuristic, search:8, mpc:cem, policy:RUN) or a callable f(obs, state) -> action, got {expert}")))
}

fn flags(n: usize, last: bool) -> Vec<bool> {
    let mut v = vec![false; n];
    if let (Some(l), true) = (v.last_mut(), last) {
        *l = true;
    }
    v
}

/// One trajectory as a dict of arrays, in Minari's episode layout.
fn episode_dict<'py>(py: Python<'py>, t: &Trajectory) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let n = t.len();
    let od = t.obs_dim();
    let obs = PyArray1::from_slice(py, t.observations()).reshape([n + 1, od])?;
    d.set_item("observations", obs)?;
    match t.actions() {
        Actions::Discrete(v) => d.set_item("actions", PyArray1::from_slice(py, v))?,
        Actions::Continuous { dim, data } => {
            d.set_item("actions", PyArray1::from_slice(py, data).reshape([n, *dim])?)?
        }
    }
    d.set_item("rewards", PyArray1::from_slice(py, t.rewards()))?;
    d.set_item("terminations", PyArray1::from_vec(py, flags(n, t.terminated())))?;
    d.set_item("truncations", PyArray1::from_vec(py, flags(n, t.truncated())))?;
    d.set_item("seed", t.seed())?;
    Ok(d)
}

/// Read a Minari-layout dataset (one `.parquet` file or a dataset folder):
/// `{"metadata": {...}, "episodes": [{"observations", "actions", "rewards", "terminations",
/// "truncations", "seed"}, ...]}`.
#[pyfunction]
fn read_dataset<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let ds = py.detach(|| mimic::data::read_dataset(&path)).map_err(err)?;
    let out = PyDict::new(py);
    let meta = serde_json::to_string(ds.meta()).map_err(err)?;
    out.set_item("metadata", py.import("json")?.call_method1("loads", (meta,))?)?;
    let eps = PyList::empty(py);
    for t in ds.trajectories() {
        eps.append(episode_dict(py, t)?)?;
    }
    out.set_item("episodes", eps)?;
    Ok(out)
}

fn trajectory_from(
    py: Python<'_>,
    meta: &DatasetMeta,
    ep: &Bound<'_, PyAny>,
    k: usize,
) -> PyResult<Trajectory> {
    let np = py.import("numpy")?;
    let get = |key: &str| ep.get_item(key).map_err(|_| msg(format!("episode {k}: missing '{key}'")));
    let od = meta.observation_space.flat_dim();
    let obs: Vec<f32> = np
        .call_method1("asarray", (get("observations")?, "float32"))?
        .call_method0("ravel")?
        .call_method0("tolist")?
        .extract()?;
    let rewards: Vec<f64> = np
        .call_method1("asarray", (get("rewards")?, "float64"))?
        .call_method0("ravel")?
        .call_method0("tolist")?
        .extract()?;
    let term: Vec<bool> =
        np.call_method1("asarray", (get("terminations")?, "bool"))?.call_method0("tolist")?.extract()?;
    let trunc: Vec<bool> =
        np.call_method1("asarray", (get("truncations")?, "bool"))?.call_method0("tolist")?.extract()?;
    if term.len() != rewards.len() || trunc.len() != rewards.len() {
        return Err(msg(format!(
            "episode {k}: terminations/truncations must have one entry per reward ({})",
            rewards.len()
        )));
    }
    if term.iter().rev().skip(1).any(|&x| x) || trunc.iter().rev().skip(1).any(|&x| x) {
        return Err(msg(format!("episode {k}: only the last step may be terminated or truncated")));
    }
    let actions = match &meta.action_space {
        Space::Discrete(_) => Actions::Discrete(
            np.call_method1("asarray", (get("actions")?, "int64"))?
                .call_method0("ravel")?
                .call_method0("tolist")?
                .extract::<Vec<i64>>()?,
        ),
        Space::Box(b) => Actions::Continuous {
            dim: b.dim(),
            data: np
                .call_method1("asarray", (get("actions")?, "float32"))?
                .call_method0("ravel")?
                .call_method0("tolist")?
                .extract()?,
        },
    };
    let seed: Option<u64> = ep.get_item("seed").ok().and_then(|s| s.extract().ok());
    Trajectory::new(
        od,
        obs,
        actions,
        rewards,
        term.last().copied().unwrap_or(false),
        trunc.last().copied().unwrap_or(false),
        seed,
    )
    .map_err(|e| msg(format!("episode {k}: {e}")))
}

/// Write episodes (dicts as `read_dataset` returns them) as a Minari-layout dataset for env
/// `env_id`; `path` ending in `.parquet` is one file, else a dataset folder.
#[pyfunction]
#[pyo3(signature = (path, env_id, episodes, dataset_id="mimic/python-v0", algorithm_name=None, overwrite=false, kwargs=""))]
#[allow(clippy::too_many_arguments)]
fn write_dataset(
    py: Python<'_>,
    path: PathBuf,
    env_id: &str,
    episodes: &Bound<'_, PyAny>,
    dataset_id: &str,
    algorithm_name: Option<String>,
    overwrite: bool,
    kwargs: &str,
) -> PyResult<usize> {
    let env = make_with_kwargs(env_id, kwargs)?;
    let mut meta = DatasetMeta::new(dataset_id, env.spec()).with_env_kwargs(kwargs).map_err(err)?;
    if let Some(a) = algorithm_name {
        meta = meta.with_algorithm(a);
    }
    let mut trajectories = Vec::new();
    for (k, ep) in episodes.try_iter()?.enumerate() {
        trajectories.push(trajectory_from(py, &meta, &ep?, k)?);
    }
    let n = trajectories.len();
    let ds = Dataset::new(meta, trajectories).map_err(err)?;
    py.detach(|| mimic::data::write_dataset(&path, &ds, overwrite)).map_err(err)?;
    Ok(n)
}

/// Expert demonstrations: `episodes` episodes of `expert` acting alone on `env_id`, episode k
/// reset with seed `seed + k`; written to `out` if given; returned as `read_dataset` returns them.
#[pyfunction]
#[pyo3(signature = (env_id, expert, episodes, seed=0, out=None, overwrite=false, kwargs=""))]
#[allow(clippy::too_many_arguments)]
fn collect<'py>(
    py: Python<'py>,
    env_id: &str,
    expert: &Bound<'py, PyAny>,
    episodes: usize,
    seed: u64,
    out: Option<PathBuf>,
    overwrite: bool,
    kwargs: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let mut env = make_with_kwargs(env_id, kwargs)?;
    let mut ex = build_expert(py, expert, &*env)?;
    let mut rng = mimic::rng::split(seed, "collect/expert");
    let id = format!("{}/expert-v0", env_id.to_lowercase().split('-').next().unwrap_or("env"));
    let ds = mimic::algos::dagger::collect_dataset(&mut *env, &mut ex, &id, episodes, seed, &mut rng)
        .map_err(err)?;
    // The env's kwargs go into the dataset's env spec (Minari's recover_environment makes the
    // same env).
    let ds = if kwargs.is_empty() {
        ds
    } else {
        let meta = ds.meta().clone().with_env_kwargs(kwargs).map_err(err)?;
        Dataset::new(meta, ds.trajectories().to_vec()).map_err(err)?
    };
    if let Some(p) = &out {
        mimic::data::write_dataset(p, &ds, overwrite).map_err(err)?;
    }
    let d = PyDict::new(py);
    let meta = serde_json::to_string(ds.meta()).map_err(err)?;
    d.set_item("metadata", py.import("json")?.call_method1("loads", (meta,))?)?;
    let eps = PyList::empty(py);
    for t in ds.trajectories() {
        eps.append(episode_dict(py, t)?)?;
    }
    d.set_item("episodes", eps)?;
    Ok(d)
}

/// The DAgger preset mimic's CLI picks for an env: tabular, CartPole, continuous actions, default.
fn dagger_preset(env: &dyn Simulator) -> DaggerConfig {
    if env.tabular().is_some() {
        DaggerConfig::tabular()
    } else if env.spec().id == "CartPole-v1" {
        DaggerConfig::cartpole()
    } else if env.spec().action_space.n().is_none() {
        DaggerConfig::pendulum()
    } else {
        DaggerConfig::default()
    }
}

/// DAgger (Ross, Gordon & Bagnell 2011) on `env_id` with `expert` (a spec string or a callable
/// `f(obs, state) -> action`): the CLI's preset for the env, `rounds` if given, run seed `seed`
/// (episode seeds from `mimic::seeds`). Returns `{"rounds": [per-round reports], "best_round",
/// "report": {"last": returns, "best": returns, "first_seed"}, "policy": Policy (the best
/// round's)}`; the report is on the run's report episodes, which neither training nor the choice
/// of the best round used. `out` saves the trainer there (`state.json`, `policy.json`, ...).
#[pyfunction]
#[pyo3(signature = (env_id, expert, rounds=None, seed=0, report_episodes=20, out=None))]
fn dagger<'py>(
    py: Python<'py>,
    env_id: &str,
    expert: &Bound<'py, PyAny>,
    rounds: Option<usize>,
    seed: u64,
    report_episodes: usize,
    out: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let mut env = mimic::envs::make(env_id).map_err(err)?;
    let mut ex = build_expert(py, expert, &*env)?;
    let mut cfg = dagger_preset(&*env);
    if let Some(r) = rounds {
        cfg.rounds = r;
    }
    let seeds = EpisodeSeeds::new(seed).map_err(err)?;
    let spec = env.spec().clone();
    let mut trainer =
        DaggerTrainer::new(cfg, &spec, None, seeds, &mut mimic::rng::split(seed, "dagger")).map_err(err)?;
    let json = py.import("json")?;
    let reports = PyList::empty(py);
    while let Some(r) = trainer.run_round(&mut *env, &mut ex).map_err(err)? {
        reports.append(json.call_method1("loads", (serde_json::to_string(&r).map_err(err)?,))?)?;
    }
    if let Some(dir) = &out {
        trainer.save(dir).map_err(err)?;
    }
    let fin = trainer.final_report(&mut *env, report_episodes).map_err(err)?;
    let d = PyDict::new(py);
    d.set_item("rounds", reports)?;
    d.set_item("best_round", fin.best_round)?;
    let rep = PyDict::new(py);
    rep.set_item("last", fin.last.returns())?;
    rep.set_item("best", fin.best.returns())?;
    rep.set_item("first_seed", fin.episodes.first_seed)?;
    d.set_item("report", rep)?;
    let policy = PolicyExpert::new(trainer.outcome().best, &spec).map_err(err)?;
    d.set_item("policy", Py::new(py, PyPolicy { inner: Mutex::new(policy), spec })?)?;
    Ok(d)
}

/// The ids of every built-in environment.
#[pyfunction]
fn env_ids() -> Vec<&'static str> {
    mimic::envs::registry().map(|e| e.id).collect()
}

/// The `_core` module.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("MimicError", m.py().get_type::<MimicError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<PyEnv>()?;
    m.add_class::<PyVecEnv>()?;
    m.add_class::<PyPolicy>()?;
    m.add_function(wrap_pyfunction!(env_ids, m)?)?;
    m.add_function(wrap_pyfunction!(read_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(write_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(collect, m)?)?;
    m.add_function(wrap_pyfunction!(dagger, m)?)?;
    Ok(())
}
