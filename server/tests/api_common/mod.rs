//! Helpers shared by the API tests: an app on the virtual rig, one-shot requests with a
//! session cookie, job polling, and a bare HTTP/1.1 client for real-socket tests.
#![allow(dead_code, clippy::unwrap_used)]

use std::time::{Duration, Instant};

use axum::Router;
use axum::body::Body;
use axum::http::{Request, StatusCode};
use http_body_util::BodyExt;
use serde_json::Value;
use thrustlab::AppState;
use thrustlab::security::SecurityConfig;
use tower::ServiceExt;

/// Session ids of two browsers.
pub const ALICE: &str = "alice-session-0001";
pub const BOB: &str = "bob-session-00002";

/// Admits the test sessions ALICE and BOB into `st` (as if the server had issued them).
pub fn admit(st: AppState) -> AppState {
    st.sessions.admit(ALICE);
    st.sessions.admit(BOB);
    st
}

/// State on the virtual 15x8 rig, loopback:8080, data in `dir`.
pub fn state(dir: &std::path::Path) -> AppState {
    admit(AppState::with_virtual_rig("15x8", dir, SecurityConfig::loopback(8080)).unwrap())
}

/// State on a virtual rig configured by `cfg` (paced links, ESC thresholds...), described
/// by its true constants as edited by `edit` (a loop rate, a hardware label...),
/// loopback:8080, data in `dir`.
pub fn state_with_rig(
    dir: &std::path::Path,
    cfg: stand_driver::sim::VirtualRigConfig,
    edit: impl FnOnce(&mut thrustlab::RigInfo),
) -> AppState {
    use stand_driver::runtime::{RigHandle, RuntimeConfig};
    use stand_driver::stand::LinkedStand;
    let (stand, truth) = LinkedStand::virtual_rig_with(cfg).unwrap();
    let mut info = thrustlab::RigInfo::from_truth(&truth, "15x8");
    edit(&mut info);
    admit(AppState::new(
        RigHandle::spawn(Box::new(stand), RuntimeConfig::networked(info.limits)),
        info,
        thrustlab::storage::Storage::open(dir).unwrap(),
        SecurityConfig::loopback(8080),
    ))
}

