//! Consistent Overhead Byte Stuffing: removes every 0x00 from a block so that 0x00 can
//! delimit frames on the wire. Overhead: one byte per started 254 bytes of input.

/// Why a COBS block could not be decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CobsError {
    /// A code byte was 0 (a delimiter inside a block).
    ZeroByte,
    /// A code byte points past the end of the block.
    Truncated,
    /// The output buffer is too small.
    OutputFull,
}

/// The largest encoded size of `n` input bytes (without the 0x00 delimiter).
pub const fn max_encoded_len(n: usize) -> usize {
    n + n / 254 + 1
}

/// COBS-encodes `input` into `out` (no delimiter). Returns the encoded length.
pub fn encode(input: &[u8], out: &mut [u8]) -> Result<usize, CobsError> {
    if out.len() < max_encoded_len(input.len()) {
        return Err(CobsError::OutputFull);
    }
    let mut code_at = 0usize;
    let mut w = 1usize;
    let mut code: u8 = 1;
    for &b in input {
        if b == 0 {
            out[code_at] = code;
            code_at = w;
            w += 1;
            code = 1;
        } else {
            out[w] = b;
            w += 1;
            code += 1;
            if code == 0xFF {
                out[code_at] = code;
                code_at = w;
                w += 1;
                code = 1;
            }
        }
    }
    out[code_at] = code;
    Ok(w)
}

/// Decodes one COBS block (without its delimiter) into `out`. Returns the decoded length.
pub fn decode(input: &[u8], out: &mut [u8]) -> Result<usize, CobsError> {
    let mut r = 0usize;
    let mut w = 0usize;
    while r < input.len() {
        let code = input[r];
        if code == 0 {
            return Err(CobsError::ZeroByte);
        }
        r += 1;
        let run = usize::from(code) - 1;
        if r + run > input.len() {
            return Err(CobsError::Truncated);
        }
        for &b in &input[r..r + run] {
            if b == 0 {
                return Err(CobsError::ZeroByte);
            }
            if w >= out.len() {
                return Err(CobsError::OutputFull);
            }
            out[w] = b;
            w += 1;
        }
        r += run;
        if code != 0xFF && r < input.len() {
            if w >= out.len() {
                return Err(CobsError::OutputFull);
            }
            out[w] = 0;
            w += 1;
        }
    }
    Ok(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round(input: &[u8]) {
        let mut enc = [0u8; 600];
        let n = encode(input, &mut enc).unwrap();
        assert!(
            enc[..n].iter().all(|&b| b != 0),
            "no zero in {:?}",
            &enc[..n]
        );
        assert!(n <= max_encoded_len(input.len()));
        let mut dec = [0u8; 600];
        let m = decode(&enc[..n], &mut dec).unwrap();
        assert_eq!(&dec[..m], input);
    }

    #[test]
    fn known_vectors() {
        let mut enc = [0u8; 16];
        let n = encode(&[0x11, 0x22, 0x00, 0x33], &mut enc).unwrap();
        assert_eq!(&enc[..n], &[0x03, 0x11, 0x22, 0x02, 0x33]);
        let n = encode(&[0x00], &mut enc).unwrap();
        assert_eq!(&enc[..n], &[0x01, 0x01]);
        let n = encode(&[], &mut enc).unwrap();
        assert_eq!(&enc[..n], &[0x01]);
    }

    #[test]
    fn round_trips_including_long_runs() {
        round(&[]);
        round(&[0, 0, 0]);
        let long: [u8; 300] = core::array::from_fn(|i| (i % 255 + 1) as u8);
        round(&long);
        round(&long[..254]);
        round(&long[..253]);
        let mut z = long;
        z[254] = 0;
        round(&z);
    }

    #[test]
    fn bad_blocks_are_errors() {
        let mut out = [0u8; 16];
        assert_eq!(decode(&[0x05, 1, 2], &mut out), Err(CobsError::Truncated));
        assert_eq!(decode(&[0x02, 0], &mut out), Err(CobsError::ZeroByte));
        assert_eq!(decode(&[0x00], &mut out), Err(CobsError::ZeroByte));
        let mut tiny = [0u8; 1];
        assert_eq!(decode(&[0x03, 1, 2], &mut tiny), Err(CobsError::OutputFull));
        assert_eq!(encode(&[1, 2, 3], &mut tiny), Err(CobsError::OutputFull));
    }
}
