//! A multi-level spatial hash grid over the gather spheres of the measurement points.
//!
//! The grid is rebuilt every pass from the current radii with a counting sort into flat arrays, in the style of the
//! SmallVCM hash grid: no atomics, no per-cell vectors, and a layout that depends only on the input.
//! Because radii may differ by many orders of magnitude, level k has cells of size `base * 2^k` and every point lives
//! in the single level whose cells are just large enough for its bounding box to overlap at most two cells per axis.

use caustic_math::{is_finite3, Vec3};
use rayon::prelude::*;
use std::sync::OnceLock;

/// Points per parallel work item of a build; the result does not depend on it.
const BUILD_CHUNK: usize = 4096;

/// Hard bound on the number of levels, so that query cost stays bounded whatever the spread of the radii.
pub const MAX_LEVELS: usize = 64;

/// Largest number of points a grid accepts, so that the at most eight entries per point fit in u32 offsets.
pub const MAX_POINTS: usize = (u32::MAX / 8) as usize;

/// Relative enlargement of every radius, which absorbs the rounding of the distance test done by the caller.
const RELATIVE_PAD: f64 = 1e-9;

/// Enlargement of every radius relative to the centre's magnitude, which absorbs the rounding of `c +- R`.
///
/// It also bounds `|c| / R` by about 2^49, so cell coordinates of inserted points never come near the i64 range.
const ABSOLUTE_PAD: f64 = 8.0 * f64::EPSILON;

/// Marks "no bucket" in [`PointGrid::occupied_buckets`]; bucket indices are below `u32::MAX`, since the offsets are
/// u32 and the table holds about two slots per point, at most [`MAX_POINTS`].
pub(crate) const NO_BUCKET: u32 = u32::MAX;

/// Level marker of a point that is not in the grid (zero, negative or non-finite radius, or non-finite centre).
const NOT_INSERTED: u8 = u8::MAX;

/// Primes of the classic spatial hash of Teschner et al. 2003.
const HASH_PRIMES: [i64; 3] = [73_856_093, 19_349_663, 83_492_791];

/// Odd constant of Fibonacci hashing, which spreads the XOR of the primes over the high bits before masking.
const HASH_MIX: u64 = 0x9E37_79B9_7F4A_7C15;

/// One level of the grid: its cell size, and where its bucket table starts in the shared offset array.
#[derive(Clone, Copy, Debug)]
struct Level {
    /// Reciprocal of the cell size, used identically by the build and by queries so both round the same way.
    inv_cell: f64,
    /// Index of the level's first bucket in [`PointGrid::offsets`].
    table_start: usize,
    /// Table size minus one; the table size is a power of two.
    mask: u64,
    /// Number of points stored in this level.
    points: u32,
}

/// Multi-level hash grid over spheres with centres `c_i` and radii `R_i`, answering "which spheres may contain p".
///
/// All levels share one bucket-offset array and one entry array, so a build touches a few flat buffers that are reused
/// from pass to pass and never grow when the number of points stays the same.
/// The grid holds at most eight entries per point, the list of those at most eight buckets per point, and about two
/// table slots per point.
#[derive(Clone, Debug, Default)]
pub struct PointGrid {
    /// Number of points passed to the last build, inserted or not.
    point_count: usize,
    /// Number of points actually stored.
    inserted: usize,
    /// Cell size of level 0.
    base: f64,
    /// The non-empty prefix of levels; empty levels inside it have `points == 0`.
    levels: Vec<Level>,
    /// Bucket `b` of any level holds `entries[offsets[b]..offsets[b + 1]]`.
    offsets: Vec<u32>,
    /// Point indices, grouped by bucket, ascending within a bucket.
    ///
    /// [`PointGrid::build`] fills them; the gather's own build leaves them to the first query, if any, because the
    /// gather reads only the per-point buckets.
    /// Skipping that scatter cut the build of the synthetic gather benchmark by about a quarter (from 720 to 540 ns
    /// per photon on one thread).
    entries: OnceLock<Vec<u32>>,
    /// The allocation of earlier entries, reused by the next build that fills them.
    spare_entries: Vec<u32>,
    /// Scatter position of every bucket during a build.
    cursor: Vec<u32>,
    /// Conservative radius of every point during a build, zero when the point is not inserted.
    padded: Vec<f64>,
    /// Level of every point during a build, or [`NOT_INSERTED`].
    point_level: Vec<u8>,
    /// Distinct buckets of every point, none when the point is not inserted.
    point_buckets: Vec<PointBuckets>,
}

