//! `tig bench paper`: the paper's 32 cases (section 5.3, tables 2-4) on
//! seeded maps, every planner on every static case, D-TIG and the dynamic
//! baselines on the dynamic ones; tables laid out like the paper's, the
//! summary in its form, JSON, CSV and one SVG per case (the command line
//! writes them into `--out`).
//!
//! Cases and seeds: case `Ck` uses seed `k` of its family: C1-C4 short,
//! C5-C8 large, C9-C12 sparse, C13-C16 dense (table 2), and the same order
//! for C17-C32 (tables 3 and 4). Table 3 flies the unknown map (Algorithm
//! 3); table 4 the known map with three pop-ups across the S-TIG path
//! (`popups_across_path`, sensor range 60 m).
//!
//! Every case is planned under the paper's Eq. 1 (`eq1`, pinned in
//! [`case_map`]), whatever the default clearance model, so the tables stay
//! the paper's and comparable with it.
//!
//! Budgets (fixed, so the whole run stays well inside 10 minutes on two
//! cores): A* 1 m grid, at most 4,000,000 cells and expansions; PRM 1,500
//! samples, 12 neighbours, seed 1; RRT* 3,000 iterations, step 3 % of the
//! map diagonal, seed 1; APF at most 4 times the straight distance in 1 m
//! steps. Times are each planner's own `plan_time` (the median of up to five
//! runs when a run takes under 20 ms); paths are the raw planner output,
//! checked by the exact verifier in the same run.

use crate::points_json;
use crate::stats::{fixed, quantile};
use serde_json::json;
use std::fmt::Write as _;
use std::time::{Duration, Instant};
use tig_core::dynamic::{
    fly_with_planner, popups_across_path, simulate, FlightError, Mode, Outcome, SimError, SimParams,
};
use tig_core::geometry::Point;
use tig_core::map::{Clearance, MapFile};
use tig_core::mapgen::{generate, Family};
use tig_core::metrics::tightest_turn;
use tig_core::pipeline::{plan_path, PlanFailure};
use tig_core::planner::{AStar, Apf, Appatt, Budget, Planner, PlannerKind, STig};
use tig_core::scene::Scene;
use tig_core::smoothing::SmoothParams;
use tig_core::svg::{Style, Svg};

/// The static planners of table 2, in column order (the paper's six first).
pub const STATIC: [PlannerKind; 10] = [
    PlannerKind::STig,
    PlannerKind::AStar,
    PlannerKind::Prm,
    PlannerKind::RrtStar,
    PlannerKind::Appatt,
    PlannerKind::TangentGraph,
    PlannerKind::PrmShortcut,
    PlannerKind::RrtStarShortcut,
    PlannerKind::STigPaper,
    PlannerKind::Apf,
];

pub const FAMILIES: [Family; 4] = [Family::Short, Family::Large, Family::Sparse, Family::Dense];

/// One planner's result on one case.
#[derive(Clone)]
pub struct Cell {
    pub case: usize,
    pub table: &'static str,
    pub family: Family,
    pub planner: &'static str,
    pub path: Option<Vec<Point>>,
    pub length_m: f64,
    pub time: Duration,
    pub turning_rad: f64,
    pub reason: Option<String>,
    /// A* only: grid build and search times.
    pub grid_search: Option<(Duration, Duration)>,
}

impl Cell {
    /// Whether the planner found a path.
    pub fn ok(&self) -> bool {
        self.path.is_some()
    }
}

/// The family of case `Ck` (1 to 32).
pub fn family_of(case: usize) -> Family {
    FAMILIES[((case - 1) % 16) / 4]
}

fn time_planner(
    scene: &Scene,
    planner: &dyn Planner,
    file: &MapFile,
) -> (Result<Vec<Point>, String>, Duration) {
    let mut times = Vec::new();
    let mut result = Err(String::new());
    for run in 0..5 {
        let r = plan_path(scene, planner, file.start, file.goal, None, &Budget::default());
        let t = match &r {
            Ok(p) => p.plan_time,
            Err(PlanFailure::NoPath(no)) => no.stats.plan_time,
            Err(PlanFailure::Rejected { .. }) => Duration::ZERO,
        };
        times.push(t);
        result = match r {
            Ok(p) => Ok(p.waypoints),
            Err(e) => Err(e.to_string()),
        };
        if run == 0 && t >= Duration::from_millis(20) {
            break;
        }
    }
    times.sort();
    (result, quantile(&times, 0.5).expect("at least one run"))
}

