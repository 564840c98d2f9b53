//! Static propeller constants: ordinary least squares through the origin,
//! `F = k_T ω²` and `Q = k_Q ω²`, with standard errors, 95 % intervals and goodness of fit.
//!
//! R² is reported both ways: **uncentred** (`1 − RSS/Σy²`, the natural one for a model
//! without intercept, and the one printed as `fit.r2`) and centred (`1 − RSS/Σ(y−ȳ)²`,
//! comparable with fits that have an intercept).

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use super::diagnostics::{Diagnostics, diagnose};
use super::linalg::{LinearFit, least_squares};
use super::order::sort_by_speed;
use super::{Estimate, FitError};
use crate::dataset::Dataset;
use crate::propeller::figure_of_merit;
use crate::stats::t_quantile;

/// Goodness of fit of one through-origin fit (units of the fitted quantity: N or N·m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct GoodnessOfFit {
    /// Uncentred R² = 1 − RSS/Σy² (through-origin convention).
    pub r2: f64,
    /// Centred R² = 1 − RSS/Σ(y − ȳ)².
    pub r2_centred: f64,
    /// Root-mean-square error √(RSS/n).
    pub rmse: f64,
    /// NRMSE fit, %: 100 (1 − ‖y − ŷ‖/‖y − ȳ‖).
    pub nrmse_fit_pct: f64,
    /// Largest absolute residual.
    pub max_abs_error: f64,
    /// Number of points.
    pub n: usize,
    /// Residual degrees of freedom.
    pub dof: usize,
}

/// A fit `y = k ω²` through the origin.
#[derive(Debug, Clone, PartialEq)]
pub struct OriginFit {
    /// `k` in (unit of y)/(rad/s)².
    pub k: Estimate,
    /// Goodness of fit.
    pub gof: GoodnessOfFit,
    /// Speeds, rad/s, sorted ascending.
    pub speeds_rad_s: Vec<f64>,
    /// Observations in the same order.
    pub observed: Vec<f64>,
    /// Residuals in the same order.
    pub residuals: Vec<f64>,
}

impl OriginFit {
    /// Prediction `k ω²` at `omega` (rad/s).
    pub fn predict(&self, omega: f64) -> f64 {
        self.k.value * omega * omega
    }

    /// 95 % confidence band of the fitted mean at `omega`: `(k_lo ω², k_hi ω²)`.
    pub fn band95(&self, omega: f64) -> (f64, f64) {
        let w2 = omega * omega;
        (self.k.ci95[0] * w2, self.k.ci95[1] * w2)
    }

    /// Residual variance σ² = RSS/(n − 1).
    pub fn sigma2(&self) -> f64 {
        let rss: f64 = self.residuals.iter().map(|e| e * e).sum();
        rss / self.gof.dof as f64
    }
}

/// Fits `y = k ω²` through the origin. The points are sorted by speed first (stable: equal
/// speeds keep their order), so that residual order is speed order for the runs test.
pub fn fit_origin(what: &str, speeds_rad_s: &[f64], y: &[f64]) -> Result<OriginFit, FitError> {
    // Pairs beyond the shorter of the two slices are ignored.
    let (w, obs) = sort_by_speed(speeds_rad_s, y);
    let w2: Vec<f64> = w.iter().map(|v| v * v).collect();
    let lf = least_squares(what, &[&w2], &obs)?;
    Ok(from_linear(lf, w, obs))
}

fn from_linear(lf: LinearFit, speeds: Vec<f64>, obs: Vec<f64>) -> OriginFit {
    let n = lf.n;
    let sum_y2: f64 = obs.iter().map(|v| v * v).sum();
    let mean = obs.iter().sum::<f64>() / n as f64;
    let sst: f64 = obs.iter().map(|v| (v - mean) * (v - mean)).sum();
    let gof = GoodnessOfFit {
        r2: 1.0 - lf.rss / sum_y2,
        r2_centred: 1.0 - lf.rss / sst,
        rmse: (lf.rss / n as f64).sqrt(),
        nrmse_fit_pct: 100.0 * (1.0 - (lf.rss / sst).sqrt()),
        max_abs_error: lf.residuals.iter().fold(0.0, |m: f64, e| m.max(e.abs())),
        n,
        dof: lf.dof,
    };
    OriginFit {
        k: Estimate::new(lf.coef[0], lf.std_err(0), lf.dof as f64),
        gof,
        speeds_rad_s: speeds,
        observed: obs,
        residuals: lf.residuals,
    }
}

