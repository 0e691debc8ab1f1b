//! The timing loops and statistics that `spine bench` (`src/cmd/bench/`) and the
//! workspace crates' benches (`controllers/benches/laws.rs`, `sim/benches/realtime.rs`)
//! share, so that every figure of BENCHMARKS.md is measured and summarised the same way.
//!
//! * [`timing`]: batches of calls timed as a whole (ns per call) after an untimed
//!   warm-up, wall and on-CPU time of one run, best-of-N runs, and the rotating order in
//!   which interleaved implementations take turns within a round.
//! * [`stats`]: medians and quantiles that skip lost (non-finite) samples, best-of-N, and
//!   element-wise pairs (same-round ratios, sums, differences).
//!
//! Standard library only, no unsafe code.

#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod stats;
pub mod timing;

pub use stats::{
    best, differences, highest, lost, median, median_mean, quantile, quantile_rounded, ratios,
    sorted, sums,
};
pub use timing::{
    batches, best_of, cpu_time_s, ns_per, permutation, rotation, timed, try_batches, try_ns_per,
    Stopwatch, WallCpu,
};
