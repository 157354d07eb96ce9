//! The image area of a photo whose surround is constant (not in the paper): the black outside the
//! image circle of a circular fisheye, letterbox or pillarbox bands, a plain frame. The rim of such
//! an area is a strong edge that is not a straight line of the scene (a circle, or a straight
//! frame that the lens did not bend), and line detection takes it for one; stage 1 drops the
//! edge points on it.
//!
//! The surround is found by a flood fill from the image border over pixels within a few grey
//! levels of the border's median. It counts only when its inner boundary is a circle (algebraic
//! least-squares fit, RMS residual of at most [`MAX_FIT_RMS_PX`]) or an axis-aligned rectangle;
//! anything else (a uniform sky or wall touching the border) is left alone, so that scenes
//! without a surround are unaffected.

use serde::{Deserialize, Serialize};

use crate::edges::{EdgePoint, GreyImage};
use crate::model::ImageCircle;
use crate::solver::solve;

/// Grey levels (0–255) within which a pixel belongs to the surround.
pub const SURROUND_TOLERANCE: f32 = 6.0;
/// Largest RMS distance of the boundary to the fitted circle or rectangle, in pixels.
pub const MAX_FIT_RMS_PX: f64 = 1.5;
/// Boundary points within this distance of the fitted circle are its inliers, in pixels.
pub const RIM_INLIER_PX: f64 = 3.0;
/// Smallest share of the boundary that must lie on the fitted circle.
pub const MIN_RIM_SHARE: f64 = 0.6;
/// Smallest share of the image the surround must cover.
pub const MIN_SURROUND_SHARE: f64 = 0.01;
/// Share of a border row or column within the surround's tolerance for it to be a thin frame's.
pub const FRAME_LINE_SHARE: f64 = 0.9;
/// Most rows or columns of a thin frame, per side.
pub const MAX_FRAME_DEPTH: usize = 4;
/// Largest share of the line inside a thin frame within the surround's tolerance: the picture
/// begins there.
pub const FRAME_END_SHARE: f64 = 0.5;

/// Where the picture is inside the frame.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum ImageArea {
    /// The whole frame (no constant surround found).
    #[default]
    Whole,
    /// A disc: a circular fisheye's image circle.
    Circle {
        /// Centre, x.
        cx: f64,
        /// Centre, y.
        cy: f64,
        /// Radius of the boundary, pixels.
        radius: f64,
    },
    /// An axis-aligned rectangle inside a constant band or frame (pixel-centre bounds, inclusive).
    Rectangle {
        /// Left column.
        x0: f64,
        /// Top row.
        y0: f64,
        /// Right column.
        x1: f64,
        /// Bottom row.
        y1: f64,
        /// Which sides (left, top, right, bottom) are a rim: the inner edge of a band or frame,
        /// no line of the scene. A side without one is the image's own edge (a frame on some
        /// sides only, as a rectified stereo camera's), where the edge points are kept.
        rim: [bool; 4],
    },
}

impl ImageArea {
    /// The image circle, when the area is one: the domain of the model estimated on it.
    pub fn circle(&self) -> Option<ImageCircle> {
        match *self {
            ImageArea::Circle { cx, cy, radius } => Some(ImageCircle { x: cx, y: cy, r: radius }),
            _ => None,
        }
    }

    /// Whether `(x, y)` is outside the area or within `margin` pixels of its rim.
    pub fn near_rim(&self, x: f64, y: f64, margin: f64) -> bool {
        match *self {
            ImageArea::Whole => false,
            ImageArea::Circle { cx, cy, radius } => (x - cx).hypot(y - cy) >= radius - margin,
            ImageArea::Rectangle { x0, y0, x1, y1, rim: [left, top, right, bottom] } => {
                let outside = x < x0 || x > x1 || y < y0 || y > y1;
                outside || (left && x <= x0 + margin) || (right && x >= x1 - margin) || (top && y <= y0 + margin) || (bottom && y >= y1 - margin)
            }
        }
    }
}

