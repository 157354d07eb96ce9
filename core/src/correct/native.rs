//! The native CPU correction (issue 18), which CPU adapters take instead of the remap kernel: the
//! source of every output pixel made once per plan ([`SourceMap`], with the kernel's f32
//! arithmetic), then every image sampled at those sources with the plan's filter, rows in
//! parallel, 8-bit bilinear in fixed point and nearest as a gather of picked pixels.

use super::source_map::{SourceMap, Tap};
use super::RemapPlan;
use crate::error::{Error, Result};
use crate::params::Interpolation;

/// A channel value the native correction reads and writes: 8 or 16 bits.
pub trait Sample: Copy + Default + Send + Sync {
    /// The largest value.
    const MAX: f32;
    /// Whether bilinear sampling runs in fixed point ([`Tap`], 12-bit weights in `u32`).
    const FIXED_POINT: bool;
    /// The value as an integer.
    fn to_u32(self) -> u32;
    /// An integer in the range as the value.
    fn from_u32(v: u32) -> Self;
    /// The value as a float, in its own units.
    fn to_f32(self) -> f32;
    /// `v` rounded and clamped to the range.
    fn from_f32(v: f32) -> Self;
    /// The samples as bytes where they are bytes (8 bits: the vector path of the fixed-point
    /// bilinear), `None` otherwise.
    fn as_bytes(_data: &[Self]) -> Option<&[u8]> {
        None
    }
    /// [`as_bytes`](Self::as_bytes) for the output.
    fn as_bytes_mut(_data: &mut [Self]) -> Option<&mut [u8]> {
        None
    }
}

impl Sample for u8 {
    const MAX: f32 = 255.0;
    const FIXED_POINT: bool = true;
    #[inline]
    fn to_u32(self) -> u32 {
        u32::from(self)
    }
    #[inline]
    fn from_u32(v: u32) -> Self {
        v.min(255) as u8
    }
    #[inline]
    fn to_f32(self) -> f32 {
        f32::from(self)
    }
    #[inline]
    fn from_f32(v: f32) -> Self {
        // Half up (the kernel rounds half to even: the two differ only on exact halves); a
        // float-to-int cast, no call to libm.
        (v.clamp(0.0, 255.0) + 0.5) as u8
    }
    fn as_bytes(data: &[Self]) -> Option<&[u8]> {
        Some(data)
    }
    fn as_bytes_mut(data: &mut [Self]) -> Option<&mut [u8]> {
        Some(data)
    }
}

impl Sample for u16 {
    const MAX: f32 = 65535.0;
    const FIXED_POINT: bool = false;
    #[inline]
    fn to_u32(self) -> u32 {
        u32::from(self)
    }
    #[inline]
    fn from_u32(v: u32) -> Self {
        v.min(65535) as u16
    }
    #[inline]
    fn to_f32(self) -> f32 {
        f32::from(self)
    }
    #[inline]
    fn from_f32(v: f32) -> Self {
        (v.clamp(0.0, 65535.0) + 0.5) as u16
    }
}

/// The input pixel that [`Interpolation::Nearest`] copies for a source `sp` of a [`SourceMap`]
/// (inside the input, never NaN): ⌊s + ½⌋ in x and y, as the kernel's nearest branch and the
/// `--export ffmpeg` maps, so that the three pick the same pixel. A source is at most `w − 1`,
/// so the pixel is inside the input.
#[inline]
pub fn nearest(sp: [f32; 2]) -> (usize, usize) {
    // A source is never negative: the cast's truncation is the floor (no call to libm).
    ((sp[0] + 0.5) as usize, (sp[1] + 0.5) as usize)
}

/// Catmull-Rom weights (a = −0.5), as the kernel's `cubic`.
fn cubic_weights(t: f32) -> [f32; 4] {
    let (t2, t3) = (t * t, t * t * t);
    [-0.5 * t3 + t2 - 0.5 * t, 1.5 * t3 - 2.5 * t2 + 1.0, -1.5 * t3 + 2.0 * t2 + 0.5 * t, 0.5 * t3 - 0.5 * t2]
}

