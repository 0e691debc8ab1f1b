//! The serial backend against the emulated board over a Unix socket pair (a real byte
//! stream, no LCM), and against a scripted board for exact counter wraps: handshake,
//! telemetry conversion, and one test per injected protocol fault — each is detected,
//! counted, and ends in a safe state or recovery, never a panic.

use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use spine_drivers::board::{BoardCounters, EmulatedBoard, FaultPlan};
use spine_drivers::link::Link;
use spine_drivers::{Backend, HardwareConfig, Lifecycle, SerialBackend};
use spine_proto::{
    encode, flags, kind, result, Ack, Frame, FrameReader, HelloAck, Msg, Telemetry, MAX_CHANNELS,
    MAX_WIRE, PROTO_VERSION,
};
use spine_sim::ActuatorCommand;

fn hw() -> HardwareConfig {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/hardware/balancer-serial.toml");
    HardwareConfig::from_file(&p).expect("balancer-serial.toml")
}

fn plant() -> Box<dyn spine_sim::SimPlant> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/robots/balancer/plant.toml");
    spine_sim::config::plant_from_file(&p).expect("plant")
}

enum Ctl {
    Faults(FaultPlan),
    Reset,
    Silence(u64),
}

struct BoardThread {
    ctl: mpsc::Sender<Ctl>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<BoardCounters>>,
}

impl BoardThread {
    fn finish(mut self) -> BoardCounters {
        self.stop.store(true, Ordering::Relaxed);
        self.handle
            .take()
            .expect("joined once")
            .join()
            .expect("board thread")
    }
}

const Q0: [f64; 4] = [0.01, 0.05, -0.02, 0.3];

/// Runs an emulated balancer board in real time (1 ms period) on one end of a socket
/// pair; returns the other end.
fn start_board() -> (UnixStream, BoardThread) {
    start_board_at(&Q0)
}

fn start_board_at(q0: &[f64]) -> (UnixStream, BoardThread) {
    let (host, mut dev) = UnixStream::pair().expect("socketpair");
    let mut board = EmulatedBoard::new(plant(), &hw(), q0, &[0.0; 4], 1000).expect("board");
    let (tx, rx) = mpsc::channel::<Ctl>();
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = Arc::clone(&stop);
    let handle = std::thread::spawn(move || {
        let mut buf = [0u8; 4096];
        let mut next = Instant::now();
        while !stop2.load(Ordering::Relaxed) {
            while let Ok(c) = rx.try_recv() {
                match c {
                    Ctl::Faults(p) => board.set_faults(p),
                    Ctl::Reset => board.reset(),
                    Ctl::Silence(ms) => board.silence_ms(ms),
                }
            }
            loop {
                match dev.recv(&mut buf, Duration::ZERO) {
                    Ok(0) | Err(_) => break,
                    Ok(n) => board.receive(&buf[..n]),
                }
            }
            board.step();
            let out = board.take_output();
            if !out.is_empty() && dev.send(&out).is_err() {
                break;
            }
            next += Duration::from_millis(1);
            std::thread::sleep(next.saturating_duration_since(Instant::now()));
        }
        board.counters().clone()
    });
    (
        host,
        BoardThread {
            ctl: tx,
            stop,
            handle: Some(handle),
        },
    )
}

fn opened() -> (SerialBackend, BoardThread) {
    opened_at(&Q0)
}

fn opened_at(q0: &[f64]) -> (SerialBackend, BoardThread) {
    let (link, board) = start_board_at(q0);
    let mut b = SerialBackend::new(hw(), Box::new(link)).expect("backend");
    b.open().expect("open");
    b.enable().expect("enable");
    (b, board)
}

/// Runs the host side like the driver loop for `ms` ms: read, write zero acceleration.
/// Returns (ok reads, failed reads).
fn run_ms(b: &mut SerialBackend, ms: u64) -> (u64, u64) {
    let (mut ok, mut bad) = (0, 0);
    let mut next = Instant::now();
    for _ in 0..ms {
        match b.read() {
            Ok(s) => {
                assert!(s.position.iter().all(|p| p.is_finite()));
                ok += 1;
                b.write(&ActuatorCommand::Acceleration(vec![0.0, 0.0]), 1e-3)
                    .expect("write");
            }
            Err(_) => {
                bad += 1;
                let safe = b.safe_command();
                b.write(&safe, 0.0).expect("safe write");
            }
        }
        next += Duration::from_millis(1);
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    (ok, bad)
}

fn counter(b: &SerialBackend, name: &str) -> i64 {
    b.counters()
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, v)| *v)
        .unwrap_or_else(|| panic!("no counter {name}"))
}

