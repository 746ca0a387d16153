//! Light sources. Every light can be sampled from a reference point (next
//! event estimation in the path tracer) and can emit photons.
//!
//! | kind | parameters | quantity |
//! |---|---|---|
//! | point | position, intensity I | W/sr |
//! | spot | position, direction, intensity I, inner and outer cone angles | W/sr on the axis, glTF falloff |
//! | directional | direction of travel, irradiance E | W/m^2 on a surface facing it |
//! | area | an emissive triangle mesh, radiance L of its material | W m^-2 sr^-1 from front faces |
//! | sphere | centre, radius, radiance L | W m^-2 sr^-1 outward |
//! | environment | an equirectangular image or a constant (`environment.rs`) | W m^-2 sr^-1 arriving from infinitely far |

use crate::environment::Environment;
use crate::texture::{TextureRef, Textures, NO_TEXTURE};
use caustic_math::{Frame, Rgb, Vec2, Vec3, PI};
use caustic_sampling::warp;
use std::sync::Arc;

/// Index of a light in the scene's light table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct LightId(pub u32);

/// One triangle of an area light, with its unit front normal, area and
/// texture coordinates (sets 0 and 1, for an emissive texture).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EmitterTriangle {
    pub p: [Vec3; 3],
    pub n: Vec3,
    pub area: f32,
    pub uv: [[Vec2; 3]; 2],
}

/// An area light's emissive texture, which multiplies its radiance, and the
/// texture's mean over the light's triangles, which its power is scaled by.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EmissionMap {
    pub texture: TextureRef,
    pub mean: Rgb,
}

/// A light source. Area lights refer to a contiguous range of
/// [`EmitterTriangle`]s held by the [`LightSet`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Light {
    Point {
        position: Vec3,
        intensity: Rgb,
    },
    Spot {
        position: Vec3,
        direction: Vec3,
        intensity: Rgb,
        cos_inner: f32,
        cos_outer: f32,
    },
    Directional {
        direction: Vec3,
        irradiance: Rgb,
    },
    /// `texture` indexes [`LightSet::emission_maps`], or is [`NO_TEXTURE`].
    Area {
        first: u32,
        count: u32,
        radiance: Rgb,
        area: f32,
        texture: u32,
    },
    Sphere {
        center: Vec3,
        radius: f32,
        radiance: Rgb,
    },
    /// The scene's [`LightSet::environment`].
    Environment,
}

/// Incident light sampled towards a reference point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightSample {
    /// Unit direction from the reference point to the light.
    pub wi: Vec3,
    /// Distance to the sampled point (infinite for a directional light).
    pub distance: f32,
    /// Radiance arriving along `wi` (for delta lights: irradiance at normal
    /// incidence, i.e. already divided by the delta's pdf).
    pub li: Rgb,
    /// Solid-angle density of `wi`; 1 for delta lights.
    pub pdf: f32,
    pub delta: bool,
}

/// A photon leaving a light: origin, unit direction and flux.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EmittedPhoton {
    pub origin: Vec3,
    pub direction: Vec3,
    /// Surface normal at the origin for area and sphere lights (used to
    /// offset the first ray); zero for points.
    pub normal: Vec3,
    pub flux: Rgb,
}

/// The glTF spot falloff: `clamp((cos - cos_outer) / (cos_inner - cos_outer))^2`.
#[inline]
pub fn spot_falloff(cos: f32, cos_inner: f32, cos_outer: f32) -> f32 {
    let t = ((cos - cos_outer) / (cos_inner - cos_outer).max(1e-3)).clamp(0.0, 1.0);
    t * t
}

/// All lights, the triangles of the area lights, and the scene's bounding
/// sphere, which directional lights need to emit photons.
#[derive(Clone, Debug, Default)]
pub struct LightSet {
    pub lights: Vec<Light>,
    pub emitters: Vec<EmitterTriangle>,
    /// Per area light, the cumulative area of its triangles divided by the
    /// light's total area (the last entry of a light's range is 1).
    pub emitter_cdf: Vec<f32>,
    pub scene_center: Vec3,
    pub scene_radius: f32,
    pub emission_maps: Vec<EmissionMap>,
    /// The scene's images, for the emission maps.
    pub textures: Arc<Textures>,
    /// The environment, which [`Light::Environment`] stands for.
    pub environment: Option<Arc<Environment>>,
}

