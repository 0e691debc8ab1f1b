//! Exact offline replay from any LCM logger's log. Real-time stacks (not lock-step) of
//! arm2 `npd_plus`, arm3 `pct` and the balancer's `lqr_derived`, each recorded at once by
//! `spine logger`, Debian's `/usr/bin/lcm-logger` (1.3.1) and PyPI's `lcm-logger`
//! (1.5.3), then spine's log re-recorded through `lcm-logplayer` → `lcm-logger`; and a
//! lossy copy with 5 % of the setpoints dropped (`spine log filter --drop-fraction`).
//! Every command whose inputs are in a log reproduces with difference 0; the lossy
//! copy's other commands are counted as "input not in log", none as a divergence.
//!
//! The suite runs [`SUITE_RUNS`] runs per robot; `replay_from_any_logger_20_runs`
//! (ignored; `cargo test --test it replay_loggers:: -- --ignored`) runs the full 20.
//! Each run has a private network namespace of its own.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use common::python;
use common::stack::{interrupt, root, wait_all, Session};
use spine::msg::Channels;
use spine::node::offline::{offline_replay_cores, OfflineReport};
use spine_sim::arm3::Q_U;

const SUITE_RUNS: usize = 2;
const FULL_RUNS: usize = 20;
/// Commanded run length, s.
const RUN_S: &str = "1.5";

struct Robot {
    name: &'static str,
    law: &'static str,
    scenario: &'static str,
    q0: Option<&'static [f64]>,
}

const ROBOTS: [Robot; 3] = [
    Robot {
        name: "arm2",
        law: "npd_plus",
        scenario: "sinusoid",
        q0: Some(&[1.0, 0.5]),
    },
    Robot {
        name: "arm3",
        law: "pct",
        scenario: "line-u",
        q0: Some(&Q_U),
    },
    Robot {
        name: "balancer",
        law: "lqr_derived",
        scenario: "stand:1,drive:0.3",
        q0: None,
    },
];

/// The loggers of one run and their files.
const LOGGERS: [&str; 3] = ["spine", "debian", "pypi"];

fn foreign_logger(sess: &Session, program: &Path, out: &Path) -> Child {
    let log = std::fs::File::create(sess.dir.join(format!(
        "{}.log",
        out.file_stem().and_then(|s| s.to_str()).unwrap_or("logger")
    )))
    .expect("logger output");
    let err = log.try_clone().expect("clone");
    sess.ns
        .command(program)
        .args(["-f", "-q"])
        .arg(out)
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(err)
        .spawn()
        .unwrap_or_else(|e| panic!("spawn {}: {e}", program.display()))
}

fn stop(c: Child, dir: &Path) {
    interrupt(&c);
    wait_all(vec![c], dir);
}

