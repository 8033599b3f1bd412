//! Every number the report prints goes through one of these formatters: measured values in prose
//! and tables ([`g`]), labels and coordinates ([`fmt_num`]), settings in scientific notation
//! ([`fmt_sci`]), axis ticks ([`tick`], [`log_tick`]), JSON numbers ([`num`]).
use serde_json::{json, Value};

/// A measured value for prose and tables: 4 decimals, or 3 significant digits in scientific
/// notation outside [1e-3, 1e4); "n/a" for a non-finite value.
pub fn g(x: f64) -> String {
    if !x.is_finite() {
        return "n/a".into();
    }
    let a = x.abs();
    if a != 0.0 && !(1e-3..1e4).contains(&a) {
        format!("{x:.3e}")
    } else {
        format!("{x:.4}")
    }
}

/// Compact number for labels: 22 not 22.0, 0.5 not 0.500000.
pub fn fmt_num(x: f64) -> String {
    if !x.is_finite() {
        return "n/a".into();
    }
    if x == x.round() && x.abs() < 1e9 {
        format!("{}", x as i64)
    } else {
        format!("{}", (x * 1e6).round() / 1e6)
    }
}

/// 4 significant digits in scientific notation without trailing zeros: 1e-4, 3.162e-5.
pub fn fmt_sci(x: f64) -> String {
    if !x.is_finite() {
        return "n/a".into();
    }
    let s = format!("{x:.3e}");
    match s.split_once('e') {
        Some((m, e)) => {
            let m = if m.contains('.') {
                m.trim_end_matches('0').trim_end_matches('.')
            } else {
                m
            };
            format!("{m}e{e}")
        }
        None => s,
    }
}

/// A value with its 1σ error, both to the error's second significant digit: "0.7412 ± 0.0031",
/// "1.23e-5 ± 4.1e-7"; a non-finite error gives the value alone.
pub fn pm(x: f64, e: f64) -> String {
    if !x.is_finite() {
        return "n/a".into();
    }
    if !(e.is_finite() && e > 0.0) {
        return g(x);
    }
    let a = x.abs().max(e);
    if !(1e-3..1e4).contains(&a) {
        return format!("{} ± {}", fmt_sci_digits(x, 3), fmt_sci_digits(e, 2));
    }
    // Decimals so that the error shows two significant digits (at most 6).
    let d = (1.0 - e.log10().floor()).clamp(0.0, 6.0) as usize;
    if e < 1e-12 * x.abs().max(1.0) {
        // Round-off, not a statistical error (the |ψ6| of a perfect crystal: ± 2.2e-16).
        return format!("{} (error < 1e-12)", g(x));
    }
    if e < 5e-7 {
        // An error that rounds to 0 at 6 decimals ("1.000000 ± 0.000000" for the |ψ6| of a
        // perfect crystal) keeps its digits in scientific notation.
        return format!("{} ± {}", g(x), fmt_sci_digits(e, 2));
    }
    format!("{x:.d$} ± {e:.d$}")
}

fn fmt_sci_digits(x: f64, digits: usize) -> String {
    let s = format!("{x:.*e}", digits.saturating_sub(1));
    match s.split_once('e') {
        Some((m, e)) => {
            let m = if m.contains('.') {
                m.trim_end_matches('0').trim_end_matches('.')
            } else {
                m
            };
            format!("{m}e{e}")
        }
        None => s,
    }
}

/// Two significant digits, shortest form: sig(0.0050) = "0.005", sig(0.18394) = "0.18",
/// scientific outside [1e-3, 1e4).
pub fn sig(x: f64) -> String {
    if !x.is_finite() {
        return "n/a".into();
    }
    if x == 0.0 {
        return "0".into();
    }
    let a = x.abs();
    if !(1e-3..1e4).contains(&a) {
        return fmt_sci_digits(x, 2);
    }
    let r: f64 = format!("{x:.1e}").parse().unwrap_or(x);
    format!("{r}")
}

/// A finite number as JSON, anything else as null (serde_json cannot encode NaN).
pub fn num(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else {
        Value::Null
    }
}

