//! The datagram guard against real malformed datagrams, in private network namespaces:
//! * the kernel filter keeps exactly what `spine_wire::classify` accepts (every edge and
//!   thousands of grammar datagrams, sent through a real socket);
//! * well-formed messages up to 1 MiB from liblcm's C publisher and from Python's `lcm`
//!   arrive byte for byte, and nothing is counted as dropped;
//! * both liblcm 1.3.1 crashes (a channel without NUL after a stale buffer, and
//!   lcm-proj/lcm#628's wrapping fragment offset), sent at every role (driver sim with and
//!   without keys, controller, brain, logger, spy, deputy, launch), leave every process
//!   alive, the balancer upright, and each process counts exactly what was sent;
//! * a 60 s datagram fuzzer against a running balancer, with liblcm's logger under
//!   valgrind: no crash, no memory error, the balancer upright, and a control publisher's
//!   messages all delivered;
//! * the negative control: with the guard off, the same datagram kills the logger.

use crate::common;

use std::collections::HashMap;
use std::net::{Ipv4Addr, SocketAddrV4, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::keys::Keys;
use common::netns::reexec_in_private_netns;
use common::python::{ensure_venv, py};
use common::spine_bin;
use common::stack::{interrupt, logs, root, wait_all, Session};
use rand::SeedableRng;
use spine::analysis::{self, Run};
use spine::msg::Channels;
use spine_sim::arm3::Q_U;
use spine_wire::gen::Grammar;
use spine_wire::udpm::{fragment_datagram, short_datagram};

fn group_socket(port: u16) -> UdpSocket {
    // SO_REUSEADDR is not needed: each socket binds its own port below
    let s = UdpSocket::bind(SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, port)).expect("bind");
    s.join_multicast_v4(&Ipv4Addr::new(239, 255, 76, 99), &Ipv4Addr::UNSPECIFIED)
        .expect("join");
    s.set_read_timeout(Some(Duration::from_secs(2)))
        .expect("timeout");
    s
}

#[test]
fn kernel_filter_keeps_exactly_what_classify_accepts() {
    if !reexec_in_private_netns(
        module_path!(),
        "kernel_filter_keeps_exactly_what_classify_accepts",
    ) {
        return;
    }
    // two receivers on two ports, the same datagrams sent to both
    let (plain_port, guarded_port) = (7791, 7792);
    let plain = group_socket(plain_port);
    let guarded = group_socket(guarded_port);
    spine::lcm::guard::attach_guard(&guarded).expect("attach the guard");
    let tx = UdpSocket::bind("0.0.0.0:0").expect("sender");
    tx.set_multicast_ttl_v4(0).expect("ttl 0");
    let group = Ipv4Addr::new(239, 255, 76, 99);
    let mut corpus: Vec<Vec<u8>> = vec![Vec::new(), b"LC02".to_vec(), b"LC02\0\0\0\0".to_vec()];
    for n in [0usize, 1, 62, 63, 64, 65, 300] {
        let ch = "c".repeat(n);
        corpus.push(short_datagram(1, &ch, b"body"));
        let mut cut = short_datagram(1, &ch, b"");
        cut.pop();
        corpus.push(cut);
    }
    corpus.push(fragment_datagram(
        3,
        100_000,
        0xFFFF_FFF0,
        1,
        3,
        &[0x41; 64],
    ));
    corpus.push(fragment_datagram(3, 100_000, 99_936, 1, 3, &[0x41; 64]));
    corpus.push(fragment_datagram(3, 100_000, 99_937, 1, 3, &[0x41; 64]));
    let grammar = Grammar::new(&["BALANCER/MOTOR_COMMAND"]);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1414);
    while corpus.len() < 3000 {
        corpus.extend(grammar.burst(&mut rng));
    }
    let mut buf = vec![0u8; 70_000];
    let (mut kept, mut dropped) = (0, 0);
    for (k, d) in corpus.iter().enumerate() {
        // each datagram, then a well-formed sentinel: what the guarded socket holds
        // before the sentinel is what the filter kept of the datagram
        let sentinel = short_datagram(k as u32, "SENTINEL", &(k as u64).to_be_bytes());
        for port in [plain_port, guarded_port] {
            tx.send_to(d, SocketAddrV4::new(group, port)).expect("send");
            tx.send_to(&sentinel, SocketAddrV4::new(group, port))
                .expect("send");
        }
        let n = plain
            .recv(&mut buf)
            .expect("the plain socket gets every datagram");
        assert_eq!(&buf[..n], &d[..], "datagram {k} arrived unchanged");
        let n = plain.recv(&mut buf).expect("sentinel");
        assert_eq!(&buf[..n], &sentinel[..]);
        let n = guarded.recv(&mut buf).expect("guarded socket");
        let ok = spine_wire::classify(d).is_ok();
        if ok {
            assert_eq!(&buf[..n], &d[..], "well-formed datagram {k} kept");
            let n = guarded.recv(&mut buf).expect("sentinel");
            assert_eq!(&buf[..n], &sentinel[..]);
            kept += 1;
        } else {
            assert_eq!(
                &buf[..n],
                &sentinel[..],
                "malformed datagram {k} ({:?}) dropped",
                spine_wire::classify(d).err()
            );
            dropped += 1;
        }
    }
    eprintln!("kernel filter: {kept} kept, {dropped} dropped, as classify says");
    assert!(
        kept > 300 && dropped > 500,
        "{kept} kept, {dropped} dropped"
    );
}