fn lanczos3(x: f32) -> f32 {
    if x.abs() >= 3.0 {
        return 0.0;
    }
    let sinc = |x: f32| {
        if x.abs() < 1e-6 {
            1.0
        } else {
            let px = std::f32::consts::PI * x;
            px.sin() / px
        }
    };
    sinc(x) * sinc(x / 3.0)
}

/// The native CPU correction (issue 18) of an interleaved image of `channels` (1–4) channels:
/// every output pixel sampled at its source in `map` with the plan's filter, the kernel's
/// formulas in f32 on the raw values (8-bit bilinear in fixed point instead: the map's taps, made
/// once, with 12-bit weights, as OpenCV's remap does), rows in parallel; a pixel without a source
/// is 0 in every channel, as the kernel's. Within one grey level of the kernel (which works on
/// values scaled to [0, 1] and may round differently), tested against it on lavapipe.
pub fn remap_native<T: Sample>(plan: &RemapPlan, map: &SourceMap, data: &[T], channels: usize) -> Result<Vec<T>> {
    if !holds_input(plan, data.len(), channels) || (map.width, map.height) != (plan.out_size.0 as usize, plan.out_size.1 as usize) {
        return Err(Error::InvalidParameter { name: "image data", value: format!("{} values", data.len()), reason: "must hold the plan's input size times 1 to 4 channels, and the map the plan's" });
    }
    let mut out = crate::limits::try_filled("the corrected image", map.width * map.height * channels, T::default())?;
    remap_channels(plan, map, data, &mut out, channels);
    Ok(out)
}

/// The rows of `map` into `out` (`channels` interleaved channels, 1–4, checked by the caller): one
/// loop per channel count and filter, so that each is compiled for its own case.
fn remap_channels<T: Sample>(plan: &RemapPlan, map: &SourceMap, data: &[T], out: &mut [T], channels: usize) {
    let (iw, ih) = (plan.in_size.0 as usize, plan.in_size.1 as usize);
    match channels {
        1 => remap_rows::<T, 1>(plan.interpolation, iw, ih, map, data, out, Vectors::Widest),
        2 => remap_rows::<T, 2>(plan.interpolation, iw, ih, map, data, out, Vectors::Widest),
        3 => remap_rows::<T, 3>(plan.interpolation, iw, ih, map, data, out, Vectors::Widest),
        _ => remap_rows::<T, 4>(plan.interpolation, iw, ih, map, data, out, Vectors::Widest),
    }
}

/// Whether `len` values are `plan`'s input in 1 to 4 interleaved channels.
fn holds_input(plan: &RemapPlan, len: usize, channels: usize) -> bool {
    (1..=4).contains(&channels) && len == plan.in_size.0 as usize * plan.in_size.1 as usize * channels
}

/// Rows of output a band of [`remap_banded`] maps and fills at a time.
const BAND_ROWS: usize = 16;

/// [`remap_native`] for a plan used once: the sources (and the 8-bit taps) made for a band of
/// [`BAND_ROWS`] output rows at a time and dropped after it, instead of for the whole picture
/// (16 bytes a pixel: 384 MB at 24 megapixels, written and read once); bands in parallel. The same
/// values as [`remap_native`] with [`SourceMap::new`] (each band's sources are that map's rows).
pub fn remap_banded<T: Sample>(plan: &RemapPlan, data: &[T], channels: usize) -> Result<Vec<T>> {
    use rayon::prelude::*;
    let (ow, oh) = (plan.out_size.0 as usize, plan.out_size.1 as usize);
    if !holds_input(plan, data.len(), channels) {
        return Err(Error::InvalidParameter { name: "image data", value: format!("{} values", data.len()), reason: "must hold the plan's input size times 1 to 4 channels" });
    }
    let mut out = crate::limits::try_filled("the corrected image", ow * oh * channels, T::default())?;
    if out.is_empty() {
        return Ok(out);
    }
    let band = BAND_ROWS * ow * channels;
    out.par_chunks_mut(band).enumerate().try_for_each(|(b, chunk)| -> Result<()> {
        let map = SourceMap::rows(plan, b * BAND_ROWS, chunk.len() / (ow * channels))?;
        remap_channels(plan, &map, data, chunk, channels);
        Ok(())
    })?;
    Ok(out)
}

