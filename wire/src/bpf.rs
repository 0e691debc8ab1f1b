//! Classic BPF (the `SO_ATTACH_FILTER` kind): the instruction encoding of
//! `<linux/filter.h>`, a small assembler with named labels, and an interpreter with the
//! kernel's semantics for socket filters, so that a filter can be checked in a unit test
//! against the Rust code it mirrors.

/// One instruction, laid out as the kernel's `struct sock_filter`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C)]
pub struct Insn {
    /// The opcode: class | size | mode for loads, class | operation | source otherwise.
    pub code: u16,
    /// For a conditional jump, the instructions to skip when the condition holds.
    pub jt: u8,
    /// For a conditional jump, the instructions to skip when it does not.
    pub jf: u8,
    /// The constant operand: a value, an offset, or a scratch-memory index.
    pub k: u32,
}

// Instruction classes and fields, as in <linux/bpf_common.h>.
/// Class: load into the accumulator `A`.
pub const LD: u16 = 0x00;
/// Class: load into the index register `X`.
pub const LDX: u16 = 0x01;
/// Class: store `A` into a scratch-memory word.
pub const ST: u16 = 0x02;
/// Class: arithmetic or logic on `A`.
pub const ALU: u16 = 0x04;
/// Class: jump.
pub const JMP: u16 = 0x05;
/// Class: return, ending the program (the verdict: how many bytes to keep).
pub const RET: u16 = 0x06;
/// Class: register transfer ([`TAX`], [`TXA`]).
pub const MISC: u16 = 0x07;
/// Load size: a 32-bit word.
pub const W: u16 = 0x00;
/// Load size: a 16-bit half-word.
pub const H: u16 = 0x08;
/// Load size: one byte.
pub const B: u16 = 0x10;
/// Load mode: the constant `k`.
pub const IMM: u16 = 0x00;
/// Load mode: the packet bytes at offset `k`.
pub const ABS: u16 = 0x20;
/// Load mode: scratch-memory word `k`.
pub const MEM: u16 = 0x60;
/// Load mode: the packet length.
pub const LEN: u16 = 0x80;
/// ALU operation: `A += operand`.
pub const ADD: u16 = 0x00;
/// ALU operation: `A -= operand`.
pub const SUB: u16 = 0x10;
/// ALU operation: `A *= operand`.
pub const MUL: u16 = 0x20;
/// ALU operation: `A &= operand`.
pub const AND: u16 = 0x50;
/// ALU operation: `A >>= operand`.
pub const RSH: u16 = 0x70;
/// Jump: always, by `k`.
pub const JA: u16 = 0x00;
/// Jump: if `A == operand`.
pub const JEQ: u16 = 0x10;
/// Jump: if `A > operand`.
pub const JGT: u16 = 0x20;
/// Jump: if `A >= operand`.
pub const JGE: u16 = 0x30;
/// Jump: if `A & operand != 0`.
pub const JSET: u16 = 0x40;
/// Operand source: the constant `k`.
pub const K: u16 = 0x00;
/// Operand source: the index register `X`.
pub const X: u16 = 0x08;
/// Return source: the accumulator `A`.
pub const A: u16 = 0x10;
/// Register transfer: `X = A`.
pub const TAX: u16 = 0x00;
/// Register transfer: `A = X`.
pub const TXA: u16 = 0x80;

/// Scratch memory words of a classic BPF program.
pub const MEMWORDS: u32 = 16;
/// The kernel's limit on program length.
pub const MAXINSNS: usize = 4096;

