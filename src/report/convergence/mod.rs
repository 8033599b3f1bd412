//! Speed against error: for studies whose grid varies a numerical setting
//! (`model.kn`, `run.dt`, `run.average`, `scene.L`, `measure.dy`), the cost of each setting (CPU
//! seconds and particle-steps) against its error in bulk ν, T/γ̇², S/N and the bulk velocity
//! profile, each measured against the most precise — by construction the most expensive — setting
//! of its one-dimensional sweep.
//!
//! Sweep families. Runs are grouped by every grid coordinate that is not a sweep axis (θ, H, BC,
//! …). In a group the base value of each sweep axis is its most frequent value, and a run belongs
//! to the family of axis `a` when it differs from the base in `a` only (the k_n family also lets
//! dt vary with k_n, so that steps per collision stay fixed). The base run belongs to every family.
//!
//! Reference. The most precise setting of the family: stiffest k_n (the hard-sphere end), smallest
//! dt, longest average, longest L, finest bin. It is the most expensive in particle-steps by
//! construction (with an "auto" transient the realised cost also contains the transient, which
//! fluctuates from run to run: it is plotted, but it does not pick the reference).
//!
//! Errors. Scalars: e = |x − x_ref|/|x_ref| with the 1σ noise of the difference
//! σ = √(σ_x² + σ_ref²)/|x_ref| from the block-average errors of `RunSummary.bulk` (or of the bulk
//! bins). A scalar is *inside the noise* when |x − x_ref| ≤ [`NOISE_K`] σ. Profile: both v_x(y)
//! interpolated linearly onto the bulk bin centres of the coarser of the two profiles, inside the
//! intersection of both bulk regions; e = RMS(Δv_x)/mean|v_x,ref|, σ = RMS(σ_Δ)/mean|v_x,ref|; inside
//! the noise when χ²/n = mean((Δ/σ_Δ)²) ≤ 1 + [`NOISE_K`]√(2/n) (the χ²_n/n distribution's mean plus
//! K standard deviations, bins taken as independent). Settings of the `run.average` and
//! `measure.dy` sweeps share (part of) their trajectory with the reference, so the differences are
//! correlated and σ overestimates their noise: "inside the noise" is then lenient.
//!
//! Recommendation. The cheapest (least precise) setting such that it and every more precise
//! setting of the family are usable (steady, not crystallised) and inside the noise in every
//! measurable quantity: for the k_n sweep this is the measured hard-sphere limit.
//!
//! Order of convergence in dt (dt sweep at fixed k_n). Per scalar, x(dt) = x₀ + C dt^p is fitted by
//! weighted least squares (x₀, C linear; p by a scan of χ² over [`P_RANGE`], 1σ interval from
//! Δχ² = 1). It is stated only when the data resolve a dt dependence: if a constant fits within
//! the 95 % χ² quantile, noise dominates and no order is stated.
use super::data::RunView;
use super::format::{fmt_num, fmt_sci, num};
use super::{RunResult, StudyResults};
use errors::{profile_error, scalar_error};
pub use order::fit_order;

mod errors;
mod order;
use serde_json::{json, Value};

/// The sweep axes and their precise direction (true: a larger value is more precise).
pub const SWEEP_AXES: [(&str, bool); 5] = [
    ("model.kn", true),
    ("run.dt", false),
    ("run.average", true),
    ("scene.L", true),
    ("measure.dy", false),
];

/// Coverage factor: a difference is inside the noise when |Δ| ≤ K σ_Δ (two-sided ≈ 95 % for
/// Gaussian noise).
pub const NOISE_K: f64 = 2.0;

/// Exponent range scanned by the dt-order fit.
pub const P_RANGE: (f64, f64) = (0.2, 6.0);

/// Compared quantities: (key, label). Scalars are `RunSummary.bulk` names; `vx_profile` is the
/// bulk velocity profile.
pub const QUANTITIES: [(&str, &str); 4] = [
    ("nu", "bulk ν"),
    ("T_over_gdot2", "bulk T/γ̇²"),
    ("S_over_N", "bulk S/N"),
    ("vx_profile", "v_x(y), bulk RMS"),
];

