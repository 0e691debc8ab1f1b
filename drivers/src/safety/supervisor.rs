//! The driver safety supervisor: validates incoming commands, tracks e-stop, limits,
//! sources and the command watchdog, and says at every tick what to apply.
//!
//! The driver loop, each period (times from ONE local monotonic clock, µs):
//!
//! ```text
//! sample = backend.read()
//! publish joint_state(seq = k, session_id)   →  sup.on_state_published(k, now)
//! for each command received since last tick  →  sup.on_command(&cmd, recv_time)
//! for each e-stop message                    →  sup.on_estop(assert, recv_time)
//! applied = sup.tick(now, &sample)           →  backend.write(&applied.command, dt)
//! publish status_t from sup.status()
//! ```
//!
//! Guarantees (tested, and property-tested in `tests/it/safety_props.rs`):
//! - `tick` always returns a finite command within the configured limits;
//! - it returns the safe command whenever the latest accepted command is older than
//!   `N = watchdog_periods` periods (`age > N·period`), so with ticks every period the
//!   driver is in safe mode at most N periods + 1 tick after the last accepted command;
//! - no command from an earlier run, with NaN/Inf, of the wrong size, with an old seq, or
//!   from a second concurrent source is ever applied.

use std::collections::BTreeMap;

use spine_sim::{ActuatorCommand, JointSample};

use super::command::{CommandMode, IncomingCommand};
use super::config::{ConfigError, Dims, SafeMode, SafetyConfig};
use super::status::{faults, Applied, Counters, Mode, Rejection, SafetyStatus, Verdict};

/// Most sources whose seq history is kept; beyond that the longest-silent is forgotten
/// (which only makes it look like a restarted source, see `on_command`).
const MAX_TRACKED_SOURCES: usize = 64;

/// A latching condition: `Held` while its cause lasts (or until released), then
/// `AwaitCommand` until the next accepted command, then `Clear`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Latch {
    Clear,
    Held,
    AwaitCommand,
}

#[derive(Clone, Copy, Debug)]
struct SourceTrack {
    last_seq: i64,
    last_recv_us: i64,
}

#[derive(Clone, Debug)]
struct Latest {
    command: ActuatorCommand,
    recv_us: i64,
    source_id: i64,
    seq: i64,
    clamped: bool,
}

/// See the module docs.
#[derive(Clone, Debug)]
pub struct Supervisor {
    cfg: SafetyConfig,
    dims: Dims,
    session_id: i64,
    timeout_us: i64,
    max_answer_lag: i64,
    /// (seq, local time) of the first state published in this run.
    first_state: Option<(i64, i64)>,
    last_state_seq: i64,
    latest: Option<Latest>,
    ever_accepted: bool,
    sources: BTreeMap<i64, SourceTrack>,
    estop: Latch,
    estop_asserted_us: i64,
    disabled: Latch,
    limit: Latch,
    conflict_until_us: Option<i64>,
    conflict_await: bool,
    watchdog_tripped: bool,
    hold_target: Option<Vec<f64>>,
    /// The buffers of the command the latest one replaced, reused by the next accept.
    spare: ActuatorCommand,
    last_rejected: bool,
    state_flags: u32,
    counters: Counters,
    now_us: i64,
    last_mode: Mode,
}

/// `v` clamped to ±`limit`, into `out` (emptied first; its buffer is reused).
fn clamp_all(mut out: Vec<f64>, v: &[f64], limit: &[f64], clamped: &mut bool) -> Vec<f64> {
    out.clear();
    out.extend(v.iter().zip(limit).map(|(x, l)| {
        let y = x.clamp(-l, *l);
        if y != *x {
            *clamped = true;
        }
        y
    }));
    out
}

impl Supervisor {
    /// A supervisor for a robot with `dims`, in the run identified by `session_id`
    /// (non-zero; the driver publishes it in every state). Starts enabled, in `Startup`.
    pub fn new(cfg: SafetyConfig, dims: Dims, session_id: i64) -> Result<Self, ConfigError> {
        cfg.validate(dims)?;
        if session_id == 0 {
            return Err(ConfigError::Invalid {
                field: "session_id",
                reason: "0 is reserved for senders that never read a state".to_string(),
            });
        }
        let timeout_us = cfg.watchdog_timeout_us().ok_or(ConfigError::Invalid {
            field: "watchdog_periods",
            reason: "overflow".to_string(),
        })?;
        let max_answer_lag = cfg.effective_max_answer_lag();
        Ok(Self {
            cfg,
            dims,
            session_id,
            timeout_us,
            max_answer_lag,
            first_state: None,
            last_state_seq: 0,
            latest: None,
            ever_accepted: false,
            sources: BTreeMap::new(),
            estop: Latch::Clear,
            estop_asserted_us: i64::MIN,
            disabled: Latch::Clear,
            limit: Latch::Clear,
            conflict_until_us: None,
            conflict_await: false,
            watchdog_tripped: false,
            hold_target: None,
            spare: ActuatorCommand::Disabled,
            last_rejected: false,
            state_flags: 0,
            counters: Counters::default(),
            now_us: i64::MIN,
            last_mode: Mode::Startup,
        })
    }

