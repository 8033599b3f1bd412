//! The study's points: the cartesian product of the `[grid]` axes (first axis slowest), excluded
//! points removed, then the `include` points; duplicates dropped (docs/manifest.md, "Grid").
//!
//! A grid may hold up to `caps::POINTS` points, so they are not stored: [`Grid`] keeps the axes,
//! the sections each axis value gives alone and the list of product points an `exclude` leaves,
//! and builds any point on demand ([`Grid::point`]). Every point is still validated at parse.
//!
//! Duplicates, without a set of all points: each axis sets its own field, so two product points
//! are equal exactly when their values are equal axis by axis. Keeping each axis's first
//! occurrence of a value (same sections) therefore drops every product duplicate and keeps the
//! first one in plan order; an `include` point is compared with the one product point it could
//! equal and with the other includes.
use super::grid_spec::{Entry, GridSpec};
use super::located::Doc;
use super::schema::PointSections;
use super::validate::{located_sections, valid};
use super::{Axis, ManifestError, RawPoint};
use std::collections::HashSet;

/// Numeric-aware equality of TOML values (50 == 50.0).
pub fn values_eq(a: &toml::Value, b: &toml::Value) -> bool {
    match (a, b) {
        (toml::Value::Integer(x), toml::Value::Float(y))
        | (toml::Value::Float(y), toml::Value::Integer(x)) => (*x as f64) == *y,
        _ => a == b,
    }
}

/// Display a TOML value compactly (strings unquoted).
pub fn value_text(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Float(f) => format!("{f}"),
        other => other.to_string(),
    }
}

pub(crate) fn set_path(root: &mut toml::Table, path: &str, value: toml::Value) {
    let (sec, key) = path.split_once('.').expect("validated path");
    let entry = root
        .entry(sec.to_string())
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    if let toml::Value::Table(t) = entry {
        t.insert(key.to_string(), value);
    }
}

/// 128-bit digest of a point's sections (their Debug form prints every field, floats in shortest
/// round-trip form), for the duplicate checks.
fn digest(p: &PointSections) -> [u8; 16] {
    use sha2::Digest;
    let h = sha2::Sha256::digest(format!("{p:?}").as_bytes());
    let mut out = [0u8; 16];
    out.copy_from_slice(&h[..16]);
    out
}

/// Copy the field a dotted manifest path names from `src` to `dst`; `false` for a path not
/// listed here (the caller then takes the general TOML path, so a new key only loses speed).
pub(crate) fn copy_field(dst: &mut PointSections, src: &PointSections, path: &str) -> bool {
    macro_rules! copy {
        ($($name:literal => $sec:ident . $f:ident),* $(,)?) => {
            match path {
                $($name => dst.$sec.$f = src.$sec.$f.clone(),)*
                _ => return false,
            }
        };
    }
    copy!(
        "model.kn" => model.kn,
        "model.kt_over_kn" => model.kt_over_kn,
        "model.restitution" => model.restitution,
        "model.gamma_n" => model.gamma_n,
        "model.gamma_t" => model.gamma_t,
        "model.mu" => model.mu,
        "model.inertia_factor" => model.inertia_factor,
        "model.polydispersity" => model.polydispersity,
        "scene.theta_deg" => scene.theta_deg,
        "scene.H" => scene.h,
        "scene.L" => scene.l,
        "scene.bc" => scene.bc,
        "scene.seed" => scene.seed,
        "scene.start" => scene.start,
        "scene.bagnold_amplitude" => scene.bagnold_amplitude,
        "scene.continue_along" => scene.continue_along,
        "run.dt" => run.dt,
        "run.transient" => run.transient,
        "run.transient_max" => run.transient_max,
        "run.steady_window" => run.steady_window,
        "run.steady_check" => run.steady_check,
        "run.average" => run.average,
        "run.target" => run.target,
        "run.average_max" => run.average_max,
        "run.average_check" => run.average_check,
        "run.average_min" => run.average_min,
        "run.sample_dt" => run.sample_dt,
        "run.series_dt" => run.series_dt,
        "run.snapshot_dt" => run.snapshot_dt,
        "run.block" => run.block,
        "run.skin" => run.skin,
        "run.min_steps_per_collision" => run.min_steps_per_collision,
        "run.max_overlap" => run.max_overlap,
        "run.replicas" => run.replicas,
        "measure.dy_fine" => measure.dy_fine,
        "measure.dy" => measure.dy,
        "measure.bottom" => measure.bottom,
        "measure.bulk_from_base" => measure.bulk_from_base,
        "measure.bulk_from_surface" => measure.bulk_from_surface,
        "measure.psi6_crystal" => measure.psi6_crystal,
    );
    true
}

