//! A robot described by URDF, for the process roles: the driver's plant and safety limits,
//! the controller's generic law and gains, the brain's joint limits and the channel prefix,
//! all from one file (`--urdf FILE [--joints …] [--lock NAME=Q,…]`).
//!
//! - The robot's id (process names, channel prefix `ID/…`) is `<robot name>` with every
//!   character outside `[A-Za-z0-9_-]` made `_`.
//! - Safety defaults: the URDF's position, velocity and effort limits, a 3-period
//!   watchdog, and the `hold` safe mode with PD gains from M(q0) (a 2 Hz loop). A
//!   `safety.toml` given with `--config DIR` (driver) or `--safety` (controller) wins.
//! - Gains: the law's table in a gains file (`[computed_torque] kp = […] kd = […]`), else
//!   [`GenericGains::from_mass`] at q0 (every joint at 0, or the nearest limit).
//! - Acceleration limits for the brain: not in URDF; `2 × velocity limit` per second unless
//!   the waypoint file gives `max_acceleration`.

use crate::config::{Origin, Source};
use anyhow::Context;
use nalgebra::DMatrix;
use spine_controllers::generic::{GenericGains, GenericLaw};
use spine_controllers::waypoints::JointLimits;
use spine_controllers::DynLaw;
use spine_sim::rigid_plant::RigidBodyPlant;
use spine_urdf::{Robot, Selection};
use std::path::{Path, PathBuf};

/// Which URDF, and which of its joints move.
#[derive(Debug, Clone, PartialEq)]
pub struct UrdfSpec {
    /// The URDF file.
    pub urdf: PathBuf,
    /// The actuated joints, in vector order (`None`: every movable joint).
    pub joints: Option<Vec<String>>,
    /// Positions of the other movable joints, rad or m.
    pub lock: Vec<(String, f64)>,
}

/// A loaded URDF robot.
#[derive(Debug, Clone)]
pub struct UrdfRobot {
    /// The robot.
    pub robot: Robot,
    /// Its id: process names and the channel prefix.
    pub id: String,
    /// The file it came from.
    pub path: PathBuf,
}

/// The robot id for a URDF `<robot name>`.
pub fn robot_id(name: &str) -> String {
    let id: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if id.is_empty() {
        "robot".into()
    } else {
        id
    }
}

impl UrdfSpec {
    /// Loads the robot; the URDF's warnings go to stderr.
    pub fn load(&self) -> anyhow::Result<UrdfRobot> {
        let sel = Selection {
            joints: self.joints.clone(),
            locked: self.lock.clone(),
        };
        let robot = Robot::load(&self.urdf, &sel)?;
        for w in &robot.warnings {
            eprintln!("spine: warning: {}: {w}", self.urdf.display());
        }
        for j in robot.joints().filter(|j| j.lower >= j.upper) {
            eprintln!(
                "spine: warning: {}: joint {}: position limits [{}, {}] leave no range \
                 (URDF's default for a <limit> without lower and upper); taken as unlimited",
                self.urdf.display(),
                j.name,
                j.lower,
                j.upper
            );
        }
        Ok(UrdfRobot {
            id: robot_id(robot.name()),
            robot,
            path: self.urdf.clone(),
        })
    }
}

/// A joint's position window: its limits, or unlimited when they leave no range.
fn window(j: &spine_sim::rbd::JointInfo) -> (f64, f64) {
    if j.lower < j.upper {
        (j.lower, j.upper)
    } else {
        (f64::NEG_INFINITY, f64::INFINITY)
    }
}

impl UrdfRobot {
    /// q0 for default gains: every joint at 0, or at its nearest limit.
    pub fn q_default(&self) -> Vec<f64> {
        self.robot
            .joints()
            .map(|j| {
                let (lo, hi) = window(j);
                0.0_f64.clamp(lo, hi)
            })
            .collect()
    }

    /// M(q) in joint order.
    pub fn mass(&self, q: &[f64]) -> anyhow::Result<DMatrix<f64>> {
        let n = self.robot.dof();
        let mut m = DMatrix::zeros(n, n);
        self.robot.dynamics().mass(q, &mut m)?;
        Ok(m)
    }

