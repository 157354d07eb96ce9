//! Stage 1's first two steps on the CPU (§2.1 steps 1–2): the recursive Gaussian and the paper's
//! rotation-invariant gradient. [`RecursiveGaussian::apply`] and [`gradient`] are the CPU twins of
//! `shaders/gauss.wgsl` and `shaders/gradient.wgsl` (tested against the kernels);
//! [`smooth_gradient`] is the same arithmetic bit for bit, vectorised and on every core: the
//! native path that a CPU adapter takes.

/// Filter constants of the recursive Gaussian (Alvarez–Mazorra, ref. [6] of the paper): each of
/// the `iterations` passes is a causal and an anti-causal first-order recursion with pole λ,
/// followed by a gain ν (applied once at the end as ν^iterations).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RecursiveGaussian {
    /// Pole λ.
    pub lambda: f32,
    /// 1/(1 − λ): boundary factor (constant extension of the signal).
    pub boundary: f32,
    /// Total gain ν^iterations.
    pub gain: f32,
    /// Number of passes.
    pub iterations: u32,
}

impl RecursiveGaussian {
    /// The filter for standard deviation `sigma` with `iterations` passes: each pass is the
    /// implicit discretisation of the heat equation over time t = σ²/(2·iterations).
    pub fn new(sigma: f64, iterations: u32) -> Self {
        let n = f64::from(iterations.max(1));
        let t = sigma * sigma / (2.0 * n);
        let lambda = (1.0 + 2.0 * t - (4.0 * t + 1.0).sqrt()) / (2.0 * t);
        let nu = lambda / t;
        RecursiveGaussian { lambda: lambda as f32, boundary: (1.0 / (1.0 - lambda)) as f32, gain: nu.powf(n) as f32, iterations: iterations.max(1) }
    }

    /// Filter one line (a row or a column, reached with `stride`) in place. This is the exact
    /// order of operations of `shaders/gauss.wgsl`.
    pub fn filter_line(&self, data: &mut [f32], start: usize, len: usize, stride: usize) {
        if len == 0 {
            return;
        }
        let at = |i: usize| start + i * stride;
        let l = self.lambda;
        for _ in 0..self.iterations {
            data[at(0)] *= self.boundary;
            for i in 1..len {
                data[at(i)] += l * data[at(i - 1)];
            }
            data[at(len - 1)] *= self.boundary;
            for i in (0..len - 1).rev() {
                data[at(i)] += l * data[at(i + 1)];
            }
        }
        for i in 0..len {
            data[at(i)] *= self.gain;
        }
    }

    /// [`filter_line`](Self::filter_line) down every column of a row-major block of `rows` rows
    /// of `cols` values at once: each step is one operation across a row (which the compiler
    /// vectorises), each column sees exactly the operations of `filter_line` in its order.
    fn filter_columns(&self, data: &mut [f32], cols: usize, rows: usize) {
        let data = &mut data[..rows * cols];
        // SAFETY: `data` holds `rows` rows of `cols` values (the slice above) and is borrowed
        // mutably for the call.
        unsafe { self.filter_columns_at(data.as_mut_ptr(), cols, cols, rows) }
    }

    /// [`filter_columns`](Self::filter_columns) on `cols` columns of `rows` rows that lie
    /// `stride` values apart from `data` on: the columns of a strip of an image, in place.
    ///
    /// # Safety
    /// `stride` must be at least `cols` (so that the rows' runs are disjoint), `data` valid for
    /// reads and writes of the `cols` values at `data + i·stride` for every row i < `rows`, and
    /// nothing else may read or write them during the call.
    unsafe fn filter_columns_at(&self, data: *mut f32, stride: usize, cols: usize, rows: usize) {
        if rows == 0 || cols == 0 {
            return;
        }
        // SAFETY (of `row` and `two`): rows i and j ≠ i are disjoint runs of `cols` values that
        // the caller lends us; at most one of them is borrowed mutably at a time.
        let row = |i: usize| unsafe { std::slice::from_raw_parts_mut(data.add(i * stride), cols) };
        let two = |i: usize, j: usize| unsafe {
            (std::slice::from_raw_parts_mut(data.add(i * stride), cols), &*std::slice::from_raw_parts(data.add(j * stride), cols))
        };
        let l = self.lambda;
        for _ in 0..self.iterations {
            scale(row(0), self.boundary);
            for i in 1..rows {
                let (cur, prev) = two(i, i - 1);
                add_scaled(cur, prev, l);
            }
            scale(row(rows - 1), self.boundary);
            for i in (0..rows - 1).rev() {
                let (cur, next) = two(i, i + 1);
                add_scaled(cur, next, l);
            }
        }
        for i in 0..rows {
            scale(row(i), self.gain);
        }
    }

