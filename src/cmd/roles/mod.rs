//! The command lines of the process roles (`spine driver`, `controller`, `brain`, …):
//! clap's option structs, with their help text and range checks, each turned into the
//! plain options its role in `spine::node` runs on. The options every role shares
//! ([`CommonArgs`]) and the key options ([`AuthArgs`]) are here; each role's own are in
//! the module of its name.

pub(crate) mod board_emulator;
pub(crate) mod brain;
pub(crate) mod controller;
pub(crate) mod demo;
pub(crate) mod deputy;
pub(crate) mod driver;
pub(crate) mod launch;
pub(crate) mod logger;
pub(crate) mod replay;

use std::path::PathBuf;

use spine::cli_values;
use spine::node::secure::AuthOptions;
use spine::node::CommonOptions;

/// Options every process role takes.
#[derive(clap::Args, Clone, Debug)]
pub(crate) struct CommonArgs {
    /// LCM URL. Default: $LCM_DEFAULT_URL, else udpm://239.255.76.67:7667?ttl=0
    /// (ttl=0 keeps traffic on this host).
    #[arg(long, value_name = "URL")]
    pub(crate) lcm_url: Option<String>,
    /// Channel prefix (default: the robot name in upper case), e.g. ARM3 gives
    /// ARM3/JOINT_STATE.
    #[arg(long, value_name = "PREFIX")]
    pub(crate) prefix: Option<String>,
    /// Source id stamped on every message (default: derived from the pid and start time).
    #[arg(long, value_name = "ID", value_parser = cli_values::ANY_I64.parser())]
    pub(crate) source_id: Option<i64>,
    /// Stop after this many seconds (default: run until SIGINT/SIGTERM).
    #[arg(long, value_name = "SECONDS", value_parser = cli_values::SECONDS.parser())]
    pub(crate) duration_s: Option<f64>,
    /// Status heartbeat rate, Hz (0.01 to 1000).
    #[arg(
        long,
        default_value_t = 10.0,
        value_name = "HZ",
        value_parser = cli_values::STATUS_HZ.parser()
    )]
    pub(crate) status_hz: f64,
}

impl From<&CommonArgs> for CommonOptions {
    fn from(a: &CommonArgs) -> CommonOptions {
        CommonOptions {
            lcm_url: a.lcm_url.clone(),
            prefix: a.prefix.clone(),
            source_id: a.source_id,
            duration_s: a.duration_s,
            status_hz: a.status_hz,
        }
    }
}

/// Key and policy options of a process that signs or checks command channels.
#[derive(clap::Args, Clone, Debug, Default)]
pub(crate) struct AuthArgs {
    /// Key file (repeat, or separate with commas, for several roles; mode 0600, made by
    /// `spine keys generate`). With keys, this process signs what it commands and checks
    /// what commands it. Re-read on SIGHUP, e.g. after `spine keys rotate`.
    #[arg(long = "keys", value_name = "FILE", value_delimiter = ',')]
    pub(crate) keys: Vec<PathBuf>,
    /// Access policy (TOML; example config/auth/policy.toml): which roles and source ids
    /// may send on which channels. Required with --keys by processes that receive
    /// commands (driver, controller, deputy). Re-read on SIGHUP.
    #[arg(long, value_name = "FILE")]
    pub(crate) policy: Option<PathBuf>,
}

impl From<&AuthArgs> for AuthOptions {
    fn from(a: &AuthArgs) -> AuthOptions {
        AuthOptions {
            keys: a.keys.clone(),
            policy: a.policy.clone(),
        }
    }
}

/// A robot from a URDF file, for the driver, controller, brain and replay.
#[derive(clap::Args, Clone, Debug, Default)]
pub(crate) struct UrdfArgs {
    /// The robot's URDF file: any arm of revolute, continuous, prismatic and fixed joints
    /// (instead of --robot; the channel prefix is the URDF's robot name).
    #[arg(long, value_name = "FILE")]
    pub(crate) urdf: Option<PathBuf>,
    /// With --urdf: the actuated joints, comma-separated, in the order of every vector
    /// (default: every movable joint, in the file's order). The others are locked.
    #[arg(long, value_delimiter = ',', value_name = "NAMES", requires = "urdf")]
    pub(crate) joints: Option<Vec<String>>,
    /// With --urdf: positions of locked joints, NAME=VALUE comma-separated, rad or m
    /// (default 0, or the nearest limit).
    #[arg(long, value_delimiter = ',', value_name = "NAME=VALUE", value_parser = parse_lock, requires = "urdf", allow_hyphen_values = true)]
    pub(crate) lock: Vec<(String, f64)>,
}

impl UrdfArgs {
    /// The URDF robot, when --urdf is given.
    pub(crate) fn spec(&self) -> Option<spine::urdf_robot::UrdfSpec> {
        self.urdf.as_ref().map(|urdf| spine::urdf_robot::UrdfSpec {
            urdf: urdf.clone(),
            joints: self.joints.clone(),
            lock: self.lock.clone(),
        })
    }
}

/// `NAME=VALUE` with VALUE a joint position (rad or m).
pub(crate) fn parse_lock(s: &str) -> Result<(String, f64), String> {
    let shape = || {
        format!(
            "`{s}` must be NAME=VALUE: a joint's name, `=`, and its position, {}",
            cli_values::JOINT_VALUE.describe()
        )
    };
    let (name, value) = s.split_once('=').ok_or_else(shape)?;
    if name.is_empty() {
        return Err(shape());
    }
    let q = cli_values::JOINT_VALUE.parse(value)?;
    Ok((name.to_string(), q))
}
