//! Bad input to the real binary (issue 15, scope 3): every error names the thing it is
//! about, in plain words (no Rust `Debug` values), with exit code 1. Files that cannot
//! be read or written are named by their path; unknown robots, laws and channel
//! selections list what there is; a misspelt key in any config file is named with its
//! file, its line and the keys that are valid there; a closed stdout ends a tool quietly
//! with success. Everything runs inside `unshare -n` (no network at all) except the
//! logger, which runs in a private namespace of its own.

use crate::common;

use std::io::{BufRead, BufReader};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::cli::{assert_no_debug, run, run_isolated};
use common::netns::NetNs;
use common::spine_bin;
use common::stack::root;
use spine::eventlog::LogWriter;
use spine::msg::{joint_state_t, Message};

fn tmpdir() -> PathBuf {
    tempfile::tempdir().expect("tempdir").keep()
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf8 path")
}

/// A log of `n` joint states on T/JOINT_STATE and a few on T/OTHER.
fn write_log(path: &Path, n: i64) {
    let mut w = LogWriter::create(path).expect("create log");
    for k in 0..n {
        let js = joint_state_t {
            utime: 1_700_000_000_000_000 + k * 1000,
            seq: k,
            num_joints: 2,
            names: vec!["a".into(), "b".into()],
            position: vec![k as f64 * 1e-3, -0.5],
            velocity: vec![0.0; 2],
            acceleration: vec![0.0; 2],
            effort: vec![0.0; 2],
            status: vec![0; 2],
            ..Default::default()
        };
        let bytes = js.encode().expect("encode");
        w.write_event(js.utime, "T/JOINT_STATE", &bytes)
            .expect("write");
        if k % 100 == 0 {
            w.write_event(js.utime, "T/OTHER", &bytes).expect("write");
        }
    }
    w.into_inner().expect("flush log");
}

/// Where the path cases point for a missing file or folder.
const MISSING: &str = "/nonexistent/spine-test";

/// `MISSING/leaf`.
fn m(leaf: &str) -> String {
    format!("{MISSING}/{leaf}")
}

/// One case of [`file_errors_name_their_path`]: the arguments, and the path the error
/// must name.
fn case(args: &[&str], path: &str) -> (Vec<String>, String) {
    (
        args.iter().map(|a| (*a).to_owned()).collect(),
        path.to_owned(),
    )
}

/// The commands of [`file_errors_name_their_path`], each given a path it cannot use
/// (missing, unwritable, or a file where a folder should be), with that path. The
/// seventh (index 6) writes a figure into a missing folder.
fn path_cases(log: &str, file: &str, launch: &str, lcm_file: &str) -> Vec<(Vec<String>, String)> {
    let plot = [
        "log",
        "plot",
        log,
        "--channel",
        "T/JOINT_STATE",
        "--field",
        "position[0]",
        "-o",
        "/nonexistent/dir/x.png",
    ];
    let offline = [
        "replay",
        "--offline",
        "--robot",
        "arm2",
        "--law",
        "npd_plus",
        "--gains",
        &m("gains.toml"),
        log,
    ];
    let serial = [
        "driver",
        "serial",
        "--robot",
        "balancer",
        "--hw",
        &m("hw.toml"),
        "--port",
        "/dev/null",
    ];
    let keys = [
        "driver",
        "sim",
        "--robot",
        "arm3",
        "--keys",
        &m("k.key"),
        "--policy",
        &m("policy.toml"),
    ];
    let gains = [
        "controller",
        "pd",
        "--robot",
        "arm3",
        "--gains",
        &m("g.toml"),
    ];
    vec![
        case(&["experiment", "all", "--out", "/proc/foo"], "/proc/foo"),
        case(&["experiment", "seed000", "--out", file], file),
        case(&["log", "info", &m("x.lcmlog")], &m("x.lcmlog")),
        case(&["log", "info", log, "--types", &m("t.lcm")], &m("t.lcm")),
        case(
            &["log", "dump", log, "-o", &m("out.jsonl")],
            &m("out.jsonl"),
        ),
        case(&["log", "filter", log, &m("out.lcmlog")], &m("out.lcmlog")),
        case(&plot, "/nonexistent/dir/x.png"),
        case(&["replay", &m("x.lcmlog")], &m("x.lcmlog")),
        case(&offline, &m("gains.toml")),
        case(&["lqr", "--matrices", &m("m.toml")], &m("m.toml")),
        case(&["launch", &m("l.toml")], &m("l.toml")),
        case(&["launch", launch, "--run-folder", file], file),
        case(
            &["keys", "generate", "--role", "x", "--out", &m("k.key")],
            &m("k.key"),
        ),
        case(&["keys", "fingerprint", &m("k.key")], &m("k.key")),
        case(&["lcm-gen", "--fingerprints", &m("a.lcm")], &m("a.lcm")),
        case(&["lcm-gen", "--rust", "-o", "/proc/x", lcm_file], "/proc/x"),
        case(
            &["driver", "sim", "--robot", "balancer", "--config", MISSING],
            &m("plant.toml"),
        ),
        case(&serial, &m("hw.toml")),
        case(
            &[
                "driver",
                "linux",
                "--robot",
                "arm2",
                "--config",
                &m("hw.toml"),
            ],
            &m("hw.toml"),
        ),
        case(&keys, &m("policy.toml")),
        case(&gains, &m("g.toml")),
        case(
            &[
                "board-emulator",
                "--pty",
                "--robot",
                "balancer",
                "--hw",
                &m("hw.toml"),
            ],
            &m("hw.toml"),
        ),
        case(&["bench", "table", "--input", &m("r.jsonl")], &m("r.jsonl")),
        case(
            &["deputy", "--host", "h1", "--log-dir", "/proc/spine-logs"],
            "/proc/spine-logs",
        ),
    ]
}

