//! Tensor files: the safetensors reader and writer under every file mimic writes with tensors
//! in it (network files, policies, value tables, DQN checkpoints and their replay buffers).
//!
//! It sits below `data` and `approx` (both import it; it imports neither). [`safetensors_bytes`]
//! sorts the JSON header's keys (the safetensors crate writes its metadata map in hash order,
//! which changes from one process to the next), so the same run gives the same bytes.
//! [`guard_load`] turns a panic inside a decoder into an error naming the file. [`TensorWriter`]
//! and [`TensorReader`] collect and read named `f32`/`u32`/`u8` tensors plus string metadata, with
//! errors naming the tensor, its dtype and shape.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

/// Errors from tensor files.
#[derive(Debug, thiserror::Error)]
pub enum TensorIoError {
    /// A file that cannot be read or does not hold what was asked for.
    #[error("{0}")]
    File(String),
    /// I/O. The OS error is the `source` (error chains print it once, after this message).
    #[error("cannot access {path}")]
    Io {
        /// the file
        path: String,
        /// the error
        #[source]
        source: std::io::Error,
    },
}

/// Safetensors bytes of `tensors` (name, view) and `metadata`, with the JSON header's keys sorted
/// (tensors and `__metadata__` entries alike), so that equal inputs give equal bytes in every
/// process. The layout is what [`safetensors::serialize`] writes (data 8-byte aligned, header
/// padded with spaces); only the order of the header's keys is fixed.
///
/// ```
/// use mimic::data::tensor_io::safetensors_bytes;
/// use safetensors::tensor::{Dtype, TensorView};
/// let data = [0u8; 8];
/// let meta: std::collections::BTreeMap<String, String> =
///     (0..20).map(|i| (format!("key{i}"), i.to_string())).collect();
/// let a = safetensors_bytes(vec![("x".to_string(), TensorView::new(Dtype::F32, vec![2], &data).unwrap())], &meta).unwrap();
/// let b = safetensors_bytes(vec![("x".to_string(), TensorView::new(Dtype::F32, vec![2], &data).unwrap())], &meta).unwrap();
/// assert_eq!(a, b);
/// let text = String::from_utf8_lossy(&a[8..]);
/// assert!(text.find("\"key0\"").unwrap() < text.find("\"key1\"").unwrap());
/// ```
pub fn safetensors_bytes(
    tensors: Vec<(String, TensorView<'_>)>,
    metadata: &BTreeMap<String, String>,
) -> Result<Vec<u8>, String> {
    let meta: HashMap<String, String> = metadata.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    let raw = safetensors::serialize(tensors, if meta.is_empty() { None } else { Some(meta) })
        .map_err(|e| format!("writing safetensors: {e}"))?;
    sorted_header(&raw).ok_or_else(|| "writing safetensors: the serializer's header is not JSON".to_string())
}

/// The same safetensors bytes with the header's JSON keys sorted (`None` if `raw` is malformed).
fn sorted_header(raw: &[u8]) -> Option<Vec<u8>> {
    let n = usize::try_from(u64::from_le_bytes(raw.get(..8)?.try_into().ok()?)).ok()?;
    let body = raw.get(8..8usize.checked_add(n)?)?;
    // serde_json's `Value` keeps objects in a BTreeMap (no `preserve_order`): keys come out sorted
    // at every depth.
    let header: serde_json::Value = serde_json::from_slice(body).ok()?;
    let mut h = serde_json::to_vec(&header).ok()?;
    // The data must start 8-byte aligned; safetensors pads the header with spaces.
    while h.len() % 8 != 0 {
        h.push(b' ');
    }
    let mut out = Vec::with_capacity(8 + h.len() + raw.len() - 8 - n);
    out.extend_from_slice(&(h.len() as u64).to_le_bytes());
    out.extend_from_slice(&h);
    out.extend_from_slice(&raw[8 + n..]);
    Some(out)
}

thread_local! {
    /// Set while [`guard_load`] runs a loader on this thread: its panics are turned into errors,
    /// so the panic hook stays quiet for them.
    static IN_GUARDED_LOAD: std::cell::Cell<u32> = const { std::cell::Cell::new(0) };
}

/// Run a file decoder, turning a panic inside it (a dependency's decoder indexing out of bounds on
/// corrupted bytes) into `Err(err(reason))`; the caller's error names the file.
///
/// Loaders validate what they can first; this is the boundary for what cannot be validated from
/// outside (e.g. the parquet crate's RLE decoder). The first call installs a panic hook once per
/// process that stays silent for panics raised inside `guard_load` *on the same thread* and hands
/// every other panic to the hook that was installed before it (the default one prints as usual),
/// so other threads' real panics are reported unchanged. A program that installs its own hook
/// later replaces this one; a guarded panic then prints its message once but is still returned as
/// an error. Needs `panic = "unwind"` (the default); with `panic = "abort"` nothing can be caught.
///
/// ```
/// use mimic::data::tensor_io::guard_load;
/// let r: Result<u8, String> = guard_load(|| -> u8 { panic!("decoder bug") }, |why| format!("x.bin: {why}"));
/// let e = r.unwrap_err();
/// assert!(e.starts_with("x.bin: corrupt data") && e.contains("decoder bug"), "{e}");
/// assert_eq!(guard_load(|| 3, |why| why), Ok(3));
/// ```
pub fn guard_load<T, E>(load: impl FnOnce() -> T, err: impl FnOnce(String) -> E) -> Result<T, E> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if IN_GUARDED_LOAD.with(|g| g.get()) == 0 {
                previous(info);
            }
        }));
    });
    IN_GUARDED_LOAD.with(|g| g.set(g.get() + 1));
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(load));
    IN_GUARDED_LOAD.with(|g| g.set(g.get() - 1));
    r.map_err(|payload| {
        let why = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".into());
        err(format!("corrupt data (the decoder failed: {why})"))
    })
}

