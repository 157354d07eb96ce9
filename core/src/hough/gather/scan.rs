//! The column scan of the native voter ([`super::gather_chunk`]): the candidates of one filled
//! column, Alg. 12's peak test with the kernels' tie rule, 64 cells below the minimum skipped at
//! once and blocks of 16 tested as bit masks (AVX2 compares where the CPU has them).

use crate::hough::grid::{HoughGrid, Peak};
use crate::hough::twin::is_local_max;

/// The candidates of column `la` (`cur`, between `prev` and `next`, all of the grid's
/// length) among its cells `s0..s1`, in the order of the cells, pushed to `out`: cells above
/// `min_score` that are peaks by [`local_max`]. Blocks of 16 cells are tested in vectors where
/// all their neighbours are inside the columns (not at the seam of the angles, not at a column's
/// first or last cell), the rest cell by cell.
#[inline(always)]
pub(super) fn scan_column<const AVX2: bool>(grid: &HoughGrid, la: u32, (prev, cur, next): (&[u32], &[u32], &[u32]), (s0, s1): (usize, usize), min_score: u32, out: &mut Vec<Peak>) {
    let d = cur.len();
    let (vs, ve) = if la > 0 && la + 1 < grid.angle_cells && s1 > s0 {
        let vs = s0.max(1);
        let end = s1.min(d.saturating_sub(1)).max(vs);
        (vs, vs + (end - vs) / 16 * 16)
    } else {
        (s1, s1)
    };
    let scalar = |range: std::ops::Range<usize>, out: &mut Vec<Peak>| {
        for di in range {
            let v = cur[di];
            if v > min_score && local_max(grid, la, di, v, prev, cur, next) {
                out.push(Peak { angle: la, distance: di as u32, score: v });
            }
        }
    };
    scalar(s0..vs, out);
    if ve > vs {
        block_masks::peaks::<AVX2>(&prev[vs - 1..ve + 1], &cur[vs - 1..ve + 1], &next[vs - 1..ve + 1], min_score, |o, score| {
            out.push(Peak { angle: la, distance: (vs + o) as u32, score })
        });
    }
    scalar(ve..s1.max(ve), out);
}

/// The peak test of blocks of 16 cells as bit masks (bit j for cell j + 1 of the 18 cells
/// passed: the block and a neighbour on each side), with AVX2 intrinsics in the build that has
/// them (`AVX2`, called only where the CPU has it) and portable code otherwise: the same bits.
mod block_masks {
    /// The peaks among cells 1 … len − 2 of the middle column `c` (a multiple of 16 of them, with
    /// a neighbour on each side; `p` and `n` the columns before and after over the same cells):
    /// `found(o, score)` for each, at cell o + 1, in the order of the cells.
    #[inline(always)]
    pub(super) fn peaks<const AVX2: bool>(p: &[u32], c: &[u32], n: &[u32], min: u32, mut found: impl FnMut(usize, u32)) {
        let len = c.len().min(p.len()).min(n.len());
        let mut o = 0;
        while o + 18 <= len {
            // Four blocks at a time with nothing above the minimum (most of a column) are skipped
            // on one maximum, the lanes reduced once.
            if let Some(cells) = c.get(o + 1..o + 65).and_then(|c| <&[u32; 64]>::try_from(c).ok()) {
                if cells.iter().fold(0, |m, &v| m.max(v)) <= min {
                    o += 64;
                    continue;
                }
            }
            if let (Some(p), Some(c), Some(n)) = (block18(p, o), block18(c, o), block18(n, o)) {
                let hot = above::<AVX2>(c, min);
                if hot != 0 {
                    let mut m = hot & local_max::<AVX2>(p, c, n);
                    while m != 0 {
                        let j = m.trailing_zeros() as usize;
                        found(o + j, c[j + 1]);
                        m &= m - 1;
                    }
                }
            }
            o += 16;
        }
    }

