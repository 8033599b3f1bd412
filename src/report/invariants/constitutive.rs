//! The constitutive relations against kinetic theory: N/T with f1, S/(√T γ̇) with f2, S γ̇/T^{3/2}
//! with f3 and its divergence at ν_c; beyond the paper μ(I) and the spin against −½ dv_x/dy.
use super::*;

/// Relative deviations r = data/theory − 1 of one run's bins, each with its 1σ: the data's own
/// error and the theory's change over the bin's ν uncertainty (near ν_c, g0 ∝ 1/(ν_c − ν) makes a
/// 0.5 % error in ν a 20 % error in f: it must count as noise, not as disagreement).
pub(super) fn rel_dev_bins(
    v: &RunView,
    rows: &[usize],
    col: &str,
    theory: &dyn Fn(f64, &RunView) -> Option<f64>,
) -> Vec<(f64, f64)> {
    let (Some(nu), Some((val, err))) = (v.pick("nu", rows), derived(v, col, rows)) else {
        return Vec::new();
    };
    let nu_e = v.pick_err("nu", rows);
    let mut out = Vec::new();
    for i in 0..rows.len() {
        let Some(th) = theory(nu[i], v) else { continue };
        let r = val[i] / th - 1.0;
        if !r.is_finite() {
            continue;
        }
        let ey = err.as_ref().map_or(0.0, |e| e[i] / th);
        let en = nu_e.as_ref().map_or(0.0, |e| e[i]);
        let h = (1e-3 * nu[i]).min(0.5 * (kinetic::NU_C - nu[i]));
        let dth = match (theory(nu[i] + h, v), theory(nu[i] - h, v)) {
            (Some(a), Some(b)) => (a - b) / (2.0 * h),
            _ => 0.0,
        };
        let ex = val[i] / (th * th) * dth * en;
        let s = (ey * ey + ex * ex).sqrt();
        out.push((r, if s.is_finite() { s } else { 0.0 }));
    }
    out
}

/// Systematic relative deviation from pooled (r, σ): the weighted RMS of r with the noise floor
/// (the RMS the errors alone would give) removed in quadrature. Returns (excess, noise floor,
/// weighted mean, χ²/n). Unweighted when any σ is 0.
pub(super) fn systematic(d: &[(f64, f64)]) -> Option<(f64, f64, f64, f64)> {
    if d.is_empty() {
        return None;
    }
    let weighted = d.iter().all(|x| x.1 > 0.0);
    let w = |x: &(f64, f64)| if weighted { 1.0 / (x.1 * x.1) } else { 1.0 };
    let sw: f64 = d.iter().map(w).sum();
    let rms2 = d.iter().map(|x| w(x) * x.0 * x.0).sum::<f64>() / sw;
    let noise2 = d.iter().map(|x| w(x) * x.1 * x.1).sum::<f64>() / sw;
    let mean = d.iter().map(|x| w(x) * x.0).sum::<f64>() / sw;
    let chi2 = if weighted {
        d.iter().map(|x| (x.0 / x.1).powi(2)).sum::<f64>() / d.len() as f64
    } else {
        f64::NAN
    };
    Some(((rms2 - noise2).max(0.0).sqrt(), noise2.sqrt(), mean, chi2))
}

/// N/T against f1, S/(√T γ̇) against f2, pooled over the usable runs outside the bottom layer.
pub(super) fn check_collapse(
    name: &str,
    runs: &[RunView],
    col: &str,
    tol: f64,
    theory: impl Fn(f64, &RunView) -> Option<f64>,
) -> Invariant {
    let mut d = Vec::new();
    let mut db = Vec::new();
    for v in runs {
        d.extend(rel_dev_bins(v, &v.outer_rows(), col, &theory));
        db.extend(rel_dev_bins(v, &v.bottom_rows(), col, &theory));
    }
    let Some((ex, noise, mean, chi2)) = systematic(&d) else {
        return na(
            name,
            tol,
            format!("no usable bins outside the bottom layer with `{col}` and ν"),
        );
    };
    let bottom = systematic(&db);
    inv(
        name,
        ex,
        noise,
        tol,
        ex <= tol,
        format!(
            "{col} against theory over {} bins outside the bottom layer (ν ≥ {}): systematic relative deviation {} (weighted RMS with the noise floor {} removed; weighted mean {}, χ²/n {}); bottom layer ({} bins): systematic {}, mean {}",
            d.len(),
            crate::report::data::OUTER_NU_MIN,
            g(ex),
            g(noise),
            g(mean),
            g(chi2),
            db.len(),
            bottom.map_or("n/a".into(), |b| g(b.0)),
            bottom.map_or("n/a".into(), |b| g(b.2)),
        ),
    )
}

