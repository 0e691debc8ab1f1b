//! `spine bench`: spine's figures against baselines measured in the same run, one JSON
//! object per line (see BENCHMARKS.md for the method and the numbers). This file owns
//! the command line, the dispatch, the private network namespace, the result lines
//! (`emit`, the machine line) and `spine bench table`; each benchmark has a file of its
//! own, and the timing loops and statistics they share are `spine_bench_harness`
//! (bench/harness/).
//!
//! * `codec` — encode/decode ns per message of the generated Rust types against the C
//!   that `/usr/bin/lcm-gen -c` generates, compiled here with `cc -O2` (bench/codec.c).
//! * `auth` — ns per signed 6-joint motor command: sign (encode + `Signer::sign_message`),
//!   verify (`Verifier::open_from`), both, and the HMAC's share, against plain encode and
//!   decode and the 2 µs goal.
//! * `transport` — publish → receive round trip through the safe wrapper against raw
//!   liblcm (bench/pingpong.c) and raw UDP, 64 B … 64 KB; and what the datagram guard
//!   costs per datagram (`guard`, which also runs that part alone).
//! * `stack` — the driver → controller → driver round trip and the driver's period
//!   jitter for each robot, against the C ping-pong with the same message sizes, and the
//!   same stack with signed channels (`--keys`/`--policy`) against the unsigned one.
//! * `laws`, `sim` — ns per control step, and the plants' real-time factors.
//! * `rbd` — RNEA, CRBA and ABA in ns per call on URDF arms against pinocchio's C++, and a
//!   URDF arm's real-time factor against MuJoCo (not part of `all`: it builds pinocchio's
//!   C++ baseline, about 2 minutes).
//! * `logger` — `spine logger` against `/usr/bin/lcm-logger` on the same stream.
//!
//! Network benchmarks re-run this binary inside a private network namespace
//! (`unshare -n`, loopback up with a multicast route) that they create, so nothing is
//! ever sent outside it; they need root.

mod auth;
mod bridge;
mod codec;
mod guard;
mod laws;
mod logger;
mod rbd;
mod sim;
mod stack;
mod transport;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use anyhow::{bail, Context, Result};
use serde_json::{json, Value};
use spine::cli_values::{Real, Whole, COUNT, SECONDS};
use spine::progress::{Steps, STEP_VAR};

/// Set in the re-executed process that already runs inside the private namespace.
const INSIDE_VAR: &str = "SPINE_BENCH_IN_NETNS";
/// Loopback up with multicast routed on it (as tests/common/netns.rs).
const LO_SETUP: &str =
    "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo";

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Which {
    /// codec, auth, laws and sim here, then transport and stack in a private namespace.
    All,
    Codec,
    /// Sign and verify cost of a signed 6-joint motor command (no network).
    Auth,
    Transport,
    /// transport's datagram-guard case alone (private namespace).
    Guard,
    Stack,
    Laws,
    Sim,
    /// RNEA, CRBA, ABA on URDF arms against pinocchio's C++, and a URDF arm's real-time
    /// factor against MuJoCo (builds bench/pinocchio.cpp; uses target/py-rbd).
    Rbd,
    /// spine logger against /usr/bin/lcm-logger on the same stream (private namespace).
    Logger,
    /// `spine foxglove`'s CPU per forwarded message, and the driver's late answers with
    /// and without it (balancer at 1 kHz, 3 clients; private namespace; not in `all`).
    Bridge,
    /// Render a file of result lines (--input) as a Markdown table.
    Table,
    /// transport then stack (what `all` runs inside the namespace).
    #[value(hide = true)]
    Net,
    /// Internal: the spine side of the transport ping-pong (answers on the safe wrapper).
    #[value(hide = true)]
    PongLcm,
    /// Internal: the raw-UDP side of the transport ping-pong.
    #[value(hide = true)]
    PongUdp,
}

