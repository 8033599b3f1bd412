//! Echoing a number the user gave: `{}` of an f64 writes 1e-300 as 300 digits, `{:e}` writes
//! 0.92 as 9.2e-1. [`shortest`] takes the plain form inside [1e-4, 1e9) and the exponent form
//! outside, both the shortest digits that read back to the same f64.

/// The shortest text that parses back to `x`: "0.92", "22", "1e-300", "2.5e12".
pub fn shortest(x: f64) -> String {
    let a = x.abs();
    if x == 0.0 || !x.is_finite() || (1e-4..1e9).contains(&a) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::shortest;

    #[test]
    fn plain_inside_the_usual_range_exponent_outside_and_always_exact() {
        assert_eq!(shortest(0.92), "0.92");
        assert_eq!(shortest(22.0), "22");
        assert_eq!(shortest(1e-300), "1e-300");
        assert_eq!(shortest(-2.5e12), "-2.5e12");
        assert_eq!(shortest(0.0), "0");
        for x in [
            1e-300,
            3.3e-5,
            0.1,
            1.0 / 3.0,
            7e8,
            1.2345678e15,
            f64::MIN_POSITIVE,
        ] {
            assert_eq!(shortest(x).parse::<f64>().unwrap(), x, "{x}");
        }
    }
}
