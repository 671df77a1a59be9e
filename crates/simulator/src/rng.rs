//! Deterministic noise. Every random value is a pure function of (seed, stream, index), so the
//! output never depends on how rayon splits the work, and a drive can be regenerated exactly.

/// The SplitMix64 finaliser: a bijective mix of 64 bits.
#[must_use]
pub const fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Independent noise streams, one per use, so adding a use never shifts another's values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Stream {
    LidarRange = 1,
    LidarDropout = 2,
    LidarIntensity = 3,
    CameraPixel = 4,
    Imu = 5,
    Odometry = 6,
    Gnss = 7,
    BoundaryNoise = 8,
}

/// Counter-based noise generator seeded by `--seed`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Noise {
    seed: u64,
}

impl Noise {
    /// A generator for `seed`.
    #[must_use]
    pub const fn new(seed: u64) -> Self {
        Self { seed: mix(seed) }
    }

    /// 64 random bits for `(stream, index)`.
    #[must_use]
    pub fn bits(&self, stream: Stream, index: u64) -> u64 {
        mix(mix(self.seed ^ (stream as u64).wrapping_mul(0xd6e8_feb8_6659_fd93)) ^ index)
    }

    /// Uniform in [0, 1).
    #[must_use]
    pub fn uniform(&self, stream: Stream, index: u64) -> f64 {
        (self.bits(stream, index) >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Approximately standard normal, cheaply: the sum of four 16-bit uniforms (Irwin–Hall),
    /// scaled to unit variance. Tails end at ±3.46σ; used for per-pixel camera noise, where
    /// it saves the transcendental functions of Box–Muller on millions of values per frame.
    #[must_use]
    pub fn gaussian_fast(&self, stream: Stream, index: u64) -> f64 {
        let b = self.bits(stream, index);
        let sum = (b & 0xffff) + ((b >> 16) & 0xffff) + ((b >> 32) & 0xffff) + (b >> 48);
        // Mean 2 × 65535, variance 4 × 65536² / 12.
        (sum as f64 - 131_070.0) * (3.0_f64.sqrt() / 65_536.0)
    }

    /// Standard normal (Box–Muller over two uniforms of the index).
    #[must_use]
    pub fn gaussian(&self, stream: Stream, index: u64) -> f64 {
        let u1 = self.uniform(stream, index.wrapping_mul(2));
        let u2 = self.uniform(stream, index.wrapping_mul(2).wrapping_add(1));
        let r = (-2.0 * (1.0 - u1).ln()).sqrt();
        r * (std::f64::consts::TAU * u2).cos()
    }
}

/// A small sequential generator (for laying out the scene, where order is fixed).
#[derive(Debug, Clone)]
pub struct SplitMix {
    state: u64,
}

impl SplitMix {
    /// Starts at `seed`.
    #[must_use]
    pub const fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let u = (mix(self.state) >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
        lo + (hi - lo) * u
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_noise_has_unit_variance_and_depends_only_on_its_index() {
        let n = Noise::new(7);
        let xs: Vec<f64> = (0..20_000).map(|i| n.gaussian(Stream::Imu, i)).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(mean.abs() < 0.03, "mean {mean}");
        assert!((var - 1.0).abs() < 0.05, "variance {var}");
        assert_eq!(
            n.gaussian(Stream::Imu, 12_345).to_bits(),
            xs[12_345].to_bits()
        );
        assert_ne!(Noise::new(8).bits(Stream::Imu, 1), n.bits(Stream::Imu, 1));
        let fast: Vec<f64> = (0..20_000)
            .map(|i| n.gaussian_fast(Stream::CameraPixel, i))
            .collect();
        let var = fast.iter().map(|x| x * x).sum::<f64>() / fast.len() as f64;
        assert!((var - 1.0).abs() < 0.05, "fast variance {var}");
    }
}
