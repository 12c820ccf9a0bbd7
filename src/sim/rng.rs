//! A small seeded pseudo-random generator: xoshiro256** seeded through splitmix64,
//! with Box–Muller Gaussians and uniform unit vectors.
//!
//! Why not the `rand` crate: its API and its value streams change between
//! releases, and the simulator promises bit-identical output for a seed. The
//! algorithms here are fixed by their published reference code (Blackman &
//! Vigna, <https://prng.di.unimi.it/>), so a seed means the same numbers forever.
//! Only integer arithmetic and `ln`/`sqrt`/`sin`/`cos` are involved; the latter
//! come from the platform's libm, so streams are bit-reproducible for one
//! build target (and in practice across the usual ones).
//!
//! Not cryptographic; not for anything but simulation.

use nalgebra::SVector;

/// The splitmix64 increment (2⁶⁴/φ), from the reference implementation.
const SPLITMIX_GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

/// One splitmix64 step: advances `state` and returns the next output.
///
/// Used only to expand a 64-bit seed into xoshiro's 256-bit state, as the
/// xoshiro authors recommend (it never yields the all-zero state in practice,
/// and nearby seeds give unrelated states).
fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(SPLITMIX_GAMMA);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// xoshiro256** generator with a Box–Muller Gaussian on top.
///
/// `Clone` duplicates the stream exactly (including a cached Gaussian), which
/// is what a test that replays a run wants.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rng {
    s: [u64; 4],
    /// The second Box–Muller deviate of the last pair, returned by the next
    /// `gaussian()` call. Part of the state so that replays are exact.
    spare_gaussian_bits: Option<u64>,
}

