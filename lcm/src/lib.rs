//! The safe LCM wrapper: the only place in spine that calls liblcm. It owns every
//! invariant of the C API: handler lifetimes, the no-unsubscribe-inside-a-handler rule,
//! panics never unwinding into C, and liblcm's threading contract.
//!
//! # Threading contract (liblcm 1.3 – 1.5)
//! * `lcm_publish` may be called from any thread at any time: liblcm serialises it with
//!   its own transmit lock. [`Publisher`] is therefore `Send + Sync + Clone`.
//! * `lcm_handle`, `lcm_subscribe` and `lcm_unsubscribe` are called only through
//!   `&mut Lcm`, so at most one thread runs them, never concurrently with each other.
//!   [`Lcm`] is `Send` (it may move to a dispatch thread) but not `Sync`.
//! * Handlers run on the thread that calls [`Lcm::handle`]. A handler cannot reach the
//!   `Lcm` it runs under (it is mutably borrowed for the whole dispatch), so it cannot
//!   call `lcm_unsubscribe` from inside dispatch — the memory-corrupting bug of
//!   liblcm ≤ 1.5.2. Instead [`Subscription::unsubscribe`] marks the subscription
//!   cancelled (no further deliveries, effective at once) and `Lcm` performs the real
//!   `lcm_unsubscribe` after `lcm_handle` has returned.
//! * A panic in a handler is caught before it reaches C; the subscription is cancelled
//!   and the next `handle*` call returns [`LcmError::HandlerPanicked`].
//!
//! # Hostile datagrams
//! liblcm's parser trusts what it reads (lcm-proj/lcm#628 and the missing-NUL bug of
//! 1.3.1). Before the first subscription of a `udpm` instance, [`guard`] attaches a
//! kernel filter to liblcm's receive socket that passes only datagrams liblcm can parse
//! safely, and the handler trampoline refuses any delivery whose size exceeds what liblcm
//! can deliver before it builds a slice. See SECURITY.md, "Datagram guard".
//!
//! This crate is the one unsafe layer of the workspace (every other crate forbids
//! `unsafe`): the raw bindings in `sys`, and this safe wrapper above them.

// The workspace denies `unsafe_code`; this crate is the FFI layer over liblcm, the one
// place where `unsafe` is allowed. Every unsafe operation must still sit in an explicit
// `unsafe` block (even inside an `unsafe fn`) with a `// SAFETY:` comment.
#![allow(unsafe_code)]
#![deny(unsafe_op_in_unsafe_fn)]
#![deny(clippy::undocumented_unsafe_blocks)]

pub mod guard;
mod sys;

use std::collections::HashMap;
use std::ffi::{c_char, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::ptr::NonNull;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crossbeam_channel::{Receiver, Sender, TrySendError};
use spine_lcmgen::runtime::Message;

/// liblcm's limit on channel name length, in bytes.
pub const MAX_CHANNEL_LEN: usize = sys::LCM_MAX_CHANNEL_NAME_LENGTH as usize;
/// The largest message liblcm can deliver (`LCM_MAX_MESSAGE_SIZE`), in bytes.
pub const MAX_MESSAGE_SIZE: usize = sys::LCM_MAX_MESSAGE_SIZE as usize;

/// Errors from the LCM layer.
#[derive(Debug, thiserror::Error)]
pub enum LcmError {
    /// `lcm_create` returned NULL.
    #[error(
        "liblcm could not create an instance for URL {url:?} (bad provider, address or options?)"
    )]
    Create {
        /// The URL asked for; for the default, `$LCM_DEFAULT_URL`, or `(default)` if unset.
        url: String,
    },
    /// A URL or channel name (the payload) contains a NUL byte, so it cannot be passed to C.
    #[error("string {0:?} contains a NUL byte")]
    Nul(String),
    /// A channel name (the payload) is longer than [`MAX_CHANNEL_LEN`].
    #[error("channel name {0:?} is longer than LCM's {MAX_CHANNEL_LEN}-byte limit")]
    ChannelTooLong(String),
    /// `lcm_publish` failed.
    #[error("liblcm failed to publish on {channel:?} ({len} bytes)")]
    Publish {
        /// The channel published on.
        channel: String,
        /// Size of the encoded message, in bytes.
        len: usize,
    },
    /// `lcm_subscribe` failed for the channel pattern in the payload.
    #[error("liblcm could not subscribe to {0:?} (invalid regex?)")]
    Subscribe(String),
    /// `lcm_handle` or `lcm_handle_timeout` failed (other than by a signal interrupting it).
    #[error("lcm_handle failed")]
    Handle,
    /// A handler panicked during dispatch; its subscription has been removed.
    #[error("a handler on {channel:?} panicked: {message}; that subscription was removed")]
    HandlerPanicked {
        /// The channel of the subscription whose handler panicked.
        channel: String,
        /// The panic message.
        message: String,
    },
    /// A message could not be encoded for publishing.
    #[error("could not encode {type_name}: {message}")]
    Encode {
        /// The LCM type name of the message.
        type_name: &'static str,
        /// What the encoder reported.
        message: String,
    },
    /// A queue capacity (the payload) of 0 was asked for.
    #[error("queue capacity must be at least 1, got {0}")]
    Capacity(usize),
    /// The datagram guard (see [`guard`]) could not read the `udpm` URL or could not be
    /// attached to liblcm's receive socket; the instance receives nothing unguarded.
    #[error("datagram guard: {0}")]
    Guard(#[source] std::io::Error),
}

