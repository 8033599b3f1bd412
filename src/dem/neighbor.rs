//! Neighbour search: cell list + Verlet list with a skin, O(N).
//!
//! The Verlet list is a half list (each pair once) stored as CSR: row `r` belongs to particle
//! `rows[r]` (rows follow the cell order, so consecutive rows are spatial neighbours) and its
//! partners are `pj[start[r]..start[r+1]]`, with the tangential history `hist` inline. Pairs with
//! the fixed base disks are a separate flat list (`bi`, `bk`, `bhist`).
//!
//! A pair is listed when its gap is below `skin`; the list stays valid while no unlisted pair can
//! have come into contact, which `rebuild.rs` tests with a rigorous bound after every step. Rebuilds
//! are allocation-free once the buffers have grown: a counting sort bins the disks into cells.
//!
//! History is a scalar ξ: the tangential spring elongation along t = ẑ × n. It is invariant under
//! swapping i and j (both u_t and t change sign), so it is keyed by the unordered id pair
//! {i, j} (base partner k keyed as N + k) and carried across rebuilds and periodic wraps.
use super::{Particles, Scene};

#[derive(Debug, Clone, Default, PartialEq)]
pub struct NeighborList {
    /// Particle id of each CSR row.
    pub rows: Vec<u32>,
    /// Row start offsets into `pj`/`hist` (len rows + 1).
    pub start: Vec<u32>,
    /// Partner id of each pair.
    pub pj: Vec<u32>,
    /// First particle of each pair (the CSR rows expanded), for the flat force loop.
    pub pi: Vec<u32>,
    /// Tangential spring elongation ξ of each pair (0 when not in contact).
    pub hist: Vec<f64>,
    /// Base pairs: particle, base disk, history.
    pub bi: Vec<u32>,
    pub bk: Vec<u32>,
    pub bhist: Vec<f64>,
    // Scratch (not state).
    cell_start: Vec<u32>,
    cell_items: Vec<u32>,
    pcell: Vec<u32>,
    sx: Vec<f64>,
    sy: Vec<f64>,
    sr: Vec<f64>,
    old_start: Vec<u32>,
    old_other: Vec<u32>,
    old_hist: Vec<f64>,
}

/// Geometry of the cell grid for one build.
#[derive(Debug, Clone, Copy)]
struct Grid {
    ncx: usize,
    ncy: usize,
    cw: f64,
    ch: f64,
    ymin: f64,
}

impl Grid {
    /// The grid for the disks `p` on a strip of period `l` with cells of edge at least `c`:
    /// whole columns across the period, rows from the lowest disk up, their count capped (a few
    /// disks thrown far above the pile must not blow up the cell count).
    #[inline]
    fn fit(p: &Particles, l: f64, c: f64) -> Grid {
        let n = p.len();
        let ncx = ((l / c).floor() as usize).max(1);
        let (mut ymin, mut ymax) = (f64::INFINITY, f64::NEG_INFINITY);
        for &y in &p.y {
            ymin = ymin.min(y);
            ymax = ymax.max(y);
        }
        let max_rows = 4 * n / ncx + 4;
        let ncy = ((((ymax - ymin) / c).floor() as usize).saturating_add(1)).min(max_rows);
        Grid {
            ncx,
            ncy,
            cw: l / ncx as f64,
            ch: c,
            ymin,
        }
    }
    #[inline]
    fn col(&self, x: f64) -> usize {
        // x ∈ [0, L]; the clamp catches x == L after rounding.
        ((x / self.cw) as usize).min(self.ncx - 1)
    }
    #[inline]
    fn row(&self, y: f64) -> usize {
        // Rows are clamped: a disk thrown far above the pile shares the top row (still correct,
        // cells only need to be supersets of the neighbourhoods).
        let r = (y - self.ymin) / self.ch;
        if r <= 0.0 {
            0
        } else {
            (r as usize).min(self.ncy - 1)
        }
    }
}

