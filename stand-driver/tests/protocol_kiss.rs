//! KISS / BLHeli_32 / AM32 telemetry specification: the documented example frame, CRC
//! synchronisation in a stream, and properties.
#![allow(clippy::unwrap_used)]

use proptest::prelude::*;
use stand_driver::protocol::kiss::{
    KissDecoder, KissError, KissTelemetry, decode_kiss_frame, encode_kiss, encode_kiss_frame,
};

const EXAMPLE: [u8; 10] = [0x1E, 0x06, 0x3C, 0x00, 0x7B, 0x00, 0x0A, 0x01, 0xF4, 0xA3];

fn example() -> KissTelemetry {
    KissTelemetry {
        temperature_c: 30.0,
        voltage_v: 15.96,
        current_a: 1.23,
        consumption_mah: 10.0,
        erpm: 50_000.0,
    }
}

#[test]
fn documented_example_decodes_and_encodes() {
    let t = decode_kiss_frame(&EXAMPLE).unwrap();
    assert_eq!(t.temperature_c, 30.0);
    assert!((t.voltage_v - 15.96).abs() < 1e-12);
    assert!((t.current_a - 1.23).abs() < 1e-12);
    assert_eq!(t.consumption_mah, 10.0);
    assert_eq!(t.erpm, 50_000.0);
    assert_eq!(encode_kiss_frame(&example()), EXAMPLE);
}

#[test]
fn corrupted_example_is_rejected() {
    let mut f = EXAMPLE;
    f[4] ^= 0x01;
    assert!(matches!(
        decode_kiss_frame(&f),
        Err(KissError::Crc { expected: 0xA3, .. })
    ));
}

#[test]
fn stream_locks_after_garbage_and_survives_a_corrupted_frame() {
    let mut stream = vec![0xFF, 0x13, 0x00, 0x42, 0x7B];
    for _ in 0..3 {
        stream.extend_from_slice(&EXAMPLE);
    }
    let mut bad = EXAMPLE;
    bad[2] ^= 0x40;
    stream.extend_from_slice(&bad);
    for _ in 0..3 {
        stream.extend_from_slice(&EXAMPLE);
    }
    for chunk in 1..=stream.len() {
        let mut dec = KissDecoder::new();
        let mut got = 0;
        for piece in stream.chunks(chunk) {
            dec.push(piece);
            got += dec
                .by_ref()
                .filter(|t| *t == decode_kiss_frame(&EXAMPLE).unwrap())
                .count();
        }
        // The last frame has no confirming successor but the decoder is locked by then.
        assert_eq!(got, 6, "chunk {chunk}");
        assert!(dec.is_locked());
        assert_eq!(dec.rejected_bytes(), 5 + 10, "chunk {chunk}");
    }
}

#[test]
fn unlocked_decoder_waits_for_a_confirming_frame() {
    let mut dec = KissDecoder::new();
    dec.push(&EXAMPLE);
    assert_eq!(dec.next_telemetry(), None);
    dec.push(&EXAMPLE);
    assert_eq!(dec.by_ref().count(), 2);

    let mut single = KissDecoder::without_confirmation();
    single.push(&EXAMPLE);
    assert_eq!(
        single.next_telemetry(),
        Some(decode_kiss_frame(&EXAMPLE).unwrap())
    );
}

#[test]
fn all_zero_line_never_locks() {
    let mut dec = KissDecoder::without_confirmation();
    dec.push(&[0u8; 100]);
    assert_eq!(dec.next_telemetry(), None);
    assert!(!dec.is_locked());
}

fn arb_telemetry() -> impl Strategy<Value = KissTelemetry> {
    (
        0u8..=255,
        0u16..=65535,
        0u16..=65535,
        0u16..=65535,
        0u16..=65535,
    )
        .prop_map(|(t, v, c, m, e)| KissTelemetry {
            temperature_c: f64::from(t),
            voltage_v: f64::from(v) / 100.0,
            current_a: f64::from(c) / 100.0,
            consumption_mah: f64::from(m),
            erpm: f64::from(e) * 100.0,
        })
}

proptest! {
    /// Values on the wire's grid survive encode → decode exactly (to f64 rounding).
    #[test]
    fn round_trip(t in arb_telemetry()) {
        let d = decode_kiss_frame(&encode_kiss_frame(&t)).unwrap();
        prop_assert_eq!(d.temperature_c, t.temperature_c);
        prop_assert!((d.voltage_v - t.voltage_v).abs() < 1e-9);
        prop_assert!((d.current_a - t.current_a).abs() < 1e-9);
        prop_assert_eq!(d.consumption_mah, t.consumption_mah);
        prop_assert_eq!(d.erpm, t.erpm);
    }

    /// A stream of frames behind arbitrary garbage, split anywhere: never panics, and once
    /// locked every frame comes out.
    #[test]
    fn frames_behind_garbage(
        ts in prop::collection::vec(arb_telemetry(), 4..20),
        junk in prop::collection::vec(any::<u8>(), 0..40),
        chunk in 1usize..64,
    ) {
        let mut stream = junk.clone();
        for t in &ts {
            encode_kiss(t, &mut stream);
        }
        let mut dec = KissDecoder::new();
        let mut got = Vec::new();
        for piece in stream.chunks(chunk) {
            dec.push(piece);
            got.extend(dec.by_ref());
        }
        // Garbage can fake a locked pair of windows (p = 1/65536 per junk offset) that runs
        // at most into the second real frame; from the third on every frame must come out,
        // complete and in order.
        let want: Vec<KissTelemetry> = ts.iter().map(|t| decode_kiss_frame(&encode_kiss_frame(t)).unwrap()).collect();
        let tail = &want[2..];
        prop_assert!(got.len() >= tail.len());
        prop_assert_eq!(&got[got.len() - tail.len()..], tail);
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        let mut dec = KissDecoder::without_confirmation();
        dec.push(&bytes);
        for t in dec.by_ref() {
            prop_assert!(t.temperature_c >= 0.0 && t.erpm >= 0.0);
        }
        let _ = decode_kiss_frame(&bytes);
    }
}
