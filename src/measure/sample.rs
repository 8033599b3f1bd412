//! In-run sampler: accumulates per (time block, fine slab) sums from engine frames.
//!
//! Part of the simulation stage's fingerprint (build.rs lists this file only): everything the sampler
//! computes (including the ψ6 neighbour search) lives in this file, so that what it stores is
//! exactly what a run produced.
//!
//! # What is stored
//! Slab k covers y ∈ [k·h, (k+1)·h), h = `dy_fine`, y from the base centre line. Every field is a
//! plain sum over the samples of a block (no division), so sums over blocks and over adjacent slabs
//! are exact, and every profile quantity at a bin width that is a multiple of h is a function of
//! those sums (see `profile.rs`).
//!
//! # Attribution (method of planes)
//! * `area`, `mass_area`: the exact area of each disk inside the slab (circle–slab intersection,
//!   analytic) and the mass weighted by that area fraction. ν and ρ come from these: no layering
//!   artefact of centre counting, and ρ = ρ_p ν exactly for monodisperse disks.
//! * Every other particle quantity (mass, momentum, kinetic energy and its flux, spin, |ψ6|, and
//!   dissipation) is attributed to the slab of the disk's CENTRE, contact quantities (stress, energy
//!   flux) are split along the branch segment x_j → x_i in proportion to the y-extent inside each
//!   slab (Irving–Kirkwood; the MercuryDPM line-integral CG with a slab kernel). With these choices
//!   the slab average of the stress equals the average over the planes inside the slab of the
//!   momentum flux through each plane (Todd, Evans & Daivis, PRE 52, 1627 (1995), "method of
//!   planes"), so the steady momentum balance N = cos θ · (weight of the centres above) holds exactly
//!   slab by slab, without a smoothing length. The same holds for energy when each contact's
//!   dissipated power P is put half at each centre: the symmetric flux ½ f·(u_i + u_j) carried along
//!   the branch then balances f·u_i (received by i) and f·u_j (given by j) up to ∓P/2 at each end.
//!   (Putting P at the contact point instead would differ by O(σ²∂²Γ), only near the base.)
//!
//! # Contact signs
//! From [`ContactView`]: r = branch = x_i − x_j (for a base partner, from the base disk's centre),
//! f = force on i from j. Compressive stress Π_αβ = [Σ m c′_α c′_β + Σ_c r_α f_β]/A (Irving–Kirkwood
//! with the sign flipped so that pressure is positive); contact pairs are counted once.
//! Contact-point velocities: a_i = −R_i n is the lever arm from i's centre to the contact point
//! (n points from j to i), a_j = +R_j n, u = c + w ẑ × a with ẑ × (a_x, a_y) = (−a_y, a_x); a base
//! disk has u_j = 0. The lever arm R (not R − δ/2) is the engine's: its torque on i is a_i × f
//! = −R_i F_t and its tangential slip velocity is (u_i − u_j)·t, so f·(u_i − u_j) is exactly the
//! power the contact gives to the pair and the ½P-at-each-centre bookkeeping closes.
use crate::codec::{CodecError, Reader, Writer};
use crate::dem::{ContactView, Frame};
use crate::table::{Column, Table};
use std::collections::BTreeMap;

/// Sampler settings (resolved from the manifest's `[measure]`/`[run]` sections).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SamplerConfig {
    /// Fine slab width stored (σ); profile bins are multiples of it (default 0.25).
    pub dy_fine: f64,
    /// Number of samples per stored time block.
    pub samples_per_block: usize,
}

impl Default for SamplerConfig {
    /// 0.25 σ slabs; 100 samples per block = 5 τ blocks at the default sampling interval 0.05 τ
    /// (longer than the few-τ correlation time of the kinetic energy; the profile stage merges
    /// blocks when the measured correlation time is longer).
    fn default() -> Self {
        SamplerConfig {
            dy_fine: 0.25,
            samples_per_block: 100,
        }
    }
}