/// Case `Ck`'s map: seed `k` of its family, under the paper's Eq. 1.
pub fn case_map(case: usize) -> MapFile {
    let mut file = generate(family_of(case), case as u64);
    file.map.clearance = Clearance::Eq1;
    file
}

/// Every planner of table 2 on static case `case` (1 to 16).
pub fn run_static_case(case: usize) -> (MapFile, Vec<Cell>) {
    run_static_planners(case, &STATIC)
}

/// `planners` on static case `case`, in that order.
pub fn run_static_planners(case: usize, planners: &[PlannerKind]) -> (MapFile, Vec<Cell>) {
    let family = family_of(case);
    let file = case_map(case);
    let scene = Scene::new(file.map.clone()).expect("generated maps are valid");
    let mut cells = Vec::new();
    for &kind in planners {
        let (name, planner) = (kind.name(), kind.planner());
        let (r, time) = time_planner(&scene, planner.as_ref(), &file);
        let grid_search = (name == "astar").then(|| {
            let g = AStar::default().plan_timed(&scene, file.start, file.goal, &Budget::default());
            (g.grid_time, g.search_time)
        });
        cells.push(cell(case, "2", family, name, r, time, grid_search));
    }
    (file, cells)
}

fn cell(
    case: usize,
    table: &'static str,
    family: Family,
    planner: &'static str,
    r: Result<Vec<Point>, String>,
    time: Duration,
    grid_search: Option<(Duration, Duration)>,
) -> Cell {
    match r {
        Ok(path) => Cell {
            case,
            table,
            family,
            planner,
            length_m: tig_core::metrics::length(&path),
            turning_rad: tig_core::metrics::turning(&path),
            path: Some(path),
            time,
            reason: None,
            grid_search,
        },
        Err(reason) => Cell {
            case,
            table,
            family,
            planner,
            path: None,
            length_m: f64::NAN,
            turning_rad: f64::NAN,
            time,
            reason: Some(reason),
            grid_search,
        },
    }
}

fn outcome_result(outcome: &Outcome, trajectory: &[Point]) -> Result<Vec<Point>, String> {
    match outcome {
        Outcome::Reached => Ok(trajectory.to_vec()),
        Outcome::Unreachable { reason, .. } => Err(reason.clone()),
        Outcome::Collision { obstacle, .. } => Err(format!("collided with obstacle {obstacle}")),
    }
}

/// A dynamic case whose flight could not run.
#[derive(Debug, thiserror::Error)]
#[error("C{case}: {source}")]
pub struct PaperError {
    pub case: usize,
    pub source: SimError,
}

