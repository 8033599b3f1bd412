//! Content-addressed cache of stage results.
//!
//! Key of the simulation stage = sha256(canonical sim part of the RunSpec ‖ SIM fingerprint);
//! key of the profile stage = sha256(sim key ‖ canonical measure settings ‖ PROFILE fingerprint).
//! The fingerprints hash the code tokens that can change each stage's result (build.rs,
//! [`fingerprint`]): editing the report, the CLI or the docs, a comment, or the formatting
//! recomputes nothing, and each entry records per-file hashes so a recomputation names the files.
//!
//! Layout: `<root>/<stage>/<key[..2]>/<key>/` holding the stage's files and `meta.json` (spec, key,
//! versions, host, wall time, threads, sha256 and size of every file). An entry is written into a
//! temporary sibling `.tmp-<key>-<pid>-<n>`, `meta.json` last, then renamed into place: the rename is
//! the commit, so a crashed run never leaves a directory that looks complete. `<key>.lock` beside it
//! is locked (`File::lock`, an advisory `flock`) by whoever computes the entry; a second process
//! waits, then reuses the result. Every read re-checks the checksums: a corrupt entry is reported,
//! removed under the lock and recomputed, never used.
//!
//! For tests only: the environment variable `GRANSTUDY_FINGERPRINT_SALT` is appended to both
//! fingerprints, simulating a code change without editing sources.
pub mod fingerprint;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, HashSet};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Cache errors (I/O with the path).
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    #[error("cache {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("cache entry {path}: {msg}")]
    Bad { path: String, msg: String },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CacheError + '_ {
    move |source| CacheError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Lowercase hex of bytes (sha2 0.11 digests do not format with `{:x}`).
pub fn hex(bytes: &[u8]) -> String {
    const DIGITS: &[u8; 16] = b"0123456789abcdef";
    let mut s = String::with_capacity(2 * bytes.len());
    for &b in bytes {
        s.push(DIGITS[usize::from(b >> 4)] as char);
        s.push(DIGITS[usize::from(b & 15)] as char);
    }
    s
}

/// Sidecar of `meta.json`: the sha256 (hex) of its exact bytes, written right after it.
pub const META_SUM: &str = "meta.json.sha256";

/// The sidecar text for `meta.json` bytes `text` (what [`Cache::commit`] writes to [`META_SUM`]).
pub fn meta_sum(text: &[u8]) -> String {
    format!("{}\n", hex(&Sha256::digest(text)))
}

/// sha256 of parts separated by a NUL byte, hex.
pub fn sha256_parts(parts: &[&str]) -> String {
    let mut h = Sha256::new();
    for p in parts {
        h.update(p.as_bytes());
        h.update([0u8]);
    }
    hex(&h.finalize())
}

fn salt() -> String {
    std::env::var("GRANSTUDY_FINGERPRINT_SALT").unwrap_or_default()
}

/// Version of what the simulation stage stores (files, columns); bump when that changes shape.
pub const SIM_FORMAT: &str = "granstudy-sim-format-1";
/// Version of what the profile stage stores.
pub const PROFILE_FORMAT: &str = "granstudy-profile-format-1";

/// Code set of the profile stage.
pub const PROFILE_CODE_SET: &str = "PROFILE";

/// Fingerprint of a stage's code: the token fingerprint of `code_set` (build.rs `STAGES`), the
/// stored `format`, and the test salt. Which set a stage uses is the caller's business
/// (`study::keys`): the cache only hashes what it is given.
pub fn code_fingerprint(code_set: &str, format: &str) -> String {
    sha256_parts(&[fingerprint::stage(code_set).fingerprint, format, &salt()])
}

/// A cache stage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    Sim,
    Profile,
}

impl Stage {
    pub fn dir(self) -> &'static str {
        match self {
            Stage::Sim => "sim",
            Stage::Profile => "profile",
        }
    }
    pub const ALL: [Stage; 2] = [Stage::Sim, Stage::Profile];
}

/// Checksum record of one file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FileSum {
    pub sha256: String,
    pub bytes: u64,
}

/// The completion record of an entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    pub stage: Stage,
    pub key: String,
    /// The RunSpec (whole, for the record; the key uses the stage's part).
    pub spec: serde_json::Value,
    pub granstudy_version: String,
    pub fingerprint: String,
    pub host: String,
    pub wall_s: f64,
    pub threads: usize,
    pub created_unix: u64,
    pub files: BTreeMap<String, FileSum>,
    /// Stage-specific facts (transient used, particle-steps…).
    pub info: serde_json::Value,
    /// Per-file token hashes of the code that produced the entry (absent in older entries).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub code: Option<fingerprint::CodeRecord>,
}

