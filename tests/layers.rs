//! The import rules of the layers (docs/architecture.md), checked by reading the sources.
//!
//! face (cli, main, bench, pipeline) → study, report → measure, store, cache, theory → dem
//!
//! Every `crate::…` and `super::…` path of a source file (in `use` lines and inline, grouped
//! imports `{a, b::c}` expanded, `super` resolved against the file's module) is resolved to an
//! absolute module path; comments and string literals are skipped. A file of a layer may not name a
//! module its layer must not import. The checker itself is tested below on invented sources and on
//! a copy of `src/` with a bad import added, so a rule that is broken makes this test fail.
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// The face: command line and the orchestration above `study` and `report`. No layer below may
/// import it.
const FACE: &[&str] = &["cli", "bench", "bench_lammps", "pipeline"];

/// (folder under src/, module paths it must not import, besides [`FACE`]).
const RULES: &[(&str, &[&str])] = &[
    // The byte codec is a leaf: it imports nothing of the crate, so every layer may use it.
    (
        "codec",
        &[
            "dem", "measure", "study", "cache", "report", "theory", "store", "table",
        ],
    ),
    // The engine knows nothing of manifests, measurements, caches, files or theories.
    (
        "dem",
        &[
            "measure", "study", "cache", "report", "theory", "store", "table",
        ],
    ),
    // Measurement reads engine frames, nothing of the pipeline around it.
    ("measure", &["study", "cache", "report"]),
    // The cache stores bytes under keys it is given: no study types, no engine, no measurement.
    (
        "cache",
        &["study", "report", "measure", "dem", "theory", "store"],
    ),
    // Theory is pure functions.
    ("theory", &["study", "cache", "report"]),
    ("store", &["study", "cache", "report"]),
    // The report reads loaded results; it neither runs a study nor reads the cache.
    ("report", &["study::runner", "cache"]),
    // A study writes cache entries; the report is written above it (`pipeline`).
    ("study", &["report"]),
];

/// Known exceptions: (file path prefix, imported path). Each must still occur (a stale one fails
/// the test, so it is deleted when the code is fixed).
// None today: the manifest parses its own `[report]` section and `pipeline` maps it onto
// `report::ReportSettings`.
const EXCEPTIONS: &[(&str, &str)] = &[];

/// Module path of a source file relative to the crate root: `src/a/b.rs` → [a, b],
/// `src/a/mod.rs` → [a], `src/lib.rs` → [].
fn module_of(rel: &str) -> Vec<String> {
    let p = rel.strip_prefix("src/").unwrap_or(rel);
    let p = p.strip_suffix(".rs").unwrap_or(p);
    let mut parts: Vec<String> = p.split('/').map(String::from).collect();
    if matches!(
        parts.last().map(String::as_str),
        Some("mod" | "lib" | "main")
    ) {
        parts.pop();
    }
    parts
}

