//! Subcommands of the `tig` binary.

/// `println!` that ignores a closed standard output, so `tig ... | head`
/// ends quietly instead of panicking on the broken pipe.
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

pub mod bench;
pub mod bench_paper;
pub mod bench_suite;
pub mod connect;
pub mod export;
pub mod gen;
pub mod health;
pub mod loadgen;
pub mod logging;
pub mod plan;
pub mod progress;
pub mod report;
pub mod serve;
pub mod simulate;
pub mod token;

pub use tig_bench::points_json;
