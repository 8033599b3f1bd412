//! The one-screen summary: each claim of Mitarai & Nakanishi (2005) with granstudy's number(s)
//! and their calibrated 1σ errors, the paper's value where it gives one, and a verdict with its
//! margin in words. Built from the invariants (the numbers are theirs), rendered in the report's
//! first table, in summary.json `claims` and as plain text for the terminal (`claims.txt`).
use super::format::{fmt_num, pm, sig};
use super::{CheckRow, Invariant};
use crate::theory::kinetic::PAPER_TROT_FACTORS;
use serde::Serialize;

/// How an invariant's number is judged, for the margin in words.
#[derive(Clone, Copy)]
enum Judge {
    /// |value| against the allowed bound (`threshold`; the checks that allow max(tol, 2σ) store
    /// that as the threshold).
    Bound,
    /// |value| + 2σ against the bound (a bound that must hold at 2σ).
    Bound2Sigma,
    /// A slope that must be negative at 2σ.
    Negative,
    /// A slope that must be positive at 2σ.
    Positive,
    /// A value against the paper's (the threshold), allowed max(0.05, 2σ).
    Paper,
    /// A count of runs that fail.
    Count,
}

/// (short name, the claim, the paper's value, checks: (invariant name or prefix ending in `_`,
/// the verdict that confirms the claim, what the number is, a tag naming the check in the margin,
/// how it is judged)).
type ClaimSpec = (
    &'static str,
    &'static str,
    &'static str,
    &'static [(&'static str, bool, &'static str, &'static str, Judge)],
);

