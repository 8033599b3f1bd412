//! "What this study found": the answer of a study whose question is not the paper's, before the
//! paper's claims. A convergence sweep names its adequate settings; a study whose runs end in
//! different regimes counts them; a depth scan gives h_stop(θ), the angle at which half its layers
//! flow, and how many (θ, H) cells ended both ways. A study of thick steady flows (the paper's
//! grid) has no such box: its answer is the claims table itself.
use super::flowrule::{self, LayerState};
use super::format::pm;
use super::regime::{classify_run, Regime};
use super::render::Block;
use super::threshold::{self, Counting, Threshold};
use super::{Report, StudyResults};
use crate::study::simulate::watchdog::MAX_RECOVERIES;

/// The paper's thinnest layer [σ]: below it the claims table tests another flow than the paper's.
const PAPER_MIN_H: f64 = 50.0;
/// Mean speed above which a crystallised layer is said to slide as a plug [√(gσ)] (the regime's
/// creeping limit).
const SLIDING_U: f64 = 0.1;

/// The box's blocks (heading first), or nothing when the study has no answer of its own.
pub fn blocks(rep: &Report) -> Vec<Block> {
    let study = rep.study;
    let mut lines = Vec::new();
    if let Some(c) = rep.conv.as_ref().filter(|c| !c.families.is_empty()) {
        for f in &c.families {
            lines.push(format!("{}: {}", f.name, f.statement));
        }
        lines.push("The tables per sweep are under \"Speed against error\" below. The paper's claims that follow pool runs of different numerical settings: read them as a check of the set-up, not of the paper.".into());
    }
    let counts = regime_counts(study);
    // Steady and slowly drifting runs both enter the fits: a study of only those has nothing
    // to count (convergence printed "14 flowing (12 steady, 2 slowly drifting)").
    let mixed = counts.iter().any(|(r, _)| !r.usable());
    let materials = materials(study);
    let depth_scan = flowrule::applies(study) && materials.is_none();
    if mixed || depth_scan {
        lines.push(format!(
            "How the {} runs ended: {}.",
            study.runs.len(),
            ended_text(&counts)
        ));
        if let Some(l) = by_axis_line(study) {
            lines.push(l);
        }
        if !depth_scan {
            if let Some(l) = unusable_runs_line(study) {
                lines.push(l);
            }
        }
    }
    if let Some(l) = watchdog_line(study) {
        lines.push(l);
    }
    if let Some(l) = steady_times_line(study) {
        lines.push(l);
    }
    if let Some(l) = super::relaxation::biased_line(study) {
        lines.push(l);
    }
    // One grid point averaged to error targets (replicas of it): whether they were met is the
    // study's answer (targets).
    if replica_groups(study).len() == 1 {
        if let Some(t) = super::targets_note(study) {
            lines.push(t);
        }
    }
    let mut grid = Vec::new();
    if depth_scan {
        lines.extend(threshold_lines(study));
        grid = flow_grid(study);
    }
    let grid_at = lines.len();
    if let Some(m) = &materials {
        lines.push(format!(
            "This study's runs differ in {m}: the paper's claims below pool materials, a check of the default start across them, not a test of the paper; no h_stop or flow threshold is stated for pooled materials."
        ));
    } else if let Some(note) = thin_note(study) {
        lines.push(note);
    }
    if lines.is_empty() {
        return Vec::new();
    }
    let mut b = vec![Block::H(2, "What this study found".into())];
    let mut rest = lines.into_iter().map(Block::P);
    b.extend(rest.by_ref().take(grid_at));
    b.extend(grid);
    b.extend(rest);
    b
}

