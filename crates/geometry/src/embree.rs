//! Embree 4 as a triangle backend of [`crate::Accel`], compiled with the
//! `embree` feature only.
//!
//! The module calls Embree's C API through the embree4-sys bindings and owns
//! the device and scene handles itself. The higher-level embree4-rs 0.0.16
//! builds scenes and answers closest hits, but keeps the scene handle
//! private (its `Scene` has no accessor and its `Device` handle is
//! crate-private) and has no occlusion query, so `rtcOccluded1` could not be
//! called on a scene it built; a second scene only for occlusion would double
//! the build time and the memory.
//!
//! Embree's queries take `tnear = 0`: the renderer's error-bounded ray
//! origins already keep a ray off the surface it leaves, as they do for the
//! obvhs backend. Embree has no absolute epsilon in its traversal, so unlike
//! obvhs it needs no rescaled space for tiny or huge scenes. The scene is
//! built with `RTC_SCENE_FLAG_ROBUST`, which keeps Embree from the faster but
//! less accurate box and triangle tests, so that the two backends agree on
//! grazing rays and edges.
//!
//! An any-hit filter (alpha-masked surfaces) is passed with each query in
//! its arguments (`RTC_SCENE_FLAG_FILTER_FUNCTION_IN_ARGUMENTS`), through a
//! query context that carries the caller's closure; queries without one pass
//! no arguments and pay nothing for it.

// Calling a C library is unsafe by nature. This module is the one place in
// the workspace allowed to do it, besides the CLI's one call of mallopt; each unsafe block says what it relies on.
#![allow(unsafe_code)]

use caustic_math::Vec3;
use embree4_sys as sys;
use std::ptr;

/// An Embree device and a committed scene holding one triangle mesh, whose
/// primitive ids are the indices of the triangles given to [`Self::build`].
pub(crate) struct EmbreeBvh {
    device: sys::RTCDevice,
    scene: sys::RTCScene,
}

// SAFETY: a committed scene is not modified again, and Embree documents ray
// queries on a committed scene as thread-safe. The handles are released only
// in `Drop`, which has exclusive access.
unsafe impl Send for EmbreeBvh {}
unsafe impl Sync for EmbreeBvh {}

/// `RTCRayHit` with room after it. The bindings describe the 4.2 headers
/// they ship, whose `RTCHit` ends with `instID`; Embree 4.3 and later, when
/// built with instance arrays or more instance levels, write `instPrimID` or
/// further `instID`s after it, past the end of the 4.2 struct. The leading fields are the same
/// in every 4.x, so the spare words only have to absorb the trailing ones.
#[repr(C, align(16))]
struct RayHit {
    inner: sys::RTCRayHit,
    _spare: [u32; 16],
}

