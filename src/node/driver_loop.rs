//! The driver process's loop around [`DriverCore`]: the LCM subscriptions and the dispatch
//! thread, the wall clock (or the core's simulated time in lock-step), the answer wait,
//! the backend's reads and writes, key reloads, the heartbeat and shutdown. Each tick
//! follows the steps of `driver_core`'s module docs; every decision is the core's (and
//! its supervisor's). Also the round-trip and period-jitter figures of `status_t`.

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use spine_drivers::{Backend, Dims, SafetyConfig, Supervisor};
use spine_lcm::Lcm;
use spine_lcmgen::runtime::Message;
use spine_sim::{ActuatorCommand, JointSample};

use super::driver_core::{DriverCore, DriverCoreConfig};
use super::secure::{self, AuthOptions, Reloader};
use super::{run_entropy, shutdown_flag, stopping, CommonOptions, Health, Heartbeat};
use crate::auth;
use crate::config::Source;
use crate::lcm::Publisher;
use crate::msg::{estop_t, joint_state_t, motor_command_t, Channels};
use crate::timing::{now_utime, LoopStats, Ticker};

/// What the fixed-rate loop needs besides its backend.
pub(super) struct LoopSpec<'a> {
    pub(super) robot: &'a str,
    /// "sim", "serial", "linux": names the process in its heartbeat.
    pub(super) kind: &'a str,
    pub(super) rate_hz: f64,
    pub(super) answer_wait: f64,
    /// Lock-step simulated time with this wall-clock limit per answer (sim only).
    pub(super) lockstep: Option<Duration>,
    /// Do not write to the backend before the first valid command (a simulated plant
    /// then stays frozen at its initial state). Real backends get the safe command.
    pub(super) freeze_before_command: bool,
    /// Stop after this many stepped (unfrozen) periods.
    pub(super) run_periods: Option<u64>,
    /// The driver's safety.toml.
    pub(super) safety: Source,
    pub(super) auth: &'a AuthOptions,
    pub(super) common: &'a CommonOptions,
}

/// What the LCM handlers received since the loop last looked, in arrival order, each
/// stamped with the monotonic time its handler ran. The handlers run on the loop's own
/// thread (the loop calls `Lcm::handle_timeout`), so the mutex is never contended; it is
/// there because LCM handlers must be `Send`. Commands are decoded in place into slots
/// reused from period to period: a steady stream allocates nothing.
struct Inbox {
    slots: Vec<Slot>,
    len: usize,
    /// Valid messages refused because every slot was full (a flood between two ticks).
    dropped: u64,
    /// Messages on the command and e-stop channels that did not decode (or, signed,
    /// did not verify: those are counted by the verifier too).
    undecodable: u64,
    /// Messages on the command channel.
    commands_received: u64,
}

/// One received message, as the core will see it.
struct Slot {
    recv: Instant,
    kind: SlotKind,
    /// The command, when `kind` is `Command` (its buffers are kept for the next one).
    cmd: motor_command_t,
}

#[derive(Clone, Copy)]
enum SlotKind {
    Command,
    Estop { asserted: bool },
}

/// Messages one wait can queue before newer valid ones are dropped (counted): far more
/// than one period carries, and each slot keeps its command's buffers.
const INBOX_SLOTS: usize = 64;

impl Inbox {
    fn new() -> Inbox {
        Inbox {
            slots: (0..INBOX_SLOTS)
                .map(|_| Slot {
                    recv: Instant::now(),
                    kind: SlotKind::Command,
                    cmd: motor_command_t::default(),
                })
                .collect(),
            len: 0,
            dropped: 0,
            undecodable: 0,
            commands_received: 0,
        }
    }

    /// Decodes a command into the next free slot with `decode` (false: not a valid
    /// command), stamped when it has been decoded, as the round trip counts it.
    fn command(&mut self, decode: impl FnOnce(&mut motor_command_t) -> bool) {
        self.commands_received += 1;
        let Some(slot) = self.slots.get_mut(self.len) else {
            self.dropped += 1;
            return;
        };
        if decode(&mut slot.cmd) {
            slot.recv = Instant::now();
            slot.kind = SlotKind::Command;
            self.len += 1;
        } else {
            self.undecodable += 1;
        }
    }

    fn estop(&mut self, recv: Instant, asserted: bool) {
        let Some(slot) = self.slots.get_mut(self.len) else {
            self.dropped += 1;
            return;
        };
        slot.recv = recv;
        slot.kind = SlotKind::Estop { asserted };
        self.len += 1;
    }
}

