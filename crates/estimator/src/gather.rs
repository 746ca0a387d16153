//! Deterministic parallel gather of one pass's photons into the measurement points.
//!
//! The gather runs in two phases whose results do not depend on how rayon schedules them.
//! First a counting sort files every photon, in photon order, under the grid bucket that holds it in each level of
//! the [`PointGrid`], as a packed copy of the photon data the acceptance test reads.
//! Then every point, in parallel over fixed point chunks, scans the photons filed under its own buckets, keeps those
//! that pass the acceptance rule, puts them in photon order and sums them in that order.
//! Each point's sum depends only on its own inputs, so the sums are bit-identical for any number of threads.
//!
//! Earlier versions searched per photon: each photon visited the points of its bucket, recorded the accepted
//! (point, photon) pairs, and a sequential counting sort grouped the pairs by point before the sums.
//! Consecutive photons land in unrelated buckets, so every candidate was a cache miss into the point arrays, and the
//! pair buffer and its sort cost as much again.
//! Consecutive points, in contrast, are screen neighbours that share their buckets, so a chunk of points reuses the
//! same filed photons from cache, no pairs are stored, and no global sort is needed.
//! On the synthetic gather benchmark (`examples/gather_bench.rs`: 1 M points, 330 k photons, about 50 accepted per
//! photon) the gather went from 18.3 to 2.3 us per photon on one thread and from 18.0 to 1.3 us on two, with
//! unchanged bits.

use caustic_math::Vec3;
use rayon::prelude::*;

use crate::grid::{PointGrid, NO_BUCKET};
use crate::stats::ProgressiveStats;

/// Photons per work item of the photon-centric search that earlier versions of the gather ran.
///
/// The gather now works per point and its result depends on no chunking; the constant remains for callers that size
/// photon batches by it.
pub const PHOTON_CHUNK: usize = 4096;

/// Photons per parallel work item of the bucket lookup of the filing; the result does not depend on it.
const FILING_CHUNK: usize = 4096;

/// Points per parallel work item of the per-point phase.
///
/// Consecutive points are neighbours on screen and share most of their buckets, so a chunk of them reuses the same
/// filed photons from cache.
const POINT_CHUNK: usize = 1024;

/// Smallest cosine between a point's normal and a photon's normal for the photon to count.
///
/// Photons on the far side of a thin wall (negative cosine) or on a perpendicular wall at a corner (cosine near zero)
/// carry no contribution for the point; counting them anyway would shrink the radius for nothing.
pub const MIN_NORMAL_COSINE: f32 = 1e-3;

/// A photon stored at a surface hit.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Photon {
    /// Hit position.
    pub p: Vec3,
    /// Unit direction from the hit toward where the photon came from.
    pub wi: Vec3,
    /// Geometric normal at the hit, oriented to the side the photon arrived from, so `n.dot(wi) > 0`.
    pub n: Vec3,
    /// Flux carried by the photon per RGB channel.
    pub flux: [f32; 3],
}

/// Whether photon `photon` counts for the point with centre `c`, normal `n` and squared radius `r2`.
///
/// The rule is |p - c|^2 < R^2 (strict, evaluated in f64) and dot(n_point, n_photon) > [`MIN_NORMAL_COSINE`].
#[inline]
pub fn accepts(c: Vec3, n: Vec3, r2: f64, photon: &Photon) -> bool {
    accepts_at(c, n, r2, photon.p, photon.n)
}

/// The acceptance rule of [`accepts`] for a photon at `p` with normal `photon_n`.
///
/// The squared distance is (p_x - c_x)^2 + (p_y - c_y)^2 + (p_z - c_z)^2 summed left to right in f64 from the
/// f32 coordinates, so every caller rounds identically.
/// It is written out rather than as the iterator chain over coordinate arrays it used to be, which rounds the same
/// way (the sum's -0.0 start adds nothing to a non-negative term) but compiled to much slower code: the original
/// photon-centric search of the synthetic gather benchmark went from 16.6 to 5.8 us per photon with this alone.
#[inline]
fn accepts_at(c: Vec3, n: Vec3, r2: f64, p: Vec3, photon_n: Vec3) -> bool {
    let dx = f64::from(p.x) - f64::from(c.x);
    let dy = f64::from(p.y) - f64::from(c.y);
    let dz = f64::from(p.z) - f64::from(c.z);
    dx * dx + dy * dy + dz * dz < r2 && n.dot(photon_n) > MIN_NORMAL_COSINE
}

