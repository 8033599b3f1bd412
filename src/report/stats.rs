//! Small statistics helpers for the invariant checks: weighted means and straight-line fits.
//! Every function returns `None` instead of a NaN when the data cannot determine the answer.

/// A straight-line fit y = a + b x with 1σ errors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineFit {
    pub a: f64,
    pub b: f64,
    pub sa: f64,
    pub sb: f64,
    /// χ² per degree of freedom (NaN-free: 0 when dof = 0); unweighted, the residual variance.
    pub chi2_dof: f64,
    pub n: usize,
    /// Weighted by the points' errors (else every point counts alike).
    pub weighted: bool,
}

impl LineFit {
    /// The fit's goodness as printed: "χ²/dof 1.23"; "χ²/dof none (2 points, …)" where the line
    /// passes through every point; for an unweighted fit (some point without an error) the
    /// residual variance, which is no χ².
    pub fn chi2_text(&self) -> String {
        if self.n <= 2 {
            format!("χ²/dof none ({} points, no degree of freedom)", self.n)
        } else if self.weighted {
            format!("χ²/dof {}", super::format::g(self.chi2_dof))
        } else {
            format!(
                "unweighted (a point lacks an error): residual variance {}",
                super::format::g(self.chi2_dof)
            )
        }
    }

