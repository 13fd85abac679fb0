//! Writing a dataset as Parquet in Minari's layout: the Arrow schema of the spaces, one row per
//! step, the single-file form and the directory form (`data/dataset.parquet` + metadata JSON).

use std::fs;
use std::path::Path;
use std::sync::Arc;

use arrow_schema::{DataType, Field, Schema};
use base64::Engine as _;
use parquet::basic::Compression;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::Type;
use serde_json::{json, Value};

use super::*;
use crate::data::dataset::{Dataset, DatasetMeta};
use crate::data::trajectory::{Actions, Trajectory};
use crate::data::DataError;
use crate::env::Space;

/// The Arrow type Minari's pyarrow schema gives a space's column.
pub(super) fn column_type(space: &Space) -> DataType {
    match space {
        Space::Discrete(_) => DataType::Int64,
        Space::Box(b) => {
            DataType::FixedSizeList(Arc::new(Field::new("element", DataType::Float32, false)), b.dim() as i32)
        }
    }
}

/// The Arrow schema of the columns (written into the file as pyarrow's `ARROW:schema` hint).
pub(super) fn schema(meta: &DatasetMeta, with_episode_id: bool) -> Schema {
    let mut fields = Vec::with_capacity(6);
    if with_episode_id {
        fields.push(Field::new("episode_id", DataType::Int64, false));
    }
    fields.push(Field::new("observations", column_type(&meta.observation_space), false));
    fields.push(Field::new("actions", column_type(&meta.action_space), false));
    fields.push(Field::new("rewards", DataType::Float64, false));
    fields.push(Field::new("terminations", DataType::Boolean, false));
    fields.push(Field::new("truncations", DataType::Boolean, false));
    Schema::new(fields)
}

/// The Parquet schema that Arrow's writer derives from [`schema`]: a non-null fixed-size list is
/// the three-level `LIST` group with a required `element`.
fn parquet_schema(meta: &DatasetMeta, with_episode_id: bool) -> Type {
    let column = |name: &str, space: &Space| match space {
        Space::Discrete(_) => format!("  required int64 {name};\n"),
        Space::Box(_) => format!(
            "  required group {name} (LIST) {{\n    repeated group list {{\n      required float element;\n    }}\n  }}\n"
        ),
    };
    let mut text = String::from("message arrow_schema {\n");
    if with_episode_id {
        text.push_str("  required int64 episode_id;\n");
    }
    text.push_str(&column("observations", &meta.observation_space));
    text.push_str(&column("actions", &meta.action_space));
    text.push_str("  required double rewards;\n  required boolean terminations;\n  required boolean truncations;\n}\n");
    parquet::schema::parser::parse_message_type(&text).expect("a schema mimic writes parses")
}

/// pyarrow's `ARROW:schema` value: the IPC-encoded schema message, length-prefixed as Arrow's
/// legacy stream format frames it, in base64 (what parquet's `ArrowWriter` stores, so that pyarrow
/// reads `fixed_size_list<float32>[d]` back rather than a variable-length list).
fn arrow_schema_hint(schema: &Schema) -> String {
    use arrow_ipc::writer::{DictionaryTracker, IpcDataGenerator, IpcWriteOptions};
    let message = IpcDataGenerator::default()
        .schema_to_bytes_with_dictionary_tracker(
            schema,
            &mut DictionaryTracker::new(true),
            &IpcWriteOptions::default(),
        )
        .ipc_message;
    let mut framed = Vec::with_capacity(message.len() + 8);
    framed.extend_from_slice(&[0xff; 4]);
    framed.extend_from_slice(&(message.len() as u32).to_le_bytes());
    framed.extend_from_slice(&message);
    base64::engine::general_purpose::STANDARD.encode(framed)
}

