use super::*;
use crate::geometry::bitangent::{bitangents, BitangentKind, BitangentShape};
use crate::geometry::cross;
use crate::geometry::tolerance::TANGENT_GROWTH;
use crate::geometry::Vector;
use crate::map::MapFile;
use crate::planner::STig;
use crate::verify::verify_polyline;
use proptest::prelude::*;
use std::f64::consts::{PI, TAU};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

type Spec = (f64, f64, f64, f64, f64);

fn scene_in(obstacles: &[Spec], bounds: [f64; 4], margin: f64) -> Scene {
    crate::scene::test_scene_in(bounds, margin, obstacles)
}

fn scene(obstacles: &[Spec]) -> Scene {
    scene_in(obstacles, [0.0, 0.0, 200.0, 200.0], 2.0)
}

fn length(path: &[Point]) -> f64 {
    path.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// Plans with the default parameters and checks what every answer must
/// satisfy: the exact check, the end points, and the polyline no shorter
/// than the exact length and longer by no more than the arcs allow.
fn optimum(s: &Scene, start: Point, goal: Point) -> OptimalPath {
    let opt = TangentGraph::default().optimal_path(s, start, goal, &Budget::default()).unwrap();
    verify_polyline(s, &opt.polyline).unwrap();
    assert_eq!(opt.polyline.first(), Some(&start));
    assert_eq!(opt.polyline.last(), Some(&goal));
    let poly = length(&opt.polyline);
    assert!(poly >= opt.exact_length_m * (1.0 - 1e-12), "{poly} < {}", opt.exact_length_m);
    let slack = 2.0 * PI * DEFAULT_ARC_TOLERANCE_M * opt.n_arcs as f64;
    assert!(poly <= opt.exact_length_m + slack + 1e-9, "{poly} vs {} + {slack}", opt.exact_length_m);
    opt
}

fn rel_err(x: f64, want: f64) -> f64 {
    (x - want).abs() / want
}

/// Sum of the turning angles at the polyline's vertices.
fn turning(path: &[Point]) -> f64 {
    path.windows(3)
        .map(|w| {
            let (u, v) = (w[1] - w[0], w[2] - w[1]);
            cross(&u, &v).atan2(u.dot(&v)).abs()
        })
        .sum()
}

/// An independent reference: Dijkstra over the full visibility graph of
/// polygons with `m` sides circumscribed about the inflated ellipses
/// (segments checked against every ellipse by brute force). Every path
/// in it is feasible, so it never beats the optimum; it exceeds it by at
/// most the polygons' distance from the ellipses times the optimum's
/// turning, when the gaps are wide (the optimum pushed out onto the
/// polygons). Returns the length and that distance.
fn visibility_reference(s: &Scene, start: Point, goal: Point, m: usize) -> (f64, f64) {
    let bounds = s.map().bounds;
    // A hair beyond circumscribed, so that the polygon's edges miss the
    // ellipse instead of grazing it.
    let r = (1.0 + 1e-9) / (PI / m as f64).cos();
    let mut pts = vec![start, goal];
    let mut offset: f64 = 0.0;
    for e in s.shapes() {
        offset = offset.max((r - 1.0) * e.a.max(e.b));
        // An end point hugging the ellipse sits between it and its
        // polygon; turning the polygon so that an edge passes through it
        // keeps the polygon's paths from it as short as from outside.
        let phase = [start, goal]
            .iter()
            .find(|p| e.implicit(p) < r * r)
            .map_or(0.0, |p| e.eccentric_angle(p) + PI / m as f64);
        for j in 0..m {
            let phi = phase + TAU * j as f64 / m as f64;
            let p = e.local_to_world(&Vector::new(e.a * r * phi.cos(), e.b * r * phi.sin()));
            if bounds.contains(&p) && s.shapes().iter().all(|f| !f.contains(&p)) {
                pts.push(p);
            }
        }
    }
    let clear = |p: &Point, q: &Point| s.shapes().iter().all(|e| !e.segment_enters(p, q));
    let n = pts.len();
    let mut dist = vec![f64::INFINITY; n];
    let mut done = vec![false; n];
    dist[0] = 0.0;
    loop {
        let u = (0..n).filter(|&i| !done[i]).min_by(|&i, &j| dist[i].total_cmp(&dist[j])).unwrap();
        if u == 1 || dist[u].is_infinite() {
            return (dist[1], offset);
        }
        done[u] = true;
        for v in 0..n {
            if !done[v] {
                let nd = dist[u] + (pts[v] - pts[u]).norm();
                if nd < dist[v] && clear(&pts[u], &pts[v]) {
                    dist[v] = nd;
                }
            }
        }
    }
}

fn assert_matches_reference(s: &Scene, start: Point, goal: Point) -> OptimalPath {
    let opt = optimum(s, start, goal);
    let (reference, offset) = visibility_reference(s, start, goal, 360);
    let slack = offset * (turning(&opt.polyline) + 0.1);
    assert!(
        opt.exact_length_m <= reference * (1.0 + 1e-9),
        "optimum {} beaten by the visibility graph {reference}",
        opt.exact_length_m
    );
    assert!(
        reference <= opt.exact_length_m + slack,
        "visibility graph {reference} vs optimum {} + {slack}",
        opt.exact_length_m
    );
    opt
}

#[test]
fn one_circle_matches_the_closed_form() {
    // Radius 20 + 2 margin, start and goal 60 m either side of the centre.
    let s = scene(&[(100.0, 100.0, 20.0, 20.0, 0.0)]);
    let opt = optimum(&s, Point::new(40.0, 100.0), Point::new(160.0, 100.0));
    let (r, d) = (22.0f64, 60.0f64);
    let want = 2.0 * (d * d - r * r).sqrt() + r * (PI - 2.0 * (r / d).acos());
    assert!(rel_err(opt.exact_length_m, want) < 1e-6, "{} vs {want}", opt.exact_length_m);
    assert_eq!(opt.n_arcs, 1);
}

#[test]
fn two_equal_circles_in_a_row_match_the_closed_form() {
    // Tangent from the start, a quarter-ish arc, the outer bitangent (as
    // long as the centres are apart), the mirror image to the goal.
    let s = scene(&[(70.0, 100.0, 18.0, 18.0, 0.0), (130.0, 100.0, 18.0, 18.0, 0.0)]);
    let opt = optimum(&s, Point::new(10.0, 100.0), Point::new(190.0, 100.0));
    let (r, d) = (20.0f64, 60.0f64);
    let want = 2.0 * ((d * d - r * r).sqrt() + r * (0.5 * PI - (r / d).acos())) + 60.0;
    assert!(rel_err(opt.exact_length_m, want) < 1e-6, "{} vs {want}", opt.exact_length_m);
}

#[test]
fn two_separated_ellipses_match_the_visibility_graph() {
    let s = scene(&[(70.0, 90.0, 25.0, 12.0, 0.4), (135.0, 115.0, 10.0, 30.0, -0.2)]);
    assert_matches_reference(&s, Point::new(10.0, 100.0), Point::new(190.0, 100.0));
    assert_matches_reference(&s, Point::new(60.0, 20.0), Point::new(150.0, 180.0));
}

#[test]
fn overlapping_ellipses_are_wrapped_as_one() {
    let specs = [(90.0, 100.0, 30.0, 10.0, 0.3), (120.0, 100.0, 10.0, 35.0, 0.0)];
    let s = scene(&specs);
    let shapes: Vec<BitangentShape> =
        s.shapes().iter().map(|e| BitangentShape::new(&e.grown(TANGENT_GROWTH))).collect();
    let bts = bitangents(&shapes[0], &shapes[1]);
    assert!(bts.iter().all(|b| b.kind == BitangentKind::Outer), "{bts:?}");
    assert_eq!(bts.len(), 2);
    assert_matches_reference(&s, Point::new(20.0, 100.0), Point::new(180.0, 100.0));
    assert_matches_reference(&s, Point::new(100.0, 20.0), Point::new(110.0, 180.0));
}

#[test]
fn rotated_ellipses_with_a_below_b_match_the_visibility_graph() {
    let s = scene(&[
        (60.0, 80.0, 6.0, 30.0, 0.7),
        (110.0, 120.0, 8.0, 40.0, -1.1),
        (150.0, 60.0, 5.0, 20.0, 2.0),
    ]);
    assert_matches_reference(&s, Point::new(10.0, 10.0), Point::new(190.0, 190.0));
    assert_matches_reference(&s, Point::new(10.0, 190.0), Point::new(190.0, 20.0));
}

#[test]
fn obstacles_touching_the_bounds_leave_only_the_middle_gap() {
    // Two inflated ellipses exactly touching the left and right bounds,
    // with a gap between them in the middle: no way round their far ends.
    let s = scene(&[(38.0, 100.0, 36.0, 8.0, 0.0), (162.0, 100.0, 36.0, 8.0, 0.0)]);
    let opt = assert_matches_reference(&s, Point::new(20.0, 40.0), Point::new(180.0, 160.0));
    assert!(opt.polyline.iter().all(|p| p.x > 60.0 && p.x < 140.0 || (p.y - 100.0).abs() > 10.0));
}

#[test]
fn start_on_the_inflated_boundary_hugs_it() {
    // The start is exactly on the inflated circle (radius 22), the goal 60
    // m beyond the centre: the path follows the circle to the goal's
    // tangent point.
    let s = scene(&[(100.0, 100.0, 20.0, 20.0, 0.0)]);
    let (r, d) = (22.0f64, 60.0f64);
    let start = Point::new(100.0 - r, 100.0);
    assert_eq!(s.shapes()[0].implicit(&start), 1.0);
    let opt = optimum(&s, start, Point::new(100.0 + d, 100.0));
    let want = r * (PI - (r / d).acos()) + (d * d - r * r).sqrt();
    assert!(rel_err(opt.exact_length_m, want) < 1e-6, "{} vs {want}", opt.exact_length_m);
    // Both ends on the boundary, half a turn apart.
    let opt = optimum(&s, start, Point::new(100.0 + r, 100.0));
    assert!(rel_err(opt.exact_length_m, PI * r) < 1e-6, "{}", opt.exact_length_m);
}

#[test]
fn start_hugging_an_ellipse_next_to_another() {
    let s = scene(&[(80.0, 100.0, 30.0, 12.0, 0.5), (130.0, 110.0, 15.0, 25.0, 0.0)]);
    let e = s.shapes()[0];
    let start = e.boundary_point(2.0);
    assert!(!e.contains(&start));
    assert_matches_reference(&s, start, Point::new(190.0, 120.0));
}

#[test]
fn a_one_millimetre_gap_is_used() {
    // Inflated circles of radius 40 whose boundaries are 1 mm apart; the
    // straight line from start to goal runs through the gap but clips the
    // right circle, so the optimum bends through the gap on the inner
    // bitangent instead of going round (over 100 m longer).
    let g = 1e-3;
    let s = scene(&[(60.0 - g / 2.0, 100.0, 38.0, 38.0, 0.0), (140.0 + g / 2.0, 100.0, 38.0, 38.0, 0.0)]);
    let (start, goal) = (Point::new(95.0, 40.0), Point::new(105.0, 160.0));
    assert!(!s.is_clear(&start, &goal));
    let opt = optimum(&s, start, goal);
    assert!(opt.exact_length_m < (goal - start).norm() + 1.0, "{}", opt.exact_length_m);
    let crosses_in_gap = opt.polyline.windows(2).any(|w| {
        let t = (100.0 - w[0].y) / (w[1].y - w[0].y);
        (0.0..=1.0).contains(&t) && ((w[0].x + t * (w[1].x - w[0].x)) - 100.0).abs() < g
    });
    assert!(crosses_in_gap, "{:?}", opt.polyline);
}

#[test]
fn a_neighbour_a_millimetre_off_the_arc_leaves_the_optimum_alone() {
    // A small circle sits 1 mm above the top of the wrapped one: the
    // optimum passes under it and is the one-circle optimum.
    let (r, d) = (40.0f64, 60.0f64);
    let s = scene(&[(100.0, 100.0, 38.0, 38.0, 0.0), (100.0, 100.0 + r + 1e-3 + 10.0, 8.0, 8.0, 0.0)]);
    let opt = optimum(&s, Point::new(100.0 - d, 100.0), Point::new(100.0 + d, 100.0));
    let want = 2.0 * (d * d - r * r).sqrt() + r * (PI - 2.0 * (r / d).acos());
    assert!(rel_err(opt.exact_length_m, want) < 1e-6, "{} vs {want}", opt.exact_length_m);
}

#[test]
fn arc_polygons_are_refined_near_a_bound_and_dropped_when_blocked() {
    // Inflated circle of radius 40, 1 mm from the right bound, and a small
    // one overlapping its bottom.
    let s = scene(&[(160.0 - 1e-3, 100.0, 38.0, 38.0, 0.0), (160.0, 57.0, 3.0, 3.0, 0.0)]);
    let mut g =
        Graph::build(&s, Point::new(10.0, 10.0), Point::new(10.0, 190.0), 0.05, &Budget::default()).unwrap();
    let e = g.shapes[0].ellipse;
    let mut arc = |phi0: f64, sweep: f64| {
        let (a, b) = (g.add_tangent_node(0, phi0), g.add_tangent_node(0, phi0 + sweep));
        g.clear_arc(&e, a, b, phi0, sweep, 0.05)
    };
    // Past the bound: the default polygon would poke out by up to 5 cm.
    let tol = arc(-0.33, 0.7).expect("the arc itself is inside the bounds");
    assert!(tol < 1e-3, "{tol}");
    // Far from everything: the default tolerance.
    assert_eq!(arc(2.0, 1.0), Some(0.05));
    // Through the small circle.
    assert_eq!(arc(-2.0, 0.8), None);
    let chain = circumscribed(&e, -0.33, 0.7, tol);
    assert!(chain.iter().all(|p| p.x <= 200.0));
}

#[test]
fn budget_and_no_path_answers() {
    let s = scene(&[(100.0, 100.0, 20.0, 20.0, 0.0)]);
    let (a, b) = (Point::new(40.0, 100.0), Point::new(160.0, 100.0));
    let tg = TangentGraph::default();
    let err = tg.plan(&s, a, b, &Budget { max_expansions: 0, ..Budget::default() }).unwrap_err();
    assert_eq!(err.reason, NoPathReason::ExpansionLimit { max_expansions: 0 });
    let cancel = Arc::new(AtomicBool::new(true));
    let err = tg.plan(&s, a, b, &Budget { cancel: Some(cancel), ..Budget::default() }).unwrap_err();
    assert_eq!(err.reason, NoPathReason::Cancelled);
    let ring: Vec<Spec> = (0..10)
        .map(|i| {
            let phi = TAU * i as f64 / 10.0;
            (100.0 + 40.0 * phi.cos(), 100.0 + 40.0 * phi.sin(), 16.0, 10.0, phi + PI / 2.0)
        })
        .collect();
    let s = scene(&ring);
    match tg.plan(&s, Point::new(5.0, 5.0), Point::new(100.0, 100.0), &Budget::default()) {
        Err(NoPath { reason: NoPathReason::Separated { wall, minimal: true }, .. }) => {
            assert_eq!(wall.len(), 10)
        }
        other => panic!("expected a wall, got {other:?}"),
    }
    assert_eq!(tg.name(), "tangent-graph");
}

#[test]
fn open_space_is_the_straight_line() {
    let s = scene(&[(100.0, 180.0, 5.0, 5.0, 0.0)]);
    let opt = optimum(&s, Point::new(10.0, 10.0), Point::new(190.0, 20.0));
    assert_eq!(opt.polyline, vec![Point::new(10.0, 10.0), Point::new(190.0, 20.0)]);
    assert_eq!(opt.n_arcs, 0);
}

fn stig_length(s: &Scene, start: Point, goal: Point) -> Option<f64> {
    STig::default().plan(s, start, goal, &Budget::default()).ok().map(|p| length(&p.waypoints))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]
    #[test]
    fn random_maps_optimum_is_valid_and_never_beaten(
        obstacles in prop::collection::vec((0.0..200.0f64, 0.0..200.0f64, 2.0..30.0f64, 2.0..30.0f64, -PI..PI), 5..15),
        (sx, sy, gx, gy) in (0.0..200.0f64, 0.0..200.0f64, 0.0..200.0f64, 0.0..200.0f64),
    ) {
        let s = scene_in(&obstacles, [0.0, 0.0, 200.0, 200.0], 1.0);
        let (start, goal) = (Point::new(sx, sy), Point::new(gx, gy));
        prop_assume!(s.map().validate_endpoint("start", &start).is_ok());
        prop_assume!(s.map().validate_endpoint("goal", &goal).is_ok());
        let stig = stig_length(&s, start, goal);
        match TangentGraph::default().optimal_path(&s, start, goal, &Budget::default()) {
            Ok(opt) => {
                prop_assert_eq!(verify_polyline(&s, &opt.polyline), Ok(()));
                let poly = length(&opt.polyline);
                prop_assert!(opt.exact_length_m <= poly * (1.0 + 1e-12));
                let slack = 2.0 * PI * DEFAULT_ARC_TOLERANCE_M * opt.n_arcs as f64;
                prop_assert!(poly <= opt.exact_length_m + slack + 1e-9);
                if let Some(stig) = stig {
                    prop_assert!(opt.exact_length_m <= stig + 1e-6, "S-TIG {} beats the optimum {}", stig, opt.exact_length_m);
                }
            }
            Err(no) => prop_assert!(stig.is_none(), "S-TIG found a path of {:?} where the tangent graph says {:?}", stig, no.reason),
        }
    }
}

