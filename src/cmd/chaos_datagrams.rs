//! `spine chaos datagrams`: a datagram-level fuzzer of a running stack. It sends raw
//! UDP datagrams to the LCM group from spine-wire's hostile grammar (every header field
//! at its boundaries, channels of 0–300 bytes with and without NUL, damaged fragment
//! trains, stale-buffer set-ups, random bytes), or the two crashes of liblcm 1.3.1 that
//! the datagram guard closes. Always with multicast TTL 0: nothing leaves the host (or
//! the test's network namespace).

use std::net::{Ipv4Addr, SocketAddrV4, UdpSocket};
use std::time::{Duration, Instant};

use anyhow::Context;
use rand::{Rng, SeedableRng};
use spine::cli_values::{Real, Whole, EVERY_N};
use spine::node::{shutdown_flag, stopping, CommonOptions};
use spine_wire::gen::Grammar;
use spine_wire::udpm::{fragment_datagram, short_datagram};

use super::roles::CommonArgs;

/// Bursts per second that `--rate-hz` allows.
const RATE_HZ: Real = Real::above(0.0, 1e6, "Hz");

/// What to send.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Attack {
    /// The hostile grammar (spine_wire::gen), aimed at the robot's channels.
    Grammar,
    /// liblcm 1.3.1's missing-NUL bug: a datagram with a huge array length, then one
    /// whose channel runs to its end (stale bytes supply the rest).
    UnterminatedChannel,
    /// lcm-proj/lcm#628: fragment 0 of a 3-fragment message, then fragment 1 at offset
    /// 0xFFFF_FFF0, whose bounds check wraps in liblcm.
    FragmentOffset,
}

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples (inside a test namespace):\n  \
    spine chaos datagrams --robot balancer --duration-s 60 --seed 7\n  \
    spine chaos datagrams --robot balancer --attack unterminated-channel --count 20\n  \
    spine chaos datagrams --robot arm3 --attack fragment-offset --count 50 --channel ARM3/MOTOR_COMMAND")]
pub(crate) struct DatagramsArgs {
    /// Robot whose channels to aim at (<PREFIX>/JOINT_STATE, /MOTOR_COMMAND, …).
    #[arg(long)]
    pub(crate) robot: String,
    /// What to send.
    #[arg(long, value_enum, default_value = "grammar")]
    pub(crate) attack: Attack,
    /// Channel for the two reproductions (default <PREFIX>/MOTOR_COMMAND).
    #[arg(long, value_name = "NAME")]
    pub(crate) channel: Option<String>,
    /// Bursts to send (a burst is one to a few dozen datagrams); default: until
    /// --duration-s or SIGINT.
    #[arg(long, value_name = "N", value_parser = EVERY_N.parser())]
    pub(crate) count: Option<u64>,
    /// Bursts per second.
    #[arg(
        long,
        default_value_t = 2000.0,
        value_name = "HZ",
        value_parser = RATE_HZ.parser()
    )]
    pub(crate) rate_hz: f64,
    /// Seed of the grammar's generator.
    #[arg(
        long,
        default_value_t = 1,
        value_name = "N",
        value_parser = Whole::<u64>::new(0, u64::MAX, "").parser()
    )]
    pub(crate) seed: u64,
    #[command(flatten)]
    pub(crate) common: CommonArgs,
}

/// The robot's channels, the deputies' and a few others, as targets.
fn targets(a: &DatagramsArgs) -> Vec<String> {
    let common = CommonOptions::from(&a.common);
    let ch = common.channels(&a.robot);
    let mut v = vec![
        ch.joint_state(),
        ch.motor_command(),
        ch.setpoint(),
        ch.encoder(),
        ch.estop(),
        ch.status("driver"),
        ch.status("controller"),
        "SPINE/DEPUTY/ORDERS".to_owned(),
        "SPINE/DEPUTY/INFO".to_owned(),
    ];
    v.dedup();
    v
}

