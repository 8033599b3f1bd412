//! Measurement on constructed states with exactly known answers.
//!
//! Frames are built by hand (all fields of the engine's `Frame` are public), so these tests do not
//! depend on the engine. Tolerances: 1e-12 (absolute, for O(1) quantities) is a few hundred ulps
//! of the sums involved — the exact answers are reproduced up to floating-point rounding only.
use granstudy::dem::{ContactView, FixedDisk, Frame, Particles, Scene, SeriesSample};
use granstudy::measure::sample::disk_area_below;
use granstudy::measure::{
    compute_profiles, steadiness, steady_since, MeasureError, ProfileContext, ProfileSettings,
    SampleStore, Sampler, SamplerConfig,
};
use granstudy::table::{Column, Table};
use std::f64::consts::PI;

const TOL: f64 = 1e-12;

fn scene(length: f64, base: Vec<FixedDisk>) -> Scene {
    Scene {
        length,
        gravity: [0.0, -1.0],
        base,
        floor: None,
    }
}

fn particles(pos: &[(f64, f64)]) -> Particles {
    let n = pos.len();
    Particles {
        x: pos.iter().map(|p| p.0).collect(),
        y: pos.iter().map(|p| p.1).collect(),
        vx: vec![0.0; n],
        vy: vec![0.0; n],
        omega: vec![0.0; n],
        radius: vec![0.5; n],
        mass: vec![1.0; n],
        inertia: vec![0.1; n],
    }
}

fn ctx(length: f64, n: usize) -> ProfileContext {
    ProfileContext {
        theta_deg: 22.0,
        depth: 5.0,
        length,
        n_flow: n,
        inertia_factor: 0.1,
    }
}

/// Record the same frame `n` times, one sample per block, and return the store.
fn store_of(sc: &Scene, p: &Particles, c: &[ContactView], n: usize, dy_fine: f64) -> SampleStore {
    let mut s = Sampler::new(
        SamplerConfig {
            dy_fine,
            samples_per_block: 1,
        },
        0.05,
    );
    for k in 0..n {
        let f = Frame {
            t: k as f64 * 0.05,
            step: k as u64,
            scene: sc,
            particles: p,
            contacts: c,
        };
        s.record(&f);
    }
    s.finish()
}

fn settings(dy: f64) -> ProfileSettings {
    ProfileSettings {
        dy,
        ..ProfileSettings::default()
    }
}

fn colv<'a>(t: &'a Table, name: &str) -> &'a [f64] {
    t.f64(name).unwrap_or_else(|| panic!("column {name}"))
}

/// Area of a disk (centre yc, radius r) inside [a, b] by composite Simpson in φ (y = yc + r sin φ,
/// dA = 2r² cos²φ dφ): an independent numerical check of the analytic circle–slab area.
fn slab_area_quadrature(yc: f64, r: f64, a: f64, b: f64) -> f64 {
    let phi = |y: f64| ((y - yc) / r).clamp(-1.0, 1.0).asin();
    let (p0, p1) = (phi(a), phi(b));
    let n = 2000;
    let hh = (p1 - p0) / n as f64;
    let f = |p: f64| 2.0 * r * r * p.cos() * p.cos();
    let mut s = f(p0) + f(p1);
    for k in 1..n {
        s += f(p0 + k as f64 * hh) * if k % 2 == 1 { 4.0 } else { 2.0 };
    }
    s * hh / 3.0
}

#[test]
fn lattice_area_fraction_exact_per_slab() {
    // Square lattice of touching disks: rows at y = k + 1/2, 20 per row, L = 20. Slab [k, k+¼]
    // holds the cap between s = −1 and −½ of each disk: R²(π/3 − √3/4); [k+¼, k+½] holds
    // R²(π/6 + √3/4). ν = area/(L·¼) per slab.
    let l = 20.0;
    let pos: Vec<(f64, f64)> = (0..5)
        .flat_map(|k| (0..20).map(move |i| (i as f64 + 0.5, k as f64 + 0.5)))
        .collect();
    let p = particles(&pos);
    let sc = scene(l, vec![]);
    let st = store_of(&sc, &p, &[], 3, 0.25);
    let (t, sum) = compute_profiles(&st, &[], &ctx(l, p.len()), &settings(0.25)).unwrap();
    let nu = colv(&t, "nu");
    assert_eq!(nu.len(), 20);
    let outer = PI / 3.0 - 3f64.sqrt() / 4.0;
    let inner = PI / 6.0 + 3f64.sqrt() / 4.0;
    for (s, v) in nu.iter().enumerate() {
        let want = if s % 4 == 0 || s % 4 == 3 {
            outer
        } else {
            inner
        };
        assert!((v - want).abs() < TOL, "slab {s}: nu {v} want {want}");
    }
    // At Δy = 1 each bin holds whole disks: ν = π/4.
    let (t1, _) = compute_profiles(&st, &[], &ctx(l, p.len()), &settings(1.0)).unwrap();
    for v in colv(&t1, "nu") {
        assert!((v - PI / 4.0).abs() < TOL);
    }
    assert!((sum.mass_ratio - 1.0).abs() < TOL);
}