#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:\n  \
    spine bench                  everything (< 5 min on 2 cores; network parts need root)\n  \
    spine bench codec --reps 15  codec only, more repetitions\n  \
    spine bench auth             sign/verify cost of a signed motor command\n  \
    spine bench guard            the datagram guard's cost per datagram only\n  \
    spine bench stack --stack-s 10\n  \
    spine bench bridge           the Foxglove bridge's cost (not in all)\n\n\
    Each line is a JSON object: bench, case, unit, spine, baseline_name, baseline, ratio\n\
    (spine / baseline), goal and met, plus details. Figures are medians of the\n\
    repetitions (or of all round trips); *_best are best-of-N. Progress goes to stderr,\n\
    a line per step (\"bench: codec (1/7)\"; with the elapsed time on a terminal).")]
pub(crate) struct BenchArgs {
    /// Which benchmark.
    #[arg(value_enum, default_value_t = Which::All)]
    pub(crate) which: Which,
    /// Encode (or decode) calls per timed repetition (codec).
    #[arg(
        long,
        default_value_t = 100_000,
        value_name = "N",
        value_parser = Whole::<u64>::new(1, 1_000_000_000_000, "").parser()
    )]
    pub(crate) codec_iters: u64,
    /// Messages signed and verified per timed batch (auth).
    #[arg(long, default_value_t = 20_000, value_name = "N", value_parser = COUNT.parser())]
    pub(crate) auth_iters: usize,
    /// Timed repetitions per implementation (codec, laws, sim).
    #[arg(long, default_value_t = 11, value_name = "N", value_parser = COUNT.parser())]
    pub(crate) reps: usize,
    /// Round trips per message size and implementation (transport).
    #[arg(
        long,
        default_value_t = 3000,
        value_name = "N",
        value_parser = Whole::<usize>::new(6, 1_000_000_000, "").parser()
    )]
    pub(crate) round_trips: usize,
    /// How long each robot's stack runs, s (stack).
    #[arg(
        long,
        default_value_t = 5.0,
        value_name = "SECONDS",
        value_parser = AT_LEAST_1_S.parser()
    )]
    pub(crate) stack_s: f64,
    /// Stack runs per robot, each followed by a C ping-pong segment (stack).
    #[arg(long, default_value_t = 2, value_name = "N", value_parser = COUNT.parser())]
    pub(crate) stack_passes: usize,
    /// Control steps per timed repetition (laws).
    #[arg(long, default_value_t = 200_000, value_name = "N", value_parser = COUNT.parser())]
    pub(crate) law_iters: usize,
    /// How long the first logger run (10 channels x 1 kHz) lasts, s (logger).
    #[arg(
        long,
        default_value_t = 10.0,
        value_name = "SECONDS",
        value_parser = AT_LEAST_1_S.parser()
    )]
    pub(crate) logger_s: f64,
    /// Simulated seconds per timed repetition (sim).
    #[arg(long, default_value_t = 100.0, value_name = "SECONDS", value_parser = SECONDS.parser())]
    pub(crate) sim_s: f64,
    /// Run the network benchmarks at normal priority (default: `chrt -f 50` where
    /// allowed, as a robot's driver and controller would run).
    #[arg(long)]
    pub(crate) no_rt: bool,
    /// Result lines to render (table).
    #[arg(long, value_name = "FILE")]
    pub(crate) input: Option<PathBuf>,
    /// Internal (pong-lcm): the LCM URL to answer on.
    #[arg(long, hide = true)]
    pub(crate) url: Option<String>,
    /// Internal (pong-udp): the loopback port to answer on.
    #[arg(long, hide = true, default_value_t = 7713)]
    pub(crate) port: u16,
}

/// Run lengths of the stack and logger benchmarks, s.
const AT_LEAST_1_S: Real = Real::closed(1.0, spine::cli_values::MAX_SECONDS, "s");

