//! Acceptance tests of `spine::auth` (issue 10, library half): the signed envelope, key
//! files and their permissions, rotation, the access policy, replay protection, the e-stop
//! rule, single-bit-flip rejection, the `spine keys` CLI, and (ignored) the cost of
//! sign + verify for a 6-joint command. Pure: no network.

use std::os::unix::fs::PermissionsExt;
use std::process::Command;

use hmac::Mac;
use proptest::prelude::*;
use spine::auth::keys::{self, Key, KeyError, KeyRing};
use spine::auth::{
    compute_mac, decode_envelope, signed_t, EstopDecision, Policy, Principal, Reject, Signer,
    Verifier, MAC_DOMAIN,
};
use spine::msg::{estop_t, motor_command_t, setpoint_t};
use spine_lcmgen::runtime::Message;

const T0: i64 = 1_781_000_000_000_000; // µs since the epoch, a fixed "now" (2026)
const CMD: &str = "BALANCER/MOTOR_COMMAND";
const SETPOINT: &str = "BALANCER/SETPOINT";
const ESTOP: &str = "BALANCER/ESTOP";
const CONTROLLER_SRC: i64 = 1001;
const BRAIN_SRC: i64 = 2001;
const OPERATOR_SRC: i64 = 3001;

const POLICY: &str = r#"
tolerance_ms = 500

[[source]]
id = 1001
role = "controller"

[[source]]
id = 2001
role = "brain"

[[allow]]
roles = ["controller"]
robots = ["BALANCER", "ARM3"]
channels = ["MOTOR_COMMAND"]

[[allow]]
roles = ["brain"]
robots = ["BALANCER"]
channels = ["SETPOINT"]

[[allow]]
roles = ["operator"]
robots = ["*"]
channels = ["ESTOP"]

[[allow]]
roles = ["sheriff"]
robots = ["SPINE"]
channels = ["DEPUTY/ORDERS"]

[[allow]]
sources = [4242]
robots = ["ARM2"]
channels = ["*"]
"#;

fn key(role: &str, fill: u8) -> Key {
    Key::new(&format!("{role}-k{fill}"), role, vec![fill; 32], None, None).unwrap()
}

fn ring_of(keys: &[&Key]) -> KeyRing {
    let mut r = KeyRing::new();
    for k in keys {
        r.add((*k).clone()).unwrap();
    }
    r
}

fn policy() -> Policy {
    Policy::from_toml_str(POLICY, "test policy").unwrap()
}

/// Every key of the deployment; the driver's verifier holds them all.
fn all_keys() -> (Key, Key, Key) {
    (key("controller", 1), key("brain", 2), key("operator", 3))
}

fn driver_verifier() -> Verifier {
    let (c, b, o) = all_keys();
    Verifier::new(ring_of(&[&c, &b, &o]), policy())
}

fn signer(k: &Key, source_id: i64) -> Signer {
    Signer::with_first_seq(ring_of(&[k]), &k.role, source_id, 1).unwrap()
}

fn command(seq: i64) -> motor_command_t {
    motor_command_t {
        utime: T0,
        seq,
        source_id: CONTROLLER_SRC,
        session_id: 77,
        state_seq: seq,
        mode: motor_command_t::MODE_TORQUE,
        num_joints: 6,
        value: vec![0.1, -0.2, 0.3, -0.4, 0.5, -0.6],
        num_inner: 0,
        k4: vec![],
        qdd_ref: vec![],
        ..Default::default()
    }
}

fn signed_cmd(s: &mut Signer, channel: &str, utime: i64) -> Vec<u8> {
    s.sign_message(channel, utime, &command(s.next_seq()))
        .unwrap()
}

fn open(
    v: &mut Verifier,
    channel: &str,
    data: &[u8],
    recv: i64,
) -> Result<motor_command_t, Reject> {
    v.open::<motor_command_t>(channel, data, recv)
        .map(|o| o.msg)
}

/// An e-stop message signed by `s`, encoded.
fn signed_estop(s: &mut Signer, asserted: bool) -> Vec<u8> {
    s.sign(ESTOP, T0, &estop_bytes(asserted))
        .unwrap()
        .encode()
        .unwrap()
}

fn estop_bytes(asserted: bool) -> Vec<u8> {
    estop_t {
        utime: T0,
        seq: 1,
        source_id: OPERATOR_SRC,
        asserted,
        reason: "test".into(),
    }
    .encode()
    .unwrap()
}

// ---------------------------------------------------------------------------------------

#[test]
fn valid_command_is_accepted_and_decoded() {
    let (c, _, _) = all_keys();
    let mut s = signer(&c, CONTROLLER_SRC);
    let mut v = driver_verifier();
    let bytes = s.sign_message(CMD, T0, &command(5)).unwrap();
    let o = v.open::<motor_command_t>(CMD, &bytes, T0 + 300).unwrap();
    assert_eq!(o.msg, command(5));
    assert_eq!(o.source_id, CONTROLLER_SRC);
    assert_eq!(o.key.role, "controller");
    assert_eq!(o.seq, 1);
    assert_eq!(v.counters().accepted, 1);
    // the envelope is an ordinary LCM message: LCM tools can decode it
    let env = signed_t::decode(&bytes).unwrap();
    assert_eq!(env.payload_fingerprint as u64, motor_command_t::FINGERPRINT);
    assert_eq!(env.payload, command(5).encode().unwrap());
}