impl SamplerConfig {
    /// Slabs of `dy_fine` and blocks of about `block_tau` at sampling interval `sample_dt`.
    pub fn for_block(dy_fine: f64, block_tau: f64, sample_dt: f64) -> Self {
        let n = (block_tau / sample_dt).round();
        let samples_per_block = if n.is_finite() && n >= 1.0 {
            n as usize
        } else {
            1
        };
        SamplerConfig {
            dy_fine,
            samples_per_block,
        }
    }
    /// Check the settings (dy_fine finite and positive, at least one sample per block).
    pub fn validate(&self) -> Result<(), super::MeasureError> {
        if !(self.dy_fine.is_finite() && self.dy_fine > 0.0) {
            return Err(super::MeasureError::Config(format!(
                "dy_fine = {} must be finite and > 0",
                self.dy_fine
            )));
        }
        if self.samples_per_block == 0 {
            return Err(super::MeasureError::Config(
                "samples_per_block must be ≥ 1".into(),
            ));
        }
        Ok(())
    }
}

/// Stored field names, in storage order. `m`: disk mass, `I`: moment of inertia, c: velocity,
/// w: spin, u = y_centre − y_slab_centre; ℓ: fraction of a contact's branch inside the slab.
pub const FIELDS: &[&str] = &[
    "count",     // Σ 1 (centres)
    "mass",      // Σ m (centres)
    "px",        // Σ m c_x
    "py",        // Σ m c_y
    "mxx",       // Σ m c_x²
    "myy",       // Σ m c_y²
    "mxy",       // Σ m c_x c_y
    "mu",        // Σ m u          (first moment of centre position inside the slab)
    "muu",       // Σ m u²
    "mxu",       // Σ m u c_x      (sub-bin shear, removed from T)
    "mc2cy",     // Σ m |c|² c_y   (kinetic energy flux)
    "inertia",   // Σ I
    "iw",        // Σ I w
    "iww",       // Σ I w²
    "iwwcy",     // Σ I w² c_y    (rotational kinetic energy flux)
    "psi6",      // Σ |ψ6|
    "area",      // Σ exact disk area inside the slab
    "mass_area", // Σ m · (area fraction inside the slab)
    "cxx",       // Σ ℓ r_x f_x
    "cxy",       // Σ ℓ r_x f_y
    "cyx",       // Σ ℓ r_y f_x   (x-momentum flux through y-planes: the shear stress)
    "cyy",       // Σ ℓ r_y f_y   (normal stress)
    "cyx_u",     // Σ ℓ r_y f_x ū (ū: centroid of the branch portion − slab centre)
    "cyy_u",     // Σ ℓ r_y f_y ū
    "qc",        // Σ ℓ ½ r_y f·(u_i + u_j)  (collisional energy flux, total)
    "diss",      // Σ P/2 at each of the two centres (base disk centre for base contacts)
    "ncontact",  // Σ contacts of each flowing disk, at its centre (coordination Z = ncontact/count)
    "wdiss",     // Σ ½(−f·(u_i − u_j)) at each of the two centres (work-based dissipation)
];

/// Index of a field in [`FIELDS`].
pub(crate) fn field_index(name: &str) -> Option<usize> {
    FIELDS.iter().position(|f| *f == name)
}

pub(crate) const NF: usize = 28;
const _: () = assert!(FIELDS.len() == NF);

