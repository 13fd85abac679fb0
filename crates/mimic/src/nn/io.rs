//! Network files: safetensors with a JSON header that makes them self-describing.
//!
//! A file holds the model's tensors (`layers.{i}.weight` `[d_in, d_out]`, `layers.{i}.bias` for an
//! MLP; `weight`, `bias` for a linear model; f32, little-endian) and, in the safetensors metadata
//! under the key `mimic`, a [`NetHeader`]: format and mimic version, what the network is (Q-network,
//! policy, regressor), its architecture, observation encoder, loss, and the env id and spaces it was
//! trained on. Loading checks every tensor's presence and shape against the header, and
//! [`LoadedNet::check_env`] checks the env, so a corrupted or mismatched file is a clear error.
//!
//! The bytes are written and read by [`crate::data::tensor_io`] (sorted header keys, so the same run
//! gives the same bytes; a panic inside a decoder becomes an error naming the file).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{Cnn, LinearModel, Loss, Mlp, Model, ModelSpec, NnError, ObsEncoder};
use crate::env::{EnvSpec, Space};
use crate::rng::Rng;
pub use crate::data::tensor_io::{guard_load, safetensors_bytes};
use crate::data::tensor_io::{write_atomic, TensorReader, TensorWriter};

/// The `format` string of mimic network files.
pub const NET_FORMAT: &str = "mimic-net";
/// The current version of that format.
pub const NET_FORMAT_VERSION: u32 = 1;

/// What a network file holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NetKind {
    /// A Q-network (`n_actions` outputs).
    QNetwork,
    /// A policy network.
    Policy,
    /// A plain regressor.
    Regressor,
}

/// The header stored with the weights (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetHeader {
    /// Always `mimic-net`.
    pub format: String,
    /// The format version when written (1).
    pub format_version: u32,
    /// `CARGO_PKG_VERSION` of the mimic that wrote it.
    pub mimic_version: String,
    /// What the network is.
    pub kind: NetKind,
    /// Architecture.
    pub model: ModelSpec,
    /// Observation preprocessing.
    pub encoder: ObsEncoder,
    /// Training loss, if known.
    pub loss: Option<Loss>,
    /// The env it was trained on.
    pub env_id: Option<String>,
    /// That env's observation space.
    pub observation_space: Option<Space>,
    /// That env's action space.
    pub action_space: Option<Space>,
    /// The algorithm that trained it (`dqn`, `fqi`, `bc`, ...).
    pub algorithm: Option<String>,
}

impl NetHeader {
    /// A header for `model` with `encoder`, not yet tied to an env.
    pub fn new(kind: NetKind, model: ModelSpec, encoder: ObsEncoder) -> Self {
        Self {
            format: NET_FORMAT.into(),
            format_version: NET_FORMAT_VERSION,
            mimic_version: env!("CARGO_PKG_VERSION").into(),
            kind,
            model,
            encoder,
            loss: None,
            env_id: None,
            observation_space: None,
            action_space: None,
            algorithm: None,
        }
    }
    /// Record the env (id and spaces).
    pub fn with_env(mut self, spec: &EnvSpec) -> Self {
        self.env_id = Some(spec.id.clone());
        self.observation_space = Some(spec.observation_space.clone());
        self.action_space = Some(spec.action_space.clone());
        self
    }
}

/// Either built-in model, chosen at run time (what files load into).
#[derive(Clone, Debug)]
pub enum AnyModel {
    /// An MLP on burn.
    Mlp(Mlp),
    /// A convolutional network.
    Cnn(Cnn),
    /// A linear model.
    Linear(LinearModel),
}

impl AnyModel {
    /// A freshly initialised model of this architecture.
    pub fn new(spec: &ModelSpec, rng: &mut Rng) -> Result<Self, NnError> {
        Ok(match spec {
            ModelSpec::Mlp(s) => AnyModel::Mlp(Mlp::new(s.clone(), rng)?),
            ModelSpec::Cnn(s) => AnyModel::Cnn(Cnn::new(s.clone(), rng)?),
            ModelSpec::Linear { input, output } => AnyModel::Linear(LinearModel::new(*input, *output, rng)?),
        })
    }
    /// An all-zero model of this architecture.
    pub fn zeros(spec: &ModelSpec) -> Result<Self, NnError> {
        Ok(match spec {
            ModelSpec::Mlp(s) => AnyModel::Mlp(Mlp::zeros(s.clone())?),
            ModelSpec::Cnn(s) => AnyModel::Cnn(Cnn::zeros(s.clone())?),
            ModelSpec::Linear { input, output } => AnyModel::Linear(LinearModel::zeros(*input, *output)?),
        })
    }
    fn inner(&self) -> &dyn Model {
        match self {
            AnyModel::Mlp(m) => m,
            AnyModel::Cnn(m) => m,
            AnyModel::Linear(m) => m,
        }
    }
    /// Run batched passes (and resident training, [`crate::nn::Regressor`]) on
    /// `device`; a linear model runs on the CPU only.
    pub fn set_device(&mut self, device: super::ComputeDevice) -> Result<(), NnError> {
        match self {
            AnyModel::Mlp(m) => m.set_device(device),
            AnyModel::Cnn(m) => m.set_device(device),
            AnyModel::Linear(_) if device == super::ComputeDevice::Flex => Ok(()),
            AnyModel::Linear(_) => Err(NnError::Config {
                name: "device",
                value: format!("{device:?}").to_lowercase(),
                why: "a linear model runs on the CPU (flex) only",
            }),
        }
    }
    fn inner_mut(&mut self) -> &mut dyn Model {
        match self {
            AnyModel::Mlp(m) => m,
            AnyModel::Cnn(m) => m,
            AnyModel::Linear(m) => m,
        }
    }
}

