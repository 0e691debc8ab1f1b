//! Authenticated, access-controlled command channels: the `signed_t`
//! envelope, its HMAC-SHA256 over a canonical encoding, the [`Signer`] a commanding
//! process holds, the [`Verifier`] a commanded process holds (MAC, key validity, time
//! window, access policy, per-(key, source) replay protection), the e-stop rule (assertion
//! always accepted; release only signed by an authorised role) and the reject counters
//! that go into `status_t`. Pure: no LCM calls. Design and threat model: SECURITY.md.
//!
//! The processes use it through `spine::node::secure` (`--keys`/`--policy`, SIGHUP reload,
//! signed publish): the controller signs with [`Signer::sign_message`], the driver checks
//! with [`Verifier::open_from`] and [`Verifier::estop`].

#![forbid(unsafe_code)]

pub mod keys;
pub mod policy;

use std::collections::HashMap;
use std::sync::Arc;

use hmac::Mac;
use spine_lcmgen::runtime::Message;

pub use keys::{Key, KeyError, KeyRing, Validity};
pub use policy::{Policy, PolicyError, Principal};

use spine_msg::estop_t;
pub use spine_msg::lcmtypes::spine::signed_t;

/// Domain separation for the MAC input: the scheme and its version.
pub const MAC_DOMAIN: &[u8] = b"spine.signed_t.v1";
/// MAC length, bytes (HMAC-SHA256).
pub const MAC_LEN: usize = 32;
/// Largest payload a signer wraps, bytes (LCM's own limit is far below i32::MAX).
pub const MAX_PAYLOAD_LEN: usize = 16 << 20;

/// Why a message was not accepted. Each maps to a `status_t` counter
/// ([`Reject::counter_name`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, thiserror::Error)]
pub enum Reject {
    /// Not a `signed_t` at all (e.g. a bare `motor_command_t`), or an unsigned e-stop release.
    #[error("unsigned message on a protected channel")]
    Unsigned,
    /// A `signed_t` that does not decode, has trailing bytes, or is inconsistent
    /// (payload too short, payload_fingerprint disagreeing with the payload).
    #[error("malformed signed envelope")]
    Malformed,
    /// The key id is not in this process's key ring.
    #[error("unknown key id")]
    UnknownKey,
    /// The MAC does not match (wrong key, tampered bytes or channel).
    #[error("MAC mismatch")]
    BadMac,
    /// Authentic, but the key is expired (or not yet valid) at the local receive time.
    #[error("key expired or not yet valid")]
    KeyExpired,
    /// Authentic, but `utime` is outside the tolerance around the local receive time.
    #[error("utime outside the time window (clocks unsynchronised, or an old message)")]
    Stale,
    /// Authentic, but the policy does not allow this role / source id on this channel.
    #[error("not authorised for this channel")]
    NotAuthorised,
    /// Authentic, but `seq` is not above the last accepted one from this (key, source).
    #[error("replayed or out-of-order sequence number")]
    Replayed,
    /// Authentic, but the replay table is full of live sources (see `max_sources`).
    #[error("too many live sources to track")]
    ReplayTableFull,
    /// Authentic, but the wrapped message names another source id than the envelope
    /// (a key holder relabelling its commands as another process's).
    #[error("the wrapped message's source id differs from the envelope's")]
    SourceMismatch,
}

impl Reject {
    /// Every reason, in counter order.
    pub const ALL: [Reject; 10] = [
        Reject::Unsigned,
        Reject::Malformed,
        Reject::UnknownKey,
        Reject::BadMac,
        Reject::KeyExpired,
        Reject::Stale,
        Reject::NotAuthorised,
        Reject::Replayed,
        Reject::ReplayTableFull,
        Reject::SourceMismatch,
    ];

