//! `tig plan`: one query on a map file, as JSON or text, with an optional SVG.

use super::points_json;
use super::report::{guarded, plan_failure, read_text, write_file, Failure, Status};
use serde_json::json;
use std::path::PathBuf;
use std::process::ExitCode;
use tig_core::geometry::Point;
use tig_core::map::{Clearance, MapFile};
use tig_core::pipeline::{plan_path, PlannedPath};
use tig_core::planner::{Budget, Planner, PlannerKind, STig, STigParams};
use tig_core::scene::{EndpointWarning, Scene};
use tig_core::smoothing::SmoothParams;
use tig_core::svg::{Style, Svg};

#[derive(clap::Args)]
pub struct PlanArgs {
    /// The map file (JSON map format, see docs/map-format.md); `-` reads it
    /// from standard input.
    map: PathBuf,
    /// Return the raw waypoints without Bezier smoothing.
    #[arg(long)]
    no_smooth: bool,
    /// Minimum turning radius for the smoothed turns, metres; turns where it
    /// cannot be met are reported.
    #[arg(long, value_name = "R")]
    min_turn_radius: Option<f64>,
    /// Spacing of the sampled smoothed polyline along curves, metres.
    #[arg(long, default_value_t = 1.0)]
    sample_spacing: f64,
    /// Also sample straight pieces at --sample-spacing (by default a straight
    /// piece is one segment of the polyline).
    #[arg(long)]
    sample_lines: bool,
    /// Planner: s-tig (cost so far + Eq. 3, the default), s-tig-paper (Eq. 3
    /// as printed), or a baseline: astar, prm, prm-shortcut, rrt-star,
    /// rrt-star-shortcut, tangent-graph, appatt, apf. The S-TIG flags
    /// (--alpha, --virtual-margin, --thorough) apply to S-TIG only.
    #[arg(long, default_value = "s-tig")]
    planner: String,
    /// Weight of the obstacle count P in Eq. 3, metres per obstacle.
    #[arg(long)]
    alpha: Option<f64>,
    /// The virtual ellipse margin d of Eq. 2, metres.
    #[arg(long)]
    virtual_margin: Option<f64>,
    /// Also wrap the neighbours of every wrapped obstacle: shorter paths on
    /// dense maps (worst case about 4% -> under 1% over the optimum), about
    /// ten times the plan time there.
    #[arg(long)]
    thorough: bool,
    /// Expansion budget of the search.
    #[arg(long)]
    max_expansions: Option<usize>,
    /// Write an SVG picture of the map and the path.
    #[arg(long, value_name = "OUT.svg")]
    svg: Option<PathBuf>,
    /// Clearance model, overriding the map file's `clearance`: offset (every
    /// path point at least the safety margin from every real obstacle,
    /// checked exactly) or eq1 (the paper's Eq. 1 inflation, the default).
    #[arg(long, value_name = "offset|eq1")]
    clearance: Option<Clearance>,
    /// Print exactly one JSON object on standard output, whatever happens
    /// (docs/cli.md lists its statuses).
    #[arg(long)]
    json: bool,
}

pub fn run(args: &PlanArgs) -> ExitCode {
    match guarded(|| plan(args)) {
        Ok(()) => Status::Ok.exit(),
        Err(f) => f.report(args.json),
    }
}

