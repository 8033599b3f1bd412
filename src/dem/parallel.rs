//! One scene on several threads, bit-identical to one thread.
//!
//! A sum of floating-point numbers depends on its order, so the threaded force evaluation keeps
//! the one-thread order for every disk instead of partitioning space:
//! 1. pairs, in fixed chunks evaluated in parallel: each chunk sweeps its pairs for contacts
//!    (`sweep`) and appends each contact's force (F_x, F_y, F_t and the two disks) to the
//!    chunk's own stretch of a contact buffer, in ascending pair index; history and slip records
//!    are per pair, so no two tasks write the same memory;
//! 2. disks, in one contiguous index range per thread: each task reads the contact buffers of
//!    every chunk that can hold one of its disks, in chunk order, and adds the contacts of its
//!    own disks, disk pairs then base pairs, in the order in which the one-thread loop scatters
//!    them, from the same starting value (gravity, torque 0).
//!
//! Every disk's force is therefore the same sequence of IEEE additions whatever the number of
//! threads or the chunk sizes. Step 2 reads only contacts (about a tenth of the listed pairs in
//! the dense flow), sequentially and without a data-dependent branch per listed pair; which
//! chunks a disk range needs is known from each chunk's band of disk indices, found once per
//! neighbour-list build (storage is kept in cell order, so a chunk's band is narrow). The
//! kick–drift pass is per disk, and its reductions (a maximum over bit patterns, an OR) are exact
//! in any order.
use super::drift::{DriftArgs, DriftSlices};
use super::force::{base_force, base_gap, gap, pair_force};
use super::Simulation;
use rayon::prelude::*;

/// Pairs per task of the pair pass, disks per task of the drift pass. The results do not depend
/// on them; they only set the scheduling grain.
pub(super) const PAIR_CHUNK: usize = 4096;
pub(super) const DISK_CHUNK: usize = 2048;

/// One contact of a force evaluation: the force on disk `i` from `j` (F_x, F_y) and F_t. For a
/// base contact `j` is unused.
#[derive(Debug, Clone, Copy, Default)]
struct Contact {
    i: u32,
    j: u32,
    fx: f64,
    fy: f64,
    ft: f64,
}

/// Scratch of the threaded path, rebuilt from the neighbour list (not part of the state).
#[derive(Debug, Clone, Default)]
pub(super) struct Slots {
    /// Chunk c of the disk pairs writes its contacts from `c·PAIR_CHUNK`, base chunk c from
    /// `npair + c·PAIR_CHUNK`; `count[c]` says how many (disk-pair chunks first).
    buf: Vec<Contact>,
    count: Vec<u32>,
    /// Lowest and highest disk index of each chunk's pairs (u32::MAX, 0 for an empty chunk).
    band: Vec<(u32, u32)>,
    /// Contact indices found by each pair chunk's sweep.
    touching: Vec<u32>,
}

/// A raw pointer that may cross threads. Each task writes a disjoint index range through it.
#[derive(Clone, Copy)]
struct Shared<T>(*mut T);
unsafe impl<T> Send for Shared<T> {}
unsafe impl<T> Sync for Shared<T> {}
impl<T> Shared<T> {
    #[inline(always)]
    fn at(self, k: usize) -> *mut T {
        // SAFETY (callers): k is within the allocation the pointer came from.
        unsafe { self.0.add(k) }
    }
}

impl Simulation {
    /// Can the threaded path index every pair and disk with u32? Otherwise one thread is used.
    pub(super) fn slots_fit(&self) -> bool {
        self.nl.pj.len() + self.nl.bi.len() < u32::MAX as usize
    }

    /// Size the contact buffers and find each chunk's band of disk indices, after a
    /// neighbour-list build or renumbering.
    pub(super) fn build_incidence(&mut self) {
        if self.pool.is_none() || !self.slots_fit() {
            return;
        }
        let nl = &self.nl;
        let s = &mut self.slots;
        let (np, nb) = (nl.pj.len(), nl.bi.len());
        let (pc, bc) = (np.div_ceil(PAIR_CHUNK), nb.div_ceil(PAIR_CHUNK));
        s.band.clear();
        for c in 0..pc {
            let r = c * PAIR_CHUNK..((c + 1) * PAIR_CHUNK).min(np);
            let lo = nl.pi[r.clone()].iter().chain(&nl.pj[r.clone()]).min();
            let hi = nl.pi[r.clone()].iter().chain(&nl.pj[r]).max();
            s.band.push((*lo.unwrap_or(&u32::MAX), *hi.unwrap_or(&0)));
        }
        for c in 0..bc {
            let r = c * PAIR_CHUNK..((c + 1) * PAIR_CHUNK).min(nb);
            let lo = nl.bi[r.clone()].iter().min();
            let hi = nl.bi[r].iter().max();
            s.band.push((*lo.unwrap_or(&u32::MAX), *hi.unwrap_or(&0)));
        }
        s.count.clear();
        s.count.resize(pc + bc, 0);
        s.buf.resize(np + nb, Contact::default());
        s.touching.resize(np, 0);
    }

