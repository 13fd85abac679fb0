//! Minari's metadata in a dataset file: the space strings (`Box(low, high, shape, float32)`,
//! `Discrete(n)`), Python-flavoured JSON, the env spec of a Gymnasium registration, and the
//! dataset and episode records Minari's `DataCollector` writes.

use std::path::Path;

use serde_json::{json, Map, Value};

use super::*;
use crate::data::dataset::{Dataset, DatasetMeta, TrajectoryStats};
use crate::data::trajectory::Trajectory;
use crate::data::DataError;
use crate::env::{BoxSpace, Discrete, Space};

/// A space in Minari's `serialize_space` JSON (Python `json.dumps` style, `Infinity` for ±∞).
pub(super) fn space_to_minari(space: &Space) -> String {
    match space {
        Space::Discrete(d) => {
            format!(r#"{{"type": "Discrete", "dtype": "int64", "start": 0, "n": {}}}"#, d.n())
        }
        Space::Box(b) => {
            let shape: Vec<String> = b.shape().iter().map(|s| s.to_string()).collect();
            format!(
                r#"{{"type": "Box", "dtype": "float32", "shape": [{}], "low": {}, "high": {}}}"#,
                shape.join(", "),
                nested(b.low(), b.shape()),
                nested(b.high(), b.shape())
            )
        }
    }
}

/// `values` as NumPy's `tolist()` nests them for `shape`, each an f32 widened to f64 (Python's repr).
pub(super) fn nested(values: &[f32], shape: &[usize]) -> String {
    fn num(v: f32) -> String {
        if v == f32::INFINITY {
            "Infinity".into()
        } else if v == f32::NEG_INFINITY {
            "-Infinity".into()
        } else {
            format!("{:?}", v as f64)
        }
    }
    match shape.split_first() {
        None => values.first().map(|&v| num(v)).unwrap_or_default(),
        Some((&n, rest)) => {
            let step: usize = rest.iter().product();
            let parts: Vec<String> =
                (0..n).map(|i| nested(&values[i * step..(i + 1) * step], rest)).collect();
            format!("[{}]", parts.join(", "))
        }
    }
}

/// Parse Python-style JSON, where `NaN`, `Infinity` and `-Infinity` may appear as numbers: they are
/// quoted first so that serde_json reads them as strings.
pub(super) fn parse_python_json(s: &str) -> Result<Value, String> {
    let mut out = String::with_capacity(s.len() + 16);
    let mut in_string = false;
    let mut escaped = false;
    let mut rest = s;
    while let Some(c) = rest.chars().next() {
        if in_string {
            out.push(c);
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_string = false;
            }
            rest = &rest[c.len_utf8()..];
            continue;
        }
        if c == '"' {
            in_string = true;
        }
        if let Some(tok) = ["-Infinity", "Infinity", "NaN"].into_iter().find(|t| rest.starts_with(t)) {
            out.push('"');
            out.push_str(tok);
            out.push('"');
            rest = &rest[tok.len()..];
            continue;
        }
        out.push(c);
        rest = &rest[c.len_utf8()..];
    }
    serde_json::from_str(&out).map_err(|e| e.to_string())
}

pub(super) fn flatten_numbers(v: &Value, out: &mut Vec<f32>) -> Result<(), String> {
    match v {
        Value::Array(items) => items.iter().try_for_each(|x| flatten_numbers(x, out)),
        Value::Number(n) => {
            out.push(n.as_f64().ok_or_else(|| format!("bad number {n}"))? as f32);
            Ok(())
        }
        Value::String(s) if s == "Infinity" => {
            out.push(f32::INFINITY);
            Ok(())
        }
        Value::String(s) if s == "-Infinity" => {
            out.push(f32::NEG_INFINITY);
            Ok(())
        }
        other => Err(format!("bound {other} is not a number")),
    }
}

