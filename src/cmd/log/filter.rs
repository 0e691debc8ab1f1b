//! `spine log filter`: copies the selected channels and time window of a log into a new
//! one, byte for byte, optionally dropping a reproducible fraction of some channels'
//! events (the log of a lossy logger).

use std::collections::BTreeSet;
use std::path::Path;

use anyhow::Context;
use spine::eventlog::LogWriter;
use spine::selection::{open_log, Selection};

use super::{damage_exit, seen_selected, FilterArgs};

/// `log filter --drop-fraction`: drops a reproducible pseudo-random fraction of the
/// events on some channels.
pub(super) struct Dropper {
    channels: regex::Regex,
    fraction: f64,
    state: u64,
    /// Events dropped so far.
    pub(crate) dropped: u64,
}

impl Dropper {
    /// Drops `fraction` of the events on channels matching `channels` (whole name).
    pub(super) fn new(channels: &str, fraction: f64, seed: u64) -> anyhow::Result<Dropper> {
        let channels = regex::Regex::new(&format!("^(?:{channels})$"))
            .with_context(|| format!("--drop-channels {channels:?}"))?;
        Ok(Dropper {
            channels,
            fraction,
            // splitmix64 of the seed: any seed (0 too) gives a non-zero xorshift state
            state: {
                let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
                z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
                z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
                (z ^ (z >> 31)) | 1
            },
            dropped: 0,
        })
    }

    /// Whether to drop this event of `channel`.
    fn drops(&mut self, channel: &str) -> bool {
        if self.fraction <= 0.0 || !self.channels.is_match(channel) {
            return false;
        }
        self.state ^= self.state << 13;
        self.state ^= self.state >> 7;
        self.state ^= self.state << 17;
        let u = (self.state >> 11) as f64 / (1u64 << 53) as f64;
        let drop = u < self.fraction;
        self.dropped += u64::from(drop);
        drop
    }
}

/// Copies the selected events; returns (kept, read) and the reader's damage. A
/// selection that keeps none of the log's channels is an error (OUT is then removed).
pub(super) fn filter(
    input: &Path,
    output: &Path,
    sel: &Selection,
    dropper: &mut Dropper,
) -> anyhow::Result<(u64, u64, Vec<String>)> {
    let mut r = open_log(input)?;
    let mut w =
        LogWriter::create(output).with_context(|| format!("creating log {}", output.display()))?;
    let (mut kept, mut read) = (0u64, 0u64);
    let mut first: Option<i64> = None;
    let mut seen = BTreeSet::new();
    let (mut any_selected, mut cut) = (false, false);
    while let Some(ev) = r.next_event().context("reading the log")? {
        read += 1;
        let selected = seen_selected(sel, &mut seen, &ev.channel);
        any_selected |= selected;
        let rel = ev.utime - *first.get_or_insert(ev.utime);
        if sel.past_end(rel) {
            cut = true;
            break;
        }
        if !sel.in_window(rel) || !selected || dropper.drops(&ev.channel) {
            continue;
        }
        w.write_event(ev.utime, sel.name(&ev.channel), &ev.data)
            .with_context(|| format!("writing {}", output.display()))?;
        kept += 1;
    }
    w.into_inner()
        .with_context(|| format!("writing {}", output.display()))?;
    if !any_selected && !cut && !seen.is_empty() {
        let _ = std::fs::remove_file(output);
        return Err(sel.none_selected(input, &seen));
    }
    Ok((
        kept,
        read,
        r.damage().iter().map(ToString::to_string).collect(),
    ))
}

pub(super) fn run_filter(a: &FilterArgs) -> anyhow::Result<i32> {
    if a.input == a.output {
        anyhow::bail!("IN and OUT are the same file");
    }
    let sel = Selection::new(&a.channels, a.invert, &[], a.start_s, a.end_s)?;
    let mut dropper = Dropper::new(&a.drop_channels, a.drop_fraction, a.seed)?;
    let (kept, read, damage) = filter(&a.input, &a.output, &sel, &mut dropper)?;
    spine::outln!("{kept} of {read} events written to {}", a.output.display())?;
    if a.drop_fraction > 0.0 {
        spine::outln!(
            "{} events dropped (--drop-fraction {} on {})",
            dropper.dropped,
            a.drop_fraction,
            a.drop_channels
        )?;
    }
    Ok(damage_exit("filter", &a.input, &damage))
}
