//! Deterministic parallel gather of one pass's photons into the measurement points.
//!
//! The photons of a pass are sorted once along a Morton (Z-order) curve of a uniform grid over the measurement
//! points' gather boxes, 2^21 cells a side, and copied in that order into packed arrays of what the gather reads.
//! Any cube of 2^k x 2^k x 2^k cells aligned to its size then holds a contiguous run of the sorted photons, whose ends
//! a table of first sorted positions by key prefix gives (two loads where keys have at most 21 bits, with a short
//! binary search where they have more), so every level of a hierarchy of grids with cells of 2^k base cells is
//! available at once, from one sorted copy.
//! Every point, in parallel over fixed point chunks, picks the level whose cells are just large enough for its box
//! c +- R to overlap at most two of them per axis, and scans the photons of those at most eight cells, or of the at
//! most four per axis of the next finer level when the photons they leave out are worth the runs they add
//! ([`finer_pays`]), and sums the flux of those that pass the acceptance rule in sorted order.
//! A run whose photons all have one normal (the usual case on flat walls) takes the normal test once and scans only
//! the distances.
//! The order is a function of the photons alone (ties in the Morton key are broken by photon index), and each
//! point's sum depends only on its own inputs, so the sums are bit-identical for any number of threads.
//!
//! Earlier versions filed a copy of every photon under a hash bucket in each level of a multi-level hash grid built
//! over the points each pass, and every point then merged the accepted photon indices of its buckets back into
//! photon order and read the photons again to sum them.
//! On a 512 x 512 render with four points per pixel (`scenes/cornell-point`, 1.16 M points, 1.9 M photon deposits
//! a pass), the points spread over four levels, so every photon was copied about four times; the grid build, the
//! filing and the gather took 0.08, 0.5 and 0.65 s a pass on two threads, 1.9 times the tracing of the photons.

use caustic_math::{is_finite3, Rgb, Vec3};
use rayon::prelude::*;

use crate::stats::{update_point, ProgressiveStats};

/// Photons per work item of the photon-centric search that earlier versions of the gather ran.
///
/// The gather works per point and its result depends on no chunking; the constant remains for callers that size
/// photon batches by it.
pub const PHOTON_CHUNK: usize = 4096;

/// Photons per parallel work item of the key computation and of the copy in sorted order; the result does not
/// depend on it.
const SORT_CHUNK: usize = 16_384;

/// Points per parallel work item of the per-point phase.
///
/// Consecutive points are neighbours on screen and share most of their cells, so a chunk of them reuses the same
/// sorted photons from cache.
const POINT_CHUNK: usize = 1024;

/// Interleaved partial sums of the scan of a run.
const LANES: usize = 8;

/// Bits of the grid coordinate per axis; the Morton key of a base cell has three times as many.
const GRID_BITS: u32 = 21;

/// Cells per axis of the base grid.
const GRID_CELLS: u64 = 1 << GRID_BITS;

/// Bits of the key that index [`Gatherer::top`], the table that narrows every binary search.
///
/// Keys of at most this many bits (those of a 512 x 512 render of `scenes/cornell-point` have 21) find their first
/// sorted position in the table alone, with no search; the table then holds 2^21 + 1 entries (8 MiB). With 18 bits,
/// the per-point phase of a pass took 1.08 to 1.17 times as long from its third pass on, timed on the same photons in
/// one process.
const TOP_BITS: u32 = 21;

/// One point in this many may scan cells larger than its own level's, so that the sort's keys stay short.
const FINE_POINTS: usize = 1000;

/// The stride of the points whose levels [`Domain::coarse_level`] counts among `n`: a power of two, at most
/// [`POINT_CHUNK`], so that every chunk of points starts on the stride, with at least 2^16 points counted where there
/// are that many.
fn level_stride(n: usize) -> usize {
    (1usize << (n >> 16).max(1).ilog2()).min(POINT_CHUNK)
}

/// Most bits of the first radix digit of the sort.
const RADIX_BITS: u32 = 12;

/// Fewest bits of the first radix digit of the sort, where the keys have that many bits.
const RADIX_MIN_BITS: u32 = 8;

/// Key bits below the first radix digit that the sort aims to leave to the counting sort of each bucket: the first
/// digit takes the rest, from [`RADIX_MIN_BITS`] to [`RADIX_BITS`].
///
/// On a 512 x 512 render of `scenes/cornell-point` (21-bit keys, 1.9 million photons a pass), the sort took 0.069 s
/// with a first digit of 8 bits (256 buckets of about 7,400 photons, each then counted by 13 bits) against 0.087 s
/// with 12 bits (4,096 buckets), one after the other on the same photons: the distribution writes ten arrays at
/// every bucket's next slot, and with fewer buckets those writes stay on fewer pages.
const BUCKET_BITS: u32 = 13;

/// Most key bits below the first digit for which a bucket takes the counting sort, 32,768 counters.
const COUNTING_BITS: u32 = 15;

/// Bits of the first radix digit of a sort of keys of `key_bits` bits.
fn radix_bits(key_bits: u32) -> u32 {
    key_bits.saturating_sub(BUCKET_BITS).clamp(RADIX_MIN_BITS, RADIX_BITS)
}

/// The first radix digit of a photon outside the domain, which the sort leaves out; digits are below 2^[`RADIX_BITS`].
const OUTSIDE: u16 = u16::MAX;

/// Relative enlargement of every radius, which absorbs the rounding of the distance test.
const RELATIVE_PAD: f64 = 1e-9;

/// Enlargement of every radius relative to the centre's magnitude, which absorbs the rounding of `c +- R`.
const ABSOLUTE_PAD: f64 = 8.0 * f64::EPSILON;

/// Smallest cosine between a point's normal and a photon's normal for the photon to count.
///
/// Photons on the far side of a thin wall (negative cosine) or on a perpendicular wall at a corner (cosine near zero)
/// carry no contribution for the point; counting them anyway would shrink the radius for nothing.
pub const MIN_NORMAL_COSINE: f32 = 1e-3;

/// A photon stored at a surface hit.
///
/// It keeps no direction: photons are stored only on Lambertian surfaces and gathered only by points on them, whose
/// BSDF does not depend on it, and leaving it out makes a deposit 36 bytes instead of 48.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Photon {
    /// Hit position.
    pub p: Vec3,
    /// Geometric normal at the hit, oriented to the side the photon arrived from.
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
    distance2(c, p) < r2 && n.dot(photon_n) > MIN_NORMAL_COSINE
}

/// The squared distance of [`accepts_at`].
#[inline(always)]
fn distance2(c: Vec3, p: Vec3) -> f64 {
    let dx = f64::from(p.x) - f64::from(c.x);
    let dy = f64::from(p.y) - f64::from(c.y);
    let dz = f64::from(p.z) - f64::from(c.z);
    dx * dx + dy * dy + dz * dz
}

/// The photons of a pass in Morton order, as a struct of arrays of what the gather reads.
///
/// A point's scan of a cell streams through contiguous memory, and the separate coordinate arrays let the compiler
/// evaluate the f32 prefilter of [`PointTest`] several photons at a time.
#[derive(Clone, Debug, Default)]
struct SortedPhotons {
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
    nx: Vec<f32>,
    ny: Vec<f32>,
    nz: Vec<f32>,
    fr: Vec<f32>,
    fg: Vec<f32>,
    fb: Vec<f32>,
    /// Per sorted photon, how many photons before it have a normal other than the photon just before them (the
    /// bits of the three coordinates compared): the photons `start..end` share one normal exactly when
    /// `normal_group[start] == normal_group[end - 1]`, which [`PointTest::sum_run`] reads to test a run's normal
    /// once instead of once per photon.
    normal_group: Vec<u32>,
}

impl SortedPhotons {
    fn arrays_mut(&mut self) -> [&mut Vec<f32>; 9] {
        [
            &mut self.x,
            &mut self.y,
            &mut self.z,
            &mut self.nx,
            &mut self.ny,
            &mut self.nz,
            &mut self.fr,
            &mut self.fg,
            &mut self.fb,
        ]
    }

