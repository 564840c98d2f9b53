//! VESC codec specification: golden frames from `vesc-protocol.md`, the `vesc` crate as an
//! independent oracle, firmware-dependent reply lengths, streaming resync and proptests.
#![allow(clippy::unwrap_used)]

use proptest::prelude::*;
use stand_driver::protocol::vesc::{
    Command, Decoded, FaultCode, FrameDecoder, FrameError, FwVersion, Reply, Values,
    decode_command, decode_frame, decode_reply, encode_command, encode_frame, encode_reply, fields,
};

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).unwrap())
        .collect()
}

fn frame_of(cmd: &Command) -> Vec<u8> {
    let mut out = Vec::new();
    encode_command(cmd, &mut out);
    out
}

fn reply_frame(reply: &Reply) -> Vec<u8> {
    let mut out = Vec::new();
    encode_reply(reply, &mut out);
    out
}

fn payload_of(frame: &[u8]) -> &[u8] {
    match decode_frame(frame) {
        Decoded::Frame { payload, consumed } => {
            assert_eq!(consumed, frame.len(), "one frame exactly");
            payload
        }
        other => panic!("not a frame: {other:?}"),
    }
}

/// Every row of the golden-frame table, both ways (encode gives the bytes, the bytes decode
/// to the command).
#[test]
fn golden_command_frames() {
    let rows = [
        (Command::FwVersion, "02 01 00 00 00 03"),
        (Command::GetValues, "02 01 04 40 84 03"),
        (Command::Alive, "02 01 1E F3 FF 03"),
        (Command::SetDuty(0.1), "02 05 05 00 00 27 10 AE 17 03"),
        (Command::SetRpm(10000), "02 05 08 00 00 27 10 8F 6D 03"),
        (Command::SetCurrent(5.0), "02 05 06 00 00 13 88 8B 25 03"),
        (
            Command::GetValuesSelective { mask: 0x0000_8188 },
            "02 05 32 00 00 81 88 70 44 03",
        ),
    ];
    for (cmd, golden) in rows {
        let golden = hex(golden);
        assert_eq!(frame_of(&cmd), golden, "{cmd:?}");
        assert_eq!(decode_command(payload_of(&golden)).unwrap(), cmd);
    }
}

#[test]
fn golden_selective_reply() {
    let golden = hex("02 0B 32 00 00 01 80 00 00 04 D2 01 B0 E6 31 03");
    let values = Values {
        erpm: 1234,
        v_in_v: 43.2,
        ..Values::default()
    };
    let reply = Reply::ValuesSelective {
        mask: 0x180,
        values,
    };
    assert_eq!(reply_frame(&reply), golden);
    let Reply::ValuesSelective { mask, values } = decode_reply(payload_of(&golden)).unwrap() else {
        panic!("wrong reply kind");
    };
    assert_eq!(mask, 0x180);
    assert_eq!(values.present, fields::ERPM | fields::V_IN);
    assert!(values.has(fields::ERPM | fields::V_IN));
    assert!(!values.has(fields::AVG_INPUT_CURRENT));
    assert_eq!(values.erpm, 1234);
    assert!((values.v_in_v - 43.2).abs() < 1e-12);
    assert_eq!(values.avg_input_current_a, 0.0);
}

#[test]
fn other_commands_encode_their_arguments() {
    assert_eq!(
        frame_of(&Command::SetCurrentBrake(-2.5)),
        {
            let mut f = Vec::new();
            encode_frame(&[7, 0xFF, 0xFF, 0xF6, 0x3C], &mut f);
            f
        },
        "−2500 mA"
    );
    let estop = frame_of(&Command::MotorEstop { ms: 500 });
    assert_eq!(payload_of(&estop), &[159, 0x01, 0xF4]);
    // Truncation like a C cast: 1.005 A × 1000 = 1004.99999… → 1004 mA, −1.005 → −1004.
    assert_eq!(
        payload_of(&frame_of(&Command::SetCurrent(1.005))),
        &[6, 0, 0, 0x03, 0xEC]
    );
    assert_eq!(
        payload_of(&frame_of(&Command::SetCurrent(-1.005))),
        &[6, 0xFF, 0xFF, 0xFC, 0x14]
    );
}