/// The text with comments and string/char literals blanked (kept as spaces, lines preserved).
fn code_only(text: &str) -> String {
    let b: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    let blank = |c: char| if c == '\n' { '\n' } else { ' ' };
    while i < b.len() {
        let c = b[i];
        let next = b.get(i + 1).copied();
        if c == '/' && next == Some('/') {
            while i < b.len() && b[i] != '\n' {
                out.push(' ');
                i += 1;
            }
        } else if c == '/' && next == Some('*') {
            let mut depth = 0;
            while i < b.len() {
                if b[i] == '/' && b.get(i + 1) == Some(&'*') {
                    depth += 1;
                    out.push_str("  ");
                    i += 2;
                } else if b[i] == '*' && b.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    out.push_str("  ");
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    out.push(blank(b[i]));
                    i += 1;
                }
            }
        } else if c == 'r' && (next == Some('"') || next == Some('#')) && !ident_before(&b, i) {
            // Raw string r"…", r#"…"#.
            let mut j = i + 1;
            let mut hashes = 0;
            while b.get(j) == Some(&'#') {
                hashes += 1;
                j += 1;
            }
            if b.get(j) != Some(&'"') {
                out.push(c);
                i += 1;
                continue;
            }
            j += 1;
            loop {
                if j >= b.len() {
                    break;
                }
                if b[j] == '"' && (0..hashes).all(|k| b.get(j + 1 + k) == Some(&'#')) {
                    j += 1 + hashes;
                    break;
                }
                j += 1;
            }
            for &ch in &b[i..j.min(b.len())] {
                out.push(blank(ch));
            }
            i = j;
        } else if c == '"' {
            let mut j = i + 1;
            while j < b.len() && b[j] != '"' {
                if b[j] == '\\' {
                    j += 1;
                }
                j += 1;
            }
            for &ch in &b[i..(j + 1).min(b.len())] {
                out.push(blank(ch));
            }
            i = j + 1;
        } else if c == '\'' && (b.get(i + 2) == Some(&'\'') || next == Some('\\')) {
            // A char literal ('x', '\n', '\u{..}'); a lifetime has no closing quote.
            let mut j = i + 1;
            while j < b.len() && b[j] != '\'' {
                if b[j] == '\\' {
                    j += 1;
                }
                j += 1;
            }
            for &ch in &b[i..(j + 1).min(b.len())] {
                out.push(blank(ch));
            }
            i = j + 1;
        } else {
            out.push(c);
            i += 1;
        }
    }
    out
}

fn ident_before(b: &[char], i: usize) -> bool {
    i > 0 && (b[i - 1].is_alphanumeric() || b[i - 1] == '_')
}

