use glam::Vec3;

/// A ray `o + t d` for `t` in `(0, t_max)`.
///
/// The direction is not required to be normalised by this type, but every
/// ray that the renderer traces has a unit direction so that `t` is a distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub o: Vec3,
    pub d: Vec3,
    pub t_max: f32,
}

impl Ray {
    /// A ray without an upper bound.
    #[inline]
    pub fn new(o: Vec3, d: Vec3) -> Self {
        Self { o, d, t_max: f32::INFINITY }
    }

    /// A ray that ends at `t_max`.
    #[inline]
    pub fn with_max(o: Vec3, d: Vec3, t_max: f32) -> Self {
        Self { o, d, t_max }
    }

    /// The point at parameter `t`.
    #[inline]
    pub fn at(&self, t: f32) -> Vec3 {
        self.o + t * self.d
    }
}
