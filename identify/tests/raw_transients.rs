//! J from a sweep's raw samples: a thrustlab `raw.csv` written from the motor model
//! (AT4125 540 kV with a 15×8, 1 kHz rig-board samples, tachometer rounded to 1 r/min, or
//! 250 Hz readings as a loaded host takes them: jittered, some missing) is cut into duty
//! steps, and the speed-only fit with R_a and K_e fixed recovers J.
//! Steps that cannot resolve the dynamics are refused with the reason.

use std::fmt::Write as _;
use std::path::Path;

use identify::dataset::TimeSeries;
use identify::fit::Estimate;
use identify::fit::motor_fit::{DynamicFit, fit_mechanical};
use identify::import::run_raw::{Transients, read_transients};
use identify::motor::{DiscreteMotor, MotorParams, MotorState};
use identify::propeller::Propeller;
use identify::units::{rad_s_to_rpm, rpm_to_rad_s};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const HEADER: &str = "Time (s),Step,Phase,ESC duty (%),Thrust (N),Torque (N·m),Voltage (V),Current (A),Motor Electrical Speed (RPM),Motor Optical Speed (RPM),Motor Current (A),Motor Voltage (V)";
const V_BUS: f64 = 22.2;

/// How the rig's readings are taken.
#[derive(Clone, Copy)]
enum Sampling {
    /// Every 1 ms on the dot, the speed rounded to 1 r/min, or (`held`) refreshed only
    /// every 20 ms like the ESC's telemetry.
    Regular { held: bool },
    /// On a 4 ms (250 Hz) grid, each reading up to ±30 % of a period early or late (uniform,
    /// on a 10 µs grid), one reading in ten never coming (its command still goes out), the
    /// speed unrounded: a loaded host, noise-free.
    Jittered { seed: u64 },
}

