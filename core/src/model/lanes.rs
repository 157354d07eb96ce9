//! [`DistortionModel::undistort`] in AVX2 and AVX-512 lanes.

use std::arch::x86_64::*;

use super::{DistortionModel, ModelKind};

/// The centre and coefficients of four models of one kind, a model a lane (or one model in
/// every lane), for [`undistort4_each`].
#[derive(Clone, Copy)]
pub(crate) struct Models4 {
    pub(crate) kind: ModelKind,
    pub(crate) cx: __m256d,
    pub(crate) cy: __m256d,
    pub(crate) k1: __m256d,
    pub(crate) k2: __m256d,
}

impl Models4 {
    /// `models` a lane; all of `kind` (their own kinds are not read).
    ///
    /// # Safety
    /// The CPU must have AVX.
    #[inline]
    #[target_feature(enable = "avx")]
    pub(crate) unsafe fn each(kind: ModelKind, models: &[DistortionModel; 4]) -> Self {
        let lanes = |f: fn(&DistortionModel) -> f64| _mm256_setr_pd(f(&models[0]), f(&models[1]), f(&models[2]), f(&models[3]));
        Models4 { kind, cx: lanes(|m| m.cx), cy: lanes(|m| m.cy), k1: lanes(|m| m.k1), k2: lanes(|m| m.k2) }
    }
}

/// [`DistortionModel::undistort`] of the four points `(x, y)`: 1 + r²(k1 + r²k2), then the
/// centre plus the offset over (division; the point itself where that is 0) or times
/// (polynomial) it, each operation as the scalar code does it.
///
/// # Safety
/// The CPU must have AVX2.
#[inline]
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn undistort4(model: &DistortionModel, x: __m256d, y: __m256d) -> (__m256d, __m256d) {
    let (cx, cy, k1, k2) = (_mm256_set1_pd(model.cx), _mm256_set1_pd(model.cy), _mm256_set1_pd(model.k1), _mm256_set1_pd(model.k2));
    undistort4_each(&Models4 { kind: model.kind, cx, cy, k1, k2 }, x, y)
}

/// [`undistort4`] with a model a lane: lane i of `(x, y)` corrected by lane i of `models`.
///
/// # Safety
/// The CPU must have AVX2.
#[inline]
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn undistort4_each(models: &Models4, x: __m256d, y: __m256d) -> (__m256d, __m256d) {
    let Models4 { kind, cx, cy, k1, k2 } = *models;
    let one = _mm256_set1_pd(1.0);
    let (dx, dy) = (_mm256_sub_pd(x, cx), _mm256_sub_pd(y, cy));
    let r2 = _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy));
    let p = _mm256_add_pd(one, _mm256_mul_pd(r2, _mm256_add_pd(k1, _mm256_mul_pd(r2, k2))));
    match kind {
        ModelKind::Division => {
            let zero = _mm256_cmp_pd::<_CMP_EQ_OQ>(p, _mm256_setzero_pd());
            let (ux, uy) = (_mm256_add_pd(cx, _mm256_div_pd(dx, p)), _mm256_add_pd(cy, _mm256_div_pd(dy, p)));
            (_mm256_blendv_pd(ux, x, zero), _mm256_blendv_pd(uy, y, zero))
        }
        ModelKind::Polynomial => (_mm256_add_pd(cx, _mm256_mul_pd(dx, p)), _mm256_add_pd(cy, _mm256_mul_pd(dy, p))),
    }
}

/// [`Models4`] in AVX-512 lanes: eight models of one kind.
#[derive(Clone, Copy)]
pub(crate) struct Models8 {
    pub(crate) kind: ModelKind,
    pub(crate) cx: __m512d,
    pub(crate) cy: __m512d,
    pub(crate) k1: __m512d,
    pub(crate) k2: __m512d,
}

impl Models8 {
    /// `models` a lane; all of `kind` (their own kinds are not read).
    ///
    /// # Safety
    /// The CPU must have AVX-512 F.
    #[inline]
    #[target_feature(enable = "avx512f")]
    pub(crate) unsafe fn each(kind: ModelKind, models: &[DistortionModel; 8]) -> Self {
        let lanes = |f: fn(&DistortionModel) -> f64| {
            let v: [f64; 8] = std::array::from_fn(|i| f(&models[i]));
            // SAFETY: eight f64 read from an array of eight; the CPU has AVX-512 F.
            unsafe { _mm512_loadu_pd(v.as_ptr()) }
        };
        Models8 { kind, cx: lanes(|m| m.cx), cy: lanes(|m| m.cy), k1: lanes(|m| m.k1), k2: lanes(|m| m.k2) }
    }
}