    /// Numbers [`SortedPhotons::normal_group`] from the normals, in parallel over fixed chunks (the numbers do not
    /// depend on the chunking).
    fn number_normal_groups(&mut self, n: usize) {
        const CHUNK: usize = 65_536;
        let (nx, ny, nz) = (&self.nx[..n], &self.ny[..n], &self.nz[..n]);
        let differs = |k: usize| {
            k > 0
                && (nx[k].to_bits() != nx[k - 1].to_bits()
                    || ny[k].to_bits() != ny[k - 1].to_bits()
                    || nz[k].to_bits() != nz[k - 1].to_bits())
        };
        let mut group = std::mem::take(&mut self.normal_group);
        group.clear();
        group.resize(n, 0);
        // Each chunk numbers its photons from zero, then adds the changes of the chunks before it.
        let changes: Vec<u32> = group
            .par_chunks_mut(CHUNK)
            .enumerate()
            .map(|(c, g)| {
                let mut changes = 0u32;
                for (k, g) in g.iter_mut().enumerate() {
                    changes += u32::from(differs(c * CHUNK + k));
                    *g = changes;
                }
                changes
            })
            .collect();
        let offsets: Vec<u32> = changes
            .iter()
            .scan(0u32, |sum, &c| {
                let before = *sum;
                *sum += c;
                Some(before)
            })
            .collect();
        group.par_chunks_mut(CHUNK).zip(offsets).for_each(|(g, offset)| g.iter_mut().for_each(|g| *g += offset));
        self.normal_group = group;
    }

    /// The photons in `start..end`, in slices that extend to the next multiple of [`LANES`] photons (into the
    /// photons after the run, or the [`LANES`] padding slots after the last photon).
    #[inline(always)]
    fn run(&self, start: usize, end: usize) -> Run<'_> {
        let len = end - start;
        let padded = start + len.next_multiple_of(LANES);
        Run {
            len,
            one_normal: len > 0 && self.normal_group[start] == self.normal_group[end - 1],
            x: &self.x[start..padded],
            y: &self.y[start..padded],
            z: &self.z[start..padded],
            nx: &self.nx[start..padded],
            ny: &self.ny[start..padded],
            nz: &self.nz[start..padded],
            fr: &self.fr[start..padded],
            fg: &self.fg[start..padded],
            fb: &self.fb[start..padded],
        }
    }
}

/// A contiguous run of `len` sorted photons; all slices have the same length, `len` rounded up to a multiple of
/// [`LANES`], and the photons after the first `len` are not the run's.
#[derive(Clone, Copy, Debug)]
struct Run<'a> {
    len: usize,
    /// Whether every photon of the run has the same normal, bit for bit.
    one_normal: bool,
    x: &'a [f32],
    y: &'a [f32],
    z: &'a [f32],
    nx: &'a [f32],
    ny: &'a [f32],
    nz: &'a [f32],
    fr: &'a [f32],
    fg: &'a [f32],
    fb: &'a [f32],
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

/// The uniform base grid of one pass: 2^21 cells per axis over a cube that contains every point's padded box.
#[derive(Clone, Copy, Debug)]
struct Domain {
    lo: [f64; 3],
    hi: [f64; 3],
    /// Base cells per unit length.
    inv_cell: f64,
    /// The finest level any point scans; keys drop the 3 * `coarse` bits below it.
    coarse: u32,
}

impl Domain {
    /// The cube around the padded boxes of every point that can gather, or `None` when no point can.
    fn of_points(centres: &[Vec3], r2: &[f64]) -> Option<Self> {
        let (lo, hi) = centres
            .par_chunks(POINT_CHUNK)
            .zip(r2.par_chunks(POINT_CHUNK))
            .map(|(centres, r2)| {
                let mut lo = [f64::INFINITY; 3];
                let mut hi = [f64::NEG_INFINITY; 3];
                for (c, &r2) in centres.iter().zip(r2) {
                    if let Some(r) = padded_radius(*c, r2) {
                        let c = c.to_array();
                        for a in 0..3 {
                            lo[a] = lo[a].min(f64::from(c[a]) - r);
                            hi[a] = hi[a].max(f64::from(c[a]) + r);
                        }
                    }
                }
                (lo, hi)
            })
            // Minimum and maximum are exact, so any reduction order gives the same bounds.
            .reduce(
                || ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
                |a, b| ([0, 1, 2].map(|k| a.0[k].min(b.0[k])), [0, 1, 2].map(|k| a.1[k].max(b.1[k]))),
            );
        if lo[0] > hi[0] {
            return None;
        }
        let extent = (0..3).map(|a| hi[a] - lo[a]).fold(0.0f64, f64::max);
        // A degenerate or astronomically small extent still gets a finite cell size; the clamp in `cell` keeps
        // every coordinate on the grid, and any monotone quantisation keeps the search conservative.
        let inv_cell = (GRID_CELLS as f64 / extent).min(1e300);
        let mut domain = Self { lo, hi, inv_cell, coarse: 0 };
        domain.coarse = domain.coarse_level(centres, r2);
        Some(domain)
    }

    /// The finest level worth keeping apart in the sort: the largest level below which at most one point in
    /// [`FINE_POINTS`] would scan; those few scan that level's larger cells instead.
    ///
    /// The sort then orders photons only down to cells of that level, so its keys are short: 21 bits instead of 63 on
    /// a 512 x 512 render of `scenes/cornell-point`.
    ///
    /// The levels are counted over every [`level_stride`]-th point, at least 2^16 of them where there are more
    /// (the sample depends only on the number of points): the level is a choice of speed, never of which photons a
    /// point finds, and counting every point took 9 ms of a pass on cornell-point (588,709 points).
    fn coarse_level(&self, centres: &[Vec3], r2: &[f64]) -> u32 {
        let stride = level_stride(centres.len());
        let histogram = centres
            .par_chunks(POINT_CHUNK)
            .zip(r2.par_chunks(POINT_CHUNK))
            .map(|(centres, r2)| {
                let mut h = [0usize; GRID_BITS as usize + 1];
                for (c, &r2) in centres.iter().zip(r2).step_by(stride) {
                    if let Some(radius) = padded_radius(*c, r2) {
                        h[self.cell_box(*c, radius, 0).0 as usize] += 1;
                    }
                }
                h
            })
            .reduce(
                || [0usize; GRID_BITS as usize + 1],
                |mut a, b| {
                    a.iter_mut().zip(b).for_each(|(a, b)| *a += b);
                    a
                },
            );
        let total: usize = histogram.iter().sum();
        let mut below = 0;
        for (k, &count) in histogram.iter().enumerate() {
            below += count;
            if below * FINE_POINTS > total {
                return k as u32;
            }
        }
        GRID_BITS
    }

    /// The level of the box c +- radius, the smallest at least `coarse` whose cells the box overlaps at most two of
    /// per axis, with the box's first and last base cell per axis (shift them by a level to get that level's cells).
    #[inline]
    fn cell_box(&self, c: Vec3, radius: f64, coarse: u32) -> (u32, [u64; 3], [u64; 3]) {
        let c = c.to_array();
        let lo = [0, 1, 2].map(|a| self.cell(a, f64::from(c[a]) - radius));
        let hi = [0, 1, 2].map(|a| self.cell(a, f64::from(c[a]) + radius));
        let span = (0..3).map(|a| hi[a] - lo[a]).max().unwrap_or(0);
        // The smallest level k with (hi >> k) - (lo >> k) <= 1 on every axis is at least the bit length of the span
        // minus one, and at most one more.
        let mut level = (64 - span.leading_zeros()).saturating_sub(1).max(coarse);
        while level < GRID_BITS && (0..3).any(|a| (hi[a] >> level) - (lo[a] >> level) > 1) {
            level += 1;
        }
        (level, lo, hi)
    }

    /// Raises `coarse` until a key has at most `bits` bits, so that a key and a photon index share one u64; the
    /// points of the finer levels then scan that level's larger cells, which costs time, never correctness.
    fn limit_key_bits(&mut self, bits: u32) {
        self.coarse = self.coarse.max(GRID_BITS.saturating_sub(bits / 3));
    }

    /// Bits of a key: three per axis and level from `coarse` up.
    #[inline]
    fn key_bits(&self) -> u32 {
        3 * (GRID_BITS - self.coarse)
    }

    /// Base-cell coordinate of `x` along axis `a`: floor((x - lo) / cell), clamped to the grid.
    ///
    /// It is non-decreasing in `x`, which is all the search needs: a photon inside a box lies in the cells between
    /// those of the box's corners.
    #[inline]
    fn cell(&self, a: usize, x: f64) -> u64 {
        let q = (x - self.lo[a]) * self.inv_cell;
        // `as` saturates: negative values and NaN become 0, values past the grid its last cell.
        (q as u64).min(GRID_CELLS - 1)
    }