pub(crate) fn run(a: &BenchArgs) -> Result<()> {
    if a.reps == 0
        || a.codec_iters == 0
        || a.auth_iters == 0
        || a.law_iters == 0
        || a.round_trips < 6
    {
        bail!(
            "--reps, --codec-iters, --auth-iters and --law-iters must be >= 1, \
             --round-trips >= 6"
        );
    }
    if a.stack_passes == 0 {
        bail!("--stack-passes must be at least 1");
    }
    if !(a.stack_s.is_finite() && a.stack_s >= 1.0) {
        bail!("--stack-s must be at least 1 s");
    }
    if !(a.sim_s.is_finite() && a.sim_s > 0.0) {
        bail!("--sim-s must be positive");
    }
    if !(a.logger_s.is_finite() && a.logger_s >= 1.0) {
        bail!("--logger-s must be at least 1 s");
    }
    let top = std::env::var_os(INSIDE_VAR).is_none()
        && !matches!(a.which, Which::Table | Which::PongLcm | Which::PongUdp);
    if top {
        emit_machine()?;
    }
    // progress on stderr, a line per step (stdout is the JSON lines, often redirected)
    let mut steps = Steps::new("bench", step_count(a.which));
    match a.which {
        Which::All => {
            steps.step("codec");
            codec::run(a)?;
            steps.step("auth");
            auth::run(a)?;
            steps.step("laws");
            laws::run(a)?;
            steps.step("sim");
            sim::run(a)?;
            in_netns(a, "net", &steps)?;
            steps.finish();
            Ok(())
        }
        Which::Codec => {
            steps.step("codec");
            codec::run(a)
        }
        Which::Auth => {
            steps.step("auth");
            auth::run(a)
        }
        Which::Laws => {
            steps.step("laws");
            laws::run(a)
        }
        Which::Sim => {
            steps.step("sim");
            sim::run(a)
        }
        Which::Rbd => {
            steps.step("rbd");
            rbd::run(a)
        }
        Which::Transport
        | Which::Guard
        | Which::Stack
        | Which::Net
        | Which::Logger
        | Which::Bridge => {
            if std::env::var_os(INSIDE_VAR).is_none() {
                let name = match a.which {
                    Which::Transport => "transport",
                    Which::Guard => "guard",
                    Which::Stack => "stack",
                    Which::Logger => "logger",
                    Which::Bridge => "bridge",
                    _ => "net",
                };
                return in_netns(a, name, &steps);
            }
            if a.which == Which::Logger {
                steps.step("logger");
                return logger::run(a.logger_s);
            }
            if a.which == Which::Bridge {
                steps.step("bridge");
                return bridge::run(a);
            }
            if a.which == Which::Guard {
                steps.step("guard");
                return guard::run(a);
            }
            let dir = BuildDir::new()?;
            let pingpong = transport::build_pingpong(&dir.0)?;
            if a.which != Which::Stack {
                steps.step("transport");
                transport::run(a, &pingpong)?;
            }
            if a.which != Which::Transport {
                steps.step("stack");
                stack::run(a, &pingpong)?;
            }
            if a.which == Which::Net {
                steps.step("logger");
                logger::run(a.logger_s)?;
            }
            Ok(())
        }
        Which::Table => {
            let path = a.input.as_deref().context("table needs --input FILE")?;
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            spine::stdout::write_str(&markdown_table(&text)?).context("writing to stdout")?;
            Ok(())
        }
        Which::PongLcm => transport::pong_lcm(a.url.as_deref()),
        Which::PongUdp => transport::pong_udp(a.port),
    }
}

// ---------------------------------------------------------------- plumbing

