//! The safe LCM wrapper against the real liblcm: publish/subscribe over memq:// and over
//! udpm:// inside a private network namespace, unsubscribing from inside a handler,
//! handler panics, channel queues, and bad arguments.

use crate::common;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use spine::lcm::{Lcm, LcmError};
use spine::msg::{joint_state_t, motor_command_t, Message};

fn state(seq: i64) -> joint_state_t {
    joint_state_t {
        utime: 1_000 + seq,
        seq,
        source_id: 7,
        session_id: 99,
        num_joints: 2,
        names: vec!["a".into(), "b".into()],
        position: vec![0.5, -seq as f64],
        velocity: vec![1.0, 2.0],
        acceleration: vec![0.0, 0.0],
        effort: vec![3.0, 4.0],
        status: vec![0, 1],
        applied_seq: seq - 1,
        applied_source_id: 8,
    }
}

fn pump(lcm: &mut Lcm, until: impl Fn() -> bool) {
    let start = Instant::now();
    while !until() && start.elapsed() < Duration::from_secs(5) {
        lcm.handle_timeout(Duration::from_millis(20))
            .expect("handle");
    }
}

fn typed_roundtrip(url: &str) {
    let mut lcm = Lcm::new(Some(url)).expect("create");
    let (sub, rx) = lcm
        .subscribe_channel::<joint_state_t>("T/JOINT_STATE", 100)
        .expect("subscribe");
    for i in 0..20 {
        lcm.publish("T/JOINT_STATE", &state(i)).expect("publish");
    }
    // a message of another type on the same channel is a counted decode error
    let other = motor_command_t::default();
    lcm.publish("T/JOINT_STATE", &other).expect("publish");
    let got = Arc::new(AtomicUsize::new(0));
    let mut received = Vec::new();
    let start = Instant::now();
    while received.len() < 20 && start.elapsed() < Duration::from_secs(5) {
        lcm.handle_timeout(Duration::from_millis(20))
            .expect("handle");
        while let Ok(r) = rx.try_recv() {
            received.push(r.msg);
        }
    }
    pump(&mut lcm, || sub.stats().decode_errors() >= 1);
    got.store(received.len(), Ordering::SeqCst);
    assert_eq!(received.len(), 20, "all 20 messages arrive over {url}");
    for (i, m) in received.iter().enumerate() {
        assert_eq!(*m, state(i as i64));
    }
    assert_eq!(sub.stats().decode_errors(), 1);
    assert_eq!(sub.stats().received(), 21);
}

#[test]
fn memq_typed_roundtrip() {
    typed_roundtrip("memq://");
}

#[test]
fn udpm_typed_roundtrip_in_private_netns() {
    if !common::netns::reexec_in_private_netns(
        module_path!(),
        "udpm_typed_roundtrip_in_private_netns",
    ) {
        return;
    }
    typed_roundtrip("udpm://239.255.76.67:7667?ttl=0");
}

#[test]
fn default_url_honours_lcm_default_url() {
    // memq:// through the environment: a publish is received in the same instance. The
    // variable is set for a child run of this test only: set_var here would give every
    // stack that another test of this binary starts afterwards a memq:// bus.
    if !common::rerun_alone(
        module_path!(),
        "default_url_honours_lcm_default_url",
        &[("LCM_DEFAULT_URL", "memq://")],
    ) {
        return;
    }
    assert_eq!(std::env::var("LCM_DEFAULT_URL").as_deref(), Ok("memq://"));
    let mut lcm = Lcm::new(None).expect("create from LCM_DEFAULT_URL");
    let n = Arc::new(AtomicUsize::new(0));
    let n2 = Arc::clone(&n);
    lcm.subscribe_raw("X", move |_| {
        n2.fetch_add(1, Ordering::SeqCst);
    })
    .expect("subscribe");
    lcm.publish_raw("X", b"hello").expect("publish");
    pump(&mut lcm, || n.load(Ordering::SeqCst) == 1);
    assert_eq!(n.load(Ordering::SeqCst), 1);
}

#[test]
fn unsubscribe_from_inside_its_own_handler_is_safe() {
    let mut lcm = Lcm::new(Some("memq://")).expect("create");
    let seen = Arc::new(AtomicUsize::new(0));
    let slot: Arc<std::sync::Mutex<Option<spine::lcm::Subscription>>> = Arc::default();
    let (seen2, slot2) = (Arc::clone(&seen), Arc::clone(&slot));
    let sub = lcm
        .subscribe_raw("U", move |_| {
            seen2.fetch_add(1, Ordering::SeqCst);
            if let Some(s) = slot2.lock().expect("lock").as_ref() {
                s.unsubscribe(); // from inside the handler
            }
        })
        .expect("subscribe");
    *slot.lock().expect("lock") = Some(sub.clone());
    // and a second subscription on the same channel that stays
    let other = Arc::new(AtomicUsize::new(0));
    let other2 = Arc::clone(&other);
    lcm.subscribe_raw("U", move |_| {
        other2.fetch_add(1, Ordering::SeqCst);
    })
    .expect("subscribe");
    for _ in 0..50 {
        lcm.publish_raw("U", b"x").expect("publish");
    }
    pump(&mut lcm, || other.load(Ordering::SeqCst) == 50);
    assert_eq!(
        seen.load(Ordering::SeqCst),
        1,
        "no delivery after unsubscribe"
    );
    assert_eq!(other.load(Ordering::SeqCst), 50);
    assert!(sub.is_cancelled());
    assert_eq!(
        lcm.subscription_count(),
        1,
        "the C subscription was released"
    );
}

