//! Transports and the real-time virtual rig: address parsing, TCP, pseudo-terminals opened
//! like serial ports, in-process links, pacing, and the errors a user sees.

use std::time::{Duration, Instant};

use stand_driver::protocol::rig::{LineDecoder, RigMessage, RigRequest, encode_request};
use stand_driver::protocol::vesc::{
    Command, FrameDecoder, Reply, Values, decode_reply, encode_command, fields,
};
use stand_driver::sim::{Pacing, VirtualRig, VirtualRigConfig};
use stand_driver::transport::{Address, AddressError, Link, TransportError};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

#[test]
fn addresses_parse_from_one_string_and_print_back() {
    let cases = [
        ("serial:/dev/ttyUSB0:921600", "serial:/dev/ttyUSB0:921600"),
        ("serial:/dev/ttyACM1", "serial:/dev/ttyACM1:115200"),
        (
            "serial:/dev/serial/by-id/usb-FTDI_FT232R-if00-port0",
            "serial:/dev/serial/by-id/usb-FTDI_FT232R-if00-port0:115200",
        ),
        ("tcp:192.168.1.20:4001", "tcp:192.168.1.20:4001"),
        ("tcp:[::1]:4001", "tcp:[::1]:4001"),
        ("pty:/dev/pts/7", "pty:/dev/pts/7"),
        ("virtual", "virtual"),
    ];
    for (input, shown) in cases {
        let a: Address = input.parse().expect(input);
        assert_eq!(a.to_string(), shown);
        assert_eq!(shown.parse::<Address>().expect(shown), a);
    }
    assert_eq!(
        "serial:/dev/ttyUSB0"
            .parse::<Address>()
            .expect("default baud"),
        Address::Serial {
            path: "/dev/ttyUSB0".into(),
            baud: 115_200
        }
    );
}

#[test]
fn bad_addresses_say_what_is_wrong() {
    let err = |s: &str| s.parse::<Address>().expect_err(s);
    assert_eq!(err(""), AddressError::Empty);
    assert!(matches!(
        err("usb:/dev/ttyUSB0"),
        AddressError::UnknownScheme { .. }
    ));
    assert!(matches!(
        err("/dev/ttyUSB0"),
        AddressError::UnknownScheme { .. }
    ));
    assert!(matches!(err("serial:"), AddressError::MissingPath { .. }));
    assert!(matches!(err("pty:"), AddressError::MissingPath { .. }));
    assert!(matches!(
        err("serial:/dev/ttyUSB0:115k"),
        AddressError::BadBaud { .. }
    ));
    assert!(matches!(
        err("serial:/dev/ttyUSB0:0"),
        AddressError::BadBaud { .. }
    ));
    assert!(matches!(
        err("serial:/dev/ttyUSB0:"),
        AddressError::BadBaud { .. }
    ));
    assert!(matches!(err("tcp:host"), AddressError::BadTcp { .. }));
    assert!(matches!(err("tcp::4001"), AddressError::BadTcp { .. }));
    assert!(matches!(err("tcp:host:99999"), AddressError::BadTcp { .. }));
    assert!(matches!(err("tcp:::1:4001"), AddressError::BadTcp { .. }));
    let msg = err("usb:/dev/ttyUSB0").to_string();
    assert!(
        msg.contains("usb:/dev/ttyUSB0") && msg.contains("tcp:HOST:PORT"),
        "{msg}"
    );
    let msg = err("tcp:rig:http").to_string();
    assert!(msg.contains("`http`") && msg.contains("1..=65535"), "{msg}");
}