/// The error of one quantity of one setting against the family's reference.
#[derive(Debug, Clone, PartialEq)]
pub struct QError {
    pub quantity: String,
    /// Relative error (see the module doc); NaN when it cannot be measured.
    pub error: f64,
    /// Relative 1σ noise of the difference; NaN when unknown.
    pub noise: f64,
    /// Inside the noise (None: not measurable).
    pub inside: Option<bool>,
    /// On the family's Pareto front of (particle-steps, this error).
    pub pareto: bool,
    /// The setting's own value and 1σ (scalars; NaN for the profile).
    pub value: f64,
    pub value_err: f64,
}

/// One setting (run) of a sweep family.
#[derive(Debug, Clone, PartialEq)]
pub struct Setting {
    pub key: String,
    /// e.g. "kn=200000 dt=0.0001".
    pub label: String,
    /// Value of the family's axis.
    pub value: f64,
    /// run.dt of the setting (NaN if not a coordinate).
    pub dt: f64,
    pub cpu_s: f64,
    pub particle_steps: f64,
    pub reference: bool,
    /// Why the run cannot support a recommendation (unsteady, crystallised, no bulk).
    pub exclusion: Option<String>,
    pub errors: Vec<QError>,
    /// Usable and inside the noise in every measurable quantity (at least one).
    pub inside: bool,
}

/// Fit of x(dt) = x₀ + C dt^p for one scalar.
#[derive(Debug, Clone, PartialEq)]
pub struct OrderFit {
    pub quantity: String,
    pub n_points: usize,
    /// χ² of a constant (no dt dependence) and its 95 % quantile for n − 1 degrees of freedom.
    pub chi2_const: f64,
    pub chi2_const_95: f64,
    pub noise_dominated: bool,
    /// Order p and its 1σ interval (NaN when not stated; an end at the scan limit is a bound).
    pub order: f64,
    pub order_lo: f64,
    pub order_hi: f64,
    pub chi2_fit: f64,
    pub detail: String,
}

/// A one-dimensional sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct Family {
    /// Dotted path of the swept axis.
    pub axis: String,
    pub name: String,
    /// The fixed coordinates of the group (θ, H, BC, …).
    pub context: String,
    /// Least to most precise.
    pub settings: Vec<Setting>,
    pub reference: usize,
    /// Cheapest setting inside the noise (see the module doc).
    pub recommended: Option<usize>,
    pub statement: String,
    /// dt sweep only.
    pub orders: Vec<OrderFit>,
}

/// The speed-against-error analysis of a study.
#[derive(Debug, Clone, PartialEq)]
pub struct Convergence {
    pub families: Vec<Family>,
    /// Runs in no one-dimensional sweep (they differ from the base in several axes).
    pub unassigned: Vec<String>,
}

pub(super) fn coord<'a>(r: &'a RunResult, path: &str) -> Option<&'a str> {
    r.coords
        .iter()
        .find(|(p, _)| p == path)
        .map(|(_, v)| v.as_str())
}

fn same(a: &str, b: &str) -> bool {
    match (a.trim().parse::<f64>(), b.trim().parse::<f64>()) {
        (Ok(x), Ok(y)) => x == y || (x - y).abs() <= 1e-12 * x.abs().max(y.abs()),
        _ => a == b,
    }
}

pub(super) fn axis_value(r: &RunResult, path: &str) -> f64 {
    coord(r, path)
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(f64::NAN)
}

fn short(path: &str) -> &str {
    path.rsplit('.').next().unwrap_or(path)
}

/// True when the study's grid varies any sweep axis.
pub fn applies(study: &StudyResults) -> bool {
    SWEEP_AXES.iter().any(|(a, _)| {
        let mut vals: Vec<&str> = study.runs.iter().filter_map(|r| coord(r, a)).collect();
        vals.dedup_by(|x, y| same(x, y));
        let first = vals.first().copied();
        vals.iter().any(|v| first.is_some_and(|f| !same(v, f)))
    })
}

