//! The discretisation of the Hough space shared by the WGSL kernels and their CPU twins
//! (§2.2, Alg. 11–12): the structs uploaded to the GPU, the angle and distance cells, and the
//! fixed-point weight table of a vote. Everything here has a twin in `shaders/hough_vote.wgsl`
//! and `shaders/hough_peaks.wgsl`, so a change here is a change there.
//!
//! Cells: angle cell `a` holds the lines whose normal makes the angle a·Δθ with the x axis
//! (0 ≤ a·Δθ < 180°); distance cell `d` holds ρ = (d − centre_cell)·Δρ, ρ measured from the
//! slice's distortion centre: the line is `(x − c)·(cos θ, sin θ) = ρ`.

use glam::DVec2;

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
    /// Index of the chunk in its dispatch batch.
    pub chunk: u32,
    /// Angle cell.
    pub angle: u32,
    /// Distance cell.
    pub distance: u32,
    /// Score in units of 1/[`VOTE_SCALE`].
    pub score: u32,
}
const _: () = assert!(std::mem::size_of::<Candidate>() == 16);

/// A candidate line of one slice as every [`super::HoughVoter`] returns it: a local maximum of
/// the slice's accumulator above the minimum score.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Peak {
    /// Angle cell.
    pub angle: u32,
    /// Distance cell.
    pub distance: u32,
    /// Score in units of 1/[`VOTE_SCALE`].
    pub score: u32,
}

impl From<Candidate> for Peak {
    fn from(c: Candidate) -> Self {
        Peak { angle: c.angle, distance: c.distance, score: c.score }
    }
}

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
    /// The CPU voter's layout of `weights`: one 8-lane addition a vote, at a first cell that is
    /// a multiple of four. Entry `4·o + s` holds the weights of the five distance cells d−2 …
    /// d+2 of a vote at angle offset o in lanes s … s + 4, zeros in the other three; the four
    /// entries after the last offset (o = window + 1) are zero: a point outside the window.
    pub weights_shifted: Vec<[u32; 8]>,
}