#[test]
fn mac_is_hmac_sha256_over_the_documented_layout() {
    let (c, _, _) = all_keys();
    let mut s = signer(&c, CONTROLLER_SRC);
    let env = s.sign(CMD, T0, &command(1).encode().unwrap()).unwrap();
    let mut m = hmac::Hmac::<sha2::Sha256>::new_from_slice(c.secret()).unwrap();
    let lp = |m: &mut hmac::Hmac<sha2::Sha256>, b: &[u8]| {
        m.update(&(b.len() as u32).to_be_bytes());
        m.update(b);
    };
    lp(&mut m, MAC_DOMAIN);
    lp(&mut m, CMD.as_bytes());
    m.update(&env.source_id.to_be_bytes());
    m.update(&env.seq.to_be_bytes());
    m.update(&env.utime.to_be_bytes());
    lp(&mut m, env.key_id.as_bytes());
    m.update(&env.payload_fingerprint.to_be_bytes());
    lp(&mut m, &env.payload);
    let tag: [u8; 32] = m.finalize().into_bytes().into();
    assert_eq!(env.mac, tag);
    assert_eq!(compute_mac(&c, CMD, &env), tag);
}

#[test]
fn unsigned_command_is_rejected() {
    let mut v = driver_verifier();
    let raw = command(1).encode().unwrap();
    assert_eq!(open(&mut v, CMD, &raw, T0), Err(Reject::Unsigned));
    assert_eq!(open(&mut v, CMD, &[1, 2, 3], T0), Err(Reject::Malformed));
    assert_eq!(open(&mut v, CMD, &[], T0), Err(Reject::Malformed));
    assert_eq!(v.counters().rejected_for(Reject::Unsigned), 1);
    assert_eq!(v.counters().rejected_for(Reject::Malformed), 2);
}

#[test]
fn wrong_key_is_rejected() {
    let mut v = driver_verifier();
    // same key id as the real controller key, different secret: an impostor
    let fake = Key::new("controller-k1", "controller", vec![9; 32], None, None).unwrap();
    let mut s = signer(&fake, CONTROLLER_SRC);
    assert_eq!(
        open(&mut v, CMD, &signed_cmd(&mut s, CMD, T0), T0),
        Err(Reject::BadMac)
    );
    // a key the driver does not know
    let stranger = key("controller", 7);
    let mut s = signer(&stranger, CONTROLLER_SRC);
    assert_eq!(
        open(&mut v, CMD, &signed_cmd(&mut s, CMD, T0), T0),
        Err(Reject::UnknownKey)
    );
    assert_eq!(v.counters().accepted, 0);
}

#[test]
fn replays_are_rejected() {
    let (c, _, _) = all_keys();
    let mut s = signer(&c, CONTROLLER_SRC);
    let mut v = driver_verifier();
    let first = signed_cmd(&mut s, CMD, T0);
    let second = signed_cmd(&mut s, CMD, T0 + 1000);
    let third = signed_cmd(&mut s, CMD, T0 + 2000);
    assert!(open(&mut v, CMD, &first, T0).is_ok());
    // the same message again
    assert_eq!(open(&mut v, CMD, &first, T0 + 10), Err(Reject::Replayed));
    assert!(open(&mut v, CMD, &third, T0 + 2000).is_ok());
    // an older valid message, still inside the time window
    assert_eq!(open(&mut v, CMD, &second, T0 + 2100), Err(Reject::Replayed));
    // the same seq with a new stamp (re-signed by the key holder, so authentic)
    let again = s
        .sign_with_seq(CMD, 3, T0 + 3000, &command(9).encode().unwrap())
        .unwrap()
        .encode()
        .unwrap();
    assert_eq!(open(&mut v, CMD, &again, T0 + 3000), Err(Reject::Replayed));
    // an old valid message outside the window
    let mut v2 = driver_verifier();
    assert_eq!(open(&mut v2, CMD, &first, T0 + 600_000), Err(Reject::Stale));
    // ... and one from the future
    assert_eq!(open(&mut v2, CMD, &third, T0 - 600_000), Err(Reject::Stale));
    assert_eq!(v.counters().rejected_for(Reject::Replayed), 3);
}

#[test]
fn replay_state_is_per_key_and_source() {
    let (c, _, _) = all_keys();
    let mut v = Verifier::new(ring_of(&[&c]), policy());
    // two unbound source ids with the controller key, each with its own sequence
    let mut a = signer(&c, 5);
    let mut b = signer(&c, 6);
    assert!(open(&mut v, CMD, &signed_cmd(&mut a, CMD, T0), T0).is_ok());
    assert!(open(&mut v, CMD, &signed_cmd(&mut b, CMD, T0), T0).is_ok());
    assert!(open(&mut v, CMD, &signed_cmd(&mut a, CMD, T0 + 1), T0 + 1).is_ok());
}