fn plan(args: &PlanArgs) -> Result<(), Failure> {
    let text = read_text(&args.map)?;
    let mut file = MapFile::from_json(&text).map_err(|e| Failure::invalid(e).with_file(&args.map))?;
    if let Some(c) = args.clearance {
        file.map.clearance = c;
    }
    let kind = args.planner.parse::<PlannerKind>().map_err(Failure::invalid)?;
    let stig = stig_from_args(args, kind);
    let planner: Box<dyn Planner> = match &stig {
        Some(stig) => Box::new(stig.clone()),
        None => kind.planner(),
    };
    let params = stig.map(|s| s.params).unwrap_or_default();
    if let Some(r) = args.min_turn_radius.filter(|r| !(r.is_finite() && *r > 0.0)) {
        return Err(Failure::invalid(format!("--min-turn-radius must be a positive number, got {r}")));
    }
    if !(args.sample_spacing.is_finite() && args.sample_spacing > 0.0) {
        return Err(Failure::invalid(format!(
            "--sample-spacing must be a positive number, got {}",
            args.sample_spacing
        )));
    }
    let scene = Scene::new(file.map.clone()).map_err(|e| Failure::invalid(e).with_file(&args.map))?;
    let smoothing = (!args.no_smooth).then_some(SmoothParams {
        min_turn_radius_m: args.min_turn_radius,
        sample_spacing_m: args.sample_spacing,
        sample_lines: args.sample_lines,
    });
    let mut budget = Budget::default();
    if let Some(m) = args.max_expansions {
        budget.max_expansions = m;
    }
    let result = plan_path(&scene, planner.as_ref(), file.start, file.goal, smoothing.as_ref(), &budget);
    if let Some(out) = &args.svg {
        write_file(
            out,
            &picture(&file, &params, result.as_ref().ok(), smoothing.and_then(|s| s.min_turn_radius_m)),
        )?;
    }
    let path = result.map_err(|e| plan_failure(&e).with_clearance(file.map.clearance))?;
    if args.json {
        outln!("{}", ok_json(&path));
    } else {
        print_text(&path);
    }
    Ok(())
}

fn stig_from_args(args: &PlanArgs, kind: PlannerKind) -> Option<STig> {
    let variant = kind.stig_variant()?;
    let mut params = STigParams { variant, ..STigParams::default() };
    if let Some(a) = args.alpha {
        params.alpha = a;
    }
    if let Some(d) = args.virtual_margin {
        params.virtual_margin_m = d;
    }
    params.neighbour_tangents = args.thorough;
    Some(STig { params })
}

fn ok_json(path: &PlannedPath) -> serde_json::Value {
    let smooth_metrics = path.smooth.as_ref().unwrap_or(&path.raw);
    json!({
        "status": "ok",
        "planner": path.planner,
        "clearance": path.clearance.name(),
        "warnings": warnings_json(&path.warnings),
        "waypoints": points_json(&path.waypoints),
        "smoothed": points_json(path.flyable()),
        "metrics": {
            "length": path.raw.length_m,
            "turning": path.raw.turning_rad,
            "turning_paper_eq6": path.raw.turning_paper_rad,
            "smoothed_length": smooth_metrics.length_m,
            "smoothed_turning": smooth_metrics.turning_rad,
            "min_clearance": smooth_metrics.min_clearance_inflated_m,
            "min_clearance_real": smooth_metrics.min_clearance_real_m,
            "n_waypoints": path.waypoints.len(),
            "plan_time_us": path.plan_time.as_secs_f64() * 1e6,
            "smooth_time_us": path.smooth_time.as_secs_f64() * 1e6,
            "verify_time_us": path.verify_time.as_secs_f64() * 1e6,
            "expansions": path.expansions,
        },
        "min_turn_radius_violations": path.smoothed.as_ref().map(|s| s.min_radius_violations.clone()).unwrap_or_default(),
    })
}

/// Endpoint warnings as `tig plan` and `tig simulate` print them.
pub(super) fn warnings_json(warnings: &[EndpointWarning]) -> serde_json::Value {
    warnings
        .iter()
        .map(|w| {
            json!({
                "endpoint": w.which,
                "obstacle": w.obstacle,
                "distance": w.distance_m,
                "kept": w.kept_m,
                "message": w.to_string(),
            })
        })
        .collect()
}

