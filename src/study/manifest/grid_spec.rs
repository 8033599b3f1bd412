//! The `[grid]` table as written: axes (in manifest order, with the line of every value), the
//! `exclude` and `include` point lists, and the checks that need nothing but the table itself.
use super::grid::{value_text, values_eq};
use super::located::{line_of, Doc};
use super::schema::PointSections;
use super::{caps, Axis, ManifestError};

/// Sections a grid key may name.
const GRID_SECTIONS: &[&str] = &["model", "scene", "run", "measure"];

/// One `exclude` or `include` entry: (dotted path, value, line) per key.
pub type Entry = Vec<(String, toml::Value, usize)>;

/// `[grid]` as written.
#[derive(Debug, Clone, Default)]
pub struct GridSpec {
    pub axes: Vec<Axis>,
    pub excludes: Vec<Entry>,
    pub includes: Vec<Entry>,
}

fn err(file: &str, line: usize, key: &str, msg: String) -> ManifestError {
    ManifestError::At {
        file: file.into(),
        line,
        key: key.into(),
        msg,
    }
}

/// A grid key must be a known parameter `section.key`.
fn check_path(file: &str, path: &str, line: usize) -> Result<(), ManifestError> {
    let ok = path
        .split_once('.')
        .is_some_and(|(s, k)| GRID_SECTIONS.contains(&s) && !k.is_empty() && !k.contains('.'));
    if !ok {
        return Err(err(
            file,
            line,
            path,
            format!(
                "a grid key must be a parameter `section.key` with section one of {GRID_SECTIONS:?}"
            ),
        ));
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
                file,
                line,
                path,
                format!("grid over an unknown parameter: {m}"),
            ));
        }
    }
    Ok(())
}

