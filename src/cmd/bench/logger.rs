//! `spine bench logger`: `spine logger` and Debian's `/usr/bin/lcm-logger` record the same
//! stream at once (10 channels of 200-byte messages, inside the benchmark's private
//! namespace), and each log is counted against what was sent. The first rate is 10
//! channels × 1 kHz for `--logger-s`; higher rates follow for 5 s each, to find the highest
//! rate spine logs without loss.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use serde_json::json;

use spine::eventlog::LogReader;
use spine::lcm::Lcm;
use spine::node::procs::stop_child;
use spine::timing::Ticker;

use super::emit;

const CHANNELS: usize = 10;
const PAYLOAD_BYTES: usize = 200;

fn count(path: &Path) -> Result<u64> {
    let mut r = LogReader::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut n = 0u64;
    while let Some(ev) = r.next_event()? {
        if ev.channel.starts_with("BENCH/CH") {
            n += 1;
        }
    }
    Ok(n)
}

/// One run at `per_channel_hz` for `secs`: (sent, spine logged, lcm-logger logged).
fn one_run(dir: &Path, per_channel_hz: u32, secs: f64) -> Result<(u64, u64, u64)> {
    let exe = std::env::current_exe()?;
    let spine_log = dir.join(format!("spine-{per_channel_hz}.lcmlog"));
    let c_log = dir.join(format!("lcm-logger-{per_channel_hz}.lcmlog"));
    let mut spine = Command::new(&exe)
        .args(["logger", "--force", "--out"])
        .arg(&spine_log)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .context("starting spine logger")?;
    let mut c = Command::new("/usr/bin/lcm-logger")
        .arg("-f")
        .arg(&c_log)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .context("starting /usr/bin/lcm-logger (apt-get install liblcm-bin)")?;
    std::thread::sleep(Duration::from_millis(700));
    let lcm = Lcm::new(None)?;
    let names: Vec<String> = (0..CHANNELS).map(|i| format!("BENCH/CH{i}")).collect();
    let mut payload = vec![0u8; PAYLOAD_BYTES];
    let per_ms = f64::from(per_channel_hz) / 1000.0;
    let mut owed = 0.0;
    let mut sent = 0u64;
    let mut ticker = Ticker::new(Duration::from_millis(1));
    let started = Instant::now();
    while started.elapsed().as_secs_f64() < secs {
        ticker.wait();
        owed += per_ms;
        while owed >= 1.0 {
            owed -= 1.0;
            for ch in &names {
                payload[..8].copy_from_slice(&sent.to_be_bytes());
                if lcm.publish_raw(ch, &payload).is_ok() {
                    sent += 1;
                }
            }
        }
    }
    std::thread::sleep(Duration::from_millis(700));
    stop_child(&mut spine, Duration::from_secs(5));
    stop_child(&mut c, Duration::from_secs(5));
    Ok((sent, count(&spine_log)?, count(&c_log)?))
}

/// Runs the logger benchmark (inside the private namespace) and prints its result lines.
pub(super) fn run(logger_s: f64) -> Result<()> {
    let dir = tempfile_dir()?;
    let mut best_lossless = 0u32;
    for (hz, secs) in [(1000u32, logger_s), (2000, 5.0), (4000, 5.0), (8000, 5.0)] {
        let (sent, spine_n, c_n) = one_run(&dir, hz, secs)?;
        let total_hz = hz as usize * CHANNELS;
        let spine_frac = spine_n as f64 / sent.max(1) as f64;
        let c_frac = c_n as f64 / sent.max(1) as f64;
        if spine_n == sent {
            best_lossless = best_lossless.max(total_hz as u32);
        }
        emit(&json!({
            "bench": "logger",
            "case": format!("{CHANNELS} channels x {hz} Hz, {PAYLOAD_BYTES} B, {secs} s"),
            "unit": "fraction logged",
            "spine": spine_frac,
            "baseline_name": "/usr/bin/lcm-logger 1.3.1, same stream",
            "baseline": c_frac,
            "ratio": spine_frac / c_frac.max(1e-12),
            "goal": "no loss",
            "met": spine_n == sent,
            "sent": sent,
            "spine_logged": spine_n,
            "lcm_logger_logged": c_n,
        }))?;
    }
    emit(&json!({
        "bench": "logger",
        "case": "highest total rate logged without loss",
        "unit": "messages/s",
        "spine": best_lossless,
        "baseline_name": "tried rates",
        "baseline": serde_json::Value::Null,
        "ratio": serde_json::Value::Null,
        "goal": "-",
        "met": serde_json::Value::Null,
    }))?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

fn tempfile_dir() -> Result<std::path::PathBuf> {
    let d = std::env::temp_dir().join(format!("spine-bench-logger-{}", std::process::id()));
    std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
    Ok(d)
}
