//! Token fingerprints of the stage code sets: comments, formatting, unit tests and moves inside a
//! set change no key; any code token does; a move that can change what a name means, or one out
//! of the set, is a change and is named; the rule's output on a fixed set is pinned. Exercises the
//! same tokeniser build.rs uses.
#[path = "../src/cache/tokens.rs"]
#[allow(dead_code)]
mod tokens;

mod common;
use granstudy::cache::fingerprint::{self, CodeRecord, FileRecord};
use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

fn read(p: &str) -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(p)).unwrap()
}

/// Set fingerprint of in-memory files (path, text).
fn set(files: &[(&str, String)]) -> tokens::SetPrint {
    // Module paths of the crate (as build.rs sees them) and of the given files.
    let modules: BTreeSet<String> = files
        .iter()
        .map(|f| f.0.to_string())
        .chain(fingerprint::sources().into_iter().map(|s| s.0))
        .map(|p| tokens::module_of(&p))
        .collect();
    let toks: Vec<tokens::FileTokens> = files
        .iter()
        .map(|(p, t)| tokens::tokenize(p, t, &modules))
        .collect();
    let refs: Vec<&tokens::FileTokens> = toks.iter().collect();
    tokens::set_fingerprint(&refs)
}

fn fp(files: &[(&str, String)]) -> String {
    set(files).fingerprint
}

/// The record of a set, as build.rs embeds it and meta.json stores it.
fn record(name: &str, sp: &tokens::SetPrint) -> CodeRecord {
    CodeRecord {
        scheme: tokens::SCHEME.into(),
        set: name.into(),
        commit: None,
        files: sp
            .files
            .iter()
            .map(|(p, c)| {
                (
                    p.clone(),
                    FileRecord {
                        tokens: c.tokens_hash(),
                        items: c.entries(),
                        imports: c.imports.clone(),
                    },
                )
            })
            .collect(),
    }
}

/// The real SIM set, read from disk, with `edit` applied to the file `target`.
/// A text edit of a source file.
type Edit<'a> = &'a dyn Fn(&str) -> String;

