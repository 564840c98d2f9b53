//! The brushless DC motor of paper eqs. 16–20, in SI units.
//!
//! ```text
//! L_a dI/dt = U_a − R_a I − K_e ω
//! J   dω/dt = K_t I − B ω − T_f sign(ω) − T_L(ω)
//! ```
//!
//! `I` in A, `ω` in rad/s, `U_a` in V, `K_e` in V·s/rad, `K_t` in N·m/A (equal to `K_e` in
//! SI, paper eq. 19), `J` in kg·m², `B` in N·m·s/rad, `T_f` (Coulomb friction) in N·m.
//!
//! The model is stiff (`L_a/R_a` ≈ 0.1–2 ms against a mechanical time constant of tens of
//! ms), so [`DiscreteMotor`] integrates the linear part exactly (zero-order hold of `U_a` and
//! of the load over the step) and takes the nonlinear load at a predicted mid-step speed.
//! It is stable at any step, and halving the step barely changes the answer.

use nalgebra::{Matrix2, Matrix4, Vector2};
use serde::{Deserialize, Serialize};

use crate::units::kv_to_ke;

/// Speed below which Coulomb friction is smoothed (rad/s), so that a motor at rest does not
/// chatter. 1 rad/s ≈ 10 r/min.
const FRICTION_SMOOTHING_RAD_S: f64 = 1.0;

/// Electrical and mechanical constants of one motor (with its rotor and propeller inertia).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct MotorParams {
    /// Armature (phase-equivalent) resistance R_a, Ω.
    pub r_a: f64,
    /// Armature inductance L_a, H.
    pub l_a: f64,
    /// Back-EMF constant K_e = C_eΦ·30/π, V·s/rad.
    pub k_e: f64,
    /// Torque constant K_t, N·m/A.
    pub k_t: f64,
    /// Rotor plus propeller inertia J, kg·m².
    pub j: f64,
    /// Viscous friction B, N·m·s/rad.
    pub b: f64,
    /// Coulomb friction T_f, N·m.
    pub t_f: f64,
    /// Magnet pole pairs (electrical speed = mechanical speed × pole pairs).
    pub pole_pairs: u32,
}

/// Instantaneous state of a motor.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct MotorState {
    /// Armature current, A.
    pub current: f64,
    /// Shaft speed, rad/s.
    pub omega: f64,
}

impl MotorParams {
    /// Names of the built-in presets (see [`MotorParams::preset`]).
    pub const PRESET_NAMES: [&'static str; 2] = ["at4125-540kv", "u8-kv100"];

    /// A named preset. Values are typical of the class, chosen so that the preset reproduces
    /// the manufacturer's published table within ~5 %:
    ///
    /// * `at4125-540kv`: T-Motor AT4125 KV540 with an APC 15×8 on 6S. K_e from Kv; R_a
    ///   (including ESC and wiring) from the voltage drop at full throttle in T-Motor's table
    ///   (8879 r/min, 1.344 N·m at 22.34 V); 14 poles.
    /// * `u8-kv100`: T-Motor U8 KV100 with a 21×10 on 12S; 40 poles. Its dynamometer grid in
    ///   `shared/data/u8-kv100-dyno` gives K_t ≈ 0.08 N·m/A (the √3/2 convention); here
    ///   K_t = K_e as the paper's model requires.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "at4125-540kv" => {
                let k = kv_to_ke(540.0);
                Some(Self {
                    r_a: 0.075,
                    l_a: 30e-6,
                    k_e: k,
                    k_t: k,
                    j: 7.0e-4,
                    b: 1.0e-5,
                    t_f: 0.015,
                    pole_pairs: 7,
                })
            }
            "u8-kv100" => {
                let k = kv_to_ke(100.0);
                Some(Self {
                    r_a: 0.19,
                    l_a: 150e-6,
                    k_e: k,
                    k_t: k,
                    j: 3.0e-3,
                    b: 2.0e-5,
                    t_f: 0.04,
                    pole_pairs: 20,
                })
            }
            _ => None,
        }
    }

    /// Electrical time constant L_a/R_a, s.
    pub fn electrical_time_constant(&self) -> f64 {
        self.l_a / self.r_a
    }

    /// Mechanical time constant J R_a / (K_e K_t), s (no load).
    pub fn mechanical_time_constant(&self) -> f64 {
        self.j * self.r_a / (self.k_e * self.k_t)
    }

    /// Velocity constant Kv, r/min per volt, in the convention of [`kv_to_ke`].
    pub fn kv(&self) -> f64 {
        crate::units::ke_to_kv(self.k_e)
    }

    /// Coulomb friction torque at speed `omega`, smoothed near zero.
    pub fn friction(&self, omega: f64) -> f64 {
        self.t_f * (omega / FRICTION_SMOOTHING_RAD_S).tanh()
    }

    /// Time derivatives `(dI/dt, dω/dt)` for armature voltage `u_a` and external load torque
    /// `load` (N·m, opposing positive rotation).
    pub fn derivative(&self, s: MotorState, u_a: f64, load: f64) -> (f64, f64) {
        let di = (u_a - self.r_a * s.current - self.k_e * s.omega) / self.l_a;
        let dw = (self.k_t * s.current - self.b * s.omega - self.friction(s.omega) - load) / self.j;
        (di, dw)
    }

    /// Steady-state speed (rad/s) under armature voltage `u_a` with a quadratic load
    /// `k_q ω²` (a propeller), and the current it draws. Returns `(ω, I)`; ω ≥ 0.
    pub fn steady_state(&self, u_a: f64, k_q: f64) -> (f64, f64) {
        // K_t I = k_q ω² + B ω + T_f and U = R I + K_e ω  →  a ω² + b ω + c = 0
        let a = self.r_a * k_q / self.k_t;
        let b = self.r_a * self.b / self.k_t + self.k_e;
        let c = self.r_a * self.t_f / self.k_t - u_a;
        if c >= 0.0 {
            return (0.0, (u_a / self.r_a).max(0.0));
        }
        let omega = if a > 0.0 {
            (-b + (b * b - 4.0 * a * c).sqrt()) / (2.0 * a)
        } else {
            -c / b
        };
        let current = (u_a - self.k_e * omega) / self.r_a;
        (omega, current)
    }
}

