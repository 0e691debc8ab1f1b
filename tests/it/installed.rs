//! An installed `spine` runs anywhere (issue 15, scope 7): the binary alone, copied to a
//! folder outside the repository and run from `/`, finds its configuration (built in),
//! runs the balancer stack and balances it; `spine config` says where each file comes
//! from, writes editable copies, and `--config DIR` / `$SPINE_CONFIG` make them win.
//!
//! Copying the binary that cargo built for this test run stands for `cargo install`:
//! it is the same binary (`cargo install` builds it in release mode), with no source
//! tree next to it. The `#[ignore]`d test at the end runs `cargo install` for real.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use common::netns::NetNs;
use common::spine_bin;
use spine::analysis::{self, Run};
use spine::msg::Channels;

/// A scratch folder outside the repository, removed on drop.
struct Scratch(PathBuf);

impl Scratch {
    fn new(tag: &str) -> Scratch {
        let p = std::env::temp_dir().join(format!("spine-installed-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).expect("scratch folder");
        let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
        assert!(
            !p.starts_with(repo),
            "scratch {} is inside the repository",
            p.display()
        );
        Scratch(p)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// `<dir>/bin/spine`: the built binary, copied where no source tree is.
fn install(dir: &Path) -> PathBuf {
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).expect("bin folder");
    let exe = bin.join("spine");
    std::fs::copy(spine_bin(), &exe).expect("copy the spine binary");
    exe
}

/// Runs the installed `spine ARGS` from `/` with no `$SPINE_CONFIG`.
fn run_from_root(exe: &Path, args: &[&str], env: Option<&Path>) -> Output {
    let mut c = Command::new(exe);
    c.args(args)
        .current_dir("/")
        .env_remove("SPINE_CONFIG")
        .stdin(Stdio::null());
    if let Some(dir) = env {
        c.env("SPINE_CONFIG", dir);
    }
    c.output().expect("run the installed spine")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn installed_binary_balances_the_balancer_from_the_root_folder() {
    assert!(
        !Path::new("/config").exists(),
        "/config would hide the built-in copies"
    );
    // `spine launch balancer` runs the driver and the controller at real-time priority
    let _g = common::stack_lock();
    let tmp = Scratch::new("stack");
    let exe = install(&tmp.0);
    let run = tmp.0.join("run");
    let ns = NetNs::new("inst");
    // the built-in launch file by name: the same four processes as launch/balancer.toml
    let out = ns
        .command(&exe)
        .args([
            "launch",
            "balancer",
            "--duration-s",
            "5",
            "--no-summary",
            "--run-folder",
        ])
        .arg(&run)
        .current_dir("/")
        .env_remove("SPINE_CONFIG")
        .stdin(Stdio::null())
        .output()
        .expect("run spine launch");
    let all = format!("{}\n{}", text(&out.stdout), text(&out.stderr));
    assert!(out.status.success(), "launch failed:\n{all}");
    // every file came from the binary: there is no config/ in / and no $SPINE_CONFIG
    let plog =
        |name: &str| std::fs::read_to_string(run.join(format!("{name}.log"))).unwrap_or_default();
    for (proc, says) in [
        (
            "driver",
            "plant from built-in config/robots/balancer/plant.toml",
        ),
        (
            "driver",
            "safety limits from built-in config/robots/balancer/safety.toml",
        ),
        (
            "controller",
            "gains from built-in config/robots/balancer/gains.toml",
        ),
    ] {
        assert!(
            plog(proc).contains(says),
            "{proc}.log does not say {says:?}:\n{}",
            plog(proc)
        );
    }
    let log = run.join("run.lcmlog");
    let r = Run::from_log(&log, &Channels::for_robot("balancer"))
        .unwrap_or_else(|e| panic!("reading {}: {e:#}\n{all}", log.display()));
    let (tilt, settle, _) = analysis::balancer_metrics(&r, 0.01);
    eprintln!(
        "installed: max tilt {tilt:.4} rad, settled within 0.01 rad after {settle:?} s, {} states, {} commands",
        r.states.len(),
        r.commands.len()
    );
    assert!(
        r.commands.len() > 2000,
        "the controller commanded the driver:\n{all}"
    );
    // it starts tilted by 0.1 rad in both angles; the law's transient peaks at 0.199 rad
    // (docs/soak.md), and it must be upright well before the end
    assert!(tilt < 0.25, "max tilt {tilt} rad: the balancer fell");
    let settle = settle.expect("the run was commanded");
    assert!(
        settle < 3.5,
        "still tilted beyond 0.01 rad after {settle} s"
    );
}

#[test]
fn config_list_show_and_init_name_where_each_file_comes_from() {
    let tmp = Scratch::new("config");
    let exe = install(&tmp.0);
    let out = run_from_root(&exe, &["config", "list"], None);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let list = text(&out.stdout);
    for name in [
        "robots/balancer/gains.toml",
        "hardware/balancer-serial.toml",
        "auth/policy.toml",
    ] {
        let line = list
            .lines()
            .find(|l| l.starts_with(name))
            .unwrap_or_else(|| panic!("{name} missing from:\n{list}"));
        assert!(line.ends_with(&format!("built-in config/{name}")), "{line}");
    }

    // editable copies, then an edit that must win through --config and $SPINE_CONFIG
    let cfg = tmp.0.join("etc");
    let out = run_from_root(
        &exe,
        &["config", "init", cfg.to_str().expect("utf-8")],
        None,
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let gains = cfg.join("robots/balancer/gains.toml");
    let original = std::fs::read_to_string(&gains).expect("copied gains");
    assert!(original.contains("[lqr_derived]"));
    std::fs::write(&gains, format!("# edited on this robot\n{original}")).expect("edit");
    let show = ["config", "show", "robots/balancer/gains.toml"];
    let by_flag = run_from_root(
        &exe,
        &[
            "--config",
            cfg.to_str().expect("utf-8"),
            show[0],
            show[1],
            show[2],
        ],
        None,
    );
    let by_env = run_from_root(&exe, &show, Some(&cfg));
    for o in [&by_flag, &by_env] {
        assert!(o.status.success(), "{}", text(&o.stderr));
        assert!(text(&o.stdout).starts_with("# edited on this robot\n"));
        assert!(
            text(&o.stderr).contains(&gains.display().to_string()),
            "{}",
            text(&o.stderr)
        );
    }
    let builtin = run_from_root(&exe, &show, None);
    assert_eq!(text(&builtin.stdout), original);
    assert!(text(&builtin.stderr).contains("built-in config/robots/balancer/gains.toml"));

    // init keeps what exists unless --force
    let again = run_from_root(
        &exe,
        &["config", "init", cfg.to_str().expect("utf-8")],
        None,
    );
    assert_eq!(again.status.code(), Some(1), "{}", text(&again.stderr));
    assert!(
        text(&again.stderr).contains("--force"),
        "{}",
        text(&again.stderr)
    );
    assert!(std::fs::read_to_string(&gains)
        .expect("gains")
        .starts_with("# edited"));
    let forced = run_from_root(
        &exe,
        &["config", "init", cfg.to_str().expect("utf-8"), "--force"],
        None,
    );
    assert!(forced.status.success(), "{}", text(&forced.stderr));
    assert_eq!(std::fs::read_to_string(&gains).expect("gains"), original);
}

#[test]
fn a_broken_file_on_the_search_path_is_named_in_the_error() {
    let tmp = Scratch::new("broken");
    let exe = install(&tmp.0);
    let cfg = tmp.0.join("etc");
    let plant = cfg.join("robots/balancer/plant.toml");
    std::fs::create_dir_all(plant.parent().expect("parent")).expect("mkdir");
    std::fs::write(&plant, "robot = \"balancer\"\nthis is not toml\n").expect("write");
    // the driver fails on the plant before it opens LCM
    let out = run_from_root(
        &exe,
        &[
            "--config",
            cfg.to_str().expect("utf-8"),
            "driver",
            "sim",
            "--robot",
            "balancer",
        ],
        None,
    );
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(err.contains(&plant.display().to_string()), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let out = run_from_root(
        &exe,
        &["--config", "/nonexistent-spine-config", "config", "list"],
        None,
    );
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("/nonexistent-spine-config"));
}

/// The real thing: `cargo install --path . --root <tmp>` (a release build: minutes on two
/// cores), then the installed binary's `config list` from `/` shows the built-in copies.
#[test]
#[ignore = "builds spine in release mode (slow); run with --ignored"]
fn cargo_install_gives_a_binary_that_needs_no_source_tree() {
    let tmp = Scratch::new("cargo");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let st = Command::new(cargo)
        .args([
            "install",
            "--offline",
            "--locked",
            "--path",
            env!("CARGO_MANIFEST_DIR"),
            "--root",
        ])
        .arg(&tmp.0)
        .env("CARGO_TARGET_DIR", tmp.0.join("target"))
        .status()
        .expect("run cargo install");
    assert!(st.success(), "cargo install failed");
    let exe = tmp.0.join("bin/spine");
    let out = run_from_root(
        &exe,
        &["config", "show", "robots/balancer/plant.toml"],
        None,
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains("built-in config/robots/balancer/plant.toml"));
}
