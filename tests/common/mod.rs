//! Helpers shared by the integration tests, so that each test file says only what it checks:
//! the binary run in a directory, the smoke manifest, manifests parsed into plans, the layout of
//! cache entries, a state passed through the checkpoint file format, and (in `bitwise`) bit-for-bit
//! comparisons of tables, entries and caches.
#![allow(dead_code)]
mod bitwise;
#[allow(unused_imports)]
pub use bitwise::*;

use granstudy::study::simulate::SimState;
use granstudy::study::{checkpoint, Manifest, Plan, RunSpec};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub const BIN: &str = env!("CARGO_BIN_EXE_granstudy");

pub fn smoke_text() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("studies/smoke.toml"))
        .unwrap()
}

/// `granstudy args` in `dir`, without the fingerprint salt a developer's shell may set (the
/// tests assert on the real code fingerprint).
pub fn command(dir: &Path, args: &[&str]) -> Command {
    let mut c = Command::new(BIN);
    c.current_dir(dir)
        .args(args)
        .env_remove("GRANSTUDY_FINGERPRINT_SALT");
    c
}

/// [`command`] with the checkpoint interval `interval` (seconds, or "off").
pub fn command_with_interval(dir: &Path, args: &[&str], interval: &str) -> Command {
    let mut c = command(dir, args);
    c.env(checkpoint::INTERVAL_ENV, interval);
    c
}

/// stdout followed by stderr.
pub fn text_of(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Whether `granstudy args` in `dir` succeeded, and its output.
pub fn granstudy(dir: &Path, args: &[&str]) -> (bool, String) {
    let o = command(dir, args).output().unwrap();
    (o.status.success(), text_of(&o))
}

/// The output of `granstudy args` in `dir`, which must succeed.
pub fn granstudy_ok(dir: &Path, args: &[&str]) -> String {
    let (ok, text) = granstudy(dir, args);
    assert!(ok, "granstudy {args:?} failed:\n{text}");
    text
}

/// A temporary study directory: `study.toml`, and the cache and reports the binary writes there.
pub struct Env {
    pub dir: tempfile::TempDir,
}

impl Env {
    pub fn new(manifest: &str) -> Env {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("study.toml"), manifest).unwrap();
        Env { dir }
    }
    pub fn path(&self) -> &Path {
        self.dir.path()
    }
    pub fn cmd(&self, args: &[&str]) -> Command {
        command(self.path(), args)
    }
    pub fn run(&self, args: &[&str]) -> Output {
        self.cmd(args).output().unwrap()
    }
    pub fn ok(&self, args: &[&str]) -> String {
        granstudy_ok(self.path(), args)
    }
    pub fn write_manifest(&self, text: &str) {
        std::fs::write(self.path().join("study.toml"), text).unwrap();
    }
    pub fn sim_entries(&self) -> Vec<PathBuf> {
        entries(&self.path().join("cache"), "sim")
    }
}

/// The plan of manifest `text` (read as if from file `name`), or the refusal's message.
pub fn plan_of(name: &str, text: &str) -> Result<Plan, String> {
    Manifest::parse(Path::new(name), text.to_string())
        .map(Plan::from_manifest)
        .map_err(|e| e.to_string())
}

/// The directory of the simulation entry `key` in the cache at `cache`.
pub fn sim_entry(cache: &Path, key: &str) -> PathBuf {
    cache.join("sim").join(&key[..2]).join(key)
}

/// The parsed `meta.json` of the entry at `entry`.
pub fn meta_of(entry: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(entry.join("meta.json")).unwrap()).unwrap()
}

/// Entry directories `<root>/<stage>/<kk>/<key>` of a cache (complete or not).
pub fn entries(cache: &Path, stage: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for sh in std::fs::read_dir(cache.join(stage))
        .into_iter()
        .flatten()
        .flatten()
    {
        for e in std::fs::read_dir(sh.path()).into_iter().flatten().flatten() {
            let n = e.file_name().to_string_lossy().to_string();
            if e.path().is_dir() && !n.contains('.') {
                out.push(e.path());
            }
        }
    }
    out.sort();
    out
}

/// Checkpoint files `<root>/sim/<kk>/<key>.ckpt`.
pub fn checkpoints(cache: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for sh in std::fs::read_dir(cache.join("sim"))
        .into_iter()
        .flatten()
        .flatten()
    {
        for e in std::fs::read_dir(sh.path()).into_iter().flatten().flatten() {
            if e.file_name().to_string_lossy().ends_with(".ckpt") {
                out.push(e.path());
            }
        }
    }
    out.sort();
    out
}

/// The bytes of a checkpoint file of `st` (header, checksum, payload), as the runner writes it.
pub fn checkpoint_bytes(st: &SimState) -> Vec<u8> {
    let h = checkpoint::Header {
        key: "k".into(),
        granstudy_version: String::new(),
        codec: checkpoint::codec(),
        wall_s: 0.0,
        resumes: 0,
        t: 0.0,
        steps: st.sim.steps(),
        created_unix: 0,
        origin: None,
    };
    checkpoint::file_bytes(&h, &checkpoint::encode_state(st))
}

/// The state of checkpoint file `bytes` (checked and decoded for `spec`).
pub fn from_checkpoint_bytes(bytes: &[u8], spec: &RunSpec) -> SimState {
    let (_, payload) = checkpoint::parse_file(bytes, "k").unwrap();
    checkpoint::decode_state(payload, spec).unwrap()
}