const BIG_SIZES: [usize; 10] = [
    0,
    1,
    1400,
    65_400,
    65_487,
    65_488,
    130_974,
    200_001,
    500_000,
    1 << 20,
];

fn pattern(size: usize, salt: u8) -> Vec<u8> {
    (0..size)
        .map(|i| ((i as u64 * 2_654_435_761) >> 13) as u8 ^ salt)
        .collect()
}

const PY_PUBLISH: &str = r#"
import sys, time, lcm
sizes = [int(s) for s in sys.argv[1].split(",")]
lc = lcm.LCM()
for n in sizes:
    data = bytes((((i * 2654435761) >> 13) & 0xFF) ^ 0x5A for i in range(n))
    lc.publish("BIG/PY", data)
    time.sleep(0.05)
"#;

#[test]
fn well_formed_messages_up_to_1_mib_arrive_intact() {
    const NAME: &str = "well_formed_messages_up_to_1_mib_arrive_intact";
    if !common::netns::inside() {
        ensure_venv().unwrap_or_else(|why| panic!("Python's lcm is needed here: {why}"));
    }
    if !reexec_in_private_netns(module_path!(), NAME) {
        return;
    }
    // a 1 MiB message is 17 datagrams in one burst: the receive buffer must hold them
    let rmem_max: usize = std::fs::read_to_string("/proc/sys/net/core/rmem_max")
        .ok()
        .and_then(|t| t.trim().parse().ok())
        .unwrap_or(0);
    let sizes: Vec<usize> = BIG_SIZES
        .iter()
        .copied()
        .filter(|n| *n <= rmem_max / 3)
        .collect();
    if sizes.len() < BIG_SIZES.len() {
        eprintln!(
            "net.core.rmem_max = {rmem_max}: messages above {} bytes left out",
            rmem_max / 3
        );
    }
    let url = format!("udpm://239.255.76.67:7667?ttl=0&recv_buf_size={rmem_max}");
    let mut rx = spine::lcm::Lcm::new(Some(&url)).expect("lcm");
    let (sub, q) = rx.subscribe_raw_channel("BIG/.*", 100).expect("subscribe");
    let tx = spine::lcm::Lcm::new(None).expect("lcm");
    for &n in &sizes {
        tx.publish_raw("BIG/C", &pattern(n, 0xC3)).expect("publish");
        // the receive buffer holds one large message at a time
        let t = Instant::now();
        while q.is_empty() && t.elapsed() < Duration::from_secs(2) {
            rx.handle_timeout(Duration::from_millis(20))
                .expect("handle");
        }
    }
    let list: Vec<String> = sizes.iter().map(ToString::to_string).collect();
    let mut python = Command::new(py())
        .args(["-c", PY_PUBLISH, &list.join(",")])
        .stdin(Stdio::null())
        .spawn()
        .expect("python publisher");
    let t = Instant::now();
    while q.len() < 2 * sizes.len() && t.elapsed() < Duration::from_secs(20) {
        rx.handle_timeout(Duration::from_millis(20))
            .expect("handle");
    }
    assert!(python.wait().expect("python").success(), "python publisher");
    let mut got: HashMap<String, Vec<Vec<u8>>> = HashMap::new();
    while let Ok(m) = q.try_recv() {
        got.entry(m.channel).or_default().push(m.msg);
    }
    for (ch, salt) in [("BIG/C", 0xC3u8), ("BIG/PY", 0x5A)] {
        let msgs = got.get(ch).cloned().unwrap_or_default();
        let lens: Vec<usize> = msgs.iter().map(Vec::len).collect();
        assert_eq!(lens, sizes, "{ch}: every message, in order");
        for m in &msgs {
            assert!(
                *m == pattern(m.len(), salt),
                "{ch}: {} bytes intact",
                m.len()
            );
        }
    }
    assert_eq!(sub.stats().dropped(), 0);
    let counters: HashMap<&str, i64> = spine::lcm::guard::counters().into_iter().collect();
    assert_eq!(counters.get("guard_enabled"), Some(&1));
    assert!(counters.get("guard_sockets").is_some_and(|n| *n >= 1));
    for name in ["guard_dropped", "guard_socket_drops"] {
        assert_eq!(
            counters.get(name),
            Some(&0),
            "valid traffic is never dropped: {counters:?}"
        );
    }
}