#[test]
fn command_decoding_errors_name_the_problem() {
    use stand_driver::protocol::vesc::DecodeError;
    assert_eq!(decode_command(&[]), Err(DecodeError::Empty));
    assert_eq!(
        decode_command(&[99]),
        Err(DecodeError::UnknownCommand { id: 99 })
    );
    let err = decode_command(&[5, 0, 0]).unwrap_err();
    assert_eq!(
        err,
        DecodeError::Truncated {
            field: "SET_DUTY duty",
            offset: 1,
            len: 3
        }
    );
    assert!(err.to_string().contains("SET_DUTY duty"));
    assert_eq!(decode_reply(&[8]), Err(DecodeError::UnknownReply { id: 8 }));
}

fn sample_values() -> Values {
    Values {
        temp_fet_c: 41.3,
        temp_motor_c: -5.7,
        avg_motor_current_a: 23.45,
        avg_input_current_a: -1.5,
        avg_id_a: 0.12,
        avg_iq_a: 23.4,
        duty: 0.517,
        erpm: 98_765,
        v_in_v: 48.7,
        amp_hours: 1.2345,
        amp_hours_charged: 0.0101,
        watt_hours: 60.5,
        watt_hours_charged: 0.25,
        tachometer: -12_345_678,
        tachometer_abs: 45_678_901,
        fault: FaultCode::OverTempMotor,
        pid_pos_deg: 123.456_789,
        controller_id: 17,
        temp_mos_c: [40.1, 40.9, 39.8],
        avg_vd_v: -1.234,
        avg_vq_v: 20.5,
        has_timeout: true,
        kill_sw_active: false,
        present: fields::ALL,
    }
}

fn close(a: f64, b: f32, resolution: f64) -> bool {
    (a - f64::from(b)).abs() <= resolution + 1e-6 * a.abs()
}

/// The `vesc` crate, written independently, decodes our device-side GET_VALUES reply to the
/// same values.
#[test]
fn oracle_decodes_our_full_values_reply() {
    let v = sample_values();
    let frame = reply_frame(&Reply::Values(v));
    assert_eq!(frame.len(), 74 + 5, "firmware 6/7 reply: 74-byte payload");
    let (consumed, reply) = vesc::decode(&frame).unwrap();
    assert_eq!(consumed, frame.len());
    let vesc::CommandReply::GetValues(o) = reply else {
        panic!("oracle saw {reply:?}");
    };
    assert!(close(v.temp_fet_c, o.temp_mosfet, 0.1));
    assert!(close(v.temp_motor_c, o.temp_motor, 0.1));
    assert!(close(v.avg_motor_current_a, o.avg_current_motor, 0.01));
    assert!(close(v.avg_input_current_a, o.avg_current_input, 0.01));
    assert!(close(v.avg_id_a, o.avg_current_d, 0.01));
    assert!(close(v.avg_iq_a, o.avg_current_q, 0.01));
    assert!(close(v.duty, o.duty_cycle, 0.001));
    assert_eq!(o.rpm, v.erpm as f32);
    assert!(close(v.v_in_v, o.voltage_in, 0.1));
    assert!(close(v.amp_hours, o.amp_hours, 1e-4));
    assert!(close(v.amp_hours_charged, o.amp_hours_charged, 1e-4));
    assert!(close(v.watt_hours, o.watt_hours, 1e-4));
    assert!(close(v.watt_hours_charged, o.watt_hours_charged, 1e-4));
    assert_eq!(o.tachometer, v.tachometer);
    assert_eq!(o.tachometer_abs, v.tachometer_abs);
    assert_eq!(o.fault_code, vesc::FaultCode::OverTempMotor);
    assert!(close(v.pid_pos_deg, o.pid_pos, 1e-6));
    assert_eq!(o.controller_id, 17);
    assert!(close(v.temp_mos_c[0], o.temp_mosfet1, 0.1));
    assert!(close(v.temp_mos_c[1], o.temp_mosfet2, 0.1));
    assert!(close(v.temp_mos_c[2], o.temp_mosfet3, 0.1));
    assert!(close(v.avg_vd_v, o.avg_voltage_d, 0.001));
    assert!(close(v.avg_vq_v, o.avg_voltage_q, 0.001));
    assert_eq!(o.status, 0b01);
}

