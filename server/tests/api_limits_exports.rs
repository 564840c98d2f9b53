//! The endpoints behind the pages: the limits panel (`/api/rig/limits`: tightened by the
//! controlling session at rest, recorded in the next sweep's run file, never loosened),
//! the exports of a stored parameter file (`/api/params/{id}/export` and `/exports`), a
//! sweep's analysis for the plots (`/api/runs/{id}/analysis`) and the scenarios' metric
//! windows (`/api/scenarios`).
#![allow(clippy::unwrap_used)]

mod api_common;

use std::time::Duration;

use api_common::*;
use axum::http::StatusCode;
use serde_json::json;

#[tokio::test]
async fn limits_are_tightened_recorded_in_the_run_file_and_never_loosened() {
    let dir = tempfile::tempdir().unwrap();
    let st = state(dir.path());
    let app = armed_app(&st).await;
    let (s, v) = call(&app, "GET", "/api/rig/limits", Some(ALICE), None).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["fields"].as_array().unwrap().len(), 10);
    assert_eq!(v["editable"], true, "{v}");
    let thrust = &v["fields"][4];
    assert_eq!(
        (&thrust["field"], &thrust["unit"], &thrust["bench"]),
        (&json!("max_thrust_n"), &json!("N"), &json!(65.0))
    );

    // Another session may not; a value past the bench's is refused naming the field.
    let (s, v) = call(
        &app,
        "POST",
        "/api/rig/limits",
        Some(BOB),
        Some(json!({"max_thrust_n": 30})),
    )
    .await;
    assert_eq!(
        (s, &v["error"]["code"]),
        (StatusCode::CONFLICT, &json!("rig_busy"))
    );
    for (body, field, words) in [
        (
            json!({"max_thrust_n": 100}),
            "max_thrust_n",
            "above this bench's 65 N",
        ),
        (
            json!({"min_voltage_v": 10}),
            "min_voltage_v",
            "below this bench's 18 V",
        ),
        (json!({"max_current_a": -1}), "max_current_a", "above 0 A"),
    ] {
        let (s, v) = call(&app, "POST", "/api/rig/limits", Some(ALICE), Some(body)).await;
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{v}");
        assert_eq!(v["error"]["field"], field, "{v}");
        assert!(
            v["error"]["message"].as_str().unwrap().contains(words),
            "{v}"
        );
    }
    let (s, v) = call(
        &app,
        "POST",
        "/api/rig/limits",
        Some(ALICE),
        Some(json!({"max_thrust": 30})),
    )
    .await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "unknown field: {v}");

    let (s, v) = call(
        &app,
        "POST",
        "/api/rig/limits",
        Some(ALICE),
        Some(json!({"max_thrust_n": 40, "max_speed_rpm": 9000})),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["limits"]["max_thrust_n"], 40.0);
    assert_eq!(v["bench_limits"]["max_thrust_n"], 65.0);
    let (_, rig) = call(&app, "GET", "/api/rig", Some(ALICE), None).await;
    assert_eq!(rig["limits"]["max_speed_rpm"], 9000.0, "{rig}");

    // The next sweep runs under them and its run file says so.
    let job = finish_job(&app, "/api/sweeps", short_sweep(), Duration::from_secs(30)).await;
    assert_eq!(job["status"], "done", "{job}");
    let id = job["id"].as_str().unwrap();
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("runs").join(id).join("rig/run.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(meta["limits"]["max_thrust_n"], 40.0, "{meta}");
    assert_eq!(meta["limits"]["max_speed_rpm"], 9000.0, "{meta}");

    // While the motor turns nothing changes.
    set_duty(&app, ALICE, 0.2).await;
    tokio::time::sleep(Duration::from_millis(300)).await;
    let (s, v) = call(
        &app,
        "POST",
        "/api/rig/limits",
        Some(ALICE),
        Some(json!({"max_thrust_n": 30})),
    )
    .await;
    assert_eq!(
        (s, &v["error"]["code"]),
        (StatusCode::CONFLICT, &json!("motor_running")),
        "{v}"
    );
    let (_, v) = call(&app, "GET", "/api/rig/limits", Some(ALICE), None).await;
    assert_eq!(v["editable"], false, "{v}");
    assert!(v["why_not"].as_str().unwrap().contains("turning"), "{v}");
}

