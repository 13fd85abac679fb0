//! Trajectories, datasets and their Parquet (Minari) storage, the replay buffer and the
//! safetensors files under everything that saves tensors. Floor 2: imports only `env` and `rng`.
//!
//! - [`Trajectory`]: one episode, `T + 1` observations, `T` actions and rewards, and the two end
//!   flags kept apart (`terminated` stops bootstrapping, `truncated` does not);
//!   [`TrajectoryBuilder`] records one step by step.
//! - [`Dataset`]: trajectories with their metadata ([`DatasetMeta`]: ids, spaces, algorithm),
//!   validated against the spaces, with per-episode statistics and flat [`Transitions`] for learners.
//! - [`collect_episodes`]: record episodes of an env into a dataset one by one; a failure keeps
//!   the episodes finished before it and names the episode and step.
//! - [`write_dataset`] / [`read_dataset`]: Parquet in Minari's Arrow layout, as one `.parquet` file
//!   or as a Minari dataset directory (see [`parquet`] for the schema and padding).

pub mod collect;
pub mod dataset;
pub mod parquet;
pub mod replay;
pub mod tensor_io;
pub mod trajectory;

pub use collect::{collect_episodes, CollectError, Collection};
pub use dataset::{Dataset, DatasetMeta, TrajectoryStats, Transition, Transitions};
pub use parquet::{read_dataset, write_dataset};
pub use trajectory::{ActionRef, Actions, Trajectory, TrajectoryBuilder, TrajectoryError};

use std::path::PathBuf;

/// Errors of datasets and their files. Every file error names the file.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The file or directory does not exist.
    #[error("{path}: no such file or directory")]
    NotFound {
        /// the path looked for
        path: PathBuf,
    },
    /// An operating-system error while reading or writing. The OS error is part of the message
    /// (not a `source`), so that error chains print it once and flattened messages keep it.
    #[error("{path}: {error}")]
    Io {
        /// the file
        path: PathBuf,
        /// the error
        error: std::io::Error,
    },
    /// The file does not start with Parquet's magic bytes `PAR1`.
    #[error("{path}: not a Parquet file ({why})")]
    NotParquet {
        /// the file
        path: PathBuf,
        /// what was found instead
        why: String,
    },
    /// The file starts as Parquet but its footer is missing or cut short.
    #[error("{path}: truncated Parquet file ({why})")]
    Truncated {
        /// the file
        path: PathBuf,
        /// what is missing
        why: String,
    },
    /// The Parquet or Arrow library could not decode the file.
    #[error("{path}: corrupt Parquet file: {why}")]
    Corrupt {
        /// the file
        path: PathBuf,
        /// the library's message
        why: String,
    },
    /// A column is missing or has the wrong type.
    #[error("{path}: column `{column}`: {why}")]
    Schema {
        /// the file
        path: PathBuf,
        /// the column
        column: String,
        /// what is wrong
        why: String,
    },
    /// The dataset metadata is missing or malformed.
    #[error("{path}: metadata: {why}")]
    Metadata {
        /// the file holding (or missing) the metadata
        path: PathBuf,
        /// what is wrong
        why: String,
    },
    /// The stored data does not match the spaces in the metadata.
    #[error("{path}: data does not match the spaces: {why}")]
    SpaceMismatch {
        /// the file
        path: PathBuf,
        /// what disagrees
        why: String,
    },
    /// The rows of a file do not make valid episodes.
    #[error("{path}: {why}")]
    Content {
        /// the file
        path: PathBuf,
        /// what is wrong
        why: String,
    },
    /// The output exists and `overwrite` was false.
    #[error("{path} already exists (pass overwrite = true to replace it)")]
    Exists {
        /// the existing output
        path: PathBuf,
    },
    /// A path that cannot be used as asked.
    #[error("{path}: {why}")]
    BadPath {
        /// the path
        path: PathBuf,
        /// why
        why: String,
    },
    /// A dataset that breaks an invariant (spaces, ids), independent of any file.
    #[error("invalid dataset: {0}")]
    Invalid(String),
}
