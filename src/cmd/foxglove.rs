//! `spine foxglove`'s command line: the live Foxglove WebSocket bridge (`spine::bridge`).

use std::net::SocketAddr;
use std::path::PathBuf;

use spine::bridge::{BridgeOptions, DEFAULT_BIND};
use spine::cli_values::Real;

use super::roles::{AuthArgs, CommonArgs};

/// Per-client, per-channel rates the bridge accepts, Hz.
const RATE_HZ: Real = Real::above(0.0, 100_000.0, "Hz");

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples:\n  \
    spine foxglove --robot balancer                       then open Foxglove, connect to ws://127.0.0.1:8765\n  \
    spine foxglove --robot arm3 --channels 'ARM3/.*' --max-rate-hz 30\n  \
    spine foxglove --robot ur5e --urdf config/robots/ur5e/ur5e.urdf\n  \
    spine foxglove --robot balancer --bind 0.0.0.0:8765   the robot's network: NO authentication\n  \
    spine foxglove --robot balancer --allow-publish --keys operator.key\n\n\
    Layouts for Foxglove: config/foxglove/<robot>.json (docs/foxglove.md).")]
pub(crate) struct FoxgloveArgs {
    /// The robot whose joint states drive the 3D view's frames, and whose channel prefix
    /// the bridge's status uses.
    #[arg(long, default_value = "balancer")]
    pub(crate) robot: String,
    /// LCM channels to bridge (regex over the whole name). Channels that appear later
    /// are added when their first message arrives.
    #[arg(long, default_value = ".*", value_name = "REGEX")]
    pub(crate) channels: String,
    /// Address and port to serve on. Anything but 127.0.0.1 opens the bus to the
    /// network: the protocol has no authentication.
    #[arg(long, default_value = DEFAULT_BIND, value_name = "ADDR:PORT", value_parser = parse_bind,
          allow_hyphen_values = true)]
    pub(crate) bind: SocketAddr,
    /// Most messages a second each client gets of each channel (a 1 kHz joint state is
    /// thinned to this for plots; > 0 and ≤ 100000).
    #[arg(long, default_value_t = 60.0, value_name = "HZ", value_parser = RATE_HZ.parser())]
    pub(crate) max_rate_hz: f64,
    /// More LCM type files to decode with (spine's own types are always known).
    #[arg(long, value_name = "FILE.lcm", num_args = 1..)]
    pub(crate) types: Vec<PathBuf>,
    /// The robot's URDF, for the 3D view of a robot that is not built in (arm2, arm3 and
    /// the balancer are).
    #[arg(long, value_name = "FILE")]
    pub(crate) urdf: Option<PathBuf>,
    /// Let clients publish (Foxglove's Publish and Teleop panels). Needs --keys: each
    /// message is signed with the key of role --sign-as, and receivers apply their
    /// policy to it as to any other sender.
    #[arg(long)]
    pub(crate) allow_publish: bool,
    /// The role whose key signs what clients publish.
    #[arg(long, default_value = "operator", value_name = "ROLE")]
    pub(crate) sign_as: String,
    #[command(flatten)]
    pub(crate) auth: AuthArgs,
    #[command(flatten)]
    pub(crate) common: CommonArgs,
}

/// `ADDR:PORT`, with the reason when it is not one.
fn parse_bind(s: &str) -> Result<SocketAddr, String> {
    s.parse().map_err(|_| {
        format!(
            "`{s}` is not ADDR:PORT: it must be an IP address and a port 0-65535 \
             (e.g. 127.0.0.1:8765, 0.0.0.0:8765 or [::1]:8765)"
        )
    })
}

impl From<&FoxgloveArgs> for BridgeOptions {
    fn from(a: &FoxgloveArgs) -> BridgeOptions {
        BridgeOptions {
            channels: a.channels.clone(),
            robot: a.robot.clone(),
            bind: a.bind,
            max_rate_hz: a.max_rate_hz,
            types: a.types.clone(),
            urdf: a.urdf.clone(),
            allow_publish: a.allow_publish,
            sign_as: a.sign_as.clone(),
            auth: (&a.auth).into(),
            common: (&a.common).into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bind_addresses_are_checked() {
        assert!(parse_bind("127.0.0.1:8765").is_ok());
        assert!(parse_bind("[::1]:0").is_ok());
        for bad in ["localhost", "1.2.3.4", "1.2.3.4:99999", "", ":8765"] {
            let e = parse_bind(bad).expect_err(bad);
            assert!(e.contains("ADDR:PORT"), "{e}");
        }
    }
}
