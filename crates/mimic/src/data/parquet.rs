//! Parquet storage in Minari's Arrow layout (Minari 0.5's `ParquetStorage`, `data_format: "parquet"`).
//!
//! # Columns
//! One row per observation, so an episode of `T` steps has `T + 1` rows:
//!
//! | column         | Arrow type                                     | rows `0..T`  | row `T` (padding) |
//! |----------------|------------------------------------------------|--------------|-------------------|
//! | `episode_id`   | `int64` (single-file form only)                | episode id   | episode id        |
//! | `observations` | `fixed_size_list<float32>[d]` (Box), `int64` (Discrete) | `o_t` | `o_T`      |
//! | `actions`      | `fixed_size_list<float32>[d]` (Box), `int64` (Discrete) | `a_t` | zeros      |
//! | `rewards`      | `float64`                                      | `r_t`        | `0.0`             |
//! | `terminations` | `bool`                                         | `terminated` after step `t` | `false` |
//! | `truncations`  | `bool`                                         | `truncated` after step `t`  | `false` |
//!
//! The padding is what Minari's `_encode_space(..., pad=1)` and `np.pad` write: zeros and
//! `false`; Minari's reader drops the last row of every column but `observations`
//! (`episode["actions"][:-1]`), and so does [`read_dataset`] (whatever the padding holds).
//! No column has nulls. `terminations` and `truncations` may both be true on an episode's last row
//! (a terminal state on the time limit's last step, as Gymnasium reports it); every other row
//! of an episode has both false.
//!
//! # Two forms
//! - **A path ending in `.parquet`**: all episodes in one file, rows grouped by `episode_id`
//!   (`0, 1, 2, ...` in order). The Parquet key-value metadata holds `minari_metadata` (the
//!   JSON that Minari keeps in `metadata.json`), `minari_episode_metadata` (a JSON list of the
//!   per-episode metadata: `id`, `total_steps`, `seed`, reward statistics) and `mimic_version`.
//! - **Any other path: a Minari dataset directory**, laid out as Minari 0.5 writes it (and loads it
//!   with `minari.MinariDataset(path + "/data")`, or `minari.load_dataset(id)` when the directory is
//!   `$MINARI_DATASETS_PATH/<dataset_id>`):
//!   ```text
//!   <path>/data/metadata.json             dataset metadata (Minari keeps it inside data/)
//!   <path>/data/<episode_id>/part-0.parquet    one episode, no episode_id column (the folder
//!                                              name is the partition key, as pyarrow's
//!                                              write_dataset(partitioning=["episode_id"]) writes)
//!   <path>/data/<episode_id>/metadata.json     {"id", "total_steps", "seed", "rewards_*"}
//!   ```
//!
//! The metadata JSON has Minari's keys: `dataset_id`, `total_episodes`, `total_steps`,
//! `data_format: "parquet"`, `observation_space` and `action_space` (strings in Minari's
//! `serialize_space` format, with `Infinity` for infinite bounds as Python's `json` writes it),
//! `env_spec` (a Gymnasium `EnvSpec.to_json()` string: `id`, `max_episode_steps`, and the entry
//! point and kwargs that Gymnasium registers for the env, or the Python package's `mimic:MimicEnv`
//! for mimic's own envs, so that Minari's `recover_environment()` works), `algorithm_name`, `author` (a list), `minari_version` (the Minari release whose format this
//! is) and `mimic_version`.
//!
//! Writes are atomic: the output is written under a temporary name in the same folder and renamed
//! into place; an existing output is an error unless `overwrite` is true.

use std::fs;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, Int64Type};
use arrow_array::{
    Array, ArrayRef, BooleanArray, FixedSizeListArray, Float32Array, Float64Array, Int64Array, RecordBatch,
};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use serde_json::{json, Map, Value};

use super::dataset::{Dataset, DatasetMeta, TrajectoryStats};
use super::trajectory::{Actions, Trajectory};
use super::DataError;
use crate::env::{BoxSpace, Discrete, Space};

/// The Minari release whose dataset format mimic writes (`minari_version` in the metadata; Minari
/// refuses datasets whose version it does not list as supported).
pub const MINARI_FORMAT_VERSION: &str = "0.5.4";
/// Key of the dataset metadata JSON in a single file's Parquet key-value metadata.
pub const KEY_MINARI_METADATA: &str = "minari_metadata";
/// Key of the per-episode metadata JSON list in a single file's Parquet key-value metadata.
pub const KEY_EPISODE_METADATA: &str = "minari_episode_metadata";
/// Key of the mimic version that wrote the file.
pub const KEY_MIMIC_VERSION: &str = "mimic_version";
const MIMIC_VERSION: &str = env!("CARGO_PKG_VERSION");

