//! The `tig` binary's contract (docs/cli.md, "Exit codes and statuses"): for
//! every input, the documented exit code, and with `--json` exactly one JSON
//! object on stdout with a documented status. Runs the built binary.

use serde_json::Value;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// What one run of `tig` gave.
struct Run {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

impl Run {
    /// Stdout as exactly one JSON object (serde_json rejects trailing data).
    fn json(&self) -> Value {
        let v: Value = serde_json::from_str(&self.stdout).unwrap_or_else(|e| {
            panic!("stdout is not one JSON value ({e}): {:?}\nstderr: {}", self.stdout, self.stderr)
        });
        assert!(v.is_object(), "stdout is not a JSON object: {v}");
        v
    }

    /// Asserts the exit code and the status of the one JSON object; returns it.
    fn expect(&self, code: i32, status: &str) -> Value {
        let v = self.json();
        assert_eq!(
            (self.code, v["status"].as_str()),
            (Some(code), Some(status)),
            "{v}\nstderr: {}",
            self.stderr
        );
        v
    }
}

/// Runs `tig ARGS` with `stdin` on standard input, giving up after 120 s
/// (a debug build on a loaded machine).
fn tig_with_stdin(args: &[&str], stdin: &[u8]) -> Run {
    let mut child = Command::new(env!("CARGO_BIN_EXE_tig"))
        .args(args)
        .env_remove("TIG_HEALTH_ADDR")
        .env_remove("TIG_LOADGEN_ADDR")
        .env_remove("TIG_CLIENT_TLS_CA")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut input = child.stdin.take().unwrap();
    // A command that never reads its input closes the pipe: ignore that.
    let _ = input.write_all(stdin);
    drop(input);
    let t = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let out = child.wait_with_output().unwrap();
    Run {
        code: out.status.code(),
        stdout: String::from_utf8(out.stdout).expect("stdout is UTF-8"),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

fn tig(args: &[&str]) -> Run {
    tig_with_stdin(args, b"")
}

fn example(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/maps").join(name).to_string_lossy().into_owned()
}

/// A file of `bytes` in this test binary's scratch directory.
fn scratch(name: &str, bytes: &[u8]) -> String {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("tig-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path.to_string_lossy().into_owned()
}

/// Not UTF-8: a Latin-1 map name.
const NOT_UTF8: &[u8] = b"{\"name\": \"caf\xe9\", \"bounds\": [0, 0, 100, 100]}";
const MISSING: &str = "/nonexistent-dir/missing-map.json";

/// A port nothing listens on (bound, then released).
fn closed_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// `tig serve --store memory` on `addr`, plaintext and without auth.
fn serve_memory(addr: &str) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_tig"))
        .args(["serve", "--store", "memory", "--addr", addr])
        .env_remove("TIG_TLS_CERT")
        .env_remove("TIG_TLS_KEY")
        .env_remove("TIG_TLS_CLIENT_CA")
        .env_remove("TIG_AUTH")
        .env_remove("TIG_METRICS_ADDR")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

/// The input failures every map-reading subcommand shares: a missing file, a
/// non-UTF-8 file and an invalid map are `invalid` (exit 1) naming the file.
fn map_input_failures(subcommand: &[&str]) {
    let with = |map: &str| {
        let mut args = subcommand.to_vec();
        args.extend([map, "--json"]);
        tig(&args)
    };
    let v = with(MISSING).expect(1, "invalid");
    assert!(v["error"].as_str().unwrap().contains("missing-map.json"), "{v}");
    assert_eq!(v["file"], MISSING);

    let bad = scratch(&format!("{}-latin1.json", subcommand[0]), NOT_UTF8);
    let v = with(&bad).expect(1, "invalid");
    let error = v["error"].as_str().unwrap();
    assert!(error.contains("not UTF-8") && error.contains("latin1.json"), "{v}");

    let v = with(&example("invalid_a.json")).expect(1, "invalid");
    assert!(v["error"].as_str().unwrap().contains("start"), "{v}");
    assert!(v["file"].as_str().unwrap().ends_with("invalid_a.json"), "{v}");

    let garbage = scratch(&format!("{}-garbage.json", subcommand[0]), b"{\"bounds\": [0, 0, \"x\"");
    let v = with(&garbage).expect(1, "invalid");
    assert!(v["error"].as_str().unwrap().contains("malformed map file"), "{v}");

    // Without --json: nothing on stdout, the message on stderr.
    let mut args = subcommand.to_vec();
    args.push(MISSING);
    let run = tig(&args);
    assert_eq!(run.code, Some(1));
    assert!(run.stdout.is_empty() && run.stderr.contains("missing-map.json"), "{}", run.stderr);
}

#[test]
fn plan_reports_every_input_failure_as_invalid_with_exit_1() {
    map_input_failures(&["plan"]);
    let short = example("short_a.json");
    for (flag, value, needle) in [
        ("--sample-spacing", "-0.5", "--sample-spacing"),
        ("--min-turn-radius", "0", "--min-turn-radius"),
        ("--planner", "dijkstra", "dijkstra"),
        ("--svg", "/nonexistent-dir/out.svg", "out.svg"),
    ] {
        // `--flag=value`: clap takes a bare `-0.5` for a flag (a usage error).
        let v = tig(&["plan", &short, "--json", &format!("{flag}={value}")]).expect(1, "invalid");
        assert!(v["error"].as_str().unwrap().contains(needle), "{flag}: {v}");
    }
    let v = tig(&["plan", &short, "--json", "--svg", "/nonexistent-dir/out.svg"]).expect(1, "invalid");
    assert_eq!(v["file"], "/nonexistent-dir/out.svg");
}

#[test]
fn plan_answers_ok_and_no_path_with_exit_0_and_2() {
    let v = tig(&["plan", &example("short_a.json"), "--json"]).expect(0, "ok");
    assert!(v["waypoints"].as_array().unwrap().len() >= 2, "{v}");
    // A map file without "clearance" is planned under the default, offset,
    // and the answer says so; --clearance eq1 is the paper's model.
    assert_eq!(v["clearance"], "offset", "{v}");
    let eq1 = tig(&["plan", &example("short_a.json"), "--json", "--clearance", "eq1"]).expect(0, "ok");
    assert_eq!(eq1["clearance"], "eq1", "{eq1}");
    let v = tig(&["plan", &example("unreachable_a.json"), "--json"]).expect(2, "no_path");
    assert!(!v["reason"].as_str().unwrap().is_empty(), "{v}");
    assert_eq!(v["clearance"], "offset", "a no-path answer states its model too: {v}");
    // The ring of ten round the goal, not the map's 53 obstacles.
    let ring = serde_json::json!([0, 1, 2, 3, 4, 5, 6, 7, 8, 9]);
    assert_eq!((&v["wall"], &v["wall_minimal"]), (&ring, &serde_json::json!(true)), "{v}");
    // The expansion limit is a no-path answer too, not an error.
    let v = tig(&["plan", &example("dense_a.json"), "--json", "--max-expansions", "1"]).expect(2, "no_path");
    assert!(v["reason"].as_str().unwrap().contains("expansion"), "{v}");
}

#[test]
fn plan_reads_the_map_from_standard_input_for_a_dash() {
    let text = std::fs::read(example("short_a.json")).unwrap();
    let from_file = tig(&["plan", &example("short_a.json"), "--json"]).expect(0, "ok");
    let from_stdin = tig_with_stdin(&["plan", "-", "--json"], &text).expect(0, "ok");
    assert_eq!(from_stdin["waypoints"], from_file["waypoints"]);
    let v = tig_with_stdin(&["plan", "-", "--json"], NOT_UTF8).expect(1, "invalid");
    assert_eq!(v["file"], "standard input");
    assert!(v["error"].as_str().unwrap().contains("standard input is not UTF-8"), "{v}");
    tig_with_stdin(&["plan", "-", "--json"], b"").expect(1, "invalid");
}

#[test]
fn simulate_reads_the_map_or_the_popups_from_standard_input_for_a_dash() {
    let text = std::fs::read(example("short_a.json")).unwrap();
    let v = tig_with_stdin(&["simulate", "-", "--json"], &text).expect(0, "ok");
    assert_eq!(v["outcome"], "reached");
    let popups =
        br#"{"popups": [{"id": "drop", "x": 5, "y": 5, "a": 4, "b": 4, "theta": 0, "appear_at_s": 0}]}"#;
    let open = scratch(
        "open-field-stdin.json",
        br#"{"bounds": [0, 0, 100, 100], "safety_margin": 1, "start": [5, 5], "goal": [95, 95], "obstacles": []}"#,
    );
    let v = tig_with_stdin(&["simulate", &open, "--popups", "-", "--json"], popups).expect(3, "collision");
    assert_eq!(v["collision"]["obstacle"], "drop");
    let v = tig_with_stdin(&["simulate", "-", "--popups", "-", "--json"], &text).expect(1, "invalid");
    assert!(v["error"].as_str().unwrap().contains("standard input"), "{v}");
}

#[test]
fn simulate_reports_invalid_input_and_never_says_ok_unless_reached() {
    map_input_failures(&["simulate", "--mode", "partial"]);
    let short = example("short_a.json");
    let v = tig(&["simulate", &short, "--json", "--popups", MISSING]).expect(1, "invalid");
    assert_eq!(v["file"], MISSING);
    tig(&["simulate", &short, "--json", "--speed", "0"]).expect(1, "invalid");
    let v = tig(&["simulate", &short, "--json"]).expect(0, "ok");
    assert_eq!(v["outcome"], "reached");
    assert_eq!(v["clearance"], "offset", "{v}");

    // Partial mode: the known map already walls the goal off, so there is
    // no initial path: unreachable (exit 2), not an invalid map.
    let unreachable = example("unreachable_a.json");
    let v = tig(&["simulate", &unreachable, "--json"]).expect(2, "unreachable");
    assert!(!v["reason"].as_str().unwrap().is_empty(), "{v}");
    assert_eq!(v["clearance"], "offset", "{v}");
    let ring = serde_json::json!([0, 1, 2, 3, 4, 5, 6, 7, 8, 9]);
    assert_eq!(v["wall"], ring, "{v}");
    // Unknown mode: the vehicle takes off and finds the same wall in flight.
    let v = tig(&["simulate", &unreachable, "--mode", "unknown", "--json"]).expect(2, "unreachable");
    assert_eq!((&v["outcome"], &v["clearance"]), (&"unreachable".into(), &"offset".into()), "{v}");
    assert_eq!((&v["wall"], &v["wall_minimal"]), (&ring, &serde_json::json!(true)), "{v}");
}

/// Issue 13, item 5: a start legal under Eq. 1 but closer than the margin
/// to a real obstacle (1 % outside the Eq. 1 ellipse of a 60 x 2 m wall,
/// near its tip) is planned under the default model with a warning naming
/// the endpoint, the obstacle and its distance, and the path never comes
/// closer to that wall than the start already is; `tig simulate` gives the
/// same warning and flies the flight out. Under eq1 there is no warning.
#[test]
fn an_endpoint_closer_than_the_margin_is_left_outward_with_a_warning_in_plan_and_simulate() {
    let map = scratch(
        "tip-start.json",
        br#"{"name": "tip", "bounds": [0, 0, 400, 200], "safety_margin": 3,
             "start": [256.59091276914313, 119.31821130503742], "goal": [390, 120],
             "obstacles": [{"id": "wall", "x": 200, "y": 100, "a": 60, "b": 2, "theta": 0.3}]}"#,
    );
    use tig_core::geometry::{Ellipse, Point};
    let wall = Ellipse::new(Point::new(200.0, 100.0), 60.0, 2.0, 0.3);
    let plan = tig(&["plan", &map, "--json"]).expect(0, "ok");
    let sim = tig(&["simulate", &map, "--json"]).expect(0, "ok");
    for v in [&plan, &sim] {
        assert_eq!(v["clearance"], "offset", "{v}");
        let w = &v["warnings"][0];
        assert_eq!((&w["endpoint"], &w["obstacle"]), (&"start".into(), &"wall".into()), "{v}");
        let distance = w["distance"].as_f64().unwrap();
        assert!(distance > 0.0 && distance < 3.0, "{w}");
        assert!(w["message"].as_str().unwrap().contains("wall"), "{w}");
        assert_eq!(v["warnings"].as_array().unwrap().len(), 1, "{v}");
    }
    let kept = plan["warnings"][0]["kept"].as_f64().unwrap();
    for path in [&plan["waypoints"], &plan["smoothed"], &sim["trajectory"]] {
        let points: Vec<_> = path
            .as_array()
            .unwrap()
            .iter()
            .map(|p| Point::new(p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
            .collect();
        let d = tig_core::metrics::min_clearance(&points, &[wall]);
        assert!(d >= kept - 1e-6, "the path comes {d} m from the wall, the start is {kept} m from it");
    }
    let eq1 = tig(&["plan", &map, "--json", "--clearance", "eq1"]).expect(0, "ok");
    assert_eq!(eq1["warnings"], serde_json::json!([]), "{eq1}");
}

#[test]
fn simulate_reports_a_collision_with_exit_3() {
    // A pop-up appearing on the vehicle at take-off cannot be avoided.
    let popups = scratch(
        "popup-on-start.json",
        br#"{"popups": [{"id": "drop", "x": 5, "y": 5, "a": 4, "b": 4, "theta": 0, "appear_at_s": 0}]}"#,
    );
    let map = scratch(
        "open-field.json",
        br#"{"name": "open", "bounds": [0, 0, 100, 100], "safety_margin": 1,
             "start": [5, 5], "goal": [95, 95], "obstacles": []}"#,
    );
    let v = tig(&["simulate", &map, "--popups", &popups, "--json"]).expect(3, "collision");
    assert_eq!(v["collision"]["obstacle"], "drop");
}

/// A usage error is exit 64 with clap's message on stderr, and with `--json`
/// also one JSON object with status `usage`; `--help` and `--version` are
/// exit 0.
#[test]
fn usage_errors_exit_64_and_help_exits_0() {
    let short = example("short_a.json");
    let cases: &[&[&str]] = &[
        &["plan", &short, "--json", "--no-smoth"],
        &["plann", &short, "--json"],
        &["plan", "--json"],
        &["plan", &short, "--json", "--max-expansions", "many"],
        &["simulate", &short, "--json", "--mode", "sideways"],
        &["simulate", &short, "--json", "--rnage", "5"],
        &["health", "--json", "--timeout", "5"],
        &["loadgen", "--json", "--clients", "-3"],
        &["plan", &short, "--json", "--sample-spacing", "-1"],
    ];
    for args in cases {
        let run = tig(args);
        let v = run.expect(64, "usage");
        assert!(!v["error"].as_str().unwrap().is_empty(), "{args:?}: {v}");
        assert!(run.stderr.contains("error:"), "{args:?}: {}", run.stderr);
    }
    for args in [
        &["plan", &short, "--no-smoth"][..],
        &["plann"],
        &[],
        &["gen", "--family", "huge", "--seed", "1"],
        &["bench", "nope"],
    ] {
        let run = tig(args);
        assert_eq!(run.code, Some(64), "{args:?}: {}", run.stderr);
        assert!(run.stdout.is_empty(), "{args:?}: {}", run.stdout);
    }
    for args in [
        &["--help"][..],
        &["plan", "--help"],
        &["simulate", "--json", "--help"],
        &["health", "--help"],
        &["loadgen", "--help"],
        &["--version"],
    ] {
        let run = tig(args);
        assert_eq!(run.code, Some(0), "{args:?}: {}", run.stderr);
        assert!(run.stdout.contains("Usage") || run.stdout.starts_with("tig "), "{args:?}: {}", run.stdout);
    }
}

/// Every subcommand, `bench`'s suites and `token`'s own subcommands: a
/// mistyped flag is a usage error (exit 64, never 2, the code for "no
/// path"), with nothing on stdout, or with `--json` exactly the one object
/// with status `usage`; `--help` and `help SUBCOMMAND` exit 0. The table
/// must name every subcommand `tig --help` lists.
#[test]
fn a_mistyped_flag_is_a_usage_error_in_every_subcommand() {
    let short = example("short_a.json");
    // (arguments with the mistyped flag, whether the subcommand has --json)
    let cases: &[(&[&str], bool)] = &[
        (&["plan", &short, "--thorugh"], true),
        (&["gen", "--family", "short", "--seed", "1", "--ot", "x.json"], false),
        (&["simulate", &short, "--popup", "p.json"], true),
        (&["bench", "--map", "3"], false),
        (&["bench", "suite", "--optimun"], false),
        (&["bench", "paper", "--outt", "d"], false),
        (&["serve", "--adr", "127.0.0.1:0"], false),
        (&["health", "--adress", "127.0.0.1:1"], true),
        (&["loadgen", "--client", "3"], true),
        (&["token", "--kye", "k.pem"], false),
        (&["token", "keygen", "--privat", "k.pem"], false),
        (&["token", "hash", "--tennant", "acme"], false),
        (&["export", "--data-dirr", "d"], false),
        (&["import", "--data-dirr", "d", "f.jsonl"], false),
        (&["backup", "--ad", "127.0.0.1:1"], false),
    ];
    let help = tig(&["--help"]);
    let commands: Vec<&str> = help
        .stdout
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .collect();
    assert!(commands.len() >= 11, "{}", help.stdout);
    for command in &commands {
        assert!(
            cases.iter().any(|(args, _)| args[0] == *command),
            "no mistyped-flag case for `tig {command}`"
        );
        for args in [&[command, "--help"][..], &["help", command]] {
            let run = tig(args);
            assert_eq!(run.code, Some(0), "{args:?}: {}", run.stderr);
            assert!(run.stdout.contains("Usage: tig"), "{args:?}: {}", run.stdout);
        }
    }
    for (args, has_json) in cases {
        let run = tig(args);
        assert_eq!(run.code, Some(64), "{args:?}: {}", run.stderr);
        assert!(
            run.stdout.is_empty() && run.stderr.contains("unexpected argument"),
            "{args:?}: {}",
            run.stderr
        );
        if *has_json {
            let mut with_json = args.to_vec();
            with_json.push("--json");
            let v = tig(&with_json).expect(64, "usage");
            assert!(v["error"].as_str().unwrap().contains("unexpected argument"), "{args:?}: {v}");
        }
    }
}

#[test]
fn health_reports_invalid_flags_and_an_absent_server() {
    let addr = format!("127.0.0.1:{}", closed_port());
    let v = tig(&["health", "--addr", &addr, "--timeout-ms", "2000", "--json"]).expect(1, "unavailable");
    assert!(!v["error"].as_str().unwrap().is_empty(), "{v}");
    let run = tig(&["health", "--addr", &addr, "--timeout-ms", "2000"]);
    assert_eq!(run.code, Some(1));
    assert!(run.stdout.starts_with("UNREACHABLE"), "{}", run.stdout);

    let v = tig(&["health", "--addr", &addr, "--json", "--tls-domain", "x"]).expect(1, "invalid");
    assert!(v["error"].as_str().unwrap().contains("--tls-ca"), "{v}");
    let v = tig(&["health", "--addr", &addr, "--json", "--tls-ca", MISSING]).expect(1, "invalid");
    assert!(v["error"].as_str().unwrap().contains("missing-map.json"), "{v}");
}

#[test]
fn health_reports_a_serving_server_ok_and_an_unknown_service_not_serving() {
    let port = closed_port();
    let addr = format!("127.0.0.1:{port}");
    let mut server = serve_memory(&addr);
    let t = Instant::now();
    let up = loop {
        let run = tig(&["health", "--addr", &addr, "--json"]);
        if run.code == Some(0) || t.elapsed() > Duration::from_secs(60) {
            break run;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let unknown = tig(&["health", "--addr", &addr, "--service", "no.such.Service", "--json"]);
    let _ = server.kill();
    let _ = server.wait();
    let v = up.expect(0, "ok");
    assert_eq!(v["serving_status"], "SERVING");
    let v = unknown.expect(1, "not_serving");
    assert_eq!(v["serving_status"], "SERVICE_UNKNOWN");
}

#[test]
fn loadgen_reports_invalid_flags_and_an_absent_server() {
    let addr = format!("127.0.0.1:{}", closed_port());
    let v = tig(&["loadgen", "--addr", &addr, "--json", "--duration-s", "0.1"]).expect(1, "unavailable");
    assert!(v["error"].as_str().unwrap().contains(&addr), "{v}");
    let v = tig(&["loadgen", "--addr", &addr, "--json", "--clients", "0"]).expect(1, "invalid");
    assert!(v["error"].as_str().unwrap().contains("--clients"), "{v}");
    let v = tig(&["loadgen", "--addr", &addr, "--json", "--duration-s", "NaN"]).expect(1, "invalid");
    assert!(v["error"].as_str().unwrap().contains("--duration-s"), "{v}");
    let v = tig(&["loadgen", "--addr", &addr, "--json", "--writers", "1,0"]).expect(1, "invalid");
    assert!(v["error"].as_str().unwrap().contains("--writers"), "{v}");
}

#[test]
fn gen_reports_an_unwritable_output_with_exit_1() {
    let run = tig(&["gen", "--family", "short", "--seed", "1", "--out", "/nonexistent-dir/map.json"]);
    assert_eq!(run.code, Some(1), "{}", run.stderr);
    assert!(run.stderr.contains("/nonexistent-dir/map.json"), "{}", run.stderr);
    // Its output is a map `tig plan -` reads.
    let map = tig(&["gen", "--family", "short", "--seed", "1"]);
    assert_eq!(map.code, Some(0));
    let v = tig_with_stdin(&["plan", "-", "--json"], map.stdout.as_bytes()).json();
    assert!(matches!(v["status"].as_str(), Some("ok" | "no_path")), "{v}");
    // `--help` and the error for a wrong family list every family there is.
    let names = tig_core::mapgen::Family::ALL.map(tig_core::mapgen::Family::name).join(", ");
    let help = tig(&["gen", "--help"]);
    assert!(help.stdout.contains(&format!("[possible values: {names}]")), "{}", help.stdout);
    let wrong = tig(&["gen", "--family", "huge", "--seed", "1"]);
    assert_eq!(wrong.code, Some(64));
    assert!(wrong.stderr.contains(&names), "{}", wrong.stderr);
    let map = tig(&["gen", "--family", "dense-large", "--seed", "2"]);
    assert_eq!(map.code, Some(0), "{}", map.stderr);
    assert!(map.stdout.contains("dense-large-2"), "{}", &map.stdout[..200.min(map.stdout.len())]);
}

#[test]
fn token_exit_codes_and_a_token_the_server_side_check_accepts() {
    use tig_planner::service::auth::{JwtVerifier, Scope, TokenTable};
    let dir = PathBuf::from(scratch("token-dir-marker", b"")).parent().unwrap().join("token");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let (private, public) = (dir.join("k.pem"), dir.join("p.pem"));
    let (private, public) = (private.to_str().unwrap(), public.to_str().unwrap());
    let keygen = tig(&["token", "keygen", "--private", private, "--public", public]);
    assert_eq!(keygen.code, Some(0), "{}", keygen.stderr);
    // Never overwritten; with --keep an existing pair is kept, half a pair refused.
    assert_eq!(tig(&["token", "keygen", "--private", private, "--public", public]).code, Some(1));
    let before = std::fs::read(private).unwrap();
    assert_eq!(tig(&["token", "keygen", "--keep", "--private", private, "--public", public]).code, Some(0));
    assert_eq!(std::fs::read(private).unwrap(), before);
    let lone = dir.join("lone.pem");
    let lone = lone.to_str().unwrap();
    assert_eq!(tig(&["token", "keygen", "--keep", "--private", private, "--public", lone]).code, Some(1));
    assert!(!Path::new(lone).exists());
    let sign = |key: &str, extra: &[&str]| {
        let mut args =
            vec!["token", "--key", key, "--issuer", "iss", "--audience", "aud", "--tenant", "acme"];
        args.extend_from_slice(extra);
        tig(&args)
    };
    let run = sign(private, &["--scope", "planner.read planner.report", "--ttl", "15m"]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    let verifier = JwtVerifier::from_file(std::path::Path::new(public), "iss", "aud", "tenant").unwrap();
    let who = verifier.verify(run.stdout.trim()).unwrap();
    assert_eq!(who.tenant, "acme");
    assert_eq!(who.scopes, [Scope::Read, Scope::Report].into());
    assert!(verifier.verify(run.stdout.trim().trim_end_matches(|c| c != '.')).is_err());
    // --out: the token in a private file, replaced on the next run; nothing on stdout.
    let out = dir.join("t.token");
    for _ in 0..2 {
        let run = sign(private, &["--scope", "planner.report", "--out", out.to_str().unwrap()]);
        assert_eq!((run.code, run.stdout.as_str()), (Some(0), ""), "{}", run.stderr);
    }
    let token = std::fs::read_to_string(&out).unwrap();
    assert_eq!(verifier.verify(token.trim()).unwrap().scopes, [Scope::Report].into());
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        assert_eq!(std::fs::metadata(&out).unwrap().permissions().mode() & 0o777, 0o600);
    }
    // Backdated: two hours ago with an hour to live is an hour expired.
    let run = sign(private, &["--ttl", "1h", "--backdate", "2h"]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    let refused = verifier.verify(run.stdout.trim()).unwrap_err().to_string();
    assert!(refused.contains("Expired"), "{refused}");
    // A P-256 pair from keygen signs ES256; an openssl RSA key signs RS256.
    let (ec_private, ec_public) = (dir.join("ec.pem"), dir.join("ec.pub.pem"));
    let (ec_private, ec_public) = (ec_private.to_str().unwrap(), ec_public.to_str().unwrap());
    let keygen = tig(&["token", "keygen", "--alg", "es256", "--private", ec_private, "--public", ec_public]);
    assert_eq!(keygen.code, Some(0), "{}", keygen.stderr);
    let fixtures = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/auth");
    for (key, public, alg) in [
        (ec_private.to_string(), ec_public.to_string(), "ES256"),
        (format!("{fixtures}/rsa-a.key"), format!("{fixtures}/rsa-a.pub"), "RS256"),
    ] {
        let run = sign(&key, &["--scope", "planner.write"]);
        assert_eq!(run.code, Some(0), "{alg}: {}", run.stderr);
        let token = run.stdout.trim();
        assert_eq!(format!("{:?}", jsonwebtoken::decode_header(token).unwrap().alg), alg);
        let verifier = JwtVerifier::from_file(std::path::Path::new(&public), "iss", "aud", "tenant").unwrap();
        assert_eq!(verifier.verify(token).unwrap().scopes, [Scope::Write].into(), "{alg}");
    }
    assert_eq!(tig(&["token", "keygen", "--alg", "rs256", "--private", "a", "--public", "b"]).code, Some(64));
    // A public key cannot sign; a missing flag, a bad ttl or scope are usage or input errors.
    assert_eq!(sign(public, &[]).code, Some(1));
    assert_eq!(sign("/nonexistent/key.pem", &[]).code, Some(1));
    assert_eq!(sign(private, &["--ttl", "1y"]).code, Some(64));
    assert_eq!(sign(private, &["--scope", "planner.owner"]).code, Some(1));
    assert_eq!(tig(&["token", "--key", private, "--issuer", "iss"]).code, Some(64));
    // `hash`: the line on stdout matches the token on stderr, and only it.
    let hash = tig(&["token", "hash", "--tenant", "acme", "--name", "truck-1", "--scope", "planner.report"]);
    assert_eq!(hash.code, Some(0), "{}", hash.stderr);
    let table = TokenTable::parse(&hash.stdout, std::path::Path::new("stdout")).unwrap();
    assert_eq!(table.verify(hash.stderr.trim()).unwrap().subject, "truck-1");
    assert!(table.verify(&format!("{}x", hash.stderr.trim())).is_err());
}

/// A fresh directory in this test binary's scratch space.
fn scratch_dir(name: &str) -> PathBuf {
    let dir =
        PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("tig-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn export_and_import_round_trip_and_refuse_a_locked_store_bad_input_and_a_store_with_records() {
    use tig_planner::service::storage::{redb::RedbBackend, Storage, StoreChoice};
    let (source, target) = (scratch_dir("export-src"), scratch_dir("export-dst"));
    let (src, dst) = (source.to_str().unwrap(), target.to_str().unwrap());
    {
        let storage = Storage::open(&StoreChoice::Redb(source.clone())).unwrap();
        let map: tig_core::map::MapFile =
            serde_json::from_str(&std::fs::read_to_string(example("short_a.json")).unwrap()).unwrap();
        let mut w = storage.write(&tig_planner::service::tenant::Tenant::default_tenant());
        w.create_map("m", 0, &map.map);
        storage.commit(w).unwrap();
    }
    let file = source.with_extension("jsonl");
    let out = file.to_str().unwrap();
    let run = tig(&["export", "--data-dir", src, "--out", out]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    assert!(run.stderr.contains("exported: 1 maps"), "{}", run.stderr);
    let run = tig(&["import", "--data-dir", dst, out]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    let again = tig(&["export", "--data-dir", dst]);
    assert_eq!(again.stdout, std::fs::read_to_string(&file).unwrap(), "{}", again.stderr);
    // Into a store that holds records: refused, unless --force.
    let run = tig(&["import", "--data-dir", dst, out]);
    assert_eq!(run.code, Some(1));
    assert!(run.stderr.contains("--force"), "{}", run.stderr);
    assert_eq!(tig(&["import", "--force", "--data-dir", dst, out]).code, Some(0));
    // A bad file names its line; the target keeps its store.
    let bad = scratch(
        "bad-export.jsonl",
        b"{\"format\":\"tig-export\",\"format_version\":1,\"schema_version\":1}\n{\"record\":\"map\"}\n",
    );
    let run = tig(&["import", "--force", "--data-dir", dst, &bad]);
    assert_eq!(run.code, Some(1));
    assert!(run.stderr.contains("line 2: missing field"), "{}", run.stderr);
    assert_eq!(
        tig(&["export", "--data-dir", dst]).stdout,
        again.stdout,
        "a refused --force import changed nothing"
    );
    // A directory without a store, and a store a server holds.
    let run = tig(&["export", "--data-dir", scratch_dir("nothing").to_str().unwrap()]);
    assert_eq!(run.code, Some(1));
    assert!(run.stderr.contains("no store there"), "{}", run.stderr);
    let held = RedbBackend::open(&source).unwrap();
    for args in [&["export", "--data-dir", src][..], &["import", "--data-dir", src, out]] {
        let run = tig(args);
        assert_eq!(run.code, Some(1));
        assert!(
            run.stderr.contains("in use by a running server") && run.stderr.contains("tig backup"),
            "{}",
            run.stderr
        );
    }
    drop(held);
    // Usage, and an unreachable server for backup.
    assert_eq!(tig(&["import", "--data-dir", dst]).code, Some(64));
    assert_eq!(tig(&["export"]).code, Some(64));
    let run = tig(&["backup", "--addr", &format!("127.0.0.1:{}", closed_port()), "--timeout-ms", "2000"]);
    assert_eq!(run.code, Some(1), "{}", run.stderr);
    let _ = std::fs::remove_dir_all(&source);
    let _ = std::fs::remove_dir_all(&target);
    let _ = std::fs::remove_file(&file);
}

#[test]
fn backup_of_a_running_server_is_a_file_import_accepts() {
    let addr = format!("127.0.0.1:{}", closed_port());
    let mut server = serve_memory(&addr);
    let file = scratch_dir("served").with_extension("jsonl");
    let out = file.to_str().unwrap();
    let t = Instant::now();
    let run = loop {
        let run = tig(&["backup", "--addr", &addr, "--out", out]);
        if run.code == Some(0) || t.elapsed() > Duration::from_secs(60) {
            break run;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let _ = server.kill();
    let _ = server.wait();
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    let text = std::fs::read_to_string(&file).unwrap();
    assert!(
        text.starts_with(r#"{"format":"tig-export""#)
            && text.ends_with("{\"record\":\"end\",\"records\":0}\n"),
        "{text}"
    );
    let target = scratch_dir("served-import");
    let run = tig(&["import", "--data-dir", target.to_str().unwrap(), out]);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    let _ = std::fs::remove_dir_all(&target);
    let _ = std::fs::remove_file(&file);
}

#[test]
fn serve_with_metrics_addr_serves_metrics_and_refuses_an_address_it_cannot_bind() {
    let addr = format!("127.0.0.1:{}", closed_port());
    let metrics = format!("127.0.0.1:{}", closed_port());
    let mut server = Command::new(env!("CARGO_BIN_EXE_tig"))
        .args(["serve", "--store", "memory", "--addr", &addr, "--metrics-addr", &metrics])
        .env_remove("TIG_AUTH")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while tig(&["health", "--addr", &addr, "--json"]).code != Some(0) && t.elapsed() < Duration::from_secs(60)
    {
        std::thread::sleep(Duration::from_millis(100));
    }
    let scrape = (|| {
        use std::io::Read as _;
        let mut s = std::net::TcpStream::connect(&metrics).ok()?;
        s.write_all(
            format!("GET /metrics HTTP/1.1\r\nHost: {metrics}\r\nConnection: close\r\n\r\n").as_bytes(),
        )
        .ok()?;
        let mut text = String::new();
        s.read_to_string(&mut text).ok()?;
        Some(text)
    })();
    let _ = server.kill();
    let _ = server.wait();
    let text = scrape.expect("an answer from --metrics-addr");
    assert!(text.starts_with("HTTP/1.1 200"), "{text}");
    // The health checks above, counted (at least the one that found it SERVING).
    let check = "grpc_server_handled_total{grpc_type=\"unary\",grpc_service=\"grpc.health.v1.Health\",\
                 grpc_method=\"Check\",grpc_code=\"OK\"}";
    let n: f64 = text
        .lines()
        .find_map(|l| l.strip_prefix(check))
        .unwrap_or_else(|| panic!("no {check} in {text}"))
        .trim()
        .parse()
        .unwrap();
    assert!(n >= 1.0, "{text}");

    let run =
        tig(&["serve", "--store", "memory", "--addr", "127.0.0.1:0", "--metrics-addr", "not-an-address"]);
    assert_eq!(run.code, Some(1), "{}", run.stderr);
    assert!(run.stderr.contains("--metrics-addr not-an-address"), "{}", run.stderr);
}

/// The SVG `tig` wrote to `path`, read back.
fn picture_at(path: &Path) -> String {
    let doc = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(doc.starts_with("<svg ") && doc.trim_end().ends_with("</svg>"), "{doc}");
    doc
}

#[test]
fn plan_pictures_ring_the_turns_below_the_minimum_radius_or_the_tightest() {
    let dir = scratch_dir("plan-svg");
    std::fs::create_dir_all(&dir).unwrap();
    let (free, tight) = (dir.join("free.svg"), dir.join("tight.svg"));
    let map = example("short_a.json");
    tig(&["plan", &map, "--json", "--svg", free.to_str().unwrap()]).expect(0, "ok");
    let doc = picture_at(&free);
    assert_eq!(doc.matches("<g class=\"mark\">").count(), 1, "one ring: the tightest turn");
    // Legend text wraps, so look for the words.
    assert!(doc.contains(">tightest turn (no minimum") && doc.contains("radius set)</text>"), "{doc}");
    assert!(doc.contains("<title>scale bar: ") && doc.contains(">x (m)</text>"));
    // A radius no turn of this map can meet: every turn the JSON reports is ringed.
    let v = tig(&["plan", &map, "--json", "--min-turn-radius", "500", "--svg", tight.to_str().unwrap()])
        .expect(0, "ok");
    let violations = v["min_turn_radius_violations"].as_array().unwrap().len();
    assert!(violations > 0, "{v}");
    let doc = picture_at(&tight);
    assert_eq!(doc.matches("<g class=\"mark\">").count(), violations);
    assert!(doc.contains(">turn tighter than the") && doc.contains("radius 500 m</text>"), "{doc}");
}

#[test]
fn unknown_mode_pictures_show_what_was_sensed_when_and_no_absent_things() {
    let dir = scratch_dir("simulate-svg");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("unknown.svg");
    let v = tig(&[
        "simulate",
        &example("dense_a.json"),
        "--mode",
        "unknown",
        "--json",
        "--svg",
        out.to_str().unwrap(),
    ])
    .expect(0, "ok");
    let doc = picture_at(&out);
    assert!(v["replans"].as_array().unwrap().len() > 1, "{v}");
    // The flown path once, the initial plan faint; no fan of corrected paths.
    assert_eq!(doc.matches("<polyline").count(), 2, "{doc}");
    assert!(doc.contains(">flown path</text>") && doc.contains(">initial plan</text>"));
    assert!(doc.contains(">sensed at step 1, 0.0 s</text>"), "{doc}");
    assert!(doc.contains(" (step 2)</title>"), "sensed obstacles carry their step");
    assert!(!doc.contains("pop-up"), "no pop-ups in this flight, so none in the legend");
    assert!(doc.contains(">tightest turn flown (no") && doc.contains("radius set)</text>"), "{doc}");
}