/// A frame or band found around the picture (a rectangular [`ImageArea`]), as the JSON states it
/// (`frame`): the picture's bounds (pixel centres, inclusive), the sides whose rim was dropped,
/// and how many edge points were dropped on it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameReport {
    /// Left column of the picture.
    pub x0: f64,
    /// Top row.
    pub y0: f64,
    /// Right column.
    pub x1: f64,
    /// Bottom row.
    pub y1: f64,
    /// The sides with a frame or band: `left`, `top`, `right`, `bottom` (the others are the
    /// image's own edges).
    pub sides: Vec<String>,
    /// Edge points dropped on the frame's rim.
    pub dropped_points: usize,
}

impl FrameReport {
    /// The report of `area` with `dropped` points dropped on its rim; `None` unless the area is a
    /// rectangle.
    pub fn new(area: &ImageArea, dropped: usize) -> Option<Self> {
        let ImageArea::Rectangle { x0, y0, x1, y1, rim } = *area else { return None };
        let sides = ["left", "top", "right", "bottom"].iter().zip(rim).filter(|(_, r)| *r).map(|(s, _)| s.to_string()).collect();
        Some(FrameReport { x0, y0, x1, y1, sides, dropped_points: dropped })
    }
}

/// Find the image area of `grey` (see the module documentation).
pub fn find_image_area(grey: &GreyImage) -> ImageArea {
    let (w, h) = (grey.width as usize, grey.height as usize);
    if w < 8 || h < 8 || grey.data.len() != w * h {
        return ImageArea::Whole;
    }
    let perimeter: Vec<usize> = (0..w).flat_map(|x| [x, (h - 1) * w + x]).chain((1..h - 1).flat_map(|y| [y * w, y * w + w - 1])).collect();
    let mut values: Vec<f32> = perimeter.iter().map(|&i| grey.data[i]).collect();
    values.sort_by(f32::total_cmp);
    let median = values[values.len() / 2];
    let close = |i: usize| (grey.data[i] - median).abs() <= SURROUND_TOLERANCE;
    if perimeter.iter().filter(|&&i| close(i)).count() * 2 < perimeter.len() {
        return ImageArea::Whole;
    }

    // Flood fill of the surround from the border.
    let seeds: Vec<usize> = perimeter.iter().copied().filter(|&i| close(i)).collect();
    let (mask, area) = flood_from(w, h, &seeds, &close);
    if (area as f64) < MIN_SURROUND_SHARE * (w * h) as f64 || area == w * h {
        return thin_frame(grey, median);
    }

    // The picture: the largest 4-connected part of what is not surround. Noise in the surround
    // (a sensor's, or JPEG's) leaves specks outside the tolerance, which are not the picture and
    // whose edges are not its rim.
    let picture = largest_component(&mask, w, h);

    // The inner boundary: surround pixels next to the picture, off the frame's own border.
    let mut boundary: Vec<(f64, f64)> = Vec::new();
    let (mut bx0, mut by0, mut bx1, mut by1) = (usize::MAX, usize::MAX, 0usize, 0usize);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if picture[i] {
                bx0 = bx0.min(x);
                by0 = by0.min(y);
                bx1 = bx1.max(x);
                by1 = by1.max(y);
                continue;
            }
            if x == 0 || y == 0 || x + 1 == w || y + 1 == h {
                continue;
            }
            if picture[i - 1] || picture[i + 1] || picture[i - w] || picture[i + w] {
                boundary.push((x as f64, y as f64));
            }
        }
    }
    if boundary.len() < 32 || bx0 > bx1 {
        return thin_frame(grey, median);
    }
    if let Some(c) = fit_circle(&boundary, w, h) {
        return c;
    }
    match fit_rectangle(&boundary, (bx0, by0, bx1, by1)) {
        ImageArea::Whole => thin_frame(grey, median),
        ImageArea::Rectangle { x0, y0, x1, y1, .. } => {
            // A side where the picture reaches the image's edge (a letterbox's left and right)
            // is that edge, not a rim, unless its outermost line is mostly surround (a frame
            // whose noisy pixels joined the picture).
            let surround_share = |line: &mut dyn Iterator<Item = usize>, n: usize| line.filter(|&i| mask[i]).count() as f64 / n as f64;
            let rim_at = |inset: f64, line: &mut dyn Iterator<Item = usize>, n: usize| inset > 0.0 || surround_share(line, n) > FRAME_END_SHARE;
            let rim = [
                rim_at(x0, &mut (0..h).map(|y| y * w), h),
                rim_at(y0, &mut (0..w), w),
                rim_at((w - 1) as f64 - x1, &mut (0..h).map(|y| y * w + w - 1), h),
                rim_at((h - 1) as f64 - y1, &mut (0..w).map(|x| (h - 1) * w + x), w),
            ];
            ImageArea::Rectangle { x0, y0, x1, y1, rim }
        }
        area => area,
    }
}