/// The at most eight distinct buckets of one point.
#[derive(Clone, Copy, Debug, Default)]
struct PointBuckets {
    buckets: [u32; 8],
    count: u8,
}

impl PointBuckets {
    #[inline]
    fn as_slice(&self) -> &[u32] {
        &self.buckets[..self.count as usize]
    }
}

impl PointGrid {
    /// Creates an empty grid; call [`PointGrid::build`] before querying it.
    pub fn new() -> Self {
        Self::default()
    }

    /// Rebuilds the grid for spheres with centres `centres[i]` and squared radii `r2[i]`, reusing all buffers.
    ///
    /// Points with a zero, negative or non-finite squared radius, or with a non-finite centre, are not inserted and
    /// are never reported by [`PointGrid::for_each_candidate`].
    /// An empty input yields an empty grid.
    /// The per-point work runs in parallel; the result does not depend on the number of threads.
    ///
    /// # Panics
    ///
    /// Panics when the slices differ in length or hold more than [`MAX_POINTS`] points.
    pub fn build(&mut self, centres: &[Vec3], r2: &[f64]) {
        self.build_buckets(centres, r2);
        let mut entries = std::mem::take(&mut self.spare_entries);
        scatter_entries(&self.point_buckets, &self.offsets, &mut entries, &mut self.cursor);
        self.entries = OnceLock::from(entries);
    }

    /// Does all of [`PointGrid::build`] except filling the point entries, which only
    /// [`PointGrid::for_each_candidate`] reads; a later query fills them then.
    pub(crate) fn build_buckets(&mut self, centres: &[Vec3], r2: &[f64]) {
        assert_eq!(centres.len(), r2.len(), "one squared radius per centre is required");
        assert!(centres.len() <= MAX_POINTS, "at most {MAX_POINTS} points fit in a grid");
        self.point_count = centres.len();
        self.inserted = 0;
        self.levels.clear();
        self.offsets.clear();
        if let Some(entries) = self.entries.take() {
            self.spare_entries = entries;
        }
        self.point_buckets.clear();
        let Some((min_radius, max_radius)) = self.pad_radii(centres, r2) else {
            self.offsets.push(0);
            self.point_buckets.resize(centres.len(), PointBuckets::default());
            return;
        };
        self.base = choose_base(min_radius, max_radius);
        self.assign_levels(centres);
        self.find_point_buckets(centres);
        self.count_entries();
    }

    /// Computes the conservative radius R'_i = R_i (1 + 1e-9) + 8 eps max_k |c_ik| of every point, returning the
    /// smallest and largest one, or `None` when no point can be inserted.
    ///
    /// If the caller's test |p - c_i|^2 < R_i^2 accepts p, p lies inside the box c_i +- R'_i even after rounding.
    fn pad_radii(&mut self, centres: &[Vec3], r2: &[f64]) -> Option<(f64, f64)> {
        self.padded.clear();
        self.padded.resize(centres.len(), 0.0);
        let chunks = self.padded.par_chunks_mut(BUILD_CHUNK).zip(centres.par_chunks(BUILD_CHUNK));
        let (min_radius, max_radius) = chunks
            .zip(r2.par_chunks(BUILD_CHUNK))
            .map(|((padded, centres), r2)| {
                let mut min_radius = f64::INFINITY;
                let mut max_radius = 0.0f64;
                for ((padded, c), &r2) in padded.iter_mut().zip(centres).zip(r2) {
                    if r2 > 0.0 && r2.is_finite() && is_finite3(*c) {
                        let magnitude = f64::from(c.abs().max_element());
                        *padded = r2.sqrt() * (1.0 + RELATIVE_PAD) + magnitude * ABSOLUTE_PAD;
                        min_radius = min_radius.min(*padded);
                        max_radius = max_radius.max(*padded);
                    }
                }
                (min_radius, max_radius)
            })
            // Minimum and maximum are exact, so any reduction order gives the same extremes.
            .reduce(|| (f64::INFINITY, 0.0), |a, b| (a.0.min(b.0), a.1.max(b.1)));
        (max_radius > 0.0).then_some((min_radius, max_radius))
    }

