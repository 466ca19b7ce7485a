//! The workspace's one mixing of seeds into well-spread numbers: SplitMix64's output function
//! (Steele, Lea and Flood 2014), for reproducible draws from a seed and an index (a frame's
//! noise, a camera's phase, a driver's dropped frames) without a generator's state.

/// SplitMix64's output function of `z`.
pub fn split_mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// `bits` as a uniform number in [0, 1): its top 53 bits.
pub fn unit_interval(bits: u64) -> f64 {
    (bits >> 11) as f64 / (1u64 << 53) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gives_splitmix64s_published_first_output() {
        // SplitMix64 seeded with 0: its state steps by the golden gamma, the first output is
        // 0xE220A8397B1DCDAF.
        assert_eq!(split_mix64(0x9E37_79B9_7F4A_7C15), 0xE220_A839_7B1D_CDAF);
        assert!((0.0..1.0).contains(&unit_interval(u64::MAX)));
        assert_eq!(unit_interval(0), 0.0);
    }
}