fn is_ident(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// Parse a path tree at `b[*i..]` (after its first segment was consumed): `::seg`, `::{a, b::c}`,
/// `as x`. Appends every leaf path (prefix included) to `out`.
fn path_tree(b: &[char], i: &mut usize, prefix: Vec<String>, out: &mut Vec<Vec<String>>) {
    let skip_ws = |i: &mut usize| {
        while *i < b.len() && b[*i].is_whitespace() {
            *i += 1;
        }
    };
    let mut path = prefix;
    loop {
        let save = *i;
        skip_ws(i);
        if !(b.get(*i) == Some(&':') && b.get(*i + 1) == Some(&':')) {
            *i = save;
            break;
        }
        *i += 2;
        skip_ws(i);
        match b.get(*i) {
            Some('{') => {
                *i += 1;
                loop {
                    skip_ws(i);
                    match b.get(*i) {
                        None => return,
                        Some('}') => {
                            *i += 1;
                            return;
                        }
                        Some(',') => *i += 1,
                        Some(_) => {
                            let seg = segment(b, i);
                            if seg.is_empty() {
                                *i += 1;
                                continue;
                            }
                            let mut sub = path.clone();
                            if seg != "self" {
                                sub.push(seg);
                            }
                            path_tree(b, i, sub, out);
                        }
                    }
                }
            }
            Some(_) => {
                let seg = segment(b, i);
                if seg.is_empty() {
                    break;
                }
                path.push(seg);
            }
            None => break,
        }
    }
    out.push(path);
}

/// An identifier (or `*`) at `b[*i..]`.
fn segment(b: &[char], i: &mut usize) -> String {
    if b.get(*i) == Some(&'*') {
        *i += 1;
        return "*".into();
    }
    let start = *i;
    while *i < b.len() && is_ident(b[*i]) {
        *i += 1;
    }
    b[start..*i].iter().collect()
}

/// Every absolute module path (without `crate`) the source of file `rel` names.
fn imported_paths(rel: &str, text: &str) -> BTreeSet<String> {
    let code: Vec<char> = code_only(text).chars().collect();
    let module = module_of(rel);
    let mut out = Vec::new();
    let mut i = 0;
    while i < code.len() {
        if !is_ident(code[i]) || (i > 0 && (is_ident(code[i - 1]) || code[i - 1] == '$')) {
            i += 1;
            continue;
        }
        let start = i;
        let first = segment(&code, &mut i);
        if i == start {
            i += 1;
            continue;
        }
        if first != "crate" && first != "super" {
            continue;
        }
        let mut leaves = Vec::new();
        path_tree(&code, &mut i, vec![first], &mut leaves);
        for leaf in leaves {
            if let Some(p) = resolve(&module, &leaf) {
                out.push(p.join("::"));
            }
        }
    }
    out.into_iter().filter(|p| !p.is_empty()).collect()
}

/// `crate::a::b` → [a, b]; `super::…` against the file's module (`None` above the crate root).
fn resolve(module: &[String], path: &[String]) -> Option<Vec<String>> {
    match path.first().map(String::as_str) {
        Some("crate") => Some(path[1..].to_vec()),
        Some("super") => {
            let mut base = module.to_vec();
            let mut k = 0;
            while path.get(k).map(String::as_str) == Some("super") {
                base.pop()?;
                k += 1;
            }
            base.extend_from_slice(&path[k..]);
            Some(base)
        }
        _ => None,
    }
}

/// Does `path` (a::b::c) name `module` (a or a::b) or something inside it?
fn names(path: &str, module: &str) -> bool {
    path == module || path.starts_with(&format!("{module}::"))
}

/// Violations of [`RULES`] in one file: "file: imports path (layer must not import module)".
fn violations(rel: &str, text: &str) -> Vec<String> {
    let module = module_of(rel);
    let Some(layer) = module.first() else {
        return Vec::new();
    };
    let Some((_, forbidden)) = RULES.iter().find(|(l, _)| l == layer) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for p in imported_paths(rel, text) {
        for m in forbidden.iter().chain(FACE) {
            if names(&p, m) {
                out.push(format!("{rel}: imports {p} ({layer} must not import {m})"));
            }
        }
    }
    out
}

fn sources(root: &Path) -> Vec<(String, String)> {
    fn walk(d: &Path, out: &mut Vec<PathBuf>) {
        let mut es: Vec<_> = std::fs::read_dir(d)
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .collect();
        es.sort();
        for e in es {
            if e.is_dir() {
                walk(&e, out);
            } else if e.extension().is_some_and(|x| x == "rs") {
                out.push(e);
            }
        }
    }
    let mut files = Vec::new();
    walk(&root.join("src"), &mut files);
    files
        .into_iter()
        .map(|f| {
            let rel = f
                .strip_prefix(root)
                .unwrap()
                .to_string_lossy()
                .replace('\\', "/");
            (rel, std::fs::read_to_string(&f).unwrap())
        })
        .collect()
}

/// Violations of the tree at `root` and the exceptions that matched none.
fn check_tree(root: &Path) -> (Vec<String>, Vec<String>) {
    let mut all = Vec::new();
    for (rel, text) in sources(root) {
        all.extend(violations(&rel, &text));
    }
    let excepted = |v: &str| {
        EXCEPTIONS
            .iter()
            .any(|(f, p)| v.starts_with(f) && v.contains(&format!(": imports {p} ")))
    };
    let stale = EXCEPTIONS
        .iter()
        .filter(|(f, p)| {
            !all.iter()
                .any(|v| v.starts_with(f) && v.contains(&format!(": imports {p} ")))
        })
        .map(|(f, p)| format!("{f} → {p}"))
        .collect();
    (all.into_iter().filter(|v| !excepted(v)).collect(), stale)
}

#[test]
fn every_layer_imports_only_downward() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let (bad, stale) = check_tree(root);
    assert!(bad.is_empty(), "import rules broken:\n{}", bad.join("\n"));
    assert!(
        stale.is_empty(),
        "exceptions no longer needed (delete them from EXCEPTIONS): {stale:?}"
    );
}

