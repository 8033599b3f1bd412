//! Checkpoints of a running simulation: `cache/sim/<key[..2]>/<key>.ckpt` beside the entry.
//!
//! A checkpoint holds a [`SimState`] (engine state, series and snapshots so far, the transient or
//! averaging state with the sampler's sums, step counters) and a small JSON header (key, version,
//! wall time so far, resume count, time reached). Everything numeric is stored by bit pattern, so
//! the resumed run ends bit-identical to an uninterrupted one (tests/resume.rs).
//!
//! File: `MAGIC ‖ u64 header length ‖ header JSON ‖ u64 payload length ‖ payload ‖ sha256 of all
//! before`. It is written to `<key>.ckpt.tmp-<pid>` and renamed over the old one, so a kill at any
//! moment leaves the previous checkpoint or the new one, whole. It is written and read only by the
//! holder of the entry's lock. A checkpoint that fails any check (checksum, magic, key, codec
//! version, shape) is ignored and the run starts over: a checkpoint can save time, never change a
//! result.
//!
//! This file is not part of the simulation fingerprint (it changes no result); instead
//! `CODEC` is a hash of this file's source, so a checkpoint written by other code is never read.
use super::plan::RunSpec;
use super::simulate::{
    FlowState, SimState, Snapshot, StageState, TransientRecord, WatchEvent, WatchdogRecord,
};
use crate::cache::{self, Cache, Stage};
use crate::dem::start::OrderCheck;
use crate::dem::{self, SeriesSample, Simulation};
use crate::measure::{Sampler, SteadyVerdict};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::time::Duration;

const MAGIC: &[u8] = b"granstudy-sim-checkpoint-v1\0";

/// Default wall time between periodic checkpoints (5 min: a few seconds of writing per hour at most).
pub const DEFAULT_INTERVAL: Duration = Duration::from_secs(300);

/// Environment variable overriding [`DEFAULT_INTERVAL`], in seconds (fractions allowed; `0`: at
/// every series sample; `off`: no periodic checkpoints, only on SIGTERM/SIGINT). Not part of any
/// cache key: when a checkpoint is taken cannot change the result.
pub const INTERVAL_ENV: &str = "GRANSTUDY_CHECKPOINT_INTERVAL";

/// Why a checkpoint cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("checkpoint {path}: {msg}")]
    Bad { path: String, msg: String },
    #[error("checkpoint {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
}

/// Header of a checkpoint (informational except `key` and `codec`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Header {
    pub key: String,
    pub granstudy_version: String,
    /// Hash of this file's source (the codec).
    pub codec: String,
    /// Wall time spent on the run so far, all segments [s].
    pub wall_s: f64,
    /// How many times the run was resumed before this checkpoint was written.
    pub resumes: u64,
    /// Simulated time and step reached.
    pub t: f64,
    pub steps: u64,
    pub created_unix: u64,
}

/// Hash of this file's source: checkpoints are read only by the code that wrote them.
pub fn codec() -> String {
    cache::sha256_parts(&[include_str!("checkpoint.rs"), env!("CARGO_PKG_VERSION")])
}

/// Periodic checkpoint interval from [`INTERVAL_ENV`] (`None`: only on a stop signal).
pub fn interval() -> Option<Duration> {
    match std::env::var(INTERVAL_ENV) {
        Err(_) => Some(DEFAULT_INTERVAL),
        Ok(v) if v.trim() == "off" => None,
        Ok(v) => match v.trim().parse::<f64>() {
            Ok(s) if s.is_finite() && s >= 0.0 => Some(Duration::from_secs_f64(s)),
            _ => Some(DEFAULT_INTERVAL),
        },
    }
}

/// Path of the checkpoint of simulation entry `key`.
pub fn path(cache: &Cache, key: &str) -> PathBuf {
    let d = cache.entry_dir(Stage::Sim, key);
    let name = format!("{key}.ckpt");
    d.with_file_name(name)
}

// ---- binary codec -------------------------------------------------------------------------