const CLAIMS: &[ClaimSpec] = &[
    (
        "density plateau",
        "the bulk density has a plateau independent of H and of the base (BC)",
        "ν flat, same for every H, BC (Fig. 1a)",
        &[
            (
                "density_plateau_H_BC",
                true,
                "max |Δν| between H, BC",
                "between H, BC",
                Judge::Bound,
            ),
            (
                "density_plateau_flat",
                true,
                "max change of ν across the bulk",
                "across the bulk",
                Judge::Bound,
            ),
        ],
    ),
    (
        "Bagnold scaling",
        "Bagnold scaling in the bulk: T ∝ γ̇², u ∝ H^{3/2} − (H − y)^{3/2}",
        "T/γ̇² roughly constant (Fig. 1c inset)",
        &[
            (
                "bagnold_T_over_gdot2_bulk",
                true,
                "max relative change of T/γ̇² across the bulk",
                "T/γ̇² across the bulk",
                Judge::Bound,
            ),
            (
                "bagnold_T_over_gdot2_H_BC",
                true,
                "max relative |Δ(T/γ̇²)| between H, BC",
                "T/γ̇² between H, BC",
                Judge::Bound,
            ),
            (
                "bagnold_velocity_profile",
                true,
                "worst RMS residual/range of the u(y) fit",
                "u(y)",
                Judge::Bound,
            ),
        ],
    ),
    (
        "heat flux small",
        "∂_y q ≪ S γ̇ in the bulk (so S γ̇ = Γ locally)",
        "|∂_y q/(S γ̇)| < 0.1 (Fig. 1c)",
        &[
            (
                "heat_flux_measured",
                true,
                "bulk ∂_y q/(S γ̇), worst run",
                "measured",
                Judge::Bound2Sigma,
            ),
            (
                "heat_flux_f4_estimate",
                true,
                "the same from q = −f4 T^½ ∂_y T",
                "f4 estimate",
                Judge::Bound2Sigma,
            ),
        ],
    ),
    (
        "f1, f2 collapse",
        "N/T and S/(√T γ̇) outside the bottom layer agree with f1 and f2",
        "data on f1, f2 (Fig. 2)",
        &[
            (
                "f1_collapse",
                true,
                "N/T against f1, systematic relative deviation",
                "f1",
                Judge::Bound,
            ),
            (
                "f2_collapse",
                true,
                "S/(√T γ̇) against f2, systematic relative deviation",
                "f2",
                Judge::Bound,
            ),
        ],
    ),
    (
        "f3 needs T̃/T ≈ 0.5",
        "S γ̇/T^{3/2} agrees with f3 only for T̃/T ≈ 0.5, not at T̃/T = 1",
        "agrees at T̃/T ≈ 0.5, not at 1 (Fig. 3a)",
        &[
            (
                "f3_t_measured",
                true,
                "against f3 at the measured T̃/T",
                "measured T̃/T",
                Judge::Bound,
            ),
            (
                "f3_t1",
                false,
                "against f3 at T̃/T = 1",
                "T̃/T = 1",
                Judge::Bound,
            ),
        ],
    ),
    (
        "weaker divergence",
        "the dissipation diverges more weakly at ν_c than f3",
        "weaker than f3 near ν_c (Fig. 3a)",
        &[(
            "f3_weaker_divergence",
            true,
            "slope d ln(data/f3)/d ln g0",
            "",
            Judge::Negative,
        )],
    ),
    (
        "dν/dθ sign",
        "bulk ν falls as θ rises, while tan θ = √(f2f3)/f1 makes it rise",
        "simulation < 0, theory > 0 (Fig. 3b)",
        &[
            (
                "dnu_dtheta_simulation",
                true,
                "dν/dθ of the runs [1/°]",
                "simulation",
                Judge::Negative,
            ),
            (
                "dnu_dtheta_theory",
                true,
                "dν/dθ of the theory [1/°]",
                "theory",
                Judge::Positive,
            ),
        ],
    ),
    (
        "no ν prediction",
        "hence kinetic theory does not predict the bulk density",
        "theory misses the measured ν(θ)",
        &[(
            "tan_theta_prediction",
            false,
            "worst √(f2f3)/f1 / tan θ − 1 (largest in size)",
            "",
            Judge::Bound,
        )],
    ),
    (
        "T̃/T",
        "T̃/T in the bulk is about 0.46–0.70 (θ = 20–23°), not the theory's 1",
        "",
        &[("T_rot_over_T_theta_", true, "T̃/T", "", Judge::Paper)],
    ),
    (
        "measurement checks",
        "measurement checks: steady, fluid, S/N = tan θ, energy balance closes",
        "(implied by the paper's runs)",
        &[
            (
                "runs_steady",
                true,
                "runs not steady",
                "steady",
                Judge::Count,
            ),
            (
                "bulk_sheared_fluid",
                true,
                "max bulk |ψ6|",
                "fluid",
                Judge::Bound,
            ),
            (
                "momentum_balance",
                true,
                "worst S/N / tan θ − 1",
                "S/N",
                Judge::Bound,
            ),
            (
                "energy_balance",
                true,
                "worst energy residual/(S γ̇)",
                "energy",
                Judge::Bound,
            ),
        ],
    ),
    (
        "beyond the paper",
        "beyond the paper: μ(I) rises with I; spin = −½ dv_x/dy in the bulk",
        "— (not in the paper)",
        &[
            ("mu_of_I", true, "dμ/dI", "μ(I)", Judge::Positive),
            (
                "spin_half_vorticity",
                true,
                "spin against −½ dv_x/dy, systematic deviation",
                "spin",
                Judge::Bound,
            ),
        ],
    ),
];

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Verdict {
    Confirmed,
    NotConfirmed,
    PartlyEvaluated,
    NotEvaluated,
}

impl Verdict {
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Confirmed => "CONFIRMED",
            Verdict::NotConfirmed => "NOT CONFIRMED",
            Verdict::PartlyEvaluated => "PARTLY EVALUATED",
            Verdict::NotEvaluated => "NOT EVALUATED",
        }
    }
}

/// One row of the summary.
#[derive(Debug, Clone, Serialize)]
pub struct Claim {
    pub short: String,
    pub claim: String,
    /// granstudy's numbers with their 1σ errors, one clause per check.
    pub measured: String,
    pub paper: String,
    pub verdict: Verdict,
    /// The margin of each check, in words.
    pub margin: String,
    /// The invariants behind the claim.
    pub invariants: Vec<String>,
}

