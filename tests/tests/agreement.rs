//! ppm, sppm and pppm against the unbiased path tracer on a Cornell box
//! with an area light and a glass sphere, a scene path tracing renders
//! well, sppm against ppm, and bidirectional path tracing against the path tracer.

use caustic_render::{Image, Integrator, PhotonMappingSettings, RenderOptions, Silent};
use caustic_scene::LoadOptions;
use std::path::Path;
use std::sync::atomic::AtomicBool;

fn cornell(resolution: u32) -> caustic_scene::Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/cornell-area/scene.toml");
    let mut s = caustic_scene::load(&path, &LoadOptions::default()).unwrap();
    s.camera.width = resolution;
    s.camera.height = resolution;
    s
}

fn run(scene: &caustic_scene::Scene, integrator: Integrator, passes: u64, seed: u64) -> caustic_render::RenderOutput {
    let options = RenderOptions {
        integrator,
        passes: Some(passes),
        seed,
        photon_mapping: PhotonMappingSettings { spp: 4, photons_per_pass: 200_000, ..Default::default() },
        ..Default::default()
    };
    caustic_render::render(scene, &options, &mut Silent, &AtomicBool::new(false)).unwrap()
}

fn block_mean(img: &Image, bx: u32, by: u32, b: u32) -> f64 {
    let mut s = 0.0;
    for y in by * b..(by + 1) * b {
        for x in bx * b..(bx + 1) * b {
            s += img.get(x, y).average() as f64;
        }
    }
    s / (b * b) as f64
}

#[test]
fn ppm_sppm_and_pppm_agree_with_the_path_tracer_and_sppm_with_ppm() {
    const RES: u32 = 48;
    const B: u32 = 8;
    let scene = cornell(RES);
    // Two independent path-traced images give the path tracer's per-pixel
    // variance, var = mean((A - B)^2) / 2 pooled over a block; the block mean
    // of their average then has variance var / (2 n). Pixels of a path
    // tracer are independent, so this estimate is sound.
    let a = run(&scene, Integrator::Pt, 256, 1).image;
    let b = run(&scene, Integrator::Pt, 256, 2).image;
    let ppm = run(&scene, Integrator::Ppm, 60, 3);
    let pppm = run(&scene, Integrator::Pppm, 60, 4);
    let sppm = run(&scene, Integrator::Sppm, 60, 5);
    let n_ppm = ppm.stats.extra["mean_photon_count"].as_f64().unwrap();
    let n_sppm = sppm.stats.extra["mean_photon_count"].as_f64().unwrap();
    let blocks = RES / B;
    let mut worst = (0.0f64, 0, 0);
    for by in 0..blocks {
        for bx in 0..blocks {
            let n = (B * B) as f64;
            let mut d2 = 0.0;
            for y in by * B..(by + 1) * B {
                for x in bx * B..(bx + 1) * B {
                    d2 += (a.get(x, y).average() as f64 - b.get(x, y).average() as f64).powi(2);
                }
            }
            let var_pixel = d2 / n / 2.0;
            let pt_mean = 0.5 * (block_mean(&a, bx, by, B) + block_mean(&b, bx, by, B));
            let sigma_pt = (var_pixel / (2.0 * n)).sqrt();
            // The photon-mapping estimates share photons between nearby
            // points, so their block mean is bounded by the per-point
            // relative deviation 1/sqrt(N) taken as fully correlated.
            let sigma_pm = pt_mean / n_ppm.sqrt();
            let sigma_sppm = pt_mean / n_sppm.sqrt();
            for (name, img, sigma) in
                [("ppm", &ppm.image, sigma_pm), ("pppm", &pppm.image, sigma_pm), ("sppm", &sppm.image, sigma_sppm)]
            {
                let m = block_mean(img, bx, by, B);
                let z = (m - pt_mean).abs() / (sigma_pt * sigma_pt + sigma * sigma).sqrt();
                eprintln!("{name} block ({bx}, {by}): {m:.4} vs pt {pt_mean:.4} (sigma pt {sigma_pt:.4}, pm {sigma_pm:.4}) z {z:.2}");
                if z > worst.0 {
                    worst = (z, bx, by);
                }
            }
            // sppm against ppm directly: independent renders, each with its
            // own bound.
            let (m_sppm, m_ppm) = (block_mean(&sppm.image, bx, by, B), block_mean(&ppm.image, bx, by, B));
            let z = (m_sppm - m_ppm).abs() / (sigma_pm * sigma_pm + sigma_sppm * sigma_sppm).sqrt();
            eprintln!("sppm vs ppm block ({bx}, {by}): {m_sppm:.4} vs {m_ppm:.4} z {z:.2}");
            if z > worst.0 {
                worst = (z, bx, by);
            }
        }
    }
    assert!(worst.0 < 5.0, "block ({}, {}) differs by {:.1} standard deviations", worst.1, worst.2, worst.0);
}

