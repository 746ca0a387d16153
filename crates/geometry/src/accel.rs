use crate::{intersect_triangle_edges, Sphere};
use caustic_math::{Ray, UVec2, Vec3, Vec3A};
use obvhs::bvh2::Bvh2;
use obvhs::cwbvh::CwBvh;
use obvhs::triangle::Triangle;
use obvhs::BvhBuildParams;
use std::time::Duration;

/// Which ray-tracing kernel answers triangle queries. Chosen once per
/// render; every backend gives the same hits (see [`Accel`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AccelBackend {
    /// obvhs' compressed wide BVH (CWBVH), the native backend.
    #[default]
    Obvhs,
    /// obvhs' binary BVH, the tree the CWBVH is collapsed from; kept to
    /// measure what the wide nodes buy.
    ObvhsBvh2,
    /// Intel Embree 4, in builds with the `embree` feature.
    #[cfg(feature = "embree")]
    Embree,
}

impl AccelBackend {
    /// The backends this build has, the native one first.
    pub const AVAILABLE: &'static [AccelBackend] = &[
        AccelBackend::Obvhs,
        AccelBackend::ObvhsBvh2,
        #[cfg(feature = "embree")]
        AccelBackend::Embree,
    ];

    /// The name `--accel` takes.
    pub fn name(self) -> &'static str {
        match self {
            AccelBackend::Obvhs => "obvhs",
            AccelBackend::ObvhsBvh2 => "obvhs-bvh2",
            #[cfg(feature = "embree")]
            AccelBackend::Embree => "embree",
        }
    }
}

impl std::str::FromStr for AccelBackend {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "obvhs" => Ok(AccelBackend::Obvhs),
            "obvhs-bvh2" => Ok(AccelBackend::ObvhsBvh2),
            #[cfg(feature = "embree")]
            "embree" => Ok(AccelBackend::Embree),
            #[cfg(not(feature = "embree"))]
            "embree" => Err("this build of Caustic has no Embree backend: install Embree with \
                 `scripts/install-embree.sh`, export the EMBREE_DIR it prints, and rebuild with \
                 `cargo build --release --features embree`"
                .into()),
            other => {
                Err(format!("unknown acceleration backend `{other}` (expected `obvhs`, `obvhs-bvh2` or `embree`)"))
            }
        }
    }
}

/// The closest hit: primitive id (triangles first, then spheres, in the order
/// given to [`Accel::build`]), distance, and barycentrics `(b1, b2)` for a
/// triangle (zero for a sphere).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub prim: u32,
    pub t: f32,
    pub b1: f32,
    pub b2: f32,
}

/// An any-hit filter: which triangle hits a query accepts, from the
/// triangle's id and barycentrics `(b1, b2)`.
pub trait HitFilter {
    /// False only for [`KeepAll`], whose queries skip the filter entirely.
    const FILTERS: bool = true;
    fn keep(&self, prim: u32, b1: f32, b2: f32) -> bool;
}

/// The filter of plain queries: every hit counts.
#[derive(Clone, Copy, Debug)]
pub struct KeepAll;

impl HitFilter for KeepAll {
    const FILTERS: bool = false;
    #[inline]
    fn keep(&self, _: u32, _: f32, _: f32) -> bool {
        true
    }
}

/// Closest-hit and occlusion queries over triangles and analytic spheres.
///
/// Triangles live in the structure of the chosen backend. Spheres are few
/// (they are spherical lights) and are tested by brute force after the
/// triangles in [`Accel::intersect`] and before them in [`Accel::occluded`].
pub struct Accel {
    triangles: Triangles,
    spheres: Vec<Sphere>,
    triangle_count: u32,
}

/// The triangle structure of each backend.
enum Triangles {
    None,
    Cwbvh(ObvhsTriangles<CwBvh>),
    Bvh2(ObvhsTriangles<Bvh2>),
    #[cfg(feature = "embree")]
    Embree(crate::embree::EmbreeBvh),
}