/// D-TIG and the baselines on one dynamic case (17 to 32), in one mode
/// (unknown: table 3; partial, pop-ups: table 4).
pub fn run_dynamic_case(
    case: usize,
    mode: Mode,
) -> Result<(MapFile, Vec<tig_core::map::Obstacle>, Vec<Cell>), PaperError> {
    let family = family_of(case);
    let file = case_map(case);
    let mut params = SimParams { mode, ..SimParams::default() };
    params.flight.smoothing = Some(SmoothParams::default());
    let popups =
        if mode == Mode::Partial { popups_across_path(&file, params.sensor_range_m, 3) } else { Vec::new() };
    let table = if mode == Mode::Unknown { "3" } else { "4" };
    let mut cells = Vec::new();
    // D-TIG: the initial S-TIG plan on the known map plus every replan.
    let known = params.sensor().known_before_sensing(&file.map);
    let t = Instant::now();
    let known = Scene::new(known).map_err(|e| PaperError { case, source: FlightError::from(e).into() })?;
    let _ = STig::default().plan(&known, file.start, file.goal, &Budget::default());
    let initial = t.elapsed();
    let r = simulate(&file, &popups, &params).map_err(|source| PaperError { case, source })?;
    let time = initial + r.replans.iter().map(|e| e.replan_time).sum::<Duration>();
    cells.push(cell(case, table, family, "d-tig", outcome_result(&r.outcome, &r.trajectory), time, None));
    let raw = SimParams { mode, ..SimParams::default() };
    let baselines: Vec<(&'static str, Box<dyn Planner>)> = match mode {
        Mode::Unknown => vec![("apf", Box::new(Apf::default())), ("appatt", Box::new(Appatt))],
        Mode::Partial | Mode::Known => vec![("appatt", Box::new(Appatt))],
    };
    for (name, planner) in baselines {
        let f = fly_with_planner(&file, &popups, &raw, planner.as_ref(), &Budget::default())
            .map_err(|source| PaperError { case, source })?;
        cells.push(cell(
            case,
            table,
            family,
            name,
            outcome_result(&f.outcome, &f.trajectory),
            f.plan_time,
            None,
        ));
    }
    Ok((file, popups.into_iter().map(|p| p.obstacle).collect(), cells))
}

/// The SVG of one case: its obstacles, pop-ups and every planner's path in
/// the planner's own colour, each path's tightest turn ringed (the paths
/// are raw planner output or flown trajectories; no minimum turning radius
/// is asked of them).
pub fn svg_case(file: &MapFile, popups: &[tig_core::map::Obstacle], cells: &[Cell], title: &str) -> String {
    let mut svg = Svg::new(file.map.bounds);
    svg.title(title);
    svg.obstacles(&file.map, None);
    svg.highlight_obstacles(popups, file.map.safety_margin, Style::POPUP, "pop-up");
    // A raw path's corners are sharp; this window only separates them from
    // the chords of a flown (smoothed) trajectory.
    let window_m = 3.0;
    let mut rings = Vec::new();
    for c in cells {
        match &c.path {
            Some(p) => {
                let style = Style::planner(c.planner);
                svg.polyline(
                    p,
                    style,
                    &format!(
                        "{}: {:.1} m, {:.2} ms, turning {:.2} rad",
                        c.planner,
                        c.length_m,
                        c.time.as_secs_f64() * 1e3,
                        c.turning_rad
                    ),
                );
                if let Some(t) = tightest_turn(p, window_m) {
                    let note = match t.corner {
                        true => {
                            format!("{}: sharpest corner, {:.0} degrees", c.planner, t.turn_rad.to_degrees())
                        }
                        false => format!("{}: tightest turn, r = {:.1} m", c.planner, t.radius_m),
                    };
                    rings.push((t.at, note, style.with_width(1.2)));
                }
            }
            None => svg.legend_line(&format!("{}: N/A ({})", c.planner, c.reason.as_deref().unwrap_or(""))),
        }
    }
    // After the paths, so that the legend lists the paths first.
    for (at, note, style) in &rings {
        svg.ring(*at, note, *style, "ring: each path's tightest turn (no minimum turn radius set)");
    }
    svg.endpoints(file.start, file.goal);
    svg.finish()
}

fn fmt_cell(c: Option<&Cell>, f: impl Fn(&Cell) -> f64, prec: usize) -> String {
    match c {
        Some(c) if c.ok() => format!("{:.*}", prec, f(c) + 0.0),
        _ => "N/A".to_string(),
    }
}

/// One table in the paper's layout: a block of columns per metric.
fn table(out: &mut String, title: &str, cells: &[Cell], planners: &[&str], cases: &[usize]) {
    let _ = writeln!(out, "{title}");
    for (metric, unit) in [("path length", "m"), ("time", "ms"), ("sum of turning angles", "rad")] {
        let _ = writeln!(out, "  {metric} ({unit})");
        let mut head = format!("  {:<7} {:<5}", "map", "case");
        for p in planners {
            let _ = write!(head, " {p:>13}");
        }
        let _ = writeln!(out, "{head}");
        for &case in cases {
            let mut line = format!("  {:<7} C{:<4}", family_of(case).to_string(), case);
            for p in planners {
                let c = cells.iter().find(|c| c.case == case && c.planner == *p);
                let s = match metric {
                    "path length" => fmt_cell(c, |c| c.length_m, 2),
                    "time" => fmt_cell(c, |c| c.time.as_secs_f64() * 1e3, 3),
                    _ => fmt_cell(c, |c| c.turning_rad, 2),
                };
                let _ = write!(line, " {s:>13}");
            }
            let _ = writeln!(out, "{line}");
        }
    }
}

