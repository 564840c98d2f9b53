//! Mounting another propeller preset on the virtual rig: `POST /api/rig/mount` and a sweep
//! that names the other preset swap the virtual bench (propeller, motor, ESC, limits), so
//! that one session sweeps the 15×8 and the 21×10 and identifies both side by side. The
//! rules: motor at rest, no job running, the controlling session only, never on hardware.
#![allow(clippy::unwrap_used)]

mod api_common;

use std::time::Duration;

use api_common::*;
use axum::http::StatusCode;
use serde_json::{Value, json};

/// True C_th of virtual bench `prop`, N/(r/min)².
fn true_c_th(prop: &str) -> f64 {
    use stand_driver::sim::{RigConfig, TrueParams};
    TrueParams::new(&RigConfig::preset(prop, 1).unwrap()).c_th_n_per_rpm2
}

async fn mount(app: &axum::Router, session: &str, prop: &str) -> (StatusCode, Value) {
    call(
        app,
        "POST",
        "/api/rig/mount",
        Some(session),
        Some(json!({"prop": prop})),
    )
    .await
}

async fn sweep(app: &axum::Router, prop: &str) -> Value {
    let mut body = short_sweep();
    body["prop"] = json!(prop);
    finish_job(app, "/api/sweeps", body, Duration::from_secs(30)).await
}

#[tokio::test]
async fn the_virtual_rig_mounts_either_preset_and_both_are_identified_side_by_side() {
    let dir = tempfile::tempdir().unwrap();
    let st = state(dir.path());
    let app = ready_app(&st).await;
    let (_, rig) = call(&app, "GET", "/api/rig", Some(ALICE), None).await;
    assert_eq!(
        (rig["prop"].as_str(), rig["virtual"].as_bool()),
        (Some("15x8"), Some(true))
    );
    let supply_15x8 = st.info().supply_v;

    // Refusals, each naming what to do.
    let (s, v) = mount(&app, ALICE, "10x4.5").await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{v}");
    assert!(
        v["error"]["message"].as_str().unwrap().starts_with("prop:"),
        "{v}"
    );
    arm(&app, ALICE).await;
    let (s, v) = mount(&app, BOB, "21x10").await;
    assert_eq!(
        (s, v["error"]["code"].as_str()),
        (StatusCode::CONFLICT, Some("rig_busy"))
    );
    let (s, _) = set_duty(&app, ALICE, 0.1).await;
    assert_eq!(s, StatusCode::OK);
    let (s, v) = mount(&app, ALICE, "21x10").await;
    assert_eq!(
        (s, v["error"]["code"].as_str()),
        (StatusCode::CONFLICT, Some("motor_running"))
    );
    set_duty(&app, ALICE, 0.0).await;
    // The runtime applies the zero at its next cycle; until then the motor still turns
    // (and a mount is refused, rightly).
    let t0 = std::time::Instant::now();
    while st.rig.status().duty != 0.0 {
        assert!(t0.elapsed() < Duration::from_secs(2), "duty 0 not applied");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }

    // Mounted: a new bench (12 S instead of 6 S), still armed by the same session.
    let (s, v) = mount(&app, ALICE, "21x10").await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(
        (v["prop"].as_str(), v["armed"].as_bool()),
        (Some("21x10"), Some(true))
    );
    assert!(
        st.info().supply_v > 1.5 * supply_15x8,
        "{} V",
        st.info().supply_v
    );
    ready(&st).await;

    // A sweep naming the other preset mounts it; then the 21×10 again.
    let small = sweep(&app, "15x8").await;
    assert_eq!(st.info().prop, "15x8");
    let large = sweep(&app, "21x10").await;
    assert_eq!(st.info().prop, "21x10");
    let top = |job: &Value| {
        let steps = job["result"]["steps"].as_array().unwrap();
        let s = steps.last().unwrap();
        s["thrust_n"].as_f64().unwrap() / s["speed_rpm"].as_f64().unwrap().powi(2)
    };
    assert!(
        top(&large) > 3.0 * top(&small),
        "{} vs {}",
        top(&large),
        top(&small)
    );

    // Identify picks the latest sweep of each propeller: both, each near its truth.
    let (s, v) = call(&app, "POST", "/api/identify", Some(ALICE), Some(json!({}))).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    for prop in ["15x8", "21x10"] {
        let truth = true_c_th(prop);
        let c_th = v["propellers"][prop]["c_th"]["value"].as_f64().unwrap();
        assert!(
            (c_th / truth - 1.0).abs() < 0.1,
            "{prop}: {c_th} against {truth}"
        );
    }
}

#[tokio::test]
async fn a_hardware_rig_refuses_to_mount() {
    use stand_driver::sim::VirtualRigConfig;
    let dir = tempfile::tempdir().unwrap();
    let cfg = VirtualRigConfig::preset("15x8", 2).unwrap();
    let st = state_with_rig(dir.path(), cfg, |i| {
        i.is_virtual = false;
        i.label = "serial:/dev/ttyUSB0:921600 + serial:/dev/ttyACM0:115200".into();
    });
    let app = ready_app(&st).await;
    let (s, v) = mount(&app, ALICE, "21x10").await;
    assert_eq!(
        (s, v["error"]["code"].as_str()),
        (StatusCode::CONFLICT, Some("hardware_rig")),
        "{v}"
    );
    assert!(
        v["error"]["message"].as_str().unwrap().contains("by hand"),
        "{v}"
    );
}
