//! Fuzz target for the datagram guard: for any datagram, the kernel filter (run by
//! spine-wire's cBPF interpreter, behind an 8-byte UDP header) keeps it exactly when
//! `spine_wire::classify` calls it well formed, and its complement keeps exactly the rest.
#![no_main]

use libfuzzer_sys::fuzz_target;
use spine_wire::bpf::run;
use spine_wire::filter::{program, Verdicts};

fuzz_target!(|data: &[u8]| {
    let guard = program(Verdicts::GUARD).expect("guard assembles");
    let count = program(Verdicts::COUNT_REJECTS).expect("complement assembles");
    let mut pkt = vec![0u8; 8];
    pkt.extend_from_slice(data);
    let ok = spine_wire::classify(data).is_ok();
    assert_eq!(run(&guard, &pkt) == u32::MAX, ok);
    assert_eq!(run(&count, &pkt) == u32::MAX, !ok);
});
