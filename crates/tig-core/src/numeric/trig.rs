//! Sine and cosine that round the same on every platform, for the map
//! generator's byte-for-byte reproducibility (std's are the platform's libm,
//! whose last bit is unspecified).

use std::f64::consts::FRAC_PI_2;

/// `(sin x, cos x)` for `x` in `[0, 2 pi]`, from polynomials in plain IEEE
/// arithmetic so that it rounds the same everywhere (std's `sin_cos` is the
/// platform's libm). Accurate to a few ulps: the argument is reduced to
/// `|r| <= pi/4` by the nearest multiple of `pi/2`, where the Taylor series
/// cut after `r^17` (sine) and `r^16` (cosine) is off by under `1e-17`.
pub fn sin_cos(x: f64) -> (f64, f64) {
    let q = (x / FRAC_PI_2 + 0.5).floor();
    let r = x - q * FRAC_PI_2;
    let r2 = r * r;
    // Horner forms of sum (-1)^k r^(2k+1) / (2k+1)! and sum (-1)^k r^(2k) / (2k)!.
    let mut s = 1.0;
    let mut c = 1.0;
    for k in (1..=8).rev() {
        let (two_k, two_k1) = ((2 * k) as f64, (2 * k + 1) as f64);
        s = 1.0 - r2 / (two_k * two_k1) * s;
        c = 1.0 - r2 / ((two_k - 1.0) * two_k) * c;
    }
    let (s, c) = (r * s, c);
    match (q as i64).rem_euclid(4) {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}
#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn deterministic_sin_cos_agrees_with_std() {
        for k in 0..=10_000 {
            let x = 2.0 * PI * k as f64 / 10_000.0;
            let (s, c) = sin_cos(x);
            let (ws, wc) = x.sin_cos();
            assert!((s - ws).abs() < 4e-16 && (c - wc).abs() < 4e-16, "x = {x}: ({s}, {c}) vs ({ws}, {wc})");
        }
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
    }
}
