//! The native CPU voter of Alg. 11–12, chosen on CPU adapters (lavapipe, llvmpipe, WARP) where
//! it beats the emulated atomics of the GPU kernels: a column gather, hand-arranged for speed
//! (FMA/AVX2 and AVX-512 builds of the hot loops, an 8-lane addition a vote), giving the same
//! integer sums as the kernels' CPU twin ([`super::twin`]).

use super::grid::{split_slice, HoughGrid, Peak, VotePoint, DISTANCE_WINDOW};
use super::HoughVoter;
use crate::error::Result;

mod scan;
mod target;
use scan::scan_column;
use target::VoteColumn;

/// The native CPU voter (used on CPU adapters, where it beats emulated atomics): a column
/// gather. Angle columns are summed two at a time from the points whose vote window covers
/// either (the points are sorted by angle, so they form at most two runs), in buffers that stay
/// in the L1 cache, and the candidates of a column are found as soon as its two neighbours are
/// done. No accumulator larger than four columns is ever held. The sums are the same integers as
/// [`super::vote_chunk`]'s, so the peaks equal [`super::peaks_chunk`]'s.
///
/// `first_angle`/`angles` is the range of interior columns. Points are best passed sorted by
/// angle (as [`super::hough`] does); others are sorted here, and points with an angle outside the grid
/// are ignored.
pub fn gather_chunk(grid: &HoughGrid, points: &[VotePoint], first_angle: u32, angles: u32, min_score: u32) -> Vec<Peak> {
    #[cfg(target_arch = "x86_64")]
    if crate::cpu::has_avx512() {
        // SAFETY: the CPU has the build's features (`has_avx512`).
        return unsafe { gather_chunk_avx512(grid, points, first_angle, angles, min_score) };
    }
    #[cfg(target_arch = "x86_64")]
    if crate::cpu::has_avx2_fma() {
        // SAFETY: the CPU has the build's features (`has_avx2_fma`).
        return unsafe { gather_chunk_avx2(grid, points, first_angle, angles, min_score) };
    }
    gather_chunk_generic::<false, false>(grid, points, first_angle, angles, min_score)
}

/// [`gather_chunk`] compiled with FMA and AVX2.
///
/// # Safety
/// The CPU must have FMA, SSE4.1 and AVX2 ([`crate::cpu::has_avx2_fma`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma,sse4.1,avx2")]
unsafe fn gather_chunk_avx2(grid: &HoughGrid, points: &[VotePoint], first_angle: u32, angles: u32, min_score: u32) -> Vec<Peak> {
    gather_chunk_generic::<true, false>(grid, points, first_angle, angles, min_score)
}

/// [`gather_chunk`] compiled with AVX-512 as well, whose votes' cells and weights are found
/// sixteen points to a vector ([`VoteColumn::targets16`]).
///
/// # Safety
/// The CPU must have the features of [`crate::cpu::has_avx512`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma,sse4.1,avx2,avx512f,avx512vl,avx512bw,avx512dq")]
unsafe fn gather_chunk_avx512(grid: &HoughGrid, points: &[VotePoint], first_angle: u32, angles: u32, min_score: u32) -> Vec<Peak> {
    gather_chunk_generic::<true, true>(grid, points, first_angle, angles, min_score)
}

