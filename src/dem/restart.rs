//! Restart: the complete engine state as bytes (every f64 by its bit pattern, little endian: the
//! crate's [`codec`](crate::codec)), and its restore, after which the run continues
//! bit-identically. Kept apart from the integrator, as LAMMPS keeps `write_restart` apart from
//! its fixes. Also the tangential contact histories by particle id ([`PairHistory`]), which a
//! continuation carries from its parent's state into an engine built anew.
use super::neighbor::NeighborList;
use super::{ContactLaw, Controls, DemError, Particles, Scene, Simulation};
use crate::codec::{CodecError, Reader, Writer};
use serde::{Deserialize, Serialize};

/// Complete engine state; restoring it continues bit-identically.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint {
    pub data: Vec<u8>,
}

/// The tangential spring elongation ξ of one listed pair (the contact law's history), by particle
/// id: disks `i < j`, or disk `i` and base disk `j` when `base`. ξ does not depend on the order
/// of the two disks (`neighbor.rs`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairHistory {
    pub i: u32,
    pub j: u32,
    pub base: bool,
    pub xi: f64,
}

impl Simulation {
    /// The non-zero tangential histories, sorted by (`base`, `i`, `j`); empty without friction.
    pub fn tangential_history(&self) -> Vec<PairHistory> {
        let (nl, perm) = (&self.nl, &self.perm);
        let mut out = Vec::new();
        for r in 0..nl.rows.len() {
            let a = perm[nl.rows[r] as usize];
            for k in nl.start[r] as usize..nl.start[r + 1] as usize {
                if nl.hist[k] != 0.0 {
                    let b = perm[nl.pj[k] as usize];
                    out.push(PairHistory {
                        i: a.min(b),
                        j: a.max(b),
                        base: false,
                        xi: nl.hist[k],
                    });
                }
            }
        }
        for k in 0..nl.bi.len() {
            if nl.bhist[k] != 0.0 {
                out.push(PairHistory {
                    i: perm[nl.bi[k] as usize],
                    j: nl.bk[k],
                    base: true,
                    xi: nl.bhist[k],
                });
            }
        }
        out.sort_by_key(|h| (h.base, h.i, h.j));
        out
    }