impl NeighborList {
    /// Smallest cell edge for a largest disk radius `rmax` and skin.
    pub fn cell_size(rmax: f64, skin: f64) -> f64 {
        2.0 * rmax + skin
    }

    /// Rebuild the lists for the current positions. When `keep_history`, the tangential history
    /// of the pairs in contact is carried over (keyed by ids).
    pub fn build(
        &mut self,
        p: &Particles,
        scene: &Scene,
        skin: f64,
        rmax: f64,
        keep_history: bool,
    ) {
        let n = p.len();
        if keep_history {
            self.save_history(n);
        }
        let g = Grid::fit(p, scene.length, Self::cell_size(rmax, skin));
        self.bin_into_cells(p, &g);
        self.list_pairs(p, &g, scene.length, skin);
        self.list_base_pairs(p, scene, &g, skin, rmax);
        self.hist.clear();
        self.hist.resize(self.pj.len(), 0.0);
        self.bhist.clear();
        self.bhist.resize(self.bi.len(), 0.0);
        if keep_history && !self.old_other.is_empty() {
            self.restore_history(n);
        }
    }

    /// Counting sort of the disks into the cells of `g` (ids ascending within a cell), so that
    /// a rebuild allocates nothing once the buffers have grown: `cell_items` holds the ids in
    /// cell order, `cell_start` the offset of each cell.
    #[inline]
    fn bin_into_cells(&mut self, p: &Particles, g: &Grid) {
        let n = p.len();
        let ncx = g.ncx;
        let ncell = ncx * g.ncy;
        self.cell_start.clear();
        self.cell_start.resize(ncell + 1, 0);
        self.pcell.clear();
        for i in 0..n {
            let cell = g.row(p.y[i]) * ncx + g.col(p.x[i]);
            self.pcell.push(cell as u32);
            self.cell_start[cell + 1] += 1;
        }
        for k in 0..ncell {
            self.cell_start[k + 1] += self.cell_start[k];
        }
        self.cell_items.clear();
        self.cell_items.resize(n, 0);
        // Use cell_start[c] as a cursor, then restore.
        for i in 0..n {
            let cell = self.pcell[i] as usize;
            let pos = self.cell_start[cell] as usize;
            self.cell_items[pos] = i as u32;
            self.cell_start[cell] += 1;
        }
        for k in (1..=ncell).rev() {
            self.cell_start[k] = self.cell_start[k - 1];
        }
        self.cell_start[0] = 0;
    }

    /// The disk–disk half list (CSR rows in cell order, `pi` expanded alongside): each cell is
    /// paired with itself and with its east, north-west, north and north-east cells (x wraps), so
    /// every pair of neighbouring cells is visited once (the strip is at least 3 cells long,
    /// `Simulation::assemble`).
    #[inline]
    fn list_pairs(&mut self, p: &Particles, g: &Grid, l: f64, skin: f64) {
        let hl = 0.5 * l;
        let (ncx, ncy) = (g.ncx, g.ncy);
        self.rows.clear();
        self.start.clear();
        self.pj.clear();
        self.hist.clear();
        self.start.push(0);
        let (x, y, r) = (&p.x, &p.y, &p.radius);
        // Cell-ordered copies of the coordinates: the candidate scans below read them
        // contiguously.
        self.sx.clear();
        self.sy.clear();
        self.sr.clear();
        for &i in &self.cell_items {
            let i = i as usize;
            self.sx.push(x[i]);
            self.sy.push(y[i]);
            self.sr.push(r[i]);
        }
        self.pi.clear();
        let (sx, sy, sr, items) = (
            &self.sx[..],
            &self.sy[..],
            &self.sr[..],
            &self.cell_items[..],
        );
        for cy in 0..ncy {
            for cx in 0..ncx {
                let cell = cy * ncx + cx;
                let range =
                    |c: usize| (self.cell_start[c] as usize, self.cell_start[c + 1] as usize);
                let (a0, a1) = range(cell);
                if a0 == a1 {
                    continue;
                }
                let mut others = [(0usize, 0usize); 4];
                others[0] = range(cy * ncx + (cx + 1) % ncx);
                if cy + 1 < ncy {
                    let u = (cy + 1) * ncx;
                    others[1] = range(u + (cx + ncx - 1) % ncx);
                    others[2] = range(u + cx);
                    others[3] = range(u + (cx + 1) % ncx);
                }
                for a in a0..a1 {
                    let i = items[a];
                    let (xi, yi, ri) = (sx[a], sy[a], sr[a] + skin);
                    self.rows.push(i);
                    let mut scan = |b0: usize, b1: usize| {
                        for ((&xj, &yj), (&rj, &j)) in sx[b0..b1]
                            .iter()
                            .zip(&sy[b0..b1])
                            .zip(sr[b0..b1].iter().zip(&items[b0..b1]))
                        {
                            let dx0 = xi - xj;
                            let dx = if dx0 > hl {
                                dx0 - l
                            } else if dx0 < -hl {
                                dx0 + l
                            } else {
                                dx0
                            };
                            let dy = yi - yj;
                            let rc = ri + rj;
                            if dx * dx + dy * dy < rc * rc {
                                self.pj.push(j);
                                self.pi.push(i);
                            }
                        }
                    };
                    scan(a + 1, a1);
                    for &(b0, b1) in &others {
                        scan(b0, b1);
                    }
                    self.start.push(self.pj.len() as u32);
                }
            }
        }
    }

