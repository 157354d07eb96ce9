//! The benchmark's scenes: what each one shows, its size, its true model, and how its
//! undistorted content is laid out. Every figure derives from the scene's name (the seed), so a
//! scene renders the same bytes on every run.

use straighten::{DistortionModel, ModelKind};

use super::scene::{Background, ImageCircle, RenderParams, Rng, Scene, Segment, Shape};

/// What kind of scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Category {
    /// A checkerboard over the whole frame (calibration target).
    Checkerboard,
    /// Thin dark lines on a light ground.
    Grid,
    /// Windows, cornices and a wall, with trees, cars and blobs in front.
    Facade,
    /// A few long true lines and curved decoys (gentle arcs), strong distortion.
    Sparse,
    /// A circular fisheye: black outside an image circle.
    Fisheye,
    /// Pincushion distortion (p1 < 0).
    Pincushion,
    /// Centres 5 % of the width off the middle.
    Offcentre,
}

impl Category {
    /// Every category, in table order.
    pub const ALL: [Category; 7] =
        [Category::Checkerboard, Category::Grid, Category::Facade, Category::Sparse, Category::Fisheye, Category::Pincushion, Category::Offcentre];

    /// The category's name, as `--only` takes it.
    pub fn name(self) -> &'static str {
        match self {
            Category::Checkerboard => "checkerboard",
            Category::Grid => "grid",
            Category::Facade => "facade",
            Category::Sparse => "sparse",
            Category::Fisheye => "fisheye",
            Category::Pincushion => "pincushion",
            Category::Offcentre => "offcentre",
        }
    }
}

/// The undistorted content of a scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Content {
    /// A checkerboard with `cells` squares across the width, rotated by `angle` degrees.
    Checker { cells: f64, angle: f64 },
    /// Two families of dark lines, `lines` across the width, rotated by `angle` degrees.
    Grid { lines: f64, angle: f64 },
    /// A facade; `middle`: only a band through the middle of the frame (lines that constrain the
    /// centre weakly); `occluders` trees, cars and blobs in front.
    Facade { middle: bool, occluders: usize },
    /// `lines` true lines (a horizon, poles, wires) and `arcs` curved decoys.
    Sparse { lines: usize, arcs: usize },
}

/// One scene of the benchmark.
#[derive(Clone, Debug, PartialEq)]
pub struct Spec {
    pub name: &'static str,
    pub category: Category,
    pub width: u32,
    pub height: u32,
    /// The true model's family.
    pub kind: ModelKind,
    /// The true normalised p1 (eq. 12/14: relative correction at the farthest corner).
    pub p1: f64,
    /// p2 relative to the one-parameter model's: p2 = p2(k2 = 0) · (1 + bend).
    pub bend: f64,
    /// Distortion centre minus image centre, in fractions of the width.
    pub offset: [f64; 2],
    pub content: Content,
    /// Circular fisheye: the image circle's radius as a fraction of half the shorter side,
    /// centred on the distortion centre.
    pub circle: Option<f64>,
    /// The true model is defined over the image circle only (p1 at its rim), as a real
    /// fisheye's: its division model folds the black corners (its pole lies between the circle
    /// and the corners), so no model over the whole frame can match it.
    pub model_in_circle: bool,
}

/// A scene ready to render and score.
pub struct Built {
    pub spec: Spec,
    pub truth: DistortionModel,
    pub scene: Scene,
    pub render: RenderParams,
}

impl Spec {
    /// The seed every random figure of the scene comes from (FNV-1a of the name).
    pub fn seed(&self) -> u64 {
        self.name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
    }

    /// The true model.
    pub fn truth(&self) -> DistortionModel {
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        let (cx, cy) = ((w - 1.0) / 2.0 + self.offset[0] * w, (h - 1.0) / 2.0 + self.offset[1] * w);
        let domain = match self.circle {
            Some(f) if self.model_in_circle => Some(straighten::ImageCircle { x: cx, y: cy, r: f * w.min(h) / 2.0 }),
            _ => None,
        };
        let r1 = straighten::model::domain_radius(cx, cy, self.width, self.height, domain);
        let (_, p2_one) = DistortionModel::one_parameter(self.kind, self.p1, cx, cy, r1).within(domain).normalized(self.width, self.height);
        DistortionModel::from_normalized_within(self.kind, self.p1, p2_one * (1.0 + self.bend), cx, cy, self.width, self.height, domain)
    }