    /// The `status_t` counter name, e.g. `auth_rejected_bad_mac`.
    pub fn counter_name(self) -> &'static str {
        match self {
            Reject::Unsigned => "auth_rejected_unsigned",
            Reject::Malformed => "auth_rejected_malformed",
            Reject::UnknownKey => "auth_rejected_unknown_key",
            Reject::BadMac => "auth_rejected_bad_mac",
            Reject::KeyExpired => "auth_rejected_key_expired",
            Reject::Stale => "auth_rejected_stale",
            Reject::NotAuthorised => "auth_rejected_not_authorised",
            Reject::Replayed => "auth_rejected_replayed",
            Reject::ReplayTableFull => "auth_rejected_replay_table_full",
            Reject::SourceMismatch => "auth_rejected_source_mismatch",
        }
    }

    fn index(self) -> usize {
        Reject::ALL.iter().position(|r| *r == self).unwrap_or(0)
    }
}

/// Cumulative counts for `status_t`: accepted, each reject reason, and e-stop assertions
/// accepted without a valid signature.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct AuthCounters {
    /// Messages accepted: verified envelopes, including authenticated e-stop messages.
    pub accepted: u64,
    /// Messages rejected, per reason, in [`Reject::ALL`] order (see
    /// [`AuthCounters::rejected_for`]).
    pub rejected: [u64; Reject::ALL.len()],
    /// E-stop assertions obeyed without a valid, authorised signature.
    pub estop_asserts_unauthenticated: u64,
    /// The most recent reject reason.
    pub last_reject: Option<Reject>,
}

impl AuthCounters {
    /// Counts one outcome: `Ok` as accepted, `Err` under its reason (and as the last).
    pub fn count(&mut self, r: Result<(), Reject>) {
        match r {
            Ok(()) => self.accepted += 1,
            Err(e) => {
                self.rejected[e.index()] += 1;
                self.last_reject = Some(e);
            }
        }
    }
    /// How many were rejected for `r`.
    pub fn rejected_for(&self, r: Reject) -> u64 {
        self.rejected[r.index()]
    }
    /// All rejects, whatever the reason.
    pub fn rejected_total(&self) -> u64 {
        self.rejected.iter().sum()
    }
    /// One line for a log: "5 commands accepted, 0 rejected", or with the reasons of the
    /// rejects when there were any: "…, 3 rejected (bad_mac=2 stale=1)".
    pub fn summary(&self) -> String {
        let reasons: Vec<String> = Reject::ALL
            .iter()
            .filter(|r| self.rejected_for(**r) > 0)
            .map(|r| {
                let name = r.counter_name().trim_start_matches("auth_rejected_");
                format!("{name}={}", self.rejected_for(*r))
            })
            .collect();
        let mut s = format!(
            "{} commands accepted, {} rejected",
            self.accepted,
            self.rejected_total()
        );
        if !reasons.is_empty() {
            s.push_str(&format!(" ({})", reasons.join(" ")));
        }
        s
    }
    /// `(name, value)` pairs in the shape `status_t` counters are pushed in.
    pub fn status_counters(&self) -> Vec<(&'static str, i64)> {
        let c = |v: u64| i64::try_from(v).unwrap_or(i64::MAX);
        let mut v = Vec::with_capacity(Reject::ALL.len() + 2);
        v.push(("auth_accepted", c(self.accepted)));
        for r in Reject::ALL {
            v.push((r.counter_name(), c(self.rejected_for(r))));
        }
        v.push((
            "auth_estop_asserts_unauthenticated",
            c(self.estop_asserts_unauthenticated),
        ));
        v
    }
}

// ---------------------------------------------------------------------------------------
// The MAC.

fn put_bytes(m: &mut keys::HmacSha256, b: &[u8]) {
    // lengths are bounded well below u32::MAX by the envelope (int32 payload_len, LCM
    // strings); saturate rather than wrap if not
    m.update(&u32::try_from(b.len()).unwrap_or(u32::MAX).to_be_bytes());
    m.update(b);
}