/// The expanded point set of a manifest, built on demand (see the module doc).
#[derive(Debug, Clone)]
pub struct Grid {
    file: String,
    /// The base sections as a raw table (the TOML path of a point) and deserialized.
    raw: toml::Table,
    base: PointSections,
    axes: Vec<Axis>,
    /// Per axis: the value indices kept (first occurrence of each distinct value), in order.
    distinct: Vec<Vec<usize>>,
    /// Per axis and value: the sections that value gives alone (base + it).
    single: Vec<Vec<PointSections>>,
    /// Every axis is a field [`copy_field`] knows (else points take the TOML path).
    fast: bool,
    /// Product indices (over the distinct values) of the points an exclude leaves; `None`: all.
    kept: Option<Vec<u32>>,
    n_product: usize,
    /// The include points kept (not excluded, not duplicates), in manifest order.
    includes: Vec<RawPoint>,
    /// Parent of each point (continuation); `None` when no point continues.
    parents: Option<Vec<Option<usize>>>,
    /// The duplicates dropped, one line each (a repeated axis value, an include equal to a
    /// product point or an earlier include), for `plan` and `run` to say so.
    dropped: Vec<String>,
}

/// Points validated per parallel block (bounded extra memory: one flag per point of a block).
const BLOCK: usize = 1 << 16;

