//! Study manifests: TOML → validated sections, with errors that name file, line, key and range.
//!
//! Parsing is two-pass: serde (`deny_unknown_fields`, [`schema`]) gives types and unknown keys
//! with spans; a second pass checks value ranges ([`validate`]) and costs ([`caps`]) and locates
//! the offending key's line through toml's spanned document ([`located`]). Grid points
//! ([`grid_spec`], [`grid`]) are validated the same way, an error naming the line of the grid
//! value that produced it.
#![doc = include_str!("../../../docs/manifest.md")]
pub mod caps;
pub mod grid;
mod grid_spec;
mod located;
pub mod schema;
mod validate;

pub(crate) use grid::{copy_field, set_path};
pub use grid::{value_text, values_eq, Grid};
pub use schema::{
    Average, MeasureSection, ModelSection, PointSections, ReportSection, RunSection, SceneSection,
    Start, StudySection, Transient, DEFAULT_MAX_CPU_HOURS, MAX_REPLICAS,
};
pub use validate::is_multiple;

use located::{file_name, line_of, serde_err, too_big, Doc};
use schema::ManifestFile;
use std::path::{Path, PathBuf};
use toml::de::DeTable;
use validate::located_sections;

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
    /// `start = "continue"`: index (in plan order) of the point whose end state it starts from
    /// (see `study::continuation`).
    pub parent: Option<usize>,
}

/// A parsed, validated manifest.
#[derive(Debug, Clone)]
pub struct Manifest {
    pub path: PathBuf,
    pub text: String,
    pub study: StudySection,
    pub report: ReportSection,
    /// The base sections (before grid overrides).
    pub base: PointSections,
    /// Coordinate paths, in manifest order: grid axes, then keys only `include` sets (not
    /// `scene.parent` nor `run.replicas`: they say how a point starts and how often it runs,
    /// not where it is).
    pub axes: Vec<String>,
    /// The expanded, validated points, in plan order (built on demand: [`Manifest::point`]).
    pub grid: Grid,
}

impl Manifest {
    /// Read and validate a manifest file (at most [`caps::FILE_BYTES`]: a study manifest is a few
    /// kB, a larger file is a mistake, and its parse would hold it all in memory several times).
    pub fn load(path: &Path) -> Result<Manifest, ManifestError> {
        let io = |source| ManifestError::Io {
            file: file_name(path),
            source,
        };
        // Before opening: opening a FIFO blocks until some writer appears (probe of session 15).
        if !std::fs::metadata(path).map_err(io)?.is_file() {
            return Err(io(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "not a regular file (a directory, FIFO, socket or device): a manifest is a TOML file",
            )));
        }
        let f = std::fs::File::open(path).map_err(io)?;
        let len = f.metadata().map_err(io)?.len();
        if len > caps::FILE_BYTES {
            return Err(too_big(path, len));
        }
        let mut text = String::new();
        use std::io::Read;
        // `take`: the file may grow between the size check and the read.
        f.take(caps::FILE_BYTES + 1)
            .read_to_string(&mut text)
            .map_err(io)?;
        if text.len() as u64 > caps::FILE_BYTES {
            return Err(too_big(path, text.len() as u64));
        }
        Manifest::parse(path, text)
    }

    /// Number of points of the study (before replicas).
    pub fn n_points(&self) -> usize {
        self.grid.len()
    }

    /// Point `i` in plan order (`i < n_points()`).
    pub fn point(&self, i: usize) -> RawPoint {
        self.grid.point(i)
    }

    /// Every point in plan order, built one at a time.
    pub fn points(&self) -> impl Iterator<Item = RawPoint> + '_ {
        (0..self.n_points()).map(|i| self.point(i))
    }

    /// Validate manifest text; `path` is used in messages.
    pub fn parse(path: &Path, text: String) -> Result<Manifest, ManifestError> {
        let file = file_name(path);
        if text.len() as u64 > caps::FILE_BYTES {
            return Err(too_big(path, text.len() as u64));
        }
        if let Some(off) = text.find('\0') {
            return Err(ManifestError::At {
                file,
                line: line_of(&text, off),
                key: "(document)".into(),
                msg: "the file contains a NUL byte: not a text manifest".into(),
            });
        }
        let doc = match DeTable::parse(&text) {
            Ok(root) => Doc { text: &text, root },
            Err(e) => return Err(serde_err(&file, None, &text, &e)),
        };
        let mf: ManifestFile =
            toml::from_str(&text).map_err(|e| serde_err(&file, Some(&doc), &text, &e))?;
        check_header(&file, &doc, &mf)?;
        // Base sections as a raw table (points override keys in it).
        let mut raw: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| serde_err(&file, Some(&doc), &text, &e))?;
        let grid = raw.remove("grid");
        raw.remove("study");
        raw.remove("report");
        let base = located_sections(&file, &doc, &raw, &[])?;

        let spec = grid_spec::parse(&file, &doc, grid.as_ref())?;
        // Validate each axis value on its own against the base, so a bad value names its own line;
        // keep the sections each value gives (a point copies its coordinates' fields from them).
        let mut single: Vec<Vec<PointSections>> = Vec::with_capacity(spec.axes.len());
        for ax in &spec.axes {
            let mut per = Vec::with_capacity(ax.values.len());
            for (v, line) in ax.values.iter().zip(&ax.lines) {
                let set = [(ax.path.clone(), v.clone(), *line)];
                per.push(located_sections(&file, &doc, &raw, &set)?);
            }
            single.push(per);
        }
        spec.check_excludes(&file)?;
        spec.check_size(&file)?;
        let axes = coordinate_paths(&spec);
        let mut grid = Grid::expand(&file, &doc, raw, base.clone(), spec, single)?;
        if grid.may_continue() {
            // Continuation: every continuing point's parent, checked (docs/starts.md).
            let points: Vec<RawPoint> = (0..grid.len()).map(|i| grid.point(i)).collect();
            let key_line = |p: &RawPoint, key: &str| -> usize {
                p.set
                    .iter()
                    .find(|(q, _, _)| q == key)
                    .map(|(_, _, l)| *l)
                    .unwrap_or_else(|| {
                        let parts: Vec<&str> = key.split('.').collect();
                        doc.line(&parts)
                    })
            };
            let parents =
                crate::study::continuation::resolve(&file, grid.axes(), &axes, &points, &key_line)?;
            grid.set_parents(parents);
        }
        Ok(Manifest {
            path: path.to_path_buf(),
            text: text.clone(),
            study: mf.study,
            report: mf.report,
            base,
            axes,
            grid,
        })
    }
}

