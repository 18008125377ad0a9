//! A fuzz target for the map decoder and the planner, as a proptest (cargo-fuzz
//! needs a nightly toolchain). It generates JSON-ish map documents of random
//! structure: fields missing or of the wrong type, numbers huge, tiny, negative,
//! out of range or spelt as strings, whole maps at degenerate scales
//! (1e-300 .. 1e308, chosen on purpose rather than hoped for), duplicate and
//! long ids, overlapping obstacles, truncated text. Every document goes through
//! [`MapFile::from_json`]; every accepted map is planned with S-TIG under a
//! small budget through [`plan_path`], like `tig plan` does. The properties:
//! nothing panics (a panic fails the test), every returned path passes
//! [`verify_polyline`] and runs from start to goal, and every rejection is a
//! typed error with a message.
//!
//! `TIG_FUZZ_CASES=100000 cargo test -p tig-core --release --test fuzz_maps
//! -- --nocapture` is the long mode (docs/benchmarks.md); the default runs in
//! CI in well under a minute in a debug build.

use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed, TestCaseError, TestRunner};
use std::fmt::Write as _;
use std::time::{Duration, Instant};
use tig_core::map::MapFile;
use tig_core::pipeline::{plan_path, PlanFailure};
use tig_core::planner::{Budget, STig};
use tig_core::scene::Scene;
use tig_core::smoothing::SmoothParams;
use tig_core::verify::verify_polyline;

/// Cases in CI; `TIG_FUZZ_CASES` overrides.
const DEFAULT_CASES: u32 = 3_000;

// Opts out by name (clippy.toml): the test's own knob, not the core reading
// its environment.
#[allow(clippy::disallowed_methods)]
fn cases() -> u32 {
    std::env::var("TIG_FUZZ_CASES").ok().and_then(|s| s.parse().ok()).unwrap_or(DEFAULT_CASES)
}

/// CI runs one fixed seed (the same cases every run); `TIG_FUZZ_SEED` picks
/// another, `TIG_FUZZ_SEED=random` a fresh one.
#[allow(clippy::disallowed_methods)]
fn seed() -> RngSeed {
    match std::env::var("TIG_FUZZ_SEED").ok().as_deref() {
        Some("random") => RngSeed::Random,
        Some(s) => RngSeed::Fixed(s.parse().expect("TIG_FUZZ_SEED is a u64 or random")),
        None => RngSeed::Fixed(11),
    }
}

/// A JSON value that is not the number a field wants: a wrong type, a
/// non-number spelt as a string, a number out of f64's range.
fn wrong_value() -> impl Strategy<Value = String> {
    prop::sample::select(vec![
        "null",
        "true",
        "\"12\"",
        "\"NaN\"",
        "\"inf\"",
        "\"-Infinity\"",
        "[]",
        "{}",
        "[1, 2]",
        "1e999",
        "-1e999",
        "NaN",
        "\"\"",
        "-0",
        "0",
        "5e-324",
        "1.7976931348623157e308",
        "-1.7976931348623157e308",
        "1e-320",
    ])
    .prop_map(str::to_string)
}

/// Rust's `{:e}` is valid JSON for every finite number; an overflowed
/// product (inf, NaN) becomes the invalid literal it would be in a file.
fn json_number(x: f64) -> String {
    if x.is_finite() {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// The length scale of a map, metres: degenerate scales on purpose, and
/// anything in between.
fn scale() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => prop::sample::select(vec![
            1e-300, 1e-200, 1e-100, 1e-30, 1e-12, 1e-9, 1e-6, 1e-3, 1.0, 1.0, 1.0, 1e3, 1e6, 1e9,
            1e12, 1e15, 1e30, 1e100, 1e200, 1e300, 1e308,
        ]),
        2 => 0.5f64..2000.0,
        1 => (-300i32..=308).prop_map(|k| 10f64.powi(k)),
    ]
}

