//! `spine log export --mcap` and `spine log import` (issue 20): a balancer run's export is
//! read by the Python `mcap` package (every channel has a schema, counts equal `spine log
//! info`'s, every JSON message validates with `jsonschema`) and by the TypeScript reader
//! `@mcap/core` (summary, index, chunk and data CRCs); 200 random messages of every spine
//! type (NaN and infinities among them, signed ones too) export to exactly `spine log
//! dump`'s JSON; `--raw` + `import` gives spine's, Debian `lcm-logger`'s and a hand-made
//! log with event-number gaps back byte for byte; a damaged log exports up to the damage
//! and says so as `log info` does; hostile command lines get clear errors and no output.

use crate::common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use common::netns::reexec_in_private_netns;
use common::python;
use common::spine_bin;
use common::stack::{run_stack, StackSpec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value as Json;
use spine::auth::signed_t;
use spine::eventlog::{LogReader, LogWriter};
use spine::lcm::Lcm;
use spine::msg::Message;
use spine_lcmgen::dynamic::{self, Value};

// seeded random values of any LCM type (lcmgen's test support)
use crate::lcmgen_interop::common as lcm_random;

fn tmpdir() -> PathBuf {
    tempfile::tempdir().expect("tempdir").keep()
}

fn spine(args: &[&str]) -> Output {
    Command::new(spine_bin())
        .args(args)
        .current_dir(python::root())
        .stdin(Stdio::null())
        .output()
        .expect("run spine")
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf8 path")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// (topic, channel metadata, sequence, log time ns, data) of every message, file order.
type McapMsg = (String, BTreeMap<String, String>, u32, u64, Vec<u8>);

fn read_mcap(path: &Path) -> Vec<McapMsg> {
    let bytes = std::fs::read(path).expect("read mcap");
    mcap::MessageStream::new(&bytes)
        .expect("mcap")
        .map(|m| {
            let m = m.expect("message");
            (
                m.channel.topic.clone(),
                m.channel.metadata.clone(),
                m.sequence,
                m.log_time,
                m.data.to_vec(),
            )
        })
        .collect()
}

/// Per-channel event counts as `spine log info` prints them.
fn info_counts(log: &Path) -> BTreeMap<String, u64> {
    let o = spine(&["log", "info", s(log)]);
    let t = String::from_utf8_lossy(&o.stdout).to_string();
    let mut out = BTreeMap::new();
    let mut in_table = false;
    for line in t.lines() {
        if line.starts_with("channel ") {
            in_table = true;
            continue;
        }
        if line.starts_with("damage:") {
            break;
        }
        if in_table {
            let f: Vec<&str> = line.split_whitespace().collect();
            if let (Some(name), Some(n)) = (f.first(), f.get(1).and_then(|n| n.parse().ok())) {
                out.insert((*name).to_owned(), n);
            }
        }
    }
    assert!(!out.is_empty(), "no channels in `spine log info`:\n{t}");
    out
}

fn python_check(mcap: &Path, expect: Option<&BTreeMap<String, u64>>) -> Json {
    python::ensure_mcap_venv().expect("the mcap/jsonschema venv");
    let mut cmd = Command::new(python::mcap_venv().join("bin/python"));
    cmd.arg(python::root().join("tests/python/mcap_check.py"))
        .arg(mcap);
    if let Some(e) = expect {
        let f = mcap.with_extension("counts.json");
        std::fs::write(&f, serde_json::to_string(e).expect("json")).expect("write counts");
        cmd.arg("--expect").arg(f);
    }
    let o = cmd.output().expect("run mcap_check.py");
    assert!(o.status.success(), "mcap_check.py: {}", text(&o));
    serde_json::from_slice(&o.stdout).expect("mcap_check.py prints JSON")
}

fn node_check(mcap: &Path) -> Output {
    let modules = python::ensure_npm_mcap().expect("@mcap/core under target/npm-mcap");
    Command::new("node")
        .arg(python::root().join("tests/node/mcap_check.cjs"))
        .arg(mcap)
        .env("NODE_PATH", modules)
        .output()
        .expect("run node")
}

#[test]
fn balancer_run_reads_in_python_and_typescript() {
    let _g = common::stack_lock();
    let spec = StackSpec::new(
        "balancer",
        "lqr_derived",
        "stand",
        &[0.0, 0.1, 0.1, 0.0],
        &[0.0; 4],
        1.0,
    );
    let (_run, dir) = run_stack(&spec);
    let log = dir.join("run.lcmlog");
    let out = dir.join("run.mcap");
    let o = spine(&["log", "export", "--mcap", s(&out), s(&log)]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let counts = info_counts(&log);
    assert!(
        counts.get("BALANCER/JOINT_STATE").is_some_and(|&n| n > 500),
        "{counts:?}"
    );
    // Python: schemas, counts = info's, every JSON message valid
    let py = python_check(&out, Some(&counts));
    let total: u64 = counts.values().sum();
    let frames = counts["BALANCER/JOINT_STATE"];
    assert_eq!(py["counts"]["BALANCER/FRAME_TRANSFORMS"], frames);
    assert_eq!(py["counts"]["/robot_description"], 1);
    // liblcm's own LCM_SELF_TEST events are not LCM messages: kept as bytes
    let selftest = counts.get("LCM_SELF_TEST").copied().unwrap_or(0);
    assert_eq!(py["undecodable"], selftest, "{py}");
    assert_eq!(py["validated"], total - selftest + frames + 1, "{py}");
    // TypeScript: summary CRC, index, chunk CRCs, data CRC, statistics
    let o = node_check(&out);
    assert!(o.status.success(), "@mcap/core: {}", text(&o));
    let ts: Json = serde_json::from_slice(&o.stdout).expect("node prints JSON");
    assert_eq!(
        ts["counts"], py["counts"],
        "both readers see the same messages"
    );
    assert_eq!(ts["metadata"], serde_json::json!(["spine.lcm_log"]));
    // the checker does fail: one flipped byte in the middle of the data section
    let mut bytes = std::fs::read(&out).expect("read");
    let mid = bytes.len() / 3;
    bytes[mid] ^= 0x5a;
    let bad = dir.join("flipped.mcap");
    std::fs::write(&bad, &bytes).expect("write");
    let o = node_check(&bad);
    assert!(
        !o.status.success(),
        "a flipped byte must fail: {}",
        text(&o)
    );
    // the frames: world -> base_link -> upper_body, the balancer's URDF as an attachment
    let msgs = read_mcap(&out);
    let (_, _, _, _, first) = msgs
        .iter()
        .find(|m| m.0 == "BALANCER/FRAME_TRANSFORMS")
        .expect("frames");
    let f: Json = serde_json::from_slice(first).expect("json");
    assert_eq!(f["transforms"][0]["child_frame_id"], "base_link");
    assert_eq!(f["transforms"][1]["child_frame_id"], "upper_body");
    let raw = std::fs::read(&out).expect("read");
    let summary = mcap::Summary::read(&raw)
        .expect("summary")
        .expect("has one");
    assert!(summary
        .attachment_indexes
        .iter()
        .any(|a| a.name == "BALANCER.urdf" && a.media_type == "application/xml"));
    eprintln!(
        "balancer run: {total} events, {} bytes of log -> {} bytes of MCAP, {} chunks",
        std::fs::metadata(&log).map(|m| m.len()).unwrap_or(0),
        raw.len(),
        ts["chunks"]
    );
}

/// Replaces some floats of `v` by NaN or ±∞ (one in `1/p`).
fn sprinkle(v: &mut Value, rng: &mut ChaCha8Rng, p: u32) {
    match v {
        Value::Float(f) if rng.gen_ratio(1, p) => {
            *f = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][rng.gen_range(0..3)];
        }
        Value::Array(a) => a.iter_mut().for_each(|x| sprinkle(x, rng, p)),
        Value::Struct(fs) => fs.iter_mut().for_each(|(_, x)| sprinkle(x, rng, p)),
        _ => {}
    }
}

/// 200 random messages of every spine type on `T/<type>`, 200 signed ones of random
/// types, and a few undecodable events.
fn random_log(path: &Path) -> u64 {
    let db = spine::inspect::type_db(&[]).expect("db");
    let mut rng = ChaCha8Rng::seed_from_u64(20);
    let mut w = LogWriter::create(path).expect("create log");
    let names: Vec<String> = db.structs().iter().map(|s| s.full_name()).collect();
    let mut n = 0u64;
    let mut utime = 1_700_000_000_000_000i64;
    let mut put = |w: &mut LogWriter<_>, ch: &str, b: &[u8]| {
        utime += 997;
        w.write_event(utime, ch, b).expect("write");
        n += 1;
    };
    for name in &names {
        for _ in 0..200 {
            let mut v = lcm_random::random_value(&db, name, &mut rng, 0);
            sprinkle(&mut v, &mut rng, 5);
            let b = dynamic::encode(&db, name, &v).expect("encode");
            put(&mut w, &format!("T/{name}"), &b);
        }
    }
    let inner: Vec<&String> = names.iter().filter(|n| *n != "spine.signed_t").collect();
    for k in 0..200 {
        let name = inner[k % inner.len()];
        let mut v = lcm_random::random_value(&db, name, &mut rng, 0);
        sprinkle(&mut v, &mut rng, 5);
        let payload = dynamic::encode(&db, name, &v).expect("encode");
        let env = signed_t {
            utime: rng.gen(),
            seq: rng.gen(),
            source_id: rng.gen(),
            key_id: format!("driver-{k:016x}"),
            payload_fingerprint: i64::from_be_bytes(payload[..8].try_into().expect("8")),
            payload_len: payload.len() as i32,
            payload,
            mac: [7; 32],
        };
        put(&mut w, "T/SIGNED", &env.encode().expect("encode envelope"));
    }
    for bad in [
        &[][..],
        &[1, 2, 3],
        &[0xde; 40],
        &signed_t::FINGERPRINT.to_be_bytes(),
    ] {
        put(&mut w, "T/BAD", bad);
    }
    w.flush().expect("flush");
    n
}

#[test]
fn exported_json_equals_log_dump() {
    let dir = tmpdir();
    let log = dir.join("random.lcmlog");
    let n = random_log(&log);
    let out = dir.join("random.mcap");
    let o = spine(&["log", "export", "--mcap", s(&out), s(&log)]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(text(&o).contains("204 undecodable"), "{}", text(&o));
    let o = spine(&["log", "dump", s(&log)]);
    assert!(o.status.success(), "dump: {}", text(&o));
    let dump: Vec<Json> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("dump line is JSON"))
        .collect();
    let msgs = read_mcap(&out);
    assert_eq!(dump.len() as u64, n);
    assert_eq!(msgs.len(), dump.len(), "one MCAP message per event");
    let mut signed = 0;
    let mut raw_events = LogReader::open(&log).expect("open");
    for (i, (d, m)) in dump.iter().zip(&msgs).enumerate() {
        let (topic, meta, seq, log_ns, data) = m;
        let ev = raw_events.next_event().expect("read").expect("event");
        assert_eq!(topic, &d["channel"], "event {i}");
        assert_eq!(*seq as usize, i);
        assert_eq!(Some(*log_ns as i64), d["utime"].as_i64().map(|u| u * 1000));
        if d["type"].is_null() {
            assert_eq!(meta.get("undecodable").map(String::as_str), Some("true"));
            assert_eq!(data, &ev.data, "undecodable event {i} kept byte for byte");
            continue;
        }
        // dump's data, plus dump's envelope for a signed message
        let mut want = d["data"].clone();
        if let Some(env) = d.get("envelope") {
            want["envelope"] = env.clone();
            signed += 1;
        }
        let got: Json = serde_json::from_slice(data).expect("MCAP message is JSON");
        assert_eq!(got, want, "event {i} on {topic}");
        assert_eq!(
            meta.get("lcm_type"),
            d["type"].as_str().map(String::from).as_ref()
        );
    }
    assert_eq!(signed, 200);
    // random signed_t bytes are malformed envelopes, and the 4 bad events
    let undecodable = dump.iter().filter(|d| d["type"].is_null()).count() as u64;
    assert_eq!(undecodable, 204);
    // and every message is valid against its schema (NaN and infinities included)
    let py = python_check(&out, None);
    assert_eq!(py["validated"], n - undecodable, "{py}");
    assert_eq!(py["undecodable"], undecodable);
}

/// Exports LOG with --raw, imports it back and compares the bytes.
fn assert_raw_round_trip(log: &Path, what: &str) {
    let dir = log.parent().expect("dir");
    let raw = dir.join(format!("{what}.raw.mcap"));
    let back = dir.join(format!("{what}.back.lcmlog"));
    let o = spine(&["log", "export", "--mcap", s(&raw), s(log), "--raw"]);
    assert_eq!(o.status.code(), Some(0), "{what}: {}", text(&o));
    let o = spine(&["log", "import", s(&back), s(&raw)]);
    assert_eq!(o.status.code(), Some(0), "{what}: {}", text(&o));
    let (a, b) = (
        std::fs::read(log).expect("log"),
        std::fs::read(&back).expect("back"),
    );
    assert!(!a.is_empty(), "{what}: empty log");
    assert!(
        a == b,
        "{what}: {} bytes in, {} bytes back, not identical",
        a.len(),
        b.len()
    );
    eprintln!(
        "{what}: {} bytes byte-identical through --raw MCAP ({} bytes)",
        a.len(),
        std::fs::metadata(&raw).map(|m| m.len()).unwrap_or(0)
    );
}

#[test]
fn raw_round_trip_of_spines_and_odd_logs() {
    // spine's logger's log (a checked-in run)
    let dir = tmpdir();
    let fixture = dir.join("spine-logger.lcmlog");
    std::fs::copy(
        python::root().join("tests/fixtures/arm2-late-logger.lcmlog"),
        &fixture,
    )
    .expect("copy fixture");
    assert_raw_round_trip(&fixture, "spine-logger");
    // event-number gaps and jumps, times MCAP cannot hold, odd channels and payloads
    let odd = dir.join("odd.lcmlog");
    let mut w = LogWriter::create(&odd).expect("create");
    let long = "L".repeat(1024);
    let events: Vec<(i64, i64, &str, Vec<u8>)> = vec![
        (5, 1_000, "A", vec![]),
        (6, 1_000, "A", vec![1, 2, 3]),
        (100, -5, "with space/ünï/\"quote\"", vec![0; 9]),
        (101, i64::MAX, &long, vec![0xff; 70_000]),
        (99, i64::MIN, "A", b"not LCM at all".to_vec()),
        (
            i64::MAX,
            0,
            "B",
            signed_t::FINGERPRINT.to_be_bytes().to_vec(),
        ),
        (i64::MIN, 1, "B", vec![7]),
        (-1, 2, "B", vec![]),
    ];
    for (num, t, ch, data) in &events {
        w.write_event_numbered(*num, *t, ch, data).expect("write");
    }
    w.flush().expect("flush");
    drop(w);
    assert_raw_round_trip(&odd, "odd");
}

#[test]
fn raw_round_trip_of_a_debian_lcm_logger_log() {
    if !reexec_in_private_netns(module_path!(), "raw_round_trip_of_a_debian_lcm_logger_log") {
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
    let t = Instant::now();
    while std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0) == 0 {
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "lcm-logger did not start"
        );
        lcm.publish_raw("T/PROBE", b"probe").expect("publish");
        std::thread::sleep(Duration::from_millis(30));
    }
    let st = spine::msg::joint_state_t {
        num_joints: 1,
        names: vec!["q1".into()],
        position: vec![0.5],
        velocity: vec![0.0],
        acceleration: vec![0.0],
        effort: vec![0.0],
        status: vec![0],
        ..Default::default()
    };
    for k in 0..200u32 {
        let data = if k % 2 == 0 {
            st.encode().expect("encode")
        } else {
            k.to_be_bytes().repeat(k as usize % 50)
        };
        lcm.publish_raw(&format!("T/C{}", k % 7), &data)
            .expect("publish");
        std::thread::sleep(Duration::from_micros(500));
    }
    std::thread::sleep(Duration::from_millis(300));
    let _ = Command::new("kill")
        .args(["-INT", &logger.id().to_string()])
        .status();
    let _ = logger.wait();
    assert_raw_round_trip(&path, "lcm-logger");
}

/// `spine log info`'s damage lines, as `what` would print them.
fn damage_lines(o: &Output, what: &str) -> Vec<String> {
    String::from_utf8_lossy(&o.stderr)
        .lines()
        .filter(|l| l.contains(": damaged") || l.contains("damaged region"))
        .map(|l| l.replace(&format!("spine log {what}:"), "spine log X:"))
        .collect()
}

#[test]
fn damaged_log_exports_up_to_the_damage() {
    let dir = tmpdir();
    let good = dir.join("good.lcmlog");
    std::fs::copy(
        python::root().join("tests/fixtures/arm2-late-logger.lcmlog"),
        &good,
    )
    .expect("copy");
    let mut bytes = std::fs::read(&good).expect("read");
    // garbage in the middle, and the file cut off inside its last event
    let mid = bytes.len() / 2;
    bytes.splice(mid..mid, std::iter::repeat_n(0xab, 300));
    bytes.truncate(bytes.len() - 17);
    let bad = dir.join("damaged.lcmlog");
    std::fs::write(&bad, &bytes).expect("write");
    let info = spine(&["log", "info", s(&bad)]);
    assert_eq!(info.status.code(), Some(2), "{}", text(&info));
    let counts = info_counts(&bad);
    let out = dir.join("damaged.mcap");
    let ex = spine(&["log", "export", "--mcap", s(&out), s(&bad)]);
    assert_eq!(
        ex.status.code(),
        Some(2),
        "exit code as log info's: {}",
        text(&ex)
    );
    let want = damage_lines(&info, "info");
    assert_eq!(want.len(), 3, "two damages and the summary line: {want:?}");
    assert_eq!(
        damage_lines(&ex, "export"),
        want,
        "reported as log info does"
    );
    // everything readable is in the MCAP, and the damage in its metadata
    python::ensure_mcap_venv().expect("venv");
    let py = python_check(&out, Some(&counts));
    assert!(py["validated"].as_u64().is_some_and(|v| v > 1000), "{py}");
    let raw = std::fs::read(&out).expect("read");
    let meta = spine::export::mcap::log_metadata(&raw)
        .expect("mcap")
        .expect("metadata");
    assert!(meta["damage"].contains("garbage"), "{meta:?}");
}

#[test]
fn hostile_command_lines_get_clear_errors_and_no_output() {
    let dir = tmpdir();
    let log = dir.join("in.lcmlog");
    std::fs::copy(
        python::root().join("tests/fixtures/arm2-late-logger.lcmlog"),
        &log,
    )
    .expect("copy");
    let json_mcap = dir.join("json.mcap");
    assert!(spine(&["log", "export", "--mcap", s(&json_mcap), s(&log)])
        .status
        .success());
    let raw_mcap = dir.join("raw.mcap");
    assert!(
        spine(&["log", "export", "--mcap", s(&raw_mcap), s(&log), "--raw"])
            .status
            .success()
    );
    let missing = dir.join("nope.lcmlog");
    let no_dir = dir.join("no/such/dir/out.mcap");
    let cut = dir.join("cut.mcap");
    let raw = std::fs::read(&raw_mcap).expect("read");
    std::fs::write(&cut, &raw[..raw.len() / 2]).expect("write");
    let flipped = dir.join("flipped.mcap");
    let mut b = raw.clone();
    let at = b.len() / 3;
    b[at] ^= 0xff;
    std::fs::write(&flipped, &b).expect("write");
    let back = dir.join("back.lcmlog");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["log", "export", "--mcap", s(&json_mcap), s(&missing)],
            "nope.lcmlog",
        ),
        (
            vec!["log", "export", "--mcap", s(&no_dir), s(&log)],
            "no/such/dir/out.mcap",
        ),
        (
            vec!["log", "export", "--mcap", s(&log), s(&log)],
            "is the input too",
        ),
        (
            vec![
                "log",
                "export",
                "--mcap",
                s(&json_mcap),
                s(&log),
                "--urdf",
                s(&missing),
            ],
            "--urdf",
        ),
        (
            vec!["log", "import", s(&back), s(&json_mcap)],
            "without --raw",
        ),
        (vec!["log", "import", s(&back), s(&cut)], "cut.mcap"),
        (vec!["log", "import", s(&back), s(&flipped)], "flipped.mcap"),
        (vec!["log", "import", s(&back), s(&log)], "in.lcmlog"),
        (vec!["log", "import", s(&back), s(&missing)], "nope.lcmlog"),
        (
            vec!["log", "import", s(&raw_mcap), s(&raw_mcap)],
            "is the input too",
        ),
    ];
    for (args, want) in &cases {
        let o = spine(args);
        let t = text(&o);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {t}");
        assert!(t.contains(want), "{args:?} should name {want:?}: {t}");
        assert!(!t.contains("panicked"), "{args:?}: {t}");
        assert!(!back.exists(), "{args:?} left a partial {}", back.display());
    }
    assert_eq!(
        std::fs::read(&raw_mcap).expect("read"),
        raw,
        "the input is untouched"
    );
    let stray: Vec<_> = std::fs::read_dir(&dir)
        .expect("dir")
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".partial-"))
        .collect();
    assert!(stray.is_empty(), "temporary files left: {stray:?}");
}
