//! Read access to a run's profile table by its column names (`measure::profile::COLUMNS`, listed
//! in docs/pipeline.md, "Study outputs"), tolerant of
//! missing columns: every accessor returns `Option` so that an invariant which cannot be evaluated
//! says why instead of panicking.
use super::format::fmt_num;
use super::regime::{Regime, RegimeVerdict};
use super::stats;
use super::RunResult;

/// Lowest packing fraction of a bin counted in the "outside the bottom layer" comparisons.
pub const OUTER_NU_MIN: f64 = 0.5;

/// Grid axes that the label always names in its own form (θ, H, BC).
pub const LABEL_AXES: [&str; 3] = ["scene.theta_deg", "scene.H", "scene.bc"];

/// How a run's transient ended ([`RunView::transient`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransientEnd {
    /// Length of the discarded transient [τ]: the first series time in the averaging phase.
    pub length: f64,
    /// An `"auto"` transient (steadiness detection), not a fixed length.
    pub auto: bool,
    /// An `"auto"` transient that ran to its maximum (`transient_max` of the run's spec).
    pub at_max: bool,
}

/// A run with helpers over its profile table.
#[derive(Clone, Copy)]
pub struct RunView<'a> {
    pub run: &'a RunResult,
}

/// A coordinate's value for a label: a number of more than 8 characters (a time step derived
/// from k_n, 0.00031645569620253165) in 4 significant digits (3.165e-4); anything else as given.
pub fn short_value(v: &str) -> String {
    match v.parse::<f64>() {
        Ok(x) if v.len() > 8 && x.is_finite() => super::format::fmt_sci(x),
        _ => v.to_string(),
    }
}