    /// The configuration it was made with (validated).
    pub fn config(&self) -> &SafetyConfig {
        &self.cfg
    }

    /// The robot's command and state sizes.
    pub fn dims(&self) -> Dims {
        self.dims
    }

    /// This run's session id: a command must carry it to pass the start-up guard.
    pub fn session_id(&self) -> i64 {
        self.session_id
    }

    /// N · period, µs.
    pub fn watchdog_timeout_us(&self) -> i64 {
        self.timeout_us
    }

    /// The driver published the state with sequence number `seq` at local time `now_us`.
    /// Seqs must increase; a seq not above the newest one is ignored.
    pub fn on_state_published(&mut self, seq: i64, now_us: i64) {
        match self.first_state {
            None => {
                self.first_state = Some((seq, now_us));
                self.last_state_seq = seq;
            }
            Some(_) if seq > self.last_state_seq => self.last_state_seq = seq,
            Some(_) => {}
        }
    }

    /// An e-stop message received at local time `recv_us`. `assert = true` latches the
    /// e-stop; `false` releases it (a release received before the latest assertion is
    /// ignored). After a release the driver stays in `SafeEstop` until a fresh command is
    /// accepted. Returns whether the e-stop is latched afterwards.
    pub fn on_estop(&mut self, assert: bool, recv_us: i64) -> bool {
        if assert {
            if self.estop != Latch::Held {
                self.counters.estops += 1;
            }
            self.estop = Latch::Held;
            self.estop_asserted_us = self.estop_asserted_us.max(recv_us);
        } else if self.estop == Latch::Held && recv_us >= self.estop_asserted_us {
            self.estop = Latch::AwaitCommand;
        }
        self.estop == Latch::Held
    }

    /// Disable the driver: zero torque, mode `Disabled`.
    pub fn disable(&mut self) {
        self.disabled = Latch::Held;
    }

    /// Re-enable after [`Self::disable`]; commands are applied again only from the next
    /// accepted command on. No effect if not disabled.
    pub fn enable(&mut self) {
        if self.disabled == Latch::Held {
            self.disabled = Latch::AwaitCommand;
        }
    }

    fn conflict_phase(&self, t_us: i64) -> Latch {
        match self.conflict_until_us {
            Some(until) if t_us < until => Latch::Held,
            _ if self.conflict_await => Latch::AwaitCommand,
            _ => Latch::Clear,
        }
    }

    /// Validate one incoming command received at local time `recv_us`.
    pub fn on_command(&mut self, cmd: &IncomingCommand, recv_us: i64) -> Verdict {
        let verdict = match self.check_and_accept(cmd, recv_us) {
            Ok(v) => v,
            Err(r) => {
                let c = &mut self.counters;
                match r {
                    Rejection::WrongSession
                    | Rejection::BeforeFirstState
                    | Rejection::UnpublishedState => c.rejected_startup += 1,
                    Rejection::SourceNotAccepted => c.rejected_source += 1,
                    Rejection::NonFinite => c.rejected_nan += 1,
                    Rejection::UnsupportedMode => c.rejected_mode += 1,
                    Rejection::Dimension => c.rejected_dim += 1,
                    Rejection::OutOfRange => c.rejected_range += 1,
                    Rejection::Stale | Rejection::AnswerTooOld => c.rejected_stale += 1,
                    Rejection::Conflict => c.rejected_conflict += 1,
                }
                Verdict::Rejected(r)
            }
        };
        self.last_rejected = !verdict.is_accepted();
        verdict
    }

    /// The limits a mode needs, or `UnsupportedMode` when none are configured.
    fn mode_supported(&self, mode: CommandMode) -> bool {
        match mode {
            CommandMode::Disabled | CommandMode::Torque => true,
            CommandMode::Velocity => self.cfg.velocity_command_limit.is_some(),
            CommandMode::Acceleration => self.cfg.acceleration_limit.is_some(),
            CommandMode::AccelLoop => {
                self.cfg.acceleration_limit.is_some() && self.cfg.k4_max.is_some()
            }
            CommandMode::Current | CommandMode::Voltage | CommandMode::Unknown(_) => false,
        }
    }

