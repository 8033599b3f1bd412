//! `granstudy plan` of a study of any size: the points are resolved, keyed and looked up in the
//! cache a block at a time, so a grid of a million points takes seconds and memory for one block
//! (plus 16 bytes per simulation to run, to count each shared simulation once); the listed
//! points are handed out as they are classified, not kept.
use super::manifest::Manifest;
use super::plan::{Plan, PointSource};
use super::status::{points_status, PointStatus, Status, StatusIndex};
use crate::cache::Cache;
use std::collections::{HashMap, HashSet};

/// Points resolved at once.
pub const BLOCK: usize = 4096;

/// What `granstudy plan` prints: the first points, the counts by status and the missing work.
#[derive(Debug, Clone, Default)]
pub struct PlanSummary {
    /// Points of the study (replicas included).
    pub n_points: usize,
    /// The first points asked for ([`summarize`]; empty from [`summarize_with`]), each with the
    /// earlier point whose simulation it shares (a point that must run but differs from that one
    /// only in profile settings).
    pub listed: Vec<(PointStatus, Option<usize>)>,
    /// Points listed.
    pub n_listed: usize,
    pub n_cached: usize,
    pub n_running: usize,
    pub n_stopped: usize,
    pub n_profile: usize,
    /// Distinct simulations that must run, their particle-step bounds summed, and the largest.
    pub n_todo: usize,
    pub particle_steps: f64,
    pub longest: f64,
    /// The same per wave of continuation (empty: the points do not continue from each other,
    /// one wave); see [`super::cost::TodoCost::waves`].
    pub waves: Vec<super::cost::WaveCost>,
    /// Most points held resolved at once: one block, or every point when the study's points
    /// depend on each other (continuation, replica counts along an axis).
    pub peak_points: usize,
}

impl PlanSummary {
    /// Classify one block of statuses (in plan order) into the summary, handing the points to
    /// list to `list`.
    fn add(
        &mut self,
        st: Vec<PointStatus>,
        limit: usize,
        todo: &mut HashSet<u128>,
        first_listed: &mut HashMap<u128, usize>,
        depths: Option<&[usize]>,
        list: &mut dyn FnMut(usize, &PointStatus, Option<usize>),
    ) {
        for s in st {
            let show = s.index < limit;
            let mut shares = None;
            match &s.status {
                Status::MustRun(_) => {
                    let bits = key_bits(&s.sim_key);
                    if !todo.insert(bits) {
                        if show {
                            shares = first_listed.get(&bits).copied();
                            self.n_listed += 1;
                            list(self.n_points, &s, shares);
                        }
                        continue;
                    }
                    if show {
                        first_listed.insert(bits, s.index);
                    }
                    self.n_todo += 1;
                    self.particle_steps += s.particle_steps;
                    self.longest = self.longest.max(s.particle_steps);
                    if let Some(d) = depths.and_then(|d| d.get(s.index)) {
                        if self.waves.len() <= *d {
                            self.waves.resize(d + 1, Default::default());
                        }
                        let w = &mut self.waves[*d];
                        w.n_todo += 1;
                        w.particle_steps += s.particle_steps;
                        w.longest = w.longest.max(s.particle_steps);
                    }
                }
                Status::Cached => self.n_cached += 1,
                Status::Running => self.n_running += 1,
                Status::Stopped(_) => self.n_stopped += 1,
                Status::ProfileOnly(_) => self.n_profile += 1,
            }
            if show {
                self.n_listed += 1;
                list(self.n_points, &s, shares);
            }
        }
    }
}

/// First 128 bits of a hex key (a set of these counts each distinct simulation once).
fn key_bits(key: &str) -> u128 {
    key.get(..32)
        .and_then(|h| u128::from_str_radix(h, 16).ok())
        .unwrap_or_else(|| {
            use sha2::Digest;
            let h = sha2::Sha256::digest(key.as_bytes());
            u128::from_be_bytes(h[..16].try_into().expect("16 bytes"))
        })
}

/// Summarize the plan of `manifest` against `cache`, listing the first `limit` points, resolving
/// at most `block` points at a time when the points are independent.
pub fn summarize(manifest: Manifest, cache: &Cache, limit: usize, block: usize) -> PlanSummary {
    let mut listed = Vec::new();
    let mut sum = summarize_with(manifest, cache, limit, block, &mut |_, s, shares| {
        listed.push((s.clone(), shares))
    });
    sum.listed = listed;
    sum
}

/// [`summarize`], handing each listed point to `list(n_points, status, shares)` as soon as it is
/// classified instead of keeping it (so `--all` streams a million lines).
pub fn summarize_with(
    manifest: Manifest,
    cache: &Cache,
    limit: usize,
    block: usize,
    list: &mut dyn FnMut(usize, &PointStatus, Option<usize>),
) -> PlanSummary {
    let index = StatusIndex::read(cache);
    let block = block.max(1);
    let mut sum = PlanSummary::default();
    let (mut todo, mut first_listed) = (HashSet::new(), HashMap::new());
    if let Some(src) = PointSource::new(&manifest) {
        use rayon::prelude::*;
        sum.n_points = src.len();
        let mut start = 0;
        while start < src.len() {
            let end = src.len().min(start + block);
            let points: Vec<_> = (start..end)
                .into_par_iter()
                .with_min_len(64)
                .map(|i| src.point(i))
                .collect();
            sum.peak_points = sum.peak_points.max(points.len());
            let st = points_status(&points, cache, &index);
            drop(points);
            sum.add(st, limit, &mut todo, &mut first_listed, None, list);
            start = end;
        }
        return sum;
    }
    let plan = Plan::from_manifest(manifest);
    sum.n_points = plan.points.len();
    sum.peak_points = plan.points.len();
    let depths = super::continuation::depths(&plan);
    // One set of chain verdicts for every block: a chain crosses blocks.
    let mut chain = super::stops::ChainStops::new(&plan, cache);
    for chunk in plan.points.chunks(block) {
        let mut st = points_status(chunk, cache, &index);
        super::status::stopped_by_ancestor(&plan, &mut chain, &mut st);
        sum.add(st, limit, &mut todo, &mut first_listed, Some(&depths), list);
    }
    sum
}
