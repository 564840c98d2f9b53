//! The paper's experiments and the closed loop's step-size independence.

use control::altitude::{ControllerKind, Tuning};
use control::scenario::{Scenario, run_scenario};

#[test]
fn case1_converges_before_140_s_with_mean_error_below_1_m() {
    let s = Scenario::preset("case1").expect("preset");
    let r = run_scenario(&s, ControllerKind::Adrc, None, true).expect("runs");
    let m = r.metrics;
    eprintln!("case1 adrc {m:?}");
    assert!(!m.diverged);
    let c = m.converge_time_s.expect("converges");
    assert!(c < 140.0, "converges at {c} s");
    assert!(
        m.mean_abs_error_m < 1.0,
        "mean error {} m",
        m.mean_abs_error_m
    );
    // The gust did disturb it, and the observer saw the disturbance.
    assert!(m.max_abs_error_m > 1e-3);
    assert!(m.observer_disturbance_final_m_s2.expect("adrc") < 0.05);
    // Starts 10 m high: the first sample's error is 10 m.
    assert!((r.series[0].altitude_m - 510.0).abs() < 1e-12);
}

#[test]
fn case2_adrc_max_error_is_below_pid() {
    let s = Scenario::preset("case2").expect("preset");
    let a = run_scenario(&s, ControllerKind::Adrc, None, false)
        .expect("runs")
        .metrics;
    let p = run_scenario(&s, ControllerKind::Pid, None, false)
        .expect("runs")
        .metrics;
    eprintln!("case2 adrc {a:?}\ncase2 pid {p:?}");
    assert!(!a.diverged && !p.diverged);
    assert!(
        a.max_abs_error_m < p.max_abs_error_m,
        "{} vs {}",
        a.max_abs_error_m,
        p.max_abs_error_m
    );
}

#[test]
fn halving_the_plant_step_does_not_change_the_closed_loop() {
    let mut s = Scenario::preset("case2").expect("preset");
    let run = |s: &Scenario| run_scenario(s, ControllerKind::Adrc, None, true).expect("runs");
    let a = run(&s);
    s.timing.plant_substeps = 2;
    let b = run(&s);
    s.timing.plant_substeps = 4;
    let c = run(&s);
    let max_diff = |x: &[control::scenario::Sample], y: &[control::scenario::Sample]| {
        x.iter()
            .zip(y)
            .map(|(p, q)| (p.altitude_m - q.altitude_m).abs())
            .fold(0.0, f64::max)
    };
    let ab = max_diff(&a.series, &b.series);
    let bc = max_diff(&b.series, &c.series);
    eprintln!("step halving: {ab:e} then {bc:e}");
    assert!(bc < 1e-3, "{bc}");
    assert!(bc <= ab);
    assert!((a.metrics.max_abs_error_m - c.metrics.max_abs_error_m).abs() < 2e-3);
}

#[test]
fn flight_test_and_paper_presets_run() {
    let s = Scenario::preset("flight-test").expect("preset");
    for kind in [ControllerKind::Adrc, ControllerKind::Pid] {
        let m = run_scenario(&s, kind, None, false).expect("runs").metrics;
        eprintln!("flight-test {kind:?} {m:?}");
        assert!(!m.diverged);
    }
    let mut s = Scenario::preset("case2").expect("preset");
    s.tuning = Tuning::Paper;
    for kind in [ControllerKind::Adrc, ControllerKind::Pid] {
        let m = run_scenario(&s, kind, None, false).expect("runs").metrics;
        eprintln!("paper gains case2 {kind:?} {m:?}");
    }
}

#[test]
fn monte_carlo_plus_minus_20_percent_converges_in_every_run() {
    use control::monte_carlo::{MonteCarloSpec, run_monte_carlo};
    let s = Scenario::preset("case1").expect("preset");
    let spec = MonteCarloSpec::paper(50, 42);
    let calls = std::sync::atomic::AtomicUsize::new(0);
    let r = run_monte_carlo(
        &s,
        &spec,
        &[ControllerKind::Adrc, ControllerKind::Pid],
        None,
        &|_, _| {
            calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        },
    )
    .expect("runs");
    assert_eq!(calls.into_inner(), 100);
    let adrc = &r.controllers[0];
    eprintln!(
        "MC adrc conv {} max {:?}",
        adrc.converged_fraction, adrc.max_abs_error_m
    );
    eprintln!(
        "MC pid conv {} max {:?}",
        r.controllers[1].converged_fraction, r.controllers[1].max_abs_error_m
    );
    assert_eq!(adrc.converged_fraction, 1.0);
    assert!(adrc.mean_abs_error_m.worst < 1.0);
    // The factors really span ±20 % and are reproducible from the seed.
    let kt: Vec<f64> = r.factors.iter().map(|f| f[0]).collect();
    assert!(kt.iter().all(|f| (0.8..=1.2).contains(f)));
    assert!(kt.iter().cloned().fold(f64::MAX, f64::min) < 0.85);
    assert!(kt.iter().cloned().fold(f64::MIN, f64::max) > 1.15);
    let again = run_monte_carlo(
        &s,
        &MonteCarloSpec::paper(3, 42),
        &[ControllerKind::Adrc],
        None,
        &|_, _| {},
    )
    .expect("runs");
    assert_eq!(again.factors[..], r.factors[..3]);
    assert_eq!(again.controllers[0].runs[..], adrc.runs[..3]);
}

#[test]
fn monte_carlo_with_each_propeller_different_still_converges() {
    use control::monte_carlo::{FactorDist, MonteCarloSpec, Perturbation, run_monte_carlo};
    let s = Scenario::preset("case2").expect("preset");
    let mut spec = MonteCarloSpec::paper(12, 9);
    spec.perturbations = vec![Perturbation {
        param: "k_t_rotor".into(),
        dist: FactorDist::Uniform { rel: 0.2 },
    }];
    let r = run_monte_carlo(&s, &spec, &[ControllerKind::Adrc], None, &|_, _| {}).expect("runs");
    // One factor per rotor, and the rotors really differ.
    assert!(r.factors.iter().all(|f| f.len() == 4));
    assert!(
        r.factors[0]
            .iter()
            .any(|&f| (f - r.factors[0][0]).abs() > 1e-3)
    );
    assert_eq!(r.controllers[0].converged_fraction, 1.0);
    assert!(r.controllers[0].max_abs_error_m.worst < 1.0);
}
