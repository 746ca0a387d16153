//! `caustic`: render a scene, or report what it contains.
//!
//! Exit status: 0 on success (including a render stopped by Ctrl-C, whose
//! finished passes are written), 2 for bad input (a missing or malformed
//! file, an invalid option), 1 when writing the output fails.

mod args;
mod progress;

use anyhow::{anyhow, Context, Result};
use args::{Cli, Command, InfoArgs, MergeArgs, PassesArg, RenderArgs, ResumeArgs};
use caustic_render::{output, render, Checkpoint, CheckpointSettings, RenderOptions};
use caustic_scene::{LoadOptions, Scene};
use clap::Parser;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// An error caused by the user's input: reported with exit status 2.
#[derive(Debug)]
struct InputError(String);

impl std::fmt::Display for InputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for InputError {}

fn input_error(msg: impl Into<String>) -> anyhow::Error {
    anyhow!(InputError(msg.into()))
}

/// Fixes glibc's threshold above which an allocation gets its own mapping at 128 KiB, its initial value.
///
/// By default glibc raises the threshold to the size of every mapped block that is freed, up to 32 MiB, so that
/// later buffers of a few megabytes (a pass's photon arrays, the eye pass's rows) come from the heaps of the
/// threads instead, which keep the pages of freed blocks. Setting it explicitly turns that off: the peak resident
/// set of `caustic render scenes/cornell-point/scene.toml --passes 3` fell from 340-365 MB to 282-284 MB (and was
/// 285-293 MB at 1 MiB, 307 MB at 4 MiB). The cost: buffers that the error estimate allocates every pass are mapped
/// afresh each time, and its error image on torus-glass-cube took 12-13.6 ms a pass against 8.2-9.2 ms with a
/// threshold of 1 MiB or more; reusing those buffers would remove it.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[allow(unsafe_code)]
fn fix_mmap_threshold() {
    // SAFETY: mallopt only sets a parameter of the allocator, and runs before any other thread exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 128 * 1024);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn fix_mmap_threshold() {}

fn main() -> ExitCode {
    let started = std::time::Instant::now();
    fix_mmap_threshold();
    // A panic inside a scene loader is caught at the loader's boundary and
    // reported as an error naming the file, so the default report (a panic
    // message and a backtrace hint) would only confuse; elsewhere it stays.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if !caustic_scene::loading_on_this_thread() {
            default_hook(info)
        }
    }));
    let cli = Cli::parse();
    let result = match cli.command {
        Some(Command::Render(a)) => run_render(a, started, None),
        Some(Command::Info(a)) => run_info(a),
        Some(Command::Resume(r)) => run_resume(r, started),
        Some(Command::Merge(m)) => run_merge(m, started),
        None => run_render(cli.render, started, None),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            if e.downcast_ref::<InputError>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}

fn load_scene(path: Option<&Path>, options: &LoadOptions) -> Result<Scene> {
    let scene = match path {
        Some(p) => caustic_scene::load(p, options),
        None => caustic_scene::load_default(options),
    };
    let scene = scene.map_err(|e| input_error(e.to_string()))?;
    for w in &scene.warnings {
        eprintln!("warning: {}: {w}", scene.source);
    }
    Ok(scene)
}

fn run_info(a: InfoArgs) -> Result<()> {
    use std::io::Write;
    if let Some(path) = a.scene.as_deref().filter(|p| caustic_render::checkpoint::is_checkpoint(p)) {
        let ck = Checkpoint::read(path).map_err(input_error)?;
        let _ = std::io::stdout().write_all(ck.to_string().as_bytes());
        return Ok(());
    }
    let options = LoadOptions {
        light_units: a.light_units.into(),
        texture_memory: Some((a.texture_memory << 20) as usize),
        environment: crate::args::environment_source(
            a.environment.as_deref(),
            a.environment_rotate,
            a.environment_strength,
        ),
        ..Default::default()
    };
    let scene = load_scene(a.scene.as_deref(), &options)?;
    let c = &scene.camera;
    let (lo, hi) = scene.bounds;
    let text = format!(
        "scene:           {}\n{}\nintegrators:     ppm, sppm, pppm, pm, pt, bdpt, vcm, mlt (--integrator; auto chooses between ppm and sppm only)\ncamera:          {}x{}, vertical fov {:.1} deg, aperture radius {}\nbounds:          [{:.4}, {:.4}, {:.4}] to [{:.4}, {:.4}, {:.4}]\n",
        scene.source,
        scene.features(),
        c.width,
        c.height,
        c.fov_y.to_degrees(),
        c.aperture_radius,
        lo.x,
        lo.y,
        lo.z,
        hi.x,
        hi.y,
        hi.z
    );
    // A closed pipe (`caustic info | head`) is not an error worth a panic.
    let _ = std::io::stdout().write_all(text.as_bytes());
    Ok(())
}