fn burst(a: &DatagramsArgs, grammar: &Grammar, rng: &mut impl Rng, k: u64) -> Vec<Vec<u8>> {
    let channel = a.channel.clone().unwrap_or_else(|| {
        CommonOptions::from(&a.common)
            .channels(&a.robot)
            .motor_command()
    });
    let seq = u32::try_from(k % u64::from(u32::MAX)).unwrap_or(0);
    match a.attack {
        Attack::Grammar => grammar.burst(rng),
        Attack::UnterminatedChannel => {
            // a motor_command_t fingerprint, zeros, then an array length of 50 000 000
            let mut long = vec![0xd6, 0x3b, 0x3f, 0x7d, 0xc6, 0xc9, 0xfc, 0x05];
            long.extend_from_slice(&[0; 41]);
            long.extend_from_slice(&50_000_000i32.to_be_bytes());
            let first = short_datagram(2 * seq, &channel, &long);
            let mut second = short_datagram(2 * seq + 1, &channel, &[]);
            second.pop(); // no NUL: the channel runs to the end of the datagram
            vec![first, second]
        }
        Attack::FragmentOffset => {
            let mut body0 = channel.into_bytes();
            body0.push(0);
            body0.extend_from_slice(&[0; 1000]);
            vec![
                fragment_datagram(1000 + seq, 100_000, 0, 0, 3, &body0),
                fragment_datagram(1000 + seq, 100_000, 0xFFFF_FFF0, 1, 3, &[0x41; 64]),
            ]
        }
    }
}

pub(crate) fn run(a: &DatagramsArgs) -> anyhow::Result<()> {
    // also for arguments built in code rather than parsed
    RATE_HZ
        .check(a.rate_hz)
        .map_err(|e| anyhow::anyhow!("--rate-hz {e}"))?;
    let (group, port) = spine::lcm::guard::udpm_endpoint(a.common.lcm_url.as_deref())
        .map_err(anyhow::Error::msg)?
        .context("spine chaos datagrams needs a udpm:// LCM URL")?;
    if !group.is_multicast() {
        anyhow::bail!("{group} is not a multicast group");
    }
    // several source ports, so that fragment trains from "different senders" interleave
    let socks = (0..4)
        .map(|_| {
            let s = UdpSocket::bind(SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, 0))?;
            s.set_multicast_ttl_v4(0)?; // never leaves the host
            s.set_multicast_loop_v4(true)?;
            Ok(s)
        })
        .collect::<std::io::Result<Vec<_>>>()
        .context("opening the sending sockets")?;
    let dest = SocketAddrV4::new(group, port);
    let grammar = Grammar::new(&targets(a).iter().map(String::as_str).collect::<Vec<_>>());
    let mut rng = rand::rngs::StdRng::seed_from_u64(a.seed);
    let stop = shutdown_flag()?;
    let deadline = a.common.duration_s.map(Duration::from_secs_f64);
    let period = Duration::from_secs_f64(1.0 / a.rate_hz);
    let started = Instant::now();
    let (mut bursts, mut sent, mut malformed, mut send_errors) = (0u64, 0u64, 0u64, 0u64);
    let mut next = started;
    while !stopping(&stop)
        && deadline.is_none_or(|d| started.elapsed() < d)
        && a.count.is_none_or(|n| bursts < n)
    {
        let sock = &socks[(bursts % socks.len() as u64) as usize];
        for d in burst(a, &grammar, &mut rng, bursts) {
            malformed += u64::from(spine_wire::classify(&d).is_err());
            match sock.send_to(&d, dest) {
                Ok(_) => sent += 1,
                Err(_) => send_errors += 1,
            }
        }
        bursts += 1;
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else if now - next > Duration::from_millis(100) {
            next = now; // fell behind: do not burst to catch up
        }
    }
    eprintln!(
        "spine chaos datagrams: {bursts} bursts, {sent} datagrams sent to {dest} ({malformed} malformed by spine-wire's rules, {send_errors} send errors) in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
