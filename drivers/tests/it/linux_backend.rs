//! The Linux backend against a fake sysfs tree in a temp dir: counts from the counter
//! subsystem's files (through ≥3 wraps of 16- and 32-bit counters, both ways), duty
//! cycles and direction lines written for torques, the enable/disable sequences, and
//! clear errors for missing or unreadable files.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use spine_drivers::gpio::{Gpio, SysfsGpio};
use spine_drivers::{Backend, DriverError, HardwareConfig, Lifecycle, LinuxBackend};
use spine_sim::ActuatorCommand;

fn example() -> HardwareConfig {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/hardware/arm2-linux.toml");
    HardwareConfig::from_file(&p).expect("arm2-linux.toml")
}

/// A fake tree: counters, two PWM channels, GPIO lines; the config pointed at it.
fn tree(bits: u32, zero_at_open: bool) -> (tempfile::TempDir, HardwareConfig) {
    let dir = tempfile::tempdir().expect("tempdir");
    let root = dir.path();
    for c in 0..2 {
        let d = root.join(format!("counter/counter{c}/count0"));
        std::fs::create_dir_all(&d).expect("mkdir");
        std::fs::write(d.join("count"), "0\n").expect("count");
    }
    for ch in 0..2 {
        let d = root.join(format!("pwm/pwmchip0/pwm{ch}"));
        std::fs::create_dir_all(&d).expect("mkdir");
        for f in ["period", "duty_cycle", "enable"] {
            std::fs::write(d.join(f), "0\n").expect("pwm file");
        }
    }
    std::fs::write(root.join("pwm/pwmchip0/export"), "").expect("export");
    for line in [48, 49, 60, 61] {
        let d = root.join(format!("gpio/gpio{line}"));
        std::fs::create_dir_all(&d).expect("mkdir");
        std::fs::write(d.join("value"), "0\n").expect("value");
        std::fs::write(d.join("direction"), "in\n").expect("direction");
    }
    std::fs::write(root.join("gpio/export"), "").expect("export");
    let mut hw = example();
    for c in &mut hw.channels {
        c.counter_bits = bits;
        c.zero_at_open = zero_at_open;
    }
    let l = hw.linux.as_mut().expect("[linux]");
    l.counter_root = root.join("counter");
    l.pwm_root = root.join("pwm");
    l.gpio_root = root.join("gpio");
    (dir, hw)
}

fn set_count(root: &Path, c: u32, v: u64) {
    std::fs::write(
        root.join(format!("counter/counter{c}/count0/count")),
        format!("{v}\n"),
    )
    .expect("write count");
}

fn file(root: &Path, rel: &str) -> String {
    std::fs::read_to_string(root.join(rel))
        .expect("read")
        .trim()
        .to_string()
}

/// A GPIO fake that records every level it is asked for, in order.
#[derive(Clone, Default)]
struct Recorder(Arc<Mutex<Vec<(u32, bool)>>>);

impl Gpio for Recorder {
    fn claim_output(&mut self, line: u32, initial: bool) -> Result<(), DriverError> {
        self.set(line, initial)
    }
    fn set(&mut self, line: u32, value: bool) -> Result<(), DriverError> {
        self.0.lock().expect("lock").push((line, value));
        Ok(())
    }
}

impl Recorder {
    fn take(&self) -> Vec<(u32, bool)> {
        std::mem::take(&mut *self.0.lock().expect("lock"))
    }
}

#[test]
fn reads_counts_as_joint_angles_with_offset_and_homing() {
    let (dir, mut hw) = tree(32, false);
    hw.channels[1].offset_rad = 0.25;
    set_count(dir.path(), 0, 4096); // a quarter turn at 16384 counts/rev
    set_count(dir.path(), 1, (1u64 << 32) - 8192); // −half a turn, two's complement
    let mut b =
        LinuxBackend::new(hw, Box::new(SysfsGpio::new(dir.path().join("gpio")))).expect("backend");
    b.open().expect("open");
    let s = b.read().expect("read");
    let tau = std::f64::consts::TAU;
    assert!(
        (s.position[0] - tau / 4.0).abs() < 1e-12,
        "{:?}",
        s.position
    );
    assert!(
        (s.position[1] - (0.25 - tau / 2.0)).abs() < 1e-12,
        "{:?}",
        s.position
    );
    assert_eq!(s.names, vec!["q1", "q2"]);

    // homing: the first reading is the reference
    let (dir, hw) = tree(32, true);
    set_count(dir.path(), 0, 123_456);
    let mut b = LinuxBackend::new(hw, Box::new(Recorder::default())).expect("backend");
    b.open().expect("open");
    assert_eq!(b.read().expect("read").position, vec![0.0, 0.0]);
    set_count(dir.path(), 0, 123_456 + 16_384);
    let s = b.read().expect("read");
    assert!((s.position[0] - tau).abs() < 1e-12);
    assert!(
        s.velocity[0] > 0.0,
        "differentiated counts give a positive velocity"
    );
}