/// `[study]` and `[report]`: the name (it names a directory), the CPU-hour limit, thresholds.
fn check_header(file: &str, doc: &Doc<'_>, mf: &ManifestFile) -> Result<(), ManifestError> {
    let name_ok = !mf.study.name.is_empty()
        && mf.study.name.len() <= caps::NAME_LEN
        && mf
            .study
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if !name_ok {
        return Err(ManifestError::At {
            file: file.into(),
            line: doc.line(&["study", "name"]),
            key: "study.name".into(),
            msg: format!(
                "{:?} is not a valid name: 1 to {} letters, digits, `_` and `-` (it names reports/<name>/)",
                mf.study.name,
                caps::NAME_LEN
            ),
        });
    }
    let mch = mf.study.max_cpu_hours;
    if !(mch > 0.0 && mch.is_finite()) {
        return Err(ManifestError::At {
            file: file.into(),
            line: doc.line(&["study", "max_cpu_hours"]),
            key: "study.max_cpu_hours".into(),
            msg: format!("{mch}: must be > 0 and finite (CPU-hours)"),
        });
    }
    // Every threshold of the report: a NaN or negative one made its check read "≤ n/a … PASS"
    // (probe of session 15); |ψ6| lies in [0, 1].
    let r = &mf.report;
    for (key, x, max) in [
        ("report.density_tol", r.density_tol, f64::INFINITY),
        ("report.dq_ratio_max", r.dq_ratio_max, f64::INFINITY),
        ("report.stress_ratio_tol", r.stress_ratio_tol, f64::INFINITY),
        ("report.bagnold_tol", r.bagnold_tol, f64::INFINITY),
        ("report.collapse_tol", r.collapse_tol, f64::INFINITY),
        ("report.f3_tol", r.f3_tol, f64::INFINITY),
        ("report.spin_tol", r.spin_tol, f64::INFINITY),
        ("report.psi6_max", r.psi6_max, 1.0),
        (
            "report.bagnold_profile_tol",
            r.bagnold_profile_tol,
            f64::INFINITY,
        ),
        ("report.energy_tol", r.energy_tol, f64::INFINITY),
    ] {
        let Some(x) = x else { continue };
        if !(x >= 0.0 && x.is_finite() && x <= max) {
            let parts: Vec<&str> = key.split('.').collect();
            return Err(ManifestError::At {
                file: file.into(),
                line: doc.line(&parts),
                key: key.into(),
                msg: if max.is_finite() {
                    format!("{x}: must be in [0, {max}]")
                } else {
                    format!("{x}: must be ≥ 0 and finite")
                },
            });
        }
    }
    Ok(())
}

/// Coordinate paths: the grid axes, then the keys only `include` entries set, except those that
/// do not place a point: `scene.parent` and `scene.continue_along` (where it starts from;
/// `scene.start` tells the points apart) and `run.replicas` (how often it runs; the replica index
/// is its own coordinate).
fn coordinate_paths(spec: &grid_spec::GridSpec) -> Vec<String> {
    let mut paths: Vec<String> = spec.axes.iter().map(|a| a.path.clone()).collect();
    for inc in &spec.includes {
        for (p, _, _) in inc {
            let placing = !matches!(
                p.as_str(),
                "scene.parent" | "scene.continue_along" | "run.replicas"
            );
            if placing && !paths.contains(p) {
                paths.push(p.clone());
            }
        }
    }
    paths
}
