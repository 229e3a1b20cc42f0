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
//! single-query path does not allocate once its buffers have grown.
//!
//! Hybrid and Keyframe only read the keyframe scores of the `top_k` nodes by keyframe score, so they first
//! score an 8-bit copy of the keyframes (the graph's [`KeyframeCodes`], a quarter of the bytes) with a rigorous
//! bound on each row's error, and compute exact f32 scores only for the nodes that can still make the `top_k`
//! (see "coarse pass" below). Every score in a Candidate is the exact f32 value, and candidates, scores and
//! order are bit-identical to scoring every keyframe exactly, which Object mode (whose keyframe tie-breaks
//! span all nodes) and `top_k >= N` still do. A batch runs the same passes with the codes (or, for the exact
//! scan, the keyframes) in cache-sized blocks against every query, so the graph is read once per block, not
//! once per query, and its results are bit-identical to one-by-one calls.

use std::cmp::Ordering;

use crate::codes::QueryCode;
use crate::error::Result;
use crate::graph::SmgGraph;
use crate::invalid;
use crate::kernels::{block_max_scores, dot, fmax, max_scores, scale_row, sums_of_squares, CodeKernel};
use crate::rows::row_norm;
#[cfg(target_arch = "x86_64")]
use crate::kernels::has_avx2_fma;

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
    coarse: Coarse,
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
        // Object mode may need every node's keyframe score (tie-breaks over all nodes): exact scan. The other
        // modes only read the top_k nodes by keyframe score, which the coarse pass finds without the f32 scan.
        let pruned = mode != Mode::Object
            && top_k < n
            && pruned_keyframe_scores(graph, &self.query, top_k, &mut self.coarse, &mut self.node_keyframe, &mut self.order);
        if !pruned {
            keyframe_scores(graph, &self.query, &mut self.node_keyframe);
            all_nodes(&mut self.order, n);
        }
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

/// Number of keyframe rows scored against every query of a batch before moving on (~400 KB of f32 at C = 384,
/// an L2's worth; 100 KB of codes).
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
    let (mut unit, mut objects, mut candidates) = (Vec::new(), Vec::new(), Vec::new());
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
        // As in `localize_into`: the coarse pass where only the top_k by keyframe score matter.
        let pruned = mode != Mode::Object
            && top_k < n
            && batch_pruned_keyframe_scores(graph, &units, top_k, &mut table, &mut candidates);
        if !pruned {
            batch_keyframe_scores(graph, &units, &mut table);
        }
        for (b, q) in prepared.iter().enumerate() {
            let mut out = Vec::with_capacity(top_k);
            if pruned {
                scratch.order.clear();
                scratch.order.extend_from_slice(&candidates[b]);
            } else {
                all_nodes(&mut scratch.order, n);
            }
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
    unit.clear();
    objects.clear();
    // Row 0 is the query, rows 1.. its objects; 8, 4, 2 or 1 at a time (no padding rows), so their sums of
    // squares run side by side.
    let total = 1 + q;
    let row = |j: usize| if j == 0 { query.embedding } else { &query.object_embeddings[(j - 1) * dim..j * dim] };
    let mut first = 0;
    while first < total {
        let (size, squares) = match total - first {
            8.. => (8, sums_of_squares::<8>(std::array::from_fn(|k| row(first + k)), dim)),
            4..=7 => (4, widen(sums_of_squares::<4>(std::array::from_fn(|k| row(first + k)), dim))),
            2 | 3 => (2, widen(sums_of_squares::<2>(std::array::from_fn(|k| row(first + k)), dim))),
            _ => (1, widen(sums_of_squares::<1>([row(first)], dim))),
        };
        let group = first..first + size;
        first += size;
        for (j, sq) in group.zip(squares) {
            let (row, norm) = (row(j), sq.sqrt());
            // A NaN or inf makes the f64 sum of squares NaN or inf (finite f32 squares cannot overflow f64).
            if !(norm > 1e-12 && norm.is_finite()) {
                // `row_norm` words the error (a non-finite or numerically zero row).
                match j {
                    0 => row_norm(row, "embedding", 0)?,
                    _ => row_norm(row, "object embeddings", j - 1)?,
                };
            }
            scale_row(row, norm, if j == 0 { &mut *unit } else { &mut *objects });
        }
    }
    Ok(Prepared { categories: query.object_categories })
}

