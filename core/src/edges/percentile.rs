//! The quantiles of Canny's thresholds (Alg. 2): the paper's `nth_element` of the gradient
//! norms, and both thresholds at once by a radix selection.

/// The `lo`- and `hi`-quantiles of `values` (`lo` ≤ `hi`), each as [`percentile`] gives it, by
/// a radix selection on both threads: a histogram of the upper 16 bits of every value's
/// order key ([`order_key`]) gives the bucket of each rank, and one of the lower 16 bits of the
/// values in those buckets gives the value. The same values as `select_nth_unstable` under
/// `total_cmp` (tested), without a copy to partition.
pub(super) fn percentile_pair(values: &[f32], lo: f64, hi: f64) -> (f32, f32) {
    if values.is_empty() || !(lo <= hi) {
        return (percentile(values, lo), percentile(values, hi));
    }
    let n = values.len();
    let (kl, kh) = (((lo * n as f64).floor() as usize).min(n - 1), ((hi * n as f64).floor() as usize).min(n - 1));
    let chunk = n.div_ceil(rayon::current_num_threads().max(1)).max(1 << 16);
    let upper = histogram(values, chunk, |key| Some((key >> 16) as usize));
    // The bucket of rank k and the rank of k within it.
    let find = |hist: &[u32], k: usize| -> (usize, usize) {
        let mut below = 0usize;
        for (b, &c) in hist.iter().enumerate() {
            if below + c as usize > k {
                return (b, k - below);
            }
            below += c as usize;
        }
        (hist.len() - 1, 0)
    };
    let value_of = |k: usize| -> f32 {
        let (bucket, rank) = find(&upper, k);
        let lower = histogram(values, chunk, |key| ((key >> 16) as usize == bucket).then_some((key & 0xffff) as usize));
        let (low_bits, _) = find(&lower, rank);
        from_order_key(((bucket as u32) << 16) | low_bits as u32)
    };
    let high = value_of(kh);
    let low = if kl == kh { high } else { value_of(kl) };
    (low, high)
}

/// Buckets of a 16-bit digit.
const BUCKETS: usize = 1 << 16;

/// The histogram of the 16-bit `digit` of the order keys of `values` ([`order_key`]; `None`:
/// not counted), chunks of `chunk` values on every thread.
fn histogram(values: &[f32], chunk: usize, digit: impl Fn(u32) -> Option<usize> + Sync) -> Vec<u32> {
    use rayon::prelude::*;
    values
        .par_chunks(chunk)
        .map(|c| {
            let mut h = vec![0u32; BUCKETS];
            for &v in c {
                if let Some(d) = digit(order_key(v)) {
                    h[d] += 1;
                }
            }
            h
        })
        .reduce_with(|mut a, b| {
            a.iter_mut().zip(b).for_each(|(a, b)| *a += b);
            a
        })
        .unwrap_or_default()
}

/// A key whose unsigned order is `f32::total_cmp`'s: the sign bit flipped for positive values
/// (and +0, +NaN), every bit flipped for negative ones.
#[inline(always)]
fn order_key(v: f32) -> u32 {
    let b = v.to_bits();
    if b >> 31 == 1 {
        !b
    } else {
        b | 0x8000_0000
    }
}

/// The value of an [`order_key`].
fn from_order_key(k: u32) -> f32 {
    f32::from_bits(if k >> 31 == 1 { k & 0x7fff_ffff } else { !k })
}

/// The value of rank ⌊q·N⌋ of `values` in increasing order (the paper's `nth_element`).
pub fn percentile(values: &[f32], q: f64) -> f32 {
    if values.is_empty() {
        return 0.0;
    }
    let mut v = values.to_vec();
    let k = ((q * values.len() as f64).floor() as usize).min(values.len() - 1);
    let (_, x, _) = v.select_nth_unstable_by(k, |a, b| a.total_cmp(b));
    *x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_percentile_pair_is_the_nth_element_of_both() {
        let mut next = crate::testing::xorshift(31337);
        let by_sort = |v: &[f32], q: f64| {
            let mut s = v.to_vec();
            s.sort_by(|a, b| a.total_cmp(b));
            s[((q * v.len() as f64).floor() as usize).min(v.len() - 1)]
        };
        for n in [1usize, 2, 3, 17, 1000, 70_001, 300_000] {
            // Gradient norms (non-negative, many ties), then every kind of value: negative,
            // signed zeros, infinities, NaN of both signs, subnormals.
            let mut v: Vec<f32> = (0..n).map(|_| (next() % 4000) as f32 * 0.25).collect();
            if n > 10 {
                v[1] = -0.0;
                v[2] = f32::INFINITY;
                v[3] = f32::NAN;
                v[4] = -f32::NAN;
                v[5] = -3.5;
                v[6] = f32::NEG_INFINITY;
                v[7] = 1e-42;
                v[8] = f32::from_bits(next() as u32);
            }
            for (lo, hi) in [(0.0, 1.0), (0.4, 0.8), (0.7, 0.7), (0.999, 0.9999), (0.0, 0.0), (0.5, 0.51)] {
                let (l, h) = percentile_pair(&v, lo, hi);
                assert_eq!((l.to_bits(), h.to_bits()), (by_sort(&v, lo).to_bits(), by_sort(&v, hi).to_bits()), "n = {n}, {lo}, {hi}");
            }
        }
        for x in [0.0f32, -0.0, 1.0, -1.0, f32::MAX, f32::MIN, f32::INFINITY, f32::NEG_INFINITY, 1e-45, -1e-45] {
            assert_eq!(from_order_key(order_key(x)).to_bits(), x.to_bits());
        }
    }

    #[test]
    fn percentile_is_nth_element() {
        let v: Vec<f32> = (0..10).rev().map(|i| i as f32).collect();
        assert_eq!(percentile(&v, 0.7), 7.0);
        assert_eq!(percentile(&v, 0.0), 0.0);
        assert_eq!(percentile(&v, 0.99), 9.0);
    }
}
