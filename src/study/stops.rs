//! Recorded stops: a stage's `<key>.failed.json` counts while no complete entry exists beside it
//! (a record beside a complete entry is stale). One rule for the runner (not re-run), the outputs
//! (named as a stop) and `granstudy plan` (stopped, no cost).
use super::plan::{Plan, Point};
use crate::cache::{Cache, Lookup, Stage};

/// The message of the failure record of `key` at `stage`, unless a complete entry exists.
pub fn recorded_failure(cache: &Cache, stage: Stage, key: &str) -> Option<String> {
    let rec = cache.failure(stage, key)?;
    if matches!(cache.lookup(stage, key), Lookup::Complete(_)) {
        return None;
    }
    Some(
        rec.get("error")
            .and_then(|v| v.as_str())
            .unwrap_or("?")
            .to_string(),
    )
}

/// The engine's recorded stop of `p` (its simulation's failure record).
pub fn engine_stop(cache: &Cache, p: &Point) -> Option<String> {
    recorded_failure(cache, Stage::Sim, &super::keys::sim_key(&p.spec))
}

/// The first point up `p`'s continuation chain that the engine stopped (its index and reason):
/// every point below it has no state to start from. At most one step per point of the plan, so a
/// cycle cannot hang it.
pub fn stopped_ancestor(plan: &Plan, cache: &Cache, p: &Point) -> Option<(usize, String)> {
    let mut at = p.parent;
    for _ in 0..plan.points.len() {
        let a = plan.points.get(at?)?;
        if let Some(e) = engine_stop(cache, a) {
            return Some((a.index, e));
        }
        at = a.parent;
    }
    None
}
