//! Canny's non-maximum suppression (Alg. 2), a row at a time: a pixel whose gradient norm
//! passes the low threshold is kept where it exceeds both neighbours along its gradient's
//! direction, quantised to 0°, 45°, 90° or 135°; strong where it also reaches the high threshold.
//! Eight pixels at a time in AVX2 where the CPU has it, the same comparisons lane by lane.

/// The class of a local maximum at or above the high threshold.
pub(super) const STRONG: u8 = 2;
/// The class of a local maximum above the low threshold only.
pub(super) const WEAK: u8 = 1;

/// The classes (0, [`WEAK`] or [`STRONG`]) of the interior pixels 1..width − 1 of row `y`
/// (1 ≤ y < height − 1) into `row` (the row's `width` bytes, zero on entry; the first and last
/// stay zero).
pub(super) fn suppress_row(norm: &[f32], gx: &[f32], gy: &[f32], width: usize, y: usize, (low, high): (f32, f32), row: &mut [u8]) {
    #[allow(unused_mut)]
    let mut first = 1;
    #[cfg(target_arch = "x86_64")]
    if crate::cpu::has_avx2_fma() {
        // SAFETY: the CPU has AVX2 (`has_avx2_fma`).
        first = unsafe { suppress_row_avx2(norm, gx, gy, width, y, (low, high), row) };
    }
    for (x, c) in row.iter_mut().enumerate().take(width.saturating_sub(1)).skip(first) {
        *c = class_of(norm, gx, gy, width, y * width + x, low, high);
    }
}

/// The class of interior pixel `k`: the definition, one pixel.
#[inline]
pub(super) fn class_of(norm: &[f32], gx: &[f32], gy: &[f32], width: usize, k: usize, low: f32, high: f32) -> u8 {
    let n = norm[k];
    if !(n > low) {
        return 0;
    }
    let (a, b) = (gx[k], gy[k]);
    let diag = std::f32::consts::FRAC_1_SQRT_2;
    let o = [a.abs(), b.abs(), (diag * (a + b)).abs(), (diag * (a - b)).abs()];
    let mut best = 0;
    for i in 1..4 {
        if o[i] > o[best] {
            best = i;
        }
    }
    let (n1, n2) = match best {
        0 => (norm[k - 1], norm[k + 1]),
        1 => (norm[k - width], norm[k + width]),
        2 => (norm[k - width - 1], norm[k + width + 1]),
        _ => (norm[k - width + 1], norm[k + width - 1]),
    };
    if n > n1 && n > n2 {
        if n >= high {
            STRONG
        } else {
            WEAK
        }
    } else {
        0
    }
}

/// [`suppress_row`]'s pixels 1, 9, 17, … eight at a time while all eight and their neighbours
/// lie inside the row's interior; returns the first pixel not done. Each lane does
/// [`class_of`]'s operations (the same products, sums and absolute values; every comparison
/// ordered, so false with a NaN, as the scalar `>` and `>=`); the direction's neighbours chosen by
/// blends in the order of its strict `>` tests, so a tie keeps the earlier direction.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn suppress_row_avx2(norm: &[f32], gx: &[f32], gy: &[f32], width: usize, y: usize, (low, high): (f32, f32), row: &mut [u8]) -> usize {
    use std::arch::x86_64::*;
    if y == 0 || (y + 2) * width > norm.len().min(gx.len()).min(gy.len()) || row.len() < width {
        return 1;
    }
    let (vlow, vhigh) = (_mm256_set1_ps(low), _mm256_set1_ps(high));
    let diag = _mm256_set1_ps(std::f32::consts::FRAC_1_SQRT_2);
    let sign = _mm256_set1_ps(-0.0);
    let mut x = 1;
    while x + 8 < width {
        let k = y * width + x;
        // SAFETY: every load reads eight f32 from k − width − 1 to k + width + 8, inside the three
        // rows y − 1 … y + 1 (checked above: 1 ≤ y, (y + 2)·width ≤ the lengths; x ≥ 1, x + 8 <
        // width); the store writes eight bytes x … x + 7 of the row (< width ≤ its length).
        unsafe {
            let at = |s: &[f32], i: usize| _mm256_loadu_ps(s.as_ptr().add(i));
            let (n, a, b) = (at(norm, k), at(gx, k), at(gy, k));
            let pass = _mm256_cmp_ps::<_CMP_GT_OQ>(n, vlow);
            if _mm256_movemask_ps(pass) != 0 {
                let o0 = _mm256_andnot_ps(sign, a);
                let o1 = _mm256_andnot_ps(sign, b);
                let o2 = _mm256_andnot_ps(sign, _mm256_mul_ps(diag, _mm256_add_ps(a, b)));
                let o3 = _mm256_andnot_ps(sign, _mm256_mul_ps(diag, _mm256_sub_ps(a, b)));
                let m1 = _mm256_cmp_ps::<_CMP_GT_OQ>(o1, o0);
                let best = _mm256_blendv_ps(o0, o1, m1);
                let m2 = _mm256_cmp_ps::<_CMP_GT_OQ>(o2, best);
                let best = _mm256_blendv_ps(best, o2, m2);
                let m3 = _mm256_cmp_ps::<_CMP_GT_OQ>(o3, best);
                let pick = |d0: __m256, d1: __m256, d2: __m256, d3: __m256| _mm256_blendv_ps(_mm256_blendv_ps(_mm256_blendv_ps(d0, d1, m1), d2, m2), d3, m3);
                let n1 = pick(at(norm, k - 1), at(norm, k - width), at(norm, k - width - 1), at(norm, k - width + 1));
                let n2 = pick(at(norm, k + 1), at(norm, k + width), at(norm, k + width + 1), at(norm, k + width - 1));
                let keep = _mm256_and_ps(pass, _mm256_and_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(n, n1), _mm256_cmp_ps::<_CMP_GT_OQ>(n, n2)));
                let strong = _mm256_and_ps(keep, _mm256_cmp_ps::<_CMP_GE_OQ>(n, vhigh));
                let bytes =
                    SPREAD[_mm256_movemask_ps(keep) as usize] * u64::from(WEAK) + SPREAD[_mm256_movemask_ps(strong) as usize] * u64::from(STRONG - WEAK);
                std::ptr::copy_nonoverlapping(bytes.to_le_bytes().as_ptr(), row.as_mut_ptr().add(x), 8);
            }
        }
        x += 8;
    }
    x
}

