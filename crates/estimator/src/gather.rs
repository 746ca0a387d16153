//! Deterministic parallel gather of one pass's photons into the measurement points.
//!
//! The gather runs in three phases whose results do not depend on how rayon schedules them:
//! fixed-size photon chunks find the (point, photon) pairs that pass the acceptance rule, a stable counting sort
//! groups the pairs by point in photon order, and every point then sums its photons in that order.
//! The sums are therefore bit-identical for any number of threads.

use caustic_math::Vec3;
use rayon::prelude::*;

use crate::grid::PointGrid;
use crate::stats::ProgressiveStats;

/// Photons per parallel work item of the search phase.
///
/// The chunking is part of the result's definition (records are concatenated in chunk order), so it is a constant
/// rather than something derived from the number of threads.
pub const PHOTON_CHUNK: usize = 4096;

/// Points per parallel work item of the summation phase.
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
    let d = [photon.p.x, photon.p.y, photon.p.z].into_iter().zip([c.x, c.y, c.z]);
    let d2: f64 = d.map(|(a, b)| f64::from(a) - f64::from(b)).map(|d| d * d).sum();
    d2 < r2 && n.dot(photon.n) > MIN_NORMAL_COSINE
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
    /// Accepted (point, photon) pairs of every photon chunk, in photon order within a chunk.
    chunk_records: Vec<Vec<(u32, u32)>>,
    /// CSR offsets: the photons of point i are `photon_ids[offsets[i]..offsets[i + 1]]`.
    offsets: Vec<u32>,
    /// Photon indices grouped by point, ascending within a point.
    photon_ids: Vec<u32>,
    /// Scatter position of every point during the counting sort.
    cursor: Vec<u32>,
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
        self.find_pairs(grid, centres, normals, &stats.r2, photons);
        self.sort_by_point(count);
        self.sum_per_point(photons, &weight, out_m, out_phi);
    }

    /// Runs one full progressive pass: rebuilds `grid` from the current radii, gathers `photons`, and applies
    /// N' = N + alpha M, R'^2 = R^2 (N + alpha M) / (N + M), tau' = (tau + Phi) R'^2 / R^2 to every point.
    ///
    /// The per-pass counts and sums live in the gatherer, so a render loop needs no buffers of its own.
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
        grid.build(centres, &stats.r2);
        let mut m = std::mem::take(&mut self.pass_m);
        let mut phi = std::mem::take(&mut self.pass_phi);
        m.resize(centres.len(), 0);
        phi.resize(centres.len(), [0.0; 3]);
        self.gather(grid, centres, normals, stats, photons, weight, &mut m, &mut phi);
        stats.update_all(&m, &phi, alpha);
        self.pass_m = m;
        self.pass_phi = phi;
    }

    /// Finds, for every photon j, the points i with |p_j - c_i|^2 < R_i^2 and dot(n_i, n_j) > 1e-3, recording
    /// (i, j) per fixed-size photon chunk in photon order.
    fn find_pairs(&mut self, grid: &PointGrid, centres: &[Vec3], normals: &[Vec3], r2: &[f64], photons: &[Photon]) {
        let chunks = photons.len().div_ceil(PHOTON_CHUNK);
        // Chunk buffers beyond the current pass keep their capacity for later, larger passes.
        if self.chunk_records.len() < chunks {
            self.chunk_records.resize_with(chunks, Vec::new);
        }
        photons.par_chunks(PHOTON_CHUNK).zip(self.chunk_records[..chunks].par_iter_mut()).enumerate().for_each(
            |(chunk, (photons, records))| {
                records.clear();
                let first = chunk * PHOTON_CHUNK;
                for (k, photon) in photons.iter().enumerate() {
                    let j = (first + k) as u32;
                    grid.for_each_candidate(photon.p, |i| {
                        let i_us = i as usize;
                        if accepts(centres[i_us], normals[i_us], r2[i_us], photon) {
                            records.push((i, j));
                        }
                    });
                }
            },
        );
        self.chunk_records[chunks..].iter_mut().for_each(Vec::clear);
    }

    /// Stable counting sort of the records by point index into CSR form: offset_i = sum_{i' < i} M_i', then
    /// photon_ids[cursor_i++] = j for the records read in chunk order, which keeps each point's photons in
    /// photon-index order.
    fn sort_by_point(&mut self, count: usize) {
        self.offsets.clear();
        self.offsets.resize(count + 1, 0);
        for records in &self.chunk_records {
            for &(i, _) in records {
                self.offsets[i as usize + 1] += 1;
            }
        }
        for i in 1..self.offsets.len() {
            self.offsets[i] += self.offsets[i - 1];
        }
        self.photon_ids.clear();
        self.photon_ids.resize(self.offsets[count] as usize, 0);
        self.cursor.clear();
        self.cursor.extend_from_slice(&self.offsets[..count]);
        for records in &self.chunk_records {
            for &(i, j) in records {
                let slot = &mut self.cursor[i as usize];
                self.photon_ids[*slot as usize] = j;
                *slot += 1;
            }
        }
    }

    /// Computes M_i = offsets_{i+1} - offsets_i and Phi_i = sum_j weight(i, photon_j) in photon order, in parallel
    /// over points.
    fn sum_per_point<W>(&self, photons: &[Photon], weight: &W, out_m: &mut [u32], out_phi: &mut [[f64; 3]])
    where
        W: Fn(u32, &Photon) -> [f32; 3] + Sync,
    {
        let offsets = &self.offsets;
        let photon_ids = &self.photon_ids;
        out_m.par_chunks_mut(POINT_CHUNK).zip(out_phi.par_chunks_mut(POINT_CHUNK)).enumerate().for_each(
            |(chunk, (m, phi))| {
                let first = chunk * POINT_CHUNK;
                for k in 0..m.len() {
                    let i = first + k;
                    let ids = &photon_ids[offsets[i] as usize..offsets[i + 1] as usize];
                    let mut sum = [0.0f64; 3];
                    for &j in ids {
                        let w = weight(i as u32, &photons[j as usize]);
                        for c in 0..3 {
                            sum[c] += f64::from(w[c]);
                        }
                    }
                    m[k] = ids.len() as u32;
                    phi[k] = sum;
                }
            },
        );
    }
}
