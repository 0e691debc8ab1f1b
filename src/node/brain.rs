//! `spine brain`: the planner. Streams `setpoint_t` samples for a scenario of MODELS.md,
//! each tagged with its trajectory time `t_s`, a fixed lookahead ahead of real time so
//! that the controller (which owns trajectory time, see `node::controller`) always has
//! the sample it needs.

use std::time::{Duration, Instant};

use spine_controllers::trajectory::{
    arm2_reference, Arm3Line, BalancerProfile, LineCase, Trapezoid,
};

use super::secure::{self, AuthArgs, Reloader};
use super::{shutdown_flag, stopping, CommonArgs, Health, Heartbeat};
use crate::cli_values::Real;
use crate::msg::{joint_state_t, setpoint_t, Message};
use crate::timing::{now_utime, LoopReport, Ticker};

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Scenarios:\n  \
    arm3:     line-u (4 s, uniform speed), line-a (1 s, uniform acceleration)\n  \
    arm2:     sinusoid (qd = 1.5 sin 2t (1-e^-0.05t^3), sin 3t (1-e^-0.05t^3))\n  \
    balancer: a comma-separated plan of segments, run in order, the last one held:\n            \
    stand:SECONDS, drive:METRES, turn:RADIANS   (default: stand)\n\n\
    Examples:\n  \
    spine brain --robot arm3 --scenario line-u\n  \
    spine brain --robot balancer --scenario stand:3,drive:1.0,stand:2,turn:1.57")]
pub struct BrainArgs {
    /// Which robot: arm3, arm2 or balancer.
    #[arg(long)]
    pub robot: String,
    /// The scenario (see below). Default: line-u, sinusoid or stand.
    #[arg(long)]
    pub scenario: Option<String>,
    /// Setpoint sample rate, Hz (1 to 20000).
    #[arg(
        long,
        default_value_t = 1000.0,
        value_name = "HZ",
        value_parser = Real::closed(1.0, 20_000.0, "Hz").parser()
    )]
    pub rate_hz: f64,
    /// How far ahead of real time samples are sent, s (0 to 5).
    #[arg(
        long,
        default_value_t = 0.05,
        value_name = "SECONDS",
        value_parser = Real::closed(0.0, 5.0, "s").parser()
    )]
    pub lookahead_s: f64,
    /// Start streaming at once instead of waiting for the driver's first joint state.
    #[arg(long)]
    pub no_wait: bool,
    /// With --keys: sign setpoints with a key of this role (the policy must allow it on
    /// <PREFIX>/SETPOINT).
    #[arg(long, default_value = "brain", value_name = "ROLE")]
    pub sign_as: String,
    #[command(flatten)]
    pub auth: AuthArgs,
    #[command(flatten)]
    pub common: CommonArgs,
}

/// One segment of a balancer plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Segment {
    Stand { duration_s: f64 },
    Drive { distance_m: f64 },
    Turn { angle_rad: f64 },
}

/// Drive and turn profile limits.
pub const DRIVE_V_MPS: f64 = 0.5;
pub const DRIVE_A_MPS2: f64 = 0.5;
pub const TURN_V_RADPS: f64 = 1.0;
pub const TURN_A_RADPS2: f64 = 1.0;

/// One setpoint sample of a scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioSample {
    /// One of `setpoint_t::MODE_*`.
    pub mode: i8,
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub qdd: Vec<f64>,
    /// Balancer: distance (m) of a drive or angle (rad) of a turn; else 0.
    pub target: f64,
}

fn sample(mode: i8, q: &[f64], qd: &[f64], qdd: &[f64], target: f64) -> ScenarioSample {
    ScenarioSample {
        mode,
        q: q.to_vec(),
        qd: qd.to_vec(),
        qdd: qdd.to_vec(),
        target,
    }
}

/// A scenario: a pure function of trajectory time.
#[derive(Clone, Debug)]
pub enum Scenario {
    Arm3(Box<Arm3Line>),
    Arm2,
    Balancer(Vec<Segment>),
}

pub fn parse_plan(text: &str) -> anyhow::Result<Vec<Segment>> {
    let mut v = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (kind, val) = part.split_once(':').unwrap_or((part, ""));
        let x: f64 = if val.is_empty() {
            0.0
        } else {
            val.parse()
                .map_err(|_| anyhow::anyhow!("segment {part:?}: {val:?} is not a number"))?
        };
        if !x.is_finite() {
            anyhow::bail!("segment {part:?}: value must be finite");
        }
        v.push(match kind {
            "stand" if x >= 0.0 => Segment::Stand { duration_s: x },
            "stand" => anyhow::bail!("segment {part:?}: a duration cannot be negative"),
            "drive" => Segment::Drive { distance_m: x },
            "turn" => Segment::Turn { angle_rad: x },
            other => anyhow::bail!("unknown segment {other:?} (stand:S, drive:M, turn:RAD)"),
        });
    }
    if v.is_empty() {
        v.push(Segment::Stand { duration_s: 0.0 });
    }
    Ok(v)
}

impl Scenario {
    pub fn parse(robot: &str, name: Option<&str>) -> anyhow::Result<Scenario> {
        match (robot, name) {
            ("arm3", None | Some("line-u")) => {
                Ok(Scenario::Arm3(Box::new(Arm3Line::paper(LineCase::Uniform))))
            }
            ("arm3", Some("line-a")) => Ok(Scenario::Arm3(Box::new(Arm3Line::paper(
                LineCase::Accelerating,
            )))),
            ("arm2", None | Some("sinusoid")) => Ok(Scenario::Arm2),
            ("balancer", None) => Ok(Scenario::Balancer(parse_plan("stand")?)),
            ("balancer", Some(p)) => Ok(Scenario::Balancer(parse_plan(p)?)),
            ("arm3" | "arm2", Some(s)) => anyhow::bail!("unknown {robot} scenario {s:?}"),
            (r, _) => anyhow::bail!("unknown robot {r:?} (arm3, arm2, balancer)"),
        }
    }

