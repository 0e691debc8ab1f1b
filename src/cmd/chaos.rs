//! `spine chaos`: fault injection for testing a stack's failure handling. It publishes
//! malformed traffic (garbage bytes, wrong fingerprints, truncated bodies, huge declared
//! lengths), or acts as a faulty controller (NaN/Inf/out-of-range commands, a stray
//! source, duplicated, reordered or time-warped commands), optionally signed with a
//! given key and role (a wrong key, another role's key), or re-publishes what others
//! send (a live replay attack on signed channels). Only for test benches: run it inside
//! a private network namespace.

use std::time::{Duration, Instant};

use anyhow::Context;
use spine::auth::signed_t;
use spine::cli_values::{self, Real, Whole};
use spine::msg::{joint_state_t, motor_command_t, setpoint_t, Message};
use spine::node::secure::{self, AuthOptions};
use spine::node::{shutdown_flag, stopping, CommonOptions};
use spine::timing::{now_utime, Ticker};

use super::roles::{AuthArgs, CommonArgs};

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples (inside a test namespace):\n  \
    spine chaos garbage --robot balancer --rate-hz 10000 --duration-s 10\n  \
    spine chaos command --robot arm3 --values nan,0,0 --duration-s 2\n  \
    spine chaos command --robot arm3 --values 0,0,0 --duplicate --reorder --clock-jump-s -5\n  \
    spine chaos command --robot arm3 --values 1,1,1 --keys brain.key --sign-as brain --source-id 1001\n  \
    spine chaos replay --robot balancer --channel MOTOR_COMMAND --delay-ms 5")]
pub(crate) struct ChaosArgs {
    #[command(subcommand)]
    pub(crate) mode: ChaosMode,
}

#[derive(clap::Subcommand, Debug, Clone)]
pub(crate) enum ChaosMode {
    /// Malformed messages on every channel of the robot.
    Garbage(GarbageArgs),
    /// A faulty controller answering every joint state with fixed values.
    Command(CommandArgs),
    /// A faulty planner: setpoints with the given values (NaN allowed).
    Setpoint(SetpointArgs),
    /// Re-publish every message seen on the robot's channels after a delay (replay attack).
    Replay(ReplayArgs),
    /// A fake driver: re-publishes each joint state one seq ahead with the positions
    /// moved, to steer a controller that trusts unsigned states.
    State(StateArgs),
    /// Raw malformed UDP datagrams to the LCM group (a datagram-level fuzzer).
    Datagrams(super::chaos_datagrams::DatagramsArgs),
}

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples (inside a test namespace):\n  \
    spine chaos state --robot arm3 --offset-rad 0.2 --duration-s 3\n  \
    spine chaos state --robot arm3 --keep-source --offset-rad -0.1\n  \
    spine chaos state --robot arm3 --keys driver.key --sign-as driver --source-id 4001")]
pub(crate) struct StateArgs {
    /// Which robot: names the channels (<ROBOT>/JOINT_STATE, …) unless --prefix is given.
    #[arg(long)]
    pub(crate) robot: String,
    /// Added to every joint position, rad (or m); finite, at most 10⁶ in magnitude.
    #[arg(
        long,
        default_value_t = 0.2,
        allow_hyphen_values = true,
        value_name = "RAD",
        value_parser = cli_values::JOINT_VALUE.parser()
    )]
    pub(crate) offset_rad: f64,
    /// Keep the real driver's source id in the fake states (default: this process's).
    #[arg(long)]
    pub(crate) keep_source: bool,
    /// With --keys: sign with a key of this role.
    #[arg(long, default_value = "driver", value_name = "ROLE")]
    pub(crate) sign_as: String,
    #[command(flatten)]
    pub(crate) auth: AuthArgs,
    #[command(flatten)]
    pub(crate) common: CommonArgs,
}

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples (inside a test namespace):\n  \
    spine chaos replay --robot balancer --channel MOTOR_COMMAND --delay-ms 5\n  \
    spine chaos replay --robot arm3 --channel MOTOR_COMMAND,SETPOINT --delay-ms 50 --duration-s 3")]
