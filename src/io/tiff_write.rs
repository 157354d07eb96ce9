//! The TIFF writer of the corrected image: baseline TIFF 6.0, little-endian, one image directory,
//! 8- or 16-bit grey, RGB or RGBA samples (alpha as unassociated extra samples), interleaved, the
//! horizontal predictor (2) and Adobe Deflate (8) in strips of about 1 MiB, each strip a zlib
//! stream of libdeflate's at level 6, the strips compressed on every core, with the ICC profile,
//! Make, Model and Orientation 1 (the pixels are upright) and a resolution of 1/1 without a unit,
//! as the tiff crate's encoder wrote them (which left out the ExtraSamples tag of RGBA's alpha).
//!
//! Why: the tiff crate's encoder compresses with flate2's `miniz_oxide` at level 6, which took
//! 190 ms of the example's 0.3 s (`correct --timings`: encode+write 192 ms, against 7 ms for the
//! same image as a PNG). libdeflate at the same level writes 1 % fewer bytes in a sixth of the
//! time; the PNG writer's coder (a Huffman code a block, no matches) would take a seventh of that
//! but write 18 % more, and TIFF is chosen for what it keeps (benches/README.md, stop 45).

use rayon::prelude::*;

/// Predicted bytes per strip (one zlib stream each): about the tiff crate's 1 MB (256 KiB strips
/// wrote 0.1–0.3 % more on the example and a 24 MP picture).
const STRIP_BYTES: usize = 1 << 20;

/// libdeflate's level: the tiff crate's `DeflateLevel::Balanced` (zlib's default).
const LEVEL: i32 = 6;

/// TIFF field types (TIFF 6.0 §2).
const ASCII: u16 = 2;
const SHORT: u16 = 3;
const LONG: u16 = 4;
const RATIONAL: u16 = 5;
const UNDEFINED: u16 = 7;

/// One directory entry: the tag, its type, its count and its value's bytes (little-endian; put in
/// the entry itself where they fit in four bytes, else after the directory).
struct Entry {
    tag: u16,
    kind: u16,
    count: u32,
    value: Vec<u8>,
}

fn shorts(tag: u16, v: &[u16]) -> Entry {
    Entry { tag, kind: SHORT, count: v.len() as u32, value: v.iter().flat_map(|x| x.to_le_bytes()).collect() }
}

fn longs(tag: u16, v: &[u32]) -> Entry {
    Entry { tag, kind: LONG, count: v.len() as u32, value: v.iter().flat_map(|x| x.to_le_bytes()).collect() }
}

/// An ASCII field (TIFF 6.0 §2: 7-bit ASCII, NUL-terminated): the text up to any NUL in it, each
/// character outside ASCII written as `?`.
fn ascii(tag: u16, s: &str) -> Entry {
    let mut value: Vec<u8> = s.chars().take_while(|&c| c != '\0').map(|c| if c.is_ascii() { c as u8 } else { b'?' }).collect();
    value.push(0);
    Entry { tag, kind: ASCII, count: value.len() as u32, value }
}

/// The samples of a row, as the predictor and the file take them.
pub(crate) trait Sample: Copy + Send + Sync {
    const BITS: u16;
    fn wrapping_sub(self, other: Self) -> Self;
    /// Append `samples` to `out`, little-endian.
    fn put(samples: &[Self], out: &mut Vec<u8>);
}

impl Sample for u8 {
    const BITS: u16 = 8;
    #[inline(always)]
    fn wrapping_sub(self, other: Self) -> Self {
        u8::wrapping_sub(self, other)
    }
    fn put(samples: &[Self], out: &mut Vec<u8>) {
        out.extend_from_slice(samples);
    }
}

impl Sample for u16 {
    const BITS: u16 = 16;
    #[inline(always)]
    fn wrapping_sub(self, other: Self) -> Self {
        u16::wrapping_sub(self, other)
    }
    fn put(samples: &[Self], out: &mut Vec<u8>) {
        out.extend(samples.iter().flat_map(|s| s.to_le_bytes()));
    }
}