#[test]
fn counts_survive_three_wraps_both_ways_on_16_and_32_bit_counters() {
    for bits in [16u32, 32] {
        let (dir, hw) = tree(bits, false);
        let modulus = 1i64 << bits;
        let step = modulus / 2 - 5;
        let mut b = LinuxBackend::new(hw, Box::new(Recorder::default())).expect("backend");
        set_count(dir.path(), 0, 0);
        set_count(dir.path(), 1, 0);
        b.open().expect("open");
        let mut truth = 0i64;
        let (mut lo, mut hi) = (0i64, 0i64);
        for (dir_sign, n) in [(1i64, 8), (-1, 16), (1, 8)] {
            for _ in 0..n {
                truth += dir_sign * step;
                let raw = truth.rem_euclid(modulus) as u64;
                set_count(dir.path(), 0, raw);
                // channel 1 runs the other way
                set_count(dir.path(), 1, (-truth).rem_euclid(modulus) as u64);
                b.read().expect("read");
                assert_eq!(b.running_counts(), vec![truth, -truth], "bits {bits}");
                lo = lo.min(truth);
                hi = hi.max(truth);
            }
        }
        assert!(hi >= 3 * modulus && lo <= -3 * modulus, "{lo}..{hi}");
        assert_eq!(b.running_counts(), vec![0, 0]);
    }
}

#[test]
fn torques_become_duty_cycles_and_direction_lines() {
    let (dir, hw) = tree(32, false);
    let root = dir.path().to_path_buf();
    let motor0 = hw.actuators[0].motor().expect("motor");
    let mut b = LinuxBackend::new(hw, Box::new(SysfsGpio::new(root.join("gpio")))).expect("b");
    b.open().expect("open");
    // not enabled: torque is ignored, duty stays 0
    b.write(&ActuatorCommand::Torque(vec![30.0, 3.0]), 1e-3)
        .expect("write");
    assert_eq!(file(&root, "pwm/pwmchip0/pwm0/duty_cycle"), "0");
    b.enable().expect("enable");
    b.write(&ActuatorCommand::Torque(vec![30.0, -3.0]), 1e-3)
        .expect("write");
    // at rest: duty = R·τ/Kt / V_supply of the 50 µs period
    let want0 = (motor0.joint_torque_to_duty(30.0, 0.0).duty * 50_000.0).round() as u64;
    assert_eq!(want0, 3467, "2.6 Ω · 4 A / 150 V of 50 000 ns");
    assert_eq!(
        file(&root, "pwm/pwmchip0/pwm0/duty_cycle"),
        want0.to_string()
    );
    // 3 N·m on the elbow: 4 Ω · 2 A / 150 V = 5.33 % → 2667 ns, negative → direction
    assert_eq!(file(&root, "pwm/pwmchip0/pwm1/duty_cycle"), "2667");
    assert_eq!(file(&root, "gpio/gpio48/value"), "1", "shoulder forward");
    // elbow negative and wired inverted: the line reads 1 as well
    assert_eq!(file(&root, "gpio/gpio49/value"), "1");
    b.write(&ActuatorCommand::Torque(vec![-30.0, 3.0]), 1e-3)
        .expect("write");
    assert_eq!(file(&root, "gpio/gpio48/value"), "0");
    assert_eq!(file(&root, "gpio/gpio49/value"), "0");
    assert_eq!(
        file(&root, "pwm/pwmchip0/pwm0/duty_cycle"),
        want0.to_string()
    );
    // saturation: 10 kN·m asks for far more than the supply; duty = period
    b.write(&ActuatorCommand::Torque(vec![1e4, 0.0]), 1e-3)
        .expect("write");
    assert_eq!(file(&root, "pwm/pwmchip0/pwm0/duty_cycle"), "50000");
    assert!(b.linux_counters().saturated >= 1);
    // unsupported command kinds turn everything off and say why
    let e = b
        .write(&ActuatorCommand::Acceleration(vec![1.0, 1.0]), 1e-3)
        .unwrap_err();
    assert!(e.to_string().contains("torque commands"), "{e}");
    assert_eq!(file(&root, "pwm/pwmchip0/pwm0/duty_cycle"), "0");
    assert_eq!(file(&root, "gpio/gpio60/value"), "0", "amplifier off");
    assert_eq!(file(&root, "gpio/gpio61/value"), "1", "brake on");
}

