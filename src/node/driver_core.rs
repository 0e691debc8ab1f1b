//! The driver's per-tick logic without the bus: what `spine driver` does with each backend
//! sample, each received motor command and e-stop, and the time. The process
//! (`super::driver`) keeps only LCM, the clock, the heartbeat and shutdown; unit tests run
//! this core on simulated time with no network.
//!
//! Every safety decision is the [`Supervisor`]'s. The core owns the lock-step bookkeeping
//! around it: the state sequence numbers, whether the state just published was answered
//! inside its window (on time) or not (late), the start-up freeze of a simulated plant,
//! the (seq, source) of the applied command echoed in the next state, the driver's
//! counters, and the `joint_state_t` / `encoder_t` it fills in place.
//!
//! One tick, every time from ONE clock (µs: the process's monotonic clock, or simulated
//! time in lock-step):
//!
//! ```text
//! 0. core.begin_tick()                      backend.read_into(&mut sample)
//!    on a read error: core.read_failed()    → the backend's safe command; the tick ends
//!    else:            core.read_ok()
//! 1. every message received since the last tick → core.on_command / core.on_estop
//! 2. core.state(&sample)                    → publish it; core.state_sent(ok, now_us)
//! 3. until core.answered() or the answer window closes → core.on_command / core.on_estop
//! 4. core.decide(now_us, &sample)           → Some(command): backend.write(command, dt)
//!    on a write error: core.write_failed()
//! 5. core.encoder(readings, &sample)        → publish it; core.encoder_sent(ok)
//! ```
//!
//! After the first tick of each kind has sized the buffers, a tick allocates nothing
//! (`tests/driver_alloc.rs` counts).

use spine_drivers::{
    Applied, CommandMode, EncoderReading, IncomingCommand, Mode, Supervisor, Verdict,
};
use spine_sim::{ActuatorCommand, JointSample};

use crate::msg::{encoder_t, joint_state_t, motor_command_t};

/// What the core needs besides its supervisor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DriverCoreConfig {
    /// The loop period, µs (the supervisor's `period_us`).
    pub period_us: i64,
    /// Write nothing to the backend before the first valid command (a simulated plant
    /// then stays frozen at its initial state).
    pub freeze_before_command: bool,
    /// This driver's `source_id`, stamped in its messages.
    pub source_id: i64,
    /// `utime` of tick 0, µs since the epoch: tick k's messages carry
    /// `start_utime + k · period_us`.
    pub start_utime: i64,
}

/// The driver's own counters (the supervisor keeps its own).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DriverCounters {
    /// States published (the last state seq).
    pub states_published: i64,
    /// States answered by an accepted command inside their answer window.
    pub answers_on_time: u64,
    /// States not answered inside their window.
    pub answers_late: u64,
    /// State or encoder messages the bus refused.
    pub publish_errors: u64,
    /// Failed backend reads and writes.
    pub backend_errors: u64,
    /// Periods the backend was stepped (not frozen before the first command).
    pub stepped_periods: u64,
}

impl DriverCounters {
    /// The counters with their `status_t` names.
    pub fn named(&self) -> [(&'static str, i64); 5] {
        let v = |x: u64| i64::try_from(x).unwrap_or(i64::MAX);
        [
            ("states_published", self.states_published),
            ("answers_on_time", v(self.answers_on_time)),
            ("answers_late", v(self.answers_late)),
            ("publish_errors", v(self.publish_errors)),
            ("backend_errors", v(self.backend_errors)),
        ]
    }
}

/// Encoder model of the `encoder_t` published for a backend without counters of its own:
/// 16384 counts/rev after x4 decoding on a 32-bit counter, gear ratio 1 (the joint angle;
/// x in metres is shown as rad/m).
const ENC_COUNTS_PER_REV: i32 = 16384;

/// See the module docs.
pub struct DriverCore {
    sup: Supervisor,
    cfg: DriverCoreConfig,
    /// Ticks begun (including those whose read failed).
    tick: i64,
    /// The seq of the state last published.
    seq: i64,
    /// Whether an accepted command answered the state last published.
    answered: bool,
    /// (seq, source) of the command applied over the period the next state closes.
    last_applied: (i64, i64),
    frozen: bool,
    read_fail_streak: u64,
    counters: DriverCounters,
    applied: Applied,
    incoming: IncomingCommand,
    state_msg: joint_state_t,
    enc_msg: encoder_t,
}

impl DriverCore {
    /// A core around `sup` (which fixes the session id stamped in every state).
    pub fn new(sup: Supervisor, cfg: DriverCoreConfig) -> DriverCore {
        let state_msg = joint_state_t {
            source_id: cfg.source_id,
            session_id: sup.session_id(),
            ..Default::default()
        };
        let enc_msg = encoder_t {
            source_id: cfg.source_id,
            ..Default::default()
        };
        DriverCore {
            sup,
            cfg,
            tick: 0,
            seq: 0,
            answered: false,
            last_applied: (0, 0),
            frozen: cfg.freeze_before_command,
            read_fail_streak: 0,
            counters: DriverCounters::default(),
            applied: Applied {
                command: ActuatorCommand::Disabled,
                mode: Mode::Startup,
                faults: 0,
                source_id: None,
                seq: None,
            },
            incoming: IncomingCommand {
                source_id: 0,
                seq: 0,
                utime_us: 0,
                answers_state_seq: 0,
                session_id: 0,
                mode: CommandMode::Disabled,
                values: Vec::new(),
                k4: Vec::new(),
                qdd_ref: Vec::new(),
            },
            state_msg,
            enc_msg,
        }
    }