    /// The disk–base pairs: each base disk scans only the cells within its reach (every column
    /// once, even when the reach wraps the strip); listed by base disk, column, row, then id.
    #[inline]
    fn list_base_pairs(&mut self, p: &Particles, scene: &Scene, g: &Grid, skin: f64, rmax: f64) {
        let (x, y, r) = (&p.x, &p.y, &p.radius);
        let l = scene.length;
        let ncx = g.ncx;
        self.bi.clear();
        self.bk.clear();
        for (k, b) in scene.base.iter().enumerate() {
            let reach = rmax + b.radius + skin;
            let mx = (reach / g.cw).ceil() as usize;
            let bc = g.col(b.x.rem_euclid(l));
            // Columns within reach, each once (all of them if the reach wraps the strip).
            let (ncols, c0) = if 2 * mx + 1 >= ncx {
                (ncx, 0)
            } else {
                (2 * mx + 1, bc + ncx - mx)
            };
            let cols = (0..ncols).map(move |o| (c0 + o) % ncx);
            if b.y + reach < g.ymin {
                continue;
            }
            let (r0, r1) = (g.row(b.y - reach), g.row(b.y + reach));
            for cx in cols {
                for cy in r0..=r1 {
                    let cell = cy * ncx + cx;
                    for a in self.cell_start[cell] as usize..self.cell_start[cell + 1] as usize {
                        let i = self.cell_items[a] as usize;
                        let mut dx = x[i] - b.x;
                        dx -= l * (dx / l).round();
                        let dy = y[i] - b.y;
                        let rc = r[i] + b.radius + skin;
                        if dx * dx + dy * dy < rc * rc {
                            self.bi.push(i as u32);
                            self.bk.push(k as u32);
                        }
                    }
                }
            }
        }
    }

