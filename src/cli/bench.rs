//! `tig bench`: S-TIG plan time per map family and over a scaling series,
//! with the time to verify each returned path in the same run. Build with
//! `--release`; the numbers are single-threaded.
//!
//! Every timed path is also verified, so the bench cannot report a fast
//! planner that returns wrong paths.

use std::process::ExitCode;
use std::time::{Duration, Instant};
use tig_core::dynamic::{popups_across_path, simulate, Mode, Outcome, SimParams};
use tig_core::geometry::Point;
use tig_core::map::MapFile;
use tig_core::mapgen::{generate, scaling_map, Family};
use tig_core::planner::{Budget, Planner, PlannerKind, STig, STigParams, TangentGraph};
use tig_core::scene::Scene;
use tig_core::smoothing::SmoothParams;
use tig_core::verify::verify_polyline;

#[derive(clap::Args)]
pub struct BenchArgs {
    /// static: S-TIG plan time per family and the scaling series; dynamic:
    /// D-TIG replan time per event and unknown-map flown length; paper: the
    /// paper's cases C1-C32 with every planner (tables 2-4); suite: every
    /// planner on N maps per family and hard family, against the optimum.
    #[arg(value_enum, default_value = "static")]
    suite: Suite,
    /// Maps per family (seeds 1..=N); default 50, 100 for `suite`.
    #[arg(long)]
    maps: Option<u64>,
    /// Timed runs per map; the map's time is their median.
    #[arg(long, default_value_t = 5)]
    repeat: usize,
    /// Planner variant: s-tig or s-tig-paper.
    #[arg(long, default_value = "s-tig")]
    planner: String,
    /// Skip the 100 / 1,000 / 10,000 obstacle scaling series.
    #[arg(long)]
    no_scaling: bool,
    /// S-TIG with neighbour tangents (`tig plan --thorough`).
    #[arg(long)]
    thorough: bool,
    /// Also compute the exact optimum (tangent-graph planner) of every family
    /// map and report S-TIG's length over it (median and worst).
    #[arg(long)]
    optimum: bool,
    /// Output directory of `tig bench paper` (JSON, CSV, tables, SVGs).
    #[arg(long, default_value = "bench-results")]
    out: std::path::PathBuf,
}

impl BenchArgs {
    fn maps_or(&self, default: u64) -> u64 {
        self.maps.unwrap_or(default)
    }
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Suite {
    Static,
    Dynamic,
    Paper,
    /// The extended seeded suite (`tig bench suite`).
    #[value(name = "suite")]
    Extended,
}

struct Sample {
    /// S-TIG's length over the exact optimum, when asked for and both exist.
    ratio: Option<f64>,
    plan: Duration,
    verify: Duration,
    length: Option<f64>,
    expansions: usize,
}

fn run_map(stig: &STig, file: &MapFile, repeat: usize, optimum: bool) -> Sample {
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
            (t.elapsed(), Some(length(&plan.waypoints)), plan.stats.expansions)
        }
        Err(no) => (Duration::ZERO, None, no.stats.expansions),
    };
    let ratio = if optimum {
        let best = TangentGraph::default().optimal_path(&scene, file.start, file.goal, &Budget::default());
        match (&best, length) {
            (Ok(best), Some(len)) => Some(len / best.exact_length_m),
            (Ok(_), None) => {
                outln!("  {}: S-TIG found no path but the optimum exists", file.map.name);
                None
            }
            _ => None,
        }
    } else {
        None
    };
    Sample { ratio, plan: times[times.len() / 2], verify, length, expansions }
}