/// The result type of this crate's fallible operations.
pub type Result<T> = std::result::Result<T, LcmError>;

/// A received message, borrowed for the duration of the handler call.
#[derive(Debug)]
pub struct RawMessage<'a> {
    /// The channel the message arrived on.
    pub channel: &'a str,
    /// The message bytes as published (an LCM-encoded message starts with its 8-byte
    /// fingerprint).
    pub data: &'a [u8],
    /// Local receive time, microseconds since the UNIX epoch (liblcm's clock).
    pub recv_utime: i64,
}

/// A received message, owned (what channel subscriptions deliver).
#[derive(Clone, Debug, PartialEq)]
pub struct Received<T> {
    /// The channel the message arrived on.
    pub channel: String,
    /// Local receive time, microseconds since the UNIX epoch (liblcm's clock).
    pub recv_utime: i64,
    /// The message: decoded, or the raw bytes for raw subscriptions.
    pub msg: T,
}

/// Per-subscription counters, shared with every [`Subscription`] handle.
#[derive(Debug, Default)]
pub struct SubStats {
    received: AtomicU64,
    decode_errors: AtomicU64,
    dropped: AtomicU64,
}

impl SubStats {
    /// Messages delivered to this subscription by liblcm.
    pub fn received(&self) -> u64 {
        self.received.load(Ordering::Relaxed)
    }
    /// Messages that failed to decode as the subscribed type (typed subscriptions).
    pub fn decode_errors(&self) -> u64 {
        self.decode_errors.load(Ordering::Relaxed)
    }
    /// Messages dropped because a channel subscription's queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// A handle to one subscription: cheap to clone, `Send + Sync`, usable from inside a
/// handler or from any other thread.
#[derive(Clone, Debug)]
pub struct Subscription {
    id: u64,
    cancelled: Arc<AtomicBool>,
    pending: Arc<Mutex<Vec<u64>>>,
    stats: Arc<SubStats>,
}

impl Subscription {
    /// Stops deliveries at once, from anywhere (including inside this subscription's
    /// own handler). The owning [`Lcm`] releases the C subscription after the current
    /// dispatch returns.
    pub fn unsubscribe(&self) {
        if !self.cancelled.swap(true, Ordering::SeqCst) {
            if let Ok(mut p) = self.pending.lock() {
                p.push(self.id);
            }
        }
    }
    /// Whether this subscription has been cancelled.
    pub fn is_cancelled(&self) -> bool {
        self.cancelled.load(Ordering::SeqCst)
    }
    /// Counters for this subscription.
    pub fn stats(&self) -> &SubStats {
        &self.stats
    }
}

type Callback = Box<dyn FnMut(&RawMessage<'_>) + Send>;

/// What the C side's `user_data` points at. Allocated with `Box::into_raw` in
/// `subscribe_raw`, freed only after `lcm_unsubscribe` has returned.
struct HandlerState {
    cancelled: Arc<AtomicBool>,
    stats: Arc<SubStats>,
    callback: Callback,
    panic: Option<(String, String)>,
}

struct SubEntry {
    c_sub: NonNull<sys::lcm_subscription_t>,
    state: NonNull<HandlerState>,
    handle: Subscription,
}

/// Owns the `lcm_t`; destroyed when the last of [`Lcm`] and its [`Publisher`]s drops.
struct Inner {
    ptr: NonNull<sys::lcm_t>,
}

// SAFETY: the only operation performed through a shared `&Inner` is `lcm_publish`, which
// liblcm documents as thread-safe (guarded by its internal transmit lock). Everything
// else goes through `&mut Lcm`, which is not `Sync`.
unsafe impl Send for Inner {}
// SAFETY: as above: shared access is limited to `lcm_publish`.
unsafe impl Sync for Inner {}

impl Drop for Inner {
    fn drop(&mut self) {
        // SAFETY: `ptr` came from a successful `lcm_create` and this is the last owner;
        // every subscription was released by `Lcm::drop` before its Arc was dropped.
        unsafe { sys::lcm_destroy(self.ptr.as_ptr()) }
    }
}

impl Inner {
    fn publish(&self, channel: &str, data: &[u8]) -> Result<()> {
        let c_chan = ChannelName::new(channel)?;
        // SAFETY: `ptr` is a live lcm_t; `c_chan` is NUL-terminated and `data` is a valid
        // slice for `data.len()` bytes; liblcm copies both before returning.
        let rc = unsafe {
            sys::lcm_publish(
                self.ptr.as_ptr(),
                c_chan.as_ptr(),
                data.as_ptr().cast::<c_void>(),
                data.len() as std::os::raw::c_uint,
            )
        };
        if rc == 0 {
            Ok(())
        } else {
            Err(LcmError::Publish {
                channel: channel.to_owned(),
                len: data.len(),
            })
        }
    }
}

/// A channel name as liblcm takes it, NUL-terminated, on the stack: publishing
/// allocates nothing.
struct ChannelName([u8; MAX_CHANNEL_LEN + 1]);

impl ChannelName {
    fn new(channel: &str) -> Result<ChannelName> {
        let bytes = channel.as_bytes();
        if bytes.len() > MAX_CHANNEL_LEN {
            return Err(LcmError::ChannelTooLong(channel.to_owned()));
        }
        if bytes.contains(&0) {
            return Err(LcmError::Nul(channel.to_owned()));
        }
        let mut buf = [0u8; MAX_CHANNEL_LEN + 1];
        buf[..bytes.len()].copy_from_slice(bytes);
        Ok(ChannelName(buf))
    }

    fn as_ptr(&self) -> *const c_char {
        self.0.as_ptr().cast::<c_char>()
    }
}

fn encode_msg<T: Message>(msg: &T, buf: &mut Vec<u8>) -> Result<()> {
    buf.clear();
    msg.encode_into(buf).map_err(|e| LcmError::Encode {
        type_name: T::TYPE_NAME,
        message: e.to_string(),
    })
}

/// A thread-safe publishing handle onto an [`Lcm`] instance.
#[derive(Clone)]
pub struct Publisher {
    inner: Arc<Inner>,
}

impl Publisher {
    /// Publishes raw bytes on `channel`.
    pub fn publish_raw(&self, channel: &str, data: &[u8]) -> Result<()> {
        self.inner.publish(channel, data)
    }
    /// Encodes and publishes a message.
    pub fn publish<T: Message>(&self, channel: &str, msg: &T) -> Result<()> {
        let mut buf = Vec::with_capacity(256);
        encode_msg(msg, &mut buf)?;
        self.inner.publish(channel, &buf)
    }
}

/// Whether an instance's receive path still needs its datagram guard.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum GuardState {
    /// A `udpm` instance that has not received yet: guard before the first subscription.
    Pending((std::net::Ipv4Addr, u16)),
    /// Guarded, or nothing to guard (memq, file providers).
    Done,
}

/// One LCM instance: create, publish, subscribe, handle.
pub struct Lcm {
    inner: Arc<Inner>,
    subs: HashMap<u64, SubEntry>,
    next_id: u64,
    pending: Arc<Mutex<Vec<u64>>>,
    buf: Vec<u8>,
    guard: GuardState,
}

// `Lcm` holds raw pointers to handler states whose callbacks are `Send`.
// SAFETY: all C calls that touch handler state (`lcm_handle`, `lcm_subscribe`,
// `lcm_unsubscribe`) go through `&mut Lcm`, so moving the whole `Lcm` to another thread
// moves that exclusive access with it; liblcm does not tie an instance to its creating
// thread.
unsafe impl Send for Lcm {}

impl Lcm {
    /// Creates an instance. `None` uses liblcm's default, which honours `LCM_DEFAULT_URL`
    /// (then `udpm://239.255.76.67:7667?ttl=0`). Examples: `udpm://239.255.76.67:7667?ttl=0&recv_buf_size=4194304`,
    /// `memq://`.
    pub fn new(url: Option<&str>) -> Result<Lcm> {
        let c_url = match url {
            Some(u) => Some(CString::new(u).map_err(|_| LcmError::Nul(u.to_owned()))?),
            None => None,
        };
        let endpoint =
            guard::udpm_endpoint(url).map_err(|e| LcmError::Guard(std::io::Error::other(e)))?;
        let url_ptr = c_url.as_ref().map_or(std::ptr::null(), |c| c.as_ptr());
        // SAFETY: `url_ptr` is NULL or a NUL-terminated string that outlives the call.
        let raw = unsafe { sys::lcm_create(url_ptr) };
        let ptr = NonNull::new(raw).ok_or_else(|| LcmError::Create {
            url: url.map_or_else(
                || std::env::var("LCM_DEFAULT_URL").unwrap_or_else(|_| "(default)".into()),
                str::to_owned,
            ),
        })?;
        Ok(Lcm {
            inner: Arc::new(Inner { ptr }),
            subs: HashMap::new(),
            next_id: 1,
            pending: Arc::new(Mutex::new(Vec::new())),
            buf: Vec::with_capacity(1024),
            guard: endpoint.map_or(GuardState::Done, GuardState::Pending),
        })
    }

