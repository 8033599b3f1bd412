//! The paper's figures: Figs. 1–3, the velocity profiles with Bagnold fits, μ(I) and spin vs
//! −½ dv_x/dy, as [`FigSpec`]s of the plot layer ([`super::plot`]).
//! Units: σ = m = g = 1, τ = √(σ/g); stresses in m g/σ, T in m g σ.
use super::data::RunView;
use super::invariants::Analysis;
use super::plot::{make_figure, FigSpec, Figure, Kind, Panel, Series, GREY};
use super::theory_params::TheoryParams;
use super::{ReportError, StudyResults};
use crate::theory::kinetic::{self, NU_C};
use plotters::style::RGBColor;

mod style;
pub mod timeseries;

use style::Styler;
pub use style::STRIP_MIN_RUNS;

fn col_pts(v: &RunView, xname: &str, yname: &str, rows: &[usize]) -> Vec<(f64, f64, f64, f64)> {
    let (Some(x), Some(y)) = (v.pick(xname, rows), v.pick(yname, rows)) else {
        return Vec::new();
    };
    let ye = v
        .pick_err(yname, rows)
        .unwrap_or_else(|| vec![f64::NAN; rows.len()]);
    let xe = if xname == "y" {
        vec![f64::NAN; rows.len()]
    } else {
        v.pick_err(xname, rows)
            .unwrap_or_else(|| vec![f64::NAN; rows.len()])
    };
    (0..rows.len())
        .map(|i| (x[i], y[i], ye[i], xe[i]))
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect()
}

fn line(label: impl Into<String>, color: RGBColor, dashed: bool, pts: Vec<(f64, f64)>) -> Series {
    Series {
        label: label.into(),
        color,
        kind: Kind::Line { dashed, width: 2 },
        pts: pts
            .into_iter()
            .map(|(x, y)| (x, y, f64::NAN, f64::NAN))
            .collect(),
    }
}

fn theory_curve(f: impl Fn(f64) -> Option<f64>, lo: f64, hi: f64) -> Vec<(f64, f64)> {
    let n = 300;
    (0..=n)
        .filter_map(|i| {
            let nu = lo + (hi - lo) * i as f64 / n as f64;
            f(nu).filter(|v| v.is_finite()).map(|v| (nu, v))
        })
        .collect()
}

/// Build every figure of the report.
/// Build the paper's figures; the theory curves are those of `tp` (one set per e_p of the study).
pub fn draw_all(
    study: &StudyResults,
    an: &Analysis,
    tp: &TheoryParams,
) -> Result<Vec<Figure>, ReportError> {
    let st = Styler::new(study);
    let views: Vec<RunView> = study.runs.iter().map(RunView::new).collect();
    let diagnostic = if an.fits.diagnostic {
        " No run is steady and fluid: every panel draws each run with a bulk, marked \"(diagnostic)\", as the checks fit them (they cannot pass)."
    } else {
        ""
    };
    let specs = vec![
        ("fig1_profiles", "Fig. 1 — depth profiles", fig1(&views, an, &st), "(a) packing fraction ν(y); (b) T(y) (lines) and T̃(y)/f (marks) on a log axis down to 10⁻³ of the largest T, f the per-run least-squares factor T̃ ≈ f T in the bulk (printed in the legend); (c) ∂_y q/(S γ̇): measured (solid) and the paper's estimate from q = −f4 T^½ ∂_y T (dashed); (d) T/γ̇² (the paper's inset). Bulk region shaded by the bulk bins only. Runs that crystallised or are unsteady are drawn in (a) only, marked \"(excluded)\"; (b)–(d) show the runs used in the fits."),
        ("fig2_f1_f2", "Fig. 2 — N/T and S/(√T γ̇) against ν", fig2(&views, an, &st, tp), "Runs used in the fits (steady, not crystallised). Open marks: bins outside the bottom layer (ν ≥ 0.5); filled marks: bottom layer. Lines: f1 and f2 of Table I (t = T̃/T = 1 solid, 0.5 dashed)."),
        ("fig3_f3_tan", "Fig. 3 — dissipation and the tan θ(ν) relation", fig3(&views, an, &st, tp), "(a) S γ̇/T^(3/2) in the bulk bins of the runs used in the fits (steady, not crystallised) against f3 for several t = T̃/T; (b) tan θ against the bulk ν of each run (error bars: 1σ), with √(f2 f3)/f1 for several t. The simulation's and theory's slopes dν/dθ are in the invariants."),
        ("fig4_velocity", "Velocity profiles and Bagnold fits", fig_velocity(&views, an, &st), "v_x(y) with the fit u0 + A[H_s^(3/2) − (H_s − y)^(3/2)] between the bottom and surface layers (dashed), H_s the measured surface height. Runs the fits leave out (crystallised, unsteady) are marked \"(excluded)\" and have no fit."),
        ("fig5_mu_I", "μ(I) beyond the paper", fig_mu_i(&views, an, &st), "μ = S/N against the inertial number I = γ̇ σ/√(N/ρ_s) in the bulk bins of the runs used in the fits (steady, not crystallised), with the straight-line fit."),
        ("fig6_spin", "Mean spin against −½ dv_x/dy", fig_spin(&views, an, &st), "Marks: mean particle spin ω(y); lines: −½ dv_x/dy (half the vorticity), the kinetic theory's assumption. Runs the fits leave out are marked \"(excluded)\"."),
    ];
    let naming = if st.base.is_empty() {
        ""
    } else {
        " Runs are named by the settings in which they differ from the sweep's most common value of each setting; a run with all of them is marked \"base:\"."
    };
    specs
        .into_iter()
        .map(|(name, title, spec, caption)| {
            make_figure(
                name,
                title,
                &format!("{caption}{diagnostic}{naming}"),
                st.to_strip(spec),
            )
        })
        .collect()
}

