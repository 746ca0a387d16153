//! The eye pass of progressive photon mapping: camera rays are traced
//! through chains of mirrors and glass to their first non-specular hit,
//! where a measurement point is stored.
//!
//! At a smooth dielectric both the reflected and the refracted branch are
//! followed, weighted by the Fresnel terms `F` and `1 - F`, as in the
//! original ray-traced eye pass: choosing one branch at random would freeze
//! that choice into the image forever, since the eye pass runs only once.
//! Branches whose throughput falls below [`BRANCH_CUTOFF`] play Russian
//! roulette, which keeps the estimate unbiased and the branch count bounded.

use caustic_materials::{fresnel, Bsdf, TransportMode};
use caustic_math::{reflect, spawn_ray, Frame, Ray, Rgb, Vec2, Vec3};
use caustic_sampling::{PathRng, Sampler};
use caustic_scene::{Projection, Scene};
use rayon::prelude::*;

/// Throughput (relative to the camera sample's own weight) below which a
/// branch survives only by Russian roulette.
pub const BRANCH_CUTOFF: f32 = 0.02;
/// Most branches alive at once for one camera sample.
pub const MAX_BRANCHES: usize = 64;
/// Key that separates the eye pass's random streams from the photons'.
const EYE_STREAM: u64 = 0x0e7e_0e7e_0e7e_0e7e;

/// Settings of the eye pass.
#[derive(Clone, Copy, Debug)]
pub struct EyeSettings {
    /// Jittered camera samples per pixel.
    pub spp: u32,
    /// Longest specular chain followed.
    pub max_depth: u32,
    pub seed: u64,
    /// Keep the emission each camera sample saw ([`MeasurementPoints::sample_direct`]), for error estimates.
    pub keep_sample_direct: bool,
    /// Merge the points of a pixel's camera samples that lie on one patch of surface
    /// ([`MeasurementPoints::merge_pixel_samples`]), keeping their members when `keep_sample_direct` is set.
    pub merge_samples: bool,
}

/// Measurement points in structure-of-arrays form, grouped by pixel in
/// pixel order, plus the emission seen directly or through specular chains.
#[derive(Clone, Debug, Default)]
pub struct MeasurementPoints {
    pub position: Vec<Vec3>,
    /// Unit geometric normal, oriented to the side the camera path arrived from.
    pub normal: Vec<Vec3>,
    /// Pixel weight: path throughput divided by samples per pixel.
    pub weight: Vec<Rgb>,
    /// BSDF value at the point; Lambertian, so the same for every photon direction.
    pub f: Vec<Rgb>,
    pub pixel: Vec<u32>,
    /// Index of the camera sample within its pixel that the point's path started from (modulo 2^16).
    pub sample: Vec<u16>,
    /// World size of one pixel's footprint at the point (for the initial radius).
    pub footprint: Vec<f32>,
    /// Per pixel, emission seen directly or through specular chains (already
    /// divided by the samples per pixel).
    pub direct: Vec<Rgb>,
    /// With [`EyeSettings::keep_sample_direct`], per pixel and sample (`pixel * spp + sample`), the emission that
    /// sample saw, divided by the samples per pixel like `direct`; empty otherwise.
    pub sample_direct: Vec<Rgb>,
    /// After [`MeasurementPoints::merge_pixel_samples`] with members kept: per point, the range of `members` that
    /// holds the camera samples it stands for (empty for a point that stands for one, its own `sample` and
    /// `weight`).
    pub member_range: Vec<(u32, u32)>,
    /// The (camera sample, weight) of every sample a merged point stands for, in `member_range`'s ranges.
    pub members: Vec<(u16, Rgb)>,
    /// Camera samples per pixel.
    pub spp: u32,
    pub width: u32,
    pub height: u32,
}

/// Two points of one pixel's camera samples closer than this many pixel footprints, on surfaces whose normals
/// agree to [`MERGE_COSINE`], are merged into one ([`MeasurementPoints::merge_pixel_samples`]).
pub const MERGE_FOOTPRINTS: f32 = 1.5;

