//! Replicas: independent realisations of one study point (manifest `run.replicas`), their
//! aggregation with calibrated errors, and the calibration of the within-run errors against the
//! scatter between replicas.
//!
//! For a quantity measured in R replicas with values x_r and within-run errors e_r:
//! * mean m = Σ x_r / R;
//! * between-replica standard error s_b = sd(x)/√R (sd with R − 1 degrees of freedom);
//! * within-run error of the mean s_w = √(Σ e_r²)/R;
//! * calibrated error = max(s_b, s_w). Why the maximum: with R = 2–5, s_b is itself uncertain by
//!   1/√(2(R−1)) (50–70 % at R = 2–3), so it must not shrink the error below what each run
//!   measured; and where the within-run errors miss slow modes, s_b catches it.
//!
//! Calibration: for every pair (a, b) of replicas of a point, z = (x_a − x_b)/√(e_a² + e_b²).
//! With honest within-run errors z has unit spread; the report states the RMS of z per quantity
//! and the number of pairs (pairs sharing a replica are correlated, so the RMS's own uncertainty
//! is larger than 1/√(2 n_pairs) when R > 2).
use super::{RunResult, StudyResults};
use crate::table::{Column, Table};
use std::collections::BTreeMap;

/// Coordinate of the replica number in `RunResult::coords` and its column in the Parquet files.
pub const REPLICA_COORD: &str = "run.replica";
/// Column marking per-replica rows ("replica") and aggregated rows ("mean").
pub const KIND_COLUMN: &str = "kind";
/// The replicas a row stands for: 1 on a replica's own rows, on a mean row the replicas holding
/// the bin (a replica whose layer is thinner has fewer bins), so a mean is never read without
/// its count.
pub const N_REPLICAS_COLUMN: &str = "n_replicas";
/// `replica` value of the aggregated rows.
pub const MEAN_REPLICA: i64 = -1;

/// The bulk quantities whose replica calibration the report states: (summary key, label).
pub const CALIBRATED: &[(&str, &str)] = &[
    ("nu", "ν"),
    ("T_over_gdot2", "T/γ̇²"),
    ("S_over_N", "S/N"),
    ("T_rot_over_T", "T̃/T"),
    ("dq_over_Sgdot", "∂q/(Sγ̇)"),
    ("vx", "v_x (bulk mean)"),
    ("energy_residual_over_Sgdot", "energy residual/(Sγ̇)"),
];

/// Replica number of a run (None: the study has no replicas).
pub fn replica_of(run: &RunResult) -> Option<i64> {
    run.coords
        .iter()
        .find(|(p, _)| p == REPLICA_COORD)
        .and_then(|(_, v)| v.parse().ok())
}

