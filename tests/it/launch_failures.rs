//! `spine launch` says what went wrong (issue 15, scope 2): a process that exits at start
//! shows the last lines of its log, is given up on after five quick exits, and makes the
//! launch exit non-zero; the same for a process on a deputy's host, whose output comes
//! with the deputy's report; and a deputy that ran a process for one launch starts it
//! again for the next, also after a sheriff that was killed mid-run. Each test runs in a
//! private network namespace it creates (the three-host relaunch is in tests/it/stack.rs).

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use common::cli::{run, Ran};
use common::netns::NetNs;
use common::spine_bin;
use common::stack::{interrupt, root};

fn tmpdir() -> PathBuf {
    tempfile::tempdir().expect("tempdir").keep()
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf8 path")
}

/// `spine deputy --host HOST --log-dir DIR/HOST-logs` inside `ns`, its own output in
/// DIR/deputy-HOST.log.
fn deputy(ns: &NetNs, dir: &Path, host: &str) -> Child {
    let log = std::fs::File::create(dir.join(format!("deputy-{host}.log"))).expect("log");
    let err = log.try_clone().expect("clone");
    let logs = dir.join(format!("{host}-logs"));
    ns.command(spine_bin())
        .args(["deputy", "--host", host, "--log-dir", s(&logs)])
        .args(["--stop-timeout-s", "0.5"])
        .current_dir(root())
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(err)
        .spawn()
        .expect("spawn deputy")
}

/// Stops a deputy with SIGINT and returns what it said.
fn stop_deputy(mut d: Child, dir: &Path, host: &str) -> String {
    interrupt(&d);
    let st = d.wait().expect("wait deputy");
    let text = std::fs::read_to_string(dir.join(format!("deputy-{host}.log"))).unwrap_or_default();
    assert!(st.success(), "deputy {host} ({st}):\n{text}");
    text
}

fn launch(ns: &NetNs, file: &Path, run_folder: &Path) -> Ran {
    run(
        ns.command(spine_bin()),
        &[
            "launch",
            s(file),
            "--no-summary",
            "--run-folder",
            s(run_folder),
        ],
    )
}

#[test]
fn a_process_that_fails_at_start_shows_its_log_is_given_up_on_and_fails_the_launch() {
    let ns = NetNs::new("lfail");
    let d = tmpdir();
    let file = d.join("bad.toml");
    std::fs::write(
        &file,
        "name = \"bad\"\nduration_s = 30.0\nstop_timeout_s = 0.2\n\n\
         [[process]]\nname = \"typo\"\nargs = [\"drivr\", \"sim\"]\nrespawn = true\n\n\
         [[process]]\nname = \"driver\"\nargs = [\"driver\", \"sim\", \"--robot\", \"balancr\"]\n\n\
         [[process]]\nname = \"oneshot\"\nargs = [\"lqr\", \"--model\", \"balancer-paper\"]\n",
    )
    .expect("launch file");
    let t = Instant::now();
    let r = launch(&ns, &file, &d.join("run"));
    let took = t.elapsed();
    eprintln!("{}\n{}", r.stdout, r.stderr);
    r.fails_with(
        1,
        &[
            "typo exited (exit status: 1)",
            "last lines of",
            "typo.log:",
            "| error: unrecognized subcommand 'drivr'",
            "driver exited (exit status: 1)",
            "| spine: error: unknown robot \"balancr\"",
            "typo ended within 1 s of starting 5 times in a row; it is not restarted again",
            "no process runs or will be restarted: ending the run",
            "typo given up on after 5 quick exits; last: exit status: 1",
            "driver ended in failure (exit status: 1)",
            "2 of 3 processes never ran or ended in failure: typo, driver",
        ],
    );
    // five starts in all, the log lines shown once, then said to be the same
    assert_eq!(
        r.stderr.matches("respawned typo").count(),
        4,
        "{}",
        r.stderr
    );
    assert_eq!(
        r.stderr.matches("| error: unrecognized subcommand").count(),
        1,
        "{}",
        r.stderr
    );
    assert!(
        r.stderr.contains("the same last lines as above"),
        "{}",
        r.stderr
    );
    // the one-shot process that ended well is no failure, and shows no log
    assert!(
        !r.stderr.contains("oneshot ended in failure"),
        "{}",
        r.stderr
    );
    assert!(!r.stderr.contains("oneshot.log:"), "{}", r.stderr);
    // nothing was left to supervise long before the 30 s were up
    assert!(took < Duration::from_secs(15), "launch took {took:?}");
}