// Field indices (must match FIELDS).
pub(crate) const COUNT: usize = 0;
pub(crate) const MASS: usize = 1;
pub(crate) const PX: usize = 2;
pub(crate) const PY: usize = 3;
pub(crate) const MXX: usize = 4;
pub(crate) const MYY: usize = 5;
pub(crate) const MXY: usize = 6;
pub(crate) const MU: usize = 7;
pub(crate) const MUU: usize = 8;
pub(crate) const MXU: usize = 9;
pub(crate) const MC2CY: usize = 10;
pub(crate) const INERTIA: usize = 11;
pub(crate) const IW: usize = 12;
pub(crate) const IWW: usize = 13;
pub(crate) const IWWCY: usize = 14;
pub(crate) const PSI6: usize = 15;
pub(crate) const AREA: usize = 16;
pub(crate) const MASS_AREA: usize = 17;
pub(crate) const CXX: usize = 18;
pub(crate) const CXY: usize = 19;
pub(crate) const CYX: usize = 20;
pub(crate) const CYY: usize = 21;
pub(crate) const CYX_U: usize = 22;
pub(crate) const CYY_U: usize = 23;
pub(crate) const QC: usize = 24;
pub(crate) const DISS: usize = 25;
pub(crate) const NCONTACT: usize = 26;
pub(crate) const WDISS: usize = 27;

/// Hard cap on the number of slabs (a disk thrown absurdly high is lumped into the top slab and
/// counted in `n_clipped`, rather than allocating without bound).
pub const MAX_SLABS: usize = 200_000;

/// Magic and version of [`Sampler::to_bytes`].
const SAMPLER_MAGIC: &[u8] = b"granstudy-sampler-v1\0";

/// Bytes that do not decode are a sampler state that cannot be restored.
impl From<CodecError> for super::MeasureError {
    fn from(e: CodecError) -> Self {
        super::MeasureError::Corrupt(format!("sampler state: {e}"))
    }
}

/// Table format version written to the metadata.
const FORMAT: &str = "granstudy.sample.v1";

/// The stored result of sampling: named per-(block, slab) sums plus what is needed to read them.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleStore {
    pub dy_fine: f64,
    pub n_slabs: usize,
    pub n_blocks: usize,
    pub samples_per_block: usize,
    /// Time between samples (τ).
    pub sample_dt: f64,
    /// Slope length L (σ) and number of flowing disks, for normalisation.
    pub length: f64,
    pub n_flow: usize,
    /// Named sums, each of length n_blocks·n_slabs, block-major.
    pub fields: std::collections::BTreeMap<String, Vec<f64>>,
    /// Time of the first sample (τ) (the averaging window is t_first + `[0, n_blocks·block)`).
    pub t_first: f64,
    /// Total mass of the flowing disks (Σ m at the first sample).
    pub total_mass: f64,
    /// Disk samples whose centre (or a contact end) fell outside [0, MAX_SLABS·h) and were lumped
    /// into the first or last slab (0 in a healthy run).
    pub n_clipped: u64,
}

fn meta_parse<T: std::str::FromStr>(t: &Table, key: &str) -> Result<T, super::MeasureError> {
    let v = t
        .metadata
        .get(key)
        .ok_or_else(|| super::MeasureError::Corrupt(format!("metadata key `{key}` missing")))?;
    v.parse::<T>().map_err(|_| {
        super::MeasureError::Corrupt(format!("metadata `{key}` = `{v}` does not parse"))
    })
}

impl SampleStore {
    /// Block length (τ).
    pub fn block_tau(&self) -> f64 {
        self.samples_per_block as f64 * self.sample_dt
    }

    /// The sums of field `name` (n_blocks·n_slabs, block-major), or `None` if unknown.
    pub fn field(&self, name: &str) -> Option<&[f64]> {
        self.fields.get(name).map(Vec::as_slice)
    }

