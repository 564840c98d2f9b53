//! `POST /api/identify` identifies the motor too (paper eqs. 16–20), from the stand-driver
//! run files a sweep leaves in `<data>/runs/<id>/rig/`:
//!
//! * a browser sweep on the virtual rig gives K_t, K_e, R_a and I₀ that match the rig's
//!   truth, and refuses J with the reason (its steps are slew-limited by default), so the
//!   next speed test falls back to the rig's b0 and says why;
//! * an unslewed browser sweep (duty steps, 250 Hz rows) gives J as well, and the
//!   next speed test runs on the identified `b0 = K_t/(J R_a)`;
//! * runs without rig files, or with unreadable ones, still give the propeller; the motor
//!   part says what went wrong.
#![allow(clippy::unwrap_used)]

mod api_common;

use std::time::{Duration, Instant};

use api_common::*;
use axum::Router;
use axum::http::StatusCode;
use serde_json::{Value, json};
use stand_driver::sim::{RigConfig, TrueParams};

/// One virtual rig (and one CLI sweep) at a time: the rig loops are timing-sensitive and
/// the machine is small.
static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// The virtual 15×8 rig's truth (the motor does not depend on the noise seed).
fn truth() -> TrueParams {
    RigConfig::preset("15x8", 1)
        .map(|c| TrueParams::new(&c))
        .unwrap()
}

/// `(value, [lo, hi])` of an estimate `{"value", "std_err", "ci95"}`.
fn est(v: &Value) -> (f64, [f64; 2]) {
    let ci = &v["ci95"];
    (
        v["value"]
            .as_f64()
            .unwrap_or_else(|| panic!("no value in {v}")),
        [ci[0].as_f64().unwrap(), ci[1].as_f64().unwrap()],
    )
}

/// `POST /api/identify` with `body`; the report.
async fn identify(app: &Router, body: Value) -> Value {
    let (s, rep) = call(app, "POST", "/api/identify", Some(ALICE), Some(body)).await;
    assert_eq!(s, StatusCode::OK, "{rep}");
    rep
}

/// A short ADRC speed step on the defaults; the result.
async fn speed_step(app: &Router) -> Value {
    let body = json!({"controller": "adrc", "adrc": {"omega_o": 150.0, "omega_c": 30.0},
        "step": {"from_rpm": 2000.0, "to_rpm": 3000.0, "hold_s": 0.8, "pre_s": 0.8}});
    let (s, v) = call(app, "POST", "/api/speed-tests", Some(ALICE), Some(body)).await;
    assert_eq!(s, StatusCode::ACCEPTED, "{v}");
    let job = wait_job(
        app,
        "/api/speed-tests",
        v["id"].as_str().unwrap(),
        Duration::from_secs(15),
    )
    .await;
    assert_eq!(job["status"], "done", "{job}");
    job["result"].clone()
}

/// The refusal of `parameter` in a motor report, if any.
fn refusal<'a>(motor: &'a Value, parameter: &str) -> Option<&'a str> {
    motor["not_identifiable"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["parameter"] == parameter)
        .map(|n| n["reason"].as_str().unwrap())
}

/// Runs sweep `body` on the rig to its end (done); its run id.
async fn sweep(app: &Router, body: Value) -> String {
    let job = finish_job(app, "/api/sweeps", body, Duration::from_secs(25)).await;
    job["id"].as_str().unwrap().to_owned()
}

