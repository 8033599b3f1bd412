//! A logarithmic axis whose labelled ticks always include values inside the range.
//!
//! Why not plotters' `log_scale()`: its key points start at the first whole decade inside the
//! range, so an axis from 4e9 to 2.2e10 (the convergence study's cost axis) is labelled only at
//! 1e10 and 2e10, and one inside a single decade may carry no label at all. Here the labelled
//! ticks are whole decades when the range spans several, else 1-2-5, 1-2-3-5 or 1…9 times a
//! decade, else evenly spaced "nice" values no finer than the tick labels print (two significant
//! digits), whichever first gives at least [`MIN_LABELS`].
use crate::report::format::log_tick;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use std::ops::Range;

/// Fewest labelled ticks an axis should show (when its pixel length allows them).
pub const MIN_LABELS: usize = 3;

/// A log-scaled f64 range (lo > 0, hi > lo).
#[derive(Debug, Clone, Copy)]
pub struct LogAxis {
    lo: f64,
    hi: f64,
}

impl LogAxis {
    /// The axis from `lo` to `hi`; an inverted range or a non-positive `lo` becomes the decade
    /// below `hi`, a non-positive `hi` 1–10 (the plot layer never asks for one: it drops values
    /// ≤ 0 first).
    pub fn new(lo: f64, hi: f64) -> Self {
        let hi = if hi.is_finite() && hi > 0.0 { hi } else { 10.0 };
        let lo = if lo.is_finite() && lo > 0.0 && lo < hi {
            lo
        } else {
            hi / 10.0
        };
        LogAxis { lo, hi }
    }
}

/// Labelled tick values of a log axis from `lo` to `hi` with at most `max` labels (max ≥ 1),
/// with no long unlabelled stretch at either end ([`fill_ends`]).
pub fn major_ticks(lo: f64, hi: f64, max: usize) -> Vec<f64> {
    let max = max.max(1);
    fill_ends(lo, hi, base_ticks(lo, hi, max), max)
}

/// Longest unlabelled stretch at either end of a log axis, as a share of its (log) length,
/// that [`fill_ends`] leaves when `max` allows: an axis from 0.4 to 1.4 labelled 0.4 … 0.9, 1
/// left its top quarter, where the data above 1 were, without a label.
pub const MAX_END_GAP: f64 = 0.2;
/// Closest two labels [`fill_ends`] adds may come, as a share of the axis's log length.
const MIN_SEP: f64 = 0.08;

/// `t` with evenly spaced nice values ([`linear_ticks`]) added at an end whose unlabelled
/// stretch exceeds [`MAX_END_GAP`], each far enough from its neighbour to print apart.
fn fill_ends(lo: f64, hi: f64, mut t: Vec<f64>, max: usize) -> Vec<f64> {
    let span = (hi / lo).log10();
    if t.is_empty() || !(span > 0.0) {
        return t;
    }
    let apart =
        |a: f64, b: f64| (b / a).log10().abs() >= MIN_SEP * span && log_tick(a) != log_tick(b);
    while t.len() < max {
        let last = t[t.len() - 1];
        if (hi / last).log10() <= MAX_END_GAP * span {
            break;
        }
        match linear_ticks(last, hi, 5)
            .into_iter()
            .find(|&v| v > last && apart(last, v))
        {
            Some(v) => t.push(v),
            None => break,
        }
    }
    while t.len() < max {
        let first = t[0];
        if (first / lo).log10() <= MAX_END_GAP * span {
            break;
        }
        match linear_ticks(lo, first, 5)
            .into_iter()
            .rev()
            .find(|&v| v < first && v >= lo && apart(v, first))
        {
            Some(v) => t.insert(0, v),
            None => break,
        }
    }
    t
}

/// The labelled ticks before [`fill_ends`]: decades, 1-2-5, 1-2-3-5 or 1…9 multiples, else even
/// nice steps, whichever first gives [`MIN_LABELS`].
fn base_ticks(lo: f64, hi: f64, max: usize) -> Vec<f64> {
    let mantissas: [&[f64]; 4] = [
        &[1.0],
        &[1.0, 2.0, 5.0],
        &[1.0, 2.0, 3.0, 5.0],
        &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0],
    ];
    let need = MIN_LABELS.min(max);
    let mut best: Vec<f64> = Vec::new();
    for m in mantissas {
        let mut t = decade_multiples(lo, hi, m);
        if t.len() > max {
            // Too many (many decades, or 1…9 over two): every k-th, k the smallest that fits.
            let k = t.len().div_ceil(max);
            t = t.into_iter().step_by(k).collect();
        }
        if t.len() > best.len() {
            best = t;
        }
        if best.len() >= need {
            return best;
        }
    }
    // Inside one decade with too few 1…9 multiples: evenly spaced nice values, as many as fit.
    {
        let lin = (1..=2 * max.min(5))
            .map(|n| linear_ticks(lo, hi, n))
            .filter(|t| t.len() <= max)
            .max_by_key(|t| t.len())
            .unwrap_or_default();
        if lin.len() > best.len() {
            return lin;
        }
    }
    best
}

