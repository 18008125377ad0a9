//! Gauss-Legendre quadrature: the fixed 5- and 8-point rules and the
//! adaptive halving over either.
//!
//! Both rules are kept because their callers' outputs are pinned: the
//! smoother's Bézier arc lengths use the 5-point rule, the tangent graph's
//! ellipse arc lengths the 8-point one. The adaptive driver is shared, with
//! its guard against NaN (non-finite input must stop the recursion rather
//! than run it to full depth; the result is NaN either way).

/// Five-point Gauss-Legendre quadrature of `f` over `[a, b]`.
pub fn gauss_legendre_5(f: &impl Fn(f64) -> f64, a: f64, b: f64) -> f64 {
    const NODES: [f64; 5] = [
        -0.906_179_845_938_664,
        -0.538_469_310_105_683_1,
        0.0,
        0.538_469_310_105_683_1,
        0.906_179_845_938_664,
    ];
    const WEIGHTS: [f64; 5] = [
        0.236_926_885_056_189_1,
        0.478_628_670_499_366_5,
        0.568_888_888_888_888_9,
        0.478_628_670_499_366_5,
        0.236_926_885_056_189_1,
    ];
    let (mid, half) = (0.5 * (a + b), 0.5 * (b - a));
    NODES.iter().zip(WEIGHTS).map(|(x, w)| w * f(mid + half * x)).sum::<f64>() * half
}

/// Eight-point Gauss-Legendre quadrature of `f` over `[a, b]`, the nodes
/// taken in symmetric pairs.
pub fn gauss_legendre_8(f: &impl Fn(f64) -> f64, a: f64, b: f64) -> f64 {
    const NODES: [f64; 4] =
        [0.183_434_642_495_649_8, 0.525_532_409_916_329, 0.796_666_477_413_626_7, 0.960_289_856_497_536_3];
    const WEIGHTS: [f64; 4] =
        [0.362_683_783_378_362, 0.313_706_645_877_887_3, 0.222_381_034_453_374_5, 0.101_228_536_290_376_3];
    let (c, h) = (0.5 * (a + b), 0.5 * (b - a));
    h * NODES.iter().zip(WEIGHTS).map(|(x, w)| w * (f(c - h * x) + f(c + h * x))).sum::<f64>()
}

/// The integral of `f` over `[a, b]`, given `whole`, the rule's value there:
/// halves the interval until the two halves agree with the whole to `tol`
/// (the tolerance halves with the interval), at most `depth` times. `rule`
/// is one of the fixed rules above (generic, so the calls inline).
///
/// ```
/// use tig_core::numeric::quadrature::{adaptive, gauss_legendre_5};
///
/// let f = |x: f64| x.sqrt();
/// let whole = gauss_legendre_5(&f, 0.0, 1.0);
/// let integral = adaptive(gauss_legendre_5, &f, 0.0, 1.0, whole, 1e-12, 40);
/// assert!((integral - 2.0 / 3.0).abs() < 1e-11);
/// ```
pub fn adaptive<F, R>(rule: R, f: &F, a: f64, b: f64, whole: f64, tol: f64, depth: u32) -> f64
where
    F: Fn(f64) -> f64,
    R: Fn(&F, f64, f64) -> f64 + Copy,
{
    let m = 0.5 * (a + b);
    let (left, right) = (rule(f, a, m), rule(f, m, b));
    let err = (left + right - whole).abs();
    // NaN (from non-finite input) must stop the recursion, not feed it.
    if depth == 0 || err.is_nan() || err <= tol {
        left + right
    } else {
        adaptive(rule, f, a, m, left, 0.5 * tol, depth - 1)
            + adaptive(rule, f, m, b, right, 0.5 * tol, depth - 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_rules_are_exact_on_polynomials_of_their_degree() {
        // 5 points integrate degree 9 exactly, 8 points degree 15.
        let p9 = |x: f64| x.powi(9) + 3.0 * x.powi(4) - x;
        let p15 = |x: f64| x.powi(15) - 2.0 * x.powi(8) + 1.0;
        let exact9 = 1.0 / 10.0 + 3.0 / 5.0 - 0.5;
        let exact15 = 1.0 / 16.0 - 2.0 / 9.0 + 1.0;
        assert!((gauss_legendre_5(&p9, 0.0, 1.0) - exact9).abs() < 1e-15);
        assert!((gauss_legendre_8(&p15, 0.0, 1.0) - exact15).abs() < 1e-15);
    }

    #[test]
    fn adaptive_stops_on_nan() {
        let f = |_: f64| f64::NAN;
        let whole = gauss_legendre_8(&f, 0.0, 1.0);
        assert!(adaptive(gauss_legendre_8, &f, 0.0, 1.0, whole, 1e-12, 40).is_nan());
    }
}