impl LightSet {
    /// Emitted power in watts (channel average), for choosing lights.
    pub fn power(&self, light: &Light) -> f64 {
        let r = self.scene_radius as f64;
        let (scale, c) = match *light {
            Light::Point { intensity, .. } => (4.0 * std::f64::consts::PI, intensity),
            Light::Spot { intensity, cos_inner, cos_outer, .. } => {
                // The exact integral of the falloff over the cone: the full
                // inner cone plus a third of the ring where it fades.
                let ci = cos_inner.max(cos_outer) as f64;
                let co = cos_outer as f64;
                (2.0 * std::f64::consts::PI * ((1.0 - ci) + (ci - co) / 3.0), intensity)
            }
            Light::Directional { irradiance, .. } => (std::f64::consts::PI * r * r, irradiance),
            Light::Area { radiance, area, texture, .. } => {
                let mean = self.emission_maps.get(texture as usize).map_or(Rgb::WHITE, |m| m.mean);
                (std::f64::consts::PI * area as f64, radiance * mean)
            }
            Light::Sphere { radius, radiance, .. } => {
                (std::f64::consts::PI * 4.0 * std::f64::consts::PI * (radius as f64).powi(2), radiance)
            }
            // The flux through the scene's bounding disc from every direction: pi r^2 times the integral of the
            // radiance over the sphere.
            Light::Environment => {
                (std::f64::consts::PI * r * r, self.environment.as_ref().map_or(Rgb::BLACK, |e| e.integral))
            }
        };
        scale * c.average() as f64
    }

    /// Picks a triangle of area light `first..first + count` with `u`, by area.
    #[inline]
    fn pick_emitter(&self, first: u32, count: u32, u: f32) -> (usize, f32) {
        let cdf = &self.emitter_cdf[first as usize..(first + count) as usize];
        let i = cdf.partition_point(|&c| c <= u).min(count as usize - 1);
        let lo = if i == 0 { 0.0 } else { cdf[i - 1] };
        let w = cdf[i] - lo;
        let remapped = if w > 0.0 { ((u - lo) / w).clamp(0.0, 0.999_999_94) } else { 0.0 };
        (first as usize + i, remapped)
    }

    /// Samples a point on an area light uniformly by area: returns the point,
    /// the triangle's unit normal and the radiance there (`radiance` times
    /// the light's emission map, if it has one).
    #[inline]
    fn sample_area_point(
        &self,
        first: u32,
        count: u32,
        u_pick: f32,
        u: Vec2,
        radiance: Rgb,
        texture: u32,
    ) -> (Vec3, Vec3, Rgb) {
        let (i, _) = self.pick_emitter(first, count, u_pick);
        let e = &self.emitters[i];
        let b = warp::uniform_triangle(u);
        let b2 = 1.0 - b.x - b.y;
        let p = e.p[0] * b.x + e.p[1] * b.y + e.p[2] * b2;
        if texture == NO_TEXTURE {
            return (p, e.n, radiance);
        }
        (p, e.n, radiance * self.emission_at(texture, e, [b.x, b.y, b2]))
    }

    /// Emission map `texture` at barycentrics `b` of emitter `e`; out of line, as lights without one never call it.
    #[inline(never)]
    fn emission_at(&self, texture: u32, e: &EmitterTriangle, b: [f32; 3]) -> Rgb {
        let uv = e.uv.map(|[t0, t1, t2]| t0 * b[0] + t1 * b[1] + t2 * b[2]);
        let [r, g, bl, _] = self.textures.lookup(&self.emission_maps[texture as usize].texture, uv, true);
        Rgb::new(r, g, bl)
    }

    /// Samples incident light at `p` from `light`.
    #[inline]
    pub fn sample_li(&self, light: &Light, p: Vec3, u_pick: f32, u: Vec2) -> Option<LightSample> {
        match *light {
            Light::Point { position, intensity } => {
                let d = position - p;
                let dist2 = d.length_squared();
                let dist = dist2.sqrt();
                (dist > 0.0).then(|| LightSample {
                    wi: d / dist,
                    distance: dist,
                    li: intensity / dist2,
                    pdf: 1.0,
                    delta: true,
                })
            }
            Light::Spot { position, direction, intensity, cos_inner, cos_outer } => {
                let d = position - p;
                let dist2 = d.length_squared();
                let dist = dist2.sqrt();
                if dist <= 0.0 {
                    return None;
                }
                let wi = d / dist;
                let fall = spot_falloff((-wi).dot(direction), cos_inner, cos_outer);
                (fall > 0.0).then(|| LightSample {
                    wi,
                    distance: dist,
                    li: intensity * (fall / dist2),
                    pdf: 1.0,
                    delta: true,
                })
            }
            Light::Directional { direction, irradiance } => {
                Some(LightSample { wi: -direction, distance: f32::INFINITY, li: irradiance, pdf: 1.0, delta: true })
            }
            Light::Area { first, count, radiance, area, texture } => {
                let (q, n, radiance) = self.sample_area_point(first, count, u_pick, u, radiance, texture);
                let d = q - p;
                let dist2 = d.length_squared();
                let dist = dist2.sqrt();
                if dist <= 0.0 {
                    return None;
                }
                let wi = d / dist;
                let cos_l = -wi.dot(n);
                if cos_l <= 0.0 {
                    return None;
                }
                let pdf = dist2 / (cos_l * area);
                Some(LightSample { wi, distance: dist, li: radiance, pdf, delta: false })
            }
            Light::Sphere { center, radius, radiance } => {
                let (wi, distance, pdf) = sample_sphere_solid_angle(center, radius, p, u)?;
                Some(LightSample { wi, distance, li: radiance, pdf, delta: false })
            }
            Light::Environment => {
                let (wi, li, pdf) = self.environment.as_ref()?.sample(u)?;
                (pdf > 0.0).then_some(LightSample { wi, distance: f32::INFINITY, li, pdf, delta: false })
            }
        }
    }