    /// Assigns every point to the smallest level k whose cell size `base * 2^k` is at least 2 R'_i, so that its box
    /// overlaps at most two cells per axis, then lays out one power-of-two bucket table per level.
    fn assign_levels(&mut self, centres: &[Vec3]) {
        self.point_level.clear();
        self.point_level.resize(centres.len(), NOT_INSERTED);
        let base = self.base;
        let chunks = self.point_level.par_chunks_mut(BUILD_CHUNK).zip(centres.par_chunks(BUILD_CHUNK));
        let per_level = chunks
            .zip(self.padded.par_chunks(BUILD_CHUNK))
            .map(|((levels, centres), padded)| {
                let mut per_level = [0u32; MAX_LEVELS];
                for ((level, c), &radius) in levels.iter_mut().zip(centres).zip(padded) {
                    if radius == 0.0 {
                        continue;
                    }
                    let mut k = smallest_level(base, radius);
                    // Rounding of (c +- R') / cell may still straddle a third cell at the smallest level; the next
                    // level has cells twice as large, where that cannot happen.
                    while k + 1 < MAX_LEVELS && cell_box(*c, radius, 1.0 / level_cell_size(base, k)).is_none() {
                        k += 1;
                    }
                    per_level[k] += 1;
                    *level = k as u8;
                }
                per_level
            })
            .reduce(
                || [0u32; MAX_LEVELS],
                |mut a, b| {
                    a.iter_mut().zip(b).for_each(|(a, b)| *a += b);
                    a
                },
            );
        let used = per_level.iter().rposition(|&count| count > 0).map_or(0, |k| k + 1);
        let mut table_start = 0;
        for (k, &points) in per_level[..used].iter().enumerate() {
            let size = if points == 0 { 0 } else { (points as usize).next_power_of_two() };
            let inv_cell = 1.0 / level_cell_size(self.base, k);
            self.levels.push(Level { inv_cell, table_start, mask: size.saturating_sub(1) as u64, points });
            table_start += size;
            self.inserted += points as usize;
        }
        self.offsets.resize(table_start + 1, 0);
    }

    /// Finds the distinct buckets of every inserted point, once per build, for the counting sort and for the gather.
    ///
    /// Computing them once in parallel, instead of recomputing the cell box and hashes in the sequential counting and
    /// scattering passes and again for every point of the gather, took the synthetic gather benchmark
    /// (`examples/gather_bench.rs`, one thread) from about 790 to 460 ns per photon for the build and from 2240 to
    /// 1910 ns per photon for the gather.
    fn find_point_buckets(&mut self, centres: &[Vec3]) {
        self.point_buckets.resize(centres.len(), PointBuckets::default());
        let levels = &self.levels;
        let chunks = self.point_buckets.par_chunks_mut(BUILD_CHUNK).zip(centres.par_chunks(BUILD_CHUNK));
        chunks.zip(self.padded.par_chunks(BUILD_CHUNK)).zip(self.point_level.par_chunks(BUILD_CHUNK)).for_each(
            |(((buckets, centres), padded), point_level)| {
                for (((buckets, c), &radius), &level) in buckets.iter_mut().zip(centres).zip(padded).zip(point_level) {
                    if level != NOT_INSERTED {
                        let (b, count) = point_buckets(&levels[level as usize], *c, radius);
                        *buckets = PointBuckets { buckets: b, count: count as u8 };
                    }
                }
            },
        );
    }

    /// Counts the entries of every bucket, then turns the counts into start offsets by the prefix sum
    /// offset_b = sum_{b' < b} count_b'.
    fn count_entries(&mut self) {
        for buckets in &self.point_buckets {
            for &b in buckets.as_slice() {
                self.offsets[b as usize + 1] += 1;
            }
        }
        for b in 1..self.offsets.len() {
            self.offsets[b] += self.offsets[b - 1];
        }
    }

    /// Calls `f` once for every point whose sphere may contain `p`: the points of the one bucket containing `p` in
    /// each non-empty level.
    ///
    /// Candidates include false positives from neighbouring cells and hash collisions, so the caller must still test
    /// the distance.
    /// No point is reported twice for the same `p`: a point lives in one level only and is stored at most once per
    /// bucket.
    /// A non-finite `p` has no candidates.
    #[inline]
    pub fn for_each_candidate(&self, p: Vec3, mut f: impl FnMut(u32)) {
        if !is_finite3(p) {
            return;
        }
        let entries = self.entries.get_or_init(|| {
            let (mut entries, mut cursor) = (Vec::new(), Vec::new());
            scatter_entries(&self.point_buckets, &self.offsets, &mut entries, &mut cursor);
            entries
        });
        for level in &self.levels {
            if level.points == 0 {
                continue;
            }
            let b = query_bucket(level, p);
            let (start, end) = (self.offsets[b] as usize, self.offsets[b + 1] as usize);
            for &i in &entries[start..end] {
                f(i);
            }
        }
    }

