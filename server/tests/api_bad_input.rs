//! Bad bodies get 4xx in the error shape, naming the field; nothing recorded is lost.
#![allow(clippy::unwrap_used)]

mod api_common;

use api_common::*;
use axum::body::Body;
use axum::http::{Request, StatusCode};
use serde_json::json;

/// [`armed_app`] with its data in a fresh temporary directory (kept alive by the caller).
async fn armed_app_in_temp_dir() -> (tempfile::TempDir, axum::Router) {
    let dir = tempfile::tempdir().unwrap();
    let app = armed_app(&state(dir.path())).await;
    (dir, app)
}

async fn rejected(
    app: &axum::Router,
    uri: &str,
    body: serde_json::Value,
) -> (StatusCode, String, String) {
    let (s, v) = call(app, "POST", uri, Some(ALICE), Some(body)).await;
    (
        s,
        v["error"]["code"].as_str().unwrap_or_default().to_owned(),
        v["error"]["message"]
            .as_str()
            .unwrap_or_default()
            .to_owned(),
    )
}

#[tokio::test]
async fn wrong_types_and_unknown_fields_name_the_field() {
    let (_d, app) = armed_app_in_temp_dir().await;
    let (s, code, msg) = rejected(&app, "/api/sweeps", json!({"plan": {"count": "nine"}})).await;
    assert_eq!(
        (s, code.as_str()),
        (StatusCode::BAD_REQUEST, "invalid_body")
    );
    assert!(
        msg.contains("plan") && msg.contains("`count` must be a number"),
        "{msg}"
    );
    let (s, _, msg) = rejected(&app, "/api/sweeps", json!({"plan": {"cuont": 9}})).await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(msg.contains("cuont"), "{msg}");
    let (s, _, msg) = rejected(&app, "/api/sweeps", json!({"plan": {"kind": "spiral"}})).await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(msg.contains("plan") && msg.contains("spiral"), "{msg}");
    // A ramp needs its own fields; the missing one is named.
    let (s, _, msg) = rejected(&app, "/api/sweeps", json!({"plan": {"kind": "ramp"}})).await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(msg.contains("plan") && msg.contains("from"), "{msg}");
    let (s, _, msg) = rejected(&app, "/api/speed-tests", json!({"adrc": {"omega_o": true}})).await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(msg.contains("adrc.omega_o"), "{msg}");
    let (s, _, msg) = rejected(&app, "/api/speed-tests", json!({"controller": "lqr"})).await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(msg.contains("controller"), "{msg}");
    let (s, _, msg) = rejected(&app, "/api/rig/duty", json!({"duty": 1.5})).await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(msg.contains("duty"), "{msg}");
    let (s, _, msg) = rejected(&app, "/api/identify", json!({"runs": "all"})).await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(msg.contains("runs"), "{msg}");
}

#[tokio::test]
async fn job_sizes_are_bounded() {
    let (_d, app) = armed_app_in_temp_dir().await;
    let (s, _, msg) = rejected(&app, "/api/sweeps", json!({"plan": {"count": 201}})).await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(msg.contains("plan.count"), "{msg}");
    // Within the schema's command range (0..2000) but not a duty: valid alone, not with
    // the plan's unit.
    let (s, _, msg) = rejected(&app, "/api/sweeps", json!({"plan": {"to": 1.2}})).await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(msg.contains("plan.to"), "{msg}");
    let (s, _, msg) = rejected(
        &app,
        "/api/speed-tests",
        json!({"step": {"hold_s": 29.5, "pre_s": 1.0}}),
    )
    .await;
    // Each within its bounds, together over the 30 s a step may take.
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(msg.contains("step.hold_s"), "{msg}");
    let (s, _, msg) = rejected(&app, "/api/speed-tests", json!({"step": {"to_rpm": 1e6}})).await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(msg.contains("step.to_rpm"), "{msg}");
    let (s, _, msg) = rejected(&app, "/api/speed-tests", json!({"adrc": {"order": 2}})).await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(msg.contains("adrc.order"), "{msg}");
    // Nothing was queued by any of these.
    let (_, jobs) = call(&app, "GET", "/api/jobs", None, None).await;
    assert_eq!(jobs, json!([]));
}

#[tokio::test]
async fn malformed_oversized_and_untyped_bodies() {
    let (_d, app) = armed_app_in_temp_dir().await;
    let raw = |body: Vec<u8>, ctype: Option<&str>| {
        let mut b = Request::builder()
            .method("POST")
            .uri("/api/sweeps")
            .header("cookie", format!("thrustlab_session={ALICE}"));
        if let Some(c) = ctype {
            b = b.header("content-type", c);
        }
        b.body(Body::from(body)).unwrap()
    };
    let (s, v) = send(&app, raw(b"{\"plan\": ".to_vec(), Some("application/json"))).await;
    assert_eq!(
        (s, v["error"]["code"].clone()),
        (StatusCode::BAD_REQUEST, json!("invalid_json"))
    );
    let mut big = b"{\"label\": \"".to_vec();
    big.extend(std::iter::repeat_n(b'x', 70 * 1024));
    big.extend(b"\"}");
    let (s, v) = send(&app, raw(big, Some("application/json"))).await;
    assert_eq!(
        (s, v["error"]["code"].clone()),
        (StatusCode::PAYLOAD_TOO_LARGE, json!("payload_too_large"))
    );
    let (s, v) = send(&app, raw(b"{}".to_vec(), Some("text/plain"))).await;
    assert_eq!(s, StatusCode::UNSUPPORTED_MEDIA_TYPE, "{v}");
    let (_, jobs) = call(&app, "GET", "/api/jobs", None, None).await;
    assert_eq!(jobs, json!([]));
}

#[tokio::test]
async fn a_post_without_a_body_uses_the_defaults() {
    let (_d, app) = armed_app_in_temp_dir().await;
    let (s, v) = call(&app, "POST", "/api/speed-tests", Some(ALICE), None).await;
    assert_eq!(s, StatusCode::ACCEPTED, "{v}");
    let id = v["id"].as_str().unwrap();
    delete_ok(&app, &format!("/api/speed-tests/{id}")).await;
    let (s, v) = call(&app, "GET", "/api/sweeps/nope", None, None).await;
    assert_eq!(
        (s, v["error"]["code"].clone()),
        (StatusCode::NOT_FOUND, json!("not_found"))
    );
}
