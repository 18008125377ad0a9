//! Architecture checks that the compiler cannot make by itself (in the spirit
//! of rust-analyzer's `tidy.rs`): they read the workspace's own files and fail
//! with the offending name, so an invariant stated in ARCHITECTURE.md breaks a
//! test the day it stops being true.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Every package `name` reaches through `Cargo.lock`, itself excluded. The
/// lock file does not tell normal from dev dependencies, so this is the
/// stricter superset of `cargo tree -p NAME -e normal`.
fn reachable_packages(lock: &str, name: &str) -> BTreeSet<String> {
    let mut deps: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for block in lock.split("[[package]]").skip(1) {
        let field = |key: &str| {
            block.lines().find_map(|l| l.strip_prefix(key).map(|v| v.trim().trim_matches('"').to_string()))
        };
        let Some(pkg) = field("name = ") else { continue };
        let mut list = Vec::new();
        if let Some(start) = block.find("dependencies = [") {
            let rest = &block[start + "dependencies = [".len()..];
            let body = &rest[..rest.find(']').unwrap_or(rest.len())];
            // An entry is "name" or "name version" when two versions coexist.
            for entry in body.split(',') {
                let entry = entry.trim().trim_matches('"');
                if let Some(dep) = entry.split_whitespace().next() {
                    list.push(dep.to_string());
                }
            }
        }
        deps.entry(pkg).or_default().extend(list);
    }
    let mut seen = BTreeSet::new();
    let mut stack = vec![name.to_string()];
    while let Some(pkg) = stack.pop() {
        for dep in deps.get(&pkg).into_iter().flatten() {
            if seen.insert(dep.clone()) {
                stack.push(dep.clone());
            }
        }
    }
    seen
}

#[test]
fn the_core_reaches_no_runtime_rpc_or_concurrent_map_crate() {
    let lock = std::fs::read_to_string(root().join("Cargo.lock")).expect("Cargo.lock at the workspace root");
    let reached = reachable_packages(&lock, "tig-core");
    assert!(reached.contains("nalgebra"), "the lock-file walk found tig-core's dependencies: {reached:?}");
    let forbidden = ["tokio", "tonic", "prost", "dashmap", "hyper", "h2", "tower", "mio", "tig-planner"];
    let found: Vec<_> = forbidden.iter().filter(|f| reached.contains(**f)).collect();
    assert!(found.is_empty(), "tig-core must stay pure, but it reaches {found:?}");
}

#[test]
fn the_lock_file_walk_sees_the_service_dependencies() {
    // Guards the check above against a parser that finds nothing.
    let lock = std::fs::read_to_string(root().join("Cargo.lock")).unwrap();
    let reached = reachable_packages(&lock, "tig-planner");
    for dep in ["tig-core", "tonic", "tokio", "dashmap", "prost"] {
        assert!(reached.contains(dep), "tig-planner should reach {dep}");
    }
}

#[test]
fn the_bench_harnesses_reach_no_runtime_or_rpc_crate() {
    let lock = std::fs::read_to_string(root().join("Cargo.lock")).unwrap();
    let reached = reachable_packages(&lock, "tig-bench");
    assert!(reached.contains("tig-core"), "the lock-file walk found tig-bench's dependencies: {reached:?}");
    let forbidden = ["tokio", "tonic", "prost", "dashmap", "hyper", "h2", "tower", "mio", "tig-planner"];
    let found: Vec<_> = forbidden.iter().filter(|f| reached.contains(**f)).collect();
    assert!(found.is_empty(), "tig-bench runs the core only, but it reaches {found:?}");
}