#[test]
fn enable_sequence_is_ordered_and_safe() {
    let (dir, hw) = tree(32, false);
    let root = dir.path().to_path_buf();
    let rec = Recorder::default();
    let mut b = LinuxBackend::new(hw, Box::new(rec.clone())).expect("b");
    b.open().expect("open");
    // open: amplifier off, brake on, then each PWM's direction line claimed
    assert_eq!(
        rec.take(),
        vec![(60, false), (61, true), (48, true), (49, false)]
    );
    for ch in 0..2 {
        assert_eq!(
            file(&root, &format!("pwm/pwmchip0/pwm{ch}/period")),
            "50000"
        );
        assert_eq!(
            file(&root, &format!("pwm/pwmchip0/pwm{ch}/duty_cycle")),
            "0"
        );
        assert_eq!(file(&root, &format!("pwm/pwmchip0/pwm{ch}/enable")), "1");
    }
    assert_eq!(b.lifecycle(), Lifecycle::Open);
    b.enable().expect("enable");
    // enable: brake released before the amplifier comes on
    assert_eq!(rec.take(), vec![(61, false), (60, true)]);
    assert_eq!(b.lifecycle(), Lifecycle::Enabled);
    b.write(&ActuatorCommand::Torque(vec![-1.0, 0.0]), 1e-3)
        .expect("write");
    // a direction change goes through zero duty first
    assert_eq!(rec.take(), vec![(48, false)]);
    b.disable().expect("disable");
    assert_eq!(rec.take(), vec![(60, false), (61, true)]);
    for ch in 0..2 {
        assert_eq!(
            file(&root, &format!("pwm/pwmchip0/pwm{ch}/duty_cycle")),
            "0"
        );
    }
    assert_eq!(b.lifecycle(), Lifecycle::Open);
    assert_eq!(b.safe_command(), ActuatorCommand::Disabled);

    // the sysfs GPIO implementation sets direction with the initial level
    let mut g = SysfsGpio::new(root.join("gpio"));
    g.claim_output(60, true).expect("claim");
    assert_eq!(file(&root, "gpio/gpio60/direction"), "high");
    assert_eq!(file(&root, "gpio/gpio60/value"), "1");
}

#[test]
fn missing_or_unreadable_files_are_clear_errors() {
    // a missing count file: open fails and names it
    let (dir, hw) = tree(32, false);
    let missing = dir.path().join("counter/counter1/count0/count");
    std::fs::remove_file(&missing).expect("rm");
    let mut b = LinuxBackend::new(hw, Box::new(Recorder::default())).expect("b");
    let e = b.open().unwrap_err().to_string();
    assert!(e.contains(&missing.display().to_string()), "{e}");
    assert_eq!(b.lifecycle(), Lifecycle::Closed);
    assert!(b.read().is_err(), "no reads before a successful open");

    // garbage in a count file at run time: a read error naming the file and content
    let (dir, hw) = tree(32, false);
    let mut b = LinuxBackend::new(hw, Box::new(Recorder::default())).expect("b");
    b.open().expect("open");
    std::fs::write(dir.path().join("counter/counter0/count0/count"), "n/a\n").expect("w");
    let e = b.read().unwrap_err().to_string();
    assert!(
        e.contains("counter0/count0/count") && e.contains("not a count"),
        "{e}"
    );
    assert_eq!(b.linux_counters().read_errors, 1);
    // unreadable (a directory where the file should be)
    let p = dir.path().join("counter/counter0/count0/count");
    std::fs::remove_file(&p).expect("rm");
    std::fs::create_dir(&p).expect("mkdir");
    let e = b.read().unwrap_err().to_string();
    assert!(
        e.contains("reading") && e.contains("counter0/count0/count"),
        "{e}"
    );

    // a PWM channel that is not there and cannot be exported
    let (dir, hw) = tree(32, false);
    std::fs::remove_dir_all(dir.path().join("pwm/pwmchip0/pwm1")).expect("rm");
    let mut b = LinuxBackend::new(hw, Box::new(Recorder::default())).expect("b");
    let e = b.open().unwrap_err().to_string();
    assert!(e.contains("pwm1") && e.contains("exporting"), "{e}");
    assert_eq!(
        file(dir.path(), "pwm/pwmchip0/export"),
        "1",
        "export was attempted"
    );

    // a config without [linux]
    let mut hw = example();
    hw.linux = None;
    let e = LinuxBackend::new(hw, Box::new(Recorder::default()))
        .err()
        .expect("error");
    assert!(e.to_string().contains("[linux]"));
}
