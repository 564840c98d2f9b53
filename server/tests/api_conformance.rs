//! Real answers of the API (the rig, every kind of job and its run, identification, the
//! parameter file and its exports, errors) checked against the schemas the generated
//! description (`/api/openapi.json`) gives for them: the description tells the truth about
//! what the server sends, not only about what it takes.
#![allow(clippy::unwrap_used)]

mod api_common;

use std::time::Duration;

use api_common::*;
use axum::http::StatusCode;
use serde_json::{Value, json};

/// Asserts that `body`, answered with `status` by `method path` (the description's path,
/// `{id}` and all), matches the schema the description gives for it.
fn conforms(doc: &Value, method: &str, path: &str, status: StatusCode, body: &Value) {
    let op = &doc["paths"][path][method];
    assert!(op.is_object(), "{method} {path} is not described");
    let code = status.as_str();
    let schema = &op["responses"][code]["content"]["application/json"]["schema"];
    assert!(
        schema.is_object(),
        "{method} {path}: no JSON schema for {code} in {}",
        op["responses"]
    );
    let mut root = schema.clone();
    root.as_object_mut()
        .unwrap()
        .insert("components".into(), doc["components"].clone());
    let validator = jsonschema::validator_for(&root)
        .unwrap_or_else(|e| panic!("{method} {path} {code}: the schema does not compile: {e}"));
    let errors: Vec<String> = validator
        .iter_errors(body)
        .take(8)
        .map(|e| format!("  at `{}`: {e}", e.instance_path))
        .collect();
    let shown: String = body.to_string().chars().take(1500).collect();
    assert!(
        errors.is_empty(),
        "{method} {path} → {code} does not match its description:\n{}\nbody: {shown}",
        errors.join("\n")
    );
}

/// `method uri` as ALICE, checked against the description's `path`; the body.
async fn checked(
    app: &axum::Router,
    doc: &Value,
    (method, uri, path): (&str, &str, &str),
    body: Option<Value>,
    expect: StatusCode,
) -> Value {
    let (s, v) = call(app, method, uri, Some(ALICE), body).await;
    assert_eq!(s, expect, "{method} {uri}: {v}");
    conforms(doc, &method.to_lowercase(), path, s, &v);
    v
}

