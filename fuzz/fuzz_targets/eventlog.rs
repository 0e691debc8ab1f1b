//! Fuzz target for `spine_eventlog::LogReader`: arbitrary bytes read to the end (with and
//! without resync) must never panic or loop forever, and the reader must never report more
//! events, or more event bytes, than the input could hold (each event is a 28-byte header
//! plus a non-empty channel plus its data), nor an offset past the end.
#![no_main]

use libfuzzer_sys::fuzz_target;
use spine_eventlog::{LogReader, HEADER_LEN};

fn read_all(data: &[u8], resync: bool) {
    let mut r = LogReader::new(data).resync(resync);
    let mut events = 0usize;
    let mut event_bytes = 0usize;
    let mut last_offset = 0u64;
    while let Some(ev) = r.next() {
        let ev = ev.expect("reading from a slice cannot fail with an I/O error");
        events += 1;
        assert!(!ev.channel.is_empty(), "an event with an empty channel");
        event_bytes += HEADER_LEN + ev.channel.len() + ev.data.len();
        assert!(
            events <= data.len() / (HEADER_LEN + 1),
            "{events} events from {} bytes",
            data.len()
        );
        assert!(
            event_bytes <= data.len(),
            "{event_bytes} event bytes from {}",
            data.len()
        );
        assert!(r.offset() >= last_offset, "offset went backwards");
        last_offset = r.offset();
        assert!(last_offset <= data.len() as u64, "offset past the end");
    }
    assert!(r.offset() <= data.len() as u64, "final offset past the end");
    if resync {
        // With resync, the whole input is accounted for.
        assert_eq!(r.offset(), data.len() as u64, "resync reader stopped early");
    }
    // Damage offsets lie inside the input.
    for d in r.damage() {
        match *d {
            spine_eventlog::Damage::Truncated { offset } => assert!(offset < data.len() as u64),
            spine_eventlog::Damage::Garbage { offset, skipped } => {
                assert!(offset.saturating_add(skipped) <= data.len() as u64)
            }
        }
    }
}

fuzz_target!(|data: &[u8]| {
    read_all(data, true);
    read_all(data, false);
});
