//! The table of runs kept out of the fits, collapsed under a summary that counts them per reason.
//! Each row names the reason in a few words ("not steady: decelerating", "stopped: at rest") and
//! the measurement's evidence beside it, with the parts every row repeats (block calibration,
//! the steadiness criterion) said once in the summary: flowrule's 56 rows were one paragraph each.
use super::render::Block;

/// The collapsible table, or None when no run is kept out.
pub fn block(excluded: &[(String, String)]) -> Option<Block> {
    if excluded.is_empty() {
        return None;
    }
    let mut criteria: Vec<String> = Vec::new();
    let rows: Vec<Vec<String>> = excluded
        .iter()
        .map(|(run, why)| {
            let (reason, detail) = split_reason(why);
            let (detail, criterion) = compact_detail(&detail);
            if let Some(c) = criterion {
                if !criteria.contains(&c) {
                    criteria.push(c);
                }
            }
            vec![run.clone(), reason, detail]
        })
        .collect();
    let mut summary = format!(
        "Runs kept out of the fits: {} ({}; each with its reason)",
        excluded.len(),
        counts(excluded)
    );
    if !criteria.is_empty() {
        summary += &format!(
            "; drifts are second-minus-first-half relative changes of the window, errors from blocks of ≥ 5 τ_int; {}",
            criteria.join("; ")
        );
    }
    Some(Block::Details(
        summary,
        String::new(),
        vec![Block::Table(
            vec!["run".into(), "kept out".into(), "evidence".into()],
            rows,
        )],
    ))
}

