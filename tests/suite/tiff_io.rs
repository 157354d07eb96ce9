//! TIFF: the Orientation tag of a TIFF input is applied before estimating (it is a tag of the
//! image directory, not an EXIF block), and TIFF outputs keep the ICC profile, Make, Model and
//! the (reset) Orientation, compressed losslessly.

use image::{DynamicImage, RgbImage};
use tiff::encoder::{colortype, TiffEncoder};
use tiff::tags::Tag;

use crate::common::gpu;

/// A small RGB image whose every pixel differs, so any rotation or flip shows.
fn upright() -> DynamicImage {
    DynamicImage::ImageRgb8(RgbImage::from_fn(40, 24, |x, y| image::Rgb([(x * 6) as u8, (y * 10) as u8, ((x * 7 + y * 3) % 251) as u8])))
}

/// An ICC profile's bytes (not a real profile: the bytes are what is checked).
fn profile() -> Vec<u8> {
    (0..2900u32).map(|i| (i * 13 % 251) as u8).collect()
}

/// `stored` as a TIFF (the tiff crate's) with the given Orientation, Make and Model tags and
/// [`profile`].
fn tiff_with(stored: &DynamicImage, orientation: u16) -> Vec<u8> {
    let rgb = stored.to_rgb8();
    let mut bytes = Vec::new();
    let mut enc = TiffEncoder::new(std::io::Cursor::new(&mut bytes)).unwrap();
    let mut img = enc.new_image::<colortype::RGB8>(rgb.width(), rgb.height()).unwrap();
    img.encoder().write_tag(Tag::Orientation, orientation).unwrap();
    img.encoder().write_tag(Tag::Make, "Acme Optics").unwrap();
    img.encoder().write_tag(Tag::Model, "Wide 1").unwrap();
    img.encoder().write_tag(Tag::IccProfile, &profile()[..]).unwrap();
    img.write_data(rgb.as_raw()).unwrap();
    bytes
}

#[test]
fn a_tiff_orientation_tag_is_applied_and_make_and_model_are_read() {
    let up = upright();
    // Orientation 6: the stored pixels are the upright image turned 90° counter-clockwise
    // ("rotate 90° clockwise to view"); 3: turned 180°; 8: turned clockwise.
    for (orientation, stored) in [(1u16, up.clone()), (6, up.rotate270()), (3, up.rotate180()), (8, up.rotate90())] {
        let d = straighten::io::decode_bytes(&tiff_with(&stored, orientation), Some("tif")).unwrap();
        assert_eq!(d.image.to_rgb8(), up.to_rgb8(), "orientation {orientation}");
        assert_eq!((d.metadata.make.as_deref(), d.metadata.model.as_deref()), (Some("Acme Optics"), Some("Wide 1")));
        // The profile too (the image crate's TIFF decoder drops it once its limits are set).
        assert_eq!(d.metadata.icc, Some(profile()), "orientation {orientation}");
    }
}

#[test]
fn tiff_outputs_keep_make_model_and_orientation_compressed_losslessly() {
    if gpu().is_none() {
        return;
    }
    let d = tempfile::Builder::new().prefix("straighten-tiff-").tempdir().unwrap();
    let up = upright();
    std::fs::write(d.path().join("in.tif"), tiff_with(&up.rotate270(), 6)).unwrap();
    std::fs::write(d.path().join("m.json"), r#"{"type": "division", "k1": 0, "k2": 0, "cx": 19.5, "cy": 11.5}"#).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_straighten"))
        .current_dir(d.path())
        .args(["apply", "--model", "m.json", "in.tif", "-o", "out"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(d.path().join("out/in_corrected.tif")).unwrap();
    let mut dec = tiff::decoder::Decoder::new(std::io::Cursor::new(&bytes)).unwrap();
    assert_eq!(dec.dimensions().unwrap(), (40, 24), "upright");
    assert_eq!(dec.get_tag_ascii_string(Tag::Make).unwrap(), "Acme Optics");
    assert_eq!(dec.get_tag_ascii_string(Tag::Model).unwrap(), "Wide 1");
    assert_eq!(dec.get_tag_u32(Tag::Orientation).unwrap(), 1, "the pixels are upright");
    assert_eq!(dec.get_tag_u8_vec(Tag::IccProfile).unwrap(), profile(), "the input's profile");
    // Deflate (8) with the horizontal predictor (2): lossless.
    assert_eq!((dec.get_tag_u32(Tag::Compression).unwrap(), dec.get_tag_u32(Tag::Predictor).unwrap()), (8, 2));
    let back = image::load_from_memory(&bytes).unwrap();
    assert_eq!(back.to_rgb8(), up.to_rgb8(), "the identity model gives the upright pixels back, losslessly");
}