/// The state of one invariant: decided (its pass flag) or not (not evaluated, diagnostic only,
/// or nothing to compare).
fn decided(i: &Invariant) -> bool {
    !(i.detail.starts_with("not evaluated")
        || i.detail.starts_with("DIAGNOSTIC")
        || (i.threshold.is_nan() && !i.pass))
}

/// Characters of a not-evaluated check's reason the claims table shows (the details show all).
const MARGIN_REASON_MAX: usize = 110;

/// The leading "; "-separated clauses of `d` that fit in `max` characters, whole, then "; …" if
/// some are left out; the first clause cut at `max` with "…" if it alone is longer. A cut in
/// mid-word ("nothing t…") read as garbage in the table.
fn leading_clauses(d: &str, max: usize) -> String {
    let d = d.trim_end_matches('.');
    let clauses: Vec<&str> = d.split("; ").collect();
    let mut out = String::new();
    let mut taken = 0;
    for c in &clauses {
        let n = out.chars().count() + if out.is_empty() { 0 } else { 2 } + c.chars().count();
        if n > max {
            break;
        }
        if !out.is_empty() {
            out += "; ";
        }
        out += c;
        taken += 1;
    }
    if taken == 0 {
        let cut: String = d.chars().take(max.saturating_sub(1)).collect();
        format!("{}…", cut.trim_end())
    } else if taken < clauses.len() {
        out + "; …"
    } else {
        out
    }
}

fn margin(i: &Invariant, expect: bool, judge: Judge) -> String {
    if !decided(i) {
        let why = if i.detail.starts_with("DIAGNOSTIC") {
            "diagnostic only: no run is steady and fluid".to_string()
        } else {
            let d = i.detail.trim_start_matches("not evaluated: ");
            format!("not evaluated: {}", leading_clauses(d, MARGIN_REASON_MAX))
        };
        return why;
    }
    let (v, u, t) = (i.value, i.uncertainty, i.threshold);
    if !v.is_finite() {
        // A decided check without a number (e.g. every failing row lacks the quantity): say so
        // instead of printing "NaN×".
        return format!(
            "{}: no value measured",
            if i.pass { "holds" } else { "fails" }
        );
    }
    let z = if u > 0.0 { v / u } else { f64::INFINITY };
    match judge {
        Judge::Bound | Judge::Bound2Sigma => {
            let allowed = t;
            let two = matches!(judge, Judge::Bound2Sigma);
            // Say which quantity meets the bound: the two kinds of check differ (|x| against
            // max(tol, 2σ), or |x| + 2σ against tol), and one "% of the allowed" for both read
            // as if 0.069 ± 0.048 and 0.040 ± 0.001 were judged alike (review of session 17).
            let (what, r) = if two {
                ("|x| + 2σ", (v.abs() + 2.0 * u.max(0.0)) / allowed)
            } else {
                ("|x|", v.abs() / allowed)
            };
            // A bound inside ±2σ of the value: the verdict rests on the central value alone.
            let close = if !two && u > 0.0 && (v.abs() - allowed).abs() <= 2.0 * u {
                format!(
                    " (the bound is within 2σ of |x|: {:.1}σ away)",
                    (v.abs() - allowed).abs() / u
                )
            } else {
                String::new()
            };
            match (i.pass, expect) {
                (true, true) => {
                    format!(
                        "holds: {what} is {} of the allowed {}{close}",
                        pct(r),
                        sig(allowed)
                    )
                }
                (false, true) if r <= 1.0 => {
                    // Failed although the value is within its bound: another criterion of the
                    // check failed (e.g. a crystal band or a plug under a fluid-like mean ψ6).
                    // Name it from the first failing row instead of a misleading "0.9×".
                    let failing: Vec<&CheckRow> =
                        i.rows.iter().filter(|r| r.pass == Some(false)).collect();
                    let why = failing.first().map_or_else(
                        || "another criterion of the check".to_string(),
                        |f| format!("{}: {}", f.run, f.allowed),
                    );
                    let more = match failing.len() {
                        0 | 1 => String::new(),
                        n => format!(" (+{} more)", n - 1),
                    };
                    format!(
                        "fails on {why}{more}; {what} is {} of the allowed {}",
                        pct(r),
                        sig(allowed)
                    )
                }
                (false, true) => {
                    format!(
                        "fails: {what} is {} the allowed {}{close}",
                        times(r),
                        sig(allowed)
                    )
                }
                (false, false) => format!(
                    "theory misses, as the paper says: {what} is {} the allowed {}",
                    times(r),
                    sig(allowed)
                ),
                (true, false) => format!(
                    "theory agrees, against the paper: {what} is {} of the allowed {}",
                    pct(r),
                    sig(allowed)
                ),
            }
        }
        Judge::Negative | Judge::Positive => {
            let want = if matches!(judge, Judge::Negative) {
                "negative"
            } else {
                "positive"
            };
            let zs = if z.abs() > 100.0 {
                "> 100σ".to_string()
            } else {
                format!("{:.1}σ", z.abs())
            };
            if i.pass {
                format!("{want} at {zs}")
            } else {
                format!("not {want} at 2σ (value/σ = {:+.1})", z)
            }
        }
        Judge::Paper => {
            let allowed = 0.05f64.max(2.0 * u.max(0.0));
            format!(
                "{} at θ = {}°: off the paper by {} (allowed {})",
                if i.pass { "agrees" } else { "differs" },
                theta_of(&i.name),
                sig((v - t).abs()),
                sig(allowed)
            )
        }
        Judge::Count => {
            if i.pass {
                "every run steady or slowly drifting".into()
            } else {
                format!("{} run(s) accelerate or decelerate", fmt_num(v))
            }
        }
    }
}

