//! `spine foxglove`: a live bridge from the LCM bus to Foxglove's WebSocket protocol.
//! Each LCM channel matching `--channels` is advertised the first time a message of a
//! known type appears on it (channels that start later are added as they start), with
//! the JSON Schema of its type; subscribed clients get the decoded messages as JSON,
//! each client at most `--max-rate-hz` per channel, and the robot's frame transforms
//! (from its joint states) and URDF for the 3D panel. Counters go on the bridge's own
//! `status_t` heartbeat (`<PREFIX>/STATUS/foxglove`), which is itself a channel clients
//! see. The protocol has no authentication: the server binds to 127.0.0.1 unless told
//! otherwise, and client publishing is off unless keys are given (see [`publish`]).
//!
//! The pure parts are in [`core`]; [`server`] holds the SDK's side; this module only
//! moves messages between them on the thread that owns LCM.

pub mod core;
pub mod publish;
pub mod server;

use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use foxglove::websocket::{Capability, Status};
use foxglove::{Context, PartialMetadata, RawChannel, Schema, SinkId};
use spine_lcmgen::TypeDb;

use self::core::{topic_of, Counters};
use self::server::{ClientMessage, Listener, Shared};
use super::node::secure::AuthOptions;
use super::node::{shutdown_flag, stopping, CommonOptions, Health, Heartbeat};
use crate::auth::Signer;
use crate::export::json::{body_schema, message_json, schema_name};
use crate::frames::{frame_transforms_schema, FrameError, FrameModel, FRAME_TRANSFORMS_SCHEMA};
use crate::lcm::Publisher;
use crate::timing::{now_utime, LoopReport};

/// The address the bridge serves when not told otherwise: this host only.
pub const DEFAULT_BIND: &str = "127.0.0.1:8765";

/// Its status channel's role name (`<PREFIX>/STATUS/foxglove`).
pub const ROLE: &str = "foxglove";

/// `spine foxglove`: what is bridged, where it is served, and how fast.
#[derive(Clone, Debug)]
pub struct BridgeOptions {
    /// LCM channels to bridge (regex, matched against the whole name).
    pub channels: String,
    /// The robot whose joint states drive the frame transforms and whose URDF is shown;
    /// also names the status channel's prefix.
    pub robot: String,
    /// Address and port to serve on.
    pub bind: SocketAddr,
    /// Most messages a second each client gets of each channel.
    pub max_rate_hz: f64,
    /// Extra `.lcm` type files, for channels of types spine does not ship.
    pub types: Vec<PathBuf>,
    /// The robot's URDF, for a robot that is not built in (arm2, arm3 and the balancer
    /// are).
    pub urdf: Option<PathBuf>,
    /// Let clients publish (needs keys: everything is signed with the `sign_as` key).
    pub allow_publish: bool,
    /// The role whose key signs what clients publish.
    pub sign_as: String,
    /// Key files (`--keys`).
    pub auth: AuthOptions,
    /// Bus, prefix, source id, run length and heartbeat.
    pub common: CommonOptions,
}

/// One LCM channel as the bridge knows it.
enum Known {
    /// Advertised on this Foxglove channel.
    Advertised(Arc<RawChannel>),
    /// Of a type nobody knows: counted, not advertised.
    Unknown,
}

/// The synthesized frame topics of the robot.
struct FrameTopics {
    frames: FrameModel,
    joint_state: String,
    transforms: Arc<RawChannel>,
}

/// The LCM thread's state: the channels seen so far, the counters, and the sinks.
struct Bridge {
    db: TypeDb,
    ctx: Arc<Context>,
    shared: Arc<Shared>,
    known: HashMap<String, Known>,
    frames: Option<FrameTopics>,
    counters: Counters,
    sinks: Vec<SinkId>,
}

/// The bridge's state (only the LCM thread takes it: the lock is never contended); a
/// panic while it was held leaves nothing half-done that matters.
fn lock(b: &Mutex<Bridge>) -> MutexGuard<'_, Bridge> {
    b.lock().unwrap_or_else(|e| e.into_inner())
}

