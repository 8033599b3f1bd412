//! The status of each point of a plan against the cache, for `granstudy plan` (and the cost
//! estimate, Slurm's list of missing points), and why a point must run: the same parameters
//! cached with other code (then which files changed), or the nearest cached spec.
use super::plan::{Plan, Point, RunSpec};
use crate::cache::{self, Cache, Lookup, Meta, Stage};

/// Status of a point for `granstudy plan`.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    Cached,
    /// Another process holds the lock of one of its entries.
    Running,
    /// The simulation is cached; only the (cheap) profile stage must run.
    ProfileOnly(String),
    MustRun(String),
    /// A stop a re-run repeats, not re-run: the engine stopped this simulation in an earlier
    /// run (recorded), or its continuation chain keeps it from starting; the text says which.
    Stopped(String),
}

/// One line of `granstudy plan`.
#[derive(Debug, Clone)]
pub struct PointStatus {
    pub index: usize,
    pub label: String,
    pub sim_key: String,
    pub status: Status,
    /// Upper bound of the particle-steps (auto transient at its maximum).
    pub particle_steps: f64,
}

/// What the cache holds, to explain why a point must run: every simulation entry's spec and
/// meta, and every profile entry's meta (read once; no checksums).
struct CacheIndex {
    sims: Vec<CachedSim>,
    profiles: Vec<Meta>,
}

/// A cached simulation with what [`why_missing`] compares, serialised once: a plan of 200 000
/// points against 40 entries serialised each entry per point and took 123 s (probe of session
/// 15).
struct CachedSim {
    meta: Meta,
    sim_json: String,
    leaves: Vec<(String, serde_json::Value)>,
}

impl CacheIndex {
    fn read(cache: &Cache) -> Self {
        let mut idx = CacheIndex {
            sims: Vec::new(),
            profiles: Vec::new(),
        };
        for e in cache.entries() {
            let Some(m) = e.meta else { continue };
            match e.stage {
                Stage::Sim => {
                    if let Ok(s) = serde_json::from_value::<RunSpec>(m.spec.clone()) {
                        idx.sims.push(CachedSim {
                            sim_json: s.sim_json(),
                            leaves: s.leaves(),
                            meta: m,
                        });
                    }
                }
                Stage::Profile => idx.profiles.push(m),
            }
        }
        idx
    }
}

/// Classify every point of the plan against the cache.
pub fn plan_status(plan: &Plan, cache: &Cache) -> Vec<PointStatus> {
    let mut st = points_status(&plan.points, cache, &StatusIndex::read(cache));
    stopped_by_ancestor(
        plan,
        &mut super::stops::ChainStops::new(plan, cache),
        &mut st,
    );
    st
}

/// A point that must run but cannot start because of its continuation chain (its computed
/// parent's end state is refused, or a point up the chain is stopped or refused) is that stop,
/// as `run` and the report name it (`stops::ChainStops`), and costs nothing: `slurm` does not
/// submit it.
pub fn stopped_by_ancestor(
    plan: &Plan,
    chain: &mut super::stops::ChainStops,
    st: &mut [PointStatus],
) {
    for s in st.iter_mut() {
        if !matches!(s.status, Status::MustRun(_)) {
            continue;
        }
        let Some(p) = plan.points.get(s.index) else {
            continue;
        };
        if let Some(stop) = chain.of(p) {
            s.status = Status::Stopped(stop.describe(plan));
        }
    }
}

/// What the cache holds, read once for the classification of many points ([`points_status`]).
pub struct StatusIndex {
    idx: CacheIndex,
    sim_entries: Vec<(String, Meta)>,
    /// Per stage, the keys with any file in the cache (entry, lock, failure record): a key not
    /// listed has none, so its point needs no file look-up (a million points on an empty cache
    /// would otherwise cost five system calls each).
    present: [std::collections::HashSet<String>; 2],
}

impl StatusIndex {
    pub fn read(cache: &Cache) -> StatusIndex {
        let idx = CacheIndex::read(cache);
        let sim_entries = idx
            .sims
            .iter()
            .map(|c| (c.meta.key.clone(), c.meta.clone()))
            .collect();
        let present = Stage::ALL.map(|stage| {
            let mut keys = std::collections::HashSet::new();
            let shards = std::fs::read_dir(cache.root.join(stage.dir()))
                .into_iter()
                .flatten();
            for shard in shards.flatten() {
                for f in std::fs::read_dir(shard.path())
                    .into_iter()
                    .flatten()
                    .flatten()
                {
                    let name = f.file_name().to_string_lossy().into_owned();
                    keys.insert(name.split('.').next().unwrap_or("").to_string());
                }
            }
            keys
        });
        StatusIndex {
            idx,
            sim_entries,
            present,
        }
    }