/// A thin frame around the picture, when the surround's flood fill found no area: on each side
/// the outermost rows or columns (at least one, at most [`MAX_FRAME_DEPTH`]) whose pixels are
/// nearly all ([`FRAME_LINE_SHARE`]) within [`SURROUND_TOLERANCE`] of the border's median, the
/// line inside them mostly not ([`FRAME_END_SHARE`]): the frame ends where the picture begins.
/// OpenCV's calibration views (`opencv_left/`) have one black pixel on every side, JPEG noise of
/// up to 22 grey levels in it, and darker rows inside it at the top that let the fill leak into
/// the scene: the fill finds no clean boundary there, but the frame's inner edge is a straight
/// line the lens did not bend, at the border where the distortion is largest; kept, it pulls the
/// model towards none (`left01.jpg`: p1 0.008 for a true 0.09). A rectified stereo camera's
/// views have the frame on three sides only (`bumblebee2_left/`: two black rows at the top and
/// two columns at the left and right; kept, they pulled `left02.jpg` to a strength of 0.011
/// for a true 0.12); the sides without one are the image's own edges. A scene whose border is
/// uniform deeper than that (a sky, a backdrop), or whose dark border fades into the picture
/// (the black corners of a circular fisheye whose circle was not found), is no thin frame.
fn thin_frame(grey: &GreyImage, median: f32) -> ImageArea {
    let (w, h) = (grey.width as usize, grey.height as usize);
    let at = |x: usize, y: usize| grey.data[y * w + x];
    // The share of a line's pixels within the tolerance of the median.
    let share = |values: &mut dyn Iterator<Item = f32>, n: usize| values.filter(|v| (v - median).abs() <= SURROUND_TOLERANCE).count() as f64 / n as f64;
    let max_depth = MAX_FRAME_DEPTH.min(w / 4).min(h / 4);
    // How many lines from the side inwards are frame: `None` when none is, more than the most
    // are, or the line after them is still mostly the frame's colour.
    let depth = |line: &dyn Fn(usize) -> f64| -> Option<usize> {
        // The first line that is not frame, and its share (each line's share taken once).
        let (d, after) = (0..=max_depth).map(|k| (k, line(k))).find(|&(_, share)| share < FRAME_LINE_SHARE)?;
        (d >= 1 && after <= FRAME_END_SHARE).then_some(d)
    };
    let top = depth(&|k| share(&mut (0..w).map(|x| at(x, k)), w));
    let bottom = depth(&|k| share(&mut (0..w).map(|x| at(x, h - 1 - k)), w));
    let left = depth(&|k| share(&mut (0..h).map(|y| at(k, y)), h));
    let right = depth(&|k| share(&mut (0..h).map(|y| at(w - 1 - k, y)), h));
    if [left, top, right, bottom].iter().all(Option::is_none) {
        return ImageArea::Whole;
    }
    let inset = |d: Option<usize>| d.unwrap_or(0) as f64;
    ImageArea::Rectangle {
        x0: inset(left),
        y0: inset(top),
        x1: (w - 1) as f64 - inset(right),
        y1: (h - 1) as f64 - inset(bottom),
        rim: [left.is_some(), top.is_some(), right.is_some(), bottom.is_some()],
    }
}

