//! Happy paths of every endpoint on the virtual rig, plus the controller rules and estop.
#![allow(clippy::unwrap_used)]

mod api_common;

use std::time::Duration;

use api_common::*;
use axum::http::StatusCode;
use serde_json::json;

#[tokio::test]
async fn health_openapi_and_rig_state() {
    let dir = tempfile::tempdir().unwrap();
    let st = state(dir.path());
    let app = ready_app(&st).await;
    let (s, v) = call(&app, "GET", "/api/health", None, None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(
        v,
        json!({"status": "ok", "version": "0.1.0", "rig": "virtual"})
    );
    let (s, v) = call(&app, "GET", "/api/openapi.json", None, None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(v["openapi"], "3.1.0");
    for p in [
        "/api/rig/arm",
        "/api/rig/mount",
        "/api/sweeps/{id}",
        "/api/speed-tests",
        "/api/identify",
        "/api/stream",
        "/api/simulations/{id}",
        "/api/runs/{id}/files/{name}",
        "/api/openapi.json",
    ] {
        assert!(v["paths"][p].is_object(), "{p} undocumented");
    }
    let (s, v) = call(&app, "GET", "/api/rig", Some(ALICE), None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(v["armed"], false);
    assert_eq!(v["cutoff"], json!(null));
    assert_eq!(v["you_control"], false);
    for k in [
        "duty",
        "speed_rpm",
        "thrust_n",
        "motor_current_a",
        "battery_current_a",
        "voltage_v",
    ] {
        assert!(v[k].is_number(), "{k} missing: {v}");
    }
}

#[tokio::test]
async fn pages_and_assets_are_served_with_a_session_cookie() {
    let dir = tempfile::tempdir().unwrap();
    let app = thrustlab::app(state(dir.path()));
    let resp = tower::ServiceExt::oneshot(app.clone(), request("GET", "/", None, None))
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::OK);
    let cookie = resp.headers()["set-cookie"].to_str().unwrap().to_owned();
    assert!(cookie.starts_with("thrustlab_session="), "{cookie}");
    for page in [
        "/rig",
        "/sweep",
        "/identify",
        "/speed",
        "/altitude",
        "/runs",
    ] {
        let resp = tower::ServiceExt::oneshot(app.clone(), request("GET", page, Some(ALICE), None))
            .await
            .unwrap();
        assert_eq!(resp.status(), StatusCode::OK, "{page}");
    }
    let (s, v) = call(&app, "GET", "/nope", None, None).await;
    assert_eq!(s, StatusCode::NOT_FOUND);
    assert_eq!(v["error"]["code"], "not_found");
    let (s, _) = call(&app, "GET", "/static/no-such.css", None, None).await;
    assert_eq!(s, StatusCode::NOT_FOUND);
}

#[tokio::test]
async fn arming_needs_confirmation_and_one_controller_at_a_time() {
    let dir = tempfile::tempdir().unwrap();
    let app = ready_app(&state(dir.path())).await;
    let (s, v) = call(&app, "POST", "/api/rig/arm", Some(ALICE), Some(json!({}))).await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(
        v["error"]["message"].as_str().unwrap().contains("confirm"),
        "{v}"
    );
    arm(&app, ALICE).await;
    let (_, v) = call(&app, "GET", "/api/rig", Some(ALICE), None).await;
    assert_eq!(
        (v["armed"].clone(), v["you_control"].clone()),
        (json!(true), json!(true))
    );
    // Bob may watch but not act.
    let (_, v) = call(&app, "GET", "/api/rig", Some(BOB), None).await;
    assert_eq!(v["you_control"], false);
    for (uri, body) in [
        ("/api/rig/arm", Some(json!({"confirm": true}))),
        ("/api/rig/disarm", None),
        ("/api/rig/duty", Some(json!({"duty": 0.2}))),
        ("/api/sweeps", Some(short_sweep())),
    ] {
        let (s, v) = call(&app, "POST", uri, Some(BOB), body).await;
        assert_eq!(s, StatusCode::CONFLICT, "{uri}: {v}");
        assert_eq!(v["error"]["code"], "rig_busy", "{uri}");
    }
    // Disarming releases control to the next one.
    let (s, _) = call(&app, "POST", "/api/rig/disarm", Some(ALICE), None).await;
    assert_eq!(s, StatusCode::OK);
    arm(&app, BOB).await;
}

#[tokio::test]
async fn estop_from_a_viewer_latches_and_stops_the_motor() {
    let dir = tempfile::tempdir().unwrap();
    let st = state(dir.path());
    let app = armed_app(&st).await;
    let (s, v) = set_duty(&app, ALICE, 0.4).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    tokio::time::sleep(Duration::from_millis(800)).await;
    let before = st.rig.status().sample.speed_rpm().unwrap_or(0.0);
    assert!(before > 2000.0, "spinning at {before}");
    let (s, v) = call(&app, "POST", "/api/rig/estop", Some(BOB), None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(v["cutoff"]["reason"], "emergency_stop");
    assert_eq!(v["armed"], false);
    assert_eq!(v["duty"], 0.0);
    // Latched: no arming until cleared.
    let (s, v) = call(
        &app,
        "POST",
        "/api/rig/arm",
        Some(ALICE),
        Some(json!({"confirm": true})),
    )
    .await;
    assert_eq!(
        (s, v["error"]["code"].clone()),
        (StatusCode::CONFLICT, json!("cutoff_latched"))
    );
    // Zero duty from the estop on: the propeller's drag slows it down.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let rpm = st.rig.status().sample.speed_rpm().unwrap_or(0.0);
    assert!(
        rpm < 0.6 * before,
        "still at {rpm} of {before} r/min after the estop"
    );
    let (s, v) = call(&app, "POST", "/api/rig/clear", Some(ALICE), None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(
        (v["cutoff"].clone(), v["armed"].clone()),
        (json!(null), json!(false))
    );
    arm(&app, ALICE).await;
}

#[tokio::test]
async fn sweep_runs_files_identify_and_params() {
    let dir = tempfile::tempdir().unwrap();
    let st = state(dir.path());
    let app = ready_app(&st).await;
    // Not armed: refused, nothing queued.
    let (s, v) = call(
        &app,
        "POST",
        "/api/sweeps",
        Some(ALICE),
        Some(short_sweep()),
    )
    .await;
    assert_eq!(
        (s, v["error"]["code"].clone()),
        (StatusCode::CONFLICT, json!("not_armed"))
    );
    let (s, _) = call(&app, "POST", "/api/rig/tare", Some(ALICE), None).await;
    assert_eq!(s, StatusCode::OK);
    arm(&app, ALICE).await;
    let id = start_job(&app, "/api/sweeps", short_sweep()).await;
    let job = wait_job(&app, "/api/sweeps", &id, Duration::from_secs(20)).await;
    assert_eq!(job["status"], "done", "{job}");
    let steps = job["result"]["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 3);
    let thrust: Vec<f64> = steps
        .iter()
        .map(|s| s["thrust_n"].as_f64().unwrap())
        .collect();
    assert!(
        thrust[0] > 1.0 && thrust[0] < thrust[1] && thrust[1] < thrust[2],
        "{thrust:?}"
    );
    // Each step obeys F = C_th n² of the 15x8 preset within 5 % (settled, tared).
    for s in steps {
        let n = s["speed_rpm"].as_f64().unwrap();
        let f = s["thrust_n"].as_f64().unwrap();
        assert!((f - 6.9225e-7 * n * n).abs() / f < 0.05, "{s}");
    }
    assert_eq!(st.rig.status().duty, 0.0, "motor to zero after the sweep");
    // The run is listed, downloadable and deletable.
    let (_, runs) = call(&app, "GET", "/api/runs", None, None).await;
    assert_eq!(runs[0]["id"], id.as_str());
    assert_eq!(runs[0]["kind"], "sweep");
    assert_eq!(runs[0]["prop"], "15x8");
    assert!(runs[0]["created"].as_str().unwrap().ends_with('Z'));
    let (s, run) = call(&app, "GET", &format!("/api/runs/{id}"), None, None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(run["result"]["steps"].as_array().unwrap().len(), 3);
    let resp = tower::ServiceExt::oneshot(
        app.clone(),
        request(
            "GET",
            &format!("/api/runs/{id}/files/steps.csv"),
            None,
            None,
        ),
    )
    .await
    .unwrap();
    assert_eq!(resp.status(), StatusCode::OK);
    assert!(
        resp.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/csv")
    );
    let body = http_body_util::BodyExt::collect(resp.into_body())
        .await
        .unwrap()
        .to_bytes();
    let text = String::from_utf8(body.to_vec()).unwrap();
    assert!(
        text.starts_with("duty,thrust_n,thrust_std_n,speed_rpm,torque_nm,current_a,voltage_v\n")
    );
    assert_eq!(text.lines().count(), 4);
    let (s, _) = call(
        &app,
        "GET",
        &format!("/api/runs/{id}/files/..%2Frun.json"),
        None,
        None,
    )
    .await;
    assert_eq!(s, StatusCode::NOT_FOUND);
    // Identify from the latest sweep: C_th of the preset within its uncertainty (5 %).
    let (s, rep) = call(&app, "POST", "/api/identify", Some(ALICE), Some(json!({}))).await;
    assert_eq!(s, StatusCode::OK, "{rep}");
    let p = &rep["propellers"]["15x8"];
    let c_th = p["c_th"]["value"].as_f64().unwrap();
    assert!((c_th - 6.9225e-7).abs() / 6.9225e-7 < 0.03, "C_th = {c_th}");
    // The reaction torque also carries the bearing friction, so C_q comes out a little high.
    let c_q = p["c_q"]["value"].as_f64().unwrap();
    assert!(c_q > 1.5e-8 && c_q < 1.558e-8 * 1.15, "C_q = {c_q}");
    assert!(p["fit"]["r2"].as_f64().unwrap() > 0.99);
    assert_eq!(p["points"].as_array().unwrap().len(), 3);
    assert!(p["curve"].as_array().unwrap().len() > 10);
    let url = rep["params_url"].as_str().unwrap();
    let (s, params) = call(&app, "GET", url, None, None).await;
    assert_eq!(s, StatusCode::OK);
    // The one parameter file: versioned, each constant with its interval.
    assert_eq!(params["format"], "thrustlab-params", "{params}");
    assert_eq!(params["format_version"], 2);
    assert_eq!(
        params["propellers"]["15x8"]["c_th_n_per_rpm2"]["value"].as_f64(),
        Some(c_th)
    );
    assert!(st.current_params().is_some());
    // Explicit run list; a bad id names its index.
    let (s, v) = call(
        &app,
        "POST",
        "/api/identify",
        None,
        Some(json!({"runs": [id, "nope"]})),
    )
    .await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(
        v["error"]["message"].as_str().unwrap().contains("runs[1]"),
        "{v}"
    );
    delete_ok(&app, &format!("/api/runs/{id}")).await;
    let (s, _) = call(&app, "GET", &format!("/api/runs/{id}"), None, None).await;
    assert_eq!(s, StatusCode::NOT_FOUND);
}

#[tokio::test]
async fn cancelling_a_sweep_stops_the_motor_and_keeps_the_measured_steps() {
    let dir = tempfile::tempdir().unwrap();
    let st = state(dir.path());
    let app = armed_app(&st).await;
    let plan =
        json!({"plan": {"from": 0.3, "to": 0.6, "count": 20, "settle_s": 0.2, "measure_s": 0.1}});
    let id = start_job(&app, "/api/sweeps", plan).await;
    tokio::time::sleep(Duration::from_millis(1000)).await;
    // Anyone may stop the motor: cancel is not reserved to the controlling session.
    let (s, _) = call(
        &app,
        "POST",
        &format!("/api/sweeps/{id}/cancel"),
        Some(BOB),
        None,
    )
    .await;
    assert_eq!(s, StatusCode::OK);
    let job = wait_job(&app, "/api/sweeps", &id, Duration::from_secs(5)).await;
    assert_eq!(job["status"], "cancelled");
    let n = job["result"]["steps"].as_array().unwrap().len();
    assert!((1..20).contains(&n), "{n} steps kept");
    assert_eq!(st.rig.status().duty, 0.0);
    assert!(
        st.rig.status().armed,
        "cancel stops the job, not the session"
    );
}

#[tokio::test]
async fn a_real_socket_serves_health_and_rejects_a_foreign_host() {
    let dir = tempfile::tempdir().unwrap();
    let (_st, _app, addr) = serve_virtual(dir.path()).await;
    let resp = http_get(addr, "/api/health", None).await;
    assert!(
        resp.starts_with("HTTP/1.0 200") || resp.starts_with("HTTP/1.1 200"),
        "{resp}"
    );
    assert!(resp.contains("\"status\":\"ok\""), "{resp}");
    let resp = http_get(addr, "/api/health", Some("attacker.example")).await;
    assert!(resp.contains(" 403 "), "{resp}");
}

#[tokio::test]
async fn simulation_of_both_controllers_with_a_small_monte_carlo() {
    let dir = tempfile::tempdir().unwrap();
    let app = thrustlab::app(state(dir.path()));
    let (s, v) = call(
        &app,
        "POST",
        "/api/simulations",
        None,
        Some(json!({"scenario": "case9"})),
    )
    .await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(v["error"]["message"].as_str().unwrap().contains("scenario"));
    let (s, v) = call(
        &app,
        "POST",
        "/api/simulations",
        None,
        Some(json!({"monte_carlo": {"runs": 5001, "seed": 1}})),
    )
    .await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
    assert!(
        v["error"]["message"]
            .as_str()
            .unwrap()
            .contains("monte_carlo.runs")
    );
    let body =
        json!({"scenario": "case1", "controller": "both", "monte_carlo": {"runs": 4, "seed": 7}});
    let (s, v) = call(&app, "POST", "/api/simulations", None, Some(body)).await;
    assert_eq!(s, StatusCode::ACCEPTED, "{v}");
    let id = v["id"].as_str().unwrap().to_owned();
    let job = wait_job(&app, "/api/simulations", &id, Duration::from_secs(300)).await;
    assert_eq!(job["status"], "done", "{}", job["message"]);
    let r = &job["result"];
    for c in ["adrc", "pid"] {
        let m = &r["controllers"][c]["metrics"];
        assert!(m["mean_abs_error_m"].is_number(), "{c}: {m}");
        let series = &r["controllers"][c]["series"];
        let n = series["t_s"].as_array().unwrap().len();
        assert!(n > 10 && n <= 2000, "{n}");
        assert_eq!(series["z_m"].as_array().unwrap().len(), n);
    }
    // The scenario starts 10 m above the reference and ends near it.
    let z = r["controllers"]["adrc"]["series"]["z_m"]
        .as_array()
        .unwrap();
    assert!((z.last().unwrap().as_f64().unwrap() - 500.0).abs() < 1.0);
    let mc = &r["monte_carlo"];
    assert_eq!(mc["runs"], 4);
    for c in ["adrc", "pid"] {
        let m = &mc["controllers"][c];
        let f = m["converged_fraction"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&f), "{c}: {m}");
        assert!(m["envelope"]["p50_m"].as_array().unwrap().len() > 10, "{c}");
        assert!(m["percentiles"]["rms_error_m"]["p50"].is_number(), "{c}");
    }
    let (_, runs) = call(&app, "GET", "/api/runs", None, None).await;
    assert_eq!(runs[0]["kind"], "simulation");
}

#[tokio::test]
async fn rig_jobs_queue_one_behind_the_other() {
    let dir = tempfile::tempdir().unwrap();
    let app = armed_app(&state(dir.path())).await;
    let plan =
        json!({"plan": {"from": 0.2, "to": 0.3, "count": 2, "settle_s": 0.2, "measure_s": 0.1}});
    let a = start_job(&app, "/api/sweeps", plan.clone()).await;
    let b = start_job(&app, "/api/sweeps", plan).await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    let (_, jb) = call(&app, "GET", &format!("/api/sweeps/{b}"), None, None).await;
    assert_eq!(jb["status"], "queued", "{jb}");
    let (_, live) = call(&app, "GET", "/api/jobs", None, None).await;
    assert_eq!(live.as_array().unwrap().len(), 2);
    let ja = wait_job(&app, "/api/sweeps", &a, Duration::from_secs(10)).await;
    let jb = wait_job(&app, "/api/sweeps", &b, Duration::from_secs(10)).await;
    assert_eq!(
        (ja["status"].clone(), jb["status"].clone()),
        (json!("done"), json!("done"))
    );
}