/// State of an entry on disk.
#[derive(Debug)]
pub enum Lookup {
    Missing,
    Complete(Box<Meta>),
    Corrupt(String),
}

fn sha256_file(path: &Path) -> Result<FileSum, CacheError> {
    use std::io::Read;
    let mut f = File::open(path).map_err(io(path))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    let mut n_total = 0u64;
    loop {
        let n = f.read(&mut buf).map_err(io(path))?;
        if n == 0 {
            break;
        }
        n_total += n as u64;
        h.update(&buf[..n]);
    }
    Ok(FileSum {
        sha256: hex(&h.finalize()),
        bytes: n_total,
    })
}

/// Check that a Parquet file opens: its footer and schema parse. Cheap (the footer only), and it
/// catches a file written unreadable but sealed with valid checksums. A panic of the parquet
/// crate on a malformed file is an error too.
fn parquet_footer(path: &Path) -> Result<(), String> {
    use parquet::file::reader::{FileReader, SerializedFileReader};
    let f = File::open(path).map_err(|e| e.to_string())?;
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        SerializedFileReader::new(f)
            .map(|r| r.metadata().file_metadata().schema_descr().num_columns())
    }));
    match r {
        Ok(Ok(_)) => Ok(()),
        Ok(Err(e)) => Err(format!("unreadable Parquet: {e}")),
        Err(_) => Err("unreadable Parquet (the reader failed on it)".into()),
    }
}

/// Host name, for the record.
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .or_else(|_| std::env::var("HOSTNAME"))
        .unwrap_or_else(|_| "unknown".into())
}

/// A held per-entry lock; released on drop.
pub struct EntryLock {
    _file: File,
    pub stage: Stage,
    pub key: String,
}

static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Interval between two attempts at a lock held by another process.
pub const LOCK_POLL: std::time::Duration = std::time::Duration::from_millis(50);

/// An entry being written. Dropped without [`TempEntry::commit`], it is removed.
pub struct TempEntry {
    dir: PathBuf,
    fin: PathBuf,
    committed: bool,
}

impl TempEntry {
    /// Directory to write the stage's files into.
    pub fn path(&self) -> &Path {
        &self.dir
    }
}

impl Drop for TempEntry {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// One entry as listed by `cache ls`.
#[derive(Debug, Clone)]
pub struct EntryInfo {
    pub stage: Stage,
    pub key: String,
    pub path: PathBuf,
    pub bytes: u64,
    pub meta: Option<Meta>,
}

/// The cache rooted at a directory (default `./cache`).
#[derive(Debug, Clone)]
pub struct Cache {
    pub root: PathBuf,
}

impl Cache {
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Cache { root: root.into() }
    }

    /// `<stage>/<first two characters of key>`. Characters, not bytes: `gc` and `verify` reach
    /// this with any name found in a shard, and a stray `aé…` panicked at a byte index.
    fn shard(&self, stage: Stage, key: &str) -> PathBuf {
        let n = key.char_indices().nth(2).map_or(key.len(), |(i, _)| i);
        self.root.join(stage.dir()).join(&key[..n])
    }
    /// Final directory of an entry.
    pub fn entry_dir(&self, stage: Stage, key: &str) -> PathBuf {
        self.shard(stage, key).join(key)
    }
    fn lock_path(&self, stage: Stage, key: &str) -> PathBuf {
        self.shard(stage, key).join(format!("{key}.lock"))
    }

    /// Record of a simulation the engine stopped (`<key>.failed.json` beside the entry). The key
    /// hashes the spec and the code, and the engine is deterministic, so re-running would fail
    /// identically: `granstudy run` reports the record instead (`cache gc` removes records of
    /// points no manifest keeps; delete the file to force a retry).
    pub fn failure_path(&self, stage: Stage, key: &str) -> PathBuf {
        self.shard(stage, key).join(format!("{key}.failed.json"))
    }

