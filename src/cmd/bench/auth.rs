//! `spine bench auth`: what signed channels cost per message, in-process — sign (encode,
//! `Signer::sign_message`), verify (`Verifier::open_from`), both fused, and HMAC-SHA256
//! alone, against the plain encode and decode of the same 6-joint motor command and the
//! 2 µs goal. `stack` reuses [`time_auth`] for what signing adds to a round trip.

use std::hint::black_box;

use anyhow::{anyhow, bail, Result};
use serde_json::{json, Value};
use spine::msg::{motor_command_t, Message};
use spine_bench_harness::{best, median, ns_per, rotation, sums, try_ns_per};

use super::{emit, r3, BenchArgs};

/// The channel the auth benchmark signs for (`<ROBOT>/MOTOR_COMMAND`).
const AUTH_CHANNEL: &str = "BALANCER/MOTOR_COMMAND";
/// The signing controller's source id (the command's own `source_id` matches it).
const AUTH_SOURCE_ID: i64 = 1001;
/// Role controller may command the bench robot's motors; nothing else is allowed.
const AUTH_POLICY: &str = r#"
tolerance_ms = 500

[[allow]]
roles = ["controller"]
robots = ["BALANCER"]
channels = ["MOTOR_COMMAND"]
"#;
/// Goal of the signed-channels issue: sign + verify of a 6-joint command, ns.
const AUTH_GOAL_NS: f64 = 2000.0;