/// The smallest cosine between the normals of two points that are merged.
pub const MERGE_COSINE: f32 = 0.99;

impl MeasurementPoints {
    /// Pixels of the image.
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// The points of band `b` ([`pixel_band`]), consecutive once [`MeasurementPoints::sort_spatially`] has ordered
    /// them.
    pub fn band_points(&self, b: usize) -> std::ops::Range<usize> {
        let pixels = self.pixels();
        let start = |b: usize| self.pixel.partition_point(|&px| pixel_band(px, pixels) < b);
        start(b)..start(b + 1)
    }

    /// Merges, pixel by pixel, the points of its camera samples that lie on one patch of surface: a point within
    /// [`MERGE_FOOTPRINTS`] pixel footprints of the first point of a group, with a normal within [`MERGE_COSINE`] of
    /// it, joins that group.
    ///
    /// A group becomes one point at the mean of its positions, with the normalised sum of their normals, the mean
    /// footprint, the summed weight W = sum_k w_k and the BSDF value F = sum_k w_k f_k / W per channel, so that its
    /// contribution W F E (E the irradiance estimate at the point) is the sum of the members' w_k f_k E: the image
    /// changes only by the difference of E between points less than two pixel footprints apart, far inside the
    /// gather radius, while the gather serves one point instead of several.
    /// Where the samples of a pixel part (an edge, a corner, a curved mirror or glass that spreads them) they stay
    /// apart, and so does their anti-aliasing.
    /// With `keep_members`, every merged point keeps its members' camera samples and weights
    /// ([`MeasurementPoints::member_range`]), for the spread of a pixel's samples in the error estimate.
    ///
    /// The points must be in pixel order, as the eye pass leaves them; the result depends on nothing else.
    pub fn merge_pixel_samples(&mut self, keep_members: bool) {
        let n = self.position.len();
        let mut out = MeasurementPoints {
            direct: std::mem::take(&mut self.direct),
            sample_direct: std::mem::take(&mut self.sample_direct),
            spp: self.spp,
            width: self.width,
            height: self.height,
            ..Default::default()
        };
        // Per pixel: the first point of every group, every point's group, and one group's points.
        let (mut seeds, mut label, mut group) = (Vec::new(), Vec::new(), Vec::new());
        let mut i = 0;
        while i < n {
            let px = self.pixel[i];
            let mut end = i;
            while end < n && self.pixel[end] == px {
                end += 1;
            }
            seeds.clear();
            label.clear();
            for k in i..end {
                let joins = seeds.iter().position(|&s: &usize| {
                    let near = MERGE_FOOTPRINTS * self.footprint[s].max(self.footprint[k]);
                    self.position[k].distance(self.position[s]) < near
                        && self.normal[k].dot(self.normal[s]) > MERGE_COSINE
                });
                label.push(joins.unwrap_or_else(|| {
                    seeds.push(k);
                    seeds.len() - 1
                }));
            }
            for g in 0..seeds.len() {
                group.clear();
                group.extend((i..end).filter(|&k| label[k - i] == g));
                self.push_merged(&group, keep_members, &mut out);
            }
            i = end;
        }
        *self = out;
    }