    /// Long table (block, slab, fields…) for Parquet storage; scalars in the metadata
    /// (`sample.*` keys, exact float round-trip via Rust's shortest representation).
    pub fn to_table(&self) -> Table {
        let n = self.n_blocks * self.n_slabs;
        let mut t = Table::new();
        let mut block = Vec::with_capacity(n);
        let mut slab = Vec::with_capacity(n);
        for b in 0..self.n_blocks {
            for s in 0..self.n_slabs {
                block.push(b as i64);
                slab.push(s as i64);
            }
        }
        // Lengths are consistent by construction: ignore impossible errors rather than panic.
        let _ = t.push("block", Column::I64(block));
        let _ = t.push("slab", Column::I64(slab));
        for name in FIELDS {
            let v = self
                .fields
                .get(*name)
                .cloned()
                .unwrap_or_else(|| vec![0.0; n]);
            let _ = t.push(*name, Column::F64(v));
        }
        let m = &mut t.metadata;
        m.insert("sample.format".into(), FORMAT.into());
        m.insert("sample.dy_fine".into(), format!("{:?}", self.dy_fine));
        m.insert("sample.n_slabs".into(), self.n_slabs.to_string());
        m.insert("sample.n_blocks".into(), self.n_blocks.to_string());
        m.insert(
            "sample.samples_per_block".into(),
            self.samples_per_block.to_string(),
        );
        m.insert("sample.sample_dt".into(), format!("{:?}", self.sample_dt));
        m.insert("sample.length".into(), format!("{:?}", self.length));
        m.insert("sample.n_flow".into(), self.n_flow.to_string());
        m.insert("sample.t_first".into(), format!("{:?}", self.t_first));
        m.insert("sample.total_mass".into(), format!("{:?}", self.total_mass));
        m.insert("sample.n_clipped".into(), self.n_clipped.to_string());
        m.insert(
            "sample.units".into(),
            "sums over the samples of a block; lengths σ, masses m, velocities √(gσ), forces mg"
                .into(),
        );
        t
    }

    /// Inverse of [`SampleStore::to_table`]; checks shapes, never panics on a bad table.
    pub fn from_table(t: &Table) -> Result<Self, super::MeasureError> {
        use super::MeasureError::Corrupt;
        let format: String = meta_parse(t, "sample.format")?;
        if format != FORMAT {
            return Err(Corrupt(format!(
                "sample.format `{format}`, expected `{FORMAT}`"
            )));
        }
        let dy_fine: f64 = meta_parse(t, "sample.dy_fine")?;
        let n_slabs: usize = meta_parse(t, "sample.n_slabs")?;
        let n_blocks: usize = meta_parse(t, "sample.n_blocks")?;
        let samples_per_block: usize = meta_parse(t, "sample.samples_per_block")?;
        let sample_dt: f64 = meta_parse(t, "sample.sample_dt")?;
        let length: f64 = meta_parse(t, "sample.length")?;
        let n_flow: usize = meta_parse(t, "sample.n_flow")?;
        let t_first: f64 = meta_parse(t, "sample.t_first")?;
        let total_mass: f64 = meta_parse(t, "sample.total_mass")?;
        let n_clipped: u64 = meta_parse(t, "sample.n_clipped")?;
        if !(dy_fine.is_finite() && dy_fine > 0.0) {
            return Err(Corrupt(format!("dy_fine = {dy_fine}")));
        }
        if !(sample_dt.is_finite() && sample_dt > 0.0) {
            return Err(Corrupt(format!("sample_dt = {sample_dt}")));
        }
        if !(length.is_finite() && length > 0.0) {
            return Err(Corrupt(format!("length = {length}")));
        }
        if !(total_mass.is_finite() && total_mass >= 0.0 && t_first.is_finite()) {
            return Err(Corrupt(format!(
                "total_mass = {total_mass}, t_first = {t_first}"
            )));
        }
        if samples_per_block == 0 || n_slabs > MAX_SLABS {
            return Err(Corrupt(format!(
                "samples_per_block = {samples_per_block}, n_slabs = {n_slabs}"
            )));
        }
        let n = n_blocks
            .checked_mul(n_slabs)
            .ok_or_else(|| Corrupt(format!("n_blocks·n_slabs overflows ({n_blocks}·{n_slabs})")))?;
        if t.n_rows() != n {
            return Err(Corrupt(format!(
                "{} rows, expected n_blocks·n_slabs = {n_blocks}·{n_slabs} = {n}",
                t.n_rows()
            )));
        }
        let block = t
            .i64("block")
            .ok_or_else(|| Corrupt("i64 column `block` missing".into()))?;
        let slab = t
            .i64("slab")
            .ok_or_else(|| Corrupt("i64 column `slab` missing".into()))?;
        for (r, (&b, &s)) in block.iter().zip(slab).enumerate() {
            if b != (r / n_slabs.max(1)) as i64 || s != (r % n_slabs.max(1)) as i64 {
                return Err(Corrupt(format!(
                    "row {r}: (block, slab) = ({b}, {s}) out of order"
                )));
            }
        }
        for name in t.names() {
            if name != "block" && name != "slab" && field_index(name).is_none() {
                return Err(Corrupt(format!("unknown column `{name}`")));
            }
        }
        let mut fields = BTreeMap::new();
        for name in FIELDS {
            let v = t
                .f64(name)
                .ok_or_else(|| Corrupt(format!("f64 column `{name}` missing")))?;
            if let Some(r) = v.iter().position(|x| !x.is_finite()) {
                return Err(Corrupt(format!("column `{name}` row {r} is {}", v[r])));
            }
            fields.insert(name.to_string(), v.to_vec());
        }
        Ok(SampleStore {
            dy_fine,
            n_slabs,
            n_blocks,
            samples_per_block,
            sample_dt,
            length,
            n_flow,
            fields,
            t_first,
            total_mass,
            n_clipped,
        })
    }
}