    /// Whether a photon at `p` lies where some point's box reaches.
    #[inline]
    fn contains(&self, p: Vec3) -> bool {
        let p = p.to_array();
        (0..3).all(|a| f64::from(p[a]) >= self.lo[a] && f64::from(p[a]) <= self.hi[a])
    }

    /// Morton key of the cell of `p` at level `coarse`.
    #[inline]
    fn key(&self, p: Vec3) -> u64 {
        let k = self.coarse;
        morton(self.cell(0, f64::from(p.x)) >> k, self.cell(1, f64::from(p.y)) >> k, self.cell(2, f64::from(p.z)) >> k)
    }
}

/// The conservative radius R' = R (1 + 1e-9) + 8 eps max_k |c_k| of a point that can gather, `None` for one that
/// cannot (zero, negative or non-finite squared radius, or a non-finite centre).
///
/// If |p - c|^2 < R^2 holds in the f64 arithmetic of the acceptance rule, p lies inside the box c +- R' even after
/// the rounding of its corners.
#[inline]
fn padded_radius(c: Vec3, r2: f64) -> Option<f64> {
    (r2 > 0.0 && r2.is_finite() && is_finite3(c))
        .then(|| r2.sqrt() * (1.0 + RELATIVE_PAD) + f64::from(c.abs().max_element()) * ABSOLUTE_PAD)
}

/// Spreads the 21 low bits of `v` to every third bit.
#[inline]
fn spread(v: u64) -> u64 {
    let mut x = v & 0x1f_ffff;
    x = (x | x << 32) & 0x1f_0000_0000_ffff;
    x = (x | x << 16) & 0x1f_0000_ff00_00ff;
    x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
    x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
    x = (x | x << 2) & 0x1249_2492_4924_9249;
    x
}

/// Morton key of base cell (x, y, z): bit 3b + a holds bit b of the coordinate along axis a.
#[inline]
fn morton(x: u64, y: u64, z: u64) -> u64 {
    spread(x) | spread(y) << 1 | spread(z) << 2
}

/// Smallest squared radius for which the f32 prefilter of [`PointTest`] is used; below it, f32 underflow could
/// exceed the prefilter's margin.
const PREFILTER_MIN_R2: f64 = 1e-30;

/// Largest squared radius for which the f32 prefilter of [`PointTest`] is used, far below the f32 overflow threshold.
const PREFILTER_MAX_R2: f64 = 1e30;

/// Relative margin 2^-18 of the f32 prefilter, well above the at most 5 u = 5 * 2^-24 relative error of an f32
/// squared distance of finite f32 coordinates plus the 5 * 2^-53 of the f64 one.
const PREFILTER_MARGIN: f64 = 1.0 / (1u32 << 18) as f64;

/// The acceptance test of one point, evaluated over runs of sorted photons.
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

    /// The number and summed flux of the photons of `run` this point accepts.
    ///
    /// Where the f32 prefilter decides every photon of the run, the run is summed in [`LANES`] interleaved f32
    /// partial sums (photon k into lane k mod 8) added in lane order in f64; otherwise in f64 in run order.
    /// Which of the two applies depends only on the point and the run, so either way the result is deterministic.
    /// Where every photon of the run has the same normal ([`Run::one_normal`]), the normal test is evaluated once:
    /// a run that faces away adds nothing, and the scan of one that faces the point tests only the distances, so the
    /// decisions, and the sums, are those of the test photon by photon, bit for bit.
    ///
    /// With `MOMENT`, the third sum is that of flux times squared distance, for the bias estimate
    /// ([`Gatherer::gather_moments`]); without, it is zero and costs nothing. The squared distances are summed
    /// unweighted, and each channel's moment is their mean over the run times the run's summed flux in that channel:
    /// exact where the photons' flux does not vary with their distance from the point (photons of one light, which
    /// carry nearly equal flux), and one multiply-add per photon in the loop that decides most photons instead of
    /// the three of a weighted sum.
    // Always inlined, so that the AVX2 clones of the per-point loops compile it with AVX2 (see `gather_chunk`).
    #[inline(always)]
    fn sum_run<const MOMENT: bool>(&self, run: Run<'_>) -> (u32, [f64; 3], [f64; 3]) {
        if run.one_normal {
            // Every photon's normal test is this one, so the scan need only test the distances.
            let facing = self.n.dot(run.n(0)) > MIN_NORMAL_COSINE;
            if !facing {
                return (0, [0.0; 3], [0.0; 3]);
            }
            if self.prefilter {
                if let Some(sums) = self.sum_run_prefiltered::<MOMENT, false>(run) {
                    return sums;
                }
            }
        } else if self.prefilter {
            if let Some(sums) = self.sum_run_prefiltered::<MOMENT, true>(run) {
                return sums;
            }
        }
        let mut count = 0;
        let mut sum = [0.0f64; 3];
        let mut power_moment = 0.0f64;
        for k in 0..run.len {
            // `accepts_at` written out, so that the moment takes the squared distance it computed.
            let d2 = distance2(self.c, run.p(k));
            if d2 < self.r2 && self.n.dot(run.n(k)) > MIN_NORMAL_COSINE {
                count += 1;
                let f = [f64::from(run.fr[k]), f64::from(run.fg[k]), f64::from(run.fb[k])];
                for a in 0..3 {
                    sum[a] += f[a];
                }
                if MOMENT {
                    power_moment += d2;
                }
            }
        }
        (count, sum, share_moment(power_moment, count, sum))
    }

    /// The sums of [`PointTest::sum_run`] by the f32 prefilter alone, or `None` when some photon of the run lies in
    /// the band where only the exact test can decide; with `NORMALS` false, every photon is taken to pass the normal
    /// test (a run of one normal that faces the point).
    ///
    /// The loop has no branches, reads only contiguous f32 arrays and keeps its sums in lanes, so the compiler
    /// evaluates several photons at a time; an accepted photon adds its flux, a rejected one adds zero.
    // Always inlined, so that the AVX2 clones of the per-point loops compile it with AVX2 (see `gather_chunk`).
    #[inline(always)]
    fn sum_run_prefiltered<const MOMENT: bool, const NORMALS: bool>(
        &self,
        run: Run<'_>,
    ) -> Option<(u32, [f64; 3], [f64; 3])> {
        let mut lanes = Lanes::default();
        // Photon k of the run adds into lane k mod LANES; the last block, past the run's end, masks those lanes.
        let full = run.len / LANES;
        for b in 0..full {
            self.scan_block::<MOMENT, NORMALS>(&run, b * LANES, LANES, &mut lanes);
        }
        if run.len > full * LANES {
            self.scan_block::<MOMENT, NORMALS>(&run, full * LANES, run.len - full * LANES, &mut lanes);
        }
        let Lanes { count, sum, moment, borderline, near } = lanes;
        // With the normals, a lane notes every photon in the band; without, a photon in the band is one below
        // `outside` but not below `inside`, so the two counts differ exactly where some photon lies in it.
        let banded = if NORMALS { borderline.iter().any(|&b| b != 0) } else { near != count };
        if banded {
            return None;
        }
        let total = |lanes: &[f32; LANES]| lanes.iter().fold(0.0f64, |s, &v| s + f64::from(v));
        let sum = [total(&sum[0]), total(&sum[1]), total(&sum[2])];
        let count = count.iter().sum();
        Some((count, sum, share_moment(total(&moment), count, sum)))
    }

    /// Adds the photons `at..at + LANES` of `run`, of which the first `valid` are the run's, into `lanes`: an
    /// accepted photon adds its flux (and with `MOMENT` its squared distance) into its lane, a rejected one or one
    /// past the run adds zero. Without `NORMALS` the normals are not read and only the distance decides.
    // Always inlined, so that the lanes stay in registers and the AVX2 clones compile it with AVX2: the same block
    // as a closure called twice, not inlined, made a torus-glass-cube pass 1.54 times as long.
    #[inline(always)]
    fn scan_block<const MOMENT: bool, const NORMALS: bool>(
        &self,
        run: &Run<'_>,
        at: usize,
        valid: usize,
        lanes: &mut Lanes,
    ) {
        let (c, n) = (self.c, self.n);
        let (inside, outside) = (self.inside, self.outside);
        let (x, y, z) = (&run.x[at..at + LANES], &run.y[at..at + LANES], &run.z[at..at + LANES]);
        let (nx, ny, nz) = (&run.nx[at..at + LANES], &run.ny[at..at + LANES], &run.nz[at..at + LANES]);
        let (fr, fg, fb) = (&run.fr[at..at + LANES], &run.fg[at..at + LANES], &run.fb[at..at + LANES]);
        for lane in 0..LANES {
            let (dx, dy, dz) = (x[lane] - c.x, y[lane] - c.y, z[lane] - c.z);
            let d2 = dx * dx + dy * dy + dz * dz;
            let ours = lane < valid;
            let facing = !NORMALS || n.x * nx[lane] + n.y * ny[lane] + n.z * nz[lane] > MIN_NORMAL_COSINE;
            let hit = (d2 < inside) & facing & ours;
            let pick = |v: f32| if hit { v } else { 0.0 };
            lanes.count[lane] += u32::from(hit);
            lanes.sum[0][lane] += pick(fr[lane]);
            lanes.sum[1][lane] += pick(fg[lane]);
            lanes.sum[2][lane] += pick(fb[lane]);
            if MOMENT {
                lanes.moment[lane] += pick(d2);
            }
            if NORMALS {
                lanes.borderline[lane] |= u32::from((d2 >= inside) & (d2 < outside) & ours);
            } else {
                lanes.near[lane] += u32::from((d2 < outside) & ours);
            }
        }
    }
}