/// The MAC input, canonical and length-prefixed (all integers big-endian):
/// `u32 len ‖ MAC_DOMAIN ‖ u32 len ‖ channel ‖ i64 source_id ‖ i64 seq ‖ i64 utime ‖
/// u32 len ‖ key_id ‖ i64 payload_fingerprint ‖ u32 len ‖ payload`.
fn mac_state(key: &Key, channel: &str, env: &signed_t) -> keys::HmacSha256 {
    let mut m = key.mac();
    put_bytes(&mut m, MAC_DOMAIN);
    put_bytes(&mut m, channel.as_bytes());
    m.update(&env.source_id.to_be_bytes());
    m.update(&env.seq.to_be_bytes());
    m.update(&env.utime.to_be_bytes());
    put_bytes(&mut m, env.key_id.as_bytes());
    m.update(&env.payload_fingerprint.to_be_bytes());
    put_bytes(&mut m, &env.payload);
    m
}

/// The MAC of an envelope under `key` for `channel` (for tests and tools).
pub fn compute_mac(key: &Key, channel: &str, env: &signed_t) -> [u8; MAC_LEN] {
    let tag = mac_state(key, channel, env).finalize().into_bytes();
    let mut out = [0u8; MAC_LEN];
    out.copy_from_slice(&tag);
    out
}

/// The LCM fingerprint at the start of an encoded message.
fn leading_fingerprint(payload: &[u8]) -> Option<i64> {
    let b: [u8; 8] = payload.get(..8)?.try_into().ok()?;
    Some(i64::from_be_bytes(b))
}

/// Decodes bytes received on a protected channel as a `signed_t`: another type's
/// fingerprint is [`Reject::Unsigned`]; bad or trailing bytes are [`Reject::Malformed`].
pub fn decode_envelope(data: &[u8]) -> Result<signed_t, Reject> {
    let fp = leading_fingerprint(data).ok_or(Reject::Malformed)?;
    if fp as u64 != signed_t::FINGERPRINT {
        return Err(Reject::Unsigned);
    }
    let env = signed_t::decode(data).map_err(|_| Reject::Malformed)?;
    if env.encoded_size() != data.len() {
        return Err(Reject::Malformed);
    }
    Ok(env)
}

/// The message inside bytes read from a log or the bus, **without verifying** anything:
/// a `signed_t`'s payload, or the bytes themselves when they are not an envelope. For
/// offline tools (analysis, dumps, replay comparisons); never for deciding to obey.
pub fn payload_of(data: &[u8]) -> std::borrow::Cow<'_, [u8]> {
    match decode_envelope(data) {
        Ok(env) => std::borrow::Cow::Owned(env.payload),
        Err(_) => std::borrow::Cow::Borrowed(data),
    }
}

// ---------------------------------------------------------------------------------------
// Signing.

/// Why signing failed.
#[derive(Debug, thiserror::Error)]
pub enum SignError {
    /// The ring has keys of the role, but none is valid at the signing time.
    #[error("no key for role {role:?} is valid at {at} (check not_before/not_after, or rotate)")]
    NoKey {
        /// The signer's role.
        role: String,
        /// The signing time, RFC 3339.
        at: String,
    },
    /// The ring has no key of the role at all.
    #[error("no key of role {role:?} in the key files (make one with: spine keys generate --role {role} --out FILE)")]
    NoRoleKey {
        /// The signer's role.
        role: String,
    },
    /// The payload (of this many bytes) is shorter than an LCM fingerprint.
    #[error("payload of {0} bytes is not an LCM message (needs at least its 8-byte fingerprint)")]
    PayloadTooShort(usize),
    /// The payload (of this many bytes) is larger than [`MAX_PAYLOAD_LEN`].
    #[error("payload of {0} bytes is larger than {MAX_PAYLOAD_LEN}")]
    PayloadTooLarge(usize),
    /// LCM encoding of the message or of the envelope failed.
    #[error("encoding the payload or envelope failed: {0}")]
    Encode(String),
}

/// Signs outgoing messages for one role and one source id. Keep one per (process,
/// source id): the sequence number it stamps must keep increasing.
#[derive(Debug)]
pub struct Signer {
    ring: KeyRing,
    role: String,
    source_id: i64,
    next_seq: i64,
    /// The payload of the message being signed, reused.
    buf: Vec<u8>,
    /// The envelope being filled, reused.
    env: signed_t,
}

