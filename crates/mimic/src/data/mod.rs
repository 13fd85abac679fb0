//! Trajectories, datasets and their Parquet (Minari) storage.

pub mod replay;
