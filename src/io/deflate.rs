//! A fast zlib stream (RFC 1950, DEFLATE of RFC 1951) for the filtered rows of a PNG: literals
//! coded with a Huffman code made for each block from its own byte counts, and runs of zeros (a
//! flat area's filtered rows) as matches at distance 1. No other matches are searched: after a
//! PNG filter, a photograph's bytes are small residuals whose frequencies hold most of what a
//! general compressor finds (fdeflate, the png crate's fast setting, is built on the same
//! observation with one fixed code). The coding loop has no branch on the data but "is this
//! eight-byte word all zeros": four codes at a time go into a 64-bit buffer, written eight bytes
//! at a time.
//!
//! A block whose coded size would exceed its stored size (noise) is stored instead. Every code is
//! complete, so every decoder reads the stream (tested here and in `png_write` with libdeflate
//! and the image crate's decoder, fdeflate's inflater; zlib and libpng by hand, benches/README.md,
//! stop 41).

/// Longest code of the literal/length alphabet: 14 bits (DEFLATE allows 15), so that four codes
/// and the seven bits left over fit one 64-bit buffer.
const MAX_LITERAL_BITS: u32 = 14;
/// Longest code of the code-length alphabet (RFC 1951 §3.2.7).
const MAX_CODE_LENGTH_BITS: u32 = 7;
/// Literal/length symbols: 256 literals, the end of block, 29 lengths.
const LITLEN_SYMBOLS: usize = 286;
const END_OF_BLOCK: usize = 256;
/// The two distance symbols sent (distances 1 and 2, one bit each: a complete code; only
/// distance 1 is used).
const DISTANCE_SYMBOLS: usize = 2;
/// The order in which the code-length code's lengths are sent (RFC 1951 §3.2.7).
const CODE_LENGTH_ORDER: [usize; 19] = [16, 17, 18, 0, 8, 7, 9, 6, 10, 5, 11, 4, 12, 3, 13, 2, 14, 1, 15];
/// Base and extra bits of length symbols 257 … 285 (RFC 1951 §3.2.5).
const LENGTH_BASE: [u16; 29] = [3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 15, 17, 19, 23, 27, 31, 35, 43, 51, 59, 67, 83, 99, 115, 131, 163, 195, 227, 258];
const LENGTH_EXTRA: [u8; 29] = [0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 0];
/// The longest match.
const MAX_MATCH: usize = 258;
/// Largest stored block.
const MAX_STORED: usize = 65_535;

/// The length symbol (0 … 28, for 257 … 285) of a match of `len` (3 … 258) bytes.
const LENGTH_SYMBOL: [u8; 256] = {
    let mut t = [0u8; 256];
    let mut s = 0;
    while s < 29 {
        let end = if s == 28 { 256 } else { LENGTH_BASE[s + 1] as usize - 3 };
        let mut l = LENGTH_BASE[s] as usize - 3;
        while l < end {
            t[l] = s as u8;
            l += 1;
        }
        s += 1;
    }
    t
};

/// Blocks whose coded bits were not the number counted for them: none, ever.
#[cfg(test)]
static MISCOUNTED_BLOCKS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// The zlib stream being written: the bits not yet in whole bytes and the Adler-32 of the data.
pub(crate) struct Deflater {
    bits: u64,
    nbits: u32,
    adler: libdeflater::Adler32,
}

impl Deflater {
    /// A stream whose zlib header (deflate, 32 KiB window, "fastest") is appended to `out`.
    pub(crate) fn new(out: &mut Vec<u8>) -> Self {
        out.extend_from_slice(&[0x78, 0x01]);
        Deflater { bits: 0, nbits: 0, adler: libdeflater::Adler32::new() }
    }

