//! `spine spy`: a live terminal view of the bus, like lcm-spy or zcm-spy-lite. Per
//! channel: message count, rate, inter-arrival jitter, size, and the latest message
//! decoded. Decoding goes through the runtime codec, by fingerprint, against spine's own
//! types plus any `.lcm` files given with `--types`: no compile step. A `spine.signed_t`
//! envelope shows its metadata (marked NOT verified: the spy holds no keys) and the
//! message inside it.

use anyhow::Context;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use spine::cli_values::{self, Real, Whole};
use spine::lcm::Lcm;
use spine::node::{shutdown_flag, stopping};

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples:\n  \
    spine spy                                  all channels, redrawn twice a second\n  \
    spine spy --channels 'BALANCER/.*' --types my_types/*.lcm\n  \
    spine spy --once --duration-s 2            one snapshot after 2 s (for scripts)")]
pub(crate) struct SpyArgs {
    /// Channels to watch (regex over the whole name).
    #[arg(long, default_value = ".*", value_name = "REGEX")]
    pub(crate) channels: String,
    /// More LCM type files to decode with (spine's own types are always known).
    #[arg(long, value_name = "FILE.lcm", num_args = 1..)]
    pub(crate) types: Vec<PathBuf>,
    /// Redraw period, s (0.01 to 3600).
    #[arg(
        long,
        default_value_t = 0.5,
        value_name = "SECONDS",
        value_parser = Real::closed(0.01, 3600.0, "s").parser()
    )]
    pub(crate) refresh_s: f64,
    /// Print one plain snapshot at the end instead of redrawing the screen.
    #[arg(long)]
    pub(crate) once: bool,
    /// Stop after this many seconds.
    #[arg(long, value_name = "SECONDS", value_parser = cli_values::SECONDS.parser())]
    pub(crate) duration_s: Option<f64>,
    /// Characters of the decoded latest message to show per channel (0 to 1000000).
    #[arg(
        long,
        default_value_t = 100,
        value_name = "CHARS",
        value_parser = Whole::<usize>::new(0, 1_000_000, "characters").parser()
    )]
    pub(crate) width: usize,
    /// LCM URL (default: $LCM_DEFAULT_URL, else LCM's default).
    #[arg(long, value_name = "URL")]
    pub(crate) lcm_url: Option<String>,
}

/// What the spy knows about one channel.
#[derive(Debug, Default)]
pub(crate) struct ChannelStats {
    pub(crate) count: u64,
    pub(crate) bytes_last: usize,
    /// Receive times (liblcm's, µs) within the last second, for the rate.
    recent: std::collections::VecDeque<i64>,
    last_us: Option<i64>,
    pub(crate) latest: Vec<u8>,
}

impl ChannelStats {
    pub(crate) fn on_message(&mut self, recv_us: i64, data: &[u8]) {
        self.count += 1;
        self.bytes_last = data.len();
        self.latest.clear();
        self.latest.extend_from_slice(data);
        self.last_us = Some(recv_us);
        self.recent.push_back(recv_us);
        while self
            .recent
            .front()
            .is_some_and(|&t| t < recv_us - 1_000_000)
        {
            self.recent.pop_front();
        }
    }

    /// Largest deviation of an inter-arrival gap from the mean gap over the last
    /// second, µs (0 with fewer than three messages).
    pub(crate) fn jitter_us(&self) -> f64 {
        if self.recent.len() < 3 {
            return 0.0;
        }
        let gaps: Vec<f64> = self
            .recent
            .iter()
            .zip(self.recent.iter().skip(1))
            .map(|(a, b)| (b - a) as f64)
            .collect();
        let mean = gaps.iter().sum::<f64>() / gaps.len() as f64;
        gaps.iter().map(|g| (g - mean).abs()).fold(0.0, f64::max)
    }

    /// Messages per second over the last second.
    pub(crate) fn rate_hz(&self, now_us: i64) -> f64 {
        self.recent
            .iter()
            .filter(|&&t| t >= now_us - 1_000_000)
            .count() as f64
    }
}

fn render(
    db: &spine_lcmgen::TypeDb,
    chans: &BTreeMap<String, ChannelStats>,
    now_us: i64,
    width: usize,
) -> String {
    let mut s = format!(
        "{:<28} {:>8} {:>8} {:>10} {:>7}  latest\n",
        "channel", "count", "rate Hz", "jitter us", "bytes"
    );
    for (name, c) in chans {
        let decoded = latest_text(db, &c.latest);
        let shown: String = decoded.chars().take(width).collect();
        s.push_str(&format!(
            "{:<28} {:>8} {:>8.1} {:>10.0} {:>7}  {}\n",
            name,
            c.count,
            c.rate_hz(now_us),
            c.jitter_us(),
            c.bytes_last,
            shown
        ));
    }
    s
}

/// The latest message as text: `type {json}`, after the envelope's metadata if signed.
fn latest_text(db: &spine_lcmgen::TypeDb, data: &[u8]) -> String {
    let u = spine::inspect::unwrap_decode(db, data);
    let msg = match u.decoded {
        Ok((ty, v)) => format!("{ty} {}", v.to_json()),
        Err(e) => format!("(undecoded: {e})"),
    };
    match u.envelope {
        Some(env) => format!("{} {msg}", env.summary()),
        None => msg,
    }
}

pub(crate) fn run(a: &SpyArgs) -> anyhow::Result<()> {
    if !(a.refresh_s.is_finite() && a.refresh_s > 0.0) {
        anyhow::bail!("--refresh-s must be positive");
    }
    let db = spine::inspect::type_db(&a.types)?;
    let mut lcm = Lcm::new(a.lcm_url.as_deref())?;
    let (sub, rx) = lcm.subscribe_raw_channel(&a.channels, 100_000)?;
    lcm.set_queue_capacity(&sub, 100_000)?;
    let stop = shutdown_flag()?;
    let started = Instant::now();
    let deadline = a.duration_s.map(Duration::from_secs_f64);
    let refresh = Duration::from_secs_f64(a.refresh_s);
    let mut last_draw = Instant::now();
    let mut chans: BTreeMap<String, ChannelStats> = BTreeMap::new();
    let mut now_us = spine::timing::now_utime();
    while !stopping(&stop) && deadline.is_none_or(|d| started.elapsed() < d) {
        lcm.handle_timeout(Duration::from_millis(20))?;
        while let Ok(m) = rx.try_recv() {
            now_us = now_us.max(m.recv_utime);
            chans
                .entry(m.channel)
                .or_default()
                .on_message(m.recv_utime, &m.msg);
        }
        if !a.once && last_draw.elapsed() >= refresh {
            last_draw = Instant::now();
            let now = spine::timing::now_utime();
            let screen = render(&db, &chans, now, a.width);
            let guard = spine::lcm::guard::summary();
            // clear the screen, cursor home
            spine::stdout::write_str(&format!("\x1b[2J\x1b[H{screen}{guard}\n"))
                .context("writing to stdout")?;
        }
    }
    if a.once {
        let guard = spine::lcm::guard::summary();
        spine::stdout::write_str(&format!(
            "{}{guard}\n",
            render(&db, &chans, now_us, a.width)
        ))
        .context("writing to stdout")?;
    }
    if sub.stats().dropped() > 0 {
        eprintln!(
            "spine spy: {} messages dropped (queue full)",
            sub.stats().dropped()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_and_jitter() {
        let mut c = ChannelStats::default();
        for k in 0..1000i64 {
            let jitter = if k == 500 { 300 } else { 0 };
            c.on_message(k * 1000 + jitter, &[0; 10]);
        }
        assert_eq!(c.count, 1000);
        assert!((c.rate_hz(999_000) - 1000.0).abs() <= 1.0);
        let j = c.jitter_us();
        assert!((299.0..320.0).contains(&j), "{j}");
    }

    #[test]
    fn signed_messages_show_envelope_and_inner_message() {
        use spine::auth::{Key, KeyRing, Signer};
        use spine::msg::{estop_t, Message};
        let db = spine::inspect::type_db(&[]).expect("db");
        let msg = estop_t {
            utime: 7,
            asserted: true,
            ..Default::default()
        };
        let plain = msg.encode().expect("encode");
        let plain_text = latest_text(&db, &plain);
        assert!(plain_text.starts_with("spine.estop_t {"), "{plain_text}");
        let mut ring = KeyRing::new();
        ring.add(Key::generate("operator", None).expect("key"))
            .expect("ring");
        let mut signer = Signer::with_first_seq(ring, "operator", 31, 500).expect("signer");
        let signed = signer
            .sign_message("X/ESTOP", 1_000_000, &msg)
            .expect("sign");
        let t = latest_text(&db, &signed);
        assert!(
            t.starts_with("[signed_t source_id=31 seq=500 utime=1000000 key_id=operator-"),
            "{t}"
        );
        assert!(
            t.contains("NOT verified] ") && t.ends_with(&plain_text),
            "{t}"
        );
        let t = latest_text(&db, &signed[..signed.len() - 3]);
        assert!(t.contains("malformed spine.signed_t envelope"), "{t}");
    }
}