    /// The radiance of the environment arriving along `-d` (a ray travelling along `d` that left the scene), and
    /// black without one.
    #[inline]
    pub fn environment_radiance(&self, d: Vec3) -> Rgb {
        self.environment.as_ref().map_or(Rgb::BLACK, |e| e.radiance(d))
    }

    /// The solid-angle density with which [`LightSet::sample_li`] picks direction `d` of the environment.
    #[inline]
    pub fn pdf_environment(&self, d: Vec3) -> f32 {
        self.environment.as_ref().map_or(0.0, |e| e.pdf(d))
    }

    /// Solid-angle density with which [`LightSet::sample_li`] picks the
    /// direction `wi` from `p` that reaches the light at `q` with normal `n`.
    #[inline]
    pub fn pdf_li(&self, light: &Light, p: Vec3, q: Vec3, n: Vec3) -> f32 {
        match *light {
            Light::Area { area, .. } => {
                let d = q - p;
                let dist2 = d.length_squared();
                let cos_l = (d.dot(n) / dist2.sqrt()).abs();
                if cos_l <= 0.0 {
                    0.0
                } else {
                    dist2 / (cos_l * area)
                }
            }
            Light::Sphere { center, radius, .. } => {
                let dist2 = (center - p).length_squared();
                let r2 = radius * radius;
                if dist2 <= r2 * (1.0 + 1e-4) {
                    // Inside (or on) the sphere the direction was sampled by area.
                    let d = q - p;
                    let cos_l = (d.normalize_or_zero().dot(n)).abs().max(1e-8);
                    d.length_squared() / (cos_l * 4.0 * PI * r2)
                } else {
                    let cos_max = (1.0 - r2 / dist2).max(0.0).sqrt();
                    warp::uniform_cone_pdf(cos_max)
                }
            }
            _ => 0.0,
        }
    }

    /// Emits a photon from `light` with four uniform numbers; `None` when it
    /// would carry no flux.
    #[inline]
    pub fn sample_le(&self, light: &Light, u_pick: f32, u_pos: Vec2, u_dir: Vec2) -> Option<EmittedPhoton> {
        let photon = match *light {
            Light::Point { position, intensity } => EmittedPhoton {
                origin: position,
                direction: warp::uniform_sphere(u_dir),
                normal: Vec3::ZERO,
                flux: intensity * (4.0 * PI),
            },
            Light::Spot { position, direction, intensity, cos_inner, cos_outer } => {
                let local = warp::uniform_cone(u_dir, cos_outer);
                let dir = Frame::from_normal(direction).to_world(local);
                let fall = spot_falloff(local.z, cos_inner, cos_outer);
                EmittedPhoton {
                    origin: position,
                    direction: dir,
                    normal: Vec3::ZERO,
                    flux: intensity * (fall / warp::uniform_cone_pdf(cos_outer)),
                }
            }
            Light::Directional { direction, irradiance } => {
                // Photons start on a disk as wide as the scene's bounding
                // sphere, outside it, travelling along the light direction.
                let frame = Frame::from_normal(direction);
                let d = warp::concentric_disk(u_pos) * self.scene_radius;
                let origin = self.scene_center - direction * self.scene_radius + frame.s * d.x + frame.t * d.y;
                let area = PI * self.scene_radius * self.scene_radius;
                EmittedPhoton { origin, direction, normal: Vec3::ZERO, flux: irradiance * area }
            }
            Light::Area { first, count, radiance, area, texture } => {
                let (q, n, radiance) = self.sample_area_point(first, count, u_pick, u_pos, radiance, texture);
                let dir = Frame::from_normal(n).to_world(warp::cosine_hemisphere(u_dir));
                EmittedPhoton { origin: q, direction: dir, normal: n, flux: radiance * (PI * area) }
            }
            Light::Environment => {
                // A direction towards the environment from its distribution; the photon starts on a disc as wide
                // as the scene's bounding sphere, outside it, and travels the other way: flux L pi r^2 / pdf.
                let (wi, l, pdf) = self.environment.as_ref()?.sample(u_dir)?;
                if pdf <= 0.0 {
                    return None;
                }
                let direction = -wi;
                let frame = Frame::from_normal(direction);
                let d = warp::concentric_disk(u_pos) * self.scene_radius;
                let origin = self.scene_center - direction * self.scene_radius + frame.s * d.x + frame.t * d.y;
                let area = PI * self.scene_radius * self.scene_radius;
                EmittedPhoton { origin, direction, normal: Vec3::ZERO, flux: l * (area / pdf) }
            }
            Light::Sphere { center, radius, radiance } => {
                let n = warp::uniform_sphere(u_pos);
                let dir = Frame::from_normal(n).to_world(warp::cosine_hemisphere(u_dir));
                let area = 4.0 * PI * radius * radius;
                EmittedPhoton { origin: center + n * radius, direction: dir, normal: n, flux: radiance * (PI * area) }
            }
        };
        // A non-finite flux is returned as it is, so that the photon tracer
        // can count it; a black one carries nothing and is not a photon.
        (!photon.flux.is_black()).then_some(photon)
    }
}

