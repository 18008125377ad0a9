//! Golden-section search: the bracket of a unimodal (or convex) function's
//! minimum, narrowed by the golden ratio with one new evaluation per step.
//!
//! The callers decide which side to keep (the clearance search keeps the
//! left side on ties, the bitangent search the right one) and when to stop
//! (a proven lower bound, a negative value found); this holds the placement
//! of the interior points, which both used to write out.

/// `1 / phi = (sqrt 5 - 1) / 2`, correctly rounded.
pub const INV_PHI: f64 = 0.618_033_988_749_894_8;

/// `0.5 * (sqrt(5) - 1)` as f64 arithmetic gives it: one ulp above
/// [`INV_PHI`]. The bitangent search has always used this value and the
/// tangent graph's outputs are pinned on it, so it stays.
pub const INV_PHI_FROM_SQRT5: f64 = f64::from_bits(0x3FE3_C6EF_372F_E950);

/// A golden-section bracket `lo < x1 < x2 < hi` with the values at the two
/// interior points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoldenSection {
    pub lo: f64,
    pub hi: f64,
    pub x1: f64,
    pub x2: f64,
    pub f1: f64,
    pub f2: f64,
    ratio: f64,
}

impl GoldenSection {
    /// The bracket over `[lo, hi]` with interior points at `ratio` (one of
    /// the constants above) from either end.
    ///
    /// ```
    /// use tig_core::numeric::golden::{GoldenSection, INV_PHI};
    ///
    /// let f = |x: f64| (x - 0.3) * (x - 0.3);
    /// let mut g = GoldenSection::new(&f, 0.0, 1.0, INV_PHI);
    /// while g.x2 - g.x1 > 1e-9 {
    ///     if g.f1 <= g.f2 {
    ///         g.keep_left(&f);
    ///     } else {
    ///         g.keep_right(&f);
    ///     }
    /// }
    /// assert!((g.x1 - 0.3).abs() < 1e-8);
    /// ```
    pub fn new(f: &impl Fn(f64) -> f64, lo: f64, hi: f64, ratio: f64) -> GoldenSection {
        let (x1, x2) = (hi - ratio * (hi - lo), lo + ratio * (hi - lo));
        GoldenSection { lo, hi, x1, x2, f1: f(x1), f2: f(x2), ratio }
    }

    /// Drops `(x2, hi]`, where the minimum cannot be when `f1` is below `f2`
    /// (for a unimodal function); evaluates `f` at the new `x1`.
    pub fn keep_left(&mut self, f: &impl Fn(f64) -> f64) {
        (self.hi, self.x2, self.f2) = (self.x2, self.x1, self.f1);
        self.x1 = self.hi - self.ratio * (self.hi - self.lo);
        self.f1 = f(self.x1);
    }

    /// Drops `[lo, x1)`; evaluates `f` at the new `x2`.
    pub fn keep_right(&mut self, f: &impl Fn(f64) -> f64) {
        (self.lo, self.x1, self.f1) = (self.x1, self.x2, self.f2);
        self.x2 = self.lo + self.ratio * (self.hi - self.lo);
        self.f2 = f(self.x2);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_two_ratios_are_what_they_say() {
        assert_eq!(INV_PHI_FROM_SQRT5, 0.5 * (5f64.sqrt() - 1.0));
        assert_eq!(INV_PHI_FROM_SQRT5.to_bits(), INV_PHI.to_bits() + 1);
        assert!((INV_PHI * (1.0 + INV_PHI) - 1.0).abs() < 1e-15);
    }
}
