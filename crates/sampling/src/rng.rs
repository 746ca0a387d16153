use caustic_math::Vec2;

/// A source of uniform numbers in `[0, 1)` for one path.
///
/// Kernels are generic over `Sampler` so that low-discrepancy sequences can
/// replace the default generator without dynamic dispatch in the hot loop.
pub trait Sampler {
    /// The next uniform number in `[0, 1)`.
    fn next_1d(&mut self) -> f32;

    /// The next pair of uniform numbers in `[0, 1)^2`.
    #[inline]
    fn next_2d(&mut self) -> Vec2 {
        let x = self.next_1d();
        let y = self.next_1d();
        Vec2::new(x, y)
    }
}

/// PCG32 (O'Neill 2014) whose state and stream are derived from
/// `(seed, pass, index)` by a 64-bit finaliser, so that every path owns an
/// independent, reproducible stream.
#[derive(Clone, Debug)]
pub struct PathRng {
    state: u64,
    inc: u64,
}

/// The splitmix64 finaliser: a bijective mix with full avalanche.
#[inline]
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl PathRng {
    /// The generator of path `index` in pass `pass` of a render seeded `seed`.
    #[inline]
    pub fn new(seed: u64, pass: u64, index: u64) -> Self {
        let a = mix64(seed ^ 0x9e37_79b9_7f4a_7c15);
        let b = mix64(a ^ pass.wrapping_mul(0xd1b5_4a32_d192_ed03));
        let c = mix64(b ^ index.wrapping_mul(0x8cb9_2ba7_2f3d_8dd7));
        let mut rng = PathRng { state: 0, inc: (mix64(c ^ 0x5851_f42d_4c95_7f2d) << 1) | 1 };
        rng.next_u32();
        rng.state = rng.state.wrapping_add(c);
        rng.next_u32();
        rng
    }

    /// The next 32 random bits.
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    /// A uniform f64 in `[0, 1)` with 53 random bits.
    #[inline]
    pub fn next_f64(&mut self) -> f64 {
        let hi = (self.next_u32() as u64) << 21;
        let lo = (self.next_u32() >> 11) as u64;
        (hi | lo) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

impl Sampler for PathRng {
    /// 24 random bits scaled into `[0, 1)`: every value is exactly
    /// representable, and 1.0 is never returned.
    #[inline]
    fn next_1d(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let mut a = PathRng::new(1, 2, 3);
        let mut b = PathRng::new(1, 2, 3);
        let mut c = PathRng::new(1, 2, 4);
        let mut d = PathRng::new(1, 3, 3);
        let va: Vec<u32> = (0..8).map(|_| a.next_u32()).collect();
        let vb: Vec<u32> = (0..8).map(|_| b.next_u32()).collect();
        let vc: Vec<u32> = (0..8).map(|_| c.next_u32()).collect();
        let vd: Vec<u32> = (0..8).map(|_| d.next_u32()).collect();
        assert_eq!(va, vb);
        assert_ne!(va, vc);
        assert_ne!(va, vd);
    }

    #[test]
    fn uniform_mean_and_range() {
        let mut r = PathRng::new(7, 0, 0);
        let n = 200_000;
        let mut sum = 0.0f64;
        for _ in 0..n {
            let x = r.next_1d();
            assert!((0.0..1.0).contains(&x));
            sum += x as f64;
        }
        // The mean of n uniforms has standard deviation sqrt(1/12/n) ~ 6.5e-4.
        assert!((sum / n as f64 - 0.5).abs() < 5.0 * (1.0f64 / 12.0 / n as f64).sqrt());
    }
}