/// A space from Minari's serialized JSON string; only `Discrete` (start 0) and float `Box`.
pub(super) fn space_from_minari(s: &str) -> Result<Space, String> {
    let v = parse_python_json(s)?;
    let ty = v.get("type").and_then(Value::as_str).ok_or("no \"type\"")?;
    match ty {
        "Discrete" => {
            let n = v.get("n").and_then(Value::as_u64).ok_or("Discrete without integer \"n\"")?;
            let start = v.get("start").and_then(Value::as_i64).unwrap_or(0);
            if start != 0 {
                return Err(format!("Discrete with start {start}: mimic supports start 0 only"));
            }
            Ok(Space::Discrete(Discrete::new(n as usize).map_err(|e| e.to_string())?))
        }
        "Box" => {
            let dtype = v.get("dtype").and_then(Value::as_str).unwrap_or("float32");
            if dtype != "float32" && dtype != "float64" {
                return Err(format!(
                    "Box of dtype {dtype}: mimic supports float32 (and reads float64 bounds as float32)"
                ));
            }
            let shape: Vec<usize> = v
                .get("shape")
                .and_then(Value::as_array)
                .ok_or("Box without \"shape\"")?
                .iter()
                .map(|x| x.as_u64().map(|n| n as usize).ok_or_else(|| format!("bad shape entry {x}")))
                .collect::<Result<_, _>>()?;
            let (mut low, mut high) = (Vec::new(), Vec::new());
            flatten_numbers(v.get("low").ok_or("Box without \"low\"")?, &mut low)?;
            flatten_numbers(v.get("high").ok_or("Box without \"high\"")?, &mut high)?;
            Ok(Space::Box(BoxSpace::new(low, high, shape).map_err(|e| e.to_string())?))
        }
        other => Err(format!("space type {other} is not supported (mimic supports Box and Discrete)")),
    }
}

/// Gymnasium's registration of the envs that mimic reproduces number for number (Gymnasium
/// 1.x's `gymnasium.spec(id)`): entry point, vector entry point, reward threshold and kwargs, so
/// that Minari's `recover_environment()` makes the same env. `FrozenLake*NotSlippery-v1` are
/// Gymnasium's `FrozenLake` with `is_slippery=False` (mimic's ids; Gymnasium registers no such id).
pub(super) fn gymnasium_registration(
    id: &str,
) -> Option<(&'static str, Option<&'static str>, Option<f64>, Value)> {
    const FL: &str = "gymnasium.envs.toy_text.frozen_lake:FrozenLakeEnv";
    const CW: &str = "gymnasium.envs.toy_text.cliffwalking:CliffWalkingEnv";
    Some(match id {
        "CartPole-v1" => (
            "gymnasium.envs.classic_control.cartpole:CartPoleEnv",
            Some("gymnasium.envs.classic_control.cartpole:CartPoleVectorEnv"),
            Some(475.0),
            json!({}),
        ),
        "MountainCar-v0" => {
            ("gymnasium.envs.classic_control.mountain_car:MountainCarEnv", None, Some(-110.0), json!({}))
        }
        "MountainCarContinuous-v0" => (
            "gymnasium.envs.classic_control.continuous_mountain_car:Continuous_MountainCarEnv",
            None,
            Some(90.0),
            json!({}),
        ),
        "Acrobot-v1" => ("gymnasium.envs.classic_control.acrobot:AcrobotEnv", None, Some(-100.0), json!({})),
        "Pendulum-v1" => ("gymnasium.envs.classic_control.pendulum:PendulumEnv", None, None, json!({})),
        "FrozenLake-v1" => (FL, None, Some(0.7), json!({"map_name": "4x4"})),
        "FrozenLake8x8-v1" => (FL, None, Some(0.85), json!({"map_name": "8x8"})),
        "FrozenLakeNotSlippery-v1" => (FL, None, None, json!({"map_name": "4x4", "is_slippery": false})),
        "FrozenLake8x8NotSlippery-v1" => (FL, None, None, json!({"map_name": "8x8", "is_slippery": false})),
        "CliffWalking-v1" => (CW, None, None, json!({})),
        "CliffWalkingSlippery-v1" => (CW, None, None, json!({"is_slippery": true})),
        _ => return None,
    })
}

