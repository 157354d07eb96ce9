//! What the CPU can run: the one check behind every hand-vectorised loop of the crate.

/// Whether the CPU runs the versions of the hot loops compiled with FMA, SSE4.1 and AVX2 (the
/// Hough gather and the butterfly of line selection, the corrections of points four at a time):
/// there `mul_add` and `round_ties_even` are single instructions instead of library calls, a vote
/// is one 8-lane addition, and four points are corrected in one vector. The results are the same
/// either way.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("fma") && std::arch::is_x86_feature_detected!("sse4.1") && std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether the CPU also runs the builds compiled with AVX-512 (F, VL, BW and DQ) on top of
/// [`has_avx2_fma`]'s features: the Hough gather, whose votes are then targeted sixteen points to
/// a vector, and the corrections of points eight at a time ([`Lanes::Eight`]). The results are
/// the same either way.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) fn has_avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        has_avx2_fma()
            && std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512vl")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("avx512dq")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// How many f64 lanes the hand-vectorised corrections of points use: eight (AVX-512), four
/// (AVX2) or one. Every width gives the same bits; tests run each the CPU has.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Lanes {
    One,
    Four,
    Eight,
}

impl Lanes {
    /// The widest this CPU runs.
    pub(crate) fn widest() -> Self {
        if has_avx512() {
            Lanes::Eight
        } else if has_avx2_fma() {
            Lanes::Four
        } else {
            Lanes::One
        }
    }

    /// Every width this CPU runs, narrowest first (for tests).
    #[cfg(test)]
    pub(crate) fn all() -> Vec<Self> {
        [Lanes::One, Lanes::Four, Lanes::Eight].into_iter().filter(|&l| l <= Self::widest()).collect()
    }
}
