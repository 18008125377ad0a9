//! The search for one turn's cut: the largest cut a check calls clear,
//! found by halving from the largest cut the legs allow and then closing the
//! bracket by ITP (Oliveira and Takahashi, 2020), guided by how deep the
//! chords pass. The check itself is [`super::clearance`]'s.

/// Halvings of the cut tried before the turn falls back to its sharp corner;
/// the smallest cut tried is `2^-30` (about 1e-9) of the leg limit.
const MAX_HALVINGS: u32 = 30;

/// Resolution of the search between the largest clear and the smallest
/// colliding cut found by halving: it ends within `2^-12` of that bracket
/// (or within [`CUT_TOL_SPACINGS`] of the sample spacing, if coarser), in as
/// many bisection steps at most, plus [`ITP_EXTRA_STEPS`].
const BISECTION_STEPS: u32 = 12;

/// What one candidate check found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Verdict {
    /// Whether the candidate's curve and chords are clear: the only thing
    /// the search decides by.
    pub(super) clear: bool,
    /// When the chords decided, how far the nearest chord stays from the
    /// clearance limit (positive) or how far the deepest passes it
    /// (negative), in the ellipse's implicit function: a hint where the limit
    /// lies, used only to place the next candidate. `None` when unknown.
    pub(super) margin: Option<f64>,
}

/// [`search_cut_guided`] with verdicts only, no margins: plain halving and
/// bisection.
#[cfg(test)]
fn search_cut(max_cut: f64, required_cut: Option<f64>, mut clear: impl FnMut(f64) -> bool) -> f64 {
    search_cut_guided(max_cut, required_cut, 0.0, |c| Verdict { clear: clear(c), margin: None })
}

/// Extra steps the guided search may take over plain bisection (ITP's `n0`).
const ITP_EXTRA_STEPS: i32 = 1;

/// ITP's truncation factor, relative to the starting bracket: how far past
/// the regula falsi point a step leans toward the bisection point.
const ITP_KAPPA1: f64 = 0.1;