/// The point a run belongs to: its coordinates without the replica number.
pub fn point_id(run: &RunResult) -> String {
    run.coords
        .iter()
        .filter(|(p, _)| p != REPLICA_COORD)
        .map(|(p, v)| format!("{p}={v}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Runs grouped by point, in first-appearance order.
pub fn groups(runs: &[RunResult]) -> Vec<Vec<&RunResult>> {
    let mut out: Vec<(String, Vec<&RunResult>)> = Vec::new();
    for r in runs {
        let id = point_id(r);
        match out.iter_mut().find(|g| g.0 == id) {
            Some(g) => g.1.push(r),
            None => out.push((id, vec![r])),
        }
    }
    out.into_iter().map(|g| g.1).collect()
}

/// Whether any run of the study is a replica (the study sets `run.replicas` > 1).
pub fn has_replicas(runs: &[RunResult]) -> bool {
    runs.iter().any(|r| replica_of(r).is_some())
}

/// How many points of `runs` get errors calibrated by their replicas (≥ 2 usable replicas,
/// [`aggregate`]), out of the points whose errors the claims use (≥ 1 usable run).
pub fn calibrated_points(runs: &[RunResult]) -> (usize, usize) {
    let used = usable_counts(runs);
    (used.iter().filter(|&&n| n >= 2).count(), used.len())
}

/// Usable replicas per point, for the points with at least one.
fn usable_counts(runs: &[RunResult]) -> Vec<usize> {
    groups(runs)
        .iter()
        .map(|g| g.iter().filter(|r| usable(r)).count())
        .filter(|&n| n > 0)
        .collect()
}

/// Which errors the claims show: calibrated by replicas (the larger of the between- and
/// within-replica errors), within-run only, or a mix; `None` without a result (nothing shown).
pub fn error_kind(study: &StudyResults) -> Option<String> {
    if study.no_result() {
        return None;
    }
    // How many usable replicas calibrate a point: with 2, the between-replica error of one
    // point is itself uncertain by ~70 %, which the reader must know (review of session 17).
    let counts: Vec<usize> = usable_counts(&study.runs)
        .into_iter()
        .filter(|&n| n >= 2)
        .collect();
    let by = match (counts.iter().min(), counts.iter().max()) {
        (Some(a), Some(b)) if a == b => format!("{a} replicas"),
        (Some(a), Some(b)) => format!("{a}–{b} replicas"),
        _ => String::new(),
    };
    Some(match calibrated_points(&study.runs) {
        (0, _) => "within-run errors, not calibrated by replicas".into(),
        (n, m) if n == m => format!("calibrated by {by} per point"),
        (n, m) => format!("calibrated by {by} at {n} of {m} points, within-run elsewhere"),
    })
}

/// A quantity combined over replicas.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Combined {
    pub mean: f64,
    /// Between-replica standard error (NaN for fewer than 2 finite values).
    pub between: f64,
    /// Within-run error of the mean, √(Σ e²)/R.
    pub within: f64,
    /// Number of finite values.
    pub n: usize,
}

impl Combined {
    /// The calibrated error: max(between, within) (the one that exists when the other is NaN).
    pub fn calibrated(&self) -> f64 {
        match (self.between.is_finite(), self.within.is_finite()) {
            (true, true) => self.between.max(self.within),
            (true, false) => self.between,
            (false, _) => self.within,
        }
    }
    /// between / within (NaN when either is missing).
    pub fn ratio(&self) -> f64 {
        self.between / self.within
    }
}

/// Combine (value, within-run error) pairs; non-finite values are left out.
pub fn combine(vals: &[(f64, f64)]) -> Combined {
    let v: Vec<(f64, f64)> = vals.iter().copied().filter(|p| p.0.is_finite()).collect();
    let n = v.len();
    if n == 0 {
        return Combined {
            mean: f64::NAN,
            between: f64::NAN,
            within: f64::NAN,
            n,
        };
    }
    let nf = n as f64;
    let mean = v.iter().map(|p| p.0).sum::<f64>() / nf;
    let between = if n >= 2 {
        (v.iter().map(|p| (p.0 - mean).powi(2)).sum::<f64>() / (nf - 1.0) / nf).sqrt()
    } else {
        f64::NAN
    };
    let within = (v.iter().map(|p| p.1 * p.1).sum::<f64>()).sqrt() / nf;
    Combined {
        mean,
        between,
        within,
        n,
    }
}

/// Pairwise z-scores (x_a − x_b)/√(e_a² + e_b²) between the replicas of one point.
pub fn pair_z(vals: &[(f64, f64)]) -> Vec<f64> {
    pairs(vals).into_iter().map(|(_, _, z)| z).collect()
}

/// [`pair_z`] with the indices (a, b) of each pair: pairs with a non-finite value or error sum
/// are left out.
fn pairs(vals: &[(f64, f64)]) -> Vec<(usize, usize, f64)> {
    let mut out = Vec::new();
    for a in 0..vals.len() {
        for b in a + 1..vals.len() {
            let (xa, ea) = vals[a];
            let (xb, eb) = vals[b];
            let s = (ea * ea + eb * eb).sqrt();
            if xa.is_finite() && xb.is_finite() && s > 0.0 && s.is_finite() {
                out.push((a, b, (xa - xb) / s));
            }
        }
    }
    out
}

/// E[z²] of one pair when both within-run errors are unbiased: each e² is a jackknife estimate
/// from n groups, a χ² variable with n − 1 degrees of freedom, so z follows Student's t with the
/// Welch–Satterthwaite dof ν = (e_a² + e_b²)² / (e_a⁴/(n_a − 1) + e_b⁴/(n_b − 1)) and
/// E[z²] = ν/(ν − 2) (Welch, Biometrika 34, 28 (1947)); infinite for ν ≤ 2. Two runs of 5 groups
/// with equal errors: ν = 8, E[z²] = 4/3, RMS 1.15.
pub fn honest_z2(ea: f64, na: usize, eb: f64, nb: usize) -> f64 {
    let (va, vb) = (ea * ea, eb * eb);
    let dof = |n: usize| n.saturating_sub(1) as f64;
    let den = va * va / dof(na) + vb * vb / dof(nb);
    let nu = (va + vb).powi(2) / den;
    if nu > 2.0 {
        nu / (nu - 2.0)
    } else {
        f64::INFINITY
    }
}

/// Calibration of one quantity over the study: RMS of the pairwise z-scores and their number.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    pub key: String,
    pub label: String,
    pub n_pairs: usize,
    /// Independent degrees of freedom behind the pairs: Σ over points of (R_p − 1), R_p the
    /// point's replicas with a value. The R(R − 1)/2 pairs of one point carry only R − 1: for
    /// equal errors e, the mean of z² over them is exactly s²/e², s² the sample variance of the
    /// R values, a χ²/(R − 1) variable.
    pub dof: usize,
    pub z_rms: f64,
    /// RMS of z that honest (unbiased) within-run errors would give, over the same pairs:
    /// √(mean of [`honest_z2`]); above 1 because each error is estimated from few blocks.
    pub z_rms_honest: f64,
    /// Median over points of between/within (the ratio of the two errors of a point's mean).
    pub median_ratio: f64,
    /// Replicas of the points that have more than one, and how many of them are usable (steady
    /// and fluid): why there are no pairs, when there are none.
    pub replicas: usize,
    pub usable: usize,
}

impl Calibration {
    /// Relative uncertainty of `z_rms`: 1/√(2 dof) (the RMS of a χ²_dof/dof variable's square
    /// root for honest errors; from `dof`, not from the correlated pairs).
    pub fn rel_uncertainty(&self) -> f64 {
        1.0 / (2.0 * self.dof as f64).sqrt()
    }

    /// The verdict on the band [0.7, 1.4]: decided only with ≥ 3 degrees of freedom, and outside
    /// the band only when RMS·(1 ± u) lies wholly outside it.
    pub fn verdict(&self) -> String {
        let u = self.rel_uncertainty();
        if self.n_pairs == 0 {
            match (self.replicas, self.usable) {
                (0, _) => "no pairs: no point has 2 replicas".to_string(),
                (r, u) => format!(
                    "no pairs: {u} of {r} replicas usable (steady and fluid); no point has two with a value"
                ),
            }
        } else if self.dof < 3 {
            format!(
                "undecided: {} independent pair(s) (RMS z ± {:.0} %)",
                self.dof,
                100.0 * u
            )
        } else if self.z_rms * (1.0 - u) > 1.4 {
            format!("within-run errors too small (± {:.0} %)", 100.0 * u)
        } else if self.z_rms * (1.0 + u) < 0.7 {
            format!("within-run errors too large (± {:.0} %)", 100.0 * u)
        } else if (0.7..=1.4).contains(&self.z_rms) {
            format!("calibrated (± {:.0} %)", 100.0 * u)
        } else {
            format!("undecided (± {:.0} %)", 100.0 * u)
        }
    }
}

/// Per-point combination of one quantity (for the report's table and summary.json).
#[derive(Debug, Clone, PartialEq)]
pub struct PointQuantity {
    pub point: String,
    pub key: String,
    pub combined: Combined,
}

fn bulk_pair(r: &RunResult, key: &str) -> (f64, f64) {
    r.summary
        .bulk
        .get(key)
        .copied()
        .unwrap_or((f64::NAN, f64::NAN))
}

/// Only replicas whose run is usable (steady or slowly drifting, not crystallised) calibrate.
fn usable(r: &RunResult) -> bool {
    super::data::RunView::new(r).usable()
}

/// Pairwise z-scores of the profile v_x(y) over the bins that are bulk in both replicas, each with
/// its [`honest_z2`].
fn profile_pair_z(a: &RunResult, b: &RunResult) -> Vec<(f64, f64)> {
    let (va, vb) = (super::data::RunView::new(a), super::data::RunView::new(b));
    let (Some(xa), Some(ea), Some(xb), Some(eb)) =
        (va.col("vx"), va.err("vx"), vb.col("vx"), vb.err("vx"))
    else {
        return Vec::new();
    };
    let (ra, rb) = (va.regions(), vb.regions());
    let n = xa.len().min(xb.len()).min(ra.len()).min(rb.len());
    (0..n)
        .filter(|&i| ra[i] == "bulk" && rb[i] == "bulk")
        .flat_map(|i| {
            let h = honest_z2(ea[i], a.summary.n_blocks, eb[i], b.summary.n_blocks);
            pair_z(&[(xa[i], ea[i]), (xb[i], eb[i])])
                .into_iter()
                .map(move |z| (z, h))
        })
        .collect()
}

/// √(mean of v): the RMS that expected squares v imply (NaN when empty).
fn mean_sqrt(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        (v.iter().sum::<f64>() / v.len() as f64).sqrt()
    }
}