    /// Cells o … o + 17 of `a`.
    #[inline(always)]
    fn block18(a: &[u32], o: usize) -> Option<&[u32; 18]> {
        a.get(o..o + 18)?.try_into().ok()
    }

    /// Bit j set where cell j + 1 of `c` is above `min`.
    #[inline(always)]
    pub(super) fn above<const AVX2: bool>(c: &[u32; 18], min: u32) -> u32 {
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            // SAFETY: `AVX2` is true only in the build that runs where the CPU has AVX2.
            return unsafe { avx2::above(c, min) };
        }
        let mut m = 0u32;
        for j in 0..16 {
            m |= u32::from(c[j + 1] > min) << j;
        }
        m
    }

    /// Bit j set where cell j + 1 of the middle column `c` is a peak by [`super::local_max`]'s
    /// rule against its eight neighbours in `p`, `c` and `n` (the columns before and after, over
    /// the same cells): above those before it in (angle, distance) order, at least those after it.
    #[inline(always)]
    pub(super) fn local_max<const AVX2: bool>(p: &[u32; 18], c: &[u32; 18], n: &[u32; 18]) -> u32 {
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            // SAFETY: as in `above`.
            return unsafe { avx2::local_max(p, c, n) };
        }
        let mut m = 0u32;
        for j in 0..16 {
            let v = c[j + 1];
            let before = (v > p[j]) & (v > p[j + 1]) & (v > p[j + 2]) & (v > c[j]);
            let after = (v >= c[j + 2]) & (v >= n[j]) & (v >= n[j + 1]) & (v >= n[j + 2]);
            m |= u32::from(before & after) << j;
        }
        m
    }

    #[cfg(target_arch = "x86_64")]
    mod avx2 {
        use std::arch::x86_64::*;

        /// Eight cells from `a[at..]`, their sign bits flipped so that a signed comparison of
        /// two such vectors is the unsigned comparison of the cells.
        #[inline]
        #[target_feature(enable = "avx2")]
        fn load(a: &[u32; 18], at: usize) -> __m256i {
            let lanes = &a[at..at + 8];
            // SAFETY: `lanes` is eight readable u32s; the load is unaligned.
            let v = unsafe { _mm256_loadu_si256(lanes.as_ptr().cast()) };
            _mm256_xor_si256(v, _mm256_set1_epi32(i32::MIN))
        }

        /// The lanes of a comparison mask as eight bits.
        #[inline]
        #[target_feature(enable = "avx2")]
        fn bits(m: __m256i) -> u32 {
            _mm256_movemask_ps(_mm256_castsi256_ps(m)) as u32
        }

        #[inline]
        #[target_feature(enable = "avx2")]
        pub(super) fn above(c: &[u32; 18], min: u32) -> u32 {
            let min = _mm256_set1_epi32((min ^ 0x8000_0000) as i32);
            bits(_mm256_cmpgt_epi32(load(c, 1), min)) | bits(_mm256_cmpgt_epi32(load(c, 9), min)) << 8
        }

        #[inline]
        #[target_feature(enable = "avx2")]
        pub(super) fn local_max(p: &[u32; 18], c: &[u32; 18], n: &[u32; 18]) -> u32 {
            let half = |k: usize| {
                let v = load(c, k + 1);
                let gt = |x: __m256i| _mm256_cmpgt_epi32(v, x);
                let lt = |x: __m256i| _mm256_cmpgt_epi32(x, v);
                let before = _mm256_and_si256(_mm256_and_si256(gt(load(p, k)), gt(load(p, k + 1))), _mm256_and_si256(gt(load(p, k + 2)), gt(load(c, k))));
                let above_after = _mm256_or_si256(_mm256_or_si256(lt(load(c, k + 2)), lt(load(n, k))), _mm256_or_si256(lt(load(n, k + 1)), lt(load(n, k + 2))));
                bits(_mm256_andnot_si256(above_after, before))
            };
            half(0) | half(8) << 8
        }
    }
}

