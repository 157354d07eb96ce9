//! Large images: 24 megapixels run within the adapter's limits; an image beyond them is refused
//! with a message that names the limit and the size.

use crate::common::{gpu, render_with, straightness, Checkerboard};
use straighten::model::{DistortionModel, ModelKind};
use straighten::params::Framing;
use straighten::{CorrectParams, Error, EstimateParams};

#[test]
fn a_24_megapixel_image_is_estimated_and_corrected() {
    let Some(c) = gpu() else { return };
    let (w, h) = (6000u32, 4000u32);
    let truth = DistortionModel::from_normalized(ModelKind::Division, 0.4, 0.06, 3120.0, 1930.0, w, h);
    let board = Checkerboard { cell: 230.0, origin: [11.0, 5.0], extent: 20_000.0 };
    let img = render_with(&board, &truth, w, h, 24, 1);
    let e = c.estimate(&img, &EstimateParams::default()).unwrap();
    let (rms, lines) = straightness(&board, &truth, &e.model, w, h);
    let dc = (e.model.cx - truth.cx).hypot(e.model.cy - truth.cy);
    eprintln!("24 MP: {} lines, rms {rms:.3} px over {lines} lines, centre off by {dc:.1} px, p {:?}", e.lines.len(), e.normalized());
    assert!(rms <= 0.5, "rms {rms}");
    assert!(dc <= 0.02 * f64::from(w).hypot(f64::from(h)), "centre off by {dc}");
    let out = c.correct(&img, &e.model, &CorrectParams::default()).unwrap();
    assert_eq!((out.width(), out.height()), (w, h));
}

#[test]
fn an_image_wider_than_the_texture_limit_is_corrected_through_buffers() {
    // Images from the CPU are remapped in storage buffers, which have no per-side limit.
    let Some(c) = gpu() else { return };
    let limit = c.context().unwrap().limits.max_texture_dimension_2d;
    let (w, h) = (limit + 1, 16);
    let img = image::DynamicImage::ImageLuma8(image::GrayImage::from_fn(w, h, |x, y| image::Luma([((x * 7 + y * 13) % 251) as u8])));
    let m = DistortionModel::identity(ModelKind::Division, f64::from(w) / 2.0, 8.0);
    let out = c.correct(&img, &m, &{ let mut p = CorrectParams::default(); p.framing = Framing::Same; p }).unwrap();
    assert_eq!(out.to_luma8(), img.to_luma8(), "the identity model gives the input back");
}

#[test]
fn an_image_beyond_the_buffer_and_texture_limits_is_refused_naming_the_limit() {
    // Too large for one storage binding (16-bit RGBA: 8 bytes a pixel) and wider than a
    // texture: no way through the kernel, so a clear refusal before any GPU work (the native
    // correction of a CPU adapter has no such limit: the kernel is asked for here).
    if gpu().is_none() {
        return;
    }
    let c = &straighten::Corrector::on_device(straighten::BackendChoice::Auto).unwrap().with_remap(straighten::RemapChoice::Gpu);
    let limit = c.context().unwrap().limits.max_texture_dimension_2d;
    let binding = c.context().unwrap().max_binding();
    let w = limit + 1;
    let h = u32::try_from(binding / (8 * u64::from(w)) + 1).unwrap();
    let img = image::DynamicImage::ImageRgba16(image::ImageBuffer::new(w, h));
    let m = DistortionModel::identity(ModelKind::Division, f64::from(w) / 2.0, f64::from(h) / 2.0);
    let err = c.correct(&img, &m, &{ let mut p = CorrectParams::default(); p.framing = Framing::Same; p }).unwrap_err();
    assert!(matches!(err, Error::TooLarge { limit_name: "max_texture_dimension_2d", .. }), "{err:?}");
    let msg = err.to_string();
    assert!(msg.contains(&format!("{w}x{h}")) && msg.contains(&limit.to_string()), "{msg}");
}

#[test]
fn an_image_beyond_the_dispatch_limit_is_refused_naming_the_limit() {
    // One workgroup per 16 output columns: past 65535 workgroups a dispatch cannot cover it
    // (the kernel's limit; asked for here, as a CPU adapter takes the native correction).
    if gpu().is_none() {
        return;
    }
    let c = &straighten::Corrector::on_device(straighten::BackendChoice::Auto).unwrap().with_remap(straighten::RemapChoice::Gpu);
    let groups = c.context().unwrap().limits.max_compute_workgroups_per_dimension;
    let (w, h) = (16 * groups + 1, 8);
    let img = image::DynamicImage::ImageLuma8(image::GrayImage::new(w, h));
    let m = DistortionModel::identity(ModelKind::Division, f64::from(w) / 2.0, 4.0);
    let err = c.correct(&img, &m, &{ let mut p = CorrectParams::default(); p.framing = Framing::Same; p }).unwrap_err();
    assert!(matches!(err, Error::TooLarge { limit_name: "max_compute_workgroups_per_dimension", .. }), "{err:?}");
    assert!(err.to_string().contains(&format!("{w}x{h}")), "{err}");
}

