//! Event logs against the real LCM tools and the stack (issue 6): spine reads
//! `/usr/bin/lcm-logger` files; a `spine logger` file survives `/usr/bin/lcm-logplayer` →
//! `/usr/bin/lcm-logger` byte for byte; damaged logs read up to the damage and say so
//! (also `spine log info`, exit code 2); the logger leaves a clean file on SIGINT/SIGTERM
//! and a file that ends on an event boundary after SIGKILL; offline replay of an arm2
//! NPD+ run reproduces its commands bit for bit; timed replay of a balancer run into a
//! live controller reproduces its commands. Every test that uses UDP multicast runs in
//! a private network namespace it creates itself.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use common::netns::{reexec_in_private_netns, NetNs};
use common::spine_bin;
use common::stack::{spawn, wait_all, Session};
use spine::eventlog::{Damage, LogReader, LogWriter};
use spine::lcm::Lcm;
use spine::msg::{joint_state_t, motor_command_t, setpoint_t, status_t, Channels, Message};

const PROBE: &str = "T/PROBE";

/// (channel, data) of one logged event.
type Event = (String, Vec<u8>);

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn tmpdir() -> PathBuf {
    tempfile::tempdir().expect("tempdir").keep()
}

/// (channel, bytes) of every non-probe event of a log, and its damage.
fn read_log(path: &Path) -> (Vec<(String, Vec<u8>)>, Vec<Damage>) {
    let mut r = LogReader::open(path).expect("open log");
    let mut out = Vec::new();
    while let Some(ev) = r.next_event().expect("read log") {
        if ev.channel != PROBE {
            out.push((ev.channel, ev.data));
        }
    }
    (out, r.damage().to_vec())
}

/// Known messages of several types and sizes (one is fragmented by LCM: > 64 KiB).
fn known_messages() -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for k in 0..120i64 {
        let x = k as f64 * 0.001;
        let js = joint_state_t {
            utime: 1_700_000_000_000_000 + k * 1000,
            seq: k,
            source_id: 42,
            session_id: 7,
            num_joints: 3,
            names: vec!["a".into(), "b".into(), "ünï".into()],
            position: vec![x, -x, f64::MIN_POSITIVE],
            velocity: vec![1.0 / 3.0, f64::MAX, -0.0],
            acceleration: vec![x.sin(), x.cos(), 1e-300],
            effort: vec![0.5, -0.5, 1e300],
            status: vec![0, 8, i32::MIN],
            applied_seq: k - 1,
            applied_source_id: i64::MIN,
        };
        out.push((
            "T/JOINT_STATE".to_owned(),
            js.encode().expect("encode state"),
        ));
        if k % 3 == 0 {
            let sp = setpoint_t {
                utime: k,
                seq: k,
                t_s: x,
                num_joints: 2,
                names: vec!["q1".into(), "q2".into()],
                q: vec![x, 2.0 * x],
                qd: vec![1.0, 2.0],
                qdd: vec![0.0, -1.0],
                target: std::f64::consts::PI,
                ..Default::default()
            };
            out.push(("T/SETPOINT".to_owned(), sp.encode().expect("encode sp")));
        }
        if k % 10 == 0 {
            let st = status_t {
                utime: k,
                seq: k,
                role: "driver".into(),
                name: format!("driver-{k}"),
                mode_name: "active".into(),
                reason: "a reason, with \"quotes\"".into(),
                num_counters: 2,
                counter_names: vec!["x".into(), "y".into()],
                counter_values: vec![i64::MAX, i64::MIN],
                ..Default::default()
            };
            out.push((
                "T/STATUS/driver".to_owned(),
                st.encode().expect("encode st"),
            ));
        }
        if k == 60 {
            let big: Vec<u8> = (0..100_000u32).map(|i| (i * 7 % 251) as u8).collect();
            out.push(("T/BIG".to_owned(), big));
            out.push(("T/RAW".to_owned(), vec![1, 2, 3]));
        }
    }
    out
}

/// Publishes probes until `ready` says the recorder is up (at most 10 s).
fn wait_recording(lcm: &Lcm, ready: impl Fn() -> bool) {
    let t = Instant::now();
    while !ready() {
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "recorder did not start"
        );
        lcm.publish_raw(PROBE, b"probe").expect("publish probe");
        std::thread::sleep(Duration::from_millis(30));
    }
}

fn file_len(p: &Path) -> u64 {
    std::fs::metadata(p).map(|m| m.len()).unwrap_or(0)
}

/// Publishes the messages paced at ~2 kHz (well below what a logger loses).
fn publish_all(lcm: &Lcm, msgs: &[(String, Vec<u8>)]) {
    for (c, d) in msgs {
        lcm.publish_raw(c, d).expect("publish");
        std::thread::sleep(Duration::from_micros(500));
    }
}

fn signal(child: &Child, sig: &str) {
    let st = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(st.success(), "kill {sig}");
}

