//! Which events of a log a tool uses, and under which names: a whole-name channel regex
//! (optionally inverted), a time window after the log's first event, and channel
//! remapping; and opening the log ([`open_log`]). Shared by `spine replay` and
//! `spine log info|dump|filter|plot`.

use std::collections::{BTreeSet, HashMap};
use std::path::Path;

use anyhow::Context;

use crate::eventlog::LogReader;

/// Opens a log for reading, buffered; the error names the file.
pub fn open_log(path: &Path) -> anyhow::Result<LogReader<std::io::BufReader<std::fs::File>>> {
    LogReader::open(path).with_context(|| format!("opening log {}", path.display()))
}

/// Which events of a log are played, and under which names.
#[derive(Clone, Debug)]
pub struct Selection {
    /// The `--channels` regex as given.
    pattern: String,
    filter: regex::Regex,
    invert: bool,
    remap: HashMap<String, String>,
    /// Window relative to the first event, µs.
    start_us: i64,
    end_us: i64,
}

impl Selection {
    /// Builds a selection from the command-line forms; errors name the bad option.
    pub fn new(
        channels: &str,
        invert: bool,
        remap: &[String],
        start_s: Option<f64>,
        end_s: Option<f64>,
    ) -> anyhow::Result<Selection> {
        let filter = regex::Regex::new(&format!("^(?:{channels})$"))
            .with_context(|| format!("--channels {channels:?} is not a valid regex"))?;
        let mut map = HashMap::new();
        for r in remap {
            let (from, to) = r
                .split_once('=')
                .filter(|(f, t)| !f.is_empty() && !t.is_empty())
                .ok_or_else(|| anyhow::anyhow!("--remap {r:?}: expected FROM=TO"))?;
            map.insert(from.to_owned(), to.to_owned());
        }
        let secs = |name: &str, v: Option<f64>, dflt: i64| -> anyhow::Result<i64> {
            match v {
                None => Ok(dflt),
                Some(s) if s.is_finite() && s >= 0.0 => Ok((s * 1e6).round() as i64),
                Some(s) => {
                    anyhow::bail!("{name} must be a non-negative number of seconds, got {s}")
                }
            }
        };
        let start_us = secs("--start-s", start_s, 0)?;
        let end_us = secs("--end-s", end_s, i64::MAX)?;
        if end_us < start_us {
            anyhow::bail!("--end-s is before --start-s");
        }
        Ok(Selection {
            pattern: channels.to_owned(),
            filter,
            invert,
            remap: map,
            start_us,
            end_us,
        })
    }

    /// The error for a selection that kept none of the channels of `log` (`seen`): it
    /// names the log and the option, and lists the log's channels.
    pub fn none_selected(&self, log: &Path, seen: &BTreeSet<String>) -> anyhow::Error {
        let list: Vec<&str> = seen.iter().map(String::as_str).collect();
        let why = if self.invert {
            "each of its channels matches"
        } else {
            "none of its channels matches"
        };
        anyhow::anyhow!(
            "{}: {why} --channels {:?}{}; its channels are: {}",
            log.display(),
            self.pattern,
            if self.invert {
                " (--invert keeps none)"
            } else {
                ""
            },
            list.join(", ")
        )
    }

    /// Whether the channel is selected (before remapping).
    pub fn channel_selected(&self, channel: &str) -> bool {
        self.filter.is_match(channel) != self.invert
    }

    /// Whether an event `rel_us` after the log's first event is inside the window.
    pub fn in_window(&self, rel_us: i64) -> bool {
        rel_us >= self.start_us && rel_us <= self.end_us
    }

    /// Past the window's end?
    pub fn past_end(&self, rel_us: i64) -> bool {
        rel_us > self.end_us
    }

    /// The name an event is published under.
    pub fn name<'a>(&'a self, channel: &'a str) -> &'a str {
        self.remap.get(channel).map_or(channel, String::as_str)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selection_parses_and_rejects() {
        let s = Selection::new("A/.*", false, &["A/X=B/Y".into()], Some(1.0), Some(2.0))
            .expect("selection");
        assert!(s.channel_selected("A/X"));
        assert!(!s.channel_selected("XA/X"));
        assert_eq!(s.name("A/X"), "B/Y");
        assert_eq!(s.name("A/Z"), "A/Z");
        assert!(s.in_window(1_500_000) && !s.in_window(999_999) && s.past_end(2_000_001));
        let inv = Selection::new("A/.*", true, &[], None, None).expect("selection");
        assert!(!inv.channel_selected("A/X") && inv.channel_selected("B"));
        assert!(Selection::new("(", false, &[], None, None).is_err());
        assert!(Selection::new(".*", false, &["nope".into()], None, None).is_err());
        assert!(Selection::new(".*", false, &["=B".into()], None, None).is_err());
        assert!(Selection::new(".*", false, &[], Some(-1.0), None).is_err());
        assert!(Selection::new(".*", false, &[], Some(f64::NAN), None).is_err());
        assert!(Selection::new(".*", false, &[], Some(2.0), Some(1.0)).is_err());
    }
}
