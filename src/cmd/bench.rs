//! `spine bench`: spine's figures against baselines measured in the same run, one JSON
//! object per line (see BENCHMARKS.md for the method and the numbers).
//!
//! * `codec` — encode/decode ns per message of the generated Rust types against the C
//!   that `/usr/bin/lcm-gen -c` generates, compiled here with `cc -O2` (bench/codec.c).
//! * `auth` — ns per signed 6-joint motor command: sign (encode + `Signer::sign_message`),
//!   verify (`Verifier::open_from`), both, and the HMAC's share, against plain encode and
//!   decode and the 2 µs goal.
//! * `transport` — publish → receive round trip through the safe wrapper against raw
//!   liblcm (bench/pingpong.c) and raw UDP, 64 B … 64 KB; and what the datagram guard
//!   costs per datagram (`bench_guard`; `guard` runs that part alone).
//! * `stack` — the driver → controller → driver round trip and the driver's period
//!   jitter for each robot, against the C ping-pong with the same message sizes, and the
//!   same stack with signed channels (`--keys`/`--policy`) against the unsigned one.
//! * `laws`, `sim` — ns per control step, and the plants' real-time factors.
//!
//! Network benchmarks re-run this binary inside a private network namespace
//! (`unshare -n`, loopback up with a multicast route) that they create, so nothing is
//! ever sent outside it; they need root.

use std::hint::black_box;
use std::io::{BufRead, BufReader, Write};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use serde_json::{json, Value};
use spine::cli_values::{Real, Whole, COUNT, SECONDS};
use spine::lcm::Lcm;
use spine::msg::{joint_state_t, motor_command_t, Message};
use spine::progress::{Steps, STEP_VAR};

/// Set in the re-executed process that already runs inside the private namespace.
const INSIDE_VAR: &str = "SPINE_BENCH_IN_NETNS";
/// Loopback up with multicast routed on it (as tests/common/netns.rs).
const LO_SETUP: &str =
    "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo";
/// Message sizes of the transport benchmark, bytes.
const SIZES: [usize; 6] = [64, 256, 1024, 4096, 16384, 65536];
/// Largest IPv4 UDP payload: raw UDP's 64 KB point is capped to it.
const UDP_MAX: usize = 65507;
/// Largest message the ping-pong programs send, bytes.
const PING_MAX: usize = 1 << 20;

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Which {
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
    /// spine logger against /usr/bin/lcm-logger on the same stream (private namespace).
    Logger,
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
    spine bench stack --stack-s 10\n\n\
    Each line is a JSON object: bench, case, unit, spine, baseline_name, baseline, ratio\n\
    (spine / baseline), goal and met, plus details. Figures are medians of the\n\
    repetitions (or of all round trips); *_best are best-of-N. Progress goes to stderr,\n\
    a line per step (\"bench: codec (1/7)\"; with the elapsed time on a terminal).")]
pub struct BenchArgs {
    /// Which benchmark.
    #[arg(value_enum, default_value_t = Which::All)]
    pub which: Which,
    /// Encode (or decode) calls per timed repetition (codec).
    #[arg(
        long,
        default_value_t = 100_000,
        value_name = "N",
        value_parser = Whole::<u64>::new(1, 1_000_000_000_000, "").parser()
    )]
    pub codec_iters: u64,
    /// Messages signed and verified per timed batch (auth).
    #[arg(long, default_value_t = 20_000, value_name = "N", value_parser = COUNT.parser())]
    pub auth_iters: usize,
    /// Timed repetitions per implementation (codec, laws, sim).
    #[arg(long, default_value_t = 11, value_name = "N", value_parser = COUNT.parser())]
    pub reps: usize,
    /// Round trips per message size and implementation (transport).
    #[arg(
        long,
        default_value_t = 3000,
        value_name = "N",
        value_parser = Whole::<usize>::new(6, 1_000_000_000, "").parser()
    )]
    pub round_trips: usize,
    /// How long each robot's stack runs, s (stack).
    #[arg(
        long,
        default_value_t = 5.0,
        value_name = "SECONDS",
        value_parser = AT_LEAST_1_S.parser()
    )]
    pub stack_s: f64,
    /// Stack runs per robot, each followed by a C ping-pong segment (stack).
    #[arg(long, default_value_t = 2, value_name = "N", value_parser = COUNT.parser())]
    pub stack_passes: usize,
    /// Control steps per timed repetition (laws).
    #[arg(long, default_value_t = 200_000, value_name = "N", value_parser = COUNT.parser())]
    pub law_iters: usize,
    /// How long the first logger run (10 channels x 1 kHz) lasts, s (logger).
    #[arg(
        long,
        default_value_t = 10.0,
        value_name = "SECONDS",
        value_parser = AT_LEAST_1_S.parser()
    )]
    pub logger_s: f64,
    /// Simulated seconds per timed repetition (sim).
    #[arg(long, default_value_t = 100.0, value_name = "SECONDS", value_parser = SECONDS.parser())]
    pub sim_s: f64,
    /// Run the network benchmarks at normal priority (default: `chrt -f 50` where
    /// allowed, as a robot's driver and controller would run).
    #[arg(long)]
    pub no_rt: bool,
    /// Result lines to render (table).
    #[arg(long, value_name = "FILE")]
    pub input: Option<PathBuf>,
    /// Internal (pong-lcm): the LCM URL to answer on.
    #[arg(long, hide = true)]
    pub url: Option<String>,
    /// Internal (pong-udp): the loopback port to answer on.
    #[arg(long, hide = true, default_value_t = 7713)]
    pub port: u16,
}

/// Run lengths of the stack and logger benchmarks, s.
const AT_LEAST_1_S: Real = Real::closed(1.0, spine::cli_values::MAX_SECONDS, "s");

pub fn run(a: &BenchArgs) -> Result<()> {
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
            codec(a)?;
            steps.step("auth");
            auth(a)?;
            steps.step("laws");
            laws(a)?;
            steps.step("sim");
            sim(a)?;
            in_netns(a, "net", &steps)?;
            steps.finish();
            Ok(())
        }
        Which::Codec => {
            steps.step("codec");
            codec(a)
        }
        Which::Auth => {
            steps.step("auth");
            auth(a)
        }
        Which::Laws => {
            steps.step("laws");
            laws(a)
        }
        Which::Sim => {
            steps.step("sim");
            sim(a)
        }
        Which::Transport | Which::Guard | Which::Stack | Which::Net | Which::Logger => {
            if std::env::var_os(INSIDE_VAR).is_none() {
                let name = match a.which {
                    Which::Transport => "transport",
                    Which::Guard => "guard",
                    Which::Stack => "stack",
                    Which::Logger => "logger",
                    _ => "net",
                };
                return in_netns(a, name, &steps);
            }
            if a.which == Which::Logger {
                steps.step("logger");
                return super::bench_logger::logger(a.logger_s, &emit);
            }
            if a.which == Which::Guard {
                steps.step("guard");
                return guard_case(a);
            }
            let dir = BuildDir::new()?;
            let pingpong = build_pingpong(&dir.0)?;
            if a.which != Which::Stack {
                steps.step("transport");
                transport(a, &pingpong)?;
            }
            if a.which != Which::Transport {
                steps.step("stack");
                stack(a, &pingpong)?;
            }
            if a.which == Which::Net {
                steps.step("logger");
                super::bench_logger::logger(a.logger_s, &emit)?;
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
        Which::PongLcm => pong_lcm(a.url.as_deref()),
        Which::PongUdp => pong_udp(a.port),
    }
}

// ---------------------------------------------------------------- plumbing