    /// Guards liblcm's receive socket once, before anything can be delivered to a handler
    /// (see [`guard`]). Fails closed: an instance whose socket cannot be guarded cannot
    /// subscribe.
    fn ensure_guard(&mut self) -> Result<()> {
        let GuardState::Pending(endpoint) = self.guard else {
            return Ok(());
        };
        let ptr = self.inner.ptr.as_ptr();
        // SAFETY: the lcm_t is live and no subscription exists yet (this runs before the
        // first lcm_subscribe); lcm_get_fileno only sets up liblcm's receive socket.
        let open = || unsafe { sys::lcm_get_fileno(ptr) } >= 0;
        guard::install(endpoint, open).map_err(LcmError::Guard)?;
        self.guard = GuardState::Done;
        Ok(())
    }

    /// A `Send + Sync` handle for publishing from other threads.
    pub fn publisher(&self) -> Publisher {
        Publisher {
            inner: Arc::clone(&self.inner),
        }
    }

    /// Publishes raw bytes on `channel`.
    pub fn publish_raw(&self, channel: &str, data: &[u8]) -> Result<()> {
        self.inner.publish(channel, data)
    }

    /// Encodes and publishes a message, reusing an internal buffer.
    pub fn publish<T: Message>(&mut self, channel: &str, msg: &T) -> Result<()> {
        let mut buf = std::mem::take(&mut self.buf);
        let r = encode_msg(msg, &mut buf).and_then(|()| self.inner.publish(channel, &buf));
        self.buf = buf;
        r
    }

