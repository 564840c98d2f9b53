//! Recovery of known constants from synthetic data made with identify's own models plus
//! seeded Gaussian noise.

use identify::dataset::{Dataset, Direction, Metadata, Point, TimeSeries};
use identify::fit::compare::{hysteresis, repeats};
use identify::fit::motor_fit::{MotorFitOptions, fit_motor};
use identify::fit::propeller_fit::fit_propeller;
use identify::motor::{DiscreteMotor, MotorParams, MotorState};
use identify::propeller::Propeller;
use identify::units::rpm_to_rad_s;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

fn sweep(
    prop: &Propeller,
    seed: u64,
    sigma_f: f64,
    sigma_q: f64,
    k_t_down: f64,
    repeats: usize,
) -> Dataset {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let nf = Normal::new(0.0, sigma_f).expect("sigma");
    let nq = Normal::new(0.0, sigma_q).expect("sigma");
    let mut points = Vec::new();
    for repeat in 0..repeats {
        for (step, rpm) in (2000..=8000)
            .step_by(500)
            .chain((2000..8000).step_by(500).rev())
            .enumerate()
        {
            let w = rpm_to_rad_s(rpm as f64);
            let down = step > 12;
            let k_t = if down { k_t_down } else { prop.k_t };
            points.push(Point {
                speed_rad_s: w,
                thrust_n: Some(k_t * w * w + nf.sample(&mut rng)),
                torque_nm: Some(prop.torque(w) + nq.sample(&mut rng)),
                step,
                direction: if down { Direction::Down } else { Direction::Up },
                repeat,
                ..Default::default()
            });
        }
    }
    Dataset {
        meta: Metadata {
            propeller: Some(prop.name.clone()),
            diameter_m: Some(prop.diameter_m),
            air_density_kg_m3: Some(1.225),
            ..Default::default()
        },
        points,
        steps: Vec::new(),
    }
}

#[test]
fn propeller_constants_fall_inside_the_95_percent_interval_in_at_least_90_percent_of_200_runs() {
    // A correct 95 % interval covers in 190 of 200 runs on average (sd ≈ 3.1); 180 is
    // 3.2 sd below, so this passes almost surely for a correct interval and fails for a
    // z-interval on few points or a mis-scaled standard error.
    let prop = Propeller::preset("15x8").expect("preset");
    let (mut cover_t, mut cover_q) = (0, 0);
    for seed in 0..200 {
        // 13 points of one up-sweep: few degrees of freedom, where t matters.
        let ds =
            sweep(&prop, seed, 0.3, 0.01, prop.k_t, 1).filtered(|p| p.direction == Direction::Up);
        let fit = fit_propeller(&ds, None).expect("fit");
        cover_t += usize::from(fit.thrust.k.covers(prop.k_t));
        cover_q += usize::from(fit.torque.expect("torque").k.covers(prop.k_q));
    }
    assert!(cover_t >= 180, "thrust coverage {cover_t}/200");
    assert!(cover_q >= 180, "torque coverage {cover_q}/200");
    assert!(
        cover_t < 200 || cover_q < 200,
        "intervals suspiciously wide"
    );
}

#[test]
fn clean_quadratic_data_are_not_flagged_and_a_rising_coefficient_is() {
    let prop = Propeller::preset("21x10").expect("preset");
    let ds = sweep(&prop, 7, 0.3, 0.01, prop.k_t, 1).filtered(|p| p.direction == Direction::Up);
    let fit = fit_propeller(&ds, None).expect("fit");
    assert!(
        !fit.thrust_diagnostics.patterned,
        "{}",
        fit.thrust_diagnostics.verdict
    );
    let ct = fit.dimensionless.expect("rho and D").ct.value;
    assert!((ct - prop.ct(1.225)).abs() / prop.ct(1.225) < 0.01);

    // k(ω) rising 15 % over the sweep, as Reynolds-number effects do.
    let mut rising = ds.clone();
    for p in &mut rising.points {
        let w = p.speed_rad_s;
        let k = prop.k_t * (0.92 + 0.15 * (w - 209.0) / 628.0);
        p.thrust_n = Some(k * w * w);
    }
    let fit = fit_propeller(&rising, None).expect("fit");
    let d = &fit.thrust_diagnostics;
    assert!(d.patterned, "{}", d.verdict);
    let alt = d.alternative.as_ref().expect("alternative");
    assert!(alt.prefers_alternative && alt.k_at_max > alt.k_at_min);
    assert!(d.verdict.contains("rises with speed"), "{}", d.verdict);
}