impl Signer {
    /// A signer for `role`. The first sequence number is the current wall-clock time in
    /// µs, so a restarted process continues above its previous run's numbers as long as
    /// it sent fewer than one message per µs and the clock did not step back.
    pub fn new(ring: KeyRing, role: &str, source_id: i64) -> Result<Signer, SignError> {
        Signer::with_first_seq(ring, role, source_id, spine_msg::now_utime())
    }

    /// As [`Signer::new`] with an explicit first sequence number.
    pub fn with_first_seq(
        ring: KeyRing,
        role: &str,
        source_id: i64,
        first_seq: i64,
    ) -> Result<Signer, SignError> {
        if !ring.keys().iter().any(|k| k.role == role) {
            return Err(SignError::NoRoleKey {
                role: role.to_owned(),
            });
        }
        Ok(Signer {
            ring,
            role: role.to_owned(),
            source_id,
            next_seq: first_seq,
            buf: Vec::with_capacity(256),
            env: signed_t::default(),
        })
    }

    /// Swaps in re-read key files (SIGHUP after a rotation), keeping the sequence
    /// numbers. Refused, keeping the old ring, when the new one has no key of this role.
    pub fn replace_ring(&mut self, ring: KeyRing) -> Result<(), SignError> {
        if !ring.keys().iter().any(|k| k.role == self.role) {
            return Err(SignError::NoRoleKey {
                role: self.role.clone(),
            });
        }
        self.ring = ring;
        Ok(())
    }

    /// The role this signer signs as.
    pub fn role(&self) -> &str {
        &self.role
    }
    /// The source id stamped on every envelope.
    pub fn source_id(&self) -> i64 {
        self.source_id
    }
    /// The sequence number the next [`Signer::sign`] stamps.
    pub fn next_seq(&self) -> i64 {
        self.next_seq
    }

    /// Wraps an encoded message (`payload`, starting with its LCM fingerprint) for
    /// `channel`, stamped `utime` (µs since the UNIX epoch, normally now) and the next
    /// sequence number, signed with the role's newest key valid at `utime`.
    pub fn sign(
        &mut self,
        channel: &str,
        utime: i64,
        payload: &[u8],
    ) -> Result<signed_t, SignError> {
        let seq = self.next_seq;
        self.sign_with_seq(channel, seq, utime, payload)
    }

    /// As [`Signer::sign`] with an explicit sequence number (later ones continue above it).
    pub fn sign_with_seq(
        &mut self,
        channel: &str,
        seq: i64,
        utime: i64,
        payload: &[u8],
    ) -> Result<signed_t, SignError> {
        let mut env = signed_t::default();
        self.fill_envelope(&mut env, channel, seq, utime, payload)?;
        Ok(env)
    }

    /// Fills `env` (its buffers reused) with `payload` signed for `channel`, stamped
    /// `seq` and `utime`, and advances the sequence number.
    fn fill_envelope(
        &mut self,
        env: &mut signed_t,
        channel: &str,
        seq: i64,
        utime: i64,
        payload: &[u8],
    ) -> Result<(), SignError> {
        let fp = leading_fingerprint(payload).ok_or(SignError::PayloadTooShort(payload.len()))?;
        if payload.len() > MAX_PAYLOAD_LEN {
            return Err(SignError::PayloadTooLarge(payload.len()));
        }
        let key = self
            .ring
            .signing_key(&self.role, utime)
            .ok_or_else(|| SignError::NoKey {
                role: self.role.clone(),
                at: keys::format_rfc3339(utime),
            })?;
        env.utime = utime;
        env.seq = seq;
        env.source_id = self.source_id;
        env.key_id.clone_from(&key.key_id);
        env.payload_fingerprint = fp;
        env.payload_len = payload.len() as i32;
        env.payload.clear();
        env.payload.extend_from_slice(payload);
        env.mac = compute_mac(key, channel, env);
        self.next_seq = seq.saturating_add(1);
        Ok(())
    }