#[test]
fn restarted_sender_resynchronises_only_after_the_window() {
    let (c, _, _) = all_keys();
    let mut v = driver_verifier();
    let mut s = Signer::with_first_seq(ring_of(&[&c]), "controller", CONTROLLER_SRC, 1000).unwrap();
    assert!(open(&mut v, CMD, &signed_cmd(&mut s, CMD, T0), T0).is_ok());
    // restart with a lower seq inside the window: indistinguishable from a replay
    let mut r = Signer::with_first_seq(ring_of(&[&c]), "controller", CONTROLLER_SRC, 1).unwrap();
    assert_eq!(
        open(
            &mut v,
            CMD,
            &signed_cmd(&mut r, CMD, T0 + 100_000),
            T0 + 100_000
        ),
        Err(Reject::Replayed)
    );
    // quiet for longer than the tolerance: every old message would be stale, so accept
    assert!(open(
        &mut v,
        CMD,
        &signed_cmd(&mut r, CMD, T0 + 700_000),
        T0 + 700_000
    )
    .is_ok());
    // a Signer::new starts its seq at the wall clock, so a real restart is above anyway
    let n = Signer::new(ring_of(&[&c]), "controller", CONTROLLER_SRC).unwrap();
    assert!(n.next_seq() > T0 / 2);
}

#[test]
fn another_roles_source_id_without_its_key_is_rejected() {
    let (_, b, _) = all_keys();
    let mut v = driver_verifier();
    // the brain's key, claiming the controller's source id
    let mut s = signer(&b, CONTROLLER_SRC);
    assert_eq!(
        open(&mut v, CMD, &signed_cmd(&mut s, CMD, T0), T0),
        Err(Reject::NotAuthorised)
    );
    // the brain's key with its own source id: still not allowed to command motors
    let mut s = signer(&b, BRAIN_SRC);
    assert_eq!(
        open(&mut v, CMD, &signed_cmd(&mut s, CMD, T0), T0),
        Err(Reject::NotAuthorised)
    );
    // but allowed on SETPOINT
    let sp = setpoint_t {
        utime: T0,
        num_joints: 0,
        ..Default::default()
    };
    let bytes = s.sign_message(SETPOINT, T0, &sp).unwrap();
    assert!(v.open::<setpoint_t>(SETPOINT, &bytes, T0).is_ok());
    // the controller key on another robot's driver it is not allowed on
    let (c, _, _) = all_keys();
    let mut s = signer(&c, CONTROLLER_SRC);
    let ch = "ARM2/MOTOR_COMMAND";
    assert_eq!(
        open(&mut v, ch, &signed_cmd(&mut s, ch, T0), T0),
        Err(Reject::NotAuthorised)
    );
    assert_eq!(v.counters().rejected_for(Reject::NotAuthorised), 3);
}

#[test]
fn expired_and_not_yet_valid_keys_are_rejected() {
    let old = Key::new(
        "controller-old",
        "controller",
        vec![4; 32],
        None,
        Some(T0 - 1),
    )
    .unwrap();
    let future = Key::new(
        "controller-new",
        "controller",
        vec![5; 32],
        Some(T0 + 1_000_000),
        None,
    )
    .unwrap();
    let mut v = Verifier::new(ring_of(&[&old, &future]), policy());
    // signers use their own clock; sign at a time the key was valid, receive now
    let mut s = Signer::with_first_seq(ring_of(&[&old]), "controller", CONTROLLER_SRC, 1).unwrap();
    let env = s
        .sign_with_seq(CMD, 1, T0 - 100, &command(1).encode().unwrap())
        .unwrap()
        .encode()
        .unwrap();
    assert_eq!(open(&mut v, CMD, &env, T0), Err(Reject::KeyExpired));
    let mut s =
        Signer::with_first_seq(ring_of(&[&future]), "controller", CONTROLLER_SRC, 1).unwrap();
    let env = s
        .sign_with_seq(CMD, 1, T0 + 1_000_000, &command(1).encode().unwrap())
        .unwrap()
        .encode()
        .unwrap();
    // receiver's clock is still before not_before (and the stamp within tolerance)
    assert_eq!(
        open(&mut v, CMD, &env, T0 + 999_000),
        Err(Reject::KeyExpired)
    );
    assert!(open(&mut v, CMD, &env, T0 + 1_000_000).is_ok());
    // the signer refuses to use a key outside its window
    let mut s = Signer::with_first_seq(ring_of(&[&old]), "controller", CONTROLLER_SRC, 1).unwrap();
    let e = s.sign(CMD, T0, &command(1).encode().unwrap()).unwrap_err();
    assert!(e.to_string().contains("no key for role"), "{e}");
}

