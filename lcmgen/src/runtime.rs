//! Runtime support for generated Rust types: the [`Message`] trait, the bounds-checked
//! [`Reader`] and its mirror the [`Writer`], big-endian helpers and the encode/decode errors.
//! Generated code refers to this module as `::lcmgen::runtime`.

/// Element counts of arrays whose elements may encode to zero bytes are allowed to exceed
/// the remaining input by at most this much (so a hostile length cannot allocate much).
pub const ZERO_SIZE_SLACK: usize = 4096;

/// Encoding failed: the value is not consistent with its LCM type.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// A variable-length array's Vec length disagrees with its length member (or a fixed
    /// dimension stored in a Vec has the wrong length).
    #[error("{field}: array has {actual} elements but its size `{size_from}` says {declared}")]
    LengthMismatch {
        /// The array, as `package.type.member`.
        field: &'static str,
        /// The member (or constant) that gives its size.
        size_from: &'static str,
        /// The size that member says.
        declared: i64,
        /// The elements the array holds.
        actual: usize,
    },
    /// A length member is negative.
    #[error("{field}: array size `{size_from}` is negative ({declared})")]
    NegativeLength {
        /// The array, as `package.type.member`.
        field: &'static str,
        /// The member that gives its size.
        size_from: &'static str,
        /// That member's (negative) value.
        declared: i64,
    },
    /// [`Message::encode_to_slice`] was given fewer bytes than the message needs.
    #[error("{type_name}: encoding needs {needed} bytes, the buffer has {available}")]
    BufferTooSmall {
        /// The type being encoded, `package.name`.
        type_name: &'static str,
        /// Its [`Message::encoded_size`].
        needed: usize,
        /// The length of the buffer given.
        available: usize,
    },
    /// A string longer than a u32 length can describe.
    #[error("{field}: string of {len} bytes is too long for LCM")]
    StringTooLong {
        /// The string member, as `package.type.member`.
        field: &'static str,
        /// Its length in bytes.
        len: usize,
    },
}

/// Decoding failed; the input is not a valid encoding of the type.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The first 8 bytes are not the fingerprint of the type being decoded.
    #[error(
        "fingerprint mismatch for {type_name}: expected {expected:#018x}, found {found:#018x}"
    )]
    Fingerprint {
        /// The type being decoded, `package.name`.
        type_name: &'static str,
        /// Its fingerprint.
        expected: u64,
        /// The fingerprint the input starts with.
        found: u64,
    },
    /// The input ends inside the message.
    #[error("truncated input: needed {needed} more bytes, {remaining} left")]
    Truncated {
        /// Bytes the next read needed.
        needed: usize,
        /// Bytes that were left.
        remaining: usize,
    },
    /// A length member read from the input is negative.
    #[error("{field}: negative array length {value}")]
    NegativeLength {
        /// The array, as `package.type.member`.
        field: &'static str,
        /// The length read.
        value: i64,
    },
    /// An array's element count cannot fit in what is left of the input (checked before
    /// anything is allocated).
    #[error("{field}: array of {count} elements cannot fit in the {remaining} bytes left")]
    LengthTooLarge {
        /// The array, as `package.type.member`.
        field: &'static str,
        /// Its element count (all dimensions multiplied).
        count: u128,
        /// Bytes that were left.
        remaining: usize,
    },
    /// A string's last byte (by its length) is not NUL.
    #[error("string is not NUL-terminated (length {len})")]
    StringNotTerminated {
        /// The string's length on the wire, counting the NUL.
        len: usize,
    },
    /// A recursive type nests deeper than [`MAX_DEPTH`].
    #[error("recursive type nested deeper than {max} levels")]
    TooDeep {
        /// The limit, [`MAX_DEPTH`].
        max: usize,
    },
}

impl DecodeError {
    fn truncated(needed: usize, remaining: usize) -> DecodeError {
        DecodeError::Truncated { needed, remaining }
    }
}

/// A generated LCM message type.
///
/// `encode*` write the 8-byte fingerprint then the body; `decode*` check it. Trailing bytes
/// after a complete message are ignored (as lcm-gen's C and Python code do).
///
/// Encoding is check, size, write: [`Message::check_body`] finds everything that makes a
/// value unencodable before a byte is written (so a failed encode leaves the buffer as it
/// was), the buffer grows once by [`Message::encoded_size`] (zero-filled: safe Rust hands
/// out no uninitialized bytes), and [`Message::write_body`] fills those bytes front to back
/// through a [`Writer`], without further checks or errors.
pub trait Message: Sized + Default {
    /// The packed fingerprint (the first 8 bytes on the wire, big-endian).
    const FINGERPRINT: u64;
    /// `package.name` as in the .lcm file.
    const TYPE_NAME: &'static str;
    /// Smallest possible encoded body size in bytes.
    const MIN_BODY_SIZE: usize;

