//! The JPEG writer of the common image: 8-bit grey or RGB, baseline sequential (ITU-T T.81), one
//! scan, the colour as YCbCr without subsampling (4:4:4, what the image crate's encoder wrote
//! before), the quantisation tables of T.81 Annex K.1 scaled by the IJG's quality formula (the
//! same tables the image crate wrote for the same `--quality`), and Huffman tables made for each
//! picture (Annex K.2), with the EXIF block (APP1) and the ICC profile (APP2, in chunks) after the
//! JFIF header.
//!
//! Why: a batch of JPEG photographs spent most of its CPU encoding them (20–30 ms an image of the
//! example by the image crate's encoder, against 6–7 ms decoding and 3–4 ms correcting), and
//! `apply` took twice the CPU of a Python loop around OpenCV. Here the samples are converted to
//! 8-bit YCbCr as libjpeg converts them (rounded), the forward DCT (Arai, Agui and Nakajima's
//! factorisation in `f32`, its scale folded into the quantiser) and the quantiser work on eight
//! lanes at once (AVX2's registers where the CPU has them; the same operations in the same order
//! without, so the same bytes on every CPU), the coefficients are coded from a mask of the nonzero
//! ones, and the symbols of the whole picture are kept (4 bytes each) to be coded once their
//! tables are made. On six pictures: 0.12–0.23× the image crate's time, 0.70–0.99× its size, and
//! its PSNR or better (criterion's `jpeg` group; benches/README.md, stop 45).

/// The luminance quantisation table of T.81 Annex K.1 (Table K.1), in natural (row-major) order.
const LUMA_QUANT: [u16; 64] = [
    16, 11, 10, 16, 24, 40, 51, 61, //
    12, 12, 14, 19, 26, 58, 60, 55, //
    14, 13, 16, 24, 40, 57, 69, 56, //
    14, 17, 22, 29, 51, 87, 80, 62, //
    18, 22, 37, 56, 68, 109, 103, 77, //
    24, 35, 55, 64, 81, 104, 113, 92, //
    49, 64, 78, 87, 103, 121, 120, 101, //
    72, 92, 95, 98, 112, 100, 103, 99,
];

/// The chrominance quantisation table of T.81 Annex K.1 (Table K.2), in natural order.
const CHROMA_QUANT: [u16; 64] = [
    17, 18, 24, 47, 99, 99, 99, 99, //
    18, 21, 26, 66, 99, 99, 99, 99, //
    24, 26, 56, 99, 99, 99, 99, 99, //
    47, 66, 99, 99, 99, 99, 99, 99, //
    99, 99, 99, 99, 99, 99, 99, 99, //
    99, 99, 99, 99, 99, 99, 99, 99, //
    99, 99, 99, 99, 99, 99, 99, 99, //
    99, 99, 99, 99, 99, 99, 99, 99,
];

/// The natural (row-major) index of each coefficient in zig-zag order (T.81 Figure A.6): the
/// anti-diagonals in turn, up the odd ones and down the even ones.
const ZIGZAG: [u8; 64] = zigzag();

const fn zigzag() -> [u8; 64] {
    let mut order = [0u8; 64];
    let mut k = 0;
    let mut s = 0;
    while s < 15 {
        // The anti-diagonal row + column = s, from its top row down (odd s) or from its bottom up.
        let lo = if s > 7 { s - 7 } else { 0 };
        let hi = if s < 7 { s } else { 7 };
        let mut i = 0;
        while i <= hi - lo {
            let row = if s % 2 == 1 { lo + i } else { hi - i };
            order[k] = (row * 8 + (s - row)) as u8;
            k += 1;
            i += 1;
        }
        s += 1;
    }
    order
}

/// A quantisation table at `quality` (1–100) by the IJG's formula: the Annex K table scaled by
/// 5000 / quality below 50, by 200 − 2 quality from 50, rounded, within 1 … 255 (baseline).
fn scaled_table(base: &[u16; 64], quality: u8) -> [u16; 64] {
    let q = u32::from(quality.clamp(1, 100));
    let scale = if q < 50 { 5000 / q } else { 200 - 2 * q };
    base.map(|b| ((u32::from(b) * scale + 50) / 100).clamp(1, 255) as u16)
}

/// The AAN DCT's output scale of frequency `k`: cos(kπ/16)·√2, 1 for k = 0.
fn aan_scale(k: usize) -> f64 {
    if k == 0 {
        1.0
    } else {
        (k as f64 * std::f64::consts::PI / 16.0).cos() * std::f64::consts::SQRT_2
    }
}

/// What multiplies the AAN DCT's output to give the quantised coefficient: 1 / (8 · scale(u) ·
/// scale(v) · Q(u, v)), laid out as [`fdct`] leaves its output (horizontal frequency major).
fn reciprocals(table: &[u16; 64]) -> [f32; 64] {
    let mut r = [0f32; 64];
    for v in 0..8 {
        for u in 0..8 {
            r[v * 8 + u] = (1.0 / (8.0 * aan_scale(u) * aan_scale(v) * f64::from(table[u * 8 + v]))) as f32;
        }
    }
    r
}

/// One block of eight rows of eight lanes.
type Block = [[f32; 8]; 8];

/// The 1-D DCT of Arai, Agui and Nakajima of eight values `$d[0..8]` of any type, with `$add`,
/// `$sub` and `$mul` (by an `f32` constant): frequency k is element k of the result, scaled (two
/// passes give T.81's coefficient F(u, v) times 8 · [`aan_scale`] (u) · [`aan_scale`] (v)). One
/// formula for the plain code's rows of lanes and AVX2's registers: the same operations in the
/// same order, so the same bits.
macro_rules! aan {
    ($d:expr, $add:expr, $sub:expr, $mul:expr) => {{
        let d = $d;
        let (add, sub, mul) = ($add, $sub, $mul);
        let t0 = add(d[0], d[7]);
        let t7 = sub(d[0], d[7]);
        let t1 = add(d[1], d[6]);
        let t6 = sub(d[1], d[6]);
        let t2 = add(d[2], d[5]);
        let t5 = sub(d[2], d[5]);
        let t3 = add(d[3], d[4]);
        let t4 = sub(d[3], d[4]);
        // The even frequencies.
        let t10 = add(t0, t3);
        let t13 = sub(t0, t3);
        let t11 = add(t1, t2);
        let t12 = sub(t1, t2);
        let z1 = mul(add(t12, t13), std::f32::consts::FRAC_1_SQRT_2);
        // The odd ones.
        let s10 = add(t4, t5);
        let s11 = add(t5, t6);
        let s12 = add(t6, t7);
        let z5 = mul(sub(s10, s12), 0.382_683_43);
        let z2 = add(mul(s10, 0.541_196_1), z5);
        let z4 = add(mul(s12, 1.306_563), z5);
        let z3 = mul(s11, std::f32::consts::FRAC_1_SQRT_2);
        let z11 = add(t7, z3);
        let z13 = sub(t7, z3);
        [add(t10, t11), add(z11, z4), add(t13, z1), sub(z13, z2), sub(t10, t11), add(z13, z2), sub(t13, z1), sub(z11, z4)]
    }};
}

