//! Commands that cannot be wrong, through the API: manual duty goes through the bench's
//! slew limit (a step to 40 % on the 21×10 reaches it without the torque cutoff that an
//! unslewed step trips), and gains that could make a command NaN or unbounded are refused
//! naming the field.
#![allow(clippy::unwrap_used)]

mod api_common;

use std::time::{Duration, Instant};

use api_common::*;
use axum::http::StatusCode;
use serde_json::json;
use thrustlab::AppState;
use thrustlab::security::SecurityConfig;

#[tokio::test]
async fn manual_duty_to_40_percent_on_the_21x10_arrives_without_a_cutoff() {
    let dir = tempfile::tempdir().unwrap();
    let st = admit(
        AppState::with_virtual_rig("21x10", dir.path(), SecurityConfig::loopback(8080)).unwrap(),
    );
    let app = armed_app(&st).await;
    let (s, v) = set_duty(&app, ALICE, 0.4).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    // 0.4 at the bench's 0.5/s takes 0.8 s; the requests keep the lease.
    let t0 = Instant::now();
    let mut peak_torque: f64 = 0.0;
    loop {
        let (_, rig) = call(&app, "GET", "/api/rig", Some(ALICE), None).await;
        assert!(rig["cutoff"].is_null(), "{rig}");
        peak_torque = peak_torque.max(rig["torque_nm"].as_f64().unwrap_or(0.0).abs());
        if (rig["duty"].as_f64().unwrap() - 0.4).abs() < 1e-9 {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(10), "{rig}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    tokio::time::sleep(Duration::from_millis(1000)).await;
    let (_, rig) = call(&app, "GET", "/api/rig", Some(ALICE), None).await;
    assert!(rig["cutoff"].is_null(), "{rig}");
    assert!(
        rig["armed"] == true && rig["speed_rpm"].as_f64().unwrap() > 1000.0,
        "{rig}"
    );
    let limit = rig["limits"]["max_torque_nm"].as_f64().unwrap();
    assert!(peak_torque < limit, "{peak_torque} N·m against {limit}");
}

#[tokio::test]
async fn gains_that_could_make_a_command_nan_are_refused_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let st = state(dir.path());
    let app = armed_app(&st).await;
    for (body, field) in [
        (
            json!({"controller": "pid", "pid": {"ki": 1e308, "kd": 1e308}}),
            "pid.ki",
        ),
        (json!({"controller": "pid", "pid": {"kp": -1.0}}), "pid.kp"),
        (json!({"adrc": {"omega_o": 1e12}}), "adrc.omega_o"),
        (json!({"adrc": {"b0": 0.0}}), "adrc.b0"),
        (json!({"step": {"to_rpm": 9e9}}), "step.to_rpm"),
        (json!({"rate_hz": 1e9}), "rate_hz"),
    ] {
        let (s, v) = call(
            &app,
            "POST",
            "/api/speed-tests",
            Some(ALICE),
            Some(body.clone()),
        )
        .await;
        assert_eq!(s, StatusCode::BAD_REQUEST, "{body}: {v}");
        assert_eq!(v["error"]["field"], field, "{body}: {v}");
    }
    let (_, jobs) = call(&app, "GET", "/api/jobs", None, None).await;
    assert_eq!(jobs, json!([]), "nothing was queued");
    // A duty that is not in 0..1 is refused too.
    let (s, v) = set_duty(&app, ALICE, 1.5).await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{v}");
}