/// `spine chaos datagrams ARGS` in the session's namespace, waited for.
fn chaos(s: &Session, args: &[&str]) {
    let mut a = vec!["chaos", "datagrams", "--robot", "balancer"];
    a.extend_from_slice(args);
    let c = s.spawn("chaos", &a);
    wait_all(vec![c], &s.dir);
}

const ATTACKED: [&str; 6] = [
    "BALANCER/MOTOR_COMMAND",
    "BALANCER/JOINT_STATE",
    "BALANCER/SETPOINT",
    "ARM3/MOTOR_COMMAND",
    "SPINE/DEPUTY/ORDERS",
    "SPINE/DEPUTY/INFO",
];
const UNTERMINATED_PER_CHANNEL: usize = 20;
const FRAGMENTS_PER_CHANNEL: usize = 50;

/// Both reproductions on every attacked channel; returns the malformed datagrams sent
/// (unterminated channels, wrapping fragment offsets). A first malformed datagram makes
/// every process open its counting socket, so that the rest are counted by reason.
fn attack_every_channel(s: &Session) -> (i64, i64) {
    chaos(
        s,
        &[
            "--attack",
            "unterminated-channel",
            "--channel",
            "WARM/UP",
            "--count",
            "1",
        ],
    );
    std::thread::sleep(Duration::from_millis(500));
    for ch in ATTACKED {
        let (u, f) = (
            UNTERMINATED_PER_CHANNEL.to_string(),
            FRAGMENTS_PER_CHANNEL.to_string(),
        );
        chaos(
            s,
            &[
                "--attack",
                "unterminated-channel",
                "--channel",
                ch,
                "--count",
                &u,
                "--rate-hz",
                "200",
            ],
        );
        chaos(
            s,
            &[
                "--attack",
                "fragment-offset",
                "--channel",
                ch,
                "--count",
                &f,
                "--rate-hz",
                "200",
            ],
        );
    }
    (
        (ATTACKED.len() * UNTERMINATED_PER_CHANNEL) as i64,
        (ATTACKED.len() * FRAGMENTS_PER_CHANNEL) as i64,
    )
}

/// The guard's line in a process's output (printed at exit).
fn guard_line(log: &Path) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    text.lines()
        .rev()
        .find(|l| l.contains("guard:"))
        .unwrap_or_else(|| panic!("no guard line in {}:\n{text}", log.display()))
        .to_owned()
}

fn assert_upright(run: &Run, what: &str) {
    let (tilt, settle, _) = analysis::balancer_metrics(run, 0.01);
    let last = run.states.last().expect("states");
    eprintln!(
        "{what}: max tilt {tilt:.4} rad, settling {settle:?} s, {} states, {} commands",
        run.states.len(),
        run.commands.len()
    );
    assert!(tilt < 0.3, "{what}: max tilt {tilt} rad");
    assert!(
        last.q[1].abs() < 0.02 && last.q[2].abs() < 0.02,
        "{what}: upright at the end: {:?}",
        last.q
    );
    assert!(
        run.commands.len() as f64 > 0.8 * run.states.len() as f64,
        "{what}: the controller answered through it"
    );
}