fn family_name(axis: &str, dt_varies: bool) -> String {
    match axis {
        "model.kn" if dt_varies => "stiffness k_n (dt scaled with k_n)".into(),
        "model.kn" => "stiffness k_n (fixed dt)".into(),
        "run.dt" => "time step dt (fixed k_n)".into(),
        "run.average" => "averaging time".into(),
        "scene.L" => "slope length L".into(),
        "measure.dy" => "bin width Δy".into(),
        a => a.into(),
    }
}

/// The speed-against-error analysis, or None when the study varies no sweep axis.
pub fn analyse(study: &StudyResults) -> Option<Convergence> {
    if !applies(study) {
        return None;
    }
    let is_axis = |p: &str| SWEEP_AXES.iter().any(|(a, _)| *a == p);
    // Groups by the non-sweep coordinates.
    let mut groups: Vec<(String, Vec<&RunResult>)> = Vec::new();
    for r in &study.runs {
        let ctx: Vec<String> = r
            .coords
            .iter()
            .filter(|(p, _)| !is_axis(p))
            .map(|(p, v)| format!("{}={v}", short(p)))
            .collect();
        let ctx = ctx.join(" ");
        match groups.iter_mut().find(|g| g.0 == ctx) {
            Some(g) => g.1.push(r),
            None => groups.push((ctx, vec![r])),
        }
    }
    let mut families = Vec::new();
    let mut unassigned = Vec::new();
    for (ctx, runs) in &groups {
        // Base value of each axis: the most frequent (first seen on ties).
        let mut base: Vec<(&str, Option<String>)> = Vec::new();
        for (a, _) in SWEEP_AXES {
            let mut counts: Vec<(String, usize)> = Vec::new();
            for r in runs {
                if let Some(v) = coord(r, a) {
                    match counts.iter_mut().find(|c| same(&c.0, v)) {
                        Some(c) => c.1 += 1,
                        None => counts.push((v.to_string(), 1)),
                    }
                }
            }
            let best = counts
                .iter()
                .enumerate()
                .max_by(|x, y| x.1 .1.cmp(&y.1 .1).then(y.0.cmp(&x.0)))
                .map(|(_, c)| c.0.clone());
            base.push((a, best));
        }
        let diff = |r: &RunResult| -> Vec<&str> {
            base.iter()
                .filter(|(a, b)| match (coord(r, a), b) {
                    (Some(v), Some(b)) => !same(v, b),
                    _ => false,
                })
                .map(|(a, _)| *a)
                .collect()
        };
        let mut members: Vec<(&str, Vec<&RunResult>)> = Vec::new();
        let mut bases: Vec<&RunResult> = Vec::new();
        for r in runs {
            let d = diff(r);
            let fam = match d.as_slice() {
                [] => {
                    bases.push(r);
                    continue;
                }
                ["model.kn"] | ["model.kn", "run.dt"] => "model.kn",
                [a] => a,
                _ => {
                    unassigned.push(format!(
                        "{} (differs from the base in {})",
                        RunView::new(r).name(),
                        d.join(", ")
                    ));
                    continue;
                }
            };
            match members.iter_mut().find(|m| m.0 == fam) {
                Some(m) => m.1.push(r),
                None => members.push((fam, vec![r])),
            }
        }
        for (axis, mut rs) in members {
            if let Some(b) = bases.first() {
                rs.push(b);
            }
            let larger = SWEEP_AXES
                .iter()
                .find(|(a, _)| *a == axis)
                .is_some_and(|x| x.1);
            let dt_varies = axis == "model.kn" && {
                let d: Vec<f64> = rs.iter().map(|r| axis_value(r, "run.dt")).collect();
                d.iter().any(|x| x.is_finite() && Some(x) != d.first())
            };
            // Least to most precise.
            rs.sort_by(|a, b| {
                let (x, y) = (axis_value(a, axis), axis_value(b, axis));
                if larger {
                    x.total_cmp(&y)
                } else {
                    y.total_cmp(&x)
                }
            });
            families.push(build_family(axis, family_name(axis, dt_varies), ctx, &rs));
        }
    }
    Some(Convergence {
        families,
        unassigned,
    })
}

