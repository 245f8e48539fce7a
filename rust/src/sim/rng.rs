//! The measurement-noise generator: xoshiro256** seeded by splitmix64.
//!
//! ```text
//!   splitmix64:  z ← z + 0x9E3779B97F4A7C15;  x = z;
//!                x ← (x ⊕ (x ≫ 30))·0xBF58476D1CE4E5B9;  x ← (x ⊕ (x ≫ 27))·0x94D049BB133111EB;
//!                return x ⊕ (x ≫ 31)
//!   state        s₀..s₃ = four successive splitmix64 outputs of the seed
//!   xoshiro256**: r = rotl(s₁·5, 7)·9;  t = s₁ ≪ 17;  s₂ ⊕= s₀; s₃ ⊕= s₁; s₁ ⊕= s₂; s₀ ⊕= s₃;
//!                s₂ ⊕= t;  s₃ = rotl(s₃, 45);  return r
//!   uniform      r ∈ [−1, 1):  r = 2·(next ≫ 11)·2⁻⁵³ − 1
//! ```
//!
//! All products wrap modulo 2⁶⁴. The NumPy twin (`smartbeam_rs.reference.sim`)
//! implements the same recurrences with Python integers and reproduces every draw
//! bit for bit.

/// One step of splitmix64 on `state`, returning the next output.
pub fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The xoshiro256** generator (Blackman & Vigna 2018).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Xoshiro256 {
    s: [u64; 4],
}

impl Xoshiro256 {
    /// The generator whose state is four successive splitmix64 outputs of `seed`.
    pub fn from_seed(seed: u64) -> Self {
        let mut z = seed;
        let s = [splitmix64(&mut z), splitmix64(&mut z), splitmix64(&mut z), splitmix64(&mut z)];
        Xoshiro256 { s }
    }

    /// The next 64 random bits.
    #[inline]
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

    /// A uniform draw in `[−1, 1)` with 53 random bits.
    #[inline]
    pub fn uniform_pm1(&mut self) -> f64 {
        2.0 * ((self.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)) - 1.0
    }

    /// The noise of one measurement of noise-free value `clean`, `(ρ|clean| + α)·r` with `r`
    /// the next [`Self::uniform_pm1`] draw: the noise law of [`crate::sim`] (the SIMD lanes
    /// of the batch apply it with the same operations).
    #[inline(always)]
    pub fn noise(&mut self, relative: f64, absolute: f64, clean: f64) -> f64 {
        (relative * clean.abs() + absolute) * self.uniform_pm1()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix64_matches_the_published_sequence() {
        // Reference outputs of Vigna's splitmix64.c for seed 1234567.
        let mut z = 1_234_567u64;
        let got: Vec<u64> = (0..3).map(|_| splitmix64(&mut z)).collect();
        assert_eq!(got, vec![6_457_827_717_110_365_317, 3_203_168_211_198_807_973, 9_817_491_932_198_370_423]);
    }

    #[test]
    fn uniform_draws_fill_the_interval_with_the_right_moments() {
        let mut rng = Xoshiro256::from_seed(7);
        let n = 200_000;
        let draws: Vec<f64> = (0..n).map(|_| rng.uniform_pm1()).collect();
        assert!(draws.iter().all(|r| (-1.0..1.0).contains(r)));
        let mean = draws.iter().sum::<f64>() / n as f64;
        let var = draws.iter().map(|r| r * r).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var - 1.0 / 3.0).abs() < 0.01, "{var}");
    }

    #[test]
    fn different_seeds_give_different_streams() {
        let (mut a, mut b) = (Xoshiro256::from_seed(0), Xoshiro256::from_seed(1));
        assert!((0..8).any(|_| a.next_u64() != b.next_u64()));
    }
}