fn fig1(views: &[RunView], an: &Analysis, st: &Styler) -> FigSpec {
    // Panel (a): y up to 5σ above the highest measured surface; a few disks thrown far above a
    // thin fast layer (the flow-rule study's 24° layers) would otherwise squeeze its profiles.
    let top = views
        .iter()
        .map(|v| v.run.summary.surface)
        .filter(|h| h.is_finite())
        .fold(f64::NAN, f64::max);
    let mut a = Panel {
        title: "(a) packing fraction".into(),
        xlabel: "y [σ]".into(),
        ylabel: "ν".into(),
        xrange: top.is_finite().then_some((0.0, top + 5.0)),
        ..Default::default()
    };
    let mut b = Panel {
        title: "(b) T (lines), T̃/f (marks)".into(),
        xlabel: "y [σ]".into(),
        ylabel: "T, T̃/f [m g σ]".into(),
        // T falls by 1–2 decades from the base to the surface: a linear axis pressed the bulk's
        // profiles against 0 under the base layer's peak (review of session 17).
        logy: true,
        ..Default::default()
    };
    let mut c = Panel {
        title: "(c) (dq/dy)/(S dv/dy): measured (solid), f4 estimate (dashed)".into(),
        xlabel: "y [σ]".into(),
        ylabel: "(dq/dy) / (S dv/dy)".into(),
        yrange: Some((-0.6, 0.6)),
        ..Default::default()
    };
    let mut d = Panel {
        title: "(d) T/(dv/dy)² outside the bottom layer (paper: inset of c)".into(),
        xlabel: "y [σ]".into(),
        ylabel: "T/(dv/dy)² [m σ²]".into(),
        ..Default::default()
    };
    for v in views {
        let col = st.color(v);
        let all: Vec<usize> = (0..v.n_rows()).collect();
        let lab = st.legend_marked(v, &an.fits);
        let factor = an.run_trot_factor.get(&v.run.key).map(|&(f, _)| f);
        // In strip mode the strip shows (a)'s entry: it carries (b)'s factor f.
        let shown = match factor {
            Some(f) if st.strip && an.fits.contains(v) => format!("{lab} ((b): T̃/f, f = {f:.3})"),
            _ => lab.clone(),
        };
        let s = Series {
            label: shown,
            color: col,
            kind: Kind::Marker {
                shape: st.shape(v),
                filled: false,
            },
            pts: col_pts(v, "y", "nu", &all),
        };
        a.series.push(line(
            "",
            col,
            false,
            s.pts.iter().map(|q| (q.0, q.1)).collect(),
        ));
        a.series.push(s);
        // Panels (b)–(d): the runs the fits use; an accelerating run's T near the base is 10×
        // the others' and would flatten every other curve.
        if !an.fits.contains(v) {
            continue;
        }
        let tp = col_pts(v, "y", "T", &all);
        b.series.push(line(
            match factor {
                Some(f) => format!("{lab} (marks: T̃/f, f = {f:.3})"),
                None => lab.clone(),
            },
            col,
            false,
            tp.iter().map(|q| (q.0, q.1)).collect(),
        ));
        if let Some(f) = factor {
            let tr: Vec<(f64, f64, f64, f64)> = col_pts(v, "y", "T_rot", &all)
                .into_iter()
                .map(|q| (q.0, q.1 / f, q.2 / f, q.3))
                .collect();
            b.series.push(Series {
                label: String::new(),
                color: col,
                kind: Kind::Marker {
                    shape: st.shape(v),
                    filled: false,
                },
                pts: tr,
            });
        }
        let dq = col_pts(v, "y", "dq_over_Sgdot", &all);
        // The marks carry the label: their shape tells H and BC apart, where two runs of one
        // colour (same θ and settings) would show the same solid line in the legend.
        c.series.push(Series {
            label: lab.clone(),
            color: col,
            kind: Kind::Marker {
                shape: st.shape(v),
                filled: false,
            },
            pts: dq.clone(),
        });
        c.series.push(line(
            "",
            col,
            false,
            dq.iter().map(|q| (q.0, q.1)).collect(),
        ));
        if let (Some(est), Some(y)) = (an.dq_f4.get(&v.run.key), v.col("y")) {
            let pts: Vec<(f64, f64)> = y
                .iter()
                .zip(est)
                .filter(|(y, e)| y.is_finite() && e.is_finite())
                .map(|(y, e)| (*y, *e))
                .collect();
            c.series.push(line("", col, true, pts));
        }
        let outer = v.outer_rows();
        d.series.push(Series {
            label: lab,
            color: col,
            kind: Kind::Marker {
                shape: st.shape(v),
                filled: false,
            },
            pts: col_pts(v, "y", "T_over_gdot2", &outer),
        });
    }
    c.series
        .push(line("±0.1 (paper's bound)", GREY, true, vec![]));
    // The log axis of (b) spans 3 decades below the largest T: the empty bins above the surface
    // hold a disk at rest now and then (T ≈ 1e-17), which would stretch it over 18.
    if let Some((_, t_max)) = b.positive_y_extent() {
        b.yrange = Some((T_DECADES_BELOW * t_max, 2.0 * t_max));
    }
    let off = clip_far_above(&mut d, OFF_SCALE);
    if off > 0 {
        d.title = format!(
            "(d) T/(dv/dy)² outside the bottom layer: {off} point(s) > {OFF_SCALE}× median, off scale"
        );
    }
    FigSpec {
        rows: 2,
        cols: 2,
        size: (1400, 1050),
        panels: vec![a, b, c, d],
        ..Default::default()
    }
}

