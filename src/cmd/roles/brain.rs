//! `spine brain`'s command line.

use spine::cli_values::Real;
use spine::node::brain::BrainOptions;

use super::{AuthArgs, CommonArgs};

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Scenarios:\n  \
    arm3:     line-u (4 s, uniform speed), line-a (1 s, uniform acceleration)\n  \
    arm2:     sinusoid (qd = 1.5 sin 2t (1-e^-0.05t^3), sin 3t (1-e^-0.05t^3))\n  \
    balancer: a comma-separated plan of segments, run in order, the last one held:\n            \
    stand:SECONDS, drive:METRES, turn:RADIANS   (default: stand)\n\n\
    Examples:\n  \
    spine brain --robot arm3 --scenario line-u\n  \
    spine brain --robot balancer --scenario stand:3,drive:1.0,stand:2,turn:1.57")]
pub(crate) struct BrainArgs {
    /// Which robot: arm3, arm2 or balancer (or --urdf with --waypoints).
    #[arg(long, required_unless_present = "urdf", conflicts_with = "urdf")]
    pub(crate) robot: Option<String>,
    /// A URDF robot instead of --robot: follow --waypoints within its joint limits.
    #[command(flatten)]
    pub(crate) urdf: super::UrdfArgs,
    /// With --urdf: joint waypoints, TOML (`[[waypoint]] q = [...]`, optional `t_s`,
    /// `interpolation = "quintic"|"trapezoid"`, `max_acceleration = [...]`) or CSV (a
    /// header of joint names, optionally led by `t_s`). Untimed segments are as fast as
    /// the velocity and acceleration limits allow; waypoints outside the position limits
    /// are refused.
    #[arg(long, value_name = "FILE", requires = "urdf")]
    pub(crate) waypoints: Option<std::path::PathBuf>,
    /// The scenario (see below). Default: line-u, sinusoid or stand.
    #[arg(long)]
    pub(crate) scenario: Option<String>,
    /// Setpoint sample rate, Hz (1 to 20000).
    #[arg(
        long,
        default_value_t = 1000.0,
        value_name = "HZ",
        value_parser = Real::closed(1.0, 20_000.0, "Hz").parser()
    )]
    pub(crate) rate_hz: f64,
    /// How far ahead of real time samples are sent, s (0 to 5).
    #[arg(
        long,
        default_value_t = 0.05,
        value_name = "SECONDS",
        value_parser = Real::closed(0.0, 5.0, "s").parser()
    )]
    pub(crate) lookahead_s: f64,
    /// Start streaming at once instead of waiting for the driver's first joint state.
    #[arg(long)]
    pub(crate) no_wait: bool,
    /// With --keys: sign setpoints with a key of this role (the policy must allow it on
    /// <PREFIX>/SETPOINT).
    #[arg(long, default_value = "brain", value_name = "ROLE")]
    pub(crate) sign_as: String,
    #[command(flatten)]
    pub(crate) auth: AuthArgs,
    #[command(flatten)]
    pub(crate) common: CommonArgs,
}

impl From<&BrainArgs> for BrainOptions {
    fn from(a: &BrainArgs) -> BrainOptions {
        BrainOptions {
            robot: a.robot.clone().unwrap_or_default(),
            urdf: a.urdf.spec(),
            waypoints: a.waypoints.clone(),
            scenario: a.scenario.clone(),
            rate_hz: a.rate_hz,
            lookahead_s: a.lookahead_s,
            no_wait: a.no_wait,
            sign_as: a.sign_as.clone(),
            auth: (&a.auth).into(),
            common: (&a.common).into(),
        }
    }
}