#[test]
fn file_errors_name_their_path() {
    let d = tmpdir();
    let log = d.join("run.lcmlog");
    write_log(&log, 50);
    let file = d.join("a-file");
    std::fs::write(&file, "not a folder").expect("file");
    let launch = d.join("one.toml");
    std::fs::write(
        &launch,
        "name = \"one\"\n[[process]]\nname = \"a\"\nargs = [\"lqr\", \"--model\", \"balancer-paper\"]\n",
    )
    .expect("launch file");
    let lcm_file = root().join("lcmtypes/estop_t.lcm");
    let cases = path_cases(s(&log), s(&file), s(&launch), s(&lcm_file));
    for (args, path) in &cases {
        run_isolated(args).fails_with(1, &[path.as_str()]);
    }
    // an existing file where a folder should be is said as such
    run_isolated(&["experiment", "seed000", "--out", s(&file)])
        .fails_with(1, &["exists and is not a folder"]);
    // nothing of an unwritable figure, nor a Debug value of plotters' errors
    let r = run_isolated(&cases[6].0);
    assert!(
        r.stderr.contains("No such file or directory"),
        "{}",
        r.stderr
    );
}

#[test]
fn unknown_robots_laws_and_experiments_list_what_there_is() {
    let robots = "the robots are: arm2, arm3, balancer";
    for args in [
        &["driver", "sim", "--robot", "balancr"][..],
        &[
            "driver",
            "serial",
            "--robot",
            "balancr",
            "--port",
            "/dev/null",
        ],
        &["board-emulator", "--pty", "--robot", "balancr"],
        &["controller", "lqr", "--robot", "balancr"],
    ] {
        run_isolated(args).fails_with(1, &["unknown robot \"balancr\"", robots]);
    }
    let r = run_isolated(&["controller", "lqr_derivd", "--robot", "balancer"]);
    r.fails_with(
        1,
        &[
            "config/robots/balancer/gains.toml",
            "no table [lqr_derivd]",
            "its laws are: lqr_derived, lqr_gentle, lqr_paper, lqr_tuned",
        ],
    );
    run_isolated(&["experiment", "seed009"]).fails_with(
        1,
        &[
            "unknown experiment \"seed009\"",
            "seed000, seed001, seed002 or all",
        ],
    );
}

/// One table of a config file: its header's line (0 = the root) and the first key in it.
struct Table {
    header_line: usize,
    first_key: Option<String>,
}