/// Lower end of fig. 1 (b)'s log axis, relative to the largest T drawn.
const T_DECADES_BELOW: f64 = 1e-3;
/// Panel (d)'s scale ends at this multiple of the median T/γ̇²: in a bin where dv/dy ≈ 0 (a
/// layer that has nearly stopped, the bistability study's 18.75° layers) T/γ̇² reaches 1e7 and
/// would flatten every flowing run's profile (≈ 1.4–3.5) onto the axis.
const OFF_SCALE: f64 = 10.0;

/// Set the panel's y range to its points up to `factor` × their median (with their error bars)
/// when some lie above; returns how many lie above (0: the range is left automatic).
fn clip_far_above(p: &mut Panel, factor: f64) -> usize {
    let mut ys: Vec<f64> = p
        .series
        .iter()
        .flat_map(|s| s.pts.iter().map(|q| q.1))
        .filter(|y| y.is_finite())
        .collect();
    if ys.len() < 3 {
        return 0;
    }
    ys.sort_by(f64::total_cmp);
    let median = ys[ys.len() / 2];
    if !(median > 0.0) {
        return 0;
    }
    let cut = factor * median;
    let off = ys.iter().filter(|&&y| y > cut).count();
    if off == 0 {
        return 0;
    }
    let kept = p
        .series
        .iter()
        .flat_map(|s| s.pts.iter())
        .filter(|q| q.1.is_finite() && q.1 <= cut);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for q in kept {
        // Error bars count up to the cut: a moderate value with a huge error (dv/dy ≈ 0 ± a lot)
        // would flatten the panel again.
        let e = if q.2.is_finite() && q.2 > 0.0 {
            q.2
        } else {
            0.0
        };
        lo = lo.min(q.1 - e);
        hi = hi.max((q.1 + e).min(cut));
    }
    let pad = 0.05 * (hi - lo).max(1e-12);
    p.yrange = Some((lo - pad, hi + pad));
    off
}