/// `AVX2`: the build compiled with AVX2 (called only where the CPU has it), whose peak test uses
/// its intrinsics; `AVX512`: the build compiled with AVX-512 too (only with `AVX2`), whose votes
/// are targeted sixteen at a time.
#[inline(always)]
fn gather_chunk_generic<const AVX2: bool, const AVX512: bool>(grid: &HoughGrid, points: &[VotePoint], first_angle: u32, angles: u32, min_score: u32) -> Vec<Peak> {
    let a_cells = grid.angle_cells;
    let sorted: std::borrow::Cow<'_, [VotePoint]> = if points.windows(2).all(|w| w[0].angle <= w[1].angle) && points.last().is_none_or(|p| p.angle < a_cells) {
        std::borrow::Cow::Borrowed(points)
    } else {
        let mut v: Vec<VotePoint> = points.iter().filter(|p| p.angle < a_cells).copied().collect();
        v.sort_by_key(|p| p.angle);
        std::borrow::Cow::Owned(v)
    };
    let points: &[VotePoint] = &sorted;
    let soa = SortedPoints::new(points);
    let d = grid.distance_cells as usize;
    // start[a]..start[a+1]: the points of angle a.
    let mut start = vec![0usize; a_cells as usize + 1];
    for p in points {
        start[p.angle as usize + 1] += 1;
    }
    for a in 0..a_cells as usize {
        start[a + 1] += start[a];
    }
    let angle_of = |j: u32| (first_angle + a_cells - 1 + j) % a_cells;
    let reach_span = reach_span(grid, points);
    // A ring of four columns, filled two at a time (one pass over the points for both: their
    // loads and the loop shared, and the votes of a point go to two buffers, so that one vote's
    // read of its cells waits less often on the store of the vote before it; the first call on
    // the example 137–149 → 123–136 ms, while four at a time was slower than one). Column j + 2
    // is the furthest filled while column j is scanned, and takes the place of j − 2; a column
    // whose neighbour is across the seam of the angles is filled alone.
    let mut storage = [AlignedColumn::new(d), AlignedColumn::new(d), AlignedColumn::new(d), AlignedColumn::new(d)];
    let [s0, s1, s2, s3] = &mut storage;
    let mut cols = [s0.padded(), s1.padded(), s2.padded(), s3.padded()];
    let mut spans = [(0usize, 0usize); 4];
    let mut filled = 0u32;
    let mut out = Vec::new();
    for j in 1..=angles {
        while filled <= j + 1 {
            let (f, k) = (filled, (filled % 4) as usize);
            let la = angle_of(f);
            if f < angles + 1 && la + 1 < a_cells {
                let [c0, c1, c2, c3] = &mut cols;
                let (a, b) = match k {
                    0 => (c0, c1),
                    1 => (c1, c2),
                    2 => (c2, c3),
                    _ => (c3, c0),
                };
                let (mut sa, mut sb) = (spans[k], spans[(k + 1) % 4]);
                fill_pair::<AVX512>(grid, &soa, &start, la, reach_span, a, &mut sa, b, &mut sb);
                spans[k] = sa;
                spans[(k + 1) % 4] = sb;
                filled += 2;
            } else {
                fill_angle::<AVX512>(grid, &soa, &start, la, reach_span, cols[k], &mut spans[k]);
                filled += 1;
            }
        }
        let column = |k: u32| &cols[(k % 4) as usize][MARGIN..MARGIN + d];
        let la = angle_of(j);
        scan_column::<AVX2>(grid, la, (column(j - 1), column(j), column(j + 1)), spans[(j % 4) as usize], min_score, &mut out);
    }
    out
}

/// The cells any vote of `points` can touch, at any angle: a point at distance r from the origin
/// votes within r / resolution cells of the centre cell (|x cos + y sin| <= r), plus the window
/// and a cell for rounding. Columns are cleared and scanned over this band only.
#[inline(always)]
fn reach_span(grid: &HoughGrid, points: &[VotePoint]) -> (usize, usize) {
    let reach = points.iter().fold(0.0f32, |m, p| m.max(p.x.mul_add(p.x, p.y * p.y))).sqrt() * 1.0001 / grid.resolution as f32;
    let cells = if reach.is_finite() { (reach.ceil() as usize).saturating_add(DISTANCE_WINDOW as usize + 1) } else { usize::MAX };
    let centre = grid.centre_cell as usize;
    (centre.saturating_sub(cells), centre.saturating_add(cells).saturating_add(1).min(grid.distance_cells as usize))
}

/// The points of a gather call in angle order as three arrays (x, y and the angle cell), so that
/// the first phase of a batch of votes reads eight points' coordinates in one load each.
struct SortedPoints {
    x: Vec<f32>,
    y: Vec<f32>,
    angle: Vec<i32>,
}

impl SortedPoints {
    fn new(points: &[VotePoint]) -> Self {
        // Angles are below the number of angle cells (at most 18 000, at 0.01°), so they fit an i32.
        SortedPoints { x: points.iter().map(|p| p.x).collect(), y: points.iter().map(|p| p.y).collect(), angle: points.iter().map(|p| p.angle as i32).collect() }
    }
}

/// Cells of margin on each side of a column buffer (a multiple of four): a vote's eight lanes
/// start at most this far outside the column, so a vote is always one 8-lane addition; what
/// lands in the margins is never read.
const MARGIN: usize = 8;

