use caustic_math::Rgb;

/// A linear RGB image, rows from the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<Rgb>,
}

impl Image {
    pub fn new(width: u32, height: u32) -> Self {
        Self { width, height, pixels: vec![Rgb::BLACK; (width * height) as usize] }
    }

    #[inline]
    pub fn get(&self, x: u32, y: u32) -> Rgb {
        self.pixels[(y * self.width + x) as usize]
    }

    /// Mean of all pixels per channel.
    pub fn mean(&self) -> Rgb {
        let mut s = [0.0f64; 3];
        for p in &self.pixels {
            s[0] += p.r as f64;
            s[1] += p.g as f64;
            s[2] += p.b as f64;
        }
        let n = self.pixels.len().max(1) as f64;
        Rgb::new((s[0] / n) as f32, (s[1] / n) as f32, (s[2] / n) as f32)
    }
}

/// A sum of f64 values kept exactly, in fixed point with 64 fractional bits in an i128.
///
/// Integer addition is associative, so the sums of disjoint ranges of passes, added in any grouping, are the same
/// bits as one sum over their union: pt and pppm slices rendered apart (`caustic merge`) make the image of one
/// render. Each value is cut to a multiple of 2^-64 (5.4e-20) toward zero before it is added, and a sum holds
/// magnitudes up to 2^63 (9.2e18); beyond that it saturates rather than wrap. An f64 sum of the same values would
/// lose more to rounding once it held millions of them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ExactSum(i128);

impl ExactSum {
    const SCALE: f64 = 18_446_744_073_709_551_616.0;

    /// Adds `x`, finite (a non-finite value adds nothing).
    pub fn add(&mut self, x: f64) {
        self.0 = self.0.saturating_add((x * Self::SCALE) as i128);
    }

    /// Adds another sum.
    pub fn merge(&mut self, other: ExactSum) {
        self.0 = self.0.saturating_add(other.0);
    }

    /// The sum, rounded to the nearest f64.
    pub fn value(self) -> f64 {
        self.0 as f64 / Self::SCALE
    }
}

/// Adds the sums `b` into `a`, element by element: the union of two disjoint sets of passes.
pub(crate) fn merge_sums(a: &mut [[ExactSum; 3]], b: &[[ExactSum; 3]]) {
    for (a, b) in a.iter_mut().zip(b) {
        for c in 0..3 {
            a[c].merge(b[c]);
        }
    }
}

/// Per-pixel exact sums ([`ExactSum`]), so that millions of samples add up without drift, in any grouping.
#[derive(Clone, Debug)]
pub struct Film {
    pub width: u32,
    pub height: u32,
    pub sum: Vec<[ExactSum; 3]>,
}

impl Film {
    pub fn new(width: u32, height: u32) -> Self {
        Self { width, height, sum: vec![[ExactSum::default(); 3]; (width * height) as usize] }
    }

    /// The image of the sums divided by `samples` per pixel.
    pub fn to_image(&self, samples: f64) -> Image {
        let inv = if samples > 0.0 { 1.0 / samples } else { 0.0 };
        Image {
            width: self.width,
            height: self.height,
            pixels: self
                .sum
                .iter()
                .map(|s| {
                    Rgb::new((s[0].value() * inv) as f32, (s[1].value() * inv) as f32, (s[2].value() * inv) as f32)
                })
                .collect(),
        }
    }
}