fn sim_files(edit: Option<(&str, Edit<'_>)>) -> Vec<(&'static str, String)> {
    let s = fingerprint::stage("SIM");
    s.files
        .iter()
        .map(|f| {
            let t = read(f.path);
            match edit {
                Some((p, e)) if p == f.path => (f.path, e(&t)),
                _ => (f.path, t),
            }
        })
        .collect()
}

fn rustfmt(text: &str) -> String {
    use std::io::Write;
    let mut c = Command::new("rustfmt")
        .args(["--edition", "2021", "--emit", "stdout", "--quiet"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("rustfmt (cargo fmt is part of the toolchain the project requires)");
    c.stdin.take().unwrap().write_all(text.as_bytes()).unwrap();
    let o = c.wait_with_output().unwrap();
    assert!(o.status.success(), "rustfmt failed");
    String::from_utf8(o.stdout).unwrap()
}

#[test]
fn build_script_and_tokeniser_agree_on_the_real_sets() {
    // The fingerprint built into the library is the one this tokeniser computes from the files on
    // disk (same code, same files): what the tests below show holds for the real keys.
    assert_eq!(fp(&sim_files(None)), fingerprint::stage("SIM").fingerprint);
    let paths: Vec<&str> = fingerprint::stage("SIM")
        .files
        .iter()
        .map(|f| f.path)
        .collect();
    assert!(
        paths.contains(&"src/dem/contact.rs") && paths.contains(&"src/study/simulate/state.rs")
    );
    assert!(!paths.iter().any(|p| p.starts_with("src/report")
        || p.starts_with("src/cache")
        || p.starts_with("src/measure/profile")));
    let auto: Vec<&str> = fingerprint::stage("SIM_AUTO")
        .files
        .iter()
        .map(|f| f.path)
        .collect();
    assert!(auto.contains(&"src/measure/steady.rs") && auto.contains(&"src/measure/blocks.rs"));
    assert_ne!(
        fingerprint::stage("SIM").fingerprint,
        fingerprint::stage("SIM_AUTO").fingerprint
    );
}

#[test]
fn comments_docs_and_formatting_change_nothing() {
    let base = fp(&sim_files(None));
    let contact = "src/dem/contact.rs";
    type Boxed = Box<dyn Fn(&str) -> String>;
    let edits: Vec<(&str, Boxed)> = vec![
        (
            "line comments appended",
            Box::new(|t: &str| {
                t.lines()
                    .map(|l| {
                        if l.trim_end().ends_with(';') || l.trim_end().ends_with('{') {
                            format!("{l} // a remark")
                        } else {
                            l.to_string()
                        }
                    })
                    .collect::<Vec<_>>()
                    .join("\n")
            }),
        ),
        (
            "doc comments rewritten, block comments added",
            Box::new(|t: &str| {
                t.replace("/// ", "/// (reworded) ")
                    .replace("//! ", "//! Note. ")
                    .replace("pub fn ", "/* block */ pub fn ")
            }),
        ),
        (
            "indentation, blank lines and spaces",
            Box::new(|t: &str| {
                t.replace("    ", "\t")
                    .replace(" * ", "*")
                    .replace(" / ", "   /   ")
                    .replace(";\n", ";\n\n")
            }),
        ),
        (
            "one line of tokens, then rustfmt",
            Box::new(|t: &str| {
                let one_line: proc_macro2::TokenStream = t.parse().unwrap();
                rustfmt(&one_line.to_string())
            }),
        ),
        (
            "a unit-test module added",
            Box::new(|t: &str| {
                format!("{t}\n#[cfg(test)]\nmod tests {{\n    #[test]\n    fn t() {{ assert_eq!(1 + 1, 2); }}\n}}\n")
            }),
        ),
        (
            "items reordered",
            Box::new(|t: &str| {
                // `impl ContactLaw { … }` before the struct.
                let i = t.find("impl ContactLaw {").unwrap();
                let d = t.find("/// Parameters of the linear").unwrap();
                format!("{}{}\n{}", &t[..d], &t[i..], &t[d..i])
            }),
        ),
    ];
    for (what, e) in &edits {
        let files = sim_files(Some((contact, e.as_ref())));
        let edited = &files.iter().find(|f| f.0 == contact).unwrap().1;
        assert_ne!(edited, &read(contact), "{what}: the edit did nothing");
        assert!(syn::parse_file(edited).is_ok(), "{what}: not Rust any more");
        assert_eq!(fp(&files), base, "{what} changed the SIM fingerprint");
    }
}

#[test]
fn one_token_changes_the_key() {
    let base = fp(&sim_files(None));
    let contact = "src/dem/contact.rs";
    let cases: &[(&str, &str, &str)] = &[
        ("a constant", "-2.0 * l", "-2.5 * l"),
        (
            "an operator",
            "self.kn / m_eff - 0.25",
            "self.kn / m_eff + 0.25",
        ),
        ("a literal's spelling", "0.25 *", "0.250 *"),
        ("an attribute", "Copy, PartialEq", "Copy, Eq, PartialEq"),
        ("a visibility", "pub mu: f64", "pub(crate) mu: f64"),
        (
            "an imported name",
            "use serde::{Deserialize, Serialize};",
            "use serde::{Deserialize, Serialize as Ser};",
        ),
    ];
    for (what, from, to) in cases {
        let e = |t: &str| {
            assert!(t.contains(from), "{what}: `{from}` not in {contact}");
            t.replacen(from, to, 1)
        };
        assert_ne!(
            fp(&sim_files(Some((contact, &e)))),
            base,
            "changing {what} kept the key"
        );
    }
    // A string literal (an error message is part of a stored failure record) and `&&` vs `& &`.
    let error = "src/dem/error.rs";
    let e = |t: &str| t.replacen("invalid parameter", "bad parameter", 1);
    assert_ne!(fp(&sim_files(Some((error, &e)))), base, "a string literal");
    let a = [(
        "src/m.rs",
        "fn f(a: bool, b: bool) -> bool { a && b }".to_string(),
    )];
    let b = [(
        "src/m.rs",
        "fn f(a: bool, b: bool) -> bool { a & &b }".to_string(),
    )];
    assert_ne!(fp(&a), fp(&b), "`&&` and `& &` are different code");
    // ... while `x=-1` and `x = -1` are the same tokens.
    let a = [("src/m.rs", "fn f() -> i32 { let x=-1; x }".to_string())];
    let b = [("src/m.rs", "fn f() -> i32 { let x = -1; x }".to_string())];
    assert_eq!(fp(&a), fp(&b));
}

#[test]
fn a_file_that_does_not_parse_is_hashed_as_text() {
    let a = [("src/dem/x.rs", "fn f( {".to_string())];
    let b = [("src/dem/x.rs", "fn f(  {".to_string())];
    assert_ne!(
        fp(&a),
        fp(&b),
        "an unparsable file falls back to its raw text"
    );
    let sp = set(&a);
    assert_eq!(sp.files["src/dem/x.rs"].items[0].2, "(file does not parse)");
}

const MOD: &str = "pub mod a;\npub mod b;\npub use a::Law;\n";
const A: &str = "use serde::Serialize;\n\
    #[derive(Serialize)]\npub struct Law { pub k: f64 }\n\
    impl Law {\n    pub fn force(&self, d: f64) -> f64 { self.k * d }\n}\n\
    pub fn twice(x: f64) -> f64 { 2.0 * x }\n";
const B: &str = "use super::a::Law;\n\
    pub fn energy(l: &Law, d: f64) -> f64 { 0.5 * l.force(d) * d }\n";

#[test]
fn a_verbatim_move_inside_the_set_keeps_the_key() {
    let before = [
        ("src/dem/mod.rs", MOD.to_string()),
        ("src/dem/a.rs", A.to_string()),
        ("src/dem/b.rs", B.to_string()),
    ];
    // `impl Law` and `twice` move to b.rs, `energy` to a.rs; the imports follow the code (b.rs
    // now needs serde, a.rs no longer does; nobody needs `super::a::Law` any more, a.rs imports
    // `super::b::twice`).
    let a2 = "#[derive(serde::Serialize)]\npub struct Law { pub k: f64 }\n\
        pub fn energy(l: &Law, d: f64) -> f64 { 0.5 * l.force(d) * d }\n\
        use super::b::twice;\n";
    let b2 = "use super::a::Law;\nuse serde::Serialize;\n\
        /// Moved here.\npub fn twice(x: f64) -> f64 { 2.0 * x }\n\
        impl Law {\n    pub fn force(&self, d: f64) -> f64 { self.k * d }\n}\n";
    let after = [
        ("src/dem/mod.rs", MOD.to_string()),
        ("src/dem/a.rs", a2.to_string()),
        ("src/dem/b.rs", b2.to_string()),
    ];
    // The derive path changed from `Serialize` to `serde::Serialize`: a token change of the struct.
    assert_ne!(fp(&before), fp(&after));
    let a3 = a2.replace("#[derive(serde::Serialize)]", "#[derive(Serialize)]")
        + "use serde::Serialize;\n";
    let after = [
        ("src/dem/mod.rs", MOD.to_string()),
        ("src/dem/a.rs", a3),
        ("src/dem/b.rs", b2.to_string()),
    ];
    assert_eq!(fp(&before), fp(&after), "a verbatim move changed the key");
    // Splitting a file into a new one (declared in mod.rs: `mod` lines do not count).
    let c = "use super::a::Law;\npub fn energy(l: &Law, d: f64) -> f64 { 0.5 * l.force(d) * d }\n";
    let split = [
        ("src/dem/mod.rs", format!("{MOD}mod c;\n")),
        ("src/dem/a.rs", A.to_string()),
        ("src/dem/b.rs", String::new()),
        ("src/dem/c.rs", c.to_string()),
    ];
    assert_eq!(
        fp(&before),
        fp(&split),
        "moving a file's items to a new file"
    );
}

#[test]
fn splitting_an_inherent_impl_block_keeps_the_key() {
    let one = "pub struct S(pub u8);\n\
        impl S {\n    pub fn f(&self) -> u8 { self.0 }\n    pub fn g(&self) -> u8 { 2 * self.0 }\n}\n";
    let a2 = "pub struct S(pub u8);\nimpl S {\n    pub fn f(&self) -> u8 { self.0 }\n}\n";
    let b2 = "use super::a::S;\nimpl S {\n    pub fn g(&self) -> u8 { 2 * self.0 }\n}\n";
    let m = || ("src/dem/mod.rs", "mod a;\nmod b;\n".to_string());
    let before = [
        m(),
        ("src/dem/a.rs", one.to_string()),
        ("src/dem/b.rs", String::new()),
    ];
    let after = [
        m(),
        ("src/dem/a.rs", a2.to_string()),
        ("src/dem/b.rs", b2.to_string()),
    ];
    assert_eq!(
        fp(&before),
        fp(&after),
        "an impl block split over two files"
    );
    // The block's header is part of each member: a bound on it is a change of every member.
    let generic = one
        .replace("pub struct S(pub u8);", "pub struct S<T = u8>(pub u8, T);")
        .replace("impl S {", "impl<T: Copy> S<T> {");
    let generic2 = one
        .replace("pub struct S(pub u8);", "pub struct S<T = u8>(pub u8, T);")
        .replace("impl S {", "impl<T: Clone> S<T> {");
    assert_ne!(
        fp(&[m(), ("src/dem/a.rs", generic)]),
        fp(&[m(), ("src/dem/a.rs", generic2)])
    );
}

#[test]
fn a_move_that_can_change_a_meaning_is_a_change() {
    // Two modules define `helper` differently: moving its caller changes which one it calls.
    let a = "fn helper() -> f64 { 1.0 }\npub fn user() -> f64 { helper() }\n";
    let b = "fn helper() -> f64 { 2.0 }\n";
    let a2 = "fn helper() -> f64 { 1.0 }\n";
    let b2 = "fn helper() -> f64 { 2.0 }\npub fn user() -> f64 { helper() }\n";
    let set_ab = |a: &str, b: &str| {
        fp(&[
            ("src/dem/mod.rs", "mod a;\nmod b;\n".to_string()),
            ("src/dem/a.rs", a.to_string()),
            ("src/dem/b.rs", b.to_string()),
        ])
    };
    assert_ne!(set_ab(a, b), set_ab(a2, b2), "a move across a name clash");
    // `Write` means a different trait in each file.
    let a = "use std::io::Write;\npub fn put(w: &mut Vec<u8>) { w.write_all(b\"x\").unwrap() }\n";
    let b = "use std::fmt::Write;\n";
    let a2 = "use std::io::Write;\n";
    let b2 = "use std::fmt::Write;\npub fn put(w: &mut Vec<u8>) { w.write_all(b\"x\").unwrap() }\n";
    assert_ne!(
        set_ab(a, b),
        set_ab(a2, b2),
        "a move across an import clash"
    );
    // A set item named like a prelude item: the file decides which one a mention means.
    let a = "struct Vec;\npub fn v() { let _x = Vec; }\n";
    let a2 = "struct Vec;\n";
    let b2 = "pub fn v() { let _x = Vec; }\n";
    assert_ne!(
        set_ab(a, ""),
        set_ab(a2, b2),
        "a move across prelude shadowing"
    );
    // A glob import from outside the set: its file is opaque.
    let a = "use std::f64::consts::*;\npub fn tau() -> f64 { 2.0 * PI }\n";
    let a2 = "use std::f64::consts::*;\n";
    let b2 = "pub fn tau() -> f64 { 2.0 * PI }\n";
    assert_ne!(
        set_ab(a, ""),
        set_ab(a2, b2),
        "a move out of a glob import's reach"
    );
}

#[test]
fn a_move_out_of_the_set_is_named() {
    // `twice` leaves the set (src/dem) for src/study/x.rs.
    let before = [
        ("src/dem/mod.rs", MOD.to_string()),
        ("src/dem/a.rs", A.to_string()),
        ("src/dem/b.rs", B.to_string()),
    ];
    let a2 = A.replace("pub fn twice(x: f64) -> f64 { 2.0 * x }\n", "");
    let after = [
        ("src/dem/mod.rs", MOD.to_string()),
        ("src/dem/a.rs", a2),
        ("src/dem/b.rs", B.to_string()),
    ];
    let outside = (
        "src/study/x.rs",
        "pub fn twice(x: f64) -> f64 { 2.0 * x }\n".to_string(),
    );
    let (sb, sa) = (set(&before), set(&after));
    assert_ne!(sb.fingerprint, sa.fingerprint);
    let modules = BTreeSet::new();
    let out = tokens::tokenize(outside.0, &outside.1, &modules);
    let sources = vec![(
        outside.0.to_string(),
        out.items
            .iter()
            .map(|i| format!("{} {}", &i.hash[..12], i.label))
            .collect::<Vec<_>>(),
    )];
    let why =
        fingerprint::describe_change(Some(&record("SIM", &sb)), &record("SIM", &sa), &sources);
    assert_eq!(
        why,
        "src/dem/a.rs changed since this entry (`fn twice` moved out of the SIM files, to src/study/x.rs)"
    );
}

#[test]
fn the_reason_names_the_changed_file_and_item() {
    let base = set(&sim_files(None));
    let e = |t: &str| t.replacen("0.25 *", "0.3 *", 1);
    let changed = set(&sim_files(Some(("src/dem/contact.rs", &e))));
    let why =
        fingerprint::describe_change(Some(&record("SIM", &base)), &record("SIM", &changed), &[]);
    assert_eq!(
        why,
        "src/dem/contact.rs changed since this entry (`impl ContactLaw: fn collision_time`)"
    );
    // A new file and a removed file of the set.
    let mut grown = sim_files(None);
    grown.push(("src/dem/extra.rs", "pub const K: f64 = 1.0;\n".into()));
    grown.retain(|f| f.0 != "src/dem/error.rs");
    let why = fingerprint::describe_change(
        Some(&record("SIM", &base)),
        &record("SIM", &set(&grown)),
        &[],
    );
    assert!(why.contains("src/dem/extra.rs added (`const K`)"), "{why}");
    // Every item of the removed file is named (error.rs holds `enum DemError` and `fn invalid`).
    assert!(why.contains("src/dem/error.rs removed ("), "{why}");
    assert!(why.contains("`enum DemError` removed"), "{why}");
    assert!(why.contains("`fn invalid` removed"), "{why}");
    // Entries from before per-file records.
    assert!(
        fingerprint::describe_change(None, &record("SIM", &base), &[])
            .contains("fingerprint scheme changed")
    );
    // Only comments changed (the key is the same; a reason is then only asked for when the salt
    // or the stored format changed): nothing to name.
    let e = |t: &str| format!("// a comment\n{t}");
    let why = fingerprint::describe_change(
        Some(&record("SIM", &base)),
        &record("SIM", &set(&sim_files(Some(("src/dem/contact.rs", &e))))),
        &[],
    );
    assert!(why.starts_with("no source token differs"), "{why}");
}

#[test]
fn old_meta_without_a_code_record_still_parses() {
    let old = r#"{"stage":"sim","key":"k","spec":{},"granstudy_version":"0.1.0","fingerprint":"f",
        "host":"h","wall_s":1.0,"threads":1,"created_unix":0,"files":{},"info":null}"#;
    let m: granstudy::cache::Meta = serde_json::from_str(old).unwrap();
    assert!(m.code.is_none());
}

/// Rename a cache entry to `new_key` and let `edit` rewrite its `meta.json` (standing in for an
/// entry computed by other code).
fn fake_older_entry(entry: &Path, new_key: &str, edit: &dyn Fn(&mut serde_json::Value)) {
    let stage_dir = entry.parent().unwrap().parent().unwrap();
    let to = stage_dir.join(&new_key[..2]).join(new_key);
    std::fs::create_dir_all(to.parent().unwrap()).unwrap();
    std::fs::rename(entry, &to).unwrap();
    let mp = to.join("meta.json");
    let mut m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&mp).unwrap()).unwrap();
    m["key"] = new_key.into();
    m["fingerprint"] = "older code".into();
    edit(&mut m);
    std::fs::write(&mp, m.to_string()).unwrap();
    std::fs::write(
        to.join(granstudy::cache::META_SUM),
        granstudy::cache::meta_sum(m.to_string().as_bytes()),
    )
    .unwrap();
}

