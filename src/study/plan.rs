//! The plan: every grid point resolved into a [`RunSpec`] that alone determines its run.
//!
//! A RunSpec has every default filled in and both damping forms stored (γ_n and the disk–disk
//! restitution e_p it gives), so its canonical JSON (sorted keys, shortest round-trip floats, see
//! [`canonical_json`]) is a faithful cache key input.
use super::manifest::{
    Average, Manifest, ManifestError, PointSections, RawPoint, RunSection, Start, Transient,
};
use crate::dem::{BaseKind, ContactLaw};
use serde::{Deserialize, Serialize};

// The spec types declare their fields in the byte order of their JSON names (`H`, `L` first),
// so serde writes them sorted: the canonical JSON of a spec is then written directly
// ([`RunSpec::json`]), without the sorted copy [`canonical_json`] makes. A test checks the two
// agree for every spec shape.

/// Resolved contact model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelSpec {
    /// γ_n [τ⁻¹] (given, or from `restitution` with m_eff = m/2).
    pub gamma_n: f64,
    pub gamma_t: f64,
    pub inertia_factor: f64,
    pub kn: f64,
    /// k_t = kt_over_kn · k_n.
    pub kt: f64,
    pub kt_over_kn: f64,
    pub mu: f64,
    pub polydispersity: f64,
    /// Disk–disk normal restitution e_p (given, or from γ_n).
    pub restitution: f64,
}

/// Resolved scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneSpec {
    #[serde(rename = "H")]
    pub h: f64,
    #[serde(rename = "L")]
    pub l: f64,
    /// Bagnold coefficient A (0 for a random start); for `auto`, the predicted coefficient
    /// (docs/starts.md).
    pub bagnold_amplitude: f64,
    /// `auto`: the predicted base slip u_b [σ/τ] (0 otherwise).
    #[serde(default)]
    pub bagnold_base_slip: f64,
    /// The surface speed of that start: A·H^{3/2}, or for `auto` the predicted c·H_s^{3/2}.
    pub bagnold_surface_speed: f64,
    pub bc: BaseKind,
    /// `continue`: the simulation key of the parent whose end state this run starts from (part
    /// of this spec, so of its key: a changed parent changes the child; docs/starts.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parent_key: Option<String>,
    pub seed: u64,
    pub start: Start,
    pub theta_deg: f64,
}

/// Resolved run controls (see docs/manifest.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunControls {
    /// Fixed averaging time [τ] or `"auto"` (error targets; then `average_check`, `average_max`
    /// and `target` are set, and are absent from the JSON of a fixed-average spec, whose key
    /// they do not change).
    pub average: Average,
    /// `"auto"`: interval between error checks [τ].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub average_check: Option<f64>,
    /// `"auto"`: cap of the averaging time [τ].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub average_max: Option<f64>,
    /// `"auto"`: floor of the averaging time [τ] (no check before it counts as met); absent
    /// when not set, so the keys of specs without it are unchanged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub average_min: Option<f64>,
    pub block: f64,
    pub dt: f64,
    pub max_overlap: f64,
    pub min_steps_per_collision: f64,
    pub sample_dt: f64,
    pub series_dt: f64,
    pub skin: f64,
    pub snapshot_dt: f64,
    pub steady_check: f64,
    pub steady_window: f64,
    /// `"auto"`: quantity → error target (absolute or relative: `study::averaging::QUANTITIES`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<std::collections::BTreeMap<String, f64>>,
    pub transient: Transient,
    pub transient_max: f64,
}

impl RunControls {
    /// Longest averaging time [τ]: the fixed length, or the cap of an `"auto"` averaging.
    pub fn average_bound(&self) -> f64 {
        match self.average {
            Average::Fixed(a) => a,
            Average::Auto => self.average_max.unwrap_or(f64::NAN),
        }
    }
}

/// Resolved measurement settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeasureSpec {
    pub bottom: f64,
    pub bulk_from_base: f64,
    pub bulk_from_surface: f64,
    pub dy: f64,
    pub dy_fine: f64,
    pub psi6_crystal: f64,
}