/// Which vector path the 8-bit bilinear may take where the CPU has it: none (the scalar loop),
/// SSE4.1 only, or the widest (AVX2, else SSE4.1). The tests run each against the scalar loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Vectors {
    #[cfg_attr(not(test), allow(dead_code))]
    None,
    #[cfg_attr(not(test), allow(dead_code))]
    Sse41,
    Widest,
}

/// [`remap_native`] for `C` channels: rows in parallel, the filter chosen once per row; `vectors`:
/// the vector path the 8-bit bilinear may take.
fn remap_rows<T: Sample, const C: usize>(filter: Interpolation, iw: usize, ih: usize, map: &SourceMap, data: &[T], out: &mut [T], vectors: Vectors) {
    use rayon::prelude::*;
    let texel = |x: i32, y: i32, k: usize| -> f32 {
        let xc = x.clamp(0, iw as i32 - 1) as usize;
        let yc = y.clamp(0, ih as i32 - 1) as usize;
        data[(yc * iw + xc) * C + k].to_f32()
    };
    let stride = iw * C;
    let mix = |p: f32, q: f32, w: f32| p * (1.0 - w) + q * w;
    let edge = |px: &mut [T], sp: &[f32; 2]| {
        let (x0, y0) = (sp[0] as i32, sp[1] as i32);
        let t = [sp[0] - x0 as f32, sp[1] - y0 as f32];
        for (k, v) in px.iter_mut().enumerate() {
            let (a, b, c, d) = (texel(x0, y0, k), texel(x0 + 1, y0, k), texel(x0, y0 + 1, k), texel(x0 + 1, y0 + 1, k));
            *v = T::from_f32(mix(mix(a, b, t[0]), mix(c, d, t[0]), t[1]));
        }
    };
    // (The tables are made only for the filter and depth that use them.)
    let picks = if filter == Interpolation::Nearest { map.picks() } else { None };
    if let Some(picks) = picks {
        // Nearest: a gather of the picked pixels, made once per map.
        let width = map.width.max(1);
        out.par_chunks_mut(width * C).zip(picks.par_chunks(width)).for_each(|(row, picks)| {
            for (px, &pick) in row.chunks_exact_mut(C).zip(picks) {
                if pick != Tap::NONE {
                    let base = pick as usize * C;
                    px.copy_from_slice(&data[base..base + C]);
                }
            }
        });
        return;
    }
    let taps = if filter == Interpolation::Bilinear && T::FIXED_POINT { map.taps() } else { None };
    if let Some(taps) = taps {
        // 8 bits: the fixed-point taps, no float in the loop (within one level of the floats).
        // 255 · 2^24 + 2^23 < 2^32: the sums of 12-bit weights fit a u32.
        let (bits, one, half) = (Tap::BITS, 1u32 << Tap::BITS, 1u32 << (2 * Tap::BITS - 1));
        let width = map.width.max(1);
        let pixel = |px: &mut [T], tap: &Tap, sp: &[f32; 2]| match tap.offset {
            Tap::NONE => {}
            Tap::EDGE => edge(px, sp),
            offset => {
                let base = offset as usize * C;
                let (top, bottom) = (&data[base..base + 2 * C], &data[base + stride..base + stride + 2 * C]);
                let (wx, wy) = (u32::from(tap.wx), u32::from(tap.wy));
                let (vx, vy) = (one - wx, one - wy);
                for k in 0..C {
                    let (a, b) = (top[k].to_u32(), top[C + k].to_u32());
                    let (c, d) = (bottom[k].to_u32(), bottom[C + k].to_u32());
                    let (upper, lower) = (a * vx + b * wx, c * vx + d * wx);
                    px[k] = T::from_u32((upper * vy + lower * wy + half) >> (2 * bits));
                }
            }
        };
        out.par_chunks_mut(width * C).zip(taps.par_chunks(width)).zip(map.source.par_chunks(width)).for_each(|((row, taps), sources)| {
            // The same integers in AVX2 or SSE4.1 vectors where the CPU has them; the pixels they
            // leave (no source, over the edge, at the end of the input) by the scalar code.
            let left = match (vectors, T::as_bytes(data), T::as_bytes_mut(row)) {
                (Vectors::None, _, _) => None,
                (v, Some(bytes), Some(out)) => bilinear_row_vector::<C>(out, taps, bytes, stride, v == Vectors::Widest),
                _ => None,
            };
            if let Some(left) = left {
                if left {
                    for ((px, tap), sp) in row.chunks_exact_mut(C).zip(taps).zip(sources) {
                        if tap.offset == Tap::EDGE || (tap.offset != Tap::NONE && !vector_reads(tap.offset as usize * C, stride, data.len())) {
                            pixel(px, tap, sp);
                        }
                    }
                }
            } else {
                for ((px, tap), sp) in row.chunks_exact_mut(C).zip(taps).zip(sources) {
                    pixel(px, tap, sp);
                }
            }
        });
        return;
    }
    out.par_chunks_mut((map.width * C).max(1)).zip(map.source.par_chunks(map.width.max(1))).for_each(|(row, sources)| {
        let pixels = row.chunks_exact_mut(C).zip(sources).filter(|(_, sp)| !sp[0].is_nan());
        // A source is never negative (`SourceMap`): truncation is the floor.
        let split = |sp: &[f32; 2]| {
            let (x0, y0) = (sp[0] as i32, sp[1] as i32);
            (x0, y0, [sp[0] - x0 as f32, sp[1] - y0 as f32])
        };
        match filter {
            Interpolation::Bilinear => {
                for (px, sp) in pixels {
                    let (x0, y0, t) = split(sp);
                    if (x0 as usize) + 1 < iw && (y0 as usize) + 1 < ih {
                        // The whole 2×2 neighbourhood inside: no clamping.
                        let base = y0 as usize * stride + x0 as usize * C;
                        let (top, bottom) = (&data[base..base + 2 * C], &data[base + stride..base + stride + 2 * C]);
                        for k in 0..C {
                            let upper = mix(top[k].to_f32(), top[C + k].to_f32(), t[0]);
                            let lower = mix(bottom[k].to_f32(), bottom[C + k].to_f32(), t[0]);
                            px[k] = T::from_f32(mix(upper, lower, t[1]));
                        }
                    } else {
                        edge(px, sp);
                    }
                }
            }
            Interpolation::Nearest => {
                for (px, sp) in pixels {
                    let (x, y) = nearest(*sp);
                    let base = y * stride + x * C;
                    px.copy_from_slice(&data[base..base + C]);
                }
            }
            Interpolation::Bicubic => {
                for (px, sp) in pixels {
                    let (x0, y0, t) = split(sp);
                    let (wx, wy) = (cubic_weights(t[0]), cubic_weights(t[1]));
                    for (k, v) in px.iter_mut().enumerate() {
                        let mut acc = 0.0;
                        for (j, wyj) in wy.iter().enumerate() {
                            let mut r = 0.0;
                            for (i, wxi) in wx.iter().enumerate() {
                                r += wxi * texel(x0 - 1 + i as i32, y0 - 1 + j as i32, k);
                            }
                            acc += wyj * r;
                        }
                        *v = T::from_f32(acc);
                    }
                }
            }
            Interpolation::Lanczos3 => {
                for (px, sp) in pixels {
                    let (x0, y0, t) = split(sp);
                    let wx: [f32; 6] = std::array::from_fn(|i| lanczos3(i as f32 - 2.0 - t[0]));
                    let wy: [f32; 6] = std::array::from_fn(|j| lanczos3(j as f32 - 2.0 - t[1]));
                    for (k, v) in px.iter_mut().enumerate() {
                        let (mut acc, mut wsum) = (0.0, 0.0);
                        for (j, wyj) in wy.iter().enumerate() {
                            for (i, wxi) in wx.iter().enumerate() {
                                let w = wyj * wxi;
                                acc += w * texel(x0 + i as i32 - 2, y0 + j as i32 - 2, k);
                                wsum += w;
                            }
                        }
                        *v = T::from_f32(acc / wsum);
                    }
                }
            }
        }
    });
}