    /// Whether the cache may hold a file of `key` at `stage` (see `present`).
    fn may_hold(&self, stage: Stage, key: &str) -> bool {
        let i = Stage::ALL.iter().position(|s| *s == stage).unwrap_or(0);
        self.present[i].contains(key)
    }
}

/// Classify `points` (some or all of a plan) against the cache read into `index`.
pub fn points_status(points: &[Point], cache: &Cache, index: &StatusIndex) -> Vec<PointStatus> {
    let (idx, sim_entries) = (&index.idx, &index.sim_entries);
    // In parallel (order kept): a large grid is a million key hashes and file look-ups.
    use rayon::prelude::*;
    points
        .par_iter()
        .with_min_len(256)
        .map(|p| {
            let sk = crate::study::keys::sim_key(&p.spec);
            let pk = crate::study::keys::profile_key(&sk, &p.spec);
            let (in_sim, in_profile) = (
                index.may_hold(Stage::Sim, &sk),
                index.may_hold(Stage::Profile, &pk),
            );
            let lookup = |held: bool, stage: Stage, key: &str| {
                if held {
                    cache.lookup(stage, key)
                } else {
                    Lookup::Missing
                }
            };
            let status = if (in_sim && cache.is_locked(Stage::Sim, &sk))
                || (in_profile && cache.is_locked(Stage::Profile, &pk))
            {
                Status::Running
            } else {
                match (
                    lookup(in_sim, Stage::Sim, &sk),
                    lookup(in_profile, Stage::Profile, &pk),
                ) {
                    (Lookup::Complete(_), Lookup::Complete(_)) => Status::Cached,
                    (Lookup::Complete(_), Lookup::Corrupt(m)) => {
                        Status::ProfileOnly(format!("profile entry corrupt ({m})"))
                    }
                    (Lookup::Complete(_), Lookup::Missing) => {
                        Status::ProfileOnly(why_profile_missing(&sk, &p.spec, idx))
                    }
                    (Lookup::Corrupt(m), _) => {
                        Status::MustRun(format!("cache entry corrupt ({m})"))
                    }
                    (Lookup::Missing, _) => {
                        match in_sim.then(|| cache.failure(Stage::Sim, &sk)).flatten() {
                            Some(r) => Status::Stopped(format!(
                                "the engine stopped it in an earlier run: {}",
                                r.get("error").and_then(|v| v.as_str()).unwrap_or("?")
                            )),
                            None if idx.sims.is_empty() => Status::MustRun("new point".into()),
                            None => Status::MustRun(why_missing(&p.spec, idx)),
                        }
                    }
                }
            };
            let mut particle_steps = p.spec.particle_steps();
            // Error-targeted averaging: the estimated length (from cached runs of the family, or
            // the cap) and whether a cached run is extended.
            let status = match status {
                Status::MustRun(why) => {
                    match super::targets::plan_note(&p.spec, &sk, sim_entries) {
                        Some((note, ps)) => {
                            particle_steps = ps;
                            Status::MustRun(format!("{why}; {note}"))
                        }
                        None => Status::MustRun(why),
                    }
                }
                other => other,
            };
            // A checkpoint the next run resumes from: say so, and count only what is left.
            let status = match status {
                Status::MustRun(why) if in_sim => match checkpoint_note(cache, &sk, &p.spec) {
                    Some((note, done)) => {
                        particle_steps = (particle_steps - done).max(0.0);
                        Status::MustRun(format!("{why}; {note}"))
                    }
                    None => Status::MustRun(why),
                },
                other => other,
            };
            PointStatus {
                index: p.index,
                label: p.label(),
                sim_key: sk,
                status,
                particle_steps,
            }
        })
        .collect()
}