    /// `data` as one block (stored blocks where they are smaller), its whole bytes appended to
    /// `out`; `last` marks the stream's final block.
    pub(crate) fn block(&mut self, out: &mut Vec<u8>, data: &[u8], last: bool) {
        self.adler.update(data);
        let mut counts = Counts::new();
        tokenise(data, &mut counts);
        let literal_lengths = code_lengths(&counts.litlen(), MAX_LITERAL_BITS);
        let header = BlockHeader::new(&literal_lengths);
        let coded_bits = 3 + header.bits() + counts.coded_bits(&literal_lengths);
        let stored_bytes = data.len() + 5 * data.len().div_ceil(MAX_STORED).max(1);
        if coded_bits.div_ceil(8) + 1 > stored_bytes as u64 {
            self.stored(out, data, last);
            return;
        }
        let start = out.len();
        // The coded bytes, eight bytes of room for the writes of the buffer, and the bits held.
        out.resize(start + (coded_bits as usize).div_ceil(8) + 16, 0);
        let mut w = BitWriter { out: &mut out[start..], pos: 0, bits: self.bits, nbits: self.nbits, short: false };
        w.put(u64::from(last) | 2 << 1, 3);
        header.write(&mut w);
        let mut coder = Coder::new(&literal_lengths, w);
        tokenise(data, &mut coder);
        coder.literal(END_OF_BLOCK);
        let w = coder.w;
        if w.short {
            // Never: the buffer is sized from the exact count. Were it short, the block is stored
            // (the tests count miscounted blocks, and find none).
            #[cfg(test)]
            MISCOUNTED_BLOCKS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            out.truncate(start);
            self.stored(out, data, last);
            return;
        }
        let (pos, bits, nbits) = (w.pos, w.bits, w.nbits);
        #[cfg(test)]
        if (pos as u64 * 8 + u64::from(nbits)).checked_sub(u64::from(self.nbits)) != Some(coded_bits) {
            MISCOUNTED_BLOCKS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
        out.truncate(start + pos);
        (self.bits, self.nbits) = (bits, nbits);
    }

    /// `data` as stored blocks of at most 65,535 bytes (at least one).
    fn stored(&mut self, out: &mut Vec<u8>, data: &[u8], last: bool) {
        let mut pieces = data.chunks(MAX_STORED).peekable();
        let mut piece: &[u8] = pieces.next().unwrap_or(&[]);
        loop {
            let final_piece = pieces.peek().is_none();
            let start = out.len();
            out.resize(start + 16, 0);
            let mut w = BitWriter { out: &mut out[start..], pos: 0, bits: self.bits, nbits: self.nbits, short: false };
            w.put(u64::from(last && final_piece), 3);
            w.align();
            let pos = w.pos;
            (self.bits, self.nbits) = (w.bits, w.nbits);
            out.truncate(start + pos);
            let len = piece.len() as u16;
            out.extend_from_slice(&len.to_le_bytes());
            out.extend_from_slice(&(!len).to_le_bytes());
            out.extend_from_slice(piece);
            match pieces.next() {
                Some(p) => piece = p,
                None => break,
            }
        }
    }

    /// The end of the stream (after the block marked last): the bits held, padded to a byte, and
    /// the Adler-32.
    pub(crate) fn finish(self, out: &mut Vec<u8>) {
        if self.nbits > 0 {
            out.push(self.bits as u8);
        }
        out.extend_from_slice(&self.adler.sum().to_be_bytes());
    }
}

/// Bits into `out` from `pos` on, least significant first (RFC 1951 §3.1.1). A write puts the
/// whole 64-bit buffer at `pos` and moves on by its whole bytes, so `out` must hold eight bytes
/// past `pos`; where it does not, nothing more is written and `short` is set.
struct BitWriter<'a> {
    out: &'a mut [u8],
    pos: usize,
    bits: u64,
    nbits: u32,
    short: bool,
}

impl BitWriter<'_> {
    /// Append the `n` low bits of `v` (n ≤ 56; the bits above them zero).
    #[inline(always)]
    fn put(&mut self, v: u64, n: u32) {
        debug_assert!(n <= 56 && self.nbits < 8 && v >> n == 0);
        self.bits |= v << self.nbits;
        self.nbits += n;
        match self.out.get_mut(self.pos..self.pos + 8) {
            Some(dst) => dst.copy_from_slice(&self.bits.to_le_bytes()),
            None => self.short = true,
        }
        // At most 63 bits: at most seven whole bytes.
        let whole = self.nbits / 8;
        self.pos += whole as usize;
        self.bits >>= whole * 8;
        self.nbits -= whole * 8;
    }

    /// Pad to a whole byte (the start of a stored block's length).
    fn align(&mut self) {
        if self.nbits > 0 {
            self.put(0, 8 - self.nbits);
        }
    }
}

