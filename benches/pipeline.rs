//! Criterion benches of every stage on `examples/building.png`, the whole estimate and
//! correction, and a scaling bench on one synthetic scene at 0.25–24 megapixels.
//!
//! `cargo bench --bench pipeline` (all), `cargo bench --bench pipeline -- stages` (one group).
//! On lavapipe the GPU numbers are CPU-emulated; see `benches/README.md`.

use std::hint::black_box;
use std::time::{Duration, Instant};

#[path = "common/scene.rs"]
mod scene;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use image::DynamicImage;

use straighten::edges::{self, RecursiveGaussian};
use straighten::hough::{self, CpuVoter, HoughCall, HoughVoter};
use straighten::model::{image_centre, DistortionModel, ModelKind};
use straighten::pipeline::estimate_from_edges;
use straighten::{CorrectParams, Corrector, EstimateParams, GreyImage, RemapPlan, Timings, VoterChoice};

fn building() -> DynamicImage {
    image::open(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/building.png")).expect("examples/building.png")
}

fn stages(c: &mut Criterion) {
    let corrector = Corrector::on_device(straighten::BackendChoice::Auto).expect("an adapter");
    let img = building();
    let grey = GreyImage::from_image(&img);
    let p = EstimateParams::default();
    let (w, h) = (grey.width, grey.height);
    let filter = RecursiveGaussian::new(p.edges.gaussian_sigma_px, p.edges.gaussian_iterations());
    let mut g = c.benchmark_group("stages");
    g.sample_size(20);
    g.bench_function("gradient_gpu", |b| b.iter(|| corrector.edge_kernels().unwrap().run(corrector.context().unwrap(), black_box(&grey.data), w, h, &filter, false).unwrap()));
    // The native CPU path (what a CPU adapter takes by default), bit for bit the CPU twins.
    g.bench_function("gradient_native", |b| b.iter(|| edges::smooth_gradient(black_box(&grey.data), w as usize, h as usize, &filter)));
    let grad = corrector.edge_kernels().unwrap().run(corrector.context().unwrap(), &grey.data, w, h, &filter, false).unwrap();
    g.bench_function("canny", |b| b.iter(|| edges::canny(black_box(&grad.gx), &grad.gy, w as usize, h as usize, &p.edges)));
    let raw = edges::canny(&grad.gx, &grad.gy, w as usize, h as usize, &p.edges);
    g.bench_function("cleaning", |b| {
        b.iter(|| {
            let mut e = raw.clone();
            edges::clean(&mut e, &p.clean);
            e
        })
    });
    // Canny, the cleaning and the image area, as `Corrector::detect_edges` makes them.
    let cleaned = edges::detect_from_gradient(&grey, &grad.gx, &grad.gy, &p, &mut straighten::Timings::default());
    let (cx, cy) = image_centre(w, h);
    let id = DistortionModel::identity(ModelKind::Division, cx, cy);
    let slices = p.hough.slices();
    let first_call = HoughCall { initial: id, kind: ModelKind::Division, slices: &slices, params: &p.hough, width: w, height: h };
    let cpu = CpuVoter::default();
    for (name, voter) in [("cpu", &cpu as &dyn HoughVoter), ("gpu", corrector.hough_voter().unwrap() as &dyn HoughVoter)] {
        g.bench_function(BenchmarkId::new("hough_first_31_slices", name), |b| b.iter(|| hough::hough(&cleaned.points, &first_call, voter).unwrap()));
    }
    // The line selection of one slice (Alg. 4's n best lines and their butterflies), the
    // identity slice's points in angle order, as a Hough call hands them over.
    let grid = hough::HoughGrid::new(&p.hough, f64::from(w - 1).hypot(f64::from(h - 1)));
    let mut slice: Vec<hough::VotePoint> = cleaned
        .points
        .iter()
        .map(|e| {
            let t = glam::DVec2::new(f64::from(e.tx), f64::from(e.ty));
            let t = if t.y < 0.0 { -t } else { t };
            hough::VotePoint { x: (e.position().x - cx) as f32, y: (e.position().y - cy) as f32, angle: grid.angle_of_tangent(t), _pad: 0 }
        })
        .collect();
    slice.sort_by_key(|q| q.angle);
    let min_score = (p.hough.min_peak_score * f64::from(hough::VOTE_SCALE)) as u32;
    let peaks = cpu.vote(&grid, std::slice::from_ref(&slice), min_score).unwrap().remove(0);
    g.bench_function("select_lines", |b| b.iter(|| hough::select_lines(&grid, black_box(&slice), &peaks, &p.hough)));
    let first = hough::hough(&cleaned.points, &first_call, &cpu).unwrap();
    let model = first.slice_model;
    for (name, voter) in [("cpu", &cpu as &dyn HoughVoter), ("gpu", corrector.hough_voter().unwrap() as &dyn HoughVoter)] {
        g.bench_function(BenchmarkId::new("hough_one_slice", name), |b| {
            b.iter(|| hough::hough(&cleaned.points, &HoughCall { initial: model, slices: &[0.0], ..first_call }, voter).unwrap())
        });
    }
    g.bench_function("newton_one_minimisation", |b| {
        b.iter(|| straighten::solver::minimise(&model, &first.lines, w, h, straighten::solver::Unknowns::DistortionAndCentre, &p.solver))
    });
    g.bench_function("optimisation_loop_and_first_hough", |b| b.iter(|| estimate_from_edges(&cleaned, &p, &cpu, Timings::default()).unwrap()));
    let est = corrector.estimate(&img, &p).unwrap();
    g.bench_function("lut", |b| b.iter(|| est.model.inverse_lut(w, h).unwrap()));
    let plan = RemapPlan::new(&est.model, w, h, &CorrectParams::default()).unwrap();
    // The kernel and the native CPU correction (what a CPU adapter takes by default).
    let kernel = Corrector::on_device(straighten::BackendChoice::Auto).unwrap().with_remap(straighten::RemapChoice::Gpu);
    let native = Corrector::on_device(straighten::BackendChoice::Auto).unwrap().with_remap(straighten::RemapChoice::Cpu);
    g.bench_function("remap_gpu", |b| b.iter(|| kernel.correct_with_plan(&img, &plan).unwrap()));
    g.bench_function("remap_native", |b| b.iter(|| native.correct_with_plan(&img, &plan).unwrap()));
    // Nearest (the pixels ffmpeg's remap picks): a gather of the pixels the plan's map picks.
    let nearest = RemapPlan::new(&est.model, w, h, &{ let mut c = CorrectParams::default(); c.interpolation = straighten::Interpolation::Nearest; c }).unwrap();
    g.bench_function("remap_native_nearest", |b| b.iter(|| native.correct_with_plan(&img, &nearest).unwrap()));
    g.bench_function("remap_native_source_map", |b| b.iter(|| straighten::correct::SourceMap::new(black_box(&plan)).unwrap()));
    let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/building.png")).unwrap();
    g.bench_function("decode_png", |b| b.iter(|| straighten::io::decode_bytes(black_box(&bytes), Some("png")).unwrap()));
    g.bench_function("encode_png", |b| {
        b.iter(|| {
            let mut v = Vec::new();
            img.write_to(&mut std::io::Cursor::new(&mut v), image::ImageFormat::Png).unwrap();
            v
        })
    });
    // The PNG encoder's compression levels (issue 18: what the batch pays for its outputs), on
    // the corrected example; each level's size is printed once.
    let corrected = native.correct_with_plan(&img, &plan).unwrap();
    for (name, level) in [("fast", image::codecs::png::CompressionType::Fast), ("default", image::codecs::png::CompressionType::Default), ("best", image::codecs::png::CompressionType::Best)] {
        use image::ImageEncoder;
        let encode = || {
            let mut v = Vec::new();
            image::codecs::png::PngEncoder::new_with_quality(&mut v, level, image::codecs::png::FilterType::Adaptive)
                .write_image(corrected.as_bytes(), corrected.width(), corrected.height(), corrected.color().into())
                .unwrap();
            v
        };
        eprintln!("encode_png_{name}: {} bytes", encode().len());
        g.bench_function(BenchmarkId::new("encode_png_level", name), |b| b.iter(encode));
    }
    // JPEG at the CLI's default quality, 95 (stop 45): the library's writer, and the image
    // crate's encoder that the CLI used before; each size printed once.
    let no_metadata = straighten::io::Metadata::default();
    let ours = || straighten::io::encode_jpeg(&corrected, &no_metadata, 95).unwrap();
    let theirs = || {
        use image::ImageEncoder;
        let mut v = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut v, 95)
            .write_image(corrected.as_bytes(), corrected.width(), corrected.height(), corrected.color().into())
            .unwrap();
        v
    };
    eprintln!("encode_jpeg: {} bytes; encode_jpeg_image_crate: {} bytes", ours().len(), theirs().len());
    g.bench_function("encode_jpeg", |b| b.iter(ours));
    g.bench_function("encode_jpeg_image_crate", |b| b.iter(theirs));
    g.finish();

    let mut g = c.benchmark_group("whole");
    g.sample_size(10);
    g.bench_function("startup_device_and_pipelines", |b| {
        b.iter_custom(|n| {
            let t = Instant::now();
            for _ in 0..n {
                black_box(Corrector::on_device(straighten::BackendChoice::Auto).unwrap());
            }
            t.elapsed()
        })
    });
    for voter in [VoterChoice::Auto, VoterChoice::Gpu] {
        let c2 = Corrector::on_device(straighten::BackendChoice::Auto).and_then(|c| c.with_voter(voter)).unwrap();
        g.bench_function(BenchmarkId::new("estimate", format!("{voter:?}").to_lowercase()), |b| b.iter(|| c2.estimate(&img, &p).unwrap()));
    }
    g.bench_function("correct", |b| b.iter(|| corrector.correct(&img, &est.model, &CorrectParams::default()).unwrap()));
    g.finish();
}

