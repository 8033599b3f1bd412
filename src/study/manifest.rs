//! Study manifests: TOML → validated sections, with errors that name file, line, key and range.
//!
//! Parsing is two-pass: serde (`deny_unknown_fields`) gives types and unknown keys with spans; a
//! second pass checks value ranges and locates the offending key's line through toml's spanned
//! document ([`toml::de::DeTable`]). Grid points are validated the same way, an error naming the
//! line of the grid value that produced it.
#![doc = include_str!("../../docs/manifest.md")]
use crate::report::ReportSettings;
use serde::{Deserialize, Serialize};
use std::ops::Range;
use std::path::{Path, PathBuf};
use toml::de::{DeTable, DeValue};
use toml::Spanned;

/// A manifest problem, located in its file.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        source: std::io::Error,
    },
    /// `file:line: key: message` — the key is the dotted path (`scene.theta_deg`).
    #[error("{file}:{line}: `{key}`: {msg}")]
    At {
        file: String,
        line: usize,
        key: String,
        msg: String,
    },
}

impl ManifestError {
    pub fn line(&self) -> Option<usize> {
        match self {
            ManifestError::At { line, .. } => Some(*line),
            _ => None,
        }
    }
}

/// `[study]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct StudySection {
    pub name: String,
    #[serde(default)]
    pub description: String,
}

/// `[model]` (defaults: docs/manifest.md).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelSection {
    pub kn: f64,
    pub kt_over_kn: f64,
    pub restitution: Option<f64>,
    pub gamma_n: Option<f64>,
    pub gamma_t: f64,
    pub mu: f64,
    pub inertia_factor: f64,
    pub polydispersity: f64,
}
impl Default for ModelSection {
    fn default() -> Self {
        ModelSection {
            kn: 2e5,
            kt_over_kn: 2.0 / 7.0,
            restitution: None,
            gamma_n: None,
            gamma_t: 0.0,
            mu: 0.5,
            inertia_factor: 0.1,
            polydispersity: 0.0,
        }
    }
}

/// Start state of the flowing disks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Start {
    /// Disordered loose packing with small random velocities.
    Random,
    /// Disordered packing with the Bagnold profile of `bagnold_amplitude`.
    Bagnold,
    /// Disordered packing with the flow the measured rheology predicts for θ, H, e, μ and the
    /// base, and the crystallisation watchdog (docs/starts.md).
    Auto,
}

/// `[scene]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneSection {
    pub theta_deg: f64,
    #[serde(rename = "H")]
    pub h: f64,
    #[serde(rename = "L")]
    pub l: f64,
    pub bc: crate::dem::BaseKind,
    pub seed: u64,
    pub start: Start,
    pub bagnold_amplitude: f64,
}
impl Default for SceneSection {
    fn default() -> Self {
        SceneSection {
            theta_deg: 22.0,
            h: 50.0,
            l: 20.0,
            bc: crate::dem::BaseKind::BC1,
            seed: 1,
            start: Start::Auto,
            bagnold_amplitude: 0.07,
        }
    }
}

/// Transient before averaging: a fixed length [τ] or `"auto"` (until steady, bounded).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Transient {
    Fixed(f64),
    Auto,
}

impl Serialize for Transient {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Transient::Fixed(x) => s.serialize_f64(*x),
            Transient::Auto => s.serialize_str("auto"),
        }
    }
}