/// Per base, a table of how many layers flowed at each (H, θ) out of those run, for a depth scan
/// with replicas: where the outcome is a probability, the grid shows where it is neither 0 nor 1.
fn flow_grid(study: &StudyResults) -> Vec<Block> {
    let layers = flowrule::layers(study);
    let key = |x: f64| (x * 1e6).round() as i64;
    let mut out = Vec::new();
    let mut bases: Vec<&str> = layers.iter().map(|l| l.bc.as_str()).collect();
    bases.sort_unstable();
    bases.dedup();
    for bc in bases {
        let at: Vec<&flowrule::Layer> = layers.iter().filter(|l| l.bc == bc).collect();
        let mut thetas: Vec<f64> = at.iter().map(|l| l.theta).collect();
        let mut depths: Vec<f64> = at.iter().map(|l| l.depth).collect();
        for v in [&mut thetas, &mut depths] {
            v.sort_by(f64::total_cmp);
            v.dedup_by(|a, b| key(*a) == key(*b));
        }
        let cell = |th: f64, h: f64| -> Vec<&&flowrule::Layer> {
            at.iter()
                .filter(|l| key(l.theta) == key(th) && key(l.depth) == key(h))
                .collect()
        };
        let replicated = thetas
            .iter()
            .any(|&th| depths.iter().any(|&h| cell(th, h).len() > 1));
        if !replicated || thetas.len() > 12 {
            continue;
        }
        let mut head = vec!["H [σ]".to_string()];
        head.extend(
            thetas
                .iter()
                .map(|t| format!("θ = {}°", super::format::fmt_num(*t))),
        );
        let rows: Vec<Vec<String>> = depths
            .iter()
            .map(|&h| {
                let mut row = vec![super::format::fmt_num(h)];
                row.extend(thetas.iter().map(|&th| {
                    let c = cell(th, h);
                    if c.is_empty() {
                        return "—".into();
                    }
                    let flowed = c
                        .iter()
                        .filter(|l| {
                            threshold::flowed(l.state, &l.regime, Counting::DeceleratingFlows)
                        })
                        .count();
                    let decel = c
                        .iter()
                        .filter(|l| l.regime == Regime::Decelerating.as_str())
                        .count();
                    let mut t = format!("{flowed}/{}", c.len());
                    if decel > 0 {
                        t += &format!(" ({decel} decelerating)");
                    }
                    t
                }));
                row
            })
            .collect();
        out.push(Block::P(format!(
            "Layers that flowed on {bc}, of the replicas run at each nominal depth H and angle θ (decelerating layers counted as flowing; in brackets how many of them were still decelerating at the end):"
        )));
        out.push(Block::Table(head, rows));
    }
    out
}

/// "e_p (0.8–0.95) and μ (0.3–0.7)" when the runs differ in restitution or friction, else None.
fn materials(study: &StudyResults) -> Option<String> {
    let range = |f: &dyn Fn(&super::RunResult) -> f64| {
        let v: Vec<f64> = study.runs.iter().map(f).filter(|x| x.is_finite()).collect();
        let lo = v.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        (hi > lo).then(|| {
            format!(
                "{}–{}",
                super::format::fmt_num(lo),
                super::format::fmt_num(hi)
            )
        })
    };
    let parts: Vec<String> = [
        range(&|r| r.restitution).map(|r| format!("e_p ({r})")),
        range(&|r| r.mu).map(|r| format!("μ ({r})")),
    ]
    .into_iter()
    .flatten()
    .collect();
    (!parts.is_empty()).then(|| parts.join(" and "))
}