    /// Encodes `msg`, signs it for `channel` and returns the envelope's bytes, ready for
    /// `publish_raw`.
    pub fn sign_message<T: Message>(
        &mut self,
        channel: &str,
        utime: i64,
        msg: &T,
    ) -> Result<Vec<u8>, SignError> {
        let mut out = Vec::new();
        self.sign_message_into(channel, utime, msg, &mut out)?;
        Ok(out)
    }

    /// As [`Signer::sign_message`], writing the envelope's bytes into `out` (cleared
    /// first). The payload and envelope buffers are the signer's own and `out` is the
    /// caller's, all reused, so a steady stream allocates nothing (the driver's states).
    pub fn sign_message_into<T: Message>(
        &mut self,
        channel: &str,
        utime: i64,
        msg: &T,
        out: &mut Vec<u8>,
    ) -> Result<(), SignError> {
        let mut buf = std::mem::take(&mut self.buf);
        let mut env = std::mem::take(&mut self.env);
        buf.clear();
        out.clear();
        let r = msg
            .encode_into(&mut buf)
            .map_err(|e| SignError::Encode(e.to_string()))
            .and_then(|()| {
                let seq = self.next_seq;
                self.fill_envelope(&mut env, channel, seq, utime, &buf)
            })
            .and_then(|()| {
                env.encode_into(out)
                    .map_err(|e| SignError::Encode(e.to_string()))
            });
        self.buf = buf;
        self.env = env;
        r
    }
}

// ---------------------------------------------------------------------------------------
// Verifying.

/// An accepted envelope, borrowing the message.
#[derive(Clone, Debug)]
pub struct Verified<'m> {
    /// The signing process's id (the authenticated principal).
    pub source_id: i64,
    /// The envelope's sequence number, above any accepted before from this (key, source).
    pub seq: i64,
    /// Sender's stamp, µs since the UNIX epoch.
    pub utime: i64,
    /// LCM fingerprint of the wrapped type (the payload's first 8 bytes).
    pub payload_fingerprint: i64,
    /// The wrapped message's bytes (decode with its type).
    pub payload: &'m [u8],
    /// The key that made the MAC (its role is the authenticated role).
    pub key: Arc<Key>,
}

impl Verified<'_> {
    /// The authenticated role: that of the key that made the MAC.
    pub fn role(&self) -> &str {
        &self.key.role
    }
    /// Decodes the payload as `T` (a different type or bad bytes: [`Reject::Malformed`]).
    pub fn decode<T: Message>(&self) -> Result<T, Reject> {
        T::decode(self.payload).map_err(|_| Reject::Malformed)
    }
}

/// An accepted and decoded message (`Opened<()>`: decoded into the caller's buffer).
#[derive(Clone, Debug)]
pub struct Opened<T> {
    /// The decoded message.
    pub msg: T,
    /// The signing process's id, which `open_from`/`open_into` checked against the
    /// message's own.
    pub source_id: i64,
    /// The envelope's sequence number.
    pub seq: i64,
    /// Sender's stamp, µs since the UNIX epoch.
    pub utime: i64,
    /// The key that made the MAC (its role is the authenticated role).
    pub key: Arc<Key>,
}

impl Opened<()> {
    fn with<T>(self, msg: T) -> Opened<T> {
        Opened {
            msg,
            source_id: self.source_id,
            seq: self.seq,
            utime: self.utime,
            key: self.key,
        }
    }
}

/// Replay state of one (key, source).
#[derive(Clone, Copy, Debug)]
struct LastSeen {
    seq: i64,
    utime: i64,
}

/// What to do with a message on an e-stop channel.
#[derive(Clone, Debug)]
pub enum EstopDecision {
    /// Stop now. `authenticated` says whether it carried a valid, authorised signature
    /// (an assertion is obeyed either way).
    Assert {
        /// The e-stop message.
        msg: estop_t,
        /// Whether it came in a valid envelope from an authorised role.
        authenticated: bool,
    },
    /// Release, signed by a role the policy allows to release this robot's e-stop.
    Release {
        /// The e-stop message (not asserted).
        msg: estop_t,
        /// The signing process's id.
        source_id: i64,
        /// The key that signed the release.
        key: Arc<Key>,
    },
    /// Ignore (an unsigned or unauthorised release, or garbage).
    Reject(Reject),
}

