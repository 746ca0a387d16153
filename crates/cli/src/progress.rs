use caustic_render::{Observer, PassReport};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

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
        bar.set_message(format!("pass {} · {:.2e} {} · {:.1} s", r.pass, r.rate, r.rate_unit, r.elapsed));
    }

    fn note(&mut self, message: &str) {
        match &self.bar {
            Some(b) => b.println(message),
            None => eprintln!("{message}"),
        }
    }
}