fn build_family(axis: &str, name: String, ctx: &str, rs: &[&RunResult]) -> Family {
    let refr = *rs.last().expect("a family has runs");
    let ri = rs.len() - 1;
    let mut settings: Vec<Setting> = rs
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let errors: Vec<QError> = QUANTITIES
                .iter()
                .map(|(q, _)| {
                    if *q == "vx_profile" {
                        profile_error(r, refr)
                    } else {
                        scalar_error(r, refr, q)
                    }
                })
                .collect();
            let exclusion = RunView::new(r).exclusion();
            let known: Vec<bool> = errors.iter().filter_map(|e| e.inside).collect();
            let inside = exclusion.is_none() && !known.is_empty() && known.iter().all(|&b| b);
            let v = axis_value(r, axis);
            let mut label = if axis == "model.kn" || axis == "run.dt" {
                format!("{}={}", short(axis), fmt_sci(v))
            } else {
                format!("{}={}", short(axis), fmt_num(v))
            };
            if axis == "model.kn" {
                let dt = axis_value(r, "run.dt");
                if dt.is_finite() {
                    label += &format!(" dt={}", fmt_sci(dt));
                }
            }
            Setting {
                key: r.key.clone(),
                label,
                value: axis_value(r, axis),
                dt: axis_value(r, "run.dt"),
                cpu_s: r.wall_s,
                particle_steps: r.particle_steps,
                reference: i == ri,
                exclusion,
                errors,
                inside,
            }
        })
        .collect();
    // Pareto front per quantity: no cheaper-or-equal setting has a smaller error.
    for q in 0..QUANTITIES.len() {
        for i in 0..settings.len() {
            let (ci, ei) = (settings[i].particle_steps, settings[i].errors[q].error);
            if !ei.is_finite() {
                continue;
            }
            let dominated = settings.iter().enumerate().any(|(j, s)| {
                let (cj, ej) = (s.particle_steps, s.errors[q].error);
                j != i && ej.is_finite() && cj <= ci && ej <= ei && (cj < ci || ej < ei)
            });
            settings[i].errors[q].pareto = !dominated;
        }
    }
    // Cheapest setting such that it and every more precise one are inside the noise.
    let mut recommended = None;
    if settings[ri].exclusion.is_none() {
        for i in (0..settings.len()).rev() {
            if settings[i].inside {
                recommended = Some(i);
            } else {
                break;
            }
        }
    }
    let statement = statement(axis, &settings, ri, recommended);
    let mut orders = Vec::new();
    if axis == "run.dt" {
        for (q, _) in QUANTITIES.iter().filter(|q| q.0 != "vx_profile") {
            let k = QUANTITIES.iter().position(|x| x.0 == *q).unwrap_or(0);
            let pts: Vec<(f64, f64, f64)> = settings
                .iter()
                .filter(|s| s.exclusion.is_none())
                .map(|s| (s.dt, s.errors[k].value, s.errors[k].value_err))
                .filter(|p| p.0.is_finite() && p.0 > 0.0 && p.1.is_finite())
                .collect();
            orders.push(fit_order(q, &pts));
        }
    }
    Family {
        axis: axis.into(),
        name,
        context: ctx.into(),
        settings,
        reference: ri,
        recommended,
        statement,
        orders,
    }
}

/// The reasons of an exclusion without their parenthesised details ("not steady; crystallised").
pub fn brief(w: &str) -> String {
    let mut out = String::new();
    let mut depth = 0usize;
    for c in w.chars() {
        match c {
            '(' => depth += 1,
            ')' => depth = depth.saturating_sub(1),
            _ if depth == 0 => out.push(c),
            _ => {}
        }
    }
    out.split(';')
        .map(|r| r.trim())
        .filter(|r| !r.is_empty())
        .collect::<Vec<_>>()
        .join("; ")
}