fn rms(z: &[f64]) -> f64 {
    if z.is_empty() {
        f64::NAN
    } else {
        (z.iter().map(|x| x * x).sum::<f64>() / z.len() as f64).sqrt()
    }
}

/// Calibration table over every point with ≥ 2 usable replicas: the bulk means of
/// [`CALIBRATED`], then the profile v_x(y) bin by bin over the common bulk bins (`vx_profile`;
/// neighbouring bins are correlated, so its pairs are not independent either).
pub fn calibration(study: &StudyResults) -> Vec<Calibration> {
    let gs = groups(&study.runs);
    let replicated = gs.iter().filter(|g| g.len() > 1);
    let replicas: usize = replicated.clone().map(|g| g.len()).sum();
    let usable_n: usize = replicated
        .map(|g| g.iter().filter(|r| usable(r)).count())
        .sum();
    let mut zp = Vec::new();
    let mut dof_p = 0;
    for g in &gs {
        let us: Vec<&&RunResult> = g.iter().filter(|r| usable(r)).collect();
        // Bin by bin, R − 1 per bin: an upper bound (neighbouring bins are correlated).
        let mut first = 0;
        for a in 0..us.len() {
            for b in a + 1..us.len() {
                let z = profile_pair_z(us[a], us[b]);
                if a == 0 {
                    first += z.len();
                }
                zp.extend(z);
            }
        }
        dof_p += first;
    }
    let (zs, hs): (Vec<f64>, Vec<f64>) = zp.into_iter().unzip();
    let profile_row = Calibration {
        key: "vx_profile".into(),
        label: "v_x(y), bulk bins".into(),
        n_pairs: zs.len(),
        dof: dof_p,
        z_rms: rms(&zs),
        z_rms_honest: mean_sqrt(&hs),
        median_ratio: f64::NAN,
        replicas,
        usable: usable_n,
    };
    let mut rows: Vec<Calibration> = CALIBRATED
        .iter()
        .map(|(key, label)| {
            let mut z = Vec::new();
            let mut honest = Vec::new();
            let mut dof = 0;
            let mut ratios = Vec::new();
            for g in &gs {
                let us: Vec<&&RunResult> = g.iter().filter(|r| usable(r)).collect();
                let vals: Vec<(f64, f64)> = us.iter().map(|r| bulk_pair(r, key)).collect();
                if vals.len() < 2 {
                    continue;
                }
                // R − 1 of the replicas with a finite value and error (those the pairs use).
                let with = vals
                    .iter()
                    .filter(|(x, e)| x.is_finite() && e.is_finite())
                    .count();
                dof += with.saturating_sub(1);
                for (a, b, zab) in pairs(&vals) {
                    z.push(zab);
                    let (na, nb) = (us[a].summary.n_blocks, us[b].summary.n_blocks);
                    honest.push(honest_z2(vals[a].1, na, vals[b].1, nb));
                }
                let c = combine(&vals);
                if c.ratio().is_finite() {
                    ratios.push(c.ratio());
                }
            }
            let z_rms = rms(&z);
            ratios.sort_by(|a, b| a.total_cmp(b));
            let median_ratio = median_sorted(&ratios);
            Calibration {
                key: key.to_string(),
                label: label.to_string(),
                n_pairs: z.len(),
                dof,
                z_rms,
                z_rms_honest: mean_sqrt(&honest),
                median_ratio,
                replicas,
                usable: usable_n,
            }
        })
        .collect();
    rows.push(profile_row);
    rows
}