/// The partial sums of the scan of a run, one per lane ([`PointTest::sum_run_prefiltered`]).
#[derive(Clone, Copy, Default)]
struct Lanes {
    count: [u32; LANES],
    sum: [[f32; LANES]; 3],
    moment: [f32; LANES],
    /// With the normal test, non-zero where a photon of the lane lies in the band that only the exact test decides.
    borderline: [u32; LANES],
    /// Without the normal test, the photons of the lane below the band's upper end, accepted or in the band.
    near: [u32; LANES],
}

/// The flux moments from the sum `q` of the squared distances of `count` photons and their summed flux `sum`:
/// the mean squared distance times each channel's flux.
#[inline]
fn share_moment(q: f64, count: u32, sum: [f64; 3]) -> [f64; 3] {
    if count > 0 {
        let mean = q / f64::from(count);
        sum.map(|s| s * mean)
    } else {
        [0.0; 3]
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
///
/// # What it sums
///
/// Phi_i = factor_i * sum_j flux_j over the accepted photons, the sum taken in f64 in the photons' Morton order and
/// multiplied by the point's factor once: measurement points lie on Lambertian surfaces, where the BSDF, and with
/// it the factor path throughput times BSDF, is the same for every photon of the point.
#[derive(Clone, Debug, Default)]
pub struct Gatherer {
    /// Morton key << `index_bits` | photon index, of every photon inside the domain, sorted; the binary searches read
    /// its keys. One u64 a photon rather than a (key, index) pair of 16 bytes.
    order: Vec<u64>,
    /// Bits of the photon index in `order`.
    index_bits: u32,
    /// `top[t]` is the first sorted position whose key has `t` in its [`TOP_BITS`] high bits.
    top: Vec<u32>,
    /// The photons in sorted order.
    sorted: SortedPhotons,
    /// Scratch of the sort: where each bucket of the first radix digit starts.
    bucket_starts: Vec<usize>,
    /// Scratch of the sort: every photon's first radix digit, in photon order, [`OUTSIDE`] for a photon outside the
    /// domain (2 bytes a photon, kept from pass to pass).
    digits: Vec<u16>,
    /// The pass of the last [`Gatherer::accumulate_pass_moments`], per point: the squared radius it gathered with,
    /// and its flux and moment sums.
    pass_r2: Vec<f64>,
    pass_phi: Vec<[f64; 3]>,
    pass_moment: Vec<[f64; 3]>,
}

impl Gatherer {
    /// Creates a gatherer with empty buffers; they grow during the first passes and are reused afterwards.
    pub fn new() -> Self {
        Self::default()
    }

    /// Gathers one pass of photons: `out_m[i]` = M_i, the number of photons accepted by point i, and
    /// `out_phi[i]` = Phi_i = `factors[i]` * (sum of their flux), see the type documentation.
    ///
    /// `normals[i]` is the geometric normal of point i oriented toward the camera side and `r2[i]` its squared
    /// radius; a point with a zero, negative or non-finite squared radius, or a non-finite centre, gathers nothing.
    /// `photons` is the pass, in as many slices as the tracer produced it; photon j is the j-th of their
    /// concatenation.
    /// The result is bit-identical whatever the number of rayon threads.
    ///
    /// # Panics
    ///
    /// Panics when the per-point slices differ in length or there are more than `u32::MAX` photons.
    #[allow(clippy::too_many_arguments)]
    pub fn gather<P: AsRef<[Photon]> + Sync>(
        &mut self,
        centres: &[Vec3],
        normals: &[Vec3],
        r2: &[f64],
        factors: &[Rgb],
        photons: &[P],
        out_m: &mut [u32],
        out_phi: &mut [[f64; 3]],
    ) {
        self.gather_with::<false, P>(centres, normals, r2, factors, photons, out_m, out_phi, &mut []);
    }

    /// The photon counts M of [`Gatherer::gather`] alone, `out_m[i]` for point i, without the flux sums.
    pub fn gather_counts<P: AsRef<[Photon]> + Sync>(
        &mut self,
        centres: &[Vec3],
        normals: &[Vec3],
        r2: &[f64],
        photons: &[P],
        out_m: &mut [u32],
    ) {
        let count = centres.len();
        assert!(normals.len() == count && r2.len() == count, "one normal and one radius per point are required");
        assert!(out_m.len() == count, "one output slot per point is required");
        let Some(domain) = self.prepare(centres, r2, photons) else {
            out_m.fill(0);
            return;
        };
        out_m.par_chunks_mut(POINT_CHUNK).enumerate().for_each(|(chunk, m)| {
            let first = chunk * POINT_CHUNK;
            count_chunk(self, &domain, first, centres, normals, &r2[first..first + m.len()], m);
        });
    }

    /// [`Gatherer::gather`], and also `out_moment[i]`, an estimate of `factors[i]` * (sum over the accepted photons
    /// of flux times |p_j - c_i|^2): over each sorted run (the photons of one grid cell) the run's flux times the mean
    /// squared distance of its accepted photons, which is exact when the photons near the point carry equal flux.
    /// The error estimate takes the Laplacian of the radiance from it (`docs/photon-mapping.md`, "Error
    /// estimates"). M and Phi are exactly those of [`Gatherer::gather`].
    #[allow(clippy::too_many_arguments)]
    pub fn gather_moments<P: AsRef<[Photon]> + Sync>(
        &mut self,
        centres: &[Vec3],
        normals: &[Vec3],
        r2: &[f64],
        factors: &[Rgb],
        photons: &[P],
        out_m: &mut [u32],
        out_phi: &mut [[f64; 3]],
        out_moment: &mut [[f64; 3]],
    ) {
        assert!(out_moment.len() == centres.len(), "one moment slot per point is required");
        self.gather_with::<true, P>(centres, normals, r2, factors, photons, out_m, out_phi, out_moment);
    }

    /// [`Gatherer::gather`], with moments when `MOMENT` ([`Gatherer::gather_moments`]).
    #[allow(clippy::too_many_arguments)]
    fn gather_with<const MOMENT: bool, P: AsRef<[Photon]> + Sync>(
        &mut self,
        centres: &[Vec3],
        normals: &[Vec3],
        r2: &[f64],
        factors: &[Rgb],
        photons: &[P],
        out_m: &mut [u32],
        out_phi: &mut [[f64; 3]],
        out_moment: &mut [[f64; 3]],
    ) {
        let count = centres.len();
        assert!(normals.len() == count && r2.len() == count, "one normal and one radius per point are required");
        assert!(factors.len() == count, "one factor per point is required");
        assert!(out_m.len() == count && out_phi.len() == count, "one output slot per point is required");
        let Some(domain) = self.prepare(centres, r2, photons) else {
            out_m.fill(0);
            out_phi.fill([0.0; 3]);
            out_moment.fill([0.0; 3]);
            return;
        };
        self.gather_points::<MOMENT>(&domain, centres, normals, r2, factors, out_m, out_phi, out_moment);
    }

    /// Runs one full progressive pass: gathers `photons` at the current radii and applies
    /// N' = N + alpha M, R'^2 = R^2 (N + alpha M) / (N + M), tau' = (tau + Phi) R'^2 / R^2 to every point.
    ///
    /// Each point is updated as soon as it is gathered, so no per-point counts and sums of the pass are held
    /// (28 bytes a point); [`Gatherer::accumulate_pass_moments`] keeps its sums, for [`Gatherer::last_pass`].
    pub fn accumulate_pass<P: AsRef<[Photon]> + Sync>(
        &mut self,
        centres: &[Vec3],
        normals: &[Vec3],
        factors: &[Rgb],
        stats: &mut ProgressiveStats,
        photons: &[P],
        alpha: f64,
    ) {
        let count = centres.len();
        assert!(normals.len() == count && stats.len() == count, "one normal and one radius per point are required");
        assert!(factors.len() == count, "one factor per point is required");
        // The pass's counts and sums are applied as they are found; the buffers of `last_pass` are not kept.
        (self.pass_r2, self.pass_phi, self.pass_moment) = (Vec::new(), Vec::new(), Vec::new());
        let Some(domain) = self.prepare(centres, &stats.r2, photons) else {
            return;
        };
        self.gather_and_update(&domain, centres, normals, factors, stats, alpha);
    }

    /// [`Gatherer::accumulate_pass`] that also keeps, per point, the squared radius it gathered with, its flux sum Phi
    /// and its moment sum of [`Gatherer::gather_moments`], returned by [`Gatherer::last_pass`]. Each point is
    /// still updated as soon as it is gathered, with the same arithmetic, so the statistics are bit-identical to
    /// [`Gatherer::accumulate_pass`]'s.
    pub fn accumulate_pass_moments<P: AsRef<[Photon]> + Sync>(
        &mut self,
        centres: &[Vec3],
        normals: &[Vec3],
        factors: &[Rgb],
        stats: &mut ProgressiveStats,
        photons: &[P],
        alpha: f64,
    ) {
        let count = centres.len();
        assert!(normals.len() == count && stats.len() == count, "one normal and one radius per point are required");
        assert!(factors.len() == count, "one factor per point is required");
        let mut r2_before = std::mem::take(&mut self.pass_r2);
        let mut phi = std::mem::take(&mut self.pass_phi);
        let mut moment = std::mem::take(&mut self.pass_moment);
        r2_before.clone_from(&stats.r2);
        phi.resize(count, [0.0; 3]);
        moment.resize(count, [0.0; 3]);
        match self.prepare(centres, &stats.r2, photons) {
            None => {
                phi.fill([0.0; 3]);
                moment.fill([0.0; 3]);
            }
            Some(domain) => {
                let ProgressiveStats { n, r2, tau } = stats;
                n.par_chunks_mut(POINT_CHUNK)
                    .zip(r2.par_chunks_mut(POINT_CHUNK))
                    .zip(tau.par_chunks_mut(POINT_CHUNK))
                    .zip(phi.par_chunks_mut(POINT_CHUNK).zip(moment.par_chunks_mut(POINT_CHUNK)))
                    .enumerate()
                    .for_each(|(chunk, (((n, r2), tau), (phi, moment)))| {
                        let first = chunk * POINT_CHUNK;
                        let input = ChunkInput { gatherer: self, domain: &domain, first, centres, normals, factors };
                        update_chunk_moments(&input, UpdateChunk { n, r2, tau }, alpha, phi, moment);
                    });
            }
        }
        self.pass_r2 = r2_before;
        self.pass_phi = phi;
        self.pass_moment = moment;
    }

    /// The pass of the last [`Gatherer::accumulate_pass_moments`], per point: the squared radius it gathered with,
    /// its flux sum Phi and its moment sum (all empty after [`Gatherer::accumulate_pass`]).
    pub fn last_pass(&self) -> (&[f64], &[[f64; 3]], &[[f64; 3]]) {
        (&self.pass_r2, &self.pass_phi, &self.pass_moment)
    }

    /// The domain of the points, with keys short enough to share a u64 with the index of a photon, and the photons
    /// sorted in it; `None`, with the sorted copy cleared, when no point can gather.
    ///
    /// # Panics
    ///
    /// Panics when there are more than `u32::MAX` photons.
    fn prepare<P: AsRef<[Photon]> + Sync>(&mut self, centres: &[Vec3], r2: &[f64], photons: &[P]) -> Option<Domain> {
        let total: usize = photons.iter().map(|p| p.as_ref().len()).sum();
        assert!(total <= u32::MAX as usize, "at most u32::MAX photons fit in one pass");
        let Some(mut domain) = Domain::of_points(centres, r2) else {
            self.clear_sorted();
            return None;
        };
        self.index_bits = (usize::BITS - total.saturating_sub(1).leading_zeros()).max(1);
        domain.limit_key_bits(64 - self.index_bits);
        self.sort_photons(&domain, photons);
        Some(domain)
    }

    /// Frees every buffer; the next gather allocates them again.
    pub fn release(&mut self) {
        *self = Self::default();
    }

    fn clear_sorted(&mut self) {
        self.order.clear();
        for v in self.sorted.arrays_mut() {
            v.clear();
        }
        self.sorted.normal_group.clear();
    }

    /// Sorts the photons inside the domain by (Morton key of their base cell, index) and copies them in that order.
    ///
    /// The pairs are distinct, so the sorted order is unique and the parallel unstable sort gives it whatever the
    /// number of threads; photons outside the domain lie outside every point's box and are left out.
    fn sort_photons<P: AsRef<[Photon]> + Sync>(&mut self, domain: &Domain, photons: &[P]) {
        // The packed arrays are only resized below: every slot is then written by the copy, so clearing them first
        // would write them twice.
        self.order.clear();
        let mut start = 0u32;
        let slices: Vec<(u32, &[Photon])> = photons
            .iter()
            .map(|p| {
                let s = p.as_ref();
                let first = start;
                start += s.len() as u32;
                (first, s)
            })
            .collect();
        let index_bits = self.index_bits;
        let bits = domain.key_bits() + index_bits;
        let radix = radix_bits(domain.key_bits());
        let shift = bits.saturating_sub(radix);
        let total = start as usize;
        // Every photon's first radix digit, in photon order; [`distribute`] computes the keys of the photons again
        // as it writes them, so that the pass's keys are not held twice (8 bytes a photon).
        let mut digits = std::mem::take(&mut self.digits);
        digits.clear();
        digits.resize(total, OUTSIDE);
        let mut rest = &mut digits[..];
        let mut pieces = Vec::new();
        for &(first, s) in &slices {
            for (c, chunk) in s.chunks(SORT_CHUNK).enumerate() {
                let (d, tail) = std::mem::take(&mut rest).split_at_mut(chunk.len());
                rest = tail;
                pieces.push((first + (c * SORT_CHUNK) as u32, chunk, d));
            }
        }
        let key = |p: Vec3, j: u32| domain.key(p) << index_bits | u64::from(j);
        pieces.into_par_iter().for_each(|(first, chunk, d)| {
            for (k, (ph, d)) in chunk.iter().zip(d).enumerate() {
                if domain.contains(ph.p) {
                    *d = (key(ph.p, first + k as u32) >> shift) as u16;
                }
            }
        });
        let mut order = std::mem::take(&mut self.order);
        distribute(
            &digits,
            bits,
            radix,
            index_bits,
            &slices,
            &key,
            &mut self.bucket_starts,
            &mut order,
            &mut self.sorted,
        );
        self.digits = digits;
        self.order = order;
        let n = self.order.len();
        self.sorted.number_normal_groups(n);
        let bits = domain.key_bits();
        let shift = bits.saturating_sub(TOP_BITS);
        let tops = 1usize << (bits - shift);
        self.top.clear();
        self.top.resize(tops + 1, n as u32);
        let mut t = 0usize;
        for (at, &packed) in self.order.iter().enumerate() {
            let bucket = (packed >> index_bits >> shift) as usize;
            while t <= bucket {
                self.top[t] = at as u32;
                t += 1;
            }
        }
    }

    /// The first sorted position whose key is at least `key`.
    #[inline]
    fn lower_bound(&self, domain: &Domain, key: u64) -> usize {
        let bits = domain.key_bits();
        if key >= 1 << bits {
            return self.order.len();
        }
        let shift = bits.saturating_sub(TOP_BITS);
        let t = (key >> shift) as usize;
        let (lo, hi) = (self.top[t] as usize, self.top[t + 1] as usize);
        if key & ((1 << shift) - 1) == 0 {
            return lo;
        }
        let first = key << self.index_bits;
        lo + self.order[lo..hi].partition_point(|&packed| packed < first)
    }

    /// Computes, in parallel over points, M_i and Phi_i over the photons of the cells of point i's level that its
    /// box overlaps.
    ///
    /// A photon that point i accepts lies in its box, so in one of those cells; the cells are distinct and their runs
    /// disjoint, so no photon counts twice.
    #[allow(clippy::too_many_arguments)]
    fn gather_points<const MOMENT: bool>(
        &self,
        domain: &Domain,
        centres: &[Vec3],
        normals: &[Vec3],
        r2: &[f64],
        factors: &[Rgb],
        out_m: &mut [u32],
        out_phi: &mut [[f64; 3]],
        out_moment: &mut [[f64; 3]],
    ) {
        // Without moments there is no moment slot per point, and every chunk gets `None`.
        let chunks = out_m.len().div_ceil(POINT_CHUNK);
        let mut moment_chunks: Vec<Option<&mut [[f64; 3]]>> = if MOMENT {
            out_moment.chunks_mut(POINT_CHUNK).map(Some).collect()
        } else {
            (0..chunks).map(|_| None).collect()
        };
        out_m
            .par_chunks_mut(POINT_CHUNK)
            .zip(out_phi.par_chunks_mut(POINT_CHUNK))
            .zip(moment_chunks.par_iter_mut())
            .enumerate()
            .for_each(|(chunk, ((m, phi), mom))| {
                let first = chunk * POINT_CHUNK;
                let input = ChunkInput { gatherer: self, domain, first, centres, normals, factors };
                gather_chunk::<MOMENT>(&input, &r2[first..first + m.len()], m, phi, mom.as_deref_mut());
            });
    }

    /// Point (c, n, r2)'s photon count M, and its flux sum Phi and moment sum (when `MOMENT`) times `factor`.
    // Always inlined, so that the AVX2 clones of the per-point loops compile it with AVX2 (see `gather_chunk`).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn point_sums<const MOMENT: bool>(
        &self,
        domain: &Domain,
        c: Vec3,
        n: Vec3,
        r2: f64,
        factor: Rgb,
        cache: &mut RunCache,
    ) -> (u32, [f64; 3], [f64; 3]) {
        let (mut count, mut sum, mut moment) = (0u32, [0.0f64; 3], [0.0f64; 3]);
        if let Some(radius) = padded_radius(c, r2) {
            let test = PointTest::new(c, n, r2);
            let (level, lo, hi) = domain.cell_box(c, radius, domain.coarse);
            // Consecutive points are neighbours and often scan the same cells: their runs are found once, those of
            // the box's own level first, since their photon count decides whether the finer level pays.
            let key = (level, lo.map(|v| v >> level), hi.map(|v| v >> level));
            if cache.key != Some(key) {
                cache.len = self.runs_at_level(domain, level, lo, hi, &mut cache.runs);
                cache.photons = cache.runs[..cache.len].iter().map(|&(s, e)| e - s).sum();
                cache.key = Some(key);
            }
            let runs = if level > domain.coarse && finer_pays(level, lo, hi, cache.photons) {
                let at = level - 1;
                let key = (at, lo.map(|v| v >> at), hi.map(|v| v >> at));
                if cache.fine_key != Some(key) {
                    cache.fine_len = self.runs_at_level(domain, at, lo, hi, &mut cache.fine_runs);
                    cache.fine_key = Some(key);
                }
                &cache.fine_runs[..cache.fine_len]
            } else {
                &cache.runs[..cache.len]
            };
            for &(start, end) in runs {
                let (k, s, q) = test.sum_run::<MOMENT>(self.sorted.run(start, end));
                count += k;
                for a in 0..3 {
                    sum[a] += s[a];
                    moment[a] += q[a];
                }
            }
        }
        let f = [f64::from(factor.r), f64::from(factor.g), f64::from(factor.b)];
        (count, [sum[0] * f[0], sum[1] * f[1], sum[2] * f[2]], [moment[0] * f[0], moment[1] * f[1], moment[2] * f[2]])
    }

    /// Gathers every point at its current radius and applies the progressive update to it at once, in parallel over
    /// chunks of points, so that no per-point counts and sums of the pass are kept.
    fn gather_and_update(
        &self,
        domain: &Domain,
        centres: &[Vec3],
        normals: &[Vec3],
        factors: &[Rgb],
        stats: &mut ProgressiveStats,
        alpha: f64,
    ) {
        let ProgressiveStats { n, r2, tau } = stats;
        n.par_chunks_mut(POINT_CHUNK)
            .zip(r2.par_chunks_mut(POINT_CHUNK))
            .zip(tau.par_chunks_mut(POINT_CHUNK))
            .enumerate()
            .for_each(|(chunk, ((n, r2), tau))| {
                let first = chunk * POINT_CHUNK;
                let input = ChunkInput { gatherer: self, domain, first, centres, normals, factors };
                update_chunk(&input, n, r2, tau, alpha);
            });
    }

    /// The sorted runs of the cells of `level` that the box with base cells `lo` to `hi` per axis overlaps (at most
    /// four per axis: the box's own level, with at most two, or the next finer one), in ascending key order, with
    /// runs that touch merged; returns how many it wrote to `runs`.
    #[inline]
    fn runs_at_level(
        &self,
        domain: &Domain,
        level: u32,
        lo: [u64; 3],
        hi: [u64; 3],
        runs: &mut [(usize, usize); 64],
    ) -> usize {
        let (lo, hi) = (lo.map(|v| v >> level), hi.map(|v| v >> level));
        let shift = 3 * (level - domain.coarse);
        // The box overlaps at most two cells of its own level per axis, so at most four of the next finer one; the
        // bounds below only keep the array's size evident.
        let mut bases = [u64::MAX; 64];
        let mut n = 0;
        for z in lo[2]..=hi[2].min(lo[2] + 3) {
            for y in lo[1]..=hi[1].min(lo[1] + 3) {
                for x in lo[0]..=hi[0].min(lo[0] + 3) {
                    bases[n] = morton(x, y, z) << shift;
                    n += 1;
                }
            }
        }
        bases[..n].sort_unstable();
        let width = 1u64 << shift;
        let mut r = 0;
        let mut b = 0;
        while b < n {
            let start = bases[b];
            let mut end = start + width;
            b += 1;
            while b < n && bases[b] == end {
                end += width;
                b += 1;
            }
            let (s, e) = (self.lower_bound(domain, start), self.lower_bound(domain, end));
            if s < e {
                runs[r] = (s, e);
                r += 1;
            }
        }
        r
    }
}

/// The runs of the last cell boxes found in a chunk of points ([`Gatherer::point_sums`]): for the last box at its own
/// level and for the last at the next finer level, the level and the cells' range per axis at it, and the runs of
/// sorted photons they hold.
struct RunCache {
    key: Option<(u32, [u64; 3], [u64; 3])>,
    runs: [(usize, usize); 64],
    len: usize,
    /// The photons of `runs`.
    photons: usize,
    fine_key: Option<(u32, [u64; 3], [u64; 3])>,
    fine_runs: [(usize, usize); 64],
    fine_len: usize,
}

impl Default for RunCache {
    fn default() -> Self {
        let runs = [(0, 0); 64];
        Self { key: None, runs, len: 0, photons: 0, fine_key: None, fine_runs: runs, fine_len: 0 }
    }
}

/// The cost of finding one more run of sorted photons (two loads from the table of first positions, at scattered
/// places, and a partly empty last block of [`LANES`] photons), in photons scanned.
///
/// Measured on `scenes/cornell-point` at 512 x 512, the per-point phase timed on the same photons in one process
/// with the finer cells taken whenever they cover less (the rule before this cost), and with this cost at 8 to 96:
/// the ramp's small passes of a time budget took 0.11-0.13 s instead of 0.17-0.19 s at 32, and full passes about the
/// same or up to 10% less at 24 to 48.
const RUN_COST: f64 = 32.0;

/// Whether the cells of `level - 1` that a box with base cells `lo` to `hi` per axis overlaps are worth scanning
/// instead of its cells of `level`, which hold `photons`: they cover less, so hold fewer photons to test (about in
/// proportion to their volume), but each may be a run to find.
#[inline]
fn finer_pays(level: u32, lo: [u64; 3], hi: [u64; 3], photons: usize) -> bool {
    let cells = |a: usize, l: u32| (hi[a] >> l) - (lo[a] >> l) + 1;
    let fine: u64 = (0..3).map(|a| cells(a, level - 1)).product();
    let coarse: u64 = (0..3).map(|a| cells(a, level)).product();
    let saved = photons as f64 * (1.0 - fine as f64 / (8 * coarse) as f64);
    saved > RUN_COST * (fine - coarse) as f64
}

/// What the per-point loops of a chunk read besides their outputs: point `first + k` is the chunk's k-th.
struct ChunkInput<'a> {
    gatherer: &'a Gatherer,
    domain: &'a Domain,
    first: usize,
    centres: &'a [Vec3],
    normals: &'a [Vec3],
    factors: &'a [Rgb],
}

