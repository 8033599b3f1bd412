//! Which code produced a cache entry, and what changed since.
//!
//! build.rs hashes the tokens of each stage's set of files (rule in src/cache/tokens.rs and
//! docs/pipeline.md) and embeds, per set, the fingerprint and every member file's item hashes.
//! Each entry's `meta.json` keeps that per-file record ([`CodeRecord`]), so when a key changed
//! because the code did, `plan` and `run` can name the files (and items) whose tokens differ, the
//! files added to or removed from the set, and items that left the set for a file outside it.
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// One stage's set of files, as built into this binary.
#[derive(Debug)]
pub struct StageCode {
    pub name: &'static str,
    pub fingerprint: &'static str,
    pub files: &'static [MemberFile],
    /// Names (or `module …`) bound to their module because they are ambiguous, with why.
    pub ambiguous: &'static [(&'static str, &'static str)],
}

/// A member file: `tokens` hashes what it contributes; `items` are `"id token label"` (12-hex
/// hashes; `id` differs from `token` when the item is bound to its module); `imports` count.
#[derive(Debug)]
pub struct MemberFile {
    pub path: &'static str,
    pub tokens: &'static str,
    pub items: &'static [&'static str],
    pub imports: &'static [&'static str],
}

/// Any source file of the crate: its items as `"token label"`.
#[derive(Debug)]
pub struct SourceFile {
    pub path: &'static str,
    pub items: &'static [&'static str],
}

include!(concat!(env!("OUT_DIR"), "/code_fingerprints.rs"));

/// The built-in set `name` (`SIM`, `SIM_AUTO`, `PROFILE`).
pub fn stage(name: &str) -> &'static StageCode {
    STAGE_CODE
        .iter()
        .find(|s| s.name == name)
        .unwrap_or_else(|| panic!("no code set {name} (build.rs STAGES)"))
}

/// The per-file record of a code set, as stored in `meta.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CodeRecord {
    /// Fingerprint rule version.
    pub scheme: String,
    /// Which set (`SIM`, `SIM_AUTO`, `PROFILE`).
    pub set: String,
    /// `git describe --dirty` at build time, if built from a git checkout.
    #[serde(default)]
    pub commit: Option<String>,
    /// Per member file.
    pub files: BTreeMap<String, FileRecord>,
}

/// One file of a [`CodeRecord`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FileRecord {
    /// Hash of what the file contributes to the set fingerprint.
    pub tokens: String,
    /// `"id token label"` per item.
    pub items: Vec<String>,
    /// Imports that count (`name=path`, or `module|name=path` when bound to the module).
    #[serde(default)]
    pub imports: Vec<String>,
}

/// The record of the built-in set `name`.
pub fn record(name: &str) -> CodeRecord {
    let s = stage(name);
    CodeRecord {
        scheme: SCHEME.into(),
        set: name.into(),
        commit: BUILD_COMMIT.map(String::from),
        files: s
            .files
            .iter()
            .map(|f| {
                (
                    f.path.to_string(),
                    FileRecord {
                        tokens: f.tokens.into(),
                        items: f.items.iter().map(|s| s.to_string()).collect(),
                        imports: f.imports.iter().map(|s| s.to_string()).collect(),
                    },
                )
            })
            .collect(),
    }
}

/// Items of every source file of this build: (path, `"token label"` list).
pub fn sources() -> Vec<(String, Vec<String>)> {
    SOURCES
        .iter()
        .map(|f| {
            (
                f.path.to_string(),
                f.items.iter().map(|s| s.to_string()).collect(),
            )
        })
        .collect()
}

fn split3(s: &str) -> (&str, &str, &str) {
    let mut it = s.splitn(3, ' ');
    (
        it.next().unwrap_or(""),
        it.next().unwrap_or(""),
        it.next().unwrap_or(""),
    )
}