    /// Build the undistorted scene and the rendering parameters.
    pub fn build(&self) -> Built {
        let truth = self.truth();
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        let bounds = undistorted_bounds(&truth, self.width, self.height);
        let mut rng = Rng::new(self.seed());
        let layout = Layout { truth, w, h, bounds };
        let mut shapes = Rng::new(self.seed() ^ 1);
        let mut scene = match self.content {
            Content::Checker { cells, angle } => checker(&layout, &mut shapes, cells, angle),
            Content::Grid { lines, angle } => grid(&layout, &mut shapes, lines, angle),
            Content::Facade { middle, occluders } => facade(&layout, &mut shapes, middle, occluders),
            Content::Sparse { lines, arcs } => sparse(&layout, &mut shapes, lines, arcs),
        };
        scene.finish();
        let circle = self.circle.map(|f| ImageCircle { centre: [truth.cx, truth.cy], radius: f * w.min(h) / 2.0 });
        let render = RenderParams {
            width: self.width,
            height: self.height,
            supersample: 4,
            adaptive: true,
            blur: rng.range(0.5, 0.8),
            noise: rng.range(1.0, 3.0),
            seed: rng.next_u64(),
            circle,
        };
        Built { spec: self.clone(), truth, scene, render }
    }
}

/// The bounding box of the undistorted image domain (the border mapped by `truth`), with a margin.
pub fn undistorted_bounds(truth: &DistortionModel, width: u32, height: u32) -> [f64; 4] {
    let (w, h) = (f64::from(width - 1), f64::from(height - 1));
    let mut b = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
    let n = 256;
    // A model defined over an image circle only: the border of its domain is the circle's.
    let into_domain = |p: (f64, f64)| match truth.circle {
        Some(c) => {
            let (dx, dy) = (p.0 - c.x, p.1 - c.y);
            let f = (c.r / dx.hypot(dy)).min(1.0);
            (c.x + dx * f, c.y + dy * f)
        }
        None => p,
    };
    for i in 0..=n {
        let t = i as f64 / n as f64;
        for p in [(t * w, 0.0), (t * w, h), (0.0, t * h), (w, t * h)] {
            let p = into_domain(p);
            let (x, y) = truth.undistort(p.0, p.1);
            b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
        }
    }
    let m = 0.02 * (b[2] - b[0]).max(b[3] - b[1]) + 8.0;
    [b[0] - m, b[1] - m, b[2] + m, b[3] + m]
}

/// The part of a segment inside a box (Liang–Barsky).
pub fn clip(s: Segment, b: [f64; 4]) -> Option<Segment> {
    let (a, e) = s;
    let d = [e[0] - a[0], e[1] - a[1]];
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [(-d[0], a[0] - b[0]), (d[0], b[2] - a[0]), (-d[1], a[1] - b[1]), (d[1], b[3] - a[1])] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    (t0 < t1).then(|| ([a[0] + t0 * d[0], a[1] + t0 * d[1]], [a[0] + t1 * d[0], a[1] + t1 * d[1]]))
}

struct Layout {
    truth: DistortionModel,
    w: f64,
    h: f64,
    bounds: [f64; 4],
}

impl Layout {
    /// The undistorted position of a point given in fractions of the (distorted) frame.
    fn at(&self, fx: f64, fy: f64) -> [f64; 2] {
        let (x, y) = self.truth.undistort(fx * (self.w - 1.0), fy * (self.h - 1.0));
        [x, y]
    }

    fn diag(&self) -> f64 {
        (self.bounds[2] - self.bounds[0]).hypot(self.bounds[3] - self.bounds[1])
    }

