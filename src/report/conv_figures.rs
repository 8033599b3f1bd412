//! The cost-error figures of a convergence study (x = particle-steps and x = CPU seconds): one
//! colour, marker and line per sweep through its settings, the sweep's noise as a dashed line.
use super::convergence::{Convergence, QError, Setting, NOISE_K, QUANTITIES};
use super::plot::{make_figure, FigSpec, Figure, Kind, Panel, Series, Shape, PALETTE};
use super::ReportError;

/// The cost-error figures (x = particle-steps and x = CPU seconds), empty when the analysis does
/// not apply.
pub fn figures(c: &Convergence) -> Result<Vec<Figure>, ReportError> {
    let mut out = Vec::new();
    for (name, title, xlabel, cost) in [
        (
            "conv_cost_error_steps",
            "Speed against error: particle-steps",
            "cost [particle-steps]",
            (|s: &Setting| s.particle_steps) as fn(&Setting) -> f64,
        ),
        (
            "conv_cost_error_cpu",
            "Speed against error: CPU seconds",
            "cost [CPU s, one thread]",
            |s: &Setting| s.cpu_s,
        ),
    ] {
        let mut panels = Vec::new();
        for (q, (_, ql)) in QUANTITIES.iter().enumerate() {
            panels.push(panel(c, q, ql, xlabel, cost));
        }
        let spec = FigSpec {
            rows: 2,
            cols: 2,
            size: (1400, 1000),
            panels,
            ..Default::default()
        };
        let caption = format!(
            "Each mark is one setting of a one-dimensional sweep (colour, marker and solid line per sweep, the line joining its settings in order of cost), its error relative to the most precise (most expensive) setting of the same sweep, which is not drawn (its error is 0). Dashed, same colour: {NOISE_K}σ of the combined statistical uncertainty of the difference — a mark below its sweep's dashed line agrees with the reference within the noise. Each mark is labelled with its setting (k_n, dt, averaging time T_avg [τ], L [σ] or Δy [σ]). Filled marks: the sweep's Pareto front (no cheaper setting has a smaller error); open marks: dominated. A setting whose error is exactly 0 (it shares the reference's trajectory, e.g. bulk ν of a bin-width sweep) cannot be drawn on the log axis; the tables list it. Averaging-time and bin-width sweeps share data with their reference, so their noise lines are conservative."
        );
        out.push(make_figure(name, title, &caption, spec)?);
    }
    Ok(out)
}

