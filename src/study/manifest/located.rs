//! Located errors: byte offsets of toml's spanned document turned into lines and dotted keys.
use super::{caps, ManifestError};
use std::ops::Range;
use std::path::Path;
use toml::de::{DeTable, DeValue};
use toml::Spanned;

/// Byte offset → 1-based line.
pub(super) fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

pub(super) struct Doc<'a> {
    pub(super) text: &'a str,
    pub(super) root: Spanned<DeTable<'a>>,
}

impl<'a> Doc<'a> {
    pub(super) fn get(&self, path: &[&str]) -> Option<&Spanned<DeValue<'a>>> {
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
    pub(super) fn line(&self, path: &[&str]) -> usize {
        for n in (1..=path.len()).rev() {
            if let Some(v) = self.get(&path[..n]) {
                return line_of(self.text, v.span().start);
            }
        }
        1
    }
    /// The dotted key whose value span contains `offset` most tightly.
    pub(super) fn key_at(&self, offset: usize) -> Option<String> {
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

pub(super) fn file_name(path: &Path) -> String {
    path.display().to_string()
}

/// Turn a serde error (from the file text) into a located [`ManifestError`].
pub(super) fn serde_err(
    file: &str,
    doc: Option<&Doc<'_>>,
    text: &str,
    e: &toml::de::Error,
) -> ManifestError {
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
    // A duplicate key (the document does not parse): the span is the repeated key; name it
    // with the table header above it.
    if let (Some(s), true) = (&span, msg.contains("duplicate key")) {
        let k = text
            .get(s.clone())
            .unwrap_or("")
            .trim()
            .trim_matches('"')
            .to_string();
        if !k.is_empty() {
            let header = text[..s.start.min(text.len())]
                .lines()
                .rev()
                .map(str::trim)
                .find(|l| l.starts_with('[') && !l.starts_with("[["))
                .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_string());
            key = match header {
                Some(h) if !h.is_empty() => format!("{h}.{k}"),
                _ => k,
            };
        }
        return ManifestError::At {
            file: file.into(),
            line,
            key: key.clone(),
            msg: format!("duplicate key `{key}`: each key may be given once ({msg})"),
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
    // A number of the wrong kind or beyond TOML's integers: the allowed range, not serde's types.
    let numeric = [
        "invalid type: integer",
        "invalid type: floating point",
        "invalid value: integer",
        "value was too large",
    ]
    .iter()
    .any(|w| msg.contains(w));
    if let (true, Some(range)) = (numeric, numeric_range(&key)) {
        let written = span
            .as_ref()
            .and_then(|s| text.get(s.clone()))
            .map(str::trim)
            .filter(|w| !w.is_empty() && w.len() <= 40)
            .unwrap_or("the value");
        return ManifestError::At {
            file: file.into(),
            line,
            key,
            msg: format!("{written} must be {range}"),
        };
    }
    ManifestError::At {
        file: file.into(),
        line,
        key,
        msg,
    }
}

/// The allowed values of the manifest's numeric keys whose type errors serde would word in its
/// own types (`i64`, `u64`, `i128`); docs/manifest.md has the same ranges.
fn numeric_range(key: &str) -> Option<String> {
    Some(match key {
        "run.replicas" => format!("a whole number in 1..={}", super::schema::MAX_REPLICAS),
        "scene.seed" => {
            "a whole number in 0..=9223372036854775807 (2^63 − 1, the largest TOML integer)".into()
        }
        "scene.L" => "a number in [4, 100000] (σ)".into(),
        "scene.H" => "a number in (0, 100000] (σ)".into(),
        "scene.theta_deg" => "a number in (0, 90) (degrees)".into(),
        "run.dt" => "a number in (0, 1) (τ)".into(),
        _ => return None,
    })
}

pub(super) fn too_big(path: &Path, len: u64) -> ManifestError {
    ManifestError::At {
        file: file_name(path),
        line: 1,
        key: "(document)".into(),
        msg: format!(
            "the file has {len} bytes: a manifest may have at most {} (1 MiB)",
            caps::FILE_BYTES
        ),
    }
}
