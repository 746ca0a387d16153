use caustic_math::{Ray, Vec2, Vec3};
use caustic_sampling::warp;

/// A perspective camera: a pinhole, or a thin lens when `aperture_radius`
/// is positive, focused at `focus_distance` along the view direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub position: Vec3,
    /// Unit view direction.
    pub forward: Vec3,
    /// Unit vector to the right of the image.
    pub right: Vec3,
    /// Unit vector to the top of the image.
    pub up: Vec3,
    /// Full vertical field of view in radians.
    pub fov_y: f32,
    /// Lens radius in scene units; 0 is a pinhole.
    pub aperture_radius: f32,
    /// Distance of the plane in focus.
    pub focus_distance: f32,
    pub width: u32,
    pub height: u32,
}

impl Camera {
    /// A camera at `position` looking at `target`; `up` need not be
    /// perpendicular to the view direction. Returns `None` for a degenerate
    /// frame (target at the eye, or `up` parallel to the view).
    pub fn look_at(position: Vec3, target: Vec3, up: Vec3, fov_y: f32, width: u32, height: u32) -> Option<Self> {
        let forward = (target - position).try_normalize()?;
        let right = forward.cross(up).try_normalize()?;
        let up = right.cross(forward);
        let focus_distance = (target - position).length();
        Some(Self { position, forward, right, up, fov_y, aperture_radius: 0.0, focus_distance, width, height })
    }

    /// Width over height.
    pub fn aspect(&self) -> f32 {
        self.width as f32 / self.height as f32
    }

    /// The primary ray through the film position `film` (in pixels, origin at
    /// the top-left corner, y down), with `u_lens` choosing a point on the lens.
    #[inline]
    pub fn generate_ray(&self, film: Vec2, u_lens: Vec2) -> Ray {
        self.projection().generate_ray(film, u_lens)
    }

    /// Side length of one pixel's footprint at distance `distance` along the
    /// view axis.
    #[inline]
    pub fn pixel_footprint(&self, distance: f32) -> f32 {
        self.projection().pixel_footprint(distance)
    }

    /// The camera with the tangent of its half field of view worked out once,
    /// for loops that generate many rays or footprints (the results are the
    /// same bits as [`Camera::generate_ray`]'s and [`Camera::pixel_footprint`]'s).
    #[inline]
    pub fn projection(&self) -> Projection<'_> {
        Projection { camera: self, tan_half: (0.5 * self.fov_y).tan() }
    }
}

/// A [`Camera`] with `tan(fov_y / 2)` computed, from [`Camera::projection`].
#[derive(Clone, Copy, Debug)]
pub struct Projection<'a> {
    camera: &'a Camera,
    tan_half: f32,
}

impl Projection<'_> {
    /// [`Camera::generate_ray`].
    #[inline]
    pub fn generate_ray(&self, film: Vec2, u_lens: Vec2) -> Ray {
        let c = self.camera;
        let tan_half = self.tan_half;
        let sx = (2.0 * film.x / c.width as f32 - 1.0) * tan_half * c.aspect();
        let sy = (1.0 - 2.0 * film.y / c.height as f32) * tan_half;
        let dir = (c.forward + sx * c.right + sy * c.up).normalize();
        if c.aperture_radius <= 0.0 {
            return Ray::new(c.position, dir);
        }
        let focus = c.position + dir * (c.focus_distance / dir.dot(c.forward));
        let lens = warp::concentric_disk(u_lens) * c.aperture_radius;
        let origin = c.position + lens.x * c.right + lens.y * c.up;
        Ray::new(origin, (focus - origin).normalize())
    }

    /// [`Camera::pixel_footprint`].
    #[inline]
    pub fn pixel_footprint(&self, distance: f32) -> f32 {
        2.0 * self.tan_half * distance / self.camera.height as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_centre_ray_looks_at_the_target() {
        let c = Camera::look_at(Vec3::ZERO, Vec3::new(0.0, 0.0, -5.0), Vec3::Y, 0.8, 200, 100).unwrap();
        let r = c.generate_ray(Vec2::new(100.0, 50.0), Vec2::splat(0.5));
        assert!((r.d - Vec3::new(0.0, 0.0, -1.0)).length() < 1e-5);
        // The top edge of the image is half the field of view above the axis.
        let top = c.generate_ray(Vec2::new(100.0, 0.0), Vec2::ZERO);
        assert!((top.d.y.atan2(-top.d.z) - 0.4).abs() < 1e-5);
        let right = c.generate_ray(Vec2::new(200.0, 50.0), Vec2::ZERO);
        assert!(right.d.x > 0.0);
    }

    #[test]
    fn a_thin_lens_keeps_the_focus_plane_sharp() {
        let mut c = Camera::look_at(Vec3::ZERO, Vec3::new(0.0, 0.0, -5.0), Vec3::Y, 0.8, 64, 64).unwrap();
        c.aperture_radius = 0.2;
        let film = Vec2::new(20.0, 40.0);
        let pinhole = Camera { aperture_radius: 0.0, ..c }.generate_ray(film, Vec2::ZERO);
        let target = pinhole.at(5.0 / pinhole.d.dot(c.forward));
        for u in [Vec2::new(0.1, 0.9), Vec2::new(0.7, 0.3)] {
            let r = c.generate_ray(film, u);
            let t = (target - r.o).dot(r.d);
            assert!((r.at(t) - target).length() < 1e-4);
        }
    }
}