#[test]
fn tampering_is_rejected() {
    let (c, _, _) = all_keys();
    let mut s = signer(&c, CONTROLLER_SRC);
    let env = s.sign(CMD, T0, &command(1).encode().unwrap()).unwrap();
    type Tamper = (&'static str, fn(&mut signed_t), Reject);
    let cases: [Tamper; 8] = [
        ("payload", |e| e.payload[20] ^= 0x01, Reject::BadMac),
        ("seq", |e| e.seq += 1, Reject::BadMac),
        ("utime", |e| e.utime += 1, Reject::BadMac),
        ("source_id", |e| e.source_id = 1002, Reject::BadMac),
        ("mac", |e| e.mac[31] ^= 0x80, Reject::BadMac),
        ("key_id", |e| e.key_id = "brain-k2".into(), Reject::BadMac),
        (
            "fingerprint",
            |e| e.payload_fingerprint ^= 1,
            Reject::Malformed,
        ),
        (
            "length",
            |e| {
                e.payload.push(0);
                e.payload_len += 1;
            },
            Reject::BadMac,
        ),
    ];
    for (what, f, want) in cases {
        let mut t = env.clone();
        f(&mut t);
        let mut v = driver_verifier();
        assert_eq!(
            v.verify(CMD, &t, T0).map(|_| ()),
            Err(want),
            "tampered {what}"
        );
    }
    // the untouched one on another channel: the channel is inside the MAC
    let mut v = driver_verifier();
    assert_eq!(
        v.verify("ARM3/MOTOR_COMMAND", &env, T0).map(|_| ()),
        Err(Reject::BadMac)
    );
    assert!(v.verify(CMD, &env, T0).is_ok());
}

#[test]
fn any_single_bit_flip_of_an_encoded_envelope_is_rejected() {
    let (c, _, _) = all_keys();
    let mut s = signer(&c, CONTROLLER_SRC);
    let bytes = signed_cmd(&mut s, CMD, T0);
    assert!(open(&mut driver_verifier(), CMD, &bytes, T0).is_ok());
    let mut reasons = std::collections::BTreeMap::new();
    for bit in 0..bytes.len() * 8 {
        let mut b = bytes.clone();
        b[bit / 8] ^= 1 << (bit % 8);
        let mut v = driver_verifier();
        let r = open(&mut v, CMD, &b, T0);
        let reason = r.expect_err(&format!("bit {bit} flipped was accepted"));
        *reasons.entry(reason.counter_name()).or_insert(0) += 1;
    }
    // most flips land in the MAC-covered fields or the MAC itself
    assert!(
        reasons.get("auth_rejected_bad_mac").copied().unwrap_or(0) > bytes.len() * 4,
        "{reasons:?}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    #[test]
    fn random_commands_with_a_flipped_bit_are_rejected(
        value in proptest::collection::vec(-100.0f64..100.0, 0..8),
        seq in 1i64..1_000_000,
        bit in any::<prop::sample::Index>(),
    ) {
        let (c, _, _) = all_keys();
        let mut s = Signer::with_first_seq(ring_of(&[&c]), "controller", CONTROLLER_SRC, seq).unwrap();
        let mut cmd = command(seq);
        cmd.num_joints = value.len() as i32;
        cmd.value = value;
        let bytes = s.sign_message(CMD, T0, &cmd).unwrap();
        prop_assert_eq!(open(&mut driver_verifier(), CMD, &bytes, T0), Ok(cmd));
        let i = bit.index(bytes.len() * 8);
        let mut b = bytes.clone();
        b[i / 8] ^= 1 << (i % 8);
        prop_assert!(open(&mut driver_verifier(), CMD, &b, T0).is_err());
    }
}

#[test]
fn authentic_but_undecodable_payloads_are_malformed() {
    let (c, _, _) = all_keys();
    let mut s = signer(&c, CONTROLLER_SRC);
    let mut v = driver_verifier();
    // a motor_command_t fingerprint followed by too few bytes
    let mut junk = motor_command_t::FINGERPRINT.to_be_bytes().to_vec();
    junk.extend_from_slice(&[0; 5]);
    let env = s.sign(CMD, T0, &junk).unwrap().encode().unwrap();
    assert_eq!(open(&mut v, CMD, &env, T0), Err(Reject::Malformed));
    // a valid setpoint_t on the command channel
    let sp = setpoint_t::default();
    let env = s.sign_message(CMD, T0, &sp).unwrap();
    assert_eq!(open(&mut v, CMD, &env, T0), Err(Reject::Malformed));
    // the signer refuses a payload without a fingerprint
    assert!(s.sign(CMD, T0, &[1, 2, 3]).is_err());
}

#[test]
fn trailing_bytes_are_malformed() {
    let (c, _, _) = all_keys();
    let mut s = signer(&c, CONTROLLER_SRC);
    let mut bytes = signed_cmd(&mut s, CMD, T0);
    bytes.push(0);
    assert_eq!(decode_envelope(&bytes).map(|_| ()), Err(Reject::Malformed));
}

#[test]
fn rotation_overlap_accepts_both_keys_then_only_the_new_one() {
    let old = Key::new(
        "controller-a",
        "controller",
        vec![1; 32],
        Some(T0 - 3_600_000_000),
        None,
    )
    .unwrap();
    let overlap_us = 10_000_000;
    let (rotated, new_ids) = keys::rotate(std::slice::from_ref(&old), T0, overlap_us).unwrap();
    assert_eq!(rotated.len(), 2);
    assert_eq!(new_ids.len(), 1);
    assert_eq!(rotated[0].not_after_us, Some(T0 + overlap_us));
    assert_eq!(rotated[1].not_before_us, Some(T0));
    assert_eq!(rotated[1].role, "controller");
    assert_ne!(rotated[1].fingerprint(), old.fingerprint());
    let new_ring = ring_of(&rotated.iter().collect::<Vec<_>>());
    // a host still on the old file, and one on the new file (which signs with the new key)
    let mut old_signer =
        Signer::with_first_seq(ring_of(&[&old]), "controller", CONTROLLER_SRC, 1).unwrap();
    let mut new_signer = Signer::with_first_seq(new_ring.clone(), "controller", 1002, 1).unwrap();
    let mut v = Verifier::new(new_ring, policy());
    let t = T0 + 1_000_000;
    let a = old_signer
        .sign(CMD, t, &command(1).encode().unwrap())
        .unwrap();
    let b = new_signer
        .sign(CMD, t, &command(1).encode().unwrap())
        .unwrap();
    assert_eq!(b.key_id, new_ids[0]);
    assert!(v.verify(CMD, &a, t).is_ok(), "old key inside the overlap");
    assert!(v.verify(CMD, &b, t).is_ok(), "new key inside the overlap");
    let t = T0 + overlap_us + 1_000_000;
    let a = old_signer
        .sign(CMD, t, &command(2).encode().unwrap())
        .unwrap();
    let b = new_signer
        .sign(CMD, t, &command(2).encode().unwrap())
        .unwrap();
    assert_eq!(
        v.verify(CMD, &a, t).map(|_| ()),
        Err(Reject::KeyExpired),
        "old key after the overlap"
    );
    assert!(v.verify(CMD, &b, t).is_ok(), "new key after the overlap");
}

#[test]
fn key_files_round_trip_with_mode_0600_and_loose_modes_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("controller.key");
    let k = Key::generate("controller", Some(T0)).unwrap();
    assert!(k.key_id.starts_with("controller-") && k.key_id.ends_with(&k.fingerprint()));
    assert_eq!(k.fingerprint().len(), 16);
    keys::write_key_file(&p, std::slice::from_ref(&k), false).unwrap();
    let mode = std::fs::metadata(&p).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600);
    let back = keys::load_key_file(&p).unwrap();
    assert_eq!(back, vec![k.clone()]);
    let text = std::fs::read_to_string(&p).unwrap();
    assert!(text.contains(&k.fingerprint()));
    // no overwrite without asking
    assert!(matches!(
        keys::write_key_file(&p, std::slice::from_ref(&k), false),
        Err(KeyError::Exists { .. })
    ));
    for loose in [0o640, 0o604, 0o660, 0o644, 0o607, 0o610] {
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(loose)).unwrap();
        let e = keys::load_key_file(&p).unwrap_err();
        assert!(matches!(e, KeyError::Permissions { .. }), "{loose:o}: {e}");
        assert!(e.to_string().contains("chmod 600"), "{e}");
        assert!(KeyRing::load(&[&p]).is_err());
    }
    std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o400)).unwrap();
    assert!(keys::load_key_file(&p).is_ok());
}

