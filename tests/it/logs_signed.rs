//! The offline log tools on a signed stack's log: `spine.signed_t` envelopes on
//! `<ROBOT>/MOTOR_COMMAND` and `<ROBOT>/SETPOINT` (SECURITY.md). The log is built
//! in-process: an arm2 NPD+ controller core answers offline replay's synthetic run
//! (`common::arm2_run`, the one the library's unit tests of offline replay use), and its
//! commands and the brain's setpoints are signed with freshly generated keys.
//! `Run::from_log`, offline replay and `spine log dump` must see the wrapped messages with
//! exact values, the envelope's metadata marked unverified, and corrupt envelopes
//! (payload_len wrong, truncated) must be counted or reported, never panic. No network:
//! nothing here touches the bus.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::arm2_run::{self, arm2_law, setpoint, Item, ROBOT};
use common::spine_bin;
use spine::analysis::Run;
use spine::auth::{signed_t, Key, KeyRing, Signer};
use spine::eventlog::{LogReader, LogWriter};
use spine::msg::{motor_command_t, Channels, Message};
use spine::node::control_core::{ControllerCore, StateOutcome};
use spine::node::offline::offline_replay;

const CONTROLLER_SOURCE: i64 = 1001;
const BRAIN_SOURCE: i64 = 2001;
const FIRST_CMD_SEQ: i64 = 5_000;
const FIRST_SP_SEQ: i64 = 9_000;
/// Log time of the first event, µs since the UNIX epoch.
const T0_US: i64 = 1_700_000_000_000_000;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn gains_path() -> PathBuf {
    root().join("config/robots/arm2/gains.toml")
}

fn signer(role: &str, source_id: i64, first_seq: i64) -> (Signer, String) {
    let key = Key::generate(role, None).expect("key");
    let key_id = key.key_id.clone();
    let mut ring = KeyRing::new();
    ring.add(key).expect("ring");
    let s = Signer::with_first_seq(ring, role, source_id, first_seq).expect("signer");
    (s, key_id)
}

/// One logged event: (log time µs, channel, bytes).
type Event = (i64, String, Vec<u8>);

/// A signed arm2 run as a logger sees it, and the plain commands inside it.
struct SignedRun {
    events: Vec<Event>,
    commands: Vec<motor_command_t>,
    setpoints: usize,
    controller_key: String,
    /// Signing times of the commands, µs.
    command_sign_us: Vec<i64>,
}

/// Offline replay's arm2 run ([`arm2_run::stream`]) of 200 states, the setpoint burst after
/// state 4; the controller core answers in that order. Commands and setpoints are signed; `tamper` changes one command's value[1] before it is signed (what the
/// controller sent differs from what the law computes).
fn signed_run(tamper: Option<usize>) -> SignedRun {
    let ch = Channels::for_robot(ROBOT);
    let (mut ctl, controller_key) = signer("controller", CONTROLLER_SOURCE, FIRST_CMD_SEQ);
    let (mut brain, _) = signer("brain", BRAIN_SOURCE, FIRST_SP_SEQ);
    let mut core = ControllerCore::new(arm2_law(), false);
    let mut run = SignedRun {
        events: Vec::new(),
        commands: Vec::new(),
        setpoints: 0,
        controller_key,
        command_sign_us: Vec::new(),
    };
    let mut t_us = T0_US;
    for item in arm2_run::stream(200, 4) {
        match item {
            Item::State(s) => {
                t_us += 100;
                run.events
                    .push((t_us, ch.joint_state(), s.encode().expect("state")));
                if let StateOutcome::Answered { .. } = core.on_state(&s) {
                    let mut c = core.cmd.clone();
                    c.utime = t_us + 50;
                    c.seq = run.commands.len() as i64;
                    c.source_id = CONTROLLER_SOURCE;
                    if tamper == Some(run.commands.len()) {
                        c.value[1] += 1e-9;
                    }
                    let bytes = ctl
                        .sign_message(&ch.motor_command(), c.utime, &c)
                        .expect("sign command");
                    t_us += 100;
                    run.events.push((t_us, ch.motor_command(), bytes));
                    run.command_sign_us.push(c.utime);
                    run.commands.push(c);
                }
            }
            Item::Setpoint(sp) => {
                core.on_setpoint(sp.clone());
                t_us += 10;
                let bytes = brain
                    .sign_message(&ch.setpoint(), t_us, &sp)
                    .expect("sign setpoint");
                run.events.push((t_us, ch.setpoint(), bytes));
                run.setpoints += 1;
            }
        }
    }
    assert!(run.commands.len() > 150, "the core answered too few states");
    run
}