fn print_text(path: &PlannedPath) {
    let m = path.smooth.as_ref().unwrap_or(&path.raw);
    outln!("planner      {}", path.planner);
    outln!("clearance    {} model", path.clearance);
    for w in &path.warnings {
        outln!("warning      {w}");
    }
    outln!("waypoints    {}", path.waypoints.len());
    outln!("length       {:.2} m (smoothed {:.2} m)", path.raw.length_m, m.length_m);
    outln!("turning      {:.3} rad (smoothed {:.3} rad)", path.raw.turning_rad, m.turning_rad);
    outln!(
        "clearance    {:.3} m to inflated, {:.3} m to real obstacles",
        m.min_clearance_inflated_m,
        m.min_clearance_real_m
    );
    outln!("plan time    {:.0} us, {} expansions", path.plan_time.as_secs_f64() * 1e6, path.expansions);
    if let Some(s) = &path.smoothed {
        if !s.min_radius_violations.is_empty() {
            outln!("min turn radius not met at waypoints {:?}", s.min_radius_violations);
        }
    }
    for p in &path.waypoints {
        outln!("  {:.3} {:.3}", p.x, p.y);
    }
}

fn picture(
    file: &MapFile,
    params: &STigParams,
    path: Option<&PlannedPath>,
    min_radius_m: Option<f64>,
) -> String {
    let mut svg = Svg::new(file.map.bounds);
    svg.obstacles(&file.map, Some(params.virtual_margin_m));
    if let Some(path) = path {
        svg.polyline(&path.waypoints, Style::RAW_PATH, "raw path");
        svg.waypoints(&path.waypoints, Style::RAW_PATH, "waypoints");
        if path.smoothed.is_some() {
            svg.polyline(path.flyable(), Style::SMOOTHED, "smoothed path");
        }
        mark_turns(&mut svg, path, min_radius_m);
        let m = path.smooth.as_ref().unwrap_or(&path.raw);
        svg.legend_line(&format!(
            "{}: length {:.1} m, smoothed {:.1} m",
            path.planner, path.raw.length_m, m.length_m
        ));
        svg.legend_line(&format!(
            "turning {:.2} rad, smoothed {:.2} rad",
            path.raw.turning_rad, m.turning_rad
        ));
        svg.legend_line(&format!(
            "clearance {:.2} m (real {:.2} m)",
            m.min_clearance_inflated_m, m.min_clearance_real_m
        ));
        svg.legend_line(&format!(
            "plan time {:.0} us, {} expansions",
            path.plan_time.as_secs_f64() * 1e6,
            path.expansions
        ));
    } else {
        svg.legend_line("no path");
    }
    svg.endpoints(file.start, file.goal);
    svg.finish()
}

/// Rings the turns tighter than `--min-turn-radius`, or, without one, the
/// tightest turn. The smoother reports each turn's exact smallest radius,
/// where it is and whether it meets the minimum; an unsmoothed path turns on
/// the spot (radius 0) at every corner.
fn mark_turns(svg: &mut Svg, path: &PlannedPath, min_radius_m: Option<f64>) {
    let turns: Vec<(Point, f64, bool)> = match &path.smoothed {
        Some(s) => s
            .turns
            .iter()
            .filter(|t| t.turn_rad > 0.0)
            .map(|t| (t.tightest_point, t.min_radius_m, t.meets_min_radius))
            .collect(),
        None => path
            .waypoints
            .windows(3)
            .filter(|w| tig_core::metrics::turning(w) > 0.0)
            .map(|w| (w[1], 0.0, min_radius_m.is_none()))
            .collect(),
    };
    match min_radius_m {
        Some(r_min) => {
            let label = format!("turn tighter than the minimum radius {r_min} m");
            let too_tight: Vec<_> = turns.iter().filter(|(_, _, meets)| !meets).collect();
            for (at, r, _) in &too_tight {
                svg.mark(*at, &format!("r = {r:.1} m"), Style::TURN_MARK, &label);
            }
            if too_tight.is_empty() {
                svg.legend_line(&format!("every turn meets the minimum turn radius {r_min} m"));
            }
        }
        None => {
            if let Some((at, r, _)) = turns.iter().min_by(|a, b| a.1.total_cmp(&b.1)) {
                let label = "tightest turn (no minimum turn radius set)";
                svg.mark(*at, &format!("r = {r:.1} m"), Style::TURN_MARK, label);
            }
        }
    }
}