/// A 6-joint torque command from the bench's controller: the 154-byte payload of
/// SECURITY.md (no inner-loop arrays).
fn auth_command(seq: i64) -> motor_command_t {
    motor_command_t {
        utime: 1_700_000_000_000_000,
        seq,
        source_id: AUTH_SOURCE_ID,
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

/// Per-batch ns per message of each operation of a signed command channel.
#[derive(Default)]
pub(super) struct AuthTimes {
    /// Encode the command + `Signer::sign_message` (MAC, envelope encode).
    pub(super) sign: Vec<f64>,
    /// `Verifier::open_from`: envelope decode, MAC, checks, command decode.
    pub(super) verify: Vec<f64>,
    /// Sign one message, verify it, next message (the two batches fused).
    sign_verify: Vec<f64>,
    /// `auth::compute_mac` over the envelope alone (what each side spends in HMAC).
    hmac: Vec<f64>,
    /// The unsigned path: `encode()` and `decode()` of the same command.
    pub(super) plain_encode: Vec<f64>,
    pub(super) plain_decode: Vec<f64>,
    payload_bytes: usize,
    envelope_bytes: usize,
    accepted: u64,
}

/// `reps` rounds of `iters`-message batches of every operation, the order rotating
/// between rounds (the load drifts over all alike), after one untimed warm-up round.
/// Keys, ring and policy as a deployment has them: a generated controller key, the
/// driver's verifier with a policy that allows role controller on the channel.
pub(super) fn time_auth(iters: usize, reps: usize) -> Result<AuthTimes> {
    use spine::auth::{compute_mac, decode_envelope, Key, KeyRing, Policy, Signer, Verifier};
    let key = Key::generate("controller", None).map_err(|e| anyhow!("generating a key: {e}"))?;
    let mut ring = KeyRing::new();
    ring.add(key.clone()).map_err(anyhow::Error::from)?;
    let policy = Policy::from_toml_str(AUTH_POLICY, "the auth bench's policy")
        .map_err(anyhow::Error::from)?;
    let mut signer =
        Signer::new(ring.clone(), "controller", AUTH_SOURCE_ID).map_err(anyhow::Error::from)?;
    let mut verifier = Verifier::new(ring, policy);
    let mut cmd = auth_command(1);
    let plain = cmd
        .encode()
        .map_err(|e| anyhow!("encoding the command: {e}"))?;
    let env_bytes = signer
        .sign_message(AUTH_CHANNEL, spine::timing::now_utime(), &cmd)
        .map_err(|e| anyhow!("signing: {e}"))?;
    let env = decode_envelope(&env_bytes).map_err(|e| anyhow!("the bench's envelope: {e}"))?;
    let mut t = AuthTimes {
        payload_bytes: plain.len(),
        envelope_bytes: env_bytes.len(),
        ..AuthTimes::default()
    };
    // the sender's stamps advance 1 µs per message and are received "at once": every
    // message lies inside the time window and above the previous seq, so all must pass
    let mut utime = spine::timing::now_utime();
    let mut frames: Vec<(i64, Vec<u8>)> = Vec::with_capacity(iters);
    let open = |v: &mut Verifier, bytes: &[u8], recv_us: i64| -> Result<()> {
        match v.open_from::<motor_command_t>(AUTH_CHANNEL, bytes, recv_us, |c| c.source_id) {
            Ok(o) => {
                black_box(o);
                Ok(())
            }
            Err(r) => bail!("the bench's own signed command was rejected: {r}"),
        }
    };
    for round in 0..=reps {
        let mut sign = f64::NAN;
        let mut verify = f64::NAN;
        let mut fused = f64::NAN;
        let mut hmac = f64::NAN;
        let mut enc = f64::NAN;
        let mut dec = f64::NAN;
        for op in rotation(round, 4) {
            match op {
                0 => {
                    frames.clear();
                    sign = try_ns_per(iters, || -> Result<()> {
                        for _ in 0..iters {
                            cmd.seq += 1;
                            utime += 1;
                            let b = signer
                                .sign_message(AUTH_CHANNEL, utime, black_box(&cmd))
                                .map_err(|e| anyhow!("signing: {e}"))?;
                            frames.push((utime, b));
                        }
                        Ok(())
                    })?;
                    verify = try_ns_per(iters, || {
                        frames.iter().try_for_each(|(recv_us, b)| {
                            open(&mut verifier, black_box(b), *recv_us)
                        })
                    })?;
                }
                1 => {
                    fused = try_ns_per(iters, || -> Result<()> {
                        for _ in 0..iters {
                            cmd.seq += 1;
                            utime += 1;
                            let b = signer
                                .sign_message(AUTH_CHANNEL, utime, black_box(&cmd))
                                .map_err(|e| anyhow!("signing: {e}"))?;
                            open(&mut verifier, black_box(&b), utime)?;
                        }
                        Ok(())
                    })?;
                }
                2 => {
                    let ((), ns) = ns_per(iters, || {
                        for _ in 0..iters {
                            black_box(compute_mac(&key, AUTH_CHANNEL, black_box(&env)));
                        }
                    });
                    hmac = ns;
                }
                _ => {
                    enc = try_ns_per(iters, || -> Result<()> {
                        for _ in 0..iters {
                            cmd.seq += 1;
                            let b = black_box(&cmd)
                                .encode()
                                .map_err(|e| anyhow!("encoding: {e}"))?;
                            black_box(b);
                        }
                        Ok(())
                    })?;
                    dec = try_ns_per(iters, || -> Result<()> {
                        for _ in 0..iters {
                            let m = motor_command_t::decode(black_box(&plain))
                                .map_err(|e| anyhow!("decoding: {e}"))?;
                            black_box(m);
                        }
                        Ok(())
                    })?;
                }
            }
        }
        // round 0 is the warm-up
        if round > 0 {
            t.sign.push(sign);
            t.verify.push(verify);
            t.sign_verify.push(fused);
            t.hmac.push(hmac);
            t.plain_encode.push(enc);
            t.plain_decode.push(dec);
        }
    }
    t.accepted = verifier.counters().accepted;
    let want = 2 * iters as u64 * (reps as u64 + 1);
    if t.accepted != want || verifier.counters().rejected_total() != 0 {
        bail!(
            "the verifier accepted {} of {want} signed commands ({} rejected)",
            t.accepted,
            verifier.counters().rejected_total()
        );
    }
    Ok(t)
}

pub(super) fn run(a: &BenchArgs) -> Result<()> {
    let t = time_auth(a.auth_iters, a.reps)?;
    let what = format!(
        "motor_command_t 6 joints ({} B, {} B signed)",
        t.payload_bytes, t.envelope_bytes
    );
    let common = |v: &mut Value| {
        v["payload_bytes"] = json!(t.payload_bytes);
        v["envelope_bytes"] = json!(t.envelope_bytes);
        v["reps"] = json!(t.sign.len());
        v["iters_per_rep"] = json!(a.auth_iters);
    };
    for (op, s, base_name, b) in [
        (
            "sign (encode + HMAC + envelope)",
            &t.sign,
            "plain encode (unsigned publish)",
            &t.plain_encode,
        ),
        (
            "verify (open_from: envelope, HMAC, checks, decode)",
            &t.verify,
            "plain decode (unsigned subscribe)",
            &t.plain_decode,
        ),
    ] {
        let mut v = json!({
            "bench": "auth",
            "case": format!("{what} {op}"),
            "unit": "ns/msg",
            "spine": r3(median(s)),
            "baseline_name": base_name,
            "baseline": r3(median(b)),
            "ratio": r3(median(s) / median(b)),
            "goal": null,
            "met": null,
            "spine_best": r3(best(s)),
            "baseline_best": r3(best(b)),
            "ratio_best": r3(best(s) / best(b)),
        });
        common(&mut v);
        emit(&v)?;
    }
    let sv = &t.sign_verify;
    let sum = sums(&t.sign, &t.verify);
    let plain = sums(&t.plain_encode, &t.plain_decode);
    let mut v = json!({
        "bench": "auth",
        "case": format!("{what} sign + verify"),
        "unit": "ns/msg",
        "spine": r3(median(sv)),
        "baseline_name": "goal",
        "baseline": AUTH_GOAL_NS,
        "ratio": r3(median(sv) / AUTH_GOAL_NS),
        "goal": format!("<= {AUTH_GOAL_NS} ns (median batch)"),
        "met": median(sv) <= AUTH_GOAL_NS,
        "spine_best": r3(best(sv)),
        "sign_plus_verify_batches": r3(median(&sum)),
        "sign_plus_verify_batches_best": r3(best(&sum)),
        "plain_encode_decode": r3(median(&plain)),
        "hmac_share": r3(2.0 * median(&t.hmac) / median(sv)),
        "signed_accepted": t.accepted,
    });
    common(&mut v);
    emit(&v)?;
    let hmac2: Vec<f64> = t.hmac.iter().map(|x| 2.0 * x).collect();
    let mut v = json!({
        "bench": "auth",
        "case": format!("{what} HMAC-SHA256 alone, both sides (2 x compute_mac)"),
        "unit": "ns/msg",
        "spine": r3(median(&hmac2)),
        "baseline_name": "sign + verify",
        "baseline": r3(median(sv)),
        "ratio": r3(median(&hmac2) / median(sv)),
        "goal": null,
        "met": null,
        "spine_best": r3(best(&hmac2)),
        "baseline_best": r3(best(sv)),
        "ratio_best": r3(best(&hmac2) / best(sv)),
    });
    common(&mut v);
    emit(&v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auth_bench_signs_and_verifies_every_message() {
        let t = time_auth(50, 2).expect("the bench's own commands verify");
        // one warm-up round plus two timed ones, each signing 2 x 50 messages
        assert_eq!(t.accepted, 300);
        assert_eq!(t.sign.len(), 2);
        assert!(t.sign_verify.iter().all(|x| x.is_finite() && *x > 0.0));
        assert_eq!(t.payload_bytes, 154);
        assert!(t.envelope_bytes > t.payload_bytes + spine::auth::MAC_LEN);
    }
}
