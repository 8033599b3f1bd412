//! Recorded stops: a stage's `<key>.failed.json` counts while no complete entry exists beside it
//! (a record beside a complete entry is stale). One rule for the runner (not re-run), the outputs
//! (named as a stop) and `granstudy plan` (stopped, no cost). Likewise for a point that cannot
//! start because of its continuation chain ([`ChainStops`]).
use super::continuation;
use super::plan::{Plan, Point};
use crate::cache::{Cache, Lookup, Stage};
use std::collections::HashMap;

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

/// Why a point that continues from another cannot start, on this run or any re-run.
#[derive(Debug, Clone, PartialEq)]
pub enum ChainStop {
    /// Its parent is computed, but the parent's end state cannot be continued (crystallised, at
    /// rest, a sliding plug, accelerating): [`continuation::parent_state`].
    Refused { parent: usize, reason: String },
    /// A point up its chain has no result and never will: the engine stopped it, or it was
    /// refused in turn. `error` says which ("the engine stopped it: …").
    Ancestor { ancestor: usize, error: String },
}

/// The chain stops of a plan's points against a cache, each point's verdict computed once (a
/// refusal restores the parent's end state: costly, and shared by every point below it).
pub struct ChainStops<'a> {
    plan: &'a Plan,
    cache: &'a Cache,
    refused: HashMap<usize, Option<(usize, String)>>,
}

impl<'a> ChainStops<'a> {
    pub fn new(plan: &'a Plan, cache: &'a Cache) -> Self {
        ChainStops {
            plan,
            cache,
            refused: HashMap::new(),
        }
    }

    /// `p`'s computed parent and why `p` cannot continue from its end state; `None` when `p`
    /// has no parent, the parent is not (validly) computed, or its state is fine. A corrupt
    /// parent entry is not a refusal: recomputing the parent mends it.
    fn refusal(&mut self, p: &Point) -> Option<(usize, String)> {
        if let Some(r) = self.refused.get(&p.index) {
            return r.clone();
        }
        let r = p
            .parent
            .and_then(|j| self.plan.points.get(j))
            .and_then(|q| {
                let qk = super::keys::sim_key(&q.spec);
                if !matches!(self.cache.lookup(Stage::Sim, &qk), Lookup::Complete(_)) {
                    return None;
                }
                match continuation::parent_state(self.cache, p, q) {
                    Err(r) if !r.corrupt => Some((q.index, r.reason)),
                    _ => None,
                }
            });
        self.refused.insert(p.index, r.clone());
        r
    }

    /// Why `p` cannot start, if a point of its chain makes it impossible: `p` itself is
    /// refused by its computed parent, or the first point up its chain that has no result and
    /// never will (engine stop or refusal). At most one step per point of the plan, so a cycle
    /// cannot hang it.
    pub fn of(&mut self, p: &Point) -> Option<ChainStop> {
        if let Some((parent, reason)) = self.refusal(p) {
            return Some(ChainStop::Refused { parent, reason });
        }
        let mut at = p.parent;
        for _ in 0..self.plan.points.len() {
            let a = self.plan.points.get(at?)?;
            if let Some(e) = engine_stop(self.cache, a) {
                return Some(ChainStop::Ancestor {
                    ancestor: a.index,
                    error: format!("the engine stopped it: {e}"),
                });
            }
            if let Some((q, reason)) = self.refusal(a) {
                return Some(ChainStop::Ancestor {
                    ancestor: a.index,
                    error: format!(
                        "it cannot continue from point {q} ({}): {reason}",
                        self.plan.points[q].label()
                    ),
                });
            }
            at = a.parent;
        }
        None
    }
}