impl Grid {
    /// Expand and validate every point of `spec` over the base `raw`/`base`.
    pub(super) fn expand(
        file: &str,
        doc: &Doc<'_>,
        raw: toml::Table,
        base: PointSections,
        spec: GridSpec,
        single: Vec<Vec<PointSections>>,
    ) -> Result<Grid, ManifestError> {
        let GridSpec {
            axes,
            excludes,
            includes,
        } = spec;
        let distinct = single
            .iter()
            .map(|per| {
                let mut seen = HashSet::new();
                (0..per.len())
                    .filter(|&j| seen.insert(digest(&per[j])))
                    .collect()
            })
            .collect::<Vec<Vec<usize>>>();
        let mut dropped = Vec::new();
        for (a, per) in axes.iter().zip(&distinct) {
            let kept: HashSet<usize> = per.iter().copied().collect();
            for j in (0..a.values.len()).filter(|j| !kept.contains(j)) {
                dropped.push(format!(
                    "grid \"{}\" value {} (line {}) repeats an earlier value",
                    a.path,
                    value_text(&a.values[j]),
                    a.lines.get(j).copied().unwrap_or(0)
                ));
            }
        }
        let fast = axes
            .iter()
            .all(|a| copy_field(&mut base.clone(), &base, &a.path));
        let n_product = distinct.iter().map(Vec::len).product::<usize>();
        let mut g = Grid {
            file: file.into(),
            raw,
            base,
            axes,
            distinct,
            single,
            fast,
            kept: None,
            n_product,
            includes: Vec::new(),
            parents: None,
            dropped,
        };
        let n_includes = includes.len();
        g.validate_product(doc, &excludes)?;
        g.add_includes(doc, &excludes, includes)?;
        if g.is_empty() {
            if let Some(&(_, _, line)) = excludes.first().and_then(|ex| ex.first()) {
                return Err(ManifestError::At {
                    file: file.into(),
                    line,
                    key: "grid.exclude".into(),
                    msg: format!(
                        "removes every point ({} of the product, {n_includes} included): the study \
                         must keep at least 1 point; narrow or remove the exclude",
                        g.n_product
                    ),
                });
            }
        }
        Ok(g)
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.n_kept() + self.includes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn n_kept(&self) -> usize {
        self.kept.as_ref().map_or(self.n_product, Vec::len)
    }

    /// Value index of every axis of product point `k` (mixed radix over the distinct values).
    fn decode(&self, mut k: usize) -> Vec<usize> {
        let mut idx = vec![0; self.axes.len()];
        for i in (0..self.axes.len()).rev() {
            let n = self.distinct[i].len();
            idx[i] = self.distinct[i][k % n];
            k /= n;
        }
        idx
    }

    fn excluded(&self, excludes: &[Entry], idx: &[usize]) -> bool {
        excludes.iter().any(|ex| {
            ex.iter().all(|(p, v, _)| {
                self.axes
                    .iter()
                    .position(|a| &a.path == p)
                    .is_some_and(|i| values_eq(&self.axes[i].values[idx[i]], v))
            })
        })
    }

    fn set_of(&self, idx: &[usize]) -> Entry {
        self.axes
            .iter()
            .zip(idx)
            .map(|(a, &j)| (a.path.clone(), a.values[j].clone(), a.lines[j]))
            .collect()
    }

    /// The sections of product point `idx`: the base with each axis's field copied from the
    /// sections its value gave alone (`None` when an axis is not a field [`copy_field`] knows).
    fn combine(&self, idx: &[usize]) -> Option<PointSections> {
        if !self.fast {
            return None;
        }
        let mut p = self.base.clone();
        for ((a, per), &j) in self.axes.iter().zip(&self.single).zip(idx) {
            copy_field(&mut p, &per[j], &a.path);
        }
        Some(p)
    }

    /// Validate every product point that no exclude removes, in parallel a block at a time; the
    /// first invalid one in plan order gives the located error.
    fn validate_product(&mut self, doc: &Doc<'_>, excludes: &[Entry]) -> Result<(), ManifestError> {
        use rayon::prelude::*;
        let mut kept: Vec<u32> = Vec::new();
        let mut any_excluded = false;
        let mut start = 0;
        while start < self.n_product {
            let end = self.n_product.min(start + BLOCK);
            // Per point: None = excluded; Some(ok).
            let flags: Vec<Option<bool>> = (start..end)
                .into_par_iter()
                .with_min_len(512)
                .map(|k| {
                    let idx = self.decode(k);
                    if self.excluded(excludes, &idx) {
                        return None;
                    }
                    Some(self.combine(&idx).is_some_and(|p| valid(&p)))
                })
                .collect();
            for (k, f) in (start..end).zip(flags) {
                match f {
                    None => any_excluded = true,
                    Some(ok) => {
                        if !ok {
                            // The TOML path: the located error (or, for a field `copy_field`
                            // does not know, the valid sections).
                            let set = self.set_of(&self.decode(k));
                            located_sections(&self.file, doc, &self.raw, &set)?;
                        }
                        kept.push(k as u32);
                    }
                }
            }
            start = end;
        }
        if any_excluded {
            self.kept = Some(kept);
        }
        Ok(())
    }

    /// Include points, then excluded points removed (an exclude wins over an include), then
    /// duplicates of a product point or of an earlier include dropped.
    fn add_includes(
        &mut self,
        doc: &Doc<'_>,
        excludes: &[Entry],
        includes: Vec<Entry>,
    ) -> Result<(), ManifestError> {
        // Base values of the axes, for include points that do not set every excluded axis.
        let base_value = toml::Value::try_from(&self.base).ok();
        let base_at = |path: &str| -> Option<toml::Value> {
            let (sec, key) = path.split_once('.')?;
            base_value.as_ref()?.get(sec)?.get(key).cloned()
        };
        // The earlier includes by their replica-blind digest: (1-based number, run.replicas).
        let mut seen_blind: std::collections::HashMap<[u8; 16], (usize, i64)> = Default::default();
        for (k, set) in includes.into_iter().enumerate() {
            let value_of = |p: &str| {
                set.iter()
                    .find(|(q, _, _)| q == p)
                    .map(|(_, v, _)| v.clone())
                    .or_else(|| base_at(p))
            };
            let is_excluded = excludes.iter().any(|ex| {
                ex.iter()
                    .all(|(p, v, _)| value_of(p).is_some_and(|cv| values_eq(&cv, v)))
            });
            if is_excluded {
                continue;
            }
            let sections = located_sections(&self.file, doc, &self.raw, &set)?;
            let line = set.first().map_or(0, |(_, _, l)| *l);
            // Equal but for `run.replicas` (not a coordinate) is one point listed twice, whose
            // replica 0 the outputs counted twice (probe of session 16): a point has one count.
            let mut blind = sections.clone();
            blind.run.replicas = self.base.run.replicas;
            let bd = digest(&blind);
            let earlier = seen_blind.get(&bd).copied();
            let exact = self.in_product(&sections, digest(&sections))
                || earlier.is_some_and(|(_, r)| r == sections.run.replicas);
            if exact {
                self.dropped.push(format!(
                    "grid include #{} (line {line}) equals a product point or an earlier include",
                    k + 1
                ));
                continue;
            }
            let twin = earlier.or(self
                .in_product(&blind, bd)
                .then_some((0, self.base.run.replicas)));
            if let Some((earlier, theirs)) = twin {
                let other = if earlier == 0 {
                    "a product point of the grid".to_string()
                } else {
                    format!("include #{earlier}")
                };
                return Err(ManifestError::At {
                    file: self.file.clone(),
                    line,
                    key: "grid.include".into(),
                    msg: format!(
                        "include #{} equals {other} except for run.replicas ({} against {theirs}): \
                         a point runs with one replica count. Set run.replicas in [run] for every \
                         point, or take the point out of the product (drop its value from an axis \
                         list) and give it as an include with its run.replicas",
                        k + 1,
                        sections.run.replicas
                    ),
                });
            }
            seen_blind.insert(bd, (k + 1, sections.run.replicas));
            self.includes.push(RawPoint {
                sections,
                set,
                parent: None,
            });
        }
        Ok(())
    }

    /// Whether `sections` (digest `d`) equal a kept product point: the one whose axis values
    /// are its own fields, if there is one.
    fn in_product(&self, sections: &PointSections, d: [u8; 16]) -> bool {
        let (mut idx, mut k) = (Vec::with_capacity(self.axes.len()), 0usize);
        for (i, a) in self.axes.iter().enumerate() {
            let mut own = self.base.clone();
            if !copy_field(&mut own, sections, &a.path) {
                return (0..self.n_kept()).any(|m| digest(&self.point(m).sections) == d);
            }
            let want = digest(&own);
            let Some(pos) = self.distinct[i]
                .iter()
                .position(|&j| digest(&self.single[i][j]) == want)
            else {
                return false;
            };
            idx.push(self.distinct[i][pos]);
            k = k * self.distinct[i].len() + pos;
        }
        let kept = match &self.kept {
            None => true,
            Some(list) => list.binary_search(&(k as u32)).is_ok(),
        };
        let product = || {
            self.combine(&idx)
                .unwrap_or_else(|| self.toml_sections(&self.set_of(&idx)))
        };
        kept && digest(&product()) == d
    }

    /// A validated point's sections by the TOML path.
    fn toml_sections(&self, set: &Entry) -> PointSections {
        let mut root = self.raw.clone();
        for (p, v, _) in set {
            set_path(&mut root, p, v.clone());
        }
        toml::Value::Table(root)
            .try_into()
            .expect("a point validated when the manifest was parsed")
    }

    /// Point `m` in plan order (`m < len()`).
    pub fn point(&self, m: usize) -> RawPoint {
        let n_kept = self.n_kept();
        let parent = self.parents.as_ref().and_then(|p| p[m]);
        if m >= n_kept {
            let mut p = self.includes[m - n_kept].clone();
            p.parent = parent;
            return p;
        }
        let k = self.kept.as_ref().map_or(m, |l| l[m] as usize);
        let idx = self.decode(k);
        let set = self.set_of(&idx);
        let sections = self
            .combine(&idx)
            .unwrap_or_else(|| self.toml_sections(&set));
        RawPoint {
            sections,
            set,
            parent,
        }
    }

    /// The duplicates dropped from the grid, one line each.
    pub fn dropped(&self) -> &[String] {
        &self.dropped
    }

    /// The grid axes as written.
    pub fn axes(&self) -> &[Axis] {
        &self.axes
    }

    /// Whether some point may continue from another (then the parents are resolved over all
    /// points): the base, an axis value or an include sets a continuation key.
    pub(super) fn may_continue(&self) -> bool {
        let continues = |s: &PointSections| {
            let s = &s.scene;
            s.start == super::Start::Continue || s.parent.is_some() || s.continue_along.is_some()
        };
        continues(&self.base)
            || self.single.iter().flatten().any(continues)
            || self.includes.iter().any(|p| continues(&p.sections))
    }

    pub(super) fn set_parents(&mut self, parents: Vec<Option<usize>>) {
        self.parents = parents.iter().any(Option::is_some).then_some(parents);
    }

    /// `run.replicas` of every product point when it is one value (no axis over it).
    pub fn product_replicas(&self) -> Option<i64> {
        (!self.axes.iter().any(|a| a.path == "run.replicas")).then_some(self.base.run.replicas)
    }

    /// The include points kept, in plan order after the product.
    pub fn includes(&self) -> &[RawPoint] {
        &self.includes
    }

    /// Whether any point has a parent.
    pub fn has_parents(&self) -> bool {
        self.parents.is_some()
    }
}
