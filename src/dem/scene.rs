//! Scene description: the periodic strip, its rough base, the disks and the run controls.
//!
//! The geometry and the bases BC1/BC2 are described in `docs/physics.md`.
use super::error::invalid;
use serde::{Deserialize, Serialize};

/// A disk that never moves (base roughness).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FixedDisk {
    pub x: f64,
    pub y: f64,
    pub radius: f64,
}

/// The geometry the disks move in: periodic along x with period `length`, open top.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// Period L along x [σ].
    pub length: f64,
    /// Gravity (g_x, g_y) [g]; for the chute (sin θ, −cos θ).
    pub gravity: [f64; 2],
    /// Fixed base disks (empty: no base, e.g. a gas test).
    pub base: Vec<FixedDisk>,
    /// A flowing disk whose centre goes below this height has passed through the base (error).
    /// `None`: no such check (no base).
    pub floor: Option<f64>,
}

/// Flowing disks, structure of arrays. Index = particle id (stable for the whole run).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Particles {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub vx: Vec<f64>,
    pub vy: Vec<f64>,
    /// Angular velocity ω (scalar about z, counter-clockwise positive).
    pub omega: Vec<f64>,
    pub radius: Vec<f64>,
    pub mass: Vec<f64>,
    /// Moment of inertia (m σ²/10 for the paper's disks: κ = 0.4).
    pub inertia: Vec<f64>,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.x.len()
    }
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}

/// Rough base of the paper: BC1 = touching fixed disks of diameter 2σ, BC2 = diameter σ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum BaseKind {
    BC1,
    BC2,
}

/// How the flowing disks start. Always reproducible from the seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum StartState {
    /// Disordered loose packing (random positions, no lattice) with small random velocities.
    Random,
    /// Disordered packing with a Bagnold velocity profile u(y) = amplitude·[H^{3/2} − (H − y)^{3/2}]/H^{3/2}
    /// superposed, to shorten the transient to steady flow.
    Bagnold { amplitude: f64 },
}

/// Everything needed to build the paper's chute scene and its initial disks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChuteSpec {
    pub theta_deg: f64,
    /// Nominal depth H [σ]: N = H·L flowing disks.
    pub depth: f64,
    /// Slope length L [σ].
    pub length: f64,
    pub base: BaseKind,
    pub seed: u64,
    pub start: StartState,
    /// Relative spread of diameters (uniform in [1 − p, 1 + p]σ, mass ∝ area); 0 = monodisperse.
    pub polydispersity: f64,
}

/// Integration and safety controls.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Controls {
    /// Time step [τ].
    pub dt: f64,
    /// Verlet-list skin [σ].
    pub skin: f64,
    /// Refuse dt with fewer steps per collision than this (default 20; the shortest contact time
    /// is computed in `Simulation::new`).
    pub min_steps_per_collision: f64,
    /// Stop when an overlap exceeds this fraction of the pair's mean diameter.
    pub max_overlap: f64,
    /// Worker threads for this simulation's force and integration loops, in [1, 256]. Not
    /// physics: the trajectory is bit-identical for every value.
    #[serde(default = "one_thread")]
    pub threads: usize,
}

fn one_thread() -> usize {
    1
}

impl Default for Controls {
    fn default() -> Self {
        Controls {
            dt: 1e-4,
            skin: 0.3,
            min_steps_per_collision: 20.0,
            max_overlap: 0.1,
            threads: 1,
        }
    }
}

/// SplitMix64 (Steele, Lea & Flood 2014): a tiny, fast, fully deterministic generator. Used only to
/// build reproducible initial states, so statistical quality beyond SplitMix64's is not needed.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1) with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    /// Uniform in [a, b).
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.uniform()
    }
}

/// Area fraction of the random loose packing the disks are deposited from. Random sequential
/// addition in 2D jams at ≈ 0.547; 0.45 is reached quickly and leaves no lattice order.
const START_AREA_FRACTION: f64 = 0.45;
/// Area fraction of the settled pile, used only to map a deposition height onto the depth the disk
/// will have after settling, for the Bagnold start profile.
const SETTLED_AREA_FRACTION: f64 = 0.8;
/// Amplitude of the random initial velocity components [σ/τ].
const START_VELOCITY: f64 = 0.1;

impl BaseKind {
    /// Diameter of the base disks [σ]: BC1 = 2, BC2 = 1.
    pub fn diameter(self) -> f64 {
        match self {
            BaseKind::BC1 => 2.0,
            BaseKind::BC2 => 1.0,
        }
    }
}

