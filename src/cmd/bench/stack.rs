//! `spine bench stack`: each robot's driver → controller → driver round trip and the
//! driver's 1 kHz period jitter, with `spine controller`, `spine brain` and `spine driver
//! sim` as separate processes, against the C ping-pong with the same message sizes
//! paced at 1 kHz and a bare `Ticker` loop; and the same stack with signed channels
//! (keys from `spine keys generate`, a policy) against the unsigned one. Owns the stack
//! passes, the reading of the driver's final lines and the signed passes' keys.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use serde_json::{json, Value};
use spine::msg::{joint_state_t, motor_command_t, Message};
use spine_bench_harness::{best, lost, median, median_mean, quantile, ratios, rotation};

use super::auth::time_auth;
use super::transport::{us, warm_up, CPinger, Pinger};
use super::{emit, r3, root, run_checked, BenchArgs, BuildDir, Reaped};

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
pub(super) struct StackPass {
    rtt_p50_us: i64,
    rtt_p99_us: i64,
    rtt_max_us: i64,
    rtt_samples: i64,
    jitter_p50_us: i64,
    jitter_p99_us: i64,
    jitter_max_us: i64,
    on_time: u64,
    pub(super) late: u64,
    /// Signed passes: commands the driver's verifier accepted and rejected.
    auth_accepted: u64,
    auth_rejected: u64,
    /// The controller's mean time per answer, ns: decoding (verifying) the state, the
    /// law's step, encoding (signing) and publishing the command (-1: not reported).
    ctl_decode_ns: i64,
    ctl_step_ns: i64,
    ctl_publish_ns: i64,
    /// The controller's medians of the same, ns.
    ctl_p50_ns: [i64; 3],
}

/// Key files and policy of a signed stack pass, in a scratch folder.
pub(super) struct StackKeys {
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
pub(super) fn stack_pass(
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
    // wait out their safety margin; the controller by SIGINT, so that it prints its
    // timing line (Reaped kills by pid and reaps what is left)
    let mut ctl = ctl;
    spine::node::procs::stop_child(&mut ctl.0, Duration::from_secs(2));
    drop(ctl);
    drop(brain);
    let dlog = std::fs::read_to_string(logs.join("driver.log")).unwrap_or_default();
    let clog = std::fs::read_to_string(logs.join("controller.log")).unwrap_or_default();
    let cf = timing_fields(&clog);
    let ctl = |k: &str| cf.iter().find(|(n, _)| n == k).map_or(-1, |(_, v)| *v);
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
        ctl_decode_ns: ctl("decode_ns_mean"),
        ctl_step_ns: ctl("step_ns_mean"),
        ctl_publish_ns: ctl("publish_ns_mean"),
        ctl_p50_ns: [
            ctl("decode_ns_p50"),
            ctl("step_ns_p50"),
            ctl("publish_ns_p50"),
        ],
    })
}

/// One robot of the stack benchmark: its name, its controller's law and the driver's
/// `--q0`.
type Robot<'a> = (&'a str, &'a str, Option<&'a str>);

/// What signing adds to one round trip by the auth bench's arithmetic, µs.
struct AuthCost {
    /// One verify, less the plain decode.
    verify_us: f64,
    /// One sign (less the plain encode) and two verifies.
    added_us: f64,
}

/// What one robot's passes measured.
struct Runs {
    /// Bytes of its joint_state_t, motor_command_t and encoder_t.
    sizes: (usize, usize, usize),
    /// The C ping-pong's round trips (ns) of each segment, in order.
    c_segments: Vec<Vec<f64>>,
    /// The diagnostic C segment with an encoder_t-sized message after each request.
    c_extra: Vec<f64>,
    /// The unsigned and the signed stack passes, in order.
    passes: Vec<StackPass>,
    signed: Vec<StackPass>,
    /// |period − 1000 µs| of a bare `Ticker` per round, µs.
    bare: Vec<Vec<f64>>,
}

impl Runs {
    /// Each C segment's median, µs.
    fn c_medians(&self) -> Vec<f64> {
        self.c_segments.iter().map(|v| us(v, 0.5)).collect()
    }

    /// The C baseline: the best (least disturbed) segment median, µs.
    fn c_best(&self) -> f64 {
        best(&self.c_medians())
    }

