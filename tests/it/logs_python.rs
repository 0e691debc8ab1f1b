//! Python interop of the log tools (issue 6, acceptance 2): messages of every spine type,
//! built and encoded by Python (`lcm` from PyPI, in a venv under target/) with classes
//! from `/usr/bin/lcm-gen -p lcmtypes/*.lcm`, published inside a private network
//! namespace, recorded by `spine logger` and decoded by `spine log dump`: every field of
//! every message must come back exactly (floats bit for bit, incl. −0, NaN, ±inf,
//! subnormals; integer extremes; UTF-8 strings; nested structs).
//!
//! The venv is made outside the namespace (pip needs PyPI). If it cannot be made, the
//! test says so on stderr ("SKIPPED: …") and passes; nothing else is skipped.

use crate::common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::netns::reexec_in_private_netns;
use common::python::{ensure_venv, py, root};
use common::spine_bin;
use spine::lcm::Lcm;

const PY: &str = r##"
import json, math, random, sys, time
mode, gen_dir, expected_path = sys.argv[1], sys.argv[2], sys.argv[3]
sys.path.insert(0, gen_dir)

if mode == "publish":
    import lcm
    from spine import (joint_state_t, motor_command_t, setpoint_t, status_t, estop_t,
                       encoder_t, deputy_orders_t, deputy_proc_order_t)
    rnd = random.Random(6)
    SPECIAL = [0.0, -0.0, 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
               -1e300, math.pi, 0.1, float("nan"), float("inf"), float("-inf")]
    def f64():
        if rnd.random() < 0.25:
            return rnd.choice(SPECIAL)
        return rnd.uniform(-1.0, 1.0) * 10.0 ** rnd.randint(-30, 30)
    def ints(bits):
        lo, hi = -(1 << (bits - 1)), (1 << (bits - 1)) - 1
        return lambda: rnd.choice([lo, hi, 0, -1]) if rnd.random() < 0.25 else rnd.randint(lo, hi)
    i8, i32, i64 = ints(8), ints(32), ints(64)
    STRS = ["", "a", "ünï ✓ 日本", 'with "quotes", commas,\n and a newline', "tab\there"]
    def s():
        return rnd.choice(STRS) + str(rnd.randint(0, 999))
    def boolean():
        return rnd.random() < 0.5

    SPECS = {
        "joint_state_t": [("utime", i64), ("seq", i64), ("source_id", i64), ("session_id", i64),
                          ("#num_joints", ["names:s", "position:f", "velocity:f",
                                           "acceleration:f", "effort:f", "status:i32"]),
                          ("applied_seq", i64), ("applied_source_id", i64)],
        "motor_command_t": [("utime", i64), ("seq", i64), ("source_id", i64),
                            ("session_id", i64), ("state_seq", i64), ("reference", i8),
                            ("setpoint_source_id", i64), ("setpoint_seq", i64),
                            ("setpoint_t_s", f64), ("extrapolation_s", f64), ("t_s", f64),
                            ("dt_s", f64), ("mode", i8),
                            ("#num_joints", ["value:f"]), ("#num_inner", ["k4:f", "qdd_ref:f"])],
        "setpoint_t": [("utime", i64), ("seq", i64), ("source_id", i64), ("mode", i8),
                       ("t_s", f64), ("#num_joints", ["names:s", "q:f", "qd:f", "qdd:f"]),
                       ("target", f64)],
        "status_t": [("utime", i64), ("seq", i64), ("source_id", i64), ("role", s), ("name", s),
                     ("mode", i8), ("mode_name", s), ("faults", i32), ("reason", s),
                     ("loop_period_us", f64), ("loop_jitter_us", f64), ("compute_us_mean", f64),
                     ("compute_us_max", f64), ("missed_deadlines", i64),
                     ("#num_counters", ["counter_names:s", "counter_values:i64"])],
        "estop_t": [("utime", i64), ("seq", i64), ("source_id", i64), ("asserted", boolean),
                    ("reason", s)],
        "encoder_t": [("utime", i64), ("seq", i64), ("source_id", i64), ("sample_utime", i64),
                      ("counter_bits", i8),
                      ("#num_channels", ["names:s", "raw_count:i64", "wraps:i32",
                                         "counts_per_rev:i32", "gear_ratio:f"])],
    }
    ELEM = {"s": s, "f": f64, "i32": i32, "i64": i64}
    CLASSES = {"joint_state_t": joint_state_t, "motor_command_t": motor_command_t,
               "setpoint_t": setpoint_t, "status_t": status_t, "estop_t": estop_t,
               "encoder_t": encoder_t}

    def build(name):
        obj, val = CLASSES[name](), {}
        for field, gen in SPECS[name]:
            if field.startswith("#"):
                n = rnd.randint(0, 5)
                setattr(obj, field[1:], n)
                val[field[1:]] = n
                for arr in gen:
                    a, kind = arr.split(":")
                    xs = [ELEM[kind]() for _ in range(n)]
                    setattr(obj, a, xs)
                    val[a] = xs
            else:
                x = gen()
                setattr(obj, field, x)
                val[field] = x
        return obj, val

    def build_orders():
        o, v = deputy_orders_t(), {}
        for f, g in [("utime", i64), ("seq", i64), ("source_id", i64), ("launch_id", i64),
                     ("sheriff", s), ("host", s)]:
            x = g(); setattr(o, f, x); v[f] = x
        o.num_procs = rnd.randint(0, 3); v["num_procs"] = o.num_procs
        o.procs, v["procs"] = [], []
        for _ in range(o.num_procs):
            p, pv = deputy_proc_order_t(), {}
            p.name = s(); pv["name"] = p.name
            p.num_args = rnd.randint(0, 3); pv["num_args"] = p.num_args
            p.args = [s() for _ in range(p.num_args)]; pv["args"] = p.args
            p.run = boolean(); pv["run"] = p.run
            p.respawn = boolean(); pv["respawn"] = p.respawn
            p.generation = i32(); pv["generation"] = p.generation
            p.rt_priority = i8(); pv["rt_priority"] = p.rt_priority
            o.procs.append(p); v["procs"].append(pv)
        return o, v

    lc = lcm.LCM()
    with open(expected_path, "w") as out:
        for k in range(50):
            for name in list(SPECS) + ["deputy_orders_t"]:
                obj, val = build_orders() if name == "deputy_orders_t" else build(name)
                channel = "PY/" + name
                lc.publish(channel, obj.encode())
                out.write(json.dumps({"channel": channel, "type": "spine." + name,
                                      "data": val}) + "\n")
                time.sleep(0.0005)
    print("published", 50 * (len(SPECS) + 1))