    fn dims_ok(&self, cmd: &IncomingCommand) -> bool {
        let n = self.dims.actuators;
        let empty_or_n = |len: usize| len == 0 || len == n;
        match cmd.mode {
            CommandMode::Disabled => {
                empty_or_n(cmd.values.len())
                    && empty_or_n(cmd.k4.len())
                    && empty_or_n(cmd.qdd_ref.len())
            }
            CommandMode::AccelLoop => {
                cmd.values.len() == n && cmd.k4.len() == n && cmd.qdd_ref.len() == n
            }
            _ => cmd.values.len() == n && empty_or_n(cmd.k4.len()) && empty_or_n(cmd.qdd_ref.len()),
        }
    }

    /// The actuator command for a validated incoming command, clamped to the limits, built
    /// in `out`'s buffers (so accepting a command of the same kind as the last allocates
    /// nothing); returns whether a value was clamped. `None` (and `out` emptied) when the
    /// mode has no limits configured.
    fn to_actuator(&self, cmd: &IncomingCommand, out: &mut ActuatorCommand) -> Option<bool> {
        let mut clamped = false;
        let [a, b, c] = out.take_buffers();
        *out = match cmd.mode {
            CommandMode::Disabled => ActuatorCommand::Disabled,
            CommandMode::Torque => ActuatorCommand::Torque(clamp_all(
                a,
                &cmd.values,
                &self.cfg.effort_limit,
                &mut clamped,
            )),
            CommandMode::Velocity => ActuatorCommand::Velocity(clamp_all(
                a,
                &cmd.values,
                self.cfg.velocity_command_limit.as_deref()?,
                &mut clamped,
            )),
            CommandMode::Acceleration => ActuatorCommand::Acceleration(clamp_all(
                a,
                &cmd.values,
                self.cfg.acceleration_limit.as_deref()?,
                &mut clamped,
            )),
            CommandMode::AccelLoop => {
                let k4_max = self.cfg.k4_max.as_deref()?;
                let mut k4 = b;
                k4.extend(cmd.k4.iter().zip(k4_max).map(|(k, m)| {
                    if k > m {
                        clamped = true;
                    }
                    k.min(*m)
                }));
                ActuatorCommand::AccelLoop {
                    u0_nm: clamp_all(a, &cmd.values, &self.cfg.effort_limit, &mut clamped),
                    k4,
                    qdd_ref: clamp_all(
                        c,
                        &cmd.qdd_ref,
                        self.cfg.acceleration_limit.as_deref()?,
                        &mut clamped,
                    ),
                }
            }
            CommandMode::Current | CommandMode::Voltage | CommandMode::Unknown(_) => return None,
        };
        Some(clamped)
    }

    fn track_source(&mut self, source_id: i64, seq: i64, recv_us: i64) {
        if !self.sources.contains_key(&source_id) && self.sources.len() >= MAX_TRACKED_SOURCES {
            let oldest = self
                .sources
                .iter()
                .min_by_key(|(_, t)| t.last_recv_us)
                .map(|(id, _)| *id);
            if let Some(id) = oldest {
                self.sources.remove(&id);
            }
        }
        self.sources.insert(
            source_id,
            SourceTrack {
                last_seq: seq,
                last_recv_us: recv_us,
            },
        );
    }

