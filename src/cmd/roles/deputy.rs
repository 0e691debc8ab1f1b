//! `spine deputy`'s command line.

use std::path::PathBuf;

use spine::cli_values::Real;
use spine::node::deputy::DeputyOptions;

use super::{AuthArgs, CommonArgs};

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples:\n  \
    spine deputy --host cerebellum\n  \
    LCM_DEFAULT_URL='udpm://239.255.76.67:7667?ttl=1' spine deputy --host actuators --log-dir /var/log/spine\n\n\
    Run one deputy on every computer of the robot; `spine launch` (the sheriff) sends each\n\
    its orders. Orders and reports travel on <PREFIX>/DEPUTY/ORDERS and <PREFIX>/DEPUTY/INFO\n\
    (PREFIX defaults to SPINE). Across machines the LCM URL needs ttl=1.")]
pub(crate) struct DeputyArgs {
    /// This host's name, as launch files refer to it.
    #[arg(long)]
    pub(crate) host: String,
    /// Folder for each process's output (<name>.log); default: the deputy's own stderr.
    #[arg(long, value_name = "DIR")]
    pub(crate) log_dir: Option<PathBuf>,
    /// Seconds between the stop signals SIGINT, SIGTERM and SIGKILL (0.05 to 60).
    #[arg(
        long,
        default_value_t = 2.0,
        value_name = "SECONDS",
        value_parser = Real::closed(0.05, 60.0, "s").parser()
    )]
    pub(crate) stop_timeout_s: f64,
    /// Report rate, Hz (0.1 to 100).
    #[arg(
        long,
        default_value_t = 1.0,
        value_name = "HZ",
        value_parser = Real::closed(0.1, 100.0, "Hz").parser()
    )]
    pub(crate) report_hz: f64,
    /// With --keys (the sheriff's key) and --policy: obey only orders signed by a role
    /// the policy allows on SPINE/DEPUTY/ORDERS, i.e. `spine launch --keys sheriff.key`.
    #[command(flatten)]
    pub(crate) auth: AuthArgs,
    #[command(flatten)]
    pub(crate) common: CommonArgs,
}

impl From<&DeputyArgs> for DeputyOptions {
    fn from(a: &DeputyArgs) -> DeputyOptions {
        DeputyOptions {
            host: a.host.clone(),
            log_dir: a.log_dir.clone(),
            stop_timeout_s: a.stop_timeout_s,
            report_hz: a.report_hz,
            auth: (&a.auth).into(),
            common: (&a.common).into(),
        }
    }
}