/// What the acceptance test reads of the filed photons, as a struct of arrays grouped by bucket.
///
/// A point's scan of a bucket streams through contiguous memory instead of chasing photon indices, and the separate
/// coordinate arrays let the compiler evaluate the f32 prefilter of [`PointTest`] four photons at a time.
#[derive(Clone, Debug, Default)]
struct FiledPhotons {
    /// Hit positions.
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
    /// Geometric normals at the hits.
    nx: Vec<f32>,
    ny: Vec<f32>,
    nz: Vec<f32>,
    /// Indices of the photons in the pass.
    j: Vec<u32>,
}

impl FiledPhotons {
    /// Resizes every array to `len` slots, reusing the allocations.
    fn reset(&mut self, len: usize) {
        for v in [&mut self.x, &mut self.y, &mut self.z, &mut self.nx, &mut self.ny, &mut self.nz] {
            v.clear();
            v.resize(len, 0.0);
        }
        self.j.clear();
        self.j.resize(len, 0);
    }

    /// Disjoint mutable views of the slots in each of `ranges`, which must be ascending and non-overlapping.
    fn split_by_ranges(&mut self, ranges: &[std::ops::Range<usize>]) -> Vec<FiledSlots<'_>> {
        let [x, y, z, nx, ny, nz] = [&mut self.x, &mut self.y, &mut self.z, &mut self.nx, &mut self.ny, &mut self.nz]
            .map(|v| split_by_ranges(v.as_mut_slice(), ranges).into_iter());
        let j = split_by_ranges(&mut self.j, ranges).into_iter();
        x.zip(y)
            .zip(z)
            .zip(nx)
            .zip(ny)
            .zip(nz)
            .zip(j)
            .map(|((((((x, y), z), nx), ny), nz), j)| FiledSlots { x, y, z, nx, ny, nz, j })
            .collect()
    }

    /// The photons in `start..end`.
    #[inline]
    fn run(&self, start: usize, end: usize) -> Run<'_> {
        Run {
            x: &self.x[start..end],
            y: &self.y[start..end],
            z: &self.z[start..end],
            nx: &self.nx[start..end],
            ny: &self.ny[start..end],
            nz: &self.nz[start..end],
            j: &self.j[start..end],
        }
    }
}

/// A contiguous range of the slots of [`FiledPhotons`], written by one thread of the filing.
#[derive(Debug)]
struct FiledSlots<'a> {
    x: &'a mut [f32],
    y: &'a mut [f32],
    z: &'a mut [f32],
    nx: &'a mut [f32],
    ny: &'a mut [f32],
    nz: &'a mut [f32],
    j: &'a mut [u32],
}

impl FiledSlots<'_> {
    #[inline]
    fn set(&mut self, slot: usize, photon: &Photon, j: u32) {
        (self.x[slot], self.y[slot], self.z[slot]) = (photon.p.x, photon.p.y, photon.p.z);
        (self.nx[slot], self.ny[slot], self.nz[slot]) = (photon.n.x, photon.n.y, photon.n.z);
        self.j[slot] = j;
    }
}

/// `0..len` cut into `parts` contiguous ranges whose lengths differ by at most one.
fn split_evenly(len: usize, parts: usize) -> Vec<std::ops::Range<usize>> {
    let parts = parts.clamp(1, len.max(1));
    (0..parts).map(|k| len * k / parts..len * (k + 1) / parts).collect()
}

/// Disjoint mutable sub-slices of `v`, one per range of `ranges`, which must be ascending and non-overlapping.
fn split_by_ranges<'a, T>(mut v: &'a mut [T], ranges: &[std::ops::Range<usize>]) -> Vec<&'a mut [T]> {
    let mut out = Vec::with_capacity(ranges.len());
    let mut at = 0;
    for r in ranges {
        let (_, rest) = std::mem::take(&mut v).split_at_mut(r.start - at);
        let (part, rest) = rest.split_at_mut(r.len());
        out.push(part);
        v = rest;
        at = r.end;
    }
    out
}