/// The paper-size example maps: the optimum against S-TIG. Run with
/// `--nocapture` to see the numbers.
#[test]
fn paper_maps_optimum_versus_s_tig() {
    let maps = [
        ("short_a", include_str!("../../../../../examples/maps/short_a.json")),
        ("dense_a", include_str!("../../../../../examples/maps/dense_a.json")),
        ("dense_b", include_str!("../../../../../examples/maps/dense_b.json")),
        ("utrap_a", include_str!("../../../../../examples/maps/utrap_a.json")),
        ("narrow_a", include_str!("../../../../../examples/maps/narrow_a.json")),
    ];
    for (name, text) in maps {
        let file = MapFile::from_json(text).unwrap();
        let s = Scene::new(file.map.clone()).unwrap();
        let opt = optimum(&s, file.start, file.goal);
        let stig = STig::default().plan(&s, file.start, file.goal, &Budget::default()).unwrap();
        let stig_len = length(&stig.waypoints);
        eprintln!(
            "{name}: optimum {:.3} m (polyline {:.3}, {} arcs, {} expansions, {:?}), S-TIG {stig_len:.3} m ({:?}), ratio {:.5}",
            opt.exact_length_m,
            length(&opt.polyline),
            opt.n_arcs,
            opt.stats.expansions,
            opt.stats.plan_time,
            stig.stats.plan_time,
            stig_len / opt.exact_length_m
        );
        assert!(
            opt.exact_length_m <= stig_len + 1e-6,
            "{name}: S-TIG {stig_len} beats {}",
            opt.exact_length_m
        );
    }
}