/// One row of the 8-bit fixed-point bilinear in SSE4.1 vectors, the scalar loop's integers
/// exactly: a pixel's channels in four 32-bit lanes, the upper and lower rows' a·(1 − wx) + b·wx
/// as one `pmaddwd` each, then (upper·(1 − wy) + lower·wy + ½) >> 24 (with `wide`, two pixels at
/// a time in AVX2 vectors where the CPU has them). Fills the pixels whose 2×2 neighbourhood is
/// inside the input and whose eight bytes from each of its rows can be read, and says whether it
/// left any pixel with a source to the scalar code (over the edge, or at the input's end); `None`
/// (nothing filled) where the CPU lacks the instructions.
fn bilinear_row_vector<const C: usize>(row: &mut [u8], taps: &[Tap], data: &[u8], stride: usize, wide: bool) -> Option<bool> {
    #[cfg(target_arch = "x86_64")]
    if wide && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: as below, with AVX2.
        return Some(unsafe { bilinear_row_avx2::<C>(row, taps, data, stride) });
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("sse4.1") && std::arch::is_x86_feature_detected!("ssse3") {
        // SAFETY: the CPU has the instructions the function is compiled with; every read is of 8
        // bytes at an offset checked against the input's length.
        return Some(unsafe { bilinear_row_sse41::<C>(row, taps, data, stride) });
    }
    let _ = (row, taps, data, stride, wide);
    None
}

