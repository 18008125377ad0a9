//! The command line's contract in one place: every run ends in one
//! [`Status`], the status decides the exit code (one exhaustive `match`), and
//! with `--json` the run prints exactly one JSON object carrying the status,
//! whatever went wrong (docs/cli.md, "Exit codes and statuses").

use serde_json::{json, Value};
use std::fmt;
use std::io::Read as _;
use std::path::Path;
use std::process::ExitCode;
use tig_core::map::Clearance;
use tig_core::pipeline::PlanFailure;
use tig_core::planner::connectivity::Wall;
use tig_core::planner::NoPathReason;

/// How a run of a subcommand ended: the `status` of its JSON object.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// `plan`: a verified path; `simulate`: the goal was reached; `health`:
    /// SERVING; `loadgen`: every answer passed its check.
    Ok,
    /// Invalid or unreadable input: a missing, unreadable or non-UTF-8
    /// file, a map or pop-up file that fails validation, a flag value out of
    /// range, an output file that cannot be written.
    Invalid,
    /// `plan`: the planner found no path (the reason says why).
    NoPath,
    /// `simulate`: the goal cannot be reached, before take-off (no initial
    /// path) or in flight.
    Unreachable,
    /// `simulate`: the vehicle hit an obstacle.
    Collision,
    /// The command line does not parse: an unknown flag or subcommand, a
    /// missing argument, a value clap cannot parse.
    Usage,
    /// `plan`: the planner returned a path that failed the exact check, and
    /// it was withheld (a planner bug, never a user error).
    Withheld,
    /// `health`: the server answered, but not SERVING.
    NotServing,
    /// `health`, `loadgen`: the server could not be reached in time.
    Unavailable,
    /// `loadgen`: an answer failed its check or a setup call failed.
    Failed,
    /// `plan`, `simulate`: the planner panicked (a bug; the panic message is
    /// on stderr too). The JSON contract holds even then.
    Internal,
}

impl Status {
    /// The `status` string of the JSON object.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Invalid => "invalid",
            Status::NoPath => "no_path",
            Status::Unreachable => "unreachable",
            Status::Collision => "collision",
            Status::Usage => "usage",
            Status::Withheld => "withheld",
            Status::NotServing => "not_serving",
            Status::Unavailable => "unavailable",
            Status::Failed => "failed",
            Status::Internal => "internal",
        }
    }

    /// The process exit code (README.md's table; 64 and 70 are sysexits'
    /// EX_USAGE and EX_SOFTWARE).
    pub fn exit_code(self) -> u8 {
        match self {
            Status::Ok => 0,
            Status::Invalid | Status::NotServing | Status::Unavailable => 1,
            Status::NoPath | Status::Unreachable => 2,
            Status::Collision => 3,
            Status::Usage => 64,
            Status::Withheld | Status::Failed | Status::Internal => 70,
        }
    }

    pub fn exit(self) -> ExitCode {
        ExitCode::from(self.exit_code())
    }
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A run that ends without its normal output: the status, the message, and
/// the file it is about, if any.
#[derive(Debug, Clone, PartialEq)]
pub struct Failure {
    pub status: Status,
    /// `"reason"` for a no-path answer (why there is none), `"error"` for
    /// everything else.
    pub key: &'static str,
    pub message: String,
    /// The input or output file at fault, as given on the command line.
    pub file: Option<String>,
    /// The wall a no-path answer names, when the obstacles are proven to
    /// separate the start from the goal.
    pub wall: Option<Wall>,
    /// The clearance model a planning answer (no path, withheld) was
    /// planned under, as its `ok` answer states it.
    pub clearance: Option<Clearance>,
}

impl Failure {
    pub fn new(status: Status, message: impl fmt::Display) -> Failure {
        Failure {
            status,
            key: "error",
            message: message.to_string(),
            file: None,
            wall: None,
            clearance: None,
        }
    }

    pub fn invalid(message: impl fmt::Display) -> Failure {
        Failure::new(Status::Invalid, message)
    }