#[test]
fn bdpt_agrees_with_the_path_tracer() {
    // Both are unbiased: per block of 8 x 8 pixels, the mean of 16 independent bdpt renders and of 16 pt renders,
    // each with the standard error from the spread of its renders, must agree within 4.5 combined errors.
    // With a thin lens too, focused in front of the back wall, so that light tracing reaches the film through
    // points of the lens.
    const RES: u32 = 32;
    let pinhole = cornell(RES);
    let mut lens = cornell(RES);
    lens.camera.aperture_radius = 0.08;
    lens.camera.focus_distance *= 0.7;
    for (name, scene) in [("pinhole", &pinhole), ("thin lens", &lens)] {
        let pt = caustic_tests::block_means_over_renders(scene, Integrator::Pt, 16, 16, 1000, 8);
        let bdpt = caustic_tests::block_means_over_renders(scene, Integrator::Bdpt, 16, 4, 2000, 8);
        for (i, (a, b)) in pt.iter().zip(&bdpt).enumerate() {
            let z = (a.0 - b.0).abs() / (a.1 * a.1 + b.1 * b.1).sqrt();
            assert!(z < 4.5, "{name}: block {i}: pt {} +- {}, bdpt {} +- {} (z {z:.2})", a.0, a.1, b.0, b.1);
        }
    }
}

/// The mean and its standard error of a value over independent renders.
fn mean_and_error(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, (var / n).sqrt())
}

#[test]
fn mlt_agrees_with_the_path_tracer() {
    // Metropolis is consistent, not unbiased: its chains start from the bootstrap's resampled states (so in their
    // stationary distribution) and its image is scaled by the normalisation, a mean of luminances over uniform
    // states, whose error moves the whole image at once. So both are checked: per block of 8 x 8 pixels, the mean
    // of 16 independent renders against pt's within 4.5 combined standard errors (as for bdpt), and the image's
    // mean luminance, which the blocks' noise would hide, in the same way.
    let scene = cornell(32);
    let renders = |integrator, passes, seed: u64| -> Vec<Image> {
        (0..16).map(|k| run(&scene, integrator, passes, seed + k).image).collect()
    };
    let (pt, mlt) = (renders(Integrator::Pt, 16, 1000), renders(Integrator::Mlt, 256, 5000));
    let total = |images: &[Image]| {
        let v: Vec<f64> = images
            .iter()
            .map(|img| img.pixels.iter().map(|p| p.luminance() as f64).sum::<f64>() / img.pixels.len() as f64)
            .collect();
        mean_and_error(&v)
    };
    let (a, b) = (total(&pt), total(&mlt));
    let z = (a.0 - b.0).abs() / (a.1 * a.1 + b.1 * b.1).sqrt();
    assert!(z < 4.5, "mean luminance: pt {} +- {}, mlt {} +- {} (z {z:.2})", a.0, a.1, b.0, b.1);
    for by in 0..4 {
        for bx in 0..4 {
            let block = |images: &[Image]| {
                mean_and_error(&images.iter().map(|img| block_mean(img, bx, by, 8)).collect::<Vec<_>>())
            };
            let (a, b) = (block(&pt), block(&mlt));
            let z = (a.0 - b.0).abs() / (a.1 * a.1 + b.1 * b.1).sqrt();
            assert!(z < 4.5, "block ({bx}, {by}): pt {} +- {}, mlt {} +- {} (z {z:.2})", a.0, a.1, b.0, b.1);
        }
    }
}

