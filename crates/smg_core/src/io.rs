//! Graph files: one safetensors file holding the arrays, with JSON metadata in its header.
//!
//! Header metadata keys: `format` = `"mgnav-smg"`, `version` = [`FORMAT_VERSION`], `config` (the build config as
//! JSON), `metadata` (the user's string map as JSON, e.g. the encoder name) and `sha256`. Since version 2 the
//! checksum covers the whole file but itself: every other header metadata entry (key and value, in key order),
//! then every tensor in name order (its name, dtype, shape and little-endian bytes), so one flipped bit anywhere
//! fails the load. Version 1 files (checksum over the tensors only) are still read; their config is validated
//! like any other.
//!
//! The writer lays the file out itself (header keys and tensors in name order, compact JSON, space padding to
//! 8 bytes as safetensors asks), so identical graphs give identical bytes. Any safetensors reader opens the file
//! (`safetensors.numpy.load_file`); this reader also checks format, version and checksum, then validates the
//! arrays like any other graph, so a truncated, corrupted, foreign or wrong-version file is a `GraphFile` error
//! and never a half-loaded graph. [`load`] reads the 8-byte length and the header first and checks the file's
//! size against them, so a foreign or damaged file is refused before its payload is read, and it refuses what is
//! not a regular file (a FIFO or `/dev/zero` would never end).
//!
//! Writing is atomic: a temporary file in the target's directory is written, fsynced and renamed over the
//! target, so a killed process leaves either the old file or the new one.

use std::collections::BTreeMap;
use std::fs;
use std::io::{Read, Write};
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use sha2::{Digest, Sha256};

use crate::alloc::try_zeroed;
use crate::config::BuildConfig;
use crate::error::{CoreError, Result};
use crate::graph::{GraphArrays, SmgGraph};

pub const FORMAT_NAME: &str = "mgnav-smg";
/// The version this build writes; it reads this one and [`OLDEST_READABLE_VERSION`] onwards.
pub const FORMAT_VERSION: u32 = 2;
pub const OLDEST_READABLE_VERSION: u32 = 1;
/// Largest header accepted, as safetensors itself (100 MB); a graph's header is a few hundred bytes.
const MAX_HEADER_BYTES: u64 = 100_000_000;