/// What changed from `old` (an entry's record; `None` for an entry that predates records) to
/// `new`, in words: one clause per file, `; `-separated. `sources` (path, `"token label"`) are
/// the files outside the set, to find where an item that left the set went.
pub fn describe_change(
    old: Option<&CodeRecord>,
    new: &CodeRecord,
    sources: &[(String, Vec<String>)],
) -> String {
    let Some(old) = old else {
        return "the entry predates per-file code records (fingerprint scheme changed)".into();
    };
    if old.scheme != new.scheme {
        return format!(
            "fingerprint scheme changed ({} → {}): a one-time recomputation",
            old.scheme, new.scheme
        );
    }
    // Multiset of item ids per side, with where each sits.
    let mut olds: BTreeMap<&str, Vec<(&str, &str, &str)>> = BTreeMap::new();
    for (p, f) in &old.files {
        for it in &f.items {
            let (id, tok, label) = split3(it);
            olds.entry(id).or_default().push((p, tok, label));
        }
    }
    let mut removed: Vec<(&str, &str, &str)> = Vec::new();
    let mut added: Vec<(&str, &str, &str)> = Vec::new();
    let mut news: BTreeMap<&str, Vec<(&str, &str, &str)>> = BTreeMap::new();
    for (p, f) in &new.files {
        for it in &f.items {
            let (id, tok, label) = split3(it);
            news.entry(id).or_default().push((p, tok, label));
        }
    }
    for (id, o) in &olds {
        let n = news.get(id).map_or(0, Vec::len);
        removed.extend(o.iter().skip(n));
    }
    for (id, n) in &news {
        let o = olds.get(id).map_or(0, Vec::len);
        added.extend(n.iter().skip(o));
    }
    let imports = |r: &CodeRecord| -> BTreeMap<String, BTreeSet<String>> {
        let mut m: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for (p, f) in &r.files {
            for i in &f.imports {
                m.entry(i.clone()).or_default().insert(p.clone());
            }
        }
        m
    };
    let (oi, ni) = (imports(old), imports(new));
    let mut per_file: BTreeMap<String, Vec<String>> = BTreeMap::new();
    let note = |m: &mut BTreeMap<String, Vec<String>>, p: &str, s: String| {
        m.entry(p.to_string()).or_default().push(s)
    };
    let old_tokens: BTreeSet<&str> = removed.iter().map(|r| r.1).collect();
    let new_tokens: BTreeSet<&str> = added.iter().map(|a| a.1).collect();
    // An item of the same label in the same file on both sides was edited: name it once.
    let edited: BTreeSet<(&str, &str)> = removed
        .iter()
        .map(|r| (r.0, r.2))
        .filter(|r| added.iter().any(|a| (a.0, a.2) == *r))
        .collect();
    for (p, tok, label) in &added {
        if old_tokens.contains(tok) {
            note(
                &mut per_file,
                p,
                format!("`{label}` (same tokens, but moved or a name it uses became ambiguous)"),
            );
        } else {
            note(&mut per_file, p, format!("`{label}`"));
        }
    }
    for (p, tok, label) in &removed {
        if new_tokens.contains(tok) || edited.contains(&(*p, *label)) {
            continue;
        }
        let elsewhere = sources.iter().find(|(sp, items)| {
            !new.files.contains_key(sp) && items.iter().any(|i| i.split(' ').next() == Some(tok))
        });
        match elsewhere {
            Some((sp, _)) => note(
                &mut per_file,
                p,
                format!("`{label}` moved out of the {} files, to {sp}", new.set),
            ),
            None => note(&mut per_file, p, format!("`{label}` removed")),
        }
    }
    for (i, files) in &ni {
        if !oi.contains_key(i) {
            for p in files {
                note(&mut per_file, p, format!("import `{i}` added"));
            }
        }
    }
    for (i, files) in &oi {
        if !ni.contains_key(i) {
            for p in files {
                note(&mut per_file, p, format!("import `{i}` removed"));
            }
        }
    }
    let mut out = Vec::new();
    let all: BTreeSet<&String> = old.files.keys().chain(new.files.keys()).collect();
    for p in all {
        let what = per_file.remove(p.as_str()).unwrap_or_default();
        let list = |w: &[String]| {
            if w.len() > 4 {
                format!("{}, … ({} changes)", w[..4].join(", "), w.len())
            } else {
                w.join(", ")
            }
        };
        match (old.files.contains_key(p), new.files.contains_key(p)) {
            (false, true) if what.is_empty() => {}
            (false, true) => out.push(format!("{p} added ({})", list(&what))),
            (true, false) if what.is_empty() => {}
            (true, false) => out.push(format!("{p} removed ({})", list(&what))),
            _ if !what.is_empty() => {
                out.push(format!("{p} changed since this entry ({})", list(&what)))
            }
            _ => {}
        }
    }
    if out.is_empty() {
        "no source token differs from this entry's (stored format, build or test salt changed)"
            .into()
    } else {
        out.join("; ")
    }
}

/// [`describe_change`] against the code of this binary.
pub fn changes_since(old: Option<&CodeRecord>, set: &str) -> String {
    describe_change(old, &record(set), &sources())
}