    /// CPU twin of the GPU Gaussian: rows, then columns.
    pub fn apply(&self, data: &mut [f32], width: usize, height: usize) {
        for y in 0..height {
            self.filter_line(data, y * width, width, 1);
        }
        for x in 0..width {
            self.filter_line(data, x, height, width);
        }
    }
}

/// `cur[i] += l·other[i]`, a product and a sum, value by value: one step of the recursion
/// across a row of columns. A function of its own (not inlined), so that the compiler knows the
/// two rows apart and vectorises the loop.
#[inline(never)]
fn add_scaled(cur: &mut [f32], other: &[f32], l: f32) {
    cur.iter_mut().zip(other).for_each(|(c, o)| *c += l * *o);
}

/// `v[i] *= k`, value by value.
#[inline(never)]
fn scale(v: &mut [f32], k: f32) {
    v.iter_mut().for_each(|x| *x *= k);
}

/// Coefficients of the paper's 3×3 gradient masks (§2.1 step 2), whose norm is invariant under
/// rotations of 45°: the centre row/column weight 0.5(√2 − 1) and the corner weight
/// 0.25(2 − √2).
pub const GRADIENT_CENTRE: f32 = 0.207_106_78;
/// Corner weight of the gradient masks.
pub const GRADIENT_CORNER: f32 = 0.146_446_6;

/// CPU twin of `shaders/gradient.wgsl`: the gradient of `img` with the image border replicated.
pub fn gradient(img: &[f32], width: usize, height: usize) -> (Vec<f32>, Vec<f32>) {
    let mut gx = vec![0.0f32; width * height];
    let mut gy = vec![0.0f32; width * height];
    for y in 0..height {
        let ym = y.saturating_sub(1);
        let yp = (y + 1).min(height - 1);
        for x in 0..width {
            let xm = x.saturating_sub(1);
            let xp = (x + 1).min(width - 1);
            let p = |xx: usize, yy: usize| img[yy * width + xx];
            let dx_c = p(xp, y) - p(xm, y);
            let dx_k = (p(xp, ym) - p(xm, ym)) + (p(xp, yp) - p(xm, yp));
            let dy_c = p(x, yp) - p(x, ym);
            let dy_k = (p(xm, yp) - p(xm, ym)) + (p(xp, yp) - p(xp, ym));
            gx[y * width + x] = GRADIENT_CENTRE * dx_c + GRADIENT_CORNER * dx_k;
            gy[y * width + x] = GRADIENT_CENTRE * dy_c + GRADIENT_CORNER * dy_k;
        }
    }
    (gx, gy)
}

/// Columns of one strip of [`smooth_gradient`]'s column pass (64 floats a row: the strip of a
/// 4000-row image stays in a core's L2 cache).
const STRIP_COLUMNS: usize = 64;

/// Rows of a block of [`smooth_gradient`]'s row pass for rows of `width` values: 16, 32, 48 or
/// 64, as many as keep the block turned on its side within [`ROW_BLOCK_BYTES`]. A step of the
/// recursion waits on the step before it (a product and a sum) for each of the block's rows; 16
/// rows are one AVX-512 vector (two AVX2 ones), so more rows give the core independent vectors
/// to overlap (the example's gradient stage 11 % faster at 64 than at 16, one thread), while the
/// block and its copy stay in a core's L2 cache on wide pictures.
fn row_block(width: usize) -> usize {
    (ROW_BLOCK_BYTES / (4 * width.max(1)) / 16 * 16).clamp(16, 64)
}

/// The most bytes of a row block turned on its side ([`row_block`]): with the block itself,
/// within 1 MB, the L2 cache of a core of the servers this runs on.
const ROW_BLOCK_BYTES: usize = 512 * 1024;