fn scaling(c: &mut Criterion) {
    let corrector = Corrector::on_device(straighten::BackendChoice::Auto).expect("an adapter");
    let p = EstimateParams::default();
    let mut g = c.benchmark_group("scaling");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(20));
    for mp in scene::MEGAPIXELS {
        let (w, h) = scene::size(mp);
        let img = scene::scene(w, h);
        g.throughput(Throughput::Elements(u64::from(w) * u64::from(h)));
        g.bench_with_input(BenchmarkId::new("estimate_and_correct", format!("{mp}MP")), &img, |b, img| {
            b.iter(|| {
                let e = corrector.estimate(img, &p).unwrap();
                corrector.correct(img, &e.model, &CorrectParams::default()).unwrap()
            })
        });
    }
    g.finish();
}

/// JPEG encoding (stop 45): the library's writer against the image crate's encoder on the example
/// and, where `../shared/data` holds them, five other pictures (the sample pictures and one view
/// of each real camera, one of them grey), at qualities 95 and 75; each pair's sizes and PSNR
/// (decoded by the image crate) printed once.
fn jpeg(c: &mut Criterion) {
    use image::ImageEncoder;
    let root = env!("CARGO_MANIFEST_DIR");
    let shared = format!("{root}/../shared/data");
    let pictures = [
        format!("{root}/examples/building.png"),
        format!("{shared}/chicago.png"),
        format!("{shared}/checker_board.png"),
        format!("{shared}/calib/opencv_left/left01.jpg"),
        format!("{shared}/calib/wide1280/001.jpg"),
        format!("{shared}/calib/fisheye640/04E6768321D0_07-27-2015_10-39-34.jpg"),
    ];
    let psnr = |a: &[u8], jpeg: &[u8]| {
        let b = image::load_from_memory(jpeg).unwrap();
        let mse = a.iter().zip(b.as_bytes()).map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2)).sum::<f64>() / a.len() as f64;
        10.0 * (255.0f64.powi(2) / mse).log10()
    };
    let none = straighten::io::Metadata::default();
    let mut g = c.benchmark_group("jpeg");
    for path in pictures.iter().filter(|p| std::path::Path::new(p).exists()) {
        let decoded = straighten::io::decode_file(std::path::Path::new(path)).unwrap().image;
        let img = if decoded.color().channel_count() == 1 {
            image::DynamicImage::ImageLuma8(decoded.to_luma8())
        } else {
            image::DynamicImage::ImageRgb8(decoded.to_rgb8())
        };
        let name = std::path::Path::new(path).file_stem().unwrap().to_string_lossy().chars().take(12).collect::<String>();
        for quality in [95u8, 75] {
            let ours = || straighten::io::encode_jpeg(&img, &none, quality).unwrap();
            let theirs = || {
                let mut v = Vec::new();
                image::codecs::jpeg::JpegEncoder::new_with_quality(&mut v, quality)
                    .write_image(img.as_bytes(), img.width(), img.height(), img.color().into())
                    .unwrap();
                v
            };
            let (a, b) = (ours(), theirs());
            eprintln!(
                "jpeg {name} {}x{}x{} q{quality}: ours {} B {:.2} dB, image crate {} B {:.2} dB",
                img.width(),
                img.height(),
                img.color().channel_count(),
                a.len(),
                psnr(img.as_bytes(), &a),
                b.len(),
                psnr(img.as_bytes(), &b)
            );
            g.bench_function(BenchmarkId::new(format!("ours_q{quality}"), &name), |bench| bench.iter(ours));
            g.bench_function(BenchmarkId::new(format!("image_crate_q{quality}"), &name), |bench| bench.iter(theirs));
        }
    }
    g.finish();
}

criterion_group!(benches, stages, scaling, jpeg);
criterion_main!(benches);