#[test]
fn offset_lattice_matches_quadrature() {
    // Rows at irregular heights, cut by slabs anywhere; compare with Simpson quadrature.
    let l = 10.0;
    let ys = [0.61, 1.37, 2.2, 2.93];
    let pos: Vec<(f64, f64)> = ys
        .iter()
        .flat_map(|&y| (0..10).map(move |i| (i as f64 + 0.3, y)))
        .collect();
    let p = particles(&pos);
    let sc = scene(l, vec![]);
    let st = store_of(&sc, &p, &[], 2, 0.25);
    let (t, _) = compute_profiles(&st, &[], &ctx(l, p.len()), &settings(0.5)).unwrap();
    let nu = colv(&t, "nu");
    for (b, v) in nu.iter().enumerate() {
        let (a, bb) = (b as f64 * 0.5, (b + 1) as f64 * 0.5);
        let want: f64 = ys
            .iter()
            .map(|&y| 10.0 * slab_area_quadrature(y, 0.5, a, bb))
            .sum::<f64>()
            / (l * 0.5);
        assert!((v - want).abs() < TOL, "bin {b}: {v} vs {want}");
    }
    // The analytic helper against quadrature on one cut, and the whole disk.
    assert!((disk_area_below(0.0, 0.5, 0.5) - PI / 4.0).abs() < TOL);
    let q = slab_area_quadrature(0.3, 0.5, 0.1, 0.65);
    let a = disk_area_below(0.3, 0.5, 0.65) - disk_area_below(0.3, 0.5, 0.1);
    assert!((q - a).abs() < TOL);
}

/// Disks in 2 rows per unit bin (y = b + ¼, b + ¾), velocities v_x = a + g·y + ε_x, v_y = ε_y,
/// spin ω0 + ε_w, with ε = ±δ patterns balanced within each row.
fn velocity_field(nbins: usize) -> (Scene, Particles, [f64; 6]) {
    let (a, g, dx, dyv, om0, dw) = (0.7, 0.35, 0.2, 0.1, -0.15, 0.3);
    let l = 20.0;
    let mut pos = vec![];
    for b in 0..nbins {
        for &off in &[0.25, 0.75] {
            for i in 0..20 {
                pos.push((i as f64 + 0.5, b as f64 + off));
            }
        }
    }
    let mut p = particles(&pos);
    for k in 0..p.len() {
        let i = k % 20;
        let sx = if i % 2 == 0 { 1.0 } else { -1.0 }; // period 2
        let sy = if (i / 2) % 2 == 0 { 1.0 } else { -1.0 }; // period 4: Σ sx·sy = 0 per row
        p.vx[k] = a + g * p.y[k] + sx * dx;
        p.vy[k] = sy * dyv;
        let sw = sx; // balanced, and Σ sw·sy = 0: no spin–vertical-velocity flux
        p.omega[k] = om0 + sw * dw;
    }
    (scene(l, vec![]), p, [a, g, dx, dyv, om0, dw])
}

#[test]
fn prescribed_velocity_field_exact() {
    let nb = 6;
    let (sc, p, [a, g, dx, dyv, om0, dw]) = velocity_field(nb);
    let st = store_of(&sc, &p, &[], 2, 0.25);
    let (t, _) = compute_profiles(&st, &[], &ctx(20.0, p.len()), &settings(1.0)).unwrap();
    let (y, vx, vy) = (colv(&t, "y"), colv(&t, "vx"), colv(&t, "vy"));
    let spin_mean = om0;
    for b in 0..nb {
        assert!((y[b] - (b as f64 + 0.5)).abs() < TOL);
        assert!((vx[b] - (a + g * y[b])).abs() < TOL, "vx bin {b}");
        assert!(vy[b].abs() < TOL);
        assert!(
            (colv(&t, "shear_rate")[b] - g).abs() < TOL,
            "shear rate bin {b}"
        );
        assert!((colv(&t, "half_vorticity")[b] + 0.5 * g).abs() < TOL);
        // T = m⟨c′²⟩/2 about the local linear mean: (δx² + δy²)/2, the shear inside the bin removed.
        assert!(
            (colv(&t, "T")[b] - 0.5 * (dx * dx + dyv * dyv)).abs() < TOL,
            "T bin {b}"
        );
        assert!((colv(&t, "spin")[b] - spin_mean).abs() < TOL);
        assert!(
            (colv(&t, "T_rot")[b] - 0.1 * dw * dw).abs() < TOL,
            "T_rot bin {b}"
        );
        // Kinetic stress: N = n⟨m c′_y²⟩/area = 40 δy²/20 per bin; S = 0 (Σ ε_x ε_y = 0).
        assert!((colv(&t, "N")[b] - 2.0 * dyv * dyv).abs() < TOL);
        assert!(colv(&t, "S")[b].abs() < TOL);
        // No vertical velocity correlations with energy: kinetic flux zero.
        assert!(
            colv(&t, "q_y")[b].abs() < TOL,
            "q bin {b}: {}",
            colv(&t, "q_y")[b]
        );
        // Identical frames: zero block-to-block scatter.
        assert!(colv(&t, "vx_err")[b].abs() < TOL);
    }
    // Derived columns consistent with the raw ones.
    let tt = 0.5 * (dx * dx + dyv * dyv);
    assert!((colv(&t, "T_over_gdot2")[2] - tt / (g * g)).abs() < 1e-10);
    assert!((colv(&t, "T_rot_over_T")[2] - 0.1 * dw * dw / tt).abs() < 1e-10);
}