    /// Write a failure record atomically (temporary file + rename).
    pub fn record_failure(
        &self,
        stage: Stage,
        key: &str,
        record: &serde_json::Value,
    ) -> Result<(), CacheError> {
        let p = self.failure_path(stage, key);
        let dir = self.shard(stage, key);
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        let tmp = dir.join(format!(".tmp-{key}-{}.failed", std::process::id()));
        std::fs::write(&tmp, record.to_string()).map_err(io(&tmp))?;
        std::fs::rename(&tmp, &p).map_err(io(&p))
    }

    /// The failure record of `key`, if one exists and parses.
    pub fn failure(&self, stage: Stage, key: &str) -> Option<serde_json::Value> {
        let t = std::fs::read_to_string(self.failure_path(stage, key)).ok()?;
        serde_json::from_str(&t).ok()
    }

    /// Inspect an entry, verifying every file's checksum.
    pub fn lookup(&self, stage: Stage, key: &str) -> Lookup {
        let dir = self.entry_dir(stage, key);
        if !dir.exists() {
            return Lookup::Missing;
        }
        match Self::verify_dir(&dir, key) {
            Ok(m) => Lookup::Complete(Box::new(m)),
            Err(msg) => Lookup::Corrupt(msg),
        }
    }

    /// Check `meta.json` and the files it lists.
    fn verify_dir(dir: &Path, key: &str) -> Result<Meta, String> {
        let text = std::fs::read_to_string(dir.join("meta.json"))
            .map_err(|e| format!("meta.json: {e}"))?;
        // meta.json is checked against its own sidecar checksum first: a hand-edited spec, info or
        // file list would otherwise be trusted as the record of what was computed.
        let want = std::fs::read_to_string(dir.join(META_SUM)).map_err(|e| {
            format!("{META_SUM}: {e} (an entry without it was written by an older granstudy)")
        })?;
        if want != meta_sum(text.as_bytes()) {
            return Err("meta.json: checksum mismatch (edited or corrupt)".into());
        }
        let meta: Meta =
            serde_json::from_str(&text).map_err(|e| format!("meta.json is not valid: {e}"))?;
        if meta.key != key {
            return Err(format!(
                "meta.json names key {} but the entry is {key}",
                meta.key
            ));
        }
        for (name, sum) in &meta.files {
            let p = dir.join(name);
            let got = sha256_file(&p).map_err(|e| e.to_string())?;
            if got.bytes != sum.bytes {
                return Err(format!(
                    "{name}: {} bytes, meta.json says {}",
                    got.bytes, sum.bytes
                ));
            }
            if got.sha256 != sum.sha256 {
                return Err(format!("{name}: checksum mismatch (corrupt)"));
            }
            if name.ends_with(".parquet") {
                parquet_footer(&p).map_err(|e| format!("{name}: {e}"))?;
            }
        }
        Ok(meta)
    }

