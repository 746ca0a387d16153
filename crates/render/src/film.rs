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

/// Per-pixel sums in f64, so that millions of samples add up without the
/// drift of f32 accumulation.
#[derive(Clone, Debug)]
pub struct Film {
    pub width: u32,
    pub height: u32,
    pub sum: Vec<[f64; 3]>,
}

impl Film {
    pub fn new(width: u32, height: u32) -> Self {
        Self { width, height, sum: vec![[0.0; 3]; (width * height) as usize] }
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
                .map(|s| Rgb::new((s[0] * inv) as f32, (s[1] * inv) as f32, (s[2] * inv) as f32))
                .collect(),
        }
    }
}
