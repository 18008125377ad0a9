//! `tig gen`: seeded random maps of the paper's families.

use anyhow::Context;
use std::process::ExitCode;
use tig_core::mapgen::{generate, Family};

#[derive(clap::Args)]
pub struct GenArgs {
    /// Map family (the paper's, section 5.1): 500 m maps short (20-30 %
    /// covered), sparse (~10 %) and dense (>60 %); 1000 m maps large and
    /// dense-large.
    #[arg(long, value_parser = family_parser())]
    family: Family,
    /// Seed; the same family and seed always give the same map.
    #[arg(long)]
    seed: u64,
    /// Write the map here instead of standard output.
    #[arg(long)]
    out: Option<std::path::PathBuf>,
}

/// The family names clap lists in `--help` and in its error for a wrong
/// one, taken from [`Family::ALL`] so a new family shows up by itself.
fn family_parser() -> impl clap::builder::TypedValueParser<Value = Family> {
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(Family::ALL.map(Family::name))
        .map(|name| name.parse::<Family>().expect("every listed name parses"))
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
