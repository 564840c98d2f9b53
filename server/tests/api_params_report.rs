//! The identified parameters survive a restart (`GET /api/params/latest`), and a sweep's
//! HTML report is served (`GET /api/runs/{id}/report`).
#![allow(clippy::unwrap_used)]

mod api_common;

use std::time::Duration;

use api_common::*;
use axum::http::StatusCode;
use serde_json::json;

/// The status, content type and body text of `GET uri`.
async fn get_text(app: &axum::Router, uri: &str) -> (StatusCode, String, String) {
    let (status, ctype, body) = get_bytes(app, uri, "content-type").await;
    (status, ctype, String::from_utf8(body).unwrap())
}

#[tokio::test]
async fn identified_parameters_survive_a_restart_and_a_sweep_has_a_report() {
    let dir = tempfile::tempdir().unwrap();
    let st = state(dir.path());
    let app = armed_app(&st).await;
    let (s, v) = call(&app, "GET", "/api/params/latest", None, None).await;
    assert_eq!(s, StatusCode::NOT_FOUND, "{v}");
    assert_eq!(v["error"]["code"], "not_found");
    assert!(
        v["error"]["message"].as_str().unwrap().contains("identify"),
        "{v}"
    );
    let id = start_job(&app, "/api/sweeps", short_sweep()).await;
    let job = wait_job(&app, "/api/sweeps", &id, Duration::from_secs(20)).await;
    assert_eq!(job["status"], "done", "{job}");
    // The browser sweep's run files: the ESC's mechanical speed as RCbenchmark's `Motor
    // Electrical Speed (RPM)`, its eRPM from the run's 7 pole pairs, the efficiencies.
    let summary =
        std::fs::read_to_string(dir.path().join("runs").join(&id).join("rig/summary.csv")).unwrap();
    let mut lines = summary.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| {
        header
            .iter()
            .position(|h| *h == n)
            .unwrap_or_else(|| panic!("{n}"))
    };
    for line in lines {
        let f: Vec<f64> = line
            .split(',')
            .map(|x| x.parse().unwrap_or(f64::NAN))
            .collect();
        let (elec, opt) = (
            f[col("Motor Electrical Speed (RPM)")],
            f[col("Motor Optical Speed (RPM)")],
        );
        assert!(
            (elec - opt).abs() < 0.05 * opt,
            "{elec} against {opt} r/min"
        );
        assert!((f[col("ESC eRPM (electrical r/min)")] / elec - 7.0).abs() < 1e-9);
        assert!(f[col("Overall Efficiency (gf/W)")] > 1.0, "{line}");
    }
    let (s, rep) = call(&app, "POST", "/api/identify", Some(ALICE), Some(json!({}))).await;
    assert_eq!(s, StatusCode::OK, "{rep}");
    let (s, latest) = call(&app, "GET", "/api/params/latest", None, None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(latest["id"], rep["params_id"]);

    // The report of the sweep, from its rig files.
    let (s, ctype, html) =
        get_text(&app, &format!("/api/runs/{id}/report?mass_kg=2&rotors=4")).await;
    assert_eq!(s, StatusCode::OK, "{html}");
    assert!(ctype.starts_with("text/html"), "{ctype}");
    assert!(html.starts_with("<!doctype html>"));
    assert!(html.matches("<svg").count() >= 3);
    assert!(html.contains("THR_MDL_FAC") && html.contains("MOT_THST_HOVER"));
    let root = dir.path().display().to_string();
    assert!(!html.contains(&root), "the data directory is not shown");
    let (s, _, body) = get_text(&app, &format!("/api/runs/{id}/report?mass_kg=2")).await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
    let (s, _, _) = get_text(&app, "/api/runs/nope/report").await;
    assert_eq!(s, StatusCode::NOT_FOUND);

    // A restart: a new server on the same data directory.
    drop(app);
    drop(st);
    let st = state(dir.path());
    let app = thrustlab::app(st.clone());
    let (s, again) = call(&app, "GET", "/api/params/latest", None, None).await;
    assert_eq!(s, StatusCode::OK, "{again}");
    assert_eq!(again["id"], latest["id"]);
    let c_th = |v: &serde_json::Value| {
        v["propellers"]["15x8"]["c_th_n_per_rpm2"]["value"]
            .as_f64()
            .unwrap()
    };
    assert!((c_th(&again) / c_th(&latest) - 1.0).abs() < 1e-12);
    assert!(st.current_params().is_some());
}
