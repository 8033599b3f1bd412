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

impl ChainStop {
    /// The point the stop comes from: the refusing parent or the stopped ancestor.
    pub fn point(&self) -> usize {
        match self {
            ChainStop::Refused { parent, .. } => *parent,
            ChainStop::Ancestor { ancestor, .. } => *ancestor,
        }
    }

    /// The stop in words, `label` being that of [`Self::point`]: one wording for `plan`, `run`
    /// and the report.
    pub fn text(&self, label: &str) -> String {
        match self {
            ChainStop::Refused { parent, reason } => {
                format!("it cannot continue from point {parent} ({label}): {reason}")
            }
            ChainStop::Ancestor { ancestor, error } => {
                format!(
                    "it continues from point {ancestor} ({label}), which has no result: {error}"
                )
            }
        }
    }

    /// [`Self::text`] with the label from the plan.
    pub fn describe(&self, plan: &Plan) -> String {
        self.text(&plan.points[self.point()].label())
    }
}

/// The chain stops of a plan's points against a cache, each verdict computed once per point (a
/// refusal restores the parent's end state: costly, and shared by every point below it).
pub struct ChainStops<'a> {
    plan: &'a Plan,
    cache: &'a Cache,
    /// Per point: its simulation entry is complete (it has its result, whatever is above it).
    complete: HashMap<usize, bool>,
    /// Per point: its computed parent and why its end state cannot be continued, and whether
    /// that is damage of the parent's entry rather than its physics.
    refused: HashMap<usize, Option<(usize, String, bool)>>,
    /// Per point: [`Self::of`].
    of: HashMap<usize, Option<ChainStop>>,
    /// The cache's simulation entries, read once when an error-targeted point asks.
    sim_entries: Option<Vec<(String, crate::cache::Meta)>>,
}

impl<'a> ChainStops<'a> {
    pub fn new(plan: &'a Plan, cache: &'a Cache) -> Self {
        ChainStops {
            plan,
            cache,
            complete: HashMap::new(),
            refused: HashMap::new(),
            of: HashMap::new(),
            sim_entries: None,
        }
    }

    fn complete(&mut self, p: &Point) -> bool {
        if let Some(&c) = self.complete.get(&p.index) {
            return c;
        }
        let key = super::keys::sim_key(&p.spec);
        let c = matches!(self.cache.lookup(Stage::Sim, &key), Lookup::Complete(_));
        self.complete.insert(p.index, c);
        c
    }

    /// Whether the runner would start `p` without its parent's end state: from its own
    /// checkpoint, or extending a cached run of its family (`runner::sim_stage`).
    fn starts_without_parent(&mut self, p: &Point) -> bool {
        let key = super::keys::sim_key(&p.spec);
        if super::checkpoint::path(self.cache, &key).exists() {
            return true;
        }
        if p.spec.run.target.is_none() {
            return false;
        }
        let entries = self
            .sim_entries
            .get_or_insert_with(|| super::targets::sim_entries(self.cache));
        !super::targets::extension_sources(&p.spec, &key, entries).is_empty()
    }

    /// `p`'s computed parent and why `p` cannot continue from its end state (and whether the
    /// parent's entry is damaged); `None` when `p` has no parent, the parent is not computed,
    /// or its state is fine.
    fn refusal(&mut self, p: &Point) -> Option<(usize, String, bool)> {
        if let Some(r) = self.refused.get(&p.index) {
            return r.clone();
        }
        let q = p.parent.and_then(|j| self.plan.points.get(j));
        let r = match q {
            Some(q) if self.complete(q) => match continuation::parent_state(self.cache, p, q) {
                Err(r) => Some((q.index, r.reason, r.corrupt)),
                Ok(_) => None,
            },
            _ => None,
        };
        self.refused.insert(p.index, r.clone());
        r
    }

    /// Why `p` cannot start, if its chain makes it impossible: `p` itself is refused by its
    /// computed parent, or the first point up its chain without a result that never gets one
    /// (engine stop or refusal). `None` when `p` has its simulation, starts without its parent
    /// (checkpoint, extension) or its chain may still run; the walk ends at the first computed
    /// ancestor, as the runner only ever looks at the parent. Memoised, so a chain of n points
    /// costs n verdicts; a cycle (refused by the plan) ends as `None`.
    pub fn of(&mut self, p: &Point) -> Option<ChainStop> {
        if let Some(v) = self.of.get(&p.index) {
            return v.clone();
        }
        self.of.insert(p.index, None);
        let v = self.of_uncached(p);
        self.of.insert(p.index, v.clone());
        v
    }

    fn of_uncached(&mut self, p: &Point) -> Option<ChainStop> {
        if self.complete(p) || self.starts_without_parent(p) {
            return None;
        }
        if let Some((parent, reason, false)) = self.refusal(p) {
            return Some(ChainStop::Refused { parent, reason });
        }
        let a = self.plan.points.get(p.parent?)?;
        if self.complete(a) {
            return None;
        }
        if let Some(e) = engine_stop(self.cache, a) {
            return Some(ChainStop::Ancestor {
                ancestor: a.index,
                error: format!("the engine stopped it: {e}"),
            });
        }
        match self.of(a)? {
            ChainStop::Refused { parent: q, reason } => Some(ChainStop::Ancestor {
                ancestor: a.index,
                error: format!(
                    "it cannot continue from point {q} ({}): {reason}",
                    self.plan.points[q].label()
                ),
            }),
            up @ ChainStop::Ancestor { .. } => Some(up),
        }
    }

    /// `p`'s computed parent and the damage of its entry that keeps `p` from starting
    /// (recomputing the parent mends it); `None` when `p` has its simulation or starts without
    /// its parent.
    pub fn damaged(&mut self, p: &Point) -> Option<(usize, String)> {
        if self.complete(p) || self.starts_without_parent(p) {
            return None;
        }
        match self.refusal(p)? {
            (parent, reason, true) => Some((parent, reason)),
            _ => None,
        }
    }
}
