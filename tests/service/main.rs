//! The gRPC service end to end: each test starts the real server on an
//! ephemeral port and drives it with the generated tonic client. Paths that
//! come back are checked again here with the core's exact verifier, on the
//! map version the server says it planned on.
//!
//! One test binary (`cargo test --test service`) with a module per concern:
//! every file directly under `tests/` would be a binary of its own, linking
//! tonic again (matklad, "Delete Cargo Integration Tests").

mod support;

mod flights;
mod lifecycle;
mod maps;
mod planning;
mod tls;
mod watch;