    /// Subscribes a raw callback. `channel` is a regular expression matched against the
    /// whole channel name (liblcm semantics), e.g. `"ARM3/.*"`.
    pub fn subscribe_raw<F>(&mut self, channel: &str, callback: F) -> Result<Subscription>
    where
        F: FnMut(&RawMessage<'_>) + Send + 'static,
    {
        let c_chan = CString::new(channel).map_err(|_| LcmError::Nul(channel.to_owned()))?;
        self.ensure_guard()?;
        let handle = Subscription {
            id: self.next_id,
            cancelled: Arc::new(AtomicBool::new(false)),
            pending: Arc::clone(&self.pending),
            stats: Arc::new(SubStats::default()),
        };
        self.next_id += 1;
        let state = Box::new(HandlerState {
            cancelled: Arc::clone(&handle.cancelled),
            stats: Arc::clone(&handle.stats),
            callback: Box::new(callback),
            panic: None,
        });
        let state_ptr = Box::into_raw(state);
        // SAFETY: the lcm_t is live; `c_chan` outlives the call (liblcm copies it);
        // `trampoline` matches lcm_msg_handler_t; `state_ptr` stays valid until after
        // the matching lcm_unsubscribe (see `release`).
        let c_sub = unsafe {
            sys::lcm_subscribe(
                self.inner.ptr.as_ptr(),
                c_chan.as_ptr(),
                Some(trampoline),
                state_ptr.cast::<c_void>(),
            )
        };
        let Some(c_sub) = NonNull::new(c_sub) else {
            // SAFETY: liblcm did not keep the pointer; we still own the allocation.
            drop(unsafe { Box::from_raw(state_ptr) });
            return Err(LcmError::Subscribe(channel.to_owned()));
        };
        // SAFETY: `state_ptr` came from Box::into_raw and is non-null.
        let state = unsafe { NonNull::new_unchecked(state_ptr) };
        self.subs.insert(
            handle.id,
            SubEntry {
                c_sub,
                state,
                handle: handle.clone(),
            },
        );
        Ok(handle)
    }

    /// Subscribes a typed callback. Messages that fail to decode as `T` (wrong
    /// fingerprint, truncated, …) are counted in [`SubStats::decode_errors`] and skipped.
    pub fn subscribe<T, F>(&mut self, channel: &str, mut callback: F) -> Result<Subscription>
    where
        T: Message + Send + 'static,
        F: FnMut(&RawMessage<'_>, T) + Send + 'static,
    {
        let stats: Arc<Mutex<Option<Arc<SubStats>>>> = Arc::new(Mutex::new(None));
        let stats_in = Arc::clone(&stats);
        let mut local: Option<Arc<SubStats>> = None;
        let sub = self.subscribe_raw(channel, move |m| {
            if local.is_none() {
                local = stats_in.lock().ok().and_then(|g| g.clone());
            }
            match T::decode(m.data) {
                Ok(msg) => callback(m, msg),
                Err(_) => {
                    if let Some(s) = &local {
                        s.decode_errors.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
        })?;
        if let Ok(mut g) = stats.lock() {
            *g = Some(Arc::clone(&sub.stats));
        }
        Ok(sub)
    }

    /// Subscribes and delivers decoded messages to a bounded crossbeam channel. The
    /// handler never blocks: when the queue is full the message is dropped and counted
    /// in [`SubStats::dropped`].
    pub fn subscribe_channel<T>(
        &mut self,
        channel: &str,
        capacity: usize,
    ) -> Result<(Subscription, Receiver<Received<T>>)>
    where
        T: Message + Send + 'static,
    {
        if capacity == 0 {
            return Err(LcmError::Capacity(capacity));
        }
        let (tx, rx): (Sender<Received<T>>, _) = crossbeam_channel::bounded(capacity);
        let drop_stats: Arc<Mutex<Option<Arc<SubStats>>>> = Arc::new(Mutex::new(None));
        let ds = Arc::clone(&drop_stats);
        let sub = self.subscribe::<T, _>(channel, move |m, msg| {
            let item = Received {
                channel: m.channel.to_owned(),
                recv_utime: m.recv_utime,
                msg,
            };
            if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = tx.try_send(item) {
                if let Ok(g) = ds.lock() {
                    if let Some(s) = g.as_ref() {
                        s.dropped.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
        })?;
        if let Ok(mut g) = drop_stats.lock() {
            *g = Some(Arc::clone(&sub.stats));
        }
        Ok((sub, rx))
    }

    /// Subscribes and delivers raw bytes to a bounded channel (the logger's path).
    pub fn subscribe_raw_channel(
        &mut self,
        channel: &str,
        capacity: usize,
    ) -> Result<(Subscription, Receiver<Received<Vec<u8>>>)> {
        if capacity == 0 {
            return Err(LcmError::Capacity(capacity));
        }
        let (tx, rx) = crossbeam_channel::bounded(capacity);
        let drop_stats: Arc<Mutex<Option<Arc<SubStats>>>> = Arc::new(Mutex::new(None));
        let ds = Arc::clone(&drop_stats);
        let sub = self.subscribe_raw(channel, move |m| {
            let item = Received {
                channel: m.channel.to_owned(),
                recv_utime: m.recv_utime,
                msg: m.data.to_vec(),
            };
            if tx.try_send(item).is_err() {
                if let Ok(g) = ds.lock() {
                    if let Some(s) = g.as_ref() {
                        s.dropped.fetch_add(1, Ordering::Relaxed);
                    }
                }
            }
        })?;
        if let Ok(mut g) = drop_stats.lock() {
            *g = Some(Arc::clone(&sub.stats));
        }
        Ok((sub, rx))
    }

    /// Sets how many messages liblcm queues for this subscription before it drops
    /// (liblcm's default is 30).
    pub fn set_queue_capacity(&mut self, sub: &Subscription, num_messages: usize) -> Result<()> {
        if num_messages == 0 {
            return Err(LcmError::Capacity(0));
        }
        if let Some(e) = self.subs.get(&sub.id) {
            let n = i32::try_from(num_messages).unwrap_or(i32::MAX);
            // SAFETY: `c_sub` is live: entries are removed from `subs` when released.
            unsafe { sys::lcm_subscription_set_queue_capacity(e.c_sub.as_ptr(), n) };
        }
        Ok(())
    }

    /// Releases a subscription now. Outside a handler this is always safe, since a
    /// handler cannot hold `&mut Lcm`.
    pub fn unsubscribe(&mut self, sub: &Subscription) {
        sub.cancelled.store(true, Ordering::SeqCst);
        self.release(sub.id);
    }

    fn release(&mut self, id: u64) {
        if let Some(entry) = self.subs.remove(&id) {
            // SAFETY: not inside lcm_handle (we hold &mut self outside dispatch);
            // `c_sub` belongs to this lcm_t and is released exactly once.
            unsafe { sys::lcm_unsubscribe(self.inner.ptr.as_ptr(), entry.c_sub.as_ptr()) };
            // SAFETY: liblcm no longer references the state; we reclaim the Box.
            drop(unsafe { Box::from_raw(entry.state.as_ptr()) });
            entry.handle.cancelled.store(true, Ordering::SeqCst);
        }
    }

    /// After a dispatch: releases cancelled subscriptions and reports handler panics.
    fn after_dispatch(&mut self) -> Result<()> {
        let mut first_panic = None;
        let mut panicked = Vec::new();
        for (id, entry) in &self.subs {
            // SAFETY: dispatch has returned, so no handler runs; the state is live until
            // `release`, and no other reference to it exists now.
            let state = unsafe { &mut *entry.state.as_ptr() };
            if let Some(p) = state.panic.take() {
                panicked.push(*id);
                if first_panic.is_none() {
                    first_panic = Some(p);
                }
            }
        }
        let mut ids: Vec<u64> = match self.pending.lock() {
            Ok(mut p) => std::mem::take(&mut *p),
            Err(poisoned) => std::mem::take(&mut *poisoned.into_inner()),
        };
        ids.extend(panicked);
        for id in ids {
            self.release(id);
        }
        match first_panic {
            Some((channel, message)) => Err(LcmError::HandlerPanicked { channel, message }),
            None => Ok(()),
        }
    }

    /// Waits for and dispatches one message.
    pub fn handle(&mut self) -> Result<()> {
        // liblcm opens its receive socket on the first handle too: guard it first
        self.ensure_guard()?;
        self.after_dispatch()?;
        // SAFETY: the lcm_t is live; we hold &mut self, so no other thread dispatches and
        // no handler can re-enter this instance.
        let rc = unsafe { sys::lcm_handle(self.inner.ptr.as_ptr()) };
        let interrupted = rc != 0 && interrupted();
        self.after_dispatch()?;
        if rc == 0 || interrupted {
            Ok(())
        } else {
            Err(LcmError::Handle)
        }
    }

    /// Waits up to `timeout` for one message and dispatches it on this thread. Returns
    /// `Ok(true)` if a message was handled, `Ok(false)` on timeout or when a signal (e.g.
    /// SIGINT for a clean stop) interrupted the wait.
    ///
    /// liblcm's own `lcm_handle_timeout` waits in whole milliseconds (a 300 µs timeout
    /// becomes a poll that returns at once); this waits on the instance's file descriptor
    /// with `ppoll`'s nanosecond timeout and then calls `lcm_handle`, which does not block
    /// once that descriptor is readable: the same two steps, at the precision a driver's
    /// answer window needs.
    pub fn handle_timeout(&mut self, timeout: Duration) -> Result<bool> {
        self.ensure_guard()?;
        self.after_dispatch()?;
        if !self.wait_readable(timeout)? {
            return Ok(false);
        }
        // SAFETY: as in `handle`; the descriptor is readable, so liblcm has a message
        // queued and lcm_handle returns after dispatching it.
        let rc = unsafe { sys::lcm_handle(self.inner.ptr.as_ptr()) };
        let interrupted = rc != 0 && interrupted();
        self.after_dispatch()?;
        match rc {
            0 => Ok(true),
            _ if interrupted => Ok(false),
            _ => Err(LcmError::Handle),
        }
    }

    /// Whether liblcm's descriptor became readable within `timeout` (false on timeout or
    /// on a signal).
    fn wait_readable(&mut self, timeout: Duration) -> Result<bool> {
        // SAFETY: the lcm_t is live; lcm_get_fileno only returns (and on the first call
        // sets up) the descriptor liblcm signals queued messages on.
        let fd = unsafe { sys::lcm_get_fileno(self.inner.ptr.as_ptr()) };
        if fd < 0 {
            return Err(LcmError::Handle);
        }
        let mut pfd = libc::pollfd {
            fd,
            events: libc::POLLIN,
            revents: 0,
        };
        let ts = libc::timespec {
            tv_sec: libc::time_t::try_from(timeout.as_secs()).unwrap_or(libc::time_t::MAX),
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        // SAFETY: `pfd` and `ts` are valid for the call; one descriptor; no signal mask.
        let rc = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
        match rc {
            r if r > 0 => Ok(true),
            0 => Ok(false),
            _ if interrupted() => Ok(false),
            _ => Err(LcmError::Handle),
        }
    }

    /// Dispatches everything already queued, without waiting. Returns how many were handled.
    pub fn handle_pending(&mut self) -> Result<usize> {
        let mut n = 0;
        while self.handle_timeout(Duration::ZERO)? {
            n += 1;
        }
        Ok(n)
    }

    /// Number of live subscriptions.
    pub fn subscription_count(&self) -> usize {
        self.subs.len()
    }
}

impl Drop for Lcm {
    fn drop(&mut self) {
        let ids: Vec<u64> = self.subs.keys().copied().collect();
        for id in ids {
            self.release(id);
        }
    }
}

/// Whether the last failed system call was interrupted by a signal (EINTR).
fn interrupted() -> bool {
    std::io::Error::last_os_error().kind() == std::io::ErrorKind::Interrupted
}

fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_owned()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "non-string panic payload".to_owned()
    }
}

/// The C handler. Never unwinds: panics are caught and recorded in the state.
unsafe extern "C" fn trampoline(
    rbuf: *const sys::lcm_recv_buf_t,
    channel: *const c_char,
    user_data: *mut c_void,
) {
    if rbuf.is_null() || channel.is_null() || user_data.is_null() {
        return;
    }
    // SAFETY: `user_data` is the HandlerState pointer given to lcm_subscribe, live until
    // lcm_unsubscribe returns; dispatch is single-threaded, so this is the only reference.
    let state = unsafe { &mut *user_data.cast::<HandlerState>() };
    if state.cancelled.load(Ordering::SeqCst) || state.panic.is_some() {
        return;
    }
    // SAFETY: liblcm passes a valid recv buffer for the duration of the call.
    let rbuf = unsafe { &*rbuf };
    // liblcm 1.3.1 computes data_size as a difference that can go below zero (a channel
    // without NUL): refuse any size it cannot have delivered, before building a slice.
    let size = rbuf.data_size as usize;
    if size > MAX_MESSAGE_SIZE || (rbuf.data.is_null() && size != 0) {
        guard::count_refused_data_size();
        return;
    }
    let data: &[u8] = if rbuf.data.is_null() || rbuf.data_size == 0 {
        &[]
    } else {
        // SAFETY: liblcm's buffer holds `data_size` readable bytes for well-formed
        // datagrams (the only kind the guard lets through), and the size is within what
        // liblcm can deliver (checked above).
        unsafe { std::slice::from_raw_parts(rbuf.data.cast::<u8>(), size) }
    };
    // SAFETY: liblcm passes a NUL-terminated channel name valid for the call.
    let chan = unsafe { CStr::from_ptr(channel) }.to_string_lossy();
    state.stats.received.fetch_add(1, Ordering::Relaxed);
    let msg = RawMessage {
        channel: &chan,
        data,
        recv_utime: rbuf.recv_utime,
    };
    let cb = &mut state.callback;
    if let Err(p) = catch_unwind(AssertUnwindSafe(|| cb(&msg))) {
        state.panic = Some((chan.clone().into_owned(), panic_message(&*p)));
        state.cancelled.store(true, Ordering::SeqCst);
    }
}