    /// Lines through `origin` along direction `angle` (degrees) and across it, `spacing` apart,
    /// covering the bounds, clipped to them.
    fn families(&self, origin: [f64; 2], spacing: f64, angle: f64) -> Vec<(Segment, f64)> {
        let (s, c) = angle.to_radians().sin_cos();
        let l = self.diag();
        let n = (l / spacing).ceil() as i64 + 1;
        let mut v = Vec::new();
        for (e1, e2) in [([c, s], [-s, c]), ([-s, c], [c, s])] {
            for k in -n..=n {
                let off = k as f64 * spacing;
                let p = [origin[0] + off * e1[0], origin[1] + off * e1[1]];
                let seg = ([p[0] - l * e2[0], p[1] - l * e2[1]], [p[0] + l * e2[0], p[1] + l * e2[1]]);
                if let Some(s) = clip(seg, self.bounds) {
                    v.push((s, off));
                }
            }
        }
        v
    }
}

fn checker(l: &Layout, rng: &mut Rng, cells: f64, angle: f64) -> Scene {
    let cell = l.w / cells;
    let origin = {
        let c = l.at(0.5, 0.5);
        [c[0] + rng.range(0.0, cell), c[1] + rng.range(0.0, cell)]
    };
    let dark = rng.range(25.0, 60.0);
    let light = rng.range(180.0, 230.0);
    let mut scene = Scene::new(Background::checker(cell, origin, angle.to_radians(), dark, light), l.bounds);
    for (s, _) in l.families(origin, cell, angle) {
        scene.add_line(s);
    }
    scene
}

fn grid(l: &Layout, rng: &mut Rng, lines: f64, angle: f64) -> Scene {
    let spacing = l.w / lines;
    let width = (l.w / 250.0).max(2.5);
    let origin = {
        let c = l.at(0.5, 0.5);
        [c[0] + rng.range(0.0, spacing), c[1] + rng.range(0.0, spacing)]
    };
    let mut scene = Scene::new(Background::Shaded { base: 200.0, amplitude: 8.0, period: l.w / 3.0 }, l.bounds);
    let ink = rng.range(40.0, 80.0);
    for (s, _) in l.families(origin, spacing, angle) {
        scene.add(Shape::band(s.0, s.1, width, ink), true);
    }
    scene
}

fn facade(l: &Layout, rng: &mut Rng, middle: bool, occluders: usize) -> Scene {
    let b = l.bounds;
    let mut scene = Scene::new(Background::Shaded { base: 215.0, amplitude: 10.0, period: l.w / 3.0 }, b);
    let (top, bottom) = if middle { (l.at(0.5, 0.36)[1], l.at(0.5, 0.64)[1]) } else { (l.at(0.5, rng.range(0.05, 0.15))[1], b[3]) };
    scene.add(Shape::rect(b[0], top, b[2], bottom, rng.range(150.0, 180.0)), true);
    let sx = l.w / rng.range(7.0, 10.0);
    let sy = if middle { (bottom - top) / 2.0 } else { l.h / rng.range(5.0, 7.0) };
    let x_start = l.at(0.5, 0.5)[0] - sx * ((l.at(0.5, 0.5)[0] - b[0]) / sx).ceil();
    let glass = rng.range(40.0, 75.0);
    let mut y = top + 0.08 * sy;
    while y + 0.8 * sy < bottom + 1e-9 {
        scene.add(Shape::rect(b[0], y, b[2], y + 0.06 * sy, 125.0), true);
        let mut x = x_start;
        while x < b[2] {
            let (x0, y0) = (x + 0.22 * sx, y + 0.2 * sy);
            scene.add(Shape::rect(x0, y0, x0 + 0.5 * sx, y0 + 0.5 * sy, glass), true);
            scene.add(Shape::rect(x0 - 0.04 * sx, y0 + 0.5 * sy, x0 + 0.54 * sx, y0 + 0.56 * sy, 110.0), true);
            x += sx;
        }
        y += sy;
    }
    // Occluders in front: trees (clusters of discs on a trunk), cars (a body and wheels), blobs.
    for k in 0..occluders {
        let base = l.at(rng.range(0.05, 0.95), rng.range(0.45, 0.98));
        let size = l.w * rng.range(0.05, 0.12);
        let tone = rng.range(60.0, 120.0);
        match k % 3 {
            0 => {
                scene.add(Shape::band([base[0], base[1]], [base[0], base[1] - 1.5 * size], 0.15 * size, 70.0), false);
                for _ in 0..7 {
                    let c = [base[0] + rng.range(-0.8, 0.8) * size, base[1] - 1.5 * size + rng.range(-0.7, 0.7) * size];
                    scene.add(Shape::Disc { centre: c, radius: rng.range(0.3, 0.6) * size, value: tone }, false);
                }
            }
            1 => {
                scene.add(Shape::Disc { centre: [base[0], base[1] - 0.5 * size], radius: 0.6 * size, value: tone + 20.0 }, false);
                scene.add(Shape::rect(base[0] - size, base[1] - 0.55 * size, base[0] + size, base[1], tone), false);
                for dx in [-0.6, 0.6] {
                    scene.add(Shape::Disc { centre: [base[0] + dx * size, base[1]], radius: 0.25 * size, value: 20.0 }, false);
                }
            }
            _ => scene.add(Shape::Disc { centre: base, radius: 0.7 * size, value: tone }, false),
        }
    }
    // Small round clutter anywhere.
    for _ in 0..20 {
        let c = l.at(rng.range(0.0, 1.0), rng.range(0.0, 1.0));
        scene.add(Shape::Disc { centre: c, radius: l.w * rng.range(0.005, 0.02), value: rng.range(90.0, 230.0) }, false);
    }
    scene
}

