//! The picture builder's tests: the XML it writes, and the pixels resvg
//! renders from it.

use super::*;
use crate::map::{Clearance, ObstacleId};

/// A minimal well-formedness check: tags nest and close, attribute
/// quotes pair up, and text holds no raw `<`, `>` or stray `&`. Returns
/// the element names in document order.
fn check_xml(doc: &str) -> Result<Vec<String>, String> {
    let mut stack: Vec<String> = Vec::new();
    let mut names = Vec::new();
    let mut rest = doc;
    let check_text = |text: &str| -> Result<(), String> {
        if text.contains('>') {
            return Err(format!("raw '>' in text {text:?}"));
        }
        let mut parts = text.split('&');
        parts.next();
        for part in parts {
            if !["amp;", "lt;", "gt;", "quot;", "apos;"].iter().any(|e| part.starts_with(e)) {
                return Err(format!("stray '&' in text {text:?}"));
            }
        }
        Ok(())
    };
    while let Some(open) = rest.find('<') {
        check_text(&rest[..open])?;
        let close = rest[open..].find('>').ok_or("unclosed tag")? + open;
        let tag = &rest[open + 1..close];
        rest = &rest[close + 1..];
        if tag.contains('<') {
            return Err(format!("'<' inside tag {tag:?}"));
        }
        if !tag.matches('"').count().is_multiple_of(2) {
            return Err(format!("unbalanced quotes in {tag:?}"));
        }
        if let Some(name) = tag.strip_prefix('/') {
            match stack.pop() {
                Some(open) if open == name => {}
                other => return Err(format!("</{name}> closes {other:?}")),
            }
        } else {
            let name = tag.split_whitespace().next().ok_or("empty tag")?.trim_end_matches('/').to_string();
            names.push(name.clone());
            if !tag.ends_with('/') {
                stack.push(name);
            }
        }
        for value in tag.split('"').skip(1).step_by(2) {
            check_text(value)?;
        }
    }
    check_text(rest)?;
    if let Some(open) = stack.pop() {
        return Err(format!("<{open}> never closed"));
    }
    Ok(names)
}

fn map(obstacles: Vec<Obstacle>) -> Map {
    Map {
        name: "t".into(),
        bounds: Bounds::from([0.0, 0.0, 200.0, 100.0]),
        safety_margin: 3.0,
        clearance: Clearance::Eq1,
        obstacles,
    }
}

fn obstacle(id: ObstacleId, x: f64, y: f64) -> Obstacle {
    Obstacle { id, x, y, a: 12.0, b: 5.0, theta: 0.4 }
}

fn full_picture() -> String {
    let m = map(vec![
        obstacle(ObstacleId::Int(0), 50.0, 50.0),
        obstacle(ObstacleId::Str("tower <7> & co".into()), 120.0, 40.0),
        obstacle(ObstacleId::Int(2), 160.0, 70.0),
    ]);
    let mut svg = Svg::new(m.bounds);
    svg.title("S-TIG on \"t\"");
    svg.obstacles(&m, Some(4.0));
    svg.highlight_obstacles(&[obstacle(ObstacleId::Int(9), 90.0, 80.0)], 3.0, Style::POPUP, "pop-up");
    let path = [Point::new(5.0, 5.0), Point::new(90.0, 30.0), Point::new(195.0, 95.0)];
    svg.polyline(&path, Style::RAW_PATH, "A* & <PRM>");
    svg.waypoints(&path, Style::RAW_PATH, "");
    svg.circle(Point::new(90.0, 30.0), 25.0, Style::SENSOR, "sensor range");
    svg.endpoints(path[0], path[2]);
    svg.legend_line("length 213.4 m, turning 0.81 rad");
    svg.finish()
}