#[test]
fn handshake_and_telemetry_in_si_units() {
    let (mut b, board) = opened();
    assert_eq!(b.lifecycle(), Lifecycle::Enabled);
    let info = b.board_info().expect("handshake");
    assert_eq!(info.proto_version, PROTO_VERSION);
    assert_eq!(info.period_us, 1000);
    let s = b.read().expect("read");
    assert_eq!(s.names, vec!["x", "theta1", "theta2", "psi"]);
    let h = hw();
    for (i, q) in Q0.iter().enumerate() {
        let c = &h.channels[i];
        let lsb =
            std::f64::consts::TAU / (f64::from(c.counts_per_rev) * c.gear_ratio) * c.metres_per_rad;
        assert!(
            (s.position[i] - q).abs() <= lsb * 1.001,
            "joint {i}: {} vs {q} (1 count = {lsb})",
            s.position[i]
        );
    }
    assert!(b.ping().expect("ping") < Duration::from_millis(100));
    let (ok, bad) = run_ms(&mut b, 50);
    assert_eq!(bad, 0);
    assert_eq!(ok, 50);
    let t = b.last_telemetry().expect("telemetry");
    assert!(t.flags & flags::ENABLED != 0);
    assert_eq!(counter(&b, "serial_crc_errors"), 0);
    assert_eq!(counter(&b, "serial_seq_gaps"), 0);
    b.disable().expect("disable");
    let bc = board.finish();
    assert!(
        bc.setpoints >= 40,
        "board applied {} setpoints",
        bc.setpoints
    );
    assert_eq!(bc.bad_frames_rx, 0);
}

#[test]
fn fault_corrupted_frames_are_caught_by_the_crc() {
    let (mut b, board) = opened();
    board
        .ctl
        .send(Ctl::Faults(FaultPlan {
            corrupt_every: Some(5),
            ..FaultPlan::default()
        }))
        .expect("ctl");
    let (ok, bad) = run_ms(&mut b, 200);
    let bc = board.finish();
    let caught = counter(&b, "serial_crc_errors")
        + counter(&b, "serial_framing_errors")
        + counter(&b, "serial_body_errors");
    eprintln!(
        "corrupted {} frames, caught {caught}",
        bc.injected_corruptions
    );
    assert!(bc.injected_corruptions >= 20);
    assert!(counter(&b, "serial_crc_errors") > 0);
    // every corrupted frame is rejected (a frame that slipped through would be a miss)
    assert!(
        caught as u64 >= bc.injected_corruptions - 1,
        "caught {caught}"
    );
    assert_eq!(
        bad, 0,
        "telemetry keeps flowing: recovery at the next frame"
    );
    assert_eq!(ok, 200);
}

#[test]
fn fault_dropped_bytes_resync_at_the_next_delimiter() {
    let (mut b, board) = opened();
    board
        .ctl
        .send(Ctl::Faults(FaultPlan {
            drop_every: Some(4),
            ..FaultPlan::default()
        }))
        .expect("ctl");
    let (ok, bad) = run_ms(&mut b, 200);
    let bc = board.finish();
    let caught = counter(&b, "serial_crc_errors") + counter(&b, "serial_framing_errors");
    eprintln!(
        "dropped a byte in {} frames, caught {caught}",
        bc.injected_drops
    );
    assert!(bc.injected_drops >= 20);
    assert!(caught as u64 >= bc.injected_drops - 1);
    assert!(
        counter(&b, "serial_seq_gaps") > 0,
        "lost frames show as seq gaps"
    );
    assert_eq!((ok, bad), (200, 0));
}

#[test]
fn fault_garbage_between_frames_is_discarded() {
    let (mut b, board) = opened();
    board
        .ctl
        .send(Ctl::Faults(FaultPlan {
            garbage_every: Some(3),
            ..FaultPlan::default()
        }))
        .expect("ctl");
    let t0 = counter(&b, "serial_telemetry");
    let (ok, bad) = run_ms(&mut b, 200);
    let bc = board.finish();
    let caught = counter(&b, "serial_crc_errors")
        + counter(&b, "serial_framing_errors")
        + counter(&b, "serial_body_errors")
        + counter(&b, "serial_overlong");
    assert!(bc.injected_garbage >= 30);
    assert!(caught as u64 >= bc.injected_garbage - 1, "caught {caught}");
    assert!(
        counter(&b, "serial_telemetry") - t0 > 100,
        "good frames still decode"
    );
    assert_eq!((ok, bad), (200, 0));
}