/// The largest 4-connected set of pixels outside `surround` (the first found among equals), as
/// a mask.
fn largest_component(surround: &[bool], w: usize, h: usize) -> Vec<bool> {
    let mut label = vec![0u32; w * h];
    let (mut best, mut best_size, mut next) = (0u32, 0usize, 0u32);
    let mut stack = Vec::new();
    for start in 0..w * h {
        if surround[start] || label[start] != 0 {
            continue;
        }
        next += 1;
        let id = next;
        let size = scan_fill(w, h, start, &mut label, |l, j| !surround[j] && l[j] == 0, |l, j| l[j] = id, &mut stack);
        if size > best_size {
            (best, best_size) = (next, size);
        }
    }
    label.iter().map(|&l| l != 0 && l == best).collect()
}

/// The pixels 4-connected to any of `seeds` through pixels that are `inside` (the seeds that are
/// inside included), as a mask, and their number.
fn flood_from(w: usize, h: usize, seeds: &[usize], inside: &dyn Fn(usize) -> bool) -> (Vec<bool>, usize) {
    let mut mask = vec![false; w * h];
    let mut stack = Vec::new();
    let mut area = 0;
    for &s in seeds {
        area += scan_fill(w, h, s, &mut mask, |m, j| !m[j] && inside(j), |m, j| m[j] = true, &mut stack);
    }
    (mask, area)
}

/// A scanline fill of the 4-connected pixels reachable from `seed` through pixels that are
/// `open` (inside and not taken yet), each taken with `take`; the number taken. The same set a
/// fill pixel by pixel takes, in another order: each pixel taken extends left and right as far
/// as it can, and each open run of the rows above and below that span is taken from its first
/// pixel on (about four times faster than a queue of pixels on a 24-megapixel surround).
fn scan_fill<S: ?Sized>(w: usize, h: usize, seed: usize, state: &mut S, open: impl Fn(&S, usize) -> bool, take: impl Fn(&mut S, usize), stack: &mut Vec<usize>) -> usize {
    if seed >= w * h || !open(state, seed) {
        return 0;
    }
    take(state, seed);
    stack.clear();
    stack.push(seed);
    let mut taken = 1;
    while let Some(i) = stack.pop() {
        let (x, y) = (i % w, i / w);
        let row = y * w;
        let (mut l, mut r) = (x, x);
        while l > 0 && open(state, row + l - 1) {
            l -= 1;
            take(state, row + l);
            taken += 1;
        }
        while r + 1 < w && open(state, row + r + 1) {
            r += 1;
            take(state, row + r);
            taken += 1;
        }
        for ny in [y.wrapping_sub(1), y + 1] {
            if ny >= h {
                continue;
            }
            let next = ny * w;
            let mut nx = l;
            while nx <= r {
                if open(state, next + nx) {
                    take(state, next + nx);
                    taken += 1;
                    stack.push(next + nx);
                    nx += 1;
                    // The rest of this run is taken when the pixel just pushed extends.
                    while nx <= r && open(state, next + nx) {
                        nx += 1;
                    }
                } else {
                    nx += 1;
                }
            }
        }
    }
    taken
}

/// An algebraic (Kåsa) circle through the boundary points, refitted on its inliers (the flood
/// fill may leak into dark parts of the picture that touch the rim, whose boundary lies inside
/// the circle), kept if most points are inliers, they fit it well, and it is an image circle
/// of the `w`×`h` frame: its centre inside the frame and its radius below the half-diagonal
/// (a larger circle leaves no surround outside it). A straight band along one side of the
/// frame is also fitted well by a circle, one of a radius far larger than the frame: the
/// one-pixel black frame of OpenCV's calibration views (`opencv_left/left06.jpg`) gave a circle
/// of radius 8231 px centred 8227 px above the image, outside which every edge point lay.
fn fit_circle(points: &[(f64, f64)], w: usize, h: usize) -> Option<ImageArea> {
    let mut inliers: Vec<(f64, f64)> = points.to_vec();
    let mut fit = kasa(&inliers)?;
    for _ in 0..4 {
        let (cx, cy, radius) = fit;
        inliers = points.iter().copied().filter(|&(x, y)| ((x - cx).hypot(y - cy) - radius).abs() <= RIM_INLIER_PX).collect();
        if inliers.len() < 32 {
            return None;
        }
        fit = kasa(&inliers)?;
    }
    let (cx, cy, radius) = fit;
    let rms = (inliers.iter().map(|&(x, y)| ((x - cx).hypot(y - cy) - radius).powi(2)).sum::<f64>() / inliers.len() as f64).sqrt();
    let share = inliers.len() as f64 / points.len() as f64;
    let (fw, fh) = ((w - 1) as f64, (h - 1) as f64);
    let in_frame = (0.0..=fw).contains(&cx) && (0.0..=fh).contains(&cy) && radius < 0.5 * fw.hypot(fh);
    (rms <= MAX_FIT_RMS_PX && share >= MIN_RIM_SHARE && in_frame).then_some(ImageArea::Circle { cx, cy, radius })
}