/// [`is_local_max`] (the kernels' tie rule: above the neighbours before it in (angle, distance)
/// order, at least the ones after it), directly on the three columns where neither the seam of
/// the angles nor the end of a column is among the neighbours, else by [`is_local_max`] itself.
#[inline(always)]
fn local_max(grid: &HoughGrid, la: u32, di: usize, v: u32, prev: &[u32], cur: &[u32], next: &[u32]) -> bool {
    match (prev.get(di.wrapping_sub(1)..di + 2), cur.get(di.wrapping_sub(1)..di + 2), next.get(di.wrapping_sub(1)..di + 2)) {
        (Some(&[p0, p1, p2]), Some(&[c0, _, c2]), Some(&[n0, n1, n2])) if la > 0 && la + 1 < grid.angle_cells => {
            v > p0 && v > p1 && v > p2 && v > c0 && v >= c2 && v >= n0 && v >= n1 && v >= n2
        }
        _ => is_local_max(grid, la, di as u32, v, prev, cur, next),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hough::grid::grid;

    #[test]
    fn the_column_scan_finds_the_twins_peaks_in_either_build() {
        // Columns of a few small values (ties everywhere, so the tie rule decides most cells),
        // at the seam, next to it and inside, over spans that start and end at the columns' ends,
        // one cell in, and off the blocks of 16; the twin's rule tested cell by cell.
        let g = grid();
        let d = g.distance_cells as usize;
        let mut next = crate::testing::xorshift(2024);
        // Dense (every cell 0 … top − 1) or sparse (one cell in 50 nonzero: runs of blocks with
        // nothing above the minimum, which the scan skips four at a time).
        let mut column = |top: u64, sparse: bool| {
            (0..d).map(|_| if !sparse || next() % 50 == 0 { (next() % top) as u32 } else { 0 }).collect::<Vec<u32>>()
        };
        let builds: &[bool] = if crate::cpu::has_avx2_fma() { &[false, true] } else { &[false] };
        for (trial, la) in [0u32, 1, 2, 900, g.angle_cells - 2, g.angle_cells - 1, 3, 901].into_iter().enumerate() {
            let (top, sparse) = if trial < 6 { ([3u64, 4, 6][trial % 3], false) } else { (5, true) };
            let cols = [column(top, sparse), column(top, sparse), column(top, sparse)];
            let mut found = 0;
            for span in [(0, d), (1, d - 1), (0, 1), (3, 3), (5, 40), (17, d - 2), (d - 20, d)] {
                for min_score in [0u32, 1] {
                    let want: Vec<Peak> = (span.0..span.1)
                        .filter(|&di| cols[1][di] > min_score && is_local_max(&g, la, di as u32, cols[1][di], &cols[0], &cols[1], &cols[2]))
                        .map(|di| Peak { angle: la, distance: di as u32, score: cols[1][di] })
                        .collect();
                    found += want.len();
                    for &avx2 in builds {
                        let mut got = Vec::new();
                        let columns = (&cols[0][..], &cols[1][..], &cols[2][..]);
                        if avx2 {
                            #[cfg(target_arch = "x86_64")]
                            {
                                #[target_feature(enable = "avx2")]
                                fn scan(g: &HoughGrid, la: u32, c: (&[u32], &[u32], &[u32]), span: (usize, usize), min: u32, out: &mut Vec<Peak>) {
                                    scan_column::<true>(g, la, c, span, min, out)
                                }
                                // SAFETY: the CPU has AVX2 (`builds`).
                                unsafe { scan(&g, la, columns, span, min_score, &mut got) };
                            }
                        } else {
                            scan_column::<false>(&g, la, columns, span, min_score, &mut got);
                        }
                        assert_eq!(got, want, "la {la}, span {span:?}, min {min_score}, AVX2 {avx2}");
                    }
                }
            }
            assert!(found > if sparse { 10 } else { 100 }, "la {la}: {found} peaks, a scan that finds few tests little");
        }
    }
}