/// One strip's rows (`stride` samples each) through the horizontal predictor (TIFF 6.0 §14: each
/// sample less the same sample of the pixel before it in the row, wrapping), little-endian, as
/// a zlib stream; `None` where memory cannot be reserved.
fn compress_strip<S: Sample>(compressor: &mut libdeflater::Compressor, strip: &[S], stride: usize, channels: usize) -> Option<Vec<u8>> {
    let mut predicted: Vec<S> = Vec::new();
    predicted.try_reserve_exact(strip.len()).ok()?;
    for row in strip.chunks_exact(stride) {
        predicted.extend_from_slice(&row[..channels]);
        predicted.extend(row[channels..].iter().zip(row).map(|(&s, &before)| s.wrapping_sub(before)));
    }
    let mut bytes = Vec::new();
    bytes.try_reserve_exact(strip.len() * usize::from(S::BITS / 8)).ok()?;
    S::put(&predicted, &mut bytes);
    let mut out = Vec::new();
    let bound = compressor.zlib_compress_bound(bytes.len());
    out.try_reserve_exact(bound).ok()?;
    out.resize(bound, 0);
    let n = compressor.zlib_compress(&bytes, &mut out).ok()?;
    out.truncate(n);
    Some(out)
}

/// The metadata a TIFF output carries.
pub(crate) struct Tags<'a> {
    pub icc: Option<&'a [u8]>,
    pub make: Option<&'a str>,
    pub model: Option<&'a str>,
}