pub(crate) struct ReplayArgs {
    /// Which robot: names the channels (<ROBOT>/JOINT_STATE, …) unless --prefix is given.
    #[arg(long)]
    pub(crate) robot: String,
    /// Channel suffixes to capture and re-publish (repeatable or comma-separated).
    #[arg(
        long = "channel",
        value_delimiter = ',',
        default_value = "MOTOR_COMMAND"
    )]
    pub(crate) channels: Vec<String>,
    /// Delay before re-publishing each message, ms (0 to 60000).
    #[arg(
        long,
        default_value_t = 5,
        value_name = "MS",
        value_parser = Whole::<u64>::new(0, 60_000, "ms").parser()
    )]
    pub(crate) delay_ms: u64,
    #[command(flatten)]
    pub(crate) common: CommonArgs,
}

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples (inside a test namespace):\n  \
    spine chaos garbage --robot balancer --rate-hz 10000 --duration-s 10\n  \
    spine chaos garbage --robot arm3 --rate-hz 100 --seed 7 --duration-s 2")]
pub(crate) struct GarbageArgs {
    /// Which robot: names the channels (<ROBOT>/JOINT_STATE, …) unless --prefix is given.
    #[arg(long)]
    pub(crate) robot: String,
    /// Messages per second, over all channels (> 0 and ≤ 100000).
    #[arg(
        long,
        default_value_t = 10_000.0,
        value_name = "HZ",
        value_parser = Real::above(0.0, 100_000.0, "Hz").parser()
    )]
    pub(crate) rate_hz: f64,
    /// Seed of the pseudo-random generator.
    #[arg(
        long,
        default_value_t = 1,
        value_name = "N",
        value_parser = Whole::<u64>::new(0, u64::MAX, "").parser()
    )]
    pub(crate) seed: u64,
    #[command(flatten)]
    pub(crate) common: CommonArgs,
}

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples (inside a test namespace):\n  \
    spine chaos command --robot arm3 --values nan,0,0 --duration-s 2\n  \
    spine chaos command --robot arm3 --values 0,0,0 --duplicate --reorder --clock-jump-s -5\n  \
    spine chaos command --robot arm3 --values 1,1,1 --keys brain.key --sign-as brain --source-id 1001\n\n\
    --values are sent as given: NaN, inf and out-of-range values are the point.")]
pub(crate) struct CommandArgs {
    /// Which robot: names the channels (<ROBOT>/JOINT_STATE, …) unless --prefix is given.
    #[arg(long)]
    pub(crate) robot: String,
    /// Command values (e.g. nan,inf,1e9); one per actuator.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        required = true,
        value_parser = cli_values::any_f64
    )]
    pub(crate) values: Vec<f64>,
    /// motor_command_t mode number (1 = torque, 5 = acceleration; any int8, for faults).
    #[arg(
        long,
        default_value_t = 1,
        value_name = "MODE",
        value_parser = Whole::<i8>::new(i8::MIN, i8::MAX, "").parser()
    )]
    pub(crate) mode: i8,
    /// Send every command twice.
    #[arg(long)]
    pub(crate) duplicate: bool,
    /// Swap each pair of consecutive commands (the later seq goes first).
    #[arg(long)]
    pub(crate) reorder: bool,
    /// Offset the commands' utime by this much, s (a clock jump; negative = backwards;
    /// at most 10⁹ s either way).
    #[arg(
        long,
        default_value_t = 0.0,
        allow_hyphen_values = true,
        value_name = "SECONDS",
        value_parser = Real::closed(-cli_values::MAX_SECONDS, cli_values::MAX_SECONDS, "s").parser()
    )]
    pub(crate) clock_jump_s: f64,
    /// With --keys: sign with a key of this role (e.g. another role's key, or a key file
    /// holding the victim's key id with a wrong secret).
    #[arg(long, default_value = "controller", value_name = "ROLE")]
    pub(crate) sign_as: String,
    #[command(flatten)]
    pub(crate) auth: AuthArgs,
    #[command(flatten)]
    pub(crate) common: CommonArgs,
}

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples (inside a test namespace):\n  \
    spine chaos setpoint --robot arm3 --values nan,0,0 --duration-s 2\n  \
    spine chaos setpoint --robot arm2 --values 100,-100 --rate-hz 500\n  \
    spine chaos setpoint --robot arm3 --values 0,0,0 --keys operator.key --sign-as operator\n\n\
    --values are sent as given: NaN, inf and out-of-range values are the point.")]