/// The filed photons of one bucket; all slices have the same length.
#[derive(Clone, Copy, Debug)]
struct Run<'a> {
    x: &'a [f32],
    y: &'a [f32],
    z: &'a [f32],
    nx: &'a [f32],
    ny: &'a [f32],
    nz: &'a [f32],
    j: &'a [u32],
}

impl Run<'_> {
    #[inline]
    fn p(&self, k: usize) -> Vec3 {
        Vec3::new(self.x[k], self.y[k], self.z[k])
    }

    #[inline]
    fn n(&self, k: usize) -> Vec3 {
        Vec3::new(self.nx[k], self.ny[k], self.nz[k])
    }
}

/// Per-thread scratch space of the per-point phase.
#[derive(Debug, Default)]
struct Scratch {
    /// Accepted photon indices of the current point; entries past the point's count are scratch.
    accepted: Vec<u32>,
    /// Acceptance flag of every photon of the current run.
    flags: Vec<u8>,
}

/// Smallest squared radius for which the f32 prefilter of [`PointTest`] is used; below it, f32 underflow could
/// exceed the prefilter's margin.
const PREFILTER_MIN_R2: f64 = 1e-30;

/// Largest squared radius for which the f32 prefilter of [`PointTest`] is used, far below the f32 overflow threshold.
const PREFILTER_MAX_R2: f64 = 1e30;

/// Relative margin 2^-18 of the f32 prefilter, well above the at most 5 u = 5 * 2^-24 relative error of an f32
/// squared distance of finite f32 coordinates plus the 5 * 2^-53 of the f64 one.
const PREFILTER_MARGIN: f64 = 1.0 / (1u32 << 18) as f64;

/// The acceptance test of one point, evaluated over runs of filed photons.
///
/// The exact rule compares the f64 squared distance with R^2.
/// Most candidates are decided by an f32 prefilter instead: the f32 squared distance d is within 5 * 2^-24 of the
/// exact one (every term is non-negative, and 1e-30 <= R^2 <= 1e30 keeps underflow and overflow out of the margin),
/// so d < `inside` = R^2 (1 - 2^-18) implies the f64 test accepts and d >= `outside` = R^2 (1 + 2^-18) implies it
/// rejects; only the rare d in between, and every candidate of a point outside that radius range, take the f64 test.
/// The normal test is the f32 dot product of [`accepts`], evaluated in the same order.
/// The decision is therefore exactly that of [`accepts`], and deterministic.
#[derive(Clone, Copy, Debug)]
struct PointTest {
    c: Vec3,
    n: Vec3,
    r2: f64,
    /// Largest f32 at most R^2 (1 - 2^-18).
    inside: f32,
    /// Smallest f32 at least R^2 (1 + 2^-18).
    outside: f32,
    /// Whether R^2 lies in the range where the prefilter is sound.
    prefilter: bool,
}

impl PointTest {
    #[inline]
    fn new(c: Vec3, n: Vec3, r2: f64) -> Self {
        let prefilter = (PREFILTER_MIN_R2..=PREFILTER_MAX_R2).contains(&r2);
        let (inside, outside) = if prefilter {
            (f32_at_most(r2 * (1.0 - PREFILTER_MARGIN)), f32_at_least(r2 * (1.0 + PREFILTER_MARGIN)))
        } else {
            (0.0, 0.0)
        };
        Self { c, n, r2, inside, outside, prefilter }
    }

    /// Appends to `scratch.accepted`, from position `len` on, the indices of the photons of `run` this point
    /// accepts, in run order, and returns the new length.
    #[inline]
    fn scan(&self, run: Run<'_>, scratch: &mut Scratch, len: usize) -> usize {
        let l = run.j.len();
        if scratch.accepted.len() < len + l {
            scratch.accepted.resize(len + l, 0);
        }
        if scratch.flags.len() < l {
            scratch.flags.resize(l, 0);
        }
        let flags = &mut scratch.flags[..l];
        if self.prefilter {
            self.prefilter_run(run, flags);
        } else {
            for k in 0..l {
                flags[k] = u8::from(accepts_at(self.c, self.n, self.r2, run.p(k), run.n(k)));
            }
        }
        // Every index is written at the next free slot, which advances only past accepted photons, so the append has
        // no branch to mispredict although about half of the candidates are accepted.
        let slots = &mut scratch.accepted[len..len + l];
        let mut m = 0;
        for k in 0..l {
            slots[m] = run.j[k];
            m += usize::from(flags[k]);
        }
        len + m
    }

