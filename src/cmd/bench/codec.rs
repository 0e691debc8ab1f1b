//! `spine bench codec`: encode and decode ns per message of the generated Rust types
//! (`encode_into` into a reused buffer, `decode_into` into a reused value; and, as context,
//! `encode_to_slice` into a reused slice, the C API's shape) against the C that
//! `/usr/bin/lcm-gen -c` generates, built here with bench/codec.c; the values that both
//! sides encode (which must give the same bytes), and the C build.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{anyhow, bail, Context, Result};
use serde_json::{json, Value};
use spine::msg::{joint_state_t, motor_command_t, Message};
use spine_bench_harness::{best, median, ratios, rotation, try_batches};

use super::{emit, r3, root, run_checked, BenchArgs, BuildDir};

/// bench/codec.c with the C that `/usr/bin/lcm-gen -c` generates, `cc -O2`, no liblcm.
fn build_codec(dir: &Path) -> Result<PathBuf> {
    let r = root();
    run_checked(
        Command::new("/usr/bin/lcm-gen")
            .args(["-c", "--c-cpath"])
            .arg(dir)
            .arg("--c-hpath")
            .arg(dir)
            .arg(r.join("lcmtypes/joint_state_t.lcm"))
            .arg(r.join("lcmtypes/motor_command_t.lcm")),
    )?;
    let exe = dir.join("codec");
    run_checked(
        Command::new("cc")
            .args(["-O2", "-ffunction-sections", "-Wl,--gc-sections", "-I"])
            .arg(dir)
            .arg(r.join("bench/codec.c"))
            .arg(dir.join("spine_joint_state_t.c"))
            .arg(dir.join("spine_motor_command_t.c"))
            .arg("-o")
            .arg(&exe),
    )?;
    Ok(exe)
}

/// The values of bench/codec.c's `fill_js` (keep the two in step).
fn fill_joint_state(n: usize) -> joint_state_t {
    joint_state_t {
        utime: 1_700_000_000_000_000,
        seq: 42,
        source_id: 7,
        session_id: 99,
        num_joints: n as i32,
        names: (0..n).map(|i| format!("joint{i}")).collect(),
        position: (0..n).map(|i| 0.25 * (i + 1) as f64).collect(),
        velocity: (0..n).map(|i| -0.5 * (i + 1) as f64).collect(),
        acceleration: (0..n).map(|i| 0.125 * i as f64).collect(),
        effort: (0..n).map(|i| 1.5 * (i + 1) as f64).collect(),
        status: (0..n).map(|i| (i & 1) as i32).collect(),
        applied_seq: 41,
        applied_source_id: 8,
    }
}

/// The values of bench/codec.c's `fill_mc`.
fn fill_motor_command(n: usize) -> motor_command_t {
    motor_command_t {
        utime: 1_700_000_000_000_000,
        seq: 42,
        source_id: 7,
        session_id: 99,
        state_seq: 41,
        reference: motor_command_t::REF_SAMPLE,
        setpoint_source_id: 5,
        setpoint_seq: 40,
        setpoint_t_s: 0.04,
        extrapolation_s: 0.0005,
        t_s: 0.0405,
        dt_s: 0.001,
        mode: 6,
        num_joints: n as i32,
        value: (0..n).map(|i| 2.5 * (i + 1) as f64).collect(),
        num_inner: n as i32,
        k4: (0..n).map(|i| 0.75 * (i + 1) as f64).collect(),
        qdd_ref: (0..n).map(|i| -0.25 * i as f64).collect(),
    }
}