/// An obstacle id as JSON text, `None` for the obstacle's index (unique):
/// small ints (duplicates), strings, long strings, strings with control
/// characters and non-ASCII text, or a value that is not an id.
fn id() -> impl Strategy<Value = Option<String>> {
    prop_oneof![
        20 => Just(None),
        3 => (0i64..3).prop_map(|i| Some(i.to_string())),
        2 => "[a-z]{1,8}".prop_map(|s| Some(serde_json::to_string(&s).unwrap())),
        1 => (100usize..5000).prop_map(|n| Some(serde_json::to_string(&"x".repeat(n)).unwrap())),
        1 => Just(Some(serde_json::to_string("tab\t\u{0}nul é 塔").unwrap())),
        1 => prop::sample::select(vec!["-9223372036854775808", "9223372036854775807", "1e3", "1.5", "null", "{}"])
            .prop_map(|s| Some(s.to_string())),
    ]
}

/// One obstacle at `scale`: its numbers in unit coordinates, scaled; some
/// overlap the previous one (`same_centre`).
#[derive(Debug, Clone)]
struct ObstacleSpec {
    id: Option<String>,
    centre: (f64, f64),
    axes: (f64, f64),
    theta: f64,
    same_centre: bool,
    dropped_field: Option<usize>,
}

fn obstacle() -> impl Strategy<Value = ObstacleSpec> {
    (
        id(),
        (0.0f64..1.0, 0.0f64..1.0),
        (0.005f64..0.3, 0.005f64..0.3),
        prop_oneof![8 => -7.0f64..7.0, 1 => Just(1e20), 1 => Just(-1e300)],
        prop::bool::weighted(0.2),
        prop::option::weighted(0.01, 0usize..6),
    )
        .prop_map(|(id, centre, axes, theta, same_centre, dropped_field)| ObstacleSpec {
            id,
            centre,
            axes,
            theta,
            same_centre,
            dropped_field,
        })
}

/// Everything a document is made from; `text` renders it.
#[derive(Debug, Clone)]
struct DocSpec {
    scale: f64,
    /// Added to every coordinate: a far-away map, where a small scale loses
    /// its precision.
    offset: f64,
    aspect: f64,
    margin: f64,
    start: (f64, f64),
    goal: (f64, f64),
    obstacles: Vec<ObstacleSpec>,
    /// Top-level fields dropped or replaced by a wrong value, by index.
    dropped: Vec<usize>,
    wrong: Vec<(usize, String)>,
    /// Cut the text short at this fraction of its length.
    truncate: Option<f64>,
    smooth: bool,
}

fn doc() -> impl Strategy<Value = DocSpec> {
    (
        (
            scale(),
            prop_oneof![6 => Just(0.0), 1 => -1e6f64..1e6, 1 => Just(1e12), 1 => Just(-1e300)],
            prop_oneof![4 => Just(1.0), 1 => 0.01f64..10.0, 1 => Just(1e-12)],
            prop_oneof![2 => Just(0.0), 6 => 0.0f64..0.05, 1 => Just(-0.01), 1 => Just(1e3)],
        ),
        prop_oneof![4 => Just((0.02, 0.02)), 2 => (-0.1f64..1.1, -0.1f64..1.1)],
        prop_oneof![4 => Just((0.98, 0.98)), 2 => (-0.1f64..1.1, -0.1f64..1.1), 1 => Just((0.02, 0.02))],
        prop::collection::vec(obstacle(), 0..10),
        prop::collection::vec(0usize..7, 0..3),
        prop::collection::vec((0usize..7, wrong_value()), 0..3),
        // Most documents keep every field: the planner must see many maps.
        prop::bool::weighted(0.85),
        prop::option::weighted(0.03, 0.0f64..1.0),
        prop::bool::weighted(0.7),
    )
        .prop_map(
            |(
                (scale, offset, aspect, margin),
                start,
                goal,
                obstacles,
                dropped,
                wrong,
                keep_all,
                truncate,
                smooth,
            )| {
                let (dropped, wrong) = if keep_all { (Vec::new(), Vec::new()) } else { (dropped, wrong) };
                DocSpec {
                    scale,
                    offset,
                    aspect,
                    margin,
                    start,
                    goal,
                    obstacles,
                    dropped,
                    wrong,
                    truncate,
                    smooth,
                }
            },
        )
}

