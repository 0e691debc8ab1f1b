//! The supervisor and the simulated backend in closed loop with the sim crate's plants:
//! the example configs fit their robots, the hold keeps arm3 up when its controller goes
//! silent (and zero torque does not), control resumes, commands from another run never
//! reach the plant, and the balancer's acceleration commands are clamped and applied.

use nalgebra::Vector3;
use spine_drivers::safety::{
    CommandMode, Dims, IncomingCommand, Mode, SafeMode, SafetyConfig, Supervisor,
};
use spine_drivers::{Backend, SimBackend};
use spine_sim::arm3::Arm3;
use spine_sim::{ActuatorCommand, JointSample, Manipulator};

const SESSION: i64 = 0x5EED;
const Q0: [f64; 3] = spine_sim::arm3::Q_U;
/// Commands arrive this long after the period starts; the tick runs at its end.
const RECV_OFFSET_US: i64 = 200;

/// Time from the last command's receipt to the tick of the `j`-th silent period
/// (1-based), given the loop's fixed phases.
fn receipt_to_tick_us(j: usize, period_us: i64) -> i64 {
    (j as i64 + 1) * period_us - 1 - RECV_OFFSET_US
}

fn config(robot: &str) -> SafetyConfig {
    let text = match robot {
        "arm3" => include_str!("../../configs/arm3.toml"),
        "arm2" => include_str!("../../configs/arm2.toml"),
        "balancer" => include_str!("../../configs/balancer.toml"),
        other => panic!("no config for {other}"),
    };
    SafetyConfig::from_toml_str(text).expect("example config parses")
}

/// A control law: state in, command values out.
type Law = dyn Fn(&JointSample) -> Vec<f64>;

/// A driver loop in miniature, exactly as the LCM driver will run it.
struct DriverLoop {
    backend: SimBackend,
    sup: Supervisor,
    period_us: i64,
    now_us: i64,
    state_seq: i64,
    cmd_seq: i64,
}

impl DriverLoop {
    fn new(robot: &str, cfg: SafetyConfig, q0: Vec<f64>, qd0: Vec<f64>) -> Self {
        let plant = spine_sim::plants::by_name(robot).expect("plant");
        let dims = Dims {
            actuators: plant.actuator_count(),
            joints: plant.joint_names().len(),
        };
        let mut backend = SimBackend::new(plant).with_initial_state(q0, qd0);
        backend.open().expect("open");
        backend.enable().expect("enable");
        let period_us = cfg.period_us;
        Self {
            backend,
            sup: Supervisor::new(cfg, dims, SESSION).expect("supervisor"),
            period_us,
            now_us: 10_000_000,
            state_seq: 0,
            cmd_seq: 0,
        }
    }

