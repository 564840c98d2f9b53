//! The host clients against scripted devices on duplex links: foreign, malformed and
//! stale frames are skipped and counted, silence is a timeout, a closed link is "link lost",
//! a refusal is a typed error.

use std::time::Duration;

use futures::StreamExt;
use stand_driver::client::{ClientError, RigClient, VescClient};
use stand_driver::protocol::rig::{
    LineDecoder, RigErrorCode, RigMessage, RigRequest, RigSample, encode_message,
};
use stand_driver::protocol::vesc::{
    Command, FrameDecoder, FwVersion, Reply, Values, decode_command, encode_reply, fields,
};
use stand_driver::transport::Link;
use tokio::io::{AsyncReadExt, AsyncWriteExt, DuplexStream};

fn pair() -> (Link, DuplexStream) {
    let (host, device) = tokio::io::duplex(64 * 1024);
    (Link::new("test", host), device)
}

/// Reads one VESC command from the device end.
async fn read_command(dev: &mut DuplexStream, dec: &mut FrameDecoder) -> Command {
    let mut buf = [0u8; 256];
    loop {
        if let Some(p) = dec.next_frame() {
            return decode_command(p).expect("a valid command");
        }
        let n = dev.read(&mut buf).await.expect("read");
        assert!(n > 0, "host closed");
        dec.push(&buf[..n]);
    }
}

fn fw() -> FwVersion {
    FwVersion {
        major: 6,
        minor: 5,
        hw_name: "scripted".into(),
        uuid: [0; 12],
        pairing_done: false,
        test_version: 0,
        hw_type: 0,
        custom_config_num: 0,
        has_phase_filters: false,
        qml_hw: 0,
        qml_app: 0,
        nrf_flags: 0,
        fw_name: String::new(),
        hw_crc: 0,
    }
}

#[tokio::test]
async fn vesc_skips_garbage_foreign_and_corrupt_frames() {
    let (link, mut dev) = pair();
    let mut client = VescClient::new(link);
    let device = tokio::spawn(async move {
        let mut dec = FrameDecoder::new();
        let cmd = read_command(&mut dev, &mut dec).await;
        let mask = fields::ERPM | fields::V_IN;
        assert_eq!(cmd, Command::GetValuesSelective { mask });
        // Noise (a zero length is rejected at once; a long claimed length would rightly make
        // the framer wait for that many bytes).
        let mut out = vec![0x55, 0xaa, 0x02, 0x00, 0x03];
        encode_reply(&Reply::FwVersion(fw()), &mut out); // a foreign reply
        let mut corrupt = Vec::new();
        let values = Values {
            erpm: 4321,
            v_in_v: 22.2,
            ..Values::default()
        };
        encode_reply(&Reply::ValuesSelective { mask, values }, &mut corrupt);
        let mid = corrupt.len() / 2;
        corrupt[mid] ^= 0x40; // bad CRC
        out.extend_from_slice(&corrupt);
        encode_reply(&Reply::ValuesSelective { mask, values }, &mut out);
        // Byte by byte, as a slow UART would deliver it.
        for b in out {
            dev.write_all(&[b]).await.expect("write");
        }
        dev
    });
    let (mask, v) = client
        .get_values_selective(fields::ERPM | fields::V_IN)
        .await
        .expect("the good frame comes through");
    assert_eq!(mask, fields::ERPM | fields::V_IN);
    assert_eq!(v.erpm, 4321);
    assert!((v.v_in_v - 22.2).abs() < 0.11, "{}", v.v_in_v);
    let stats = client.stats();
    assert_eq!(stats.skipped_frames, 1, "the FW_VERSION reply");
    assert!(stats.rejected_bytes > 4, "noise and the corrupt frame");
    assert_eq!(stats.replies, 1);
    let _dev = device.await.expect("device");
}

#[tokio::test]
async fn vesc_commands_are_encoded_and_stale_replies_dropped() {
    let (link, mut dev) = pair();
    let mut client = VescClient::new(link).with_timeout(Duration::from_millis(300));
    client.set_duty(0.25).await.expect("send");
    client.alive().await.expect("send");
    client.set_current(0.0).await.expect("send");
    let mut dec = FrameDecoder::new();
    assert_eq!(
        read_command(&mut dev, &mut dec).await,
        Command::SetDuty(0.25)
    );
    assert_eq!(read_command(&mut dev, &mut dec).await, Command::Alive);
    assert_eq!(
        read_command(&mut dev, &mut dec).await,
        Command::SetCurrent(0.0)
    );
    // A late reply to an abandoned request sits in the link: the next request skips it.
    let mut late = Vec::new();
    encode_reply(&Reply::FwVersion(fw()), &mut late);
    dev.write_all(&late).await.expect("write");
    let device = tokio::spawn(async move {
        let mut dec = FrameDecoder::new();
        assert_eq!(read_command(&mut dev, &mut dec).await, Command::FwVersion);
        let mut out = Vec::new();
        let mut newer = fw();
        newer.minor = 6;
        encode_reply(&Reply::FwVersion(newer), &mut out);
        dev.write_all(&out).await.expect("write");
        dev
    });
    // Let the stale frame arrive first.
    tokio::time::sleep(Duration::from_millis(20)).await;
    let got = client.fw_version().await.expect("reply");
    assert_eq!((got.major, got.minor), (6, 6), "not the stale 6.5");
    let _dev = device.await.expect("device");
}

