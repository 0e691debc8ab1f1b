//! The guard: a classic BPF socket filter that accepts exactly the datagrams
//! [`crate::udpm::classify`] calls well formed, so that liblcm's parser never sees any
//! other. A socket filter on a UDP socket sees the 8-byte UDP header first, then the
//! payload; `len` is both together.
//!
//! Every load is preceded by a length check, so the program never relies on the kernel
//! ending it on an out-of-bounds load. That makes its complement (the same program with
//! the verdicts swapped, [`Verdicts::COUNT_REJECTS`]) exact too: a second socket with it
//! receives every datagram the guard drops, so that spine can count them by reason.

use crate::bpf::{Asm, AsmError, Insn, Target};
use crate::bpf::{ABS, ALU, B, H, IMM, JEQ, JGE, JGT, JMP, K, LD, LDX, LEN, MEM, MISC, MUL};
use crate::bpf::{RET, ST, SUB, TAX, W, X};
use crate::udpm::{
    LONG_HEADER_LEN, MAGIC_LONG, MAGIC_SHORT, MAX_CHANNEL_LEN, MAX_FRAGMENT_DATA, MAX_MESSAGE_SIZE,
    SHORT_HEADER_LEN,
};

/// Bytes of the UDP header in front of the payload, as a socket filter sees a datagram.
pub const UDP_HEADER_LEN: u32 = 8;

/// What the program returns for a well-formed and for any other datagram.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Verdicts {
    pub well_formed: u32,
    pub malformed: u32,
}

impl Verdicts {
    /// The guard on liblcm's socket: keep well-formed datagrams whole, drop the rest.
    pub const GUARD: Verdicts = Verdicts {
        well_formed: u32::MAX,
        malformed: 0,
    };
    /// Its complement, for the counting socket: keep only what the guard drops.
    pub const COUNT_REJECTS: Verdicts = Verdicts {
        well_formed: 0,
        malformed: u32::MAX,
    };
}

/// The filter program with the given verdicts.
pub fn program(v: Verdicts) -> Result<Vec<Insn>, AsmError> {
    const P: u32 = UDP_HEADER_LEN;
    const SH: u32 = SHORT_HEADER_LEN as u32;
    const LH: u32 = LONG_HEADER_LEN as u32;
    // scratch words
    const SIZE: u32 = 0;
    const OFFSET: u32 = 1;
    const COUNT: u32 = 2;
    const DATA: u32 = 3;
    let mut a = Asm::new();
    // `cond` true: go on; false: return `malformed`
    let require = |a: &mut Asm, code: u16, k: u32, when: bool| {
        if when {
            a.jump(code, k, Target::Skip(1), Target::Next);
        } else {
            a.jump(code, k, Target::Next, Target::Skip(1));
        }
        a.op(RET | K, v.malformed);
    };
    a.op(LD | W | LEN, 0);
    require(&mut a, JMP | JGE | K, P + SH, true);
    a.op(LD | W | ABS, P);
    a.jump(JMP | JEQ | K, MAGIC_SHORT, Target::Next, Target::Skip(1));
    a.ja("short");
    require(&mut a, JMP | JEQ | K, MAGIC_LONG, true);
    // LC03
    a.op(LD | W | LEN, 0);
    require(&mut a, JMP | JGE | K, P + LH, true);
    a.op(LD | W | ABS, P + 8); // msg_size
    require(&mut a, JMP | JGT | K, MAX_MESSAGE_SIZE, false);
    a.op(ST, SIZE).op(MISC | TAX, 0);
    a.op(LD | W | ABS, P + 12); // fragment_offset
    require(&mut a, JMP | JGT | X, 0, false);
    a.op(ST, OFFSET);
    a.op(LD | H | ABS, P + 18); // fragments_in_msg
    require(&mut a, JMP | JEQ | K, 0, false);
    a.op(ST, COUNT);
    a.op(ALU | MUL | K, MAX_FRAGMENT_DATA);
    require(&mut a, JMP | JGE | X, 0, true); // count * max data >= size
    a.op(LDX | W | MEM, COUNT);
    a.op(LD | H | ABS, P + 16); // fragment_no
    require(&mut a, JMP | JGE | X, 0, false);
    a.jump(JMP | JEQ | K, 0, Target::Label("first"), Target::Next);
    a.op(LD | W | LEN, 0).op(ALU | SUB | K, P + LH).ja("check");
    // fragment 0: the channel comes first; on its NUL, A = the channel's length
    a.label("first");
    nul_scan(&mut a, P + LH, v.malformed, 2, |a, i| {
        a.op(LD | IMM, i).ja("found");
    });
    a.label("found");
    a.op(MISC | TAX, 0); // X = channel length
    a.op(LD | W | LEN, 0)
        .op(ALU | SUB | K, P + LH + 1)
        .op(ALU | SUB | X, 0);
    // A = the fragment's data length; it must fit between offset and size
    a.label("check");
    a.op(ST, DATA);
    a.op(LDX | W | MEM, OFFSET)
        .op(LD | W | MEM, SIZE)
        .op(ALU | SUB | X, 0);
    a.op(MISC | TAX, 0).op(LD | W | MEM, DATA);
    require(&mut a, JMP | JGT | X, 0, false);
    a.op(RET | K, v.well_formed);
    a.label("short");
    // LC02: well formed once its channel's NUL is found
    nul_scan(&mut a, P + SH, v.malformed, 1, |a, _| {
        a.op(RET | K, v.well_formed);
    });
    a.finish()
}

