//! Continuation: a point that starts from the stored end state of another point of its study
//! (`scene.start = "continue"`; docs/starts.md).
//!
//! The parent is fixed by the manifest alone, never by what happens to be cached, so results are
//! a function of manifest + code: either an explicit `scene.parent` (this point's own parameters
//! with substitutions, which must name a point of the study) or the grid rule
//! `scene.continue_along = "<axis>"` (the nearest point before it in that axis's `[grid]` list,
//! with every other parameter equal; the first one starts as `"auto"`).
//!
//! Three stages use it: the manifest resolves and checks each parent ([`resolve`]); the plan puts
//! the parent's simulation key into the child's spec ([`link_keys`]), so a changed parent changes
//! the child's key; the runner orders parents before children ([`waves`], [`with_ancestors`]) and
//! refuses a parent whose end state is on the wrong branch ([`parent_state`]).
use super::manifest::{
    copy_field, set_path, value_text, values_eq, Axis, ManifestError, PointSections, RawPoint,
    Start,
};
use super::plan::{Plan, Point, RunSpec};
use super::simulate::{self, FlowState, SimOutput};
use crate::cache::{Cache, Lookup, Stage};
use crate::dem::{Checkpoint, SeriesSample};
use std::collections::HashMap;

/// File of every simulation entry holding the engine's end state ([`Checkpoint`] bytes).
pub const END_STATE_FILE: &str = "end_state.bin";

/// Parameters a child may not change from its parent, and why: the end state is the parent's
/// disks on the parent's base, so anything that defines the disks, the base or the realisation
/// must be equal. Everything else may differ (θ, restitution or γ_n, μ, γ_t, k_t/k_n, run
/// controls, measurement settings): the child runs its own transient from that state.
const FIXED: &[(&str, &str)] = &[
    (
        "scene.H",
        "a different depth H (the end state holds the parent's disks, N = H·L of them, at its depth)",
    ),
    ("scene.L", "a different strip length L"),
    ("scene.bc", "a different base"),
    (
        "model.polydispersity",
        "a different polydispersity (disk sizes)",
    ),
    (
        "scene.seed",
        "a different seed (disk sizes and realisation are the parent's; replicas of a child \
         continue from the replicas of its parent)",
    ),
    ("model.inertia_factor", "a different moment of inertia"),
    (
        "model.kn",
        "a different stiffness k_n (the parent's overlaps are those of its own k_n)",
    ),
    ("run.replicas", "a different number of replicas"),
];

/// How a point starts, not what it is: ignored when matching a parent.
const START_KEYS: &[&str] = &[
    "scene.start",
    "scene.bagnold_amplitude",
    "scene.parent",
    "scene.continue_along",
];

fn fixed_reason(path: &str) -> Option<&'static str> {
    FIXED.iter().find(|(p, _)| *p == path).map(|(_, r)| *r)
}

/// The sections with the start keys blanked (what a parent must share with its child).
fn normalized(s: &PointSections) -> PointSections {
    let mut n = s.clone();
    n.scene.start = Start::Auto;
    n.scene.bagnold_amplitude = 0.0;
    n.scene.parent = None;
    n.scene.continue_along = None;
    n
}

fn digest(p: &PointSections) -> [u8; 16] {
    use sha2::Digest;
    let h = sha2::Sha256::digest(format!("{p:?}").as_bytes());
    let mut out = [0u8; 16];
    out.copy_from_slice(&h[..16]);
    out
}

fn same_start(a: &PointSections, b: &PointSections) -> bool {
    let (a, b) = (&a.scene, &b.scene);
    a.start == b.start
        && a.bagnold_amplitude == b.bagnold_amplitude
        && a.parent == b.parent
        && a.continue_along == b.continue_along
}

/// The value of a dotted path in the sections (for labels and axis positions).
fn value_at(s: &PointSections, path: &str) -> Option<toml::Value> {
    let (sec, key) = path.split_once('.')?;
    toml::Value::try_from(s).ok()?.get(sec)?.get(key).cloned()
}