#[test]
fn oracle_decodes_our_selective_reply() {
    let v = sample_values();
    let mask = fields::ERPM | fields::V_IN | fields::AVG_INPUT_CURRENT | fields::STATUS;
    let frame = reply_frame(&Reply::ValuesSelective { mask, values: v });
    let (_, reply) = vesc::decode(&frame).unwrap();
    let vesc::CommandReply::GetValuesSelective(o) = reply else {
        panic!("oracle saw {reply:?}");
    };
    assert_eq!(o.rpm, 98_765.0);
    assert!(close(48.7, o.voltage_in, 0.1));
    assert!(close(-1.5, o.avg_current_input, 0.01));
    assert_eq!(o.status, 1);
    // Unselected fields were not sent.
    assert_eq!(o.temp_mosfet, 0.0);
    assert_eq!(o.tachometer, 0);
}

#[test]
fn oracle_decodes_our_fw_version_reply() {
    let fw = FwVersion {
        major: 6,
        minor: 5,
        hw_name: "60_MK6".into(),
        uuid: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12],
        pairing_done: true,
        test_version: 0,
        hw_type: 0,
        custom_config_num: 1,
        has_phase_filters: true,
        qml_hw: 0,
        qml_app: 0,
        nrf_flags: 0,
        fw_name: "thrustlab-emu".into(),
        hw_crc: 0xDEAD_BEEF,
    };
    let frame = reply_frame(&Reply::FwVersion(fw.clone()));
    let (_, reply) = vesc::decode(&frame).unwrap();
    let vesc::CommandReply::FwVersion(o) = reply else {
        panic!("oracle saw {reply:?}");
    };
    assert_eq!((o.major, o.minor), (6, 5));
    assert_eq!(o.hw_name(), Some("60_MK6"));
    assert_eq!(o.fw_name(), Some("thrustlab-emu"));
    assert_eq!(o.uuid, fw.uuid);
    assert!(o.pairing_done && o.has_phase_filters);
    assert_eq!(o.custom_config_num, 1);
    assert_eq!(o.hw_crc, 0xDEAD_BEEF);
    // And ours reads it back unchanged.
    assert_eq!(
        decode_reply(payload_of(&frame)).unwrap(),
        Reply::FwVersion(fw)
    );
}

/// Older firmware sends a shorter FW_VERSION reply; the absent fields read as defaults.
#[test]
fn short_fw_version_reply_decodes() {
    let mut payload = vec![0, 3, 40];
    payload.extend_from_slice(b"410\0");
    payload.extend_from_slice(&[9; 12]);
    let Reply::FwVersion(fw) = decode_reply(&payload).unwrap() else {
        panic!()
    };
    assert_eq!((fw.major, fw.minor, fw.hw_name.as_str()), (3, 40, "410"));
    assert_eq!(fw.uuid, [9; 12]);
    assert_eq!((fw.fw_name.as_str(), fw.hw_crc), ("", 0));
    assert_eq!(
        decode_reply(&[0, 2, 18]).unwrap(),
        Reply::FwVersion(FwVersion {
            major: 2,
            minor: 18,
            ..FwVersion::default()
        })
    );
    assert!(
        decode_reply(&[0, 3, 40, b'4', b'1']).is_err(),
        "unterminated name"
    );
    assert!(
        decode_reply(&[0, 3, 40, 0, 1, 2, 3]).is_err(),
        "uuid cut short"
    );
}

