//! `spine config list|show|init`: which configuration files there are, where each one
//! comes from now (a file on the search path or the copy built into the binary), the
//! effective text of one, and editable copies of all of them. The search path itself
//! lives in `spine::config`.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use spine::config::{self, Origin};

/// The search order, as `spine config --help` and `spine config list` state it.
pub(crate) const SEARCH_ORDER: &str =
    "A configuration file such as robots/balancer/gains.toml is looked up in:\n  \
    1. the folder given with spine --config DIR (before the subcommand),\n  \
    2. the folder in $SPINE_CONFIG (spine launch passes --config on this way),\n  \
    3. config/ in the working directory (a source checkout),\n  \
    4. the copy built into the binary.\n\
    Files named with --gains FILE, --hw FILE, --safety FILE or a driver's --config DIR are\n\
    read as given. spine config init DIR writes editable copies; point --config at DIR.";

/// The help after `spine config --help`'s options: examples, then the search order.
pub(crate) fn help() -> String {
    format!(
        "Examples:\n  \
         spine config list                          every file and where it comes from\n  \
         spine config show robots/balancer/gains.toml\n  \
         spine config init /etc/spine               editable copies\n  \
         spine --config /etc/spine launch balancer  run with them\n\n{SEARCH_ORDER}"
    )
}

#[derive(clap::Subcommand, Debug, Clone)]
pub(crate) enum ConfigCmd {
    /// Every known configuration file and where it comes from now.
    #[command(after_help = "Examples:\n  \
        spine config list\n  \
        SPINE_CONFIG=/etc/spine spine config list")]
    List,
    /// Print the effective text of one configuration file.
    #[command(after_help = "Examples:\n  \
        spine config show robots/balancer/gains.toml\n  \
        spine --config /etc/spine config show hardware/balancer-serial.toml\n\n\
        The first line (on stderr) says where the text came from.")]
    Show(ShowArgs),
    /// Write editable copies of every configuration file into a folder.
    #[command(after_help = "Examples:\n  \
        spine config init /etc/spine\n  \
        spine config init ./my-config --force\n  \
        spine --config /etc/spine launch balancer     then run with the copies\n\n\
        Each file is copied from where it comes from now (see spine config list).\n\
        Existing files are kept unless --force is given.")]
    Init(InitArgs),
}

#[derive(clap::Args, Debug, Clone)]
pub(crate) struct ShowArgs {
    /// The file's name relative to the configuration folder (see spine config list).
    pub(crate) name: String,
}

#[derive(clap::Args, Debug, Clone)]
pub(crate) struct InitArgs {
    /// Folder to write the copies into (created when missing).
    pub(crate) dir: PathBuf,
    /// Overwrite files that exist already.
    #[arg(long)]
    pub(crate) force: bool,
}

pub(crate) fn run(cmd: &ConfigCmd) -> anyhow::Result<()> {
    match cmd {
        ConfigCmd::List => list(),
        ConfigCmd::Show(a) => show(&a.name),
        ConfigCmd::Init(a) => init(&a.dir, a.force),
    }
}

fn list() -> anyhow::Result<()> {
    let dirs = config::search_dirs();
    spine::outln!("search path (first match wins):")?;
    for d in &dirs {
        let state = if d.dir.is_dir() { "" } else { " (absent)" };
        spine::outln!("  {} ({}){state}", d.dir.display(), d.why)?;
    }
    spine::outln!("  built-in copies")?;
    spine::outln!()?;
    for name in config::names() {
        let from = config::locate(&name).map_or_else(|| "?".to_owned(), |o| o.to_string());
        spine::outln!("{name:34} {from}")?;
    }
    Ok(())
}

fn show(name: &str) -> anyhow::Result<()> {
    check_name(name)?;
    let src = config::resolve(name)?;
    eprintln!("# {name}: {}", src.origin);
    spine::stdout::write_str(&src.text).context("writing to stdout")
}

/// A name must stay inside the configuration folder.
fn check_name(name: &str) -> anyhow::Result<()> {
    let p = Path::new(name);
    let inside = p
        .components()
        .all(|c| matches!(c, std::path::Component::Normal(_)));
    if name.is_empty() || !inside {
        anyhow::bail!(
            "{name:?} is not a configuration name: give a path relative to the \
             configuration folder, such as robots/balancer/gains.toml (spine config list)"
        );
    }
    Ok(())
}

fn init(dir: &Path, force: bool) -> anyhow::Result<()> {
    let mut written = 0usize;
    let mut kept = Vec::new();
    for name in config::names() {
        let target = dir.join(&name);
        if target.exists() && !force {
            kept.push(target);
            continue;
        }
        let src = config::resolve(&name)?;
        if src.origin == Origin::File(target.clone()) {
            continue; // copying a file onto itself
        }
        if let Some(parent) = target.parent() {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("creating folder {}", parent.display()))?;
        }
        let mut f = std::fs::File::create(&target)
            .with_context(|| format!("creating {}", target.display()))?;
        f.write_all(src.text.as_bytes())
            .with_context(|| format!("writing {}", target.display()))?;
        spine::outln!("{} (from {})", target.display(), src.origin)?;
        written += 1;
    }
    spine::outln!("{written} files written into {}", dir.display())?;
    if !kept.is_empty() {
        let shown: Vec<String> = kept.iter().map(|p| p.display().to_string()).collect();
        anyhow::bail!(
            "{} files exist already and were kept (--force overwrites them): {}",
            kept.len(),
            shown.join(", ")
        );
    }
    Ok(())
}
