//! `tig bench`: S-TIG plan time per map family and over a scaling series,
//! with the time to verify each returned path in the same run. Build with
//! `--release`; the numbers are single-threaded.
//!
//! Every timed path is also verified, so the bench cannot report a fast
//! planner that returns wrong paths.

use std::process::ExitCode;
use std::time::{Duration, Instant};
use tig_planner::geometry::Point;
use tig_planner::map::MapFile;
use tig_planner::mapgen::{generate, scaling_map, Family};
use tig_planner::planner::{Budget, Planner, STig, STigParams, Variant};
use tig_planner::scene::Scene;
use tig_planner::verify::verify_polyline;

#[derive(clap::Args)]
pub struct BenchArgs {
    /// Maps per family (seeds 1..=N).
    #[arg(long, default_value_t = 50)]
    maps: u64,
    /// Timed runs per map; the map's time is their median.
    #[arg(long, default_value_t = 5)]
    repeat: usize,
    /// Planner variant: s-tig or s-tig-paper.
    #[arg(long, default_value = "s-tig")]
    planner: String,
    /// Skip the 100 / 1,000 / 10,000 obstacle scaling series.
    #[arg(long)]
    no_scaling: bool,
}

struct Sample {
    plan: Duration,
    verify: Duration,
    length: Option<f64>,
    expansions: usize,
}

fn run_map(stig: &STig, file: &MapFile, repeat: usize) -> Sample {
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
    Sample { plan: times[times.len() / 2], verify, length, expansions }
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
    plan.sort();
    verify.sort();
    exp.sort();
    let solved = samples.iter().filter(|s| s.length.is_some()).count();
    let verify_median = if verify.is_empty() { 0.0 } else { us(quantile(&verify, 0.5)) };
    println!(
        "{label:<22} {:>5}/{:<5} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>9}",
        solved,
        samples.len(),
        us(quantile(&plan, 0.5)),
        us(quantile(&plan, 0.9)),
        us(*plan.last().unwrap()),
        verify_median,
        exp[exp.len() / 2],
    );
}

pub fn run(args: &BenchArgs) -> anyhow::Result<ExitCode> {
    let variant = match args.planner.as_str() {
        "s-tig" => Variant::CostSoFar,
        "s-tig-paper" => Variant::Paper,
        other => anyhow::bail!("unknown planner {other:?} (s-tig, s-tig-paper)"),
    };
    let stig = STig { params: STigParams { variant, ..STigParams::default() } };
    if cfg!(debug_assertions) {
        println!("warning: debug build; run `cargo run --release -- bench` for real figures");
    }
    println!(
        "planner {} ({} maps per family, median of {} runs per map)",
        stig.name(),
        args.maps,
        args.repeat
    );
    println!(
        "{:<22} {:>11} {:>10} {:>10} {:>10} {:>10} {:>9}",
        "family", "solved", "p50 us", "p90 us", "max us", "verify us", "p50 exp"
    );
    for family in Family::ALL {
        let samples: Vec<_> =
            (1..=args.maps).map(|seed| run_map(&stig, &generate(family, seed), args.repeat)).collect();
        report(&family.to_string(), &samples);
    }
    if !args.no_scaling {
        for n in [100, 1_000, 10_000] {
            let samples: Vec<_> =
                (1..=5).map(|seed| run_map(&stig, &scaling_map(n, 10_000.0, seed), args.repeat)).collect();
            report(&format!("scaling {n} / 10 km"), &samples);
        }
    }
    Ok(ExitCode::SUCCESS)
}
