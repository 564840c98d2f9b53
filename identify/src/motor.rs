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

/// The exact zero-order-hold transition of a motor's linear part over one step: the state
/// map `Φ = e^{A dt}` and the responses to the voltage and to the load torque held over it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Zoh {
    phi: Matrix2<f64>,
    gamma_u: Vector2<f64>,
    gamma_load: Vector2<f64>,
}

impl Zoh {
    /// The transition of `p` over `dt` (s).
    fn of(p: &MotorParams, dt: f64) -> Self {
        Transition::of(p, dt).zoh()
    }

    /// Advances `state` under armature voltage `u_a` held over the step and the external
    /// load `load(ω)` plus the Coulomb friction `t_f`, taken at the predicted mid-step speed.
    #[inline]
    fn advance(&self, t_f: f64, state: &mut MotorState, u_a: f64, load: impl Fn(f64) -> f64) {
        let x = Vector2::new(state.current, state.omega);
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

/// A [`Zoh`] with `Φ − I` in place of `Φ`, the form transitions are composed in: over a
/// microsecond `Φ` is the identity to within 10⁻³ and a small constant's part of it (B's, say)
/// lies below the rounding of 1, where `Φ − I` keeps its digits.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Transition {
    phi_minus_i: Matrix2<f64>,
    gamma_u: Vector2<f64>,
    gamma_load: Vector2<f64>,
}

impl Transition {
    /// No time at all.
    const NONE: Self = Self {
        phi_minus_i: Matrix2::new(0.0, 0.0, 0.0, 0.0),
        gamma_u: Vector2::new(0.0, 0.0),
        gamma_load: Vector2::new(0.0, 0.0),
    };

    /// The transition of `p` over `dt` (s).
    fn of(p: &MotorParams, dt: f64) -> Self {
        let mut m = Matrix4::zeros();
        m[(0, 0)] = -p.r_a / p.l_a;
        m[(0, 1)] = -p.k_e / p.l_a;
        m[(1, 0)] = p.k_t / p.j;
        m[(1, 1)] = -p.b / p.j;
        m[(0, 2)] = 1.0 / p.l_a; // voltage input
        m[(1, 3)] = -1.0 / p.j; // load torque input
        let e = expm1_4(m * dt);
        Self {
            phi_minus_i: e.fixed_view::<2, 2>(0, 0).into_owned(),
            gamma_u: e.fixed_view::<2, 1>(0, 2).into_owned(),
            gamma_load: e.fixed_view::<2, 1>(0, 3).into_owned(),
        }
    }

    /// `self`, then `next`, with the same inputs held over both: exactly the transition over
    /// the sum of the two steps (`e^{A a} e^{A b} = e^{A (a + b)}`).
    fn then(&self, next: &Self) -> Self {
        let (a, b) = (self, next);
        Self {
            phi_minus_i: a.phi_minus_i + b.phi_minus_i + b.phi_minus_i * a.phi_minus_i,
            gamma_u: a.gamma_u + b.gamma_u + b.phi_minus_i * a.gamma_u,
            gamma_load: a.gamma_load + b.gamma_load + b.phi_minus_i * a.gamma_load,
        }
    }