/// Whether a log axis from `lo` to `hi` labels all its ticks as m·10^k ("1e-3", "2e10"): when
/// any of them needs it, so that one axis does not mix "0.001" with "1e-4".
pub fn sci_axis(lo: f64, hi: f64) -> bool {
    lo > 0.0
        && hi > lo
        && major_ticks(lo, hi, 10)
            .iter()
            .any(|v| log_tick(*v).contains('e'))
}

/// A log axis tick label: [`log_tick`], or with `sci` the mantissa (at most two significant
/// digits, as `log_tick` keeps) and the power of ten, "2.5e-4".
pub fn label(v: f64, sci: bool) -> String {
    if !(sci && v > 0.0 && v.is_finite()) {
        return log_tick(v);
    }
    let mut k = v.log10().floor() as i32;
    let mut m = (v / 10f64.powi(k) * 10.0).round() / 10.0;
    if m >= 10.0 {
        m /= 10.0;
        k += 1;
    }
    format!("{}e{k}", crate::report::format::fmt_num(m))
}

/// Light grid values: every 1…9 multiple of a decade inside the range when it spans at most
/// four decades, whole decades otherwise.
pub fn minor_ticks(lo: f64, hi: f64) -> Vec<f64> {
    if (hi / lo).log10() <= 4.0 {
        decade_multiples(lo, hi, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0])
    } else {
        decade_multiples(lo, hi, &[1.0])
    }
}

/// m·10^k for every m of `mantissas` and every k, inside [lo, hi], ascending.
fn decade_multiples(lo: f64, hi: f64, mantissas: &[f64]) -> Vec<f64> {
    let (k0, k1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let mut out = Vec::new();
    for k in k0..=k1 {
        for &m in mantissas {
            // Built from the decimal text so that 3e-5 is the float nearest 3e-5, as printed.
            let v: f64 = format!("{m}e{k}").parse().unwrap_or(m * 10f64.powi(k));
            // A relative slack of 1e-12: a range ending exactly at a tick keeps it.
            if v >= lo * (1.0 - 1e-12) && v <= hi * (1.0 + 1e-12) {
                out.push(v);
            }
        }
    }
    out
}

/// Evenly spaced values with a 1-2-5 step, at most `max` of them, inside [lo, hi]. The step is
/// at least a tenth of `hi`'s decade: the tick labels keep two significant digits, so a finer
/// step would print 1.85 and 1.9 both as "1.9".
fn linear_ticks(lo: f64, hi: f64, max: usize) -> Vec<f64> {
    let resolution = 10f64.powf(hi.log10().floor() - 1.0);
    let raw = ((hi - lo) / max.max(1) as f64).max(resolution);
    if !(raw.is_finite() && raw > 0.0) {
        return Vec::new();
    }
    let p = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * p)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * p);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|i| i as f64 * step).collect()
}

