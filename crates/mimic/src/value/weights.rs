//! The weights file of a tabular or linear value run: a [`QFunction`]'s parameters on disk.
//!
//! `mimic train sarsa|q-learning|expected-sarsa` saves its approximator as `weights.safetensors`
//! ([`WEIGHTS_FILE`]): one f64 tensor `q` holding [`QFunction::params`] (state-major
//! `[n_states, n_actions]` for a table, action-major `[n_actions, n_features]` for linear heads),
//! with a metadata map that describes it: `format` ([`WEIGHTS_FORMAT`]), `approx` (the
//! [`FeatureSpec`]), `bounds` (the [`BoundsSpec`], empty if none), `n_actions`,
//! `observation_space`, `env` (the env id), `algo`, `layout` and `q` (the approximator's name).
//! [`weights_bytes`] writes it with the metadata keys sorted, so the same run gives the same
//! bytes; [`load_weights`] rebuilds the approximator with [`build_q`] and checks everything it
//! reads against the env it is loaded for (env id, observation space, number of actions, tensor
//! dtype and shape), so a file for another env is an error that names both.
//!
//! ```
//! use mimic::value::weights::{load_weights_bytes, weights_bytes};
//! use mimic::value::{build_q, FeatureSpec, QFunction};
//! use mimic::env::Env;
//! let env = mimic::envs::make("FrozenLake-v1").unwrap();
//! let spec = env.spec();
//! let mut q = build_q(&FeatureSpec::Tabular, &spec.observation_space, 4, None).unwrap();
//! q.update(&[3.0], 2, 1.0, 0.5).unwrap();
//! let bytes = weights_bytes(&*q, &FeatureSpec::Tabular, None, spec, "q-learning").unwrap();
//! let mut back = load_weights_bytes(&bytes, "weights.safetensors", spec).unwrap();
//! assert_eq!(back.q.params(), q.params());
//! assert_eq!(back.q.greedy(&[3.0]).unwrap(), 2);
//! assert_eq!(back.algo.as_deref(), Some("q-learning"));
//! ```

use std::collections::BTreeMap;
use std::path::Path;

use super::{build_q, BoundsSpec, FeatureSpec, QFunction};
use crate::env::{EnvSpec, Space};

/// Name of the weights file in a tabular or linear value run folder.
pub const WEIGHTS_FILE: &str = "weights.safetensors";

/// The `format` entry of the weights' metadata.
pub const WEIGHTS_FORMAT: &str = "mimic.qfunction.v1";

/// Why a weights file cannot be written or read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WeightsError {
    /// The file cannot be read.
    #[error("cannot read {path}: {why}")]
    Io {
        /// the file
        path: String,
        /// the operating system's reason
        why: String,
    },
    /// The file is not a mimic weights file, or not one for this env.
    #[error("{path}: {why}")]
    Invalid {
        /// the file
        path: String,
        /// what is wrong, naming the values found and expected
        why: String,
    },
    /// The parameters cannot be serialized (a shape that does not fit the parameter count).
    #[error("cannot write the weights: {0}")]
    Write(String),
}

/// A Q function read back from a weights file.
#[derive(Debug)]
pub struct SavedQ {
    /// The approximator with the saved parameters.
    pub q: Box<dyn QFunction>,
    /// Its spec (`tabular`, `tiles:8x8x8`, ...).
    pub approx: FeatureSpec,
    /// The observation bounds it was built with, if any.
    pub bounds: Option<BoundsSpec>,
    /// The algorithm that trained it (`sarsa`, `q-learning`, `expected-sarsa`), if recorded.
    pub algo: Option<String>,
}