/// Everything that determines one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    pub measure: MeasureSpec,
    pub model: ModelSpec,
    pub run: RunControls,
    pub scene: SceneSpec,
}

/// Serialize with sorted object keys and serde_json's shortest round-trip float formatting.
pub fn canonical_json<T: Serialize>(v: &T) -> String {
    fn sort(v: serde_json::Value) -> serde_json::Value {
        match v {
            serde_json::Value::Object(m) => {
                let mut entries: Vec<_> = m.into_iter().collect();
                entries.sort_by(|a, b| a.0.cmp(&b.0));
                serde_json::Value::Object(entries.into_iter().map(|(k, v)| (k, sort(v))).collect())
            }
            serde_json::Value::Array(a) => {
                serde_json::Value::Array(a.into_iter().map(sort).collect())
            }
            other => other,
        }
    }
    let v = serde_json::to_value(v).expect("specs serialize");
    // serde_json's map is ordered by key unless its `preserve_order` feature is on: then only
    // is the re-sort (a full copy) needed.
    static SORTED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let sorted = *SORTED.get_or_init(|| {
        let mut m = serde_json::Map::new();
        m.insert("b".into(), serde_json::Value::Null);
        m.insert("a".into(), serde_json::Value::Null);
        m.keys().next().map(String::as_str) == Some("a")
    });
    let v = if sorted { v } else { sort(v) };
    serde_json::to_string(&v).expect("json")
}

/// [`canonical_json`] of a value whose structs declare their fields in key order (the spec
/// types): serde's own order is then the sorted one.
fn key_ordered_json<T: Serialize>(v: &T) -> String {
    serde_json::to_string(v).expect("specs serialize")
}

impl RunSpec {
    /// Resolve validated manifest sections (ranges were checked by the manifest).
    pub fn resolve(p: &PointSections) -> RunSpec {
        let m = &p.model;
        let m_eff = 0.5; // two unit-mass disks
        let (gamma_n, restitution) = match (m.restitution, m.gamma_n) {
            (_, Some(g)) => {
                let law = ContactLaw {
                    kn: m.kn,
                    kt: 0.0,
                    gamma_n: g,
                    gamma_t: 0.0,
                    mu: 0.0,
                };
                (g, law.restitution(m_eff))
            }
            (e, None) => {
                let e = e.unwrap_or(0.92);
                (ContactLaw::gamma_n_for_restitution(e, m.kn, m_eff), e)
            }
        };
        let s = &p.scene;
        let (amp, surface_speed, slip) = match s.start {
            Start::Bagnold => (
                s.bagnold_amplitude,
                s.bagnold_amplitude * s.h.powf(1.5),
                0.0,
            ),
            Start::Random => (0.0, 0.0, 0.0),
            // `continue` is resolved as `auto` here: a point without a parent starts so, and
            // `continuation::link_keys` turns a child's spec into a continuation.
            Start::Auto | Start::Continue => {
                let f = crate::dem::start::MEASURED_RHEOLOGY.predict(
                    s.theta_deg,
                    s.h,
                    restitution,
                    m.mu,
                    s.bc,
                );
                (f.coefficient, f.surface_speed, f.base_slip)
            }
        };
        let r = &p.run;
        let ms = &p.measure;
        RunSpec {
            model: ModelSpec {
                kn: m.kn,
                kt_over_kn: m.kt_over_kn,
                kt: m.kt_over_kn * m.kn,
                gamma_n,
                restitution,
                gamma_t: m.gamma_t,
                mu: m.mu,
                inertia_factor: m.inertia_factor,
                polydispersity: m.polydispersity,
            },
            scene: SceneSpec {
                theta_deg: s.theta_deg,
                h: s.h,
                l: s.l,
                bc: s.bc,
                seed: s.seed,
                start: match s.start {
                    Start::Continue => Start::Auto,
                    other => other,
                },
                bagnold_amplitude: amp,
                bagnold_surface_speed: surface_speed,
                bagnold_base_slip: slip,
                parent_key: None,
            },
            run: RunControls {
                dt: r.dt,
                transient: r.transient,
                // Without effect under a fixed transient: the default then, so that a manifest
                // value does not split the cache (probe of session 15).
                transient_max: match r.transient {
                    Transient::Auto => r.transient_max,
                    Transient::Fixed(_) => RunSection::default().transient_max,
                },
                steady_window: r.steady_window,
                steady_check: r.steady_check,
                average: r.average,
                target: super::targets::resolved_target(r),
                average_max: super::targets::resolved_max(r),
                average_check: super::targets::resolved_check(r),
                average_min: super::targets::resolved_min(r),
                sample_dt: r.sample_dt,
                series_dt: r.series_dt,
                snapshot_dt: r.snapshot_dt,
                block: r.block,
                skin: r.skin,
                min_steps_per_collision: r.min_steps_per_collision,
                max_overlap: r.max_overlap,
            },
            measure: MeasureSpec {
                dy_fine: ms.dy_fine,
                dy: ms.dy,
                bottom: ms.bottom,
                bulk_from_base: ms.bulk_from_base,
                bulk_from_surface: ms.bulk_from_surface,
                psi6_crystal: ms.psi6_crystal,
            },
        }
    }

