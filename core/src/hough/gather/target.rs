//! The targets of the native voter's votes ([`super::fill_columns`]): for each point and column,
//! the first lane of its eight-lane addition in the padded column and its row of
//! `HoughGrid::weights_shifted` — one at a time, or sixteen points to an AVX-512 vector, the same
//! integers.

use super::MARGIN;

/// The constants of one column's votes in [`super::fill_columns`].
#[derive(Clone, Copy)]
pub(super) struct VoteColumn {
    /// cos and sin of the column's angle.
    pub(super) c: f32,
    pub(super) s: f32,
    /// Added to a point's angle cell, its absolute value is the point's angle offset.
    pub(super) base: i32,
    /// The first of the five cells of a vote, relative to the point's own cell.
    pub(super) first: i32,
    /// 1 / Δρ.
    pub(super) inv: f32,
    /// Cells of the column.
    pub(super) cells: i32,
    /// The angle offset whose weights are zeros (window + 1).
    pub(super) outside: u32,
}

impl VoteColumn {
    /// [`VoteColumn::target`] of sixteen points in AVX-512 lanes, the first lanes and entries
    /// written to `starts` and `rows`: the same operations lane by
    /// lane (the FMA and the products in f32, the rounding as [`round_to_cell`]'s addition, the
    /// clamp and the angle offset in i32), so the same integers (tested).
    ///
    /// # Safety
    /// The CPU must have the features of [`crate::cpu::has_avx512`].
    #[cfg(target_arch = "x86_64")]
    #[inline]
    #[target_feature(enable = "fma,avx2,avx512f,avx512vl,avx512bw,avx512dq")]
    pub(super) fn targets16<const UNIT_RESOLUTION: bool>(&self, x: &[f32; 16], y: &[f32; 16], angle: &[i32; 16], starts: &mut [u32; 16], rows: &mut [u32; 16]) {
        use std::arch::x86_64::*;
        const MAGIC: f32 = 12_582_912.0; // as in `round_to_cell`
        // SAFETY: sixteen values each; the loads are unaligned.
        let (x, y, angle) = unsafe { (_mm512_loadu_ps(x.as_ptr()), _mm512_loadu_ps(y.as_ptr()), _mm512_loadu_si512(angle.as_ptr().cast())) };
        let mut rho = _mm512_fmadd_ps(x, _mm512_set1_ps(self.c), _mm512_mul_ps(y, _mm512_set1_ps(self.s)));
        if !UNIT_RESOLUTION {
            rho = _mm512_mul_ps(rho, _mm512_set1_ps(self.inv));
        }
        let rounded = _mm512_sub_epi32(_mm512_castps_si512(_mm512_add_ps(rho, _mm512_set1_ps(MAGIC))), _mm512_set1_epi32(MAGIC.to_bits() as i32));
        let cell = _mm512_add_epi32(rounded, _mm512_set1_epi32(self.first));
        let cell = _mm512_min_epi32(_mm512_max_epi32(cell, _mm512_set1_epi32(-(MARGIN as i32))), _mm512_set1_epi32(self.cells));
        // The offset's absolute value as an unsigned integer (`vpabsd` leaves i32::MIN, which
        // is 2^31 unsigned, as `unsigned_abs` does), then at most `outside`.
        let offset = _mm512_min_epu32(_mm512_abs_epi32(_mm512_add_epi32(angle, _mm512_set1_epi32(self.base))), _mm512_set1_epi32(self.outside as i32));
        let start = _mm512_add_epi32(_mm512_and_si512(cell, _mm512_set1_epi32(!3)), _mm512_set1_epi32(MARGIN as i32));
        let row = _mm512_add_epi32(_mm512_slli_epi32::<2>(offset), _mm512_and_si512(cell, _mm512_set1_epi32(3)));
        // SAFETY: sixteen u32 each; the stores are unaligned.
        unsafe {
            _mm512_storeu_si512(starts.as_mut_ptr().cast(), start);
            _mm512_storeu_si512(rows.as_mut_ptr().cast(), row);
        }
    }