/// `a` in the first entries of an 8-array.
fn widen<const N: usize>(a: [f64; N]) -> [f64; 8] {
    std::array::from_fn(|i| if i < N { a[i] } else { 0.0 })
}

/// Highest keyframe cosine per node, into `node_scores` (pre-filled with -inf).
fn keyframe_scores(graph: &SmgGraph, unit: &[f32], node_scores: &mut [f32]) {
    let a = graph.arrays();
    max_scores(&a.keyframes, &a.keyframe_node, a.dim, unit, node_scores);
}

// ------------------------------------------------------------------------------------------ coarse pass
//
// Scanning every f32 keyframe is bound by memory (2.4 MB at 200 nodes, beyond L2). The single-query path
// therefore first scores an 8-bit copy of the keyframes (a quarter of the bytes, exact integer arithmetic) and
// bounds, for every row, how far that estimate can be from the exact f32 score. Only the nodes whose upper
// bound can still reach the `top_k` exact set are then scored exactly, with the same `dot` as everywhere else,
// so every score that reaches a Candidate (and the order) is bit-identical to the full exact scan.

/// Per-query scratch of the coarse pass.
#[derive(Debug, Default, Clone)]
struct Coarse {
    /// Query codes within the kernel's `query_code_max`, zero-padded to the row stride.
    query: Vec<i8>,
    /// Per row: the integer dot of the row's stored codes with the query codes.
    dots: Vec<i32>,
    /// Per row: lower and upper bound of its exact score.
    row_lo: Vec<f32>,
    row_hi: Vec<f32>,
    /// Per node: lower / upper bound of its exact keyframe score.
    node_lo: Vec<f32>,
    node_hi: Vec<f32>,
    /// The `top_k` largest values seen (thresholds).
    kth: Vec<f32>,
}

/// Fills the coarse bounds of `unit` on `graph` into `s`: per row `row_lo <= exact score <= row_hi`, per node
/// the implied bounds of its keyframe score. False if the query cannot be quantised (a zero vector).
fn coarse_bounds(graph: &SmgGraph, unit: &[f32], s: &mut Coarse) -> bool {
    let kernel = CodeKernel::detect();
    #[cfg(target_arch = "x86_64")]
    {
        if kernel != CodeKernel::Portable && has_avx2_fma() {
            // SAFETY: the CPU supports the features the copy is compiled for (checked just above).
            return unsafe { coarse_bounds_avx2(graph, unit, s, kernel) };
        }
    }
    coarse_bounds_with(graph, unit, s, kernel)
}

/// [`coarse_bounds_with`] compiled for AVX2 + FMA, where its loops vectorise 8 wide.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn coarse_bounds_avx2(graph: &SmgGraph, unit: &[f32], s: &mut Coarse, kernel: CodeKernel) -> bool {
    coarse_bounds_with(graph, unit, s, kernel)
}

