//! Hybrid image-to-node retrieval (paper section 3.3.1).
//!
//! - **Keyframe score** of a node: the highest cosine between the query's CLS embedding and the node's keyframes.
//! - **Object score** of a node: the mean, over the query's objects, of the highest cosine against the node's
//!   objects of the same category (0 for a category the node lacks).
//! - **Hybrid** (the paper): keep the `top_k` nodes by keyframe score, score = mean of keyframe and object
//!   scores. A query without objects has object score 0 everywhere, and its score is the keyframe score alone
//!   (not halved), so confidence thresholds mean the same with and without objects.
//! - **Keyframe**: score = keyframe score. **Object**: object score over *all* nodes, ties broken by keyframe
//!   score (a query without objects therefore ranks by keyframe score, with score 0).
//!
//! Candidates come back best first with all three scores; ties go to the lower node id. Embeddings are stored
//! unit-norm, so a cosine is one dot product; the query is normalised into a reused scratch buffer, and the
//! single-query path does not allocate once its buffers have grown. A batch scores the keyframes in
//! cache-sized blocks against every query (the graph is read once per block, not once per query) with the same
//! dot-product kernel, so its results are bit-identical to one-by-one calls.

use std::cmp::Ordering;

use crate::error::Result;
use crate::graph::{row_norm, SmgGraph};
use crate::invalid;

/// Which scores decide the retrieved node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Hybrid,
    Keyframe,
    Object,
}

impl std::str::FromStr for Mode {
    type Err = crate::CoreError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "hybrid" => Ok(Self::Hybrid),
            "keyframe" => Ok(Self::Keyframe),
            "object" => Ok(Self::Object),
            other => Err(invalid!("mode must be one of 'hybrid', 'keyframe', 'object', got {other:?}")),
        }
    }
}

/// One retrieval query: a CLS embedding `(C,)` and optional objects (`categories (Q,)`, `embeddings (Q, C)`).
#[derive(Debug, Clone, Copy)]
pub struct Query<'a> {
    pub embedding: &'a [f32],
    pub object_categories: &'a [u32],
    pub object_embeddings: &'a [f32],
}

impl<'a> Query<'a> {
    pub fn image(embedding: &'a [f32]) -> Self {
        Self { embedding, object_categories: &[], object_embeddings: &[] }
    }
}

/// A scored node. `score` is the final score of the mode used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    pub node: u32,
    pub keyframe: f32,
    pub object: f32,
    pub score: f32,
}

/// Reusable scratch buffers for retrieval on one graph (or several of the same size).
#[derive(Debug, Default, Clone)]
pub struct Retriever {
    query: Vec<f32>,
    objects: Vec<f32>,
    node_keyframe: Vec<f32>,
    node_object: Vec<f32>,
    order: Vec<u32>,
}

impl Retriever {
    pub fn new() -> Self {
        Self::default()
    }

    /// Scores `query` on `graph`; writes the best `top_k` candidates, best first, into `out` (cleared first).
    pub fn localize_into(
        &mut self,
        graph: &SmgGraph,
        query: &Query<'_>,
        mode: Mode,
        top_k: usize,
        out: &mut Vec<Candidate>,
    ) -> Result<()> {
        let q = prepare(graph, query, top_k, &mut self.query, &mut self.objects)?;
        let n = graph.num_nodes();
        self.node_keyframe.clear();
        self.node_keyframe.resize(n, f32::NEG_INFINITY);
        keyframe_scores(graph, &self.query, &mut self.node_keyframe);
        rank(graph, &self.node_keyframe, &q, &self.objects, mode, top_k, &mut self.order, &mut self.node_object, out);
        Ok(())
    }

    /// Convenience form of [`Retriever::localize_into`] that returns a fresh vector.
    pub fn localize(&mut self, graph: &SmgGraph, query: &Query<'_>, mode: Mode, top_k: usize) -> Result<Vec<Candidate>> {
        let mut out = Vec::with_capacity(top_k);
        self.localize_into(graph, query, mode, top_k, &mut out)?;
        Ok(out)
    }
}