pub(crate) struct SetpointArgs {
    /// Which robot: names the channels (<ROBOT>/JOINT_STATE, …) unless --prefix is given.
    #[arg(long)]
    pub(crate) robot: String,
    /// Setpoint positions (e.g. nan,0,0).
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        required = true,
        value_parser = cli_values::any_f64
    )]
    pub(crate) values: Vec<f64>,
    /// Setpoints per second (1 to 10000).
    #[arg(
        long,
        default_value_t = 100.0,
        value_name = "HZ",
        value_parser = Real::closed(1.0, 10_000.0, "Hz").parser()
    )]
    pub(crate) rate_hz: f64,
    /// With --keys: sign with a key of this role.
    #[arg(long, default_value = "brain", value_name = "ROLE")]
    pub(crate) sign_as: String,
    #[command(flatten)]
    pub(crate) auth: AuthArgs,
    #[command(flatten)]
    pub(crate) common: CommonArgs,
}

/// xorshift64*: deterministic, dependency-free randomness for garbage.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
}

/// Valid encodings of a few types, each with the byte offset of its first array-length
/// field (after the fingerprint and the fixed-size fields before it).
fn valid_samples() -> Vec<(Vec<u8>, usize)> {
    let js = joint_state_t {
        num_joints: 2,
        names: vec!["a".into(), "b".into()],
        position: vec![0.1, 0.2],
        velocity: vec![0.0; 2],
        acceleration: vec![0.0; 2],
        effort: vec![0.0; 2],
        status: vec![0; 2],
        ..Default::default()
    };
    let mc = motor_command_t {
        mode: motor_command_t::MODE_TORQUE,
        num_joints: 2,
        value: vec![1.0, 2.0],
        ..Default::default()
    };
    let sp = setpoint_t {
        num_joints: 1,
        names: vec!["a".into()],
        q: vec![0.0],
        qd: vec![0.0],
        qdd: vec![0.0],
        ..Default::default()
    };
    // joint_state_t: utime, seq, source_id, session_id, then num_joints
    // motor_command_t: utime, seq, source_id, session_id, state_seq, reference,
    // setpoint_source_id, setpoint_seq, setpoint_t_s, extrapolation_s, t_s, dt_s, mode,
    // then num_joints
    // setpoint_t: utime, seq, source_id, mode, t_s, then num_joints
    [
        (js.encode(), 8 + 32),
        (mc.encode(), 8 + 90),
        (sp.encode(), 8 + 33),
    ]
    .into_iter()
    .filter_map(|(e, at)| e.ok().map(|b| (b, at)))
    .collect()
}

/// One malformed message of kind `k % 5`.
fn garbage(rng: &mut Rng, k: u64, samples: &[(Vec<u8>, usize)]) -> Vec<u8> {
    let (base, len_at) = &samples[rng.below(samples.len() as u64) as usize];
    match k % 5 {
        // a well-formed signed envelope around a valid message, with a made-up key id
        // and MAC (a forgery: it must fail authentication, not decoding)
        4 => {
            // around a valid motor command (index 1), the message a forger wants obeyed
            let base = samples.get(1).map_or(base, |(b, _)| b);
            let mut mac = [0u8; 32];
            for b in mac.iter_mut() {
                *b = rng.next() as u8;
            }
            let fp = base
                .get(..8)
                .and_then(|b| <[u8; 8]>::try_from(b).ok())
                .map_or(0, i64::from_be_bytes);
            let env = signed_t {
                utime: now_utime(),
                seq: rng.next() as i64 & i64::MAX,
                source_id: 1001,
                key_id: ["controller-0000000000000000", "brain-forged", "x"][rng.below(3) as usize]
                    .into(),
                payload_fingerprint: fp,
                payload_len: base.len() as i32,
                payload: base.clone(),
                mac,
            };
            env.encode().unwrap_or_default()
        }
        // random bytes
        0 => (0..rng.below(300)).map(|_| rng.next() as u8).collect(),
        // a wrong fingerprint on a valid body
        1 => {
            let mut v = base.clone();
            for b in v.iter_mut().take(8) {
                *b = rng.next() as u8;
            }
            v
        }
        // a valid fingerprint with a truncated body
        2 => {
            let cut = 8 + rng.below((base.len() - 8) as u64) as usize;
            base[..cut].to_vec()
        }
        // a valid fingerprint and a huge (or negative) declared array length
        _ => {
            let mut v = base.clone();
            let at = *len_at;
            if v.len() >= at + 4 {
                let huge: i32 = [i32::MAX, 1 << 28, -1, 100_000][rng.below(4) as usize];
                v[at..at + 4].copy_from_slice(&huge.to_be_bytes());
            }
            v
        }
    }
}

