//! The identification report: a typed, serialisable [`Report`] and its text rendering.
//!
//! JSON shape (always the same, one entry per propeller dataset, even for one):
//!
//! ```text
//! { "propellers": [ {
//!     "name", "source", "format", "predicted", "notes": [...],
//!     "propeller": { "c_th": {value, std_err, ci95: [lo, hi], unit: "N/(r/min)^2"},
//!                    "c_q": {...} | null, "k_t": {... "N/(rad/s)^2"}, "k_q": ...,
//!                    "dimensionless": {rho_kg_m3, diameter_m, ct, cq, cp, figure_of_merit} | null },
//!     "fit": { "r2", "r2_kind", "thrust": {r2, r2_centred, rmse, nrmse_fit_pct, max_abs_error, n, dof} (N),
//!              "torque": {...} (N·m) | null },
//!     "diagnostics": { "thrust": {runs_test, heteroscedasticity, alternative, patterned, verdict},
//!                      "torque": ... | null },
//!     "hysteresis": {...} | null, "repeats": {...} | null, "reference": {...} | null,
//!     "motor": { r_a, k_e, k_t, i_0, kv_rpm_per_v, dynamic, notes, ... },
//!     "not_identifiable": [ {parameter, reason} ], "warnings": [ "..." ],
//!     "performance": [ {step, command, speed_rad_s, thrust_n, torque_nm, electrical_power_w,
//!                       mechanical_power_w, efficiency: {motor, propeller_n_per_w,
//!                       overall_n_per_w}} ],
//!     "throttle_curve": {factor, thrust_at_top_n, range, n, rmse_n, ...} | null } ],
//!   "motors": [ {name, source, notes, motor, not_identifiable} ]   (data without thrust)
//!   "comparisons": [ {first_label, second_label, difference, relative, p_value, significant} ] }
//! ```
//!
//! Constants per (r/min)² in `c_th`/`c_q` (the paper's convention), SI in `k_t`/`k_q`.
//! Motor values are SI (Ω, V·s/rad, N·m/A, A, kg·m²).

use serde::{Deserialize, Serialize};

use crate::dataset::{Dataset, Format};
use crate::fit::compare::{self, Agreement, Difference, ReferenceCheck};
use crate::fit::diagnostics::Diagnostics;
use crate::fit::motor_fit::{MotorFit, MotorFitOptions, NotIdentifiable, fit_motor};
use crate::fit::propeller_fit::{Dimensionless, GoodnessOfFit, PropellerFit, fit_propeller};
use crate::fit::throttle::{ThrottleCurve, command_series, fit_curve};
use crate::fit::{Estimate, FitError};
use crate::performance::Performance;
use crate::propeller::Propeller;
use crate::units::{per_rad_s2_to_per_rpm2, rad_s_to_rpm};

/// An estimate with its unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Quantity {
    /// Best estimate.
    pub value: f64,
    /// Standard error.
    pub std_err: f64,
    /// 95 % confidence interval.
    pub ci95: [f64; 2],
    /// Unit.
    pub unit: String,
}

impl Quantity {
    fn new(e: Estimate, unit: &str) -> Self {
        Self {
            value: e.value,
            std_err: e.std_err,
            ci95: e.ci95,
            unit: unit.to_owned(),
        }
    }
}

/// Propeller constants of one dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct PropellerSection {
    /// `C_th`, N/(r/min)².
    pub c_th: Quantity,
    /// `C_q`, N·m/(r/min)².
    pub c_q: Option<Quantity>,
    /// `k_T`, N/(rad/s)².
    pub k_t: Quantity,
    /// `k_Q`, N·m/(rad/s)².
    pub k_q: Option<Quantity>,
    /// Dimensionless coefficients when density and diameter are known.
    pub dimensionless: Option<Dimensionless>,
    /// Speed range of the data, r/min.
    pub speed_range_rpm: [f64; 2],
}