/// The paper's summary: how much lower S-TIG's (D-TIG's) length, time and
/// turning are than each planner's, in percent, averaged over the cases both
/// solved (negative: S-TIG is higher).
fn summary(
    out: &mut String,
    title: &str,
    cells: &[Cell],
    ours: &str,
    others: &[&str],
) -> Vec<serde_json::Value> {
    let _ = writeln!(out, "{title}");
    let _ = writeln!(
        out,
        "  {:<18} {:>6} {:>10} {:>10} {:>10}  {:>7}",
        "vs planner", "cases", "length %", "time %", "turning %", "N/A"
    );
    let mut rows = Vec::new();
    for other in others {
        let mut d = [Vec::new(), Vec::new(), Vec::new()];
        let mut na = 0;
        let cases: Vec<usize> = cells.iter().filter(|c| c.planner == *other).map(|c| c.case).collect();
        for case in cases {
            let o = cells.iter().find(|c| c.case == case && c.planner == *other).unwrap();
            let Some(s) = cells.iter().find(|c| c.case == case && c.planner == ours) else { continue };
            if !o.ok() {
                na += 1;
                continue;
            }
            if !s.ok() {
                continue;
            }
            let red = |a: f64, b: f64| if b > 0.0 { Some(100.0 * (b - a) / b) } else { None };
            d[0].extend(red(s.length_m, o.length_m));
            d[1].extend(red(s.time.as_secs_f64(), o.time.as_secs_f64()));
            d[2].extend(red(s.turning_rad, o.turning_rad));
        }
        let mean =
            |v: &Vec<f64>| if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 };
        let (l, t, r) = (mean(&d[0]), mean(&d[1]), mean(&d[2]));
        let _ = writeln!(
            out,
            "  {:<18} {:>6} {:>10} {:>10} {:>10}  {:>7}",
            other,
            d[0].len(),
            fixed(l, 2),
            fixed(t, 2),
            fixed(r, 2),
            na
        );
        rows.push(
            json!({"ours": ours, "vs": other, "cases": d[0].len(), "length_reduction_pct": nan_null(l),
            "time_reduction_pct": nan_null(t), "turning_reduction_pct": nan_null(r), "vs_failed": na}),
        );
    }
    rows
}

fn nan_null(x: f64) -> serde_json::Value {
    if x.is_finite() {
        json!(x)
    } else {
        serde_json::Value::Null
    }
}

/// The texts of a whole run: the tables and summaries, the CSV and the JSON
/// document.
#[derive(Debug, Clone)]
pub struct Report {
    /// Tables 2-4 and the summaries, as printed.
    pub text: String,
    pub csv: String,
    pub json: serde_json::Value,
}

