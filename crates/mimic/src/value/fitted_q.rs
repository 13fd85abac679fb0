//! Non-parametric Q-functions for fitted Q-iteration: tree ensembles, k-nearest neighbours and
//! kernel averagers over `(s, a)`, behind [`QNetwork`] so that greedy evaluation, `policy:RUN`
//! and every other consumer of a Q-network use them unchanged.
//!
//! **How actions enter** (Ernst, Geurts & Wehenkel 2005 §4): the trees regress on the pair
//! `(x, u)`, the action being one more input ([`ActionLayout::Input`], row `[s, a]` with `a` the
//! action index as a number), as the paper grows them; a tree then splits on the action where it
//! matters and shares structure across actions where it does not. Distance-based methods
//! (k-NN, kernel averagers) have no meaningful distance between a state and an action index, so
//! they keep one model per discrete action over the states ([`ActionLayout::PerAction`]), which
//! is also how the paper's discrete-action problems can be read (`Q(·, u)` for each `u ∈ U`).
//!
//! **File format** (`fitted_q.safetensors` in a run folder, [`FITTED_Q_FILE`]): a safetensors file
//! whose metadata has one key, `mimic_fitted_q`, holding a JSON object
//! `{format: "mimic-fitted-q-v1", regressor, layout, obs_dim, n_actions, env, observation_space,
//! algorithm, k, bandwidth, forest}`, and per model `m` (one for `input`, one per action for
//! `per-action`) the tensors
//! - trees: `m{m}.feature` (U32, [`LEAF`](crate::value::trees::LEAF) = 4294967295 for a leaf),
//!   `m{m}.threshold` (F32; rows with `x_f < t` go to `left`, the others to `left + 1`),
//!   `m{m}.left` (U32), `m{m}.value` (F32, a node's mean target), `m{m}.roots` (U32, one per tree);
//! - k-NN and kernel: `m{m}.points` (F32 `[n, d]`, the fit's rows), `m{m}.scale` (F32 `[d]`,
//!   1/std of each input), `m{m}.values` (F32 `[n]`, the last targets).
//!
//! A model that saw no rows (an action absent from the data) has no tensors and predicts 0.

use serde::{Deserialize, Serialize};
use smallvec::SmallVec;

use crate::value::kernel::KernelAverager;
use crate::value::knn::Knn;
use crate::nn::{NnError, QNetwork};
use crate::value::regressor::BatchRegressor;
use crate::nn::StepReport;
use crate::value::trees::{Forest, ForestArrays, ForestConfig};
use crate::env::{EnvSpec, Space};

/// File name of a fitted Q-function in an FQI run folder.
pub const FITTED_Q_FILE: &str = "fitted_q.safetensors";
/// The `format` of the file's metadata.
pub const FITTED_Q_FORMAT: &str = "mimic-fitted-q-v1";

/// FQI's regressor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RegressorKind {
    /// An MLP (or linear) Q-network with one output per action, fit by gradient descent.
    Mlp,
    /// Extremely randomized trees (Geurts et al. 2006) on `(s, a)`.
    ExtraTrees,
    /// A random forest (bootstrap, best splits) on `(s, a)`.
    Forest,
    /// k-nearest neighbours, one model per action.
    Knn,
    /// Gordon's kernel averager, one model per action.
    Kernel,
}

impl RegressorKind {
    /// The name used on the command line and in files (`mlp`, `extra-trees`, `forest`, `knn`,
    /// `kernel`).
    pub fn name(self) -> &'static str {
        match self {
            RegressorKind::Mlp => "mlp",
            RegressorKind::ExtraTrees => "extra-trees",
            RegressorKind::Forest => "forest",
            RegressorKind::Knn => "knn",
            RegressorKind::Kernel => "kernel",
        }
    }
    /// How actions enter this regressor (see the module docs).
    pub fn layout(self) -> ActionLayout {
        match self {
            RegressorKind::ExtraTrees | RegressorKind::Forest => ActionLayout::Input,
            _ => ActionLayout::PerAction,
        }
    }
}