/// What the tokeniser finds: literals (eight at a time, or one) and runs of at least eight
/// zeros. The same walk counts the symbols and codes them, so the counts are exact.
trait Sink {
    fn eight(&mut self, word: u64);
    fn literal(&mut self, symbol: usize);
    fn zeros(&mut self, run: usize);
}

/// The literals and zero runs of `data`: every eight-byte word that is not all zeros is eight
/// literals; a run of all-zero words, with the zeros that lead the next word (or the tail), is
/// one run.
#[inline(always)]
fn tokenise(data: &[u8], sink: &mut impl Sink) {
    let mut run = 0usize;
    let mut words = data.chunks_exact(8);
    for w in &mut words {
        let mut b = [0u8; 8];
        b.copy_from_slice(w);
        let v = u64::from_le_bytes(b);
        if v == 0 {
            run += 8;
        } else if run > 0 {
            let lead = (v.trailing_zeros() / 8) as usize;
            sink.zeros(run + lead);
            run = 0;
            for &x in &w[lead..] {
                sink.literal(usize::from(x));
            }
        } else {
            sink.eight(v);
        }
    }
    let tail = words.remainder();
    let lead = if run > 0 { tail.iter().take_while(|&&x| x == 0).count() } else { 0 };
    if run > 0 {
        sink.zeros(run + lead);
    }
    for &x in &tail[lead..] {
        sink.literal(usize::from(x));
    }
}

/// The pieces of a run of `run` ≥ 1 zeros, each passed to `piece` as its length: a literal
/// zero (1), then matches at distance 1 of 3 … 258 bytes, a rest under three bytes as literal
/// zeros.
#[inline(always)]
fn run_pieces(run: usize, mut piece: impl FnMut(usize)) {
    piece(1);
    let mut rest = run - 1;
    while rest > MAX_MATCH {
        piece(MAX_MATCH);
        rest -= MAX_MATCH;
    }
    if rest >= 3 {
        piece(rest);
    } else {
        for _ in 0..rest {
            piece(1);
        }
    }
}

/// The symbol counts of a block: literals in eight tables (byte k of a word in table k, so that
/// repeated bytes do not wait on each other's count), lengths apart.
struct Counts {
    literals: [[u32; 256]; 8],
    other: [u32; LITLEN_SYMBOLS - 256],
}

impl Counts {
    fn new() -> Self {
        Counts { literals: [[0; 256]; 8], other: [0; LITLEN_SYMBOLS - 256] }
    }

    /// The counts of the literal/length alphabet, the end of block's 1 and the zero literal's at
    /// least 1 (so that two symbols always have codes, and the code is complete).
    fn litlen(&self) -> [u32; LITLEN_SYMBOLS] {
        let mut f = [0u32; LITLEN_SYMBOLS];
        for (s, f) in f.iter_mut().enumerate().take(256) {
            *f = self.literals.iter().fold(0u32, |n, t| n.saturating_add(t[s]));
        }
        f[256..].copy_from_slice(&self.other);
        f[0] = f[0].max(1);
        f[END_OF_BLOCK] = 1;
        f
    }

    /// The bits of the block's symbols and extra bits coded with `lengths` (the header apart).
    fn coded_bits(&self, lengths: &[u8; LITLEN_SYMBOLS]) -> u64 {
        let mut bits = u64::from(lengths[END_OF_BLOCK]);
        for s in 0..256 {
            bits += self.literals.iter().map(|t| u64::from(t[s])).sum::<u64>() * u64::from(lengths[s]);
        }
        for (i, &n) in self.other[1..].iter().enumerate() {
            // Length symbol 257 + i: its code, its extra bits and the one-bit distance.
            bits += u64::from(n) * (u64::from(lengths[257 + i]) + u64::from(LENGTH_EXTRA[i]) + 1);
        }
        bits
    }
}

impl Sink for Counts {
    #[inline(always)]
    fn eight(&mut self, word: u64) {
        for (table, x) in self.literals.iter_mut().zip(word.to_le_bytes()) {
            table[usize::from(x)] += 1;
        }
    }

    #[inline(always)]
    fn literal(&mut self, symbol: usize) {
        self.literals[0][symbol] += 1;
    }

    #[inline(always)]
    fn zeros(&mut self, run: usize) {
        let Counts { literals, other } = self;
        run_pieces(run, |len| if len == 1 { literals[0][0] += 1 } else { other[1 + usize::from(LENGTH_SYMBOL[len - 3])] += 1 });
    }
}

