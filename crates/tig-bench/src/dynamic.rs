//! `tig bench dynamic`: D-TIG's replan time per event and, on the unknown
//! map, the flown length over the S-TIG length on the fully known map. Every
//! trajectory is checked by the simulator against every obstacle that
//! existed.

use crate::stats::{quantile, us};
use crate::Progress;
use tig_core::dynamic::{popups_across_path, simulate, Mode, Outcome, SimError, SimParams};
use tig_core::mapgen::{generate, Family};
use tig_core::metrics;
use tig_core::planner::{Budget, Planner, STig};
use tig_core::scene::Scene;

/// A simulation that could not run.
#[derive(Debug, thiserror::Error)]
#[error("{family} seed {seed}: {source}")]
pub struct DynamicError {
    pub family: Family,
    pub seed: u64,
    pub source: SimError,
}

/// The parameters every flight of the bench uses: the simulator's defaults,
/// flying the smoothed path.
pub fn params() -> SimParams {
    let mut params = SimParams::default();
    params.flight.smoothing = Some(tig_core::smoothing::SmoothParams::default());
    params
}

/// The table's title and header lines.
pub fn header(maps: u64, params: &SimParams) -> [String; 2] {
    [
        format!(
            "D-TIG, {} maps per family, sensor range {} m, {} m/s, step {} s",
            maps, params.sensor_range_m, params.speed_mps, params.step_s
        ),
        format!(
            "{:<8} {:<8} {:>7} {:>10} {:>10} {:>10}   {:>9} {:>9}  outcomes",
            "family", "mode", "events", "p50 us", "p90 us", "max us", "len p50", "len max"
        ),
    ]
}

/// One row: `family`'s seeds 1..=`maps` flown in `mode` (partial: three
/// pop-ups across the S-TIG path), telling `progress` of each flight.
pub fn row(
    family: Family,
    mode: Mode,
    maps: u64,
    params: &SimParams,
    progress: &dyn Progress,
) -> Result<String, DynamicError> {
    let params = SimParams { mode, ..params.clone() };
    let mut times = Vec::new();
    let mut ratios = Vec::new();
    let (mut reached, mut unreachable, mut collisions) = (0, 0, 0);
    for seed in 1..=maps {
        let file = generate(family, seed);
        let popups = if mode == Mode::Partial {
            popups_across_path(&file, params.sensor_range_m, 3)
        } else {
            Vec::new()
        };
        let r = simulate(&file, &popups, &params).map_err(|source| DynamicError { family, seed, source })?;
        times.extend(r.replans.iter().map(|e| e.replan_time));
        match r.outcome {
            Outcome::Reached => reached += 1,
            Outcome::Unreachable { .. } => unreachable += 1,
            Outcome::Collision { .. } => collisions += 1,
        }
        if mode == Mode::Unknown && r.outcome == Outcome::Reached {
            let scene = Scene::new(file.map.clone()).expect("generated maps are valid");
            if let Ok(plan) = STig::default().plan(&scene, file.start, file.goal, &Budget::default()) {
                ratios.push(r.flown_length_m / metrics::length(&plan.waypoints));
            }
        }
        progress.done(&file.map.name);
    }
    times.sort();
    ratios.sort_by(f64::total_cmp);
    let t = |q: f64| quantile(&times, q).map_or(0.0, us);
    let ratio = |q: f64| quantile(&ratios, q).map_or("-".to_string(), |r| format!("{r:.3}"));
    Ok(format!(
        "{:<8} {:<8} {:>7} {:>10.1} {:>10.1} {:>10.1}   {:>9} {:>9}  {reached} reached, {unreachable} unreachable, {collisions} collisions",
        family.to_string(),
        if mode == Mode::Partial { "partial" } else { "unknown" },
        times.len(),
        t(0.5),
        t(0.9),
        t(1.0),
        ratio(0.5),
        ratio(1.0),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unknown_short_map_is_reached_no_shorter_than_the_known_map_path_allows() {
        let row = row(Family::Short, Mode::Unknown, 1, &params(), &()).unwrap();
        assert!(row.starts_with("short    unknown "), "{row}");
        assert!(row.ends_with("1 reached, 0 unreachable, 0 collisions"), "{row}");
        let cols: Vec<&str> = row.split_whitespace().collect();
        let ratio: f64 = cols[6].parse().unwrap();
        assert!(ratio > 0.9, "{row}");
    }
}