/// Checks incoming envelopes. Holds the keys it accepts, the policy, the replay state and
/// the counters. One per receiving process (or per subscription thread).
#[derive(Debug)]
pub struct Verifier {
    ring: KeyRing,
    policy: Policy,
    /// Reused by [`Verifier::open_into`]: no allocation per message once warm.
    env_buf: signed_t,
    last: HashMap<String, HashMap<i64, LastSeen>>,
    tracked: usize,
    counters: AuthCounters,
}

impl Verifier {
    /// A verifier accepting the keys of `ring` under `policy`, with no replay state and
    /// zero counters.
    pub fn new(ring: KeyRing, policy: Policy) -> Verifier {
        Verifier {
            ring,
            policy,
            env_buf: signed_t::default(),
            last: HashMap::new(),
            tracked: 0,
            counters: AuthCounters::default(),
        }
    }

    /// Swaps in re-read key files and policy (SIGHUP after a rotation). The replay state
    /// and the counters are kept, so nothing accepted before can be replayed after.
    pub fn replace_keys(&mut self, ring: KeyRing, policy: Policy) {
        self.ring = ring;
        self.policy = policy;
    }

    /// The access policy in force.
    pub fn policy(&self) -> &Policy {
        &self.policy
    }
    /// What was accepted and rejected so far.
    pub fn counters(&self) -> &AuthCounters {
        &self.counters
    }