/// A ratio below 1 as a percentage: "69 %".
fn pct(r: f64) -> String {
    format!("{:.0} %", 100.0 * r)
}

/// A ratio above 1 as a factor, rounded up (a value beyond its bound never reads "1.0×" or
/// "1.00×"), with a second decimal near 1.
fn times(r: f64) -> String {
    if r < 1.095 {
        format!("{:.2}×", (r * 100.0).ceil() / 100.0)
    } else {
        format!("{:.1}×", (r * 10.0).ceil() / 10.0)
    }
}

fn theta_of(name: &str) -> String {
    name.rsplit('_').next().unwrap_or("?").to_string()
}

fn number(i: &Invariant, what: &str, judge: Judge) -> String {
    if !decided(i) && !i.value.is_finite() {
        return format!("{what}: n/a");
    }
    match judge {
        Judge::Count => format!("{what}: {}", fmt_num(i.value)),
        Judge::Paper => format!("{} ({}°)", pm(i.value, i.uncertainty), theta_of(&i.name)),
        _ => format!("{what}: {}", pm(i.value, i.uncertainty)),
    }
}

/// What an invariant measures, in the claims table's words ("max change of ν across the bulk"
/// for `density_plateau_flat`; "T̃/T at θ = 20°" for `T_rot_over_T_theta_20`), for headings a
/// reader meets before the code name. None for an invariant no claim uses.
pub fn title(name: &str) -> Option<String> {
    CLAIMS
        .iter()
        .flat_map(|c| c.3.iter())
        .find_map(|(n, _, what, _, judge)| {
            if n.ends_with('_') {
                let rest = name.strip_prefix(n)?;
                Some(match judge {
                    Judge::Paper => format!("{what} at θ = {rest}°"),
                    _ => format!("{what} ({rest})"),
                })
            } else {
                (*n == name).then(|| what.to_string())
            }
        })
}

