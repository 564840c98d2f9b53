//! `thrustlab sweep` end to end: against `thrustlab virtual-rig` over pseudo-terminals (the
//! summary matches the simulator's truth), and every way a run can end badly (the rig
//! process dying, a limit, Ctrl-C, SIGKILL of the sweep itself, no arming) leaves readable
//! files and the right exit code.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn thrustlab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_thrustlab"))
}

/// `thrustlab virtual-rig --json`: the child, its rig and esc pty paths, and its truth.
fn virtual_rig(seed: u64) -> (Child, String, String, serde_json::Value) {
    let mut child = thrustlab()
        .args(["virtual-rig", "--prop", "15x8", "--json", "--seed"])
        .arg(seed.to_string())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start thrustlab virtual-rig");
    let mut line = String::new();
    BufReader::new(child.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("one JSON line");
    let doc: serde_json::Value = serde_json::from_str(&line).expect("JSON");
    let rig = doc["rig"].as_str().expect("rig path").to_owned();
    let esc = doc["esc"].as_str().expect("esc path").to_owned();
    (child, rig, esc, doc["truth"].clone())
}

/// A CSV as a header and rows of fields.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).expect("csv");
    let mut lines = text.lines();
    let header = lines
        .next()
        .expect("header")
        .split(',')
        .map(str::to_owned)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect();
    (header, rows)
}

fn column(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name:?} in {header:?}"))
}

fn number(row: &[String], i: usize) -> f64 {
    row[i]
        .parse()
        .unwrap_or_else(|_| panic!("field {i} {:?} of {row:?} is not a number", row[i]))
}

fn run_json(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("run.json")).expect("run.json")).expect("JSON")
}

/// Every complete raw line has all its fields (time, step, phase, command and the
/// channels), and every field but `Phase` is a number or empty. Returns the number of rows.
fn assert_raw_readable(path: &Path) -> usize {
    let text = std::fs::read_to_string(path).expect("raw.csv");
    let complete = match text.rfind('\n') {
        Some(i) => &text[..=i],
        None => "",
    };
    let mut rows = 0;
    for line in complete.lines().skip(1) {
        let fields: Vec<&str> = line.split(',').collect();
        assert_eq!(
            fields.len(),
            4 + stand_driver::runfile::N_CHANNELS,
            "{line}"
        );
        for (i, f) in fields.iter().enumerate() {
            if i != 2 && !f.is_empty() {
                f.parse::<f64>()
                    .unwrap_or_else(|_| panic!("field {i} of {line:?} is not a number"));
            }
        }
        rows += 1;
    }
    rows
}