/// The least-squares circle x² + y² + D x + E y + F = 0 through `points` (centred for
/// conditioning): centre and radius.
fn kasa(points: &[(f64, f64)]) -> Option<(f64, f64, f64)> {
    let n = points.len() as f64;
    let (mx, my) = points.iter().fold((0.0, 0.0), |(a, b), &(x, y)| (a + x / n, b + y / n));
    let mut a = [[0.0f64; 3]; 3];
    let mut b = [0.0f64; 3];
    for &(x, y) in points {
        let (u, v) = (x - mx, y - my);
        let row = [u, v, 1.0];
        let z = -(u * u + v * v);
        for i in 0..3 {
            for j in 0..3 {
                a[i][j] += row[i] * row[j];
            }
            b[i] += row[i] * z;
        }
    }
    let [d, e, f] = solve(a, b)?;
    let (cu, cv) = (-d / 2.0, -e / 2.0);
    let r2 = cu * cu + cv * cv - f;
    (r2 > 0.0 && r2.is_finite()).then(|| (cu + mx, cv + my, r2.sqrt()))
}

/// The picture's bounding box, kept if the boundary lies on its sides.
fn fit_rectangle(points: &[(f64, f64)], (x0, y0, x1, y1): (usize, usize, usize, usize)) -> ImageArea {
    // The boundary pixels are surround pixels just outside the box.
    let (fx0, fy0, fx1, fy1) = (x0 as f64 - 1.0, y0 as f64 - 1.0, x1 as f64 + 1.0, y1 as f64 + 1.0);
    let n = points.len() as f64;
    let ms = points
        .iter()
        .map(|&(x, y)| {
            let dx = (x - fx0).abs().min((x - fx1).abs());
            let dy = (y - fy0).abs().min((y - fy1).abs());
            let inside = x >= fx0 && x <= fx1 && y >= fy0 && y <= fy1;
            if inside {
                dx.min(dy).powi(2)
            } else {
                0.0
            }
        })
        .sum::<f64>()
        / n;
    if ms.sqrt() <= MAX_FIT_RMS_PX {
        ImageArea::Rectangle { x0: x0 as f64, y0: y0 as f64, x1: x1 as f64, y1: y1 as f64, rim: [true; 4] }
    } else {
        ImageArea::Whole
    }
}

