//! Plans S-TIG (the default parameters) on seeds `1..=N` of every map family
//! (or of the one named after N) and prints the expansions per family: a fixed, deterministic workload for
//! counting instructions, old tree against new
//! (`valgrind --tool=callgrind target/release/examples/stig_families 20 short`,
//! docs/figures.md). Wall-clock timing belongs to `tig bench`.

use tig_core::mapgen::{generate, Family};
use tig_core::planner::{Budget, Planner, STig};
use tig_core::scene::Scene;

fn main() {
    let n: u64 = std::env::args().nth(1).map_or(20, |s| s.parse().expect("N: a number of seeds"));
    let only: Option<Family> = std::env::args().nth(2).map(|s| s.parse().expect("a family name"));
    let stig = STig::default();
    for family in Family::ALL.into_iter().filter(|f| only.is_none_or(|o| o == *f)) {
        let mut expansions = 0;
        for seed in 1..=n {
            let file = generate(family, seed);
            let scene = Scene::new(file.map).expect("family maps are valid");
            let plan = stig
                .plan(&scene, file.start, file.goal, &Budget::default())
                .expect("family maps are reachable");
            expansions += plan.stats.expansions;
        }
        println!("{family}: {n} maps, {expansions} expansions");
    }
}