    fn check_and_accept(
        &mut self,
        cmd: &IncomingCommand,
        recv_us: i64,
    ) -> Result<Verdict, Rejection> {
        // 1. Start-up guard: this run, after the first state, answering a state of this run.
        if cmd.session_id != self.session_id {
            return Err(Rejection::WrongSession);
        }
        let Some((first_seq, first_us)) = self.first_state else {
            return Err(Rejection::BeforeFirstState);
        };
        if recv_us < first_us {
            return Err(Rejection::BeforeFirstState);
        }
        if cmd.answers_state_seq < first_seq || cmd.answers_state_seq > self.last_state_seq {
            return Err(Rejection::UnpublishedState);
        }
        // 2. Source whitelist.
        if let Some(allowed) = &self.cfg.accept_sources {
            if !allowed.contains(&cmd.source_id) {
                return Err(Rejection::SourceNotAccepted);
            }
        }
        // 3. NaN / Inf anywhere.
        if !cmd.all_finite() {
            return Err(Rejection::NonFinite);
        }
        // 4. Mode, 5. dimensions, 6. ranges.
        if !self.mode_supported(cmd.mode) {
            return Err(Rejection::UnsupportedMode);
        }
        if !self.dims_ok(cmd) {
            return Err(Rejection::Dimension);
        }
        if cmd.mode == CommandMode::AccelLoop && cmd.k4.iter().any(|k| *k < 0.0) {
            return Err(Rejection::OutOfRange);
        }
        // 7. Sequence numbers per source, and the age of the state answered.
        let mut restart = false;
        if let Some(t) = self.sources.get(&cmd.source_id) {
            if cmd.seq <= t.last_seq {
                if recv_us.saturating_sub(t.last_recv_us) > self.timeout_us {
                    restart = true;
                } else {
                    return Err(Rejection::Stale);
                }
            }
        }
        if self.last_state_seq.saturating_sub(cmd.answers_state_seq) > self.max_answer_lag {
            return Err(Rejection::AnswerTooOld);
        }
        // The command is well-formed and fresh from its source: it counts as evidence
        // that the source is live, whether or not it is accepted below.
        self.track_source(cmd.source_id, cmd.seq, recv_us);
        // 8. A second source live within the watchdog window is a conflict.
        let timeout_us = self.timeout_us;
        let other_live = self.sources.iter().any(|(id, t)| {
            *id != cmd.source_id && recv_us.saturating_sub(t.last_recv_us) <= timeout_us
        });
        let phase = self.conflict_phase(recv_us);
        if phase == Latch::Held || other_live {
            if other_live {
                if phase == Latch::Clear {
                    self.counters.conflicts += 1;
                }
                self.conflict_until_us = Some(recv_us.saturating_add(self.cfg.conflict_latch_us));
                self.conflict_await = true;
            }
            return Err(Rejection::Conflict);
        }
        // 9. Accept, clamped: built in the spare buffers, which then swap with the latest
        // command's (no allocation in the steady state).
        let mut command = std::mem::replace(&mut self.spare, ActuatorCommand::Disabled);
        let clamped = self.to_actuator(cmd, &mut command);
        let Some(clamped) = clamped else {
            self.spare = command;
            return Err(Rejection::UnsupportedMode);
        };
        let fresh = Latest {
            command,
            recv_us,
            source_id: cmd.source_id,
            seq: cmd.seq,
            clamped,
        };
        if let Some(old) = self.latest.replace(fresh) {
            self.spare = old.command;
        }
        self.ever_accepted = true;
        self.watchdog_tripped = false;
        self.counters.accepted += 1;
        if clamped {
            self.counters.clamped += 1;
        }
        if restart {
            self.counters.source_restarts += 1;
        }
        for latch in [&mut self.estop, &mut self.disabled, &mut self.limit] {
            if *latch == Latch::AwaitCommand {
                *latch = Latch::Clear;
            }
        }
        self.conflict_await = false;
        Ok(Verdict::Accepted { clamped, restart })
    }

    fn command_age_us(&self, now_us: i64) -> Option<i64> {
        self.latest
            .as_ref()
            .map(|l| now_us.saturating_sub(l.recv_us).max(0))
    }

    /// Check the measured state against the limits; returns the state fault bits.
    fn check_state(&self, state: &JointSample) -> u32 {
        let n = self.dims.joints;
        if state.position.len() != n
            || state.velocity.len() != n
            || !state
                .position
                .iter()
                .chain(&state.velocity)
                .all(|x| x.is_finite())
        {
            return faults::STATE_INVALID;
        }
        let mut f = 0;
        for j in 0..n {
            let q = state.position[j];
            if q < self.cfg.position_min[j] || q > self.cfg.position_max[j] {
                f |= faults::POSITION_LIMIT;
            }
            if state.velocity[j].abs() > self.cfg.velocity_limit[j] {
                f |= faults::VELOCITY_LIMIT;
            }
        }
        f
    }

    fn mode_at(&self, now_us: i64) -> Mode {
        let fresh = self
            .command_age_us(now_us)
            .is_some_and(|age| age <= self.timeout_us);
        if self.disabled != Latch::Clear {
            Mode::Disabled
        } else if self.estop != Latch::Clear {
            Mode::SafeEstop
        } else if self.limit != Latch::Clear {
            Mode::SafeLimit
        } else if self.conflict_phase(now_us) != Latch::Clear {
            Mode::SafeConflict
        } else if !self.ever_accepted {
            Mode::Startup
        } else if !fresh {
            Mode::SafeWatchdog
        } else {
            Mode::Active
        }
    }

