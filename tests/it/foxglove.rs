//! `spine foxglove`, the live Foxglove bridge, with real clients: `@foxglove/ws-protocol`'s
//! `FoxgloveClient` (tests/js/fox_client.js, under node) against the bridge and the
//! balancer stack in a private namespace. What the clients decode must be what the
//! stack's own log holds for the same sequence numbers, at the configured rate; a client
//! that sends garbage, subscribes to unknown ids or drops mid-stream must change nothing
//! for the others; clients publish only through signed channels. The layouts of
//! config/foxglove/ must name only topics and fields the bridge serves.

use crate::common;

use std::collections::HashMap;
use std::path::Path;
use std::process::Child;
use std::time::{Duration, Instant};

use common::node::{ensure_ws_protocol, finish_client, spawn_client};
use common::stack::{interrupt, logs, root, Session};
use serde_json::Value as Json;
use spine::eventlog::LogReader;
use spine::msg::{joint_state_t, status_t, Message};

const URL: &str = "ws://127.0.0.1:8765";
const RATE_HZ: f64 = 50.0;

/// Joint states of the log by sequence number.
fn joint_states(log: &Path, channel: &str) -> HashMap<i64, joint_state_t> {
    let mut r = LogReader::open(log).expect("open the log");
    let mut out = HashMap::new();
    while let Some(ev) = r.next_event().expect("read the log") {
        if ev.channel == channel {
            let js = joint_state_t::decode(&ev.data).expect("a joint state");
            out.insert(js.seq, js);
        }
    }
    out
}

/// The last `status_t` on `channel` in the log.
fn last_status(log: &Path, channel: &str) -> Option<status_t> {
    let mut r = LogReader::open(log).expect("open the log");
    let mut last = None;
    while let Some(ev) = r.next_event().expect("read the log") {
        if ev.channel == channel {
            last = status_t::decode(&ev.data).ok();
        }
    }
    last
}

fn counter(st: &status_t, name: &str) -> i64 {
    st.counter_names
        .iter()
        .position(|n| n == name)
        .map(|i| st.counter_values[i])
        .unwrap_or_else(|| panic!("no counter {name} in {:?}", st.counter_names))
}

fn floats(v: &Json) -> Vec<f64> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

/// The messages a client recorded on `topic`: (log time ns, body).
fn recorded<'a>(rec: &'a Json, topic: &str) -> Vec<(u64, &'a Json)> {
    rec["messages"][topic]
        .as_array()
        .unwrap_or_else(|| panic!("the client recorded nothing on {topic}: {rec}"))
        .iter()
        .map(|m| {
            let t: u64 = m["t_ns"]
                .as_str()
                .and_then(|s| s.parse().ok())
                .expect("t_ns");
            (t, &m["data"])
        })
        .collect()
}

/// Messages a second over the span of `msgs`.
fn rate_hz(msgs: &[(u64, &Json)]) -> f64 {
    let span_s = (msgs[msgs.len() - 1].0 - msgs[0].0) as f64 / 1e9;
    (msgs.len() - 1) as f64 / span_s
}

/// The balancer's 1 kHz simulated driver, running for `run_s` (alive for up to 60 s).
fn balancer_driver(s: &Session, run_s: f64) -> Child {
    let run = format!("{run_s}");
    s.spawn(
        "driver",
        &[
            "driver",
            "sim",
            "--robot",
            "balancer",
            "--q0",
            "0,0.1,0.1,0",
            "--run-s",
            &run,
            "--duration-s",
            "60",
        ],
    )
}

/// The balancer stack (1 kHz simulated driver, LQR controller, brain) for `run_s`.
fn balancer_stack(s: &Session, run_s: f64) -> (Child, Vec<Child>) {
    let driver = balancer_driver(s, run_s);
    let others = vec![
        s.spawn(
            "controller",
            &[
                "controller",
                "lqr_derived",
                "--robot",
                "balancer",
                "--duration-s",
                "60",
            ],
        ),
        s.spawn(
            "brain",
            &[
                "brain",
                "--robot",
                "balancer",
                "--scenario",
                "stand",
                "--duration-s",
                "60",
            ],
        ),
    ];
    (driver, others)
}