impl HoughGrid {
    /// The grid for an image whose diagonal (between the extreme pixel centres) is `diagonal`:
    /// distances cover ±1.2 diagonals around the centre, as the authors size their score volume.
    pub fn new(params: &HoughParams, diagonal: f64) -> Self {
        let angle_cells = params.angle_cells();
        let window = params.angle_window().min(angle_cells / 2 - 1);
        let res = params.distance_resolution_px;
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
                    d += f64::from(o) * params.angle_resolution_deg;
                }
                weights.push((f64::from(VOTE_SCALE) / (1.0 + d)).round() as u32);
            }
        }
        let weights_shifted = weights
            .chunks_exact(weight_row as usize)
            .map(|w| [w[2], w[1], w[0], w[1], w[2]])
            .chain(std::iter::once([0; 5]))
            .flat_map(|five| {
                (0..4).map(move |s| {
                    let mut lanes = [0u32; 8];
                    lanes[s..s + 5].copy_from_slice(&five);
                    lanes
                })
            })
            .collect();
        HoughGrid { angle_cells, window, distance_cells: 2 * half + 1, centre_cell: half, resolution: res, angle_step, trig, weights, weight_row, weights_shifted }
    }

    /// Cells of one chunk of `angles` interior angle cells (halo included).
    pub fn chunk_cells(&self, angles: u32) -> u64 {
        u64::from(angles + 2) * u64::from(self.distance_cells)
    }

    /// The angle cell of the normal of a line with unit tangent `t`: `atan2(−t.x, t.y)` (the
    /// normal (t.y, −t.x)'s angle), plus π where negative, over Δθ, rounded, modulo the cells.
    ///
    /// The cell is found from a polynomial arctangent first ([`atan_unit`], within
    /// [`ATAN_UNIT_ERROR`] of the true angle), which decides it wherever the angle lies farther
    /// than [`Self::angle_margin`] from a boundary between two cells; nearer (0.84 % of evenly
    /// spread angles at 0.1°: twice the margin), and for the axes and non-finite tangents, the
    /// library's `atan2` does, as everywhere before. So the cells are those of `atan2` (tested
    /// along every boundary), at a fraction of its cost: the points of every slice of every Hough
    /// call take one each. Inlined, so that a loop computes the margin and 1/Δθ once.
    #[inline]
    pub fn angle_of_tangent(&self, t: DVec2) -> u32 {
        let (y, x) = (-t.x, t.y);
        let margin = self.angle_margin();
        if margin < 0.25 && y != 0.0 && x != 0.0 && y.is_finite() && x.is_finite() {
            // The same angle modulo π from the upper half plane.
            let (y, x) = if y < 0.0 { (-y, -x) } else { (y, x) };
            let (ax, ay) = (x.abs(), y);
            let theta = if ax >= ay {
                let base = atan_unit(ay / ax);
                if x > 0.0 { base } else { std::f64::consts::PI - base }
            } else {
                let base = atan_unit(ax / ay);
                if x > 0.0 { std::f64::consts::FRAC_PI_2 - base } else { std::f64::consts::FRAC_PI_2 + base }
            };
            // A product by 1/Δθ (within an ulp of the quotient, far inside the margin); v ≥ 0, so
            // the cast truncates to its floor (without SSE4.1, `floor` and `round` are library
            // calls).
            let v = theta * (1.0 / self.angle_step);
            let whole = v as i64;
            let frac = v - whole as f64;
            if (frac - 0.5).abs() > margin {
                let a = if frac > 0.5 { whole + 1 } else { whole };
                return a.rem_euclid(i64::from(self.angle_cells)) as u32;
            }
        }
        self.angle_of_tangent_exact(t)
    }

    /// [`Self::angle_of_tangent`] of four tangents in AVX2 lanes: the same operations lane by
    /// lane (sign flips, products, sums and quotients in their order, the branches as
    /// selections, the truncation as a rounding toward zero), each lane near a boundary between
    /// two cells, on an axis or not finite left to [`Self::angle_of_tangent_exact`] as there, so
    /// the same cells (tested along every boundary).
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn angles_of_tangents4_avx2(&self, t: [DVec2; 4]) -> [u32; 4] {
        use std::arch::x86_64::*;
        let margin = self.angle_margin();
        if !(margin < 0.25) {
            return t.map(|t| self.angle_of_tangent_exact(t));
        }
        let set = _mm256_set1_pd;
        let sign = set(-0.0);
        let (y0, x0) = (_mm256_xor_pd(_mm256_setr_pd(t[0].x, t[1].x, t[2].x, t[3].x), sign), _mm256_setr_pd(t[0].y, t[1].y, t[2].y, t[3].y));
        let finite = |v: __m256d| _mm256_cmp_pd::<_CMP_LT_OQ>(_mm256_andnot_pd(sign, v), set(f64::INFINITY));
        let nonzero = |v: __m256d| _mm256_cmp_pd::<_CMP_NEQ_UQ>(v, _mm256_setzero_pd());
        let ok = _mm256_and_pd(_mm256_and_pd(nonzero(y0), nonzero(x0)), _mm256_and_pd(finite(y0), finite(x0)));
        // The same angle modulo π from the upper half plane.
        let flip = _mm256_and_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(y0, _mm256_setzero_pd()), sign);
        let (y, x) = (_mm256_xor_pd(y0, flip), _mm256_xor_pd(x0, flip));
        let (ax, ay) = (_mm256_andnot_pd(sign, x), y);
        let wide = _mm256_cmp_pd::<_CMP_GE_OQ>(ax, ay);
        let q = _mm256_div_pd(_mm256_blendv_pd(ax, ay, wide), _mm256_blendv_pd(ay, ax, wide));
        // `atan_unit`, its products and sums in their order.
        let q2 = _mm256_mul_pd(q, q);
        let mut p = _mm256_mul_pd(set(ATAN_UNIT_C[5]), q2);
        for c in [ATAN_UNIT_C[4], ATAN_UNIT_C[3], ATAN_UNIT_C[2], ATAN_UNIT_C[1]] {
            p = _mm256_mul_pd(_mm256_add_pd(p, set(c)), q2);
        }
        let base = _mm256_mul_pd(q, _mm256_add_pd(p, set(ATAN_UNIT_C[0])));
        let right = _mm256_cmp_pd::<_CMP_GT_OQ>(x, _mm256_setzero_pd());
        let (pi, half_pi) = (set(std::f64::consts::PI), set(std::f64::consts::FRAC_PI_2));
        let theta_wide = _mm256_blendv_pd(_mm256_sub_pd(pi, base), base, right);
        let theta_tall = _mm256_blendv_pd(_mm256_add_pd(half_pi, base), _mm256_sub_pd(half_pi, base), right);
        let v = _mm256_mul_pd(_mm256_blendv_pd(theta_tall, theta_wide, wide), set(1.0 / self.angle_step));
        let whole = _mm256_round_pd::<{ _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC }>(v);
        let frac = _mm256_sub_pd(v, whole);
        let (mut w, mut f) = ([0.0f64; 4], [0.0f64; 4]);
        // SAFETY: four f64 each.
        unsafe {
            _mm256_storeu_pd(w.as_mut_ptr(), whole);
            _mm256_storeu_pd(f.as_mut_ptr(), frac);
        }
        self.cells_of_lanes(&t, _mm256_movemask_pd(ok) as u32, &w, &f, margin)
    }

    /// The cells of the lanes of [`Self::angles_of_tangents4_avx2`] and
    /// [`Self::angles_of_tangents8_avx512`]: lane i's from the whole part and the fraction of its
    /// angle in cells where bit i of `ok` is set and the fraction lies farther than `margin` from
    /// a half, else [`Self::angle_of_tangent_exact`]'s, as [`Self::angle_of_tangent`] decides.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn cells_of_lanes<const N: usize>(&self, t: &[DVec2; N], ok: u32, whole: &[f64; N], frac: &[f64; N], margin: f64) -> [u32; N] {
        std::array::from_fn(|i| {
            if ok & (1 << i) != 0 && (frac[i] - 0.5).abs() > margin {
                let a = if frac[i] > 0.5 { whole[i] as i64 + 1 } else { whole[i] as i64 };
                a.rem_euclid(i64::from(self.angle_cells)) as u32
            } else {
                self.angle_of_tangent_exact(t[i])
            }
        })
    }

    /// [`Self::angles_of_tangents4_avx2`] of eight tangents in AVX-512 lanes: the same operations
    /// lane by lane (the selections by mask), so the same cells (tested along every boundary).
    ///
    /// # Safety
    /// The CPU must have AVX-512 F and DQ ([`crate::cpu::has_avx512`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512dq")]
    pub(super) unsafe fn angles_of_tangents8_avx512(&self, t: [DVec2; 8]) -> [u32; 8] {
        use std::arch::x86_64::*;
        let margin = self.angle_margin();
        if !(margin < 0.25) {
            return t.map(|t| self.angle_of_tangent_exact(t));
        }
        let set = _mm512_set1_pd;
        let sign = set(-0.0);
        let lane = |f: fn(&DVec2) -> f64| _mm512_setr_pd(f(&t[0]), f(&t[1]), f(&t[2]), f(&t[3]), f(&t[4]), f(&t[5]), f(&t[6]), f(&t[7]));
        let (y0, x0) = (_mm512_xor_pd(lane(|t| t.x), sign), lane(|t| t.y));
        let finite = |v: __m512d| _mm512_cmp_pd_mask::<_CMP_LT_OQ>(_mm512_andnot_pd(sign, v), set(f64::INFINITY));
        let nonzero = |v: __m512d| _mm512_cmp_pd_mask::<_CMP_NEQ_UQ>(v, _mm512_setzero_pd());
        let ok = nonzero(y0) & nonzero(x0) & finite(y0) & finite(x0);
        // The same angle modulo π from the upper half plane.
        let below = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(y0, _mm512_setzero_pd());
        let (y, x) = (_mm512_mask_xor_pd(y0, below, y0, sign), _mm512_mask_xor_pd(x0, below, x0, sign));
        let (ax, ay) = (_mm512_andnot_pd(sign, x), y);
        let wide = _mm512_cmp_pd_mask::<_CMP_GE_OQ>(ax, ay);
        let q = _mm512_div_pd(_mm512_mask_blend_pd(wide, ax, ay), _mm512_mask_blend_pd(wide, ay, ax));
        // `atan_unit`, its products and sums in their order.
        let q2 = _mm512_mul_pd(q, q);
        let mut p = _mm512_mul_pd(set(ATAN_UNIT_C[5]), q2);
        for c in [ATAN_UNIT_C[4], ATAN_UNIT_C[3], ATAN_UNIT_C[2], ATAN_UNIT_C[1]] {
            p = _mm512_mul_pd(_mm512_add_pd(p, set(c)), q2);
        }
        let base = _mm512_mul_pd(q, _mm512_add_pd(p, set(ATAN_UNIT_C[0])));
        let right = _mm512_cmp_pd_mask::<_CMP_GT_OQ>(x, _mm512_setzero_pd());
        let (pi, half_pi) = (set(std::f64::consts::PI), set(std::f64::consts::FRAC_PI_2));
        let theta_wide = _mm512_mask_blend_pd(right, _mm512_sub_pd(pi, base), base);
        let theta_tall = _mm512_mask_blend_pd(right, _mm512_add_pd(half_pi, base), _mm512_sub_pd(half_pi, base));
        let v = _mm512_mul_pd(_mm512_mask_blend_pd(wide, theta_tall, theta_wide), set(1.0 / self.angle_step));
        let whole = _mm512_roundscale_pd::<{ _MM_FROUND_TO_ZERO | _MM_FROUND_NO_EXC }>(v);
        let frac = _mm512_sub_pd(v, whole);
        let (mut w, mut f) = ([0.0f64; 8], [0.0f64; 8]);
        // SAFETY: eight f64 each.
        unsafe {
            _mm512_storeu_pd(w.as_mut_ptr(), whole);
            _mm512_storeu_pd(f.as_mut_ptr(), frac);
        }
        self.cells_of_lanes(&t, u32::from(ok), &w, &f, margin)
    }

    /// [`Self::angle_of_tangent`] by the library's `atan2` alone.
    pub fn angle_of_tangent_exact(&self, t: DVec2) -> u32 {
        // Normal (t.y, −t.x); its angle modulo π.
        let mut theta = (-t.x).atan2(t.y);
        if theta < 0.0 {
            theta += std::f64::consts::PI;
        }
        let a = (theta / self.angle_step).round() as i64;
        a.rem_euclid(i64::from(self.angle_cells)) as u32
    }

    /// How close to a boundary between two angle cells (in cells) [`Self::angle_of_tangent`]
    /// leaves the cell to `atan2`: four times the polynomial's error bound and the rounding of
    /// the sums around it, in cells (0.0042 cells at the default 0.1°).
    #[inline]
    fn angle_margin(&self) -> f64 {
        4.0 * (ATAN_UNIT_ERROR + 1e-12) / self.angle_step
    }

    /// The distance of `p` (relative to the centre) along angle cell `a`, in cells, exactly as the
    /// vote kernel computes it.
    #[inline(always)]
    pub fn rho_cells(&self, p: &VotePoint, a: u32) -> f32 {
        let [c, s] = self.trig[a as usize];
        p.x.mul_add(c, p.y * s) * (1.0 / self.resolution as f32)
    }
}