#[test]
fn bdpt_and_mlt_render_the_image_seen_in_a_mirror() {
    // cornell-area with its glass ball made a mirror, seen large (a 0.55 radius ball): the camera sees the lit
    // room in the ball through a delta bounce, which no connection can reach at the ball; bdpt and mlt must find
    // it through the vertices beyond, and agree with pt on every block, the ball's among them.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/cornell-area/scene.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("type = \"dielectric\"\nior = 1.5", "type = \"mirror\"")
        .replace("scale = 0.4\n", "scale = 0.55\n");
    let mut scene =
        caustic_scene::load_toml_str(&text, &path, path.parent().unwrap(), &LoadOptions::default()).unwrap();
    (scene.camera.width, scene.camera.height) = (32, 32);
    let pt = caustic_tests::block_means_over_renders(&scene, Integrator::Pt, 16, 16, 7000, 8);
    let bdpt = caustic_tests::block_means_over_renders(&scene, Integrator::Bdpt, 16, 4, 8000, 8);
    let mlt = caustic_tests::block_means_over_renders(&scene, Integrator::Mlt, 16, 64, 9000, 8);
    // The ball covers the blocks at the image's centre-right; they must be lit (the mirror image), not black.
    assert!(pt[2 * 4 + 2].0 > 0.05, "the mirror ball's block is dark in pt: {:?}", pt[2 * 4 + 2]);
    for (name, got) in [("bdpt", &bdpt), ("mlt", &mlt)] {
        for (i, (a, b)) in pt.iter().zip(got).enumerate() {
            let z = (a.0 - b.0).abs() / (a.1 * a.1 + b.1 * b.1).sqrt();
            assert!(z < 4.5, "{name}: block {i}: pt {} +- {}, {name} {} +- {} (z {z:.2})", a.0, a.1, b.0, b.1);
        }
    }
}

/// Per block of 8 x 8 pixels, the mean over 16 renders of the sum of the images that `options` gives for each
/// seed, with its standard error from the spread of the renders.
fn summed_blocks(scene: &caustic_scene::Scene, options: impl Fn(u64) -> Vec<RenderOptions>) -> Vec<(f64, f64)> {
    const B: u32 = 8;
    let (bw, bh) = (scene.camera.width / B, scene.camera.height / B);
    let per_render: Vec<Vec<f64>> = (0..16u64)
        .map(|k| {
            let images: Vec<Image> = options(500 + k)
                .iter()
                .map(|o| caustic_render::render(scene, o, &mut Silent, &AtomicBool::new(false)).unwrap().image)
                .collect();
            let mut blocks = Vec::new();
            for by in 0..bh {
                for bx in 0..bw {
                    blocks.push(images.iter().map(|img| block_mean(img, bx, by, B)).sum::<f64>());
                }
            }
            blocks
        })
        .collect();
    (0..(bw * bh) as usize)
        .map(|i| {
            let mean = per_render.iter().map(|r| r[i]).sum::<f64>() / 16.0;
            let var = per_render.iter().map(|r| (r[i] - mean).powi(2)).sum::<f64>() / 15.0;
            (mean, (var / 16.0).sqrt())
        })
        .collect()
}

