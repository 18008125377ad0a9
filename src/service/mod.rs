//! The gRPC service `tig.v1.PlannerService` (`proto/tig/v1/planner.proto`):
//! map sessions, obstacle updates, planning, flights replanned by D-TIG and
//! their event streams. This is the only part of the crate that knows of
//! tokio, tonic or prost; it converts at the edge and calls the pure core.
//!
//! # Layout
//!
//! Each module depends only on modules below it (`tests/tidy.rs` checks
//! that the graph has no cycle, and that proto types stay in the edge):
//!
//! ```text
//! edge    server -> api, health                 the only modules that name pb:
//!         api -> watch, convert, plan_cache     server, health, api, watch,
//!         watch -> convert                      convert, plan_cache
//! domain  fleet -> flights -> feed -> event_log; feed, flights -> events
//!         events -> planning;  fleet, flights -> store
//! base    status, config, auth, quota, fair, tls, deadline, page, cpu,
//!         request_ids, storage, tenant, metrics, trace, access_log
//!         (used from any layer)
//! ```
//!
//! - [`server`]: `run(listener, config, shutdown)`: health, reflection,
//!   tower layers, graceful shutdown.
//! - [`auth`]: bearer tokens (JWT or static) checked at the edge, the
//!   caller's [`auth::Identity`] and the one table of scopes per RPC.
//! - [`health`]: `grpc.health.v1` whose Watch streams end at shutdown.
//! - [`api`]: the handlers: validate and convert, call one domain function,
//!   convert back, in one frame that logs the outcome and maps the error.
//! - [`watch`]: stream fan-out with bounded buffers and resync; converts
//!   domain events to proto per send.
//! - [`convert`]: proto <-> domain, the only place that builds proto
//!   answers and events.
//! - [`plan_cache`]: PlanPath answers kept per map version for repeated
//!   queries, under one byte budget (keyed and stored as proto).
//! - [`fleet`]: the registry of flights, by id and per map; start, end,
//!   map deletion, the per-map background worker.
//! - [`flights`]: one flight: its knowledge by mode, incremental replans,
//!   the events it publishes.
//! - [`feed`]: a map's event stream: one sequence for its versions and
//!   every flight event on it, its bounded log, the live fan-out.
//! - [`event_log`]: a bounded log of numbered events, for resuming watches.
//! - [`events`]: flight events, blocked reasons and flight views, as
//!   domain values.
//! - [`store`]: map sessions as chains of immutable `Arc` versions.
//! - [`planning`]: one PlanPath plan within its deadline, on a bounded
//!   number of slots.
//! - [`quota`]: per-tenant quotas (counts, the PlanPath rate, watcher
//!   slots) from flags and a reloadable override file.
//! - [`fair`]: the planning slots, admitted round robin across tenants
//!   under a per-tenant cap.
//! - [`request_ids`]: the answers of writes sent with a `request_id`, for
//!   their retries (AIP-155), within a time window and a byte budget.
//! - [`storage`]: the durable state (maps as deltas, flights, request ids)
//!   behind one key-value interface; redb on disk, or memory.
//! - [`tenant`]: whose resources a request sees: the `(tenant, id)` keys
//!   of every registry, and the per-tenant counters of server-picked ids.
//! - [`page`]: pagination of the List RPCs (page size, page tokens).
//! - [`status`]: the service's errors and the one mapping to gRPC codes.
//! - [`deadline`]: `grpc-timeout` and client cancellation as planner budget,
//!   and the commit rule of writes (no commit once the caller gave up).
//! - [`cpu`]: CPU-heavy work on the blocking pool.
//! - [`config`]: limits and tunables.
//! - [`tls`]: TLS and mutual TLS from PEM files, checked at startup.
//! - [`metrics`]: the Prometheus metrics (gRPC calls, plans, replans,
//!   watchers, store commits) and the `/metrics` listener.
//! - [`trace`]: each RPC's span, the caller's W3C `traceparent` as its
//!   parent, its trace id in the logs and the `tig-trace-id` header.
//! - [`access_log`]: one rate-limited line per RPC (method, code, latency,
//!   map or flight, tenant, trace id).

pub mod access_log;
pub mod api;
pub mod auth;
pub mod config;
pub mod convert;
pub mod cpu;
pub mod deadline;
pub mod event_log;
pub mod events;
pub mod fair;
pub mod feed;
pub mod fleet;
pub mod flights;
pub mod health;
pub mod metrics;
pub mod page;
pub mod plan_cache;
pub mod planning;
pub mod quota;
pub mod request_ids;
pub mod server;
pub mod status;
pub mod storage;
pub mod store;
pub mod tenant;
pub mod tls;
pub mod trace;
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
