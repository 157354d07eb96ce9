//! The CPU twins of the GPU voting kernels (`shaders/hough_vote.wgsl`, `shaders/hough_peaks.wgsl`)
//! for one accumulator chunk, Alg. 11–12: the same arithmetic vote for vote, so the integer sums
//! and the candidate cells are equal to the GPU's. The kernel tests compare the two.

use super::grid::{Candidate, ChunkInfo, HoughGrid, VotePoint, DISTANCE_WINDOW};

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

/// The tie rule and seam mirroring of `hough_peaks.wgsl`, on three columns.
pub(super) fn is_local_max(grid: &HoughGrid, la: u32, d: u32, v: u32, prev: &[u32], cur: &[u32], next: &[u32]) -> bool {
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
