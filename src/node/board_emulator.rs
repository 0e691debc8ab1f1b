//! `spine board-emulator --pty`: a motor-controller board made of `sim`'s models
//! (`spine_drivers::board::EmulatedBoard`: plant, actuators, wrapping quadrature counters)
//! behind a pseudo-terminal, speaking spine-proto in real time, so that
//! `spine driver serial --port <slave>` runs the serial path end to end without
//! hardware. Faults are injected from flags or, while running, from a control file
//! (one command per line: `drop N`, `corrupt N`, `garbage N`, `lose N`, `reset`,
//! `silence MS`, `clear`; the file is consumed and deleted).
//!
//! The pty comes from nix's safe `openpty`; the slave side is put in raw mode here so
//! that no line discipline (echo, CR/LF mapping) touches the bytes, and the emulator
//! keeps it open so the path stays valid between driver runs.

use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use spine_drivers::board::{EmulatedBoard, FaultPlan};

use super::driver::{load_hw, load_plant};
use super::{shutdown_flag, stopping};
use crate::config;

/// `spine board-emulator`: the emulated plant, its pseudo-terminal and the faults injected.
#[derive(Debug, Clone)]
pub struct BoardEmulatorOptions {
    /// Create a pseudo-terminal pair and serve on its master side (the only transport).
    pub pty: bool,
    /// Which robot's plant to emulate.
    pub robot: String,
    /// Make a symlink at this path to the slave device (replacing an old symlink).
    pub link: Option<PathBuf>,
    /// Robot configuration folder holding plant.toml (default `config/robots/<robot>`).
    pub config: Option<PathBuf>,
    /// Hardware description (default `config/hardware/<robot>-serial.toml`).
    pub hw: Option<PathBuf>,
    /// Initial joint positions (plant order). Default: zero.
    pub q0: Option<Vec<f64>>,
    /// Initial joint velocities. Default: zero.
    pub qd0: Option<Vec<f64>>,
    /// Board control period, µs (100 to 100000).
    pub period_us: u32,
    /// Let the plant move before the first setpoint (default: frozen until then).
    pub run_before_command: bool,
    /// Drop one byte from every Nth frame sent.
    pub drop_every: Option<u64>,
    /// Flip a bit in every Nth frame sent.
    pub corrupt_every: Option<u64>,
    /// Send a burst of garbage before every Nth frame.
    pub garbage_every: Option<u64>,
    /// Lose every Nth whole frame.
    pub lose_every: Option<u64>,
    /// Reset the board this many seconds after the first setpoint.
    pub reset_at_s: Option<f64>,
    /// Go silent this many seconds after the first setpoint …
    pub silence_at_s: Option<f64>,
    /// … for this long, ms (1 to 3600000).
    pub silence_ms: u64,
    /// Control file polled every 50 ms for fault commands (see the module doc).
    pub control: Option<PathBuf>,
    /// Stop after this many seconds.
    pub duration_s: Option<f64>,
}

fn vec_or_zero(v: &Option<Vec<f64>>, n: usize, what: &str) -> anyhow::Result<Vec<f64>> {
    match v {
        None => Ok(vec![0.0; n]),
        Some(x) if x.len() != n => anyhow::bail!("--{what} needs {n} values, got {}", x.len()),
        Some(x) if x.iter().any(|a| !a.is_finite()) => anyhow::bail!("--{what}: finite numbers"),
        Some(x) => Ok(x.clone()),
    }
}

/// Applies one control-file line; returns a description or an error for a bad line.
fn control_line(
    board: &mut EmulatedBoard,
    plan: &mut FaultPlan,
    line: &str,
) -> Result<String, String> {
    let mut it = line.split_whitespace();
    let Some(cmd) = it.next() else {
        return Ok(String::new());
    };
    let arg = it.next().map(str::parse::<u64>);
    let n = || match arg.clone() {
        Some(Ok(v)) => Ok(v),
        _ => Err(format!("{cmd:?} needs a number")),
    };
    match cmd {
        "drop" => plan.drop_every = Some(n()?),
        "corrupt" => plan.corrupt_every = Some(n()?),
        "garbage" => plan.garbage_every = Some(n()?),
        "lose" => plan.lose_every = Some(n()?),
        "clear" => *plan = FaultPlan::default(),
        "reset" => board.reset(),
        "silence" => board.silence_ms(n()?),
        other => return Err(format!("unknown control command {other:?}")),
    }
    board.set_faults(plan.clone());
    Ok(line.trim().to_string())
}

