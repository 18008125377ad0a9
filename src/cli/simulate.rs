//! `tig simulate`: fly a map with D-TIG, in partial (pop-ups) or unknown mode.

use super::points_json;
use super::report::{add_wall, guarded, is_stdin, read_text, write_file, Failure, Status};
use serde_json::json;
use std::collections::HashMap;
use std::path::PathBuf;
use std::process::ExitCode;
use tig_core::dynamic::{
    parse_popups_json, simulate, FlightError, Mode, Outcome, Popup, SimError, SimParams, SimResult,
};
use tig_core::geometry::Point;
use tig_core::map::{Clearance, Map, MapFile, Obstacle, ObstacleId};
use tig_core::metrics::tightest_turn;
use tig_core::scene::Scene;
use tig_core::smoothing::SmoothParams;
use tig_core::svg::{Style, Svg};

#[derive(clap::Args)]
pub struct SimulateArgs {
    /// The map file (`-`: standard input). In unknown mode its obstacles are
    /// sensed, not known.
    map: PathBuf,
    /// partial: the map is known, pop-ups are not (Algorithm 2); unknown: only
    /// start and goal are known (Algorithm 3).
    #[arg(long, value_enum, default_value = "partial")]
    mode: ModeArg,
    /// Pop-up obstacles: {"popups": [{"id", "x", "y", "a", "b", "theta",
    /// "appear_at_s": t} or {..., "appear_within_m": d}]}.
    #[arg(long, value_name = "POPUPS.json")]
    popups: Option<PathBuf>,
    /// Sensor range R, metres.
    #[arg(long, default_value_t = 60.0)]
    range: f64,
    /// Cruise speed, metres per second.
    #[arg(long, default_value_t = 10.0)]
    speed: f64,
    /// Simulation step, seconds.
    #[arg(long, default_value_t = 0.1)]
    step: f64,
    /// Fly the raw waypoints instead of the smoothed path.
    #[arg(long)]
    no_smooth: bool,
    /// Clearance model, overriding the map file's `clearance` (see `tig plan
    /// --clearance`); pop-ups, sensing and the per-step check follow it.
    #[arg(long, value_name = "offset|eq1")]
    clearance: Option<Clearance>,
    /// Print exactly one JSON object on standard output, whatever happens
    /// (docs/cli.md lists its statuses).
    #[arg(long)]
    json: bool,
    /// Write an SVG of the initial path, corrected paths, pop-ups, sensor
    /// ranges at each replan and the flown trajectory.
    #[arg(long, value_name = "OUT.svg")]
    svg: Option<PathBuf>,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum ModeArg {
    Partial,
    Unknown,
}

pub fn run(args: &SimulateArgs) -> ExitCode {
    match guarded(|| fly(args)) {
        Ok(status) => status.exit(),
        Err(f) => f.report(args.json),
    }
}

fn fly(args: &SimulateArgs) -> Result<Status, Failure> {
    if args.popups.as_deref().is_some_and(is_stdin) && is_stdin(&args.map) {
        return Err(Failure::invalid("the map and --popups cannot both be read from standard input"));
    }
    let text = read_text(&args.map)?;
    let mut file = MapFile::from_json(&text).map_err(|e| Failure::invalid(e).with_file(&args.map))?;
    if let Some(c) = args.clearance {
        file.map.clearance = c;
    }
    let popups = match &args.popups {
        Some(path) => {
            parse_popups_json(&read_text(path)?).map_err(|e| Failure::invalid(e).with_file(path))?
        }
        None => Vec::new(),
    };
    let mut params = SimParams {
        mode: match args.mode {
            ModeArg::Partial => Mode::Partial,
            ModeArg::Unknown => Mode::Unknown,
        },
        sensor_range_m: args.range,
        speed_mps: args.speed,
        step_s: args.step,
        ..SimParams::default()
    };
    params.flight.smoothing = (!args.no_smooth).then(SmoothParams::default);
    let result = simulate(&file, &popups, &params).map_err(|e| sim_failure(&e, file.map.clearance))?;
    if let Some(out) = &args.svg {
        write_file(out, &picture(&file, &popups, &params, &result))?;
    }
    let (outcome, status) = outcome_status(&result.outcome);
    if args.json {
        let mut v = result_json(outcome, status, &result);
        v["clearance"] = json!(file.map.clearance.name());
        // The simulator lowered the same clearances the flight did.
        let warnings = Scene::new(file.map.clone()).map(|s| s.for_query(&file.start, &file.goal).1);
        v["warnings"] = super::plan::warnings_json(&warnings.unwrap_or_default());
        outln!("{v}");
    } else {
        outln!("outcome      {outcome}");
        match &result.outcome {
            Outcome::Unreachable { reason, .. } => outln!("reason       {reason}"),
            Outcome::Collision { obstacle, popup_too_close } => {
                outln!(
                    "obstacle     {obstacle}{}",
                    if *popup_too_close { " (appeared too close to avoid)" } else { "" }
                )
            }
            Outcome::Reached => {}
        }
        outln!(
            "flown        {:.2} m in {:.1} s, turning {:.3} rad",
            result.flown_length_m,
            result.time_s,
            result.turning_rad
        );
        for r in &result.replans {
            outln!(
                "replan       t={:.1}s at ({:.1}, {:.1}) {:?} by {} in {:.0} us",
                r.time_s,
                r.position.x,
                r.position.y,
                r.kind,
                r.blocked_by.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(","),
                r.replan_time.as_secs_f64() * 1e6
            );
        }
    }
    Ok(status)
}

/// The `outcome` word and the status of a flight that took off.
fn outcome_status(outcome: &Outcome) -> (&'static str, Status) {
    match outcome {
        Outcome::Reached => ("reached", Status::Ok),
        Outcome::Unreachable { .. } => ("unreachable", Status::Unreachable),
        Outcome::Collision { .. } => ("collision", Status::Collision),
    }
}

/// A flight that could not take off: no initial path is an unreachable goal
/// (exit 2, like `tig plan`'s no path), anything else is invalid input.
fn sim_failure(e: &SimError, clearance: Clearance) -> Failure {
    match e {
        SimError::Flight(FlightError::NoInitialPath(reason)) => {
            Failure::no_path(Status::Unreachable, reason).with_clearance(clearance)
        }
        SimError::Flight(FlightError::Map(_) | FlightError::UnknownObstacle(_))
        | SimError::BadPopup(..)
        | SimError::BadParam(_) => Failure::invalid(e),
    }
}

fn result_json(outcome: &str, status: Status, r: &SimResult) -> serde_json::Value {
    let mut v = json!({
        "status": status.as_str(),
        "outcome": outcome,
        "trajectory": points_json(&r.trajectory),
        "initial_path": points_json(&r.initial_path),
        "flown_length": r.flown_length_m,
        "turning": r.turning_rad,
        "time_s": r.time_s,
        "appeared": r.appeared,
        "replans": r.replans.iter().map(|e| json!({
            "time_s": e.time_s,
            "position": [e.position.x, e.position.y],
            "kind": format!("{:?}", e.kind).to_lowercase(),
            "reason": e.blocked_by,
            "replaced": {
                "from_idx": e.replaced.from_idx, "to_idx": e.replaced.to_idx,
                "from_s_m": e.replaced.from_s_m, "to_s_m": e.replaced.to_s_m,
            },
            "replan_time_us": e.replan_time.as_secs_f64() * 1e6,
        })).collect::<Vec<_>>(),
    });
    match &r.outcome {
        Outcome::Unreachable { reason, wall } => {
            v["reason"] = json!(reason);
            add_wall(&mut v, wall.as_ref());
        }
        Outcome::Collision { obstacle, popup_too_close } => {
            v["collision"] = json!({ "obstacle": obstacle, "popup_too_close": popup_too_close })
        }
        Outcome::Reached => {}
    }
    v
}

/// Radius estimates on the flown path look this far either side of a
/// point, metres: a few of the smoother's 1 m chords.
const TURN_WINDOW_M: f64 = 3.0;

fn picture(file: &MapFile, popups: &[Popup], params: &SimParams, r: &SimResult) -> String {
    let mut svg = Svg::new(file.map.bounds);
    // Each sensed obstacle is numbered by the sensing event that found it.
    let step_of: HashMap<&ObstacleId, usize> =
        r.sensed.iter().enumerate().flat_map(|(k, s)| s.obstacles.iter().map(move |id| (id, k))).collect();
    let n_steps = r.sensed.len();
    let (sensed, unsensed): (Vec<&Obstacle>, Vec<&Obstacle>) =
        file.map.obstacles.iter().partition(|o| step_of.contains_key(&o.id));
    let grey = Map { obstacles: unsensed.into_iter().cloned().collect(), ..file.map.clone() };
    let grey_label =
        if params.mode == Mode::Unknown { "obstacle never sensed" } else { "obstacle known at take-off" };
    svg.obstacles_labelled(&grey, None, grey_label);
    let appeared: Vec<Obstacle> =
        popups.iter().filter(|p| r.appeared.contains(&p.obstacle.id)).map(|p| p.obstacle.clone()).collect();
    let numbered: Vec<(&Obstacle, usize)> =
        sensed.into_iter().chain(&appeared).filter_map(|o| step_of.get(&o.id).map(|k| (o, *k))).collect();
    let when = |k: usize| format!("sensed at step {}, {:.1} s", k + 1, r.sensed[k].time_s);
    let (first, last) = match n_steps {
        0 => (String::new(), String::new()),
        n => (when(0), when(n - 1)),
    };
    svg.numbered_obstacles(&numbered, n_steps, file.map.safety_margin, &first, &last);
    // Pop-ups stay orange over their sensing colour; their numbers show.
    svg.highlight_obstacles(&appeared, file.map.safety_margin, Style::POPUP, "pop-up obstacle");
    if let Some(s) = r.sensed.first() {
        svg.circle(
            s.position,
            params.sensor_range_m,
            Style::SENSOR,
            &format!("sensor range {} m", params.sensor_range_m),
        );
    }
    svg.polyline(&r.initial_path, Style::INITIAL, "initial plan");
    // The flown path shows every plan that was followed; only a flight that
    // stopped short has a plan left to show.
    if r.outcome != Outcome::Reached {
        if let Some(e) = r.replans.last() {
            svg.polyline(&e.corrected, Style::CORRECTED, "last plan");
        }
    }
    svg.polyline(&r.trajectory, Style::TRAJECTORY, "flown path");
    let dots: Vec<(Point, usize)> = r.sensed.iter().enumerate().map(|(k, s)| (s.position, k)).collect();
    svg.numbered_dots(&dots, n_steps, "where each was sensed");
    if let Some(t) = tightest_turn(&r.trajectory, TURN_WINDOW_M) {
        svg.mark(
            t.at,
            &format!("r ≈ {:.1} m", t.radius_m),
            Style::TURN_MARK,
            "tightest turn flown (no minimum turn radius set)",
        );
    }
    svg.endpoints(file.start, file.goal);
    svg.legend_line(&format!(
        "flown {:.1} m, turning {:.2} rad, {} replans",
        r.flown_length_m,
        r.turning_rad,
        r.replans.len()
    ));
    svg.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use tig_core::map::ObstacleId;
    use tig_core::planner::NoPathReason;

    /// Every way a flight ends, and every way it cannot start, against its
    /// status and exit code: only a reached goal is `ok`.
    #[test]
    fn only_a_reached_goal_is_ok_for_every_outcome() {
        let flown = |outcome| SimResult {
            outcome,
            trajectory: Vec::new(),
            initial_path: Vec::new(),
            replans: Vec::new(),
            appeared: Vec::new(),
            sensed: Vec::new(),
            flown_length_m: 0.0,
            turning_rad: 0.0,
            time_s: 0.0,
        };
        let unreachable = Outcome::Unreachable { reason: "walled off".into(), wall: None };
        let collision = Outcome::Collision { obstacle: ObstacleId::Int(3), popup_too_close: true };
        for (outcome, word, status, code) in [
            (Outcome::Reached, "reached", Status::Ok, 0),
            (unreachable, "unreachable", Status::Unreachable, 2),
            (collision, "collision", Status::Collision, 3),
        ] {
            let (w, s) = outcome_status(&outcome);
            assert_eq!((w, s, s.exit_code()), (word, status, code));
            let v = result_json(w, s, &flown(outcome));
            assert_eq!((v["status"].as_str(), v["outcome"].as_str()), (Some(status.as_str()), Some(word)));
        }
        let no_start = SimError::Flight(FlightError::NoInitialPath(NoPathReason::SearchExhausted));
        assert_eq!(sim_failure(&no_start, Clearance::Offset).status, Status::Unreachable);
        for e in [
            SimError::Flight(FlightError::UnknownObstacle(ObstacleId::Int(1))),
            SimError::BadPopup(ObstacleId::Int(1), "outside the bounds".into()),
            SimError::BadParam("speed"),
        ] {
            assert_eq!(sim_failure(&e, Clearance::Offset).status, Status::Invalid, "{e}");
        }
    }
}