impl<'de> Deserialize<'de> for Transient {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = Transient;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a time in τ (number ≥ 0) or \"auto\"")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Transient, E> {
                Ok(Transient::Fixed(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Transient, E> {
                Ok(Transient::Fixed(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Transient, E> {
                Ok(Transient::Fixed(v as f64))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Transient, E> {
                if v == "auto" {
                    Ok(Transient::Auto)
                } else {
                    Err(E::invalid_value(serde::de::Unexpected::Str(v), &self))
                }
            }
        }
        d.deserialize_any(V)
    }
}

/// `[run]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunSection {
    pub dt: f64,
    pub transient: Transient,
    pub transient_max: f64,
    pub steady_window: f64,
    pub steady_check: f64,
    pub average: f64,
    pub sample_dt: f64,
    pub series_dt: f64,
    pub snapshot_dt: f64,
    pub block: f64,
    pub skin: f64,
    pub min_steps_per_collision: f64,
    pub max_overlap: f64,
}
impl Default for RunSection {
    fn default() -> Self {
        RunSection {
            dt: 1e-4,
            transient: Transient::Auto,
            transient_max: 3000.0,
            steady_window: 200.0,
            steady_check: 50.0,
            average: 500.0,
            sample_dt: 0.05,
            series_dt: 0.5,
            snapshot_dt: 10.0,
            block: 10.0,
            skin: 0.3,
            min_steps_per_collision: 20.0,
            max_overlap: 0.1,
        }
    }
}

/// `[measure]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct MeasureSection {
    pub dy_fine: f64,
    pub dy: f64,
    pub bottom: f64,
    pub bulk_from_base: f64,
    pub bulk_from_surface: f64,
    pub psi6_crystal: f64,
}
impl Default for MeasureSection {
    fn default() -> Self {
        MeasureSection {
            dy_fine: 0.25,
            dy: 1.0,
            bottom: 10.0,
            bulk_from_base: 15.0,
            bulk_from_surface: 15.0,
            psi6_crystal: 0.7,
        }
    }
}

/// The sections that a grid point may change: everything that defines one run.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PointSections {
    #[serde(default)]
    pub model: ModelSection,
    #[serde(default)]
    pub scene: SceneSection,
    #[serde(default)]
    pub run: RunSection,
    #[serde(default)]
    pub measure: MeasureSection,
}

/// The whole file as serde sees it (grid kept raw; it is expanded with spans in [`Manifest::points`]).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ManifestFile {
    study: StudySection,
    #[serde(default)]
    #[allow(dead_code)]
    model: ModelSection,
    #[serde(default)]
    #[allow(dead_code)]
    scene: SceneSection,
    #[serde(default)]
    #[allow(dead_code)]
    run: RunSection,
    #[serde(default)]
    #[allow(dead_code)]
    measure: MeasureSection,
    #[serde(default)]
    report: ReportSettings,
    #[serde(default)]
    #[allow(dead_code)]
    grid: Option<toml::Table>,
}

/// A grid axis or include key: its dotted path and where it is written.
#[derive(Debug, Clone)]
pub struct Axis {
    pub path: String,
    pub values: Vec<toml::Value>,
    /// Line of each value.
    pub lines: Vec<usize>,
}

/// One expanded grid point, before resolution: its sections and which value came from where.
#[derive(Debug, Clone)]
pub struct RawPoint {
    pub sections: PointSections,
    /// (dotted path, value, line) for each coordinate set by the grid or an include entry.
    pub set: Vec<(String, toml::Value, usize)>,
}

/// A parsed, validated manifest.
#[derive(Debug, Clone)]
pub struct Manifest {
    pub path: PathBuf,
    pub text: String,
    pub study: StudySection,
    pub report: ReportSettings,
    /// The base sections (before grid overrides).
    pub base: PointSections,
    /// Coordinate paths, in manifest order: grid axes, then keys only `include` sets.
    pub axes: Vec<String>,
    /// The expanded, validated points, in plan order.
    pub points: Vec<RawPoint>,
}

const GRID_SECTIONS: &[&str] = &["model", "scene", "run", "measure"];

/// Byte offset → 1-based line.
fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

struct Doc<'a> {
    text: &'a str,
    root: Spanned<DeTable<'a>>,
}

impl<'a> Doc<'a> {
    fn get(&self, path: &[&str]) -> Option<&Spanned<DeValue<'a>>> {
        let mut table = self.root.get_ref();
        let mut found = None;
        for (i, p) in path.iter().enumerate() {
            let v = table.get(*p)?;
            if i + 1 < path.len() {
                table = v.get_ref().as_table()?;
            }
            found = Some(v);
        }
        found
    }
    /// Line of a key's value; falls back to its section header, then line 1.
    fn line(&self, path: &[&str]) -> usize {
        for n in (1..=path.len()).rev() {
            if let Some(v) = self.get(&path[..n]) {
                return line_of(self.text, v.span().start);
            }
        }
        1
    }
    /// The dotted key whose value span contains `offset` most tightly.
    fn key_at(&self, offset: usize) -> Option<String> {
        fn walk(t: &DeTable<'_>, prefix: &str, off: usize, best: &mut Option<(usize, String)>) {
            for (k, v) in t.iter() {
                let name = if prefix.is_empty() {
                    k.get_ref().to_string()
                } else {
                    format!("{prefix}.{}", k.get_ref())
                };
                let (ks, vs) = (k.span(), v.span());
                let span = ks.start.min(vs.start)..vs.end.max(ks.end);
                if span.contains(&off) || (off == span.end && span.is_empty()) {
                    let w = span.end - span.start;
                    if best.as_ref().is_none_or(|(bw, _)| w <= *bw) {
                        *best = Some((w, name.clone()));
                    }
                }
                if let Some(sub) = v.get_ref().as_table() {
                    walk(sub, &name, off, best);
                }
            }
        }
        let mut best = None;
        walk(self.root.get_ref(), "", offset, &mut best);
        best.map(|(_, n)| n)
    }
}

