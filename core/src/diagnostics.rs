//! Pictures of the intermediate results, like the paper's Fig. 9b–c and 10b–c: the cleaned edge
//! points, and the detected lines drawn in colour on the grey image.

use image::{Rgb, RgbImage};

use crate::edges::EdgePoint;
use crate::edges::GreyImage;
use crate::lines::LinePoints;

/// Black edge points on white.
pub fn edges_image(width: u32, height: u32, points: &[EdgePoint]) -> RgbImage {
    let mut img = RgbImage::from_pixel(width, height, Rgb([255, 255, 255]));
    for p in points {
        if p.x < width && p.y < height {
            img.put_pixel(p.x, p.y, Rgb([0, 0, 0]));
        }
    }
    img
}

/// A well-spread colour for line `i` (golden-ratio hues, full saturation).
pub fn line_colour(i: usize) -> Rgb<u8> {
    let h = (i as f64 * 0.618_033_988_75).fract() * 6.0;
    let x = 1.0 - (h % 2.0 - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    Rgb([(r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8])
}

/// The points of each line, in its own colour, as 3×3 dots on the grey image.
pub fn lines_image(grey: &GreyImage, lines: &[LinePoints]) -> RgbImage {
    let (w, h) = (grey.width, grey.height);
    let mut img = RgbImage::from_fn(w, h, |x, y| {
        let v = grey.data[(y * w + x) as usize].clamp(0.0, 255.0) as u8;
        Rgb([v, v, v])
    });
    for (i, l) in lines.iter().enumerate() {
        let c = line_colour(i);
        for p in &l.original {
            let (px, py) = (p.x.round() as i64, p.y.round() as i64);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (x, y) = (px + dx, py + dy);
                    if x >= 0 && y >= 0 && x < i64::from(w) && y < i64::from(h) {
                        img.put_pixel(x as u32, y as u32, c);
                    }
                }
            }
        }
    }
    img
}