#[test]
fn key_files_of_another_user_are_refused() {
    use std::os::unix::fs::MetadataExt;
    let me = std::fs::metadata("/proc/self").unwrap().uid();
    if me != 0 {
        eprintln!("not root: cannot chown a file to another user; skipped");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("k.key");
    keys::write_key_file(&p, &[key("controller", 1)], false).unwrap();
    std::os::unix::fs::chown(&p, Some(65534), None).unwrap();
    let e = keys::load_key_file(&p).unwrap_err();
    assert!(matches!(e, KeyError::Owner { owner: 65534, .. }), "{e}");
    // root's files are accepted (as ssh does)
    std::os::unix::fs::chown(&p, Some(0), None).unwrap();
    assert!(keys::load_key_file(&p).is_ok());
}

#[test]
fn bad_key_files_give_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
        p
    };
    let hex64 = "ab".repeat(32);
    let cases = [
        ("empty", String::new(), "no [[key]]"),
        ("toml", "[[key]\n".to_string(), "invalid key file"),
        ("hex", "[[key]]\nkey_id=\"a\"\nrole=\"r\"\nsecret=\"xyz\"\n".into(), "hex"),
        ("short", "[[key]]\nkey_id=\"a\"\nrole=\"r\"\nsecret=\"abcd\"\n".into(), "bytes"),
        ("id", format!("[[key]]\nkey_id=\"a b\"\nrole=\"r\"\nsecret=\"{hex64}\"\n"), "may only contain"),
        (
            "local-time",
            format!("[[key]]\nkey_id=\"a\"\nrole=\"r\"\nsecret=\"{hex64}\"\nnot_after=2026-01-01T00:00:00\n"),
            "offset",
        ),
        (
            "window",
            format!("[[key]]\nkey_id=\"a\"\nrole=\"r\"\nsecret=\"{hex64}\"\nnot_before=2026-01-02T00:00:00Z\nnot_after=2026-01-01T00:00:00Z\n"),
            "before",
        ),
        ("unknown-field", format!("[[key]]\nkey_id=\"a\"\nrole=\"r\"\nsecret=\"{hex64}\"\nfoo=1\n"), "unknown field"),
    ];
    for (name, text, want) in cases {
        let p = write(name, &text);
        let e = keys::load_key_file(&p).unwrap_err().to_string();
        assert!(e.contains(want) && e.contains(name), "{name}: {e}");
    }
    assert!(keys::load_key_file(&dir.path().join("missing")).is_err());
    assert!(matches!(
        keys::load_key_file(dir.path()),
        Err(KeyError::NotAFile { .. }) | Err(KeyError::Io { .. })
    ));
    // one id, two secrets across files
    let a = write(
        "a",
        &format!("[[key]]\nkey_id=\"x\"\nrole=\"r\"\nsecret=\"{hex64}\"\n"),
    );
    let b = write(
        "b",
        &format!(
            "[[key]]\nkey_id=\"x\"\nrole=\"r\"\nsecret=\"{}\"\n",
            "cd".repeat(32)
        ),
    );
    assert!(matches!(
        KeyRing::load(&[&a, &b]),
        Err(KeyError::Conflict { .. })
    ));
    assert_eq!(KeyRing::load(&[&a, &a]).unwrap().len(), 1);
}

