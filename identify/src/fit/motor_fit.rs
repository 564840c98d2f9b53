//! Motor constants, identified only where the data support them.
//!
//! Steady state (paper eqs. 16 and 18 with d/dt = 0):
//!
//! * `U = R_a I + K_e ω` needs the **motor-side** voltage (duty × V_in) and motor current.
//! * `Q = K_t (I − I₀)` needs shaft torque and the **motor** current; `I₀` is the no-load
//!   current (friction and iron losses in current units).
//!
//! Battery (DC) current is not motor current: an ESC at duty `d` draws `I_bat ≈ d·I_motor`
//! plus its own losses. Fitting on it gives a meaningless slope and typically a negative
//! no-load current, so those parameters are refused with the reason
//! ([`NotIdentifiable`]).
//!
//! Dynamics: from duty-step time series (U_a, I, ω sampled well within the mechanical time
//! constant: 250 Hz on a thrustlab sweep) the parameters
//! `R_a, K_e (= K_t), J, B, T_f, k_Q` are fitted by Levenberg–Marquardt on the output error
//! of [`DiscreteMotor`] simulations, started from a linear least-squares guess. `L_a` is
//! fitted only when there are at least [`SAMPLES_PER_TAU_E`] samples per electrical time
//! constant. Speed-only steps (a sweep's raw samples, no motor current at the sample
//! rate) give `J, B, T_f, k_Q` by [`fit_mechanical`], with `R_a, K_e` from the steady state.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::linalg::{correlation, least_squares};
use super::{Estimate, FitError};
use crate::dataset::{Dataset, Format, TimeSeries};
use crate::motor::{MotorParams, MotorState, TimeBase, TimeBaseMotor};
use crate::units::{ke_to_kv, rpm_to_rad_s};

/// Samples per electrical time constant needed to identify `L_a`.
pub const SAMPLES_PER_TAU_E: f64 = 5.0;

/// A parameter the data cannot determine, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct NotIdentifiable {
    /// Parameter name (`r_a`, `i_0`, `l_a`, …).
    pub parameter: String,
    /// Its symbol as the paper writes it (`R_a`, `I₀`, `L_a`; see [`symbol`]).
    #[serde(default)]
    pub symbol: String,
    /// Why, in plain words, with what would make it identifiable.
    pub reason: String,
}

/// Which rows the torque-constant fit may use.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MotorFitOptions {
    /// Use only points at or below this speed, rad/s, for `Q = K_t (I − I₀)`.
    pub torque_fit_max_speed_rad_s: Option<f64>,
    /// Use only points at or below this motor current, A.
    pub torque_fit_max_current_a: Option<f64>,
}

impl MotorFitOptions {
    /// Defaults for `ds`: for a dynamometer grid, the low-speed (≤ 100 r/min), linear
    /// (≤ 20 A) corner, because the dyno's drive runs out of voltage at speed and the
    /// magnetic circuit saturates at high current, both of which bend the torque line.
    pub fn for_dataset(ds: &Dataset) -> Self {
        if ds.meta.format == Format::DynoGrid {
            Self {
                torque_fit_max_speed_rad_s: Some(rpm_to_rad_s(100.0)),
                torque_fit_max_current_a: Some(20.0),
            }
        } else {
            Self::default()
        }
    }
}

/// The result of the dynamic (duty-step) fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct DynamicFit {
    /// Names of the fitted parameters, in the order of `estimates` and `correlation`.
    pub parameters: Vec<String>,
    /// Estimates, SI (Ω, V·s/rad, kg·m², N·m·s/rad, N·m, N·m/(rad/s)², H).
    pub estimates: Vec<Estimate>,
    /// Correlation matrix of the estimates.
    pub correlation: Vec<Vec<f64>>,
    /// Mechanical time constant `J R_a/(K_e K_t)`, s.
    pub mechanical_time_constant_s: f64,
    /// Typical (median) sample period of the data, s (the fit simulates every interval
    /// with its own length).
    pub sample_period_s: f64,
    /// RMS speed residual, rad/s.
    pub rmse_speed_rad_s: f64,
    /// RMS current residual, A.
    pub rmse_current_a: f64,
    /// Levenberg–Marquardt iterations.
    pub iterations: usize,
}

impl DynamicFit {
    /// The estimate named `name`.
    pub fn get(&self, name: &str) -> Option<Estimate> {
        self.parameters
            .iter()
            .position(|p| p == name)
            .map(|i| self.estimates[i])
    }
}

