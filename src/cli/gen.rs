//! `tig gen`: seeded random maps of the paper's families.

use anyhow::Context;
use std::process::ExitCode;
use tig_core::mapgen::{generate, Family};

#[derive(clap::Args)]
pub struct GenArgs {
    /// Map family: short (500 m), large (1000 m), sparse (~10% covered) or dense (>60% covered).
    #[arg(long)]
    family: Family,
    /// Seed; the same family and seed always give the same map.
    #[arg(long)]
    seed: u64,
    /// Write the map here instead of standard output.
    #[arg(long)]
    out: Option<std::path::PathBuf>,
}

pub fn run(args: &GenArgs) -> anyhow::Result<ExitCode> {
    let json = generate(args.family, args.seed).to_json();
    match &args.out {
        Some(path) => {
            std::fs::write(path, json + "\n").with_context(|| format!("writing {}", path.display()))?
        }
        None => outln!("{json}"),
    }
    Ok(ExitCode::SUCCESS)
}
