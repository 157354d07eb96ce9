//! What the unit tests share (compiled for tests only).

/// The xorshift64 stream (shifts 13, 7, 17) from `seed`: the seeded randomness of the unit tests.
pub(crate) fn xorshift(mut seed: u64) -> impl FnMut() -> u64 {
    move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    }
}
