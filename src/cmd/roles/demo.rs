//! `spine demo`'s command line.

use spine::cli_values::{Real, Whole};
use spine::node::demo::PubSubOptions;

use super::CommonArgs;

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples:\n  \
    spine demo pubsub                                 1000 messages at 1 kHz, default URL\n  \
    spine demo pubsub --count 5000 --rate-hz 5000\n  \
    spine demo pubsub --lcm-url memq://               in-process only: checks liblcm itself\n\n\
    Prints how many arrived and the median publish-to-receive time. Nothing received\n\
    means multicast is not routed on this host (README, \"Tests and the network\").")]
pub(crate) struct PubSubArgs {
    /// Messages to send (1 to 100000).
    #[arg(
        long,
        default_value_t = 1000,
        value_name = "N",
        value_parser = Whole::<usize>::new(1, 100_000, "").parser()
    )]
    pub(crate) count: usize,
    /// Publish rate, Hz (1 to 100000).
    #[arg(
        long,
        default_value_t = 1000.0,
        value_name = "HZ",
        value_parser = Real::closed(1.0, 100_000.0, "Hz").parser()
    )]
    pub(crate) rate_hz: f64,
    #[command(flatten)]
    pub(crate) common: CommonArgs,
}

impl From<&PubSubArgs> for PubSubOptions {
    fn from(a: &PubSubArgs) -> PubSubOptions {
        PubSubOptions {
            count: a.count,
            rate_hz: a.rate_hz,
            common: (&a.common).into(),
        }
    }
}
