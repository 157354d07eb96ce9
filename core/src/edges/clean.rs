//! Alg. 3, the edge cleaning: the points whose neighbourhood is too small or whose orientation
//! varies too much removed, then the isolated points in a few passes, then one point, the most
//! stable, kept per window. [`clean`] on the points of Canny ([`super::canny`]).

use super::{EdgePoint, Edges};
use crate::params::CleanParams;

/// `f` of the index of every other point within `r` of `p` (a square window) in `index` (the
/// points' indices by pixel, `u32::MAX` where none), in raster order; generic, so that `f` is
/// inlined into the window's loops. Where the window's rows lie inside the image's columns and
/// `r` ≤ 3, each row's cells are tested at once (eight in two SSE2 compares, a bit mask of the
/// points, its bits in order), the same calls in the same order.
#[inline(always)]
fn neighbours(index: &[u32], (w, h, r): (usize, usize, i64), p: &EdgePoint, f: impl FnMut(u32)) {
    #[cfg(target_arch = "x86_64")]
    let mut f = f;
    let (x0, y0) = (p.x as i64, p.y as i64);
    let rows = (y0 - r).max(0)..=(y0 + r).min(h as i64 - 1);
    #[cfg(target_arch = "x86_64")]
    if (1..=3).contains(&r) && x0 >= r && x0 + r < w as i64 && (*rows.end() as usize * w + (x0 - r) as usize + 8) <= index.len() {
        use std::arch::x86_64::*;
        let lanes = (1u32 << (2 * r + 1)) - 1;
        for y in rows {
            let base = y as usize * w + (x0 - r) as usize;
            // SAFETY: eight cells from `base`, inside `index` (tested above for the last row).
            let mask = unsafe {
                let none = _mm_set1_epi32(-1);
                let ptr = index.as_ptr().add(base).cast::<__m128i>();
                let (a, b) = (_mm_loadu_si128(ptr), _mm_loadu_si128(ptr.add(1)));
                let empty = |v: __m128i| _mm_movemask_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(v, none))) as u32;
                !(empty(a) | (empty(b) << 4))
            };
            let mut points = mask & lanes;
            if y == y0 {
                points &= !(1 << r);
            }
            while points != 0 {
                let k = points.trailing_zeros() as usize;
                f(index[base + k]);
                points &= points - 1;
            }
        }
        return;
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (x0, y0, rows);
    neighbours_one_by_one(index, (w, h, r), p, f)
}

/// [`neighbours`] cell by cell: its walk elsewhere, and the reference its masks are tested
/// against.
#[inline(always)]
fn neighbours_one_by_one(index: &[u32], (w, h, r): (usize, usize, i64), p: &EdgePoint, mut f: impl FnMut(u32)) {
    let (x0, y0) = (p.x as i64, p.y as i64);
    for y in (y0 - r).max(0)..=(y0 + r).min(h as i64 - 1) {
        for x in (x0 - r).max(0)..=(x0 + r).min(w as i64 - 1) {
            if x == x0 && y == y0 {
                continue;
            }
            let q = index[y as usize * w + x as usize];
            if q != u32::MAX {
                f(q);
            }
        }
    }
}