    /// Encoded size without the fingerprint.
    fn body_size(&self) -> usize;
    /// Checks that the value can be encoded, writing nothing: every `Vec` has the length
    /// its size member (or fixed dimension) says and no string is too long for LCM, in
    /// nested members too. Reports the first problem in member order.
    fn check_body(&self) -> Result<(), EncodeError>;
    /// Writes the body (no fingerprint): exactly [`Message::body_size`] bytes, taken from
    /// `w`. Meant to run after [`Message::check_body`] passed; without it the bytes are
    /// still `body_size` many, but may not be a valid encoding. Used for nested members.
    fn write_body(&self, w: &mut Writer<'_>);
    /// Reads the body (no fingerprint) into `self`, reusing its allocations.
    fn decode_body(&mut self, r: &mut Reader<'_>) -> Result<(), DecodeError>;

    /// Encoded size including the fingerprint.
    fn encoded_size(&self) -> usize {
        8 + self.body_size()
    }
    /// Appends the body (no fingerprint) to `buf`. On error `buf` is left as it was.
    fn encode_body(&self, buf: &mut Vec<u8>) -> Result<(), EncodeError> {
        self.check_body()?;
        let start = buf.len();
        buf.resize(start + self.body_size(), 0);
        write_checked(self, &mut buf[start..], false);
        Ok(())
    }
    /// Appends fingerprint and body to `buf` (after what it holds). On error `buf` is left
    /// as it was: every check runs before the first byte is written.
    fn encode_into(&self, buf: &mut Vec<u8>) -> Result<(), EncodeError> {
        self.check_body()?;
        let start = buf.len();
        buf.resize(start + self.encoded_size(), 0);
        write_checked(self, &mut buf[start..], true);
        Ok(())
    }
    /// Writes fingerprint and body to the start of `out` and returns how many bytes that
    /// is ([`Message::encoded_size`]); the rest of `out` is left as it was. This is the
    /// shape of lcm-gen's C `encode(buf, offset, maxlen, msg)` (pass `&mut buf[offset..]`):
    /// for a caller that keeps a buffer it writes each byte once, without the zero fill
    /// that growing a `Vec` in safe Rust takes. On error (including
    /// [`EncodeError::BufferTooSmall`]) nothing is written.
    fn encode_to_slice(&self, out: &mut [u8]) -> Result<usize, EncodeError> {
        self.check_body()?;
        let n = self.encoded_size();
        let Some(out) = out.get_mut(..n) else {
            return Err(EncodeError::BufferTooSmall {
                type_name: Self::TYPE_NAME,
                needed: n,
                available: out.len(),
            });
        };
        write_checked(self, out, true);
        Ok(n)
    }
    /// Encodes into a new buffer of exactly the right size.
    fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        let mut buf = Vec::new();
        self.encode_into(&mut buf)?;
        Ok(buf)
    }
    /// Decodes a new value.
    fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        let mut m = Self::default();
        m.decode_into(bytes)?;
        Ok(m)
    }
    /// Decodes into `self`, reusing Vec and String capacity. On error `self` holds a
    /// partially decoded value.
    fn decode_into(&mut self, bytes: &[u8]) -> Result<(), DecodeError> {
        let mut r = Reader::new(bytes);
        let found = u64::from_be_bytes(*r.take_array::<8>()?);
        if found != Self::FINGERPRINT {
            return Err(DecodeError::Fingerprint {
                type_name: Self::TYPE_NAME,
                expected: Self::FINGERPRINT,
                found,
            });
        }
        self.decode_body(&mut r)
    }
}

/// Bounds-checked reader over the remaining input.
#[derive(Clone, Debug)]
pub struct Reader<'a> {
    buf: &'a [u8],
    depth: usize,
}

/// Deepest nesting of recursive types a decoder accepts (bounds the stack use on hostile
/// input; each level costs at least one element of a variable-length array).
pub const MAX_DEPTH: usize = 256;