fn spine(args: &[&str]) -> Output {
    Command::new(spine_bin())
        .args(args)
        .current_dir(root())
        .stdin(Stdio::null())
        .output()
        .expect("run spine")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn spine_reads_a_log_written_by_lcm_logger() {
    if !reexec_in_private_netns(module_path!(), "spine_reads_a_log_written_by_lcm_logger") {
        return;
    }
    let dir = tmpdir();
    let path = dir.join("lcm-logger.lcmlog");
    let mut logger = Command::new("/usr/bin/lcm-logger")
        .args(["-f", "-q", "-c", "T/.*"])
        .arg(&path)
        .stdin(Stdio::null())
        .spawn()
        .expect("spawn /usr/bin/lcm-logger");
    let lcm = Lcm::new(None).expect("lcm");
    wait_recording(&lcm, || file_len(&path) > 0);
    let msgs = known_messages();
    publish_all(&lcm, &msgs);
    std::thread::sleep(Duration::from_millis(300));
    signal(&logger, "-INT");
    let _ = logger.wait();
    let (got, damage) = read_log(&path);
    assert!(
        damage.is_empty(),
        "damage in an lcm-logger file: {damage:?}"
    );
    assert_eq!(
        got.len(),
        msgs.len(),
        "every published message is in the log"
    );
    for (i, (g, m)) in got.iter().zip(&msgs).enumerate() {
        assert_eq!(g, m, "event {i} differs");
    }
    // Event numbers as lcm-logger wrote them. Its times are wall-clock receive times,
    // which lcm-logger does not keep monotonic: one run here had a time going back. They
    // are read as written, and spine replay waits no time for a step back.
    let r = LogReader::open(&path).expect("open");
    let evs: Vec<_> = r.collect::<Result<_, _>>().expect("read");
    for w in evs.windows(2) {
        assert_eq!(
            w[1].eventnum,
            w[0].eventnum + 1,
            "consecutive event numbers"
        );
    }
    let back = evs.windows(2).filter(|w| w[1].utime < w[0].utime).count();
    eprintln!(
        "read {} events ({} bytes) written by /usr/bin/lcm-logger; {back} receive times went back",
        evs.len(),
        file_len(&path)
    );
    // and `spine log info` names the types by fingerprint
    let o = spine(&["log", "info", path.to_str().expect("utf8")]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(0), "{t}");
    for want in [
        "spine.joint_state_t",
        "spine.setpoint_t",
        "spine.status_t",
        "damage:   none",
    ] {
        assert!(t.contains(want), "info lacks {want:?}:\n{t}");
    }
    let line = t
        .lines()
        .find(|l| l.starts_with("T/JOINT_STATE "))
        .expect("joint state line");
    assert!(line.contains(" 120 "), "120 joint states: {line}");
}

#[test]
fn spine_logger_file_round_trips_through_lcm_logplayer_and_lcm_logger() {
    if !reexec_in_private_netns(
        module_path!(),
        "spine_logger_file_round_trips_through_lcm_logplayer_and_lcm_logger",
    ) {
        return;
    }
    let dir = tmpdir();
    let log1 = dir.join("spine.lcmlog");
    let log2 = dir.join("relogged.lcmlog");
    let lcm = Lcm::new(None).expect("lcm");
    // 1. spine logger records known messages; SIGTERM leaves a clean, complete file
    let logger = Command::new(spine_bin())
        .args(["logger", "--channels", "T/.*", "--flush-ms", "20", "--out"])
        .arg(&log1)
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn spine logger");
    wait_recording(&lcm, || file_len(&log1) > 0);
    let msgs = known_messages();
    publish_all(&lcm, &msgs);
    std::thread::sleep(Duration::from_millis(300));
    signal(&logger, "-TERM");
    let out = logger.wait_with_output().expect("logger output");
    assert!(
        out.status.success(),
        "spine logger exits cleanly on SIGTERM: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (spine_events, damage) = read_log(&log1);
    assert!(damage.is_empty(), "SIGTERM left damage: {damage:?}");
    assert_eq!(
        spine_events, msgs,
        "spine logger recorded everything, in order"
    );
    // 2. /usr/bin/lcm-logplayer plays it, /usr/bin/lcm-logger records it again
    let mut relogger = Command::new("/usr/bin/lcm-logger")
        .args(["-f", "-q", "-c", "T/.*"])
        .arg(&log2)
        .stdin(Stdio::null())
        .spawn()
        .expect("spawn /usr/bin/lcm-logger");
    wait_recording(&lcm, || file_len(&log2) > 0);
    let st = Command::new("/usr/bin/lcm-logplayer")
        .arg(&log1)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .status()
        .expect("run /usr/bin/lcm-logplayer");
    assert!(st.success(), "lcm-logplayer failed on spine's log: {st}");
    std::thread::sleep(Duration::from_millis(300));
    signal(&relogger, "-INT");
    let _ = relogger.wait();
    let (relogged, damage) = read_log(&log2);
    assert!(damage.is_empty(), "{damage:?}");
    assert_eq!(
        relogged.len(),
        spine_events.len(),
        "as many events after lcm-logplayer → lcm-logger"
    );
    for (i, (a, b)) in relogged.iter().zip(&spine_events).enumerate() {
        assert_eq!(a.0, b.0, "event {i}: channel");
        assert!(a.1 == b.1, "event {i} on {}: bytes differ", a.0);
    }
    eprintln!(
        "{} events byte-identical through lcm-logplayer → lcm-logger",
        relogged.len()
    );
}

#[test]
fn logger_sigint_gives_a_clean_file_and_sigkill_ends_on_an_event_boundary() {
    if !reexec_in_private_netns(
        module_path!(),
        "logger_sigint_gives_a_clean_file_and_sigkill_ends_on_an_event_boundary",
    ) {
        return;
    }
    let dir = tmpdir();
    let lcm = Lcm::new(None).expect("lcm");
    let msgs = known_messages();
    // SIGINT after the messages: everything, no damage
    let clean = dir.join("sigint.lcmlog");
    let mut logger = Command::new(spine_bin())
        .args(["logger", "--channels", "T/.*", "--out"])
        .arg(&clean)
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn spine logger");
    wait_recording(&lcm, || file_len(&clean) > 0);
    publish_all(&lcm, &msgs);
    std::thread::sleep(Duration::from_millis(200));
    signal(&logger, "-INT");
    let st = logger.wait().expect("wait");
    assert!(st.success(), "SIGINT: clean exit, got {st}");
    let (evs, damage) = read_log(&clean);
    assert!(damage.is_empty(), "SIGINT left damage: {damage:?}");
    assert_eq!(evs, msgs);
    // SIGKILL in the middle of a stream of large-ish events: the file ends on an event
    // boundary (no damage), and what it holds is the start of what was published.
    let killed = dir.join("sigkill.lcmlog");
    let mut logger = Command::new(spine_bin())
        .args(["logger", "--channels", "T/.*", "--flush-ms", "5", "--out"])
        .arg(&killed)
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn spine logger");
    wait_recording(&lcm, || file_len(&killed) > 0);
    // 3000-byte events do not divide the 64 KiB write buffer: a writer that splits
    // events across writes would leave a cut event behind.
    let stream: Vec<(String, Vec<u8>)> = (0..4000u32)
        .map(|i| {
            let mut d = vec![(i % 251) as u8; 3000];
            d[..4].copy_from_slice(&i.to_be_bytes());
            ("T/STREAM".to_owned(), d)
        })
        .collect();
    let mut killed_at = None;
    for (i, (c, d)) in stream.iter().enumerate() {
        lcm.publish_raw(c, d).expect("publish");
        std::thread::sleep(Duration::from_micros(300));
        if i == 1500 {
            logger.kill().expect("SIGKILL the logger");
            killed_at = Some(i);
        }
    }
    let _ = logger.wait();
    let (evs, damage) = read_log(&killed);
    assert!(
        damage.is_empty(),
        "after SIGKILL the file ends on an event boundary; damage: {damage:?}"
    );
    assert!(evs.len() > 100, "only {} events before the kill", evs.len());
    assert!(evs.len() <= killed_at.unwrap_or(0) + 1);
    for (i, e) in evs.iter().enumerate() {
        assert_eq!(*e, stream[i], "event {i} is the {i}-th published");
    }
    eprintln!(
        "SIGKILL after 1501 published: {} complete events, no damage ({} bytes)",
        evs.len(),
        file_len(&killed)
    );
}

/// A log of `n` events written by spine's writer, with each event's start offset.
fn sample_log(n: usize) -> (Vec<u8>, Vec<usize>, Vec<Event>) {
    let msgs: Vec<(String, Vec<u8>)> = known_messages().into_iter().take(n).collect();
    let mut w = LogWriter::new(Vec::new());
    let mut starts = Vec::new();
    for (i, (c, d)) in msgs.iter().enumerate() {
        starts.push(w.bytes_written() as usize);
        w.write_event(1_000_000 + i as i64 * 1000, c, d)
            .expect("write");
    }
    (w.into_inner().expect("bytes"), starts, msgs)
}

#[test]
fn damaged_logs_are_read_up_to_the_damage_and_reported() {
    let dir = tmpdir();
    let (bytes, starts, msgs) = sample_log(40);
    let k = 25;
    // cut inside the header, the channel and the data of event k
    for (what, cut) in [
        ("header", starts[k] + 10),
        ("channel", starts[k] + 30),
        ("data", starts[k + 1] - 3),
    ] {
        let p = dir.join(format!("cut-{what}.lcmlog"));
        std::fs::write(&p, &bytes[..cut]).expect("write");
        let (evs, damage) = read_log(&p);
        assert_eq!(evs, msgs[..k], "cut in the {what}: the events before");
        assert_eq!(
            damage,
            vec![Damage::Truncated {
                offset: starts[k] as u64
            }],
            "cut in the {what}"
        );
        let o = spine(&["log", "info", p.to_str().expect("utf8")]);
        let t = text(&o);
        assert_eq!(
            o.status.code(),
            Some(2),
            "info exit code for a cut log:\n{t}"
        );
        assert!(
            t.contains(&format!(
                "log ends mid-event (event started at byte {})",
                starts[k]
            )),
            "{t}"
        );
        assert!(t.contains(&format!("events:   {k} on")), "{t}");
        // dump still gives every readable event
        let o = spine(&["log", "dump", p.to_str().expect("utf8")]);
        assert_eq!(o.status.code(), Some(2));
        assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), k);
    }
    // garbage inserted between events k and k+1 (with a stray magic in it), and event
    // 30 cut short after 40 bytes with 100 zero bytes and then event 31 following
    let garbage: &[u8] = b"this is not an lcm event \xED\xA1\xDA\x01 nor this";
    let mut g = bytes[..starts[k]].to_vec();
    g.extend_from_slice(garbage);
    g.extend_from_slice(&bytes[starts[k]..starts[30] + 40]);
    g.extend_from_slice(&[0u8; 100]);
    g.extend_from_slice(&bytes[starts[31]..]);
    let p = dir.join("garbage.lcmlog");
    std::fs::write(&p, &g).expect("write");
    let (evs, damage) = read_log(&p);
    let mut want = msgs[..30].to_vec();
    want.extend_from_slice(&msgs[31..]);
    assert_eq!(evs.len(), want.len(), "every intact event is read");
    assert_eq!(evs, want);
    assert_eq!(
        damage,
        vec![
            Damage::Garbage {
                offset: starts[k] as u64,
                skipped: garbage.len() as u64
            },
            Damage::Garbage {
                offset: (starts[30] + garbage.len()) as u64,
                skipped: 140
            }
        ]
    );
    let o = spine(&["log", "info", p.to_str().expect("utf8")]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(2), "{t}");
    assert!(t.contains("bytes of garbage at byte"), "{t}");
    // not a log at all, and no file
    let p = dir.join("noise.lcmlog");
    std::fs::write(&p, vec![0x5Au8; 5000]).expect("write");
    let o = spine(&["log", "info", p.to_str().expect("utf8")]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(2), "{t}");
    assert!(t.contains("events:   0 on 0 channels"), "{t}");
    let o = spine(&["log", "info", "/nonexistent/x.lcmlog"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("opening log /nonexistent/x.lcmlog"));
    // an intact file: exit 0
    let p = dir.join("ok.lcmlog");
    std::fs::write(&p, &bytes).expect("write");
    assert_eq!(
        spine(&["log", "info", p.to_str().expect("utf8")])
            .status
            .code(),
        Some(0)
    );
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

/// `log dump` as JSON lines: every field of the states decodes to the exact value.
fn check_jsonl_dump(ps: &str, msgs: &[Event]) {
    let o = spine(&["log", "dump", ps, "--channel", "T/JOINT_STATE"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    let states: Vec<&Vec<u8>> = msgs
        .iter()
        .filter(|(c, _)| c == "T/JOINT_STATE")
        .map(|(_, d)| d)
        .collect();
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), states.len());
    for (l, d) in lines.iter().zip(&states) {
        let j: serde_json::Value = serde_json::from_str(l).expect("json line");
        let m = joint_state_t::decode(d).expect("decode");
        assert_eq!(j["type"], "spine.joint_state_t");
        let data = &j["data"];
        assert_eq!(data["seq"].as_i64(), Some(m.seq));
        for (field, want) in [
            ("position", &m.position),
            ("velocity", &m.velocity),
            ("acceleration", &m.acceleration),
            ("effort", &m.effort),
        ] {
            let got = json_f64s(l, field);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(want), "{field} exactly");
        }
        assert_eq!(data["names"][2], "ünï");
        assert_eq!(data["status"][2].as_i64(), Some(i64::from(i32::MIN)));
    }
}

/// `log dump` of undecodable events: hex with a note.
fn check_undecodable_dump(ps: &str) {
    let o = spine(&["log", "dump", ps, "--channel", "T/RAW|T/BIG"]);
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    let raw = stdout
        .lines()
        .find(|l| l.contains("T/RAW"))
        .expect("raw line");
    let j: serde_json::Value = serde_json::from_str(raw).expect("json");
    assert_eq!(j["hex"], "010203");
    assert!(j["type"].is_null());
    assert!(j["note"]
        .as_str()
        .is_some_and(|n| n.contains("undecodable")));
}

/// `log dump --format csv` of one channel; a mixed selection is refused with a hint.
fn check_csv_dump(ps: &str, msgs: &[Event]) {
    let o = spine(&[
        "log",
        "dump",
        ps,
        "--channel",
        "T/SETPOINT",
        "--format",
        "csv",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let csv_text = String::from_utf8_lossy(&o.stdout).into_owned();
    let mut rd = csv::Reader::from_reader(csv_text.as_bytes());
    let header = rd.headers().expect("header").clone();
    assert!(header.iter().any(|h| h == "q[1]"), "{header:?}");
    // the logger's receive time and the message's own stamp are two columns, named apart
    assert_eq!(&header[1], "recv_utime", "{header:?}");
    assert_eq!(
        header.iter().filter(|h| *h == "utime").count(),
        1,
        "{header:?}"
    );
    let mut names: Vec<&str> = header.iter().collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(
        names.len(),
        header.len(),
        "duplicate CSV columns: {header:?}"
    );
    let rows: Vec<csv::StringRecord> = rd.records().collect::<Result<_, _>>().expect("rows");
    assert_eq!(
        rows.len(),
        msgs.iter().filter(|(c, _)| c == "T/SETPOINT").count()
    );
    let o = spine(&["log", "dump", ps, "--format", "csv"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("CSV needs one layout"), "{}", text(&o));
}

/// A type of the user's own, given with --types: named by info, decoded by dump.
fn check_user_types(dir: &Path) {
    let types = dir.join("mine.lcm");
    std::fs::write(
        &types,
        "package mine;\nstruct point_t { int64_t utime; double xy[2]; string label; }\n",
    )
    .expect("types");
    let db = spine_lcmgen::TypeDb::from_files(&[&types]).expect("type db");
    let v = spine_lcmgen::dynamic::from_json(
        &db,
        "mine.point_t",
        &serde_json::json!({"utime": 5, "xy": [0.5, -2.0], "label": "p"}),
    )
    .expect("value");
    let bytes = spine_lcmgen::dynamic::encode(&db, "mine.point_t", &v).expect("encode");
    let mine = dir.join("mine.lcmlog");
    let mut w = LogWriter::create(&mine).expect("create");
    w.write_event(1, "MINE/POINT", &bytes).expect("write");
    w.into_inner().expect("flush");
    let ms = mine.to_str().expect("utf8");
    let ts = types.to_str().expect("utf8");
    let t = text(&spine(&["log", "info", ms]));
    assert!(t.contains("unknown (0x"), "{t}");
    let t = text(&spine(&["log", "info", ms, "--types", ts]));
    assert!(t.contains("mine.point_t"), "{t}");
    let o = spine(&["log", "dump", ms, "--types", ts]);
    let j: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&o.stdout).trim()).expect("json");
    assert_eq!(j["type"], "mine.point_t");
    assert_eq!(j["data"]["xy"], serde_json::json!([0.5, -2.0]));
    assert_eq!(j["data"]["label"], "p");
    let o = spine(&["log", "info", ms, "--types", "/nonexistent.lcm"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("/nonexistent.lcm"), "{}", text(&o));
}

/// `log filter`: channels and a time window (events are 1 ms apart).
fn check_filter(dir: &Path, ps: &str, msgs: &[Event]) {
    let out = dir.join("out.lcmlog");
    let o = spine(&[
        "log",
        "filter",
        ps,
        out.to_str().expect("utf8"),
        "--channels",
        "T/JOINT_STATE|T/SETPOINT",
        "--start-s",
        "0.010",
        "--end-s",
        "0.030",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let (got, damage) = read_log(&out);
    assert!(damage.is_empty());
    let want: Vec<(String, Vec<u8>)> = msgs
        .iter()
        .enumerate()
        .filter(|(i, (c, _))| (10..=30).contains(i) && (c == "T/JOINT_STATE" || c == "T/SETPOINT"))
        .map(|(_, m)| m.clone())
        .collect();
    assert_eq!(got, want);
}

/// `log plot`: a PNG, and a clear error for a field that is not there.
fn check_plot(dir: &Path, ps: &str) {
    let png = dir.join("q.png");
    let o = spine(&[
        "log",
        "plot",
        ps,
        "--channel",
        "T/JOINT_STATE",
        "--field",
        "position[0]",
        "--field",
        "velocity[0]",
        "-o",
        png.to_str().expect("utf8"),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let head = std::fs::read(&png).expect("png");
    assert!(head.starts_with(b"\x89PNG"), "a PNG file");
    let o = spine(&[
        "log",
        "plot",
        ps,
        "--channel",
        "T/JOINT_STATE",
        "--field",
        "nope[3]",
        "-o",
        png.to_str().expect("utf8"),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        text(&o).contains("not a numeric field of spine.joint_state_t"),
        "{}",
        text(&o)
    );
}

#[test]
fn log_dump_filter_and_plot() {
    let dir = tmpdir();
    let (bytes, _, msgs) = sample_log(usize::MAX);
    let p = dir.join("in.lcmlog");
    std::fs::write(&p, &bytes).expect("write");
    let ps = p.to_str().expect("utf8");
    check_jsonl_dump(ps, &msgs);
    check_undecodable_dump(ps);
    check_csv_dump(ps, &msgs);
    check_user_types(&dir);
    check_filter(&dir, ps, &msgs);
    check_plot(&dir, ps);
}

// ---- recorded stack runs ----------------------------------------------------------

/// Records logger + driver + controller + brain for `secs`; returns the log path.
fn record(robot: &str, law: &str, scenario: &str, q0: &str, secs: f64, lockstep: bool) -> PathBuf {
    let _g = common::stack_lock();
    let sess = Session::new("logs");
    let logger = sess.logger("60");
    // the driver stops after `secs` of commanded simulated time, whatever the start-up
    // took; the other processes are then stopped cleanly, the logger last
    let q0a = format!("--q0={q0}");
    let run_s = format!("{secs}");
    let mut dargs = vec![
        "driver",
        "sim",
        "--robot",
        robot,
        &q0a,
        "--run-s",
        &run_s,
        "--duration-s",
        "60",
    ];
    if lockstep {
        dargs.push("--lockstep");
    }
    let driver = sess.spawn("driver", &dargs);
    let controller = sess.spawn(
        "controller",
        &["controller", law, "--robot", robot, "--duration-s", "60"],
    );
    let brain = sess.spawn(
        "brain",
        &[
            "brain",
            "--robot",
            robot,
            "--scenario",
            scenario,
            "--duration-s",
            "60",
        ],
    );
    sess.wait(vec![driver]);
    std::thread::sleep(Duration::from_millis(100));
    sess.stop(vec![controller, brain], logger);
    sess.log.clone()
}

fn arm2_log() -> &'static Path {
    static LOG: OnceLock<PathBuf> = OnceLock::new();
    LOG.get_or_init(|| record("arm2", "npd_plus", "sinusoid", "1.0,0.5", 3.0, true))
}

#[test]
fn offline_replay_reproduces_an_arm2_npd_plus_run_bit_for_bit() {
    let log = arm2_log();
    let ls = log.to_str().expect("utf8");
    let gains =
        std::fs::read_to_string(root().join("config/robots/arm2/gains.toml")).expect("gains");
    let law = || spine_controllers::build_law("arm2", "npd_plus", &gains).expect("law");
    let rep = spine::node::offline::offline_replay(log, &Channels::for_robot("arm2"), law, 0.0)
        .expect("offline replay");
    eprintln!(
        "arm2 offline: {} states, {} logged commands, {} compared, max |diff| {:?}, input not in log {}, not reproduced {}",
        rep.states,
        rep.logged_commands,
        rep.compared,
        rep.max_abs_diff,
        rep.input_not_in_log(),
        rep.not_reproduced,
    );
    assert!(rep.damage.is_empty(), "{:?}", rep.damage);
    assert!(rep.logged_commands > 1000, "a 3 s run (3000 at 1 kHz)");
    assert_eq!(
        rep.compared, rep.logged_commands,
        "every logged command compared"
    );
    assert_eq!(rep.not_reproduced, 0);
    assert_eq!(rep.max_abs_diff, vec![0.0, 0.0], "bit for bit");
    assert!(rep.first_divergence.is_none(), "{:?}", rep.first_divergence);
    // the CLI says the same, exit 0
    let o = spine(&[
        "replay",
        "--offline",
        ls,
        "--law",
        "npd_plus",
        "--robot",
        "arm2",
    ]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(0), "{t}");
    assert!(
        t.contains("max |diff| joint 0 (") && t.contains("): 0e0"),
        "{t}"
    );
    assert!(t.contains("reproduced within tolerance 0e0"), "{t}");
    // other gains diverge, and the first divergence is named; exit 2
    let dir = tmpdir();
    let other = dir.join("gains.toml");
    std::fs::write(
        &other,
        gains.replacen("kp = [150.0, 40.0]", "kp = [150.0, 40.5]", 2),
    )
    .expect("write gains");
    let o = spine(&[
        "replay",
        "--offline",
        ls,
        "--law",
        "npd_plus",
        "--robot",
        "arm2",
        "--gains",
        other.to_str().expect("utf8"),
    ]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(2), "{t}");
    assert!(
        t.contains("DIVERGED (tolerance 0e0): first at state seq"),
        "{t}"
    );
    assert!(t.contains("value[1]"), "joint 1's gain changed: {t}");
    // within a generous tolerance the same run passes
    let o = spine(&[
        "replay",
        "--offline",
        ls,
        "--law",
        "npd_plus",
        "--robot",
        "arm2",
        "--gains",
        other.to_str().expect("utf8"),
        "--tolerance",
        "1e3",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    // a wrong robot is an error, not a pass
    let o = spine(&[
        "replay",
        "--offline",
        ls,
        "--law",
        "lqr_derived",
        "--robot",
        "balancer",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
}

#[test]
fn log_info_on_a_recorded_run() {
    let log = arm2_log();
    let o = spine(&["log", "info", log.to_str().expect("utf8")]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(0), "{t}");
    let line = |ch: &str| {
        t.lines()
            .find(|l| l.starts_with(&format!("{ch} ")))
            .unwrap_or_else(|| panic!("no {ch} in\n{t}"))
            .to_owned()
    };
    for (ch, ty) in [
        ("ARM2/JOINT_STATE", "spine.joint_state_t"),
        ("ARM2/MOTOR_COMMAND", "spine.motor_command_t"),
        ("ARM2/SETPOINT", "spine.setpoint_t"),
        ("ARM2/ENCODER", "spine.encoder_t"),
    ] {
        let l = line(ch);
        assert!(l.ends_with(ty), "{l}");
        let rate: f64 = l
            .split_whitespace()
            .nth(2)
            .and_then(|x| x.parse().ok())
            .expect("rate");
        // lock-step: the driver waits for each answer, so below 1 kHz on a busy machine
        assert!((200.0..1100.0).contains(&rate), "{ch} at {rate} Hz");
    }
    eprintln!("{t}");
}

/// (seq of the first joint state after the first setpoint in log order, state_seq of the
/// first command).
fn clock_start(log: &Path) -> (Option<i64>, Option<i64>) {
    let mut r = LogReader::open(log).expect("open");
    let (mut setpoint_seen, mut first_after, mut first_cmd) = (false, None, None);
    while let Some(ev) = r.next_event().expect("read") {
        match ev.channel.as_str() {
            "BALANCER/SETPOINT" => setpoint_seen = true,
            "BALANCER/JOINT_STATE" if setpoint_seen && first_after.is_none() => {
                first_after = Some(joint_state_t::decode(&ev.data).expect("state").seq);
            }
            "BALANCER/MOTOR_COMMAND" if first_cmd.is_none() => {
                first_cmd = Some(motor_command_t::decode(&ev.data).expect("cmd").state_seq);
            }
            _ => {}
        }
    }
    (first_after, first_cmd)
}

#[test]
fn timed_replay_into_a_live_controller_reproduces_a_balancer_run() {
    let secs = 3.0;
    // The replayed controller starts its trajectory clock at the first state after the
    // first setpoint in log order. The recorded controller did the same in its own
    // receive order, which differs from the logger's only if the brain's first setpoint
    // burst and a driver state crossed on the bus (then every command is one state
    // period off in trajectory time). Such a recording is made again, and said so.
    let mut log1 = PathBuf::new();
    for attempt in 1..=3 {
        log1 = record(
            "balancer",
            "lqr_derived",
            "stand:1,drive:0.3,turn:0.5",
            "0,0.05,0.05,0",
            secs,
            false,
        );
        match clock_start(&log1) {
            (Some(a), Some(b)) if a == b => break,
            other => eprintln!(
                "attempt {attempt}: first answered state {:?} is not the first state after the first setpoint {:?} in log order; recording again",
                other.1, other.0
            ),
        }
    }
    let _g = common::stack_lock();
    let ns = NetNs::new("replay");
    let dir = tmpdir();
    let log2 = dir.join("replayed.lcmlog");
    let logger = spawn(
        &ns,
        &dir,
        "logger",
        &[
            "logger",
            "--out",
            log2.to_str().expect("utf8"),
            "--channels",
            "BALANCER/(JOINT_STATE|MOTOR_COMMAND)",
            "--duration-s",
            &format!("{}", secs + 3.0),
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
            &format!("{}", secs + 2.5),
        ],
    );
    // the controller must be subscribed before the first replayed state (a loaded
    // machine can take a while to start it)
    std::thread::sleep(Duration::from_millis(1500));
    let t = Instant::now();
    let replay = spawn(
        &ns,
        &dir,
        "replay",
        &[
            "replay",
            log1.to_str().expect("utf8"),
            "--channels",
            "BALANCER/(JOINT_STATE|SETPOINT)",
        ],
    );
    wait_all(vec![replay], &dir);
    let replay_s = t.elapsed().as_secs_f64();
    wait_all(vec![controller, logger], &dir);
    let commands = |p: &Path| -> std::collections::HashMap<(i64, i64), motor_command_t> {
        let mut r = LogReader::open(p).expect("open");
        let mut m = std::collections::HashMap::new();
        while let Some(ev) = r.next_event().expect("read") {
            if ev.channel == "BALANCER/MOTOR_COMMAND" {
                let c = motor_command_t::decode(&ev.data).expect("command");
                m.insert((c.session_id, c.state_seq), c);
            }
        }
        m
    };
    let original = commands(&log1);
    let replayed = commands(&log2);
    let mut matched = 0usize;
    let mut max_diff = 0.0f64;
    for (k, c) in &original {
        if let Some(r) = replayed.get(k) {
            matched += 1;
            assert_eq!(c.mode, r.mode);
            for (a, b) in c.value.iter().zip(&r.value) {
                max_diff = max_diff.max((a - b).abs());
            }
        }
    }
    let log_span_s = {
        let inf = LogReader::open(&log1)
            .expect("open")
            .filter_map(Result::ok)
            .filter(|e| e.channel == "BALANCER/JOINT_STATE")
            .map(|e| e.utime)
            .collect::<Vec<_>>();
        (inf.last().copied().unwrap_or(0) - inf.first().copied().unwrap_or(0)) as f64 * 1e-6
    };
    eprintln!(
        "balancer timed replay: {} original commands, {} replayed, {matched} matched by state seq, max |diff| {max_diff:e} m/s^2; replay took {replay_s:.2} s for {log_span_s:.2} s of states",
        original.len(),
        replayed.len()
    );
    // The controller is event-driven and the replay carries the driver's own stamps, so
    // its answers are a function of the (state, setpoint) sequence alone: the bound is
    // zero for every state answered in both runs.
    assert!(original.len() as f64 > 0.9 * secs * 1000.0);
    assert!(
        matched as f64 >= 0.99 * original.len() as f64,
        "{matched} of {} matched",
        original.len()
    );
    assert_eq!(max_diff, 0.0, "replayed commands equal the originals");
    // 1x: the replay took about as long as the log
    assert!(
        replay_s > 0.9 * log_span_s && replay_s < log_span_s + 1.5,
        "1x replay of {log_span_s} s took {replay_s} s"
    );
}

/// Runs `spine replay` with `args` on `log` and collects what it publishes:
/// (channel, data) in arrival order, and the replay's wall time.
fn replay_and_receive(lcm: &mut Lcm, log: &Path, args: &[&str]) -> (Vec<Event>, f64) {
    let (sub, rx) = lcm.subscribe_raw_channel(".*", 100_000).expect("subscribe");
    // liblcm keeps 30 messages per subscription by default; --speed 0 sends faster
    lcm.set_queue_capacity(&sub, 100_000)
        .expect("queue capacity");
    let t = Instant::now();
    let mut child = Command::new(spine_bin())
        .arg("replay")
        .arg(log)
        .args(args)
        .stdin(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn spine replay");
    let status = loop {
        lcm.handle_timeout(Duration::from_millis(5))
            .expect("handle");
        if let Some(st) = child.try_wait().expect("try_wait") {
            break st;
        }
    };
    let took = t.elapsed().as_secs_f64();
    let end = Instant::now();
    while end.elapsed() < Duration::from_millis(150) {
        lcm.handle_timeout(Duration::from_millis(10))
            .expect("handle");
    }
    lcm.unsubscribe(&sub);
    assert!(status.success(), "spine replay {args:?}: {status}");
    let got = rx.try_iter().map(|m| (m.channel, m.msg)).collect();
    (got, took)
}

#[test]
fn replay_speed_window_channels_remap_and_loop() {
    if !reexec_in_private_netns(
        module_path!(),
        "replay_speed_window_channels_remap_and_loop",
    ) {
        return;
    }
    let dir = tmpdir();
    let log = dir.join("in.lcmlog");
    // 300 events 1 ms apart, on three channels
    let evs: Vec<(i64, Event)> = (0..300i64)
        .map(|i| {
            let ch = ["A/X", "A/Y", "B/Z"][(i % 3) as usize];
            (
                1_000_000 + i * 1000,
                (ch.to_owned(), i.to_be_bytes().to_vec()),
            )
        })
        .collect();
    let mut w = LogWriter::create(&log).expect("create");
    for (t, (c, d)) in &evs {
        w.write_event(*t, c, d).expect("write");
    }
    w.into_inner().expect("flush");
    let mut lcm = Lcm::new(None).expect("lcm");
    // as fast as possible, a channel selection and a remap
    let (got, took) = replay_and_receive(
        &mut lcm,
        &log,
        &["--speed", "0", "--channels", "A/.*", "--remap", "A/X=C/X"],
    );
    let want: Vec<Event> = evs
        .iter()
        .filter(|(_, (c, _))| c.starts_with("A/"))
        .map(|(_, (c, d))| (c.replace("A/X", "C/X"), d.clone()))
        .collect();
    assert_eq!(got, want, "selected, remapped, in order");
    eprintln!("--speed 0: 200 events in {took:.3} s (process start included)");
    // 1x: takes the log's 0.299 s; --invert
    let (got, took) = replay_and_receive(&mut lcm, &log, &["--channels", "B/.*", "--invert"]);
    assert_eq!(got.len(), 200);
    assert!(got.iter().all(|(c, _)| c != "B/Z"));
    assert!(
        (0.28..1.0).contains(&took),
        "1x replay of 0.299 s took {took} s"
    );
    // a window at 2x: events 100..=200 (t = 0.1 .. 0.2 s), 0.05 s of playing
    let (got, took) = replay_and_receive(
        &mut lcm,
        &log,
        &["--start-s", "0.1", "--end-s", "0.2", "--speed", "2"],
    );
    let want: Vec<Event> = evs[100..=200].iter().map(|(_, e)| e.clone()).collect();
    assert_eq!(got, want);
    assert!(took < 0.5, "{took}");
    // --loop until --duration-s: at 4x a pass of the 0.299 s log takes 75 ms
    let (got, _) = replay_and_receive(
        &mut lcm,
        &log,
        &[
            "--loop",
            "--speed",
            "4",
            "--channels",
            "B/Z",
            "--duration-s",
            "0.6",
        ],
    );
    let passes = got.len() as f64 / 100.0;
    assert!(passes >= 3.0, "looped {passes} passes in 0.6 s");
    assert!(got.iter().all(|(c, _)| c == "B/Z"));
    assert_eq!(
        got[100], got[0],
        "the second pass starts again at the start"
    );
    // bad options are errors with exit code 1
    for bad in [
        &["--speed=-1"][..],
        &["--remap", "nonsense"][..],
        &["--channels", "("][..],
        &["--start-s", "2", "--end-s", "1"][..],
    ] {
        let o = Command::new(spine_bin())
            .arg("replay")
            .arg(&log)
            .args(bad)
            .output()
            .expect("spine replay");
        assert_eq!(o.status.code(), Some(1), "{bad:?}");
    }
}

#[test]
fn spy_shows_rates_sizes_and_decoded_latest_messages() {
    let _g = common::stack_lock();
    let ns = NetNs::new("spy");
    let dir = tmpdir();
    let driver = spawn(
        &ns,
        &dir,
        "driver",
        &["driver", "sim", "--robot", "balancer", "--duration-s", "4"],
    );
    std::thread::sleep(Duration::from_millis(500));
    let out = ns
        .command(spine_bin())
        .args([
            "spy",
            "--once",
            "--duration-s",
            "2.5",
            "--channels",
            "BALANCER/.*",
            "--width",
            "400",
        ])
        .output()
        .expect("spy");
    wait_all(vec![driver], &dir);
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = text
        .lines()
        .find(|l| l.starts_with("BALANCER/JOINT_STATE "))
        .unwrap_or_else(|| panic!("no joint-state row:\n{text}"));
    let cols: Vec<&str> = line.split_whitespace().collect();
    let count: u64 = cols[1].parse().expect("count");
    let rate: f64 = cols[2].parse().expect("rate");
    // The rate shown is that of the last second; a steady driver's is its count over the
    // 2.5 s watched. A loaded host ticks slower than 1 kHz, never faster.
    assert!(count > 1000, "count {count}");
    let mean_hz = count as f64 / 2.5;
    assert!(
        rate <= 1100.0 && (rate - mean_hz).abs() <= 0.25 * mean_hz,
        "rate {rate} Hz, against {count} messages in 2.5 s"
    );
    assert!(
        line.contains("spine.joint_state_t") && line.contains("theta1"),
        "decoded: {line}"
    );
    assert!(text.contains("BALANCER/STATUS/driver"), "{text}");
}
