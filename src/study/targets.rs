//! Error targets around the stop rule of `study::averaging`: the manifest rules of
//! `run.average = "auto"`, `run.target`, `run.average_max`, `run.average_check`, `run.average_min`;
//! the *family* of an auto-averaged run (its spec without targets, cap and floor), through which a
//! cached looser (or lower-floored) run is extended instead of recomputed; and the plan's estimate
//! of what the targets cost.
//!
//! Why extending is exact: the checks sit on a fixed schedule (every `average_check` from the start
//! of averaging), the state a run stops in is stored with its entry (`resume_state.ckpt`, the
//! checkpoint codec), and a check only reads the state. A run with targets at least as tight on
//! the same quantities (and a cap at least the cached length) failed every earlier check the cached
//! run failed, so it passes through the cached end state; resuming there is bit-identical to
//! running it from t = 0 (tests/targets.rs). The same holds for a floor (`average_min`) at least
//! the cached one: every check the new run may count, the cached run could count too and failed.
//! A lower floor may count a check the cached floor held back, so it is not extended.
//!
//! Not part of any fingerprint: nothing here changes a result (where a run stops is decided in
//! `averaging.rs`).
use super::averaging::{self, AveragingRecord, QUANTITIES};
use super::manifest::{is_multiple, Average, RunSection};
use super::plan::{canonical_json, RunSpec};
use crate::cache::{self, Cache, Lookup, Meta, Stage};
use std::collections::BTreeMap;

/// Default cap of an "auto" averaging [τ]: the slowest swings of the paper's flows (200–400 τ of
/// kinetic energy) averaged about ten times over.
pub const DEFAULT_AVERAGE_MAX: f64 = 3000.0;
/// Default interval between error checks [τ]: the steadiness check's interval.
pub const DEFAULT_AVERAGE_CHECK: f64 = 50.0;
/// Allowed absolute targets: below 1e-6 no run of any sane length reaches them (ν's error is
/// ≈ 1e-3 after 1000 τ at H = 50 and falls as T^{-1/2}); above 0.1 the target is no constraint.
pub const ABSOLUTE_RANGE: (f64, f64) = (1e-6, 0.1);
/// Allowed relative targets (fraction of |value|).
pub const RELATIVE_RANGE: (f64, f64) = (1e-5, 0.5);

/// Name of the stored end state in an auto-averaged simulation entry.
pub const RESUME_STATE_FILE: &str = "resume_state.ckpt";

