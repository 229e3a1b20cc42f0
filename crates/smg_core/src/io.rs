//! Graph files: one safetensors file holding the arrays, with JSON metadata in its header.
//!
//! Header metadata keys: `format` = `"mgnav-smg"`, `version` = [`FORMAT_VERSION`], `config` (the build config as
//! JSON), `metadata` (the user's string map as JSON, e.g. the encoder name) and `sha256`, the checksum of the
//! payload: for every tensor in name order, its name, dtype, shape and little-endian bytes. Any safetensors reader
//! opens the file (`safetensors.numpy.load_file`); this reader also checks format, version and checksum, then
//! validates the arrays like any other graph, so a truncated, corrupted, foreign or wrong-version file is a
//! `GraphFile` error and never a half-loaded graph.
//!
//! Writing is atomic: a temporary file in the target's directory is written, fsynced and renamed over the
//! target, so a killed process leaves either the old file or the new one.

use std::collections::{BTreeMap, HashMap};
use std::fs;
use std::io::Write;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use sha2::{Digest, Sha256};

use crate::build::BuildConfig;
use crate::error::{CoreError, Result};
use crate::graph::{GraphArrays, SmgGraph};

pub const FORMAT_NAME: &str = "mgnav-smg";
pub const FORMAT_VERSION: u32 = 1;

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

fn checksum<'a>(items: impl Iterator<Item = (&'a str, Dtype, &'a [usize], &'a [u8])>) -> String {
    let mut h = Sha256::new();
    for (name, dtype, shape, data) in items {
        h.update(name.as_bytes());
        h.update(format!("{dtype:?}{shape:?}").as_bytes());
        h.update((data.len() as u64).to_le_bytes());
        h.update(data);
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// Serialises a graph into the bytes of a graph file.
pub fn to_bytes(g: &SmgGraph) -> Result<Vec<u8>> {
    let t = tensors(g);
    let sum = checksum(t.iter().map(|(n, (d, s, b))| (*n, *d, s.as_slice(), b.as_slice())));
    let info = HashMap::from([
        ("format".to_string(), FORMAT_NAME.to_string()),
        ("version".to_string(), FORMAT_VERSION.to_string()),
        ("config".to_string(), json(g.config())?),
        ("metadata".to_string(), json(g.metadata())?),
        ("sha256".to_string(), sum),
    ]);
    let mut views = Vec::with_capacity(t.len());
    for (name, (dtype, shape, bytes)) in &t {
        let view = TensorView::new(*dtype, shape.clone(), bytes)
            .map_err(|e| CoreError::GraphFile(format!("cannot encode tensor {name}: {e}")))?;
        views.push((*name, view));
    }
    safetensors::tensor::serialize(views, Some(info)).map_err(|e| CoreError::GraphFile(format!("cannot encode graph: {e}")))
}

fn json<T: serde::Serialize>(value: &T) -> Result<String> {
    serde_json::to_string(value).map_err(|e| CoreError::GraphFile(format!("cannot encode header metadata: {e}")))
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

/// Reads a graph file.
pub fn load(path: &Path) -> Result<SmgGraph> {
    let bytes = fs::read(path).map_err(|e| file_error(path, format!("cannot read: {e}")))?;
    from_bytes(&bytes).map_err(|e| match e {
        CoreError::GraphFile(m) | CoreError::InvalidInput(m) => file_error(path, m),
        other => other,
    })
}

/// Parses the bytes of a graph file.
pub fn from_bytes(bytes: &[u8]) -> Result<SmgGraph> {
    let bad = |m: String| CoreError::GraphFile(m);
    let (_, header) = SafeTensors::read_metadata(bytes)
        .map_err(|e| bad(format!("not a graph file (not a complete safetensors file: {e})")))?;
    let info = header.metadata().clone().unwrap_or_default();
    match info.get("format") {
        Some(f) if f == FORMAT_NAME => {}
        other => return Err(bad(format!("not a graph file: format is {other:?}, expected {FORMAT_NAME:?}"))),
    }
    match info.get("version").map(|v| v.parse::<u32>()) {
        Some(Ok(FORMAT_VERSION)) => {}
        _ => {
            return Err(bad(format!(
                "graph file version {:?} is not supported; this build reads version {FORMAT_VERSION}",
                info.get("version")
            )))
        }
    }
    let st = SafeTensors::deserialize(bytes).map_err(|e| bad(format!("corrupted tensors: {e}")))?;
    let mut views: Vec<(String, TensorView<'_>)> = st.tensors();
    views.sort_by(|a, b| a.0.cmp(&b.0));
    let sum = checksum(views.iter().map(|(n, v)| (n.as_str(), v.dtype(), v.shape(), v.data())));
    if info.get("sha256") != Some(&sum) {
        return Err(bad("checksum mismatch: the file is corrupted".to_string()));
    }
    let config: BuildConfig = serde_json::from_str(info.get("config").map_or("", |s| s.as_str()))
        .map_err(|e| bad(format!("bad config in header: {e}")))?;
    let metadata: BTreeMap<String, String> = serde_json::from_str(info.get("metadata").map_or("", |s| s.as_str()))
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
    let f32s = |b: &[u8]| b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect::<Vec<_>>();
    let u32s = |b: &[u8]| b.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect::<Vec<_>>();

    let (kshape, keyframes) = get("keyframes", Dtype::F32, Some(0))?;
    let dim = kshape[1];
    let edges = u32s(get("edges", Dtype::U32, Some(2))?.1);
    let arrays = GraphArrays {
        dim,
        positions: f32s(get("positions", Dtype::F32, Some(3))?.1),
        keyframes: f32s(keyframes),
        keyframe_node: u32s(get("keyframe_node", Dtype::U32, None)?.1),
        keyframe_frame: u32s(get("keyframe_frame", Dtype::U32, None)?.1),
        objects: f32s(get("objects", Dtype::F32, Some(dim))?.1),
        object_node: u32s(get("object_node", Dtype::U32, None)?.1),
        object_category: u32s(get("object_category", Dtype::U32, None)?.1),
        edges: edges.chunks_exact(2).map(|e| [e[0], e[1]]).collect(),
        edge_lengths: f32s(get("edge_lengths", Dtype::F32, None)?.1),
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
