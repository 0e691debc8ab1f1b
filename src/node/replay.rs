//! `spine replay`: plays an lcm-logger-format log back onto the bus (timed, filtered,
//! remapped, looped), or — with `--offline` — feeds a log's joint states and setpoints
//! through a control law in-process and diffs the result against the logged commands.
//!
//! Offline replay lives in [`super::offline`]; this module plays logs onto the bus and
//! dispatches.
//!
//! Signed stacks log `spine.signed_t` envelopes on `<ROBOT>/JOINT_STATE`,
//! `<ROBOT>/MOTOR_COMMAND` and `<ROBOT>/SETPOINT`; offline replay reads their payloads
//! without verifying them. Timed replay publishes the logged bytes unchanged, so
//! a verifying receiver rejects them as stale or replayed (by design, SECURITY.md);
//! `--resign` (with `--keys`) re-signs each message with fresh stamps instead, as the role
//! its channel belongs to, so a log can be replayed into a controller that checks keys.

use std::collections::{BTreeSet, HashMap};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;

use super::secure::AuthOptions;
use super::{shutdown_flag, stopping, CommonOptions};
use crate::auth::payload_of;
use crate::eventlog::LogReader;
use crate::msg::{joint_state_t, motor_command_t, setpoint_t, Message};
use crate::selection::{open_log, Selection};

pub use super::offline::EXIT_DIVERGED;

/// `spine replay`: which log, which part of it, and timed playback or offline re-run.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// The log file (lcm-logger format).
    pub log: PathBuf,
    /// Playback speed multiplier (0.001 to 1000000); 0 = as fast as possible.
    pub speed: f64,
    /// Play only channels matching this regex (matched against the whole name).
    pub channels: String,
    /// Play the channels that do NOT match --channels.
    pub invert: bool,
    /// Publish channel FROM as TO (exact names; repeatable).
    pub remap: Vec<String>,
    /// Start this many seconds after the log's first event.
    pub start_s: Option<f64>,
    /// Stop this many seconds after the log's first event.
    pub end_s: Option<f64>,
    /// Play the selection again and again (until SIGINT/SIGTERM or --duration-s).
    pub looped: bool,
    /// Do not publish: step a law in-process on the logged states and setpoints and diff
    /// its commands against the logged ones.
    pub offline: bool,
    /// Offline: the law (a table of the gains file).
    pub law: Option<String>,
    /// Offline: the robot (arm3, arm2, balancer).
    pub robot: Option<String>,
    /// Offline: a URDF robot and its generic law instead.
    pub urdf: Option<crate::urdf_robot::UrdfSpec>,
    /// Offline: the safety file whose windows bound the states the controller answered,
    /// as `spine controller --safety` (default `config/robots/<robot>/safety.toml`).
    pub safety: Option<PathBuf>,
    /// Offline: gains file (default `config/robots/<robot>/gains.toml`).
    pub gains: Option<PathBuf>,
    /// Offline: largest absolute command difference still counted as reproduced (≥ 0).
    pub tolerance: f64,
    /// Timed replay: re-sign every message on a protected channel (JOINT_STATE as role
    /// driver, SETPOINT as brain, MOTOR_COMMAND as controller, ESTOP as operator) with
    /// fresh stamps, using the --keys given. Test benches only: whoever holds these keys
    /// can command the robot.
    pub resign: bool,
    /// Keys and policy.
    pub auth: AuthOptions,
    /// Bus, prefix, source id, run length and heartbeat.
    pub common: CommonOptions,
}

/// Re-signs logged messages for `--resign`: one signer per (role, source id), each
/// message signed under the source id it carries (as receivers check).
struct Resigner {
    ring: crate::auth::KeyRing,
    signers: HashMap<(&'static str, i64), crate::auth::Signer>,
}

impl Resigner {
    /// The role whose key signs messages on `channel` (None: played as logged).
    fn role_of(channel: &str) -> Option<&'static str> {
        let suffix = channel.split_once('/').map_or(channel, |(_, s)| s);
        match suffix {
            "JOINT_STATE" => Some("driver"),
            "SETPOINT" => Some("brain"),
            "MOTOR_COMMAND" => Some("controller"),
            "ESTOP" => Some("operator"),
            _ => None,
        }
    }

    /// The source id inside a spine message (`utime, seq, source_id` lead every protected
    /// type), or None for another type.
    fn source_of(payload: &[u8]) -> Option<i64> {
        use crate::msg::estop_t;
        let fp = u64::from_be_bytes(payload.get(..8)?.try_into().ok()?);
        let known = [
            joint_state_t::FINGERPRINT,
            setpoint_t::FINGERPRINT,
            motor_command_t::FINGERPRINT,
            estop_t::FINGERPRINT,
        ];
        if !known.contains(&fp) {
            return None;
        }
        Some(i64::from_be_bytes(payload.get(24..32)?.try_into().ok()?))
    }

    /// The bytes to publish on `channel` for a logged message.
    fn resign(&mut self, channel: &str, data: &[u8]) -> anyhow::Result<Option<Vec<u8>>> {
        let Some(role) = Resigner::role_of(channel) else {
            return Ok(None);
        };
        let payload = payload_of(data);
        let Some(source) = Resigner::source_of(&payload) else {
            return Ok(None);
        };
        let signer = match self.signers.entry((role, source)) {
            std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::hash_map::Entry::Vacant(v) => v.insert(
                crate::auth::Signer::new(self.ring.clone(), role, source)
                    .map_err(|e| anyhow::anyhow!("--resign: {channel} needs a {role} key: {e}"))?,
            ),
        };
        let env = signer
            .sign(channel, crate::timing::now_utime(), &payload)
            .map_err(|e| anyhow::anyhow!("--resign: signing for {channel}: {e}"))?;
        Ok(Some(env.encode()?))
    }
}