/// Number of keyframe rows scored against every query of a batch before moving on (~400 KB at C = 384, an L2's
/// worth).
const BATCH_BLOCK_ROWS: usize = 256;
/// Bytes of queries scored against one keyframe row while it sits in L1 (half a 48 KB L1).
const BATCH_GROUP_BYTES: usize = 24 * 1024;
/// Queries scored together in a batch: bounds the per-node score table to `BATCH_QUERIES * N` floats.
const BATCH_QUERIES: usize = 64;

/// Scores many queries; equal, candidate for candidate, to calling [`Retriever::localize`] on each.
pub fn localize_batch(graph: &SmgGraph, queries: &[Query<'_>], mode: Mode, top_k: usize) -> Result<Vec<Vec<Candidate>>> {
    let n = graph.num_nodes();
    let dim = graph.dim();
    let mut results = Vec::with_capacity(queries.len());
    let mut scratch = Retriever::new();
    let (mut unit, mut objects) = (Vec::new(), Vec::new());
    for chunk in queries.chunks(BATCH_QUERIES) {
        let mut prepared = Vec::with_capacity(chunk.len());
        let mut units = vec![0.0f32; chunk.len() * dim];
        let mut object_rows: Vec<Vec<f32>> = Vec::with_capacity(chunk.len());
        for (b, query) in chunk.iter().enumerate() {
            let index = results.len() + b;
            let q = prepare(graph, query, top_k, &mut unit, &mut objects)
                .map_err(|e| invalid!("query {index}: {e}"))?;
            units[b * dim..(b + 1) * dim].copy_from_slice(&unit);
            object_rows.push(objects.clone());
            prepared.push(q);
        }
        let mut table = vec![f32::NEG_INFINITY; chunk.len() * n];
        batch_keyframe_scores(graph, &units, &mut table);
        for (b, q) in prepared.iter().enumerate() {
            let mut out = Vec::with_capacity(top_k);
            rank(
                graph,
                &table[b * n..(b + 1) * n],
                q,
                &object_rows[b],
                mode,
                top_k,
                &mut scratch.order,
                &mut scratch.node_object,
                &mut out,
            );
            results.push(out);
        }
    }
    Ok(results)
}

/// What `prepare` learned about a query besides its normalised buffers.
struct Prepared<'a> {
    categories: &'a [u32],
}

/// Validates a query and writes its unit embedding into `unit` and its unit object rows into `objects`.
fn prepare<'q>(
    graph: &SmgGraph,
    query: &Query<'q>,
    top_k: usize,
    unit: &mut Vec<f32>,
    objects: &mut Vec<f32>,
) -> Result<Prepared<'q>> {
    let dim = graph.dim();
    if top_k == 0 {
        return Err(invalid!("top_k must be at least 1, got 0"));
    }
    if query.embedding.len() != dim {
        return Err(invalid!(
            "embedding has width {}, but the graph's embeddings have width {dim} (was it built with another encoder?)",
            query.embedding.len()
        ));
    }
    let q = query.object_categories.len();
    if query.object_embeddings.len() != q * dim {
        return Err(invalid!(
            "object embeddings must be (Q, C) = ({q}, {dim}) for {q} object categories, got {} values",
            query.object_embeddings.len()
        ));
    }
    let norm = row_norm(query.embedding, "embedding", 0)?;
    unit.clear();
    unit.extend(query.embedding.iter().map(|v| (*v as f64 / norm) as f32));
    objects.clear();
    for (i, row) in query.object_embeddings.chunks_exact(dim).enumerate() {
        let norm = row_norm(row, "object embeddings", i)?;
        objects.extend(row.iter().map(|v| (*v as f64 / norm) as f32));
    }
    Ok(Prepared { categories: query.object_categories })
}

