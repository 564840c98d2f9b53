//! Identification from virtual-rig sweeps: the stand-driver's bench (identify's motor and
//! propeller models, battery sag, heating) read through its sensor models, swept in
//! process like the sweep engine does (settle, then average a measure window), then fitted
//! by identify. The bench's true constants must come back.

use identify::dataset::{Dataset, Metadata, Point};
use identify::fit::motor_fit::{MotorFitOptions, fit_motor};
use identify::fit::propeller_fit::fit_propeller;
use stand_driver::sim::{Bench, Drive, SensorConfig, Sensors};

/// Physics step, s (the bench's default) and samples per rig-board sample (1 kHz).
const DT: f64 = 1e-4;
const PER_SAMPLE: usize = 10;

/// A duty sweep 0.30…0.90 in 13 steps: 0.8 s settle, 0.5 s measure at 1 kHz.
fn sweep(preset: &str, sensors: SensorConfig) -> (Dataset, Bench) {
    let mut bench = Bench::preset(preset).expect("preset");
    let mut s = Sensors::new(sensors);
    s.update(&bench);
    s.tare();
    let mut points = Vec::new();
    for step in 0..13 {
        let duty = 0.30 + 0.05 * step as f64;
        let run = |bench: &mut Bench, n: usize| {
            for _ in 0..n * PER_SAMPLE {
                let u = duty * bench.bus_voltage_v();
                bench.step(DT, Drive::Voltage(u));
            }
        };
        run(&mut bench, 800);
        let (mut f, mut q, mut n, mut u, mut i, mut samples) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for _ in 0..500 {
            run(&mut bench, 1);
            s.update(&bench);
            let r = s.read(&bench);
            f += r.thrust_n;
            q += r.torque_nm;
            n += r.speed_rpm;
            // ESC telemetry (duty × V_in and motor current), taken as exact here.
            u += bench.armature_voltage_v();
            i += bench.motor_current_a();
            samples += 1.0;
        }
        points.push(Point {
            speed_rad_s: identify::units::rpm_to_rad_s(n / samples),
            thrust_n: Some(f / samples),
            torque_nm: Some(q / samples),
            motor_voltage_v: Some(u / samples),
            motor_current_a: Some(i / samples),
            duty: Some(duty),
            step,
            ..Default::default()
        });
    }
    let cfg = bench.config();
    let meta = Metadata {
        propeller: Some(cfg.propeller.name.clone()),
        diameter_m: Some(cfg.propeller.diameter_m),
        ..Default::default()
    };
    (
        Dataset {
            meta,
            points,
            steps: Vec::new(),
        },
        bench,
    )
}

/// White noise only (no creep, drift or offset): the setting the 95 % interval is for.
fn white(seed: u64) -> SensorConfig {
    SensorConfig {
        seed,
        thrust_noise_n: 0.5,
        torque_noise_nm: 0.02,
        thrust_drift_n: 0.0,
        torque_drift_nm: 0.0,
        creep_fraction: 0.0,
        ..SensorConfig::default()
    }
}

#[test]
fn virtual_rig_sweeps_recover_c_th_inside_the_interval() {
    // 60 seeded sweeps; a correct 95 % interval covers 57 on average (sd 1.7), so ≥ 51
    // passes almost surely and a wrong interval (z instead of t, or a mis-scaled error)
    // does not.
    let truth = Bench::preset("15x8")
        .expect("preset")
        .config()
        .propeller
        .clone();
    let (mut cover_t, mut cover_q) = (0, 0);
    for seed in 0..60 {
        let (ds, _) = sweep("15x8", white(seed));
        let fit = fit_propeller(&ds, None).expect("fit");
        cover_t += usize::from(fit.thrust.k.covers(truth.k_t));
        cover_q += usize::from(fit.torque.expect("torque").k.covers(truth.k_q));
    }
    assert!(cover_t >= 51, "thrust coverage {cover_t}/60");
    assert!(cover_q >= 51, "torque coverage {cover_q}/60");
}

#[test]
fn realistic_sensors_bias_c_th_by_less_than_their_creep_and_drift() {
    // Default sensors add creep (5e-4 of the load) and a bounded zero drift; the
    // tachometer counts 1 µs ticks. These are systematic, so the bound is on the error,
    // not on interval coverage: 0.3 % covers creep + drift bound (0.04 N on ≥ 10 N) +
    // tachometer quantisation with margin.
    for preset in ["15x8", "21x10"] {
        let (ds, bench) = sweep(preset, SensorConfig::default());
        let truth = &bench.config().propeller;
        let fit = fit_propeller(&ds, None).expect("fit");
        let rel = (fit.thrust.k.value - truth.k_t).abs() / truth.k_t;
        assert!(rel < 3e-3, "{preset}: k_t off by {rel:e}");
        // Steady state from ESC telemetry: U = R_a I + K_e ω is exact at steady state.
        let m = fit_motor(&ds, &MotorFitOptions::default());
        let p = &bench.config().motor;
        let r_a = m.r_a.expect("R_a").value;
        let k_e = m.k_e.expect("K_e").value;
        assert!(
            (r_a - p.r_a).abs() / p.r_a < 0.01,
            "{preset}: R_a {r_a} vs {}",
            p.r_a
        );
        assert!(
            (k_e - p.k_e).abs() / p.k_e < 0.002,
            "{preset}: K_e {k_e} vs {}",
            p.k_e
        );
    }
}