/// One column's values, in the order of [`parquet_schema`].
enum Col<'a> {
    I64(&'a [i64]),
    F64(&'a [f64]),
    Bool(&'a [bool]),
    /// A required fixed-size list of `dim` floats per row, row-major.
    List(usize, &'a [f32]),
}

/// Write the row group's next column.
fn write_column<W: std::io::Write + Send>(
    rg: &mut parquet::file::writer::SerializedRowGroupWriter<'_, W>,
    col: Col<'_>,
) -> parquet::errors::Result<()> {
    use parquet::column::writer::ColumnWriter as C;
    let mut c = rg.next_column()?.expect("one writer per column of the schema");
    match (c.untyped(), col) {
        (C::Int64ColumnWriter(w), Col::I64(v)) => w.write_batch(v, None, None)?,
        (C::DoubleColumnWriter(w), Col::F64(v)) => w.write_batch(v, None, None)?,
        (C::BoolColumnWriter(w), Col::Bool(v)) => w.write_batch(v, None, None)?,
        (C::FloatColumnWriter(w), Col::List(dim, v)) => {
            // Every value defined (level 1); repetition level 0 opens a row, 1 continues it.
            let def = vec![1i16; v.len()];
            let rep: Vec<i16> = (0..v.len()).map(|k| i16::from(k % dim != 0)).collect();
            w.write_batch(v, Some(&def), Some(&rep))?
        }
        _ => unreachable!("columns are written in the schema's order and types"),
    };
    c.close()
}

/// The columns of episodes `first_id, first_id + 1, ...`, padded to `T + 1` rows each.
pub(super) struct Encoded {
    ids: Vec<i64>,
    /// Box observations' numbers, row-major (Discrete: the ids in `obs_ids`).
    obs: Vec<f32>,
    obs_ids: Vec<i64>,
    actions: Actions,
    rewards: Vec<f64>,
    terms: Vec<bool>,
    truncs: Vec<bool>,
    with_episode_id: bool,
}

pub(super) fn encode(
    meta: &DatasetMeta,
    episodes: &[Trajectory],
    first_id: usize,
    with_episode_id: bool,
) -> Encoded {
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
    // Discrete observations are exact integers (checked by Dataset::new): stored as int64.
    let obs_ids = match &meta.observation_space {
        Space::Discrete(_) => std::mem::take(&mut obs).into_iter().map(|x| x as i64).collect(),
        Space::Box(_) => Vec::new(),
    };
    Encoded { ids, obs, obs_ids, actions: acts, rewards, terms, truncs, with_episode_id }
}

/// Write `cols` as one Parquet file (one row group), with `kv` and the Arrow schema hint in its
/// key-value metadata, and sync it.
pub(super) fn write_parquet(
    path: &Path,
    meta: &DatasetMeta,
    cols: &Encoded,
    mut kv: Vec<KeyValue>,
) -> Result<(), DataError> {
    let pq = |e: parquet::errors::ParquetError| DataError::Corrupt { path: path.to_path_buf(), why: e.to_string() };
    kv.insert(0, KeyValue::new("ARROW:schema".to_string(), arrow_schema_hint(&schema(meta, cols.with_episode_id))));
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_key_value_metadata(Some(kv))
        .build();
    let file = fs::File::create(path).map_err(|e| io_err(path, e))?;
    let mut w = SerializedFileWriter::new(file, Arc::new(parquet_schema(meta, cols.with_episode_id)), Arc::new(props))
        .map_err(pq)?;
    let mut rg = w.next_row_group().map_err(pq)?;
    if cols.with_episode_id {
        write_column(&mut rg, Col::I64(&cols.ids)).map_err(pq)?;
    }
    write_column(
        &mut rg,
        match &meta.observation_space {
            Space::Discrete(_) => Col::I64(&cols.obs_ids),
            Space::Box(b) => Col::List(b.dim(), &cols.obs),
        },
    )
    .map_err(pq)?;
    write_column(
        &mut rg,
        match &cols.actions {
            Actions::Discrete(v) => Col::I64(v),
            Actions::Continuous { dim, data } => Col::List(*dim, data),
        },
    )
    .map_err(pq)?;
    write_column(&mut rg, Col::F64(&cols.rewards)).map_err(pq)?;
    write_column(&mut rg, Col::Bool(&cols.terms)).map_err(pq)?;
    write_column(&mut rg, Col::Bool(&cols.truncs)).map_err(pq)?;
    rg.close().map_err(pq)?;
    let file = w.into_inner().map_err(pq)?;
    file.sync_all().map_err(|e| io_err(path, e))
}

pub(super) fn write_json(path: &Path, v: &Value) -> Result<(), DataError> {
    fs::write(path, v.to_string()).map_err(|e| io_err(path, e))
}

pub(super) fn write_single_file(path: &Path, dataset: &Dataset) -> Result<(), DataError> {
    let cols = encode(dataset.meta(), dataset.trajectories(), 0, true);
    let episodes: Vec<Value> =
        dataset.trajectories().iter().enumerate().map(|(i, t)| episode_metadata(i, t)).collect();
    let kv = vec![
        KeyValue::new(KEY_MINARI_METADATA.to_string(), Value::Object(minari_metadata(dataset)).to_string()),
        KeyValue::new(KEY_EPISODE_METADATA.to_string(), Value::Array(episodes).to_string()),
        KeyValue::new(KEY_MIMIC_VERSION.to_string(), MIMIC_VERSION.to_string()),
    ];
    write_parquet(path, dataset.meta(), &cols, kv)
}

pub(super) fn write_directory(root: &Path, dataset: &Dataset) -> Result<(), DataError> {
    let data = root.join("data");
    fs::create_dir(&data).map_err(|e| io_err(&data, e))?;
    let mut bytes = 0u64;
    for (i, t) in dataset.trajectories().iter().enumerate() {
        let dir = data.join(i.to_string());
        fs::create_dir(&dir).map_err(|e| io_err(&dir, e))?;
        let file = dir.join("part-0.parquet");
        write_parquet(&file, dataset.meta(), &encode(dataset.meta(), std::slice::from_ref(t), i, false), Vec::new())?;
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