/// When each run's steadiness rule first accepted its window (the start of its averaging), for
/// a study of a few runs with automatic transients: the transient study's question.
fn steady_times_line(study: &StudyResults) -> Option<String> {
    if study.runs.len() > 8 {
        return None;
    }
    let parts: Vec<String> = study
        .runs
        .iter()
        .filter_map(|r| {
            let v = super::data::RunView::new(r);
            let t = v.transient().filter(|t| t.auto)?;
            let relax = super::relaxation::of_run(r)
                .filter(|x| matches!(x.fit, super::relaxation::Relaxation::Fitted { .. }))
                .map_or(String::new(), |x| {
                    format!(
                        ", ⟨v_x⟩ relaxing with τ_r = {} over the whole record; near the window {}",
                        super::relaxation::tau_text(&x.fit),
                        super::relaxation::gap_text(&x)
                    )
                });
            Some(format!(
                "{}: {} τ{}{relax}",
                v.label(),
                super::format::fmt_num(t.length),
                if t.at_max {
                    " (cap reached, no steady verdict)"
                } else {
                    ""
                }
            ))
        })
        .collect();
    (!parts.is_empty()).then(|| {
        format!(
            "Averaging began (the steadiness rule's verdict on its window; τ_r is the fitted e-folding time of ⟨v_x⟩(t), under \"Runs\"): {}.",
            parts.join("; ")
        )
    })
}

/// Runs per regime, in the order of [`Regime::ALL`], classes without a run left out.
pub fn regime_counts(study: &StudyResults) -> Vec<(Regime, usize)> {
    let regimes: Vec<Regime> = study.runs.iter().map(|r| classify_run(r).regime).collect();
    Regime::ALL
        .into_iter()
        .map(|r| (r, regimes.iter().filter(|&&x| x == r).count()))
        .filter(|(_, n)| *n > 0)
        .collect()
}

/// "28 flowing (5 steady, 12 decelerating, …), 6 crystallised, 13 stopped": the moving fluid
/// classes grouped as the layer state they imply ([`LayerState::of`]).
fn ended_text(counts: &[(Regime, usize)]) -> String {
    let flowing: Vec<&(Regime, usize)> = counts
        .iter()
        .filter(|(r, _)| LayerState::of(*r) == LayerState::Flowing)
        .collect();
    let n_flow: usize = flowing.iter().map(|(_, n)| n).sum();
    let mut parts = Vec::new();
    if n_flow > 0 {
        let inner: Vec<String> = flowing
            .iter()
            .map(|(r, n)| format!("{n} {}", r.as_str()))
            .collect();
        parts.push(if inner.len() == 1 {
            inner[0].clone()
        } else {
            format!("{n_flow} flowing ({})", inner.join(", "))
        });
    }
    for (r, n) in counts {
        if LayerState::of(*r) != LayerState::Flowing {
            parts.push(format!("{n} {}", r.as_str()));
        }
    }
    parts.join(", ")
}

/// The same count per value of the study's one scene axis beyond θ, H and BC (the start in the
/// transient study): which setting ended how. None for no such axis or several.
fn by_axis_line(study: &StudyResults) -> Option<String> {
    let axes: Vec<String> = super::sections::extra_axes(study)
        .into_iter()
        .filter(|a| a.starts_with("scene."))
        .collect();
    let [axis] = axes.as_slice() else {
        return None;
    };
    let mut by: Vec<(String, Vec<Regime>)> = Vec::new();
    for r in &study.runs {
        let v = r
            .coords
            .iter()
            .find(|(p, _)| p == axis)
            .map_or("(unset)".to_string(), |(_, v)| v.clone());
        let g = classify_run(r).regime;
        match by.iter_mut().find(|(k, _)| *k == v) {
            Some((_, rs)) => rs.push(g),
            None => by.push((v, vec![g])),
        }
    }
    if by.len() < 2 || by.len() > 6 {
        return None;
    }
    let parts: Vec<String> = by
        .iter()
        .map(|(v, rs)| {
            let c: Vec<(Regime, usize)> = Regime::ALL
                .into_iter()
                .map(|r| (r, rs.iter().filter(|&&x| x == r).count()))
                .filter(|(_, n)| *n > 0)
                .collect();
            format!("{v}: {}", ended_text(&c))
        })
        .collect();
    Some(format!(
        "By {}: {}.",
        axis.trim_start_matches("scene."),
        parts.join("; ")
    ))
}

/// At most this many runs out of the fits are named in the box (more: the table of excluded runs
/// below names them).
const NAMED_UNUSABLE_MAX: usize = 6;