fn fig2(views: &[RunView], an: &Analysis, st: &Styler, tp: &TheoryParams) -> FigSpec {
    let mut a = Panel {
        title: "(a) N/T against ν".into(),
        xlabel: "ν".into(),
        ylabel: "N/T [σ⁻²]".into(),
        logy: true,
        ..Default::default()
    };
    let mut b = Panel {
        title: "(b) S/(√T dv/dy) against ν".into(),
        xlabel: "ν".into(),
        ylabel: "S/(√T dv/dy) [√m σ⁻¹]".into(),
        logy: true,
        ..Default::default()
    };
    let mut numin: f64 = 0.5;
    // Only the runs the fits use (steady, not crystallised): an accelerating or partly ordered
    // run's bins fall far off the curves and would read as a failure of f1/f2.
    for v in views.iter().filter(|v| an.fits.contains(v)) {
        let col = st.color(v);
        let outer = v.outer_rows();
        let bottom: Vec<usize> = v
            .bottom_rows()
            .into_iter()
            .filter(|&i| v.col("nu").is_some_and(|n| n[i] >= 0.3))
            .collect();
        for (panel, name) in [(&mut a, "N_over_T"), (&mut b, "S_over_sqrtT_gdot")] {
            let o = col_pts(v, "nu", name, &outer);
            let bo = col_pts(v, "nu", name, &bottom);
            numin = numin.min(bo.iter().chain(&o).map(|q| q.0).fold(1.0, f64::min));
            panel.series.push(Series {
                label: st.legend_marked(v, &an.fits),
                color: col,
                kind: Kind::Marker {
                    shape: st.shape(v),
                    filled: false,
                },
                pts: o,
            });
            panel.series.push(Series {
                label: String::new(),
                color: col,
                kind: Kind::Marker {
                    shape: st.shape(v),
                    filled: true,
                },
                pts: bo,
            });
        }
    }
    let lo = (numin - 0.02).max(0.05);
    let hi = NU_C - 0.005;
    a.xrange = Some((lo, NU_C));
    b.xrange = Some((lo, NU_C));
    for (k, p) in tp.curves().iter().enumerate() {
        let sfx = tp.suffix(p);
        let (black, grey) = curve_colors(k);
        a.series.push(line(
            format!("f1 (Table I){sfx}"),
            black,
            false,
            theory_curve(|nu| kinetic::f1(nu, p).ok(), lo, hi),
        ));
        b.series.push(line(
            format!("f2, t = 1{sfx}"),
            black,
            false,
            theory_curve(|nu| kinetic::f2(nu, p).ok(), lo, hi),
        ));
        b.series.push(line(
            format!("f2, t = 0.5{sfx}"),
            grey,
            true,
            theory_curve(|nu| kinetic::f2(nu, &p.with_t(0.5)).ok(), lo, hi),
        ));
    }
    for pnl in [&mut a, &mut b] {
        pnl.empty_note = "no profile data".into();
    }
    FigSpec {
        rows: 1,
        cols: 2,
        size: (1400, 560),
        panels: vec![a, b],
        ..Default::default()
    }
}

/// Theory-curve colours of the k-th e_p: black and grey for the first, then darker hues.
fn curve_colors(k: usize) -> (RGBColor, RGBColor) {
    match k {
        0 => (RGBColor(0, 0, 0), GREY),
        1 => (RGBColor(120, 40, 0), RGBColor(190, 120, 80)),
        2 => (RGBColor(0, 70, 120), RGBColor(90, 140, 190)),
        _ => (RGBColor(90, 0, 90), RGBColor(170, 90, 170)),
    }
}

fn t_list(an: &Analysis) -> Vec<(f64, String, bool)> {
    let mut ts = vec![
        (1.0, "t = 1".to_string(), false),
        (0.75, "t = 0.75".to_string(), true),
        (0.5, "t = 0.5".to_string(), true),
    ];
    if let Some((t, _)) = an.t_measured {
        if t.is_finite() && t >= 0.0 {
            ts.push((t, format!("t = {:.3} (measured)", t), false));
        }
    }
    ts
}

