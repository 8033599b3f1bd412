//! Restart: the complete engine state as bytes (every f64 by its bit pattern, little endian: the
//! crate's [`codec`](crate::codec)), and its restore, after which the run continues
//! bit-identically. Kept apart from the integrator, as LAMMPS keeps `write_restart` apart from
//! its fixes.
use super::neighbor::NeighborList;
use super::{ContactLaw, Controls, DemError, Particles, Scene, Simulation};
use crate::codec::{CodecError, Reader, Writer};
use serde::{Deserialize, Serialize};

/// Complete engine state; restoring it continues bit-identically.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint {
    pub data: Vec<u8>,
}

impl Simulation {
    /// Complete state (binary, f64 by bit pattern) so that a restored run continues bit-identically.
    pub fn checkpoint(&self) -> Checkpoint {
        let mut w = Writer::new();
        w.raw(CK_MAGIC);
        let s = &self.scene;
        w.f64(s.length);
        w.f64(s.gravity[0]);
        w.f64(s.gravity[1]);
        w.u64(s.base.len() as u64);
        for b in &s.base {
            w.f64(b.x);
            w.f64(b.y);
            w.f64(b.radius);
        }
        w.flag(s.floor.is_some());
        w.f64(s.floor.unwrap_or(0.0));
        let l = &self.law;
        for v in [l.kn, l.kt, l.gamma_n, l.gamma_t, l.mu] {
            w.f64(v);
        }
        let c = &self.controls;
        for v in [c.dt, c.skin, c.min_steps_per_collision, c.max_overlap] {
            w.f64(v);
        }
        let p = &self.p;
        for v in [
            &p.x, &p.y, &self.vxh, &self.vyh, &self.wh, &p.radius, &p.mass, &p.inertia, &self.fx,
            &self.fy, &self.tq,
        ] {
            w.f64s(v);
        }
        let nl = &self.nl;
        for v in [&nl.rows, &nl.start, &nl.pj, &nl.bi, &nl.bk, &self.perm] {
            w.u32s(v);
        }
        w.u64(self.rebuilds_since_reorder);
        w.f64s(&nl.hist);
        w.f64s(&nl.bhist);
        // The slip records of the current step (the only ones a frame reads), sparse.
        for (e, at) in [
            (&self.slip_e, &self.slip_at),
            (&self.bslip_e, &self.bslip_at),
        ] {
            let cur: Vec<usize> = (0..at.len()).filter(|&k| at[k] == self.steps).collect();
            w.u64(cur.len() as u64);
            for k in cur {
                w.u64(k as u64);
                w.f64(e[k]);
            }
        }
        w.u64(self.steps);
        for v in [&self.x0, &self.y0, &self.u0] {
            w.f64s(&v.iter().map(|&a| a as f64).collect::<Vec<f64>>());
        }
        w.f64(self.ref_eps);
        w.f64(self.ref_g);
        w.f64(self.ref_umax);
        w.f64(self.ref_ulow);
        w.u64(self.rebuild_every);
        w.u64(self.since_rebuild);
        w.u64(self.n_rebuilds);
        Checkpoint {
            data: w.into_bytes(),
        }
    }