pub(super) fn check_f3(
    name: &str,
    runs: &[RunView],
    tol: f64,
    theory: impl Fn(f64, &RunView) -> Option<f64>,
    what: &str,
) -> Invariant {
    let mut d = Vec::new();
    let mut direct = Vec::new();
    for v in runs {
        let rows = v.bulk_rows();
        d.extend(rel_dev_bins(v, &rows, "Sgdot_over_T32", &theory));
        if let (Some(nu), Some(diss), Some(t)) = (
            v.pick("nu", &rows),
            v.pick("dissipation", &rows),
            v.pick("T", &rows),
        ) {
            for i in 0..rows.len() {
                if let Some(th) = theory(nu[i], v) {
                    direct.push(diss[i] / t[i].powf(1.5) / th - 1.0);
                }
            }
        }
    }
    let Some((ex, noise, mean, chi2)) = systematic(&d) else {
        return na(
            name,
            tol,
            format!("no usable bulk bins with S, γ̇, T, ν ({what})"),
        );
    };
    inv(
        name,
        ex,
        noise,
        tol,
        ex <= tol,
        format!(
            "S γ̇/T^{{3/2}} against f3 ({what}) over {} bulk bins: systematic relative deviation {} (noise floor {}), weighted mean {} (data {} theory), χ²/n {}; measured Γ/T^{{3/2}} against f3: mean {}",
            d.len(),
            g(ex),
            g(noise),
            g(mean),
            if mean < 0.0 { "below" } else { "above" },
            g(chi2),
            stats::mean(&direct).map_or("n/a".into(), g)
        ),
    )
}

/// The paper: "the singularity at ν = ν_c is weaker in the simulation data than in f3". With
/// data ∝ g0^α, the slope b of ln(data/f3) against ln g0 is α − 1 (f3 ∝ g0): b < 0 = weaker.
/// Fitted over the runs' bulk means (ν̄, S γ̇/T^{3/2}), not over bins: within one run the spread
/// of ν is noise, and noise in ν enters both ln g0 and ln f3, which biases a bin-level slope towards
/// −1 (errors in variables). The ν̄ error is carried by effective variance,
/// σ² = σ²(ln data) + ((1 + b) σ(ln g0))², iterated. Uses each run's measured T̃/T in f3.
pub(super) fn check_f3_divergence(runs: &[RunView], tp: &TheoryParams) -> Invariant {
    let name = "f3_weaker_divergence";
    let mut pts = Vec::new(); // (ln g0, ln data/f3, σ ln data, σ ln g0)
    for v in runs {
        let (Some((nu, nue)), Some((d, de))) = (bulk_of(v, "nu"), bulk_of(v, "Sgdot_over_T32"))
        else {
            continue;
        };
        let t = bulk_of(v, "T_rot_over_T").map_or(1.0, |x| x.0);
        let p = &tp.for_run(v.run);
        let (Ok(g0), Ok(f3)) = (kinetic::g0(nu, p.e_p), kinetic::f3(nu, &p.with_t(t))) else {
            continue;
        };
        let h = (0.5 * (kinetic::NU_C - nu)).min(1e-4);
        let dlng = match (kinetic::g0(nu + h, p.e_p), kinetic::g0(nu - h, p.e_p)) {
            (Ok(a), Ok(b)) => (a.ln() - b.ln()) / (2.0 * h),
            _ => f64::NAN,
        };
        if d > 0.0 && dlng.is_finite() {
            pts.push((g0.ln(), (d / f3).ln(), de / d, (dlng * nue).abs()));
        }
    }
    let span = pts.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max)
        - pts.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let sx = pts.iter().map(|p| p.3).fold(0.0, f64::max);
    if pts.len() < 3 || !(span > 0.1 && span > 3.0 * sx) {
        return na(
            name,
            0.0,
            format!(
                "needs ≥ 3 usable runs whose bulk ν differ (ln g0 span ≥ 0.1 and ≥ 3 × its error); have {} runs, span {}",
                pts.len(),
                g(span)
            ),
        );
    }
    // y = ln data − ln f3 with f3 ∝ g0: dy/d ln g0 of the data term is 1 + b.
    match stats::line_fit_xy(&pts, |b| 1.0 + b, 1e-12) {
        None => na(name, 0.0, "the fit of ln(data/f3) against ln g0 is degenerate"),
        Some(f) => inv(
            name,
            f.b,
            f.sb,
            0.0,
            f.b + 2.0 * f.sb < 0.0,
            format!(
                "slope d ln(Sγ̇T^{{-3/2}}/f3)/d ln g0 = {} ± {} over the bulk means of {} runs (ln g0 span {}, {}{}): data ∝ g0^{}, theory ∝ g0^1; the paper's claim (weaker divergence) needs slope < 0 at 2σ",
                g(f.b),
                g(f.sb),
                f.n,
                g(span),
                f.chi2_text(),
                f.scale_note(),
                g(1.0 + f.b)
            ),
        ),
    }
}