/// [`aan!`] of the eight rows of `d`, lane by lane: row k of the output is frequency k of each
/// lane's eight inputs.
#[inline(always)]
fn aan_columns(d: &Block) -> Block {
    let add = |a: [f32; 8], b: [f32; 8]| -> [f32; 8] { std::array::from_fn(|i| a[i] + b[i]) };
    let sub = |a: [f32; 8], b: [f32; 8]| -> [f32; 8] { std::array::from_fn(|i| a[i] - b[i]) };
    let mul = |a: [f32; 8], c: f32| -> [f32; 8] { a.map(|x| x * c) };
    aan!(d, add, sub, mul)
}

#[inline(always)]
fn transpose(b: &Block) -> Block {
    let mut t = [[0f32; 8]; 8];
    for (r, row) in b.iter().enumerate() {
        for (c, &x) in row.iter().enumerate() {
            t[c][r] = x;
        }
    }
    t
}

/// The 2-D forward DCT (scaled) of a block of level-shifted samples (rows y, lanes x): element
/// [v][u] of the output is vertical frequency u, horizontal frequency v.
#[inline(always)]
fn fdct(samples: &Block) -> Block {
    aan_columns(&transpose(&aan_columns(samples)))
}

/// The symbols of the entropy-coded data, four bytes each: the extra bits (bits 0–15), the
/// Huffman symbol (16–23) and its table (24–25: 0 the luminance DC, 1 its AC, 2 the chrominance
/// DC, 3 its AC). The number of extra bits is the symbol's (DC) or its low four bits (AC).
struct Symbols {
    codes: Vec<u32>,
    counts: [[u32; 256]; 4],
}

/// The number of bits of |v| (T.81 F.1.2.1: the size category).
#[inline(always)]
fn category(v: i32) -> u32 {
    32 - v.unsigned_abs().leading_zeros()
}

/// The extra bits of `v` in category `s`: v itself if positive, v − 1 in s bits if negative.
#[inline(always)]
fn extra(v: i32, s: u32) -> u32 {
    let m = (v >> 31) as u32; // all ones if negative
    ((v as u32).wrapping_add(m)) & ((1u32 << s) - 1)
}

impl Symbols {
    /// The symbols of one block: its quantised coefficients `q` (in [`fdct`]'s layout) and the
    /// mask of the nonzero AC ones in zig-zag order (bit k for position k), its DC difference
    /// from `predictor` (then updated), with the tables `dc` and `dc + 1`.
    #[inline(always)]
    fn block(&mut self, q: &[i32; 64], mut mask: u64, predictor: &mut i32, dc: usize) {
        // At most 1 + 63 + 3 + 1 symbols a block (three runs of 16 zeros at most before a
        // coefficient, as 63 = 3 · 16 + 15), gathered here and appended at once.
        let mut out = [0u32; 68];
        let mut n = 0;
        let mut emit = |counts: &mut [[u32; 256]; 4], table: usize, symbol: u32, bits: u32| {
            counts[table][symbol as usize] += 1;
            out[n] = ((table as u32) << 24) | (symbol << 16) | bits;
            n += 1;
        };
        let diff = q[0] - *predictor;
        *predictor = q[0];
        let s = category(diff);
        emit(&mut self.counts, dc, s, extra(diff, s));
        let mut last = 0u32; // the zig-zag position of the last coefficient coded
        while mask != 0 {
            let k = mask.trailing_zeros();
            mask &= mask - 1;
            let mut run = k - last - 1;
            while run >= 16 {
                emit(&mut self.counts, dc + 1, 0xF0, 0);
                run -= 16;
            }
            let v = q[usize::from(TRANSPOSED_ZIGZAG[k as usize] & 63)];
            let s = category(v);
            emit(&mut self.counts, dc + 1, (run << 4) | s, extra(v, s));
            last = k;
        }
        if last < 63 {
            emit(&mut self.counts, dc + 1, 0x00, 0);
        }
        self.codes.extend_from_slice(&out[..n]);
    }
}

/// [`ZIGZAG`] into [`fdct`]'s layout (horizontal frequency major).
const TRANSPOSED_ZIGZAG: [u8; 64] = {
    let mut t = [0u8; 64];
    let mut k = 0;
    while k < 64 {
        let n = ZIGZAG[k];
        t[k] = (n % 8) * 8 + n / 8;
        k += 1;
    }
    t
};

/// For row v of [`fdct`]'s layout and the byte of its nonzero coefficients (bit u for vertical
/// frequency u), those bits at their zig-zag positions: a block's mask in zig-zag order is eight
/// lookups, not 64 coefficients moved into that order.
static ZIGZAG_BITS: [[u64; 256]; 8] = {
    let mut position = [0u8; 64]; // the zig-zag position of each place of fdct's layout
    let mut k = 0;
    while k < 64 {
        position[TRANSPOSED_ZIGZAG[k] as usize] = k as u8;
        k += 1;
    }
    let mut t = [[0u64; 256]; 8];
    let mut v = 0;
    while v < 8 {
        let mut byte = 0;
        while byte < 256 {
            let mut bits = 0u64;
            let mut u = 0;
            while u < 8 {
                if byte >> u & 1 == 1 {
                    bits |= 1 << position[v * 8 + u];
                }
                u += 1;
            }
            t[v][byte] = bits;
            byte += 1;
        }
        v += 1;
    }
    t
};

/// The mask of the nonzero AC coefficients in zig-zag order from the bytes of the nonzero ones
/// of each row of [`fdct`]'s layout.
#[inline(always)]
fn zigzag_mask(rows: [u8; 8]) -> u64 {
    let mut mask = 0;
    for (v, &byte) in rows.iter().enumerate() {
        mask |= ZIGZAG_BITS[v][usize::from(byte)];
    }
    mask & !1
}