/// The claims summary from a report's invariants.
pub fn claims(inv: &[Invariant]) -> Vec<Claim> {
    CLAIMS
        .iter()
        .map(|(short, text, paper, checks)| {
            let (mut ok, mut bad, mut na) = (0, 0, 0);
            let mut nums = Vec::new();
            let mut margins = Vec::new();
            let mut names = Vec::new();
            for (name, expect, what, tag, judge) in checks.iter() {
                let matched: Vec<&Invariant> = inv
                    .iter()
                    .filter(|i| {
                        if name.ends_with('_') {
                            i.name.starts_with(name)
                        } else {
                            i.name == *name
                        }
                    })
                    .collect();
                if matched.is_empty() {
                    na += 1;
                    nums.push(format!("{what}: n/a"));
                }
                for i in matched {
                    names.push(i.name.clone());
                    if !decided(i) {
                        na += 1;
                    } else if i.pass == *expect {
                        ok += 1;
                    } else {
                        bad += 1;
                    }
                    nums.push(number(i, what, *judge));
                    let m = margin(i, *expect, *judge);
                    margins.push(if tag.is_empty() || checks.len() == 1 {
                        m
                    } else {
                        format!("{tag}: {m}")
                    });
                }
            }
            let verdict = if bad > 0 {
                Verdict::NotConfirmed
            } else if ok > 0 && na == 0 {
                Verdict::Confirmed
            } else if ok > 0 {
                Verdict::PartlyEvaluated
            } else {
                Verdict::NotEvaluated
            };
            margins.dedup();
            Claim {
                short: short.to_string(),
                claim: text.to_string(),
                measured: nums.join("; "),
                paper: paper_value(paper),
                verdict,
                margin: margins.join("; "),
                invariants: names,
            }
        })
        .collect()
}

/// The paper's value of a claim as shown (the T̃/T claim: the paper's factors).
fn paper_value(paper: &str) -> String {
    if paper.is_empty() {
        PAPER_TROT_FACTORS
            .iter()
            .map(|(_, f)| format!("{f}"))
            .collect::<Vec<_>>()
            .join(" / ")
            + " (θ = 20–23°)"
    } else {
        paper.to_string()
    }
}

/// What a claim says when the study has no result to judge it on.
pub const NOT_JUDGED: &str = "not judged: no result";

/// Every claim of the summary, none judged: the claims of a study without a result (the engine
/// stopped every point), so the first table still lists what the study set out to check.
pub fn not_judged() -> Vec<Claim> {
    CLAIMS
        .iter()
        .map(|(short, text, paper, _)| Claim {
            short: short.to_string(),
            claim: text.to_string(),
            measured: NOT_JUDGED.into(),
            paper: paper_value(paper),
            verdict: Verdict::NotEvaluated,
            margin: NOT_JUDGED.into(),
            invariants: Vec::new(),
        })
        .collect()
}

