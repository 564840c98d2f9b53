//! Cancelling a simulation reaches into its Monte Carlo study: the job ends within a couple
//! of seconds, its progress stops and the CPU is free again. One test in this file: it
//! measures the process's CPU time, which other tests in the same binary would disturb.
#![allow(clippy::unwrap_used)]

mod api_common;

use std::time::{Duration, Instant};

use api_common::*;
use axum::http::StatusCode;
use serde_json::json;

/// CPU time (user + system) of this process so far, s (Linux `/proc/self/stat`).
fn cpu_time_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap();
    // The fields after the command name, which is in parentheses and may hold spaces.
    let rest = &stat[stat.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the file, 12 and 13 after the name.
    let ticks: f64 = f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap();
    // USER_HZ is 100 on every Linux this runs on.
    ticks / 100.0
}

/// Cores this process kept busy over `span`.
async fn cores_busy(span: Duration) -> f64 {
    let c0 = cpu_time_s();
    let t0 = Instant::now();
    tokio::time::sleep(span).await;
    (cpu_time_s() - c0) / t0.elapsed().as_secs_f64()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancelling_a_big_monte_carlo_stops_it_within_seconds_and_frees_the_cpu() {
    let dir = tempfile::tempdir().unwrap();
    let app = thrustlab::app(state(dir.path()));
    // 2000 runs (the most a study may have) × 2 controllers of case1: minutes of CPU on
    // every core.
    let body = json!({"scenario": "case1", "controller": "both",
        "monte_carlo": {"runs": 2000, "seed": 11}});
    let (s, v) = call(&app, "POST", "/api/simulations", None, Some(body)).await;
    assert_eq!(s, StatusCode::ACCEPTED, "{v}");
    let id = v["id"].as_str().unwrap().to_owned();
    let url = format!("/api/simulations/{id}");

    // Wait until the Monte Carlo is under way (its progress message counts the runs).
    let t0 = Instant::now();
    let before = loop {
        let (_, j) = call(&app, "GET", &url, None, None).await;
        if j["message"]
            .as_str()
            .unwrap_or("")
            .starts_with("Monte Carlo")
        {
            break j;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no Monte Carlo: {j}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    assert_eq!(before["status"], "running", "{before}");
    let busy_running = cores_busy(Duration::from_millis(800)).await;

    let (s, v) = call(&app, "POST", &format!("{url}/cancel"), None, None).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["cancelled"], true, "{v}");
    let asked = Instant::now();
    let job = wait_job(&app, "/api/simulations", &id, Duration::from_secs(3)).await;
    let took = asked.elapsed();
    assert_eq!(job["status"], "cancelled", "{job}");
    assert!(job["result"].is_null(), "{job}");
    let progress = job["progress"].as_f64().unwrap();
    assert!(progress < 0.5, "the study was far from done: {job}");

    // Nothing runs any more: the progress stays and the process is idle.
    let busy_after = cores_busy(Duration::from_millis(1000)).await;
    let (_, later) = call(&app, "GET", &url, None, None).await;
    println!(
        "cancelled in {took:?} at progress {progress:.3}; cores busy {busy_running:.2} \
         while running, {busy_after:.2} after"
    );
    assert_eq!(later["status"], "cancelled");
    assert_eq!(later["progress"].as_f64().unwrap(), progress, "{later}");
    assert!(
        busy_after < 0.25,
        "{busy_after:.2} cores still busy after the cancel ({busy_running:.2} while running)"
    );
    // A cancelled simulation is not stored.
    let (_, runs) = call(&app, "GET", "/api/runs", None, None).await;
    assert!(
        runs.as_array()
            .unwrap()
            .iter()
            .all(|r| r["id"] != id.as_str()),
        "{runs}"
    );
    // Deleted, it is gone.
    let (s, v) = call(&app, "DELETE", &url, None, None).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let (s, v) = call(&app, "GET", &url, None, None).await;
    assert_eq!(s, StatusCode::NOT_FOUND, "{v}");
    assert_eq!(v["error"]["code"], "not_found", "{v}");
}
