//! The serial path end to end, as separate processes in a private network namespace:
//! `spine board-emulator --pty` (the balancer's plant, motors and wrapping encoders
//! behind a pseudo-terminal, speaking spine-proto), `spine driver serial` on its slave,
//! `spine controller lqr_derived` and `spine brain`, with `spine logger` recording the
//! bus. The balancer must balance through the serial path; with faults injected on the
//! line, the driver's `status_t` must count each of them and the robot must still stand.

use crate::common;

use std::path::Path;
use std::time::{Duration, Instant};

use common::netns::NetNs;
use common::stack::{reported, spawn, wait_all};
use spine::analysis::Run;
use spine::msg::Channels;

/// Runs emulator, serial driver, controller, brain and logger for `secs` of balancing
/// from a 0.1 rad tilt; returns the log and the folder with the process logs.
fn run_serial_stack(secs: f64, emulator_extra: &[&str]) -> (Run, std::path::PathBuf) {
    let ns = NetNs::new("serial");
    let dir = tempfile::tempdir().expect("tempdir").keep();
    let log = dir.join("run.lcmlog");
    let link = dir.join("board");
    let total = format!("{}", secs + 3.0);
    let run = format!("{}", secs + 1.5);
    let mut eargs = vec![
        "board-emulator",
        "--pty",
        "--robot",
        "balancer",
        "--link",
        link.to_str().expect("utf8"),
        "--q0=0,0.1,0.1,0",
        "--duration-s",
        &total,
    ];
    eargs.extend_from_slice(emulator_extra);
    let emulator = spawn(&ns, &dir, "emulator", &eargs);
    let t = Instant::now();
    while !link.exists() {
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "the emulator made no pty link:\n{}",
            common::stack::logs(&dir)
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let logger = spawn(
        &ns,
        &dir,
        "logger",
        &[
            "logger",
            "--out",
            log.to_str().expect("utf8"),
            "--duration-s",
            &total,
        ],
    );
    std::thread::sleep(Duration::from_millis(300));
    let driver = spawn(
        &ns,
        &dir,
        "driver",
        &[
            "driver",
            "serial",
            "--robot",
            "balancer",
            "--port",
            link.to_str().expect("utf8"),
            "--duration-s",
            &run,
        ],
    );
    let controller = spawn(
        &ns,
        &dir,
        "controller",
        &[
            "controller",
            "lqr_derived",
            "--robot",
            "balancer",
            "--duration-s",
            &run,
        ],
    );
    let brain = spawn(
        &ns,
        &dir,
        "brain",
        &[
            "brain",
            "--robot",
            "balancer",
            "--scenario",
            "stand",
            "--duration-s",
            &run,
        ],
    );
    wait_all(vec![driver, controller, brain, logger, emulator], &dir);
    let r = Run::from_log(&log, &Channels::for_robot("balancer")).expect("read the run's log");
    (r, dir)
}

fn driver_counter(run: &Run, dir: &Path, name: &str) -> i64 {
    run.counter("driver", name).unwrap_or_else(|| {
        panic!(
            "driver status has no counter {name}:\n{}",
            common::stack::logs(dir)
        )
    })
}

/// The emulator's count of its own loop stalls, from its closing line in emulator.log.
fn emulator_stalls(dir: &Path) -> i64 {
    reported(dir, "emulator", "loop stalls of")
}

/// Final tilts (mean |θ| over the last 0.5 s of commanded states) and their maximum.
fn final_tilts(run: &Run) -> (f64, f64) {
    let active: Vec<_> = run.active().collect();
    assert!(active.len() > 1000, "only {} active states", active.len());
    let t_end = active.last().map(|s| s.t_s).unwrap_or(0.0);
    let tail: Vec<_> = active.iter().filter(|s| s.t_s >= t_end - 0.5).collect();
    let th1 = tail.iter().map(|s| s.q[1].abs()).fold(0.0, f64::max);
    let th2 = tail.iter().map(|s| s.q[2].abs()).fold(0.0, f64::max);
    (th1, th2)
}

#[test]
fn balancer_balances_through_the_serial_board() {
    let _g = common::stack_lock();
    let (run, dir) = run_serial_stack(4.0, &[]);
    let (th1, th2) = final_tilts(&run);
    eprintln!(
        "serial: final |θ1| {th1:.2e}, |θ2| {th2:.2e}; telemetry {}, crc {}, on time {:?}, late {:?}",
        driver_counter(&run, &dir, "serial_telemetry"),
        driver_counter(&run, &dir, "serial_crc_errors"),
        run.counter("driver", "answers_on_time"),
        run.counter("driver", "answers_late"),
    );
    assert!(
        th1 < 0.01 && th2 < 0.01,
        "not balanced: |θ1| {th1}, |θ2| {th2}\n{}",
        common::stack::logs(&dir)
    );
    // a clean line: no corrupted, lost or reordered frame, no reset
    for c in [
        "serial_crc_errors",
        "serial_framing_errors",
        "serial_seq_gaps",
        "serial_board_resets",
    ] {
        assert_eq!(driver_counter(&run, &dir, c), 0, "{c}");
    }
    // A telemetry timeout here is a scheduling stall of the emulator (another process on
    // this 2-core machine), not a line fault; it is counted and survived (the balance
    // assertion above), and reported here rather than asserted.
    eprintln!(
        "clean line: {} telemetry timeouts, {} emulator stalls",
        driver_counter(&run, &dir, "serial_timeouts"),
        emulator_stalls(&dir)
    );
    assert!(driver_counter(&run, &dir, "serial_telemetry") > 3000);
}

#[test]
fn line_faults_are_counted_in_status_and_the_balancer_still_stands() {
    let _g = common::stack_lock();
    // every 40th frame corrupted, every 97th loses a byte, garbage before every 131st,
    // every 211th lost whole, a board reset 1.5 s into the run, 60 ms of silence at 2.5 s
    let (run, dir) = run_serial_stack(
        4.0,
        &[
            "--corrupt-every",
            "40",
            "--drop-every",
            "97",
            "--garbage-every",
            "131",
            "--lose-every",
            "211",
            "--reset-at-s",
            "1.5",
            "--silence-at-s",
            "2.5",
            "--silence-ms",
            "60",
        ],
    );
    let crc = driver_counter(&run, &dir, "serial_crc_errors");
    let framing = driver_counter(&run, &dir, "serial_framing_errors")
        + driver_counter(&run, &dir, "serial_overlong")
        + driver_counter(&run, &dir, "serial_body_errors");
    let gaps = driver_counter(&run, &dir, "serial_seq_gaps");
    let resets = driver_counter(&run, &dir, "serial_board_resets");
    let (th1, th2) = final_tilts(&run);
    eprintln!(
        "faults: crc {crc}, framing {framing}, seq gaps {gaps}, resets {resets}; final |θ1| {th1:.2e}, |θ2| {th2:.2e}"
    );
    // ~4 s of 1 kHz telemetry: ≥ 100 corrupted frames, ≥ 40 with a dropped byte
    assert!(crc >= 80, "crc errors {crc}");
    assert!(crc + framing >= 120, "bad frames {}", crc + framing);
    assert!(gaps >= 100, "every rejected frame is also a gap: {gaps}");
    assert_eq!(resets, 1);
    // The silence: one timeout episode, during which reads failed and the driver applied
    // its safe command. A loaded host can also stop the emulator itself for longer than
    // the timeout; the emulator counts those stalls (loop gaps of half the timeout or
    // more), and each may add one episode, never more.
    let timeouts = driver_counter(&run, &dir, "serial_timeouts");
    let stalls = emulator_stalls(&dir);
    eprintln!("telemetry timeouts {timeouts}, emulator stalls {stalls}");
    assert!(
        (1..=1 + stalls).contains(&timeouts),
        "{timeouts} timeout episodes for one silence and {stalls} emulator stalls"
    );
    assert!(driver_counter(&run, &dir, "backend_errors") >= 30);
    assert_eq!(driver_counter(&run, &dir, "serial_handshake_failures"), 0);
    assert!(
        th1 < 0.01 && th2 < 0.01,
        "fell: |θ1| {th1}, |θ2| {th2}\n{}",
        common::stack::logs(&dir)
    );
}
