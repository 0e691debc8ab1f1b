//! Process control shared by `spine launch` (the sheriff, for local processes) and
//! `spine deputy`: the command line of a child (under `chrt -f` when it asks for
//! real-time priority and the host allows it), its output appended to a log file, the
//! stop escalation SIGINT → SIGTERM → SIGKILL, the last lines of its output for saying
//! why it ended, and respawn bookkeeping with backoff and giving up.

use std::fs::File;
use std::path::Path;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

use anyhow::Context;
use nix::sys::signal::Signal;
use nix::unistd::Pid;

/// Initial and largest respawn backoff, and how long a process must run for the
/// backoff to reset.
const BACKOFF_MIN: Duration = Duration::from_millis(100);
const BACKOFF_MAX: Duration = Duration::from_secs(5);
const HEALTHY_RUN: Duration = Duration::from_secs(10);
/// A run shorter than this is a quick exit: the process fails at start (a bad argument,
/// a missing file), and respawning it will not help for long.
pub const QUICK_EXIT: Duration = Duration::from_secs(1);
/// After this many quick exits in a row a process is no longer respawned.
pub const MAX_QUICK_EXITS: u32 = 5;
/// How many of a process's last output lines are kept to show why it ended.
pub const TAIL_LINES: usize = 10;
/// At most this many bytes of output are read for those lines.
const TAIL_BYTES: u64 = 2048;

/// Respawn bookkeeping of one process, shared by the deputy and `spine launch`:
/// exponential backoff, and giving up on a process that keeps ending within
/// [`QUICK_EXIT`] of starting.
#[derive(Clone, Debug)]
pub struct Respawn {
    backoff: Duration,
    quick_exits: u32,
    /// Ended quickly [`MAX_QUICK_EXITS`] times in a row: not restarted any more.
    pub gave_up: bool,
}

impl Default for Respawn {
    fn default() -> Self {
        Respawn {
            backoff: BACKOFF_MIN,
            quick_exits: 0,
            gave_up: false,
        }
    }
}

impl Respawn {
    /// Records an unexpected end after running for `ran` (`None`: it could not be
    /// started). Returns how long to wait before the next start, or `None` when it gives
    /// up on the process.
    pub fn ended(&mut self, ran: Option<Duration>) -> Option<Duration> {
        match ran {
            Some(r) if r >= QUICK_EXIT => self.quick_exits = 0,
            _ => self.quick_exits += 1,
        }
        if ran.is_some_and(|r| r >= HEALTHY_RUN) {
            self.backoff = BACKOFF_MIN;
        }
        if self.quick_exits >= MAX_QUICK_EXITS {
            self.gave_up = true;
            return None;
        }
        let wait = self.backoff;
        self.backoff = (self.backoff * 2).min(BACKOFF_MAX);
        Some(wait)
    }

    /// Quick exits in a row so far.
    pub fn quick_exits(&self) -> u32 {
        self.quick_exits
    }
}

/// The line saying that a process is given up on.
pub fn gave_up_line(name: &str) -> String {
    format!(
        "{name} ended within {} s of starting {MAX_QUICK_EXITS} times in a row; it is not \
         restarted again",
        QUICK_EXIT.as_secs_f64()
    )
}

/// The last [`TAIL_LINES`] lines written to `path` after byte `from` (at most
/// 2048 bytes of them), for saying why a process ended. Empty when there are none
/// or the file cannot be read.
pub fn log_tail(path: &Path, from: u64) -> String {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(mut f) = std::fs::File::open(path) else {
        return String::new();
    };
    let len = f.metadata().map_or(0, |m| m.len());
    let start = from.max(len.saturating_sub(TAIL_BYTES)).min(len);
    let mut buf = Vec::new();
    if f.seek(SeekFrom::Start(start)).is_err() || f.take(TAIL_BYTES).read_to_end(&mut buf).is_err()
    {
        return String::new();
    }
    let text = String::from_utf8_lossy(&buf);
    let mut lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    if start > from && !lines.is_empty() {
        lines.remove(0); // cut mid-line
    }
    let keep = lines.len().saturating_sub(TAIL_LINES);
    lines[keep..].join("\n")
}

