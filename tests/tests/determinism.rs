//! The same seed and options give a bit-identical EXR at one and two threads,
//! on every reference scene in `scenes/*/scene.toml` (found at run time, so
//! scenes added there are covered without touching this file), for ppm,
//! pppm, pm, pt, bdpt, vcm and mlt. The comparison is on the bytes `caustic_render::output` writes.

use caustic_render::{output, render, Integrator, PhotonMappingSettings, RenderOptions, Silent};
use caustic_scene::LoadOptions;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// Every `scenes/<name>/scene.toml`, sorted.
fn reference_scenes() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes");
    let mut out: Vec<PathBuf> = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().path().join("scene.toml"))
        .filter(|p| p.is_file())
        .collect();
    out.sort();
    out
}

/// The EXR bytes of a small render of `scene` on `threads` threads.
fn exr_bytes(scene: &caustic_scene::Scene, integrator: Integrator, threads: usize, path: &Path) -> Vec<u8> {
    let options = RenderOptions {
        integrator,
        passes: Some(2),
        seed: 11,
        threads,
        photon_mapping: PhotonMappingSettings {
            spp: 1,
            photons_per_pass: 6_000,
            pm_photons: 12_000,
            ..Default::default()
        },
        ..Default::default()
    };
    let out = render(scene, &options, &mut Silent, &AtomicBool::new(false)).expect("render");
    output::write_exr(path, &out.image).expect("write");
    std::fs::read(path).expect("read back")
}

#[test]
fn every_reference_scene_renders_bit_identically_at_one_and_two_threads() {
    // Budget per scene and integrator: 2 passes of 6000 photons (pt: 2
    // samples per pixel) at about 24 x 18 pixels, twice.
    let scenes = reference_scenes();
    assert!(scenes.len() >= 4, "found only {scenes:?}");
    let dir = std::env::temp_dir().join(format!("caustic-determinism-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for path in &scenes {
        let mut scene = caustic_scene::load(path, &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        let c = &mut scene.camera;
        let width = 24u32;
        c.height = ((width as f32 * c.height as f32 / c.width as f32).round() as u32).max(1);
        c.width = width;
        for integrator in [
            Integrator::Ppm,
            Integrator::Pppm,
            Integrator::Pm,
            Integrator::Pt,
            Integrator::Bdpt,
            Integrator::Vcm,
            Integrator::Mlt,
        ] {
            let one = exr_bytes(&scene, integrator, 1, &dir.join("one.exr"));
            let two = exr_bytes(&scene, integrator, 2, &dir.join("two.exr"));
            assert!(!one.is_empty());
            assert!(one == two, "{}: {integrator:?} differs between 1 and 2 threads", path.display());
            // The image is not trivially black: something was rendered. A
            // path tracer may legitimately find no light at this budget where
            // every light sits inside glass (glass-lamp, lens-light), so only
            // the photon-mapping images are held to it.
            let img = output::read_exr(&dir.join("one.exr")).unwrap();
            if integrator != Integrator::Pt {
                assert!(img.pixels.iter().any(|p| p.average() > 0.0), "{}: {integrator:?} black", path.display());
            }
            // Finite, but not necessarily non-negative: spectral transport (the
            // prism) estimates sRGB one wavelength at a time, and one wavelength
            // lies outside the sRGB gamut.
            assert!(img.pixels.iter().all(|p| p.is_finite()), "{}: {integrator:?} non-finite", path.display());
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The bits of every array of `p`, for an exact comparison (`==` on floats would take -0 for +0).
fn point_bits(p: &caustic_tracer::MeasurementPoints) -> Vec<Vec<u32>> {
    let v3 = |v: &[caustic_math::Vec3]| v.iter().flat_map(|x| x.to_array().map(f32::to_bits)).collect::<Vec<u32>>();
    let rgb = |v: &[caustic_math::Rgb]| v.iter().flat_map(|c| [c.r, c.g, c.b].map(f32::to_bits)).collect::<Vec<u32>>();
    vec![
        v3(&p.position),
        v3(&p.normal),
        rgb(&p.weight),
        rgb(&p.f),
        p.pixel.clone(),
        p.sample.iter().map(|&s| u32::from(s)).collect(),
        p.footprint.iter().map(|x| x.to_bits()).collect(),
        rgb(&p.direct),
        rgb(&p.sample_direct),
        p.member_range.iter().flat_map(|&(a, b)| [a, b]).collect(),
        p.members.iter().flat_map(|(s, w)| [u32::from(*s), w.r.to_bits(), w.g.to_bits(), w.b.to_bits()]).collect(),
    ]
}

#[test]
fn the_eye_pass_traced_first_samples_first_is_the_eye_pass() {
    // Every reference scene at 40 pixels across, with merged and unmerged samples, with and without each sample's
    // emission kept: the first samples traced ahead of the others (for a preview) change nothing, bit for bit.
    for path in &reference_scenes() {
        let mut scene = caustic_scene::load(path, &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        let c = &mut scene.camera;
        let width = 40u32;
        c.height = ((width as f32 * c.height as f32 / c.width as f32).round() as u32).max(1);
        c.width = width;
        for (spp, merge_samples, keep_sample_direct) in
            [(4, true, true), (3, false, true), (2, true, false), (1, true, true)]
        {
            let s = caustic_tracer::EyeSettings { spp, max_depth: 12, seed: 5, keep_sample_direct, merge_samples };
            let (whole, whole_stats) = caustic_tracer::trace_measurement_points(&scene, &s);
            let first = caustic_tracer::trace_first_samples(&scene, &s);
            let preview = first.points();
            let (staged, staged_stats) = first.finish(&scene);
            let what = format!("{}, {spp} spp, merged {merge_samples}, kept {keep_sample_direct}", path.display());
            assert!(point_bits(&whole) == point_bits(&staged), "{what}: the points differ");
            assert_eq!(whole_stats.camera_paths, staged_stats.camera_paths, "{what}");
            assert_eq!(whole_stats.nonfinite, staged_stats.nonfinite, "{what}");
            assert_eq!(whole_stats.dropped_branches, staged_stats.dropped_branches, "{what}");
            // The preview's points are the first sample's, one per pixel and path branch, none of another sample.
            assert!(preview.sample.iter().all(|&k| k == 0), "{what}");
            assert_eq!(preview.direct.len(), (scene.camera.width * scene.camera.height) as usize, "{what}");
            let firsts = if merge_samples { None } else { Some(whole.sample.iter().filter(|&&k| k == 0).count()) };
            if let Some(n) = firsts {
                assert_eq!(preview.position.len(), n, "{what}");
            }
        }
    }
}