/// Identified motor constants.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, utoipa::ToSchema)]
pub struct MotorFit {
    /// Armature resistance, Ω (steady state).
    pub r_a: Option<Estimate>,
    /// Back-EMF constant, V·s/rad (steady state).
    pub k_e: Option<Estimate>,
    /// Torque constant, N·m/A.
    pub k_t: Option<Estimate>,
    /// No-load current, A.
    pub i_0: Option<Estimate>,
    /// Kv, r/min per volt, from `K_e` with `K_e = 60/(2π Kv)`.
    pub kv_rpm_per_v: Option<Estimate>,
    /// Kv implied by `K_t` with the FOC convention `K_t = (√3/2)·60/(2π Kv)`.
    pub kv_from_k_t_foc_rpm_per_v: Option<f64>,
    /// The Kv / current convention in words.
    pub convention: String,
    /// Dynamic fit from step tests.
    pub dynamic: Option<DynamicFit>,
    /// Parameters the data cannot support, with reasons.
    pub not_identifiable: Vec<NotIdentifiable>,
    /// Remarks (selection of rows, …).
    pub notes: Vec<String>,
}

impl MotorFit {
    /// The identified constants as [`MotorParams`], when R_a, K_e and J are all known.
    pub fn to_params(&self, pole_pairs: u32) -> Option<MotorParams> {
        let d = self.dynamic.as_ref()?;
        // A speed-only step fit holds R_a and K_e fixed at the steady-state fit's values.
        let r_a = d.get("r_a").or(self.r_a)?.value;
        let k_e = d.get("k_e").or(self.k_e)?.value;
        Some(MotorParams {
            r_a,
            l_a: d
                .get("l_a")
                .map_or(0.1 * d.sample_period_s * r_a, |e| e.value),
            k_e,
            k_t: k_e,
            j: d.get("j")?.value,
            b: d.get("b").map_or(0.0, |e| e.value),
            t_f: d.get("t_f").map_or(0.0, |e| e.value),
            pole_pairs,
        })
    }
}

/// The symbol of parameter `name` (`r_a`, `k_e`, …) as people write it (`R_a`, `K_e`, …).
pub fn symbol(name: &str) -> &str {
    match name {
        "k_t" => "K_t",
        "k_e" => "K_e",
        "r_a" => "R_a",
        "i_0" => "I₀",
        "j" => "J",
        "b" => "B",
        "t_f" => "T_f",
        "l_a" => "L_a",
        "k_q" => "k_Q",
        other => other,
    }
}

fn refuse(parameter: &str, reason: &str) -> NotIdentifiable {
    NotIdentifiable {
        parameter: parameter.to_owned(),
        symbol: symbol(parameter).to_owned(),
        reason: reason.to_owned(),
    }
}