    /// The part of the spec the simulation stage depends on: everything but the profile settings
    /// (the stored slab width `dy_fine` belongs to the simulation).
    pub fn sim_json(&self) -> String {
        #[derive(Serialize)]
        struct Sim<'a> {
            model: &'a ModelSpec,
            run: &'a RunControls,
            sampler: SamplerPart,
            scene: &'a SceneSpec,
        }
        #[derive(Serialize)]
        struct SamplerPart {
            dy_fine: f64,
        }
        key_ordered_json(&Sim {
            model: &self.model,
            run: &self.run,
            sampler: SamplerPart {
                dy_fine: self.measure.dy_fine,
            },
            scene: &self.scene,
        })
    }

    /// Canonical JSON of the profile-stage settings.
    pub fn profile_json(&self) -> String {
        key_ordered_json(&self.measure)
    }

    /// Canonical JSON of the whole spec.
    pub fn json(&self) -> String {
        key_ordered_json(self)
    }

    /// Number of flowing disks N = round(H·L).
    pub fn n_flow(&self) -> usize {
        (self.scene.h * self.scene.l).round() as usize
    }

    /// Upper bound of the simulated time [τ] (transient maximum for "auto", averaging cap for an
    /// "auto" averaging).
    pub fn max_time(&self) -> f64 {
        let tr = match self.run.transient {
            Transient::Fixed(t) => t,
            Transient::Auto => self.run.transient_max,
        };
        tr + self.run.average_bound()
    }

    /// Estimated particle-steps (upper bound for an "auto" transient).
    pub fn particle_steps(&self) -> f64 {
        self.n_flow() as f64 * (self.max_time() / self.run.dt).round()
    }

    /// The engine's contact law.
    pub fn contact_law(&self) -> ContactLaw {
        ContactLaw {
            kn: self.model.kn,
            kt: self.model.kt,
            gamma_n: self.model.gamma_n,
            gamma_t: self.model.gamma_t,
            mu: self.model.mu,
        }
    }

    /// Flattened (dotted path, JSON value) leaves, for diffs between specs.
    pub fn leaves(&self) -> Vec<(String, serde_json::Value)> {
        json_leaves(serde_json::to_value(self).expect("json"))
    }
}

/// The column of a coordinate whose points disagree on its type ([`Plan::mixed_coordinates`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MixedColumn {
    /// Every value as its text.
    Text,
    /// Numbers, NaN for "none".
    NumberOrNan,
}

/// The `section.key` leaves of a two-level JSON object (a spec's or a point's sections), sorted.
pub fn json_leaves(v: serde_json::Value) -> Vec<(String, serde_json::Value)> {
    let mut out = Vec::new();
    if let serde_json::Value::Object(m) = v {
        for (sec, v) in m {
            if let serde_json::Value::Object(inner) = v {
                for (k, x) in inner {
                    out.push((format!("{sec}.{k}"), x));
                }
            }
        }
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

/// A grid coordinate value, typed for Parquet columns.
#[derive(Debug, Clone, PartialEq)]
pub enum Coord {
    F64(f64),
    I64(i64),
    Str(String),
}

impl std::fmt::Display for Coord {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Coord::F64(x) => write!(f, "{x}"),
            Coord::I64(x) => write!(f, "{x}"),
            Coord::Str(s) => f.write_str(s),
        }
    }
}

