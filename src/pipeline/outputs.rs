//! The study's outputs from the cache: every point's cached results loaded (profile, summary,
//! series, last snapshot) and the study tables `profiles.parquet` and `series.parquet`, with the
//! manifest, keys and missing points in their metadata.
use crate::cache::{Cache, Lookup, Stage};
use crate::measure::RunSummary;
use crate::report::{Missing, MissingPoint, RunResult};
use crate::store;
use crate::study::plan::{Coord, MixedColumn, Plan, Point};
use crate::study::runner::{read_series, RunError};
use crate::study::stops::{self, ChainStop};
use crate::study::tables;
use crate::table::{Column, Table};
use std::collections::BTreeMap;
use std::path::Path;

const VERSION: &str = env!("CARGO_PKG_VERSION");

/// The cached results of every point of the plan, and the points without them, each with its
/// reason: a corrupt entry, the engine's stop of it, a refusal of its parent's end state, the stop
/// or refusal of a point up its chain, a damaged parent entry, or not computed.
pub fn load_results(
    plan: &Plan,
    cache: &Cache,
) -> Result<(Vec<RunResult>, Vec<MissingPoint>), RunError> {
    let mut runs = Vec::new();
    let mut missing = Vec::new();
    let mut chain = stops::ChainStops::new(plan, cache);
    let mixed = plan.mixed_coordinates();
    for p in &plan.points {
        match load_point(plan, p, cache, &mixed)? {
            Some(r) => runs.push(r),
            None => missing.push(MissingPoint {
                index: p.index,
                label: p.label(),
                why: why_missing(plan, p, cache, &mut chain),
            }),
        }
    }
    Ok((runs, missing))
}

/// Why `p` has no result (see [`load_results`]): the same rules as the runner's, so that what
/// `run` names as a stop the outputs name so too.
fn why_missing(plan: &Plan, p: &Point, cache: &Cache, chain: &mut stops::ChainStops) -> Missing {
    let sk = crate::study::keys::sim_key(&p.spec);
    let pk = crate::study::keys::profile_key(&sk, &p.spec);
    for (stage, key) in [(Stage::Sim, &sk), (Stage::Profile, &pk)] {
        if let Lookup::Corrupt(msg) = cache.lookup(stage, key) {
            return Missing::Corrupt(format!(
                "{} cache entry {} is corrupt ({msg})",
                stage.dir(),
                &key[..12.min(key.len())]
            ));
        }
    }
    if let Some(e) = stops::engine_stop(cache, p) {
        return Missing::Stopped(e);
    }
    if let Some(e) = stops::recorded_failure(cache, Stage::Profile, &pk) {
        return Missing::ProfileFailed(e);
    }
    // A computed parent whose end state a child may not continue from (crystallised, at rest,
    // a plug, accelerating), or a point up the chain that never gets a result: the runner
    // refuses the point on every run.
    match chain.of(p) {
        Some(ChainStop::Refused { parent, reason }) => {
            return Missing::Refused {
                parent,
                parent_label: plan.points[parent].label(),
                reason,
            }
        }
        Some(ChainStop::Ancestor { ancestor, error }) => {
            return Missing::AncestorStopped {
                ancestor,
                ancestor_label: plan.points[ancestor].label(),
                error,
            }
        }
        None => {}
    }
    // A parent whose entry is damaged: recomputing the parent mends it (not a stop).
    if let Some((parent, reason)) = chain.damaged(p) {
        return Missing::Corrupt(format!(
            "it cannot continue from point {parent} ({}): {reason}",
            plan.points[parent].label()
        ));
    }
    Missing::NotComputed
}

/// Write `profiles.parquet` and `series.parquet` of `runs` into `dir`.
pub fn write_tables(
    plan: &Plan,
    runs: &[RunResult],
    missing: &[MissingPoint],
    dir: &Path,
) -> Result<(), RunError> {
    let name = &plan.manifest.study.name;
    let runs_meta: Vec<serde_json::Value> = runs
        .iter()
        .map(|r| serde_json::json!({ "key": r.key, "coords": r.coords.iter().cloned().collect::<BTreeMap<_, _>>(), "spec": serde_json::from_str::<serde_json::Value>(&r.spec_json).unwrap_or_default() }))
        .collect();
    let study_meta = |t: &mut Table| {
        t.metadata.clear();
        t.metadata
            .insert("granstudy_version".into(), VERSION.into());
        t.metadata.insert("study".into(), name.clone());
        t.metadata
            .insert("manifest".into(), plan.manifest.text.clone());
        t.metadata.insert(
            "runs".into(),
            serde_json::Value::Array(runs_meta.clone()).to_string(),
        );
        t.metadata.insert(
            "keys".into(),
            runs.iter()
                .map(|r| r.key.as_str())
                .collect::<Vec<_>>()
                .join(","),
        );
        t.metadata.insert("units".into(), tables::units_json(t));
        t.metadata
            .insert("missing".into(), crate::report::join_missing(missing, "; "));
    };
    let profiles: Vec<Table> = crate::report::replicas::profile_tables(runs);
    let mut pt = Table::concat(&profiles)
        .map_err(|e| RunError::Data(format!("profiles of different runs do not match: {e}")))?;
    study_meta(&mut pt);
    store::write_table(&pt, &dir.join("profiles.parquet"))?;
    let series: Vec<Table> = runs.iter().map(|r| r.series.clone()).collect();
    let mut st = Table::concat(&series)
        .map_err(|e| RunError::Data(format!("series of different runs do not match: {e}")))?;
    study_meta(&mut st);
    store::write_table(&st, &dir.join("series.parquet"))?;
    Ok(())
}