    /// Sets `flags[k]` to whether photon k of `run` is accepted, deciding by the f32 prefilter where it is conclusive.
    ///
    /// The first loop has no branches and reads only contiguous f32 arrays, so the compiler vectorises it.
    /// Compared side by side with the exact f64 test applied to every candidate of the same arrays, this took the
    /// gather of the synthetic benchmark (`examples/gather_bench.rs`) from 3040 to 1910 ns of CPU time per photon.
    #[inline]
    fn prefilter_run(&self, run: Run<'_>, flags: &mut [u8]) {
        let l = flags.len();
        let (x, y, z) = (&run.x[..l], &run.y[..l], &run.z[..l]);
        let (nx, ny, nz) = (&run.nx[..l], &run.ny[..l], &run.nz[..l]);
        let (c, n) = (self.c, self.n);
        let mut borderline = false;
        for k in 0..l {
            let (dx, dy, dz) = (x[k] - c.x, y[k] - c.y, z[k] - c.z);
            let d2 = dx * dx + dy * dy + dz * dz;
            let cosine = n.x * nx[k] + n.y * ny[k] + n.z * nz[k];
            flags[k] = u8::from((d2 < self.inside) & (cosine > MIN_NORMAL_COSINE));
            borderline |= (d2 >= self.inside) & (d2 < self.outside);
        }
        if borderline {
            for k in 0..l {
                let d = run.p(k) - c;
                let d2 = d.x * d.x + d.y * d.y + d.z * d.z;
                if d2 >= self.inside && d2 < self.outside {
                    flags[k] = u8::from(accepts_at(c, n, self.r2, run.p(k), run.n(k)));
                }
            }
        }
    }
}

/// Largest f32 that is at most the positive, normal-range `x`.
#[inline]
fn f32_at_most(x: f64) -> f32 {
    let f = x as f32;
    if f64::from(f) > x {
        f32::from_bits(f.to_bits() - 1)
    } else {
        f
    }
}

/// Smallest f32 that is at least the positive, normal-range `x`.
#[inline]
fn f32_at_least(x: f64) -> f32 {
    let f = x as f32;
    if f64::from(f) < x {
        f32::from_bits(f.to_bits() + 1)
    } else {
        f
    }
}

/// Reusable buffers of the photon gather; one instance serves every pass of a render.
///
/// # Acceptance rule
///
/// Photon j counts for point i if and only if |p_j - c_i|^2 < R_i^2 (strict) and dot(n_i, n_j) > 1e-3, where n_i is
/// the point's geometric normal oriented toward the camera side and n_j the photon's geometric normal oriented toward
/// the side it arrived from.
/// Photons on the other side of a thin wall, or on a perpendicular wall at a corner, therefore never count: their
/// contribution is zero, and counting them in M would shrink the radius without adding flux.
#[derive(Clone, Debug, Default)]
pub struct Gatherer {
    /// The photons of grid bucket b are `filed[offsets[b]..offsets[b + 1]]`, in photon order.
    offsets: Vec<u32>,
    /// Packed photons grouped by bucket; a photon appears once per level whose bucket at its position holds points.
    filed: FiledPhotons,
    /// Scatter position of every bucket during the filing.
    cursor: Vec<u32>,
    /// The bucket of every photon in each level that stores points, [`NO_BUCKET`] where it has none, photon-major.
    photon_buckets: Vec<u32>,
    /// Photon counts of the last [`Gatherer::accumulate_pass`].
    pass_m: Vec<u32>,
    /// Flux sums of the last [`Gatherer::accumulate_pass`].
    pass_phi: Vec<[f64; 3]>,
}

impl Gatherer {
    /// Creates a gatherer with empty buffers; they grow during the first passes and are reused afterwards.
    pub fn new() -> Self {
        Self::default()
    }