/// An obvhs tree with its triangles stored in the tree's leaf order, so that
/// a leaf's triangles are adjacent in memory; `leaf_to_prim` maps back to the
/// caller's ids.
struct ObvhsTriangles<B> {
    bvh: B,
    /// Power of two by which the BVH's space is scaled from world space;
    /// see [`traversal_scale`]. Distances along rays in BVH space are
    /// `1 / dir_scale` times those in world space.
    dir_scale: f32,
    /// Triangles in leaf order as `[p0, p1 - p0, p2 - p0]`.
    leaf_tris: Vec<[Vec3A; 3]>,
    leaf_to_prim: Vec<u32>,
}

impl std::fmt::Debug for Accel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Accel").field("triangles", &self.triangle_count).field("spheres", &self.spheres.len()).finish()
    }
}

impl Accel {
    /// Builds the structure over `triangles` (ids `0..n`) and `spheres`
    /// (ids `n..n + m`).
    pub fn build(triangles: &[[Vec3; 3]], spheres: &[Sphere], backend: AccelBackend) -> Self {
        let structure = if triangles.is_empty() {
            Triangles::None
        } else {
            match backend {
                AccelBackend::Obvhs => Triangles::Cwbvh(ObvhsTriangles::build(triangles, |tris, time| {
                    obvhs::cwbvh::builder::build_cwbvh_from_tris(tris, BvhBuildParams::medium_build(), time)
                })),
                AccelBackend::ObvhsBvh2 => Triangles::Bvh2(ObvhsTriangles::build(triangles, |tris, time| {
                    obvhs::bvh2::builder::build_bvh2_from_tris(tris, BvhBuildParams::medium_build(), time)
                })),
                #[cfg(feature = "embree")]
                AccelBackend::Embree => Triangles::Embree(crate::embree::EmbreeBvh::build(triangles)),
            }
        };
        Self { triangles: structure, spheres: spheres.to_vec(), triangle_count: triangles.len() as u32 }
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> u32 {
        self.triangle_count
    }

    /// The closest hit along `ray` with `0 < t < ray.t_max`.
    #[inline]
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        self.intersect_filtered(ray, &KeepAll)
    }

    /// The closest hit along `ray` that `keep(prim, b1, b2)` accepts: an
    /// any-hit filter, asked about every triangle the ray crosses nearer than
    /// the nearest one accepted so far, and given the triangle's id and
    /// barycentrics (surfaces cut away by an alpha mask are refused).
    /// Spheres are always kept.
    #[inline]
    pub fn intersect_filtered<F: HitFilter>(&self, ray: &Ray, keep: &F) -> Option<Hit> {
        let mut best = match &self.triangles {
            Triangles::None => None,
            Triangles::Cwbvh(t) => intersect_in(t, ray, keep),
            Triangles::Bvh2(t) => intersect_in(t, ray, keep),
            #[cfg(feature = "embree")]
            Triangles::Embree(e) => {
                let f = |p, b1, b2| keep.keep(p, b1, b2);
                let filter = F::FILTERS.then_some(&f as &dyn Fn(u32, f32, f32) -> bool);
                e.intersect(ray.o, ray.d, ray.t_max, filter).map(|(prim, t, b1, b2)| Hit { prim, t, b1, b2 })
            }
        };
        let mut t_max = best.map_or(ray.t_max, |h| h.t);
        for (i, s) in self.spheres.iter().enumerate() {
            if let Some(t) = s.intersect(&Ray::with_max(ray.o, ray.d, t_max)) {
                t_max = t;
                best = Some(Hit { prim: self.triangle_count + i as u32, t, b1: 0.0, b2: 0.0 });
            }
        }
        best
    }

    /// True when anything lies along `ray` with `0 < t < ray.t_max`.
    #[inline]
    pub fn occluded(&self, ray: &Ray) -> bool {
        self.occluded_filtered(ray, &KeepAll)
    }