    fn open_lock(&self, stage: Stage, key: &str) -> Result<File, CacheError> {
        let shard = self.shard(stage, key);
        std::fs::create_dir_all(&shard).map_err(io(&shard))?;
        let p = self.lock_path(stage, key);
        std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&p)
            .map_err(io(&p))
    }

    /// Take the entry's lock if free; `None` when another process (or thread) holds it.
    pub fn try_lock(&self, stage: Stage, key: &str) -> Result<Option<EntryLock>, CacheError> {
        let f = self.open_lock(stage, key)?;
        match f.try_lock() {
            Ok(()) => Ok(Some(EntryLock {
                _file: f,
                stage,
                key: key.into(),
            })),
            Err(std::fs::TryLockError::WouldBlock) => Ok(None),
            Err(std::fs::TryLockError::Error(e)) => Err(io(&self.lock_path(stage, key))(e)),
        }
    }

    /// Wait for the entry's lock.
    pub fn lock(&self, stage: Stage, key: &str) -> Result<EntryLock, CacheError> {
        let f = self.open_lock(stage, key)?;
        f.lock().map_err(io(&self.lock_path(stage, key)))?;
        Ok(EntryLock {
            _file: f,
            stage,
            key: key.into(),
        })
    }

    /// Wait for the entry's lock, polling it (every [`LOCK_POLL`]) so that a set `stop` flag ends
    /// the wait at once: `Ok(None)` then. A blocking `flock` cannot be interrupted by our signal
    /// handler, which only sets the flag.
    pub fn lock_or_stop(
        &self,
        stage: Stage,
        key: &str,
        stop: &std::sync::atomic::AtomicBool,
    ) -> Result<Option<EntryLock>, CacheError> {
        let f = self.open_lock(stage, key)?;
        loop {
            match f.try_lock() {
                Ok(()) => {
                    return Ok(Some(EntryLock {
                        _file: f,
                        stage,
                        key: key.into(),
                    }))
                }
                Err(std::fs::TryLockError::WouldBlock) => {}
                Err(std::fs::TryLockError::Error(e)) => {
                    return Err(io(&self.lock_path(stage, key))(e))
                }
            }
            if stop.load(Ordering::SeqCst) {
                return Ok(None);
            }
            std::thread::sleep(LOCK_POLL);
        }
    }

    /// Is someone computing this entry now? (Does not create anything when no lock file exists.)
    pub fn is_locked(&self, stage: Stage, key: &str) -> bool {
        let p = self.lock_path(stage, key);
        let Ok(f) = std::fs::OpenOptions::new().write(true).open(&p) else {
            return false;
        };
        matches!(f.try_lock(), Err(std::fs::TryLockError::WouldBlock))
    }

    /// Start writing an entry (the lock proves we are its only writer). Removes stale temporary
    /// directories of this key left by crashed runs and a corrupt final directory.
    pub fn begin(&self, lock: &EntryLock) -> Result<TempEntry, CacheError> {
        let shard = self.shard(lock.stage, &lock.key);
        std::fs::create_dir_all(&shard).map_err(io(&shard))?;
        let prefix = format!(".tmp-{}-", lock.key);
        if let Ok(rd) = std::fs::read_dir(&shard) {
            for e in rd.flatten() {
                if e.file_name().to_string_lossy().starts_with(&prefix) {
                    let _ = std::fs::remove_dir_all(e.path());
                }
            }
        }
        let n = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
        let dir = shard.join(format!("{prefix}{}-{n}", std::process::id()));
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        Ok(TempEntry {
            dir,
            fin: self.entry_dir(lock.stage, &lock.key),
            committed: false,
        })
    }

    /// Finish an entry: checksum every file, write `meta.json` last, rename into place.
    pub fn commit(&self, mut tmp: TempEntry, mut meta: Meta) -> Result<Meta, CacheError> {
        let mut files = BTreeMap::new();
        let mut names: Vec<_> = std::fs::read_dir(&tmp.dir)
            .map_err(io(&tmp.dir))?
            .flatten()
            .map(|e| e.file_name().to_string_lossy().to_string())
            .filter(|n| n != "meta.json" && n != META_SUM)
            .collect();
        names.sort();
        for n in names {
            let p = tmp.dir.join(&n);
            if let Ok(f) = File::open(&p) {
                let _ = f.sync_all();
            }
            files.insert(n, sha256_file(&p)?);
        }
        meta.files = files;
        let mp = tmp.dir.join("meta.json");
        let text = serde_json::to_string_pretty(&meta).map_err(|e| CacheError::Bad {
            path: mp.display().to_string(),
            msg: e.to_string(),
        })?;
        {
            use std::io::Write;
            let mut f = File::create(&mp).map_err(io(&mp))?;
            f.write_all(text.as_bytes()).map_err(io(&mp))?;
            f.sync_all().map_err(io(&mp))?;
            let sp = tmp.dir.join(META_SUM);
            let mut f = File::create(&sp).map_err(io(&sp))?;
            f.write_all(meta_sum(text.as_bytes()).as_bytes())
                .map_err(io(&sp))?;
            f.sync_all().map_err(io(&sp))?;
        }
        if tmp.fin.exists() {
            // A corrupt entry (we hold the lock): move it aside, then delete.
            let trash = tmp
                .fin
                .with_extension(format!("trash-{}", std::process::id()));
            std::fs::rename(&tmp.fin, &trash).map_err(io(&tmp.fin))?;
            let _ = std::fs::remove_dir_all(&trash);
        }
        std::fs::rename(&tmp.dir, &tmp.fin).map_err(io(&tmp.fin))?;
        if let Some(parent) = tmp.fin.parent() {
            if let Ok(d) = File::open(parent) {
                let _ = d.sync_all();
            }
        }
        tmp.committed = true;
        Ok(meta)
    }

    /// Remove an entry (caller holds its lock).
    pub fn remove(&self, lock: &EntryLock) -> Result<(), CacheError> {
        let d = self.entry_dir(lock.stage, &lock.key);
        // A file (or link) where the entry directory belongs: a damaged cache, removed as such
        // (renaming it to a trash name and removing that as a directory failed, leaving it).
        if std::fs::symlink_metadata(&d).is_ok_and(|m| !m.is_dir()) {
            return std::fs::remove_file(&d).map_err(io(&d));
        }
        if d.exists() {
            let trash = d.with_extension(format!("trash-{}", std::process::id()));
            std::fs::rename(&d, &trash).map_err(io(&d))?;
            std::fs::remove_dir_all(&trash).map_err(io(&trash))?;
        }
        Ok(())
    }

    /// Every entry directory (complete or not), sorted by stage and key.
    pub fn entries(&self) -> Vec<EntryInfo> {
        let mut out = Vec::new();
        for stage in Stage::ALL {
            let sd = self.root.join(stage.dir());
            let Ok(shards) = std::fs::read_dir(&sd) else {
                continue;
            };
            let mut shards: Vec<_> = shards
                .flatten()
                .map(|e| e.path())
                .filter(|p| p.is_dir())
                .collect();
            shards.sort();
            for sh in shards {
                let Ok(rd) = std::fs::read_dir(&sh) else {
                    continue;
                };
                // Only names that are keys (a directory, or a file where an entry belongs: a
                // corrupt entry `verify` must count). Anything else is not the cache's: neither
                // listed nor removed (a stray `aé…` was "removed" through the wrong shard).
                let mut dirs: Vec<_> = rd
                    .flatten()
                    .map(|e| e.path())
                    .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(is_key))
                    .collect();
                dirs.sort();
                for d in dirs {
                    let key = d
                        .file_name()
                        .unwrap_or_default()
                        .to_string_lossy()
                        .to_string();
                    if key.starts_with('.') || key.contains('.') {
                        continue;
                    }
                    let bytes = dir_size(&d);
                    let meta = std::fs::read_to_string(d.join("meta.json"))
                        .ok()
                        .and_then(|t| serde_json::from_str(&t).ok());
                    out.push(EntryInfo {
                        stage,
                        key,
                        path: d,
                        bytes,
                        meta,
                    });
                }
            }
        }
        out
    }

    /// Verify every entry; returns (entry, problem) for the corrupt ones.
    pub fn verify_all(&self) -> Vec<(EntryInfo, String)> {
        self.entries()
            .into_iter()
            .filter_map(|e| Self::verify_dir(&e.path, &e.key).err().map(|m| (e, m)))
            .collect()
    }

    /// Every file and directory in the shards of `stage`, shards and names in sorted order.
    fn shard_files(&self, stage: Stage) -> Vec<std::fs::DirEntry> {
        let Ok(shards) = std::fs::read_dir(self.root.join(stage.dir())) else {
            return Vec::new();
        };
        let mut shards: Vec<_> = shards.flatten().map(|e| e.path()).collect();
        shards.sort();
        let mut out = Vec::new();
        for sh in shards {
            let mut files: Vec<_> = std::fs::read_dir(&sh)
                .into_iter()
                .flatten()
                .flatten()
                .collect();
            files.sort_by_key(|f| f.file_name());
            out.extend(files);
        }
        out
    }

    /// Failure records that do not parse, with why: [`Cache::failure`] reads them as absent, so
    /// the point runs again; `cache verify` names them (probe of session 16).
    pub fn unreadable_failures(&self) -> Vec<(PathBuf, String)> {
        let mut out = Vec::new();
        for stage in Stage::ALL {
            for f in self.shard_files(stage) {
                let p = f.path();
                if !p.to_string_lossy().ends_with(".failed.json") {
                    continue;
                }
                let why = match std::fs::read_to_string(&p) {
                    Ok(t) => serde_json::from_str::<serde_json::Value>(&t)
                        .err()
                        .map(|e| e.to_string()),
                    Err(e) => Some(e.to_string()),
                };
                if let Some(why) = why {
                    out.push((p, why));
                }
            }
        }
        out.sort();
        out
    }

    /// What [`Cache::gc`] would remove now: every entry whose (stage, key) is not in `keep`, plus
    /// stale temporary directories, trash, and the failure records, checkpoints and lock files of
    /// keys not kept (and checkpoint files left half-written by a killed run). Entries and files
    /// of a key locked by a running process are left out. `cache gc --dry-run` prints exactly
    /// this list, and `gc` removes exactly it (unless a process locks a key in between).
    pub fn gc_plan(&self, keep: &HashSet<(Stage, String)>) -> Vec<GcItem> {
        let mut out = Vec::new();
        for e in self.entries() {
            if keep.contains(&(e.stage, e.key.clone())) || self.is_locked(e.stage, &e.key) {
                continue;
            }
            out.push(GcItem {
                path: e.path,
                bytes: e.bytes,
                entry: Some((e.stage, e.key)),
                lock_of: None,
            });
        }
        for stage in Stage::ALL {
            for f in self.shard_files(stage) {
                let name = f.file_name().to_string_lossy().to_string();
                // Only names of a key's files: gc leaves what it does not know alone
                // (a stray `aé.lock` made it lock, and create, a shard `aé/`).
                let key_part = match name.strip_prefix(".tmp-") {
                    Some(rest) => rest.split('-').next().unwrap_or(""),
                    None => name.split('.').next().unwrap_or(""),
                };
                if !is_key(key_part) {
                    continue;
                }
                let stale = if name.starts_with(".tmp-") {
                    // Only when nobody holds that key's lock.
                    !self.is_locked(stage, key_part)
                } else if let Some((key, rest)) = name.split_once(".ckpt") {
                    // Checkpoints (`<key>.ckpt`) of points no manifest keeps, and temporary
                    // checkpoint files (`<key>.ckpt.tmp-<pid>`) left by a killed run; never
                    // while a run holds the key's lock, and a kept point's checkpoint stays
                    // (it is what a later run resumes from).
                    let kept = rest.is_empty() && keep.contains(&(stage, key.to_string()));
                    !kept && !self.is_locked(stage, key)
                } else if let Some(key) = name.strip_suffix(".failed.json") {
                    // Failure records of points no manifest keeps.
                    !keep.contains(&(stage, key.to_string()))
                } else if let Some(key) = name.strip_suffix(".lock") {
                    // Lock files of keys no manifest keeps (an entry's goes with it), unless
                    // a process holds the lock.
                    !keep.contains(&(stage, key.to_string())) && !self.is_locked(stage, key)
                } else {
                    name.contains(".trash-")
                };
                if stale {
                    let lock_of = name
                        .strip_suffix(".lock")
                        .map(|key| (stage, key.to_string()));
                    let p = f.path();
                    let bytes = if p.is_dir() {
                        dir_size(&p)
                    } else {
                        f.metadata().map(|m| m.len()).unwrap_or(0)
                    };
                    out.push(GcItem {
                        path: p,
                        bytes,
                        entry: None,
                        lock_of,
                    });
                }
            }
        }
        out
    }

    /// Remove what [`Cache::gc_plan`] lists (an entry or a lock file only under its lock, so
    /// what a process started meanwhile is kept). Returns what it removed.
    pub fn gc(&self, keep: &HashSet<(Stage, String)>) -> Result<Vec<GcItem>, CacheError> {
        let mut removed = Vec::new();
        for it in self.gc_plan(keep) {
            match (&it.entry, &it.lock_of) {
                (Some((stage, key)), _) => {
                    // Under the lock. An existing lock file is an item of its own, listed after
                    // the entry; one that taking the lock created goes now.
                    let lock_path = self.lock_path(*stage, key);
                    let had_lock_file = lock_path.exists();
                    let Some(lock) = self.try_lock(*stage, key)? else {
                        continue;
                    };
                    self.remove(&lock)?;
                    drop(lock);
                    if !had_lock_file {
                        let _ = std::fs::remove_file(&lock_path);
                    }
                }
                (None, Some((stage, key))) => {
                    let Some(lock) = self.try_lock(*stage, key)? else {
                        continue;
                    };
                    let _ = std::fs::remove_file(&it.path);
                    drop(lock);
                }
                (None, None) => {
                    if it.path.is_dir() {
                        let _ = std::fs::remove_dir_all(&it.path);
                    } else {
                        let _ = std::fs::remove_file(&it.path);
                    }
                }
            }
            removed.push(it);
        }
        Ok(removed)
    }
}

