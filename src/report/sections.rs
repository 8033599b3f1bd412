//! The report's detail sections, as [`Block`]s: the invariants as collapsible tables, the
//! tan θ(ν) mismatch, the runs, the replicas' calibration, speed against error, the theory used.
use super::convergence::{self, Family, NOISE_K, QUANTITIES};
use super::data::RunView;
use super::format::{fmt_num, g};
use super::render::{verdict, Block};
use super::{Invariant, Report, StudyResults};
use crate::theory::kinetic::{self, PAPER_TROT_FACTORS};

/// The ± 1σ cell: "—" for a value that has no statistical error by its nature (a fit residual,
/// a count), "n/a" where the value itself is missing.
fn err_text(value: f64, err: f64) -> String {
    match (value.is_finite(), err.is_finite()) {
        (_, true) => g(err),
        (true, false) => "—".into(),
        (false, false) => "n/a".into(),
    }
}

/// Every invariant as a collapsible table (run, value, ± 1σ, allowed, verdict), in the order of
/// the analysis; the summary line gives the verdict and the worst case, the prose follows the table.
pub fn invariant_blocks(b: &mut Vec<Block>, inv: &[Invariant]) {
    b.push(Block::H(2, "Invariants".into()));
    b.push(Block::P("Each check of the paper's claims, with its worst case in the summary line; open it for the table per run (or pair of runs), ordered by θ, H, BC. Allowed: the check's bound, widened to 2σ of the run's own error where that is larger. ± 1σ \"—\": a quantity without a statistical error (a fit residual or a count).".into()));
    for i in inv {
        // What it measures first, the code name (as in summary.json) after; no "n/a ± n/a"
        // for a check without a value.
        let what =
            super::claims::title(&i.name).map_or(i.name.clone(), |t| format!("{t} ({})", i.name));
        let count = i.value.fract() == 0.0 && i.uncertainty == 0.0;
        let value = if count {
            format!(": {}", fmt_num(i.value))
        } else if i.value.is_finite() {
            match err_text(i.value, i.uncertainty) {
                e if e == "—" => format!(": {}", g(i.value)),
                e => format!(": {} ± {e}", g(i.value)),
            }
        } else {
            String::new()
        };
        let threshold = if i.name.starts_with("T_rot_over_T_theta_") && i.threshold.is_finite() {
            format!(" (the paper's {})", g(i.threshold))
        } else if i.threshold.is_finite() {
            let t = if count {
                fmt_num(i.threshold)
            } else {
                g(i.threshold)
            };
            format!(" (threshold {t})")
        } else {
            String::new()
        };
        let head = format!("{what} — {}{value}{threshold}", verdict(i));
        let mut inner = Vec::new();
        let rows: Vec<Vec<String>> = if i.rows.is_empty() {
            vec![vec![
                "pooled over the runs used".into(),
                g(i.value),
                err_text(i.value, i.uncertainty),
                g(i.threshold),
                verdict(i).into(),
            ]]
        } else {
            i.rows
                .iter()
                .map(|r| {
                    vec![
                        r.run.clone(),
                        g(r.value),
                        err_text(r.value, r.error),
                        r.allowed.clone(),
                        match r.pass {
                            Some(true) => "PASS".into(),
                            Some(false) => "FAIL".into(),
                            None => "—".into(),
                        },
                    ]
                })
                .collect()
        };
        inner.push(Block::Table(
            ["run", "value", "± 1σ", "allowed", "verdict"]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            rows,
        ));
        inner.push(Block::P(i.detail.clone()));
        b.push(Block::Details(head, verdict(i).to_string(), inner));
    }
}