/// [`undistort4`] in AVX-512 lanes: eight points, the same operations lane by lane.
///
/// # Safety
/// The CPU must have AVX-512 F ([`crate::cpu::has_avx512`]).
#[inline]
#[target_feature(enable = "avx512f")]
pub(crate) unsafe fn undistort8(model: &DistortionModel, x: __m512d, y: __m512d) -> (__m512d, __m512d) {
    let (cx, cy, k1, k2) = (_mm512_set1_pd(model.cx), _mm512_set1_pd(model.cy), _mm512_set1_pd(model.k1), _mm512_set1_pd(model.k2));
    undistort8_each(&Models8 { kind: model.kind, cx, cy, k1, k2 }, x, y)
}

/// [`undistort8`] with a model a lane: lane i of `(x, y)` corrected by lane i of `models`.
///
/// # Safety
/// The CPU must have AVX-512 F.
#[inline]
#[target_feature(enable = "avx512f")]
pub(crate) unsafe fn undistort8_each(models: &Models8, x: __m512d, y: __m512d) -> (__m512d, __m512d) {
    let Models8 { kind, cx, cy, k1, k2 } = *models;
    let one = _mm512_set1_pd(1.0);
    let (dx, dy) = (_mm512_sub_pd(x, cx), _mm512_sub_pd(y, cy));
    let r2 = _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy));
    let p = _mm512_add_pd(one, _mm512_mul_pd(r2, _mm512_add_pd(k1, _mm512_mul_pd(r2, k2))));
    match kind {
        ModelKind::Division => {
            let zero = _mm512_cmp_pd_mask::<_CMP_EQ_OQ>(p, _mm512_setzero_pd());
            let (ux, uy) = (_mm512_add_pd(cx, _mm512_div_pd(dx, p)), _mm512_add_pd(cy, _mm512_div_pd(dy, p)));
            (_mm512_mask_blend_pd(zero, ux, x), _mm512_mask_blend_pd(zero, uy, y))
        }
        ModelKind::Polynomial => (_mm512_add_pd(cx, _mm512_mul_pd(dx, p)), _mm512_add_pd(cy, _mm512_mul_pd(dy, p))),
    }
}

/// [`undistort8`] of every whole group of eight points of `points`, into the same places of
/// `out` (as long as `points`).
///
/// # Safety
/// The CPU must have AVX-512 F.
#[target_feature(enable = "avx512f")]
pub(crate) unsafe fn undistort_groups8(model: &DistortionModel, points: &[glam::DVec2], out: &mut [glam::DVec2]) {
    for (g, o) in points.chunks_exact(8).zip(out.chunks_exact_mut(8)) {
        // SAFETY: as in `undistort_groups`, sixteen f64 in a row; the caller's CPU has
        // AVX-512 F. The unpacking takes the x and the y of points 0, 4, 1, 5, 2, 6, 3, 7 to
        // the lanes, and the unpacking back restores their order.
        unsafe {
            let (src, dst) = (g.as_ptr() as *const f64, o.as_mut_ptr() as *mut f64);
            let (a, b) = (_mm512_loadu_pd(src), _mm512_loadu_pd(src.add(8)));
            let (ux, uy) = undistort8(model, _mm512_unpacklo_pd(a, b), _mm512_unpackhi_pd(a, b));
            _mm512_storeu_pd(dst, _mm512_unpacklo_pd(ux, uy));
            _mm512_storeu_pd(dst.add(8), _mm512_unpackhi_pd(ux, uy));
        }
    }
}

/// [`undistort4`] of every whole group of four points of `points`, into the same places of
/// `out` (as long as `points`).
///
/// # Safety
/// The CPU must have AVX2.
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn undistort_groups(model: &DistortionModel, points: &[glam::DVec2], out: &mut [glam::DVec2]) {
    for (g, o) in points.chunks_exact(4).zip(out.chunks_exact_mut(4)) {
        // SAFETY: `DVec2` is `repr(C)` (x, y), so four of them are eight f64 in a row; the
        // caller's CPU has AVX2. The lanes of x and y are points 0, 2, 1, 3 (the unpacking's
        // order), which the unpacking back restores.
        unsafe {
            let (src, dst) = (g.as_ptr() as *const f64, o.as_mut_ptr() as *mut f64);
            let (a, b) = (_mm256_loadu_pd(src), _mm256_loadu_pd(src.add(4)));
            let (ux, uy) = undistort4(model, _mm256_unpacklo_pd(a, b), _mm256_unpackhi_pd(a, b));
            _mm256_storeu_pd(dst, _mm256_unpacklo_pd(ux, uy));
            _mm256_storeu_pd(dst.add(4), _mm256_unpackhi_pd(ux, uy));
        }
    }
}
