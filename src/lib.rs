//! tig-planner: the gRPC service around the pure planning core [`tig_core`].
//!
//! The `tig` command line lives in `main.rs` and `cli/`; this library is what
//! it and the integration tests share. The benchmark harnesses are the
//! `tig_bench` crate.
//!
//! # Layout
//! - [`service`]: the gRPC service (`tig serve`): versioned map sessions,
//!   planning, flights replanned by D-TIG and their event streams. The only
//!   server-side place that knows of tokio and tonic; it converts proto to
//!   core types at the edge and calls [`tig_core`].
//! - [`loadgen`]: the load scenario of `tig loadgen` (what each client sends,
//!   how every answer is checked, the latency statistics), a tonic client of
//!   the service.

pub mod loadgen;
pub mod service;