/// One thing `cache gc` removes.
#[derive(Debug, Clone)]
pub struct GcItem {
    pub path: PathBuf,
    pub bytes: u64,
    /// The entry's stage and key (`None`: a leftover file or directory).
    pub entry: Option<(Stage, String)>,
    /// For a lock file: its stage and key (removed only while nobody holds it).
    pub lock_of: Option<(Stage, String)>,
}

/// Whether `s` is a cache key: 64 hexadecimal digits (a sha256).
fn is_key(s: &str) -> bool {
    s.len() == 64 && s.bytes().all(|b| b.is_ascii_hexdigit())
}

fn dir_size(d: &Path) -> u64 {
    std::fs::read_dir(d)
        .map(|rd| {
            rd.flatten()
                .filter_map(|e| e.metadata().ok())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0)
}

/// Seconds since the Unix epoch.
pub fn now_unix() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta(key: &str) -> Meta {
        Meta {
            stage: Stage::Sim,
            key: key.into(),
            spec: serde_json::json!({}),
            granstudy_version: "t".into(),
            fingerprint: "f".into(),
            host: host_name(),
            wall_s: 0.0,
            threads: 1,
            created_unix: now_unix(),
            files: BTreeMap::new(),
            info: serde_json::Value::Null,
            code: None,
        }
    }

    #[test]
    fn commit_verify_corrupt_and_lock() {
        let d = tempfile::tempdir().unwrap();
        let c = Cache::new(d.path());
        let key = sha256_parts(&["x"]);
        assert!(matches!(c.lookup(Stage::Sim, &key), Lookup::Missing));
        let lock = c.try_lock(Stage::Sim, &key).unwrap().expect("free");
        // A second lock attempt (another open file description) must see it held.
        assert!(c.try_lock(Stage::Sim, &key).unwrap().is_none());
        assert!(c.is_locked(Stage::Sim, &key));
        let tmp = c.begin(&lock).unwrap();
        std::fs::write(tmp.path().join("a.bin"), b"hello").unwrap();
        // Not complete before commit.
        assert!(matches!(c.lookup(Stage::Sim, &key), Lookup::Missing));
        c.commit(tmp, meta(&key)).unwrap();
        drop(lock);
        assert!(!c.is_locked(Stage::Sim, &key));
        assert!(matches!(c.lookup(Stage::Sim, &key), Lookup::Complete(_)));
        // Flip a byte: detected.
        let f = c.entry_dir(Stage::Sim, &key).join("a.bin");
        std::fs::write(&f, b"hellO").unwrap();
        assert!(matches!(c.lookup(Stage::Sim, &key), Lookup::Corrupt(_)));
        assert_eq!(c.verify_all().len(), 1);
        // Truncate: detected.
        std::fs::write(&f, b"hel").unwrap();
        assert!(matches!(c.lookup(Stage::Sim, &key), Lookup::Corrupt(_)));
        std::fs::write(&f, b"hello").unwrap();
        assert!(matches!(c.lookup(Stage::Sim, &key), Lookup::Complete(_)));
        // An edit of a record-only field of meta.json (the data files intact): detected.
        let mp = c.entry_dir(Stage::Sim, &key).join("meta.json");
        let text = std::fs::read_to_string(&mp).unwrap();
        std::fs::write(&mp, text.replace("\"wall_s\": 0.0", "\"wall_s\": 1.0")).unwrap();
        match c.lookup(Stage::Sim, &key) {
            Lookup::Corrupt(m) => assert!(m.contains("meta.json: checksum"), "{m}"),
            l => panic!("edited meta.json accepted: {l:?}"),
        }
        // A missing sidecar (an entry of an older granstudy): not trusted either.
        std::fs::write(&mp, &text).unwrap();
        std::fs::remove_file(c.entry_dir(Stage::Sim, &key).join(META_SUM)).unwrap();
        assert!(matches!(c.lookup(Stage::Sim, &key), Lookup::Corrupt(_)));
        // gc with nothing kept removes it.
        let removed = c.gc(&HashSet::new()).unwrap();
        assert_eq!(removed.iter().filter(|i| i.entry.is_some()).count(), 1);
        assert!(c.entries().is_empty());
    }

    #[test]
    fn dropped_temp_entry_leaves_nothing() {
        let d = tempfile::tempdir().unwrap();
        let c = Cache::new(d.path());
        let key = sha256_parts(&["y"]);
        let lock = c.lock(Stage::Profile, &key).unwrap();
        {
            let tmp = c.begin(&lock).unwrap();
            std::fs::write(tmp.path().join("p"), b"1").unwrap();
        }
        assert!(matches!(c.lookup(Stage::Profile, &key), Lookup::Missing));
        assert!(c.entries().is_empty());
    }
}