/// Commands the oracle encodes decode with our device side.
#[test]
fn oracle_commands_decode_with_ours() {
    let cases: [(vesc::Command, Command); 9] = [
        (vesc::Command::FwVersion, Command::FwVersion),
        (vesc::Command::GetValues, Command::GetValues),
        (vesc::Command::Alive, Command::Alive),
        (vesc::Command::SetDuty(-0.25), Command::SetDuty(-0.25)),
        (vesc::Command::SetCurrent(12.5), Command::SetCurrent(12.5)),
        (
            vesc::Command::SetCurrentBrake(3.0),
            Command::SetCurrentBrake(3.0),
        ),
        (vesc::Command::SetRpm(-15_000), Command::SetRpm(-15_000)),
        (
            vesc::Command::GetValuesSelective(vesc::ValuesMask::RPM | vesc::ValuesMask::VOLTAGE_IN),
            Command::GetValuesSelective {
                mask: fields::ERPM | fields::V_IN,
            },
        ),
        (
            vesc::Command::MotorEstop(250),
            Command::MotorEstop { ms: 250 },
        ),
    ];
    for (theirs, ours) in cases {
        let mut buf = [0u8; 64];
        let n = vesc::encode(theirs, &mut buf).unwrap();
        let mut dec = FrameDecoder::new();
        dec.push(&buf[..n]);
        let payload = dec.next_frame().expect("oracle frame is valid");
        assert_eq!(decode_command(payload).unwrap(), ours);
        // Byte-identical to our encoding.
        assert_eq!(frame_of(&ours), &buf[..n]);
    }
}

/// Firmware 3.x/5.x/6.x+ GET_VALUES replies differ in length; all decode, and `present` says
/// which fields were there.
#[test]
fn firmware_reply_lengths() {
    let v = sample_values();
    for (present, len) in [(fields::ALL, 74), (fields::FW5, 73), (fields::FW3, 65)] {
        assert_eq!(fields::payload_len(present), len);
        let frame = reply_frame(&Reply::Values(Values { present, ..v }));
        let payload = payload_of(&frame);
        assert_eq!(payload.len(), len);
        let Reply::Values(d) = decode_reply(payload).unwrap() else {
            panic!()
        };
        assert_eq!(d.present, present, "{len}-byte reply");
        assert_eq!(d.erpm, v.erpm);
        assert_eq!(d.fault, FaultCode::OverTempMotor);
        if present & fields::STATUS == 0 {
            assert!(!d.has_timeout, "absent status reads as false");
        }
        if present & fields::AVG_VQ == 0 {
            assert_eq!(d.avg_vq_v, 0.0, "absent field reads as 0");
        }
    }
    // A reply cut inside a field is an error, not a silent zero.
    let frame = reply_frame(&Reply::Values(v));
    let payload = payload_of(&frame);
    assert!(decode_reply(&payload[..72]).is_err());
    // Newer firmware appending fields still decodes.
    let mut longer = payload.to_vec();
    longer.extend_from_slice(&[0xAA; 8]);
    assert_eq!(
        decode_reply(&longer).unwrap(),
        decode_reply(payload).unwrap()
    );
}

#[test]
fn golden_frame_in_chunks_of_every_size() {
    let golden = hex("02 0B 32 00 00 01 80 00 00 04 D2 01 B0 E6 31 03");
    let stream: Vec<u8> = golden
        .iter()
        .copied()
        .cycle()
        .take(golden.len() * 3)
        .collect();
    for chunk in 1..=stream.len() {
        let mut dec = FrameDecoder::new();
        let mut got = Vec::new();
        for piece in stream.chunks(chunk) {
            dec.push(piece);
            while let Some(p) = dec.next_payload() {
                got.push(p);
            }
        }
        assert_eq!(got.len(), 3, "chunk size {chunk}");
        assert!(got.iter().all(|p| p[..] == golden[2..13]));
        assert_eq!(dec.rejected_bytes(), 0);
    }
}