/// A histogram of durations in whole microseconds (1 µs bins up to `bins - 1`; longer
/// ones land in the last bin, the maximum is kept exactly), for the round-trip and
/// period-jitter figures of `status_t` (see BENCHMARKS.md).
struct UsHistogram {
    bins: Vec<u32>,
    n: u64,
    max_us: u64,
}

impl UsHistogram {
    fn new(bins: usize) -> UsHistogram {
        UsHistogram {
            bins: vec![0; bins.max(1)],
            n: 0,
            max_us: 0,
        }
    }
    fn record(&mut self, d: Duration) {
        let us = u64::try_from(d.as_micros()).unwrap_or(u64::MAX);
        let last = self.bins.len() - 1;
        let i = usize::try_from(us).map_or(last, |i| i.min(last));
        self.bins[i] = self.bins[i].saturating_add(1);
        self.n += 1;
        self.max_us = self.max_us.max(us);
    }
    /// The smallest bin value with at least a fraction `q` of the samples at or below it
    /// (0 when empty).
    fn quantile_us(&self, q: f64) -> u64 {
        if self.n == 0 {
            return 0;
        }
        let want = ((q.clamp(0.0, 1.0) * self.n as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, c) in self.bins.iter().enumerate() {
            seen += u64::from(*c);
            if seen >= want {
                return (i as u64).min(self.max_us);
            }
        }
        self.max_us
    }
}

/// Round trip state → command: when each state was published (by seq, in a ring) and,
/// for the first accepted command answering it, the latency to that command's receipt.
struct RoundTrip {
    sent: [(i64, Option<Instant>); 64],
    hist: UsHistogram,
}

impl RoundTrip {
    fn new() -> RoundTrip {
        RoundTrip {
            sent: [(0, None); 64],
            hist: UsHistogram::new(20_000),
        }
    }
    fn published(&mut self, seq: i64, at: Instant) {
        self.sent[seq.rem_euclid(64) as usize] = (seq, Some(at));
    }
    fn answered(&mut self, state_seq: i64, recv: Instant) {
        let slot = &mut self.sent[state_seq.rem_euclid(64) as usize];
        if slot.0 == state_seq {
            if let Some(t) = slot.1.take() {
                self.hist.record(recv.saturating_duration_since(t));
            }
        }
    }
}

/// Command verification, shared with the handlers (None: commands unsigned).
type Gate = Option<Arc<Mutex<auth::Verifier>>>;

/// The bus side of the driver, all on the loop's thread: the LCM instance (the loop
/// dispatches it itself, so a command is decoded, checked and applied on the thread that
/// waits for it, with no wake-up of another thread in the answer window), the inbox its
/// handlers fill, and a reused buffer for what it publishes.
struct Bus {
    lcm: Lcm,
    inbox: Arc<Mutex<Inbox>>,
    publisher: Publisher,
    state_channel: String,
    encoder_channel: String,
    /// The encoded (and signed) state or encoder message, reused from period to period.
    out_buf: Vec<u8>,
    /// Why dispatching failed (a handler panicked, liblcm failed): the loop stops.
    failed: Option<anyhow::Error>,
}

/// Subscribes to motor commands and e-stops (through `gate` when they are signed).
fn open_bus(mut lcm: Lcm, ch: &Channels, gate: &Gate, name: &str) -> anyhow::Result<Bus> {
    let publisher = lcm.publisher();
    let inbox = Arc::new(Mutex::new(Inbox::new()));
    let (in1, in2) = (Arc::clone(&inbox), Arc::clone(&inbox));
    if gate.is_none() {
        eprintln!("{name}: commands are unauthenticated (no --keys): any host on the bus can command this robot");
    }
    let cmd_pattern = regex::escape(&ch.motor_command());
    let estop_pattern = regex::escape(&ch.estop());
    match gate {
        None => {
            lcm.subscribe_raw(&cmd_pattern, move |m| {
                let Ok(mut inbox) = in1.lock() else { return };
                inbox.command(|c| c.decode_into(m.data).is_ok());
            })?;
            lcm.subscribe_raw(&estop_pattern, move |m| {
                let recv = Instant::now();
                let Ok(mut inbox) = in2.lock() else { return };
                match estop_t::decode(m.data) {
                    Ok(e) => inbox.estop(recv, e.asserted),
                    Err(_) => inbox.undecodable += 1,
                }
            })?;
        }
        Some(g) => {
            let (g1, g2) = (Arc::clone(g), Arc::clone(g));
            lcm.subscribe_raw(&cmd_pattern, move |m| {
                let (Ok(mut v), Ok(mut inbox)) = (g1.lock(), in1.lock()) else {
                    return;
                };
                // verified and decoded in place; stamped once both are done, as the
                // unsigned path is, so the round trip includes the verification
                inbox.command(|c| {
                    v.open_into(m.channel, m.data, m.recv_utime, c, |c| c.source_id)
                        .is_ok()
                });
            })?;
            lcm.subscribe_raw(&estop_pattern, move |m| {
                let recv = Instant::now();
                let (Ok(mut v), Ok(mut inbox)) = (g2.lock(), in2.lock()) else {
                    return;
                };
                match v.estop(m.channel, m.data, m.recv_utime) {
                    auth::EstopDecision::Assert { .. } => inbox.estop(recv, true),
                    auth::EstopDecision::Release { .. } => inbox.estop(recv, false),
                    auth::EstopDecision::Reject(_) => inbox.undecodable += 1,
                }
            })?;
        }
    }
    Ok(Bus {
        lcm,
        inbox,
        publisher,
        state_channel: ch.joint_state(),
        encoder_channel: ch.encoder(),
        out_buf: Vec::with_capacity(512),
        failed: None,
    })
}

impl Bus {
    /// Dispatches LCM on this thread until `until` or a stop signal; `feed` is given the
    /// inbox after every message, and the wait ends early when it returns true.
    fn pump(
        &mut self,
        until: Instant,
        stop: &AtomicBool,
        mut feed: impl FnMut(&mut Inbox) -> bool,
    ) {
        while self.failed.is_none() && !stopping(stop) {
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return;
            }
            match self.lcm.handle_timeout(left) {
                Ok(true) => {
                    let done = self.inbox.lock().is_ok_and(|mut inbox| feed(&mut inbox));
                    if done {
                        return;
                    }
                }
                Ok(false) => {}
                Err(e) => self.failed = Some(anyhow::Error::from(e).context("dispatching LCM")),
            }
        }
    }

