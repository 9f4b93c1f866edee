//! Progress of `check`, `golden diff` and `golden accept` on a terminal: one bar for the
//! scenario being run and one for the whole check (runs done / total, elapsed, remaining),
//! drawn on standard error with indicatif, and the old line per finished scenario.
//! Shown only when standard error is a terminal and the output is meant for a person
//! (not `--format json|junit`); otherwise nothing extra is written.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::verify::{Progress, RunRecord};

/// How often the bars redraw without a finished run, so the clock moves during long runs.
const TICK: Duration = Duration::from_millis(250);

/// Whether a command shows progress: only for a person's format on a terminal.
pub fn wanted(machine_format: bool, stderr_is_terminal: bool) -> bool {
    !machine_format && stderr_is_terminal
}

/// The reporter for a command, or none (see [`wanted`]).
pub fn reporter(machine_format: bool) -> Option<Arc<dyn Progress>> {
    use std::io::IsTerminal;
    wanted(machine_format, std::io::stderr().is_terminal())
        .then(|| Arc::new(TerminalProgress::new()) as Arc<dyn Progress>)
}

/// Bars of a running check: the current scenario's above the overall one.
pub struct TerminalProgress {
    multi: MultiProgress,
    overall: ProgressBar,
    state: Mutex<ScenarioBar>,
}

/// The current scenario's bar and its place in the check.
#[derive(Default)]
struct ScenarioBar {
    bar: Option<ProgressBar>,
    index: usize,
    count: usize,
}

impl std::fmt::Debug for TerminalProgress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TerminalProgress")
            .field("overall", &self.overall.position())
            .finish_non_exhaustive()
    }
}

fn style(template: &str) -> ProgressStyle {
    ProgressStyle::with_template(template)
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ")
}

const BAR: &str =
    "{prefix:>5} [{bar:20}] {pos}/{len} runs, {elapsed} elapsed, ~{eta} left  {wide_msg}";

impl TerminalProgress {
    pub fn new() -> Self {
        let multi = MultiProgress::new();
        // drawn from `check_started` on, once its total is known
        let overall = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::hidden())
            .with_style(style(BAR))
            .with_prefix("all");
        TerminalProgress {
            multi,
            overall,
            state: Mutex::new(ScenarioBar::default()),
        }
    }

    fn state(&self) -> std::sync::MutexGuard<'_, ScenarioBar> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Default for TerminalProgress {
    fn default() -> Self {
        Self::new()
    }
}

impl Progress for TerminalProgress {
    fn check_started(&self, scenarios: usize, runs: u64) {
        self.state().count = scenarios;
        self.overall.set_length(runs);
        self.overall.set_message(format!("{scenarios} scenarios"));
        self.multi.add(self.overall.clone());
        self.overall.enable_steady_tick(TICK);
    }

    fn scenario_started(&self, name: &str, runs: u64, resumed: u64) {
        let mut st = self.state();
        st.index += 1;
        // resumed runs are not work: they leave both totals, so the estimate stays honest
        self.overall.dec_length(resumed);
        let message = if resumed > 0 {
            format!("{name} ({resumed} resumed)")
        } else {
            name.to_string()
        };
        let bar = ProgressBar::with_draw_target(
            Some(runs - resumed.min(runs)),
            ProgressDrawTarget::hidden(),
        )
        .with_style(style(BAR))
        .with_prefix(format!("{}/{}", st.index, st.count))
        .with_message(message);
        let bar = self.multi.insert_before(&self.overall, bar);
        bar.enable_steady_tick(TICK);
        if let Some(old) = st.bar.replace(bar) {
            old.finish_and_clear();
        }
    }

    fn run_finished(&self, _rec: &RunRecord) {
        if let Some(bar) = &self.state().bar {
            bar.inc(1);
        }
        self.overall.inc(1);
    }

    fn scenario_finished(&self, name: &str, used: usize, wall_s: f64) {
        if let Some(bar) = self.state().bar.take() {
            // a sequential test that stopped early leaves runs it never needed
            let unneeded = bar.length().unwrap_or(0).saturating_sub(bar.position());
            self.overall.dec_length(unneeded);
            bar.finish_and_clear();
            self.multi.remove(&bar);
        }
        let _ = self
            .multi
            .println(format!("  {name}: {used} runs in {wall_s:.1} s"));
    }

    fn check_finished(&self) {
        if let Some(bar) = self.state().bar.take() {
            bar.finish_and_clear();
        }
        self.overall.finish_and_clear();
    }
}

impl Drop for TerminalProgress {
    /// A check that ended early (an error) leaves no bar behind.
    fn drop(&mut self) {
        self.check_finished();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_persons_format_on_a_terminal() {
        assert!(wanted(false, true));
        assert!(!wanted(true, true), "json / junit: nothing extra");
        assert!(!wanted(false, false), "not a terminal: nothing extra");
        assert!(!wanted(true, false));
    }
}