/// Waits until the virtual rig's ESC and board have both answered (arming needs a live
/// link; the board's channels are absent until its first sample).
pub async fn ready(state: &AppState) {
    let t0 = Instant::now();
    while !(state.rig.status().link_ok && state.rig.status().sample.thrust_n.is_some()) {
        assert!(t0.elapsed() < Duration::from_secs(5), "rig never answered");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// A request with optional session cookie and JSON body.
pub fn request(
    method: &str,
    uri: &str,
    session: Option<&str>,
    body: Option<&Value>,
) -> Request<Body> {
    let mut b = Request::builder().method(method).uri(uri);
    if let Some(s) = session {
        b = b.header("cookie", format!("thrustlab_session={s}"));
    }
    match body {
        Some(v) => b
            .header("content-type", "application/json")
            .body(Body::from(v.to_string()))
            .unwrap(),
        None => b.body(Body::empty()).unwrap(),
    }
}

/// Sends `req` through `app`; returns the status and the JSON body (`Null` if not JSON).
pub async fn send(app: &Router, req: Request<Body>) -> (StatusCode, Value) {
    let resp = app.clone().oneshot(req).await.unwrap();
    let status = resp.status();
    let bytes = resp.into_body().collect().await.unwrap().to_bytes();
    (
        status,
        serde_json::from_slice(&bytes).unwrap_or(Value::Null),
    )
}

/// `send(request(...))`.
pub async fn call(
    app: &Router,
    method: &str,
    uri: &str,
    session: Option<&str>,
    body: Option<Value>,
) -> (StatusCode, Value) {
    send(app, request(method, uri, session, body.as_ref())).await
}

/// Polls `GET {collection}/{id}` until the job has ended; returns the job JSON.
pub async fn wait_job(app: &Router, collection: &str, id: &str, timeout: Duration) -> Value {
    let t0 = Instant::now();
    loop {
        let (status, v) = call(app, "GET", &format!("{collection}/{id}"), Some(ALICE), None).await;
        assert_eq!(status, StatusCode::OK, "{v}");
        let s = v["status"].as_str().unwrap_or_default().to_owned();
        if ["done", "failed", "cancelled"].contains(&s.as_str()) {
            return v;
        }
        assert!(
            t0.elapsed() < timeout,
            "job {id} still {s} after {timeout:?}: {v}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Arms the rig for `session`.
pub async fn arm(app: &Router, session: &str) {
    let (status, v) = call(
        app,
        "POST",
        "/api/rig/arm",
        Some(session),
        Some(serde_json::json!({"confirm": true})),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{v}");
}

/// The app on `st` once its rig has answered (see [`ready`]).
pub async fn ready_app(st: &AppState) -> Router {
    ready(st).await;
    thrustlab::app(st.clone())
}

/// The app on `st`, its rig answering and armed by ALICE.
pub async fn armed_app(st: &AppState) -> Router {
    let app = ready_app(st).await;
    arm(&app, ALICE).await;
    app
}

/// `POST /api/rig/duty` for `session`.
pub async fn set_duty(app: &Router, session: &str, duty: f64) -> (StatusCode, Value) {
    call(
        app,
        "POST",
        "/api/rig/duty",
        Some(session),
        Some(serde_json::json!({"duty": duty})),
    )
    .await
}

/// Posts the job `body` to `collection` (`/api/sweeps`, `/api/speed-tests`) as ALICE;
/// asserts it was accepted and queued, and returns its id.
pub async fn start_job(app: &Router, collection: &str, body: Value) -> String {
    let (status, v) = call(app, "POST", collection, Some(ALICE), Some(body)).await;
    assert_eq!(status, StatusCode::ACCEPTED, "{v}");
    assert_eq!(v["status"], "queued", "{v}");
    v["id"].as_str().unwrap().to_owned()
}

/// [`start_job`], then [`wait_job`]: the ended job's JSON, whatever its status.
pub async fn run_job(app: &Router, collection: &str, body: Value, timeout: Duration) -> Value {
    let id = start_job(app, collection, body).await;
    wait_job(app, collection, &id, timeout).await
}

/// [`run_job`], asserting that the job is done.
pub async fn finish_job(app: &Router, collection: &str, body: Value, timeout: Duration) -> Value {
    let job = run_job(app, collection, body, timeout).await;
    assert_eq!(job["status"], "done", "{job}");
    job
}

/// `DELETE uri` as ALICE; asserts 200 OK.
pub async fn delete_ok(app: &Router, uri: &str) {
    let (status, v) = call(app, "DELETE", uri, Some(ALICE), None).await;
    assert_eq!(status, StatusCode::OK, "{uri}: {v}");
}

/// `GET uri`: the status, the value of response header `header` (empty when absent) and
/// the body's bytes.
pub async fn get_bytes(app: &Router, uri: &str, header: &str) -> (StatusCode, String, Vec<u8>) {
    let resp = app
        .clone()
        .oneshot(request("GET", uri, None, None))
        .await
        .unwrap();
    let status = resp.status();
    let value = resp
        .headers()
        .get(header)
        .map(|v| v.to_str().unwrap().to_owned())
        .unwrap_or_default();
    let body = resp
        .into_body()
        .collect()
        .await
        .unwrap()
        .to_bytes()
        .to_vec();
    (status, value, body)
}

/// A short sweep plan: 3 steps, 0.5 s each.
pub fn short_sweep() -> Value {
    serde_json::json!({"prop": "15x8", "plan": {"kind": "steps", "from": 0.3, "to": 0.7,
        "count": 3, "settle_s": 0.35, "measure_s": 0.15}})
}

/// The virtual rig served on an ephemeral loopback port (Host checks use that port).
pub async fn serve_virtual(dir: &std::path::Path) -> (AppState, Router, std::net::SocketAddr) {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let st = admit(
        AppState::with_virtual_rig("15x8", dir, SecurityConfig::loopback(addr.port())).unwrap(),
    );
    ready(&st).await;
    let app = thrustlab::app(st.clone());
    let served = app.clone();
    tokio::spawn(async move { axum::serve(listener, served).await.unwrap() });
    (st, app, addr)
}

/// `GET path` over a real socket (HTTP/1.0, so the body is not chunked): status line,
/// headers and body as text.
pub async fn http_get(addr: std::net::SocketAddr, path: &str, host: Option<&str>) -> String {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut sock = tokio::net::TcpStream::connect(addr).await.unwrap();
    let host = host.map_or_else(|| addr.to_string(), str::to_owned);
    let req = format!("GET {path} HTTP/1.0\r\nHost: {host}\r\n\r\n");
    sock.write_all(req.as_bytes()).await.unwrap();
    let mut out = String::new();
    sock.read_to_string(&mut out).await.unwrap();
    out
}

/// `thrustlab serve` on a free loopback port of the virtual rig; the child and its address.
pub fn serve_binary(data: &std::path::Path) -> (std::process::Child, String) {
    use std::io::BufRead;
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_thrustlab"))
        .args(["serve", "--bind", "127.0.0.1:0", "--data"])
        .arg(data)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(child.stdout.take().unwrap()).lines();
    let addr = loop {
        let line = lines.next().expect("the server's first lines").unwrap();
        if let Some(rest) = line.strip_prefix("thrustlab: serving on http://") {
            break rest.trim_end_matches('/').to_owned();
        }
    };
    // Keep reading its output so that it never blocks on a full pipe.
    std::thread::spawn(move || lines.for_each(drop));
    (child, addr)
}

/// A session id the server at `addr` issues (the `X-Thrustlab-Session` header of a first
/// request), for clients that send it as a header.
pub fn issued_session(addr: &str) -> String {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.write_all(
        format!("GET /api/health HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n").as_bytes(),
    )
    .unwrap();
    let mut answer = String::new();
    s.read_to_string(&mut answer).unwrap();
    answer
        .lines()
        .find_map(|l| {
            let (k, v) = l.split_once(':')?;
            k.eq_ignore_ascii_case("x-thrustlab-session")
                .then(|| v.trim().to_owned())
        })
        .unwrap_or_else(|| panic!("no session header in {answer}"))
}