#[test]
fn the_xml_check_catches_what_it_is_for() {
    assert_eq!(check_xml("<a><b/>x &amp; y</a>"), Ok(vec!["a".to_string(), "b".to_string()]));
    assert!(check_xml("<a><b></a>").is_err());
    assert!(check_xml("<a>").is_err());
    assert!(check_xml("<a>x & y</a>").is_err());
    assert!(check_xml("<a t=\"1>x</a>").is_err());
    assert!(check_xml("<a>1 < 2</a>").is_err());
}

#[test]
fn a_full_picture_is_well_formed_standalone_svg() {
    let doc = full_picture();
    let names = check_xml(&doc).unwrap_or_else(|e| panic!("{e}\n{doc}"));
    assert_eq!(names[0], "svg");
    assert!(doc.starts_with("<svg xmlns=\"http://www.w3.org/2000/svg\" viewBox="));
    for element in ["polyline", "ellipse", "circle", "text", "title", "clipPath", "line", "rect"] {
        assert!(names.iter().any(|n| n == element), "no <{element}>");
    }
    assert!(!doc.contains("NaN") && !doc.contains("inf"));
}

#[test]
fn each_obstacle_is_one_titled_group() {
    let doc = full_picture();
    assert_eq!(doc.matches("<g class=\"obstacle\">").count(), 3);
    assert_eq!(doc.matches("<g class=\"obstacle highlight\">").count(), 1);
    // Real, inflated and virtual ellipse per map obstacle; real and
    // inflated per highlighted one.
    assert_eq!(doc.matches("<ellipse").count(), 3 * 3 + 2);
    assert!(doc.contains("<title>obstacle 0: a = 12.0 m, b = 5.0 m, theta = 0.400 rad</title>"));
    assert!(doc.contains("<title>pop-up 9: a = 12.0 m"));
}

#[test]
fn text_is_escaped() {
    let doc = full_picture();
    assert!(doc.contains(">A* &amp; &lt;PRM&gt;</text>"));
    assert!(doc.contains("<title>obstacle &quot;tower &lt;7&gt; &amp; co&quot;: a = 12.0 m"));
    assert!(doc.contains("<title>S-TIG on &quot;t&quot;</title>"));
    assert!(!doc.contains("<PRM>") && !doc.contains("<7>"));
    assert_eq!(escape("a<b>&\"'"), "a&lt;b&gt;&amp;&quot;&apos;");
}

#[test]
fn y_is_flipped_and_x_shifted() {
    let svg = Svg::new(Bounds::from([100.0, -50.0, 300.0, 50.0]));
    assert_eq!(svg.project(Point::new(100.0, 50.0)), (0.0, 0.0), "top-left corner");
    assert_eq!(svg.project(Point::new(300.0, -50.0)), (200.0, 100.0), "bottom-right corner");
    let mut svg = svg;
    svg.polyline(&[Point::new(150.0, 50.0), Point::new(150.0, -50.0)], Style::SMOOTHED, "");
    let doc = svg.finish();
    assert!(doc.contains("points=\"50,0 50,100\""), "{doc}");
    // A world rotation counter-clockwise is clockwise on screen.
    let m = Map {
        name: String::new(),
        bounds: Bounds::from([0.0, 0.0, 100.0, 100.0]),
        safety_margin: 0.0,
        clearance: Clearance::Eq1,
        obstacles: vec![Obstacle { id: ObstacleId::Int(1), x: 10.0, y: 20.0, a: 5.0, b: 2.0, theta: 0.5 }],
    };
    let mut svg = Svg::new(m.bounds);
    svg.obstacles(&m, None);
    let doc = svg.finish();
    assert!(
        doc.contains("cx=\"10\" cy=\"80\" rx=\"5\" ry=\"2\" transform=\"rotate(-28.6479 10 80)\""),
        "{doc}"
    );
}

