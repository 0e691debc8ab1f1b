//! CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final XOR), the
//! checksum of every frame. Table-free so that it fits the smallest firmware; the check
//! value for the ASCII bytes "123456789" is 0x29B1.

/// Parameters of CRC-16/CCITT-FALSE.
pub const POLY: u16 = 0x1021;
/// Initial register value.
pub const INIT: u16 = 0xFFFF;

/// Feeds `data` into a running CRC register `crc` (start with [`INIT`]).
pub fn update(mut crc: u16, data: &[u8]) -> u16 {
    for &b in data {
        crc ^= u16::from(b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ POLY
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// CRC-16/CCITT-FALSE of `data`.
pub fn crc16(data: &[u8]) -> u16 {
    update(INIT, data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_value_of_the_catalogue() {
        assert_eq!(crc16(b"123456789"), 0x29B1);
        assert_eq!(crc16(b""), 0xFFFF);
        // incremental == one-shot
        assert_eq!(update(crc16(b"1234"), b"56789"), 0x29B1);
    }

    #[test]
    fn every_single_bit_flip_changes_the_crc() {
        let msg = *b"spine frame payload";
        let good = crc16(&msg);
        for i in 0..msg.len() {
            for bit in 0..8 {
                let mut m = msg;
                m[i] ^= 1 << bit;
                assert_ne!(crc16(&m), good, "flip byte {i} bit {bit}");
            }
        }
    }
}
