//! `tig loadgen`: the flags, the connections and the printing of the load
//! scenario in [`tig_planner::loadgen`] (every answer checked; loops bounded
//! in time and count; point it only at your own server).

use super::connect::{endpoint, ClientTlsArgs};
use super::report::{Failure, Status};
use std::process::ExitCode;
use tig_planner::loadgen::{self, Scenario};

#[derive(clap::Args)]
pub struct LoadgenArgs {
    /// The server, HOST:PORT.
    #[arg(long, env = "TIG_LOADGEN_ADDR", default_value = "127.0.0.1:50051")]
    addr: String,
    /// Concurrent clients (requests in flight) per phase.
    #[arg(long, default_value_t = 64)]
    clients: usize,
    /// HTTP/2 connections the clients share.
    #[arg(long, default_value_t = 4)]
    connections: usize,
    /// Seconds per phase (at most 600).
    #[arg(long, default_value_t = 5.0)]
    duration_s: f64,
    /// Active flights on the fleet map.
    #[arg(long, default_value_t = 100)]
    flights: usize,
    /// Obstacle updates in the fleet phase (each waits for its replan).
    #[arg(long, default_value_t = 300)]
    updates: usize,
    /// Only the writers mode: a phase per count (comma-separated, e.g.
    /// `1,8,64`) of that many clients each sending UpdateObstacles back to
    /// back to a map of its own, instead of the usual phases.
    #[arg(long, value_delimiter = ',')]
    writers: Vec<usize>,
    /// Instead of the phases: the fairness run. Tenant B (--token-b) sends distinct PlanPath at
    /// --probe-per-s, alone and then while tenant A (--token-a) keeps --clients plans in flight;
    /// reports B's p50/p99 in both and the p99 ratio (docs/figures.md).
    #[arg(long, requires_all = ["token_a", "token_b"])]
    fairness: bool,
    /// With --fairness: the flooding tenant's bearer token.
    #[arg(long, env = "TIG_LOADGEN_TOKEN_A")]
    token_a: Option<String>,
    /// With --fairness: the probing tenant's bearer token.
    #[arg(long, env = "TIG_LOADGEN_TOKEN_B")]
    token_b: Option<String>,
    /// With --fairness: tenant B's PlanPath per second.
    #[arg(long, default_value_t = 20.0)]
    probe_per_s: f64,
    /// Print exactly one JSON object instead of a table, whatever happens
    /// (docs/cli.md lists its statuses).
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    tls: ClientTlsArgs,
}

pub fn run(args: &LoadgenArgs) -> ExitCode {
    match load(args) {
        Ok(status) => status.exit(),
        Err(f) => f.report(args.json),
    }
}