/// The quantised coefficients of the block at column `x0` of the eight rows of `plane`
/// (`padded` samples a row) in [`fdct`]'s layout, and the mask of the nonzero AC ones in zig-zag
/// order: the DCT's
/// output times the reciprocals, rounded to the nearest (ties to even), within ±1023 (baseline's
/// AC sizes; the DC of an 8-bit block is within −1024 … 1016, and −1024, all black at quality
/// 100, decodes as −1023 does).
#[inline(always)]
fn quantise(plane: &[f32], padded: usize, x0: usize, recip: &[f32; 64]) -> ([i32; 64], u64) {
    let mut block = [[0f32; 8]; 8];
    for (r, row) in block.iter_mut().enumerate() {
        row.copy_from_slice(&plane[r * padded + x0..r * padded + x0 + 8]);
    }
    let f = fdct(&block);
    let flat = f.as_flattened();
    let mut q = [0i32; 64];
    for i in 0..64 {
        q[i] = (flat[i] * recip[i]).round_ties_even().clamp(-1023.0, 1023.0) as i32;
    }
    let mut rows = [0u8; 8];
    for (i, &c) in q.iter().enumerate() {
        rows[i / 8] |= u8::from(c != 0) << (i % 8);
    }
    (q, zigzag_mask(rows))
}

/// [`quantise`] in AVX2's registers: the same operations in the same order, the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn quantise_avx2(plane: &[f32], padded: usize, x0: usize, recip: &[f32; 64]) -> ([i32; 64], u64) {
    use std::arch::x86_64::*;
    let rows: [__m256; 8] = std::array::from_fn(|r| {
        let row: &[f32; 8] = plane[r * padded + x0..r * padded + x0 + 8].try_into().unwrap_or(&[0.0; 8]);
        // SAFETY: eight f32 are read from `row`.
        unsafe { _mm256_loadu_ps(row.as_ptr()) }
    });
    let add = |a, b| _mm256_add_ps(a, b);
    let sub = |a, b| _mm256_sub_ps(a, b);
    let mul = |a, c: f32| _mm256_mul_ps(a, _mm256_set1_ps(c));
    let c: [__m256; 8] = aan!(rows, add, sub, mul);
    // The transpose: pairs of rows interleaved, then quadruples, then the halves exchanged.
    let t = [
        _mm256_unpacklo_ps(c[0], c[1]),
        _mm256_unpackhi_ps(c[0], c[1]),
        _mm256_unpacklo_ps(c[2], c[3]),
        _mm256_unpackhi_ps(c[2], c[3]),
        _mm256_unpacklo_ps(c[4], c[5]),
        _mm256_unpackhi_ps(c[4], c[5]),
        _mm256_unpacklo_ps(c[6], c[7]),
        _mm256_unpackhi_ps(c[6], c[7]),
    ];
    let s = [
        _mm256_shuffle_ps::<0x44>(t[0], t[2]),
        _mm256_shuffle_ps::<0xEE>(t[0], t[2]),
        _mm256_shuffle_ps::<0x44>(t[1], t[3]),
        _mm256_shuffle_ps::<0xEE>(t[1], t[3]),
        _mm256_shuffle_ps::<0x44>(t[4], t[6]),
        _mm256_shuffle_ps::<0xEE>(t[4], t[6]),
        _mm256_shuffle_ps::<0x44>(t[5], t[7]),
        _mm256_shuffle_ps::<0xEE>(t[5], t[7]),
    ];
    let columns = [
        _mm256_permute2f128_ps::<0x20>(s[0], s[4]),
        _mm256_permute2f128_ps::<0x20>(s[1], s[5]),
        _mm256_permute2f128_ps::<0x20>(s[2], s[6]),
        _mm256_permute2f128_ps::<0x20>(s[3], s[7]),
        _mm256_permute2f128_ps::<0x31>(s[0], s[4]),
        _mm256_permute2f128_ps::<0x31>(s[1], s[5]),
        _mm256_permute2f128_ps::<0x31>(s[2], s[6]),
        _mm256_permute2f128_ps::<0x31>(s[3], s[7]),
    ];
    let f: [__m256; 8] = aan!(columns, add, sub, mul);
    let mut q = [0i32; 64];
    let (lo, hi) = (_mm256_set1_ps(-1023.0), _mm256_set1_ps(1023.0));
    for (v, (&fv, out)) in f.iter().zip(q.chunks_exact_mut(8)).enumerate() {
        let r: &[f32; 8] = recip[v * 8..v * 8 + 8].try_into().unwrap_or(&[0.0; 8]);
        // SAFETY: eight f32 are read from `r`, eight i32 written to `out`.
        unsafe {
            let x = _mm256_round_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(_mm256_mul_ps(fv, _mm256_loadu_ps(r.as_ptr())));
            _mm256_storeu_si256(out.as_mut_ptr().cast(), _mm256_cvtps_epi32(_mm256_min_ps(_mm256_max_ps(x, lo), hi)));
        }
    }
    let mut rows = [0u8; 8];
    for (byte, part) in rows.iter_mut().zip(q.chunks_exact(8)) {
        // SAFETY: eight i32 are read from `part`.
        let zero = unsafe { _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(_mm256_loadu_si256(part.as_ptr().cast()), _mm256_setzero_si256()))) };
        *byte = !(zero as u8);
    }
    (q, zigzag_mask(rows))
}

/// The symbols of the whole picture: `channels` (1 or 3) 8-bit samples a pixel, `width` ×
/// `height`, blocks of eight rows by eight columns, the last row and column repeated to fill the
/// picture's last blocks.
fn symbols_of(data: &[u8], width: usize, height: usize, channels: usize, recips: &[[f32; 64]; 2]) -> Option<Symbols> {
    let mut symbols = Symbols { codes: Vec::new(), counts: [[0; 256]; 4] };
    // A photograph at high quality: about one symbol for three samples.
    symbols.codes.try_reserve(data.len() / 3 + 1024).ok()?;
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2.
        return unsafe { symbols_avx2(&mut symbols, data, width, height, channels, recips) }.then_some(symbols);
    }
    symbols_generic(&mut symbols, data, width, height, channels, recips, quantise).then_some(symbols)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn symbols_avx2(symbols: &mut Symbols, data: &[u8], width: usize, height: usize, channels: usize, recips: &[[f32; 64]; 2]) -> bool {
    symbols_generic(symbols, data, width, height, channels, recips, |p, n, x, r| quantise_avx2(p, n, x, r))
}