    /// The threaded force evaluation (see the module comment). Same contract as `forces`; with
    /// `next`, each gather task then also runs the next step's kick–drift pass over its own
    /// disks (their forces are final by then), which saves the drift pass its own
    /// synchronisation, and returns that pass's (max |e|², bad) as `kick_drift` would. Nothing
    /// is drifted when an overlap is over the limit, so the state an error leaves is the
    /// one-thread one.
    pub(super) fn forces_threads<const M: bool, const F: bool>(
        &mut self,
        stamp: u64,
        next: Option<&DriftArgs>,
    ) -> (bool, Option<(f64, bool)>) {
        let a = self.arrays();
        let k = self.kern;
        let path = self.contact_path;
        let (np, nb) = (a.npair, a.nbase);
        let s = &mut self.slots;
        let (pc, bc) = (np.div_ceil(PAIR_CHUNK), nb.div_ceil(PAIR_CHUNK));
        assert!(s.buf.len() == np + nb && s.touching.len() == np);
        assert!(s.count.len() == pc + bc && s.band.len() == pc + bc);
        let (buf, cnt, tch) = (
            Shared(s.buf.as_mut_ptr()),
            Shared(s.count.as_mut_ptr()),
            Shared(s.touching.as_mut_ptr()),
        );
        // 1. Contacts of each chunk, in ascending pair index.
        let over = (0..pc + bc)
            .into_par_iter()
            .map(|c| {
                let mut over = false;
                let mut m = 0usize;
                // SAFETY: chunk c owns its stretch of the buffer, its count and its touching
                // entries; `arrays` checked the lengths of everything else.
                unsafe {
                    if c < pc {
                        let r = c * PAIR_CHUNK..((c + 1) * PAIR_CHUNK).min(np);
                        let out = std::slice::from_raw_parts_mut(tch.at(r.start), r.len());
                        let nc = path.contacts_in::<M, F>(&k, &a, r.clone(), out);
                        for &kk in &out[..nc] {
                            let kk = kk as usize;
                            let (i, j) = (*a.pi.add(kk) as usize, *a.pj.add(kk) as usize);
                            let g = gap::<M>(&k, &a, i, j);
                            let (fx, fy, ft, o) = pair_force::<M, F>(&k, &a, kk, i, j, g, stamp);
                            over |= o;
                            let (i, j) = (i as u32, j as u32);
                            *buf.at(r.start + m) = Contact { i, j, fx, fy, ft };
                            m += 1;
                        }
                    } else {
                        let c = c - pc;
                        let start = np + c * PAIR_CHUNK;
                        for kk in c * PAIR_CHUNK..((c + 1) * PAIR_CHUNK).min(nb) {
                            let (i, b) = (*a.bi.add(kk) as usize, *a.bk.add(kk) as usize);
                            let g = base_gap(&k, &a, i, b);
                            if g.2 >= g.3 * g.3 {
                                if F {
                                    *a.bh.add(kk) = 0.0;
                                }
                                continue;
                            }
                            let (fx, fy, ft, o) = base_force::<F>(&k, &a, kk, i, g, stamp);
                            over |= o;
                            let (i, j) = (i as u32, 0);
                            *buf.at(start + m) = Contact { i, j, fx, fy, ft };
                            m += 1;
                        }
                    }
                    *cnt.at(c) = m as u32;
                }
                over
            })
            .reduce(|| false, |x, y| x | y);
        // 2. Gather per disk range, in ascending pair order (disk pairs, then base pairs).
        let drift = DriftPtrs::new(self);
        let n = self.p.len();
        let s = &self.slots;
        let (fx, fy, tq) = (
            Shared(self.fx.as_mut_ptr()),
            Shared(self.fy.as_mut_ptr()),
            Shared(self.tq.as_mut_ptr()),
        );
        let r = &self.p.radius[..n];
        let tasks = rayon::current_num_threads().max(1);
        let next = if over { None } else { next };
        let path = self.drift_path;
        let reduced = (0..tasks).into_par_iter().map(|t| {
            let (lo, hi) = ((n * t / tasks) as u32, (n * (t + 1) / tasks) as u32);
            let own = |d: u32| d >= lo && d < hi;
            // SAFETY: disks lo..hi belong to this task only; fx, fy, tq and r have length n,
            // and every contact's disks are < n (they come from the neighbour list).
            let add = |d: u32, sx: f64, sy: f64, st: f64| unsafe {
                let d = d as usize;
                *fx.at(d) += sx;
                *fy.at(d) += sy;
                if F {
                    *tq.at(d) -= st;
                }
            };
            for c in 0..pc + bc {
                let (b0, b1) = s.band[c];
                if b1 < lo || b0 >= hi {
                    continue;
                }
                let start = if c < pc {
                    c * PAIR_CHUNK
                } else {
                    np + (c - pc) * PAIR_CHUNK
                };
                let list = &s.buf[start..start + s.count[c] as usize];
                if c < pc {
                    for e in list {
                        // Same operations as the one-thread scatter: F on i, −F on j, and the
                        // torque −R F_t on both (R the disk's own radius).
                        let (ri, rj) = if M {
                            (0.5 * k.rs_c, 0.5 * k.rs_c)
                        } else {
                            (r[e.i as usize], r[e.j as usize])
                        };
                        if own(e.i) {
                            add(e.i, e.fx, e.fy, ri * e.ft);
                        }
                        if own(e.j) {
                            add(e.j, -e.fx, -e.fy, rj * e.ft);
                        }
                    }
                } else {
                    for e in list {
                        if own(e.i) {
                            add(e.i, e.fx, e.fy, r[e.i as usize] * e.ft);
                        }
                    }
                }
            }
            let (lo, hi) = (lo as usize, hi as usize);
            // SAFETY: disks lo..hi belong to this task only, and every array has length n.
            next.map(|d| unsafe { path.run::<M, F>(d, drift.slices(lo..hi)) })
                .map(|(m2, bad)| (m2.to_bits(), bad))
        });
        let drifted = reduced
            .reduce(
                || None,
                |a, b| match (a, b) {
                    (Some(a), Some(b)) => Some((a.0.max(b.0), a.1 | b.1)),
                    (a, b) => a.or(b),
                },
            )
            .map(|(m2, bad)| (f64::from_bits(m2), bad));
        (over, next.map(|_| drifted.unwrap_or((0.0, false))))
    }
}

