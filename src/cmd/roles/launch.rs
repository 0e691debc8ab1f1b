//! `spine launch`'s command line.

use std::path::PathBuf;

use spine::cli_values;
use spine::node::launch::LaunchOptions;

use super::AuthArgs;

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Example launch file:\n\n  \
    name = \"balancer\"\n  robot = \"balancer\"\n  duration_s = 10.0\n\n  \
    [[process]]\n  name = \"logger\"\n  args = [\"logger\", \"--out\", \"{run}/run.lcmlog\"]\n\n  \
    [[process]]\n  name = \"driver\"\n  args = [\"driver\", \"sim\", \"--robot\", \"balancer\", \"--q0\", \"0,0.1,0.1,0\"]\n  respawn = true\n\n\
    `{run}` in arguments becomes the run folder. Each process runs `spine ARGS...`.\n\n\
    Examples:\n  \
    spine launch launch/balancer.toml\n  \
    spine launch balancer                                               the built-in copy, from any folder\n  \
    spine launch launch/balancer.toml --duration-s 5 --run-dir /tmp/runs\n  \
    spine launch balancer --with foxglove                               with the optional Foxglove bridge\n  \
    spine launch launch/balancer-signed.toml --run-folder runs/signed   keys in runs/signed/keys/ first\n  \
    spine launch tests/launch/multihost.toml                            with a deputy on each host")]
pub(crate) struct LaunchArgs {
    /// The launch file (TOML); a name that is no file, such as `balancer` or
    /// `launch/balancer.toml` outside a checkout, is the built-in launch file of that name.
    pub(crate) file: PathBuf,
    /// Override the run length, s.
    #[arg(long, value_name = "SECONDS", value_parser = cli_values::SECONDS.parser())]
    pub(crate) duration_s: Option<f64>,
    /// Folder under which the run folder is created (default: the file's `run_root`, else runs/).
    #[arg(long, value_name = "DIR")]
    pub(crate) run_dir: Option<PathBuf>,
    /// Exact run folder to use (created; default: <run-dir>/<name>-<timestamp>).
    #[arg(long, value_name = "DIR")]
    pub(crate) run_folder: Option<PathBuf>,
    /// Skip the summary, CSV and figures.
    #[arg(long)]
    pub(crate) no_summary: bool,
    /// With --keys: sign the deputies' orders with a key of this role.
    #[arg(long, default_value = "sheriff", value_name = "ROLE")]
    pub(crate) sign_as: String,
    /// --keys: the sheriff's key, for deputies that check orders (--policy is not used).
    #[command(flatten)]
    pub(crate) auth: AuthArgs,
    /// Also start the launch file's optional process of this name (repeat, or separate
    /// with commas), e.g. `foxglove` for the Foxglove bridge.
    #[arg(long, value_name = "NAME", value_delimiter = ',')]
    pub(crate) with: Vec<String>,
}

impl From<&LaunchArgs> for LaunchOptions {
    fn from(a: &LaunchArgs) -> LaunchOptions {
        LaunchOptions {
            file: a.file.clone(),
            duration_s: a.duration_s,
            run_dir: a.run_dir.clone(),
            run_folder: a.run_folder.clone(),
            no_summary: a.no_summary,
            sign_as: a.sign_as.clone(),
            auth: (&a.auth).into(),
            with: a.with.clone(),
        }
    }
}
