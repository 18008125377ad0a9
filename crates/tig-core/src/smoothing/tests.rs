//! End-to-end tests of [`smooth`] and [`resmooth`]: known answers, the
//! paper's failure case (Fig. 9), radius reports, degenerate inputs, and
//! random raw paths whose smoothing must verify.

use super::clearance::{chords_are_clear, reference_is_clear};
use super::polyline::curve_chords;
use super::test_support::*;
use super::turns::RawPath;
use super::*;
use crate::geometry::Vector;
use crate::verify::verify_polyline;
use proptest::prelude::*;
use std::f64::consts::{FRAC_PI_2, PI};

#[test]
fn right_angle_in_open_space_matches_the_radius_formula() {
    let s = scene([0.0, 0.0, 200.0, 200.0], 1.0, &[]);
    let raw = [Point::new(10.0, 10.0), Point::new(110.0, 10.0), Point::new(110.0, 110.0)];
    let out = smooth(&s, &raw, &SmoothParams::default());
    let turn = out.turns[0];
    // Both legs end at the start or goal, so the whole leg is available.
    assert_eq!((turn.waypoint_idx, turn.cut_m, turn.max_cut_m), (1, 100.0, 100.0));
    assert!((turn.turn_rad - FRAC_PI_2).abs() < 1e-15);
    let half = FRAC_PI_2 / 2.0;
    let formula = 100.0 * half.cos().powi(2) / half.sin();
    assert!((turn.min_radius_m - formula).abs() < 1e-9, "{} vs {formula}", turn.min_radius_m);
    assert!((formula - 50.0 * 2f64.sqrt()).abs() < 1e-9);
    // The whole path is one curve from start to goal.
    let [PathPiece::Curve(c)] = out.pieces[..] else { panic!("expected one curve: {:?}", out.pieces) };
    assert_eq!((c.p0, c.p1, c.p2), (raw[0], raw[1], raw[2]));
    // The sampled polyline runs from start to goal about 1 m apart.
    assert_eq!((out.polyline[0], *out.polyline.last().unwrap()), (raw[0], raw[2]));
    let chords: Vec<f64> = out.polyline.windows(2).map(|w| (w[1] - w[0]).norm()).collect();
    assert!(
        chords.iter().all(|&d| d > 0.95 && d <= 1.0),
        "{:?}",
        chords.iter().fold((9.0f64, 0.0f64), |m, &d| (m.0.min(d), m.1.max(d)))
    );
    assert!(out.min_radius_violations.is_empty());
    assert_eq!(verify_polyline(&s, &out.polyline), Ok(()));
}

#[test]
fn interior_legs_are_shared_half_and_half() {
    let s = scene([0.0, 0.0, 200.0, 200.0], 1.0, &[]);
    // A zig-zag: the middle leg (40 m) is shared by two turns.
    let raw =
        [Point::new(0.0, 0.0), Point::new(100.0, 0.0), Point::new(100.0, 40.0), Point::new(190.0, 40.0)];
    let out = smooth(&s, &raw, &SmoothParams::default());
    assert_eq!(out.turns.iter().map(|t| t.cut_m).collect::<Vec<_>>(), vec![20.0, 20.0]);
    // Curve, curve and the two outer lines; the curves meet exactly.
    assert_eq!(out.pieces.len(), 4);
    let (PathPiece::Curve(a), PathPiece::Curve(b)) = (out.pieces[1], out.pieces[2]) else { panic!() };
    assert_eq!(a.p2, b.p0);
    assert!(out.polyline.windows(2).all(|w| w[0] != w[1]));
}