    /// "; errors scaled by √(χ²/dof) = 7.66" where [`line_fit`] widened them (χ²/dof > 1: the
    /// points scatter more than their error bars), so a reader does not scale them again.
    pub fn scale_note(&self) -> String {
        if self.weighted && self.chi2_dof > 1.0 {
            format!(
                "; errors scaled by √(χ²/dof) = {:.3}, the scatter exceeding the error bars",
                self.chi2_dof.sqrt()
            )
        } else {
            String::new()
        }
    }
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Weighted line fit y = a + b x of points (x, y, σ_y, σ_x) with the x errors carried by
/// effective variance (Orear 1982): σ² = σ_y² + (dy/dx · σ_x)², dy/dx = `slope(b)` at the previous
/// iteration's slope (b = 0 first, 3 iterations), each σ floored at `floor`.
pub fn line_fit_xy(
    pts: &[(f64, f64, f64, f64)],
    slope: impl Fn(f64) -> f64,
    floor: f64,
) -> Option<LineFit> {
    let x: Vec<f64> = pts.iter().map(|p| p.0).collect();
    let y: Vec<f64> = pts.iter().map(|p| p.1).collect();
    let mut b = 0.0;
    let mut fit = None;
    for _ in 0..3 {
        let s: Vec<f64> = pts
            .iter()
            .map(|p| (p.2 * p.2 + (slope(b) * p.3).powi(2)).sqrt().max(floor))
            .collect();
        fit = line_fit(&x, &y, Some(&s));
        if let Some(f) = fit {
            b = f.b;
        }
    }
    fit
}

/// Weighted least-squares line through (x, y ± s). Points with a non-finite coordinate are
/// skipped; zero or missing errors fall back to an unweighted fit. The parameter errors are scaled
/// by √(χ²/dof) when that exceeds 1 (the scatter, not the error bars, then sets the uncertainty),
/// the conservative choice for bins whose errors are correlated or underestimated.
pub fn line_fit(x: &[f64], y: &[f64], s: Option<&[f64]>) -> Option<LineFit> {
    let mut pts = Vec::new();
    for i in 0..x.len().min(y.len()) {
        let si = s.and_then(|s| s.get(i).copied()).unwrap_or(f64::NAN);
        if x[i].is_finite() && y[i].is_finite() {
            pts.push((x[i], y[i], si));
        }
    }
    let weighted = !pts.is_empty() && pts.iter().all(|p| p.2.is_finite() && p.2 > 0.0);
    let n = pts.len();
    if n < 2 {
        return None;
    }
    let w = |p: &(f64, f64, f64)| if weighted { 1.0 / (p.2 * p.2) } else { 1.0 };
    let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for p in &pts {
        sw += w(p);
        sx += w(p) * p.0;
        sy += w(p) * p.1;
    }
    let (xm, ym) = (sx / sw, sy / sw);
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for p in &pts {
        sxx += w(p) * (p.0 - xm) * (p.0 - xm);
        sxy += w(p) * (p.0 - xm) * (p.1 - ym);
    }
    if sxx <= 0.0 || !sxx.is_finite() {
        return None;
    }
    let b = sxy / sxx;
    let a = ym - b * xm;
    let dof = n.saturating_sub(2);
    let chi2: f64 = pts.iter().map(|p| w(p) * (p.1 - a - b * p.0).powi(2)).sum();
    let chi2_dof = if dof > 0 { chi2 / dof as f64 } else { 0.0 };
    // Unweighted: the residual variance sets the scale; weighted: the error bars, inflated if χ²/dof > 1.
    let scale = if weighted {
        chi2_dof.max(1.0)
    } else {
        chi2_dof
    };
    let mut sb = (scale / sxx).sqrt();
    let mut sa = (scale * (1.0 / sw + xm * xm / sxx)).sqrt();
    if !weighted && dof == 0 {
        sb = f64::INFINITY;
        sa = f64::INFINITY;
    }
    let out = LineFit {
        a,
        b,
        sa,
        sb,
        chi2_dof,
        n,
        weighted,
    };
    finite(&[a, b]).then_some(out)
}

/// Inverse-variance weighted mean and its error (unweighted mean and standard error if any error
/// is missing or zero). `None` for no finite point.
pub fn weighted_mean(v: &[f64], s: Option<&[f64]>) -> Option<(f64, f64)> {
    let mut pts = Vec::new();
    for (i, &x) in v.iter().enumerate() {
        if x.is_finite() {
            pts.push((x, s.and_then(|s| s.get(i).copied()).unwrap_or(f64::NAN)));
        }
    }
    if pts.is_empty() {
        return None;
    }
    if pts.iter().all(|p| p.1.is_finite() && p.1 > 0.0) {
        let sw: f64 = pts.iter().map(|p| 1.0 / (p.1 * p.1)).sum();
        let m = pts.iter().map(|p| p.0 / (p.1 * p.1)).sum::<f64>() / sw;
        return Some((m, (1.0 / sw).sqrt()));
    }
    let n = pts.len() as f64;
    let m = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let e = if pts.len() > 1 {
        (pts.iter().map(|p| (p.0 - m).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt()
    } else {
        f64::INFINITY
    };
    Some((m, e))
}

/// Plain mean of the finite entries.
pub fn mean(v: &[f64]) -> Option<f64> {
    let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    (!f.is_empty()).then(|| f.iter().sum::<f64>() / f.len() as f64)
}

/// Plain mean of (value, error) pairs with finite values, and its error √(Σe²)/n (independent
/// errors): the centroid of a set of runs, each run counting once whatever its error, as a
/// "mean bulk state" of runs at different θ must (an error-weighted mean leans to the runs with
/// small errors, i.e. one θ).
pub fn centroid(v: &[(f64, f64)]) -> Option<(f64, f64)> {
    let f: Vec<(f64, f64)> = v.iter().copied().filter(|x| x.0.is_finite()).collect();
    let n = f.len() as f64;
    (!f.is_empty()).then(|| {
        (
            f.iter().map(|x| x.0).sum::<f64>() / n,
            f.iter().map(|x| x.1 * x.1).sum::<f64>().sqrt() / n,
        )
    })
}

/// Root mean square of the finite entries.
pub fn rms(v: &[f64]) -> Option<f64> {
    let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    (!f.is_empty()).then(|| (f.iter().map(|x| x * x).sum::<f64>() / f.len() as f64).sqrt())
}

/// Central-difference derivative dy/dx on a (possibly non-uniform) grid; one-sided at the ends.
pub fn derivative(x: &[f64], y: &[f64]) -> Vec<f64> {
    let n = x.len().min(y.len());
    (0..n)
        .map(|i| {
            if n < 2 {
                return f64::NAN;
            }
            let (l, r) = if i == 0 {
                (0, 1)
            } else if i == n - 1 {
                (n - 2, n - 1)
            } else {
                (i - 1, i + 1)
            };
            (y[r] - y[l]) / (x[r] - x[l])
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_fit_recovers_exact_line() {
        let x = [0.0, 1.0, 2.0, 3.0];
        let y: Vec<f64> = x.iter().map(|x| 1.0 + 2.0 * x).collect();
        let f = line_fit(&x, &y, Some(&[0.1; 4])).unwrap();
        assert!((f.a - 1.0).abs() < 1e-12 && (f.b - 2.0).abs() < 1e-12);
        // σ_b = σ/√Σ(x−x̄)² = 0.1/√5 for exact data (χ² = 0, no inflation).
        assert!((f.sb - 0.1 / 5f64.sqrt()).abs() < 1e-12);
        assert!(line_fit(&[1.0, 1.0], &[0.0, 1.0], None).is_none());
    }

    #[test]
    fn weighted_mean_and_derivative() {
        let (m, e) = weighted_mean(&[1.0, 3.0], Some(&[1.0, 1.0])).unwrap();
        assert!((m - 2.0).abs() < 1e-15 && (e - 0.5f64.sqrt()).abs() < 1e-15);
        assert!(weighted_mean(&[f64::NAN], None).is_none());
        let d = derivative(&[0.0, 1.0, 2.0], &[0.0, 1.0, 4.0]);
        assert_eq!(d, vec![1.0, 2.0, 3.0]);
    }
}