    /// Collect the non-zero history, keyed by the smaller id (counting sort, allocation-free).
    fn save_history(&mut self, n: usize) {
        self.old_start.clear();
        self.old_start.resize(n + 2, 0);
        let mut count = 0usize;
        for r in 0..self.rows.len() {
            let i = self.rows[r] as usize;
            for k in self.start[r] as usize..self.start[r + 1] as usize {
                if self.hist[k] != 0.0 {
                    let j = self.pj[k] as usize;
                    self.old_start[i.min(j) + 1] += 1;
                    count += 1;
                }
            }
        }
        for k in 0..self.bi.len() {
            if self.bhist[k] != 0.0 {
                self.old_start[self.bi[k] as usize + 1] += 1;
                count += 1;
            }
        }
        for k in 0..=n {
            self.old_start[k + 1] += self.old_start[k];
        }
        self.old_other.clear();
        self.old_other.resize(count, 0);
        self.old_hist.clear();
        self.old_hist.resize(count, 0.0);
        // Fill using old_start[a] as cursor (then shift back).
        for r in 0..self.rows.len() {
            let i = self.rows[r] as usize;
            for k in self.start[r] as usize..self.start[r + 1] as usize {
                if self.hist[k] != 0.0 {
                    let j = self.pj[k] as usize;
                    let (a, b) = (i.min(j), i.max(j));
                    let pos = self.old_start[a] as usize;
                    self.old_other[pos] = b as u32;
                    self.old_hist[pos] = self.hist[k];
                    self.old_start[a] += 1;
                }
            }
        }
        for k in 0..self.bi.len() {
            if self.bhist[k] != 0.0 {
                let a = self.bi[k] as usize;
                let pos = self.old_start[a] as usize;
                self.old_other[pos] = (n + self.bk[k] as usize) as u32;
                self.old_hist[pos] = self.bhist[k];
                self.old_start[a] += 1;
            }
        }
        for k in (1..=n).rev() {
            self.old_start[k] = self.old_start[k - 1];
        }
        self.old_start[0] = 0;
    }

    fn lookup(&self, a: usize, b: usize) -> f64 {
        for k in self.old_start[a] as usize..self.old_start[a + 1] as usize {
            if self.old_other[k] as usize == b {
                return self.old_hist[k];
            }
        }
        0.0
    }

    fn restore_history(&mut self, n: usize) {
        for r in 0..self.rows.len() {
            let i = self.rows[r] as usize;
            for k in self.start[r] as usize..self.start[r + 1] as usize {
                let j = self.pj[k] as usize;
                self.hist[k] = self.lookup(i.min(j), i.max(j));
            }
        }
        for k in 0..self.bi.len() {
            self.bhist[k] = self.lookup(self.bi[k] as usize, n + self.bk[k] as usize);
        }
    }

    /// Particle indices in cell order at the last build.
    pub fn cell_order(&self) -> &[u32] {
        &self.cell_items
    }

    /// Renumber the particles (`new_of_old[old] = new`), keeping pairs and history.
    pub fn remap(&mut self, new_of_old: &[u32]) {
        for v in [
            &mut self.rows,
            &mut self.pi,
            &mut self.pj,
            &mut self.bi,
            &mut self.cell_items,
        ] {
            for i in v.iter_mut() {
                *i = new_of_old[*i as usize];
            }
        }
    }

    /// Fill `pi` from the CSR rows.
    pub fn expand_rows(&mut self) {
        self.pi.clear();
        for r in 0..self.rows.len() {
            let i = self.rows[r];
            for _ in self.start[r]..self.start[r + 1] {
                self.pi.push(i);
            }
        }
    }

    /// Check the invariants a restored list must satisfy (indices in range, offsets monotone).
    pub fn validate(&self, n: usize, n_base: usize) -> Result<(), String> {
        if self.start.len() != self.rows.len() + 1 || self.start.first() != Some(&0) {
            return Err("neighbour list row offsets are inconsistent".into());
        }
        if self.start.windows(2).any(|w| w[0] > w[1])
            || *self.start.last().unwrap() as usize != self.pj.len()
        {
            return Err("neighbour list row offsets are not monotone".into());
        }
        if self.hist.len() != self.pj.len()
            || self.bk.len() != self.bi.len()
            || self.bhist.len() != self.bi.len()
        {
            return Err("neighbour list arrays have different lengths".into());
        }
        if self
            .rows
            .iter()
            .chain(&self.pj)
            .chain(&self.bi)
            .any(|&i| i as usize >= n)
            || self.bk.iter().any(|&k| k as usize >= n_base)
        {
            return Err(
                "neighbour list refers to a particle or base disk that does not exist".into(),
            );
        }
        Ok(())
    }
}
