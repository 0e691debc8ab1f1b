//! Joint waypoints into a trajectory, as ros2's joint_trajectory_controller would follow
//! them: rest-to-rest segments between consecutive waypoints, either quintic (zero velocity
//! and acceleration at each waypoint, smooth jerk-limited motion) or trapezoidal (constant
//! acceleration, cruise, constant deceleration).
//!
//! A waypoint with a time (`t_s`, from the start) fixes its segment's duration. Without one,
//! the segment takes the shortest time the joints' velocity and acceleration limits allow,
//! all joints synchronised to the slowest. Waypoints outside the joint limits are refused;
//! rest-to-rest segments are monotone, so the whole trajectory stays inside them.
//!
//! Files: TOML (`interpolation = "quintic"`, `[[waypoint]] q = [...]`, optional `t_s`) or CSV
//! (a header naming the joints, with an optional first column `t_s`).

use serde::Deserialize;

/// How segments are shaped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Interpolation {
    /// Quintic rest-to-rest: position, velocity and acceleration continuous.
    #[default]
    Quintic,
    /// Trapezoidal velocity: time-optimal under velocity and acceleration limits.
    Trapezoid,
}

/// Per-joint limits the planner respects.
#[derive(Clone, Debug, PartialEq)]
pub struct JointLimits {
    /// Joint names, in vector order.
    pub names: Vec<String>,
    /// Position limits, rad or m (±∞ for continuous joints).
    pub lower: Vec<f64>,
    /// Upper position limits.
    pub upper: Vec<f64>,
    /// Velocity limits, rad/s or m/s (> 0).
    pub velocity: Vec<f64>,
    /// Acceleration limits, rad/s² or m/s² (> 0).
    pub acceleration: Vec<f64>,
}

/// A waypoint as read: positions and an optional time from the start.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    /// Time from the start, s (`None`: as soon as the limits allow).
    #[serde(default)]
    pub t_s: Option<f64>,
    /// Joint positions, rad or m.
    pub q: Vec<f64>,
}

/// A waypoint file (TOML form).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointFile {
    /// The joints the columns of `q` follow (optional; checked against the robot).
    #[serde(default)]
    pub joints: Option<Vec<String>>,
    /// Segment shape.
    #[serde(default)]
    pub interpolation: Interpolation,
    /// Acceleration limits, rad/s² or m/s², per joint (default: the planner's caller's).
    #[serde(default)]
    pub max_acceleration: Option<Vec<f64>>,
    /// The waypoints, in order; the first is where the trajectory starts.
    pub waypoint: Vec<Waypoint>,
}

/// Why waypoints cannot be planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WaypointError {
    /// The file does not parse.
    #[error("{0}")]
    Parse(String),
    /// Fewer than one waypoint.
    #[error("no waypoints")]
    Empty,
    /// A waypoint with the wrong number of positions.
    #[error("waypoint {index}: {got} positions for {want} joints")]
    Dimension {
        /// 1-based waypoint number.
        index: usize,
        /// Positions given.
        got: usize,
        /// Joints of the robot.
        want: usize,
    },
    /// A position or time that is not finite.
    #[error("waypoint {index}: a value is not finite")]
    NonFinite {
        /// 1-based waypoint number.
        index: usize,
    },
    /// A position outside its joint's limits.
    #[error("waypoint {index}, joint {joint}: {value} is outside its limits [{lower}, {upper}]")]
    OutOfLimits {
        /// 1-based waypoint number.
        index: usize,
        /// The joint's name.
        joint: String,
        /// The position, rad or m.
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
    /// Times that do not increase, or leave a segment too short for the limits.
    #[error("waypoint {index}: {why}")]
    Timing {
        /// 1-based waypoint number.
        index: usize,
        /// What is wrong.
        why: String,
    },
    /// The file names other joints than the robot's.
    #[error("the file's joints {file:?} are not the robot's {robot:?}")]
    Joints {
        /// Joints in the file.
        file: Vec<String>,
        /// Joints of the robot.
        robot: Vec<String>,
    },
    /// Non-positive limits.
    #[error("joint {0}: velocity and acceleration limits must be finite and > 0")]
    Limits(String),
}