/// Highest keyframe cosine per node, into `node_scores` (pre-filled with -inf).
fn keyframe_scores(graph: &SmgGraph, unit: &[f32], node_scores: &mut [f32]) {
    let a = graph.arrays();
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx2_fma() {
            // SAFETY: the CPU supports the features the scan is compiled for (checked just above).
            unsafe { x86::max_scores(&a.keyframes, &a.keyframe_node, a.dim, unit, node_scores) };
            return;
        }
    }
    max_scores(dot, &a.keyframes, &a.keyframe_node, a.dim, unit, node_scores);
}

/// `scores[node[r]] = max(scores[node[r]], rows[r] . unit)` over all rows `r`.
#[inline(always)]
fn max_scores(dot: impl Fn(&[f32], &[f32]) -> f32, rows: &[f32], node: &[u32], dim: usize, unit: &[f32], scores: &mut [f32]) {
    for (row, &n) in rows.chunks_exact(dim).zip(node) {
        let slot = &mut scores[n as usize];
        *slot = slot.max(dot(row, unit));
    }
}

/// Like [`keyframe_scores`] for `B` queries at once (`units` is `(B, C)`, `table` is `(B, N)`). Keyframes go by
/// blocks that stay in L2 and queries by groups that stay in L1, so each keyframe row is fetched from memory once
/// per batch and from L2 once per query group.
fn batch_keyframe_scores(graph: &SmgGraph, units: &[f32], table: &mut [f32]) {
    let a = graph.arrays();
    let (dim, n) = (a.dim, graph.num_nodes());
    let rows = a.keyframe_node.len();
    let group = (BATCH_GROUP_BYTES / (4 * dim)).max(1);
    for start in (0..rows).step_by(BATCH_BLOCK_ROWS) {
        let end = (start + BATCH_BLOCK_ROWS).min(rows);
        for (g, queries) in units.chunks(group * dim).enumerate() {
            let (rows_block, nodes_block) = (&a.keyframes[start * dim..end * dim], &a.keyframe_node[start..end]);
            let first = g * group * n;
            let scores = &mut table[first..first + (queries.len() / dim) * n];
            #[cfg(target_arch = "x86_64")]
            {
                if has_avx2_fma() {
                    // SAFETY: the CPU supports the features the block scan is compiled for (checked just above).
                    unsafe { x86::block_max_scores(rows_block, nodes_block, dim, queries, n, scores) };
                    continue;
                }
            }
            block_max_scores(dot, rows_block, nodes_block, dim, queries, n, scores);
        }
    }
}

/// [`max_scores`] for a group of queries (`queries` is `(G, C)`, `scores` is `(G, N)`), row by row so each row
/// is scored against the whole group while it sits in L1.
#[inline(always)]
fn block_max_scores(
    dot: impl Fn(&[f32], &[f32]) -> f32,
    rows: &[f32],
    node: &[u32],
    dim: usize,
    queries: &[f32],
    n: usize,
    scores: &mut [f32],
) {
    for (row, &v) in rows.chunks_exact(dim).zip(node) {
        for (i, unit) in queries.chunks_exact(dim).enumerate() {
            let slot = &mut scores[i * n + v as usize];
            *slot = slot.max(dot(row, unit));
        }
    }
}

#[cfg(target_arch = "x86_64")]
fn has_avx2_fma() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

/// Object score of one node: mean over query objects of the best same-category cosine (0 if none).
fn object_score(graph: &SmgGraph, node: usize, categories: &[u32], query_objects: &[f32]) -> f32 {
    if categories.is_empty() {
        return 0.0;
    }
    let a = graph.arrays();
    let dim = a.dim;
    let offsets = graph.object_offsets();
    let (lo, hi) = (offsets[node], offsets[node + 1]);
    let mut total = 0.0f32;
    for (&category, q) in categories.iter().zip(query_objects.chunks_exact(dim)) {
        let mut best: Option<f32> = None;
        for j in lo..hi {
            if a.object_category[j] == category {
                let s = dot(&a.objects[j * dim..(j + 1) * dim], q);
                best = Some(best.map_or(s, |b| b.max(s)));
            }
        }
        total += best.unwrap_or(0.0);
    }
    total / categories.len() as f32
}

