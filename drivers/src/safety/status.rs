//! What the supervisor reports: its mode, fault bits, counters, per-command verdicts and
//! the per-tick applied command. The driver copies [`SafetyStatus`] into `status_t`.

use spine_sim::ActuatorCommand;

/// The supervisor's mode. Every mode but `Active` applies the safe command (or, for
/// `Disabled`, zero torque). Listed with the wire code `status_t.mode` should carry.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Mode {
    /// 0: no valid command yet in this run.
    Startup,
    /// 1: applying the latest accepted command.
    Active,
    /// 2: the latest accepted command is older than N periods.
    SafeWatchdog,
    /// 3: e-stop asserted, or released but no fresh command since.
    SafeEstop,
    /// 4: a measured position/velocity left its limits (or the state was invalid);
    /// latched until the state is back inside AND a fresh command arrives.
    SafeLimit,
    /// 5: two sources commanded within the watchdog window. Held while both count as
    /// live (each for one watchdog window after its last command) plus
    /// `conflict_latch_us`, then until a fresh command from a now-single source.
    SafeConflict,
    /// 6: the driver is disabled (zero torque) until enabled AND a fresh command arrives.
    Disabled,
}

impl Mode {
    /// The wire code (see the variant docs).
    pub fn code(self) -> i32 {
        match self {
            Mode::Startup => 0,
            Mode::Active => 1,
            Mode::SafeWatchdog => 2,
            Mode::SafeEstop => 3,
            Mode::SafeLimit => 4,
            Mode::SafeConflict => 5,
            Mode::Disabled => 6,
        }
    }

    /// Lower-case name for `status_t.mode_name`.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Startup => "startup",
            Mode::Active => "active",
            Mode::SafeWatchdog => "safe-watchdog",
            Mode::SafeEstop => "safe-estop",
            Mode::SafeLimit => "safe-limit",
            Mode::SafeConflict => "safe-conflict",
            Mode::Disabled => "disabled",
        }
    }

    /// True for every mode that does not apply the controller's command.
    pub fn is_safe(self) -> bool {
        self != Mode::Active
    }
}

/// Fault bits of `SafetyStatus::faults` (and `status_t.faults`). Several can be set at once;
/// the mode says which one decides what is applied.
pub mod faults {
    /// No valid command yet in this run (start-up guard).
    pub const STARTUP: u32 = 1 << 0;
    /// The latest accepted command is older than N periods.
    pub const WATCHDOG: u32 = 1 << 1;
    /// E-stop asserted and not released.
    pub const ESTOP_LATCHED: u32 = 1 << 2;
    /// E-stop released; waiting for a fresh command.
    pub const ESTOP_AWAIT_COMMAND: u32 = 1 << 3;
    /// Limit latch active (SafeLimit).
    pub const LIMIT_LATCHED: u32 = 1 << 4;
    /// Measured position outside its window at the last tick.
    pub const POSITION_LIMIT: u32 = 1 << 5;
    /// Measured |velocity| above its limit at the last tick.
    pub const VELOCITY_LIMIT: u32 = 1 << 6;
    /// Measured state non-finite or of the wrong dimension at the last tick.
    pub const STATE_INVALID: u32 = 1 << 7;
    /// Conflict latch active (SafeConflict).
    pub const CONFLICT: u32 = 1 << 8;
    /// The command being applied had values clamped to the limits.
    pub const EFFORT_CLAMPED: u32 = 1 << 9;
    /// The most recent incoming command was rejected.
    pub const LAST_REJECTED: u32 = 1 << 10;
    /// The driver is disabled (or re-enabled and waiting for a fresh command).
    pub const DISABLED: u32 = 1 << 11;

    /// Every bit with its name, in bit order.
    pub const ALL: [(u32, &str); 12] = [
        (STARTUP, "STARTUP"),
        (WATCHDOG, "WATCHDOG"),
        (ESTOP_LATCHED, "ESTOP_LATCHED"),
        (ESTOP_AWAIT_COMMAND, "ESTOP_AWAIT_COMMAND"),
        (LIMIT_LATCHED, "LIMIT_LATCHED"),
        (POSITION_LIMIT, "POSITION_LIMIT"),
        (VELOCITY_LIMIT, "VELOCITY_LIMIT"),
        (STATE_INVALID, "STATE_INVALID"),
        (CONFLICT, "CONFLICT"),
        (EFFORT_CLAMPED, "EFFORT_CLAMPED"),
        (LAST_REJECTED, "LAST_REJECTED"),
        (DISABLED, "DISABLED"),
    ];

    /// Names of the bits set in `bits`, for logs and `spine` tools.
    pub fn names(bits: u32) -> Vec<&'static str> {
        ALL.iter()
            .filter(|(b, _)| bits & b != 0)
            .map(|(_, n)| *n)
            .collect()
    }
}

