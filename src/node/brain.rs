//! `spine brain`: the planner. Streams `setpoint_t` samples for a scenario of MODELS.md,
//! each tagged with its trajectory time `t_s`, a fixed lookahead ahead of real time so
//! that the controller (which owns trajectory time, see `node::controller`) always has
//! the sample it needs. The scenarios themselves are pure functions of trajectory time,
//! in [`spine_controllers::scenario`].

use anyhow::Context;
use std::time::{Duration, Instant};

use spine_controllers::scenario::{Scenario, SetpointMode};

use super::secure::{self, AuthOptions, Reloader};
use super::{shutdown_flag, stopping, CommonOptions, Health, Heartbeat};
use crate::msg::{joint_state_t, setpoint_t, Message};
use crate::timing::{now_utime, LoopReport, Ticker};

/// What `spine brain` streams, how fast and how far ahead.
#[derive(Debug, Clone)]
pub struct BrainOptions {
    /// Which robot: arm3, arm2 or balancer (ignored with `urdf`).
    pub robot: String,
    /// A URDF robot instead, following `waypoints`.
    pub urdf: Option<crate::urdf_robot::UrdfSpec>,
    /// The waypoint file (needed with `urdf`).
    pub waypoints: Option<std::path::PathBuf>,
    /// The scenario ([`Scenario::parse`]); `None`: line-u, sinusoid or stand.
    pub scenario: Option<String>,
    /// Setpoint sample rate, Hz (1 to 20000).
    pub rate_hz: f64,
    /// How far ahead of real time samples are sent, s (0 to 5).
    pub lookahead_s: f64,
    /// Start streaming at once instead of waiting for the driver's first joint state.
    pub no_wait: bool,
    /// With --keys: sign setpoints with a key of this role (the policy must allow it on
    /// `<PREFIX>/SETPOINT`).
    pub sign_as: String,
    /// Keys to sign setpoints with.
    pub auth: AuthOptions,
    /// Bus, prefix, source id, run length and heartbeat.
    pub common: CommonOptions,
}

/// The `setpoint_t` code of a sample's mode.
pub fn mode_code(mode: SetpointMode) -> i8 {
    match mode {
        SetpointMode::Track => setpoint_t::MODE_TRACK,
        SetpointMode::Stand => setpoint_t::MODE_STAND,
        SetpointMode::Drive => setpoint_t::MODE_DRIVE,
        SetpointMode::Turn => setpoint_t::MODE_TURN,
    }
}

/// The scenario of `args` and the robot id: waypoints for a URDF robot, else the paper
/// robot's scenario.
pub fn scenario_of(args: &BrainOptions) -> anyhow::Result<(Scenario, String)> {
    let Some(spec) = &args.urdf else {
        return Ok((
            Scenario::parse(&args.robot, args.scenario.as_deref())?,
            args.robot.clone(),
        ));
    };
    let path = args
        .waypoints
        .as_ref()
        .ok_or_else(|| anyhow::anyhow!("a URDF robot's brain needs --waypoints FILE"))?;
    waypoint_scenario(spec, path)
}

/// The waypoints of `path` planned within the limits of the URDF robot `spec`, and the
/// robot id.
pub fn waypoint_scenario(
    spec: &crate::urdf_robot::UrdfSpec,
    path: &std::path::Path,
) -> anyhow::Result<(Scenario, String)> {
    let robot = spec.load()?;
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let file = spine_controllers::waypoints::parse_file(&text, &path.to_string_lossy())
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let names = robot.robot.joint_names();
    if let Some(j) = &file.joints {
        if *j != names {
            anyhow::bail!(
                "{}: {}",
                path.display(),
                spine_controllers::waypoints::WaypointError::Joints {
                    file: j.clone(),
                    robot: names
                }
            );
        }
    }
    let limits = robot.limits(file.max_acceleration.as_deref())?;
    let trajectory =
        spine_controllers::waypoints::Trajectory::plan(file.interpolation, &file.waypoint, &limits)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    eprintln!(
        "brain-{}: {} waypoints from {}, {:.3} s",
        robot.id,
        file.waypoint.len(),
        path.display(),
        trajectory.duration_s()
    );
    Ok((
        Scenario::Waypoints {
            trajectory: Box::new(trajectory),
            names,
        },
        robot.id,
    ))
}