/// A column buffer of `len` cells and the margins, whose first cell is 16-byte aligned: the
/// votes' 8-lane additions start at a multiple of four cells, so that fewer of them straddle two
/// cache lines, and a vote that overlaps another either starts at the same cell or shares only
/// half of its lanes with it.
struct AlignedColumn {
    quads: Vec<[u32; 4]>,
    len: usize,
}

impl AlignedColumn {
    fn new(len: usize) -> Self {
        AlignedColumn { quads: vec![[0; 4]; (len + 2 * MARGIN).div_ceil(4)], len }
    }

    /// The column with its margins: its cells are `MARGIN..MARGIN + len`.
    fn padded(&mut self) -> &mut [u32] {
        &mut self.quads.as_flattened_mut()[..self.len + 2 * MARGIN]
    }
}

/// Fill `buf` with the column of angle `la` from the points sorted by angle (`start[a]` is the
/// first point of angle `a`). The buffer is padded: the column's cells are `MARGIN..len − MARGIN`.
/// `reach` holds every cell a vote can touch; the buffer remembers in `span` the cells of its
/// last fill (all others are zero): `reach`, or nothing when no point voted, so that refilling
/// clears and scanning reads only that span.
#[inline(always)]
fn fill_angle<const AVX512: bool>(grid: &HoughGrid, points: &SortedPoints, start: &[usize], la: u32, reach: (usize, usize), buf: &mut [u32], span: &mut (usize, usize)) {
    let a_cells = grid.angle_cells;
    let window = i64::from(grid.window);
    buf[MARGIN + span.0..MARGIN + span.1].fill(0);
    *span = (0, 0);
    let lo = i64::from(la) - window;
    let hi = i64::from(la) + window;
    for (r0, r1, offset) in seam_runs(lo, hi, a_cells) {
        if r0 <= r1 {
            let run = start[r0 as usize]..start[r1 as usize + 1];
            if !run.is_empty() {
                // At the default resolution of 1 px the scaling is exact and is skipped.
                if grid.resolution == 1.0 {
                    fill_columns::<true, false, AVX512>(grid, points, run, la, offset, buf, &mut []);
                } else {
                    fill_columns::<false, false, AVX512>(grid, points, run, la, offset, buf, &mut []);
                }
                *span = reach;
            }
        }
    }
}

/// The window [lo, hi] of point angles (it may reach past either end of the `a_cells` angle
/// cells), split at the seam into at most two runs of cells `(first, last, offset)`: the angles
/// of a run's points are `offset` away from the window's. An empty run has first > last.
#[inline(always)]
fn seam_runs(lo: i64, hi: i64, a_cells: u32) -> [(i64, i64, i32); 2] {
    let a = i64::from(a_cells);
    if lo < 0 {
        [(0, hi, 0), (lo + a, a - 1, -(a_cells as i32))]
    } else if hi >= a {
        [(lo, a - 1, 0), (0, hi - a, a_cells as i32)]
    } else {
        [(lo, hi, 0), (1, 0, 0)]
    }
}

/// [`fill_angle`] for the columns of angles `la` and `la + 1` (< the number of angle cells) at
/// once, into the padded buffers `a` and `b`: the points of the union of their windows, each voting in the column
/// whose window covers it (the weights past the window are zeros).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn fill_pair<const AVX512: bool>(
    grid: &HoughGrid,
    points: &SortedPoints,
    start: &[usize],
    la: u32,
    reach: (usize, usize),
    a: &mut [u32],
    span_a: &mut (usize, usize),
    b: &mut [u32],
    span_b: &mut (usize, usize),
) {
    let a_cells = grid.angle_cells;
    let window = i64::from(grid.window);
    a[MARGIN + span_a.0..MARGIN + span_a.1].fill(0);
    b[MARGIN + span_b.0..MARGIN + span_b.1].fill(0);
    *span_a = (0, 0);
    *span_b = (0, 0);
    let lo = i64::from(la) - window;
    let hi = i64::from(la) + 1 + window;
    for (r0, r1, offset) in seam_runs(lo, hi, a_cells) {
        if r0 <= r1 {
            let run = start[r0 as usize]..start[r1 as usize + 1];
            if !run.is_empty() {
                if grid.resolution == 1.0 {
                    fill_columns::<true, true, AVX512>(grid, points, run, la, offset, a, b);
                } else {
                    fill_columns::<false, true, AVX512>(grid, points, run, la, offset, a, b);
                }
                *span_a = reach;
                *span_b = reach;
            }
        }
    }
}

