//! `tig bench suite`: runs the extended seeded suite ([`tig_bench::suite`]),
//! prints its text and writes `suite.txt` and `suite.csv` into `--out`; exit
//! 70 (like a path `tig plan` withholds) when a returned path failed the
//! exact check.

use super::progress::Bar;
use super::report::Status;
use std::path::Path;
use std::process::ExitCode;

pub fn run(maps: u64, out_dir: &Path) -> anyhow::Result<ExitCode> {
    std::fs::create_dir_all(out_dir)?;
    let bar = Bar::new("maps");
    let report = tig_bench::suite::run(maps, &bar);
    drop(bar);
    outln!("{}", report.text);
    std::fs::write(out_dir.join("suite.txt"), &report.text)?;
    std::fs::write(out_dir.join("suite.csv"), &report.csv)?;
    outln!("wrote {}/suite.txt and suite.csv", out_dir.display());
    Ok(if report.no_rejected_path { Status::Ok.exit() } else { Status::Withheld.exit() })
}