/// The body of [`coarse_bounds`]; inlined into an AVX2 copy, where its loops vectorise 8 wide.
#[inline(always)]
fn coarse_bounds_with(graph: &SmgGraph, unit: &[f32], s: &mut Coarse, kernel: CodeKernel) -> bool {
    let codes = graph.keyframe_codes();
    s.query.clear();
    s.query.resize(codes.stride, 0);
    let Some(q) = QueryCode::new(unit, kernel, &mut s.query) else {
        return false;
    };
    let rows = graph.arrays().keyframe_node.len();
    s.dots.clear();
    s.dots.resize(rows, 0);
    kernel.dots(&codes.codes, codes.stride, &s.query, &mut s.dots);
    // Written as zips over equal-length slices so the loop vectorises.
    s.row_lo.clear();
    s.row_lo.resize(rows, 0.0);
    s.row_hi.clear();
    s.row_hi.resize(rows, 0.0);
    let per_row = codes.scale.iter().zip(&codes.residual).zip(&codes.norm).zip(&s.dots);
    for ((lo, hi), (((&scale, &residual), &norm), &dot)) in s.row_lo.iter_mut().zip(s.row_hi.iter_mut()).zip(per_row) {
        let (estimate, bound) = q.bounds(scale, residual, norm, dot);
        (*lo, *hi) = (estimate - bound, estimate + bound);
    }
    let offsets = graph.keyframe_offsets();
    s.node_lo.clear();
    s.node_hi.clear();
    for w in offsets.windows(2) {
        s.node_lo.push(s.row_lo[w[0]..w[1]].iter().fold(f32::NEG_INFINITY, |m, &v| fmax(m, v)));
        s.node_hi.push(s.row_hi[w[0]..w[1]].iter().fold(f32::NEG_INFINITY, |m, &v| fmax(m, v)));
    }
    true
}

/// The `top_k`-th largest of `values` (`0 < top_k <= values.len()`), using `scratch`.
fn kth_largest(values: &[f32], top_k: usize, scratch: &mut Vec<f32>) -> f32 {
    scratch.clear();
    if top_k <= 32 {
        // One comparison for most values.
        values.iter().for_each(|&v| insert_top(scratch, top_k, v));
        return scratch[top_k - 1];
    }
    scratch.extend_from_slice(values);
    *scratch.select_nth_unstable_by(top_k - 1, |x, y| y.total_cmp(x)).1
}

/// [`pruned_keyframe_scores`] for a batch (`units` is `(B, C)`, `table` is `(B, N)` pre-filled with -inf): the
/// codes go by blocks that stay in L2 against every query, so they are read from memory once per batch. The
/// candidates of query `b` go to `candidates[b]`. A candidate's score is the max over all its rows (no per-row
/// filter here), the same value. False (nothing done) if a query cannot be quantised.
fn batch_pruned_keyframe_scores(
    graph: &SmgGraph,
    units: &[f32],
    top_k: usize,
    table: &mut [f32],
    candidates: &mut Vec<Vec<u32>>,
) -> bool {
    let (a, codes, kernel) = (graph.arrays(), graph.keyframe_codes(), CodeKernel::detect());
    let (dim, n, stride) = (a.dim, graph.num_nodes(), codes.stride);
    let b = units.len() / dim;
    let mut query = vec![0i8; b * stride];
    let mut q = Vec::with_capacity(b);
    for (unit, code) in units.chunks_exact(dim).zip(query.chunks_exact_mut(stride)) {
        match QueryCode::new(unit, kernel, code) {
            Some(c) => q.push(c),
            None => return false,
        }
    }
    let (mut node_lo, mut node_hi) = (vec![f32::NEG_INFINITY; b * n], vec![f32::NEG_INFINITY; b * n]);
    let rows = a.keyframe_node.len();
    let mut dots = vec![0i32; BATCH_BLOCK_ROWS];
    for start in (0..rows).step_by(BATCH_BLOCK_ROWS) {
        let end = (start + BATCH_BLOCK_ROWS).min(rows);
        let block = &codes.codes[start * stride..end * stride];
        for (i, qc) in q.iter().enumerate() {
            kernel.dots(block, stride, &query[i * stride..(i + 1) * stride], &mut dots[..end - start]);
            let (lo, hi) = (&mut node_lo[i * n..(i + 1) * n], &mut node_hi[i * n..(i + 1) * n]);
            for (r, &dot) in (start..end).zip(&dots) {
                let (estimate, bound) = qc.bounds(codes.scale[r], codes.residual[r], codes.norm[r], dot);
                let node = a.keyframe_node[r] as usize;
                lo[node] = fmax(lo[node], estimate - bound);
                hi[node] = fmax(hi[node], estimate + bound);
            }
        }
    }
    let offsets = graph.keyframe_offsets();
    let mut scratch = Vec::new();
    candidates.clear();
    for (i, unit) in units.chunks_exact(dim).enumerate() {
        let (lo, hi) = (&node_lo[i * n..(i + 1) * n], &node_hi[i * n..(i + 1) * n]);
        let threshold = kth_largest(lo, top_k, &mut scratch);
        let mut kept = Vec::new();
        for node in (0..n).filter(|&node| hi[node] >= threshold) {
            kept.push(node as u32);
            let rows = &a.keyframes[offsets[node] * dim..offsets[node + 1] * dim];
            table[i * n + node] = rows.chunks_exact(dim).fold(f32::NEG_INFINITY, |m, row| m.max(dot(row, unit)));
        }
        candidates.push(kept);
    }
    true
}