    /// True when a sphere, or a triangle that `keep(prim, b1, b2)` accepts,
    /// lies along `ray` with `0 < t < ray.t_max` (see [`Accel::intersect_filtered`]).
    #[inline]
    pub fn occluded_filtered<F: HitFilter>(&self, ray: &Ray, keep: &F) -> bool {
        if self.spheres.iter().any(|s| s.intersect(ray).is_some()) {
            return true;
        }
        match &self.triangles {
            Triangles::None => false,
            Triangles::Cwbvh(t) => occluded_in(t, ray, keep),
            Triangles::Bvh2(t) => occluded_in(t, ray, keep),
            #[cfg(feature = "embree")]
            Triangles::Embree(e) => {
                let f = |p, b1, b2| keep.keep(p, b1, b2);
                e.occluded(ray.o, ray.d, ray.t_max, F::FILTERS.then_some(&f as &dyn Fn(u32, f32, f32) -> bool))
            }
        }
    }
}

/// The closest hit in an obvhs tree, compiled a second time for CPUs with AVX2, BMI and POPCNT and chosen at run
/// time: the traversal, inlined into it, counts and finds bits of the child masks at every node, which baseline
/// x86-64 does with sequences of shifts. The same operations in the same order either way, so the same hits.
#[multiversion::multiversion(targets("x86_64+avx2+fma+bmi1+bmi2+lzcnt+popcnt"))]
fn intersect_in<B: ObvhsTree + Send, F: HitFilter>(t: &ObvhsTriangles<B>, ray: &Ray, keep: &F) -> Option<Hit> {
    t.intersect(ray, keep)
}

/// Whether anything in an obvhs tree blocks the ray, compiled twice like [`intersect_in`].
#[multiversion::multiversion(targets("x86_64+avx2+fma+bmi1+bmi2+lzcnt+popcnt"))]
fn occluded_in<B: ObvhsTree + Send, F: HitFilter>(t: &ObvhsTriangles<B>, ray: &Ray, keep: &F) -> bool {
    t.occluded(ray, keep)
}

/// The two traversals obvhs' trees share, which differ only in the tree.
trait ObvhsTree {
    fn ray_traverse<F: FnMut(&obvhs::ray::Ray, usize) -> f32>(
        &self,
        ray: obvhs::ray::Ray,
        hit: &mut obvhs::ray::RayHit,
        f: F,
    ) -> bool;
    fn ray_traverse_miss<F: FnMut(&obvhs::ray::Ray, usize) -> f32>(&self, ray: obvhs::ray::Ray, f: F) -> bool;
    fn primitive_indices(&self) -> &[u32];
}

/// The traversals are obvhs' own loop (its `traverse!` macro, as in `CwBvh::ray_traverse`), written out here so
/// that they inline into [`intersect_in`] and [`occluded_in`] and take their CPU features.
impl ObvhsTree for CwBvh {
    #[inline(always)]
    fn ray_traverse<F: FnMut(&obvhs::ray::Ray, usize) -> f32>(
        &self,
        ray: obvhs::ray::Ray,
        hit: &mut obvhs::ray::RayHit,
        mut f: F,
    ) -> bool {
        let mut traverse_ray = ray;
        let mut state = self.new_traversal(ray.direction);
        let mut node;
        obvhs::traverse!(self, node, state, node.intersect_ray(&traverse_ray, state.oct_inv4), {
            let t = f(&traverse_ray, state.primitive_id as usize);
            if t < traverse_ray.tmax {
                hit.primitive_id = state.primitive_id;
                hit.t = t;
                traverse_ray.tmax = t;
            }
        });
        hit.t < ray.tmax
    }
    #[inline(always)]
    fn ray_traverse_miss<F: FnMut(&obvhs::ray::Ray, usize) -> f32>(&self, ray: obvhs::ray::Ray, mut f: F) -> bool {
        let mut state = self.new_traversal(ray.direction);
        let mut node;
        let mut miss = true;
        'outer: {
            obvhs::traverse!(self, node, state, node.intersect_ray(&ray, state.oct_inv4), {
                if f(&ray, state.primitive_id as usize) < ray.tmax {
                    miss = false;
                    break 'outer;
                }
            });
        }
        miss
    }
    fn primitive_indices(&self) -> &[u32] {
        &self.primitive_indices
    }
}