// ----------------------------------------------------------------------------------------------
// Public entry points

/// Write `dataset` to `path`: one file if `path` ends in `.parquet`, else a Minari dataset
/// directory (module docs). Atomic; an existing output is [`DataError::Exists`] unless `overwrite`.
/// An existing directory is only replaced if it is empty or a dataset (has `data/metadata.json`).
pub fn write_dataset(path: impl AsRef<Path>, dataset: &Dataset, overwrite: bool) -> Result<(), DataError> {
    let path = path.as_ref();
    let single = is_single_file(path);
    let existing = match fs::symlink_metadata(path) {
        Ok(m) => Some(m),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => return Err(io_err(path, e)),
    };
    if let Some(m) = &existing {
        if !overwrite {
            return Err(DataError::Exists { path: path.to_path_buf() });
        }
        if single && !m.is_file() {
            return Err(bad_path(path, "exists and is not a file; will not replace it with a .parquet file"));
        }
        if !single {
            if !m.is_dir() {
                return Err(bad_path(
                    path,
                    "exists and is not a directory (a path ending in .parquet writes one file)",
                ));
            }
            let empty = fs::read_dir(path).map_err(|e| io_err(path, e))?.next().is_none();
            if !empty && !path.join("data").join("metadata.json").is_file() {
                return Err(bad_path(
                    path,
                    "refusing to replace a non-empty directory that is not a dataset (no data/metadata.json)",
                ));
            }
        }
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    fs::create_dir_all(&parent).map_err(|e| io_err(&parent, e))?;

    if single {
        let tmp = sibling(path, "tmp");
        let result = write_single_file(&tmp, dataset)
            .and_then(|()| fs::rename(&tmp, path).map_err(|e| io_err(path, e)));
        if result.is_err() {
            let _ = fs::remove_file(&tmp);
        }
        return result;
    }

    let tmp = sibling(path, "tmp");
    fs::create_dir(&tmp).map_err(|e| io_err(&tmp, e))?;
    if let Err(e) = write_directory(&tmp, dataset) {
        let _ = fs::remove_dir_all(&tmp);
        return Err(e);
    }
    if existing.is_some() {
        let old = sibling(path, "old");
        if let Err(e) = fs::rename(path, &old) {
            let _ = fs::remove_dir_all(&tmp);
            return Err(io_err(path, e));
        }
        if let Err(e) = fs::rename(&tmp, path) {
            let _ = fs::rename(&old, path);
            let _ = fs::remove_dir_all(&tmp);
            return Err(io_err(path, e));
        }
        fs::remove_dir_all(&old).map_err(|e| io_err(&old, e))?;
    } else if let Err(e) = fs::rename(&tmp, path) {
        let _ = fs::remove_dir_all(&tmp);
        return Err(io_err(path, e));
    }
    Ok(())
}

/// Read a dataset written by [`write_dataset`] (or by Minari with `data_format="parquet"`):
/// a `.parquet` file, a dataset directory, or a dataset's `data/` folder.
///
/// Never panics on a corrupted file: what can be checked is checked first (magic bytes, schema,
/// row counts), and a panic inside the Parquet decoder (seen on bit-flipped pages) is caught at
/// this boundary and returned as [`DataError::Corrupt`] naming the file
/// ([`guard_load`](crate::data::tensor_io::guard_load)).
pub fn read_dataset(path: impl AsRef<Path>) -> Result<Dataset, DataError> {
    let path = path.as_ref();
    crate::data::tensor_io::guard_load(
        || read_dataset_unguarded(path),
        |why| DataError::Corrupt { path: path.to_path_buf(), why },
    )?
}

fn read_dataset_unguarded(path: &Path) -> Result<Dataset, DataError> {
    let m = fs::metadata(path).map_err(|e| io_err(path, e))?;
    if m.is_file() {
        read_single_file(path)
    } else {
        read_directory(path)
    }
}

// ----------------------------------------------------------------------------------------------
// Paths and errors

fn is_single_file(path: &Path) -> bool {
    path.extension().is_some_and(|e| e == "parquet")
}

fn io_err(path: &Path, e: std::io::Error) -> DataError {
    if e.kind() == std::io::ErrorKind::NotFound {
        DataError::NotFound { path: path.to_path_buf() }
    } else {
        DataError::Io { path: path.to_path_buf(), error: e }
    }
}

fn bad_path(path: &Path, why: &str) -> DataError {
    DataError::BadPath { path: path.to_path_buf(), why: why.to_string() }
}

fn meta_err(path: &Path, why: impl Into<String>) -> DataError {
    DataError::Metadata { path: path.to_path_buf(), why: why.into() }
}

fn schema_err(path: &Path, column: &str, why: impl Into<String>) -> DataError {
    DataError::Schema { path: path.to_path_buf(), column: column.to_string(), why: why.into() }
}

fn content_err(path: &Path, why: impl Into<String>) -> DataError {
    DataError::Content { path: path.to_path_buf(), why: why.into() }
}

/// A hidden name next to `path` for a temporary output: `.<name>.<tag>-<pid>-<n>`.
fn sibling(path: &Path, tag: &str) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let name = path.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "dataset".into());
    path.with_file_name(format!(".{name}.{tag}-{}-{n}", std::process::id()))
}