/// Samples the cone of directions from `p` subtended by a sphere (uniform in
/// solid angle), or the sphere's area when `p` is inside it. Returns the
/// direction, the distance to the sphere along it, and the density.
fn sample_sphere_solid_angle(center: Vec3, radius: f32, p: Vec3, u: Vec2) -> Option<(Vec3, f32, f32)> {
    let to_c = center - p;
    let dist2 = to_c.length_squared();
    let r2 = radius * radius;
    if dist2 <= r2 * (1.0 + 1e-4) {
        let n = warp::uniform_sphere(u);
        let q = center + n * radius;
        let d = q - p;
        let len2 = d.length_squared();
        let len = len2.sqrt();
        if len <= 0.0 {
            return None;
        }
        let wi = d / len;
        let cos_l = wi.dot(n).abs().max(1e-8);
        return Some((wi, len, len2 / (cos_l * 4.0 * PI * r2)));
    }
    let dist = dist2.sqrt();
    let sin2_max = r2 / dist2;
    let cos_max = (1.0 - sin2_max).max(0.0).sqrt();
    let local = warp::uniform_cone(u, cos_max);
    let wi = Frame::from_normal(to_c / dist).to_world(local);
    // Distance to the near intersection along wi: dist cos - sqrt(r^2 - dist^2 sin^2).
    let cos = local.z;
    let disc = (r2 - dist2 * (1.0 - cos * cos)).max(0.0);
    let t = dist * cos - disc.sqrt();
    Some((wi, t.max(0.0), warp::uniform_cone_pdf(cos_max)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spot_power_matches_numerical_integral() {
        let set = LightSet::default();
        let (ci, co) = (0.9f32, 0.7f32);
        let light = Light::Spot {
            position: Vec3::ZERO,
            direction: Vec3::Z,
            intensity: Rgb::WHITE,
            cos_inner: ci,
            cos_outer: co,
        };
        let n = 100_000;
        let integral: f64 = (0..n)
            .map(|i| {
                let c = -1.0 + 2.0 * (i as f64 + 0.5) / n as f64;
                spot_falloff(c as f32, ci, co) as f64 * 2.0 / n as f64
            })
            .sum::<f64>()
            * 2.0
            * std::f64::consts::PI;
        assert!((set.power(&light) - integral).abs() < 1e-3 * integral);
    }

    #[test]
    fn sphere_sampling_density_matches_its_pdf() {
        let set = LightSet::default();
        let light = Light::Sphere { center: Vec3::new(0.0, 0.0, 3.0), radius: 1.0, radiance: Rgb::WHITE };
        // The expected value of 1/pdf over samples is the subtended solid
        // angle 2 pi (1 - cos_max).
        let mut rng = caustic_sampling::PathRng::new(1, 0, 0);
        use caustic_sampling::Sampler;
        let mut sum = 0.0;
        let n = 10_000;
        for _ in 0..n {
            let s = set.sample_li(&light, Vec3::ZERO, rng.next_1d(), rng.next_2d()).unwrap();
            let q = s.wi * s.distance;
            assert!(((q - Vec3::new(0.0, 0.0, 3.0)).length() - 1.0).abs() < 1e-3);
            let pdf = set.pdf_li(&light, Vec3::ZERO, q, (q - Vec3::new(0.0, 0.0, 3.0)).normalize());
            assert!((pdf - s.pdf).abs() < 1e-4 * s.pdf);
            sum += 1.0 / s.pdf as f64;
        }
        let cos_max = (1.0f64 - 1.0 / 9.0).sqrt();
        let omega = 2.0 * std::f64::consts::PI * (1.0 - cos_max);
        assert!((sum / n as f64 - omega).abs() < 1e-4);
    }
}