/// One rest-to-rest segment of every joint.
#[derive(Clone, Debug, PartialEq)]
struct Segment {
    t0_s: f64,
    duration_s: f64,
    from: Vec<f64>,
    to: Vec<f64>,
    /// Trapezoid only: per joint cruise velocity (signed) and acceleration magnitude.
    cruise: Vec<f64>,
    accel: Vec<f64>,
}

/// A planned trajectory; [`Trajectory::at`] samples it.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    interpolation: Interpolation,
    segments: Vec<Segment>,
    last: Vec<f64>,
}

/// Minimal rest-to-rest time over `d` under `v`, `a`.
fn min_time(shape: Interpolation, d: f64, v: f64, a: f64) -> f64 {
    let d = d.abs();
    if d == 0.0 {
        return 0.0;
    }
    match shape {
        // peak velocity 15d/(8T), peak acceleration 10d/(√3 T²)
        Interpolation::Quintic => (15.0 * d / (8.0 * v)).max((10.0 * d / (3f64.sqrt() * a)).sqrt()),
        Interpolation::Trapezoid => {
            if d <= v * v / a {
                2.0 * (d / a).sqrt()
            } else {
                d / v + v / a
            }
        }
    }
}

/// The cruise speed of a trapezoid covering `d` in exactly `t` with acceleration `a`
/// (`t` at least the minimal time): the smaller root of `v² − a t v + a d = 0`.
fn cruise_speed(d: f64, t: f64, a: f64) -> f64 {
    let d = d.abs();
    if d == 0.0 || t <= 0.0 {
        return 0.0;
    }
    let disc = (a * a * t * t - 4.0 * a * d).max(0.0);
    (a * t - disc.sqrt()) / 2.0
}

impl Trajectory {
    /// Plans `waypoints` under `limits`. The first waypoint is the start (its time, if
    /// given, must be 0).
    pub fn plan(
        shape: Interpolation,
        waypoints: &[Waypoint],
        limits: &JointLimits,
    ) -> Result<Self, WaypointError> {
        let n = limits.names.len();
        for k in 0..n {
            let (v, a) = (limits.velocity[k], limits.acceleration[k]);
            if !(v.is_finite() && v > 0.0 && a.is_finite() && a > 0.0) {
                return Err(WaypointError::Limits(limits.names[k].clone()));
            }
        }
        let first = waypoints.first().ok_or(WaypointError::Empty)?;
        for (i, w) in waypoints.iter().enumerate() {
            let index = i + 1;
            if w.q.len() != n {
                return Err(WaypointError::Dimension {
                    index,
                    got: w.q.len(),
                    want: n,
                });
            }
            if w.q.iter().any(|x| !x.is_finite()) || w.t_s.is_some_and(|t| !t.is_finite()) {
                return Err(WaypointError::NonFinite { index });
            }
            for k in 0..n {
                let (lo, hi) = (limits.lower[k], limits.upper[k]);
                if !(lo..=hi).contains(&w.q[k]) {
                    return Err(WaypointError::OutOfLimits {
                        index,
                        joint: limits.names[k].clone(),
                        value: w.q[k],
                        lower: lo,
                        upper: hi,
                    });
                }
            }
        }
        if first.t_s.is_some_and(|t| t != 0.0) {
            return Err(WaypointError::Timing {
                index: 1,
                why: "the first waypoint is the start: its t_s must be 0 or absent".into(),
            });
        }
        let mut segments = Vec::with_capacity(waypoints.len().saturating_sub(1));
        let mut t = 0.0;
        for (i, pair) in waypoints.windows(2).enumerate() {
            let (a, b) = (&pair[0], &pair[1]);
            let fastest = (0..n)
                .map(|k| {
                    min_time(
                        shape,
                        b.q[k] - a.q[k],
                        limits.velocity[k],
                        limits.acceleration[k],
                    )
                })
                .fold(0.0, f64::max);
            let duration = match b.t_s {
                None => fastest,
                Some(tb) => {
                    let d = tb - t;
                    if d <= 0.0 {
                        return Err(WaypointError::Timing {
                            index: i + 2,
                            why: format!("t_s = {tb} s is not after the previous waypoint ({t} s)"),
                        });
                    }
                    if d < fastest * (1.0 - 1e-9) {
                        return Err(WaypointError::Timing {
                            index: i + 2,
                            why: format!(
                                "{d:.4} s for this segment is faster than the joint limits allow ({fastest:.4} s)"
                            ),
                        });
                    }
                    d
                }
            };
            let (cruise, accel) = (0..n)
                .map(|k| {
                    let d = b.q[k] - a.q[k];
                    let acc = limits.acceleration[k];
                    (cruise_speed(d, duration, acc) * d.signum(), acc)
                })
                .unzip();
            segments.push(Segment {
                t0_s: t,
                duration_s: duration,
                from: a.q.clone(),
                to: b.q.clone(),
                cruise,
                accel,
            });
            t += duration;
        }
        let last = waypoints[waypoints.len() - 1].q.clone();
        Ok(Self {
            interpolation: shape,
            segments,
            last,
        })
    }

