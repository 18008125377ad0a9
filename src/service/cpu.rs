//! CPU-heavy domain work (scene builds, plans, flight syncs) runs on tokio's
//! blocking pool, never on the async threads that serve the other requests.

use super::status::ServiceError;

/// Runs `f` on the blocking pool, in the caller's tracing span (so its logs
/// and spans stay in the request's trace); a panic there becomes INTERNAL
/// instead of taking the server down.
pub async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, ServiceError> + Send + 'static,
) -> Result<T, ServiceError> {
    let span = tracing::Span::current();
    tokio::task::spawn_blocking(move || span.in_scope(f))
        .await
        .map_err(|e| ServiceError::Internal(format!("task failed: {e}")))?
}