/// Descending by `primary`, then by `secondary`, then ascending node id: a total order, so results are
/// deterministic.
fn by_scores<'a>(primary: &'a [f32], secondary: Option<&'a [f32]>) -> impl Fn(&u32, &u32) -> Ordering + 'a {
    move |&x, &y| {
        let (x, y) = (x as usize, y as usize);
        primary[y]
            .total_cmp(&primary[x])
            .then_with(|| secondary.map_or(Ordering::Equal, |s| s[y].total_cmp(&s[x])))
            .then(x.cmp(&y))
    }
}

/// Indices of the best `k` entries of `order` under `cmp`, sorted, left in `order[..k]`.
fn top_k_in_place(order: &mut Vec<u32>, n: usize, k: usize, cmp: impl Fn(&u32, &u32) -> Ordering) -> usize {
    order.clear();
    order.extend(0..n as u32);
    let k = k.min(n);
    if k < n {
        order.select_nth_unstable_by(k - 1, &cmp);
    }
    order[..k].sort_unstable_by(&cmp);
    k
}

#[allow(clippy::too_many_arguments)]
fn rank(
    graph: &SmgGraph,
    node_keyframe: &[f32],
    q: &Prepared<'_>,
    query_objects: &[f32],
    mode: Mode,
    top_k: usize,
    order: &mut Vec<u32>,
    node_object: &mut Vec<f32>,
    out: &mut Vec<Candidate>,
) {
    let n = graph.num_nodes();
    out.clear();
    let has_objects = !q.categories.is_empty();
    match mode {
        Mode::Hybrid | Mode::Keyframe => {
            let k = top_k_in_place(order, n, top_k, by_scores(node_keyframe, None));
            for &node in &order[..k] {
                let kf = node_keyframe[node as usize];
                let obj = object_score(graph, node as usize, q.categories, query_objects);
                let score = if mode == Mode::Hybrid && has_objects { 0.5 * (kf + obj) } else { kf };
                out.push(Candidate { node, keyframe: kf, object: obj, score });
            }
            out.sort_by(|a, b| {
                b.score.total_cmp(&a.score).then(b.keyframe.total_cmp(&a.keyframe)).then(a.node.cmp(&b.node))
            });
        }
        Mode::Object => {
            node_object.clear();
            node_object.extend((0..n).map(|node| object_score(graph, node, q.categories, query_objects)));
            let k = top_k_in_place(order, n, top_k, by_scores(node_object, Some(node_keyframe)));
            for &node in &order[..k] {
                let (kf, obj) = (node_keyframe[node as usize], node_object[node as usize]);
                out.push(Candidate { node, keyframe: kf, object: obj, score: obj });
            }
        }
    }
}

/// Dot product of two equal-length rows: the one kernel every score uses, so batch and single queries agree bit
/// for bit. Dispatches at run time to an AVX2 + FMA kernel where the CPU has it (every x86-64 CPU since 2013).
#[inline]
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    debug_assert_eq!(a.len(), b.len());
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx2_fma() {
            // SAFETY: the CPU supports the features the kernel is compiled for (checked just above).
            return unsafe { x86::dot(a, b) };
        }
    }
    portable::dot(a, b)
}