/// The checkpoint of simulation `key`, as `granstudy run` will find it: "resumes from its
/// checkpoint at t = … τ" and the particle-steps already done, or why it cannot be used (then
/// the run starts from t = 0 and nothing is done). `None` without a checkpoint file.
fn checkpoint_note(cache: &Cache, key: &str, spec: &RunSpec) -> Option<(String, f64)> {
    let path = super::checkpoint::path(cache, key);
    let bytes = std::fs::read(&path).ok()?;
    Some(match super::checkpoint::parse_file(&bytes, key) {
        Ok((h, _)) => {
            // An extension's steps count on from the cached run it extends; the cost to
            // subtract is what this run itself did (the plan charges an extension only for its
            // extra averaging). A continuation counts from 0.
            let base = h.origin.as_ref().map_or(0, super::cost::origin_steps);
            (
                format!(
                    "resumes from its checkpoint at t = {:.1} τ (step {}, {} resume(s) so far)",
                    h.t, h.steps, h.resumes
                ),
                h.steps.saturating_sub(base) as f64 * spec.n_flow() as f64,
            )
        }
        Err(e) => (
            format!("its checkpoint is unusable ({e}): starts from t = 0"),
            0.0,
        ),
    })
}

/// For `granstudy run`: the selected points whose simulation or profile entry is missing because
/// the code changed, with what changed (one line per simulation; points sharing one simulation
/// are named once).
pub fn code_change_reasons(plan: &Plan, cache: &Cache, selected: &[usize]) -> Vec<(usize, String)> {
    let idx = CacheIndex::read(cache);
    let mut seen = std::collections::HashSet::new();
    let mut out = Vec::new();
    for &i in selected {
        let spec = &plan.points[i].spec;
        let sk = crate::study::keys::sim_key(spec);
        if !cache.entry_dir(Stage::Sim, &sk).exists() {
            let why = why_missing(spec, &idx);
            if why.starts_with(CODE_CHANGED) && seen.insert(sk) {
                out.push((i, why));
            }
            continue;
        }
        let pk = crate::study::keys::profile_key(&sk, spec);
        if !cache.entry_dir(Stage::Profile, &pk).exists() {
            let why = why_profile_missing(&sk, spec, &idx);
            if why.starts_with(MEASURE_CODE_CHANGED) {
                out.push((i, format!("profile stage: {why}")));
            }
        }
    }
    out
}

/// Spec leaves that enter the simulation key.
fn sim_relevant(path: &str) -> bool {
    !path.starts_with("measure.") || path == "measure.dy_fine"
}

const CODE_CHANGED: &str = "engine fingerprint changed";
const MEASURE_CODE_CHANGED: &str = "measurement code changed";

/// Why a simulation is not cached: the same parameters cached with other code (then which files
/// changed, from the entry's code record), else the nearest cached spec.
fn why_missing(spec: &RunSpec, idx: &CacheIndex) -> String {
    let sim = spec.sim_json();
    let fp = crate::study::keys::sim_fingerprint(spec);
    if let Some(m) = idx
        .sims
        .iter()
        .filter(|c| c.sim_json == sim && c.meta.fingerprint != fp)
        .map(|c| &c.meta)
        .max_by_key(|m| m.created_unix)
    {
        return format!(
            "{CODE_CHANGED}: {}",
            cache::fingerprint::changes_since(
                m.code.as_ref(),
                crate::study::keys::sim_code_set(spec)
            )
        );
    }
    // Nearest cached spec by the number of differing simulation leaves: among entries of this
    // code first; else among entries of other code (the code may have changed a parameter it
    // derives, such as γ_n from the restitution).
    let mine = spec.leaves();
    type Leaves = [(String, serde_json::Value)];
    /// The simulation leaves that differ: (path, cached value, this spec's value).
    fn differing<'a>(
        mine: &'a Leaves,
        theirs: &'a Leaves,
    ) -> Vec<(&'a str, &'a serde_json::Value, &'a serde_json::Value)> {
        mine.iter()
            .zip(theirs)
            .filter(|(a, b)| a.0 == b.0 && a.1 != b.1 && sim_relevant(&a.0))
            .map(|(a, b)| (a.0.as_str(), &b.1, &a.1))
            .collect()
    }
    // The entry with the fewest differing leaves (the newest of a tie), compared without
    // formatting them (counted up to 4: only 1 to 3 differences are worth naming).
    let nearest = |same_code: bool| -> Option<(Vec<String>, &Meta)> {
        let mut best: Option<(usize, &CachedSim)> = None;
        for c in &idx.sims {
            if (c.meta.fingerprint == fp) != same_code {
                continue;
            }
            let n = differing(&mine, &c.leaves).len().min(4);
            let better = best.is_none_or(|(bn, b)| {
                n < bn || (n == bn && c.meta.created_unix > b.meta.created_unix)
            });
            if better {
                best = Some((n, c));
            }
        }
        best.filter(|(n, _)| (1..=3).contains(n)).map(|(_, c)| {
            let d = differing(&mine, &c.leaves)
                .into_iter()
                .map(|(k, was, now)| format!("{k}: {was} → {now}"))
                .collect();
            (d, &c.meta)
        })
    };
    if let Some((d, _)) = nearest(true) {
        return format!("changed parameter vs nearest cached run: {}", d.join(", "));
    }
    match nearest(false) {
        Some((d, m)) => format!(
            "{CODE_CHANGED}: {}; and vs that entry: {}",
            cache::fingerprint::changes_since(
                m.code.as_ref(),
                crate::study::keys::sim_code_set(spec)
            ),
            d.join(", ")
        ),
        None => "new point".into(),
    }
}