fn file_name(path: &Path) -> String {
    path.display().to_string()
}

/// Turn a serde error (from the file text) into a located [`ManifestError`].
fn serde_err(file: &str, doc: Option<&Doc<'_>>, text: &str, e: &toml::de::Error) -> ManifestError {
    let span: Option<Range<usize>> = e.span();
    let line = span.as_ref().map_or(1, |s| line_of(text, s.start));
    let mut key = span
        .as_ref()
        .and_then(|s| doc.and_then(|d| d.key_at(s.start)))
        .unwrap_or_else(|| "(document)".into());
    let msg = e.message().trim().to_string();
    // A missing field: the span is its table; name table.field.
    if let Some(field) = msg
        .strip_prefix("missing field `")
        .and_then(|r| r.split('`').next())
    {
        let whole = span
            .as_ref()
            .is_none_or(|s| s.start == 0 && s.end >= text.trim_end().len());
        key = if whole {
            field.to_string()
        } else {
            format!("{key}.{field}")
        };
        return ManifestError::At {
            file: file.into(),
            line,
            key,
            msg,
        };
    }
    // For an unknown field the span is the key itself; name it exactly.
    if let (Some(s), true) = (&span, msg.starts_with("unknown field")) {
        let k = text
            .get(s.clone())
            .unwrap_or("")
            .trim_matches('"')
            .to_string();
        if !k.is_empty() {
            key = match key.rsplit_once('.') {
                Some((parent, _)) if !key.ends_with(&k) => format!("{parent}.{k}"),
                _ => key,
            };
        }
    }
    ManifestError::At {
        file: file.into(),
        line,
        key,
        msg,
    }
}

/// One out-of-range value: dotted key, value shown, allowed range.
struct Issue {
    key: &'static str,
    value: String,
    allowed: String,
}

fn check(issues: &mut Vec<Issue>, key: &'static str, v: f64, ok: bool, allowed: &str) {
    if !ok || !v.is_finite() {
        issues.push(Issue {
            key,
            value: format!("{v}"),
            allowed: allowed.into(),
        });
    }
}

/// `a` is a whole multiple (≥ 1) of `b` to 1e-9 relative.
pub fn is_multiple(a: f64, b: f64) -> bool {
    if !(a > 0.0 && b > 0.0) {
        return false;
    }
    let r = a / b;
    r.round() >= 1.0 && (r - r.round()).abs() <= 1e-9 * r.max(1.0)
}

