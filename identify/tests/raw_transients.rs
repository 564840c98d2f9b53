//! J from a sweep's raw samples: a thrustlab `raw.csv` written from the motor model
//! (AT4125 540 kV with a 15×8, 1 kHz rig-board samples, tachometer rounded to 1 r/min)
//! is cut into duty steps, and the speed-only fit with R_a and K_e fixed recovers J.
//! Steps that cannot resolve the dynamics are refused with the reason.

use std::fmt::Write as _;
use std::path::Path;

use identify::fit::Estimate;
use identify::fit::motor_fit::fit_mechanical;
use identify::import::run_raw::{Transients, read_transients};
use identify::motor::{DiscreteMotor, MotorParams, MotorState};
use identify::propeller::Propeller;
use identify::units::{rad_s_to_rpm, rpm_to_rad_s};

const HEADER: &str = "Time (s),Step,Phase,ESC duty (%),Thrust (N),Torque (N·m),Voltage (V),Current (A),Motor Electrical Speed (RPM),Motor Optical Speed (RPM),Motor Current (A),Motor Voltage (V)";
const V_BUS: f64 = 22.2;

/// Duty steps 0.2 → 0.8 (1 s each) from the steady state at 0.2; the optical speed is the
/// true speed rounded to 1 r/min, or (`held`) refreshed only every 20 ms like the ESC's
/// telemetry.
fn write_raw(dir: &Path, held: bool) -> MotorParams {
    let m = MotorParams::preset("at4125-540kv").expect("motor preset");
    let prop = Propeller::preset("15x8").expect("prop preset");
    let k_q = prop.torque(1.0);
    let sub = 10;
    let motor = DiscreteMotor::new(m.clone(), 1e-3 / f64::from(sub));
    let duties = [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8];
    let (w0, i0) = m.steady_state(duties[0] * V_BUS, k_q);
    let mut st = MotorState {
        current: i0,
        omega: w0,
    };
    let mut csv = format!("{HEADER}\n");
    let mut shown = w0;
    let mut k = 0usize;
    for (step, duty) in duties.iter().enumerate() {
        for _ in 0..1000 {
            if !held || k.is_multiple_of(20) {
                shown = st.omega;
            }
            let rpm = rad_s_to_rpm(shown).round();
            let erpm = rad_s_to_rpm(st.omega) * f64::from(m.pole_pairs);
            writeln!(
                csv,
                "{:.6},{step},settle,{},0,{},{V_BUS},{},{erpm:.0},{rpm},,",
                k as f64 * 1e-3,
                duty * 100.0,
                prop.torque(st.omega),
                duty * st.current
            )
            .expect("write");
            for _ in 0..sub {
                motor.step(&mut st, duty * V_BUS, |w| k_q * w * w.abs());
            }
            k += 1;
        }
    }
    std::fs::write(dir.join("raw.csv"), csv).expect("write raw.csv");
    m
}

#[test]
fn speed_only_duty_steps_recover_the_inertia() {
    let dir = tempfile::tempdir().expect("tempdir");
    let m = write_raw(dir.path(), false);
    let Transients::Steps { series, notes } =
        read_transients(&dir.path().join("raw.csv"), None).expect("readable")
    else {
        panic!("the steps were refused")
    };
    assert_eq!(series.len(), 6, "{notes:?}");
    assert!(series.iter().all(|s| s.current_a.is_empty()));
    assert!((series[0].voltage_v[1] - 0.3 * V_BUS).abs() < 1e-9);
    // R_a and K_e as a steady-state fit would give them (0.75 % and 0.2 % uncertainty).
    let r_a = Estimate::new(m.r_a, 0.0075 * m.r_a, 7.0);
    let k_e = Estimate::new(m.k_e, 0.002 * m.k_e, 7.0);
    let d = fit_mechanical(&series, r_a, k_e).expect("fit");
    let j = d.get("j").expect("j");
    // Same model as the data; only the 1 r/min rounding (0.1 rad/s) perturbs the fit, so
    // J comes back within 1 %, and its interval (which carries R_a's and K_e's
    // uncertainty) covers the truth.
    assert!(
        (j.value - m.j).abs() / m.j < 0.01,
        "J = {j:?}, truth {}",
        m.j
    );
    assert!(j.ci95[0] <= m.j && m.j <= j.ci95[1], "{j:?}");
    let k_q = d.get("k_q").expect("k_q").value;
    let truth_k_q = Propeller::preset("15x8").expect("prop").torque(1.0);
    assert!((k_q - truth_k_q).abs() / truth_k_q < 0.01, "k_q = {k_q}");
    assert!(
        (d.mechanical_time_constant_s - m.mechanical_time_constant()).abs()
            < 0.01 * m.mechanical_time_constant()
    );
    assert!(d.rmse_speed_rad_s < rpm_to_rad_s(1.0));
}

#[test]
fn a_held_speed_channel_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    write_raw(dir.path(), true);
    let Transients::Refused(why) =
        read_transients(&dir.path().join("raw.csv"), None).expect("readable")
    else {
        panic!("a 50 Hz speed was accepted")
    };
    assert!(why.contains("sample rate is too low"), "{why}");
}

#[test]
fn a_slew_limited_plan_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    write_raw(dir.path(), false);
    let json = dir.path().join("run.json");
    std::fs::write(
        &json,
        r#"{"plan": {"kind": "steps", "from": 0.2, "to": 0.8, "count": 7, "slew_per_s": 0.5}}"#,
    )
    .expect("write run.json");
    let Transients::Refused(why) =
        read_transients(&dir.path().join("raw.csv"), Some(&json)).expect("readable")
    else {
        panic!("a slew-limited plan was accepted")
    };
    assert!(why.contains("slew"), "{why}");
}

#[test]
fn a_bad_cell_names_file_line_and_column() {
    let dir = tempfile::tempdir().expect("tempdir");
    let raw = dir.path().join("raw.csv");
    std::fs::write(
        &raw,
        format!("{HEADER}\n0.000,0,settle,ten,0,0,22,0,0,0,,\n"),
    )
    .expect("write");
    let err = read_transients(&raw, None).expect_err("bad duty");
    let msg = err.to_string();
    assert!(
        msg.contains("raw.csv:2") && msg.contains("column 4"),
        "{msg}"
    );
}
