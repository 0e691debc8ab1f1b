//! Scenarios of MODELS.md as pure functions of trajectory time: the arm3 straight line
//! (`line-u`, `line-a`), the arm2 sinusoids (`sinusoid`) and the balancer's plans of stand,
//! drive and turn segments (`stand:3,drive:1.0,turn:1.57`). `spine brain` streams them as
//! setpoints; run analysis compares a run's joint states with them.

use spine_sim::arm3::KinematicsError;

use crate::trajectory::{arm2_reference, Arm3Line, BalancerProfile, LineCase, Trapezoid};

/// One segment of a balancer plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Segment {
    /// Balance in place for this long.
    Stand {
        /// How long, s (≥ 0; the last segment is held whatever its length).
        duration_s: f64,
    },
    /// Drive forward (backward when negative) on a trapezoidal profile.
    Drive {
        /// How far, m.
        distance_m: f64,
    },
    /// Turn on the spot on a trapezoidal profile.
    Turn {
        /// By how much, rad (counter-clockwise when positive).
        angle_rad: f64,
    },
}

/// Top speed of a drive, m/s.
pub const DRIVE_V_MPS: f64 = 0.5;
/// Acceleration of a drive, m/s².
pub const DRIVE_A_MPS2: f64 = 0.5;
/// Top turn rate, rad/s.
pub const TURN_V_RADPS: f64 = 1.0;
/// Angular acceleration of a turn, rad/s².
pub const TURN_A_RADPS2: f64 = 1.0;

/// What a sample asks the controller to do (`setpoint_t`'s `MODE_*` codes on the bus).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SetpointMode {
    /// Follow q, q̇, q̈.
    Track,
    /// Balancer: balance in place.
    Stand,
    /// Balancer: drive forward by the sample's target, m.
    Drive,
    /// Balancer: turn by the sample's target, rad.
    Turn,
}

/// One setpoint sample of a scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioSample {
    /// What the sample asks for.
    pub mode: SetpointMode,
    /// Desired joint positions (balancer: x m, theta1, theta2, psi rad).
    pub q: Vec<f64>,
    /// Desired joint velocities.
    pub qd: Vec<f64>,
    /// Desired joint accelerations.
    pub qdd: Vec<f64>,
    /// Balancer: distance (m) of a drive or angle (rad) of a turn; else 0.
    pub target: f64,
}

fn sample(mode: SetpointMode, q: &[f64], qd: &[f64], qdd: &[f64], target: f64) -> ScenarioSample {
    ScenarioSample {
        mode,
        q: q.to_vec(),
        qd: qd.to_vec(),
        qdd: qdd.to_vec(),
        target,
    }
}

/// Why a scenario could not be parsed or sampled.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// A plan segment's value is not a number.
    #[error("segment {part:?}: {value:?} is not a number")]
    NotANumber {
        /// The segment as written.
        part: String,
        /// Its value as written.
        value: String,
    },
    /// A plan segment's value is NaN or infinite.
    #[error("segment {part:?}: value must be finite")]
    NotFinite {
        /// The segment as written.
        part: String,
    },
    /// A `stand` segment with a negative duration.
    #[error("segment {part:?}: a duration cannot be negative")]
    NegativeDuration {
        /// The segment as written.
        part: String,
    },
    /// A plan segment other than stand, drive or turn.
    #[error("unknown segment {kind:?} (stand:S, drive:M, turn:RAD)")]
    UnknownSegment {
        /// The segment's kind as written.
        kind: String,
    },
    /// A scenario name the robot does not have.
    #[error("unknown {robot} scenario {name:?}")]
    UnknownScenario {
        /// The robot.
        robot: String,
        /// The scenario name as given.
        name: String,
    },
    /// A robot other than arm3, arm2 or balancer.
    #[error("unknown robot {robot:?} (arm3, arm2, balancer)")]
    UnknownRobot {
        /// The robot name as given.
        robot: String,
    },
    /// The arm3 line left the arm's reach.
    #[error("inverse kinematics at t = {t_s} s")]
    InverseKinematics {
        /// Trajectory time of the sample, s.
        t_s: f64,
        /// What the inverse kinematics said.
        #[source]
        source: KinematicsError,
    },
    /// A balancer plan without segments.
    #[error("empty plan")]
    EmptyPlan,
}

/// A scenario: a pure function of trajectory time.
#[derive(Clone, Debug)]
pub enum Scenario {
    /// The arm3 straight-line task of seed 000.
    Arm3(Box<Arm3Line>),
    /// The arm2 sinusoids of seed 002.
    Arm2,
    /// A balancer plan, run in order, the last segment held.
    Balancer(Vec<Segment>),
    /// Joint waypoints of any robot (`spine brain --waypoints`), the last one held.
    Waypoints {
        /// The planned trajectory.
        trajectory: Box<crate::waypoints::Trajectory>,
        /// The robot's joints, in the vectors' order.
        names: Vec<String>,
    },
}