/// The weights file for `q` (built from `approx` and `bounds`) trained by `algo` on the env of
/// `env`: the parameters as one f64 tensor `q` with a self-describing, deterministic header.
pub fn weights_bytes(
    q: &dyn QFunction,
    approx: &FeatureSpec,
    bounds: Option<&BoundsSpec>,
    env: &EnvSpec,
    algo: &str,
) -> Result<Vec<u8>, WeightsError> {
    let n_actions = q.n_actions();
    let params = q.params();
    let (shape, layout) = match approx {
        FeatureSpec::Tabular => {
            (vec![params.len() / n_actions, n_actions], "state-major [n_states, n_actions]")
        }
        _ => (vec![n_actions, params.len() / n_actions], "action-major [n_actions, n_features]"),
    };
    let data: Vec<u8> = params.iter().flat_map(|x| x.to_le_bytes()).collect();
    let write = |e: &dyn std::fmt::Display| WeightsError::Write(e.to_string());
    let view =
        safetensors::tensor::TensorView::new(safetensors::Dtype::F64, shape, &data).map_err(|e| write(&e))?;
    let meta: BTreeMap<String, String> = [
        ("format", WEIGHTS_FORMAT.to_string()),
        ("approx", approx.to_string()),
        ("bounds", bounds.map(|b| b.to_string()).unwrap_or_default()),
        ("n_actions", n_actions.to_string()),
        ("observation_space", env.observation_space.to_string()),
        ("env", env.id.clone()),
        ("algo", algo.to_string()),
        ("layout", layout.to_string()),
        ("q", q.name()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    // Sorted header keys: the same run gives the same bytes.
    crate::data::tensor_io::safetensors_bytes(vec![("q".to_string(), view)], &meta).map_err(WeightsError::Write)
}

/// Whether `bytes` is a safetensors file whose metadata says it is a weights file
/// ([`WEIGHTS_FORMAT`]), as opposed to, e.g., a network file of [`crate::nn`].
pub fn is_weights_file(bytes: &[u8]) -> bool {
    safetensors::SafeTensors::read_metadata(bytes)
        .ok()
        .and_then(|(_, h)| h.metadata().as_ref().and_then(|m| m.get("format").cloned()))
        .is_some_and(|f| f == WEIGHTS_FORMAT)
}

/// Read the weights file `path` back into a Q function for the env of `env` (see
/// [`load_weights_bytes`] for the checks).
pub fn load_weights(path: &Path, env: &EnvSpec) -> Result<SavedQ, WeightsError> {
    let bytes = std::fs::read(path)
        .map_err(|e| WeightsError::Io { path: path.display().to_string(), why: e.to_string() })?;
    load_weights_bytes(&bytes, &path.display().to_string(), env)
}

/// Read a weights file's bytes (`what` names it in errors) into a Q function for the env of
/// `env`, checking the metadata (format, env id, approximator, observation space, number of
/// actions) and the tensor's dtype and shape.
pub fn load_weights_bytes(bytes: &[u8], what: &str, env: &EnvSpec) -> Result<SavedQ, WeightsError> {
    // A panic in a decoder becomes an error naming the file (see `guard_load`).
    crate::data::tensor_io::guard_load(
        || load_weights_inner(bytes, what, env),
        |why| WeightsError::Invalid { path: what.to_string(), why },
    )?
}

fn load_weights_inner(bytes: &[u8], what: &str, env: &EnvSpec) -> Result<SavedQ, WeightsError> {
    let bad = |why: String| WeightsError::Invalid { path: what.to_string(), why };
    let st = safetensors::SafeTensors::deserialize(bytes)
        .map_err(|e| bad(format!("not a safetensors file ({e})")))?;
    let (_, header) = safetensors::SafeTensors::read_metadata(bytes).map_err(|e| bad(e.to_string()))?;
    let meta = header
        .metadata()
        .as_ref()
        .ok_or_else(|| bad("the file has no metadata; it was not written by mimic train".into()))?;
    let get = |k: &str| meta.get(k).ok_or_else(|| bad(format!("metadata has no '{k}' entry")));
    if get("format")? != WEIGHTS_FORMAT {
        return Err(bad(format!("format '{}' is not {WEIGHTS_FORMAT}", get("format")?)));
    }
    if let Some(id) = meta.get("env").filter(|id| !id.is_empty()) {
        if *id != env.id {
            return Err(bad(format!("the weights were trained on {id}, not {}", env.id)));
        }
    }
    let approx: FeatureSpec = get("approx")?.parse().map_err(|e| bad(format!("metadata 'approx': {e}")))?;
    let bounds: Option<BoundsSpec> = match get("bounds")?.as_str() {
        "" => None,
        b => Some(b.parse().map_err(|e| bad(format!("metadata 'bounds': {e}")))?),
    };
    let space = get("observation_space")?;
    if *space != env.observation_space.to_string() {
        return Err(bad(format!(
            "trained on observation space {space}, but {} has {}",
            env.id, env.observation_space
        )));
    }
    let n: usize = get("n_actions")?.parse().map_err(|e| bad(format!("metadata 'n_actions': {e}")))?;
    let env_n = match &env.action_space {
        Space::Discrete(d) => d.n(),
        other => {
            return Err(bad(format!(
                "a Q function acts in a Discrete action space, but {} has {other}",
                env.id
            )))
        }
    };
    if n != env_n {
        return Err(bad(format!("{n} actions, but {} has {}", env.id, env.action_space)));
    }
    let mut q =
        build_q(&approx, &env.observation_space, n, bounds.as_ref()).map_err(|e| bad(e.to_string()))?;
    let t = st.tensor("q").map_err(|_| bad("no tensor 'q'".into()))?;
    let want = q.params().len();
    if t.dtype() != safetensors::Dtype::F64
        || t.shape().iter().product::<usize>() != want
        || t.shape().len() != 2
    {
        return Err(bad(format!(
            "tensor 'q' is {:?} {:?}, expected F64 with {want} entries for {approx} and {n} actions",
            t.dtype(),
            t.shape()
        )));
    }
    for (w, b) in q.params_mut().iter_mut().zip(t.data().chunks_exact(8)) {
        *w = f64::from_le_bytes(b.try_into().expect("chunks_exact(8) gives 8 bytes"));
    }
    let algo = meta.get("algo").filter(|a| !a.is_empty()).cloned();
    Ok(SavedQ { q, approx, bounds, algo })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::Env;

    #[test]
    fn weights_round_trip_and_are_checked_on_load() {
        let env = crate::envs::make("MountainCar-v0").unwrap();
        let spec = env.spec().clone();
        let approx: FeatureSpec = "tiles:4x3x5".parse().unwrap();
        let mut q = build_q(&approx, &spec.observation_space, 3, None).unwrap();
        for (i, w) in q.params_mut().iter_mut().enumerate() {
            *w = i as f64 * 0.25 - 3.0;
        }
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(WEIGHTS_FILE);
        let bytes = weights_bytes(&*q, &approx, None, &spec, "sarsa").unwrap();
        // Same Q, same bytes (the metadata is written in sorted order).
        assert_eq!(bytes, weights_bytes(&*q, &approx, None, &spec, "sarsa").unwrap());
        assert!(is_weights_file(&bytes));
        std::fs::write(&p, &bytes).unwrap();
        let back = load_weights(&p, &spec).unwrap();
        assert_eq!(back.approx, approx);
        assert_eq!(back.bounds, None);
        assert_eq!(back.algo.as_deref(), Some("sarsa"));
        assert_eq!(back.q.params(), q.params());
        // The same file for another env is refused, naming both ids.
        let cp = crate::envs::make("CartPole-v1").unwrap();
        let e = load_weights(&p, cp.spec()).err().unwrap().to_string();
        assert!(e.contains("MountainCar-v0") && e.contains("CartPole-v1") && e.contains(WEIGHTS_FILE), "{e}");
        // A file without mimic's metadata is refused.
        let data = vec![0u8; 8];
        let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F64, vec![1], &data).unwrap();
        let plain = safetensors::serialize([("q", view)], None).unwrap();
        assert!(!is_weights_file(&plain));
        std::fs::write(&p, plain).unwrap();
        let e = load_weights(&p, &spec).err().unwrap().to_string();
        assert!(e.contains("no metadata"), "{e}");
        // A missing file names itself.
        let e = load_weights(&dir.path().join("nothing.safetensors"), &spec).err().unwrap().to_string();
        assert!(e.contains("nothing.safetensors"), "{e}");
    }

    #[test]
    fn a_tabular_file_with_another_shape_is_refused() {
        // Same env id, but a table of the wrong size (e.g. a file edited by hand).
        let env = crate::envs::make("FrozenLake-v1").unwrap();
        let spec = env.spec().clone();
        let q = crate::value::TabularQ::new(8, 4, 0.0).unwrap();
        let bytes = weights_bytes(&q, &FeatureSpec::Tabular, None, &spec, "q-learning").unwrap();
        let e = load_weights_bytes(&bytes, "w", &spec).err().unwrap().to_string();
        assert!(e.contains("expected F64 with 64 entries"), "{e}");
    }
}
