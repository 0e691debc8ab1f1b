//! The driver process's loop around [`DriverCore`]: the LCM subscriptions and the dispatch
//! thread, the wall clock (or the core's simulated time in lock-step), the answer wait,
//! the backend's reads and writes, key reloads, the heartbeat and shutdown. Each tick
//! follows the steps of `driver_core`'s module docs; every decision is the core's (and
//! its supervisor's). Also the round-trip and period-jitter figures of `status_t`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError};
use spine_drivers::{Backend, Dims, SafetyConfig, Supervisor};
use spine_sim::{ActuatorCommand, JointSample};

use super::driver_core::{DriverCore, DriverCoreConfig};
use super::secure::{self, AuthOptions, Reloader};
use super::{run_entropy, shutdown_flag, stopping, CommonOptions, Health, Heartbeat};
use crate::auth;
use crate::config::Source;
use crate::lcm::Publisher;
use crate::msg::{estop_t, motor_command_t, Channels};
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

/// A motor command as received, stamped with the local monotonic receipt time.
struct Stamped {
    recv: Instant,
    msg: motor_command_t,
}

enum BusIn {
    Command(Stamped),
    Estop { recv: Instant, asserted: bool },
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

/// Command verification, shared with the dispatch thread (None: commands unsigned).
type Gate = Option<Arc<Mutex<auth::Verifier>>>;

/// The bus side of the driver: the publisher, the messages the dispatch thread received
/// (stamped on receipt), and that thread, which owns the Lcm until the stop flag is set.
struct Bus {
    publisher: Publisher,
    state_channel: String,
    encoder_channel: String,
    rx: Receiver<BusIn>,
    /// Ends with (undecodable messages, commands received).
    dispatch: JoinHandle<anyhow::Result<(u64, u64)>>,
}

/// Subscribes to motor commands and e-stops (through `gate` when they are signed) and
/// starts the dispatch thread.
fn open_bus(
    spec: &LoopSpec<'_>,
    ch: &Channels,
    gate: &Gate,
    name: &str,
    stop: &Arc<AtomicBool>,
) -> anyhow::Result<Bus> {
    let mut lcm = spec.common.open_lcm()?;
    let publisher = lcm.publisher();
    let (tx, rx) = crossbeam_channel::bounded::<BusIn>(4096);
    let tx2 = tx.clone();
    if gate.is_none() {
        eprintln!("{name}: commands are unauthenticated (no --keys): any host on the bus can command this robot");
    }
    let (cmd_sub, estop_sub) = match gate {
        None => (
            lcm.subscribe::<motor_command_t, _>(&ch.motor_command(), move |_, msg| {
                let _ = tx.try_send(BusIn::Command(Stamped {
                    recv: Instant::now(),
                    msg,
                }));
            }),
            lcm.subscribe::<estop_t, _>(&ch.estop(), move |_, msg| {
                let _ = tx2.try_send(BusIn::Estop {
                    recv: Instant::now(),
                    asserted: msg.asserted,
                });
            }),
        ),
        Some(g) => {
            let (g1, g2) = (Arc::clone(g), Arc::clone(g));
            (
                lcm.subscribe_raw(&regex::escape(&ch.motor_command()), move |m| {
                    let Ok(mut v) = g1.lock() else { return };
                    let opened =
                        v.open_from::<motor_command_t>(m.channel, m.data, m.recv_utime, |c| {
                            c.source_id
                        });
                    drop(v);
                    // stamped once checked and decoded, as the unsigned path stamps after
                    // decoding: the round trip then includes the verification
                    let recv = Instant::now();
                    if let Ok(o) = opened {
                        let _ = tx.try_send(BusIn::Command(Stamped { recv, msg: o.msg }));
                    }
                }),
                lcm.subscribe_raw(&regex::escape(&ch.estop()), move |m| {
                    let recv = Instant::now();
                    let Ok(mut v) = g2.lock() else { return };
                    let asserted = match v.estop(m.channel, m.data, m.recv_utime) {
                        auth::EstopDecision::Assert { .. } => true,
                        auth::EstopDecision::Release { .. } => false,
                        auth::EstopDecision::Reject(_) => return,
                    };
                    drop(v);
                    let _ = tx2.try_send(BusIn::Estop { recv, asserted });
                }),
            )
        }
    };
    let cmd_sub = cmd_sub?;
    let estop_sub = estop_sub?;
    // A dispatch thread owns the Lcm; the loop only publishes.
    let stop_d = Arc::clone(stop);
    let dispatch = std::thread::Builder::new()
        .name("driver-lcm".into())
        .spawn(move || -> anyhow::Result<(u64, u64)> {
            while !stopping(&stop_d) {
                lcm.handle_timeout(Duration::from_millis(20))?;
            }
            Ok((
                cmd_sub.stats().decode_errors() + estop_sub.stats().decode_errors(),
                cmd_sub.stats().received(),
            ))
        })?;
    Ok(Bus {
        publisher,
        state_channel: ch.joint_state(),
        encoder_channel: ch.encoder(),
        rx,
        dispatch,
    })
}

/// The driver loop, the same for every backend.
pub(super) fn run_loop(mut backend: Box<dyn Backend>, spec: &LoopSpec<'_>) -> anyhow::Result<()> {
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
    let bus = open_bus(spec, &ch, &gate, &name, &stop)?;
    // Everything that can fail before the loop has succeeded: only now power the
    // amplifiers, so an early error never leaves them enabled.
    if let Err(e) = backend.enable() {
        stop.store(true, Ordering::Relaxed);
        let _ = bus.dispatch.join();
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
    while !stopping(&stop)
        && deadline.is_none_or(|d| live.clock.start.elapsed() < d)
        && spec
            .run_periods
            .is_none_or(|n| live.core.counters().stepped_periods < n)
    {
        live.tick();
        live.housekeeping();
    }
    live.shut_down(&stop)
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

impl Live<'_> {
    /// One received message to the core, at its receipt time.
    fn feed(&mut self, item: BusIn) {
        match item {
            BusIn::Command(c) => {
                let recv_us = self.clock.us(c.recv, &self.core);
                if self.core.on_command(&c.msg, recv_us).is_accepted() {
                    self.rtt.answered(c.msg.state_seq, c.recv);
                }
            }
            BusIn::Estop { recv, asserted } => {
                let recv_us = self.clock.us(recv, &self.core);
                self.core.on_estop(asserted, recv_us);
            }
        }
    }

    /// One period: the steps of `driver_core`'s module docs, with the bus and the backend.
    fn tick(&mut self) {
        let t_tick = self.ticker.wait();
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
        // 1. drain what arrived since the last tick
        while let Ok(item) = self.bus.rx.try_recv() {
            self.feed(item);
        }
        // 2. publish the state of this tick
        let msg = self.core.state(&self.sample);
        self.rtt.published(msg.seq, Instant::now());
        let sent = secure::publish(
            &self.bus.publisher,
            self.signer.as_mut(),
            &self.bus.state_channel,
            msg,
        );
        let now_us = self.clock.us(Instant::now(), &self.core);
        self.core.state_sent(sent.is_ok(), now_us);
        let mut busy = work_start.elapsed();
        // 3. give the controller part of the period to answer this state
        let wait_until = match self.spec.lockstep {
            Some(limit) => Instant::now() + limit,
            None => t_tick + self.answer_wait,
        };
        while !self.core.answered() {
            let left = wait_until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            match self.bus.rx.recv_timeout(left) {
                Ok(item) => self.feed(item),
                Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => break,
            }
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
        let sent = self.bus.publisher.publish(&self.bus.encoder_channel, enc);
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
    fn shut_down(mut self, stop: &AtomicBool) -> anyhow::Result<()> {
        let safe = self.backend.safe_command();
        let _ = self.backend.write(&safe, 0.0);
        let _ = self.backend.disable();
        stop.store(true, Ordering::Relaxed);
        let (decode_errors, received) = self
            .bus
            .dispatch
            .join()
            .map_err(|_| anyhow::anyhow!("dispatch thread panicked"))??;
        let name = &self.name;
        let st = self.core.supervisor().status();
        let c = self.core.counters();
        eprintln!(
            "{name}: stopped after {} states; {received} commands received, {} accepted, {decode_errors} undecodable; {} on time, {} late; final mode {}",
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
        Ok(())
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