impl ObvhsTree for Bvh2 {
    #[inline(always)]
    fn ray_traverse<F: FnMut(&obvhs::ray::Ray, usize) -> f32>(
        &self,
        ray: obvhs::ray::Ray,
        hit: &mut obvhs::ray::RayHit,
        f: F,
    ) -> bool {
        Bvh2::ray_traverse(self, ray, hit, f)
    }
    #[inline(always)]
    fn ray_traverse_miss<F: FnMut(&obvhs::ray::Ray, usize) -> f32>(&self, ray: obvhs::ray::Ray, f: F) -> bool {
        Bvh2::ray_traverse_miss(self, ray, f)
    }
    fn primitive_indices(&self) -> &[u32] {
        &self.primitive_indices
    }
}

impl<B: ObvhsTree + Send> ObvhsTriangles<B> {
    fn build(triangles: &[[Vec3; 3]], build: impl FnOnce(&[Triangle], &mut Duration) -> B + Send) -> Self {
        let dir_scale = traversal_scale(triangles);
        let space = 1.0 / dir_scale;
        let tris: Vec<Triangle> = triangles
            .iter()
            .map(|t| Triangle { v0: (t[0] * space).into(), v1: (t[1] * space).into(), v2: (t[2] * space).into() })
            .collect();
        let mut build_time = Duration::ZERO;
        let bvh = on_a_deep_stack(|| build(&tris, &mut build_time));
        let leaf_to_prim = bvh.primitive_indices().to_vec();
        let leaf_tris = leaf_to_prim
            .iter()
            .map(|&i| {
                let [p0, p1, p2] = triangles[i as usize];
                [p0, p1 - p0, p2 - p0].map(Vec3A::from)
            })
            .collect();
        Self { bvh, dir_scale, leaf_tris, leaf_to_prim }
    }

    #[inline(always)]
    fn intersect<F: HitFilter>(&self, ray: &Ray, keep: &F) -> Option<Hit> {
        let k = self.dir_scale;
        let mut rh = obvhs::ray::RayHit::none();
        let mut bary = (0.0f32, 0.0f32);
        let tris = &self.leaf_tris;
        let ids = &self.leaf_to_prim;
        // Triangles are intersected with the caller's unit-direction ray;
        // distances cross to and from the traversal's units by the exact
        // power-of-two factor k.
        let (o, d) = (Vec3A::from(ray.o), Vec3A::from(ray.d));
        self.bvh.ray_traverse(self.traversal_ray(ray), &mut rh, |r, id| {
            let [p0, e1, e2] = tris[id];
            match intersect_triangle_edges(o, d, r.tmax * k, p0, e1, e2) {
                Some(h) if !F::FILTERS || keep.keep(ids[id], h.b1, h.b2) => {
                    bary = (h.b1, h.b2);
                    h.t / k
                }
                _ => f32::INFINITY,
            }
        });
        let t = rh.t * k;
        (rh.t.is_finite() && t < ray.t_max).then(|| Hit {
            prim: self.leaf_to_prim[rh.primitive_id as usize],
            t,
            b1: bary.0,
            b2: bary.1,
        })
    }

    #[inline(always)]
    fn occluded<F: HitFilter>(&self, ray: &Ray, keep: &F) -> bool {
        let k = self.dir_scale;
        let tris = &self.leaf_tris;
        let ids = &self.leaf_to_prim;
        let (o, d) = (Vec3A::from(ray.o), Vec3A::from(ray.d));
        !self.bvh.ray_traverse_miss(self.traversal_ray(ray), |r, id| {
            let [p0, e1, e2] = tris[id];
            match intersect_triangle_edges(o, d, r.tmax * k, p0, e1, e2) {
                Some(h) if !F::FILTERS || keep.keep(ids[id], h.b1, h.b2) => h.t / k,
                _ => f32::INFINITY,
            }
        })
    }

    /// The ray handed to obvhs, in the BVH's scaled space: the origin
    /// scaled by `1 / dir_scale`, the unit direction unchanged, so distances
    /// are `1 / dir_scale` times the world's.
    ///
    /// Negative zeros in the direction become positive: obvhs picks the near
    /// and far box planes by `d < 0` but inverts `-0.0` to `-1/eps`, so an
    /// axis-aligned ray such as `-Vec3::Z` (whose other components are
    /// `-0.0`) would test its boxes inside out and miss everything.
    #[inline]
    fn traversal_ray(&self, ray: &Ray) -> obvhs::ray::Ray {
        let k = self.dir_scale;
        let d = ray.d + Vec3::ZERO;
        obvhs::ray::Ray::new(Vec3A::from(ray.o / k), Vec3A::from(d), 0.0, ray.t_max / k)
    }
}