/// Gymnasium's `EnvSpec.to_json()` for the dataset's env. Envs that Gymnasium has get its
/// registration ([`gymnasium_registration`]); mimic's own envs get the Python package's entry
/// point (`mimic:MimicEnv` with `kwargs = {"id": ...}`), which `pip install ./crates/mimic-py`
/// provides. Either way Minari's `recover_environment()` can make the env.
pub(super) fn env_spec_json(meta: &DatasetMeta) -> String {
    let (entry, vector_entry, threshold, mut kwargs) =
        gymnasium_registration(&meta.env_id).unwrap_or_else(|| {
            ("mimic:MimicEnv", Some("mimic:MimicVectorEnv"), None, json!({ "id": meta.env_id }))
        });
    // The env's own kwargs (`--env-kwargs`) beside the registration's, as strings: mimic's envs
    // parse them as `--env-kwargs` does, and `mimic.MimicEnv` passes them on.
    if let Some(map) = kwargs.as_object_mut() {
        for (k, v) in meta.env_kwarg_pairs() {
            map.insert(k.to_string(), Value::String(v.to_string()));
        }
    }
    json!({
        "id": meta.env_id,
        "entry_point": entry,
        "reward_threshold": threshold,
        "nondeterministic": false,
        "max_episode_steps": meta.max_episode_steps,
        "order_enforce": true,
        "disable_env_checker": false,
        "kwargs": kwargs,
        "additional_wrappers": [],
        "vector_entry_point": vector_entry,
    })
    .to_string()
}

/// The dataset metadata as Minari's `metadata.json` holds it.
pub(super) fn minari_metadata(dataset: &Dataset) -> Map<String, Value> {
    let meta = dataset.meta();
    let mut m = Map::new();
    m.insert("total_episodes".into(), json!(dataset.total_episodes()));
    m.insert("total_steps".into(), json!(dataset.total_steps()));
    m.insert("data_format".into(), json!("parquet"));
    m.insert("jpeg_encoding".into(), json!(false));
    m.insert("observation_space".into(), json!(space_to_minari(&meta.observation_space)));
    m.insert("action_space".into(), json!(space_to_minari(&meta.action_space)));
    m.insert("env_spec".into(), json!(env_spec_json(meta)));
    m.insert("dataset_id".into(), json!(meta.dataset_id));
    if let Some(a) = &meta.author {
        m.insert("author".into(), json!([a]));
    }
    if let Some(a) = &meta.algorithm_name {
        m.insert("algorithm_name".into(), json!(a));
    }
    m.insert("minari_version".into(), json!(MINARI_FORMAT_VERSION));
    m.insert(KEY_MIMIC_VERSION.into(), json!(MIMIC_VERSION));
    m
}

/// Per-episode metadata: Minari's `{"id", "total_steps", "seed"}` plus its `rewards_*` statistics.
pub(super) fn episode_metadata(id: usize, t: &Trajectory) -> Value {
    let s = TrajectoryStats::of(t);
    let mut m = Map::new();
    m.insert("id".into(), json!(id));
    m.insert("total_steps".into(), json!(t.len()));
    if let Some(seed) = t.seed() {
        m.insert("seed".into(), json!(seed));
    }
    m.insert("rewards_sum".into(), json!(s.total_reward));
    for (k, v) in [
        ("rewards_mean", s.reward_mean),
        ("rewards_std", s.reward_std),
        ("rewards_max", s.reward_max),
        ("rewards_min", s.reward_min),
    ] {
        if let Some(v) = v {
            m.insert(k.into(), json!(v));
        }
    }
    Value::Object(m)
}

/// What the metadata says: the dataset's [`DatasetMeta`] and the totals to check the data against.
/// How a dataset folder stores its steps (Minari's `data_format`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum StepFormat {
    /// `data/<id>/part-0.parquet`.
    Parquet,
    /// `data/<id>/part-0.arrow` (Arrow IPC files).
    Arrow,
}

impl StepFormat {
    /// The episode files' extension.
    pub(super) fn extension(self) -> &'static str {
        match self {
            StepFormat::Parquet => "parquet",
            StepFormat::Arrow => "arrow",
        }
    }
}

pub(super) struct ParsedMeta {
    pub(super) format: StepFormat,
    pub(super) meta: DatasetMeta,
    pub(super) total_episodes: usize,
    pub(super) total_steps: usize,
}