/// Area of the disk (centre height `yc`, radius `r`) below the line y = `y`:
/// r²[s√(1−s²) + asin s + π/2], s = clamp((y − yc)/r, −1, 1).
pub fn disk_area_below(yc: f64, r: f64, y: f64) -> f64 {
    let s = ((y - yc) / r).clamp(-1.0, 1.0);
    r * r * (s * (1.0 - s * s).max(0.0).sqrt() + s.asin() + std::f64::consts::FRAC_PI_2)
}

/// Accumulates frames into blocks.
pub struct Sampler {
    cfg: SamplerConfig,
    sample_dt: f64,
    /// Sums of the block being filled, slab-major: `cur[slab·NF + field]`.
    cur: Vec<f64>,
    cur_samples: usize,
    /// Completed blocks, same layout (lengths may differ: slabs grow).
    done: Vec<Vec<f64>>,
    max_slabs: usize,
    length: f64,
    n_flow: usize,
    t_first: Option<f64>,
    total_mass: f64,
    n_clipped: u64,
    /// Scratch buffers for the ψ6 neighbour search (reused across frames).
    psi: Vec<f64>,
    order: Vec<usize>,
}

impl Sampler {
    /// A sampler; an invalid `cfg` (see [`SamplerConfig::validate`]) is replaced by the defaults,
    /// so callers should validate first (or use [`Sampler::try_new`]).
    pub fn new(cfg: SamplerConfig, sample_dt: f64) -> Self {
        let cfg = if cfg.validate().is_ok() {
            cfg
        } else {
            SamplerConfig::default()
        };
        Sampler {
            cfg,
            sample_dt,
            cur: Vec::new(),
            cur_samples: 0,
            done: Vec::new(),
            max_slabs: 0,
            length: 0.0,
            n_flow: 0,
            t_first: None,
            total_mass: 0.0,
            n_clipped: 0,
            psi: Vec::new(),
            order: Vec::new(),
        }
    }

    /// Like [`Sampler::new`] but rejects an invalid configuration or sampling interval.
    pub fn try_new(cfg: SamplerConfig, sample_dt: f64) -> Result<Self, super::MeasureError> {
        cfg.validate()?;
        if !(sample_dt.is_finite() && sample_dt > 0.0) {
            return Err(super::MeasureError::Config(format!(
                "sample_dt = {sample_dt} must be finite and > 0"
            )));
        }
        Ok(Self::new(cfg, sample_dt))
    }

    /// Number of complete blocks so far.
    pub fn blocks_done(&self) -> usize {
        self.done.len()
    }