/// A converted sample rounded to 0 … 255 (to the nearest, ties to even) and level-shifted.
#[inline(always)]
fn sample(x: f32) -> f32 {
    x.round_ties_even().clamp(0.0, 255.0) - 128.0
}

/// [`symbols_of`], by strips of eight rows: each converted to planes (Y or grey, Cb, Cr,
/// level-shifted, the last column repeated to whole blocks), then coded block by block; false
/// where memory for a strip's symbols cannot be reserved.
#[inline(always)]
fn symbols_generic(
    symbols: &mut Symbols,
    data: &[u8],
    width: usize,
    height: usize,
    channels: usize,
    recips: &[[f32; 64]; 2],
    quantise: impl Fn(&[f32], usize, usize, &[f32; 64]) -> ([i32; 64], u64),
) -> bool {
    let padded = width.div_ceil(8) * 8;
    let stride = width * channels;
    let mut planes = vec![vec![0f32; 8 * padded]; channels];
    let mut predictors = [0i32; 3];
    for strip in 0..height.div_ceil(8) {
        // At most 64 symbols a block (see `Symbols::block`).
        if symbols.codes.try_reserve(64 * channels * (padded / 8)).is_err() {
            return false;
        }
        for r in 0..8 {
            // Rows below the picture repeat its last row.
            let y = (strip * 8 + r).min(height - 1);
            let row = &data[y * stride..(y + 1) * stride];
            if channels == 1 {
                let out = &mut planes[0][r * padded..(r + 1) * padded];
                for (o, &p) in out.iter_mut().zip(row) {
                    *o = f32::from(p) - 128.0;
                }
                let last = out[width - 1];
                out[width..].fill(last);
            } else {
                let (yp, rest) = planes.split_at_mut(1);
                let (cbp, crp) = rest.split_at_mut(1);
                let yo = &mut yp[0][r * padded..(r + 1) * padded];
                let cbo = &mut cbp[0][r * padded..(r + 1) * padded];
                let cro = &mut crp[0][r * padded..(r + 1) * padded];
                for (x, p) in row.chunks_exact(3).enumerate() {
                    let (rr, g, b) = (f32::from(p[0]), f32::from(p[1]), f32::from(p[2]));
                    // JFIF's conversion (ITU-R BT.601 full range) to 8-bit samples, rounded (as
                    // libjpeg does: on the example at quality 95 0.38 dB closer to the picture
                    // and 0.7 % smaller than keeping the fractions, which decoders round away),
                    // then level-shifted by 128.
                    yo[x] = sample(0.299 * rr + 0.587 * g + 0.114 * b);
                    cbo[x] = sample(-0.168_736 * rr - 0.331_264 * g + 0.5 * b + 128.0);
                    cro[x] = sample(0.5 * rr - 0.418_688 * g - 0.081_312 * b + 128.0);
                }
                for plane in [yo, cbo, cro] {
                    let last = plane[width - 1];
                    plane[width..].fill(last);
                }
            }
        }
        for bx in 0..padded / 8 {
            for (c, plane) in planes.iter().enumerate() {
                let table = usize::from(c > 0);
                let (q, mask) = quantise(plane, padded, bx * 8, &recips[table]);
                symbols.block(&q, mask, &mut predictors[c], 2 * table);
            }
        }
    }
    true
}

/// A Huffman table of at most 16-bit codes for the symbols counted in `counts` (T.81 Annex K.2):
/// the number of codes of each length (1 … 16) and the symbols by code length. A reserved symbol
/// of count 1 takes the longest code and is left out, so that no code is all ones.
fn huffman_table(counts: &[u32; 256]) -> ([u8; 16], Vec<u8>) {
    // Figure K.1: code sizes by merging the two least frequent (ties: the larger symbol first,
    // which puts the reserved symbol 256 deepest).
    let mut freq = [0u64; 257];
    for (f, &c) in freq.iter_mut().zip(counts) {
        *f = u64::from(c);
    }
    freq[256] = 1;
    let mut size = [0usize; 257];
    let mut others = [usize::MAX; 257];
    let live: Vec<usize> = (0..257).filter(|&v| freq[v] > 0).collect();
    if live.len() == 1 {
        // No symbol counted: no code (no block leaves a table it uses without one).
        return ([0; 16], Vec::new());
    }
    loop {
        let least = |skip: usize| {
            let mut best: Option<usize> = None;
            for &v in &live {
                if v != skip && freq[v] > 0 && best.is_none_or(|b| freq[v] <= freq[b]) {
                    best = Some(v);
                }
            }
            best
        };
        let Some(v1) = least(usize::MAX) else { break };
        let Some(v2) = least(v1) else { break };
        freq[v1] += freq[v2];
        freq[v2] = 0;
        let mut v = v1;
        loop {
            size[v] += 1;
            if others[v] == usize::MAX {
                break;
            }
            v = others[v];
        }
        others[v] = v2;
        let mut v = v2;
        loop {
            size[v] += 1;
            if others[v] == usize::MAX {
                break;
            }
            v = others[v];
        }
    }
    // Figure K.2: the number of codes of each size (at most 256: 257 symbols).
    let mut bits = [0u32; 258];
    for &s in &size {
        if s > 0 {
            bits[s] += 1;
        }
    }
    // Figure K.3: no code longer than 16 bits.
    let mut i = 257;
    while i > 16 {
        while bits[i] > 0 {
            let mut j = i - 2;
            while bits[j] == 0 {
                j -= 1;
            }
            bits[i] -= 2;
            bits[i - 1] += 1;
            bits[j + 1] += 2;
            bits[j] -= 1;
        }
        i -= 1;
    }
    // The reserved symbol's code (one of the longest) left out.
    while bits[i] == 0 {
        i -= 1;
    }
    bits[i] -= 1;
    // Figure K.4: the symbols by code size (then by value), the reserved one (last) left out.
    let mut values = Vec::new();
    // Within a size, the more frequent first: where the limit splits a size between two lengths,
    // the shorter codes go to them.
    let mut by_size: Vec<usize> = live.iter().copied().filter(|&v| v < 256).collect();
    by_size.sort_by_key(|&v| (size[v], std::cmp::Reverse(counts[v]), v));
    values.extend(by_size.iter().map(|&v| v as u8));
    let mut lengths = [0u8; 16];
    for (l, &b) in lengths.iter_mut().zip(&bits[1..=16]) {
        *l = b as u8;
    }
    (lengths, values)
}

