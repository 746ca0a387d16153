//! A checkpoint continues only the render it was written by: other options that decide the image, or another
//! scene, are refused before any pass, and the same options continue to the uninterrupted image.

use caustic_render::{
    render, Checkpoint, CheckpointSettings, Integrator, PhotonMappingSettings, RenderOptions, Silent,
};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

fn options(passes: u64) -> RenderOptions {
    RenderOptions {
        integrator: Integrator::Ppm,
        passes: Some(passes),
        seed: 3,
        photon_mapping: PhotonMappingSettings { spp: 1, photons_per_pass: 5_000, ..Default::default() },
        scene_id: "the default scene".into(),
        ..Default::default()
    }
}

#[test]
fn a_checkpoint_refuses_other_options_and_scenes_and_continues_its_own() {
    let mut scene = caustic_scene::load_default(&Default::default()).unwrap();
    scene.camera.width = 20;
    scene.camera.height = 12;
    let path = std::env::temp_dir().join(format!("caustic-library-{}.ckpt", std::process::id()));
    let first = RenderOptions {
        checkpoint: Some(CheckpointSettings { path: path.clone(), every_seconds: 1e9, context: "test".into() }),
        ..options(2)
    };
    render(&scene, &first, &mut Silent, &AtomicBool::new(false)).unwrap();
    let ck = Arc::new(Checkpoint::read(&path).unwrap());
    assert_eq!(ck.header.context, "test");
    assert_eq!(ck.header.progress.passes, 2);
    let resume = |o: RenderOptions| {
        render(&scene, &RenderOptions { resume: Some(ck.clone()), ..o }, &mut Silent, &AtomicBool::new(false))
    };
    for (what, o) in [
        ("seed", RenderOptions { seed: 4, ..options(4) }),
        (
            "alpha",
            RenderOptions {
                photon_mapping: PhotonMappingSettings { alpha: 0.5, ..options(4).photon_mapping },
                ..options(4)
            },
        ),
        ("integrator", RenderOptions { integrator: Integrator::Pppm, ..options(4) }),
        ("error estimate", RenderOptions { error_estimate: true, ..options(4) }),
    ] {
        let e = resume(o).expect_err(what);
        assert!(e.contains("other options"), "{what}: {e}");
    }
    let e = resume(RenderOptions { scene_id: "another scene".into(), ..options(4) }).unwrap_err();
    assert!(e.contains("another scene"), "{e}");
    // The thread count is not an option of the image.
    let continued = resume(RenderOptions { threads: 1, ..options(4) }).unwrap();
    let whole = render(&scene, &options(4), &mut Silent, &AtomicBool::new(false)).unwrap();
    assert_eq!(continued.image.pixels, whole.image.pixels);
    assert_eq!(continued.stats.passes, 4);
    assert_eq!(continued.stats.photons_emitted, whole.stats.photons_emitted);
    let _ = std::fs::remove_file(&path);
}