    /// Appends to `out` the point that stands for the points `g` of one pixel.
    fn push_merged(&self, g: &[usize], keep_members: bool, out: &mut MeasurementPoints) {
        let s = g[0];
        if g.len() == 1 {
            // A point alone is kept as it is, bit for bit.
            out.position.push(self.position[s]);
            out.normal.push(self.normal[s]);
            out.weight.push(self.weight[s]);
            out.f.push(self.f[s]);
            out.footprint.push(self.footprint[s]);
        } else {
            let k = g.len() as f32;
            let position = g.iter().fold(Vec3::ZERO, |a, &j| a + self.position[j]) / k;
            let normal = g.iter().fold(Vec3::ZERO, |a, &j| a + self.normal[j]).normalize_or(self.normal[s]);
            let weight = g.iter().fold(Rgb::BLACK, |a, &j| a + self.weight[j]);
            let wf = g.iter().fold(Rgb::BLACK, |a, &j| a + self.weight[j] * self.f[j]);
            let ratio = |wf: f32, w: f32, fallback: f32| if w > 0.0 { wf / w } else { fallback };
            let f0 = self.f[s];
            let f = Rgb::new(ratio(wf.r, weight.r, f0.r), ratio(wf.g, weight.g, f0.g), ratio(wf.b, weight.b, f0.b));
            out.position.push(position);
            out.normal.push(normal);
            out.weight.push(weight);
            out.f.push(f);
            out.footprint.push(g.iter().map(|&j| self.footprint[j]).sum::<f32>() / k);
        }
        if keep_members {
            // An empty range for a point alone, which stands for its own sample.
            let start = out.members.len() as u32;
            if g.len() > 1 {
                out.members.extend(g.iter().map(|&j| (self.sample[j], self.weight[j])));
            }
            out.member_range.push((start, out.members.len() as u32));
        }
        out.pixel.push(self.pixel[s]);
        out.sample.push(self.sample[s]);
    }

    /// Reorders the points by their pixel's band ([`pixel_band`]) and within a band along a Morton (Z-order) curve of
    /// their positions, on a grid of 2^10 cells per axis over their bounding box, ties kept in pixel order.
    ///
    /// The order within a band serves the memory access pattern of the gather: consecutive points then lie close
    /// together in the scene (not only on screen, which points seen in a mirror or through glass do not), so a
    /// chunk of them scans the same few grid cells of photons from cache. The bands let a per-pixel sum over the
    /// points run in parallel, one band at a time, each band reading only its own points
    /// ([`MeasurementPoints::band_points`]), in an order that does not depend on the number of threads.
    pub fn sort_spatially(&mut self) {
        let n = self.position.len();
        if n < 2 {
            return;
        }
        let (lo, hi) =
            self.position.iter().fold((Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)), |(lo, hi), p| {
                if p.is_finite() {
                    (lo.min(*p), hi.max(*p))
                } else {
                    (lo, hi)
                }
            });
        let scale = 1023.0 / (hi - lo).max_element().max(f32::MIN_POSITIVE);
        let spread = |v: f32| -> u32 {
            // `as` saturates, so non-finite positions land on the grid's edge.
            let mut x = (v as u32).min(1023);
            x = (x | x << 16) & 0x0300_00ff;
            x = (x | x << 8) & 0x0300_f00f;
            x = (x | x << 4) & 0x030c_30c3;
            (x | x << 2) & 0x0924_9249
        };
        let pixels = self.pixels();
        let pixel = &self.pixel;
        let mut order: Vec<(u64, u32)> = self
            .position
            .par_iter()
            .enumerate()
            .map(|(i, p)| {
                let q = (*p - lo) * scale;
                let morton = spread(q.x) | spread(q.y) << 1 | spread(q.z) << 2;
                ((pixel_band(pixel[i], pixels) as u64) << 32 | u64::from(morton), i as u32)
            })
            .collect();
        order.par_sort_unstable();
        fn permute<T: Copy + Send + Sync>(v: &mut Vec<T>, order: &[(u64, u32)]) {
            *v = order.par_iter().map(|&(_, i)| v[i as usize]).collect();
        }
        permute(&mut self.position, &order);
        permute(&mut self.normal, &order);
        permute(&mut self.weight, &order);
        permute(&mut self.f, &order);
        permute(&mut self.pixel, &order);
        permute(&mut self.sample, &order);
        permute(&mut self.footprint, &order);
        if self.member_range.len() == n {
            permute(&mut self.member_range, &order);
            // The members follow their points, so that a stream through the points reads them in order.
            let mut members = Vec::with_capacity(self.members.len());
            for r in &mut self.member_range {
                let start = members.len() as u32;
                members.extend_from_slice(&self.members[r.0 as usize..r.1 as usize]);
                *r = (start, members.len() as u32);
            }
            self.members = members;
        }
    }
}