    /// Step 0: a new tick begins. Returns its simulated time, `tick · period_us` (the
    /// clock of a lock-step run).
    pub fn begin_tick(&mut self) -> i64 {
        self.tick += 1;
        self.sim_time_us()
    }

    /// Simulated time of the current tick, µs.
    pub fn sim_time_us(&self) -> i64 {
        self.tick.saturating_mul(self.cfg.period_us)
    }

    /// Step 0, the read failed: counted, and nothing is applied from the supervisor this
    /// tick (the caller applies the backend's own safe command). Returns whether this
    /// failure starts a streak (to report it once).
    pub fn read_failed(&mut self) -> bool {
        self.counters.backend_errors += 1;
        self.read_fail_streak += 1;
        self.last_applied = (0, 0);
        self.read_fail_streak == 1
    }

    /// Step 0, the read succeeded. Returns the number of failed ticks this ends (0 if the
    /// previous read succeeded too).
    pub fn read_ok(&mut self) -> u64 {
        std::mem::take(&mut self.read_fail_streak)
    }

    /// Steps 1 and 3: a motor command received at local time `recv_us`, checked by the
    /// supervisor. An accepted command answering the state last published closes the
    /// answer window.
    pub fn on_command(&mut self, m: &motor_command_t, recv_us: i64) -> Verdict {
        let c = &mut self.incoming;
        c.source_id = m.source_id;
        c.seq = m.seq;
        c.utime_us = m.utime;
        c.answers_state_seq = m.state_seq;
        c.session_id = m.session_id;
        c.mode = CommandMode::from_code(i32::from(m.mode));
        c.values.clone_from(&m.value);
        c.k4.clone_from(&m.k4);
        c.qdd_ref.clone_from(&m.qdd_ref);
        let v = self.sup.on_command(&self.incoming, recv_us);
        if v.is_accepted() && m.state_seq == self.seq {
            self.answered = true;
        }
        v
    }

    /// Steps 1 and 3: an e-stop message (already authenticated, if the bus is) received at
    /// `recv_us`. Returns whether the e-stop is latched afterwards.
    pub fn on_estop(&mut self, asserted: bool, recv_us: i64) -> bool {
        self.sup.on_estop(asserted, recv_us)
    }

    /// Step 2: the state of this tick, to publish: the next seq, the sample, the command
    /// applied over the period it closes, and `STATUS_SAFE_MODE` in every joint's status
    /// while the supervisor is in a safe mode (as of its last tick). Opens its answer window.
    pub fn state(&mut self, s: &JointSample) -> &joint_state_t {
        self.seq += 1;
        self.counters.states_published = self.seq;
        self.answered = false;
        let bits = if self.sup.status().mode.is_safe() {
            joint_state_t::STATUS_SAFE_MODE
        } else {
            0
        };
        let utime = self.utime();
        fill_state(&mut self.state_msg, s, utime, self.seq, bits);
        (self.state_msg.applied_seq, self.state_msg.applied_source_id) = self.last_applied;
        &self.state_msg
    }

    /// Step 2, after publishing: `ok` is whether the bus took it; `now_us` is when.
    pub fn state_sent(&mut self, ok: bool, now_us: i64) {
        if !ok {
            self.counters.publish_errors += 1;
        }
        self.sup.on_state_published(self.seq, now_us);
    }

    /// Step 3: whether an accepted command answered the state last published.
    pub fn answered(&self) -> bool {
        self.answered
    }

    /// Step 4, the answer window closed: the supervisor's decision at `now_us` for the
    /// state `s` measured this tick. Returns the command to apply for one period, or
    /// `None` while frozen before the first command (nothing is written).
    pub fn decide(&mut self, now_us: i64, s: &JointSample) -> Option<&ActuatorCommand> {
        if self.answered {
            self.counters.answers_on_time += 1;
        } else {
            self.counters.answers_late += 1;
        }
        self.sup.tick_into(now_us, s, &mut self.applied);
        let step = !(self.frozen && self.applied.mode == Mode::Startup);
        self.last_applied = match (step, self.applied.seq, self.applied.source_id) {
            (true, Some(q), Some(src)) => (q, src),
            _ => (0, 0),
        };
        if !step {
            return None;
        }
        self.frozen = false;
        self.counters.stepped_periods += 1;
        Some(&self.applied.command)
    }