/// Goodness of fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct FitSection {
    /// R² of the thrust fit (uncentred, see `r2_kind`).
    pub r2: f64,
    /// Which R².
    pub r2_kind: String,
    /// Thrust fit, N.
    pub thrust: GoodnessOfFit,
    /// Torque fit, N·m.
    pub torque: Option<GoodnessOfFit>,
}

/// Residual diagnostics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct DiagnosticsSection {
    /// Thrust fit.
    pub thrust: Diagnostics,
    /// Torque fit.
    pub torque: Option<Diagnostics>,
}

/// Everything identified from one dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct PropellerReport {
    /// Display name.
    pub name: String,
    /// Source file.
    pub source: String,
    /// Format.
    pub format: Format,
    /// True for manufacturer predictions.
    pub predicted: bool,
    /// Importer and fit remarks.
    pub notes: Vec<String>,
    /// Propeller constants.
    pub propeller: PropellerSection,
    /// Goodness of fit.
    pub fit: FitSection,
    /// Diagnostics.
    pub diagnostics: DiagnosticsSection,
    /// Up- vs down-sweep `C_th`, N/(r/min)².
    pub hysteresis: Option<Difference>,
    /// Agreement of repeated runs (`C_th`, N/(r/min)²).
    pub repeats: Option<Agreement>,
    /// `C_th` against a reference.
    pub reference: Option<ReferenceCheck>,
    /// Motor constants.
    pub motor: MotorFit,
    /// Parameters that could not be identified, with the reason.
    pub not_identifiable: Vec<NotIdentifiable>,
    /// Numbers that look physically wrong, in plain words (a unit or pole count mistaken).
    pub warnings: Vec<String>,
    /// Thrust, power and efficiency of each point, in the dataset's order.
    pub performance: Vec<Performance>,
    /// Thrust against the normalised command, `T = T₁[(1 − f)u + f u²]` over 0…1, when the
    /// data have commands.
    pub throttle_curve: Option<ThrottleCurve>,
}

/// A dataset without thrust (e.g. a dynamometer grid): motor constants only.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct MotorReport {
    /// Display name.
    pub name: String,
    /// Source file.
    pub source: String,
    /// Importer remarks.
    pub notes: Vec<String>,
    /// Numbers that look physically wrong, in plain words.
    pub warnings: Vec<String>,
    /// Motor constants.
    pub motor: MotorFit,
    /// Parameters that could not be identified, with the reason.
    pub not_identifiable: Vec<NotIdentifiable>,
}

/// The full report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Report {
    /// One entry per dataset with thrust.
    pub propellers: Vec<PropellerReport>,
    /// One entry per dataset without thrust (motor-only data).
    pub motors: Vec<MotorReport>,
    /// Pairwise `C_th` differences between the datasets, N/(r/min)².
    pub comparisons: Vec<Difference>,
}

/// The fits of one dataset, kept for plots and comparisons.
#[derive(Debug, Clone)]
pub struct Analysis {
    /// The dataset.
    pub dataset: Dataset,
    /// Propeller fit (absent for motor-only data such as a dyno grid).
    pub propeller: Option<PropellerFit>,
    /// Motor fit.
    pub motor: MotorFit,
}

impl Analysis {
    /// Thrust, power and efficiency of each point (per step for a run).
    pub fn performance(&self) -> Vec<Performance> {
        crate::performance::of_dataset(&self.dataset)
    }

    /// Thrust against the normalised command over 0…1 (PX4's throttle model), when the data
    /// have at least three points with a command.
    pub fn throttle_curve(&self) -> Option<ThrottleCurve> {
        let (u, t) = command_series(&self.dataset);
        fit_curve(&u, &t, (0.0, 1.0)).ok()
    }

    /// The identified propeller (SI constants), when there is a thrust fit.
    pub fn identified_propeller(&self) -> Option<Propeller> {
        let f = self.propeller.as_ref()?;
        let m = &self.dataset.meta;
        Some(Propeller {
            name: self.dataset.name(),
            diameter_m: m.diameter_m.unwrap_or(0.0),
            pitch_m: m.pitch_m.unwrap_or(0.0),
            k_t: f.thrust.k.value,
            k_q: f.torque.as_ref().map_or(0.0, |t| t.k.value),
        })
    }
}