else:  # compare: expected.jsonl against spine's dump (argv[4])
    exp = [json.loads(l) for l in open(expected_path)]
    got = [json.loads(l) for l in open(sys.argv[4])]
    fields = 0
    def same(e, g, path):
        global fields
        if isinstance(e, bool):
            ok = g is e
        elif isinstance(e, float):
            if math.isnan(e):
                ok = g == "NaN"
            elif math.isinf(e):
                ok = g == ("inf" if e > 0 else "-inf")
            else:
                ok = isinstance(g, (int, float)) and not isinstance(g, bool) and float(g) == e \
                    and math.copysign(1.0, float(g)) == math.copysign(1.0, e)
        elif isinstance(e, int):
            ok = isinstance(g, int) and not isinstance(g, bool) and g == e
        elif isinstance(e, str):
            ok = g == e
        elif isinstance(e, list):
            if not isinstance(g, list) or len(g) != len(e):
                sys.exit("%s: length %r vs %r" % (path, e, g))
            for i, (a, b) in enumerate(zip(e, g)):
                same(a, b, "%s[%d]" % (path, i))
            return
        elif isinstance(e, dict):
            if not isinstance(g, dict) or set(g) != set(e):
                sys.exit("%s: members %r vs %r" % (path, sorted(e), sorted(g or {})))
            for k in e:
                same(e[k], g[k], path + "." + k)
            return
        else:
            ok = False
        fields += 1
        if not ok:
            sys.exit("%s: expected %r, spine gave %r" % (path, e, g))
    if len(exp) != len(got):
        sys.exit("%d messages published, %d dumped" % (len(exp), len(got)))
    for i, (e, g) in enumerate(zip(exp, got)):
        if g.get("channel") != e["channel"] or g.get("type") != e["type"]:
            sys.exit("message %d: %r/%r vs %r/%r" % (i, e["channel"], e["type"],
                                                     g.get("channel"), g.get("type")))
        same(e["data"], g.get("data"), "%d:%s" % (i, e["type"]))
    print("exact: %d messages, %d fields" % (len(exp), fields))