/// obvhs' wide-node test culls boxes whose entry lies within an absolute
/// `t < 1e-4` of the ray origin (`cwbvh::node::EPSILON`), which misses
/// surfaces nearer than 0.1 mm in a metre-sized scene and a tenth of a
/// millimetre-sized scene altogether (the brute-force test at scale 1e-3
/// failed before this). The BVH is therefore built in a space scaled by
/// `2^(12 - floor(log2 L))`, with `L` the largest extent of the triangles,
/// which moves that cull to about `L / 4096 x 1e-4` at every scene scale.
/// Ray directions stay unit vectors, since obvhs clamps direction
/// components below f32 epsilon. A power of two scales coordinates and
/// distances exactly, so the hits are those of world space; triangles are
/// still intersected in world space. Returns the world size of one unit
/// of that space.
fn traversal_scale(triangles: &[[Vec3; 3]]) -> f32 {
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    for t in triangles {
        for p in t {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
    }
    let extent = (hi - lo).max_element();
    if !(extent.is_finite() && extent > 0.0) {
        return 1.0;
    }
    let e = (extent.log2().floor() as i32 - 12).clamp(-100, 100);
    2f32.powi(e)
}

/// Stack reserved for a BVH build: address space, committed only as deep as
/// the recursion goes.
const BUILD_STACK: usize = 1 << 30;

/// Runs `f` in a rayon pool of as many threads as the caller's pool, each
/// with a [`BUILD_STACK`] stack. obvhs converts its binary tree into the wide
/// one recursively, a frame per level, and a scene whose coordinates span
/// dozens of orders of magnitude (a glTF whose positions were misread from a
/// shifted buffer view, spanning -2e38 to 2.5) gives a tree thousands of
/// levels deep, which overflowed the 2 MiB stack of a test thread.
///
/// The pool has the caller's thread count so that a render of `--threads 1`
/// builds on one thread too: obvhs' build is parallel in whatever pool it
/// runs in, and on a plain thread it would run in rayon's global pool, on
/// every core. The pool is entered from a plain thread that blocks until the
/// build is done: a worker of the caller's pool entering another pool would
/// spin looking for work of its own pool all the while. Where no thread or
/// pool can be started, `f` runs here.
fn on_a_deep_stack<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    let threads = rayon::current_num_threads();
    let mut f = Some(f);
    let result = std::thread::scope(|s| {
        let spawned = std::thread::Builder::new().spawn_scoped(s, || {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .stack_size(BUILD_STACK)
                .thread_name(|i| format!("bvh-build-{i}"))
                .build()
                .ok()?;
            let f = f.take().expect("the build runs once");
            Some(pool.install(f))
        });
        spawned.ok().map(|h| h.join())
    });
    match result {
        Some(Ok(Some(r))) => r,
        Some(Err(panic)) => std::panic::resume_unwind(panic),
        _ => (f.take().expect("the build did not start"))(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::procedural;
    use caustic_math::Mat4;

    /// A torus, a tessellated sphere and an analytic sphere, scaled by
    /// `scale`, with its triangles.
    fn test_scene(scale: f32) -> (Vec<[Vec3; 3]>, [Sphere; 1]) {
        let mut mesh = procedural::torus(1.0, 0.3, 24);
        let mut s = procedural::sphere(12);
        s.transform(&Mat4::from_translation(Vec3::new(0.0, 0.0, 1.5)));
        mesh.append(&s);
        mesh.transform(&Mat4::from_scale(Vec3::splat(scale)));
        let tris: Vec<[Vec3; 3]> = (0..mesh.triangle_count()).map(|i| mesh.triangle(i)).collect();
        (tris, [Sphere { center: Vec3::new(0.5, 0.5, -1.0) * scale, radius: 0.4 * scale }])
    }

    /// `n` rays with origins in a cube of half-width `3 scale` and uniform
    /// random directions, from a fixed LCG.
    fn random_rays(n: usize, scale: f32) -> Vec<Ray> {
        let mut state = 12345u64;
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        };
        (0..n)
            .map(|_| {
                let o = Vec3::new(next(), next(), next()) * 3.0 * scale;
                let d = Vec3::new(next(), next(), next()).normalize();
                Ray::new(o, d)
            })
            .collect()
    }

    /// The build runs with as many threads as its caller's pool has, on a
    /// stack deep enough for a recursion far past a test thread's 2 MiB.
    #[test]
    fn the_build_keeps_its_callers_thread_count_on_a_deep_stack() {
        fn depth(n: u32) -> u32 {
            let pad = std::hint::black_box([n; 64]);
            if n == 0 {
                0
            } else {
                1 + depth(pad[(n % 64) as usize] - 1)
            }
        }
        for threads in [1, 3] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let (inside, deep) = pool.install(|| on_a_deep_stack(|| (rayon::current_num_threads(), depth(100_000))));
            assert_eq!(inside, threads);
            assert_eq!(deep, 100_000);
        }
    }

    #[test]
    fn bvh_agrees_with_brute_force() {
        for &backend in AccelBackend::AVAILABLE {
            for scale in [1.0f32, 1e-3, 1e3] {
                agrees_with_brute_force_at(backend, scale);
            }
        }
    }

    fn agrees_with_brute_force_at(backend: AccelBackend, scale: f32) {
        let (tris, spheres) = test_scene(scale);
        let accel = Accel::build(&tris, &spheres, backend);
        let mut hits = 0;
        for ray in random_rays(2000, scale) {
            let mut brute: Option<(u32, f32)> = None;
            for (i, t) in tris.iter().enumerate() {
                if let Some(h) = crate::triangle::intersect_triangle_ray(&ray, *t) {
                    if brute.is_none_or(|b| h.t < b.1) {
                        brute = Some((i as u32, h.t));
                    }
                }
            }
            if let Some(t) = spheres[0].intersect(&ray) {
                if brute.is_none_or(|b| t < b.1) {
                    brute = Some((tris.len() as u32, t));
                }
            }
            let got = accel.intersect(&ray);
            assert_eq!(got.map(|h| h.prim), brute.map(|b| b.0), "{backend:?} at scale {scale}");
            assert_eq!(accel.occluded(&ray), brute.is_some(), "{backend:?} at scale {scale}");
            hits += brute.is_some() as u32;
        }
        assert!(hits > 200);
    }

    /// Every backend reports the same distance and barycentrics as the
    /// native one, and the same answer for rays cut short just before and
    /// just after the hit.
    #[test]
    fn backends_agree_on_distances_and_barycentrics() {
        for scale in [1.0f32, 1e-3, 1e3] {
            let (tris, spheres) = test_scene(scale);
            let native = Accel::build(&tris, &spheres, AccelBackend::Obvhs);
            for &backend in &AccelBackend::AVAILABLE[1..] {
                let other = Accel::build(&tris, &spheres, backend);
                let mut hits = 0;
                for ray in random_rays(4000, scale) {
                    let (a, b) = (native.intersect(&ray), other.intersect(&ray));
                    assert_eq!(a.map(|h| h.prim), b.map(|h| h.prim), "{backend:?} at scale {scale}");
                    let (Some(a), Some(b)) = (a, b) else { continue };
                    hits += 1;
                    // Both compute t from the same vertices in f32 by
                    // different formulas: a few ulps of the distance, plus
                    // the rounding of the origin's coordinates.
                    let tol = 1e-5 * (a.t + 3.0 * scale);
                    assert!((a.t - b.t).abs() < tol, "{backend:?}: t {} vs {}", a.t, b.t);
                    assert!((a.b1 - b.b1).abs() < 1e-4 && (a.b2 - b.b2).abs() < 1e-4, "{backend:?}: {a:?} vs {b:?}");
                    let before = Ray::with_max(ray.o, ray.d, a.t * (1.0 - 1e-4));
                    let after = Ray::with_max(ray.o, ray.d, a.t * (1.0 + 1e-4));
                    assert_eq!(native.occluded(&before), other.occluded(&before), "{backend:?}");
                    assert!(native.occluded(&after) && other.occluded(&after), "{backend:?}");
                }
                assert!(hits > 400, "{backend:?}: {hits} hits");
            }
        }
    }

    /// A filter that refuses every third triangle and the half of every
    /// other triangle where b1 > b2: every backend finds, for intersection
    /// and occlusion alike, what brute force finds among the hits kept.
    #[test]
    fn filtered_queries_agree_with_brute_force() {
        struct Cut;
        impl HitFilter for Cut {
            fn keep(&self, prim: u32, b1: f32, b2: f32) -> bool {
                prim % 3 != 0 && b1 <= b2
            }
        }
        let (tris, spheres) = test_scene(1.0);
        for &backend in AccelBackend::AVAILABLE {
            let accel = Accel::build(&tris, &spheres, backend);
            let (mut hits, mut cut) = (0, 0);
            for ray in random_rays(3000, 1.0) {
                let mut brute: Option<(u32, f32)> = None;
                let mut any = false;
                for (i, t) in tris.iter().enumerate() {
                    if let Some(h) = crate::triangle::intersect_triangle_ray(&ray, *t) {
                        any = true;
                        if Cut.keep(i as u32, h.b1, h.b2) && brute.is_none_or(|b| h.t < b.1) {
                            brute = Some((i as u32, h.t));
                        }
                    }
                }
                if let Some(t) = spheres[0].intersect(&ray) {
                    if brute.is_none_or(|b| t < b.1) {
                        brute = Some((tris.len() as u32, t));
                    }
                }
                let got = accel.intersect_filtered(&ray, &Cut);
                assert_eq!(got.map(|h| h.prim), brute.map(|b| b.0), "{backend:?}");
                assert_eq!(accel.occluded_filtered(&ray, &Cut), brute.is_some(), "{backend:?}");
                hits += brute.is_some() as u32;
                cut += (any && brute.is_none()) as u32;
            }
            assert!(hits > 100 && cut > 20, "{backend:?}: {hits} hits, {cut} rays through cut triangles only");
        }
    }

    #[test]
    fn names_parse_back() {
        for &backend in AccelBackend::AVAILABLE {
            assert_eq!(backend.name().parse::<AccelBackend>(), Ok(backend));
        }
        let embree = "embree".parse::<AccelBackend>();
        assert_eq!(embree.is_ok(), cfg!(feature = "embree"), "{embree:?}");
    }

    #[test]
    fn hits_much_nearer_than_the_traversal_epsilon_are_found() {
        // A floor two metres wide and rays starting a few micrometres above
        // it, as at the contact of a sphere resting on it.
        let mut floor = procedural::quad();
        floor.append(&{
            let mut q = procedural::quad();
            q.transform(&Mat4::from_translation(Vec3::new(0.0, 0.0, 1.0)));
            q
        });
        let tris: Vec<[Vec3; 3]> = (0..floor.triangle_count()).map(|i| floor.triangle(i)).collect();
        for &backend in AccelBackend::AVAILABLE {
            let accel = Accel::build(&tris, &[], backend);
            for h in [0.5f32, 1e-3, 1e-5, 1e-6] {
                // -Vec3::Z has negative zeros in x and y, the case obvhs inverts wrongly.
                let ray = Ray::new(Vec3::new(0.3, 0.2, h), -Vec3::Z);
                let hit = accel.intersect(&ray).unwrap_or_else(|| panic!("{backend:?} missed the floor {h} below"));
                assert!((hit.t - h).abs() < 1e-3 * h);
                assert!(accel.occluded(&ray));
            }
        }
    }

    #[test]
    fn empty_scene_never_hits() {
        for &backend in AccelBackend::AVAILABLE {
            let accel = Accel::build(&[], &[], backend);
            assert!(accel.intersect(&Ray::new(Vec3::ZERO, Vec3::Z)).is_none());
            assert!(!accel.occluded(&Ray::new(Vec3::ZERO, Vec3::Z)));
        }
    }
}