    /// Number of levels that store points: the length of the slice [`PointGrid::occupied_buckets`] fills.
    pub(crate) fn occupied_level_count(&self) -> usize {
        self.levels.iter().filter(|l| l.points > 0).count()
    }

    /// Writes to `out[l]` the bucket that holds `p` in the l-th level that stores points, or [`NO_BUCKET`] when that
    /// bucket holds no point or `p` is not finite.
    ///
    /// These are the buckets whose points [`PointGrid::for_each_candidate`] would report, so a photon filed under
    /// them is seen by every point that may accept it.
    ///
    /// # Panics
    ///
    /// Panics when `out` is shorter than [`PointGrid::occupied_level_count`].
    #[inline]
    pub(crate) fn occupied_buckets(&self, p: Vec3, out: &mut [u32]) {
        let finite = is_finite3(p);
        for (slot, level) in out.iter_mut().zip(self.levels.iter().filter(|l| l.points > 0)) {
            *slot = NO_BUCKET;
            if finite {
                let b = query_bucket(level, p);
                if self.offsets[b] != self.offsets[b + 1] {
                    *slot = b as u32;
                }
            }
        }
    }

    /// The distinct buckets of point `i`, empty when the point is not in the grid.
    ///
    /// A point that may accept a photon has that photon's query bucket among these, and each bucket appears once.
    #[inline]
    pub(crate) fn buckets_of_point(&self, i: usize) -> &[u32] {
        self.point_buckets[i].as_slice()
    }

    /// Number of points passed to the last build, inserted or not.
    pub fn point_count(&self) -> usize {
        self.point_count
    }

    /// Number of points stored in the grid.
    pub fn inserted_count(&self) -> usize {
        self.inserted
    }

    /// Total number of stored point references, at most eight per inserted point.
    pub fn entry_count(&self) -> usize {
        *self.offsets.last().unwrap_or(&0) as usize
    }

