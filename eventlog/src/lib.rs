//! LCM event logs in the lcm-logger format, read and written in pure Rust.
//!
//! Each event is: magic `0xEDA1DA01` (u32), event number (i64), timestamp in µs since
//! the UNIX epoch (i64), channel length (i32), data length (i32), the channel bytes (no
//! NUL) and the data bytes, all integers big-endian. This is the format of liblcm's
//! `lcm_eventlog_*`, `lcm-logger` and `lcm-logplayer`.
//!
//! The reader never panics on a damaged file: a truncated tail or garbage between events
//! is recorded as [`Damage`] and, by default, the reader scans forward to the next magic
//! and carries on, so everything before and after the damage is still read. An event
//! that is not followed by another event (or the end of the file) while a valid header
//! starts inside its claimed extent was cut short (e.g. a log appended to after a
//! crash): its header is reported as garbage and reading resumes at the inner header.

#![forbid(unsafe_code)]

use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Write};
use std::path::Path;

/// The event magic number.
pub const MAGIC: u32 = 0xEDA1_DA01;
/// Size of the fixed event header in bytes.
pub const HEADER_LEN: usize = 4 + 8 + 8 + 4 + 4;
/// Longest channel name accepted when reading (liblcm's own limit is 63 bytes).
pub const MAX_CHANNEL_LEN: usize = 1024;
/// Largest event payload accepted when reading: liblcm's LCM_MAX_MESSAGE_SIZE.
pub const MAX_DATA_LEN: usize = 1 << 28;

/// One logged event.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LogEvent {
    /// Event number: 0 for the first event a writer wrote, then counting up.
    pub eventnum: i64,
    /// Receive time, microseconds since the UNIX epoch.
    pub utime: i64,
    /// The LCM channel the message was received on.
    pub channel: String,
    /// The message bytes, exactly as published.
    pub data: Vec<u8>,
}

/// Damage found while reading a log.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Damage {
    /// The file ends inside an event that started at `offset`.
    Truncated {
        /// File offset of the incomplete event's header.
        offset: u64,
    },
    /// Bytes at `offset` are not an event header; `skipped` bytes were passed over
    /// before the next valid header (or the end of the file).
    Garbage {
        /// File offset of the first byte that is not an event header.
        offset: u64,
        /// Number of bytes passed over.
        skipped: u64,
    },
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Damage::Truncated { offset } => {
                write!(f, "log ends mid-event (event started at byte {offset})")
            }
            Damage::Garbage { offset, skipped } => {
                write!(f, "{skipped} bytes of garbage at byte {offset} skipped")
            }
        }
    }
}

/// Parses an event header at the start of `b`: (eventnum, utime, chan_len, data_len).
fn parse_header(b: &[u8]) -> Option<(i64, i64, usize, usize)> {
    let h = b.get(..HEADER_LEN)?;
    let magic = u32::from_be_bytes([h[0], h[1], h[2], h[3]]);
    if magic != MAGIC {
        return None;
    }
    let be64 = |s: &[u8]| {
        let mut a = [0u8; 8];
        a.copy_from_slice(s);
        i64::from_be_bytes(a)
    };
    let be32 = |s: &[u8]| i32::from_be_bytes([s[0], s[1], s[2], s[3]]);
    let eventnum = be64(&h[4..12]);
    let utime = be64(&h[12..20]);
    let chan_len = usize::try_from(be32(&h[20..24])).ok()?;
    let data_len = usize::try_from(be32(&h[24..28])).ok()?;
    if chan_len == 0 || chan_len > MAX_CHANNEL_LEN || data_len > MAX_DATA_LEN {
        return None;
    }
    Some((eventnum, utime, chan_len, data_len))
}

/// Reads events from an lcm-logger file.
pub struct LogReader<R: Read> {
    r: R,
    /// Bytes read from `r` but not yet consumed.
    buf: Vec<u8>,
    start: usize,
    /// File offset of `buf[start]`.
    offset: u64,
    eof: bool,
    resync: bool,
    damage: Vec<Damage>,
}

impl LogReader<BufReader<File>> {
    /// Opens a log file.
    pub fn open(path: &Path) -> io::Result<Self> {
        let f = File::open(path)?;
        Ok(LogReader::new(BufReader::with_capacity(1 << 16, f)))
    }
}

