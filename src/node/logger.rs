//! `spine logger`: records the bus to lcm-logger-format files without ever blocking the
//! bus. The LCM dispatch thread only copies each message into a bounded queue; a writer
//! thread filters, writes, flushes and rotates. Queue overflow is counted, never waited on.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use crossbeam_channel::{Receiver, RecvTimeoutError};

use super::{shutdown_flag, stopping, CommonOptions, Health, Heartbeat};
use crate::eventlog::LogWriter;
use crate::lcm::{Lcm, Received};
use crate::timing::{now_utime, LoopReport};

/// Default URL for the logger when neither --lcm-url nor $LCM_DEFAULT_URL is set: the
/// default group with a 4 MiB kernel receive buffer, which measured lossless at
/// 10 channels x 1 kHz where the 200 KiB default loses about 3 %.
pub const LOGGER_DEFAULT_URL: &str = "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4194304";

/// `spine logger`: what is recorded, where, and how files are split.
#[derive(Debug, Clone)]
pub struct LoggerOptions {
    /// Output file. With --split-mb or --rotate-s, files are OUT.000, OUT.001, …
    pub out: PathBuf,
    /// Append to OUT if it exists (a respawned logger continues its run's log).
    pub append: bool,
    /// Overwrite OUT if it exists. Without --append or --force an existing OUT is kept
    /// and the log goes to the first free OUT.1, OUT.2, … (as lcm-logger's --increment).
    pub force: bool,
    /// Record only channels matching this regex (matched against the whole name).
    pub channels: String,
    /// Record the channels that do NOT match --channels.
    pub invert: bool,
    /// Start a new file after this many MiB (> 0 and ≤ 1048576, i.e. 1 TiB).
    pub split_mb: Option<f64>,
    /// Start a new file after this many seconds.
    pub rotate_s: Option<f64>,
    /// Flush to the OS at least this often, ms (bounds what a kill -9 can lose; 1 to
    /// 3600000).
    pub flush_ms: u64,
    /// Messages buffered between the bus and the disk before drops are counted (1 to
    /// 10000000).
    pub queue: usize,
    /// Robot name, for the status channel prefix.
    pub robot: String,
    /// Bus, prefix, source id, run length and heartbeat.
    pub common: CommonOptions,
}

/// Counters shared between the writer thread and the heartbeat.
#[derive(Default, Debug)]
pub struct LoggerCounters {
    /// Messages written to the log.
    pub written: AtomicU64,
    /// Messages received but not selected by the channel filter.
    pub filtered: AtomicU64,
    /// Bytes of message data written.
    pub bytes: AtomicU64,
    /// Log files opened (more than 1 after splits or rotations).
    pub files: AtomicU64,
    /// Writes that failed (the message is lost; the logger goes on).
    pub write_errors: AtomicU64,
}

struct Rotation {
    base: PathBuf,
    existing: Existing,
    split_bytes: Option<u64>,
    rotate: Option<Duration>,
    index: u32,
}

impl Rotation {
    fn rotating(&self) -> bool {
        self.split_bytes.is_some() || self.rotate.is_some()
    }
    fn next_path(&mut self) -> PathBuf {
        let p = if self.rotating() {
            let mut s = self.base.clone().into_os_string();
            s.push(format!(".{:03}", self.index));
            PathBuf::from(s)
        } else {
            self.base.clone()
        };
        self.index += 1;
        p
    }
}

/// What to do with an output file that already exists.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Existing {
    Append,
    Overwrite,
    Increment,
}

/// The first of `path`, `path.1`, `path.2`, … that does not exist.
fn free_name(path: &Path) -> PathBuf {
    if !path.exists() {
        return path.to_owned();
    }
    (1u32..)
        .map(|i| {
            let mut s = path.as_os_str().to_owned();
            s.push(format!(".{i}"));
            PathBuf::from(s)
        })
        .find(|p| !p.exists())
        .unwrap_or_else(|| path.to_owned())
}

fn open(
    path: &Path,
    existing: Existing,
) -> anyhow::Result<(PathBuf, LogWriter<std::io::BufWriter<std::fs::File>>)> {
    if let Some(dir) = path.parent() {
        if !dir.as_os_str().is_empty() && !dir.is_dir() {
            // a respawned logger on another host may find no run folder yet: made, and said
            eprintln!(
                "spine logger: {} does not exist; creating it for the log",
                dir.display()
            );
            std::fs::create_dir_all(dir)
                .with_context(|| format!("creating log folder {}", dir.display()))?;
        }
    }
    let (p, w) = match existing {
        Existing::Append => (path.to_owned(), LogWriter::append(path)),
        Existing::Overwrite => (path.to_owned(), LogWriter::create(path)),
        Existing::Increment => {
            let p = free_name(path);
            if p != path {
                eprintln!(
                    "spine logger: {} exists; writing {} (use --append or --force)",
                    path.display(),
                    p.display()
                );
            }
            let w = LogWriter::create(&p);
            (p, w)
        }
    };
    let w = w.with_context(|| format!("opening log file {}", p.display()))?;
    Ok((p, w))
}

