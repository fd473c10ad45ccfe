//! A seeded, deterministic pseudo-random generator: xoshiro256** seeded by
//! SplitMix64, as recommended by their authors (Blackman & Vigna, "Scrambled
//! linear pseudorandom number generators", 2021; <https://prng.di.unimi.it/>).
//!
//! Written here rather than taken from `rand` so the sensor noise and the
//! intermittent drop-outs are bit-reproducible from the rig seed alone, with
//! no dependency whose stream could change between versions.

/// SplitMix64: one 64-bit state, used to expand a seed into xoshiro's state.
#[derive(Debug, Clone)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// The next output.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// xoshiro256**: 256-bit state, period 2²⁵⁶ − 1.
///
/// # Real-time
/// Every method is allocation-free and O(1).
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
    spare: Option<f64>,
}

impl Rng {
    /// A generator whose state is four SplitMix64 outputs of `seed` (never
    /// the all-zero state).
    pub fn seed_from(seed: u64) -> Rng {
        let mut sm = SplitMix64(seed);
        Rng {
            s: [sm.next_u64(), sm.next_u64(), sm.next_u64(), sm.next_u64()],
            spare: None,
        }
    }

    /// A generator with the given raw state (must not be all zero).
    pub fn from_state(s: [u64; 4]) -> Rng {
        Rng { s, spare: None }
    }

    /// The next 64-bit output.
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in `[0, 1)` with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal by the Box–Muller transform; each pair of uniforms
    /// gives two normals, the second kept for the next call (deterministic:
    /// the sequence depends only on the seed and the number of calls).
    pub fn gaussian(&mut self) -> f64 {
        if let Some(g) = self.spare.take() {
            return g;
        }
        let u1 = 1.0 - self.uniform(); // (0, 1]: ln is finite
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let (sin, cos) = (core::f64::consts::TAU * u2).sin_cos();
        self.spare = Some(r * sin);
        r * cos
    }

    /// Uniform integer in `lo..=hi` (by rejection-free multiply-shift; the
    /// bias is below 2⁻³² for the small ranges used here).
    pub fn range_u32(&mut self, lo: u32, hi: u32) -> u32 {
        if hi <= lo {
            return lo;
        }
        let span = (hi - lo) as u64 + 1;
        lo + (((self.next_u64() >> 32) * span) >> 32) as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Reference outputs of the authors' C code (splitmix64.c, xoshiro256starstar.c).
    #[test]
    fn splitmix64_matches_reference_stream() {
        let mut sm = SplitMix64(1234567);
        let got: Vec<u64> = (0..3).map(|_| sm.next_u64()).collect();
        assert_eq!(
            got,
            [
                6457827717110365317,
                3203168211198807973,
                9817491932198370423
            ]
        );
    }

    #[test]
    fn xoshiro256starstar_matches_reference_stream() {
        let mut r = Rng::from_state([1, 2, 3, 4]);
        let got: Vec<u64> = (0..4).map(|_| r.next_u64()).collect();
        assert_eq!(got, [11520, 0, 1509978240, 1215971899390074240]);
    }

    #[test]
    fn gaussian_has_unit_variance_and_zero_mean() {
        let mut r = Rng::seed_from(7);
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let g = r.gaussian();
            s += g;
            s2 += g * g;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "var {var}");
    }

    #[test]
    fn range_covers_both_ends() {
        let mut r = Rng::seed_from(3);
        let mut seen = [false; 4];
        for _ in 0..1000 {
            seen[(r.range_u32(2, 5) - 2) as usize] = true;
        }
        assert_eq!(seen, [true; 4]);
    }
}