/// Identifies what the data of `ds` support.
pub fn fit_motor(ds: &Dataset, opts: &MotorFitOptions) -> MotorFit {
    let mut out = MotorFit {
        convention: "K_e = 60/(2π Kv) (back-EMF in the voltage Kv is quoted in); for a FOC motor with Kv quoted line-to-line and torque per phase-current amplitude, K_t = (√3/2)·60/(2π Kv)".to_owned(),
        ..Default::default()
    };
    // U = R_a I + K_e ω
    let elec: Vec<(f64, f64, f64)> = ds
        .points
        .iter()
        .filter_map(|p| Some((p.motor_voltage_v?, p.motor_current_a?, p.speed_rad_s)))
        .collect();
    let has_battery_current = ds.points.iter().any(|p| p.battery_current_a.is_some());
    if elec.len() >= 3 {
        let u: Vec<f64> = elec.iter().map(|e| e.0).collect();
        let i: Vec<f64> = elec.iter().map(|e| e.1).collect();
        let w: Vec<f64> = elec.iter().map(|e| e.2).collect();
        match least_squares("U = R_a I + K_e ω", &[&i, &w], &u) {
            Ok(f) => {
                let dof = f.dof as f64;
                out.r_a = Some(Estimate::new(f.coef[0], f.std_err(0), dof));
                let ke = Estimate::new(f.coef[1], f.std_err(1), dof);
                let kv = ke_to_kv(ke.value);
                // Delta method: dKv/dK_e = −Kv/K_e.
                out.kv_rpm_per_v = Some(Estimate::new(kv, kv / ke.value * ke.std_err, dof));
                out.k_e = Some(ke);
                out.notes.push(format!(
                    "R_a and K_e from {} steady-state points (U = R_a I + K_e ω); correlation {:.2}",
                    elec.len(),
                    f.correlation()[0][1]
                ));
            }
            Err(e) => {
                out.not_identifiable.push(refuse("r_a", &e.to_string()));
                out.not_identifiable.push(refuse("k_e", &e.to_string()));
            }
        }
    } else {
        let why = if has_battery_current {
            "no motor-side voltage and current: the data log the battery (DC) voltage and current and a throttle setting, and U = R_a I + K_e ω needs the armature voltage (duty × V_in) with the motor current; log VESC telemetry (duty, v_in, motor current)"
        } else {
            "no motor-side voltage and current in the data: U = R_a I + K_e ω needs the armature voltage (duty × V_in) with the motor current; log VESC telemetry (duty, v_in, motor current)"
        };
        out.not_identifiable.push(refuse("r_a", why));
        out.not_identifiable.push(refuse("k_e", why));
    }
    // Q = K_t (I − I₀)
    let max_w = opts.torque_fit_max_speed_rad_s.unwrap_or(f64::INFINITY);
    let max_i = opts.torque_fit_max_current_a.unwrap_or(f64::INFINITY);
    let mech: Vec<(f64, f64)> = ds
        .points
        .iter()
        .filter(|p| p.speed_rad_s <= max_w)
        .filter_map(|p| Some((p.torque_nm?, p.motor_current_a?)))
        .filter(|(_, i)| *i <= max_i && *i > 0.0)
        .collect();
    if mech.len() >= 3 {
        let q: Vec<f64> = mech.iter().map(|m| m.0).collect();
        let i: Vec<f64> = mech.iter().map(|m| m.1).collect();
        let ones = vec![1.0; q.len()];
        match least_squares("Q = K_t I − K_t I₀", &[&i, &ones], &q) {
            Ok(f) => {
                let dof = f.dof as f64;
                let (a, c) = (f.coef[0], f.coef[1]);
                let (vaa, vcc, vac) = (f.cov[0][0], f.cov[1][1], f.cov[0][1]);
                let i0 = -c / a;
                // Delta method for I₀ = −c/a: ∇ = (c/a², −1/a).
                let g = [c / (a * a), -1.0 / a];
                let var = g[0] * g[0] * vaa + g[1] * g[1] * vcc + 2.0 * g[0] * g[1] * vac;
                let kt = Estimate::new(a, f.std_err(0), dof);
                out.kv_from_k_t_foc_rpm_per_v = Some(ke_to_kv(a) * 3f64.sqrt() / 2.0);
                out.k_t = Some(kt);
                out.i_0 = Some(Estimate::new(i0, var.sqrt(), dof));
                let mut sel = String::new();
                if let Some(w) = opts.torque_fit_max_speed_rad_s {
                    sel.push_str(&format!(
                        ", speed ≤ {:.0} r/min",
                        crate::units::rad_s_to_rpm(w)
                    ));
                }
                if let Some(i) = opts.torque_fit_max_current_a {
                    sel.push_str(&format!(", current ≤ {i:.0} A"));
                }
                out.notes.push(format!(
                    "K_t and I₀ from {} points (Q = K_t (I − I₀){sel})",
                    mech.len()
                ));
                if ds.meta.format == Format::DynoGrid {
                    out.notes.push("dynamometer grid: only the low-speed, low-current corner is used; at speed the drive runs out of voltage and the torque per amp falls, at high current the iron saturates".to_owned());
                }
            }
            Err(e) => {
                out.not_identifiable.push(refuse("k_t", &e.to_string()));
                out.not_identifiable.push(refuse("i_0", &e.to_string()));
            }
        }
    } else if has_battery_current && ds.points.iter().any(|p| p.torque_nm.is_some()) {
        // Show why the naive fit is nonsense rather than printing it as a result.
        let naive: Vec<(f64, f64)> = ds
            .points
            .iter()
            .filter_map(|p| Some((p.torque_nm?, p.battery_current_a?)))
            .collect();
        let q: Vec<f64> = naive.iter().map(|m| m.0).collect();
        let i: Vec<f64> = naive.iter().map(|m| m.1).collect();
        let ones = vec![1.0; q.len()];
        let extra = match least_squares("naive", &[&i, &ones], &q) {
            Ok(f) => format!(
                " (a naive fit on the battery current gives I₀ = {:.2} A, which is physically meaningless)",
                -f.coef[1] / f.coef[0]
            ),
            Err(_) => String::new(),
        };
        let why = format!(
            "only battery (DC) current is logged: the motor current differs from it by the duty cycle and the ESC losses (I_bat ≈ duty · I_motor), so Q = K_t (I − I₀) cannot be fitted{extra}; log the motor current (VESC telemetry)"
        );
        out.not_identifiable.push(refuse("k_t", &why));
        out.not_identifiable.push(refuse("i_0", &why));
    } else {
        let why = "needs shaft torque together with the motor current at ≥ 3 points";
        out.not_identifiable.push(refuse("k_t", why));
        out.not_identifiable.push(refuse("i_0", why));
    }
    // Dynamics.
    if ds.steps.is_empty() {
        for p in ["j", "b", "t_f", "l_a"] {
            out.not_identifiable.push(refuse(
                p,
                "no duty-step time series: J, B, T_f and L_a need the transient response to duty steps (an identification sweep: `thrustlab sweep --unslewed`, or “duty steps, no slew limit” on the Sweep page)",
            ));
        }
    } else if ds.steps.iter().any(|s| s.current_a.is_empty()) {
        // Speed-only transients (a sweep's raw samples): the electrical part comes from
        // the steady state.
        let fixed = out.r_a.zip(out.k_e);
        let result = match fixed {
            Some((r, k)) => fit_mechanical(&ds.steps, r, k).map_err(|e| e.to_string()),
            None => Err("the duty steps carry speed only, so R_a and K_e must come from the steady-state fit (motor-side voltage and current per step), which the data do not support".to_owned()),
        };
        match result {
            Ok(d) => {
                out.notes.push(format!(
                    "J, B, T_f, k_Q from {} speed-only duty steps (output error on ω; R_a, K_e fixed at the steady-state values, their uncertainty propagated; τ_m = J R_a/K_e² = {:.1} ms)",
                    ds.steps.len(),
                    d.mechanical_time_constant_s * 1e3
                ));
                out.dynamic = Some(d);
                out.not_identifiable.push(refuse(
                    "l_a",
                    "the duty steps carry no motor current at the sample rate (the rig board logs the battery current, the ESC's motor current is a 50 Hz sample-and-hold); L_a needs the current transient sampled ≥ 5 times per L_a/R_a",
                ));
            }
            Err(e) => {
                for p in ["j", "b", "t_f", "l_a"] {
                    out.not_identifiable
                        .push(refuse(p, &format!("the speed-only step fit failed: {e}")));
                }
            }
        }
    } else {
        match fit_dynamics(&ds.steps) {
            Ok((d, l_a_refusal)) => {
                // Without steady-state telemetry, R_a and K_e come from the transients.
                if let (None, Some(r), Some(k)) = (out.r_a, d.get("r_a"), d.get("k_e")) {
                    out.r_a = Some(r);
                    out.k_e = Some(k);
                    let kv = ke_to_kv(k.value);
                    // Same t multiplier as K_e's interval, delta-method standard error.
                    let t = (k.ci95[1] - k.value) / k.std_err;
                    let se = kv / k.value * k.std_err;
                    out.kv_rpm_per_v = Some(Estimate {
                        value: kv,
                        std_err: se,
                        ci95: [kv - t * se, kv + t * se],
                    });
                    out.not_identifiable
                        .retain(|n| n.parameter != "r_a" && n.parameter != "k_e");
                    out.notes.push(
                        "R_a and K_e from the duty-step fit (K_t = K_e assumed, paper eq. 19)"
                            .to_owned(),
                    );
                }
                out.dynamic = Some(d);
                out.not_identifiable.extend(l_a_refusal);
            }
            Err(e) => {
                for p in ["j", "b", "t_f", "l_a"] {
                    out.not_identifiable
                        .push(refuse(p, &format!("the step-test fit failed: {e}")));
                }
            }
        }
    }
    out
}