    /// A no-path answer: `{"status": .., "reason": ..}`, with `wall` and
    /// `wall_minimal` when the reason names a wall.
    pub fn no_path(status: Status, reason: &NoPathReason) -> Failure {
        Failure { key: "reason", wall: reason.wall(), ..Failure::new(status, reason) }
    }

    pub fn with_clearance(mut self, clearance: Clearance) -> Failure {
        self.clearance = Some(clearance);
        self
    }

    pub fn with_file(mut self, path: &Path) -> Failure {
        self.file = Some(display_name(path));
        self
    }

    /// The JSON object `--json` prints.
    pub fn json(&self) -> Value {
        let mut v = json!({ "status": self.status.as_str(), self.key: self.message });
        if let Some(file) = &self.file {
            v["file"] = json!(file);
        }
        if let Some(c) = self.clearance {
            v["clearance"] = json!(c.name());
        }
        add_wall(&mut v, self.wall.as_ref());
        v
    }

    /// Prints the failure (the JSON object on stdout, or `status: message`
    /// on stderr) and gives its exit code.
    pub fn report(&self, json: bool) -> ExitCode {
        if json {
            outln!("{}", self.json());
        } else {
            eprintln!("{}: {}", self.status, self.message);
        }
        self.status.exit()
    }
}

/// Adds a proven wall to a JSON answer: `wall`, the obstacle ids (sorted,
/// numbers before names), and `wall_minimal`, false only when the deadline
/// cut the reduction to a minimal wall short.
pub fn add_wall(v: &mut Value, wall: Option<&Wall>) {
    if let Some(wall) = wall {
        v["wall"] = json!(wall.obstacles);
        v["wall_minimal"] = json!(wall.minimal);
    }
}

/// `plan_path`'s failures: no path (exit 2) or a path withheld by the exact
/// check (exit 70).
pub fn plan_failure(e: &PlanFailure) -> Failure {
    match e {
        PlanFailure::NoPath(no) => Failure::no_path(Status::NoPath, &no.reason),
        PlanFailure::Rejected { .. } => Failure::new(Status::Withheld, e),
    }
}

/// Runs `work`, turning a panic into an `internal` failure (exit 70) so
/// that `--json` still prints its one object; the panic hook has already
/// printed the message and location on stderr.
pub fn guarded<T>(work: impl FnOnce() -> Result<T, Failure>) -> Result<T, Failure> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(work)).unwrap_or_else(|panic| {
        let message = panic
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| panic.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".into());
        Err(Failure::new(Status::Internal, format!("internal error (a bug, please report it): {message}")))
    })
}

/// How a file is named in messages; `-` is standard input.
fn display_name(path: &Path) -> String {
    if is_stdin(path) {
        "standard input".into()
    } else {
        path.display().to_string()
    }
}

pub fn is_stdin(path: &Path) -> bool {
    path.as_os_str() == "-"
}

/// Reads a UTF-8 text file, or standard input for `-`; a failure names the
/// file and says what is wrong with it.
pub fn read_text(path: &Path) -> Result<String, Failure> {
    let name = display_name(path);
    let bytes = if is_stdin(path) {
        let mut buf = Vec::new();
        std::io::stdin().read_to_end(&mut buf).map(|_| buf)
    } else {
        std::fs::read(path)
    }
    .map_err(|e| Failure::invalid(format!("cannot read {name}: {e}")).with_file(path))?;
    String::from_utf8(bytes).map_err(|e| {
        Failure::invalid(format!(
            "{name} is not UTF-8 text (invalid byte at offset {})",
            e.utf8_error().valid_up_to()
        ))
        .with_file(path)
    })
}

/// Writes an output file; a failure names it.
pub fn write_file(path: &Path, text: &str) -> Result<(), Failure> {
    std::fs::write(path, text)
        .map_err(|e| Failure::invalid(format!("cannot write {}: {e}", path.display())).with_file(path))
}

