//! The output of a smoothing: the pieces (lines and curves) from start to
//! goal and the polyline sampled from them about every sample spacing.

use super::turns::{RawPath, TurnsBuilder};
use super::{PathPiece, SmoothedPath};
use crate::geometry::bezier::SampleBuffers;
use crate::geometry::{Point, QuadBezier};

/// Chords per piece at most, so that a tiny spacing on a long leg cannot
/// exhaust memory.
const MAX_CHORDS_PER_PIECE: usize = 100_000;

/// Chords of one sampled polyline at most (plus a few per piece): when the
/// sample spacing would give more (a fine spacing on a long path), the
/// spacing is coarsened to fit, which keeps the polyline safe (it is
/// verified exactly like any other) and bounds its memory at about 8 MB.
/// The service's spacing floor (the map's diagonal / 20,000) keeps its
/// answers far below this; the CLI takes any spacing.
pub const MAX_POLYLINE_CHORDS: usize = 500_000;

impl RawPath {
    /// The pieces and the sampled polyline of the path with these turns.
    pub(super) fn finish(
        &self,
        turns: TurnsBuilder,
        spacing: f64,
        sample_lines: bool,
        bufs: &mut SampleBuffers,
    ) -> SmoothedPath {
        let TurnsBuilder { reports: turns, curves } = turns;
        let n = self.pts.len();
        if n < 2 {
            let polyline = self.pts.iter().map(|(_, p)| *p).collect();
            return SmoothedPath {
                pieces: Vec::new(),
                polyline,
                turns: Vec::new(),
                min_radius_violations: Vec::new(),
            };
        }
        let mut pieces = Vec::with_capacity(2 * n);
        let mut cursor = self.pts[0].1;
        for (i, curve) in curves.iter().enumerate() {
            match curve {
                Some(c) => {
                    push_line(&mut pieces, cursor, c.p0);
                    pieces.push(PathPiece::Curve(*c));
                    cursor = c.p2;
                }
                None => {
                    let corner = self.pts[i + 1].1;
                    push_line(&mut pieces, cursor, corner);
                    cursor = corner;
                }
            }
        }
        push_line(&mut pieces, cursor, self.pts[n - 1].1);

        let spacing = capped_spacing(&pieces, spacing, sample_lines);
        let mut polyline = vec![self.pts[0].1];
        let mut points = Vec::new();
        let push = |p: Point, polyline: &mut Vec<Point>| {
            if polyline.last() != Some(&p) {
                polyline.push(p);
            }
        };
        for piece in &pieces {
            match piece {
                PathPiece::Line { from, to } => {
                    if sample_lines {
                        let d = to - from;
                        let n = chord_count(d.norm(), spacing);
                        for k in 1..n {
                            push(from + d * (k as f64 / n as f64), &mut polyline);
                        }
                    }
                    push(*to, &mut polyline);
                }
                PathPiece::Curve(c) => {
                    c.sample_into(curve_chords(c, spacing), bufs, &mut points);
                    for p in &points {
                        push(*p, &mut polyline);
                    }
                }
            }
        }

        let min_radius_violations =
            turns.iter().filter(|t| !t.meets_min_radius).map(|t| t.waypoint_idx).collect();
        SmoothedPath { pieces, polyline, turns, min_radius_violations }
    }
}

/// `spacing`, or the coarser spacing at which the pieces sample into about
/// [`MAX_POLYLINE_CHORDS`] chords (a curve is never longer than its control
/// polygon, so the polygon's length bounds its chords).
fn capped_spacing(pieces: &[PathPiece], spacing: f64, sample_lines: bool) -> f64 {
    let length: f64 = pieces
        .iter()
        .map(|piece| match piece {
            PathPiece::Line { from, to } if sample_lines => (to - from).norm(),
            PathPiece::Line { .. } => 0.0,
            PathPiece::Curve(c) => (c.p1 - c.p0).norm() + (c.p2 - c.p1).norm(),
        })
        .sum();
    let cap = MAX_POLYLINE_CHORDS as f64;
    if length / spacing > cap {
        length / cap
    } else {
        spacing
    }
}

fn push_line(pieces: &mut Vec<PathPiece>, from: Point, to: Point) {
    if from != to {
        pieces.push(PathPiece::Line { from, to });
    }
}