/// Sum of a buffer, structured like [`dot`]: the memory-bandwidth reference the benchmarks compare a retrieval
/// over the same bytes with.
pub fn sum(a: &[f32]) -> f32 {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { x86::sum(a) };
        }
    }
    portable::sum(a)
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    /// The scans with the kernel inlined (one feature check per scan, not per row); same arithmetic as `dot`.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn max_scores(rows: &[f32], node: &[u32], dim: usize, unit: &[f32], scores: &mut [f32]) {
        for (row, &n) in rows.chunks_exact(dim).zip(node) {
            let slot = &mut scores[n as usize];
            *slot = slot.max(dot(row, unit));
        }
    }

    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn block_max_scores(rows: &[f32], node: &[u32], dim: usize, queries: &[f32], n: usize, scores: &mut [f32]) {
        for (row, &v) in rows.chunks_exact(dim).zip(node) {
            for (i, unit) in queries.chunks_exact(dim).enumerate() {
                let slot = &mut scores[i * n + v as usize];
                *slot = slot.max(dot(row, unit));
            }
        }
    }

    /// Four independent 8-wide accumulators hide the FMA latency.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn dot(a: &[f32], b: &[f32]) -> f32 {
        let n = a.len().min(b.len());
        let (pa, pb) = (a.as_ptr(), b.as_ptr());
        let mut acc = [_mm256_setzero_ps(); 4];
        let mut i = 0;
        while i + 32 <= n {
            for (k, slot) in acc.iter_mut().enumerate() {
                let x = _mm256_loadu_ps(pa.add(i + 8 * k));
                let y = _mm256_loadu_ps(pb.add(i + 8 * k));
                *slot = _mm256_fmadd_ps(x, y, *slot);
            }
            i += 32;
        }
        while i + 8 <= n {
            acc[0] = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(i)), _mm256_loadu_ps(pb.add(i)), acc[0]);
            i += 8;
        }
        let mut tail = 0.0f32;
        while i < n {
            tail += *pa.add(i) * *pb.add(i);
            i += 1;
        }
        horizontal(_mm256_add_ps(_mm256_add_ps(acc[0], acc[1]), _mm256_add_ps(acc[2], acc[3]))) + tail
    }

    #[target_feature(enable = "avx2")]
    pub unsafe fn sum(a: &[f32]) -> f32 {
        let p = a.as_ptr();
        let mut acc = [_mm256_setzero_ps(); 4];
        let mut i = 0;
        while i + 32 <= a.len() {
            for (k, slot) in acc.iter_mut().enumerate() {
                *slot = _mm256_add_ps(*slot, _mm256_loadu_ps(p.add(i + 8 * k)));
            }
            i += 32;
        }
        let tail: f32 = a[i..].iter().sum();
        horizontal(_mm256_add_ps(_mm256_add_ps(acc[0], acc[1]), _mm256_add_ps(acc[2], acc[3]))) + tail
    }

    #[target_feature(enable = "avx2")]
    unsafe fn horizontal(v: __m256) -> f32 {
        let lanes: [f32; 8] = std::mem::transmute(v);
        ((lanes[0] + lanes[4]) + (lanes[1] + lanes[5])) + ((lanes[2] + lanes[6]) + (lanes[3] + lanes[7]))
    }
}

/// The fallback kernels: fixed-size partial sums the compiler vectorises for the baseline target.
mod portable {
    const LANES: usize = 16;

    pub fn dot(a: &[f32], b: &[f32]) -> f32 {
        let mut acc = [0.0f32; LANES];
        let (ca, cb) = (a.chunks_exact(LANES), b.chunks_exact(LANES));
        let tail: f32 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
        for (x, y) in ca.zip(cb) {
            for i in 0..LANES {
                acc[i] += x[i] * y[i];
            }
        }
        acc.iter().sum::<f32>() + tail
    }