/// A channel with a JSON Schema, made in `ctx` (and so advertised by its server).
fn json_channel(
    ctx: &Arc<Context>,
    topic: &str,
    schema_name: &str,
    schema: &serde_json::Value,
) -> anyhow::Result<Arc<RawChannel>> {
    let data = serde_json::to_vec(schema).context("serialising a JSON Schema")?;
    ctx.channel_builder(topic)
        .message_encoding("json")
        .schema(Schema::new(schema_name, "jsonschema", data))
        .build_raw()
        .map_err(|e| anyhow::anyhow!("advertising {topic}: {e}"))
}

/// Sends `body` to `sinks` on `channel`, stamped with the LCM receive time.
fn send(channel: &RawChannel, body: &[u8], sinks: &[SinkId], recv_utime: i64) {
    let meta = PartialMetadata {
        log_time: u64::try_from(recv_utime).ok().map(|us| us * 1000),
    };
    for s in sinks {
        channel.log_with_meta_to_sink(body, meta, Some(*s));
    }
}

impl Bridge {
    /// The Foxglove channel of LCM channel `channel`, advertising it on the first
    /// message of a known type.
    fn channel_for(&mut self, channel: &str, data: &[u8]) -> Option<Arc<RawChannel>> {
        if let Some(k) = self.known.get(channel) {
            return match k {
                Known::Advertised(c) => Some(Arc::clone(c)),
                Known::Unknown => None,
            };
        }
        let known = match message_json(&self.db, data) {
            Ok(d) => {
                let name = schema_name(&d.type_name, d.signed);
                let made = body_schema(&self.db, &d.type_name, d.signed)
                    .map_err(anyhow::Error::from)
                    .and_then(|s| json_channel(&self.ctx, &topic_of(channel), &name, &s));
                match made {
                    Ok(c) => {
                        self.counters.channels += 1;
                        eprintln!("spine foxglove: advertising {channel} ({name})");
                        Known::Advertised(c)
                    }
                    Err(e) => {
                        eprintln!("spine foxglove: {channel} not advertised: {e:#}");
                        Known::Unknown
                    }
                }
            }
            Err(why) => {
                eprintln!("spine foxglove: {channel} not advertised: {}", why.reason);
                Known::Unknown
            }
        };
        let out = match &known {
            Known::Advertised(c) => Some(Arc::clone(c)),
            Known::Unknown => None,
        };
        self.known.insert(channel.to_owned(), known);
        out
    }

    /// One LCM message: to each subscribed client its rate allows, and on to the frame
    /// transforms when it is the robot's joint state.
    fn on_lcm(&mut self, channel: &str, data: &[u8], recv_utime: i64) {
        self.counters.received += 1;
        let Some(fox) = self.channel_for(channel, data) else {
            self.counters.undecodable += 1;
            return;
        };
        let id = u64::from(fox.id());
        let fan = self
            .shared
            .subs()
            .recipients(id, recv_utime, &mut self.sinks);
        self.counters.rate_dropped += fan.rate_dropped as u64;
        let tf = self.frames.as_ref().filter(|f| f.joint_state == channel);
        let mut tf_sinks = Vec::new();
        if let Some(f) = tf {
            let tf_id = u64::from(f.transforms.id());
            let tf_fan = self
                .shared
                .subs()
                .recipients(tf_id, recv_utime, &mut tf_sinks);
            self.counters.rate_dropped += tf_fan.rate_dropped as u64;
        }
        if self.sinks.is_empty() && tf_sinks.is_empty() {
            return;
        }
        let body = match message_json(&self.db, data) {
            Ok(d) => d.body,
            Err(why) => {
                self.counters.decode_errors += 1;
                if self.counters.decode_errors == 1 {
                    eprintln!("spine foxglove: {channel}: {}", why.reason);
                }
                return;
            }
        };
        if !self.sinks.is_empty() {
            let bytes = body.to_string().into_bytes();
            send(&fox, &bytes, &self.sinks, recv_utime);
            self.counters.forwarded += self.sinks.len() as u64;
        }
        if let (Some(f), false) = (tf, tf_sinks.is_empty()) {
            match transforms_of(&f.frames, &body) {
                Ok(t) => {
                    send(
                        &f.transforms,
                        t.to_string().as_bytes(),
                        &tf_sinks,
                        recv_utime,
                    );
                    self.counters.transforms_sent += tf_sinks.len() as u64;
                    self.counters.forwarded += tf_sinks.len() as u64;
                }
                Err(why) => {
                    self.counters.decode_errors += 1;
                    if self.counters.decode_errors == 1 {
                        eprintln!("spine foxglove: no frames from {channel}: {why}");
                    }
                }
            }
        }
    }
}