impl<R: Read> LogReader<R> {
    /// A reader over `r`, which must be positioned at the start of a log. It resyncs
    /// past damage (see [`LogReader::resync`]) unless told otherwise.
    pub fn new(r: R) -> Self {
        LogReader {
            r,
            buf: Vec::with_capacity(1 << 16),
            start: 0,
            offset: 0,
            eof: false,
            resync: true,
            damage: Vec::new(),
        }
    }

    /// With `false`, the reader stops at the first damage instead of scanning on.
    pub fn resync(mut self, on: bool) -> Self {
        self.resync = on;
        self
    }

    /// Damage seen so far.
    pub fn damage(&self) -> &[Damage] {
        &self.damage
    }

    /// Byte offset of the next unread byte.
    pub fn offset(&self) -> u64 {
        self.offset
    }

    /// Ensures at least `n` unconsumed bytes are buffered, unless the file ends first.
    fn fill(&mut self, n: usize) -> io::Result<bool> {
        while self.buf.len() - self.start < n {
            if self.eof {
                return Ok(false);
            }
            if self.start > 0 && self.start * 2 > self.buf.len() {
                self.buf.drain(..self.start);
                self.start = 0;
            }
            let old = self.buf.len();
            // Grow by at most 1 MiB per read: a header may claim up to MAX_DATA_LEN bytes,
            // and zero-filling that much up front let a 28-byte file cost 256 MiB (fuzzing).
            let want = (n - (old - self.start)).clamp(1 << 16, 1 << 20);
            self.buf.resize(old + want, 0);
            let got = loop {
                match self.r.read(&mut self.buf[old..]) {
                    Ok(k) => break k,
                    Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                    Err(e) => {
                        self.buf.truncate(old);
                        return Err(e);
                    }
                }
            };
            self.buf.truncate(old + got);
            if got == 0 {
                self.eof = true;
            }
        }
        Ok(true)
    }

    fn consume(&mut self, n: usize) {
        self.start += n;
        self.offset += n as u64;
    }

    fn avail(&self) -> &[u8] {
        &self.buf[self.start..]
    }

    /// Parses a header at the current position: (eventnum, utime, chan_len, data_len).
    fn header(&self) -> Option<(i64, i64, usize, usize)> {
        parse_header(self.avail())
    }

    /// Skips forward to the next plausible header; records the garbage.
    fn skip_garbage(&mut self) -> io::Result<()> {
        let offset = self.offset;
        let mut skipped = 0u64;
        loop {
            self.consume(1);
            skipped += 1;
            // find the next magic byte pattern in what is buffered
            if !self.fill(HEADER_LEN)? {
                let rest = self.avail().len();
                self.consume(rest);
                skipped += rest as u64;
                break;
            }
            let m = MAGIC.to_be_bytes();
            match self.avail().windows(4).position(|w| w == m) {
                Some(0) => {
                    if self.header().is_some() {
                        break;
                    }
                }
                Some(p) => {
                    self.consume(p - 1);
                    skipped += (p - 1) as u64;
                }
                None => {
                    let k = self.avail().len().saturating_sub(4);
                    if k > 0 {
                        self.consume(k - 1);
                        skipped += (k - 1) as u64;
                    }
                }
            }
        }
        self.damage.push(Damage::Garbage { offset, skipped });
        Ok(())
    }