/// The code and length of each symbol of a table (T.81 Annex C: the canonical codes, in order of
/// length), as `length << 16 | code`; 0 for a symbol without one.
fn codes_of(lengths: &[u8; 16], values: &[u8]) -> [u32; 256] {
    let mut codes = [0u32; 256];
    let mut code = 0u32;
    let mut k = 0;
    for (l, &n) in lengths.iter().enumerate() {
        for _ in 0..n {
            codes[values[k] as usize] = ((l as u32 + 1) << 16) | code;
            code += 1;
            k += 1;
        }
        code <<= 1;
    }
    codes
}

/// The entropy-coded segment's bits, most significant first, a 0 byte after each 0xFF (T.81
/// F.1.2.3), the last byte padded with ones.
struct BitWriter<'a> {
    out: &'a mut Vec<u8>,
    acc: u64,
    bits: u32,
}

impl BitWriter<'_> {
    /// `n` (at most 32) bits of `v`.
    #[inline(always)]
    fn put(&mut self, v: u32, n: u32) {
        self.acc = (self.acc << n) | u64::from(v);
        self.bits += n;
        if self.bits >= 32 {
            self.bits -= 32;
            let word = (self.acc >> self.bits) as u32;
            let bytes = word.to_be_bytes();
            // A byte 0xFF among the four: each in turn, with its stuffing.
            if !bytes.contains(&0xFF) {
                self.out.extend_from_slice(&bytes);
            } else {
                for b in bytes {
                    self.out.push(b);
                    if b == 0xFF {
                        self.out.push(0);
                    }
                }
            }
        }
    }

    fn finish(mut self) {
        let pad = (8 - self.bits % 8) % 8;
        self.put((1 << pad) - 1, pad);
        let n = self.bits / 8;
        for i in (0..n).rev() {
            let b = (self.acc >> (8 * i)) as u8;
            self.out.push(b);
            if b == 0xFF {
                self.out.push(0);
            }
        }
    }
}

/// A marker segment: the marker, the length of what follows (with itself), the payload.
fn segment(out: &mut Vec<u8>, marker: u8, payload: &[u8]) {
    out.extend_from_slice(&[0xFF, marker]);
    out.extend_from_slice(&((payload.len() + 2) as u16).to_be_bytes());
    out.extend_from_slice(payload);
}

/// The most payload of one marker segment (its length field counts itself).
const MAX_SEGMENT: usize = 65533;

