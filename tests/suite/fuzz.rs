//! Property tests over what a batch server is fed: mutated image files through decoding and
//! estimation, and arbitrary model files through parsing. Nothing may panic; every failure is a
//! typed error. CI runs a few dozen cases; `PROPTEST_CASES=5000` runs a long session.

use std::sync::OnceLock;

use proptest::prelude::*;

use crate::common::{gpu, render, Facade};
use straighten::io::decode_bytes;
use straighten::model::{DistortionModel, ModelKind};
use straighten::summary::parse_model;
use straighten::{CorrectParams, EstimateParams};

/// Small valid files to mutate: PNG (8-bit grey), PNG (16-bit RGB), JPEG, TIFF.
fn samples() -> &'static [(Vec<u8>, &'static str)] {
    static S: OnceLock<Vec<(Vec<u8>, &'static str)>> = OnceLock::new();
    S.get_or_init(|| {
        let truth = DistortionModel::from_normalized(ModelKind::Division, 0.5, 0.05, 50.0, 36.0, 96, 72);
        let img = render(&Facade::new(96.0, 72.0, 1), &truth, 96, 72, 1);
        let enc = |img: &image::DynamicImage, f: image::ImageFormat| {
            let mut v = Vec::new();
            img.write_to(&mut std::io::Cursor::new(&mut v), f).unwrap();
            v
        };
        vec![
            (enc(&img, image::ImageFormat::Png), "png"),
            (enc(&image::DynamicImage::ImageRgb16(img.to_rgb16()), image::ImageFormat::Png), "png"),
            (enc(&image::DynamicImage::ImageRgb8(img.to_rgb8()), image::ImageFormat::Jpeg), "jpg"),
            (enc(&img, image::ImageFormat::Tiff), "tif"),
        ]
    })
}

fn mutate(bytes: &mut Vec<u8>, ops: &[(u8, u32, u8)]) {
    for &(kind, pos, val) in ops {
        if bytes.is_empty() {
            return;
        }
        let at = pos as usize % bytes.len();
        match kind % 5 {
            0 => bytes[at] = val,
            1 => bytes[at] ^= 1 << (val % 8),
            2 => bytes.truncate(at),
            3 => bytes.insert(at, val),
            _ => {
                // Repeat a slice (chunk duplication).
                let end = (at + 1 + val as usize).min(bytes.len());
                let piece = bytes[at..end].to_vec();
                bytes.splice(at..at, piece);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(48), ..ProptestConfig::default() })]

    #[test]
    fn mutated_images_decode_and_estimate_without_panicking(which in 0usize..4, ops in prop::collection::vec((any::<u8>(), any::<u32>(), any::<u8>()), 1..6)) {
        let (base, ext) = &samples()[which];
        let mut bytes = base.clone();
        mutate(&mut bytes, &ops);
        let Ok(decoded) = decode_bytes(&bytes, Some(ext)) else { return Ok(()) };
        let Some(c) = gpu() else { return Ok(()) };
        if let Ok(e) = c.estimate(&decoded.image, &EstimateParams::default()) {
            prop_assert!(e.model.k1.is_finite() && e.model.k2.is_finite());
            // A model that was accepted is one-to-one over the image, so it corrects, unless the
            // image is beyond the adapter's texture size (a mutated header can claim 26976
            // pixels), which is refused naming the limit.
            let r = c.correct(&decoded.image, &e.model, &CorrectParams::default());
            prop_assert!(r.is_ok() || matches!(r, Err(straighten::Error::TooLarge { .. })), "{:?} for {:?} on {}x{}", r.err(), e.model, decoded.image.width(), decoded.image.height());
        }
    }

    #[test]
    fn random_scenes_estimate_without_panicking(
        w in 8u32..160, h in 8u32..120,
        shapes in prop::collection::vec((0u8..4, any::<u16>(), any::<u16>(), any::<u16>(), any::<u16>(), any::<u8>()), 0..12),
        noise in 0u8..60, seed in any::<u64>(), p1 in -0.3f64..2.0,
    ) {
        let Some(c) = gpu() else { return Ok(()) };
        let mut rng = crate::common::Rng::new(seed);
        let mut img = image::GrayImage::from_fn(w, h, |_, _| image::Luma([128u8.saturating_add((rng.next_u64() % (u64::from(noise) + 1)) as u8)]));
        for &(kind, a, b, cc, d, v) in &shapes {
            let (x0, y0) = (u32::from(a) % w, u32::from(b) % h);
            let (x1, y1) = ((x0 + u32::from(cc) % w).min(w), (y0 + u32::from(d) % h).min(h));
            for y in y0..y1 {
                for x in x0..x1 {
                    let inside = match kind {
                        0 => true,                                  // rectangle
                        1 => (x + y) % 7 < 2,                        // stripes
                        2 => (x as i64 - x0 as i64).abs() < 2,       // a vertical bar
                        _ => (y as i64 - y0 as i64).abs() < 2,       // a horizontal bar
                    };
                    if inside {
                        img.put_pixel(x, y, image::Luma([v]));
                    }
                }
            }
        }
        let img = image::DynamicImage::ImageLuma8(img);
        let mut params = EstimateParams::default();
        params.hough.p_min = p1.min(0.0);
        params.hough.p_max = p1.max(0.0);
        if let Ok(e) = c.estimate(&img, &params) {
            prop_assert!(e.model.is_invertible(w, h), "{:?}", e.model);
            prop_assert!(e.error.is_finite() && e.error >= 0.0);
            prop_assert!(c.correct(&img, &e.model, &CorrectParams::default()).is_ok());
        }
    }

    #[test]
    fn arbitrary_text_never_panics_the_model_parser(text in ".{0,200}") {
        let _ = parse_model(&text);
    }

    #[test]
    fn mutated_model_files_parse_or_fail_cleanly(ops in prop::collection::vec((any::<u8>(), any::<u32>(), any::<u8>()), 1..6)) {
        let good = br#"{"input":"a.png","width":1072,"height":712,"model":{"type":"division","k1":-1.5e-6,"k2":-1.2e-12,"cx":523.3,"cy":349.2,"p1":7.9,"p2":0.22},"lines":46,"points":5030,"error":0.71}"#;
        let mut bytes = good.to_vec();
        mutate(&mut bytes, &ops);
        let text = String::from_utf8_lossy(&bytes);
        if let Ok(m) = parse_model(&text) {
            prop_assert!(m.model.k1.is_finite() && m.model.cx.is_finite());
            let _ = m.model.inverse_lut(100, 100);
        }
    }
}