/// Duty steps 0.2 → 0.8 (1 s each) from the steady state at 0.2, simulated in 10 µs steps;
/// each reading's row carries the command that went out with its request.
fn write_raw(dir: &Path, sampling: Sampling) -> MotorParams {
    let m = MotorParams::preset("at4125-540kv").expect("motor preset");
    let prop = Propeller::preset("15x8").expect("prop preset");
    let k_q = prop.torque(1.0);
    const SUB_S: f64 = 10e-6;
    let motor = DiscreteMotor::new(m.clone(), SUB_S);
    let duties = [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8];
    let (w0, i0) = m.steady_state(duties[0] * V_BUS, k_q);
    let mut st = MotorState {
        current: i0,
        omega: w0,
    };
    let (period_subs, per_step) = match sampling {
        Sampling::Regular { .. } => (100, 1000),
        Sampling::Jittered { .. } => (400, 250),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(match sampling {
        Sampling::Jittered { seed } => seed,
        Sampling::Regular { .. } => 0,
    });
    let jitter = period_subs * 3 / 10;
    // The instants, in 10 µs steps.
    let n = duties.len() * per_step;
    let instants: Vec<i64> = (0..n as i64)
        .map(|k| {
            let late = match sampling {
                Sampling::Regular { .. } => 0,
                Sampling::Jittered { .. } if k == 0 => 0,
                Sampling::Jittered { .. } => rng.random_range(-jitter..=jitter),
            };
            k * period_subs + late
        })
        .collect();
    let mut csv = format!("{HEADER}\n");
    let mut shown = w0;
    for (k, &at) in instants.iter().enumerate() {
        let step = k / per_step;
        let duty = duties[step];
        let written = match sampling {
            Sampling::Regular { held } => {
                if !held || k.is_multiple_of(20) {
                    shown = st.omega;
                }
                true
            }
            Sampling::Jittered { .. } => {
                shown = st.omega;
                k == 0 || !rng.random_bool(0.1)
            }
        };
        if written {
            let rpm = match sampling {
                Sampling::Regular { .. } => format!("{}", rad_s_to_rpm(shown).round()),
                Sampling::Jittered { .. } => format!("{:.4}", rad_s_to_rpm(shown)),
            };
            let erpm = rad_s_to_rpm(st.omega) * f64::from(m.pole_pairs);
            writeln!(
                csv,
                "{:.6},{step},settle,{},0,{},{V_BUS},{},{erpm:.0},{rpm},,",
                at as f64 * SUB_S,
                duty * 100.0,
                prop.torque(st.omega),
                duty * st.current
            )
            .expect("write");
        }
        let next = instants.get(k + 1).copied().unwrap_or(at + period_subs);
        for _ in at..next {
            motor.step(&mut st, duty * V_BUS, |w| k_q * w * w.abs());
        }
    }
    std::fs::write(dir.join("raw.csv"), csv).expect("write raw.csv");
    m
}

/// The six duty steps `read_transients` cuts from a `raw.csv` taken with `sampling`, and
/// the motor that made them.
fn six_steps(sampling: Sampling) -> (MotorParams, Vec<TimeSeries>) {
    let dir = tempfile::tempdir().expect("tempdir");
    let m = write_raw(dir.path(), sampling);
    let Transients::Steps { series, notes } =
        read_transients(&dir.path().join("raw.csv"), None).expect("readable")
    else {
        panic!("the steps were refused")
    };
    assert_eq!(series.len(), 6, "{notes:?}");
    (m, series)
}

/// The speed-only fit of `series` with R_a and K_e as a steady-state fit would give them
/// (0.75 % and 0.2 % uncertainty); its J and k_q within 1 % of the truth, `m`'s and the
/// 15×8's.
fn fit_within_1_percent(series: &[TimeSeries], m: &MotorParams, what: &str) -> DynamicFit {
    let r_a = Estimate::new(m.r_a, 0.0075 * m.r_a, 7.0);
    let k_e = Estimate::new(m.k_e, 0.002 * m.k_e, 7.0);
    let d = fit_mechanical(series, r_a, k_e).expect("fit");
    let j = d.get("j").expect("j");
    assert!(
        (j.value - m.j).abs() / m.j < 0.01,
        "{what}: J = {j:?}, truth {}",
        m.j
    );
    let k_q = d.get("k_q").expect("k_q").value;
    let truth_k_q = Propeller::preset("15x8").expect("prop").torque(1.0);
    assert!(
        (k_q - truth_k_q).abs() / truth_k_q < 0.01,
        "{what}: k_q = {k_q}"
    );
    d
}

#[test]
fn speed_only_duty_steps_recover_the_inertia() {
    let (m, series) = six_steps(Sampling::Regular { held: false });
    assert!(series.iter().all(|s| s.current_a.is_empty()));
    assert!((series[0].voltage_v[1] - 0.3 * V_BUS).abs() < 1e-9);
    // Same model as the data; only the 1 r/min rounding (0.1 rad/s) perturbs the fit, so
    // J comes back within 1 %, and its interval (which carries R_a's and K_e's
    // uncertainty) covers the truth.
    let d = fit_within_1_percent(&series, &m, "1 kHz");
    let j = d.get("j").expect("j");
    assert!(j.ci95[0] <= m.j && m.j <= j.ci95[1], "{j:?}");
    assert!(
        (d.mechanical_time_constant_s - m.mechanical_time_constant()).abs()
            < 0.01 * m.mechanical_time_constant()
    );
    assert!(d.rmse_speed_rad_s < rpm_to_rad_s(1.0));
}

#[test]
fn jittered_and_missing_readings_still_give_the_inertia() {
    for seed in 1..=3 {
        let (m, series) = six_steps(Sampling::Jittered { seed });
        // Every step is kept whole: no interval reaches a stall, and none is made up.
        assert!(series.iter().all(|s| s.t_s.len() > 200), "seed {seed}");
        // Noise-free, the model of the data: J within 1 % whatever the spacing (simulated
        // on one period, the mean, these intervals put J 3 % off).
        let d = fit_within_1_percent(&series, &m, &format!("seed {seed}"));
        assert!(
            (d.sample_period_s - 4e-3).abs() < 0.5e-3,
            "{}",
            d.sample_period_s
        );
    }
}

#[test]
fn a_held_speed_channel_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    write_raw(dir.path(), Sampling::Regular { held: true });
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
    write_raw(dir.path(), Sampling::Regular { held: false });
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