impl Rng {
    /// A generator whose whole stream is determined by `seed`.
    pub fn seed_from(seed: u64) -> Self {
        let mut sm = seed;
        let s = [splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm)];
        // splitmix64 is a bijection of a counter, so four consecutive outputs
        // are never all zero (xoshiro's one forbidden state).
        debug_assert!(s.iter().any(|&w| w != 0));
        Self { s, spare_gaussian_bits: None }
    }

    /// An independent generator drawn from this one (seeded by its next output).
    ///
    /// Used to give separate purposes (geometry, noise) their own streams, so
    /// that changing how many noise samples are drawn never moves the geometry.
    pub fn fork(&mut self) -> Self {
        Self::seed_from(self.next_u64())
    }

    /// The next 64 uniformly distributed bits (xoshiro256** reference step).
    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// A uniform deviate in [0, 1) with 53 random bits (every representable
    /// multiple of 2⁻⁵³ equally likely).
    pub fn uniform(&mut self) -> f64 {
        // The top 53 bits are the best-mixed ones of xoshiro256**.
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A uniform deviate in [lo, hi).
    pub fn uniform_in(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// A standard normal deviate (Box–Muller, polar-free form).
    ///
    /// Deviates come in pairs; the second is cached and returned by the next
    /// call. Always finite: the radius uses 1 − U ∈ (0, 1], so ln never sees 0.
    pub fn gaussian(&mut self) -> f64 {
        if let Some(bits) = self.spare_gaussian_bits.take() {
            return f64::from_bits(bits);
        }
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        let radius = (-2.0 * u1.ln()).sqrt();
        let angle_rad = std::f64::consts::TAU * u2;
        // Stored as bits so that `Rng` can be `Eq` (the value is never NaN).
        self.spare_gaussian_bits = Some((radius * angle_rad.sin()).to_bits());
        radius * angle_rad.cos()
    }

    /// A direction drawn uniformly on the unit sphere of ℝᴰ (a normalised
    /// Gaussian vector, which is isotropic in any dimension).
    ///
    /// # Panics
    /// If `D == 0` (there is no unit vector in ℝ⁰).
    pub fn unit_vector<const D: usize>(&mut self) -> SVector<f64, D> {
        assert!(D > 0, "no unit vector exists in dimension 0");
        loop {
            let v = SVector::<f64, D>::from_fn(|_, _| self.gaussian());
            let norm = v.norm();
            // A norm this small has probability ~1e-24·D; redraw rather than
            // amplify round-off into a biased direction.
            if norm > 1e-12 {
                return v / norm;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Golden outputs from the published C reference of splitmix64 and
    /// xoshiro256**, transcribed to Python (arbitrary-precision integers masked
    /// to 64 bits) and run for seeds 0 and 42. Regenerate the same way.
    #[test]
    fn matches_reference_streams() {
        let check = |seed: u64, state: [u64; 4], outputs: [u64; 4]| {
            let mut rng = Rng::seed_from(seed);
            assert_eq!(rng.s, state, "seed {seed}: state");
            let got: Vec<u64> = (0..4).map(|_| rng.next_u64()).collect();
            assert_eq!(got, outputs, "seed {seed}: outputs");
        };
        check(
            0,
            [0xe220a8397b1dcdaf, 0x6e789e6aa1b965f4, 0x06c45d188009454f, 0xf88bb8a8724c81ec],
            [0x99ec5f36cb75f2b4, 0xbf6e1f784956452a, 0x1a5f849d4933e6e0, 0x6aa594f1262d2d2c],
        );
        check(
            42,
            [0xbdd732262feb6e95, 0x28efe333b266f103, 0x47526757130f9f52, 0x581ce1ff0e4ae394],
            [0x15780b2e0c2ec716, 0x6104d9866d113a7e, 0xae17533239e499a1, 0xecb8ad4703b360a1],
        );
    }

    #[test]
    fn same_seed_same_stream_and_clone_replays() {
        let mut a = Rng::seed_from(7);
        let mut b = Rng::seed_from(7);
        for _ in 0..100 {
            assert_eq!(a.gaussian().to_bits(), b.gaussian().to_bits());
        }
        // A clone taken between the two halves of a Box–Muller pair replays both.
        a.gaussian();
        let mut c = a.clone();
        for _ in 0..10 {
            assert_eq!(a.gaussian().to_bits(), c.gaussian().to_bits());
        }
        assert_ne!(Rng::seed_from(7).next_u64(), Rng::seed_from(8).next_u64());
    }

    #[test]
    fn uniform_is_in_unit_interval_with_the_right_mean() {
        let mut rng = Rng::seed_from(1);
        let n = 200_000;
        let mut sum = 0.0;
        for _ in 0..n {
            let u = rng.uniform();
            assert!((0.0..1.0).contains(&u));
            sum += u;
        }
        // Standard error of the mean is 1/sqrt(12 n) ≈ 6.5e-4; allow 5 of them.
        assert!((sum / n as f64 - 0.5).abs() < 3.3e-3);
    }

    #[test]
    fn gaussian_has_unit_variance_and_zero_mean() {
        let mut rng = Rng::seed_from(2);
        let n = 200_000;
        let (mut sum, mut sum_sq) = (0.0, 0.0);
        for _ in 0..n {
            let g = rng.gaussian();
            assert!(g.is_finite());
            sum += g;
            sum_sq += g * g;
        }
        let mean = sum / n as f64;
        let var = sum_sq / n as f64 - mean * mean;
        // Standard errors: 1/sqrt(n) ≈ 2.2e-3 for the mean, sqrt(2/n) ≈ 3.2e-3
        // for the variance; allow 5 of them.
        assert!(mean.abs() < 0.011, "mean {mean}");
        assert!((var - 1.0).abs() < 0.016, "variance {var}");
    }

    #[test]
    fn unit_vectors_are_unit_and_isotropic() {
        let mut rng = Rng::seed_from(3);
        let n = 50_000;
        let mut mean = SVector::<f64, 3>::zeros();
        for _ in 0..n {
            let v = rng.unit_vector::<3>();
            assert!((v.norm() - 1.0).abs() < 1e-14);
            mean += v;
        }
        mean /= n as f64;
        // Each component has variance 1/3; standard error ≈ 2.6e-3.
        assert!(mean.norm() < 0.015, "mean direction {mean}");
        let v2 = rng.unit_vector::<2>();
        assert!((v2.norm() - 1.0).abs() < 1e-14);
    }
}
