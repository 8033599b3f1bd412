//! Stage fingerprints: a hash of the code tokens that can change each cached stage's result.
//!
//! The cache key of a stage is sha256(canonical spec ‖ fingerprint). The fingerprint hashes the
//! tokens of a set of files, not their text (src/cache/tokens.rs has the rule, docs/pipeline.md
//! explains it): comments, doc comments, formatting, unit tests and moving items between files of
//! one set change nothing; any other token does. Editing the report, the CLI or the docs changes
//! no fingerprint.
//!
//! Writes `$OUT_DIR/code_fingerprints.rs` (included by src/cache/fingerprint.rs): per set its
//! fingerprint and the per-file, per-item hashes that `plan` and `run` compare with a cache
//! entry's record to name what changed; the items of every other source file (to report an item
//! that left a set); the git commit, when there is one.
#[path = "src/cache/tokens.rs"]
mod tokens;

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Files (or directories, recursively) whose tokens define each stage.
const STAGES: &[(&str, &[&str])] = &[
    // Simulation stage: the engine, the in-run sampler that writes the stored sums, and the
    // measure module's root (its re-exports and error type are what simulate.rs reaches), and
    // the byte codec the engine's restart is read with (a continuation starts from one).
    (
        "SIM",
        &[
            "src/codec.rs",
            "src/dem",
            "src/measure/mod.rs",
            "src/measure/sample.rs",
            "src/study/simulate",
        ],
    ),
    // Simulation stage of a run with an "auto" transient: the steadiness test decides where the
    // transient ends, so its files count too (and only for such runs).
    (
        "SIM_AUTO",
        &[
            "src/codec.rs",
            "src/dem",
            "src/measure/mod.rs",
            "src/measure/sample.rs",
            "src/study/simulate",
            "src/measure/steady.rs",
            "src/measure/blocks.rs",
        ],
    ),
    // Simulation stage of a run with an "auto" averaging: it stops on the profile stage's errors,
    // so the whole measurement and the stop rule count too (and only for such runs).
    (
        "SIM_TARGET",
        &[
            "src/codec.rs",
            "src/dem",
            "src/measure",
            "src/study/simulate",
            "src/study/averaging.rs",
        ],
    ),
    // Profile stage: everything that turns stored sums into profiles, and the stage's glue,
    // which chooses what the measurement reads (the entry's samples, series and snapshots).
    (
        "PROFILE",
        &["src/measure", "src/study/runner/profile_stage.rs"],
    ),
];

fn collect(path: &Path, out: &mut Vec<PathBuf>) {
    if path.is_dir() {
        let mut entries: Vec<_> = std::fs::read_dir(path)
            .map(|rd| rd.flatten().map(|e| e.path()).collect())
            .unwrap_or_default();
        entries.sort();
        for e in entries {
            collect(&e, out);
        }
    } else if path.extension().is_some_and(|e| e == "rs") {
        out.push(path.to_path_buf());
    }
}

fn rel(p: &Path) -> String {
    p.to_string_lossy().replace('\\', "/")
}

/// `git describe` of the working tree (`-dirty` when it has local changes), if git is there.
fn git_commit() -> Option<String> {
    let run = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    if let Some(dir) = run(&["rev-parse", "--absolute-git-dir"]) {
        // A commit moves HEAD's log: rerun then, so the recorded commit is current.
        let log = Path::new(&dir).join("logs/HEAD");
        if log.exists() {
            println!("cargo:rerun-if-changed={}", log.display());
        }
    }
    run(&["describe", "--always", "--dirty", "--abbrev=12"]).filter(|s| !s.is_empty())
}

fn short(h: &str) -> &str {
    &h[..12.min(h.len())]
}

fn main() {
    println!("cargo:rerun-if-changed=src");
    let mut all = Vec::new();
    collect(Path::new("src"), &mut all);
    all.sort();
    let modules: BTreeSet<String> = all.iter().map(|p| tokens::module_of(&rel(p))).collect();
    let toks: Vec<tokens::FileTokens> = all
        .iter()
        .map(|p| {
            let text = std::fs::read_to_string(p).unwrap_or_default();
            tokens::tokenize(&rel(p), &text, &modules)
        })
        .collect();
    let mut g = String::new();
    let _ = writeln!(g, "pub const SCHEME: &str = {:?};", tokens::SCHEME);
    let _ = writeln!(
        g,
        "pub const BUILD_COMMIT: Option<&str> = {:?};",
        git_commit()
    );
    let _ = writeln!(g, "pub static STAGE_CODE: &[StageCode] = &[");
    for (name, roots) in STAGES {
        let mut files = Vec::new();
        for r in *roots {
            let p = Path::new(r);
            if p.exists() {
                collect(p, &mut files);
            }
        }
        files.sort();
        files.dedup();
        let members: Vec<&tokens::FileTokens> = files
            .iter()
            .filter_map(|f| toks.iter().find(|t| t.path == rel(f)))
            .collect();
        let set = tokens::set_fingerprint(&members);
        let _ = writeln!(
            g,
            "  StageCode {{ name: {name:?}, fingerprint: {:?}, files: &[",
            set.fingerprint
        );
        for (path, c) in &set.files {
            let _ = write!(
                g,
                "    MemberFile {{ path: {path:?}, tokens: {:?}, items: &[",
                c.tokens_hash()
            );
            for e in c.entries() {
                let _ = write!(g, "{e:?},");
            }
            let _ = write!(g, "], imports: &[");
            for i in &c.imports {
                let _ = write!(g, "{i:?},");
            }
            let _ = writeln!(g, "] }},");
        }
        let _ = writeln!(g, "  ], ambiguous: &[");
        for (n, why) in &set.ambiguous {
            let _ = writeln!(g, "    ({n:?}, {why:?}),");
        }
        let _ = writeln!(g, "  ] }},");
    }
    let _ = writeln!(g, "];");
    let _ = writeln!(g, "pub static SOURCES: &[SourceFile] = &[");
    for t in &toks {
        let _ = write!(g, "  SourceFile {{ path: {:?}, items: &[", t.path);
        for it in &t.items {
            let _ = write!(g, "{:?},", format!("{} {}", short(&it.hash), it.label));
        }
        let _ = writeln!(g, "] }},");
    }
    let _ = writeln!(g, "];");
    let out =
        PathBuf::from(std::env::var("OUT_DIR").expect("OUT_DIR")).join("code_fingerprints.rs");
    std::fs::write(&out, g).expect("write code_fingerprints.rs");
}