/// Add the votes of the points `run` (their window covers angle `la`, or with `PAIR` `la` or
/// `la + 1`; their angle plus `offset` is within the window) to the padded column `a` (and with
/// `PAIR` the column of `la + 1` to `b`, of the same length; otherwise `b` is unused).
///
/// The run is voted as four far-apart streams of equal length, and the rest: consecutive points
/// of one line hit the same or neighbouring cells, and a read of cells still being written by
/// the previous vote stalls, so the votes of the four streams are made in turn. They go in
/// batches of K points of each stream in two phases: first the first cell and the weights of each
/// vote (no memory written, so the compiler vectorises it over the points, eight to a load), then
/// the additions, the four streams in turn. The additions' loop then keeps its few values in
/// registers (the one-phase loop spilled its constants to the stack).
#[inline(always)]
fn fill_columns<const UNIT_RESOLUTION: bool, const PAIR: bool, const AVX512: bool>(
    grid: &HoughGrid,
    points: &SortedPoints,
    run: std::ops::Range<usize>,
    la: u32,
    offset: i32,
    a: &mut [u32],
    b: &mut [u32],
) {
    let inv = 1.0 / grid.resolution as f32;
    let [ca, sa] = grid.trig[la as usize];
    let [cb, sb] = if PAIR { grid.trig[la as usize + 1] } else { [ca, sa] };
    // The first of the five cells of a vote, relative to the point's own cell.
    let first = grid.centre_cell as i32 - DISTANCE_WINDOW;
    let base_a = offset - la as i32;
    let base_b = base_a - 1;
    let outside = grid.window + 1;
    let weights = &grid.weights_shifted[..];
    let (xs, ys, angles) = (&points.x[run.clone()], &points.y[run.clone()], &points.angle[run]);
    let cells = (a.len() - 2 * MARGIN) as i32;
    let column_a = VoteColumn { c: ca, s: sa, base: base_a, first, inv, cells, outside };
    let column_b = VoteColumn { c: cb, s: sb, base: base_b, ..column_a };
    let quarter = xs.len() / 4;
    const K: usize = 16;
    let mut starts_a = [0u32; 4 * K];
    let mut rows_a = [0u32; 4 * K];
    let mut starts_b = [0u32; 4 * K];
    let mut rows_b = [0u32; 4 * K];
    let batches = quarter / K;
    for bi in 0..batches {
        for si in 0..4 {
            let o = si * quarter + bi * K;
            let (x, y, an) = (&xs[o..o + K], &ys[o..o + K], &angles[o..o + K]);
            #[cfg(target_arch = "x86_64")]
            if AVX512 {
                let lanes = si * K..si * K + K;
                if let (Ok(x), Ok(y), Ok(an), Ok(sa), Ok(ra)) = (
                    <&[f32; K]>::try_from(x),
                    <&[f32; K]>::try_from(y),
                    <&[i32; K]>::try_from(an),
                    <&mut [u32; K]>::try_from(&mut starts_a[lanes.clone()]),
                    <&mut [u32; K]>::try_from(&mut rows_a[lanes.clone()]),
                ) {
                    // SAFETY: `AVX512` is true only in the build that runs where the CPU has
                    // the features of `targets16` (`gather_chunk_avx512`).
                    unsafe { column_a.targets16::<UNIT_RESOLUTION>(x, y, an, sa, ra) };
                    if PAIR {
                        if let (Ok(sb), Ok(rb)) = (<&mut [u32; K]>::try_from(&mut starts_b[lanes.clone()]), <&mut [u32; K]>::try_from(&mut rows_b[lanes])) {
                            // SAFETY: as above.
                            unsafe { column_b.targets16::<UNIT_RESOLUTION>(x, y, an, sb, rb) };
                        }
                    }
                    continue;
                }
            }
            for j in 0..K {
                (starts_a[si * K + j], rows_a[si * K + j]) = column_a.target::<UNIT_RESOLUTION>(x[j], y[j], an[j]);
                if PAIR {
                    (starts_b[si * K + j], rows_b[si * K + j]) = column_b.target::<UNIT_RESOLUTION>(x[j], y[j], an[j]);
                }
            }
        }
        for j in 0..K {
            for si in 0..4 {
                add_vote(a, starts_a[si * K + j], &weights[rows_a[si * K + j] as usize]);
                if PAIR {
                    add_vote(b, starts_b[si * K + j], &weights[rows_b[si * K + j] as usize]);
                }
            }
        }
    }
    // The rest, one by one (a loop body rather than a closure, which would be compiled without
    // the caller's CPU features).
    let rest = (batches * K..quarter).flat_map(|i| [i, quarter + i, 2 * quarter + i, 3 * quarter + i]).chain(4 * quarter..xs.len());
    for i in rest {
        let (cell, row) = column_a.target::<UNIT_RESOLUTION>(xs[i], ys[i], angles[i]);
        add_vote(a, cell, &weights[row as usize]);
        if PAIR {
            let (cell, row) = column_b.target::<UNIT_RESOLUTION>(xs[i], ys[i], angles[i]);
            add_vote(b, cell, &weights[row as usize]);
        }
    }
}