#[test]
fn both_liblcm_crashes_sent_at_every_role_leave_every_process_alive() {
    let _g = common::stack_lock();
    let s = Session::new("guard");
    let keys = Keys::new();
    let run_dir = s.dir.join("run");
    let deputy_logs = s.dir.join("deputy");
    let deputy = s.spawn(
        "deputy",
        &[
            "deputy",
            "--host",
            "h1",
            "--log-dir",
            deputy_logs.to_str().expect("utf8"),
        ],
    );
    std::thread::sleep(Duration::from_millis(300));
    let launch = s.spawn(
        "launch",
        &[
            "launch",
            "tests/launch/guard.toml",
            "--no-summary",
            "--run-folder",
            run_dir.to_str().expect("utf8"),
        ],
    );
    std::thread::sleep(Duration::from_millis(500));
    let driver = s.spawn(
        "driver",
        &[
            "driver",
            "sim",
            "--robot",
            "balancer",
            "--q0=0,0.1,0.1,0",
            "--run-s",
            "8",
            "--duration-s",
            "20",
        ],
    );
    let mut signed_args = vec![
        "driver".to_owned(),
        "sim".into(),
        "--robot".into(),
        "arm3".into(),
        format!("--q0={}", common::csv(&Q_U)),
        "--duration-s".into(),
        "9".into(),
    ];
    signed_args.extend(keys.driver_args());
    let signed: Vec<&str> = signed_args.iter().map(String::as_str).collect();
    let signed_driver = s.spawn("driver-signed", &signed);
    let controller = s.spawn(
        "controller",
        &["controller", "lqr_derived", "--robot", "balancer"],
    );
    let brain = s.spawn(
        "brain",
        &["brain", "--robot", "balancer", "--scenario", "stand:12"],
    );
    std::thread::sleep(Duration::from_secs(2));
    let (unterminated, wrapped) = attack_every_channel(&s);
    // the launch ends the logger and the spy at 11 s; then the rest
    wait_all(vec![launch, driver, signed_driver], &s.dir);
    for c in [&controller, &brain, &deputy] {
        interrupt(c);
    }
    wait_all(vec![controller, brain, deputy], &s.dir);

    let log = run_dir.join("run.lcmlog");
    let run = Run::from_log(&log, &Channels::for_robot("balancer")).expect("balancer run");
    assert_upright(&run, "balancer under attack");
    let arm3 = Run::from_log(&log, &Channels::for_robot("arm3")).expect("arm3 run");
    for (run, who) in [
        (&run, "driver"),
        (&run, "controller"),
        (&run, "brain"),
        (&run, "logger"),
        (&arm3, "driver"),
    ] {
        let c = |n: &str| run.counter(who, n);
        assert_eq!(c("guard_enabled"), Some(1), "{who}");
        // the warm-up datagram is counted too when the process's counting socket was
        // open before it (after an earlier drop, e.g. a receive buffer overflow)
        let u = c("guard_dropped_unterminated_channel").unwrap_or(-1);
        assert!(
            (unterminated..=unterminated + 1).contains(&u)
                && c("guard_dropped_offset_beyond_message") == Some(wrapped),
            "{who} counts what was sent: {u} of {unterminated}, {:?} of {wrapped}\n{}",
            c("guard_dropped_offset_beyond_message"),
            logs(&s.dir)
        );
        assert_eq!(c("guard_refused_data_size"), Some(0), "{who}");
        assert!(
            c("guard_socket_drops").is_some_and(|n| n > unterminated + wrapped),
            "{who}: the kernel counts the warm-up too: {:?}",
            c("guard_socket_drops")
        );
    }
    let want: Vec<String> = [unterminated, unterminated + 1]
        .iter()
        .map(|u| format!("unterminated_channel {u}, offset_beyond_message {wrapped})"))
        .collect();
    for log in [
        s.dir.join("deputy.log"),
        s.dir.join("launch.log"),
        deputy_logs.join("spy.log"),
    ] {
        let line = guard_line(&log);
        assert!(
            want.iter().any(|w| line.contains(w.as_str())),
            "{}: {line}",
            log.display()
        );
    }
}