/// "23 not steady, 13 stopped, 6 crystallised": the runs per reason (the text before the
/// reason's first colon), most frequent first.
fn counts(excluded: &[(String, String)]) -> String {
    let mut by: Vec<(String, usize)> = Vec::new();
    for (_, why) in excluded {
        let head = why.split(':').next().unwrap_or(why).trim().to_string();
        match by.iter_mut().find(|(h, _)| *h == head) {
            Some(e) => e.1 += 1,
            None => by.push((head, 1)),
        }
    }
    by.sort_by_key(|e| std::cmp::Reverse(e.1));
    by.iter()
        .map(|(h, n)| format!("{n} {h}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The reason and its evidence: split at the first " (" (its parenthesis removed) or "; ",
/// whichever comes first. "stopped: at rest (RMS speed …)" → ("stopped: at rest", "RMS speed …").
fn split_reason(why: &str) -> (String, String) {
    let paren = why.find(" (");
    let semi = why.find("; ");
    match (paren, semi) {
        (Some(p), s) if s.is_none_or(|s| p < s) => {
            let rest = &why[p + 2..];
            // The matching parenthesis of the one opened at p.
            let mut depth = 1usize;
            let mut close = None;
            for (i, c) in rest.char_indices() {
                match c {
                    '(' => depth += 1,
                    ')' => {
                        depth -= 1;
                        if depth == 0 {
                            close = Some(i);
                            break;
                        }
                    }
                    _ => {}
                }
            }
            match close {
                Some(i) => {
                    let inner = &rest[..i];
                    let after = rest[i + 1..].trim_start_matches(';').trim();
                    let detail = if after.is_empty() {
                        inner.to_string()
                    } else {
                        format!("{inner}; {after}")
                    };
                    (why[..p].to_string(), detail)
                }
                None => (why[..p].to_string(), rest.to_string()),
            }
        }
        (_, Some(s)) => (why[..s].to_string(), why[s + 2..].to_string()),
        _ => (why.to_string(), String::new()),
    }
}

/// The steadiness evidence without what every row repeats: the block calibration in brackets,
/// and the criterion after "; steady when" (returned apart, for the summary). "N samples:
/// second-minus-first-half relative drift" becomes "drift".
fn compact_detail(d: &str) -> (String, Option<String>) {
    let (body, criterion) = match d.find("; steady when") {
        Some(i) => {
            // The criterion ends where the row's next part begins (e.g. "; no bulk bins").
            let c = &d[i + 2..];
            let (c, tail) = match c.find("; ") {
                Some(j) => (&c[..j], &c[j..]),
                None => (c, ""),
            };
            (format!("{}{tail}", &d[..i]), Some(c.to_string()))
        }
        None => (d.to_string(), None),
    };
    let mut out = String::with_capacity(body.len());
    let mut rest = body.as_str();
    while let Some(i) = rest.find(" (calibrated blocks") {
        out += &rest[..i];
        match rest[i..].find(')') {
            Some(j) => rest = &rest[i + j + 1..],
            None => {
                rest = "";
            }
        }
    }
    out += rest;
    // "window 200.500–280.000 τ, 160 samples: second-minus-first-half relative drift ke …"
    if let (Some(a), Some(b)) = (
        out.find(" samples: second-minus-first-half relative drift"),
        out.find("τ, "),
    ) {
        if b < a {
            out = format!(
                "{}: drift{}",
                &out[..b + "τ".len()],
                &out[a + " samples: second-minus-first-half relative drift".len()..]
            );
        }
    }
    (out, criterion)
}

#[cfg(test)]
mod tests {
    use super::*;

    const NOT_STEADY: &str = "not steady: decelerating (window 80.500–160.000 τ, 160 samples: second-minus-first-half relative drift ke -0.0306 ± 0.0087 (calibrated blocks of ≥ 5 τ_int of 16 samples), vx_mean -0.0145 ± 0.0075 (calibrated blocks of ≥ 5 τ_int of 16); steady when |drift| ≤ max(3σ, 0.005) and ≤ 0.05)";

    #[test]
    fn a_not_steady_row_keeps_its_numbers_and_says_the_criterion_once() {
        let (reason, detail) = split_reason(NOT_STEADY);
        assert_eq!(reason, "not steady: decelerating");
        let (d, c) = compact_detail(&detail);
        assert_eq!(
            d,
            "window 80.500–160.000 τ: drift ke -0.0306 ± 0.0087, vx_mean -0.0145 ± 0.0075"
        );
        assert_eq!(
            c.as_deref(),
            Some("steady when |drift| ≤ max(3σ, 0.005) and ≤ 0.05")
        );
        // A second reason after the criterion stays in the row.
        let (_, detail) = split_reason(&format!("{NOT_STEADY}; no bulk bins"));
        let (d, _) = compact_detail(&detail);
        assert!(d.ends_with("0.0075; no bulk bins"), "{d}");
    }

    #[test]
    fn stopped_and_crystallised_rows_split_at_their_first_bracket_or_semicolon() {
        let (r, d) = split_reason(
            "stopped: at rest (RMS speed at the end 1.5e-11 √(gσ), below 0.001 √(gσ)); no bulk bins",
        );
        assert_eq!(r, "stopped: at rest");
        assert_eq!(
            d,
            "RMS speed at the end 1.5e-11 √(gσ), below 0.001 √(gσ); no bulk bins"
        );
        let (r, d) = split_reason(
            "crystallised: bulk ⟨|ψ6|⟩ = 0.905; widest band with |ψ6| > 0.75: y = 5.0–22.0 σ",
        );
        assert_eq!(r, "crystallised: bulk ⟨|ψ6|⟩ = 0.905");
        assert_eq!(d, "widest band with |ψ6| > 0.75: y = 5.0–22.0 σ");
        assert_eq!(
            split_reason("no bulk bins"),
            ("no bulk bins".into(), String::new())
        );
    }

    #[test]
    fn the_summary_counts_per_reason() {
        let ex = vec![
            ("a".to_string(), NOT_STEADY.to_string()),
            ("b".to_string(), "stopped: at rest (x)".to_string()),
            ("c".to_string(), NOT_STEADY.to_string()),
        ];
        let Some(Block::Details(s, _, inner)) = block(&ex) else {
            panic!("no block");
        };
        assert!(
            s.starts_with("Runs kept out of the fits: 3 (2 not steady, 1 stopped;"),
            "{s}"
        );
        assert!(s.contains("steady when |drift|"), "{s}");
        let Some(Block::Table(h, rows)) = inner.first() else {
            panic!("no table");
        };
        assert_eq!(h.len(), 3);
        assert_eq!(rows[1][1], "stopped: at rest");
        assert!(block(&[]).is_none());
    }
}