/// Fits everything `ds` supports. `rho` overrides the dataset's air density.
pub fn analyse(ds: Dataset, rho: Option<f64>) -> Result<Analysis, FitError> {
    let has_thrust = ds.points.iter().filter(|p| p.thrust_n.is_some()).count() >= 2;
    let propeller = if has_thrust {
        Some(fit_propeller(&ds, rho)?)
    } else {
        None
    };
    let motor = fit_motor(&ds, &MotorFitOptions::for_dataset(&ds));
    Ok(Analysis {
        dataset: ds,
        propeller,
        motor,
    })
}

const C_TH_UNIT: &str = "N/(r/min)^2";
const C_Q_UNIT: &str = "N·m/(r/min)^2";

/// Builds the report entry of one analysis. `reference` is a `C_th` (N/(r/min)²) and its name.
pub fn entry(a: &Analysis, reference: Option<(&str, f64)>) -> Option<PropellerReport> {
    let f = a.propeller.as_ref()?;
    let to_rpm = per_rad_s2_to_per_rpm2(1.0);
    let c_th = f.thrust.k.scaled(to_rpm);
    let ds = &a.dataset;
    let hysteresis = compare::hysteresis(ds)
        .and_then(Result::ok)
        .map(|d| scale_difference(d, to_rpm));
    let repeats = compare::repeats(ds).and_then(Result::ok).map(|mut r| {
        r.per_group = r.per_group.iter().map(|e| e.scaled(to_rpm)).collect();
        r.pooled = r.pooled.scaled(to_rpm);
        r
    });
    let w = &f.thrust.speeds_rad_s;
    Some(PropellerReport {
        name: ds.name(),
        source: ds.meta.source.clone(),
        format: ds.meta.format,
        predicted: ds.meta.predicted,
        notes: ds
            .meta
            .notes
            .iter()
            .chain(&a.motor.notes)
            .cloned()
            .collect(),
        propeller: PropellerSection {
            c_th: Quantity::new(c_th, C_TH_UNIT),
            c_q: f
                .torque
                .as_ref()
                .map(|t| Quantity::new(t.k.scaled(to_rpm), C_Q_UNIT)),
            k_t: Quantity::new(f.thrust.k, "N/(rad/s)^2"),
            k_q: f
                .torque
                .as_ref()
                .map(|t| Quantity::new(t.k, "N·m/(rad/s)^2")),
            dimensionless: f.dimensionless.clone(),
            speed_range_rpm: [rad_s_to_rpm(w[0]), rad_s_to_rpm(w[w.len() - 1])],
        },
        fit: FitSection {
            r2: f.thrust.gof.r2,
            r2_kind: "uncentred, 1 − RSS/Σy² (model through the origin)".to_owned(),
            thrust: f.thrust.gof.clone(),
            torque: f.torque.as_ref().map(|t| t.gof.clone()),
        },
        diagnostics: DiagnosticsSection {
            thrust: f.thrust_diagnostics.clone(),
            torque: f.torque_diagnostics.clone(),
        },
        hysteresis,
        repeats,
        reference: reference.map(|(n, v)| compare::against_reference(n, &c_th, v)),
        not_identifiable: a.motor.not_identifiable.clone(),
        motor: a.motor.clone(),
        warnings: ds.meta.warnings.clone(),
        performance: a.performance(),
        throttle_curve: a.throttle_curve(),
    })
}

fn scale_difference(mut d: Difference, k: f64) -> Difference {
    d.first = d.first.scaled(k);
    d.second = d.second.scaled(k);
    d.difference = d.difference.scaled(k);
    d
}

