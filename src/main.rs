//! The `tig` command line: plan on a map file, generate seeded maps, and run
//! the planner benchmark. All file I/O and process exit codes live here; the
//! library stays pure. The exit codes and the `--json` statuses are one table
//! in `cli::report` (docs/cli.md).

mod cli;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "tig", version, about = "Tangent Intersection Guidance path planner for delivery UAVs")]
struct Args {
    #[command(subcommand)]
    command: Command,
}

// One value, parsed once at start: the size of its largest variant (`serve`'s
// flags) costs nothing worth a box.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Command {
    /// Plan a path on a map file (exit 0: path, 1: invalid input, 2: no path,
    /// 70: path withheld by the exact check).
    Plan(cli::plan::PlanArgs),
    /// Generate a seeded random map like the paper's experiments.
    Gen(cli::gen::GenArgs),
    /// Fly a map with D-TIG: pop-ups on a partially known map, or an unknown
    /// map sensed within range (exit 0: reached, 2: unreachable, 3: collision).
    Simulate(cli::simulate::SimulateArgs),
    /// Benchmark S-TIG per map family and over a scaling series.
    Bench(cli::bench::BenchArgs),
    /// Run the gRPC server (tig.v1.PlannerService, health, reflection).
    // Boxed: its flags make it several times the size of the others.
    Serve(Box<cli::serve::ServeArgs>),
    /// Check a server's health (exit 0: SERVING, 1: anything else).
    Health(cli::health::HealthArgs),
    /// Load a running server with concurrent clients and report latencies.
    Loadgen(cli::loadgen::LoadgenArgs),
    /// Credentials for development: sign a JWT (`--key ...`), make a key
    /// pair (`keygen`) or a static token and its tokens-file line (`hash`).
    Token(cli::token::TokenArgs),
    /// Write a stopped server's store as JSON lines (docs/backup.md).
    Export(cli::export::ExportArgs),
    /// Read an export into an empty data directory (or replace one with --force).
    Import(cli::export::ImportArgs),
    /// Back up a running server's store online (its Backup RPC, scope planner.admin).
    Backup(cli::export::BackupArgs),
}

fn main() -> ExitCode {
    let args = match Args::try_parse() {
        Ok(args) => args,
        Err(e)
            if e.use_stderr()
                && cli::logging::json_requested(std::env::args_os(), std::env::var_os("TIG_LOG_FORMAT")) =>
        {
            // `tig serve --log-format json`: its logs are JSON lines, and so is this one.
            let message = e.render().to_string();
            let first = message.lines().next().unwrap_or_default().trim_start_matches("error: ");
            eprintln!("{}", cli::logging::fatal_json(first, cli::report::Status::Usage.as_str()));
            return cli::report::Status::Usage.exit();
        }
        Err(e) => return cli::report::usage(&e, cli::report::json_requested(std::env::args_os())),
    };
    // The subcommands with --json report every failure themselves; the
    // others end here with exit 1 and the message on stderr.
    let result = match args.command {
        Command::Plan(a) => Ok(cli::plan::run(&a)),
        Command::Gen(a) => cli::gen::run(&a),
        Command::Simulate(a) => Ok(cli::simulate::run(&a)),
        Command::Bench(a) => cli::bench::run(&a),
        Command::Serve(a) => cli::serve::run(&a),
        Command::Health(a) => Ok(cli::health::run(&a)),
        Command::Loadgen(a) => Ok(cli::loadgen::run(&a)),
        Command::Token(a) => cli::token::run(&a),
        Command::Export(a) => Ok(cli::export::run_export(&a)),
        Command::Import(a) => Ok(cli::export::run_import(&a)),
        Command::Backup(a) => Ok(cli::export::run_backup(&a)),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("tig: {e:#}");
            ExitCode::from(1)
        }
    }
}