/// One point of the plan.
#[derive(Debug, Clone)]
pub struct Point {
    /// Stable index in plan order (`--point INDEX`).
    pub index: usize,
    /// Coordinates: (dotted path, value from the resolved spec), for every axis of the study.
    pub coords: Vec<(String, Coord)>,
    pub spec: RunSpec,
    /// Replica number (0 = the manifest's own seed; see [`replica_seed`]).
    pub replica: usize,
    /// `start = "continue"`: plan index of the point whose end state this one starts from
    /// (replica r of a point continues from replica r of its parent).
    pub parent: Option<usize>,
}

impl Point {
    /// "theta_deg=22 H=50 bc=BC1".
    pub fn label(&self) -> String {
        let mut parts = Vec::new();
        for (p, v) in &self.coords {
            parts.push(format!("{}={v}", p.rsplit('.').next().unwrap_or(p)));
        }
        if parts.is_empty() {
            "base".into()
        } else {
            parts.join(" ")
        }
    }
}

/// A study's points.
#[derive(Debug, Clone)]
pub struct Plan {
    pub manifest: Manifest,
    pub points: Vec<Point>,
}

/// The spec value at a dotted manifest path, typed.
pub fn coord_of(spec: &RunSpec, path: &str) -> Option<Coord> {
    coord_in(&serde_json::to_value(spec).ok()?, path)
}

/// [`coord_of`] without a JSON round trip for the common axes (the same values: the JSON of
/// these fields is the field itself); `None` for the others.
fn quick_coord(spec: &RunSpec, path: &str) -> Option<Coord> {
    let (m, s, r) = (&spec.model, &spec.scene, &spec.run);
    Some(match path {
        "scene.theta_deg" => Coord::F64(s.theta_deg),
        "scene.H" => Coord::F64(s.h),
        "scene.L" => Coord::F64(s.l),
        "scene.bc" => Coord::Str(format!("{:?}", s.bc)),
        "scene.seed" => Coord::I64(i64::try_from(s.seed).ok()?),
        "model.mu" => Coord::F64(m.mu),
        "model.kn" => Coord::F64(m.kn),
        "model.restitution" => Coord::F64(m.restitution),
        "run.dt" => Coord::F64(r.dt),
        "run.average" => match r.average {
            Average::Fixed(a) => Coord::F64(a),
            Average::Auto => return None,
        },
        _ => return None,
    })
}

/// [`coord_of`] on a spec already turned into JSON (one conversion for all of a point's axes).
pub(crate) fn coord_in(v: &serde_json::Value, path: &str) -> Option<Coord> {
    let (sec, key) = path.split_once('.')?;
    match v.get(sec)?.get(key)? {
        serde_json::Value::String(s) => Some(Coord::Str(s.clone())),
        serde_json::Value::Number(n) if path == "scene.seed" => n.as_i64().map(Coord::I64),
        serde_json::Value::Number(n) => n.as_f64().map(Coord::F64),
        serde_json::Value::Bool(b) => Some(Coord::Str(b.to_string())),
        serde_json::Value::Null => Some(Coord::Str("none".into())),
        serde_json::Value::Object(m) => Some(Coord::Str(compact_table(m))),
        serde_json::Value::Array(_) => None,
    }
}