/// Exact keyframe scores of every node that can be among the `top_k` by keyframe score (ties to the lower
/// id), written into `node_scores` (others stay -inf); those nodes, ascending, into `candidates`. Returns
/// false (and does nothing) if the query cannot be quantised; the caller then does the exact scan.
fn pruned_keyframe_scores(
    graph: &SmgGraph,
    unit: &[f32],
    top_k: usize,
    s: &mut Coarse,
    node_scores: &mut [f32],
    candidates: &mut Vec<u32>,
) -> bool {
    if !coarse_bounds(graph, unit, s) {
        return false;
    }
    let (a, offsets) = (graph.arrays(), graph.keyframe_offsets());
    let dim = a.dim;
    // At least top_k nodes score >= the top_k-th largest lower bound, so a node whose upper bound is below it
    // scores strictly less than top_k others and cannot be in the result (equal may tie and win on id: kept).
    let threshold = kth_largest(&s.node_lo, top_k, &mut s.kth);
    candidates.clear();
    candidates.extend((0..graph.num_nodes() as u32).filter(|&node| s.node_hi[node as usize] >= threshold));
    // Best upper bound first: once top_k nodes are scored exactly, a node whose upper bound is below the
    // top_k-th exact score so far is out too (strictly below top_k others), and so is every node after it.
    candidates.sort_unstable_by(|&x, &y| s.node_hi[y as usize].total_cmp(&s.node_hi[x as usize]));
    s.kth.clear();
    let mut kept = 0;
    for i in 0..candidates.len() {
        let node = candidates[i] as usize;
        if s.kth.len() == top_k && s.node_hi[node] < s.kth[top_k - 1] {
            break;
        }
        // Same max, in the same row order, as the exact scan: a row whose upper bound is below the node's lower
        // bound is strictly below the node's maximum, so leaving it out changes no bit.
        let mut best = f32::NEG_INFINITY;
        for r in offsets[node]..offsets[node + 1] {
            if s.row_hi[r] >= s.node_lo[node] {
                best = best.max(dot(&a.keyframes[r * dim..(r + 1) * dim], unit));
            }
        }
        node_scores[node] = best;
        candidates[kept] = node as u32;
        kept += 1;
        insert_top(&mut s.kth, top_k, best);
    }
    candidates.truncate(kept);
    true
}

/// Keeps `top` the (at most) `k` largest values seen, descending.
fn insert_top(top: &mut Vec<f32>, k: usize, v: f32) {
    if top.len() == k && v <= top[k - 1] {
        return;
    }
    let at = top.partition_point(|&x| x >= v);
    top.insert(at, v);
    top.truncate(k);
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
            block_max_scores(rows_block, nodes_block, dim, queries, n, scores);
        }
    }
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

/// `order = 0..n`.
fn all_nodes(order: &mut Vec<u32>, n: usize) {
    order.clear();
    order.extend(0..n as u32);
}

/// The best `k` node ids of `order` under `cmp`, sorted, left in `order[..k]`.
fn top_k_in_place(order: &mut [u32], k: usize, cmp: impl Fn(&u32, &u32) -> Ordering) -> usize {
    let n = order.len();
    let k = k.min(n);
    if k < n {
        order.select_nth_unstable_by(k - 1, &cmp);
    }
    order[..k].sort_unstable_by(&cmp);
    k
}