/// Range and consistency checks of one point's sections (the allowed ranges of docs/manifest.md).
fn range_issues(p: &PointSections) -> Vec<Issue> {
    let mut v = Vec::new();
    let m = &p.model;
    check(&mut v, "model.kn", m.kn, m.kn > 0.0, "must be > 0 (m g/σ)");
    check(
        &mut v,
        "model.kt_over_kn",
        m.kt_over_kn,
        m.kt_over_kn >= 0.0,
        "must be ≥ 0",
    );
    match (m.restitution, m.gamma_n) {
        (Some(_), Some(g)) => v.push(Issue {
            key: "model.gamma_n",
            value: format!("{g}"),
            allowed: "give either `model.restitution` or `model.gamma_n`, not both".into(),
        }),
        (Some(e), None) => check(
            &mut v,
            "model.restitution",
            e,
            e > 0.0 && e <= 1.0,
            "must be in (0, 1]",
        ),
        (None, Some(g)) => {
            // Underdamped disk–disk pair (m_eff = 1/2): γ_n² < 4 k_n/m_eff.
            let gmax = (8.0 * m.kn).sqrt();
            check(
                &mut v,
                "model.gamma_n",
                g,
                g >= 0.0 && g < gmax,
                &format!("must be in [0, {gmax:.6}) (underdamped: γ_n < 2√(2 k_n))"),
            );
        }
        (None, None) => {}
    }
    check(
        &mut v,
        "model.gamma_t",
        m.gamma_t,
        m.gamma_t >= 0.0,
        "must be ≥ 0 (τ⁻¹)",
    );
    check(&mut v, "model.mu", m.mu, m.mu >= 0.0, "must be ≥ 0");
    check(
        &mut v,
        "model.inertia_factor",
        m.inertia_factor,
        m.inertia_factor > 0.0 && m.inertia_factor <= 0.5,
        "must be in (0, 0.5]",
    );
    check(
        &mut v,
        "model.polydispersity",
        m.polydispersity,
        (0.0..0.5).contains(&m.polydispersity),
        "must be in [0, 0.5)",
    );
    let s = &p.scene;
    check(
        &mut v,
        "scene.theta_deg",
        s.theta_deg,
        s.theta_deg > 0.0 && s.theta_deg < 90.0,
        "must be in (0, 90) degrees",
    );
    check(
        &mut v,
        "scene.H",
        s.h,
        s.h > 0.0 && s.h <= 1e5,
        "must be in (0, 100000] (σ)",
    );
    let unit = match s.bc {
        crate::dem::BaseKind::BC1 => 2.0,
        crate::dem::BaseKind::BC2 => 1.0,
    };
    check(
        &mut v,
        "scene.L",
        s.l,
        s.l >= 4.0 && is_multiple(s.l, unit),
        &format!(
            "must be ≥ 4 and a multiple of the base disk diameter {unit} for {:?}",
            s.bc
        ),
    );
    check(
        &mut v,
        "scene.bagnold_amplitude",
        s.bagnold_amplitude,
        s.bagnold_amplitude >= 0.0,
        "must be ≥ 0 (σ^-1/2 τ⁻¹)",
    );
    let r = &p.run;
    check(
        &mut v,
        "run.dt",
        r.dt,
        r.dt > 0.0 && r.dt < 1.0,
        "must be in (0, 1) τ",
    );
    if let Transient::Fixed(t) = r.transient {
        check(
            &mut v,
            "run.transient",
            t,
            t >= 0.0,
            "must be ≥ 0 τ or \"auto\"",
        );
    }
    check(
        &mut v,
        "run.transient_max",
        r.transient_max,
        r.transient_max > 0.0,
        "must be > 0 τ",
    );
    check(
        &mut v,
        "run.steady_window",
        r.steady_window,
        r.steady_window > 0.0,
        "must be > 0 τ",
    );
    if r.transient == Transient::Auto {
        check(
            &mut v,
            "run.steady_window",
            r.steady_window,
            r.steady_window <= r.transient_max,
            &format!(
                "must be ≤ run.transient_max = {} for an \"auto\" transient",
                r.transient_max
            ),
        );
    }
    check(
        &mut v,
        "run.steady_check",
        r.steady_check,
        r.steady_check > 0.0,
        "must be > 0 τ",
    );
    for (key, x) in [
        ("run.sample_dt", r.sample_dt),
        ("run.series_dt", r.series_dt),
        ("run.snapshot_dt", r.snapshot_dt),
    ] {
        check(
            &mut v,
            key,
            x,
            is_multiple(x, r.dt),
            &format!("must be a positive whole multiple of run.dt = {}", r.dt),
        );
    }
    check(
        &mut v,
        "run.block",
        r.block,
        is_multiple(r.block, r.sample_dt),
        &format!(
            "must be a positive whole multiple of run.sample_dt = {}",
            r.sample_dt
        ),
    );
    check(
        &mut v,
        "run.average",
        r.average,
        r.average > 0.0 && r.average >= 2.0 * r.block,
        &format!("must be ≥ 2 blocks (2 × run.block = {})", 2.0 * r.block),
    );
    check(&mut v, "run.skin", r.skin, r.skin > 0.0, "must be > 0 σ");
    check(
        &mut v,
        "run.min_steps_per_collision",
        r.min_steps_per_collision,
        r.min_steps_per_collision > 0.0,
        "must be > 0",
    );
    check(
        &mut v,
        "run.max_overlap",
        r.max_overlap,
        r.max_overlap > 0.0 && r.max_overlap < 1.0,
        "must be in (0, 1)",
    );
    let ms = &p.measure;
    check(
        &mut v,
        "measure.dy_fine",
        ms.dy_fine,
        ms.dy_fine > 0.0,
        "must be > 0 σ",
    );
    check(
        &mut v,
        "measure.dy",
        ms.dy,
        is_multiple(ms.dy, ms.dy_fine),
        &format!(
            "must be a positive whole multiple of measure.dy_fine = {}",
            ms.dy_fine
        ),
    );
    check(
        &mut v,
        "measure.bottom",
        ms.bottom,
        ms.bottom >= 0.0,
        "must be ≥ 0 σ",
    );
    check(
        &mut v,
        "measure.bulk_from_base",
        ms.bulk_from_base,
        ms.bulk_from_base >= 0.0,
        "must be ≥ 0 σ",
    );
    check(
        &mut v,
        "measure.bulk_from_surface",
        ms.bulk_from_surface,
        ms.bulk_from_surface >= 0.0,
        "must be ≥ 0 σ",
    );
    check(
        &mut v,
        "measure.psi6_crystal",
        ms.psi6_crystal,
        ms.psi6_crystal > 0.0 && ms.psi6_crystal <= 1.0,
        "must be in (0, 1]",
    );
    v
}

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

