//! Stage 2, the improved Hough transform (§2.2, Alg. 4, 9–19).
//!
//! The distortion parameter is the third dimension of the Hough space: for every distortion
//! slice, each edge point is corrected by that slice's one-parameter model (Alg. 10–11) and votes
//! for the lines near it whose angle is within `max_angle` of its own orientation (Alg. 12). The
//! vote of a point for a line is 1/(1 + d), d its distance to the line. Voting and the search for
//! candidate cells (local maxima) run on the GPU ([`HoughVoter`]); this module prepares the
//! points, selects the lines of each slice, computes the reliability measure v_i (eq. 4), keeps
//! the best slice and hands its lines to line capture and joining ([`crate::lines`]).
//!
//! Cells: angle cell `a` holds the lines whose normal makes the angle a·Δθ with the x axis
//! (0 ≤ a·Δθ < 180°); distance cell `d` holds ρ = (d − centre_cell)·Δρ, ρ measured from the
//! slice's distortion centre: the line is `(x − c)·(cos θ, sin θ) = ρ`.

use glam::DVec2;

use crate::edges::EdgePoint;
use crate::error::Result;
use crate::lines::{self, CapturePoint, LineEquation, LinePoints};
use crate::model::{max_corner_distance, DistortionModel, ModelKind};
use crate::params::{HoughParams, VoteWeight};

/// Fixed-point unit: a vote of weight 1 adds this much to a cell.
pub const VOTE_SCALE: u32 = 1024;
/// Alg. 11 (`id = 2`): a point votes for the distance cells within 2 of its own.
pub const DISTANCE_WINDOW: i32 = 2;

/// An edge point as the vote kernel reads it: position relative to the slice's distortion
/// centre after the slice's correction, and its angle cell. WGSL twin: `VotePoint` in
/// `shaders/hough_vote.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct VotePoint {
    /// x − cx, pixels.
    pub x: f32,
    /// y − cy, pixels.
    pub y: f32,
    /// Angle cell of the point's normal.
    pub angle: u32,
    /// Padding.
    pub _pad: u32,
}
const _: () = assert!(std::mem::size_of::<VotePoint>() == 16);

/// One accumulator chunk: a slice's cells for `angles` consecutive angle cells starting at
/// `first_angle`, plus a halo column on each side. WGSL twin: `ChunkInfo`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ChunkInfo {
    /// First interior angle cell.
    pub first_angle: u32,
    /// Number of interior angle cells.
    pub angles: u32,
    /// `angles + 2`.
    pub columns: u32,
    /// Offset of the chunk's first cell in the accumulator buffer, in cells.
    pub acc_offset: u32,
    /// Offset of the slice's first point in the point buffer.
    pub point_offset: u32,
    /// Number of points of the slice.
    pub point_count: u32,
    /// Padding.
    pub _pad: [u32; 2],
}
const _: () = assert!(std::mem::size_of::<ChunkInfo>() == 32);

/// A candidate cell: a local maximum above the minimum score. WGSL twin: `Candidate`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Candidate {
    /// Index of the chunk in its batch (the voter replaces it with the slice index).
    pub chunk: u32,
    /// Angle cell.
    pub angle: u32,
    /// Distance cell.
    pub distance: u32,
    /// Score in units of 1/[`VOTE_SCALE`].
    pub score: u32,
}
const _: () = assert!(std::mem::size_of::<Candidate>() == 16);

/// The discretisation of one Hough call, shared by the GPU kernels and their CPU twins.
#[derive(Clone, Debug, PartialEq)]
pub struct HoughGrid {
    /// Angle cells over 180°.
    pub angle_cells: u32,
    /// Angle cells voted on each side of a point's own.
    pub window: u32,
    /// Distance cells.
    pub distance_cells: u32,
    /// The cell of ρ = 0.
    pub centre_cell: u32,
    /// Distance resolution Δρ in pixels.
    pub resolution: f64,
    /// Angle resolution Δθ in radians.
    pub angle_step: f64,
    /// (cos, sin) of every angle cell, as uploaded to the GPU.
    pub trig: Vec<[f32; 2]>,
    /// Fixed-point weight of a vote, by angle offset o (cells between the line's angle and the
    /// point's own, 0..=window) and distance offset |nd| (0..=DISTANCE_WINDOW), at
    /// `o·weight_row + |nd|`. See [`VoteWeight`].
    pub weights: Vec<u32>,
    /// Entries per angle offset in `weights` (DISTANCE_WINDOW + 1).
    pub weight_row: u32,
    /// The weights of the five distance cells d−2 … d+2 of a vote, by angle offset, padded with
    /// three zeros (the CPU voter's layout of `weights`: one 8-lane addition a vote).
    pub weights8: Vec<[u32; 8]>,
}

impl HoughGrid {
    /// The grid for an image whose diagonal (between the extreme pixel centres) is `diagonal`:
    /// distances cover ±1.2 diagonals around the centre, as the authors size their score volume.
    pub fn new(params: &HoughParams, diagonal: f64) -> Self {
        let angle_cells = params.angle_cells();
        let window = params.angle_window().min(angle_cells / 2 - 1);
        let res = params.distance_resolution_in_pixels;
        let half = (1.2 * (diagonal / res + 1.0)).ceil() as u32;
        let angle_step = std::f64::consts::PI / f64::from(angle_cells);
        let trig = (0..angle_cells)
            .map(|a| {
                let t = f64::from(a) * angle_step;
                [t.cos() as f32, t.sin() as f32]
            })
            .collect();
        let weight_row = DISTANCE_WINDOW as u32 + 1;
        let mut weights = Vec::with_capacity(((window + 1) * weight_row) as usize);
        for o in 0..=window {
            for nd in 0..weight_row {
                let mut d = f64::from(nd) * res;
                if params.vote_weight == VoteWeight::DistanceAndAngle {
                    d += f64::from(o) * params.angle_resolution_in_degrees;
                }
                weights.push((f64::from(VOTE_SCALE) / (1.0 + d)).round() as u32);
            }
        }
        let weights8 = weights.chunks_exact(weight_row as usize).map(|w| [w[2], w[1], w[0], w[1], w[2], 0, 0, 0]).collect();
        HoughGrid { angle_cells, window, distance_cells: 2 * half + 1, centre_cell: half, resolution: res, angle_step, trig, weights, weight_row, weights8 }
    }