    /// Slab index of height y, lumped into [0, MAX_SLABS) (NaN → 0); `count` records lumping.
    fn slab_of(&mut self, y: f64, count: bool) -> usize {
        let k = (y / self.cfg.dy_fine).floor();
        if k >= 0.0 && k < MAX_SLABS as f64 {
            k as usize
        } else {
            if count {
                self.n_clipped += 1;
            }
            if k >= MAX_SLABS as f64 {
                MAX_SLABS - 1
            } else {
                0
            }
        }
    }

    fn ensure(&mut self, slab: usize) {
        let need = (slab + 1) * NF;
        if self.cur.len() < need {
            self.cur.resize(need, 0.0);
        }
    }

    #[inline]
    fn add(&mut self, slab: usize, f: usize, v: f64) {
        self.cur[slab * NF + f] += v;
    }

    /// Add one frame (called every `sample_dt`); closes a block every `samples_per_block` frames.
    pub fn record(&mut self, frame: &Frame<'_>) {
        let p = frame.particles;
        let n = p.len();
        if self.t_first.is_none() {
            self.t_first = Some(frame.t);
            self.length = frame.scene.length;
            self.n_flow = n;
            self.total_mass = p.mass.iter().sum();
        }
        let h = self.cfg.dy_fine;
        self.compute_psi6(frame);

        // Particles.
        for i in 0..n {
            let (y, r, m, im) = (p.y[i], p.radius[i], p.mass[i], p.inertia[i]);
            let (cx, cy, w) = (p.vx[i], p.vy[i], p.omega[i]);
            let k = self.slab_of(y, true);
            self.ensure(k);
            let u = y - (k as f64 + 0.5) * h;
            let c2 = cx * cx + cy * cy;
            let vals = [
                (COUNT, 1.0),
                (MASS, m),
                (PX, m * cx),
                (PY, m * cy),
                (MXX, m * cx * cx),
                (MYY, m * cy * cy),
                (MXY, m * cx * cy),
                (MU, m * u),
                (MUU, m * u * u),
                (MXU, m * u * cx),
                (MC2CY, m * c2 * cy),
                (INERTIA, im),
                (IW, im * w),
                (IWW, im * w * w),
                (IWWCY, im * w * w * cy),
                (PSI6, self.psi[i]),
            ];
            for (f, v) in vals {
                self.add(k, f, v);
            }
            // Exact area in each slab the disk overlaps.
            let a_tot = std::f64::consts::PI * r * r;
            let k0 = self.slab_of(y - r, false);
            let k1 = self.slab_of(y + r, false);
            self.ensure(k1);
            for s in k0..=k1 {
                // Slab 0 takes everything below its top, the last possible slab everything above.
                let lo = if s == 0 {
                    f64::NEG_INFINITY
                } else {
                    s as f64 * h
                };
                let hi = if s == MAX_SLABS - 1 {
                    f64::INFINITY
                } else {
                    (s as f64 + 1.0) * h
                };
                let a = disk_area_below(y, r, hi) - disk_area_below(y, r, lo);
                if a != 0.0 {
                    self.add(s, AREA, a);
                    self.add(s, MASS_AREA, m * a / a_tot);
                }
            }
        }

        // Contacts.
        for c in frame.contacts {
            self.record_contact(frame, c);
        }

        self.cur_samples += 1;
        if self.cur_samples == self.cfg.samples_per_block {
            let full = std::mem::take(&mut self.cur);
            self.max_slabs = self.max_slabs.max(full.len() / NF);
            self.done.push(full);
            self.cur_samples = 0;
        }
    }