/// Looks for a NUL among the channel's first 64 bytes from packet offset `start`, inside
/// the packet: returns `malformed` without one, and runs `on_nul(i)` (exactly `len`
/// instructions) where byte `i` is the NUL.
fn nul_scan(a: &mut Asm, start: u32, malformed: u32, len: u8, on_nul: impl Fn(&mut Asm, u32)) {
    a.op(LDX | W | LEN, 0);
    for i in 0..=MAX_CHANNEL_LEN as u32 {
        let at = start + i;
        a.op(LD | IMM, at);
        a.jump(JMP | JGE | X, 0, Target::Next, Target::Skip(1));
        a.op(RET | K, malformed);
        a.op(LD | B | ABS, at);
        a.jump(JMP | JEQ | K, 0, Target::Next, Target::Skip(len));
        let before = a.len();
        on_nul(a, i);
        debug_assert_eq!(a.len() - before, usize::from(len), "on_nul's length");
    }
    a.op(RET | K, malformed);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bpf::run;
    use crate::gen::Grammar;
    use crate::udpm::{classify, fragment_datagram, short_datagram};
    use proptest::prelude::*;
    use rand::SeedableRng;

    fn with_udp_header(payload: &[u8]) -> Vec<u8> {
        let mut p = vec![0u8; UDP_HEADER_LEN as usize];
        let len = u16::try_from(payload.len() + 8).unwrap_or(u16::MAX);
        p[4..6].copy_from_slice(&len.to_be_bytes());
        p.extend_from_slice(payload);
        p
    }

    fn agrees(payload: &[u8], guard: &[Insn], count: &[Insn]) -> Result<(), String> {
        let pkt = with_udp_header(payload);
        let ok = classify(payload).is_ok();
        let g = run(guard, &pkt);
        let c = run(count, &pkt);
        let want_g = if ok { u32::MAX } else { 0 };
        if g != want_g || c != (u32::MAX - want_g) {
            return Err(format!(
                "classify {:?}, guard {g:#x}, count {c:#x} on {} bytes {:02x?}",
                classify(payload).err(),
                payload.len(),
                &payload[..payload.len().min(40)]
            ));
        }
        Ok(())
    }

    fn programs() -> (Vec<Insn>, Vec<Insn>) {
        (
            program(Verdicts::GUARD).expect("guard assembles"),
            program(Verdicts::COUNT_REJECTS).expect("complement assembles"),
        )
    }

    #[test]
    fn fits_the_kernel() {
        let (g, c) = programs();
        assert!(
            g.len() < crate::bpf::MAXINSNS && c.len() == g.len(),
            "{}",
            g.len()
        );
    }

    #[test]
    fn agrees_with_classify_on_edges() {
        let (g, c) = programs();
        let mut cases: Vec<Vec<u8>> = vec![vec![], b"LC0".to_vec(), b"LC02\0\0\0\0".to_vec()];
        for n in 0..=70 {
            let ch = "c".repeat(n);
            cases.push(short_datagram(1, &ch, b"payload"));
            let mut unterminated = short_datagram(1, &ch, b"");
            unterminated.pop();
            cases.push(unterminated);
            let mut body = ch.clone().into_bytes();
            body.push(0);
            body.extend_from_slice(&[7; 30]);
            cases.push(fragment_datagram(1, 100_000, 0, 0, 2, &body));
            cases.push(fragment_datagram(1, 100_000, 0, 0, 2, ch.as_bytes()));
        }
        for (size, off, len) in [
            (100u32, 0u32, 100usize),
            (100, 0, 101),
            (100, 100, 0),
            (100, 101, 0),
            (100, 0xFFFF_FFF0, 64),
            (MAX_MESSAGE_SIZE, MAX_MESSAGE_SIZE - 5, 5),
            (MAX_MESSAGE_SIZE + 1, 0, 5),
            (u32::MAX, 0, 5),
        ] {
            for (no, count) in [(1u16, 2u16), (0, 0), (5, 5), (1, 1), (65534, 65535)] {
                cases.push(fragment_datagram(3, size, off, no, count, &vec![1; len]));
            }
        }
        for d in &cases {
            agrees(d, &g, &c).unwrap_or_else(|e| panic!("{e}"));
        }
    }

    #[test]
    fn agrees_with_classify_on_the_hostile_grammar() {
        let (g, c) = programs();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(14);
        let grammar = Grammar::new(&["BALANCER/MOTOR_COMMAND", "BALANCER/JOINT_STATE"]);
        let mut bad = 0;
        for _ in 0..4000 {
            for d in grammar.burst(&mut rng) {
                bad += usize::from(classify(&d).is_err());
                agrees(&d, &g, &c).unwrap_or_else(|e| panic!("{e}"));
            }
        }
        assert!(bad > 1000, "the grammar makes malformed datagrams ({bad})");
    }

    proptest! {
        #[test]
        fn agrees_with_classify_on_random_bytes(
            magic in prop_oneof![Just(MAGIC_SHORT), Just(MAGIC_LONG), any::<u32>()],
            rest in proptest::collection::vec(any::<u8>(), 0..200),
            zeros in proptest::collection::vec(0usize..200, 0..3),
        ) {
            let (g, c) = programs();
            let mut d = magic.to_be_bytes().to_vec();
            d.extend_from_slice(&rest);
            for z in zeros {
                if let Some(b) = d.get_mut(z) {
                    *b = 0;
                }
            }
            prop_assert!(agrees(&d, &g, &c).is_ok(), "{:?}", agrees(&d, &g, &c));
        }
    }
}