/// How an internal LM coordinate maps to a physical parameter.
#[derive(Debug, Clone, Copy)]
enum Map {
    /// p = exp(x): positive parameters.
    Log,
    /// p = x · scale.
    Linear(f64),
}

impl Map {
    fn to_param(self, x: f64) -> f64 {
        match self {
            Map::Log => x.exp(),
            Map::Linear(s) => x * s,
        }
    }
    fn param_to_x(self, p: f64) -> f64 {
        match self {
            Map::Log => p.max(1e-300).ln(),
            Map::Linear(s) => p / s,
        }
    }
    fn derivative(self, x: f64) -> f64 {
        match self {
            Map::Log => x.exp(),
            Map::Linear(s) => s,
        }
    }
}

/// Physical parameter vector: `[r_a, k_e, j, b, t_f, k_q, l_a]`.
type Phys = [f64; 7];
const NAMES: [&str; 7] = ["r_a", "k_e", "j", "b", "t_f", "k_q", "l_a"];
/// Typical magnitudes of the parameters (scales for the LM coordinates of B, T_f, k_q).
const TYPICAL: Phys = [0.1, 0.02, 1e-3, 1e-5, 1e-2, 1e-6, 1e-4];

/// The joint time base of `steps` (their samples need not be equally spaced).
fn time_base(steps: &[TimeSeries]) -> Result<TimeBase, FitError> {
    let t: Vec<&[f64]> = steps.iter().map(|s| s.t_s.as_slice()).collect();
    TimeBase::new(&t).map_err(|(n, index)| FitError::NotIncreasing {
        what: format!("duty step {}", n + 1),
        index,
    })
}

