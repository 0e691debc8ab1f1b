//! Progress of long commands (`bench`, `experiment`, `replay`) on stderr: one plain line
//! per step, "bench: codec (1/7)", so that a run with stdout redirected never looks hung.
//! On a terminal the line also gives the time since the command started ("… at 1:05").
//! A step count can be carried into a child process (bench's network namespace) with
//! [`STEP_VAR`], so that its steps continue the parent's count.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// `done/total` of a parent's steps, for a child process that continues them.
pub const STEP_VAR: &str = "SPINE_PROGRESS_STEP";

/// The text of one progress line; `elapsed` is shown when given (a terminal).
pub fn step_line(
    who: &str,
    name: &str,
    k: usize,
    total: usize,
    elapsed: Option<Duration>,
) -> String {
    let mut s = format!("{who}: {name} ({k}/{total})");
    if let Some(e) = elapsed {
        let secs = e.as_secs();
        s.push_str(&format!(" at {}:{:02}", secs / 60, secs % 60));
    }
    s
}

/// Reads `done/total` as [`STEP_VAR`] holds it.
pub fn parse_step_var(text: &str) -> Option<(usize, usize)> {
    let (d, t) = text.split_once('/')?;
    let (d, t) = (d.trim().parse().ok()?, t.trim().parse().ok()?);
    (d <= t && t > 0).then_some((d, t))
}

/// Numbered steps of one command, said on stderr as each starts.
#[derive(Debug)]
pub struct Steps {
    who: String,
    done: usize,
    total: usize,
    start: Instant,
    tty: bool,
}

impl Steps {
    /// `total` steps of `who`; continues a parent's count when [`STEP_VAR`] is set.
    pub fn new(who: &str, total: usize) -> Self {
        let (done, total) = std::env::var(STEP_VAR)
            .ok()
            .and_then(|v| parse_step_var(&v))
            .unwrap_or((0, total));
        Self {
            who: who.to_owned(),
            done,
            total,
            start: Instant::now(),
            tty: std::io::stderr().is_terminal(),
        }
    }
    /// Says that step `name` starts.
    pub fn step(&mut self, name: &str) {
        self.done += 1;
        self.total = self.total.max(self.done);
        let elapsed = self.tty.then(|| self.start.elapsed());
        eprintln!(
            "{}",
            step_line(&self.who, name, self.done, self.total, elapsed)
        );
    }
    /// Steps said so far.
    pub fn done(&self) -> usize {
        self.done
    }
    /// The value of [`STEP_VAR`] for a child that continues these steps.
    pub fn env_value(&self) -> String {
        format!("{}/{}", self.done, self.total)
    }
    /// Says that everything is done, with the total time.
    pub fn finish(&self) {
        eprintln!(
            "{}: done, {} step{} in {:.1} s",
            self.who,
            self.done,
            if self.done == 1 { "" } else { "s" },
            self.start.elapsed().as_secs_f64()
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_count_the_steps_and_show_time_on_a_terminal() {
        assert_eq!(
            step_line("bench", "codec", 1, 7, None),
            "bench: codec (1/7)"
        );
        assert_eq!(
            step_line("bench", "stack", 6, 7, Some(Duration::from_secs(125))),
            "bench: stack (6/7) at 2:05"
        );
    }

    #[test]
    fn the_step_variable_is_checked() {
        assert_eq!(parse_step_var("4/7"), Some((4, 7)));
        for bad in ["", "4", "8/7", "a/7", "1/0", "-1/7"] {
            assert_eq!(parse_step_var(bad), None, "{bad:?}");
        }
    }
}
