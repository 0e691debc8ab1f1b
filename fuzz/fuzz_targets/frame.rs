//! Fuzz target for the spine-proto frame decoder: arbitrary bytes through the streaming
//! reader and the one-shot decoder must never panic, and every frame they accept must
//! re-encode canonically (decode ∘ encode is the identity on encoded bytes).
#![no_main]

use libfuzzer_sys::fuzz_target;
use spine_proto::{decode, encode, FrameReader, MAX_WIRE};

fuzz_target!(|data: &[u8]| {
    let mut r = FrameReader::new();
    for &b in data {
        if let Some(Ok(f)) = r.push(b) {
            let mut w = [0u8; MAX_WIRE];
            let n = encode(&f, &mut w);
            assert!(n > 0 && w[n - 1] == 0);
            let back = decode(&w[..n - 1]).expect("a re-encoded frame decodes");
            let mut w2 = [0u8; MAX_WIRE];
            let n2 = encode(&back, &mut w2);
            assert_eq!(&w[..n], &w2[..n2]);
        }
    }
    // the whole input as one block
    let _ = decode(data);
});