    fn record_contact(&mut self, frame: &Frame<'_>, c: &ContactView) {
        let p = frame.particles;
        let i = c.i as usize;
        let j = c.j as usize;
        if i >= p.len() {
            return;
        }
        let (r, f, n) = (c.branch, c.force, c.normal);
        let yi = p.y[i];
        let yj = yi - r[1];
        // Contact-point velocities (module doc for signs).
        let ai = -p.radius[i];
        let ui = [
            p.vx[i] - p.omega[i] * ai * n[1],
            p.vy[i] + p.omega[i] * ai * n[0],
        ];
        let uj = if c.base {
            [0.0, 0.0]
        } else if j < p.len() {
            let aj = p.radius[j];
            [
                p.vx[j] - p.omega[j] * aj * n[1],
                p.vy[j] + p.omega[j] * aj * n[0],
            ]
        } else {
            return;
        };
        let flux = 0.5 * r[1] * (f[0] * (ui[0] + uj[0]) + f[1] * (ui[1] + uj[1]));
        // Work-based dissipation: the power the contact takes from the pair, −f·(u_i − u_j). Its
        // instantaneous value includes elastic storage (either sign), but its time average is
        // the energy actually dissipated by the integrated trajectory (springs start and end
        // relaxed; energy dropped when the history is reset counts as dissipated), exactly the
        // quantity that closes the energy balance with the flux above.
        let wd = -(f[0] * (ui[0] - uj[0]) + f[1] * (ui[1] - uj[1]));
        // Dissipation and contact count: half at each centre.
        let ki = self.slab_of(yi, false);
        let kj = self.slab_of(yj, !c.base);
        self.ensure(ki.max(kj));
        self.add(ki, DISS, 0.5 * c.power);
        self.add(kj, DISS, 0.5 * c.power);
        self.add(ki, WDISS, 0.5 * wd);
        self.add(kj, WDISS, 0.5 * wd);
        self.add(ki, NCONTACT, 1.0);
        if !c.base {
            self.add(kj, NCONTACT, 1.0);
        }
        // Branch split over slabs by y-extent.
        let h = self.cfg.dy_fine;
        let (lo, hi) = if yi < yj { (yi, yj) } else { (yj, yi) };
        let ext = hi - lo;
        let (k0, k1) = (self.slab_of(lo, false), self.slab_of(hi, false));
        let terms = |w: f64, ubar: f64| {
            [
                (CXX, w * r[0] * f[0]),
                (CXY, w * r[0] * f[1]),
                (CYX, w * r[1] * f[0]),
                (CYY, w * r[1] * f[1]),
                (CYX_U, w * r[1] * f[0] * ubar),
                (CYY_U, w * r[1] * f[1] * ubar),
                (QC, w * flux),
            ]
        };
        if k0 == k1 || ext <= 0.0 {
            let ubar = 0.5 * (lo + hi) - (k0 as f64 + 0.5) * h;
            for (fi, v) in terms(1.0, ubar) {
                self.add(k0, fi, v);
            }
            return;
        }
        for s in k0..=k1 {
            let a = if s == k0 { lo } else { s as f64 * h };
            let b = if s == k1 { hi } else { (s as f64 + 1.0) * h };
            let len = b - a;
            if len <= 0.0 {
                continue;
            }
            let ubar = 0.5 * (a + b) - (s as f64 + 0.5) * h;
            for (fi, v) in terms(len / ext, ubar) {
                self.add(s, fi, v);
            }
        }
    }

    /// |ψ6| of every flowing disk ([`crate::dem::order`]); base disks are not neighbours.
    fn compute_psi6(&mut self, frame: &Frame<'_>) {
        crate::dem::order::local_psi6_into(
            frame.particles,
            frame.scene.length,
            &mut self.order,
            &mut self.psi,
        );
    }