fn sparse(l: &Layout, rng: &mut Rng, lines: usize, arcs: usize) -> Scene {
    let b = l.bounds;
    let mut scene = Scene::new(Background::Shaded { base: 150.0, amplitude: 25.0, period: l.w / 4.0 }, b);
    let d = l.diag();
    for k in 0..lines {
        match k % 3 {
            // A horizon in the lower or upper part of the frame, slightly tilted.
            0 => {
                let y = l.at(0.5, if rng.unit() < 0.5 { rng.range(0.1, 0.25) } else { rng.range(0.75, 0.9) })[1];
                let tilt = rng.range(-0.03, 0.03);
                let cx = l.at(0.5, 0.5)[0];
                let (ya, yb) = (y - tilt * (cx - b[0]), y + tilt * (b[2] - cx));
                let far = if y > l.at(0.5, 0.5)[1] { b[3] + d } else { b[1] - d };
                scene.add(Shape::polygon(vec![[b[0], ya], [b[2], yb], [b[2], far], [b[0], far]], rng.range(70.0, 110.0)), true);
            }
            // A pole near the left or right side.
            1 => {
                let fx = if rng.unit() < 0.5 { rng.range(0.06, 0.25) } else { rng.range(0.75, 0.94) };
                let (p, q) = (l.at(fx, 0.0), l.at(fx + rng.range(-0.01, 0.01), 1.0));
                if let Some((p, q)) = clip(([p[0], b[1]], [q[0], b[3]]), b) {
                    scene.add(Shape::band(p, q, (l.w / 120.0).max(3.0), 45.0), true);
                }
            }
            // A wire across the frame.
            _ => {
                let (p, q) = (l.at(0.0, rng.range(0.05, 0.3)), l.at(1.0, rng.range(0.05, 0.3)));
                let dir = [q[0] - p[0], q[1] - p[1]];
                let n = dir[0].hypot(dir[1]);
                let ext = ([p[0] - dir[0] / n * d, p[1] - dir[1] / n * d], [q[0] + dir[0] / n * d, q[1] + dir[1] / n * d]);
                if let Some((p, q)) = clip(ext, b) {
                    scene.add(Shape::band(p, q, (l.w / 300.0).max(2.5), 40.0), true);
                }
            }
        }
    }
    // Curved decoys: strokes along circles of radius 1.2–3 widths, about half a width long, bent
    // like a distorted line, placed towards the periphery where real lines bend the most.
    for _ in 0..arcs {
        let (fx, fy) = (rng.range(0.08, 0.92), rng.range(0.08, 0.92));
        let m = l.at(fx, fy);
        let radius = l.w * rng.range(1.2, 3.0);
        let dir = rng.range(0.0, std::f64::consts::TAU);
        let centre = [m[0] + radius * dir.cos(), m[1] + radius * dir.sin()];
        let width = (l.w / 200.0).max(3.0);
        let half = l.w * rng.range(0.2, 0.3) / radius;
        let value = if rng.unit() < 0.5 { 40.0 } else { 235.0 };
        let mid = dir + std::f64::consts::PI;
        scene.add(Shape::Arc { centre, inner: radius - width / 2.0, outer: radius + width / 2.0, mid, half, value }, false);
    }
    scene
}