/// Replace the hashes of the item labelled `label` in `file` of a meta.json code record.
fn alter_item(m: &mut serde_json::Value, file: &str, label: &str) {
    let items = m["code"]["files"][file]["items"].as_array_mut().unwrap();
    let it = items
        .iter_mut()
        .find(|i| i.as_str().unwrap().ends_with(&format!(" {label}")))
        .unwrap_or_else(|| panic!("no `{label}` in {file}"));
    *it = format!("000000000000 000000000000 {label}").into();
}

#[test]
fn plan_and_run_name_the_changed_file() {
    let dir = tempfile::tempdir().unwrap();
    let manifest = read("studies/smoke.toml").replace("[22.0, 24.0]", "[22.0]");
    std::fs::write(dir.path().join("study.toml"), manifest).unwrap();
    let gs = |args: &[&str]| common::granstudy_ok(dir.path(), args);
    gs(&["run", "study.toml", "--no-report", "--plain"]);
    let sims = common::entries(&dir.path().join("cache"), "sim");
    assert_eq!(sims.len(), 1);
    // The entry records the code that made it: the SIM set (a fixed transient), file by file.
    let meta: granstudy::cache::Meta =
        serde_json::from_str(&std::fs::read_to_string(sims[0].join("meta.json")).unwrap()).unwrap();
    assert_eq!(meta.code.as_ref(), Some(&fingerprint::record("SIM")));
    // An entry of the same parameters made by code whose `impl ContactLaw` differed.
    fake_older_entry(&sims[0], &"ab".repeat(32), &|m| {
        alter_item(m, "src/dem/contact.rs", "impl ContactLaw: fn restitution")
    });
    let plan = gs(&["plan", "study.toml"]);
    let why = "must run: engine fingerprint changed: src/dem/contact.rs changed since this entry (`impl ContactLaw: fn restitution`)";
    assert!(plan.contains(why), "{plan}");
    let run = gs(&["run", "study.toml", "--no-report", "--plain"]);
    assert!(run.contains(why), "{run}");
    // A profile of the (now cached) simulation made by other measurement code.
    let profs = common::entries(&dir.path().join("cache"), "profile");
    assert_eq!(profs.len(), 1, "{profs:?}");
    fake_older_entry(&profs[0], &"cd".repeat(32), &|m| {
        alter_item(m, "src/measure/profile/mod.rs", "fn compute_profiles")
    });
    let plan = gs(&["plan", "study.toml"]);
    assert!(
        plan.contains("profile stage only: measurement code changed: src/measure/profile/mod.rs changed since this entry (`fn compute_profiles`)"),
        "{plan}"
    );
    // The newest entry of the same parameters is one from before per-file records.
    let sims = common::entries(&dir.path().join("cache"), "sim");
    let current = sims.iter().find(|p| !p.ends_with("ab".repeat(32))).unwrap();
    fake_older_entry(current, &"ef".repeat(32), &|m| {
        m.as_object_mut().unwrap().remove("code");
        m["created_unix"] = u64::MAX.into();
    });
    let plan = gs(&["plan", "study.toml"]);
    assert!(
        plan.contains(
            "must run: engine fingerprint changed: the entry predates per-file code records"
        ),
        "{plan}"
    );
}

