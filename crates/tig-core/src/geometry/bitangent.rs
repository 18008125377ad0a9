//! The common tangent lines (bitangents) of two rotated ellipses, by their
//! tangent points' eccentric angles: the edges between obstacles of the
//! tangent graph ([`crate::planner::tangent_graph`]).
//!
//! A line with unit normal `n(psi)` is tangent to ellipse `A`, with `A` on its
//! negative side, when its offset is `A`'s support function
//! `h_A(psi) = n.c_A + sqrt(n^T M_A n)`. Outer bitangents (both ellipses on the
//! same side) are the roots of `h_A(psi) - h_B(psi)`; inner ones (opposite
//! sides) are the roots of `h_A(psi) + h_B(psi + pi)`, which is the support
//! function of the Minkowski difference `A - B`. Both are sampled on normal
//! angles that are dense where either ellipse is flat (the eccentric angles of
//! each ellipse map to normals crowded where it is flat, which is where its
//! support function bends sharply) plus a uniform grid, then refined:
//! * outer roots: every sign change is refined (Illinois regula falsi, which
//!   keeps the bracket), and every sampled local minimum of `|f|` is
//!   searched by golden section for a dip across zero, which reveals a pair
//!   of close roots hidden between two samples;
//! * inner roots: the support function of `A - B` is negative on exactly one
//!   arc of directions when the ellipses are disjoint and nowhere when they
//!   overlap, so a negative value is looked for (the lowest sample, else a
//!   golden-section search of each sampled local minimum) and, when found,
//!   the two roots are refined on the half turns either side (where the sign
//!   change is guaranteed: `f(psi) + f(psi + pi) > 0`).
//!
//! Every loop has a fixed iteration cap. Tangent points are then the support

use super::Ellipse;
use crate::numeric::golden::{GoldenSection, INV_PHI_FROM_SQRT5};
use std::f64::consts::{PI, TAU};

/// Normal-angle samples per ellipse for the bitangent search: a uniform grid
/// and the normals at uniformly spaced eccentric angles.
const N_UNIFORM_SAMPLES: usize = 128;
const N_ECCENTRIC_SAMPLES: usize = 64;
/// An ellipse with what the bitangent search needs of it: its rotation and
/// the normal angles at which support functions involving it are sampled.
#[derive(Debug, Clone)]
pub struct BitangentShape {
    pub ellipse: Ellipse,
    cos: f64,
    sin: f64,
    /// Normal angles in `[0, 2 pi)`, sorted, at which to sample support
    /// functions involving this ellipse, with their cosines and sines.
    samples: Vec<Sample>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Sample {
    psi: f64,
    cos: f64,
    sin: f64,
}

impl Sample {
    fn new(psi: f64) -> Sample {
        let (sin, cos) = psi.sin_cos();
        Sample { psi, cos, sin }
    }
}

impl BitangentShape {
    pub fn new(ellipse: &Ellipse) -> BitangentShape {
        let grown = *ellipse;
        let (sin, cos) = grown.theta_rad.sin_cos();
        let mut psis: Vec<f64> =
            (0..N_UNIFORM_SAMPLES).map(|k| TAU * k as f64 / N_UNIFORM_SAMPLES as f64).collect();
        for k in 0..N_ECCENTRIC_SAMPLES {
            let t = TAU * k as f64 / N_ECCENTRIC_SAMPLES as f64;
            // The outward normal at eccentric angle t is (b cos t, a sin t) in
            // the local frame; rotated into the world frame.
            let (lx, ly) = (grown.b * t.cos(), grown.a * t.sin());
            psis.push(normalize_angle((sin * lx + cos * ly).atan2(cos * lx - sin * ly)));
        }
        psis.sort_by(f64::total_cmp);
        psis.dedup();
        BitangentShape { ellipse: grown, cos, sin, samples: psis.into_iter().map(Sample::new).collect() }
    }

    /// A world unit normal `(cos psi, sin psi)` in the local frame.
    fn local_normal(&self, c: f64, s: f64) -> (f64, f64) {
        (self.cos * c + self.sin * s, -self.sin * c + self.cos * s)
    }

    /// `max (x - centre) . n` over the ellipse, for a local unit normal.
    fn support_offset(&self, (lx, ly): (f64, f64)) -> f64 {
        let (u, v) = (self.ellipse.a * lx, self.ellipse.b * ly);
        (u * u + v * v).sqrt()
    }