fn contact(
    i: u32,
    j: u32,
    base: bool,
    branch: [f64; 2],
    force: [f64; 2],
    power: f64,
) -> ContactView {
    let d = (branch[0] * branch[0] + branch[1] * branch[1]).sqrt();
    ContactView {
        i,
        j,
        base,
        normal: [branch[0] / d, branch[1] / d],
        branch,
        force,
        overlap: 0.02,
        power,
    }
}

/// Contacts crossing bin boundaries, the periodic boundary, and one with a base disk.
fn contact_scene() -> (Scene, Particles, Vec<ContactView>) {
    let l = 10.0;
    let p = particles(&[(1.0, 0.7), (1.3, 1.6), (9.8, 3.2), (0.1, 2.5), (5.0, 1.2)]);
    let base = vec![FixedDisk {
        x: 5.0,
        y: 0.0,
        radius: 1.0,
    }];
    let c = vec![
        contact(1, 0, false, [0.3, 0.9], [-0.4, 2.0], 2.0),
        // x_2 − x_3 across the periodic boundary (minimum image): 9.8 − 0.1 − 10 = −0.3.
        contact(2, 3, false, [-0.3, 0.7], [0.5, 1.5], 0.0),
        contact(4, 0, true, [0.0, 1.2], [-0.3, 3.0], 4.0),
    ];
    (scene(l, base), p, c)
}

#[test]
fn contact_stress_split_over_bins_exact() {
    let (sc, p, c) = contact_scene();
    let st = store_of(&sc, &p, &c, 2, 0.25);
    let (t, _) = compute_profiles(&st, &[], &ctx(10.0, p.len()), &settings(1.0)).unwrap();
    // (branch, force, y_lo, y_hi) by hand; fraction of the y-extent in bin [b, b+1).
    let segs = [
        ([0.3, 0.9], [-0.4, 2.0], 0.7, 1.6),
        ([-0.3, 0.7], [0.5, 1.5], 2.5, 3.2),
        ([0.0, 1.2], [-0.3, 3.0], 0.0, 1.2),
    ];
    let l = 10.0;
    let n = colv(&t, "N");
    let s = colv(&t, "S");
    let nxx = colv(&t, "N_xx");
    assert_eq!(n.len(), 4);
    for b in 0..4 {
        let (lo, hi) = (b as f64, b as f64 + 1.0);
        let (mut wn, mut ws, mut wx) = (0.0, 0.0, 0.0);
        for (r, f, a, bb) in segs {
            let frac = (hi.min(bb) - lo.max(a)).max(0.0) / (bb - a);
            wn += r[1] * f[1] * frac;
            ws -= r[1] * f[0] * frac;
            wx += r[0] * f[0] * frac;
        }
        assert!(
            (n[b] - wn / l).abs() < TOL,
            "N bin {b}: {} vs {}",
            n[b],
            wn / l
        );
        assert!((s[b] - ws / l).abs() < TOL, "S bin {b}");
        assert!((nxx[b] - wx / l).abs() < TOL, "N_xx bin {b}");
    }
    // Dissipation: half of each contact's power at each centre (base disk centre y = 0 → bin 0).
    let g = colv(&t, "dissipation");
    let want = [(1.0 + 2.0) / l, (1.0 + 2.0) / l, 0.0, 0.0];
    for b in 0..4 {
        assert!((g[b] - want[b]).abs() < TOL, "Γ bin {b}");
    }
    // Coordination: every flowing disk has one contact (bin 0: disk 0; bin 1: disks 1 and 4 — the
    // base contact's partner index 0 is a base disk, not disk 0).
    let z = colv(&t, "coordination");
    assert!((z[0] - 1.0).abs() < TOL && (z[1] - 1.0).abs() < TOL && (z[2] - 1.0).abs() < TOL);
}