/// The repository root (for the C baselines under bench/ and lcmtypes/, which only a
/// checkout has; configuration comes from `spine::config`).
pub(super) fn root() -> PathBuf {
    if Path::new("bench/pingpong.c").exists() {
        return PathBuf::from(".");
    }
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A scratch folder for the C builds, removed on drop.
pub(super) struct BuildDir(pub(super) PathBuf);

impl BuildDir {
    pub(super) fn new() -> Result<BuildDir> {
        let d = std::env::temp_dir().join(format!("spine-bench-{}", std::process::id()));
        std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
        Ok(BuildDir(d))
    }
}

impl Drop for BuildDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A child process killed (by its own pid) and reaped on drop.
pub(super) struct Reaped(pub(super) Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A command line in words, for errors.
fn command_line(cmd: &Command) -> String {
    std::iter::once(cmd.get_program())
        .chain(cmd.get_args())
        .map(|a| a.to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join(" ")
}

pub(super) fn run_checked(cmd: &mut Command) -> Result<()> {
    let out = cmd
        .output()
        .with_context(|| format!("running {}", command_line(cmd)))?;
    if !out.status.success() {
        bail!(
            "{} failed ({}):\n{}",
            command_line(cmd),
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(())
}

/// How many progress steps `which` has (`all`: codec, auth, laws, sim, then transport,
/// stack and logger inside the namespace).
fn step_count(which: Which) -> usize {
    match which {
        Which::All => 7,
        Which::Net => 3,
        _ => 1,
    }
}

/// Re-runs `spine bench <which>` inside a private network namespace (`unshare -n` with
/// loopback multicast), at real-time priority unless `--no-rt` (or chrt is refused); its
/// progress lines continue `steps`' count.
fn in_netns(a: &BenchArgs, which: &str, steps: &Steps) -> Result<()> {
    let exe = std::env::current_exe().context("locating the spine executable")?;
    let rt = if a.no_rt {
        "exec \"$0\" \"$@\"".to_owned()
    } else {
        "if chrt -f 50 true 2>/dev/null; then exec chrt -f 50 \"$0\" \"$@\"; else exec \"$0\" \"$@\"; fi"
            .to_owned()
    };
    let script = format!("{LO_SETUP} && {rt}");
    let mut fwd: Vec<String> = vec![
        "bench".into(),
        which.into(),
        format!("--reps={}", a.reps),
        format!("--round-trips={}", a.round_trips),
        format!("--stack-s={}", a.stack_s),
        format!("--stack-passes={}", a.stack_passes),
        format!("--logger-s={}", a.logger_s),
    ];
    if a.no_rt {
        fwd.push("--no-rt".into());
    }
    let st = Command::new("unshare")
        .args(["-n", "--", "sh", "-c", &script])
        .arg(&exe)
        .args(&fwd)
        .env(INSIDE_VAR, "1")
        .env(STEP_VAR, steps.env_value())
        .stdin(Stdio::null())
        .status()
        .context("running unshare -n (the network benchmarks need root and util-linux)")?;
    if !st.success() {
        bail!("the network benchmarks failed inside their namespace ({st})");
    }
    Ok(())
}

/// A first line saying where the figures come from: cores, CPU model, kernel, load.
fn emit_machine() -> Result<()> {
    let read = |p: &str| std::fs::read_to_string(p).unwrap_or_default();
    let cpuinfo = read("/proc/cpuinfo");
    let cpu = cpuinfo
        .lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split_once(':'))
        .map_or("unknown", |(_, m)| m.trim());
    let nproc = std::thread::available_parallelism().map_or(0, |n| n.get());
    emit(&json!({
            "machine": {
                "nproc": nproc,
                "cpu": cpu,
                "kernel": read("/proc/sys/kernel/osrelease").trim(),
                "loadavg": read("/proc/loadavg").trim(),
                "utc_s": std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_secs()),
            }
    }))
}

/// Prints one JSON object per line, the common keys first.
pub(super) fn emit(v: &Value) -> Result<()> {
    const FIRST: [&str; 9] = [
        "bench",
        "case",
        "unit",
        "spine",
        "baseline_name",
        "baseline",
        "ratio",
        "goal",
        "met",
    ];
    let line = match v.as_object() {
        Some(m) => {
            let keys = FIRST
                .iter()
                .copied()
                .filter(|k| m.contains_key(*k))
                .chain(m.keys().map(String::as_str).filter(|k| !FIRST.contains(k)));
            let parts: Vec<String> = keys
                .map(|k| format!("{}:{}", Value::from(k), m[k]))
                .collect();
            format!("{{{}}}", parts.join(","))
        }
        None => v.to_string(),
    };
    let mut out = std::io::stdout().lock();
    writeln!(out, "{line}")
        .and_then(|()| out.flush())
        .context("writing the results to stdout")
}

/// Rounds to 4 significant digits for the JSON (NaN becomes null).
pub(super) fn r3(x: f64) -> Value {
    if !x.is_finite() {
        return Value::Null;
    }
    if x == 0.0 {
        return json!(0.0);
    }
    let scale = 10f64.powi(3 - x.abs().log10().floor() as i32);
    json!((x * scale).round() / scale)
}

/// A cell: numbers as printed in the JSON, strings bare, null as "–".
fn cell(v: &Value) -> String {
    match v {
        Value::Null => "–".into(),
        Value::String(s) => s.replace('|', "\\|"),
        Value::Bool(true) => "yes".into(),
        Value::Bool(false) => "**no**".into(),
        other => other.to_string(),
    }
}

/// The Markdown table of BENCHMARKS.md from result lines (other lines are skipped).
fn markdown_table(text: &str) -> Result<String> {
    let mut out = String::from(
        "| bench | case | unit | spine | baseline | baseline figure | ratio | goal | met | details |\n\
         |---|---|---|---:|---|---:|---:|---|---|---|\n",
    );
    let detail_keys = [
        "spine_p99",
        "baseline_p99",
        "spine_max",
        "baseline_max",
        "spine_p50",
        "baseline_p50",
        "ratio_best",
        "ratio_paired_median",
        "ratio_p99",
        "udp",
        "ratio_vs_udp",
        "answers_late",
        "baseline_with_encoder_msg",
        "wall_median",
        "ns_per_step",
        "max_state_err_vs_16_substeps",
        "same_bytes",
        // auth and the signed stack rows
        "hmac_share",
        "auth_share_of_rtt",
        "verify_us",
        "unsigned_pass_spread",
        "commands_rejected",
    ];
    let mut n = 0;
    for line in text.lines() {
        let Ok(v) = serde_json::from_str::<Value>(line) else {
            continue;
        };
        if !v.is_object() || v.get("bench").is_none() {
            continue;
        }
        // best-of-N is the code's cost in the auth rows, so they show it first
        let best_first = (v["bench"] == "auth").then_some("spine_best");
        let details: Vec<String> = best_first
            .iter()
            .chain(detail_keys.iter())
            .filter_map(|k| v.get(*k).map(|x| format!("{k} {}", cell(x))))
            .collect();
        out.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            cell(&v["bench"]),
            cell(&v["case"]),
            cell(&v["unit"]),
            cell(&v["spine"]),
            cell(&v["baseline_name"]),
            cell(&v["baseline"]),
            cell(&v["ratio"]),
            cell(&v["goal"]),
            cell(&v["met"]),
            details.join(", ")
        ));
        n += 1;
    }
    if n == 0 {
        bail!("no result lines found");
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_renders_result_lines_and_rejects_none() {
        let text = "{\"machine\":{\"nproc\":2}}\n\
            {\"bench\":\"codec\",\"case\":\"a|b\",\"unit\":\"ns\",\"spine\":2.0,\
             \"baseline_name\":\"c\",\"baseline\":1.0,\"ratio\":2.0,\"goal\":null,\"met\":false}\n";
        let t = markdown_table(text).expect("one row");
        assert_eq!(t.lines().count(), 3);
        assert!(t.contains("a\\|b") && t.contains("**no**"));
        assert!(markdown_table("{\"machine\":{}}\nnot json\n").is_err());
    }

    #[test]
    fn result_lines_round_to_4_significant_digits() {
        assert_eq!(r3(123.456), json!(123.5));
        assert_eq!(r3(0.0), json!(0.0));
        assert_eq!(r3(f64::NAN), Value::Null);
    }
}