#[test]
fn estop_assertion_is_always_obeyed_and_release_needs_an_authorised_signature() {
    let (c, _, o) = all_keys();
    let mut v = driver_verifier();
    // unsigned assertion: obeyed
    assert!(matches!(
        v.estop(ESTOP, &estop_bytes(true), T0),
        EstopDecision::Assert {
            authenticated: false,
            ..
        }
    ));
    // unsigned release: ignored
    assert!(matches!(
        v.estop(ESTOP, &estop_bytes(false), T0),
        EstopDecision::Reject(Reject::Unsigned)
    ));
    // signed release by the operator: accepted
    let mut op = signer(&o, OPERATOR_SRC);
    let rel = signed_estop(&mut op, false);
    match v.estop(ESTOP, &rel, T0) {
        EstopDecision::Release {
            source_id,
            key,
            msg,
        } => {
            assert_eq!(source_id, OPERATOR_SRC);
            assert_eq!(key.role, "operator");
            assert!(!msg.asserted);
        }
        d => panic!("expected a release, got {d:?}"),
    }
    // the same release replayed: ignored
    assert!(matches!(
        v.estop(ESTOP, &rel, T0 + 1),
        EstopDecision::Reject(Reject::Replayed)
    ));
    // a release signed by the controller (not allowed to release): ignored
    let mut cs = signer(&c, CONTROLLER_SRC);
    let rel = signed_estop(&mut cs, false);
    assert!(matches!(
        v.estop(ESTOP, &rel, T0),
        EstopDecision::Reject(Reject::NotAuthorised)
    ));
    // signed assertion by anyone, authorised or not, even with a broken MAC: obeyed
    let asrt = signed_estop(&mut op, true);
    assert!(matches!(
        v.estop(ESTOP, &asrt, T0),
        EstopDecision::Assert {
            authenticated: true,
            ..
        }
    ));
    let asrt = cs.sign(ESTOP, T0, &estop_bytes(true)).unwrap();
    let mut bad = asrt.clone();
    bad.mac[0] ^= 1;
    assert!(matches!(
        v.estop(ESTOP, &bad.encode().unwrap(), T0),
        EstopDecision::Assert {
            authenticated: false,
            ..
        }
    ));
    assert!(matches!(
        v.estop(ESTOP, &asrt.encode().unwrap(), T0),
        EstopDecision::Assert {
            authenticated: false,
            ..
        }
    ));
    // garbage: ignored
    assert!(matches!(
        v.estop(ESTOP, &[0; 3], T0),
        EstopDecision::Reject(Reject::Malformed)
    ));
    assert!(matches!(
        v.estop(ESTOP, &command(1).encode().unwrap(), T0),
        EstopDecision::Reject(Reject::Unsigned)
    ));
    assert_eq!(v.counters().estop_asserts_unauthenticated, 3);
    assert!(v
        .policy()
        .may_release_estop("operator", OPERATOR_SRC, "ARM3"));
    assert!(!v
        .policy()
        .may_release_estop("controller", CONTROLLER_SRC, "BALANCER"));
}