impl<'a> Reader<'a> {
    /// A reader over all of `buf`, at nesting depth 0.
    pub fn new(buf: &'a [u8]) -> Self {
        Reader { buf, depth: 0 }
    }
    /// Decodes a member of a recursive type, counting the nesting depth.
    #[inline]
    pub fn nested<T: Message>(&mut self, v: &mut T) -> Result<(), DecodeError> {
        self.enter()?;
        let res = v.decode_body(self);
        self.leave();
        res
    }
    /// Enters one level of recursive nesting; fails beyond [`MAX_DEPTH`].
    #[inline]
    pub fn enter(&mut self) -> Result<(), DecodeError> {
        if self.depth >= MAX_DEPTH {
            return Err(DecodeError::TooDeep { max: MAX_DEPTH });
        }
        self.depth += 1;
        Ok(())
    }
    /// Leaves a level entered with [`Reader::enter`].
    #[inline]
    pub fn leave(&mut self) {
        self.depth = self.depth.saturating_sub(1);
    }
    /// Bytes not yet consumed.
    #[inline]
    pub fn remaining(&self) -> usize {
        self.buf.len()
    }
    /// Consumes `n` bytes.
    #[inline]
    pub fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        if n > self.buf.len() {
            return Err(DecodeError::truncated(n, self.buf.len()));
        }
        let (a, b) = self.buf.split_at(n);
        self.buf = b;
        Ok(a)
    }
    /// Consumes exactly `N` bytes as an array.
    #[inline]
    pub fn take_array<const N: usize>(&mut self) -> Result<&'a [u8; N], DecodeError> {
        match self.buf.split_first_chunk::<N>() {
            Some((a, rest)) => {
                self.buf = rest;
                Ok(a)
            }
            None => Err(DecodeError::truncated(N, self.buf.len())),
        }
    }
    /// Checks the element counts of an array before allocating: `dims` are the sizes of all
    /// its dimensions (outermost first), `elem_min` the smallest encoded size of one element.
    /// The total must fit in the remaining input; where elements may be empty, no level may
    /// exceed the remaining input by more than [`ZERO_SIZE_SLACK`].
    pub fn check_dims(
        &self,
        field: &'static str,
        dims: &[usize],
        elem_min: usize,
    ) -> Result<(), DecodeError> {
        let rem = self.buf.len();
        let mut count: u128 = 1;
        for &d in dims {
            count *= d as u128;
            if count > (rem + ZERO_SIZE_SLACK) as u128 {
                return Err(DecodeError::LengthTooLarge {
                    field,
                    count,
                    remaining: rem,
                });
            }
        }
        if count * elem_min as u128 > rem as u128 {
            return Err(DecodeError::LengthTooLarge {
                field,
                count,
                remaining: rem,
            });
        }
        Ok(())
    }
    /// Reads an LCM string (u32 length including the NUL, bytes, NUL) into `s`, reusing its
    /// capacity. Invalid UTF-8 is replaced by U+FFFD (as lcm-gen's Python does). When `s`
    /// already holds exactly these bytes (a stream's joint names, message after message) it
    /// is left as it is: one comparison instead of a UTF-8 check and a copy.
    pub fn string_into(&mut self, s: &mut String) -> Result<(), DecodeError> {
        let len = u32::from_be_bytes(*self.take_array::<4>()?) as usize;
        let b = self.take(len)?;
        match b.split_last() {
            Some((0, body)) if body == s.as_bytes() => Ok(()),
            Some((0, body)) => {
                s.clear();
                match std::str::from_utf8(body) {
                    Ok(t) => s.push_str(t),
                    Err(_) => s.push_str(&String::from_utf8_lossy(body)),
                }
                Ok(())
            }
            _ => Err(DecodeError::StringNotTerminated { len }),
        }
    }
}

/// Writes `m` (after [`Message::check_body`] passed) over exactly `out`: the fingerprint
/// when `fingerprint`, then the body. `out` must be [`Message::encoded_size`] (or
/// [`Message::body_size`]) long; the encoders size it so.
#[inline]
fn write_checked<T: Message>(m: &T, out: &mut [u8], fingerprint: bool) {
    let mut w = Writer::new(out);
    if fingerprint {
        *w.take_array::<8>() = T::FINGERPRINT.to_be_bytes();
    }
    m.write_body(&mut w);
    debug_assert_eq!(
        w.remaining(),
        0,
        "{}: write_body wrote less than body_size",
        T::TYPE_NAME
    );
}

/// Converts a length member to a count, rejecting negative values.
#[inline]
pub fn dim(field: &'static str, value: i64) -> Result<usize, DecodeError> {
    usize::try_from(value).map_err(|_| DecodeError::NegativeLength { field, value })
}

/// Checks, before encoding, that an array holds as many elements as its size says.
#[inline]
pub fn check_len(
    field: &'static str,
    size_from: &'static str,
    actual: usize,
    declared: i64,
) -> Result<(), EncodeError> {
    if declared < 0 {
        return Err(EncodeError::NegativeLength {
            field,
            size_from,
            declared,
        });
    }
    if actual as u64 != declared as u64 {
        return Err(EncodeError::LengthMismatch {
            field,
            size_from,
            declared,
            actual,
        });
    }
    Ok(())
}

