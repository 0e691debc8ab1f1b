//! `spine estop assert|release`: the operator's emergency stop. An assertion is obeyed by
//! every driver of the robot whether it is signed or not; a release must be signed (with
//! --keys) by a role the drivers' policy allows on <PREFIX>/ESTOP when the drivers check
//! keys, and the drivers then also wait for a fresh command before moving again.
//! The message is sent a few times, spaced out, so one lost datagram does not matter.

use std::time::Duration;

use spine::msg::estop_t;
use spine::node::secure::{self, AuthOptions};
use spine::node::CommonOptions;
use spine::timing::now_utime;

use super::roles::{AuthArgs, CommonArgs};

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples:\n  \
    spine estop assert --robot balancer --reason \"hand on the robot\"\n  \
    spine estop release --robot balancer --keys /etc/spine/keys/operator.key\n\n\
    Assert needs no key: stopping never depends on having one.")]
pub(crate) struct EstopArgs {
    /// assert (stop now) or release.
    #[arg(value_enum)]
    pub(crate) action: Action,
    /// Which robot (names the channel <ROBOT>/ESTOP).
    #[arg(long)]
    pub(crate) robot: String,
    /// Free text carried in the message and shown by the drivers' logs.
    #[arg(long, default_value = "")]
    pub(crate) reason: String,
    /// How many copies to send, 20 ms apart (1 to 100).
    #[arg(
        long,
        default_value_t = 3,
        value_name = "N",
        value_parser = spine::cli_values::Whole::<u32>::new(1, 100, "").parser()
    )]
    pub(crate) repeat: u32,
    /// With --keys: sign with a key of this role.
    #[arg(long, default_value = "operator", value_name = "ROLE")]
    pub(crate) sign_as: String,
    #[command(flatten)]
    pub(crate) auth: AuthArgs,
    #[command(flatten)]
    pub(crate) common: CommonArgs,
}

#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Action {
    Assert,
    Release,
}

pub(crate) fn run(a: &EstopArgs) -> anyhow::Result<()> {
    if a.repeat == 0 || a.repeat > 100 {
        anyhow::bail!("--repeat must be between 1 and 100");
    }
    let common = CommonOptions::from(&a.common);
    let ch = common.channels(&a.robot);
    let source_id = common.source_id();
    let lcm = common.open_lcm()?;
    let publisher = lcm.publisher();
    let mut signer = AuthOptions::from(&a.auth).signer(&a.sign_as, source_id)?;
    if a.action == Action::Release && signer.is_none() {
        eprintln!(
            "spine estop: sending an UNSIGNED release; drivers that check keys ignore it \
             (give --keys with an operator key)"
        );
    }
    let channel = ch.estop();
    let mut msg = estop_t {
        source_id,
        asserted: a.action == Action::Assert,
        reason: a.reason.clone(),
        ..Default::default()
    };
    for i in 0..a.repeat {
        if i > 0 {
            std::thread::sleep(Duration::from_millis(20));
        }
        msg.utime = now_utime();
        msg.seq += 1;
        secure::publish(&publisher, signer.as_mut(), &channel, &msg)?;
    }
    eprintln!(
        "spine estop: {} sent {} time(s) on {channel}{}",
        if msg.asserted { "assertion" } else { "release" },
        a.repeat,
        if signer.is_some() { ", signed" } else { "" }
    );
    Ok(())
}
