//! Navigation on a top-down occupancy grid: geodesic distance fields, geodesic distances, shortest paths and a
//! Euclidean distance transform (clearance).
//!
//! Layout: `rows x cols`, row-major, rows along z and columns along x; cell `(i, j)` is the square whose centre
//! is `(x0 + (j + 0.5) res, z0 + (i + 0.5) res)`, the same raster as `CollisionWorld::occupancy`.
//!
//! Geodesics are Dijkstra on a 16-neighbourhood (4 axial, 4 diagonal, 8 knight moves). Every step is a straight
//! segment between two free cell centres that crosses only free cells (no corner cutting), so a distance is the
//! length of a real polyline and can never fall below the Euclidean distance; with 16 directions it exceeds the
//! true geodesic by at most 2.8% on open ground (worst near 13 degrees off an axis). Fast marching is closer on
//! open ground, but its values are not lengths of real paths and would need a correction to stay above the
//! Euclidean distance, which the success and SPL measures rely on. World points join the grid through the
//! free cells they can see directly (their own cell and its axial neighbours), plus the straight distance to
//! those cell centres; a point inside an occupied cell is snapped to the nearest free cell the same way.
//! `geodesic` and `shortest_path` also take the straight segment when it crosses only free cells, so a goal in
//! plain sight is at exactly its Euclidean distance.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::error::{CoreError, Result};
use crate::invalid;