    /// Cells of one chunk of `angles` interior angle cells (halo included).
    pub fn chunk_cells(&self, angles: u32) -> u64 {
        u64::from(angles + 2) * u64::from(self.distance_cells)
    }

    /// The angle cell of the normal of a line with unit tangent `t`.
    pub fn angle_of_tangent(&self, t: DVec2) -> u32 {
        // Normal (t.y, −t.x); its angle modulo π.
        let mut theta = (-t.x).atan2(t.y);
        if theta < 0.0 {
            theta += std::f64::consts::PI;
        }
        let a = (theta / self.angle_step).round() as i64;
        a.rem_euclid(i64::from(self.angle_cells)) as u32
    }

    /// The distance of `p` (relative to the centre) along angle cell `a`, in cells, exactly as the
    /// vote kernel computes it.
    #[inline(always)]
    pub fn rho_cells(&self, p: &VotePoint, a: u32) -> f32 {
        let [c, s] = self.trig[a as usize];
        p.x.mul_add(c, p.y * s) * (1.0 / self.resolution as f32)
    }
}

/// Split a slice's accumulator into chunks of at most `max_cells` cells (halo included).
pub fn split_slice(grid: &HoughGrid, max_cells: u64) -> Vec<(u32, u32)> {
    let per_col = u64::from(grid.distance_cells);
    let max_angles = (max_cells / per_col).saturating_sub(2).max(1) as u32;
    let mut out = Vec::new();
    let mut first = 0;
    while first < grid.angle_cells {
        let n = max_angles.min(grid.angle_cells - first);
        out.push((first, n));
        first += n;
    }
    out
}

/// CPU twin of `shaders/hough_vote.wgsl` for one chunk: `acc` holds `chunk.columns` columns of
/// `distance_cells` cells. The arithmetic of every vote is the kernel's (one fused multiply-add,
/// rounding half to even, the same weight table), so the sums are equal to the GPU's. It is also
/// the voter on CPU adapters, so the loop is arranged for speed: angles and columns advance
/// incrementally and the five distance cells of a vote are added at once when in range.
pub fn vote_chunk(grid: &HoughGrid, points: &[VotePoint], chunk: &ChunkInfo, acc: &mut [u32]) {
    let a_cells = grid.angle_cells;
    let d_cells = grid.distance_cells as i32;
    let stride = grid.distance_cells as usize;
    let centre = grid.centre_cell as i32;
    let inv = 1.0 / grid.resolution as f32;
    let window = grid.window;
    let columns = chunk.columns;
    let first_column_angle = (chunk.first_angle + a_cells - 1) % a_cells;
    let row = grid.weight_row as usize;
    let wmax = DISTANCE_WINDOW as usize;
    debug_assert_eq!(row, wmax + 1);
    for p in points {
        let mut la = (p.angle + a_cells - window) % a_cells;
        let mut column = (la + a_cells - first_column_angle) % a_cells;
        for k in 0..=2 * window {
            if column < columns {
                let [c, s] = grid.trig[la as usize];
                let rho = p.x.mul_add(c, p.y * s) * inv;
                let rb = rho.round_ties_even() as i32 + centre;
                let w = &grid.weights[k.abs_diff(window) as usize * row..][..row];
                let mut col = column;
                while col < columns {
                    let base = col as usize * stride;
                    if rb - DISTANCE_WINDOW >= 0 && rb + DISTANCE_WINDOW < d_cells {
                        let cells = &mut acc[base + (rb - DISTANCE_WINDOW) as usize..][..2 * wmax + 1];
                        for (j, cell) in cells.iter_mut().enumerate() {
                            *cell += w[j.abs_diff(wmax)];
                        }
                    } else {
                        for nd in -DISTANCE_WINDOW..=DISTANCE_WINDOW {
                            let d = rb + nd;
                            if d >= 0 && d < d_cells {
                                acc[base + d as usize] += w[nd.unsigned_abs() as usize];
                            }
                        }
                    }
                    col += a_cells;
                }
            }
            la += 1;
            if la == a_cells {
                la = 0;
            }
            column += 1;
            if column == a_cells {
                column = 0;
            }
        }
    }
}

/// CPU twin of `shaders/hough_peaks.wgsl` for one chunk, sorted by cell.
pub fn peaks_chunk(grid: &HoughGrid, chunk: &ChunkInfo, chunk_index: u32, acc: &[u32], min_score: u32) -> Vec<Candidate> {
    let a_cells = grid.angle_cells;
    let d_cells = grid.distance_cells;
    let mut out = Vec::new();
    for column in 1..=chunk.angles {
        let la = (chunk.first_angle + column - 1) % a_cells;
        for d in 0..d_cells {
            let v = acc[(column * d_cells + d) as usize];
            if v <= min_score {
                continue;
            }
            let col = |c: u32| &acc[(c * d_cells) as usize..((c + 1) * d_cells) as usize];
            let is_max = is_local_max(grid, la, d, v, col(column - 1), col(column), col(column + 1));
            if is_max {
                out.push(Candidate { chunk: chunk_index, angle: la, distance: d, score: v });
            }
        }
    }
    out
}