/// What a checkpoint's context holds for `caustic resume`: the render's options, and the directory its relative
/// paths were given in.
#[derive(serde::Serialize, serde::Deserialize)]
struct ResumeContext {
    cwd: PathBuf,
    args: RenderArgs,
}

/// Continues the render of a checkpoint: its options, with the budget, outputs and threads `r` gives instead.
/// Relative paths of the original command are taken from the directory it ran in when that still exists, and
/// from the current one otherwise.
fn run_resume(r: ResumeArgs, started: std::time::Instant) -> Result<()> {
    let path = absolute(&r.checkpoint);
    let ck = Checkpoint::read(&path).map_err(input_error)?;
    let ctx: ResumeContext = serde_json::from_str(&ck.header.context).map_err(|e| {
        input_error(format!(
            "{}: the checkpoint holds no `caustic render` command line to continue ({e})",
            path.display()
        ))
    })?;
    let mut a = Box::new(ctx.args);
    if r.passes.is_some() || r.time.is_some() || r.target_error.is_some() {
        let passes = r.passes.map(|end| PassesArg { start: None, end });
        (a.passes, a.time, a.target_error) = (passes, r.time, r.target_error);
    } else if let Some(t) = a.time {
        // The original budget, less what was spent on it: a render that had used it up writes its image and ends.
        let left = t - ck.header.progress.render_seconds;
        if left > 0.0 {
            a.time = Some(left);
        } else {
            let done = PassesArg { start: None, end: ck.header.progress.passes.max(1) };
            (a.passes, a.time) = (Some(done), None);
        }
    }
    if !r.output.is_empty() {
        a.output = r.output.iter().map(|p| absolute(p)).collect();
    }
    if let Some(s) = &r.stats {
        a.stats = Some(absolute(s));
    }
    if let Some(t) = r.threads {
        a.threads = t;
    }
    if let Some(e) = r.checkpoint_every {
        a.checkpoint_every = e;
    }
    a.quiet |= r.quiet;
    a.checkpoint = Some(path);
    enter_render_directory(&ctx.cwd)?;
    run_render(a, started, Some(ck))
}

/// Merges checkpoints of slices into the image of one render of all their passes: the merged state is made into
/// a checkpoint (where `--checkpoint` says, or a temporary file), which a render of no further passes turns into
/// the outputs.
fn run_merge(m: MergeArgs, started: std::time::Instant) -> Result<()> {
    let parts: Vec<Checkpoint> =
        m.parts.iter().map(|p| Checkpoint::read(&absolute(p))).collect::<Result<_, _>>().map_err(input_error)?;
    let outputs: Vec<PathBuf> = m.output.iter().map(|p| absolute(p)).collect();
    let target = match &m.checkpoint {
        Some(p) => absolute(p),
        None => {
            let dir = outputs[0].parent().map_or_else(|| PathBuf::from("."), Path::to_path_buf);
            dir.join(format!(".caustic-merge-{}.ckpt", std::process::id()))
        }
    };
    output::check_writable(&target).map_err(input_error)?;
    // The merged render's options: the earliest slice's, over every merged pass, writing this command's outputs;
    // resumed, it continues into the merged checkpoint.
    let first_part = m.parts[0].display().to_string();
    let edit = |p: &caustic_render::checkpoint::Progress, context: &str| -> Result<String, String> {
        let mut ctx: ResumeContext = serde_json::from_str(context)
            .map_err(|e| format!("{first_part}: the slices hold no `caustic render` command line ({e})"))?;
        let a = &mut ctx.args;
        a.first_pass = p.ranges.first().map_or(0, |r| r.0);
        a.passes = Some(PassesArg { start: None, end: p.passes.max(1) });
        (a.time, a.target_error, a.error_output, a.snapshot_every) = (None, None, None, None);
        a.output = outputs.clone();
        a.stats = m.stats.as_deref().map(absolute);
        a.checkpoint = m.checkpoint.as_ref().map(|_| target.clone());
        serde_json::to_string(&ctx).map_err(|e| e.to_string())
    };
    let header = caustic_render::merge(&parts, &target, m.partial, edit).map_err(input_error)?;
    drop(parts);
    let ck = Checkpoint::read(&target).map_err(input_error);
    if m.checkpoint.is_none() {
        let _ = std::fs::remove_file(&target);
    }
    let ck = ck?;
    let ctx: ResumeContext = serde_json::from_str(&header.context)?;
    let mut a = Box::new(ctx.args);
    (a.threads, a.quiet) = (m.threads, m.quiet);
    enter_render_directory(&ctx.cwd)?;
    run_render(a, started, Some(ck))
}