    /// Carry the tangential contact histories of `parent` over to this simulation, which was
    /// just built ([`Simulation::new`], no step taken) from the parent's disks: the same ids and
    /// the same base disks. Only when the tangential law is the parent's (k_t and μ bit for bit)
    /// and friction is on; returns whether they were carried (otherwise nothing changes and the
    /// histories stay those of a fresh start).
    ///
    /// Every listed pair takes the parent's ξ for the same two ids (0 if the parent has none),
    /// and the forces of this state are evaluated again with them, without the slip increment
    /// v_t dt of a step (this is not a step): ξ is the parent's wherever this state's Coulomb
    /// limit μ|F_n| does not bind, and is capped where it does.
    pub fn carry_tangential_history(&mut self, parent: &Simulation) -> Result<bool, DemError> {
        let same = |a: f64, b: f64| a.to_bits() == b.to_bits();
        if !self.fric || !same(self.law.kt, parent.law.kt) || !same(self.law.mu, parent.law.mu) {
            return Ok(false);
        }
        if self.steps != 0
            || parent.p.len() != self.p.len()
            || parent.base_x.len() != self.base_x.len()
        {
            return Err(super::error::invalid(
                "parent",
                parent.p.len() as f64,
                format!(
                    "histories are carried only into a simulation at step 0 (this one is at {}) \
                     with the parent's disks and base ({} and {} here, {} and {} there)",
                    self.steps,
                    self.p.len(),
                    self.base_x.len(),
                    parent.p.len(),
                    parent.base_x.len()
                ),
            ));
        }
        let old = parent.tangential_history();
        let xi = |base: bool, i: u32, j: u32| {
            old.binary_search_by_key(&(base, i, j), |h| (h.base, h.i, h.j))
                .map_or(0.0, |k| old[k].xi)
        };
        let (nl, perm) = (&mut self.nl, &self.perm);
        for r in 0..nl.rows.len() {
            let a = perm[nl.rows[r] as usize];
            for k in nl.start[r] as usize..nl.start[r + 1] as usize {
                let b = perm[nl.pj[k] as usize];
                nl.hist[k] = xi(false, a.min(b), a.max(b));
            }
        }
        for k in 0..nl.bi.len() {
            nl.bhist[k] = xi(true, perm[nl.bi[k] as usize], nl.bk[k]);
        }
        // The forces of this state with these histories: the kernel's slip increment is v_t dt,
        // so dt = 0 for this one evaluation. The slip records of the first evaluation are void.
        self.slip_at.fill(u64::MAX);
        self.bslip_at.fill(u64::MAX);
        let kern = self.kern;
        self.kern.dt = 0.0;
        let over = self.compute_forces();
        self.kern = kern;
        if over {
            return Err(self.overlap_error(0.0, 0));
        }
        Ok(true)
    }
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
        let mut r = Reader::new(&ck.data);
        if r.raw(CK_MAGIC.len())? != CK_MAGIC {
            return Err(corrupt(
                "not a granstudy engine checkpoint (wrong magic or version)",
            ));
        }
        let scene = read_scene(&mut r)?;
        let law = read_law(&mut r)?;
        let controls = read_controls(&mut r)?;
        let mut sim = Self::restore_disks(&mut r, scene, law, controls)?;
        sim.restore_neighbors(&mut r)?;
        sim.restore_slips(&mut r)?;
        sim.restore_references(&mut r)?;
        // The arrays read as velocities are the internal u; observers' v follow from them.
        sim.sync_external();
        r.finish()?;
        Ok(sim)
    }

    /// The disks and their forces, assembled into a simulation (`assemble` checks them as for a
    /// new run); a checkpoint's positions must come through its wrap into [0, L) unchanged.
    fn restore_disks(
        r: &mut Reader,
        scene: Scene,
        law: ContactLaw,
        controls: Controls,
    ) -> Result<Self, DemError> {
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
            return Err(corrupt("positions outside the periodic strip"));
        }
        let n = p.len();
        if fx.len() != n || fy.len() != n || tq.len() != n {
            return Err(corrupt("force arrays do not match the particles"));
        }
        sim.p = p;
        sim.fx = fx;
        sim.fy = fy;
        sim.tq = tq;
        Ok(sim)
    }

    /// The neighbour list, the id permutation and the tangential histories, checked before they
    /// are used as indices; then the structures derived from the list.
    fn restore_neighbors(&mut self, r: &mut Reader) -> Result<(), DemError> {
        let n = self.p.len();
        let mut nl = NeighborList::default();
        nl.rows = r.u32s()?;
        nl.start = r.u32s()?;
        nl.pj = r.u32s()?;
        nl.bi = r.u32s()?;
        nl.bk = r.u32s()?;
        self.perm = r.u32s()?;
        self.rebuilds_since_reorder = r.u64()?;
        let mut seen = vec![false; n];
        if self.perm.len() != n
            || self
                .perm
                .iter()
                .any(|&i| (i as usize) >= n || std::mem::replace(&mut seen[i as usize], true))
        {
            return Err(corrupt("particle permutation is not a permutation"));
        }
        nl.hist = r.f64s()?;
        nl.bhist = r.f64s()?;
        nl.validate(n, self.base_x.len())
            .map_err(DemError::Checkpoint)?;
        nl.expand_rows();
        self.nl = nl;
        self.reset_slip();
        self.build_incidence();
        Ok(())
    }

    /// The sparse slip records of the checkpointed step, then the step count itself, which
    /// stamps them as current.
    fn restore_slips(&mut self, r: &mut Reader) -> Result<(), DemError> {
        let mut slips: Vec<(usize, f64)> = Vec::new();
        let mut bslips: Vec<(usize, f64)> = Vec::new();
        for (list, len) in [
            (&mut slips, self.slip_e.len()),
            (&mut bslips, self.bslip_e.len()),
        ] {
            let c = r.count(16)?;
            if c > len {
                return Err(corrupt("slip records do not match the neighbour list"));
            }
            for _ in 0..c {
                let k = r.u64()? as usize;
                if k >= len {
                    return Err(corrupt("slip record refers to a pair that does not exist"));
                }
                list.push((k, r.f64()?));
            }
        }
        self.steps = r.u64()?;
        for (k, v) in slips {
            self.slip_e[k] = v;
            self.slip_at[k] = self.steps;
        }
        for (k, v) in bslips {
            self.bslip_e[k] = v;
            self.bslip_at[k] = self.steps;
        }
        Ok(())
    }

    /// The reference state of the drift check and the rebuild schedule.
    fn restore_references(&mut self, r: &mut Reader) -> Result<(), DemError> {
        let n = self.p.len();
        // f32 values round-trip exactly through f64.
        self.x0 = r.f64s()?.iter().map(|&a| a as f32).collect();
        self.y0 = r.f64s()?.iter().map(|&a| a as f32).collect();
        self.u0 = r.f64s()?.iter().map(|&a| a as f32).collect();
        self.ref_eps = r.f64()?;
        self.ref_g = r.f64()?;
        self.ref_umax = r.f64()?;
        self.ref_ulow = r.f64()?;
        if self.x0.len() != n || self.y0.len() != n || self.u0.len() != n {
            return Err(corrupt("reference arrays do not match the particles"));
        }
        self.rebuild_every = r.u64()?;
        self.since_rebuild = r.u64()?;
        self.n_rebuilds = r.u64()?;
        Ok(())
    }
}

/// A checkpoint whose bytes decode but do not describe a valid engine state.
fn corrupt(m: &str) -> DemError {
    DemError::Checkpoint(m.to_string())
}

/// The scene: period, gravity, base disks (three f64 each) and the optional floor.
fn read_scene(r: &mut Reader) -> Result<Scene, DemError> {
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
    Ok(Scene {
        length,
        gravity,
        base,
        floor: has_floor.then_some(fl),
    })
}

/// The contact law, in the order [`Simulation::checkpoint`] writes it.
fn read_law(r: &mut Reader) -> Result<ContactLaw, DemError> {
    let mut lv = [0.0; 5];
    for v in &mut lv {
        *v = r.f64()?;
    }
    Ok(ContactLaw {
        kn: lv[0],
        kt: lv[1],
        gamma_n: lv[2],
        gamma_t: lv[3],
        mu: lv[4],
    })
}

/// The run controls; the thread count is not state (every count gives the same bits), so a
/// restored run starts with one.
fn read_controls(r: &mut Reader) -> Result<Controls, DemError> {
    let mut cv = [0.0; 4];
    for v in &mut cv {
        *v = r.f64()?;
    }
    Ok(Controls {
        dt: cv[0],
        skin: cv[1],
        min_steps_per_collision: cv[2],
        max_overlap: cv[3],
        threads: 1,
    })
}

const CK_MAGIC: &[u8] = b"granstudy-dem-ck-v4\0";

/// Bytes that do not decode are a checkpoint that cannot be restored.
impl From<CodecError> for DemError {
    fn from(e: CodecError) -> Self {
        DemError::Checkpoint(format!("truncated or corrupt data ({e})"))
    }
}
