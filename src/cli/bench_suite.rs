//! `tig bench suite`: the extended seeded suite (issue 6, items 3 and 4):
//! `--maps` maps (default 100, seeds 1..=N) of every family and every hard
//! family, every planner on every map, each path checked by the exact
//! verifier (`pipeline::plan_path`) and its length divided by the exact
//! tangent-graph optimum of the same map, its time by S-TIG's time on the
//! same map, all in the same run. A map is solvable when the tangent-graph
//! planner (exact and complete) finds a path; success rates are over the
//! solvable maps. The targets S-TIG is held to are checked at the end and a
//! miss is reported, not hidden.

use std::fmt::Write as _;
use std::path::Path;
use std::process::ExitCode;
use std::time::{Duration, Instant};
use tig_core::map::MapFile;
use tig_core::mapgen::{generate, generate_hard, Family, HardFamily};
use tig_core::pipeline::{plan_path, PlanFailure};
use tig_core::planner::{Budget, PlannerKind, TangentGraph};
use tig_core::scene::Scene;

struct Run {
    length_ratio: Option<f64>,
    time: Duration,
}

struct MapResult {
    solvable: bool,
    runs: Vec<Run>,
    rejected: Vec<String>,
}

fn run_map(file: &MapFile) -> MapResult {
    let scene = Scene::new(file.map.clone()).expect("generated maps are valid");
    let opt = TangentGraph::default().optimal_path(&scene, file.start, file.goal, &Budget::default());
    let optimum = opt.as_ref().ok().map(|o| o.exact_length_m);
    let mut runs = Vec::new();
    let mut rejected = Vec::new();
    for kind in PlannerKind::ALL {
        let planner = kind.planner();
        let r = plan_path(&scene, planner.as_ref(), file.start, file.goal, None, &Budget::default());
        let (ratio, time) = match r {
            Ok(p) => (optimum.map(|o| p.raw.length_m / o).or(Some(f64::NAN)), p.plan_time),
            Err(PlanFailure::NoPath(no)) => (None, no.stats.plan_time),
            Err(e @ PlanFailure::Rejected { .. }) => {
                rejected.push(format!("{}: {e}", file.map.name));
                (None, Duration::ZERO)
            }
        };
        runs.push(Run { length_ratio: ratio, time });
    }
    MapResult { solvable: optimum.is_some(), runs, rejected }
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

pub fn run(maps: u64, out_dir: &Path) -> anyhow::Result<ExitCode> {
    std::fs::create_dir_all(out_dir)?;
    let t0 = Instant::now();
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
    let mut text = String::new();
    let mut csv = String::from(
        "family,planner,solvable,solved,median_ratio,worst_ratio,median_time_ms,median_time_over_stig\n",
    );
    let mut misses = Vec::new();
    let mut rejected_all = Vec::new();
    let column = |kind| PlannerKind::ALL.iter().position(|k| *k == kind).expect("every kind is listed");
    let (stig, astar, tg) =
        (column(PlannerKind::STig), column(PlannerKind::AStar), column(PlannerKind::TangentGraph));
    for (family, files) in &groups {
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
                            .map(|(i, f)| (i, run_map(f)))
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            workers.into_iter().flat_map(|h| h.join().expect("a suite worker panicked")).collect()
        });
        results.sort_by_key(|r| r.0);
        let results: Vec<MapResult> = results.into_iter().map(|r| r.1).collect();
        let solvable = results.iter().filter(|r| r.solvable).count();
        let _ = writeln!(text, "{family}: {} maps, {solvable} solvable (tangent graph)", files.len());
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
            let mut times: Vec<f64> = results.iter().map(|r| r.runs[i].time.as_secs_f64() * 1e3).collect();
            let mut over: Vec<f64> = results
                .iter()
                .filter(|r| r.runs[stig].length_ratio.is_some() && r.runs[i].length_ratio.is_some())
                .map(|r| r.runs[i].time.as_secs_f64() / r.runs[stig].time.as_secs_f64().max(1e-9))
                .collect();
            let (tmed, omed) = (median(&mut times), median(&mut over));
            let _ = writeln!(
                text,
                "  {name:<18} {:>4}/{:<4} {med:>11.4} {worst:>11.4} {tmed:>12.3} {omed:>14.1}",
                solved, solvable
            );
            let _ =
                writeln!(csv, "{family},{name},{solvable},{solved},{med:.6},{worst:.6},{tmed:.4},{omed:.3}");
            if i == stig {
                if solved < solvable {
                    misses.push(format!("{family}: S-TIG solved {solved} of {solvable} solvable maps"));
                }
                if med > 1.01 {
                    misses.push(format!("{family}: S-TIG median length {med:.4} x optimum (target <= 1.01)"));
                }
                if worst > 1.05 {
                    misses
                        .push(format!("{family}: S-TIG worst length {worst:.4} x optimum (target <= 1.05)"));
                }
            }
        }
        for (other, factor, label) in [(astar, 100.0, "grid A*"), (tg, 1.0, "the tangent graph")] {
            let mut over: Vec<f64> = results
                .iter()
                .filter(|r| r.runs[stig].length_ratio.is_some() && r.runs[other].length_ratio.is_some())
                .map(|r| r.runs[other].time.as_secs_f64() / r.runs[stig].time.as_secs_f64().max(1e-9))
                .collect();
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
        rejected_all.extend(results.into_iter().flat_map(|r| r.rejected));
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
    outln!("{text}");
    std::fs::write(out_dir.join("suite.txt"), &text)?;
    std::fs::write(out_dir.join("suite.csv"), &csv)?;
    outln!("wrote {}/suite.txt and suite.csv", out_dir.display());
    Ok(if rejected_all.is_empty() { ExitCode::SUCCESS } else { ExitCode::from(1) })
}