type Move = ((i32, i32), &'static [(i32, i32)]);

/// 16-neighbourhood: offset `(di, dj)` and the cells (relative offsets) the straight segment crosses besides its
/// two ends, which must be free too.
const MOVES: [Move; 16] = [
    ((0, 1), &[]),
    ((0, -1), &[]),
    ((1, 0), &[]),
    ((-1, 0), &[]),
    ((1, 1), &[(1, 0), (0, 1)]),
    ((1, -1), &[(1, 0), (0, -1)]),
    ((-1, 1), &[(-1, 0), (0, 1)]),
    ((-1, -1), &[(-1, 0), (0, -1)]),
    ((1, 2), &[(0, 1), (1, 1)]),
    ((1, -2), &[(0, -1), (1, -1)]),
    ((-1, 2), &[(0, 1), (-1, 1)]),
    ((-1, -2), &[(0, -1), (-1, -1)]),
    ((2, 1), &[(1, 0), (1, 1)]),
    ((2, -1), &[(1, 0), (1, -1)]),
    ((-2, 1), &[(-1, 0), (-1, 1)]),
    ((-2, -1), &[(-1, 0), (-1, -1)]),
];

const NO_PARENT: u32 = u32::MAX;

/// An occupancy grid anchored in the world's floor plane.
#[derive(Clone, Debug, PartialEq)]
pub struct NavGrid {
    rows: usize,
    cols: usize,
    origin: [f32; 2],
    resolution: f32,
    occupied: Vec<bool>,
    /// Per cell, bit `m` set when move `MOVES[m]` is allowed from it: computed once, so the Dijkstra inner loop
    /// does no bounds or corner checks.
    moves: Vec<u16>,
}

/// Heap entry: the bits of a non-negative `f32` distance (they sort like the number) above the cell index, in
/// one word. The key is only the priority; the exact distance lives in an `f64` array, and a cell improved after
/// it was expanded is simply pushed and expanded again, so key rounding never costs correctness.
type Entry = Reverse<u64>;

fn entry(d: f64, c: usize) -> Entry {
    Reverse(((d as f32).to_bits() as u64) << 32 | c as u64)
}

impl NavGrid {
    /// `occupied` is row-major `rows x cols`; `origin` is the world `(x, z)` of the grid's corner at cell (0, 0).
    pub fn new(rows: usize, cols: usize, occupied: Vec<bool>, origin: [f32; 2], resolution: f32) -> Result<Self> {
        if rows == 0 || cols == 0 {
            return Err(invalid!("grid must have at least one row and one column, got {rows} x {cols}"));
        }
        if rows.saturating_mul(cols) >= u32::MAX as usize {
            return Err(invalid!("grid of {rows} x {cols} cells is too large"));
        }
        if occupied.len() != rows * cols {
            return Err(invalid!("occupancy has {} cells, expected {rows} x {cols}", occupied.len()));
        }
        if !origin.iter().all(|v| v.is_finite()) {
            return Err(invalid!("grid origin must be finite, got {origin:?}"));
        }
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(invalid!("grid resolution must be a finite number > 0, got {resolution}"));
        }
        let moves = Self::allowed_moves(rows, cols, &occupied);
        Ok(Self { rows, cols, origin, resolution, occupied, moves })
    }

    /// The move bits of every cell. Each cell's 5 x 5 neighbourhood (the longest move's reach) is packed into a
    /// 25-bit word; a move is allowed when the word holds all the cells the move needs, one mask test each.
    fn allowed_moves(rows: usize, cols: usize, occupied: &[bool]) -> Vec<u16> {
        let bit = |di: i32, dj: i32| 1u32 << ((di + 2) * 5 + dj + 2);
        let needs: [u32; 16] = MOVES.map(|((di, dj), via)| via.iter().fold(bit(0, 0) | bit(di, dj), |m, &(vi, vj)| m | bit(vi, vj)));
        // Padded by two blocked cells on each side so the neighbourhood needs no bounds checks.
        let pc = cols + 4;
        let mut free = vec![false; (rows + 4) * pc];
        for i in 0..rows {
            for j in 0..cols {
                free[(i + 2) * pc + j + 2] = !occupied[i * cols + j];
            }
        }
        let mut moves = vec![0u16; rows * cols];
        for i in 0..rows {
            for j in 0..cols {
                let mut word = 0u32;
                for di in 0..5 {
                    let row = &free[(i + di) * pc + j..(i + di) * pc + j + 5];
                    for (dj, &f) in row.iter().enumerate() {
                        word |= (f as u32) << (di * 5 + dj);
                    }
                }
                moves[i * cols + j] = needs.iter().enumerate().fold(0u16, |acc, (m, &need)| acc | (((word & need) == need) as u16) << m);
            }
        }
        moves
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    pub fn origin(&self) -> [f32; 2] {
        self.origin
    }

    pub fn resolution(&self) -> f32 {
        self.resolution
    }

    pub fn occupied(&self) -> &[bool] {
        &self.occupied
    }

    /// Cell `(row, col)` containing the world point `(x, z)`, `None` off the grid.
    pub fn to_cell(&self, p: [f32; 2]) -> Option<(usize, usize)> {
        let (i, j) = self.to_cell_unbounded(p);
        (i >= 0 && j >= 0 && (i as usize) < self.rows && (j as usize) < self.cols).then_some((i as usize, j as usize))
    }

    /// Cell coordinates of a world point, possibly off the grid (NaN maps far off it).
    pub fn to_cell_unbounded(&self, p: [f32; 2]) -> (i64, i64) {
        let j = ((p[0] - self.origin[0]) / self.resolution).floor();
        let i = ((p[1] - self.origin[1]) / self.resolution).floor();
        let clamp = |v: f32| if v.is_finite() { v.clamp(-1e15, 1e15) as i64 } else { i64::MIN };
        (clamp(i), clamp(j))
    }

    /// World `(x, z)` of a cell centre (any cell index, even off the grid).
    pub fn to_world(&self, i: i64, j: i64) -> [f32; 2] {
        [
            self.origin[0] + (j as f32 + 0.5) * self.resolution,
            self.origin[1] + (i as f32 + 0.5) * self.resolution,
        ]
    }

    fn centre(&self, c: usize) -> [f32; 2] {
        self.to_world((c / self.cols) as i64, (c % self.cols) as i64)
    }

    fn free(&self, i: i64, j: i64) -> bool {
        i >= 0 && j >= 0 && (i as usize) < self.rows && (j as usize) < self.cols && !self.occupied[i as usize * self.cols + j as usize]
    }

    /// In bounds and not occupied.
    pub fn is_free(&self, p: [f32; 2]) -> bool {
        self.to_cell(p).is_some_and(|(i, j)| !self.occupied[i * self.cols + j])
    }

    fn distance(a: [f32; 2], b: [f32; 2]) -> f64 {
        (a[0] as f64 - b[0] as f64).hypot(a[1] as f64 - b[1] as f64)
    }

    /// Free cell whose centre is nearest to `p` (a full scan: rare, only for points off the free space).
    fn nearest_free_cell(&self, p: [f32; 2]) -> Option<usize> {
        (0..self.occupied.len())
            .filter(|&c| !self.occupied[c])
            .min_by(|&a, &b| Self::distance(p, self.centre(a)).total_cmp(&Self::distance(p, self.centre(b))))
    }

    /// `p` itself when it lies on a free cell, else the centre of the nearest free cell.
    pub fn nearest_free(&self, p: [f32; 2]) -> Result<[f32; 2]> {
        if !p.iter().all(|v| v.is_finite()) {
            return Err(invalid!("point must be finite, got {p:?}"));
        }
        if self.is_free(p) {
            return Ok(p);
        }
        self.nearest_free_cell(p).map(|c| self.centre(c)).ok_or_else(|| invalid!("the grid has no free cell"))
    }

    /// Free cells through which the world point `p` joins the grid, with the straight distance to each centre.
    fn attach(&self, p: [f32; 2]) -> Vec<(usize, f64)> {
        let (i, j) = self.to_cell_unbounded(p);
        let mut out = Vec::with_capacity(5);
        if self.free(i, j) {
            for (di, dj) in [(0, 0), (0, 1), (0, -1), (1, 0), (-1, 0)] {
                if self.free(i + di, j + dj) {
                    let c = (i + di) as usize * self.cols + (j + dj) as usize;
                    out.push((c, Self::distance(p, self.centre(c))));
                }
            }
        } else if let Some(c) = self.nearest_free_cell(p) {
            out.push((c, Self::distance(p, self.centre(c))));
        }
        out
    }

    fn check_on_grid(&self, what: &str, p: [f32; 2]) -> Result<()> {
        if !p.iter().all(|v| v.is_finite()) {
            return Err(invalid!("{what} must be finite, got {p:?}"));
        }
        if self.to_cell(p).is_none() {
            let (lo, hi) = (self.origin, self.to_world(self.rows as i64, self.cols as i64));
            return Err(invalid!(
                "{what} {p:?} is off the grid, which spans x in [{}, {}) and z in [{}, {})",
                lo[0],
                hi[0] - 0.5 * self.resolution,
                lo[1],
                hi[1] - 0.5 * self.resolution
            ));
        }
        Ok(())
    }

    fn seeds(&self, goals: &[[f32; 2]]) -> Result<Vec<(usize, f64)>> {
        if goals.is_empty() {
            return Err(invalid!("need at least one goal"));
        }
        let mut seeds = Vec::new();
        for g in goals {
            self.check_on_grid("goal", *g)?;
            seeds.extend(self.attach(*g));
        }
        Ok(seeds)
    }

    /// Dijkstra from `seeds` over free cells. `stop` is asked with each settled cell and its distance and ends
    /// the search early when it returns true. Parents are recorded when asked for (for path extraction).
    fn dijkstra(&self, seeds: &[(usize, f64)], parents: Option<&mut [u32]>, mut stop: impl FnMut(usize, f64) -> bool) -> Vec<f64> {
        let n = self.rows * self.cols;
        let mut dist = vec![f64::INFINITY; n];
        let mut parents = parents;
        let mut heap: BinaryHeap<Entry> = BinaryHeap::with_capacity(1024);
        for &(c, d) in seeds {
            if d < dist[c] {
                dist[c] = d;
                heap.push(entry(d, c));
            }
        }
        let cols = self.cols as isize;
        let delta: [isize; 16] = MOVES.map(|((di, dj), _)| di as isize * cols + dj as isize);
        let step: [f64; 16] = MOVES.map(|((di, dj), _)| self.resolution as f64 * ((di * di + dj * dj) as f64).sqrt());
        while let Some(Reverse(key)) = heap.pop() {
            let c = (key & 0xffff_ffff) as usize;
            let d = dist[c];
            // A stale entry: the cell was reached by a shorter route since it was pushed.
            if (d as f32).to_bits() < (key >> 32) as u32 {
                continue;
            }
            if stop(c, d) {
                break;
            }
            let mut allowed = self.moves[c];
            while allowed != 0 {
                let m = allowed.trailing_zeros() as usize;
                allowed &= allowed - 1;
                let nc = (c as isize + delta[m]) as usize;
                let nd = d + step[m];
                if nd < dist[nc] {
                    dist[nc] = nd;
                    if let Some(p) = parents.as_deref_mut() {
                        p[nc] = c as u32;
                    }
                    heap.push(entry(nd, nc));
                }
            }
        }
        dist
    }

    /// Geodesic distance (metres) from every cell centre to the nearest goal; infinity where unreachable and on
    /// occupied cells.
    pub fn distance_field(&self, goals: &[[f32; 2]]) -> Result<Vec<f32>> {
        let seeds = self.seeds(goals)?;
        Ok(self.dijkstra(&seeds, None, |_, _| false).into_iter().map(|d| d as f32).collect())
    }

    /// Searches from the goals until the start is joined; returns the best total and the start cell it used.
    fn search_to_start(&self, start: [f32; 2], goals: &[[f32; 2]], parents: Option<&mut [u32]>) -> Result<(f64, Option<usize>)> {
        self.check_on_grid("start", start)?;
        let seeds = self.seeds(goals)?;
        let entries = self.attach(start);
        let mut best = (f64::INFINITY, None);
        let mut joined = vec![false; entries.len()];
        self.dijkstra(&seeds, parents, |c, d| {
            if d >= best.0 {
                return true;
            }
            if let Some(k) = entries.iter().position(|(e, _)| *e == c) {
                joined[k] = true;
                if d + entries[k].1 < best.0 {
                    best = (d + entries[k].1, Some(c));
                }
            }
            joined.iter().all(|&j| j)
        });
        Ok(best)
    }

    /// Geodesic distance from `start` to the nearest goal (infinity when unreachable).
    /// A goal in plain sight of the start (the straight segment crosses only free cells) counts at its exact
    /// Euclidean distance.
    pub fn geodesic(&self, start: [f32; 2], goals: &[[f32; 2]]) -> Result<f64> {
        let (d, _) = self.search_to_start(start, goals, None)?;
        let direct = goals
            .iter()
            .filter(|g| self.line_of_sight(start, **g))
            .map(|g| Self::distance(start, *g))
            .fold(f64::INFINITY, f64::min);
        Ok(d.min(direct))
    }

    /// Samples a field (one value per cell, e.g. from [`Self::distance_field`]) at world points: bilinear between
    /// the four surrounding cell centres when all four are finite, else the value of the cell the point is in;
    /// infinity off the grid.
    pub fn lookup(&self, field: &[f32], p: [f32; 2]) -> Result<f32> {
        if field.len() != self.rows * self.cols {
            return Err(invalid!("field has {} values, expected {} x {}", field.len(), self.rows, self.cols));
        }
        let Some((ci, cj)) = self.to_cell(p) else { return Ok(f32::INFINITY) };
        let u = (p[0] - self.origin[0]) / self.resolution - 0.5;
        let v = (p[1] - self.origin[1]) / self.resolution - 0.5;
        let (j0, i0) = (u.floor() as i64, v.floor() as i64);
        let (fu, fv) = (u - j0 as f32, v - i0 as f32);
        let at = |i: i64, j: i64| {
            let i = i.clamp(0, self.rows as i64 - 1) as usize;
            let j = j.clamp(0, self.cols as i64 - 1) as usize;
            field[i * self.cols + j]
        };
        let corners = [at(i0, j0), at(i0, j0 + 1), at(i0 + 1, j0), at(i0 + 1, j0 + 1)];
        if corners.iter().all(|c| c.is_finite()) {
            let top = corners[0] * (1.0 - fu) + corners[1] * fu;
            let bottom = corners[2] * (1.0 - fu) + corners[3] * fu;
            Ok(top * (1.0 - fv) + bottom * fv)
        } else {
            Ok(field[ci * self.cols + cj])
        }
    }

    /// Whether the segment `a -> b` crosses only free cells (grid traversal of every cell it touches).
    pub fn line_of_sight(&self, a: [f32; 2], b: [f32; 2]) -> bool {
        let to_grid = |p: [f32; 2]| [((p[0] - self.origin[0]) / self.resolution) as f64, ((p[1] - self.origin[1]) / self.resolution) as f64];
        let (ga, gb) = (to_grid(a), to_grid(b));
        let (mut j, mut i) = (ga[0].floor() as i64, ga[1].floor() as i64);
        let (jb, ib) = (gb[0].floor() as i64, gb[1].floor() as i64);
        let (dx, dz) = (gb[0] - ga[0], gb[1] - ga[1]);
        let (sj, si) = (dx.signum() as i64, dz.signum() as i64);
        let t_step = |d: f64| if d == 0.0 { f64::INFINITY } else { 1.0 / d.abs() };
        let first = |g: f64, d: f64| {
            if d > 0.0 {
                (g.floor() + 1.0 - g) / d
            } else if d < 0.0 {
                (g - g.floor()) / -d
            } else {
                f64::INFINITY
            }
        };
        let (mut tj, mut ti) = (first(ga[0], dx), first(ga[1], dz));
        let (dtj, dti) = (t_step(dx), t_step(dz));
        let budget = (jb - j).abs() + (ib - i).abs() + 2;
        for _ in 0..=budget {
            if !self.free(i, j) {
                return false;
            }
            if i == ib && j == jb {
                return true;
            }
            if tj < ti {
                j += sj;
                tj += dtj;
            } else {
                i += si;
                ti += dti;
            }
        }
        true
    }

    /// Shortest path from `start` to `goal` as world `(x, z)` waypoints, `start` first and `goal` last, with the
    /// grid staircase pulled taut (a waypoint is kept only where the straight line would cross an occupied cell).
    pub fn shortest_path(&self, start: [f32; 2], goal: [f32; 2]) -> Result<Vec<[f32; 2]>> {
        self.check_on_grid("start", start)?;
        self.check_on_grid("goal", goal)?;
        if self.line_of_sight(start, goal) {
            return Ok(vec![start, goal]);
        }
        let mut parents = vec![NO_PARENT; self.rows * self.cols];
        let (d, entry) = self.search_to_start(start, &[goal], Some(&mut parents))?;
        let Some(mut c) = entry.filter(|_| d.is_finite()) else {
            let cell = |p: [f32; 2]| self.to_cell(p).map_or(usize::MAX, |(i, j)| i * self.cols + j);
            return Err(CoreError::NoPath { start: cell(start), goal: cell(goal) });
        };
        let mut raw = vec![start, self.centre(c)];
        while parents[c] != NO_PARENT {
            c = parents[c] as usize;
            raw.push(self.centre(c));
        }
        raw.push(goal);
        Ok(self.pull_taut(&raw))
    }

    /// Greedy string pulling: from each kept waypoint, jump to the farthest later one it can see.
    fn pull_taut(&self, raw: &[[f32; 2]]) -> Vec<[f32; 2]> {
        let mut out = vec![raw[0]];
        let mut anchor = 0;
        while anchor + 1 < raw.len() {
            let mut next = anchor + 1;
            while next + 1 < raw.len() && self.line_of_sight(raw[anchor], raw[next + 1]) {
                next += 1;
            }
            // Identical consecutive points (start on a cell centre) add nothing.
            if raw[next] != *out.last().unwrap() {
                out.push(raw[next]);
            }
            anchor = next;
        }
        if out.len() == 1 {
            out.push(raw[raw.len() - 1]);
        }
        out
    }

    /// Exact Euclidean distance (metres) from every cell centre to the nearest occupied cell centre (0 on
    /// occupied cells, infinity everywhere when nothing is occupied): two passes of the 1-D lower-envelope
    /// transform of Felzenszwalb and Huttenlocher.
    pub fn clearance(&self) -> Vec<f32> {
        const FAR: f64 = 1e20;
        let (rows, cols) = (self.rows, self.cols);
        let mut sq: Vec<f64> = self.occupied.iter().map(|&o| if o { 0.0 } else { FAR }).collect();
        let mut line = vec![0.0; rows.max(cols)];
        let mut out = vec![0.0; rows.max(cols)];
        let mut work = EnvelopeWork::new(rows.max(cols));
        for i in 0..rows {
            line[..cols].copy_from_slice(&sq[i * cols..(i + 1) * cols]);
            work.transform(&line[..cols], &mut out[..cols]);
            sq[i * cols..(i + 1) * cols].copy_from_slice(&out[..cols]);
        }
        for j in 0..cols {
            for i in 0..rows {
                line[i] = sq[i * cols + j];
            }
            work.transform(&line[..rows], &mut out[..rows]);
            for i in 0..rows {
                sq[i * cols + j] = out[i];
            }
        }
        let res = self.resolution as f64;
        sq.into_iter().map(|d| if d >= FAR * 0.5 { f32::INFINITY } else { (d.sqrt() * res) as f32 }).collect()
    }
}

/// Scratch space of the 1-D squared distance transform (lower envelope of parabolas).
struct EnvelopeWork {
    vertex: Vec<usize>,
    boundary: Vec<f64>,
}

impl EnvelopeWork {
    fn new(n: usize) -> Self {
        Self { vertex: vec![0; n], boundary: vec![0.0; n + 1] }
    }

    /// `out[q] = min_p (q - p)^2 + f[p]`.
    fn transform(&mut self, f: &[f64], out: &mut [f64]) {
        let n = f.len();
        let (v, z) = (&mut self.vertex, &mut self.boundary);
        let mut k = 0usize;
        v[0] = 0;
        z[0] = f64::NEG_INFINITY;
        z[1] = f64::INFINITY;
        let cross = |f: &[f64], q: usize, p: usize| {
            ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * q as f64 - 2.0 * p as f64)
        };
        for q in 1..n {
            let mut s = cross(f, q, v[k]);
            while s <= z[k] {
                k -= 1;
                s = cross(f, q, v[k]);
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f64::INFINITY;
        }
        k = 0;
        for (q, o) in out.iter_mut().enumerate() {
            while z[k + 1] < q as f64 {
                k += 1;
            }
            let d = q as f64 - v[k] as f64;
            *o = d * d + f[v[k]];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn open(rows: usize, cols: usize) -> NavGrid {
        NavGrid::new(rows, cols, vec![false; rows * cols], [0.0, 0.0], 0.1).unwrap()
    }

    /// A wall across the middle column with a gap at the top rows.
    fn walled() -> NavGrid {
        let (rows, cols) = (20, 20);
        let mut occ = vec![false; rows * cols];
        for i in 0..16 {
            occ[i * cols + 10] = true;
        }
        NavGrid::new(rows, cols, occ, [0.0, 0.0], 0.1).unwrap()
    }

    #[test]
    fn cells_and_centres_round_trip() {
        let g = open(4, 6);
        assert_eq!(g.to_cell([0.25, 0.05]), Some((0, 2)));
        assert_eq!(g.to_cell([0.61, 0.0]), None);
        assert_eq!(g.to_world(1, 2), [0.25, 0.15]);
    }

    #[test]
    fn open_ground_geodesic_is_close_to_euclidean() {
        let g = open(50, 50);
        let (s, t) = ([0.23, 0.41], [4.37, 3.12]);
        let d = g.geodesic(s, &[t]).unwrap();
        let e = NavGrid::distance(s, t);
        assert!(d >= e && d <= e * 1.03, "{d} vs {e}");
    }

    #[test]
    fn wall_forces_a_detour_and_path_goes_through_the_gap() {
        let g = walled();
        let (s, t) = ([0.55, 0.15], [1.45, 0.15]);
        let d = g.geodesic(s, &[t]).unwrap();
        // Must go up to z >= 1.6 and back: at least 2 * 1.45 m.
        assert!(d > 2.9, "{d}");
        let path = g.shortest_path(s, t).unwrap();
        assert_eq!(path[0], s);
        assert_eq!(*path.last().unwrap(), t);
        assert!(path.iter().any(|p| p[1] >= 1.6));
        for w in path.windows(2) {
            assert!(g.line_of_sight(w[0], w[1]), "{w:?}");
        }
        let length: f64 = path.windows(2).map(|w| NavGrid::distance(w[0], w[1])).sum();
        assert!(length <= d + 1e-6 && length > 2.9, "{length} vs {d}");
    }

    #[test]
    fn unreachable_is_infinite_and_no_path() {
        let mut occ = vec![false; 100];
        for i in 0..10 {
            occ[i * 10 + 5] = true;
        }
        let g = NavGrid::new(10, 10, occ, [0.0, 0.0], 0.1).unwrap();
        assert!(g.geodesic([0.15, 0.15], &[[0.85, 0.15]]).unwrap().is_infinite());
        assert!(matches!(g.shortest_path([0.15, 0.15], [0.85, 0.15]), Err(CoreError::NoPath { .. })));
        let f = g.distance_field(&[[0.15, 0.15]]).unwrap();
        assert!(f[8].is_infinite() && f[5].is_infinite() && f[0].is_finite());
    }

    #[test]
    fn clearance_is_exact_euclidean() {
        let mut occ = vec![false; 100];
        occ[0] = true;
        let g = NavGrid::new(10, 10, occ, [0.0, 0.0], 0.5).unwrap();
        let c = g.clearance();
        assert_eq!(c[0], 0.0);
        assert!((c[3 * 10 + 4] - 2.5).abs() < 1e-6);
        assert!(open(3, 3).clearance().iter().all(|v| v.is_infinite()));
    }

    #[test]
    fn lookup_interpolates_between_centres() {
        let g = open(2, 2);
        let field = vec![0.0, 1.0, 2.0, 3.0];
        assert!((g.lookup(&field, [0.1, 0.05]).unwrap() - 0.5).abs() < 1e-6);
        assert!(g.lookup(&field, [5.0, 5.0]).unwrap().is_infinite());
    }

    #[test]
    fn bad_grids_are_rejected() {
        assert!(NavGrid::new(0, 3, vec![], [0.0, 0.0], 0.1).is_err());
        assert!(NavGrid::new(2, 2, vec![false; 3], [0.0, 0.0], 0.1).is_err());
        assert!(NavGrid::new(2, 2, vec![false; 4], [0.0, 0.0], -1.0).is_err());
        assert!(open(2, 2).geodesic([5.0, 5.0], &[[0.05, 0.05]]).is_err());
    }
}