fn poll_control(path: &Path, board: &mut EmulatedBoard, plan: &mut FaultPlan) {
    let Ok(text) = std::fs::read_to_string(path) else {
        return;
    };
    let _ = std::fs::remove_file(path);
    for line in text.lines() {
        match control_line(board, plan, line) {
            Ok(s) if !s.is_empty() => eprintln!("board-emulator: control: {s}"),
            Ok(_) => {}
            Err(e) => eprintln!("board-emulator: control: {e}"),
        }
    }
}

/// A pseudo-terminal pair: the master (non-blocking) that the emulator drives, the raw
/// slave (kept open so the master never sees EIO), its path, and `link`, a symlink to it
/// (an old symlink is replaced; anything else there is refused).
fn open_pty(
    link: Option<&std::path::Path>,
) -> anyhow::Result<(File, std::os::fd::OwnedFd, std::path::PathBuf)> {
    // the pseudo-terminal: raw slave, non-blocking master
    let pty = nix::pty::openpty(None, None).context("openpty")?;
    let mut tio = nix::sys::termios::tcgetattr(&pty.slave).context("tcgetattr on the pty slave")?;
    nix::sys::termios::cfmakeraw(&mut tio);
    nix::sys::termios::tcsetattr(&pty.slave, nix::sys::termios::SetArg::TCSANOW, &tio)
        .context("tcsetattr on the pty slave")?;
    let slave_path = nix::unistd::ttyname(pty.slave.as_raw_fd()).context("ttyname")?;
    let flags = nix::fcntl::fcntl(pty.master.as_raw_fd(), nix::fcntl::FcntlArg::F_GETFL)
        .context("fcntl F_GETFL")?;
    let flags = nix::fcntl::OFlag::from_bits_truncate(flags) | nix::fcntl::OFlag::O_NONBLOCK;
    nix::fcntl::fcntl(pty.master.as_raw_fd(), nix::fcntl::FcntlArg::F_SETFL(flags))
        .context("fcntl F_SETFL O_NONBLOCK")?;
    let master = File::from(pty.master);
    if let Some(link) = link {
        match link.symlink_metadata() {
            Ok(m) if m.file_type().is_symlink() => std::fs::remove_file(link)
                .with_context(|| format!("replacing the old link {}", link.display()))?,
            Ok(_) => anyhow::bail!(
                "--link {}: exists and is not a symlink; refusing to replace it",
                link.display()
            ),
            Err(_) => {}
        }
        std::os::unix::fs::symlink(&slave_path, link)
            .with_context(|| format!("symlink {} → {}", link.display(), slave_path.display()))?;
    }
    Ok((master, pty.slave, slave_path))
}

/// Loop gaps of the emulator at or over a threshold: real time the host did not give it.
#[derive(Debug, Default)]
struct Stalls {
    count: u64,
    longest: Duration,
}

impl Stalls {
    /// Records one loop gap; reports the first few stalls as they happen.
    fn gap(&mut self, gap: Duration, stall_at: Duration) {
        self.longest = self.longest.max(gap);
        if gap < stall_at {
            return;
        }
        self.count += 1;
        if self.count <= 10 {
            eprintln!(
                "board-emulator: loop stalled for {:.1} ms (not scheduled); the driver may count a telemetry timeout",
                gap.as_secs_f64() * 1e3
            );
        }
    }
}