/// spine's logger under valgrind for `secs`, recording the deputy channels; valgrind's
/// report goes to the returned file.
fn spawn_logger_under_valgrind(s: &Session, secs: &str) -> (Child, PathBuf) {
    // spine's logger (and liblcm in it) under valgrind: every datagram that gets past the
    // guard goes through liblcm's parser there; it records the deputy channels the
    // grammar aims at (little to write). Memcheck looks for what AddressSanitizer would:
    // reads and writes outside live memory. Uninitialised bytes are not errors here:
    // liblcm completes a fragmented message when it has counted enough fragments, so a
    // duplicated fragment delivers a message whose holes are whatever the heap held
    // (SECURITY.md, "What the guard cannot close"), which a stateless filter cannot see.
    let vg = s.dir.join("valgrind.txt");
    let vg_log = format!("--log-file={}", vg.display());
    let vg_out = s.dir.join("valgrind.lcmlog");
    let mut vg_cmd = s.ns.command("valgrind");
    vg_cmd
        .args([
            "--error-exitcode=99",
            "--quiet",
            "--undef-value-errors=no",
            &vg_log,
        ])
        .arg(spine_bin())
        .args([
            "logger",
            "--out",
            vg_out.to_str().expect("utf8"),
            "--channels",
            "SPINE/.*",
            "--duration-s",
            secs,
        ])
        .current_dir(root())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(s.dir.join("valgrind-logger.log")).expect("log"));
    let vg_logger: Child = vg_cmd
        .spawn()
        .expect("valgrind (Debian's valgrind package)");
    (vg_logger, vg)
}

/// A balancer standing for `secs` (the driver's commanded run `run_s`): driver,
/// controller and brain.
fn spawn_standing_balancer(s: &Session, run_s: &str, secs: &str) -> (Child, Child, Child) {
    let driver = s.spawn(
        "driver",
        &[
            "driver",
            "sim",
            "--robot",
            "balancer",
            "--q0=0,0.1,0.1,0",
            "--run-s",
            run_s,
            "--duration-s",
            secs,
        ],
    );
    let controller = s.spawn(
        "controller",
        &["controller", "lqr_derived", "--robot", "balancer"],
    );
    let brain = s.spawn(
        "brain",
        &[
            "brain",
            "--robot",
            "balancer",
            "--scenario",
            &format!("stand:{secs}"),
        ],
    );
    (driver, controller, brain)
}

/// The control publisher: 20 000 messages at 400 Hz on CONTROL, at real-time priority,
/// its output in control.log.
fn spawn_control_publisher(s: &Session) -> Child {
    // the control publisher: 20 000 messages at 400 Hz through the whole fuzz, all of
    // which must arrive. At real-time priority and with a receive buffer that holds more
    // than three of the fuzzer's 64 KiB datagrams, as a robot's process would be: UDP
    // loses what overflows a socket's buffer, guard or not.
    let control_log = std::fs::File::create(s.dir.join("control.log")).expect("log");
    s.ns.command("chrt")
        .args(["-f", "50"])
        .arg(spine_bin())
        .args([
            "demo",
            "pubsub",
            "--count",
            "20000",
            "--rate-hz",
            "400",
            "--prefix",
            "CONTROL",
            "--lcm-url",
            "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4194304",
        ])
        .stdin(Stdio::null())
        .stderr(control_log.try_clone().expect("clone"))
        .stdout(control_log)
        .spawn()
        .expect("control publisher")
}

#[test]
fn a_60_s_datagram_fuzzer_finds_no_crash_and_no_memory_error() {
    let _g = common::stack_lock();
    let fuzz_s = 60;
    let s = Session::new("fuzz");
    let secs = (fuzz_s + 12).to_string();
    let (vg_logger, vg) = spawn_logger_under_valgrind(&s, &secs);
    // the balancer's own record
    let log = s.log.clone();
    let logger = s.spawn(
        "logger",
        &[
            "logger",
            "--out",
            log.to_str().expect("utf8"),
            "--channels",
            "BALANCER/.*",
            "--duration-s",
            &secs,
        ],
    );
    std::thread::sleep(Duration::from_secs(3));
    let (driver, controller, brain) = spawn_standing_balancer(&s, &(fuzz_s + 6).to_string(), &secs);
    std::thread::sleep(Duration::from_secs(2));
    let control = spawn_control_publisher(&s);
    let fuzz_secs = fuzz_s.to_string();
    chaos(
        &s,
        &[
            "--duration-s",
            &fuzz_secs,
            "--rate-hz",
            "500",
            "--seed",
            "60",
        ],
    );
    wait_all(vec![control, driver], &s.dir);
    for c in [&controller, &brain] {
        interrupt(c);
    }
    wait_all(vec![controller, brain], &s.dir);
    std::thread::sleep(Duration::from_millis(300));
    interrupt(&logger);
    interrupt(&vg_logger);
    wait_all(vec![logger], &s.dir);
    let mut vg_logger = vg_logger;
    let st = vg_logger.wait().expect("valgrind");
    let report = std::fs::read_to_string(&vg).unwrap_or_default();
    assert!(
        st.success() && report.trim().is_empty(),
        "logger under valgrind: {st}\n{report}\n{}",
        logs(&s.dir)
    );
    let control = std::fs::read_to_string(s.dir.join("control.log")).unwrap_or_default();
    assert!(
        control.contains("sent 20000, received 20000 "),
        "every control message arrived: {control}"
    );
    let chaos_log = std::fs::read_to_string(s.dir.join("chaos.log")).unwrap_or_default();
    eprintln!("{}", chaos_log.trim());
    let run = Run::from_log(&log, &Channels::for_robot("balancer")).expect("run");
    assert_upright(&run, "balancer under the fuzzer");
    let dropped = run.counter("driver", "guard_dropped").unwrap_or(0);
    assert!(dropped > 10_000, "the driver's guard dropped {dropped}");
}

