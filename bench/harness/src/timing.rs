//! Timing loops: batches of calls timed as a whole, wall and on-CPU time of a run,
//! best-of-N, and the order in which interleaved implementations take turns.
//!
//! A batch is timed as a whole with [`Instant`] and divided by its length, so the clock's
//! cost is paid once per batch, not once per call; the body gets the call's index within
//! its batch (0 …), to vary its input so that nothing is hoisted out of the loop.

use std::convert::Infallible;
use std::time::Instant;

/// Runs `f`, which makes `n` calls, and returns its result with the wall time per call,
/// ns.
pub fn ns_per<R>(n: usize, f: impl FnOnce() -> R) -> (R, f64) {
    let t0 = Instant::now();
    let r = f();
    (r, t0.elapsed().as_nanos() as f64 / n as f64)
}

/// [`ns_per`] of a fallible `f`: its error as soon as it fails, otherwise the wall time
/// per call, ns.
pub fn try_ns_per<E>(n: usize, f: impl FnOnce() -> Result<(), E>) -> Result<f64, E> {
    let (r, ns) = ns_per(n, f);
    r.map(|()| ns)
}

/// `warmup` untimed calls of `body` (indices `0..warmup`), then `reps` timed batches of
/// `iters` calls (indices `0..iters` in each): ns per call of each batch, in order.
pub fn batches(warmup: usize, iters: usize, reps: usize, mut body: impl FnMut(usize)) -> Vec<f64> {
    let r = try_batches(warmup, iters, reps, |k| {
        body(k);
        Ok::<(), Infallible>(())
    });
    match r {
        Ok(v) => v,
        Err(e) => match e {},
    }
}

/// [`batches`] of a fallible `body`: its first error stops the loop and is returned.
pub fn try_batches<E>(
    warmup: usize,
    iters: usize,
    reps: usize,
    mut body: impl FnMut(usize) -> Result<(), E>,
) -> Result<Vec<f64>, E> {
    for k in 0..warmup {
        body(k)?;
    }
    let mut v = Vec::with_capacity(reps);
    for _ in 0..reps {
        v.push(try_ns_per(iters, || (0..iters).try_for_each(&mut body))?);
    }
    Ok(v)
}

/// The order of round `round` among `n` interleaved implementations (or cases):
/// `(round + k) % n` for `k` in `0..n`, so that each goes first in turn and the machine's
/// load drifts over all alike.
pub fn rotation(round: usize, n: usize) -> impl Iterator<Item = usize> {
    (0..n).map(move |k| (round + k) % n)
}

/// The `k`-th (modulo `N!`) of the `N!` orders of `0..N`, lexicographically: going
/// through `k = 0, 1, …` puts every item in every position equally often, and after
/// every other item equally often.
pub fn permutation<const N: usize>(k: usize) -> [usize; N] {
    let mut left: Vec<usize> = (0..N).collect();
    let mut out = [0; N];
    let mut code = k % (1..=N).product::<usize>();
    for (i, slot) in out.iter_mut().enumerate() {
        let f = (1..N - i).product::<usize>(); // (N - i - 1)!
        *slot = left.remove(code / f);
        code %= f;
    }
    out
}

/// On-CPU time of the calling thread, s, from `/proc/thread-self/schedstat` (Linux);
/// `None` where that cannot be read. On a shared machine wall time includes waiting for
/// a core and on-CPU time does not, but the kernel may advance it in whole scheduler
/// ticks (4 ms on the benchmark machine), too coarse for runs of tens of ms.
pub fn cpu_time_s() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// Wall and on-CPU seconds of one run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallCpu {
    /// Wall-clock seconds.
    pub wall_s: f64,
    /// On-CPU seconds of the thread ([`cpu_time_s`]); the wall time where that cannot be
    /// read.
    pub cpu_s: f64,
}

/// Wall and on-CPU time since [`Stopwatch::start`].
#[derive(Clone, Copy, Debug)]
pub struct Stopwatch {
    cpu: Option<f64>,
    wall: Instant,
}

impl Stopwatch {
    /// Reads both clocks (on-CPU first, wall last, so that the wall time encloses the
    /// on-CPU time).
    pub fn start() -> Stopwatch {
        Stopwatch {
            cpu: cpu_time_s(),
            wall: Instant::now(),
        }
    }

    /// Wall and on-CPU seconds since [`Stopwatch::start`] (wall first).
    pub fn stop(&self) -> WallCpu {
        let wall_s = self.wall.elapsed().as_secs_f64();
        let cpu_s = match (self.cpu, cpu_time_s()) {
            (Some(a), Some(b)) => b - a,
            _ => wall_s,
        };
        WallCpu { wall_s, cpu_s }
    }
}