/// The coding of a block's symbols: each literal's code, bit-reversed for the LSB-first stream,
/// with its length in the high half.
struct Coder<'o> {
    table: [u32; LITLEN_SYMBOLS],
    w: BitWriter<'o>,
}

impl<'o> Coder<'o> {
    fn new(lengths: &[u8; LITLEN_SYMBOLS], w: BitWriter<'o>) -> Self {
        let codes = canonical_codes(lengths);
        let mut table = [0u32; LITLEN_SYMBOLS];
        for (t, (&c, &l)) in table.iter_mut().zip(codes.iter().zip(lengths.iter())) {
            *t = u32::from(c) | u32::from(l) << 16;
        }
        Coder { table, w }
    }

    /// Four literals' codes as one value and its bit count (at most 56 bits).
    #[inline(always)]
    fn four(&self, b: [u8; 4]) -> (u64, u32) {
        let e = b.map(|x| self.table[usize::from(x)]);
        let (l0, l1, l2, l3) = (e[0] >> 16, e[1] >> 16, e[2] >> 16, e[3] >> 16);
        let c = |x: u32| u64::from(x & 0xffff);
        (c(e[0]) | c(e[1]) << l0 | c(e[2]) << (l0 + l1) | c(e[3]) << (l0 + l1 + l2), l0 + l1 + l2 + l3)
    }
}

impl Sink for Coder<'_> {
    #[inline(always)]
    fn eight(&mut self, word: u64) {
        let b = word.to_le_bytes();
        let (v, n) = self.four([b[0], b[1], b[2], b[3]]);
        self.w.put(v, n);
        let (v, n) = self.four([b[4], b[5], b[6], b[7]]);
        self.w.put(v, n);
    }

    #[inline(always)]
    fn literal(&mut self, symbol: usize) {
        let e = self.table[symbol];
        self.w.put(u64::from(e & 0xffff), e >> 16);
    }

    #[inline(always)]
    fn zeros(&mut self, run: usize) {
        let (table, w) = (&self.table, &mut self.w);
        run_pieces(run, |len| {
            if len == 1 {
                let e = table[0];
                w.put(u64::from(e & 0xffff), e >> 16);
            } else {
                let s = usize::from(LENGTH_SYMBOL[len - 3]);
                let e = table[257 + s];
                let (code, n) = (u64::from(e & 0xffff), e >> 16);
                let value = (len - usize::from(LENGTH_BASE[s])) as u64;
                // The length's code, its extra bits, then distance 1 (symbol 0, code 0 of one bit).
                w.put(code | value << n, n + u32::from(LENGTH_EXTRA[s]) + 1);
            }
        });
    }
}

/// The header of a dynamic block after its first three bits: the counts of the alphabets and the
/// code lengths, sent one by one in the code-length code (no run codes: the header is then at
/// most a few hundred bytes, of a block of hundreds of kilobytes).
struct BlockHeader {
    /// The lengths sent: the literal/length alphabet's, then the distances'.
    sent: [u8; LITLEN_SYMBOLS + DISTANCE_SYMBOLS],
    cl_lengths: [u8; 19],
    cl_codes: [u16; 19],
}

impl BlockHeader {
    fn new(literal_lengths: &[u8; LITLEN_SYMBOLS]) -> Self {
        // Distance codes: two of one bit each.
        let mut sent = [1u8; LITLEN_SYMBOLS + DISTANCE_SYMBOLS];
        sent[..LITLEN_SYMBOLS].copy_from_slice(literal_lengths);
        let mut freq = [0u32; 19];
        for &l in &sent {
            freq[usize::from(l)] += 1;
        }
        // Symbols 16–18 (runs) are never sent; lengths that do not occur get no code.
        let cl_lengths = code_lengths(&freq, MAX_CODE_LENGTH_BITS);
        let cl_codes = canonical_codes(&cl_lengths);
        BlockHeader { sent, cl_lengths, cl_codes }
    }

    /// Bits after the first three.
    fn bits(&self) -> u64 {
        let lengths: u64 = self.sent.iter().map(|&l| u64::from(self.cl_lengths[usize::from(l)])).sum();
        5 + 5 + 4 + 19 * 3 + lengths
    }