/// The `foxglove.FrameTransforms` JSON of a joint-state body (read as the MCAP export
/// reads it, [`FrameModel::transforms_for_body`]), stamped with the state's own `utime`.
pub fn transforms_of(
    model: &FrameModel,
    joint_state: &serde_json::Value,
) -> Result<serde_json::Value, FrameError> {
    let stamp_ns = joint_state["utime"]
        .as_u64()
        .ok_or_else(|| FrameError::State("the joint state has no utime".into()))?
        .saturating_mul(1000);
    model
        .transforms_for_body(joint_state, stamp_ns)
        .map(|t| t.to_json())
}

/// The robot's frame model: from `--urdf`, else the built-in robot of that name; `None`
/// (with a note) for a robot with neither.
fn frame_model(o: &BridgeOptions) -> anyhow::Result<Option<FrameModel>> {
    if let Some(path) = &o.urdf {
        return FrameModel::load_urdf(path)
            .map(Some)
            .map_err(anyhow::Error::from);
    }
    match FrameModel::builtin(&o.robot) {
        Ok(m) => Ok(Some(m)),
        Err(e) => {
            eprintln!(
                "spine foxglove: no 3D view for {}: {e}; give its --urdf FILE",
                o.robot
            );
            Ok(None)
        }
    }
}

/// The frame topics of the robot (transforms and, latched, its URDF), when it has frames.
fn frame_topics(
    ctx: &Arc<Context>,
    shared: &Shared,
    o: &BridgeOptions,
) -> anyhow::Result<Option<FrameTopics>> {
    let Some(frames) = frame_model(o)? else {
        return Ok(None);
    };
    let ch = o.common.channels(&o.robot);
    let transforms = json_channel(
        ctx,
        &format!("/{}/TRANSFORMS", ch.prefix),
        FRAME_TRANSFORMS_SCHEMA,
        &frame_transforms_schema(),
    )?;
    let urdf_schema = serde_json::json!({
        "type": "object",
        "properties": { "data": { "type": "string" } }
    });
    let desc = json_channel(
        ctx,
        &format!("/{}/robot_description", ch.prefix),
        "std_msgs/String",
        &urdf_schema,
    )?;
    let body = serde_json::json!({ "data": frames.urdf() }).to_string();
    shared.latch(desc, body.into_bytes());
    Ok(Some(FrameTopics {
        frames,
        joint_state: ch.joint_state(),
        transforms,
    }))
}

/// Checks the options, warning when the server is reachable from other hosts.
fn check(o: &BridgeOptions) -> anyhow::Result<()> {
    regex::Regex::new(&format!("^(?:{})$", o.channels))
        .with_context(|| format!("--channels {:?} is not a regular expression", o.channels))?;
    if !(o.max_rate_hz.is_finite() && o.max_rate_hz > 0.0) {
        anyhow::bail!(
            "--max-rate-hz must be a positive number, not {}",
            o.max_rate_hz
        );
    }
    if o.allow_publish && !o.auth.enabled() {
        anyhow::bail!(
            "--allow-publish needs --keys FILE with a key of role {:?}: what clients publish \
             is signed like any other command, and nothing unsigned is let onto the bus",
            o.sign_as
        );
    }
    if !o.bind.ip().is_loopback() {
        eprintln!(
            "spine foxglove: WARNING: serving on {} — the Foxglove WebSocket protocol has no \
             authentication: anyone who reaches this port sees the whole bus{}",
            o.bind,
            if o.allow_publish {
                ", and can publish as role ".to_owned() + &o.sign_as
            } else {
                String::new()
            }
        );
    }
    Ok(())
}