/// Dimensionless static coefficients (n in rev/s, D in m, ρ in kg/m³).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Dimensionless {
    /// Air density used, kg/m³.
    pub rho_kg_m3: f64,
    /// True when the data gave no density and sea-level standard air (1.225 kg/m³) was
    /// assumed.
    #[serde(default)]
    pub rho_assumed: bool,
    /// Diameter used, m.
    pub diameter_m: f64,
    /// `C_T = F/(ρ n² D⁴)`.
    pub ct: Estimate,
    /// `C_Q = Q/(ρ n² D⁵)`.
    pub cq: Option<Estimate>,
    /// `C_P = 2π C_Q`.
    pub cp: Option<Estimate>,
    /// Static figure of merit `C_T^{3/2}/(√2 C_P)`.
    pub figure_of_merit: Option<f64>,
}

/// `k` per (rad/s)² → `C_T`-style coefficient: `k 4π²/(ρ D^power)`.
pub fn dimensionless_factor(rho: f64, diameter_m: f64, power: i32) -> f64 {
    4.0 * PI * PI / (rho * diameter_m.powi(power))
}

/// The propeller constants of one dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct PropellerFit {
    /// `F = k_T ω²`.
    pub thrust: OriginFit,
    /// Residual diagnostics of the thrust fit.
    pub thrust_diagnostics: Diagnostics,
    /// `Q = k_Q ω²` when torque was measured.
    pub torque: Option<OriginFit>,
    /// Residual diagnostics of the torque fit.
    pub torque_diagnostics: Option<Diagnostics>,
    /// Dimensionless coefficients when density and diameter are known.
    pub dimensionless: Option<Dimensionless>,
}

/// Fits thrust (and torque when present) of `ds`. `rho` overrides the dataset's density.
pub fn fit_propeller(ds: &Dataset, rho: Option<f64>) -> Result<PropellerFit, FitError> {
    let (w, f) = ds.thrust_series();
    let thrust = fit_origin("thrust", &w, &f)?;
    let thrust_diagnostics = diagnose(&thrust, "thrust");
    let (wq, q) = ds.torque_series();
    let torque = if q.len() >= 2 {
        Some(fit_origin("torque", &wq, &q)?)
    } else {
        None
    };
    let torque_diagnostics = torque.as_ref().map(|t| diagnose(t, "torque"));
    let given = rho.or(ds.meta.rho()).filter(|r| *r > 0.0);
    let rho_assumed = given.is_none();
    let rho = given.unwrap_or(crate::units::RHO_STD);
    let dimensionless = match ds.meta.diameter_m {
        Some(d) if d > 0.0 => {
            let ct = thrust.k.scaled(dimensionless_factor(rho, d, 4));
            let cq = torque
                .as_ref()
                .map(|t| t.k.scaled(dimensionless_factor(rho, d, 5)));
            let cp = cq.map(|c| c.scaled(2.0 * PI));
            Some(Dimensionless {
                rho_kg_m3: rho,
                rho_assumed,
                diameter_m: d,
                figure_of_merit: cp.map(|cp| figure_of_merit(ct.value, cp.value)),
                ct,
                cq,
                cp,
            })
        }
        _ => None,
    };
    Ok(PropellerFit {
        thrust,
        thrust_diagnostics,
        torque,
        torque_diagnostics,
        dimensionless,
    })
}

/// Two-sided 95 % Student t critical value for `dof` degrees of freedom.
pub fn t95(dof: f64) -> f64 {
    t_quantile(0.975, dof)
}