fn fig3(views: &[RunView], an: &Analysis, st: &Styler, tp: &TheoryParams) -> FigSpec {
    let mut a = Panel {
        title: "(a) S (dv/dy) / T^1.5 in the bulk against ν".into(),
        xlabel: "ν".into(),
        ylabel: "S (dv/dy) / T^1.5 [σ⁻³/√m]".into(),
        logy: true,
        ..Default::default()
    };
    let mut b = Panel {
        title: "(b) tan θ against the bulk ν".into(),
        xlabel: "bulk ν".into(),
        ylabel: "tan θ".into(),
        ..Default::default()
    };
    let mut numin: f64 = 0.6;
    let mut bulk_min: f64 = 0.75;
    for v in views {
        let col = st.color(v);
        let rows = v.bulk_rows();
        // Panel (a) shows the runs the fits use: an unsteady run's bins (an accelerating flow,
        // a partly ordered one) scatter over decades and would hide the comparison with f3.
        if an.fits.contains(v) {
            let pts = col_pts(v, "nu", "Sgdot_over_T32", &rows);
            numin = numin.min(pts.iter().map(|q| q.0).fold(1.0, f64::min));
            a.series.push(Series {
                label: st.legend_marked(v, &an.fits),
                color: col,
                kind: Kind::Marker {
                    shape: st.shape(v),
                    filled: false,
                },
                pts,
            });
        }
        let bulk = v.bulk("nu").or_else(|| {
            let r = v.bulk_rows();
            super::stats::weighted_mean(&v.pick("nu", &r)?, v.pick_err("nu", &r).as_deref())
        });
        if let Some((nu, e)) = bulk {
            bulk_min = bulk_min.min(nu);
            b.series.push(Series {
                label: st.legend_marked(v, &an.fits),
                color: col,
                kind: Kind::Marker {
                    shape: st.shape(v),
                    filled: true,
                },
                pts: vec![(nu, v.run.theta_deg.to_radians().tan(), f64::NAN, e)],
            });
        }
    }
    let lo = (numin - 0.03).max(0.05);
    let hi = NU_C - 0.002;
    a.xrange = Some((lo, NU_C));
    let lo_b = (bulk_min - 0.06).max(0.05);
    b.xrange = Some((lo_b, NU_C));
    for (k, p) in tp.curves().iter().enumerate() {
        let sfx = tp.suffix(p);
        for (i, (t, lab, dashed)) in t_list(an).into_iter().enumerate() {
            let c = if k == 0 {
                [
                    RGBColor(0, 0, 0),
                    GREY,
                    RGBColor(160, 100, 40),
                    RGBColor(200, 0, 120),
                ][i.min(3)]
            } else {
                curve_colors(k).1
            };
            let pt = p.with_t(t);
            if pt.validate().is_err() {
                continue;
            }
            let lab = format!("{lab}{sfx}");
            a.series.push(line(
                format!("f3, {lab}"),
                c,
                dashed,
                theory_curve(|nu| kinetic::f3(nu, &pt).ok(), lo, hi),
            ));
            b.series.push(line(
                format!("√(f2 f3)/f1, {lab}"),
                c,
                dashed,
                theory_curve(|nu| kinetic::tan_theta(nu, &pt).ok(), lo_b, hi),
            ));
        }
    }
    b.legend_lower_right = true;
    // The legend (one entry per run and curve) fills the lower right: extend the y axis below the
    // data by the share of the panel height the legend takes, so it hides no run's point.
    let ys: Vec<f64> = b
        .series
        .iter()
        .flat_map(|s| s.pts.iter().map(|q| q.1))
        .filter(|y| y.is_finite())
        .collect();
    let (ylo, yhi) = ys
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &y| {
            (l.min(y), h.max(y))
        });
    if ylo < yhi {
        let share = (st.panel_entries(&b) as f64 * 0.04).clamp(0.2, 0.7);
        let pad = 0.03 * (yhi - ylo);
        let lo = ylo - (yhi - ylo) * share / (1.0 - share) - pad;
        b.yrange = Some((lo.max(0.0), yhi + pad));
    }
    a.empty_note = "no bulk data".into();
    b.empty_note = "no bulk data".into();
    FigSpec {
        rows: 1,
        cols: 2,
        size: (1400, 560),
        panels: vec![a, b],
        ..Default::default()
    }
}

fn fig_velocity(views: &[RunView], an: &Analysis, st: &Styler) -> FigSpec {
    let mut a = Panel {
        title: "v_x(y) and Bagnold fits".into(),
        xlabel: "y [σ]".into(),
        ylabel: "v_x [√(g σ)]".into(),
        ..Default::default()
    };
    for v in views {
        let col = st.color(v);
        let all: Vec<usize> = (0..v.n_rows()).collect();
        a.series.push(Series {
            label: st.legend_marked(v, &an.fits),
            color: col,
            kind: Kind::Marker {
                shape: st.shape(v),
                filled: false,
            },
            pts: col_pts(v, "y", "vx", &all),
        });
        // The fit only for the runs the fits use (the analysis fits every run for display).
        if let Some(f) = an.bagnold.get(&v.run.key).filter(|_| an.fits.contains(v)) {
            let n = 100;
            let pts = (0..=n).map(|i| {
                let y = f.y_lo + (f.y_hi - f.y_lo) * i as f64 / n as f64;
                (y, f.eval(y))
            });
            let first = !a.series.iter().any(|s| s.label.starts_with("Bagnold"));
            let lab = if first { "Bagnold fits" } else { "" };
            a.series.push(Series {
                label: lab.into(),
                color: RGBColor(0, 0, 0),
                kind: Kind::Line {
                    dashed: true,
                    width: 1,
                },
                pts: pts.map(|(x, y)| (x, y, f64::NAN, f64::NAN)).collect(),
            });
        }
    }
    a.empty_note = "no velocity profile".into();
    FigSpec {
        rows: 1,
        cols: 1,
        size: (900, 620),
        panels: vec![a],
        ..Default::default()
    }
}