// The per-point loops of the gathers below are each compiled twice, for the baseline x86-64 and for AVX2, and
// dispatched at run time by the CPU's features (`multiversion`), so that the scan of a run of photons
// ([`PointTest::sum_run`], always inlined into them with the functions it calls) takes eight photons per
// instruction where the CPU can. The arithmetic is the same in both (no fused multiply-add), so the results are
// bit-identical. Measured on `caustic render scenes/cornell-point/scene.toml --passes 3`: a build of the whole
// program for x86-64-v3 estimated in 0.78 times the baseline's time, with tracing unchanged (docs/performance.md).

/// M, Phi and, with `MOMENT`, the moment of every point of a chunk, at the radii `r2`.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn gather_chunk<'a, const MOMENT: bool>(
    input: &ChunkInput<'a>,
    r2: &[f64],
    m: &mut [u32],
    phi: &mut [[f64; 3]],
    mut moment: Option<&mut [[f64; 3]]>,
) {
    let ChunkInput { gatherer, domain, first, centres, normals, factors } = *input;
    let mut cache = RunCache::default();
    for k in 0..m.len() {
        let i = first + k;
        let (count, p, q) =
            gatherer.point_sums::<MOMENT>(domain, centres[i], normals[i], r2[k], factors[i], &mut cache);
        m[k] = count;
        phi[k] = p;
        if let Some(moment) = moment.as_mut() {
            moment[k] = q;
        }
    }
}