    /// Gathers one pass of photons: `out_m[i]` = M_i, the number of photons accepted by point i, and
    /// `out_phi[i]` = Phi_i, the sum over those photons, in photon-index order, of `weight(i, photon)` in f64.
    ///
    /// `grid` must have been built from `centres` and the current `stats.r2`; `normals[i]` is the geometric normal of
    /// point i oriented toward the camera side.
    /// `weight` usually returns the photon flux times the BSDF of the point for the photon's direction.
    /// See the type documentation for the acceptance rule.
    /// The result is bit-identical whatever the number of rayon threads.
    ///
    /// # Panics
    ///
    /// Panics when the per-point slices differ in length, the grid was built for a different number of points, or
    /// there are more than `u32::MAX` photons.
    pub fn gather<W>(
        &mut self,
        grid: &PointGrid,
        centres: &[Vec3],
        normals: &[Vec3],
        stats: &ProgressiveStats,
        photons: &[Photon],
        weight: W,
        out_m: &mut [u32],
        out_phi: &mut [[f64; 3]],
    ) where
        W: Fn(u32, &Photon) -> [f32; 3] + Sync,
    {
        let count = centres.len();
        assert!(normals.len() == count && stats.len() == count, "one normal and one radius per point are required");
        assert!(out_m.len() == count && out_phi.len() == count, "one output slot per point is required");
        assert_eq!(grid.point_count(), count, "the grid was built for a different set of points");
        assert!(photons.len() <= u32::MAX as usize, "at most u32::MAX photons fit in one pass");
        self.file_photons(grid, photons);
        self.gather_points(grid, centres, normals, &stats.r2, photons, &weight, out_m, out_phi);
    }

    /// Runs one full progressive pass: rebuilds `grid` from the current radii, gathers `photons`, and applies
    /// N' = N + alpha M, R'^2 = R^2 (N + alpha M) / (N + M), tau' = (tau + Phi) R'^2 / R^2 to every point.
    ///
    /// The per-pass counts and sums live in the gatherer, so a render loop needs no buffers of its own.
    /// The gather does not read the grid's point entries, so the rebuild leaves them to be filled by the grid's
    /// first [`PointGrid::for_each_candidate`], if any.
    pub fn accumulate_pass<W>(
        &mut self,
        grid: &mut PointGrid,
        centres: &[Vec3],
        normals: &[Vec3],
        stats: &mut ProgressiveStats,
        photons: &[Photon],
        weight: W,
        alpha: f64,
    ) where
        W: Fn(u32, &Photon) -> [f32; 3] + Sync,
    {
        grid.build_buckets(centres, &stats.r2);
        let mut m = std::mem::take(&mut self.pass_m);
        let mut phi = std::mem::take(&mut self.pass_phi);
        m.resize(centres.len(), 0);
        phi.resize(centres.len(), [0.0; 3]);
        self.gather(grid, centres, normals, stats, photons, weight, &mut m, &mut phi);
        stats.update_all(&m, &phi, alpha);
        self.pass_m = m;
        self.pass_phi = phi;
    }

