//! Reading a Minari Parquet dataset: the magic bytes, the columns checked against the spaces the
//! metadata declares, episodes rebuilt from rows, both the single-file and the directory form.

use std::fs;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, Int64Type};
use arrow_array::{Array, ArrayRef, RecordBatch};
use arrow_schema::{DataType, Schema};
use parquet::basic::Type as PhysicalType;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::schema::types::SchemaDescriptor;
use serde_json::Value;

use super::*;
use crate::data::dataset::{Dataset, DatasetMeta};
use crate::data::trajectory::{Actions, Trajectory};
use crate::data::DataError;
use crate::env::Space;

/// Check Parquet's magic bytes at both ends, so that garbage and cut-off files get clear errors.
pub(super) fn check_magic(path: &Path) -> Result<(), DataError> {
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
pub(super) struct Columns {
    pub(super) episode_id: Vec<i64>,
    pub(super) obs: Vec<f32>,
    pub(super) actions: Actions,
    pub(super) rewards: Vec<f64>,
    pub(super) terminations: Vec<bool>,
    pub(super) truncations: Vec<bool>,
}

/// Check that column `name` has the type `space` needs.
pub(super) fn check_space_column(
    path: &Path,
    schema: &Schema,
    name: &str,
    space: &Space,
) -> Result<(), DataError> {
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

/// The columns of Arrow record batches (Minari's "arrow" format: Arrow IPC files).
pub(super) fn read_columns<E: std::fmt::Display>(
    path: &Path,
    meta: &DatasetMeta,
    schema: &Schema,
    batches: impl Iterator<Item = Result<RecordBatch, E>>,
    with_episode_id: bool,
) -> Result<Columns, DataError> {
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
    let mut c = Columns {
        episode_id: Vec::new(),
        obs: Vec::new(),
        actions: Actions::for_space(&meta.action_space),
        rewards: Vec::new(),
        terminations: Vec::new(),
        truncations: Vec::new(),
    };
    for batch in batches {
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
    check_rows(path, meta, c, with_episode_id)
}

/// Every column must have one entry (or one row of numbers) per row.
fn check_rows(path: &Path, meta: &DatasetMeta, c: Columns, with_episode_id: bool) -> Result<Columns, DataError> {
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
pub(super) fn episode_from_rows(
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

/// One episode file of a dataset folder, in the folder's format: Parquet, or Arrow IPC (Minari's
/// `data_format: "arrow"`, pyarrow's `write_dataset(format="arrow")`: the IPC file format).
fn read_episode_file(path: &Path, meta: &DatasetMeta, format: StepFormat) -> Result<Columns, DataError> {
    let corrupt =
        |e: &dyn std::fmt::Display| DataError::Corrupt { path: path.to_path_buf(), why: e.to_string() };
    match format {
        StepFormat::Parquet => read_parquet_columns(path, meta, &open_parquet(path)?, false),
        StepFormat::Arrow => {
            let mut head = [0u8; 6];
            let mut f = fs::File::open(path).map_err(|e| io_err(path, e))?;
            let got = f.read(&mut head).map_err(|e| io_err(path, e))?;
            if got < 6 || &head != b"ARROW1" {
                return Err(corrupt(&format!(
                    "not an Arrow IPC file (starts with {:?}, expected \"ARROW1\")",
                    String::from_utf8_lossy(&head[..got])
                )));
            }
            f.seek(SeekFrom::Start(0)).map_err(|e| io_err(path, e))?;
            let reader = arrow_ipc::reader::FileReader::try_new(f, None).map_err(|e| corrupt(&e))?;
            let schema = reader.schema();
            read_columns(path, meta, &schema, reader, false)
        }
    }
}

pub(super) fn open_parquet(path: &Path) -> Result<SerializedFileReader<fs::File>, DataError> {
    check_magic(path)?;
    let file = fs::File::open(path).map_err(|e| io_err(path, e))?;
    SerializedFileReader::new(file).map_err(|e| DataError::Corrupt { path: path.to_path_buf(), why: e.to_string() })
}

/// Where and how a top-level column is stored: its one leaf column, the leaf's physical type, and
/// whether it is a list (repetition level 1).
struct Leaf {
    index: usize,
    physical: PhysicalType,
    list: bool,
    max_def: i16,
}

impl Leaf {
    /// As a user reads the type: `int64`, `double`, `list<float>`.
    fn describe(&self) -> String {
        let t = self.physical.to_string().to_lowercase();
        if self.list {
            format!("list<{t}>")
        } else {
            t
        }
    }
}

/// The Arrow-style name of what `space` needs, for errors.
fn needs(space: &Space) -> String {
    match space {
        Space::Discrete(_) => "int64".into(),
        Space::Box(b) => format!("fixed_size_list<float32>[{}]", b.dim()),
    }
}

fn leaf(path: &Path, schema: &SchemaDescriptor, name: &str) -> Result<Leaf, DataError> {
    let leaves: Vec<usize> =
        (0..schema.num_columns()).filter(|&i| schema.column(i).path().parts()[0] == name).collect();
    match leaves[..] {
        [] => Err(schema_err(path, name, "missing")),
        [i] => {
            let c = schema.column(i);
            if c.max_rep_level() > 1 {
                return Err(schema_err(path, name, "is a list of lists"));
            }
            Ok(Leaf { index: i, physical: c.physical_type(), list: c.max_rep_level() == 1, max_def: c.max_def_level() })
        }
        _ => Err(schema_err(path, name, format!("is a group of {} columns", leaves.len()))),
    }
}

/// The leaf of column `name`, checked to hold what `space` needs.
fn space_leaf(path: &Path, schema: &SchemaDescriptor, name: &str, space: &Space) -> Result<Leaf, DataError> {
    let l = leaf(path, schema, name)?;
    let fits = match space {
        Space::Discrete(_) => l.physical == PhysicalType::INT64 && !l.list,
        Space::Box(_) => l.physical == PhysicalType::FLOAT && l.list,
    };
    if fits {
        Ok(l)
    } else {
        Err(schema_err(path, name, format!("has type {}, the space {space} needs {}", l.describe(), needs(space))))
    }
}

/// Every value of one leaf column over the file's row groups, with its repetition levels (empty
/// unless a list). A null (a definition level below the leaf's maximum) is an error naming the
/// column.
fn read_leaf<T: parquet::data_type::DataType>(
    path: &Path,
    file: &SerializedFileReader<fs::File>,
    name: &str,
    l: &Leaf,
) -> Result<(Vec<T::T>, Vec<i16>), DataError> {
    let corrupt = |e: parquet::errors::ParquetError| DataError::Corrupt { path: path.to_path_buf(), why: e.to_string() };
    let (mut values, mut def, mut rep) = (Vec::new(), Vec::new(), Vec::new());
    let mut levels = 0usize;
    for g in 0..file.num_row_groups() {
        let group = file.get_row_group(g).map_err(corrupt)?;
        let rows = group.metadata().num_rows().max(0) as usize;
        // The leaf's physical type was checked against T by the caller.
        let mut r = parquet::column::reader::get_typed_column_reader::<T>(
            group.get_column_reader(l.index).map_err(corrupt)?,
        );
        let mut done = 0usize;
        while done < rows {
            def.clear();
            let (records, _, n) = r
                .read_records(rows - done, Some(&mut def), Some(&mut rep), &mut values)
                .map_err(corrupt)?;
            if records == 0 {
                return Err(DataError::Corrupt {
                    path: path.to_path_buf(),
                    why: format!("column `{name}` ends after {done} of row group {g}'s {rows} rows"),
                });
            }
            let nulls = if l.max_def > 0 { def.iter().filter(|&&d| d < l.max_def).count() } else { 0 };
            if nulls > 0 {
                return Err(schema_err(path, name, format!("has {nulls} null values")));
            }
            levels += n;
            done += records;
        }
    }
    if !l.list {
        rep.clear();
    }
    debug_assert!(!l.list || rep.len() == levels);
    Ok((values, rep))
}

/// The numbers of a list column whose every row holds `dim` of them (a fixed-size list).
fn read_fixed_list(
    path: &Path,
    file: &SerializedFileReader<fs::File>,
    name: &str,
    l: &Leaf,
    dim: usize,
    space: &Space,
) -> Result<Vec<f32>, DataError> {
    let (values, rep) = read_leaf::<parquet::data_type::FloatType>(path, file, name, l)?;
    let rows = rep.iter().filter(|&&r| r == 0).count();
    if values.len() == rows * dim && rep.iter().enumerate().all(|(k, &r)| (r == 0) == (k % dim == 0)) {
        return Ok(values);
    }
    let first = rep.iter().skip(1).position(|&r| r == 0).map_or(rep.len(), |k| k + 1);
    Err(DataError::SpaceMismatch {
        path: path.to_path_buf(),
        why: format!("column `{name}` holds {first} numbers in its first row, the space {space} has {dim}"),
    })
}

/// The columns of one Parquet file, read with Parquet's column readers (no Arrow arrays).
pub(super) fn read_parquet_columns(
    path: &Path,
    meta: &DatasetMeta,
    file: &SerializedFileReader<fs::File>,
    with_episode_id: bool,
) -> Result<Columns, DataError> {
    use parquet::data_type::{BoolType, DoubleType, Int32Type as I32, Int64Type as I64};
    let schema = file.metadata().file_metadata().schema_descr_ptr();
    let id_leaf = if with_episode_id {
        let l = leaf(path, &schema, "episode_id")?;
        if l.list || !matches!(l.physical, PhysicalType::INT64 | PhysicalType::INT32) {
            return Err(schema_err(path, "episode_id", format!("has type {}, expected int64", l.describe())));
        }
        Some(l)
    } else {
        None
    };
    let obs_leaf = space_leaf(path, &schema, "observations", &meta.observation_space)?;
    let act_leaf = space_leaf(path, &schema, "actions", &meta.action_space)?;
    let scalar = |name: &str, want: PhysicalType, shown: &str| -> Result<Leaf, DataError> {
        let l = leaf(path, &schema, name)?;
        if l.list || l.physical != want {
            return Err(schema_err(path, name, format!("has type {}, expected {shown}", l.describe())));
        }
        Ok(l)
    };
    let rew_leaf = scalar("rewards", PhysicalType::DOUBLE, "double")?;
    let term_leaf = scalar("terminations", PhysicalType::BOOLEAN, "boolean")?;
    let trunc_leaf = scalar("truncations", PhysicalType::BOOLEAN, "boolean")?;

    let episode_id = match &id_leaf {
        None => Vec::new(),
        Some(l) if l.physical == PhysicalType::INT32 => {
            read_leaf::<I32>(path, file, "episode_id", l)?.0.into_iter().map(i64::from).collect()
        }
        Some(l) => read_leaf::<I64>(path, file, "episode_id", l)?.0,
    };
    let obs = match &meta.observation_space {
        Space::Discrete(_) => {
            read_leaf::<I64>(path, file, "observations", &obs_leaf)?.0.into_iter().map(|x| x as f32).collect()
        }
        s @ Space::Box(b) => read_fixed_list(path, file, "observations", &obs_leaf, b.dim(), s)?,
    };
    let actions = match &meta.action_space {
        Space::Discrete(_) => Actions::Discrete(read_leaf::<I64>(path, file, "actions", &act_leaf)?.0),
        s @ Space::Box(b) => {
            Actions::Continuous { dim: b.dim(), data: read_fixed_list(path, file, "actions", &act_leaf, b.dim(), s)? }
        }
    };
    let c = Columns {
        episode_id,
        obs,
        actions,
        rewards: read_leaf::<DoubleType>(path, file, "rewards", &rew_leaf)?.0,
        terminations: read_leaf::<BoolType>(path, file, "terminations", &term_leaf)?.0,
        truncations: read_leaf::<BoolType>(path, file, "truncations", &trunc_leaf)?.0,
    };
    check_rows(path, meta, c, with_episode_id)
}

/// The dataset, checked against the spaces (mismatches name `path`) and the metadata's totals.
pub(super) fn finish(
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

pub(super) fn read_single_file(path: &Path) -> Result<Dataset, DataError> {
    let reader = open_parquet(path)?;
    let kv: Vec<(String, Option<String>)> = reader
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
    let c = read_parquet_columns(path, &meta, &reader, true)?;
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

pub(super) fn read_directory(path: &Path) -> Result<Dataset, DataError> {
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
            .filter(|p| p.extension().is_some_and(|x| x == parsed.format.extension()))
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(DataError::NotFound {
                path: dir.join(format!("part-0.{}", parsed.format.extension())),
            });
        }
        let mut c: Option<Columns> = None;
        for f in &files {
            // Guarded per file, so that a decoder panic names the episode's file.
            let part = crate::data::tensor_io::guard_load(
                || read_episode_file(f, &meta, parsed.format),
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
