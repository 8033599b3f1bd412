//! Stage fingerprints: a hash of the sources that can change each cached stage's result.
//!
//! The cache key of a stage is sha256(canonical spec ‖ fingerprint). Editing the report, the CLI or
//! the docs changes no fingerprint, so it recomputes nothing; editing the engine changes the
//! simulation fingerprint and so recomputes every run.
use sha2::{Digest, Sha256};
use std::path::Path;

/// Files (or directories, recursively) whose content defines each stage.
const STAGES: &[(&str, &[&str])] = &[
    // Simulation stage: the engine and the in-run sampler that writes the stored sums.
    (
        "SIM",
        &["src/dem", "src/measure/sample.rs", "src/study/simulate.rs"],
    ),
    // Profile stage: everything that turns stored sums into profiles.
    ("PROFILE", &["src/measure"]),
];

fn collect(path: &Path, out: &mut Vec<std::path::PathBuf>) {
    if path.is_dir() {
        let mut entries: Vec<_> = std::fs::read_dir(path)
            .expect("read_dir")
            .map(|e| e.expect("dir entry").path())
            .collect();
        entries.sort();
        for e in entries {
            collect(&e, out);
        }
    } else if path.extension().is_some_and(|e| e == "rs") {
        out.push(path.to_path_buf());
    }
}

fn main() {
    for (name, roots) in STAGES {
        let mut files = Vec::new();
        for r in *roots {
            println!("cargo:rerun-if-changed={r}");
            let p = Path::new(r);
            if p.exists() {
                collect(p, &mut files);
            }
        }
        files.sort();
        files.dedup();
        let mut h = Sha256::new();
        for f in &files {
            h.update(f.to_string_lossy().as_bytes());
            h.update([0u8]);
            h.update(std::fs::read(f).expect("read source"));
            h.update([0u8]);
        }
        let hex: String = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
        println!("cargo:rustc-env=GRANSTUDY_{name}_FINGERPRINT={hex}");
    }
}