#[test]
fn fault_lost_frames_are_counted_from_sequence_gaps() {
    let (mut b, board) = opened();
    board
        .ctl
        .send(Ctl::Faults(FaultPlan {
            lose_every: Some(10),
            ..FaultPlan::default()
        }))
        .expect("ctl");
    let (_, bad) = run_ms(&mut b, 200);
    let bc = board.finish();
    let gaps = counter(&b, "serial_seq_gaps") as u64;
    assert!(bc.injected_losses >= 15);
    // losses still in flight when the board stopped are not seen by the host
    assert!(
        gaps + 2 >= bc.injected_losses && gaps <= bc.injected_losses,
        "{gaps} vs {}",
        bc.injected_losses
    );
    assert_eq!(bad, 0);
}

#[test]
fn fault_board_reset_rehandshakes_and_positions_do_not_jump() {
    // upright (an equilibrium: nothing moves while the board is off), off-zero x and psi
    let (mut b, board) = opened_at(&[0.3, 0.0, 0.0, -0.7]);
    run_ms(&mut b, 30);
    let before = b.read().expect("read").position;
    let boot0 = b.board_info().expect("info").boot_id;
    board.ctl.send(Ctl::Reset).expect("ctl");
    let (ok, bad) = run_ms(&mut b, 100);
    assert_eq!(counter(&b, "serial_board_resets"), 1);
    assert_eq!(counter(&b, "serial_handshake_failures"), 0);
    assert_ne!(b.board_info().expect("info").boot_id, boot0);
    let t = *b.last_telemetry().expect("telemetry");
    assert!(
        t.flags & flags::ENABLED != 0,
        "re-enabled after the re-handshake"
    );
    assert_eq!(b.lifecycle(), Lifecycle::Enabled);
    let after = b.read().expect("read").position;
    // the plant stays upright; the board's counters restarted at 0, so without
    // re-basing x and psi would jump back by 0.3 m and 0.7 rad
    for i in 0..4 {
        assert!(
            (after[i] - before[i]).abs() < 1e-4,
            "joint {i}: {} → {}",
            before[i],
            after[i]
        );
    }
    assert!((after[0] - 0.3).abs() < 1e-4 && (after[3] + 0.7).abs() < 1e-4);
    assert!(ok >= 90, "ok {ok}, bad {bad}");
    let bc = board.finish();
    assert_eq!(bc.resets, 1);
}

#[test]
fn fault_board_silence_times_out_to_the_safe_command_then_recovers() {
    let (mut b, board) = opened();
    run_ms(&mut b, 20);
    board.ctl.send(Ctl::Silence(150)).expect("ctl");
    let (ok, bad) = run_ms(&mut b, 300);
    assert_eq!(counter(&b, "serial_timeouts"), 1, "one timeout episode");
    // 150 ms silent, minus the timeout: that many failed reads, each answered with the
    // safe command (zero output) by run_ms, as the driver loop does
    let timeout_ms = hw().serial.expect("[serial]").timeout_ms as i64;
    let want = 150 - timeout_ms;
    assert!(
        (want - 30..=want + 30).contains(&(bad as i64)),
        "bad reads {bad}, expected ~{want}"
    );
    assert!(ok >= 150);
    assert!(b.read().is_ok(), "recovered when telemetry resumed");
    board.finish();
}

#[test]
fn fault_host_silence_trips_the_board_watchdog() {
    let (mut b, board) = opened();
    run_ms(&mut b, 20);
    // the host goes quiet (reads, no setpoints) for 60 ms > board_watchdog_ms = 20
    let t = Instant::now();
    while t.elapsed() < Duration::from_millis(60) {
        let _ = b.read();
        std::thread::sleep(Duration::from_millis(1));
    }
    assert_eq!(counter(&b, "serial_board_watchdog"), 1);
    run_ms(&mut b, 20);
    let bc = board.finish();
    assert_eq!(bc.watchdog_trips, 1);
    let last = b.last_telemetry().expect("telemetry");
    assert_eq!(
        last.faults & spine_proto::fault::WATCHDOG,
        0,
        "cleared by fresh setpoints"
    );
}

/// A link that flips a bit in every `every`th frame the host sends.
struct FlakyLink {
    inner: UnixStream,
    every: u64,
    frames: u64,
}

impl Link for FlakyLink {
    fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.frames += 1;
        let mut v = bytes.to_vec();
        if self.frames.checked_rem(self.every) == Some(0) && v.len() > 3 {
            v[2] ^= if v[2] == 1 { 2 } else { 1 };
        }
        self.inner.send(&v)
    }
    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> std::io::Result<usize> {
        self.inner.recv(buf, timeout)
    }
}