/// Bands of pixels that [`MeasurementPoints::sort_spatially`] keeps the points of together: enough for the threads
/// of a large machine to share them, few enough that each band's points stay a long run for the gather.
pub const PIXEL_BANDS: usize = 16;

/// The band of pixel `pixel` of an image of `pixels` pixels: band b holds the pixels [`band_pixels`]`(b, pixels)`.
pub fn pixel_band(pixel: u32, pixels: usize) -> usize {
    (u64::from(pixel) * PIXEL_BANDS as u64 / pixels.max(1) as u64) as usize
}

/// The pixels of band `b` of an image of `pixels` pixels, b < [`PIXEL_BANDS`]: consecutive ranges of nearly equal
/// length that cover the image.
pub fn band_pixels(b: usize, pixels: usize) -> std::ops::Range<usize> {
    (b * pixels).div_ceil(PIXEL_BANDS)..((b + 1) * pixels).div_ceil(PIXEL_BANDS)
}

/// Counts from the eye pass.
#[derive(Clone, Copy, Debug, Default)]
pub struct EyePassStats {
    pub camera_paths: u64,
    pub nonfinite: u64,
    /// Branches not followed because a sample already had the most branches
    /// alive ([`MAX_BRANCHES`]); their light is lost, so this should be 0.
    pub dropped_branches: u64,
}

#[derive(Clone, Copy)]
struct Branch {
    ray: Ray,
    beta: Rgb,
    depth: u32,
    distance: f32,
}

/// The camera samples `samples` of every pixel of row `y` of the eye pass, appended to `out`: the points of each
/// pixel in pixel order, and per pixel its emission seen, summed in sample order onto `direct_before[x]` (the sum
/// of the row's samples before these; zero without), unchecked ([`check_direct`]).
fn trace_row(
    scene: &Scene,
    s: &EyeSettings,
    y: u32,
    samples: std::ops::Range<u32>,
    direct_before: Option<&[Rgb]>,
    out: &mut MeasurementPoints,
    stats: &mut EyePassStats,
) {
    let width = scene.camera.width;
    let inv_spp = 1.0 / s.spp as f32;
    let mut stack: Vec<Branch> = Vec::with_capacity(MAX_BRANCHES);
    let camera = scene.camera.projection();
    for x in 0..width {
        let pixel = y * width + x;
        let mut direct = direct_before.map_or(Rgb::BLACK, |d| d[x as usize]);
        for k in samples.clone() {
            let mut rng = PathRng::new(s.seed ^ EYE_STREAM, 0, pixel as u64 * s.spp as u64 + k as u64);
            let film = Vec2::new(x as f32, y as f32) + rng.next_2d();
            let ray = camera.generate_ray(film, rng.next_2d());
            stack.push(Branch { ray, beta: Rgb::splat(inv_spp), depth: 0, distance: 0.0 });
            stats.camera_paths += 1;
            let mut seen = Rgb::BLACK;
            while let Some(b) = stack.pop() {
                trace_branch(scene, &camera, s, b, (pixel, k as u16), &mut rng, &mut stack, out, &mut seen, stats);
            }
            if s.keep_sample_direct {
                out.sample_direct.push(if seen.is_valid() { seen } else { Rgb::BLACK });
            }
            direct += seen;
        }
        out.direct.push(direct);
    }
}

/// Replaces every non-finite or negative pixel sum of `direct` by black, counting it in `stats`.
fn check_direct(direct: &mut [Rgb], stats: &mut EyePassStats) {
    for d in direct {
        if !d.is_valid() {
            stats.nonfinite += 1;
            *d = Rgb::BLACK;
        }
    }
}