pub fn mismatch_blocks(b: &mut Vec<Block>, rep: &Report) {
    let an = &rep.an;
    b.push(Block::H(2, "The tan θ(ν) mismatch".into()));
    let sim = an
        .invariants
        .iter()
        .find(|i| i.name == "dnu_dtheta_simulation");
    let th = an.invariants.iter().find(|i| i.name == "dnu_dtheta_theory");
    b.push(Block::P(format!(
        "The paper's central finding: in the simulation the bulk ν falls as θ rises, while the kinetic-theory relation tan θ = √(f2 f3)/f1 gives ν rising with θ, because the measured dissipation S γ̇/T^{{3/2}} diverges more weakly at ν_c than f3. Here: simulation dν/dθ = {} ± {} per degree; theory dν/dθ = {} ± {} per degree at the measured density and T̃/T.",
        sim.map_or("n/a".into(), |i| g(i.value)),
        sim.map_or("n/a".into(), |i| g(i.uncertainty)),
        th.map_or("n/a".into(), |i| g(i.value)),
        th.map_or("n/a".into(), |i| g(i.uncertainty)),
    )));
    let mut rows = Vec::new();
    for (th, t, roots) in &an.branches {
        rows.push(vec![
            fmt_num(*th),
            g(*t),
            if roots.is_empty() {
                "no solution".into()
            } else {
                roots.iter().map(|r| g(*r)).collect::<Vec<_>>().join(", ")
            },
        ]);
    }
    if !rows.is_empty() {
        b.push(Block::P("Every branch of ν(θ) from tan θ = √(f2 f3)/f1 (bracketing on a fine ν grid + bisection):".into()));
        b.push(Block::Table(
            vec!["θ [°]".into(), "t = T̃/T".into(), "ν roots".into()],
            rows,
        ));
    }
    let mut rows = Vec::new();
    for (th, m, e, pf) in &an.trot_by_theta {
        rows.push(vec![fmt_num(*th), g(*m), g(*e), pf.map_or("—".into(), g)]);
    }
    if !rows.is_empty() {
        b.push(Block::P(format!(
            "Measured bulk T̃/T (least-squares factor T̃ ≈ f T) beside the paper's factors {}:",
            PAPER_TROT_FACTORS
                .iter()
                .map(|(t, f)| format!("{f} ({}°)", fmt_num(*t)))
                .collect::<Vec<_>>()
                .join(", ")
        )));
        b.push(Block::Table(
            vec![
                "θ [°]".into(),
                "fitted T̃/T".into(),
                "± 1σ".into(),
                "paper".into(),
            ],
            rows,
        ));
    }
}

/// The start watchdog's record in one cell: restarts made (with what each restart saw and the τ
/// discarded), or what it only recorded (`random`/`bagnold` starts), "0" when it saw nothing, "n/a"
/// when no record was stored.
fn watchdog_cell(w: Option<&serde_json::Value>) -> String {
    let Some(w) = w else {
        return "n/a".into();
    };
    let events = w
        .get("events")
        .and_then(|e| e.as_array())
        .cloned()
        .unwrap_or_default();
    let restarts = w.get("attempt").and_then(|a| a.as_u64()).unwrap_or(0);
    let states: Vec<String> = events
        .iter()
        .map(|e| {
            let st = e.get("state").and_then(|s| s.as_str()).unwrap_or("?");
            let t = e
                .get("check")
                .and_then(|c| c.get("t"))
                .and_then(|t| t.as_f64());
            let band = e
                .get("check")
                .and_then(|c| c.get("band"))
                .and_then(|b| b.as_f64());
            let mut s = st.to_string();
            if let Some(t) = t {
                s += &format!(" at {} τ", fmt_num(t));
            }
            if let Some(b) = band.filter(|b| *b > 0.0) {
                s += &format!(", band {} σ", fmt_num(b));
            }
            s
        })
        .collect();
    if restarts > 0 {
        let disc = w.get("discarded").and_then(|d| d.as_f64()).unwrap_or(0.0);
        format!(
            "{restarts} ({}; {} τ discarded)",
            states.join("; "),
            fmt_num(disc)
        )
    } else if !states.is_empty() {
        format!("0 (seen: {})", states.join("; "))
    } else {
        "0".into()
    }
}

