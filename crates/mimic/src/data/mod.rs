//! Trajectories, datasets and their Parquet (Minari) storage.
