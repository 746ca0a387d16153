//! Checkpoints as a user meets them: a render resumed from its checkpoint, even after being killed again and
//! again, ends in the image of an uninterrupted render, bit for bit; a checkpoint that is cut short, corrupt, of
//! another format or of another scene is refused with exit status 2.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

fn caustic() -> Command {
    Command::new(env!("CARGO_BIN_EXE_caustic"))
}

/// A file of these tests in the process's own directory ([`crate::tmp_file`]).
fn tmp(name: &str) -> PathBuf {
    crate::tmp_file("checkpoint", name)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn run(c: &mut Command) -> Output {
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    o
}

fn assert_input_error(o: &Output, what: &str) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert!(err.contains(what), "`{what}` not in: {err}");
    assert!(!err.contains("panicked"), "panic: {err}");
}

/// The built-in scene, small, with the integrator's options for a quick render.
fn small(integrator: &str) -> Vec<String> {
    small_seeded(integrator, "7")
}

fn small_seeded(integrator: &str, seed: &str) -> Vec<String> {
    let mut args: Vec<String> =
        ["--integrator", integrator, "--resolution", "24x16", "--seed", seed, "-q"].map(String::from).to_vec();
    // pm's passes are batches of a full pass's photons, a million; a few batches in all.
    let photons = if integrator == "pm" { "3M" } else { "20k" };
    args.extend(["--photons".into(), photons.into()]);
    args
}

fn passes_of(checkpoint: &Path) -> u64 {
    let o = run(caustic().arg("info").arg(checkpoint));
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let line = text.lines().find(|l| l.starts_with("passes:")).unwrap_or_else(|| panic!("no passes in {text}"));
    line["passes:".len()..].split_whitespace().next().unwrap().parse().unwrap()
}

#[test]
fn every_integrator_resumes_to_the_uninterrupted_image() {
    for integrator in ["ppm", "pppm", "pm", "sppm", "pt", "bdpt", "vcm", "mlt"] {
        let (whole, part, ck) = (
            tmp(&format!("{integrator}-whole.exr")),
            tmp(&format!("{integrator}-part.exr")),
            tmp(&format!("{integrator}.ckpt")),
        );
        let total = if integrator == "pm" { "3" } else { "6" };
        run(caustic().args(small(integrator)).args(["--passes", total, "-o"]).arg(&whole));
        run(caustic().args(small(integrator)).args(["--passes", "2", "-o"]).arg(&part).arg("--checkpoint").arg(&ck));
        assert_eq!(passes_of(&ck), 2, "{integrator}");
        // A different thread count, and the budget of the whole render: the same passes, so the same image.
        run(caustic().arg("resume").arg(&ck).args(["--passes", total, "--threads", "1"]));
        let (a, b) = (std::fs::read(&whole).unwrap(), std::fs::read(&part).unwrap());
        assert!(a == b, "{integrator}: the resumed image differs from the uninterrupted one");
        assert_eq!(passes_of(&ck), total.parse::<u64>().unwrap(), "{integrator}");
    }
}

#[test]
fn the_error_estimate_and_its_stats_resume_too() {
    let (whole, part) = (tmp("est-whole.exr"), tmp("est-part.exr"));
    let (whole_e, part_e, ck) = (tmp("est-whole-error.exr"), tmp("est-part-error.exr"), tmp("est.ckpt"));
    let (whole_s, part_s) = (tmp("est-whole.json"), tmp("est-part.json"));
    run(caustic()
        .args(small("ppm"))
        .args(["--passes", "8", "-o"])
        .arg(&whole)
        .arg("--error-output")
        .arg(&whole_e)
        .arg("--stats")
        .arg(&whole_s));
    run(caustic()
        .args(small("ppm"))
        .args(["--passes", "5", "-o"])
        .arg(&part)
        .arg("--error-output")
        .arg(&part_e)
        .arg("--checkpoint")
        .arg(&ck));
    run(caustic().arg("resume").arg(&ck).args(["--passes", "8", "--stats"]).arg(&part_s));
    assert!(std::fs::read(&whole).unwrap() == std::fs::read(&part).unwrap());
    assert!(std::fs::read(&whole_e).unwrap() == std::fs::read(&part_e).unwrap());
    let json = |p: &Path| -> serde_json::Value { serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap() };
    let (a, b) = (json(&whole_s), json(&part_s));
    for key in ["passes", "photons_emitted", "estimated_relmse", "nonfinite_samples"] {
        assert_eq!(a[key], b[key], "{key}");
    }
    assert_eq!(a["pass_seconds"].as_array().unwrap().len(), b["pass_seconds"].as_array().unwrap().len());
    assert_eq!(b["extra"]["resumed_at_pass"], 5);
}

/// A small deterministic sequence for the kill times, so that a failure can be reproduced.
struct Lcg(u64);