/// Renders `all` (the cells of every case, in run order) and the run's
/// elapsed time.
pub fn render(all: &[Cell], elapsed: Duration) -> Report {
    let mut text = String::new();
    let t2: Vec<Cell> = all.iter().filter(|c| c.table == "2").cloned().collect();
    let t3: Vec<Cell> = all.iter().filter(|c| c.table == "3").cloned().collect();
    let t4: Vec<Cell> = all.iter().filter(|c| c.table == "4").cloned().collect();
    table(
        &mut text,
        "Table 2: static planners (C1-C16)",
        &t2,
        &STATIC.map(PlannerKind::name),
        &(1..=16).collect::<Vec<_>>(),
    );
    let _ = writeln!(text);
    table(
        &mut text,
        "Table 3: unknown map (C17-C32)",
        &t3,
        &["d-tig", "apf", "appatt"],
        &(17..=32).collect::<Vec<_>>(),
    );
    let _ = writeln!(text);
    table(
        &mut text,
        "Table 4: known map with pop-ups (C17-C32)",
        &t4,
        &["d-tig", "appatt"],
        &(17..=32).collect::<Vec<_>>(),
    );
    let _ = writeln!(text);
    let mut sums = summary(
        &mut text,
        "Summary, static: S-TIG's reduction relative to each planner (mean over cases both solved)",
        &t2,
        "s-tig",
        &STATIC.map(PlannerKind::name)[1..],
    );
    sums.extend(summary(
        &mut text,
        "Summary, unknown map: D-TIG's reduction",
        &t3,
        "d-tig",
        &["apf", "appatt"],
    ));
    sums.extend(summary(&mut text, "Summary, pop-ups: D-TIG's reduction", &t4, "d-tig", &["appatt"]));
    let _ = writeln!(
        text,
        "\n{} runs in {:.1} s, clearance model {} (the paper's)",
        all.len(),
        elapsed.as_secs_f64(),
        Clearance::Eq1
    );
    let mut csv = String::from(
        "case,table,family,planner,status,length_m,time_ms,turning_rad,grid_ms,search_ms,reason\n",
    );
    for c in all {
        let (g, s) = c.grid_search.map_or((String::new(), String::new()), |(g, s)| {
            (format!("{:.3}", g.as_secs_f64() * 1e3), format!("{:.3}", s.as_secs_f64() * 1e3))
        });
        let _ = writeln!(
            csv,
            "C{},{},{},{},{},{},{:.4},{},{},{},\"{}\"",
            c.case,
            c.table,
            c.family,
            c.planner,
            if c.ok() { "ok" } else { "na" },
            if c.ok() { format!("{:.4}", c.length_m) } else { String::new() },
            c.time.as_secs_f64() * 1e3,
            if c.ok() { format!("{:.4}", c.turning_rad) } else { String::new() },
            g,
            s,
            c.reason.as_deref().unwrap_or("").replace('"', "'"),
        );
    }
    let records: Vec<_> = all
        .iter()
        .map(|c| {
            json!({"case": format!("C{}", c.case), "table": c.table, "family": c.family.to_string(),
                "planner": c.planner, "status": if c.ok() { "ok" } else { "na" },
                "length_m": nan_null(c.length_m), "time_ms": c.time.as_secs_f64() * 1e3,
                "turning_rad": nan_null(c.turning_rad), "reason": c.reason,
                "grid_ms": c.grid_search.map(|g| g.0.as_secs_f64() * 1e3),
                "search_ms": c.grid_search.map(|g| g.1.as_secs_f64() * 1e3),
                "path": c.path.as_deref().map(points_json)})
        })
        .collect();
    let doc = json!({"clearance": Clearance::Eq1.name(), "results": records, "summary": sums,
        "elapsed_s": elapsed.as_secs_f64()});
    Report { text, csv, json: doc }
}