/// Gathers every point of a chunk at its radius and applies its progressive update.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn update_chunk<'a>(input: &ChunkInput<'a>, n: &mut [f64], r2: &mut [f64], tau: &mut [[f64; 3]], alpha: f64) {
    let ChunkInput { gatherer, domain, first, centres, normals, factors } = *input;
    let mut cache = RunCache::default();
    for k in 0..n.len() {
        let i = first + k;
        let (m, phi, _) = gatherer.point_sums::<false>(domain, centres[i], normals[i], r2[k], factors[i], &mut cache);
        update_point(&mut n[k], &mut r2[k], &mut tau[k], f64::from(m), phi, alpha);
    }
}

/// A chunk's progressive statistics, for [`update_chunk_moments`].
struct UpdateChunk<'a> {
    n: &'a mut [f64],
    r2: &'a mut [f64],
    tau: &'a mut [[f64; 3]],
}

/// [`update_chunk`] that also writes each point's flux sum and moment sum.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn update_chunk_moments<'a, 'b>(
    input: &ChunkInput<'a>,
    stats: UpdateChunk<'b>,
    alpha: f64,
    phi: &mut [[f64; 3]],
    moment: &mut [[f64; 3]],
) {
    let ChunkInput { gatherer, domain, first, centres, normals, factors } = *input;
    let UpdateChunk { n, r2, tau } = stats;
    let mut cache = RunCache::default();
    for k in 0..n.len() {
        let i = first + k;
        let (m, p, q) = gatherer.point_sums::<true>(domain, centres[i], normals[i], r2[k], factors[i], &mut cache);
        update_point(&mut n[k], &mut r2[k], &mut tau[k], f64::from(m), p, alpha);
        phi[k] = p;
        moment[k] = q;
    }
}