/// Per point with ≥ 2 usable replicas: every calibrated quantity combined.
pub fn point_quantities(study: &StudyResults) -> Vec<PointQuantity> {
    let mut out = Vec::new();
    for g in groups(&study.runs) {
        let us: Vec<&&RunResult> = g.iter().filter(|r| usable(r)).collect();
        if us.len() < 2 {
            continue;
        }
        let point = super::data::RunView::new(us[0]).label();
        for (key, _) in CALIBRATED {
            let vals: Vec<(f64, f64)> = us.iter().map(|r| bulk_pair(r, key)).collect();
            out.push(PointQuantity {
                point: point.clone(),
                key: key.to_string(),
                combined: combine(&vals),
            });
        }
    }
    out
}

/// The study as the fits see it: the usable replicas of each point merged into one run whose
/// bulk means and profile carry the calibrated errors. Points without replicas (or with fewer
/// than 2 usable ones) pass unchanged (their first usable replica, else the first).
pub fn aggregate(study: &StudyResults) -> StudyResults {
    if !has_replicas(&study.runs) {
        return study.clone();
    }
    let mut runs = Vec::new();
    for g in groups(&study.runs) {
        let us: Vec<&RunResult> = g.iter().copied().filter(|r| usable(r)).collect();
        if us.len() < 2 {
            let r = us.first().copied().unwrap_or(g[0]);
            runs.push(r.clone());
            continue;
        }
        let mut m = us[0].clone();
        m.coords.retain(|(p, _)| p != REPLICA_COORD);
        let keys: std::collections::BTreeSet<&String> =
            us.iter().flat_map(|r| r.summary.bulk.keys()).collect();
        let mut bulk = BTreeMap::new();
        for k in keys {
            let vals: Vec<(f64, f64)> = us.iter().map(|r| bulk_pair(r, k)).collect();
            let c = combine(&vals);
            bulk.insert(k.clone(), (c.mean, c.calibrated()));
        }
        m.summary.bulk = bulk;
        let sv: Vec<(f64, f64)> = us
            .iter()
            .map(|r| (r.summary.surface, r.summary.surface_err))
            .collect();
        let c = combine(&sv);
        m.summary.surface = c.mean;
        m.summary.surface_err = c.calibrated();
        let tables: Vec<&Table> = us.iter().map(|r| &r.profile).collect();
        if let Some(t) = mean_table(&tables) {
            m.profile = t;
        }
        m.key = us
            .iter()
            .map(|r| r.key.as_str())
            .collect::<Vec<_>>()
            .join("+");
        m.wall_s = us.iter().map(|r| r.wall_s).sum();
        m.particle_steps = us.iter().map(|r| r.particle_steps).sum();
        runs.push(m);
    }
    StudyResults {
        runs,
        ..study.clone()
    }
}

