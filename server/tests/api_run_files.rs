//! A browser sweep's run files: written as the sweep goes (so a crash leaves what was
//! measured), listed and downloadable with the run, refused for names that leave the run's
//! folder, and deleted with it.
#![allow(clippy::unwrap_used)]

mod api_common;

use std::path::Path;
use std::time::{Duration, Instant};

use api_common::*;
use axum::Router;
use axum::http::StatusCode;
use serde_json::{Value, json};

/// Lines of `path` (0 if it does not exist yet).
fn lines(path: &Path) -> usize {
    std::fs::read_to_string(path).map_or(0, |t| t.lines().count())
}

/// `GET uri`: status, headers' content disposition, body.
async fn download(app: &Router, uri: &str) -> (StatusCode, String, Vec<u8>) {
    get_bytes(app, uri, "content-disposition").await
}

#[tokio::test]
async fn a_sweep_writes_its_run_files_as_it_goes_and_lists_them() {
    let dir = tempfile::tempdir().unwrap();
    let app = armed_app(&state(dir.path())).await;
    // 12 steps of ≥ 0.5 s: long enough to look at the files half way.
    let plan = json!({"prop": "15x8", "plan": {"from": 0.3, "to": 0.6, "count": 12,
        "settle_s": 0.3, "measure_s": 0.2}});
    let id = start_job(&app, "/api/sweeps", plan).await;
    let rig = dir.path().join("runs").join(&id).join("rig");

    // While it runs: two steps summarised means their rows are on disk already.
    let t0 = Instant::now();
    while lines(&rig.join("summary.csv")) < 1 + 2 {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "no step on disk after 20 s"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let (_, job) = call(&app, "GET", &format!("/api/sweeps/{id}"), None, None).await;
    assert_eq!(job["status"], "running", "{job}");
    let raw_mid = lines(&rig.join("raw.csv"));
    // ≥ 0.5 s of 20 ms rows per step.
    assert!(raw_mid > 1 + 2 * 25, "{raw_mid} lines in raw.csv");
    let meta_mid: Value =
        serde_json::from_slice(&std::fs::read(rig.join("run.json")).unwrap()).unwrap();
    assert_eq!(meta_mid["outcome"]["status"], "running", "{meta_mid}");
    // What a crash now would leave is a run identify imports.
    let opts = identify::import::ImportOptions::default();
    let ds = identify::import::load(&rig, &opts).unwrap();
    assert!(ds.points.len() >= 2, "{} points", ds.points.len());
    // Such a crash: the files as they are now, in the data directory of a new server.
    let crashed = tempfile::tempdir().unwrap();
    let crashed_rig = crashed.path().join("runs").join(&id).join("rig");
    std::fs::create_dir_all(&crashed_rig).unwrap();
    for f in ["run.json", "summary.csv", "raw.csv"] {
        std::fs::copy(rig.join(f), crashed_rig.join(f)).unwrap();
    }

    let (s, v) = call(
        &app,
        "POST",
        &format!("/api/sweeps/{id}/cancel"),
        Some(ALICE),
        None,
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let job = wait_job(&app, "/api/sweeps", &id, Duration::from_secs(20)).await;
    assert_eq!(job["status"], "cancelled", "{job}");
    let steps = job["result"]["steps"].as_array().unwrap().len();
    assert!((2..12).contains(&steps), "{steps} steps");

    // The rig run.json is final: outcome, end time, counts of what the files hold.
    let meta: Value =
        serde_json::from_slice(&std::fs::read(rig.join("run.json")).unwrap()).unwrap();
    assert_eq!(meta["outcome"]["status"], "cancelled", "{meta}");
    assert!(meta["finished"].is_string(), "{meta}");
    assert_eq!(meta["steps_completed"], steps);
    let raw_end = lines(&rig.join("raw.csv"));
    println!("mid-sweep: {raw_mid} raw lines; cancelled after {steps} steps: {raw_end} raw lines");
    assert!(raw_end >= raw_mid, "{raw_end} < {raw_mid}");
    assert_eq!(meta["samples"], raw_end - 1);
    assert_eq!(lines(&rig.join("summary.csv")), 1 + steps);
    let ds = identify::import::load(&rig, &opts).unwrap();
    assert_eq!(ds.points.len(), steps);
    for p in &ds.points {
        let n = identify::units::rad_s_to_rpm(p.speed_rad_s);
        let f = p.thrust_n.unwrap();
        assert!((f - 6.9225e-7 * n * n).abs() / f < 0.05, "{n} r/min, {f} N");
    }

    // Listed with the run, and each download is the file on disk.
    let (s, run) = call(&app, "GET", &format!("/api/runs/{id}"), None, None).await;
    assert_eq!(s, StatusCode::OK, "{run}");
    let names: Vec<&str> = run["downloads"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["name"].as_str().unwrap())
        .collect();
    for want in [
        "steps.csv",
        "run.json",
        "rig/raw.csv",
        "rig/summary.csv",
        "rig/run.json",
    ] {
        assert!(names.contains(&want), "{want} not in {names:?}");
    }
    for d in run["downloads"].as_array().unwrap() {
        let name = d["name"].as_str().unwrap();
        let (s, disposition, body) = download(&app, d["url"].as_str().unwrap()).await;
        assert_eq!(s, StatusCode::OK, "{name}");
        assert!(
            !disposition.contains('/'),
            "{name}: a file name has no folders: {disposition}"
        );
        if let Some(file) = name.strip_prefix("rig/") {
            assert_eq!(body, std::fs::read(rig.join(file)).unwrap(), "{name}");
        }
    }
    // The page's encoding of the name (`encodeURIComponent`) works too.
    let (s, _, body) = download(&app, &format!("/api/runs/{id}/files/rig%2Fraw.csv")).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(body, std::fs::read(rig.join("raw.csv")).unwrap());

    // Deleting the run removes the rig folder too.
    delete_ok(&app, &format!("/api/runs/{id}")).await;
    assert!(!dir.path().join("runs").join(&id).exists());

    check_recovered(crashed.path(), &id).await;
}

/// The run a crash left, as a server started afterwards stores it: `crashed` is the data
/// directory with what the crashed server had written.
async fn check_recovered(crashed: &Path, id: &str) {
    let summary_lines = lines(
        &crashed
            .join("runs")
            .join(id)
            .join("rig")
            .join("summary.csv"),
    );
    let st = state(crashed);
    let app = thrustlab::app(st.clone());
    let (_, runs) = call(&app, "GET", "/api/runs", None, None).await;
    assert_eq!(runs[0]["id"], id, "{runs}");
    assert_eq!(runs[0]["kind"], "sweep");
    assert_eq!(runs[0]["status"], "failed");
    assert_eq!(runs[0]["prop"], "15x8");
    let (_, run) = call(&app, "GET", &format!("/api/runs/{id}"), None, None).await;
    let steps = run["result"]["steps"].as_array().unwrap();
    assert_eq!(steps.len(), summary_lines - 1, "{run}");
    assert_eq!(run["result"]["outcome"]["status"], "stopped", "{run}");
    assert!(
        run["result"]["outcome"]["why"]
            .as_str()
            .unwrap()
            .contains("the server stopped during the sweep"),
        "{run}"
    );
    // The steps are those the rig measured: duties rising from 30 %, F = C_th n².
    assert!(
        (steps[0]["duty"].as_f64().unwrap() - 0.3).abs() < 1e-9,
        "{run}"
    );
    for s in steps {
        let n = s["speed_rpm"].as_f64().unwrap();
        let f = s["thrust_n"].as_f64().unwrap();
        assert!((f - 6.9225e-7 * n * n).abs() / f < 0.05, "{s}");
    }
    let (s, job) = call(&app, "GET", &format!("/api/sweeps/{id}"), None, None).await;
    assert_eq!(
        (s, job["status"].clone()),
        (StatusCode::OK, json!("failed"))
    );
    for d in run["downloads"].as_array().unwrap() {
        let (s, _, _) = download(&app, d["url"].as_str().unwrap()).await;
        assert_eq!(s, StatusCode::OK, "{d}");
    }
    assert_eq!(run["downloads"].as_array().unwrap().len(), 5, "{run}");
    let (_, _, csv) = download(&app, &format!("/api/runs/{id}/files/steps.csv")).await;
    assert_eq!(
        String::from_utf8(csv).unwrap().lines().count(),
        1 + steps.len()
    );
    // Identify takes it as it takes a cancelled sweep.
    let (s, rep) = call(
        &app,
        "POST",
        "/api/identify",
        None,
        Some(json!({"runs": [id]})),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{rep}");
    let c_th = rep["propellers"]["15x8"]["c_th"]["value"].as_f64().unwrap();
    assert!((c_th - 6.9225e-7).abs() / 6.9225e-7 < 0.05, "C_th = {c_th}");
    println!(
        "recovered run {id}: {} steps, {} downloads, C_th = {c_th:.4e} N/rpm²",
        steps.len(),
        run["downloads"].as_array().unwrap().len()
    );
    delete_ok(&app, &format!("/api/runs/{id}")).await;
    assert!(!crashed.join("runs").join(id).exists());
}

#[tokio::test]
async fn run_file_names_cannot_leave_the_run_folder() {
    let dir = tempfile::tempdir().unwrap();
    let st = state(dir.path());
    let app = thrustlab::app(st.clone());
    // A run whose metadata (edited by hand, say) lists names that lead elsewhere.
    const SECRET: &str = "not for download";
    std::fs::write(dir.path().join("secret.txt"), SECRET).unwrap();
    std::fs::write(dir.path().join("runs").join("secret.txt"), SECRET).unwrap();
    let evil = [
        "../secret.txt",
        "../../secret.txt",
        "rig/../../secret.txt",
        "rig/../../../secret.txt",
        "/etc/passwd",
        "rig\\raw.csv",
        "..\\secret.txt",
        "rig/%2e%2e/secret.txt",
    ];
    let mut files = vec!["steps.csv".to_owned(), "rig/raw.csv".to_owned()];
    files.extend(evil.iter().map(|s| (*s).to_owned()));
    let meta = thrustlab::storage::RunMeta {
        id: "r1".into(),
        kind: thrustlab::jobs::JobKind::Sweep,
        created: thrustlab::storage::rfc3339_now(),
        label: "test".into(),
        prop: Some("15x8".into()),
        status: thrustlab::jobs::JobStatus::Done,
        files,
    };
    st.storage
        .save_run(
            &meta,
            &json!({"steps": []}),
            &[("steps.csv".into(), b"duty\n".to_vec())],
        )
        .unwrap();
    let rig = dir.path().join("runs").join("r1").join("rig");
    std::fs::create_dir_all(&rig).unwrap();
    std::fs::write(rig.join("raw.csv"), "Time (s)\n").unwrap();

    let (s, d, body) = download(&app, "/api/runs/r1/files/rig/raw.csv").await;
    assert_eq!((s, body.as_slice()), (StatusCode::OK, &b"Time (s)\n"[..]));
    assert_eq!(d, "attachment; filename=\"r1-rig-raw.csv\"");
    for uri in [
        "/api/runs/r1/files/../secret.txt",
        "/api/runs/r1/files/rig/../../secret.txt",
        "/api/runs/r1/files/..%2Fsecret.txt",
        "/api/runs/r1/files/..%2F..%2Fsecret.txt",
        "/api/runs/r1/files/%2e%2e/%2e%2e/secret.txt",
        "/api/runs/r1/files/%2E%2E%2F%2E%2E%2Fsecret.txt",
        "/api/runs/r1/files/rig/%2e%2e/%2e%2e/%2e%2e/secret.txt",
        "/api/runs/r1/files/rig%2F..%2F..%2Fsecret.txt",
        "/api/runs/r1/files/rig%252F..%252F..%252Fsecret.txt",
        "/api/runs/r1/files/rig%5Craw.csv",
        "/api/runs/r1/files/..%5Csecret.txt",
        "/api/runs/r1/files/..%5C..%5Csecret.txt",
        "/api/runs/r1/files//etc/passwd",
        "/api/runs/r1/files/%2Fetc%2Fpasswd",
        "/api/runs/r1/files/rig/",
        "/api/runs/r1/files/rig",
        "/api/runs/..%2Fr1/files/steps.csv",
        "/api/runs/%2e%2e/files/secret.txt",
    ] {
        let (s, _, body) = download(&app, uri).await;
        assert!(
            s == StatusCode::NOT_FOUND || s == StatusCode::BAD_REQUEST,
            "{uri}: {s}"
        );
        let v: Value = serde_json::from_slice(&body).unwrap();
        assert!(v["error"]["code"].is_string(), "{uri}: {v}");
        assert!(!String::from_utf8_lossy(&body).contains(SECRET), "{uri}");
    }
    // Deleting the run removes its folder, and nothing beside it.
    delete_ok(&app, "/api/runs/r1").await;
    assert!(!dir.path().join("runs").join("r1").exists());
    assert!(dir.path().join("secret.txt").is_file());
    assert!(dir.path().join("runs").join("secret.txt").is_file());
}