#[test]
fn collisional_energy_flux_exact() {
    // Contact disks 0 (below) and 1 (above) move along x with spins; each has a ballast disk at
    // the same height moving the opposite way with the opposite spin, so each bin's mean velocity,
    // linear fit and mean spin vanish and c_y = 0 everywhere: q_y is the collisional
    // ½ r_y f·(u_i + u_j) alone, split over the bins by the branch.
    let l = 10.0;
    let mut p = particles(&[(1.0, 0.7), (1.3, 1.6), (6.0, 0.7), (6.0, 1.6)]);
    p.vx = vec![0.4, -0.9, -0.4, 0.9];
    p.omega = vec![1.5, -0.6, -1.5, 0.6];
    let r = [0.3, 0.9];
    let f = [-0.4, 2.0];
    let c = vec![contact(1, 0, false, r, f, 0.0)];
    let sc = scene(l, vec![]);
    let st = store_of(&sc, &p, &c, 2, 0.25);
    let (t, _) = compute_profiles(&st, &[], &ctx(l, p.len()), &settings(1.0)).unwrap();
    // Contact point velocity u = c + ω ẑ × (x_c − x_centre); x_c on the line of centres at
    // distance R from each centre (the engine's lever arm).
    let d = (r[0] * r[0] + r[1] * r[1]).sqrt();
    let nrm = [r[0] / d, r[1] / d];
    let arm = 0.5;
    let cross = |w: f64, v: [f64; 2]| [-w * v[1], w * v[0]];
    let ui = {
        let a = [-arm * nrm[0], -arm * nrm[1]];
        let w = cross(p.omega[1], a);
        [p.vx[1] + w[0], w[1]]
    };
    let uj = {
        let a = [arm * nrm[0], arm * nrm[1]];
        let w = cross(p.omega[0], a);
        [p.vx[0] + w[0], w[1]]
    };
    let flux = 0.5 * r[1] * (f[0] * (ui[0] + uj[0]) + f[1] * (ui[1] + uj[1]));
    let q = colv(&t, "q_y");
    let want = [flux * 0.3 / 0.9 / l, flux * 0.6 / 0.9 / l];
    for b in 0..2 {
        assert!(
            (q[b] - want[b]).abs() < TOL,
            "q bin {b}: {} vs {}",
            q[b],
            want[b]
        );
        assert!(colv(&t, "vx")[b].abs() < TOL && colv(&t, "spin")[b].abs() < TOL);
    }
}

#[test]
fn mean_flow_work_removed_from_contact_flux() {
    // All disks translate with the same uniform velocity V and no spin: no fluctuations at all,
    // so the fluctuation-energy flux must vanish although ½ r_y f·(u_i + u_j) = r_y f·V ≠ 0.
    let (sc, mut p, c) = contact_scene();
    let c: Vec<ContactView> = c.into_iter().filter(|c| !c.base).collect();
    p.vx = vec![1.7; p.len()];
    p.vy = vec![0.0; p.len()];
    let st = store_of(&sc, &p, &c, 2, 0.25);
    let (t, _) = compute_profiles(&st, &[], &ctx(10.0, p.len()), &settings(1.0)).unwrap();
    for (b, q) in colv(&t, "q_y").iter().enumerate() {
        assert!(q.abs() < TOL, "bin {b}: q = {q}");
    }
}

/// Deterministic pseudo-random numbers in [0, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn random_frame(
    seed: u64,
    n: usize,
    l: f64,
    height: f64,
    moving: bool,
) -> (Scene, Particles, Vec<ContactView>) {
    let mut r = Lcg(seed);
    let pos: Vec<(f64, f64)> = (0..n)
        .map(|_| (r.next() * l, 0.6 + r.next() * height))
        .collect();
    let mut p = particles(&pos);
    if moving {
        for k in 0..n {
            p.vx[k] = 2.0 * r.next() - 1.0 + 0.3 * p.y[k];
            p.vy[k] = 2.0 * r.next() - 1.0;
            p.omega[k] = 2.0 * r.next() - 1.0;
        }
    }
    let mut c = vec![];
    for k in 0..n {
        let j = (k + 1 + (r.next() * (n - 1) as f64) as usize) % n;
        let mut dx = p.x[k] - p.x[j];
        dx -= l * (dx / l).round();
        let dy = p.y[k] - p.y[j];
        if (dx * dx + dy * dy).sqrt() < 3.0 && j != k {
            c.push(contact(
                k as u32,
                j as u32,
                false,
                [dx, dy],
                [r.next() - 0.5, r.next() + 0.5],
                r.next(),
            ));
        }
    }
    (scene(l, vec![]), p, c)
}

