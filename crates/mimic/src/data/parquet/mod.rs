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

mod metadata;
mod read;
mod write;

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::data::dataset::Dataset;
use crate::data::DataError;
use metadata::*;
use read::*;
use write::*;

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

// ----------------------------------------------------------------------------------------------
// Arrow encoding

// ----------------------------------------------------------------------------------------------
// Reading

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{BoxSpace, Space};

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
