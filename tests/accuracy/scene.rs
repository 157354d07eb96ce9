//! Scenes in undistorted coordinates built from exact shapes (convex polygons with exactly
//! straight edges, discs, circular arcs), and their rendering through a known distortion model by
//! inverse mapping with supersampling, blur and seeded noise.

use image::{DynamicImage, GrayImage, Luma};
use rayon::prelude::*;
use straighten::DistortionModel;

/// A straight segment of the undistorted scene, from one end to the other.
pub type Segment = ([f64; 2], [f64; 2]);

/// A small seeded generator (splitmix64): every scene and its noise are reproducible.
pub struct Rng(u64);

impl Rng {
    /// A generator for `seed`.
    pub fn new(seed: u64) -> Self {
        Rng(seed ^ 0x5DEE_CE66_D1CE_4E5B)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Standard normal (Box–Muller).
    pub fn gauss(&mut self) -> f64 {
        let u = 1.0 - self.unit();
        let v = self.unit();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// A filled shape of the scene with its grey level (0–255).
#[derive(Clone, Debug)]
pub enum Shape {
    /// A convex polygon, its vertices ordered to a positive signed area by [`Shape::polygon`].
    Polygon { vertices: Vec<[f64; 2]>, value: f64 },
    /// A disc.
    Disc { centre: [f64; 2], radius: f64, value: f64 },
    /// A curved stroke: the ring between two radii over an angular range (radians, `mid` ± `half`).
    Arc { centre: [f64; 2], inner: f64, outer: f64, mid: f64, half: f64, value: f64 },
}

impl Shape {
    /// A convex polygon (either orientation).
    pub fn polygon(mut vertices: Vec<[f64; 2]>, value: f64) -> Shape {
        let n = vertices.len();
        let area: f64 = (0..n).map(|i| cross(vertices[i], vertices[(i + 1) % n])).sum();
        if area < 0.0 {
            vertices.reverse();
        }
        Shape::Polygon { vertices, value }
    }

    /// An axis-aligned rectangle [x0, x1) × [y0, y1).
    pub fn rect(x0: f64, y0: f64, x1: f64, y1: f64, value: f64) -> Shape {
        Shape::polygon(vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]], value)
    }

    /// A straight band of width `width` along the segment from `a` to `b`.
    pub fn band(a: [f64; 2], b: [f64; 2], width: f64, value: f64) -> Shape {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = dx.hypot(dy).max(1e-12);
        let (nx, ny) = (-dy / len * width / 2.0, dx / len * width / 2.0);
        Shape::polygon(vec![[a[0] + nx, a[1] + ny], [b[0] + nx, b[1] + ny], [b[0] - nx, b[1] - ny], [a[0] - nx, a[1] - ny]], value)
    }

    fn value(&self) -> f64 {
        match self {
            Shape::Polygon { value, .. } | Shape::Disc { value, .. } | Shape::Arc { value, .. } => *value,
        }
    }

    fn contains(&self, p: [f64; 2]) -> bool {
        match self {
            Shape::Polygon { vertices, .. } => {
                let n = vertices.len();
                (0..n).all(|i| {
                    let (a, b) = (vertices[i], vertices[(i + 1) % n]);
                    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) >= 0.0
                })
            }
            Shape::Disc { centre, radius, .. } => (p[0] - centre[0]).hypot(p[1] - centre[1]) < *radius,
            Shape::Arc { centre, inner, outer, mid, half, .. } => {
                let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
                let r = dx.hypot(dy);
                if r < *inner || r >= *outer {
                    return false;
                }
                let (s, c) = mid.sin_cos();
                (c * dy - s * dx).atan2(c * dx + s * dy).abs() <= *half
            }
        }
    }

    /// [x0, y0, x1, y1].
    fn bbox(&self) -> [f64; 4] {
        match self {
            Shape::Polygon { vertices, .. } => {
                vertices.iter().fold([f64::MAX, f64::MAX, f64::MIN, f64::MIN], |b, v| [b[0].min(v[0]), b[1].min(v[1]), b[2].max(v[0]), b[3].max(v[1])])
            }
            Shape::Disc { centre, radius, .. } => [centre[0] - radius, centre[1] - radius, centre[0] + radius, centre[1] + radius],
            Shape::Arc { centre, outer, .. } => [centre[0] - outer, centre[1] - outer, centre[0] + outer, centre[1] + outer],
        }
    }