pub(super) fn curve_chords(c: &QuadBezier, spacing: f64) -> usize {
    // The arc lies between the chord and the control polygon in length; when
    // both give the same count (most short curves), the quadrature that
    // would pin it down is not needed. The slack covers its tolerance.
    let chord = (c.p2 - c.p0).norm();
    let polygon = (c.p1 - c.p0).norm() + (c.p2 - c.p1).norm();
    let slack = 1e-9 * polygon;
    let fewest = chord_count(chord - slack, spacing);
    if fewest == chord_count(polygon + slack, spacing) {
        return fewest.max(2);
    }
    chord_count(c.arc_length_m(), spacing).max(2)
}

fn chord_count(len: f64, spacing: f64) -> usize {
    let n = (len / spacing).ceil();
    if n.is_finite() && n >= 1.0 {
        (n as usize).min(MAX_CHORDS_PER_PIECE)
    } else {
        1
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::symmetric;
    use super::*;
    use crate::geometry::bezier::TABLE_EVENNESS;
    use crate::geometry::Vector;

    #[test]
    fn a_fine_spacing_on_a_long_path_is_coarsened_to_the_cap() {
        // A 40-leg staircase of 1e5 m legs sampled every micrometre would be
        // 4e12 points, and 4e6 with the per-piece cap alone.
        let s = super::super::test_support::scene([0.0, 0.0, 3e6, 3e6], 0.0, &[]);
        let raw: Vec<Point> = (0..=40)
            .map(|i| Point::new(1.0 + 1e5 * ((i + 1) / 2) as f64, 1.0 + 1e5 * (i / 2) as f64))
            .collect();
        let params = crate::smoothing::SmoothParams {
            min_turn_radius_m: None,
            sample_spacing_m: 1e-6,
            sample_lines: true,
        };
        let out = crate::smoothing::smooth(&s, &raw, &params);
        let slack = 4 * out.pieces.len();
        assert!(out.polyline.len() <= MAX_POLYLINE_CHORDS + slack, "{}", out.polyline.len());
        assert!(out.polyline.len() > MAX_POLYLINE_CHORDS / 2, "{}", out.polyline.len());
        assert_eq!((out.polyline[0], *out.polyline.last().unwrap()), (raw[0], raw[40]));
    }

    #[test]
    fn short_curves_count_chords_without_quadrature_and_agree_with_it() {
        for (p1, p2) in [((3.0, 0.2), (6.0, 0.0)), ((1.0, 0.0), (1.0, 1.0)), ((50.0, 0.0), (50.0, 50.0))] {
            let c =
                QuadBezier { p0: Point::origin(), p1: Point::new(p1.0, p1.1), p2: Point::new(p2.0, p2.1) };
            for spacing in [0.1, 0.37, 1.0, 2.5] {
                assert_eq!(curve_chords(&c, spacing), chord_count(c.arc_length_m(), spacing).max(2));
            }
        }
    }

    #[test]
    fn gentle_curves_use_a_small_table_and_stay_even() {
        // A 10 degree turn, 4 m of curve at 1 m spacing: the bound needs
        // about a dozen table entries where 4n + 16 = 32 were used.
        let u = Vector::x();
        let v = Vector::new(10f64.to_radians().cos(), 10f64.to_radians().sin());
        let curve = symmetric(Point::new(5.0, 5.0), u, v, 2.0);
        let n = curve_chords(&curve, 1.0);
        assert!(curve.table_size(n) < 4 * n + 16, "{}", curve.table_size(n));
        let len = curve.arc_length_m();
        let params = curve.arc_length_params(n);
        for w in params.windows(2) {
            let arc = curve.arc_length_between(w[0], w[1]);
            assert!((arc * n as f64 / len - 1.0).abs() < 2.0 * TABLE_EVENNESS, "{arc}");
        }
        // A near-cusp keeps the full table.
        let cusp =
            QuadBezier { p0: Point::new(0.0, 0.0), p1: Point::new(10.0, 0.0), p2: Point::new(0.1, 0.5) };
        assert_eq!(cusp.table_size(12), 4 * 12 + 16);
    }
}
