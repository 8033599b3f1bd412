//! The cost of a study's missing work: particle-steps of the simulations that must run, and their
//! CPU and wall time at the throughput measured from the cache's own runs, or an assumed one.
use super::plan::Plan;
use super::status::{plan_status, PointStatus, Status};
use crate::cache::{Cache, Stage};
use std::collections::HashSet;

/// Throughput assumed for cost estimates when the cache holds no measured run [particle-steps/s
/// per job]. Whole runs (sampling, series and snapshots included) with 2 jobs on 2 cores reached
/// 1.0–1.25e8 per job on the 3.x GHz Xeon of the first measurements, but 1.4–6.6e7 on the 2 GHz
/// EPYC machines of December 2026 (2026-12-23, with builds beside them: transient study
/// 2.6–5.2e7, convergence 3.1–5.7e7, thin BC2 layers 1.4–6.6e7; each run's "simulated … in"
/// log line). 3e7 is taken, so that on the slower machines an estimate is near or long; where
/// the cache has runs, their measured rate replaces it.
pub const ASSUMED_THROUGHPUT: f64 = 3.0e7;

/// Measured throughput [particle-steps/s per thread] from cached simulations, if any.
pub fn measured_throughput(cache: &Cache) -> Option<f64> {
    let (mut ps, mut w) = (0.0, 0.0);
    for e in cache.entries() {
        if let (Stage::Sim, Some(m)) = (e.stage, e.meta) {
            if let Some(p) = computed_particle_steps(&m.info) {
                ps += p;
                w += m.wall_s;
            }
        }
    }
    (w > 0.0 && ps > 0.0).then(|| ps / w)
}

/// The particle-steps a simulation entry's wall time paid for (its `meta.json` `info`): its
/// `particle_steps` less the steps of the cached run it extended (`extended_from.steps`: an
/// extension's step counter runs on from them). A +0 τ extension of a 9500 τ run took 1 s and
/// counted as 9.1e10 particle-steps/s, overrating the cache's throughput by ≈ 10 % (2026-12-24).
pub fn computed_particle_steps(info: &serde_json::Value) -> Option<f64> {
    let ps = info.get("particle_steps")?.as_f64()?;
    let steps = info.get("steps").and_then(|v| v.as_u64()).unwrap_or(0);
    let origin = origin_steps(info);
    if steps == 0 {
        return Some(ps);
    }
    Some(ps * (steps - origin.min(steps)) as f64 / steps as f64)
}

/// The step a run's counter started from, from a record holding `extended_from` (an entry's
/// `info`, a checkpoint header's `origin`): the extended run's `steps`, else 0. A continuation
/// (`continued_from`) counts its own steps from 0, whatever its parent's: subtracting the
/// parent's steps recorded every continued run at 0 particle-steps/s and cut the cache's
/// throughput 5× (probe of session 16).
pub fn origin_steps(record: &serde_json::Value) -> u64 {
    record
        .get("extended_from")
        .and_then(|e| e.get("steps")?.as_u64())
        .unwrap_or(0)
}

/// The throughput of the cache's runs, or [`ASSUMED_THROUGHPUT`] when it has none.
pub fn throughput(cache: &Cache) -> f64 {
    measured_throughput(cache).unwrap_or(ASSUMED_THROUGHPUT)
}

/// Missing simulation work of a study (or of the selected points).
#[derive(Debug, Clone)]
pub struct TodoCost {
    /// Distinct simulations that must run.
    pub n_todo: usize,
    /// Sum of their particle-step bounds.
    pub particle_steps: f64,
    /// The largest bound of one of them.
    pub longest: f64,
    pub cpu_hours: f64,
    /// [particle-steps/s per job]
    pub throughput: f64,
    /// The same per wave of a study whose points continue from each other (`granstudy run`
    /// finishes wave k, the points k steps down their chains, before it starts wave k + 1);
    /// empty: one wave, the totals above.
    pub waves: Vec<WaveCost>,
    /// Where the throughput comes from (measured from the cached runs' wall time, or "assumed; no
    /// run cached yet").
    pub source: &'static str,
}

/// The simulations of one wave that must run.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WaveCost {
    pub n_todo: usize,
    pub particle_steps: f64,
    pub longest: f64,
}

impl WaveCost {
    fn wall_ps(&self, jobs: usize) -> f64 {
        let par = jobs.min(self.n_todo.max(1)) as f64;
        (self.particle_steps / par).max(self.longest)
    }
}

impl TodoCost {
    /// Wall time [s] on `jobs` workers taking the runs longest first: per wave at least its
    /// longest run, and the waves one after the other (a chain of k points takes at least k run
    /// times; before, a chain counted as if its points ran side by side).
    pub fn wall_s(&self, jobs: usize) -> f64 {
        let one = [WaveCost {
            n_todo: self.n_todo,
            particle_steps: self.particle_steps,
            longest: self.longest,
        }];
        let waves = if self.waves.is_empty() {
            &one[..]
        } else {
            &self.waves
        };
        waves.iter().map(|w| w.wall_ps(jobs)).sum::<f64>() / self.throughput
    }

    /// With the per-wave costs of a study whose points continue from each other.
    pub fn with_waves(mut self, waves: Vec<WaveCost>) -> Self {
        self.waves = waves;
        self
    }
}