    /// The straight edges of a polygon.
    fn edges(&self) -> Vec<Segment> {
        match self {
            Shape::Polygon { vertices, .. } => (0..vertices.len()).map(|i| (vertices[i], vertices[(i + 1) % vertices.len()])).collect(),
            _ => Vec::new(),
        }
    }
}

fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// What lies behind every shape.
#[derive(Clone, Debug)]
pub enum Background {
    /// One grey level.
    Flat(f64),
    /// Smooth shading with no edge: `base + amplitude · sin(x/period) · cos(y/period)`.
    Shaded { base: f64, amplitude: f64, period: f64 },
    /// A checkerboard over the whole plane, its axes along `dir` = (cos, sin) of its angle,
    /// squares of side `cell` from `origin` (see [`Background::checker`]).
    Checker { cell: f64, origin: [f64; 2], dir: [f64; 2], dark: f64, light: f64 },
}

/// Region ids of [`Scene::sample`] that are not a shape's index.
const ID_PLAIN: u64 = 1 << 62;
const ID_CELL: u64 = 1 << 63;
const ID_OUTSIDE: u64 = u64::MAX;

impl Background {
    /// A checkerboard rotated by `angle` radians about `origin`.
    pub fn checker(cell: f64, origin: [f64; 2], angle: f64, dark: f64, light: f64) -> Background {
        let (s, c) = angle.sin_cos();
        Background::Checker { cell, origin, dir: [c, s], dark, light }
    }

    /// Grey level and region id (a checkerboard's square, or one id for a plain background).
    fn sample(&self, p: [f64; 2]) -> (f64, u64) {
        match *self {
            Background::Flat(v) => (v, ID_PLAIN),
            Background::Shaded { base, amplitude, period } => (base + amplitude * (p[0] / period).sin() * (p[1] / period).cos(), ID_PLAIN),
            Background::Checker { cell, origin, dir: [c, s], dark, light } => {
                let (dx, dy) = (p[0] - origin[0], p[1] - origin[1]);
                let i = ((c * dx + s * dy) / cell).floor() as i64;
                let j = ((-s * dx + c * dy) / cell).floor() as i64;
                let id = ID_CELL | ((i as u64 & 0x3FFF_FFFF) << 31) | (j as u64 & 0x7FFF_FFFF);
                (if (i + j).rem_euclid(2) == 0 { dark } else { light }, id)
            }
        }
    }
}

const BUCKETS: usize = 64;

/// An undistorted scene: a background, shapes painted in order (the last on top), and the
/// segments that are exactly straight in it (the "true lines" the score measures).
pub struct Scene {
    background: Background,
    shapes: Vec<Shape>,
    lines: Vec<Segment>,
    /// The region where shapes are looked up (covers the image's undistorted domain).
    bounds: [f64; 4],
    /// Shape indices per bucket, top first.
    buckets: Vec<Vec<u32>>,
}

impl Scene {
    /// An empty scene over `bounds` = [x0, y0, x1, y1].
    pub fn new(background: Background, bounds: [f64; 4]) -> Scene {
        Scene { background, shapes: Vec::new(), lines: Vec::new(), bounds, buckets: Vec::new() }
    }

    /// Add a shape; with `straight`, its polygon edges are true lines.
    pub fn add(&mut self, shape: Shape, straight: bool) {
        if straight {
            self.lines.extend(shape.edges());
        }
        self.shapes.push(shape);
        self.buckets.clear();
    }

    /// Declare a true line that is drawn by the background (a checkerboard's edges).
    pub fn add_line(&mut self, segment: Segment) {
        self.lines.push(segment);
    }

    /// The true lines.
    pub fn lines(&self) -> &[Segment] {
        &self.lines
    }

    /// The lookup region.
    pub fn bounds(&self) -> [f64; 4] {
        self.bounds
    }