/// The few runs kept out of the fits, each with how it ended and how the other replicas of its
/// point ended: in the paper's grid a crystallised replica beside a flowing one means the state
/// at that point depends on the start, and the point's values are its usable replicas' only.
fn unusable_runs_line(study: &StudyResults) -> Option<String> {
    let out: Vec<&super::RunResult> = study
        .runs
        .iter()
        .filter(|r| !classify_run(r).regime.usable())
        .collect();
    if out.is_empty() || out.len() > NAMED_UNUSABLE_MAX {
        return None;
    }
    let mut mixed = false;
    let parts: Vec<String> = out
        .iter()
        .map(|r| {
            let id = super::replicas::point_id(r);
            let others: Vec<(Regime, usize)> = {
                let rs: Vec<Regime> = study
                    .runs
                    .iter()
                    .filter(|o| o.key != r.key && super::replicas::point_id(o) == id)
                    .map(|o| classify_run(o).regime)
                    .collect();
                Regime::ALL
                    .into_iter()
                    .map(|g| (g, rs.iter().filter(|&&x| x == g).count()))
                    .filter(|(_, n)| *n > 0)
                    .collect()
            };
            let own = classify_run(r).regime;
            let mut t = format!("{}: {}", super::data::RunView::new(r).label(), own.as_str());
            if !others.is_empty() {
                mixed |= others.iter().any(|(g, _)| g.usable());
                let n: usize = others.iter().map(|(_, n)| n).sum();
                t += &format!(
                    " (its point's other {}: {})",
                    if n == 1 { "replica" } else { "replicas" },
                    ended_text(&others)
                );
            }
            t
        })
        .collect();
    let tail = if mixed {
        " Where replicas of one point end differently, the state there depends on the start, and the point's values are those of its usable replicas."
    } else {
        ""
    };
    Some(format!("Kept out of the fits: {}.{tail}", parts.join("; ")))
}

