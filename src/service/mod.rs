//! The gRPC service `tig.v1.PlannerService` (`proto/tig/v1/planner.proto`):
//! map sessions, obstacle updates, planning, flights replanned by D-TIG and
//! their event streams. This is the only part of the crate that knows of
//! tokio, tonic or prost; it converts at the edge and calls the pure core.
//!
//! # Layout
//! - [`server`]: `run(listener, config, shutdown)`: health, reflection,
//!   tower layers, graceful shutdown.
//! - [`health`]: `grpc.health.v1` whose Watch streams end at shutdown.
//! - [`api`]: the handlers: validate, convert, call the domain, map the
//!   error, convert back.
//! - [`store`]: map sessions as chains of immutable `Arc` versions.
//! - [`flights`]: flights on a map, their knowledge by mode, incremental
//!   replans, the per-map background worker.
//! - [`watch`]: stream fan-out with bounded buffers and resync.
//! - [`plan_cache`]: PlanPath answers kept per map version for repeated
//!   queries, under one byte budget.
//! - [`convert`]: proto <-> core.
//! - [`page`]: pagination of the List RPCs (page size, page tokens).
//! - [`status`]: the service's errors and the one mapping to gRPC codes.
//! - [`deadline`]: `grpc-timeout` and client cancellation as planner budget.
//! - [`config`]: limits and tunables.
//! - [`tls`]: TLS and mutual TLS from PEM files, checked at startup.

pub mod api;
pub mod config;
pub mod convert;
pub mod deadline;
pub mod flights;
pub mod health;
pub mod page;
pub mod plan_cache;
pub mod server;
pub mod status;
pub mod store;
pub mod tls;
pub mod watch;

pub use config::ServiceConfig;
pub use server::{run, ServeError, SERVICE_NAME};

/// The generated `tig.v1` messages, server and client.
#[allow(clippy::all, missing_docs)]
pub mod pb {
    tonic::include_proto!("tig.v1");
    /// The encoded descriptor set of `tig.v1` and the types it imports, for
    /// server reflection.
    pub const FILE_DESCRIPTOR_SET: &[u8] = tonic::include_file_descriptor_set!("tig_v1_descriptor");
}
