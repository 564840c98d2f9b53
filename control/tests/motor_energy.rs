//! The stiff armature-voltage motor of reference-values.md: the exact-ZOH motor used by the
//! plant against the implicit-Radau reference, and the energy balance
//! ∫U·I dt = ∫R·I² dt + ½L·I² + ½J·ω² + ∫T_L·ω dt, which holds only with K_t = K_e in SI.

use identify::motor::{DiscreteMotor, MotorParams, MotorState};
use identify::units::rad_s_to_rpm;

const U: f64 = 35.0;
const CQ: f64 = 1e-4;

fn motor(k_t: f64) -> MotorParams {
    MotorParams {
        r_a: 0.05,
        l_a: 50e-6,
        k_e: 0.01 * 30.0 / std::f64::consts::PI,
        k_t,
        j: 0.05,
        b: 0.0,
        t_f: 0.0,
        pole_pairs: 7,
    }
}

#[test]
fn discrete_motor_matches_the_radau_reference() {
    let p = motor(0.01 * 30.0 / std::f64::consts::PI);
    let m = DiscreteMotor::new(p, 1e-4);
    let mut s = MotorState::default();
    for _ in 0..5000 {
        m.step(&mut s, U, |w| CQ * w * w.abs());
    }
    let n = rad_s_to_rpm(s.omega);
    assert!((n - 2696.676283).abs() / 2696.676283 < 1e-6, "n = {n}");
    assert!(
        (s.current - 160.948563).abs() / 160.948563 < 1e-5,
        "I = {}",
        s.current
    );
}

/// Classic RK4 on [I, ω, ∫U I, ∫R I², ∫T_L ω] for 0.5 s; returns the relative imbalance.
fn energy_imbalance(p: &MotorParams, dt: f64) -> (f64, f64) {
    let f = |x: &[f64; 5]| -> [f64; 5] {
        let (i, w) = (x[0], x[1]);
        let tl = CQ * w * w.abs();
        [
            (U - p.r_a * i - p.k_e * w) / p.l_a,
            (p.k_t * i - tl) / p.j,
            U * i,
            p.r_a * i * i,
            tl * w,
        ]
    };
    let mut x = [0.0; 5];
    let steps = (0.5 / dt).round() as usize;
    for _ in 0..steps {
        let add = |a: &[f64; 5], k: &[f64; 5], h: f64| -> [f64; 5] {
            std::array::from_fn(|j| a[j] + h * k[j])
        };
        let k1 = f(&x);
        let k2 = f(&add(&x, &k1, dt / 2.0));
        let k3 = f(&add(&x, &k2, dt / 2.0));
        let k4 = f(&add(&x, &k3, dt));
        for j in 0..5 {
            x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
        }
    }
    let stored = 0.5 * p.l_a * x[0] * x[0] + 0.5 * p.j * x[1] * x[1];
    ((x[2] - (x[3] + stored + x[4])) / x[2], rad_s_to_rpm(x[1]))
}

#[test]
fn energy_balances_only_with_kt_equal_ke_in_si() {
    let ke = 0.01 * 30.0 / std::f64::consts::PI;
    let (imbalance, n) = energy_imbalance(&motor(ke), 1e-5);
    assert!(imbalance.abs() < 1e-8, "relative imbalance {imbalance:e}");
    // The fine-step integrator agrees with the reference speed too.
    assert!((n - 2696.676283).abs() / 2696.676283 < 1e-8, "n = {n}");
    // K_t = C_eΦ (the paper's eq. 20 without 30/π): the books no longer balance.
    let (broken, _) = energy_imbalance(&motor(0.01), 1e-5);
    assert!(broken.abs() > 0.01, "imbalance {broken:e}");
}
