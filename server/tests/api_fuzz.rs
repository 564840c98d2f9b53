//! Third-party checks of the HTTP API against a fresh `thrustlab serve` on the virtual rig:
//! schemathesis (every check, generated and stateful cases, against `/api/openapi.json`)
//! and the Python example of docs/api.md. Each needs `python3` (and schemathesis, which
//! `scripts/setup` installs); without them the test says so and passes, unless
//! `THRUSTLAB_REQUIRE_SCHEMATHESIS=1` (as in CI).
#![allow(clippy::unwrap_used)]

mod api_common;

use std::path::PathBuf;
use std::process::Command;

use api_common::{issued_session, serve_binary};

/// The workspace's root (this crate is `server/`).
fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_owned()
}

/// Whether `python3 -m schemathesis.cli` runs; if not, whether that fails the test.
fn schemathesis() -> bool {
    let ok = Command::new("python3")
        .args(["-m", "schemathesis.cli", "--version"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        let msg = "schemathesis is not installed (scripts/setup installs it): API fuzzing skipped";
        assert!(
            std::env::var("THRUSTLAB_REQUIRE_SCHEMATHESIS").as_deref() != Ok("1"),
            "{msg}"
        );
        eprintln!("{msg}");
    }
    ok
}

#[test]
fn schemathesis_finds_nothing_against_a_fresh_server() {
    if !schemathesis() {
        return;
    }
    let data = tempfile::tempdir().unwrap();
    let (mut server, addr) = serve_binary(data.path());
    let session = issued_session(&addr);
    let scratch = tempfile::tempdir().unwrap();
    let out = Command::new("python3")
        // Its cache (`.schemathesis/`) goes to a scratch folder, not into the source tree.
        .current_dir(scratch.path())
        .args(["-m", "schemathesis.cli", "--no-color", "--config-file"])
        .arg(root().join("schemathesis.toml"))
        .arg("run")
        .arg(format!("http://{addr}/api/openapi.json"))
        .args(["--checks", "all", "--max-examples", "25", "--seed", "1"])
        .args(["--workers", "1", "--max-time", "480"])
        .args(["--request-timeout", "30"])
        // The event stream never ends: it is described, not fuzzed.
        .args(["--exclude-path", "/api/stream"])
        .arg("-H")
        .arg(format!("X-Thrustlab-Session: {session}"))
        .output()
        .unwrap();
    server.kill().unwrap();
    server.wait().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}");
    eprintln!("{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "schemathesis found failures (above)");
}

#[test]
fn the_python_example_of_the_api_doc_runs_a_speed_test_and_downloads_its_series() {
    if Command::new("python3").arg("--version").output().is_err() {
        eprintln!("python3 is not installed: the API example is not run");
        return;
    }
    let data = tempfile::tempdir().unwrap();
    let (mut server, addr) = serve_binary(data.path());
    let out_dir = tempfile::tempdir().unwrap();
    let out = Command::new("python3")
        .arg(root().join("docs/examples/speed_test.py"))
        .arg(format!("http://{addr}"))
        .arg(out_dir.path().join("series.csv"))
        .output()
        .unwrap();
    server.kill().unwrap();
    server.wait().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(out_dir.path().join("series.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(
        header.contains("(s)") && header.contains("r/min"),
        "{header}"
    );
    assert!(csv.lines().count() > 100, "{} lines", csv.lines().count());
    assert!(stdout.contains("rise time"), "{stdout}");
}