    fn write(&self, w: &mut BitWriter<'_>) {
        w.put((LITLEN_SYMBOLS - 257) as u64, 5);
        w.put((DISTANCE_SYMBOLS - 1) as u64, 5);
        w.put(19 - 4, 4);
        for &s in &CODE_LENGTH_ORDER {
            w.put(u64::from(self.cl_lengths[s]), 3);
        }
        for &l in &self.sent {
            let s = usize::from(l);
            w.put(u64::from(self.cl_codes[s]), u32::from(self.cl_lengths[s]));
        }
    }
}

/// Huffman code lengths of at most `limit` bits for the symbols of `freq` (0 for those of count
/// 0), from a Huffman tree built with ties broken by symbol, so the same counts always give the
/// same code. Where the tree is deeper than `limit`, its deeper leaves are lifted to `limit` and
/// the code made complete again by moving one leaf a level down for each unit the Kraft sum is
/// over (the usual length-limiting heuristic), the lengths then handed out shortest first in
/// order of count. The code is complete wherever two or more symbols occur; a lone symbol gets
/// one bit.
fn code_lengths<const N: usize>(freq: &[u32; N], limit: u32) -> [u8; N] {
    let depths = tree_depths(freq);
    let mut out = [0u8; N];
    if depths.iter().all(|&d| u32::from(d) <= limit) {
        out.copy_from_slice(&depths);
        return out;
    }
    // Leaves per length, the deeper ones at `limit`; the Kraft sum in units of 2^-limit.
    let mut count = [0u64; 16];
    for &d in depths.iter().filter(|&&d| d > 0) {
        count[(u32::from(d).min(limit)) as usize] += 1;
    }
    let limit = limit as usize;
    let mut kraft: u64 = (1..=limit).map(|l| count[l] << (limit - l)).sum();
    while kraft > 1 << limit {
        count[limit] -= 1;
        if let Some(l) = (1..limit).rev().find(|&l| count[l] > 0) {
            count[l] -= 1;
            count[l + 1] += 2;
        }
        kraft -= 1;
    }
    let mut by_count: Vec<usize> = (0..N).filter(|&s| freq[s] > 0).collect();
    by_count.sort_by_key(|&s| (std::cmp::Reverse(freq[s]), s));
    let mut lengths = (1..=limit).flat_map(|l| std::iter::repeat_n(l as u8, count[l] as usize));
    for s in by_count {
        out[s] = lengths.next().unwrap_or(limit as u8);
    }
    out
}

/// The depth of every symbol with a nonzero count in a Huffman tree of the counts `f` (two-queue
/// construction over the leaves sorted by (count, symbol)); a lone symbol has depth 1.
fn tree_depths(f: &[u32]) -> Vec<u8> {
    let mut leaves: Vec<usize> = (0..f.len()).filter(|&s| f[s] > 0).collect();
    let mut depth = vec![0u8; f.len()];
    match leaves.len() {
        0 => return depth,
        1 => {
            depth[leaves[0]] = 1;
            return depth;
        }
        _ => {}
    }
    leaves.sort_by_key(|&s| (f[s], s));
    // Nodes: leaves 0..n (in sorted order), then the merged ones; parent of each.
    let n = leaves.len();
    let mut weight: Vec<u64> = leaves.iter().map(|&s| u64::from(f[s])).collect();
    let mut parent = vec![usize::MAX; 2 * n - 1];
    let (mut next_leaf, mut next_inner) = (0usize, n);
    let take = |weight: &Vec<u64>, next_leaf: &mut usize, next_inner: &mut usize| {
        // The lighter of the next leaf and the next merged node (a leaf on ties).
        if *next_leaf < n && (*next_inner >= weight.len() || weight[*next_leaf] <= weight[*next_inner]) {
            *next_leaf += 1;
            *next_leaf - 1
        } else {
            *next_inner += 1;
            *next_inner - 1
        }
    };
    for _ in 0..n - 1 {
        let a = take(&weight, &mut next_leaf, &mut next_inner);
        let b = take(&weight, &mut next_leaf, &mut next_inner);
        let id = weight.len();
        weight.push(weight[a] + weight[b]);
        parent[a] = id;
        parent[b] = id;
    }
    // Depths from the root down (a parent's id is above its children's).
    let mut node_depth = vec![0u32; 2 * n - 1];
    for id in (0..2 * n - 2).rev() {
        node_depth[id] = node_depth[parent[id]] + 1;
    }
    for (i, &s) in leaves.iter().enumerate() {
        depth[s] = node_depth[i].min(255) as u8;
    }
    depth
}