/// The sample period the steps resolve: the longest of their typical (median) intervals.
fn typical_period(steps: &[TimeSeries]) -> f64 {
    steps
        .iter()
        .map(TimeSeries::sample_period)
        .fold(0.0, f64::max)
}

/// The responses `(ω, I)` of the motor `p` to the voltages of each of `steps`, each
/// voltage held over its own interval of `base` (the steps' time base), from each step's
/// first sample.
fn simulate(p: &Phys, steps: &[TimeSeries], base: &TimeBase) -> Vec<(Vec<f64>, Vec<f64>)> {
    let params = MotorParams {
        r_a: p[0],
        l_a: p[6],
        k_e: p[1],
        k_t: p[1],
        j: p[2],
        b: p[3],
        t_f: p[4],
        pole_pairs: 1,
    };
    let k_q = p[5];
    let m = TimeBaseMotor::new(&params, base);
    let one = |(n, s): (usize, &TimeSeries)| {
        let len = s.t_s.len();
        let mut st = MotorState {
            current: s.current_a[0],
            omega: s.speed_rad_s[0],
        };
        let (mut w, mut i) = (Vec::with_capacity(len), Vec::with_capacity(len));
        w.push(st.omega);
        i.push(st.current);
        for k in 0..len - 1 {
            m.step(n, k, &mut st, s.voltage_v[k], |om| k_q * om * om.abs());
            w.push(st.omega);
            i.push(st.current);
        }
        (w, i)
    };
    steps.iter().enumerate().map(one).collect()
}

/// Linear initial guess: `U = R I + K_e ω` over all samples, then
/// `J dω/dt = K_e I − B ω − T_f − k_q ω²` with central differences over the true
/// neighbouring intervals.
fn initial_guess(steps: &[TimeSeries]) -> Result<Phys, FitError> {
    let (mut u, mut i, mut w) = (Vec::new(), Vec::new(), Vec::new());
    for s in steps {
        u.extend_from_slice(&s.voltage_v);
        i.extend_from_slice(&s.current_a);
        w.extend_from_slice(&s.speed_rad_s);
    }
    let e = least_squares("step tests: U = R I + K_e ω", &[&i, &w], &u)?;
    let (r, ke) = (e.coef[0].abs().max(1e-4), e.coef[1].abs().max(1e-4));
    // K_t I = J ω̇ + B ω + T_f sign ω + k_q ω|ω|  →  regress K_e I on those four columns.
    let (mut dw, mut ti, mut om, mut sign, mut om2) = (vec![], vec![], vec![], vec![], vec![]);
    for s in steps {
        for k in 1..s.t_s.len().saturating_sub(1) {
            let wk = s.speed_rad_s[k];
            dw.push((s.speed_rad_s[k + 1] - s.speed_rad_s[k - 1]) / (s.t_s[k + 1] - s.t_s[k - 1]));
            ti.push(ke * s.current_a[k]);
            om.push(wk);
            sign.push(wk.signum());
            om2.push(wk * wk.abs());
        }
    }
    let m = least_squares(
        "step tests: K_t I = J ω̇ + B ω + T_f + k_q ω²",
        &[&dw, &om, &sign, &om2],
        &ti,
    )?;
    let dt = typical_period(steps);
    Ok([
        r,
        ke,
        m.coef[0].abs().max(1e-7),
        m.coef[1].max(0.0),
        m.coef[2].max(0.0),
        m.coef[3].max(0.0),
        0.1 * dt * r,
    ])
}

/// Result of a Levenberg–Marquardt run.
struct Lm {
    x: Vec<f64>,
    jac: DMatrix<f64>,
    rss: f64,
    n: usize,
    iterations: usize,
}