    /// Sort the shapes into buckets (done once, before rendering).
    pub fn finish(&mut self) {
        let [x0, y0, x1, y1] = self.bounds;
        let (bw, bh) = ((x1 - x0) / BUCKETS as f64, (y1 - y0) / BUCKETS as f64);
        let mut buckets = vec![Vec::new(); BUCKETS * BUCKETS];
        for (k, s) in self.shapes.iter().enumerate().rev() {
            let b = s.bbox();
            let cell = |v: f64, o: f64, d: f64| (((v - o) / d).floor().max(0.0) as usize).min(BUCKETS - 1);
            if b[2] < x0 || b[3] < y0 || b[0] > x1 || b[1] > y1 {
                continue;
            }
            for j in cell(b[1], y0, bh)..=cell(b[3], y0, bh) {
                for i in cell(b[0], x0, bw)..=cell(b[2], x0, bw) {
                    buckets[j * BUCKETS + i].push(k as u32);
                }
            }
        }
        self.buckets = buckets;
    }

    /// Grey level at an undistorted point (shapes outside `bounds` are not seen).
    pub fn value(&self, p: [f64; 2]) -> f64 {
        self.sample(p).0
    }

    /// Grey level and region id at an undistorted point: the index of the topmost shape that
    /// holds it, or the background's region. Two points with the same id see the same edge-free
    /// region.
    pub fn sample(&self, p: [f64; 2]) -> (f64, u64) {
        let [x0, y0, x1, y1] = self.bounds;
        if !self.buckets.is_empty() && p[0] >= x0 && p[0] < x1 && p[1] >= y0 && p[1] < y1 {
            let i = (((p[0] - x0) / (x1 - x0) * BUCKETS as f64) as usize).min(BUCKETS - 1);
            let j = (((p[1] - y0) / (y1 - y0) * BUCKETS as f64) as usize).min(BUCKETS - 1);
            for &k in &self.buckets[j * BUCKETS + i] {
                let s = &self.shapes[k as usize];
                if s.contains(p) {
                    return (s.value(), u64::from(k));
                }
            }
        }
        self.background.sample(p)
    }
}

/// The distorted position of an undistorted point: the inverse of `model.undistort`, by Newton
/// on the radius over [0, `r_hi`] (`r_hi` = the distance to the farthest image corner, beyond
/// which nothing is in the image). `None` when no radius in that range maps to it.
pub fn distort(model: &DistortionModel, u: [f64; 2], r_hi: f64) -> Option<[f64; 2]> {
    let (dx, dy) = (u[0] - model.cx, u[1] - model.cy);
    let rh = dx.hypot(dy);
    if rh == 0.0 {
        return Some(u);
    }
    let r = model.inverse_radial(rh, rh.min(r_hi), 0.0, r_hi)?;
    let f = r / rh;
    Some([model.cx + dx * f, model.cy + dy * f])
}

/// The circle of a circular fisheye in the distorted image: black outside.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageCircle {
    pub centre: [f64; 2],
    pub radius: f64,
}

/// How an image is rendered.
#[derive(Clone, Copy, Debug)]
pub struct RenderParams {
    pub width: u32,
    pub height: u32,
    /// Samples per pixel along each axis.
    pub supersample: usize,
    /// Supersample only the pixels that hold an edge (see [`render`]).
    pub adaptive: bool,
    /// Standard deviation of the Gaussian blur, in pixels (0: none).
    pub blur: f64,
    /// Standard deviation of the additive Gaussian noise, in grey levels.
    pub noise: f64,
    pub seed: u64,
    pub circle: Option<ImageCircle>,
}

/// Pixel rows rendered together (they share the rows of the adaptive lattice).
const BAND: usize = 8;