impl EmbreeBvh {
    /// Builds the scene over a triangle soup. Panics if Embree cannot create
    /// a device or build the scene, which happens only if the library is
    /// broken or the machine lacks SSE2.
    pub(crate) fn build(triangles: &[[Vec3; 3]]) -> Self {
        let n = triangles.len();
        // SAFETY: every handle is checked for null before use; the buffers
        // Embree returns hold `3 n` vertices and `n` index triples of the
        // formats requested, and are written only within those bounds.
        unsafe {
            let device = sys::rtcNewDevice(ptr::null());
            if device.is_null() {
                panic!("Embree could not create a device: {:?}", sys::rtcGetDeviceError(ptr::null_mut()));
            }
            let major = sys::rtcGetDeviceProperty(device, sys::RTCDeviceProperty::VERSION_MAJOR);
            assert_eq!(major, 4, "the Embree library is version {major}, not 4");
            let scene = sys::rtcNewScene(device);
            assert!(!scene.is_null(), "Embree could not create a scene: {:?}", sys::rtcGetDeviceError(device));
            sys::rtcSetSceneFlags(scene, sys::RTCSceneFlags::ROBUST | sys::RTCSceneFlags::FILTER_FUNCTION_IN_ARGUMENTS);
            sys::rtcSetSceneBuildQuality(scene, sys::RTCBuildQuality::MEDIUM);
            if n > 0 {
                let geometry = sys::rtcNewGeometry(device, sys::RTCGeometryType::TRIANGLE);
                assert!(!geometry.is_null(), "Embree could not create a mesh: {:?}", sys::rtcGetDeviceError(device));
                let vertices = sys::rtcSetNewGeometryBuffer(
                    geometry,
                    sys::RTCBufferType::VERTEX,
                    0,
                    sys::RTCFormat::FLOAT3,
                    3 * size_of::<f32>(),
                    3 * n,
                ) as *mut [f32; 3];
                let indices = sys::rtcSetNewGeometryBuffer(
                    geometry,
                    sys::RTCBufferType::INDEX,
                    0,
                    sys::RTCFormat::UINT3,
                    3 * size_of::<u32>(),
                    n,
                ) as *mut [u32; 3];
                assert!(
                    !vertices.is_null() && !indices.is_null(),
                    "Embree could not allocate the mesh of {n} triangles: {:?}",
                    sys::rtcGetDeviceError(device)
                );
                let vertices = std::slice::from_raw_parts_mut(vertices, 3 * n);
                let indices = std::slice::from_raw_parts_mut(indices, n);
                for (i, t) in triangles.iter().enumerate() {
                    for k in 0..3 {
                        vertices[3 * i + k] = t[k].to_array();
                    }
                    let first = 3 * i as u32;
                    indices[i] = [first, first + 1, first + 2];
                }
                sys::rtcCommitGeometry(geometry);
                sys::rtcAttachGeometry(scene, geometry);
                // The scene holds its own reference.
                sys::rtcReleaseGeometry(geometry);
            }
            sys::rtcCommitScene(scene);
            let error = sys::rtcGetDeviceError(device);
            assert_eq!(error, sys::RTCError::NONE, "Embree could not build the scene of {n} triangles");
            Self { device, scene }
        }
    }

    /// The closest triangle along `o + t d` with `0 < t < t_max` that
    /// `keep(prim, b1, b2)` accepts (every one without a filter): its id,
    /// distance and barycentrics `(b1, b2)`, the weights of its second and
    /// third vertices, which is what Embree's `(u, v)` are.
    #[inline]
    pub(crate) fn intersect(
        &self,
        o: Vec3,
        d: Vec3,
        t_max: f32,
        keep: Option<&dyn Fn(u32, f32, f32) -> bool>,
    ) -> Option<(u32, f32, f32, f32)> {
        let ray = query_ray(o, d, t_max)?;
        let mut rh = RayHit { inner: sys::RTCRayHit { ray, hit: sys::RTCHit::default() }, _spare: [0; 16] };
        match keep {
            // SAFETY: the scene is committed; `rh` is 16-byte aligned and large
            // enough for the hit record of any Embree 4 (see `RayHit`).
            None => unsafe { sys::rtcIntersect1(self.scene, &mut rh.inner, ptr::null_mut()) },
            Some(keep) => {
                let mut context = FilterContext { base: query_context(), keep };
                let mut args = sys::RTCIntersectArguments {
                    flags: sys::RTCRayQueryFlags::INVOKE_ARGUMENT_FILTER,
                    feature_mask: sys::RTCFeatureFlags::RTC_FEATURE_FLAG_ALL,
                    context: &mut context.base,
                    filter: Some(any_hit_filter),
                    intersect: None,
                };
                // SAFETY: as above; `context` outlives the call and starts
                // with the `RTCRayQueryContext` Embree hands to the filter.
                unsafe { sys::rtcIntersect1(self.scene, &mut rh.inner, &mut args) }
            }
        }
        let h = rh.inner.hit;
        (h.geomID != sys::RTC_INVALID_GEOMETRY_ID).then_some((h.primID, rh.inner.ray.tfar, h.u, h.v))
    }