// ----------------------------------------------------------------------------------------------
// Minari metadata JSON

/// A space in Minari's `serialize_space` JSON (Python `json.dumps` style, `Infinity` for ±∞).
fn space_to_minari(space: &Space) -> String {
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
fn nested(values: &[f32], shape: &[usize]) -> String {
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
fn parse_python_json(s: &str) -> Result<Value, String> {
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

fn flatten_numbers(v: &Value, out: &mut Vec<f32>) -> Result<(), String> {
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
fn space_from_minari(s: &str) -> Result<Space, String> {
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
fn gymnasium_registration(id: &str) -> Option<(&'static str, Option<&'static str>, Option<f64>, Value)> {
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
fn env_spec_json(meta: &DatasetMeta) -> String {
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
fn minari_metadata(dataset: &Dataset) -> Map<String, Value> {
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
fn episode_metadata(id: usize, t: &Trajectory) -> Value {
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
struct ParsedMeta {
    meta: DatasetMeta,
    total_episodes: usize,
    total_steps: usize,
}

fn parse_minari_metadata(path: &Path, text: &str) -> Result<ParsedMeta, DataError> {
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
    if let Some(f) = obj.get("data_format") {
        if f.as_str() != Some("parquet") {
            return Err(meta_err(
                path,
                format!("data_format {f} is not supported (mimic reads Minari's \"parquet\" format)"),
            ));
        }
    }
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
fn seed_of(path: &Path, v: &Value) -> Result<Option<u64>, DataError> {
    match v.get("seed") {
        None | Some(Value::Null) => Ok(None),
        Some(s) => s
            .as_u64()
            .map(Some)
            .ok_or_else(|| meta_err(path, format!("episode seed {s} is not a non-negative integer"))),
    }
}

// ----------------------------------------------------------------------------------------------
// Arrow encoding

fn column_type(space: &Space) -> DataType {
    match space {
        Space::Discrete(_) => DataType::Int64,
        Space::Box(b) => {
            DataType::FixedSizeList(Arc::new(Field::new("element", DataType::Float32, false)), b.dim() as i32)
        }
    }
}

fn schema(meta: &DatasetMeta, with_episode_id: bool) -> SchemaRef {
    let mut fields = Vec::with_capacity(6);
    if with_episode_id {
        fields.push(Field::new("episode_id", DataType::Int64, false));
    }
    fields.push(Field::new("observations", column_type(&meta.observation_space), false));
    fields.push(Field::new("actions", column_type(&meta.action_space), false));
    fields.push(Field::new("rewards", DataType::Float64, false));
    fields.push(Field::new("terminations", DataType::Boolean, false));
    fields.push(Field::new("truncations", DataType::Boolean, false));
    Arc::new(Schema::new(fields))
}

fn fixed_list(dim: usize, data: Vec<f32>) -> ArrayRef {
    let field = Arc::new(Field::new("element", DataType::Float32, false));
    Arc::new(FixedSizeListArray::new(field, dim as i32, Arc::new(Float32Array::from(data)), None))
}

/// One record batch for episodes `first_id, first_id + 1, ...`, padded to `T + 1` rows each.
fn encode(
    meta: &DatasetMeta,
    episodes: &[Trajectory],
    first_id: usize,
    with_episode_id: bool,
) -> RecordBatch {
    let rows: usize = episodes.iter().map(|t| t.len() + 1).sum();
    let od = meta.observation_space.flat_dim();
    let mut ids = Vec::with_capacity(if with_episode_id { rows } else { 0 });
    let mut obs = Vec::with_capacity(rows * od);
    let mut acts = Actions::with_capacity(&meta.action_space, rows);
    let mut rewards = Vec::with_capacity(rows);
    let mut terms = Vec::with_capacity(rows);
    let mut truncs = Vec::with_capacity(rows);
    for (k, t) in episodes.iter().enumerate() {
        let n = t.len();
        if with_episode_id {
            ids.extend(std::iter::repeat_n((first_id + k) as i64, n + 1));
        }
        obs.extend_from_slice(t.observations());
        match (&mut acts, t.actions()) {
            (Actions::Discrete(dst), Actions::Discrete(src)) => {
                dst.extend_from_slice(src);
                dst.push(0); // padding row
            }
            (Actions::Continuous { dim, data: dst }, Actions::Continuous { data: src, .. }) => {
                dst.extend_from_slice(src);
                dst.extend(std::iter::repeat_n(0.0, *dim)); // padding row
            }
            _ => unreachable!("Dataset::new checked the action kind of every trajectory"),
        }
        rewards.extend_from_slice(t.rewards());
        rewards.push(0.0);
        terms.extend(std::iter::repeat_n(false, n));
        truncs.extend(std::iter::repeat_n(false, n));
        if n > 0 {
            terms[rewards.len() - 2] = t.terminated();
            truncs[rewards.len() - 2] = t.truncated();
        }
        terms.push(false);
        truncs.push(false);
    }
    let mut cols: Vec<ArrayRef> = Vec::with_capacity(6);
    if with_episode_id {
        cols.push(Arc::new(Int64Array::from(ids)));
    }
    cols.push(match &meta.observation_space {
        // Discrete observations are exact integers (checked by Dataset::new): store them as int64.
        Space::Discrete(_) => Arc::new(Int64Array::from(obs.iter().map(|&x| x as i64).collect::<Vec<_>>())),
        Space::Box(_) => fixed_list(od, obs),
    });
    cols.push(match acts {
        Actions::Discrete(v) => Arc::new(Int64Array::from(v)),
        Actions::Continuous { dim, data } => fixed_list(dim, data),
    });
    cols.push(Arc::new(Float64Array::from(rewards)));
    cols.push(Arc::new(BooleanArray::from(terms)));
    cols.push(Arc::new(BooleanArray::from(truncs)));
    RecordBatch::try_new(schema(meta, with_episode_id), cols).expect("columns built to match the schema")
}

fn write_parquet(path: &Path, batch: &RecordBatch, kv: Vec<KeyValue>) -> Result<(), DataError> {
    let file = fs::File::create(path).map_err(|e| io_err(path, e))?;
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_key_value_metadata(if kv.is_empty() { None } else { Some(kv) })
        .build();
    let pq = |e: parquet::errors::ParquetError| DataError::Corrupt {
        path: path.to_path_buf(),
        why: e.to_string(),
    };
    let mut w = ArrowWriter::try_new(file, batch.schema(), Some(props)).map_err(pq)?;
    w.write(batch).map_err(pq)?;
    let file = w.into_inner().map_err(pq)?;
    file.sync_all().map_err(|e| io_err(path, e))
}

fn write_json(path: &Path, v: &Value) -> Result<(), DataError> {
    fs::write(path, v.to_string()).map_err(|e| io_err(path, e))
}

fn write_single_file(path: &Path, dataset: &Dataset) -> Result<(), DataError> {
    let batch = encode(dataset.meta(), dataset.trajectories(), 0, true);
    let episodes: Vec<Value> =
        dataset.trajectories().iter().enumerate().map(|(i, t)| episode_metadata(i, t)).collect();
    let kv = vec![
        KeyValue::new(KEY_MINARI_METADATA.to_string(), Value::Object(minari_metadata(dataset)).to_string()),
        KeyValue::new(KEY_EPISODE_METADATA.to_string(), Value::Array(episodes).to_string()),
        KeyValue::new(KEY_MIMIC_VERSION.to_string(), MIMIC_VERSION.to_string()),
    ];
    write_parquet(path, &batch, kv)
}

fn write_directory(root: &Path, dataset: &Dataset) -> Result<(), DataError> {
    let data = root.join("data");
    fs::create_dir(&data).map_err(|e| io_err(&data, e))?;
    let mut bytes = 0u64;
    for (i, t) in dataset.trajectories().iter().enumerate() {
        let dir = data.join(i.to_string());
        fs::create_dir(&dir).map_err(|e| io_err(&dir, e))?;
        let file = dir.join("part-0.parquet");
        write_parquet(&file, &encode(dataset.meta(), std::slice::from_ref(t), i, false), Vec::new())?;
        let mfile = dir.join("metadata.json");
        write_json(&mfile, &episode_metadata(i, t))?;
        for f in [&file, &mfile] {
            bytes += fs::metadata(f).map_err(|e| io_err(f, e))?.len();
        }
    }
    let mut m = minari_metadata(dataset);
    // Minari's `dataset_size`: megabytes on disk, rounded to 0.1.
    m.insert("dataset_size".into(), json!((bytes as f64 / 1e5).round() / 10.0));
    write_json(&data.join("metadata.json"), &Value::Object(m))
}

// ----------------------------------------------------------------------------------------------
// Reading

/// Check Parquet's magic bytes at both ends, so that garbage and cut-off files get clear errors.
fn check_magic(path: &Path) -> Result<(), DataError> {
    let mut f = fs::File::open(path).map_err(|e| io_err(path, e))?;
    let len = f.metadata().map_err(|e| io_err(path, e))?.len();
    let mut head = [0u8; 4];
    let got = f.read(&mut head).map_err(|e| io_err(path, e))?;
    if got < 4 || &head != b"PAR1" {
        let shown = String::from_utf8_lossy(&head[..got]).into_owned();
        return Err(DataError::NotParquet {
            path: path.to_path_buf(),
            why: format!("{len} bytes, starting with {shown:?} instead of \"PAR1\""),
        });
    }
    let mut tail = [0u8; 4];
    if len < 12 {
        return Err(DataError::Truncated { path: path.to_path_buf(), why: format!("only {len} bytes") });
    }
    f.seek(SeekFrom::End(-4)).map_err(|e| io_err(path, e))?;
    f.read_exact(&mut tail).map_err(|e| io_err(path, e))?;
    if &tail != b"PAR1" {
        return Err(DataError::Truncated {
            path: path.to_path_buf(),
            why: format!("{len} bytes and no \"PAR1\" footer at the end"),
        });
    }
    Ok(())
}

/// The columns of one file, decoded.
struct Columns {
    episode_id: Vec<i64>,
    obs: Vec<f32>,
    actions: Actions,
    rewards: Vec<f64>,
    terminations: Vec<bool>,
    truncations: Vec<bool>,
}

/// Check that column `name` has the type `space` needs.
fn check_space_column(path: &Path, schema: &Schema, name: &str, space: &Space) -> Result<(), DataError> {
    let field = schema.field_with_name(name).map_err(|_| schema_err(path, name, "missing"))?;
    match (space, field.data_type()) {
        (Space::Discrete(_), DataType::Int64) => Ok(()),
        (Space::Box(b), DataType::FixedSizeList(child, size)) if child.data_type() == &DataType::Float32 => {
            if *size as usize == b.dim() {
                Ok(())
            } else {
                Err(DataError::SpaceMismatch {
                    path: path.to_path_buf(),
                    why: format!(
                        "column `{name}` holds {size} numbers per row, the space {space} has {}",
                        b.dim()
                    ),
                })
            }
        }
        (_, t) => Err(schema_err(
            path,
            name,
            format!("has type {t}, the space {space} needs {}", column_type(space)),
        )),
    }
}

fn read_columns(
    path: &Path,
    meta: &DatasetMeta,
    builder: ParquetRecordBatchReaderBuilder<fs::File>,
    with_episode_id: bool,
) -> Result<Columns, DataError> {
    let schema = builder.schema().clone();
    if with_episode_id {
        let f =
            schema.field_with_name("episode_id").map_err(|_| schema_err(path, "episode_id", "missing"))?;
        if !matches!(f.data_type(), DataType::Int64 | DataType::Int32) {
            return Err(schema_err(
                path,
                "episode_id",
                format!("has type {}, expected int64", f.data_type()),
            ));
        }
    }
    check_space_column(path, &schema, "observations", &meta.observation_space)?;
    check_space_column(path, &schema, "actions", &meta.action_space)?;
    for (name, ty) in [
        ("rewards", DataType::Float64),
        ("terminations", DataType::Boolean),
        ("truncations", DataType::Boolean),
    ] {
        let f = schema.field_with_name(name).map_err(|_| schema_err(path, name, "missing"))?;
        if f.data_type() != &ty {
            return Err(schema_err(path, name, format!("has type {}, expected {ty}", f.data_type())));
        }
    }
    let corrupt =
        |e: &dyn std::fmt::Display| DataError::Corrupt { path: path.to_path_buf(), why: e.to_string() };
    let reader = builder.build().map_err(|e| corrupt(&e))?;
    let mut c = Columns {
        episode_id: Vec::new(),
        obs: Vec::new(),
        actions: Actions::for_space(&meta.action_space),
        rewards: Vec::new(),
        terminations: Vec::new(),
        truncations: Vec::new(),
    };
    for batch in reader {
        let batch = batch.map_err(|e| corrupt(&e))?;
        let col = |name: &str| -> Result<&ArrayRef, DataError> {
            let a = batch.column_by_name(name).ok_or_else(|| schema_err(path, name, "missing"))?;
            let child_nulls = a.as_fixed_size_list_opt().map_or(0, |l| l.values().null_count());
            if a.null_count() > 0 || child_nulls > 0 {
                return Err(schema_err(
                    path,
                    name,
                    format!("has {} null values", a.null_count() + child_nulls),
                ));
            }
            Ok(a)
        };
        if with_episode_id {
            let a = col("episode_id")?;
            match a.as_primitive_opt::<Int64Type>() {
                Some(v) => c.episode_id.extend_from_slice(v.values()),
                None => c.episode_id.extend(
                    a.as_primitive::<arrow_array::types::Int32Type>().values().iter().map(|&x| x as i64),
                ),
            }
        }
        let a = col("observations")?;
        match &meta.observation_space {
            Space::Discrete(_) => {
                c.obs.extend(a.as_primitive::<Int64Type>().values().iter().map(|&x| x as f32))
            }
            Space::Box(_) => c
                .obs
                .extend_from_slice(a.as_fixed_size_list().values().as_primitive::<Float32Type>().values()),
        }
        let a = col("actions")?;
        match &mut c.actions {
            Actions::Discrete(v) => v.extend_from_slice(a.as_primitive::<Int64Type>().values()),
            Actions::Continuous { data, .. } => {
                data.extend_from_slice(a.as_fixed_size_list().values().as_primitive::<Float32Type>().values())
            }
        }
        c.rewards.extend_from_slice(col("rewards")?.as_primitive::<Float64Type>().values());
        c.terminations.extend(col("terminations")?.as_boolean().iter().map(|b| b == Some(true)));
        c.truncations.extend(col("truncations")?.as_boolean().iter().map(|b| b == Some(true)));
    }
    // Every column must have one entry (or one row of numbers) per row.
    let rows = c.rewards.len();
    let (od, ad) = (
        meta.observation_space.flat_dim(),
        match &c.actions {
            Actions::Discrete(_) => 1,
            Actions::Continuous { dim, .. } => *dim,
        },
    );
    let action_numbers = match &c.actions {
        Actions::Discrete(v) => v.len(),
        Actions::Continuous { data, .. } => data.len(),
    };
    if c.obs.len() != rows * od
        || action_numbers != rows * ad
        || c.terminations.len() != rows
        || c.truncations.len() != rows
        || (with_episode_id && c.episode_id.len() != rows)
    {
        return Err(DataError::Corrupt {
            path: path.to_path_buf(),
            why: format!("columns disagree on the number of rows ({rows} rewards)"),
        });
    }
    Ok(c)
}

/// The episode in rows `start..end` of `c` (the last row is the padding), with its seed.
fn episode_from_rows(
    path: &Path,
    id: usize,
    c: &Columns,
    start: usize,
    end: usize,
    seed: Option<u64>,
    meta: &DatasetMeta,
) -> Result<Trajectory, DataError> {
    if end <= start {
        return Err(content_err(
            path,
            format!("episode {id} has no rows (it needs at least the reset observation)"),
        ));
    }
    let steps = end - start - 1;
    let od = meta.observation_space.flat_dim();
    let observations = c.obs[start * od..end * od].to_vec();
    let actions = match &c.actions {
        Actions::Discrete(v) => Actions::Discrete(v[start..start + steps].to_vec()),
        Actions::Continuous { dim, data } => {
            Actions::Continuous { dim: *dim, data: data[start * dim..(start + steps) * dim].to_vec() }
        }
    };
    let rewards = c.rewards[start..start + steps].to_vec();
    let (term, trunc) = (&c.terminations[start..start + steps], &c.truncations[start..start + steps]);
    if let Some(t) = (0..steps.saturating_sub(1)).find(|&t| term[t] || trunc[t]) {
        return Err(content_err(path, format!("episode {id} ends at step {t} but has {steps} steps (the flags belong to the last step only)")));
    }
    let terminated = steps > 0 && term[steps - 1];
    let truncated = steps > 0 && trunc[steps - 1];
    Trajectory::new(od, observations, actions, rewards, terminated, truncated, seed)
        .map_err(|e| content_err(path, format!("episode {id}: {e}")))
}

fn open_parquet(path: &Path) -> Result<ParquetRecordBatchReaderBuilder<fs::File>, DataError> {
    check_magic(path)?;
    let file = fs::File::open(path).map_err(|e| io_err(path, e))?;
    ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| DataError::Corrupt { path: path.to_path_buf(), why: e.to_string() })
}

/// The dataset, checked against the spaces (mismatches name `path`) and the metadata's totals.
fn finish(
    path: &Path,
    parsed: ParsedMeta,
    trajectories: Vec<Trajectory>,
    meta_path: &Path,
) -> Result<Dataset, DataError> {
    let ds = Dataset::new(parsed.meta, trajectories).map_err(|e| match e {
        DataError::Invalid(why) => DataError::SpaceMismatch { path: path.to_path_buf(), why },
        other => other,
    })?;
    if ds.total_episodes() != parsed.total_episodes || ds.total_steps() != parsed.total_steps {
        return Err(meta_err(
            meta_path,
            format!(
                "says {} episodes and {} steps, the data has {} and {}",
                parsed.total_episodes,
                parsed.total_steps,
                ds.total_episodes(),
                ds.total_steps()
            ),
        ));
    }
    Ok(ds)
}

fn read_single_file(path: &Path) -> Result<Dataset, DataError> {
    let builder = open_parquet(path)?;
    let kv: Vec<(String, Option<String>)> = builder
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .map(|v| v.iter().map(|k| (k.key.clone(), k.value.clone())).collect())
        .unwrap_or_default();
    let get = |key: &str| kv.iter().find(|(k, _)| k == key).and_then(|(_, v)| v.clone());
    let text = get(KEY_MINARI_METADATA).ok_or_else(|| {
        meta_err(path, format!("no `{KEY_MINARI_METADATA}` key in the Parquet key-value metadata"))
    })?;
    let parsed = parse_minari_metadata(path, &text)?;
    let episodes_meta: Vec<Value> = match get(KEY_EPISODE_METADATA) {
        None => Vec::new(),
        Some(t) => match parse_python_json(&t) {
            Ok(Value::Array(a)) => a,
            _ => return Err(meta_err(path, format!("`{KEY_EPISODE_METADATA}` is not a JSON list"))),
        },
    };
    let meta = parsed.meta.clone();
    let c = read_columns(path, &meta, builder, true)?;
    let mut trajectories = Vec::new();
    let mut start = 0;
    while start < c.episode_id.len() {
        let id = c.episode_id[start];
        if id != trajectories.len() as i64 {
            return Err(content_err(
                path,
                format!("row {start}: episode_id {id}, expected {} (rows must be grouped by episode, ids 0, 1, 2, ... in order)", trajectories.len()),
            ));
        }
        let end = start + c.episode_id[start..].iter().take_while(|&&x| x == id).count();
        let seed = match episodes_meta.get(id as usize) {
            Some(v) => seed_of(path, v)?,
            None => None,
        };
        trajectories.push(episode_from_rows(path, id as usize, &c, start, end, seed, &meta)?);
        start = end;
    }
    finish(path, parsed, trajectories, path)
}

fn read_directory(path: &Path) -> Result<Dataset, DataError> {
    let data = if path.join("data").join("metadata.json").is_file() {
        path.join("data")
    } else if path.join("metadata.json").is_file() {
        path.to_path_buf()
    } else {
        return Err(meta_err(
            &path.join("data").join("metadata.json"),
            "missing: not a Minari dataset directory",
        ));
    };
    let meta_path = data.join("metadata.json");
    let text = fs::read_to_string(&meta_path).map_err(|e| io_err(&meta_path, e))?;
    let parsed = parse_minari_metadata(&meta_path, &text)?;
    let meta = parsed.meta.clone();

    // Episode folders are named by their id; they must be exactly 0..total_episodes.
    let mut ids = Vec::new();
    for entry in fs::read_dir(&data).map_err(|e| io_err(&data, e))? {
        let entry = entry.map_err(|e| io_err(&data, e))?;
        if entry.path().is_dir() {
            if let Ok(id) = entry.file_name().to_string_lossy().parse::<usize>() {
                ids.push(id);
            }
        }
    }
    ids.sort_unstable();
    if ids != (0..parsed.total_episodes).collect::<Vec<_>>() {
        return Err(content_err(
            &data,
            format!(
                "episode folders {ids:?} are not 0..{} as total_episodes in metadata.json says",
                parsed.total_episodes
            ),
        ));
    }

    let mut trajectories = Vec::with_capacity(ids.len());
    for id in ids {
        let dir = data.join(id.to_string());
        let mut files: Vec<PathBuf> = fs::read_dir(&dir)
            .map_err(|e| io_err(&dir, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "parquet"))
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(DataError::NotFound { path: dir.join("part-0.parquet") });
        }
        let mut c: Option<Columns> = None;
        for f in &files {
            // Guarded per file, so that a decoder panic names the episode's file.
            let part = crate::data::tensor_io::guard_load(
                || read_columns(f, &meta, open_parquet(f)?, false),
                |why| DataError::Corrupt { path: f.clone(), why },
            )??;
            c = Some(match c {
                None => part,
                Some(mut acc) => {
                    acc.obs.extend(part.obs);
                    match (&mut acc.actions, part.actions) {
                        (Actions::Discrete(a), Actions::Discrete(b)) => a.extend(b),
                        (Actions::Continuous { data: a, .. }, Actions::Continuous { data: b, .. }) => {
                            a.extend(b)
                        }
                        _ => unreachable!("both parts decoded for the same action space"),
                    }
                    acc.rewards.extend(part.rewards);
                    acc.terminations.extend(part.terminations);
                    acc.truncations.extend(part.truncations);
                    acc
                }
            });
        }
        let c = c.expect("at least one file");
        let mpath = dir.join("metadata.json");
        let seed = match fs::read_to_string(&mpath) {
            Ok(t) => seed_of(&mpath, &parse_python_json(&t).map_err(|e| meta_err(&mpath, e))?)?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => return Err(io_err(&mpath, e)),
        };
        trajectories.push(episode_from_rows(&files[0], id, &c, 0, c.rewards.len(), seed, &meta)?);
    }
    finish(&data, parsed, trajectories, &meta_path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minari_space_strings_round_trip() {
        let b = Space::Box(
            BoxSpace::new(
                vec![-4.8, f32::NEG_INFINITY, 0.0, -1.0],
                vec![4.8, f32::INFINITY, 1.0, 2.5],
                vec![2, 2],
            )
            .unwrap(),
        );
        let s = space_to_minari(&b);
        assert_eq!(
            s,
            r#"{"type": "Box", "dtype": "float32", "shape": [2, 2], "low": [[-4.800000190734863, -Infinity], [0.0, -1.0]], "high": [[4.800000190734863, Infinity], [1.0, 2.5]]}"#
        );
        assert_eq!(space_from_minari(&s).unwrap(), b);
        let d = Space::discrete(7);
        assert_eq!(space_from_minari(&space_to_minari(&d)).unwrap(), d);
    }

    #[test]
    fn reads_minari_cartpole_space() {
        // As Minari 0.5.4 serialize_space writes CartPole-v1's observation space.
        let s = r#"{"type": "Box", "dtype": "float32", "shape": [4], "low": [-4.800000190734863, -Infinity, -0.41887903213500977, -Infinity], "high": [4.800000190734863, Infinity, 0.41887903213500977, Infinity]}"#;
        let sp = space_from_minari(s).unwrap();
        let Space::Box(b) = sp else { panic!("not a box") };
        assert_eq!(b.low()[0], 4.8f32.copysign(-1.0));
        assert_eq!(b.high()[1], f32::INFINITY);
        assert!(space_from_minari(r#"{"type": "Discrete", "n": 3, "start": 1}"#).is_err());
        assert!(space_from_minari(r#"{"type": "Text", "max_length": 3}"#).is_err());
    }

    #[test]
    fn python_json_keeps_strings_with_infinity_words() {
        let v = parse_python_json(r#"{"a": "Infinity and NaN", "b": [-Infinity, NaN]}"#).unwrap();
        assert_eq!(v["a"], "Infinity and NaN");
        assert_eq!(v["b"][0], "-Infinity");
        assert_eq!(v["b"][1], "NaN");
    }
}
