//! `spine controller`'s command line.

use std::path::PathBuf;

use spine::node::controller::ControllerOptions;

use super::{AuthArgs, CommonArgs};

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples:\n  \
    spine controller lqr_derived --robot balancer\n  \
    spine controller pct --robot arm3\n  \
    spine controller npd_plus --robot arm2 --gains my_gains.toml\n\n\
    LAW is a table name in the robot's gains.toml (config/robots/<robot>/gains.toml).")]
pub(crate) struct ControllerArgs {
    /// The law: a table in the gains file, e.g. pct, pct_acc, ct, npd_plus, lqr_derived.
    pub(crate) law: String,
    /// Which robot: arm3, arm2 or balancer (or --urdf, whose laws are pid, pd_gravity,
    /// computed_torque and gravity_comp).
    #[arg(long, required_unless_present = "urdf", conflicts_with = "urdf")]
    pub(crate) robot: Option<String>,
    /// A URDF robot instead of --robot: a generic law on its rigid-body model, gains from
    /// the law's table in --gains or derived from M(q0).
    #[command(flatten)]
    pub(crate) urdf: super::UrdfArgs,
    /// Gains file (default: config/robots/<robot>/gains.toml).
    #[arg(long, value_name = "FILE")]
    pub(crate) gains: Option<PathBuf>,
    /// Safety file whose position windows and velocity limits bound the states this
    /// controller answers (default: config/robots/<robot>/safety.toml, the driver's).
    /// States outside them get no command and are counted as implausible_states.
    #[arg(long, value_name = "FILE")]
    pub(crate) safety: Option<PathBuf>,
    /// Without setpoints, hold the first state received in each driver session (default:
    /// wait for the brain).
    #[arg(long)]
    pub(crate) hold_without_setpoint: bool,
    /// With --keys: sign motor commands with a key of this role.
    #[arg(long, default_value = "controller", value_name = "ROLE")]
    pub(crate) sign_as: String,
    #[command(flatten)]
    pub(crate) auth: AuthArgs,
    #[command(flatten)]
    pub(crate) common: CommonArgs,
}

impl From<&ControllerArgs> for ControllerOptions {
    fn from(a: &ControllerArgs) -> ControllerOptions {
        ControllerOptions {
            law: a.law.clone(),
            robot: a.robot.clone().unwrap_or_default(),
            urdf: a.urdf.spec(),
            gains: a.gains.clone(),
            safety: a.safety.clone(),
            hold_without_setpoint: a.hold_without_setpoint,
            sign_as: a.sign_as.clone(),
            auth: (&a.auth).into(),
            common: (&a.common).into(),
        }
    }
}