    /// The joint state, signed by `signer` when there is one, through buffers reused
    /// from period to period.
    fn publish_state(
        &mut self,
        signer: Option<&mut auth::Signer>,
        msg: &joint_state_t,
    ) -> anyhow::Result<()> {
        secure::publish_buffered(
            &self.publisher,
            signer,
            &self.state_channel,
            msg,
            &mut self.out_buf,
        )
    }
}

/// The driver loop, the same for every backend.
pub(super) fn run_loop(backend: Box<dyn Backend>, spec: &LoopSpec<'_>) -> anyhow::Result<()> {
    run_loop_on(|| spec.common.open_lcm(), backend, spec)
}

/// [`run_loop`] on the LCM instance `open_lcm` gives (a test's `memq://` bus), opened
/// once the keys, the backend and the safety file have been checked.
fn run_loop_on(
    open_lcm: impl FnOnce() -> anyhow::Result<Lcm>,
    mut backend: Box<dyn Backend>,
    spec: &LoopSpec<'_>,
) -> anyhow::Result<()> {
    let name = format!("driver-{}-{}", spec.kind, spec.robot);
    eprintln!("{name}: safety limits from {}", spec.safety.origin);
    // With --keys every command and e-stop release must come in a valid signed_t from a
    // role the policy allows; rejects never reach the supervisor (they are counted), so
    // without authentic commands the watchdog keeps or puts the driver in its safe state.
    // Checked before the hardware is touched: a bad key file must not leave it enabled.
    let gate: Gate = spec
        .auth
        .verifier("motor commands and e-stop releases")?
        .map(|v| Arc::new(Mutex::new(v)));
    // ... and its joint states go out signed, so that controllers compute commands only
    // from this driver's states (a stray's fake states would otherwise steer the motors)
    let source_id = spec.common.source_id();
    let signer = spec
        .auth
        .signer("driver", source_id)
        .map_err(|e| e.context("a driver with --keys signs its joint states"))?;
    backend
        .open()
        .map_err(|e| anyhow::anyhow!("opening {}: {e}", backend.name()))?;
    let n_joints = backend.joint_names().len();
    let safety_path = &spec.safety.origin;
    let mut cfg = SafetyConfig::from_toml_str(&spec.safety.text)
        .map_err(|e| anyhow::anyhow!("{safety_path}: {e}"))?;
    let period_us = (1e6 / spec.rate_hz).round() as i64;
    cfg.period_us = period_us;
    let dims = Dims {
        actuators: backend.actuator_count(),
        joints: n_joints,
    };
    let session = spine_drivers::safety::session_nonce(run_entropy());
    let sup =
        Supervisor::new(cfg, dims, session).map_err(|e| anyhow::anyhow!("{safety_path}: {e}"))?;

    let stop = shutdown_flag()?;
    let ch = spec.common.channels(spec.robot);
    let reloader = Reloader::register()?;
    let bus = open_bus(open_lcm()?, &ch, &gate, &name)?;
    // Everything that can fail before the loop has succeeded: only now power the
    // amplifiers, so an early error never leaves them enabled.
    if let Err(e) = backend.enable() {
        anyhow::bail!("enabling: {e}");
    }
    let hb = Heartbeat::new(
        bus.publisher.clone(),
        &ch,
        "driver",
        &name,
        source_id,
        spec.common.status_hz,
    );
    let period = Duration::from_micros(period_us as u64);
    // The supervisor's clock: monotonic µs since start, or simulated time in lock-step.
    let clock = Clock {
        start: Instant::now(),
        lockstep: spec.lockstep.is_some(),
    };
    let core = DriverCore::new(
        sup,
        DriverCoreConfig {
            period_us,
            freeze_before_command: spec.freeze_before_command,
            source_id,
            start_utime: now_utime(),
        },
    );
    let mut live = Live {
        spec,
        stop,
        name,
        backend,
        core,
        bus,
        gate,
        signer,
        reloader,
        hb,
        clock,
        period,
        dt_s: period_us as f64 * 1e-6,
        answer_wait: period.mul_f64(spec.answer_wait),
        ticker: Ticker::new(period),
        stats: LoopStats::new(period_us as f64),
        rtt: RoundTrip::new(),
        jitter: UsHistogram::new(20_000),
        last_woke: None,
        sample: JointSample::default(),
        readings: Vec::new(),
        rejected_seen: 0,
        last_reason: String::new(),
    };
    let deadline = spec.common.duration_s.map(Duration::from_secs_f64);
    while !stopping(&live.stop)
        && live.bus.failed.is_none()
        && deadline.is_none_or(|d| live.clock.start.elapsed() < d)
        && spec
            .run_periods
            .is_none_or(|n| live.core.counters().stepped_periods < n)
    {
        live.tick();
        live.housekeeping();
    }
    live.shut_down()
}