#[tokio::test]
async fn a_stored_parameter_file_exports_to_every_target_and_a_sweep_is_analysed() {
    let dir = tempfile::tempdir().unwrap();
    let st = state(dir.path());
    let app = armed_app(&st).await;
    let job = finish_job(&app, "/api/sweeps", short_sweep(), Duration::from_secs(30)).await;
    assert_eq!(job["status"], "done", "{job}");
    let run = job["id"].as_str().unwrap().to_owned();
    let (s, fit) = call(&app, "POST", "/api/identify", Some(ALICE), None).await;
    assert_eq!(s, StatusCode::OK, "{fit}");
    let params = fit["params_id"].as_str().unwrap().to_owned();

    // The file, as a download named as its tools expect.
    let uri = format!("/api/params/{params}/export?format=px4");
    let (s, disposition, body) = get_bytes(&app, &uri, "content-disposition").await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(disposition, "attachment; filename=\"15x8.params\"");
    let text = String::from_utf8(body).unwrap();
    assert!(text.contains("THR_MDL_FAC"), "{text}");
    assert!(text.contains(&run), "the header names the run: {text}");
    assert!(!text.contains(&dir.path().display().to_string()), "{text}");

    // `latest` is the current file; the vehicle gives ArduPilot's hover thrust.
    let uri = "/api/params/latest/export?format=ardupilot&mass_kg=2&rotors=4";
    let (s, _, body) = get_bytes(&app, uri, "content-type").await;
    assert_eq!(s, StatusCode::OK);
    let text = String::from_utf8(body).unwrap();
    let hover: f64 = text
        .lines()
        .find_map(|l| l.strip_prefix("MOT_THST_HOVER,"))
        .unwrap_or_else(|| panic!("{text}"))
        .trim()
        .parse()
        .unwrap();
    assert!(hover > 0.0 && hover < 1.0, "{hover}");

    // 400: outside the description (a missing or unknown format, a value out of bounds or
    // of the wrong type); 422: each value valid, not together or not for this file.
    const BAD: StatusCode = StatusCode::BAD_REQUEST;
    const INVALID: StatusCode = StatusCode::UNPROCESSABLE_ENTITY;
    for (query, field, status) in [
        ("", "format", BAD),
        ("format=nope", "format", BAD),
        ("format=px4&mass_kg=2", "rotors", INVALID),
        ("format=px4&mass_kg=-2&rotors=4", "mass_kg", BAD),
        ("format=px4&rotors=four", "rotors", BAD),
        ("format=px4&prop=21x10", "prop", INVALID),
    ] {
        let (s, v) = call(
            &app,
            "GET",
            &format!("/api/params/{params}/export?{query}"),
            Some(ALICE),
            None,
        )
        .await;
        assert_eq!(s, status, "{query}: {v}");
        assert_eq!(v["error"]["field"], field, "{query}: {v}");
    }
    let (s, _) = call(
        &app,
        "GET",
        "/api/params/params-nope/export?format=px4",
        None,
        None,
    )
    .await;
    assert_eq!(s, StatusCode::NOT_FOUND);

    // Every target with its values and what it could not give.
    let (s, v) = call(
        &app,
        "GET",
        &format!("/api/params/{params}/exports"),
        None,
        None,
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["run"], run.as_str());
    let formats: Vec<&str> = v["exports"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["format"].as_str().unwrap())
        .collect();
    assert_eq!(
        formats,
        ["px4", "ardupilot", "gazebo", "rotorpy", "pybullet"]
    );
    let gazebo = &v["exports"][2]["export"];
    let motor_constant = gazebo["values"]
        .as_array()
        .unwrap()
        .iter()
        .find(|x| x["key"] == "motorConstant")
        .unwrap();
    let k_t = fit["propellers"]["15x8"]["k_t_n_per_rad_s2"]
        .as_f64()
        .unwrap();
    assert!((motor_constant["value"].as_f64().unwrap() / k_t - 1.0).abs() < 1e-9);
    assert!(
        v["exports"][1]["export"]["missing"]
            .as_array()
            .unwrap()
            .iter()
            .any(|m| m["key"] == "MOT_THST_HOVER"),
        "without a vehicle the hover value is missing, with the reason: {v}"
    );

    // The run's analysis: identify's report with power and efficiency per step, the models.
    let (s, a) = call(
        &app,
        "GET",
        &format!("/api/runs/{run}/analysis"),
        None,
        None,
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{a}");
    let perf = a["report"]["performance"].as_array().unwrap();
    assert_eq!(perf.len(), 3);
    assert_eq!(a["points"].as_array().unwrap().len(), 3);
    let top = &perf[2];
    let (pe, pm) = (
        top["electrical_power_w"].as_f64().unwrap(),
        top["mechanical_power_w"].as_f64().unwrap(),
    );
    assert!(pm > 0.0 && pm < pe, "{top}");
    assert!(
        (top["efficiency"]["motor"].as_f64().unwrap() - pm / pe).abs() < 1e-12,
        "{top}"
    );
    assert_eq!(a["speed_model"].as_array().unwrap().len(), 61);
    assert_eq!(a["command_model"].as_array().unwrap().len(), 61);
    assert!(!a.to_string().contains(&dir.path().display().to_string()));
    let (s, _) = call(&app, "GET", "/api/runs/nope/analysis", None, None).await;
    assert_eq!(s, StatusCode::NOT_FOUND);
}

#[tokio::test]
async fn the_scenarios_name_their_metric_windows() {
    let dir = tempfile::tempdir().unwrap();
    let app = thrustlab::app(state(dir.path()));
    let (s, v) = call(&app, "GET", "/api/scenarios", None, None).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let case1 = &v[0];
    assert_eq!(case1["name"], "case1");
    assert_eq!(case1["stable_stage_s"], json!([140.0, 200.0]));
    assert_eq!(case1["band_m"], 0.5);
    assert_eq!(v[2]["band_m"], 0.1, "flight-test");
}