/// Follows one branch to its next hit: stores a measurement point on a
/// non-specular surface, or pushes the specular continuations.
#[inline]
fn trace_branch(
    scene: &Scene,
    camera: &Projection<'_>,
    s: &EyeSettings,
    mut b: Branch,
    (pixel, sample): (u32, u16),
    rng: &mut PathRng,
    stack: &mut Vec<Branch>,
    out: &mut MeasurementPoints,
    direct: &mut Rgb,
    stats: &mut EyePassStats,
) {
    let Some(hit) = scene.intersect(&b.ray) else {
        // A branch that leaves the scene through mirrors and glass (or straight from the camera) sees the
        // environment; on diffuse surfaces its light arrives as photons.
        *direct += b.beta * scene.lights.environment_radiance(b.ray.d);
        return;
    };
    if let Some(tr) = scene.absorption(&hit, b.ray.o) {
        b.beta *= tr;
    }
    let mat = scene.material_at(&hit);
    let distance = b.distance + hit.t;
    let le = mat.emitted(hit.front);
    if !le.is_black() {
        *direct += b.beta * le;
    }
    let bsdf = mat.bsdf(hit.front);
    let wo = -b.ray.d;
    let side = if wo.dot(hit.ng) >= 0.0 { hit.ng } else { -hit.ng };
    let dropped = &mut stats.dropped_branches;
    let mut push = |dir: Vec3, beta: Rgb, rng: &mut PathRng| {
        let mut beta = beta;
        if b.depth + 1 >= s.max_depth || !beta.is_valid() || beta.is_black() {
            return;
        }
        let m = beta.max_component() * s.spp as f32;
        if m < BRANCH_CUTOFF {
            let q = m / BRANCH_CUTOFF;
            if rng.next_1d() >= q {
                return;
            }
            beta = beta / q;
        }
        if stack.len() < MAX_BRANCHES {
            let ray = spawn_ray(hit.p, hit.p_err, hit.ng, dir);
            stack.push(Branch { ray, beta, depth: b.depth + 1, distance });
        } else {
            *dropped += 1;
        }
    };
    match bsdf {
        Bsdf::Diffuse(d) => {
            if d.reflectance.is_black() {
                return;
            }
            let f = d.reflectance * caustic_math::INV_PI;
            if !(b.beta.is_valid() && hit.p.is_finite()) {
                stats.nonfinite += 1;
                return;
            }
            out.position.push(hit.p);
            out.normal.push(side);
            out.weight.push(b.beta);
            out.f.push(f);
            out.pixel.push(pixel);
            out.sample.push(sample);
            out.footprint.push(camera.pixel_footprint(distance));
        }
        Bsdf::Mirror(m) => {
            // Mirrors reflect about the shading normal; a reflection that
            // crosses the geometric surface is dropped (it would leak).
            let dir = reflect(wo, shading_side(hit.ns, wo));
            if dir.dot(side) > 0.0 {
                push(dir, b.beta * m.reflectance, rng);
            }
        }
        Bsdf::Dielectric(d) => {
            let frame = Frame::from_normal(hit.ns);
            let wo_l = frame.to_local(wo);
            let f = fresnel::dielectric(wo_l.z, d.ior);
            let r = frame.to_world(Vec3::new(-wo_l.x, -wo_l.y, wo_l.z));
            if r.dot(side) > 0.0 {
                push(r, b.beta * f, rng);
            }
            if let Some((t_l, etap)) = fresnel::refract(wo_l, d.ior) {
                let t = frame.to_world(t_l);
                if t.dot(side) < 0.0 {
                    push(t, b.beta * d.tint * ((1.0 - f) / (etap * etap)), rng);
                }
            }
        }
        Bsdf::Conductor(_) | Bsdf::RoughDielectric(_) => {
            // A glossy lobe cannot hold a measurement point whose BSDF value
            // is fixed before the photons arrive, so the branch continues in
            // one direction sampled from the BSDF, weighted by f |cos| / pdf.
            // The sample is frozen into the image (the eye pass runs once);
            // sppm draws a new one every pass.
            let frame = Frame::from_normal(hit.ns);
            let wo_l = frame.to_local(wo);
            if let Some(smp) = bsdf.sample(wo_l, rng.next_1d(), rng.next_2d(), TransportMode::Radiance) {
                let dir = frame.to_world(smp.wi);
                if (smp.wi.z * wo_l.z > 0.0) == (dir.dot(side) > 0.0) {
                    push(dir, b.beta * smp.weight, rng);
                }
            }
        }
    }
}

