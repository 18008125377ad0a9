//! `tig bench suite`: the extended seeded suite (issue 6, items 3 and 4):
//! `--maps` maps (default 100, seeds 1..=N) of every family and every hard
//! family, every planner on every map, each path checked by the exact
//! verifier (`pipeline::plan_path`) and its length divided by the exact
//! tangent-graph optimum of the same map, its time by S-TIG's time on the
//! same map, all in the same run. A map is solvable when the tangent-graph
//! planner (exact and complete) finds a path; success rates are over the
//! solvable maps. The targets S-TIG is held to are checked at the end and a
//! miss is reported, not hidden. The command line prints the text and
//! writes `suite.txt` and `suite.csv`.

use crate::stats::{fixed, median};
use crate::Progress;
use std::fmt::Write as _;
use std::time::{Duration, Instant};
use tig_core::map::MapFile;
use tig_core::mapgen::{generate, generate_hard, Family, HardFamily};
use tig_core::pipeline::{plan_path, PlanFailure};
use tig_core::planner::{Budget, NoPathReason, PlannerKind, TangentGraph};
use tig_core::scene::Scene;

/// One planner on one map.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// Length over the optimum; NaN when the planner found a path on a map
    /// without one; `None` when it found none.
    pub length_ratio: Option<f64>,
    /// The plan time, or why there is none: the planner refused the map
    /// without searching (grid A* on a map whose grid exceeds its cell
    /// budget), or its path failed the exact check. A refusal is a failure,
    /// not a fast answer, and stays out of the time statistics.
    pub time: Result<Duration, String>,
}

impl Run {
    fn secs(&self) -> Option<f64> {
        self.time.as_ref().ok().map(Duration::as_secs_f64)
    }
}

/// Every planner on one map, in [`PlannerKind::ALL`] order.
#[derive(Debug, Clone, PartialEq)]
pub struct MapResult {
    /// The tangent graph (exact and complete) found a path.
    pub solvable: bool,
    pub runs: Vec<Run>,
    /// Paths that failed the exact check, as messages.
    pub rejected: Vec<String>,
}

/// Every planner on `file`, each path checked by the exact verifier.
pub fn run_map(file: &MapFile) -> MapResult {
    let scene = Scene::new(file.map.clone()).expect("generated maps are valid");
    let opt = TangentGraph::default().optimal_path(&scene, file.start, file.goal, &Budget::default());
    let optimum = opt.as_ref().ok().map(|o| o.exact_length_m);
    let mut rejected = Vec::new();
    let runs = PlannerKind::ALL.map(|kind| run_planner(&scene, kind, file, optimum, &mut rejected)).to_vec();
    MapResult { solvable: optimum.is_some(), runs, rejected }
}

/// `kind` on `file`'s query, its length over `optimum`; a path that fails
/// the exact check is added to `rejected`.
fn run_planner(
    scene: &Scene,
    kind: PlannerKind,
    file: &MapFile,
    optimum: Option<f64>,
    rejected: &mut Vec<String>,
) -> Run {
    let planner = kind.planner();
    let r = plan_path(scene, planner.as_ref(), file.start, file.goal, None, &Budget::default());
    let (length_ratio, time) = match r {
        Ok(p) => (optimum.map(|o| p.raw.length_m / o).or(Some(f64::NAN)), Ok(p.plan_time)),
        Err(PlanFailure::NoPath(no)) => match no.reason {
            NoPathReason::GridTooLarge { .. } => (None, Err(no.reason.to_string())),
            _ => (None, Ok(no.stats.plan_time)),
        },
        Err(e @ PlanFailure::Rejected { .. }) => {
            rejected.push(format!("{}: {e}", file.map.name));
            (None, Err("its path failed the exact check".to_string()))
        }
    };
    Run { length_ratio, time }
}