"##;

fn file_len(p: &Path) -> u64 {
    std::fs::metadata(p).map(|m| m.len()).unwrap_or(0)
}

#[test]
fn python_lcm_messages_logged_by_spine_decode_exactly() {
    const NAME: &str = "python_lcm_messages_logged_by_spine_decode_exactly";
    if !common::netns::inside() {
        if let Err(why) = ensure_venv() {
            eprintln!("SKIPPED {NAME}: no Python lcm module: {why}");
            return;
        }
    }
    if !reexec_in_private_netns(module_path!(), NAME) {
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir").keep();
    let gen = dir.join("gen");
    std::fs::create_dir_all(&gen).expect("mkdir");
    let mut lcm_gen = Command::new("/usr/bin/lcm-gen");
    lcm_gen.arg("-p").arg("--ppath").arg(&gen);
    for e in std::fs::read_dir(root().join("lcmtypes")).expect("lcmtypes") {
        let p = e.expect("entry").path();
        if p.extension().is_some_and(|x| x == "lcm") {
            lcm_gen.arg(p);
        }
    }
    let st = lcm_gen.status().expect("run /usr/bin/lcm-gen");
    assert!(st.success(), "lcm-gen -p failed");
    let script = dir.join("interop.py");
    std::fs::write(&script, PY).expect("script");
    let log = dir.join("py.lcmlog");
    let logger = Command::new(spine_bin())
        .args(["logger", "--channels", "PY/.*|T/PROBE", "--out"])
        .arg(&log)
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn spine logger");
    let lcm = Lcm::new(None).expect("lcm");
    let t = Instant::now();
    while file_len(&log) == 0 {
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "logger did not start"
        );
        lcm.publish_raw("T/PROBE", b"probe").expect("probe");
        std::thread::sleep(Duration::from_millis(30));
    }
    let expected = dir.join("expected.jsonl");
    let out = Command::new(py())
        .arg(&script)
        .args(["publish"])
        .arg(&gen)
        .arg(&expected)
        .env("LCM_DEFAULT_URL", "udpm://239.255.76.67:7667?ttl=0")
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "python publisher: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::thread::sleep(Duration::from_millis(300));
    let st = Command::new("kill")
        .args(["-TERM", &logger.id().to_string()])
        .status()
        .expect("kill");
    assert!(st.success());
    let mut logger = logger;
    assert!(logger.wait().expect("wait").success(), "logger exit");
    let dump = dir.join("dump.jsonl");
    let o = Command::new(spine_bin())
        .args(["log", "dump", "--channel", "PY/.*", "-o"])
        .arg(&dump)
        .arg(&log)
        .output()
        .expect("spine log dump");
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let out = Command::new(py())
        .arg(&script)
        .args(["compare"])
        .arg(&gen)
        .arg(&expected)
        .arg(&dump)
        .output()
        .expect("run python compare");
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "python compare: {said}");
    assert!(said.contains("exact: 350 messages"), "{said}");
    eprintln!("{said}");
}