impl Model for AnyModel {
    fn input_dim(&self) -> usize {
        self.inner().input_dim()
    }
    fn output_dim(&self) -> usize {
        self.inner().output_dim()
    }
    fn params(&self) -> &[f32] {
        self.inner().params()
    }
    fn params_mut(&mut self) -> &mut [f32] {
        self.inner_mut().params_mut()
    }
    fn param_tensors(&self) -> Vec<(String, Vec<usize>, usize)> {
        self.inner().param_tensors()
    }
    fn predict(&self, x: &[f32], n: usize, out: &mut Vec<f32>) -> Result<(), NnError> {
        self.inner().predict(x, n, out)
    }
    fn predict_one(&self, x: &[f32], out: &mut [f32]) {
        self.inner().predict_one(x, out)
    }
    fn grad_with(
        &self,
        x: &[f32],
        n: usize,
        head: &mut dyn FnMut(&[f32], &mut [f32]) -> f32,
        grad: &mut [f32],
    ) -> Result<f32, NnError> {
        self.inner().grad_with(x, n, head, grad)
    }
    fn spec(&self) -> ModelSpec {
        self.inner().spec()
    }
    fn device(&self) -> super::ComputeDevice {
        self.inner().device()
    }
    #[cfg(feature = "gpu")]
    fn forward_burn(
        &self,
        theta: &burn::tensor::Tensor<1>,
        x: &[f32],
        n: usize,
        dev: &burn::tensor::Device,
    ) -> Option<burn::tensor::Tensor<2>> {
        self.inner().forward_burn(theta, x, n, dev)
    }
}

/// A network read from a file.
#[derive(Clone, Debug)]
pub struct LoadedNet {
    /// Its header.
    pub header: NetHeader,
    /// Its model, with the stored weights.
    pub model: AnyModel,
}

impl LoadedNet {
    /// Check that the network was trained on an env with this id and these spaces.
    pub fn check_env(&self, spec: &EnvSpec) -> Result<(), NnError> {
        let h = &self.header;
        let mismatch = |what: &str, file: String, env: String| {
            Err(NnError::File(format!(
                "network file was trained with {what} {file}, but the env {} has {env}",
                spec.id
            )))
        };
        if let Some(id) = &h.env_id {
            if id != &spec.id {
                return mismatch("env id", id.clone(), spec.id.clone());
            }
        }
        if let Some(o) = &h.observation_space {
            if o != &spec.observation_space {
                return mismatch("observation space", o.to_string(), spec.observation_space.to_string());
            }
        }
        if let Some(a) = &h.action_space {
            if a != &spec.action_space {
                return mismatch("action space", a.to_string(), spec.action_space.to_string());
            }
        }
        if h.encoder.obs_dim() != spec.observation_space.flat_dim() {
            return mismatch(
                "observation width",
                h.encoder.obs_dim().to_string(),
                spec.observation_space.flat_dim().to_string(),
            );
        }
        Ok(())
    }
}

/// Serialize a network with its header to safetensors bytes.
pub fn net_to_bytes(header: &NetHeader, model: &dyn Model) -> Result<Vec<u8>, NnError> {
    if header.model != model.spec() {
        return Err(NnError::File(format!(
            "header architecture {:?} does not match the model {:?}",
            header.model,
            model.spec()
        )));
    }
    let mut w = TensorWriter::default();
    w.meta("mimic", serde_json::to_string(header).map_err(|e| NnError::File(e.to_string()))?);
    put_model(&mut w, "", model);
    Ok(w.to_bytes()?)
}

/// Write a network file (atomically: a temporary file renamed into place).
pub fn save_net(path: &Path, header: &NetHeader, model: &dyn Model) -> Result<(), NnError> {
    Ok(write_atomic(path, &net_to_bytes(header, model)?)?)
}

