//! The `thrustlab` binary against the rig firmware in simavr (rig-sim's harness, served
//! in process on a pty, paced to the wall clock): a PWM sweep whose steps match the
//! bench's truth, and `thrustlab calibrate` finding a cell's true gain and saving it.
//!
//! Skipped, saying why, where simavr or avr-gcc is missing (required in CI).

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rig_sim::{HarnessConfig, RigSim, STANDARD_GRAVITY, firmware};

fn thrustlab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_thrustlab"))
}

fn spawn(prop: &str, seed: u64, tweak: impl FnOnce(&mut HarnessConfig)) -> Option<RigSim> {
    let elf = firmware::for_tests()?;
    let mut cfg = HarnessConfig::preset(elf, prop, seed).expect("preset");
    tweak(&mut cfg);
    Some(RigSim::spawn(cfg).expect("rig-sim"))
}

fn summary(dir: &Path) -> Vec<csv::StringRecord> {
    let mut r = csv::Reader::from_path(dir.join("summary.csv")).expect("summary.csv");
    let header = r.headers().expect("header").clone();
    let mut rows = vec![header];
    rows.extend(r.records().map(|x| x.expect("row")));
    rows
}

fn number(rows: &[csv::StringRecord], row: usize, column: &str) -> f64 {
    let i = rows[0]
        .iter()
        .position(|h| h == column)
        .unwrap_or_else(|| panic!("no column {column}"));
    rows[row][i]
        .parse()
        .unwrap_or_else(|_| panic!("{column} in row {row}: {:?}", &rows[row][i]))
}

#[test]
fn pwm_sweep_on_the_simulated_board_matches_the_bench() {
    let Some(sim) = spawn("15x8", 7, |_| {}) else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("run");
    let started = Instant::now();
    let result = thrustlab()
        .args(["sweep", "--rig"])
        .arg(format!("pty:{}", sim.path().display()))
        .args([
            "--prop", "15x8", "--arm", "--from", "1100", "--to", "1500", "--count", "3",
        ])
        .args(["--settle", "1.5", "--measure", "1"])
        .arg("--out")
        .arg(&out)
        .stdin(Stdio::null())
        .output()
        .expect("thrustlab sweep");
    let took = started.elapsed();
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(
        result.status.success(),
        "sweep failed after {took:?}: {stderr}"
    );
    assert!(
        stderr.contains("no accelerometer"),
        "the missing channel is named: {stderr}"
    );
    let rows = summary(&out);
    assert_eq!(rows.len(), 4, "three steps");
    let c_th = sim.with(|h| h.config().bench.propeller.c_th_rpm());
    let sensors = sim.with(|h| h.sensor_config().clone());
    let mut last = 0.0;
    for (row, us) in [(1, 1100.0), (2, 1300.0), (3, 1500.0)] {
        let f = number(&rows, row, "Thrust (N)");
        let n = number(&rows, row, "Motor Optical Speed (RPM)");
        let samples = number(&rows, row, "Samples");
        assert!(f > last, "thrust rises: {f} N after {last} N");
        last = f;
        // At 80 samples/s, 1 s of measure: never more; fewer when simavr falls behind real
        // time on a loaded machine (the board's own rate, in its µs stamps, is checked by
        // the firmware's tests).
        assert!((20.0..=90.0).contains(&samples), "{samples} samples");
        // The cell against C_th n² at the optical speed the firmware measured ...
        let expected = c_th * n * n;
        let tol = 4.0 * sensors.thrust_noise_n / samples.sqrt()
            + sensors.thrust_drift_bound_n()
            + sensors.creep_fraction * expected
            + 0.01 * expected;
        assert!(
            (f - expected).abs() < tol,
            "{us} us: {f} N against C_th n² = {expected} N (tol {tol})"
        );
        // ... and against the bench's steady state at that pulse (the ESC's mapping).
        let steady = sim.with(|h| h.steady_thrust_n(us));
        eprintln!(
            "{us} us: {f:.3} N ({samples} samples) against C_th n² {expected:.3} N and the bench's steady {steady:.3} N"
        );
        assert!(
            (f - steady).abs() < tol + 0.02 * steady,
            "{us} us: {f} N against the bench's {steady} N"
        );
    }
    assert!(last > 1.0);
    let lag = sim.lag();
    eprintln!(
        "sweep took {took:?}; simulation lag now {:.3} s, max {:.3} s",
        lag.now_s, lag.max_s
    );
}

#[test]
fn calibrate_finds_the_cells_true_gain_and_saves_it() {
    // A cell 4 % more sensitive than the firmware's default assumes.
    let Some(sim) = spawn("15x8", 8, |c| c.wiring.thrust_counts_per_n *= 1.04) else {
        return;
    };
    let true_gain = sim.with(|h| 1.0 / h.config().wiring.thrust_counts_per_n);
    let mut child = thrustlab()
        .args(["calibrate", "--rig"])
        .arg(format!("pty:{}", sim.path().display()))
        .args(["--mass-g", "500", "--yes"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("thrustlab calibrate");
    let stdout = child.stdout.take().expect("stdout");
    let mut transcript = String::new();
    for line in BufReader::new(stdout).lines() {
        let line = line.expect("line");
        if line.starts_with("Hang the 500 g mass") {
            // The operator hangs it, a moment later.
            std::thread::sleep(Duration::from_millis(300));
            sim.with(|h| h.set_hung_mass_kg(0.5));
        }
        transcript.push_str(&line);
        transcript.push('\n');
    }
    let status = child.wait().expect("wait");
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().expect("stderr"), &mut stderr).ok();
    assert!(
        status.success(),
        "calibrate failed:\n{transcript}\n{stderr}"
    );
    assert!(
        transcript.contains("saved in the board's EEPROM"),
        "{transcript}"
    );
    let check = transcript
        .lines()
        .find_map(|l| l.strip_prefix("the mass now reads "))
        .and_then(|l| l.split(' ').next())
        .and_then(|v| v.parse::<f64>().ok())
        .expect("check line");
    assert!(
        (check - 0.5 * STANDARD_GRAVITY).abs() < 0.03,
        "{check} N after calibration"
    );
    let stored = transcript
        .lines()
        .find_map(|l| l.strip_prefix("thrust_gain = "))
        .and_then(|v| v.parse::<f64>().ok())
        .expect("thrust_gain line");
    assert!(
        (stored / true_gain - 1.0).abs() < 0.005,
        "{stored} against the true {true_gain}"
    );
    // The EEPROM holds it: magic, version, length, then the gain (little-endian float).
    let eeprom = sim.with(|h| h.eeprom(8));
    assert_eq!(eeprom.get(..3), Some(&b"TL\x01"[..]), "{eeprom:?}");
    let saved = f32::from_le_bytes([eeprom[4], eeprom[5], eeprom[6], eeprom[7]]);
    assert!(
        (f64::from(saved) / stored - 1.0).abs() < 1e-6,
        "{saved} in EEPROM"
    );
}