/// A motor discretised at a fixed step `dt`: the exact zero-order-hold transition of its
/// linear part, computed once.
#[derive(Debug, Clone)]
pub struct DiscreteMotor {
    params: MotorParams,
    dt: f64,
    phi: Matrix2<f64>,
    gamma_u: Vector2<f64>,
    gamma_load: Vector2<f64>,
}

impl DiscreteMotor {
    /// Discretises `params` at step `dt` (s).
    pub fn new(params: MotorParams, dt: f64) -> Self {
        let p = &params;
        let mut m = Matrix4::zeros();
        m[(0, 0)] = -p.r_a / p.l_a;
        m[(0, 1)] = -p.k_e / p.l_a;
        m[(1, 0)] = p.k_t / p.j;
        m[(1, 1)] = -p.b / p.j;
        m[(0, 2)] = 1.0 / p.l_a; // voltage input
        m[(1, 3)] = -1.0 / p.j; // load torque input
        let e = expm4(m * dt);
        Self {
            phi: e.fixed_view::<2, 2>(0, 0).into_owned(),
            gamma_u: e.fixed_view::<2, 1>(0, 2).into_owned(),
            gamma_load: e.fixed_view::<2, 1>(0, 3).into_owned(),
            params,
            dt,
        }
    }

    /// The motor's constants.
    pub fn params(&self) -> &MotorParams {
        &self.params
    }

    /// The step, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Advances `state` by one step under armature voltage `u_a` (held over the step) and
    /// the external load torque `load(ω)` (e.g. the propeller's drag torque).
    pub fn step(&self, state: &mut MotorState, u_a: f64, load: impl Fn(f64) -> f64) {
        let x = Vector2::new(state.current, state.omega);
        let t_f = self.params.t_f;
        // The same value as `MotorParams::friction`, without calling tanh where it is ±1.
        let torque = |w: f64| load(w) + t_f * saturated_tanh(w / FRICTION_SMOOTHING_RAD_S);
        let free = self.phi * x + self.gamma_u * u_a;
        // Only the predicted speed is needed for the mid-step load.
        let predicted_omega = free[1] + self.gamma_load[1] * torque(x[1]);
        let mid = 0.5 * (x[1] + predicted_omega);
        let load_mid = torque(mid);
        state.current = free[0] + self.gamma_load[0] * load_mid;
        state.omega = free[1] + self.gamma_load[1] * load_mid;
    }
}

/// `tanh(x)`, returning ±1 without evaluating it for |x| ≥ 22, where the libm result is
/// already exactly ±1 (1 − tanh x < 2⁻⁶³ there, far below half an ulp of 1): the motor
/// spends nearly all its time at hundreds of rad/s, far beyond the smoothing speed.
#[inline]
fn saturated_tanh(x: f64) -> f64 {
    if x.abs() >= 22.0 {
        1f64.copysign(x)
    } else {
        x.tanh()
    }
}