    /// All the C round trips, ns.
    fn c_all(&self) -> Vec<f64> {
        self.c_segments.iter().flatten().copied().collect()
    }

    /// The unsigned pass with the lowest median round trip.
    fn best_unsigned(&self) -> Result<&StackPass> {
        match self.passes.iter().min_by_key(|p| p.rtt_p50_us) {
            Some(p) => Ok(p),
            None => bail!("--stack-passes must be at least 1"),
        }
    }
}

pub(super) fn run(a: &BenchArgs, pingpong: &Path) -> Result<()> {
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
    let robots: [Robot; 3] = [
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
    let cost = AuthCost {
        verify_us,
        added_us: (median(&at.sign) - median(&at.plain_encode)) / 1000.0 + 2.0 * verify_us,
    };
    for (k, robot) in robots.into_iter().enumerate() {
        // the stack step takes minutes: say which robot it is on
        eprintln!(
            "bench: stack: {} ({}/{}), {} signed and unsigned passes of {} s",
            robot.0,
            k + 1,
            robots.len(),
            a.stack_passes,
            a.stack_s
        );
        let runs = measure(a, &mut c, robot, url_stack, &logs.0, &keys)?;
        let case = format!("{} {}", robot.0, robot.1);
        round_trip_line(&case, &runs)?;
        signed_line(&case, &runs, &cost)?;
        jitter_line(&case, &runs)?;
    }
    Ok(())
}

/// C segment, stack pass, signed stack pass, C segment, signed pass, stack pass, …, C
/// segment: each side's figure is the best (least disturbed) of its medians, from the
/// same minutes; the unsigned and signed passes alternate in order.
fn measure(
    a: &BenchArgs,
    c: &mut CPinger,
    (robot, law, q0): Robot,
    url: &str,
    logs: &Path,
    keys: &StackKeys,
) -> Result<Runs> {
    const C_COUNT: usize = 1000;
    let (state_b, cmd_b, enc_b) = message_sizes(robot)?;
    warm_up(c, state_b, cmd_b, "C liblcm ping-pong")?;
    let mut r = Runs {
        sizes: (state_b, cmd_b, enc_b),
        c_segments: vec![c.ping(state_b, cmd_b, C_COUNT)?],
        c_extra: Vec::new(),
        passes: Vec::new(),
        signed: Vec::new(),
        bare: Vec::new(),
    };
    for round in 0..a.stack_passes {
        for side in rotation(round, 2) {
            if side == 0 {
                r.passes
                    .push(stack_pass(robot, law, q0, a.stack_s, url, logs, None)?);
            } else {
                r.signed.push(stack_pass(
                    robot,
                    law,
                    q0,
                    a.stack_s,
                    url,
                    logs,
                    Some(keys),
                )?);
            }
        }
        r.bare.push(bare_ticker_jitter(1.0));
        r.c_segments.push(c.ping(state_b, cmd_b, C_COUNT)?);
    }
    // diagnostic: the same C ping-pong with an encoder_t-sized message published right
    // after each request, as the driver does
    c.extra_bytes = enc_b;
    r.c_extra = c.ping(state_b, cmd_b, C_COUNT)?;
    c.extra_bytes = 0;
    Ok(r)
}

/// The unsigned stack's round trip against the C ping-pong.
fn round_trip_line(case: &str, r: &Runs) -> Result<()> {
    let (state_b, cmd_b, enc_b) = r.sizes;
    let c_all = r.c_all();
    let c_best = r.c_best();
    let bp = r.best_unsigned()?;
    let ratio = bp.rtt_p50_us as f64 / c_best;
    let pass_p50: Vec<i64> = r.passes.iter().map(|p| p.rtt_p50_us).collect();
    emit(&json!({
        "bench": "stack",
        "case": format!("{case} round trip driver→controller→driver"),
        "unit": "us (median, best of passes)",
        "spine": bp.rtt_p50_us,
        "baseline_name": "raw liblcm ping-pong (C), same sizes, 1 kHz",
        "baseline": r3(c_best),
        "ratio": r3(ratio),
        "goal": "ratio <= 1.05, p99 <= the C p99",
        "met": ratio <= 1.05 && bp.rtt_p99_us as f64 <= us(&c_all, 0.99),
        "controller_decode_ns": bp.ctl_decode_ns,
        "controller_step_ns": bp.ctl_step_ns,
        "controller_publish_ns": bp.ctl_publish_ns,
        "controller_decode_ns_p50": bp.ctl_p50_ns[0],
        "controller_step_ns_p50": bp.ctl_p50_ns[1],
        "controller_publish_ns_p50": bp.ctl_p50_ns[2],
        "spine_p99": bp.rtt_p99_us,
        "spine_max": bp.rtt_max_us,
        "baseline_p99": r3(us(&c_all, 0.99)),
        "baseline_max": r3(us(&c_all, 1.0)),
        "ratio_p99": r3(bp.rtt_p99_us as f64 / us(&c_all, 0.99)),
        "spine_p50_per_pass": pass_p50,
        "baseline_p50_per_segment": r.c_medians().iter().map(|x| r3(*x)).collect::<Vec<_>>(),
        "rtt_samples": bp.rtt_samples,
        "answers_on_time": bp.on_time,
        "answers_late": bp.late,
        "state_bytes": state_b,
        "command_bytes": cmd_b,
        "baseline_lost": lost(&c_all),
        "baseline_with_encoder_msg": r3(us(&r.c_extra, 0.5)),
        "encoder_bytes": enc_b,
    }))
}

/// The signed stack's round trip against the unsigned one.
fn signed_line(case: &str, r: &Runs, cost: &AuthCost) -> Result<()> {
    let bp = r.best_unsigned()?;
    let Some(sp) = r.signed.iter().min_by_key(|p| p.rtt_p50_us) else {
        bail!("--stack-passes must be at least 1");
    };
    let s_ratio = sp.rtt_p50_us as f64 / bp.rtt_p50_us as f64;
    let p50s = |v: &[StackPass]| v.iter().map(|p| p.rtt_p50_us).collect::<Vec<_>>();
    let p50s_f = |v: &[StackPass]| v.iter().map(|p| p.rtt_p50_us as f64).collect::<Vec<_>>();
    // signed against unsigned pass of the same round (adjacent in time): the load drifts
    // between minutes more than between neighbouring passes
    let paired = ratios(&p50s_f(&r.signed), &p50s_f(&r.passes));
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
        "verify_us": r3(cost.verify_us),
        // the controller's medians, signed pass and unsigned pass: verify+decode, step,
        // sign+publish
        "controller_decode_ns_p50": sp.ctl_p50_ns[0],
        "controller_step_ns_p50": sp.ctl_p50_ns[1],
        "controller_publish_ns_p50": sp.ctl_p50_ns[2],
        "unsigned_controller_p50_ns": bp.ctl_p50_ns,
        "ratio_paired_median": r3(median_mean(&paired)),
        "ratio_per_round": paired.iter().map(|x| r3(*x)).collect::<Vec<_>>(),
        "auth_added_us": r3(cost.added_us),
        "auth_share_of_rtt": r3(cost.added_us / bp.rtt_p50_us as f64),
        "ratio_vs_c": r3(sp.rtt_p50_us as f64 / r.c_best()),
        "spine_p50_per_pass": p50s(&r.signed),
        "baseline_p50_per_pass": p50s(&r.passes),
        "unsigned_pass_spread": spread(&r.passes),
        "signed_pass_spread": spread(&r.signed),
        "rtt_samples": sp.rtt_samples,
        "answers_on_time": sp.on_time,
        "answers_late": sp.late,
        "commands_verified": r.signed.iter().map(|p| p.auth_accepted).sum::<u64>(),
        "commands_rejected": r.signed.iter().map(|p| p.auth_rejected).sum::<u64>(),
    }))
}

/// The driver's period jitter against a bare `Ticker` loop.
fn jitter_line(case: &str, r: &Runs) -> Result<()> {
    let Some(jp) = r.passes.iter().min_by_key(|p| p.jitter_p99_us) else {
        bail!("--stack-passes must be at least 1");
    };
    let bare_p99: Vec<f64> = r.bare.iter().map(|v| quantile(v, 0.99)).collect();
    let bare_best = best(&bare_p99);
    let bare_all: Vec<f64> = r.bare.iter().flatten().copied().collect();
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
        "spine_p99_per_pass": r.passes.iter().map(|p| p.jitter_p99_us).collect::<Vec<_>>(),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