#[test]
fn a_remote_process_that_fails_at_start_is_reported_with_its_output_and_given_up_on() {
    let ns = NetNs::new("rfail");
    let d = tmpdir();
    let dep = deputy(&ns, &d, "h1");
    std::thread::sleep(Duration::from_millis(300));
    let file = d.join("remote.toml");
    std::fs::write(
        &file,
        "name = \"remote\"\nduration_s = 30.0\nstop_timeout_s = 0.2\n\n\
         [[process]]\nname = \"typo\"\nhost = \"h1\"\nargs = [\"drivr\", \"sim\"]\nrespawn = true\n",
    )
    .expect("launch file");
    let t = Instant::now();
    let r = launch(&ns, &file, &d.join("run"));
    let took = t.elapsed();
    let dlog = stop_deputy(dep, &d, "h1");
    eprintln!("{}\n{}\ndeputy:\n{dlog}", r.stdout, r.stderr);
    r.fails_with(
        1,
        &[
            "typo exited on h1 (exit status: 1)",
            "last lines of its output on h1:",
            "| error: unrecognized subcommand 'drivr'",
            "on h1: typo ended within 1 s of starting 5 times in a row",
            "typo on h1: given up on after 5 quick exits",
            "1 of 1 processes never ran or ended in failure: typo",
        ],
    );
    assert!(took < Duration::from_secs(20), "launch took {took:?}");
    assert_eq!(dlog.matches("started typo").count(), 5, "{dlog}");
    assert!(
        dlog.contains("typo ended within 1 s of starting 5 times in a row"),
        "{dlog}"
    );
}

#[test]
fn a_deputy_starts_a_relaunch_s_process_also_after_a_killed_sheriff() {
    let ns = NetNs::new("relaunch");
    let d = tmpdir();
    let dep = deputy(&ns, &d, "h1");
    std::thread::sleep(Duration::from_millis(300));
    let file = d.join("one.toml");
    std::fs::write(
        &file,
        "name = \"one\"\nduration_s = 3.0\nstop_timeout_s = 0.5\n\n\
         [[process]]\nname = \"brain\"\nhost = \"h1\"\n\
         args = [\"brain\", \"--robot\", \"balancer\", \"--scenario\", \"stand\"]\n",
    )
    .expect("launch file");
    let check = |r: &Ran, k: usize| {
        assert_eq!(r.code, Some(0), "launch {k}:\n{}\n{}", r.stdout, r.stderr);
        let stopped = format!("{:<12} stopped by its deputy on h1", "brain");
        for want in ["1/1 processes running", stopped.as_str()] {
            assert!(
                r.stdout.contains(want),
                "launch {k}: {want:?}:\n{}",
                r.stdout
            );
        }
    };
    // the reproduction: the second launch used to get "0/1 processes running"
    check(&launch(&ns, &file, &d.join("run1")), 1);
    check(&launch(&ns, &file, &d.join("run2")), 2);
    // a sheriff killed mid-run leaves its process running under its orders; the next
    // launch's orders stop it and start it anew
    let mut killed = ns
        .command(spine_bin())
        .args(["launch", s(&file), "--no-summary", "--run-folder"])
        .arg(d.join("run3"))
        .current_dir(root())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("launch 3");
    std::thread::sleep(Duration::from_millis(1500));
    killed.kill().expect("SIGKILL the sheriff");
    let _ = killed.wait();
    check(&launch(&ns, &file, &d.join("run4")), 4);
    let dlog = stop_deputy(dep, &d, "h1");
    eprintln!("deputy:\n{dlog}");
    assert_eq!(dlog.matches("orders of a new launch").count(), 4, "{dlog}");
    assert_eq!(dlog.matches("started brain").count(), 4, "{dlog}");
    assert!(
        dlog.contains("brain of the previous launch ended"),
        "{dlog}"
    );
}
