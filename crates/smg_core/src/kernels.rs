//! The numeric kernels every score and norm runs through: f32 dot products (AVX2 + FMA where the CPU has it,
//! else a portable form the compiler vectorises), the integer dots of the 8-bit coarse pass, and the f64 row
//! sums of squares and scaling retrieval normalises queries with. Dispatch is at run time, once per call or
//! per scan; every kernel of one kind gives the same bits on every path, so batch and single queries agree.
//! Nothing here knows about graphs.

/// f64 sums of squares of `N` rows of width `dim`, each summed in index order like `row_norm` (same bits);
/// the `N` sums run side by side instead of one dependency chain after another.
pub(crate) fn sums_of_squares<const N: usize>(rows: [&[f32]; N], dim: usize) -> [f64; N] {
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx2_fma() {
            // SAFETY: the CPU supports the features the copy is compiled for (checked just above).
            return unsafe { x86::sums_of_squares(rows, dim) };
        }
    }
    sums_of_squares_with(rows, dim)
}

/// The body of [`sums_of_squares`] and of its AVX2 copy (rows side by side in a vector; no reordering of
/// any sum, and Rust never fuses a multiply and an add, so the bits are the same).
#[inline(always)]
fn sums_of_squares_with<const N: usize>(rows: [&[f32]; N], dim: usize) -> [f64; N] {
    let rows = rows.map(|r| &r[..dim]);
    let mut acc = [0.0f64; N];
    for i in 0..dim {
        for (a, row) in acc.iter_mut().zip(&rows) {
            *a += row[i] as f64 * row[i] as f64;
        }
    }
    acc
}

/// Appends `(v as f64 / norm) as f32` for each `v` of `row`, bit for bit, mostly without dividing.
///
/// `p = v * (1 / norm)` is within 3 f64 ulps of the quotient `v / norm` (three roundings), so both round to
/// the same f32 unless an f32 rounding midpoint lies between them, i.e. unless the 29 bits f32 drops from `p`
/// are within a few units of half (a chance of ~2^-24 per value); such a row, or one with f32-subnormal
/// values, is divided instead.
pub(crate) fn scale_row(row: &[f32], norm: f64, out: &mut Vec<f32>) {
    let start = out.len();
    out.resize(start + row.len(), 0.0);
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx2_fma() {
            // SAFETY: the CPU supports the features the copy is compiled for (checked just above).
            return unsafe { x86::scale_row(row, norm, &mut out[start..]) };
        }
    }
    scale_row_with(row, norm, &mut out[start..])
}

/// The body of [`scale_row`] and of its AVX2 copy.
#[inline(always)]
fn scale_row_with(row: &[f32], norm: f64, out: &mut [f32]) {
    const DROPPED: u64 = (1 << 29) - 1;
    const HALF: u64 = 1 << 28;
    let inverse = 1.0 / norm;
    let mut unsure = false;
    for (o, &v) in out.iter_mut().zip(row) {
        let p = v as f64 * inverse;
        unsure |= ((p.to_bits() & DROPPED).wrapping_sub(HALF - 16) <= 32) | (p.abs() < 1e-37);
        *o = p as f32;
    }
    if unsure {
        for (o, &v) in out.iter_mut().zip(row) {
            *o = (v as f64 / norm) as f32;
        }
    }
}

/// `scores[node[r]] = max(scores[node[r]], rows[r] . unit)` over all rows `r`, with the best kernel the CPU has.
pub(crate) fn max_scores(rows: &[f32], node: &[u32], dim: usize, unit: &[f32], scores: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx2_fma() {
            // SAFETY: the CPU supports the features the scan is compiled for (checked just above).
            unsafe { x86::max_scores(rows, node, dim, unit, scores) };
            return;
        }
    }
    max_scores_with(dot, rows, node, dim, unit, scores);
}

/// [`max_scores`] for a group of queries (`queries` is `(G, C)`, `scores` is `(G, N)`), row by row so each row
/// is scored against the whole group while it sits in L1.
pub(crate) fn block_max_scores(rows: &[f32], node: &[u32], dim: usize, queries: &[f32], n: usize, scores: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if has_avx2_fma() {
            // SAFETY: the CPU supports the features the block scan is compiled for (checked just above).
            unsafe { x86::block_max_scores(rows, node, dim, queries, n, scores) };
            return;
        }
    }
    block_max_scores_with(dot, rows, node, dim, queries, n, scores);
}

/// The body of [`max_scores`].
#[inline(always)]
fn max_scores_with(dot: impl Fn(&[f32], &[f32]) -> f32, rows: &[f32], node: &[u32], dim: usize, unit: &[f32], scores: &mut [f32]) {
    for (row, &n) in rows.chunks_exact(dim).zip(node) {
        let slot = &mut scores[n as usize];
        *slot = slot.max(dot(row, unit));
    }
}