fn failing(s: &Setting) -> String {
    if let Some(w) = &s.exclusion {
        return format!("{} is not usable ({})", s.label, brief(w));
    }
    let bad: Vec<String> = s
        .errors
        .iter()
        .zip(QUANTITIES.iter())
        .filter(|(e, _)| e.inside == Some(false))
        .map(|(e, (_, l))| {
            format!(
                "{l} off by {:.2} % (noise 1σ {:.2} %)",
                100.0 * e.error,
                100.0 * e.noise
            )
        })
        .collect();
    if bad.is_empty() {
        format!("{}: no quantity could be compared", s.label)
    } else {
        format!("{}: {}", s.label, bad.join(", "))
    }
}

fn statement(axis: &str, st: &[Setting], ri: usize, rec: Option<usize>) -> String {
    let r = &st[ri];
    let Some(k) = rec else {
        return format!(
            "No recommendation: the reference {} is not usable ({}; details in the Runs table and summary.json).",
            r.label,
            brief(r.exclusion.as_deref().unwrap_or_default())
        );
    };
    let what = match axis {
        "model.kn" => "Measured hard-sphere limit",
        "run.dt" => "Largest time step inside the noise",
        "run.average" => "Shortest averaging time inside the noise",
        "scene.L" => "Shortest slope inside the noise",
        "measure.dy" => "Coarsest bin width inside the noise",
        _ => "Cheapest setting inside the noise",
    };
    let next = (k > 0).then(|| failing(&st[k - 1]));
    // Cheaper settings than the failing one that agree in every quantity: the miss does not
    // grow as the setting coarsens (dt = 2e-4 agreed where 5e-5 missed; review of session 18).
    let agree: Vec<&str> = st[..k.saturating_sub(1)]
        .iter()
        .filter(|s| s.inside && !s.reference)
        .map(|s| s.label.as_str())
        .collect();
    let non_monotonic = if agree.is_empty() {
        String::new()
    } else {
        format!(
            " Cheaper settings agree nonetheless: {}. A miss that does not grow as the setting coarsens is more likely noise (within-run errors, not checked by replicas, underestimate by up to 1.5–2×) than an effect of the setting.",
            agree.join(", ")
        )
    };
    if k == ri {
        return format!(
            "{what}: not reached below the reference — the next cheaper setting does not agree with {} within the noise ({}).{non_monotonic}",
            r.label,
            next.unwrap_or_default()
        );
    }
    let s = &st[k];
    let saving = if s.particle_steps > 0.0 && r.particle_steps > s.particle_steps {
        format!(
            ", {:.1}× fewer particle-steps than the reference",
            r.particle_steps / s.particle_steps
        )
    } else {
        String::new()
    };
    let bound = if axis == "model.kn" {
        format!(" (k_n ≥ {})", fmt_sci(s.value))
    } else {
        String::new()
    };
    format!(
        "{what}: {}{bound} — it and every more precise setting agree with the reference {} within {NOISE_K}σ in every measured quantity{saving}.{}",
        s.label,
        r.label,
        next.map_or(String::new(), |n| format!(" The next cheaper setting does not: {n}.")),
    ) + &non_monotonic
}