    /// The eccentric angle of the point where that maximum is attained.
    fn support_phi(&self, (lx, ly): (f64, f64)) -> f64 {
        (self.ellipse.b * ly).atan2(self.ellipse.a * lx)
    }
}

/// `psi` in `[0, 2 pi)`.
pub fn normalize_angle(psi: f64) -> f64 {
    let r = psi.rem_euclid(TAU);
    // rem_euclid rounds tiny negative angles up to exactly 2 pi.
    if r >= TAU {
        0.0
    } else {
        r
    }
}

/// Which side of a bitangent the two ellipses lie on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BitangentKind {
    /// Both on the same side; exists unless one ellipse contains the other.
    Outer,
    /// On opposite sides; exists only for disjoint ellipses.
    Inner,
}

/// A common tangent line, by the eccentric angles of its tangent points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bitangent {
    pub kind: BitangentKind,
    /// Eccentric angle of the tangent point on the first ellipse.
    pub phi_a: f64,
    /// Eccentric angle of the tangent point on the second ellipse.
    pub phi_b: f64,
}

/// Every common tangent of two ellipses that the sampling resolves: two
/// outer and two inner for disjoint ellipses, two (or four, when they cross
/// like a plus sign) outer for overlapping ones, none when one contains the
/// other. Identical ellipses have no useful bitangent and get none.
pub fn bitangents(a: &BitangentShape, b: &BitangentShape) -> Vec<Bitangent> {
    let d = a.ellipse.center - b.ellipse.center;
    // The centre difference is formed once, so maps far from the origin do
    // not lose the ellipses' size to cancellation.
    let parts = |c: f64, s: f64| {
        (c * d.x + s * d.y, a.support_offset(a.local_normal(c, s)), b.support_offset(b.local_normal(c, s)))
    };
    let f_outer = |psi: f64| {
        let (s, c) = psi.sin_cos();
        let (nd, sa, sb) = parts(c, s);
        nd + sa - sb
    };
    let f_inner = |psi: f64| {
        let (s, c) = psi.sin_cos();
        let (nd, sa, sb) = parts(c, s);
        nd + sa + sb
    };
    let samples = merge_sorted(&a.samples, &b.samples);
    let psis: Vec<f64> = samples.iter().map(|x| x.psi).collect();
    let (mut outer, mut inner) = (Vec::with_capacity(psis.len()), Vec::with_capacity(psis.len()));
    for x in &samples {
        let (nd, sa, sb) = parts(x.cos, x.sin);
        outer.push(nd + sa - sb);
        inner.push(nd + sa + sb);
    }
    let scale = a.ellipse.a.max(a.ellipse.b) + b.ellipse.a.max(b.ellipse.b) + d.norm();
    let mut out = Vec::new();
    if outer.iter().any(|v| v.abs() > 1e-12 * scale) {
        for psi in circle_roots(&f_outer, &psis, &outer) {
            let (s, c) = psi.sin_cos();
            out.push(Bitangent {
                kind: BitangentKind::Outer,
                phi_a: a.support_phi(a.local_normal(c, s)),
                phi_b: b.support_phi(b.local_normal(c, s)),
            });
        }
    }
    for psi in support_roots(&f_inner, &psis, &inner) {
        let (s, c) = psi.sin_cos();
        let (lx, ly) = b.local_normal(c, s);
        out.push(Bitangent {
            kind: BitangentKind::Inner,
            phi_a: a.support_phi(a.local_normal(c, s)),
            phi_b: b.support_phi((-lx, -ly)),
        });
    }
    out
}

fn merge_sorted(x: &[Sample], y: &[Sample]) -> Vec<Sample> {
    let mut out: Vec<Sample> = Vec::with_capacity(x.len() + y.len());
    let (mut i, mut j) = (0, 0);
    while i < x.len() || j < y.len() {
        let v = if j == y.len() || (i < x.len() && x[i].psi <= y[j].psi) {
            i += 1;
            x[i - 1]
        } else {
            j += 1;
            y[j - 1]
        };
        if out.last().is_none_or(|last| last.psi != v.psi) {
            out.push(v);
        }
    }
    out
}

/// The sample before and after index `k` on the circle, unwrapped around
/// `psis[k]`.
fn neighbours(psis: &[f64], k: usize) -> (usize, f64, usize, f64) {
    let n = psis.len();
    let (p, j) = ((k + n - 1) % n, (k + 1) % n);
    let prev = if k == 0 { psis[p] - TAU } else { psis[p] };
    let next = if j == 0 { psis[j] + TAU } else { psis[j] };
    (p, prev, j, next)
}

