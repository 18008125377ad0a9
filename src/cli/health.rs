//! `tig health`: asks a server's `grpc.health.v1.Health/Check`; exits 0 when
//! SERVING, 1 otherwise. Small enough to be a container's health check.
//! Without `--json` it prints the serving status (or `UNREACHABLE: why`) on
//! stdout, as scripts grep for it.

use super::connect::{endpoint, ClientTlsArgs};
use super::report::{Failure, Status};
use serde_json::json;
use std::process::ExitCode;
use std::time::Duration;
use tonic_health::pb::health_check_response::ServingStatus;
use tonic_health::pb::health_client::HealthClient;
use tonic_health::pb::HealthCheckRequest;

#[derive(clap::Args)]
pub struct HealthArgs {
    /// The server, HOST:PORT (or a full http:// or https:// URI).
    #[arg(long, env = "TIG_HEALTH_ADDR", default_value = "127.0.0.1:50051")]
    addr: String,
    /// The service to ask about; empty means the whole server.
    #[arg(long, default_value = "")]
    service: String,
    /// Give up after this many milliseconds.
    #[arg(long, default_value_t = 2_000)]
    timeout_ms: u64,
    /// Print exactly one JSON object: {"status": "ok" | "not_serving" |
    /// "unavailable" | "invalid", ...}.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    tls: ClientTlsArgs,
}

pub fn run(args: &HealthArgs) -> ExitCode {
    let (status, serving) = match check(args) {
        Ok(serving) => (if serving == "SERVING" { Status::Ok } else { Status::NotServing }, serving),
        Err(f) => {
            if args.json {
                outln!("{}", f.json());
            } else if f.status == Status::Unavailable {
                outln!("UNREACHABLE: {}", f.message);
            } else {
                eprintln!("{}: {}", f.status, f.message);
            }
            return f.status.exit();
        }
    };
    if args.json {
        outln!("{}", json!({ "status": status.as_str(), "serving_status": serving }));
    } else {
        outln!("{serving}");
    }
    status.exit()
}

/// The server's serving status, `SERVING`, `NOT_SERVING`, ...
fn check(args: &HealthArgs) -> Result<String, Failure> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| Failure::new(Status::Unavailable, format!("cannot start the runtime: {e}")))?;
    let timeout = Duration::from_millis(args.timeout_ms);
    // Bad flags or files are invalid input (exit 1 with the message), not
    // UNREACHABLE.
    let endpoint = endpoint(&args.addr, &args.tls).map_err(|e| Failure::invalid(format!("{e:#}")))?;
    let status = runtime.block_on(async {
        let check = async {
            let channel = endpoint.connect_timeout(timeout).connect().await?;
            let response =
                HealthClient::new(channel).check(HealthCheckRequest { service: args.service.clone() }).await;
            match response {
                Ok(r) => anyhow::Ok(r.into_inner().status),
                // The health protocol's answer for a service it does not
                // know: the server is up, the service is not serving.
                Err(s) if s.code() == tonic::Code::NotFound => Ok(ServingStatus::ServiceUnknown as i32),
                Err(s) => Err(s.into()),
            }
        };
        tokio::time::timeout(timeout, check).await.map_err(|_| anyhow::anyhow!("timed out"))?
    });
    let s = status.map_err(|e| Failure::new(Status::Unavailable, format!("{e:#}")))?;
    Ok(ServingStatus::try_from(s).map_or("UNKNOWN".into(), |s| s.as_str_name().to_string()))
}