/// Drop the edge points on the rim of `area` (within `margin` pixels of it, or outside it).
/// Returns how many were dropped.
pub fn drop_rim_points(points: &mut Vec<EdgePoint>, area: &ImageArea, margin: f64) -> usize {
    let before = points.len();
    points.retain(|p| !area.near_rim(f64::from(p.x), f64::from(p.y), margin));
    before - points.len()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::VecDeque;

    /// The fill pixel by pixel (a queue), as the scanline fill's twin.
    fn queue_fill(w: usize, h: usize, seeds: &[usize], inside: &dyn Fn(usize) -> bool, label: &mut [u32], id: u32) -> usize {
        let mut queue: VecDeque<usize> = VecDeque::new();
        let mut n = 0;
        for &s in seeds {
            if label[s] != 0 || !inside(s) {
                continue;
            }
            label[s] = id;
            queue.push_back(s);
            while let Some(i) = queue.pop_front() {
                n += 1;
                let (x, y) = (i % w, i / w);
                for j in [(x > 0).then(|| i - 1), (x + 1 < w).then(|| i + 1), (y > 0).then(|| i - w), (y + 1 < h).then(|| i + w)].into_iter().flatten() {
                    if label[j] == 0 && inside(j) {
                        label[j] = id;
                        queue.push_back(j);
                    }
                }
            }
        }
        n
    }

    /// The black corners of a circular fisheye whose circle the fill did not fit
    /// (`fisheye_circ_boofcv/17.jpg`): its outermost columns are black for nearly all their
    /// height, the next ones a little less, and so on into the picture. That is no thin frame,
    /// whose picture begins at once: taken for one, its rim dropped the corners' edge points, and
    /// the grid of the gate's figures lost its corners, where that view's model (p1 = 268) ran
    /// to infinity, and a correction 250 px wrong was accepted. The same columns ending at
    /// once are a frame on those two sides.
    #[test]
    fn dark_corners_that_fade_into_the_picture_are_no_thin_frame() {
        let (w, h) = (640usize, 720usize);
        let image = |black_rows: &dyn Fn(usize) -> usize| {
            let data = (0..w * h)
                .map(|i| {
                    let (x, y) = (i % w, i / w);
                    let side = x.min(w - 1 - x);
                    let rows = black_rows(side);
                    if y < rows.div_ceil(2) || y >= h - rows / 2 {
                        0.0
                    } else {
                        100.0 + ((x * 7 + y * 13) % 50) as f32
                    }
                })
                .collect();
            GreyImage { width: w as u32, height: h as u32, data }
        };
        // Column k from a side is black over 100 %, 97 %, 93 %, ... of its height.
        let fading = image(&|side| h.saturating_sub(h * side * 35 / 1000));
        assert_eq!(thin_frame(&fading, 0.0), ImageArea::Whole);
        // Two black columns at each side, then the picture.
        let framed = image(&|side| if side < 2 { h } else { 0 });
        assert_eq!(thin_frame(&framed, 0.0), ImageArea::Rectangle { x0: 2.0, y0: 0.0, x1: 637.0, y1: 719.0, rim: [true, false, true, false] });
    }

    #[test]
    fn the_scanline_fill_takes_what_a_queue_fill_takes() {
        let mut rnd = crate::testing::xorshift(0x9e37_79b9_7f4a_7c15);
        // Random masks of every density (mazes, specks, large blobs), odd sizes, one-pixel rows.
        for (case, &(w, h)) in [(37usize, 23usize), (64, 64), (1, 40), (40, 1), (101, 57), (5, 5)].iter().cycle().take(60).enumerate() {
            let density = (case % 10) as u64 * 11;
            let blob = case % 3 == 0;
            let inside: Vec<bool> = (0..w * h)
                .map(|i| {
                    let (x, y) = (i % w, i / w);
                    if blob {
                        ((x / 4 + y / 3) % 3 != 0) ^ (rnd() % 100 < 5)
                    } else {
                        rnd() % 100 < density
                    }
                })
                .collect();
            let perimeter: Vec<usize> = (0..w * h).filter(|&i| i % w == 0 || i % w == w - 1 || i / w == 0 || i / w == h - 1).collect();
            let (mask, area) = flood_from(w, h, &perimeter, &|i| inside[i]);
            let mut label = vec![0u32; w * h];
            let n = queue_fill(w, h, &perimeter, &|i| inside[i], &mut label, 1);
            assert_eq!(area, n, "case {case}");
            assert_eq!(mask, label.iter().map(|&l| l == 1).collect::<Vec<_>>(), "case {case}");
            // The largest component outside the mask, and its tie rule (the first in raster order).
            let outside: Vec<bool> = inside.iter().map(|&v| !v).collect();
            let mut label = vec![0u32; w * h];
            let (mut best, mut best_size, mut next) = (0u32, 0usize, 0u32);
            for s in 0..w * h {
                if outside[s] || label[s] != 0 {
                    continue;
                }
                next += 1;
                let size = queue_fill(w, h, &[s], &|i| !outside[i], &mut label, next);
                if size > best_size {
                    (best, best_size) = (next, size);
                }
            }
            let twin: Vec<bool> = label.iter().map(|&l| l != 0 && l == best).collect();
            assert_eq!(largest_component(&outside, w, h), twin, "case {case}");
        }
    }
}