fn load(args: &LoadgenArgs) -> Result<Status, Failure> {
    if !(args.clients >= 1 && args.connections >= 1 && args.flights >= 1) {
        return Err(Failure::invalid("--clients, --connections and --flights must be >= 1"));
    }
    if args.writers.iter().any(|&n| n == 0 || n > 1024) {
        return Err(Failure::invalid(format!(
            "--writers counts must be in 1..=1024, got {:?}",
            args.writers
        )));
    }
    if !(args.duration_s > 0.0 && args.duration_s <= 600.0) {
        return Err(Failure::invalid(format!("--duration-s must be in (0, 600], got {}", args.duration_s)));
    }
    let endpoint =
        endpoint(&args.addr, &args.tls).map_err(|e| Failure::invalid(format!("{e:#}")))?.tcp_nodelay(true);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| Failure::new(Status::Unavailable, format!("cannot start the runtime: {e}")))?;
    if args.fairness {
        return runtime.block_on(fairness(args, endpoint));
    }
    runtime.block_on(async {
        let mut channels = Vec::new();
        for _ in 0..args.connections {
            let channel = endpoint.clone().connect().await.map_err(|e| {
                Failure::new(Status::Unavailable, format!("cannot connect to {}: {e:#}", args.addr))
            })?;
            channels.push(channel);
        }
        let run_id = format!("loadgen-{}", std::process::id());
        let scenario = Scenario {
            clients: args.clients,
            duration_s: args.duration_s,
            flights: args.flights,
            updates: args.updates,
        };
        let phases = if args.writers.is_empty() {
            loadgen::run(channels, &run_id, &scenario).await
        } else {
            loadgen::writers(channels, &run_id, &args.writers, args.duration_s).await
        }
        .map_err(|e| Failure::new(Status::Failed, format!("{e:#}")))?;
        let errors: usize = phases.iter().map(|p| p.errors).sum();
        let status = if errors == 0 { Status::Ok } else { Status::Failed };

        if args.json {
            let mut summary = loadgen::summary_json(&scenario, args.connections, &phases);
            summary["status"] = status.as_str().into();
            outln!("{summary}");
        } else {
            outln!(
                "{} clients on {} connections, {} s per phase; fleet: {} flights, {} updates",
                args.clients,
                args.connections,
                args.duration_s,
                args.flights,
                args.updates
            );
            outln!(
                "{:<26} {:>9} {:>7} {:>9} {:>12} {:>10} {:>10}",
                "phase",
                "ok",
                "errors",
                "cached",
                "per second",
                "p50 ms",
                "p99 ms"
            );
            for p in &phases {
                outln!(
                    "{:<26} {:>9} {:>7} {:>9} {:>12.0} {:>10.3} {:>10.3}",
                    p.name,
                    p.ok,
                    p.errors,
                    p.cached,
                    p.throughput(),
                    p.percentile(0.5).as_secs_f64() * 1e3,
                    p.percentile(0.99).as_secs_f64() * 1e3
                );
            }
        }
        Ok(status)
    })
}

/// `--fairness`: B alone, then B beside A's flood, and the ratio of B's p99s.
async fn fairness(args: &LoadgenArgs, endpoint: tonic::transport::Endpoint) -> Result<Status, Failure> {
    if !(args.probe_per_s > 0.0 && args.probe_per_s <= 1000.0) {
        return Err(Failure::invalid(format!(
            "--probe-per-s must be in (0, 1000], got {}",
            args.probe_per_s
        )));
    }
    let f = loadgen::fairness::Fairness {
        flood_clients: args.clients,
        probe_per_s: args.probe_per_s,
        duration_s: args.duration_s,
        token_a: args.token_a.clone().unwrap_or_default(),
        token_b: args.token_b.clone().unwrap_or_default(),
    };
    let run_id = format!("fair-{}", std::process::id());
    let r = loadgen::fairness::run(endpoint, args.connections, &run_id, &f)
        .await
        .map_err(|e| Failure::new(Status::Failed, format!("{e:#}")))?;
    let errors = r.unloaded.errors + r.loaded.errors + r.flood.errors;
    let status = if errors == 0 { Status::Ok } else { Status::Failed };
    if args.json {
        let mut summary = r.json();
        summary["clients"] = args.clients.into();
        summary["probe_per_s"] = args.probe_per_s.into();
        summary["status"] = status.as_str().into();
        outln!("{summary}");
    } else {
        outln!(
            "fairness: tenant B at {}/s, alone and beside tenant A's {} plans in flight, {} s each",
            args.probe_per_s,
            args.clients,
            args.duration_s
        );
        outln!(
            "{:<22} {:>7} {:>7} {:>12} {:>10} {:>10}",
            "phase",
            "ok",
            "errors",
            "per second",
            "p50 ms",
            "p99 ms"
        );
        for p in [&r.unloaded, &r.loaded, &r.flood] {
            outln!(
                "{:<22} {:>7} {:>7} {:>12.0} {:>10.3} {:>10.3}",
                p.name,
                p.ok,
                p.errors,
                p.throughput(),
                p.percentile(0.5).as_secs_f64() * 1e3,
                p.percentile(0.99).as_secs_f64() * 1e3
            );
        }
        outln!("A refused by its rate quota: {}", r.flood_limited);
        outln!("B's p99 beside the flood / alone: {:.2}", r.ratio());
    }
    Ok(status)
}