/// One real-time run of `r`, recorded by the three loggers; the logs by logger name,
/// then "logplayer" (spine's log through lcm-logplayer → lcm-logger).
fn record(r: &Robot) -> (Session, Vec<(&'static str, PathBuf)>) {
    let sess = Session::new("rlog");
    let path = |n: &str| sess.dir.join(format!("{n}.lcmlog"));
    let spine_log = path("spine");
    let loggers = vec![
        sess.spawn(
            "spine-logger",
            &[
                "logger",
                "--out",
                spine_log.to_str().expect("utf8"),
                "--duration-s",
                "60",
            ],
        ),
        foreign_logger(&sess, Path::new("/usr/bin/lcm-logger"), &path("debian")),
        foreign_logger(&sess, &python::venv().join("bin/lcm-logger"), &path("pypi")),
    ];
    std::thread::sleep(Duration::from_millis(500));
    let q0 = r.q0.map(|q| format!("--q0={}", common::csv(q)));
    let mut dargs = vec![
        "driver",
        "sim",
        "--robot",
        r.name,
        "--run-s",
        RUN_S,
        "--duration-s",
        "60",
    ];
    if let Some(q) = &q0 {
        dargs.push(q);
    }
    let driver = sess.spawn("driver", &dargs);
    let controller = sess.spawn(
        "controller",
        &["controller", r.law, "--robot", r.name, "--duration-s", "60"],
    );
    let brain = sess.spawn(
        "brain",
        &[
            "brain",
            "--robot",
            r.name,
            "--scenario",
            r.scenario,
            "--duration-s",
            "60",
        ],
    );
    sess.wait(vec![driver]);
    std::thread::sleep(Duration::from_millis(100));
    for c in [controller, brain] {
        stop(c, &sess.dir);
    }
    std::thread::sleep(Duration::from_millis(200));
    for l in loggers {
        stop(l, &sess.dir);
    }
    // spine's log played by Debian's lcm-logplayer, re-recorded by Debian's lcm-logger
    let relog = path("logplayer");
    let relogger = foreign_logger(&sess, Path::new("/usr/bin/lcm-logger"), &relog);
    std::thread::sleep(Duration::from_millis(500));
    let st = sess
        .ns
        .command("/usr/bin/lcm-logplayer")
        .arg(&spine_log)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .status()
        .expect("run /usr/bin/lcm-logplayer");
    assert!(st.success(), "lcm-logplayer: {st}");
    std::thread::sleep(Duration::from_millis(300));
    stop(relogger, &sess.dir);
    let mut logs: Vec<(&'static str, PathBuf)> = LOGGERS.iter().map(|n| (*n, path(n))).collect();
    logs.push(("logplayer", relog));
    (sess, logs)
}

fn replay(r: &Robot, log: &Path) -> OfflineReport {
    let gains =
        std::fs::read_to_string(root().join(format!("config/robots/{}/gains.toml", r.name)))
            .expect("gains");
    let mut make = || {
        spine_controllers::build_law(r.name, r.law, &gains)
            .map(|law| spine::node::control_core::ControllerCore::new(law, false))
            .map_err(anyhow::Error::from)
    };
    offline_replay_cores(log, &Channels::for_robot(r.name), &mut make, 0.0, None)
        .expect("offline replay")
}

/// Every command whose inputs are in the log reproduces exactly, and at least
/// `min_compared_pct` % of them are compared.
fn assert_reproduced(what: &str, rep: &OfflineReport, dir: &Path, min_compared_pct: u64) {
    let ctx = || format!("{what}: {rep:?}\n{}", common::stack::logs(dir));
    assert!(rep.damage.is_empty(), "{}", ctx());
    assert!(rep.logged_commands > 500, "a 1.5 s run at 1 kHz: {}", ctx());
    assert!(rep.first_divergence.is_none(), "{}", ctx());
    assert_eq!(rep.not_reproduced, 0, "{}", ctx());
    assert!(rep.max_abs_diff.iter().all(|d| *d == 0.0), "{}", ctx());
    assert_eq!(
        rep.compared + rep.input_not_in_log(),
        rep.logged_commands,
        "each command is compared or lacks an input: {}",
        ctx()
    );
    assert!(
        rep.compared * 100 >= rep.logged_commands * min_compared_pct,
        "{}",
        ctx()
    );
}

/// A copy of `log` with 5 % of its setpoints dropped: the commands that used them are
/// "input not in log", every other one reproduces.
fn assert_lossy_logger(r: &Robot, log: &Path, dir: &Path) {
    let lossy = dir.join("lossy.lcmlog");
    let o = Command::new(common::spine_bin())
        .args(["log", "filter"])
        .arg(log)
        .arg(&lossy)
        .args(["--drop-fraction", "0.05", "--drop-channels", ".*/SETPOINT"])
        .output()
        .expect("spine log filter");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && text.contains("events dropped"),
        "{text}"
    );
    let full = replay(r, log);
    let rep = replay(r, &lossy);
    assert_reproduced("lossy", &rep, dir, 85);
    assert!(
        rep.setpoints * 100 < full.setpoints * 97 && rep.setpoints * 100 > full.setpoints * 93,
        "about 5 % of {} setpoints dropped: {} left",
        full.setpoints,
        rep.setpoints
    );
    assert!(
        rep.setpoint_not_in_log > full.setpoint_not_in_log,
        "commands lost their setpoint: {rep:?}"
    );
    assert_eq!(
        rep.compared + rep.setpoint_not_in_log + rep.state_not_in_log,
        rep.logged_commands
    );
    // the CLI says so, and exits 0: a lost input is not a divergence
    let mut cmd = Command::new(common::spine_bin());
    cmd.current_dir(root())
        .args(["replay", "--offline"])
        .arg(&lossy)
        .args(["--robot", r.name, "--law", r.law]);
    let o = cmd.output().expect("spine replay");
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{text}");
    let want = format!(
        "input not in log: {} command(s) (joint state {}, setpoint {})",
        rep.input_not_in_log(),
        rep.state_not_in_log,
        rep.setpoint_not_in_log
    );
    assert!(text.contains(&want), "{want:?} in:\n{text}");
    assert!(text.contains("reproduced within tolerance 0e0"), "{text}");
}

fn runs(n: usize) {
    python::ensure_venv().expect("PyPI lcm for its lcm-logger");
    // real-time stacks, one after another: not beside another file's
    let _g = common::stack_lock();
    let mut totals: Vec<String> = Vec::new();
    for r in &ROBOTS {
        let mut compared = [0u64; 4];
        let mut missing = [0u64; 4];
        for k in 0..n {
            let (sess, logs) = record(r);
            for (i, (name, log)) in logs.iter().enumerate() {
                let rep = replay(r, log);
                // What a logger loses is counted ("input not in log"), never a
                // divergence; the floor only keeps the comparison substantial. spine's
                // logger loses little on one host. A foreign one loses what its socket
                // buffer (~50 ms of this bus) overflows with while it is not scheduled:
                // Debian's lcm-logger once lost 134 inputs of 1267 commands on a
                // saturated 2-core host, and the lcm-logplayer → lcm-logger round trip
                // up to 4 % on a quiet one.
                let what = format!("{} run {k}, {name}", r.name);
                let min_pct = if *name == "spine" { 90 } else { 50 };
                assert_reproduced(&what, &rep, &sess.dir, min_pct);
                compared[i] += rep.compared;
                missing[i] += rep.input_not_in_log();
            }
            if k == 0 {
                assert_lossy_logger(r, &logs[0].1, &sess.dir);
            }
            let _ = std::fs::remove_dir_all(&sess.dir);
        }
        for (i, name) in LOGGERS.iter().chain(["logplayer"].iter()).enumerate() {
            totals.push(format!(
                "{} {}: {n} runs reproduced, {} commands compared (diff 0), {} with an input not in the log",
                r.name, name, compared[i], missing[i]
            ));
        }
    }
    eprintln!("{}", totals.join("\n"));
}

#[test]
fn replay_from_any_logger() {
    runs(SUITE_RUNS);
}

#[test]
#[ignore = "20 runs per robot (about 6 min): cargo test --test it replay_loggers:: -- --ignored"]
fn replay_from_any_logger_20_runs() {
    runs(FULL_RUNS);
}

/// `tests/fixtures/arm2-late-logger.lcmlog` (made by `scripts/fixtures/late-logger.sh`):
/// a real arm2 run whose log begins at the first motor command, as when a logger joins
/// between the first answered state and its command. Replay used to compare none of its
/// 300 commands ("no command … could be compared"): it waited for the state the first
/// logged command answers. Now that command counts as "input not in log", as do those
/// whose setpoint the brain sent before the logger joined, and the rest reproduce.
#[test]
fn a_log_from_a_late_logger_reproduces_and_names_what_it_lacks() {
    let fixture = root().join("tests/fixtures/arm2-late-logger.lcmlog");
    let r = &ROBOTS[0];
    let rep = replay(r, &fixture);
    assert!(rep.state_not_in_log >= 1, "{rep:?}");
    assert!(rep.compared >= 200, "{rep:?}");
    assert_eq!(rep.compared + rep.input_not_in_log(), rep.logged_commands);
    assert!(
        rep.first_divergence.is_none() && rep.not_reproduced == 0,
        "{rep:?}"
    );
    let o = Command::new(common::spine_bin())
        .current_dir(root())
        .args(["replay", "--offline"])
        .arg(&fixture)
        .args(["--robot", r.name, "--law", r.law])
        .output()
        .expect("spine replay");
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{text}");
    assert!(
        text.contains(&format!("{} compared", rep.compared))
            && text.contains("input not in log: ")
            && text.contains("reproduced within tolerance 0e0"),
        "{text}"
    );
}