fn set_path(root: &mut toml::Table, path: &str, value: toml::Value) {
    let (sec, key) = path.split_once('.').expect("validated path");
    let entry = root
        .entry(sec.to_string())
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    if let toml::Value::Table(t) = entry {
        t.insert(key.to_string(), value);
    }
}

impl Manifest {
    /// Read and validate a manifest file.
    pub fn load(path: &Path) -> Result<Manifest, ManifestError> {
        let text = std::fs::read_to_string(path).map_err(|source| ManifestError::Io {
            file: file_name(path),
            source,
        })?;
        Manifest::parse(path, text)
    }

    /// Validate manifest text; `path` is used in messages.
    pub fn parse(path: &Path, text: String) -> Result<Manifest, ManifestError> {
        let file = file_name(path);
        let doc = match DeTable::parse(&text) {
            Ok(root) => Doc { text: &text, root },
            Err(e) => return Err(serde_err(&file, None, &text, &e)),
        };
        let mf: ManifestFile =
            toml::from_str(&text).map_err(|e| serde_err(&file, Some(&doc), &text, &e))?;
        let name_ok = !mf.study.name.is_empty()
            && mf
                .study
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if !name_ok {
            return Err(ManifestError::At {
                file,
                line: doc.line(&["study", "name"]),
                key: "study.name".into(),
                msg: format!("{:?} is not a valid name: use letters, digits, `_` and `-` (it names reports/<name>/)", mf.study.name),
            });
        }
        for (key, x) in [
            ("report.density_tol", mf.report.density_tol),
            ("report.dq_ratio_max", mf.report.dq_ratio_max),
            ("report.stress_ratio_tol", mf.report.stress_ratio_tol),
        ] {
            if !(x >= 0.0 && x.is_finite()) {
                let parts: Vec<&str> = key.split('.').collect();
                return Err(ManifestError::At {
                    file,
                    line: doc.line(&parts),
                    key: key.into(),
                    msg: format!("{x}: must be ≥ 0"),
                });
            }
        }
        // Base sections as a raw table (points override keys in it).
        let mut raw: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| serde_err(&file, Some(&doc), &text, &e))?;
        let grid = raw.remove("grid");
        raw.remove("study");
        raw.remove("report");
        let base_sections = Self::sections(&file, &doc, &raw, &[])?;