/// Parses a balancer plan: comma-separated `stand:SECONDS`, `drive:METRES` and
/// `turn:RADIANS` segments (a missing value is 0); an empty plan is `stand`.
pub fn parse_plan(text: &str) -> Result<Vec<Segment>, ScenarioError> {
    let mut v = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (kind, val) = part.split_once(':').unwrap_or((part, ""));
        let x: f64 = if val.is_empty() {
            0.0
        } else {
            val.parse().map_err(|_| ScenarioError::NotANumber {
                part: part.to_owned(),
                value: val.to_owned(),
            })?
        };
        if !x.is_finite() {
            return Err(ScenarioError::NotFinite {
                part: part.to_owned(),
            });
        }
        v.push(match kind {
            "stand" if x >= 0.0 => Segment::Stand { duration_s: x },
            "stand" => {
                return Err(ScenarioError::NegativeDuration {
                    part: part.to_owned(),
                })
            }
            "drive" => Segment::Drive { distance_m: x },
            "turn" => Segment::Turn { angle_rad: x },
            other => {
                return Err(ScenarioError::UnknownSegment {
                    kind: other.to_owned(),
                })
            }
        });
    }
    if v.is_empty() {
        v.push(Segment::Stand { duration_s: 0.0 });
    }
    Ok(v)
}

impl Scenario {
    /// The scenario `name` of `robot` (`None`: line-u, sinusoid or stand); for the
    /// balancer, `name` is a plan ([`parse_plan`]).
    pub fn parse(robot: &str, name: Option<&str>) -> Result<Scenario, ScenarioError> {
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
            ("arm3" | "arm2", Some(s)) => Err(ScenarioError::UnknownScenario {
                robot: robot.to_owned(),
                name: s.to_owned(),
            }),
            (r, _) => Err(ScenarioError::UnknownRobot {
                robot: r.to_owned(),
            }),
        }
    }

    /// The joint names of the robot, in the order of the samples' vectors.
    pub fn joint_names(&self) -> Vec<String> {
        if let Scenario::Waypoints { names, .. } = self {
            return names.clone();
        }
        let v: &[&str] = match self {
            Scenario::Arm3(_) => &["q1", "q2", "q3"],
            Scenario::Arm2 => &["q1", "q2"],
            Scenario::Balancer(_) => &["x", "theta1", "theta2", "psi"],
            Scenario::Waypoints { .. } => &[],
        };
        v.iter().map(|s| (*s).to_owned()).collect()
    }

    /// The sample (mode, q, qd, qdd, target) at trajectory time `t_s`.
    pub fn at(&mut self, t_s: f64) -> Result<ScenarioSample, ScenarioError> {
        match self {
            Scenario::Arm3(line) => {
                let r = line
                    .at(t_s)
                    .map_err(|source| ScenarioError::InverseKinematics { t_s, source })?;
                Ok(sample(
                    SetpointMode::Track,
                    r.q.as_slice(),
                    r.qd.as_slice(),
                    r.qdd.as_slice(),
                    0.0,
                ))
            }
            Scenario::Arm2 => {
                let r = arm2_reference(t_s);
                Ok(sample(
                    SetpointMode::Track,
                    r.q.as_slice(),
                    r.qd.as_slice(),
                    r.qdd.as_slice(),
                    0.0,
                ))
            }
            Scenario::Balancer(plan) => plan_at(plan, t_s),
            Scenario::Waypoints { trajectory, names } => {
                let n = names.len();
                let (mut q, mut qd, mut qdd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
                trajectory.at(t_s, &mut q, &mut qd, &mut qdd);
                Ok(sample(SetpointMode::Track, &q, &qd, &qdd, 0.0))
            }
        }
    }
}

/// A segment as a profile from where the plan stands (`x`, `psi`) when it starts: the
/// profile, its mode, its target and its duration.
fn segment_profile(seg: Segment, x: f64, psi: f64) -> (BalancerProfile, SetpointMode, f64, f64) {
    match seg {
        Segment::Stand { duration_s } => (
            BalancerProfile::Stand {
                x_m: x,
                psi_rad: psi,
            },
            SetpointMode::Stand,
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
                SetpointMode::Drive,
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
                SetpointMode::Turn,
                angle_rad,
                tr.duration_s(),
            )
        }
    }
}

/// The sample of a balancer plan at `t_s`: the segment running then, the last one held.
fn plan_at(plan: &[Segment], t_s: f64) -> Result<ScenarioSample, ScenarioError> {
    let (mut x, mut psi, mut t0) = (0.0, 0.0, 0.0);
    for (i, seg) in plan.iter().enumerate() {
        let last = i + 1 == plan.len();
        let (profile, mode, target, dur) = segment_profile(*seg, x, psi);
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
    Err(ScenarioError::EmptyPlan)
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
    fn errors_read_as_before() {
        let e = |r: Result<Scenario, ScenarioError>| r.expect_err("an error").to_string();
        assert_eq!(
            e(Scenario::parse("balancer", Some("drive:abc"))),
            "segment \"drive:abc\": \"abc\" is not a number"
        );
        assert_eq!(
            e(Scenario::parse("balancer", Some("jump:3"))),
            "unknown segment \"jump\" (stand:S, drive:M, turn:RAD)"
        );
        assert_eq!(
            e(Scenario::parse("arm3", Some("circle"))),
            "unknown arm3 scenario \"circle\""
        );
        assert_eq!(
            e(Scenario::parse("hexapod", None)),
            "unknown robot \"hexapod\" (arm3, arm2, balancer)"
        );
    }

    #[test]
    fn balancer_plan_ends_where_it_should() {
        let mut s = Scenario::Balancer(parse_plan("stand:1,drive:1.0,turn:1.5").expect("plan"));
        let end = s.at(1000.0).expect("at");
        assert!((end.q[0] - 1.0).abs() < 1e-12 && (end.q[3] - 1.5).abs() < 1e-12);
        assert_eq!(end.qd, vec![0.0; 4]);
        let early = s.at(0.5).expect("at");
        assert_eq!(early.mode, SetpointMode::Stand);
        assert_eq!(early.q, vec![0.0; 4]);
    }
}