/// A point's label as the plan writes it (`theta_deg=22 H=30 bc=BC1`, then the other axes).
pub fn raw_label(s: &PointSections, paths: &[String]) -> String {
    let v = toml::Value::try_from(s).ok();
    let mut all: Vec<&str> = vec!["scene.theta_deg", "scene.H", "scene.bc"];
    for p in paths {
        if !all.contains(&p.as_str()) {
            all.push(p);
        }
    }
    all.iter()
        .map(|p| {
            let (sec, key) = p.split_once('.').unwrap_or(("", p));
            let x = v
                .as_ref()
                .and_then(|v| v.get(sec)?.get(key))
                .map(value_text)
                .unwrap_or_default();
            format!("{key}={x}")
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// Points by the digest of their sections (some keys blanked): those that share all the rest.
type ByDigest = HashMap<[u8; 16], Vec<usize>>;
/// A resolution step's answer, or the manifest refusal it found first.
type Checked<T> = Result<T, ManifestError>;
/// Per axis continued along, the points grouped by everything but that axis.
type Groups = HashMap<String, ByDigest>;

/// Whether a point uses any continuation key (only then is there anything to resolve).
fn continues(p: &RawPoint) -> bool {
    let s = &p.sections.scene;
    s.start == Start::Continue || s.parent.is_some() || s.continue_along.is_some()
}

/// The place of a point along a grid axis: its value's index in the axis's `[grid]` list, if any.
fn position(q: &RawPoint, axis: &Axis) -> Option<usize> {
    let v = q
        .set
        .iter()
        .find(|(p, _, _)| p == &axis.path)
        .map(|(_, v, _)| v.clone())
        .or_else(|| value_at(&q.sections, &axis.path))?;
    axis.values.iter().position(|x| values_eq(x, &v))
}

/// Every point by its parameters (start keys blanked), if some point names a `scene.parent`.
fn by_parameters(points: &[RawPoint]) -> ByDigest {
    let mut all: ByDigest = HashMap::new();
    if points.iter().any(|p| p.sections.scene.parent.is_some()) {
        for (i, p) in points.iter().enumerate() {
            all.entry(digest(&normalized(&p.sections)))
                .or_default()
                .push(i);
        }
    }
    all
}

/// The manifest's points as [`resolve`] sees them, with what a refusal needs to be located.
struct StudyPoints<'a> {
    file: &'a str,
    axes: &'a [Axis],
    paths: &'a [String],
    points: &'a [RawPoint],
    key_line: &'a dyn Fn(&RawPoint, &str) -> usize,
}

impl StudyPoints<'_> {
    /// A refusal located at `key` of point `p`.
    fn err(&self, p: &RawPoint, key: &str, msg: String) -> ManifestError {
        ManifestError::At {
            file: self.file.into(),
            line: (self.key_line)(p, key),
            key: key.into(),
            msg,
        }
    }

    fn label(&self, p: &RawPoint) -> String {
        raw_label(&p.sections, self.paths)
    }

    /// A point's continuation keys fit together: `scene.parent` or `scene.continue_along` (one,
    /// not both) exactly when `scene.start = "continue"`; the axis continued along is a `[grid]`
    /// axis whose neighbours share the disks, base and realisation, not a key of how one starts.
    fn check_keys(&self, p: &RawPoint) -> Checked<()> {
        let s = &p.sections.scene;
        match (s.start == Start::Continue, &s.parent, &s.continue_along) {
            (false, Some(_), _) | (false, None, Some(_)) => {
                let k = if s.parent.is_some() {
                    "scene.parent"
                } else {
                    "scene.continue_along"
                };
                return Err(self.err(
                    p,
                    k,
                    format!(
                        "point {}: has no effect unless scene.start = \"continue\" (it is {}); \
                         a key of the base [scene] applies to every point, the parent too: where \
                         only some points continue, give scene.start = \"continue\" and {k} in \
                         their include entries",
                        self.label(p),
                        serde_json::to_string(&s.start).unwrap_or_default()
                    ),
                ));
            }
            (true, None, None) => {
                return Err(self.err(
                    p,
                    "scene.start",
                    format!(
                        "point {}: \"continue\" needs its parent: `scene.continue_along = \"<grid axis>\"` \
                         (each point starts from the one before it along that axis) or \
                         `scene.parent = {{ \"scene.theta_deg\" = 22.0 }}` (this point's parameters \
                         with these substitutions)",
                        self.label(p)
                    ),
                ))
            }
            (true, Some(_), Some(_)) => {
                return Err(self.err(
                    p,
                    "scene.parent",
                    format!(
                        "point {}: give either scene.parent or scene.continue_along, not both",
                        self.label(p)
                    ),
                ))
            }
            _ => {}
        }
        let Some(a) = &s.continue_along else {
            return Ok(());
        };
        if !self.axes.iter().any(|x| &x.path == a) {
            return Err(self.err(
                p,
                "scene.continue_along",
                format!(
                    "\"{a}\" is not a [grid] axis (axes: {})",
                    self.axes
                        .iter()
                        .map(|x| x.path.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ));
        }
        if let Some(r) = fixed_reason(a) {
            return Err(self.err(
                p,
                "scene.continue_along",
                format!("cannot continue along \"{a}\": neighbours along it have {r}"),
            ));
        }
        if START_KEYS.contains(&a.as_str()) {
            return Err(self.err(
                p,
                "scene.continue_along",
                format!("\"{a}\" says how a point starts; continue along a parameter such as \"scene.theta_deg\""),
            ));
        }
        Ok(())
    }

    /// The [`Groups`] of every axis a point continues along (its neighbours are in its group).
    fn groups_along_axes(&self) -> Checked<Groups> {
        let mut groups: Groups = HashMap::new();
        for p in self.points {
            if let Some(a) = &p.sections.scene.continue_along {
                if groups.contains_key(a) {
                    continue;
                }
                let blank = PointSections::default();
                let mut g: ByDigest = HashMap::new();
                for (i, q) in self.points.iter().enumerate() {
                    let mut n = normalized(&q.sections);
                    if !copy_field(&mut n, &blank, a) {
                        return Err(self.err(
                            p,
                            "scene.continue_along",
                            format!("cannot continue along \"{a}\""),
                        ));
                    }
                    g.entry(digest(&n)).or_default().push(i);
                }
                groups.insert(a.clone(), g);
            }
        }
        Ok(groups)
    }

    /// Among candidates that differ only in how they start: those that start like the child,
    /// then those with all of its start keys. More than one left is an ambiguous parent.
    fn pick(&self, p: &RawPoint, key: &str, mut c: Vec<usize>) -> Checked<usize> {
        let tests: [&dyn Fn(&PointSections) -> bool; 2] = [
            &|q: &PointSections| q.scene.start == p.sections.scene.start,
            &|q: &PointSections| same_start(q, &p.sections),
        ];
        for t in tests {
            if c.len() > 1 {
                let same: Vec<usize> = c
                    .iter()
                    .copied()
                    .filter(|&j| t(&self.points[j].sections))
                    .collect();
                if !same.is_empty() {
                    c = same;
                }
            }
        }
        match c.as_slice() {
            [j] => Ok(*j),
            _ => Err(self.err(
                p,
                key,
                format!(
                    "point {}: the parent is ambiguous: {} points differ from it only in how they start ({}); \
                     name the parent's start with \"scene.start\" in scene.parent",
                    self.label(p),
                    c.len(),
                    c.iter()
                        .map(|&j| format!("{:?}", self.points[j].sections.scene.start))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            )),
        }
    }

    /// The parent of every continuing point, in point order (the first refusal is the first's).
    fn parents(&self, all: &ByDigest, groups: &Groups) -> Checked<Vec<Option<usize>>> {
        let mut parent = vec![None; self.points.len()];
        // Every point's place along each axis a point continues along, found once: a
        // 1000-point chain looked each place up once per pair of points (16 s; probe of session
        // 15).
        let mut places: HashMap<&str, Vec<Option<usize>>> = HashMap::new();
        for (i, p) in self.points.iter().enumerate() {
            let s = &p.sections.scene;
            if s.start != Start::Continue {
                continue;
            }
            if let Some(a) = &s.continue_along {
                let at = places.entry(a.as_str()).or_insert_with(|| {
                    let axis = self.axis(a);
                    self.points.iter().map(|q| position(q, axis)).collect()
                });
                parent[i] = self.neighbour_before(p, at[i], a, at, groups)?;
                continue;
            }
            let Some(subs) = &s.parent else { continue };
            parent[i] = Some(self.named_parent(p, subs, all)?);
        }
        Ok(parent)
    }

    /// The axis a `continue_along` names (checked to be one by `check_keys`).
    fn axis(&self, a: &str) -> &Axis {
        self.axes
            .iter()
            .find(|x| x.path == a)
            .expect("checked above")
    }

    /// The grid rule: the nearest point before `p` along `a`, all else equal (none if first).
    /// `place` is `p`'s position along the axis, `places` every point's.
    fn neighbour_before(
        &self,
        p: &RawPoint,
        place: Option<usize>,
        a: &str,
        places: &[Option<usize>],
        groups: &Groups,
    ) -> Checked<Option<usize>> {
        let Some(mine) = place else {
            return Err(self.err(
                p,
                "scene.continue_along",
                format!(
                    "point {}: its {a} is not a value of the [grid] list, so it has no place \
                     along the axis; add the value to the list or give the point an explicit scene.parent",
                    self.label(p)
                ),
            ));
        };
        let blank = PointSections::default();
        let mut n = normalized(&p.sections);
        copy_field(&mut n, &blank, a);
        let members = &groups[a][&digest(&n)];
        let best = members
            .iter()
            .filter_map(|&j| places[j].map(|k| (k, j)))
            .filter(|&(k, _)| k < mine)
            .map(|(k, _)| k)
            .max();
        if let Some(k) = best {
            let c: Vec<usize> = members
                .iter()
                .copied()
                .filter(|&j| places[j] == Some(k))
                .collect();
            return Ok(Some(self.pick(p, "scene.continue_along", c)?));
        }
        Ok(None)
    }

    /// The point an explicit `scene.parent` names: `p`'s parameters with the substitutions
    /// `subs`, which may not change a [`FIXED`] parameter and must be a point of the study.
    fn named_parent(&self, p: &RawPoint, subs: &toml::Table, all: &ByDigest) -> Checked<usize> {
        let target = self.substituted(p, subs)?;
        let plabel = raw_label(&target, self.paths);
        for k in subs.keys() {
            if let Some(r) = fixed_reason(k) {
                if value_at(&target, k) != value_at(&p.sections, k) {
                    return Err(self.err(
                        p,
                        "scene.parent",
                        format!(
                            "point {} cannot continue from point {plabel}: {r}",
                            self.label(p)
                        ),
                    ));
                }
            }
        }
        let mut c: Vec<usize> = all
            .get(&digest(&normalized(&target)))
            .cloned()
            .unwrap_or_default();
        for key in ["scene.start", "scene.bagnold_amplitude"] {
            if subs.contains_key(key) {
                c.retain(|&j| value_at(&self.points[j].sections, key) == value_at(&target, key));
            }
        }
        if c.is_empty() {
            return Err(self.err(
                p,
                "scene.parent",
                format!(
                    "point {}: its parent {plabel} (substitutions {}) is not a point of the study \
                     (not in the grid, or removed by an exclude entry){}; add it to the grid (or \
                     an include entry) so it is computed first",
                    self.label(p),
                    subs.iter()
                        .map(|(k, v)| format!("{k} = {}", value_text(v)))
                        .collect::<Vec<_>>()
                        .join(", "),
                    self.nearest_note(&target)
                ),
            ));
        }
        self.pick(p, "scene.parent", c)
    }

    /// "; the nearest point, theta_deg=22 …, differs in run.replicas (1 against 2)": the point
    /// whose parameters (start keys aside) differ from `target` in the fewest keys, when 1 to 3
    /// (a parent with other replicas read as "not a point": probe of session 16). Error path only.
    fn nearest_note(&self, target: &PointSections) -> String {
        let leaves = |s: &PointSections| {
            super::plan::json_leaves(serde_json::to_value(normalized(s)).unwrap_or_default())
        };
        let want = leaves(target);
        let best = self
            .points
            .iter()
            .map(|q| {
                let d: Vec<String> = want
                    .iter()
                    .zip(leaves(&q.sections))
                    .filter(|(a, b)| a.0 == b.0 && a.1 != b.1)
                    .map(|(a, b)| format!("{} ({} against {})", a.0, b.1, a.1))
                    .collect();
                (d, q)
            })
            .min_by_key(|(d, _)| d.len());
        match best {
            Some((d, q)) if (1..=3).contains(&d.len()) => format!(
                "; the nearest point, {}, differs in {}",
                self.label(q),
                d.join(", ")
            ),
            _ => String::new(),
        }
    }

    /// `p`'s sections with its `scene.parent` substitutions, each a parameter `section.key`.
    fn substituted(&self, p: &RawPoint, subs: &toml::Table) -> Checked<PointSections> {
        let mut root = match toml::Value::try_from(&p.sections) {
            Ok(toml::Value::Table(t)) => t,
            _ => unreachable!("sections serialize to a table"),
        };
        for (k, v) in subs {
            let ok = k.split_once('.').is_some_and(|(sec, key)| {
                ["model", "scene", "run", "measure"].contains(&sec)
                    && !key.is_empty()
                    && !key.contains('.')
            });
            if !ok || k == "scene.parent" || k == "scene.continue_along" {
                return Err(self.err(
                    p,
                    "scene.parent",
                    format!("`{k}`: a substitution must be a parameter `section.key` (not scene.parent or scene.continue_along)"),
                ));
            }
            set_path(&mut root, k, v.clone());
        }
        toml::Value::Table(root)
            .try_into()
            .map_err(|e: toml::de::Error| {
                self.err(
                    p,
                    "scene.parent",
                    format!(
                        "point {}: the substitutions do not give a valid point: {}",
                        self.label(p),
                        e.message().trim()
                    ),
                )
            })
    }

    /// No point starts from its own end state: follow each chain of parents (one per point).
    fn check_cycles(&self, parent: &[Option<usize>]) -> Checked<()> {
        let points = self.points;
        let mut state = vec![0u8; points.len()]; // 0 new, 1 on the current chain, 2 done
        for i in 0..points.len() {
            let mut chain = Vec::new();
            let mut j = Some(i);
            while let Some(k) = j {
                match state[k] {
                    2 => break,
                    1 => {
                        let at = chain.iter().position(|&x| x == k).unwrap_or(0);
                        let cyc: Vec<String> = chain[at..]
                            .iter()
                            .chain(std::iter::once(&k))
                            .map(|&x| self.label(&points[x]))
                            .collect();
                        let key = if points[k].sections.scene.parent.is_some() {
                            "scene.parent"
                        } else {
                            "scene.continue_along"
                        };
                        return Err(self.err(
                            &points[k],
                            key,
                            format!(
                                "the parents form a cycle: {} (point {} would start from its own end state)",
                                cyc.join(" → "),
                                cyc[0]
                            ),
                        ));
                    }
                    _ => {
                        state[k] = 1;
                        chain.push(k);
                        j = parent[k];
                    }
                }
            }
            for k in chain {
                state[k] = 2;
            }
        }
        Ok(())
    }
}

/// The parent of every point of a manifest (index into `points`), checked: the keys are
/// consistent, the parent is a point of the study, it differs only in parameters that may
/// differ, and there is no cycle. `key_line(point, key)` locates a key for messages.
pub fn resolve(
    file: &str,
    axes: &[Axis],
    paths: &[String],
    points: &[RawPoint],
    key_line: &dyn Fn(&RawPoint, &str) -> usize,
) -> Result<Vec<Option<usize>>, ManifestError> {
    if !points.iter().any(continues) {
        return Ok(vec![None; points.len()]);
    }
    let study = StudyPoints {
        file,
        axes,
        paths,
        points,
        key_line,
    };
    // Key consistency, point by point.
    for p in points.iter().filter(|p| continues(p)) {
        study.check_keys(p)?;
    }
    let all = by_parameters(points);
    let groups = study.groups_along_axes()?;
    let parent = study.parents(&all, &groups)?;
    study.check_cycles(&parent)?;
    Ok(parent)
}

/// Put each parent's simulation key into its children's specs, parents first (a child's key
/// then depends on its parent's, which depends on its own parent's…). A child's spec has
/// `start = "continue"`, no Bagnold numbers and `parent_key`; a continuing point without a parent
/// (the first along its axis) keeps the `"auto"` spec it was resolved to.
pub fn link_keys(points: &mut [Point]) {
    if points.iter().all(|p| p.parent.is_none()) {
        return;
    }
    let n = points.len();
    let mut done = vec![false; n];
    for i in 0..n {
        let mut chain = Vec::new();
        let mut j = Some(i);
        while let Some(k) = j {
            if done[k] {
                break;
            }
            chain.push(k);
            j = points[k].parent;
        }
        for &k in chain.iter().rev() {
            if let Some(pj) = points[k].parent {
                let key = super::keys::sim_key(&points[pj].spec);
                let s = &mut points[k].spec.scene;
                s.start = Start::Continue;
                s.bagnold_amplitude = 0.0;
                s.bagnold_surface_speed = 0.0;
                s.bagnold_base_slip = 0.0;
                s.parent_key = Some(key);
                for (path, c) in &mut points[k].coords {
                    if path == "scene.start" {
                        *c = super::plan::Coord::Str("continue".into());
                    }
                }
            }
            done[k] = true;
        }
    }
}

/// Depth of every point in its chain (0: no parent): the wave `granstudy run` computes it in.
pub fn depths(plan: &Plan) -> Vec<usize> {
    let n = plan.points.len();
    let mut d: Vec<Option<usize>> = vec![None; n];
    for i in 0..n {
        let mut chain = Vec::new();
        let mut j = Some(i);
        let mut base = 0;
        while let Some(k) = j {
            if let Some(x) = d[k] {
                base = x + 1;
                break;
            }
            chain.push(k);
            j = plan.points[k].parent;
        }
        for &k in chain.iter().rev() {
            d[k] = Some(base);
            base += 1;
        }
    }
    d.into_iter().map(|x| x.unwrap_or(0)).collect()
}

/// The selection with every ancestor of a selected point added, and the added links for a log
/// line: (child, its parent), each chain root first, in the order they are computed. A child is
/// never started without its parent's end state, so a parent outside `--only`/`--point` is
/// computed first (or reused from the cache).
pub fn with_ancestors(plan: &Plan, selected: &[usize]) -> (Vec<usize>, Vec<(usize, usize)>) {
    let mut inside = vec![false; plan.points.len()];
    for &i in selected {
        inside[i] = true;
    }
    let mut out = selected.to_vec();
    let mut added = Vec::new();
    for &i in selected {
        let mut chain = Vec::new();
        let (mut child, mut j) = (i, plan.points[i].parent);
        while let Some(k) = j {
            if inside[k] {
                break;
            }
            inside[k] = true;
            out.push(k);
            chain.push((child, k));
            child = k;
            j = plan.points[k].parent;
        }
        added.extend(chain.into_iter().rev());
    }
    (out, added)
}

/// The selection in dependency waves: wave k holds the points k steps down their chain, so every
/// parent is in an earlier wave than its children. Within a wave, the given order is kept.
pub fn waves(plan: &Plan, order: &[usize]) -> Vec<Vec<usize>> {
    let d = depths(plan);
    let n = order.iter().map(|&i| d[i] + 1).max().unwrap_or(0);
    let mut out = vec![Vec::new(); n];
    for &i in order {
        out[d[i]].push(i);
    }
    out
}

/// Why a child cannot start from its parent, naming both.
#[derive(Debug, thiserror::Error)]
#[error("point {child} cannot continue from point {parent} (sim {key}): {reason}")]
pub struct Refused {
    pub child: String,
    pub parent: String,
    pub key: String,
    pub reason: String,
    /// The parent's entry is damaged (corrupt, unreadable or not restorable end state), not its
    /// physics: recomputing the parent mends it, so this is a failure, not a stop of the spec.
    pub corrupt: bool,
}

/// Relative rise of the mean velocity over the last [`ACCEL_WINDOW`] τ of a parent's averaging
/// phase above which its end state counts as accelerating (the rule that names accelerating
/// engine stops, `simulate::classify_stop`): a child would start on a flow without a steady
/// state. Judged only on at least [`ACCEL_MIN`] τ of averaging (a shorter window measures noise).
const ACCEL_RISE: f64 = 0.02;
const ACCEL_WINDOW: f64 = 100.0;
const ACCEL_MIN: f64 = 50.0;

/// Whether the averaging-phase series `avg` ends accelerating: the mean v_x rose by more than
/// [`ACCEL_RISE`] over its last [`ACCEL_WINDOW`] τ and the kinetic energy rose with it. Returns
/// the two (t, v_x) ends.
pub fn accelerating(avg: &[SeriesSample]) -> Option<((f64, f64), (f64, f64))> {
    let (first, l) = (avg.first()?, avg.last()?);
    if l.t - first.t < ACCEL_MIN - 1e-9 {
        return None;
    }
    let a = avg.iter().find(|s| s.t >= l.t - ACCEL_WINDOW - 1e-9)?;
    let rise = (l.vx_mean - a.vx_mean) / a.vx_mean.abs().max(1e-12);
    (rise > ACCEL_RISE && l.ke > a.ke).then_some(((a.t, a.vx_mean), (l.t, l.vx_mean)))
}

/// The end state of a child's parent, checked: the parent's entry is complete (checksums), its
/// end state reads back, and it ended on the flowing branch (disordered, sheared, moving, not
/// accelerating). Also returns a record for the child's meta.json.
pub fn parent_state(
    cache: &Cache,
    child: &Point,
    parent: &Point,
) -> Result<(Checkpoint, serde_json::Value), Refused> {
    let key = child
        .spec
        .scene
        .parent_key
        .clone()
        .unwrap_or_else(|| super::keys::sim_key(&parent.spec));
    let refused = |reason: String, corrupt: bool| Refused {
        child: child.label(),
        parent: parent.label(),
        key: key[..12.min(key.len())].to_string(),
        reason,
        corrupt,
    };
    let refuse = |reason: String| refused(reason, false);
    let damaged = |reason: String| {
        refused(
            format!(
                "{reason}: the parent's entry is damaged; remove {} and re-run to recompute it",
                cache.entry_dir(Stage::Sim, &key).display()
            ),
            true,
        )
    };
    let meta = match cache.lookup(Stage::Sim, &key) {
        Lookup::Complete(m) => m,
        Lookup::Corrupt(m) => return Err(damaged(format!("the parent's entry is corrupt ({m})"))),
        Lookup::Missing => {
            let why = match cache.failure(Stage::Sim, &key) {
                Some(r) => format!(
                    "the parent failed: {}",
                    r.get("error").and_then(|v| v.as_str()).unwrap_or("?")
                ),
                None => "the parent has no result (it was stopped or could not start: see its own line; else it must be computed first)".into(),
            };
            return Err(refuse(why));
        }
    };
    let dir = cache.entry_dir(Stage::Sim, &key);
    let bytes = std::fs::read(dir.join(END_STATE_FILE))
        .map_err(|e| damaged(format!("cannot read its {END_STATE_FILE}: {e}")))?;
    // The look-up verified the checksums; check these very bytes against the record too.
    let sum = {
        use sha2::Digest;
        let h = sha2::Sha256::digest(&bytes);
        h.iter().map(|b| format!("{b:02x}")).collect::<String>()
    };
    match meta.files.get(END_STATE_FILE) {
        Some(f) if f.sha256 == sum => {}
        Some(_) => {
            return Err(damaged(format!(
                "its {END_STATE_FILE} does not match its checksum"
            )))
        }
        None => return Err(damaged(format!("its entry has no {END_STATE_FILE}"))),
    }
    let ck = Checkpoint { data: bytes };
    let sim = crate::dem::Simulation::restore(&ck)
        .map_err(|e| damaged(format!("its end state does not read back: {e}")))?;
    let c = crate::dem::start::order_check(sim.time(), sim.particles(), sim.scene().length);
    let state = simulate::flow_state(&c, simulate::watchdog::CRYSTAL_PSI6);
    let what = match state {
        FlowState::Fluid => None,
        FlowState::Ordered => Some("crystallised"),
        FlowState::Plug => Some("a sliding plug"),
        FlowState::AtRest => Some("at rest"),
    };
    if let Some(w) = what {
        return Err(refuse(format!(
            "its end state is {w} (bulk |ψ6| {:.3}, widest ordered band {:.0} σ, slab v_x {:.3}/{:.3} σ/τ, shear index {:.3} at t = {:.1} τ), not the flowing branch",
            c.psi6, c.band, c.vx_low, c.vx_up, c.shear_index, c.t
        )));
    }
    let series = crate::store::read_table(&dir.join("series.parquet"))
        .ok()
        .and_then(|t| super::tables::series_from_table(&t).ok())
        .map(|(_, avg)| avg)
        .unwrap_or_default();
    if let Some(((t0, v0), (t1, v1))) = accelerating(&series) {
        return Err(refuse(format!(
            "it ends accelerating (mean v_x {v0:.4} → {v1:.4} σ/τ over t = {t0:.1}–{t1:.1} τ): no steady state to continue from"
        )));
    }
    let rec = serde_json::json!({
        "key": key,
        "point": parent.label(),
        "index": parent.index,
        "coords": parent.coords.iter().map(|(k, v)| (k.clone(), v.to_string())).collect::<std::collections::BTreeMap<_, _>>(),
        "t_end": sim.time(),
        "steps": sim.steps(),
        "end_flow": { "state": state, "check": c },
    });
    Ok((ck, rec))
}

/// How a continuation's tangential contact histories started, for `info.continued_from`:
/// `"carried"` from the parent or `"reset"` to zero, and why. `carried` is the engine's answer
/// ([`crate::dem::Simulation::carry_tangential_history`]); the reason names what the rule saw.
pub fn contact_histories(
    carried: bool,
    child: &RunSpec,
    parent: &RunSpec,
) -> (&'static str, String) {
    let (c, p) = (child.contact_law(), parent.contact_law());
    if carried {
        return ("carried", "k_t and μ are the parent's".into());
    }
    let mut differ = Vec::new();
    if c.kt.to_bits() != p.kt.to_bits() {
        differ.push(format!("k_t = {} (the parent's {})", c.kt, p.kt));
    }
    if c.mu.to_bits() != p.mu.to_bits() {
        differ.push(format!("μ = {} (the parent's {})", c.mu, p.mu));
    }
    let why = if differ.is_empty() {
        "no tangential spring to carry (μ = 0, or k_t = γ_t = 0)".to_string()
    } else {
        format!("another tangential law: {}", differ.join(", "))
    };
    ("reset", why)
}

/// The end state of a finished run, for its entry's [`END_STATE_FILE`].
pub fn end_state_bytes(out: &SimOutput) -> &[u8] {
    &out.end_state.data
}