/// One vote of [`fill_columns`]: the eight lanes of `w` (five weights, three zeros) added to the
/// padded column from lane `start` on (inside the buffer by construction), as one 8-lane
/// addition. The sums wrap: the margins are never cleared (the column's own cells never come
/// near 2^32).
#[inline(always)]
fn add_vote(buf: &mut [u32], start: u32, w: &[u32; 8]) {
    let start = start as usize;
    if let Some(cells) = buf.get_mut(start..start + 8) {
        for j in 0..8 {
            cells[j] = cells[j].wrapping_add(w[j]);
        }
    }
}

/// The native CPU voter ([`gather_chunk`] over slices and angle ranges on the rayon pool): the
/// same integer sums and candidates as the GPU voter.
#[derive(Clone, Copy, Debug, Default)]
pub struct CpuVoter {
    /// Largest chunk in cells; 0 means one chunk per slice.
    pub max_chunk_cells: u64,
}

impl HoughVoter for CpuVoter {
    fn vote(&self, grid: &HoughGrid, slices: &[Vec<VotePoint>], min_score: u32) -> Result<Vec<Vec<Peak>>> {
        use rayon::prelude::*;
        // Enough chunks to keep every thread busy even for a one-slice call.
        let threads = rayon::current_num_threads().max(1);
        let per_slice = (2 * threads).div_ceil(slices.len().max(1)).max(1) as u64;
        let by_threads = grid.chunk_cells(grid.angle_cells.div_ceil(per_slice as u32));
        let max_cells = if self.max_chunk_cells == 0 { by_threads } else { self.max_chunk_cells.min(by_threads) };
        let parts = split_slice(grid, max_cells);
        let tasks: Vec<(usize, u32, u32)> = (0..slices.len()).flat_map(|s| parts.iter().map(move |&(f, n)| (s, f, n))).collect();
        let found: Vec<(usize, Vec<Peak>)> =
            tasks.par_iter().map(|&(s, first, angles)| (s, gather_chunk(grid, &slices[s], first, angles, min_score))).collect();
        let mut out = vec![Vec::new(); slices.len()];
        for (s, c) in found {
            out[s].extend(c);
        }
        for r in &mut out {
            r.sort_by_key(|c| (c.angle, c.distance));
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hough::grid::grid;
    use crate::hough::{peaks_chunk, vote_chunk, ChunkInfo};
    use crate::params::HoughParams;

    fn peaks(c: Vec<crate::hough::Candidate>) -> Vec<Peak> {
        c.into_iter().map(Peak::from).collect()
    }

    /// [`gather_chunk`] by every build this CPU runs (the plain one, the AVX2 and the AVX-512
    /// builds where it has them), which must give the same candidates; those candidates.
    fn every_build(g: &HoughGrid, pts: &[VotePoint], first: u32, angles: u32, min_score: u32) -> Vec<Peak> {
        let plain = gather_chunk_generic::<false, false>(g, pts, first, angles, min_score);
        #[cfg(target_arch = "x86_64")]
        {
            if crate::cpu::has_avx2_fma() {
                // SAFETY: the CPU has the build's features.
                assert_eq!(unsafe { gather_chunk_avx2(g, pts, first, angles, min_score) }, plain, "the AVX2 build");
            }
            if crate::cpu::has_avx512() {
                // SAFETY: as above.
                assert_eq!(unsafe { gather_chunk_avx512(g, pts, first, angles, min_score) }, plain, "the AVX-512 build");
            }
        }
        assert_eq!(gather_chunk(g, pts, first, angles, min_score), plain);
        plain
    }

    /// The builds of [`fill_angle`] and [`fill_pair`] this CPU runs: `false` (the votes targeted
    /// one point at a time), and `true` (sixteen at a time, AVX-512) where it has the features.
    fn fill_builds() -> Vec<bool> {
        let mut b = vec![false];
        if crate::cpu::has_avx512() {
            b.push(true);
        }
        b
    }

    /// A seeded xorshift stream of values in [0, 1), `steps` apart.
    fn uniform(seed: u64, steps: u64) -> impl FnMut() -> f32 {
        let mut next = crate::testing::xorshift(seed);
        move || (next() % steps) as f32 / steps as f32
    }

    #[test]
    fn chunked_voting_equals_whole_slice_voting() {
        let g = grid();
        let mut rnd = uniform(12345u64, 10_000);
        let pts: Vec<VotePoint> =
            (0..300).map(|_| VotePoint { x: rnd() * 300.0 - 150.0, y: rnd() * 200.0 - 100.0, angle: (rnd() * 1799.0) as u32, _pad: 0 }).collect();
        let whole = CpuVoter::default().vote(&g, &[pts.clone()], 0).unwrap();
        let chunked = CpuVoter { max_chunk_cells: g.chunk_cells(250) }.vote(&g, &[pts], 0).unwrap();
        assert_eq!(whole, chunked);
    }

    #[test]
    fn plain_and_vector_builds_of_the_gather_agree() {
        // `gather_chunk` runs the widest build the CPU has; the plain build (compiled without
        // the features) and every other build it runs must give the same candidates, points near
        // the edges of the distance range included.
        let g = grid();
        let mut rnd = uniform(99u64, 100_000);
        let reach = g.centre_cell as f32 * g.resolution as f32;
        let mut pts: Vec<VotePoint> =
            (0..2000).map(|_| VotePoint { x: rnd() * 300.0 - 150.0, y: rnd() * 200.0 - 100.0, angle: (rnd() * 1799.0) as u32, _pad: 0 }).collect();
        pts.extend((0..200).map(|i| VotePoint { x: if i % 2 == 0 { reach - 1.0 } else { 1.0 - reach }, y: 0.0, angle: (i * 9) % 1800, _pad: 0 }));
        pts.sort_by_key(|p| p.angle);
        let fast = every_build(&g, &pts, 0, g.angle_cells, 0);
        assert!(!fast.is_empty());
        // Chunks of the angles, each with the halo of its first and last column.
        let parts: Vec<Peak> = [(0, 450), (450, 900), (1350, 450)].into_iter().flat_map(|(f, n)| every_build(&g, &pts, f, n, 0)).collect();
        assert_eq!(parts, fast);
        let chunk =
            ChunkInfo { first_angle: 0, angles: g.angle_cells, columns: g.angle_cells + 2, acc_offset: 0, point_offset: 0, point_count: 0, _pad: [0; 2] };
        let mut acc = vec![0u32; g.chunk_cells(g.angle_cells) as usize];
        vote_chunk(&g, &pts, &chunk, &mut acc);
        assert_eq!(peaks(peaks_chunk(&g, &chunk, 0, &acc, 0)), fast);

        // Points on a small circle, each oriented along its radius: their votes reach the very
        // edge of the band of cells the gather clears and scans (it is bounded by the largest
        // radius), at every angle, with a half-cell radius so that rounding is tested too.
        let mut ring: Vec<VotePoint> = (0..1800u32)
            .map(|a| {
                let t = f64::from(a) * g.angle_step;
                let r = 37.5f64;
                VotePoint { x: (r * t.cos()) as f32, y: (r * t.sin()) as f32, angle: a, _pad: 0 }
            })
            .collect();
        ring.sort_by_key(|p| p.angle);
        let fast = every_build(&g, &ring, 0, g.angle_cells, 0);
        assert!(!fast.is_empty());
        let mut acc = vec![0u32; g.chunk_cells(g.angle_cells) as usize];
        vote_chunk(&g, &ring, &chunk, &mut acc);
        assert_eq!(peaks(peaks_chunk(&g, &chunk, 0, &acc, 0)), fast);
    }

    #[test]
    fn a_refilled_column_equals_the_twins_column() {
        // Points in a small disc off the origin, so that the band of cells the gather clears
        // is much narrower than the column; one buffer refilled for angle after angle must
        // equal the twin's accumulator column each time (a vote outside the band would
        // survive the clearing).
        // At the default resolution (1 px, where the gather skips the scaling) and another.
        for g in [grid(), HoughGrid::new(&HoughParams { distance_resolution_px: 0.7, ..HoughParams::default() }, 200.0)] {
            refilled_columns_equal_the_twin(&g);
        }
    }

    fn refilled_columns_equal_the_twin(g: &HoughGrid) {
        let mut rnd = uniform(7u64, 100_000);
        // A ring of radius 55.5 whose points are oriented along their radius (their own column
        // sees them at distance ±55.5, which rounds outwards), and random points inside it.
        let mut pts: Vec<VotePoint> = (0..3000u32)
            .map(|i| {
                if i % 3 == 0 {
                    let a = (i / 3) % g.angle_cells;
                    let t = f64::from(a) * g.angle_step + if i % 2 == 0 { 0.0 } else { std::f64::consts::PI };
                    VotePoint { x: (55.5 * t.cos()) as f32, y: (55.5 * t.sin()) as f32, angle: a, _pad: 0 }
                } else {
                    let (t, r) = (rnd() * std::f32::consts::TAU, rnd() * 55.0);
                    VotePoint { x: r * t.cos(), y: r * t.sin(), angle: (rnd() * 1799.0) as u32, _pad: 0 }
                }
            })
            .collect();
        pts.sort_by_key(|p| p.angle);
        let span = reach_span(g, &pts);
        assert!(span.1 - span.0 < g.distance_cells as usize / 2, "{span:?}");
        let mut start = vec![0usize; g.angle_cells as usize + 1];
        for p in &pts {
            start[p.angle as usize + 1] += 1;
        }
        for a in 0..g.angle_cells as usize {
            start[a + 1] += start[a];
        }
        let chunk =
            ChunkInfo { first_angle: 0, angles: g.angle_cells, columns: g.angle_cells + 2, acc_offset: 0, point_offset: 0, point_count: 0, _pad: [0; 2] };
        let mut acc = vec![0u32; g.chunk_cells(g.angle_cells) as usize];
        vote_chunk(g, &pts, &chunk, &mut acc);
        let stride = g.distance_cells as usize;
        let padded = stride + 2 * MARGIN;
        let (mut buf, mut last) = (vec![0u32; padded], (0, 0));
        let soa = SortedPoints::new(&pts);
        let (mut other, mut last_other) = (vec![0u32; padded], (0, 0));
        let last_pair = g.angle_cells - 2;
        for wide in fill_builds() {
            for la in [5u32, 900, 1799, 0, 450, 451, 1250, 600, 1500] {
                if wide {
                    fill_angle::<true>(g, &soa, &start, la, span, &mut buf, &mut last);
                } else {
                    fill_angle::<false>(g, &soa, &start, la, span, &mut buf, &mut last);
                }
                assert_eq!(buf[MARGIN..MARGIN + stride], acc[(la as usize + 1) * stride..][..stride], "angle {la}, wide {wide}");
            }
            // Two columns in one pass, refilled pair after pair, at and near the seam too.
            for la in [5u32, 900, last_pair, 0, 450, 1250, g.window - 1, g.window, last_pair - g.window, 600] {
                if wide {
                    fill_pair::<true>(g, &soa, &start, la, span, &mut buf, &mut last, &mut other, &mut last_other);
                } else {
                    fill_pair::<false>(g, &soa, &start, la, span, &mut buf, &mut last, &mut other, &mut last_other);
                }
                assert_eq!(buf[MARGIN..MARGIN + stride], acc[(la as usize + 1) * stride..][..stride], "pair at {la}, first, wide {wide}");
                assert_eq!(other[MARGIN..MARGIN + stride], acc[(la as usize + 2) * stride..][..stride], "pair at {la}, second, wide {wide}");
            }
        }
    }

    #[test]
    fn votes_past_the_ends_of_a_column_are_dropped_as_the_twin_drops_them() {
        // A grid far smaller than the points' spread: votes fall off both ends of the columns,
        // from one lane past either end (the first cells at -4 ... -1 and near the last cell
        // share a group of four lanes with cells inside) to far beyond (moved into the margins).
        let g = HoughGrid::new(&HoughParams::default(), 20.0);
        let edge = g.centre_cell as f32 * g.resolution as f32;
        let mut rnd = uniform(31u64, 100_000);
        let mut pts: Vec<VotePoint> = (0..4000u32)
            .map(|i| {
                let t = rnd() * std::f32::consts::TAU;
                // Radii sweeping the last cells of the column and past them, a few far outside.
                let r = if i % 10 == 0 { edge * (2.0 + 8.0 * rnd()) } else { edge - 8.0 + 20.0 * rnd() };
                VotePoint { x: r * t.cos(), y: r * t.sin(), angle: (rnd() * 1799.0) as u32, _pad: 0 }
            })
            .collect();
        pts.sort_by_key(|p| p.angle);
        let chunk =
            ChunkInfo { first_angle: 0, angles: g.angle_cells, columns: g.angle_cells + 2, acc_offset: 0, point_offset: 0, point_count: 0, _pad: [0; 2] };
        let mut acc = vec![0u32; g.chunk_cells(g.angle_cells) as usize];
        vote_chunk(&g, &pts, &chunk, &mut acc);
        let stride = g.distance_cells as usize;
        // Both ends of the column carry votes, so the comparison below can fail at either.
        let column = |la: usize| &acc[(la + 1) * stride..][..stride];
        assert!((0..g.angle_cells as usize).any(|la| column(la)[0] > 0 && column(la)[stride - 1] > 0));
        let mut start = vec![0usize; g.angle_cells as usize + 1];
        for p in &pts {
            start[p.angle as usize + 1] += 1;
        }
        for a in 0..g.angle_cells as usize {
            start[a + 1] += start[a];
        }
        let (soa, span) = (SortedPoints::new(&pts), reach_span(&g, &pts));
        let padded = stride + 2 * MARGIN;
        let (mut buf, mut last, mut other, mut last_other) = (vec![0u32; padded], (0, 0), vec![0u32; padded], (0, 0));
        for wide in fill_builds() {
            for la in [0u32, 7, 900, 1797, 1798] {
                if wide {
                    fill_angle::<true>(&g, &soa, &start, la, span, &mut buf, &mut last);
                } else {
                    fill_angle::<false>(&g, &soa, &start, la, span, &mut buf, &mut last);
                }
                assert_eq!(buf[MARGIN..MARGIN + stride], *column(la as usize), "angle {la}, wide {wide}");
                if wide {
                    fill_pair::<true>(&g, &soa, &start, la, span, &mut buf, &mut last, &mut other, &mut last_other);
                } else {
                    fill_pair::<false>(&g, &soa, &start, la, span, &mut buf, &mut last, &mut other, &mut last_other);
                }
                assert_eq!(buf[MARGIN..MARGIN + stride], *column(la as usize), "pair at {la}, first, wide {wide}");
                assert_eq!(other[MARGIN..MARGIN + stride], *column(la as usize + 1), "pair at {la}, second, wide {wide}");
            }
        }
        let whole = every_build(&g, &pts, 0, g.angle_cells, 0);
        assert_eq!(whole, peaks(peaks_chunk(&g, &chunk, 0, &acc, 0)));
        // Non-finite points vote nowhere (the garbage of their cells lands in the margins).
        let mut with_garbage = pts.clone();
        for (i, bad) in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 1e30, -1e30].into_iter().enumerate() {
            with_garbage.push(VotePoint { x: bad, y: 1.0, angle: 300 * i as u32, _pad: 0 });
            with_garbage.push(VotePoint { x: 1.0, y: bad, angle: 300 * i as u32 + 7, _pad: 0 });
        }
        with_garbage.sort_by_key(|p| p.angle);
        assert_eq!(every_build(&g, &with_garbage, 0, g.angle_cells, 0), whole);
    }
}