/// Monotonic event counters since the supervisor was created.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Commands that passed every check and became the latest command.
    pub accepted: u64,
    /// Dropped: a NaN or Inf in values, k4 or qdd_ref.
    pub rejected_nan: u64,
    /// Dropped: seq not above the source's last accepted seq, or answering a state
    /// older than `max_answer_lag`.
    pub rejected_stale: u64,
    /// Dropped: wrong number of values (or k4 / qdd_ref).
    pub rejected_dim: u64,
    /// Dropped by the start-up guard: wrong session, before the first state, or
    /// answering a state never published in this run.
    pub rejected_startup: u64,
    /// Dropped: source not in `accept_sources`.
    pub rejected_source: u64,
    /// Dropped: unknown mode code, or a mode this driver has no limit configured for.
    pub rejected_mode: u64,
    /// Dropped: a finite value that no clamp can make meaningful (negative K4).
    pub rejected_range: u64,
    /// Dropped because a conflict was active or was detected by this command.
    pub rejected_conflict: u64,
    /// Accepted commands that had at least one value clamped.
    pub clamped: u64,
    /// Times the latest accepted command aged past the watchdog.
    pub watchdog_trips: u64,
    /// Conflict episodes (a second live source seen while not already in conflict).
    pub conflicts: u64,
    /// E-stop assertions (rising edges).
    pub estops: u64,
    /// Limit latch trips (position, velocity or invalid state).
    pub limit_trips: u64,
    /// Sources that came back with a lower seq after being silent longer than the
    /// watchdog, and were accepted as restarted.
    pub source_restarts: u64,
}

impl Counters {
    /// Every counter with its name, for `status_t.counter_names` / `counter_values`.
    pub fn named(&self) -> [(&'static str, u64); 15] {
        [
            ("accepted", self.accepted),
            ("rejected_nan", self.rejected_nan),
            ("rejected_stale", self.rejected_stale),
            ("rejected_dim", self.rejected_dim),
            ("rejected_startup", self.rejected_startup),
            ("rejected_source", self.rejected_source),
            ("rejected_mode", self.rejected_mode),
            ("rejected_range", self.rejected_range),
            ("rejected_conflict", self.rejected_conflict),
            ("clamped", self.clamped),
            ("watchdog_trips", self.watchdog_trips),
            ("conflicts", self.conflicts),
            ("estops", self.estops),
            ("limit_trips", self.limit_trips),
            ("source_restarts", self.source_restarts),
        ]
    }
}

/// Everything the supervisor exposes, as of the last tick.
#[derive(Clone, Debug, PartialEq)]
pub struct SafetyStatus {
    /// The mode decided at the last tick.
    pub mode: Mode,
    /// Bitwise OR of [`faults`] constants.
    pub faults: u32,
    /// Event counters since the supervisor was created.
    pub counters: Counters,
    /// Age of the latest accepted command at the last tick, µs; `None` before the first.
    pub last_command_age_us: Option<i64>,
    /// Source of the latest accepted command.
    pub active_source: Option<i64>,
    /// This run's session id.
    pub session_id: i64,
    /// Newest state seq the driver has reported publishing.
    pub last_state_seq: Option<i64>,
    /// Time of the last tick, µs (driver's monotonic clock).
    pub now_us: i64,
}

impl SafetyStatus {
    /// A human-readable reason for the mode, for `status_t.reason`.
    pub fn reason(&self) -> String {
        let what = match self.mode {
            Mode::Startup => "no valid command yet in this run",
            Mode::Active => "applying the latest command",
            Mode::SafeWatchdog => "command watchdog expired",
            Mode::SafeEstop if self.faults & faults::ESTOP_LATCHED != 0 => "e-stop latched",
            Mode::SafeEstop => "e-stop released; waiting for a fresh command",
            Mode::SafeLimit => "state limit latched",
            Mode::SafeConflict => "two command sources at once",
            Mode::Disabled => "driver disabled",
        };
        let bits = faults::names(self.faults);
        if bits.is_empty() {
            what.to_string()
        } else {
            format!("{what} [{}]", bits.join(","))
        }
    }
}

/// Why a command was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rejection {
    /// Start-up guard: the command's session id is not this run's.
    WrongSession,
    /// Start-up guard: received before the driver published its first state.
    BeforeFirstState,
    /// Start-up guard: answers a state seq never published in this run.
    UnpublishedState,
    /// Not in `accept_sources`.
    SourceNotAccepted,
    /// A NaN or Inf somewhere.
    NonFinite,
    /// Unknown or unsupported mode, or no limit configured for it.
    UnsupportedMode,
    /// Wrong vector length.
    Dimension,
    /// A negative K4.
    OutOfRange,
    /// seq ≤ the source's last accepted seq.
    Stale,
    /// Answers a state older than `max_answer_lag` states.
    AnswerTooOld,
    /// A second source within the watchdog window, or a conflict latch active.
    Conflict,
}

/// The supervisor's answer to one incoming command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Validated and stored as the latest command. Whether it is applied is decided at each
    /// tick (not while e-stopped, limited, in conflict or disabled). `clamped`: some values
    /// were limited. `restart`: the source was taken to have restarted (seq went back
    /// after a silence longer than the watchdog).
    Accepted {
        /// Some values were limited to the configured bounds.
        clamped: bool,
        /// The source was taken to have restarted.
        restart: bool,
    },
    /// Dropped and counted; nothing else changed.
    Rejected(Rejection),
}

impl Verdict {
    /// Whether the command was accepted (clamped or not).
    pub fn is_accepted(self) -> bool {
        matches!(self, Verdict::Accepted { .. })
    }
}

/// What to apply for one period, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Applied {
    /// Always finite and within the configured limits.
    pub command: ActuatorCommand,
    /// The mode this period: `Active` applies the latest command, any other the safe one.
    pub mode: Mode,
    /// Bitwise OR of [`faults`] constants, as of this tick.
    pub faults: u32,
    /// The source id of the command applied, when `mode == Active`.
    pub source_id: Option<i64>,
    /// The `seq` of the command applied, when `mode == Active`.
    pub seq: Option<i64>,
}
