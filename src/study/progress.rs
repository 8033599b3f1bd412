//! Progress display: indicatif bars on a terminal (one per running point plus an overall bar),
//! plain log lines otherwise (CI, Slurm logs). The simulation itself only calls a callback.
use super::simulate::{Phase, SimProgress};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Where progress goes.
pub struct Reporter {
    multi: Option<MultiProgress>,
    overall: Option<ProgressBar>,
    total: usize,
    /// Points done, and when the plain log last said how many.
    done: Mutex<(usize, Option<Instant>)>,
    quiet: bool,
    start: Instant,
}

/// Plain mode: the least time between two "study: k of n points done" lines (and the last one).
const OVERALL_LOG_EVERY: Duration = Duration::from_secs(10);

/// Progress of one point.
pub struct PointProgress<'a> {
    rep: &'a Reporter,
    bar: Option<ProgressBar>,
    label: String,
    start: Instant,
    last_log: Instant,
    start_steps: Option<u64>,
}

impl Reporter {
    /// Bars when stderr is a terminal (and `plain` is false), log lines otherwise.
    pub fn new(total: usize, plain: bool, quiet: bool) -> Reporter {
        let tty = std::io::stderr().is_terminal() && !plain && !quiet;
        if tty {
            let multi = MultiProgress::with_draw_target(ProgressDrawTarget::stderr());
            let overall = multi.add(ProgressBar::new(total as u64));
            overall.set_style(
                ProgressStyle::with_template(
                    "{prefix:>12} [{bar:30}] {pos}/{len} points  {elapsed_precise}  {msg}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            overall.set_prefix("study");
            Reporter {
                multi: Some(multi),
                overall: Some(overall),
                total,
                done: Mutex::new((0, None)),
                quiet,
                start: Instant::now(),
            }
        } else {
            Reporter {
                multi: None,
                overall: None,
                total,
                done: Mutex::new((0, None)),
                quiet,
                start: Instant::now(),
            }
        }
    }

    /// A line that does not break the bars.
    pub fn log(&self, line: &str) {
        if self.quiet {
            return;
        }
        match &self.multi {
            Some(m) => {
                let _ = m.println(line);
            }
            None => eprintln!("{line}"),
        }
    }

    /// A point starts computing.
    pub fn start(&self, label: &str) -> PointProgress<'_> {
        let bar = self.multi.as_ref().map(|m| {
            let b = m.add(ProgressBar::new(1000));
            b.set_style(
                ProgressStyle::with_template("{prefix:>12} [{bar:30}] {msg} ETA {eta}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> "),
            );
            b.set_prefix(label.chars().take(40).collect::<String>());
            b.enable_steady_tick(Duration::from_millis(500));
            b
        });
        self.log(&format!("start {label}"));
        PointProgress {
            rep: self,
            bar,
            label: label.into(),
            start: Instant::now(),
            last_log: Instant::now(),
            start_steps: None,
        }
    }

    /// A point finished (computed, reused or failed). In plain mode a line says how many of the
    /// study's points are done, at most every [`OVERALL_LOG_EVERY`] and at the last point, so a
    /// long study's log shows where it stands without one line per cached point.
    pub fn point_done(&self) {
        let mut d = self.done.lock().unwrap_or_else(|e| e.into_inner());
        d.0 += 1;
        if let Some(o) = &self.overall {
            o.set_position(d.0 as u64);
        } else if d.0 == self.total || d.1.is_none_or(|t| t.elapsed() >= OVERALL_LOG_EVERY) {
            d.1 = Some(Instant::now());
            let el = self.start.elapsed().as_secs();
            self.log(&format!(
                "study: {} of {} points done ({}:{:02}:{:02} elapsed)",
                d.0,
                self.total,
                el / 3600,
                el / 60 % 60,
                el % 60
            ));
        }
    }

    pub fn total(&self) -> usize {
        self.total
    }

    /// Remove the bars.
    pub fn finish(&self) {
        if let Some(o) = &self.overall {
            o.finish_and_clear();
        }
    }
}

impl PointProgress<'_> {
    /// Update from the simulation's callback.
    pub fn update(&mut self, p: &SimProgress) {
        let s0 = *self.start_steps.get_or_insert(p.steps);
        let el = self.start.elapsed().as_secs_f64().max(1e-9);
        let rate = (p.steps - s0) as f64 * p.n_flow as f64 / el;
        let phase = match p.phase {
            Phase::Transient => "transient",
            Phase::Average => "average",
        };
        let msg = format!(
            "t = {:.1}/{:.0} τ {phase}, {:.2e} particle-steps/s",
            p.t, p.t_end, rate
        );
        if let Some(b) = &self.bar {
            b.set_length((p.t_end * 10.0).max(1.0) as u64);
            b.set_position((p.t * 10.0) as u64);
            b.set_message(msg);
        } else if self.last_log.elapsed() > Duration::from_secs(10) {
            self.last_log = Instant::now();
            self.rep.log(&format!("  {}: {msg}", self.label));
        }
    }

    /// End this point's bar with a line.
    pub fn finish(self, line: &str) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
            if let Some(m) = &self.rep.multi {
                m.remove(b);
            }
        }
        self.rep.log(line);
    }
}