/// Read a network from safetensors bytes, checking header and tensors.
pub fn load_net_bytes(bytes: &[u8]) -> Result<LoadedNet, NnError> {
    let r = TensorReader::parse(bytes)?;
    let header: NetHeader = serde_json::from_str(r.meta("mimic")?)
        .map_err(|e| NnError::File(format!("network file header is not a mimic header: {e}")))?;
    if header.format != NET_FORMAT {
        return Err(NnError::File(format!("file format is '{}', expected '{NET_FORMAT}'", header.format)));
    }
    if header.format_version > NET_FORMAT_VERSION {
        return Err(NnError::File(format!(
            "file format version {} is newer than this mimic ({NET_FORMAT_VERSION}); written by mimic {}",
            header.format_version, header.mimic_version
        )));
    }
    if header.encoder.feature_dim() != header.model.input_dim() {
        return Err(NnError::File(format!(
            "header is inconsistent: encoder gives {} features but the model takes {}",
            header.encoder.feature_dim(),
            header.model.input_dim()
        )));
    }
    let mut model = AnyModel::zeros(&header.model)?;
    get_model(&r, "", &mut model)?;
    Ok(LoadedNet { header, model })
}

/// Read a network file.
pub fn load_net(path: &Path) -> Result<LoadedNet, NnError> {
    let bytes =
        std::fs::read(path).map_err(|source| NnError::Io { path: path.display().to_string(), source })?;
    guard_load(|| load_net_bytes(&bytes), NnError::File)
        .and_then(|r| r)
        .map_err(|e| NnError::File(format!("{}: {e}", path.display())))
}

pub(crate) fn put_model(w: &mut TensorWriter, prefix: &str, model: &dyn Model) {
    let p = model.params();
    for (name, shape, off) in model.param_tensors() {
        let len: usize = shape.iter().product();
        w.f32(&format!("{prefix}{name}"), shape, &p[off..off + len]);
    }
}

pub(crate) fn get_model(r: &TensorReader<'_>, prefix: &str, model: &mut dyn Model) -> Result<(), NnError> {
    for (name, shape, off) in model.param_tensors() {
        let v = r.f32(&format!("{prefix}{name}"), &shape)?;
        model.params_mut()[off..off + v.len()].copy_from_slice(&v);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{Activation, MlpSpec};

    fn header_and_net() -> (NetHeader, Mlp) {
        let spec = MlpSpec { input: 4, hidden: vec![8], output: 2, activation: Activation::Relu };
        let m = Mlp::new(spec, &mut crate::rng::split(0, "init")).unwrap();
        let env = EnvSpec {
            id: "Test-v0".into(),
            observation_space: Space::flat_box(vec![-1.0; 4], vec![1.0; 4]),
            action_space: Space::discrete(2),
            max_episode_steps: None,
            reward_threshold: None,
        };
        (NetHeader::new(NetKind::QNetwork, m.spec(), ObsEncoder::Identity { dim: 4 }).with_env(&env), m)
    }

    #[test]
    fn round_trip_is_exact() {
        let (h, m) = header_and_net();
        let bytes = net_to_bytes(&h, &m).unwrap();
        let l = load_net_bytes(&bytes).unwrap();
        assert_eq!(l.header, h);
        assert_eq!(l.model.params(), m.params());
    }

    #[test]
    fn corruption_and_mismatch_are_clear_errors() {
        let (h, m) = header_and_net();
        let bytes = net_to_bytes(&h, &m).unwrap();
        let e = load_net_bytes(&bytes[..bytes.len() / 2]).unwrap_err().to_string();
        assert!(e.contains("not a valid safetensors"), "{e}");
        let mut h2 = h.clone();
        h2.model =
            ModelSpec::Mlp(MlpSpec { input: 4, hidden: vec![9], output: 2, activation: Activation::Relu });
        let mut w = TensorWriter::default();
        w.meta("mimic", serde_json::to_string(&h2).unwrap());
        put_model(&mut w, "", &m);
        let e = load_net_bytes(&w.to_bytes().unwrap()).unwrap_err().to_string();
        assert!(e.contains("layers.0.weight") && e.contains("shape"), "{e}");
        let mut other = l_env();
        other.id = "Other-v0".into();
        let e = load_net_bytes(&bytes).unwrap().check_env(&other).unwrap_err().to_string();
        assert!(e.contains("Test-v0") && e.contains("Other-v0"), "{e}");
    }

    fn l_env() -> EnvSpec {
        EnvSpec {
            id: "Test-v0".into(),
            observation_space: Space::flat_box(vec![-1.0; 4], vec![1.0; 4]),
            action_space: Space::discrete(2),
            max_episode_steps: None,
            reward_threshold: None,
        }
    }
}