/// The claims as a plain-text table for a terminal or a log: verdict, claim, granstudy's
/// numbers, the paper's value; long cells are cut at `width` characters with "…". `errors` names
/// the errors shown (`replicas::error_kind`).
pub fn text_table(claims: &[Claim], width: usize, errors: Option<&str>) -> String {
    let cut = |s: &str, n: usize| -> String {
        let c: Vec<char> = s.chars().collect();
        if c.len() <= n {
            s.to_string()
        } else {
            c[..n.saturating_sub(1)].iter().collect::<String>() + "…"
        }
    };
    let w_short = claims
        .iter()
        .map(|c| c.short.chars().count())
        .max()
        .unwrap_or(5)
        .max(5);
    let rest = width.saturating_sub(16 + w_short + 4).max(30);
    let head = errors.map_or("granstudy (± 1σ)".into(), |k| {
        format!("granstudy (± 1σ, {k})")
    });
    let mut s = format!("{:<16}  {:<w_short$}  {head} | paper\n", "verdict", "claim");
    for c in claims {
        let line = format!("{} | paper: {}", c.measured, c.paper);
        s += &format!(
            "{:<16}  {:<w_short$}  {}\n",
            c.verdict.as_str(),
            c.short,
            cut(&line, rest)
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fluid(pass: bool, rows: Vec<CheckRow>) -> Invariant {
        Invariant {
            name: "bulk_sheared_fluid".into(),
            value: 0.704,
            uncertainty: 0.025,
            threshold: 0.75,
            pass,
            detail: "not a sheared fluid: …".into(),
            rows,
        }
    }

    /// A not-evaluated check's reason is shown by whole clauses: before, the T̃/T check at a θ
    /// without a paper factor read "… no paper factor outside 20–23° (nothing t…".
    #[test]
    fn a_reason_is_cut_between_clauses_not_in_a_word() {
        assert_eq!(leading_clauses("a b; c d.", 110), "a b; c d");
        assert_eq!(leading_clauses("aaaa; bbbb; cccc", 10), "aaaa; bbbb; …");
        assert_eq!(leading_clauses("abcdefghij; k", 5), "abcd…");
        let trot = Invariant {
            name: "T_rot_over_T_theta_18.5".into(),
            value: 0.5457,
            uncertainty: 0.0064,
            threshold: f64::NAN,
            pass: false,
            detail: "not evaluated: no paper factor at θ = 18.5° (the paper gives 20–23°); fitted bulk T̃/T = 0.5457 ± 0.0064".into(),
            rows: Vec::new(),
        };
        let c = claims(&[trot]);
        let c = c.iter().find(|c| c.short == "T̃/T").unwrap();
        assert_eq!(c.verdict, Verdict::NotEvaluated);
        assert_eq!(
            c.margin,
            "not evaluated: no paper factor at θ = 18.5° (the paper gives 20–23°); fitted bulk T̃/T = 0.5457 ± 0.0064"
        );
    }

    fn row(run: &str, allowed: &str, pass: bool) -> CheckRow {
        CheckRow {
            run: run.into(),
            value: 0.7,
            error: 0.02,
            allowed: allowed.into(),
            pass: Some(pass),
            order: (20.0, 100.0, String::new()),
        }
    }

    #[test]
    fn headings_name_what_an_invariant_measures() {
        assert_eq!(
            title("density_plateau_flat").as_deref(),
            Some("max change of ν across the bulk")
        );
        assert_eq!(
            title("T_rot_over_T_theta_20").as_deref(),
            Some("T̃/T at θ = 20°")
        );
        assert_eq!(title("no_such_check"), None);
    }

    #[test]
    fn a_failure_within_the_bound_names_the_criterion_that_failed() {
        // Mean ψ6 0.704 < 0.75 (94 %), but one run carries a crystal band: the margin must say so,
        // not "fails: 0.9× the allowed".
        let i = fluid(
            false,
            vec![
                row("θ=20° H=50 BC1", "ψ6 ≤ 0.75, γ̇ > 0, no plug", true),
                row(
                    "θ=20° H=100 BC1",
                    "flagged crystallised by the measurement",
                    false,
                ),
                row("θ=20° H=100 BC2", "a bulk bin shears at 0.01 (plug)", false),
            ],
        );
        let m = margin(&i, true, Judge::Bound);
        assert_eq!(
            m,
            "fails on θ=20° H=100 BC1: flagged crystallised by the measurement (+1 more); \
             |x| is 94 % of the allowed 0.75"
        );
        // Beyond the bound the ratio stays the message.
        let mut j = fluid(false, vec![]);
        j.value = 0.9;
        assert!(margin(&j, true, Judge::Bound).starts_with("fails: |x| is 1.2× the allowed"));
        // And a pass is a pass.
        assert!(margin(&fluid(true, vec![]), true, Judge::Bound).starts_with("holds: |x| is 94 %"));
        // A bound within 2σ of the value is said (0.704 ± 0.025 against 0.75: 1.8σ away), and a
        // value just beyond its bound is not rounded to "1.0×".
        assert!(
            margin(&fluid(true, vec![]), true, Judge::Bound)
                .ends_with("(the bound is within 2σ of |x|: 1.8σ away)"),
            "{}",
            margin(&fluid(true, vec![]), true, Judge::Bound)
        );
        let mut near = fluid(false, vec![]);
        near.value = 0.753;
        near.uncertainty = 0.1;
        assert!(margin(&near, true, Judge::Bound).starts_with("fails: |x| is 1.01× the allowed"));
        // A check at 2σ says so: |x| + 2σ is what meets the bound.
        let mut q = fluid(true, vec![]);
        q.value = 0.0401;
        q.uncertainty = 0.0005;
        q.threshold = 0.1;
        assert_eq!(
            margin(&q, true, Judge::Bound2Sigma),
            "holds: |x| + 2σ is 41 % of the allowed 0.1"
        );
        // A decided check without a value says so, never "NaN×".
        let mut k = fluid(false, vec![]);
        k.value = f64::NAN;
        k.threshold = 0.75;
        assert_eq!(margin(&k, true, Judge::Bound), "fails: no value measured");
    }
}