/// Builds the report of several analyses, with pairwise comparisons of their `C_th`.
pub fn build(analyses: &[Analysis], reference: Option<(&str, f64)>) -> Report {
    let propellers: Vec<PropellerReport> = analyses
        .iter()
        .filter_map(|a| entry(a, reference))
        .collect();
    let fits: Vec<(String, &PropellerFit)> = analyses
        .iter()
        .filter_map(|a| a.propeller.as_ref().map(|f| (a.dataset.name(), f)))
        .collect();
    let mut comparisons = Vec::new();
    for i in 0..fits.len() {
        for j in i + 1..fits.len() {
            let d =
                compare::difference(&fits[i].0, &fits[i].1.thrust, &fits[j].0, &fits[j].1.thrust);
            comparisons.push(scale_difference(d, per_rad_s2_to_per_rpm2(1.0)));
        }
    }
    let motors = analyses
        .iter()
        .filter(|a| a.propeller.is_none())
        .map(|a| MotorReport {
            name: a.dataset.name(),
            source: a.dataset.meta.source.clone(),
            notes: a.dataset.meta.notes.clone(),
            warnings: a.dataset.meta.warnings.clone(),
            not_identifiable: a.motor.not_identifiable.clone(),
            motor: a.motor.clone(),
        })
        .collect();
    Report {
        propellers,
        motors,
        comparisons,
    }
}

fn q(x: &Quantity) -> String {
    format!(
        "{:.5e} ± {:.2e} (95 % CI {:.5e} … {:.5e}) {}",
        x.value, x.std_err, x.ci95[0], x.ci95[1], x.unit
    )
}

/// Renders the motor section alone (also used for motor-only datasets).
pub fn render_motor(m: &MotorFit) -> String {
    let mut s = String::new();
    let mut line = |name: &str, e: &Option<Estimate>, unit: &str| {
        if let Some(e) = e {
            s.push_str(&format!(
                "  {name:<6} {:.5} ± {:.2e} (95 % CI {:.5} … {:.5}) {unit}\n",
                e.value, e.std_err, e.ci95[0], e.ci95[1]
            ));
        }
    };
    line("R_a", &m.r_a, "Ω");
    line("K_e", &m.k_e, "V·s/rad");
    line("Kv", &m.kv_rpm_per_v, "r/min/V");
    line("K_t", &m.k_t, "N·m/A");
    line("I₀", &m.i_0, "A");
    if let Some(kv) = m.kv_from_k_t_foc_rpm_per_v {
        s.push_str(&format!(
            "  Kv implied by K_t with K_t = (√3/2)·60/(2π Kv): {kv:.1} r/min/V\n"
        ));
    }
    if let Some(d) = &m.dynamic {
        let current = if d.rmse_current_a.is_finite() {
            format!(", {:.3} A", d.rmse_current_a)
        } else {
            String::new()
        };
        s.push_str(&format!(
            "  step tests (sample period {:.3} ms, {} LM iterations, RMS error {:.3} rad/s{current}):\n",
            d.sample_period_s * 1e3,
            d.iterations,
            d.rmse_speed_rad_s,
        ));
        for (n, e) in d.parameters.iter().zip(&d.estimates) {
            s.push_str(&format!("    {n:<4} {:.5e} ± {:.2e}\n", e.value, e.std_err));
        }
        s.push_str(&format!(
            "    mechanical time constant {:.1} ms\n",
            d.mechanical_time_constant_s * 1e3
        ));
    }
    s.push_str(&format!("  convention: {}\n", m.convention));
    for n in &m.not_identifiable {
        s.push_str(&format!(
            "  {} not identifiable: {}\n",
            n.parameter, n.reason
        ));
    }
    s
}

/// A `C_th` difference between two datasets in one sentence (N/(r/min)², its relative
/// size, 95 % interval and p-value).
pub fn describe_difference(c: &Difference) -> String {
    format!(
        "{} vs {}: C_th differs by {:.4e} N/(r/min)² ({:+.1} %, 95 % CI {:.3e} … {:.3e}, p = {:.2e})",
        c.first_label,
        c.second_label,
        c.difference.value,
        100.0 * c.relative,
        c.difference.ci95[0],
        c.difference.ci95[1],
        c.p_value
    )
}