    /// The trajectory's length, s (the last waypoint is held afterwards).
    pub fn duration_s(&self) -> f64 {
        self.segments.last().map_or(0.0, |s| s.t0_s + s.duration_s)
    }

    /// Position, velocity and acceleration at `t_s` into the three slices (joint order).
    pub fn at(&self, t_s: f64, q: &mut [f64], qd: &mut [f64], qdd: &mut [f64]) {
        let seg = self
            .segments
            .iter()
            .find(|s| t_s < s.t0_s + s.duration_s && s.duration_s > 0.0);
        let Some(s) = seg.filter(|_| t_s >= 0.0) else {
            let hold = if t_s < 0.0 {
                self.segments.first().map_or(&self.last, |s| &s.from)
            } else {
                &self.last
            };
            q.copy_from_slice(hold);
            qd.iter_mut().for_each(|x| *x = 0.0);
            qdd.iter_mut().for_each(|x| *x = 0.0);
            return;
        };
        let tau = t_s - s.t0_s;
        let t = s.duration_s;
        for k in 0..q.len() {
            let d = s.to[k] - s.from[k];
            let (p, v, a) = match self.interpolation {
                Interpolation::Quintic => {
                    let x = tau / t;
                    let (x2, x3) = (x * x, x * x * x);
                    (
                        10.0 * x3 - 15.0 * x3 * x + 6.0 * x3 * x2,
                        (30.0 * x2 - 60.0 * x3 + 30.0 * x2 * x2) / t,
                        (60.0 * x - 180.0 * x2 + 120.0 * x3) / (t * t),
                    )
                }
                Interpolation::Trapezoid => trapezoid(d, s.cruise[k], s.accel[k], t, tau),
            };
            match self.interpolation {
                Interpolation::Quintic => {
                    q[k] = s.from[k] + d * p;
                    qd[k] = d * v;
                    qdd[k] = d * a;
                }
                Interpolation::Trapezoid => {
                    q[k] = s.from[k] + p;
                    qd[k] = v;
                    qdd[k] = a;
                }
            }
        }
    }
}

