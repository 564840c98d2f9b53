//! The API's contract beyond its description: sessions that cannot be stolen, bounded work,
//! bounded gains, and connections that cannot be held open (issue 10's "done when").
#![allow(clippy::unwrap_used)]

mod api_common;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use api_common::*;
use axum::body::Body;
use axum::http::{Request, StatusCode};
use http_body_util::BodyExt;
use serde_json::{Value, json};
use tower::ServiceExt;

/// Every string in `v`, recursively (keys included).
fn strings(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::String(s) => out.push(s.clone()),
        Value::Array(a) => a.iter().for_each(|x| strings(x, out)),
        Value::Object(o) => {
            for (k, x) in o {
                out.push(k.clone());
                strings(x, out);
            }
        }
        _ => {}
    }
}

/// `GET uri` as `session` (cookie): the body and every response header value.
async fn get_all(app: &axum::Router, uri: &str, session: &str) -> (Value, Vec<String>) {
    let resp = app
        .clone()
        .oneshot(request("GET", uri, Some(session), None))
        .await
        .unwrap();
    let headers = resp
        .headers()
        .values()
        .filter_map(|v| v.to_str().ok().map(str::to_owned))
        .collect();
    let bytes = resp.into_body().collect().await.unwrap().to_bytes();
    (
        serde_json::from_slice(&bytes).unwrap_or(Value::Null),
        headers,
    )
}

/// `POST /api/rig/duty` with `id` as the `X-Thrustlab-Session` header.
async fn duty_as(app: &axum::Router, id: &str) -> StatusCode {
    let Ok(req) = Request::builder()
        .method("POST")
        .uri("/api/rig/duty")
        .header("x-thrustlab-session", id)
        .header("content-type", "application/json")
        .body(Body::from(json!({"duty": 0.1}).to_string()))
    else {
        // Not a valid header value at all: it cannot be sent as a session.
        return StatusCode::BAD_REQUEST;
    };
    app.clone().oneshot(req).await.unwrap().status()
}

#[tokio::test]
async fn no_string_of_any_response_gives_control_of_the_rig() {
    let dir = tempfile::tempdir().unwrap();
    let st = state(dir.path());
    let app = armed_app(&st).await;
    // A job of ALICE's, so that the job views have something to show.
    let id = start_job(
        &app,
        "/api/speed-tests",
        json!({"step": {"from_rpm": 2000.0, "to_rpm": 2500.0, "hold_s": 0.5, "pre_s": 0.3}}),
    )
    .await;
    let mut seen = Vec::new();
    for uri in [
        "/api/rig".to_owned(),
        "/api/rig/limits".to_owned(),
        "/api/jobs".to_owned(),
        "/api/runs".to_owned(),
        "/api/health".to_owned(),
        "/api/speed-tests/defaults".to_owned(),
        format!("/api/speed-tests/{id}"),
    ] {
        let (body, headers) = get_all(&app, &uri, BOB).await;
        assert!(
            !body.to_string().contains(ALICE),
            "{uri} shows the controller's session id: {body}"
        );
        strings(&body, &mut seen);
        seen.extend(headers);
    }
    let (rig, _) = get_all(&app, "/api/rig", BOB).await;
    assert_eq!(rig["you_control"], false, "{rig}");
    assert_eq!(rig["controlled_by_other"], true, "{rig}");
    seen.sort();
    seen.dedup();
    assert!(seen.len() > 20, "{} strings only", seen.len());
    for s in &seen {
        let status = duty_as(&app, s).await;
        assert_ne!(
            status,
            StatusCode::OK,
            "`{s}` as a session id drove the motor"
        );
    }
    println!(
        "{} distinct strings from 7 responses tried as X-Thrustlab-Session: none gave control",
        seen.len()
    );
    wait_job(&app, "/api/speed-tests", &id, Duration::from_secs(20)).await;
}