#[test]
fn policy_allows_what_it_says() {
    let p = policy();
    assert!(p.allows(Principal::Role("controller"), "BALANCER/MOTOR_COMMAND"));
    assert!(p.allows(Principal::Role("controller"), "ARM3/MOTOR_COMMAND"));
    assert!(!p.allows(Principal::Role("controller"), "ARM2/MOTOR_COMMAND"));
    assert!(!p.allows(Principal::Role("controller"), "BALANCER/SETPOINT"));
    assert!(p.allows(Principal::Role("sheriff"), "SPINE/DEPUTY/ORDERS"));
    assert!(!p.allows(Principal::Role("sheriff"), "SPINE/DEPUTY/INFO"));
    assert!(p.allows(Principal::Role("operator"), "ANY/ESTOP"));
    assert!(!p.allows(Principal::Role("nobody"), "BALANCER/MOTOR_COMMAND"));
    assert!(!p.allows(Principal::Role("controller"), "MOTOR_COMMAND"));
    // a source id has its bound role's permissions, or its own rules
    assert!(p.allows(Principal::Source(CONTROLLER_SRC), "BALANCER/MOTOR_COMMAND"));
    assert!(!p.allows(Principal::Source(BRAIN_SRC), "BALANCER/MOTOR_COMMAND"));
    assert!(p.allows(Principal::Source(4242), "ARM2/MOTOR_COMMAND"));
    assert!(p.allows(Principal::Source(4242), "ARM2/SETPOINT"));
    assert!(!p.allows(Principal::Source(4242), "ARM3/SETPOINT"));
    assert_eq!(p.authorise("anyrole", 4242, "ARM2/SETPOINT"), Ok(()));
    assert_eq!(
        p.authorise("brain", CONTROLLER_SRC, CMD),
        Err(Reject::NotAuthorised)
    );
    assert_eq!(p.tolerance_us, 500_000);
    // strict mode: only bound sources
    let strict =
        Policy::from_toml_str(&format!("require_bound_sources = true\n{POLICY}"), "p").unwrap();
    assert_eq!(
        strict.authorise("controller", 5, CMD),
        Err(Reject::NotAuthorised)
    );
    assert_eq!(strict.authorise("controller", CONTROLLER_SRC, CMD), Ok(()));
    // errors
    for (bad, want) in [
        (
            "[[source]]\nid = 1\nrole = \"a\"\n[[source]]\nid = 1\nrole = \"b\"\n",
            "two roles",
        ),
        (
            "[[allow]]\nrobots = [\"*\"]\nchannels = [\"*\"]\n",
            "no roles",
        ),
        (
            "[[allow]]\nroles = [\"a\"]\nrobots = []\nchannels = [\"*\"]\n",
            "robots",
        ),
        ("tolerance_ms = 0\n", "tolerance_ms"),
        ("typo = 1\n", "unknown field"),
    ] {
        let e = Policy::from_toml_str(bad, "p.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains(want) && e.contains("p.toml"), "{e}");
    }
    // the default policy allows nothing
    assert!(!Policy::default().allows(Principal::Role("controller"), CMD));
}

#[test]
fn replay_table_is_bounded_and_forgets_only_quiet_sources() {
    let (c, _, _) = all_keys();
    let p = Policy::from_toml_str(&format!("max_sources = 2\n{POLICY}"), "p").unwrap();
    let mut v = Verifier::new(ring_of(&[&c]), p);
    let mut s: Vec<Signer> = (10..13).map(|id| signer(&c, id)).collect();
    assert!(open(&mut v, CMD, &signed_cmd(&mut s[0], CMD, T0), T0).is_ok());
    assert!(open(&mut v, CMD, &signed_cmd(&mut s[1], CMD, T0), T0).is_ok());
    assert_eq!(
        open(
            &mut v,
            CMD,
            &signed_cmd(&mut s[2], CMD, T0 + 1000),
            T0 + 1000
        ),
        Err(Reject::ReplayTableFull)
    );
    let t = T0 + 2_000_000;
    assert!(open(&mut v, CMD, &signed_cmd(&mut s[2], CMD, t), t).is_ok());
}

#[test]
fn counters_have_distinct_status_names() {
    let mut v = driver_verifier();
    let _ = open(&mut v, CMD, &command(1).encode().unwrap(), T0);
    let c = v.counters().status_counters();
    let mut names: Vec<&str> = c.iter().map(|(n, _)| *n).collect();
    assert_eq!(names.len(), Reject::ALL.len() + 2);
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), Reject::ALL.len() + 2);
    assert!(c.contains(&("auth_rejected_unsigned", 1)));
    assert!(c.contains(&("auth_accepted", 0)));
}

