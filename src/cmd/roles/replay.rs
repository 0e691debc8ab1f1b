//! `spine replay`'s command line.

use std::path::PathBuf;

use spine::cli_values::{self, Real};
use spine::node::replay::ReplayOptions;

use super::{AuthArgs, CommonArgs};

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples:\n  \
    spine replay run.lcmlog                                   play everything at 1x\n  \
    spine replay run.lcmlog --speed 0 --channels 'ARM3/.*'    as fast as possible\n  \
    spine replay run.lcmlog --channels 'BALANCER/(JOINT_STATE|SETPOINT)' --start-s 1 --end-s 3\n  \
    spine replay run.lcmlog --remap ARM3/JOINT_STATE=TEST/JOINT_STATE --loop\n  \
    spine replay --offline run.lcmlog --law npd_plus --robot arm2\n  \
    spine replay --offline run.lcmlog --law pct --robot arm3 --gains new.toml --tolerance 1e-9\n\n\
    Offline exit codes: 0 = the law reproduces the logged commands within --tolerance,\n\
    2 = it diverges (the first divergence is printed), 1 = error (bad log, law, options).\n\
    --start-s/--end-s are seconds after the first event of the log.\n\n\
    Signed logs (a stack run with --keys logs spine.signed_t on JOINT_STATE,\n\
    MOTOR_COMMAND and SETPOINT): --offline reads the wrapped messages (not verified).\n\
    Timed replay plays the bytes as logged, so a driver or controller run with --keys\n\
    rejects the replayed envelopes as stale or replayed, by design. To replay a log\n\
    (signed or plain) into a controller that checks keys, re-sign it on a test bench:\n  \
    spine replay run.lcmlog --channels 'ARM3/(JOINT_STATE|SETPOINT)' --resign \\\n      \
    --keys driver.key,brain.key")]
pub(crate) struct ReplayArgs {
    /// The log file (lcm-logger format).
    #[arg(value_name = "LOG")]
    pub(crate) log: PathBuf,
    /// Playback speed multiplier (0.001 to 1000000); 0 = as fast as possible.
    #[arg(
        long,
        default_value_t = 1.0,
        value_name = "F",
        value_parser = Real::closed(1e-3, 1e6, "").or_zero().parser()
    )]
    pub(crate) speed: f64,
    /// Play only channels matching this regex (matched against the whole name).
    #[arg(long, default_value = ".*", value_name = "REGEX")]
    pub(crate) channels: String,
    /// Play the channels that do NOT match --channels.
    #[arg(long)]
    pub(crate) invert: bool,
    /// Publish channel FROM as TO (exact names; repeatable).
    #[arg(long, value_name = "FROM=TO")]
    pub(crate) remap: Vec<String>,
    /// Start this many seconds after the log's first event.
    #[arg(long, value_name = "SECONDS", value_parser = cli_values::OFFSET_S.parser())]
    pub(crate) start_s: Option<f64>,
    /// Stop this many seconds after the log's first event.
    #[arg(long, value_name = "SECONDS", value_parser = cli_values::OFFSET_S.parser())]
    pub(crate) end_s: Option<f64>,
    /// Play the selection again and again (until SIGINT/SIGTERM or --duration-s).
    #[arg(long = "loop")]
    pub(crate) looped: bool,
    /// Do not publish: step a law in-process on the logged states and setpoints and diff
    /// its commands against the logged ones.
    #[arg(long)]
    pub(crate) offline: bool,
    /// Offline: the law (a table of the gains file).
    #[arg(long, value_name = "LAW")]
    pub(crate) law: Option<String>,
    /// Offline: the robot (arm3, arm2, balancer).
    #[arg(long, value_name = "ROBOT")]
    pub(crate) robot: Option<String>,
    /// Offline: a URDF robot instead of --robot, with its generic law (as `spine
    /// controller --urdf`).
    #[command(flatten)]
    pub(crate) urdf: super::UrdfArgs,
    /// Offline: the safety file whose windows bound the states the controller answered,
    /// as `spine controller --safety` (default config/robots/<robot>/safety.toml).
    #[arg(long, value_name = "FILE")]
    pub(crate) safety: Option<PathBuf>,
    /// Offline: gains file (default config/robots/<robot>/gains.toml).
    #[arg(long, value_name = "FILE")]
    pub(crate) gains: Option<PathBuf>,
    /// Offline: largest absolute command difference still counted as reproduced (≥ 0).
    #[arg(
        long,
        default_value_t = 0.0,
        value_name = "X",
        value_parser = Real::closed(0.0, f64::INFINITY, "").parser()
    )]
    pub(crate) tolerance: f64,
    /// Timed replay: re-sign every message on a protected channel (JOINT_STATE as role
    /// driver, SETPOINT as brain, MOTOR_COMMAND as controller, ESTOP as operator) with
    /// fresh stamps, using the --keys given. Test benches only: whoever holds these keys
    /// can command the robot.
    #[arg(long)]
    pub(crate) resign: bool,
    #[command(flatten)]
    pub(crate) auth: AuthArgs,
    #[command(flatten)]
    pub(crate) common: CommonArgs,
}

impl From<&ReplayArgs> for ReplayOptions {
    fn from(a: &ReplayArgs) -> ReplayOptions {
        ReplayOptions {
            log: a.log.clone(),
            speed: a.speed,
            channels: a.channels.clone(),
            invert: a.invert,
            remap: a.remap.clone(),
            start_s: a.start_s,
            end_s: a.end_s,
            looped: a.looped,
            offline: a.offline,
            law: a.law.clone(),
            robot: a.robot.clone(),
            urdf: a.urdf.spec(),
            safety: a.safety.clone(),
            gains: a.gains.clone(),
            tolerance: a.tolerance,
            resign: a.resign,
            auth: (&a.auth).into(),
            common: (&a.common).into(),
        }
    }
}