/// Waits until the bridge's log `<name>.log` says it serves (or panics with the logs).
fn wait_serving(s: &Session, name: &str) {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(20) {
        let log = std::fs::read_to_string(s.dir.join(format!("{name}.log"))).unwrap_or_default();
        if log.contains("serving ws://") {
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("the bridge did not start:\n{}", logs(&s.dir));
}

#[test]
fn clients_see_the_balancer_stack_as_its_log_has_it_and_a_hostile_one_changes_nothing() {
    let _stacks = common::stack_lock();
    ensure_ws_protocol().expect("@foxglove/ws-protocol from npm");
    let s = Session::new("fox");
    let logger = s.logger("60");
    let rate = format!("{RATE_HZ}");
    let bridge = s.spawn(
        "foxglove",
        &[
            "foxglove",
            "--robot",
            "balancer",
            "--max-rate-hz",
            &rate,
            "--duration-s",
            "60",
        ],
    );
    wait_serving(&s, "foxglove");
    // 9 s: client A's 4.5 s and then the hostile one's and client B's 1.5 s each, every
    // window counted from its connection, with node's start-up of up to ~1 s before each
    let (mut driver, others) = balancer_stack(&s, 9.0);
    std::thread::sleep(Duration::from_millis(1500));
    let rec_a = s.dir.join("client-a.json");
    let topics = [
        "/BALANCER/JOINT_STATE",
        "/BALANCER/SETPOINT",
        "/BALANCER/STATUS/foxglove",
        "/BALANCER/TRANSFORMS",
        "/BALANCER/robot_description",
    ];
    let a = spawn_client(&s.ns, "record", URL, &rec_a, 4.5, &topics);
    std::thread::sleep(Duration::from_millis(500));
    let rec_h = s.dir.join("client-h.json");
    let h = spawn_client(
        &s.ns,
        "hostile",
        URL,
        &rec_h,
        1.5,
        &["/BALANCER/JOINT_STATE"],
    );
    let hostile = finish_client(h, &rec_h);
    // a client that comes after the hostile one dropped
    let rec_b = s.dir.join("client-b.json");
    let b = spawn_client(
        &s.ns,
        "record",
        URL,
        &rec_b,
        1.5,
        &["/BALANCER/JOINT_STATE"],
    );
    let late = finish_client(b, &rec_b);
    let rec = finish_client(a, &rec_a);
    let ended = driver.wait().expect("wait for the driver");
    assert!(ended.success(), "driver failed:\n{}", logs(&s.dir));
    let mut bridge = bridge;
    assert!(
        bridge.try_wait().expect("bridge state").is_none(),
        "the bridge stopped before it was told to:\n{}",
        logs(&s.dir)
    );
    interrupt(&bridge);
    let st = bridge.wait().expect("wait for the bridge");
    assert!(st.success(), "the bridge failed ({st}):\n{}", logs(&s.dir));
    s.stop(others, logger);

    let log_states = joint_states(&s.log, "BALANCER/JOINT_STATE");
    check_advertisements(&rec);
    check_joint_states(&rec, &log_states, "client A");
    check_joint_states(&late, &log_states, "client B (after the hostile one)");
    check_transforms(&rec, &log_states);
    let urdf = recorded(&rec, "/BALANCER/robot_description");
    assert_eq!(urdf.len(), 1, "the URDF, once, on subscribing");
    let text = urdf[0].1["data"].as_str().expect("URDF text");
    assert!(text.contains("<robot name=\"balancer\">"), "{text}");
    check_hostile(&hostile, &rec);
    check_layout_against(&rec, "balancer");
    let status = last_status(&s.log, "BALANCER/STATUS/foxglove").expect("the bridge's status");
    let driver_st = last_status(&s.log, "BALANCER/STATUS/driver").expect("the driver's status");
    eprintln!(
        "bridge: forwarded {}, rate_dropped {}, received {}; driver answers_late {}",
        counter(&status, "forwarded"),
        counter(&status, "rate_dropped"),
        counter(&status, "received"),
        counter(&driver_st, "answers_late"),
    );
    assert!(counter(&status, "forwarded") > 0 && counter(&status, "rate_dropped") > 0);
    // the only channel not advertised is liblcm's own start-up self test
    let said = std::fs::read_to_string(s.dir.join("foxglove.log")).expect("the bridge's log");
    // by default this host only, and so no warning
    assert!(said.contains("serving ws://127.0.0.1:8765"), "{said}");
    assert!(!said.contains("WARNING"), "{said}");
    for l in said.lines().filter(|l| l.contains("not advertised")) {
        assert!(l.contains("LCM_SELF_TEST"), "{l}");
    }
}

/// Served beyond this host the bridge warns that the protocol has no authentication;
/// `--channels` decides which LCM channels are served at all.
#[test]
fn another_address_is_warned_about_and_channels_select_what_is_served() {
    let _stacks = common::stack_lock();
    ensure_ws_protocol().expect("@foxglove/ws-protocol from npm");
    let s = Session::new("foxbind");
    let bridge = s.spawn(
        "foxglove",
        &[
            "foxglove",
            "--robot",
            "balancer",
            "--bind",
            "0.0.0.0:8767",
            "--channels",
            "BALANCER/STATUS/.*",
            "--duration-s",
            "60",
        ],
    );
    wait_serving(&s, "foxglove");
    let said = std::fs::read_to_string(s.dir.join("foxglove.log")).expect("the bridge's log");
    assert!(
        said.contains("WARNING") && said.contains("no authentication"),
        "no warning on 0.0.0.0: {said}"
    );
    let mut driver = balancer_driver(&s, 4.0);
    let rec = s.dir.join("client.json");
    let c = spawn_client(
        &s.ns,
        "record",
        "ws://127.0.0.1:8767",
        &rec,
        2.5,
        &["/BALANCER/STATUS/driver"],
    );
    let got = finish_client(c, &rec);
    interrupt(&driver);
    let _ = driver.wait();
    interrupt(&bridge);
    s.wait(vec![bridge]);
    let topics: Vec<&str> = got["advertised"]
        .as_array()
        .expect("advertised")
        .iter()
        .filter_map(|c| c["topic"].as_str())
        .collect();
    assert!(
        !recorded(&got, "/BALANCER/STATUS/driver").is_empty(),
        "nothing of the driver's status: {topics:?}\n{}",
        logs(&s.dir)
    );
    assert!(topics.contains(&"/BALANCER/STATUS/foxglove"), "{topics:?}");
    for t in &topics {
        assert!(
            t.starts_with("/BALANCER/STATUS/")
                || *t == "/BALANCER/TRANSFORMS"
                || *t == "/BALANCER/robot_description",
            "{t} served, outside --channels: {topics:?}"
        );
    }
}

/// Every channel is advertised as JSON with a JSON Schema of its type's name.
fn check_advertisements(rec: &Json) {
    let adv = rec["advertised"].as_array().expect("advertised");
    let find = |topic: &str| {
        adv.iter()
            .find(|c| c["topic"] == topic)
            .unwrap_or_else(|| panic!("{topic} not advertised: {adv:?}"))
    };
    for (topic, schema) in [
        ("/BALANCER/JOINT_STATE", "spine.joint_state_t"),
        ("/BALANCER/SETPOINT", "spine.setpoint_t"),
        ("/BALANCER/MOTOR_COMMAND", "spine.motor_command_t"),
        ("/BALANCER/STATUS/driver", "spine.status_t"),
        ("/BALANCER/STATUS/foxglove", "spine.status_t"),
    ] {
        let c = find(topic);
        assert_eq!(c["schemaName"], schema, "{topic}");
        assert_eq!(c["encoding"], "json", "{topic}");
        assert_eq!(c["schemaEncoding"], "jsonschema", "{topic}");
        let s: Json = serde_json::from_str(c["schema"].as_str().expect("schema text"))
            .unwrap_or_else(|e| panic!("{topic}: schema is not JSON: {e}"));
        assert!(s.is_object(), "{topic}: {s}");
    }
}

/// A client's joint states: exactly the log's for the same sequence numbers, in order,
/// at the configured rate.
fn check_joint_states(rec: &Json, log: &HashMap<i64, joint_state_t>, who: &str) {
    let msgs = recorded(rec, "/BALANCER/JOINT_STATE");
    assert!(msgs.len() >= 40, "{who}: {} joint states", msgs.len());
    let mut last_seq = i64::MIN;
    let mut missing = 0;
    for (_, m) in &msgs {
        let seq = m["seq"].as_i64().expect("seq");
        assert!(seq > last_seq, "{who}: seq {seq} after {last_seq}");
        last_seq = seq;
        let Some(js) = log.get(&seq) else {
            missing += 1;
            continue;
        };
        assert_eq!(
            floats(&m["position"]),
            js.position,
            "{who}: position of seq {seq}"
        );
        assert_eq!(
            floats(&m["velocity"]),
            js.velocity,
            "{who}: velocity of seq {seq}"
        );
        assert_eq!(
            floats(&m["effort"]),
            js.effort,
            "{who}: effort of seq {seq}"
        );
        assert_eq!(
            m["utime"].as_i64(),
            Some(js.utime),
            "{who}: utime of seq {seq}"
        );
    }
    // the logger may lose a datagram the bridge got; not more than one in a hundred
    assert!(
        missing * 100 <= msgs.len(),
        "{who}: {missing} of {} seqs not in the log",
        msgs.len()
    );
    let hz = rate_hz(&msgs);
    eprintln!("{who}: {} joint states at {hz:.1} Hz", msgs.len());
    assert!(
        (RATE_HZ * 0.8..=RATE_HZ * 1.05).contains(&hz),
        "{who}: {hz:.1} Hz, configured {RATE_HZ}"
    );
}

/// A client's frame transforms: those of the log's joint state of the same time stamp
/// (the state's `utime`), computed here from the logged positions, at the configured rate.
fn check_transforms(rec: &Json, log: &HashMap<i64, joint_state_t>) {
    let by_utime: HashMap<i64, &joint_state_t> = log.values().map(|js| (js.utime, js)).collect();
    let model = spine::frames::FrameModel::builtin("balancer").expect("the balancer's frames");
    let msgs = recorded(rec, "/BALANCER/TRANSFORMS");
    assert!(msgs.len() >= 40, "{} transform messages", msgs.len());
    let mut matched = 0;
    for (_, m) in &msgs {
        let ts = &m["transforms"][0]["timestamp"];
        let (sec, nsec) = (
            ts["sec"].as_i64().expect("sec"),
            ts["nsec"].as_i64().expect("nsec"),
        );
        let utime = sec * 1_000_000 + nsec / 1000;
        let Some(js) = by_utime.get(&utime) else {
            continue;
        };
        let want = model
            .transforms(&js.position, utime as u64 * 1000)
            .expect("transforms of a logged state")
            .to_json();
        assert!(
            same_json(m, &want),
            "transforms of the state at {utime}: {m} against {want}"
        );
        matched += 1;
    }
    assert!(
        matched * 100 >= msgs.len() * 99,
        "{matched} of {} transforms matched",
        msgs.len()
    );
    let hz = rate_hz(&msgs);
    eprintln!("client A: {} transforms at {hz:.1} Hz", msgs.len());
    assert!(
        (RATE_HZ * 0.8..=RATE_HZ * 1.05).contains(&hz),
        "transforms at {hz:.1} Hz"
    );
}

/// Equal as JSON values, numbers by value (node prints 0.0 as 0).
fn same_json(a: &Json, b: &Json) -> bool {
    match (a, b) {
        (Json::Number(x), Json::Number(y)) => x.as_f64() == y.as_f64(),
        (Json::Array(x), Json::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| same_json(p, q))
        }
        (Json::Object(x), Json::Object(y)) => {
            x.len() == y.len()
                && x.iter()
                    .all(|(k, v)| y.get(k).is_some_and(|w| same_json(v, w)))
        }
        _ => a == b,
    }
}

/// The hostile client got answers (errors for what made no sense) and data before it
/// dropped; client A's stream has no gap while it raged.
fn check_hostile(hostile: &Json, rec: &Json) {
    let n = hostile["before_drop"].as_u64().unwrap_or(0);
    assert!(
        n > 0,
        "the hostile client got no data before it dropped: {hostile}"
    );
    let said = hostile["statuses"].to_string();
    assert!(
        said.contains("987654"),
        "no error about the unknown channel id: {said}"
    );
    let msgs = recorded(rec, "/BALANCER/JOINT_STATE");
    let worst_gap_ms = msgs
        .windows(2)
        .map(|w| (w[1].0 - w[0].0) as f64 / 1e6)
        .fold(0.0, f64::max);
    assert!(
        worst_gap_ms < 250.0,
        "client A waited {worst_gap_ms:.0} ms for a joint state"
    );
}

/// The JSON Schema of `topic` as the bridge advertised it to `rec`'s client.
fn advertised_schema(rec: &Json, topic: &str) -> Option<Json> {
    rec["advertised"]
        .as_array()?
        .iter()
        .find(|c| c["topic"] == topic)
        .and_then(|c| serde_json::from_str(c["schema"].as_str()?).ok())
}

/// `config/foxglove/<robot>.json`: every topic its panels name was advertised to `rec`'s
/// client, and every field path exists in that topic's schema.
fn check_layout_against(rec: &Json, robot: &str) {
    for (topic, fields) in layout_paths(robot) {
        let schema = advertised_schema(rec, &topic)
            .unwrap_or_else(|| panic!("{robot}.json names {topic}, which was not advertised"));
        for f in fields {
            assert!(
                schema_has(&schema, &f),
                "{robot}.json: {topic} has no field {f} in its schema {schema}"
            );
        }
    }
}

/// The topics a layout names, each with the field paths (`position[1]`, `mode_name`).
fn layout_paths(robot: &str) -> Vec<(String, Vec<String>)> {
    let path = root().join(format!("config/foxglove/{robot}.json"));
    let text = std::fs::read_to_string(&path).expect("the layout");
    let l: Json = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{robot}.json: {e}"));
    assert!(l["layout"].is_object(), "{robot}.json has no layout tree");
    let configs = l["configById"].as_object().expect("configById");
    let mut out: HashMap<String, Vec<String>> = HashMap::new();
    let mut add = |value: &str| {
        let (topic, field) = match value.find('.') {
            Some(i) => (&value[..i], Some(&value[i + 1..])),
            None => (value, None),
        };
        let e = out.entry(topic.to_owned()).or_default();
        e.extend(field.map(str::to_owned));
    };
    for (id, c) in configs {
        for p in c["paths"].as_array().into_iter().flatten() {
            add(p["value"]
                .as_str()
                .unwrap_or_else(|| panic!("{id}: a path without value")));
        }
        if let Some(t) = c["topicPath"].as_str() {
            add(t);
        }
        for t in c["topics"].as_object().into_iter().flat_map(|o| o.keys()) {
            add(t);
        }
    }
    assert!(!out.is_empty(), "{robot}.json names no topic");
    let mut v: Vec<_> = out.into_iter().collect();
    v.sort();
    v
}

/// Whether a field path (`position[1]`, `counter_values[0]`, `a.b`) exists in `schema`.
fn schema_has(schema: &Json, path: &str) -> bool {
    let mut s = schema;
    for part in path.split('.') {
        let (name, indexed) = match part.find('[') {
            Some(i) => (&part[..i], true),
            None => (part, false),
        };
        let Some(p) = s["properties"].get(name) else {
            return false;
        };
        s = if indexed {
            if p["type"] != "array" {
                return false;
            }
            &p["items"]
        } else {
            p
        };
    }
    true
}

#[test]
fn layout_field_paths_are_checked_for_real() {
    let schema = serde_json::json!({
        "type": "object",
        "properties": {
            "position": { "type": "array", "items": { "type": "number" } },
            "mode_name": { "type": "string" },
        }
    });
    assert!(schema_has(&schema, "position[3]"));
    assert!(schema_has(&schema, "mode_name"));
    assert!(!schema_has(&schema, "mode_name[0]"));
    assert!(!schema_has(&schema, "velocity[0]"));
    let paths = layout_paths("balancer");
    let js = paths
        .iter()
        .find(|(t, _)| t == "/BALANCER/JOINT_STATE")
        .expect("the balancer layout plots joint states");
    assert!(js.1.iter().any(|f| f == "position[1]"), "{js:?}");
    assert!(
        paths.iter().any(|(t, _)| t == "/BALANCER/SETPOINT"),
        "desired joints"
    );
    assert!(
        paths.iter().any(|(t, _)| t == "/BALANCER/STATUS/driver"),
        "driver status"
    );
}

#[test]
fn every_layout_names_only_topics_and_fields_its_robot_has() {
    let db = spine::inspect::type_db(&[]).expect("types");
    for robot in ["balancer", "arm2", "arm3", "ur5e"] {
        let ch = spine::msg::Channels::for_robot(robot);
        let lcm_topics = [
            (ch.joint_state(), "spine.joint_state_t"),
            (ch.setpoint(), "spine.setpoint_t"),
            (ch.motor_command(), "spine.motor_command_t"),
            (ch.status("driver"), "spine.status_t"),
            (ch.status("foxglove"), "spine.status_t"),
        ];
        for (topic, fields) in layout_paths(robot) {
            let lcm = lcm_topics
                .iter()
                .find(|(c, _)| spine::bridge::core::topic_of(c) == topic);
            let schema = match lcm {
                Some((_, ty)) => spine_lcmgen::json_schema::json_schema(&db, ty)
                    .unwrap_or_else(|e| panic!("schema of {ty}: {e}")),
                None => {
                    let frames = [
                        format!("/{}/TRANSFORMS", ch.prefix),
                        format!("/{}/robot_description", ch.prefix),
                    ];
                    assert!(
                        frames.contains(&topic),
                        "{robot}.json names {topic}: no such topic"
                    );
                    assert!(
                        fields.is_empty(),
                        "{robot}.json: fields of {topic}: {fields:?}"
                    );
                    continue;
                }
            };
            for f in fields {
                assert!(
                    schema_has(&schema, &f),
                    "{robot}.json: {topic} has no field {f}"
                );
            }
        }
    }
}

/// A setpoint as the bridge serves it: the JSON a client publishes.
fn setpoint_json(q: f64) -> String {
    let db = spine::inspect::type_db(&[]).expect("types");
    let sp = spine::msg::setpoint_t {
        seq: 7,
        mode: spine::msg::setpoint_t::MODE_TRACK,
        num_joints: 1,
        names: vec!["x".into()],
        q: vec![q],
        qd: vec![0.0],
        qdd: vec![0.0],
        ..Default::default()
    };
    let bytes = sp.encode().expect("encode");
    let (_, v) = spine::inspect::decode(&db, &bytes).expect("decode");
    v.to_json().to_string()
}

/// The `BALANCER/SETPOINT` events of the log.
fn setpoint_events(log: &Path) -> Vec<Vec<u8>> {
    let mut r = LogReader::open(log).expect("open the log");
    let mut out = Vec::new();
    while let Some(ev) = r.next_event().expect("read the log") {
        if ev.channel == "BALANCER/SETPOINT" {
            out.push(ev.data);
        }
    }
    out
}

#[test]
fn clients_publish_only_signed_and_only_through_a_bridge_with_keys() {
    ensure_ws_protocol().expect("@foxglove/ws-protocol from npm");
    let keys = common::keys::Keys::new();
    let s = Session::new("foxpub");
    let logger = s.logger("60");
    // no keys: the server offers no publishing, and what a client sends anyway is refused
    let plain = s.spawn(
        "foxglove",
        &["foxglove", "--robot", "balancer", "--duration-s", "60"],
    );
    wait_serving(&s, "foxglove");
    let rec = s.dir.join("publish-plain.json");
    let body = setpoint_json(0.25);
    let c = spawn_client(
        &s.ns,
        "publish",
        URL,
        &rec,
        1.5,
        &["/BALANCER/SETPOINT", "spine.setpoint_t", &body],
    );
    let refused = finish_client(c, &rec);
    let caps = refused["server"]["capabilities"].to_string();
    assert!(
        !caps.contains("clientPublish"),
        "offered publishing without keys: {caps}"
    );
    // the SDK itself answers a client that publishes to a server without the capability
    let said = refused["statuses"].to_string();
    assert!(
        said.contains("does not support clientPublish"),
        "no refusal sent back: {refused}"
    );
    interrupt(&plain);
    s.wait(vec![plain]);
    // with --allow-publish and the operator's key: signed onto the bus
    let signed = s.spawn(
        "foxglove-signed",
        &[
            "foxglove",
            "--robot",
            "balancer",
            "--bind",
            "127.0.0.1:8766",
            "--allow-publish",
            "--keys",
            &keys.path("operator"),
            "--duration-s",
            "60",
        ],
    );
    wait_serving(&s, "foxglove-signed");
    let rec = s.dir.join("publish-signed.json");
    let body = setpoint_json(0.5);
    let c = spawn_client(
        &s.ns,
        "publish",
        "ws://127.0.0.1:8766",
        &rec,
        1.5,
        &["/BALANCER/SETPOINT", "spine.setpoint_t", &body],
    );
    let accepted = finish_client(c, &rec);
    assert!(
        accepted["server"]["capabilities"]
            .to_string()
            .contains("clientPublish"),
        "{accepted}"
    );
    assert!(
        !accepted["statuses"].to_string().contains("refused"),
        "refused: {accepted}"
    );
    std::thread::sleep(Duration::from_millis(300));
    s.stop(vec![signed], logger);
    let events = setpoint_events(&s.log);
    assert_eq!(
        events.len(),
        1,
        "one setpoint on the bus, the signed one:\n{}",
        logs(&s.dir)
    );
    let env = spine::auth::signed_t::decode(&events[0]).expect("a signed_t envelope");
    assert_eq!(env.key_id, keys.key_id("operator"));
    let sp = spine::msg::setpoint_t::decode(&env.payload).expect("a setpoint inside");
    assert_eq!((sp.q.clone(), sp.seq), (vec![0.5], 7));
}

#[test]
fn hostile_options_get_clear_errors_before_anything_opens() {
    use common::cli::run_isolated;
    for rate in ["nan", "-1", "0", "1e9", "inf"] {
        run_isolated(&["foxglove", "--max-rate-hz", rate]).fails_with(1, &["--max-rate-hz"]);
    }
    for bind in ["nowhere", "127.0.0.1", "127.0.0.1:99999", ":8765"] {
        run_isolated(&["foxglove", "--bind", bind]).fails_with(1, &["ADDR:PORT"]);
    }
    run_isolated(&["foxglove", "--channels", "(BALANCER"])
        .fails_with(1, &["--channels", "not a regular expression"]);
    run_isolated(&["foxglove", "--allow-publish"]).fails_with(1, &["--allow-publish needs --keys"]);
    run_isolated(&["foxglove", "--types", "/nonexistent/x.lcm"])
        .fails_with(1, &["/nonexistent/x.lcm"]);
}

#[test]
fn launch_files_offer_the_bridge_as_an_optional_process() {
    use common::cli::run_isolated;
    for file in ["balancer", "balancer-signed", "launch/ur5e.toml"] {
        run_isolated(&[
            "launch",
            file,
            "--with",
            "nope",
            "--run-dir",
            "/nonexistent",
        ])
        .fails_with(1, &["--with nope", "it has: foxglove"]);
    }
}