/// The photon count M of every point of a chunk, at the radii `r2`.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn count_chunk(
    gatherer: &Gatherer,
    domain: &Domain,
    first: usize,
    centres: &[Vec3],
    normals: &[Vec3],
    r2: &[f64],
    m: &mut [u32],
) {
    let mut cache = RunCache::default();
    for k in 0..m.len() {
        let i = first + k;
        m[k] = gatherer.point_sums::<false>(domain, centres[i], normals[i], r2[k], Rgb::WHITE, &mut cache).0;
    }
}

/// The slices of `order` and of the sorted photon arrays over one range of positions.
struct SortedSlices<'a> {
    order: &'a mut [u64],
    /// x, y, z, nx, ny, nz, fr, fg, fb, as [`SortedPhotons::arrays_mut`] lists them.
    arrays: [&'a mut [f32]; 9],
}

impl<'a> SortedSlices<'a> {
    fn split_at(self, at: usize) -> (Self, Self) {
        let (o, rest) = self.order.split_at_mut(at);
        let mut left: [&'a mut [f32]; 9] = Default::default();
        let mut right: [&'a mut [f32]; 9] = Default::default();
        for (k, a) in self.arrays.into_iter().enumerate() {
            (left[k], right[k]) = a.split_at_mut(at);
        }
        (Self { order: o, arrays: left }, Self { order: rest, arrays: right })
    }

    /// Splits into consecutive pieces of the given lengths.
    fn split_lengths(self, lengths: impl Iterator<Item = usize>) -> Vec<Self> {
        let mut parts = Vec::new();
        let mut rest = self;
        for l in lengths {
            let (part, tail) = rest.split_at(l);
            parts.push(part);
            rest = tail;
        }
        parts
    }

    #[inline]
    fn write(&mut self, i: usize, packed: u64, ph: &Photon) {
        self.order[i] = packed;
        let v = [ph.p.x, ph.p.y, ph.p.z, ph.n.x, ph.n.y, ph.n.z, ph.flux[0], ph.flux[1], ph.flux[2]];
        for (a, v) in self.arrays.iter_mut().zip(v) {
            a[i] = v;
        }
    }
}

/// Sorts the photons of `slices` (photon j of their concatenation, each slice with the index of its first photon)
/// whose first radix digit `digits[j]` is not [`OUTSIDE`] by their distinct packed keys `key(p, j)` (below
/// 2^`bits`, whose top `radix` bits are the digit, and whose `index_bits` low bits are the photon's index): the keys
/// into `order`, resized to their number, and each photon into the same slot of `sorted`'s arrays, resized to it and
/// [`LANES`] slots more: a distribution by the digit, then each bucket sorted on its own, in parallel
/// ([`BucketScratch::sort`]).
///
/// The distribution reads the digits and their photons in photon order and writes each photon, with its key
/// computed again, into the next slot of its bucket, so that the photons, which a random read by sorted position
/// took 10% of a torus-glass-cube render's CPU time to copy, are read in order and only the writes are spread,
/// over the buckets of one thread's range. The keys are distinct, so the sorted order is unique and independent of
/// the number of threads; `starts` is scratch.
#[allow(clippy::too_many_arguments)]
fn distribute(
    digits: &[u16],
    bits: u32,
    radix: u32,
    index_bits: u32,
    slices: &[(u32, &[Photon])],
    key: &(impl Fn(Vec3, u32) -> u64 + Sync),
    starts: &mut Vec<usize>,
    order: &mut Vec<u64>,
    sorted: &mut SortedPhotons,
) {
    let buckets = 1usize << (bits - bits.saturating_sub(radix));
    let counts = digits
        .par_chunks(SORT_CHUNK)
        .map(|c| {
            let mut h = vec![0usize; buckets];
            for &d in c {
                if d != OUTSIDE {
                    h[usize::from(d)] += 1;
                }
            }
            h
        })
        .reduce(
            || vec![0usize; buckets],
            |mut a, b| {
                a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
                a
            },
        );
    starts.clear();
    starts.push(0);
    for b in 0..buckets {
        starts.push(starts[b] + counts[b]);
    }
    let n = starts[buckets];
    // Every slot is written below.
    order.resize(n, 0);
    // LANES slots past the last photon, so that every run's last block of LANES photons can be read whole
    // ([`SortedPhotons::run`]); what they hold is never counted.
    for v in sorted.arrays_mut() {
        v.resize(n + LANES, 0.0);
    }
    let whole = {
        let [x, y, z, nx, ny, nz, fr, fg, fb] = sorted.arrays_mut();
        SortedSlices { order: &mut order[..], arrays: [x, y, z, nx, ny, nz, fr, fg, fb].map(|v| &mut v[..n]) }
    };
    // One range of buckets per thread, of about equal photons; each thread reads every digit and writes the
    // photons of its buckets, each at its bucket's next slot, so that every bucket holds its photons in photon
    // order.
    let groups = rayon::current_num_threads().clamp(1, buckets);
    let mut bounds = vec![0usize];
    for g in 1..groups {
        let target = n * g / groups;
        let b = starts.partition_point(|&s| s < target).min(buckets);
        bounds.push(b.max(*bounds.last().unwrap_or(&0)));
    }
    bounds.push(buckets);
    let lengths = bounds.windows(2).map(|w| starts[w[1]] - starts[w[0]]);
    let parts = whole.split_lengths(lengths);
    let starts = &starts[..];
    parts.into_par_iter().zip(bounds.par_windows(2)).for_each(|(mut part, w)| {
        let (b0, b1) = (w[0], w[1]);
        let mut next: Vec<usize> = (b0..b1).map(|b| starts[b] - starts[b0]).collect();
        for &(first, slice) in slices {
            let d = &digits[first as usize..first as usize + slice.len()];
            for (k, (&d, ph)) in d.iter().zip(slice).enumerate() {
                let d = usize::from(d);
                if (b0..b1).contains(&d) {
                    let slot = &mut next[d - b0];
                    part.write(*slot, key(ph.p, first + k as u32), ph);
                    *slot += 1;
                }
            }
        }
        // Each bucket of the range sorted on its own, with its photons. Its photons are in photon order, so by the
        // index part of their keys, and they share the first digit: only the key's bits below the digit remain
        // to order them by, stably.
        let rest = (bits - radix.min(bits)).saturating_sub(index_bits);
        let lengths = (b0..b1).map(|b| starts[b + 1] - starts[b]);
        part.split_lengths(lengths)
            .into_par_iter()
            .filter(|b| b.order.len() > 1)
            .for_each_init(BucketScratch::default, |scratch, bucket| scratch.sort(bucket, rest, index_bits));
    });
}

/// Scratch of the sort of one bucket ([`distribute`]), reused across the buckets of a thread.
#[derive(Default)]
struct BucketScratch {
    /// Each photon's slot in the sorted bucket.
    dest: Vec<u32>,
    /// Counts, then first slots, of the values of the key bits being sorted by.
    counts: Vec<u32>,
    /// (packed key, slot in the bucket) pairs of the comparison sort.
    perm: Vec<(u64, u32)>,
    keys: Vec<u64>,
    values: Vec<f32>,
}

impl BucketScratch {
    /// Sorts `bucket`, whose packed keys are in ascending order of their `index_bits` low bits and share every bit
    /// above the `rest` key bits just above those, by its packed keys, with its photons.
    ///
    /// The keys are distinct, so the order is unique: a stable counting sort by the `rest` bits where they are few,
    /// a comparison sort of the whole keys otherwise, give the same.
    fn sort(&mut self, bucket: SortedSlices<'_>, rest: u32, index_bits: u32) {
        if rest == 0 {
            return;
        }
        let len = bucket.order.len();
        self.dest.clear();
        if rest <= COUNTING_BITS && (1usize << rest) <= 4 * len {
            let mask = (1u64 << rest) - 1;
            let sub = |p: u64| ((p >> index_bits) & mask) as usize;
            self.counts.clear();
            self.counts.resize(1 << rest, 0);
            for &p in bucket.order.iter() {
                self.counts[sub(p)] += 1;
            }
            let mut next = 0u32;
            for c in &mut self.counts {
                next += std::mem::replace(c, next);
            }
            for &p in bucket.order.iter() {
                let slot = &mut self.counts[sub(p)];
                self.dest.push(*slot);
                *slot += 1;
            }
        } else {
            self.perm.clear();
            self.perm.extend(bucket.order.iter().enumerate().map(|(i, &p)| (p, i as u32)));
            self.perm.sort_unstable_by_key(|e| e.0);
            self.dest.resize(len, 0);
            for (slot, &(_, from)) in self.perm.iter().enumerate() {
                self.dest[from as usize] = slot as u32;
            }
        }
        // `dest` is a permutation of the bucket's slots, so the scatters below write every slot: the scratch only
        // needs the bucket's length, not zeroing.
        self.keys.resize(len, 0);
        for (&p, &d) in bucket.order.iter().zip(&self.dest) {
            self.keys[d as usize] = p;
        }
        bucket.order.copy_from_slice(&self.keys);
        for a in bucket.arrays {
            self.values.resize(len, 0.0);
            for (&v, &d) in a.iter().zip(&self.dest) {
                self.values[d as usize] = v;
            }
            a.copy_from_slice(&self.values);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sorts `keys` (packed keys with `index_bits` low bits of index, in index order) with their photons by
    /// [`BucketScratch::sort`] and checks them against a plain sort of the keys, each photon still beside its key.
    fn check_bucket_sort(keys: Vec<u64>, rest: u32, index_bits: u32) {
        let len = keys.len();
        let mut order = keys.clone();
        // Every array holds a function of the photon's index, so that a photon parted from its key shows.
        let mut arrays: Vec<Vec<f32>> = (0..9)
            .map(|a| keys.iter().map(|&p| (p & ((1 << index_bits) - 1)) as f32 + a as f32 * 0.25).collect())
            .collect();
        {
            let [x, y, z, nx, ny, nz, fr, fg, fb] = &mut arrays[..] else { unreachable!() };
            let bucket =
                SortedSlices { order: &mut order, arrays: [x, y, z, nx, ny, nz, fr, fg, fb].map(|v| &mut v[..]) };
            BucketScratch::default().sort(bucket, rest, index_bits);
        }
        let mut expected = keys;
        expected.sort_unstable();
        assert_eq!(order, expected);
        for (a, values) in arrays.iter().enumerate() {
            for k in 0..len {
                let index = (order[k] & ((1 << index_bits) - 1)) as f32;
                assert_eq!(values[k], index + a as f32 * 0.25, "array {a}, slot {k}");
            }
        }
    }

    /// Keys of one bucket: a shared digit above `rest` random key bits, above the photon's index.
    fn bucket_keys(len: usize, rest: u32, index_bits: u32, seed: u64) -> Vec<u64> {
        let mut state = seed;
        (0..len as u64)
            .map(|j| {
                state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
                let sub = (state >> 33) & ((1 << rest) - 1);
                (5 << (rest + index_bits)) | sub << index_bits | (j * 3)
            })
            .collect()
    }

    #[test]
    fn buckets_sort_alike_by_counting_and_by_comparison() {
        // Counting sort: few key bits below the digit against many photons.
        check_bucket_sort(bucket_keys(5000, 9, 16, 1), 9, 16);
        check_bucket_sort(bucket_keys(9000, COUNTING_BITS, 15, 2), COUNTING_BITS, 15);
        // Comparison sort: too many key bits for the bucket's size, or for the counters.
        check_bucket_sort(bucket_keys(40, 12, 8, 3), 12, 8);
        check_bucket_sort(bucket_keys(3000, COUNTING_BITS + 5, 12, 4), COUNTING_BITS + 5, 12);
        // No key bits below the digit: already in order.
        check_bucket_sort((0..100).map(|j| 7 << 20 | j).collect(), 0, 20);
    }

    #[test]
    fn the_level_sample_is_a_power_of_two_stride_over_at_least_65536_points() {
        for n in [0, 1, 65_535, 65_536, 131_071, 131_072, 196_608, 588_709, 1_100_000, 1 << 30] {
            let s = level_stride(n);
            assert!(s.is_power_of_two() && POINT_CHUNK % s == 0, "n = {n}: stride {s}");
            assert!(n / s >= n.min(65_536) || s == POINT_CHUNK, "n = {n}: stride {s} counts too few");
        }
        assert_eq!((level_stride(65_535), level_stride(196_608), level_stride(588_709)), (1, 2, 8));
        assert_eq!(level_stride(1 << 30), POINT_CHUNK);
    }

    #[test]
    fn the_radix_digit_leaves_the_counting_sort_its_bits() {
        assert_eq!(radix_bits(21), 8);
        assert_eq!(radix_bits(24), 11);
        assert_eq!(radix_bits(63), RADIX_BITS);
        assert_eq!(radix_bits(3), RADIX_MIN_BITS);
    }
}
