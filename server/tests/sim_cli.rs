//! `thrustlab sim` end to end: JSON metrics, CSV, plots, Monte Carlo, errors.

use std::process::Command;

use serde_json::Value;

fn sim(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_thrustlab"))
        .arg("sim")
        .args(args)
        .output()
        .expect("the binary runs")
}

fn json(args: &[&str]) -> Value {
    let out = sim(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("valid JSON")
}

#[test]
fn case2_json_has_the_metrics_of_both_controllers() {
    let v = json(&["--scenario", "case2", "--json"]);
    for c in ["adrc", "pid"] {
        for key in [
            "mean_abs_error_m",
            "rms_error_m",
            "max_abs_error_m",
            "converge_time_s",
        ] {
            assert!(v[c].get(key).is_some(), "{c}.{key} missing in {v}");
        }
    }
    let a = v["adrc"]["max_abs_error_m"].as_f64().expect("number");
    let p = v["pid"]["max_abs_error_m"].as_f64().expect("number");
    assert!(a < p, "ADRC {a} vs PID {p}");
}

#[test]
fn csv_and_plots_are_written() {
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("case1.csv");
    let plots = dir.path().join("plots");
    let out = sim(&[
        "--scenario",
        "case1",
        "--controller",
        "adrc",
        "--csv",
        csv.to_str().expect("utf-8"),
        "--plot",
        plots.to_str().expect("utf-8"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).expect("csv written");
    let header = text.lines().next().expect("header");
    assert!(
        header.contains("altitude_m")
            && header.contains("thrust_n")
            && header.contains("speed_rpm")
    );
    // 200 s recorded every 0.1 s.
    assert_eq!(text.lines().count(), 1 + 2000);
    for f in [
        "case1-altitude.svg",
        "case1-thrust.svg",
        "case1-observer.svg",
    ] {
        let svg = std::fs::read_to_string(plots.join(f)).expect("plot written");
        assert!(
            svg.contains("<svg") && svg.contains("altitude")
                || svg.contains("[N]")
                || svg.contains("m/s²")
        );
    }
}

#[test]
fn monte_carlo_json_reports_fractions_and_percentiles() {
    let v = json(&[
        "--scenario",
        "case1",
        "--monte-carlo",
        "8",
        "--seed",
        "3",
        "--json",
    ]);
    assert_eq!(v["runs"], 8);
    let f = v["adrc"]["converged_fraction"].as_f64().expect("number");
    assert!((0.0..=1.0).contains(&f));
    assert_eq!(f, 1.0);
    let p = &v["pid"]["max_abs_error_m"];
    assert!(p["p5"].as_f64().expect("p5") <= p["p95"].as_f64().expect("p95"));
    // Same seed, same numbers.
    let w = json(&[
        "--scenario",
        "case1",
        "--monte-carlo",
        "8",
        "--seed",
        "3",
        "--json",
    ]);
    assert_eq!(v, w);
}

#[test]
fn a_toml_scenario_file_runs() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("hop.toml");
    std::fs::write(
        &path,
        r#"
name = "hop"
duration_s = 30.0
reference_m = 12.0
initial_altitude_m = 10.0
vehicle = "small-quad"
stable_stage_s = [20.0, 30.0]
band_m = 0.05

[[wind.gusts]]
amplitude_m_s = 2.0
start_s = 15.0
duration_s = 4.0
shape = "one_minus_cos"
"#,
    )
    .expect("write");
    let v = json(&["--scenario", path.to_str().expect("utf-8"), "--json"]);
    assert_eq!(v["scenario"], "hop");
    assert!(v["adrc"]["converge_time_s"].as_f64().expect("converges") < 30.0);
}

#[test]
fn bad_input_gives_an_error_not_a_panic() {
    let out = sim(&["--scenario", "/nonexistent/x.toml"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("/nonexistent/x.toml") && !err.contains("panicked"),
        "{err}"
    );
    let dir = tempfile::tempdir().expect("tempdir");
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "{\"name\": 3}").expect("write");
    let out = sim(&["--scenario", bad.to_str().expect("utf-8")]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot parse"));
}