#[inline(always)]
fn block_max_scores_with(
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

/// The integer kernel of the coarse pass, picked once per query from the CPU's features.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum CodeKernel {
    /// `vpdpbusd` (AVX-512 VNNI on 256-bit registers): u8 x i8 products summed into i32 in one instruction.
    #[cfg(target_arch = "x86_64")]
    Vnni,
    /// AVX2 `maddubs` + `madd`: the 16-bit pair sums saturate past 2^15, so query codes stay within 63.
    #[cfg(target_arch = "x86_64")]
    Avx2,
    Portable,
}

impl CodeKernel {
    pub(crate) fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            if has!("avx2") && has!("avx512vnni") && has!("avx512vl") {
                return Self::Vnni;
            }
            if has!("avx2") {
                return Self::Avx2;
            }
        }
        Self::Portable
    }

    /// Largest query code. Row codes are stored as `c + 128` in `[1, 255]` (unsigned, as both x86 kernels
    /// want); for `maddubs` a pair of products must stay below 2^15: `2 * 255 * 63 < 32768`.
    pub(crate) fn query_code_max(self) -> f32 {
        match self {
            #[cfg(target_arch = "x86_64")]
            Self::Avx2 => 63.0,
            _ => 127.0,
        }
    }

    /// `out[r] = codes row r . query` (exact integers, so every kernel gives the same values).
    pub(crate) fn dots(self, codes: &[u8], stride: usize, query: &[i8], out: &mut [i32]) {
        match self {
            // SAFETY: `detect` saw the features each kernel is compiled for.
            #[cfg(target_arch = "x86_64")]
            Self::Vnni => unsafe { x86::code_dots_vnni(codes, stride, query, out) },
            #[cfg(target_arch = "x86_64")]
            Self::Avx2 => unsafe { x86::code_dots_avx2(codes, stride, query, out) },
            Self::Portable => portable::code_dots(codes, stride, query, out),
        }
    }
}

/// Largest magnitude of a finite row, 8 partial maxima wide so it vectorises.
#[inline(always)]
pub(crate) fn max_abs(row: &[f32]) -> f32 {
    let mut lanes = [0.0f32; 8];
    let chunks = row.chunks_exact(8);
    let rest = chunks.remainder().iter().fold(0.0f32, |m, v| fmax(m, v.abs()));
    for c in chunks {
        for (l, v) in lanes.iter_mut().zip(c) {
            *l = fmax(*l, v.abs());
        }
    }
    lanes.iter().fold(rest, |m, &v| fmax(m, v))
}