        let (axes, excludes, includes) = Self::grid_spec(&file, &doc, &text, grid.as_ref())?;
        // Validate each axis value on its own against the base, so a bad value names its own line.
        for ax in &axes {
            for (v, line) in ax.values.iter().zip(&ax.lines) {
                Self::sections(&file, &doc, &raw, &[(ax.path.clone(), v.clone(), *line)])?;
            }
        }
        let mut coord_paths: Vec<String> = axes.iter().map(|a| a.path.clone()).collect();
        for inc in &includes {
            for (p, _, _) in inc {
                if !coord_paths.contains(p) {
                    coord_paths.push(p.clone());
                }
            }
        }
        // Cartesian product, first axis slowest.
        let mut combos: Vec<Vec<(String, toml::Value, usize)>> = vec![Vec::new()];
        for ax in &axes {
            let mut next = Vec::with_capacity(combos.len() * ax.values.len());
            for c in &combos {
                for (v, line) in ax.values.iter().zip(&ax.lines) {
                    let mut c2 = c.clone();
                    c2.push((ax.path.clone(), v.clone(), *line));
                    next.push(c2);
                }
            }
            combos = next;
        }
        combos.retain(|c| {
            !excludes.iter().any(|ex| {
                ex.iter()
                    .all(|(p, v, _)| c.iter().any(|(cp, cv, _)| cp == p && values_eq(cv, v)))
            })
        });
        combos.extend(includes);
        let mut points = Vec::new();
        let mut seen: Vec<PointSections> = Vec::new();
        for set in combos {
            let sections = Self::sections(&file, &doc, &raw, &set)?;
            if seen.contains(&sections) {
                continue;
            }
            seen.push(sections.clone());
            points.push(RawPoint { sections, set });
        }
        Ok(Manifest {
            path: path.to_path_buf(),
            text: text.clone(),
            study: mf.study,
            report: mf.report,
            base: base_sections,
            axes: coord_paths,
            points,
        })
    }

    /// Deserialize and range-check the base with `set` applied.
    fn sections(
        file: &str,
        doc: &Doc<'_>,
        raw: &toml::Table,
        set: &[(String, toml::Value, usize)],
    ) -> Result<PointSections, ManifestError> {
        let mut root = raw.clone();
        for (p, v, _) in set {
            set_path(&mut root, p, v.clone());
        }
        let grid_ctx = |key: &str| -> Option<(usize, String)> {
            set.iter()
                .find(|(p, _, _)| p == key)
                .map(|(p, v, line)| (*line, format!(" (grid value {p} = {})", value_text(v))))
        };
        let sections: PointSections =
            toml::Value::Table(root)
                .try_into()
                .map_err(|e: toml::de::Error| {
                    // Values set by the grid carry no span: attribute the error to the grid value.
                    let msg = e.message().trim().to_string();
                    if let Some((p, v, line)) = set.last() {
                        ManifestError::At {
                            file: file.into(),
                            line: *line,
                            key: p.clone(),
                            msg: format!("grid value {}: {msg}", value_text(v)),
                        }
                    } else {
                        ManifestError::At {
                            file: file.into(),
                            line: 1,
                            key: "(document)".into(),
                            msg,
                        }
                    }
                })?;
        if let Some(issue) = range_issues(&sections).into_iter().next() {
            let (line, ctx) = grid_ctx(issue.key).unwrap_or_else(|| {
                let parts: Vec<&str> = issue.key.split('.').collect();
                let written = doc.get(&parts).is_some();
                (
                    doc.line(&parts),
                    if written || !set.is_empty() {
                        String::new()
                    } else {
                        " (default value)".into()
                    },
                )
            });
            return Err(ManifestError::At {
                file: file.into(),
                line,
                key: issue.key.into(),
                msg: format!("{} {}{ctx}", issue.value, issue.allowed),
            });
        }
        Ok(sections)
    }

    /// Parse `[grid]`: axes (in manifest order), exclude and include point lists.
    #[allow(clippy::type_complexity)]
    fn grid_spec(
        file: &str,
        doc: &Doc<'_>,
        text: &str,
        grid: Option<&toml::Value>,
    ) -> Result<
        (
            Vec<Axis>,
            Vec<Vec<(String, toml::Value, usize)>>,
            Vec<Vec<(String, toml::Value, usize)>>,
        ),
        ManifestError,
    > {
        let Some(toml::Value::Table(grid)) = grid else {
            return Ok((Vec::new(), Vec::new(), Vec::new()));
        };
        let err = |line: usize, key: &str, msg: String| ManifestError::At {
            file: file.into(),
            line,
            key: key.into(),
            msg,
        };
        let check_path = |path: &str, line: usize| -> Result<(), ManifestError> {
            let ok = path.split_once('.').is_some_and(|(s, k)| {
                GRID_SECTIONS.contains(&s) && !k.is_empty() && !k.contains('.')
            });
            if !ok {
                return Err(err(line, path, format!("a grid key must be a parameter `section.key` with section one of {GRID_SECTIONS:?}")));
            }
            // Unknown keys: deserializing a default with this key set gives serde's message.
            let (sec, key) = path.split_once('.').unwrap_or_default();
            let mut t = toml::Table::new();
            let mut inner = toml::Table::new();
            let probe = match (sec, key) {
                ("scene", "bc") => toml::Value::String("BC1".into()),
                ("scene", "start") => toml::Value::String("random".into()),
                ("scene", "seed") => toml::Value::Integer(1),
                ("run", "transient") => toml::Value::String("auto".into()),
                _ => toml::Value::Float(1.0),
            };
            inner.insert(key.into(), probe);
            t.insert(sec.into(), toml::Value::Table(inner));
            if let Err(e) = toml::Value::Table(t).try_into::<PointSections>() {
                let m = e.message().trim().to_string();
                if m.contains("unknown field") {
                    return Err(err(
                        line,
                        path,
                        format!("grid over an unknown parameter: {m}"),
                    ));
                }
            }
            Ok(())
        };
        let mut axes = Vec::new();
        let mut excludes = Vec::new();
        let mut includes = Vec::new();
        let point_list =
            |name: &str| -> Result<Vec<Vec<(String, toml::Value, usize)>>, ManifestError> {
                let gline = doc.line(&["grid", name]);
                let Some(v) = grid.get(name) else {
                    return Ok(Vec::new());
                };
                let toml::Value::Array(items) = v else {
                    return Err(err(
                        gline,
                        &format!("grid.{name}"),
                        "must be a list of inline tables of grid coordinates".into(),
                    ));
                };
                let spanned = doc
                    .get(&["grid", name])
                    .and_then(|s| s.get_ref().as_array().map(|a| a.to_vec()));
                let mut out = Vec::new();
                for (i, it) in items.iter().enumerate() {
                    let line = spanned
                        .as_ref()
                        .and_then(|a| a.get(i))
                        .map_or(gline, |s| line_of(text, s.span().start));
                    let toml::Value::Table(t) = it else {
                        return Err(err(line, &format!("grid.{name}"), format!("entry {i} must be an inline table like {{ \"scene.theta_deg\" = 22.0 }}")));
                    };
                    if t.is_empty() {
                        return Err(err(
                            line,
                            &format!("grid.{name}"),
                            format!("entry {i} is empty"),
                        ));
                    }
                    let mut pt = Vec::new();
                    for (k, v) in t {
                        check_path(k, line)?;
                        pt.push((k.clone(), v.clone(), line));
                    }
                    out.push(pt);
                }
                Ok(out)
            };
        // Axes in manifest order (toml's map is sorted; the spans give the order).
        let mut keys: Vec<(usize, String)> = grid
            .keys()
            .filter(|k| *k != "exclude" && *k != "include")
            .map(|k| {
                (
                    doc.get(&["grid", k]).map_or(0, |s| s.span().start),
                    k.clone(),
                )
            })
            .collect();
        keys.sort();
        for (_, k) in keys {
            let line = doc.line(&["grid", &k]);
            check_path(&k, line)?;
            let toml::Value::Array(vals) = &grid[&k] else {
                return Err(err(
                    line,
                    &k,
                    "a grid entry must be a list of values".into(),
                ));
            };
            if vals.is_empty() {
                return Err(err(
                    line,
                    &k,
                    "empty grid list: give at least one value".into(),
                ));
            }
            let spanned = doc
                .get(&["grid", &k])
                .and_then(|s| s.get_ref().as_array().map(|a| a.to_vec()));
            let lines = (0..vals.len())
                .map(|i| {
                    spanned
                        .as_ref()
                        .and_then(|a| a.get(i))
                        .map_or(line, |s| line_of(text, s.span().start))
                })
                .collect();
            for (i, v) in vals.iter().enumerate() {
                if matches!(v, toml::Value::Array(_) | toml::Value::Table(_)) {
                    return Err(err(
                        line,
                        &k,
                        format!("grid value {i} must be a scalar, not {}", v.type_str()),
                    ));
                }
            }
            axes.push(Axis {
                path: k,
                values: vals.clone(),
                lines,
            });
        }
        for ex in point_list("exclude")? {
            for (p, _, line) in &ex {
                if !axes.iter().any(|a| &a.path == p) {
                    return Err(err(
                        *line,
                        p,
                        "an exclude entry may only name grid axes".into(),
                    ));
                }
            }
            excludes.push(ex);
        }
        includes.extend(point_list("include")?);
        Ok((axes, excludes, includes))
    }
}
