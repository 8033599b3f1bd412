//! summary.json: {"study", "claims", "invariants", "runs"} (what downstream scripts read) plus
//! provenance; the schema is documented in docs/pipeline.md, "Study outputs". Non-finite numbers
//! become null. No timestamps: same inputs give the same bytes.
use super::data::RunView;
use super::format::num;
use super::{Invariant, Report, StudyResults};
use crate::theory::kinetic::PAPER_TROT_FACTORS;
use serde_json::{json, Map, Value};

/// `pass` is null for a check not judged (not evaluated, or a diagnostic on runs that are not
/// steady and fluid), so a script counting `pass == false` counts only real failures; `verdict`
/// says which (as report.md does).
fn inv_json(i: &Invariant) -> Value {
    let v = super::render::verdict(i);
    json!({
        "name": i.name,
        "value": num(i.value),
        "uncertainty": num(i.uncertainty),
        "threshold": num(i.threshold),
        "pass": matches!(v, "PASS" | "FAIL").then_some(i.pass),
        "verdict": v,
        "detail": i.detail,
        "rows": i.rows,
    })
}

/// summary.json: {"study", "invariants", "runs"} (what downstream scripts read) plus provenance;
/// the schema is documented in docs/pipeline.md, "Study outputs".
/// Non-finite numbers become null. No timestamps: same inputs give the same bytes.
/// summary.json `replicas`: null without replicas; else the calibration per quantity and the
/// per-point combination (mean, between, within, ratio, calibrated).
fn replicas_json(study: &StudyResults) -> Value {
    use super::replicas::{calibration, point_quantities};
    if !super::replicas::has_replicas(&study.runs) {
        return Value::Null;
    }
    json!({
        "calibration": calibration(study).iter().map(|c| json!({"quantity": c.key, "n_pairs": c.n_pairs, "dof": c.dof, "z_rms": num(c.z_rms), "z_rms_honest": num(c.z_rms_honest), "u_rel": num(c.rel_uncertainty()), "verdict": c.verdict(), "median_between_over_within": num(c.median_ratio)})).collect::<Vec<_>>(),
        "points": point_quantities(study).iter().map(|q| json!({"point": q.point, "quantity": q.key, "n": q.combined.n, "mean": num(q.combined.mean), "between": num(q.combined.between), "within": num(q.combined.within), "ratio": num(q.combined.ratio()), "calibrated": num(q.combined.calibrated())})).collect::<Vec<_>>(),
    })
}

