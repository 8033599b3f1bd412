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
//! [`codec`] is a hash of this file's source and of the byte codec's (`src/codec.rs`, which
//! writes every field), so a checkpoint written by other code is never read.
use super::plan::RunSpec;
use super::simulate::{
    FlowState, SimState, Snapshot, StageState, TransientRecord, WatchEvent, WatchdogRecord,
};
use crate::cache::{self, Cache, Stage};
use crate::codec::{Reader, Writer};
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
    /// Where the run's first segment started, when not at t = 0 of its own: `continued_from`
    /// (the parent's end state) and `extended_from` (a cached run of its family), the records
    /// `meta.json` `info` keeps. A resumed segment starts from this checkpoint, so without them
    /// the entry would forget its origin.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin: Option<serde_json::Value>,
}

/// Hash of this file's and the byte codec's source: checkpoints are read only by the code that
/// wrote them.
pub fn codec() -> String {
    cache::sha256_parts(&[
        include_str!("checkpoint.rs"),
        include_str!("../codec.rs"),
        env!("CARGO_PKG_VERSION"),
    ])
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

// ---- the payload's records (fields in the crate's byte codec) ----------------------------

fn put_check(w: &mut Writer, c: &OrderCheck) {
    for v in [
        c.t,
        c.psi6,
        c.vx_low,
        c.vx_up,
        c.shear_index,
        c.band,
        c.band_lo,
    ] {
        w.f64(v);
    }
}

fn put_watch(w: &mut Writer, wr: &WatchdogRecord) {
    w.flag(wr.recovers);
    for v in [wr.checks, wr.strikes, wr.attempt, wr.checked_step] {
        w.u64(v);
    }
    w.f64(wr.discarded);
    w.u64(wr.events.len() as u64);
    for e in &wr.events {
        w.u64(e.attempt);
        w.u64(e.state.to_code());
        put_check(w, &e.check);
        w.flag(e.recovered);
    }
    match (&wr.last, wr.last_state) {
        (Some(c), Some(s)) => {
            w.flag(true);
            put_check(w, c);
            w.u64(s.to_code());
        }
        _ => w.flag(false),
    }
}

fn put_verdict(w: &mut Writer, v: &Option<SteadyVerdict>) {
    match v {
        None => w.flag(false),
        Some(v) => {
            w.flag(true);
            w.flag(v.steady);
            w.f64(v.drift);
            w.f64(v.drift_err);
            w.bytes(v.detail.as_bytes());
        }
    }
}

type Res<T> = Result<T, String>;

fn get_check(r: &mut Reader) -> Res<OrderCheck> {
    Ok(OrderCheck {
        t: r.f64()?,
        psi6: r.f64()?,
        vx_low: r.f64()?,
        vx_up: r.f64()?,
        shear_index: r.f64()?,
        band: r.f64()?,
        band_lo: r.f64()?,
    })
}

fn get_state(r: &mut Reader) -> Res<FlowState> {
    let c = r.u64()?;
    FlowState::from_code(c).ok_or_else(|| format!("flow state code {c}"))
}

fn get_watch(r: &mut Reader) -> Res<WatchdogRecord> {
    let recovers = r.flag()?;
    let (checks, strikes, attempt, checked_step) = (r.u64()?, r.u64()?, r.u64()?, r.u64()?);
    let discarded = r.f64()?;
    let ne = r.count(8 * 8)?;
    let mut events = Vec::with_capacity(ne);
    for _ in 0..ne {
        events.push(WatchEvent {
            attempt: r.u64()?,
            state: get_state(r)?,
            check: get_check(r)?,
            recovered: r.flag()?,
        });
    }
    let (last, last_state) = if r.flag()? {
        (Some(get_check(r)?), Some(get_state(r)?))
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

fn get_verdict(r: &mut Reader) -> Res<Option<SteadyVerdict>> {
    if !r.flag()? {
        return Ok(None);
    }
    Ok(Some(SteadyVerdict {
        steady: r.flag()?,
        drift: r.f64()?,
        drift_err: r.f64()?,
        detail: String::from_utf8(r.bytes()?.to_vec()).map_err(|e| e.to_string())?,
    }))
}

/// Encode a state (the payload of a checkpoint file).
pub fn encode_state(st: &SimState) -> Vec<u8> {
    let mut w = Writer::new();
    w.bytes(&st.sim.checkpoint().data);
    w.u64(st.n_flow as u64);
    w.u64(st.series.len() as u64);
    for s in &st.series {
        for v in [s.t, s.ke, s.ke_rot, s.vx_mean, s.surface, s.max_overlap] {
            w.f64(v);
        }
    }
    w.u64(st.snapshots.len() as u64);
    for s in &st.snapshots {
        w.f64(s.t);
        let p = &s.particles;
        for v in [
            &p.x, &p.y, &p.vx, &p.vy, &p.omega, &p.radius, &p.mass, &p.inertia,
        ] {
            w.f64s(v);
        }
    }
    match &st.stage {
        StageState::Transient {
            checks,
            verdict,
            target,
        } => {
            w.u64(0);
            w.u64(*checks as u64);
            put_verdict(&mut w, verdict);
            w.flag(target.is_some());
            w.u64(target.unwrap_or(0));
        }
        StageState::Average {
            transient,
            start,
            sampler,
        } => {
            w.u64(1);
            w.flag(transient.auto);
            w.f64(transient.length);
            w.u64(match transient.steady_reached {
                None => 0,
                Some(false) => 1,
                Some(true) => 2,
            });
            put_verdict(&mut w, &transient.verdict);
            w.u64(transient.checks as u64);
            w.u64(*start);
            w.bytes(&sampler.to_bytes());
        }
    }
    put_watch(&mut w, &st.watch);
    w.into_bytes()
}

/// Decode a payload; checks every length, and that the state fits `spec` (time step, number of
/// disks). Never panics on bad data (a panic inside the engine's restore is caught as well).
pub fn decode_state(data: &[u8], spec: &RunSpec) -> Result<SimState, String> {
    let mut r = Reader::new(data);
    let ck = dem::Checkpoint {
        data: r.bytes()?.to_vec(),
    };
    let sim = std::panic::catch_unwind(|| Simulation::restore(&ck))
        .map_err(|_| "the engine failed to restore its state".to_string())?
        .map_err(|e| e.to_string())?;
    let n_flow = r.u64()? as usize;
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
            t: r.f64()?,
            ke: r.f64()?,
            ke_rot: r.f64()?,
            vx_mean: r.f64()?,
            surface: r.f64()?,
            max_overlap: r.f64()?,
        });
    }
    let nsnap = r.count(8 * 9)?;
    let mut snapshots = Vec::with_capacity(nsnap);
    for _ in 0..nsnap {
        let t = r.f64()?;
        let particles = dem::Particles {
            x: r.f64s()?,
            y: r.f64s()?,
            vx: r.f64s()?,
            vy: r.f64s()?,
            omega: r.f64s()?,
            radius: r.f64s()?,
            mass: r.f64s()?,
            inertia: r.f64s()?,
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
    let mut stage = match r.u64()? {
        0 => {
            let checks = r.u64()? as usize;
            let verdict = get_verdict(&mut r)?;
            let has = r.flag()?;
            let tg = r.u64()?;
            StageState::Transient {
                checks,
                verdict,
                target: has.then_some(tg),
            }
        }
        1 => {
            let auto = r.flag()?;
            let length = r.f64()?;
            let steady_reached = match r.u64()? {
                0 => None,
                1 => Some(false),
                2 => Some(true),
                v => return Err(format!("steady_reached code {v}")),
            };
            let verdict = get_verdict(&mut r)?;
            let checks = r.u64()? as usize;
            let start = r.u64()?;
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
    let watch = get_watch(&mut r)?;
    if let StageState::Average { transient, .. } = &mut stage {
        *transient.watchdog = watch.clone();
    }
    r.finish()?;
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
    let mut w = Writer::new();
    w.raw(MAGIC);
    w.bytes(&hj);
    w.bytes(payload);
    let sum = sha256(w.as_bytes());
    w.raw(&sum);
    w.into_bytes()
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
    let mut r = Reader::new(&body[MAGIC.len()..]);
    let header: Header = serde_json::from_slice(r.bytes()?).map_err(|e| format!("header: {e}"))?;
    if header.key != key {
        return Err(format!("written for key {}, not {key}", header.key));
    }
    if header.codec != codec() {
        return Err("written by another granstudy build (codec differs)".into());
    }
    let payload = r.bytes()?;
    r.finish()?;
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