/// Whether the vector path can read eight bytes from each of the two input rows of a pixel whose
/// neighbourhood starts at `base`, in an input of `len` bytes and rows of `stride`.
#[inline]
fn vector_reads(base: usize, stride: usize, len: usize) -> bool {
    base + stride + 8 <= len
}

/// The `pshufb` mask of the vector bilinear: bytes [a0 … aC−1 b0 … bC−1] of one input row (a
/// pixel and its right neighbour) to the 16-bit pairs (a_k, b_k), k < C, the other lanes zero.
#[cfg(target_arch = "x86_64")]
fn pair_mask<const C: usize>() -> [i8; 16] {
    let mut mask = [-128i8; 16];
    for k in 0..C {
        mask[4 * k] = k as i8;
        mask[4 * k + 2] = (C + k) as i8;
    }
    mask
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "ssse3,sse4.1")]
unsafe fn bilinear_row_sse41<const C: usize>(row: &mut [u8], taps: &[Tap], data: &[u8], stride: usize) -> bool {
    use std::arch::x86_64::*;
    let mask = pair_mask::<C>();
    let mask = _mm_loadu_si128(mask.as_ptr().cast());
    let half = _mm_set1_epi32(1 << (2 * Tap::BITS - 1));
    let one = 1u32 << Tap::BITS;
    let zero = _mm_setzero_si128();
    let mut left = false;
    for (px, tap) in row.chunks_exact_mut(C).zip(taps) {
        if tap.offset >= Tap::EDGE {
            left |= tap.offset == Tap::EDGE;
            continue;
        }
        let base = tap.offset as usize * C;
        if !vector_reads(base, stride, data.len()) {
            left = true;
            continue;
        }
        let (wx, wy) = (u32::from(tap.wx), u32::from(tap.wy));
        let weights = _mm_set1_epi32(((wx << 16) | (one - wx)) as i32);
        let top = _mm_shuffle_epi8(_mm_loadl_epi64(data.as_ptr().add(base).cast()), mask);
        let bottom = _mm_shuffle_epi8(_mm_loadl_epi64(data.as_ptr().add(base + stride).cast()), mask);
        let upper = _mm_madd_epi16(top, weights);
        let lower = _mm_madd_epi16(bottom, weights);
        let sum = _mm_add_epi32(_mm_add_epi32(_mm_mullo_epi32(upper, _mm_set1_epi32((one - wy) as i32)), _mm_mullo_epi32(lower, _mm_set1_epi32(wy as i32))), half);
        let v = _mm_srli_epi32(sum, 2 * Tap::BITS as i32);
        let bytes = _mm_packus_epi16(_mm_packus_epi32(v, zero), zero);
        let word = (_mm_cvtsi128_si32(bytes) as u32).to_le_bytes();
        px.copy_from_slice(&word[..C]);
    }
    left
}

