//! The command line as a user runs it: outputs, statistics, bad input with
//! exit status 2 and no panic, and Ctrl-C keeping finished work.

use std::path::PathBuf;
use std::process::{Command, Output, Stdio};

fn caustic() -> Command {
    Command::new(env!("CARGO_BIN_EXE_caustic"))
}

/// A file of these tests in the process's own directory ([`crate::tmp_file`]).
fn tmp(name: &str) -> PathBuf {
    crate::tmp_file("cli", name)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Exit status 2 with a message naming `what`, and no panic.
fn assert_input_error(o: &Output, what: &str) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert!(err.contains(what), "`{what}` not in: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
}

#[test]
fn renders_the_default_scene_to_exr_png_and_stats() {
    let (exr, png, stats) = (tmp("default.exr"), tmp("default.png"), tmp("default.json"));
    let o = caustic()
        .args(["--passes", "2", "--photons", "20k", "--resolution", "32x24", "-q", "-o"])
        .arg(&exr)
        .arg("-o")
        .arg(&png)
        .arg("--stats")
        .arg(&stats)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::metadata(&exr).unwrap().len() > 0);
    assert!(std::fs::metadata(&png).unwrap().len() > 0);
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    for key in [
        "integrator",
        "passes",
        "seconds",
        "photons_emitted",
        "paths_traced",
        "peak_rss_bytes",
        "pass_seconds",
        "nonfinite_samples",
    ] {
        assert!(json.get(key).is_some(), "stats lack `{key}`");
    }
    assert_eq!(json["integrator"], "ppm");
    assert_eq!(json["passes"], 2);
    assert_eq!(json["photons_emitted"], 40_000);
    assert_eq!(json["pass_seconds"].as_array().unwrap().len(), 2);
}

#[test]
fn a_missing_scene_file_is_an_input_error() {
    let o = caustic().args(["render", "/nonexistent/scene.toml"]).output().unwrap();
    assert_input_error(&o, "/nonexistent/scene.toml");
}

#[test]
fn a_malformed_scene_names_file_and_line() {
    let p = tmp("bad.toml");
    std::fs::write(&p, "[camera]\nposition = [0, 0\n").unwrap();
    let o = caustic().arg("render").arg(&p).output().unwrap();
    assert_input_error(&o, "bad.toml");
    assert!(stderr(&o).contains("line 3, column 1"), "{}", stderr(&o));
}

#[test]
fn a_nan_in_a_material_is_an_input_error() {
    let p = tmp("nan.toml");
    std::fs::write(
        &p,
        "[materials.m]\ntype = \"diffuse\"\nreflectance = [nan, 0.5, 0.5]\n[[shapes]]\ntype = \"quad\"\nmaterial = \"m\"\n[[lights]]\ntype = \"point\"\nposition = [0, 0, 1]\nintensity = 1\n",
    )
    .unwrap();
    let o = caustic().arg("info").arg(&p).output().unwrap();
    assert_input_error(&o, "not a finite number");
}

#[test]
fn a_zero_area_light_is_an_input_error() {
    let p = tmp("zero.toml");
    std::fs::write(&p, "[[lights]]\ntype = \"sphere\"\ncenter = [0, 0, 0]\nradius = 0\nradiance = 1\n").unwrap();
    let o = caustic().arg("render").arg(&p).output().unwrap();
    assert_input_error(&o, "zero-area light");
}