    /// The simulated plant, with DC motors from `motors` (a TOML file of `[[motor]]`
    /// tables, one per joint, as plant.toml's) when given.
    pub fn plant(&self, motors: Option<&Path>) -> anyhow::Result<RigidBodyPlant> {
        let plant = RigidBodyPlant::new(self.id.clone(), self.robot.dynamics());
        let Some(path) = motors else {
            return Ok(plant);
        };
        #[derive(serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Motors {
            motor: Vec<spine_sim::motor::DcMotorParams>,
        }
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let m: Motors = toml::from_str(&text).with_context(|| format!("{}", path.display()))?;
        plant
            .with_motors(&m.motor)
            .with_context(|| format!("{}", path.display()))
    }

    /// The safety defaults (see the module comment) as a safety.toml source.
    pub fn safety_source(&self) -> anyhow::Result<Source> {
        let m = self.mass(&self.q_default())?;
        let gains = GenericGains::from_mass("pd_gravity", &m);
        let list = |v: Vec<f64>| -> String {
            let items: Vec<String> = v
                .iter()
                .map(|x| match *x {
                    x if x == f64::INFINITY => "inf".to_string(),
                    x if x == f64::NEG_INFINITY => "-inf".to_string(),
                    x => format!("{x:?}"),
                })
                .collect();
            format!("[{}]", items.join(", "))
        };
        let joints: Vec<_> = self.robot.joints().collect();
        // a URDF without effort limits: the supervisor needs finite ones
        let effort: Vec<f64> = joints
            .iter()
            .map(|j| {
                if j.effort.is_finite() && j.effort > 0.0 {
                    j.effort
                } else {
                    1e4
                }
            })
            .collect();
        let velocity: Vec<f64> = joints
            .iter()
            .map(|j| {
                if j.velocity > 0.0 {
                    j.velocity
                } else {
                    f64::INFINITY
                }
            })
            .collect();
        let text = format!(
            "# safety defaults of {} from its URDF limits\nwatchdog_periods = 3\nsafe_mode = \"hold\"\n\
             effort_limit = {}\nvelocity_limit = {}\nposition_min = {}\nposition_max = {}\nhold_kp = {}\nhold_kd = {}\n",
            self.path.display(),
            list(effort),
            list(velocity),
            list(joints.iter().map(|j| window(j).0).collect()),
            list(joints.iter().map(|j| window(j).1).collect()),
            list(gains.kp),
            list(gains.kd),
        );
        Ok(Source {
            text,
            origin: Origin::BuiltIn(format!("the limits of {}", self.path.display())),
        })
    }

    /// The generic law `law` with gains from `gains` (its `[law]` table) or the defaults.
    pub fn law(&self, law: &str, gains: Option<&Path>) -> anyhow::Result<Box<dyn DynLaw>> {
        let g = match gains {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("reading gains file {}", path.display()))?;
                let mut root: toml::Table =
                    toml::from_str(&text).with_context(|| format!("{}", path.display()))?;
                let table = root
                    .remove(law)
                    .ok_or_else(|| anyhow::anyhow!("{}: no [{law}] table", path.display()))?;
                table
                    .try_into::<GenericGains>()
                    .with_context(|| format!("{}: [{law}]", path.display()))?
            }
            None => GenericGains::from_mass(law, &self.mass(&self.q_default())?),
        };
        let l = GenericLaw::new(law, self.robot.dynamics(), g)
            .map_err(|e| anyhow::anyhow!("{}: law {law:?}: {e}", self.path.display()))?;
        Ok(Box::new(l))
    }

    /// Joint limits for the waypoint planner; `accel` overrides the default accelerations.
    pub fn limits(&self, accel: Option<&[f64]>) -> anyhow::Result<JointLimits> {
        let joints: Vec<_> = self.robot.joints().collect();
        let velocity: Vec<f64> = joints
            .iter()
            .map(|j| {
                if j.velocity.is_finite() && j.velocity > 0.0 {
                    j.velocity
                } else {
                    1.0
                }
            })
            .collect();
        let acceleration = match accel {
            Some(a) if a.len() == joints.len() => a.to_vec(),
            Some(a) => anyhow::bail!(
                "max_acceleration has {} values for {} joints",
                a.len(),
                joints.len()
            ),
            None => velocity.iter().map(|v| 2.0 * v).collect(),
        };
        Ok(JointLimits {
            names: self.robot.joint_names(),
            lower: joints.iter().map(|j| window(j).0).collect(),
            upper: joints.iter().map(|j| window(j).1).collect(),
            velocity,
            acceleration,
        })
    }
}
