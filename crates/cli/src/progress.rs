use caustic_render::{output, Image, Observer, PassReport};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::path::PathBuf;
use std::time::Instant;

/// A progress bar on stderr with pass count, rate and ETA. It is hidden
/// when stderr is not a terminal or `--quiet` is given.
pub struct Bar {
    bar: Option<ProgressBar>,
}

impl Bar {
    pub fn new(enabled: bool) -> Self {
        Self { bar: enabled.then(|| ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr())) }
    }

    pub fn finish(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish_and_clear();
        }
    }
}

impl Observer for Bar {
    fn pass_done(&mut self, r: &PassReport) {
        let Some(bar) = &self.bar else { return };
        if bar.length().is_none() {
            let (len, template) = match (r.total_passes, r.time_limit) {
                (Some(n), _) => (n, "{bar:40.cyan/blue} pass {pos}/{len} {msg} eta {eta}"),
                (None, Some(t)) => ((t * 10.0).ceil() as u64, "{bar:40.cyan/blue} {msg} eta {eta}"),
                (None, None) => (1, "{msg}"),
            };
            bar.set_length(len);
            bar.set_style(ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar()));
        }
        match (r.total_passes, r.time_limit) {
            (Some(_), _) => bar.set_position(r.pass),
            (None, Some(t)) => bar.set_position(((r.elapsed * 10.0) as u64).min((t * 10.0).ceil() as u64)),
            _ => {}
        }
        bar.set_message(format!(
            "pass {} · {:.2e} {} · {:.1} s{}",
            r.pass,
            r.rate,
            r.rate_unit,
            r.elapsed,
            estimate(r)
        ));
    }

    fn note(&mut self, message: &str) {
        match &self.bar {
            Some(b) => b.println(message),
            None => eprintln!("{message}"),
        }
    }
}

/// The estimated error and, with a target, the forecast time to it, for the bar.
fn estimate(r: &PassReport) -> String {
    let Some(e) = r.estimated_relmse else { return String::new() };
    let mut s = format!(" · est. relMSE {e:.2e}");
    if let Some(t) = r.target_error {
        match r.forecast_seconds {
            Some(f) if e > t => s += &format!(" -> {t:.1e} in ~{}", seconds(f)),
            _ if e <= t => s += &format!(" (target {t:.1e} reached)"),
            _ => s += &format!(" (target {t:.1e}: no forecast yet)"),
        }
    }
    s
}

/// Seconds as a short duration: 42 s, 7.5 min, 3.2 h.
fn seconds(s: f64) -> String {
    if s < 120.0 {
        format!("{s:.0} s")
    } else if s < 7200.0 {
        format!("{:.1} min", s / 60.0)
    } else {
        format!("{:.1} h", s / 3600.0)
    }
}

/// Writes the outputs while a render runs: after its first pass, so that an
/// image exists early, then again every tenth of the time budget (every
/// minute without one), so that a render that is killed keeps most of its
/// work. Progress goes to the [`Bar`].
pub struct Render {
    pub bar: Bar,
    outputs: Vec<PathBuf>,
    scale: f32,
    interval: f64,
    last_write: Option<Instant>,
    /// Seconds the last write of every output took.
    write_seconds: f64,
    /// The first error of a write, reported when the render ends.
    pub error: Option<String>,
    started: Instant,
    /// Seconds from `started` to the end of the first write of the outputs.
    pub first_image_seconds: Option<f64>,
}

/// Seconds between rewrites of the outputs when no time budget is given.
const REWRITE_SECONDS: f64 = 60.0;

impl Render {
    pub fn new(bar: Bar, outputs: Vec<PathBuf>, scale: f32, time: Option<f64>, pixels: u64, started: Instant) -> Self {
        // Until a write has been timed, assume 40 ns a pixel per output, about
        // twice what an EXR and a PNG of 512 x 512 took.
        let write_seconds = 4e-8 * pixels as f64 * outputs.len() as f64;
        let interval = time.map_or(REWRITE_SECONDS, |t| (t / 10.0).min(REWRITE_SECONDS));
        Self {
            bar,
            outputs,
            scale,
            interval,
            last_write: None,
            write_seconds,
            error: None,
            started,
            first_image_seconds: None,
        }
    }

    /// Writes every output, timing the writes.
    pub fn write(&mut self, image: &Image) -> Result<(), String> {
        let t0 = Instant::now();
        output::write_images(&self.outputs, image, self.scale)?;
        self.write_seconds = t0.elapsed().as_secs_f64();
        self.last_write = Some(Instant::now());
        self.first_image_seconds.get_or_insert(self.started.elapsed().as_secs_f64());
        Ok(())
    }
}

impl Observer for Render {
    fn pass_done(&mut self, report: &PassReport) {
        self.bar.pass_done(report);
    }

    fn note(&mut self, message: &str) {
        self.bar.note(message);
    }

    fn wants_image(&mut self, report: &PassReport) -> bool {
        if self.error.is_some() || report.total_passes.is_some_and(|n| report.pass >= n) {
            return false;
        }
        self.last_write.is_none_or(|t| t.elapsed().as_secs_f64() >= self.interval.max(10.0 * self.write_seconds))
    }

    fn image(&mut self, _report: &PassReport, image: &Image) {
        if let Err(e) = self.write(image) {
            self.error = Some(e);
        }
    }

    fn images_count_in_budget(&self) -> bool {
        true
    }

    fn finishing_seconds(&self) -> f64 {
        // The final write, with a margin for a slower disk, and the summary.
        1.5 * self.write_seconds + 0.02
    }
}