struct W(Vec<u8>);
impl W {
    fn u(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f(&mut self, v: f64) {
        self.u(v.to_bits());
    }
    fn fs(&mut self, v: &[f64]) {
        self.u(v.len() as u64);
        for &x in v {
            self.f(x);
        }
    }
    fn bytes(&mut self, b: &[u8]) {
        self.u(b.len() as u64);
        self.0.extend_from_slice(b);
    }
    fn check(&mut self, c: &OrderCheck) {
        for v in [
            c.t,
            c.psi6,
            c.vx_low,
            c.vx_up,
            c.shear_index,
            c.band,
            c.band_lo,
        ] {
            self.f(v);
        }
    }
    fn watch(&mut self, w: &WatchdogRecord) {
        self.u(w.recovers as u64);
        for v in [w.checks, w.strikes, w.attempt, w.checked_step] {
            self.u(v);
        }
        self.f(w.discarded);
        self.u(w.events.len() as u64);
        for e in &w.events {
            self.u(e.attempt);
            self.u(e.state.to_code());
            self.check(&e.check);
            self.u(e.recovered as u64);
        }
        match (&w.last, w.last_state) {
            (Some(c), Some(s)) => {
                self.u(1);
                self.check(c);
                self.u(s.to_code());
            }
            _ => self.u(0),
        }
    }
    fn verdict(&mut self, v: &Option<SteadyVerdict>) {
        match v {
            None => self.u(0),
            Some(v) => {
                self.u(1);
                self.u(v.steady as u64);
                self.f(v.drift);
                self.f(v.drift_err);
                self.bytes(v.detail.as_bytes());
            }
        }
    }
}

struct R<'a> {
    d: &'a [u8],
    pos: usize,
}
type Res<T> = Result<T, String>;
impl<'a> R<'a> {
    fn take(&mut self, n: usize) -> Res<&'a [u8]> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|e| *e <= self.d.len())
            .ok_or("truncated")?;
        let s = &self.d[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn u(&mut self) -> Res<u64> {
        let mut a = [0u8; 8];
        a.copy_from_slice(self.take(8)?);
        Ok(u64::from_le_bytes(a))
    }
    fn f(&mut self) -> Res<f64> {
        self.u().map(f64::from_bits)
    }
    /// A count of items of at least `item` bytes each: bounded by what is left (no huge allocation).
    fn count(&mut self, item: usize) -> Res<usize> {
        let n = self.u()?;
        let left = (self.d.len() - self.pos) / item.max(1);
        if n > left as u64 {
            return Err(format!("count {n} exceeds the data left"));
        }
        Ok(n as usize)
    }
    fn fs(&mut self) -> Res<Vec<f64>> {
        let n = self.count(8)?;
        (0..n).map(|_| self.f()).collect()
    }
    fn bytes(&mut self) -> Res<&'a [u8]> {
        let n = self.count(1)?;
        self.take(n)
    }
    fn flag(&mut self) -> Res<bool> {
        match self.u()? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(format!("flag {v} is not 0 or 1")),
        }
    }
    fn check(&mut self) -> Res<OrderCheck> {
        Ok(OrderCheck {
            t: self.f()?,
            psi6: self.f()?,
            vx_low: self.f()?,
            vx_up: self.f()?,
            shear_index: self.f()?,
            band: self.f()?,
            band_lo: self.f()?,
        })
    }
    fn state(&mut self) -> Res<FlowState> {
        let c = self.u()?;
        FlowState::from_code(c).ok_or_else(|| format!("flow state code {c}"))
    }
    fn watch(&mut self) -> Res<WatchdogRecord> {
        let recovers = self.flag()?;
        let (checks, strikes, attempt, checked_step) = (self.u()?, self.u()?, self.u()?, self.u()?);
        let discarded = self.f()?;
        let ne = self.count(8 * 8)?;
        let mut events = Vec::with_capacity(ne);
        for _ in 0..ne {
            events.push(WatchEvent {
                attempt: self.u()?,
                state: self.state()?,
                check: self.check()?,
                recovered: self.flag()?,
            });
        }
        let (last, last_state) = if self.flag()? {
            (Some(self.check()?), Some(self.state()?))
        } else {
            (None, None)
        };
        Ok(WatchdogRecord {
            recovers,
            checks,
            strikes,
            attempt,
            discarded,
            events,
            last,
            last_state,
            checked_step,
        })
    }
    fn verdict(&mut self) -> Res<Option<SteadyVerdict>> {
        if !self.flag()? {
            return Ok(None);
        }
        Ok(Some(SteadyVerdict {
            steady: self.flag()?,
            drift: self.f()?,
            drift_err: self.f()?,
            detail: String::from_utf8(self.bytes()?.to_vec()).map_err(|e| e.to_string())?,
        }))
    }
}