#[test]
fn fault_host_to_board_corruption_is_reported_by_the_board() {
    let (link, board) = start_board();
    let mut b = SerialBackend::new(
        hw(),
        Box::new(FlakyLink {
            inner: link,
            every: 7,
            frames: 0,
        }),
    )
    .expect("backend");
    // the handshake retries lost commands (3 tries each)
    b.open().expect("open despite corruption");
    b.enable().expect("enable");
    run_ms(&mut b, 200);
    assert!(counter(&b, "serial_board_bad_frames") >= 10);
    let bc = board.finish();
    assert!(bc.bad_frames_rx >= 20);
}

// ---------------------------------------------------------------------------------------
// A scripted board: answers the handshake at once and emits one telemetry frame per
// host read, with counter values from a script. Deterministic, no clock.

struct Scripted {
    proto_version: u16,
    bits: Vec<u8>,
    counts: Vec<Vec<u32>>,
    next: usize,
    out: Vec<u8>,
    reader: FrameReader,
    seq: u8,
    ready: bool,
}

impl Scripted {
    fn push(&mut self, m: Msg) {
        let mut w = [0u8; MAX_WIRE];
        let n = encode(
            &Frame {
                seq: self.seq,
                msg: m,
            },
            &mut w,
        );
        self.seq = self.seq.wrapping_add(1);
        self.out.extend_from_slice(&w[..n]);
    }
}

impl Link for Scripted {
    fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        for &b in bytes {
            if let Some(Ok(f)) = self.reader.push(b) {
                match f.msg {
                    Msg::Hello(_) => {
                        let mut counter_bits = [0u8; MAX_CHANNELS];
                        counter_bits[..self.bits.len()].copy_from_slice(&self.bits);
                        self.push(Msg::HelloAck(HelloAck {
                            proto_version: self.proto_version,
                            fw_version: 1,
                            boot_id: 9,
                            n_channels: self.bits.len() as u8,
                            n_actuators: 2,
                            period_us: 1000,
                            counter_bits,
                        }));
                    }
                    Msg::Limits(_) | Msg::Mode { .. } | Msg::Enable { .. } => {
                        self.ready |= matches!(f.msg, Msg::Mode { .. });
                        self.push(Msg::Ack(Ack {
                            acked_kind: f.msg.kind(),
                            acked_seq: f.seq,
                            result: result::OK,
                        }))
                    }
                    _ => {}
                }
            }
        }
        Ok(())
    }
    fn recv(&mut self, buf: &mut [u8], _timeout: Duration) -> std::io::Result<usize> {
        if self.ready && self.out.is_empty() && self.next < self.counts.len() {
            let mut t = Telemetry {
                boot_id: 9,
                n_channels: self.bits.len() as u8,
                n_actuators: 2,
                flags: flags::ENABLED,
                ..Telemetry::default()
            };
            for (i, c) in self.counts[self.next].iter().enumerate() {
                t.counts[i] = *c;
            }
            self.next += 1;
            self.push(Msg::Telemetry(t));
        }
        let n = self.out.len().min(buf.len());
        buf[..n].copy_from_slice(&self.out[..n]);
        self.out.drain(..n);
        Ok(n)
    }
}

fn scripted_hw(bits: u32) -> HardwareConfig {
    let mut h = hw();
    for c in &mut h.channels {
        c.counter_bits = bits;
    }
    h
}

/// Counts through ≥3 wraps forwards, then ≥6 back (3 below zero), then forwards again,
/// in steps just under half the counter range, for 16- and 32-bit counters.
#[test]
fn encoder_counts_survive_wraps_through_the_protocol() {
    for bits in [16u32, 32] {
        let modulus = 1i64 << bits;
        let step = modulus / 2 - 3;
        let mut truth = Vec::new();
        let mut c: i64 = 0;
        for (dir, n) in [(1i64, 8), (-1, 16), (1, 8)] {
            for _ in 0..n {
                c += dir * step;
                truth.push(c);
            }
        }
        let script: Vec<Vec<u32>> = std::iter::once(0i64)
            .chain(truth.iter().copied())
            .map(|t| vec![t.rem_euclid(modulus) as u32; 4])
            .collect();
        let link = Scripted {
            proto_version: PROTO_VERSION,
            bits: vec![bits as u8; 4],
            counts: script,
            next: 0,
            out: Vec::new(),
            reader: FrameReader::new(),
            seq: 0,
            ready: false,
        };
        let h = scripted_hw(bits);
        let mut b = SerialBackend::new(h.clone(), Box::new(link)).expect("backend");
        b.open().expect("open");
        let mut min_seen = 0i64;
        let mut max_seen = 0i64;
        for want in &truth {
            let s = b.read().expect("read");
            let got = b.running_counts();
            assert_eq!(got, vec![*want; 4], "bits {bits}");
            min_seen = min_seen.min(*want);
            max_seen = max_seen.max(*want);
            let lsb = std::f64::consts::TAU / (2000.0 * 26.0) * 0.08;
            assert!(
                (s.position[0] - *want as f64 * lsb).abs() < 1e-9 * (1.0 + s.position[0].abs())
            );
        }
        assert!(
            max_seen >= 3 * modulus && min_seen <= -3 * modulus,
            "bits {bits}: {min_seen}..{max_seen}"
        );
    }
}

