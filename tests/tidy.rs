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

/// The service's modules, by path below `src/service` (`store`, or `a::b`
/// for `a/b.rs`), each with its source: comments and the unit-test module
/// left out, since a doc link or a test's `use super::*` is no dependency.
fn service_modules() -> BTreeMap<String, String> {
    fn walk(dir: &Path, prefix: &str, out: &mut BTreeMap<String, String>) {
        let mut entries: Vec<_> = std::fs::read_dir(dir).expect("src/service").flatten().collect();
        entries.sort_by_key(|e| e.path());
        for entry in entries {
            let path = entry.path();
            let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or_default().to_string();
            if path.is_dir() {
                walk(&path, &format!("{prefix}{stem}::"), out);
            } else if path.extension().is_some_and(|e| e == "rs") {
                let name = if stem == "mod" {
                    prefix.trim_end_matches("::").to_string()
                } else {
                    prefix.to_string() + &stem
                };
                let text = std::fs::read_to_string(&path).unwrap();
                let code = text.split("#[cfg(test)]\nmod tests").next().unwrap_or_default();
                let code: String = code
                    .lines()
                    .map(|l| match l.find("//") {
                        Some(i) => &l[..i],
                        None => l,
                    })
                    .collect::<Vec<_>>()
                    .join("\n");
                out.insert(name, code);
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(&root().join("src/service"), "", &mut out);
    out
}

/// The names a `use` tree after `super::` or `crate::service::` brings in,
/// as paths: `{a, b::{c, d}}` gives `a`, `b::c`, `b::d`.
fn use_paths(tree: &str) -> Vec<String> {
    let tree = tree.trim_start();
    let open = tree.find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':')).unwrap_or(tree.len());
    if !tree[open..].starts_with('{') {
        return vec![tree[..open].trim_end_matches(':').to_string()];
    }
    let prefix = &tree[..open];
    let mut depth = 0;
    let mut parts = Vec::new();
    let mut start = open + 1;
    for (i, c) in tree.char_indices().skip(open) {
        match c {
            '{' => depth += 1,
            '}' if depth == 1 => {
                parts.push(&tree[start..i]);
                break;
            }
            '}' => depth -= 1,
            ',' if depth == 1 => {
                parts.push(&tree[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    parts
        .into_iter()
        .filter(|p| !p.trim().is_empty())
        .flat_map(|p| use_paths(p).into_iter().map(|q| format!("{prefix}{q}")))
        .collect()
}

/// Module -> the modules of the service it refers to (through `super::X`,
/// `crate::service::X`, `use super::{...}`, and names `mod.rs` re-exports).
fn service_graph(modules: &BTreeMap<String, String>) -> BTreeMap<String, BTreeSet<String>> {
    // Names the root re-exports (`pub use config::ServiceConfig;`) stand for
    // their module.
    let mut reexports: BTreeMap<String, String> = BTreeMap::new();
    for line in modules.get("").map(String::as_str).unwrap_or_default().lines() {
        if let Some(tree) = line.trim().strip_prefix("pub use ") {
            for path in use_paths(tree) {
                let (module, name) = path.rsplit_once("::").unwrap_or((&path, &path));
                reexports.insert(name.to_string(), module.to_string());
            }
        }
    }
    let mut graph = BTreeMap::new();
    for (name, code) in modules {
        if name.is_empty() {
            continue;
        }
        let parent = name.rsplit_once("::").map_or("", |(p, _)| p);
        let mut deps = BTreeSet::new();
        for (marker, base) in [("super::", parent), ("crate::service::", "")] {
            for (i, _) in code.match_indices(marker) {
                if marker == "super::" && code[..i].ends_with("::") {
                    continue;
                }
                for path in use_paths(&code[i + marker.len()..]) {
                    let full = if base.is_empty() { path } else { format!("{base}::{path}") };
                    // The longest prefix that is a module file is the target.
                    let mut target = full.as_str();
                    loop {
                        if modules.contains_key(target) {
                            break;
                        }
                        match target.rsplit_once("::") {
                            Some((head, _)) => target = head,
                            None => {
                                target = reexports.get(target).map_or("", String::as_str);
                                break;
                            }
                        }
                    }
                    if !target.is_empty() && target != name {
                        deps.insert(target.to_string());
                    }
                }
            }
        }
        graph.insert(name.clone(), deps);
    }
    graph
}

/// A cycle of `graph`, as the modules around it (first = last), if any.
fn find_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        done: &mut BTreeSet<String>,
        path: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        if let Some(at) = path.iter().position(|n| n == node) {
            let mut cycle = path[at..].to_vec();
            cycle.push(node.to_string());
            return Some(cycle);
        }
        if done.contains(node) {
            return None;
        }
        path.push(node.to_string());
        for dep in graph.get(node).into_iter().flatten() {
            if let Some(cycle) = visit(dep, graph, done, path) {
                return Some(cycle);
            }
        }
        path.pop();
        done.insert(node.to_string());
        None
    }
    let mut done = BTreeSet::new();
    graph.keys().find_map(|n| visit(n, graph, &mut done, &mut Vec::new()))
}

#[test]
fn no_service_module_imports_a_module_that_imports_it_back() {
    let graph = service_graph(&service_modules());
    // Guards the check against a parser that finds nothing.
    for (from, to) in [("api", "convert"), ("flights", "store"), ("server", "api"), ("server", "config")] {
        assert!(graph[from].contains(to), "the graph walk should see {from} -> {to}: {graph:?}");
    }
    if let Some(cycle) = find_cycle(&graph) {
        panic!("the service's modules import each other in a circle: {}", cycle.join(" -> "));
    }
}

/// The modules that may name the generated proto types: the edge, where
/// requests come in and answers and events go out. The domain (store,
/// flights, planning) and the base (status, config, page, ...) work on core
/// and domain types only.
const PROTO_EDGE: [&str; 6] = [
    "api",        // the handlers
    "convert",    // proto <-> domain
    "watch",      // stream adapters: domain events out as proto
    "plan_cache", // PlanPath answers kept as proto (keyed by the encoded request)
    "server",     // registers the generated service and its descriptors
    "health",     // the gRPC health service
];

/// Whether `code` names the service's proto module: `super::pb`,
/// `crate::service::pb`, `{.., pb, ..}` in a `use super::` tree, or a path
/// starting `pb::` (not another crate's `x::pb::`).
fn names_proto(code: &str) -> bool {
    let bare = code.match_indices("pb::").any(|(i, _)| {
        !code[..i].ends_with("::") && !code[..i].ends_with(|c: char| c.is_alphanumeric() || c == '_')
    });
    let imported = ["super::", "crate::service::"].iter().any(|marker| {
        code.match_indices(marker).any(|(i, _)| {
            use_paths(&code[i + marker.len()..]).iter().any(|p| p == "pb" || p.starts_with("pb::"))
        })
    });
    bare || imported
}

#[test]
fn proto_types_stay_in_the_service_edge() {
    let modules = service_modules();
    assert!(names_proto(&modules["convert"]), "the check should see convert.rs use pb");
    let found: Vec<&String> = modules
        .iter()
        .filter(|(name, code)| !name.is_empty() && !PROTO_EDGE.contains(&name.as_str()) && names_proto(code))
        .map(|(n, _)| n)
        .collect();
    assert!(found.is_empty(), "proto types belong to the edge ({PROTO_EDGE:?}), but {found:?} name pb");
}

#[test]
fn the_bench_harnesses_reach_no_runtime_rpc_or_terminal_crate() {
    let lock = std::fs::read_to_string(root().join("Cargo.lock")).unwrap();
    let reached = reachable_packages(&lock, "tig-bench");
    assert!(reached.contains("tig-core"), "the lock-file walk found tig-bench's dependencies: {reached:?}");
    // Nor a terminal crate: the command line draws the progress the
    // harnesses report through `tig_bench::Progress`.
    let runtime = ["tokio", "tonic", "prost", "dashmap", "hyper", "h2", "tower", "mio", "tig-planner"];
    let forbidden: Vec<&str> = runtime.into_iter().chain(["indicatif", "console"]).collect();
    let found: Vec<_> = forbidden.iter().filter(|f| reached.contains(**f)).collect();
    assert!(found.is_empty(), "tig-bench runs the core only, but it reaches {found:?}");
}