#[test]
fn every_bdpt_strategy_alone_estimates_the_paths_of_its_length() {
    // The standard check of a bidirectional path tracer: for paths of k segments, each strategy (s, t) with
    // s + t - 1 = k, unweighted, is an estimator of every such path on its own, so each must agree with the sum
    // of all of them MIS-weighted. The glass sphere is made diffuse, since a strategy cannot sample a path
    // through a delta vertex at its connection, and the test would then compare different sets of paths.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/cornell-area/scene.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("type = \"dielectric\"\nior = 1.5", "type = \"diffuse\"\nreflectance = 0.5");
    let mut scene =
        caustic_scene::load_toml_str(&text, &path, path.parent().unwrap(), &LoadOptions::default()).unwrap();
    (scene.camera.width, scene.camera.height) = (24, 24);
    let strategy = |s: u32, t: u32, weighted: bool, seed: u64| RenderOptions {
        integrator: Integrator::Bdpt,
        passes: Some(8),
        seed,
        bdpt_strategy: Some(caustic_render::BdptStrategy { s, t, weighted }),
        ..Default::default()
    };
    for k in [2u32, 3] {
        let all = summed_blocks(&scene, |seed| (0..=k).map(|s| strategy(s, k + 1 - s, true, seed)).collect());
        assert!(all.iter().all(|b| b.0 > 0.0), "no paths of length {k}");
        for s in 0..=k {
            let alone = summed_blocks(&scene, |seed| vec![strategy(s, k + 1 - s, false, seed)]);
            for (i, (a, b)) in all.iter().zip(&alone).enumerate() {
                let z = (a.0 - b.0).abs() / (a.1 * a.1 + b.1 * b.1).sqrt();
                assert!(
                    z < 5.0,
                    "k {k}, strategy ({s}, {}), block {i}: all {} +- {}, alone {} +- {} (z {z:.2})",
                    k + 1 - s,
                    a.0,
                    a.1,
                    b.0,
                    b.1
                );
            }
        }
    }
}

#[test]
fn vcm_agrees_with_bdpt_where_both_converge() {
    // On cornell-area bdpt converges (its error at 60 s is 0.0019, `docs/convergence.md`); vcm adds merging,
    // whose bias at this radius is below the noise of this budget. Tolerance as for bdpt against pt.
    let scene = cornell(32);
    let bdpt = caustic_tests::block_means_over_renders(&scene, Integrator::Bdpt, 16, 4, 3000, 8);
    let vcm = caustic_tests::block_means_over_renders(&scene, Integrator::Vcm, 16, 4, 4000, 8);
    for (i, (a, b)) in bdpt.iter().zip(&vcm).enumerate() {
        let z = (a.0 - b.0).abs() / (a.1 * a.1 + b.1 * b.1).sqrt();
        assert!(z < 4.5, "block {i}: bdpt {} +- {}, vcm {} +- {} (z {z:.2})", a.0, a.1, b.0, b.1);
    }
}

#[test]
fn vcm_renders_the_floor_seen_through_the_slab_that_bdpt_cannot() {
    // slab-caustic's floor under the slab, seen through it, is lit only by L S S D S S E paths: bdpt renders it
    // black, and vcm's merging at the floor finds it. Its mean over a patch of that floor must match the scene's
    // reference (a long ppm render) within the spread of 16 renders, with the reference's own noise.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/slab-caustic/scene.toml");
    let scene = caustic_scene::load(&path, &LoadOptions::default()).unwrap();
    let reference = caustic_render::output::read_exr(&path.with_file_name("reference.exr")).unwrap();
    let patch = |img: &Image| {
        let mut s = 0.0;
        for y in 80..140 {
            for x in 60..120 {
                s += img.get(x, y).average() as f64;
            }
        }
        s / 3600.0
    };
    let want = patch(&reference);
    let means: Vec<f64> = (0..16).map(|k| patch(&run(&scene, Integrator::Vcm, 2, 6000 + k).image)).collect();
    let mean = means.iter().sum::<f64>() / 16.0;
    let se = (means.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / 15.0 / 16.0).sqrt();
    let bdpt = patch(&run(&scene, Integrator::Bdpt, 2, 1).image);
    assert!(bdpt < 0.05 * want, "bdpt sees {bdpt} through the slab, the reference {want}");
    assert!((mean - want).abs() < 4.5 * se + 0.01 * want, "vcm {mean} +- {se}, reference {want}");
}