#[tokio::test]
async fn a_missing_port_says_so_and_lists_the_ports_found() {
    let e = "serial:/dev/ttyTHRUSTLAB-NOPE:115200"
        .parse::<Address>()
        .expect("address")
        .open()
        .await
        .expect_err("no such device");
    assert!(matches!(e, TransportError::PortMissing { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.starts_with(
            "no such port /dev/ttyTHRUSTLAB-NOPE: is the stand plugged in? ports found: "
        ),
        "{msg}"
    );
}

#[tokio::test]
async fn virtual_cannot_be_opened_without_a_rig() {
    let e = Address::Virtual.open().await.expect_err("virtual");
    assert!(matches!(e, TransportError::VirtualNeedsRig));
}

#[tokio::test]
async fn tcp_links_carry_bytes_both_ways_and_report_a_closed_peer_as_lost() {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let port = listener.local_addr().expect("addr").port();
    let server = tokio::spawn(async move {
        let (mut s, _) = listener.accept().await.expect("accept");
        let mut buf = [0u8; 5];
        s.read_exact(&mut buf).await.expect("read");
        s.write_all(&buf.map(|b| b.to_ascii_uppercase()))
            .await
            .expect("write");
        // Then the far end goes away.
    });
    let addr: Address = format!("tcp:127.0.0.1:{port}").parse().expect("address");
    let mut link = addr.open().await.expect("connect");
    assert_eq!(link.label(), format!("tcp:127.0.0.1:{port}"));
    link.send(b"hello").await.expect("send");
    let mut got = Vec::new();
    let mut buf = [0u8; 16];
    while got.len() < 5 {
        let n = link.read_some(&mut buf).await.expect("reply");
        got.extend_from_slice(&buf[..n]);
    }
    assert_eq!(got, b"HELLO");
    server.await.expect("server");
    let e = link.read_some(&mut buf).await.expect_err("closed");
    assert!(matches!(e, TransportError::LinkLost { .. }), "{e:?}");
    assert!(e.to_string().contains("lost"), "{e}");

    // Nobody listening: a connect error naming the address.
    let e = format!("tcp:127.0.0.1:{port}")
        .parse::<Address>()
        .expect("address")
        .open()
        .await
        .expect_err("refused");
    assert!(matches!(e, TransportError::Connect { .. }), "{e:?}");
    assert!(e.to_string().contains(&format!("127.0.0.1:{port}")));
}

/// Sends one VESC command and waits for one reply frame.
async fn vesc_round_trip(link: &mut Link, cmd: Command) -> Vec<u8> {
    let mut frame = Vec::new();
    encode_command(&cmd, &mut frame);
    link.send(&frame).await.expect("send");
    let mut dec = FrameDecoder::new();
    let mut raw = Vec::new();
    let mut buf = [0u8; 256];
    loop {
        let n = tokio::time::timeout(Duration::from_secs(2), link.read_some(&mut buf))
            .await
            .expect("a reply within 2 s")
            .expect("read");
        raw.extend_from_slice(&buf[..n]);
        dec.push(&buf[..n]);
        if dec.next_frame().is_some() {
            return raw;
        }
    }
}

async fn get_values(link: &mut Link) -> Values {
    let raw = vesc_round_trip(link, Command::GetValues).await;
    let mut dec = FrameDecoder::new();
    dec.push(&raw);
    match dec.next_frame().map(decode_reply) {
        Some(Ok(Reply::Values(v))) => v,
        other => panic!("expected GET_VALUES, got {other:?}"),
    }
}

#[tokio::test]
async fn the_esc_pty_opens_like_a_serial_port_and_answers_get_values_for_the_vesc_crate() {
    let rig = VirtualRig::preset("15x8", 1).expect("rig");
    let path = rig.serve_esc_pty().expect("pty");
    let addr: Address = format!("pty:{}", path.display()).parse().expect("address");
    let mut link = addr
        .open()
        .await
        .expect("open the slave like a serial port");
    let raw = vesc_round_trip(&mut link, Command::GetValues).await;
    let (used, reply) = vesc::decode(&raw).expect("the vesc crate decodes the reply");
    assert_eq!(used, 79);
    assert!(matches!(reply, vesc::CommandReply::GetValues(v) if v.voltage_in > 22.0));

    // Drive it: the bytes reach the one shared motor.
    let mut frame = Vec::new();
    encode_command(&Command::SetDuty(0.3), &mut frame);
    link.send(&frame).await.expect("send");
    tokio::time::sleep(Duration::from_millis(400)).await;
    let v = get_values(&mut link).await;
    assert!(v.erpm > 5000, "spinning: {} ERPM", v.erpm);
    assert_eq!(
        rig.with_rig(|r| r.esc().last_control_command()),
        Some(Command::SetDuty(0.3))
    );

    // A client closing and reopening the slave finds the ESC still there (no EIO).
    drop(link);
    tokio::time::sleep(Duration::from_millis(50)).await;
    let mut again = addr.open().await.expect("reopen");
    let v = get_values(&mut again).await;
    assert!(v.v_in_v > 20.0);
}

#[tokio::test]
async fn in_process_links_share_one_bench_between_the_esc_and_the_board() {
    let rig = VirtualRig::preset("15x8", 4).expect("rig");
    let mut esc = rig.connect_esc().expect("esc");
    let mut board = rig.connect_board().expect("board");
    let mut frame = Vec::new();
    encode_command(&Command::SetDuty(0.5), &mut frame);
    esc.send(&frame).await.expect("duty");
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let mut line = Vec::new();
    encode_request(&RigRequest::Start, &mut line);
    board.send(&line).await.expect("start");
    let mut lines = LineDecoder::new();
    let mut samples = Vec::new();
    let mut buf = [0u8; 4096];
    let started = Instant::now();
    while samples.len() < 200 {
        let n = tokio::time::timeout(Duration::from_secs(2), board.read_some(&mut buf))
            .await
            .expect("samples stream")
            .expect("read");
        lines.push(&buf[..n]);
        while let Some(m) = lines.next_message() {
            if let Ok(RigMessage::Sample(s)) = m {
                samples.push(s);
            }
        }
    }
    // Real time: 200 samples at 1000/s take about 0.2 s.
    let took = started.elapsed().as_secs_f64();
    assert!((0.19..3.0).contains(&took), "{took} s for 200 samples");
    let v = get_values(&mut esc).await;
    let pp = f64::from(rig.truth().pole_pairs);
    let esc_rpm = f64::from(v.erpm) / pp;
    let optical = samples.last().map(|s| s.speed_rpm).unwrap_or_default();
    assert!(
        (optical - esc_rpm).abs() < 0.02 * esc_rpm,
        "optical {optical} vs ESC {esc_rpm}"
    );
    // A second connection replaces the first, which then sees end of stream.
    let _board2 = rig.connect_board().expect("board again");
    let mut seen_end = false;
    for _ in 0..100 {
        match tokio::time::timeout(Duration::from_secs(1), board.read_some(&mut buf)).await {
            Ok(Err(TransportError::LinkLost { .. })) => {
                seen_end = true;
                break;
            }
            Ok(Ok(_)) => continue,
            other => panic!("expected end of stream, got {other:?}"),
        }
    }
    assert!(seen_end);
    // Shutting the rig down loses the link.
    rig.shutdown();
    let e = loop {
        match esc.read_some(&mut buf).await {
            Ok(_) => continue,
            Err(e) => break e,
        }
    };
    assert!(matches!(e, TransportError::LinkLost { .. }));
}

#[tokio::test]
async fn pacing_holds_the_link_to_baud_over_ten_bytes_per_second() {
    let mut cfg = VirtualRigConfig::preset("15x8", 1).expect("config");
    cfg.pacing = Some(Pacing {
        esc_baud: 115_200,
        board_baud: 921_600,
    });
    let rig = VirtualRig::spawn(cfg).expect("rig");
    let mut link = rig.connect_esc().expect("esc");
    let mask = fields::ERPM | fields::V_IN | fields::AVG_INPUT_CURRENT;
    // Warm up, then time 30 round trips of a 10-byte request and a 20-byte reply.
    vesc_round_trip(&mut link, Command::GetValuesSelective { mask }).await;
    let n = 30;
    let t = Instant::now();
    for _ in 0..n {
        let raw = vesc_round_trip(&mut link, Command::GetValuesSelective { mask }).await;
        assert_eq!(raw.len(), 20);
    }
    let per_cycle = t.elapsed().as_secs_f64() / f64::from(n);
    let budget = (10.0 + 20.0) * 10.0 / 115_200.0;
    assert!(
        per_cycle >= budget * 0.98,
        "{per_cycle} s per cycle, budget {budget} s"
    );
    eprintln!(
        "paced 115200 baud: {:.2} ms per cycle ({:.0} cycles/s), wire budget {:.2} ms",
        per_cycle * 1e3,
        1.0 / per_cycle,
        budget * 1e3
    );
    // Generous for a loaded machine; the point is that pacing does not add whole timer ticks.
    assert!(per_cycle < budget * 3.0 + 0.005, "{per_cycle} s per cycle");

    // Unpaced, the same exchange is limited only by the host and the emulator.
    let rig = VirtualRig::preset("15x8", 1).expect("rig");
    let mut link = rig.connect_esc().expect("esc");
    let t = Instant::now();
    for _ in 0..n {
        vesc_round_trip(&mut link, Command::GetValuesSelective { mask }).await;
    }
    let unpaced = t.elapsed().as_secs_f64() / f64::from(n);
    eprintln!(
        "unpaced: {:.3} ms per cycle ({:.0} cycles/s)",
        unpaced * 1e3,
        1.0 / unpaced
    );
    assert!(unpaced < budget, "{unpaced} s per unpaced cycle");
}

#[tokio::test]
async fn a_port_another_program_holds_is_reported_busy() {
    let rig = VirtualRig::preset("15x8", 1).expect("rig");
    let path = rig.serve_board_pty().expect("pty");
    // A `serial:` open is exclusive, like VESC Tool's.
    let serial: Address = format!("serial:{}:921600", path.display())
        .parse()
        .expect("address");
    let _held = serial.open().await.expect("first open");
    for again in [serial.clone(), Address::Pty { path: path.clone() }] {
        let e = again.open().await.expect_err("second open");
        assert!(matches!(e, TransportError::PortBusy { .. }), "{e:?}");
        let msg = e.to_string();
        assert!(
            msg.contains(&path.display().to_string()) && msg.contains("busy"),
            "{msg}"
        );
    }
}