impl Ranged for LogAxis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let (a, b) = (self.lo.ln(), self.hi.ln());
        // A value ≤ 0 has no place on the axis: put it far below, clamped so no pixel overflows.
        let t = if *value > 0.0 {
            ((value.ln() - a) / (b - a)).clamp(-10.0, 11.0)
        } else {
            -10.0
        };
        limit.0 + (f64::from(limit.1 - limit.0) * t).round() as i32
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        let major = major_ticks(self.lo, self.hi, hint.bold_points());
        if !hint.weight().allow_light_points() {
            return major;
        }
        let mut all = minor_ticks(self.lo, self.hi);
        if all.len() > hint.max_num_points() {
            return major;
        }
        all.extend(major);
        all.sort_by(f64::total_cmp);
        all.dedup();
        all
    }

    fn range(&self) -> Range<f64> {
        self.lo..self.hi
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The convergence figures' error axes (1e-5 … 0.1) print every label as m·10^k, not
    /// "0.001" beside "1e-4"; an axis whose labels all print plainly keeps them.
    #[test]
    fn one_axis_uses_one_notation() {
        assert!(sci_axis(5e-6, 0.3));
        let labels: Vec<String> = major_ticks(5e-6, 0.3, 10)
            .iter()
            .map(|v| label(*v, true))
            .collect();
        assert_eq!(labels, ["1e-5", "1e-4", "1e-3", "1e-2", "1e-1"]);
        assert_eq!(label(2.5e-4, true), "2.5e-4");
        assert_eq!(label(2e10, true), "2e10");
        assert!(!sci_axis(0.4, 1.4));
        assert_eq!(label(0.5, false), log_tick(0.5));
    }

    /// The models figure's ratio axis (0.4–1.4): a label above 1, where the data above 1 are;
    /// and over all ranges of the test below, no end is left unlabelled over more than twice
    /// [`MAX_END_GAP`] when ten labels are allowed (some ranges have no nice value to add).
    #[test]
    fn no_end_of_an_axis_is_left_without_labels() {
        let t = major_ticks(0.4, 1.4, 10);
        assert!(t.iter().any(|v| *v > 1.05 && *v <= 1.4), "{t:?}");
        let labels: Vec<String> = t.iter().map(|v| log_tick(*v)).collect();
        assert!(labels.windows(2).all(|w| w[0] != w[1]), "{labels:?}");
        for k in -12..=12 {
            for span in [0.3, 0.55, 0.7, 1.0, 1.5, 2.2, 4.0] {
                for m in [1.0, 1.4, 2.5, 3.7, 6.0, 9.0] {
                    let lo = m * 10f64.powi(k);
                    let hi = lo * 10f64.powf(span);
                    let t = major_ticks(lo, hi, 10);
                    let top = (hi / t[t.len() - 1]).log10() / span;
                    let bottom = (t[0] / lo).log10() / span;
                    assert!(
                        top <= 2.0 * MAX_END_GAP && bottom <= 2.0 * MAX_END_GAP,
                        "{lo:e}..{hi:e}: {t:?}"
                    );
                }
            }
        }
    }

    /// The convergence study's cost axis (4e9–2.2e10) is labelled at 5e9, 1e10 and 2e10, not only
    /// at 1e10 and 2e10 as plotters' log scale does.
    #[test]
    fn a_range_under_a_decade_is_labelled_inside_it() {
        let t = major_ticks(4.0e9, 2.2e10, 10);
        assert_eq!(t, vec![5e9, 1e10, 2e10]);
    }

    /// Over decades 1e-15 … 1e15 and spans from 0.3 to 12 decades, every axis gets at least three
    /// labelled ticks (fewer only where `max` is below four), all inside the range, ascending,
    /// and never more than `max`.
    #[test]
    fn every_span_gets_enough_labels_inside_the_range() {
        for k in -15..=15 {
            for span in [0.3, 0.7, 1.0, 1.5, 2.2, 4.0, 7.5, 12.0] {
                let lo = 3.7 * 10f64.powi(k);
                let hi = lo * 10f64.powf(span);
                for max in [1, 2, 3, 5, 10] {
                    let t = major_ticks(lo, hi, max);
                    // Three labels when the axis allows four or more; with two or three allowed,
                    // a 1-2-5 step may fit only two inside a third of a decade.
                    let need = if max >= 4 { MIN_LABELS } else { max.min(2) };
                    assert!(t.len() >= need, "{lo:e}..{hi:e} max {max}: {t:?}");
                    assert!(t.len() <= max, "{lo:e}..{hi:e} max {max}: {t:?}");
                    assert!(t.windows(2).all(|w| w[0] < w[1]), "{t:?}");
                    let labels: Vec<String> = t.iter().map(|v| log_tick(*v)).collect();
                    let mut distinct = labels.clone();
                    distinct.dedup();
                    assert_eq!(distinct, labels, "{lo:e}..{hi:e} max {max}: labels repeat");
                    assert!(
                        t.iter()
                            .all(|v| *v >= lo * (1.0 - 1e-12) && *v <= hi * (1.0 + 1e-12)),
                        "{lo:e}..{hi:e}: {t:?}"
                    );
                }
            }
        }
    }

    /// Several decades are labelled at whole decades only; too many for `max` are thinned evenly.
    #[test]
    fn several_decades_are_labelled_at_decades() {
        assert_eq!(major_ticks(2e-5, 3.0, 10), vec![1e-4, 1e-3, 1e-2, 0.1, 1.0]);
        let t = major_ticks(1e-12, 1e12, 5);
        assert!(t.len() <= 5 && t.len() >= 3, "{t:?}");
        assert_eq!(t[0], 1e-12);
    }

    /// Inside one decade with no two 1…9 multiples (2.1 to 2.9), evenly spaced values are used;
    /// on the narrowest range the plot layer asks for (0.1 decade, 1.78–2.24), no two of them
    /// print alike.
    #[test]
    fn a_narrow_range_falls_back_to_even_steps_that_print_apart() {
        let t = major_ticks(2.1, 2.9, 10);
        assert!(t.len() >= 3, "{t:?}");
        assert!(t.iter().all(|v| (2.1..=2.9).contains(v)), "{t:?}");
        let t = major_ticks(1.78, 2.24, 10);
        let labels: Vec<String> = t.iter().map(|v| log_tick(*v)).collect();
        assert!(labels.len() >= 3, "{labels:?}");
        assert!(labels.windows(2).all(|w| w[0] != w[1]), "{labels:?}");
    }

    #[test]
    fn values_map_logarithmically_and_non_positive_ones_stay_bounded() {
        let a = LogAxis::new(1.0, 100.0);
        assert_eq!(a.map(&1.0, (0, 200)), 0);
        assert_eq!(a.map(&10.0, (0, 200)), 100);
        assert_eq!(a.map(&100.0, (0, 200)), 200);
        assert_eq!(a.map(&0.0, (0, 200)), -2000);
        assert_eq!(a.map(&-5.0, (100, 0)), 1100);
        let b = LogAxis::new(-1.0, 0.0);
        assert!(b.lo > 0.0 && b.hi > b.lo);
    }
}