/// How the action enters the model (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ActionLayout {
    /// One model on rows `[s, a]`.
    Input,
    /// One model per action on rows `s`.
    PerAction,
}

/// One fitted model.
#[derive(Clone, Debug, PartialEq)]
pub enum FittedModel {
    /// A tree ensemble.
    Trees(Forest),
    /// k-nearest neighbours.
    Knn(Knn),
    /// A kernel averager.
    Kernel(KernelAverager),
}

impl FittedModel {
    /// The model as a regressor.
    pub fn regressor(&self) -> &dyn BatchRegressor {
        match self {
            FittedModel::Trees(f) => f,
            FittedModel::Knn(k) => k,
            FittedModel::Kernel(k) => k,
        }
    }
    /// The model as a regressor, mutable.
    pub fn regressor_mut(&mut self) -> &mut dyn BatchRegressor {
        match self {
            FittedModel::Trees(f) => f,
            FittedModel::Knn(k) => k,
            FittedModel::Kernel(k) => k,
        }
    }
    fn is_empty(&self) -> bool {
        match self {
            FittedModel::Trees(f) => f.n_trees() == 0,
            FittedModel::Knn(k) => k.parts().2.is_empty(),
            FittedModel::Kernel(k) => k.parts().2.is_empty(),
        }
    }
}

/// The regressor settings a [`FittedQ`] is made with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FittedSettings {
    /// Which regressor (not [`RegressorKind::Mlp`]).
    pub regressor: RegressorKind,
    /// Tree settings (extra-trees and forests).
    pub forest: ForestConfig,
    /// Neighbours of k-NN.
    pub k: usize,
    /// Bandwidth of the kernel averager (standardised units).
    pub bandwidth: f32,
}

/// A non-parametric Q-function over a flat observation and a discrete action (see the module
/// docs).
#[derive(Clone, Debug, PartialEq)]
pub struct FittedQ {
    settings: FittedSettings,
    obs_dim: usize,
    n_actions: usize,
    models: Vec<FittedModel>,
}

impl FittedQ {
    /// An unfitted Q-function (predicting 0 everywhere: FQI's Q₀) for an env of `spec`.
    pub fn new(settings: FittedSettings, spec: &EnvSpec) -> Result<Self, NnError> {
        let n_actions = match &spec.action_space {
            Space::Discrete(d) => d.n(),
            other => {
                return Err(NnError::Config {
                    name: "action_space",
                    value: other.to_string(),
                    why: "a fitted Q-function needs discrete actions",
                })
            }
        };
        let obs_dim = spec.observation_space.flat_dim();
        let n_models = match settings.regressor.layout() {
            ActionLayout::Input => 1,
            ActionLayout::PerAction => n_actions,
        };
        let one = || -> Result<FittedModel, NnError> {
            Ok(match settings.regressor {
                RegressorKind::ExtraTrees | RegressorKind::Forest => {
                    FittedModel::Trees(Forest::new(settings.forest.clone()))
                }
                RegressorKind::Knn => FittedModel::Knn(Knn::new(settings.k)?),
                RegressorKind::Kernel => FittedModel::Kernel(KernelAverager::new(settings.bandwidth)?),
                RegressorKind::Mlp => {
                    return Err(NnError::Config {
                        name: "regressor",
                        value: "mlp".into(),
                        why: "an MLP is a Q-network (QNet), not a fitted Q-function",
                    })
                }
            })
        };
        let models = (0..n_models).map(|_| one()).collect::<Result<Vec<_>, _>>()?;
        Ok(Self { settings, obs_dim, n_actions, models })
    }
    /// The settings.
    pub fn settings(&self) -> &FittedSettings {
        &self.settings
    }
    /// How actions enter.
    pub fn layout(&self) -> ActionLayout {
        self.settings.regressor.layout()
    }
    /// The models (one, or one per action).
    pub fn models(&self) -> &[FittedModel] {
        &self.models
    }
    /// The models, mutable (FQI fits them).
    pub fn models_mut(&mut self) -> &mut [FittedModel] {
        &mut self.models
    }