#[test]
fn legend_has_one_entry_per_label_and_the_metric_lines() {
    let mut svg = Svg::new(Bounds::from([0.0, 0.0, 100.0, 100.0]));
    for i in 0..3 {
        let pts = [Point::new(i as f64, 0.0), Point::new(50.0, 50.0)];
        svg.polyline(&pts, Style::planner("rrt-star"), "RRT*");
    }
    svg.polyline(&[Point::new(0.0, 0.0), Point::new(9.0, 9.0)], Style::planner("tangent-graph"), "TG");
    svg.legend_line("3 runs");
    let doc = svg.finish();
    assert_eq!(doc.matches("<polyline").count(), 4);
    assert_eq!(doc.matches(">RRT*</text>").count(), 1);
    assert_eq!(doc.matches(">TG</text>").count(), 1);
    assert!(doc.contains(">3 runs</text>"));
    check_xml(&doc).unwrap();
}

#[test]
fn sizes_follow_the_map_diagonal() {
    let small = Svg::new(Bounds::from([0.0, 0.0, 300.0, 400.0]));
    let big = Svg::new(Bounds::from([0.0, 0.0, 3000.0, 4000.0]));
    assert!((small.base_width_m() - 500.0 / 700.0).abs() < 1e-12);
    assert!((big.base_width_m() / small.base_width_m() - 10.0).abs() < 1e-12);
    let doc = Svg::new(Bounds::from([0.0, 0.0, 300.0, 400.0])).finish();
    assert!(doc.contains(&format!("stroke-width=\"{}\"", fmt_num(500.0 / 700.0, 2))), "{doc}");
}

#[test]
fn degenerate_input_draws_nothing_rather_than_garbage() {
    let mut svg = Svg::new(Bounds::from([0.0, 0.0, 10.0, 10.0]));
    svg.polyline(&[Point::new(1.0, 1.0)], Style::RAW_PATH, "one point");
    svg.polyline(
        &[Point::new(f64::NAN, 1.0), Point::new(2.0, 2.0), Point::new(3.0, 3.0)],
        Style::SMOOTHED,
        "",
    );
    svg.circle(Point::new(5.0, 5.0), f64::INFINITY, Style::SENSOR, "");
    let doc = svg.finish();
    check_xml(&doc).unwrap();
    assert_eq!(doc.matches("<polyline").count(), 1);
    assert!(doc.contains("points=\"2,8 3,7\""));
    assert!(!doc.contains("one point"), "no legend entry for a path that is not drawn");
    assert!(!doc.contains("NaN") && !doc.contains("inf"));
}

#[test]
fn numbers_are_short_and_never_negative_zero() {
    assert_eq!(fmt_num(1.5000, 3), "1.5");
    assert_eq!(fmt_num(-0.0001, 2), "0");
    assert_eq!(fmt_num(12.0, 0), "12");
    assert_eq!(fmt_num(-1.23456, 2), "-1.23");
}

#[test]
fn absent_things_get_no_legend_entry() {
    let mut svg = Svg::new(Bounds::from([0.0, 0.0, 100.0, 100.0]));
    svg.obstacles(&map(Vec::new()), Some(4.0));
    svg.highlight_obstacles(&[], 3.0, Style::POPUP, "pop-up obstacle");
    svg.numbered_obstacles(&[], 3, 3.0, "sensed first", "sensed last");
    svg.numbered_dots(&[(Point::new(f64::NAN, 1.0), 0)], 1, "where sensed");
    svg.waypoints(&[Point::new(f64::INFINITY, 0.0)], Style::RAW_PATH, "waypoints");
    svg.circle(Point::new(5.0, 5.0), 0.0, Style::SENSOR, "sensor range");
    svg.mark(Point::new(f64::NAN, 0.0), "r = 1 m", Style::TURN_MARK, "tight turn");
    svg.polyline(&[], Style::SMOOTHED, "smoothed path");
    let doc = svg.finish();
    check_xml(&doc).unwrap();
    for label in [
        "obstacle",
        "safety margin",
        "virtual ellipse",
        "pop-up",
        "sensed",
        "waypoints",
        "sensor range",
        "tight turn",
        "smoothed path",
    ] {
        assert!(!doc.contains(&format!(">{label}")), "{label} is in the legend: {doc}");
    }
    assert!(!doc.contains("class=\"legend\""), "an empty legend draws no box");
}