/// Levenberg–Marquardt with Marquardt's diagonal scaling and a forward-difference
/// Jacobian. `f` returns the weighted residual vector.
fn levenberg_marquardt(f: &dyn Fn(&[f64]) -> Vec<f64>, x0: Vec<f64>, max_iter: usize) -> Lm {
    let mut x = x0;
    let mut r = DVector::from_vec(f(&x));
    let mut rss = r.norm_squared();
    let mut lambda = 1e-3;
    let p = x.len();
    let jacobian = |x: &[f64], r: &DVector<f64>| {
        let mut jac = DMatrix::zeros(r.len(), p);
        for j in 0..p {
            let h = 1e-6 * x[j].abs().max(1e-2);
            let mut xp = x.to_vec();
            xp[j] += h;
            let rp = DVector::from_vec(f(&xp));
            jac.set_column(j, &((rp - r) / h));
        }
        jac
    };
    let mut jac = jacobian(&x, &r);
    let mut iterations = 0;
    for it in 0..max_iter {
        iterations = it + 1;
        let jtj = jac.transpose() * &jac;
        let g = jac.transpose() * &r;
        let mut improved = false;
        for _ in 0..20 {
            let mut a = jtj.clone();
            for k in 0..p {
                a[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
            }
            let Some(ch) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let dx = ch.solve(&(-&g));
            let xn: Vec<f64> = x.iter().zip(dx.iter()).map(|(a, b)| a + b).collect();
            let rn = DVector::from_vec(f(&xn));
            let rss_n = rn.norm_squared();
            if rss_n.is_finite() && rss_n < rss {
                let rel = (rss - rss_n) / rss;
                x = xn;
                r = rn;
                rss = rss_n;
                lambda = (lambda / 3.0).max(1e-12);
                improved = true;
                if rel < 1e-12 {
                    jac = jacobian(&x, &r);
                    return Lm {
                        x,
                        jac,
                        rss,
                        n: r.len(),
                        iterations,
                    };
                }
                break;
            }
            lambda *= 4.0;
        }
        jac = jacobian(&x, &r);
        if !improved {
            break;
        }
    }
    Lm {
        n: r.len(),
        x,
        jac,
        rss,
        iterations,
    }
}

/// Fits the motor ODE to duty-step series. Returns the fit and, when `L_a` is not
/// resolved by the sample rate, its refusal.
pub fn fit_dynamics(
    steps: &[TimeSeries],
) -> Result<(DynamicFit, Option<NotIdentifiable>), FitError> {
    let total: usize = steps.iter().map(|s| s.t_s.len()).sum();
    // Every channel must be sampled with the time base (speed-only series go to
    // `fit_mechanical`).
    let complete = |s: &TimeSeries| {
        let n = s.t_s.len();
        s.voltage_v.len() == n && s.current_a.len() == n && s.speed_rad_s.len() == n
    };
    if steps.iter().any(|s| s.t_s.len() < 10 || !complete(s)) || total < 50 {
        return Err(FitError::TooFewPoints {
            what: "duty-step time series with voltage, current and speed at every sample"
                .to_owned(),
            got: total,
            need: 50,
        });
    }
    let time = time_base(steps)?;
    let dt = typical_period(steps);
    let guess = initial_guess(steps)?;
    // Channel scales: the spread of each measured signal (refined to the residual noise
    // after a first pass, so that the covariance is weighted by the actual noise).
    let spread = |get: &dyn Fn(&TimeSeries) -> &Vec<f64>| {
        let v: Vec<f64> = steps.iter().flat_map(|s| get(s).iter().copied()).collect();
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64)
            .sqrt()
            .max(1e-9)
    };
    let mut sw = spread(&|s| &s.speed_rad_s);
    let mut si = spread(&|s| &s.current_a);

    let fit_with = |free: &[usize], fixed: Phys, sw: f64, si: f64| {
        let maps: Vec<Map> = free
            .iter()
            .map(|&k| match k {
                // B, T_f, k_q may be zero: scaled by their guess, else a typical size.
                3..=5 => Map::Linear(if fixed[k].abs() > 0.0 {
                    fixed[k].abs()
                } else {
                    TYPICAL[k]
                }),
                _ => Map::Log,
            })
            .collect();
        let x0: Vec<f64> = free
            .iter()
            .zip(&maps)
            .map(|(&k, m)| m.param_to_x(fixed[k]))
            .collect();
        let to_phys = |x: &[f64]| {
            let mut p = fixed;
            for ((&k, m), xv) in free.iter().zip(&maps).zip(x) {
                p[k] = m.to_param(*xv);
            }
            p
        };
        let f = |x: &[f64]| {
            let p = to_phys(x);
            let mut r = Vec::with_capacity(2 * total);
            for (s, (w, i)) in steps.iter().zip(simulate(&p, steps, &time)) {
                r.extend(w.iter().zip(&s.speed_rad_s).map(|(a, b)| (a - b) / sw));
                r.extend(i.iter().zip(&s.current_a).map(|(a, b)| (a - b) / si));
            }
            r
        };
        let lm = levenberg_marquardt(&f, x0, 100);
        let p = to_phys(&lm.x);
        (lm, p, maps)
    };
    let base: Vec<usize> = vec![0, 1, 2, 3, 4, 5];
    let (_, p1, _) = fit_with(&base, guess, sw, si);
    // Reweight each channel by its residual RMS.
    let rms = |p: &Phys| {
        let (mut ew, mut ei, mut n) = (0.0, 0.0, 0usize);
        for (s, (w, i)) in steps.iter().zip(simulate(p, steps, &time)) {
            ew += w
                .iter()
                .zip(&s.speed_rad_s)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>();
            ei += i
                .iter()
                .zip(&s.current_a)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>();
            n += w.len();
        }
        ((ew / n as f64).sqrt(), (ei / n as f64).sqrt())
    };
    let (rw, ri) = rms(&p1);
    sw = rw.max(1e-9);
    si = ri.max(1e-9);
    // Try L_a as well, starting at one sample period of electrical time constant.
    let mut with_l = p1;
    with_l[6] = dt * p1[0];
    let all: Vec<usize> = vec![0, 1, 2, 3, 4, 5, 6];
    let (_, p_l, _) = fit_with(&all, with_l, sw, si);
    let tau_e = p_l[6] / p_l[0];
    let resolved = tau_e >= SAMPLES_PER_TAU_E * dt;
    let (free, start, refusal) = if resolved {
        (all, p_l, None)
    } else {
        let mut p = p1;
        p[6] = (0.1 * dt * p1[0]).min(p_l[6]);
        let reason = format!(
            "not identifiable: sample period {:.3} ms is longer than the electrical time constant ≈ {:.3} ms (the fit's best value, poorly determined); L_a needs ≥ {SAMPLES_PER_TAU_E:.0} samples per L_a/R_a, i.e. a sample period ≤ {:.3} ms",
            dt * 1e3,
            tau_e * 1e3,
            tau_e / SAMPLES_PER_TAU_E * 1e3
        );
        (base, p, Some(refuse("l_a", &reason)))
    };
    let (lm, p, maps) = fit_with(&free, start, sw, si);
    let dof = lm.n.saturating_sub(free.len()).max(1);
    let s2 = lm.rss / dof as f64;
    let jtj = lm.jac.transpose() * &lm.jac;
    let cov_x = jtj.try_inverse().ok_or(FitError::RankDeficient {
        what: "duty-step fit".to_owned(),
    })? * s2;
    let d: Vec<f64> = free
        .iter()
        .zip(&maps)
        .zip(&lm.x)
        .map(|((_, m), x)| m.derivative(*x))
        .collect();
    let q = free.len();
    let cov: Vec<Vec<f64>> = (0..q)
        .map(|a| (0..q).map(|b| d[a] * d[b] * cov_x[(a, b)]).collect())
        .collect();
    let estimates: Vec<Estimate> = free
        .iter()
        .enumerate()
        .map(|(a, &k)| Estimate::new(p[k], cov[a][a].max(0.0).sqrt(), dof as f64))
        .collect();
    let (rw, ri) = rms(&p);
    Ok((
        DynamicFit {
            parameters: free.iter().map(|&k| NAMES[k].to_owned()).collect(),
            estimates,
            correlation: correlation(&cov),
            mechanical_time_constant_s: p[2] * p[0] / (p[1] * p[1]),
            sample_period_s: dt,
            rmse_speed_rad_s: rw,
            rmse_current_a: ri,
            iterations: lm.iterations,
        },
        refusal,
    ))
}

