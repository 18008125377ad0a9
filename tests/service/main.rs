//! The gRPC service end to end: each test starts the real server on an
//! ephemeral port and drives it with the generated tonic client. Paths that
//! come back are checked again here with the core's exact verifier, on the
//! map version the server says it planned on.
//!
//! One test binary (`cargo test --test service`) with a module per concern:
//! every file directly under `tests/` would be a binary of its own, linking
//! tonic again (matklad, "Delete Cargo Integration Tests").
//!
//! Time is real here, not tokio's paused clock, which would shorten no wait:
//! no test waits for a server timer to fire (the drain timeout is what the
//! shutdown tests show is *not* waited for), and a planning deadline is a
//! `std::time::Instant` that the planner checks itself, on the blocking pool,
//! during whose work a paused current-thread runtime does not auto-advance.
//! The `tokio::time` timeouts are safety nets; a paused clock would fire them
//! the first time a poll finds the loopback I/O they guard not yet ready.

mod support;

mod auth;
mod backup;
mod bounds;
mod budget;
mod crash;
mod disk;
mod durable;
mod flights;
mod health_load;
mod lifecycle;
mod maps;
mod metrics;
mod observability;
mod planning;
mod quota;
mod release;
mod tenants;
mod tls;
mod watch;
mod writes;