#[test]
fn handshake_refuses_a_wrong_version_or_shape() {
    let mk = |pv: u16, bits: Vec<u8>| Scripted {
        proto_version: pv,
        bits,
        counts: vec![vec![0; 4]; 4],
        next: 0,
        out: Vec::new(),
        reader: FrameReader::new(),
        seq: 0,
        ready: false,
    };
    let mut b =
        SerialBackend::new(hw(), Box::new(mk(PROTO_VERSION + 1, vec![16, 32, 32, 32]))).expect("b");
    let e = b.open().unwrap_err();
    assert!(e.to_string().contains("protocol version"), "{e}");
    assert_eq!(b.lifecycle(), Lifecycle::Closed);
    let mut b =
        SerialBackend::new(hw(), Box::new(mk(PROTO_VERSION, vec![16, 16, 32, 32]))).expect("b");
    let e = b.open().unwrap_err();
    assert!(e.to_string().contains("16 bits"), "{e}");
    let mut b = SerialBackend::new(hw(), Box::new(mk(PROTO_VERSION, vec![16, 32, 32]))).expect("b");
    let e = b.open().unwrap_err();
    assert!(e.to_string().contains("3 channels"), "{e}");
    // nobody there: a clear timeout error
    let (quiet, _other) = UnixStream::pair().expect("pair");
    let mut h = hw();
    if let Some(s) = h.serial.as_mut() {
        s.handshake_timeout_ms = 20;
    }
    let mut b = SerialBackend::new(h, Box::new(quiet)).expect("b");
    let e = b.open().unwrap_err();
    assert!(e.to_string().contains("no HELLO_ACK"), "{e}");
    assert_eq!(b.serial_counters().handshake_failures, 1);
    let _ = kind::HELLO;
}

#[test]
fn commands_map_to_board_units_and_bad_ones_turn_outputs_off() {
    let link = Scripted {
        proto_version: PROTO_VERSION,
        bits: vec![16, 32, 32, 32],
        counts: vec![vec![0; 4]; 8],
        next: 0,
        out: Vec::new(),
        reader: FrameReader::new(),
        seq: 0,
        ready: false,
    };
    let mut b = SerialBackend::new(hw(), Box::new(link)).expect("b");
    b.open().expect("open");
    b.enable().expect("enable");
    b.write(&ActuatorCommand::Acceleration(vec![1.0, -1.0]), 1e-3)
        .expect("accel");
    // the balancer board runs in acceleration mode: torque, NaN, wrong size are errors
    assert!(b
        .write(&ActuatorCommand::Torque(vec![1.0, 1.0]), 1e-3)
        .is_err());
    assert!(b
        .write(&ActuatorCommand::Acceleration(vec![f64::NAN, 0.0]), 1e-3)
        .is_err());
    assert!(b
        .write(&ActuatorCommand::Acceleration(vec![0.0]), 1e-3)
        .is_err());
    assert!(b.write(&ActuatorCommand::Disabled, f64::NAN).is_err());
    b.write(&ActuatorCommand::Disabled, 0.0).expect("off");
}

#[test]
fn a_huge_silence_from_a_control_file_silences_for_good_without_overflow() {
    // `silence N` comes from a control file or the command line: any u64 must do
    let mut board = EmulatedBoard::new(plant(), &hw(), &Q0, &[0.0; 4], 1000).expect("board");
    board.step();
    assert!(!board.take_output().is_empty(), "the board talks before");
    board.silence_ms(u64::MAX);
    for _ in 0..5 {
        board.step();
    }
    assert!(board.take_output().is_empty(), "and not after");
}