    pub fn sum(a: &[f32]) -> f32 {
        let mut acc = [0.0f32; LANES];
        let chunks = a.chunks_exact(LANES);
        let tail: f32 = chunks.remainder().iter().sum();
        for x in chunks {
            for i in 0..LANES {
                acc[i] += x[i];
            }
        }
        acc.iter().sum::<f32>() + tail
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::build::BuildConfig;
    use crate::graph::GraphArrays;
    use std::collections::BTreeMap;

    /// Three nodes; node 1 has two keyframes; objects of categories 1 and 2.
    fn small() -> SmgGraph {
        let arrays = GraphArrays {
            dim: 2,
            positions: vec![0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0],
            keyframes: vec![1.0, 0.0, 0.0, 1.0, 0.7, 0.7, -1.0, 0.0],
            keyframe_node: vec![0, 1, 1, 2],
            keyframe_frame: vec![0, 1, 2, 3],
            objects: vec![1.0, 0.0, 0.0, 1.0, 1.0, 0.0],
            object_node: vec![0, 1, 2],
            object_category: vec![1, 2, 1],
            edges: vec![[0, 1], [1, 2]],
            edge_lengths: vec![1.0, 1.0],
            edge_blocked: vec![false; 2],
        };
        SmgGraph::from_arrays(arrays, BuildConfig::default(), BTreeMap::new()).unwrap()
    }

    #[test]
    fn keyframe_mode_takes_the_best_keyframe_of_a_node() {
        let g = small();
        let c = Retriever::new().localize(&g, &Query::image(&[0.6, 0.8]), Mode::Keyframe, 3).unwrap();
        assert_eq!(c[0].node, 1);
        assert!((c[0].keyframe - 1.4 * std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-3);
        assert_eq!(c.iter().map(|c| c.node).collect::<Vec<_>>(), vec![1, 0, 2]);
    }

    #[test]
    fn objects_can_overturn_the_keyframe_ranking() {
        let g = small();
        // Keyframes favour node 1 slightly over node 0; a category-1 object matching node 0 decides.
        let q = Query { embedding: &[0.8, 0.6], object_categories: &[1], object_embeddings: &[1.0, 0.0] };
        let c = Retriever::new().localize(&g, &q, Mode::Hybrid, 2).unwrap();
        assert_eq!(c[0].node, 0);
        assert!((c[0].object - 1.0).abs() < 1e-6);
        assert_eq!(c[1].object, 0.0); // node 1 has no category-1 object
        let only_keyframes = Retriever::new().localize(&g, &q, Mode::Keyframe, 2).unwrap();
        assert_eq!(only_keyframes[0].node, 1);
    }

    #[test]
    fn without_objects_hybrid_equals_keyframe() {
        let g = small();
        let q = Query::image(&[0.3, -0.9]);
        let mut r = Retriever::new();
        assert_eq!(r.localize(&g, &q, Mode::Hybrid, 3).unwrap(), r.localize(&g, &q, Mode::Keyframe, 3).unwrap());
    }

    #[test]
    fn bad_queries_are_errors() {
        let g = small();
        let mut r = Retriever::new();
        assert!(r.localize(&g, &Query::image(&[1.0, 0.0, 0.0]), Mode::Hybrid, 3).is_err());
        assert!(r.localize(&g, &Query::image(&[0.0, 0.0]), Mode::Hybrid, 3).is_err());
        assert!(r.localize(&g, &Query::image(&[f32::NAN, 1.0]), Mode::Hybrid, 3).is_err());
        assert!(r.localize(&g, &Query::image(&[1.0, 0.0]), Mode::Hybrid, 0).is_err());
        assert!("bogus".parse::<Mode>().is_err());
    }

    #[test]
    fn kernels_match_naive() {
        for n in [0usize, 1, 7, 8, 31, 32, 33, 389] {
            let a: Vec<f32> = (0..n).map(|i| (i as f32 * 0.37).sin()).collect();
            let b: Vec<f32> = (0..n).map(|i| (i as f32 * 0.11).cos()).collect();
            let naive: f64 = a.iter().zip(&b).map(|(x, y)| *x as f64 * *y as f64).sum();
            assert!((dot(&a, &b) as f64 - naive).abs() < 1e-4, "dot, n = {n}");
            assert!((portable::dot(&a, &b) as f64 - naive).abs() < 1e-4, "portable dot, n = {n}");
            let total: f64 = a.iter().map(|x| *x as f64).sum();
            assert!((sum(&a) as f64 - total).abs() < 1e-4 && (portable::sum(&a) as f64 - total).abs() < 1e-4);
        }
    }
}