    /// Total number of hash buckets over all levels.
    pub fn bucket_count(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// Number of levels up to and including the coarsest non-empty one.
    pub fn level_count(&self) -> usize {
        self.levels.len()
    }

    /// Cell size of level 0; level k has cells of size `base_cell_size() * 2^k`.
    pub fn base_cell_size(&self) -> f64 {
        self.base
    }
}

/// Scatters point indices into their buckets, entries[cursor_b++] = i, visiting points in index order so each bucket
/// lists its points in ascending order; `offsets` are the bucket offsets of the counting sort.
fn scatter_entries(point_buckets: &[PointBuckets], offsets: &[u32], entries: &mut Vec<u32>, cursor: &mut Vec<u32>) {
    let total = *offsets.last().unwrap_or(&0) as usize;
    entries.clear();
    entries.resize(total, 0);
    cursor.clear();
    cursor.extend_from_slice(&offsets[..offsets.len().saturating_sub(1)]);
    for (i, buckets) in point_buckets.iter().enumerate() {
        for &b in buckets.as_slice() {
            let slot = &mut cursor[b as usize];
            entries[*slot as usize] = i as u32;
            *slot += 1;
        }
    }
}

/// Chooses the base cell size base = max(2 R'_min, 2 R'_max / 2^62), so that the smallest spheres get tight cells
/// and the largest still fit below the last level, leaving one level of headroom for rounding.
fn choose_base(min_radius: f64, max_radius: f64) -> f64 {
    let headroom = (2.0f64).powi(MAX_LEVELS as i32 - 2);
    (2.0 * min_radius).max(2.0 * max_radius / headroom)
}

/// Cell size base * 2^k of level k, exact because scaling by a power of two does not round.
fn level_cell_size(base: f64, k: usize) -> f64 {
    base * (2.0f64).powi(k as i32)
}

/// Smallest level k with base * 2^k >= 2 R', clamped to the last level.
fn smallest_level(base: f64, radius: f64) -> usize {
    let diameter = 2.0 * radius;
    let mut k = (diameter / base).log2().ceil().max(0.0) as usize;
    k = k.min(MAX_LEVELS - 1);
    // The logarithm may round either way, so the estimate is corrected against the exact cell sizes.
    while k + 1 < MAX_LEVELS && level_cell_size(base, k) < diameter {
        k += 1;
    }
    while k > 0 && level_cell_size(base, k - 1) >= diameter {
        k -= 1;
    }
    k
}

/// Bucket holding the query point `p` at `level`.
#[inline]
fn query_bucket(level: &Level, p: Vec3) -> usize {
    let cell = [p.x, p.y, p.z].map(|x| cell_coord(f64::from(x), level.inv_cell));
    level.table_start + bucket(cell, level.mask)
}

/// Integer cell coordinate floor(x / cell) computed as floor(x * inv_cell) in f64.
///
/// The conversion to i64 saturates, which keeps the map monotone for queries far outside the scene.
///
/// The floor is taken as the saturating truncation t = y as i64 minus one when t > y, which gives the same integer as
/// `y.floor() as i64` for every y, NaN and out-of-range values included, without the libm call that `floor` costs
/// on targets without SSE4.1 (that call was 4% of the synthetic gather benchmark).
#[inline]
fn cell_coord(x: f64, inv_cell: f64) -> i64 {
    let y = x * inv_cell;
    let t = y as i64;
    t.saturating_sub(i64::from((t as f64) > y))
}

/// Lowest cell coordinates of the box c +- R' and, per axis, whether it reaches into the next cell; `None` when the
/// box spans more than two cells along some axis.
fn cell_box(c: Vec3, radius: f64, inv_cell: f64) -> Option<([i64; 3], [bool; 3])> {
    let mut lo = [0i64; 3];
    let mut two = [false; 3];
    for (axis, x) in [c.x, c.y, c.z].into_iter().enumerate() {
        let x = f64::from(x);
        lo[axis] = cell_coord(x - radius, inv_cell);
        match cell_coord(x + radius, inv_cell).saturating_sub(lo[axis]) {
            0 => {}
            1 => two[axis] = true,
            _ => return None,
        }
    }
    Some((lo, two))
}

/// Distinct buckets of the at most eight cells overlapped by the box c +- R' at `level`, and how many there are.
///
/// Two cells of one point may hash to the same bucket; storing that bucket once keeps queries free of duplicates.
#[inline]
fn point_buckets(level: &Level, c: Vec3, radius: f64) -> ([u32; 8], usize) {
    let (lo, two) = cell_box(c, radius, level.inv_cell).unwrap_or_else(|| {
        // The level assignment only settles on a level where the box fits unless it ran out of levels, which the
        // choice of the base cell size rules out; clamping keeps the memory bound if that reasoning were ever wrong.
        debug_assert!(false, "sphere at {c} with radius {radius} straddles more than two cells");
        let lo = [c.x, c.y, c.z].map(|x| cell_coord(f64::from(x) - radius, level.inv_cell));
        (lo, [true; 3])
    });
    let mut buckets = [0u32; 8];
    let mut count = 0;
    for dz in 0..=i64::from(two[2]) {
        for dy in 0..=i64::from(two[1]) {
            for dx in 0..=i64::from(two[0]) {
                let cell = [lo[0].saturating_add(dx), lo[1].saturating_add(dy), lo[2].saturating_add(dz)];
                let b = (level.table_start + bucket(cell, level.mask)) as u32;
                if !buckets[..count].contains(&b) {
                    buckets[count] = b;
                    count += 1;
                }
            }
        }
    }
    (buckets, count)
}

/// Bucket of a cell within its level's table: h = (x p1) xor (y p2) xor (z p3), spread by a Fibonacci multiplier and
/// masked to the table size.
#[inline]
fn bucket(cell: [i64; 3], mask: u64) -> usize {
    let h = cell[0].wrapping_mul(HASH_PRIMES[0])
        ^ cell[1].wrapping_mul(HASH_PRIMES[1])
        ^ cell[2].wrapping_mul(HASH_PRIMES[2]);
    (((h as u64).wrapping_mul(HASH_MIX) >> 32) & mask) as usize
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_grid_has_no_candidates() {
        let mut grid = PointGrid::new();
        grid.for_each_candidate(Vec3::ZERO, |_| panic!("an unbuilt grid has no points"));
        grid.build(&[], &[]);
        grid.for_each_candidate(Vec3::ONE, |_| panic!("an empty grid has no points"));
        assert_eq!((grid.point_count(), grid.entry_count(), grid.level_count()), (0, 0, 0));
    }

    #[test]
    fn degenerate_points_are_not_inserted() {
        let centres = [Vec3::ZERO, Vec3::new(f32::NAN, 0.0, 0.0), Vec3::ZERO, Vec3::ZERO, Vec3::ZERO];
        let r2 = [0.0, 1.0, f64::INFINITY, -1.0, f64::NAN];
        let mut grid = PointGrid::new();
        grid.build(&centres, &r2);
        assert_eq!(grid.point_count(), 5);
        assert_eq!(grid.inserted_count(), 0);
        grid.for_each_candidate(Vec3::ZERO, |i| panic!("point {i} should not be in the grid"));
    }

    #[test]
    fn buffers_do_not_grow_across_rebuilds() {
        let centres: Vec<Vec3> = (0..1000).map(|i| Vec3::new(i as f32 * 0.01, (i % 10) as f32, 0.5)).collect();
        let r2: Vec<f64> = (0..1000).map(|i| 1e-4 * (1.0 + (i % 13) as f64)).collect();
        let radii_of_pass = |pass: i32| -> Vec<f64> { r2.iter().map(|r| r * 0.9f64.powi(pass % 5)).collect() };
        let capacities = |g: &PointGrid| {
            let entries = g.entries.get().map_or(0, Vec::capacity);
            [g.levels.capacity(), g.offsets.capacity(), entries, g.cursor.capacity(), g.padded.capacity()]
        };
        // The number of entries depends on the radii, so the buffers settle after one cycle of the radii used here.
        let mut grid = PointGrid::new();
        for pass in 0..5 {
            grid.build(&centres, &radii_of_pass(pass));
        }
        let settled = capacities(&grid);
        for pass in 0..20 {
            grid.build(&centres, &radii_of_pass(pass));
            assert_eq!(capacities(&grid), settled);
        }
    }

    #[test]
    fn cell_coord_matches_floor() {
        let specials = [0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.5, -2.5, 1e-300, -1e-300, 4.5e15, -4.5e15, 1e19, -1e19];
        let edges = [i64::MAX as f64, i64::MIN as f64, f64::INFINITY, f64::NEG_INFINITY, f64::NAN, f64::MAX, -f64::MAX];
        let mut rng = 0x243F_6A88_85A3_08D3u64;
        let random = (0..10_000).map(|_| {
            rng = rng.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            f64::from_bits(rng)
        });
        for y in specials.into_iter().chain(edges).chain(random) {
            let bits = y.to_bits();
            for v in [y, f64::from_bits(bits.wrapping_add(1)), f64::from_bits(bits.wrapping_sub(1))] {
                assert_eq!(cell_coord(v, 1.0), v.floor() as i64, "floor of {v}");
            }
        }
    }

    #[test]
    fn entries_filled_on_first_query_match_an_eager_build() {
        let centres: Vec<Vec3> =
            (0..500).map(|i| Vec3::new((i % 23) as f32 * 0.05, (i / 23) as f32 * 0.05, 0.0)).collect();
        let r2: Vec<f64> = (0..500).map(|i| 2e-3 * (1.0 + (i % 7) as f64)).collect();
        let (mut eager, mut lazy) = (PointGrid::new(), PointGrid::new());
        eager.build(&centres, &r2);
        lazy.build(&centres, &r2);
        lazy.build_buckets(&centres, &r2);
        assert!(lazy.entries.get().is_none());
        assert_eq!(lazy.entry_count(), eager.entry_count());
        for &p in centres.iter().step_by(7) {
            let (mut a, mut b) = (Vec::new(), Vec::new());
            eager.for_each_candidate(p, |i| a.push(i));
            lazy.for_each_candidate(p, |i| b.push(i));
            assert_eq!(a, b);
        }
        assert_eq!(lazy.entries.get(), eager.entries.get());
    }

    #[test]
    fn huge_coordinates_still_find_their_point() {
        let centres = [Vec3::new(1e30, -3e37, 0.0), Vec3::new(1e-3, 0.0, 0.0)];
        let mut grid = PointGrid::new();
        grid.build(&centres, &[1.0, 1e-12]);
        for (i, &c) in centres.iter().enumerate() {
            let mut found = Vec::new();
            grid.for_each_candidate(c, |j| found.push(j));
            assert!(found.contains(&(i as u32)), "point {i} not found at its own centre");
        }
    }
}