#[test]
fn axes_have_round_ticks_in_metres_and_a_scale_bar() {
    let svg = Svg::new(Bounds::from([-130.0, 20.0, 470.0, 320.0]));
    let doc = svg.finish();
    check_xml(&doc).unwrap();
    // 600 m wide: ticks every 100 m on x from -100 to 400, on y 100 to 300.
    for label in ["-100", "0", "100", "400"] {
        assert!(doc.contains(&format!("text-anchor=\"middle\">{label}</text>")), "x tick {label}: {doc}");
    }
    for label in ["100", "200", "300"] {
        assert!(doc.contains(&format!("text-anchor=\"end\">{label}</text>")), "y tick {label}");
    }
    assert!(!doc.contains(">500</text>") && !doc.contains(">-200</text>"));
    assert!(doc.contains(">x (m)</text>") && doc.contains(">y (m)</text>"));
    // A quarter of 600 m rounds down to 100 m.
    assert!(doc.contains("<title>scale bar: 100 m</title>"), "{doc}");
}

#[test]
fn numbered_obstacles_and_dots_carry_their_step() {
    let m = map(vec![obstacle(ObstacleId::Int(4), 50.0, 50.0), obstacle(ObstacleId::Int(5), 150.0, 50.0)]);
    let mut svg = Svg::new(m.bounds);
    svg.numbered_obstacles(&[(&m.obstacles[0], 0), (&m.obstacles[1], 2)], 3, 3.0, "first", "last");
    svg.numbered_dots(&[(Point::new(40.0, 10.0), 0), (Point::new(140.0, 10.0), 2)], 3, "where sensed");
    let doc = svg.finish();
    check_xml(&doc).unwrap();
    assert!(doc.contains("<title>obstacle 4: a = 12.0 m, b = 5.0 m, theta = 0.400 rad (step 1)</title>"));
    assert!(doc.contains("<title>obstacle 5: a = 12.0 m, b = 5.0 m, theta = 0.400 rad (step 3)</title>"));
    assert!(doc.contains(">3</text>") && doc.contains(">1</text>"));
    assert!(
        doc.contains(">first</text>") && doc.contains(">last</text>") && doc.contains(">where sensed</text>")
    );
    assert!(
        doc.contains(Style::sequence(0, 3).fill.unwrap())
            && doc.contains(Style::sequence(2, 3).fill.unwrap())
    );
}

/// Renders `doc` with resvg (without fonts: text is not drawn, every shape
/// is): the pixmap at the document's own size.
fn render(doc: &str) -> resvg::tiny_skia::Pixmap {
    let tree = resvg::usvg::Tree::from_str(
        doc,
        &resvg::usvg::Options::default(),
        &resvg::usvg::Resolvers::default(),
    )
    .unwrap_or_else(|e| panic!("resvg cannot read the picture: {e}"));
    let size = tree.size().to_int_size();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(size.width(), size.height()).expect("a nonzero size");
    resvg::render(&tree, resvg::tiny_skia::Transform::default(), &mut pixmap.as_mut());
    pixmap
}

/// How many pixels are exactly `rgb` (opaque).
fn count_colour(pixmap: &resvg::tiny_skia::Pixmap, rgb: [u8; 3]) -> usize {
    pixmap.pixels().iter().filter(|p| p.alpha() == 255 && [p.red(), p.green(), p.blue()] == rgb).count()
}

fn rgb(hex: &str) -> [u8; 3] {
    let v = u32::from_str_radix(hex.trim_start_matches('#'), 16).expect("a #rrggbb colour");
    [(v >> 16) as u8, (v >> 8) as u8, v as u8]
}

