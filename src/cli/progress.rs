//! The progress bar of the long `tig bench` suites (indicatif), on standard
//! error and only when it is a terminal: piped, redirected or under a test
//! harness it draws nothing, so captured output stays the tables alone. The
//! harnesses in `tig_bench` know nothing of it; they call the
//! [`tig_bench::Progress`] this implements.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::time::Duration;

/// A bar counting units of work (maps, cases) toward a total that the
/// harness announces, with the unit last finished beside it.
pub struct Bar(ProgressBar);

impl Bar {
    /// A bar for `what` (e.g. "maps"), hidden unless stderr is a terminal.
    pub fn new(what: &str) -> Bar {
        // `stderr()` is indicatif's terminal-only target: off a terminal it
        // is hidden and draws nothing at all.
        let bar = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::stderr());
        let template = format!("{{elapsed:>4}} [{{wide_bar}}] {{pos}}/{{len}} {what} (eta {{eta}}) {{msg}}");
        if let Ok(style) = ProgressStyle::with_template(&template) {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.enable_steady_tick(Duration::from_millis(250));
        Bar(bar)
    }

    /// Runs `print` (lines on stdout) with the bar lifted, so a table row
    /// printed mid-run does not land inside the bar.
    pub fn suspend<R>(&self, print: impl FnOnce() -> R) -> R {
        self.0.suspend(print)
    }
}

impl tig_bench::Progress for Bar {
    fn add_total(&self, units: u64) {
        self.0.inc_length(units);
    }

    fn done(&self, what: &str) {
        self.0.set_message(what.to_string());
        self.0.inc(1);
    }
}

impl Drop for Bar {
    /// The bar goes away when the run ends (or fails), leaving the tables.
    fn drop(&mut self) {
        self.0.finish_and_clear();
    }
}