#[test]
fn rebinning_preserves_totals() {
    let (sc, p, c) = random_frame(7, 300, 10.0, 12.0, false);
    let st = store_of(&sc, &p, &c, 3, 0.25);
    let cx = ctx(10.0, p.len());
    let tot = |dy: f64, name: &str| -> f64 {
        let (t, _) = compute_profiles(&st, &[], &cx, &settings(dy)).unwrap();
        colv(&t, name)
            .iter()
            .map(|v| if v.is_finite() { v * dy } else { 0.0 })
            .sum()
    };
    for name in ["nu", "rho", "N", "S", "N_xx", "dissipation", "load"] {
        let (a, b, c2) = (tot(0.25, name), tot(1.0, name), tot(0.5, name));
        assert!(
            (a - b).abs() < 1e-10 * a.abs().max(1.0),
            "{name}: {a} vs {b}"
        );
        assert!(
            (a - c2).abs() < 1e-10 * a.abs().max(1.0),
            "{name}: {a} vs {c2}"
        );
    }
    // Σ ρ Δy = N m / L, and ∫ load dy = Σ m y_i / L (first moment, exact at any Δy).
    assert!((tot(1.0, "rho") - 300.0 / 10.0).abs() < 1e-10);
    let first: f64 = p.y.iter().sum::<f64>() / 10.0;
    assert!(
        (tot(1.0, "load") - first).abs() < 1e-10,
        "{} vs {first}",
        tot(1.0, "load")
    );
}

#[test]
fn table_round_trip_and_corruption() {
    let (sc, p, c) = random_frame(3, 100, 10.0, 6.0, true);
    let st = store_of(&sc, &p, &c, 4, 0.25);
    let t = st.to_table();
    assert_eq!(SampleStore::from_table(&t).unwrap(), st);

    // Each corruption is an error, never a panic.
    let mut bad = t.clone();
    bad.metadata.insert("sample.n_slabs".into(), "17".into());
    assert!(matches!(
        SampleStore::from_table(&bad),
        Err(MeasureError::Corrupt(_))
    ));
    let mut bad = t.clone();
    bad.metadata.remove("sample.dy_fine");
    assert!(SampleStore::from_table(&bad).is_err());
    let mut bad = t.clone();
    bad.metadata.insert("sample.sample_dt".into(), "abc".into());
    assert!(SampleStore::from_table(&bad).is_err());
    // A missing field, a non-finite value, a wrong type, truncated rows, shuffled rows.
    let rebuild = |f: &dyn Fn(&str, &Column) -> Option<Column>| {
        let mut nt = Table::new();
        nt.metadata = t.metadata.clone();
        for (name, col) in t.columns() {
            if let Some(c) = f(name, col) {
                nt.push(name, c).unwrap();
            }
        }
        nt
    };
    let missing = rebuild(&|n, c| (n != "cyx").then(|| c.clone()));
    assert!(SampleStore::from_table(&missing).is_err());
    let nan = rebuild(&|n, c| match (n, c) {
        ("mass", Column::F64(v)) => {
            let mut v = v.clone();
            v[3] = f64::NAN;
            Some(Column::F64(v))
        }
        _ => Some(c.clone()),
    });
    assert!(SampleStore::from_table(&nan).is_err());
    let wrong_type = rebuild(&|n, c| match (n, c) {
        ("area", Column::F64(v)) => Some(Column::I64(v.iter().map(|x| *x as i64).collect())),
        _ => Some(c.clone()),
    });
    assert!(SampleStore::from_table(&wrong_type).is_err());
    let truncate = |c: &Column| match c {
        Column::F64(v) => Column::F64(v[..v.len() - 1].to_vec()),
        Column::I64(v) => Column::I64(v[..v.len() - 1].to_vec()),
        Column::Str(v) => Column::Str(v[..v.len() - 1].to_vec()),
    };
    let short = rebuild(&|_, c| Some(truncate(c)));
    assert!(SampleStore::from_table(&short).is_err());
    let shuffled = rebuild(&|n, c| match (n, c) {
        ("slab", Column::I64(v)) => {
            let mut v = v.clone();
            v.swap(0, 1);
            Some(Column::I64(v))
        }
        _ => Some(c.clone()),
    });
    assert!(SampleStore::from_table(&shuffled).is_err());
    assert!(SampleStore::from_table(&Table::new()).is_err());

    // A store whose fields disagree with its shape is refused by compute_profiles too.
    let mut s2 = st.clone();
    s2.fields.get_mut("mass").unwrap().pop();
    assert!(compute_profiles(&s2, &[], &ctx(10.0, 100), &settings(1.0)).is_err());
}