#[test]
fn hysteresis_and_repeats_are_tested() {
    let prop = Propeller::preset("15x8").expect("preset");
    // Same constant up and down: no significant difference; repeats agree.
    let ds = sweep(&prop, 3, 0.3, 0.01, prop.k_t, 3);
    let h = hysteresis(&ds).expect("both directions").expect("fit");
    assert!(!h.significant, "{h:?}");
    let r = repeats(&ds).expect("3 repeats").expect("fit");
    assert_eq!(r.per_group.len(), 3);
    assert!(r.agree, "{r:?}");
    assert!(r.pooled.covers(prop.k_t));
    // Down-sweep 3 % lower: detected, with the interval covering the true difference.
    let ds = sweep(&prop, 3, 0.3, 0.01, 0.97 * prop.k_t, 1);
    let h = hysteresis(&ds).expect("both directions").expect("fit");
    assert!(
        h.significant && h.difference.covers(0.03 * prop.k_t),
        "{h:?}"
    );
}

/// Steady-state telemetry of the AT4125 + 15×8 at duties 0.2…1.0 (VESC-style motor-side
/// voltage and current), with noise.
fn steady_telemetry(seed: u64) -> (Dataset, MotorParams) {
    let m = MotorParams::preset("at4125-540kv").expect("preset");
    let prop = Propeller::preset("15x8").expect("preset");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (nu, ni, nw, nq) = (
        Normal::new(0.0, 0.02).expect("sd"),
        Normal::new(0.0, 0.1).expect("sd"),
        Normal::new(0.0, 0.5).expect("sd"),
        Normal::new(0.0, 0.002).expect("sd"),
    );
    let mut points = Vec::new();
    for k in 0..17 {
        let duty = 0.2 + 0.05 * k as f64;
        let u = duty * 22.2;
        let (w, i) = m.steady_state(u, prop.k_q);
        points.push(Point {
            speed_rad_s: w + nw.sample(&mut rng),
            thrust_n: Some(prop.thrust(w)),
            torque_nm: Some(prop.torque(w) + nq.sample(&mut rng)),
            motor_voltage_v: Some(u + nu.sample(&mut rng)),
            motor_current_a: Some(i + ni.sample(&mut rng)),
            duty: Some(duty),
            step: k,
            ..Default::default()
        });
    }
    (
        Dataset {
            points,
            ..Default::default()
        },
        m,
    )
}

#[test]
fn steady_state_recovers_r_a_k_e_and_k_t() {
    let (ds, m) = steady_telemetry(11);
    let fit = fit_motor(&ds, &MotorFitOptions::default());
    let (r_a, k_e, k_t) = (
        fit.r_a.expect("R_a"),
        fit.k_e.expect("K_e"),
        fit.k_t.expect("K_t"),
    );
    // Noise 0.1 A on ~10–70 A and 0.5 rad/s on ~300–900 rad/s: R_a to a few %, K_e to
    // 0.5 %; the intervals must cover the truth.
    assert!(
        r_a.covers(m.r_a) && (r_a.value - m.r_a).abs() / m.r_a < 0.05,
        "{r_a:?}"
    );
    assert!(
        k_e.covers(m.k_e) && (k_e.value - m.k_e).abs() / m.k_e < 0.005,
        "{k_e:?}"
    );
    // Q = K_t I − B ω − T_f: the viscous term bends the line slightly, so K_t is within
    // 2 % (B ω is ≤ 0.01 N·m against up to 1.3 N·m) and I₀ ≈ (T_f + B ω̄)/K_t ≈ 1.2 A.
    assert!((k_t.value - m.k_t).abs() / m.k_t < 0.02, "{k_t:?}");
    let i0 = fit.i_0.expect("I₀").value;
    assert!((0.5..2.0).contains(&i0), "{i0}");
    let kv = fit.kv_rpm_per_v.expect("Kv").value;
    assert!((kv - 540.0).abs() < 5.0, "{kv}");
}