#[test]
fn the_checker_sees_every_form_of_path() {
    // A plain import, an inline path, a grouped import, a `super` chain.
    let v = violations("src/cache/mod.rs", "use crate::study::RunSpec;\nfn f() {}");
    assert_eq!(v.len(), 1, "{v:?}");
    assert!(v[0].contains("imports study::RunSpec"), "{v:?}");
    let v = violations(
        "src/measure/profile.rs",
        "fn f() { let k = crate::study::keys::sim_key(&s); }",
    );
    assert_eq!(v.len(), 1, "{v:?}");
    let v = violations(
        "src/report/figures.rs",
        "use crate::{table::Table, study::{plan::Plan, runner::RunError}};",
    );
    assert_eq!(v.len(), 1, "{v:?}");
    assert!(v[0].contains("imports study::runner::RunError"), "{v:?}");
    let v = violations(
        "src/report/convergence/errors.rs",
        "use super::super::super::cache::Cache;",
    );
    assert_eq!(v.len(), 1, "{v:?}");
    assert!(v[0].contains("imports cache::Cache"), "{v:?}");
    // `super` of a module file is its parent: `src/dem/mod.rs` → crate root.
    let v = violations("src/dem/mod.rs", "use super::measure::Frame;");
    assert_eq!(v.len(), 1, "{v:?}");
    // The face is forbidden to every layer below it.
    let v = violations("src/study/plan.rs", "use crate::pipeline::run_study;");
    assert_eq!(v.len(), 1, "{v:?}");
    // Allowed: within the layer, downward, and a report import of study types other than the runner.
    for (f, t) in [
        (
            "src/study/runner/entry.rs",
            "use super::RunError; use crate::cache::Cache;",
        ),
        ("src/study/status.rs", "use super::plan::{Plan, RunSpec};"),
        (
            "src/report/data.rs",
            "use crate::study::plan::RunSpec; use crate::dem::Frame;",
        ),
        (
            "src/pipeline/mod.rs",
            "use crate::report::StudyResults; use crate::cache::Cache;",
        ),
    ] {
        assert!(violations(f, t).is_empty(), "{f}: {:?}", violations(f, t));
    }
}

#[test]
fn comments_strings_and_macros_are_not_imports() {
    let text = r##"
        //! Uses [`crate::study::RunSpec`] in a doc comment.
        // crate::report::x in a comment
        /* crate::report::y /* nested */ crate::report::z */
        const S: &str = "crate::report::w";
        const R: &str = r#"crate::report::v "quoted" "#;
        const C: char = '"';
        fn f<'a>(x: &'a str) -> &'a str { x }
        macro_rules! m { () => { $crate::report::u } }
        use crate::dem::Frame;
    "##;
    assert!(
        violations("src/measure/sample.rs", text).is_empty(),
        "{:?}",
        imported_paths("src/measure/sample.rs", text)
    );
    assert_eq!(
        imported_paths("src/measure/sample.rs", text)
            .into_iter()
            .collect::<Vec<_>>(),
        ["dem::Frame"]
    );
}

#[test]
fn a_bad_import_in_a_copy_of_the_sources_fails_the_check() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let d = tempfile::tempdir().unwrap();
    for (rel, text) in sources(root) {
        let p = d.path().join(&rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }
    assert!(check_tree(d.path()).0.is_empty(), "the copy is clean");
    let f = d.path().join("src/dem/force.rs");
    let text = std::fs::read_to_string(&f).unwrap();
    std::fs::write(&f, format!("use crate::study::RunSpec;\n{text}")).unwrap();
    let f = d.path().join("src/cache/fingerprint.rs");
    let text = std::fs::read_to_string(&f).unwrap();
    std::fs::write(
        &f,
        format!("{text}\nfn f() {{ let _ = crate::study::keys::sim_key; }}\n"),
    )
    .unwrap();
    let (bad, _) = check_tree(d.path());
    assert_eq!(bad.len(), 2, "{bad:?}");
    assert!(bad[0].starts_with("src/cache/fingerprint.rs: imports study::keys::sim_key"));
    assert!(bad[1].starts_with("src/dem/force.rs: imports study::RunSpec"));
}