/// Fits `J, B, T_f, k_Q` to speed-only duty steps (`current_a` empty, e.g. a sweep's raw
/// samples, [`crate::import::run_raw`]) with the electrical part fixed at the steady-state
/// `R_a`, `K_e` (`K_t = K_e`, paper eq. 19) and `L_a` negligible (the current settles within
/// a sample). Output error on ω only, Levenberg–Marquardt from a linear guess on the
/// quasi-static current `(U − K_e ω)/R_a`. The standard errors add, in quadrature, the
/// effect of the uncertainty of `R_a` and `K_e` (by refitting at ±1 σ of each), since `J`
/// scales with `R_a/K_e²` through the mechanical time constant.
pub fn fit_mechanical(
    steps: &[TimeSeries],
    r_a: Estimate,
    k_e: Estimate,
) -> Result<DynamicFit, FitError> {
    let total: usize = steps.iter().map(|s| s.t_s.len()).sum();
    if steps.iter().any(|s| {
        s.t_s.len() < 10 || s.voltage_v.len() != s.t_s.len() || s.speed_rad_s.len() != s.t_s.len()
    }) || total < 50
    {
        return Err(FitError::TooFewPoints {
            what: "speed-only duty-step time series".to_owned(),
            got: total,
            need: 50,
        });
    }
    if !(r_a.value > 0.0 && k_e.value > 0.0) {
        return Err(FitError::RankDeficient {
            what: format!(
                "speed-only duty-step fit: R_a = {} Ω and K_e = {} V·s/rad must be positive",
                r_a.value, k_e.value
            ),
        });
    }
    let time = time_base(steps)?;
    let dt = typical_period(steps);
    let spread = {
        let v: Vec<f64> = steps
            .iter()
            .flat_map(|s| s.speed_rad_s.iter().copied())
            .collect();
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64)
            .sqrt()
            .max(1e-9)
    };
    // One fit at given (R_a, K_e): returns the LM result and the physical vector.
    type One = (Lm, Phys, Vec<TimeSeries>, Vec<f64>);
    let fit_at = |r: f64, k: f64| -> Result<One, FitError> {
        let quasi: Vec<TimeSeries> = steps
            .iter()
            .map(|s| TimeSeries {
                current_a: s
                    .voltage_v
                    .iter()
                    .zip(&s.speed_rad_s)
                    .map(|(u, w)| (u - k * w) / r)
                    .collect(),
                ..s.clone()
            })
            .collect();
        let g = initial_guess(&quasi)?;
        let fixed: Phys = [r, k, g[2], g[3], g[4], g[5], 0.1 * dt * r];
        let maps = [
            Map::Log,
            Map::Linear(if g[3] > 0.0 { g[3] } else { TYPICAL[3] }),
            Map::Linear(if g[4] > 0.0 { g[4] } else { TYPICAL[4] }),
            Map::Linear(if g[5] > 0.0 { g[5] } else { TYPICAL[5] }),
        ];
        let to_phys = |x: &[f64]| {
            let mut p = fixed;
            for (a, m) in maps.iter().enumerate() {
                p[2 + a] = m.to_param(x[a]);
            }
            p
        };
        let f = |x: &[f64]| {
            let p = to_phys(x);
            let mut res = Vec::with_capacity(total);
            for (s, (w, _)) in quasi.iter().zip(simulate(&p, &quasi, &time)) {
                res.extend(w.iter().zip(&s.speed_rad_s).map(|(a, b)| (a - b) / spread));
            }
            res
        };
        let x0: Vec<f64> = (0..4).map(|a| maps[a].param_to_x(fixed[2 + a])).collect();
        let lm = levenberg_marquardt(&f, x0, 100);
        let p = to_phys(&lm.x);
        let d = (0..4).map(|a| maps[a].derivative(lm.x[a])).collect();
        Ok((lm, p, quasi, d))
    };
    let (lm, p, quasi, d) = fit_at(r_a.value, k_e.value)?;
    let dof = lm.n.saturating_sub(4).max(1);
    let s2 = lm.rss / dof as f64;
    let cov_x = (lm.jac.transpose() * &lm.jac)
        .try_inverse()
        .ok_or(FitError::RankDeficient {
            what: "speed-only duty-step fit".to_owned(),
        })?
        * s2;
    let mut cov: Vec<Vec<f64>> = (0..4)
        .map(|a| (0..4).map(|b| d[a] * d[b] * cov_x[(a, b)]).collect())
        .collect();
    // Propagate the steady-state uncertainty of R_a and K_e (independent, one refit each).
    for (r, k, se) in [
        (r_a.value + r_a.std_err, k_e.value, r_a.std_err),
        (r_a.value, k_e.value + k_e.std_err, k_e.std_err),
    ] {
        if se > 0.0 && se.is_finite() {
            let (_, q, _, _) = fit_at(r, k)?;
            for a in 0..4 {
                for b in 0..4 {
                    cov[a][b] += (q[2 + a] - p[2 + a]) * (q[2 + b] - p[2 + b]);
                }
            }
        }
    }
    let estimates: Vec<Estimate> = (0..4)
        .map(|a| Estimate::new(p[2 + a], cov[a][a].max(0.0).sqrt(), dof as f64))
        .collect();
    let (mut ew, mut n) = (0.0, 0usize);
    for (s, (w, _)) in quasi.iter().zip(simulate(&p, &quasi, &time)) {
        ew += w
            .iter()
            .zip(&s.speed_rad_s)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>();
        n += w.len();
    }
    Ok(DynamicFit {
        parameters: ["j", "b", "t_f", "k_q"].map(str::to_owned).to_vec(),
        estimates,
        correlation: correlation(&cov),
        mechanical_time_constant_s: p[2] * p[0] / (p[1] * p[1]),
        sample_period_s: dt,
        rmse_speed_rad_s: (ew / n as f64).sqrt(),
        // No current channel: nothing to compare.
        rmse_current_a: f64::NAN,
        iterations: lm.iterations,
    })
}