/// The slowest static run (table 2).
pub fn slowest_static(all: &[Cell]) -> Option<&Cell> {
    all.iter().filter(|c| c.table == "2").max_by_key(|c| c.time)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tig_core::verify::verify_polyline;

    #[test]
    fn cases_run_in_family_blocks_of_four() {
        assert_eq!(family_of(1), Family::Short);
        assert_eq!(family_of(8), Family::Large);
        assert_eq!(family_of(12), Family::Sparse);
        assert_eq!(family_of(16), Family::Dense);
        assert_eq!(family_of(17), Family::Short);
        assert_eq!(family_of(32), Family::Dense);
    }

    #[test]
    fn a_static_case_gives_one_verified_cell_per_planner_and_renders_in_every_format() {
        let planners = [PlannerKind::STig, PlannerKind::TangentGraph, PlannerKind::Appatt];
        let (file, cells) = run_static_planners(1, &planners);
        assert_eq!(file.map.clearance, Clearance::Eq1, "the paper's tables are planned under Eq. 1");
        assert_eq!(cells.iter().map(|c| c.planner).collect::<Vec<_>>(), ["s-tig", "tangent-graph", "appatt"]);
        let scene = Scene::new(file.map.clone()).unwrap();
        for c in &cells {
            assert_eq!((c.case, c.table, c.family), (1, "2", Family::Short));
            let path = c.path.as_ref().unwrap_or_else(|| panic!("{}: {:?}", c.planner, c.reason));
            verify_polyline(&scene, path).unwrap();
            assert_eq!((path[0], path[path.len() - 1]), (file.start, file.goal));
            assert_eq!(c.length_m, tig_core::metrics::length(path));
        }
        // The tangent graph is exact: nothing is shorter.
        assert!(
            cells[1].length_m <= cells[0].length_m + 1e-6 && cells[1].length_m <= cells[2].length_m + 1e-6
        );

        let report = render(&cells, Duration::from_secs(2));
        assert!(report.text.starts_with("Table 2: static planners (C1-C16)\n  path length (m)\n"));
        let row = report.text.lines().find(|l| l.starts_with("  short   C1 ")).expect("a C1 row");
        assert_eq!(row.split_whitespace().count(), 2 + STATIC.len());
        assert!(row.contains(&format!("{:.2}", cells[0].length_m)), "{row}");
        assert!(
            report.text.ends_with("\n3 runs in 2.0 s, clearance model eq1 (the paper's)\n"),
            "{}",
            report.text
        );
        assert_eq!(report.json["clearance"], "eq1");
        let mut csv = report.csv.lines();
        assert_eq!(
            csv.next(),
            Some("case,table,family,planner,status,length_m,time_ms,turning_rad,grid_ms,search_ms,reason")
        );
        assert!(csv.next().unwrap().starts_with("C1,2,short,s-tig,ok,"));
        assert_eq!(report.json["results"].as_array().unwrap().len(), 3);
        assert_eq!(report.json["results"][1]["planner"], "tangent-graph");
        assert_eq!(report.json["elapsed_s"], 2.0);
        let svg = svg_case(&file, &[], &cells, "C1 (short)");
        assert!(svg.contains("C1 (short)") && svg.contains("tangent-graph"));
    }

    /// APF failed the one case: nothing to average, so the summary says
    /// N/A (null in the JSON), never NaN.
    #[test]
    fn a_summary_with_no_case_both_solved_prints_na_not_nan() {
        let path = vec![Point::new(0.0, 0.0), Point::new(1.0, 0.0)];
        let ms = Duration::from_millis(1);
        let cells = [
            cell(1, "2", Family::Short, "s-tig", Ok(path), ms, None),
            cell(1, "2", Family::Short, "apf", Err("local minimum".into()), ms, None),
        ];
        let mut out = String::new();
        let rows = summary(&mut out, "Summary", &cells, "s-tig", &["apf"]);
        let line = out.lines().nth(2).unwrap();
        assert_eq!(
            line.split_whitespace().collect::<Vec<_>>(),
            ["apf", "0", "N/A", "N/A", "N/A", "1"],
            "{out}"
        );
        assert_eq!(rows[0]["length_reduction_pct"], serde_json::Value::Null);
    }

    #[test]
    fn a_dynamic_case_flies_d_tig_and_the_baselines_of_its_table() {
        let (file, popups, cells) = run_dynamic_case(17, Mode::Partial).unwrap();
        assert_eq!(file.map.clearance, Clearance::Eq1);
        assert_eq!(popups.len(), 3);
        assert_eq!(
            cells.iter().map(|c| (c.planner, c.table)).collect::<Vec<_>>(),
            [("d-tig", "4"), ("appatt", "4")]
        );
        let dtig = cells[0].path.as_ref().unwrap_or_else(|| panic!("{:?}", cells[0].reason));
        assert_eq!((dtig[0], dtig[dtig.len() - 1]), (file.start, file.goal));
        let (_, _, cells) = run_dynamic_case(17, Mode::Unknown).unwrap();
        assert_eq!(
            cells.iter().map(|c| (c.planner, c.table)).collect::<Vec<_>>(),
            [("d-tig", "3"), ("apf", "3"), ("appatt", "3")]
        );
    }
}