/// The shading normal flipped to the side of `wo`.
#[inline]
fn shading_side(ns: Vec3, wo: Vec3) -> Vec3 {
    if ns.dot(wo) >= 0.0 {
        ns
    } else {
        -ns
    }
}

/// Traces `spp` jittered camera samples per pixel and stores a measurement
/// point at the first non-specular hit of every branch. Rows are traced in
/// parallel and concatenated in row order, so the points are the same for
/// any thread count.
pub fn trace_measurement_points(scene: &Scene, settings: &EyeSettings) -> (MeasurementPoints, EyePassStats) {
    let (w, h) = (scene.camera.width, scene.camera.height);
    let rows: Vec<(MeasurementPoints, EyePassStats)> = (0..h)
        .into_par_iter()
        .map(|y| {
            let mut out = MeasurementPoints::default();
            let mut stats = EyePassStats::default();
            trace_row(scene, settings, y, 0..settings.spp, None, &mut out, &mut stats);
            check_direct(&mut out.direct, &mut stats);
            if settings.merge_samples {
                out.merge_pixel_samples(settings.keep_sample_direct);
            }
            (out, stats)
        })
        .collect();
    join_rows(&rows, w, h, settings.spp)
}

/// The first camera sample of every pixel, traced ahead of the rest of the eye pass, so that a preview can be made
/// from them while the rest is still to come ([`FirstSamples::finish`]).
pub struct FirstSamples {
    /// Per row, its first samples' points (unmerged) and their emission seen, unchecked, and the counts so far.
    rows: Vec<(MeasurementPoints, EyePassStats)>,
    settings: EyeSettings,
    width: u32,
}

/// Traces the first camera sample of every pixel of the eye pass of `settings`; [`FirstSamples::finish`] traces
/// the others.
pub fn trace_first_samples(scene: &Scene, settings: &EyeSettings) -> FirstSamples {
    let first = 0..first_count(settings);
    let rows = (0..scene.camera.height)
        .into_par_iter()
        .map(|y| {
            let mut out = MeasurementPoints::default();
            let mut stats = EyePassStats::default();
            trace_row(scene, settings, y, first.clone(), None, &mut out, &mut stats);
            (out, stats)
        })
        .collect();
    FirstSamples { rows, settings: *settings, width: scene.camera.width }
}

impl FirstSamples {
    /// The first samples' points in pixel order, unmerged, each with the weight it has in the whole eye pass (its
    /// throughput over the samples per pixel), and per pixel the emission they saw, likewise weighted: an image made
    /// from them is 1 / spp of the scene's.
    pub fn points(&self) -> MeasurementPoints {
        let (mut all, mut stats) = join_rows(&self.rows, self.width, self.rows.len() as u32, self.settings.spp);
        check_direct(&mut all.direct, &mut stats);
        all
    }

    /// Traces the other camera samples of every pixel and completes the eye pass: the points, the emission seen and
    /// the counts are those of [`trace_measurement_points`] with the same settings, bit for bit, since every sample
    /// has its own random stream and every pixel's emission is summed in sample order.
    pub fn finish(self, scene: &Scene) -> (MeasurementPoints, EyePassStats) {
        let s = self.settings;
        let width = scene.camera.width;
        let rows: Vec<(MeasurementPoints, EyePassStats)> = self
            .rows
            .into_par_iter()
            .enumerate()
            .map(|(y, (first, mut stats))| {
                let mut rest = MeasurementPoints::default();
                trace_row(scene, &s, y as u32, first_count(&s)..s.spp, Some(&first.direct), &mut rest, &mut stats);
                let mut out = interleave(first, rest, y as u32 * width, width, &s);
                check_direct(&mut out.direct, &mut stats);
                if s.merge_samples {
                    out.merge_pixel_samples(s.keep_sample_direct);
                }
                (out, stats)
            })
            .collect();
        join_rows(&rows, width, scene.camera.height, s.spp)
    }
}