/// Encode a state (the payload of a checkpoint file).
pub fn encode_state(st: &SimState) -> Vec<u8> {
    let mut w = W(Vec::new());
    w.bytes(&st.sim.checkpoint().data);
    w.u(st.n_flow as u64);
    w.u(st.series.len() as u64);
    for s in &st.series {
        for v in [s.t, s.ke, s.ke_rot, s.vx_mean, s.surface, s.max_overlap] {
            w.f(v);
        }
    }
    w.u(st.snapshots.len() as u64);
    for s in &st.snapshots {
        w.f(s.t);
        let p = &s.particles;
        for v in [
            &p.x, &p.y, &p.vx, &p.vy, &p.omega, &p.radius, &p.mass, &p.inertia,
        ] {
            w.fs(v);
        }
    }
    match &st.stage {
        StageState::Transient {
            checks,
            verdict,
            target,
        } => {
            w.u(0);
            w.u(*checks as u64);
            w.verdict(verdict);
            w.u(target.is_some() as u64);
            w.u(target.unwrap_or(0));
        }
        StageState::Average {
            transient,
            start,
            sampler,
        } => {
            w.u(1);
            w.u(transient.auto as u64);
            w.f(transient.length);
            w.u(match transient.steady_reached {
                None => 0,
                Some(false) => 1,
                Some(true) => 2,
            });
            w.verdict(&transient.verdict);
            w.u(transient.checks as u64);
            w.u(*start);
            w.bytes(&sampler.to_bytes());
        }
    }
    w.watch(&st.watch);
    w.0
}

/// Decode a payload; checks every length, and that the state fits `spec` (time step, number of
/// disks). Never panics on bad data (a panic inside the engine's restore is caught as well).
pub fn decode_state(data: &[u8], spec: &RunSpec) -> Result<SimState, String> {
    let mut r = R { d: data, pos: 0 };
    let ck = dem::Checkpoint {
        data: r.bytes()?.to_vec(),
    };
    let sim = std::panic::catch_unwind(|| Simulation::restore(&ck))
        .map_err(|_| "the engine failed to restore its state".to_string())?
        .map_err(|e| e.to_string())?;
    let n_flow = r.u()? as usize;
    if n_flow != sim.particles().len() || n_flow != spec.n_flow() {
        return Err(format!(
            "{n_flow} flowing disks, the engine state has {} and the spec {}",
            sim.particles().len(),
            spec.n_flow()
        ));
    }
    if sim.dt().to_bits() != spec.run.dt.to_bits() {
        return Err(format!(
            "time step {} differs from the spec's {}",
            sim.dt(),
            spec.run.dt
        ));
    }
    let ns = r.count(48)?;
    let mut series = Vec::with_capacity(ns);
    for _ in 0..ns {
        series.push(SeriesSample {
            t: r.f()?,
            ke: r.f()?,
            ke_rot: r.f()?,
            vx_mean: r.f()?,
            surface: r.f()?,
            max_overlap: r.f()?,
        });
    }
    let nsnap = r.count(8 * 9)?;
    let mut snapshots = Vec::with_capacity(nsnap);
    for _ in 0..nsnap {
        let t = r.f()?;
        let particles = dem::Particles {
            x: r.fs()?,
            y: r.fs()?,
            vx: r.fs()?,
            vy: r.fs()?,
            omega: r.fs()?,
            radius: r.fs()?,
            mass: r.fs()?,
            inertia: r.fs()?,
        };
        let n = particles.x.len();
        let p = &particles;
        if [&p.y, &p.vx, &p.vy, &p.omega, &p.radius, &p.mass, &p.inertia]
            .iter()
            .any(|v| v.len() != n)
            || n != n_flow
        {
            return Err("snapshot arrays of different lengths".into());
        }
        snapshots.push(Snapshot { t, particles });
    }
    let mut stage = match r.u()? {
        0 => {
            let checks = r.u()? as usize;
            let verdict = r.verdict()?;
            let has = r.flag()?;
            let tg = r.u()?;
            StageState::Transient {
                checks,
                verdict,
                target: has.then_some(tg),
            }
        }
        1 => {
            let auto = r.flag()?;
            let length = r.f()?;
            let steady_reached = match r.u()? {
                0 => None,
                1 => Some(false),
                2 => Some(true),
                v => return Err(format!("steady_reached code {v}")),
            };
            let verdict = r.verdict()?;
            let checks = r.u()? as usize;
            let start = r.u()?;
            if start > sim.steps() {
                return Err(format!(
                    "averaging starts at step {start}, after the engine's {}",
                    sim.steps()
                ));
            }
            let sampler = Sampler::from_bytes(r.bytes()?).map_err(|e| e.to_string())?;
            StageState::Average {
                transient: TransientRecord {
                    auto,
                    length,
                    steady_reached,
                    verdict,
                    checks,
                    watchdog: Box::default(),
                },
                start,
                sampler,
            }
        }
        v => return Err(format!("stage code {v}")),
    };
    let watch = r.watch()?;
    if let StageState::Average { transient, .. } = &mut stage {
        *transient.watchdog = watch.clone();
    }
    if r.pos != data.len() {
        return Err("trailing data".into());
    }
    if series.is_empty() || snapshots.is_empty() {
        return Err("no series sample or snapshot (a run records both at t = 0)".into());
    }
    Ok(SimState {
        sim,
        series,
        snapshots,
        n_flow,
        stage,
        watch,
    })
}

