//! Decode throughput of the wire codecs on long realistic streams (MB/s).
//!
//! - `vesc_get_values`: a stream of full firmware-6/7 GET_VALUES reply frames (79 bytes each),
//!   pushed in 4 KiB reads, framed, CRC-checked and parsed to `Values`.
//! - `vesc_framing_only`: the same stream, framing and CRC only.
//! - `rig_sample_lines`: a stream of sample lines, pushed in 4 KiB reads, split, checksum
//!   verified and parsed to `RigSample`.
//! - `kiss_telemetry`: a stream of KISS telemetry frames.

use divan::Bencher;
use divan::counter::BytesCount;
use stand_driver::protocol::kiss::{KissDecoder, KissTelemetry, encode_kiss};
use stand_driver::protocol::rig::{LineDecoder, RigMessage, RigSample, encode_message};
use stand_driver::protocol::vesc::{
    FaultCode, FrameDecoder, Reply, Values, decode_reply, encode_reply,
};

fn main() {
    divan::main();
}

const STREAM_BYTES: usize = 1 << 20;
const READ: usize = 4096;

fn values(i: u32) -> Values {
    let x = f64::from(i);
    Values {
        temp_fet_c: 40.0 + (x * 0.01).sin(),
        temp_motor_c: 35.0,
        avg_motor_current_a: 20.0 + (x * 0.1).sin(),
        avg_input_current_a: 10.0 + (x * 0.1).cos(),
        avg_id_a: 0.1,
        avg_iq_a: 20.0,
        duty: 0.5,
        erpm: 50_000 + i as i32 % 1000,
        v_in_v: 48.0,
        amp_hours: x * 1e-4,
        amp_hours_charged: 0.0,
        watt_hours: x * 5e-3,
        watt_hours_charged: 0.0,
        tachometer: i as i32,
        tachometer_abs: i as i32,
        fault: FaultCode::None,
        pid_pos_deg: 180.0,
        controller_id: 1,
        temp_mos_c: [40.0, 41.0, 42.0],
        avg_vd_v: -0.5,
        avg_vq_v: 24.0,
        has_timeout: false,
        kill_sw_active: false,
        ..Values::default()
    }
}

fn vesc_stream() -> Vec<u8> {
    let mut out = Vec::with_capacity(STREAM_BYTES + 100);
    let mut i = 0;
    while out.len() < STREAM_BYTES {
        encode_reply(&Reply::Values(values(i)), &mut out);
        i += 1;
    }
    out
}

fn rig_stream() -> Vec<u8> {
    let mut out = Vec::with_capacity(STREAM_BYTES + 100);
    let mut i = 0u32;
    while out.len() < STREAM_BYTES {
        let x = f64::from(i);
        let s = RigSample {
            seq: i,
            t_us: 10_000_000 + u64::from(i) * 1000,
            thrust_n: 15.0 + (x * 0.01).sin(),
            torque_nm: 0.25 + 0.01 * (x * 0.01).cos(),
            speed_rpm: 7000.0 + (x * 0.001).sin() * 500.0,
            voltage_v: 24.0 - x * 1e-6,
            current_a: 18.0 + (x * 0.02).sin(),
            temperature_c: 31.0,
            vibration_m_s2: 2.0 + (x * 0.3).sin(),
        };
        encode_message(&RigMessage::Sample(s), &mut out);
        i += 1;
    }
    out
}

#[divan::bench]
fn vesc_get_values(bencher: Bencher) {
    let stream = vesc_stream();
    bencher
        .counter(BytesCount::new(stream.len()))
        .bench_local(|| {
            let mut dec = FrameDecoder::new();
            let mut sum = 0i64;
            for read in stream.chunks(READ) {
                dec.push(divan::black_box(read));
                while let Some(payload) = dec.next_frame() {
                    if let Ok(Reply::Values(v)) = decode_reply(payload) {
                        sum += i64::from(v.erpm);
                    }
                }
            }
            sum
        });
}

#[divan::bench]
fn vesc_framing_only(bencher: Bencher) {
    let stream = vesc_stream();
    bencher
        .counter(BytesCount::new(stream.len()))
        .bench_local(|| {
            let mut dec = FrameDecoder::new();
            let mut n = 0usize;
            for read in stream.chunks(READ) {
                dec.push(divan::black_box(read));
                while let Some(payload) = dec.next_frame() {
                    n += payload.len();
                }
            }
            n
        });
}

#[divan::bench]
fn rig_sample_lines(bencher: Bencher) {
    let stream = rig_stream();
    bencher
        .counter(BytesCount::new(stream.len()))
        .bench_local(|| {
            let mut dec = LineDecoder::new();
            let mut sum = 0.0;
            for read in stream.chunks(READ) {
                dec.push(divan::black_box(read));
                while let Some(msg) = dec.next_message() {
                    if let Ok(RigMessage::Sample(s)) = msg {
                        sum += s.thrust_n;
                    }
                }
            }
            sum
        });
}

#[divan::bench]
fn kiss_telemetry(bencher: Bencher) {
    let mut stream = Vec::with_capacity(STREAM_BYTES);
    let mut i = 0u32;
    while stream.len() < STREAM_BYTES {
        let t = KissTelemetry {
            temperature_c: 30.0,
            voltage_v: 16.0 - f64::from(i % 100) * 0.01,
            current_a: f64::from(i % 300) * 0.1,
            consumption_mah: f64::from(i / 100),
            erpm: f64::from(40_000 + i % 10_000),
        };
        encode_kiss(&t, &mut stream);
        i += 1;
    }
    bencher
        .counter(BytesCount::new(stream.len()))
        .bench_local(|| {
            let mut dec = KissDecoder::new();
            let mut sum = 0.0;
            for read in stream.chunks(READ) {
                dec.push(divan::black_box(read));
                for t in dec.by_ref() {
                    sum += t.erpm;
                }
            }
            sum
        });
}