/// Duty steps 0 → 0.3 → 0.6 → 0.9 of 0.6 s each on a `bus_v` supply, simulated at 10 µs
/// and sampled at `rate_hz` with noise (0.5 rad/s, 0.2 A).
fn step_test(m: &MotorParams, prop: &str, bus_v: f64, rate_hz: f64, seed: u64) -> TimeSeries {
    let prop = Propeller::preset(prop).expect("preset");
    let sub = 10e-6;
    let per = (1.0 / rate_hz / sub).round() as usize;
    let dm = DiscreteMotor::new(m.clone(), sub);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (nw, ni) = (
        Normal::new(0.0, 0.5).expect("sd"),
        Normal::new(0.0, 0.2).expect("sd"),
    );
    let mut s = MotorState::default();
    let mut ts = TimeSeries::default();
    let n = (2.4 * rate_hz) as usize;
    for k in 0..n {
        let t = k as f64 / rate_hz;
        let duty = [0.0, 0.3, 0.6, 0.9][((t / 0.6) as usize).min(3)];
        let u = duty * bus_v;
        ts.t_s.push(t);
        ts.voltage_v.push(u);
        ts.current_a
            .push(s.current + if k == 0 { 0.0 } else { ni.sample(&mut rng) });
        ts.speed_rad_s
            .push(s.omega + if k == 0 { 0.0 } else { nw.sample(&mut rng) });
        for _ in 0..per {
            dm.step(&mut s, u, |w| prop.k_q * w * w.abs());
        }
    }
    ts
}

#[test]
fn duty_steps_recover_inertia_and_refuse_an_unresolved_inductance() {
    let m = MotorParams::preset("at4125-540kv").expect("preset");
    let ds = Dataset {
        steps: vec![step_test(&m, "15x8", 22.2, 1000.0, 5)],
        ..Default::default()
    };
    let fit = fit_motor(&ds, &MotorFitOptions::default());
    let d = fit.dynamic.as_ref().expect("dynamic fit");
    let get = |n: &str| {
        d.get(n)
            .unwrap_or_else(|| panic!("{n} in {:?}", d.parameters))
    };
    // 2400 samples of two channels: R_a and K_e to 2 %, J to 5 % (J only shows in the
    // three transients, ~0.1 s each).
    for (name, truth, tol) in [("r_a", m.r_a, 0.02), ("k_e", m.k_e, 0.02), ("j", m.j, 0.05)] {
        let e = get(name);
        assert!(
            (e.value - truth).abs() / truth < tol,
            "{name}: {e:?} vs {truth}"
        );
    }
    assert!(d.correlation.len() == d.parameters.len());
    let tau = d.mechanical_time_constant_s;
    assert!(
        (tau - m.mechanical_time_constant()).abs() / m.mechanical_time_constant() < 0.06,
        "{tau}"
    );
    // L_a/R_a = 0.4 ms against a 1 ms sample period: refused with the reason.
    let la = fit
        .not_identifiable
        .iter()
        .find(|n| n.parameter == "l_a")
        .expect("L_a refused");
    assert!(
        la.reason.contains("sample period 1.000 ms"),
        "{}",
        la.reason
    );
    assert!(d.get("l_a").is_none());
    let params = fit.to_params(7).expect("params");
    assert!((params.j - m.j).abs() / m.j < 0.05);
}

#[test]
fn inductance_is_identified_when_the_sample_rate_resolves_it() {
    // U8 KV100: L_a/R_a = 0.79 ms. At 10 kHz that is ~8 samples, enough (≥ 5).
    let m = MotorParams::preset("u8-kv100").expect("preset");
    let ds = Dataset {
        steps: vec![step_test(&m, "21x10", 44.4, 10_000.0, 1)],
        ..Default::default()
    };
    let fit = fit_motor(&ds, &MotorFitOptions::default());
    let d = fit.dynamic.as_ref().expect("dynamic fit");
    let l_a = d.get("l_a").expect("L_a identified");
    assert!((l_a.value - m.l_a).abs() / m.l_a < 0.03, "{l_a:?}");
    assert!(
        fit.not_identifiable
            .iter()
            .all(|n| n.parameter != "l_a" && n.parameter != "r_a")
    );
    // R_a and K_e come from the transients when there is no steady-state telemetry.
    let r_a = fit.r_a.expect("R_a");
    assert!((r_a.value - m.r_a).abs() / m.r_a < 0.02, "{r_a:?}");
    // At 1 kHz the same motor is refused, and the reason gives both times.
    let ds = Dataset {
        steps: vec![step_test(&m, "21x10", 44.4, 1000.0, 1)],
        ..Default::default()
    };
    let fit = fit_motor(&ds, &MotorFitOptions::default());
    let la = fit
        .not_identifiable
        .iter()
        .find(|n| n.parameter == "l_a")
        .expect("refused");
    assert!(
        la.reason.contains("sample period 1.000 ms")
            && la.reason.contains("electrical time constant"),
        "{}",
        la.reason
    );
}