#[test]
fn garbage_and_a_corrupted_frame_do_not_hide_good_frames() {
    let alive = frame_of(&Command::Alive);
    let duty = frame_of(&Command::SetDuty(0.5));
    let mut corrupted = frame_of(&Command::SetRpm(4000));
    corrupted[4] ^= 0x10;
    // Junk that looks like starts of frames: short length then bad stop, 16-bit length too
    // long, zero length, 16-bit length below 256.
    let mut stream = vec![0x02, 0x03, 0xFF, 0x02, 0x00, 0x03, 0x00, 0x10];
    stream.extend_from_slice(&alive);
    stream.extend_from_slice(&[0x02, 0x05, 0x99]);
    stream.extend_from_slice(&corrupted);
    stream.extend_from_slice(&duty);
    stream.extend_from_slice(&[0x03, 0x02]);

    let mut dec = FrameDecoder::new();
    dec.push(&stream);
    let cmds: Vec<Command> = dec.by_ref().map(|p| decode_command(&p).unwrap()).collect();
    assert_eq!(cmds, [Command::Alive, Command::SetDuty(0.5)]);
    assert!(dec.rejected_bytes() >= 8 + 3 + corrupted.len() as u64 - 1);
    assert_eq!(
        dec.pending(),
        2,
        "the trailing 03 02 may still start a frame"
    );
    assert!(dec.last_error().is_some());
}

/// A junk 16-bit header with a plausible length holds decoding until that many bytes have
/// arrived (as in the firmware), then costs one byte and the frames behind it come out.
#[test]
fn a_plausible_junk_header_only_delays_frames() {
    let alive = frame_of(&Command::Alive);
    let mut dec = FrameDecoder::new();
    dec.push(&[0x03, 0x01, 0x00]);
    for _ in 0..40 {
        dec.push(&alive);
    }
    assert_eq!(
        dec.next_payload(),
        None,
        "243 bytes: waiting for the 262-byte candidate"
    );
    for _ in 0..4 {
        dec.push(&alive);
    }
    assert_eq!(dec.by_ref().count(), 44);
    assert_eq!(dec.rejected_bytes(), 3);
}

#[test]
fn a_corrupted_crc_is_reported() {
    let mut f = frame_of(&Command::GetValues);
    f[3] ^= 1;
    assert!(matches!(
        decode_frame(&f),
        Decoded::Rejected(FrameError::Crc { .. })
    ));
}

// ---------------------------------------------------------------------------------------
// Properties

fn arb_command() -> impl Strategy<Value = Command> {
    prop_oneof![
        Just(Command::FwVersion),
        Just(Command::GetValues),
        Just(Command::Alive),
        any::<u32>().prop_map(|mask| Command::GetValuesSelective { mask }),
        (-1.0..=1.0f64).prop_map(Command::SetDuty),
        (-2000.0..2000.0f64).prop_map(Command::SetCurrent),
        (0.0..2000.0f64).prop_map(Command::SetCurrentBrake),
        any::<i32>().prop_map(Command::SetRpm),
        any::<u16>().prop_map(|ms| Command::MotorEstop { ms }),
    ]
}

fn arb_values() -> impl Strategy<Value = Values> {
    let temps = (
        -3000.0..3000.0f64,
        -3000.0..3000.0f64,
        prop::array::uniform3(-3000.0..3000.0f64),
    );
    let currents = prop::array::uniform4(-1e6..1e6f64);
    let misc = (
        -30.0..30.0f64,
        any::<i32>(),
        0.0..3000.0f64,
        prop::array::uniform4(-2e5..2e5f64),
        any::<(i32, i32, u8, u8)>(),
        -2000.0..2000.0f64,
        prop::array::uniform2(-1e6..1e6f64),
        any::<(bool, bool)>(),
    );
    (temps, currents, misc).prop_map(
        |(
            (tf, tm, tmos),
            [im, ii, id, iq],
            (duty, erpm, vin, e, (t, ta, f, cid), pp, [vd, vq], (to, ks)),
        )| Values {
            temp_fet_c: tf,
            temp_motor_c: tm,
            avg_motor_current_a: im,
            avg_input_current_a: ii,
            avg_id_a: id,
            avg_iq_a: iq,
            duty,
            erpm,
            v_in_v: vin,
            amp_hours: e[0],
            amp_hours_charged: e[1],
            watt_hours: e[2],
            watt_hours_charged: e[3],
            tachometer: t,
            tachometer_abs: ta,
            fault: FaultCode::from_u8(f),
            pid_pos_deg: pp,
            controller_id: cid,
            temp_mos_c: tmos,
            avg_vd_v: vd,
            avg_vq_v: vq,
            has_timeout: to,
            kill_sw_active: ks,
            present: fields::ALL,
        },
    )
}