/// Runs `f` and returns its result with its wall and on-CPU time.
pub fn timed<R>(f: impl FnOnce() -> R) -> (R, WallCpu) {
    let sw = Stopwatch::start();
    let r = f();
    (r, sw.stop())
}

/// Best (least-disturbed) of `reps` runs: the smallest wall and the smallest on-CPU time
/// ([`best`](crate::stats::best) of each; NaN for `reps = 0`).
pub fn best_of(reps: usize, mut run: impl FnMut() -> WallCpu) -> WallCpu {
    let v: Vec<WallCpu> = (0..reps).map(|_| run()).collect();
    let wall: Vec<f64> = v.iter().map(|r| r.wall_s).collect();
    let cpu: Vec<f64> = v.iter().map(|r| r.cpu_s).collect();
    WallCpu {
        wall_s: crate::stats::best(&wall),
        cpu_s: crate::stats::best(&cpu),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    #[test]
    fn batches_warm_up_untimed_then_time_each_batch() {
        let mut calls = Vec::new();
        let v = batches(3, 4, 2, |k| calls.push(k));
        assert_eq!(v.len(), 2);
        assert!(v.iter().all(|x| x.is_finite() && *x >= 0.0));
        assert_eq!(calls, [0, 1, 2, 0, 1, 2, 3, 0, 1, 2, 3]);
        assert!(batches(0, 5, 0, |_| ()).is_empty());
    }

    #[test]
    fn try_batches_stops_at_the_first_error() {
        let mut n = 0;
        let r = try_batches(1, 10, 3, |k| {
            n += 1;
            if n == 5 {
                Err(k)
            } else {
                Ok(())
            }
        });
        // one warm-up call, then the fourth call of the first batch (index 3) fails
        assert_eq!(r, Err(3));
        assert_eq!(n, 5);
        assert_eq!(
            try_batches(0, 2, 2, |_| Ok::<(), ()>(())).map(|v| v.len()),
            Ok(2)
        );
    }

    #[test]
    fn ns_per_divides_by_the_calls() {
        let (r, ns) = ns_per(1000, || {
            std::thread::sleep(std::time::Duration::from_millis(2));
            7
        });
        assert_eq!(r, 7);
        assert!(ns >= 2000.0, "{ns}");
        assert_eq!(try_ns_per(1, || Err::<(), _>("no")), Err("no"));
    }

    #[test]
    fn rotation_lets_each_go_first_in_turn() {
        let orders: Vec<Vec<usize>> = (0..4).map(|r| rotation(r, 3).collect()).collect();
        assert_eq!(orders, [[0, 1, 2], [1, 2, 0], [2, 0, 1], [0, 1, 2]]);
        assert_eq!(rotation(5, 1).collect::<Vec<_>>(), [0]);
        assert_eq!(rotation(5, 0).count(), 0);
    }

    #[test]
    fn orders_are_the_24_permutations() {
        let all: HashSet<[usize; 4]> = (0..24).map(permutation::<4>).collect();
        assert_eq!(all.len(), 24);
        for o in &all {
            let mut s = *o;
            s.sort_unstable();
            assert_eq!(s, [0, 1, 2, 3]);
        }
        assert_eq!(permutation::<4>(0), [0, 1, 2, 3]);
        assert_eq!(permutation::<4>(1), [0, 1, 3, 2]);
        assert_eq!(permutation::<4>(23), [3, 2, 1, 0]);
        assert_eq!(permutation::<4>(24), [0, 1, 2, 3]);
        assert_eq!(permutation::<3>(3), [1, 2, 0]);
        assert_eq!(permutation::<1>(5), [0]);
        assert_eq!(permutation::<0>(5), []);
    }

    #[test]
    fn timed_runs_report_wall_and_cpu() {
        let (r, t) = timed(|| (0..1000u64).sum::<u64>());
        assert_eq!(r, 499_500);
        assert!(t.wall_s >= 0.0 && t.cpu_s >= 0.0);
        let mut walls = [3.0, 1.0, 2.0].into_iter();
        let mut cpus = [1.0, 2.0, 0.5].into_iter();
        let b = best_of(3, || WallCpu {
            wall_s: walls.next().unwrap_or(f64::NAN),
            cpu_s: cpus.next().unwrap_or(f64::NAN),
        });
        assert_eq!(
            b,
            WallCpu {
                wall_s: 1.0,
                cpu_s: 0.5
            }
        );
        assert!(best_of(0, || unreachable!()).wall_s.is_nan());
    }
}