/// The supervisor's clock, µs: since the loop started, or the core's simulated time.
struct Clock {
    start: Instant,
    lockstep: bool,
}

impl Clock {
    fn us(&self, t: Instant, core: &DriverCore) -> i64 {
        if self.lockstep {
            core.sim_time_us()
        } else {
            t.saturating_duration_since(self.start).as_micros() as i64
        }
    }
}

/// A running driver: the core and everything around it that does I/O or measures wall
/// time.
struct Live<'a> {
    spec: &'a LoopSpec<'a>,
    /// Set by SIGINT / SIGTERM.
    stop: Arc<AtomicBool>,
    name: String,
    backend: Box<dyn Backend>,
    core: DriverCore,
    bus: Bus,
    gate: Gate,
    signer: Option<auth::Signer>,
    reloader: Reloader,
    hb: Heartbeat,
    clock: Clock,
    period: Duration,
    dt_s: f64,
    answer_wait: Duration,
    ticker: Ticker,
    stats: LoopStats,
    rtt: RoundTrip,
    jitter: UsHistogram,
    last_woke: Option<Instant>,
    /// The backend's sample of this tick, read in place.
    sample: JointSample,
    /// The backend's encoder counts of this tick, read in place.
    readings: Vec<spine_drivers::EncoderReading>,
    rejected_seen: u64,
    last_reason: String,
}

