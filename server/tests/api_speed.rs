//! Speed tests on the rig: the loop's rate and the step response. Timing-sensitive, so the
//! tests of this file take turns (one rig at a time on the test machine).
#![allow(clippy::unwrap_used)]

mod api_common;

use std::time::Duration;

use api_common::*;
use axum::http::StatusCode;
use serde_json::json;

static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

#[tokio::test]
async fn speed_test_tracks_the_step_at_the_requested_rate() {
    let _turn = ONE_AT_A_TIME.lock().await;
    let dir = tempfile::tempdir().unwrap();
    let st = state(dir.path());
    ready(&st).await;
    let app = thrustlab::app(st.clone());
    arm(&app, ALICE).await;
    let body = json!({"controller": "adrc", "adrc": {"omega_o": 150.0, "omega_c": 30.0, "order": 1},
        "step": {"from_rpm": 2000.0, "to_rpm": 4000.0, "hold_s": 1.5, "pre_s": 0.8}, "rate_hz": 500.0});
    let (s, v) = call(&app, "POST", "/api/speed-tests", Some(ALICE), Some(body)).await;
    assert_eq!(s, StatusCode::ACCEPTED, "{v}");
    let id = v["id"].as_str().unwrap().to_owned();
    let job = wait_job(&app, "/api/speed-tests", &id, Duration::from_secs(15)).await;
    assert_eq!(job["status"], "done", "{job}");
    let r = &job["result"];
    let rate = r["rate_hz"].as_f64().unwrap();
    // 500 Hz asked; at least the 250 Hz a VESC UART allows even on a busy test machine.
    assert!(rate > 250.0 && rate < 510.0, "rate {rate} Hz");
    // On a busy test machine the period wanders by a few ms at most.
    assert!(
        r["jitter_ms"].as_f64().unwrap() < 10.0,
        "{}",
        r["jitter_ms"]
    );
    let m = &r["metrics"];
    let rise = m["rise_time_s"].as_f64().unwrap();
    // ω_c = 30 rad/s: a first-order response rises 10–90 % in ln 9/30 = 73 ms; the
    // current limit (K_e ω + R_a I_max) slows the start of a large step somewhat.
    assert!(rise > 0.03 && rise < 0.3, "rise {rise}");
    // Settled (2 %) well inside the 1.5 s hold.
    assert!(m["settling_time_s"].as_f64().unwrap() < 1.2, "{m}");
    assert!(m["overshoot_pct"].as_f64().unwrap() < 10.0, "{m}");
    assert!(m["iae_rpm_s"].as_f64().unwrap() > 0.0);
    let last = r["speed_rpm"]
        .as_array()
        .unwrap()
        .last()
        .unwrap()
        .as_f64()
        .unwrap();
    assert!((last - 4000.0).abs() < 40.0, "final speed {last}");
    let n = r["t_s"].as_array().unwrap().len();
    for k in ["speed_rpm", "ref_rpm", "duty", "voltage_v", "disturbance"] {
        assert_eq!(r[k].as_array().unwrap().len(), n, "{k}");
    }
    // The observer sees the load: f̂ < 0 (drag and back-EMF oppose the input).
    let f_end = r["disturbance"]
        .as_array()
        .unwrap()
        .last()
        .unwrap()
        .as_f64()
        .unwrap();
    assert!(f_end < 0.0, "{f_end}");
    assert_eq!(st.rig.status().duty, 0.0);
    let (s, _) = call(
        &app,
        "GET",
        &format!("/api/runs/{id}/files/series.csv"),
        None,
        None,
    )
    .await;
    assert_eq!(s, StatusCode::OK);
}

#[tokio::test]
/// Over a VESC UART paced at 115200 baud the loop runs as fast as the link allows (the wire
/// carries ≈ 3.5 ms per cycle; the virtual rig's pacer adds its chunking on top) and still
/// tracks the step. Measured here: ≈ 180 Hz against the 250 Hz asked.
async fn the_speed_loop_runs_over_a_paced_115200_baud_vesc_uart() {
    use stand_driver::sim::{Pacing, VirtualRigConfig};
    use thrustlab::rig::stand_link::LinkedStand;
    use thrustlab::rig::{RigHandle, limits};
    let _turn = ONE_AT_A_TIME.lock().await;
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = VirtualRigConfig::preset("15x8", 3).unwrap();
    cfg.pacing = Some(Pacing {
        esc_baud: 115_200,
        board_baud: 921_600,
    });
    let (stand, truth) = LinkedStand::virtual_rig_with(cfg).unwrap();
    let info = thrustlab::RigInfo {
        loop_rate_hz: 250.0,
        ..thrustlab::RigInfo::from_truth(&truth, "15x8")
    };
    let st = thrustlab::AppState::new(
        RigHandle::spawn(Box::new(stand), limits::for_prop("15x8")),
        info,
        thrustlab::storage::Storage::open(dir.path()).unwrap(),
        thrustlab::security::SecurityConfig::loopback(8080),
    );
    ready(&st).await;
    let app = thrustlab::app(st);
    arm(&app, ALICE).await;
    let body = json!({"step": {"from_rpm": 2000.0, "to_rpm": 4000.0, "hold_s": 1.0, "pre_s": 0.5}});
    let (_, v) = call(&app, "POST", "/api/speed-tests", Some(ALICE), Some(body)).await;
    let job = wait_job(
        &app,
        "/api/speed-tests",
        v["id"].as_str().unwrap(),
        Duration::from_secs(15),
    )
    .await;
    assert_eq!(job["status"], "done", "{}", job["message"]);
    let r = &job["result"];
    let rate = r["rate_hz"].as_f64().unwrap();
    println!(
        "115200 baud: {rate:.1} Hz, jitter {:.3} ms",
        r["jitter_ms"].as_f64().unwrap()
    );
    assert_eq!(r["target_rate_hz"], 250.0);
    assert!(rate > 150.0 && rate < 255.0, "{rate} Hz");
    let last = r["speed_rpm"]
        .as_array()
        .unwrap()
        .last()
        .unwrap()
        .as_f64()
        .unwrap();
    assert!((last - 4000.0).abs() < 60.0, "final speed {last}");
}