#[test]
fn keys_cli_generates_fingerprints_and_rotates() {
    let bin = env!("CARGO_BIN_EXE_spine");
    let dir = tempfile::tempdir().unwrap();
    let old = dir.path().join("ctl.key");
    let new = dir.path().join("ctl.key.new");
    let run = |args: &[&str]| {
        let o = Command::new(bin).args(args).output().unwrap();
        (
            o.status.success(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let (ok, out, err) = run(&[
        "keys",
        "generate",
        "--role",
        "controller",
        "--out",
        old.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("fingerprint"), "{out}");
    let mode = std::fs::metadata(&old).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600);
    let k = keys::load_key_file(&old).unwrap().remove(0);
    let (ok, out, _) = run(&["keys", "fingerprint", old.to_str().unwrap()]);
    assert!(
        ok && out.contains(&k.fingerprint()) && out.contains("(valid)"),
        "{out}"
    );
    assert!(
        !out.contains(&keys::hex(k.secret())),
        "the secret must never be printed"
    );
    // exists: refused
    let (ok, _, err) = run(&[
        "keys",
        "generate",
        "--role",
        "controller",
        "--out",
        old.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("already exists"), "{err}");
    let (ok, out, err) = run(&[
        "keys",
        "rotate",
        "--in",
        old.to_str().unwrap(),
        "--out",
        new.to_str().unwrap(),
        "--overlap-s",
        "60",
    ]);
    assert!(ok, "{err}");
    assert_eq!(out.matches("(valid)").count(), 2, "{out}");
    let ks = keys::load_key_file(&new).unwrap();
    assert_eq!(ks.len(), 2);
    let overlap = ks[0].not_after_us.unwrap() - ks[1].not_before_us.unwrap();
    assert!((59_000_000..=61_000_000).contains(&overlap), "{overlap}");
    // loose permissions: a clear error, nonzero exit
    std::fs::set_permissions(&old, std::fs::Permissions::from_mode(0o644)).unwrap();
    let (ok, _, err) = run(&["keys", "fingerprint", old.to_str().unwrap()]);
    assert!(
        !ok && err.contains("too open") && err.contains("chmod 600"),
        "{err}"
    );
    let (ok, out, _) = run(&["keys", "--help"]);
    assert!(ok && out.contains("generate") && out.contains("rotate"));
}

/// Cost of sign + verify of a 6-joint `motor_command_t`, ns per message: 15 batches of
/// 20 000, reporting the fastest and the median batch (the machine is shared, so the
/// fastest batch is the code's cost and the median what a loaded host sees). Run with
/// `cargo test -p spine --test it auth::sign_verify_cost -- --ignored --nocapture`.
#[test]
#[ignore]
fn sign_verify_cost() {
    let (c, _, _) = all_keys();
    let mut s = signer(&c, CONTROLLER_SRC);
    let mut v = driver_verifier();
    let cmd = command(1);
    let env = s.sign(CMD, T0, &cmd.encode().unwrap()).unwrap();
    let n = 20_000;
    let mut frames = Vec::with_capacity(n);
    let (mut sign, mut verify, mut mac) = (Vec::new(), Vec::new(), Vec::new());
    let mut utime = T0;
    for _ in 0..15 {
        frames.clear();
        let t = std::time::Instant::now();
        for i in 0..n {
            frames.push(s.sign_message(CMD, utime + i as i64, &cmd).unwrap());
        }
        sign.push(t.elapsed().as_nanos() as f64 / n as f64);
        let t = std::time::Instant::now();
        for (i, f) in frames.iter().enumerate() {
            let o = v.open::<motor_command_t>(CMD, f, utime + i as i64).unwrap();
            std::hint::black_box(o);
        }
        verify.push(t.elapsed().as_nanos() as f64 / n as f64);
        utime += n as i64;
        // the MAC alone, for comparison (the rest is encoding, decoding and checks)
        let t = std::time::Instant::now();
        for _ in 0..n {
            std::hint::black_box(compute_mac(&c, CMD, std::hint::black_box(&env)));
        }
        mac.push(t.elapsed().as_nanos() as f64 / n as f64);
    }
    let stats = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        (v[0], v[v.len() / 2])
    };
    let ((s_min, s_med), (v_min, v_med), (m_min, m_med)) =
        (stats(&mut sign), stats(&mut verify), stats(&mut mac));
    println!(
        "auth cost, 6-joint motor_command_t ({} B payload, {} B envelope), ns/message, \
         fastest batch / median batch: sign {s_min:.0} / {s_med:.0}, verify+decode \
         {v_min:.0} / {v_med:.0}, total {:.0} / {:.0}; HMAC alone {m_min:.0} / {m_med:.0}",
        cmd.encoded_size(),
        frames[0].len(),
        s_min + v_min,
        s_med + v_med
    );
    assert_eq!(v.counters().accepted, 15 * n as u64);
}

/// `open_into` (the controller's allocation-free path) decides exactly as `open_from`.
#[test]
fn open_into_agrees_with_open_from_on_every_outcome() {
    let (c, b, _) = all_keys();
    let ch = "ARM3/MOTOR_COMMAND";
    let mut good = signer(&c, CONTROLLER_SRC);
    let mut brain = signer(&b, CONTROLLER_SRC);
    let mut other_src = signer(&c, CONTROLLER_SRC + 1); // envelope says +1, message says CONTROLLER_SRC
    let first = signed_cmd(&mut good, ch, T0);
    let mut tampered = signed_cmd(&mut good, ch, T0 + 1);
    let n = tampered.len();
    tampered[n - 40] ^= 1;
    let cases: Vec<Vec<u8>> = vec![
        first.clone(),
        first.clone(), // replayed
        signed_cmd(&mut good, ch, T0 + 2),
        tampered,
        command(9).encode().unwrap(), // unsigned
        signed_cmd(&mut brain, ch, T0 + 3),
        signed_cmd(&mut other_src, ch, T0 + 4),
        signed_cmd(&mut good, ch, T0 + 10_000_000), // stale
        vec![1, 2, 3],
        first[..first.len() - 1].to_vec(),
    ];
    let mut a = driver_verifier();
    let mut b2 = driver_verifier();
    let mut out = motor_command_t::default();
    let mut outcomes = Vec::new();
    for (i, data) in cases.iter().enumerate() {
        let x = a
            .open_from::<motor_command_t>(ch, data, T0 + 5, |m| m.source_id)
            .map(|o| (o.msg, o.source_id, o.seq));
        let y = b2
            .open_into(ch, data, T0 + 5, &mut out, |m| m.source_id)
            .map(|v| (out.clone(), v.source_id, v.seq));
        assert_eq!(x, y, "case {i}");
        outcomes.push(x.map(|_| ()));
    }
    assert_eq!(a.counters(), b2.counters());
    use Reject::*;
    assert_eq!(
        outcomes,
        vec![
            Ok(()),
            Err(Replayed),
            Ok(()),
            Err(BadMac),
            Err(Unsigned),
            Err(NotAuthorised),
            Err(SourceMismatch),
            Err(Stale),
            Err(Malformed),
            Err(Malformed),
        ]
    );
}