/// The canonical codes of `lengths` (RFC 1951 §3.2.2), bit-reversed for the LSB-first stream.
fn canonical_codes<const N: usize>(lengths: &[u8; N]) -> [u16; N] {
    let mut count = [0u16; 16];
    for &l in lengths {
        count[usize::from(l)] += 1;
    }
    count[0] = 0;
    let mut next = [0u16; 16];
    let mut code = 0u16;
    for bits in 1..16 {
        code = (code + count[bits - 1]) << 1;
        next[bits] = code;
    }
    let mut codes = [0u16; N];
    for (c, &l) in codes.iter_mut().zip(lengths.iter()) {
        if l > 0 {
            let v = next[usize::from(l)];
            next[usize::from(l)] += 1;
            *c = v.reverse_bits() >> (16 - u32::from(l));
        }
    }
    codes
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `data` in blocks of `block` bytes through the deflater, then inflated by libdeflate.
    fn round_trip(data: &[u8], block: usize) -> Vec<u8> {
        let mut out = Vec::new();
        let mut d = Deflater::new(&mut out);
        let blocks: Vec<&[u8]> = if data.is_empty() { vec![&[][..]] } else { data.chunks(block).collect() };
        for (i, b) in blocks.iter().enumerate() {
            d.block(&mut out, b, i + 1 == blocks.len());
        }
        d.finish(&mut out);
        let mut back = vec![0u8; data.len()];
        let n = libdeflater::Decompressor::new().zlib_decompress(&out, &mut back).expect("libdeflate reads the stream");
        assert_eq!(n, data.len());
        back
    }

    #[test]
    fn the_length_symbols_are_rfc_1951s() {
        for len in 3..=258usize {
            let s = usize::from(LENGTH_SYMBOL[len - 3]);
            assert!(usize::from(LENGTH_BASE[s]) <= len, "{len}");
            assert!(len - usize::from(LENGTH_BASE[s]) < 1 << LENGTH_EXTRA[s], "{len}");
            assert!(s == 28 || len < usize::from(LENGTH_BASE[s + 1]), "{len}");
        }
        assert_eq!(LENGTH_SYMBOL[258 - 3], 28);
        assert_eq!(LENGTH_SYMBOL[257 - 3], 27);
    }

    #[test]
    fn code_lengths_are_a_complete_code_within_the_limit_and_optimal_when_unconstrained() {
        let mut rng = crate::io::testing::Rng(77);
        let mut next = move || rng.next();
        for trial in 0..300 {
            let mut f = [0u32; 40];
            let n = 2 + trial % 38;
            for x in f.iter_mut().take(n) {
                // Skewed counts (powers of two and Fibonacci-like growth push the tree deep).
                *x = match trial % 3 {
                    0 => (next() % 1000) as u32,
                    1 => 1 << (next() % 24),
                    _ => 1 + (next() % 4) as u32,
                };
            }
            for limit in [7u32, 9, 14, 15] {
                let l = code_lengths(&f, limit);
                let used: Vec<usize> = (0..40).filter(|&s| f[s] > 0).collect();
                assert!(used.iter().all(|&s| l[s] >= 1 && u32::from(l[s]) <= limit));
                assert!((0..40).all(|s| (f[s] == 0) == (l[s] == 0)));
                if used.len() >= 2 {
                    // Kraft: a complete code sums to exactly 1.
                    let kraft: u64 = used.iter().map(|&s| 1u64 << (15 - l[s])).sum();
                    assert_eq!(kraft, 1 << 15, "trial {trial} limit {limit}: {l:?}");
                }
            }
        }
        // Unconstrained, the cost is the Huffman cost: brute force over all codes of 4 symbols.
        for f in [[1u32, 1, 1, 1], [1, 2, 3, 4], [1, 1, 2, 8], [5, 9, 12, 13], [1, 1, 1, 100]] {
            let l = code_lengths(&f, 15);
            let cost: u32 = (0..4).map(|s| f[s] * u32::from(l[s])).sum();
            let mut best = u32::MAX;
            for a in 1..4u32 {
                for b in 1..4u32 {
                    for c in 1..4u32 {
                        for d in 1..4u32 {
                            if [a, b, c, d].iter().map(|&x| 1u32 << (3 - x)).sum::<u32>() <= 8 {
                                best = best.min(f[0] * a + f[1] * b + f[2] * c + f[3] * d);
                            }
                        }
                    }
                }
            }
            assert_eq!(cost, best, "{f:?}: {l:?}");
        }
    }

    #[test]
    fn canonical_codes_follow_rfc_1951s_example() {
        // §3.2.2: lengths (3, 3, 3, 3, 3, 2, 4, 4) give 010 011 100 101 110 00 1110 1111.
        let codes = canonical_codes(&[3u8, 3, 3, 3, 3, 2, 4, 4]);
        let want = [0b010u16, 0b011, 0b100, 0b101, 0b110, 0b00, 0b1110, 0b1111];
        let lengths = [3u32, 3, 3, 3, 3, 2, 4, 4];
        for i in 0..8 {
            assert_eq!(codes[i], want[i].reverse_bits() >> (16 - lengths[i]), "symbol {i}");
        }
    }

    #[test]
    fn streams_of_every_kind_inflate_to_their_data() {
        let mut rng = crate::io::testing::Rng(4242);
        let mut next = move || rng.next();
        let mut cases: Vec<Vec<u8>> = vec![vec![], vec![0], vec![7], vec![0; 7], vec![0; 8], vec![0; 9], vec![0; 100_000], vec![255; 70_000]];
        // Runs of zeros of every length 1 … 600 between literals, at every offset from a word's start.
        let mut runs = Vec::new();
        for len in 1..600usize {
            runs.extend(std::iter::repeat_n(0u8, len));
            runs.extend((0..(len % 11) + 1).map(|i| (i + 1) as u8));
        }
        cases.push(runs);
        // Small residuals (a photograph's), noise (stored) and a mix.
        cases.push((0..300_000).map(|_| ((next() % 7) as u8).wrapping_sub(3)).collect());
        cases.push((0..200_000).map(|_| next() as u8).collect());
        cases.push((0..300_000).map(|i| if (i / 5000) % 2 == 0 { next() as u8 } else { 0 }).collect());
        for (i, data) in cases.iter().enumerate() {
            for block in [1usize, 5, 8, 4096, 65_535, 65_536, 1 << 20] {
                if block < 64 && data.len() > 20_000 {
                    continue;
                }
                assert_eq!(round_trip(data, block), *data, "case {i}, blocks of {block}");
            }
        }
        // Every coded block was the size counted for it, to the bit.
        assert_eq!(MISCOUNTED_BLOCKS.load(std::sync::atomic::Ordering::Relaxed), 0);
    }

    #[test]
    fn residuals_compress_like_a_huffman_code_and_noise_is_stored() {
        let mut rng = crate::io::testing::Rng(9);
        let mut next = move || rng.next();
        let residuals: Vec<u8> = (0..1 << 20).map(|_| ((next() % 5) as u8).wrapping_sub(2)).collect();
        let mut out = Vec::new();
        let mut d = Deflater::new(&mut out);
        d.block(&mut out, &residuals, true);
        d.finish(&mut out);
        // Five equally likely bytes and the end of block: the Huffman code's lengths are
        // 2, 2, 3, 3, 3 (3, 4 or 4 for the last two with the end of block), 2.6 bits a byte.
        let bits = out.len() as f64 * 8.0 / residuals.len() as f64;
        assert!((2.595..2.605).contains(&bits), "{bits} bits a byte");
        let noise: Vec<u8> = (0..200_000).map(|_| next() as u8).collect();
        let mut out = Vec::new();
        let mut d = Deflater::new(&mut out);
        d.block(&mut out, &noise, true);
        d.finish(&mut out);
        assert!(out.len() <= noise.len() + 5 * 4 + 6, "{}", out.len());
        // A flat run compresses to a few bytes per 258.
        let flat = vec![0u8; 1 << 20];
        let mut out = Vec::new();
        let mut d = Deflater::new(&mut out);
        d.block(&mut out, &flat, true);
        d.finish(&mut out);
        assert!(out.len() < flat.len() / 100, "{}", out.len());
    }
}