/// Every message in `inbox` to the core at its receipt time, in arrival order; empties
/// it. Returns whether the state last published has been answered.
fn feed_inbox(
    inbox: &mut Inbox,
    core: &mut DriverCore,
    clock: &Clock,
    rtt: &mut RoundTrip,
) -> bool {
    for slot in &inbox.slots[..inbox.len] {
        let recv_us = clock.us(slot.recv, core);
        match slot.kind {
            SlotKind::Command => {
                if core.on_command(&slot.cmd, recv_us).is_accepted() {
                    rtt.answered(slot.cmd.state_seq, slot.recv);
                }
            }
            SlotKind::Estop { asserted } => {
                core.on_estop(asserted, recv_us);
            }
        }
    }
    inbox.len = 0;
    core.answered()
}

impl Live<'_> {
    /// Between ticks: dispatches what arrives until the next deadline, stamped on
    /// arrival and queued for step 1 (so that, in lock-step, it is timed by the tick it
    /// is applied in, as before), then the deadline itself.
    fn wait_for_tick(&mut self) -> Instant {
        self.bus
            .pump(self.ticker.next_deadline(), &self.stop, |_| false);
        self.ticker.wait()
    }

    /// One period: the steps of `driver_core`'s module docs, with the bus and the backend.
    fn tick(&mut self) {
        let t_tick = self.wait_for_tick();
        // the actual wake-up (t_tick is the ideal deadline): period jitter
        let woke = Instant::now();
        if let Some(prev) = self.last_woke {
            self.jitter.record((woke - prev).abs_diff(self.period));
        }
        self.last_woke = Some(woke);
        self.stats.cycle_start(t_tick);
        // 0. read
        self.core.begin_tick();
        let work_start = Instant::now();
        if let Err(e) = self.backend.read_into(&mut self.sample) {
            if self.core.read_failed() {
                eprintln!("{}: read failed: {e}; applying the safe command", self.name);
            }
            let safe = self.backend.safe_command();
            let _ = self.backend.write(&safe, self.dt_s);
            return;
        }
        let failed = self.core.read_ok();
        if failed > 0 {
            eprintln!("{}: reads recovered after {failed} failed ticks", self.name);
        }
        // 1. what arrived since the last tick
        if let Ok(mut inbox) = self.bus.inbox.lock() {
            feed_inbox(&mut inbox, &mut self.core, &self.clock, &mut self.rtt);
        }
        // 2. publish the state of this tick
        let msg = self.core.state(&self.sample);
        self.rtt.published(msg.seq, Instant::now());
        let sent = self.bus.publish_state(self.signer.as_mut(), msg);
        let now_us = self.clock.us(Instant::now(), &self.core);
        self.core.state_sent(sent.is_ok(), now_us);
        let mut busy = work_start.elapsed();
        // 3. give the controller part of the period to answer this state: this thread
        // dispatches LCM itself and feeds each message to the core as it arrives
        let wait_until = match self.spec.lockstep {
            Some(limit) => Instant::now() + limit,
            None => t_tick + self.answer_wait,
        };
        if !self.core.answered() {
            let (core, clock, rtt) = (&mut self.core, &self.clock, &mut self.rtt);
            self.bus.pump(wait_until, &self.stop, |inbox| {
                feed_inbox(inbox, core, clock, rtt)
            });
        }
        // 4. decide and apply
        let decide_start = Instant::now();
        let now_us = self.clock.us(Instant::now(), &self.core);
        if let Some(cmd) = self.core.decide(now_us, &self.sample) {
            if let Err(e) = self.backend.write(cmd, self.dt_s) {
                if self.core.write_failed() {
                    eprintln!(
                        "{}: write failed: {e}; applying the safe command",
                        self.name
                    );
                }
                let _ = self.backend.write(&ActuatorCommand::Disabled, 0.0);
            }
        }
        // 5. the raw encoder counts, after the command is applied: they are not on
        // the sensor-to-command path, so the controller never handles them first
        let counted = self.backend.encoder_readings_into(&mut self.readings);
        let enc = self
            .core
            .encoder(counted.then_some(self.readings.as_slice()), &self.sample);
        let sent = secure::publish_buffered(
            &self.bus.publisher,
            None,
            &self.bus.encoder_channel,
            enc,
            &mut self.bus.out_buf,
        );
        self.core.encoder_sent(sent.is_ok());
        busy += decide_start.elapsed();
        self.stats.compute(busy);
    }

    /// Between ticks: key reloads and the heartbeat.
    fn housekeeping(&mut self) {
        if self.reloader.asked() {
            let mut verifier = self.gate.as_ref().and_then(|g| g.lock().ok());
            self.reloader.reload(
                &self.name,
                self.spec.auth,
                self.signer.as_mut(),
                verifier.as_deref_mut(),
            );
        }
        let now = now_utime();
        if !self.hb.due(now) {
            return;
        }
        let st = self.core.supervisor().status();
        let auth_counters = self
            .gate
            .as_ref()
            .and_then(|g| g.lock().ok().map(|v| v.counters().clone()));
        let note = secure::status_note("commands", auth_counters.as_ref(), &mut self.rejected_seen);
        let reason = secure::with_note(st.reason(), note);
        if reason != self.last_reason {
            eprintln!("{}: {} — {reason}", self.name, st.mode.name());
            self.last_reason = reason.clone();
        }
        let mut counters: Vec<(&str, i64)> = st
            .counters
            .named()
            .iter()
            .map(|(n, v)| (*n, *v as i64))
            .collect();
        counters.extend(self.core.counters().named());
        counters.push(("missed_ticks", self.ticker.missed as i64));
        counters.extend(self.backend.counters());
        counters.extend(secure::status_counters(auth_counters.as_ref()));
        counters.push(("states_signed", i64::from(self.signer.is_some())));
        counters.extend(self.reloader.counters());
        push_timing(&mut counters, &self.rtt.hist, &self.jitter);
        let report = self.stats.report();
        let health = Health {
            mode: i8::try_from(st.mode.code()).unwrap_or(-1),
            mode_name: st.mode.name(),
            faults: st.faults as i32,
            reason: &reason,
        };
        let _ = self.hb.publish(now, &health, &report, &counters);
    }

    /// Motors to their safe command, amplifier off, the bus closed; a summary on stderr.
    fn shut_down(mut self) -> anyhow::Result<()> {
        let safe = self.backend.safe_command();
        let _ = self.backend.write(&safe, 0.0);
        let _ = self.backend.disable();
        let (received, decode_errors, dropped) = self.bus.inbox.lock().map_or((0, 0, 0), |i| {
            (i.commands_received, i.undecodable, i.dropped)
        });
        let name = &self.name;
        let st = self.core.supervisor().status();
        let c = self.core.counters();
        eprintln!(
            "{name}: stopped after {} states; {received} commands received, {} accepted, {decode_errors} undecodable, {dropped} dropped (inbox full); {} on time, {} late; final mode {}",
            c.states_published,
            st.counters.accepted,
            c.answers_on_time,
            c.answers_late,
            st.mode.name()
        );
        if let Some(c) = self
            .gate
            .as_ref()
            .and_then(|g| g.lock().ok().map(|v| v.counters().clone()))
        {
            eprintln!("{name}: auth: {}", c.summary());
        }
        let mut timing = Vec::new();
        push_timing(&mut timing, &self.rtt.hist, &self.jitter);
        let fields: Vec<String> = timing.iter().map(|(n, v)| format!("{n}={v}")).collect();
        eprintln!("{name}: timing {}", fields.join(" "));
        self.bus.failed.map_or(Ok(()), Err)
    }
}

