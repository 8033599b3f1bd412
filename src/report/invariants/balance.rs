//! Balances of stress and energy flux in the bulk: S/N = tan θ (momentum), ∂_y q ≪ S γ̇ measured
//! and from the f4 estimate, and the closure −∂_y q + S γ̇ − Γ = 0 (energy).
use super::*;

/// One run's outcome in a balance check: its value ± error, its threshold, whether it passes and
/// how badly it misses (the largest `badness` is the check's headline value).
struct Outcome {
    value: f64,
    err: f64,
    thr: f64,
    badness: f64,
    pass: bool,
}

/// The per-run rows of a balance check, shared so that the checks differ only in what they
/// measure: a detail-table row and a detail line per run, the verdict over all runs, the worst run.
#[derive(Default)]
struct PerRun {
    rows: Vec<CheckRow>,
    lines: Vec<String>,
    failed: bool,
    worst: Option<Outcome>,
}

impl PerRun {
    fn push(&mut self, v: &RunView, o: Outcome, allowed: String, line: String) {
        self.failed |= !o.pass;
        self.rows
            .push(row(v, o.value, o.err, allowed, Some(o.pass)));
        self.lines.push(line);
        if self.worst.as_ref().is_none_or(|w| o.badness > w.badness) {
            self.worst = Some(o);
        }
    }

    /// The invariant: the worst run's value against its threshold, `detail` given the runs' lines
    /// joined; not evaluated (`why`, against `thr`) when no run had the data.
    fn finish(
        self,
        name: &str,
        thr: f64,
        why: &str,
        detail: impl FnOnce(String) -> String,
    ) -> Invariant {
        let out = match self.worst {
            None => na(name, thr, why),
            Some(w) => inv(
                name,
                w.value,
                w.err,
                w.thr,
                !self.failed,
                detail(self.lines.join("; ")),
            ),
        };
        with_rows(out, self.rows)
    }
}

/// An equality within `thr`: |value| ≤ thr, missed by |value|/thr.
fn within(value: f64, err: f64, thr: f64) -> Outcome {
    Outcome {
        value,
        err,
        thr,
        badness: value.abs() / thr,
        pass: value.abs() <= thr,
    }
}

/// A bound |x| + 2σ ≤ `max` on one run's bulk ratio `m` ± `e`.
fn bound(max: f64, m: f64, e: f64) -> Outcome {
    let badness = m.abs() + 2.0 * e;
    Outcome {
        value: m,
        err: e,
        thr: max,
        badness,
        pass: badness <= max,
    }
}

pub(super) fn check_dq_measured(runs: &[RunView], set: &ReportSettings) -> Invariant {
    let max = set.dq_ratio_max;
    let mut per = PerRun::default();
    for v in runs {
        if let Some((m, e)) = bulk_of(v, "dq_over_Sgdot") {
            let line = format!("{}: {} ± {}", v.label(), g(m), g(e));
            per.push(v, bound(max, m, e), format!("|x| + 2σ {}", le(max)), line);
        }
    }
    per.finish(
        "heat_flux_measured",
        max,
        "no usable run has a measured ∂_y q profile",
        |lines| {
            format!(
                "bulk mean of the measured ∂_y q/(S γ̇); passes when |mean| + 2σ ≤ {}: {lines}",
                g(max)
            )
        },
    )
}