    /// Rebuild a simulation from [`Simulation::checkpoint`]; continuing it is bit-identical.
    pub fn restore(ck: &Checkpoint) -> Result<Self, DemError> {
        let bad = |m: &str| DemError::Checkpoint(m.to_string());
        let mut r = Reader::new(&ck.data);
        if r.raw(CK_MAGIC.len())? != CK_MAGIC {
            return Err(bad(
                "not a granstudy engine checkpoint (wrong magic or version)",
            ));
        }
        let length = r.f64()?;
        let gravity = [r.f64()?, r.f64()?];
        // Three f64 per base disk.
        let nb = r.count(24)?;
        let mut base = Vec::with_capacity(nb);
        for _ in 0..nb {
            base.push(super::FixedDisk {
                x: r.f64()?,
                y: r.f64()?,
                radius: r.f64()?,
            });
        }
        let has_floor = r.flag()?;
        let fl = r.f64()?;
        let scene = Scene {
            length,
            gravity,
            base,
            floor: has_floor.then_some(fl),
        };
        let mut lv = [0.0; 5];
        for v in &mut lv {
            *v = r.f64()?;
        }
        let law = ContactLaw {
            kn: lv[0],
            kt: lv[1],
            gamma_n: lv[2],
            gamma_t: lv[3],
            mu: lv[4],
        };
        let mut cv = [0.0; 4];
        for v in &mut cv {
            *v = r.f64()?;
        }
        let controls = Controls {
            dt: cv[0],
            skin: cv[1],
            min_steps_per_collision: cv[2],
            max_overlap: cv[3],
            threads: 1,
        };
        let mut arrs: Vec<Vec<f64>> = Vec::new();
        for _ in 0..11 {
            arrs.push(r.f64s()?);
        }
        let mut it = arrs.into_iter();
        let mut nx = || it.next().unwrap();
        let mut p = Particles {
            x: nx(),
            y: nx(),
            vx: nx(),
            vy: nx(),
            omega: nx(),
            radius: nx(),
            mass: nx(),
            inertia: nx(),
        };
        let (fx, fy, tq) = (nx(), nx(), nx());
        let x_saved = p.x.clone();
        let mut sim = Self::assemble(scene, law, &mut p, controls)?;
        // assemble wraps x into [0, L); a checkpoint is always wrapped already.
        if x_saved
            .iter()
            .zip(&p.x)
            .any(|(a, b)| a.to_bits() != b.to_bits())
        {
            return Err(bad("positions outside the periodic strip"));
        }
        let n = p.len();
        if fx.len() != n || fy.len() != n || tq.len() != n {
            return Err(bad("force arrays do not match the particles"));
        }
        sim.p = p;
        sim.fx = fx;
        sim.fy = fy;
        sim.tq = tq;
        let mut nl = NeighborList::default();
        nl.rows = r.u32s()?;
        nl.start = r.u32s()?;
        nl.pj = r.u32s()?;
        nl.bi = r.u32s()?;
        nl.bk = r.u32s()?;
        sim.perm = r.u32s()?;
        sim.rebuilds_since_reorder = r.u64()?;
        let mut seen = vec![false; n];
        if sim.perm.len() != n
            || sim
                .perm
                .iter()
                .any(|&i| (i as usize) >= n || std::mem::replace(&mut seen[i as usize], true))
        {
            return Err(bad("particle permutation is not a permutation"));
        }
        nl.hist = r.f64s()?;
        nl.bhist = r.f64s()?;
        nl.validate(n, sim.base_x.len())
            .map_err(DemError::Checkpoint)?;
        nl.expand_rows();
        sim.nl = nl;
        sim.reset_slip();
        sim.build_incidence();
        let mut slips: Vec<(usize, f64)> = Vec::new();
        let mut bslips: Vec<(usize, f64)> = Vec::new();
        for (list, len) in [
            (&mut slips, sim.slip_e.len()),
            (&mut bslips, sim.bslip_e.len()),
        ] {
            let c = r.count(16)?;
            if c > len {
                return Err(bad("slip records do not match the neighbour list"));
            }
            for _ in 0..c {
                let k = r.u64()? as usize;
                if k >= len {
                    return Err(bad("slip record refers to a pair that does not exist"));
                }
                list.push((k, r.f64()?));
            }
        }
        sim.steps = r.u64()?;
        for (k, v) in slips {
            sim.slip_e[k] = v;
            sim.slip_at[k] = sim.steps;
        }
        for (k, v) in bslips {
            sim.bslip_e[k] = v;
            sim.bslip_at[k] = sim.steps;
        }
        // f32 values round-trip exactly through f64.
        sim.x0 = r.f64s()?.iter().map(|&a| a as f32).collect();
        sim.y0 = r.f64s()?.iter().map(|&a| a as f32).collect();
        sim.u0 = r.f64s()?.iter().map(|&a| a as f32).collect();
        sim.ref_eps = r.f64()?;
        sim.ref_g = r.f64()?;
        sim.ref_umax = r.f64()?;
        sim.ref_ulow = r.f64()?;
        if sim.x0.len() != n || sim.y0.len() != n || sim.u0.len() != n {
            return Err(bad("reference arrays do not match the particles"));
        }
        sim.rebuild_every = r.u64()?;
        sim.since_rebuild = r.u64()?;
        sim.n_rebuilds = r.u64()?;
        // The arrays read as velocities are the internal u; observers' v follow from them.
        sim.sync_external();
        r.finish()?;
        Ok(sim)
    }
}

const CK_MAGIC: &[u8] = b"granstudy-dem-ck-v4\0";

/// Bytes that do not decode are a checkpoint that cannot be restored.
impl From<CodecError> for DemError {
    fn from(e: CodecError) -> Self {
        DemError::Checkpoint(format!("truncated or corrupt data ({e})"))
    }
}