fn fig_mu_i(views: &[RunView], an: &Analysis, st: &Styler) -> FigSpec {
    let mut a = Panel {
        title: "μ = S/N against I (bulk bins)".into(),
        xlabel: "I = (dv/dy) σ / √(N/ρ_s)".into(),
        ylabel: "μ = S/N".into(),
        ..Default::default()
    };
    let mut imin = f64::INFINITY;
    let mut imax = f64::NEG_INFINITY;
    // The runs the fit uses (invariants::check_mu_i): a partly ordered run's bulk bins scatter
    // over I at its own μ and would stretch the fit line beyond its data.
    for v in views.iter().filter(|v| an.fits.contains(v)) {
        let rows = v.bulk_rows();
        let pts = col_pts(v, "inertial_number", "mu", &rows);
        for q in &pts {
            imin = imin.min(q.0);
            imax = imax.max(q.0);
        }
        a.series.push(Series {
            label: st.legend_marked(v, &an.fits),
            color: st.color(v),
            kind: Kind::Marker {
                shape: st.shape(v),
                filled: false,
            },
            pts,
        });
    }
    if let Some(f) = an.mu_i {
        if imin.is_finite() {
            a.series.push(line(
                format!("μ = {:.3} + {:.3} I", f.a, f.b),
                RGBColor(0, 0, 0),
                true,
                vec![(imin, f.a + f.b * imin), (imax, f.a + f.b * imax)],
            ));
        }
    }
    a.empty_note = "no inertial-number data".into();
    FigSpec {
        rows: 1,
        cols: 1,
        size: (900, 620),
        panels: vec![a],
        ..Default::default()
    }
}