#[tokio::test]
async fn two_hundred_sessions_cannot_queue_hours_of_simulation() {
    let dir = tempfile::tempdir().unwrap();
    let app = thrustlab::app(state(dir.path()));
    // A big study: each takes minutes of CPU.
    let body = json!({"scenario": "case1", "controller": "both",
        "monte_carlo": {"runs": 2000, "seed": 3}});
    let (mut accepted, mut refused) = (Vec::new(), 0);
    for _ in 0..200 {
        // No session: the server issues a new one to each request.
        let req = request("POST", "/api/simulations", None, Some(&body));
        let resp = app.clone().oneshot(req).await.unwrap();
        let status = resp.status();
        let retry = resp.headers().get("retry-after").cloned();
        let bytes = resp.into_body().collect().await.unwrap().to_bytes();
        let v: Value = serde_json::from_slice(&bytes).unwrap();
        match status {
            StatusCode::ACCEPTED => accepted.push(v["id"].as_str().unwrap().to_owned()),
            StatusCode::TOO_MANY_REQUESTS => {
                refused += 1;
                assert_eq!(v["error"]["code"], "too_many_jobs", "{v}");
                let after = v["error"]["retry_after_s"].as_u64().unwrap();
                assert!(after > 0, "{v}");
                assert_eq!(retry.unwrap().to_str().unwrap(), after.to_string());
            }
            s => panic!("{s}: {v}"),
        }
    }
    println!(
        "200 Monte Carlo posts from 200 sessions: {} accepted, {refused} refused with 429",
        accepted.len()
    );
    assert!(accepted.len() <= 32, "{} accepted", accepted.len());
    assert!(refused >= 168, "{refused} refused");
    let (_, live) = call(&app, "GET", "/api/jobs", None, None).await;
    assert!(live.as_array().unwrap().len() <= 32, "{live}");
    // Deleting a queued job frees its slot at once.
    let last = accepted.pop().unwrap();
    let (s, v) = call(
        &app,
        "DELETE",
        &format!("/api/simulations/{last}"),
        None,
        None,
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let (s, v) = call(&app, "POST", "/api/simulations", None, Some(body.clone())).await;
    assert_eq!(s, StatusCode::ACCEPTED, "the freed slot: {v}");
    accepted.push(v["id"].as_str().unwrap().to_owned());
    for id in &accepted {
        let (s, v) = call(
            &app,
            "DELETE",
            &format!("/api/simulations/{id}"),
            None,
            None,
        )
        .await;
        assert_eq!(s, StatusCode::OK, "{v}");
    }
}

#[tokio::test]
async fn simulation_gains_and_sizes_are_bounded_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let app = thrustlab::app(state(dir.path()));
    for (body, field) in [
        (
            json!({"speed_loop": {"omega_o": 1e12, "omega_c": 30, "b0": 300}}),
            "speed_loop.omega_o",
        ),
        (
            json!({"speed_loop": {"omega_o": 150, "omega_c": -1, "b0": 300}}),
            "speed_loop.omega_c",
        ),
        (
            json!({"speed_loop": {"omega_o": 150, "omega_c": 30, "b0": 1e300}}),
            "speed_loop.b0",
        ),
        (
            json!({"monte_carlo": {"runs": 5000, "seed": 1}}),
            "monte_carlo.runs",
        ),
        (
            json!({"monte_carlo": {"runs": 10, "seed": 10_000_000_000_000_000u64}}),
            "monte_carlo.seed",
        ),
    ] {
        let (s, v) = call(&app, "POST", "/api/simulations", None, Some(body.clone())).await;
        assert_eq!(s, StatusCode::BAD_REQUEST, "{body}: {v}");
        assert_eq!(v["error"]["field"], field, "{body}: {v}");
        assert!(
            v["error"]["message"].as_str().unwrap().contains(field),
            "{v}"
        );
    }
    let (_, live) = call(&app, "GET", "/api/jobs", None, None).await;
    assert_eq!(live, json!([]));
}

