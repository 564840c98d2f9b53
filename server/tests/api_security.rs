//! Token on non-loopback binds, Host (DNS rebinding) and Origin (CSRF) checks.
#![allow(clippy::unwrap_used)]

mod api_common;

use api_common::*;
use axum::body::Body;
use axum::http::{Request, StatusCode};
use serde_json::json;
use thrustlab::AppState;
use thrustlab::security::SecurityConfig;

fn with_headers(method: &str, uri: &str, headers: &[(&str, &str)]) -> Request<Body> {
    let mut b = Request::builder().method(method).uri(uri);
    for (k, v) in headers {
        b = b.header(*k, *v);
    }
    b.body(Body::empty()).unwrap()
}

#[tokio::test]
async fn a_token_is_required_on_every_request_when_set() {
    let dir = tempfile::tempdir().unwrap();
    let sec = SecurityConfig {
        bind: "0.0.0.0:8080".parse().unwrap(),
        token: Some("s3cret-token".into()),
    };
    let app = thrustlab::app(admit(
        AppState::with_virtual_rig("15x8", dir.path(), sec).unwrap(),
    ));
    for uri in ["/api/health", "/api/rig", "/", "/api/stream"] {
        let (s, v) = send(&app, with_headers("GET", uri, &[])).await;
        assert_eq!(s, StatusCode::UNAUTHORIZED, "{uri}");
        assert_eq!(v["error"]["code"], "token_required");
    }
    let (s, _) = send(
        &app,
        with_headers("GET", "/api/health", &[("authorization", "Bearer wrong")]),
    )
    .await;
    assert_eq!(s, StatusCode::UNAUTHORIZED);
    let (s, _) = send(
        &app,
        with_headers(
            "GET",
            "/api/health",
            &[("authorization", "Bearer s3cret-token")],
        ),
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    // Visiting /?token=T sets the cookie, which then suffices.
    let resp = tower::ServiceExt::oneshot(
        app.clone(),
        with_headers("GET", "/?token=s3cret-token", &[]),
    )
    .await
    .unwrap();
    assert_eq!(resp.status(), StatusCode::SEE_OTHER);
    let cookie = resp.headers()["set-cookie"].to_str().unwrap().to_owned();
    assert!(
        cookie.starts_with("thrustlab_token=s3cret-token"),
        "{cookie}"
    );
    let (s, _) = send(
        &app,
        with_headers(
            "GET",
            "/api/rig",
            &[("cookie", "thrustlab_token=s3cret-token")],
        ),
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    let (s, _) = send(&app, with_headers("GET", "/?token=guess", &[])).await;
    assert_eq!(s, StatusCode::UNAUTHORIZED);
}

#[tokio::test]
async fn foreign_hosts_are_rejected_everywhere() {
    let dir = tempfile::tempdir().unwrap();
    let app = thrustlab::app(state(dir.path()));
    for uri in ["/api/health", "/", "/api/runs"] {
        let (s, v) = send(
            &app,
            with_headers("GET", uri, &[("host", "evil.example:8080")]),
        )
        .await;
        assert_eq!(s, StatusCode::FORBIDDEN, "{uri}");
        assert_eq!(v["error"]["code"], "forbidden_host");
    }
    for host in ["localhost:8080", "127.0.0.1:8080", "[::1]:8080"] {
        let (s, _) = send(&app, with_headers("GET", "/api/health", &[("host", host)])).await;
        assert_eq!(s, StatusCode::OK, "{host}");
    }
    let (s, _) = send(
        &app,
        with_headers("GET", "/api/health", &[("host", "localhost:9999")]),
    )
    .await;
    assert_eq!(s, StatusCode::FORBIDDEN);
}

#[tokio::test]
async fn actuating_requests_from_foreign_origins_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let st = state(dir.path());
    let app = ready_app(&st).await;
    let cookie = format!("thrustlab_session={ALICE}");
    for uri in [
        "/api/rig/estop",
        "/api/rig/disarm",
        "/api/sweeps",
        "/api/runs/x",
    ] {
        let method = if uri == "/api/runs/x" {
            "DELETE"
        } else {
            "POST"
        };
        let (s, v) = send(
            &app,
            with_headers(
                method,
                uri,
                &[("origin", "http://evil.example"), ("cookie", &cookie)],
            ),
        )
        .await;
        assert_eq!(s, StatusCode::FORBIDDEN, "{uri}");
        assert_eq!(v["error"]["code"], "forbidden_origin");
    }
    let (s, _) = send(
        &app,
        with_headers(
            "POST",
            "/api/rig/tare",
            &[("sec-fetch-site", "cross-site"), ("cookie", &cookie)],
        ),
    )
    .await;
    assert_eq!(s, StatusCode::FORBIDDEN);
    assert_eq!(
        st.rig.status().cutoff,
        None,
        "the rejected estop did nothing"
    );
    // Reading from another origin is harmless (no CORS headers let the page see it).
    let (s, _) = send(
        &app,
        with_headers("GET", "/api/rig", &[("origin", "http://evil.example")]),
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    // The dashboard's own origin may act.
    let mut req = request(
        "POST",
        "/api/rig/arm",
        Some(ALICE),
        Some(&json!({"confirm": true})),
    );
    req.headers_mut()
        .insert("origin", "http://localhost:8080".parse().unwrap());
    req.headers_mut()
        .insert("host", "localhost:8080".parse().unwrap());
    let (s, v) = send(&app, req).await;
    assert_eq!(s, StatusCode::OK, "{v}");
}