    /// One period: read, publish, maybe receive a command, tick, write.
    fn period(
        &mut self,
        controller: Option<(CommandMode, &Law)>,
        session_id: i64,
    ) -> (Mode, ActuatorCommand, JointSample) {
        let s = self.backend.read().expect("read");
        self.state_seq += 1;
        self.sup.on_state_published(self.state_seq, self.now_us);
        if let Some((mode, law)) = controller {
            self.cmd_seq += 1;
            let cmd = IncomingCommand {
                source_id: 1,
                seq: self.cmd_seq,
                utime_us: 0,
                answers_state_seq: self.state_seq,
                session_id,
                mode,
                values: law(&s),
                k4: vec![],
                qdd_ref: vec![],
            };
            // Received a little after the state went out.
            self.sup.on_command(&cmd, self.now_us + RECV_OFFSET_US);
        }
        let a = self.sup.tick(self.now_us + self.period_us - 1, &s);
        self.backend
            .write(&a.command, self.period_us as f64 * 1e-6)
            .expect("write");
        self.now_us += self.period_us;
        (a.mode, a.command, s)
    }
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn example_configs_fit_their_plants() {
    for robot in ["arm3", "arm2", "balancer"] {
        let plant = spine_sim::plants::by_name(robot).expect("plant");
        let dims = Dims {
            actuators: plant.actuator_count(),
            joints: plant.joint_names().len(),
        };
        let cfg = config(robot);
        cfg.validate(dims)
            .unwrap_or_else(|e| panic!("{robot}: {e}"));
        assert!(Supervisor::new(cfg, dims, SESSION).is_ok());
    }
}

#[test]
fn arm3_effort_limits_leave_headroom_over_gravity() {
    let arm = Arm3::paper();
    let lim = config("arm3").effort_limit;
    for q in [Q0, spine_sim::arm3::Q_P, [0.0, 0.0, 0.0]] {
        let g = arm.gravity(&Vector3::from_column_slice(&q));
        for j in 0..3 {
            assert!(
                lim[j] >= 1.5 * g[j].abs(),
                "joint {j}: limit {} vs gravity {} at {q:?}",
                lim[j],
                g[j]
            );
        }
    }
}

/// PD around Q0 with gravity compensation at the setpoint (the shape of PCT, eq. 28).
fn regulator(s: &JointSample) -> Vec<f64> {
    let arm = Arm3::paper();
    let g = arm.gravity(&Vector3::from_column_slice(&Q0));
    // K2 of run U4; more damping than its K3 so that the test settles within seconds.
    let (kp, kd) = ([230.0, 150.0, 40.0], [80.0, 50.0, 10.0]);
    (0..3)
        .map(|j| g[j] + kp[j] * (Q0[j] - s.position[j]) - kd[j] * s.velocity[j])
        .collect()
}

/// Runs the arm under the regulator for 1 s, then silences it for `silent` periods.
/// Returns (ticks from the last command to safe mode, worst drift from the position at
/// silence, final state, the loop).
fn silence(safe_mode: SafeMode, silent: usize) -> (usize, f64, JointSample, DriverLoop) {
    let mut cfg = config("arm3");
    cfg.safe_mode = safe_mode;
    let start = vec![Q0[0] + 0.05, Q0[1] - 0.05, Q0[2] + 0.05];
    let mut dl = DriverLoop::new("arm3", cfg, start, vec![0.0; 3]);
    for k in 0..1000 {
        let (mode, _, _) = dl.period(Some((CommandMode::Torque, &regulator)), SESSION);
        if k > 0 {
            assert_eq!(mode, Mode::Active, "period {k}");
        }
    }
    let q_silence = dl.backend.read().expect("read").position;
    assert!(
        max_abs_diff(&q_silence, &Q0) < 0.01,
        "regulated to Q0: {q_silence:?}"
    );
    let mut to_safe = None;
    let mut drift: f64 = 0.0;
    let mut last = None;
    for k in 0..silent {
        let (mode, cmd, s) = dl.period(None, SESSION);
        if mode != Mode::Active && to_safe.is_none() {
            to_safe = Some(k + 1);
            assert!(matches!(mode, Mode::SafeWatchdog));
        }
        if to_safe.is_some() && safe_mode == SafeMode::ZeroTorque {
            assert_eq!(cmd, ActuatorCommand::Disabled);
        }
        drift = drift.max(max_abs_diff(&s.position, &q_silence));
        last = Some(s);
    }
    (
        to_safe.expect("never went safe"),
        drift,
        last.expect("ran"),
        dl,
    )
}

#[test]
fn arm3_holds_when_its_controller_goes_silent_and_resumes() {
    let cfg = config("arm3");
    let (n, p) = (i64::from(cfg.watchdog_periods), cfg.period_us);
    let (to_safe, hold_drift, end, mut dl) = silence(SafeMode::Hold, 2000);
    let t = receipt_to_tick_us(to_safe, p);
    assert!(
        t > n * p && t <= n * p + p,
        "safe {t} µs after the last command"
    );
    // One tick earlier it was still active: not premature.
    assert!(receipt_to_tick_us(to_safe - 1, p) <= n * p);
    // The hold has no gravity compensation, so it sags by about g/Kp; it must stay well
    // inside that scale and come to rest.
    let arm = Arm3::paper();
    let g = arm.gravity(&Vector3::from_column_slice(&Q0));
    let kp = config("arm3").hold_kp.expect("hold gains");
    let sag_scale = (0..3).map(|j| g[j].abs() / kp[j]).fold(0.0, f64::max);
    println!("hold drift {hold_drift:.4} rad, g/Kp scale {sag_scale:.4} rad");
    assert!(
        hold_drift < 3.0 * sag_scale,
        "hold drifted {hold_drift} rad (g/Kp scale {sag_scale})"
    );
    assert!(
        end.velocity.iter().all(|v| v.abs() < 0.01),
        "settled: {:?}",
        end.velocity
    );
    // The controller comes back: active at once, and regulates back to Q0.
    let (mode, _, _) = dl.period(Some((CommandMode::Torque, &regulator)), SESSION);
    assert_eq!(mode, Mode::Active);
    for _ in 0..2000 {
        dl.period(Some((CommandMode::Torque, &regulator)), SESSION);
    }
    let q = dl.backend.read().expect("read").position;
    assert!(max_abs_diff(&q, &Q0) < 0.01, "back at Q0: {q:?}");
    let c = dl.sup.counters();
    assert_eq!(c.watchdog_trips, 1);
    assert_eq!(c.accepted, 3001);
}

#[test]
fn zero_torque_lets_arm3_fall_where_hold_does_not() {
    let (_, hold_drift, _, _) = silence(SafeMode::Hold, 500);
    let (_, fall, _, _) = silence(SafeMode::ZeroTorque, 500);
    println!("after 0.5 s: zero torque fell {fall:.3} rad, hold drifted {hold_drift:.4} rad");
    assert!(
        fall > 10.0 * hold_drift,
        "zero torque fell {fall} rad, hold drifted {hold_drift} rad"
    );
}

#[test]
fn commands_from_another_run_never_reach_the_plant() {
    let mut dl = DriverLoop::new("arm3", config("arm3"), Q0.to_vec(), vec![0.0; 3]);
    let push = |_: &JointSample| vec![250.0, 150.0, 50.0];
    for _ in 0..300 {
        let (mode, cmd, _) = dl.period(Some((CommandMode::Torque, &push)), SESSION + 1);
        assert_eq!(mode, Mode::Startup);
        assert!(
            matches!(cmd, ActuatorCommand::Torque(_)),
            "hold, not the command"
        );
    }
    assert_eq!(dl.sup.counters().rejected_startup, 300);
    assert_eq!(dl.sup.counters().accepted, 0);
}

#[test]
fn balancer_acceleration_commands_are_clamped_then_zero_torque_when_silent() {
    let cfg = config("balancer");
    let lim = cfg.acceleration_limit.clone().expect("acceleration limit");
    let (n, p) = (i64::from(cfg.watchdog_periods), cfg.period_us);
    let mut dl = DriverLoop::new("balancer", cfg, vec![0.0; 4], vec![0.0; 4]);
    let floor_it = |_: &JointSample| vec![1e6, -1e6];
    let mut applied = None;
    for _ in 0..3 {
        let (mode, cmd, _) = dl.period(Some((CommandMode::Acceleration, &floor_it)), SESSION);
        assert_eq!(mode, Mode::Active);
        applied = Some(cmd);
    }
    assert_eq!(
        applied,
        Some(ActuatorCommand::Acceleration(vec![lim[0], -lim[1]]))
    );
    assert_eq!(dl.sup.counters().clamped, 3);
    let mut safe_after = None;
    for k in 0..(n as usize + 5) {
        let (mode, cmd, _) = dl.period(None, SESSION);
        if mode.is_safe() {
            assert_eq!(cmd, ActuatorCommand::Disabled);
            safe_after.get_or_insert(k + 1);
        }
    }
    let t = receipt_to_tick_us(safe_after.expect("watchdog"), p);
    assert!(
        t > n * p && t <= n * p + p,
        "safe {t} µs after the last command"
    );
}