/// `grid.exclude` or `grid.include`: a list of inline tables of grid coordinates.
fn point_list(
    file: &str,
    doc: &Doc<'_>,
    grid: &toml::Table,
    name: &str,
) -> Result<Vec<Entry>, ManifestError> {
    let gline = doc.line(&["grid", name]);
    let Some(v) = grid.get(name) else {
        return Ok(Vec::new());
    };
    let toml::Value::Array(items) = v else {
        return Err(err(
            file,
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
            .map_or(gline, |s| line_of(doc.text, s.span().start));
        let toml::Value::Table(t) = it else {
            return Err(err(
                file,
                line,
                &format!("grid.{name}"),
                format!(
                    "entry #{} must be an inline table like {{ \"scene.theta_deg\" = 22.0 }}",
                    i + 1
                ),
            ));
        };
        if t.is_empty() {
            return Err(err(
                file,
                line,
                &format!("grid.{name}"),
                format!("entry #{} is empty", i + 1),
            ));
        }
        let mut pt = Vec::new();
        for (k, v) in t {
            check_path(file, k, line)?;
            pt.push((k.clone(), v.clone(), line));
        }
        out.push(pt);
    }
    Ok(out)
}

/// One axis `"section.key" = [values]`, with the line of each value.
fn axis(file: &str, doc: &Doc<'_>, grid: &toml::Table, k: &str) -> Result<Axis, ManifestError> {
    let line = doc.line(&["grid", k]);
    if let toml::Value::Table(t) = &grid[k] {
        if let Some(inner) = t.keys().next() {
            return Err(err(
                file,
                line,
                &format!("{k}.{inner}"),
                format!(
                    "a dotted grid key must be quoted: write \"{k}.{inner}\" = [...] (unquoted, TOML reads `{k}.{inner}` as a table `{k}` holding `{inner}`)"
                ),
            ));
        }
    }
    check_path(file, k, line)?;
    let toml::Value::Array(vals) = &grid[k] else {
        return Err(err(
            file,
            line,
            k,
            "a grid entry must be a list of values".into(),
        ));
    };
    if vals.is_empty() {
        return Err(err(
            file,
            line,
            k,
            "empty grid list: give at least one value".into(),
        ));
    }
    let spanned = doc
        .get(&["grid", k])
        .and_then(|s| s.get_ref().as_array().map(|a| a.to_vec()));
    let lines = (0..vals.len())
        .map(|i| {
            spanned
                .as_ref()
                .and_then(|a| a.get(i))
                .map_or(line, |s| line_of(doc.text, s.span().start))
        })
        .collect();
    for (i, v) in vals.iter().enumerate() {
        if matches!(v, toml::Value::Array(_) | toml::Value::Table(_)) {
            return Err(err(
                file,
                line,
                k,
                format!(
                    "value {} of the list (counting from 1) must be a number, string or boolean, not {}",
                    i + 1,
                    v.type_str()
                ),
            ));
        }
    }
    Ok(Axis {
        path: k.to_string(),
        values: vals.clone(),
        lines,
    })
}

/// Parse `[grid]`: axes (in manifest order), exclude and include point lists (their values are
/// checked against the axes by [`GridSpec::check_excludes`], the size by [`GridSpec::check_size`]).
pub(super) fn parse(
    file: &str,
    doc: &Doc<'_>,
    grid: Option<&toml::Value>,
) -> Result<GridSpec, ManifestError> {
    let Some(toml::Value::Table(grid)) = grid else {
        return Ok(GridSpec::default());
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
    let mut spec = GridSpec::default();
    for (_, k) in keys {
        spec.axes.push(axis(file, doc, grid, &k)?);
    }
    for ex in point_list(file, doc, grid, "exclude")? {
        for (p, _, line) in &ex {
            if !spec.axes.iter().any(|a| &a.path == p) {
                return Err(err(
                    file,
                    *line,
                    p,
                    "an exclude entry may only name grid axes".into(),
                ));
            }
        }
        spec.excludes.push(ex);
    }
    spec.includes = point_list(file, doc, grid, "include")?;
    Ok(spec)
}

impl GridSpec {
    /// Exclude values are coordinates: the type must fit (checked like a grid value) and the
    /// value must be one of the axis's (else the entry can match nothing: a typo).
    pub(super) fn check_excludes(&self, file: &str) -> Result<(), ManifestError> {
        for ex in &self.excludes {
            for (p, v, line) in ex {
                let Some(ax) = self.axes.iter().find(|a| &a.path == p) else {
                    continue;
                };
                // The axis values, and those include entries give this key.
                let mut known: Vec<&toml::Value> = ax.values.iter().collect();
                for inc in &self.includes {
                    known.extend(inc.iter().filter(|(q, _, _)| q == p).map(|(_, x, _)| x));
                }
                if known.iter().any(|x| values_eq(x, v)) {
                    continue;
                }
                let is_num =
                    |x: &toml::Value| matches!(x, toml::Value::Integer(_) | toml::Value::Float(_));
                let typed = known
                    .iter()
                    .any(|x| x.type_str() == v.type_str() || (is_num(x) && is_num(v)));
                let what = if typed {
                    "is not a value of the grid axis".to_string()
                } else {
                    format!(
                        "is a {}, the grid axis has {} values",
                        v.type_str(),
                        ax.values[0].type_str()
                    )
                };
                return Err(err(
                    file,
                    *line,
                    p,
                    format!(
                        "exclude value {} {what} ({}): the entry would match no point",
                        value_text(v),
                        known
                            .iter()
                            .map(|x| value_text(x))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Points of the cartesian product (`usize::MAX` when it overflows).
    pub fn n_product(&self) -> usize {
        self.axes
            .iter()
            .try_fold(1usize, |n, a| n.checked_mul(a.values.len()))
            .unwrap_or(usize::MAX)
    }

    /// At most [`caps::POINTS`] points, checked before anything is expanded.
    pub(super) fn check_size(&self, file: &str) -> Result<(), ManifestError> {
        let n_product = self.n_product();
        if n_product.saturating_add(self.includes.len()) <= caps::POINTS {
            return Ok(());
        }
        let line = self.axes.first().map_or(1, |a| a.lines[0]);
        Err(err(
            file,
            line,
            "grid",
            format!(
                "the grid has {} points ({}): at most {} per study",
                if n_product == usize::MAX {
                    "more than 2^64".to_string()
                } else {
                    n_product.to_string()
                },
                self.axes
                    .iter()
                    .map(|a| format!("{} × {}", a.values.len(), a.path))
                    .collect::<Vec<_>>()
                    .join(", "),
                caps::POINTS
            ),
        ))
    }
}