/// Bit i of the index as byte i of the entry (0 or 1): eight lanes' masks to eight bytes.
#[cfg(target_arch = "x86_64")]
static SPREAD: [u64; 256] = {
    let mut t = [0u64; 256];
    let mut m = 0;
    while m < 256 {
        let mut i = 0;
        while i < 8 {
            if m >> i & 1 == 1 {
                t[m] |= 1 << (8 * i);
            }
            i += 1;
        }
        m += 1;
    }
    t
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_in_vectors_are_the_definition() {
        // Seeded random gradients (and their norms, sometimes tied with a neighbour's, sometimes
        // with the thresholds), ties between directions (|a| = |b|, a = ±b), NaN and ±∞ among
        // them, at widths from 3 to 40 (the vector groups and every tail), against the
        // definition pixel by pixel; the vector path takes most of each row.
        let mut rnd = crate::testing::xorshift(2468);
        let mut unit = move || (rnd() % 1_000_000) as f32 / 1_000_000.0;
        let mut vector_pixels = 0usize;
        let mut counts = [0usize; 3];
        for width in 3..=40usize {
            let height = 5;
            let len = width * height;
            let mut gx: Vec<f32> = (0..len).map(|_| (unit() - 0.5) * 8.0).collect();
            let mut gy: Vec<f32> = (0..len).map(|_| (unit() - 0.5) * 8.0).collect();
            for k in 0..len {
                match (unit() * 16.0) as u32 {
                    0 => gy[k] = gx[k],
                    1 => gy[k] = -gx[k],
                    2 => gy[k] = gx[k].abs(),
                    3 => gx[k] = f32::NAN,
                    4 => gy[k] = f32::INFINITY,
                    5 => (gx[k], gy[k]) = (0.0, -0.0),
                    _ => {}
                }
            }
            let mut norm: Vec<f32> = gx.iter().zip(&gy).map(|(a, b)| (a * a + b * b).sqrt()).collect();
            for k in 1..len {
                if unit() < 0.1 {
                    norm[k] = norm[k - 1];
                }
            }
            let (low, high) = (1.0f32, 4.5f32);
            norm[len / 2] = low;
            norm[len / 2 + 1] = high;
            for y in 1..height - 1 {
                let mut row = vec![0u8; width];
                suppress_row(&norm, &gx, &gy, width, y, (low, high), &mut row);
                let mut want = vec![0u8; width];
                for x in 1..width - 1 {
                    want[x] = class_of(&norm, &gx, &gy, width, y * width + x, low, high);
                }
                assert_eq!(row, want, "width {width}, row {y}");
                for x in 1..width - 1 {
                    counts[usize::from(want[x])] += 1;
                }
                vector_pixels += (width.saturating_sub(2) / 8) * 8;
            }
        }
        assert!(vector_pixels > 1000);
        assert!(counts.iter().all(|&c| c > 150), "unmarked, weak and strong pixels: {counts:?}");
    }
}