#[test]
fn a_rendered_picture_is_not_blank() {
    let pixmap = render(&full_picture());
    let (w, h) = (pixmap.width() as usize, pixmap.height() as usize);
    let background = [rgb("#ffffff"), rgb("#fbfbf8")];
    let drawn = pixmap
        .pixels()
        .iter()
        .filter(|p| p.alpha() != 255 || !background.contains(&[p.red(), p.green(), p.blue()]))
        .count();
    // Three obstacles, a pop-up, a path, a sensor circle, axes and legend
    // boxes: well over 2 % of the picture.
    assert!(drawn * 50 > w * h, "{drawn} of {w} x {h} pixels drawn");
    assert!(count_colour(&pixmap, rgb(OBSTACLE_FILL)) > 1000, "obstacles are filled");
}

#[test]
fn a_long_legend_wraps_instead_of_widening_the_picture() {
    let picture = |label: &str, note: &str| {
        let m = map(vec![obstacle(ObstacleId::Int(0), 50.0, 50.0)]);
        let mut svg = Svg::new(m.bounds);
        svg.title(note);
        svg.obstacles(&m, None);
        svg.polyline(&[Point::new(5.0, 5.0), Point::new(195.0, 95.0)], Style::planner("s-tig"), label);
        svg.legend_line(note);
        svg.finish()
    };
    let short = render(&picture("s-tig", "C14"));
    let long_word = "x".repeat(400);
    let long = render(&picture(
        &format!("s-tig: {}", "a very long label that goes on ".repeat(40)),
        &format!("rrt-star-shortcut: N/A ({long_word} {})", "no path within the budget ".repeat(30)),
    ));
    assert_eq!(long.width(), short.width(), "the legend wraps, the picture stays as wide");
    assert!(long.height() > short.height(), "a longer legend is taller");
    // The map is 1000 px across; axes and the legend column add a bounded
    // amount.
    assert!((1000..=1800).contains(&short.width()), "{} px", short.width());
    let doc = picture("s-tig", &long_word);
    let widest_text = doc
        .split("<text")
        .skip(1)
        .filter_map(|t| t.split_once('>').and_then(|(_, rest)| rest.split_once("</text>")).map(|(s, _)| s))
        .map(|s| s.chars().count())
        .max()
        .unwrap();
    assert!(widest_text < 60, "a 400-character word is cut into lines, longest {widest_text}");
}

#[test]
fn two_planners_paths_differ_in_the_rendered_pixels() {
    let mut svg = Svg::new(Bounds::from([0.0, 0.0, 200.0, 100.0]));
    svg.polyline(&[Point::new(10.0, 25.0), Point::new(190.0, 25.0)], Style::planner("s-tig"), "s-tig");
    svg.polyline(
        &[Point::new(10.0, 75.0), Point::new(190.0, 75.0)],
        Style::planner("s-tig-paper"),
        "s-tig-paper",
    );
    let pixmap = render(&svg.finish());
    let (a, b) = (rgb(Style::planner("s-tig").stroke), rgb(Style::planner("s-tig-paper").stroke));
    assert_ne!(a, b);
    // Each 180 m line is about 900 px long and over 3 px wide.
    assert!(count_colour(&pixmap, a) > 1500, "s-tig: {}", count_colour(&pixmap, a));
    assert!(count_colour(&pixmap, b) > 1500, "s-tig-paper: {}", count_colour(&pixmap, b));
}

#[test]
fn a_mark_is_drawn_in_its_colour() {
    let mut svg = Svg::new(Bounds::from([0.0, 0.0, 200.0, 100.0]));
    svg.mark(Point::new(100.0, 50.0), "r = 2.0 m < 5 m", Style::TURN_MARK, "turn below the minimum radius");
    let doc = svg.finish();
    assert!(doc.contains("<title>r = 2.0 m &lt; 5 m</title>"));
    let pixmap = render(&doc);
    // The ring on the map and its legend swatch.
    assert!(count_colour(&pixmap, rgb(Style::TURN_MARK.stroke)) > 100);
}
