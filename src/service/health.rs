//! `grpc.health.v1.Health`: tonic-health's service, except that its Watch
//! streams end at shutdown.
//!
//! tonic-health's own Watch stream lives as long as its status channel, that
//! is as long as the server, and graceful shutdown waits for every open
//! stream: one load balancer holding a Watch open kept the server alive for
//! the whole drain timeout. Here each Watch is forwarded by a task that stops
//! when the server does, after sending the final status (NOT_SERVING), and
//! the stream then ends with status OK, like the planner's watch streams.

use std::sync::Arc;
use tokio::sync::{mpsc, watch};
use tokio_stream::wrappers::ReceiverStream;
use tokio_stream::StreamExt;
use tonic::{Request, Response, Status};
use tonic_health::pb::health_server::{Health, HealthServer};
use tonic_health::pb::{HealthCheckRequest, HealthCheckResponse};
use tonic_health::server::{HealthReporter, HealthService};

/// The health service reporting what `reporter` sets; its Watch streams end
/// once `stop` turns true (or its sender is dropped).
pub fn health_server(reporter: &HealthReporter, stop: watch::Receiver<bool>) -> HealthServer<StoppingHealth> {
    HealthServer::new(StoppingHealth {
        inner: Arc::new(HealthService::from_health_reporter(reporter.clone())),
        stop,
    })
}

/// tonic-health's [`HealthService`] with Watch streams that end at shutdown.
pub struct StoppingHealth {
    /// Shared with the forwarding tasks, which ask it for the final status.
    inner: Arc<HealthService>,
    stop: watch::Receiver<bool>,
}

#[tonic::async_trait]
impl Health for StoppingHealth {
    async fn check(
        &self,
        request: Request<HealthCheckRequest>,
    ) -> Result<Response<HealthCheckResponse>, Status> {
        self.inner.check(request).await
    }

    type WatchStream = ReceiverStream<Result<HealthCheckResponse, Status>>;

    async fn watch(
        &self,
        request: Request<HealthCheckRequest>,
    ) -> Result<Response<Self::WatchStream>, Status> {
        let service = request.get_ref().service.clone();
        let mut statuses = self.inner.watch(request).await?.into_inner();
        let (inner, mut stop) = (self.inner.clone(), self.stop.clone());
        let (tx, rx) = mpsc::channel(1);
        tokio::spawn(async move {
            let mut last_sent = None;
            loop {
                let next = tokio::select! {
                    next = statuses.next() => next,
                    _ = stop.wait_for(|s| *s) => break,
                };
                let Some(item) = next else { return };
                last_sent = item.as_ref().ok().map(|r| r.status);
                if tx.send(item).await.is_err() {
                    return;
                }
            }
            // Shutdown sets NOT_SERVING before it signals `stop`, but whether
            // the status stream had yielded that change yet is a race: ask
            // once more so the watcher always learns the final status.
            if let Ok(now) = inner.check(Request::new(HealthCheckRequest { service })).await {
                let now = now.into_inner();
                if Some(now.status) != last_sent {
                    let _ = tx.send(Ok(now)).await;
                }
            }
        });
        Ok(Response::new(ReceiverStream::new(rx)))
    }
}