/// The JPEG of `data` (`height` rows of `width` pixels of `channels` 8-bit samples: 1 grey, 3
/// RGB) at `quality` (1–100), with the ICC profile and the EXIF block where given, not empty and
/// holdable: a profile of at most 255 chunks (16.7 MB), an EXIF block of one segment (65,527
/// bytes, as the EXIF standard has it). A larger one is left out, and the picture written (the
/// image crate's encoder failed on such a profile, and wrote such an EXIF block with a wrong
/// length). `None` where the image is outside what this writer writes
/// (another channel count, a side of 0 or over 65,535, `data` of the wrong length) or memory
/// cannot be reserved.
pub(crate) fn encode(data: &[u8], width: u32, height: u32, channels: usize, quality: u8, icc: Option<&[u8]>, exif: Option<&[u8]>) -> Option<Vec<u8>> {
    if channels != 1 && channels != 3 {
        return None;
    }
    let (w16, h16) = (u16::try_from(width).ok().filter(|&w| w > 0)?, u16::try_from(height).ok().filter(|&h| h > 0)?);
    let (w, h) = (width as usize, height as usize);
    if w.checked_mul(h)?.checked_mul(channels)? != data.len() {
        return None;
    }
    let tables = [scaled_table(&LUMA_QUANT, quality), scaled_table(&CHROMA_QUANT, quality)];
    let recips = [reciprocals(&tables[0]), reciprocals(&tables[1])];
    let symbols = symbols_of(data, w, h, channels, &recips)?;
    let used = if channels == 1 { 2 } else { 4 };
    let huffman: Vec<([u8; 16], Vec<u8>)> = symbols.counts[..used].iter().map(huffman_table).collect();

    let mut out = Vec::new();
    // Room for a high-quality photograph's JPEG (a third of its samples' bytes, and more if need be).
    out.try_reserve(data.len() / 3 + 4096 + icc.map_or(0, <[u8]>::len) + exif.map_or(0, <[u8]>::len)).ok()?;
    out.extend_from_slice(&[0xFF, 0xD8]);
    // JFIF 1.02, no units, a pixel aspect ratio of 1, no thumbnail.
    segment(&mut out, 0xE0, &[b'J', b'F', b'I', b'F', 0, 1, 2, 0, 0, 1, 0, 1, 0, 0]);
    if let Some(exif) = exif.filter(|e| !e.is_empty() && e.len() + 6 <= MAX_SEGMENT) {
        let mut payload = b"Exif\0\0".to_vec();
        payload.extend_from_slice(exif);
        segment(&mut out, 0xE1, &payload);
    }
    const ICC_CHUNK: usize = MAX_SEGMENT - 14;
    if let Some(icc) = icc.filter(|p| !p.is_empty() && p.len().div_ceil(ICC_CHUNK) <= 255) {
        let count = icc.len().div_ceil(ICC_CHUNK) as u8;
        for (i, chunk) in icc.chunks(ICC_CHUNK).enumerate() {
            let mut payload = b"ICC_PROFILE\0".to_vec();
            payload.extend_from_slice(&[i as u8 + 1, count]);
            payload.extend_from_slice(chunk);
            segment(&mut out, 0xE2, &payload);
        }
    }
    // The quantisation tables (8-bit, zig-zag order), 0 for Y, 1 for Cb and Cr.
    let mut dqt = Vec::with_capacity(130);
    for (id, table) in tables.iter().enumerate().take(used / 2) {
        dqt.push(id as u8);
        dqt.extend(ZIGZAG.iter().map(|&n| table[n as usize] as u8));
    }
    segment(&mut out, 0xDB, &dqt);
    // The frame: baseline, 8 bits, each component sampled 1×1.
    let mut sof = vec![8];
    sof.extend_from_slice(&h16.to_be_bytes());
    sof.extend_from_slice(&w16.to_be_bytes());
    sof.push(channels as u8);
    for c in 0..channels {
        sof.extend_from_slice(&[c as u8 + 1, 0x11, u8::from(c > 0)]);
    }
    segment(&mut out, 0xC0, &sof);
    // The Huffman tables: class (0 DC, 1 AC) and destination (0 luminance, 1 chrominance).
    let mut dht = Vec::new();
    for (t, (lengths, values)) in huffman.iter().enumerate() {
        dht.push((((t % 2) as u8) << 4) | (t / 2) as u8);
        dht.extend_from_slice(lengths);
        dht.extend_from_slice(values);
    }
    segment(&mut out, 0xC4, &dht);
    let mut sos = vec![channels as u8];
    for c in 0..channels {
        let t = u8::from(c > 0);
        sos.extend_from_slice(&[c as u8 + 1, (t << 4) | t]);
    }
    sos.extend_from_slice(&[0, 63, 0]);
    segment(&mut out, 0xDA, &sos);

    let mut codes = vec![0u32; 4 * 256];
    for (t, (lengths, values)) in huffman.iter().enumerate() {
        codes[t * 256..(t + 1) * 256].copy_from_slice(&codes_of(lengths, values));
    }
    // The coded data's exact size from the counts (a code and its extra bits a symbol), and room
    // for a stuffed byte in 64 and the end.
    let mut coded_bits = 0u64;
    for (t, counts) in symbols.counts[..used].iter().enumerate() {
        for (symbol, &n) in counts.iter().enumerate() {
            let extra_bits = if t.is_multiple_of(2) { symbol } else { symbol & 15 } as u64;
            coded_bits += u64::from(n) * (u64::from(codes[t * 256 + symbol] >> 16) + extra_bits);
        }
    }
    let coded = usize::try_from(coded_bits.div_ceil(8)).ok()?;
    out.try_reserve(coded + coded / 64 + 16).ok()?;
    let mut writer = BitWriter { out: &mut out, acc: 0, bits: 0 };
    for &s in &symbols.codes {
        let table = (s >> 24) as usize;
        let symbol = (s >> 16) & 0xFF;
        let extra_bits = if table.is_multiple_of(2) { symbol } else { symbol & 15 };
        let code = codes[table * 256 + symbol as usize];
        let length = code >> 16;
        writer.put(((code & 0xFFFF) << extra_bits) | (s & 0xFFFF), length + extra_bits);
    }
    writer.finish();
    out.extend_from_slice(&[0xFF, 0xD9]);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::testing::Rng;
    use image::ImageDecoder;

    /// A photograph-like picture: smooth gradients, edges, and a little noise; `channels` samples
    /// a pixel.
    fn picture(rng: &mut Rng, width: usize, height: usize, channels: usize) -> Vec<u8> {
        let mut v = Vec::with_capacity(width * height * channels);
        for y in 0..height {
            for x in 0..width {
                for c in 0..channels {
                    let ramp = (x * 3 + y * 2 + c * 40) as f64;
                    let edge = if (x / 9 + y / 7) % 2 == 0 { 60.0 } else { 0.0 };
                    let noise = rng.below(7) as f64 - 3.0;
                    v.push((60.0 + 0.5 * (ramp % 120.0) + edge + noise).clamp(0.0, 255.0) as u8);
                }
            }
        }
        v
    }

    fn decoded(jpeg: &[u8]) -> image::DynamicImage {
        image::load_from_memory_with_format(jpeg, image::ImageFormat::Jpeg).expect("the image crate reads the JPEG")
    }

    /// The peak signal-to-noise ratio of `b` against `a`, in dB.
    fn psnr(a: &[u8], b: &[u8]) -> f64 {
        assert_eq!(a.len(), b.len());
        let mse = a.iter().zip(b).map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2)).sum::<f64>() / a.len() as f64;
        10.0 * (255.0f64.powi(2) / mse.max(1e-12)).log10()
    }

    #[test]
    fn the_zigzag_order_is_t81s() {
        // Figure A.6's first rows and its end.
        assert_eq!(ZIGZAG[..15], [0, 1, 8, 16, 9, 2, 3, 10, 17, 24, 32, 25, 18, 11, 4]);
        assert_eq!(ZIGZAG[60..], [47, 55, 62, 63]);
        let mut seen = [false; 64];
        for &n in &ZIGZAG {
            assert!(!seen[n as usize]);
            seen[n as usize] = true;
        }
        // Neighbours in the order are neighbours in the block (a step along a diagonal or the edge).
        for k in 1..64 {
            let (a, b) = (ZIGZAG[k - 1] as i32, ZIGZAG[k] as i32);
            let (dr, dc) = ((a / 8 - b / 8).abs(), (a % 8 - b % 8).abs());
            assert!(dr <= 1 && dc <= 1, "{k}");
        }
    }

    #[test]
    fn quality_scales_the_tables_as_the_image_crate_does() {
        assert_eq!(scaled_table(&LUMA_QUANT, 50), LUMA_QUANT);
        assert_eq!(scaled_table(&CHROMA_QUANT, 100), [1; 64]);
        assert_eq!(scaled_table(&LUMA_QUANT, 1)[0], 255);
        // The tables the image crate's encoder writes at the same quality, read from its DQT.
        for quality in [1u8, 10, 49, 50, 75, 90, 95, 100] {
            let mut theirs = Vec::new();
            use image::ImageEncoder;
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut theirs, quality)
                .write_image(&[9; 3 * 16 * 16], 16, 16, image::ExtendedColorType::Rgb8)
                .expect("encoded");
            let ours = encode(&[9; 3 * 16 * 16], 16, 16, 3, quality, None, None).expect("written");
            let dqt = |j: &[u8]| -> Vec<u8> {
                let mut tables = Vec::new();
                let mut at = 2;
                while at + 4 <= j.len() && j[at] == 0xFF && j[at + 1] != 0xDA {
                    let len = u16::from_be_bytes([j[at + 2], j[at + 3]]) as usize;
                    if j[at + 1] == 0xDB {
                        tables.extend_from_slice(&j[at + 4..at + 2 + len]);
                    }
                    at += 2 + len;
                }
                tables
            };
            assert_eq!(dqt(&ours), dqt(&theirs), "quality {quality}");
        }
    }

    /// T.81's forward DCT (A.3.3) of a block, by its definition, in f64: [u][v], u vertical.
    fn dct_by_definition(s: &Block) -> [[f64; 8]; 8] {
        let c = |k: usize| if k == 0 { std::f64::consts::FRAC_1_SQRT_2 } else { 1.0 };
        let mut f = [[0f64; 8]; 8];
        for (u, row) in f.iter_mut().enumerate() {
            for (v, out) in row.iter_mut().enumerate() {
                let mut sum = 0.0;
                for (y, line) in s.iter().enumerate() {
                    for (x, &p) in line.iter().enumerate() {
                        let cy = ((2 * y + 1) as f64 * u as f64 * std::f64::consts::PI / 16.0).cos();
                        let cx = ((2 * x + 1) as f64 * v as f64 * std::f64::consts::PI / 16.0).cos();
                        sum += f64::from(p) * cy * cx;
                    }
                }
                *out = 0.25 * c(u) * c(v) * sum;
            }
        }
        f
    }

    #[test]
    fn the_dct_and_its_scale_are_t81s_by_definition() {
        let mut rng = Rng(45);
        for _ in 0..200 {
            let mut s = [[0f32; 8]; 8];
            for row in &mut s {
                for p in row.iter_mut() {
                    *p = rng.below(256) as f32 - 128.0;
                }
            }
            let ours = fdct(&s);
            let truth = dct_by_definition(&s);
            for u in 0..8 {
                for v in 0..8 {
                    let scaled = f64::from(ours[v][u]) / (8.0 * aan_scale(u) * aan_scale(v));
                    assert!((scaled - truth[u][v]).abs() < 2e-3, "({u},{v}): {scaled} against {}", truth[u][v]);
                }
            }
            // And the quantiser: the definition's coefficient over the table, rounded (a tie or
            // a value within float error of one may go either way).
            let table = scaled_table(&LUMA_QUANT, 90);
            let (q, mask) = quantise(s.as_flattened(), 8, 0, &reciprocals(&table));
            for (k, &n) in ZIGZAG.iter().enumerate() {
                let (u, v) = (n as usize / 8, n as usize % 8);
                let c = q[v * 8 + u];
                assert_eq!(mask >> k & 1 == 1, k > 0 && c != 0);
                let exact = truth[u][v] / f64::from(table[n as usize]);
                assert!((f64::from(c) - exact).abs() <= 0.5 + 1e-3, "({u},{v}): {c} against {exact}");
            }
        }
    }

    #[test]
    fn category_and_extra_bits_are_f_1_2_1s() {
        assert_eq!([0, 1, -1, 2, 3, -3, 4, 1023, -1023, 2047].map(category), [0, 1, 1, 2, 2, 2, 3, 10, 10, 11]);
        // Negative values: the one's complement of |v| in s bits.
        assert_eq!(extra(-1, 1), 0);
        assert_eq!(extra(-3, 2), 0);
        assert_eq!(extra(-2, 2), 1);
        assert_eq!(extra(5, 3), 5);
        assert_eq!(extra(-5, 3), 2);
        assert_eq!(extra(-1023, 10), 0);
    }

    /// The total length of the codes of `counts` by the table's code lengths.
    fn check_table(counts: &[u32; 256]) {
        let (lengths, values) = huffman_table(counts);
        let used = counts.iter().filter(|&&c| c > 0).count();
        assert_eq!(values.len(), used);
        assert_eq!(lengths.iter().map(|&l| usize::from(l)).sum::<usize>(), used);
        let codes = codes_of(&lengths, &values);
        // Every counted symbol has a code, none longer than 16 bits, none all ones, and the code
        // is a prefix code with room left (Kraft's sum below 1: the reserved code point).
        let mut kraft = 0.0;
        for (s, &c) in counts.iter().enumerate() {
            let len = codes[s] >> 16;
            assert_eq!(len > 0, c > 0, "symbol {s}");
            if c > 0 {
                assert!(len <= 16);
                assert_ne!(codes[s] & 0xFFFF, (1 << len) - 1, "symbol {s} all ones");
                kraft += 0.5f64.powi(len as i32);
            }
        }
        assert!(kraft < 1.0, "{kraft}");
        // Lengths never grow with the count (among symbols whose lengths were not limited).
        let mut by_count: Vec<(u32, u32)> = (0..256).filter(|&s| counts[s] > 0).map(|s| (counts[s], codes[s] >> 16)).collect();
        by_count.sort();
        for w in by_count.windows(2) {
            assert!(w[0].0 == w[1].0 || w[0].1 >= w[1].1, "{w:?}");
        }
    }

    #[test]
    fn huffman_tables_are_prefix_codes_within_16_bits() {
        let mut rng = Rng(7);
        for trial in 0..300 {
            let mut counts = [0u32; 256];
            let n = 1 + rng.below(256);
            for _ in 0..n {
                counts[rng.below(256)] = 1 + (rng.next() % [2, 100, 1_000_000][trial % 3]) as u32;
            }
            check_table(&counts);
        }
        // Counts growing as Fibonacci's numbers give codes far longer than 16 bits before the limit.
        let mut counts = [0u32; 256];
        let (mut a, mut b) = (1u32, 1u32);
        for c in counts.iter_mut().take(40) {
            *c = a;
            (a, b) = (b, a.saturating_add(b));
        }
        check_table(&counts);
        // One symbol: a code of one bit (the reserved symbol the other); none: no code.
        let mut one = [0u32; 256];
        one[0] = 5;
        assert_eq!(huffman_table(&one).0[0], 1);
        assert_eq!(huffman_table(&[0; 256]), ([0; 16], Vec::new()));
    }

    #[test]
    fn pictures_read_back_close_to_what_was_written() {
        let mut rng = Rng(2026);
        for &(w, h) in &[(1usize, 1usize), (7, 9), (8, 8), (17, 33), (64, 48), (203, 61)] {
            for channels in [1usize, 3] {
                let data = picture(&mut rng, w, h, channels);
                let jpeg = encode(&data, w as u32, h as u32, channels, 95, None, None).expect("written");
                let img = decoded(&jpeg);
                assert_eq!((img.width() as usize, img.height() as usize, usize::from(img.color().channel_count())), (w, h, channels));
                let p = psnr(&data, img.as_bytes());
                assert!(p > 36.0, "{w}x{h}x{channels}: {p:.1} dB");
                // Quality orders the error.
                let low = decoded(&encode(&data, w as u32, h as u32, channels, 30, None, None).expect("written"));
                if w * h >= 64 {
                    assert!(psnr(&data, low.as_bytes()) < p, "{w}x{h}x{channels}");
                }
            }
        }
    }

    #[test]
    fn the_example_is_as_good_as_the_image_crates_and_no_larger() {
        let img = image::open(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/building.png")).expect("the example").to_rgb8();
        let (w, h) = img.dimensions();
        for quality in [75u8, 95] {
            let ours = encode(img.as_raw(), w, h, 3, quality, None, None).expect("written");
            let mut theirs = Vec::new();
            use image::ImageEncoder;
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut theirs, quality)
                .write_image(img.as_raw(), w, h, image::ExtendedColorType::Rgb8)
                .expect("encoded");
            let (po, pt) = (psnr(img.as_raw(), decoded(&ours).as_bytes()), psnr(img.as_raw(), decoded(&theirs).as_bytes()));
            assert!(po >= pt - 0.05, "quality {quality}: {po:.2} dB against {pt:.2}");
            assert!(ours.len() <= theirs.len(), "quality {quality}: {} bytes against {}", ours.len(), theirs.len());
        }
    }

    #[test]
    fn noise_codes_every_size_and_stuffs_its_ff_bytes() {
        // Noise at quality 100: the largest coefficients (categories up to 10 and 11), runs of
        // 16 zeros and more, and many 0xFF bytes in the coded data.
        let mut rng = Rng(11);
        let mut data: Vec<u8> = (0..96 * 80 * 3).map(|_| rng.next() as u8).collect();
        // A flat quarter: blocks of DC only (EOB at once), and long zero runs at its edge.
        for y in 0..40 {
            for x in 0..48 * 3 {
                data[y * 96 * 3 + x] = 200;
            }
        }
        let jpeg = encode(&data, 96, 80, 3, 100, None, None).expect("written");
        let img = decoded(&jpeg);
        assert!(psnr(&data, img.as_bytes()) > 40.0);
        let scan = jpeg.windows(2).position(|w| w == [0xFF, 0xDA]).expect("a scan");
        let coded = &jpeg[scan + 2..jpeg.len() - 2];
        assert!(coded.windows(2).filter(|w| w == &[0xFF, 0x00]).count() > 40);
        // No marker inside the coded data: every 0xFF of it is stuffed.
        let body = &coded[u16::from_be_bytes([coded[0], coded[1]]) as usize..];
        assert!(body.windows(2).all(|w| w[0] != 0xFF || w[1] == 0x00));
        assert_eq!(&jpeg[jpeg.len() - 2..], &[0xFF, 0xD9]);
    }

    #[test]
    fn the_vector_and_the_plain_code_write_the_same_bytes() {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // Block by block: samples of every range (noise, flat, the extremes) at every kind of
            // quality (the clamp at 100, the coarse tables at 1).
            let mut rng = Rng(17);
            for trial in 0..2000 {
                let plane: Vec<f32> = (0..8 * 16)
                    .map(|i| match trial % 4 {
                        0 => rng.below(256) as f32 - 128.0,
                        1 => [-128.0, 127.0][rng.below(2)],
                        2 => (i % 16) as f32 * 3.0 - 20.0,
                        _ => (rng.below(7) as f32 - 3.0) + 40.0,
                    })
                    .collect();
                let quality = [1u8, 30, 50, 75, 95, 100][trial % 6];
                let recip = reciprocals(&scaled_table([&LUMA_QUANT, &CHROMA_QUANT][trial % 2], quality));
                let x0 = 8 * (trial % 2);
                // SAFETY: the CPU has AVX2.
                let fast = unsafe { quantise_avx2(&plane, 16, x0, &recip) };
                assert_eq!(fast, quantise(&plane, 16, x0, &recip), "trial {trial}");
            }
        }
        // And whole pictures, grey and colour, through whichever path the CPU takes.
        let mut rng = Rng(3);
        for channels in [1, 3] {
            let data = picture(&mut rng, 77, 45, channels);
            let recips = [reciprocals(&scaled_table(&LUMA_QUANT, 95)), reciprocals(&scaled_table(&CHROMA_QUANT, 95))];
            let fast = symbols_of(&data, 77, 45, channels, &recips).expect("symbols");
            let mut plain = Symbols { codes: Vec::new(), counts: [[0; 256]; 4] };
            assert!(symbols_generic(&mut plain, &data, 77, 45, channels, &recips, quantise));
            assert_eq!(fast.codes, plain.codes);
            assert_eq!(fast.counts, plain.counts);
        }
    }

    #[test]
    fn the_profile_and_the_exif_block_are_kept() {
        let mut rng = Rng(5);
        let data = picture(&mut rng, 40, 30, 3);
        // A profile of three chunks (over 65,519 bytes a chunk) and a small EXIF block.
        let icc: Vec<u8> = (0..150_000).map(|i| (i % 251) as u8).collect();
        let exif = crate::io::testing::EXIF_ORIENTATION_1.to_vec();
        let jpeg = encode(&data, 40, 30, 3, 95, Some(&icc), Some(&exif)).expect("written");
        let mut decoder = image::codecs::jpeg::JpegDecoder::new(std::io::Cursor::new(&jpeg)).expect("a JPEG");
        assert_eq!(decoder.icc_profile().expect("read"), Some(icc.clone()));
        assert_eq!(decoder.exif_metadata().expect("read"), Some(exif.clone()));
        let ours = crate::io::decode_bytes(&jpeg, Some("jpg")).expect("read back");
        assert_eq!(ours.metadata.icc, Some(icc));
        // Empty ones, and an EXIF block too large for a segment, are left out.
        let bare = encode(&data, 40, 30, 3, 95, None, None).expect("written");
        assert_eq!(encode(&data, 40, 30, 3, 95, Some(&[]), Some(&[])).expect("written"), bare);
        assert_eq!(encode(&data, 40, 30, 3, 95, None, Some(&vec![0; 70_000])).expect("written"), bare);
        assert!(!bare.windows(4).any(|w| w == b"Exif") && !bare.windows(11).any(|w| w == b"ICC_PROFILE"));
    }

    #[test]
    fn shapes_outside_the_writer_are_declined() {
        assert!(encode(&[0; 12], 2, 2, 3, 95, None, None).is_some());
        assert!(encode(&[0; 4], 2, 2, 1, 95, None, None).is_some());
        assert!(encode(&[0; 11], 2, 2, 3, 95, None, None).is_none());
        assert!(encode(&[0; 16], 2, 2, 4, 95, None, None).is_none());
        assert!(encode(&[0; 8], 2, 2, 2, 95, None, None).is_none());
        assert!(encode(&[], 0, 2, 3, 95, None, None).is_none());
        assert!(encode(&[0; 65_536], 65_536, 1, 1, 95, None, None).is_none());
    }
}