/// The round-trip (state published → answering command received) and period-jitter
/// (|actual period − nominal|) figures, µs, cumulative over the run.
fn push_timing(counters: &mut Vec<(&str, i64)>, rtt: &UsHistogram, jitter: &UsHistogram) {
    let us = |v: u64| i64::try_from(v).unwrap_or(i64::MAX);
    counters.push(("rtt_samples", us(rtt.n)));
    counters.push(("rtt_p50_us", us(rtt.quantile_us(0.5))));
    counters.push(("rtt_p99_us", us(rtt.quantile_us(0.99))));
    counters.push(("rtt_max_us", us(rtt.max_us)));
    counters.push(("period_jitter_p50_us", us(jitter.quantile_us(0.5))));
    counters.push(("period_jitter_p99_us", us(jitter.quantile_us(0.99))));
    counters.push(("period_jitter_max_us", us(jitter.max_us)));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Origin;
    use std::thread::ThreadId;

    /// What the test's controller saw of one state, and what it answered.
    struct Seen {
        state_seq: i64,
        applied_seq: i64,
        answer_seq: i64,
        thread: ThreadId,
    }

    /// Acceptance 2 of the round-trip issue: a command that arrives in the answer window is
    /// dispatched on the loop's own thread and applied in that same period. The driver
    /// loop runs on this thread over a `memq://` bus; a controller subscribed on the same
    /// instance answers each state from inside its handler. Every state must then report
    /// (`applied_seq`) the command that answered the state before it, and every handler
    /// must have run on this thread. The window is a lock-step one of 1 s, so the test
    /// does not depend on the machine's speed: were the command not fed to the core until
    /// the window closed, each period would take 1 s and apply nothing.
    #[test]
    fn a_command_in_the_answer_window_is_applied_in_that_period_on_the_loop_thread() {
        let plant = spine_sim::config::plant_from_toml_str(include_str!(
            "../../config/robots/arm2/plant.toml"
        ))
        .expect("arm2 plant.toml");
        let backend =
            spine_drivers::SimBackend::new(plant).with_initial_state(vec![0.3, -0.2], vec![0.0; 2]);
        let common = CommonOptions {
            lcm_url: Some("memq://".into()),
            ..CommonOptions::default()
        };
        let auth = AuthOptions::default();
        let spec = LoopSpec {
            robot: "arm2",
            kind: "sim",
            rate_hz: 1000.0,
            answer_wait: 0.5,
            lockstep: Some(Duration::from_secs(1)),
            freeze_before_command: true,
            run_periods: Some(40),
            safety: Source {
                text: include_str!("../../config/robots/arm2/safety.toml").into(),
                origin: Origin::BuiltIn("config/robots/arm2/safety.toml".into()),
            },
            auth: &auth,
            common: &common,
        };
        let ch = common.channels("arm2");
        let mut lcm = Lcm::new(Some("memq://")).expect("memq");
        let publisher = lcm.publisher();
        let seen = Arc::new(Mutex::new(Vec::<Seen>::new()));
        let seen_in = Arc::clone(&seen);
        let cmd_channel = ch.motor_command();
        let mut ctrl_seq = 0;
        let _sub = lcm
            .subscribe::<joint_state_t, _>(&ch.joint_state(), move |_, st| {
                ctrl_seq += 1;
                let cmd = motor_command_t {
                    source_id: 5,
                    seq: ctrl_seq,
                    session_id: st.session_id,
                    state_seq: st.seq,
                    mode: motor_command_t::MODE_TORQUE,
                    num_joints: 2,
                    value: vec![0.01, -0.01],
                    ..Default::default()
                };
                publisher.publish(&cmd_channel, &cmd).expect("publish");
                seen_in.lock().expect("seen").push(Seen {
                    state_seq: st.seq,
                    applied_seq: st.applied_seq,
                    answer_seq: ctrl_seq,
                    thread: std::thread::current().id(),
                });
            })
            .expect("subscribe");
        run_loop_on(|| Ok(lcm), Box::new(backend), &spec).expect("driver loop");

        let seen = seen.lock().expect("seen");
        assert!(seen.len() >= 40, "{} states", seen.len());
        let me = std::thread::current().id();
        assert!(
            seen.iter().all(|s| s.thread == me),
            "a handler ran on another thread"
        );
        for w in seen.windows(2) {
            assert_eq!(w[1].state_seq, w[0].state_seq + 1);
            assert_eq!(
                w[1].applied_seq, w[0].answer_seq,
                "state {} applied command {}, not {} (the answer to state {})",
                w[1].state_seq, w[1].applied_seq, w[0].answer_seq, w[0].state_seq
            );
        }
    }

    #[test]
    fn histogram_quantiles_and_round_trip_pairing() {
        let mut h = UsHistogram::new(100);
        for us in 1..=100u64 {
            h.record(Duration::from_micros(us));
        }
        h.record(Duration::from_millis(5)); // beyond the last bin: max stays exact
        assert_eq!(h.n, 101);
        assert_eq!(h.quantile_us(0.5), 51);
        assert_eq!(h.quantile_us(0.0), 1);
        assert_eq!(h.max_us, 5000);
        assert_eq!(UsHistogram::new(10).quantile_us(0.99), 0);

        let t0 = Instant::now();
        let mut rt = RoundTrip::new();
        rt.published(7, t0);
        rt.answered(6, t0 + Duration::from_micros(50)); // answers no recorded state
        rt.answered(7, t0 + Duration::from_micros(120));
        rt.answered(7, t0 + Duration::from_micros(900)); // a second answer is not counted
        rt.published(7 + 64, t0); // the ring slot is reused
        rt.answered(7, t0 + Duration::from_micros(300)); // stale seq for that slot
        assert_eq!(rt.hist.n, 1);
        assert_eq!(rt.hist.max_us, 120);
    }
}
