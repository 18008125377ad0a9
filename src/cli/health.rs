//! `tig health`: asks a server's `grpc.health.v1.Health/Check`; exits 0 when
//! SERVING, 1 otherwise. Small enough to be a container's health check.

use super::connect::{endpoint, ClientTlsArgs};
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
    #[command(flatten)]
    tls: ClientTlsArgs,
}

pub fn run(args: &HealthArgs) -> anyhow::Result<ExitCode> {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let timeout = Duration::from_millis(args.timeout_ms);
    // Bad flags or files are a usage error (exit 1 with the message), not
    // UNREACHABLE.
    let endpoint = endpoint(&args.addr, &args.tls)?;
    let status = runtime.block_on(async {
        let check = async {
            let channel = endpoint.connect_timeout(timeout).connect().await?;
            let response = HealthClient::new(channel)
                .check(HealthCheckRequest { service: args.service.clone() })
                .await?;
            anyhow::Ok(response.into_inner().status)
        };
        tokio::time::timeout(timeout, check).await.map_err(|_| anyhow::anyhow!("timed out"))?
    });
    match status {
        Ok(s) if s == ServingStatus::Serving as i32 => {
            println!("SERVING");
            Ok(ExitCode::SUCCESS)
        }
        Ok(s) => {
            println!(
                "{}",
                ServingStatus::try_from(s).map_or("UNKNOWN".into(), |s| s.as_str_name().to_string())
            );
            Ok(ExitCode::from(1))
        }
        Err(e) => {
            println!("UNREACHABLE: {e:#}");
            Ok(ExitCode::from(1))
        }
    }
}