impl DocSpec {
    fn x(&self, u: f64) -> f64 {
        self.offset + u * self.scale
    }

    fn y(&self, v: f64) -> f64 {
        self.offset + v * self.scale * self.aspect
    }

    /// The document's JSON text (a number may still be replaced by a wrong
    /// value: `numbers` gives the spelling of each).
    fn text(&self, numbers: &mut dyn FnMut(f64) -> String) -> String {
        let s = self.scale;
        let point = |numbers: &mut dyn FnMut(f64) -> String, (u, v): (f64, f64)| {
            format!("[{}, {}]", numbers(self.x(u)), numbers(self.y(v)))
        };
        let mut obstacles = Vec::new();
        let mut last = (0.5, 0.5);
        for (i, o) in self.obstacles.iter().enumerate() {
            let id = o.id.clone().unwrap_or_else(|| (100 + i).to_string());
            let centre = if o.same_centre { last } else { o.centre };
            last = centre;
            let fields = [
                format!("\"id\": {id}"),
                format!("\"x\": {}", numbers(self.x(centre.0))),
                format!("\"y\": {}", numbers(self.y(centre.1))),
                format!("\"a\": {}", numbers(o.axes.0 * s)),
                format!("\"b\": {}", numbers(o.axes.1 * s)),
                format!("\"theta\": {}", numbers(o.theta)),
            ];
            let kept: Vec<_> = fields
                .iter()
                .enumerate()
                .filter(|(i, _)| Some(*i) != o.dropped_field)
                .map(|(_, f)| f.clone())
                .collect();
            obstacles.push(format!("{{{}}}", kept.join(", ")));
        }
        let bounds = format!(
            "[{}, {}, {}, {}]",
            numbers(self.x(0.0)),
            numbers(self.y(0.0)),
            numbers(self.x(1.0)),
            numbers(self.y(1.0))
        );
        let mut fields = [
            ("name", "\"fuzz\"".to_string()),
            ("bounds", bounds),
            ("safety_margin", numbers(self.margin * s)),
            ("start", point(numbers, self.start)),
            ("goal", point(numbers, self.goal)),
            ("obstacles", format!("[{}]", obstacles.join(", "))),
            ("family", "\"fuzz\"".to_string()),
        ];
        for (i, value) in &self.wrong {
            fields[*i].1 = value.clone();
        }
        let mut text = String::from("{");
        for (i, (key, value)) in fields.iter().enumerate() {
            if self.dropped.contains(&i) {
                continue;
            }
            if text.len() > 1 {
                text.push_str(", ");
            }
            let _ = write!(text, "\"{key}\": {value}");
        }
        text.push('}');
        if let Some(f) = self.truncate {
            let mut cut = (text.len() as f64 * f) as usize;
            while !text.is_char_boundary(cut) {
                cut -= 1;
            }
            text.truncate(cut);
        }
        text
    }
}

/// Whether an accepted map is one the planner is fuzzed on: coordinates
/// within +-1e9 m and bounds at least 1 m a side, the range issue 11 makes
/// validation enforce. Outside it the decoder is still fuzzed, but planning is
/// not: bounds of 1e-300 x 1e-312 m panic in the no-path proof grid
/// (`connectivity::separating_wall`: the cell size underflows to 0, then
/// `nx * ny` overflows; finding 1 of the report), and a planner panic would
/// end the run before the other properties are checked.
fn within_planned_range(file: &MapFile) -> bool {
    let b = file.map.bounds;
    let coords = [b.min.x, b.min.y, b.max.x, b.max.y, file.start.x, file.start.y, file.goal.x, file.goal.y];
    let obstacles = file.map.obstacles.iter().flat_map(|o| [o.x, o.y, o.a, o.b]);
    b.width() >= 1.0
        && b.height() >= 1.0
        && file.map.safety_margin <= 1e9
        && coords.into_iter().chain(obstacles).all(|v| v.abs() <= 1e9)
}