/// Pointers to the arrays of the kick–drift pass, for tasks that each drift their own range of
/// disks (see `forces_threads`).
#[derive(Clone, Copy)]
struct DriftPtrs {
    x: Shared<f64>,
    y: Shared<f64>,
    vx: Shared<f64>,
    vy: Shared<f64>,
    fx: Shared<f64>,
    fy: Shared<f64>,
    w: Shared<f64>,
    tq: Shared<f64>,
    fac: Shared<f64>,
    faci: Shared<f64>,
    gx: Shared<f64>,
    gy: Shared<f64>,
    x0: Shared<f32>,
    y0: Shared<f32>,
    u0: Shared<f32>,
}

impl DriftPtrs {
    /// The arrays of a step after the first (kick factors dt/m, dt/I).
    fn new(s: &mut Simulation) -> Self {
        let n = s.p.len();
        let c = |v: &[f64]| Shared(v[..n].as_ptr() as *mut f64);
        let c32 = |v: &[f32]| Shared(v[..n].as_ptr() as *mut f32);
        let m = |v: &mut [f64]| Shared(v[..n].as_mut_ptr());
        DriftPtrs {
            x: m(&mut s.p.x),
            y: m(&mut s.p.y),
            vx: m(&mut s.vxh),
            vy: m(&mut s.vyh),
            fx: m(&mut s.fx),
            fy: m(&mut s.fy),
            w: m(&mut s.wh),
            tq: m(&mut s.tq),
            fac: c(&s.dt_im),
            faci: c(&s.dt_ii),
            gx: c(&s.gxm),
            gy: c(&s.gym),
            x0: c32(&s.x0),
            y0: c32(&s.y0),
            u0: c32(&s.u0),
        }
    }

    /// The slices of disks `r`.
    /// SAFETY: `r` is within the arrays, and no other live reference covers it.
    unsafe fn slices<'a>(self, r: std::ops::Range<usize>) -> DriftSlices<'a> {
        let (k, len) = (r.start, r.len());
        let m = |p: Shared<f64>| std::slice::from_raw_parts_mut(p.at(k), len);
        let c = |p: Shared<f64>| std::slice::from_raw_parts(p.at(k), len);
        let c32 = |p: Shared<f32>| std::slice::from_raw_parts(p.at(k), len);
        DriftSlices {
            x: m(self.x),
            y: m(self.y),
            vx: m(self.vx),
            vy: m(self.vy),
            fx: m(self.fx),
            fy: m(self.fy),
            w: m(self.w),
            tq: m(self.tq),
            fac: c(self.fac),
            faci: c(self.faci),
            gx: c(self.gx),
            gy: c(self.gy),
            x0: c32(self.x0),
            y0: c32(self.y0),
            u0: c32(self.u0),
        }
    }
}