#[test]
fn unsubscribe_from_another_thread_is_safe() {
    let mut lcm = Lcm::new(Some("memq://")).expect("create");
    let n = Arc::new(AtomicUsize::new(0));
    let n2 = Arc::clone(&n);
    let sub = lcm
        .subscribe_raw("V", move |_| {
            n2.fetch_add(1, Ordering::SeqCst);
        })
        .expect("subscribe");
    let s2 = sub.clone();
    std::thread::spawn(move || s2.unsubscribe())
        .join()
        .expect("join");
    lcm.publish_raw("V", b"x").expect("publish");
    let _ = lcm
        .handle_timeout(Duration::from_millis(50))
        .expect("handle");
    assert_eq!(n.load(Ordering::SeqCst), 0);
    assert_eq!(lcm.subscription_count(), 0);
}

#[test]
fn handler_panic_does_not_cross_ffi() {
    let mut lcm = Lcm::new(Some("memq://")).expect("create");
    lcm.subscribe_raw("P", |_| panic!("boom in handler"))
        .expect("subscribe");
    lcm.publish_raw("P", b"x").expect("publish");
    let mut err = None;
    for _ in 0..10 {
        if let Err(e) = lcm.handle_timeout(Duration::from_millis(50)) {
            err = Some(e);
            break;
        }
    }
    match err {
        Some(LcmError::HandlerPanicked { channel, message }) => {
            assert_eq!(channel, "P");
            assert!(message.contains("boom"));
        }
        other => panic!("expected HandlerPanicked, got {other:?}"),
    }
    assert_eq!(lcm.subscription_count(), 0);
    // the instance still works
    lcm.publish_raw("P", b"y").expect("publish after panic");
    let _ = lcm
        .handle_timeout(Duration::from_millis(20))
        .expect("handle");
}

#[test]
fn full_channel_queue_drops_and_counts_instead_of_blocking() {
    let mut lcm = Lcm::new(Some("memq://")).expect("create");
    let (sub, rx) = lcm.subscribe_raw_channel("Q", 5).expect("subscribe");
    lcm.set_queue_capacity(&sub, 1000).expect("capacity");
    for _ in 0..20 {
        lcm.publish_raw("Q", b"abc").expect("publish");
    }
    pump(&mut lcm, || sub.stats().received() == 20);
    assert_eq!(rx.len(), 5);
    assert_eq!(sub.stats().dropped(), 15);
}

#[test]
fn bad_arguments_are_errors() {
    assert!(matches!(
        Lcm::new(Some("nosuchprovider://")),
        Err(LcmError::Create { .. })
    ));
    assert!(matches!(Lcm::new(Some("memq://\0")), Err(LcmError::Nul(_))));
    let mut lcm = Lcm::new(Some("memq://")).expect("create");
    let long = "C".repeat(64);
    assert!(matches!(
        lcm.publish_raw(&long, b"x"),
        Err(LcmError::ChannelTooLong(_))
    ));
    assert!(matches!(
        lcm.subscribe_raw_channel("A", 0),
        Err(LcmError::Capacity(0))
    ));
    // encode error: length field disagrees with the array
    let mut bad = state(1);
    bad.num_joints = 3;
    assert!(matches!(
        lcm.publish("A", &bad),
        Err(LcmError::Encode { .. })
    ));
    assert!(bad.encode().is_err());
}

#[test]
fn publisher_is_usable_from_many_threads() {
    let mut lcm = Lcm::new(Some("memq://")).expect("create");
    let (sub, rx) = lcm.subscribe_raw_channel("M", 10_000).expect("subscribe");
    lcm.set_queue_capacity(&sub, 10_000).expect("capacity");
    let threads: Vec<_> = (0..4)
        .map(|_| {
            let p = lcm.publisher();
            std::thread::spawn(move || {
                for _ in 0..250 {
                    p.publish_raw("M", &[1, 2, 3]).expect("publish");
                }
            })
        })
        .collect();
    for t in threads {
        t.join().expect("join");
    }
    pump(&mut lcm, || rx.len() == 1000);
    assert_eq!(rx.len(), 1000);
}

/// `handle_timeout` waits for the time it is given, to the microsecond: a driver's answer
/// window is a fraction of a millisecond, and liblcm's own `lcm_handle_timeout` (whole
/// milliseconds) would turn a 300 µs wait into a poll that returns at once. A message
/// already queued is handled without waiting.
#[test]
fn handle_timeout_waits_sub_millisecond_timeouts_and_returns_on_a_message() {
    let mut lcm = Lcm::new(Some("memq://")).expect("create");
    let got = Arc::new(AtomicUsize::new(0));
    let g = Arc::clone(&got);
    let _sub = lcm
        .subscribe_raw("T", move |_| {
            g.fetch_add(1, Ordering::SeqCst);
        })
        .expect("subscribe");
    for us in [300u64, 700] {
        let t0 = Instant::now();
        assert!(!lcm
            .handle_timeout(Duration::from_micros(us))
            .expect("handle"));
        let waited = t0.elapsed();
        assert!(
            waited >= Duration::from_micros(us),
            "a {us} µs timeout returned after {waited:?}"
        );
    }
    lcm.publish_raw("T", b"x").expect("publish");
    assert!(lcm.handle_timeout(Duration::from_secs(5)).expect("handle"));
    assert_eq!(got.load(Ordering::SeqCst), 1);
}