/// Per-bin mean of profile tables of the replicas of one point (same columns, bins aligned by
/// index, i.e. by y = (b + ½) Δy): each `X` with an `X_err` column becomes the mean over the
/// replicas with a finite value and `X_err` the calibrated error ([`Combined::calibrated`]);
/// other f64 columns the mean, `y` and text/integer columns are taken from the first replica
/// holding the bin; `replica` is [`MEAN_REPLICA`], `kind` "mean", `n_replicas` the replicas
/// holding the bin, `key` the replicas' keys joined by "+". None if the tables' columns differ or their y disagree.
pub fn mean_table(tables: &[&Table]) -> Option<Table> {
    let first = tables.first()?;
    if tables.iter().any(|t| t.names() != first.names()) {
        return None;
    }
    let n = tables.iter().map(|t| t.n_rows()).max()?;
    let ys: Vec<&[f64]> = tables.iter().filter_map(|t| t.f64("y")).collect();
    for y in &ys {
        for (b, v) in y.iter().enumerate() {
            let y0 = ys.iter().find_map(|z| z.get(b)).copied().unwrap_or(*v);
            if (v - y0).abs() > 1e-9 * y0.abs().max(1.0) {
                return None;
            }
        }
    }
    // The first table that has bin b.
    let owner = |b: usize| tables.iter().find(|t| t.n_rows() > b).copied();
    let names: Vec<String> = first.names().to_vec();
    let mut out = Table::new();
    out.metadata = first.metadata.clone();
    for name in &names {
        let col = match first.get(name)? {
            Column::I64(_) if name == "replica" => Column::I64(vec![MEAN_REPLICA; n]),
            Column::I64(_) if name == N_REPLICAS_COLUMN => Column::I64(
                (0..n)
                    .map(|b| tables.iter().filter(|t| t.n_rows() > b).count() as i64)
                    .collect(),
            ),
            Column::I64(_) => Column::I64(
                (0..n)
                    .map(|b| owner(b).and_then(|t| t.i64(name)).map_or(0, |c| c[b]))
                    .collect(),
            ),
            Column::Str(_) if name == KIND_COLUMN => Column::Str(vec!["mean".into(); n]),
            Column::Str(_) if name == "key" => {
                let keys: Vec<String> = tables
                    .iter()
                    .filter_map(|t| t.str("key").and_then(|k| k.first().cloned()))
                    .collect();
                Column::Str(vec![keys.join("+"); n])
            }
            Column::Str(_) => Column::Str(
                (0..n)
                    .map(|b| {
                        owner(b)
                            .and_then(|t| t.str(name))
                            .map_or(String::new(), |c| c[b].clone())
                    })
                    .collect(),
            ),
            Column::F64(_) if name == "y" => Column::F64(
                (0..n)
                    .map(|b| owner(b).and_then(|t| t.f64("y")).map_or(f64::NAN, |c| c[b]))
                    .collect(),
            ),
            Column::F64(_) => {
                let (base, is_err) = match name.strip_suffix("_err") {
                    Some(b) if first.f64(b).is_some() => (b, true),
                    _ => (name.as_str(), false),
                };
                let has_err = first.f64(&format!("{base}_err")).is_some();
                Column::F64(
                    (0..n)
                        .map(|b| {
                            let vals: Vec<(f64, f64)> = tables
                                .iter()
                                .filter(|t| t.n_rows() > b)
                                .map(|t| {
                                    let v = t.f64(base).map_or(f64::NAN, |c| c[b]);
                                    let e = if has_err {
                                        t.f64(&format!("{base}_err")).map_or(f64::NAN, |c| c[b])
                                    } else {
                                        f64::NAN
                                    };
                                    (v, e)
                                })
                                .collect();
                            let c = combine(&vals);
                            if is_err {
                                c.calibrated()
                            } else {
                                c.mean
                            }
                        })
                        .collect(),
                )
            }
        };
        out.push(name.clone(), col).ok()?;
    }
    Some(out)
}