/// The camera samples per pixel that [`trace_first_samples`] traces.
fn first_count(s: &EyeSettings) -> u32 {
    s.spp.min(1)
}

/// One row's points in pixel order from the points of its first samples (`first`) and of the others (`rest`, whose
/// emission seen is already summed onto the first's): per pixel, the first's points, then the rest's.
fn interleave(
    first: MeasurementPoints,
    mut rest: MeasurementPoints,
    first_pixel: u32,
    width: u32,
    s: &EyeSettings,
) -> MeasurementPoints {
    let mut out = MeasurementPoints { direct: std::mem::take(&mut rest.direct), ..Default::default() };
    let n = first.position.len() + rest.position.len();
    out.position.reserve_exact(n);
    let (mut a, mut b) = (0, 0);
    let take = |from: &MeasurementPoints, i: usize, out: &mut MeasurementPoints| {
        out.position.push(from.position[i]);
        out.normal.push(from.normal[i]);
        out.weight.push(from.weight[i]);
        out.f.push(from.f[i]);
        out.pixel.push(from.pixel[i]);
        out.sample.push(from.sample[i]);
        out.footprint.push(from.footprint[i]);
    };
    let (k_first, k_rest) = (first_count(s) as usize, (s.spp - first_count(s)) as usize);
    for x in 0..width as usize {
        let px = first_pixel + x as u32;
        while a < first.position.len() && first.pixel[a] == px {
            take(&first, a, &mut out);
            a += 1;
        }
        while b < rest.position.len() && rest.pixel[b] == px {
            take(&rest, b, &mut out);
            b += 1;
        }
        if s.keep_sample_direct {
            out.sample_direct.extend_from_slice(&first.sample_direct[x * k_first..(x + 1) * k_first]);
            out.sample_direct.extend_from_slice(&rest.sample_direct[x * k_rest..(x + 1) * k_rest]);
        }
    }
    out
}

