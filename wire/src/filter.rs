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
use crate::bpf::{ABS, ALU, AND, B, IMM, JEQ, JGE, JGT, JMP, JSET, K, LD, LDX, LEN, MEM, MISC};
use crate::bpf::{MUL, RET, RSH, ST, SUB, TAX, W, X};
use crate::udpm::{
    LONG_HEADER_LEN, MAGIC_LONG, MAGIC_SHORT, MAX_CHANNEL_LEN, MAX_FRAGMENT_DATA, MAX_MESSAGE_SIZE,
    SHORT_HEADER_LEN,
};

/// Bytes of the UDP header in front of the payload, as a socket filter sees a datagram.
pub const UDP_HEADER_LEN: u32 = 8;

/// What the program returns for a well-formed and for any other datagram.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Verdicts {
    /// Returned for a well-formed datagram: bytes to keep (`u32::MAX`: all), 0 to drop.
    pub well_formed: u32,
    /// Returned for any other datagram, likewise.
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
///
/// On a large datagram the payload lives in page fragments, not in the skb's linear
/// head, and the kernel then serves each load by a call (`skb_header_pointer`, then
/// `skb_copy_bits`) that costs far more than the rest of the program. So the program
/// loads as little as it can: each header word once (fragment number and count as one
/// word), and the channel four bytes at a time.
pub fn program(v: Verdicts) -> Result<Vec<Insn>, AsmError> {
    const P: u32 = UDP_HEADER_LEN;
    const SH: u32 = SHORT_HEADER_LEN as u32;
    const LH: u32 = LONG_HEADER_LEN as u32;
    // scratch words
    const SIZE: u32 = 0;
    const OFFSET: u32 = 1;
    const COUNT: u32 = 2;
    const DATA: u32 = 3;
    const NUMBER_COUNT: u32 = 4;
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
    a.op(LD | W | ABS, P + 16); // fragment_no << 16 | fragments_in_msg
    a.op(ST, NUMBER_COUNT);
    // fragments_in_msg (a count of 0 needs no test: no fragment number is below it)
    a.op(ALU | AND | K, 0xFFFF);
    a.op(ST, COUNT);
    a.op(ALU | MUL | K, MAX_FRAGMENT_DATA);
    require(&mut a, JMP | JGE | X, 0, true); // count * max data >= size
    a.op(LDX | W | MEM, COUNT);
    a.op(LD | W | MEM, NUMBER_COUNT).op(ALU | RSH | K, 16); // fragment_no
    require(&mut a, JMP | JGE | X, 0, false);
    a.jump(JMP | JEQ | K, 0, Target::Label("first"), Target::Next);
    a.op(LD | W | LEN, 0).op(ALU | SUB | K, P + LH).ja("check");
    // fragment 0: the channel comes first; on its NUL, A = the channel's length
    a.label("first");
    nul_scan(
        &mut a,
        "fragment 0 channel",
        P + LH,
        v.malformed,
        2,
        |a, i| {
            a.op(LD | IMM, i).ja("found");
        },
    );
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
    nul_scan(&mut a, "LC02 channel", P + SH, v.malformed, 1, |a, _| {
        a.op(RET | K, v.well_formed);
    });
    a.finish()
}

/// The mask of byte `j` (0 = first in the packet) of a word that `LD | W` loaded: loads
/// are big-endian.
const fn byte_mask(j: u32) -> u32 {
    0xFF00_0000 >> (8 * j)
}