fn sha256(b: &[u8]) -> [u8; 32] {
    let mut h = Sha256::new();
    h.update(b);
    h.finalize().into()
}

/// The bytes of a checkpoint file.
pub fn file_bytes(header: &Header, payload: &[u8]) -> Vec<u8> {
    let hj = serde_json::to_vec(header).unwrap_or_default();
    let mut w = W(MAGIC.to_vec());
    w.bytes(&hj);
    w.bytes(payload);
    let sum = sha256(&w.0);
    w.0.extend_from_slice(&sum);
    w.0
}

/// Split and verify a checkpoint file's bytes: (header, payload). Checks checksum, magic, key and
/// codec.
pub fn parse_file<'a>(b: &'a [u8], key: &str) -> Result<(Header, &'a [u8]), String> {
    if b.len() < MAGIC.len() + 32 {
        return Err(format!("{} bytes: truncated", b.len()));
    }
    let (body, sum) = b.split_at(b.len() - 32);
    if sha256(body) != sum {
        return Err("checksum mismatch (truncated or corrupt)".into());
    }
    if !body.starts_with(MAGIC) {
        return Err("not a granstudy checkpoint (magic)".into());
    }
    let mut r = R {
        d: body,
        pos: MAGIC.len(),
    };
    let header: Header = serde_json::from_slice(r.bytes()?).map_err(|e| format!("header: {e}"))?;
    if header.key != key {
        return Err(format!("written for key {}, not {key}", header.key));
    }
    if header.codec != codec() {
        return Err("written by another granstudy build (codec differs)".into());
    }
    let payload = r.bytes()?;
    if r.pos != body.len() {
        return Err("trailing data".into());
    }
    Ok((header, payload))
}

/// Write a checkpoint atomically (temporary file, fsync, rename). Returns its size in bytes.
pub fn save(path: &Path, header: &Header, st: &SimState) -> Result<u64, CheckpointError> {
    use std::io::Write;
    let io = |source| CheckpointError::Io {
        path: path.display().to_string(),
        source,
    };
    let bytes = file_bytes(header, &encode_state(st));
    let tmp = tmp_path(path);
    {
        let mut f = std::fs::File::create(&tmp).map_err(io)?;
        f.write_all(&bytes).map_err(io)?;
        f.sync_all().map_err(io)?;
    }
    std::fs::rename(&tmp, path).map_err(io)?;
    if let Some(parent) = path.parent() {
        if let Ok(d) = std::fs::File::open(parent) {
            let _ = d.sync_all();
        }
    }
    Ok(bytes.len() as u64)
}

fn tmp_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(format!(".tmp-{}", std::process::id()));
    path.with_file_name(name)
}

/// Load the checkpoint at `path` for `key`/`spec`: `Ok(None)` when there is none, `Err` (naming
/// the problem) when it exists but cannot be used. Also removes temporary files of crashed
/// writers (the caller holds the entry's lock, so nobody else writes them).
pub fn load(
    path: &Path,
    key: &str,
    spec: &RunSpec,
) -> Result<Option<(Header, SimState)>, CheckpointError> {
    if let (Some(dir), Some(name)) = (path.parent(), path.file_name()) {
        let prefix = format!("{}.tmp-", name.to_string_lossy());
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    let b = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => {
            return Err(CheckpointError::Io {
                path: path.display().to_string(),
                source,
            })
        }
    };
    let bad = |msg: String| CheckpointError::Bad {
        path: path.display().to_string(),
        msg,
    };
    let (header, payload) = parse_file(&b, key).map_err(bad)?;
    let st = decode_state(payload, spec).map_err(bad)?;
    if st.sim.steps() != header.steps {
        return Err(bad(format!(
            "header says step {}, the state is at {}",
            header.steps,
            st.sim.steps()
        )));
    }
    Ok(Some((header, st)))
}

/// Remove a checkpoint (after its entry is complete, or when it is unusable).
pub fn remove(path: &Path) {
    let _ = std::fs::remove_file(path);
}