/// Fraction of the width for a centre offset.
const fn off(x: f64, y: f64) -> [f64; 2] {
    [x, y]
}

#[allow(clippy::too_many_arguments)]
const fn spec(name: &'static str, category: Category, size: (u32, u32), kind: ModelKind, p1: f64, bend: f64, offset: [f64; 2], content: Content) -> Spec {
    Spec { name, category, width: size.0, height: size.1, kind, p1, bend, offset, content, circle: None, model_in_circle: false }
}

const fn fisheye(s: Spec, circle: f64) -> Spec {
    Spec { circle: Some(circle), ..s }
}

/// A fisheye whose true model is defined over its image circle only (p1 at the rim).
const fn fisheye_in_circle(s: Spec, circle: f64) -> Spec {
    Spec { circle: Some(circle), model_in_circle: true, ..s }
}

/// The scene of that name (a test's typo panics with the name).
pub fn named(name: &str) -> Spec {
    all().into_iter().find(|s| s.name == name).unwrap_or_else(|| panic!("no scene {name}"))
}

/// Scenes that today's estimator gets right, asserted by the CI subsets (on the device and on
/// the CPU). The two before the last were grotesque before the steps of issue 9 (the tolerance
/// rule of Alg. 5 and the pincushion search, docs/accuracy.md); the last, a circular fisheye
/// whose true model folds the black corners, needs the model to be defined over the image circle.
pub const EASY: [&str; 9] = [
    "checker-div-mild-640",
    "checker-poly-mild-640",
    "grid-div-mild-640",
    "grid-poly-mild-640",
    "facade-poly-mild-640",
    "pincushion-div-640",
    "checker-div-strong-640",
    "pincushion-poly-640",
    "fisheye-circle-div-1440",
];

/// Small scenes whose estimate is grotesque (docs/accuracy.md has the figures): the gate must
/// refuse them.
pub const KNOWN_HARD: [&str; 1] = ["sparse-div-strong-640"];