/// `spine foxglove`: serves the bus until SIGINT/SIGTERM or `--duration-s`.
pub fn run(o: &BridgeOptions) -> anyhow::Result<()> {
    check(o)?;
    let db = crate::inspect::type_db(&o.types)?;
    let source_id = o.common.source_id();
    let mut signer: Option<Signer> = if o.allow_publish {
        o.auth.signer(&o.sign_as, source_id)?
    } else {
        None
    };
    let (tx, rx) = crossbeam_channel::bounded::<ClientMessage>(1024);
    let shared = Shared::new(o.max_rate_hz, signer.is_some().then_some(tx));
    let ctx = Context::new();
    let mut server = ctx
        .websocket_server()
        .name(format!("spine foxglove ({})", o.robot))
        .bind(o.bind.ip().to_string(), o.bind.port())
        .listener(Arc::new(Listener(Arc::clone(&shared))));
    if signer.is_some() {
        server = server
            .capabilities([Capability::ClientPublish])
            .supported_encodings(["json"]);
    }
    let handle = server
        .start_blocking()
        .map_err(|e| anyhow::anyhow!("serving on {}: {e}", o.bind))?;
    let frames = frame_topics(&ctx, &shared, o)?;
    let mut lcm = o.common.open_lcm()?;
    let bridge = Arc::new(Mutex::new(Bridge {
        db,
        ctx: Arc::clone(&ctx),
        shared: Arc::clone(&shared),
        known: HashMap::new(),
        counters: Counters {
            channels: u64::from(frames.is_some()) * 2,
            ..Counters::default()
        },
        frames,
        sinks: Vec::new(),
    }));
    let b = Arc::clone(&bridge);
    lcm.subscribe_raw(&o.channels, move |m| {
        lock(&b).on_lcm(m.channel, m.data, m.recv_utime)
    })?;
    println!(
        "spine foxglove: serving ws://{}:{} (channels {:?}, at most {} Hz per client and channel)",
        o.bind.ip(),
        handle.port(),
        o.channels,
        o.max_rate_hz
    );
    serve(o, &mut lcm, &bridge, &rx, signer.as_mut(), &handle)?;
    let c = lock(&bridge).counters;
    eprintln!(
        "spine foxglove: stopped; received {}, forwarded {}, rate-dropped {}, undecodable {}, \
         client messages published {} / refused {}",
        c.received,
        c.forwarded,
        c.rate_dropped,
        c.undecodable,
        c.publish_accepted,
        c.publish_refused + shared.refused()
    );
    let _ = handle.stop();
    Ok(())
}

/// The loop: LCM messages, client messages and heartbeats until the stop.
fn serve(
    o: &BridgeOptions,
    lcm: &mut crate::lcm::Lcm,
    bridge: &Mutex<Bridge>,
    rx: &crossbeam_channel::Receiver<ClientMessage>,
    mut signer: Option<&mut Signer>,
    handle: &foxglove::WebSocketServerHandle,
) -> anyhow::Result<()> {
    let stop = shutdown_flag()?;
    let publisher = lcm.publisher();
    let channels = o.common.channels(&o.robot);
    let name = format!("foxglove-{}", o.robot);
    let mut hb = Heartbeat::new(
        publisher.clone(),
        &channels,
        ROLE,
        &name,
        o.common.source_id(),
        o.common.status_hz,
    );
    let started = Instant::now();
    let limit = o.common.duration_s.map(Duration::from_secs_f64);
    while !stopping(&stop) && limit.is_none_or(|l| started.elapsed() < l) {
        lcm.handle_timeout(Duration::from_millis(10))?;
        for m in rx.try_iter() {
            client_message(&mut lock(bridge), signer.as_deref_mut(), &publisher, &m);
        }
        let now = now_utime();
        if hb.due(now) {
            let b = lock(bridge);
            let mut c = b.counters;
            c.publish_refused += b.shared.refused();
            let health = Health::ok(0, "serving");
            if let Err(e) = hb.publish(
                now,
                &health,
                &LoopReport::default(),
                &c.status(handle.client_count()),
            ) {
                eprintln!("spine foxglove: status: {e:#}");
            }
        }
    }
    Ok(())
}

/// One client message: signed onto LCM, or refused with the reason sent back.
fn client_message(
    b: &mut Bridge,
    signer: Option<&mut Signer>,
    publisher: &Publisher,
    m: &ClientMessage,
) {
    let r = match signer {
        Some(s) => publish::forward(&b.db, s, publisher, m),
        None => Err("publishing is off on this bridge".to_owned()),
    };
    match r {
        Ok(_) => b.counters.publish_accepted += 1,
        Err(why) => {
            b.counters.publish_refused += 1;
            if let Some(c) = &m.client {
                c.send_status(Status::error(format!("spine foxglove: refused: {why}")));
            }
        }
    }
}