/// The writer loop: runs until the queue is closed and drained.
fn writer_loop(
    rx: Receiver<Received<Vec<u8>>>,
    filter: regex::Regex,
    invert: bool,
    mut rot: Rotation,
    first: (PathBuf, LogWriter<std::io::BufWriter<std::fs::File>>),
    flush: Duration,
    counters: Arc<LoggerCounters>,
) -> anyhow::Result<Vec<PathBuf>> {
    let mut paths = vec![first.0];
    let mut w = first.1;
    counters.files.store(1, Ordering::Relaxed);
    let mut file_started = Instant::now();
    let mut last_flush = Instant::now();
    loop {
        let item = match rx.recv_timeout(flush) {
            Ok(m) => Some(m),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        if let Some(m) = item {
            if filter.is_match(&m.channel) == invert {
                counters.filtered.fetch_add(1, Ordering::Relaxed);
            } else {
                let need_rotate = rot.split_bytes.is_some_and(|b| w.bytes_written() >= b)
                    || rot.rotate.is_some_and(|d| file_started.elapsed() >= d);
                if need_rotate {
                    w.flush().context("flushing log before rotation")?;
                    let p = rot.next_path();
                    let (p, nw) = open(&p, rot.existing)?;
                    w = nw;
                    paths.push(p);
                    counters.files.fetch_add(1, Ordering::Relaxed);
                    file_started = Instant::now();
                }
                match w.write_event(m.recv_utime, &m.channel, &m.msg) {
                    Ok(()) => {
                        counters.written.fetch_add(1, Ordering::Relaxed);
                        counters.bytes.fetch_add(
                            (28 + m.channel.len() + m.msg.len()) as u64,
                            Ordering::Relaxed,
                        );
                    }
                    Err(e) => {
                        counters.write_errors.fetch_add(1, Ordering::Relaxed);
                        if counters.write_errors.load(Ordering::Relaxed) == 1 {
                            eprintln!("spine logger: write error: {e}");
                        }
                    }
                }
            }
        }
        if last_flush.elapsed() >= flush {
            if let Err(e) = w.flush() {
                eprintln!("spine logger: flush error: {e}");
            }
            last_flush = Instant::now();
        }
    }
    w.flush().context("final flush")?;
    Ok(paths)
}

/// `spine logger`: records the selected channels until stopped.
pub fn run(args: &LoggerOptions) -> anyhow::Result<()> {
    let anchored = format!("^(?:{})$", args.channels);
    let filter = regex::Regex::new(&anchored)
        .with_context(|| format!("--channels {:?} is not a valid regex", args.channels))?;
    if args.queue == 0 {
        anyhow::bail!("--queue must be at least 1");
    }
    let split_bytes = match args.split_mb {
        Some(mb) if mb.is_finite() && mb > 0.0 => Some((mb * 1024.0 * 1024.0) as u64),
        Some(mb) => anyhow::bail!("--split-mb must be a positive number of MiB, got {mb}"),
        None => None,
    };
    let rotate = match args.rotate_s {
        Some(s) if s.is_finite() && s > 0.0 => Some(Duration::from_secs_f64(s)),
        Some(s) => anyhow::bail!("--rotate-s must be a positive number of seconds, got {s}"),
        None => None,
    };
    let stop = shutdown_flag()?;
    let url = args
        .common
        .lcm_url
        .clone()
        .or_else(|| std::env::var("LCM_DEFAULT_URL").ok())
        .unwrap_or_else(|| LOGGER_DEFAULT_URL.to_owned());
    let mut lcm = Lcm::new(Some(&url))?;
    let (sub, rx) = lcm.subscribe_raw_channel(".*", args.queue)?;
    lcm.set_queue_capacity(&sub, args.queue)?;

    let counters = Arc::new(LoggerCounters::default());
    let existing = if args.append {
        Existing::Append
    } else if args.force {
        Existing::Overwrite
    } else {
        Existing::Increment
    };
    let mut rot = Rotation {
        base: args.out.clone(),
        existing,
        split_bytes,
        rotate,
        index: 0,
    };
    // open the first file now, so that a bad path fails before anything is recorded
    let first_path = rot.next_path();
    let first = open(&first_path, existing)?;
    let flush = Duration::from_millis(args.flush_ms.max(1));
    let wc = Arc::clone(&counters);
    let invert = args.invert;
    let writer = std::thread::Builder::new()
        .name("logger-writer".into())
        .spawn(move || writer_loop(rx, filter, invert, rot, first, flush, wc))?;

    let channels = args.common.channels(&args.robot);
    let mut hb = Heartbeat::new(
        lcm.publisher(),
        &channels,
        "logger",
        "logger",
        args.common.source_id(),
        args.common.status_hz,
    );
    let started = Instant::now();
    let deadline = args.common.duration_s.map(Duration::from_secs_f64);
    while !stopping(&stop) && deadline.is_none_or(|d| started.elapsed() < d) {
        lcm.handle_timeout(Duration::from_millis(20))?;
        let now = now_utime();
        if hb.due(now) {
            let st = sub.stats();
            let c = &*counters;
            let _ = hb.publish(
                now,
                &Health::ok(1, "recording"),
                &LoopReport::default(),
                &[
                    ("received", st.received() as i64),
                    ("dropped_queue_full", st.dropped() as i64),
                    ("written", c.written.load(Ordering::Relaxed) as i64),
                    ("filtered", c.filtered.load(Ordering::Relaxed) as i64),
                    ("bytes", c.bytes.load(Ordering::Relaxed) as i64),
                    ("files", c.files.load(Ordering::Relaxed) as i64),
                    (
                        "write_errors",
                        c.write_errors.load(Ordering::Relaxed) as i64,
                    ),
                ],
            );
        }
    }
    // Drain what liblcm already queued, then close the queue so the writer finishes.
    let _ = lcm.handle_pending();
    let received = sub.stats().received();
    let dropped = sub.stats().dropped();
    lcm.unsubscribe(&sub);
    let paths = writer
        .join()
        .map_err(|_| anyhow::anyhow!("logger writer thread panicked"))??;
    eprintln!(
        "spine logger: {} messages received, {} written, {} dropped (queue full), {} filtered, into {}",
        received,
        counters.written.load(Ordering::Relaxed),
        dropped,
        counters.filtered.load(Ordering::Relaxed),
        paths
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}