    /// Reads the next event. `Ok(None)` at the end of the file, or at the first damage
    /// when resync is off. I/O errors are returned as errors.
    pub fn next_event(&mut self) -> io::Result<Option<LogEvent>> {
        loop {
            if !self.fill(HEADER_LEN)? {
                if !self.avail().is_empty() {
                    let offset = self.offset;
                    let rest = self.avail().len();
                    self.consume(rest);
                    self.damage.push(Damage::Truncated { offset });
                }
                return Ok(None);
            }
            let Some((eventnum, utime, chan_len, data_len)) = self.header() else {
                if !self.resync {
                    self.damage.push(Damage::Garbage {
                        offset: self.offset,
                        skipped: 0,
                    });
                    return Ok(None);
                }
                self.skip_garbage()?;
                continue;
            };
            let total = HEADER_LEN + chan_len + data_len;
            if !self.fill(total)? {
                let offset = self.offset;
                // Is there a later event inside the short tail? Then this is garbage.
                if self.resync
                    && self.avail()[4..]
                        .windows(4)
                        .any(|w| w == MAGIC.to_be_bytes())
                {
                    self.skip_garbage()?;
                    continue;
                }
                let rest = self.avail().len();
                self.consume(rest);
                self.damage.push(Damage::Truncated { offset });
                return Ok(None);
            }
            // A complete event must be followed by another event or the end of the file.
            // If it is not, and a valid header starts inside its claimed extent, the event
            // was cut short and something else follows (e.g. a log appended to after a
            // crash): its header is garbage and reading resumes at that inner header.
            self.fill(total + HEADER_LEN)?;
            let m = MAGIC.to_be_bytes();
            let followed_ok = self
                .avail()
                .get(total..total + 4)
                .is_none_or(|next| next == m);
            if !followed_ok {
                let inner = (4..total).find(|&p| {
                    self.avail()[p..].starts_with(&m) && parse_header(&self.avail()[p..]).is_some()
                });
                if let Some(p) = inner {
                    self.damage.push(Damage::Garbage {
                        offset: self.offset,
                        skipped: p as u64,
                    });
                    if !self.resync {
                        return Ok(None);
                    }
                    self.consume(p);
                    continue;
                }
            }
            let body = &self.avail()[HEADER_LEN..total];
            let channel = match std::str::from_utf8(&body[..chan_len]) {
                Ok(c) => c.to_owned(),
                Err(_) => {
                    if !self.resync {
                        self.damage.push(Damage::Garbage {
                            offset: self.offset,
                            skipped: 0,
                        });
                        return Ok(None);
                    }
                    self.skip_garbage()?;
                    continue;
                }
            };
            let data = body[chan_len..].to_vec();
            self.consume(total);
            return Ok(Some(LogEvent {
                eventnum,
                utime,
                channel,
                data,
            }));
        }
    }
}

impl<R: Read> Iterator for LogReader<R> {
    type Item = io::Result<LogEvent>;
    fn next(&mut self) -> Option<Self::Item> {
        self.next_event().transpose()
    }
}

/// Writes events in the lcm-logger format. Every event is handed to the inner writer in
/// one `write_all`; with a `BufWriter` (as [`LogWriter::create`] uses) the file therefore
/// only ever ends on an event boundary, and after a crash it reads up to the last
/// flushed complete event.
pub struct LogWriter<W: Write> {
    w: W,
    next_eventnum: i64,
    bytes_written: u64,
    /// The event being written, assembled whole.
    scratch: Vec<u8>,
}

impl LogWriter<BufWriter<File>> {
    /// Creates (truncates) a log file.
    pub fn create(path: &Path) -> io::Result<Self> {
        let f = File::create(path)?;
        Ok(LogWriter::new(BufWriter::with_capacity(1 << 16, f)))
    }

    /// Opens a log for appending (creating it if missing). Event numbers continue from
    /// 0 in the appended part, which readers of the format accept.
    pub fn append(path: &Path) -> io::Result<Self> {
        let f = File::options().create(true).append(true).open(path)?;
        Ok(LogWriter::new(BufWriter::with_capacity(1 << 16, f)))
    }
}

impl<W: Write> LogWriter<W> {
    /// A writer onto `w`, numbering events from 0.
    pub fn new(w: W) -> Self {
        LogWriter {
            w,
            next_eventnum: 0,
            bytes_written: 0,
            scratch: Vec::new(),
        }
    }

    /// Writes one event, numbering it after the previous one.
    pub fn write_event(&mut self, utime: i64, channel: &str, data: &[u8]) -> io::Result<()> {
        self.write_event_numbered(self.next_eventnum, utime, channel, data)
    }