fn run_garbage(a: &GarbageArgs) -> anyhow::Result<()> {
    let common = CommonOptions::from(&a.common);
    if !(a.rate_hz.is_finite() && a.rate_hz > 0.0 && a.rate_hz <= 100_000.0) {
        anyhow::bail!("--rate-hz must be in (0, 100000]");
    }
    let ch = common.channels(&a.robot);
    let channels = [
        ch.joint_state(),
        ch.motor_command(),
        ch.setpoint(),
        ch.estop(),
        ch.encoder(),
        ch.status("driver"),
    ];
    let lcm = common.open_lcm()?;
    let samples = valid_samples();
    let mut rng = Rng(a.seed.max(1));
    let started = Instant::now();
    let deadline = Duration::from_secs_f64(common.duration_s.unwrap_or(10.0));
    // publish in bursts every 1 ms to reach high rates without a 100 µs timer
    let per_ms = (a.rate_hz / 1000.0).max(0.0);
    let mut owed = 0.0;
    let mut sent = 0u64;
    let mut ticker = Ticker::new(Duration::from_millis(1));
    let stop = shutdown_flag()?;
    while started.elapsed() < deadline && !stopping(&stop) {
        ticker.wait();
        owed += per_ms;
        while owed >= 1.0 {
            owed -= 1.0;
            let c = &channels[(sent % channels.len() as u64) as usize];
            let msg = garbage(&mut rng, sent / channels.len() as u64, &samples);
            lcm.publish_raw(c, &msg)?;
            sent += 1;
        }
    }
    eprintln!(
        "chaos garbage: {sent} malformed messages on {} channels",
        channels.len()
    );
    Ok(())
}

fn run_command(a: &CommandArgs) -> anyhow::Result<()> {
    let mut stray = Stray::new(&a.robot, &a.common, &a.auth, &a.sign_as, 5.0)?;
    let (source_id, channel) = (stray.source_id, stray.ch.motor_command());
    let started = Instant::now();
    let mut seq = 0i64;
    let mut held: Option<motor_command_t> = None;
    let mut sent = 0u64;
    let jump_us = (a.clock_jump_s * 1e6) as i64;
    let stop = shutdown_flag()?;
    while started.elapsed() < stray.deadline && !stopping(&stop) {
        stray.lcm.handle_timeout(Duration::from_millis(10))?;
        while let Some(st) = next_state(&stray.rx) {
            seq += 1;
            let m = motor_command_t {
                utime: now_utime() + jump_us,
                seq,
                source_id,
                session_id: st.session_id,
                state_seq: st.seq,
                mode: a.mode,
                num_joints: a.values.len() as i32,
                value: a.values.clone(),
                ..Default::default()
            };
            let mut out = Vec::new();
            if a.reorder {
                match held.take() {
                    None => held = Some(m),
                    Some(prev) => {
                        out.push(m);
                        out.push(prev);
                    }
                }
            } else {
                out.push(m);
            }
            for m in out {
                let n = if a.duplicate { 2 } else { 1 };
                for _ in 0..n {
                    stray.publish(&channel, &m)?;
                    sent += 1;
                }
            }
        }
    }
    eprintln!(
        "chaos command: {sent} commands sent as source {source_id}{}",
        match &stray.signer {
            Some(s) => format!(", signed as role {}", s.role()),
            None => ", unsigned".into(),
        }
    );
    Ok(())
}