    fn zoh(&self) -> Zoh {
        Zoh {
            phi: Matrix2::identity() + self.phi_minus_i,
            gamma_u: self.gamma_u,
            gamma_load: self.gamma_load,
        }
    }
}

/// A motor discretised at a fixed step `dt`: the exact zero-order-hold transition of its
/// linear part, computed once. For a time base of unequal steps, see [`TimeBaseMotor`].
#[derive(Debug, Clone)]
pub struct DiscreteMotor {
    params: MotorParams,
    dt: f64,
    zoh: Zoh,
}

impl DiscreteMotor {
    /// Discretises `params` at step `dt` (s).
    pub fn new(params: MotorParams, dt: f64) -> Self {
        Self {
            zoh: Zoh::of(&params, dt),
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
        self.zoh.advance(self.params.t_f, state, u_a, load);
    }
}

/// Resolution of a [`TimeBase`], s: the `Time (s)` column of a run's `raw.csv` is written
/// to the microsecond.
pub const TIME_QUANTUM_S: f64 = 1e-6;

/// The sample instants of one or more series, which need not be equally spaced (a host
/// whose readings jitter, readings that never came), in whole [`TIME_QUANTUM_S`]: the
/// distinct intervals, and which of them each interval is. Built once for a set of series
/// (a run's duty steps share most of their intervals), it lets [`TimeBaseMotor`] discretise
/// each distinct interval once, whatever the motor's constants.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeBase {
    /// The distinct intervals, quanta, ascending.
    distinct: Vec<u64>,
    /// For each interval of each series, one after the other, its place in `distinct`.
    index: Vec<usize>,
    /// Where each series' intervals start in `index` (and, last, the end).
    starts: Vec<usize>,
}

impl TimeBase {
    /// The time base of the series of instants `series` (s). The instants are rounded to
    /// the quantum (not the intervals, so that the rounding does not add up). `Err((n, k))`:
    /// sample `k` of series `n` is not finite or is not later than sample `k − 1`.
    pub fn new(series: &[&[f64]]) -> Result<Self, (usize, usize)> {
        let mut steps = Vec::with_capacity(series.iter().map(|t| t.len()).sum());
        let mut starts = vec![0];
        for (n, t_s) in series.iter().enumerate() {
            let mut last: Option<(f64, i64)> = None;
            for (k, &t) in t_s.iter().enumerate() {
                let q = (t / TIME_QUANTUM_S).round();
                // Within ±2⁵³ quanta (285 years) every whole number is exact.
                if !q.is_finite() || q.abs() > 9.0e15 || last.is_some_and(|(p, _)| t <= p) {
                    return Err((n, k));
                }
                let q = q as i64;
                if let Some((_, p)) = last {
                    steps.push((q - p) as u64);
                }
                last = Some((t, q));
            }
            starts.push(steps.len());
        }
        let mut distinct = steps.clone();
        distinct.sort_unstable();
        distinct.dedup();
        let index = steps
            .iter()
            .map(|n| distinct.binary_search(n).unwrap_or_default())
            .collect();
        Ok(Self {
            distinct,
            index,
            starts,
        })
    }

    /// Number of intervals of series `n` (one fewer than its samples).
    pub fn intervals(&self, n: usize) -> usize {
        self.starts[n + 1] - self.starts[n]
    }

    /// Interval `k` of series `n` (from sample `k` to `k + 1`), s, as the quantum resolves
    /// it.
    pub fn interval(&self, n: usize, k: usize) -> f64 {
        self.distinct[self.index[self.starts[n] + k]] as f64 * TIME_QUANTUM_S
    }
}

/// A motor discretised on a [`TimeBase`]: the exact zero-order-hold transition of its linear
/// part over each distinct interval. From one matrix exponential over a quantum and its
/// squarings (1, 2, 4, … quanta), each distinct interval is the one before it plus the
/// difference (most often a quantum or two): a couple of 2×2 products per distinct interval.
#[derive(Debug, Clone)]
pub struct TimeBaseMotor<'a> {
    t_f: f64,
    base: &'a TimeBase,
    zoh: Vec<Zoh>,
}

