//! `thrustlab identify` end to end: real fixtures in, JSON report, parameter file and
//! figures out; bad input gives a non-zero exit and an error naming file, line and column.

use std::path::PathBuf;
use std::process::Command;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../identify/tests/fixtures")
        .join(name)
}

fn thrustlab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_thrustlab"))
}

#[test]
fn json_report_params_and_plots_for_15x8_and_21x10() {
    let dir = tempfile::tempdir().expect("tempdir");
    let params = dir.path().join("params.json");
    let plots = dir.path().join("plots");
    let out = thrustlab()
        .arg("identify")
        .arg(fixture("tmotor-at4125-540kv-apc-15x8.csv"))
        .arg(fixture("apc-per3/PER3_21x10W.dat"))
        .args(["--json", "--rho", "1.225", "--max-rpm", "9000"])
        .arg("--out")
        .arg(&params)
        .arg("--plot")
        .arg(&plots)
        .output()
        .expect("run thrustlab");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    let p = &json["propellers"];
    assert_eq!(p.as_array().expect("list").len(), 2);
    let c_th = p[0]["propeller"]["c_th"]["value"].as_f64().expect("c_th");
    assert!((c_th - 6.9225e-7).abs() / 6.9225e-7 < 1e-4, "{c_th}");
    let ci = &p[0]["propeller"]["c_th"]["ci95"];
    assert!(ci[0].as_f64().expect("lo") < c_th && c_th < ci[1].as_f64().expect("hi"));
    assert!(
        p[0]["diagnostics"]["thrust"]["patterned"]
            .as_bool()
            .expect("flag")
    );
    assert!(
        p[0]["not_identifiable"]
            .as_array()
            .expect("list")
            .iter()
            .any(|n| n["parameter"] == "i_0")
    );
    assert!(
        p[1]["propeller"]["dimensionless"]["ct"]["value"]
            .as_f64()
            .expect("C_T")
            > 0.08
    );

    // Every propeller goes into the one parameter file, each with its interval.
    let file = identify::params::ParamFile::load(&params).expect("parameter file");
    assert_eq!(file.propellers.len(), 2, "{:?}", file.propellers.keys());
    let saved = file.propeller(Some("15x8")).expect("15x8");
    let c_th = saved.c_th_n_per_rpm2;
    assert!((c_th.value - 6.9225e-7).abs() / 6.9225e-7 < 1e-4);
    assert!(c_th.covers(6.9225e-7) && c_th.std_err > 0.0, "{c_th:?}");
    assert!(
        (saved.propeller.diameter_m - 0.381).abs() < 1e-9,
        "diameter from the file name"
    );
    assert!(file.propellers.keys().any(|k| k.starts_with("21x10")));
    for f in [
        "15x8-fit.svg",
        "15x8-residuals.svg",
        "21x10W-fit.svg",
        "comparison.svg",
    ] {
        let svg = std::fs::read_to_string(plots.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert!(svg.contains("thrust (N)"), "{f}");
    }
}

#[test]
fn text_report_says_what_cannot_be_identified() {
    let out = thrustlab()
        .arg("identify")
        .arg(fixture("tmotor-at4125-540kv-apc-15x8.csv"))
        .output()
        .expect("run thrustlab");
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("C_th = 6.922"), "{text}");
    assert!(text.contains("r_a not identifiable"), "{text}");
    assert!(text.contains("patterned"), "{text}");
}

#[test]
fn bad_input_fails_with_file_line_and_column() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "Motor Speed (RPM),Thrust (gf)\n1000,10\n2000,1e\n").expect("write");
    let out = thrustlab()
        .arg("identify")
        .arg(&bad)
        .output()
        .expect("run thrustlab");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.csv:3") && err.contains("column 2") && err.contains("`1e`"),
        "{err}"
    );
    let out = thrustlab()
        .args(["identify", "--rho", "-1"])
        .arg(&bad)
        .output()
        .expect("run thrustlab");
    assert!(!out.status.success());
}