/// Finds the cut for one turn: the largest cut `check` calls clear, searched
/// from `max_cut` by halving and then by closing the bracket between the
/// largest clear and the smallest colliding cut, or 0 (keep the corner) when
/// no halving down to `2^-MAX_HALVINGS` of `max_cut` is clear. Clearance
/// need not be monotone: the result is always a cut `check` called clear (or
/// 0); the margins only guide where to look. When a radius is requested and
/// the search lands below `required_cut`, the required cut itself is tried
/// before giving up on the radius.
///
/// The bracket is closed by ITP (Oliveira and Takahashi, 2020): each step
/// goes to the regula falsi point of the two margins, truncated and
/// projected so that the bracket never shrinks slower than bisection allows
/// (at most [`ITP_EXTRA_STEPS`] more steps than bisection in the worst
/// case); with the chords' margins, close to linear in the cut, it typically
/// closes in a few steps. Without margins every step is a bisection. It
/// stops when the bracket is no wider than `2^-BISECTION_STEPS` of its start
/// or than `min_tol`.
pub(super) fn search_cut_guided(
    max_cut: f64,
    required_cut: Option<f64>,
    min_tol: f64,
    mut check: impl FnMut(f64) -> Verdict,
) -> f64 {
    if max_cut.is_nan() || max_cut <= 0.0 {
        return 0.0;
    }
    let first = check(max_cut);
    if first.clear {
        return max_cut;
    }
    let (mut hi, mut f_hi) = (max_cut, first.margin.map(|m| m.min(-f64::MIN_POSITIVE)));
    let (mut lo, mut f_lo) = (0.0, None);
    for _ in 0..MAX_HALVINGS {
        let c = 0.5 * hi;
        let v = check(c);
        if v.clear {
            (lo, f_lo) = (c, v.margin.map(|m| m.max(f64::MIN_POSITIVE)));
            break;
        }
        (hi, f_hi) = (c, v.margin.map(|m| m.min(-f64::MIN_POSITIVE)));
    }
    if lo > 0.0 {
        let width0 = hi - lo;
        let tol = (width0 * 0.5f64.powi(BISECTION_STEPS as i32)).max(min_tol);
        let eps = 0.5 * tol;
        let n_max = (width0 / tol).log2().ceil().max(0.0) as i32 + ITP_EXTRA_STEPS;
        let kappa1 = ITP_KAPPA1 / width0;
        for j in 0..n_max {
            let width = hi - lo;
            if width <= tol {
                break;
            }
            let mid = 0.5 * (lo + hi);
            let mut x = mid;
            if let (Some(a), Some(b)) = (f_lo, f_hi) {
                if a.is_finite() && b.is_finite() {
                    let falsi = (hi * a - lo * b) / (a - b);
                    let sigma = if mid >= falsi { 1.0 } else { -1.0 };
                    let delta = kappa1 * width * width;
                    let truncated = if delta <= (mid - falsi).abs() { falsi + sigma * delta } else { mid };
                    let r = (eps * 2f64.powi(n_max - j) - 0.5 * width).max(0.0);
                    x = if (truncated - mid).abs() <= r { truncated } else { mid - sigma * r };
                }
            }
            if !(x > lo && x < hi) {
                x = mid;
            }
            // The verdict decides the side; a margin that disagrees with it
            // (zero at the limit itself, or off by rounding) is clamped.
            let v = check(x);
            if v.clear {
                (lo, f_lo) = (x, v.margin.map(|m| m.max(f64::MIN_POSITIVE)));
            } else {
                (hi, f_hi) = (x, v.margin.map(|m| m.min(-f64::MIN_POSITIVE)));
            }
        }
    }
    match required_cut {
        Some(req) if lo < req && req < max_cut && check(req).clear => req,
        _ => lo,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cut_search_keeps_the_corner_when_nothing_is_clear() {
        let mut calls = 0;
        let cut = search_cut(50.0, None, |_| {
            calls += 1;
            false
        });
        assert_eq!(cut, 0.0);
        assert_eq!(calls, 1 + MAX_HALVINGS as usize, "the search is bounded");
        assert_eq!(search_cut(0.0, None, |_| true), 0.0);
    }

    #[test]
    fn cut_search_finds_a_threshold_and_tries_the_required_cut() {
        assert_eq!(search_cut(8.0, None, |_| true), 8.0);
        // Clear iff c <= 3: halving finds 2, bisection closes in on 3.
        let cut = search_cut(8.0, None, |c| c <= 3.0);
        assert!(cut <= 3.0 && cut > 3.0 - 4.0 / 4096.0, "{cut}");
        // Not monotone: clear below 1 and on [5, 6]. Halving stops near 1,
        // but the required 5.5 is tried and taken.
        let clear = |c: f64| c < 1.0 || (5.0..=6.0).contains(&c);
        assert!(search_cut(8.0, None, clear) < 1.0);
        assert_eq!(search_cut(8.0, Some(5.5), clear), 5.5);
        // A required cut beyond the legs is not tried (the legs cannot hold it).
        assert!(search_cut(8.0, Some(9.0), |c| c <= 3.0 || c == 9.0) <= 3.0);
    }

    #[test]
    fn guided_search_closes_in_faster_than_bisection_and_only_on_verdicts() {
        // Clear iff c <= 3, with a margin that says so: far fewer calls than
        // the 1 + 1 + 12 of halving and bisection, and as close.
        let mut calls = 0;
        let cut = search_cut_guided(8.0, None, 0.0, |c| {
            calls += 1;
            Verdict { clear: c <= 3.0, margin: Some(3.0 - c) }
        });
        assert!(cut <= 3.0 && cut > 3.0 - 4.0 / 4096.0, "{cut}");
        assert!(calls <= 8, "{calls} calls");
        // A curved margin (the chords' depth is not linear in the cut).
        let mut calls = 0;
        let cut = search_cut_guided(8.0, None, 0.0, |c| {
            calls += 1;
            Verdict { clear: c <= 3.3, margin: Some(3.3f64.powi(2) - c * c) }
        });
        assert!(cut <= 3.3 && cut > 3.3 - 4.0 / 4096.0 && calls <= 9, "{cut} after {calls} calls");
        // Margins that lie (clear where they say blocked and the reverse)
        // cannot make it return a cut that was not clear, nor run longer
        // than bisection and one step (after the three calls that bracket).
        let mut calls = 0;
        let cut = search_cut_guided(8.0, None, 0.0, |c| {
            calls += 1;
            Verdict { clear: c <= 3.0, margin: Some(c - 3.0 + 1e-3) }
        });
        assert!(cut <= 3.0 && cut > 3.0 - 4.0 / 4096.0 && calls <= 3 + 13, "{cut} after {calls} calls");
        // A tolerance ends the search early, still on a clear cut.
        let mut calls = 0;
        let cut = search_cut_guided(8.0, None, 0.5, |c| {
            calls += 1;
            Verdict { clear: c <= 3.0, margin: None }
        });
        assert!((2.5..=3.0).contains(&cut) && calls <= 5, "{cut} after {calls} calls");
    }
}