/// The roots of a smooth function of the angle from its samples: every sign
/// change is refined, and every sampled local minimum of `|f|` is searched
/// in case a close pair of roots hides between two samples. Zero counts as
/// positive; a double root (a tangency of the curves) is not reported.
fn circle_roots(f: &impl Fn(f64) -> f64, psis: &[f64], vals: &[f64]) -> Vec<f64> {
    let neg = |v: f64| v < 0.0;
    let mut roots = Vec::new();
    for k in 0..psis.len() {
        let (p, prev, j, next) = neighbours(psis, k);
        if neg(vals[k]) != neg(vals[j]) {
            roots.push(bracketed_root(f, (psis[k], vals[k]), (next, vals[j])));
        } else if neg(vals[p]) == neg(vals[k])
            && vals[k].abs() < vals[p].abs()
            && vals[k].abs() <= vals[j].abs()
        {
            let sign = if neg(vals[k]) { -1.0 } else { 1.0 };
            if let Some((m, gm)) = dip_below_zero(&|x| sign * f(x), prev, next) {
                roots.push(bracketed_root(f, (prev, vals[p]), (m, sign * gm)));
                roots.push(bracketed_root(f, (m, sign * gm), (next, vals[j])));
            }
        }
    }
    roots.into_iter().map(normalize_angle).collect()
}

/// The two roots of a support function of a convex set (negative on one arc
/// of directions shorter than a half turn when the set misses the origin,
/// nowhere otherwise), or none.
fn support_roots(f: &impl Fn(f64) -> f64, psis: &[f64], vals: &[f64]) -> Vec<f64> {
    let lowest = (0..psis.len()).min_by(|&i, &j| vals[i].total_cmp(&vals[j]));
    let mut negative = lowest.filter(|&k| vals[k] < 0.0).map(|k| (psis[k], vals[k]));
    // A negative arc narrower than the sample spacing shows as a sampled
    // local minimum; search each.
    for k in 0..psis.len() {
        if negative.is_some() {
            break;
        }
        let (p, prev, j, next) = neighbours(psis, k);
        if vals[k] < vals[p] && vals[k] <= vals[j] {
            negative = dip_below_zero(f, prev, next);
        }
    }
    let Some((m, fm)) = negative else {
        return Vec::new();
    };
    // f(m - pi) and f(m + pi) exceed -f(m) > 0 (the set's width is positive),
    // so each half turn holds exactly one sign change.
    let (lo, hi) = (m - PI, m + PI);
    vec![
        normalize_angle(bracketed_root(f, (lo, f(lo)), (m, fm))),
        normalize_angle(bracketed_root(f, (m, fm), (hi, f(hi)))),
    ]
}

/// A root of `f` between two points where it has opposite signs (zero
/// counting as positive), by the Illinois variant of regula falsi: it keeps
/// the bracket like bisection and converges superlinearly. Every fourth
/// step is a bisection, so even a pathological function gets its bracket
/// below 1e-13 rad within the fixed step count.
fn bracketed_root(f: &impl Fn(f64) -> f64, (mut a, mut fa): (f64, f64), (mut b, mut fb): (f64, f64)) -> f64 {
    let mut kept = 0i8;
    for step in 0..200 {
        if (b - a).abs() <= 1e-13 {
            break;
        }
        let mut c = (a * fb - b * fa) / (fb - fa);
        if step % 4 == 3 || !(c > a.min(b) && c < a.max(b)) {
            c = 0.5 * (a + b);
        }
        let fc = f(c);
        if (fc < 0.0) == (fb < 0.0) {
            (b, fb) = (c, fc);
            // `a` survived twice in a row: halve its weight so that the
            // secant stops crawling from one side.
            if kept == -1 {
                fa *= 0.5;
            }
            kept = -1;
        } else {
            (a, fa) = (c, fc);
            if kept == 1 {
                fb *= 0.5;
            }
            kept = 1;
        }
    }
    0.5 * (a + b)
}

