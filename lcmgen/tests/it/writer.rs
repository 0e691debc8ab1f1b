//! The encode runtime on its own: `Writer`'s array writers (four elements per step, with
//! every remainder length) give the bytes of `to_be_bytes` one element after another,
//! strings and byte arrays go out as LCM writes them, the scalar `put_*` write at their
//! offsets, and taking more bytes than a writer has left panics (a `Message` impl bug,
//! never a property of the value).

use spine_lcmgen::runtime::{self, Writer};

/// `put` into a writer over exactly `expected.len()` bytes gives `expected` and fills it.
fn writes(expected: &[u8], put: impl FnOnce(&mut Writer<'_>)) {
    let mut buf = vec![0xA5; expected.len()];
    let mut w = Writer::new(&mut buf);
    put(&mut w);
    assert_eq!(w.remaining(), 0, "filled");
    assert_eq!(buf, expected);
}

macro_rules! array_case {
    ($put:ident, $t:ty, $vals:expr) => {{
        let all: Vec<$t> = $vals;
        // 0..=9 elements: no quad, quads with remainders 0, 1, 2 and 3
        for n in 0..=all.len() {
            let v = &all[..n];
            let expected: Vec<u8> = v.iter().flat_map(|x| x.to_be_bytes()).collect();
            writes(&expected, |w| w.$put(v));
        }
    }};
}

#[test]
fn array_writers_match_to_be_bytes_for_every_length() {
    array_case!(
        put_i16s,
        i16,
        vec![1, -2, i16::MIN, i16::MAX, 0x1234, -0x1234, 7, 8, 9]
    );
    array_case!(
        put_i32s,
        i32,
        vec![1, -2, i32::MIN, i32::MAX, 0x1234_5678, -5, 7, 8, 9]
    );
    array_case!(
        put_i64s,
        i64,
        vec![
            1,
            -2,
            i64::MIN,
            i64::MAX,
            0x0102_0304_0506_0708,
            -5,
            7,
            8,
            9
        ]
    );
    array_case!(
        put_f32s,
        f32,
        vec![
            0.5,
            -1.25,
            f32::MIN_POSITIVE,
            f32::INFINITY,
            1e-40,
            -0.0,
            3.0,
            4.0,
            5.0
        ]
    );
    array_case!(
        put_f64s,
        f64,
        vec![
            0.25,
            -0.5,
            f64::MAX,
            f64::NEG_INFINITY,
            5e-324,
            -0.0,
            1.0,
            2.0,
            3.0
        ]
    );
}

#[test]
fn nan_payloads_are_kept_bit_exact() {
    let v = [
        f64::from_bits(0x7ff8_0000_dead_beef),
        f64::from_bits(0xfff0_0000_0000_0001),
    ];
    let expected: Vec<u8> = v.iter().flat_map(|x| x.to_bits().to_be_bytes()).collect();
    writes(&expected, |w| w.put_f64s(&v));
    let f = [f32::from_bits(0x7fc0_1234)];
    writes(&0x7fc0_1234u32.to_be_bytes(), |w| w.put_f32s(&f));
}

#[test]
fn strings_bytes_and_byte_sized_arrays() {
    writes(&[0, 0, 0, 4, b'a', b'b', b'c', 0], |w| w.put_string("abc"));
    writes(&[0, 0, 0, 1, 0], |w| w.put_string(""));
    writes(&[1, 2, 255], |w| w.put_bytes(&[1, 2, 255]));
    writes(&[0xff, 0x80, 0x7f], |w| w.put_i8s(&[-1, i8::MIN, i8::MAX]));
    writes(&[1, 0, 1], |w| w.put_bools(&[true, false, true]));
    assert!(runtime::check_str("t.s", "abc").is_ok());
}

#[test]
fn scalars_go_to_their_offsets_in_a_chunk() {
    let mut expected = vec![0u8; 28];
    expected[0] = 0xfe;
    expected[1..3].copy_from_slice(&(-2i16).to_be_bytes());
    expected[3..7].copy_from_slice(&7i32.to_be_bytes());
    expected[7..15].copy_from_slice(&(-9i64).to_be_bytes());
    expected[15] = 1;
    expected[16..20].copy_from_slice(&1.5f32.to_be_bytes());
    expected[20..28].copy_from_slice(&(-0.75f64).to_be_bytes());
    writes(&expected, |w| {
        let h = w.take_array::<28>();
        runtime::put_i8(h, 0, -2);
        runtime::put_i16(h, 1, -2);
        runtime::put_i32(h, 3, 7);
        runtime::put_i64(h, 7, -9);
        runtime::put_bool(h, 15, true);
        runtime::put_f32(h, 16, 1.5);
        runtime::put_f64(h, 20, -0.75);
    });
}

#[test]
#[should_panic(expected = "bytes to write but")]
fn taking_more_than_is_left_panics() {
    let mut buf = [0u8; 12];
    let mut w = Writer::new(&mut buf);
    w.put_f64s(&[1.0, 2.0]);
}