/// h_stop per base, the probability fit's θ_½ and width, and the cells that ended both ways.
fn threshold_lines(study: &StudyResults) -> Vec<String> {
    let layers = flowrule::layers(study);
    let mut out = Vec::new();
    let hs = flowrule::hstop(&layers);
    let mut bases: Vec<&str> = hs.iter().map(|s| s.bc.as_str()).collect();
    bases.dedup();
    for bc in bases {
        // A base on which every layer flowed has no threshold in the scanned range; its upper
        // bounds are the Runs table's thinnest layers.
        if !layers
            .iter()
            .any(|l| l.bc == bc && l.state == LayerState::Stopped)
        {
            out.push(format!(
                "No layer stopped on {bc}: h_stop lies below the thinnest layer at every θ, and there is no flow threshold in the scanned range."
            ));
            continue;
        }
        let parts: Vec<String> = hs
            .iter()
            .filter(|s| s.bc == bc)
            .map(|s| {
                let at: Vec<&flowrule::Layer> = layers
                    .iter()
                    .filter(|l| l.bc == bc && (l.theta - s.theta).abs() < 1e-9)
                    .collect();
                // A bracket, not a value ± an error: its midpoint moves with the depths run.
                let mut v = match (s.lo.is_finite(), s.hi.is_finite()) {
                    (true, true) => format!("between {:.1} and {:.1} σ", s.lo, s.hi),
                    (false, true) => format!("< {:.1} σ (no layer stopped)", s.hi),
                    (true, false) => format!("> {:.1} σ (no fluid layer above it)", s.lo),
                    _ => "no stopped or fluid layer".into(),
                };
                let below = at
                    .iter()
                    .filter(|l| l.state == LayerState::Flowing && s.lo.is_finite() && l.h < s.lo)
                    .count();
                if below > 0 {
                    v += &format!(", yet {below} thinner layer(s) flowed: not monotonic in h");
                }
                let sliding: Vec<f64> = at
                    .iter()
                    .filter(|l| l.state == LayerState::Crystallised && l.u_mean > SLIDING_U)
                    .map(|l| l.u_mean)
                    .collect();
                if !sliding.is_empty() {
                    v += &format!(
                        ", {} crystallised layer(s) sliding as plugs (ū up to {:.1} √(gσ))",
                        sliding.len(),
                        sliding.iter().cloned().fold(0.0, f64::max)
                    );
                }
                format!("{}°: {v}", super::format::fmt_num(s.theta))
            })
            .collect();
        out.push(format!(
            "h_stop on {bc} (from the thickest layer that stopped to the thinnest fluid one above it): {}.",
            parts.join("; ")
        ));
    }
    let fits = threshold::analyse_layers(&layers);
    let mut bases: Vec<&str> = fits.iter().map(|f| f.0.as_str()).collect();
    bases.dedup();
    for bc in bases {
        let get = |c: Counting| fits.iter().find(|f| f.0 == bc && f.1 == c).map(|f| &f.2);
        let (Some(up), Some(lo)) = (
            get(Counting::DeceleratingFlows),
            get(Counting::DeceleratingStops),
        ) else {
            continue;
        };
        // No layer stopped (said above), or outcomes separated under both countings: no
        // threshold to state (the section gives the fits).
        let stopped = layers
            .iter()
            .any(|l| l.bc == bc && l.state == LayerState::Stopped);
        if stopped && (up.theta_half.is_some() || lo.theta_half.is_some()) {
            let mut th: Vec<f64> = layers
                .iter()
                .filter(|l| l.bc == bc)
                .map(|l| l.theta)
                .collect();
            th.sort_by(f64::total_cmp);
            th.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
            let step = th
                .windows(2)
                .map(|w| w[1] - w[0])
                .fold(f64::INFINITY, f64::min);
            out.push(probability_line(bc, up, lo, step));
        }
    }
    if let Some(l) = mixed_cells_line(&replica_groups(study)) {
        out.push(l);
    }
    out
}

fn est_text(e: &Option<threshold::Est>) -> String {
    e.map_or("not defined (outcomes separated)".into(), |e| {
        format!("{}°", pm(e.value, e.err))
    })
}

/// One base's logistic fit under both countings of decelerating layers (`step`: the smallest
/// spacing of the angles run, which a width below it is not resolved by).
fn probability_line(bc: &str, up: &Threshold, lo: &Threshold, step: f64) -> String {
    let depth = |t: &Threshold| {
        match (t.p_depth, t.a) {
        (Some(p), Some(a)) if p < 0.05 && a.value < 0.0 => format!(
            "significant and reversed (p = {}, A = {} σ·°: thicker layers flow less, unlike Pouliquen's θ_stop(h))",
            super::format::sig(p),
            pm(a.value, a.err)
        ),
        (Some(p), _) if p < 0.05 => format!("significant (p = {})", super::format::sig(p)),
        (Some(p), _) => format!("not significant (p = {})", super::format::sig(p)),
        _ => "not fitted".into(),
    }
    };
    let width = |t: &Threshold| match t.width {
        Some(w) if step.is_finite() && w.value < step => format!(
            "{}° (below the {}° spacing of the angles run: not resolved)",
            pm(w.value, w.err),
            super::format::fmt_num(step)
        ),
        _ => est_text(&t.width),
    };
    format!(
        "Flow threshold on {bc} (logistic fit, every layer a trial): {} of {} layers flowed, or {} if the decelerating ones will stop. With decelerating layers counted as flowing, half of the layers flow at θ_½ = {}, over a width w = {}, and the depth term is {}. Counted as stopping: θ_½ = {}, w = {}, depth term {}. Details: \"The flow threshold as a probability\".",
        up.flowed,
        up.layers,
        lo.flowed,
        est_text(&up.theta_half),
        width(up),
        depth(up),
        est_text(&lo.theta_half),
        width(lo),
        depth(lo),
    )
}