#[tokio::test]
async fn a_browser_sweep_identifies_the_motor_constants_and_says_why_not_j() {
    let _turn = ONE_AT_A_TIME.lock().await;
    let t = truth();
    let dir = tempfile::tempdir().unwrap();
    let st = state(dir.path());
    let app = armed_app(&st).await;
    // Six settled steady states span the current range the electrical fits need.
    let plan = json!({"prop": "15x8", "plan": {"kind": "steps", "from": 0.2, "to": 0.7,
        "count": 6, "settle_s": 0.6, "measure_s": 0.3}});
    let t0 = Instant::now();
    let id = sweep(&app, plan).await;
    let sweep_s = t0.elapsed().as_secs_f64();

    let rep = identify(&app, json!({"runs": [id]})).await;
    let p = &rep["propellers"]["15x8"];
    assert!(p["c_th"]["value"].as_f64().unwrap() > 0.0, "{p}");
    let m = &p["motor"];
    assert_eq!(m["runs"], json!([id]), "{m}");
    assert_eq!(m["runs_without_rig_files"], json!([]), "{m}");
    assert_eq!(m["status"], "partial", "{m}");
    assert!(m["error"].is_null(), "{m}");

    // Steady state: U = R_a I + K_e ω and Q = K_t (I − I₀) from the ESC's motor voltage and
    // current. R_a and K_e: the truth inside the 95 % interval or within 1 % of it (the
    // sample count per step varies with scheduling, and with it the interval).
    for (key, truth) in [
        ("r_a_ohm", t.r_a_ohm),
        ("k_e_v_s_per_rad", t.k_e_v_s_per_rad),
    ] {
        let (v, ci) = est(&m[key]);
        assert!(
            (ci[0] <= truth && truth <= ci[1]) || (v - truth).abs() <= 0.01 * truth,
            "{key} = {v} (95 % {ci:?}), truth {truth}"
        );
        assert!(
            ci[0] < v && v < ci[1] && ci[1] - ci[0] < 0.1 * v,
            "{key}: {ci:?}"
        );
    }
    // K_t: the straight torque line folds the viscous friction B ω into its slope, which
    // biases it by about 1 % on this rig; 2.5 %.
    assert_eq!(m["k_t_source"], "torque fit: Q = K_t (I − I₀)", "{m}");
    let (k_t, _) = est(&m["k_t_nm_per_a"]);
    assert!(
        (k_t - t.k_t_nm_per_a).abs() < 0.025 * t.k_t_nm_per_a,
        "K_t = {k_t}, truth {}",
        t.k_t_nm_per_a
    );
    // I₀ is the friction in current units: at least the Coulomb part T_f/K_t, at most with
    // the viscous part at the top speed added.
    let (i0, _) = est(&m["i0_a"]);
    let w_max = p["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|q| q["speed_rpm"].as_f64().unwrap() * std::f64::consts::PI / 30.0)
        .fold(0.0, f64::max);
    let (lo, hi) = (
        t.t_f_nm / t.k_t_nm_per_a,
        (t.t_f_nm + t.b_nm_s_per_rad * w_max) / t.k_t_nm_per_a,
    );
    assert!(
        0.9 * lo < i0 && i0 < 1.1 * hi,
        "I₀ = {i0} A, expected {lo}…{hi} A"
    );
    let (kv, _) = est(&m["kv_rpm_per_v"]);
    assert!(
        (kv - t.kv_rpm_per_v).abs() < 0.02 * t.kv_rpm_per_v,
        "Kv = {kv}"
    );

    // J (and B, T_f, L_a) refused, and the reason is the data's: the browser's steps are
    // slew-limited ramps, not duty steps.
    assert!(m["j_kg_m2"].is_null() && m["dynamic"].is_null(), "{m}");
    let why_j = refusal(m, "j").unwrap();
    assert!(why_j.contains("slew"), "J refused: {why_j}");
    assert!(refusal(m, "l_a").is_some(), "{m}");
    assert!(
        !why_j.contains(dir.path().to_str().unwrap()),
        "no server paths: {why_j}"
    );

    // The parameter file holds what was identified, SI keys, and why J is not there.
    let (s, file) = call(&app, "GET", rep["params_url"].as_str().unwrap(), None, None).await;
    assert_eq!(s, StatusCode::OK, "{file}");
    let pm = &file["propellers"]["15x8"]["motor"];
    for key in ["k_t_nm_per_a", "k_e_v_s_per_rad", "r_a_ohm", "i0_a"] {
        assert_eq!(pm[key], m[key], "{key}: {pm}");
    }
    assert!(pm["j_kg_m2"].is_null(), "{pm}");
    assert_eq!(refusal(pm, "j"), Some(why_j));

    // So the next speed test runs on the rig's b0, and says why.
    let rig_b0 = st.info().b0();
    let r = speed_step(&app).await;
    assert_eq!(r["b0_source"], "rig preset", "{r}");
    assert_eq!(r["gains"]["b0"].as_f64().unwrap(), rig_b0);
    let note = r["b0_note"].as_str().unwrap();
    let params_id = rep["params_id"].as_str().unwrap();
    assert!(
        note.contains(params_id) && note.contains(" J") && note.contains(why_j),
        "{note}"
    );
    println!(
        "browser sweep {sweep_s:.1} s: R_a = {:.5} Ω, K_e = {:.6} V·s/rad, K_t = {k_t:.6} N·m/A, I₀ = {i0:.3} A; J refused: {why_j}",
        est(&m["r_a_ohm"]).0,
        est(&m["k_e_v_s_per_rad"]).0
    );
}

#[tokio::test]
async fn an_unslewed_browser_sweep_gives_j_and_the_speed_test_runs_on_the_identified_b0() {
    let _turn = ONE_AT_A_TIME.lock().await;
    let t = truth();
    let dir = tempfile::tempdir().unwrap();
    let st = state(dir.path());
    let app = armed_app(&st).await;
    // Duty steps (no slew limit), 250 Hz rows: the step responses resolve the mechanical
    // time constant.
    let plan = json!({"prop": "15x8", "unslewed": true, "plan": {"kind": "steps",
        "from": 0.2, "to": 0.65, "count": 7, "settle_s": 0.6, "measure_s": 0.3}});
    let id = sweep(&app, plan).await;

    let rep = identify(&app, json!({"runs": [id]})).await;
    let m = &rep["propellers"]["15x8"]["motor"];
    assert_eq!(m["status"], "identified", "{m}");
    // A step whose samples turn irregular early (the host loop descheduled on a loaded
    // machine) is left out; enough remain.
    assert!(m["dynamic"]["steps"].as_u64().unwrap() >= 2, "{m}");
    // The CLI's own test of 1 kHz rows allows 3 %: R_a and K_e are held at their
    // steady-state values, the ESC applies a new duty part-way through a sample, the
    // tachometer reads whole r/min. These 250 Hz rows measured +0.8 and +1.0 %, the truth
    // inside the interval: the truth inside the 95 % interval or within 3 %.
    let (j, ci) = est(&m["j_kg_m2"]);
    assert!(
        (ci[0] <= t.j_kg_m2 && t.j_kg_m2 <= ci[1]) || (j - t.j_kg_m2).abs() < 0.03 * t.j_kg_m2,
        "J = {j} (95 % {ci:?}), truth {}",
        t.j_kg_m2
    );
    assert!(ci[0] < j && j < ci[1] && ci[1] - ci[0] < 0.2 * j, "{ci:?}");
    let why_l = refusal(m, "l_a").unwrap();
    assert!(!why_l.is_empty());
    assert!(refusal(m, "j").is_none(), "{m}");

    // The speed test's default b0 is the identified K_t/(J R_a).
    let (k_t, r_a) = (est(&m["k_t_nm_per_a"]).0, est(&m["r_a_ohm"]).0);
    let b0 = k_t / (j * r_a);
    let b0_true = t.k_t_nm_per_a / (t.j_kg_m2 * t.r_a_ohm);
    assert!(
        (b0 - b0_true).abs() < 0.05 * b0_true,
        "b0 {b0} vs {b0_true}"
    );
    let (_, d) = call(&app, "GET", "/api/speed-tests/defaults", None, None).await;
    assert_eq!(d["b0_source"], "identified", "{d}");
    assert_eq!(d["b0_params_id"], rep["params_id"], "{d}");
    assert!((d["b0"].as_f64().unwrap() / b0 - 1.0).abs() < 1e-12, "{d}");
    arm(&app, ALICE).await;
    let r = speed_step(&app).await;
    assert_eq!(r["b0_source"], "identified", "{r}");
    assert!(
        (r["gains"]["b0"].as_f64().unwrap() / b0 - 1.0).abs() < 1e-12,
        "{r}"
    );
    println!(
        "unslewed browser sweep: J = {j:.4e} kg·m² (95 % {ci:?}, truth {:.4e}), b0 = {b0:.1} (truth {b0_true:.1}) (rad/s²)/V",
        t.j_kg_m2
    );
}

/// A sweep run record with `steps` (`F = c_th n²`, `Q = c_q n²`), stored without rig files.
fn store_sweep(st: &thrustlab::AppState, id: &str, prop: &str, c_th: f64) {
    use stand_driver::program::sweep::StepResult;
    let steps: Vec<StepResult> = [2000.0, 3000.0, 4000.0, 5000.0f64]
        .iter()
        .map(|n| StepResult {
            duty: n / 10000.0,
            thrust_n: c_th * n * n,
            thrust_std_n: 0.01,
            speed_rpm: *n,
            torque_nm: 0.02 * c_th * n * n,
            current_a: 5.0,
            voltage_v: 22.2,
        })
        .collect();
    let report = thrustlab::sweep::SweepReport {
        run_id: id.into(),
        prop: prop.into(),
        plan: stand_driver::sweep::SweepPlan::default(),
        unslewed: false,
        steps,
        outcome: stand_driver::runfile::Outcome::Completed,
    };
    let meta = thrustlab::storage::RunMeta {
        id: id.into(),
        kind: thrustlab::jobs::JobKind::Sweep,
        created: "2026-12-14T00:00:00Z".into(),
        label: format!("{prop} sweep"),
        prop: Some(prop.into()),
        status: thrustlab::jobs::JobStatus::Done,
        files: vec![],
    };
    st.storage
        .save_run(&meta, &serde_json::to_value(&report).unwrap(), &[])
        .unwrap();
}

#[tokio::test]
async fn runs_without_or_with_broken_rig_files_still_give_the_propeller() {
    let _turn = ONE_AT_A_TIME.lock().await;
    let dir = tempfile::tempdir().unwrap();
    let st = state(dir.path());
    let app = thrustlab::app(st.clone());
    let old = "sweep-20261201T000000Z-0000old1";
    let broken = "sweep-20261201T000000Z-0broken1";
    store_sweep(&st, old, "15x8", 6.9e-7);
    store_sweep(&st, broken, "21x10", 1.8e-6);
    let rig = dir.path().join("runs").join(broken).join("rig");
    std::fs::create_dir_all(&rig).unwrap();
    std::fs::write(
        rig.join("summary.csv"),
        "Step,ESC duty (%),Thrust (N),Motor Optical Speed (RPM)\n0,20,oops,3000\n",
    )
    .unwrap();

    let rep = identify(&app, json!({"runs": [old, broken]})).await;
    for (prop, c_th) in [("15x8", 6.9e-7), ("21x10", 1.8e-6)] {
        let v = rep["propellers"][prop]["c_th"]["value"].as_f64().unwrap();
        assert!((v / c_th - 1.0).abs() < 1e-9, "{prop}: C_th = {v}");
    }
    let m = &rep["propellers"]["15x8"]["motor"];
    assert_eq!(m["status"], "no_rig_files", "{m}");
    assert_eq!(m["runs_without_rig_files"], json!([old]), "{m}");
    assert!(m["error"].as_str().unwrap().contains(old), "{m}");
    assert!(m["k_t_nm_per_a"].is_null(), "{m}");
    let m = &rep["propellers"]["21x10"]["motor"];
    assert_eq!(m["status"], "failed", "{m}");
    let e = m["error"].as_str().unwrap();
    // The importer's message: the file, the line and the column, without the server's path.
    assert!(
        e.contains(broken) && e.contains("summary.csv:2") && e.contains("oops"),
        "{e}"
    );
    assert!(!e.contains(dir.path().to_str().unwrap()), "{e}");
    // Nothing of the motor in the parameter file, so b0 stays the rig's, saying so.
    let file = st.params.lock().unwrap().clone().unwrap();
    assert!(file.propellers["15x8"].motor.is_none(), "{file:?}");
    assert!(file.propellers["21x10"].motor.is_none(), "{file:?}");
    let (_, d) = call(&app, "GET", "/api/speed-tests/defaults", None, None).await;
    assert_eq!(d["b0_source"], "rig preset", "{d}");
    assert!(
        d["b0_note"]
            .as_str()
            .unwrap()
            .contains("no motor constants"),
        "{d}"
    );
}