/// Runs `thrustlab sweep` on the virtual 15×8 rig into `out` with `extra` plan flags.
fn virtual_sweep(out: &std::path::Path, extra: &[&str]) {
    let run = thrustlab()
        .args(["sweep", "--prop", "15x8", "--arm", "--out"])
        .arg(out)
        .args(extra)
        .output()
        .expect("run thrustlab sweep");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
}

/// `identify --json` of a run directory: the first propeller's report.
fn identify_json(run: &std::path::Path) -> serde_json::Value {
    let out = thrustlab()
        .arg("identify")
        .arg(run)
        .arg("--json")
        .output()
        .expect("run thrustlab identify");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    json["propellers"][0].clone()
}

#[test]
fn a_virtual_sweep_yields_the_inertia_from_its_raw_samples() {
    let truth = stand_driver::sim::RigConfig::preset("15x8", 1)
        .map(|c| stand_driver::sim::TrueParams::new(&c))
        .expect("preset");
    let dir = tempfile::tempdir().expect("tempdir");
    let run = dir.path().join("run");
    // Identification sweeps step the duty (`--unslewed`): the step responses give J.
    virtual_sweep(&run, &["--unslewed"]);
    let p = identify_json(&run);
    let d = &p["motor"]["dynamic"];
    let names: Vec<&str> = d["parameters"]
        .as_array()
        .expect("parameters")
        .iter()
        .filter_map(|v| v.as_str())
        .collect();
    let at = |name: &str| {
        let k = names.iter().position(|n| *n == name).expect("parameter");
        let e = &d["estimates"][k];
        let ci = [
            e["ci95"][0].as_f64().expect("ci"),
            e["ci95"][1].as_f64().expect("ci"),
        ];
        (e["value"].as_f64().expect("value"), ci)
    };
    // The fit holds R_a and K_e at their steady-state values (≈ 0.75 % and 0.2 % uncertain
    // here) and J scales with R_a/K_e², the rows are 4 ms apart on a 60–170 ms time
    // constant and the tachometer reads whole r/min: together a few per cent at most, so
    // 3 % (about 4 standard errors).
    let (j, ci) = at("j");
    // The figure, passing or not (past the test capture): how close a loaded machine gets.
    println!(
        "J = {j:.4e} kg·m², truth {:.4e}: {:+.2} %",
        truth.j_kg_m2,
        100.0 * (j / truth.j_kg_m2 - 1.0)
    );
    assert!(
        (j - truth.j_kg_m2).abs() / truth.j_kg_m2 < 0.03,
        "J = {j} kg·m², truth {}",
        truth.j_kg_m2
    );
    assert!(ci[0] < j && j < ci[1]);
    let tau = d["mechanical_time_constant_s"].as_f64().expect("tau");
    let tau_true = truth.j_kg_m2 * truth.r_a_ohm / (truth.k_e_v_s_per_rad * truth.k_t_nm_per_a);
    assert!(
        (tau - tau_true).abs() / tau_true < 0.04,
        "τ_m = {tau} s, truth {tau_true} s"
    );
    // The propeller load of the transients agrees with the truth too.
    let (k_q, _) = at("k_q");
    assert!(
        (k_q - truth.k_q_nm_per_rad_s2).abs() / truth.k_q_nm_per_rad_s2 < 0.03,
        "k_Q = {k_q}"
    );
}

#[test]
fn a_slew_limited_sweep_is_refused_for_the_inertia() {
    let dir = tempfile::tempdir().expect("tempdir");
    let run = dir.path().join("run");
    virtual_sweep(&run, &["--count", "4", "--slew", "0.5"]);
    let p = identify_json(&run);
    assert!(p["motor"]["dynamic"].is_null(), "{}", p["motor"]["dynamic"]);
    let notes = p["notes"].to_string();
    assert!(notes.contains("slew"), "{notes}");
    let refused = p["motor"]["not_identifiable"].to_string();
    assert!(refused.contains("\"j\""), "{refused}");
}