/// Every scene of the benchmark.
pub fn all() -> Vec<Spec> {
    use Category::*;
    use ModelKind::{Division as D, Polynomial as P};
    const fn cb(cells: f64, angle: f64) -> Content {
        Content::Checker { cells, angle }
    }
    const fn gr(lines: f64, angle: f64) -> Content {
        Content::Grid { lines, angle }
    }
    const fn fa(middle: bool, occluders: usize) -> Content {
        Content::Facade { middle, occluders }
    }
    const fn sp(lines: usize, arcs: usize) -> Content {
        Content::Sparse { lines, arcs }
    }
    const S: (u32, u32) = (640, 480);
    vec![
        spec("checker-div-mild-640", Checkerboard, S, D, 0.3, -0.1, off(0.02, -0.015), cb(16.0, 0.0)),
        spec("checker-div-strong-640", Checkerboard, S, D, 2.0, 0.0, off(0.03, 0.02), cb(16.0, 0.0)),
        spec("checker-poly-mild-640", Checkerboard, S, P, 0.25, -0.1, off(-0.02, 0.01), cb(14.0, 0.0)),
        spec("checker-poly-strong-640", Checkerboard, S, P, 1.0, -0.2, off(0.01, 0.03), cb(14.0, 0.0)),
        spec("checker-div-rot-1024", Checkerboard, (1024, 768), D, 1.0, 0.1, off(0.04, -0.02), cb(12.0, 8.0)),
        spec("checker-poly-rot-1280", Checkerboard, (1280, 960), P, 0.5, 0.0, off(-0.03, -0.03), cb(14.0, -12.0)),
        spec("checker-div-fine-1600", Checkerboard, (1600, 1200), D, 1.45, 0.05, off(0.005, -0.004), cb(32.0, 0.0)),
        spec("checker-div-strong-2000", Checkerboard, (2000, 1500), D, 2.5, 0.05, off(0.02, 0.01), cb(20.0, 3.0)),
        spec("checker-div-large-4000", Checkerboard, (4000, 3000), D, 1.2, 0.0, off(-0.04, 0.02), cb(24.0, 5.0)),
        spec("grid-div-mild-640", Grid, S, D, 0.4, 0.0, off(0.01, 0.01), gr(10.0, 0.0)),
        spec("grid-poly-mild-640", Grid, S, P, 0.3, -0.1, off(-0.015, 0.02), gr(10.0, 20.0)),
        spec("grid-div-strong-800", Grid, (800, 600), D, 2.2, 0.0, off(0.02, -0.02), gr(9.0, 0.0)),
        spec("grid-poly-strong-1024", Grid, (1024, 768), P, 1.2, -0.15, off(-0.02, 0.0), gr(9.0, 7.0)),
        spec("grid-div-wide-1280", Grid, (1280, 720), D, 0.8, 0.0, off(0.03, 0.01), gr(5.0, 0.0)),
        spec("grid-div-1600", Grid, (1600, 1200), D, 1.0, 0.1, off(0.05, 0.0), gr(12.0, -5.0)),
        spec("grid-poly-2000", Grid, (2000, 1500), P, 0.6, 0.0, off(-0.03, 0.04), gr(12.0, 0.0)),
        spec("facade-div-mild-640", Facade, S, D, 0.3, 0.0, off(0.01, -0.01), fa(false, 4)),
        spec("facade-poly-mild-640", Facade, S, P, 0.25, 0.0, off(-0.02, 0.01), fa(false, 4)),
        spec("facade-div-strong-640", Facade, S, D, 2.0, 0.0, off(0.02, 0.02), fa(false, 5)),
        spec("facade-poly-strong-800", Facade, (800, 600), P, 1.0, -0.1, off(0.0, 0.02), fa(false, 5)),
        spec("facade-div-1600", Facade, (1600, 1200), D, 0.8, 0.0, off(0.04, 0.03), fa(false, 8)),
        spec("facade-poly-1600", Facade, (1600, 1200), P, 0.5, 0.0, off(-0.045, 0.02), fa(false, 8)),
        spec("facade-middle-div-1280", Facade, (1280, 960), D, 0.6, 0.0, off(0.03, -0.03), fa(true, 4)),
        spec("facade-middle-poly-1600", Facade, (1600, 1200), P, 0.4, 0.0, off(-0.04, -0.02), fa(true, 4)),
        spec("facade-div-2000", Facade, (2000, 1500), D, 1.5, 0.05, off(0.035, 0.035), fa(false, 10)),
        spec("facade-div-large-4000", Facade, (4000, 3000), D, 0.9, 0.0, off(0.02, -0.03), fa(false, 12)),
        spec("sparse-div-mild-640", Sparse, S, D, 0.8, 0.0, off(0.01, 0.0), sp(5, 3)),
        spec("sparse-div-strong-640", Sparse, S, D, 2.0, 0.0, off(-0.02, 0.01), sp(3, 4)),
        spec("sparse-poly-800", Sparse, (800, 600), P, 1.0, -0.1, off(0.02, 0.02), sp(3, 3)),
        spec("sparse-div-1024", Sparse, (1024, 768), D, 2.5, 0.0, off(0.0, -0.02), sp(4, 5)),
        spec("sparse-poly-strong-1280", Sparse, (1280, 960), P, 1.5, -0.2, off(-0.03, 0.0), sp(3, 5)),
        spec("sparse-div-offc-1600", Sparse, (1600, 1200), D, 1.8, 0.0, off(0.048, -0.01), sp(4, 4)),
        spec("sparse-div-2000", Sparse, (2000, 1500), D, 2.0, 0.05, off(0.02, 0.02), sp(4, 6)),
        fisheye(spec("fisheye-div-720", Fisheye, (720, 688), D, 3.0, 0.0, off(0.01, 0.0), cb(10.0, 0.0)), 0.98),
        fisheye(spec("fisheye-div-strong-1024", Fisheye, (1024, 976), D, 5.0, 0.0, off(-0.01, 0.01), cb(10.0, 2.0)), 0.97),
        fisheye(spec("fisheye-div-1440", Fisheye, (1440, 1376), D, 4.0, 0.0, off(0.03, -0.02), cb(9.0, 4.0)), 0.96),
        fisheye(spec("fisheye-div-grid-960", Fisheye, (960, 720), D, 2.5, 0.0, off(0.0, 0.01), gr(10.0, 0.0)), 1.2),
        fisheye(spec("fisheye-poly-800", Fisheye, (800, 800), P, 1.2, 0.0, off(0.02, 0.0), fa(false, 3)), 0.95),
        fisheye(spec("fisheye-div-facade-1280", Fisheye, (1280, 1024), D, 3.5, 0.0, off(-0.02, 0.02), fa(false, 4)), 0.95),
        fisheye_in_circle(spec("fisheye-circle-div-1440", Fisheye, (1440, 1376), D, 2.0, 0.0, off(0.005, 0.01), cb(9.0, 0.0)), 0.78),
        fisheye_in_circle(spec("fisheye-circle-div-grid-1024", Fisheye, (1024, 768), D, 1.5, 0.05, off(-0.01, 0.0), gr(9.0, 5.0)), 0.9),
        spec("pincushion-div-640", Pincushion, S, D, -0.15, 0.0, off(0.01, 0.01), cb(14.0, 0.0)),
        spec("pincushion-poly-640", Pincushion, S, P, -0.15, 0.0, off(-0.01, 0.02), gr(10.0, 0.0)),
        spec("pincushion-div-strong-800", Pincushion, (800, 600), D, -0.3, 0.0, off(0.02, 0.0), gr(10.0, 10.0)),
        spec("pincushion-poly-facade-1024", Pincushion, (1024, 768), P, -0.1, 0.0, off(0.0, -0.02), fa(false, 5)),
        spec("pincushion-poly-strong-1280", Pincushion, (1280, 960), P, -0.25, 0.0, off(-0.02, 0.01), cb(16.0, 0.0)),
        spec("pincushion-div-facade-1600", Pincushion, (1600, 1200), D, -0.07, 0.0, off(0.03, -0.02), fa(false, 6)),
        spec("offcentre-div-640", Offcentre, S, D, 1.0, 0.0, off(0.05, 0.0), cb(14.0, 0.0)),
        spec("offcentre-poly-640", Offcentre, S, P, 0.6, 0.0, off(0.0, 0.05), gr(10.0, 0.0)),
        spec("offcentre-div-facade-1024", Offcentre, (1024, 768), D, 1.2, 0.0, off(-0.035, 0.035), fa(false, 5)),
        spec("offcentre-poly-grid-1600", Offcentre, (1600, 1200), P, 0.8, 0.0, off(0.04, -0.03), gr(11.0, 4.0)),
    ]
}

/// The scenes that `pattern` selects: a comma-separated list of scene names, categories or
/// parts of names.
pub fn select(specs: Vec<Spec>, pattern: &str) -> Vec<Spec> {
    let items: Vec<&str> = pattern.split(',').map(str::trim).filter(|s| !s.is_empty()).collect();
    specs.into_iter().filter(|s| items.iter().any(|&i| s.name == i || s.category.name() == i || s.name.contains(i))).collect()
}