#[tokio::test]
async fn a_damaged_run_file_is_reported_as_such_without_the_server_path() {
    let dir = tempfile::tempdir().unwrap();
    let app = thrustlab::app(state(dir.path()));
    let id = "sweep-20261201T000000Z-0damage1";
    let run = dir.path().join("runs").join(id);
    std::fs::create_dir_all(&run).unwrap();
    std::fs::write(run.join("run.json"), b"{\"meta\": {\"id\": ").unwrap();
    for uri in [
        format!("/api/runs/{id}"),
        format!("/api/runs/{id}/files/run.json"),
        format!("/api/runs/{id}/analysis"),
    ] {
        let (s, v) = call(&app, "GET", &uri, None, None).await;
        assert_eq!(s, StatusCode::INTERNAL_SERVER_ERROR, "{uri}: {v}");
        assert_eq!(v["error"]["code"], "run_unreadable", "{uri}: {v}");
        let msg = v["error"]["message"].as_str().unwrap();
        assert!(msg.contains(id), "{uri}: {msg}");
        assert!(
            !msg.contains(dir.path().to_str().unwrap()),
            "{uri} shows the server's path: {msg}"
        );
    }
}

/// Whether the server has closed `s` (a read gives end of file or a reset).
fn closed(s: &mut TcpStream) -> bool {
    let mut b = [0u8; 256];
    match s.read(&mut b) {
        Ok(0) | Err(_) => true,
        // An answer (408) then the close: read on.
        Ok(_) => closed(s),
    }
}

#[test]
fn half_sent_headers_are_closed_by_the_server_within_thirty_seconds() {
    let dir = tempfile::tempdir().unwrap();
    let (mut child, addr) = serve_binary(dir.path());
    let t0 = Instant::now();
    let mut slow: Vec<TcpStream> = (0..50)
        .map(|_| {
            let mut s = TcpStream::connect(&addr).unwrap();
            s.write_all(format!("GET /api/health HTTP/1.1\r\nHost: {addr}\r\nX-Half: ").as_bytes())
                .unwrap();
            s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
            s
        })
        .collect();
    // Meanwhile the server answers others.
    let mut ok = TcpStream::connect(&addr).unwrap();
    ok.write_all(
        format!("GET /api/health HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n").as_bytes(),
    )
    .unwrap();
    let mut answer = String::new();
    ok.read_to_string(&mut answer).unwrap();
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
    let mut last = Duration::ZERO;
    for s in &mut slow {
        assert!(closed(s), "a half-sent request is still open after 30 s");
        last = t0.elapsed();
    }
    child.kill().unwrap();
    child.wait().unwrap();
    println!("50 connections with half-sent headers: all closed by the server after {last:?}");
    assert!(last < Duration::from_secs(30), "{last:?}");
}

#[tokio::test]
async fn unknown_paths_and_methods_answer_the_error_body() {
    let dir = tempfile::tempdir().unwrap();
    let app = thrustlab::app(state(dir.path()));
    let (s, v) = call(&app, "GET", "/api/nope", None, None).await;
    assert_eq!(s, StatusCode::NOT_FOUND, "{v}");
    assert_eq!(v["error"]["code"], "not_found", "{v}");
    let resp = app
        .clone()
        .oneshot(request("PUT", "/api/rig", None, None))
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::METHOD_NOT_ALLOWED);
    let allow = resp
        .headers()
        .get("allow")
        .unwrap()
        .to_str()
        .unwrap()
        .to_owned();
    assert!(allow.contains("GET"), "{allow}");
    let bytes = resp.into_body().collect().await.unwrap().to_bytes();
    let v: Value = serde_json::from_slice(&bytes).unwrap();
    assert_eq!(v["error"]["code"], "method_not_allowed", "{v}");
    assert!(
        v["error"]["message"].as_str().unwrap().contains("Allow"),
        "{v}"
    );
}

#[test]
fn a_body_that_never_finishes_gets_408_and_is_closed() {
    let dir = tempfile::tempdir().unwrap();
    let (mut child, addr) = serve_binary(dir.path());
    let t0 = Instant::now();
    let mut s = TcpStream::connect(&addr).unwrap();
    s.write_all(
        format!(
            "POST /api/simulations HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{{\"scenario\""
        )
        .as_bytes(),
    )
    .unwrap();
    s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    let mut answer = String::new();
    let _ = s.read_to_string(&mut answer);
    let took = t0.elapsed();
    child.kill().unwrap();
    child.wait().unwrap();
    println!("a body stalled after 11 of 100 bytes: answered and closed after {took:?}");
    assert!(answer.starts_with("HTTP/1.1 408"), "{answer}");
    assert!(answer.contains("request_timeout"), "{answer}");
    assert!(took < Duration::from_secs(30), "{took:?}");
}
