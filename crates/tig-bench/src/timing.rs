//! `tig bench` (static): S-TIG plan time per map family and over a scaling
//! series, with the time to verify each returned path in the same run, and
//! optionally S-TIG's length over the exact optimum (tangent graph).

use crate::stats::{quantile, us};
use std::time::{Duration, Instant};
use tig_core::map::MapFile;
use tig_core::metrics;
use tig_core::planner::{Budget, Planner, STig, TangentGraph};
use tig_core::scene::Scene;
use tig_core::verify::verify_polyline;

/// S-TIG on one map.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// S-TIG's length over the exact optimum, when asked for and both exist.
    pub ratio: Option<f64>,
    /// True when the optimum was asked for, exists, and S-TIG found no path.
    pub missed_optimum: bool,
    /// The median plan time over the runs.
    pub plan: Duration,
    pub verify: Duration,
    pub length: Option<f64>,
    pub expansions: usize,
}

/// Plans `file`'s query `repeat` times (at least once) and verifies the last
/// path. Panics when a path fails the exact check: the bench must not report
/// a wrong planner.
pub fn run_map(stig: &STig, file: &MapFile, repeat: usize, optimum: bool) -> Sample {
    let scene = Scene::new(file.map.clone()).expect("generated maps are valid");
    let mut times = Vec::with_capacity(repeat);
    let mut last = None;
    for _ in 0..repeat.max(1) {
        let t = Instant::now();
        let r = stig.plan(&scene, file.start, file.goal, &Budget::default());
        times.push(t.elapsed());
        last = Some(r);
    }
    times.sort();
    let (verify, length, expansions) = match last.expect("at least one run") {
        Ok(plan) => {
            let t = Instant::now();
            verify_polyline(&scene, &plan.waypoints)
                .unwrap_or_else(|v| panic!("{}: invalid path: {v}", file.map.name));
            (t.elapsed(), Some(metrics::length(&plan.waypoints)), plan.stats.expansions)
        }
        Err(no) => (Duration::ZERO, None, no.stats.expansions),
    };
    let (ratio, missed_optimum) = if optimum {
        let best = TangentGraph::default().optimal_path(&scene, file.start, file.goal, &Budget::default());
        match (&best, length) {
            (Ok(best), Some(len)) => (Some(len / best.exact_length_m), false),
            (Ok(_), None) => (None, true),
            _ => (None, false),
        }
    } else {
        (None, false)
    };
    let plan = quantile(&times, 0.5).expect("at least one run");
    Sample { ratio, missed_optimum, plan, verify, length, expansions }
}

/// The table's header line.
pub fn header() -> String {
    format!(
        "{:<22} {:>11} {:>10} {:>10} {:>10} {:>10} {:>9} {:>9} {:>9}",
        "family", "solved", "p50 us", "p90 us", "max us", "verify us", "p50 exp", "/opt p50", "/opt max"
    )
}

/// One row of the table over `samples` (not empty): solved count, plan time
/// p50/p90/max, median verify time of the solved maps, median expansions
/// and the median and worst length over the optimum.
pub fn row(label: &str, samples: &[Sample]) -> String {
    let mut plan: Vec<_> = samples.iter().map(|s| s.plan).collect();
    let mut verify: Vec<_> = samples.iter().filter(|s| s.length.is_some()).map(|s| s.verify).collect();
    let mut exp: Vec<_> = samples.iter().map(|s| s.expansions).collect();
    let mut ratios: Vec<f64> = samples.iter().filter_map(|s| s.ratio).collect();
    plan.sort();
    verify.sort();
    exp.sort();
    ratios.sort_by(f64::total_cmp);
    let solved = samples.iter().filter(|s| s.length.is_some()).count();
    let verify_median = quantile(&verify, 0.5).map_or(0.0, us);
    let ratio = |q: f64| quantile(&ratios, q).map_or("-".to_string(), |r| format!("{r:.4}"));
    let plan_us = |q: f64| quantile(&plan, q).map_or(0.0, us);
    format!(
        "{label:<22} {:>5}/{:<5} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>9} {:>9} {:>9}",
        solved,
        samples.len(),
        plan_us(0.5),
        plan_us(0.9),
        plan_us(1.0),
        verify_median,
        quantile(&exp, 0.5).unwrap_or(0),
        ratio(0.5),
        ratio(1.0),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use tig_core::mapgen::{generate, Family};

    fn sample(plan_us: u64, length: Option<f64>, ratio: Option<f64>) -> Sample {
        Sample {
            ratio,
            missed_optimum: false,
            plan: Duration::from_micros(plan_us),
            verify: Duration::from_micros(10),
            length,
            expansions: plan_us as usize,
        }
    }

    #[test]
    fn a_row_counts_the_solved_maps_and_takes_quantiles_of_the_times() {
        let samples =
            [sample(300, Some(1.0), Some(1.02)), sample(100, None, None), sample(200, Some(1.0), Some(1.0))];
        let row = row("short", &samples);
        let cols: Vec<&str> = row.split_whitespace().collect();
        assert_eq!(cols, ["short", "2/3", "200.0", "300.0", "300.0", "10.0", "200", "1.0200", "1.0200"]);
    }

    #[test]
    fn a_short_map_gives_a_verified_path_no_longer_than_the_optimum_allows() {
        let s = run_map(&STig::default(), &generate(Family::Short, 1), 1, true);
        let ratio = s.ratio.expect("short maps are solvable");
        assert!(ratio >= 1.0 - 1e-9, "{ratio}");
        assert!(s.length.is_some() && !s.missed_optimum);
    }
}