fn wait_until(what: &str, timeout: Duration, mut f: impl FnMut() -> bool) {
    let start = Instant::now();
    while !f() {
        assert!(start.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn lines_in(path: &Path) -> usize {
    std::fs::read_to_string(path).map_or(0, |t| t.lines().count())
}

fn wait_output(child: Child) -> Output {
    child.wait_with_output().expect("wait")
}

fn assert_success(result: &Output) {
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
}

/// A temporary directory and the run folder `run` in it (not created).
fn run_dir() -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("run");
    (dir, out)
}

/// An armed `thrustlab sweep` over the ptys of a [`virtual_rig`] into `out`, with the
/// plan's flags `plan` (separated by spaces).
fn pty_sweep(rig: &str, esc: &str, out: &Path, plan: &str) -> Command {
    let mut c = thrustlab();
    c.args(["sweep", "--prop", "15x8", "--arm"])
        .args(plan.split_whitespace())
        .arg("--rig")
        .arg(format!("pty:{rig}"))
        .arg("--esc")
        .arg(format!("pty:{esc}"))
        .arg("--out")
        .arg(out)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

#[test]
fn sweep_over_ptys_matches_the_truth() {
    let (mut rig_child, rig, esc, truth) = virtual_rig(5);
    let (_dir, out) = run_dir();
    let plan = "--values 0.25,0.45,0.65 --settle 0.6 --measure 0.5";
    let result = pty_sweep(&rig, &esc, &out, plan)
        .output()
        .expect("run sweep");
    let _ = rig_child.kill();
    let _ = rig_child.wait();
    assert_success(&result);

    let c_th = truth["c_th_n_per_rpm2"].as_f64().expect("c_th");
    let sigma = truth["thrust_noise_n"].as_f64().expect("noise");
    let drift = truth["thrust_drift_bound_n"].as_f64().expect("drift bound");
    let creep = truth["creep_fraction"].as_f64().expect("creep");
    let (header, rows) = read_csv(&out.join("summary.csv"));
    assert_eq!(rows.len(), 3);
    let (f_i, n_i, s_i) = (
        column(&header, "Thrust (N)"),
        column(&header, "Motor Optical Speed (RPM)"),
        column(&header, "Samples"),
    );
    let d_i = column(&header, "ESC duty (%)");
    for (row, duty) in rows.iter().zip([25.0, 45.0, 65.0]) {
        assert!((number(row, d_i) - duty).abs() < 1e-9);
        let (f, n, samples) = (number(row, f_i), number(row, n_i), number(row, s_i));
        let expected = c_th * n * n;
        let tol = 4.0 * sigma / samples.sqrt() + drift + creep * expected + 2e-3 * expected;
        assert!(
            (f - expected).abs() < tol,
            "duty {duty} %: thrust {f} N against C_th n² = {expected} N at {n} r/min (tol {tol})"
        );
        // 250 rows a second; a reading still on the wire makes none.
        assert!(samples > 50.0, "{samples} samples in 0.5 s at 250 Hz");
        // `Motor Electrical Speed (RPM)` is mechanical r/min measured by the ESC, as
        // RCbenchmark writes it; the ESC's eRPM has its own column.
        let elec = number(row, column(&header, "Motor Electrical Speed (RPM)"));
        assert!(
            (elec - n).abs() < 0.05 * n,
            "electrical {elec} against optical {n} r/min"
        );
        let erpm = number(row, column(&header, "ESC eRPM (electrical r/min)"));
        assert!(
            (erpm / elec - 7.0).abs() < 1e-9,
            "{erpm} eRPM at {elec} r/min"
        );
        // RCbenchmark's overall efficiency: thrust (gf) over electrical power (W).
        let p_e = number(row, column(&header, "Electrical Power (W)"));
        let gf_w = number(row, column(&header, "Overall Efficiency (gf/W)"));
        assert!(
            (gf_w - f / 9.806_65e-3 / p_e).abs() < 1e-9 * gf_w,
            "{gf_w} gf/W"
        );
    }
    let meta = run_json(&out);
    assert_eq!(meta["outcome"]["status"], "completed");
    assert_eq!(meta["esc_info"]["firmware"], "6.05");
    assert_eq!(meta["esc_info"]["hw_name"], "thrustlab-virtual");
    assert!(assert_raw_readable(&out.join("raw.csv")) > 1000);
}

#[test]
fn killing_the_virtual_rig_mid_sweep_reports_link_lost() {
    let (mut rig_child, rig, esc, _) = virtual_rig(6);
    let (_dir, out) = run_dir();
    let plan = "--from 0.2 --to 0.5 --count 6 --settle 0.4 --measure 0.4";
    let sweep = pty_sweep(&rig, &esc, &out, plan)
        .spawn()
        .expect("start sweep");
    let summary = out.join("summary.csv");
    wait_until("the first step", Duration::from_secs(20), || {
        lines_in(&summary) >= 2
    });
    rig_child.kill().expect("kill the rig");
    let _ = rig_child.wait();
    let result = wait_output(sweep);
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(4), "{stderr}");
    assert!(stderr.contains("link to the stand was lost"), "{stderr}");
    let meta = run_json(&out);
    assert_eq!(meta["outcome"]["status"], "cut_off");
    assert_eq!(meta["outcome"]["cutoff"]["reason"], "link_lost");
    let steps = meta["steps_completed"].as_u64().expect("steps");
    assert!((1..6).contains(&steps), "{steps}");
    assert_eq!(lines_in(&summary) as u64, 1 + steps);
    // At least the first step, at 250 rows a second.
    assert!(assert_raw_readable(&out.join("raw.csv")) > 200);
}

fn in_process_sweep(out: &Path, extra: &[&str]) -> Command {
    let mut c = thrustlab();
    c.args(["sweep", "--prop", "15x8"])
        .args(extra)
        .arg("--out")
        .arg(out)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

/// [`in_process_sweep`], armed, of the duties `values` (comma-separated), each held for
/// `settle` then `measure` seconds.
fn armed_list_sweep(out: &Path, values: &str, settle: &str, measure: &str) -> Command {
    in_process_sweep(
        out,
        &[
            "--arm",
            "--values",
            values,
            "--settle",
            settle,
            "--measure",
            measure,
        ],
    )
}

#[test]
fn in_process_virtual_rig_by_default() {
    let (_dir, out) = run_dir();
    let result = armed_list_sweep(&out, "0.3,0.5", "0.3", "0.3")
        .arg("--up-down")
        .output()
        .expect("run");
    assert_success(&result);
    let (header, rows) = read_csv(&out.join("summary.csv"));
    let dir_i = column(&header, "Direction");
    let dirs: Vec<&str> = rows.iter().map(|r| r[dir_i].as_str()).collect();
    assert_eq!(dirs, ["up", "up", "down"]);
    let meta = run_json(&out);
    assert_eq!(meta["rig"], "virtual");
    assert_eq!(meta["seed"], 1);
    assert_eq!(meta["plan"]["up_down"], true);
    assert!(meta["started"].as_str().expect("start").ends_with('Z'));
}

#[test]
fn refuses_to_arm_without_a_terminal_or_flag() {
    let (_dir, out) = run_dir();
    let result = in_process_sweep(&out, &["--values", "0.3"])
        .output()
        .expect("run");
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(!result.status.success());
    assert!(stderr.contains("--arm"), "{stderr}");
    assert!(!out.exists(), "nothing was run, nothing was written");
}

#[test]
fn tight_current_limit_cuts_off_with_exit_code_2() {
    let (_dir, out) = run_dir();
    let result = armed_list_sweep(&out, "0.3,0.6", "0.3", "0.3")
        .args(["--max-current", "8", "--slew", "0.25"])
        .output()
        .expect("run");
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("Battery current") && stderr.contains("8.00 A limit"),
        "{stderr}"
    );
    let meta = run_json(&out);
    assert_eq!(meta["outcome"]["status"], "cut_off");
    assert_eq!(meta["outcome"]["cutoff"]["reason"], "over_current");
    assert_eq!(meta["outcome"]["cutoff"]["limit"], 8.0);
    // The 0.3 step (≈ 3 A from the battery) completed; the 0.6 one (≈ 19 A) tripped.
    assert_eq!(meta["steps_completed"], 1);
}

#[test]
fn sigint_stops_the_motor_and_reports_cancelled() {
    let (_dir, out) = run_dir();
    let child = armed_list_sweep(&out, "0.3,0.3,0.3,0.3", "0.5", "0.5")
        .spawn()
        .expect("start");
    let raw = out.join("raw.csv");
    wait_until("samples", Duration::from_secs(20), || lines_in(&raw) > 300);
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(status.success());
    let result = wait_output(child);
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(3), "{stderr}");
    assert!(stderr.contains("motor stopped"), "{stderr}");
    assert_eq!(run_json(&out)["outcome"]["status"], "cancelled");
    assert_eq!(run_json(&out)["outcome"]["why"], "interrupted (Ctrl-C)");
}

#[test]
fn sigkill_of_the_sweep_leaves_a_readable_raw_csv() {
    let (_dir, out) = run_dir();
    let mut child = armed_list_sweep(&out, "0.3,0.4,0.5", "1", "1")
        .spawn()
        .expect("start");
    let raw = out.join("raw.csv");
    wait_until("samples", Duration::from_secs(20), || lines_in(&raw) > 700);
    child.kill().expect("SIGKILL");
    let _ = child.wait();
    let rows = assert_raw_readable(&raw);
    assert!(rows >= 700, "{rows} rows survived");
    // The metadata was written at the start and says so.
    assert_eq!(run_json(&out)["outcome"]["status"], "running");
}

#[test]
fn plan_file_with_flag_overrides() {
    let dir = tempfile::tempdir().expect("tempdir");
    let plan = dir.path().join("plan.toml");
    std::fs::write(
        &plan,
        "kind = \"list\"\nvalues = [0.25, 0.35, 0.45]\nsettle_s = 5.0\nmeasure_s = 0.3\n",
    )
    .expect("write plan");
    let out = dir.path().join("run");
    let result = in_process_sweep(&out, &["--arm", "--settle", "0.3"])
        .arg("--plan")
        .arg(&plan)
        .output()
        .expect("run");
    assert_success(&result);
    let meta = run_json(&out);
    assert_eq!(meta["plan"]["kind"], "list");
    assert_eq!(meta["plan"]["settle_s"], 0.3, "the flag overrides the file");
    assert_eq!(meta["plan"]["measure_s"], 0.3);
    let (header, rows) = read_csv(&out.join("summary.csv"));
    let d = column(&header, "ESC duty (%)");
    let duties: Vec<f64> = rows.iter().map(|r| number(r, d)).collect();
    assert_eq!(duties, [25.0, 35.0, 45.0]);
}

#[test]
fn a_second_sweep_into_a_run_folder_is_refused_and_the_first_run_stays_byte_identical() {
    let (_dir, out) = run_dir();
    assert_success(
        &armed_list_sweep(&out, "0.3,0.4", "0.2", "0.2")
            .output()
            .expect("run"),
    );
    let files = ["raw.csv", "summary.csv", "run.json"];
    let before: Vec<Vec<u8>> = files
        .iter()
        .map(|f| std::fs::read(out.join(f)).expect("file"))
        .collect();
    let again = armed_list_sweep(&out, "0.3", "0.2", "0.2")
        .output()
        .expect("run");
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(!again.status.success());
    assert!(
        stderr.contains("already holds a run") && stderr.contains("--out"),
        "{stderr}"
    );
    let after: Vec<Vec<u8>> = files
        .iter()
        .map(|f| std::fs::read(out.join(f)).expect("file"))
        .collect();
    assert_eq!(before, after, "the first run's files are untouched");
}

/// The same plan from the command line and from the browser's API: one executor, so the
/// same run files (header, one row per step, the same outcome vocabulary), and the same
/// slew limit and row rate.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cli_sweep_and_a_browser_sweep_of_one_plan_write_the_same_files() {
    let (dir, out) = run_dir();
    let cli = armed_list_sweep(&out, "0.3,0.5", "0.4", "0.3")
        .output()
        .expect("run");
    assert_success(&cli);
    let data = dir.path().join("server-data");
    let st = thrustlab::AppState::with_virtual_rig(
        "15x8",
        &data,
        thrustlab::security::SecurityConfig::loopback(8080),
    )
    .expect("server state");
    st.sessions.admit("browser-session-1");
    let rig = st.rig.clone();
    while !rig.status().link_ok || rig.status().sample.thrust_n.is_none() {
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    rig.arm("browser-session-1").await.expect("arm");
    let app = thrustlab::app(st.clone());
    let body = serde_json::json!({"prop": "15x8", "plan": {"kind": "list",
        "values": [0.3, 0.5], "settle_s": 0.4, "measure_s": 0.3}});
    let req = |method: &str, uri: &str, body: Option<&serde_json::Value>| {
        let mut b = axum::http::Request::builder()
            .method(method)
            .uri(uri)
            .header("cookie", "thrustlab_session=browser-session-1");
        b = b.header("content-type", "application/json");
        b.body(axum::body::Body::from(
            body.map(|v| v.to_string()).unwrap_or_default(),
        ))
        .expect("request")
    };
    use http_body_util::BodyExt;
    use tower::ServiceExt;
    let resp = app
        .clone()
        .oneshot(req("POST", "/api/sweeps", Some(&body)))
        .await
        .expect("post");
    let bytes = resp.into_body().collect().await.expect("body").to_bytes();
    let job: serde_json::Value = serde_json::from_slice(&bytes).expect("json");
    let id = job["id"].as_str().expect("id").to_owned();
    let rig_dir = loop {
        let resp = app
            .clone()
            .oneshot(req("GET", &format!("/api/sweeps/{id}"), None))
            .await
            .expect("get");
        let bytes = resp.into_body().collect().await.expect("body").to_bytes();
        let j: serde_json::Value = serde_json::from_slice(&bytes).expect("json");
        if j["status"] == "done" {
            break data.join("runs").join(&id).join("rig");
        }
        assert!(j["status"] != "failed", "{j}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    let (cli_header, cli_rows) = read_csv(&out.join("summary.csv"));
    let (web_header, web_rows) = read_csv(&rig_dir.join("summary.csv"));
    assert_eq!(cli_header, web_header);
    assert_eq!(cli_rows.len(), web_rows.len());
    let raw_header = |p: &Path| {
        std::fs::read_to_string(p)
            .expect("raw")
            .lines()
            .next()
            .map(str::to_owned)
    };
    assert_eq!(
        raw_header(&out.join("raw.csv")),
        raw_header(&rig_dir.join("raw.csv"))
    );
    // Both at 250 rows a second over the 0.3 s windows.
    let s_i = column(&cli_header, "Samples");
    for rows in [&cli_rows, &web_rows] {
        for r in rows.iter() {
            let n = number(r, s_i);
            assert!(n > 40.0 && n <= 76.0, "{n} samples in 0.3 s");
        }
    }
    let meta = |p: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(p.join("run.json")).expect("run.json")).expect("json")
    };
    let (a, b) = (meta(&out), meta(&rig_dir));
    assert_eq!(a["outcome"], b["outcome"]);
    assert_eq!(a["format_version"], b["format_version"]);
    assert_eq!(
        a["limits"], b["limits"],
        "the same bench limits, slew included"
    );
    rig.shutdown().await;
}