/// `p` made absolute against the current directory (as it is, when that cannot be read).
fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}

/// Enters the directory a checkpointed render ran in, when it still exists, so that the relative paths of its
/// command line mean what they meant there.
fn enter_render_directory(cwd: &Path) -> Result<()> {
    if cwd.is_dir() {
        std::env::set_current_dir(cwd)
            .with_context(|| format!("cannot enter {}, where the render ran", cwd.display()))?;
    }
    Ok(())
}

/// What identifies the scene of a render in its checkpoint: the scene file's name, length and CRC-32 (or the
/// built-in scene's), and the ray-tracing backend, which can move a hit by a rounding.
fn scene_id(path: Option<&Path>, accel: &str) -> Result<String> {
    let (name, bytes) = match path {
        Some(p) => {
            let bytes = std::fs::read(p).map_err(|e| input_error(format!("{}: {e}", p.display())))?;
            (p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned()), bytes)
        }
        None => ("the built-in scene".to_string(), caustic_scene::DEFAULT_SCENE_TOML.as_bytes().to_vec()),
    };
    Ok(format!("{name} ({} bytes, CRC-32 {:08x}), accel {accel}", bytes.len(), crc32fast::hash(&bytes)))
}

/// Renders as `a` says; a time budget counts from `started`, the start of
/// the process. With `resume`, continues the render of that checkpoint, whose options `a` holds.
fn run_render(mut a: Box<RenderArgs>, started: std::time::Instant, resume: Option<Checkpoint>) -> Result<()> {
    // A range of passes is a first pass and a count, which is how the options (and a checkpoint) keep it.
    if let Some(PassesArg { start: Some(start), end }) = a.passes {
        if a.first_pass != 0 && a.first_pass != start {
            return Err(input_error(format!(
                "--passes {start}..{end} and --first-pass {} disagree on the first pass",
                a.first_pass
            )));
        }
        a.first_pass = start;
        a.passes = Some(PassesArg { start: None, end: end - start });
        if a.checkpoint.is_none() && resume.is_none() {
            eprintln!(
                "warning: --passes {start}..{end} without --checkpoint writes only this slice's image, which `caustic merge` cannot join to others; add --checkpoint PART.ckpt to keep the slice's sums"
            );
        }
    }
    let accel = a.accel.parse().map_err(input_error)?;
    let load = LoadOptions {
        light_units: a.light_units.into(),
        accel,
        texture_memory: Some((a.texture_memory << 20) as usize),
        environment: crate::args::environment_source(
            a.environment.as_deref(),
            a.environment_rotate,
            a.environment_strength,
        ),
    };
    // A count beyond the limit is refused below, once the scene has been read; the loader keeps rayon's default.
    if a.threads <= MAX_THREADS {
        caustic_render::init_global_threads(a.threads);
    }
    let mut scene = load_scene(a.scene.as_deref(), &load)?;
    if let Some((w, h)) = a.resolution {
        scene.camera.width = w;
        scene.camera.height = h;
    }
    if let Some(r) = a.aperture {
        if !(r >= 0.0 && r.is_finite()) {
            return Err(input_error("--aperture must be a non-negative number of scene units"));
        }
        scene.camera.aperture_radius = r;
    }
    if let Some(d) = a.focus {
        if !(d > 0.0 && d.is_finite()) {
            return Err(input_error("--focus must be a positive distance in scene units"));
        }
        scene.camera.focus_distance = d;
    }
    let outputs: Vec<PathBuf> =
        if a.output.is_empty() { vec!["caustic.exr".into(), "caustic.png".into()] } else { a.output.clone() };
    for o in &outputs {
        if o.is_dir() {
            return Err(input_error(format!("{}: is a directory; name an image file such as out.exr", o.display())));
        }
        match o.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
            Some("exr" | "png") => {}
            _ => return Err(input_error(format!("{}: unknown output format (use .exr or .png)", o.display()))),
        }
    }
    if let Some(e) = &a.error_output {
        if e.is_dir() {
            return Err(input_error(format!("{}: is a directory; name an EXR file such as error.exr", e.display())));
        }
        if e.extension().and_then(|x| x.to_str()).map(str::to_ascii_lowercase).as_deref() != Some("exr") {
            return Err(input_error(format!("{}: --error-output writes EXR layers; name a .exr file", e.display())));
        }
    }
    for o in outputs.iter().chain(&a.stats).chain(&a.error_output).chain(&a.checkpoint) {
        output::check_writable(o).map_err(input_error)?;
    }
    if !(a.checkpoint_every >= 0.0 && a.checkpoint_every.is_finite()) {
        return Err(input_error("--checkpoint-every must be a number of seconds, 0 or more"));
    }
    if let Some(c) = a.checkpoint.as_ref().filter(|c| resume.is_none() && c.exists()) {
        return Err(input_error(format!(
            "{}: a checkpoint is already there; continue it with `caustic resume {}`, or remove it to start afresh",
            c.display(),
            c.display()
        )));
    }
    if a.target_error.is_some_and(|e| !(e > 0.0 && e.is_finite())) {
        return Err(input_error("--target-error must be a positive relMSE, such as 0.01"));
    }
    if !(a.confidence > 0.0 && a.confidence < 1.0) {
        return Err(input_error(format!(
            "--confidence {} must lie strictly between 0 and 1, such as 0.9",
            a.confidence
        )));
    }
    if !a.exposure.is_finite() {
        return Err(input_error(format!("--exposure {} must be a finite number of stops", a.exposure)));
    }
    if a.threads > MAX_THREADS {
        return Err(input_error(format!("--threads {} is more than the {MAX_THREADS} Caustic can use", a.threads)));
    }
    let passes = a.passes.map(|p| p.end);
    if a.first_pass > MAX_PASS_INDEX || passes.is_some_and(|p| p > MAX_PASS_INDEX) {
        return Err(input_error(format!("--first-pass and --passes must each be at most {MAX_PASS_INDEX}")));
    }
    if a.time.is_some_and(|t| !(t > 0.0 && t.is_finite())) {
        return Err(input_error("--time must be a positive number of seconds"));
    }
    if !(a.alpha > 0.0 && a.alpha < 1.0) {
        return Err(input_error(format!("--alpha {} must lie strictly between 0 and 1", a.alpha)));
    }
    if a.radius.is_some_and(|r| !(r > 0.0 && r.is_finite())) {
        return Err(input_error("--radius must be a positive number of scene units"));
    }
    if !(a.radius_scale > 0.0 && a.radius_scale.is_finite()) {
        return Err(input_error(format!("--radius-scale {} must be a positive number", a.radius_scale)));
    }
    let radius_rule: caustic_render::RadiusRule = a.radius_rule.parse().map_err(input_error)?;
    let merge_samples = match a.merge_samples.as_str() {
        "on" => true,
        "off" => false,
        other => return Err(input_error(format!("unknown --merge-samples `{other}` (expected on or off)"))),
    };
    let mut pm = caustic_render::PhotonMappingSettings {
        merge_samples,
        spp: a.spp,
        alpha: a.alpha,
        radius: a.radius,
        radius_rule,
        radius_scale: a.radius_scale,
        max_depth: a.max_depth,
        max_photon_memory: a.max_photon_memory,
        ..Default::default()
    };
    let integrator: caustic_render::Integrator = a.integrator.parse().map_err(input_error)?;
    if integrator == caustic_render::Integrator::Mlt && (a.error_output.is_some() || a.target_error.is_some()) {
        return Err(input_error(
            "--integrator mlt has no error estimate (--error-output, --target-error): the passes of its Markov chains \
             are correlated, so their spread says nothing of the error; use --time or --passes",
        ));
    }
    if let Some(n) = a.photons {
        match integrator {
            caustic_render::Integrator::Pm => pm.pm_photons = n,
            _ => pm.photons_per_pass = n,
        }
    }
    check_memory(&scene, &pm, integrator)?;
    let transport: caustic_render::Transport = a.transport.parse().map_err(input_error)?;
    let estimate = a.error_output.is_some() || a.target_error.is_some();
    let built_in_default = a.scene.is_none()
        && a.time.is_none()
        && a.target_error.is_none()
        && !matches!(
            integrator,
            caustic_render::Integrator::Pt
                | caustic_render::Integrator::Bdpt
                | caustic_render::Integrator::Vcm
                | caustic_render::Integrator::Mlt
        );
    let options = RenderOptions {
        transport,
        photon_mapping: pm,
        first_pass: a.first_pass,
        integrator,
        passes: passes.or(built_in_default.then_some(BUILT_IN_SCENE_PASSES)),
        time: a.time,
        started: Some(started),
        seed: a.seed,
        threads: a.threads,
        max_depth: a.max_depth,
        snapshot_every: a.snapshot_every,
        snapshot_prefix: a.snapshot_prefix.clone().unwrap_or_else(|| snapshot_prefix(&outputs)),
        error_estimate: estimate,
        target_error: a.target_error,
        checkpoint: None,
        resume: resume.map(Arc::new),
        scene_id: scene_id(a.scene.as_deref(), &a.accel)?,
        bdpt_strategy: None,
    };
    let options = match &a.checkpoint {
        Some(path) => {
            let cwd = std::env::current_dir().context("cannot read the current directory")?;
            let context = serde_json::to_string(&ResumeContext { cwd, args: (*a).clone() })?;
            let checkpoint = CheckpointSettings { path: path.clone(), every_seconds: a.checkpoint_every, context };
            RenderOptions { checkpoint: Some(checkpoint), ..options }
        }
        None => options,
    };
    caustic_render::check_resume(&scene, &options).map_err(input_error)?;
    if options.snapshot_every.is_some() {
        let first = PathBuf::from(format!("{}-{:06}.exr", options.snapshot_prefix.display(), 0));
        output::check_writable(&first).map_err(|e| input_error(format!("snapshots: {e}")))?;
    }
    let cancel = Arc::new(AtomicBool::new(false));
    {
        let cancel = cancel.clone();
        ctrlc::set_handler(move || {
            if cancel.swap(true, Ordering::SeqCst) {
                // A second Ctrl-C abandons the render at once.
                std::process::exit(130);
            }
            eprintln!("\ninterrupted: finishing the current pass and writing the image (Ctrl-C again to abort)");
        })
        .context("cannot install the Ctrl-C handler")?;
    }
    let pixels = scene.camera.width as u64 * scene.camera.height as u64;
    let bar = progress::Bar::new(!a.quiet);
    let mut observer = progress::Render::new(bar, outputs.clone(), 2f32.powf(a.exposure), a.time, pixels, started);
    let out = render(&scene, &options, &mut observer, &cancel).map_err(|e| anyhow!(e))?;
    observer.bar.finish();
    if let Some(e) = observer.error.take() {
        return Err(anyhow!(e));
    }
    observer.write(&out.image).map_err(|e| anyhow!(e))?;
    let mut out = out;
    if let (Some(target), Some(e)) = (a.target_error, &out.error) {
        let floor = e.relmse_parts(&out.image).1;
        if out.stats.extra.get("stopped_at_target_error").is_none() && floor > 0.5 * target {
            eprintln!(
                "warning: the target error {target} was not reached; the spread of the {} fixed camera samples per pixel alone accounts for an estimated relMSE of {floor:.2e}, which no number of photons lowers: raise --spp or use --integrator sppm",
                a.spp
            );
        }
    }
    if let Some(path) = &a.error_output {
        match &out.error {
            Some(e) => {
                let relmse = e.relmse(&out.image);
                output::write_error_exr(path, e, a.confidence, relmse).map_err(|e| anyhow!(e))?;
                out.stats.extra.insert("final_estimated_relmse".into(), relmse.into());
            }
            None => eprintln!(
                "warning: {}: not written: the render stopped after {} passes, and an error estimate needs {}",
                path.display(),
                out.stats.passes,
                caustic_render::MIN_ESTIMATE_PASSES - 1
            ),
        }
    }
    if let Some(t) = observer.first_image_seconds {
        out.stats.extra.insert("first_image_seconds".into(), t.into());
    }
    out.stats.extra.insert("process_seconds".into(), started.elapsed().as_secs_f64().into());
    if let Some(p) = &a.stats {
        let json = serde_json::to_string_pretty(&out.stats)? + "\n";
        output::write_file_atomically(p, json.as_bytes()).map_err(|e| anyhow!(e))?;
    }
    if out.stats.nonfinite_samples > 0 {
        eprintln!("warning: {} samples were NaN or infinite and were dropped", out.stats.nonfinite_samples);
    }
    if !a.quiet {
        let s = &out.stats;
        let names: Vec<String> = outputs.iter().map(|o| o.display().to_string()).collect();
        eprintln!("{}: {} passes in {:.1} s -> {}", s.integrator, s.passes, s.seconds, names.join(", "));
    }
    Ok(())
}