/// A table coordinate (`run.target = { nu = 0.001 }`) as one word of a label: "nu:0.001",
/// entries joined by ",", the last part of a dotted name only.
fn compact_table(m: &serde_json::Map<String, serde_json::Value>) -> String {
    if m.is_empty() {
        return "none".into();
    }
    m.iter()
        .map(|(k, v)| {
            let name = k.rsplit('.').next().unwrap_or(k);
            let value = match v {
                serde_json::Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            format!("{name}:{value}")
        })
        .collect::<Vec<_>>()
        .join(",")
}

/// Coordinate paths of a study: theta_deg, H, bc (the contract's columns), then its other axes.
fn coordinate_paths(manifest: &Manifest) -> Vec<String> {
    let mut paths: Vec<String> = ["scene.theta_deg", "scene.H", "scene.bc"]
        .map(String::from)
        .to_vec();
    for a in &manifest.axes {
        if !paths.contains(a) {
            paths.push(a.clone());
        }
    }
    paths
}

impl Point {
    /// Fill in the coordinates at `paths` from the resolved spec (`run.replicas`, which the spec
    /// does not hold, from the point's sections).
    fn with_coords(mut self, paths: &[String], rp: &RawPoint) -> Point {
        let spec = &self.spec;
        let (mut json, mut sections_json) = (None, None);
        self.coords = paths
            .iter()
            .map(|p| {
                // A path the spec stores differently (model.gamma_n given but resolved) still
                // exists in the spec; transient "auto" is a string.
                let c = if p == "run.replicas" {
                    Coord::I64(rp.sections.run.replicas)
                } else {
                    quick_coord(spec, p)
                        .or_else(|| {
                            let j = json.get_or_insert_with(|| {
                                serde_json::to_value(spec).unwrap_or_default()
                            });
                            coord_in(j, p)
                        })
                        // A key the resolved spec does not keep: as the manifest gave it.
                        .or_else(|| {
                            let j = sections_json.get_or_insert_with(|| {
                                serde_json::to_value(&rp.sections).unwrap_or_default()
                            });
                            coord_in(j, p)
                        })
                        .unwrap_or(Coord::Str("none".into()))
                };
                (p.clone(), c)
            })
            .collect();
        self
    }
}

/// Builds any point of a plan from its index alone, without the others: for a study whose
/// points need nothing of each other (no continuation) and whose product points share one
/// replica count. Then a plan can be walked a block at a time (`study::plan_summary`), whatever
/// its size; [`Plan::from_manifest`] uses it too, so both give the same points.
pub struct PointSource<'a> {
    manifest: &'a Manifest,
    paths: Vec<String>,
    /// Replica blocks (r-major, see [`with_replicas`]): (first plan index, replica, whether the
    /// product points have this replica, the include points that do).
    blocks: Vec<(usize, usize, bool, Vec<usize>)>,
    len: usize,
    replicas: bool,
}

impl<'a> PointSource<'a> {
    /// `None` when points depend on each other (continuation) or the product's replica count
    /// varies along an axis: then only [`Plan::from_manifest`] resolves them.
    pub fn new(manifest: &'a Manifest) -> Option<PointSource<'a>> {
        let g = &manifest.grid;
        if g.has_parents() {
            return None;
        }
        let r_prod = g.product_replicas()?.max(1) as usize;
        let n_prod = g.len() - g.includes().len();
        let inc_reps: Vec<usize> = g
            .includes()
            .iter()
            .map(|p| p.sections.run.replicas.max(1) as usize)
            .collect();
        let r_max = inc_reps
            .iter()
            .copied()
            .chain((n_prod > 0).then_some(r_prod))
            .max()
            .unwrap_or(1);
        let mut blocks = Vec::with_capacity(r_max);
        let mut len = 0;
        for r in 0..r_max {
            let prod = r < r_prod;
            let inc: Vec<usize> = (0..inc_reps.len()).filter(|&i| r < inc_reps[i]).collect();
            let n = if prod { n_prod } else { 0 } + inc.len();
            blocks.push((len, r, prod, inc));
            len += n;
        }
        Some(PointSource {
            manifest,
            paths: coordinate_paths(manifest),
            blocks,
            len,
            replicas: r_max > 1,
        })
    }

    /// Number of points (replicas included).
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Point `index` of the plan (`index < len()`), as [`Plan::from_manifest`] gives it.
    pub fn point(&self, index: usize) -> Point {
        let g = &self.manifest.grid;
        let n_prod = g.len() - g.includes().len();
        let b = self.blocks.partition_point(|blk| blk.0 <= index) - 1;
        let (start, r, prod, inc) = &self.blocks[b];
        let mut m = index - start;
        let i = if *prod && m < n_prod {
            m
        } else {
            if *prod {
                m -= n_prod;
            }
            n_prod + inc[m]
        };
        let rp = self.manifest.point(i);
        let mut p = Point {
            index,
            coords: Vec::new(),
            spec: RunSpec::resolve(&rp.sections),
            replica: *r,
            parent: None,
        }
        .with_coords(&self.paths, &rp);
        if self.replicas {
            p.spec.scene.seed = replica_seed(p.spec.scene.seed, *r);
            p.coords.push(("run.replica".into(), Coord::I64(*r as i64)));
        }
        p
    }
}

impl Plan {
    /// Load a manifest file and expand it.
    pub fn load(path: &std::path::Path) -> Result<Plan, ManifestError> {
        Ok(Plan::from_manifest(Manifest::load(path)?))
    }