/// The native CPU path of stage 1's first two steps (§2.1 steps 1–2): the recursive Gaussian
/// of `grey` and the gradient of the result, **bit for bit** [`RecursiveGaussian::apply`]
/// followed by [`gradient`] (the same operations on every value in the same order), on every
/// core. The rows are filtered in parallel blocks of 16–64 ([`row_block`]), each block turned on
/// its side so that its recursions run as one vectorised loop; then the columns, in parallel strips of
/// [`STRIP_COLUMNS`], each filtered in place down the image a whole row of the strip at a time
/// (vectorised); then the gradient, rows in parallel, straight into its two outputs (the only
/// buffers beside the smoothed image: a one-shot run's memory is first touched, at a page fault
/// every 4 KB). What a CPU adapter (lavapipe, llvmpipe) runs instead of the emulated kernels,
/// several times faster (bench report).
///
/// `grey` must hold `width × height` values, with both sides at least 1.
pub fn smooth_gradient(grey: &[f32], width: usize, height: usize, filter: &RecursiveGaussian) -> (Vec<f32>, Vec<f32>) {
    use rayon::prelude::*;
    let (w, h) = (width, height);
    if w == 0 || h == 0 {
        return (Vec::new(), Vec::new());
    }
    // The rows, a block at a time, turned on its side so that the recursion along a row runs
    // across the block's rows at once.
    let mut rows = grey[..w * h].to_vec();
    rows.par_chunks_mut(w * row_block(w)).for_each(|block| {
        let n = block.len() / w;
        let mut side = vec![0.0f32; w * n];
        for (r, row) in block.chunks_exact(w).enumerate() {
            for (x, &v) in row.iter().enumerate() {
                side[x * n + r] = v;
            }
        }
        filter.filter_columns(&mut side, n, w);
        for (r, row) in block.chunks_exact_mut(w).enumerate() {
            for (x, v) in row.iter_mut().enumerate() {
                *v = side[x * n + r];
            }
        }
    });
    // The columns, in strips of STRIP_COLUMNS in parallel, each strip filtered in place.
    struct Image(*mut f32);
    // SAFETY: the strips' tasks write disjoint columns through the pointer (below).
    unsafe impl Sync for Image {}
    let image = Image(rows.as_mut_ptr());
    (0..w.div_ceil(STRIP_COLUMNS)).into_par_iter().for_each(|s| {
        let (x0, x1) = (s * STRIP_COLUMNS, ((s + 1) * STRIP_COLUMNS).min(w));
        let image = &image;
        // SAFETY: `rows` holds h rows of w values and outlives the parallel loop, which is the
        // only access to it meanwhile; the strips' columns x0..x1 are disjoint, so each task
        // alone reads and writes its columns of every row.
        unsafe { filter.filter_columns_at(image.0.add(x0), w, x1 - x0, h) };
    });
    let smooth = rows;
    // The gradient, rows in parallel.
    let (mut gx, mut gy) = (vec![0.0f32; w * h], vec![0.0f32; w * h]);
    gx.par_chunks_mut(w).zip(gy.par_chunks_mut(w)).enumerate().for_each(|(y, (gx, gy))| {
        let (ym, yp) = (y.saturating_sub(1), (y + 1).min(h - 1));
        let (rm, r, rp) = (&smooth[ym * w..][..w], &smooth[y * w..][..w], &smooth[yp * w..][..w]);
        gradient_row((rm, r, rp), gx, gy);
    });
    (gx, gy)
}