fn write_log(path: &Path, events: &[Event]) {
    let mut w = LogWriter::create(path).expect("create log");
    for (t, c, d) in events {
        w.write_event(*t, c, d).expect("write event");
    }
    w.into_inner().expect("flush log");
}

fn tmp_log(events: &[Event]) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = dir.path().join("signed.lcmlog");
    write_log(&p, events);
    (dir, p)
}

fn spine(args: &[&str]) -> Output {
    Command::new(spine_bin())
        .args(args)
        .output()
        .expect("run spine")
}

fn text(o: &Output) -> String {
    format!(
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// The numbers of a flat numeric array member in a JSON line, parsed from the text
/// exactly (serde_json's own float parsing is not round-trip exact by default).
fn json_f64s(line: &str, field: &str) -> Vec<f64> {
    let key = format!("\"{field}\":[");
    let start = line
        .find(&key)
        .map(|i| i + key.len())
        .expect("field in the line");
    let end = start + line[start..].find(']').expect("array end");
    line[start..end]
        .split(',')
        .map(|x| x.trim().parse::<f64>().expect("a number"))
        .collect()
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Byte offset of `payload_len` in an encoded envelope with this key id.
fn payload_len_offset(key_id: &str) -> usize {
    // fingerprint, utime, seq, source_id, key_id (u32 length incl. NUL, bytes, NUL),
    // payload_fingerprint
    8 + 3 * 8 + 4 + key_id.len() + 1 + 8
}

/// The run with command `i`'s envelope given payload_len + 1 (reads past the payload),
/// command `j`'s given payload_len − 1 (leaves bytes over), and command `k`'s cut in half.
fn corrupt(run: &SignedRun, i: usize, j: usize, k: usize) -> Vec<Event> {
    let mc = Channels::for_robot(ROBOT).motor_command();
    let off = payload_len_offset(&run.controller_key);
    let mut events = run.events.clone();
    let mut n = 0usize;
    for (_, c, d) in &mut events {
        if *c != mc {
            continue;
        }
        let env = signed_t::decode(d).expect("a valid envelope");
        let len = u32::from_be_bytes(d[off..off + 4].try_into().expect("4 bytes"));
        assert_eq!(len as usize, env.payload.len(), "payload_len offset");
        if n == i {
            d[off..off + 4].copy_from_slice(&(len + 1).to_be_bytes());
        } else if n == j {
            d[off..off + 4].copy_from_slice(&(len - 1).to_be_bytes());
        } else if n == k {
            d.truncate(d.len() / 2);
        }
        n += 1;
    }
    events
}

#[test]
fn run_from_log_reads_signed_commands_exactly() {
    let run = signed_run(None);
    let (_dir, p) = tmp_log(&run.events);
    // the log really holds envelopes, not bare commands
    let mut r = LogReader::open(&p).expect("open");
    let mut envelopes = 0;
    while let Some(ev) = r.next_event().expect("read") {
        if ev.data.get(..8) == Some(&signed_t::FINGERPRINT.to_be_bytes()[..]) {
            envelopes += 1;
        }
    }
    assert_eq!(envelopes, run.commands.len() + run.setpoints);

    let got = Run::from_log(&p, &Channels::for_robot(ROBOT)).expect("from_log");
    assert_eq!(got.undecodable, 0);
    assert_eq!(got.states.len(), 200);
    let cmds: Vec<&motor_command_t> = got.commands.iter().map(|(_, c)| c).collect();
    assert_eq!(
        cmds,
        run.commands.iter().collect::<Vec<_>>(),
        "exact commands"
    );
    assert_eq!(got.command_gaps(), 0);
    // t = 0 at the state the first command answers
    let first = &run.commands[0];
    let t0 = got
        .states
        .iter()
        .find(|s| s.seq == first.state_seq)
        .expect("answered state");
    assert_eq!(t0.t_s, 0.0);
}

#[test]
fn offline_replay_compares_signed_commands_and_setpoints() {
    let ch = Channels::for_robot(ROBOT);
    let run = signed_run(None);
    let (_dir, p) = tmp_log(&run.events);
    let rep = offline_replay(&p, &ch, arm2_law, 0.0).expect("offline replay");
    assert_eq!(rep.logged_commands, run.commands.len() as u64);
    assert_eq!(rep.compared, run.commands.len() as u64);
    assert_eq!(rep.setpoints, run.setpoints as u64);
    assert_eq!(
        (
            rep.undecodable,
            rep.input_not_in_log(),
            rep.commands_not_in_log,
            rep.not_reproduced
        ),
        (0, 0, 0, 0)
    );
    assert_eq!(rep.max_abs_diff, vec![0.0, 0.0]);
    assert!(rep.first_divergence.is_none(), "{:?}", rep.first_divergence);

    // the binary says the same (exit 0)
    let ps = p.to_str().expect("utf8");
    let gains = gains_path();
    let gs = gains.to_str().expect("utf8");
    let args = [
        "replay",
        "--offline",
        ps,
        "--law",
        "npd_plus",
        "--robot",
        ROBOT,
        "--gains",
        gs,
    ];
    let o = spine(&args);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    let want = format!("{} compared", run.commands.len());
    assert!(out.contains(&want), "{}", text(&o));

    // a signed command that differs from the law by 1e-9 is found inside its envelope
    let tampered = signed_run(Some(100));
    let (_dir2, p2) = tmp_log(&tampered.events);
    let rep = offline_replay(&p2, &ch, arm2_law, 0.0).expect("offline replay");
    let d = rep.first_divergence.expect("divergence");
    assert_eq!(
        (d.state_seq, d.joint, d.what.as_str()),
        (tampered.commands[100].state_seq, Some(1), "value")
    );
    assert!(
        (rep.max_abs_diff[1] - 1e-9).abs() < 1e-12,
        "{:?}",
        rep.max_abs_diff
    );
    let o = spine(&[
        "replay",
        "--offline",
        p2.to_str().expect("utf8"),
        "--law",
        "npd_plus",
        "--robot",
        ROBOT,
        "--gains",
        gs,
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
}

/// `spine log info` names the type inside the command channel's envelopes.
fn assert_info_names_the_wrapped_type(log: &str) {
    let o = spine(&["log", "info", log]);
    let info = String::from_utf8_lossy(&o.stdout).into_owned();
    let row = info
        .lines()
        .find(|l| l.starts_with("ARM2/MOTOR_COMMAND "))
        .unwrap_or_else(|| panic!("no command row in:\n{info}"));
    assert!(
        row.ends_with("spine.signed_t(spine.motor_command_t)"),
        "{row}"
    );
}

#[test]
fn log_dump_shows_envelope_and_inner_message() {
    let run = signed_run(None);
    let (_dir, p) = tmp_log(&run.events);
    let ps = p.to_str().expect("utf8");
    assert_info_names_the_wrapped_type(ps);
    let o = spine(&["log", "dump", ps, "--channel", "ARM2/MOTOR_COMMAND"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), run.commands.len());
    for (i, (l, c)) in lines.iter().zip(&run.commands).enumerate() {
        let j: serde_json::Value = serde_json::from_str(l).expect("json line");
        assert_eq!(j["type"], "spine.motor_command_t", "{l}");
        let e = &j["envelope"];
        assert_eq!(e["type"], "spine.signed_t");
        assert_eq!(e["source_id"].as_i64(), Some(CONTROLLER_SOURCE));
        assert_eq!(e["seq"].as_i64(), Some(FIRST_CMD_SEQ + i as i64));
        assert_eq!(e["utime"].as_i64(), Some(run.command_sign_us[i]));
        assert_eq!(e["key_id"].as_str(), Some(run.controller_key.as_str()));
        let fp = format!("{:#018x}", motor_command_t::FINGERPRINT);
        assert_eq!(e["payload_fingerprint"].as_str(), Some(fp.as_str()));
        assert_eq!(e["verified"], serde_json::Value::Bool(false));
        let d = &j["data"];
        assert_eq!(d["seq"].as_i64(), Some(c.seq));
        assert_eq!(d["state_seq"].as_i64(), Some(c.state_seq));
        assert_eq!(d["mode"].as_i64(), Some(i64::from(c.mode)));
        assert_eq!(
            bits(&json_f64s(l, "value")),
            bits(&c.value),
            "value exactly"
        );
        assert!(j.get("hex").is_none());
    }
    // a plain message keeps its old form: no envelope member
    let o = spine(&["log", "dump", ps, "--channel", "ARM2/JOINT_STATE"]);
    let first = String::from_utf8_lossy(&o.stdout)
        .lines()
        .next()
        .map(str::to_owned);
    let j: serde_json::Value = serde_json::from_str(&first.expect("a state line")).expect("json");
    assert_eq!(j["type"], "spine.joint_state_t");
    assert!(j.get("envelope").is_none(), "{j}");

    // CSV: envelope.* columns after type, then the setpoint's fields
    let o = spine(&[
        "log",
        "dump",
        ps,
        "--channel",
        "ARM2/SETPOINT",
        "--format",
        "csv",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    let mut rows = out.lines();
    let header: Vec<&str> = rows.next().expect("header").split(',').collect();
    assert_eq!(
        header[..10],
        [
            "eventnum",
            "recv_utime",
            "channel",
            "type",
            "envelope.source_id",
            "envelope.seq",
            "envelope.utime",
            "envelope.key_id",
            "envelope.payload_fingerprint",
            "envelope.verified"
        ]
    );
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let rows: Vec<Vec<&str>> = rows.map(|r| r.split(',').collect()).collect();
    assert_eq!(rows.len(), run.setpoints);
    for (k, r) in rows.iter().enumerate() {
        let sp = setpoint(k as i64);
        assert_eq!(r[col("type")], "spine.setpoint_t");
        assert_eq!(r[col("envelope.source_id")], BRAIN_SOURCE.to_string());
        assert_eq!(
            r[col("envelope.seq")],
            (FIRST_SP_SEQ + k as i64).to_string()
        );
        assert_eq!(r[col("envelope.verified")], "false");
        let q1: f64 = r[col("q[1]")].parse().expect("q[1]");
        assert_eq!(q1.to_bits(), sp.q[1].to_bits(), "setpoint {k} q[1] exactly");
    }

    // filter copies the envelopes byte for byte
    let out_log = p.with_extension("cmds.lcmlog");
    let os = out_log.to_str().expect("utf8");
    let o = spine(&["log", "filter", ps, os, "--channels", "ARM2/MOTOR_COMMAND"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let mut r = LogReader::open(&out_log).expect("open filtered");
    let want: Vec<&Vec<u8>> = run
        .events
        .iter()
        .filter(|(_, c, _)| c == "ARM2/MOTOR_COMMAND")
        .map(|(_, _, d)| d)
        .collect();
    let mut got = Vec::new();
    while let Some(ev) = r.next_event().expect("read") {
        got.push(ev.data);
    }
    assert_eq!(got.iter().collect::<Vec<_>>(), want);
}

#[test]
fn corrupt_envelopes_are_counted_or_reported_never_a_panic() {
    let run = signed_run(None);
    let (i, j, k) = (3, 10, 20);
    let events = corrupt(&run, i, j, k);
    let (_dir, p) = tmp_log(&events);
    let ch = Channels::for_robot(ROBOT);
    let good: Vec<&motor_command_t> = run
        .commands
        .iter()
        .enumerate()
        .filter(|(n, _)| ![i, j, k].contains(n))
        .map(|(_, c)| c)
        .collect();

    let got = Run::from_log(&p, &ch).expect("from_log");
    assert_eq!(got.undecodable, 3);
    let cmds: Vec<&motor_command_t> = got.commands.iter().map(|(_, c)| c).collect();
    assert_eq!(cmds, good);

    let rep = offline_replay(&p, &ch, arm2_law, 0.0).expect("offline replay");
    assert_eq!(rep.undecodable, 3);
    assert_eq!(rep.logged_commands, good.len() as u64);
    assert_eq!(rep.compared, good.len() as u64);
    assert_eq!(
        rep.commands_not_in_log, 3,
        "the 3 corrupt commands are gaps in the command seq"
    );
    assert!(rep.first_divergence.is_none(), "{:?}", rep.first_divergence);

    let ps = p.to_str().expect("utf8");
    // info still names the wrapped type of the intact envelopes
    assert_info_names_the_wrapped_type(ps);
    // dump: the three are undecodable lines with a reason, the rest decode; exit 0
    // (the log itself is intact), the count on stderr
    let o = spine(&["log", "dump", ps, "--channel", "ARM2/MOTOR_COMMAND"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    let lines: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).expect("json line"))
        .collect();
    assert_eq!(lines.len(), run.commands.len());
    for (n, l) in lines.iter().enumerate() {
        if [i, j, k].contains(&n) {
            assert!(l["type"].is_null(), "{l}");
            assert!(l.get("envelope").is_none(), "{l}");
            let note = l["note"].as_str().unwrap_or_default();
            assert!(note.contains("malformed spine.signed_t envelope"), "{note}");
            assert!(l["hex"].as_str().is_some_and(|h| !h.is_empty()));
        } else {
            assert_eq!(l["type"], "spine.motor_command_t", "{l}");
        }
    }
    assert!(lines[j]["note"]
        .as_str()
        .unwrap_or_default()
        .contains("payload_len"));
    let stderr = String::from_utf8_lossy(&o.stderr);
    let want = format!("3 of {} events undecodable", run.commands.len());
    assert!(stderr.contains(&want), "{}", text(&o));
}