    /// Expand a validated manifest: every point resolved (in parallel), with its replicas and
    /// its parent's key. The coordinates always include theta_deg, H, bc (the contract's
    /// columns), then the other axes in manifest order.
    pub fn from_manifest(manifest: Manifest) -> Plan {
        use rayon::prelude::*;
        if let Some(src) = PointSource::new(&manifest) {
            let points = (0..src.len())
                .into_par_iter()
                .with_min_len(256)
                .map(|i| src.point(i))
                .collect();
            return Plan { manifest, points };
        }
        // Points continue from others (a child's key holds its parent's), or their replica
        // counts differ along an axis: resolve them all, then add replicas and parents' keys.
        let paths = coordinate_paths(&manifest);
        let points = (0..manifest.n_points())
            .into_par_iter()
            .with_min_len(256)
            .map(|index| {
                let rp = manifest.point(index);
                Point {
                    index,
                    coords: Vec::new(),
                    spec: RunSpec::resolve(&rp.sections),
                    replica: 0,
                    parent: rp.parent,
                }
                .with_coords(&paths, &rp)
            })
            .collect();
        let mut points = with_replicas(points, &manifest);
        super::continuation::link_keys(&mut points);
        Plan { manifest, points }
    }

    /// Column name of a coordinate in study tables: the last path component, or the full path
    /// when two axes share it or it is the name of a data column (`run.max_overlap` against the
    /// series' `max_overlap`, for instance).
    pub fn column_name(&self, path: &str) -> String {
        let last = path.rsplit('.').next().unwrap_or(path);
        let base = last.strip_suffix("_err").unwrap_or(last);
        let data = [
            "y", "region", "key", "t", "ke", "ke_rot", "vx_mean", "surface",
        ]
        .contains(&last)
            || ["max_overlap", "phase"].contains(&last)
            || crate::measure::profile::COLUMNS.contains(&base)
            || ["chi", "chi_pairs"].contains(&base);
        let clash = data
            || self
                .points
                .first()
                .map(|p| {
                    p.coords
                        .iter()
                        .filter(|(q, _)| q.rsplit('.').next() == Some(last))
                        .count()
                        > 1
                })
                .unwrap_or(false);
        if clash {
            path.into()
        } else {
            last.into()
        }
    }

    /// How each coordinate's table column is typed when its points disagree: text where some
    /// point has text and another a number (`run.average` = 10 or `"auto"`), since one Parquet
    /// column has one type; a float column with NaN where the only text is "none" (an option
    /// some points do not set, `run.average_min`). Coordinates not listed keep their own type.
    pub fn mixed_coordinates(&self) -> std::collections::HashMap<String, MixedColumn> {
        // Per path: (has text other than "none", has "none", has a number).
        let mut kinds: std::collections::HashMap<&str, (bool, bool, bool)> = Default::default();
        for p in &self.points {
            for (path, c) in &p.coords {
                let k = kinds.entry(path.as_str()).or_default();
                match c {
                    Coord::Str(s) if s == "none" => k.1 = true,
                    Coord::Str(_) => k.0 = true,
                    Coord::F64(_) | Coord::I64(_) => k.2 = true,
                }
            }
        }
        kinds
            .into_iter()
            .filter_map(|(p, (text, none, number))| {
                let kind = match (text, none, number) {
                    (true, _, true) => MixedColumn::Text,
                    (false, true, true) => MixedColumn::NumberOrNan,
                    _ => return None,
                };
                Some((p.to_string(), kind))
            })
            .collect()
    }