/// Sends `sig` to a child (it may have exited already: errors are ignored).
pub fn signal(child: &Child, sig: Signal) {
    if let Ok(pid) = i32::try_from(child.id()) {
        let _ = nix::sys::signal::kill(Pid::from_raw(pid), sig);
    }
}

/// Stops a child: SIGINT, wait, SIGTERM, wait, SIGKILL. Returns how it ended.
pub fn stop_child(child: &mut Child, timeout: Duration) -> String {
    for (sig, name) in [(Signal::SIGINT, "SIGINT"), (Signal::SIGTERM, "SIGTERM")] {
        if let Ok(Some(st)) = child.try_wait() {
            return format!("exited ({st}) before {name}");
        }
        signal(child, sig);
        let t = Instant::now();
        while t.elapsed() < timeout {
            if let Ok(Some(st)) = child.try_wait() {
                return format!("stopped by {name} ({st})");
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    "killed (SIGKILL)".into()
}

/// The command that runs `spine`, under `chrt -f PRIORITY` (clamped to 1..=99) when
/// `rt_priority` is given and real-time scheduling is available (else `who` says why not).
pub fn command(spine: &Path, rt_priority: Option<i32>, who: &str) -> Command {
    match rt_priority {
        Some(p) if super::realtime_available(who) => {
            let mut c = Command::new("chrt");
            c.args(["-f", &p.clamp(1, 99).to_string()]).arg(spine);
            c
        }
        _ => Command::new(spine),
    }
}

/// Opens `path` for appending a child's stdout and stderr; returns both handles and the
/// file's length before the child writes (where its output will begin).
pub fn append_log(path: &Path) -> anyhow::Result<(File, File, u64)> {
    let out = File::options()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    let from = out.metadata().map_or(0, |m| m.len());
    let err = out
        .try_clone()
        .with_context(|| format!("opening {}", path.display()))?;
    Ok((out, err, from))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn respawn_gives_up_after_quick_exits_in_a_row_only() {
        let mut r = Respawn::default();
        let quick = Some(Duration::from_millis(50));
        let waits: Vec<Option<Duration>> = (0..4).map(|_| r.ended(quick)).collect();
        assert_eq!(
            waits,
            [100, 200, 400, 800].map(|ms| Some(Duration::from_millis(ms)))
        );
        // a run past the first second breaks the series
        assert!(r.ended(Some(Duration::from_secs(2))).is_some());
        assert_eq!(r.quick_exits(), 0);
        for _ in 0..MAX_QUICK_EXITS - 1 {
            assert!(r.ended(quick).is_some());
        }
        // a process that cannot even be started counts as a quick exit
        assert_eq!(r.ended(None), None);
        assert!(r.gave_up);
        // a healthy run resets the backoff
        let mut r = Respawn::default();
        for _ in 0..3 {
            r.ended(Some(Duration::from_secs(2)));
        }
        assert_eq!(
            r.ended(Some(HEALTHY_RUN)),
            Some(BACKOFF_MIN),
            "backoff after a healthy run"
        );
    }

    #[test]
    fn log_tail_is_the_last_lines_of_the_last_run() {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("x.log");
        std::fs::write(&p, "old run\nold error\n").expect("write");
        let from = std::fs::metadata(&p).expect("len").len();
        let mut text = String::new();
        for i in 0..30 {
            text.push_str(&format!("line {i}\n"));
        }
        text.push_str("\nerror: the last words\n");
        std::fs::OpenOptions::new()
            .append(true)
            .open(&p)
            .and_then(|mut f| std::io::Write::write_all(&mut f, text.as_bytes()))
            .expect("append");
        let tail = log_tail(&p, from);
        let lines: Vec<&str> = tail.lines().collect();
        assert_eq!(lines.len(), TAIL_LINES, "{tail}");
        assert_eq!(lines.last(), Some(&"error: the last words"));
        assert_eq!(lines.first(), Some(&"line 21"));
        assert!(!tail.contains("old"), "{tail}");
        // nothing written since `from`, or no file: nothing
        let len = std::fs::metadata(&p).expect("len").len();
        assert_eq!(log_tail(&p, len), "");
        assert_eq!(log_tail(&dir.path().join("none.log"), 0), "");
        // a line cut by the byte limit is dropped, not shown in part
        std::fs::write(&p, "x".repeat(5000) + "\nshort\n").expect("write");
        assert_eq!(log_tail(&p, 0), "short");
    }
}