/// Matrix exponential of a 4×4 matrix by scaling and squaring with a Taylor series; exact to
/// rounding for the well-conditioned blocks used here.
fn expm4(m: Matrix4<f64>) -> Matrix4<f64> {
    let norm = m.abs().row_sum().max();
    let squarings = if norm > 0.5 {
        (norm / 0.5).log2().ceil() as i32
    } else {
        0
    };
    let a = m / 2f64.powi(squarings);
    let mut term = Matrix4::identity();
    let mut sum = Matrix4::identity();
    for k in 1..=20 {
        term = term * a / k as f64;
        sum += term;
    }
    for _ in 0..squarings {
        sum = sum * sum;
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::units::rad_s_to_rpm;

    /// The stiff reference motor of `reference-values.md`.
    fn reference_motor() -> MotorParams {
        let k = 0.01 * 30.0 / std::f64::consts::PI;
        MotorParams {
            r_a: 0.05,
            l_a: 50e-6,
            k_e: k,
            k_t: k,
            j: 0.05,
            b: 0.0,
            t_f: 0.0,
            pole_pairs: 7,
        }
    }

    fn run(dt: f64, t_end: f64) -> MotorState {
        let m = DiscreteMotor::new(reference_motor(), dt);
        let mut s = MotorState::default();
        let steps = (t_end / dt).round() as usize;
        for _ in 0..steps {
            m.step(&mut s, 35.0, |w| 1e-4 * w * w.abs());
        }
        s
    }

    #[test]
    fn stiff_reference_after_half_a_second() {
        // Implicit Radau, rtol 1e-11: n = 2696.676283 r/min, I = 160.948563 A.
        let s = run(1e-4, 0.5);
        let n = rad_s_to_rpm(s.omega);
        assert!((n - 2696.676283).abs() / 2696.676283 < 1e-6, "n = {n}");
        assert!(
            (s.current - 160.948563).abs() / 160.948563 < 1e-5,
            "I = {}",
            s.current
        );
        let s = run(1e-3, 0.5);
        let n = rad_s_to_rpm(s.omega);
        assert!((n - 2696.676283).abs() / 2696.676283 < 1e-4, "n = {n}");
    }

    #[test]
    fn halving_the_step_does_not_change_the_answer() {
        let a = run(2e-3, 0.5);
        let b = run(1e-3, 0.5);
        assert!((a.omega - b.omega).abs() / b.omega < 2e-4);
        // Stable far beyond the electrical time constant, where RK4 diverges.
        let c = run(10e-3, 0.5);
        assert!((c.omega - b.omega).abs() / b.omega < 2e-3, "{c:?} {b:?}");
    }

    #[test]
    fn settles_at_the_steady_state() {
        let p = MotorParams::preset("at4125-540kv").expect("preset");
        let k_q = crate::propeller::Propeller::preset("15x8")
            .expect("preset")
            .k_q;
        let m = DiscreteMotor::new(p.clone(), 1e-3);
        let mut s = MotorState::default();
        for _ in 0..5000 {
            m.step(&mut s, 22.2, |w| k_q * w * w.abs());
        }
        let (w, i) = p.steady_state(22.2, k_q);
        assert!((s.omega - w).abs() / w < 1e-3, "{} vs {w}", s.omega);
        assert!((s.current - i).abs() / i < 1e-2, "{} vs {i}", s.current);
        // Within 5 % of T-Motor's full-throttle 8879 r/min.
        let n = rad_s_to_rpm(w);
        assert!((n - 8879.0).abs() / 8879.0 < 0.05, "{n}");
    }

    #[test]
    fn the_friction_shortcut_is_exactly_tanh() {
        let mut x = 1e-3;
        while x < 1e6 {
            for v in [x, -x, 22.0 + x, -22.0 - x] {
                assert_eq!(saturated_tanh(v).to_bits(), v.tanh().to_bits(), "{v}");
            }
            x *= 1.01;
        }
        assert_eq!(saturated_tanh(f64::INFINITY), 1.0);
        assert!(saturated_tanh(f64::NAN).is_nan());
    }

    #[test]
    fn time_constants() {
        let p = reference_motor();
        assert!((p.electrical_time_constant() - 1e-3).abs() < 1e-12);
        assert!(p.mechanical_time_constant() > 0.1);
    }
}
