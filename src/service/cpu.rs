//! CPU-heavy domain work (scene builds, plans, flight syncs) runs on tokio's
//! blocking pool, never on the async threads that serve the other requests.

use super::status::ServiceError;

/// Runs `f` on the blocking pool; a panic there becomes INTERNAL instead of
/// taking the server down.
pub async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, ServiceError> + Send + 'static,
) -> Result<T, ServiceError> {
    tokio::task::spawn_blocking(f).await.map_err(|e| ServiceError::Internal(format!("task failed: {e}")))?
}