/// The root and every distinct table header of a TOML file, with the first key of each.
fn tables(text: &str) -> Vec<Table> {
    let lines: Vec<&str> = text.lines().collect();
    let key_of = |l: &str| -> Option<String> {
        let l = l.trim();
        let (k, _) = l.split_once('=')?;
        let k = k.trim();
        (!k.is_empty() && !k.starts_with('#') && !k.starts_with('[')).then(|| k.to_owned())
    };
    let first_key = |from: usize| {
        lines[from..]
            .iter()
            .take_while(|l| !l.trim_start().starts_with("[") || l.contains('='))
            .find_map(|l| key_of(l))
    };
    let mut out = vec![Table {
        header_line: 0,
        first_key: first_key(0),
    }];
    let mut seen = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        let t = l.trim_start();
        let is_header = t
            .trim_start_matches('[')
            .starts_with(|c: char| c.is_ascii_alphabetic());
        if t.starts_with('[') && is_header {
            let header = t.split('#').next().unwrap_or("").trim().to_owned();
            if !seen.contains(&header) {
                seen.push(header);
                out.push(Table {
                    header_line: i + 1,
                    first_key: first_key(i + 1),
                });
            }
        }
    }
    out
}

/// `text` with `bogus_key = 1` inserted after line `after` (0: at the top).
fn with_bogus_key(text: &str, after: usize) -> String {
    let mut lines: Vec<&str> = text.lines().collect();
    lines.insert(after, "bogus_key = 1");
    lines.join("\n") + "\n"
}

/// Whether an unknown-key error lists `key` among the valid ones: serde's toml errors
/// as "expected one of `a`, `b`", the hand-read files' as "takes: a, b".
fn lists_valid_key(stderr: &str, key: &str) -> bool {
    let serde_list = stderr
        .split_once("expected ")
        .is_some_and(|(_, l)| l.contains(&format!("`{key}`")));
    let own_list = stderr
        .split_once(" takes: ")
        .is_some_and(|(_, l)| l.split(", ").any(|k| k.trim() == key));
    serde_list || own_list
}

/// Puts a bogus key into each table of `original` in turn, writes it to `target`, runs
/// `spine ARGS` and checks that the error names the file, the line, the key and a valid
/// key. Returns how many tables were checked.
fn check_every_table(original: &Path, target: &Path, args: &[String]) -> usize {
    let text = std::fs::read_to_string(original).expect("config file");
    let mut n = 0;
    for t in tables(&text) {
        std::fs::write(target, with_bogus_key(&text, t.header_line)).expect("write config");
        let line = format!("line {}", t.header_line + 1);
        let r = run_isolated(args);
        r.fails_with(1, &[s(target), line.as_str(), "bogus_key"]);
        if let Some(k) = &t.first_key {
            assert!(
                lists_valid_key(&r.stderr, k),
                "{}: the valid keys (with {k}) are not listed:\n{}",
                r.what,
                r.stderr
            );
        }
        n += 1;
    }
    std::fs::copy(original, target).expect("restore");
    n
}

/// `args` as owned strings.
fn own(a: &[&str]) -> Vec<String> {
    a.iter().map(|x| (*x).to_owned()).collect()
}

/// A robot's plant.toml, safety.toml (and the drivers crate's starting safety config)
/// and gains.toml, copied into `d/ROBOT`, each table given a bogus key in turn: the
/// tables checked per file.
fn check_robot_configs(d: &Path, robot: &str) -> Vec<usize> {
    let mut checked = Vec::new();
    let cfg = d.join(robot);
    std::fs::create_dir_all(&cfg).expect("dir");
    let src = root().join("config/robots").join(robot);
    for f in ["plant.toml", "safety.toml", "gains.toml"] {
        std::fs::copy(src.join(f), cfg.join(f)).expect("copy config");
    }
    let drive = own(&["driver", "sim", "--robot", robot, "--config", s(&cfg)]);
    checked.push(check_every_table(
        &src.join("plant.toml"),
        &cfg.join("plant.toml"),
        &drive,
    ));
    checked.push(check_every_table(
        &src.join("safety.toml"),
        &cfg.join("safety.toml"),
        &drive,
    ));
    // the drivers crate's starting safety configs are safety.toml files too
    let start = root().join("drivers/configs").join(format!("{robot}.toml"));
    checked.push(check_every_table(&start, &cfg.join("safety.toml"), &drive));
    std::fs::copy(src.join("safety.toml"), cfg.join("safety.toml")).expect("restore");
    checked.push(check_every_gain_table(
        &src.join("gains.toml"),
        &cfg.join("gains.toml"),
        robot,
    ));
    checked
}