    /// Rows that [`predict_prepared`](Self::predict_prepared) takes for `n` observations: for
    /// [`ActionLayout::Input`] each observation once per action with the action appended
    /// (`n · |A|` rows), else the observations themselves.
    pub fn prepare_rows(&self, obs: &[f32], n: usize, out: &mut Vec<f32>) {
        out.clear();
        match self.layout() {
            ActionLayout::Input => {
                out.reserve(n * self.n_actions * (self.obs_dim + 1));
                for s in obs.chunks_exact(self.obs_dim.max(1)).take(n) {
                    for a in 0..self.n_actions {
                        out.extend_from_slice(s);
                        out.push(a as f32);
                    }
                }
            }
            ActionLayout::PerAction => out.extend_from_slice(&obs[..n * self.obs_dim]),
        }
    }

    /// `Q(s_i, ·)` for `n` observations from rows made by [`prepare_rows`](Self::prepare_rows),
    /// into `out` (`n × |A|`); `scratch` is a reused buffer.
    pub fn predict_prepared(
        &self,
        rows: &[f32],
        n: usize,
        out: &mut Vec<f32>,
        scratch: &mut Vec<f32>,
    ) -> Result<(), NnError> {
        let na = self.n_actions;
        out.resize(n * na, 0.0);
        match self.layout() {
            ActionLayout::Input => {
                let m = &self.models[0];
                if m.is_empty() {
                    out.fill(0.0);
                    return Ok(());
                }
                m.regressor().predict_rows(rows, n * na, out)
            }
            ActionLayout::PerAction => {
                scratch.resize(n, 0.0);
                for (a, m) in self.models.iter().enumerate() {
                    if m.is_empty() {
                        scratch.fill(0.0);
                    } else {
                        m.regressor().predict_rows(rows, n, scratch)?;
                    }
                    for (i, v) in scratch.iter().enumerate() {
                        out[i * na + a] = *v;
                    }
                }
                Ok(())
            }
        }
    }