    fn faults_at(&self, now_us: i64, mode: Mode) -> u32 {
        let mut f = self.state_flags;
        if !self.ever_accepted {
            f |= faults::STARTUP;
        }
        if self
            .command_age_us(now_us)
            .is_some_and(|age| age > self.timeout_us)
        {
            f |= faults::WATCHDOG;
        }
        f |= match self.estop {
            Latch::Held => faults::ESTOP_LATCHED,
            Latch::AwaitCommand => faults::ESTOP_AWAIT_COMMAND,
            Latch::Clear => 0,
        };
        if self.limit != Latch::Clear {
            f |= faults::LIMIT_LATCHED;
        }
        if self.conflict_phase(now_us) != Latch::Clear {
            f |= faults::CONFLICT;
        }
        if self.disabled != Latch::Clear {
            f |= faults::DISABLED;
        }
        if self.last_rejected {
            f |= faults::LAST_REJECTED;
        }
        if mode == Mode::Active && self.latest.as_ref().is_some_and(|l| l.clamped) {
            f |= faults::EFFORT_CLAMPED;
        }
        f
    }

    /// The safe command for this tick (zero torque, or the PD hold), into `out` (its
    /// buffers are reused).
    fn safe_command(&mut self, mode: Mode, state: &JointSample, out: &mut ActuatorCommand) {
        if mode == Mode::Disabled
            || self.cfg.safe_mode == SafeMode::ZeroTorque
            || self.state_flags & faults::STATE_INVALID != 0
        {
            *out = ActuatorCommand::Disabled;
            return;
        }
        let (Some(kp), Some(kd)) = (&self.cfg.hold_kp, &self.cfg.hold_kd) else {
            *out = ActuatorCommand::Disabled;
            return;
        };
        let (lo, hi) = (&self.cfg.position_min, &self.cfg.position_max);
        let target = self.hold_target.get_or_insert_with(|| {
            state
                .position
                .iter()
                .enumerate()
                .map(|(j, q)| q.clamp(lo[j], hi[j]))
                .collect()
        });
        let [mut tau, _, _] = out.take_buffers();
        tau.extend((0..self.dims.actuators).map(|j| {
            let e = self.cfg.effort_limit[j];
            (kp[j] * (target[j] - state.position[j]) - kd[j] * state.velocity[j]).clamp(-e, e)
        }));
        if tau.iter().all(|t| t.is_finite()) {
            *out = ActuatorCommand::Torque(tau);
        }
    }

    /// One driver period at local time `now_us`, with the state just measured: what to
    /// apply until the next tick. Allocates the command; see [`Self::tick_into`].
    pub fn tick(&mut self, now_us: i64, state: &JointSample) -> Applied {
        let mut applied = Applied {
            command: ActuatorCommand::Disabled,
            mode: Mode::Startup,
            faults: 0,
            source_id: None,
            seq: None,
        };
        self.tick_into(now_us, state, &mut applied);
        applied
    }

    /// [`Self::tick`] into a caller-owned `Applied`, every field overwritten, whose command
    /// buffers are reused: in a steady mode this allocates nothing.
    pub fn tick_into(&mut self, now_us: i64, state: &JointSample, out: &mut Applied) {
        self.now_us = now_us;
        self.state_flags = self.check_state(state);
        if self.state_flags != 0 {
            if self.limit != Latch::Held {
                self.counters.limit_trips += 1;
            }
            self.limit = Latch::Held;
        } else if self.limit == Latch::Held {
            self.limit = Latch::AwaitCommand;
        }
        if let Some(age) = self.command_age_us(now_us) {
            if age > self.timeout_us && !self.watchdog_tripped {
                self.watchdog_tripped = true;
                self.counters.watchdog_trips += 1;
            }
        }
        let mode = self.mode_at(now_us);
        self.last_mode = mode;
        match (&self.latest, mode) {
            (Some(l), Mode::Active) => {
                out.command.copy_from(&l.command);
                (out.source_id, out.seq) = (Some(l.source_id), Some(l.seq));
                self.hold_target = None;
            }
            _ => {
                self.safe_command(mode, state, &mut out.command);
                (out.source_id, out.seq) = (None, None);
            }
        }
        out.mode = mode;
        out.faults = self.faults_at(now_us, mode);
    }

    /// Everything visible, as of the last tick.
    pub fn status(&self) -> SafetyStatus {
        SafetyStatus {
            mode: self.last_mode,
            faults: self.faults_at(self.now_us, self.last_mode),
            counters: self.counters,
            last_command_age_us: self.command_age_us(self.now_us),
            active_source: self.latest.as_ref().map(|l| l.source_id),
            session_id: self.session_id,
            last_state_seq: self.first_state.map(|_| self.last_state_seq),
            now_us: self.now_us,
        }
    }

    /// The counters alone.
    pub fn counters(&self) -> Counters {
        self.counters
    }
}