/// One paragraph on the transients: how many runs ended their `"auto"` transient steady, the
/// median and the longest time to steady among them, how many ran to `transient_max`, and how
/// many the start watchdog restarted (with the τ it discarded). `None` without auto transients.
pub(crate) fn transients_note(study: &StudyResults) -> Option<String> {
    let mut steady: Vec<f64> = Vec::new();
    let mut at_max = 0usize;
    for r in &study.runs {
        match RunView::new(r).transient() {
            Some(t) if t.auto && t.at_max => at_max += 1,
            Some(t) if t.auto => steady.push(t.length),
            _ => {}
        }
    }
    if steady.is_empty() && at_max == 0 {
        return None;
    }
    steady.sort_by(f64::total_cmp);
    let median = super::replicas::median_sorted(&steady);
    let (mut restarted, mut restarts, mut discarded) = (0usize, 0u64, 0.0);
    for r in &study.runs {
        let Some(w) = &r.watchdog else { continue };
        let k = w.get("attempt").and_then(|a| a.as_u64()).unwrap_or(0);
        if k > 0 {
            restarted += 1;
            restarts += k;
            discarded += w.get("discarded").and_then(|d| d.as_f64()).unwrap_or(0.0);
        }
    }
    let mut s = format!(
        "Transients (\"auto\"): {} of {} runs reached a steady verdict",
        steady.len(),
        steady.len() + at_max
    );
    if let Some(worst) = steady.last() {
        s += &format!(
            ", after a median {} τ and at most {} τ",
            fmt_num(median.round()),
            fmt_num(worst.round())
        );
    }
    s += &format!(
        "; {at_max} ran to `transient_max` without one. The start watchdog restarted {restarted} run(s) \
         ({restarts} restart(s) in all, {} τ of discarded transients).",
        fmt_num(discarded.round())
    );
    Some(s)
}

pub fn runs_blocks(b: &mut Vec<Block>, rep: &Report) {
    let study = rep.study;
    b.push(Block::H(2, "Runs".into()));
    b.push(Block::P(
        "One steadiness story per run: `regime` is the single classification (steady, slowly drifting, accelerating, decelerating, crystallised, creeping, stopped, not judged) of the averaging window, from the half-to-half drift of its kinetic energy and mean velocity against their errors, the crystal/plug detection and the final RMS speed; `steady` is read from it (yes, drifting ± its size, no, or — when another class excludes the run). Only steady and slowly drifting runs enter the fits; a slowly drifting run's bound on each bulk mean (its half-to-half drift) is in summary.json (`regime.bounds`). `restarts`: how often the start's crystallisation watchdog discarded an ordered or plug-like transient and started over (`start = \"auto\"`; what it saw, and the τ discarded; docs/starts.md), or what it only recorded for other starts.".into(),
    ));
    let with_reps = super::replicas::has_replicas(&study.runs);
    let extra = extra_axes(study);
    let mut rows = Vec::new();
    for r in &study.runs {
        let v = RunView::new(r);
        let coord = |a: &str| {
            r.coords
                .iter()
                .find(|(p, _)| p == a)
                .map_or("—".to_string(), |(_, x)| super::data::short_value(x))
        };
        let lb = if r.summary.error_basis.lower_bound {
            "≥"
        } else {
            ""
        };
        let bulk = |k: &str| {
            v.bulk(k)
                .map_or("n/a".into(), |(x, e)| format!("{} ± {lb}{}", g(x), g(e)))
        };
        rows.push(vec![
            r.key.chars().take(12).collect(),
            fmt_num(r.theta_deg),
            fmt_num(r.depth),
            r.bc.clone(),
        ]);
        let row = rows.last_mut().expect("just pushed");
        row.extend(extra.iter().map(|a| coord(a)));
        row.extend([
            g(r.restitution),
            format!("{} ± {}", g(r.summary.surface), g(r.summary.surface_err)),
            bulk("nu"),
            bulk("T_rot_over_T"),
            {
                let c = v.regime();
                if c.regime == super::regime::Regime::SlowlyDrifting {
                    format!(
                        "drifting {:+.2} % ± {:.2} %",
                        100.0 * c.drift,
                        100.0 * c.drift_err
                    )
                } else {
                    c.steady_label().to_string()
                }
            },
            if r.summary.crystallized {
                "YES".into()
            } else {
                "no".into()
            },
            v.transient().map_or("n/a".into(), |t| {
                if t.at_max {
                    format!("{} (max, not steady)", fmt_num(t.length))
                } else {
                    fmt_num(t.length)
                }
            }),
            watchdog_cell(r.watchdog.as_ref()),
            format!("{:.1}", r.wall_s),
            v.regime().regime.as_str().to_string(),
        ]);
        if with_reps {
            let row = rows.last_mut().expect("just pushed");
            row.insert(
                1,
                super::replicas::replica_of(r).map_or("n/a".into(), |x| x.to_string()),
            );
        }
    }
    let mut head: Vec<String> = vec!["key".into()];
    if with_reps {
        head.push("replica".into());
    }
    head.extend(["θ [°]", "H [σ]", "BC"].map(String::from));
    head.extend(
        extra
            .iter()
            .map(|a| a.rsplit('.').next().unwrap_or(a).to_string()),
    );
    b.push(Block::Table(
        head.into_iter()
            .chain(
                [
                    "e_p",
                    "surface [σ]",
                    "bulk ν",
                    "bulk T̃/T",
                    "steady",
                    "crystallised",
                    "transient [τ]",
                    "restarts",
                    "wall [s]",
                    "regime",
                ]
                .map(String::from),
            )
            .collect(),
        rows,
    ));
    if let Some(p) = transients_note(study) {
        b.push(Block::P(p));
    }
    if let Some(p) = super::relaxation::note(study) {
        b.push(Block::P(p));
    }
    let lower: Vec<String> = study
        .runs
        .iter()
        .filter(|r| r.summary.error_basis.lower_bound)
        .map(|r| {
            format!(
                "`{}`: {}",
                r.key.chars().take(12).collect::<String>(),
                r.summary.error_basis.detail
            )
        })
        .collect();
    if !lower.is_empty() {
        b.push(Block::P(format!(
            "Errors marked ≥ are lower bounds (every error of that run, here and in summary.json \
             `error_basis`): a run must span {} integrated autocorrelation times of its slowest \
             quantity to calibrate its own error. {}.",
            crate::measure::blocks::MIN_RUN_TAUS,
            lower.join("; ")
        )));
    }
    if let Some(p) = super::targets_note(study) {
        b.push(Block::P(p));
    }
    if with_reps {
        replica_blocks(b, study);
    }
}

