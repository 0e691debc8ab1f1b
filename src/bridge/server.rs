//! The bridge's side of the Foxglove SDK: the WebSocket server, its listener (which
//! keeps the subscription table of [`super::core`] up to date from the server's own
//! threads) and the hand-over of what clients publish to the thread that owns LCM. The
//! SDK's tokio runtime stays behind this module: nothing else in spine sees it.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use crossbeam_channel::Sender;
use foxglove::websocket::{ChannelView, Client, ClientChannel, ServerListener, Status};
use foxglove::{RawChannel, SinkId};

use super::core::Subscriptions;

/// What a client published, handed to the LCM thread.
pub struct ClientMessage {
    /// Who sent it (status replies go back to it; `None` in tests).
    pub client: Option<Client>,
    /// The topic of the client's channel.
    pub topic: String,
    /// The encoding the client declared (only `json` is taken).
    pub encoding: String,
    /// The schema name the client declared (an LCM type name, e.g. `spine.setpoint_t`).
    pub schema_name: String,
    /// The message body.
    pub payload: Vec<u8>,
}

/// A message sent to each new subscriber of a channel when it subscribes (the URDF:
/// Foxglove's protocol keeps no last message for late joiners).
pub struct Latched {
    /// The channel it is sent on.
    pub channel: Arc<RawChannel>,
    /// Its JSON body.
    pub body: Vec<u8>,
}

/// State shared between the LCM thread and the server's threads.
pub struct Shared {
    subs: Mutex<Subscriptions<SinkId>>,
    latched: Mutex<Vec<Latched>>,
    publish: Option<Sender<ClientMessage>>,
    /// Client messages refused here (publishing off, queue full).
    refused: AtomicU64,
}

impl Shared {
    /// No subscriptions yet, each to be limited to `max_rate_hz`; client messages go to
    /// `publish` (`None`: client publishing is off, and refused).
    pub fn new(max_rate_hz: f64, publish: Option<Sender<ClientMessage>>) -> Arc<Shared> {
        Arc::new(Shared {
            subs: Mutex::new(Subscriptions::new(max_rate_hz)),
            latched: Mutex::new(Vec::new()),
            publish,
            refused: AtomicU64::new(0),
        })
    }

    /// The subscription table. A panic while it was held poisons nothing worth
    /// stopping for: the table is used as it was left.
    pub fn subs(&self) -> MutexGuard<'_, Subscriptions<SinkId>> {
        self.subs.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Client messages refused before they reached the LCM thread.
    pub fn refused(&self) -> u64 {
        self.refused.load(Ordering::Relaxed)
    }

    /// Sends `body` on `channel` to every client when it subscribes.
    pub fn latch(&self, channel: Arc<RawChannel>, body: Vec<u8>) {
        self.latched
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(Latched { channel, body });
    }
}

/// The server's callbacks: they only update [`Shared`] and queue client messages, and
/// never block (the SDK calls them from its poll loop).
pub struct Listener(pub Arc<Shared>);

impl ServerListener for Listener {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        let id = u64::from(channel.id());
        let Some(sink) = client.sink_id() else { return };
        self.0.subs().subscribe(id, u32::from(client.id()), sink);
        let latched = self.0.latched.lock().unwrap_or_else(|e| e.into_inner());
        for l in latched.iter().filter(|l| u64::from(l.channel.id()) == id) {
            l.channel.log_to_sink(&l.body, Some(sink));
        }
    }

    fn on_unsubscribe(&self, client: Client, channel: ChannelView) {
        self.0
            .subs()
            .unsubscribe(u64::from(channel.id()), u32::from(client.id()));
    }

    fn on_client_advertise(&self, client: Client, channel: &ClientChannel) {
        if self.0.publish.is_none() {
            client.send_status(Status::error(format!(
                "spine foxglove: publishing is off on this bridge; {} is refused",
                channel.topic
            )));
        }
    }

    fn on_message_data(&self, client: Client, channel: &ClientChannel, payload: &[u8]) {
        let Some(tx) = &self.0.publish else {
            self.0.refused.fetch_add(1, Ordering::Relaxed);
            client.send_status(Status::error(
                "spine foxglove: publishing is off on this bridge (start it with \
                 --allow-publish and --keys); message refused",
            ));
            return;
        };
        let msg = ClientMessage {
            client: Some(client.clone()),
            topic: channel.topic.clone(),
            encoding: channel.encoding.clone(),
            schema_name: channel.schema_name.clone(),
            payload: payload.to_vec(),
        };
        if tx.try_send(msg).is_err() {
            self.0.refused.fetch_add(1, Ordering::Relaxed);
            client.send_status(Status::warning(
                "spine foxglove: too many published messages queued; message dropped",
            ));
        }
    }
}