/// The suite's maps, grouped by family then hard family (seeds 1..=`maps`).
pub fn groups(maps: u64) -> Vec<(String, Vec<MapFile>)> {
    let mut groups: Vec<(String, Vec<MapFile>)> = Vec::new();
    for f in Family::ALL {
        groups.push((f.to_string(), (1..=maps).map(|s| generate(f, s)).collect()));
    }
    for f in HardFamily::ALL {
        // The 5 km maps take A* past its grid budget and the tangent graph
        // to seconds each: a tenth of the count, at least 10.
        let n = if f == HardFamily::Many { (maps / 10).max(10).min(maps) } else { maps };
        groups.push((f.to_string(), (1..=n).map(|s| generate_hard(f, s)).collect()));
    }
    groups
}

/// [`run_map`] on every file, in file order, telling `progress` of each map.
pub fn run_group(files: &[MapFile], progress: &dyn Progress) -> Vec<MapResult> {
    // Two workers (the machine has two cores); each map's planners run
    // one after another on one worker, so its time ratios compare like with like.
    let mut results: Vec<(usize, MapResult)> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..2)
            .map(|w| {
                s.spawn(move || {
                    files
                        .iter()
                        .enumerate()
                        .skip(w)
                        .step_by(2)
                        .map(|(i, f)| {
                            let result = run_map(f);
                            progress.done(&f.map.name);
                            (i, result)
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        workers.into_iter().flat_map(|h| h.join().expect("a suite worker panicked")).collect()
    });
    results.sort_by_key(|r| r.0);
    results.into_iter().map(|r| r.1).collect()
}

/// Planner `i`'s time over S-TIG's on each map where both found a path.
fn time_over_stig(results: &[MapResult], i: usize, stig: usize) -> Vec<f64> {
    results
        .iter()
        .filter(|r| r.runs[stig].length_ratio.is_some() && r.runs[i].length_ratio.is_some())
        .filter_map(|r| Some(r.runs[i].secs()? / r.runs[stig].secs()?.max(1e-9)))
        .collect()
}

fn column(kind: PlannerKind) -> usize {
    PlannerKind::ALL.iter().position(|k| *k == kind).expect("every kind is listed")
}

/// One family's results: its lines of the text and the CSV, the targets
/// S-TIG missed and the paths that failed the exact check.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GroupReport {
    pub text: String,
    pub csv: String,
    pub misses: Vec<String>,
    pub rejected: Vec<String>,
}

/// The per-planner statistics of one family and S-TIG's targets on it.
pub fn group_report(family: &str, n_maps: usize, results: &[MapResult]) -> GroupReport {
    let mut report = GroupReport::default();
    let (text, csv, misses) = (&mut report.text, &mut report.csv, &mut report.misses);
    let (stig, astar, tg) =
        (column(PlannerKind::STig), column(PlannerKind::AStar), column(PlannerKind::TangentGraph));
    let solvable = results.iter().filter(|r| r.solvable).count();
    let mut failed = Vec::new();
    let _ = writeln!(text, "{family}: {} maps, {solvable} solvable (tangent graph)", n_maps);
    let _ = writeln!(
        text,
        "  {:<18} {:>9} {:>11} {:>11} {:>12} {:>14}",
        "planner", "success", "len/opt p50", "len/opt max", "time ms p50", "time/S-TIG p50"
    );
    for (i, name) in PlannerKind::ALL.map(PlannerKind::name).iter().enumerate() {
        let solved = results.iter().filter(|r| r.solvable && r.runs[i].length_ratio.is_some()).count();
        let mut ratios: Vec<f64> =
            results.iter().filter(|r| r.solvable).filter_map(|r| r.runs[i].length_ratio).collect();
        let worst = ratios.iter().cloned().fold(f64::NAN, f64::max);
        let med = median(&mut ratios);
        let mut times: Vec<f64> = results.iter().filter_map(|r| r.runs[i].secs()).map(|t| t * 1e3).collect();
        let mut over = time_over_stig(results, i, stig);
        let (tmed, omed) = (median(&mut times), median(&mut over));
        let _ = writeln!(
            text,
            "  {name:<18} {:>4}/{:<4} {:>11} {:>11} {:>12} {:>14}",
            solved,
            solvable,
            fixed(med, 4),
            fixed(worst, 4),
            fixed(tmed, 3),
            fixed(omed, 1)
        );
        let _ = writeln!(
            csv,
            "{family},{name},{solvable},{solved},{},{},{},{}",
            fixed(med, 6),
            fixed(worst, 6),
            fixed(tmed, 4),
            fixed(omed, 3)
        );
        let failures: Vec<&String> = results.iter().filter_map(|r| r.runs[i].time.as_ref().err()).collect();
        if let Some(first) = failures.first() {
            failed.push(format!("  {name} failed on {} of {} maps: {first}", failures.len(), n_maps));
        }
        if i == stig {
            if solved < solvable {
                misses.push(format!("{family}: S-TIG solved {solved} of {solvable} solvable maps"));
            }
            if med > 1.01 {
                misses.push(format!("{family}: S-TIG median length {med:.4} x optimum (target <= 1.01)"));
            }
            if worst > 1.05 {
                misses.push(format!("{family}: S-TIG worst length {worst:.4} x optimum (target <= 1.05)"));
            }
        }
    }
    for line in failed {
        let _ = writeln!(text, "{line}");
    }
    for (other, factor, label) in [(astar, 100.0, "grid A*"), (tg, 1.0, "the tangent graph")] {
        let mut over = time_over_stig(results, other, stig);
        if over.is_empty() {
            misses.push(format!(
                "{family}: no map where both S-TIG and {label} found a path: time not compared"
            ));
            continue;
        }
        let m = median(&mut over);
        if m < factor {
            misses.push(format!(
                "{family}: S-TIG's median time is {m:.1} times below {label}'s (target: at least {factor})"
            ));
        }
    }
    report.rejected = results.iter().flat_map(|r| r.rejected.iter().cloned()).collect();
    report
}

/// The whole suite's text and CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    pub text: String,
    pub csv: String,
    /// No returned path failed the exact check.
    pub no_rejected_path: bool,
}

/// Runs the suite on `maps` maps per family and hard family, telling
/// `progress` of each map.
pub fn run(maps: u64, progress: &dyn Progress) -> Report {
    let t0 = Instant::now();
    let mut text = String::new();
    let mut csv = String::from(
        "family,planner,solvable,solved,median_ratio,worst_ratio,median_time_ms,median_time_over_stig\n",
    );
    let mut misses = Vec::new();
    let mut rejected_all = Vec::new();
    let groups = groups(maps);
    progress.add_total(groups.iter().map(|g| g.1.len() as u64).sum());
    for (family, files) in &groups {
        let group = group_report(family, files.len(), &run_group(files, progress));
        text.push_str(&group.text);
        csv.push_str(&group.csv);
        misses.extend(group.misses);
        rejected_all.extend(group.rejected);
    }
    let _ = writeln!(text, "\nTargets (S-TIG): success on every solvable map, median length <= 1.01 x optimum, worst <= 1.05 x, median time >= 100 x below grid A* and below the tangent graph; no path ever fails the exact check.");
    if misses.is_empty() {
        let _ = writeln!(text, "  all met");
    }
    for m in &misses {
        let _ = writeln!(text, "  MISSED: {m}");
    }
    if rejected_all.is_empty() {
        let _ = writeln!(text, "  no returned path failed the exact check");
    }
    for r in &rejected_all {
        let _ = writeln!(text, "  REJECTED PATH: {r}");
    }
    let _ = writeln!(text, "\n{:.1} s", t0.elapsed().as_secs_f64());
    Report { text, csv, no_rejected_path: rejected_all.is_empty() }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A map where every planner found an optimal path in 50 ms, except
    /// where `overrides` says otherwise.
    fn map(solvable: bool, overrides: &[(PlannerKind, Option<f64>, u64)]) -> MapResult {
        let runs = PlannerKind::ALL
            .iter()
            .map(|k| {
                let (ratio, ms) =
                    overrides.iter().find(|o| o.0 == *k).map_or((Some(1.0), 50), |o| (o.1, o.2));
                Run { length_ratio: ratio, time: Ok(Duration::from_millis(ms)) }
            })
            .collect();
        MapResult { solvable, runs, rejected: Vec::new() }
    }

    fn csv_row<'a>(report: &'a GroupReport, planner: &str) -> Vec<&'a str> {
        let line =
            report.csv.lines().find(|l| l.split(',').nth(1) == Some(planner)).expect("a row per planner");
        line.split(',').collect()
    }

    #[test]
    fn group_statistics_count_only_solvable_maps_and_compare_times_with_s_tig() {
        let results = [
            map(true, &[(PlannerKind::STig, Some(1.0), 1), (PlannerKind::Prm, Some(1.2), 300)]),
            map(true, &[(PlannerKind::STig, Some(1.02), 2), (PlannerKind::Prm, None, 500)]),
            map(true, &[(PlannerKind::STig, Some(1.0), 1), (PlannerKind::Prm, Some(1.1), 200)]),
            // Unsolvable: counted in the time median, not in the success rate.
            map(false, &[(PlannerKind::STig, None, 4), (PlannerKind::Prm, None, 400)]),
        ];
        let report = group_report("short", results.len(), &results);
        assert!(report.text.starts_with("short: 4 maps, 3 solvable (tangent graph)\n"), "{}", report.text);
        assert_eq!(
            csv_row(&report, "s-tig"),
            ["short", "s-tig", "3", "3", "1.000000", "1.020000", "2.0000", "1.000"]
        );
        // PRM: ratios 1.1 and 1.2 (median: the upper one); times 200..500 ms
        // (median 400); over S-TIG on the maps both solved: 300 and 200.
        assert_eq!(
            csv_row(&report, "prm"),
            ["short", "prm", "3", "2", "1.200000", "1.200000", "400.0000", "300.000"]
        );
        // Median 1.0 and worst 1.02 meet S-TIG's length targets; grid A* at
        // 50 ms is not 100 times slower than S-TIG's 1-2 ms.
        assert_eq!(report.misses.len(), 1, "{:?}", report.misses);
        assert!(report.misses[0].contains("grid A*"), "{:?}", report.misses);
    }

    /// Grid A* refuses a 5 km map (its grid exceeds the cell budget) in a
    /// microsecond: that is a failure with its reason, not a 0.001 ms time,
    /// and a column with nothing to take the median of is N/A, never NaN.
    #[test]
    fn a_refused_map_is_a_failure_not_a_time_and_empty_columns_are_na() {
        let refused = |mut m: MapResult| {
            m.runs[column(PlannerKind::AStar)] =
                Run { length_ratio: None, time: Err("the 25000000-cell grid exceeds the budget".into()) };
            m
        };
        let results = [refused(map(true, &[])), refused(map(true, &[]))];
        let report = group_report("1200-on-5km", results.len(), &results);
        assert_eq!(csv_row(&report, "astar"), ["1200-on-5km", "astar", "2", "0", "N/A", "N/A", "N/A", "N/A"]);
        let row = report.text.lines().find(|l| l.trim_start().starts_with("astar ")).unwrap();
        assert_eq!(row.split_whitespace().collect::<Vec<_>>(), ["astar", "0/2", "N/A", "N/A", "N/A", "N/A"]);
        assert!(
            report
                .text
                .contains("  astar failed on 2 of 2 maps: the 25000000-cell grid exceeds the budget\n"),
            "{}",
            report.text
        );
        assert!(!report.text.contains("NaN") && !report.csv.contains("NaN"), "{}", report.text);
        assert!(
            report.misses.iter().any(|m| m.contains("grid A*") && m.contains("not compared")),
            "{:?}",
            report.misses
        );
    }

    /// The real refusal: grid A* on a map of the 5 km hard family.
    #[test]
    fn grid_astar_on_a_5_km_map_is_refused_with_its_reason() {
        let file = generate_hard(HardFamily::Many, 1);
        let scene = Scene::new(file.map.clone()).unwrap();
        let mut rejected = Vec::new();
        let run = run_planner(&scene, PlannerKind::AStar, &file, Some(5000.0), &mut rejected);
        let reason = run.time.unwrap_err();
        assert!(reason.contains("grid exceeds the budget"), "{reason}");
        assert_eq!((run.length_ratio, rejected.len()), (None, 0));
    }
}
