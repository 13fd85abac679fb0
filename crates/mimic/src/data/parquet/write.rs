//! Writing a dataset as Parquet in Minari's layout: the Arrow schema of the spaces, one row per
//! step, the single-file form and the directory form (`data/dataset.parquet` + metadata JSON).

use std::fs;
use std::path::Path;
use std::sync::Arc;

use arrow_array::{
    ArrayRef, BooleanArray, FixedSizeListArray, Float32Array, Float64Array, Int64Array, RecordBatch,
};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use serde_json::{json, Value};

use super::*;
use crate::data::dataset::{Dataset, DatasetMeta};
use crate::data::trajectory::{Actions, Trajectory};
use crate::data::DataError;
use crate::env::Space;

pub(super) fn column_type(space: &Space) -> DataType {
    match space {
        Space::Discrete(_) => DataType::Int64,
        Space::Box(b) => {
            DataType::FixedSizeList(Arc::new(Field::new("element", DataType::Float32, false)), b.dim() as i32)
        }
    }
}

pub(super) fn schema(meta: &DatasetMeta, with_episode_id: bool) -> SchemaRef {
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

pub(super) fn fixed_list(dim: usize, data: Vec<f32>) -> ArrayRef {
    let field = Arc::new(Field::new("element", DataType::Float32, false));
    Arc::new(FixedSizeListArray::new(field, dim as i32, Arc::new(Float32Array::from(data)), None))
}

/// One record batch for episodes `first_id, first_id + 1, ...`, padded to `T + 1` rows each.
pub(super) fn encode(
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

pub(super) fn write_parquet(path: &Path, batch: &RecordBatch, kv: Vec<KeyValue>) -> Result<(), DataError> {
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

pub(super) fn write_json(path: &Path, v: &Value) -> Result<(), DataError> {
    fs::write(path, v.to_string()).map_err(|e| io_err(path, e))
}

pub(super) fn write_single_file(path: &Path, dataset: &Dataset) -> Result<(), DataError> {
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

pub(super) fn write_directory(root: &Path, dataset: &Dataset) -> Result<(), DataError> {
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