#[tokio::test]
async fn every_kind_of_answer_matches_the_description() {
    let dir = tempfile::tempdir().unwrap();
    let st = state(dir.path());
    let app = armed_app(&st).await;
    let (_, doc) = call(&app, "GET", "/api/openapi.json", None, None).await;
    const OK: StatusCode = StatusCode::OK;
    const ACCEPTED: StatusCode = StatusCode::ACCEPTED;

    for (uri, path) in [
        ("/api/health", "/api/health"),
        ("/api/rig", "/api/rig"),
        ("/api/rig/limits", "/api/rig/limits"),
        ("/api/jobs", "/api/jobs"),
        ("/api/speed-tests/defaults", "/api/speed-tests/defaults"),
        ("/api/scenarios", "/api/scenarios"),
        ("/api/runs", "/api/runs"),
    ] {
        checked(&app, &doc, ("GET", uri, path), None, OK).await;
    }

    // A sweep, an unslewed one (for the motor fit), a speed test and a simulation, each
    // accepted, read while live and once done.
    let jobs = [
        (
            "/api/sweeps",
            json!({"plan": {"from": 0.2, "to": 0.5, "count": 3, "settle_s": 0.4, "measure_s": 0.2}}),
        ),
        (
            "/api/speed-tests",
            json!({"step": {"from_rpm": 2000.0, "to_rpm": 2600.0, "pre_s": 0.3, "hold_s": 0.6}}),
        ),
        (
            "/api/simulations",
            json!({"scenario": "case1", "controller": "both",
                   "monte_carlo": {"runs": 2, "seed": 5}}),
        ),
    ];
    let mut ids = Vec::new();
    for (collection, body) in jobs {
        let item = format!("{collection}/{{id}}");
        let v = checked(
            &app,
            &doc,
            ("POST", collection, collection),
            Some(body),
            ACCEPTED,
        )
        .await;
        let id = v["id"].as_str().unwrap().to_owned();
        let uri = format!("{collection}/{id}");
        checked(&app, &doc, ("GET", &uri, &item), None, OK).await;
        let done = wait_job(&app, collection, &id, Duration::from_secs(120)).await;
        assert_eq!(done["status"], "done", "{done}");
        checked(&app, &doc, ("GET", &uri, &item), None, OK).await;
        ids.push((collection, id));
    }
    checked(&app, &doc, ("GET", "/api/jobs", "/api/jobs"), None, OK).await;
    checked(&app, &doc, ("GET", "/api/runs", "/api/runs"), None, OK).await;
    for (_, id) in &ids {
        let uri = format!("/api/runs/{id}");
        checked(&app, &doc, ("GET", &uri, "/api/runs/{id}"), None, OK).await;
    }
    let sweep = &ids[0].1;
    let uri = format!("/api/runs/{sweep}/analysis");
    checked(
        &app,
        &doc,
        ("GET", &uri, "/api/runs/{id}/analysis"),
        None,
        OK,
    )
    .await;

    // Identification, the parameter file it stores and its exports.
    let rep = checked(
        &app,
        &doc,
        ("POST", "/api/identify", "/api/identify"),
        Some(json!({})),
        OK,
    )
    .await;
    let params = rep["params_id"].as_str().unwrap();
    checked(
        &app,
        &doc,
        ("GET", "/api/params/latest", "/api/params/latest"),
        None,
        OK,
    )
    .await;
    let uri = format!("/api/params/{params}");
    checked(&app, &doc, ("GET", &uri, "/api/params/{id}"), None, OK).await;
    let uri = format!("/api/params/{params}/exports?mass_kg=2&rotors=4");
    checked(
        &app,
        &doc,
        ("GET", &uri, "/api/params/{id}/exports"),
        None,
        OK,
    )
    .await;

    // Cancel and delete of a live job.
    let body =
        json!({"plan": {"from": 0.2, "to": 0.4, "count": 10, "settle_s": 0.5, "measure_s": 0.5}});
    let v = checked(
        &app,
        &doc,
        ("POST", "/api/sweeps", "/api/sweeps"),
        Some(body),
        ACCEPTED,
    )
    .await;
    let id = v["id"].as_str().unwrap();
    let uri = format!("/api/sweeps/{id}/cancel");
    checked(
        &app,
        &doc,
        ("POST", &uri, "/api/sweeps/{id}/cancel"),
        None,
        OK,
    )
    .await;
    let uri = format!("/api/sweeps/{id}");
    checked(&app, &doc, ("DELETE", &uri, "/api/sweeps/{id}"), None, OK).await;

    // The rig's commands.
    let duty = Some(json!({"duty": 0.1}));
    checked(
        &app,
        &doc,
        ("POST", "/api/rig/duty", "/api/rig/duty"),
        duty,
        OK,
    )
    .await;
    checked(
        &app,
        &doc,
        ("POST", "/api/rig/heartbeat", "/api/rig/heartbeat"),
        None,
        OK,
    )
    .await;
    checked(
        &app,
        &doc,
        ("POST", "/api/rig/disarm", "/api/rig/disarm"),
        None,
        OK,
    )
    .await;

    // Errors, of the description and of the state.
    let bad = Some(json!({"plan": {"count": 201}}));
    let e = checked(
        &app,
        &doc,
        ("POST", "/api/sweeps", "/api/sweeps"),
        bad,
        StatusCode::BAD_REQUEST,
    )
    .await;
    assert_eq!(e["error"]["field"], "plan.count", "{e}");
    let e = checked(
        &app,
        &doc,
        ("POST", "/api/sweeps", "/api/sweeps"),
        Some(json!({})),
        StatusCode::CONFLICT,
    )
    .await;
    assert_eq!(e["error"]["code"], "not_armed", "{e}");
    checked(
        &app,
        &doc,
        ("GET", "/api/runs/nope", "/api/runs/{id}"),
        None,
        StatusCode::NOT_FOUND,
    )
    .await;
}
