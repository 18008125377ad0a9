//! `tig bench`: the flags of every suite and their printing; the harnesses
//! themselves (S-TIG plan time per map family and over a scaling series,
//! D-TIG replan time, the paper's tables, the extended suite) are the
//! `tig_bench` crate. Build with `--release`; the numbers are
//! single-threaded.

use super::progress::Bar;
use std::process::ExitCode;
use tig_bench::timing::{self, Sample};
use tig_bench::Progress as _;
use tig_core::dynamic::Mode;
use tig_core::mapgen::{generate, scaling_map, Family};
use tig_core::planner::{Planner, PlannerKind, STig, STigParams};

#[derive(clap::Args)]
pub struct BenchArgs {
    /// static: S-TIG plan time per family and the scaling series; dynamic:
    /// D-TIG replan time per event and unknown-map flown length; paper: the
    /// paper's cases C1-C32 with every planner (tables 2-4); suite: every
    /// planner on N maps per family and hard family, against the optimum;
    /// clearance: the offset model against eq1 on the suite's maps (default 20).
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
    /// The offset clearance model against Eq. 1 on the suite's maps:
    /// length, plan time, real clearance and the corridors it closes.
    Clearance,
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
        Suite::Clearance => {
            let bar = Bar::new("maps");
            let (_, text) = tig_bench::clearance::run(args.maps_or(20), &bar);
            drop(bar);
            outln!("{text}");
            Ok(ExitCode::SUCCESS)
        }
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
    outln!("{}", timing::header());
    let bar = Bar::new("maps");
    let scaling: &[usize] = if args.no_scaling { &[] } else { &[100, 1_000, 10_000] };
    bar.add_total(Family::ALL.len() as u64 * args.maps_or(50) + 5 * scaling.len() as u64);
    for family in Family::ALL {
        let samples: Vec<Sample> = (1..=args.maps_or(50))
            .map(|seed| {
                let file = generate(family, seed);
                let sample = timing::run_map(&stig, &file, args.repeat, args.optimum);
                if sample.missed_optimum {
                    bar.suspend(|| outln!("  {}: S-TIG found no path but the optimum exists", file.map.name));
                }
                bar.done(&file.map.name);
                sample
            })
            .collect();
        bar.suspend(|| outln!("{}", timing::row(&family.to_string(), &samples)));
    }
    for &n in scaling {
        let samples: Vec<_> = (1..=5)
            .map(|seed| {
                let sample = timing::run_map(&stig, &scaling_map(n, 10_000.0, seed), args.repeat, false);
                bar.done(&format!("scaling {n}, seed {seed}"));
                sample
            })
            .collect();
        bar.suspend(|| outln!("{}", timing::row(&format!("scaling {n} / 10 km"), &samples)));
    }
    Ok(ExitCode::SUCCESS)
}

/// Replan time per event and, for the unknown map, the flown length over the
/// S-TIG length on the fully known map (`tig_bench::dynamic`).
fn run_dynamic(args: &BenchArgs) -> anyhow::Result<ExitCode> {
    let params = tig_bench::dynamic::params();
    for line in tig_bench::dynamic::header(args.maps_or(50), &params) {
        outln!("{line}");
    }
    let bar = Bar::new("flights");
    bar.add_total(Family::ALL.len() as u64 * 2 * args.maps_or(50));
    for family in Family::ALL {
        for mode in [Mode::Partial, Mode::Unknown] {
            let row = tig_bench::dynamic::row(family, mode, args.maps_or(50), &params, &bar)?;
            bar.suspend(|| outln!("{row}"));
        }
    }
    Ok(ExitCode::SUCCESS)
}