fn file_error(path: &Path, what: impl std::fmt::Display) -> CoreError {
    CoreError::GraphFile(format!("{}: {what}", path.display()))
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}
fn u32_bytes(v: &[u32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// The tensors of a graph file, by name: `(dtype, shape, bytes)`.
fn tensors(g: &SmgGraph) -> BTreeMap<&'static str, (Dtype, Vec<usize>, Vec<u8>)> {
    let a = g.arrays();
    let (n, k, m, e, c) = (g.num_nodes(), a.keyframe_node.len(), a.object_node.len(), a.edges.len(), a.dim);
    let edges: Vec<u32> = a.edges.iter().flatten().copied().collect();
    BTreeMap::from([
        ("positions", (Dtype::F32, vec![n, 3], f32_bytes(&a.positions))),
        ("keyframes", (Dtype::F32, vec![k, c], f32_bytes(&a.keyframes))),
        ("keyframe_node", (Dtype::U32, vec![k], u32_bytes(&a.keyframe_node))),
        ("keyframe_frame", (Dtype::U32, vec![k], u32_bytes(&a.keyframe_frame))),
        ("objects", (Dtype::F32, vec![m, c], f32_bytes(&a.objects))),
        ("object_node", (Dtype::U32, vec![m], u32_bytes(&a.object_node))),
        ("object_category", (Dtype::U32, vec![m], u32_bytes(&a.object_category))),
        ("edges", (Dtype::U32, vec![e, 2], u32_bytes(&edges))),
        ("edge_lengths", (Dtype::F32, vec![e], f32_bytes(&a.edge_lengths))),
        ("edge_blocked", (Dtype::U8, vec![e], a.edge_blocked.iter().map(|&b| b as u8).collect())),
    ])
}

/// The file checksum. `header` holds the header metadata entries but `sha256`, in key order (empty for a
/// version-1 file, whose checksum covers the tensors only); `tensors` come in name order.
fn checksum<'a>(
    header: &BTreeMap<&str, &str>,
    tensors: impl Iterator<Item = (&'a str, Dtype, &'a [usize], &'a [u8])>,
) -> String {
    let mut h = Sha256::new();
    for (key, value) in header {
        for part in [key.as_bytes(), value.as_bytes()] {
            h.update((part.len() as u64).to_le_bytes());
            h.update(part);
        }
    }
    for (name, dtype, shape, data) in tensors {
        h.update(name.as_bytes());
        h.update(format!("{dtype:?}{shape:?}").as_bytes());
        h.update((data.len() as u64).to_le_bytes());
        h.update(data);
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// Serialises a graph into the bytes of a graph file; equal graphs give equal bytes.
pub fn to_bytes(g: &SmgGraph) -> Result<Vec<u8>> {
    let t = tensors(g);
    let (config, metadata) = (json(g.config())?, json(g.metadata())?);
    let version = FORMAT_VERSION.to_string();
    let mut info: BTreeMap<&str, &str> =
        BTreeMap::from([("format", FORMAT_NAME), ("version", version.as_str()), ("config", &config), ("metadata", &metadata)]);
    let sum = checksum(&info, t.iter().map(|(n, (d, s, b))| (*n, *d, s.as_slice(), b.as_slice())));
    info.insert("sha256", &sum);
    // The safetensors header: `__metadata__`, then each tensor's dtype, shape and byte range, in name order.
    let mut header = serde_json::Map::new();
    header.insert("__metadata__".into(), serde_json::to_value(&info).map_err(encode_error)?);
    let mut offset = 0usize;
    for (name, (dtype, shape, bytes)) in &t {
        // TensorView checks that the bytes match dtype and shape.
        TensorView::new(*dtype, shape.clone(), bytes)
            .map_err(|e| CoreError::GraphFile(format!("cannot encode tensor {name}: {e}")))?;
        let entry = serde_json::json!({"dtype": dtype_name(*dtype), "shape": shape, "data_offsets": [offset, offset + bytes.len()]});
        header.insert(name.to_string(), entry);
        offset += bytes.len();
    }
    // Keys come out sorted (serde_json's default map) or in insertion order, also sorted: the text is canonical.
    let mut text = serde_json::to_string(&header).map_err(encode_error)?.into_bytes();
    text.resize(text.len().div_ceil(8) * 8, b' ');
    let mut out = Vec::with_capacity(8 + text.len() + offset);
    out.extend_from_slice(&(text.len() as u64).to_le_bytes());
    out.extend_from_slice(&text);
    for (_, _, bytes) in t.values() {
        out.extend_from_slice(bytes);
    }
    Ok(out)
}

fn dtype_name(d: Dtype) -> &'static str {
    match d {
        Dtype::F32 => "F32",
        Dtype::U32 => "U32",
        Dtype::U8 => "U8",
        _ => unreachable!("graph files hold F32, U32 and U8 tensors only"),
    }
}

fn encode_error(e: serde_json::Error) -> CoreError {
    CoreError::GraphFile(format!("cannot encode header metadata: {e}"))
}

fn json<T: serde::Serialize>(value: &T) -> Result<String> {
    serde_json::to_string(value).map_err(encode_error)
}

/// Writes a graph file atomically.
pub fn save(g: &SmgGraph, path: &Path) -> Result<()> {
    let bytes = to_bytes(g)?;
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().ok_or_else(|| file_error(path, "is not a file path"))?;
    let tmp = dir.join(format!(".{}.tmp-{}", name.to_string_lossy(), std::process::id()));
    let write = || -> std::io::Result<()> {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(&bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)?;
        // Persist the rename itself; not every platform can open a directory, so this is best effort.
        if let Ok(d) = fs::File::open(dir) {
            let _ = d.sync_all();
        }
        Ok(())
    };
    write().map_err(|e| {
        let _ = fs::remove_file(&tmp);
        file_error(path, format!("cannot write: {e}"))
    })
}

/// Reads a graph file: the header first, the payload only once the header is a graph file's whose size
/// matches the file's.
pub fn load(path: &Path) -> Result<SmgGraph> {
    let bytes = read_checked(path)?;
    from_bytes(&bytes).map_err(|e| match e {
        CoreError::GraphFile(m) | CoreError::InvalidInput(m) => file_error(path, m),
        other => other,
    })
}

fn read_checked(path: &Path) -> Result<Vec<u8>> {
    let cannot = |e: std::io::Error| file_error(path, format!("cannot read: {e}"));
    // Checked before opening: opening a FIFO for reading would wait for a writer.
    let kind = fs::metadata(path).map_err(cannot)?;
    if !kind.is_file() {
        return Err(file_error(path, "is not a regular file (a directory, FIFO or device); a graph file was expected"));
    }
    let mut file = fs::File::open(path).map_err(cannot)?;
    let size = file.metadata().map_err(cannot)?.len();
    let mut prefix = [0u8; 8];
    if size < 8 {
        return Err(file_error(path, format!("not a graph file: {size} bytes, shorter than a safetensors header")));
    }
    file.read_exact(&mut prefix).map_err(cannot)?;
    let header_len = u64::from_le_bytes(prefix);
    if header_len > MAX_HEADER_BYTES || 8 + header_len > size {
        return Err(file_error(
            path,
            format!("not a graph file: its header claims {header_len} bytes, the file has {size} (truncated or foreign)"),
        ));
    }
    let mut header = try_zeroed::<u8>(header_len as usize, "the graph file's header")?;
    file.read_exact(&mut header).map_err(cannot)?;
    let payload = check_header(&header).map_err(|m| file_error(path, m))?;
    let expected = 8 + header_len + payload;
    if expected != size {
        return Err(file_error(path, format!("its header describes {expected} bytes, the file has {size} (truncated or damaged)")));
    }
    let total = usize::try_from(expected).map_err(|_| file_error(path, format!("{expected} bytes do not fit in memory")))?;
    let mut bytes = try_zeroed::<u8>(total, "the graph file")?;
    bytes[..8].copy_from_slice(&prefix);
    bytes[8..8 + header.len()].copy_from_slice(&header);
    file.read_exact(&mut bytes[8 + header.len()..]).map_err(cannot)?;
    // The file must end here (it may have grown since the size was read).
    if file.read(&mut [0u8; 1]).map_err(cannot)? != 0 {
        return Err(file_error(path, "the file grew while it was read"));
    }
    Ok(bytes)
}

/// Checks a header's format and version (before any payload is read); returns the payload size it describes.
fn check_header(header: &[u8]) -> std::result::Result<u64, String> {
    let not_graph = |why: String| format!("not a graph file ({why})");
    let text = std::str::from_utf8(header).map_err(|e| not_graph(format!("header is not UTF-8: {e}")))?;
    let value: serde_json::Value =
        serde_json::from_str(text.trim_end_matches(' ')).map_err(|e| not_graph(format!("header is not JSON: {e}")))?;
    let entries = value.as_object().ok_or_else(|| not_graph("header is not a JSON object".into()))?;
    let info = entries.get("__metadata__").and_then(|m| m.as_object());
    let field = |key: &str| info.and_then(|m| m.get(key)).and_then(|v| v.as_str());
    check_format_and_version(field("format"), field("version"))?;
    let mut end = 0u64;
    for (name, entry) in entries.iter().filter(|(k, _)| *k != "__metadata__") {
        let range = entry.get("data_offsets").and_then(|o| o.as_array()).filter(|o| o.len() == 2);
        let stop = range.and_then(|o| o[1].as_u64()).ok_or_else(|| format!("tensor {name:?} has no valid data_offsets"))?;
        end = end.max(stop);
    }
    Ok(end)
}

fn check_format_and_version(format: Option<&str>, version: Option<&str>) -> std::result::Result<u32, String> {
    if format != Some(FORMAT_NAME) {
        return Err(format!("not a graph file: format is {format:?}, expected {FORMAT_NAME:?}"));
    }
    match version.map(|v| v.parse::<u32>()) {
        Some(Ok(v)) if (OLDEST_READABLE_VERSION..=FORMAT_VERSION).contains(&v) => Ok(v),
        _ => Err(format!(
            "graph file version {} is not supported; this build reads versions {OLDEST_READABLE_VERSION} to \
             {FORMAT_VERSION} (rebuild the graph, or use the mgnav release that wrote it)",
            version.map_or("(none)".to_string(), |v| format!("{v:?}"))
        )),
    }
}

/// Parses the bytes of a graph file.
pub fn from_bytes(bytes: &[u8]) -> Result<SmgGraph> {
    let bad = |m: String| CoreError::GraphFile(m);
    let (_, header) = SafeTensors::read_metadata(bytes)
        .map_err(|e| bad(format!("not a graph file (not a complete safetensors file: {e})")))?;
    let info: BTreeMap<String, String> = header.metadata().clone().unwrap_or_default().into_iter().collect();
    let field = |key: &str| info.get(key).map(|s| s.as_str());
    let version = check_format_and_version(field("format"), field("version")).map_err(bad)?;
    let st = SafeTensors::deserialize(bytes).map_err(|e| bad(format!("corrupted tensors: {e}")))?;
    let mut views: Vec<(String, TensorView<'_>)> = st.tensors();
    views.sort_by(|a, b| a.0.cmp(&b.0));
    let covered: BTreeMap<&str, &str> = match version {
        1 => BTreeMap::new(),
        _ => info.iter().filter(|(k, _)| *k != "sha256").map(|(k, v)| (k.as_str(), v.as_str())).collect(),
    };
    let sum = checksum(&covered, views.iter().map(|(n, v)| (n.as_str(), v.dtype(), v.shape(), v.data())));
    if field("sha256") != Some(sum.as_str()) {
        return Err(bad("checksum mismatch: the file is corrupted".to_string()));
    }
    let config: BuildConfig = serde_json::from_str(field("config").unwrap_or(""))
        .map_err(|e| bad(format!("bad config in header: {e}")))?;
    let metadata: BTreeMap<String, String> = serde_json::from_str(field("metadata").unwrap_or(""))
        .map_err(|e| bad(format!("bad metadata in header: {e}")))?;

    let get = |name: &str, dtype: Dtype, width: Option<usize>| -> Result<(Vec<usize>, &[u8])> {
        let v = st.tensor(name).map_err(|_| bad(format!("tensor {name:?} is missing")))?;
        let shape = v.shape().to_vec();
        let shape_ok = match width {
            Some(w) => shape.len() == 2 && (w == 0 || shape[1] == w),
            None => shape.len() == 1,
        };
        if v.dtype() != dtype || !shape_ok {
            return Err(bad(format!("tensor {name:?} has dtype {:?} and shape {shape:?}, unexpected", v.dtype())));
        }
        Ok((shape, v.data()))
    };
    let f32s = |b: &[u8]| -> Result<Vec<f32>> {
        let mut out = crate::alloc::try_with_capacity(b.len() / 4, "graph file tensors")?;
        out.extend(b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])));
        Ok(out)
    };
    let u32s = |b: &[u8]| -> Result<Vec<u32>> {
        let mut out = crate::alloc::try_with_capacity(b.len() / 4, "graph file tensors")?;
        out.extend(b.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])));
        Ok(out)
    };

    let (kshape, keyframes) = get("keyframes", Dtype::F32, Some(0))?;
    let dim = kshape[1];
    let edges = u32s(get("edges", Dtype::U32, Some(2))?.1)?;
    let arrays = GraphArrays {
        dim,
        positions: f32s(get("positions", Dtype::F32, Some(3))?.1)?,
        keyframes: f32s(keyframes)?,
        keyframe_node: u32s(get("keyframe_node", Dtype::U32, None)?.1)?,
        keyframe_frame: u32s(get("keyframe_frame", Dtype::U32, None)?.1)?,
        objects: f32s(get("objects", Dtype::F32, Some(dim))?.1)?,
        object_node: u32s(get("object_node", Dtype::U32, None)?.1)?,
        object_category: u32s(get("object_category", Dtype::U32, None)?.1)?,
        edges: edges.chunks_exact(2).map(|e| [e[0], e[1]]).collect(),
        edge_lengths: f32s(get("edge_lengths", Dtype::F32, None)?.1)?,
        edge_blocked: get("edge_blocked", Dtype::U8, None)?.1.iter().map(|&b| b != 0).collect(),
    };
    SmgGraph::from_normalised(arrays, config, metadata).map_err(|e| bad(format!("invalid graph: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::build::{build_graph, Tour};

    fn graph() -> SmgGraph {
        let positions: Vec<f32> = (0..20).flat_map(|i| [0.3 * i as f32, 0.0, 0.1 * i as f32]).collect();
        let rotations: Vec<f32> = (0..20).flat_map(|i| [0.0, (i as f32 * 0.2).sin(), 0.0, (i as f32 * 0.2).cos()]).collect();
        let embeddings: Vec<f32> = (0..20).flat_map(|i| [1.0, i as f32, 2.0]).collect();
        let tour = Tour { positions: &positions, rotations: &rotations, embeddings: &embeddings, dim: 3 };
        let meta = BTreeMap::from([("encoder".to_string(), "test".to_string())]);
        let mut g = build_graph(tour, None, BuildConfig::default(), meta).unwrap();
        let [a, b] = g.arrays().edges[0];
        g.set_blocked(a as usize, b as usize, true).unwrap();
        g
    }

    #[test]
    fn round_trip_is_exact() {
        let g = graph();
        let back = from_bytes(&to_bytes(&g).unwrap()).unwrap();
        assert_eq!(back.arrays(), g.arrays());
        assert_eq!(back.metadata(), g.metadata());
        assert_eq!(back.config(), g.config());
    }

    #[test]
    fn damaged_files_are_graph_file_errors() {
        let bytes = to_bytes(&graph()).unwrap();
        let truncated = &bytes[..bytes.len() - 5];
        let mut flipped = bytes.clone();
        let last = flipped.len() - 3;
        flipped[last] ^= 0x40;
        for (bad, why) in [(truncated, "safetensors"), (&flipped[..], "checksum"), (&b"hello"[..], "not a graph")] {
            match from_bytes(bad) {
                Err(CoreError::GraphFile(m)) => assert!(m.contains(why), "{m}"),
                other => panic!("expected GraphFile error, got {other:?}"),
            }
        }
    }

    #[test]
    fn every_single_bit_flip_fails_to_load() {
        // Header (config, metadata, version, shapes, offsets, padding) and payload alike.
        let bytes = to_bytes(&graph()).unwrap();
        let mut loaded = Vec::new();
        for i in 0..bytes.len() {
            for bit in 0..8 {
                let mut bad = bytes.clone();
                bad[i] ^= 1 << bit;
                match from_bytes(&bad) {
                    Err(CoreError::GraphFile(m)) => assert!(!m.is_empty()),
                    Err(other) => panic!("byte {i} bit {bit}: expected a GraphFile error, got {other:?}"),
                    Ok(_) => loaded.push((i, bit)),
                }
            }
        }
        assert!(loaded.is_empty(), "{} of {} flips loaded, first at (byte, bit) {:?}", loaded.len(), 8 * bytes.len(), &loaded[..loaded.len().min(5)]);
    }

    #[test]
    fn equal_graphs_give_equal_bytes() {
        let meta: BTreeMap<String, String> = (0..20).map(|i| (format!("key{i}"), format!("value {i}"))).collect();
        let bytes = |meta: &BTreeMap<String, String>| {
            let mut g = graph();
            *g.metadata_mut() = meta.clone();
            to_bytes(&g).unwrap()
        };
        let first = bytes(&meta);
        // Another insertion order of the same map, and a round trip through a file's bytes.
        let reversed: BTreeMap<String, String> = meta.iter().rev().map(|(k, v)| (k.clone(), v.clone())).collect();
        assert_eq!(first, bytes(&reversed));
        assert_eq!(first, to_bytes(&from_bytes(&first).unwrap()).unwrap());
        // A plain safetensors reader sees the same tensors.
        let st = SafeTensors::deserialize(&first).unwrap();
        assert_eq!(st.tensor("positions").unwrap().shape(), &[graph().num_nodes(), 3]);
        let header_len = u64::from_le_bytes(first[..8].try_into().unwrap()) as usize;
        assert_eq!((8 + header_len) % 8, 0, "the payload starts 8-byte aligned");
    }

    /// A version-1 file as the previous release wrote it: checksum over the tensors only.
    fn version_one_bytes(g: &SmgGraph, config: &str) -> Vec<u8> {
        let t = tensors(g);
        let sum = checksum(&BTreeMap::new(), t.iter().map(|(n, (d, s, b))| (*n, *d, s.as_slice(), b.as_slice())));
        let info = std::collections::HashMap::from([
            ("format".to_string(), FORMAT_NAME.to_string()),
            ("version".to_string(), "1".to_string()),
            ("config".to_string(), config.to_string()),
            ("metadata".to_string(), json(g.metadata()).unwrap()),
            ("sha256".to_string(), sum),
        ]);
        let views: Vec<_> = t.iter().map(|(n, (d, s, b))| (*n, TensorView::new(*d, s.clone(), b).unwrap())).collect();
        safetensors::tensor::serialize(views, Some(info)).unwrap()
    }

    #[test]
    fn version_one_files_still_load_and_others_name_the_versions() {
        let g = graph();
        let old = from_bytes(&version_one_bytes(&g, &json(g.config()).unwrap())).unwrap();
        assert_eq!(old.arrays(), g.arrays());
        // Their header is validated on load all the same.
        let bad_config = json(g.config()).unwrap().replace("\"top_k\":5", "\"top_k\":0");
        let err = from_bytes(&version_one_bytes(&g, &bad_config)).unwrap_err().to_string();
        assert!(err.contains("top_k"), "{err}");
        let mut future = to_bytes(&g).unwrap();
        let at = future.windows(13).position(|w| w == b"\"version\":\"2\"").unwrap();
        future[at + 11] = b'9';
        let err = from_bytes(&future).unwrap_err().to_string();
        assert!(err.contains("\"9\"") && err.contains("versions 1 to 2"), "{err}");
    }

    fn scratch_dir(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("smg-io-{name}-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn load_refuses_what_is_not_a_graph_file_before_reading_it() {
        let dir = scratch_dir("refuse");
        let expect = |path: &Path, why: &str| match load(path) {
            Err(CoreError::GraphFile(m)) => assert!(m.contains(why), "{}: {m}", path.display()),
            other => panic!("{}: expected a GraphFile error, got {other:?}", path.display()),
        };
        expect(&dir, "not a regular file");
        #[cfg(unix)]
        {
            expect(Path::new("/dev/zero"), "not a regular file");
            let fifo = dir.join("fifo");
            let made = std::process::Command::new("mkfifo").arg(&fifo).status().map(|s| s.success()).unwrap_or(false);
            if made {
                expect(&fifo, "not a regular file"); // would block forever if it were opened
            }
        }
        let bytes = to_bytes(&graph()).unwrap();
        let write = |name: &str, data: &[u8]| {
            let p = dir.join(name);
            fs::write(&p, data).unwrap();
            p
        };
        expect(&write("short", &bytes[..5]), "shorter than");
        expect(&write("truncated", &bytes[..bytes.len() - 1]), "truncated or damaged");
        expect(&write("longer", &[&bytes[..], b"x"].concat()), "truncated or damaged");
        // A header length beyond the file: refused from the first 8 bytes.
        let mut huge = bytes.clone();
        huge[..8].copy_from_slice(&(1u64 << 40).to_le_bytes());
        expect(&write("huge-header", &huge), "header claims");
        // A big foreign file: refused from its header, the payload is never read.
        let foreign = [&16u64.to_le_bytes()[..], br#"{"a":1}         "#].concat();
        let big = dir.join("foreign");
        let f = fs::File::create(&big).unwrap();
        f.set_len(1 << 31).unwrap(); // sparse: 2 GiB on paper, nothing on disk
        drop(f);
        let mut file = fs::OpenOptions::new().write(true).open(&big).unwrap();
        file.write_all(&foreign).unwrap();
        drop(file);
        let started = std::time::Instant::now();
        expect(&big, "format is None");
        assert!(started.elapsed().as_secs_f64() < 1.0, "took {:?}", started.elapsed());
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn save_is_atomic_and_loads() {
        let dir = std::env::temp_dir().join(format!("smg-io-test-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("g.smg");
        save(&graph(), &path).unwrap();
        assert_eq!(load(&path).unwrap().num_nodes(), graph().num_nodes());
        let leftovers: Vec<_> = fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()).filter(|e| e.file_name() != "g.smg").collect();
        assert!(leftovers.is_empty());
        fs::remove_dir_all(&dir).unwrap();
    }
}
