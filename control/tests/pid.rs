//! The PID: filtered derivative on the measurement, anti-windup that recovers fast.

use control::pid::{Pid, PidParams};

fn params() -> PidParams {
    PidParams {
        kp: 2.0,
        ki: 1.0,
        kd: 0.5,
        dt: 0.01,
        derivative_filter_tau: 0.05,
        u_min: -1.0,
        u_max: 1.0,
    }
}

#[test]
fn no_derivative_kick_on_a_reference_step() {
    let mut p = Pid::new(PidParams {
        ki: 0.0,
        u_min: -100.0,
        u_max: 100.0,
        ..params()
    })
    .expect("valid");
    p.reset(0.0);
    assert_eq!(p.update(0.0, 1.0), 2.0);
}

#[test]
fn derivative_is_filtered_first_order() {
    let mut p = Pid::new(PidParams {
        kp: 0.0,
        ki: 0.0,
        kd: 1.0,
        u_min: -100.0,
        u_max: 100.0,
        ..params()
    })
    .expect("valid");
    p.reset(0.0);
    // A ramp y = t: the filtered derivative approaches −k_d ẏ = −1 with time constant τ.
    let mut u = 0.0;
    for k in 1..=100 {
        u = p.update(k as f64 * 0.01, 0.0);
    }
    assert!((u + 1.0).abs() < 1e-6, "{u}");
}

/// First-order plant ẏ = u − 0.9 (it cannot reach the first reference) with a long saturated stretch; returns the time (s) the
/// output needs to come back within 0.05 of the reference after the reference drops.
fn recovery_time(anti_windup: bool) -> f64 {
    let prm = params();
    let mut p = Pid::new(prm).expect("valid");
    let mut y = 0.0;
    let mut windup_integral = 0.0;
    let mut t_back = f64::NAN;
    for k in 0..4000 {
        let t = k as f64 * prm.dt;
        let r = if t < 10.0 { 5.0 } else { 0.0 }; // unreachable at first: u saturates
        let u = if anti_windup {
            p.update(y, r)
        } else {
            // Textbook PID without anti-windup, for comparison.
            windup_integral += prm.ki * (r - y) * prm.dt;
            (prm.kp * (r - y) + windup_integral).clamp(prm.u_min, prm.u_max)
        };
        y += prm.dt * (u - 0.9);
        if t > 10.0 && t_back.is_nan() && y.abs() < 0.05 {
            t_back = t - 10.0;
        }
    }
    t_back
}

#[test]
fn recovers_from_saturation_fast() {
    let with = recovery_time(true);
    let without = recovery_time(false);
    assert!(with < 1.5, "with anti-windup: {with} s");
    assert!(
        without.is_nan() || without > 2.0 * with,
        "{with} vs {without}"
    );
}

#[test]
fn integral_removes_steady_state_error() {
    let prm = PidParams {
        u_min: -10.0,
        u_max: 10.0,
        ..params()
    };
    let mut p = Pid::new(prm).expect("valid");
    let mut y = 0.0;
    for _ in 0..5000 {
        let u = p.update(y, 1.0);
        y += prm.dt * (u - 0.5 - 0.2 * y);
    }
    assert!((y - 1.0).abs() < 1e-4, "{y}");
    assert!(p.integral() > 0.0);
}

#[test]
fn output_stays_in_limits() {
    let mut p = Pid::new(params()).expect("valid");
    for k in 0..100 {
        let u = p.update(0.0, if k % 2 == 0 { 100.0 } else { -100.0 });
        assert!((-1.0..=1.0).contains(&u));
    }
}
