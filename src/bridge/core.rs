//! The bridge's pure logic, free of sockets and threads so that it is unit-tested alone:
//! how LCM channels are named as Foxglove topics, the per-client, per-channel rate
//! limiter, the table of which client is subscribed to which channel, and the counters
//! the bridge reports on its status channel.

use std::collections::HashMap;

/// The Foxglove topic of LCM channel `channel`: the name with a leading `/`, so that
/// Foxglove's message paths (`/BALANCER/JOINT_STATE.position[0]`) need no quoting.
pub fn topic_of(channel: &str) -> String {
    format!("/{channel}")
}

/// The LCM channel a Foxglove topic stands for (the inverse of [`topic_of`]); `None`
/// for a topic that does not start with `/` or names nothing after it.
pub fn channel_of(topic: &str) -> Option<&str> {
    topic.strip_prefix('/').filter(|c| !c.is_empty())
}

/// Lets one message in per `1 / max_rate_hz`, averaged: a 1 kHz stream limited to
/// 60 Hz gives 60 messages a second (not the 58.8 that "at least 1/60 s apart" would
/// give on a 1 ms grid), and a stream slower than the limit passes whole.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RateLimiter {
    interval_us: i64,
    /// The earliest time the next message may pass, µs; `None` before the first.
    next_us: Option<i64>,
}

impl RateLimiter {
    /// A limiter of `max_rate_hz` messages a second; a rate that is not a positive
    /// finite number, or above 1 MHz, lets everything through.
    pub fn new(max_rate_hz: f64) -> RateLimiter {
        let interval_us = if max_rate_hz.is_finite() && max_rate_hz > 0.0 {
            (1e6 / max_rate_hz).round() as i64
        } else {
            0
        };
        RateLimiter {
            interval_us,
            next_us: None,
        }
    }

    /// Whether a message that arrives at `now_us` passes (and, if it does, books its
    /// slot). A gap longer than one interval does not save up a burst.
    pub fn admit(&mut self, now_us: i64) -> bool {
        if self.interval_us == 0 {
            return true;
        }
        match self.next_us {
            Some(next) if now_us < next => false,
            Some(next) if now_us - next < self.interval_us => {
                self.next_us = Some(next + self.interval_us);
                true
            }
            _ => {
                self.next_us = Some(now_us + self.interval_us);
                true
            }
        }
    }
}

/// One client's subscription to one channel.
#[derive(Clone, Debug)]
struct Subscriber<S> {
    client: u32,
    sink: S,
    limiter: RateLimiter,
}

/// Which clients are subscribed to which channel, each with its own [`RateLimiter`].
/// `S` is what the server needs to send to one client alone (its sink id).
#[derive(Debug)]
pub struct Subscriptions<S> {
    max_rate_hz: f64,
    by_channel: HashMap<u64, Vec<Subscriber<S>>>,
}

/// What [`Subscriptions::recipients`] decided for one message.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Fanout {
    /// Clients it goes to.
    pub sent: usize,
    /// Subscribed clients it was held back from by their rate limit.
    pub rate_dropped: usize,
}

impl<S: Copy> Subscriptions<S> {
    /// No subscriptions; each new one is limited to `max_rate_hz`.
    pub fn new(max_rate_hz: f64) -> Subscriptions<S> {
        Subscriptions {
            max_rate_hz,
            by_channel: HashMap::new(),
        }
    }

    /// Client `client` (reached through `sink`) subscribes to `channel`; a repeated
    /// subscription keeps the first (and its limiter).
    pub fn subscribe(&mut self, channel: u64, client: u32, sink: S) {
        let subs = self.by_channel.entry(channel).or_default();
        if subs.iter().all(|s| s.client != client) {
            subs.push(Subscriber {
                client,
                sink,
                limiter: RateLimiter::new(self.max_rate_hz),
            });
        }
    }

    /// Client `client` leaves `channel` (unsubscribed, disconnected, or the channel
    /// went away). Unknown pairs are ignored.
    pub fn unsubscribe(&mut self, channel: u64, client: u32) {
        if let Some(subs) = self.by_channel.get_mut(&channel) {
            subs.retain(|s| s.client != client);
            if subs.is_empty() {
                self.by_channel.remove(&channel);
            }
        }
    }

    /// How many clients are subscribed to `channel`.
    pub fn count(&self, channel: u64) -> usize {
        self.by_channel.get(&channel).map_or(0, Vec::len)
    }

    /// How many different clients hold at least one subscription.
    pub fn clients(&self) -> usize {
        let mut ids: Vec<u32> = self
            .by_channel
            .values()
            .flatten()
            .map(|s| s.client)
            .collect();
        ids.sort_unstable();
        ids.dedup();
        ids.len()
    }

    /// The sinks a message of `channel` arriving at `now_us` goes to, into `out`
    /// (cleared first): every subscriber whose rate limit lets it through.
    pub fn recipients(&mut self, channel: u64, now_us: i64, out: &mut Vec<S>) -> Fanout {
        out.clear();
        let mut f = Fanout::default();
        if let Some(subs) = self.by_channel.get_mut(&channel) {
            for s in subs {
                if s.limiter.admit(now_us) {
                    out.push(s.sink);
                    f.sent += 1;
                } else {
                    f.rate_dropped += 1;
                }
            }
        }
        f
    }
}