#[test]
fn bad_settings_are_errors() {
    let (sc, p, c) = random_frame(5, 50, 10.0, 4.0, false);
    let st = store_of(&sc, &p, &c, 3, 0.25);
    let cx = ctx(10.0, 50);
    for dy in [0.3, 0.0, -1.0, f64::NAN, 0.1] {
        assert!(matches!(
            compute_profiles(&st, &[], &cx, &settings(dy)),
            Err(MeasureError::BinWidth { .. })
        ));
    }
    let one = store_of(&sc, &p, &c, 1, 0.25);
    assert!(matches!(
        compute_profiles(&one, &[], &cx, &settings(1.0)),
        Err(MeasureError::NotEnoughData(_))
    ));
    assert!(Sampler::try_new(
        SamplerConfig {
            dy_fine: 0.0,
            samples_per_block: 1
        },
        0.05
    )
    .is_err());
    assert!(Sampler::try_new(
        SamplerConfig {
            dy_fine: 0.25,
            samples_per_block: 0
        },
        0.05
    )
    .is_err());
}

fn psi6_of(pos: &[(f64, f64)], l: f64) -> f64 {
    let p = particles(pos);
    let sc = scene(l, vec![]);
    let st = store_of(&sc, &p, &[], 2, 0.25);
    let (t, _) = compute_profiles(&st, &[], &ctx(l, p.len()), &settings(1.0)).unwrap();
    // Interior bins only: disks in the top and bottom rows miss neighbours.
    let psi = colv(&t, "psi6");
    let inner = &psi[1..psi.len() - 1];
    inner.iter().sum::<f64>() / inner.len() as f64
}

#[test]
fn psi6_on_constructed_states() {
    // Hexagonal lattice (spacing 1, rows √3/2 apart, 20 per row, periodic along x): every bond angle
    // is a multiple of 60°, so |ψ6| = 1 exactly for every disk (edge rows included).
    let l = 20.0;
    let hex: Vec<(f64, f64)> = (0..12)
        .flat_map(|k| {
            (0..20).map(move |i| {
                (
                    i as f64 + 0.5 * (k % 2) as f64,
                    0.5 + k as f64 * 3f64.sqrt() / 2.0,
                )
            })
        })
        .collect();
    assert!((psi6_of(&hex, l) - 1.0).abs() < TOL);
    // Square lattice: bonds at 0°, 90°, 180°, 270° give e^{6iθ} = ±1 in equal numbers: ψ6 = 0.
    let sq: Vec<(f64, f64)> = (0..10)
        .flat_map(|k| (0..20).map(move |i| (i as f64 + 0.5, 0.5 + k as f64)))
        .collect();
    assert!(psi6_of(&sq, l).abs() < TOL);
    // Hexagonal lattice with random displacements of rms 0.05σ per component (a hot crystal) stays
    // above the default threshold 0.75; a disordered state is far below it.
    let mut r = Lcg(11);
    let hot: Vec<(f64, f64)> = hex
        .iter()
        .map(|&(x, y)| {
            (
                x + 0.1 * (r.next() - 0.5) * 3f64.sqrt(),
                y + 0.1 * (r.next() - 0.5) * 3f64.sqrt(),
            )
        })
        .collect();
    let hot_psi = psi6_of(&hot, l);
    let mut r = Lcg(12);
    let gas: Vec<(f64, f64)> = (0..240)
        .map(|_| (r.next() * l, 0.5 + r.next() * 10.0))
        .collect();
    let gas_psi = psi6_of(&gas, l);
    eprintln!("psi6: hot crystal {hot_psi:.3}, random positions {gas_psi:.3}");
    let thr = ProfileSettings::default().psi6_crystal;
    assert!(hot_psi > thr + 0.1, "hot crystal {hot_psi}");
    assert!(gas_psi < thr - 0.1, "random {gas_psi}");
}

fn series(n: usize, dt: f64, f: impl Fn(f64, usize) -> (f64, f64)) -> Vec<SeriesSample> {
    (0..n)
        .map(|k| {
            let t = k as f64 * dt;
            let (ke, vx) = f(t, k);
            SeriesSample {
                t,
                ke,
                ke_rot: 0.0,
                vx_mean: vx,
                surface: 50.0,
                max_overlap: 0.0,
            }
        })
        .collect()
}