/// The paper's estimate: q = −f4(ν) T^½ ∂_y T from the measured ν and T profiles, then ∂_y q by
/// central differences, divided by S γ̇ bin by bin, averaged over the bulk.
pub(super) fn check_dq_f4(
    runs: &[RunView],
    set: &ReportSettings,
    tp: &TheoryParams,
    an: &mut Analysis,
) -> Invariant {
    let max = set.dq_ratio_max;
    let mut per = PerRun::default();
    for v in runs {
        let all: Vec<usize> = (0..v.n_rows()).collect();
        let (Some(y), Some(nu), Some(t), Some(s), Some(gd)) = (
            v.pick("y", &all),
            v.pick("nu", &all),
            v.pick("T", &all),
            v.pick("S", &all),
            v.pick("shear_rate", &all),
        ) else {
            continue;
        };
        let p = &tp.for_run(v.run);
        let dtdy = stats::derivative(&y, &t);
        let q: Vec<f64> = (0..y.len())
            .map(|i| match kinetic::f4(nu[i], p) {
                Ok(f4) if t[i] > 0.0 => -f4 * t[i].sqrt() * dtdy[i],
                _ => f64::NAN,
            })
            .collect();
        let dq = stats::derivative(&y, &q);
        let ratio: Vec<f64> = (0..y.len()).map(|i| dq[i] / (s[i] * gd[i])).collect();
        let bulk: Vec<f64> = v.bulk_rows().iter().map(|&i| ratio[i]).collect();
        an.dq_f4.insert(v.run.key.clone(), ratio);
        if let Some((m, e)) = stats::weighted_mean(&bulk, None) {
            let line = format!("{}: {} ± {}", v.label(), g(m), g(e));
            per.push(v, bound(max, m, e), format!("|x| + 2σ {}", le(max)), line);
        }
    }
    let mut out = per.finish(
        "heat_flux_f4_estimate",
        max,
        "no usable run has ν, T, S and γ̇ profiles in the bulk",
        |lines| {
            format!(
                "∂_y q/(S γ̇) with q = −f4 T^½ ∂_y T (f4: 2D Enskog form, see theory docs), bulk mean ± standard error over bins; passes when |mean| + 2σ ≤ {}: {lines}",
                g(max)
            )
        },
    );
    // The f4 estimate is NaN where f4 is undefined: a NaN worst run cannot pass.
    out.pass &= out.value.is_finite();
    out
}

pub(super) fn check_momentum(views: &[RunView], set: &ReportSettings, all: bool) -> Invariant {
    let mut per = PerRun::default();
    for v in views.iter().filter(|v| all || v.regime().regime.usable()) {
        let Some((r, e)) = bulk_of(v, "S_over_N").or_else(|| bulk_of(v, "mu")) else {
            continue;
        };
        let tan = v.run.theta_deg.to_radians().tan();
        let dev = r / tan - 1.0;
        let unc = e / tan;
        let thr = set.stress_ratio_tol.max(2.0 * unc);
        let o = within(dev, unc, thr);
        let line = format!(
            "{}: S/N = {} ± {} vs tan θ = {} ({}{})",
            v.label(),
            g(r),
            g(e),
            g(tan),
            g(dev),
            if o.pass { "" } else { " FAILS" }
        );
        per.push(v, o, format!("|S/N / tan θ − 1| {}", le(thr)), line);
    }
    per.finish(
        "momentum_balance",
        set.stress_ratio_tol,
        "no steady run with bulk S and N",
        |lines| {
            format!(
                "relative deviation S/N / tan θ − 1 in the bulk (allowed max({}, 2σ)): {lines}",
                g(set.stress_ratio_tol)
            )
        },
    )
}

/// Steady energy balance −∂_y q + S γ̇ − Γ = 0 in the bulk, relative to S γ̇: a check of the
/// measurement (q, S, γ̇ and Γ are measured independently).
pub(super) fn check_energy(views: &[RunView], set: &ReportSettings, all: bool) -> Invariant {
    let mut per = PerRun::default();
    for v in views.iter().filter(|v| all || v.regime().regime.usable()) {
        let r = v.bulk("energy_residual_over_Sgdot").or_else(|| {
            let rows = v.bulk_rows();
            let (dq, s, gd, d) = (
                v.pick("dq_dy", &rows)?,
                v.pick("S", &rows)?,
                v.pick("shear_rate", &rows)?,
                v.pick("dissipation", &rows)?,
            );
            let prod: Vec<f64> = s.iter().zip(&gd).map(|(a, b)| a * b).collect();
            let res: Vec<f64> = (0..rows.len()).map(|i| -dq[i] + prod[i] - d[i]).collect();
            let (m, e) = stats::weighted_mean(&res, None)?;
            let p = stats::mean(&prod)?;
            Some((m / p, e / p.abs()))
        });
        let Some((r, e)) = r else { continue };
        let o = within(r, e, set.energy_tol.max(2.0 * e));
        let line = format!(
            "{}: {} ± {}{}",
            v.label(),
            g(r),
            g(e),
            if o.pass { "" } else { " FAILS" }
        );
        let allowed = le(o.thr);
        per.push(v, o, allowed, line);
    }
    per.finish(
        "energy_balance",
        set.energy_tol,
        "no steady run with q, S, γ̇ and Γ profiles",
        |lines| {
            format!(
                "bulk (−∂_y q + S γ̇ − Γ)/(S γ̇), allowed max({}, 2σ): {lines}",
                g(set.energy_tol)
            )
        },
    )
}