pub fn summary_json(rep: &Report) -> Value {
    let (study, an, figs) = (rep.study, &rep.an, &rep.figs);
    let runs: Vec<Value> = study
        .runs
        .iter()
        .map(|r| {
            let v = RunView::new(r);
            let mut bulk = Map::new();
            for (k, (x, e)) in &r.summary.bulk {
                bulk.insert(k.clone(), json!({"value": num(*x), "err": num(*e)}));
            }
            let spec: Value = serde_json::from_str(&r.spec_json).unwrap_or(Value::String(r.spec_json.clone()));
            let coords: Map<String, Value> = r.coords.iter().map(|(k, v)| (k.clone(), Value::String(v.clone()))).collect();
            let c = v.regime();
            let bounds: Map<String, Value> = c.bounds.iter().map(|(k, x)| (k.clone(), num(*x))).collect();
            let regime = json!({"regime": c.regime.as_str(), "usable": c.regime.usable(), "v_end": num(c.v_end), "drift": num(c.drift), "drift_err": num(c.drift_err), "bounds": bounds, "detail": c.detail});
            json!({
                "key": r.key,
                "theta_deg": num(r.theta_deg),
                "H": num(r.depth),
                "bc": r.bc,
                "wall_s": num(r.wall_s),
                "particle_steps": num(r.particle_steps),
                "restitution": num(r.restitution),
                "mu": num(r.mu),
                "coords": coords,
                "steady": v.regime().regime.usable(),
                "steady_detail": r.summary.steady.detail,
                "crystallized": r.summary.crystallized,
                "excluded": v.exclusion(),
                "surface": num(r.summary.surface),
                "surface_err": num(r.summary.surface_err),
                "bulk_lo": num(r.summary.bulk_lo),
                "bulk_hi": num(r.summary.bulk_hi),
                "bottom_hi": num(r.summary.bottom_hi),
                "block_tau": num(r.summary.block_tau),
                "corr_tau": num(r.summary.corr_tau),
                "n_blocks": r.summary.n_blocks,
                "error_basis": {
                    "tau_int": r.summary.error_basis.tau_int.iter().map(|(k, x)| (k.clone(), num(*x))).collect::<Map<String, Value>>(),
                    "slowest": r.summary.error_basis.slowest,
                    "run_over_tau_int": num(r.summary.error_basis.run_over_tau_int),
                    "lower_bound": r.summary.error_basis.lower_bound,
                    "detail": r.summary.error_basis.detail,
                },
                "mass_ratio": num(r.summary.mass_ratio),
                "regime": regime,
                "averaging": r.averaging,
                "watchdog": r.watchdog,
                "transient": v.transient().map(|t| json!({"length": num(t.length), "at_max": t.at_max})),
                "relaxation": super::relaxation::of_run(r).map(|x| super::relaxation::to_json(&x)),
                "T_rot_factor": an.run_trot_factor.get(&r.key).map(|(f, e)| json!({"value": num(*f), "err": num(*e)})),
                "bulk": bulk,
                "spec": spec,
            })
        })
        .collect();
    json!({
        "study": study.name,
        "description": study.description,
        "granstudy_version": env!("CARGO_PKG_VERSION"),
        "units": "sigma = m = g = 1, tau = sqrt(sigma/g)",
        "claims": rep.claims,
        "invariants": an.invariants.iter().map(inv_json).collect::<Vec<_>>(),
        "runs": runs,
        "missing": study.missing.iter().map(ToString::to_string).collect::<Vec<_>>(),
        "no_result": study.no_result(),
        "missing_points": study.missing.iter().map(|m| {
            json!({"point": m.index, "coords": m.label, "why": m.reason(), "stopped": m.stopped()})
        }).collect::<Vec<_>>(),
        "replicas": replicas_json(study),
        "excluded": an.excluded.iter().map(|(n, w)| json!({"run": n, "reason": w})).collect::<Vec<_>>(),
        "theory": {
            "source": "Mitarai & Nakanishi PRL 94 128001 (2005) Table I (Jenkins & Richman 1985); g0 Volfson, Tsimring & Aranson PRE 68 021301 (2003); f4 2D Enskog smooth elastic form (JR85 rough-disk form not retrieved)",
            "params": rep.theory.common.unwrap_or_default(),
            "e_p": rep.theory.e_ps,
            "branches": an.branches.iter().map(|(th, t, r)| json!({"theta_deg": num(*th), "t": num(*t), "nu": r.iter().map(|x| num(*x)).collect::<Vec<_>>()})).collect::<Vec<_>>(),
            "t_measured": an.t_measured.map(|(t, e)| json!({"value": num(t), "err": num(e)})),
            "paper_T_rot_factors": PAPER_TROT_FACTORS.iter().map(|(t, f)| json!({"theta_deg": t, "factor": f})).collect::<Vec<_>>(),
        },
        "figures": figs.iter().map(|f| json!({"name": f.name, "title": f.title, "svg": format!("figures/{}.svg", f.name), "png": format!("figures/{}.png", f.name)})).collect::<Vec<_>>(),
        "pictures": rep.pictures.iter().map(|p| json!({"name": p.name, "title": p.title, "png": format!("figures/{}.png", p.name)})).collect::<Vec<_>>(),
        "manifest": study.manifest_text,
        "convergence": rep.conv.as_ref().map(super::convergence::to_json),
        "threshold": super::threshold::to_json(study),
    })
}