#[test]
fn steadiness_flags_drift_not_noise() {
    let mut r = Lcg(99);
    let noise: Vec<f64> = (0..4000).map(|_| r.next() - 0.5).collect();
    // Stationary noise (5 % rms) around constant levels: steady.
    let flat = series(4000, 0.05, |_, k| {
        (
            100.0 * (1.0 + 0.1 * noise[k]),
            10.0 * (1.0 + 0.1 * noise[(k * 7) % 4000]),
        )
    });
    let v = steadiness(&flat);
    assert!(v.steady, "{}", v.detail);
    // A 4 % ramp over the window with the same noise: the halves differ by 2 % ≫ their errors.
    let ramp = series(4000, 0.05, |t, k| {
        (100.0 * (1.0 + 0.04 * t / 200.0 + 0.1 * noise[k]), 10.0)
    });
    let v = steadiness(&ramp);
    assert!(!v.steady, "{}", v.detail);
    assert!(v.drift > 0.0);
    // Ramp up to t = 100, then flat: steady_since finds a window starting after the ramp.
    let mixed = series(8000, 0.05, |t, k| {
        (
            100.0 * (t.min(100.0) / 100.0 + 0.02 * noise[k % 4000]) + 1.0,
            5.0,
        )
    });
    let t0 = steady_since(&mixed, 100.0).expect("steady at the end");
    assert!(t0 >= 100.0 - 1e-9, "{t0}");
    assert!(steady_since(&mixed[..2500], 100.0).is_none());
}

#[test]
fn kinetic_moments_match_brute_force() {
    // Random velocities with a mean shear, no contacts. Every kinetic column of each unit bin
    // against a direct per-particle computation (centre attribution): T about the bin's
    // least-squares line v_x = α + β y; S, N, q_y about the bin mean.
    let l = 10.0;
    let (sc, p, _) = random_frame(21, 400, l, 10.0, true);
    let st = store_of(&sc, &p, &[], 2, 0.25);
    let (t, _) = compute_profiles(&st, &[], &ctx(l, p.len()), &settings(1.0)).unwrap();
    let nb = colv(&t, "y").len();
    for b in 0..nb {
        let idx: Vec<usize> = (0..p.len())
            .filter(|&k| p.y[k].floor() as usize == b)
            .collect();
        if idx.len() < 3 {
            continue;
        }
        let n = idx.len() as f64;
        let mean = |f: &dyn Fn(usize) -> f64| idx.iter().map(|&k| f(k)).sum::<f64>() / n;
        let (vx, vy, ym) = (mean(&|k| p.vx[k]), mean(&|k| p.vy[k]), mean(&|k| p.y[k]));
        let beta = mean(&|k| (p.y[k] - ym) * (p.vx[k] - vx)) / mean(&|k| (p.y[k] - ym).powi(2));
        let tt =
            0.5 * mean(&|k| (p.vx[k] - vx - beta * (p.y[k] - ym)).powi(2) + (p.vy[k] - vy).powi(2));
        let a = l * 1.0;
        let s = -n * mean(&|k| (p.vx[k] - vx) * (p.vy[k] - vy)) / a;
        let nn = n * mean(&|k| (p.vy[k] - vy).powi(2)) / a;
        let q = n * mean(&|k| {
            let c2 = (p.vx[k] - vx).powi(2) + (p.vy[k] - vy).powi(2);
            0.5 * (c2 + 0.1 * p.omega[k].powi(2)) * (p.vy[k] - vy)
        }) / a;
        let w = mean(&|k| p.omega[k]);
        let trot = 0.1 * mean(&|k| (p.omega[k] - w).powi(2));
        let chk = |name: &str, want: f64| {
            let got = colv(&t, name)[b];
            assert!(
                (got - want).abs() < 1e-10 * want.abs().max(1.0),
                "{name} bin {b}: {got} vs {want}"
            );
        };
        chk("vx", vx);
        chk("vy", vy);
        chk("T", tt);
        chk("S", s);
        chk("N", nn);
        chk("q_y", q);
        chk("spin", w);
        chk("T_rot", trot);
    }
}

#[test]
fn slabs_grow_between_frames() {
    // A disk thrown high in a later block: every block is padded to the largest slab count, and
    // each block keeps all the mass.
    let sc = scene(5.0, vec![]);
    let mut s = Sampler::new(
        SamplerConfig {
            dy_fine: 0.25,
            samples_per_block: 2,
        },
        0.05,
    );
    for k in 0..6 {
        let p = particles(&[(1.0, 1.0), (2.0, 1.5 + 3.0 * k as f64)]);
        s.record(&Frame {
            t: k as f64 * 0.05,
            step: k,
            scene: &sc,
            particles: &p,
            contacts: &[],
        });
    }
    let st = s.finish();
    assert_eq!(st.n_blocks, 3);
    // Top edge of the highest disk at 16.5 + 0.5 = 17: slabs 0..=68.
    assert_eq!(st.n_slabs, (17.0f64 / 0.25).floor() as usize + 1);
    let mass = st.field("mass_area").unwrap();
    for b in 0..3 {
        let m: f64 = mass[b * st.n_slabs..(b + 1) * st.n_slabs].iter().sum();
        assert!((m - 4.0).abs() < TOL, "block {b}: {m}");
    }
}