/// Human-readable rendering.
pub fn render_text(r: &Report) -> String {
    let mut s = String::new();
    for p in &r.propellers {
        s.push_str(&format!("== {} ({})\n", p.name, p.source));
        if p.predicted {
            s.push_str("   (manufacturer's prediction, not a measurement)\n");
        }
        for w in &p.warnings {
            s.push_str(&format!("  WARNING: {w}\n"));
        }
        s.push_str(&format!(
            "  speed {:.0}–{:.0} r/min, {} points\n",
            p.propeller.speed_range_rpm[0], p.propeller.speed_range_rpm[1], p.fit.thrust.n
        ));
        s.push_str(&format!("  C_th = {}\n", q(&p.propeller.c_th)));
        if let Some(c) = &p.propeller.c_q {
            s.push_str(&format!("  C_q  = {}\n", q(c)));
        }
        if let Some(d) = &p.propeller.dimensionless {
            s.push_str(&format!(
                "  C_T = {:.4} ± {:.4} (ρ = {:.4} kg/m³{}, D = {:.4} m)",
                d.ct.value,
                d.ct.std_err,
                d.rho_kg_m3,
                if d.rho_assumed {
                    " assumed: sea-level standard air, the data give none"
                } else {
                    ""
                },
                d.diameter_m
            ));
            if let (Some(cp), Some(fm)) = (d.cp, d.figure_of_merit) {
                s.push_str(&format!(", C_P = {:.4}, figure of merit {fm:.3}", cp.value));
            }
            s.push('\n');
        }
        let g = &p.fit.thrust;
        s.push_str(&format!(
            "  thrust fit: R² = {:.5} ({}), centred R² = {:.5}, RMSE = {:.4} N, NRMSE fit = {:.2} %, max error = {:.4} N\n",
            g.r2, p.fit.r2_kind, g.r2_centred, g.rmse, g.nrmse_fit_pct, g.max_abs_error
        ));
        s.push_str(&format!(
            "  diagnostics: {}\n",
            p.diagnostics.thrust.verdict
        ));
        if let Some(t) = &p.diagnostics.torque {
            s.push_str(&format!("  torque diagnostics: {}\n", t.verdict));
        }
        if let Some(h) = &p.hysteresis {
            s.push_str(&format!(
                "  hysteresis: C_th up − down = {:.3e} (95 % CI {:.3e} … {:.3e}), {}\n",
                h.difference.value,
                h.difference.ci95[0],
                h.difference.ci95[1],
                if h.significant {
                    "significant"
                } else {
                    "not significant"
                }
            ));
        }
        if let Some(a) = &p.repeats {
            s.push_str(&format!(
                "  {} repeated runs: pooled C_th = {:.5e} ± {:.2e}; they {} (F = {:.2}, p = {:.3})\n",
                a.per_group.len(),
                a.pooled.value,
                a.pooled.std_err,
                if a.agree { "agree" } else { "disagree" },
                a.f_statistic,
                a.p_value
            ));
        }
        if let Some(rf) = &p.reference {
            s.push_str(&format!(
                "  against {}: C_th {:+.2} % ({:.5e}), reference {} the 95 % CI\n",
                rf.reference,
                100.0 * rf.relative_difference,
                rf.reference_value,
                if rf.inside_ci95 { "inside" } else { "outside" }
            ));
        }
        s.push_str("  motor:\n");
        s.push_str(&render_motor(&p.motor));
        for n in &p.notes {
            s.push_str(&format!("  note: {n}\n"));
        }
    }
    for m in &r.motors {
        s.push_str(&format!("== {} (motor only)\n", m.source));
        for w in &m.warnings {
            s.push_str(&format!("  WARNING: {w}\n"));
        }
        s.push_str(&render_motor(&m.motor));
        for n in m.notes.iter().chain(&m.motor.notes) {
            s.push_str(&format!("  note: {n}\n"));
        }
    }
    for c in &r.comparisons {
        s.push_str(&describe_difference(c));
        s.push('\n');
    }
    s
}