/// The study's `profiles.parquet` tables: without replicas, the runs' profiles unchanged; with
/// replicas, every run's profile with a `kind` = "replica" column in front, followed, per point
/// with ≥ 2 replicas, by its aggregated rows ([`mean_table`] over all its replicas, usable or
/// not: the file keeps the data, the report decides what to fit).
pub fn profile_tables(runs: &[RunResult]) -> Vec<Table> {
    if !has_replicas(runs) {
        return runs.iter().map(|r| r.profile.clone()).collect();
    }
    let kinded = |r: &RunResult| {
        r.profile
            .with_constant_columns(&[
                (KIND_COLUMN, Column::Str(vec!["replica".into()])),
                (N_REPLICAS_COLUMN, Column::I64(vec![1])),
            ])
            .unwrap_or_else(|_| r.profile.clone())
    };
    let mut out: Vec<Table> = runs.iter().map(kinded).collect();
    for g in groups(runs) {
        if g.len() < 2 {
            continue;
        }
        let ts: Vec<Table> = g.iter().map(|r| kinded(r)).collect();
        let refs: Vec<&Table> = ts.iter().collect();
        if let Some(t) = mean_table(&refs) {
            out.push(t);
        }
    }
    out
}

/// Median of values sorted ascending (NaN when empty).
pub(crate) fn median_sorted(v: &[f64]) -> f64 {
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairs_of_one_point_carry_r_minus_one_degrees_of_freedom() {
        // Equal errors e: mean over the R(R − 1)/2 pairs of z² = Σ(x_a − x_b)²/(2e²) /
        // (R(R − 1)/2) = s²/e², s² the sample variance (R − 1 in the denominator): an exact
        // identity, so the pairs hold no more information than R − 1 degrees of freedom.
        let xs = [0.7431, 0.7452, 0.7449, 0.7460, 0.7438, 0.7445];
        let e = 4e-4;
        let vals: Vec<(f64, f64)> = xs.iter().map(|&x| (x, e)).collect();
        let z = pair_z(&vals);
        assert_eq!(z.len(), 15);
        let mean_z2 = z.iter().map(|v| v * v).sum::<f64>() / z.len() as f64;
        let m = xs.iter().sum::<f64>() / 6.0;
        let s2 = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 5.0;
        assert!(
            (mean_z2 - s2 / (e * e)).abs() < 1e-9 * mean_z2,
            "{mean_z2} {}",
            s2 / (e * e)
        );
    }

    #[test]
    fn honest_pair_z_follows_student_t() {
        // Equal errors, 5 groups each: ν = (2v)²/(2v²/4) = 8, E[z²] = 8/6.
        assert!((honest_z2(1e-3, 5, 1e-3, 5) - 4.0 / 3.0).abs() < 1e-12);
        // Many groups: the normal limit.
        assert!((honest_z2(1e-3, 100_001, 2e-3, 100_001) - 1.0).abs() < 1e-4);
        // One error dominating, from 3 groups: ν = 2, no finite second moment.
        assert!(honest_z2(1.0, 3, 1e-9, 3).is_infinite());
    }

    #[test]
    fn calibration_verdict_needs_three_degrees_of_freedom_and_the_whole_interval() {
        let c = |n_pairs, dof, z_rms| Calibration {
            key: "nu".into(),
            label: "ν".into(),
            n_pairs,
            dof,
            z_rms,
            z_rms_honest: f64::NAN,
            median_ratio: f64::NAN,
            replicas: 3,
            usable: 1,
        };
        // One pair inside the band decides nothing (was "calibrated" before 2026-12-23).
        assert!(c(1, 1, 1.0).verdict().starts_with("undecided"));
        // 15 pairs of 6 replicas: 5 degrees of freedom, u = 1/√10 = 32 %.
        assert_eq!(c(15, 5, 1.0).verdict(), "calibrated (± 32 %)");
        assert!(c(15, 5, 0.3)
            .verdict()
            .starts_with("within-run errors too large"));
        // 0.55·1.32 = 0.73 reaches the band: undecided, not "too large".
        assert!(c(15, 5, 0.55).verdict().starts_with("undecided"));
        assert!(c(15, 5, 2.5)
            .verdict()
            .starts_with("within-run errors too small"));
        // No pairs says why (probe of session 16: "no pairs" alone).
        assert_eq!(
            c(0, 0, f64::NAN).verdict(),
            "no pairs: 1 of 3 replicas usable (steady and fluid); no point has two with a value"
        );
    }

    #[test]
    fn combine_and_pairs() {
        let c = combine(&[(1.0, 0.1), (1.2, 0.1), (f64::NAN, 0.1)]);
        assert_eq!(c.n, 2);
        assert!((c.mean - 1.1).abs() < 1e-12);
        // sd = 0.1414, /√2 = 0.1; within = √0.02/2 = 0.0707.
        assert!((c.between - 0.1).abs() < 1e-12);
        assert!((c.within - 0.02f64.sqrt() / 2.0).abs() < 1e-12);
        assert_eq!(c.calibrated(), c.between);
        let z = pair_z(&[(1.0, 0.3), (1.5, 0.4)]);
        assert_eq!(z.len(), 1);
        assert!((z[0] + 1.0).abs() < 1e-12);
        assert_eq!(pair_z(&[(1.0, 0.1), (2.0, 0.1), (3.0, 0.1)]).len(), 3);
    }

    #[test]
    fn mean_table_of_two_replicas() {
        let mk = |v: &[f64], e: f64, rep: i64, key: &str| {
            let mut t = Table::new();
            t.push_i64("replica", vec![rep; v.len()]).unwrap();
            t.push_str("key", vec![key.into(); v.len()]).unwrap();
            t.push_str("kind", vec!["replica".into(); v.len()]).unwrap();
            t.push_i64("n_replicas", vec![1; v.len()]).unwrap();
            t.push_f64("y", (0..v.len()).map(|b| b as f64 + 0.5).collect())
                .unwrap();
            t.push_f64("nu", v.to_vec()).unwrap();
            t.push_f64("nu_err", vec![e; v.len()]).unwrap();
            t
        };
        let a = mk(&[0.7, 0.8, 0.9], 0.01, 0, "a");
        let b = mk(&[0.72, 0.8], 0.01, 1, "b");
        let m = mean_table(&[&a, &b]).unwrap();
        assert_eq!(m.n_rows(), 3);
        assert_eq!(m.i64("replica").unwrap(), &[-1, -1, -1]);
        assert_eq!(m.str("kind").unwrap()[0], "mean");
        assert_eq!(m.str("key").unwrap()[0], "a+b");
        // Bins 0 and 1 are held by both replicas, bin 2 by a alone.
        assert_eq!(m.i64("n_replicas").unwrap(), &[2, 2, 1]);
        let nu = m.f64("nu").unwrap();
        assert!((nu[0] - 0.71).abs() < 1e-12 && nu[2] == 0.9);
        let e = m.f64("nu_err").unwrap();
        // Bin 0: between = 0.01, within = √2·0.01/2 = 0.00707 → 0.01; bin 2: one replica → 0.01.
        assert!((e[0] - 0.01).abs() < 1e-12 && (e[2] - 0.01).abs() < 1e-12);
        let c = mk(&[0.7], 0.01, 2, "c");
        let mut c2 = c.clone();
        c2.push_f64("extra", vec![1.0]).unwrap();
        assert!(mean_table(&[&a, &c2]).is_none());
    }
}