/// Why the profile of a cached simulation `sim_key` is not cached: a profile of it with the same
/// settings made by other measurement code (then which files changed), or new settings.
fn why_profile_missing(sim_key: &str, spec: &RunSpec, idx: &CacheIndex) -> String {
    let fp = crate::study::keys::profile_fingerprint();
    let settings = spec.profile_json();
    let of_sim: Vec<&Meta> = idx
        .profiles
        .iter()
        .filter(|m| m.info.get("sim_key").and_then(|v| v.as_str()) == Some(sim_key))
        .collect();
    let same_settings = of_sim
        .iter()
        .filter(|m| {
            serde_json::from_value::<RunSpec>(m.spec.clone())
                .is_ok_and(|s| s.profile_json() == settings)
        })
        .filter(|m| m.fingerprint != fp)
        .max_by_key(|m| m.created_unix);
    match same_settings {
        Some(m) => format!(
            "{MEASURE_CODE_CHANGED}: {}",
            cache::fingerprint::changes_since(m.code.as_ref(), cache::PROFILE_CODE_SET)
        ),
        None if of_sim.is_empty() => "never profiled".into(),
        None => "measurement settings changed".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::checkpoint;

    /// `plan` credits a checkpoint with the steps its run did itself: all of them for a run from
    /// t = 0 or a continuation (whose counter starts at 0), those past the origin for an
    /// extension of a cached run (its header's `extended_from` steps; review of session 15,
    /// finding 4, which had no test).
    #[test]
    fn a_checkpoint_is_credited_with_the_steps_its_own_run_did() {
        let text = std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("studies/smoke.toml"),
        )
        .unwrap();
        let plan = Plan::from_manifest(
            crate::study::Manifest::parse(std::path::Path::new("smoke.toml"), text).unwrap(),
        );
        let dir = tempfile::tempdir().unwrap();
        let cache = Cache::new(dir.path());
        let p = &plan.points[0];
        let key = crate::study::keys::sim_key(&p.spec);
        let n = p.spec.n_flow() as f64;
        let bound = p.spec.particle_steps();
        let write = |origin: Option<serde_json::Value>| {
            let h = checkpoint::Header {
                key: key.clone(),
                granstudy_version: "test".into(),
                codec: checkpoint::codec(),
                wall_s: 1.0,
                resumes: 0,
                t: 3.0,
                steps: 30_000,
                created_unix: 0,
                origin,
            };
            let path = checkpoint::path(&cache, &key);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, checkpoint::file_bytes(&h, b"")).unwrap();
        };
        let status = || plan_status(&plan, &cache).remove(0);
        write(None);
        let s = status();
        assert!(
            matches!(&s.status, Status::MustRun(w) if w.contains("resumes from its checkpoint at t = 3.0 τ")),
            "{:?}",
            s.status
        );
        assert_eq!(s.particle_steps, bound - 30_000.0 * n);
        write(Some(
            serde_json::json!({ "extended_from": { "key": "x", "steps": 20_000 } }),
        ));
        assert_eq!(status().particle_steps, bound - 10_000.0 * n);
        // A continuation counts its steps from 0: all 30 000 are its own.
        write(Some(
            serde_json::json!({ "continued_from": { "key": "x", "steps": 25_000 } }),
        ));
        assert_eq!(status().particle_steps, bound - 30_000.0 * n);
    }
}