    /// Checks an envelope received on `channel` at local time `recv_us` (µs since the
    /// UNIX epoch, e.g. LCM's `recv_utime`). Order: consistency, key id, MAC (constant
    /// time), key validity, time window, policy, sequence number; only an authentic
    /// message can be reported as expired, stale, unauthorised or replayed, and only an
    /// accepted one changes the replay state. Counted in [`Verifier::counters`].
    pub fn verify<'m>(
        &mut self,
        channel: &str,
        env: &'m signed_t,
        recv_us: i64,
    ) -> Result<Verified<'m>, Reject> {
        let r = self.verify_uncounted(channel, env, recv_us);
        self.counters.count(r.as_ref().map(|_| ()).map_err(|e| *e));
        r
    }

    /// Decodes and verifies bytes from `channel`, then decodes the payload as `T`.
    pub fn open<T: Message>(
        &mut self,
        channel: &str,
        data: &[u8],
        recv_us: i64,
    ) -> Result<Opened<T>, Reject> {
        let mut msg = T::default();
        self.open_counted(channel, data, recv_us, &mut msg, None)
            .map(|o| o.with(msg))
    }

    /// As [`Verifier::open`], and the message's own source id (`source_of`) must be the
    /// envelope's: a holder of the controller key cannot pass its commands off as another
    /// controller's ([`Reject::SourceMismatch`], checked after the replay step).
    pub fn open_from<T: Message>(
        &mut self,
        channel: &str,
        data: &[u8],
        recv_us: i64,
        source_of: impl Fn(&T) -> i64,
    ) -> Result<Opened<T>, Reject> {
        let mut msg = T::default();
        self.open_counted(channel, data, recv_us, &mut msg, Some(&source_of))
            .map(|o| o.with(msg))
    }

    /// As [`Verifier::open_from`], decoding into `out`, so a steady stream allocates
    /// nothing (the controller's path). `out` holds the message only on `Ok`; after a
    /// reject its contents are unspecified (unchanged unless the envelope was authentic).
    pub fn open_into<T: Message>(
        &mut self,
        channel: &str,
        data: &[u8],
        recv_us: i64,
        out: &mut T,
        source_of: impl Fn(&T) -> i64,
    ) -> Result<Opened<()>, Reject> {
        self.open_counted(channel, data, recv_us, out, Some(&source_of))
    }

    /// The one path of `open*`: the envelope decoded into this verifier's reused buffer,
    /// counted.
    fn open_counted<T: Message>(
        &mut self,
        channel: &str,
        data: &[u8],
        recv_us: i64,
        out: &mut T,
        source_of: Option<&dyn Fn(&T) -> i64>,
    ) -> Result<Opened<()>, Reject> {
        let mut env = std::mem::take(&mut self.env_buf);
        let r = self.open_uncounted(channel, data, recv_us, &mut env, out, source_of);
        self.env_buf = env;
        self.counters.count(r.as_ref().map(|_| ()).map_err(|e| *e));
        r
    }

    fn open_uncounted<T: Message>(
        &mut self,
        channel: &str,
        data: &[u8],
        recv_us: i64,
        env: &mut signed_t,
        out: &mut T,
        source_of: Option<&dyn Fn(&T) -> i64>,
    ) -> Result<Opened<()>, Reject> {
        // the checks of `decode_envelope`, into a reused buffer
        let fp = leading_fingerprint(data).ok_or(Reject::Malformed)?;
        if fp as u64 != signed_t::FINGERPRINT {
            return Err(Reject::Unsigned);
        }
        env.decode_into(data).map_err(|_| Reject::Malformed)?;
        if env.encoded_size() != data.len() || env.payload_fingerprint as u64 != T::FINGERPRINT {
            return Err(Reject::Malformed);
        }
        // authenticate before parsing the payload; an authentic but undecodable payload
        // still uses up its sequence number (the sender's bug, not an attack)
        let v = self.verify_uncounted(channel, env, recv_us)?;
        let opened = Opened {
            msg: (),
            source_id: v.source_id,
            seq: v.seq,
            utime: v.utime,
            key: v.key,
        };
        out.decode_into(&env.payload)
            .map_err(|_| Reject::Malformed)?;
        if out.encoded_size() != env.payload.len() {
            return Err(Reject::Malformed);
        }
        if source_of.is_some_and(|f| f(out) != opened.source_id) {
            return Err(Reject::SourceMismatch);
        }
        Ok(opened)
    }

    /// Decides about bytes received on an e-stop channel (`<PREFIX>/ESTOP`): an assertion
    /// is obeyed whether signed or not (bare `estop_t`, or a `signed_t` wrapping one, valid
    /// or not); a release only in a valid envelope from a role allowed on that channel.
    pub fn estop(&mut self, channel: &str, data: &[u8], recv_us: i64) -> EstopDecision {
        if leading_fingerprint(data).is_some_and(|fp| fp as u64 == estop_t::FINGERPRINT) {
            return match estop_t::decode(data) {
                Ok(msg) if msg.asserted => {
                    self.counters.estop_asserts_unauthenticated += 1;
                    EstopDecision::Assert {
                        msg,
                        authenticated: false,
                    }
                }
                Ok(_) => {
                    self.counters.count(Err(Reject::Unsigned));
                    EstopDecision::Reject(Reject::Unsigned)
                }
                Err(_) => {
                    self.counters.count(Err(Reject::Malformed));
                    EstopDecision::Reject(Reject::Malformed)
                }
            };
        }
        let env = match decode_envelope(data) {
            Ok(e) => e,
            Err(r) => {
                self.counters.count(Err(r));
                return EstopDecision::Reject(r);
            }
        };
        let inner = estop_t::decode(&env.payload).ok();
        match (self.verify_uncounted(channel, &env, recv_us), inner) {
            (Ok(v), Some(msg)) => {
                self.counters.count(Ok(()));
                if msg.asserted {
                    EstopDecision::Assert {
                        msg,
                        authenticated: true,
                    }
                } else {
                    EstopDecision::Release {
                        msg,
                        source_id: v.source_id,
                        key: v.key,
                    }
                }
            }
            (Err(_), Some(msg)) if msg.asserted => {
                self.counters.estop_asserts_unauthenticated += 1;
                EstopDecision::Assert {
                    msg,
                    authenticated: false,
                }
            }
            (Err(r), _) => {
                self.counters.count(Err(r));
                EstopDecision::Reject(r)
            }
            (Ok(_), None) => {
                self.counters.count(Err(Reject::Malformed));
                EstopDecision::Reject(Reject::Malformed)
            }
        }
    }

    fn verify_uncounted<'m>(
        &mut self,
        channel: &str,
        env: &'m signed_t,
        recv_us: i64,
    ) -> Result<Verified<'m>, Reject> {
        // 1. consistency (cheap, no key needed)
        if env.payload_len < 0 || env.payload_len as usize != env.payload.len() {
            return Err(Reject::Malformed);
        }
        if leading_fingerprint(&env.payload) != Some(env.payload_fingerprint) {
            return Err(Reject::Malformed);
        }
        if env.key_id.is_empty() || env.key_id.len() > keys::MAX_KEY_ID_LEN {
            return Err(Reject::Malformed);
        }
        // 2. key
        let key = self.ring.get(&env.key_id).ok_or(Reject::UnknownKey)?;
        // 3. MAC, compared in constant time by `verify_slice`
        mac_state(key, channel, env)
            .verify_slice(&env.mac)
            .map_err(|_| Reject::BadMac)?;
        // 4. key validity at the local receive time
        if key.validity_at(recv_us) != Validity::Valid {
            return Err(Reject::KeyExpired);
        }
        // 5. time window
        let tol = self.policy.tolerance_us;
        if env.utime.saturating_sub(recv_us).saturating_abs() > tol {
            return Err(Reject::Stale);
        }
        // 6. policy
        self.policy.authorise(&key.role, env.source_id, channel)?;
        // 7. replay: strictly increasing seq per (key, source). A lower seq is accepted
        // (re-synchronising) only if the last accepted message of that pair is itself
        // older than the window: with a sender clock that does not step back, every
        // message it sent before has an even older utime and fails step 5, so this admits
        // no replay, while a sender that restarted with a smaller seq (or after a clock
        // step) recovers once it has been quiet for the tolerance.
        let key = Arc::clone(key);
        let fresh = LastSeen {
            seq: env.seq,
            utime: env.utime,
        };
        match self
            .last
            .get_mut(env.key_id.as_str())
            .and_then(|m| m.get_mut(&env.source_id))
        {
            Some(last) => {
                if env.seq <= last.seq && last.utime >= recv_us.saturating_sub(tol) {
                    return Err(Reject::Replayed);
                }
                *last = fresh;
            }
            None => {
                if self.tracked >= self.policy.max_sources {
                    self.prune(recv_us.saturating_sub(tol));
                    if self.tracked >= self.policy.max_sources {
                        return Err(Reject::ReplayTableFull);
                    }
                }
                self.last
                    .entry(env.key_id.clone())
                    .or_default()
                    .insert(env.source_id, fresh);
                self.tracked += 1;
            }
        }
        Ok(Verified {
            source_id: env.source_id,
            seq: env.seq,
            utime: env.utime,
            payload_fingerprint: env.payload_fingerprint,
            payload: &env.payload,
            key,
        })
    }

    /// Forgets (key, source) pairs last heard before `older_than_us`: by the argument in
    /// step 7 they can no longer be replayed inside the window.
    fn prune(&mut self, older_than_us: i64) {
        for m in self.last.values_mut() {
            m.retain(|_, l| l.utime >= older_than_us);
        }
        self.last.retain(|_, m| !m.is_empty());
        self.tracked = self.last.values().map(HashMap::len).sum();
    }
}

#[cfg(test)]
mod summary_tests {
    use super::*;

    #[test]
    fn summary_names_the_reasons_and_has_no_empty_parentheses() {
        let mut c = AuthCounters::default();
        for _ in 0..5 {
            c.count(Ok(()));
        }
        assert_eq!(c.summary(), "5 commands accepted, 0 rejected");
        c.count(Err(Reject::BadMac));
        c.count(Err(Reject::BadMac));
        c.count(Err(Reject::Stale));
        assert_eq!(
            c.summary(),
            "5 commands accepted, 3 rejected (bad_mac=2 stale=1)"
        );
    }
}