/// Alg. 3: remove edge points whose neighbourhood is too small or whose orientation varies too
/// much (corners), then isolated points, then keep one point, the most stable, per
/// (2d+1)×(2d+1) window (d = `min_point_distance_px`), the windows tiling the image from (0, 0).
/// A point outside the `width × height` image (never one of Canny's) is in no neighbourhood and
/// no window: it is removed first.
pub fn clean(edges: &mut Edges, params: &CleanParams) {
    let (w, h) = (edges.width as usize, edges.height as usize);
    edges.points.retain(|p| (p.x as usize) < w && (p.y as usize) < h);
    if edges.points.is_empty() {
        return;
    }
    let mut index = vec![u32::MAX; w * h];
    for (i, p) in edges.points.iter().enumerate() {
        index[p.y as usize * w + p.x as usize] = i as u32;
    }
    let every_point_indexed = edges.points.iter().enumerate().all(|(i, p)| index[p.y as usize * w + p.x as usize] == i as u32);
    let r = params.neighbourhood_radius_px as i64;
    let frame = (w, h, r);

    use rayon::prelude::*;
    // Every point's test reads the index as the pass before left it, so the points of a pass are
    // judged in parallel and the results applied after: the same as one point after another.
    // EOSM(p) and the neighbour count over the whole Canny set.
    let pts = edges.points.clone();
    let (eosm, mut alive): (Vec<f64>, Vec<bool>) = pts
        .par_iter()
        .map(|p| {
            let mut sum = 0.0f64;
            let mut count = 0u32;
            neighbours(&index, frame, p, |q| {
                let o = &pts[q as usize];
                sum += f64::from(p.tx) * f64::from(o.tx) + f64::from(p.ty) * f64::from(o.ty);
                count += 1;
            });
            (sum, !(count < params.min_neighbor_points || sum < f64::from(count) * params.min_orientation_value))
        })
        .unzip();
    let sync = |index: &mut [u32], alive: &[bool]| {
        for (i, p) in pts.iter().enumerate() {
            if !alive[i] {
                index[p.y as usize * w + p.x as usize] = u32::MAX;
            }
        }
    };
    sync(&mut index, &alive);

    // Isolated points, a few passes. A pass changes the neighbour count only of the points
    // around those it removes (the windows are symmetric), and a point kept by the pass that last
    // counted its neighbours keeps its count until one of them goes: so every pass after the
    // first judges only the living neighbours of the points the pass before removed — the
    // points a pass over all of them would remove, and no other. (Only where every point is its
    // pixel's in the index: a second point on a pixel is in no window, so every pass judges all.)
    let mut judged: Option<Vec<usize>> = None;
    for _ in 0..params.isolated_passes {
        let isolated = |&i: &usize| {
            let mut count = 0u32;
            alive[i] && {
                neighbours(&index, frame, &pts[i], |_| count += 1);
                count < params.isolated_min_neighbors
            }
        };
        let removed: Vec<usize> = match &judged {
            None => (0..pts.len()).into_par_iter().filter(isolated).collect(),
            Some(around) => around.par_iter().copied().filter(isolated).collect(),
        };
        if removed.is_empty() {
            break;
        }
        for &i in &removed {
            alive[i] = false;
            let p = &pts[i];
            index[p.y as usize * w + p.x as usize] = u32::MAX;
        }
        let mut around: Vec<usize> = Vec::new();
        for &i in &removed {
            neighbours(&index, frame, &pts[i], |q| around.push(q as usize));
        }
        around.sort_unstable();
        around.dedup();
        judged = every_point_indexed.then_some(around);
    }

    // One point per window: the one with the largest EOSM (the first in raster order on ties).
    if params.min_point_distance_px > 0 {
        // The living points of the index in raster order (Canny's order, else sorted), each
        // against the best of its window so far: the points of a window come in the window's
        // own raster order, so each window sees the comparisons of a walk over its cells, at
        // the cost of the points rather than of every pixel.
        let win = 2 * params.min_point_distance_px as usize + 1;
        let across = w.div_ceil(win);
        let mut best = vec![u32::MAX; across * h.div_ceil(win)];
        let at = |p: &EdgePoint| p.y as usize * w + p.x as usize;
        let mut order: Vec<usize> = (0..pts.len()).filter(|&i| alive[i] && index[at(&pts[i])] == i as u32).collect();
        if !order.windows(2).all(|o| at(&pts[o[0]]) < at(&pts[o[1]])) {
            order.sort_unstable_by_key(|&i| at(&pts[i]));
        }
        for q in order {
            let p = &pts[q];
            let window = &mut best[p.y as usize / win * across + p.x as usize / win];
            match *window as usize {
                b if b == u32::MAX as usize => *window = q as u32,
                b if eosm[q] <= eosm[b] => alive[q] = false,
                b => {
                    alive[b] = false;
                    *window = q as u32;
                }
            }
        }
    }

    let mut kept: Vec<EdgePoint> = pts.iter().enumerate().filter(|(i, _)| alive[*i]).map(|(i, p)| EdgePoint { eosm: eosm[i] as f32, ..*p }).collect();
    kept.sort_by_key(|p| (p.y, p.x));
    edges.points = kept;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points outside the image (a caller's, never Canny's) are removed, not filed under another
    /// pixel or a window past the last, and the points inside are cleaned as without them.
    #[test]
    fn cleaning_removes_the_points_outside_the_image() {
        let point = |x: u32, y: u32| EdgePoint::at(x, y, 1.0, 0.0);
        // Neighbours enough for (9, 7) beside column 8 to pass the tests before the windows.
        let params =
            CleanParams { neighbourhood_radius_px: 1, min_neighbor_points: 2, isolated_min_neighbors: 1, min_point_distance_px: 1, ..CleanParams::default() };
        let inside: Vec<EdgePoint> = (6..9).flat_map(|y| (0..9).map(move |x| point(x, y))).collect();
        let mut alone = Edges { points: inside.clone(), width: 9, height: 9, ..Edges::default() };
        clean(&mut alone, &params);
        assert!(!alone.points.is_empty());
        // (9, 7) is pixel 72's index in a 9-wide image, (0, 8)'s, and its window the tenth of nine.
        let outside = vec![point(9, 7), point(20, 0), point(3, 9), point(0, u32::MAX)];
        for points in [[outside.clone(), inside.clone()].concat(), [inside.clone(), outside.clone()].concat()] {
            let mut with = Edges { points, width: 9, height: 9, ..Edges::default() };
            clean(&mut with, &params);
            assert_eq!(with.points, alone.points);
        }
        let mut none = Edges { points: vec![point(0, 0)], width: 0, height: 0, ..Edges::default() };
        clean(&mut none, &params);
        assert!(none.points.is_empty());
    }

    /// The cleaning is Alg. 3 as written, one point after another: every pass of the isolated
    /// points judging every living point (not only those around the last pass's removals), the
    /// windows walked cell by cell. On random edge maps, sparse to dense, mostly of one
    /// orientation (some of exactly one: ties between the EOSMs of a window) and some of any; in
    /// raster order, and shuffled with some pixels twice. The default parameters and others
    /// (radii 1–3, up to five passes, one to three neighbours, windows of 0–2).
    #[test]
    fn cleaning_is_alg_3_point_after_point() {
        let mut next = crate::testing::xorshift(97531);
        let mut removed_by_passes = 0usize;
        for (w, h, density) in [(40usize, 30usize, 5u64), (64, 48, 15), (97, 61, 30), (50, 50, 60), (33, 80, 8), (45, 35, 40), (52, 31, 45)] {
            let mut points = Vec::new();
            for y in 0..h as u32 {
                for x in 0..w as u32 {
                    if next() % 100 < density {
                        // Mostly one orientation (so that the orientation test keeps them), some any.
                        // One orientation exactly in two maps: ties between the EOSMs of a window.
                        let a = if density % 5 == 0 && density >= 40 {
                            0.9
                        } else if next() % 5 == 0 {
                            (next() % 6283) as f32 / 1000.0
                        } else {
                            0.7 + (next() % 600) as f32 / 1000.0
                        };
                        points.push(EdgePoint::at(x, y, a.cos(), a.sin()));
                    }
                }
            }
            if density >= 30 {
                // Out of raster order, and some pixels twice (the index holds the later point).
                for i in 0..points.len() / 30 {
                    let twin = EdgePoint { tx: -points[i * 30].tx, ..points[i * 30] };
                    points.push(twin);
                }
                for i in (1..points.len()).rev() {
                    points.swap(i, next() as usize % (i + 1));
                }
            }
            let edges = Edges { width: w as u32, height: h as u32, points, ..Default::default() };
            for (radius, passes, min, window) in [(2u32, 4u32, 2u32, 1u32), (1, 5, 1, 0), (3, 3, 3, 2), (2, 0, 2, 1), (2, 5, 3, 0)] {
                let params = CleanParams {
                    neighbourhood_radius_px: radius,
                    isolated_passes: passes,
                    isolated_min_neighbors: min,
                    min_point_distance_px: window,
                    min_neighbor_points: 2,
                    ..Default::default()
                };
                let mut got = edges.clone();
                clean(&mut got, &params);
                let (want, by_passes) = clean_point_after_point(&edges, &params);
                removed_by_passes += by_passes;
                let key = |p: &EdgePoint| (p.x, p.y, p.eosm.to_bits());
                assert_eq!(got.points.iter().map(key).collect::<Vec<_>>(), want.iter().map(key).collect::<Vec<_>>(), "{w}x{h}, {density} %, {params:?}");
            }
        }
        assert!(removed_by_passes > 100, "the isolated points' passes removed {removed_by_passes}");
    }

    /// [`clean`] as Alg. 3 reads, and how many points its isolated passes removed.
    fn clean_point_after_point(edges: &Edges, params: &CleanParams) -> (Vec<EdgePoint>, usize) {
        let (w, h) = (edges.width as usize, edges.height as usize);
        let pts = &edges.points;
        let mut index = vec![u32::MAX; w * h];
        for (i, p) in pts.iter().enumerate() {
            index[p.y as usize * w + p.x as usize] = i as u32;
        }
        let frame = (w, h, i64::from(params.neighbourhood_radius_px));
        let mut eosm = vec![0.0f64; pts.len()];
        let mut alive = vec![true; pts.len()];
        for (i, p) in pts.iter().enumerate() {
            let (mut sum, mut count) = (0.0f64, 0u32);
            neighbours_one_by_one(&index, frame, p, |q| {
                let o = &pts[q as usize];
                sum += f64::from(p.tx) * f64::from(o.tx) + f64::from(p.ty) * f64::from(o.ty);
                count += 1;
            });
            eosm[i] = sum;
            alive[i] = !(count < params.min_neighbor_points || sum < f64::from(count) * params.min_orientation_value);
        }
        let unindex = |index: &mut [u32], alive: &[bool]| {
            for (i, p) in pts.iter().enumerate() {
                if !alive[i] {
                    index[p.y as usize * w + p.x as usize] = u32::MAX;
                }
            }
        };
        unindex(&mut index, &alive);
        let mut by_passes = 0;
        for _ in 0..params.isolated_passes {
            let removed: Vec<usize> = (0..pts.len())
                .filter(|&i| {
                    let mut count = 0;
                    neighbours_one_by_one(&index, frame, &pts[i], |_| count += 1);
                    alive[i] && count < params.isolated_min_neighbors
                })
                .collect();
            if removed.is_empty() {
                break;
            }
            by_passes += removed.len();
            for i in removed {
                alive[i] = false;
            }
            unindex(&mut index, &alive);
        }
        if params.min_point_distance_px > 0 {
            let win = 2 * params.min_point_distance_px as usize + 1;
            for ty in (0..h).step_by(win) {
                for tx in (0..w).step_by(win) {
                    let mut best: Option<usize> = None;
                    for y in ty..(ty + win).min(h) {
                        for x in tx..(tx + win).min(w) {
                            let q = index[y * w + x];
                            if q == u32::MAX {
                                continue;
                            }
                            let q = q as usize;
                            match best {
                                Some(b) if eosm[q] <= eosm[b] => alive[q] = false,
                                Some(b) => {
                                    alive[b] = false;
                                    best = Some(q);
                                }
                                None => best = Some(q),
                            }
                        }
                    }
                }
            }
        }
        let mut kept: Vec<EdgePoint> = (0..pts.len()).filter(|&i| alive[i]).map(|i| EdgePoint { eosm: eosm[i] as f32, ..pts[i] }).collect();
        kept.sort_by_key(|p| (p.y, p.x));
        (kept, by_passes)
    }

    /// The cleaning's neighbour walk by row masks calls its function with the same points in the
    /// same order as cell by cell: every pixel of random index maps (empty to full, the image's
    /// borders and last rows among them, a window reaching past every side) for radii 1–4.
    #[test]
    fn the_neighbours_by_row_masks_are_those_cell_by_cell() {
        let mut next = crate::testing::xorshift(31337);
        let mut calls = 0usize;
        for (w, h) in [(1usize, 1usize), (3, 7), (7, 3), (17, 9), (64, 40), (9, 64)] {
            for density in [0u64, 5, 30, 70, 100] {
                let index: Vec<u32> = (0..w * h).map(|i| if next() % 100 < density { i as u32 } else { u32::MAX }).collect();
                for r in 1..=4i64 {
                    for y in 0..h {
                        for x in 0..w {
                            let p = EdgePoint::at(x as u32, y as u32, 1.0, 0.0);
                            let (mut fast, mut slow) = (Vec::new(), Vec::new());
                            neighbours(&index, (w, h, r), &p, |q| fast.push(q));
                            neighbours_one_by_one(&index, (w, h, r), &p, |q| slow.push(q));
                            assert_eq!(fast, slow, "{w}x{h}, {density} %, r = {r}, at ({x}, {y})");
                            calls += slow.len();
                        }
                    }
                }
            }
        }
        assert!(calls > 100_000, "{calls}");
    }
}