/// Snapshots go beside the first output, named after it.
fn snapshot_prefix(outputs: &[PathBuf]) -> PathBuf {
    let first = &outputs[0];
    first.with_extension("")
}

/// More worker threads than this is a typing error, not a machine.
const MAX_THREADS: usize = 4096;

/// Pass indices seed every path; keeping them below 2^48 keeps `first +
/// passes` far from overflowing.
const MAX_PASS_INDEX: u64 = 1 << 48;

/// Refuses a render whose buffers could not fit in this machine's memory,
/// before anything is allocated, with what to change. The figures are upper
/// bounds per item measured on 512 x 512 renders (about 250 bytes per
/// measurement point with its statistics and gather sums, 48 bytes per
/// photon deposit and a few deposits per photon); a render that passes may
/// still be too large for the memory that is free, but one that fails could
/// never have run.
fn check_memory(
    scene: &Scene,
    pm: &caustic_render::PhotonMappingSettings,
    integrator: caustic_render::Integrator,
) -> Result<()> {
    use caustic_render::Integrator as I;
    let Some(total) = physical_memory_bytes() else { return Ok(()) };
    let pixels = scene.camera.width as f64 * scene.camera.height as f64;
    let points_per_pixel = match integrator {
        I::Pt => 0.0,
        I::Sppm => 1.0,
        // Merged, a pixel whose samples all land on one patch of surface keeps one point; the eye pass merges row
        // by row, so no more than a row's points are ever held unmerged.
        _ if pm.merge_samples => 1.0,
        _ => pm.spp as f64,
    };
    let (photons, photon_bytes) = match integrator {
        I::Pt => (0, 0.0),
        I::Pm => (pm.pm_photons, (pm.pm_photons as f64 * 48.0).min(pm.max_photon_memory as f64)),
        _ => (pm.photons_per_pass, pm.photons_per_pass as f64 * 256.0),
    };
    let need = pixels * 64.0 + pixels * points_per_pixel * 320.0 + photon_bytes;
    if need > total as f64 {
        let gib = |b: f64| b / (1u64 << 30) as f64;
        return Err(input_error(format!(
            "this render would need about {:.1} GiB ({}x{} pixels, {} measurement points per pixel, {} photons), more than the {:.1} GiB of this machine; lower --resolution, --spp or --photons",
            gib(need),
            scene.camera.width,
            scene.camera.height,
            points_per_pixel,
            photons,
            gib(total as f64)
        )));
    }
    Ok(())
}

/// The machine's physical memory from `/proc/meminfo`, where there is one.
fn physical_memory_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Photon passes of the built-in scene when no budget is given (pt keeps its
/// 256 samples): 16 passes of
/// a million photons took 25 s of the 2-core development machine, so that
/// `cargo run --release` shows a finished image within half a minute of the
/// build; a scene file gets the integrator's default (32 photon passes).
const BUILT_IN_SCENE_PASSES: u64 = 16;