    pub fn joint_names(&self) -> Vec<String> {
        let v: &[&str] = match self {
            Scenario::Arm3(_) => &["q1", "q2", "q3"],
            Scenario::Arm2 => &["q1", "q2"],
            Scenario::Balancer(_) => &["x", "theta1", "theta2", "psi"],
        };
        v.iter().map(|s| (*s).to_owned()).collect()
    }

    /// (mode, q, qd, qdd, target) at trajectory time `t_s`.
    pub fn at(&mut self, t_s: f64) -> anyhow::Result<ScenarioSample> {
        match self {
            Scenario::Arm3(line) => {
                let r = line
                    .at(t_s)
                    .map_err(|e| anyhow::anyhow!("inverse kinematics at t = {t_s} s: {e}"))?;
                Ok(sample(
                    setpoint_t::MODE_TRACK,
                    r.q.as_slice(),
                    r.qd.as_slice(),
                    r.qdd.as_slice(),
                    0.0,
                ))
            }
            Scenario::Arm2 => {
                let r = arm2_reference(t_s);
                Ok(sample(
                    setpoint_t::MODE_TRACK,
                    r.q.as_slice(),
                    r.qd.as_slice(),
                    r.qdd.as_slice(),
                    0.0,
                ))
            }
            Scenario::Balancer(plan) => {
                let (mut x, mut psi, mut t0) = (0.0, 0.0, 0.0);
                for (i, seg) in plan.iter().enumerate() {
                    let last = i + 1 == plan.len();
                    let (profile, mode, target, dur) = match *seg {
                        Segment::Stand { duration_s } => (
                            BalancerProfile::Stand {
                                x_m: x,
                                psi_rad: psi,
                            },
                            setpoint_t::MODE_STAND,
                            0.0,
                            duration_s,
                        ),
                        Segment::Drive { distance_m } => {
                            let tr = Trapezoid {
                                distance: distance_m,
                                v_max: DRIVE_V_MPS,
                                a_max: DRIVE_A_MPS2,
                            };
                            (
                                BalancerProfile::Drive {
                                    x0_m: x,
                                    psi_rad: psi,
                                    profile: tr,
                                },
                                setpoint_t::MODE_DRIVE,
                                distance_m,
                                tr.duration_s(),
                            )
                        }
                        Segment::Turn { angle_rad } => {
                            let tr = Trapezoid {
                                distance: angle_rad,
                                v_max: TURN_V_RADPS,
                                a_max: TURN_A_RADPS2,
                            };
                            (
                                BalancerProfile::Turn {
                                    x_m: x,
                                    psi0_rad: psi,
                                    profile: tr,
                                },
                                setpoint_t::MODE_TURN,
                                angle_rad,
                                tr.duration_s(),
                            )
                        }
                    };
                    if t_s < t0 + dur || last {
                        let r = profile.at(t_s - t0);
                        return Ok(sample(
                            mode,
                            r.q.as_slice(),
                            r.qd.as_slice(),
                            r.qdd.as_slice(),
                            target,
                        ));
                    }
                    match *seg {
                        Segment::Drive { distance_m } => x += distance_m,
                        Segment::Turn { angle_rad } => psi += angle_rad,
                        Segment::Stand { .. } => {}
                    }
                    t0 += dur;
                }
                anyhow::bail!("empty plan")
            }
        }
    }
}

pub fn run(args: &BrainArgs) -> anyhow::Result<()> {
    if !(args.rate_hz.is_finite() && args.rate_hz > 0.0 && args.rate_hz <= 20_000.0) {
        anyhow::bail!("--rate-hz must be in (0, 20000]");
    }
    if !(args.lookahead_s.is_finite() && (0.0..=5.0).contains(&args.lookahead_s)) {
        anyhow::bail!("--lookahead-s must be between 0 and 5 s");
    }
    let mut scenario = Scenario::parse(&args.robot, args.scenario.as_deref())?;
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
            msg.mode = sp.mode;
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
    fn plan_parsing_and_errors() {
        assert_eq!(
            parse_plan("stand:2, drive:1.5,turn:-1").expect("plan"),
            vec![
                Segment::Stand { duration_s: 2.0 },
                Segment::Drive { distance_m: 1.5 },
                Segment::Turn { angle_rad: -1.0 }
            ]
        );
        assert!(parse_plan("jump:3").is_err());
        assert!(parse_plan("drive:abc").is_err());
        assert!(parse_plan("stand:-1").is_err());
        assert!(parse_plan("drive:nan").is_err());
    }

    #[test]
    fn balancer_plan_ends_where_it_should() {
        let mut s = Scenario::Balancer(parse_plan("stand:1,drive:1.0,turn:1.5").expect("plan"));
        let end = s.at(1000.0).expect("at");
        assert!((end.q[0] - 1.0).abs() < 1e-12 && (end.q[3] - 1.5).abs() < 1e-12);
        assert_eq!(end.qd, vec![0.0; 4]);
        let early = s.at(0.5).expect("at");
        assert_eq!(early.mode, setpoint_t::MODE_STAND);
        assert_eq!(early.q, vec![0.0; 4]);
    }
}