#[test]
fn tight_wrap_around_an_obstacle_shrinks_the_cut_until_clear() {
    // Inflated radius 10 (minus a hair so the tangent legs are clear, not
    // merely touching), centred at (50, 50). The raw path runs along
    // y = 40 and x = 60, tangent to it on both legs, turning at (60, 40).
    let s = scene([0.0, 0.0, 200.0, 200.0], 1.0, &[(50.0, 50.0, 9.0 - 1e-6, 9.0 - 1e-6, 0.0)]);
    let raw = [Point::new(0.0, 40.0), Point::new(60.0, 40.0), Point::new(60.0, 120.0)];
    assert!(raw.windows(2).all(|w| s.is_clear(&w[0], &w[1])));
    let out = smooth(&s, &raw, &SmoothParams::default());
    let turn = out.turns[0];
    assert_eq!(turn.max_cut_m, 60.0);
    // The naive cut swings the curve through the obstacle.
    let naive = symmetric(raw[1], Vector::x(), Vector::y(), turn.max_cut_m);
    assert!(dense_sampling_collides(&s, &naive, 2000));
    // The largest cut whose curve clears the circle, by dense sampling.
    // (Not where the apex touches: the curve bends tighter than the
    // circle, so its closest points lie either side of the apex.)
    let curve_collides =
        |c: f64| dense_sampling_collides(&s, &symmetric(raw[1], Vector::x(), Vector::y(), c), 4000);
    let (mut lo, mut hi) = (1.0, 60.0);
    for _ in 0..30 {
        let mid = 0.5 * (lo + hi);
        if curve_collides(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    assert!((lo - 10.0045).abs() < 1e-3, "{lo}");
    // The chords of the sampled polyline cut inside the curve, toward the
    // circle, so they bind a little before the curve does; halving and
    // bisection get within a few percent of it.
    assert!(turn.cut_m <= lo && turn.cut_m > 0.95 * lo, "{} vs {lo}", turn.cut_m);
    let fine = smooth(&s, &raw, &SmoothParams { sample_spacing_m: 0.1, ..SmoothParams::default() });
    assert!(fine.turns[0].cut_m <= lo && fine.turns[0].cut_m > turn.cut_m, "{}", fine.turns[0].cut_m);
    let [PathPiece::Line { .. }, PathPiece::Curve(c), PathPiece::Line { .. }] = out.pieces[..] else {
        panic!("{:?}", out.pieces)
    };
    assert!(!dense_sampling_collides(&s, &c, 20000));
    assert_eq!(verify_polyline(&s, &out.polyline), Ok(()));
    // Every chord of the output, not just the curve, is strictly clear.
    assert!(out.polyline.windows(2).all(|w| s.is_clear(&w[0], &w[1])));
}

#[test]
fn a_curve_clipping_an_obstacle_between_its_samples_is_caught() {
    // A small obstacle (inflated radius 0.3) on the corner side of the
    // naive curve's apex (45, 55), which the curve enters by 0.05 m. With
    // 11 m spacing the 9 chords straddle the apex and pass 0.3 m inside
    // the curve, clear of it: only the exact curve check sees the hit.
    let n = Vector::new(1.0, -1.0).normalize();
    let c = Point::new(45.0, 55.0) + n * 0.25;
    let s = scene([0.0, 0.0, 200.0, 200.0], 0.1, &[(c.x, c.y, 0.2, 0.2, 0.0)]);
    let raw = [Point::new(0.0, 40.0), Point::new(60.0, 40.0), Point::new(60.0, 100.0)];
    let params = SmoothParams { sample_spacing_m: 11.0, ..SmoothParams::default() };
    let naive = symmetric(raw[1], Vector::x(), Vector::y(), 60.0);
    assert!(dense_sampling_collides(&s, &naive, 20000));
    let naive_chords = naive.sample(curve_chords(&naive, params.sample_spacing_m));
    assert_eq!(naive_chords.len(), 10);
    assert!(chords_are_clear(&s, &naive_chords), "the chords alone would accept it");

    let out = smooth(&s, &raw, &params);
    let t = out.turns[0];
    assert!(t.cut_m < 60.0 && t.cut_m > 50.0, "{}", t.cut_m);
    let [PathPiece::Line { .. }, PathPiece::Curve(curve), PathPiece::Line { .. }] = out.pieces[..] else {
        panic!("{:?}", out.pieces)
    };
    assert!(!dense_sampling_collides(&s, &curve, 20000));
    assert_eq!(verify_polyline(&s, &out.polyline), Ok(()));
}

#[test]
fn min_turn_radius_is_met_or_reported() {
    let open = scene([0.0, 0.0, 200.0, 200.0], 1.0, &[]);
    let raw = [Point::new(10.0, 10.0), Point::new(110.0, 10.0), Point::new(110.0, 110.0)];
    let with_radius = |r| SmoothParams { min_turn_radius_m: Some(r), ..SmoothParams::default() };

    // R = 50 needs c = 50 sin 45 / cos^2 45 = 70.7 of the 100 available.
    let out = smooth(&open, &raw, &with_radius(50.0));
    let t = out.turns[0];
    assert!((t.required_cut_m.unwrap() - 50.0 * 2f64.sqrt()).abs() < 1e-9);
    assert!(t.meets_min_radius && t.min_radius_m >= 50.0 && out.min_radius_violations.is_empty());

    // R = 100 needs c = 141 > 100: the legs are too short. The largest cut
    // is still used, and the violation is reported.
    let out = smooth(&open, &raw, &with_radius(100.0));
    let t = out.turns[0];
    assert_eq!(t.cut_m, 100.0);
    assert!(!t.meets_min_radius && t.min_radius_m < 100.0);
    assert_eq!(out.min_radius_violations, vec![1]);

    // With an obstacle in the corner the legs would allow R = 20 (c = 28.3
    // of 60) but the clear cut (about 11.7) does not.
    let wrapped = scene([0.0, 0.0, 200.0, 200.0], 1.0, &[(50.0, 50.0, 9.0 - 1e-6, 9.0 - 1e-6, 0.0)]);
    let raw = [Point::new(0.0, 40.0), Point::new(60.0, 40.0), Point::new(60.0, 120.0)];
    let out = smooth(&wrapped, &raw, &with_radius(20.0));
    let t = out.turns[0];
    assert!(t.required_cut_m.unwrap() < t.max_cut_m && t.cut_m < t.required_cut_m.unwrap());
    assert!(!t.meets_min_radius);
    assert_eq!(out.min_radius_violations, vec![1]);
    assert_eq!(verify_polyline(&wrapped, &out.polyline), Ok(()));
    // The same turn meets a radius its clear cut can give.
    let out = smooth(&wrapped, &raw, &with_radius(5.0));
    assert!(out.turns[0].meets_min_radius && out.min_radius_violations.is_empty());
}

#[test]
fn reversal_and_straight_waypoints() {
    let s = scene([0.0, 0.0, 200.0, 200.0], 1.0, &[]);
    // A collinear waypoint is a turn of 0: its "curve" is straight.
    let raw = [Point::new(0.0, 0.0), Point::new(50.0, 50.0), Point::new(100.0, 100.0)];
    let out = smooth(&s, &raw, &SmoothParams { min_turn_radius_m: Some(1e3), ..SmoothParams::default() });
    assert!(out.turns[0].turn_rad.abs() < 1e-15 && out.turns[0].meets_min_radius);
    // A U-turn on the spot cannot be made gentle: reported, radius 0.
    let raw = [Point::new(0.0, 0.0), Point::new(50.0, 0.0), Point::new(0.0, 0.0)];
    let out = smooth(&s, &raw, &SmoothParams { min_turn_radius_m: Some(1.0), ..SmoothParams::default() });
    assert_eq!(out.turns[0].turn_rad, PI);
    assert_eq!(out.turns[0].min_radius_m, 0.0);
    assert_eq!(out.min_radius_violations, vec![1]);
    assert_eq!(verify_polyline(&s, &out.polyline), Ok(()));
}

#[test]
fn repeated_and_degenerate_inputs() {
    let s = scene([0.0, 0.0, 200.0, 200.0], 1.0, &[]);
    let p = SmoothParams::default();
    assert!(smooth(&s, &[], &p).polyline.is_empty());
    assert_eq!(smooth(&s, &[Point::new(1.0, 1.0)], &p).polyline, vec![Point::new(1.0, 1.0)]);
    let raw = [Point::new(0.0, 0.0), Point::new(10.0, 0.0), Point::new(10.0, 0.0), Point::new(10.0, 10.0)];
    let out = smooth(&s, &raw, &p);
    assert_eq!(out.turns.len(), 1);
    assert_eq!(out.turns[0].waypoint_idx, 1);
    assert_eq!(*out.polyline.last().unwrap(), raw[3]);
    assert!(out.polyline.windows(2).all(|w| w[0] != w[1]));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]
    #[test]
    fn smoothed_random_paths_are_clear_and_well_formed(
        obstacles in prop::collection::vec((20.0..280.0f64, 20.0..280.0f64, 1.0..30.0f64, 1.0..30.0f64, -PI..PI), 5..40),
        start in (0.0..300.0f64, 0.0..300.0f64),
        steps in prop::collection::vec(arb_step(), 8..30),
        radius in prop::option::of(0.0..40.0f64),
        spacing in 0.5..4.0f64,
        sample_lines in any::<bool>(),
    ) {
        let s = scene([0.0, 0.0, 300.0, 300.0], 2.0, &obstacles);
        let start = Point::new(start.0, start.1);
        prop_assume!(s.containing_shape(&start).is_none());
        let raw = clear_zigzag(&s, start, &steps);
        prop_assert_eq!(verify_polyline(&s, &raw), Ok(()));
        let params = SmoothParams { min_turn_radius_m: radius, sample_spacing_m: spacing, sample_lines };
        let out = smooth(&s, &raw, &params);

        prop_assert_eq!(verify_polyline(&s, &out.polyline), Ok(()));
        prop_assert_eq!(out.polyline[0], raw[0]);
        prop_assert_eq!(*out.polyline.last().unwrap(), *raw.last().unwrap());
        prop_assert!(out.polyline.windows(2).all(|w| w[0] != w[1]));
        // Curves are sampled at the spacing; a longer step is a whole
        // straight piece, and only when lines are not sampled.
        for w in out.polyline.windows(2) {
            if (w[1] - w[0]).norm() > spacing * 1.01 {
                prop_assert!(!sample_lines);
                let whole_line = out.pieces.iter().any(|piece| {
                    matches!(piece, PathPiece::Line { from, to } if *from == w[0] && *to == w[1])
                });
                prop_assert!(whole_line, "a long step {:?} that is no straight piece", w);
            }
        }

        // Pieces join up from start to goal; every curve is clear by an
        // independent dense sampling and keeps within its legs.
        let mut cursor = raw[0];
        for piece in &out.pieces {
            match piece {
                PathPiece::Line { from, to } => {
                    prop_assert_eq!(*from, cursor);
                    cursor = *to;
                }
                PathPiece::Curve(c) => {
                    prop_assert_eq!(c.p0, cursor);
                    prop_assert!(!dense_sampling_collides(&s, c, 2000), "curve {:?} collides", c);
                    cursor = c.p2;
                }
            }
        }
        prop_assert_eq!(cursor, *raw.last().unwrap());

        prop_assert_eq!(out.turns.len(), raw.len().saturating_sub(2));
        for (k, t) in out.turns.iter().enumerate() {
            prop_assert_eq!(t.waypoint_idx, k + 1);
            prop_assert!(t.cut_m >= 0.0 && t.cut_m <= t.max_cut_m);
            prop_assert_eq!(t.meets_min_radius, !out.min_radius_violations.contains(&t.waypoint_idx));
            match radius {
                Some(r) if !t.meets_min_radius => prop_assert!(t.min_radius_m < r),
                Some(r) => prop_assert!(t.min_radius_m >= r * (1.0 - 1e-9)),
                None => prop_assert!(t.meets_min_radius),
            }
        }
        // Adjacent cuts never overlap on the leg they share.
        for (k, w) in out.turns.windows(2).enumerate() {
            let leg = (raw[k + 2] - raw[k + 1]).norm();
            prop_assert!(w[0].cut_m + w[1].cut_m <= leg);
        }
    }
}

#[test]
fn resmooth_of_an_unchanged_path_reuses_every_turn() {
    let s = scene([0.0, 0.0, 200.0, 200.0], 1.0, &[(50.0, 50.0, 9.0 - 1e-6, 9.0 - 1e-6, 0.0)]);
    let raw =
        [Point::new(0.0, 40.0), Point::new(60.0, 40.0), Point::new(60.0, 120.0), Point::new(150.0, 130.0)];
    let params = SmoothParams::default();
    let previous = smooth(&s, &raw, &params);
    let (again, reused) = resmooth_reusing(&s, &raw, &params, &previous, &raw);
    assert_eq!(again, previous);
    assert_eq!(reused, vec![true, true]);

    // The vehicle has flown half the first leg: the first turn has a
    // shorter leg and is searched again; the second is kept.
    let mut flown = raw.to_vec();
    flown[0] = Point::new(30.0, 40.0);
    let (out, reused) = resmooth_reusing(&s, &flown, &params, &previous, &raw);
    assert_eq!(reused, vec![false, true]);
    assert_eq!(out, smooth(&s, &flown, &params));

    // An obstacle pops up on the second curve (not on the raw legs): that
    // turn is searched again, the first is kept.
    let second = previous
        .pieces
        .iter()
        .filter_map(|p| if let PathPiece::Curve(c) = p { Some(*c) } else { None })
        .nth(1);
    let on_curve = second.unwrap().eval(0.5);
    let popped = scene(
        [0.0, 0.0, 200.0, 200.0],
        1.0,
        &[(50.0, 50.0, 9.0 - 1e-6, 9.0 - 1e-6, 0.0), (on_curve.x, on_curve.y, 0.5, 0.5, 0.0)],
    );
    assert!(popped.is_polyline_clear(&raw));
    let (out, reused) = resmooth_reusing(&popped, &raw, &params, &previous, &raw);
    assert_eq!(reused, vec![true, false]);
    assert_eq!(out, smooth(&popped, &raw, &params));
    assert_eq!(verify_polyline(&popped, &out.polyline), Ok(()));

    // A previous result that does not belong to the previous waypoints
    // is not trusted.
    let (out, reused) = resmooth_reusing(&s, &raw, &params, &previous, &raw[..3]);
    assert_eq!(reused, vec![false, false]);
    assert_eq!(out, previous);
    // Another radius changes the required cut: nothing is reused.
    let radius = SmoothParams { min_turn_radius_m: Some(5.0), ..params };
    let (out, reused) = resmooth_reusing(&s, &raw, &radius, &previous, &raw);
    assert_eq!(reused, vec![false, false]);
    assert_eq!(out, smooth(&s, &raw, &radius));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
    /// Random paths are smoothed, then an obstacle pops up and the
    /// vehicle moves on; `resmooth` of the new path from the old result
    /// equals `smooth` of it in every turn it recomputes, keeps the old
    /// turn where it reuses one, equals `smooth` outright whenever the
    /// reused turns come out the same, and is always clear.
    #[test]
    fn resmooth_equals_smooth_where_reuse_changes_nothing(
        obstacles in prop::collection::vec(obstacle_strategy(), 5..40),
        popup in obstacle_strategy(),
        start in (0.0..300.0f64, 0.0..300.0f64),
        steps in prop::collection::vec(arb_step(), 8..30),
        change in 0usize..4,
        flown in 0.0..1.0f64,
        tail in prop::collection::vec(arb_step(), 0..8),
        radius in prop::option::of(0.0..40.0f64),
        spacing in 0.5..4.0f64,
    ) {
        let old_scene = scene([0.0, 0.0, 300.0, 300.0], 2.0, &obstacles);
        let start = Point::new(start.0, start.1);
        prop_assume!(old_scene.containing_shape(&start).is_none());
        let raw = clear_zigzag(&old_scene, start, &steps);
        prop_assume!(raw.len() >= 3);
        let params = SmoothParams { min_turn_radius_m: radius, sample_spacing_m: spacing, sample_lines: false };
        let previous = smooth(&old_scene, &raw, &params);

        let mut all = obstacles.clone();
        all.push(popup);
        let new_scene = scene([0.0, 0.0, 300.0, 300.0], 2.0, &all);
        let mut new_raw = match change {
            // The same path.
            0 => raw.clone(),
            // The vehicle is part way along its first leg.
            1 => {
                let mut r = raw.clone();
                r[0] = raw[0] + (raw[1] - raw[0]) * flown;
                r
            }
            // It has passed some waypoints.
            2 => raw[((flown * (raw.len() - 1) as f64) as usize).min(raw.len() - 2)..].to_vec(),
            // A replan changed the tail.
            _ => {
                let keep = 1 + ((flown * (raw.len() - 1) as f64) as usize).min(raw.len() - 1);
                let mut r = raw[..keep].to_vec();
                let rest = clear_zigzag(&new_scene, *r.last().unwrap(), &tail);
                r.extend_from_slice(&rest[1..]);
                r
            }
        };
        // Keep the part that is still clear in the new scene.
        let clear_legs = new_raw.windows(2).take_while(|w| new_scene.is_clear(&w[0], &w[1])).count();
        new_raw.truncate(clear_legs + 1);
        prop_assume!(new_raw.len() >= 2 && new_scene.containing_shape(&new_raw[0]).is_none());

        let fresh = smooth(&new_scene, &new_raw, &params);
        let (out, reused) = resmooth_reusing(&new_scene, &new_raw, &params, &previous, &raw);
        prop_assert_eq!(verify_polyline(&new_scene, &out.polyline), Ok(()));
        prop_assert_eq!(out.turns.len(), fresh.turns.len());
        prop_assert_eq!(reused.len(), fresh.turns.len());
        let old_path = RawPath::new(&raw);
        let new_path = RawPath::new(&new_raw);
        let mut same = true;
        for (k, (got, want)) in out.turns.iter().zip(&fresh.turns).enumerate() {
            let turn = new_path.turn(k, params.radius());
            let old = (0..old_path.n_turns())
                .find(|&j| old_path.corner_key(j) == new_path.corner_key(k))
                .map(|j| previous.turns[j]);
            // Reused exactly when allowed: the same corner and cuts, and
            // the old curve and chords still clear by the scene-wide tests.
            let allowed = old.is_some_and(|o| {
                o.max_cut_m == turn.max_cut
                    && o.required_cut_m == turn.required_cut
                    && (o.cut_m == 0.0 || reference_is_clear(&new_scene, &turn.curve(o.cut_m), spacing))
            });
            prop_assert_eq!(reused[k], allowed, "turn {}", k);
            if reused[k] {
                prop_assert_eq!(got.cut_m, old.unwrap().cut_m);
                same &= got == want;
            } else {
                prop_assert_eq!(got, want, "turn {} was recomputed", k);
            }
        }
        if same {
            prop_assert_eq!(&out, &fresh);
        }
    }
}