/// `spine board-emulator`: serves the emulated board on a pseudo-terminal until stopped.
pub fn run(args: &BoardEmulatorOptions) -> anyhow::Result<()> {
    if !args.pty {
        anyhow::bail!("only the pseudo-terminal transport exists: pass --pty");
    }
    let plant = load_plant(&config::robot_file(
        &args.robot,
        args.config.as_deref(),
        "plant.toml",
    )?)?;
    let hw = load_hw(
        &config::hardware_file(&args.robot, "serial", args.hw.as_deref())?,
        &args.robot,
    )?;
    let n = plant.joint_names().len();
    let q0 = vec_or_zero(&args.q0, n, "q0")?;
    let qd0 = vec_or_zero(&args.qd0, n, "qd0")?;
    let mut board = EmulatedBoard::new(plant, &hw, &q0, &qd0, args.period_us)?;
    board.set_run_before_command(args.run_before_command);
    let mut plan = FaultPlan {
        drop_every: args.drop_every,
        corrupt_every: args.corrupt_every,
        garbage_every: args.garbage_every,
        lose_every: args.lose_every,
    };
    board.set_faults(plan.clone());

    let (mut master, _slave_keepalive, slave_path) = open_pty(args.link.as_deref())?;
    crate::outln!("{}", slave_path.display())?;
    std::io::stdout().flush().ok();
    eprintln!(
        "board-emulator: {} board on {}{} ({} channels, {} actuators, period {} µs)",
        args.robot,
        slave_path.display(),
        args.link
            .as_ref()
            .map(|l| format!(" (link {})", l.display()))
            .unwrap_or_default(),
        hw.channels.len(),
        hw.actuators.len(),
        args.period_us
    );

    let stop = shutdown_flag()?;
    let period = Duration::from_micros(u64::from(args.period_us));
    let t0 = Instant::now();
    let deadline = args.duration_s.map(Duration::from_secs_f64);
    let mut next = Instant::now();
    let mut buf = [0u8; 4096];
    let mut first_setpoint: Option<Instant> = None;
    let mut reset_done = false;
    let mut silence_done = false;
    let mut last_poll = Instant::now();
    let mut tx_overruns: u64 = 0;
    let mut pending: Vec<u8> = Vec::new();
    // Real time missed: a loop gap of half the driver's telemetry timeout or more means
    // the host did not run the emulator (another process, a VM pause). A driver timeout
    // that no injected silence explains is one of these; they are counted and reported.
    let stall_at =
        Duration::from_millis(hw.serial.as_ref().map_or(50, |s| s.timeout_ms) / 2).max(period * 2);
    let mut stalls = Stalls::default();
    let mut last_iter = Instant::now();
    while !stopping(&stop) && deadline.is_none_or(|d| t0.elapsed() < d) {
        let now = Instant::now();
        stalls.gap(now - last_iter, stall_at);
        last_iter = now;
        loop {
            match master.read(&mut buf) {
                Ok(0) => break,
                Ok(k) => board.receive(&buf[..k]),
                // EAGAIN: nothing there; EIO: no slave reader attached right now
                Err(_) => break,
            }
        }
        if first_setpoint.is_none() && board.counters().setpoints > 0 {
            first_setpoint = Some(Instant::now());
        }
        if let Some(t) = first_setpoint {
            let since = t.elapsed().as_secs_f64();
            if !reset_done && args.reset_at_s.is_some_and(|r| since >= r) {
                reset_done = true;
                eprintln!("board-emulator: injecting a board reset");
                board.reset();
            }
            if !silence_done && args.silence_at_s.is_some_and(|r| since >= r) {
                silence_done = true;
                eprintln!("board-emulator: going silent for {} ms", args.silence_ms);
                board.silence_ms(args.silence_ms);
            }
        }
        if let Some(c) = &args.control {
            if last_poll.elapsed() >= Duration::from_millis(50) {
                last_poll = Instant::now();
                poll_control(c, &mut board, &mut plan);
            }
        }
        board.step();
        pending.extend(board.take_output());
        // a UART that nobody drains drops data: keep at most ~8 frames queued
        if pending.len() > 1024 {
            let cut = pending.len() - 1024;
            pending.drain(..cut);
            tx_overruns += 1;
        }
        match master.write(&pending) {
            Ok(k) => {
                pending.drain(..k);
            }
            Err(_) => tx_overruns += 1,
        }
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else if now - next > period * 50 {
            next = now; // far behind (suspended): do not try to catch up
        }
    }
    let c = board.counters();
    eprintln!(
        "board-emulator: stopped; rx {} frames ({} bad, {} host seq gaps), {} setpoints ({} refused, {} clamped), {} watchdog trips, {} resets; tx {} frames, injected drops {} corruptions {} garbage {} losses {}, silenced {}, tx overruns {tx_overruns}; {} loop stalls of {} ms or more (longest {:.1} ms)",
        c.frames_rx,
        c.bad_frames_rx,
        c.host_seq_gaps,
        c.setpoints,
        c.refused,
        c.clamped,
        c.watchdog_trips,
        c.resets,
        c.frames_tx,
        c.injected_drops,
        c.injected_corruptions,
        c.injected_garbage,
        c.injected_losses,
        c.silenced_frames,
        stalls.count,
        stall_at.as_millis(),
        stalls.longest.as_secs_f64() * 1e3,
    );
    if let Some(link) = &args.link {
        let _ = std::fs::remove_file(link);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn board() -> EmulatedBoard {
        let plant = load_plant(&config::robot_file("balancer", None, "plant.toml").expect("plant"))
            .expect("plant");
        let hw = load_hw(
            &config::hardware_file("balancer", "serial", None).expect("hw"),
            "balancer",
        )
        .expect("hw");
        EmulatedBoard::new(plant, &hw, &[0.0; 4], &[0.0; 4], 1000).expect("board")
    }

    #[test]
    fn control_lines_set_faults_and_bad_lines_are_errors() {
        let mut b = board();
        let mut plan = FaultPlan::default();
        assert!(control_line(&mut b, &mut plan, "corrupt 7").is_ok());
        assert!(control_line(&mut b, &mut plan, "drop 3").is_ok());
        assert_eq!(plan.corrupt_every, Some(7));
        assert_eq!(plan.drop_every, Some(3));
        let boot = b.boot_id();
        assert!(control_line(&mut b, &mut plan, "reset").is_ok());
        assert_ne!(b.boot_id(), boot);
        assert!(control_line(&mut b, &mut plan, "silence 20").is_ok());
        b.step();
        assert!(b.take_output().is_empty(), "silent");
        assert!(control_line(&mut b, &mut plan, "clear").is_ok());
        assert_eq!(plan, FaultPlan::default());
        assert!(control_line(&mut b, &mut plan, "").is_ok());
        assert!(control_line(&mut b, &mut plan, "drop").is_err());
        assert!(control_line(&mut b, &mut plan, "drop x").is_err());
        assert!(control_line(&mut b, &mut plan, "explode 1").is_err());
    }

    #[test]
    fn loop_gaps_at_or_over_the_threshold_are_stalls() {
        let mut s = Stalls::default();
        let at = Duration::from_millis(25);
        s.gap(Duration::from_millis(1), at);
        s.gap(Duration::from_millis(24), at);
        assert_eq!(s.count, 0);
        s.gap(Duration::from_millis(25), at);
        s.gap(Duration::from_millis(70), at);
        s.gap(Duration::from_millis(2), at);
        assert_eq!(s.count, 2);
        assert_eq!(s.longest, Duration::from_millis(70));
    }

    #[test]
    fn control_file_is_consumed() {
        let dir = tempfile::tempdir().expect("tempdir");
        let f = dir.path().join("ctl");
        std::fs::write(&f, "lose 5\nnonsense\n").expect("write");
        let mut b = board();
        let mut plan = FaultPlan::default();
        poll_control(&f, &mut b, &mut plan);
        assert_eq!(plan.lose_every, Some(5));
        assert!(!f.exists());
        poll_control(&f, &mut b, &mut plan); // absent: nothing happens
    }
}