/// Searches the minimum of `f` on `[lo, hi]` by golden section (exact for a
/// unimodal `f`) and returns the first point found where `f` is negative,
/// with its value, or `None`.
fn dip_below_zero(f: &impl Fn(f64) -> f64, lo: f64, hi: f64) -> Option<(f64, f64)> {
    let mut g = GoldenSection::new(f, lo, hi, INV_PHI_FROM_SQRT5);
    for _ in 0..100 {
        if g.f1 < 0.0 {
            return Some((g.x1, g.f1));
        }
        if g.f2 < 0.0 {
            return Some((g.x2, g.f2));
        }
        // Near the minimum f is quadratic, so locating it to 1e-10 rad gets
        // its value to rounding.
        if g.x2 - g.x1 <= 1e-10 {
            return None;
        }
        if g.f1 < g.f2 {
            g.keep_left(f);
        } else {
            g.keep_right(f);
        }
    }
    None
}
#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::tolerance::TANGENT_GROWTH;
    use crate::geometry::{cross, Point, Vector};

    type Spec = (f64, f64, f64, f64, f64);

    fn check_bitangent(a: &BitangentShape, b: &BitangentShape, bt: &Bitangent) {
        let (pa, pb) = (a.ellipse.boundary_point(bt.phi_a), b.ellipse.boundary_point(bt.phi_b));
        let u = (pb - pa).normalize();
        for (s, phi) in [(a, bt.phi_a), (b, bt.phi_b)] {
            // The boundary's direction at phi, rotated without the centre so
            // that maps far from the origin keep its precision.
            let (tx, ty) = (-s.ellipse.a * phi.sin(), s.ellipse.b * phi.cos());
            let t = Vector::new(s.cos * tx - s.sin * ty, s.sin * tx + s.cos * ty).normalize();
            assert!(cross(&u, &t).abs() < 1e-11, "not tangent: {bt:?}: {}", cross(&u, &t));
        }
        let side = |c: Point| cross(&u, &(c - pa)).signum();
        let same = side(a.ellipse.center) == side(b.ellipse.center);
        assert_eq!(same, bt.kind == BitangentKind::Outer, "{bt:?}");
    }

    /// Grown as the tangent graph grows them, as these cases always were.
    fn shapes(specs: &[Spec]) -> Vec<BitangentShape> {
        specs
            .iter()
            .map(|&(x, y, a, b, th)| {
                BitangentShape::new(&Ellipse::new(Point::new(x, y), a, b, th).grown(TANGENT_GROWTH))
            })
            .collect()
    }

    #[test]
    fn bitangent_counts_by_configuration() {
        let cases: [(&[Spec], usize, usize); 7] = [
            // Disjoint: two outer, two inner.
            (&[(0.0, 0.0, 10.0, 4.0, 0.3), (30.0, 5.0, 3.0, 8.0, 1.0)], 2, 2),
            // Disjoint by 0.1 mm: the inner tangents cross in the gap.
            (&[(0.0, 0.0, 10.0, 10.0, 0.0), (20.0001, 0.0, 10.0, 10.0, 0.0)], 2, 2),
            // Overlapping: outer only.
            (&[(0.0, 0.0, 10.0, 4.0, 0.3), (8.0, 2.0, 3.0, 8.0, 1.0)], 2, 0),
            // Crossing like a plus sign: four outer.
            (&[(0.0, 0.0, 20.0, 3.0, 0.0), (0.0, 0.0, 3.0, 20.0, 0.0)], 4, 0),
            // One inside the other: none.
            (&[(0.0, 0.0, 20.0, 10.0, 0.2), (2.0, 1.0, 5.0, 3.0, 1.0)], 0, 0),
            // Thin walls (1000:1) far from the origin.
            (&[(1e5, 1e5, 50.0, 0.05, 0.1), (1e5 + 30.0, 1e5 + 60.0, 0.05, 40.0, 0.0)], 2, 2),
            // Identical: nothing useful.
            (&[(5.0, 5.0, 10.0, 4.0, 0.3), (5.0, 5.0, 10.0, 4.0, 0.3)], 0, 0),
        ];
        for (specs, n_outer, n_inner) in cases {
            let sh = shapes(specs);
            let bts = bitangents(&sh[0], &sh[1]);
            let count = |k| bts.iter().filter(|b| b.kind == k).count();
            assert_eq!(
                (count(BitangentKind::Outer), count(BitangentKind::Inner)),
                (n_outer, n_inner),
                "{specs:?}"
            );
            for bt in &bts {
                check_bitangent(&sh[0], &sh[1], bt);
            }
        }
    }
}
