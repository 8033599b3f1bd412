//! Validation of one point's sections: the allowed ranges and cross-key rules of
//! docs/manifest.md, one function per section, and the located error of the first problem.
use super::caps::cost_issues;
use super::located::Doc;
use super::schema::{
    Average, MeasureSection, ModelSection, PointSections, RunSection, SceneSection, Transient,
    MAX_REPLICAS,
};
use super::{grid::set_path, grid::value_text, ManifestError};

/// One out-of-range value: dotted key, value shown, allowed range.
pub(super) struct Issue {
    pub(super) key: String,
    pub(super) value: String,
    pub(super) allowed: String,
}

/// A value as written in messages: plain, or in exponent form when very large or small (1e30,
/// not thirty-one digits).
pub(super) fn num(v: f64) -> String {
    let a = v.abs();
    if a.is_finite() && a != 0.0 && !(1e-5..1e16).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

fn check(issues: &mut Vec<Issue>, key: &'static str, v: f64, ok: bool, allowed: &str) {
    check_with(issues, key, v, ok, || allowed.to_string());
}

/// [`check`] with the allowed range written only when the value is refused (every grid point is
/// checked: formatting the messages of valid values would be most of the work).
fn check_with(
    issues: &mut Vec<Issue>,
    key: &'static str,
    v: f64,
    ok: bool,
    allowed: impl FnOnce() -> String,
) {
    if !ok || !v.is_finite() {
        issues.push(Issue {
            key: key.into(),
            value: num(v),
            allowed: allowed(),
        });
    }
}

/// `a` is a whole multiple (≥ 1) of `b` to 1e-9 relative.
pub fn is_multiple(a: f64, b: f64) -> bool {
    if !(a > 0.0 && b > 0.0) {
        return false;
    }
    let r = a / b;
    r.round() >= 1.0 && (r - r.round()).abs() <= 1e-9 * r.max(1.0)
}

/// Range and consistency checks of one point's sections (the allowed ranges of docs/manifest.md).
pub(super) fn range_issues(p: &PointSections) -> Vec<Issue> {
    let mut v = Vec::new();
    model_issues(&mut v, &p.model);
    scene_issues(&mut v, &p.scene);
    run_issues(&mut v, &p.run);
    measure_issues(&mut v, &p.measure);
    v
}

/// `[model]`: stiffness, damping (restitution or γ_n, not both), friction, disks.
fn model_issues(v: &mut Vec<Issue>, m: &ModelSection) {
    check(v, "model.kn", m.kn, m.kn > 0.0, "must be > 0 (m g/σ)");
    check(
        v,
        "model.kt_over_kn",
        m.kt_over_kn,
        m.kt_over_kn >= 0.0,
        "must be ≥ 0",
    );
    match (m.restitution, m.gamma_n) {
        (Some(_), Some(g)) => v.push(Issue {
            key: "model.gamma_n".into(),
            value: format!("{g}"),
            allowed: "give either `model.restitution` or `model.gamma_n`, not both".into(),
        }),
        (Some(e), None) => check(
            v,
            "model.restitution",
            e,
            e > 0.0 && e <= 1.0,
            "must be in (0, 1]",
        ),
        (None, Some(g)) => {
            // Underdamped disk–disk pair (m_eff = 1/2): γ_n² < 4 k_n/m_eff.
            let gmax = (8.0 * m.kn).sqrt();
            check_with(v, "model.gamma_n", g, g >= 0.0 && g < gmax, || {
                format!("must be in [0, {gmax:.6}) (underdamped: γ_n < 2√(2 k_n))")
            });
        }
        (None, None) => {}
    }
    check(
        v,
        "model.gamma_t",
        m.gamma_t,
        m.gamma_t >= 0.0,
        "must be ≥ 0 (τ⁻¹)",
    );
    check(v, "model.mu", m.mu, m.mu >= 0.0, "must be ≥ 0");
    check(
        v,
        "model.inertia_factor",
        m.inertia_factor,
        m.inertia_factor > 0.0 && m.inertia_factor <= 0.5,
        "must be in (0, 0.5]",
    );
    check(
        v,
        "model.polydispersity",
        m.polydispersity,
        (0.0..0.5).contains(&m.polydispersity),
        "must be in [0, 0.5)",
    );
}

/// `[scene]`: slope angle, depth, length (whole base disks), start amplitude.
fn scene_issues(v: &mut Vec<Issue>, s: &SceneSection) {
    check(
        v,
        "scene.theta_deg",
        s.theta_deg,
        s.theta_deg > 0.0 && s.theta_deg < 90.0,
        "must be in (0, 90) degrees",
    );
    check(
        v,
        "scene.H",
        s.h,
        s.h > 0.0 && s.h <= 1e5,
        "must be in (0, 100000] (σ)",
    );
    let unit = match s.bc {
        crate::dem::BaseKind::BC1 => 2.0,
        crate::dem::BaseKind::BC2 => 1.0,
    };
    check_with(
        v,
        "scene.L",
        s.l,
        s.l >= 4.0 && s.l <= 1e5 && is_multiple(s.l, unit),
        || {
            format!(
            "must be in [4, 100000] (σ) and a multiple of the base disk diameter {unit} for {:?}",
            s.bc
        )
        },
    );
    // The engine's rule (dem::scene): N = round(H·L) flowing disks, at least 1.
    if s.h > 0.0 && s.l > 0.0 && (s.h * s.l).round() < 1.0 {
        v.push(Issue {
            key: "scene.H".into(),
            value: num(s.h),
            allowed: format!(
                "gives N = round(H·L) = round({} × scene.L = {}) = 0 flowing disks: N must be ≥ 1 \
                 (H ≥ {} σ at this L)",
                num(s.h),
                num(s.l),
                num(0.5 / s.l)
            ),
        });
    }
    check(
        v,
        "scene.bagnold_amplitude",
        s.bagnold_amplitude,
        s.bagnold_amplitude >= 0.0,
        "must be ≥ 0 (σ^-1/2 τ⁻¹)",
    );
}

/// `[run]`: time step, transient, sampling intervals (multiples of dt), averaging, targets.
fn run_issues(v: &mut Vec<Issue>, r: &RunSection) {
    check(
        v,
        "run.dt",
        r.dt,
        r.dt > 0.0 && r.dt < 1.0,
        "must be in (0, 1) τ",
    );
    if let Transient::Fixed(t) = r.transient {
        check(v, "run.transient", t, t >= 0.0, "must be ≥ 0 τ or \"auto\"");
    }
    check(
        v,
        "run.transient_max",
        r.transient_max,
        r.transient_max > 0.0,
        "must be > 0 τ",
    );
    check(
        v,
        "run.steady_window",
        r.steady_window,
        r.steady_window > 0.0,
        "must be > 0 τ",
    );
    if r.transient == Transient::Auto {
        check_with(
            v,
            "run.steady_window",
            r.steady_window,
            r.steady_window <= r.transient_max,
            || {
                format!(
                    "must be ≤ run.transient_max = {} for an \"auto\" transient",
                    r.transient_max
                )
            },
        );
    }
    check(
        v,
        "run.steady_check",
        r.steady_check,
        r.steady_check > 0.0,
        "must be > 0 τ",
    );
    for (key, x) in [
        ("run.sample_dt", r.sample_dt),
        ("run.series_dt", r.series_dt),
        ("run.snapshot_dt", r.snapshot_dt),
    ] {
        check_with(v, key, x, is_multiple(x, r.dt), || {
            format!("must be a positive whole multiple of run.dt = {}", r.dt)
        });
    }
    check_with(
        v,
        "run.block",
        r.block,
        is_multiple(r.block, r.sample_dt),
        || {
            format!(
                "must be a positive whole multiple of run.sample_dt = {}",
                r.sample_dt
            )
        },
    );
    if let Average::Fixed(a) = r.average {
        check_with(v, "run.average", a, a > 0.0 && a >= 2.0 * r.block, || {
            format!(
                "must be ≥ 2 blocks (2 × run.block = {}) or \"auto\"",
                2.0 * r.block
            )
        });
        // Only whole blocks are averaged: a remainder would be simulated and dropped.
        if a >= 2.0 * r.block && !is_multiple(a, r.block) {
            v.push(Issue {
                key: "run.average".into(),
                value: num(a),
                allowed: format!(
                    "must be a whole multiple of run.block = {} and ≥ 2 blocks (τ) or \"auto\"",
                    r.block
                ),
            });
        }
    }
    for (key, value, allowed) in crate::study::targets::issues(r) {
        v.push(Issue {
            key,
            value,
            allowed,
        });
    }
    check(v, "run.skin", r.skin, r.skin > 0.0, "must be > 0 σ");
    check_with(
        v,
        "run.replicas",
        r.replicas as f64,
        (1..=MAX_REPLICAS).contains(&r.replicas),
        || format!("must be a whole number in 1..={MAX_REPLICAS}"),
    );
    check(
        v,
        "run.min_steps_per_collision",
        r.min_steps_per_collision,
        r.min_steps_per_collision > 0.0,
        "must be > 0",
    );
    check(
        v,
        "run.max_overlap",
        r.max_overlap,
        r.max_overlap > 0.0 && r.max_overlap < 1.0,
        "must be in (0, 1)",
    );
}

/// `[measure]`: slab and bin widths, bulk limits, crystal threshold.
fn measure_issues(v: &mut Vec<Issue>, ms: &MeasureSection) {
    check(
        v,
        "measure.dy_fine",
        ms.dy_fine,
        ms.dy_fine > 0.0,
        "must be > 0 σ",
    );
    check_with(
        v,
        "measure.dy",
        ms.dy,
        is_multiple(ms.dy, ms.dy_fine),
        || {
            format!(
                "must be a positive whole multiple of measure.dy_fine = {}",
                ms.dy_fine
            )
        },
    );
    check(
        v,
        "measure.bottom",
        ms.bottom,
        ms.bottom >= 0.0,
        "must be ≥ 0 σ",
    );
    check(
        v,
        "measure.bulk_from_base",
        ms.bulk_from_base,
        ms.bulk_from_base >= 0.0,
        "must be ≥ 0 σ",
    );
    check(
        v,
        "measure.bulk_from_surface",
        ms.bulk_from_surface,
        ms.bulk_from_surface >= 0.0,
        "must be ≥ 0 σ",
    );
    check(
        v,
        "measure.psi6_crystal",
        ms.psi6_crystal,
        ms.psi6_crystal > 0.0 && ms.psi6_crystal <= 1.0,
        "must be in (0, 1]",
    );
}

/// Whether one point's sections pass every range and cost check.
pub(super) fn valid(p: &PointSections) -> bool {
    range_issues(p).is_empty() && cost_issues(p).is_empty()
}

/// Deserialize and check the base `raw` with the grid or include values `set` applied; the first
/// problem is located at the grid value that produced it (or the key's line, or the section).
pub(super) fn located_sections(
    file: &str,
    doc: &Doc<'_>,
    raw: &toml::Table,
    set: &[(String, toml::Value, usize)],
) -> Result<PointSections, ManifestError> {
    let mut root = raw.clone();
    for (p, v, _) in set {
        set_path(&mut root, p, v.clone());
    }
    let grid_ctx = |key: &str| -> Option<(usize, String)> {
        set.iter()
            .find(|(p, _, _)| p == key)
            .map(|(p, v, line)| (*line, format!(" (grid value {p} = {})", value_text(v))))
    };
    let sections: PointSections =
        toml::Value::Table(root)
            .try_into()
            .map_err(|e: toml::de::Error| {
                // Values set by the grid carry no span: attribute the error to the grid value.
                let msg = e.message().trim().to_string();
                // The value that fails alone (on the error path only), else the last one set.
                let culprit = set
                    .iter()
                    .find(|(p, v, _)| {
                        let mut one = raw.clone();
                        set_path(&mut one, p, v.clone());
                        toml::Value::Table(one).try_into::<PointSections>().is_err()
                    })
                    .or(set.last());
                if let Some((p, v, line)) = culprit {
                    // A table key (`run.target`) listed as an axis of values: say where a table
                    // may be given instead.
                    let msg = if msg.contains("expected a map") {
                        format!(
                            "`{p}` is a table, which a grid list cannot sweep: give each table in \
                             an include entry, e.g. include = [{{ \"{p}\" = {{ … }} }}]"
                        )
                    } else {
                        msg
                    };
                    ManifestError::At {
                        file: file.into(),
                        line: *line,
                        key: p.clone(),
                        msg: format!("grid value {}: {msg}", value_text(v)),
                    }
                } else {
                    ManifestError::At {
                        file: file.into(),
                        line: 1,
                        key: "(document)".into(),
                        msg,
                    }
                }
            })?;
    let first = range_issues(&sections)
        .into_iter()
        .next()
        .or_else(|| cost_issues(&sections).into_iter().next());
    if let Some(issue) = first {
        let (line, ctx) = grid_ctx(&issue.key).unwrap_or_else(|| {
            let parts: Vec<&str> = issue.key.split('.').collect();
            let written = doc.get(&parts).is_some();
            // A base value refused at one grid point: name the point (probe of session 16).
            let ctx = if !set.is_empty() {
                format!(
                    " (at the grid point {})",
                    set.iter()
                        .map(|(p, v, _)| format!("{p} = {}", value_text(v)))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            } else if written {
                String::new()
            } else {
                " (default value)".into()
            };
            (doc.line(&parts), ctx)
        });
        return Err(ManifestError::At {
            file: file.into(),
            line,
            key: issue.key.clone(),
            msg: format!("{} {}{ctx}", issue.value, issue.allowed),
        });
    }
    Ok(sections)
}