/// The set rule's output on a fixed set that takes every branch of it: a name with two meanings
/// and a prelude name, a glob import from outside the set, globs of opaque set modules (two
/// steps) and of a plain one, a set macro whose mention binds its caller, free, `_` and set-item
/// imports, a module attribute, an inherent impl and a file that does not parse. Every cache key
/// hashes this rule's output, so a change here re-keys every entry: it must come with a new
/// `SCHEME` and new pinned values, never silently.
#[test]
fn the_set_rule_is_pinned() {
    let files = [
        (
            "src/pinned/mod.rs",
            "mod a;\nmod b;\nmod c;\nmod d;\nmod e;\nmod f;\npub use a::fa;\nuse self::f::*;\n\
             use std::sync::Arc;\nuse std::io::Read as _;\npub fn top() -> Arc<u8> { Arc::new(plain()) }\n\
             pub fn maybe() -> Option<u8> { None }\n",
        ),
        (
            "src/pinned/a.rs",
            "#![allow(dead_code)]\nuse std::fmt::Write;\nuse super::b::Law;\npub struct Vec3(pub f64);\n\
             macro_rules! twice { ($x:expr) => { Law::k() * $x }; }\n\
             pub fn fa(x: f64) -> f64 { twice!(x) }\n",
        ),
        (
            "src/pinned/b.rs",
            "use std::io::Write;\nuse std::collections::*;\npub struct Law;\n\
             impl Law {\n    pub fn k() -> f64 { 2.0 }\n    pub fn m(&self) -> u8 { 1 }\n}\n\
             pub fn put(w: &mut Vec<u8>) { w.write_all(b\"x\").unwrap() }\n",
        ),
        (
            "src/pinned/c.rs",
            "use super::b::*;\npub fn g() -> f64 { Law::k() }\npub struct Option;\n",
        ),
        ("src/pinned/d.rs", "fn f( {\n"),
        (
            "src/pinned/e.rs",
            "use super::c::*;\nuse super::a::Vec3;\npub fn h() -> Vec3 { Vec3(g()) }\n",
        ),
        (
            "src/pinned/f.rs",
            "macro_rules! opt { () => { Option::<u8>::None }; }\npub fn plain() -> u8 { 3 }\n\
             pub fn via() -> u8 { let _ = opt!(); 0 }\n",
        ),
    ];
    let sp = set(&files.map(|(p, t)| (p, t.to_string())));
    let ambiguous: Vec<String> = sp
        .ambiguous
        .iter()
        .map(|(n, why)| format!("{n}: {why}"))
        .collect();
    let contributions: Vec<String> = sp
        .files
        .iter()
        .map(|(p, c)| format!("{p} {} {}", c.tokens_hash(), c.imports.join(" ")))
        .collect();
    assert_eq!(
        ambiguous,
        [
            "Option: also a prelude name",
            "Write: path std::fmt::Write, path std::io::Write",
            "module crate::pinned::a: imports `Write`, ambiguous in the set",
            "module crate::pinned::b: glob import of std::collections",
            "module crate::pinned::c: glob import of crate::pinned::b",
            "module crate::pinned::e: glob import of crate::pinned::c",
        ]
    );
    assert_eq!(
        contributions,
        [
            "src/pinned/a.rs ef08fd9a7b626548 crate::pinned::a|Law=crate::pinned::b::Law \
             crate::pinned::a|Write=std::fmt::Write",
            "src/pinned/b.rs 00cd9b7e5f220386 crate::pinned::b|*=std::collections \
             crate::pinned::b|Write=std::io::Write",
            "src/pinned/c.rs 08af8ec34f39d57c crate::pinned::c|*=crate::pinned::b",
            "src/pinned/d.rs 4ca14469658866fd ",
            "src/pinned/e.rs f574d50d6556170e crate::pinned::e|*=crate::pinned::c \
             crate::pinned::e|Vec3=crate::pinned::a::Vec3",
            "src/pinned/f.rs 8a838abc3ea2cda1 ",
            "src/pinned/mod.rs dffc29bd6bb6fed1 Arc=std::sync::Arc _=std::io::Read",
        ]
    );
    assert_eq!(
        sp.fingerprint,
        "fc6e10dbdfcc533ca818eb57164f3dbdd2d109a778e58f4bddc75d59589f4985"
    );
}
