//! `spine demo pubsub`: the smallest end-to-end check of a machine's LCM set-up: one
//! thread publishes `joint_state_t` at a fixed rate, the main thread receives through a
//! typed crossbeam subscription and reports what arrived.

use std::time::{Duration, Instant};

use super::CommonOptions;
use crate::msg::{joint_state_t, Channels};
use crate::timing::{now_utime, Ticker};

/// `spine demo pubsub`: how many messages, how fast.
#[derive(Debug, Clone)]
pub struct PubSubOptions {
    /// Messages to send (1 to 100000).
    pub count: usize,
    /// Publish rate, Hz (1 to 100000).
    pub rate_hz: f64,
    /// Bus, prefix, source id, run length and heartbeat.
    pub common: CommonOptions,
}

/// `spine demo pubsub`: publishes `count` joint states at `rate_hz` and receives them in
/// the same process; prints how many arrived and the median latency.
pub fn pubsub(args: &PubSubOptions) -> anyhow::Result<()> {
    if !(args.rate_hz.is_finite() && args.rate_hz > 0.0) {
        anyhow::bail!("--rate-hz must be a positive number, got {}", args.rate_hz);
    }
    let ch = args.common.channels("demo");
    let mut lcm = args.common.open_lcm()?;
    let (sub, rx) = lcm.subscribe_channel::<joint_state_t>(&ch.joint_state(), args.count.max(1))?;
    // liblcm's own queue (30 by default) must not be where a busy host loses messages
    lcm.set_queue_capacity(&sub, args.count.clamp(30, 100_000))?;
    let publisher = lcm.publisher();
    let count = args.count;
    let period = Duration::from_secs_f64(1.0 / args.rate_hz);
    let chan = Channels::joint_state(&ch);
    let tx = std::thread::spawn(move || -> anyhow::Result<()> {
        let mut t = Ticker::new(period);
        for i in 0..count {
            t.wait();
            let m = joint_state_t {
                utime: now_utime(),
                seq: i as i64,
                num_joints: 1,
                names: vec!["j0".into()],
                position: vec![i as f64 * 1e-3],
                velocity: vec![0.0],
                acceleration: vec![0.0],
                effort: vec![0.0],
                status: vec![0],
                ..Default::default()
            };
            publisher.publish(&chan, &m)?;
        }
        Ok(())
    });
    let mut got = 0usize;
    let mut lat_us = Vec::with_capacity(count);
    // wait for everything sent, then up to 2 s more (a loaded host sends late)
    let mut sent_at: Option<Instant> = None;
    while got < count && sent_at.is_none_or(|t| t.elapsed() < Duration::from_secs(2)) {
        if sent_at.is_none() && tx.is_finished() {
            sent_at = Some(Instant::now());
        }
        lcm.handle_timeout(Duration::from_millis(50))?;
        while let Ok(r) = rx.try_recv() {
            lat_us.push((r.recv_utime - r.msg.utime) as f64);
            got += 1;
        }
    }
    tx.join()
        .map_err(|_| anyhow::anyhow!("publisher thread panicked"))??;
    lat_us.sort_by(f64::total_cmp);
    let med = lat_us.get(lat_us.len() / 2).copied().unwrap_or(f64::NAN);
    crate::outln!(
        "pubsub: sent {count}, received {got} on {} ({:.1} %), median publish-to-receive {med:.0} us",
        ch.joint_state(),
        100.0 * got as f64 / count.max(1) as f64
    )?;
    if got == 0 {
        anyhow::bail!("nothing received: is multicast routed on this host? (see README)");
    }
    Ok(())
}