/// The bridge's counts since it started, reported in its `status_t` heartbeat.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// LCM messages received on channels matching `--channels`.
    pub received: u64,
    /// Channels advertised to clients (LCM channels plus the bridge's own topics).
    pub channels: u64,
    /// Messages sent to clients, one per client.
    pub forwarded: u64,
    /// Messages held back from a subscribed client by its rate limit.
    pub rate_dropped: u64,
    /// Messages on channels whose type is unknown (not advertised).
    pub undecodable: u64,
    /// Messages of a known type that failed to decode.
    pub decode_errors: u64,
    /// Frame-transform messages sent to clients, one per client.
    pub transforms_sent: u64,
    /// Messages clients published that went onto LCM (signed).
    pub publish_accepted: u64,
    /// Messages clients published that were refused (no keys, bad JSON, …).
    pub publish_refused: u64,
}

impl Counters {
    /// `(name, value)` pairs for [`crate::node::Heartbeat::publish`], with the number of
    /// clients now connected.
    pub fn status(&self, clients: usize) -> Vec<(&'static str, i64)> {
        let n = |v: u64| i64::try_from(v).unwrap_or(i64::MAX);
        vec![
            ("clients", i64::try_from(clients).unwrap_or(i64::MAX)),
            ("channels", n(self.channels)),
            ("received", n(self.received)),
            ("forwarded", n(self.forwarded)),
            ("rate_dropped", n(self.rate_dropped)),
            ("undecodable", n(self.undecodable)),
            ("decode_errors", n(self.decode_errors)),
            ("transforms_sent", n(self.transforms_sent)),
            ("publish_accepted", n(self.publish_accepted)),
            ("publish_refused", n(self.publish_refused)),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_and_channels_round_trip() {
        assert_eq!(topic_of("BALANCER/JOINT_STATE"), "/BALANCER/JOINT_STATE");
        assert_eq!(
            channel_of("/BALANCER/JOINT_STATE"),
            Some("BALANCER/JOINT_STATE")
        );
        assert_eq!(channel_of("BALANCER"), None);
        assert_eq!(channel_of("/"), None);
    }

    #[test]
    fn a_1khz_stream_limited_to_60hz_gives_60_a_second() {
        let mut l = RateLimiter::new(60.0);
        let passed = (0..10_000).filter(|k| l.admit(k * 1000)).count();
        // 10 s at 60 Hz, give or take the first slot
        assert!((599..=601).contains(&passed), "{passed}");
    }

    #[test]
    fn a_slow_stream_passes_whole_and_a_gap_saves_no_burst() {
        let mut l = RateLimiter::new(60.0);
        assert!(
            (0..100).all(|k| l.admit(k * 100_000)),
            "10 Hz under a 60 Hz limit"
        );
        // after a 1 s gap, 1 kHz again: the first passes, the next ones wait
        let t0 = 100 * 100_000 + 1_000_000;
        assert!(l.admit(t0));
        assert!(!(1..16).any(|k| l.admit(t0 + k * 1000)));
        assert!(l.admit(t0 + 17_000));
    }

    #[test]
    fn hostile_rates_let_everything_through_rather_than_nothing() {
        for r in [0.0, -5.0, f64::NAN, f64::INFINITY, 1e12] {
            let mut l = RateLimiter::new(r);
            assert!((0..100).all(|k| l.admit(k)), "{r}");
        }
    }

    #[test]
    fn each_client_has_its_own_limit() {
        let mut s: Subscriptions<u32> = Subscriptions::new(10.0);
        s.subscribe(1, 7, 70);
        s.subscribe(1, 7, 70);
        assert_eq!(s.count(1), 1, "a repeated subscription is one");
        let mut out = Vec::new();
        assert_eq!(s.recipients(1, 0, &mut out).sent, 1);
        // a second client joins later: its first message passes though the first
        // client's next slot is not due
        s.subscribe(1, 8, 80);
        let f = s.recipients(1, 1000, &mut out);
        assert_eq!((f.sent, f.rate_dropped, out.clone()), (1, 1, vec![80]));
        assert_eq!(s.clients(), 2);
        s.unsubscribe(1, 7);
        s.unsubscribe(1, 99);
        s.unsubscribe(5, 7);
        assert_eq!((s.count(1), s.clients()), (1, 1));
        s.unsubscribe(1, 8);
        assert_eq!(
            (s.count(1), s.recipients(1, 0, &mut out)),
            (0, Fanout::default())
        );
    }

    #[test]
    fn status_names_every_counter() {
        let c = Counters {
            forwarded: 3,
            ..Default::default()
        };
        let st = c.status(2);
        assert!(st.contains(&("clients", 2)));
        assert!(st.contains(&("forwarded", 3)));
        assert_eq!(st.len(), 10);
    }
}