impl<'a> TimeBaseMotor<'a> {
    /// Discretises `params` on every interval of `base`.
    pub fn new(params: &MotorParams, base: &'a TimeBase) -> Self {
        let widest = base.distinct.windows(2).map(|w| w[1] - w[0]);
        let widest = widest
            .chain(base.distinct.first().copied())
            .max()
            .unwrap_or(0);
        let bits = (u64::BITS - widest.leading_zeros()) as usize;
        // powers[b]: the transition over 2^b quanta.
        let mut powers = Vec::with_capacity(bits);
        if bits > 0 {
            powers.push(Transition::of(params, TIME_QUANTUM_S));
        }
        for b in 1..bits {
            let p = powers[b - 1];
            powers.push(p.then(&p));
        }
        let mut zoh = Vec::with_capacity(base.distinct.len());
        let (mut at, mut upto) = (0, Transition::NONE);
        for &n in &base.distinct {
            let gap = n - at;
            upto = powers
                .iter()
                .enumerate()
                .filter(|(b, _)| (gap >> b) & 1 == 1)
                .fold(upto, |z, (_, p)| z.then(p));
            at = n;
            zoh.push(upto.zoh());
        }
        Self {
            t_f: params.t_f,
            base,
            zoh,
        }
    }

    /// Advances `state` over interval `k` of series `n` of the time base (from sample `k` to
    /// `k + 1`) under armature voltage `u_a` held over it and the external load torque
    /// `load(ω)`.
    pub fn step(
        &self,
        n: usize,
        k: usize,
        state: &mut MotorState,
        u_a: f64,
        load: impl Fn(f64) -> f64,
    ) {
        let b = self.base;
        self.zoh[b.index[b.starts[n] + k]].advance(self.t_f, state, u_a, load);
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

/// `e^m − I` of a 4×4 matrix by scaling and squaring a Taylor series, squared in that form
/// (`e^{2a} − I = 2 (e^a − I) + (e^a − I)²`) so that entries far below one keep their
/// digits; exact to rounding for the well-conditioned blocks used here.
fn expm1_4(m: Matrix4<f64>) -> Matrix4<f64> {
    let norm = m.abs().row_sum().max();
    let squarings = if norm > 0.5 {
        (norm / 0.5).log2().ceil() as i32
    } else {
        0
    };
    let a = m / 2f64.powi(squarings);
    let mut term = a;
    let mut sum = a;
    for k in 2..=20 {
        term = term * a / k as f64;
        sum += term;
    }
    for _ in 0..squarings {
        sum = sum * 2.0 + sum * sum;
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

    /// `v` and `s` agree to rounding (10⁻⁹ in speed, 10⁻⁸ in current, relative).
    fn assert_same_state(v: MotorState, s: MotorState) {
        assert!((v.omega - s.omega).abs() < 1e-9 * s.omega, "{v:?} {s:?}");
        assert!(
            (v.current - s.current).abs() < 1e-8 * s.current.abs(),
            "{v:?} {s:?}"
        );
    }

    /// The AT4125 with its 15×8 from rest at 22.2 V over `base`.
    fn spin_up_on(base: &TimeBase) -> MotorState {
        let p = MotorParams::preset("at4125-540kv").expect("preset");
        let m = TimeBaseMotor::new(&p, base);
        let mut s = MotorState::default();
        for k in 0..base.intervals(0) {
            m.step(0, k, &mut s, 22.2, |w| 6e-7 * w * w.abs());
        }
        s
    }

    #[test]
    fn a_time_base_of_equal_steps_is_the_fixed_step() {
        let p = MotorParams::preset("at4125-540kv").expect("preset");
        let t: Vec<f64> = (0..=250).map(|k| k as f64 * 4e-3).collect();
        let base = TimeBase::new(&[&t]).expect("increasing");
        assert!((base.interval(0, 17) - 4e-3).abs() < 1e-15);
        let fixed = DiscreteMotor::new(p, 4e-3);
        let mut s = MotorState::default();
        for _ in 0..250 {
            fixed.step(&mut s, 22.2, |w| 6e-7 * w * w.abs());
        }
        // 4000 quanta composed from 2⁰…2¹¹ against one matrix exponential at 4 ms.
        let v = spin_up_on(&base);
        assert_same_state(v, s);
    }

    #[test]
    fn each_interval_is_discretised_at_its_own_length() {
        let p = MotorParams::preset("at4125-540kv").expect("preset");
        // A 4 ms grid, each instant up to ±1.2 ms off (whole µs), readings 7, 8 and 100
        // missing.
        let mut t: Vec<f64> = (0..300)
            .map(|k| k as f64 * 4e-3 + ((k * 7919) % 2401) as f64 * 1e-6 - 1.2e-3)
            .collect();
        for k in [100, 8, 7] {
            t.remove(k);
        }
        // Behind another series: the two share their intervals.
        let other: Vec<f64> = (0..50).map(|k| 1.0 + k as f64 * 3.999e-3).collect();
        let base = TimeBase::new(&[&other, &t]).expect("increasing");
        let joint = TimeBaseMotor::new(&p, &base);
        let mut s = MotorState::default();
        let mut v = MotorState::default();
        for k in 0..base.intervals(1) {
            joint.step(1, k, &mut v, 22.2, |w| 6e-7 * w * w.abs());
        }
        for w in t.windows(2) {
            DiscreteMotor::new(p.clone(), w[1] - w[0]).step(&mut s, 22.2, |w| 6e-7 * w * w.abs());
        }
        assert_same_state(v, s);
    }

    #[test]
    fn a_small_constant_keeps_its_effect_on_a_time_base() {
        // B of the U8 at 1 ppm of a typical value moves the speed by ~10⁻¹³ relative per
        // 1 µs quantum, below the rounding of 1: the fit's finite differences still see it.
        let mut p = MotorParams::preset("u8-kv100").expect("preset");
        p.b = 2e-7;
        let t: Vec<f64> = (0..=1000).map(|k| k as f64 * 1e-4).collect();
        let base = TimeBase::new(&[&t]).expect("increasing");
        let speed = |b: f64, on_base: bool| {
            let q = MotorParams { b, ..p.clone() };
            let (tb, fixed) = (TimeBaseMotor::new(&q, &base), DiscreteMotor::new(q, 1e-4));
            let mut s = MotorState::default();
            for k in 0..1000 {
                if on_base {
                    tb.step(0, k, &mut s, 44.4, |w| 8e-6 * w * w.abs());
                } else {
                    fixed.step(&mut s, 44.4, |w| 8e-6 * w * w.abs());
                }
            }
            s.omega
        };
        let db = 1e-6 * p.b;
        let on_base = speed(p.b + db, true) - speed(p.b, true);
        let fixed = speed(p.b + db, false) - speed(p.b, false);
        assert!(
            fixed < 0.0 && (on_base / fixed - 1.0).abs() < 0.01,
            "{on_base} vs {fixed}"
        );
    }

    #[test]
    fn a_time_base_must_increase() {
        let ok = [0.0, 1e-3];
        assert_eq!(TimeBase::new(&[&ok, &[0.0, 1e-3, 1e-3]]), Err((1, 2)));
        assert_eq!(TimeBase::new(&[&[0.0, 2e-3, 1e-3]]), Err((0, 2)));
        assert_eq!(TimeBase::new(&[&[f64::NAN, 1.0]]), Err((0, 0)));
        assert_eq!(TimeBase::new(&[&[0.0, f64::INFINITY]]), Err((0, 1)));
        assert_eq!(TimeBase::new(&[&[1.0]]).map(|b| b.intervals(0)), Ok(0));
        // Closer than the quantum: a step of no time.
        let base = TimeBase::new(&[&[0.0, 0.2e-6, 1e-3]]).expect("increasing");
        assert_eq!(base.interval(0, 0), 0.0);
        assert_eq!(
            spin_up_on(&base),
            spin_up_on(&TimeBase::new(&[&ok]).expect("ok"))
        );
    }

    #[test]
    fn time_constants() {
        let p = reference_motor();
        assert!((p.electrical_time_constant() - 1e-3).abs() < 1e-12);
        assert!(p.mechanical_time_constant() > 0.1);
    }
}