/// Each table of the gains file `original` (and the keys outside any table) given a
/// bogus key in turn, in `gains`, checked by building that law: how many tables.
fn check_every_gain_table(original: &Path, gains: &Path, robot: &str) -> usize {
    let text = std::fs::read_to_string(original).expect("gains");
    for t in tables(&text) {
        let law = if t.header_line == 0 {
            "any".to_owned()
        } else {
            let h = text.lines().nth(t.header_line - 1).expect("header");
            h.trim()
                .trim_start_matches('[')
                .split(']')
                .next()
                .expect("name")
                .to_owned()
        };
        std::fs::write(gains, with_bogus_key(&text, t.header_line)).expect("write");
        let line = format!("line {}", t.header_line + 1);
        let r = run_isolated(&["controller", &law, "--robot", robot, "--gains", s(gains)]);
        r.fails_with(1, &[s(gains), line.as_str(), "bogus_key"]);
        if t.header_line == 0 {
            assert!(r.stderr.contains("outside any [table]"), "{}", r.stderr);
        } else {
            let k = t.first_key.as_deref().expect("a key");
            assert!(
                lists_valid_key(&r.stderr, k),
                "{}: {k} not listed:\n{}",
                r.what,
                r.stderr
            );
        }
    }
    tables(&text).len()
}

/// The hardware descriptions and the launch files, each table given a bogus key in turn
/// (in `d`): the tables checked per file.
fn check_hardware_and_launch_files(d: &Path) -> Vec<usize> {
    let mut checked = Vec::new();
    // hardware descriptions
    let hw = d.join("hw.toml");
    let serial = root().join("config/hardware/balancer-serial.toml");
    checked.push(check_every_table(
        &serial,
        &hw,
        &own(&[
            "driver",
            "serial",
            "--robot",
            "balancer",
            "--hw",
            s(&hw),
            "--port",
            "/dev/null",
        ]),
    ));
    let linux = root().join("config/hardware/arm2-linux.toml");
    checked.push(check_every_table(
        &linux,
        &hw,
        &own(&["driver", "linux", "--robot", "arm2", "--config", s(&hw)]),
    ));
    // launch files
    let lf = d.join("launch.toml");
    for f in [
        "launch/balancer.toml",
        "launch/balancer-signed.toml",
        "tests/launch/multihost.toml",
        "tests/launch/kill-in-turn.toml",
    ] {
        let run_folder = d.join("run");
        checked.push(check_every_table(
            &root().join(f),
            &lf,
            &own(&["launch", s(&lf), "--run-folder", s(&run_folder)]),
        ));
        assert!(!run_folder.exists(), "a bad launch file started a run");
    }
    checked
}

/// The access policy and a key file, each table given a bogus key in turn (in `d`): the
/// tables checked per file.
fn check_policy_and_key_files(d: &Path) -> Vec<usize> {
    let mut checked = Vec::new();
    // the access policy (checked before the keys are read)
    let key = d.join("controller.key");
    let st = Command::new(spine_bin())
        .args(["keys", "generate", "--role", "controller", "--out", s(&key)])
        .stdout(Stdio::null())
        .status()
        .expect("keys generate");
    assert!(st.success());
    let policy = d.join("policy.toml");
    checked.push(check_every_table(
        &root().join("config/auth/policy.toml"),
        &policy,
        &own(&[
            "driver",
            "sim",
            "--robot",
            "arm3",
            "--keys",
            s(&key),
            "--policy",
            s(&policy),
        ]),
    ));
    // a key file (kept at mode 0600, as key files must be)
    let copy = d.join("key-copy");
    std::fs::copy(&key, &copy).expect("copy key");
    let bad_key = d.join("bad.key");
    std::fs::copy(&key, &bad_key).expect("copy key");
    std::fs::set_permissions(&bad_key, std::fs::Permissions::from_mode(0o600)).expect("chmod");
    checked.push(check_every_table(
        &copy,
        &bad_key,
        &own(&["keys", "fingerprint", s(&bad_key)]),
    ));
    checked
}