/// [`gradient`]'s row between the rows `rm` above and `rp` below (the same row at the image's
/// top and bottom), the same operations in the same order; the interior pixels in one loop
/// over shifted slices (which the compiler vectorises), the two ends with the border replicated.
#[inline]
fn gradient_row((rm, r, rp): (&[f32], &[f32], &[f32]), gx: &mut [f32], gy: &mut [f32]) {
    let w = r.len().min(rm.len()).min(rp.len()).min(gx.len()).min(gy.len());
    let pixel = |x: usize| -> (f32, f32) {
        let (xm, xp) = (x.saturating_sub(1), (x + 1).min(w - 1));
        let dx_c = r[xp] - r[xm];
        let dx_k = (rm[xp] - rm[xm]) + (rp[xp] - rp[xm]);
        let dy_c = rp[x] - rm[x];
        let dy_k = (rp[xm] - rm[xm]) + (rp[xp] - rm[xp]);
        (GRADIENT_CENTRE * dx_c + GRADIENT_CORNER * dx_k, GRADIENT_CENTRE * dy_c + GRADIENT_CORNER * dy_k)
    };
    if w == 0 {
        return;
    }
    (gx[0], gy[0]) = pixel(0);
    if w >= 3 {
        let n = w - 2;
        let (ml, mc, mr) = (&rm[..n], &rm[1..n + 1], &rm[2..n + 2]);
        let (cl, cr) = (&r[..n], &r[2..n + 2]);
        let (pl, pc, pr) = (&rp[..n], &rp[1..n + 1], &rp[2..n + 2]);
        let (ox, oy) = (&mut gx[1..n + 1], &mut gy[1..n + 1]);
        for i in 0..n {
            let dx_c = cr[i] - cl[i];
            let dx_k = (mr[i] - ml[i]) + (pr[i] - pl[i]);
            let dy_c = pc[i] - mc[i];
            let dy_k = (pl[i] - ml[i]) + (pr[i] - mr[i]);
            ox[i] = GRADIENT_CENTRE * dx_c + GRADIENT_CORNER * dx_k;
            oy[i] = GRADIENT_CENTRE * dy_c + GRADIENT_CORNER * dy_k;
        }
    }
    if w >= 2 {
        (gx[w - 1], gy[w - 1]) = pixel(w - 1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recursive_gaussian_keeps_constants_and_matches_sigma() {
        let g = RecursiveGaussian::new(2.0, 4);
        let mut flat = vec![7.0f32; 64];
        g.filter_line(&mut flat, 0, 64, 1);
        for v in &flat {
            assert!((v - 7.0).abs() < 1e-4, "{v}");
        }
        // An impulse far from the ends spreads with variance close to sigma^2.
        let n = 201;
        let mut imp = vec![0.0f32; n];
        imp[100] = 1.0;
        g.filter_line(&mut imp, 0, n, 1);
        let mass: f64 = imp.iter().map(|&v| f64::from(v)).sum();
        let var: f64 = imp.iter().enumerate().map(|(i, &v)| f64::from(v) * (i as f64 - 100.0).powi(2)).sum::<f64>() / mass;
        assert!((mass - 1.0).abs() < 1e-4, "mass {mass}");
        assert!((var - 4.0).abs() < 0.05, "variance {var}");
    }

    #[test]
    fn gradient_masks_are_rotation_invariant_at_45_degrees() {
        // A linear ramp along x and the same ramp along the diagonal give the same norm.
        let (w, h) = (9usize, 9usize);
        let ramp_x: Vec<f32> = (0..w * h).map(|k| (k % w) as f32).collect();
        let ramp_d: Vec<f32> = (0..w * h).map(|k| ((k % w) as f32 + (k / w) as f32) / 2f32.sqrt()).collect();
        let (ax, ay) = gradient(&ramp_x, w, h);
        let (bx, by) = gradient(&ramp_d, w, h);
        let k = 4 * w + 4;
        let na = (ax[k] * ax[k] + ay[k] * ay[k]).sqrt();
        let nb = (bx[k] * bx[k] + by[k] * by[k]).sqrt();
        assert!((na - 1.0).abs() < 1e-5, "{na}");
        assert!((na - nb).abs() < 1e-5, "{na} {nb}");
    }

    /// Row blocks are whole vectors of 16 lanes, the most within the budget, 16 at least.
    #[test]
    fn row_blocks_are_whole_vectors_within_their_budget() {
        for (w, n) in
            [(1usize, 64usize), (612, 64), (1072, 64), (2048, 64), (2049, 48), (2730, 48), (2731, 32), (4096, 32), (4097, 16), (6000, 16), (100_000, 16)]
        {
            assert_eq!(row_block(w), n, "width {w}");
        }
        for w in [1usize, 300, 1500, 2500, 3000, 4000, 5000, 9000] {
            let n = row_block(w);
            assert!(n % 16 == 0 && (16..=64).contains(&n) && (n == 16 || 4 * w * n <= ROW_BLOCK_BYTES), "width {w}: {n}");
        }
    }

    /// The native path is the twins bit for bit, on sizes that leave a partial strip, one
    /// strip, a column or a row alone, row blocks of every size, and with several filters.
    #[test]
    fn smooth_gradient_is_the_twins_bit_for_bit() {
        let mut state = crate::testing::xorshift(0x9e37_79b9_7f4a_7c15);
        let mut next = move || (state() >> 40) as f32 / (1u64 << 24) as f32 * 255.0;
        for (w, h, sigma, iterations) in [
            (1usize, 1usize, 2.0, 4),
            (1, 37, 2.0, 4),
            (2, 9, 2.0, 4),
            (3, 2, 1.0, 2),
            (29, 1, 1.0, 2),
            (64, 5, 2.0, 4),
            (65, 33, 2.0, 4),
            (130, 71, 3.5, 7),
            (200, 3, 0.5, 1),
            // Blocks of 48 rows (the last partial), of 32 (the last partial), and of 16 on the
            // widest rows.
            (2400, 100, 2.0, 4),
            (2731, 40, 2.0, 4),
            (8300, 20, 1.5, 3),
        ] {
            let img: Vec<f32> = (0..w * h).map(|_| next()).collect();
            let filter = RecursiveGaussian::new(sigma, iterations);
            let mut smooth = img.clone();
            filter.apply(&mut smooth, w, h);
            let (tx, ty) = gradient(&smooth, w, h);
            let (nx, ny) = smooth_gradient(&img, w, h, &filter);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&nx), bits(&tx), "gx {w}x{h}");
            assert_eq!(bits(&ny), bits(&ty), "gy {w}x{h}");
        }
    }
}