#[test]
fn unknown_options_and_values_are_input_errors() {
    let o = caustic().args(["--no-such-option"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o = caustic().args(["--integrator", "photon-beams"]).output().unwrap();
    assert_input_error(&o, "unknown integrator");
    let o = caustic().args(["--passes", "many"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o = caustic().args(["--alpha", "1.5"]).output().unwrap();
    assert_input_error(&o, "--alpha");
    let o = caustic().args(["-o", "out.jpg"]).output().unwrap();
    assert_input_error(&o, "out.jpg");
    let o = caustic().args(["--aperture=-0.1"]).output().unwrap();
    assert_input_error(&o, "--aperture");
    let o = caustic().args(["--focus", "0"]).output().unwrap();
    assert_input_error(&o, "--focus");
}

#[test]
fn auto_chooses_ppm_for_a_pinhole_and_sppm_with_an_aperture() {
    for (extra, expect) in [(&[][..], "ppm"), (&["--aperture", "0.05", "--focus", "3"][..], "sppm")] {
        let stats = tmp(&format!("auto-{expect}.json"));
        let o = caustic()
            .args(["--passes", "1", "--photons", "10k", "--resolution", "16x12", "-q", "-o"])
            .arg(tmp(&format!("auto-{expect}.exr")))
            .args(extra)
            .arg("--stats")
            .arg(&stats)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
        assert_eq!(json["integrator"], expect);
    }
}

#[test]
fn info_names_the_effects_that_choose_sppm() {
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenes/rough-glass/scene.toml");
    let o = caustic().arg("info").arg(scene).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("glossy material `frosted` -> sppm"), "{out}");
    assert!(out.contains("camera aperture > 0 -> sppm"), "{out}");
    let o = caustic().arg("info").output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("auto integrator: ppm"), "{out}");
}

#[test]
fn info_reports_what_the_scene_calls_for() {
    let o = caustic().arg("info").output().unwrap();
    assert!(o.status.success());
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("dielectric") && out.contains("mirror") && out.contains("area"), "{out}");
}

#[cfg(unix)]
#[test]
fn ctrl_c_writes_the_finished_passes_and_exits_zero() {
    let exr = tmp("interrupted.exr");
    let stats = tmp("interrupted.json");
    let child = caustic()
        .args(["--passes", "1000000", "--photons", "20k", "--resolution", "32x32", "-q", "-o"])
        .arg(&exr)
        .arg("--stats")
        .arg(&stats)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until a few passes are done (the render cannot finish a million).
    std::thread::sleep(std::time::Duration::from_secs(3));
    let status = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(status.success());
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    let passes = json["passes"].as_u64().unwrap();
    assert!((1..1_000_000).contains(&passes), "passes {passes}");
    assert!(std::fs::metadata(&exr).unwrap().len() > 0);
}

/// Every option with an out-of-range, non-finite or absurd value, and every
/// output that cannot be written, is exit status 2 with a message naming the
/// problem, before anything is rendered: no output file appears.
#[test]
fn absurd_options_and_unwritable_outputs_are_input_errors_and_write_nothing() {
    let out = tmp("absurd.exr");
    let dir = std::env::temp_dir();
    let dir = dir.to_str().unwrap();
    let cases: &[(&[&str], &str)] = &[
        (&["--resolution", "0x10"], "from 1 to 65536"),
        (&["--resolution", "1000000x1000000"], "from 1 to 65536"),
        (&["--resolution", "65536x65536"], "GiB"),
        (&["--photons", "0"], "positive whole number"),
        (&["--photons", "1e15"], "GiB"),
        (&["--passes", "0"], "positive whole number"),
        (&["--time", "-1"], "--time"),
        (&["--time", "nan"], "--time"),
        (&["--time", "inf"], "--time"),
        (&["--threads", "1000000"], "--threads"),
        (&["--threads", "-1"], "--threads"),
        (&["--exposure", "nan"], "--exposure"),
        (&["--alpha", "1"], "--alpha"),
        (&["--alpha", "-0.5"], "--alpha"),
        (&["--radius", "0"], "--radius"),
        (&["--radius", "-1e300"], "--radius"),
        (&["--aperture", "-1"], "--aperture"),
        (&["--focus", "0"], "--focus"),
        (&["--spp", "0"], "--spp"),
        (&["--merge-samples", "maybe"], "--merge-samples"),
        (&["--first-pass", "18446744073709551615"], "--first-pass"),
        (&["--max-photon-memory", "0"], "at least 1K"),
        (&["--integrator", "pm", "--photons", "1e12", "--max-photon-memory", "16T"], "GiB"),
        (&["--integrator", "mystery"], "mystery"),
        (&["--accel", "mystery"], "mystery"),
        (&["--seed", "-3"], "--seed"),
        (&["--stats", "/nonexistent-dir/s.json"], "does not exist"),
        (&["--snapshot-every", "1", "--snapshot-prefix", "/nonexistent-dir/snap"], "does not exist"),
    ];
    for (args, what) in cases {
        let _ = std::fs::remove_file(&out);
        // A small image keeps a case that wrongly renders short; a case that
        // sets --resolution itself must not have it overridden.
        let mut cmd = caustic();
        cmd.args(*args);
        if !args.contains(&"--resolution") {
            cmd.args(["--resolution", "8x8"]);
        }
        let o = cmd.args(["-q", "-o"]).arg(&out).output().unwrap();
        assert_input_error(&o, what);
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    }
    for target in [dir.to_string(), "/nonexistent-dir/x.exr".into(), "/proc/x.exr".into(), "x.tiff".into()] {
        let o = caustic().args(["--resolution", "8x8", "--passes", "1", "-q", "-o", &target]).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "-o {target}: {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
    }
}

/// The glTF that panicked inside the `gltf` crate's validation (a primitive
/// whose POSITION names an accessor that does not exist) is an input error
/// naming the file and the field.
#[test]
fn a_gltf_naming_a_missing_accessor_is_an_input_error() {
    let path = tmp("broken.gltf");
    std::fs::write(&path, r#"{"asset":{"version":"2.0"},"meshes":[{"primitives":[{"attributes":{"POSITION":7}}]}]}"#)
        .unwrap();
    let o = caustic().arg("render").arg(&path).output().unwrap();
    assert_input_error(&o, "broken.gltf");
    assert!(stderr(&o).contains("attributes.POSITION` is 7"), "{}", stderr(&o));
}

/// The same seed gives the same EXR and PNG files, byte for byte, at one and
/// two threads: the image has 12 tiles of 64 x 64, which the parallel
/// compressor may finish in any order, and the files must not follow it.
#[test]
fn the_same_seed_writes_the_same_bytes_at_one_and_two_threads() {
    let mut files = Vec::new();
    for threads in ["1", "2"] {
        let (exr, png) = (tmp(&format!("bytes-{threads}.exr")), tmp(&format!("bytes-{threads}.png")));
        let o = caustic()
            .args(["--passes", "2", "--photons", "20k", "--resolution", "256x192", "--seed", "5", "-q"])
            .args(["--threads", threads, "-o"])
            .arg(&exr)
            .arg("-o")
            .arg(&png)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        files.push((std::fs::read(&exr).unwrap(), std::fs::read(&png).unwrap()));
    }
    assert!(files[0].0 == files[1].0, "the EXR files differ");
    assert!(files[0].1 == files[1].1, "the PNG files differ");
}

#[test]
fn the_error_output_has_its_four_layers_and_the_stats_the_estimates() {
    let (exr, err, stats) = (tmp("estimated.exr"), tmp("estimated-error.exr"), tmp("estimated.json"));
    let o = caustic()
        .args(["--passes", "6", "--photons", "20k", "--resolution", "32x24", "-q", "-o"])
        .arg(&exr)
        .arg("--error-output")
        .arg(&err)
        .arg("--stats")
        .arg(&stats)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let image = exr::prelude::read_all_flat_layers_from_file(&err).unwrap();
    let layer = &image.layer_data[0];
    let names: Vec<String> = layer.channel_data.list.iter().map(|c| c.name.to_string()).collect();
    for layer_name in ["bias", "stddev", "error", "bound"] {
        for c in ["R", "G", "B"] {
            assert!(names.contains(&format!("{layer_name}.{c}")), "{names:?}");
        }
    }
    let sd = layer.channel_data.list.iter().find(|c| c.name.to_string() == "stddev.G").unwrap();
    let values: Vec<f32> = sd.sample_data.values_as_f32().collect();
    assert_eq!(values.len(), 32 * 24);
    assert!(values.iter().all(|v| v.is_finite() && *v >= 0.0) && values.iter().any(|v| *v > 0.0));
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    let estimates = json["estimated_relmse"].as_array().unwrap();
    assert_eq!(estimates.len(), 6);
    assert!(estimates[0].is_null() && estimates[5].as_f64().is_some_and(|v| v > 0.0));
}

#[test]
fn error_options_reject_bad_values() {
    let err = tmp("rejected-error.exr");
    let o = caustic().args(["--passes", "1", "-q", "--target-error", "-1"]).output().unwrap();
    assert_input_error(&o, "--target-error");
    let o = caustic().args(["--passes", "1", "-q", "--confidence", "1.5", "--target-error", "0.01"]).output().unwrap();
    assert_input_error(&o, "--confidence");
    let o = caustic().args(["--passes", "1", "-q", "--error-output"]).arg(tmp("error.png")).output().unwrap();
    assert_input_error(&o, ".exr");
    let o = caustic().args(["--passes", "1", "-q", "--time", "-2", "--error-output"]).arg(&err).output().unwrap();
    assert_input_error(&o, "--time");
    assert!(!err.exists());
}
