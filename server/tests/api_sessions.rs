//! The controlling tab's stream: closing it stops the motor after the grace time; a reload
//! (stream reopened in time) does not. Jobs survive in the server and are listed again after
//! the app is re-created on the same data directory.
#![allow(clippy::unwrap_used)]

mod api_common;

use std::time::Duration;

use api_common::*;
use axum::http::StatusCode;
use http_body_util::BodyExt;
use thrustlab::AppState;
use tower::ServiceExt;

/// Opens `/api/stream` for `session` and reads until the first telemetry event.
async fn open_stream(app: &axum::Router, session: &str) -> axum::body::Body {
    let resp = app
        .clone()
        .oneshot(request("GET", "/api/stream", Some(session), None))
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::OK);
    assert_eq!(resp.headers()["content-type"], "text/event-stream");
    let mut body = resp.into_body();
    let mut text = String::new();
    while !text.contains("event: telemetry") {
        let frame = tokio::time::timeout(Duration::from_secs(2), body.frame())
            .await
            .expect("telemetry within 2 s")
            .unwrap()
            .unwrap();
        if let Ok(d) = frame.into_data() {
            text.push_str(&String::from_utf8_lossy(&d));
        }
    }
    let data = text.lines().find_map(|l| l.strip_prefix("data: ")).unwrap();
    let t: serde_json::Value = serde_json::from_str(data).unwrap();
    for k in [
        "seq",
        "t_s",
        "thrust_n",
        "torque_nm",
        "speed_rpm",
        "current_a",
        "voltage_v",
        "temperature_c",
        "duty",
        "armed",
    ] {
        assert!(!t[k].is_null(), "{k} missing in {t}");
    }
    body
}

#[tokio::test]
async fn closing_the_controllers_stream_stops_the_motor() {
    let dir = tempfile::tempdir().unwrap();
    let st = state(dir.path());
    let app = ready_app(&st).await;
    let stream = open_stream(&app, ALICE).await;
    let viewer = open_stream(&app, BOB).await;
    arm(&app, ALICE).await;
    set_duty(&app, ALICE, 0.3).await;
    // The viewer leaving changes nothing.
    drop(viewer);
    tokio::time::sleep(Duration::from_millis(2500)).await;
    assert!(st.rig.status().armed);
    assert_eq!(st.rig.status().duty, 0.3);
    drop(stream);
    tokio::time::sleep(Duration::from_millis(1000)).await;
    assert!(st.rig.status().armed, "within the grace time");
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let s = st.rig.status();
    assert!(!s.armed && s.duty == 0.0 && s.controller.is_none(), "{s:?}");
}

#[tokio::test]
async fn a_reload_keeps_control() {
    let dir = tempfile::tempdir().unwrap();
    let st = state(dir.path());
    let app = ready_app(&st).await;
    let first = open_stream(&app, ALICE).await;
    arm(&app, ALICE).await;
    drop(first);
    tokio::time::sleep(Duration::from_millis(500)).await;
    let _second = open_stream(&app, ALICE).await;
    tokio::time::sleep(Duration::from_millis(2500)).await;
    assert!(st.rig.status().armed, "reopened in time: still armed");
    assert_eq!(st.streams.count(ALICE), 1);
}

#[tokio::test]
async fn jobs_are_listed_again_after_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let id = {
        let st = state(dir.path());
        let app = armed_app(&st).await;
        let job = finish_job(&app, "/api/sweeps", short_sweep(), Duration::from_secs(20)).await;
        st.rig.shutdown().await;
        job["id"].as_str().unwrap().to_owned()
    };
    let app = thrustlab::app(
        AppState::with_virtual_rig(
            "15x8",
            dir.path(),
            thrustlab::security::SecurityConfig::loopback(8080),
        )
        .unwrap(),
    );
    let (_, runs) = call(&app, "GET", "/api/runs", None, None).await;
    assert_eq!(runs.as_array().unwrap().len(), 1);
    assert_eq!(runs[0]["id"], id.as_str());
    let (s, job) = call(&app, "GET", &format!("/api/sweeps/{id}"), None, None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(job["status"], "done");
    assert_eq!(job["result"]["steps"].as_array().unwrap().len(), 3);
    let (s, _) = call(&app, "GET", &format!("/api/speed-tests/{id}"), None, None).await;
    assert_eq!(s, StatusCode::NOT_FOUND, "a sweep is not a speed test");
}