/// [`bilinear_row_sse41`] two pixels at a time in AVX2 vectors (a pixel in each 128-bit half),
/// the same integers: the pair's taps loaded as one vector and their weights spread to the halves
/// by one permutation each; a pixel whose pair cannot be read whole goes by the SSE4.1 path.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn bilinear_row_avx2<const C: usize>(row: &mut [u8], taps: &[Tap], data: &[u8], stride: usize) -> bool {
    use std::arch::x86_64::*;
    let mask = pair_mask::<C>();
    let mask = _mm256_broadcastsi128_si256(_mm_loadu_si128(mask.as_ptr().cast()));
    let half = _mm256_set1_epi32(1 << (2 * Tap::BITS - 1));
    let one = _mm_set1_epi32(1 << Tap::BITS);
    let low16 = _mm_set1_epi32(0xffff);
    // Dword 1 (the first tap's weights) to the lower half, dword 3 to the upper.
    let spread = _mm256_setr_epi32(1, 1, 1, 1, 3, 3, 3, 3);
    let zero = _mm256_setzero_si256();
    let n = taps.len().min(row.len() / C);
    let readable = |t: &Tap| t.offset < Tap::EDGE && vector_reads(t.offset as usize * C, stride, data.len());
    let mut left = false;
    let mut i = 0;
    while i < n {
        if i + 1 < n && readable(&taps[i]) && readable(&taps[i + 1]) {
            let (b0, b1) = (taps[i].offset as usize * C, taps[i + 1].offset as usize * C);
            let p = data.as_ptr();
            let top = _mm256_inserti128_si256::<1>(_mm256_castsi128_si256(_mm_loadl_epi64(p.add(b0).cast())), _mm_loadl_epi64(p.add(b1).cast()));
            let bottom = _mm256_inserti128_si256::<1>(_mm256_castsi128_si256(_mm_loadl_epi64(p.add(b0 + stride).cast())), _mm_loadl_epi64(p.add(b1 + stride).cast()));
            let (top, bottom) = (_mm256_shuffle_epi8(top, mask), _mm256_shuffle_epi8(bottom, mask));
            // The two taps as dwords [offset, wx | wy << 16, offset, wx | wy << 16].
            let t = _mm_loadu_si128(taps.as_ptr().add(i).cast());
            let wx = _mm_and_si128(t, low16);
            let wy = _mm_srli_epi32::<16>(t);
            let xw = _mm256_permutevar8x32_epi32(_mm256_castsi128_si256(_mm_or_si128(_mm_slli_epi32::<16>(wx), _mm_sub_epi32(one, wx))), spread);
            let upper = _mm256_madd_epi16(top, xw);
            let lower = _mm256_madd_epi16(bottom, xw);
            let vy = _mm256_permutevar8x32_epi32(_mm256_castsi128_si256(_mm_sub_epi32(one, wy)), spread);
            let wy = _mm256_permutevar8x32_epi32(_mm256_castsi128_si256(wy), spread);
            let sum = _mm256_add_epi32(_mm256_add_epi32(_mm256_mullo_epi32(upper, vy), _mm256_mullo_epi32(lower, wy)), half);
            let v = _mm256_srli_epi32::<{ 2 * Tap::BITS as i32 }>(sum);
            let bytes = _mm256_packus_epi16(_mm256_packus_epi32(v, zero), zero);
            let first = (_mm256_cvtsi256_si32(bytes) as u32).to_le_bytes();
            let second = (_mm256_extract_epi32::<4>(bytes) as u32).to_le_bytes();
            // The first pixel as four bytes (its spare byte, where C < 4, is the second pixel's,
            // written next), but one byte where C = 1; the second exactly.
            let at = i * C;
            if C >= 2 {
                row[at..at + 4].copy_from_slice(&first);
            } else {
                row[at] = first[0];
            }
            row[at + C..at + 2 * C].copy_from_slice(&second[..C]);
            i += 2;
        } else {
            // One pixel by the SSE4.1 path (which also skips and reports what it leaves).
            left |= bilinear_row_sse41::<C>(&mut row[i * C..(i + 1) * C], &taps[i..i + 1], data, stride);
            i += 1;
        }
    }
    left
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{DistortionModel, ModelKind};
    use crate::params::{CorrectParams, Framing};

    /// The 8-bit bilinear of `data` (`c` channels, `iw`×`ih`) at `map`'s sources, by the vector
    /// path and by the scalar loop.
    fn vector_and_scalar(c: usize, map: &SourceMap, data: &[u8], iw: usize, ih: usize) -> ([Vec<u8>; 2], Vec<u8>) {
        fn run<const C: usize>(map: &SourceMap, data: &[u8], iw: usize, ih: usize, vectors: Vectors) -> Vec<u8> {
            // Unmapped pixels keep what was there: a pattern, so that a stray write is seen.
            let mut out: Vec<u8> = (0..map.width * map.height * C).map(|i| (i * 7 + 3) as u8).collect();
            remap_rows::<u8, C>(Interpolation::Bilinear, iw, ih, map, data, &mut out, vectors);
            out
        }
        let both = |f: fn(&SourceMap, &[u8], usize, usize, Vectors) -> Vec<u8>| {
            ([f(map, data, iw, ih, Vectors::Sse41), f(map, data, iw, ih, Vectors::Widest)], f(map, data, iw, ih, Vectors::None))
        };
        match c {
            1 => both(run::<1>),
            2 => both(run::<2>),
            3 => both(run::<3>),
            _ => both(run::<4>),
        }
    }

    /// The banded correction of a plan used once gives the whole map's values exactly: every
    /// filter, 8 and 16 bits, 1 to 4 channels, heights that are and are not a multiple of the band.
    #[test]
    fn the_banded_correction_equals_the_whole_map() {
        let mut next = crate::testing::xorshift(11);
        for (w, h) in [(97u32, 61u32), (40, 2 * BAND_ROWS as u32), (33, 1)] {
            let model = DistortionModel::from_normalized(ModelKind::Division, 0.8, 0.1, 0.45 * f64::from(w), 0.55 * f64::from(h), w, h);
            for interpolation in [Interpolation::Bilinear, Interpolation::Nearest, Interpolation::Bicubic, Interpolation::Lanczos3] {
                for framing in [Framing::Authors, Framing::Fit] {
                    let mut params = CorrectParams::default();
                    params.framing = framing;
                    params.interpolation = interpolation;
                    let plan = RemapPlan::new(&model, w, h, &params).unwrap();
                    let map = SourceMap::new(&plan).unwrap();
                    for c in 1..=4usize {
                        let bytes: Vec<u8> = (0..(w * h) as usize * c).map(|_| (next() >> 24) as u8).collect();
                        let whole = remap_native(&plan, &map, &bytes, c).unwrap();
                        assert!(h == 1 || whole.iter().any(|&v| v != 0));
                        assert_eq!(remap_banded(&plan, &bytes, c).unwrap(), whole, "{w}x{h}, {interpolation:?}, {framing:?}, {c} channels, 8 bits");
                        let words: Vec<u16> = (0..(w * h) as usize * c).map(|_| (next() >> 16) as u16).collect();
                        assert_eq!(remap_banded(&plan, &words, c).unwrap(), remap_native(&plan, &map, &words, c).unwrap(), "{w}x{h}, {interpolation:?}, {c} channels, 16 bits");
                    }
                    assert!(remap_banded(&plan, &[0u8; 5], 1).is_err() && remap_banded(&plan, &vec![0u8; (w * h) as usize * 5], 5).is_err());
                }
            }
        }
    }

    /// The vector path of the 8-bit bilinear gives the scalar loop's bytes exactly, for 1 to 4
    /// channels and every framing, on an odd-sized input whose last rows and columns (where the
    /// vector path may not read eight bytes) and unmapped or edge pixels are all present.
    #[test]
    fn the_vector_bilinear_equals_the_scalar_loop() {
        let (w, h) = (97u32, 61u32);
        #[cfg(target_arch = "x86_64")]
        assert!(bilinear_row_vector::<3>(&mut [0u8; 3], &[Tap { offset: Tap::NONE, wx: 0, wy: 0 }], &[0u8; 16], 4, false).is_some(), "the test machine runs the vector path");
        #[cfg(target_arch = "x86_64")]
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("no AVX2 here: its path is the SSE4.1 path, tested as such");
        }
        let mut seed = crate::testing::xorshift(7);
        let mut byte = || (seed() >> 24) as u8;
        let (mut edges, mut ends) = (0, 0);
        for (p1, p2) in [(0.6, 0.1), (-0.2, 0.0), (2.5, 0.4)] {
            let model = DistortionModel::from_normalized(ModelKind::Division, p1, p2, 50.3, 29.1, w, h);
            for framing in [Framing::Same, Framing::Authors, Framing::Fit] {
                let mut params = CorrectParams::default();
                params.framing = framing;
                let plan = RemapPlan::new(&model, w, h, &params).unwrap();
                let map = SourceMap::new(&plan).unwrap();
                for c in 1..=4usize {
                    let data: Vec<u8> = (0..(w * h) as usize * c).map(|_| byte()).collect();
                    let ([sse, widest], plain) = vector_and_scalar(c, &map, &data, w as usize, h as usize);
                    assert!(plain.iter().any(|&v| v != 0));
                    assert_eq!(sse, plain, "SSE4.1, {c} channels, p1 {p1}, {framing:?}");
                    assert_eq!(widest, plain, "AVX2, {c} channels, p1 {p1}, {framing:?}");
                }
                let taps = map.taps().unwrap();
                edges += taps.iter().filter(|t| t.offset == Tap::EDGE).count();
                ends += taps.iter().filter(|t| t.offset < Tap::EDGE && t.offset as usize + w as usize + 8 > (w * h) as usize).count();
            }
        }
        // And a map of random sources, some without a source and some on the last row or column
        // (a neighbourhood over the edge, which the float code samples).
        let (iw, ih, ow, oh) = (37usize, 23usize, 41usize, 29usize);
        let mut unit = || f32::from(byte()) / 255.0;
        let source: Vec<[f32; 2]> = (0..ow * oh)
            .map(|i| match i % 10 {
                0 => [f32::NAN; 2],
                1 => [(iw - 1) as f32, unit() * (ih - 1) as f32],
                2 => [unit() * (iw - 1) as f32, (ih - 1) as f32],
                _ => [unit() * (iw - 1) as f32, unit() * (ih - 1) as f32],
            })
            .collect();
        let map = SourceMap { width: ow, height: oh, source, in_size: (iw, ih), taps: std::sync::OnceLock::new(), picks: std::sync::OnceLock::new() };
        for c in 1..=4usize {
            let data: Vec<u8> = (0..iw * ih * c).map(|_| byte()).collect();
            let ([sse, widest], plain) = vector_and_scalar(c, &map, &data, iw, ih);
            assert_eq!(sse, plain, "SSE4.1, random sources, {c} channels");
            assert_eq!(widest, plain, "AVX2, random sources, {c} channels");
        }
        let taps = map.taps().unwrap();
        edges += taps.iter().filter(|t| t.offset == Tap::EDGE).count();
        // The scalar code's share was exercised: pixels over the edge, and pixels near the end of
        // the input (for one channel, where eight bytes cannot be read from the lower row).
        assert!(edges > 0 && ends > 0, "{edges} edge and {ends} end pixels");
    }
}