/// Displacement, velocity and acceleration at `tau` of a trapezoid over `d` in `t` with
/// cruise velocity `vc` (signed) and acceleration magnitude `a`.
fn trapezoid(d: f64, vc: f64, a: f64, t: f64, tau: f64) -> (f64, f64, f64) {
    if d == 0.0 || vc == 0.0 {
        return (0.0, 0.0, 0.0);
    }
    let sign = d.signum();
    let ta = (vc.abs() / a).min(t / 2.0);
    let v = vc.abs();
    let (p, vel, acc) = if tau < ta {
        (0.5 * a * tau * tau, a * tau, a)
    } else if tau <= t - ta {
        (0.5 * a * ta * ta + v * (tau - ta), v, 0.0)
    } else {
        let r = t - tau;
        (d.abs() - 0.5 * a * r * r, a * r, -a)
    };
    (sign * p, sign * vel, sign * acc)
}

/// Parses a waypoint file: TOML when `path_hint` ends in `.toml`, else CSV.
pub fn parse_file(text: &str, path_hint: &str) -> Result<WaypointFile, WaypointError> {
    if path_hint.ends_with(".toml") {
        return toml::from_str(text).map_err(|e| WaypointError::Parse(e.to_string()));
    }
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    let headers = reader
        .headers()
        .map_err(|e| WaypointError::Parse(format!("CSV header: {e}")))?
        .clone();
    let timed = headers.get(0) == Some("t_s");
    let joints: Vec<String> = headers
        .iter()
        .skip(usize::from(timed))
        .map(str::to_string)
        .collect();
    let mut waypoint = Vec::new();
    for (i, rec) in reader.records().enumerate() {
        let rec = rec.map_err(|e| WaypointError::Parse(format!("CSV row {}: {e}", i + 2)))?;
        let mut values = Vec::with_capacity(rec.len());
        for (c, cell) in rec.iter().enumerate() {
            let x: f64 = cell.parse().map_err(|_| {
                WaypointError::Parse(format!(
                    "CSV row {}, column {}: {cell:?} is not a number",
                    i + 2,
                    c + 1
                ))
            })?;
            values.push(x);
        }
        let t_s = if timed { Some(values.remove(0)) } else { None };
        waypoint.push(Waypoint { t_s, q: values });
    }
    Ok(WaypointFile {
        joints: Some(joints),
        interpolation: Interpolation::Quintic,
        max_acceleration: None,
        waypoint,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> JointLimits {
        JointLimits {
            names: vec!["a".into(), "b".into()],
            lower: vec![-2.0, -1.0],
            upper: vec![2.0, 1.0],
            velocity: vec![1.0, 0.5],
            acceleration: vec![2.0, 1.0],
        }
    }

    fn wp(q: [f64; 2], t_s: Option<f64>) -> Waypoint {
        Waypoint { t_s, q: q.to_vec() }
    }

    /// Samples densely; returns the largest |qd|/v and |qdd|/a seen, and checks continuity.
    fn sweep(tr: &Trajectory, l: &JointLimits) -> (f64, f64) {
        let (mut q, mut qd, mut qdd) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        let (mut vmax, mut amax) = (0.0f64, 0.0f64);
        let mut prev: Option<[f64; 2]> = None;
        let dt = 1e-4;
        let steps = (tr.duration_s() / dt) as usize + 10;
        for i in 0..steps {
            tr.at(i as f64 * dt, &mut q, &mut qd, &mut qdd);
            for k in 0..2 {
                vmax = vmax.max(qd[k].abs() / l.velocity[k]);
                amax = amax.max(qdd[k].abs() / l.acceleration[k]);
                assert!(q[k] >= l.lower[k] - 1e-12 && q[k] <= l.upper[k] + 1e-12);
            }
            if let Some(p) = prev {
                for k in 0..2 {
                    assert!(
                        (q[k] - p[k]).abs() <= l.velocity[k] * dt * 1.001 + 1e-12,
                        "position jumps at {i}"
                    );
                }
            }
            prev = Some(q);
        }
        (vmax, amax)
    }

    #[test]
    fn untimed_segments_are_time_optimal_and_respect_the_limits() {
        let l = limits();
        for shape in [Interpolation::Quintic, Interpolation::Trapezoid] {
            let w = [
                wp([0.0, 0.0], None),
                wp([1.5, -0.5], None),
                wp([-1.0, 0.8], None),
            ];
            let tr = Trajectory::plan(shape, &w, &l).expect("plans");
            let (v, a) = sweep(&tr, &l);
            // the slowest joint reaches a limit (time-optimal) and none exceeds one
            assert!(
                v <= 1.0 + 1e-9 && a <= 1.0 + 1e-6,
                "{shape:?}: v {v}, a {a}"
            );
            assert!(
                v > 0.999 || a > 0.999,
                "{shape:?}: not time-optimal (v {v}, a {a})"
            );
            let (mut q, mut qd, mut qdd) = ([0.0; 2], [0.0; 2], [0.0; 2]);
            tr.at(tr.duration_s() + 1.0, &mut q, &mut qd, &mut qdd);
            assert_eq!((q, qd), ([-1.0, 0.8], [0.0, 0.0]));
        }
    }

    #[test]
    fn timed_waypoints_are_reached_at_their_times() {
        let l = limits();
        let w = [
            wp([0.0, 0.0], Some(0.0)),
            wp([1.0, 0.2], Some(3.0)),
            wp([0.5, -0.2], Some(5.0)),
        ];
        for shape in [Interpolation::Quintic, Interpolation::Trapezoid] {
            let tr = Trajectory::plan(shape, &w, &l).expect("plans");
            let (mut q, mut qd, mut qdd) = ([0.0; 2], [0.0; 2], [0.0; 2]);
            tr.at(3.0 - 1e-9, &mut q, &mut qd, &mut qdd);
            assert!(
                (q[0] - 1.0).abs() < 1e-6 && (q[1] - 0.2).abs() < 1e-6,
                "{shape:?}: {q:?}"
            );
            assert!((tr.duration_s() - 5.0).abs() < 1e-12);
            sweep(&tr, &l);
        }
    }

    #[test]
    fn bad_waypoints_are_refused_with_the_reason() {
        let l = limits();
        let plan = |w: &[Waypoint]| Trajectory::plan(Interpolation::Quintic, w, &l);
        assert!(matches!(plan(&[]), Err(WaypointError::Empty)));
        assert!(matches!(
            plan(&[wp([0.0, 0.0], None), wp([2.5, 0.0], None)]),
            Err(WaypointError::OutOfLimits { index: 2, .. })
        ));
        assert!(matches!(
            plan(&[wp([0.0, f64::NAN], None)]),
            Err(WaypointError::NonFinite { index: 1 })
        ));
        assert!(matches!(
            plan(&[wp([0.0, 0.0], None), wp([1.0, 0.0], Some(0.1))]),
            Err(WaypointError::Timing { index: 2, .. })
        ));
        assert!(matches!(
            plan(&[
                wp([0.0, 0.0], None),
                Waypoint {
                    t_s: None,
                    q: vec![1.0]
                }
            ]),
            Err(WaypointError::Dimension {
                index: 2,
                got: 1,
                want: 2
            })
        ));
    }

    #[test]
    fn csv_and_toml_files_parse() {
        let f = parse_file("t_s,a,b\n0,0,0\n2.5,1,0.5\n", "w.csv").expect("csv");
        assert_eq!(f.joints, Some(vec!["a".to_string(), "b".to_string()]));
        assert_eq!(f.waypoint[1], wp([1.0, 0.5], Some(2.5)));
        let f = parse_file("a,b\n0,0\n1,x\n", "w.csv").expect_err("not a number");
        assert!(f.to_string().contains("row 3, column 2"), "{f}");
        let t = parse_file(
            "interpolation = \"trapezoid\"\n[[waypoint]]\nq = [0, 0]\n[[waypoint]]\nq = [1, 0]\n",
            "w.toml",
        )
        .expect("toml");
        assert_eq!(t.interpolation, Interpolation::Trapezoid);
        assert!(parse_file("[[waypoint]]\nq = [0]\nspeed = 2\n", "w.toml").is_err());
    }
}