/// Max of two non-NaN floats (a plain compare, without `f32::max`'s NaN handling).
#[inline(always)]
pub(crate) fn fmax(a: f32, b: f32) -> f32 {
    if b > a {
        b
    } else {
        a
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) fn has_avx2_fma() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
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

    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn sums_of_squares<const N: usize>(rows: [&[f32]; N], dim: usize) -> [f64; N] {
        super::sums_of_squares_with(rows, dim)
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn scale_row(row: &[f32], norm: f64, out: &mut [f32]) {
        super::scale_row_with(row, norm, out)
    }

    /// Integer dots of `u8` rows with an `i8` query, four rows at a time so each query load serves four rows;
    /// `mac(acc, rows, query)` adds the 4-byte dot products of each 32-bit lane to `acc`.
    #[inline(always)]
    unsafe fn code_dots(
        codes: &[u8],
        stride: usize,
        query: &[i8],
        out: &mut [i32],
        mac: impl Fn(__m256i, __m256i, __m256i) -> __m256i,
    ) {
        assert!(stride % 32 == 0 && query.len() >= stride && codes.len() >= out.len() * stride);
        let (pc, pq) = (codes.as_ptr(), query.as_ptr());
        let rows = out.len();
        let mut r = 0;
        while r + 4 <= rows {
            let base = pc.add(r * stride);
            let mut acc = [_mm256_setzero_si256(); 4];
            for i in (0..stride).step_by(32) {
                let q = _mm256_loadu_si256(pq.add(i) as *const __m256i);
                for (k, slot) in acc.iter_mut().enumerate() {
                    *slot = mac(*slot, _mm256_loadu_si256(base.add(k * stride + i) as *const __m256i), q);
                }
            }
            // Per 128-bit half: [sum0, sum1, sum2, sum3] after three horizontal adds; then add the halves.
            let s = _mm256_hadd_epi32(_mm256_hadd_epi32(acc[0], acc[1]), _mm256_hadd_epi32(acc[2], acc[3]));
            let v = _mm_add_epi32(_mm256_castsi256_si128(s), _mm256_extracti128_si256::<1>(s));
            _mm_storeu_si128(out.as_mut_ptr().add(r) as *mut __m128i, v);
            r += 4;
        }
        while r < rows {
            let base = pc.add(r * stride);
            let mut acc = _mm256_setzero_si256();
            for i in (0..stride).step_by(32) {
                let q = _mm256_loadu_si256(pq.add(i) as *const __m256i);
                acc = mac(acc, _mm256_loadu_si256(base.add(i) as *const __m256i), q);
            }
            let lanes: [i32; 8] = std::mem::transmute(acc);
            out[r] = lanes.iter().sum();
            r += 1;
        }
    }

    /// `maddubs` makes 16-bit pair sums (no saturation for query codes within 63), `madd` with ones widens them.
    #[target_feature(enable = "avx2")]
    pub unsafe fn code_dots_avx2(codes: &[u8], stride: usize, query: &[i8], out: &mut [i32]) {
        let ones = _mm256_set1_epi16(1);
        code_dots(codes, stride, query, out, |acc, x, q| {
            _mm256_add_epi32(acc, _mm256_madd_epi16(_mm256_maddubs_epi16(x, q), ones))
        })
    }

    /// One `vpdpbusd` per 32 bytes (no intermediate saturation): half the multiply-port work of the AVX2 form.
    /// Written as inline assembly (EVEX encoding, AVX-512 VNNI + VL) so the crate needs no newer compiler for
    /// the intrinsic.
    #[target_feature(enable = "avx2")]
    pub unsafe fn code_dots_vnni(codes: &[u8], stride: usize, query: &[i8], out: &mut [i32]) {
        code_dots(codes, stride, query, out, |mut acc, x, q| {
            std::arch::asm!(
                "vpdpbusd {acc}, {x}, {q}",
                acc = inout(ymm_reg) acc,
                x = in(ymm_reg) x,
                q = in(ymm_reg) q,
                options(pure, nomem, nostack, preserves_flags)
            );
            acc
        })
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

    pub fn code_dots(codes: &[u8], stride: usize, query: &[i8], out: &mut [i32]) {
        for (row, slot) in codes.chunks_exact(stride).zip(out) {
            *slot = row.iter().zip(query).map(|(&x, &q)| x as i32 * q as i32).sum();
        }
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
pub(crate) mod tests {
    use super::*;

    /// Every integer kernel this CPU can run.
    pub(crate) fn kernels() -> Vec<CodeKernel> {
        let mut kernels = vec![CodeKernel::Portable, CodeKernel::detect()];
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            kernels.push(CodeKernel::Avx2);
        }
        kernels
    }

    #[test]
    fn code_kernels_agree() {
        for kernel in kernels() {
            let m = kernel.query_code_max() as i32;
            for (rows, stride) in [(0usize, 32usize), (1, 32), (5, 64), (9, 416)] {
                // Extremes included: stored codes 1 and 255 against query codes +-max are the saturation corner.
                let codes: Vec<u8> = (0..rows * stride).map(|i| [1u8, 255, 128, (i * 37 % 255) as u8 + 1][i % 4]).collect();
                let query: Vec<i8> =
                    (0..stride).map(|i| [m, -m, m, (i as i32 * 11) % (2 * m + 1) - m][i % 4] as i8).collect();
                let naive: Vec<i32> = codes
                    .chunks_exact(stride)
                    .map(|r| r.iter().zip(&query).map(|(&x, &q)| x as i32 * q as i32).sum())
                    .collect();
                let mut ours = vec![0; rows];
                kernel.dots(&codes, stride, &query, &mut ours);
                assert_eq!(ours, naive, "{kernel:?}, rows {rows}, stride {stride}");
            }
        }
    }

    #[test]
    fn scaling_equals_division_bit_for_bit() {
        let mut next = crate::test_rng::xorshift64(0x2545_F491_4F6C_DD1Du64);
        let mut out = Vec::new();
        for _ in 0..2000 {
            // Random values and norms, plus norms that put v / norm on or next to an f32 rounding midpoint.
            let row: Vec<f32> = (0..37).map(|_| f32::from_bits((next() as u32 & 0x807f_ffff) | 0x3f00_0000)).collect();
            let mid = f64::from_bits((1.0f64.to_bits() & !((1 << 29) - 1)) | (1 << 28)) * 0.75;
            for norm in [1.0 + (next() % 1000) as f64 / 7.0, row[0] as f64 / mid, row[1] as f64 / f64::from_bits(mid.to_bits() + 1), 3e-30] {
                out.clear();
                scale_row(&row, norm.abs(), &mut out);
                let exact: Vec<u32> = row.iter().map(|v| ((*v as f64 / norm.abs()) as f32).to_bits()).collect();
                assert_eq!(out.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), exact, "norm {norm}");
            }
        }
        // Subnormal results and zeros too.
        out.clear();
        let row = [1e-30f32, -0.0, 0.0, f32::MIN_POSITIVE];
        scale_row(&row, 1e10, &mut out);
        assert_eq!(out.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), row.map(|v| ((v as f64 / 1e10) as f32).to_bits()));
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