/// Build the paper's chute: base disks (BC1/BC2, touching, centres on y = 0), gravity
/// (sin θ, −cos θ), and N = round(H·L) flowing disks in a disordered, seeded start state.
///
/// Start state: disks (diameters uniform in [1 − p, 1 + p]σ, m = d², I = m d²/10) are placed by
/// random sequential addition (no overlaps, and no lattice that could seed crystallisation) at area fraction
/// 0.45 in a box starting just above the base; ids are then sorted by height (memory locality
/// of the force loop). Velocities are uniform in ±0.1 σ/τ, spins zero. `Bagnold{amplitude}` adds
/// v_x = A·[H^{3/2} − (H − y′)^{3/2}]/H^{3/2}, where y′ ∈ [0, H] is the height the disk will have
/// after the loose box has settled to ν ≈ 0.8 (y′ = (y − y_0)·0.45/0.8, clipped).
pub fn build_chute(spec: &ChuteSpec) -> Result<(Scene, Particles), crate::dem::DemError> {
    let (n_base, n, amp) = check_chute(spec)?;
    let d_base = spec.base.diameter();
    let (l, h, p) = (spec.length, spec.depth, spec.polydispersity);
    let rb = 0.5 * d_base;
    let scene = chute_scene(spec, n_base);
    let mut rng = SplitMix64::new(spec.seed ^ 0x6772_616E_7374_7564);
    let diam = draw_diameters(&mut rng, n, p);
    let rmax = 0.5 * (1.0 + p);
    let y0 = rb + rmax + 0.01;
    let (xs, ys) = deposit(&mut rng, &diam, l, y0, rmax);
    let parts = sorted_disks(&mut rng, &diam, &xs, &ys, y0, h, amp);
    Ok((scene, parts))
}

/// Check a chute spec before anything is built, in a fixed order (so one bad spec always names
/// the same field). Returns the number of base disks, the number N of flowing disks and the
/// Bagnold amplitude (0 for a `Random` start).
fn check_chute(spec: &ChuteSpec) -> Result<(usize, usize, f64), crate::dem::DemError> {
    let th = spec.theta_deg;
    if !(th.is_finite() && th > 0.0 && th < 90.0) {
        return Err(invalid(
            "theta_deg",
            th,
            "the slope angle must be in (0°, 90°)",
        ));
    }
    let d_base = spec.base.diameter();
    let l = spec.length;
    if !(l.is_finite() && l >= 4.0) {
        return Err(invalid(
            "length",
            l,
            "the slope length L must be finite and at least 4 σ",
        ));
    }
    let n_base_f = l / d_base;
    let n_base = n_base_f.round();
    if (n_base_f - n_base).abs() > 1e-9 * n_base_f {
        return Err(invalid(
            "length",
            l,
            format!(
                "L must be a whole multiple of the base disk diameter {d_base} σ ({:?}) so that \
                 the touching base disks fit the periodic strip",
                spec.base
            ),
        ));
    }
    let h = spec.depth;
    if !(h.is_finite() && h > 0.0) {
        return Err(invalid("depth", h, "the depth H must be positive"));
    }
    let n = (h * l).round();
    if !(1.0..=1e8).contains(&n) {
        return Err(invalid(
            "depth",
            h,
            format!("N = round(H·L) = {n} flowing disks is out of range [1, 1e8]"),
        ));
    }
    let n = n as usize;
    let p = spec.polydispersity;
    if !(p.is_finite() && (0.0..=0.5).contains(&p)) {
        return Err(invalid("polydispersity", p, "must be in [0, 0.5]"));
    }
    let mut amp = 0.0;
    if let StartState::Bagnold { amplitude } = spec.start {
        if !amplitude.is_finite() {
            return Err(invalid(
                "amplitude",
                amplitude,
                "the Bagnold amplitude must be finite",
            ));
        }
        amp = amplitude;
    }
    Ok((n_base as usize, n, amp))
}

/// The strip of a checked spec: `n_base` touching base disks centred on y = 0, gravity
/// (sin θ, −cos θ), and the floor at the base centres.
fn chute_scene(spec: &ChuteSpec, n_base: usize) -> Scene {
    let d_base = spec.base.diameter();
    let rb = 0.5 * d_base;
    let base: Vec<FixedDisk> = (0..n_base)
        .map(|k| FixedDisk {
            x: (k as f64 + 0.5) * d_base,
            y: 0.0,
            radius: rb,
        })
        .collect();
    let t = spec.theta_deg.to_radians();
    Scene {
        length: spec.length,
        gravity: [t.sin(), -t.cos()],
        base,
        floor: Some(0.0),
    }
}