#[test]
fn every_config_file_rejects_an_unknown_key_with_file_line_and_valid_keys() {
    let d = tmpdir();
    let mut checked = Vec::new();
    for robot in ["arm3", "arm2", "balancer"] {
        checked.extend(check_robot_configs(&d, robot));
    }
    checked.extend(check_hardware_and_launch_files(&d));
    checked.extend(check_policy_and_key_files(&d));
    // lqr's matrices file (hand-read, like gains.toml)
    let m = d.join("m.toml");
    std::fs::write(
        &m,
        "a = [[0.0, 1.0], [3.0, -0.5]]\nb = [[0.0], [1.0]]\nq = [1.0, 1.0]\nr = 1.0\ndtt = 0.01\n",
    )
    .expect("matrices");
    run_isolated(&["lqr", "--matrices", s(&m)]).fails_with(
        1,
        &[
            s(&m),
            "dtt (line 5): unknown key",
            "did you mean dt?",
            "a, b, q, r, c, dt, discrete",
        ],
    );
    eprintln!("tables checked per file: {checked:?}");
    // every file has its root and at least one table checked (policy: [[source]], [[allow]])
    assert!(checked.iter().all(|n| *n >= 1), "{checked:?}");
    assert!(checked.iter().sum::<usize>() >= 40, "{checked:?}");
}

#[test]
fn a_misspelt_gain_is_named_with_the_key_meant() {
    let d = tmpdir();
    let src = root().join("config/robots/balancer/gains.toml");
    let text = std::fs::read_to_string(&src).expect("gains");
    let gains = d.join("gains.toml");
    // `heading_kp = ` in [lqr_derived]: a capital letter used to be silently ignored
    let bad = text.replacen("heading_kp = ", "heading_kP = ", 1);
    let line = bad
        .lines()
        .position(|l| l.starts_with("heading_kP"))
        .expect("the key")
        + 1;
    std::fs::write(&gains, bad).expect("write");
    let table = text
        .lines()
        .take(line)
        .filter(|l| l.starts_with('['))
        .last()
        .expect("table");
    let law = table
        .split(']')
        .next()
        .expect("header")
        .trim_start_matches('[');
    let at = format!("{law}.heading_kP (line {line}): unknown key (did you mean heading_kp?)");
    run_isolated(&[
        "controller",
        law,
        "--robot",
        "balancer",
        "--gains",
        s(&gains),
    ])
    .fails_with(1, &[s(&gains), &at, "max_accel_mps2"]);
    // alpha only belongs to npd_plus
    let arm2 = d.join("arm2.toml");
    std::fs::write(
        &arm2,
        "[pd_plus]\nkp = [100.0, 50.0]\nkd = [10.0, 5.0]\nalpha = 0.5\n",
    )
    .expect("write");
    run_isolated(&[
        "controller",
        "pd_plus",
        "--robot",
        "arm2",
        "--gains",
        s(&arm2),
    ])
    .fails_with(1, &["pd_plus.alpha (line 4): unknown key", "law, kp, kd"]);
}