fn report_damage<R: Read>(path: &Path, r: &LogReader<R>) {
    for d in r.damage() {
        eprintln!("spine replay: {}: {d}", path.display());
    }
}

/// Timed replay onto the bus.
fn run_live(args: &ReplayOptions) -> anyhow::Result<()> {
    if !(args.speed.is_finite() && args.speed >= 0.0) {
        anyhow::bail!("--speed must be a non-negative number, got {}", args.speed);
    }
    let sel = Selection::new(
        &args.channels,
        args.invert,
        &args.remap,
        args.start_s,
        args.end_s,
    )?;
    let mut resigner = match (args.resign, args.auth.enabled()) {
        (false, _) => None,
        (true, false) => anyhow::bail!("--resign needs --keys with the keys to sign with"),
        (true, true) => Some(Resigner {
            ring: crate::auth::KeyRing::load(&args.auth.keys)?,
            signers: HashMap::new(),
        }),
    };
    // a log that cannot be read is said before the bus is opened
    drop(open_log(&args.log)?);
    let stop = shutdown_flag()?;
    let lcm = args.common.open_lcm()?;
    let publisher = lcm.publisher();
    let started = Instant::now();
    let deadline = args.common.duration_s.map(Duration::from_secs_f64);
    let done = |stop: &std::sync::atomic::AtomicBool| {
        stopping(stop) || deadline.is_some_and(|d| started.elapsed() >= d)
    };
    let mut total_published: u64 = 0;
    let mut publish_errors: u64 = 0;
    let mut pass = 0u64;
    loop {
        pass += 1;
        let mut r = open_log(&args.log)?;
        let mut first_utime: Option<i64> = None;
        // wall-clock anchor: (instant, log time) of the first published event of this pass
        let mut anchor: Option<(Instant, i64)> = None;
        let mut published: u64 = 0;
        let mut last_progress = Instant::now();
        let mut last_rel_us = 0i64;
        // the channels of the log, and whether any is selected (for the error if none is)
        let mut seen = BTreeSet::new();
        let (mut any_selected, mut cut) = (false, false);
        while let Some(ev) = r.next_event().context("reading the log")? {
            if done(&stop) {
                break;
            }
            if pass == 1 && !seen.contains(&ev.channel) {
                seen.insert(ev.channel.clone());
            }
            let selected = sel.channel_selected(&ev.channel);
            any_selected |= selected;
            let first = *first_utime.get_or_insert(ev.utime);
            let rel_us = ev.utime - first;
            if sel.past_end(rel_us) {
                cut = true;
                break;
            }
            if !sel.in_window(rel_us) || !selected {
                continue;
            }
            if args.speed > 0.0 {
                let (t_wall, t_log) = *anchor.get_or_insert((Instant::now(), ev.utime));
                let due_s = (ev.utime - t_log).max(0) as f64 * 1e-6 / args.speed;
                let due = t_wall + Duration::from_secs_f64(due_s);
                loop {
                    let now = Instant::now();
                    if now >= due || done(&stop) {
                        break;
                    }
                    std::thread::sleep((due - now).min(Duration::from_millis(50)));
                }
            }
            let out = sel.name(&ev.channel);
            let resigned = match resigner.as_mut() {
                Some(r) => r.resign(out, &ev.data)?,
                None => None,
            };
            if publisher
                .publish_raw(out, resigned.as_deref().unwrap_or(&ev.data))
                .is_err()
            {
                publish_errors += 1;
            }
            published += 1;
            last_rel_us = rel_us;
            if last_progress.elapsed() >= Duration::from_secs(1) {
                last_progress = Instant::now();
                eprintln!(
                    "spine replay: pass {pass}: t = {:.3} s of the log, {published} events published",
                    rel_us as f64 * 1e-6
                );
            }
        }
        report_damage(&args.log, &r);
        if pass == 1 && !any_selected && !cut && !seen.is_empty() && !done(&stop) {
            return Err(sel.none_selected(&args.log, &seen));
        }
        total_published += published;
        eprintln!(
            "spine replay: pass {pass} done: {published} events published up to t = {:.3} s, {publish_errors} publish errors",
            last_rel_us as f64 * 1e-6
        );
        if !args.looped || done(&stop) {
            break;
        }
        if published == 0 {
            anyhow::bail!("--loop: nothing in the log matches the selection");
        }
    }
    eprintln!("spine replay: {total_published} events published in {pass} pass(es)");
    Ok(())
}

/// `spine replay`. Returns the process exit code (0, or [`EXIT_DIVERGED`] offline).
pub fn run(args: &ReplayOptions) -> anyhow::Result<i32> {
    if args.offline {
        let law = args
            .law
            .as_deref()
            .ok_or_else(|| anyhow::anyhow!("--offline needs --law"))?;
        if let Some(spec) = &args.urdf {
            let robot = spec.load()?;
            return super::offline::run_urdf(
                &args.log,
                &robot,
                law,
                args.gains.as_deref(),
                &args.common.channels(&robot.id),
                args.tolerance,
            );
        }
        let robot = args
            .robot
            .as_deref()
            .ok_or_else(|| anyhow::anyhow!("--offline needs --robot or --urdf"))?;
        super::offline::run(
            &args.log,
            robot,
            law,
            args.gains.as_deref(),
            args.safety.as_deref(),
            &args.common.channels(robot),
            args.tolerance,
        )
    } else {
        if args.law.is_some() || args.gains.is_some() {
            anyhow::bail!("--law/--gains only apply with --offline");
        }
        run_live(args).map(|()| 0)
    }
}