/// `spine brain`: streams the scenario's setpoints until stopped.
pub fn run(args: &BrainOptions) -> anyhow::Result<()> {
    if !(args.rate_hz.is_finite() && args.rate_hz > 0.0 && args.rate_hz <= 20_000.0) {
        anyhow::bail!("--rate-hz must be in (0, 20000]");
    }
    if !(args.lookahead_s.is_finite() && (0.0..=5.0).contains(&args.lookahead_s)) {
        anyhow::bail!("--lookahead-s must be between 0 and 5 s");
    }
    let (mut scenario, robot) = scenario_of(args)?;
    let args = &BrainOptions {
        robot,
        ..args.clone()
    };
    let stop = shutdown_flag()?;
    let ch = args.common.channels(&args.robot);
    let source_id = args.common.source_id();
    let mut lcm = args.common.open_lcm()?;
    let publisher = lcm.publisher();
    let mut signer = args.auth.signer(&args.sign_as, source_id)?;
    let mut reloader = Reloader::register()?;
    let mut hb = Heartbeat::new(
        publisher.clone(),
        &ch,
        "brain",
        "brain",
        source_id,
        args.common.status_hz,
    );
    let started = Instant::now();
    let deadline = args.common.duration_s.map(Duration::from_secs_f64);
    if !args.no_wait {
        eprintln!("brain: waiting for {}", ch.joint_state());
        // any joint state, plain or signed (the brain only waits for the driver; it
        // does not act on the state, so it does not check the signature)
        let (_s, rx) = lcm.subscribe_raw_channel(&regex::escape(&ch.joint_state()), 16)?;
        loop {
            if stopping(&stop) || deadline.is_some_and(|d| started.elapsed() >= d) {
                return Ok(());
            }
            lcm.handle_timeout(Duration::from_millis(50))?;
            if rx
                .try_iter()
                .any(|m| joint_state_t::decode(&crate::auth::payload_of(&m.msg)).is_ok())
            {
                break;
            }
        }
    }
    let names = scenario.joint_names();
    let n = names.len();
    let mut msg = setpoint_t {
        source_id,
        num_joints: n as i32,
        names,
        ..Default::default()
    };
    let dt = 1.0 / args.rate_hz;
    // sample k is at k / rate exactly (not a running sum of steps)
    let mut k: u64 = 0;
    let mut next_t = 0.0;
    let t_run = Instant::now();
    let mut ticker = Ticker::new(Duration::from_secs_f64(dt));
    let mut sent: i64 = 0;
    let mut send_errors: i64 = 0;
    eprintln!(
        "brain: streaming {} setpoints on {}",
        args.robot,
        ch.setpoint()
    );
    while !stopping(&stop) && deadline.is_none_or(|d| started.elapsed() < d) {
        let horizon = t_run.elapsed().as_secs_f64() + args.lookahead_s;
        while next_t <= horizon {
            let sp = scenario.at(next_t)?;
            msg.utime = now_utime();
            msg.seq += 1;
            msg.mode = mode_code(sp.mode);
            msg.t_s = next_t;
            msg.q = sp.q;
            msg.qd = sp.qd;
            msg.qdd = sp.qdd;
            msg.target = sp.target;
            // a failed send (e.g. a firewall drop: EPERM) is counted, not fatal: the
            // controller extrapolates over a missing sample
            match secure::publish(&publisher, signer.as_mut(), &ch.setpoint(), &msg) {
                Ok(()) => sent += 1,
                Err(e) => {
                    if send_errors == 0 {
                        eprintln!(
                            "brain: publishing a setpoint failed ({e}); counting further failures"
                        );
                    }
                    send_errors += 1;
                }
            }
            k += 1;
            next_t = k as f64 / args.rate_hz;
        }
        ticker.wait();
        if reloader.asked() {
            reloader.reload("brain", &args.auth, signer.as_mut(), None);
        }
        let now = now_utime();
        if hb.due(now) {
            let mut counters = vec![
                ("setpoints_sent", sent),
                ("send_errors", send_errors),
                ("setpoints_signed", i64::from(signer.is_some())),
            ];
            counters.extend(reloader.counters());
            let _ = hb.publish(
                now,
                &Health::ok(1, "streaming"),
                &LoopReport::default(),
                &counters,
            );
        }
    }
    eprintln!("brain: stopped after {sent} setpoints (t = {next_t:.3} s)");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_map_to_the_message_codes() {
        assert_eq!(mode_code(SetpointMode::Track), 0);
        assert_eq!(mode_code(SetpointMode::Stand), 1);
        assert_eq!(mode_code(SetpointMode::Drive), 2);
        assert_eq!(mode_code(SetpointMode::Turn), 3);
    }
}