#[tokio::test]
async fn vesc_pipelined_cycles_send_duty_and_request_together_and_collect_replies_later() {
    let (link, mut dev) = pair();
    let mut client = VescClient::new(link).with_timeout(Duration::from_millis(300));
    let mask = fields::ERPM | fields::FAULT;
    // A stale reply waits in the link: a fresh cycle drops it before it asks.
    let mut stale = Vec::new();
    let old = Values {
        erpm: 1,
        ..Values::default()
    };
    encode_reply(&Reply::ValuesSelective { mask, values: old }, &mut stale);
    dev.write_all(&stale).await.expect("write");
    tokio::time::sleep(Duration::from_millis(20)).await;
    client
        .set_duty_and_request(0.25, mask, true)
        .await
        .expect("send");
    // A second cycle goes out before the first reply came back (two requests in flight).
    client
        .set_duty_and_request(0.5, mask, false)
        .await
        .expect("send");
    let mut dec = FrameDecoder::new();
    let mut replies = Vec::new();
    for (duty, erpm) in [(0.25, 1000), (0.5, 2000)] {
        assert_eq!(
            read_command(&mut dev, &mut dec).await,
            Command::SetDuty(duty)
        );
        assert_eq!(
            read_command(&mut dev, &mut dec).await,
            Command::GetValuesSelective { mask }
        );
        let values = Values {
            erpm,
            ..Values::default()
        };
        encode_reply(&Reply::ValuesSelective { mask, values }, &mut replies);
    }
    dev.write_all(&replies).await.expect("write");
    for erpm in [1000, 2000] {
        let (m, v) = client.receive_values_selective().await.expect("reply");
        assert_eq!((m, v.erpm), (mask, erpm), "in order, the stale one skipped");
    }
    let stats = client.stats();
    assert_eq!(
        (stats.commands, stats.replies, stats.skipped_frames),
        (4, 2, 1)
    );
    // Nothing more comes: the next receive is a timeout, not a hang.
    assert!(matches!(
        client.receive_values_selective().await,
        Err(ClientError::Timeout { .. })
    ));
}

#[tokio::test]
async fn vesc_silence_is_a_timeout_and_a_closed_link_is_lost() {
    let (link, dev) = pair();
    let mut client = VescClient::new(link).with_timeout(Duration::from_millis(50));
    let e = client.get_values().await.expect_err("nobody answers");
    assert!(
        matches!(e, ClientError::Timeout { timeout_ms: 50, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("GET_VALUES"), "{e}");
    assert!(!e.is_link_lost());
    drop(dev);
    let e = client.get_values().await.expect_err("closed");
    assert!(e.is_link_lost(), "{e}");
    assert!(e.to_string().contains("lost"), "{e}");
}

fn sample(seq: u32) -> RigSample {
    RigSample {
        seq,
        t_us: u64::from(seq) * 1000,
        thrust_n: 1.5,
        torque_nm: 0.02,
        speed_rpm: 3000.0,
        voltage_v: 22.0,
        current_a: 2.0,
        temperature_c: 25.0,
        vibration_m_s2: 0.5,
    }
}

/// Reads one request line from the device end.
async fn read_request(dev: &mut DuplexStream, dec: &mut LineDecoder) -> RigRequest {
    let mut buf = [0u8; 256];
    loop {
        if let Some(r) = dec.next_request() {
            return r.expect("a valid request");
        }
        let n = dev.read(&mut buf).await.expect("read");
        assert!(n > 0, "host closed");
        dec.push(&buf[..n]);
    }
}

#[tokio::test]
async fn rig_samples_stream_through_garbage_and_acks_queue_samples() {
    let (link, mut dev) = pair();
    let mut client = RigClient::new(link);
    let device = tokio::spawn(async move {
        let mut dec = LineDecoder::new();
        assert_eq!(read_request(&mut dev, &mut dec).await, RigRequest::Start);
        let mut out = Vec::new();
        // Samples before the acknowledgement, and a corrupted line.
        encode_message(&RigMessage::Sample(sample(1)), &mut out);
        out.extend_from_slice(b"S,garbage*00\r\n");
        encode_message(&RigMessage::Ack(RigRequest::Start), &mut out);
        for seq in 2..=4 {
            encode_message(&RigMessage::Sample(sample(seq)), &mut out);
        }
        dev.write_all(&out).await.expect("write");
        assert_eq!(read_request(&mut dev, &mut dec).await, RigRequest::Tare);
        let mut out = Vec::new();
        encode_message(
            &RigMessage::Error {
                code: RigErrorCode::Busy,
                text: "tare in progress".into(),
            },
            &mut out,
        );
        dev.write_all(&out).await.expect("write");
        dev
    });
    client.start_stream().await.expect("acknowledged");
    let seqs: Vec<u32> = client
        .samples()
        .take(4)
        .map(|s| s.expect("sample").seq)
        .collect()
        .await;
    assert_eq!(seqs, [1, 2, 3, 4], "the sample before the ack was kept");
    assert!(client.skipped() >= 1, "the corrupted line was counted");
    let e = client.tare().await.expect_err("refused");
    match &e {
        ClientError::Refused { what, text, .. } => {
            assert_eq!(*what, "TARE");
            assert_eq!(text, "tare in progress");
        }
        other => panic!("{other:?}"),
    }
    drop(device.await.expect("device"));
    let e = client.next_sample().await.expect_err("closed");
    assert!(e.is_link_lost(), "{e}");
}
