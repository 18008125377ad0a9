//! Order statistics over sorted samples: one rounding rule for every table.

/// The `q`-quantile (0 to 1) of `sorted`, ascending: the element at
/// `round((n - 1) * q)`, so 0.5 is the upper middle of an even count and 1.0
/// the maximum. `None` when empty.
pub fn quantile<T: Copy>(sorted: &[T], q: f64) -> Option<T> {
    if sorted.is_empty() {
        return None;
    }
    Some(sorted[((sorted.len() - 1) as f64 * q).round() as usize])
}

/// The median of `v` (sorted in place by `f64::total_cmp`), the upper middle
/// of an even count; NaN when empty.
pub fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    quantile(v, 0.5).unwrap_or(f64::NAN)
}

/// `x` with `decimals` digits, or `N/A` when it is not a finite number (the
/// median of nothing, a ratio with nothing to compare): tables never print
/// NaN or inf.
pub fn fixed(x: f64, decimals: usize) -> String {
    if x.is_finite() {
        format!("{x:.decimals$}")
    } else {
        "N/A".to_string()
    }
}

/// Microseconds, for the tables.
pub fn us(d: std::time::Duration) -> f64 {
    d.as_secs_f64() * 1e6
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantile_rounds_to_the_nearest_rank() {
        let v = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10];
        assert_eq!(quantile(&v, 0.0), Some(1));
        // round(9 * 0.5) = round(4.5) = 5: the upper middle.
        assert_eq!(quantile(&v, 0.5), Some(6));
        assert_eq!(quantile(&v, 0.9), Some(9));
        assert_eq!(quantile(&v, 0.99), Some(10));
        assert_eq!(quantile(&v, 1.0), Some(10));
        assert_eq!(quantile::<u32>(&[], 0.5), None);
        assert_eq!(quantile(&[7], 0.9), Some(7));
    }

    #[test]
    fn the_median_is_the_element_at_half_the_count() {
        for n in 1..20usize {
            let v: Vec<usize> = (0..n).collect();
            assert_eq!(quantile(&v, 0.5), Some(v[n / 2]), "n = {n}");
        }
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 3.0);
        assert!(median(&mut []).is_nan());
        assert_eq!(fixed(median(&mut []), 3), "N/A");
        assert_eq!(
            (fixed(f64::INFINITY, 1), fixed(1.23456, 2), fixed(-0.5, 0)),
            ("N/A".into(), "1.23".into(), "-0".into())
        );
    }
}