    /// Writes one event with the given event number (a copy of another logger's event,
    /// gaps and all); the next [`LogWriter::write_event`] numbers after it.
    pub fn write_event_numbered(
        &mut self,
        eventnum: i64,
        utime: i64,
        channel: &str,
        data: &[u8],
    ) -> io::Result<()> {
        let chan_len = i32::try_from(channel.len())
            .ok()
            .filter(|&n| n > 0 && (n as usize) <= MAX_CHANNEL_LEN)
            .ok_or_else(|| {
                io::Error::new(
                    io::ErrorKind::InvalidInput,
                    "channel name empty or too long",
                )
            })?;
        let data_len = i32::try_from(data.len())
            .ok()
            .filter(|&n| (n as usize) <= MAX_DATA_LEN)
            .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "event data too large"))?;
        // One contiguous write per event: a BufWriter then only ever hands the OS whole
        // events (it flushes what it holds before taking an event that does not fit, and
        // writes an event larger than its buffer in one call), so a file cut by kill -9
        // ends on an event boundary.
        let ev = &mut self.scratch;
        ev.clear();
        ev.reserve(HEADER_LEN + channel.len() + data.len());
        ev.extend_from_slice(&MAGIC.to_be_bytes());
        ev.extend_from_slice(&eventnum.to_be_bytes());
        ev.extend_from_slice(&utime.to_be_bytes());
        ev.extend_from_slice(&chan_len.to_be_bytes());
        ev.extend_from_slice(&data_len.to_be_bytes());
        ev.extend_from_slice(channel.as_bytes());
        ev.extend_from_slice(data);
        self.w.write_all(ev)?;
        self.next_eventnum = eventnum.wrapping_add(1);
        self.bytes_written += (HEADER_LEN + channel.len() + data.len()) as u64;
        Ok(())
    }

    /// Bytes written so far (including buffered ones).
    pub fn bytes_written(&self) -> u64 {
        self.bytes_written
    }

    /// Flushes buffered events to the OS.
    pub fn flush(&mut self) -> io::Result<()> {
        self.w.flush()
    }

    /// Flushes and returns the inner writer.
    pub fn into_inner(mut self) -> io::Result<W> {
        self.w.flush()?;
        Ok(self.w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_log(n: usize) -> Vec<u8> {
        let mut w = LogWriter::new(Vec::new());
        for i in 0..n {
            let data: Vec<u8> = (0..(i % 50)).map(|k| k as u8).collect();
            w.write_event(1_000 + i as i64, &format!("CH{}", i % 3), &data)
                .expect("write to Vec");
        }
        w.into_inner().expect("flush Vec")
    }

    #[test]
    fn round_trip() {
        let bytes = sample_log(100);
        let mut r = LogReader::new(&bytes[..]);
        let mut n = 0;
        while let Some(e) = r.next_event().expect("read") {
            assert_eq!(e.eventnum, n as i64);
            assert_eq!(e.utime, 1_000 + n as i64);
            assert_eq!(e.channel, format!("CH{}", n % 3));
            assert_eq!(e.data.len(), n % 50);
            n += 1;
        }
        assert_eq!(n, 100);
        assert!(r.damage().is_empty());
    }

    #[test]
    fn truncated_tail_is_reported() {
        let bytes = sample_log(10);
        let cut = &bytes[..bytes.len() - 5];
        let mut r = LogReader::new(cut);
        let n = r.by_ref().count();
        assert_eq!(n, 9);
        assert!(matches!(r.damage(), [Damage::Truncated { .. }]));
    }

    #[test]
    fn garbage_is_skipped_and_reported() {
        let bytes = sample_log(10);
        // find the start of event 5 by re-encoding the prefix
        let prefix = sample_log(5).len();
        let mut damaged = bytes[..prefix].to_vec();
        damaged.extend_from_slice(&[0xAB; 37]);
        damaged.extend_from_slice(&bytes[prefix..]);
        let mut r = LogReader::new(&damaged[..]);
        let events: Vec<_> = r.by_ref().collect::<Result<_, _>>().expect("read");
        assert_eq!(events.len(), 10);
        assert_eq!(
            r.damage(),
            &[Damage::Garbage {
                offset: prefix as u64,
                skipped: 37
            }]
        );
    }

    #[test]
    fn an_event_cut_short_and_followed_by_more_events_is_garbage() {
        // as after a crash and `lcm-logger --append`: event 5 is cut after 40 bytes and
        // events 6.. follow directly; event 5's header claims bytes of event 6.
        let bytes = sample_log(10);
        let (p5, p6) = (sample_log(5).len(), sample_log(6).len());
        let mut damaged = bytes[..p5 + 40.min(p6 - p5 - 1)].to_vec();
        let cut_len = damaged.len() - p5;
        damaged.extend_from_slice(&bytes[p6..]);
        let mut r = LogReader::new(&damaged[..]);
        let events: Vec<_> = r.by_ref().collect::<Result<_, _>>().expect("read");
        let nums: Vec<i64> = events.iter().map(|e| e.eventnum).collect();
        assert_eq!(nums, vec![0, 1, 2, 3, 4, 6, 7, 8, 9]);
        assert_eq!(
            r.damage(),
            &[Damage::Garbage {
                offset: p5 as u64,
                skipped: cut_len as u64
            }]
        );
    }

    #[test]
    fn every_cut_point_reads_a_prefix() {
        let bytes = sample_log(20);
        for cut in 0..bytes.len() {
            let r = LogReader::new(&bytes[..cut]);
            let events: Vec<_> = r.collect::<Result<_, _>>().expect("read");
            for (i, e) in events.iter().enumerate() {
                assert_eq!(e.eventnum, i as i64);
            }
        }
    }
}