/// Truncation toward zero: the decoded value is within one resolution step of the original
/// and never further from zero.
fn truncated(orig: f64, decoded: f64, scale: f64) -> bool {
    let eps = 1e-9 * orig.abs().max(1.0);
    (orig - decoded).abs() < 1.0 / scale + eps && decoded.abs() <= orig.abs() + eps
}

fn values_match(orig: &Values, d: &Values, mask: u32) -> Result<(), TestCaseError> {
    let f = |bit: u32| mask & bit != 0;
    // (mask bit, the field as sent, as decoded, its scale on the wire)
    let field = |bit: u32, get: fn(&Values) -> f64, scale: f64| (bit, get(orig), get(d), scale);
    let checks: [_; 16] = [
        field(fields::TEMP_FET, |v| v.temp_fet_c, 10.0),
        field(fields::TEMP_MOTOR, |v| v.temp_motor_c, 10.0),
        field(fields::AVG_MOTOR_CURRENT, |v| v.avg_motor_current_a, 100.0),
        field(fields::AVG_INPUT_CURRENT, |v| v.avg_input_current_a, 100.0),
        field(fields::AVG_ID, |v| v.avg_id_a, 100.0),
        field(fields::AVG_IQ, |v| v.avg_iq_a, 100.0),
        field(fields::DUTY, |v| v.duty, 1000.0),
        field(fields::V_IN, |v| v.v_in_v, 10.0),
        field(fields::AMP_HOURS, |v| v.amp_hours, 1e4),
        field(fields::AMP_HOURS_CHARGED, |v| v.amp_hours_charged, 1e4),
        field(fields::WATT_HOURS, |v| v.watt_hours, 1e4),
        field(fields::WATT_HOURS_CHARGED, |v| v.watt_hours_charged, 1e4),
        field(fields::PID_POS, |v| v.pid_pos_deg, 1e6),
        field(fields::AVG_VD, |v| v.avg_vd_v, 1000.0),
        field(fields::AVG_VQ, |v| v.avg_vq_v, 1000.0),
        field(fields::TEMP_MOS, |v| v.temp_mos_c[1], 10.0),
    ];
    for (bit, o, dv, scale) in checks {
        if f(bit) {
            prop_assert!(truncated(o, dv, scale), "bit {bit:#x}: {o} -> {dv}");
        } else {
            prop_assert_eq!(dv, 0.0, "absent bit {:#x} must read 0", bit);
        }
    }
    prop_assert_eq!(d.erpm, if f(fields::ERPM) { orig.erpm } else { 0 });
    prop_assert_eq!(
        d.tachometer,
        if f(fields::TACHOMETER) {
            orig.tachometer
        } else {
            0
        }
    );
    prop_assert_eq!(
        d.fault,
        if f(fields::FAULT) {
            orig.fault
        } else {
            FaultCode::None
        }
    );
    prop_assert_eq!(d.has_timeout, f(fields::STATUS) && orig.has_timeout);
    prop_assert_eq!(d.present, mask & fields::ALL);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn command_round_trip(cmd in arb_command()) {
        let frame = frame_of(&cmd);
        let decoded = decode_command(payload_of(&frame)).unwrap();
        match (cmd, decoded) {
            (Command::SetDuty(a), Command::SetDuty(b)) => prop_assert!(truncated(a, b, 1e5)),
            (Command::SetCurrent(a), Command::SetCurrent(b))
            | (Command::SetCurrentBrake(a), Command::SetCurrentBrake(b)) => {
                prop_assert!(truncated(a, b, 1e3))
            }
            (a, b) => prop_assert_eq!(a, b),
        }
    }

    #[test]
    fn values_reply_round_trip(v in arb_values(), mask in any::<u32>()) {
        let full = decode_reply(payload_of(&reply_frame(&Reply::Values(v)))).unwrap();
        let Reply::Values(d) = full else { panic!() };
        values_match(&v, &d, fields::ALL)?;

        let sel = decode_reply(payload_of(&reply_frame(&Reply::ValuesSelective { mask, values: v }))).unwrap();
        let Reply::ValuesSelective { mask: m, values: d } = sel else { panic!() };
        prop_assert_eq!(m, mask);
        values_match(&v, &d, mask)?;
        prop_assert_eq!(d, v.masked(mask));
    }

    #[test]
    fn fw_version_round_trip(
        major in any::<u8>(), minor in any::<u8>(),
        hw_name in "[ -~]{0,64}", fw_name in "[ -~]{0,64}",
        uuid in any::<[u8; 12]>(), flags in any::<[u8; 6]>(), bools in any::<(bool, bool)>(),
        hw_crc in any::<u32>(),
    ) {
        let fw = FwVersion {
            major, minor, hw_name, uuid,
            pairing_done: bools.0,
            test_version: flags[0],
            hw_type: flags[1],
            custom_config_num: flags[2],
            has_phase_filters: bools.1,
            qml_hw: flags[3],
            qml_app: flags[4],
            nrf_flags: flags[5],
            fw_name, hw_crc,
        };
        let frame = reply_frame(&Reply::FwVersion(fw.clone()));
        prop_assert_eq!(decode_reply(payload_of(&frame)).unwrap(), Reply::FwVersion(fw));
    }

    /// Whatever bytes arrive, split anywhere: no panic, and every payload that comes out was
    /// in the stream as a whole frame with a correct CRC and stop byte.
    #[test]
    fn arbitrary_streams_never_yield_bad_frames(
        stream in prop::collection::vec(prop_oneof![Just(2u8), Just(3u8), any::<u8>()], 0..600),
        cuts in prop::collection::vec(0usize..600, 0..8),
    ) {
        let mut cuts: Vec<usize> = cuts.into_iter().map(|c| c.min(stream.len())).collect();
        cuts.push(stream.len());
        cuts.sort_unstable();
        let mut dec = FrameDecoder::new();
        let mut start = 0;
        for cut in cuts {
            dec.push(&stream[start..cut]);
            start = cut;
            while let Some(p) = dec.next_payload() {
                let mut frame = Vec::new();
                encode_frame(&p, &mut frame);
                prop_assert!(stream.windows(frame.len()).any(|w| w == frame));
                let _ = decode_command(&p);
                let _ = decode_reply(&p);
            }
        }
        let _ = decode_command(&stream);
        let _ = decode_reply(&stream);
    }

    /// Valid frames separated by garbage without start bytes all come out, in order, however
    /// the stream is split.
    #[test]
    fn frames_survive_garbage_and_any_split(
        cmds in prop::collection::vec(arb_command(), 1..12),
        garbage in prop::collection::vec(
            prop::collection::vec(any::<u8>().prop_filter("no start byte", |b| *b != 2 && *b != 3), 0..20), 12),
        chunk in 1usize..80,
    ) {
        let mut stream = Vec::new();
        let mut want = Vec::new();
        for (cmd, junk) in cmds.iter().zip(&garbage) {
            stream.extend_from_slice(junk);
            let before = stream.len();
            encode_command(cmd, &mut stream);
            want.push(stream[before + 2..stream.len() - 3].to_vec());
        }
        let mut dec = FrameDecoder::new();
        let mut got = Vec::new();
        for piece in stream.chunks(chunk) {
            dec.push(piece);
            while let Some(p) = dec.next_frame() {
                got.push(p.to_vec());
            }
        }
        prop_assert_eq!(got, want);
        let junk: usize = garbage.iter().take(cmds.len()).map(Vec::len).sum();
        prop_assert_eq!(dec.rejected_bytes(), junk as u64);
    }
}