fn fig_spin(views: &[RunView], an: &Analysis, st: &Styler) -> FigSpec {
    let mut a = Panel {
        title: "spin ω(y) (marks) and −½ dv_x/dy (lines)".into(),
        xlabel: "y [σ]".into(),
        ylabel: "ω, −½ dv_x/dy [τ⁻¹]".into(),
        ..Default::default()
    };
    for v in views {
        let col = st.color(v);
        let all: Vec<usize> = (0..v.n_rows())
            .filter(|&i| v.col("nu").is_none_or(|n| n[i] >= 0.3))
            .collect();
        a.series.push(Series {
            label: st.legend_marked(v, &an.fits),
            color: col,
            kind: Kind::Marker {
                shape: st.shape(v),
                filled: false,
            },
            pts: col_pts(v, "y", "spin", &all),
        });
        let hv = if v.col("half_vorticity").is_some() {
            col_pts(v, "y", "half_vorticity", &all)
        } else {
            col_pts(v, "y", "shear_rate", &all)
                .into_iter()
                .map(|q| (q.0, -0.5 * q.1, f64::NAN, f64::NAN))
                .collect()
        };
        a.series.push(line(
            "",
            col,
            false,
            hv.iter().map(|q| (q.0, q.1)).collect(),
        ));
    }
    a.empty_note = "no spin profile".into();
    FigSpec {
        rows: 1,
        cols: 1,
        size: (900, 620),
        panels: vec![a],
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::plot::{Shape, PALETTE};
    use crate::report::synthetic::{synthetic_study, SynthOptions};

    #[test]
    fn a_sweep_of_one_point_has_legends_without_theta_h_bc_and_a_colour_per_value() {
        let mut study = synthetic_study(&SynthOptions::default());
        let base = study.runs[0].clone();
        study.runs = ["20000", "200000"]
            .iter()
            .map(|kn| {
                let mut r = base.clone();
                r.coords.push(("model.kn".into(), kn.to_string()));
                r
            })
            .collect();
        let st = Styler::new(&study);
        let views: Vec<RunView> = study.runs.iter().map(RunView::new).collect();
        assert_eq!(st.legend(&views[0]), "kn=20000");
        assert_eq!(st.legend(&views[1]), "kn=200000");
        assert_ne!(st.color(&views[0]), st.color(&views[1]));
        // Runs at different θ, H or BC keep their full labels.
        let full = synthetic_study(&SynthOptions::default());
        let st = Styler::new(&full);
        let v = RunView::new(&full.runs[0]);
        assert_eq!(st.legend(&v), v.label());
    }

    /// A convergence-like sweep around a base (k_n with dt scaled, dt alone, L), 7 runs.
    fn sweep_study() -> StudyResults {
        let mut study = synthetic_study(&SynthOptions::default());
        let base = study.runs[0].clone();
        let settings: Vec<[&str; 3]> = vec![
            ["200000", "0.0001", "20"],
            ["20000", "0.00031645569620253165", "20"],
            ["60000", "0.0001825", "20"],
            ["200000", "0.0002", "20"],
            ["200000", "0.00005", "20"],
            ["200000", "0.0001", "40"],
            ["200000", "0.0001", "100"],
        ];
        study.runs = settings
            .iter()
            .enumerate()
            .map(|(k, [kn, dt, l])| {
                let mut r = base.clone();
                r.key = format!("{k:064}");
                r.coords.push(("model.kn".into(), kn.to_string()));
                r.coords.push(("run.dt".into(), dt.to_string()));
                r.coords.push(("scene.L".into(), l.to_string()));
                r
            })
            .collect();
        crate::report::labels::mark_label_coords(&mut study.runs);
        study
    }

    /// How many texts of an SVG are `label` or start with it and a space.
    fn svg_texts(svg: &str, label: &str) -> usize {
        svg.lines()
            .map(str::trim)
            .filter(|t| *t == label || t.starts_with(&format!("{label} ")))
            .count()
    }

    /// In that sweep runs are named by what differs from the base and the base by all its
    /// settings; with ≥ STRIP_MIN_RUNS runs every figure lists each run at most once (in its
    /// strip, no run entry left in a panel), and fig. 1 (a), which draws every run, exactly once.
    #[test]
    fn a_sweep_around_a_base_names_what_differs_and_lists_runs_once_under_the_panels() {
        let study = sweep_study();
        let st = Styler::new(&study);
        let views: Vec<RunView> = study.runs.iter().map(RunView::new).collect();
        let legends: Vec<String> = views.iter().map(|v| st.legend(v)).collect();
        assert_eq!(legends[0], "base: kn=200000 dt=0.0001 L=20");
        assert_eq!(legends[1], "kn=20000 dt=3.165e-4");
        assert_eq!(legends[3], "dt=0.0002");
        assert_eq!(legends[6], "L=100");
        let mut colours: Vec<(u8, u8, u8)> = views
            .iter()
            .map(|v| {
                let c = st.color(v);
                (c.0, c.1, c.2)
            })
            .collect();
        colours.sort();
        colours.dedup();
        assert_eq!(colours.len(), views.len(), "a colour per setting");
        assert!(st.strip, "{} runs: strip mode", views.len());
        let an = crate::report::invariants::analyse(&study);
        let figs = draw_all(&study, &an, &TheoryParams::of(&study)).expect("figures");
        for f in &figs {
            for l in &legends {
                // Each run is listed once, in the strip, and in no panel legend (plotters' SVG
                // puts a text on its own line).
                let n = svg_texts(&f.svg, l);
                assert!(n <= 1, "{}: {l:?} drawn {n} times", f.name);
            }
        }
        let fig1 = figs
            .iter()
            .find(|f| f.name == "fig1_profiles")
            .expect("fig 1");
        for l in &legends {
            assert_eq!(svg_texts(&fig1.svg, l), 1, "fig 1 lists {l:?} once");
        }
    }

    /// Without a dominant value (a two-run k_n sweep) there is no base: both runs are named in
    /// full, and a handful of runs keep their legends in the panels.
    #[test]
    fn a_tie_has_no_base_and_few_runs_keep_panel_legends() {
        let mut study = sweep_study();
        study.runs.truncate(2);
        crate::report::labels::mark_label_coords(&mut study.runs);
        let st = Styler::new(&study);
        let v: Vec<RunView> = study.runs.iter().map(RunView::new).collect();
        assert_eq!(st.legend(&v[0]), "kn=200000 dt=0.0001");
        assert!(!st.strip);
    }

    /// A point 1e7 above a profile near 1.5 leaves the scale to the profile, and the title counts
    /// it; a panel without such a point keeps its automatic range.
    #[test]
    fn a_point_far_above_the_median_is_off_scale_and_counted() {
        let pts = |ys: &[f64]| ys.iter().map(|&y| (1.0, y, 0.05, f64::NAN)).collect();
        let mut p = Panel {
            series: vec![Series {
                label: String::new(),
                color: GREY,
                kind: Kind::Marker {
                    shape: Shape::Circle,
                    filled: false,
                },
                pts: pts(&[1.4, 1.5, 1.6, 2.0, 3.5, 1.25e7]),
            }],
            ..Default::default()
        };
        assert_eq!(clip_far_above(&mut p, OFF_SCALE), 1);
        let (lo, hi) = p.yrange.expect("a range");
        assert!(lo < 1.35 && hi > 3.55 && hi < 4.0, "{lo}..{hi}");
        p.series[0].pts = pts(&[1.4, 1.5, 1.6, 2.0, 3.5]);
        p.yrange = None;
        assert_eq!(clip_far_above(&mut p, OFF_SCALE), 0);
        assert_eq!(p.yrange, None);
    }

    /// A crystallised run is named "(excluded)" in every figure that draws it, and fig. 5 (the μ(I)
    /// fit over the usable runs) does not draw it: before, figs. 4–6 drew it under its plain name.
    #[test]
    fn an_excluded_run_is_marked_wherever_it_is_drawn() {
        let study = synthetic_study(&SynthOptions {
            crystallize: Some(1),
            ..Default::default()
        });
        let st = Styler::new(&study);
        let views: Vec<RunView> = study.runs.iter().map(RunView::new).collect();
        assert!(!views[1].usable() && views[0].usable());
        let name = st.legend(&views[1]);
        let marked = format!("{name} (excluded)");
        let an = crate::report::invariants::analyse(&study);
        assert_eq!(st.legend_marked(&views[1], &an.fits), marked);
        let figs = draw_all(&study, &an, &TheoryParams::of(&study)).expect("figures");
        for f in &figs {
            let plain = svg_texts(&f.svg, &name) - svg_texts(&f.svg, &marked);
            assert_eq!(plain, 0, "{}: {name:?} drawn unmarked", f.name);
            let want = match f.name.as_str() {
                "fig1_profiles" | "fig3_f3_tan" | "fig4_velocity" | "fig6_spin" => 1,
                _ => 0,
            };
            assert_eq!(svg_texts(&f.svg, &marked), want, "{}: {marked:?}", f.name);
        }
    }

    /// With no steady, fluid run the checks fit every run with a bulk as a diagnostic; every
    /// figure then draws those runs, marked "(diagnostic)", and its caption says why. Before,
    /// figs. 2, 3 (a) and 5 and panels (b)–(d) of fig. 1 were empty while the checks fitted the
    /// runs they left out.
    #[test]
    fn with_no_usable_run_every_figure_draws_the_diagnostic_runs_marked() {
        let study = synthetic_study(&SynthOptions {
            thetas: vec![22.0],
            depths: vec![50.0],
            bcs: vec!["BC1".into()],
            unsteady: Some(0),
            ..Default::default()
        });
        let st = Styler::new(&study);
        let v = RunView::new(&study.runs[0]);
        assert!(!v.usable());
        let an = crate::report::invariants::analyse(&study);
        assert!(an.fits.diagnostic && an.fits.contains(&v));
        let marked = format!("{} (diagnostic)", st.legend(&v));
        assert_eq!(st.legend_marked(&v, &an.fits), marked);
        let figs = draw_all(&study, &an, &TheoryParams::of(&study)).expect("figures");
        assert_eq!(figs.len(), 6);
        for f in &figs {
            // Panels that draw the run: fig. 1 (a)–(d), fig. 2 (a)–(b), fig. 3 (a)–(b), one
            // each in figs. 4–6. Unmarked entries would hide that no check can pass.
            let want = match f.name.as_str() {
                "fig1_profiles" => 4,
                "fig2_f1_f2" | "fig3_f3_tan" => 2,
                _ => 1,
            };
            assert_eq!(svg_texts(&f.svg, &marked), want, "{}: {marked:?}", f.name);
            assert_eq!(svg_texts(&f.svg, &st.legend(&v)), want, "{}", f.name);
            assert!(f.caption.contains("marked \"(diagnostic)\""), "{}", f.name);
        }
    }

    /// 16 settings of one coordinate get 16 different colours (the palette has no two alike).
    #[test]
    fn sixteen_settings_get_sixteen_colours() {
        let mut study = synthetic_study(&SynthOptions::default());
        let base = study.runs[0].clone();
        study.runs = (0..PALETTE.len())
            .map(|k| {
                let mut r = base.clone();
                r.key = format!("{k:064}");
                r.coords
                    .push(("model.kn".into(), format!("{}", 10000 * (k + 1))));
                r
            })
            .collect();
        let st = Styler::new(&study);
        let mut colours: Vec<(u8, u8, u8)> = study
            .runs
            .iter()
            .map(|r| {
                let c = st.color(&RunView::new(r));
                (c.0, c.1, c.2)
            })
            .collect();
        colours.sort();
        colours.dedup();
        assert_eq!(colours.len(), PALETTE.len());
    }
}