/// How each run ended (state and regime), per grid point ([`super::replicas::groups`]: the
/// independent starts of one point; runs that differ in e, μ or another setting are not pooled).
fn replica_groups(study: &StudyResults) -> Vec<Vec<(LayerState, Regime)>> {
    super::replicas::groups(&study.runs)
        .into_iter()
        .map(|g| {
            g.into_iter()
                .map(|r| {
                    let regime = classify_run(r).regime;
                    (LayerState::of(regime), regime)
                })
                .collect()
        })
        .collect()
}

/// How many grid points with more than one replica had layers that flowed and layers that did
/// not, on the logistic fit's binary outcome under both countings of decelerating layers.
fn mixed_cells_line(groups: &[Vec<(LayerState, Regime)>]) -> Option<String> {
    let multi: Vec<&Vec<(LayerState, Regime)>> = groups.iter().filter(|s| s.len() > 1).collect();
    if multi.is_empty() {
        return None;
    }
    let both = |c: Counting| {
        multi
            .iter()
            .filter(|g| {
                let f: Vec<bool> = g
                    .iter()
                    .map(|(s, r)| threshold::flowed(*s, r.as_str(), c))
                    .collect();
                f.iter().any(|&x| x) && f.iter().any(|&x| !x)
            })
            .count()
    };
    let decel = multi
        .iter()
        .flat_map(|g| g.iter())
        .filter(|(_, r)| *r == Regime::Decelerating)
        .count();
    let tail = if decel > 0 {
        format!(" ({decel} flowing layers were still decelerating at the end: some arrests may not have happened yet)")
    } else {
        String::new()
    };
    Some(format!(
        "Grid points whose replicas (independent starts) ended both flowing and not flowing: {} of {}, or {} if the decelerating layers will stop. There the outcome depends on the start: coexisting states, or an arrest slower than some runs{tail}.",
        both(Counting::DeceleratingFlows),
        multi.len(),
        both(Counting::DeceleratingStops),
    ))
}

/// Layers that used every restart of the start watchdog, per final state: where they are many
/// among the stopped ones, the flow probability is that of the `auto` start with at most
/// [`MAX_RECOVERIES`] restarts, and arrest came by ordering (review of session 18).
fn watchdog_line(study: &StudyResults) -> Option<String> {
    let mut by: Vec<(LayerState, usize, usize)> = Vec::new();
    for r in &study.runs {
        let st = LayerState::of(classify_run(r).regime);
        let capped = r
            .watchdog
            .as_ref()
            .and_then(|w| w.get("attempt"))
            .and_then(|a| a.as_u64())
            .is_some_and(|a| a >= MAX_RECOVERIES);
        match by.iter_mut().find(|(s, _, _)| *s == st) {
            Some(e) => {
                e.1 += 1;
                e.2 += capped as usize;
            }
            None => by.push((st, 1, capped as usize)),
        }
    }
    // Only where outcomes differ: in a study where every layer flows (the paper's grid) the
    // restarts are part of the start (the transients paragraph counts them), not a caveat on
    // a flow/rest outcome.
    if by.iter().all(|e| e.2 == 0) || by.iter().all(|e| e.0 == LayerState::Flowing) {
        return None;
    }
    by.sort_by_key(|e| e.0 as u8);
    let parts: Vec<String> = by
        .iter()
        .map(|(s, n, c)| format!("{c} of {n} {}", state_name(*s)))
        .collect();
    Some(format!(
        "Start watchdog: {} used all {MAX_RECOVERIES} restarts (each of their {} starts ordered). The flow/rest outcomes are those of the default start with at most {MAX_RECOVERIES} restarts, not an intrinsic property of the layer.",
        parts.join(", "),
        MAX_RECOVERIES + 1
    ))
}