/// Grid axes beyond θ, H, BC (and the replica number), in the order of the first run's coordinates.
pub fn extra_axes(study: &StudyResults) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for r in &study.runs {
        for (p, _) in &r.coords {
            let fixed = [
                "scene.theta_deg",
                "scene.H",
                "scene.bc",
                super::replicas::REPLICA_COORD,
            ];
            if !fixed.contains(&p.as_str()) && !out.contains(p) {
                out.push(p.clone());
            }
        }
    }
    out
}

pub fn theory_blocks(b: &mut Vec<Block>, rep: &Report) {
    b.push(Block::H(2, "Kinetic theory used".into()));
    let p = rep.theory.common.unwrap_or_default();
    b.push(Block::P(format!(
        "Table I of the paper (Jenkins & Richman 1985, 2D rough inelastic disks) with {}, β = {}, κ = {}, g0 of Volfson, Tsimring & Aranson (2003) (ν_c = 0.82, ν0 = 0.7006, m0 = 0.0111). f4 (heat conductivity): the JR85 rough-disk form could not be retrieved; the 2D Enskog smooth elastic form (2/√π)[1/g0 + 3ν + (9/4 + 4/π)ν² g0] is used (it only enters the ∂_y q estimate).",
        rep.theory.describe(), p.beta, p.kappa
    )));
    if rep.theory.common.is_none() {
        b.push(Block::P(format!(
            "The table below is at e_p = {} (the paper's).",
            p.e_p
        )));
    }
    let mut rows = Vec::new();
    for nu in [0.6, 0.7, 0.75, 0.78, 0.8] {
        if let Ok(c) = kinetic::coefficients(nu, &p) {
            let c5 = kinetic::coefficients(nu, &p.with_t(0.5)).ok();
            rows.push(vec![
                g(nu),
                g(c.g0),
                g(c.f1),
                g(c.f2),
                g(c.f3),
                g(c.f4),
                g(c.tan_theta()),
                c5.map_or("n/a".into(), |c| g(c.tan_theta())),
            ]);
        }
    }
    b.push(Block::Table(
        [
            "ν",
            "g0",
            "f1",
            "f2 (t=1)",
            "f3 (t=1)",
            "f4",
            "√(f2f3)/f1 (t=1)",
            "√(f2f3)/f1 (t=0.5)",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        rows,
    ));
}

/// The replica section: the calibration of the within-run errors and, per point, the
/// between-replica and within-run errors of every calibrated quantity.
fn replica_blocks(b: &mut Vec<Block>, study: &StudyResults) {
    use super::replicas::{calibration, point_quantities, CALIBRATED};
    b.push(Block::H(
        2,
        "Replicas and the calibration of the errors".into(),
    ));
    b.push(Block::P(
        "Each point was run as independent replicas (different start seeds). For every pair of usable replicas of a point, z = (x_a − x_b)/√(e_a² + e_b²) with e the within-run (jackknife, finite-block corrected) errors: honest errors give z a unit spread. The fits use each point's replica mean with the calibrated error max(between-replica standard error, within-run error of the mean). Pairs sharing a replica are correlated: the R(R − 1)/2 pairs of a point carry R − 1 independent degrees of freedom (\"independent\": their sum over points), and the RMS's own relative uncertainty is u = 1/√(2 · independent). A verdict is given only with at least 3 independent degrees of freedom, and one outside [0.7, 1.4] only when RMS·(1 ± u) lies wholly outside; otherwise it is undecided. \"RMS z of honest errors\" is what unbiased within-run errors would give over the same pairs: above 1, because each error is estimated from few blocks (e² from n blocks has n − 1 degrees of freedom, so z follows Student's t with the Welch–Satterthwaite degrees of freedom; 5 blocks per run give 1.15).".into(),
    ));
    let rows: Vec<Vec<String>> = calibration(study)
        .iter()
        .map(|c| {
            let verdict = c.verdict();
            vec![
                c.label.clone(),
                c.n_pairs.to_string(),
                c.dof.to_string(),
                g(c.z_rms),
                g(c.z_rms_honest),
                g(c.median_ratio),
                verdict,
            ]
        })
        .collect();
    b.push(Block::Table(
        [
            "quantity",
            "pairs",
            "independent",
            "RMS of z",
            "RMS z of honest errors",
            "median between/within",
            "calibration (RMS z in [0.7, 1.4])",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        rows,
    ));
    let pq = point_quantities(study);
    if pq.is_empty() {
        return;
    }
    let rows: Vec<Vec<String>> = pq
        .iter()
        .map(|q| {
            let label = CALIBRATED
                .iter()
                .find(|c| c.0 == q.key)
                .map_or(q.key.as_str(), |c| c.1);
            let c = &q.combined;
            vec![
                q.point.clone(),
                label.to_string(),
                c.n.to_string(),
                g(c.mean),
                g(c.between),
                g(c.within),
                g(c.ratio()),
                g(c.calibrated()),
            ]
        })
        .collect();
    b.push(Block::Table(
        [
            "point",
            "quantity",
            "replicas",
            "mean",
            "between-replica SE",
            "within-run SE",
            "ratio",
            "calibrated ± 1σ",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        rows,
    ));
}

/// The "Speed against error" section (studies that sweep a numerical setting).
pub fn convergence_blocks(b: &mut Vec<Block>, c: &convergence::Convergence, rep: &Report) {
    b.push(Block::H(2, "Speed against error".into()));
    b.push(Block::P(format!(
        "Cost (CPU seconds of the single-threaded simulation stage, and particle-steps) against the error of bulk ν, T/γ̇², S/N and the bulk velocity profile, each relative to the most precise (most expensive) setting of its one-dimensional sweep. ✓/✗: inside/outside the noise ({NOISE_K}σ of the combined block-average uncertainty of the difference; profile: χ²/n ≤ 1 + {NOISE_K}√(2/n)); P: on the sweep's Pareto front. A setting is recommended when it and every more precise setting of its sweep are steady, not crystallised and inside the noise in every quantity."
    )));
    let mut summary = Vec::new();
    for f in &c.families {
        b.push(Block::H(3, format!("{} — {}", f.name, f.context)));
        let (h, rows) = table(f);
        b.push(Block::Table(h, rows));
        b.push(Block::P(f.statement.clone()));
        summary.push(format!("{}: {}", f.name, f.statement));
        if !f.orders.is_empty() {
            let rows: Vec<Vec<String>> = f
                .orders
                .iter()
                .map(|o| {
                    vec![
                        o.quantity.clone(),
                        o.n_points.to_string(),
                        if o.order.is_finite() {
                            format!("{:.2} ({:.2}–{:.2})", o.order, o.order_lo, o.order_hi)
                        } else if o.noise_dominated {
                            "none: noise dominates".into()
                        } else {
                            "n/a".into()
                        },
                        o.detail.clone(),
                    ]
                })
                .collect();
            b.push(Block::P("Measured order of convergence in dt (fit x(dt) = x₀ + C dt^p over the dt sweep at fixed k_n; 1σ interval from Δχ² = 1):".into()));
            b.push(Block::Table(
                vec![
                    "quantity".into(),
                    "dt settings".into(),
                    "order p (1σ)".into(),
                    "detail".into(),
                ],
                rows,
            ));
        }
    }
    if !c.unassigned.is_empty() {
        b.push(Block::P(format!(
            "Runs in no one-dimensional sweep (not compared): {}.",
            c.unassigned.join("; ")
        )));
    }
    if !summary.is_empty() {
        b.push(Block::P(format!("Recommendations: {}", summary.join(" "))));
    }
    for f in rep.figs.iter().filter(|f| f.name.starts_with("conv_")) {
        b.push(Block::Fig(f.name.clone()));
    }
}

/// Table rows of one family for the report: setting, CPU s, particle-steps, the four errors
/// (± noise, * inside the noise, P on the Pareto front), verdict.
pub fn table(f: &Family) -> (Vec<String>, Vec<Vec<String>>) {
    let mut head = vec![
        "setting".to_string(),
        "CPU [s]".into(),
        "particle-steps".into(),
    ];
    for (_, l) in QUANTITIES {
        head.push(format!("{l}: error ± 1σ noise"));
    }
    head.push("inside noise".into());
    let rows = f
        .settings
        .iter()
        .map(|s| {
            let mut row = vec![
                format!(
                    "{}{}",
                    s.label,
                    if s.reference { " (reference)" } else { "" }
                ),
                format!("{:.1}", s.cpu_s),
                format!("{:.3e}", s.particle_steps),
            ];
            for e in &s.errors {
                row.push(if e.error.is_finite() {
                    format!(
                        "{:.3} % ± {:.3} %{}{}",
                        100.0 * e.error,
                        100.0 * e.noise,
                        match e.inside {
                            Some(true) => " ✓",
                            Some(false) => " ✗",
                            None => "",
                        },
                        if e.pareto { " P" } else { "" }
                    )
                } else {
                    "n/a".into()
                });
            }
            row.push(match &s.exclusion {
                Some(w) => format!("not usable: {}", convergence::brief(w)),
                None if s.inside => "yes".into(),
                None => "no".into(),
            });
            row
        })
        .collect();
    (head, rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::synthetic::{synthetic_study, SynthOptions};
    use crate::table::Table;

    /// A run whose auto transient ends at `end` τ (`transient_max` 600), with `restarts`
    /// watchdog restarts that discarded `disc` τ.
    fn set_run(r: &mut crate::report::RunResult, end: f64, restarts: u64, disc: f64) {
        r.spec_json = r#"{"run":{"transient":"auto","transient_max":600.0}}"#.into();
        let ts: Vec<f64> = (0..=14).map(|k| 50.0 * k as f64).collect();
        let phase: Vec<String> = ts
            .iter()
            .map(|&t| if t < end { "transient" } else { "average" }.to_string())
            .collect();
        let mut s = Table::new();
        s.push_f64("t", ts).unwrap();
        s.push_str("phase", phase).unwrap();
        r.series = s;
        r.watchdog =
            Some(serde_json::json!({"attempt": restarts, "discarded": disc, "events": []}));
    }

    #[test]
    fn the_transients_note_counts_steady_runs_and_restarts() {
        let mut st = synthetic_study(&SynthOptions::paper_like());
        assert!(transients_note(&st).is_none(), "no auto transient, no note");
        st.runs.truncate(4);
        set_run(&mut st.runs[0], 200.0, 0, 0.0);
        set_run(&mut st.runs[1], 300.0, 1, 80.0);
        set_run(&mut st.runs[2], 450.0, 2, 100.0);
        set_run(&mut st.runs[3], 600.0, 0, 0.0); // at transient_max: not steady
        let n = transients_note(&st).unwrap();
        assert!(
            n.starts_with(
                "Transients (\"auto\"): 3 of 4 runs reached a steady verdict, after a median 300 τ \
                 and at most 450 τ; 1 ran to `transient_max` without one."
            ),
            "{n}"
        );
        assert!(
            n.contains("restarted 2 run(s) (3 restart(s) in all, 180 τ"),
            "{n}"
        );
    }
}