/// The repository root (for the C baselines under bench/ and lcmtypes/, which only a
/// checkout has; configuration comes from `spine::config`).
fn root() -> PathBuf {
    if Path::new("bench/pingpong.c").exists() {
        return PathBuf::from(".");
    }
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A scratch folder for the C builds, removed on drop.
struct BuildDir(PathBuf);

impl BuildDir {
    fn new() -> Result<BuildDir> {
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
struct Reaped(Child);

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

fn run_checked(cmd: &mut Command) -> Result<()> {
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

/// bench/codec.c with the C that `/usr/bin/lcm-gen -c` generates, `cc -O2`, no liblcm.
fn build_codec(dir: &Path) -> Result<PathBuf> {
    let r = root();
    run_checked(
        Command::new("/usr/bin/lcm-gen")
            .args(["-c", "--c-cpath"])
            .arg(dir)
            .arg("--c-hpath")
            .arg(dir)
            .arg(r.join("lcmtypes/joint_state_t.lcm"))
            .arg(r.join("lcmtypes/motor_command_t.lcm")),
    )?;
    let exe = dir.join("codec");
    run_checked(
        Command::new("cc")
            .args(["-O2", "-ffunction-sections", "-Wl,--gc-sections", "-I"])
            .arg(dir)
            .arg(r.join("bench/codec.c"))
            .arg(dir.join("spine_joint_state_t.c"))
            .arg(dir.join("spine_motor_command_t.c"))
            .arg("-o")
            .arg(&exe),
    )?;
    Ok(exe)
}

/// bench/pingpong.c against liblcm, `cc -O2 $(pkg-config --cflags --libs lcm)`.
fn build_pingpong(dir: &Path) -> Result<PathBuf> {
    let out = Command::new("pkg-config")
        .args(["--cflags", "--libs", "lcm"])
        .output()
        .context("running pkg-config (install pkg-config and liblcm-dev)")?;
    if !out.status.success() {
        bail!("pkg-config does not know lcm (install liblcm-dev)");
    }
    let flags = String::from_utf8_lossy(&out.stdout).into_owned();
    let exe = dir.join("pingpong");
    run_checked(
        Command::new("cc")
            .arg("-O2")
            .arg(root().join("bench/pingpong.c"))
            .args(flags.split_whitespace())
            .arg("-o")
            .arg(&exe),
    )?;
    Ok(exe)
}

/// Re-runs `spine bench <which>` inside `unshare -n` with loopback multicast, at
/// real-time priority unless `--no-rt` (or chrt is refused).
/// How many progress steps `which` has (`all`: codec, auth, laws, sim, then transport,
/// stack and logger inside the namespace).
fn step_count(which: Which) -> usize {
    match which {
        Which::All => 7,
        Which::Net => 3,
        _ => 1,
    }
}

/// Re-runs `spine bench <which>` inside a private network namespace; its progress lines
/// continue `steps`' count.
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

/// Prints one JSON object per line, the common keys first.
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

fn emit(v: &Value) -> Result<()> {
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

fn sorted(v: &[f64]) -> Vec<f64> {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    s.sort_by(f64::total_cmp);
    s
}

/// Nearest-rank quantile of unsorted samples (NaN when empty).
fn quantile(v: &[f64], q: f64) -> f64 {
    let s = sorted(v);
    if s.is_empty() {
        return f64::NAN;
    }
    let k = ((q * s.len() as f64).ceil() as usize).clamp(1, s.len());
    s[k - 1]
}

fn median(v: &[f64]) -> f64 {
    quantile(v, 0.5)
}

/// The median that averages the two middle values of an even count (NaN when empty):
/// for a handful of paired ratios, where the nearest rank would be the lower one.
fn mid(v: &[f64]) -> f64 {
    let s = sorted(v);
    match s.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => s[n / 2],
        n => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

fn best(v: &[f64]) -> f64 {
    sorted(v).first().copied().unwrap_or(f64::NAN)
}

/// Rounds to 4 significant digits for the JSON (NaN becomes null).
fn r3(x: f64) -> Value {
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

// ---------------------------------------------------------------- codec

/// The values of bench/codec.c's `fill_js` (keep the two in step).
fn fill_joint_state(n: usize) -> joint_state_t {
    joint_state_t {
        utime: 1_700_000_000_000_000,
        seq: 42,
        source_id: 7,
        session_id: 99,
        num_joints: n as i32,
        names: (0..n).map(|i| format!("joint{i}")).collect(),
        position: (0..n).map(|i| 0.25 * (i + 1) as f64).collect(),
        velocity: (0..n).map(|i| -0.5 * (i + 1) as f64).collect(),
        acceleration: (0..n).map(|i| 0.125 * i as f64).collect(),
        effort: (0..n).map(|i| 1.5 * (i + 1) as f64).collect(),
        status: (0..n).map(|i| (i & 1) as i32).collect(),
        applied_seq: 41,
        applied_source_id: 8,
    }
}

/// The values of bench/codec.c's `fill_mc`.
fn fill_motor_command(n: usize) -> motor_command_t {
    motor_command_t {
        utime: 1_700_000_000_000_000,
        seq: 42,
        source_id: 7,
        session_id: 99,
        state_seq: 41,
        reference: motor_command_t::REF_SAMPLE,
        setpoint_source_id: 5,
        setpoint_seq: 40,
        setpoint_t_s: 0.04,
        extrapolation_s: 0.0005,
        t_s: 0.0405,
        dt_s: 0.001,
        mode: 6,
        num_joints: n as i32,
        value: (0..n).map(|i| 2.5 * (i + 1) as f64).collect(),
        num_inner: n as i32,
        k4: (0..n).map(|i| 0.75 * (i + 1) as f64).collect(),
        qdd_ref: (0..n).map(|i| -0.25 * i as f64).collect(),
    }
}

fn fnv1a(b: &[u8]) -> u64 {
    b.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, x| {
        (h ^ u64::from(*x)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Per-repetition ns per encode and per decode (`decode_into`, reused buffers), and the
/// encoded bytes.
fn time_codec<T: Message + Clone>(
    msg: &T,
    set_seq: impl Fn(&mut T, i64),
    iters: u64,
    reps: usize,
) -> Result<(Vec<f64>, Vec<f64>, Vec<u8>)> {
    let mut m = msg.clone();
    let mut buf = Vec::with_capacity(m.encoded_size());
    let mut enc = Vec::with_capacity(reps);
    for _ in 0..reps {
        let t0 = Instant::now();
        for k in 0..iters {
            set_seq(&mut m, k as i64);
            buf.clear();
            if let Err(e) = black_box(&m).encode_into(&mut buf) {
                bail!("encoding {}: {e}", T::TYPE_NAME);
            }
            black_box(&buf);
        }
        enc.push(t0.elapsed().as_nanos() as f64 / iters as f64);
    }
    let mut bytes = Vec::new();
    msg.encode_into(&mut bytes)
        .map_err(|e| anyhow!("encoding {}: {e}", T::TYPE_NAME))?;
    let mut out = T::default();
    let mut dec = Vec::with_capacity(reps);
    for _ in 0..reps {
        let t0 = Instant::now();
        for _ in 0..iters {
            if let Err(e) = out.decode_into(black_box(&bytes)) {
                bail!("decoding {}: {e}", T::TYPE_NAME);
            }
            black_box(&out);
        }
        dec.push(t0.elapsed().as_nanos() as f64 / iters as f64);
    }
    Ok((enc, dec, bytes))
}

#[derive(Default)]
struct CodecCase {
    bytes: usize,
    rust_bytes: usize,
    c_fnv: Option<u64>,
    rust_fnv: Option<u64>,
    same_bytes: bool,
    spine_enc: Vec<f64>,
    spine_dec: Vec<f64>,
    c_enc: Vec<f64>,
    c_dec: Vec<f64>,
}

/// One repetition of bench/codec.c for one case, added to `c`.
fn run_c_codec(exe: &Path, iters: u64, t: &str, n: usize, c: &mut CodecCase) -> Result<()> {
    let out = Command::new(exe)
        .arg(iters.to_string())
        .arg("1")
        .arg(t)
        .arg(n.to_string())
        .output()
        .context("running the C codec benchmark")?;
    if !out.status.success() {
        bail!(
            "the C codec benchmark failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().next().unwrap_or("");
    let v: Value = serde_json::from_str(line)
        .with_context(|| format!("reading the C benchmark's line {line:?}"))?;
    let nums = |k: &str| -> Vec<f64> {
        v[k].as_array()
            .map(|a| a.iter().filter_map(Value::as_f64).collect())
            .unwrap_or_default()
    };
    c.c_enc.extend(nums("encode_ns"));
    c.c_dec.extend(nums("decode_ns"));
    c.bytes = v["bytes"].as_u64().unwrap_or(0) as usize;
    c.c_fnv = v["fnv"]
        .as_str()
        .and_then(|h| u64::from_str_radix(h, 16).ok());
    Ok(())
}

fn codec(a: &BenchArgs) -> Result<()> {
    let dir = BuildDir::new()?;
    let exe = build_codec(&dir.0)?;
    const JOINTS: [usize; 3] = [3, 6, 32];
    let names = ["joint_state_t", "motor_command_t"];
    let mut cases: Vec<((&str, usize), CodecCase)> = Vec::new();
    for n in JOINTS {
        for t in names {
            cases.push(((t, n), CodecCase::default()));
        }
    }
    // One repetition of each implementation per round, case by case, the order
    // alternating between rounds: the machine's load drifts over both alike, and each
    // round gives a same-moment ratio.
    for round in 0..a.reps {
        for ((t, n), c) in cases.iter_mut() {
            for side in 0..2 {
                if (side + round) % 2 == 0 {
                    run_c_codec(&exe, a.codec_iters, t, *n, c)?;
                } else {
                    let (enc, dec, bytes) = if *t == "joint_state_t" {
                        time_codec(&fill_joint_state(*n), |m, k| m.seq = k, a.codec_iters, 1)?
                    } else {
                        time_codec(&fill_motor_command(*n), |m, k| m.seq = k, a.codec_iters, 1)?
                    };
                    c.rust_fnv = Some(fnv1a(&bytes));
                    c.rust_bytes = bytes.len();
                    c.spine_enc.extend(enc);
                    c.spine_dec.extend(dec);
                }
            }
        }
    }
    for (_, c) in cases.iter_mut() {
        // the Rust and C encoders must produce the same bytes for the same values
        c.same_bytes = c.bytes == c.rust_bytes && c.c_fnv.is_some() && c.c_fnv == c.rust_fnv;
    }
    for ((t, n), c) in &cases {
        for (op, s, b) in [
            ("encode", &c.spine_enc, &c.c_enc),
            ("decode", &c.spine_dec, &c.c_dec),
        ] {
            let ratio = median(s) / median(b);
            let paired: Vec<f64> = s.iter().zip(b.iter()).map(|(x, y)| x / y).collect();
            emit(&json!({
                "bench": "codec",
                "case": format!("{t} {n} joints {op}"),
                "unit": "ns/msg",
                "spine": r3(median(s)),
                "baseline_name": "lcm-gen -c, cc -O2",
                "baseline": r3(median(b)),
                "ratio": r3(ratio),
                "goal": "ratio <= 1.0",
                "met": ratio <= 1.0,
                "spine_best": r3(best(s)),
                "baseline_best": r3(best(b)),
                "ratio_best": r3(best(s) / best(b)),
                "ratio_paired_median": r3(median(&paired)),
                "bytes": c.bytes,
                "same_bytes": c.same_bytes,
                "reps": s.len(),
                "iters_per_rep": a.codec_iters,
            }))?;
        }
    }
    Ok(())
}

// ---------------------------------------------------------------- auth

/// The channel the auth benchmark signs for (`<ROBOT>/MOTOR_COMMAND`).
const AUTH_CHANNEL: &str = "BALANCER/MOTOR_COMMAND";
/// The signing controller's source id (the command's own `source_id` matches it).
const AUTH_SOURCE_ID: i64 = 1001;
/// Role controller may command the bench robot's motors; nothing else is allowed.
const AUTH_POLICY: &str = r#"
tolerance_ms = 500

[[allow]]
roles = ["controller"]
robots = ["BALANCER"]
channels = ["MOTOR_COMMAND"]
"#;
/// Goal of the signed-channels issue: sign + verify of a 6-joint command, ns.
const AUTH_GOAL_NS: f64 = 2000.0;

/// A 6-joint torque command from the bench's controller: the 154-byte payload of
/// SECURITY.md (no inner-loop arrays).
fn auth_command(seq: i64) -> motor_command_t {
    motor_command_t {
        utime: 1_700_000_000_000_000,
        seq,
        source_id: AUTH_SOURCE_ID,
        session_id: 77,
        state_seq: seq,
        mode: motor_command_t::MODE_TORQUE,
        num_joints: 6,
        value: vec![0.1, -0.2, 0.3, -0.4, 0.5, -0.6],
        num_inner: 0,
        k4: vec![],
        qdd_ref: vec![],
        ..Default::default()
    }
}

/// Per-batch ns per message of each operation of a signed command channel.
#[derive(Default)]
struct AuthTimes {
    /// Encode the command + `Signer::sign_message` (MAC, envelope encode).
    sign: Vec<f64>,
    /// `Verifier::open_from`: envelope decode, MAC, checks, command decode.
    verify: Vec<f64>,
    /// Sign one message, verify it, next message (the two batches fused).
    sign_verify: Vec<f64>,
    /// `auth::compute_mac` over the envelope alone (what each side spends in HMAC).
    hmac: Vec<f64>,
    /// The unsigned path: `encode()` and `decode()` of the same command.
    plain_encode: Vec<f64>,
    plain_decode: Vec<f64>,
    payload_bytes: usize,
    envelope_bytes: usize,
    accepted: u64,
}

fn ns_per(t0: Instant, n: usize) -> f64 {
    t0.elapsed().as_nanos() as f64 / n as f64
}

/// `reps` rounds of `iters`-message batches of every operation, the order rotating
/// between rounds (the load drifts over all alike), after one untimed warm-up round.
/// Keys, ring and policy as a deployment has them: a generated controller key, the
/// driver's verifier with a policy that allows role controller on the channel.
fn time_auth(iters: usize, reps: usize) -> Result<AuthTimes> {
    use spine::auth::{compute_mac, decode_envelope, Key, KeyRing, Policy, Signer, Verifier};
    let key = Key::generate("controller", None).map_err(|e| anyhow!("generating a key: {e}"))?;
    let mut ring = KeyRing::new();
    ring.add(key.clone()).map_err(anyhow::Error::from)?;
    let policy = Policy::from_toml_str(AUTH_POLICY, "the auth bench's policy")
        .map_err(anyhow::Error::from)?;
    let mut signer =
        Signer::new(ring.clone(), "controller", AUTH_SOURCE_ID).map_err(anyhow::Error::from)?;
    let mut verifier = Verifier::new(ring, policy);
    let mut cmd = auth_command(1);
    let plain = cmd
        .encode()
        .map_err(|e| anyhow!("encoding the command: {e}"))?;
    let env_bytes = signer
        .sign_message(AUTH_CHANNEL, spine::timing::now_utime(), &cmd)
        .map_err(|e| anyhow!("signing: {e}"))?;
    let env = decode_envelope(&env_bytes).map_err(|e| anyhow!("the bench's envelope: {e}"))?;
    let mut t = AuthTimes {
        payload_bytes: plain.len(),
        envelope_bytes: env_bytes.len(),
        ..AuthTimes::default()
    };
    // the sender's stamps advance 1 µs per message and are received "at once": every
    // message lies inside the time window and above the previous seq, so all must pass
    let mut utime = spine::timing::now_utime();
    let mut frames: Vec<(i64, Vec<u8>)> = Vec::with_capacity(iters);
    let open = |v: &mut Verifier, bytes: &[u8], recv_us: i64| -> Result<()> {
        match v.open_from::<motor_command_t>(AUTH_CHANNEL, bytes, recv_us, |c| c.source_id) {
            Ok(o) => {
                black_box(o);
                Ok(())
            }
            Err(r) => bail!("the bench's own signed command was rejected: {r}"),
        }
    };
    for round in 0..=reps {
        let mut sign = f64::NAN;
        let mut verify = f64::NAN;
        let mut fused = f64::NAN;
        let mut hmac = f64::NAN;
        let mut enc = f64::NAN;
        let mut dec = f64::NAN;
        for k in 0..4 {
            match (round + k) % 4 {
                0 => {
                    frames.clear();
                    let t0 = Instant::now();
                    for _ in 0..iters {
                        cmd.seq += 1;
                        utime += 1;
                        let b = signer
                            .sign_message(AUTH_CHANNEL, utime, black_box(&cmd))
                            .map_err(|e| anyhow!("signing: {e}"))?;
                        frames.push((utime, b));
                    }
                    sign = ns_per(t0, iters);
                    let t0 = Instant::now();
                    for (recv_us, b) in &frames {
                        open(&mut verifier, black_box(b), *recv_us)?;
                    }
                    verify = ns_per(t0, iters);
                }
                1 => {
                    let t0 = Instant::now();
                    for _ in 0..iters {
                        cmd.seq += 1;
                        utime += 1;
                        let b = signer
                            .sign_message(AUTH_CHANNEL, utime, black_box(&cmd))
                            .map_err(|e| anyhow!("signing: {e}"))?;
                        open(&mut verifier, black_box(&b), utime)?;
                    }
                    fused = ns_per(t0, iters);
                }
                2 => {
                    let t0 = Instant::now();
                    for _ in 0..iters {
                        black_box(compute_mac(&key, AUTH_CHANNEL, black_box(&env)));
                    }
                    hmac = ns_per(t0, iters);
                }
                _ => {
                    let t0 = Instant::now();
                    for _ in 0..iters {
                        cmd.seq += 1;
                        let b = black_box(&cmd)
                            .encode()
                            .map_err(|e| anyhow!("encoding: {e}"))?;
                        black_box(b);
                    }
                    enc = ns_per(t0, iters);
                    let t0 = Instant::now();
                    for _ in 0..iters {
                        let m = motor_command_t::decode(black_box(&plain))
                            .map_err(|e| anyhow!("decoding: {e}"))?;
                        black_box(m);
                    }
                    dec = ns_per(t0, iters);
                }
            }
        }
        // round 0 is the warm-up
        if round > 0 {
            t.sign.push(sign);
            t.verify.push(verify);
            t.sign_verify.push(fused);
            t.hmac.push(hmac);
            t.plain_encode.push(enc);
            t.plain_decode.push(dec);
        }
    }
    t.accepted = verifier.counters().accepted;
    let want = 2 * iters as u64 * (reps as u64 + 1);
    if t.accepted != want || verifier.counters().rejected_total() != 0 {
        bail!(
            "the verifier accepted {} of {want} signed commands ({} rejected)",
            t.accepted,
            verifier.counters().rejected_total()
        );
    }
    Ok(t)
}

fn auth(a: &BenchArgs) -> Result<()> {
    let t = time_auth(a.auth_iters, a.reps)?;
    let what = format!(
        "motor_command_t 6 joints ({} B, {} B signed)",
        t.payload_bytes, t.envelope_bytes
    );
    let common = |v: &mut Value| {
        v["payload_bytes"] = json!(t.payload_bytes);
        v["envelope_bytes"] = json!(t.envelope_bytes);
        v["reps"] = json!(t.sign.len());
        v["iters_per_rep"] = json!(a.auth_iters);
    };
    for (op, s, base_name, b) in [
        (
            "sign (encode + HMAC + envelope)",
            &t.sign,
            "plain encode (unsigned publish)",
            &t.plain_encode,
        ),
        (
            "verify (open_from: envelope, HMAC, checks, decode)",
            &t.verify,
            "plain decode (unsigned subscribe)",
            &t.plain_decode,
        ),
    ] {
        let mut v = json!({
            "bench": "auth",
            "case": format!("{what} {op}"),
            "unit": "ns/msg",
            "spine": r3(median(s)),
            "baseline_name": base_name,
            "baseline": r3(median(b)),
            "ratio": r3(median(s) / median(b)),
            "goal": null,
            "met": null,
            "spine_best": r3(best(s)),
            "baseline_best": r3(best(b)),
            "ratio_best": r3(best(s) / best(b)),
        });
        common(&mut v);
        emit(&v)?;
    }
    let sv = &t.sign_verify;
    let sum: Vec<f64> = t.sign.iter().zip(&t.verify).map(|(x, y)| x + y).collect();
    let plain: Vec<f64> = t
        .plain_encode
        .iter()
        .zip(&t.plain_decode)
        .map(|(x, y)| x + y)
        .collect();
    let mut v = json!({
        "bench": "auth",
        "case": format!("{what} sign + verify"),
        "unit": "ns/msg",
        "spine": r3(median(sv)),
        "baseline_name": "goal",
        "baseline": AUTH_GOAL_NS,
        "ratio": r3(median(sv) / AUTH_GOAL_NS),
        "goal": format!("<= {AUTH_GOAL_NS} ns (median batch)"),
        "met": median(sv) <= AUTH_GOAL_NS,
        "spine_best": r3(best(sv)),
        "sign_plus_verify_batches": r3(median(&sum)),
        "sign_plus_verify_batches_best": r3(best(&sum)),
        "plain_encode_decode": r3(median(&plain)),
        "hmac_share": r3(2.0 * median(&t.hmac) / median(sv)),
        "signed_accepted": t.accepted,
    });
    common(&mut v);
    emit(&v)?;
    let hmac2: Vec<f64> = t.hmac.iter().map(|x| 2.0 * x).collect();
    let mut v = json!({
        "bench": "auth",
        "case": format!("{what} HMAC-SHA256 alone, both sides (2 x compute_mac)"),
        "unit": "ns/msg",
        "spine": r3(median(&hmac2)),
        "baseline_name": "sign + verify",
        "baseline": r3(median(sv)),
        "ratio": r3(median(&hmac2) / median(sv)),
        "goal": null,
        "met": null,
        "spine_best": r3(best(&hmac2)),
        "baseline_best": r3(best(sv)),
        "ratio_best": r3(best(&hmac2) / best(sv)),
    });
    common(&mut v);
    emit(&v)
}

// ---------------------------------------------------------------- ping-pong

/// The request header both ping-pong sides use: bytes 0..4 the sequence number, 4..8 the
/// size of the answer wanted (big-endian u32).
fn header(buf: &mut [u8], seq: u32, reply: usize) {
    buf[..4].copy_from_slice(&seq.to_be_bytes());
    buf[4..8].copy_from_slice(&(reply as u32).to_be_bytes());
}

fn read_u32(b: &[u8], at: usize) -> Option<u32> {
    b.get(at..at + 4)
        .and_then(|s| <[u8; 4]>::try_from(s).ok())
        .map(u32::from_be_bytes)
}

/// `spine bench pong-lcm`: answers each request on PING through the safe wrapper.
fn pong_lcm(url: Option<&str>) -> Result<()> {
    let mut lcm = Lcm::new(url).map_err(anyhow::Error::from)?;
    let publisher = lcm.publisher();
    // every byte written, as in bench/pingpong.c: a zeroed allocation maps the kernel's
    // zero page, and sendmsg copies from it at a speed no real message sees
    let mut out: Vec<u8> = (0..PING_MAX).map(|i| (i * 7 + 1) as u8).collect();
    lcm.subscribe_raw("PING", move |m| {
        let (Some(seq), Some(reply)) = (read_u32(m.data, 0), read_u32(m.data, 4)) else {
            return;
        };
        let n = (reply as usize).clamp(8, PING_MAX);
        header(&mut out, seq, 0);
        let _ = publisher.publish_raw("PONG", &out[..n]);
    })
    .map_err(anyhow::Error::from)?;
    loop {
        lcm.handle().map_err(anyhow::Error::from)?;
    }
}

/// `spine bench pong-udp`: answers each datagram on 127.0.0.1:port.
fn pong_udp(port: u16) -> Result<()> {
    let sock = UdpSocket::bind(("127.0.0.1", port)).context("binding the UDP ponger")?;
    let mut buf = vec![0u8; 65536];
    let mut out: Vec<u8> = (0..65536).map(|i| (i * 7 + 1) as u8).collect();
    loop {
        let (n, from) = sock.recv_from(&mut buf).context("UDP receive")?;
        let (Some(seq), Some(reply)) = (read_u32(&buf[..n], 0), read_u32(&buf[..n], 4)) else {
            continue;
        };
        let len = (reply as usize).clamp(8, UDP_MAX);
        header(&mut out, seq, 0);
        let _ = sock.send_to(&out[..len], from);
    }
}

/// One side of a round-trip measurement: `ping` returns the round trips in ns, NaN for
/// an answer lost (1 s limit).
trait Pinger {
    fn ping(&mut self, size: usize, reply: usize, count: usize) -> Result<Vec<f64>>;
}

/// bench/pingpong.c's pinger, driven over its stdin.
struct CPinger {
    child: Reaped,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    period_us: u64,
    /// Bytes of an unanswered message published right after each request (0: none).
    extra_bytes: usize,
}

impl CPinger {
    fn spawn(exe: &Path, url: &str, period_us: u64) -> Result<CPinger> {
        let mut child = Command::new(exe)
            .args(["ping", url, "PING", "PONG"])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .context("starting the C pinger")?;
        let stdin = child.stdin.take().context("C pinger stdin")?;
        let stdout = BufReader::new(child.stdout.take().context("C pinger stdout")?);
        Ok(CPinger {
            child: Reaped(child),
            stdin,
            stdout,
            period_us,
            extra_bytes: 0,
        })
    }
}

impl Pinger for CPinger {
    fn ping(&mut self, size: usize, reply: usize, count: usize) -> Result<Vec<f64>> {
        writeln!(
            self.stdin,
            "{size} {reply} {count} {} {}",
            self.period_us, self.extra_bytes
        )?;
        self.stdin.flush()?;
        let mut line = String::new();
        self.stdout.read_line(&mut line)?;
        if line.is_empty() {
            let st = self.child.0.try_wait()?;
            bail!(
                "the C pinger stopped ({})",
                st.map_or("still running".to_owned(), |s| s.to_string())
            );
        }
        Ok(line
            .split_whitespace()
            .map(|x| match x.parse::<i64>() {
                Ok(ns) if ns >= 0 => ns as f64,
                _ => f64::NAN,
            })
            .collect())
    }
}

/// The safe wrapper's pinger: `publish_raw`, then `handle_timeout` until the answer.
struct SpinePinger {
    lcm: Lcm,
    got: Arc<AtomicU64>,
    buf: Vec<u8>,
    seq: u32,
}

impl SpinePinger {
    fn new(url: &str) -> Result<SpinePinger> {
        let mut lcm = Lcm::new(Some(url)).map_err(anyhow::Error::from)?;
        let got = Arc::new(AtomicU64::new(u64::MAX));
        let g = Arc::clone(&got);
        lcm.subscribe_raw("PONG", move |m| {
            if let Some(s) = read_u32(m.data, 0) {
                g.store(u64::from(s), Ordering::Relaxed);
            }
        })
        .map_err(anyhow::Error::from)?;
        Ok(SpinePinger {
            lcm,
            got,
            buf: (0..PING_MAX).map(|i| i as u8).collect(),
            seq: 0,
        })
    }
}

impl Pinger for SpinePinger {
    fn ping(&mut self, size: usize, reply: usize, count: usize) -> Result<Vec<f64>> {
        let size = size.clamp(8, PING_MAX);
        let mut v = Vec::with_capacity(count);
        for _ in 0..count {
            self.seq = self.seq.wrapping_add(1);
            header(&mut self.buf, self.seq, reply);
            let t0 = Instant::now();
            self.lcm
                .publish_raw("PING", &self.buf[..size])
                .map_err(anyhow::Error::from)?;
            let mut rtt = f64::NAN;
            while self
                .lcm
                .handle_timeout(Duration::from_secs(1))
                .map_err(anyhow::Error::from)?
            {
                if self.got.load(Ordering::Relaxed) == u64::from(self.seq) {
                    rtt = t0.elapsed().as_nanos() as f64;
                    break;
                }
            }
            v.push(rtt);
        }
        Ok(v)
    }
}

/// Raw UDP on loopback, one datagram each way.
struct UdpPinger {
    sock: UdpSocket,
    buf: Vec<u8>,
    rbuf: Vec<u8>,
    seq: u32,
}

impl UdpPinger {
    fn new(port: u16) -> Result<UdpPinger> {
        let sock = UdpSocket::bind("127.0.0.1:0")?;
        sock.connect(("127.0.0.1", port))?;
        sock.set_read_timeout(Some(Duration::from_secs(1)))?;
        Ok(UdpPinger {
            sock,
            buf: (0..65536).map(|i| i as u8).collect(),
            rbuf: vec![0; 65536],
            seq: 0,
        })
    }
}

impl Pinger for UdpPinger {
    fn ping(&mut self, size: usize, reply: usize, count: usize) -> Result<Vec<f64>> {
        let size = size.clamp(8, UDP_MAX);
        let mut v = Vec::with_capacity(count);
        for _ in 0..count {
            self.seq = self.seq.wrapping_add(1);
            header(&mut self.buf, self.seq, reply.min(UDP_MAX));
            let t0 = Instant::now();
            self.sock.send(&self.buf[..size])?;
            let mut rtt = f64::NAN;
            while let Ok(n) = self.sock.recv(&mut self.rbuf) {
                if read_u32(&self.rbuf[..n], 0) == Some(self.seq) {
                    rtt = t0.elapsed().as_nanos() as f64;
                    break;
                }
            }
            v.push(rtt);
        }
        Ok(v)
    }
}

/// Waits until the other side answers (it may still be subscribing), then warms up.
fn warm_up(p: &mut dyn Pinger, size: usize, reply: usize, what: &str) -> Result<()> {
    for _ in 0..10 {
        if p.ping(size, reply, 1)?.iter().all(|x| x.is_finite()) {
            p.ping(size, reply, 50)?;
            return Ok(());
        }
    }
    bail!("{what}: no answer to 10 pings")
}

fn lost(v: &[f64]) -> usize {
    v.iter().filter(|x| !x.is_finite()).count()
}

fn us(v: &[f64], q: f64) -> f64 {
    quantile(v, q) / 1000.0
}

fn spawn_self(args: &[&str]) -> Result<Reaped> {
    let exe = std::env::current_exe()?;
    let c = Command::new(exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .context("starting a spine ponger")?;
    Ok(Reaped(c))
}

// ---------------------------------------------------------------- transport

fn transport(a: &BenchArgs, pingpong: &Path) -> Result<()> {
    // One port per implementation: a multicast socket only sees its own port's traffic,
    // so idle pongers do not add work to the measured pair.
    let url_c = "udpm://239.255.76.67:7711?ttl=0";
    let url_s = "udpm://239.255.76.67:7712?ttl=0";
    let udp_port: u16 = 7713;
    let _c_pong = Reaped(
        Command::new(pingpong)
            .args(["pong", url_c, "PING", "PONG"])
            .stdin(Stdio::null())
            .spawn()
            .context("starting the C ponger")?,
    );
    let _s_pong = spawn_self(&["bench", "pong-lcm", "--url", url_s])?;
    let port = udp_port.to_string();
    let _u_pong = spawn_self(&["bench", "pong-udp", "--port", &port])?;
    std::thread::sleep(Duration::from_millis(200));
    let mut c = CPinger::spawn(pingpong, url_c, 0)?;
    let mut s = SpinePinger::new(url_s)?;
    let mut u = UdpPinger::new(udp_port)?;
    let rounds = 6usize;
    let per = a.round_trips.div_ceil(rounds);
    for size in SIZES {
        warm_up(&mut c, size, size, "C liblcm ping-pong")?;
        warm_up(&mut s, size, size, "spine ping-pong")?;
        warm_up(&mut u, size, size, "UDP ping-pong")?;
        let (mut vc, mut vs, mut vu) = (Vec::new(), Vec::new(), Vec::new());
        // spine / C of each round's medians: a same-moment ratio per round
        let mut paired = Vec::new();
        for r in 0..rounds {
            let (mut rc, mut rs) = (Vec::new(), Vec::new());
            // rotate the order so that no implementation always runs first
            for k in 0..3 {
                match (r + k) % 3 {
                    0 => rc = c.ping(size, size, per)?,
                    1 => rs = s.ping(size, size, per)?,
                    _ => vu.extend(u.ping(size, size, per)?),
                }
            }
            paired.push(median(&rs) / median(&rc));
            vc.extend(rc);
            vs.extend(rs);
        }
        let ratio = us(&vs, 0.5) / us(&vc, 0.5);
        emit(&json!({
            "bench": "transport",
            "case": format!("{size} B round trip"),
            "unit": "us (median)",
            "spine": r3(us(&vs, 0.5)),
            "baseline_name": "raw liblcm ping-pong (C)",
            "baseline": r3(us(&vc, 0.5)),
            "ratio": r3(ratio),
            "goal": "ratio <= 1.05",
            "met": ratio <= 1.05,
            "spine_p99": r3(us(&vs, 0.99)),
            "baseline_p99": r3(us(&vc, 0.99)),
            "spine_best": r3(us(&vs, 0.0)),
            "baseline_best": r3(us(&vc, 0.0)),
            "udp": r3(us(&vu, 0.5)),
            "udp_p99": r3(us(&vu, 0.99)),
            "udp_bytes": size.min(UDP_MAX),
            "ratio_paired_median": r3(median(&paired)),
            "ratio_per_round": paired.iter().map(|x| r3(*x)).collect::<Vec<_>>(),
            "ratio_vs_udp": r3(us(&vs, 0.5) / us(&vu, 0.5)),
            "lcm_c_vs_udp": r3(us(&vc, 0.5) / us(&vu, 0.5)),
            "round_trips": vs.len(),
            "lost": {"spine": lost(&vs), "c": lost(&vc), "udp": lost(&vu)},
        }))?;
    }
    guard_case(a)
}

/// The guard case of `transport`: one round of four batches per 10 round trips.
fn guard_case(a: &BenchArgs) -> Result<()> {
    super::bench_guard::guard_cost(a.round_trips.div_ceil(10), &emit)
}

// ---------------------------------------------------------------- stack

/// Encoded sizes of the robot's joint_state_t, of its controller's motor_command_t and
/// of the driver's encoder_t.
fn message_sizes(robot: &str) -> Result<(usize, usize, usize)> {
    let plant =
        spine::node::driver::load_plant(&spine::config::robot_file(robot, None, "plant.toml")?)?;
    let names = plant.joint_names().to_vec();
    let n = names.len();
    let js = joint_state_t {
        num_joints: n as i32,
        names,
        position: vec![0.0; n],
        velocity: vec![0.0; n],
        acceleration: vec![0.0; n],
        effort: vec![0.0; n],
        status: vec![0; n],
        ..Default::default()
    };
    let m = plant.actuator_count();
    let mc = motor_command_t {
        num_joints: m as i32,
        value: vec![0.0; m],
        ..Default::default()
    };
    let enc = encoder_of_size(&js.names);
    Ok((js.encoded_size(), mc.encoded_size(), enc.encoded_size()))
}

fn encoder_of_size(names: &[String]) -> spine::msg::encoder_t {
    let n = names.len();
    spine::msg::encoder_t {
        counter_bits: 32,
        num_channels: n as i32,
        names: names.to_vec(),
        raw_count: vec![0; n],
        wraps: vec![0; n],
        counts_per_rev: vec![16384; n],
        gear_ratio: vec![1.0; n],
        ..Default::default()
    }
}

/// Parses `key=value` integers from the driver's final `timing` line.
fn timing_fields(stderr: &str) -> Vec<(String, i64)> {
    stderr
        .lines()
        .rev()
        .find_map(|l| l.split_once(": timing ").map(|(_, t)| t.to_owned()))
        .map(|t| {
            t.split_whitespace()
                .filter_map(|kv| kv.split_once('='))
                .filter_map(|(k, v)| v.parse().ok().map(|v| (k.to_owned(), v)))
                .collect()
        })
        .unwrap_or_default()
}

/// |actual period − nominal| of a bare 1 kHz `Ticker` loop (no work, no LCM), µs.
fn bare_ticker_jitter(secs: f64) -> Vec<f64> {
    let period = Duration::from_millis(1);
    let mut t = spine::timing::Ticker::new(period);
    let n = (secs * 1000.0) as usize;
    let mut v = Vec::with_capacity(n);
    let mut last: Option<Instant> = None;
    for _ in 0..n {
        t.wait();
        let now = Instant::now();
        if let Some(p) = last {
            let d = (now - p).as_secs_f64() * 1e6 - 1000.0;
            v.push(d.abs());
        }
        last = Some(now);
    }
    v
}

/// What one ~5 s stack run reports (the driver's final `timing` and `stopped` lines).
struct StackPass {
    rtt_p50_us: i64,
    rtt_p99_us: i64,
    rtt_max_us: i64,
    rtt_samples: i64,
    jitter_p50_us: i64,
    jitter_p99_us: i64,
    jitter_max_us: i64,
    on_time: u64,
    late: u64,
    /// Signed passes: commands the driver's verifier accepted and rejected.
    auth_accepted: u64,
    auth_rejected: u64,
}

/// Key files and policy of a signed stack pass, in a scratch folder.
struct StackKeys {
    driver: PathBuf,
    controller: PathBuf,
    brain: PathBuf,
    policy: PathBuf,
}

/// The policy of the signed stack: role driver on each robot's JOINT_STATE, controller
/// on its MOTOR_COMMAND, brain on its SETPOINT, nothing else.
fn stack_policy(robots: &[&str]) -> String {
    let prefixes: Vec<String> = robots
        .iter()
        .map(|r| format!("{:?}", spine::msg::Channels::for_robot(r).prefix))
        .collect();
    let list = prefixes.join(", ");
    format!(
        "# spine bench stack: the signed passes' policy\n\
         tolerance_ms = 500\n\n\
         [[allow]]\nroles = [\"driver\"]\nrobots = [{list}]\nchannels = [\"JOINT_STATE\"]\n\n\
         [[allow]]\nroles = [\"controller\"]\nrobots = [{list}]\nchannels = [\"MOTOR_COMMAND\"]\n\n\
         [[allow]]\nroles = [\"brain\"]\nrobots = [{list}]\nchannels = [\"SETPOINT\"]\n"
    )
}

/// Generates a driver, a controller and a brain key with `spine keys generate` (as an
/// operator would) and writes the policy, under `dir`.
fn stack_keys(dir: &Path, robots: &[&str]) -> Result<StackKeys> {
    let exe = std::env::current_exe()?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let k = StackKeys {
        driver: dir.join("driver.key"),
        controller: dir.join("controller.key"),
        brain: dir.join("brain.key"),
        policy: dir.join("policy.toml"),
    };
    for (role, path) in [
        ("driver", &k.driver),
        ("controller", &k.controller),
        ("brain", &k.brain),
    ] {
        run_checked(
            Command::new(&exe)
                .args(["keys", "generate", "--force", "--role", role, "--out"])
                .arg(path)
                .stdin(Stdio::null()),
        )?;
    }
    std::fs::write(&k.policy, stack_policy(robots))
        .with_context(|| format!("writing {}", k.policy.display()))?;
    Ok(k)
}

/// `(accepted, rejected)` from the driver's final `auth:` line.
fn auth_fields(stderr: &str) -> Option<(u64, u64)> {
    let re = regex::Regex::new(r"auth: (\d+) commands accepted, (\d+) rejected").ok()?;
    let c = re.captures_iter(stderr).last()?;
    Some((c[1].parse().ok()?, c[2].parse().ok()?))
}

/// Runs controller, brain and driver of one robot for `secs` (driver) and reads the
/// driver's figures. With `keys`: the driver signs its states and the brain its
/// setpoints, the controller checks both and signs its commands, the driver checks
/// those (`--keys`/`--policy`).
fn stack_pass(
    robot: &str,
    law: &str,
    q0: Option<&str>,
    secs: f64,
    url: &str,
    logs: &Path,
    keys: Option<&StackKeys>,
) -> Result<StackPass> {
    let exe = std::env::current_exe()?;
    let others_s = format!("{}", secs + 1.5);
    let drv_s = format!("{secs}");
    let spawn = |args: &[&str], log: &str| -> Result<Reaped> {
        let path = logs.join(log);
        let f =
            std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        Ok(Reaped(
            Command::new(&exe)
                .args(args)
                .args(["--lcm-url", url])
                .current_dir(root())
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(f)
                .spawn()
                .context("starting a stack process")?,
        ))
    };
    let path = |p: &Path| p.display().to_string();
    let (ctl_keys, brain_keys, drv_keys, policy) = match keys {
        Some(k) => (
            format!(
                "--keys={},{},{}",
                path(&k.controller),
                path(&k.driver),
                path(&k.brain)
            ),
            format!("--keys={}", path(&k.brain)),
            format!("--keys={},{}", path(&k.driver), path(&k.controller)),
            format!("--policy={}", path(&k.policy)),
        ),
        None => Default::default(),
    };
    let signed = keys.is_some();
    let mut cargs = vec![
        "controller",
        law,
        "--robot",
        robot,
        "--duration-s",
        &others_s,
    ];
    let mut bargs = vec!["brain", "--robot", robot, "--duration-s", &others_s];
    let mut dargs = vec!["driver", "sim", "--robot", robot, "--duration-s", &drv_s];
    if signed {
        cargs.extend([ctl_keys.as_str(), policy.as_str()]);
        bargs.push(&brain_keys);
        dargs.extend([drv_keys.as_str(), policy.as_str()]);
    }
    let ctl = spawn(&cargs, "controller.log")?;
    let brain = spawn(&bargs, "brain.log")?;
    std::thread::sleep(Duration::from_millis(300));
    let q0a;
    if let Some(q) = q0 {
        q0a = format!("--q0={q}");
        dargs.push(&q0a);
    }
    let mut drv = spawn(&dargs, "driver.log")?;
    let st = drv.0.wait()?;
    // the driver's figures are complete: stop the controller and brain now rather than
    // wait out their safety margin (Reaped kills them by pid and reaps them)
    drop(ctl);
    drop(brain);
    let dlog = std::fs::read_to_string(logs.join("driver.log")).unwrap_or_default();
    if !st.success() {
        bail!("{robot}: the driver failed ({st}):\n{dlog}");
    }
    let f = timing_fields(&dlog);
    let get = |k: &str| f.iter().find(|(n, _)| n == k).map(|(_, v)| *v);
    let (Some(p50), Some(p99), Some(max)) =
        (get("rtt_p50_us"), get("rtt_p99_us"), get("rtt_max_us"))
    else {
        bail!("{robot}: no timing line in the driver's output:\n{dlog}");
    };
    let answers = regex::Regex::new(r"(\d+) on time, (\d+) late")?;
    let (on_time, late) = answers
        .captures(&dlog)
        .map(|c| {
            (
                c[1].parse::<u64>().unwrap_or(0),
                c[2].parse::<u64>().unwrap_or(0),
            )
        })
        .unwrap_or((0, 0));
    let (auth_accepted, auth_rejected) = match (signed, auth_fields(&dlog)) {
        (false, _) => (0, 0),
        (true, Some((acc, rej))) if acc > 0 => (acc, rej),
        (true, _) => bail!("{robot}: the signed driver accepted no command:\n{dlog}"),
    };
    Ok(StackPass {
        rtt_p50_us: p50,
        rtt_p99_us: p99,
        rtt_max_us: max,
        rtt_samples: get("rtt_samples").unwrap_or(0),
        jitter_p50_us: get("period_jitter_p50_us").unwrap_or(-1),
        jitter_p99_us: get("period_jitter_p99_us").unwrap_or(-1),
        jitter_max_us: get("period_jitter_max_us").unwrap_or(-1),
        on_time,
        late,
        auth_accepted,
        auth_rejected,
    })
}

fn stack(a: &BenchArgs, pingpong: &Path) -> Result<()> {
    let url_c = "udpm://239.255.76.67:7721?ttl=0";
    let url_stack = "udpm://239.255.76.67:7667?ttl=0";
    let _c_pong = Reaped(
        Command::new(pingpong)
            .args(["pong", url_c, "PING", "PONG"])
            .stdin(Stdio::null())
            .spawn()
            .context("starting the C ponger")?,
    );
    std::thread::sleep(Duration::from_millis(200));
    // paced at 1 kHz like the driver, so both see the same idle time between round trips
    let mut c = CPinger::spawn(pingpong, url_c, 1000)?;
    let logs = BuildDir::new()?;
    let c_count = 1000usize;
    let robots: [(&str, &str, Option<&str>); 3] = [
        ("arm3", "pct", None),
        ("arm2", "npd_plus", None),
        ("balancer", "lqr_derived", Some("0,0.1,0.1,0")),
    ];
    let keys = stack_keys(
        &logs.0.join("auth"),
        &robots.iter().map(|r| r.0).collect::<Vec<_>>(),
    )?;
    // what signing adds to one round trip by the auth bench's arithmetic: inside the
    // driver's clock (from after the state's publish to after the command's check) are
    // the controller's verify of the state, its sign of the command and the driver's
    // verify of it (a 6-joint command's verify stands in for the state's); the state's
    // signing comes before the clock starts. Less the plain encode and decodes.
    let at = time_auth(20_000, 3)?;
    let verify_us = (median(&at.verify) - median(&at.plain_decode)) / 1000.0;
    let added_us = (median(&at.sign) - median(&at.plain_encode)) / 1000.0 + 2.0 * verify_us;
    for (k, (robot, law, q0)) in robots.into_iter().enumerate() {
        // the stack step takes minutes: say which robot it is on
        eprintln!(
            "bench: stack: {robot} ({}/{}), {} signed and unsigned passes of {} s",
            k + 1,
            robots.len(),
            a.stack_passes,
            a.stack_s
        );
        let (state_b, cmd_b, enc_b) = message_sizes(robot)?;
        warm_up(&mut c, state_b, cmd_b, "C liblcm ping-pong")?;
        // C segment, stack pass, signed stack pass, C segment, signed pass, stack pass,
        // …, C segment: each side's figure is the best (least disturbed) of its medians,
        // from the same minutes; the unsigned and signed passes alternate in order
        let mut c_segments = vec![c.ping(state_b, cmd_b, c_count)?];
        let mut passes = Vec::new();
        let mut signed = Vec::new();
        let mut bare = Vec::new();
        for round in 0..a.stack_passes {
            for k in 0..2 {
                if (round + k) % 2 == 0 {
                    passes.push(stack_pass(
                        robot, law, q0, a.stack_s, url_stack, &logs.0, None,
                    )?);
                } else {
                    let p = stack_pass(robot, law, q0, a.stack_s, url_stack, &logs.0, Some(&keys))?;
                    signed.push(p);
                }
            }
            bare.push(bare_ticker_jitter(1.0));
            c_segments.push(c.ping(state_b, cmd_b, c_count)?);
        }
        // diagnostic: the same C ping-pong with an encoder_t-sized message published
        // right after each request, as the driver does
        c.extra_bytes = enc_b;
        let c_extra = c.ping(state_b, cmd_b, c_count)?;
        c.extra_bytes = 0;
        let c_all: Vec<f64> = c_segments.iter().flatten().copied().collect();
        let c_medians: Vec<f64> = c_segments.iter().map(|v| us(v, 0.5)).collect();
        let c_best = best(&c_medians);
        let Some(bp) = passes.iter().min_by_key(|p| p.rtt_p50_us) else {
            bail!("--stack-passes must be at least 1");
        };
        let ratio = bp.rtt_p50_us as f64 / c_best;
        let pass_p50: Vec<i64> = passes.iter().map(|p| p.rtt_p50_us).collect();
        let case = format!("{robot} {law}");
        emit(&json!({
            "bench": "stack",
            "case": format!("{case} round trip driver→controller→driver"),
            "unit": "us (median, best of passes)",
            "spine": bp.rtt_p50_us,
            "baseline_name": "raw liblcm ping-pong (C), same sizes, 1 kHz",
            "baseline": r3(c_best),
            "ratio": r3(ratio),
            "goal": "ratio <= 1.15",
            "met": ratio <= 1.15,
            "spine_p99": bp.rtt_p99_us,
            "spine_max": bp.rtt_max_us,
            "baseline_p99": r3(us(&c_all, 0.99)),
            "baseline_max": r3(us(&c_all, 1.0)),
            "ratio_p99": r3(bp.rtt_p99_us as f64 / us(&c_all, 0.99)),
            "spine_p50_per_pass": pass_p50,
            "baseline_p50_per_segment": c_medians.iter().map(|x| r3(*x)).collect::<Vec<_>>(),
            "rtt_samples": bp.rtt_samples,
            "answers_on_time": bp.on_time,
            "answers_late": bp.late,
            "state_bytes": state_b,
            "command_bytes": cmd_b,
            "baseline_lost": lost(&c_all),
            "baseline_with_encoder_msg": r3(us(&c_extra, 0.5)),
            "encoder_bytes": enc_b,
        }))?;
        let Some(sp) = signed.iter().min_by_key(|p| p.rtt_p50_us) else {
            bail!("--stack-passes must be at least 1");
        };
        let s_ratio = sp.rtt_p50_us as f64 / bp.rtt_p50_us as f64;
        // signed against unsigned pass of the same round (adjacent in time): the load
        // drifts between minutes more than between neighbouring passes
        let paired: Vec<f64> = signed
            .iter()
            .zip(&passes)
            .map(|(s, u)| s.rtt_p50_us as f64 / u.rtt_p50_us as f64)
            .collect();
        let p50s = |v: &[StackPass]| v.iter().map(|p| p.rtt_p50_us).collect::<Vec<_>>();
        // the unsigned passes against each other: the noise floor of this comparison
        let spread = |v: &[StackPass]| {
            let x = p50s(v);
            match (x.iter().min(), x.iter().max()) {
                (Some(lo), Some(hi)) if *lo > 0 => json!(r3(*hi as f64 / *lo as f64)),
                _ => Value::Null,
            }
        };
        emit(&json!({
            "bench": "stack",
            "case": format!("{case} signed round trip (--keys/--policy)"),
            "unit": "us (median, best of passes)",
            "spine": sp.rtt_p50_us,
            "baseline_name": "the same stack unsigned (best of passes)",
            "baseline": bp.rtt_p50_us,
            "ratio": r3(s_ratio),
            "goal": "ratio <= 1.05",
            "met": s_ratio <= 1.05,
            "spine_p99": sp.rtt_p99_us,
            "baseline_p99": bp.rtt_p99_us,
            "spine_max": sp.rtt_max_us,
            "baseline_max": bp.rtt_max_us,
            "ratio_p99": r3(sp.rtt_p99_us as f64 / bp.rtt_p99_us as f64),
            "verify_us": r3(verify_us),
            "ratio_paired_median": r3(mid(&paired)),
            "ratio_per_round": paired.iter().map(|x| r3(*x)).collect::<Vec<_>>(),
            "auth_added_us": r3(added_us),
            "auth_share_of_rtt": r3(added_us / bp.rtt_p50_us as f64),
            "ratio_vs_c": r3(sp.rtt_p50_us as f64 / c_best),
            "spine_p50_per_pass": p50s(&signed),
            "baseline_p50_per_pass": p50s(&passes),
            "unsigned_pass_spread": spread(&passes),
            "signed_pass_spread": spread(&signed),
            "rtt_samples": sp.rtt_samples,
            "answers_on_time": sp.on_time,
            "answers_late": sp.late,
            "commands_verified": signed.iter().map(|p| p.auth_accepted).sum::<u64>(),
            "commands_rejected": signed.iter().map(|p| p.auth_rejected).sum::<u64>(),
        }))?;
        let Some(jp) = passes.iter().min_by_key(|p| p.jitter_p99_us) else {
            bail!("--stack-passes must be at least 1");
        };
        let bare_p99: Vec<f64> = bare.iter().map(|v| quantile(v, 0.99)).collect();
        let bare_best = best(&bare_p99);
        let bare_all: Vec<f64> = bare.iter().flatten().copied().collect();
        emit(&json!({
            "bench": "stack",
            "case": format!("{case} driver 1 kHz period jitter |period-1000us|"),
            "unit": "us (p99, best of passes)",
            "spine": jp.jitter_p99_us,
            "baseline_name": "bare Ticker loop, no work, no LCM",
            "baseline": r3(bare_best),
            "ratio": r3(jp.jitter_p99_us as f64 / bare_best),
            "goal": null,
            "met": null,
            "spine_p50": jp.jitter_p50_us,
            "spine_max": jp.jitter_max_us,
            "baseline_p50": r3(quantile(&bare_all, 0.5)),
            "baseline_max": r3(quantile(&bare_all, 1.0)),
            "spine_p99_per_pass": passes.iter().map(|p| p.jitter_p99_us).collect::<Vec<_>>(),
        }))?;
    }
    Ok(())
}

// ---------------------------------------------------------------- laws

use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};
use spine_controllers::arm2::{PdPlus, Saturation, Shape};
use spine_controllers::arm3::{ComputedTorque, Pct, PctAcc, PctFull, PdGravity};
use spine_controllers::balancer::BalancerLqr;
use spine_controllers::{Law, Reference, State};

fn command_sum<const N: usize>(c: &spine_controllers::Command<N>) -> f64 {
    match c {
        spine_controllers::Command::Torque(t) => t.sum(),
        spine_controllers::Command::AccelLoop { u0_nm, .. } => u0_nm.sum(),
        spine_controllers::Command::WheelAccel {
            left_mps2,
            right_mps2,
        } => left_mps2 + right_mps2,
    }
}

/// ns per `Law::step`, per repetition (the loop of controllers/benches/laws.rs).
fn time_law<const N: usize>(law: &mut dyn Law<N>, iters: usize, reps: usize) -> Vec<f64> {
    let base = SVector::<f64, N>::from_fn(|i, _| 0.3 + 0.1 * i as f64);
    let r = Reference::new(base, base * 0.5, base * 0.2);
    let mut acc = 0.0;
    for k in 0..iters / 10 {
        let x = State::new(base * (1.0 + 1e-9 * k as f64), base);
        acc += command_sum(&law.step(black_box(&x), black_box(&r), 1e-3));
    }
    let mut v = Vec::with_capacity(reps);
    for _ in 0..reps {
        let t0 = Instant::now();
        for k in 0..iters {
            let x = State::new(base * (1.0 + 1e-9 * k as f64), base);
            acc += command_sum(&law.step(black_box(&x), black_box(&r), 1e-3));
        }
        v.push(t0.elapsed().as_nanos() as f64 / iters as f64);
    }
    black_box(acc);
    v
}

/// ns per `DynLaw::step` of a law built from the robot's gains.toml, as the controller
/// process calls it (slices in, an allocated `ActuatorCommand` out), per repetition.
fn time_dyn_law(robot: &str, law: &str, iters: usize, reps: usize) -> Result<Vec<f64>> {
    let gains = spine::config::gains_file(robot, None)?;
    let mut l = spine_controllers::build_law(robot, law, &gains.text)
        .map_err(|e| anyhow!("{}: {law}: {e}", gains.origin))?;
    let n = l.joint_count();
    let base: Vec<f64> = (0..n).map(|i| 0.3 + 0.1 * i as f64).collect();
    let mut x = spine_sim::JointSample {
        names: (0..n).map(|i| format!("q{i}")).collect(),
        position: base.clone(),
        velocity: base.clone(),
        acceleration: vec![0.0; n],
        effort: vec![0.0; n],
    };
    let sp = spine_controllers::Setpoint {
        q: base.iter().map(|b| b * 1.01).collect(),
        qd: base.iter().map(|b| b * 0.5).collect(),
        qdd: base.iter().map(|b| b * 0.2).collect(),
    };
    let mut v = Vec::with_capacity(reps);
    for rep in 0..=reps {
        let t0 = Instant::now();
        for k in 0..iters {
            x.position[0] = base[0] * (1.0 + 1e-9 * k as f64);
            let c = l
                .step(black_box(&x), black_box(&sp), 1e-3)
                .map_err(|e| anyhow!("{robot} {law}: {e}"))?;
            black_box(c);
        }
        // the first pass is the warm-up
        if rep > 0 {
            v.push(t0.elapsed().as_nanos() as f64 / iters as f64);
        }
    }
    Ok(v)
}

fn law_line(
    case: &str,
    s: &[f64],
    baseline_name: &str,
    b: &[f64],
    goal: Option<f64>,
) -> Result<()> {
    let ratio = median(s) / median(b);
    emit(&json!({
        "bench": "laws",
        "case": case,
        "unit": "ns/step",
        "spine": r3(median(s)),
        "baseline_name": baseline_name,
        "baseline": r3(median(b)),
        "ratio": r3(ratio),
        "goal": goal.map(|g| format!("ratio < {g}")),
        "met": goal.map(|g| ratio < g),
        "spine_best": r3(best(s)),
        "baseline_best": r3(best(b)),
        "ratio_best": r3(best(s) / best(b)),
    }))
}

fn laws(a: &BenchArgs) -> Result<()> {
    let (it, reps) = (a.law_iters, a.reps);
    let arm = spine_sim::arm3::Arm3::paper();
    let k2 = Matrix3::from_diagonal(&Vector3::new(230.0, 150.0, 40.0));
    let k3 = Matrix3::from_diagonal(&Vector3::new(10.0, 10.0, 10.0));
    // computed torque first and last: its median over both brackets the others
    let mut ct = ComputedTorque {
        model: arm.clone(),
        kp: k2,
        kd: k3,
    };
    let mut ct_v = time_law::<3>(&mut ct, it, reps.div_ceil(2));
    let arm3: Vec<(&str, Vec<f64>)> = vec![
        (
            "arm3 pd_gravity (U1/U2)",
            time_law::<3>(
                &mut PdGravity {
                    model: arm.clone(),
                    k2,
                    k3,
                },
                it,
                reps,
            ),
        ),
        (
            "arm3 pct (eq. 28)",
            time_law::<3>(
                &mut Pct {
                    model: arm.clone(),
                    k2,
                    k3,
                },
                it,
                reps,
            ),
        ),
        (
            "arm3 pct_full (+ (dT/dy)*)",
            time_law::<3>(
                &mut PctFull {
                    model: arm.clone(),
                    k2,
                    k3,
                },
                it,
                reps,
            ),
        ),
        (
            "arm3 pct_acc (eq. 29)",
            time_law::<3>(
                &mut PctAcc {
                    model: arm.clone(),
                    k2,
                    k3,
                    k4: Vector3::new(25.0, 20.0, 10.0),
                    gravity: true,
                },
                it,
                reps,
            ),
        ),
    ];
    ct_v.extend(time_law::<3>(&mut ct, it, reps.div_ceil(2)));
    for (case, v) in &arm3 {
        // PCT's claim (seed 000): cheaper than computed torque
        let goal = case.contains("pct").then_some(1.0);
        law_line(case, v, "computed torque (arm3)", &ct_v, goal)?;
    }
    let kp = Matrix2::from_diagonal(&Vector2::new(150.0, 40.0));
    let kd = Matrix2::from_diagonal(&Vector2::new(90.0, 20.0));
    let mut arm2 = Vec::new();
    for (name, shape) in [
        ("arm2 pd_plus", Shape::Linear),
        ("arm2 npd_plus", Shape::Saturated(Saturation::default())),
        ("arm2 npd_plus_tanh", Shape::Tanh),
    ] {
        let v = time_law::<2>(
            &mut PdPlus {
                model: spine_sim::arm2::Arm2::paper(),
                kp,
                kd,
                shape,
            },
            it,
            reps,
        );
        arm2.push((name, v));
    }
    for (name, v) in &arm2[1..] {
        law_line(name, v, "arm2 pd_plus (linear)", &arm2[0].1, None)?;
    }
    let lqr = time_law::<4>(
        &mut BalancerLqr {
            k: SMatrix::<f64, 1, 6>::from_row_slice(&[1.0, 84.2, -153.5, 10.8, 2.8, -31.9]),
            heading_kp: 16.0,
            heading_kd: 8.0,
            track_width_m: 0.36,
            max_accel_mps2: f64::INFINITY,
            feedforward: false,
        },
        it,
        reps,
    );
    // the laws as the controller process runs them (gains.toml, DynLaw over slices)
    let dyn_it = it / 2;
    let ct_dyn = time_dyn_law("arm3", "ct", dyn_it, reps)?;
    let pct_dyn = time_dyn_law("arm3", "pct", dyn_it, reps)?;
    law_line(
        "arm3 pct as deployed (build_law, DynLaw)",
        &pct_dyn,
        "arm3 ct as deployed",
        &ct_dyn,
        Some(1.0),
    )?;
    for (robot, law, direct) in [
        ("arm2", "npd_plus", &arm2[1].1),
        ("balancer", "lqr_derived", &lqr),
    ] {
        let v = time_dyn_law(robot, law, dyn_it, reps)?;
        law_line(
            &format!("{robot} {law} as deployed (build_law, DynLaw)"),
            &v,
            "the same law called directly (Law<N>)",
            direct,
            None,
        )?;
    }
    let budget = vec![1e6; 1];
    law_line(
        "balancer lqr + heading PD",
        &lqr,
        "the 1 kHz period (1e6 ns)",
        &budget,
        None,
    )?;
    Ok(())
}

// ---------------------------------------------------------------- sim

/// On-CPU time of this thread, s (Linux schedstat); wall time elsewhere.
fn cpu_time_s() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// Runs `f` and returns (wall s, on-CPU s).
fn timed(f: impl FnOnce() -> Result<()>) -> Result<(f64, f64)> {
    let c0 = cpu_time_s();
    let t0 = Instant::now();
    f()?;
    let wall = t0.elapsed().as_secs_f64();
    let cpu = match (c0, cpu_time_s()) {
        (Some(a), Some(b)) => b - a,
        _ => wall,
    };
    Ok((wall, cpu))
}

fn sim(a: &BenchArgs) -> Result<()> {
    use spine_sim::plants::{Arm2Plant, Arm3Plant, BalancerPlant};
    use spine_sim::SimPlant as _;
    const DT_S: f64 = 1e-3;
    let n = (a.sim_s / DT_S) as usize;
    let err = anyhow::Error::from;
    // the loops of sim/benches/realtime.rs: 1 kHz control, `sub` RK4 substeps per period;
    // each returns the final position, to compare substep counts
    let arm3 = |sub: usize, record: bool| -> Result<Vec<f64>> {
        let mut traj = Vec::new();
        let mut p = Arm3Plant::new(spine_sim::arm3::Arm3::paper()).with_substeps(sub);
        let q0 = Vector3::new(-0.88, 1.34, 0.33);
        p.set_state(&q0, &Vector3::zeros()).map_err(err)?;
        let g0 = p.model.gravity_trig(&spine_sim::arm3::Arm3Trig::new(&q0));
        let kp = Vector3::new(230.0, 150.0, 40.0);
        let kd = Vector3::new(10.0, 10.0, 10.0);
        for k in 0..n {
            let t = k as f64 * DT_S;
            let qs = q0 + Vector3::new(0.1, -0.1, 0.05) * t.sin();
            let tau = g0 - kp.component_mul(&(p.q() - qs)) - kd.component_mul(&p.qd());
            p.step_torque(&tau, DT_S).map_err(err)?;
            if record {
                traj.extend(p.q().iter());
            }
        }
        if !record {
            traj.extend(black_box(p.q()).iter());
        }
        Ok(traj)
    };
    let arm2 = |sub: usize, record: bool| -> Result<Vec<f64>> {
        let mut traj = Vec::new();
        let mut p = Arm2Plant::new(spine_sim::arm2::Arm2::paper()).with_substeps(sub);
        p.set_state(&Vector2::new(1.0, 0.5), &Vector2::new(-1.0, 1.0))
            .map_err(err)?;
        for k in 0..n {
            let t = k as f64 * DT_S;
            let qd = Vector2::new(1.5 * (2.0 * t).sin(), (3.0 * t).sin());
            let e = p.q() - qd;
            let tau = Vector2::new(
                -150.0 * e[0] - 90.0 * p.qd()[0],
                -40.0 * e[1] - 20.0 * p.qd()[1],
            );
            p.step_torque(&tau, DT_S).map_err(err)?;
            if record {
                traj.extend(p.q().iter());
            }
        }
        if !record {
            traj.extend(black_box(p.q()).iter());
        }
        Ok(traj)
    };
    let balancer = |sub: usize, record: bool| -> Result<Vec<f64>> {
        let mut traj = Vec::new();
        let mut p = BalancerPlant::new(spine_sim::balancer::Balancer::paper()).with_substeps(sub);
        for k in 0..n {
            if k % 500 == 0 {
                p.reset(&[0.0; 4], &[0.0; 4]).map_err(err)?;
            }
            let u = 0.5 * (k as f64 * DT_S * 7.0).sin();
            p.step_wheel_accel([u + 0.01, u - 0.01], DT_S)
                .map_err(err)?;
            if record {
                traj.extend(p.z().iter());
            }
        }
        if !record {
            traj.extend(black_box(p.z()).iter());
        }
        Ok(traj)
    };
    timed(|| arm3(4, false).map(drop))?; // warm-up
    type Case<'a> = (
        &'a str,
        &'a dyn Fn(usize, bool) -> Result<Vec<f64>>,
        Option<f64>,
        usize,
    );
    let d = spine_sim::plants::DEFAULT_SUBSTEPS;
    let cases: [Case; 7] = [
        ("arm2 torque + Karnopp friction", &arm2, Some(20_000.0), d),
        ("arm3 torque", &arm3, Some(5_000.0), d),
        ("balancer wheel acceleration", &balancer, None, d),
        // what fewer substeps would buy, and what they cost in accuracy
        ("arm2 torque + Karnopp friction", &arm2, Some(20_000.0), 2),
        ("arm2 torque + Karnopp friction", &arm2, Some(20_000.0), 1),
        ("arm3 torque", &arm3, Some(5_000.0), 2),
        ("arm3 torque", &arm3, Some(5_000.0), 1),
    ];
    for (case, f, goal, sub) in cases {
        let mut wall = Vec::new();
        let mut cpu = Vec::new();
        for _ in 0..a.reps {
            let (w, c) = timed(|| f(sub, false).map(drop))?;
            wall.push(a.sim_s / w);
            cpu.push(a.sim_s / c);
        }
        // accuracy: the largest deviation over the whole run from the same run with 16
        // substeps (the reference solution)
        let q_run = f(sub, true)?;
        let q_ref = f(16, true)?;
        let q_err = q_run
            .iter()
            .zip(&q_ref)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        // best-of-N wall clock: the least-disturbed run on a shared machine (higher is
        // better). On-CPU time is only a cross-check: this kernel's schedstat advances in
        // whole 4 ms scheduler ticks, too coarse for runs of tens of ms.
        let rtf = sorted(&wall).last().copied().unwrap_or(f64::NAN);
        let base = goal.unwrap_or(1.0);
        emit(&json!({
            "bench": "sim",
            "case": format!("{case}, 1 kHz, {sub} RK4 substeps"),
            "unit": "x real time (wall, best of N)",
            "spine": rtf.round(),
            "baseline_name": if goal.is_some() { "goal" } else { "real time" },
            "baseline": base,
            "ratio": r3(rtf / base),
            "goal": goal.map(|g| format!(">= {g}x")),
            "met": goal.map(|g| rtf >= g),
            "wall_median": median(&wall).round(),
            "cpu_median": median(&cpu).round(),
            "ns_per_step": r3(1e9 * DT_S / rtf),
            "max_state_err_vs_16_substeps": r3(q_err),
            "substeps": sub,
            "reps": a.reps,
            "sim_s_per_rep": a.sim_s,
        }))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_quantiles_skip_lost_samples() {
        let v = [5.0, 1.0, f64::NAN, 3.0, 2.0, 4.0];
        assert_eq!(median(&v), 3.0);
        assert_eq!(quantile(&v, 0.99), 5.0);
        assert_eq!(best(&v), 1.0);
        assert!(median(&[]).is_nan());
        assert_eq!(mid(&[4.0, 1.0, f64::NAN]), 2.5);
        assert_eq!(mid(&[3.0, 1.0, 2.0]), 2.0);
        assert!(mid(&[]).is_nan());
        assert_eq!(lost(&v), 1);
    }

    #[test]
    fn fnv1a_matches_the_reference_vectors() {
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
    }

    #[test]
    fn reads_the_drivers_final_timing_line() {
        let log = "driver-sim-arm2: stopped after 5000 states; 4990 on time, 10 late\n\
                   driver-sim-arm2: timing rtt_samples=4990 rtt_p50_us=112 rtt_p99_us=230 \
                   rtt_max_us=900 period_jitter_p99_us=7 junk\n";
        let f = timing_fields(log);
        let get = |k: &str| f.iter().find(|(n, _)| n == k).map(|(_, v)| *v);
        assert_eq!(get("rtt_p50_us"), Some(112));
        assert_eq!(get("rtt_max_us"), Some(900));
        assert_eq!(get("period_jitter_p99_us"), Some(7));
        assert_eq!(get("junk"), None);
        assert!(timing_fields("no such line").is_empty());
    }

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
    fn auth_bench_signs_and_verifies_every_message() {
        let t = time_auth(50, 2).expect("the bench's own commands verify");
        // one warm-up round plus two timed ones, each signing 2 x 50 messages
        assert_eq!(t.accepted, 300);
        assert_eq!(t.sign.len(), 2);
        assert!(t.sign_verify.iter().all(|x| x.is_finite() && *x > 0.0));
        assert_eq!(t.payload_bytes, 154);
        assert!(t.envelope_bytes > t.payload_bytes + spine::auth::MAC_LEN);
    }

    #[test]
    fn stack_policy_allows_only_driver_states_controller_commands_and_brain_setpoints() {
        use spine::auth::{Policy, Principal};
        let p = Policy::from_toml_str(&stack_policy(&["arm3", "balancer"]), "test")
            .expect("the generated policy parses");
        let ok = |role: &str, ch: &str| p.allows(Principal::Role(role), ch);
        assert!(ok("controller", "ARM3/MOTOR_COMMAND"));
        assert!(ok("controller", "BALANCER/MOTOR_COMMAND"));
        assert!(ok("brain", "ARM3/SETPOINT"));
        assert!(ok("driver", "ARM3/JOINT_STATE"));
        assert!(!ok("driver", "ARM3/MOTOR_COMMAND"));
        assert!(!ok("controller", "ARM3/JOINT_STATE"));
        assert!(!ok("controller", "ARM3/SETPOINT"));
        assert!(!ok("brain", "BALANCER/MOTOR_COMMAND"));
        assert!(!ok("controller", "ARM2/MOTOR_COMMAND"));
        assert!(!ok("operator", "ARM3/ESTOP"));
    }

    #[test]
    fn reads_the_drivers_auth_line() {
        let log = "driver-sim-arm3: stopped after 5000 states\n\
                   driver-sim-arm3: auth: 4990 commands accepted, 3 rejected (bad_mac=3)\n\
                   driver-sim-arm3: timing rtt_p50_us=99\n";
        assert_eq!(auth_fields(log), Some((4990, 3)));
        assert_eq!(auth_fields("driver: commands are unauthenticated"), None);
    }

    #[test]
    fn codec_values_are_the_c_drivers() {
        // the first bytes after the fingerprint: utime, seq as in bench/codec.c
        let mut b = Vec::new();
        fill_motor_command(3).encode_into(&mut b).expect("encodes");
        assert_eq!(&b[8..16], &1_700_000_000_000_000i64.to_be_bytes());
        assert_eq!(&b[16..24], &42i64.to_be_bytes());
        assert_eq!(b.len(), fill_motor_command(3).encoded_size());
    }
}