impl Lcg {
    fn millis(&mut self, lo: u64, hi: u64) -> u64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        lo + (self.0 >> 33) % (hi - lo)
    }
}

/// Killed with SIGKILL at arbitrary moments, several times in a row, and resumed each time until done: the image
/// is the uninterrupted one bit for bit, every checkpoint found after a kill is whole, and the passes it holds
/// never go back.
#[test]
fn a_render_killed_again_and_again_resumes_to_the_same_image() {
    let (whole, part, ck) = (tmp("kill-whole.exr"), tmp("kill-part.exr"), tmp("kill.ckpt"));
    let base = |c: &mut Command| {
        c.args(small("ppm")).args(["--passes", "200", "--checkpoint-every", "0"]);
    };
    let mut c = caustic();
    base(&mut c);
    run(c.arg("-o").arg(&whole));
    let mut rng = Lcg(0x5eed);
    let mut kills = 0;
    let mut last_passes = 0;
    for _ in 0..10 {
        let mut c = if ck.exists() {
            let mut c = caustic();
            c.arg("resume").arg(&ck);
            c
        } else {
            let mut c = caustic();
            base(&mut c);
            c.arg("-o").arg(&part).arg("--checkpoint").arg(&ck);
            c
        };
        let mut child = c.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
        std::thread::sleep(Duration::from_millis(rng.millis(150, 700)));
        if child.try_wait().unwrap().is_some() {
            let o = child.wait_with_output().unwrap();
            assert!(o.status.success(), "{}", stderr(&o));
            break;
        }
        child.kill().unwrap();
        let _ = child.wait();
        kills += 1;
        if ck.exists() {
            let p = passes_of(&ck);
            assert!(p >= last_passes, "the checkpoint went back from {last_passes} to {p} passes");
            last_passes = p;
        }
    }
    // Whatever is left, unkilled.
    if passes_of(&ck) < 200 {
        run(caustic().arg("resume").arg(&ck));
    }
    assert!(kills >= 3, "only {kills} kills: the render finished too soon to test anything");
    assert_eq!(passes_of(&ck), 200);
    assert!(std::fs::read(&whole).unwrap() == std::fs::read(&part).unwrap(), "after {kills} kills the image differs");
}

#[test]
fn damaged_foreign_and_stale_checkpoints_are_refused() {
    let ck = tmp("good.ckpt");
    run(caustic().args(small("pppm")).args(["--passes", "2", "-o"]).arg(tmp("good.exr")).arg("--checkpoint").arg(&ck));
    let good = std::fs::read(&ck).unwrap();
    let bad = tmp("bad.ckpt");
    let resume_bad = |bytes: &[u8], what: &str| {
        std::fs::write(&bad, bytes).unwrap();
        let o = caustic().arg("resume").arg(&bad).output().unwrap();
        assert_input_error(&o, what);
        assert_input_error(&o, "bad.ckpt");
    };
    resume_bad(&good[..good.len() / 2], "cut short");
    resume_bad(&good[..good.len() - 1], "cut short");
    resume_bad(&good[..10], "cut short");
    let mut flipped = good.clone();
    flipped[good.len() / 2] ^= 0x10;
    resume_bad(&flipped, "corrupt");
    let mut flipped = good.clone();
    flipped[30] ^= 0x01;
    resume_bad(&flipped, "corrupt");
    let mut other_version = good.clone();
    other_version[8] = 99;
    resume_bad(&other_version, "format version 99");
    resume_bad(b"P6\n1 1\n255\n\0\0\0", "not a Caustic checkpoint");
    resume_bad(b"", "not a Caustic checkpoint");
    let o = caustic().arg("resume").arg(tmp("missing.ckpt")).output().unwrap();
    assert_input_error(&o, "missing.ckpt");

    // A render does not overwrite a checkpoint: it says how to continue it.
    let o = caustic()
        .args(small("pppm"))
        .args(["--passes", "2", "-o"])
        .arg(tmp("again.exr"))
        .arg("--checkpoint")
        .arg(&ck)
        .output()
        .unwrap();
    assert_input_error(&o, "caustic resume");
    assert!(std::fs::read(&ck).unwrap() == good);

    // The scene file changed after the checkpoint was written.
    let scene = tmp("scene.toml");
    std::fs::write(&scene, caustic_scene_text()).unwrap();
    let ck = tmp("scene.ckpt");
    run(caustic()
        .arg(&scene)
        .args(small("pt"))
        .args(["--passes", "2", "-o"])
        .arg(tmp("scene.exr"))
        .arg("--checkpoint")
        .arg(&ck));
    std::fs::write(&scene, caustic_scene_text() + "\n# edited\n").unwrap();
    let o = caustic().arg("resume").arg(&ck).output().unwrap();
    assert_input_error(&o, "scene file has changed");
}

/// A scene file of the native format: the built-in scene's text, which `caustic` prints nowhere, so a copy of a
/// repository scene.
fn caustic_scene_text() -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    std::fs::read_to_string(root.join("scenes/cornell-area/scene.toml")).unwrap()
}