/// Encoded size of a string: u32 length, bytes, NUL.
#[inline]
pub fn string_size(s: &str) -> usize {
    s.len() + 5
}

/// Checks, before encoding, that a string's length (counting the NUL) fits LCM's u32.
#[inline]
pub fn check_str(field: &'static str, s: &str) -> Result<(), EncodeError> {
    if u32::try_from(s.len() + 1).is_err() {
        return Err(EncodeError::StringTooLong {
            field,
            len: s.len(),
        });
    }
    Ok(())
}

#[inline(always)]
fn arr<const N: usize>(b: &[u8], off: usize) -> [u8; N] {
    let mut a = [0u8; N];
    a.copy_from_slice(&b[off..off + N]);
    a
}

/// Reads the `int8_t` at offset `off` of a chunk already taken from a [`Reader`]. The
/// generated code only calls this and the other `get_*` with offsets inside the chunk;
/// they panic if `off + size > b.len()`.
#[inline(always)]
pub fn get_i8(b: &[u8], off: usize) -> i8 {
    b[off] as i8
}
/// Reads the `byte` at offset `off` of a chunk (see [`get_i8`]).
#[inline(always)]
pub fn get_u8(b: &[u8], off: usize) -> u8 {
    b[off]
}
/// Reads the `boolean` at offset `off` of a chunk (see [`get_i8`]): any non-zero byte is
/// `true` (as lcm-gen's Python and C code).
#[inline(always)]
pub fn get_bool(b: &[u8], off: usize) -> bool {
    b[off] != 0
}

macro_rules! get_be {
    ($($name:ident: $t:ident = $lcm:literal),* $(,)?) => {$(
        #[doc = concat!("Reads the big-endian `", $lcm, "` at offset `off` of a chunk (see [`get_i8`]).")]
        #[inline(always)]
        pub fn $name(b: &[u8], off: usize) -> $t {
            $t::from_be_bytes(arr(b, off))
        }
    )*};
}

get_be!(
    get_i16: i16 = "int16_t",
    get_i32: i32 = "int32_t",
    get_i64: i64 = "int64_t",
    get_f32: f32 = "float",
    get_f64: f64 = "double",
);

macro_rules! put_be {
    ($($name:ident: $t:ident = $lcm:literal),* $(,)?) => {$(
        #[doc = concat!("Writes `v` as the big-endian `", $lcm, "` at offset `off` of a chunk taken from a [`Writer`] (see [`put_i8`]).")]
        #[inline(always)]
        pub fn $name(b: &mut [u8], off: usize, v: $t) {
            b[off..off + std::mem::size_of::<$t>()].copy_from_slice(&v.to_be_bytes());
        }
    )*};
}

/// Writes the `int8_t` `v` at offset `off` of a chunk taken from a [`Writer`]. Like the
/// `get_*`, generated code calls this and the other `put_*` only with offsets inside the
/// chunk; they panic if `off + size > b.len()`.
#[inline(always)]
pub fn put_i8(b: &mut [u8], off: usize, v: i8) {
    b[off] = v as u8;
}
/// Writes the `byte` `v` at offset `off` of a chunk (see [`put_i8`]).
#[inline(always)]
pub fn put_u8(b: &mut [u8], off: usize, v: u8) {
    b[off] = v;
}
/// Writes the `boolean` `v` at offset `off` of a chunk as 0 or 1 (see [`put_i8`]).
#[inline(always)]
pub fn put_bool(b: &mut [u8], off: usize, v: bool) {
    b[off] = u8::from(v);
}

put_be!(
    put_i16: i16 = "int16_t",
    put_i32: i32 = "int32_t",
    put_i64: i64 = "int64_t",
    put_f32: f32 = "float",
    put_f64: f64 = "double",
);

/// The bytes of a message still to be written, filled front to back: the mirror of
/// [`Reader`]. [`Message::encode_into`] makes one over exactly the message's
/// [`Message::encoded_size`] bytes, so generated [`Message::write_body`] code takes each
/// member's bytes with one length comparison and never fails.
///
/// Taking more bytes than are left panics. That is a bug of a `Message` impl (its
/// `write_body` writing more than its `body_size` counts), never a property of the value:
/// generated code computes both from the same members.
#[derive(Debug)]
pub struct Writer<'a> {
    buf: &'a mut [u8],
}

#[cold]
#[inline(never)]
fn writer_overrun(needed: usize, left: usize) -> ! {
    panic!(
        "lcmgen Writer: {needed} bytes to write but {left} left (a Message impl whose \
         write_body writes more than its body_size says)"
    )
}

