//! Offline replay's synthetic arm2 run: the shipped NPD+ law answering joint states 1 ms
//! apart, with the brain's setpoints (sampled every 1.3 ms, so that the controller
//! extrapolates between them) in one burst after a chosen state and then one per state.
//!
//! One file for the library's unit tests of offline replay (`src/node/offline/tests.rs`,
//! which includes it by `#[path]`) and the root's integration tests (`logs_signed`): it is
//! compiled in both crates, so it takes the message types from its parent module, which
//! imports them (`crate::msg` there, `spine::msg` here).

use super::{joint_state_t, setpoint_t};
use spine_controllers::DynLaw;

/// The robot and its law.
pub const ROBOT: &str = "arm2";
pub const LAW: &str = "npd_plus";
/// The shipped gains of [`LAW`].
pub const GAINS: &str = include_str!("../../../config/robots/arm2/gains.toml");
/// `source_id` of the setpoints.
pub const SETPOINT_SOURCE: i64 = 5;

/// The law with the shipped gains (a fresh one per call, as offline replay wants).
pub fn arm2_law() -> Box<dyn DynLaw> {
    spine_controllers::build_law(ROBOT, LAW, GAINS).expect("arm2 law")
}

/// Joint state `k`, at 1 s + k ms.
pub fn state(k: i64) -> joint_state_t {
    let x = k as f64 * 1e-3;
    joint_state_t {
        utime: 1_000_000 + k * 1000,
        seq: k,
        session_id: 99,
        num_joints: 2,
        names: vec!["q1".into(), "q2".into()],
        position: vec![1.0 - x, 0.5 + x * x],
        velocity: vec![-1.0, 2.0 * x],
        acceleration: vec![0.0; 2],
        effort: vec![0.0; 2],
        status: vec![0; 2],
        ..Default::default()
    }
}

/// Setpoint sample `k`, at t = 1.3 k ms.
pub fn setpoint(k: i64) -> setpoint_t {
    // samples every 1.3 ms: the controller extrapolates between them
    let t = k as f64 * 1.3e-3;
    setpoint_t {
        source_id: SETPOINT_SOURCE,
        seq: k,
        t_s: t,
        num_joints: 2,
        names: vec!["q1".into(), "q2".into()],
        q: vec![t.sin(), t.cos()],
        qd: vec![t.cos(), -t.sin()],
        qdd: vec![-t.sin(), -t.cos()],
        ..Default::default()
    }
}

/// One message of the run, in the order the controller receives them.
#[derive(Clone)]
pub enum Item {
    State(joint_state_t),
    Setpoint(setpoint_t),
}

/// States 0..`states`; the brain's burst of setpoint samples 0..=50 right after state
/// `burst_after`, then one sample after each later state.
pub fn stream(states: i64, burst_after: i64) -> Vec<Item> {
    let mut v = Vec::new();
    let mut next_sp = 0;
    for k in 0..states {
        v.push(Item::State(state(k)));
        if k == burst_after {
            for j in 0..=50 {
                v.push(Item::Setpoint(setpoint(j)));
            }
            next_sp = 51;
        } else if k > burst_after {
            v.push(Item::Setpoint(setpoint(next_sp)));
            next_sp += 1;
        }
    }
    v
}