    /// True when a triangle that `keep` accepts (any, without a filter) lies
    /// along `o + t d` with `0 < t < t_max`.
    #[inline]
    pub(crate) fn occluded(&self, o: Vec3, d: Vec3, t_max: f32, keep: Option<&dyn Fn(u32, f32, f32) -> bool>) -> bool {
        let Some(mut ray) = query_ray(o, d, t_max) else { return false };
        match keep {
            // SAFETY: the scene is committed and `ray` is a valid, aligned
            // RTCRay, which `rtcOccluded1` only writes `tfar` of.
            None => unsafe { sys::rtcOccluded1(self.scene, &mut ray, ptr::null_mut()) },
            Some(keep) => {
                let mut context = FilterContext { base: query_context(), keep };
                let mut args = sys::RTCOccludedArguments {
                    flags: sys::RTCRayQueryFlags::INVOKE_ARGUMENT_FILTER,
                    feature_mask: sys::RTCFeatureFlags::RTC_FEATURE_FLAG_ALL,
                    context: &mut context.base,
                    filter: Some(any_hit_filter),
                    occluded: None,
                };
                // SAFETY: as above, with `context` as in `intersect`.
                unsafe { sys::rtcOccluded1(self.scene, &mut ray, &mut args) }
            }
        }
        ray.tfar == f32::NEG_INFINITY
    }
}

/// A query context that carries the any-hit filter to [`any_hit_filter`].
/// Embree passes the pointer it was given back to the filter, so the
/// closure can ride behind the context it expects.
#[repr(C)]
struct FilterContext<'a> {
    base: sys::RTCRayQueryContext,
    keep: &'a dyn Fn(u32, f32, f32) -> bool,
}

/// What `rtcInitRayQueryContext`, an inline function of the C header, sets.
fn query_context() -> sys::RTCRayQueryContext {
    sys::RTCRayQueryContext { instID: [sys::RTC_INVALID_GEOMETRY_ID] }
}

/// Embree's argument filter: refuses each candidate hit that the context's
/// closure does not keep, by clearing its `valid` flag.
unsafe extern "C" fn any_hit_filter(args: *const sys::RTCFilterFunctionNArguments) {
    // SAFETY: Embree passes `N` valid flags and an `RTCHitN` of `N` hits in
    // its structure-of-arrays layout (Ng_x, Ng_y, Ng_z, u, v, primID, ... each
    // `N` wide), and the context it was given, which is a `FilterContext`.
    unsafe {
        let a = &*args;
        let context = &*(a.context as *const FilterContext);
        let n = a.N as usize;
        let hit = a.hit as *const f32;
        for i in 0..n {
            let valid = a.valid.add(i);
            if *valid == 0 {
                continue;
            }
            let (u, v) = (*hit.add(3 * n + i), *hit.add(4 * n + i));
            let prim = *(hit as *const u32).add(5 * n + i);
            if !(context.keep)(prim, u, v) {
                *valid = 0;
            }
        }
    }
}

impl Drop for EmbreeBvh {
    fn drop(&mut self) {
        // SAFETY: both handles were created in `build` and are released once.
        unsafe {
            sys::rtcReleaseScene(self.scene);
            sys::rtcReleaseDevice(self.device);
        }
    }
}

/// The query ray for hits with `0 < t < t_max`. Embree accepts
/// `tnear < t <= tfar`, so `tfar` is the largest float below `t_max`; a
/// non-positive `t_max` admits no hit at all.
#[inline]
fn query_ray(o: Vec3, d: Vec3, t_max: f32) -> Option<sys::RTCRay> {
    // NaN and non-positive t_max are both rejected here.
    if t_max.is_nan() || t_max <= 0.0 {
        return None;
    }
    let tfar = f32::from_bits(t_max.to_bits() - 1);
    Some(sys::RTCRay {
        org_x: o.x,
        org_y: o.y,
        org_z: o.z,
        tnear: 0.0,
        dir_x: d.x,
        dir_y: d.y,
        dir_z: d.z,
        time: 0.0,
        tfar,
        mask: u32::MAX,
        id: 0,
        flags: 0,
    })
}