macro_rules! put_slice {
    ($($name:ident: $t:ty = $n:literal, as $bits:ident($x:ident) => $conv:expr, pairs in $wide:ty),* $(,)?) => {$(
        #[doc = concat!("Writes `v` big-endian, ", $n, " bytes per element: four elements per step, each two as one byte-swapped `", stringify!($wide), "`. On baseline x86-64 (SSE2, no byte shuffle) that keeps the loop scalar, `bswap`s and plain stores, about twice as fast as the shuffle sequence the compiler vectorizes a one-element loop into.")]
        #[inline(always)]
        pub fn $name(&mut self, v: &[$t]) {
            let $bits = |$x: $t| $conv;
            let pair = |a: $t, b: $t| ((<$wide>::from($bits(a)) << (8 * $n)) | <$wide>::from($bits(b))).to_be_bytes();
            let mut quads = self.take(v.len() * $n).chunks_exact_mut(4 * $n);
            let mut src = v.chunks_exact(4);
            for (c, q) in (&mut quads).zip(&mut src) {
                c[..2 * $n].copy_from_slice(&pair(q[0], q[1]));
                c[2 * $n..].copy_from_slice(&pair(q[2], q[3]));
            }
            let c = quads.into_remainder();
            match *src.remainder() {
                [a, b, ref rest @ ..] => {
                    c[..2 * $n].copy_from_slice(&pair(a, b));
                    if let [x] = *rest {
                        c[2 * $n..].copy_from_slice(&x.to_be_bytes());
                    }
                }
                [x] => c.copy_from_slice(&x.to_be_bytes()),
                [] => {}
            }
        }
    )*};
}

impl<'a> Writer<'a> {
    /// A writer that fills `buf` from its start.
    pub fn new(buf: &'a mut [u8]) -> Self {
        Writer { buf }
    }
    /// Bytes not yet written.
    #[inline]
    pub fn remaining(&self) -> usize {
        self.buf.len()
    }
    /// The next `n` bytes, to be written by the caller.
    #[inline]
    pub fn take(&mut self, n: usize) -> &'a mut [u8] {
        // the comparison first: then the split cannot fail and nothing is stored twice
        if n > self.buf.len() {
            writer_overrun(n, self.buf.len());
        }
        let (a, rest) = std::mem::take(&mut self.buf).split_at_mut(n);
        self.buf = rest;
        a
    }
    /// The next `N` bytes as an array, to be written by the caller (one length comparison
    /// for a whole run of scalar members, which then go to constant offsets).
    #[inline]
    pub fn take_array<const N: usize>(&mut self) -> &'a mut [u8; N] {
        if N > self.buf.len() {
            writer_overrun(N, self.buf.len());
        }
        match std::mem::take(&mut self.buf).split_first_chunk_mut::<N>() {
            Some((a, rest)) => {
                self.buf = rest;
                a
            }
            None => writer_overrun(N, 0),
        }
    }
    /// Writes an LCM string: u32 length counting the NUL, the bytes, the NUL. A string
    /// [`check_str`] rejects gets a truncated length.
    #[inline]
    pub fn put_string(&mut self, s: &str) {
        let n = s.len();
        let b = self.take(n + 5);
        b[..4].copy_from_slice(&((n + 1) as u32).to_be_bytes());
        b[4..4 + n].copy_from_slice(s.as_bytes());
        b[4 + n] = 0;
    }
    /// Writes bytes as they are.
    #[inline]
    pub fn put_bytes(&mut self, v: &[u8]) {
        self.take(v.len()).copy_from_slice(v);
    }
    /// Writes `int8_t`s, one byte each.
    #[inline]
    pub fn put_i8s(&mut self, v: &[i8]) {
        for (c, x) in self.take(v.len()).iter_mut().zip(v) {
            *c = *x as u8;
        }
    }
    /// Writes `boolean`s as 0 or 1, one byte each.
    #[inline]
    pub fn put_bools(&mut self, v: &[bool]) {
        for (c, x) in self.take(v.len()).iter_mut().zip(v) {
            *c = u8::from(*x);
        }
    }
    put_slice!(
        put_i16s: i16 = 2, as bits(x) => x as u16, pairs in u32,
        put_i32s: i32 = 4, as bits(x) => x as u32, pairs in u64,
        put_i64s: i64 = 8, as bits(x) => x as u64, pairs in u128,
        put_f32s: f32 = 4, as bits(x) => x.to_bits(), pairs in u64,
        put_f64s: f64 = 8, as bits(x) => x.to_bits(), pairs in u128,
    );
}
