//! `mgnav._core.SmgGraph`: the graph, its retrieval and its planner behind one Python object. Thin: arrays come
//! in as C-contiguous float32 / uint32 (`mgnav.smg` converts and checks shapes; a single query's categories may
//! also be int64, range-checked here), every other check of values happens in `smg_core`, and heavy calls
//! release the GIL.

use std::collections::BTreeMap;
use std::path::PathBuf;

use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use smg_core::build::{build_graph, ObjectRows, Tour};
use smg_core::config::BuildConfig;
use smg_core::graph::{GraphArrays, SmgGraph};
use smg_core::plan::Planner;
use smg_core::retrieval::{localize_batch, Candidate, Mode, Query, Retriever};
use smg_core::alloc::{try_copy, try_filled, try_with_capacity};
use smg_core::io;

use crate::errors::{invalid, ToPyResult};
use crate::ints::{opt_usize_arg, usize_arg, usize_list};

/// Graphs with more nodes than this plan with the GIL released (below it, releasing costs more than it saves).
const DETACH_PLAN_NODES: usize = 10_000;

fn slice<'a, T: numpy::Element, D: numpy::ndarray::Dimension>(
    a: &'a numpy::PyReadonlyArray<'_, T, D>,
    what: &str,
) -> PyResult<&'a [T]> {
    a.as_slice().map_err(|_| invalid(format!("{what} must be a C-contiguous array")))
}

fn width(a: &PyReadonlyArray2<'_, f32>) -> usize {
    a.shape()[1]
}

/// A 2-D array's width must be `w` (`mgnav.smg` checks it too; a wrong width would regroup the values).
fn check_width<T: numpy::Element>(a: &PyReadonlyArray2<'_, T>, w: usize, what: &str, expected: &str) -> PyResult<()> {
    match a.shape() {
        [_, cols] if *cols == w => Ok(()),
        shape => Err(invalid(format!("{what} must have shape ({expected}), got {shape:?}"))),
    }
}

/// A copy of an input array, failing with `MemoryError` rather than aborting if it cannot be allocated.
fn copy<T: numpy::Element + Copy, D: numpy::ndarray::Dimension>(
    a: &numpy::PyReadonlyArray<'_, T, D>,
    what: &str,
) -> PyResult<Vec<T>> {
    try_copy(slice(a, what)?, what).py()
}

/// The build parameters; the integer ones are read by `ints`, so a negative or huge value is a clear error.
fn build_config(
    spacing: f32,
    radius: f32,
    keyframes: &Bound<'_, PyAny>,
    keyframe_pool: &Bound<'_, PyAny>,
    object_tau: f32,
    top_k: &Bound<'_, PyAny>,
) -> PyResult<BuildConfig> {
    Ok(BuildConfig {
        spacing,
        radius,
        keyframes: usize_arg(keyframes, "keyframes", 1)?,
        keyframe_pool: usize_arg(keyframe_pool, "keyframe_pool", 1)?,
        object_tau,
        top_k: usize_arg(top_k, "top_k", 1)?,
    })
}

