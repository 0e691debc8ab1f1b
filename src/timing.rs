//! Clocks and loop statistics shared by every process role: wall-clock microseconds
//! (LCM's `utime` convention), a monotonic clock for deadlines, and the loop-period,
//! jitter and compute-time statistics that `status_t` reports.

use std::time::{Duration, Instant};

pub use spine_msg::now_utime;

/// A fixed-rate schedule on the monotonic clock with absolute deadlines, so that a late
/// cycle does not shift every later one.
pub struct Ticker {
    period: Duration,
    next: Instant,
    /// Cycles whose start was later than their deadline by more than one period.
    pub missed: u64,
}

impl Ticker {
    /// A schedule of `period` whose first deadline is one period from now.
    pub fn new(period: Duration) -> Ticker {
        Ticker {
            period,
            next: Instant::now() + period,
            missed: 0,
        }
    }
    /// Sleeps until the next deadline (hrtimer precision, tens of µs) and returns it. After an overrun of more than a
    /// whole period the schedule restarts from now and the overrun is counted.
    pub fn wait(&mut self) -> Instant {
        let now = Instant::now();
        if now < self.next {
            // Sleep, never spin: a spinning loop at real-time priority would keep the
            // other processes of the stack (the controller answering us) off the CPU.
            std::thread::sleep(self.next - now);
        } else if now - self.next > self.period {
            self.missed += 1;
            self.next = now;
        }
        let t = self.next;
        self.next += self.period;
        t
    }
    /// The deadline the next [`Ticker::wait`] waits for (it returns at once when that
    /// has passed).
    pub fn next_deadline(&self) -> Instant {
        self.next
    }
    /// The period between deadlines.
    pub fn period(&self) -> Duration {
        self.period
    }
}

/// Running statistics of a loop over one reporting interval.
#[derive(Clone, Debug, Default)]
pub struct LoopStats {
    nominal_us: f64,
    last: Option<Instant>,
    n_periods: u64,
    sum_period_us: f64,
    max_jitter_us: f64,
    n_compute: u64,
    sum_compute_us: f64,
    max_compute_us: f64,
    /// Cumulative count of cycles whose compute time exceeded the nominal period.
    pub missed_deadlines: u64,
}

/// One report of [`LoopStats`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LoopReport {
    /// Mean time between cycle starts, µs (0 with fewer than two).
    pub period_us_mean: f64,
    /// Largest |period − nominal period|, µs (0 for event-driven loops).
    pub jitter_us_max: f64,
    /// Mean compute time of a cycle, µs.
    pub compute_us_mean: f64,
    /// Longest compute time of a cycle, µs.
    pub compute_us_max: f64,
    /// Cycles whose compute time exceeded the nominal period, since the start (cumulative).
    pub missed_deadlines: u64,
}

impl LoopStats {
    /// `nominal_us` is the expected period (0 for event-driven loops: then jitter is the
    /// deviation from the mean period).
    pub fn new(nominal_us: f64) -> LoopStats {
        LoopStats {
            nominal_us,
            ..Default::default()
        }
    }
    /// Marks the start of a cycle.
    pub fn cycle_start(&mut self, t: Instant) {
        if let Some(prev) = self.last {
            let p = (t - prev).as_secs_f64() * 1e6;
            self.n_periods += 1;
            self.sum_period_us += p;
            if self.nominal_us > 0.0 {
                self.max_jitter_us = self.max_jitter_us.max((p - self.nominal_us).abs());
            }
        }
        self.last = Some(t);
    }
    /// Records the compute time of a cycle.
    pub fn compute(&mut self, d: Duration) {
        let us = d.as_secs_f64() * 1e6;
        self.n_compute += 1;
        self.sum_compute_us += us;
        self.max_compute_us = self.max_compute_us.max(us);
        if self.nominal_us > 0.0 && us > self.nominal_us {
            self.missed_deadlines += 1;
        }
    }
    /// Returns the interval's figures and starts a new interval (the missed-deadline
    /// count stays cumulative).
    pub fn report(&mut self) -> LoopReport {
        let mean = |s: f64, n: u64| if n == 0 { 0.0 } else { s / n as f64 };
        let r = LoopReport {
            period_us_mean: mean(self.sum_period_us, self.n_periods),
            jitter_us_max: self.max_jitter_us,
            compute_us_mean: mean(self.sum_compute_us, self.n_compute),
            compute_us_max: self.max_compute_us,
            missed_deadlines: self.missed_deadlines,
        };
        let keep_last = self.last;
        *self = LoopStats {
            nominal_us: self.nominal_us,
            missed_deadlines: self.missed_deadlines,
            last: keep_last,
            ..Default::default()
        };
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_report_means_and_resets() {
        let mut s = LoopStats::new(1000.0);
        let t0 = Instant::now();
        s.cycle_start(t0);
        s.cycle_start(t0 + Duration::from_micros(1000));
        s.cycle_start(t0 + Duration::from_micros(2300));
        s.compute(Duration::from_micros(100));
        s.compute(Duration::from_micros(1500));
        let r = s.report();
        assert!((r.period_us_mean - 1150.0).abs() < 1e-6);
        assert!((r.jitter_us_max - 300.0).abs() < 1e-6);
        assert!((r.compute_us_mean - 800.0).abs() < 1e-6);
        assert_eq!(r.missed_deadlines, 1);
        let r2 = s.report();
        assert_eq!(r2.compute_us_max, 0.0);
        assert_eq!(r2.missed_deadlines, 1);
    }
}