    /// A vote's first lane in the padded buffer (a multiple of four) and its entry in
    /// `weights_shifted`. A first cell more than MARGIN cells outside the column (all five
    /// outside; garbage from a non-finite point too) is moved to MARGIN cells outside: its
    /// weights then land in a margin as well.
    #[inline(always)]
    pub(super) fn target<const UNIT_RESOLUTION: bool>(&self, x: f32, y: f32, angle: i32) -> (u32, u32) {
        let rho = if UNIT_RESOLUTION { x.mul_add(self.c, y * self.s) } else { x.mul_add(self.c, y * self.s) * self.inv };
        let cell = round_to_cell(rho).wrapping_add(self.first).clamp(-(MARGIN as i32), self.cells);
        let row = angle.wrapping_add(self.base).unsigned_abs().min(self.outside);
        (((cell & !3) + MARGIN as i32) as u32, row * 4 + (cell & 3) as u32)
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

#[cfg(test)]
mod tests {
    use super::*;
    #[cfg(target_arch = "x86_64")]
    use crate::hough::grid::DISTANCE_WINDOW;

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn votes_targeted_sixteen_at_a_time_are_those_targeted_one_by_one() {
        if !crate::cpu::has_avx512() {
            eprintln!("no AVX-512 here: the sixteen-lane targets are not built for this CPU");
            return;
        }
        let mut next = crate::testing::xorshift(4242);
        let mut rnd = move || (next() % 1_000_003) as f32 / 1_000_003.0;
        // Coordinates of every scale (within the column, past its ends, at the limits of the
        // rounding), non-finite values (first, so that they are in the groups tested), halves
        // of a cell (the ties); angle offsets within the window, at its edge and far beyond, of
        // either sign.
        let special = [0.0, -0.0, 1e9, -1e9, 4.2e6, -4.2e6, f32::MAX, f32::MIN, f32::INFINITY, f32::NEG_INFINITY, f32::NAN, -f32::NAN, 1e-30];
        let mut xs: Vec<f32> = special.to_vec();
        xs.extend((0..4000).map(|_| (rnd() - 0.5) * 4000.0));
        xs.extend((0..400).map(|i| i as f32 * 0.5 - 100.0));
        xs.resize(xs.len().div_ceil(16) * 16, 1.5);
        let n = xs.len();
        let mut ys: Vec<f32> = (0..n).map(|i| if i % 7 == 0 { 0.0 } else { (rnd() - 0.5) * 3000.0 }).collect();
        // And the special values as y, for other x.
        ys[16..16 + special.len()].copy_from_slice(&special);
        let angles: Vec<i32> = (0..n).map(|i| if i % 11 == 0 { i32::MAX / 2 } else if i % 13 == 0 { -40_000 } else { (rnd() * 1800.0) as i32 }).collect();
        let (mut tested, mut non_finite) = (0, 0);
        for (trig, inv, base, cells) in [([0.6f32, 0.8f32], 1.0f32, -900, 3001), ([1.0, 0.0], 1.0, 0, 17), ([-0.28, 0.96], 1.0 / 0.7, -1799, 4000), ([0.0, 1.0], 2.5, 1800, 3001)] {
            let column = VoteColumn { c: trig[0], s: trig[1], base, first: cells / 2 - DISTANCE_WINDOW, inv, cells, outside: 101 };
            for g in 0..n / 16 {
                let r = g * 16..g * 16 + 16;
                let (x, y, an): (&[f32; 16], &[f32; 16], &[i32; 16]) = (xs[r.clone()].try_into().unwrap(), ys[r.clone()].try_into().unwrap(), angles[r.clone()].try_into().unwrap());
                for unit in [true, false] {
                    let (mut starts, mut rows) = ([0u32; 16], [0u32; 16]);
                    // SAFETY: the CPU has AVX-512 (checked above).
                    unsafe {
                        if unit {
                            column.targets16::<true>(x, y, an, &mut starts, &mut rows);
                        } else {
                            column.targets16::<false>(x, y, an, &mut starts, &mut rows);
                        }
                    }
                    for j in 0..16 {
                        let one = if unit { column.target::<true>(x[j], y[j], an[j]) } else { column.target::<false>(x[j], y[j], an[j]) };
                        tested += 1;
                        if x[j].mul_add(column.c, y[j] * column.s).is_nan() {
                            // A NaN's cell depends on its sign, which the language leaves to
                            // the instruction that made it: both builds put its five cells
                            // outside the column (in a margin), with the same angle offset.
                            non_finite += 1;
                            let outside = |(start, row): (u32, u32)| {
                                let cell = start as i64 - MARGIN as i64 + i64::from(row & 3);
                                cell + 5 <= 0 || cell >= i64::from(cells)
                            };
                            assert!(outside((starts[j], rows[j])) && outside(one), "x {} y {}: {:?} {one:?}", x[j], y[j], (starts[j], rows[j]));
                            assert_eq!(rows[j] >> 2, one.1 >> 2);
                        } else {
                            assert_eq!((starts[j], rows[j]), one, "x {} y {} angle {} unit {unit}", x[j], y[j], an[j]);
                        }
                    }
                }
            }
        }
        assert!(non_finite > 8 && tested > 30_000, "{non_finite} of {tested}");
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
