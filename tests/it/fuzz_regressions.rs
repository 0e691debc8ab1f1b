//! Regression tests for inputs found by the cargo-fuzz targets in `fuzz/` (see
//! docs/fuzzing.md), one test per finding, with the input as a byte literal.

use std::io::{self, Read};

use spine::eventlog::{Damage, LogReader, MAX_DATA_LEN};

/// A reader over a byte slice that records the largest buffer it was asked to fill, which
/// is how much the log reader zero-filled ahead of the data.
struct Probe<'a> {
    data: &'a [u8],
    largest_request: usize,
}

impl Read for Probe<'_> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        self.largest_request = self.largest_request.max(buf.len());
        self.data.read(buf)
    }
}

/// fuzz target `eventlog`: a lone header claiming a 256 MiB (MAX_DATA_LEN) payload made
/// `LogReader` zero-fill a 256 MiB buffer before finding the file ends (~8 ms and 256 MiB
/// per 28-byte input). Growth is now bounded to 1 MiB per read.
#[test]
fn header_claiming_max_data_len_does_not_allocate_it() {
    // magic, eventnum 0, utime 0, channel length 1, data length 0x1000_0000, channel "A"
    let input: &[u8] = b"\xed\xa1\xda\x01\
        \x00\x00\x00\x00\x00\x00\x00\x00\
        \x00\x00\x00\x00\x00\x00\x00\x00\
        \x00\x00\x00\x01\
        \x10\x00\x00\x00\
        A";
    assert_eq!(u32::from_be_bytes([0x10, 0, 0, 0]) as usize, MAX_DATA_LEN);
    let mut probe = Probe {
        data: input,
        largest_request: 0,
    };
    let mut r = LogReader::new(&mut probe);
    let mut events = 0;
    for ev in r.by_ref() {
        assert!(ev.is_ok());
        events += 1;
    }
    assert_eq!(events, 0);
    assert_eq!(r.damage(), &[Damage::Truncated { offset: 0 }]);
    assert_eq!(r.offset(), input.len() as u64);
    drop(r);
    assert!(
        probe.largest_request <= (1 << 20) + (1 << 16),
        "reader asked for a {} byte read for a {} byte file",
        probe.largest_request,
        input.len()
    );
}
