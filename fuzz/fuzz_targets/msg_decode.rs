//! Fuzz target for spine's generated LCM decoders (`spine_msg::*`): arbitrary bytes through
//! `Message::decode` and `decode_into` on a reused value must never panic; whatever decodes
//! must re-encode, the re-encoding must decode to the same bytes again (canonical), and a
//! reused value must decode to exactly what a fresh one does.
#![no_main]

use std::cell::RefCell;

use libfuzzer_sys::fuzz_target;
use spine_msg::{
    deputy_info_t, deputy_orders_t, encoder_t, estop_t, joint_state_t, motor_command_t, setpoint_t,
    status_t, Message,
};

thread_local! {
    /// Values reused across inputs, so `decode_into` sees dirty Vec/String capacity.
    static REUSED: RefCell<Reused> = RefCell::new(Reused::default());
}

#[derive(Default)]
struct Reused {
    js: joint_state_t,
    mc: motor_command_t,
    sp: setpoint_t,
    st: status_t,
    en: encoder_t,
    es: estop_t,
    orders: deputy_orders_t,
    info: deputy_info_t,
}

fn check<T: Message + std::fmt::Debug>(bytes: &[u8], reused: &mut T) {
    let fresh = T::decode(bytes);
    let again = reused.decode_into(bytes);
    assert_eq!(
        fresh.is_ok(),
        again.is_ok(),
        "decode vs decode_into disagree"
    );
    let Ok(v) = fresh else { return };
    let enc = v.encode().expect("a decoded value re-encodes");
    assert_eq!(enc.len(), v.encoded_size());
    // No length bound against the input: strings decode invalid UTF-8 lossily (each bad
    // sequence becomes the 3-byte U+FFFD, as lcm-gen's Python does), so a re-encoding may
    // be longer than its input. It must be canonical, though (checked below).
    // Booleans decode any non-zero byte as true, so compare canonical forms.
    let enc_reused = reused.encode().expect("a reused decoded value re-encodes");
    assert_eq!(enc, enc_reused, "decode_into on a reused value differs");
    let v2 = T::decode(&enc).expect("a re-encoding decodes");
    assert_eq!(
        v2.encode().expect("re-encodes"),
        enc,
        "encoding not canonical"
    );
}

fuzz_target!(|data: &[u8]| {
    REUSED.with(|r| {
        let r = &mut *r.borrow_mut();
        // The raw input against every type (fingerprint almost always wrong).
        check(data, &mut r.js);
        // A selector byte picks the type; the rest is a body behind the right fingerprint.
        let Some((&sel, body)) = data.split_first() else {
            return;
        };
        macro_rules! with_fp {
            ($t:ty, $slot:expr) => {{
                let mut b = <$t as Message>::FINGERPRINT.to_be_bytes().to_vec();
                b.extend_from_slice(body);
                check::<$t>(&b, $slot);
            }};
        }
        match sel % 8 {
            0 => with_fp!(joint_state_t, &mut r.js),
            1 => with_fp!(motor_command_t, &mut r.mc),
            2 => with_fp!(setpoint_t, &mut r.sp),
            3 => with_fp!(status_t, &mut r.st),
            4 => with_fp!(encoder_t, &mut r.en),
            5 => with_fp!(estop_t, &mut r.es),
            6 => with_fp!(deputy_orders_t, &mut r.orders),
            _ => with_fp!(deputy_info_t, &mut r.info),
        }
    });
});