impl<'a> RunView<'a> {
    pub fn new(run: &'a RunResult) -> Self {
        RunView { run }
    }
    /// Short label "θ=22° H=50 BC1", followed by every other grid coordinate of the run
    /// ("θ=22° H=50 BC1 kn=2e5 dt=1e-4"), so that runs of a sweep are told apart, except those
    /// that tell no runs apart (`label_hidden`, see `labels`).
    pub fn label(&self) -> String {
        let mut s = format!(
            "θ={}° H={} {}",
            fmt_num(self.run.theta_deg),
            fmt_num(self.run.depth),
            self.run.bc
        );
        for (_, part) in self.named_coords() {
            s += " ";
            s += &part;
        }
        s
    }
    /// The named coordinates that set a run's setting beyond its point: those of
    /// [`Self::named_coords`] but the replica number (replicas of one setting share a colour and
    /// are compared as one).
    pub fn setting_coords(&self) -> impl Iterator<Item = &'a (String, String)> {
        let run = self.run;
        run.coords.iter().filter(move |(p, _)| {
            !LABEL_AXES.contains(&p.as_str())
                && !run.label_hidden.contains(p)
                && p != super::replicas::REPLICA_COORD
        })
    }
    /// The coordinates a label names after θ, H and BC, in grid order: (path, "name=value"),
    /// e.g. ("model.kn", "kn=20000").
    pub fn named_coords(&self) -> Vec<(&'a str, String)> {
        self.run
            .coords
            .iter()
            .filter(|(p, _)| {
                !LABEL_AXES.contains(&p.as_str()) && !self.run.label_hidden.contains(p)
            })
            .map(|(p, v)| {
                let name = p.rsplit('.').next().unwrap_or(p);
                (p.as_str(), format!("{name}={}", short_value(v)))
            })
            .collect()
    }
    /// Label with the first 8 characters of the key, to name a run unambiguously.
    pub fn name(&self) -> String {
        let k: String = self.run.key.chars().take(8).collect();
        format!("{} [{}]", self.label(), k)
    }
    /// How the run's transient ended (`None` without an averaging phase in the series or a
    /// readable spec).
    pub fn transient(&self) -> Option<TransientEnd> {
        let t = self.run.series.f64("t")?;
        let phase = self.run.series.str("phase")?;
        let start = t
            .iter()
            .zip(phase)
            .find(|(_, p)| p.as_str() == "average")
            .map(|(&t, _)| t)?;
        let spec: serde_json::Value = serde_json::from_str(&self.run.spec_json).ok()?;
        let run = spec.get("run")?;
        let auto = run.get("transient").and_then(|v| v.as_str()) == Some("auto");
        let max = run.get("transient_max").and_then(|v| v.as_f64());
        Some(TransientEnd {
            length: start,
            auto,
            at_max: auto && max.is_some_and(|m| start >= m - 1e-6),
        })
    }
    pub fn col(&self, name: &str) -> Option<&'a [f64]> {
        self.run.profile.f64(name)
    }
    pub fn err(&self, name: &str) -> Option<&'a [f64]> {
        self.run.profile.f64(&format!("{name}_err"))
    }
    pub fn n_rows(&self) -> usize {
        self.run.profile.n_rows()
    }
    /// Region of each bin: the `region` column, or derived from y and the summary's bounds.
    pub fn regions(&self) -> Vec<String> {
        if let Some(r) = self.run.profile.str("region") {
            return r.to_vec();
        }
        let s = &self.run.summary;
        match self.col("y") {
            Some(y) => y
                .iter()
                .map(|&y| {
                    if y <= s.bottom_hi {
                        "bottom"
                    } else if y > s.bulk_lo && y < s.bulk_hi {
                        "bulk"
                    } else if y >= s.bulk_hi {
                        "surface"
                    } else {
                        "other"
                    }
                    .to_string()
                })
                .collect(),
            None => vec![String::new(); self.n_rows()],
        }
    }
    /// Row indices whose region satisfies `pred`.
    pub fn rows_where(&self, pred: impl Fn(&str) -> bool) -> Vec<usize> {
        self.regions()
            .iter()
            .enumerate()
            .filter(|(_, r)| pred(r))
            .map(|(i, _)| i)
            .collect()
    }
    pub fn bulk_rows(&self) -> Vec<usize> {
        self.rows_where(|r| r == "bulk")
    }
    /// Bins outside the bottom layer (the paper's Fig. 2 "open" marks, y > 10), excluding the
    /// dilute top of the free-surface layer (ν < [`OUTER_NU_MIN`]), where T and the stresses are
    /// dominated by noise and the flow is no longer dense.
    pub fn outer_rows(&self) -> Vec<usize> {
        let nu = self.col("nu");
        self.rows_where(|r| r == "bulk" || r == "other" || r == "surface")
            .into_iter()
            .filter(|&i| nu.is_none_or(|n| n.get(i).is_some_and(|&x| x >= OUTER_NU_MIN)))
            .collect()
    }
    pub fn bottom_rows(&self) -> Vec<usize> {
        self.rows_where(|r| r == "bottom")
    }
    /// Values of a column at the given rows (None if the column is missing).
    pub fn pick(&self, name: &str, rows: &[usize]) -> Option<Vec<f64>> {
        let c = self.col(name)?;
        Some(
            rows.iter()
                .map(|&i| c.get(i).copied().unwrap_or(f64::NAN))
                .collect(),
        )
    }
    /// Errors of a column at the given rows (None if there is no `_err` column).
    pub fn pick_err(&self, name: &str, rows: &[usize]) -> Option<Vec<f64>> {
        let c = self.err(name)?;
        Some(
            rows.iter()
                .map(|&i| c.get(i).copied().unwrap_or(f64::NAN))
                .collect(),
        )
    }
    /// Bulk mean (value, 1σ) of a quantity: the measurement's own bulk average from the run
    /// summary when present, else the weighted mean of the profile's bulk bins.
    pub fn bulk(&self, name: &str) -> Option<(f64, f64)> {
        if let Some(&(v, e)) = self.run.summary.bulk.get(name) {
            if v.is_finite() {
                return Some((v, if e.is_finite() { e } else { f64::INFINITY }));
            }
        }
        let rows = self.bulk_rows();
        let v = self.pick(name, &rows)?;
        let e = self.pick_err(name, &rows);
        stats::weighted_mean(&v, e.as_deref())
    }
    /// Why this run is kept out of the fits, if it is.
    pub fn exclusion(&self) -> Option<String> {
        let s = &self.run.summary;
        let mut why = Vec::new();
        let class = self.regime();
        match class.regime {
            Regime::Steady | Regime::SlowlyDrifting => {}
            Regime::Crystallised => why.push(self.crystal_reason()),
            Regime::Accelerating | Regime::Decelerating | Regime::Unsettled | Regime::NotJudged => {
                why.push(format!(
                    "not steady: {} ({})",
                    class.regime.as_str(),
                    s.steady.detail
                ))
            }
            Regime::Creeping | Regime::Stopped => why.push(class.detail.clone()),
        }
        if self.bulk_rows().is_empty() {
            why.push("no bulk bins".to_string());
        }
        (!why.is_empty()).then(|| why.join("; "))
    }
    /// What the measurement's crystal flag saw, in words: the bulk mean |ψ6|, and the widest
    /// band of consecutive bins above the crystal threshold, with its heights and peak: a partly
    /// crystallised layer and a crystallised bulk read differently. The band is the one the
    /// measurement stored (`RunSummary::crystal_band`, with its threshold); for summaries without
    /// it, the profile is re-scanned with `dem::order::CRYSTAL_PSI6`.
    pub fn crystal_reason(&self) -> String {
        let bulk = self.run.summary.bulk.get("psi6").map(|x| x.0);
        let head = |bulk: Option<f64>| {
            format!(
                "crystallised: bulk ⟨|ψ6|⟩ = {}",
                bulk.map_or("n/a".into(), |b| format!("{b:.3}"))
            )
        };
        let band = |thr: f64, y_lo: f64, y_hi: f64, width: f64, peak: f64| {
            format!(
                "; widest band with |ψ6| > {thr}: y = {y_lo:.1}–{y_hi:.1} σ ({width:.1} σ, peak {peak:.3})"
            )
        };
        // The measurement stores the band it found; older summaries lack it, so re-scan the profile.
        if let Some(b) = &self.run.summary.crystal_band {
            return head(bulk) + &band(b.threshold, b.y_lo, b.y_hi, b.width, b.peak);
        }
        let thr = crate::dem::order::CRYSTAL_PSI6;
        let (Some(y), Some(psi)) = (self.col("y"), self.col("psi6")) else {
            return "crystallised (flagged by the measurement)".into();
        };
        let (mut best, mut cur): (Option<(usize, usize)>, Option<usize>) = (None, None);
        for i in 0..=psi.len() {
            let above = i < psi.len() && psi[i] > thr;
            match (above, cur) {
                (true, None) => cur = Some(i),
                (false, Some(a)) => {
                    if best.is_none_or(|(b0, b1)| i - a > b1 - b0) {
                        best = Some((a, i));
                    }
                    cur = None;
                }
                _ => {}
            }
        }
        let mut out = head(bulk);
        if let Some((a, b)) = best {
            let dy = if y.len() > 1 { y[1] - y[0] } else { 1.0 };
            let peak = psi[a..b].iter().copied().fold(f64::NAN, f64::max);
            out += &band(
                thr,
                y[a] - dy / 2.0,
                y[b - 1] + dy / 2.0,
                dy * (b - a) as f64,
                peak,
            );
        }
        out
    }
    pub fn usable(&self) -> bool {
        self.exclusion().is_none()
    }
    /// The run's one steadiness classification (see [`super::regime`]).
    pub fn regime(&self) -> RegimeVerdict {
        super::regime::classify_run(self.run)
    }
}