    /// "theta_deg 20, 21, 22; bc BC1, BC2": each coordinate's distinct values in plan order (at
    /// most 8 shown), for a selection that matched nothing.
    pub fn coordinate_values(&self) -> String {
        let Some(first) = self.points.first() else {
            return "(none: the study has no points)".into();
        };
        first
            .coords
            .iter()
            .enumerate()
            .map(|(j, (path, _))| {
                let mut seen: Vec<String> = Vec::new();
                for p in &self.points {
                    if let Some((_, c)) = p.coords.get(j) {
                        let c = c.to_string();
                        if !seen.contains(&c) {
                            seen.push(c);
                        }
                    }
                }
                let more = seen.len().saturating_sub(8);
                seen.truncate(8);
                let tail = if more > 0 {
                    format!(", … {more} more")
                } else {
                    String::new()
                };
                format!(
                    "{} {}{tail}",
                    path.rsplit('.').next().unwrap_or(path),
                    seen.join(", ")
                )
            })
            .collect::<Vec<_>>()
            .join("; ")
    }

    /// Points matching `--only` (`key=value[,key=value…]`; key = dotted path or its last part).
    pub fn filter(&self, only: &str) -> Result<Vec<usize>, String> {
        let mut conds = Vec::new();
        for part in only.split(',').filter(|s| !s.trim().is_empty()) {
            let (k, v) = part.split_once('=').ok_or_else(|| {
                format!("--only: `{part}` is not key=value (e.g. theta_deg=22,bc=BC1)")
            })?;
            if k.trim().is_empty() || v.trim().is_empty() {
                return Err(format!(
                    "--only: `{part}` needs a key and a value (e.g. theta_deg=22,bc=BC1)"
                ));
            }
            let k = k.trim().to_string();
            // Entries combine with AND, so a key given twice selects nothing: refuse it.
            if let Some((_, v0)) = conds.iter().find(|(q, _): &&(String, String)| *q == k) {
                return Err(format!(
                    "--only: `{k}` is given twice ({k}={v0} and {k}={}): the entries combine with AND, each key once; run one selection per value",
                    v.trim()
                ));
            }
            conds.push((k, v.trim().to_string()));
        }
        let unknown = |k: &str| {
            let names: Vec<&str> = self
                .points
                .first()
                .map(|p| p.coords.iter().map(|(q, _)| q.as_str()).collect())
                .unwrap_or_default();
            let hint = if k.ends_with("replicas") {
                "; a point's replicas are selected by replica=r (0 to run.replicas − 1)"
            } else {
                ""
            };
            format!(
                "--only: unknown parameter `{k}`: give a coordinate of the study ({}) or a \
                 parameter of a run (model.*, scene.*, run.*, measure.*), as its dotted path or \
                 last part{hint}",
                names.join(", ")
            )
        };
        let mut out = Vec::new();
        for p in &self.points {
            let mut all = true;
            for (k, v) in &conds {
                // A coordinate of the point first: it includes `run.replica`, which no spec holds.
                let own = p
                    .coords
                    .iter()
                    .find(|(q, _)| q == k || q.rsplit('.').next() == Some(k.as_str()))
                    .map(|(_, c)| c.clone());
                let c = match own {
                    Some(c) => c,
                    None => {
                        let path = if k.contains('.') {
                            k.clone()
                        } else {
                            find_path(k).ok_or_else(|| unknown(k))?
                        };
                        coord_of(&p.spec, &path).ok_or_else(|| unknown(k))?
                    }
                };
                let ok = match (&c, v.parse::<f64>()) {
                    (Coord::F64(x), Ok(y)) => *x == y,
                    (Coord::I64(x), Ok(y)) => (*x as f64) == y,
                    _ => c.to_string() == *v,
                };
                all &= ok;
            }
            if all {
                out.push(p.index);
            }
        }
        Ok(out)
    }
}

/// Start seed of replica `r` of a point whose manifest seed is `seed`: `seed` itself for r = 0
/// (so the replica-0 spec, its cache key and its results are exactly those of a study without
/// replicas), otherwise a SplitMix64 hash of (seed, r) cut to 53 bits (exact in JSON and i64
/// columns). Replica r of a point is its own cache entry, unchanged when R grows.
pub fn replica_seed(seed: u64, r: usize) -> u64 {
    if r == 0 {
        return seed;
    }
    let mut z = seed ^ (r as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z ^ (z >> 31)) >> 11
}

/// Expand the points by their `run.replicas`: the replica-0 points keep their order and indices;
/// replica r ≥ 1 of every point follows, r-major (so `--point INDEX` of replica 0 is stable when
/// R grows), with the start seed of [`replica_seed`] (a `scene.seed` coordinate keeps the
/// manifest's value, so replicas share their point's coordinates) and the coordinate `run.replica`
/// added only when some point has more than one replica.
fn with_replicas(points: Vec<Point>, manifest: &Manifest) -> Vec<Point> {
    let reps: Vec<usize> = manifest
        .points()
        .map(|rp| rp.sections.run.replicas.max(1) as usize)
        .collect();
    let r_max = reps.iter().copied().max().unwrap_or(1);
    if r_max <= 1 {
        return points;
    }
    let mut out: Vec<Point> = Vec::with_capacity(points.len() * r_max);
    // (manifest point, replica) → plan index, for the parents.
    let mut at: std::collections::HashMap<(usize, usize), usize> = Default::default();
    for r in 0..r_max {
        for (i, p) in points.iter().enumerate() {
            if r >= reps.get(i).copied().unwrap_or(1) {
                continue;
            }
            at.insert((i, r), out.len());
            let mut q = p.clone();
            q.replica = r;
            q.spec.scene.seed = replica_seed(p.spec.scene.seed, r);
            q.coords.push(("run.replica".into(), Coord::I64(r as i64)));
            q.index = out.len();
            out.push(q);
        }
    }
    // A parent has as many replicas as its child (equal `run.replicas`, checked by the manifest).
    for q in &mut out {
        q.parent = q.parent.and_then(|j| at.get(&(j, q.replica)).copied());
    }
    out
}

/// Dotted path of a short parameter name (`theta_deg` → `scene.theta_deg`).
fn find_path(short: &str) -> Option<String> {
    let spec = RunSpec::resolve(&PointSections::default());
    spec.leaves()
        .into_iter()
        .map(|(p, _)| p)
        .find(|p| p.rsplit('.').next() == Some(short))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every spec shape (fixed and auto averaging with targets, a continuation's parent key)
    /// written directly is its sorted canonical JSON: the spec types are declared in key order.
    #[test]
    fn spec_json_is_canonical() {
        let mut specs = vec![RunSpec::resolve(&PointSections::default())];
        let mut auto = PointSections::default();
        auto.run.average = Average::Auto;
        auto.run.target = Some([("nu".to_string(), 0.001), ("T_over_gdot2".into(), 0.02)].into());
        auto.run.transient = Transient::Fixed(10.0);
        auto.scene.start = Start::Bagnold;
        let mut s = RunSpec::resolve(&auto);
        specs.push(s.clone());
        s.scene.parent_key = Some("ab".repeat(32));
        s.scene.start = Start::Continue;
        specs.push(s);
        for s in &specs {
            assert_eq!(s.json(), canonical_json(s));
            assert_eq!(s.profile_json(), canonical_json(&s.measure));
            let v: serde_json::Value = serde_json::from_str(&s.sim_json()).unwrap();
            assert_eq!(s.sim_json(), canonical_json(&v));
            assert!(s.sim_json().contains("\"sampler\":{\"dy_fine\""));
        }
    }
}