pub(super) fn parse_minari_metadata(path: &Path, text: &str) -> Result<ParsedMeta, DataError> {
    let v = parse_python_json(text).map_err(|e| meta_err(path, format!("not valid JSON: {e}")))?;
    let obj = v.as_object().ok_or_else(|| meta_err(path, "not a JSON object"))?;
    let string = |k: &str| -> Result<&str, DataError> {
        obj.get(k).and_then(Value::as_str).ok_or_else(|| meta_err(path, format!("missing string `{k}`")))
    };
    let count = |k: &str| -> Result<usize, DataError> {
        obj.get(k)
            .and_then(Value::as_u64)
            .map(|n| n as usize)
            .ok_or_else(|| meta_err(path, format!("missing non-negative integer `{k}`")))
    };
    let format = match obj.get("data_format").map(|f| (f, f.as_str())) {
        None | Some((_, Some("parquet"))) => StepFormat::Parquet,
        Some((_, Some("arrow"))) => StepFormat::Arrow,
        Some((_, Some("hdf5"))) => {
            return Err(meta_err(
                path,
                "data_format \"hdf5\" is read through the Python package (`mimic.read_dataset`, with \
                 h5py; no HDF5 crate builds without the C library): read it there, or convert it with \
                 `python -m mimic.minari_convert PATH OUT`",
            ))
        }
        Some((f, _)) => {
            return Err(meta_err(
                path,
                format!("data_format {f} is not one of Minari's \"parquet\", \"arrow\" or \"hdf5\""),
            ))
        }
    };
    let dataset_id = string("dataset_id")?.to_string();
    let space = |k: &str| -> Result<Space, DataError> {
        space_from_minari(string(k)?).map_err(|e| meta_err(path, format!("`{k}`: {e}")))
    };
    let observation_space = space("observation_space")?;
    let action_space = space("action_space")?;
    let env_spec =
        parse_python_json(string("env_spec")?).map_err(|e| meta_err(path, format!("`env_spec`: {e}")))?;
    let env_id = env_spec
        .get("id")
        .and_then(Value::as_str)
        .ok_or_else(|| meta_err(path, "`env_spec` has no \"id\""))?
        .to_string();
    let max_episode_steps = env_spec.get("max_episode_steps").and_then(Value::as_u64).map(|n| n as usize);
    // A mimic env's kwargs are those of its spec but `id` (which names the env for
    // `mimic:MimicEnv`); Gymnasium's registrations carry only their own defaults.
    let mut env_kwargs = Vec::new();
    if env_spec.get("entry_point").and_then(Value::as_str) == Some("mimic:MimicEnv") {
        if let Some(map) = env_spec.get("kwargs").and_then(Value::as_object) {
            for (k, v) in map.iter().filter(|(k, _)| k.as_str() != "id") {
                let v = match v {
                    Value::String(s) => s.clone(),
                    other => other.to_string(),
                };
                env_kwargs.push(format!("{k}={v}"));
            }
        }
    }
    env_kwargs.sort();
    let algorithm_name = obj.get("algorithm_name").and_then(Value::as_str).map(str::to_string);
    let author = match obj.get("author") {
        Some(Value::String(s)) => Some(s.clone()),
        Some(Value::Array(a)) if !a.is_empty() => {
            Some(a.iter().filter_map(Value::as_str).collect::<Vec<_>>().join(", "))
        }
        _ => None,
    };
    Ok(ParsedMeta {
        format,
        meta: DatasetMeta {
            dataset_id,
            env_id,
            max_episode_steps,
            observation_space,
            action_space,
            algorithm_name,
            author,
            env_kwargs: env_kwargs.join(","),
        },
        total_episodes: count("total_episodes")?,
        total_steps: count("total_steps")?,
    })
}

/// The seed in a per-episode metadata object, if any.
pub(super) fn seed_of(path: &Path, v: &Value) -> Result<Option<u64>, DataError> {
    match v.get("seed") {
        None | Some(Value::Null) => Ok(None),
        Some(s) => s
            .as_u64()
            .map(Some)
            .ok_or_else(|| meta_err(path, format!("episode seed {s} is not a non-negative integer"))),
    }
}