/// A bound of |[`atan_unit`](q) − atan(q)| on [0, 1] (measured 1.8e-6 rad; tested).
pub const ATAN_UNIT_ERROR: f64 = 2.0e-6;

/// The coefficients of [`atan_unit`], in powers of q² from the lowest.
const ATAN_UNIT_C: [f64; 6] = [0.999_979_834_012_258_3, -0.332_655_482_732_351_9, 0.193_670_316_140_424_5, -0.116_651_116_323_223_5, 0.052_823_487_849_918_1, -0.011_770_499_896_161_4];

/// The arctangent of `q` in [0, 1] as an odd polynomial of degree 11 (least squares on Chebyshev
/// nodes, fitted for this crate), within [`ATAN_UNIT_ERROR`].
#[inline(always)]
fn atan_unit(q: f64) -> f64 {
    const C: [f64; 6] = ATAN_UNIT_C;
    // Products and sums (without FMA in the build, `mul_add` is a library call).
    let q2 = q * q;
    let p = ((((C[5] * q2 + C[4]) * q2 + C[3]) * q2 + C[2]) * q2 + C[1]) * q2 + C[0];
    q * p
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

/// The grid the unit tests of the Hough modules use: default parameters, a 200 px diagonal.
#[cfg(test)]
pub(super) fn grid() -> HoughGrid {
    HoughGrid::new(&HoughParams::default(), 200.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::HoughParams;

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
    fn the_polynomial_arctangent_is_within_its_bound() {
        let worst = (0..=1_000_000).map(|i| f64::from(i) / 1e6).map(|q| (atan_unit(q) - q.atan()).abs()).fold(0.0, f64::max);
        assert!(worst < ATAN_UNIT_ERROR, "{worst}");
        assert!(worst > 0.5 * ATAN_UNIT_ERROR, "{worst}: the bound is loose");
    }

    #[test]
    fn the_angle_cell_is_atan2s_everywhere_and_at_every_boundary() {
        for g in [grid(), HoughGrid::new(&HoughParams { angle_resolution_deg: 0.37, ..Default::default() }, 200.0), HoughGrid::new(&HoughParams { angle_resolution_deg: 0.001, ..Default::default() }, 200.0)] {
            let mut checked = Vec::new();
            let mut check = |t: DVec2| {
                assert_eq!(g.angle_of_tangent(t), g.angle_of_tangent_exact(t), "t = {t:?}, {} cells", g.angle_cells);
                checked.push(t);
            };
            // Directions on both sides of every boundary between two cells, in all four
            // quadrants of the tangent (the angle modulo π), from far to within rounding.
            for a in 0..g.angle_cells {
                let b = (f64::from(a) + 0.5) * g.angle_step;
                for d in [0.0, 1e-15, 1e-12, 1e-9, 1e-7, 1e-6, 3e-6, 1e-5, 1e-4, 0.3 * g.angle_step] {
                    for th in [b - d, b + d] {
                        // The normal at angle th has the tangent (−sin, cos) (or its opposite).
                        let t = DVec2::new(-th.sin(), th.cos());
                        check(t);
                        check(-t);
                        check(t * 3.0);
                    }
                }
            }
            // Seeded random directions, the axes, signed zeros and non-finite tangents.
            let mut next = crate::testing::xorshift(4242);
            for _ in 0..200_000 {
                let th = (next() % 1_000_000_007) as f64 / 1_000_000_007.0 * std::f64::consts::TAU;
                check(DVec2::new(th.cos(), th.sin()));
            }
            for t in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0), (-0.0, 1.0), (1.0, -0.0), (-0.0, -1.0), (0.0, 0.0), (f64::NAN, 1.0), (f64::INFINITY, 1.0), (1.0, 1.0)] {
                check(DVec2::new(t.0, t.1));
            }
            // The AVX2 lanes give the same cells, four tangents at a time (each tangent in a
            // different lane from one pass to the next).
            #[cfg(target_arch = "x86_64")]
            if crate::cpu::has_avx2_fma() {
                for shift in 0..4 {
                    for four in checked[shift..].chunks_exact(4) {
                        let four = [four[0], four[1], four[2], four[3]];
                        // SAFETY: the CPU has AVX2.
                        let lanes = unsafe { g.angles_of_tangents4_avx2(four) };
                        assert_eq!(lanes, four.map(|t| g.angle_of_tangent(t)), "{four:?}, {} cells", g.angle_cells);
                    }
                }
            }
            // And the AVX-512 lanes, eight at a time.
            #[cfg(target_arch = "x86_64")]
            if crate::cpu::has_avx512() {
                for shift in 0..8 {
                    for eight in checked[shift..].chunks_exact(8) {
                        let eight: [DVec2; 8] = std::array::from_fn(|i| eight[i]);
                        // SAFETY: the CPU has AVX-512.
                        let lanes = unsafe { g.angles_of_tangents8_avx512(eight) };
                        assert_eq!(lanes, eight.map(|t| g.angle_of_tangent(t)), "{eight:?}, {} cells", g.angle_cells);
                    }
                }
            }
        }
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
}