#[test]
fn without_the_guard_one_datagram_kills_the_logger() {
    let _g = common::stack_lock();
    let s = Session::new("noguard");
    let mut cmd = s.ns.command(spine_bin());
    cmd.args([
        "logger",
        "--out",
        s.log.to_str().expect("utf8"),
        "--duration-s",
        "6",
    ])
    .env("SPINE_LCM_GUARD", "off")
    .current_dir(root())
    .stdin(Stdio::null())
    .stdout(Stdio::null())
    .stderr(std::fs::File::create(s.dir.join("logger.log")).expect("log"));
    let mut logger = cmd.spawn().expect("logger");
    std::thread::sleep(Duration::from_millis(500));
    chaos(
        &s,
        &[
            "--attack",
            "fragment-offset",
            "--count",
            "50",
            "--rate-hz",
            "200",
        ],
    );
    let st = logger.wait().expect("wait");
    let text = std::fs::read_to_string(s.dir.join("logger.log")).unwrap_or_default();
    // this documents liblcm 1.3.1's bug (lcm-proj/lcm#628): if a fixed liblcm survives
    // it, this control no longer shows that the guard is needed
    assert!(
        !st.success(),
        "an unguarded logger survived lcm-proj/lcm#628's datagram ({st}): is liblcm patched?\n{text}"
    );
    assert!(text.contains("NOT guarded"), "{text}");
}

#[test]
fn receiving_before_subscribing_is_guarded_too() {
    if !reexec_in_private_netns(
        module_path!(),
        "receiving_before_subscribing_is_guarded_too",
    ) {
        return;
    }
    let counter = |name: &str| {
        spine::lcm::guard::counters()
            .into_iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| v)
    };
    let mut lcm = spine::lcm::Lcm::new(Some("udpm://239.255.76.67:7667?ttl=0")).expect("lcm");
    // liblcm opens its receive socket on the first handle as well as on a subscription
    lcm.handle_timeout(Duration::ZERO).expect("handle");
    assert_eq!(counter("guard_sockets"), Some(1));
    let (_sub, q) = lcm.subscribe_raw_channel("G/.*", 10).expect("subscribe");
    let tx = UdpSocket::bind("0.0.0.0:0").expect("sender");
    tx.set_multicast_ttl_v4(0).expect("ttl 0");
    let dest = SocketAddrV4::new(Ipv4Addr::new(239, 255, 76, 67), 7667);
    let mut cut = short_datagram(1, "G/X", b"");
    cut.pop(); // no NUL
    tx.send_to(&cut, dest).expect("send");
    // the watcher sees the drop and opens the counting socket; later drops are counted
    let t = Instant::now();
    while counter("guard_counting") != Some(1) && t.elapsed() < Duration::from_secs(3) {
        lcm.handle_timeout(Duration::from_millis(20))
            .expect("handle");
    }
    assert_eq!(counter("guard_socket_drops"), Some(1));
    std::thread::sleep(Duration::from_millis(100));
    for _ in 0..3 {
        tx.send_to(&cut, dest).expect("send");
    }
    tx.send_to(&short_datagram(2, "G/X", b"ok"), dest)
        .expect("send");
    let t = Instant::now();
    while q.is_empty() && t.elapsed() < Duration::from_secs(3) {
        lcm.handle_timeout(Duration::from_millis(20))
            .expect("handle");
    }
    assert_eq!(q.try_recv().map(|m| m.msg).ok(), Some(b"ok".to_vec()));
    let t = Instant::now();
    while counter("guard_dropped_unterminated_channel") != Some(3)
        && t.elapsed() < Duration::from_secs(3)
    {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(counter("guard_dropped_unterminated_channel"), Some(3));
    assert_eq!(counter("guard_dropped"), Some(3));
}