/// A jump target before assembly.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    /// The next instruction.
    Next,
    /// Skip this many instructions after the next one's place (`Skip(1)` jumps over one).
    Skip(u8),
    /// A label placed with [`Asm::label`].
    Label(&'static str),
    /// The `n`th of a family of labels placed with [`Asm::label_nth`] (for code that a
    /// loop emits once per step).
    Nth(&'static str, u32),
}

/// A label's name, and its number within a family of [`Target::Nth`] labels.
type Key = (&'static str, Option<u32>);

#[derive(Clone, Copy, Debug)]
enum Pending {
    Plain(Insn),
    Jump {
        code: u16,
        k: u32,
        jt: Target,
        jf: Target,
    },
    Always(Key),
}

/// Why a program could not be assembled.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum AsmError {
    /// A jump names a label that was never placed.
    UnknownLabel(&'static str),
    /// A label was placed twice.
    DuplicateLabel(&'static str),
    /// A label is behind its jump (classic BPF only jumps forward).
    BackwardJump(&'static str),
    /// A conditional jump is more than 255 instructions long.
    TooFar(&'static str),
    /// The program is longer than the kernel accepts.
    TooLong(usize),
}

impl std::fmt::Display for AsmError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AsmError::UnknownLabel(l) => write!(f, "jump to unknown label {l:?}"),
            AsmError::DuplicateLabel(l) => write!(f, "label {l:?} placed twice"),
            AsmError::BackwardJump(l) => write!(f, "backward jump to {l:?}"),
            AsmError::TooFar(l) => write!(f, "conditional jump to {l:?} is over 255 instructions"),
            AsmError::TooLong(n) => write!(f, "{n} instructions, over the kernel's {MAXINSNS}"),
        }
    }
}

impl std::error::Error for AsmError {}

/// Builds a program from instructions and labels.
#[derive(Debug, Default)]
pub struct Asm {
    code: Vec<Pending>,
    labels: Vec<(Key, usize)>,
    duplicate: Option<&'static str>,
}

impl Asm {
    /// An empty program.
    pub fn new() -> Asm {
        Asm::default()
    }
    /// Instructions so far.
    pub fn len(&self) -> usize {
        self.code.len()
    }
    /// Whether nothing was emitted yet.
    pub fn is_empty(&self) -> bool {
        self.code.is_empty()
    }
    /// Places `name` at the next instruction.
    pub fn label(&mut self, name: &'static str) -> &mut Self {
        self.place((name, None))
    }
    /// Places label `n` of family `name` at the next instruction ([`Target::Nth`]).
    pub fn label_nth(&mut self, name: &'static str, n: u32) -> &mut Self {
        self.place((name, Some(n)))
    }
    fn place(&mut self, key: Key) -> &mut Self {
        if self.labels.iter().any(|(l, _)| *l == key) {
            self.duplicate = Some(key.0);
        }
        self.labels.push((key, self.code.len()));
        self
    }
    /// Any non-jump instruction.
    pub fn op(&mut self, code: u16, k: u32) -> &mut Self {
        self.code.push(Pending::Plain(Insn {
            code,
            jt: 0,
            jf: 0,
            k,
        }));
        self
    }
    /// A conditional jump `code` (e.g. `JMP | JEQ | K`) comparing A with `k` or X.
    pub fn jump(&mut self, code: u16, k: u32, jt: Target, jf: Target) -> &mut Self {
        self.code.push(Pending::Jump { code, k, jt, jf });
        self
    }
    /// An unconditional jump (32-bit offset).
    pub fn ja(&mut self, label: &'static str) -> &mut Self {
        self.code.push(Pending::Always((label, None)));
        self
    }
    /// An unconditional jump to label `n` of family `name`.
    pub fn ja_nth(&mut self, name: &'static str, n: u32) -> &mut Self {
        self.code.push(Pending::Always((name, Some(n))));
        self
    }

    fn resolve(&self, at: usize, t: Target) -> Result<usize, AsmError> {
        match t {
            Target::Next => Ok(0),
            Target::Skip(n) => Ok(usize::from(n)),
            Target::Label(name) => self.resolve_key(at, (name, None)),
            Target::Nth(name, n) => self.resolve_key(at, (name, Some(n))),
        }
    }

    fn resolve_key(&self, at: usize, key: Key) -> Result<usize, AsmError> {
        let to = self
            .labels
            .iter()
            .find(|(l, _)| *l == key)
            .map(|(_, i)| *i)
            .ok_or(AsmError::UnknownLabel(key.0))?;
        if to <= at {
            return Err(AsmError::BackwardJump(key.0));
        }
        Ok(to - at - 1)
    }

    /// The finished program.
    pub fn finish(&self) -> Result<Vec<Insn>, AsmError> {
        if let Some(l) = self.duplicate {
            return Err(AsmError::DuplicateLabel(l));
        }
        if self.code.len() > MAXINSNS {
            return Err(AsmError::TooLong(self.code.len()));
        }
        let mut out = Vec::with_capacity(self.code.len());
        for (at, p) in self.code.iter().enumerate() {
            out.push(match *p {
                Pending::Plain(i) => i,
                Pending::Jump { code, k, jt, jf } => {
                    let short = |t: Target| -> Result<u8, AsmError> {
                        let off = self.resolve(at, t)?;
                        u8::try_from(off).map_err(|_| {
                            AsmError::TooFar(match t {
                                Target::Label(l) | Target::Nth(l, _) => l,
                                Target::Next | Target::Skip(_) => "next",
                            })
                        })
                    };
                    Insn {
                        code,
                        jt: short(jt)?,
                        jf: short(jf)?,
                        k,
                    }
                }
                Pending::Always(key) => Insn {
                    code: JMP | JA,
                    jt: 0,
                    jf: 0,
                    k: u32::try_from(self.resolve_key(at, key)?)
                        .map_err(|_| AsmError::TooFar(key.0))?,
                },
            });
        }
        Ok(out)
    }
}

/// Runs a socket filter over `packet` as the kernel does and returns its verdict: the
/// number of bytes to keep, 0 to drop. A load outside the packet ends the program with 0,
/// as in the kernel; so does an invalid instruction or a jump out of the program (which
/// the kernel would have refused to attach).
pub fn run(prog: &[Insn], packet: &[u8]) -> u32 {
    trace(prog, packet).verdict
}

/// What one [`trace`]d run did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Trace {
    /// [`run`]'s verdict.
    pub verdict: u32,
    /// Loads from the packet (`LD`/`LDX` `ABS`). On a large datagram, whose payload the
    /// kernel keeps in page fragments, each of them costs a call to `skb_copy_bits`.
    pub loads: usize,
    /// Whether the run ended on a load outside the packet (verdict 0).
    pub out_of_bounds: bool,
}

/// [`run`], and what it took.
pub fn trace(prog: &[Insn], packet: &[u8]) -> Trace {
    let mut t = Trace {
        verdict: 0,
        loads: 0,
        out_of_bounds: false,
    };
    t.verdict = interpret(prog, packet, &mut t);
    t
}

fn interpret(prog: &[Insn], packet: &[u8], t: &mut Trace) -> u32 {
    let mut a: u32 = 0;
    let mut x: u32 = 0;
    let mut mem = [0u32; MEMWORDS as usize];
    let len = u32::try_from(packet.len()).unwrap_or(u32::MAX);
    let load = |k: u32, size: usize| -> Option<u32> {
        let at = usize::try_from(k).ok()?;
        let bytes = packet.get(at..at.checked_add(size)?)?;
        Some(bytes.iter().fold(0u32, |acc, b| (acc << 8) | u32::from(*b)))
    };
    let mut pc = 0usize;
    while let Some(i) = prog.get(pc) {
        pc += 1;
        let class = i.code & 0x07;
        match class {
            LD | LDX => {
                let size = match i.code & 0x18 {
                    W => 4,
                    H => 2,
                    _ => 1,
                };
                let v = match i.code & 0xe0 {
                    IMM => Some(i.k),
                    ABS => {
                        t.loads += 1;
                        let v = load(i.k, size);
                        t.out_of_bounds = v.is_none();
                        v
                    }
                    MEM => mem.get(i.k as usize).copied(),
                    LEN => Some(len),
                    _ => None,
                };
                let Some(v) = v else { return 0 };
                if class == LD {
                    a = v;
                } else {
                    x = v;
                }
            }
            ST | 0x03 => {
                let Some(m) = mem.get_mut(i.k as usize) else {
                    return 0;
                };
                *m = if class == ST { a } else { x };
            }
            ALU => {
                let src = if i.code & X != 0 { x } else { i.k };
                a = match i.code & 0xf0 {
                    ADD => a.wrapping_add(src),
                    SUB => a.wrapping_sub(src),
                    MUL => a.wrapping_mul(src),
                    0x30 => match a.checked_div(src) {
                        Some(v) => v,
                        None => return 0,
                    },
                    0x40 => a | src,
                    AND => a & src,
                    0x60 => a.checked_shl(src).unwrap_or(0),
                    RSH => a.checked_shr(src).unwrap_or(0),
                    0x80 => a.wrapping_neg(),
                    _ => return 0,
                };
            }
            JMP => {
                if i.code & 0xf0 == JA {
                    pc = match pc.checked_add(i.k as usize) {
                        Some(p) => p,
                        None => return 0,
                    };
                    continue;
                }
                let src = if i.code & X != 0 { x } else { i.k };
                let taken = match i.code & 0xf0 {
                    JEQ => a == src,
                    JGT => a > src,
                    JGE => a >= src,
                    JSET => a & src != 0,
                    _ => return 0,
                };
                pc += usize::from(if taken { i.jt } else { i.jf });
            }
            RET => {
                return match i.code & 0x18 {
                    A => a,
                    _ => i.k,
                };
            }
            _ => {
                // MISC
                if i.code & 0xf8 == TXA {
                    a = x;
                } else {
                    x = a;
                }
            }
        }
    }
    0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_resolve_to_forward_offsets() {
        let mut a = Asm::new();
        a.op(LD | W | LEN, 0)
            .jump(JMP | JGE | K, 10, Target::Label("big"), Target::Next)
            .op(RET | K, 0)
            .label("big")
            .op(RET | K, 0xFFFF_FFFF);
        let p = a.finish().expect("assembles");
        assert_eq!(p[1].jt, 1);
        assert_eq!(p[1].jf, 0);
        assert_eq!(run(&p, &[0; 9]), 0);
        assert_eq!(run(&p, &[0; 10]), 0xFFFF_FFFF);
    }

    #[test]
    fn numbered_labels_are_distinct_from_each_other_and_from_plain_ones() {
        let mut a = Asm::new();
        a.op(LD | W | LEN, 0)
            .jump(JMP | JEQ | K, 1, Target::Nth("n", 1), Target::Next)
            .jump(JMP | JEQ | K, 2, Target::Nth("n", 2), Target::Label("n"))
            .label_nth("n", 1)
            .op(RET | K, 1)
            .label_nth("n", 2)
            .op(RET | K, 2)
            .label("n")
            .op(RET | K, 3);
        let p = a.finish().expect("assembles");
        assert_eq!(
            (run(&p, &[0]), run(&p, &[0; 2]), run(&p, &[0; 3])),
            (1, 2, 3)
        );
        let mut a = Asm::new();
        a.label_nth("n", 1).label_nth("n", 1).op(RET | K, 0);
        assert_eq!(a.finish(), Err(AsmError::DuplicateLabel("n")));
        let mut a = Asm::new();
        a.ja_nth("n", 0).label_nth("n", 1).op(RET | K, 0);
        assert_eq!(a.finish(), Err(AsmError::UnknownLabel("n")));
    }

    #[test]
    fn assembler_errors() {
        let mut a = Asm::new();
        a.label("x").op(RET | K, 0).ja("x");
        assert_eq!(a.finish(), Err(AsmError::BackwardJump("x")));
        let mut a = Asm::new();
        a.jump(JMP | JEQ | K, 0, Target::Label("far"), Target::Next);
        for _ in 0..300 {
            a.op(LD | IMM, 0);
        }
        a.label("far").op(RET | K, 0);
        assert_eq!(a.finish(), Err(AsmError::TooFar("far")));
        let mut a = Asm::new();
        a.ja("nowhere");
        assert_eq!(a.finish(), Err(AsmError::UnknownLabel("nowhere")));
    }

    #[test]
    fn loads_are_big_endian_and_bounded() {
        let mut a = Asm::new();
        a.op(LD | H | ABS, 1).op(RET | A, 0);
        let p = a.finish().expect("assembles");
        assert_eq!(run(&p, &[0x00, 0x12, 0x34]), 0x1234);
        assert_eq!(run(&p, &[0x00, 0x12]), 0, "out of bounds ends with 0");
        let t = trace(&p, &[0x00, 0x12]);
        assert!(t.out_of_bounds && t.loads == 1, "{t:?}");
        let t = trace(&p, &[0x00, 0x12, 0x34]);
        assert!(
            !t.out_of_bounds && t.loads == 1 && t.verdict == 0x1234,
            "{t:?}"
        );
    }
}