/// The native CPU voter (used on CPU adapters, where it beats emulated atomics): a column
/// gather. Each angle column is summed on its own from the points whose vote window covers it
/// (the points are sorted by angle, so they form at most two runs), in a buffer that stays in the
/// L1 cache, and the candidates of a column are found as soon as its two neighbours are done.
/// No accumulator larger than three columns is ever held. The sums are the same integers as
/// [`vote_chunk`]'s, so the candidates equal [`peaks_chunk`]'s.
///
/// `first_angle`/`angles` is the range of interior columns. Points are best passed sorted by
/// angle (as [`hough`] does); others are sorted here, and points with an angle outside the grid
/// are ignored.
pub fn gather_chunk(grid: &HoughGrid, points: &[VotePoint], first_angle: u32, angles: u32, slice: u32, min_score: u32) -> Vec<Candidate> {
    #[cfg(target_arch = "x86_64")]
    if has_fma() {
        #[target_feature(enable = "fma,sse4.1,avx2")]
        unsafe fn fast(grid: &HoughGrid, points: &[VotePoint], first_angle: u32, angles: u32, slice: u32, min_score: u32) -> Vec<Candidate> {
            gather_chunk_generic(grid, points, first_angle, angles, slice, min_score)
        }
        // SAFETY: the CPU supports the features the function is compiled with.
        return unsafe { fast(grid, points, first_angle, angles, slice, min_score) };
    }
    gather_chunk_generic(grid, points, first_angle, angles, slice, min_score)
}