    /// The saved bytes (see the module docs for the format); `env` and `algorithm` are recorded.
    pub fn to_bytes(&self, env: &EnvSpec, algorithm: &str) -> Result<Vec<u8>, String> {
        let meta = serde_json::json!({
            "format": FITTED_Q_FORMAT,
            "regressor": self.settings.regressor.name(),
            "layout": self.layout(),
            "obs_dim": self.obs_dim,
            "n_actions": self.n_actions,
            "env": env.id,
            "observation_space": env.observation_space.to_string(),
            "algorithm": algorithm,
            "k": self.settings.k,
            "bandwidth": self.settings.bandwidth,
            "forest": self.settings.forest,
        });
        let mut bufs: Vec<(String, safetensors::Dtype, Vec<usize>, Vec<u8>)> = Vec::new();
        let f32s = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let u32s = |v: &[u32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        for (m, model) in self.models.iter().enumerate() {
            if model.is_empty() {
                continue;
            }
            match model {
                FittedModel::Trees(f) => {
                    let a = f.to_arrays();
                    let nn = a.feature.len();
                    use safetensors::Dtype::{F32, U32};
                    bufs.push((format!("m{m}.feature"), U32, vec![nn], u32s(&a.feature)));
                    bufs.push((format!("m{m}.threshold"), F32, vec![nn], f32s(&a.threshold)));
                    bufs.push((format!("m{m}.left"), U32, vec![nn], u32s(&a.left)));
                    bufs.push((format!("m{m}.value"), F32, vec![nn], f32s(&a.value)));
                    bufs.push((format!("m{m}.roots"), U32, vec![a.roots.len()], u32s(&a.roots)));
                }
                FittedModel::Knn(_) | FittedModel::Kernel(_) => {
                    let (x, scale, values) = match model {
                        FittedModel::Knn(k) => k.parts(),
                        FittedModel::Kernel(k) => k.parts(),
                        FittedModel::Trees(_) => unreachable!(),
                    };
                    let d = scale.len();
                    use safetensors::Dtype::F32;
                    bufs.push((format!("m{m}.points"), F32, vec![values.len(), d], f32s(x)));
                    bufs.push((format!("m{m}.scale"), F32, vec![d], f32s(scale)));
                    bufs.push((format!("m{m}.values"), F32, vec![values.len()], f32s(values)));
                }
            }
        }
        let views = bufs
            .iter()
            .map(|(name, dt, shape, data)| {
                safetensors::tensor::TensorView::new(*dt, shape.clone(), data).map(|v| (name.clone(), v))
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| e.to_string())?;
        let info = std::collections::HashMap::from([("mimic_fitted_q".to_string(), meta.to_string())]);
        safetensors::serialize(views, Some(info)).map_err(|e| e.to_string())
    }

    /// Whether `bytes` is a fitted Q-function file.
    pub fn is_fitted_q_file(bytes: &[u8]) -> bool {
        safetensors::SafeTensors::read_metadata(bytes)
            .ok()
            .and_then(|(_, h)| h.metadata().as_ref().and_then(|m| m.get("mimic_fitted_q").cloned()))
            .is_some()
    }

    /// Read a file written by [`to_bytes`](Self::to_bytes) for an env of `spec`, checking the
    /// format, the env id, the spaces and every tensor; the error says what is wrong.
    pub fn from_bytes(bytes: &[u8], spec: &EnvSpec) -> Result<(Self, Option<String>), String> {
        let st = safetensors::SafeTensors::deserialize(bytes)
            .map_err(|e| format!("not a safetensors file ({e})"))?;
        let (_, header) = safetensors::SafeTensors::read_metadata(bytes).map_err(|e| e.to_string())?;
        let raw = header
            .metadata()
            .as_ref()
            .and_then(|m| m.get("mimic_fitted_q"))
            .ok_or("the file has no 'mimic_fitted_q' metadata; it was not written by mimic train fqi")?;
        let meta: serde_json::Value = serde_json::from_str(raw).map_err(|e| format!("metadata: {e}"))?;
        let get = |k: &str| meta.get(k).ok_or(format!("metadata has no '{k}'"));
        if get("format")? != FITTED_Q_FORMAT {
            return Err(format!("format {} is not {FITTED_Q_FORMAT}", get("format")?));
        }
        let env = get("env")?.as_str().unwrap_or_default();
        if env != spec.id {
            return Err(format!("the Q-function was fitted for {env}, not {}", spec.id));
        }
        if get("observation_space")?.as_str() != Some(&spec.observation_space.to_string()) {
            return Err(format!(
                "fitted on observation space {}, but {} has {}",
                get("observation_space")?,
                spec.id,
                spec.observation_space
            ));
        }
        let regressor: RegressorKind = serde_json::from_value(get("regressor")?.clone())
            .map_err(|e| format!("metadata 'regressor': {e}"))?;
        let settings = FittedSettings {
            regressor,
            forest: serde_json::from_value(get("forest")?.clone())
                .map_err(|e| format!("metadata 'forest': {e}"))?,
            k: get("k")?.as_u64().ok_or("metadata 'k' is not a number")? as usize,
            bandwidth: get("bandwidth")?.as_f64().ok_or("metadata 'bandwidth' is not a number")? as f32,
        };
        let mut q = Self::new(settings, spec).map_err(|e| e.to_string())?;
        if get("n_actions")?.as_u64() != Some(q.n_actions as u64)
            || get("obs_dim")?.as_u64() != Some(q.obs_dim as u64)
        {
            return Err(format!(
                "fitted for {} observations and {} actions, but {} has {} and {}",
                get("obs_dim")?,
                get("n_actions")?,
                spec.id,
                q.obs_dim,
                q.n_actions
            ));
        }
        let input_dim = match q.layout() {
            ActionLayout::Input => q.obs_dim + 1,
            ActionLayout::PerAction => q.obs_dim,
        };
        let tensor = |name: &str, dt: safetensors::Dtype| -> Result<Option<(Vec<usize>, Vec<u8>)>, String> {
            match st.tensor(name) {
                Err(_) => Ok(None),
                Ok(t) if t.dtype() != dt => Err(format!("tensor {name} is {:?}, expected {dt:?}", t.dtype())),
                Ok(t) => Ok(Some((t.shape().to_vec(), t.data().to_vec()))),
            }
        };
        let to_f32 = |b: &[u8]| {
            b.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect::<Vec<_>>()
        };
        let to_u32 = |b: &[u8]| {
            b.chunks_exact(4).map(|c| u32::from_le_bytes(c.try_into().unwrap())).collect::<Vec<_>>()
        };
        use safetensors::Dtype::{F32, U32};
        let forest_cfg = q.settings.forest.clone();
        let (k, bw) = (q.settings.k, q.settings.bandwidth);
        for (m, model) in q.models.iter_mut().enumerate() {
            let p = |s: &str| format!("m{m}.{s}");
            match model {
                FittedModel::Trees(f) => {
                    let Some((_, feature)) = tensor(&p("feature"), U32)? else { continue };
                    let need = |s: &str, dt| tensor(&p(s), dt)?.ok_or(format!("tensor {} is missing", p(s)));
                    let a = ForestArrays {
                        input_dim,
                        feature: to_u32(&feature),
                        threshold: to_f32(&need("threshold", F32)?.1),
                        left: to_u32(&need("left", U32)?.1),
                        value: to_f32(&need("value", F32)?.1),
                        roots: to_u32(&need("roots", U32)?.1),
                    };
                    *f = Forest::from_arrays(forest_cfg.clone(), a).map_err(|e| format!("model {m}: {e}"))?;
                }
                FittedModel::Knn(_) | FittedModel::Kernel(_) => {
                    let Some((shape, points)) = tensor(&p("points"), F32)? else { continue };
                    let need = |s: &str| tensor(&p(s), F32)?.ok_or(format!("tensor {} is missing", p(s)));
                    let (scale, values) = (to_f32(&need("scale")?.1), to_f32(&need("values")?.1));
                    if shape.len() != 2 || shape[1] != input_dim {
                        return Err(format!(
                            "tensor {} has shape {shape:?}, expected [n, {input_dim}]",
                            p("points")
                        ));
                    }
                    let x = to_f32(&points);
                    let n = shape[0];
                    let e = |e: NnError| format!("model {m}: {e}");
                    *model = match model {
                        FittedModel::Knn(_) => {
                            FittedModel::Knn(Knn::from_parts(k, &x, n, input_dim, scale, values).map_err(e)?)
                        }
                        _ => FittedModel::Kernel(
                            KernelAverager::from_parts(bw, &x, n, input_dim, scale, values).map_err(e)?,
                        ),
                    };
                }
            }
        }
        let algorithm = meta.get("algorithm").and_then(|a| a.as_str()).map(str::to_string);
        Ok((q, algorithm))
    }
}

impl QNetwork for FittedQ {
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    fn n_actions(&self) -> usize {
        self.n_actions
    }
    fn q_values(&self, obs: &[f32], out: &mut [f32]) {
        match self.layout() {
            ActionLayout::Input => {
                let m = &self.models[0];
                let mut row: SmallVec<[f32; 32]> = SmallVec::from_slice(&obs[..self.obs_dim]);
                row.push(0.0);
                for (a, o) in out.iter_mut().enumerate().take(self.n_actions) {
                    row[self.obs_dim] = a as f32;
                    *o = if m.is_empty() { 0.0 } else { m.regressor().predict_one(&row) };
                }
            }
            ActionLayout::PerAction => {
                for (o, m) in out.iter_mut().zip(&self.models) {
                    *o = if m.is_empty() { 0.0 } else { m.regressor().predict_one(obs) };
                }
            }
        }
    }
    fn q_values_batch(&self, obs: &[f32], n: usize, out: &mut Vec<f32>) -> Result<(), NnError> {
        crate::nn::check_len("observation batch", obs.len(), n * self.obs_dim)?;
        let mut rows = Vec::new();
        self.prepare_rows(obs, n, &mut rows);
        self.predict_prepared(&rows, n, out, &mut Vec::new())
    }
    fn train_step(&mut self, _: &[f32], _: usize, _: &[usize], _: &[f32]) -> Result<StepReport, NnError> {
        Err(NnError::Config {
            name: "train_step",
            value: self.settings.regressor.name().into(),
            why: "a fitted Q-function is refit by fitted Q-iteration, not trained by gradient steps",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> EnvSpec {
        crate::envs::make("CarOnHill-v0").unwrap().spec().clone()
    }

    #[test]
    fn every_kind_round_trips_through_its_file() {
        let spec = spec();
        let obs: Vec<f32> = (0..200).map(|i| (i as f32 * 0.37).sin()).collect();
        for kind in
            [RegressorKind::ExtraTrees, RegressorKind::Forest, RegressorKind::Knn, RegressorKind::Kernel]
        {
            let settings = FittedSettings {
                regressor: kind,
                forest: ForestConfig { n_trees: 4, ..ForestConfig::extra_trees() },
                k: 3,
                bandwidth: 0.2,
            };
            let mut q = FittedQ::new(settings, &spec).unwrap();
            let mut rng = crate::rng::split(0, "t");
            let n = 100;
            let y: Vec<f32> = (0..n).map(|i| (i % 7) as f32).collect();
            match q.layout() {
                ActionLayout::Input => {
                    let x: Vec<f32> =
                        obs.chunks(2).enumerate().flat_map(|(i, s)| [s[0], s[1], (i % 2) as f32]).collect();
                    q.models_mut()[0].regressor_mut().fit_rows(&x, n, &y, &mut rng).unwrap();
                }
                // Action 1 sees no rows: it predicts 0 and saves no tensors.
                ActionLayout::PerAction => {
                    q.models_mut()[0].regressor_mut().fit_rows(&obs, n, &y, &mut rng).unwrap()
                }
            }
            let bytes = q.to_bytes(&spec, "fqi").unwrap();
            assert!(FittedQ::is_fitted_q_file(&bytes));
            let (back, algo) = FittedQ::from_bytes(&bytes, &spec).unwrap();
            assert_eq!(algo.as_deref(), Some("fqi"));
            let (mut a, mut b) = (Vec::new(), Vec::new());
            q.q_values_batch(&obs, n, &mut a).unwrap();
            back.q_values_batch(&obs, n, &mut b).unwrap();
            assert_eq!(a, b, "{kind:?}");
            let mut one = [0.0f32; 2];
            q.q_values(&obs[10..12], &mut one);
            assert_eq!(one, [a[10], a[11]], "{kind:?}: single and batched paths agree");
            let other = crate::envs::make("MountainCar-v0").unwrap().spec().clone();
            assert!(FittedQ::from_bytes(&bytes, &other).unwrap_err().contains("CarOnHill-v0"));
            let mut flipped = bytes.clone();
            let l = flipped.len();
            flipped[l - 3] ^= 0xff;
            let _ = FittedQ::from_bytes(&flipped, &spec); // an error or a valid model, never a panic
            assert!(FittedQ::from_bytes(&bytes[..l / 2], &spec).is_err());
        }
    }
}