    /// Step 4, the write failed (the caller switches the output off). Returns whether this
    /// is the driver's first backend error (to report it once).
    pub fn write_failed(&mut self) -> bool {
        self.counters.backend_errors += 1;
        self.counters.backend_errors == 1
    }

    /// Step 5: the encoder message of this tick, from the backend's own counters if it has
    /// any, else modelled from the sample.
    pub fn encoder(&mut self, readings: Option<&[EncoderReading]>, s: &JointSample) -> &encoder_t {
        let utime = self.utime();
        match readings {
            Some(r) => fill_encoder_readings(&mut self.enc_msg, r, utime),
            None => fill_encoder(&mut self.enc_msg, s, utime),
        }
        &self.enc_msg
    }

    /// Step 5, after publishing: `ok` is whether the bus took it.
    pub fn encoder_sent(&mut self, ok: bool) {
        if !ok {
            self.counters.publish_errors += 1;
        }
    }

    /// The supervisor (its status and counters).
    pub fn supervisor(&self) -> &Supervisor {
        &self.sup
    }

    /// The driver's counters.
    pub fn counters(&self) -> &DriverCounters {
        &self.counters
    }

    /// The supervisor's last decision (mode, faults, command, its seq and source).
    pub fn applied(&self) -> &Applied {
        &self.applied
    }

    /// The seq of the state last published (0 before the first).
    pub fn seq(&self) -> i64 {
        self.seq
    }

    /// `utime` of this tick's messages.
    fn utime(&self) -> i64 {
        self.cfg.start_utime.saturating_add(self.sim_time_us())
    }
}

fn fill_encoder(e: &mut encoder_t, s: &JointSample, utime: i64) {
    let n = s.position.len();
    e.utime = utime;
    e.seq += 1;
    e.sample_utime = utime;
    e.counter_bits = 32;
    e.num_channels = n as i32;
    if e.names.len() != n {
        e.names = s.names.clone();
        e.counts_per_rev = vec![ENC_COUNTS_PER_REV; n];
        e.gear_ratio = vec![1.0; n];
    }
    e.raw_count.resize(n, 0);
    e.wraps.resize(n, 0);
    for i in 0..n {
        let counts =
            (s.position[i] / std::f64::consts::TAU * f64::from(ENC_COUNTS_PER_REV)).round();
        let c = if counts.is_finite() {
            counts.clamp(-9.0e15, 9.0e15) as i64
        } else {
            0
        };
        e.raw_count[i] = c.rem_euclid(1 << 32);
        e.wraps[i] = i32::try_from(c.div_euclid(1 << 32)).unwrap_or(0);
    }
}

/// `encoder_t` from a real backend's counters. The message has one counter width for
/// all channels: when the channels share one, `raw_count`/`wraps` are that register and
/// its overflows; when they differ (the balancer: a 16-bit wheel counter, 32-bit angle
/// counters) they are given as a 32-bit register. Either way
/// `wraps · 2^bits + raw_count` is the running count.
fn fill_encoder_readings(e: &mut encoder_t, r: &[EncoderReading], utime: i64) {
    let n = r.len();
    e.utime = utime;
    e.seq += 1;
    e.sample_utime = utime;
    let bits = match r.first() {
        Some(f) if r.iter().all(|c| c.counter_bits == f.counter_bits) => f.counter_bits,
        _ => 32,
    };
    e.counter_bits = i8::try_from(bits).unwrap_or(32);
    e.num_channels = n as i32;
    if e.names.len() != n {
        e.names = r.iter().map(|c| c.joint.clone()).collect();
        e.counts_per_rev = r
            .iter()
            .map(|c| i32::try_from(c.counts_per_rev).unwrap_or(i32::MAX))
            .collect();
        e.gear_ratio = r.iter().map(|c| c.gear_ratio).collect();
    }
    e.raw_count.resize(n, 0);
    e.wraps.resize(n, 0);
    let modulus = 1i64 << bits.min(62);
    for (i, c) in r.iter().enumerate() {
        e.raw_count[i] = c.running_count.rem_euclid(modulus);
        e.wraps[i] = i32::try_from(c.running_count.div_euclid(modulus)).unwrap_or(0);
    }
}

fn fill_state(m: &mut joint_state_t, s: &JointSample, utime: i64, seq: i64, status_bits: i32) {
    let n = s.position.len();
    m.utime = utime;
    m.seq = seq;
    m.num_joints = n as i32;
    if m.names.len() != n {
        m.names = s.names.clone();
    }
    m.position.clone_from(&s.position);
    m.velocity.clone_from(&s.velocity);
    m.acceleration.clone_from(&s.acceleration);
    if s.effort.len() == n {
        m.effort.clone_from(&s.effort);
    } else {
        m.effort.clear();
        m.effort.resize(n, 0.0);
    }
    m.status.clear();
    m.status.resize(n, status_bits);
}

#[cfg(test)]
#[path = "driver_core_tests.rs"]
mod tests;
