//! tig-planner: the gRPC service around the pure planning core [`tig_core`].
//!
//! The `tig` command line lives in `main.rs` and `cli/`; this library is what
//! it and the integration tests share.
//!
//! # Layout
//! - [`service`]: the gRPC service (`tig serve`): versioned map sessions,
//!   planning, flights replanned by D-TIG and their event streams. The only
//!   place that knows of tokio and tonic; it converts proto to core types at
//!   the edge and calls [`tig_core`].

pub mod service;