fn names() -> String {
    QUANTITIES
        .iter()
        .map(|q| {
            format!(
                "{} ({}, {})",
                q.name,
                q.what,
                if q.relative { "relative" } else { "absolute" }
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// The allowed range of a target of quantity `q`.
pub fn range(relative: bool) -> (f64, f64) {
    if relative {
        RELATIVE_RANGE
    } else {
        ABSOLUTE_RANGE
    }
}

/// Problems of the averaging keys of a `[run]` section: (dotted key, value, allowed).
pub fn issues(r: &RunSection) -> Vec<(String, String, String)> {
    let mut v = Vec::new();
    let mut push = |k: &str, val: String, allowed: String| v.push((k.to_string(), val, allowed));
    match r.average {
        Average::Fixed(_) => {
            let only = "is used only with run.average = \"auto\" (a fixed average runs its length whatever the error): remove it or set average = \"auto\"";
            if let Some(t) = &r.target {
                push("run.target", format!("{t:?}"), only.into());
            }
            if let Some(x) = r.average_max {
                push("run.average_max", format!("{x}"), only.into());
            }
            if let Some(x) = r.average_check {
                push("run.average_check", format!("{x}"), only.into());
            }
            if let Some(x) = r.average_min {
                push("run.average_min", format!("{x}"), only.into());
            }
        }
        Average::Auto => {
            match &r.target {
                None => push(
                    "run.average",
                    "\"auto\"".into(),
                    format!(
                        "needs error targets: run.target = {{ nu = 0.001, … }}; quantities: {}",
                        names()
                    ),
                ),
                Some(t) if t.is_empty() => push(
                    "run.target",
                    "{}".into(),
                    format!("needs at least one target; quantities: {}", names()),
                ),
                Some(t) => {
                    for (name, &x) in t {
                        let key = format!("run.target.{name}");
                        match averaging::quantity(name) {
                            None => push(
                                &key,
                                name.clone(),
                                format!(
                                    "is not a quantity with an error target; one of {}",
                                    names()
                                ),
                            ),
                            Some(q) => {
                                let (lo, hi) = range(q.relative);
                                if !(x.is_finite() && x >= lo && x <= hi) {
                                    push(
                                        &key,
                                        format!("{x}"),
                                        format!(
                                            "must be in [{lo:e}, {hi}] ({} error of {})",
                                            if q.relative {
                                                "relative: error/|value|"
                                            } else {
                                                "absolute"
                                            },
                                            q.what
                                        ),
                                    );
                                }
                            }
                        }
                    }
                }
            }
            let check = r.average_check.unwrap_or(DEFAULT_AVERAGE_CHECK);
            let cap = r.average_max.unwrap_or(DEFAULT_AVERAGE_MAX);
            let check_ok = is_multiple(check, r.block) && check >= 2.0 * r.block - 1e-9 * check;
            if !(check.is_finite() && check_ok) {
                push(
                    "run.average_check",
                    format!("{check}"),
                    format!(
                        "must be a whole multiple of run.block = {} and ≥ 2 blocks (τ)",
                        r.block
                    ),
                );
            } else if !(cap.is_finite() && cap >= check && is_multiple(cap, r.block)) {
                push(
                    "run.average_max",
                    format!("{cap}"),
                    format!(
                        "must be ≥ run.average_check = {check} τ and a whole multiple of run.block = {} (τ)",
                        r.block
                    ),
                );
            }
            if let Some(m) = r.average_min {
                let ok = m.is_finite() && is_multiple(m, r.block) && m <= cap + 1e-9 * cap.abs();
                if !ok {
                    push(
                        "run.average_min",
                        format!("{m}"),
                        format!(
                            "must be a whole multiple of run.block = {} in (0, run.average_max = {cap}] (τ; omit it for no floor)",
                            r.block
                        ),
                    );
                }
            }
        }
    }
    v
}

/// The longest averaging a `[run]` section asks for, and the key that sets it (cost caps).
pub fn average_bound(r: &RunSection) -> (&'static str, f64) {
    match r.average {
        Average::Fixed(a) => ("run.average", a),
        Average::Auto => (
            "run.average_max",
            r.average_max.unwrap_or(DEFAULT_AVERAGE_MAX),
        ),
    }
}

/// Resolved `run.target` (only for "auto").
pub fn resolved_target(r: &RunSection) -> Option<BTreeMap<String, f64>> {
    (r.average == Average::Auto).then(|| r.target.clone().unwrap_or_default())
}

/// Resolved `run.average_max` (only for "auto").
pub fn resolved_max(r: &RunSection) -> Option<f64> {
    (r.average == Average::Auto).then(|| r.average_max.unwrap_or(DEFAULT_AVERAGE_MAX))
}

/// Resolved `run.average_check` (only for "auto").
pub fn resolved_check(r: &RunSection) -> Option<f64> {
    (r.average == Average::Auto).then(|| r.average_check.unwrap_or(DEFAULT_AVERAGE_CHECK))
}

/// Resolved `run.average_min` (only for "auto"; `None`: no floor).
pub fn resolved_min(r: &RunSection) -> Option<f64> {
    (r.average == Average::Auto)
        .then_some(r.average_min)
        .flatten()
}

/// Whether `spec` averages to error targets.
pub fn is_auto(spec: &RunSpec) -> bool {
    spec.run.average == Average::Auto
}

/// Family of an auto-averaged spec: its simulation key without the targets, the cap and the floor
/// (and with the measurement settings the checks use, and the code). Runs of one family share
/// their trajectory; they differ only in where they stop.
pub fn family_key(spec: &RunSpec) -> String {
    let mut s = spec.clone();
    s.run.target = None;
    s.run.average_max = None;
    s.run.average_min = None;
    cache::sha256_parts(&[
        "family",
        &s.sim_json(),
        &canonical_json(&s.measure),
        &super::keys::sim_fingerprint(spec),
    ])
}

/// The family of `spec` whatever its start seed: its replicas (statistically alike, not the same
/// trajectory), used only to estimate a cost.
pub fn sibling_key(spec: &RunSpec) -> String {
    let mut s = spec.clone();
    s.scene.seed = 0;
    family_key(&s)
}

/// Why a cached run of the same family cannot be extended to `spec`'s targets (`None`: it can):
/// every cached target must be kept at most as large, the floor at least as large (a missing one
/// is 0), and the cap must reach the cached length.
pub fn extension_refusal(spec: &RunSpec, cached: &AveragingRecord) -> Option<String> {
    let new = spec.run.target.clone().unwrap_or_default();
    for (q, &old) in &cached.targets {
        match new.get(q) {
            None => return Some(format!("the cached run also targets {q}")),
            Some(&t) if t > old => {
                return Some(format!(
                    "its target {q} = {old} is tighter than {t} (a looser target stops earlier)"
                ))
            }
            _ => {}
        }
    }
    let (floor, old_floor) = (
        spec.run.average_min.unwrap_or(0.0),
        cached.average_min.unwrap_or(0.0),
    );
    if floor < old_floor - 1e-9 * old_floor {
        return Some(format!(
            "its floor average_min = {old_floor} τ is higher than {floor} τ (a lower floor may stop earlier)"
        ));
    }
    let cap = spec.run.average_max.unwrap_or(f64::NAN);
    // Same tolerance as the step counts: lengths are whole numbers of steps.
    let reaches = cap >= cached.length - 1e-9 * cached.length.max(1.0);
    if !reaches {
        return Some(format!(
            "its length {} τ exceeds the cap {cap} τ",
            cached.length
        ));
    }
    None
}

/// A cached run to extend: its key, its record and its end state's bytes.
pub struct Extendable {
    pub key: String,
    pub record: AveragingRecord,
    pub meta: Meta,
}

fn record_of(m: &Meta) -> Option<AveragingRecord> {
    serde_json::from_value(m.info.get("averaging")?.clone()).ok()
}

/// Cached entries of `spec`'s family other than `key` itself, with their records.
fn family_members(spec: &RunSpec, key: &str, entries: &[(String, Meta)]) -> Vec<Extendable> {
    members(&family_key(spec), "family", key, entries)
}

/// Cached entries whose `info.<field>` is `fam`, other than `key`, with their records.
fn members(fam: &str, field: &str, key: &str, entries: &[(String, Meta)]) -> Vec<Extendable> {
    entries
        .iter()
        .filter(|(k, m)| k != key && m.info.get(field).and_then(|v| v.as_str()) == Some(fam))
        .filter_map(|(k, m)| {
            Some(Extendable {
                key: k.clone(),
                record: record_of(m)?,
                meta: m.clone(),
            })
        })
        .collect()
}

/// Every simulation entry's (key, meta) (meta only, no checksums).
pub fn sim_entries(cache: &Cache) -> Vec<(String, Meta)> {
    cache
        .entries()
        .into_iter()
        .filter(|e| e.stage == Stage::Sim)
        .filter_map(|e| Some((e.key, e.meta?)))
        .collect()
}

/// The longest cached run of `spec`'s family that `spec` can be extended from, and the reasons
/// the others cannot (for the log). Checksums of the chosen entry are verified.
pub fn find_extendable(
    cache: &Cache,
    spec: &RunSpec,
    key: &str,
) -> (Option<Extendable>, Vec<String>) {
    if !is_auto(spec) {
        return (None, Vec::new());
    }
    let mut ok = Vec::new();
    let mut why = Vec::new();
    for m in family_members(spec, key, &sim_entries(cache)) {
        match extension_refusal(spec, &m.record) {
            None if m.meta.files.contains_key(RESUME_STATE_FILE) => ok.push(m),
            None => why.push(format!("{}: no stored end state", &m.key[..12])),
            Some(r) => why.push(format!("{}: {r}", &m.key[..12])),
        }
    }
    ok.sort_by(|a, b| b.record.length.total_cmp(&a.record.length));
    let best = ok
        .into_iter()
        .find(|m| matches!(cache.lookup(Stage::Sim, &m.key), Lookup::Complete(_)));
    (best, why)
}

/// Every cached run of `spec`'s family that a run of `spec` could extend (what `cache gc` must
/// keep while the point is not computed: the runner takes the longest whose checksums hold, the
/// next if it is corrupt). `entries`: [`sim_entries`].
pub fn extension_sources(spec: &RunSpec, key: &str, entries: &[(String, Meta)]) -> Vec<String> {
    if !is_auto(spec) {
        return Vec::new();
    }
    family_members(spec, key, entries)
        .into_iter()
        .filter(|m| {
            extension_refusal(spec, &m.record).is_none()
                && m.meta.files.contains_key(RESUME_STATE_FILE)
        })
        .map(|m| m.key)
        .collect()
}

/// The targets as written in a log line ("nu = 0.001, T_over_gdot2 = 2 %").
pub fn show_targets(t: &BTreeMap<String, f64>) -> String {
    t.iter()
        .map(|(q, x)| {
            if averaging::quantity(q).is_some_and(|q| q.relative) {
                format!("{q} = {} %", 100.0 * x)
            } else {
                format!("{q} = {x}")
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// What `granstudy plan` says of an auto-averaged point's averaging cost.
#[derive(Debug, Clone, PartialEq)]
pub struct CostEstimate {
    /// Estimated averaging time [τ] (at most the cap).
    pub average: f64,
    /// How it was obtained.
    pub basis: String,
}

/// Estimate the averaging time of `spec`'s targets from cached runs of its family (the error of a
/// mean falls as T^{-1/2}, so T_needed ≈ T_cached·(err_cached/target)² for each target, the
/// largest wins; the longest usable cached run is taken), else from cached replicas of the point
/// (other seeds: the same statistics), else from the cap; never below the floor `average_min`.
/// Only calibrated (not lower-bound) errors are used.
pub fn estimate(spec: &RunSpec, key: &str, entries: &[(String, Meta)]) -> Option<CostEstimate> {
    if !is_auto(spec) {
        return None;
    }
    let cap = spec.run.average_max.unwrap_or(f64::NAN);
    let check = spec.run.average_check.unwrap_or(0.0);
    let floor = spec.run.average_min.unwrap_or(0.0);
    let targets = spec.run.target.clone().unwrap_or_default();
    // (cached length, estimate, basis)
    let mut best: Option<(f64, f64, String)> = None;
    let same = family_members(spec, key, entries);
    let siblings = members(&sibling_key(spec), "siblings", key, entries);
    let from_siblings = !same.iter().any(|m| !m.record.lower_bound);
    let pool = if from_siblings { siblings } else { same };
    for m in pool {
        let rec = &m.record;
        if rec.lower_bound || best.as_ref().is_some_and(|b| b.0 >= rec.length) {
            continue;
        }
        let mut need: f64 = 0.0;
        let mut shown = Vec::new();
        for (q, &t) in &targets {
            match rec.reached.get(q).and_then(|r| r.measure) {
                Some(e) if e > 0.0 => {
                    need = need.max(rec.length * (e / t).powi(2));
                    shown.push(format!("{q} ± {e:.3e}"));
                }
                _ => need = f64::NAN,
            }
        }
        if need.is_finite() {
            let est = need.max(check).min(cap).max(floor);
            let capped = if need > cap {
                format!("; T_needed ≈ {need:.0} τ exceeds the cap: expect \"cap reached\"")
            } else if need < floor {
                format!("; at least the floor run.average_min = {floor} τ")
            } else {
                String::new()
            };
            let basis = format!(
                "estimated from cached {} {} ({:.0} τ, {}; T ≈ T_cached·(err/target)²){capped}",
                if from_siblings {
                    "replica (other seed)"
                } else {
                    "run"
                },
                &m.key[..12],
                rec.length,
                shown.join(", ")
            );
            best = Some((rec.length, est, basis));
        }
    }
    Some(match best {
        Some((_, est, basis)) => CostEstimate {
            average: est,
            basis,
        },
        None => CostEstimate {
            average: cap,
            basis: format!("no calibrated cached run of this family: upper bound, the cap {cap} τ"),
        },
    })
}

/// Read the end state of cached entry `ext` for a run of `spec` (its family).
pub fn load_resume_state(
    cache: &Cache,
    ext: &Extendable,
    spec: &RunSpec,
) -> Result<super::simulate::SimState, String> {
    let p = cache
        .entry_dir(Stage::Sim, &ext.key)
        .join(RESUME_STATE_FILE);
    let b = std::fs::read(&p).map_err(|e| format!("{}: {e}", p.display()))?;
    let (_, payload) = super::checkpoint::parse_file(&b, &ext.key)?;
    super::checkpoint::decode_state(payload, spec)
}

/// A cached run of `spec`'s family to resume from, when `spec` averages to targets and one can
/// be extended: the state at its end and what to record (`info.extended_from`), plus log lines
/// (the extension, or why cached runs of the family could not be used).
pub fn resume_from_family(
    cache: &Cache,
    spec: &RunSpec,
    key: &str,
    label: &str,
) -> (
    Option<(super::simulate::SimState, serde_json::Value)>,
    Vec<String>,
) {
    let (best, why) = find_extendable(cache, spec, key);
    let mut log = Vec::new();
    let Some(ext) = best else {
        if !why.is_empty() {
            log.push(format!(
                "{label}: cached runs of this family not extended ({}): starting from t = 0",
                why.join("; ")
            ));
        }
        return (None, log);
    };
    match load_resume_state(cache, &ext, spec) {
        Ok(st) => {
            let t = st.sim.time();
            let floor = spec
                .run
                .average_min
                .map(|m| format!(", floor average_min = {m} τ"))
                .unwrap_or_default();
            log.push(format!(
                "extending {label} from t = {t} τ ({} τ averaged; cached target {}, {}) to target {}{floor}",
                ext.record.length,
                show_targets(&ext.record.targets),
                ext.record.verdict,
                show_targets(&spec.run.target.clone().unwrap_or_default())
            ));
            let info = serde_json::json!({
                "key": ext.key,
                "t": t,
                "steps": st.sim.steps(),
                "average": ext.record.length,
                "targets": ext.record.targets,
                "cap": ext.record.cap,
                "verdict": ext.record.verdict,
            });
            (Some((st, info)), log)
        }
        Err(e) => {
            log.push(format!(
                "{label}: end state of cached run {} unusable ({e}): starting from t = 0",
                &ext.key[..12]
            ));
            (None, log)
        }
    }
}

/// For `granstudy plan`: what an auto-averaged point that must run will cost and why: the
/// averaging estimate of [`estimate`], and whether it extends a cached run of its family (then
/// only the averaging beyond that run's end is counted). Returns (note, particle-steps).
pub fn plan_note(spec: &RunSpec, key: &str, entries: &[(String, Meta)]) -> Option<(String, f64)> {
    let est = estimate(spec, key, entries)?;
    let n = spec.n_flow() as f64;
    let dt = spec.run.dt;
    let transient = spec.max_time() - spec.run.average_bound();
    let ext = family_members(spec, key, entries)
        .into_iter()
        .filter(|m| {
            extension_refusal(spec, &m.record).is_none()
                && m.meta.files.contains_key(RESUME_STATE_FILE)
        })
        .max_by(|a, b| a.record.length.total_cmp(&b.record.length));
    let targets = show_targets(&spec.run.target.clone().unwrap_or_default());
    Some(match ext {
        Some(m) => {
            let more = (est.average - m.record.length).max(0.0);
            (
                format!(
                    "averaging to {targets}: ≈ {:.0} τ ({}); extends cached run {} from its {:.0} τ of averaging (+{more:.0} τ)",
                    est.average,
                    est.basis,
                    &m.key[..12],
                    m.record.length
                ),
                n * (more / dt).round(),
            )
        }
        None => (
            format!(
                "averaging to {targets}: ≈ {:.0} τ ({})",
                est.average, est.basis
            ),
            n * ((transient + est.average) / dt).round(),
        ),
    })
}