/// Looks for a NUL among the channel's first 64 bytes from packet offset `start`, inside
/// the packet: returns `malformed` without one, and runs `on_nul(i)` (exactly `len`
/// instructions) where byte `i` is the first NUL. Clobbers A and X. `name` tells this
/// scan's labels from another's.
///
/// The channel is read a word at a time while a whole word is left in the packet, and
/// each of the word's bytes is tested in order with `JSET` (exact, and first NUL first,
/// where the `haszero` bit trick flags bytes before a zero byte too). Where less than a
/// word is left, the last one to three bytes are read one at a time, each behind its own
/// length check, so no load ever runs past the packet.
fn nul_scan(
    a: &mut Asm,
    name: &'static str,
    start: u32,
    malformed: u32,
    len: u8,
    on_nul: impl Fn(&mut Asm, u32),
) {
    const WORDS: u32 = (MAX_CHANNEL_LEN as u32 + 1) / 4;
    const _: () = assert!(WORDS * 4 == MAX_CHANNEL_LEN as u32 + 1);
    // this scan's labels (family `name`): word `w`, its tail and its "unterminated"
    // return, and the NUL at byte `i`
    let word = |w: u32| w;
    let tail = |w: u32| 0x1_0000 | w;
    let unterminated = |w: u32| 0x2_0000 | w;
    let nul = |i: u32| 0x3_0000 | i;
    let to = |n: u32| Target::Nth(name, n);
    a.op(LDX | W | LEN, 0); // X = packet length throughout
    for w in 0..WORDS {
        let at = start + 4 * w;
        a.label_nth(name, word(w));
        // a whole word left in the packet?
        a.op(LD | IMM, at + 4);
        a.jump(JMP | JGT | X, 0, to(tail(w)), Target::Next);
        a.op(LD | W | ABS, at);
        for j in 0..4 {
            let nonzero = if j < 3 { Target::Next } else { to(word(w + 1)) };
            a.jump(JMP | JSET | K, byte_mask(j), nonzero, to(nul(4 * w + j)));
        }
        // the packet ends inside this word: its last bytes one at a time
        a.label_nth(name, tail(w));
        for j in 0..3 {
            a.op(LD | IMM, at + j + 1);
            a.jump(JMP | JGT | X, 0, to(unterminated(w)), Target::Next);
            a.op(LD | B | ABS, at + j);
            a.jump(JMP | JEQ | K, 0, to(nul(4 * w + j)), Target::Next);
        }
        a.label_nth(name, unterminated(w));
        a.op(RET | K, malformed);
        for j in 0..4 {
            a.label_nth(name, nul(4 * w + j));
            let before = a.len();
            on_nul(a, 4 * w + j);
            debug_assert_eq!(a.len() - before, usize::from(len), "on_nul's length");
        }
    }
    a.label_nth(name, word(WORDS));
    a.op(RET | K, malformed); // 64 bytes without a NUL: too long
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bpf::{run, trace};
    use crate::gen::Grammar;
    use crate::udpm::{classify, fragment_datagram, short_datagram};
    use proptest::prelude::*;
    use rand::seq::SliceRandom;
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

    fn edge_cases() -> Vec<Vec<u8>> {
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
        // LC03 headers cut short, with fields that pass the checks
        let whole = fragment_datagram(3, 100, 0, 1, 2, &[]);
        for n in 12..LONG_HEADER_LEN {
            cases.push(whole[..n].to_vec());
        }
        // the fragment count against the message size, at the limit and one over
        for count in [1u16, 2, 4097, 65535] {
            let most = u32::from(count) * MAX_FRAGMENT_DATA;
            for size in [most, most + 1] {
                cases.push(fragment_datagram(3, size, 0, 1, count, &[1; 10]));
                cases.push(fragment_datagram(3, size, 0, 0, count, b"C\0data"));
            }
        }
        cases
    }

    #[test]
    fn agrees_with_classify_on_edges() {
        let (g, c) = programs();
        for d in &edge_cases() {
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

    /// Datagrams whose channel's first NUL is at every position 0..=65 of the scan (so at
    /// every byte of every word), after channel bytes that look like zero to a wrong mask
    /// (0x01, 0x80, 0xFE, 0xFF), and with the datagram ending 0..=5 bytes after the NUL
    /// (inside the NUL's word or the next), the bytes after it NUL or not; and channels
    /// without NUL that end at every position. LC03 fragment 0 carries the same channels,
    /// with a message size that the data fits exactly, and one byte less, so that a NUL
    /// taken one byte early or late changes the verdict.
    fn scan_cases() -> Vec<Vec<u8>> {
        let mut cases = Vec::new();
        for n in 0..=(MAX_CHANNEL_LEN + 2) {
            for fill in [b'c', 0x01, 0x80, 0xFE, 0xFF] {
                let channel = vec![fill; n];
                let mut unterminated = short_datagram(1, "", b"");
                unterminated.pop();
                unterminated.extend_from_slice(&channel);
                cases.push(unterminated);
                cases.push(fragment_datagram(1, 100, 0, 0, 2, &channel));
                for after in [0xFF, 0x00, 0x01] {
                    for k in 0..=5 {
                        let mut body = channel.clone();
                        body.push(0);
                        body.extend(std::iter::repeat_n(after, k));
                        let mut lc02 = MAGIC_SHORT.to_be_bytes().to_vec();
                        lc02.extend_from_slice(&7u32.to_be_bytes());
                        lc02.extend_from_slice(&body);
                        cases.push(lc02);
                        let k = k as u32;
                        for size in [k, k.wrapping_sub(1), k + 1] {
                            if size <= MAX_MESSAGE_SIZE {
                                cases.push(fragment_datagram(1, size, 0, 0, 2, &body));
                            }
                        }
                    }
                }
            }
        }
        cases
    }

    #[test]
    fn agrees_with_classify_on_nul_positions_and_datagram_ends() {
        let (g, c) = programs();
        let cases = scan_cases();
        let ok = cases.iter().filter(|d| classify(d).is_ok()).count();
        assert!(
            ok > 1000 && cases.len() - ok > 1000,
            "{ok} of {}",
            cases.len()
        );
        for d in &cases {
            agrees(d, &g, &c).unwrap_or_else(|e| panic!("{e}"));
        }
    }

    /// The channel is read a word at a time: the bench's datagram (a 16-byte channel) costs
    /// the magic and five words, a 63-byte channel the magic and sixteen; a fragment that
    /// is not the first one, its four header words.
    #[test]
    fn loads_a_word_at_a_time() {
        let loads = |d: &[u8]| {
            let t = trace(&programs().0, &with_udp_header(d));
            (t.verdict, t.loads)
        };
        let bench = short_datagram(1, "BENCH/GUARD_COST", &[0xA5; 65_000]);
        assert_eq!(loads(&bench), (u32::MAX, 1 + 5));
        let long = short_datagram(1, &"c".repeat(MAX_CHANNEL_LEN), &[1; 100]);
        assert_eq!(loads(&long), (u32::MAX, 1 + 16));
        let frag = fragment_datagram(1, 200_000, 65_000, 1, 4, &[1; 65_000]);
        assert_eq!(loads(&frag), (u32::MAX, 4));
        let first = fragment_datagram(1, 200_000, 0, 0, 4, b"BENCH/GUARD_COST\0data");
        assert_eq!(loads(&first), (u32::MAX, 4 + 5));
        // near the end, bytes one at a time: "ab" NUL ends the datagram
        let tail = short_datagram(1, "ab", b"");
        assert_eq!(loads(&tail), (u32::MAX, 1 + 3));
    }

    /// Every single-instruction mutant of both programs (an operand one more or one less
    /// where the operand is used, a conditional jump's branches swapped) disagrees with
    /// `classify` on some datagram of the edge, scan and grammar cases: no instruction is
    /// there for nothing, and none could be wrong unnoticed. Exceptions: the jumps whose
    /// mutants are equivalent, listed in `equivalent` with the reason.
    #[test]
    fn every_mutant_is_caught() {
        let mut cases = scan_cases();
        cases.extend(edge_cases());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(628);
        let grammar = Grammar::new(&["BALANCER/MOTOR_COMMAND", "BALANCER/JOINT_STATE"]);
        for _ in 0..300 {
            cases.extend(grammar.burst(&mut rng));
        }
        // mixed, so that a mutant meets a datagram that catches it early
        cases.shuffle(&mut rng);
        let packets: Vec<(Vec<u8>, bool)> = cases
            .iter()
            .map(|d| (with_udp_header(d), classify(d).is_ok()))
            .collect();
        let mut survivors = Vec::new();
        for v in [Verdicts::GUARD, Verdicts::COUNT_REJECTS] {
            let prog = program(v).expect("assembles");
            for (at, i) in prog.iter().enumerate() {
                for m in mutants(i) {
                    let mut p = prog.clone();
                    p[at] = m;
                    // caught: a wrong verdict, or one that relies on the kernel ending
                    // the program on an out-of-bounds load
                    let caught = packets.iter().any(|(pkt, ok)| {
                        let want = if *ok { v.well_formed } else { v.malformed };
                        let t = trace(&p, pkt);
                        t.verdict != want || t.out_of_bounds
                    });
                    if !caught && !equivalent(&prog, at, &m) {
                        survivors.push(format!("{v:?} #{at}: {i:?} -> {m:?}"));
                    }
                }
            }
        }
        assert!(
            survivors.is_empty(),
            "{} mutants survive:\n{}",
            survivors.len(),
            survivors.join("\n")
        );
    }

    fn mutants(i: &Insn) -> Vec<Insn> {
        use crate::bpf::{A, IMM, JA, LDX, MEM, RET, ST};
        let class = i.code & 0x07;
        let mode = i.code & 0xe0;
        let k_used = match class {
            LD | LDX => mode == IMM || mode == ABS || mode == MEM,
            ST | 0x03 => true,
            ALU | JMP => i.code & X == 0 || i.code & 0xf0 == JA,
            RET => i.code & 0x18 != A,
            _ => false, // TAX, TXA
        };
        let mut out = Vec::new();
        if k_used {
            for k in [i.k.wrapping_add(1), i.k.wrapping_sub(1)] {
                out.push(Insn { k, ..*i });
            }
        }
        if class == JMP && i.code & 0xf0 != JA && i.jt != i.jf {
            out.push(Insn {
                jt: i.jf,
                jf: i.jt,
                ..*i
            });
        }
        out
    }

    /// The mutants that cannot change a verdict: the first length check's bound one more
    /// or one less. Datagrams of 4 to 8 bytes are malformed whatever their magic (LC02
    /// needs 9 bytes with its NUL, LC03 20), and later checks reject them, so any bound
    /// from 4 to 9 bytes (which keeps the magic's load inside the packet) is the same
    /// program.
    fn equivalent(prog: &[Insn], at: usize, m: &Insn) -> bool {
        let first_check = Insn {
            code: JMP | JGE | K,
            jt: 1,
            jf: 0,
            k: UDP_HEADER_LEN + SHORT_HEADER_LEN as u32,
        };
        at == 1
            && prog[0].code == LD | W | LEN
            && prog[1] == first_check
            && (UDP_HEADER_LEN + 4..=UDP_HEADER_LEN + 9).contains(&m.k)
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