/// The diameters of the `n` disks, uniform in [1 − p, 1 + p]σ, drawn first from the seeded
/// generator; a monodisperse spec (p = 0) draws nothing.
fn draw_diameters(rng: &mut SplitMix64, n: usize, p: f64) -> Vec<f64> {
    (0..n)
        .map(|_| {
            if p > 0.0 {
                rng.range(1.0 - p, 1.0 + p)
            } else {
                1.0
            }
        })
        .collect()
}

/// Random sequential addition: each disk, in order, is tried at uniform positions in a box of
/// the start area fraction above `y0` until it overlaps no disk placed before (the box grows by
/// 10 % after 2000 failed tries, so a crowded box never fails); a cell grid (edge ≥ the largest
/// diameter 2 `rmax`) keeps the overlap test local. Returns the centres.
fn deposit(rng: &mut SplitMix64, diam: &[f64], l: f64, y0: f64, rmax: f64) -> (Vec<f64>, Vec<f64>) {
    let n = diam.len();
    let area: f64 = diam
        .iter()
        .map(|d| 0.25 * std::f64::consts::PI * d * d)
        .sum();
    let mut height = area / (START_AREA_FRACTION * l);
    let cell = 2.0 * rmax;
    let ncx = ((l / cell).floor() as usize).max(1);
    let cw = l / ncx as f64;
    let mut grid: Vec<Vec<u32>> = Vec::new();
    let mut xs: Vec<f64> = Vec::with_capacity(n);
    let mut ys: Vec<f64> = Vec::with_capacity(n);
    for (i, &d) in diam.iter().enumerate() {
        let r = 0.5 * d;
        let mut tries = 0usize;
        loop {
            tries += 1;
            if tries > 2000 {
                // Too crowded: grow the box (deterministically) instead of failing.
                height *= 1.1;
                tries = 0;
            }
            let x = rng.range(0.0, l);
            let y = y0 + rng.range(0.0, height);
            let cx = ((x / cw) as usize).min(ncx - 1);
            let cy = ((y - y0) / cell) as usize;
            let mut ok = true;
            'scan: for ddy in -1i64..=1 {
                let yy = cy as i64 + ddy;
                if yy < 0 || yy as usize >= grid.len() / ncx {
                    continue;
                }
                for ddx in -1i64..=1 {
                    let xx = (cx as i64 + ddx).rem_euclid(ncx as i64) as usize;
                    for &j in &grid[yy as usize * ncx + xx] {
                        let j = j as usize;
                        let mut dx = x - xs[j];
                        dx -= l * (dx / l).round();
                        let dy = y - ys[j];
                        let rr = r + 0.5 * diam[j];
                        if dx * dx + dy * dy < rr * rr {
                            ok = false;
                            break 'scan;
                        }
                    }
                }
            }
            if !ok {
                continue;
            }
            let rows_needed = cy + 1;
            if grid.len() < rows_needed * ncx {
                grid.resize(rows_needed * ncx, Vec::new());
            }
            grid[cy * ncx + cx].push(i as u32);
            xs.push(x);
            ys.push(y);
            break;
        }
    }
    (xs, ys)
}

/// The flowing disks with ids sorted by height (then x): neighbours then have nearby ids, which
/// keeps the force loop in cache. Velocities are drawn in that id order: uniform ±0.1 σ/τ plus
/// the Bagnold profile of amplitude `amp` at the settled height; spins zero.
fn sorted_disks(
    rng: &mut SplitMix64,
    diam: &[f64],
    xs: &[f64],
    ys: &[f64],
    y0: f64,
    h: f64,
    amp: f64,
) -> Particles {
    let n = diam.len();
    let mut idx: Vec<usize> = (0..n).collect();
    idx.sort_by(|&a, &b| ys[a].total_cmp(&ys[b]).then(xs[a].total_cmp(&xs[b])));
    let mut parts = Particles::default();
    let h32 = h.powf(1.5);
    for &k in &idx {
        let d = diam[k];
        let m = d * d;
        let yy = ((ys[k] - y0) * START_AREA_FRACTION / SETTLED_AREA_FRACTION).clamp(0.0, h);
        let bag = amp * (h32 - (h - yy).powf(1.5)) / h32;
        parts.x.push(xs[k]);
        parts.y.push(ys[k]);
        parts
            .vx
            .push(rng.range(-START_VELOCITY, START_VELOCITY) + bag);
        parts.vy.push(rng.range(-START_VELOCITY, START_VELOCITY));
        parts.omega.push(0.0);
        parts.radius.push(0.5 * d);
        parts.mass.push(m);
        parts.inertia.push(0.1 * m * d * d);
    }
    parts
}