fn fnv1a(b: &[u8]) -> u64 {
    b.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, x| {
        (h ^ u64::from(*x)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Per-repetition ns per call of each timed operation, and the encoded bytes.
struct Timings {
    /// `encode_into` a reused (cleared) `Vec`.
    enc: Vec<f64>,
    /// `encode_to_slice` into a reused buffer, like the C side's static one.
    enc_slice: Vec<f64>,
    /// `decode_into` a reused value.
    dec: Vec<f64>,
    bytes: Vec<u8>,
}

/// Times `encode_into`, `encode_to_slice` and `decode_into` (reused buffers and value); the
/// two encoders must give the same bytes.
fn time_codec<T: Message + Clone>(
    msg: &T,
    set_seq: impl Fn(&mut T, i64),
    iters: u64,
    reps: usize,
) -> Result<Timings> {
    let iters = usize::try_from(iters).context("--codec-iters is too large here")?;
    let enc_err = |e| anyhow!("encoding {}: {e}", T::TYPE_NAME);
    let mut m = msg.clone();
    let mut buf = Vec::with_capacity(m.encoded_size());
    let enc = try_batches(0, iters, reps, |k| -> Result<()> {
        set_seq(&mut m, k as i64);
        buf.clear();
        black_box(&m).encode_into(&mut buf).map_err(enc_err)?;
        black_box(&buf);
        Ok(())
    })?;
    let mut slice = vec![0u8; m.encoded_size()];
    let enc_slice = try_batches(0, iters, reps, |k| -> Result<()> {
        set_seq(&mut m, k as i64);
        let n = black_box(&m).encode_to_slice(&mut slice).map_err(enc_err)?;
        black_box((n, &slice));
        Ok(())
    })?;
    let mut bytes = Vec::new();
    msg.encode_into(&mut bytes).map_err(enc_err)?;
    let n = msg.encode_to_slice(&mut slice).map_err(enc_err)?;
    if slice[..n] != bytes[..] {
        bail!("{}: encode_to_slice and encode_into differ", T::TYPE_NAME);
    }
    let mut out = T::default();
    let dec = try_batches(0, iters, reps, |_| -> Result<()> {
        out.decode_into(black_box(&bytes))
            .map_err(|e| anyhow!("decoding {}: {e}", T::TYPE_NAME))?;
        black_box(&out);
        Ok(())
    })?;
    Ok(Timings {
        enc,
        enc_slice,
        dec,
        bytes,
    })
}

#[derive(Default)]
struct CodecCase {
    bytes: usize,
    rust_bytes: usize,
    c_fnv: Option<u64>,
    rust_fnv: Option<u64>,
    same_bytes: bool,
    spine_enc: Vec<f64>,
    spine_enc_slice: Vec<f64>,
    spine_dec: Vec<f64>,
    c_enc: Vec<f64>,
    c_dec: Vec<f64>,
}

/// One repetition of bench/codec.c for one case, added to `c`.
fn run_c_codec(exe: &Path, iters: u64, t: &str, n: usize, c: &mut CodecCase) -> Result<()> {
    let out = Command::new(exe)
        .arg(iters.to_string())
        .arg("1")
        .arg(t)
        .arg(n.to_string())
        .output()
        .context("running the C codec benchmark")?;
    if !out.status.success() {
        bail!(
            "the C codec benchmark failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().next().unwrap_or("");
    let v: Value = serde_json::from_str(line)
        .with_context(|| format!("reading the C benchmark's line {line:?}"))?;
    let nums = |k: &str| -> Vec<f64> {
        v[k].as_array()
            .map(|a| a.iter().filter_map(Value::as_f64).collect())
            .unwrap_or_default()
    };
    c.c_enc.extend(nums("encode_ns"));
    c.c_dec.extend(nums("decode_ns"));
    c.bytes = v["bytes"].as_u64().unwrap_or(0) as usize;
    c.c_fnv = v["fnv"]
        .as_str()
        .and_then(|h| u64::from_str_radix(h, 16).ok());
    Ok(())
}

pub(super) fn run(a: &BenchArgs) -> Result<()> {
    let dir = BuildDir::new()?;
    let exe = build_codec(&dir.0)?;
    const JOINTS: [usize; 3] = [3, 6, 32];
    let names = ["joint_state_t", "motor_command_t"];
    let mut cases: Vec<((&str, usize), CodecCase)> = Vec::new();
    for n in JOINTS {
        for t in names {
            cases.push(((t, n), CodecCase::default()));
        }
    }
    // One repetition of each implementation per round, case by case, the order
    // alternating between rounds: the machine's load drifts over both alike, and each
    // round gives a same-moment ratio.
    for round in 0..a.reps {
        for ((t, n), c) in cases.iter_mut() {
            for side in rotation(round, 2) {
                if side == 0 {
                    run_c_codec(&exe, a.codec_iters, t, *n, c)?;
                } else {
                    let tm = if *t == "joint_state_t" {
                        time_codec(&fill_joint_state(*n), |m, k| m.seq = k, a.codec_iters, 1)?
                    } else {
                        time_codec(&fill_motor_command(*n), |m, k| m.seq = k, a.codec_iters, 1)?
                    };
                    c.rust_fnv = Some(fnv1a(&tm.bytes));
                    c.rust_bytes = tm.bytes.len();
                    c.spine_enc.extend(tm.enc);
                    c.spine_enc_slice.extend(tm.enc_slice);
                    c.spine_dec.extend(tm.dec);
                }
            }
        }
    }
    for (_, c) in cases.iter_mut() {
        // the Rust and C encoders must produce the same bytes for the same values
        c.same_bytes = c.bytes == c.rust_bytes && c.c_fnv.is_some() && c.c_fnv == c.rust_fnv;
    }
    for ((t, n), c) in &cases {
        // the goal is on encode_to_slice, the C API's shape (the caller's kept buffer, no
        // zero fill), which the control loops publish through; encode_into a cleared Vec
        // also pays safe Rust's zero fill of the grown length and is context
        for (op, s, b, goal) in [
            ("encode_into", &c.spine_enc, &c.c_enc, false),
            ("encode_to_slice", &c.spine_enc_slice, &c.c_enc, true),
            ("decode", &c.spine_dec, &c.c_dec, true),
        ] {
            let ratio = median(s) / median(b);
            let paired = ratios(s, b);
            emit(&json!({
                "bench": "codec",
                "case": format!("{t} {n} joints {op}"),
                "unit": "ns/msg",
                "spine": r3(median(s)),
                "baseline_name": "lcm-gen -c, cc -O2",
                "baseline": r3(median(b)),
                "ratio": r3(ratio),
                "goal": goal.then_some("ratio <= 1.0"),
                "met": goal.then_some(ratio <= 1.0),
                "spine_best": r3(best(s)),
                "baseline_best": r3(best(b)),
                "ratio_best": r3(best(s) / best(b)),
                "ratio_paired_median": r3(median(&paired)),
                "bytes": c.bytes,
                "same_bytes": c.same_bytes,
                "reps": s.len(),
                "iters_per_rep": a.codec_iters,
            }))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_matches_the_reference_vectors() {
        assert_eq!(fnv1a(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(b"a"), 0xaf63_dc4c_8601_ec8c);
    }

    #[test]
    fn codec_values_are_the_c_drivers() {
        // the first bytes after the fingerprint: utime, seq as in bench/codec.c
        let mut b = Vec::new();
        fill_motor_command(3).encode_into(&mut b).expect("encodes");
        assert_eq!(&b[8..16], &1_700_000_000_000_000i64.to_be_bytes());
        assert_eq!(&b[16..24], &42i64.to_be_bytes());
        assert_eq!(b.len(), fill_motor_command(3).encoded_size());
    }
}