/// The image `scene` makes through `truth`: each output (distorted) pixel averages
/// `supersample`² samples of the scene taken at the undistorted points `truth.undistort(x, y)`
/// (black outside the image circle); then a Gaussian blur and seeded Gaussian noise; 8-bit grey.
/// Deterministic.
///
/// `adaptive`: the scene is first sampled on a lattice of half a pixel; a pixel whose 3×3 lattice
/// points all see the same region (same shape, same checkerboard square, no circle rim) holds no
/// edge thicker than half a pixel and takes the lattice's trapezoidal mean; only the others are
/// supersampled. Edges are as exact as with full supersampling.
pub fn render(scene: &Scene, truth: &DistortionModel, p: &RenderParams) -> DynamicImage {
    let (w, h) = (p.width as usize, p.height as usize);
    let s = p.supersample.max(1);
    let sample = |px: f64, py: f64| -> (f64, u64) {
        if let Some(c) = p.circle {
            if (px - c.centre[0]).hypot(py - c.centre[1]) >= c.radius {
                return (0.0, ID_OUTSIDE);
            }
        }
        let (ux, uy) = truth.undistort(px, py);
        scene.sample([ux, uy])
    };
    let full = |x: usize, y: usize| -> f32 {
        let mut acc = 0.0;
        for sy in 0..s {
            for sx in 0..s {
                acc += sample(x as f64 - 0.5 + (sx as f64 + 0.5) / s as f64, y as f64 - 0.5 + (sy as f64 + 0.5) / s as f64).0;
            }
        }
        (acc / (s * s) as f64) as f32
    };
    let mut buf = vec![0f32; w * h];
    buf.par_chunks_mut(w * BAND).enumerate().for_each(|(band, rows)| {
        let y0 = band * BAND;
        let n = rows.len() / w;
        if !p.adaptive {
            for (k, out) in rows.iter_mut().enumerate() {
                *out = full(k % w, y0 + k / w);
            }
            return;
        }
        // Lattice points (x − ½ + a/2, y0 − ½ + b/2), a in 0..=2w, b in 0..=2n.
        let lw = 2 * w + 1;
        let lattice: Vec<(f64, u64)> = (0..(2 * n + 1) * lw).map(|k| sample((k % lw) as f64 / 2.0 - 0.5, y0 as f64 + (k / lw) as f64 / 2.0 - 0.5)).collect();
        const WEIGHT: [f64; 3] = [0.25, 0.5, 0.25];
        for (k, out) in rows.iter_mut().enumerate() {
            let (x, y) = (k % w, k / w);
            let id = lattice[2 * y * lw + 2 * x].1;
            let mut uniform = true;
            let mut acc = 0.0;
            for (b, wb) in WEIGHT.iter().enumerate() {
                for (a, wa) in WEIGHT.iter().enumerate() {
                    let (v, i) = lattice[(2 * y + b) * lw + 2 * x + a];
                    uniform &= i == id;
                    acc += wa * wb * v;
                }
            }
            *out = if uniform { acc as f32 } else { full(x, y0 + y) };
        }
    });
    if p.blur > 0.0 {
        blur(&mut buf, w, h, p.blur);
    }
    let mut rng = Rng::new(p.seed);
    let mut img = GrayImage::new(p.width, p.height);
    for (px, v) in img.pixels_mut().zip(&buf) {
        let n = f64::from(*v) + p.noise * rng.gauss();
        *px = Luma([n.round().clamp(0.0, 255.0) as u8]);
    }
    DynamicImage::ImageLuma8(img)
}

/// Separable Gaussian blur with clamped borders.
fn blur(buf: &mut [f32], w: usize, h: usize, sigma: f64) {
    let r = (3.0 * sigma).ceil() as isize;
    let mut k: Vec<f32> = (-r..=r).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32).collect();
    let sum: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= sum);
    let mut tmp = vec![0f32; w * h];
    tmp.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let src = &buf[y * w..(y + 1) * w];
        for (x, out) in row.iter_mut().enumerate() {
            *out = k.iter().enumerate().map(|(i, kv)| kv * src[(x as isize + i as isize - r).clamp(0, w as isize - 1) as usize]).sum();
        }
    });
    buf.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, out) in row.iter_mut().enumerate() {
            *out = k.iter().enumerate().map(|(i, kv)| kv * tmp[(y as isize + i as isize - r).clamp(0, h as isize - 1) as usize * w + x]).sum();
        }
    });
}