pub(super) fn check_spin(runs: &[RunView], set: &ReportSettings) -> Invariant {
    let name = "spin_half_vorticity";
    let collect = |bottom: bool| {
        let mut d = Vec::new();
        for v in runs {
            let rows = if bottom {
                v.bottom_rows()
            } else {
                v.bulk_rows()
            };
            let (Some(sp), Some((hv, hve))) =
                (v.pick("spin", &rows), derived(v, "half_vorticity", &rows))
            else {
                continue;
            };
            let spe = v.pick_err("spin", &rows);
            for i in 0..rows.len() {
                let r = sp[i] / hv[i] - 1.0;
                let a = spe.as_ref().map_or(0.0, |e| e[i] / hv[i]);
                let b = hve.as_ref().map_or(0.0, |e| sp[i] * e[i] / (hv[i] * hv[i]));
                let s = (a * a + b * b).sqrt();
                if r.is_finite() {
                    d.push((r, if s.is_finite() { s } else { 0.0 }));
                }
            }
        }
        d
    };
    let d = collect(false);
    let db = collect(true);
    match systematic(&d) {
        None => na(name, set.spin_tol, "no usable bulk bins with `spin` and the shear rate"),
        Some((ex, noise, mean, _)) => inv(
            name,
            ex,
            noise,
            set.spin_tol,
            ex <= set.spin_tol,
            format!(
                "mean spin against −½ dv_x/dy over {} bulk bins: systematic relative deviation {} (noise floor {}), weighted mean {}; bottom layer ({} bins): weighted mean {} (kinetic theory assumes ω = −½ dv_x/dy)",
                d.len(),
                g(ex),
                g(noise),
                g(mean),
                db.len(),
                systematic(&db).map_or("n/a".into(), |b| g(b.2)),
            ),
        ),
    }
}

pub(super) fn check_mu_i(runs: &[RunView], an: &mut Analysis) -> Invariant {
    let name = "mu_of_I";
    // On an incline S/N = tan θ at every depth and I is uniform in the Bagnold bulk, so μ(I) only
    // emerges across inclinations: a fit needs runs at ≥ 2 different θ.
    let mut th: Vec<i64> = runs.iter().map(|v| theta_key(v.run.theta_deg)).collect();
    th.sort();
    th.dedup();
    if th.len() < 2 {
        return na(name, 0.0, format!("needs usable runs at ≥ 2 different θ (have {}): within one run μ = tan θ and I is uniform in the bulk", th.len()));
    }
    // One point per run, its bulk means: the bins of one run share their blocks, so their
    // errors are correlated and a fit over bins counted each run ~15 times (dμ/dI at "> 100σ"
    // from 673 bins; review of session 17). The mean carries the bins' mean error, as if fully
    // correlated (the conservative end); the fit's own √(χ²/dof) scaling then takes the scatter.
    let (mut x, mut y, mut s) = (Vec::new(), Vec::new(), Vec::new());
    let mut n_bins = 0;
    for v in runs {
        let rows = v.bulk_rows();
        let (Some(i), Some((mu, mue))) =
            (v.pick("inertial_number", &rows), derived(v, "mu", &rows))
        else {
            continue;
        };
        let ok: Vec<usize> = (0..rows.len())
            .filter(|&k| i[k].is_finite() && mu[k].is_finite())
            .collect();
        if ok.is_empty() {
            continue;
        }
        n_bins += ok.len();
        let mean =
            |f: &dyn Fn(usize) -> f64| ok.iter().map(|&k| f(k)).sum::<f64>() / ok.len() as f64;
        x.push(mean(&|k| i[k]));
        y.push(mean(&|k| mu[k]));
        // The bins' mean error over the bins that have one (a NaN would unweight the whole fit).
        s.push(mue.as_ref().map_or(f64::NAN, |e| {
            let f: Vec<f64> = ok.iter().map(|&k| e[k]).filter(|x| x.is_finite()).collect();
            if f.is_empty() {
                f64::NAN
            } else {
                f.iter().sum::<f64>() / f.len() as f64
            }
        }));
    }
    let span = x
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(f64::NEG_INFINITY, f64::max)
        - x.iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(f64::INFINITY, f64::min);
    let sig = s
        .iter()
        .all(|e| e.is_finite() && *e > 0.0)
        .then_some(&s[..]);
    match stats::line_fit(&x, &y, sig) {
        Some(f) if span > 0.0 => {
            an.mu_i = Some(f);
            inv(
                name,
                f.b,
                f.sb,
                0.0,
                f.b - 2.0 * f.sb > 0.0,
                format!(
                    "μ = S/N against I = γ̇ d/√(N/ρ_s), the bulk means of {} runs ({n_bins} bulk bins; I from {} to {}): μ ≈ {} + {} I (slope ± {}, {}{}); μ(I) rheology (GDR MiDi 2004) expects μ rising with I (slope > 0 at 2σ). In steady flow S/N = tan θ at every depth (momentum balance), so the fit says how I grows with θ: the μ(I) law read as I(θ)",
                    f.n,
                    g(x.iter().copied().fold(f64::INFINITY, f64::min)),
                    g(x.iter().copied().fold(f64::NEG_INFINITY, f64::max)),
                    g(f.a),
                    g(f.b),
                    g(f.sb),
                    f.chi2_text(),
                    f.scale_note()
                ),
            )
        }
        _ => na(
            name,
            0.0,
            format!(
                "needs bulk bins with `inertial_number` and μ spanning a range of I (have {})",
                x.len()
            ),
        ),
    }
}