/// A slice of passes, written as a checkpoint.
fn slice(integrator: &str, range: &str, name: &str) -> PathBuf {
    let ck = tmp(&format!("{name}.ckpt"));
    let _ = std::fs::remove_file(&ck);
    run(caustic()
        .args(small(integrator))
        .args(["--passes", range, "-o"])
        .arg(tmp(&format!("{name}.exr")))
        .arg("--checkpoint")
        .arg(&ck));
    ck
}

#[test]
fn slices_merge_to_the_image_of_one_render_in_any_order_and_grouping() {
    for integrator in ["pppm", "pt", "bdpt", "vcm"] {
        let whole = tmp(&format!("{integrator}-9.exr"));
        run(caustic().args(small(integrator)).args(["--passes", "9", "-o"]).arg(&whole));
        let a = slice(integrator, "0..3", &format!("{integrator}-a"));
        let b = slice(integrator, "3..4", &format!("{integrator}-b"));
        let c = slice(integrator, "4..9", &format!("{integrator}-c"));
        let merged = tmp(&format!("{integrator}-merged.exr"));
        run(caustic().arg("merge").arg(&c).arg(&a).arg(&b).arg("-q").arg("-o").arg(&merged));
        assert!(std::fs::read(&whole).unwrap() == std::fs::read(&merged).unwrap(), "{integrator}: merged differs");

        // A gap is named, and merged only when asked; the partial result merges again with what was missing.
        let o = caustic().arg("merge").arg(&a).arg(&c).arg("-o").arg(tmp("gap.exr")).output().unwrap();
        assert_input_error(&o, "passes 3..4 are missing");
        let ac = tmp(&format!("{integrator}-ac.ckpt"));
        run(caustic()
            .arg("merge")
            .arg(&a)
            .arg(&c)
            .args(["--partial", "-q", "-o"])
            .arg(tmp("gap.exr"))
            .arg("--checkpoint")
            .arg(&ac));
        let info = String::from_utf8_lossy(&run(caustic().arg("info").arg(&ac)).stdout).into_owned();
        assert!(info.contains("0..3, 4..9"), "{info}");
        let (again, abc) = (tmp(&format!("{integrator}-again.exr")), tmp(&format!("{integrator}-abc.ckpt")));
        run(caustic().arg("merge").arg(&b).arg(&ac).args(["-q", "-o"]).arg(&again).arg("--checkpoint").arg(&abc));
        assert!(std::fs::read(&whole).unwrap() == std::fs::read(&again).unwrap(), "{integrator}: merged twice differs");

        // Overlapping slices, and slices of another render, are refused.
        let o = caustic().arg("merge").arg(&a).arg(&abc).arg("-o").arg(tmp("overlap.exr")).output().unwrap();
        assert_input_error(&o, "passes 0..3 are in both");
        let other = tmp(&format!("{integrator}-other.ckpt"));
        let _ = std::fs::remove_file(&other);
        run(caustic()
            .args(small_seeded(integrator, "8"))
            .args(["--passes", "3..4", "-o"])
            .arg(tmp("other.exr"))
            .arg("--checkpoint")
            .arg(&other));
        let o = caustic().arg("merge").arg(&a).arg(&other).arg("-o").arg(tmp("other-merged.exr")).output().unwrap();
        assert_input_error(&o, "options differ");

        // The merged checkpoint, with no gap, resumes into more passes.
        let (more, twelve) = (tmp(&format!("{integrator}-more.exr")), tmp(&format!("{integrator}-12.exr")));
        run(caustic().arg("resume").arg(&abc).args(["--passes", "12", "-o"]).arg(&more));
        run(caustic().args(small(integrator)).args(["--passes", "12", "-o"]).arg(&twelve));
        assert!(
            std::fs::read(&twelve).unwrap() == std::fs::read(&more).unwrap(),
            "{integrator}: resumed merge differs"
        );
    }
    let p = slice("ppm", "0..2", "ppm-slice");
    let o = caustic().arg("merge").arg(&p).arg("-o").arg(tmp("ppm-merged.exr")).output().unwrap();
    assert_input_error(&o, "cannot be merged");
}

#[test]
fn a_slice_without_a_checkpoint_warns_that_it_cannot_be_merged() {
    let out = tmp("slice-alone.exr");
    let o = run(caustic().args(small("pt")).args(["--passes", "1..3", "-o"]).arg(&out));
    assert!(out.exists());
    assert!(stderr(&o).contains("without --checkpoint"), "{}", stderr(&o));
    let ck = tmp("slice-kept.ckpt");
    let o = run(caustic().args(small("pt")).args(["--passes", "1..3", "-o"]).arg(&out).arg("--checkpoint").arg(&ck));
    assert!(!stderr(&o).contains("without --checkpoint"), "{}", stderr(&o));
}