/// Tick label of a linear axis spanning `span` (the larger of |start|, |end|): 10 not 10.0, 0.25
/// not 0.250000. Mesh positions are computed in floating point, so 0 may arrive as ±1e-17 of the
/// span: below 1e-9 of it a tick is 0.
pub fn tick(v: f64, span: f64) -> String {
    if v.abs() <= 1e-9 * span.abs() || v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return fmt_sci_digits(v, 2);
    }
    let r = (v * 1e6).round() / 1e6;
    let s = format!("{r}");
    if s.len() > 8 {
        format!("{r:.4}")
    } else {
        s
    }
}

/// Tick label of a logarithmic axis: two significant digits, decimal inside [1e-3, 1e4) ("0.05",
/// "200"), scientific outside ("1e-12", "2e10"). Never "0": every tick of a log axis is positive.
pub fn log_tick(v: f64) -> String {
    if !(v.is_finite() && v > 0.0) {
        return String::new();
    }
    let e = v.log10().floor();
    // Round to two significant digits against the decade, so that 9.9999e-5 reads 1e-4.
    let m = (v / 10f64.powf(e) * 10.0).round() / 10.0;
    let (m, e) = if m >= 10.0 {
        (m / 10.0, e + 1.0)
    } else {
        (m, e)
    };
    let ms = if m == m.round() {
        format!("{}", m as i64)
    } else {
        format!("{m:.1}")
    };
    if (-3.0..4.0).contains(&e) {
        let x = m * 10f64.powf(e);
        let d = (1.0 - e + if m == m.round() { -1.0 } else { 0.0 }).max(0.0) as usize;
        format!("{x:.d$}")
    } else {
        format!("{ms}e{}", e as i64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every tick of a log axis over 30 decades reads back as its value (2 significant digits),
    /// and different ticks never share a label (the "0, 0, 0" of a tick formatter that rounds
    /// to fixed decimals).
    #[test]
    fn log_ticks_over_many_decades() {
        let mut seen = std::collections::BTreeSet::new();
        for k in -15..=15 {
            for m in [1.0, 2.0, 2.5, 5.0] {
                let v = m * 10f64.powi(k);
                let s = log_tick(v);
                let back: f64 = s.parse().unwrap_or_else(|_| panic!("{v}: {s:?}"));
                assert!((back / v - 1.0).abs() < 1e-9, "{v} -> {s}");
                assert!(seen.insert(s.clone()), "label {s} twice");
                assert_ne!(s, "0");
            }
        }
        assert_eq!(log_tick(1e-12), "1e-12");
        assert_eq!(log_tick(2e10), "2e10");
        assert_eq!(log_tick(0.05), "0.05");
        assert_eq!(log_tick(0.001), "0.001");
        assert_eq!(log_tick(200.0), "200");
        assert_eq!(log_tick(2.5), "2.5");
        assert_eq!(log_tick(9.99999e-5), "1e-4");
        assert_eq!(log_tick(1e4), "1e4");
    }

    #[test]
    fn linear_ticks() {
        assert_eq!(tick(5e-17, 1.0), "0");
        assert_eq!(tick(0.25, 1.0), "0.25");
        assert_eq!(tick(10.0, 100.0), "10");
        // A tiny axis is not all zeros.
        assert_eq!(tick(2e-10, 1e-9), "2e-10");
        assert_eq!(tick(1.5e6, 2e6), "1.5e6");
    }

    #[test]
    fn two_digits() {
        assert_eq!(sig(0.005), "0.005");
        assert_eq!(sig(0.18394), "0.18");
        assert_eq!(sig(25.0), "25");
        assert_eq!(sig(1.23e-5), "1.2e-5");
    }

    #[test]
    fn value_with_error() {
        assert_eq!(pm(0.74123, 0.0031), "0.7412 ± 0.0031");
        assert_eq!(pm(0.5, 0.12), "0.50 ± 0.12");
        assert_eq!(pm(1.234e-5, 4.1e-7), "1.23e-5 ± 4.1e-7");
        assert_eq!(pm(0.5, f64::NAN), "0.5000");
        // An error below the sixth decimal keeps its digits (was "1.000000 ± 0.000000").
        assert_eq!(pm(0.9999999, 3.2e-9), "1.0000 ± 3.2e-9");
        assert_eq!(pm(0.5, 4.9e-7), "0.5000 ± 4.9e-7");
        assert_eq!(pm(0.5, 5.1e-7), "0.500000 ± 0.000001");
        assert_eq!(pm(1.0, 2.2e-16), "1.0000 (error < 1e-12)");
    }
}