fn panel(c: &Convergence, q: usize, ql: &str, xlabel: &str, cost: fn(&Setting) -> f64) -> Panel {
    let mut p = Panel {
        title: format!("({}) {ql}", (b'a' + q as u8) as char),
        xlabel: xlabel.into(),
        ylabel: "relative error vs reference".into(),
        logx: true,
        logy: true,
        empty_note: "no comparable settings".into(),
        legend_lower_right: false,
        ..Default::default()
    };
    let (mut ylo, mut yhi) = (f64::INFINITY, 0.0f64);
    for (fi, f) in c.families.iter().enumerate() {
        let color = PALETTE[fi % PALETTE.len()];
        let shape = [
            Shape::Circle,
            Shape::Triangle,
            Shape::Square,
            Shape::Diamond,
        ][fi % 4];
        let mut pts: Vec<(f64, &QError)> = f
            .settings
            .iter()
            .filter(|s| !s.reference && cost(s) > 0.0)
            .map(|s| (cost(s), &s.errors[q]))
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let noise: Vec<(f64, f64)> = pts
            .iter()
            .filter(|p| p.1.noise.is_finite() && p.1.noise > 0.0)
            .map(|p| (p.0, NOISE_K * p.1.noise))
            .collect();
        let drawn: Vec<(f64, f64)> = pts
            .iter()
            .filter(|p| p.1.error > 0.0 && p.1.error.is_finite())
            .map(|p| (p.0, p.1.error))
            .collect();
        for &(_, y) in noise.iter().chain(&drawn) {
            ylo = ylo.min(y);
            yhi = yhi.max(y);
        }
        // The noise level: a dashed line through the settings (a short tick when they share one
        // cost, e.g. a bin-width sweep that reuses one trajectory).
        let xs_equal = noise.windows(2).all(|w| w[0].0 == w[1].0);
        let noise_line: Vec<(f64, f64, f64, f64)> = if xs_equal && !noise.is_empty() {
            let hi = noise.iter().map(|b| b.1).fold(0.0, f64::max);
            let x = noise[0].0;
            vec![
                (x / 1.15, hi, f64::NAN, f64::NAN),
                (x * 1.15, hi, f64::NAN, f64::NAN),
            ]
        } else {
            noise
                .iter()
                .map(|&(x, y)| (x, y, f64::NAN, f64::NAN))
                .collect()
        };
        // The sweep's legend entry sits on its marks; on the noise line when no mark is drawn.
        let has_marks = !drawn.is_empty();
        p.series.push(Series {
            label: if has_marks {
                String::new()
            } else {
                format!("{} (noise only)", f.name)
            },
            color,
            kind: Kind::Line {
                dashed: true,
                width: 1,
            },
            pts: noise_line,
        });
        p.series.push(Series {
            label: String::new(),
            color,
            kind: Kind::Line {
                dashed: false,
                width: 1,
            },
            pts: drawn
                .iter()
                .map(|&(x, y)| (x, y, f64::NAN, f64::NAN))
                .collect(),
        });
        // Each mark names its setting's value (which k_n, dt, … a point is).
        for st in f.settings.iter().filter(|s| !s.reference && cost(s) > 0.0) {
            let e = &st.errors[q];
            if e.error > 0.0 && e.error.is_finite() {
                p.point_labels.push((
                    cost(st),
                    e.error,
                    format!("{}={}", short_name(&f.name), value_text(st.value)),
                    color,
                ));
            }
        }
        let mut first_marks = true;
        for filled in [true, false] {
            let m: Vec<(f64, f64, f64, f64)> = pts
                .iter()
                .filter(|p| p.1.pareto == filled && p.1.error > 0.0 && p.1.error.is_finite())
                .map(|p| (p.0, p.1.error, f64::NAN, f64::NAN))
                .collect();
            // The legend entry on the first non-empty set of marks (filled, else open).
            let label = if first_marks && !m.is_empty() {
                first_marks = false;
                f.name.clone()
            } else {
                String::new()
            };
            p.series.push(Series {
                label,
                color,
                kind: Kind::Marker { shape, filled },
                pts: m,
            });
        }
    }
    // Head-room above the data for the legend (upper left), a third of a decade below the data.
    if ylo.is_finite() && yhi > 0.0 {
        let n_leg = c.families.len() as f64;
        p.yrange = Some((ylo / 3.0, yhi * 10f64.powf(0.35 * n_leg + 0.3)));
    }
    p
}

/// A setting's value as a mark label: 2e5, 1e-4, 500, 0.5.
fn value_text(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-2..1e4).contains(&a) {
        super::format::fmt_sci(v)
    } else {
        super::format::fmt_num(v)
    }
}

/// The swept setting's symbol for a mark label, from the sweep's name ("stiffness k_n (dt scaled
/// with k_n)" → "k_n"): bare values such as 2e4 (k_n) and 2e-4 (dt) read alike (review of
/// session 18).
fn short_name(family: &str) -> &'static str {
    let f = family.to_lowercase();
    // "time step dt (fixed k_n)" names k_n too: the time step first.
    if f.contains("time step") {
        "dt"
    } else if f.contains("stiffness") || f.contains("k_n") {
        "k_n"
    } else if f.contains("averag") {
        "T_avg"
    } else if f.contains("length") {
        "L"
    } else if f.contains("bin") {
        "Δy"
    } else {
        "x"
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn each_sweep_names_its_setting() {
        for (name, want) in [
            ("stiffness k_n (dt scaled with k_n)", "k_n"),
            ("time step dt (fixed k_n)", "dt"),
            ("averaging time", "T_avg"),
            ("slope length L", "L"),
            ("bin width Δy", "Δy"),
        ] {
            assert_eq!(super::short_name(name), want, "{name}");
        }
    }
}