/// Write bytes to `path` through a temporary file in the same folder, so that a crash never leaves
/// a half-written file in place of a good one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), TensorIoError> {
    let io = |source| TensorIoError::Io { path: path.display().to_string(), source };
    let tmp = path.with_extension("tmp-write");
    std::fs::write(&tmp, bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// Collects named tensors and metadata, then serializes them as safetensors.
#[derive(Default)]
pub struct TensorWriter {
    entries: Vec<(String, Dtype, Vec<usize>, Vec<u8>)>,
    meta: BTreeMap<String, String>,
}

impl TensorWriter {
    /// Set a metadata entry (a string under `key` in the header's `__metadata__`).
    pub fn meta(&mut self, key: &str, value: String) {
        self.meta.insert(key.into(), value);
    }
    /// Add an `f32` tensor of `shape` (little-endian).
    pub fn f32(&mut self, name: &str, shape: Vec<usize>, v: &[f32]) {
        self.entries.push((name.into(), Dtype::F32, shape, v.iter().flat_map(|x| x.to_le_bytes()).collect()));
    }
    /// Add a one-dimensional `u32` tensor.
    pub fn u32(&mut self, name: &str, v: &[u32]) {
        self.entries.push((
            name.into(),
            Dtype::U32,
            vec![v.len()],
            v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        ));
    }
    /// Add a one-dimensional `u8` tensor.
    pub fn u8(&mut self, name: &str, v: &[u8]) {
        self.entries.push((name.into(), Dtype::U8, vec![v.len()], v.to_vec()));
    }
    /// The safetensors bytes (header keys sorted: see [`safetensors_bytes`]).
    pub fn to_bytes(&self) -> Result<Vec<u8>, TensorIoError> {
        let views = self
            .entries
            .iter()
            .map(|(n, d, s, b)| TensorView::new(*d, s.clone(), b).map(|v| (n.clone(), v)))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| TensorIoError::File(format!("building safetensors: {e}")))?;
        safetensors_bytes(views, &self.meta).map_err(TensorIoError::File)
    }
}

/// Reads named tensors and metadata from safetensors bytes, with errors naming what is wrong.
pub struct TensorReader<'a> {
    st: SafeTensors<'a>,
    meta: HashMap<String, String>,
}