/// Particle-steps of each point's chain that a run of that point alone (`--point`, a Slurm
/// array task) computes: the point and every ancestor that must run, each bound from `st`.
pub fn chain_particle_steps(plan: &Plan, st: &[PointStatus]) -> Vec<f64> {
    let own: Vec<f64> = st
        .iter()
        .map(|s| match s.status {
            Status::MustRun(_) | Status::ProfileOnly(_) => s.particle_steps,
            _ => 0.0,
        })
        .collect();
    (0..st.len())
        .map(|i| {
            let mut sum = own.get(i).copied().unwrap_or(0.0);
            let mut at = plan.points.get(i).and_then(|p| p.parent);
            for _ in 0..plan.points.len() {
                let Some(j) = at else { break };
                sum += own.get(j).copied().unwrap_or(0.0);
                at = plan.points.get(j).and_then(|p| p.parent);
            }
            sum
        })
        .collect()
}

/// [`todo_cost_of`] the plan's current status.
pub fn todo_cost(plan: &Plan, cache: &Cache, selected: Option<&[usize]>) -> TodoCost {
    todo_cost_of(&plan_status(plan, cache), cache, selected)
}

/// Sum of the particle-step bounds of the simulations that must run (each distinct simulation
/// once), at the measured throughput of the cache or [`ASSUMED_THROUGHPUT`].
pub fn todo_cost_of(st: &[PointStatus], cache: &Cache, selected: Option<&[usize]>) -> TodoCost {
    let sel: Option<HashSet<usize>> = selected.map(|s| s.iter().copied().collect());
    let mut keys = HashSet::new();
    let (mut n_todo, mut ps, mut longest) = (0, 0.0, 0.0f64);
    for s in st {
        if sel.as_ref().is_some_and(|x| !x.contains(&s.index)) {
            continue;
        }
        if matches!(s.status, Status::MustRun(_)) && keys.insert(s.sim_key.as_str()) {
            n_todo += 1;
            ps += s.particle_steps;
            longest = longest.max(s.particle_steps);
        }
    }
    TodoCost::new(n_todo, ps, longest, cache)
}

impl TodoCost {
    /// `n_todo` simulations of `particle_steps` in all (the largest `longest`) at the measured
    /// throughput of the cache or [`ASSUMED_THROUGHPUT`].
    pub fn new(n_todo: usize, particle_steps: f64, longest: f64, cache: &Cache) -> TodoCost {
        let (throughput, source) = match measured_throughput(cache) {
            // Wall time, not CPU time: runs that shared their core (a busy machine) make the
            // estimate long by the same factor (probe of session 17); said where it is printed.
            Some(t) => (
                t,
                "measured from the wall time of cached runs: runs slowed by a busy machine make it long",
            ),
            None => (ASSUMED_THROUGHPUT, "assumed; no run cached yet"),
        };
        TodoCost {
            n_todo,
            particle_steps,
            longest,
            cpu_hours: particle_steps / throughput / 3600.0,
            throughput,
            source,
            waves: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn st(index: usize, key: &str, status: Status, ps: f64) -> PointStatus {
        PointStatus {
            index,
            label: format!("p{index}"),
            sim_key: key.into(),
            status,
            particle_steps: ps,
        }
    }

    /// An entry that extended a cached run paid only for the steps past it; a continuation,
    /// whose counter starts at 0, and an entry without an origin for all of theirs.
    #[test]
    fn only_the_steps_an_entry_computed_count_for_its_throughput() {
        let info = |origin: Option<(&str, u64)>| {
            let mut v = serde_json::json!({"particle_steps": 9.5e10, "steps": 95_000_000u64});
            if let Some((k, s)) = origin {
                v[k] = serde_json::json!({ "steps": s });
            }
            v
        };
        assert_eq!(computed_particle_steps(&info(None)), Some(9.5e10));
        assert_eq!(
            computed_particle_steps(&info(Some(("extended_from", 95_000_000)))),
            Some(0.0)
        );
        assert_eq!(
            computed_particle_steps(&info(Some(("continued_from", 95_000_000)))),
            Some(9.5e10)
        );
        assert_eq!(computed_particle_steps(&serde_json::json!({})), None);
    }

    #[test]
    fn one_simulation_counts_once_and_the_wall_time_is_at_least_the_longest() {
        let d = tempfile::tempdir().unwrap();
        let cache = Cache::new(d.path());
        let must = || Status::MustRun("new point".into());
        let points = [
            st(0, "a", must(), 4e8),
            // Differs from point 0 only in [measure] settings: the same simulation.
            st(1, "a", must(), 4e8),
            st(2, "b", must(), 1e8),
            st(3, "c", Status::Cached, 9e8),
            st(4, "d", Status::ProfileOnly("never profiled".into()), 9e8),
        ];
        let c = todo_cost_of(&points, &cache, None);
        assert_eq!((c.n_todo, c.particle_steps, c.longest), (2, 5e8, 4e8));
        assert_eq!(c.source, "assumed; no run cached yet");
        assert_eq!(c.throughput, ASSUMED_THROUGHPUT);
        assert_eq!(c.cpu_hours, 5e8 / ASSUMED_THROUGHPUT / 3600.0);
        // Two jobs: 2.5e8 each, but the 4e8 run alone is longer.
        assert_eq!(c.wall_s(2), 4e8 / ASSUMED_THROUGHPUT);
        assert_eq!(c.wall_s(1), 5e8 / ASSUMED_THROUGHPUT);
        let sel = todo_cost_of(&points, &cache, Some(&[2, 3]));
        assert_eq!((sel.n_todo, sel.particle_steps), (1, 1e8));
    }
}