fn length(path: &[Point]) -> f64 {
    path.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

fn quantile(sorted: &[Duration], q: f64) -> Duration {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn us(d: Duration) -> f64 {
    d.as_secs_f64() * 1e6
}

fn report(label: &str, samples: &[Sample]) {
    let mut plan: Vec<_> = samples.iter().map(|s| s.plan).collect();
    let mut verify: Vec<_> = samples.iter().filter(|s| s.length.is_some()).map(|s| s.verify).collect();
    let mut exp: Vec<_> = samples.iter().map(|s| s.expansions).collect();
    let mut ratios: Vec<f64> = samples.iter().filter_map(|s| s.ratio).collect();
    plan.sort();
    verify.sort();
    exp.sort();
    ratios.sort_by(f64::total_cmp);
    let solved = samples.iter().filter(|s| s.length.is_some()).count();
    let verify_median = if verify.is_empty() { 0.0 } else { us(quantile(&verify, 0.5)) };
    let ratio = |q: f64| match ratios.len() {
        0 => "-".to_string(),
        n => format!("{:.4}", ratios[((n - 1) as f64 * q).round() as usize]),
    };
    outln!(
        "{label:<22} {:>5}/{:<5} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>9} {:>9} {:>9}",
        solved,
        samples.len(),
        us(quantile(&plan, 0.5)),
        us(quantile(&plan, 0.9)),
        us(*plan.last().unwrap()),
        verify_median,
        exp[exp.len() / 2],
        ratio(0.5),
        ratio(1.0),
    );
}

pub fn run(args: &BenchArgs) -> anyhow::Result<ExitCode> {
    if cfg!(debug_assertions) {
        outln!("warning: debug build; run `cargo run --release -- bench` for real figures");
    }
    match args.suite {
        Suite::Static => run_static(args),
        Suite::Dynamic => run_dynamic(args),
        Suite::Paper => super::bench_paper::run(&args.out),
        Suite::Extended => super::bench_suite::run(args.maps_or(100), &args.out),
    }
}

fn run_static(args: &BenchArgs) -> anyhow::Result<ExitCode> {
    let kind: PlannerKind = args.planner.parse()?;
    let Some(variant) = kind.stig_variant() else {
        anyhow::bail!("tig bench static times S-TIG only: --planner s-tig or s-tig-paper, not {kind}")
    };
    let stig =
        STig { params: STigParams { variant, neighbour_tangents: args.thorough, ..STigParams::default() } };
    outln!(
        "planner {} ({} maps per family, median of {} runs per map)",
        stig.name(),
        args.maps_or(50),
        args.repeat
    );
    outln!(
        "{:<22} {:>11} {:>10} {:>10} {:>10} {:>10} {:>9} {:>9} {:>9}",
        "family",
        "solved",
        "p50 us",
        "p90 us",
        "max us",
        "verify us",
        "p50 exp",
        "/opt p50",
        "/opt max"
    );
    for family in Family::ALL {
        let samples: Vec<_> = (1..=args.maps_or(50))
            .map(|seed| run_map(&stig, &generate(family, seed), args.repeat, args.optimum))
            .collect();
        report(&family.to_string(), &samples);
    }
    if !args.no_scaling {
        for n in [100, 1_000, 10_000] {
            let samples: Vec<_> = (1..=5)
                .map(|seed| run_map(&stig, &scaling_map(n, 10_000.0, seed), args.repeat, false))
                .collect();
            report(&format!("scaling {n} / 10 km"), &samples);
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Replan time per event and, for the unknown map, the flown length over the
/// S-TIG length on the fully known map; every trajectory is checked by the
/// simulator against every obstacle that existed.
fn run_dynamic(args: &BenchArgs) -> anyhow::Result<ExitCode> {
    let mut params = SimParams::default();
    params.flight.smoothing = Some(SmoothParams::default());
    outln!(
        "D-TIG, {} maps per family, sensor range {} m, {} m/s, step {} s",
        args.maps_or(50),
        params.sensor_range_m,
        params.speed_mps,
        params.step_s
    );
    outln!(
        "{:<8} {:<8} {:>7} {:>10} {:>10} {:>10}   {:>9} {:>9}  outcomes",
        "family",
        "mode",
        "events",
        "p50 us",
        "p90 us",
        "max us",
        "len p50",
        "len max"
    );
    for family in Family::ALL {
        for mode in [Mode::Partial, Mode::Unknown] {
            params.mode = mode;
            let mut times = Vec::new();
            let mut ratios = Vec::new();
            let (mut reached, mut unreachable, mut collisions) = (0, 0, 0);
            for seed in 1..=args.maps_or(50) {
                let file = generate(family, seed);
                let popups = if mode == Mode::Partial {
                    popups_across_path(&file, params.sensor_range_m, 3)
                } else {
                    Vec::new()
                };
                let r = simulate(&file, &popups, &params)
                    .map_err(|e| anyhow::anyhow!("{family} seed {seed}: {e}"))?;
                times.extend(r.replans.iter().map(|e| e.replan_time));
                match r.outcome {
                    Outcome::Reached => reached += 1,
                    Outcome::Unreachable { .. } => unreachable += 1,
                    Outcome::Collision { .. } => collisions += 1,
                }
                if mode == Mode::Unknown && r.outcome == Outcome::Reached {
                    let scene = Scene::new(file.map.clone()).expect("generated maps are valid");
                    if let Ok(plan) = STig::default().plan(&scene, file.start, file.goal, &Budget::default())
                    {
                        ratios.push(r.flown_length_m / length(&plan.waypoints));
                    }
                }
            }
            times.sort();
            ratios.sort_by(f64::total_cmp);
            let t = |q: f64| if times.is_empty() { 0.0 } else { us(quantile(&times, q)) };
            let ratio = |q: f64| {
                if ratios.is_empty() {
                    "-".to_string()
                } else {
                    format!("{:.3}", ratios[((ratios.len() - 1) as f64 * q).round() as usize])
                }
            };
            outln!(
                "{:<8} {:<8} {:>7} {:>10.1} {:>10.1} {:>10.1}   {:>9} {:>9}  {reached} reached, {unreachable} unreachable, {collisions} collisions",
                family.to_string(),
                if mode == Mode::Partial { "partial" } else { "unknown" },
                times.len(),
                t(0.5),
                t(0.9),
                t(1.0),
                ratio(0.5),
                ratio(1.0),
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