#[inline(always)]
fn gather_chunk_generic(grid: &HoughGrid, points: &[VotePoint], first_angle: u32, angles: u32, slice: u32, min_score: u32) -> Vec<Candidate> {
    let a_cells = grid.angle_cells;
    let sorted: std::borrow::Cow<'_, [VotePoint]> = if points.windows(2).all(|w| w[0].angle <= w[1].angle) && points.last().is_none_or(|p| p.angle < a_cells) {
        std::borrow::Cow::Borrowed(points)
    } else {
        let mut v: Vec<VotePoint> = points.iter().filter(|p| p.angle < a_cells).copied().collect();
        v.sort_by_key(|p| p.angle);
        std::borrow::Cow::Owned(v)
    };
    let points: &[VotePoint] = &sorted;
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
    let mut cols = [vec![0u32; d], vec![0u32; d], vec![0u32; d]];
    let mut spans = [(0usize, 0usize); 3];
    fill_angle(grid, points, &start, angle_of(0), reach_span, &mut cols[0], &mut spans[0]);
    fill_angle(grid, points, &start, angle_of(1), reach_span, &mut cols[1], &mut spans[1]);
    let mut out = Vec::new();
    for j in 1..=angles {
        let k = ((j + 1) % 3) as usize;
        fill_angle(grid, points, &start, angle_of(j + 1), reach_span, &mut cols[k], &mut spans[k]);
        let (prev, cur, next) = (&cols[((j - 1) % 3) as usize], &cols[(j % 3) as usize], &cols[((j + 1) % 3) as usize]);
        let (s0, s1) = spans[(j % 3) as usize];
        let la = angle_of(j);
        // Blocks of 16 cells with nothing above the minimum are skipped at once.
        let mut b = s0;
        while b < s1 {
            let e = (b + 16).min(s1);
            let block_max = match cur.get(b..b + 16).and_then(|c| <&[u32; 16]>::try_from(c).ok()) {
                // A whole block: a fixed-size maximum, which the compiler vectorises.
                Some(block) if e == b + 16 => block.iter().fold(0, |m, &v| m.max(v)),
                _ => cur[b..e].iter().copied().max().unwrap_or(0),
            };
            if block_max > min_score {
                for di in b..e {
                    let v = cur[di];
                    if v > min_score && is_local_max(grid, la, di as u32, v, prev, cur, next) {
                        out.push(Candidate { chunk: slice, angle: la, distance: di as u32, score: v });
                    }
                }
            }
            b = e;
        }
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

/// Fill `buf` with the column of angle `la` from the points sorted by angle (`start[a]` is the
/// first point of angle `a`). `reach` holds every cell a vote can touch; the buffer remembers in
/// `span` the cells of its last fill (all others are zero): `reach`, or nothing when no point
/// voted, so that refilling clears and scanning reads only that span.
#[inline(always)]
fn fill_angle(grid: &HoughGrid, points: &[VotePoint], start: &[usize], la: u32, reach: (usize, usize), buf: &mut [u32], span: &mut (usize, usize)) {
    let a_cells = grid.angle_cells;
    let window = i64::from(grid.window);
    buf[span.0..span.1].fill(0);
    *span = (0, 0);
    let lo = i64::from(la) - window;
    let hi = i64::from(la) + window;
    // The window [lo, hi] of point angles, split at the seam; the angles of the second run
    // are `offset` away from the window's.
    let a = i64::from(a_cells);
    let mut runs: [(i64, i64, i32); 2] = [(lo, hi, 0), (1, 0, 0)];
    if lo < 0 {
        runs = [(0, hi, 0), (lo + a, a - 1, -(a_cells as i32))];
    } else if hi >= a {
        runs = [(lo, a - 1, 0), (0, hi - a, a_cells as i32)];
    }
    for (r0, r1, offset) in runs {
        if r0 <= r1 {
            let run = &points[start[r0 as usize]..start[r1 as usize + 1]];
            if !run.is_empty() {
                // At the default resolution of 1 px the scaling is exact and is skipped.
                if grid.resolution == 1.0 {
                    fill_column::<true>(grid, run, la, offset, buf);
                } else {
                    fill_column::<false>(grid, run, la, offset, buf);
                }
                *span = reach;
            }
        }
    }
}

/// Whether the CPU runs the versions of the hot loops compiled with FMA, SSE4.1 and AVX2
/// ([`gather_chunk`], the butterfly of [`select_lines`]): there `mul_add` and `round_ties_even`
/// are single instructions instead of library calls, a vote is one 8-lane addition, and the
/// column scan uses unsigned vector maxima. The results are the same either way.
fn has_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("fma") && std::arch::is_x86_feature_detected!("sse4.1") && std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Add the votes of `run` (points whose window covers angle `la`; their angle plus `offset` is
/// within the window) to column `buf`.
#[inline(always)]
fn fill_column<const UNIT_RESOLUTION: bool>(grid: &HoughGrid, run: &[VotePoint], la: u32, offset: i32, buf: &mut [u32]) {
    let d = buf.len();
    let inv = 1.0 / grid.resolution as f32;
    let [c, s] = grid.trig[la as usize];
    // The first of the five cells of a vote, relative to the point's own cell.
    let first = grid.centre_cell as i32 - DISTANCE_WINDOW;
    let base_angle = offset - la as i32;
    macro_rules! vote {
        ($p:expr) => {{
            let p: &VotePoint = $p;
            if let Some(w) = grid.weights8.get((p.angle as i32 + base_angle).unsigned_abs() as usize) {
                let rho = if UNIT_RESOLUTION { p.x.mul_add(c, p.y * s) } else { p.x.mul_add(c, p.y * s) * inv };
                let start = round_to_cell(rho).wrapping_add(first);
                // One bounds check (`start as u32` is huge for a negative start), and the five
                // weights and three zeros added as one 8-lane vector.
                if let Some(cells) = buf.get_mut(start as u32 as usize..(start as u32 as usize).wrapping_add(8)) {
                    for j in 0..8 {
                        cells[j] += w[j];
                    }
                } else {
                    for (j, wj) in w[..5].iter().enumerate() {
                        let q = start.wrapping_add(j as i32);
                        if q >= 0 && (q as usize) < d {
                            buf[q as usize] += wj;
                        }
                    }
                }
            }
        }};
    }
    // Four far-apart streams of points in turn: consecutive points of one line hit the same or
    // neighbouring cells, and a read of cells still being written by the previous vote stalls.
    let quarter = run.len() / 4;
    let (a, rest) = run.split_at(quarter);
    let (b, rest) = rest.split_at(quarter);
    let (cc, rest) = rest.split_at(quarter);
    let (dd, tail) = rest.split_at(quarter);
    for i in 0..quarter {
        vote!(&a[i]);
        vote!(&b[i]);
        vote!(&cc[i]);
        vote!(&dd[i]);
    }
    for p in tail {
        vote!(p);
    }
}

/// `x.round_ties_even() as i32` for |x| < 2^22 (2^22 cells is far beyond every accumulator),
/// without the saturation checks of `as`: adding 1.5 * 2^23 leaves the rounded integer in the
/// low mantissa bits. Larger, infinite or NaN inputs give some integer of magnitude at least
/// 2^22 (possibly wrapped), outside every accumulator, so they never vote; callers use wrapping
/// or saturating arithmetic on the result.
#[inline(always)]
fn round_to_cell(x: f32) -> i32 {
    const MAGIC: f32 = 12_582_912.0; // 1.5 * 2^23
    ((x + MAGIC).to_bits() as i32).wrapping_sub(MAGIC.to_bits() as i32)
}

/// The tie rule and seam mirroring of `hough_peaks.wgsl`, on three columns.
fn is_local_max(grid: &HoughGrid, la: u32, d: u32, v: u32, prev: &[u32], cur: &[u32], next: &[u32]) -> bool {
    let a_cells = grid.angle_cells;
    let d_cells = grid.distance_cells as i32;
    for dc in -1i32..=1 {
        let col = match dc {
            -1 => prev,
            0 => cur,
            _ => next,
        };
        for dd in -1i32..=1 {
            if dc == 0 && dd == 0 {
                continue;
            }
            let wrapped = (dc == -1 && la == 0) || (dc == 1 && la == a_cells - 1);
            let mut d2 = d as i32 + dd;
            if wrapped {
                d2 = 2 * grid.centre_cell as i32 - d2;
            }
            let n = if d2 >= 0 && d2 < d_cells { col[d2 as usize] } else { 0 };
            let la2 = match dc {
                -1 => (la + a_cells - 1) % a_cells,
                1 => (la + 1) % a_cells,
                _ => la,
            };
            let earlier = la2 < la || (la2 == la && (d2 as u32) < d);
            if !(if earlier { v > n } else { v >= n }) {
                return false;
            }
        }
    }
    true
}

/// Something that votes distortion slices and returns their candidate cells: the GPU
/// ([`crate::gpu::hough::GpuHough`]) or the CPU twin ([`CpuVoter`]).
pub trait HoughVoter {
    /// Vote every slice (`slices[i]` holds the points of slice i) and return the candidates of
    /// each slice with `score > min_score`, sorted by (angle, distance), `chunk` set to the slice.
    fn vote(&self, grid: &HoughGrid, slices: &[Vec<VotePoint>], min_score: u32) -> Result<Vec<Vec<Candidate>>>;
}

/// The native CPU voter ([`gather_chunk`] over slices and angle ranges on the rayon pool): the
/// same integer sums and candidates as the GPU voter.
#[derive(Clone, Copy, Debug, Default)]
pub struct CpuVoter {
    /// Largest chunk in cells; 0 means one chunk per slice.
    pub max_chunk_cells: u64,
}

impl HoughVoter for CpuVoter {
    fn vote(&self, grid: &HoughGrid, slices: &[Vec<VotePoint>], min_score: u32) -> Result<Vec<Vec<Candidate>>> {
        use rayon::prelude::*;
        // Enough chunks to keep every thread busy even for a one-slice call.
        let threads = rayon::current_num_threads().max(1);
        let per_slice = (2 * threads).div_ceil(slices.len().max(1)).max(1) as u64;
        let by_threads = grid.chunk_cells(grid.angle_cells.div_ceil(per_slice as u32));
        let max_cells = if self.max_chunk_cells == 0 { by_threads } else { self.max_chunk_cells.min(by_threads) };
        let parts = split_slice(grid, max_cells);
        let tasks: Vec<(usize, u32, u32)> = (0..slices.len()).flat_map(|s| parts.iter().map(move |&(f, n)| (s, f, n))).collect();
        let found: Vec<(usize, Vec<Candidate>)> =
            tasks.par_iter().map(|&(s, first, angles)| (s, gather_chunk(grid, &slices[s], first, angles, s as u32, min_score))).collect();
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

/// Alg. 9: the orientation of a tangent `t` at `p` after correction by `model`.
pub fn orientation_update(model: &DistortionModel, p: DVec2, t: DVec2) -> DVec2 {
    let (ax, ay) = model.undistort(p.x, p.y);
    let (bx, by) = model.undistort(p.x + t.x, p.y + t.y);
    let d = DVec2::new(bx - ax, by - ay);
    let n2 = d.length_squared();
    if n2 > 0.0 && n2.is_finite() {
        d / n2.sqrt()
    } else {
        t
    }
}

/// A line chosen in one slice.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SelectedLine {
    /// Angle cell.
    pub angle: u32,
    /// Distance cell.
    pub distance: u32,
    /// Score s_j (eq. 4), in votes.
    pub score: f64,
}

impl SelectedLine {
    /// The line's equation in the slice's corrected image coordinates.
    pub fn equation(&self, grid: &HoughGrid, centre: DVec2) -> LineEquation {
        let theta = f64::from(self.angle) * grid.angle_step;
        let (s, c) = theta.sin_cos();
        let rho = (f64::from(self.distance) - f64::from(grid.centre_cell)) * grid.resolution;
        LineEquation { a: c, b: s, c: -rho - c * centre.x - s * centre.y }
    }
}

/// The points of one slice bucketed by angle cell, to find the voters of a cell quickly.
struct AngleBuckets {
    order: Vec<u32>,
    start: Vec<u32>,
}

impl AngleBuckets {
    fn new(points: &[VotePoint], angle_cells: u32) -> Self {
        let mut start = vec![0u32; angle_cells as usize + 1];
        for p in points {
            start[p.angle as usize + 1] += 1;
        }
        for i in 0..angle_cells as usize {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut order = vec![0u32; points.len()];
        for (i, p) in points.iter().enumerate() {
            order[fill[p.angle as usize] as usize] = i as u32;
            fill[p.angle as usize] += 1;
        }
        AngleBuckets { order, start }
    }

    fn cell(&self, a: u32) -> &[u32] {
        &self.order[self.start[a as usize] as usize..self.start[a as usize + 1] as usize]
    }
}

/// The region of Hough space a selected line's own points vote into (its "butterfly"): the
/// segment's end points, so that at any angle the interval of distances between their
/// projections, widened by a margin, holds the line's votes.
struct Butterfly {
    angle: u32,
    theta: f64,
    end1: DVec2,
    end2: DVec2,
}

/// Select up to `max_lines` lines of one slice from its candidates (Alg. 4's "n lines with the
/// highest score"): take candidates by decreasing score and skip those inside the butterfly of a
/// line already taken — the cells its own points voted into, at angles within the vote window
/// and distances within `max_distance + 2·Δρ` of the segment's projections — since they are
/// echoes of that line, not new lines. Returns the lines and v_i (eq. 4): the sum of the scores of
/// the lines that score at least `min_line_score`.
pub fn select_lines(grid: &HoughGrid, points: &[VotePoint], candidates: &[Candidate], params: &HoughParams) -> (Vec<SelectedLine>, f64) {
    let mut order: Vec<&Candidate> = candidates.iter().collect();
    order.sort_by(|a, b| b.score.cmp(&a.score).then(a.angle.cmp(&b.angle)).then(a.distance.cmp(&b.distance)));
    let buckets = AngleBuckets::new(points, grid.angle_cells);
    let margin = params.max_distance_in_pixels + 2.0 * grid.resolution;
    let a_cells = grid.angle_cells as i64;
    let half = a_cells / 2;
    let mut taken: Vec<(SelectedLine, Butterfly)> = Vec::new();
    let mut v = 0.0;
    for c in order {
        if taken.len() >= params.max_lines as usize {
            break;
        }
        let rho_c = (f64::from(c.distance) - f64::from(grid.centre_cell)) * grid.resolution;
        let suppressed = taken.iter().any(|(_, b)| {
            let mut delta = i64::from(c.angle) - i64::from(b.angle);
            delta = (delta + half).rem_euclid(a_cells) - half;
            if delta.unsigned_abs() > u64::from(grid.window) {
                return false;
            }
            let unwrapped = i64::from(b.angle) + delta;
            let rho = if (0..a_cells).contains(&unwrapped) { rho_c } else { -rho_c };
            let theta = b.theta + delta as f64 * grid.angle_step;
            let n = DVec2::new(theta.cos(), theta.sin());
            let (e1, e2) = (b.end1.dot(n), b.end2.dot(n));
            rho >= e1.min(e2) - margin && rho <= e1.max(e2) + margin
        });
        if suppressed {
            continue;
        }
        let line = SelectedLine { angle: c.angle, distance: c.distance, score: f64::from(c.score) / f64::from(VOTE_SCALE) };
        let Some(b) = butterfly(grid, points, &buckets, &line) else {
            continue;
        };
        if line.score >= params.min_line_score {
            v += line.score;
        }
        taken.push((line, b));
    }
    (taken.into_iter().map(|(l, _)| l).collect(), v)
}

/// The end points of the segment formed by the points that voted for `line`'s cell.
fn butterfly(grid: &HoughGrid, points: &[VotePoint], buckets: &AngleBuckets, line: &SelectedLine) -> Option<Butterfly> {
    #[cfg(target_arch = "x86_64")]
    if has_fma() {
        #[target_feature(enable = "fma,sse4.1,avx2")]
        unsafe fn fast(grid: &HoughGrid, points: &[VotePoint], buckets: &AngleBuckets, line: &SelectedLine) -> Option<Butterfly> {
            butterfly_generic(grid, points, buckets, line)
        }
        // SAFETY: as in `gather_chunk`.
        return unsafe { fast(grid, points, buckets, line) };
    }
    butterfly_generic(grid, points, buckets, line)
}

#[inline(always)]
fn butterfly_generic(grid: &HoughGrid, points: &[VotePoint], buckets: &AngleBuckets, line: &SelectedLine) -> Option<Butterfly> {
    let a_cells = grid.angle_cells;
    let theta = f64::from(line.angle) * grid.angle_step;
    let n = DVec2::new(theta.cos(), theta.sin());
    let t = DVec2::new(-n.y, n.x);
    let cell = line.distance as i64 - i64::from(grid.centre_cell);
    let rho = cell as f64 * grid.resolution;
    let (mut smin, mut smax) = (f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..=2 * grid.window {
        let a = (line.angle + a_cells - grid.window + k) % a_cells;
        for &i in buckets.cell(a) {
            let p = &points[i as usize];
            let rb = grid.rho_cells(p, line.angle).round_ties_even() as i64;
            if (rb - cell).abs() > i64::from(DISTANCE_WINDOW) {
                continue;
            }
            let s = DVec2::new(f64::from(p.x), f64::from(p.y)).dot(t);
            smin = smin.min(s);
            smax = smax.max(s);
        }
    }
    if smin > smax {
        return None;
    }
    Some(Butterfly { angle: line.angle, theta, end1: n * rho + t * smin, end2: n * rho + t * smax })
}

/// An edge point after the initial model of a Hough call (Alg. 10's `contours_modified`).
#[derive(Clone, Copy, Debug)]
struct PreparedPoint {
    original: DVec2,
    tangent: DVec2,
    corrected: DVec2,
    corrected_tangent: DVec2,
}

/// What a Hough call returns.
#[derive(Clone, Debug)]
pub struct HoughResult {
    /// The lines of the best slice, after capture, consistency, joining and refitting, with
    /// their points in the input image and in the corrected space.
    pub lines: Vec<LinePoints>,
    /// Normalised parameter of the best slice.
    pub best_p: f64,
    /// Model of the best slice, applied after the call's initial model.
    pub slice_model: DistortionModel,
    /// v_i of every slice (eq. 4).
    pub scores: Vec<f64>,
    /// Number of edge points offered.
    pub points: usize,
}

impl HoughResult {
    /// Total number of points on the lines.
    pub fn point_count(&self) -> usize {
        self.lines.iter().map(|l| l.len()).sum()
    }
}

/// The voting half of a Hough call (Alg. 4 up to the choice of the slice): the points, the
/// slices' models and the lines selected in every slice with their reliability v_i.
pub struct HoughVotes {
    prepared: Vec<PreparedPoint>,
    grid: HoughGrid,
    centre: DVec2,
    slices: Vec<f64>,
    slice_models: Vec<DistortionModel>,
    selections: Vec<(Vec<SelectedLine>, f64)>,
    kind: ModelKind,
}

impl HoughVotes {
    /// v_i (eq. 4) of every slice.
    pub fn scores(&self) -> Vec<f64> {
        self.selections.iter().map(|s| s.1).collect()
    }

    /// The slice with the largest v_i (the first on ties).
    pub fn best(&self) -> usize {
        best_of(&self.scores())
    }

    /// Alg. 4 after the choice of the slice: capture the points of slice `best`'s lines with its
    /// model (Alg. 13, 15), refit (Alg. 19), remove and join (Alg. 17–18).
    pub fn lines(&self, best: usize, params: &HoughParams) -> HoughResult {
        let centre = self.centre;
        let model = self.slice_models.get(best).copied().unwrap_or_else(|| DistortionModel::identity(self.kind, centre.x, centre.y));
        let equations: Vec<LineEquation> = self.selections.get(best).map(|s| s.0.iter().map(|l| l.equation(&self.grid, centre)).collect()).unwrap_or_default();
        let capture_points: Vec<CapturePoint> = self
            .prepared
            .iter()
            .map(|pp| {
                let (corrected, corrected_tangent) = if model.is_identity() {
                    (pp.corrected, pp.corrected_tangent)
                } else {
                    let (x, y) = model.undistort(pp.corrected.x, pp.corrected.y);
                    (DVec2::new(x, y), orientation_update(&model, pp.corrected, pp.corrected_tangent))
                };
                CapturePoint { original: pp.original, tangent: pp.tangent, corrected, corrected_tangent }
            })
            .collect();
        let mut found = lines::capture(&equations, &capture_points, params.max_distance_in_pixels, params.max_angle_in_degrees);
        // Alg. 19, then Alg. 17–18 (which refits again).
        for l in &mut found {
            l.refit();
        }
        lines::remove_and_join(&mut found, params.max_distance_in_pixels, params.max_angle_in_degrees);
        HoughResult {
            lines: found,
            best_p: self.slices.get(best).copied().unwrap_or(0.0),
            slice_model: model,
            scores: self.scores(),
            points: self.prepared.len(),
        }
    }
}

/// The index of the largest score, the first on ties.
pub fn best_of(scores: &[f64]) -> usize {
    let mut best = 0;
    for (i, s) in scores.iter().enumerate() {
        if *s > scores[best] {
            best = i;
        }
    }
    best
}

/// Alg. 4: one call of the improved Hough transform. The edge points are first corrected by
/// `initial` (Alg. 10); then each distortion slice `p` of `slices` corrects them again with the
/// one-parameter model of `kind` for `p`, centred at the initial model's centre, and votes; the
/// slice with the largest v_i gives the lines.
#[allow(clippy::too_many_arguments)]
pub fn hough(
    edges: &[EdgePoint],
    initial: &DistortionModel,
    kind: ModelKind,
    slices: &[f64],
    params: &HoughParams,
    width: u32,
    height: u32,
    voter: &dyn HoughVoter,
) -> Result<HoughResult> {
    let votes = hough_votes(edges, initial, kind, slices, params, width, height, voter)?;
    Ok(votes.lines(votes.best(), params))
}

/// The voting half of [`hough`].
#[allow(clippy::too_many_arguments)]
pub fn hough_votes(
    edges: &[EdgePoint],
    initial: &DistortionModel,
    kind: ModelKind,
    slices: &[f64],
    params: &HoughParams,
    width: u32,
    height: u32,
    voter: &dyn HoughVoter,
) -> Result<HoughVotes> {
    let centre = DVec2::new(initial.cx, initial.cy);
    let r1 = max_corner_distance(initial.cx, initial.cy, width, height);
    let diagonal = f64::from(width.max(1) - 1).hypot(f64::from(height.max(1) - 1));
    let grid = HoughGrid::new(params, diagonal);

    // Alg. 10: correct positions and orientations with the initial model.
    let prepared: Vec<PreparedPoint> = edges
        .iter()
        .map(|e| {
            let p = DVec2::new(f64::from(e.x), f64::from(e.y));
            let t = DVec2::new(f64::from(e.tx), f64::from(e.ty));
            let (corrected, mut ct) = if initial.is_identity() {
                (p, t)
            } else {
                let (x, y) = initial.undistort(p.x, p.y);
                (DVec2::new(x, y), orientation_update(initial, p, t))
            };
            if ct.y < 0.0 {
                ct = -ct;
            }
            PreparedPoint { original: p, tangent: t, corrected, corrected_tangent: ct }
        })
        .filter(|p| p.corrected.is_finite() && p.corrected_tangent.is_finite())
        .collect();

    // Slices whose model folds the image (not one-to-one, Alg. 6) are not candidates: their
    // corrected points are meaningless. They keep v_i = 0.
    let slice_models: Vec<DistortionModel> = slices.iter().map(|&p| DistortionModel::one_parameter(kind, p, centre.x, centre.y, r1)).collect();
    let usable: Vec<bool> = slice_models.iter().map(|m| m.is_invertible(width, height)).collect();
    if !usable.iter().any(|&u| u) {
        return Err(crate::error::Error::failed(format!(
            "no distortion slice in p = [{}, {}] gives a one-to-one {} model for this image",
            slices.first().copied().unwrap_or(0.0),
            slices.last().copied().unwrap_or(0.0),
            kind
        )));
    }

    // Alg. 11: each slice's points, corrected by the slice's model.
    let slice_points = |m: &DistortionModel| -> Vec<VotePoint> {
        prepared
            .iter()
            .map(|pp| {
                let (q, t) = if m.is_identity() {
                    (pp.corrected, pp.corrected_tangent)
                } else {
                    let (x, y) = m.undistort(pp.corrected.x, pp.corrected.y);
                    (DVec2::new(x, y), orientation_update(m, pp.corrected, pp.corrected_tangent))
                };
                let rel = q - centre;
                VotePoint { x: rel.x as f32, y: rel.y as f32, angle: grid.angle_of_tangent(t), _pad: 0 }
            })
            .collect()
    };
    use rayon::prelude::*;
    // Sorted by angle: neighbouring points vote into neighbouring columns (cache locality on
    // CPUs, fewer conflicting atomics on GPUs). The integer sums do not depend on the order.
    let all_points: Vec<Vec<VotePoint>> = slice_models
        .par_iter()
        .zip(usable.par_iter())
        .map(|(m, &ok)| {
            if !ok {
                return Vec::new();
            }
            let mut v = slice_points(m);
            v.sort_by_key(|p| p.angle);
            v
        })
        .collect();

    let min_score = (params.min_peak_score * f64::from(VOTE_SCALE)).floor().max(0.0) as u32;
    let candidates = if prepared.is_empty() { vec![Vec::new(); slices.len()] } else { voter.vote(&grid, &all_points, min_score)? };
    let selections: Vec<(Vec<SelectedLine>, f64)> =
        candidates.par_iter().zip(all_points.par_iter()).map(|(c, pts)| select_lines(&grid, pts, c, params)).collect();
    Ok(HoughVotes { prepared, grid, centre, slices: slices.to_vec(), slice_models, selections, kind })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A seeded xorshift stream of values in [0, 1), `steps` apart.
    fn uniform(mut seed: u64, steps: u64) -> impl FnMut() -> f32 {
        move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed % steps) as f32 / steps as f32
        }
    }

    fn grid() -> HoughGrid {
        HoughGrid::new(&HoughParams::default(), 200.0)
    }

    #[test]
    fn weights_follow_the_chosen_rule() {
        let g = grid();
        assert_eq!(g.weight_row, 3);
        // Authors' rule: 1 / (1 + |nd| + angle offset in degrees).
        assert_eq!(g.weights[0], VOTE_SCALE);
        assert_eq!(g.weights[1], VOTE_SCALE / 2);
        assert_eq!(g.weights[(10 * 3 + 1) as usize], (f64::from(VOTE_SCALE) / 3.0).round() as u32);
        let paper = HoughGrid::new(&HoughParams { vote_weight: VoteWeight::Distance, ..Default::default() }, 200.0);
        assert_eq!(paper.weights[(10 * 3 + 1) as usize], VOTE_SCALE / 2);
        assert_eq!(paper.weights[(100 * 3 + 2) as usize], (f64::from(VOTE_SCALE) / 3.0).round() as u32);
    }

    #[test]
    fn angle_of_tangent_is_the_normal_angle() {
        let g = grid();
        // Horizontal line: tangent (1, 0), normal along y: 90 degrees.
        assert_eq!(g.angle_of_tangent(DVec2::new(1.0, 0.0)), 900);
        assert_eq!(g.angle_of_tangent(DVec2::new(-1.0, 0.0)), 900);
        // Vertical line: normal along x: 0 degrees.
        assert_eq!(g.angle_of_tangent(DVec2::new(0.0, 1.0)), 0);
        assert_eq!(g.angle_of_tangent(DVec2::new(0.0, -1.0)), 0);
        let d = DVec2::new(1.0, 1.0).normalize();
        assert_eq!(g.angle_of_tangent(d), 1350);
    }

    #[test]
    fn a_straight_line_gives_one_line_at_its_cell() {
        let g = grid();
        let params = HoughParams::default();
        // Points on the horizontal line y = 20 (relative to the centre).
        let pts: Vec<VotePoint> = (-40..=40).map(|i| VotePoint { x: i as f32 * 1.5, y: 20.0, angle: 900, _pad: 0 }).collect();
        let cand = CpuVoter::default().vote(&g, &[pts.clone()], params.min_peak_score as u32 * VOTE_SCALE).unwrap();
        let (lines, v) = select_lines(&g, &pts, &cand[0], &params);
        assert!(!lines.is_empty());
        assert_eq!(lines[0].angle, 900);
        assert_eq!(lines[0].distance, g.centre_cell + 20);
        assert!((lines[0].score - 81.0).abs() < 0.1, "{}", lines[0].score);
        // Its echoes at neighbouring angles are suppressed: one line only.
        assert_eq!(lines.len(), 1, "{lines:?}");
        assert!((v - lines[0].score).abs() < 1e-9);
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
    fn plain_and_fma_builds_of_the_gather_agree() {
        // `gather_chunk` runs the FMA build where the CPU has it; the plain build (called here
        // directly, so compiled without the features) must give the same candidates, points near
        // the edges of the distance range included.
        let g = grid();
        let mut rnd = uniform(99u64, 100_000);
        let reach = g.centre_cell as f32 * g.resolution as f32;
        let mut pts: Vec<VotePoint> =
            (0..2000).map(|_| VotePoint { x: rnd() * 300.0 - 150.0, y: rnd() * 200.0 - 100.0, angle: (rnd() * 1799.0) as u32, _pad: 0 }).collect();
        pts.extend((0..200).map(|i| VotePoint { x: if i % 2 == 0 { reach - 1.0 } else { 1.0 - reach }, y: 0.0, angle: (i * 9) % 1800, _pad: 0 }));
        pts.sort_by_key(|p| p.angle);
        let fast = gather_chunk(&g, &pts, 0, g.angle_cells, 0, 0);
        let plain = gather_chunk_generic(&g, &pts, 0, g.angle_cells, 0, 0);
        assert!(!fast.is_empty());
        assert_eq!(fast, plain);
        let chunk =
            ChunkInfo { first_angle: 0, angles: g.angle_cells, columns: g.angle_cells + 2, acc_offset: 0, point_offset: 0, point_count: 0, _pad: [0; 2] };
        let mut acc = vec![0u32; g.chunk_cells(g.angle_cells) as usize];
        vote_chunk(&g, &pts, &chunk, &mut acc);
        assert_eq!(peaks_chunk(&g, &chunk, 0, &acc, 0), fast);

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
        let fast = gather_chunk(&g, &ring, 0, g.angle_cells, 0, 0);
        assert!(!fast.is_empty());
        assert_eq!(fast, gather_chunk_generic(&g, &ring, 0, g.angle_cells, 0, 0));
        let mut acc = vec![0u32; g.chunk_cells(g.angle_cells) as usize];
        vote_chunk(&g, &ring, &chunk, &mut acc);
        assert_eq!(peaks_chunk(&g, &chunk, 0, &acc, 0), fast);
    }

    #[test]
    fn a_refilled_column_equals_the_twins_column() {
        // Points in a small disc off the origin, so that the band of cells the gather clears
        // is much narrower than the column; one buffer refilled for angle after angle must
        // equal the twin's accumulator column each time (a vote outside the band would
        // survive the clearing).
        // At the default resolution (1 px, where the gather skips the scaling) and another.
        for g in [grid(), HoughGrid::new(&HoughParams { distance_resolution_in_pixels: 0.7, ..HoughParams::default() }, 200.0)] {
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
        let (mut buf, mut last) = (vec![0u32; stride], (0, 0));
        for la in [5u32, 900, 1799, 0, 450, 451, 1250, 600, 1500] {
            fill_angle(g, &pts, &start, la, span, &mut buf, &mut last);
            assert_eq!(buf, acc[(la as usize + 1) * stride..][..stride], "angle {la}");
        }
    }

    #[test]
    fn rounding_to_a_cell_is_round_ties_even_and_garbage_never_lands_inside() {
        // Exact on ties, halves of every sign and magnitude, and a dense sweep of ordinary values.
        let mut xs: Vec<f32> = (-4000..=4000).map(|i| i as f32 * 0.5).collect();
        xs.extend((0..200_000).map(|i| (i as f32 * 0.618_034).sin() * 40_000.0));
        xs.extend([0.0, -0.0, 0.499_999_97, -0.499_999_97, 4_194_303.0, -4_194_303.5, 1e-30, -1e-30]);
        for x in xs {
            assert_eq!(round_to_cell(x), x.round_ties_even() as i32, "x = {x}");
        }
        // Inputs beyond 2^22 in magnitude, infinities and NaN land at least 2^22 cells away.
        for x in [4.2e6f32, -4.2e6, 1e9, -1e9, -2.5e7, -1.0e38, f32::MAX, f32::MIN, f32::INFINITY, f32::NEG_INFINITY, f32::NAN] {
            assert!(round_to_cell(x).unsigned_abs() >= 1 << 22, "x = {x}: {}", round_to_cell(x));
        }
    }
}