#[test]
fn surface_regions_and_order_detection() {
    // Square lattice of 20 rows (ν = π/4 up to y = 20, 0 above): the half-density crossing,
    // interpolated between the bin centres 19.5 and 20.5, is at y = 20 exactly.
    let l = 20.0;
    let sq: Vec<(f64, f64)> = (0..20)
        .flat_map(|k| (0..20).map(move |i| (i as f64 + 0.5, 0.5 + k as f64)))
        .collect();
    let mut p = particles(&sq);
    let set = ProfileSettings {
        bottom: 2.0,
        bulk_from_base: 3.0,
        bulk_from_surface: 3.0,
        ..ProfileSettings::default()
    };
    let st = store_of(&scene(l, vec![]), &p, &[], 2, 0.25);
    let (t, s) = compute_profiles(&st, &[], &ctx(l, p.len()), &set).unwrap();
    assert!((s.surface - 20.0).abs() < TOL, "surface {}", s.surface);
    assert!((s.bulk_hi - 17.0).abs() < TOL && s.bulk_lo == 3.0);
    let region = t.str("region").unwrap();
    let y = colv(&t, "y");
    for (b, r) in region.iter().enumerate() {
        let want = if y[b] <= 2.0 {
            "bottom"
        } else if (3.0..=17.0).contains(&y[b]) {
            "bulk"
        } else if y[b] > 20.0 {
            "surface"
        } else {
            "other"
        };
        assert_eq!(r, want, "y = {}", y[b]);
    }
    // Square order, static: neither crystalline (ψ6 = 0) nor a plug (no shear anywhere).
    assert!(!s.crystallized);
    // Sheared below y = 5, rigid above: a plug spanning the bulk.
    for k in 0..p.len() {
        p.vx[k] = 2.0 * p.y[k].min(5.0);
    }
    let st = store_of(&scene(l, vec![]), &p, &[], 2, 0.25);
    let (_, s) = compute_profiles(&st, &[], &ctx(l, p.len()), &set).unwrap();
    assert!(s.crystallized, "plug not detected");
    // Hexagonal lattice: ψ6 = 1 in the bulk.
    let hex: Vec<(f64, f64)> = (0..20)
        .flat_map(|k| {
            (0..20).map(move |i| {
                (
                    i as f64 + 0.5 * (k % 2) as f64,
                    0.5 + k as f64 * 3f64.sqrt() / 2.0,
                )
            })
        })
        .collect();
    let p = particles(&hex);
    let st = store_of(&scene(l, vec![]), &p, &[], 2, 0.25);
    let (_, s) = compute_profiles(&st, &[], &ctx(l, p.len()), &set).unwrap();
    assert!(s.crystallized && (s.bulk["psi6"].0 - 1.0).abs() < TOL);
}

/// The averaging window's verdict: the transient's rule, plus the 2 % drift floor
/// (`AVERAGE_DRIFT_FLOOR`, justified in src/measure/profile/window.rs). A quiet series drifting by 1 %
/// half to half is rejected by the 3σ rule but accepted for averaging; one drifting by 4 % (ke,
/// while vx_mean is flat) is rejected by both; stationary noise passes the strict rule itself.
#[test]
fn averaging_verdict_accepts_small_drifts_only() {
    use granstudy::measure::profile::{averaging_verdict, AVERAGE_DRIFT_FLOOR};
    assert_eq!(AVERAGE_DRIFT_FLOOR, 0.02);
    let mut r = Lcg(7);
    let noise: Vec<f64> = (0..4000).map(|_| r.next() - 0.5).collect();
    // Linear ramp of total 2·d over the window: the half means differ by d (relative).
    let ramp = |d: f64| {
        series(4000, 0.05, |t, k| {
            (100.0 * (1.0 + 2.0 * d * t / 200.0 + 0.002 * noise[k]), 10.0)
        })
    };
    let small = ramp(0.01);
    assert!(
        !steadiness(&small).steady,
        "the strict rule must reject a quiet 1 % drift"
    );
    let v = averaging_verdict(&small);
    assert!(
        v.steady && v.detail.contains("accepted for averaging"),
        "{}",
        v.detail
    );
    let large = averaging_verdict(&ramp(0.04));
    assert!(!large.steady, "{}", large.detail);
    let flat = series(4000, 0.05, |_, k| (100.0 * (1.0 + 0.05 * noise[k]), 10.0));
    let v = averaging_verdict(&flat);
    assert!(
        v.steady && !v.detail.contains("accepted for averaging"),
        "{}",
        v.detail
    );
}