fn run_setpoint(a: &SetpointArgs) -> anyhow::Result<()> {
    let common = CommonOptions::from(&a.common);
    let auth = AuthOptions::from(&a.auth);
    let ch = common.channels(&a.robot);
    let lcm = common.open_lcm()?;
    let publisher = lcm.publisher();
    let mut signer = auth.signer(&a.sign_as, common.source_id())?;
    let n = a.values.len();
    let mut m = setpoint_t {
        source_id: common.source_id(),
        num_joints: n as i32,
        names: (0..n).map(|i| format!("j{i}")).collect(),
        q: a.values.clone(),
        qd: vec![0.0; n],
        qdd: vec![0.0; n],
        ..Default::default()
    };
    let started = Instant::now();
    let deadline = Duration::from_secs_f64(common.duration_s.unwrap_or(5.0));
    let mut t = Ticker::new(Duration::from_secs_f64(
        1.0 / a.rate_hz.clamp(1.0, 10_000.0),
    ));
    let stop = shutdown_flag()?;
    while started.elapsed() < deadline && !stopping(&stop) {
        t.wait();
        m.utime = now_utime();
        m.seq += 1;
        m.t_s = started.elapsed().as_secs_f64();
        secure::publish(&publisher, signer.as_mut(), &ch.setpoint(), &m)
            .context("publishing a setpoint")?;
    }
    Ok(())
}

pub(crate) fn run(a: &ChaosArgs) -> anyhow::Result<()> {
    match &a.mode {
        ChaosMode::Garbage(g) => run_garbage(g),
        ChaosMode::Command(c) => run_command(c),
        ChaosMode::Setpoint(s) => run_setpoint(s),
        ChaosMode::Replay(r) => run_replay(r),
        ChaosMode::State(t) => run_state(t),
        ChaosMode::Datagrams(d) => super::chaos_datagrams::run(d),
    }
}

/// What a stray that answers joint states holds: the bus, its signer (with --keys) and
/// every message on the joint-state channel, raw (plain or signed: nothing is
/// encrypted, so a stray can always read the states).
struct Stray {
    ch: spine::msg::Channels,
    source_id: i64,
    lcm: spine::lcm::Lcm,
    publisher: spine::lcm::Publisher,
    signer: Option<spine::auth::Signer>,
    _sub: spine::lcm::Subscription,
    rx: crossbeam_channel::Receiver<spine::lcm::Received<Vec<u8>>>,
    deadline: Duration,
}

impl Stray {
    fn new(
        robot: &str,
        common: &CommonArgs,
        auth: &AuthArgs,
        sign_as: &str,
        default_s: f64,
    ) -> anyhow::Result<Stray> {
        let (common, auth) = (CommonOptions::from(common), AuthOptions::from(auth));
        let ch = common.channels(robot);
        let source_id = common.source_id();
        let mut lcm = common.open_lcm()?;
        let publisher = lcm.publisher();
        let signer = auth.signer(sign_as, source_id)?;
        let (_sub, rx) = lcm.subscribe_raw_channel(&regex::escape(&ch.joint_state()), 64)?;
        Ok(Stray {
            ch,
            source_id,
            lcm,
            publisher,
            signer,
            _sub,
            rx,
            deadline: Duration::from_secs_f64(common.duration_s.unwrap_or(default_s)),
        })
    }

    fn publish<T: Message>(&mut self, channel: &str, msg: &T) -> anyhow::Result<()> {
        secure::publish(&self.publisher, self.signer.as_mut(), channel, msg)
    }
}

/// The next decodable joint state from a [`Stray`]'s feed, unwrapping envelopes unverified.
fn next_state(
    rx: &crossbeam_channel::Receiver<spine::lcm::Received<Vec<u8>>>,
) -> Option<joint_state_t> {
    while let Ok(m) = rx.try_recv() {
        if let Ok(s) = joint_state_t::decode(&spine::auth::payload_of(&m.msg)) {
            return Some(s);
        }
    }
    None
}