/// Ranks nodes into `out`. For Hybrid / Keyframe, `order` holds the nodes that can be among the `top_k` by
/// keyframe score (all of them, or the survivors of the coarse pass; `node_keyframe` is exact for those);
/// Object mode ranks all nodes and needs every keyframe score exact.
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
            let k = top_k_in_place(order, top_k, by_scores(node_keyframe, None));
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
            all_nodes(order, n);
            let k = top_k_in_place(order, top_k, by_scores(node_object, Some(node_keyframe)));
            for &node in &order[..k] {
                let (kf, obj) = (node_keyframe[node as usize], node_object[node as usize]);
                out.push(Candidate { node, keyframe: kf, object: obj, score: obj });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::BuildConfig;
    use crate::graph::GraphArrays;
    use crate::kernels::tests::kernels;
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
        // A bad object row is named by its index, whichever group of rows it is normalised in.
        for bad in [0usize, 3, 8, 9] {
            let mut objects = vec![1.0f32; 2 * 10];
            objects[2 * bad + 1] = if bad % 2 == 0 { f32::NAN } else { 0.0 };
            if bad % 2 == 1 {
                objects[2 * bad] = 0.0;
            }
            let q = Query { embedding: &[1.0, 0.0], object_categories: &[1; 10], object_embeddings: &objects };
            let err = r.localize(&g, &q, Mode::Hybrid, 3).unwrap_err().to_string();
            assert!(err.contains(&format!("object embeddings row {bad} ")), "{err}");
        }
    }

    /// The exact scan for every mode (what `localize_into` did before the coarse pass), the reference of the
    /// pruned path.
    fn exact_localize(g: &SmgGraph, query: &Query<'_>, mode: Mode, top_k: usize) -> Vec<Candidate> {
        let (mut unit, mut objects, mut order, mut node_object, mut out) = Default::default();
        let q = prepare(g, query, top_k, &mut unit, &mut objects).unwrap();
        let mut scores = vec![f32::NEG_INFINITY; g.num_nodes()];
        keyframe_scores(g, &unit, &mut scores);
        all_nodes(&mut order, g.num_nodes());
        rank(g, &scores, &q, &objects, mode, top_k, &mut order, &mut node_object, &mut out);
        out
    }

    fn bits(c: &[Candidate]) -> Vec<(u32, u32, u32, u32)> {
        c.iter().map(|c| (c.node, c.keyframe.to_bits(), c.object.to_bits(), c.score.to_bits())).collect()
    }

    /// `nodes` nodes of `per` keyframes, values drawn from `values` (a small set gives exact ties between rows
    /// of different nodes and rows that quantise exactly), two objects per node over three categories.
    fn graph_from(values: &[f32], nodes: usize, per: usize, dim: usize) -> SmgGraph {
        let value = |i: usize| values[i % values.len()];
        let mut keyframes: Vec<f32> = (0..nodes * per * dim).map(value).collect();
        keyframes.iter_mut().step_by(dim).for_each(|v| *v += 3.0); // no zero rows
        let arrays = GraphArrays {
            dim,
            positions: (0..nodes).flat_map(|i| [i as f32, 0.0, 0.0]).collect(),
            keyframes,
            keyframe_node: (0..nodes * per).map(|r| (r / per) as u32).collect(),
            keyframe_frame: (0..(nodes * per) as u32).collect(),
            objects: (0..nodes * 2 * dim).map(|i| value(i + 7) + if i % dim == 0 { 3.0 } else { 0.0 }).collect(),
            object_node: (0..nodes * 2).map(|r| (r / 2) as u32).collect(),
            object_category: (0..nodes * 2).map(|r| (r % 3) as u32).collect(),
            edges: vec![],
            edge_lengths: vec![],
            edge_blocked: vec![],
        };
        SmgGraph::from_arrays(arrays, BuildConfig::default(), BTreeMap::new()).unwrap()
    }

    /// Checks, for one query, that every row's exact score is within its coarse bound and that every mode and
    /// top_k gives bit-identical candidates on the pruned (single and batch) and the exact path.
    fn check_query(g: &SmgGraph, embedding: &[f32], objects: &[f32]) -> std::result::Result<(), String> {
        let dim = g.dim();
        let categories: Vec<u32> = (0..objects.len() / dim).map(|i| (i % 3) as u32).collect();
        let query = Query { embedding, object_categories: &categories, object_embeddings: objects };
        let (mut unit, mut scratch_objects, mut coarse) = (Vec::new(), Vec::new(), Coarse::default());
        prepare(g, &query, 1, &mut unit, &mut scratch_objects).unwrap();
        let a = g.arrays();
        for kernel in kernels() {
            assert!(coarse_bounds_with(g, &unit, &mut coarse, kernel));
            for (r, row) in a.keyframes.chunks_exact(dim).enumerate() {
                let (exact, lo, hi) = (dot(row, &unit), coarse.row_lo[r], coarse.row_hi[r]);
                if !(lo <= exact && exact <= hi) {
                    return Err(format!("{kernel:?}, row {r}: exact {exact} outside [{lo}, {hi}]"));
                }
            }
        }
        let mut r = Retriever::new();
        for mode in [Mode::Hybrid, Mode::Keyframe, Mode::Object] {
            for top_k in 1..=g.num_nodes() + 1 {
                let ours = r.localize(g, &query, mode, top_k).unwrap();
                let exact = exact_localize(g, &query, mode, top_k);
                if bits(&ours) != bits(&exact) {
                    return Err(format!("{mode:?} top_k {top_k}: {ours:?} != {exact:?}"));
                }
                for batch in localize_batch(g, &[query, Query::image(&unit), query], mode, top_k).unwrap().iter().step_by(2) {
                    if bits(batch) != bits(&exact) {
                        return Err(format!("batch, {mode:?} top_k {top_k}: {batch:?} != {exact:?}"));
                    }
                }
            }
        }
        Ok(())
    }

    #[test]
    fn coarse_pass_is_exact_on_ties_and_near_ties() {
        // Rows repeat across nodes (exact ties go to the lower id); queries equal to, opposite to and a hair off
        // a keyframe put the bound at its tightest.
        for (values, nodes, per, dim) in
            [(&[0.0f32, 1.0, -1.0][..], 12, 3, 5), (&[0.5, -0.25, 0.0, 1.0, 2.0][..], 9, 2, 40), (&[1.0][..], 6, 2, 33)]
        {
            let g = graph_from(values, nodes, per, dim);
            let rows = g.arrays().keyframes.clone();
            let objects: Vec<f32> = rows.iter().rev().take(2 * dim).copied().collect();
            let mut queries: Vec<Vec<f32>> = vec![rows[..dim].to_vec(), rows[dim..2 * dim].iter().map(|v| -v).collect()];
            let mut nudged = rows[3 * dim..4 * dim].to_vec();
            nudged[1] = f32::from_bits(nudged[1].to_bits() + 1);
            queries.push(nudged);
            queries.push((0..dim).map(|i| ((i * 7 % 5) as f32 - 2.0) * 0.3).collect());
            for q in &queries {
                check_query(&g, q, &objects).unwrap();
                check_query(&g, q, &[]).unwrap();
            }
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        #[test]
        fn coarse_pass_bounds_hold_and_results_equal_the_exact_scan(
            values in proptest::collection::vec(-1.0f32..1.0, 1..50),
            coarse_values in proptest::prelude::any::<bool>(),
            nodes in 1usize..25,
            per in 1usize..4,
            dim in 1usize..70,
            query in proptest::collection::vec(-1.0f32..1.0, 70),
            objects in 0usize..3,
        ) {
            // Coarse values (a few levels) give many exact ties; fine ones the general case.
            let values: Vec<f32> = if coarse_values { values.iter().map(|v| (v * 2.0).round()).collect() } else { values };
            let g = graph_from(&values, nodes, per, dim);
            let mut q = query[..dim].to_vec();
            q[0] += 1.5;
            let obj: Vec<f32> = g.arrays().objects.iter().copied().cycle().take(objects * dim).collect();
            proptest::prop_assert_eq!(check_query(&g, &q, &obj), Ok(()));
        }
    }
}
