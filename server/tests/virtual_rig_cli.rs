//! `thrustlab virtual-rig` as a process: its output lines, both pseudo-terminals, and a
//! clean exit on SIGTERM.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use stand_driver::protocol::rig::{LineDecoder, RigMessage, RigRequest, encode_request};
use stand_driver::protocol::vesc::{self, FrameDecoder, Reply};
use stand_driver::transport::{Address, Link};

fn spawn(args: &[&str]) -> (Child, Vec<String>, usize) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_thrustlab"))
        .arg("virtual-rig")
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start thrustlab virtual-rig");
    let stdout = child.stdout.take().expect("stdout");
    let mut reader = BufReader::new(stdout);
    let want = if args.contains(&"--json") { 1 } else { 2 };
    let mut lines = Vec::new();
    for _ in 0..want {
        let mut line = String::new();
        reader.read_line(&mut line).expect("a line");
        lines.push(line.trim_end().to_owned());
    }
    (child, lines, want)
}

fn terminate(mut child: Child) {
    let status = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(status.success());
    for _ in 0..100 {
        if let Some(status) = child.try_wait().expect("wait") {
            assert!(status.success(), "exit status {status}");
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    panic!("virtual-rig did not exit on SIGTERM");
}

async fn open(path: &str) -> Link {
    format!("pty:{path}")
        .parse::<Address>()
        .expect("address")
        .open()
        .await
        .expect("open the pty")
}

async fn board_identify(link: &mut Link) -> RigMessage {
    let mut line = Vec::new();
    encode_request(&RigRequest::Identify, &mut line);
    link.send(&line).await.expect("send");
    let mut dec = LineDecoder::new();
    let mut buf = [0u8; 512];
    loop {
        let n = tokio::time::timeout(Duration::from_secs(3), link.read_some(&mut buf))
            .await
            .expect("an answer")
            .expect("read");
        dec.push(&buf[..n]);
        while let Some(m) = dec.next_message() {
            if let Ok(m @ RigMessage::Identity(_)) = m {
                return m;
            }
        }
    }
}

async fn esc_values(link: &mut Link) -> vesc::Values {
    let mut frame = Vec::new();
    vesc::encode_command(&vesc::Command::GetValues, &mut frame);
    link.send(&frame).await.expect("send");
    let mut dec = FrameDecoder::new();
    let mut buf = [0u8; 512];
    loop {
        let n = tokio::time::timeout(Duration::from_secs(3), link.read_some(&mut buf))
            .await
            .expect("a reply")
            .expect("read");
        dec.push(&buf[..n]);
        if let Some(p) = dec.next_frame() {
            match vesc::decode_reply(p) {
                Ok(Reply::Values(v)) => return v,
                other => panic!("expected GET_VALUES, got {other:?}"),
            }
        }
    }
}

#[tokio::test]
async fn prints_two_paths_and_serves_both_ptys() {
    let (child, lines, _) = spawn(&["--prop", "21x10", "--seed", "3"]);
    let rig = lines[0].strip_prefix("rig: ").expect("a `rig: ` line");
    let esc = lines[1].strip_prefix("esc: ").expect("an `esc: ` line");
    assert!(rig.starts_with("/dev/"), "{rig}");
    assert_ne!(rig, esc);
    let mut board = open(rig).await;
    assert!(
        matches!(board_identify(&mut board).await, RigMessage::Identity(id) if id.protocol == 1)
    );
    let mut esc = open(esc).await;
    let v = esc_values(&mut esc).await;
    // 12S pack of the 21x10 preset.
    assert!((v.v_in_v - 44.4).abs() < 0.2, "{}", v.v_in_v);
    terminate(child);
}

#[tokio::test]
async fn json_gives_the_paths_and_the_true_parameters() {
    let (child, lines, _) = spawn(&["--prop", "15x8", "--json", "--pace"]);
    let doc: serde_json::Value = serde_json::from_str(&lines[0]).expect("one JSON object");
    let truth = &doc["truth"];
    let c_th = truth["c_th_n_per_rpm2"].as_f64().expect("c_th");
    assert!((c_th - 6.9225e-7).abs() < 1e-12, "{c_th}");
    assert!(truth["c_q_nm_per_rpm2"].as_f64().expect("c_q") > 0.0);
    assert_eq!(truth["pole_pairs"].as_u64(), Some(7));
    assert!(truth["thrust_noise_n"].as_f64().expect("noise") > 0.0);
    let mut esc = open(doc["esc"].as_str().expect("esc path")).await;
    let v = esc_values(&mut esc).await;
    assert_eq!(v.erpm, 0, "at rest until commanded");
    let mut board = open(doc["rig"].as_str().expect("rig path")).await;
    assert!(matches!(
        board_identify(&mut board).await,
        RigMessage::Identity(_)
    ));
    terminate(child);
}