    /// Files every photon under its bucket in each level that stores points, by a stable counting sort:
    /// offset_b = sum_{b' < b} count_b', then filed[cursor_b++] = photon j for the photons read in index order, which
    /// keeps each bucket's photons in photon-index order.
    ///
    /// Buckets without points are skipped, since no point would ever scan them.
    /// The sort's result is unique (each bucket lists its photons in ascending index), so it may run in parallel in
    /// any split without changing a bit: first every photon's buckets are looked up, in parallel over photons; then
    /// the buckets are split into as many contiguous ranges as there are threads, and each range counts, and later
    /// scatters, the photons of its own buckets into its own contiguous part of the filed arrays.
    /// Every range reads the whole list of photon buckets, a sequential stream of a few bytes per photon, but writes
    /// only its own slots, so no atomics or locks are needed.
    fn file_photons(&mut self, grid: &PointGrid, photons: &[Photon]) {
        let levels = grid.occupied_level_count();
        let buckets = grid.bucket_count();
        self.photon_buckets.clear();
        self.photon_buckets.resize(photons.len() * levels, NO_BUCKET);
        if levels > 0 {
            self.photon_buckets.par_chunks_mut(FILING_CHUNK * levels).zip(photons.par_chunks(FILING_CHUNK)).for_each(
                |(out, photons)| {
                    for (out, photon) in out.chunks_exact_mut(levels).zip(photons) {
                        grid.occupied_buckets(photon.p, out);
                    }
                },
            );
        }
        let photon_buckets = &self.photon_buckets;
        let ranges = split_evenly(buckets, rayon::current_num_threads());
        self.offsets.clear();
        self.offsets.resize(buckets + 1, 0);
        split_by_ranges(&mut self.offsets[1..], &ranges).into_par_iter().zip(&ranges).for_each(|(counts, range)| {
            for &b in photon_buckets {
                if let Some(k) = (b as usize).checked_sub(range.start).filter(|&k| k < counts.len()) {
                    counts[k] += 1;
                }
            }
        });
        for b in 1..self.offsets.len() {
            self.offsets[b] += self.offsets[b - 1];
        }
        let total = *self.offsets.last().unwrap_or(&0) as usize;
        self.filed.reset(total);
        self.cursor.clear();
        self.cursor.extend_from_slice(&self.offsets[..self.offsets.len() - 1]);
        let slot_ranges: Vec<std::ops::Range<usize>> =
            ranges.iter().map(|r| self.offsets[r.start] as usize..self.offsets[r.end] as usize).collect();
        let parts = self.filed.split_by_ranges(&slot_ranges);
        let cursors = split_by_ranges(&mut self.cursor, &ranges);
        parts.into_par_iter().zip(cursors).zip(&ranges).zip(&slot_ranges).for_each(
            |(((mut part, cursor), range), slots)| {
                if levels == 0 {
                    return;
                }
                for (j, (photon, bs)) in photons.iter().zip(photon_buckets.chunks_exact(levels)).enumerate() {
                    for &b in bs {
                        if let Some(k) = (b as usize).checked_sub(range.start).filter(|&k| k < cursor.len()) {
                            let slot = &mut cursor[k];
                            part.set(*slot as usize - slots.start, photon, j as u32);
                            *slot += 1;
                        }
                    }
                }
            },
        );
    }

    /// Computes, in parallel over points, M_i = |A_i| and Phi_i = sum_{j in A_i} weight(i, photon_j) in ascending j,
    /// where A_i is the set of photons filed under point i's buckets that pass the acceptance rule.
    ///
    /// A photon that point i accepts lies in the box c_i +- R'_i, so it is filed under one of point i's buckets at the
    /// point's level; each bucket of a point is distinct and holds a photon at most once, so no photon counts twice.
    fn gather_points<W>(
        &self,
        grid: &PointGrid,
        centres: &[Vec3],
        normals: &[Vec3],
        r2: &[f64],
        photons: &[Photon],
        weight: &W,
        out_m: &mut [u32],
        out_phi: &mut [[f64; 3]],
    ) where
        W: Fn(u32, &Photon) -> [f32; 3] + Sync,
    {
        let (offsets, filed) = (&self.offsets, &self.filed);
        out_m.par_chunks_mut(POINT_CHUNK).zip(out_phi.par_chunks_mut(POINT_CHUNK)).enumerate().for_each_init(
            Scratch::default,
            |scratch: &mut Scratch, (chunk, (m, phi))| {
                let first = chunk * POINT_CHUNK;
                for k in 0..m.len() {
                    let i = first + k;
                    let mut len = 0;
                    let buckets = grid.buckets_of_point(i);
                    if !buckets.is_empty() {
                        let test = PointTest::new(centres[i], normals[i], r2[i]);
                        for &b in buckets {
                            let b = b as usize;
                            let run = filed.run(offsets[b] as usize, offsets[b + 1] as usize);
                            len = test.scan(run, scratch, len);
                        }
                        // Every bucket lists its photons in photon order, so only photons from several buckets
                        // need to be merged; the indices are distinct, so an unstable sort is exact.
                        if buckets.len() > 1 {
                            scratch.accepted[..len].sort_unstable();
                        }
                    }
                    let accepted = &scratch.accepted[..len];
                    let mut sum = [0.0f64; 3];
                    for &j in accepted.iter() {
                        let w = weight(i as u32, &photons[j as usize]);
                        for c in 0..3 {
                            sum[c] += f64::from(w[c]);
                        }
                    }
                    m[k] = len as u32;
                    phi[k] = sum;
                }
            },
        );
    }
}