/// The TIFF of `data` (`height` rows of `width` pixels of `channels` samples: 1 grey, 3 RGB, 4
/// RGBA), with `tags`. `None` where the image is outside what this writer writes (another channel
/// count, a side of 0, `data` of the wrong length, a file over 4 GiB, which classic TIFF cannot
/// address) or memory cannot be reserved.
pub(crate) fn encode<S: Sample>(data: &[S], width: u32, height: u32, channels: usize, tags: &Tags<'_>) -> Option<Vec<u8>> {
    let photometric = match channels {
        1 => 1u16,  // black is zero
        3 | 4 => 2, // RGB
        _ => return None,
    };
    if width == 0 || height == 0 {
        return None;
    }
    let stride = (width as usize).checked_mul(channels)?;
    let rows = height as usize;
    if stride.checked_mul(rows)? != data.len() {
        return None;
    }
    let bytes_per_sample = usize::from(S::BITS / 8);
    let rows_per_strip = (STRIP_BYTES / (stride * bytes_per_sample)).clamp(1, rows);
    let mut out = Vec::new();
    // Room for half the samples' bytes (a photograph's TIFF is well within it).
    out.try_reserve(data.len() * bytes_per_sample / 2 + 4096).ok()?;
    out.extend_from_slice(&[b'I', b'I', 42, 0, 0, 0, 0, 0]);
    // Each strip predicted and compressed on its own (in parallel; the same bytes in any order).
    let level = libdeflater::CompressionLvl::new(LEVEL).ok()?;
    let strips: Vec<Option<Vec<u8>>> = data
        .par_chunks(rows_per_strip * stride)
        .map_init(|| libdeflater::Compressor::new(level), |compressor, strip| compress_strip(compressor, strip, stride, channels))
        .collect();
    let (mut offsets, mut counts) = (Vec::new(), Vec::new());
    for strip in strips {
        let strip = strip?;
        offsets.push(u32::try_from(out.len()).ok()?);
        counts.push(u32::try_from(strip.len()).ok()?);
        out.try_reserve(strip.len() + 1).ok()?;
        out.extend_from_slice(&strip);
        // Word boundaries for what follows (TIFF 6.0 §2: offsets are even).
        if out.len() % 2 == 1 {
            out.push(0);
        }
    }
    let spp = channels as u16;
    let mut entries = vec![
        longs(256, &[width]),
        longs(257, &[height]),
        shorts(258, &vec![S::BITS; channels]),
        shorts(259, &[8]), // Adobe Deflate
        shorts(262, &[photometric]),
    ];
    if let Some(make) = tags.make {
        entries.push(ascii(271, make));
    }
    if let Some(model) = tags.model {
        entries.push(ascii(272, model));
    }
    entries.extend([
        longs(273, &offsets),
        shorts(274, &[1]), // top left: the pixels are upright
        shorts(277, &[spp]),
        longs(278, &[rows_per_strip as u32]),
        longs(279, &counts),
        Entry { tag: 282, kind: RATIONAL, count: 1, value: [1u32.to_le_bytes(), 1u32.to_le_bytes()].concat() },
        Entry { tag: 283, kind: RATIONAL, count: 1, value: [1u32.to_le_bytes(), 1u32.to_le_bytes()].concat() },
        shorts(296, &[1]), // no unit
        shorts(317, &[2]), // the horizontal predictor
    ]);
    if channels == 4 {
        entries.push(shorts(338, &[2])); // unassociated alpha
    }
    entries.push(shorts(339, &vec![1; channels])); // unsigned integers
    if let Some(icc) = tags.icc.filter(|p| !p.is_empty()) {
        entries.push(Entry { tag: 34675, kind: UNDEFINED, count: u32::try_from(icc.len()).ok()?, value: icc.to_vec() });
    }
    // The directory, then the values that do not fit in their entries, each on a word boundary.
    let ifd = out.len();
    let mut after = ifd + 2 + 12 * entries.len() + 4;
    let mut directory = Vec::with_capacity(after - ifd);
    let mut values = Vec::new();
    directory.extend_from_slice(&(entries.len() as u16).to_le_bytes());
    for e in &entries {
        directory.extend_from_slice(&e.tag.to_le_bytes());
        directory.extend_from_slice(&e.kind.to_le_bytes());
        directory.extend_from_slice(&e.count.to_le_bytes());
        if e.value.len() <= 4 {
            let mut v = [0u8; 4];
            v[..e.value.len()].copy_from_slice(&e.value);
            directory.extend_from_slice(&v);
        } else {
            directory.extend_from_slice(&u32::try_from(after).ok()?.to_le_bytes());
            values.extend_from_slice(&e.value);
            after += e.value.len();
            if e.value.len() % 2 == 1 {
                values.push(0);
                after += 1;
            }
        }
    }
    directory.extend_from_slice(&[0; 4]); // no next directory
    u32::try_from(after).ok()?;
    out[4..8].copy_from_slice(&u32::try_from(ifd).ok()?.to_le_bytes());
    out.try_reserve(directory.len() + values.len()).ok()?;
    out.extend_from_slice(&directory);
    out.extend_from_slice(&values);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::testing::Rng;
    use tiff::decoder::{Decoder, DecodingResult};
    use tiff::tags::Tag;

    const NONE: Tags<'static> = Tags { icc: None, make: None, model: None };

    /// Samples of every kind a predictor meets: noise, flat runs, ramps, row by row.
    fn samples<S: Sample>(rng: &mut Rng, stride: usize, height: usize, from: impl Fn(u64) -> S) -> Vec<S> {
        let mut v = Vec::with_capacity(stride * height);
        for y in 0..height {
            let kind = rng.below(3);
            let base = rng.next();
            for x in 0..stride {
                v.push(from(match kind {
                    0 => rng.next(),
                    1 => base,
                    _ => base.wrapping_add((x * (y + 3)) as u64),
                }));
            }
        }
        v
    }

    #[test]
    fn every_kind_and_size_reads_back_as_written() {
        let mut rng = Rng(45);
        // One pixel to several strips (a strip is 1 MiB of samples).
        for &(w, h) in &[(1usize, 1usize), (7, 3), (64, 17), (301, 1000), (1000, 301), (640, 1700)] {
            for channels in [1usize, 3, 4] {
                let eight = samples(&mut rng, w * channels, h, |x| x as u8);
                let tiff = encode(&eight, w as u32, h as u32, channels, &NONE).expect("written");
                let mut d = Decoder::new(std::io::Cursor::new(&tiff)).expect("a TIFF");
                assert_eq!(d.dimensions().expect("dimensions"), (w as u32, h as u32));
                match d.read_image().expect("read") {
                    DecodingResult::U8(v) => assert_eq!(v, eight, "{w}x{h}x{channels}, 8-bit"),
                    _ => panic!("{w}x{h}x{channels}: not 8-bit"),
                }
                let ours = crate::io::decode_bytes(&tiff, Some("tif")).expect("read back");
                assert_eq!(ours.image.as_bytes(), &eight[..]);

                let sixteen = samples(&mut rng, w * channels, h, |x| x as u16);
                let tiff = encode(&sixteen, w as u32, h as u32, channels, &NONE).expect("written");
                match Decoder::new(std::io::Cursor::new(&tiff)).expect("a TIFF").read_image().expect("read") {
                    DecodingResult::U16(v) => assert_eq!(v, sixteen, "{w}x{h}x{channels}, 16-bit"),
                    _ => panic!("{w}x{h}x{channels}: not 16-bit"),
                }
            }
        }
    }

    #[test]
    fn the_tags_are_those_of_a_baseline_tiff_with_the_metadata() {
        let mut rng = Rng(7);
        let data = samples(&mut rng, 40 * 4, 30, |x| x as u8);
        let icc: Vec<u8> = (0..3001).map(|i| (i % 251) as u8).collect();
        let tags = Tags { icc: Some(&icc), make: Some("Acme Optics"), model: Some("Wide 1") };
        let tiff = encode(&data, 40, 30, 4, &tags).expect("written");
        let mut d = Decoder::new(std::io::Cursor::new(&tiff)).expect("a TIFF");
        let u = |d: &mut Decoder<_>, t| d.get_tag_u32(t).expect("tag");
        assert_eq!((u(&mut d, Tag::Compression), u(&mut d, Tag::Predictor), u(&mut d, Tag::Orientation)), (8, 2, 1));
        assert_eq!((u(&mut d, Tag::PhotometricInterpretation), u(&mut d, Tag::SamplesPerPixel), u(&mut d, Tag::ExtraSamples)), (2, 4, 2));
        assert_eq!(d.get_tag_u32_vec(Tag::BitsPerSample).expect("tag"), [8; 4]);
        assert_eq!(d.get_tag_u32_vec(Tag::SampleFormat).expect("tag"), [1; 4]);
        assert_eq!(d.get_tag_ascii_string(Tag::Make).expect("tag"), "Acme Optics");
        assert_eq!(d.get_tag_ascii_string(Tag::Model).expect("tag"), "Wide 1");
        assert_eq!(d.get_tag_u8_vec(Tag::IccProfile).expect("tag"), icc);
        // Text outside 7-bit ASCII, or past a NUL, is not written as it is.
        let odd = Tags { icc: None, make: Some("Caméra\0Ltd"), model: Some("Ünî 2") };
        let mut d = Decoder::new(std::io::Cursor::new(encode(&data, 40, 30, 4, &odd).expect("written"))).expect("a TIFF");
        assert_eq!(d.get_tag_ascii_string(Tag::Make).expect("tag"), "Cam?ra");
        assert_eq!(d.get_tag_ascii_string(Tag::Model).expect("tag"), "?n? 2");
        let ours = crate::io::decode_bytes(&tiff, Some("tif")).expect("read back");
        assert_eq!((ours.metadata.make.as_deref(), ours.metadata.model.as_deref()), (Some("Acme Optics"), Some("Wide 1")));
        assert_eq!(ours.metadata.icc, Some(icc));
        // Grey: black is zero, no extra samples; without metadata, no such tags.
        let grey = encode(&data[..40 * 30], 40, 30, 1, &NONE).expect("written");
        let mut d = Decoder::new(std::io::Cursor::new(&grey)).expect("a TIFF");
        assert_eq!(d.get_tag_u32(Tag::PhotometricInterpretation).expect("tag"), 1);
        for t in [Tag::ExtraSamples, Tag::Make, Tag::Model, Tag::IccProfile] {
            assert!(d.find_tag(t).expect("readable").is_none(), "{t:?}");
        }
    }

    #[test]
    fn the_bytes_do_not_depend_on_the_threads() {
        let mut rng = Rng(9);
        // Four strips.
        let data = samples(&mut rng, 1500 * 3, 800, |x| x as u8);
        let here = encode(&data, 1500, 800, 3, &NONE).expect("written");
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("a pool");
        assert_eq!(pool.install(|| encode(&data, 1500, 800, 3, &NONE)).expect("written"), here);
        assert_eq!(Decoder::new(std::io::Cursor::new(&here)).expect("a TIFF").get_tag_u32_vec(Tag::StripOffsets).expect("tag").len(), 4);
    }

    #[test]
    fn the_example_is_no_larger_than_the_tiff_crates_balanced_deflate() {
        use tiff::encoder::{colortype, compression::DeflateLevel, Compression, Predictor, TiffEncoder};
        let img = image::open(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/building.png")).expect("the example").to_rgb8();
        let (w, h) = img.dimensions();
        let ours = encode(img.as_raw(), w, h, 3, &NONE).expect("written");
        let mut theirs = Vec::new();
        TiffEncoder::new(std::io::Cursor::new(&mut theirs))
            .expect("an encoder")
            .with_compression(Compression::Deflate(DeflateLevel::Balanced))
            .with_predictor(Predictor::Horizontal)
            .write_image::<colortype::RGB8>(w, h, img.as_raw())
            .expect("encoded");
        assert!(ours.len() <= theirs.len(), "{} bytes against {}", ours.len(), theirs.len());
    }

    #[test]
    fn shapes_outside_the_writer_are_declined() {
        assert!(encode(&[0u8; 12], 2, 2, 3, &NONE).is_some());
        assert!(encode(&[0u8; 11], 2, 2, 3, &NONE).is_none());
        assert!(encode(&[0u8; 8], 2, 2, 2, &NONE).is_none());
        assert!(encode(&[0u8; 20], 2, 2, 5, &NONE).is_none());
        assert!(encode::<u8>(&[], 0, 2, 3, &NONE).is_none());
        assert!(encode::<u16>(&[], 2, 0, 1, &NONE).is_none());
    }
}