/// The rows' points and emission seen joined in row order, and their counts summed.
fn join_rows(
    rows: &[(MeasurementPoints, EyePassStats)],
    w: u32,
    h: u32,
    spp: u32,
) -> (MeasurementPoints, EyePassStats) {
    // Joined in row order, every array by its own task: the copies (and the page faults of the new arrays) are
    // most of the time after the rows are traced.
    fn cat<T: Copy + Send>(
        rows: &[(MeasurementPoints, EyePassStats)],
        field: fn(&MeasurementPoints) -> &[T],
    ) -> Vec<T> {
        let mut v = Vec::with_capacity(rows.iter().map(|r| field(&r.0).len()).sum());
        for r in rows {
            v.extend_from_slice(field(&r.0));
        }
        v
    }
    let mut all = MeasurementPoints { width: w, height: h, spp, ..Default::default() };
    let MeasurementPoints {
        position,
        normal,
        weight,
        f,
        pixel,
        sample,
        footprint,
        direct,
        sample_direct,
        member_range,
        members,
        ..
    } = &mut all;
    rayon::scope(|s| {
        s.spawn(|_| *position = cat(rows, |p| &p.position));
        s.spawn(|_| *normal = cat(rows, |p| &p.normal));
        s.spawn(|_| *weight = cat(rows, |p| &p.weight));
        s.spawn(|_| *f = cat(rows, |p| &p.f));
        s.spawn(|_| *pixel = cat(rows, |p| &p.pixel));
        s.spawn(|_| *sample = cat(rows, |p| &p.sample));
        s.spawn(|_| *footprint = cat(rows, |p| &p.footprint));
        s.spawn(|_| *direct = cat(rows, |p| &p.direct));
        s.spawn(|_| *sample_direct = cat(rows, |p| &p.sample_direct));
        s.spawn(|_| {
            *members = cat(rows, |p| &p.members);
            member_range.reserve_exact(rows.iter().map(|r| r.0.member_range.len()).sum());
            let mut offset = 0;
            for (r, _) in rows {
                member_range.extend(r.member_range.iter().map(|&(a, b)| (a + offset, b + offset)));
                offset += r.members.len() as u32;
            }
        });
    });
    let mut stats = EyePassStats::default();
    for (_, s) in rows {
        stats.camera_paths += s.camera_paths;
        stats.nonfinite += s.nonfinite;
        stats.dropped_branches += s.dropped_branches;
    }
    (all, stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Four samples of pixel 0: three on one patch of a plane (one with another BSDF value), one on a wall at right
    /// angles; one sample of pixel 1, beside them.
    fn points() -> MeasurementPoints {
        let up = Vec3::Z;
        let mut p = MeasurementPoints { spp: 4, width: 2, height: 1, ..Default::default() };
        let mut add = |pos: Vec3, n: Vec3, w: f32, f: Rgb, pixel: u32, sample: u16| {
            p.position.push(pos);
            p.normal.push(n);
            p.weight.push(Rgb::splat(w));
            p.f.push(f);
            p.pixel.push(pixel);
            p.sample.push(sample);
            p.footprint.push(0.01);
        };
        add(Vec3::new(0.0, 0.0, 0.0), up, 0.25, Rgb::splat(0.2), 0, 0);
        add(Vec3::new(0.01, 0.0, 0.0), up, 0.25, Rgb::splat(0.6), 0, 1);
        add(Vec3::new(0.0, 0.005, 0.0), Vec3::X, 0.25, Rgb::splat(0.2), 0, 2);
        add(Vec3::new(0.0, 0.01, 0.0), up, 0.125, Rgb::splat(0.2), 0, 3);
        add(Vec3::new(0.001, 0.0, 0.0), up, 0.25, Rgb::splat(0.2), 1, 0);
        p.direct = vec![Rgb::BLACK; 2];
        p
    }

    #[test]
    fn samples_on_one_patch_merge_and_keep_their_summed_contribution() {
        let mut p = points();
        p.merge_pixel_samples(true);
        // Pixel 0: the three on the plane become one, the one on the wall stays; pixel 1 keeps its own.
        assert_eq!(p.position.len(), 3);
        assert_eq!(p.pixel, vec![0, 0, 1]);
        let w = 0.25 + 0.25 + 0.125;
        assert!((p.weight[0].r - w).abs() < 1e-6);
        // W F = sum w_k f_k, so the pixel's value W F E is the members' sum.
        let wf = 0.25 * 0.2 + 0.25 * 0.6 + 0.125 * 0.2;
        assert!((p.weight[0].g * p.f[0].g - wf).abs() < 1e-6);
        assert!(p.position[0].distance(Vec3::new(0.01 / 3.0, 0.01 / 3.0, 0.0)) < 1e-6);
        assert!((p.normal[0] - Vec3::Z).length() < 1e-6);
        assert_eq!(p.normal[1], Vec3::X);
        // The merged point keeps its members' samples and weights, the others none.
        let (a, b) = p.member_range[0];
        let members: Vec<u16> = p.members[a as usize..b as usize].iter().map(|m| m.0).collect();
        assert_eq!(members, vec![0, 1, 3]);
        assert_eq!(p.member_range[1].0, p.member_range[1].1);
        assert_eq!(p.member_range[2].0, p.member_range[2].1);
    }

    #[test]
    fn samples_apart_stay_apart() {
        let mut p = points();
        // Two footprints apart: farther than the merge distance.
        p.position[1] = Vec3::new(0.02, 0.0, 0.0);
        p.position[3] = Vec3::new(0.0, -0.02, 0.0);
        p.merge_pixel_samples(false);
        assert_eq!(p.position.len(), 5);
        assert!(p.member_range.is_empty() && p.members.is_empty());
    }
}