    /// The accumulated state as bytes (f64 by bit pattern), for checkpoints: [`Sampler::from_bytes`]
    /// restores a sampler that continues bit-identically (the ψ6 scratch buffers are not state).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.raw(SAMPLER_MAGIC);
        w.f64(self.cfg.dy_fine);
        w.u64(self.cfg.samples_per_block as u64);
        w.f64(self.sample_dt);
        w.f64s(&self.cur);
        w.u64(self.cur_samples as u64);
        w.u64(self.done.len() as u64);
        for b in &self.done {
            w.f64s(b);
        }
        w.u64(self.max_slabs as u64);
        w.f64(self.length);
        w.u64(self.n_flow as u64);
        w.flag(self.t_first.is_some());
        w.f64(self.t_first.unwrap_or(0.0));
        w.f64(self.total_mass);
        w.u64(self.n_clipped);
        w.into_bytes()
    }

    /// Inverse of [`Sampler::to_bytes`]; checks every length and invariant, never panics.
    pub fn from_bytes(b: &[u8]) -> Result<Self, super::MeasureError> {
        use super::MeasureError::Corrupt;
        let bad = |m: &str| Corrupt(format!("sampler state: {m}"));
        let mut r = Reader::new(b);
        if r.raw(SAMPLER_MAGIC.len())? != SAMPLER_MAGIC {
            return Err(bad("wrong magic or version"));
        }
        let dy_fine = r.f64()?;
        let spb = r.u64()?;
        let sample_dt = r.f64()?;
        let cfg = SamplerConfig {
            dy_fine,
            samples_per_block: usize::try_from(spb).map_err(|_| bad("samples_per_block"))?,
        };
        cfg.validate()?;
        if !(sample_dt.is_finite() && sample_dt > 0.0) {
            return Err(bad("sample_dt"));
        }
        // A slab-major block: a whole number of slabs, at most MAX_SLABS.
        let block = |r: &mut Reader| -> Result<Vec<f64>, super::MeasureError> {
            let v = r.f64s()?;
            if v.len() % NF != 0 || v.len() > MAX_SLABS * NF {
                return Err(bad("block length"));
            }
            Ok(v)
        };
        let cur = block(&mut r)?;
        let cur_samples = r.u64()? as usize;
        if cur_samples >= cfg.samples_per_block {
            return Err(bad("samples in the open block"));
        }
        // Each block is at least its 8-byte length.
        let n_done = r.count(8)?;
        let mut done = Vec::with_capacity(n_done);
        for _ in 0..n_done {
            done.push(block(&mut r)?);
        }
        let max_slabs = r.u64()? as usize;
        if max_slabs != done.iter().map(|d| d.len() / NF).max().unwrap_or(0) {
            return Err(bad("max_slabs does not match the blocks"));
        }
        let length = r.f64()?;
        let n_flow = usize::try_from(r.u64()?).map_err(|_| bad("n_flow"))?;
        let has_t = r.flag().map_err(|_| bad("t_first flag"))?;
        let t0 = r.f64()?;
        let total_mass = r.f64()?;
        let n_clipped = r.u64()?;
        r.finish()?;
        Ok(Sampler {
            cfg,
            sample_dt,
            cur,
            cur_samples,
            done,
            max_slabs,
            length,
            n_flow,
            t_first: has_t.then_some(t0),
            total_mass,
            n_clipped,
            psi: Vec::new(),
            order: Vec::new(),
        })
    }

    /// Finish: drop an incomplete last block and return the store.
    pub fn finish(self) -> SampleStore {
        let n_blocks = self.done.len();
        let n_slabs = self.max_slabs;
        let mut fields = BTreeMap::new();
        let mut cols: Vec<Vec<f64>> = vec![vec![0.0; n_blocks * n_slabs]; NF];
        for (b, blk) in self.done.iter().enumerate() {
            for s in 0..blk.len() / NF {
                for (f, col) in cols.iter_mut().enumerate() {
                    col[b * n_slabs + s] = blk[s * NF + f];
                }
            }
        }
        for (name, col) in FIELDS.iter().zip(cols) {
            fields.insert(name.to_string(), col);
        }
        SampleStore {
            dy_fine: self.cfg.dy_fine,
            n_slabs,
            n_blocks,
            samples_per_block: self.cfg.samples_per_block,
            sample_dt: self.sample_dt,
            length: self.length,
            n_flow: self.n_flow,
            fields,
            t_first: self.t_first.unwrap_or(0.0),
            total_mass: self.total_mass,
            n_clipped: self.n_clipped,
        }
    }
}