impl<'a> TensorReader<'a> {
    /// Parse safetensors bytes (a panic in the decoder becomes an error, see [`guard_load`]).
    pub fn parse(bytes: &'a [u8]) -> Result<Self, TensorIoError> {
        let bad = |e: safetensors::SafeTensorError| {
            TensorIoError::File(format!("not a valid safetensors file (corrupted or truncated?): {e}"))
        };
        guard_load(
            || {
                let (_, md) = SafeTensors::read_metadata(bytes).map_err(bad)?;
                let meta = md.metadata().clone().unwrap_or_default();
                let st = SafeTensors::deserialize(bytes).map_err(bad)?;
                Ok(Self { st, meta })
            },
            TensorIoError::File,
        )?
    }
    /// The metadata entry `key`.
    pub fn meta(&self, key: &str) -> Result<&str, TensorIoError> {
        self.meta
            .get(key)
            .map(|s| s.as_str())
            .ok_or_else(|| TensorIoError::File(format!("file has no '{key}' header: not written by mimic")))
    }
    fn raw(&self, name: &str, dtype: Dtype, shape: Option<&[usize]>) -> Result<&'a [u8], TensorIoError> {
        let t = self.st.tensor(name).map_err(|_| {
            TensorIoError::File(format!("tensor '{name}' is missing; the file has {:?}", self.st.names()))
        })?;
        if t.dtype() != dtype {
            return Err(TensorIoError::File(format!(
                "tensor '{name}' has dtype {:?}, expected {dtype:?}",
                t.dtype()
            )));
        }
        if let Some(s) = shape {
            if t.shape() != s {
                return Err(TensorIoError::File(format!(
                    "tensor '{name}' has shape {:?}, but the architecture needs {s:?}",
                    t.shape()
                )));
            }
        }
        Ok(t.data())
    }
    /// The `f32` tensor `name`, which must have exactly `shape`.
    pub fn f32(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>, TensorIoError> {
        Ok(self
            .raw(name, Dtype::F32, Some(shape))?
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect())
    }
    /// The `f32` tensor `name`, any shape, flattened.
    pub fn f32_any(&self, name: &str) -> Result<Vec<f32>, TensorIoError> {
        Ok(self
            .raw(name, Dtype::F32, None)?
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect())
    }
    /// The `u32` tensor `name`, flattened.
    pub fn u32(&self, name: &str) -> Result<Vec<u32>, TensorIoError> {
        Ok(self
            .raw(name, Dtype::U32, None)?
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
            .collect())
    }
    /// The `u8` tensor `name`, flattened.
    pub fn u8(&self, name: &str) -> Result<Vec<u8>, TensorIoError> {
        Ok(self.raw(name, Dtype::U8, None)?.to_vec())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writer_and_reader_round_trip_and_name_what_is_wrong() {
        let mut w = TensorWriter::default();
        w.meta("k", "v".into());
        w.f32("a", vec![2, 1], &[1.5, -2.0]);
        w.u32("b", &[7, 8, 9]);
        w.u8("c", &[1, 2]);
        let bytes = w.to_bytes().unwrap();
        let r = TensorReader::parse(&bytes).unwrap();
        assert_eq!(r.meta("k").unwrap(), "v");
        assert_eq!(r.f32("a", &[2, 1]).unwrap(), vec![1.5, -2.0]);
        assert_eq!(r.u32("b").unwrap(), vec![7, 8, 9]);
        assert_eq!(r.u8("c").unwrap(), vec![1, 2]);
        assert!(r.f32("a", &[2]).unwrap_err().to_string().contains("shape"));
        assert!(r.u32("a").unwrap_err().to_string().contains("dtype"));
        assert!(r.f32_any("zz").unwrap_err().to_string().contains("'zz' is missing"));
        assert!(r.meta("x").unwrap_err().to_string().contains("'x'"));
        let e = TensorReader::parse(&bytes[..bytes.len() / 2]).err().unwrap().to_string();
        assert!(e.contains("not a valid safetensors"), "{e}");
    }
}