fn run_state(a: &StateArgs) -> anyhow::Result<()> {
    let mut stray = Stray::new(&a.robot, &a.common, &a.auth, &a.sign_as, 5.0)?;
    let (source_id, channel) = (stray.source_id, stray.ch.joint_state());
    let started = Instant::now();
    let stop = shutdown_flag()?;
    let mut sent = 0u64;
    let mut target: Option<i64> = None;
    while started.elapsed() < stray.deadline && !stopping(&stop) {
        stray.lcm.handle_timeout(Duration::from_millis(10))?;
        while let Some(mut st) = next_state(&stray.rx) {
            // fake only the first source heard (the driver), not our own copies or
            // another stray's fakes
            let victim = *target.get_or_insert(st.source_id);
            if st.source_id != victim || st.source_id == source_id {
                continue;
            }
            // the same state, one tick ahead and moved: what the controller should see
            st.seq += 1;
            st.source_id = if a.keep_source {
                st.source_id
            } else {
                source_id
            };
            for q in st.position.iter_mut() {
                *q += a.offset_rad;
            }
            stray.publish(&channel, &st)?;
            sent += 1;
        }
    }
    eprintln!("chaos state: {sent} fake states sent");
    Ok(())
}

fn run_replay(a: &ReplayArgs) -> anyhow::Result<()> {
    let common = CommonOptions::from(&a.common);
    let ch = common.channels(&a.robot);
    let names: Vec<String> = a
        .channels
        .iter()
        .map(|c| format!("{}/{}", ch.prefix, c.trim_matches('/')))
        .collect();
    let pattern = names
        .iter()
        .map(|c| regex::escape(c))
        .collect::<Vec<_>>()
        .join("|");
    let mut lcm = common.open_lcm()?;
    let (_sub, rx) = lcm.subscribe_raw_channel(&pattern, 4096)?;
    let delay = Duration::from_millis(a.delay_ms);
    let started = Instant::now();
    let deadline = Duration::from_secs_f64(common.duration_s.unwrap_or(5.0));
    let stop = shutdown_flag()?;
    let mut held: std::collections::VecDeque<(Instant, String, Vec<u8>)> = Default::default();
    // LCM loops our own copies back to us: remember what we sent so as not to replay it
    // again (by hash; a collision only skips one message)
    let mut ours: std::collections::HashMap<u64, u32> = Default::default();
    let digest = |b: &[u8]| {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        b.hash(&mut h);
        h.finish()
    };
    let mut sent = 0u64;
    while started.elapsed() < deadline && !stopping(&stop) {
        lcm.handle_timeout(Duration::from_millis(1))?;
        while let Ok(m) = rx.try_recv() {
            let d = digest(&m.msg);
            if let Some(n) = ours.get_mut(&d) {
                *n -= 1;
                if *n == 0 {
                    ours.remove(&d);
                }
                continue;
            }
            held.push_back((Instant::now() + delay, m.channel, m.msg));
        }
        while held
            .front()
            .is_some_and(|(due, _, _)| *due <= Instant::now())
        {
            if let Some((_, c, data)) = held.pop_front() {
                if ours.len() < 100_000 {
                    *ours.entry(digest(&data)).or_insert(0) += 1;
                }
                lcm.publish_raw(&c, &data)?;
                sent += 1;
            }
        }
    }
    eprintln!(
        "chaos replay: {sent} messages re-published on {} after {} ms",
        names.join(", "),
        a.delay_ms
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_garbage_kind_fails_to_decode() {
        let samples = valid_samples();
        assert_eq!(samples.len(), 3);
        let mut rng = Rng(7);
        for k in 0..4000u64 {
            let g = garbage(&mut rng, k, &samples);
            let ok = joint_state_t::decode(&g).is_ok()
                || motor_command_t::decode(&g).is_ok()
                || setpoint_t::decode(&g).is_ok();
            assert!(!ok, "garbage kind {} decoded: {g:?}", k % 5);
        }
    }
}
