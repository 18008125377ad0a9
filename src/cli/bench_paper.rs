//! `tig bench paper`: runs the paper's cases C1-C32 ([`tig_bench::paper`]),
//! prints the tables and writes `paper.json`, `paper.csv`, `tables.txt` and
//! one SVG per case into `--out`.

use super::progress::Bar;
use anyhow::Context;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;
use tig_bench::paper::{self, Cell};
use tig_bench::Progress as _;
use tig_core::dynamic::Mode;

fn write(dir: &Path, name: &str, text: &str) -> anyhow::Result<()> {
    let p = dir.join(name);
    std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))
}

pub fn run(out_dir: &PathBuf) -> anyhow::Result<ExitCode> {
    let t0 = Instant::now();
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let mut all: Vec<Cell> = Vec::new();
    // 16 static cases, then 16 dynamic ones flown twice (unknown, pop-ups).
    let bar = Bar::new("cases");
    bar.add_total(16 + 32);
    for case in 1..=16 {
        let (file, cells) = paper::run_static_case(case);
        let title = format!("C{case} ({})", paper::family_of(case));
        write(out_dir, &format!("C{case:02}.svg"), &paper::svg_case(&file, &[], &cells, &title))?;
        all.extend(cells);
        bar.done(&title);
    }
    for case in 17..=32 {
        for mode in [Mode::Unknown, Mode::Partial] {
            let (file, popups, cells) = paper::run_dynamic_case(case, mode)?;
            let tag = if mode == Mode::Unknown { "unknown" } else { "popups" };
            let title = format!("C{case} ({}, {tag})", paper::family_of(case));
            write(
                out_dir,
                &format!("C{case:02}-{tag}.svg"),
                &paper::svg_case(&file, &popups, &cells, &title),
            )?;
            all.extend(cells);
            bar.done(&title);
        }
    }
    drop(bar);
    let report = paper::render(&all, t0.elapsed());
    outln!("{}", report.text);
    if let Some(slow) = paper::slowest_static(&all) {
        outln!(
            "slowest static run: {} on C{}, {:.1} ms",
            slow.planner,
            slow.case,
            slow.time.as_secs_f64() * 1e3
        );
    }
    write(out_dir, "tables.txt", &report.text)?;
    write(out_dir, "paper.csv", &report.csv)?;
    write(out_dir, "paper.json", &serde_json::to_string_pretty(&report.json)?)?;
    outln!("wrote {}/paper.json, paper.csv, tables.txt and one SVG per case", out_dir.display());
    Ok(ExitCode::SUCCESS)
}