/// A command line clap rejects or answers itself. `--help` and `--version`
/// print and exit 0; anything else is a usage error: clap's message on
/// stderr, exit 64, and with `--json` among the arguments also the JSON
/// object on stdout.
pub fn usage(e: &clap::Error, json: bool) -> ExitCode {
    if !e.use_stderr() {
        let _ = e.print();
        return Status::Ok.exit();
    }
    if json {
        let message = e.render().to_string();
        let first = message.lines().next().unwrap_or_default().trim_start_matches("error: ");
        outln!("{}", Failure::new(Status::Usage, first).json());
    }
    let _ = e.print();
    Status::Usage.exit()
}

/// Whether `--json` is among the arguments (before a `--`), for a command
/// line that did not parse.
pub fn json_requested(args: impl IntoIterator<Item = std::ffi::OsString>) -> bool {
    args.into_iter().take_while(|a| a != "--").any(|a| a == "--json")
}

#[cfg(test)]
mod tests {
    use super::*;
    use tig_core::planner::{NoPath, NoPathReason, PlanStats};
    use tig_core::verify::Violation;

    #[test]
    fn every_status_has_its_documented_name_and_exit_code() {
        let table = [
            (Status::Ok, "ok", 0),
            (Status::Invalid, "invalid", 1),
            (Status::NoPath, "no_path", 2),
            (Status::Unreachable, "unreachable", 2),
            (Status::Collision, "collision", 3),
            (Status::Usage, "usage", 64),
            (Status::Withheld, "withheld", 70),
            (Status::NotServing, "not_serving", 1),
            (Status::Unavailable, "unavailable", 1),
            (Status::Failed, "failed", 70),
            (Status::Internal, "internal", 70),
        ];
        for (status, name, code) in table {
            assert_eq!((status.as_str(), status.exit_code()), (name, code));
        }
        // docs/cli.md lists every status: the table above and the docs agree.
        let docs = include_str!("../../docs/cli.md");
        for (_, name, code) in table {
            assert!(docs.contains(&format!("| `{name}` | {code} |")), "docs/cli.md lacks `{name}` -> {code}");
        }
    }

    /// A verifier-rejected path cannot be produced by a correct planner from
    /// the command line, so the mapping is tested here: it is withheld with
    /// exit 70, never reported as an invalid input or as a path.
    #[test]
    fn a_rejected_path_is_withheld_with_exit_70() {
        let rejected = PlanFailure::Rejected {
            planner: "s-tig",
            stage: "smoothed polyline",
            violation: Violation::NotFinite { vertex: 3 },
        };
        let f = plan_failure(&rejected);
        assert_eq!(f.status, Status::Withheld);
        assert_eq!(f.status.exit_code(), 70);
        let v = f.json();
        assert_eq!(v["status"], "withheld");
        assert!(v["error"].as_str().unwrap().contains("smoothed polyline"), "{v}");

        let no = plan_failure(&PlanFailure::NoPath(NoPath {
            reason: NoPathReason::SearchExhausted,
            stats: PlanStats::default(),
        }));
        assert_eq!((no.status, no.key), (Status::NoPath, "reason"));
        assert_eq!(no.json()["status"], "no_path");
    }

    #[test]
    fn a_panic_is_an_internal_failure_not_a_crash() {
        let f = guarded::<()>(|| panic!("capacity overflow")).unwrap_err();
        assert_eq!((f.status, f.status.exit_code()), (Status::Internal, 70));
        assert!(f.message.contains("capacity overflow"), "{}", f.message);
        assert_eq!(guarded(|| Ok(7)), Ok(7));
    }

    #[test]
    fn json_is_requested_only_before_a_double_dash() {
        let args = |v: &[&str]| v.iter().map(std::ffi::OsString::from).collect::<Vec<_>>();
        assert!(json_requested(args(&["tig", "plan", "--jsn", "--json"])));
        assert!(!json_requested(args(&["tig", "plan", "--", "--json"])));
        assert!(!json_requested(args(&["tig", "plan", "--jsonx"])));
    }
}