/// A PNG whose header claims `w`×`h` grey pixels (8 bits), with an empty image data stream
/// (written with the png crate, which computes the chunks' CRCs).
fn png_header_only(w: u32, h: u32) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header().unwrap();
        // An empty zlib stream: the decoder reads the header up to here.
        wr.write_chunk(png::chunk::IDAT, &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01]).unwrap();
        // Dropped, the writer ends the file with its IEND chunk.
    }
    out
}

/// Issue 20, item 3: a 994 KB PNG of 32000×32000 zeros (1.02 GB of grey levels, under the
/// decoded-bytes bound) reached 5 GB before it was refused, and aborted a batch under `ulimit -v`.
/// The pixel bound refuses it from its header, in the library (the CLI and Python read through it).
#[test]
fn a_decompression_bomb_is_refused_from_its_header() {
    let dir = tempfile::tempdir().unwrap();
    let bomb = dir.path().join("bomb.png");
    std::fs::write(&bomb, png_header_only(32_000, 32_000)).unwrap();
    let reason = straighten::io::decode_file(&bomb).unwrap_err().to_string();
    assert!(reason.contains("too large to decode") && reason.contains("1024000000 pixels"), "{reason}");
    // Within the bound, the same header is read further (and found to hold no data).
    std::fs::write(&bomb, png_header_only(64, 64)).unwrap();
    let reason = straighten::io::decode_file(&bomb).unwrap_err().to_string();
    assert!(!reason.contains("too large"), "{reason}");
}

/// Issue 20, items 2 and 4: `/dev/zero` grew until the OOM killer came, a FIFO blocked forever;
/// both as images and as model files. Only regular files are opened.
#[test]
fn devices_and_fifos_are_refused_without_being_read() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("pipe.png");
    assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    for (path, kind) in [(std::path::Path::new("/dev/zero"), "a device"), (fifo.as_path(), "a FIFO")] {
        let e = straighten::io::decode_file(path).unwrap_err();
        assert!(matches!(e, Error::NotRegular { .. }) && e.to_string() == format!("not a regular file ({kind})"), "{e}");
        let e = straighten::io::read_text_file(path).unwrap_err();
        assert!(matches!(e, Error::NotRegular { .. }), "{e}");
    }
    // A text file over the bound is refused by its size; a regular one is read.
    let big = dir.path().join("big.json");
    let f = std::fs::File::create(&big).unwrap();
    f.set_len(straighten::limits::MAX_TEXT_FILE_BYTES + 1).unwrap();
    assert!(matches!(straighten::io::read_text_file(&big), Err(Error::FileTooLarge { .. })));
    let small = dir.path().join("m.json");
    std::fs::write(&small, "{}").unwrap();
    assert_eq!(straighten::io::read_text_file(&small).unwrap(), "{}");
}

/// Issue 20, item 3: under a 4 GB address-space limit, `correct -j 1 img1.png bomb.png img2.png`
/// aborted (exit 134, no summary, img2 never done). The bomb is refused from its header, the
/// batch goes on, and the summary comes.
#[test]
fn a_decompression_bomb_in_a_batch_under_an_address_space_limit_is_one_failure() {
    if gpu().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("bomb.png"), png_header_only(32_000, 32_000)).unwrap();
    for (i, name) in ["img1.png", "img2.png"].iter().enumerate() {
        crate::common::photo(i as u64 + 1).save(d.join(name)).unwrap();
    }
    let mut cmd = std::process::Command::new("sh");
    cmd.current_dir(d)
        .args(["-c", "ulimit -v 4000000 && exec \"$0\" \"$@\"", crate::common::BIN])
        .args(["correct", "-j", "1", "--max-uncertainty", "inf", "img1.png", "bomb.png", "img2.png", "-o", "out"]);
    let r = crate::common::output_of(cmd, std::time::Duration::from_secs(300));
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    assert!(r.stderr.contains("bomb.png: image too large to decode") && r.stderr.contains("2 corrected, 1 failed"), "{}", r.stderr);
    assert_eq!(crate::common::tree(&d.join("out")), ["img1.json", "img1_corrected.png", "img2.json", "img2_corrected.png"]);
}