/// The analysis as JSON for summary.json (non-finite numbers as null).
pub fn to_json(c: &Convergence) -> Value {
    json!({
        "noise_k": NOISE_K,
        "quantities": QUANTITIES.iter().map(|q| q.0).collect::<Vec<_>>(),
        "unassigned": c.unassigned,
        "families": c.families.iter().map(|f| json!({
            "axis": f.axis,
            "name": f.name,
            "context": f.context,
            "reference": f.settings[f.reference].key,
            "recommended": f.recommended.map(|k| f.settings[k].key.clone()),
            "recommended_label": f.recommended.map(|k| f.settings[k].label.clone()),
            "recommended_value": f.recommended.map(|k| num(f.settings[k].value)),
            "statement": f.statement,
            "settings": f.settings.iter().map(|s| json!({
                "key": s.key,
                "label": s.label,
                "value": num(s.value),
                "dt": num(s.dt),
                "cpu_s": num(s.cpu_s),
                "particle_steps": num(s.particle_steps),
                "reference": s.reference,
                "excluded": s.exclusion,
                "inside_noise": s.inside,
                "errors": s.errors.iter().map(|e| json!({
                    "quantity": e.quantity,
                    "error": num(e.error),
                    "noise": num(e.noise),
                    "inside": e.inside,
                    "pareto": e.pareto,
                    "value": num(e.value),
                    "value_err": num(e.value_err),
                })).collect::<Vec<_>>(),
            })).collect::<Vec<_>>(),
            "dt_order": f.orders.iter().map(|o| json!({
                "quantity": o.quantity,
                "n_points": o.n_points,
                "chi2_const": num(o.chi2_const),
                "chi2_const_95": num(o.chi2_const_95),
                "noise_dominated": o.noise_dominated,
                "order": num(o.order),
                "order_lo": num(o.order_lo),
                "order_hi": num(o.order_hi),
                "chi2_fit": num(o.chi2_fit),
                "detail": o.detail,
            })).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::synthetic::{convergence_study, NumSettings};

    fn fam<'a>(c: &'a Convergence, axis: &str) -> &'a Family {
        c.families
            .iter()
            .find(|f| f.axis == axis)
            .unwrap_or_else(|| panic!("no family {axis}"))
    }

    fn rec_value(f: &Family) -> Option<f64> {
        f.recommended.map(|k| f.settings[k].value)
    }

    #[test]
    fn families_and_references() {
        let c = analyse(&convergence_study(&|_| 0.0, 0.002)).expect("applies");
        assert!(c.unassigned.is_empty(), "{:?}", c.unassigned);
        let want = [
            ("model.kn", 5, 2e6),
            ("run.dt", 4, 2.5e-5),
            ("run.average", 3, 1000.0),
            ("scene.L", 3, 100.0),
            ("measure.dy", 3, 0.5),
        ];
        assert_eq!(c.families.len(), want.len());
        for (axis, n, refv) in want {
            let f = fam(&c, axis);
            assert_eq!(f.settings.len(), n, "{axis}");
            assert_eq!(f.settings[f.reference].value, refv, "{axis}");
            assert!(f.settings[f.reference].reference);
        }
        // No-shift study: every setting is the reference exactly, so every family recommends its
        // cheapest setting.
        for f in &c.families {
            assert_eq!(f.recommended, Some(0), "{}: {}", f.name, f.statement);
        }
        // A paper-like study (θ, H, BC only) gets no convergence section.
        let p = crate::report::synthetic::synthetic_study(
            &crate::report::synthetic::SynthOptions::paper_like(),
        );
        assert!(analyse(&p).is_none());
    }

    #[test]
    fn hard_sphere_limit_is_found() {
        // Quantities converge as 1 + A √(2e5/k_n) with A = 1 %, 1σ errors 0.2 %: against
        // k_n = 2e6 the relative error is A(√(2e5/k_n) − √0.1)/(1 + A√0.1) and the 2σ noise of the
        // difference is ≈ 2·0.2 %·√2 = 0.566 %. k_n = 6e5: 0.260 % (inside); 2e5: 0.682 % (outside).
        let a = 0.01;
        let c = analyse(&convergence_study(
            &|s: &NumSettings| a * (2e5 / s.kn).sqrt(),
            0.002,
        ))
        .unwrap();
        let f = fam(&c, "model.kn");
        let e =
            |kn: f64| (a * ((2e5 / kn).sqrt() - 0.1f64.sqrt())).abs() / (1.0 + a * 0.1f64.sqrt());
        for s in &f.settings {
            let want = e(s.value);
            for q in 0..3 {
                assert!((s.errors[q].error - want).abs() < 1e-9, "{} {q}", s.label);
            }
        }
        assert_eq!(rec_value(f), Some(6e5), "{}", f.statement);
        assert!(f.statement.contains("k_n ≥ 6e5"), "{}", f.statement);
        assert!(f.statement.contains("kn=2e5"), "{}", f.statement);
        // Costs rise and errors fall along the sweep: every setting is on the Pareto front.
        assert!(f.settings.iter().all(|s| s.errors[0].pareto));
    }

    #[test]
    fn pareto_front_drops_dominated_setting() {
        // L = 40 costs more than L = 20 and is further from L = 100: dominated.
        let c = analyse(&convergence_study(
            &|s: &NumSettings| match s.length {
                40.0 => 0.02,
                100.0 => 0.0,
                _ => 0.01,
            },
            0.001,
        ))
        .unwrap();
        let f = fam(&c, "scene.L");
        let by = |l: f64| f.settings.iter().find(|s| s.value == l).unwrap();
        assert!(by(20.0).errors[0].pareto);
        assert!(!by(40.0).errors[0].pareto);
        assert!(by(100.0).errors[0].pareto);
        assert_eq!(rec_value(f), Some(100.0), "{}", f.statement);
    }

    #[test]
    fn second_order_in_dt_is_measured() {
        // x(dt) = x∞ (1 + 0.02 (dt/1e-4)²), errors 0.01 %: p = 2 exactly.
        let c = analyse(&convergence_study(
            &|s: &NumSettings| 0.02 * (s.dt / 1e-4).powi(2),
            1e-4,
        ))
        .unwrap();
        let f = fam(&c, "run.dt");
        assert_eq!(f.orders.len(), 3);
        for o in &f.orders {
            assert!(!o.noise_dominated, "{}", o.detail);
            // Scan step 0.01: the best exponent is within one step of 2.
            assert!((o.order - 2.0).abs() <= 0.011, "{}", o.detail);
            assert!(o.order_lo <= 2.0 && o.order_hi >= 2.0, "{}", o.detail);
        }
        // dt = 5e-5 is off by 0.02·(0.25 − 0.0625) = 0.375 %, far outside 2·√2·0.01 %.
        assert_eq!(f.recommended, Some(f.reference), "{}", f.statement);
        assert!(f.statement.contains("not reached"), "{}", f.statement);
    }

    #[test]
    fn first_order_with_noise() {
        // A first-order law seen through noise that still resolves it: p near 1, interval covers 1.
        let c = analyse(&convergence_study(
            &|s: &NumSettings| 0.05 * (s.dt / 1e-4),
            0.002,
        ))
        .unwrap();
        for o in &fam(&c, "run.dt").orders {
            assert!(o.order_lo <= 1.0 && o.order_hi >= 1.0, "{}", o.detail);
        }
    }

    #[test]
    fn below_noise_everywhere() {
        // Shifts of 10⁻⁵ against 0.2 % errors: everything agrees, noise dominates the dt fit.
        let c = analyse(&convergence_study(
            &|s: &NumSettings| 1e-5 * (s.dt / 1e-4) + 1e-5 * (2e5 / s.kn),
            0.002,
        ))
        .unwrap();
        for f in &c.families {
            assert_eq!(f.recommended, Some(0), "{}: {}", f.name, f.statement);
        }
        for o in &fam(&c, "run.dt").orders {
            assert!(o.noise_dominated && o.order.is_nan(), "{}", o.detail);
            assert!(o.detail.contains("noise dominates"));
        }
        let j = serde_json::to_string(&to_json(&c)).unwrap();
        assert!(j.contains("\"noise_dominated\":true") && j.contains("\"order\":null"));
    }

    #[test]
    fn brief_drops_parenthesised_details() {
        assert_eq!(
            brief("not steady (window 1–2 τ: a (b); c); crystallised (ψ6 above threshold)"),
            "not steady; crystallised"
        );
    }

    #[test]
    fn unusable_reference_gives_no_recommendation() {
        let mut st = convergence_study(&|_| 0.0, 0.002);
        for r in st.runs.iter_mut() {
            if r.coords
                .iter()
                .any(|(p, v)| p == "model.kn" && v == "2000000")
            {
                r.summary.steady.steady = false;
                r.summary.steady.detail = "ke still rising".into();
            }
        }
        let c = analyse(&st).unwrap();
        let f = fam(&c, "model.kn");
        assert_eq!(f.recommended, None);
        assert!(f.statement.contains("not usable"), "{}", f.statement);
    }
}