#[test]
fn a_selection_that_keeps_no_channel_says_so_and_lists_the_channels() {
    let d = tmpdir();
    let log = d.join("run.lcmlog");
    write_log(&log, 300);
    let listed = "its channels are: T/JOINT_STATE, T/OTHER";
    run_isolated(&["log", "dump", s(&log), "--channel", "NOPE/.*"])
        .fails_with(1, &[s(&log), "--channels \"NOPE/.*\"", listed]);
    run_isolated(&[
        "log",
        "dump",
        s(&log),
        "--channels",
        "NOPE/.*",
        "--format",
        "csv",
    ])
    .fails_with(1, &[listed]);
    let out = d.join("out.lcmlog");
    run_isolated(&["log", "filter", s(&log), s(&out), "--channels", "NOPE"])
        .fails_with(1, &[listed]);
    assert!(!out.exists(), "filter left an empty log behind");
    run_isolated(&[
        "log",
        "filter",
        s(&log),
        s(&out),
        "--channels",
        ".*",
        "--invert",
    ])
    .fails_with(1, &["--invert keeps none", listed]);
    run_isolated(&[
        "log",
        "plot",
        s(&log),
        "--channel",
        "T/JOINT",
        "--field",
        "seq",
        "-o",
        s(&d.join("p.png")),
    ])
    .fails_with(1, &["no events on --channel \"T/JOINT\"", listed]);
    // a bad regex names the flag of the tool it was given to, under both of dump's names
    for flag in ["--channel", "--channels"] {
        run_isolated(&["log", "dump", s(&log), flag, "("])
            .fails_with(1, &["--channels \"(\" is not a valid regex"]);
    }
    run_isolated(&["log", "filter", s(&log), s(&out), "--channels", "("])
        .fails_with(1, &["--channels \"(\" is not a valid regex"]);
    // a selection that matches still works, and nothing went to stderr
    let r = run_isolated(&["log", "dump", s(&log), "--channel", "T/OTHER"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert_eq!(r.stdout.lines().count(), 3, "{}", r.stdout);
}

/// Starts `spine ARGS` with its stdout on a pipe, reads one line, closes the pipe and
/// returns how the tool ended and what it said on stderr.
fn read_one_line_then_close(args: &[&str]) -> (std::process::ExitStatus, String, Duration) {
    let mut c = Command::new("unshare")
        .args(["-n", "--"])
        .arg(spine_bin())
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn spine");
    let mut out = BufReader::new(c.stdout.take().expect("stdout"));
    let mut line = String::new();
    out.read_line(&mut line).expect("a first line");
    assert!(!line.is_empty(), "spine {args:?} wrote nothing");
    let t = Instant::now();
    drop(out); // `| head -1`
    let st = c.wait().expect("wait");
    let took = t.elapsed();
    let mut err = String::new();
    std::io::Read::read_to_string(&mut c.stderr.take().expect("stderr"), &mut err).expect("stderr");
    (st, err, took)
}

#[test]
fn a_closed_stdout_ends_a_tool_quietly_with_success() {
    let d = tmpdir();
    let log = d.join("big.lcmlog");
    // far more output than a pipe holds (about 6 MB of JSON): the dump is still
    // writing when its reader goes away
    write_log(&log, 20_000);
    for args in [
        vec!["log", "dump", s(&log)],
        vec![
            "log",
            "dump",
            s(&log),
            "--channels",
            "T/JOINT_STATE",
            "--format",
            "csv",
        ],
    ] {
        let (st, err, took) = read_one_line_then_close(&args);
        assert!(st.success(), "spine {args:?}: {st}\n{err}");
        assert!(err.is_empty(), "spine {args:?} said on stderr:\n{err}");
        assert!(took < Duration::from_secs(10), "it went on for {took:?}");
    }
}

#[test]
fn the_logger_says_when_it_creates_the_folder_of_its_output() {
    let ns = NetNs::new("logdir");
    let d = tmpdir();
    let out = d.join("new/sub/x.lcmlog");
    let mut c = ns.command(spine_bin());
    c.env_remove("LCM_DEFAULT_URL");
    let r = run(c, &["logger", "--out", s(&out), "--duration-s", "0.3"]);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let folder = d.join("new/sub");
    assert!(
        r.stderr
            .contains(&format!("{} does not exist; creating it", folder.display())),
        "{}",
        r.stderr
    );
    assert_no_debug(&r.what, &r.stderr);
    assert!(out.is_file(), "no log at {}", out.display());
    // a log that cannot be written is named
    let r = run(
        ns.command(spine_bin()),
        &["logger", "--out", "/proc/x.lcmlog", "--duration-s", "0.2"],
    );
    r.fails_with(1, &["/proc/x.lcmlog"]);
    // an existing folder is not announced
    let again = run(
        ns.command(spine_bin()),
        &["logger", "--out", s(&out), "--force", "--duration-s", "0.2"],
    );
    assert_eq!(again.code, Some(0), "{}", again.stderr);
    assert!(!again.stderr.contains("does not exist"), "{}", again.stderr);
}