/// The loaded results of one point; a coordinate in `mixed` gets that column type
/// ([`Plan::mixed_coordinates`]).
fn load_point(
    plan: &Plan,
    p: &Point,
    cache: &Cache,
    mixed: &std::collections::HashMap<String, MixedColumn>,
) -> Result<Option<RunResult>, RunError> {
    let sk = crate::study::keys::sim_key(&p.spec);
    let pk = crate::study::keys::profile_key(&sk, &p.spec);
    let (Lookup::Complete(sm), Lookup::Complete(_)) = (
        cache.lookup(Stage::Sim, &sk),
        cache.lookup(Stage::Profile, &pk),
    ) else {
        return Ok(None);
    };
    let pd = cache.entry_dir(Stage::Profile, &pk);
    let prof = store::read_table(&pd.join("profile.parquet"))?;
    let sp = pd.join("summary.toml");
    let text = std::fs::read_to_string(&sp)
        .map_err(|e| RunError::Data(format!("{}: {e}", sp.display())))?;
    let summary: RunSummary =
        tables::from_toml(&text).map_err(|e| RunError::Data(format!("{}: {e}", sp.display())))?;
    let series = read_series(cache, &sk)?;
    let mut consts: Vec<(String, Column)> = p
        .coords
        .iter()
        .map(|(path, c)| {
            let col = match (mixed.get(path), c) {
                (Some(MixedColumn::Text), _) => Column::Str(vec![c.to_string()]),
                (Some(MixedColumn::NumberOrNan), Coord::F64(x)) => Column::F64(vec![*x]),
                (Some(MixedColumn::NumberOrNan), Coord::I64(x)) => Column::F64(vec![*x as f64]),
                (Some(MixedColumn::NumberOrNan), Coord::Str(_)) => Column::F64(vec![f64::NAN]),
                (None, c) => match c {
                    Coord::F64(x) => Column::F64(vec![*x]),
                    Coord::I64(x) => Column::I64(vec![*x]),
                    Coord::Str(s) => Column::Str(vec![s.clone()]),
                },
            };
            (plan.column_name(path), col)
        })
        .collect();
    consts.push(("key".into(), Column::Str(vec![sk.clone()])));
    let cref: Vec<(&str, Column)> = consts
        .iter()
        .map(|(n, c)| (n.as_str(), c.clone()))
        .collect();
    let profile = prof
        .with_constant_columns(&cref)
        .map_err(|e| RunError::Data(format!("{}: {e}", p.label())))?;
    let series = series
        .with_constant_columns(&cref)
        .map_err(|e| RunError::Data(format!("{}: {e}", p.label())))?;
    let particle_steps = sm
        .info
        .get("particle_steps")
        .and_then(|v| v.as_f64())
        .unwrap_or(0.0);
    let (snapshot, frames) = snapshots(cache, &sk, p.spec.scene.l);
    Ok(Some(RunResult {
        key: sk,
        theta_deg: p.spec.scene.theta_deg,
        depth: p.spec.scene.h,
        bc: format!("{:?}", p.spec.scene.bc),
        restitution: p.spec.model.restitution,
        mu: p.spec.model.mu,
        coords: p
            .coords
            .iter()
            .map(|(k, v)| (k.clone(), v.to_string()))
            .collect(),
        label_hidden: Vec::new(),
        spec_json: p.spec.json(),
        profile,
        series,
        summary,
        wall_s: sm.wall_s,
        particle_steps,
        averaging: sm.info.get("averaging").cloned(),
        watchdog: sm
            .info
            .get("transient")
            .and_then(|t| t.get("watchdog"))
            .cloned(),
        snapshot,
        frames,
    }))
}

/// The last stored snapshot of a sim entry and the frames of its animation, for the report's
/// pictures of the flow (none when the entry has no readable snapshots file: the pictures are
/// optional, the data are not).
fn snapshots(
    cache: &Cache,
    sim_key: &str,
    length: f64,
) -> (
    Option<crate::report::snapshot::Snapshot>,
    Vec<crate::report::snapshot::Snapshot>,
) {
    use crate::report::snapshot::Snapshot;
    let path = cache
        .entry_dir(Stage::Sim, sim_key)
        .join("snapshots.parquet");
    match store::read_table(&path) {
        Ok(t) => (
            Snapshot::last_of(&t, length),
            Snapshot::evenly_of(&t, length, crate::report::animation::FRAMES),
        ),
        Err(_) => (None, Vec::new()),
    }
}