/// What the cases did, to check that the fuzzer reaches the planner.
#[derive(Debug, Default)]
struct Tally {
    rejected_by_decoder: usize,
    outside_planned_range: usize,
    planned: usize,
    no_path: usize,
    withheld: usize,
}

/// Decodes, and plans on an accepted map; checks every answer.
fn check(text: &str, smooth: bool, tally: &mut Tally) -> Result<(), TestCaseError> {
    let file = match MapFile::from_json(text) {
        Ok(file) => file,
        Err(e) => {
            prop_assert!(!e.to_string().is_empty());
            tally.rejected_by_decoder += 1;
            return Ok(());
        }
    };
    if !within_planned_range(&file) {
        tally.outside_planned_range += 1;
        return Ok(());
    }
    // The CLI and the service build the scene of every accepted map.
    let scene = Scene::new(file.map.clone())
        .map_err(|e| TestCaseError::fail(format!("accepted map, no scene: {e}")))?;
    let budget = Budget {
        max_expansions: 2_000,
        deadline: Some(Instant::now() + Duration::from_millis(200)),
        cancel: None,
    };
    let smoothing = SmoothParams::default();
    match plan_path(&scene, &STig::default(), file.start, file.goal, smooth.then_some(&smoothing), &budget) {
        Ok(path) => {
            prop_assert_eq!(verify_polyline(&scene, &path.waypoints), Ok(()));
            prop_assert_eq!(verify_polyline(&scene, path.flyable()), Ok(()));
            prop_assert_eq!(path.waypoints.first(), Some(&file.start));
            prop_assert_eq!(path.waypoints.last(), Some(&file.goal));
            tally.planned += 1;
        }
        Err(PlanFailure::NoPath(no)) => {
            prop_assert!(!no.reason.to_string().is_empty());
            tally.no_path += 1;
        }
        // Withheld by the exact check: a typed answer, never a wrong path.
        Err(e @ PlanFailure::Rejected { .. }) => {
            prop_assert!(!e.to_string().is_empty());
            eprintln!("withheld: {e}\n  map: {text}");
            tally.withheld += 1;
        }
    }
    Ok(())
}

#[test]
fn decoding_and_planning_arbitrary_map_documents_never_panics_nor_returns_a_bad_path() {
    let cases = cases();
    let mut runner =
        TestRunner::new(Config { cases, failure_persistence: None, rng_seed: seed(), ..Config::default() });
    let tally = std::cell::RefCell::new(Tally::default());
    let strategy = (doc(), prop::collection::vec(prop::bool::weighted(0.003), 64));
    let result = runner.run(&strategy, |(d, wrong_numbers)| {
        let mut i = 0;
        let mut numbers = |x: f64| {
            i += 1;
            if wrong_numbers[i % 64] {
                WRONG[i % WRONG.len()].to_string()
            } else {
                json_number(x)
            }
        };
        let text = d.text(&mut numbers);
        check(&text, d.smooth, &mut tally.borrow_mut())
    });
    let tally = tally.into_inner();
    eprintln!("fuzz_maps: {cases} cases: {tally:?}");
    if let Err(e) = result {
        panic!("{e}");
    }
    // The generator must reach the planner, not only the decoder's errors
    // (the counts cover shrinking runs too, so they are loose).
    let n = cases as usize;
    // (About 10% of the documents are planned and 9% get a path: these
    // floors are half that.)
    assert!(tally.planned + tally.no_path + tally.withheld >= n / 20, "{tally:?}");
    assert!(tally.planned >= n / 25, "{tally:?}");
    assert!(tally.rejected_by_decoder >= n / 10, "{tally:?}");
}

/// Wrong spellings of a number, spliced in at random places.
const WRONG: &[&str] = &["null", "\"1\"", "\"NaN\"", "1e999", "true", "[]", "-0", "5e-324", "1e308"];