fn array2<T: numpy::Element>(py: Python<'_>, rows: usize, cols: usize, v: Vec<T>) -> PyResult<Bound<'_, PyArray2<T>>> {
    let a = Array2::from_shape_vec((rows, cols), v).map_err(|e| invalid(format!("internal shape error: {e}")))?;
    Ok(a.into_pyarray(py))
}

fn ids<I: IntoIterator<Item = u32>>(py: Python<'_>, v: I) -> Bound<'_, PyArray1<i64>> {
    Array1::from_iter(v.into_iter().map(i64::from)).into_pyarray(py)
}

/// The four parallel score columns of a candidate list.
type Columns = (Vec<i64>, Vec<f32>, Vec<f32>, Vec<f32>);

fn columns(c: &[Candidate]) -> Columns {
    (
        c.iter().map(|c| c.node as i64).collect(),
        c.iter().map(|c| c.keyframe).collect(),
        c.iter().map(|c| c.object).collect(),
        c.iter().map(|c| c.score).collect(),
    )
}

/// Copies a query's object categories (a 1-D uint32 or int64 array) into `out`; int64 values must be valid
/// ids, with the message `mgnav.smg._ids` gives.
fn query_categories(categories: Option<&Bound<'_, PyAny>>, out: &mut Vec<u32>) -> PyResult<()> {
    out.clear();
    let Some(categories) = categories else { return Ok(()) };
    let busy = |e: numpy::BorrowError| invalid(format!("object categories cannot be read: {e}"));
    if let Ok(a) = categories.cast::<PyArray1<u32>>() {
        out.extend(a.try_readonly().map_err(busy)?.as_array().iter());
    } else if let Ok(a) = categories.cast::<PyArray1<i64>>() {
        let a = a.try_readonly().map_err(busy)?;
        let values = a.as_array();
        if values.iter().any(|&v| u32::try_from(v).is_err()) {
            let (lo, hi) = values.iter().fold((i64::MAX, i64::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
            return Err(invalid(format!("objects categories must hold ids in [0, 2**32), got values in [{lo}, {hi}]")));
        }
        out.extend(values.iter().map(|&v| v as u32));
    } else {
        return Err(invalid("object categories must be a 1-D uint32 or int64 array"));
    }
    Ok(())
}

#[pyclass(name = "SmgGraph", module = "mgnav._core")]
pub struct PyGraph {
    graph: SmgGraph,
    retriever: Retriever,
    planner: Planner,
    candidates: Vec<Candidate>,
    /// A query's object categories as uint32 (reused buffer).
    categories: Vec<u32>,
}

impl PyGraph {
    fn wrap(graph: SmgGraph) -> Self {
        Self { graph, retriever: Retriever::new(), planner: Planner::new(), candidates: Vec::new(), categories: Vec::new() }
    }

    fn top_k(&self, top_k: Option<usize>) -> usize {
        top_k.unwrap_or(self.graph.config().top_k)
    }
}

#[pymethods]
impl PyGraph {
    /// Builds a graph from a tour. Arrays: positions (T,3) f32, rotations (T,4) f32, embeddings (T,C) f32,
    /// and optionally object rows frame (M,) u32, category (M,) u32, embedding (M,C) f32.
    #[staticmethod]
    #[pyo3(signature = (positions, rotations, embeddings, object_frame, object_category, object_embedding,
                        spacing, radius, keyframes, keyframe_pool, object_tau, top_k, metadata))]
    #[allow(clippy::too_many_arguments)]
    fn build(
        py: Python<'_>,
        positions: PyReadonlyArray2<'_, f32>,
        rotations: PyReadonlyArray2<'_, f32>,
        embeddings: PyReadonlyArray2<'_, f32>,
        object_frame: Option<PyReadonlyArray1<'_, u32>>,
        object_category: Option<PyReadonlyArray1<'_, u32>>,
        object_embedding: Option<PyReadonlyArray2<'_, f32>>,
        spacing: f32,
        radius: f32,
        keyframes: &Bound<'_, PyAny>,
        keyframe_pool: &Bound<'_, PyAny>,
        object_tau: f32,
        top_k: &Bound<'_, PyAny>,
        metadata: BTreeMap<String, String>,
    ) -> PyResult<Self> {
        let config = build_config(spacing, radius, keyframes, keyframe_pool, object_tau, top_k)?;
        check_width(&positions, 3, "positions", "T, 3")?;
        check_width(&rotations, 4, "rotations", "T, 4")?;
        let tour = Tour {
            positions: slice(&positions, "positions")?,
            rotations: slice(&rotations, "rotations")?,
            embeddings: slice(&embeddings, "embeddings")?,
            dim: width(&embeddings),
        };
        let objects = match (&object_frame, &object_category, &object_embedding) {
            (Some(f), Some(c), Some(e)) => Some(ObjectRows {
                frame: slice(f, "object frame")?,
                category: slice(c, "object category")?,
                embedding: slice(e, "object embedding")?,
            }),
            (None, None, None) => None,
            _ => return Err(invalid("object rows need all of frame, category and embedding, or none")),
        };
        let graph = py.detach(|| build_graph(tour, objects, config, metadata)).py()?;
        Ok(Self::wrap(graph))
    }

    /// Makes a graph from its arrays (nodes made elsewhere): positions (N,3), keyframes (K,C) grouped by node with
    /// keyframe_node / keyframe_frame (K,), objects (M,C) with object_node / object_category (M,), edges (E,2)
    /// and edge_lengths (E,). Embeddings are normalised here.
    #[staticmethod]
    #[pyo3(signature = (positions, keyframes, keyframe_node, keyframe_frame, objects, object_node, object_category,
                        edges, edge_lengths, spacing, radius, keyframes_per_node, keyframe_pool, object_tau, top_k,
                        metadata))]
    #[allow(clippy::too_many_arguments)]
    fn from_arrays(
        py: Python<'_>,
        positions: PyReadonlyArray2<'_, f32>,
        keyframes: PyReadonlyArray2<'_, f32>,
        keyframe_node: PyReadonlyArray1<'_, u32>,
        keyframe_frame: PyReadonlyArray1<'_, u32>,
        objects: PyReadonlyArray2<'_, f32>,
        object_node: PyReadonlyArray1<'_, u32>,
        object_category: PyReadonlyArray1<'_, u32>,
        edges: PyReadonlyArray2<'_, u32>,
        edge_lengths: PyReadonlyArray1<'_, f32>,
        spacing: f32,
        radius: f32,
        keyframes_per_node: &Bound<'_, PyAny>,
        keyframe_pool: &Bound<'_, PyAny>,
        object_tau: f32,
        top_k: &Bound<'_, PyAny>,
        metadata: BTreeMap<String, String>,
    ) -> PyResult<Self> {
        let config = build_config(spacing, radius, keyframes_per_node, keyframe_pool, object_tau, top_k)?;
        check_width(&positions, 3, "positions", "N, 3")?;
        check_width(&edges, 2, "edges", "E, 2")?;
        let edge_values = slice(&edges, "edges")?;
        let mut edge_pairs: Vec<[u32; 2]> = try_with_capacity(edge_values.len() / 2, "edges").py()?;
        edge_pairs.extend(edge_values.chunks_exact(2).map(|e| [e[0], e[1]]));
        let arrays = GraphArrays {
            dim: width(&keyframes),
            positions: copy(&positions, "positions")?,
            keyframes: copy(&keyframes, "keyframes")?,
            keyframe_node: copy(&keyframe_node, "keyframe_node")?,
            keyframe_frame: copy(&keyframe_frame, "keyframe_frame")?,
            objects: copy(&objects, "objects")?,
            object_node: copy(&object_node, "object_node")?,
            object_category: copy(&object_category, "object_category")?,
            edge_blocked: try_filled(edge_pairs.len(), false, "edges").py()?,
            edges: edge_pairs,
            edge_lengths: copy(&edge_lengths, "edge_lengths")?,
        };
        let graph = py.detach(|| SmgGraph::from_arrays(arrays, config, metadata)).py()?;
        Ok(Self::wrap(graph))
    }

    /// Sum of the keyframe buffer: reads the same bytes a retrieval reads (the benchmark's bandwidth reference).
    fn keyframe_sum(&self, py: Python<'_>) -> f32 {
        let keyframes = &self.graph.arrays().keyframes;
        py.detach(|| smg_core::kernels::sum(keyframes))
    }

    /// Scores one query; returns (best node, its score, nodes, keyframe scores, object scores, final scores), best
    /// first, the first two as Python numbers so the caller indexes no array. `object_category` may be uint32 or
    /// int64 (numpy's default integer, range-checked here while it is copied, so `mgnav.smg` needs no conversion
    /// pass of its own).
    #[pyo3(signature = (embedding, object_category=None, object_embedding=None, mode="hybrid", top_k=None))]
    fn localize<'py>(
        &mut self,
        py: Python<'py>,
        embedding: PyReadonlyArray1<'_, f32>,
        object_category: Option<Bound<'py, PyAny>>,
        object_embedding: Option<PyReadonlyArray2<'_, f32>>,
        mode: &str,
        top_k: Option<Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, pyo3::types::PyTuple>> {
        let mode: Mode = mode.parse().py()?;
        let top_k = opt_usize_arg(top_k.as_ref(), "top_k", 1)?;
        query_categories(object_category.as_ref(), &mut self.categories)?;
        let objects: &[f32] = match &object_embedding {
            Some(e) => slice(e, "object embeddings")?,
            None => &[],
        };
        let query =
            Query { embedding: slice(&embedding, "embedding")?, object_categories: &self.categories, object_embeddings: objects };
        let k = self.top_k(top_k);
        self.retriever.localize_into(&self.graph, &query, mode, k, &mut self.candidates).py()?;
        let c = &self.candidates;
        let best = c.first().ok_or_else(|| invalid("internal error: retrieval returned no candidate"))?;
        // Copied straight into new arrays (`from_iter`), not through an owned Vec per column.
        (
            best.node,
            best.score as f64,
            PyArray1::from_iter(py, c.iter().map(|c| c.node as i64)),
            PyArray1::from_iter(py, c.iter().map(|c| c.keyframe)),
            PyArray1::from_iter(py, c.iter().map(|c| c.object)),
            PyArray1::from_iter(py, c.iter().map(|c| c.score)),
        )
            .into_pyobject(py)
    }

    /// Scores B queries at once. `object_count[b]` object rows of query b follow those of query b - 1 in
    /// `object_category` / `object_embedding`. Returns four (B, k) arrays like `localize`.
    #[pyo3(signature = (embeddings, object_count=None, object_category=None, object_embedding=None, mode="hybrid", top_k=None))]
    #[allow(clippy::too_many_arguments)]
    fn localize_batch<'py>(
        &self,
        py: Python<'py>,
        embeddings: PyReadonlyArray2<'_, f32>,
        object_count: Option<PyReadonlyArray1<'_, u32>>,
        object_category: Option<PyReadonlyArray1<'_, u32>>,
        object_embedding: Option<PyReadonlyArray2<'_, f32>>,
        mode: &str,
        top_k: Option<Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, pyo3::types::PyTuple>> {
        let mode: Mode = mode.parse().py()?;
        let top_k = opt_usize_arg(top_k.as_ref(), "top_k", 1)?;
        let (b, c) = (embeddings.shape()[0], embeddings.shape()[1]);
        let emb = slice(&embeddings, "embeddings")?;
        let counts: Vec<usize> = match &object_count {
            Some(n) => slice(n, "object counts")?.iter().map(|&x| x as usize).collect(),
            None => vec![0; b],
        };
        let categories: &[u32] = match &object_category {
            Some(x) => slice(x, "object categories")?,
            None => &[],
        };
        let objects: &[f32] = match &object_embedding {
            Some(x) => slice(x, "object embeddings")?,
            None => &[],
        };
        if counts.len() != b || counts.iter().sum::<usize>() != categories.len() || objects.len() != categories.len() * c {
            return Err(invalid(format!(
                "object rows do not add up: {} counts for {b} queries summing to {}, {} categories, {} embedding values \
                 (expected one count per query, one category per row, {c} values per row)",
                counts.len(),
                counts.iter().sum::<usize>(),
                categories.len(),
                objects.len()
            )));
        }
        let mut queries = Vec::with_capacity(b);
        let mut start = 0usize;
        for (i, &count) in counts.iter().enumerate() {
            queries.push(Query {
                embedding: &emb[i * c..(i + 1) * c],
                object_categories: &categories[start..start + count],
                object_embeddings: &objects[start * c..(start + count) * c],
            });
            start += count;
        }
        let k = self.top_k(top_k).min(self.graph.num_nodes());
        let graph = &self.graph;
        let results = py.detach(|| localize_batch(graph, &queries, mode, k)).py()?;
        let mut all: Columns = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for r in &results {
            let (n, kf, ob, sc) = columns(r);
            all.0.extend(n);
            all.1.extend(kf);
            all.2.extend(ob);
            all.3.extend(sc);
        }
        (array2(py, b, k, all.0)?, array2(py, b, k, all.1)?, array2(py, b, k, all.2)?, array2(py, b, k, all.3)?)
            .into_pyobject(py)
    }

    /// A* node path from `start` to `goal`, both included.
    fn plan(&mut self, py: Python<'_>, start: &Bound<'_, PyAny>, goal: &Bound<'_, PyAny>) -> PyResult<Vec<usize>> {
        let (start, goal) = (usize_arg(start, "start", 0)?, usize_arg(goal, "goal", 0)?);
        let (graph, planner) = (&self.graph, &mut self.planner);
        if graph.num_nodes() > DETACH_PLAN_NODES {
            py.detach(|| planner.astar(graph, start, goal)).py()
        } else {
            planner.astar(graph, start, goal).py()
        }
    }

    /// Dijkstra node path (the reference A* is tested against).
    fn dijkstra(&mut self, py: Python<'_>, start: &Bound<'_, PyAny>, goal: &Bound<'_, PyAny>) -> PyResult<Vec<usize>> {
        let (start, goal) = (usize_arg(start, "start", 0)?, usize_arg(goal, "goal", 0)?);
        let (graph, planner) = (&self.graph, &mut self.planner);
        py.detach(|| planner.dijkstra(graph, start, goal)).py()
    }

    fn path_length(&self, path: &Bound<'_, PyAny>) -> PyResult<f64> {
        let path = usize_list(path, "path")?;
        self.graph.path_length(&path).py()
    }

    fn block_edge(&mut self, a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>) -> PyResult<()> {
        let (a, b) = (usize_arg(a, "a", 0)?, usize_arg(b, "b", 0)?);
        self.graph.set_blocked(a, b, true).py()
    }

    fn unblock_edge(&mut self, a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>) -> PyResult<()> {
        let (a, b) = (usize_arg(a, "a", 0)?, usize_arg(b, "b", 0)?);
        self.graph.set_blocked(a, b, false).py()
    }

    fn blocked_edges(&self) -> Vec<(u32, u32)> {
        self.graph.blocked_edges().into_iter().map(|[a, b]| (a, b)).collect()
    }

    fn nearest_node(&self, x: f32, y: f32, z: f32) -> PyResult<usize> {
        self.graph.nearest_node([x, y, z]).py()
    }

    fn neighbors(&self, node: &Bound<'_, PyAny>) -> PyResult<Vec<usize>> {
        let node = usize_arg(node, "node", 0)?;
        self.graph.neighbors(node).py()
    }

    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let graph = &self.graph;
        py.detach(|| io::save(graph, &path)).py()
    }

    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let graph = py.detach(|| io::load(&path)).py()?;
        Ok(Self::wrap(graph))
    }

    /// The graph file's bytes (for pickling and sending to worker processes).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyBytes>> {
        let graph = &self.graph;
        let bytes = py.detach(|| io::to_bytes(graph)).py()?;
        Ok(pyo3::types::PyBytes::new(py, &bytes))
    }

    #[staticmethod]
    fn from_bytes(py: Python<'_>, data: &[u8]) -> PyResult<Self> {
        let graph = py.detach(|| io::from_bytes(data)).py()?;
        Ok(Self::wrap(graph))
    }

    #[getter]
    fn num_nodes(&self) -> usize {
        self.graph.num_nodes()
    }
    #[getter]
    fn num_edges(&self) -> usize {
        self.graph.num_edges()
    }
    #[getter]
    fn dim(&self) -> usize {
        self.graph.dim()
    }
    #[getter]
    fn bytes_per_node(&self) -> f64 {
        self.graph.bytes_per_node()
    }
    #[getter]
    fn metadata(&self) -> BTreeMap<String, String> {
        self.graph.metadata().clone()
    }
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = self.graph.config();
        let d = PyDict::new(py);
        d.set_item("spacing", c.spacing)?;
        d.set_item("radius", c.radius)?;
        d.set_item("keyframes", c.keyframes)?;
        d.set_item("keyframe_pool", c.keyframe_pool)?;
        d.set_item("object_tau", c.object_tau)?;
        d.set_item("top_k", c.top_k)?;
        Ok(d)
    }
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        array2(py, self.graph.num_nodes(), 3, self.graph.arrays().positions.clone())
    }
    #[getter]
    fn edges<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<i64>>> {
        let e = &self.graph.arrays().edges;
        array2(py, e.len(), 2, e.iter().flatten().map(|&v| v as i64).collect())
    }
    #[getter]
    fn edge_lengths<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        self.graph.arrays().edge_lengths.clone().into_pyarray(py)
    }
    #[getter]
    fn keyframes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let a = self.graph.arrays();
        array2(py, a.keyframe_node.len(), a.dim, a.keyframes.clone())
    }
    #[getter]
    fn keyframe_node<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        ids(py, self.graph.arrays().keyframe_node.iter().copied())
    }
    #[getter]
    fn keyframe_frame<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        ids(py, self.graph.arrays().keyframe_frame.iter().copied())
    }
    #[getter]
    fn objects<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let a = self.graph.arrays();
        array2(py, a.object_node.len(), a.dim, a.objects.clone())
    }
    #[getter]
    fn object_node<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        ids(py, self.graph.arrays().object_node.iter().copied())
    }
    #[getter]
    fn object_category<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        ids(py, self.graph.arrays().object_category.iter().copied())
    }
}

/// Format facts Python needs (to tell a foreign safetensors file from a graph file in messages).
fn format_info(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("GRAPH_FORMAT_NAME", io::FORMAT_NAME)?;
    m.add("GRAPH_FORMAT_VERSION", io::FORMAT_VERSION)?;
    m.add("QUATERNION_TOLERANCE", smg_core::build::QUATERNION_TOLERANCE)?;
    Ok(())
}

/// Farthest-point sampling of positions (T,3) at `spacing`, seeded with frame 0; the chosen frame indices.
#[pyfunction]
fn farthest_point_sampling(py: Python<'_>, positions: PyReadonlyArray2<'_, f32>, spacing: f32) -> PyResult<Vec<usize>> {
    check_width(&positions, 3, "positions", "T, 3")?;
    let p = slice(&positions, "positions")?;
    if let Some(bad) = p.iter().find(|v| !v.is_finite()) {
        return Err(invalid(format!("positions must be finite, got {bad}")));
    }
    py.detach(|| smg_core::build::farthest_point_sampling(p, spacing)).py()
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyGraph>()?;
    m.add_function(wrap_pyfunction!(farthest_point_sampling, m)?)?;
    format_info(m)
}