fn state_name(s: LayerState) -> &'static str {
    match s {
        LayerState::Stopped => "stopped",
        LayerState::Crystallised => "crystallised",
        LayerState::Creeping => "creeping",
        LayerState::Flowing => "flowing",
    }
}

/// Under the box of a study of thin layers or unsteady runs: what its claims table can say.
fn thin_note(study: &StudyResults) -> Option<String> {
    if study.runs.is_empty() {
        return None;
    }
    let max_h = study.runs.iter().map(|r| r.depth).fold(f64::MIN, f64::max);
    let min_h = study.runs.iter().map(|r| r.depth).fold(f64::MAX, f64::min);
    let usable = study
        .runs
        .iter()
        .filter(|r| classify_run(r).regime.usable())
        .count();
    if max_h >= PAPER_MIN_H && 2 * usable >= study.runs.len() {
        return None;
    }
    Some(format!(
        "The paper's claims below were made for thick steady layers (H = 50 and 100). This study's layers are H = {}–{} and {usable} of its {} runs are steady or slowly drifting (usable in the fits): read the claims table as a map of where the thick-flow picture holds, not as a test of the paper.",
        super::format::fmt_num(min_h),
        super::format::fmt_num(max_h),
        study.runs.len()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::synthetic::{synthetic_study, SynthOptions};

    fn text(b: &[Block]) -> String {
        b.iter()
            .map(|b| match b {
                Block::H(_, t) | Block::P(t) => t.clone(),
                _ => String::new(),
            })
            .collect::<Vec<_>>()
            .join("\n")
    }

    #[test]
    fn thick_steady_flows_get_no_box_so_the_claims_come_first() {
        let st = synthetic_study(&SynthOptions::paper_like());
        let rep = Report::build(&st).unwrap();
        assert!(
            regime_counts(&st).iter().all(|(r, _)| r.usable()),
            "{:?}",
            regime_counts(&st)
        );
        assert!(blocks(&rep).is_empty(), "{}", text(&blocks(&rep)));
    }

    #[test]
    fn runs_that_end_differently_are_counted_first() {
        let st = synthetic_study(&SynthOptions {
            crystallize: Some(1),
            ..SynthOptions::paper_like()
        });
        let rep = Report::build(&st).unwrap();
        let t = text(&blocks(&rep));
        assert!(t.starts_with("What this study found"), "{t}");
        let n = st.runs.len();
        assert!(
            t.contains(&format!("How the {n} runs ended: {} steady", n - 1))
                && t.contains("1 crystallised"),
            "{t}"
        );
        // Thick layers, most of them steady: no caveat on the claims.
        assert!(!t.contains("thick steady layers"), "{t}");
    }

    #[test]
    fn a_crystallised_replica_beside_a_flowing_one_is_named() {
        use crate::report::replicas::REPLICA_COORD;
        let mut st = synthetic_study(&SynthOptions {
            crystallize: Some(1),
            ..SynthOptions::paper_like()
        });
        // A second, steady replica of the crystallised run's point (run 0's data).
        let mut other = st.runs[0].clone();
        other.coords = st.runs[1].coords.clone();
        other.coords.push((REPLICA_COORD.into(), "1".into()));
        other.key = "another-seed".into();
        st.runs[1].coords.push((REPLICA_COORD.into(), "0".into()));
        st.runs.push(other);
        let t = unusable_runs_line(&st).unwrap();
        assert!(
            t.contains("crystallised (its point's other replica: 1 steady)")
                && t.contains("depends on the start"),
            "{t}"
        );
        // Alone at its point, it is named without the caveat on the start.
        st.runs.pop();
        let t = unusable_runs_line(&st).unwrap();
        assert!(
            t.contains(": crystallised.") && !t.contains("depends on the start"),
            "{t}"
        );
    }

    #[test]
    fn a_depth_scan_with_replicas_gets_a_flow_grid() {
        use crate::report::replicas::REPLICA_COORD;
        let mut st = synthetic_study(&SynthOptions {
            depths: vec![35.0, 40.0, 45.0],
            thetas: vec![20.0, 21.0],
            crystallize: Some(0),
            ..SynthOptions::default()
        });
        assert!(flowrule::applies(&st));
        // No replicas: no grid (every cell is 0 or 1 of 1).
        assert!(flow_grid(&st).is_empty());
        // A flowing replica (run 1's data) of the crystallised run's point.
        let mut other = st.runs[1].clone();
        other.theta_deg = st.runs[0].theta_deg;
        other.depth = st.runs[0].depth;
        other.coords = st.runs[0].coords.clone();
        other.coords.push((REPLICA_COORD.into(), "1".into()));
        other.key = "another-seed".into();
        st.runs[0].coords.push((REPLICA_COORD.into(), "0".into()));
        let (th0, h0) = (st.runs[0].theta_deg, st.runs[0].depth);
        st.runs.push(other);
        let g = flow_grid(&st);
        let Some(Block::Table(head, rows)) = g.get(1) else {
            panic!("no table: {}", text(&g));
        };
        assert_eq!(head, &["H [σ]", "θ = 20°", "θ = 21°"]);
        let col = 1 + usize::from(th0 > 20.5);
        let row = rows
            .iter()
            .find(|r| r[0] == crate::report::format::fmt_num(h0))
            .unwrap();
        assert_eq!(row[col], "1/2", "{rows:?}");
        let ones = rows
            .iter()
            .flat_map(|r| &r[1..])
            .filter(|c| *c == "1/1")
            .count();
        assert_eq!(ones, 3, "{rows:?}");
    }

    #[test]
    fn a_thin_depth_scan_gives_h_stop_and_the_caveat() {
        let st = synthetic_study(&SynthOptions {
            depths: vec![35.0, 40.0, 45.0],
            ..SynthOptions::default()
        });
        assert!(flowrule::applies(&st));
        let rep = Report::build(&st).unwrap();
        let t = text(&blocks(&rep));
        // Every layer flows: no threshold in range, and no fit line of separated outcomes.
        assert!(t.contains("No layer stopped on BC1"), "{t}");
        assert!(
            !t.contains("h_stop on BC1") && !t.contains("Flow threshold"),
            "{t}"
        );
        assert!(t.contains("This study's layers are H = 35–45"), "{t}");
    }

    #[test]
    fn points_that_ended_both_ways_are_counted_on_flow_or_not() {
        use LayerState::*;
        let f = (Flowing, Regime::Steady);
        let d = (Flowing, Regime::Decelerating);
        let s = (Stopped, Regime::Stopped);
        let c = (Crystallised, Regime::Crystallised);
        let groups = vec![
            vec![f, s],
            vec![f, f, f],
            vec![c, f],
            // Stopped and crystallised: both not flowing, not mixed.
            vec![s, c],
            // Mixed only if the decelerating layer will stop.
            vec![f, d],
            // One run alone cannot end two ways: not counted.
            vec![s],
        ];
        let t = mixed_cells_line(&groups).unwrap();
        assert!(t.contains(": 2 of 5, or 3 if"), "{t}");
        assert!(
            t.contains("1 flowing layers were still decelerating"),
            "{t}"
        );
        assert!(mixed_cells_line(&groups[5..]).is_none());
    }

    #[test]
    fn flowing_classes_are_grouped_as_flowing() {
        let c = [
            (Regime::Steady, 5),
            (Regime::Decelerating, 12),
            (Regime::Crystallised, 6),
            (Regime::Stopped, 13),
        ];
        assert_eq!(
            ended_text(&c),
            "17 flowing (5 steady, 12 decelerating), 6 crystallised, 13 stopped"
        );
        assert_eq!(ended_text(&c[2..]), "6 crystallised, 13 stopped");
        assert_eq!(ended_text(&c[..1]), "5 steady");
    }
}
