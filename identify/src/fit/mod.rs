//! Least-squares identification with uncertainty.
//!
//! * [`linalg`]: linear least squares by QR (faer) with the parameter covariance.
//! * [`propeller_fit`]: `F = k_T ω²`, `Q = k_Q ω²` through the origin, goodness of fit.
//! * [`diagnostics`]: residual structure (runs test), heteroscedasticity (Breusch–Pagan),
//!   the alternative model `F = a ω² + b ω³` compared by AIC/BIC.
//! * [`compare`]: up- vs down-sweep, repeated runs, two propellers, a reference.
//! * [`motor_fit`]: `U = R_a I + K_e ω`, `Q = K_t (I − I₀)`, and J, B, T_f (and L_a when the
//!   sample rate resolves it) from duty steps by Levenberg–Marquardt.
//! * [`throttle`]: thrust against the normalised command, the throttle curves of PX4
//!   (`THR_MDL_FAC`) and ArduPilot (`MOT_THST_EXPO`, `MOT_SPIN_MIN`).
//! * [`plausibility`]: `C_T`, `C_P` and the figure of merit against what a propeller can do.

pub mod compare;
pub mod diagnostics;
pub mod linalg;
pub mod motor_fit;
mod order;
pub mod plausibility;
pub mod propeller_fit;
pub mod throttle;

use serde::{Deserialize, Serialize};

use crate::stats::t_quantile;

/// Why a fit could not be made.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FitError {
    /// Fewer observations than the fit needs.
    #[error("{what}: {got} usable points, at least {need} needed")]
    TooFewPoints {
        /// What was being fitted.
        what: String,
        /// Points available.
        got: usize,
        /// Points needed.
        need: usize,
    },
    /// The regressors do not determine the parameters.
    #[error("{what}: the regressors are (numerically) linearly dependent")]
    RankDeficient {
        /// What was being fitted.
        what: String,
    },
    /// Sample times that do not increase (or are not finite).
    #[error("{what}: the time of sample {index} does not follow the previous sample's")]
    NotIncreasing {
        /// What was being fitted.
        what: String,
        /// Index of the offending sample.
        index: usize,
    },
    /// NaN or infinite input.
    #[error("{what}: non-finite value at point {index}")]
    NonFinite {
        /// What was being fitted.
        what: String,
        /// Index of the offending point.
        index: usize,
    },
}

/// A parameter estimate with its standard error and 95 % confidence interval (Student t
/// with the fit's residual degrees of freedom).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Estimate {
    /// Best estimate.
    pub value: f64,
    /// Standard error (NaN when unknown; JSON `null`).
    #[serde(with = "finite_or_null")]
    #[schema(value_type = Option<f64>)]
    pub std_err: f64,
    /// 95 % confidence interval `[lo, hi]` (infinite or NaN ends are JSON `null`).
    #[serde(with = "finite_or_null_pair")]
    #[schema(value_type = Vec<Option<f64>>, min_items = 2, max_items = 2)]
    pub ci95: [f64; 2],
}

/// JSON has no NaN or infinity: a non-finite number is written as `null` and `null` reads
/// back as NaN, so that an estimate without a known uncertainty survives a round trip.
mod finite_or_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// [`finite_or_null`] for both ends of an interval.
mod finite_or_null_pair {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &[f64; 2], s: S) -> Result<S::Ok, S::Error> {
        v.map(|x| x.is_finite().then_some(x)).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 2], D::Error> {
        Ok(<[Option<f64>; 2]>::deserialize(d)?.map(|x| x.unwrap_or(f64::NAN)))
    }
}

impl Estimate {
    /// An estimate with a t-based 95 % interval on `dof` degrees of freedom.
    pub fn new(value: f64, std_err: f64, dof: f64) -> Self {
        let t = if dof > 0.0 {
            t_quantile(0.975, dof)
        } else {
            f64::INFINITY
        };
        let half = t * std_err;
        Self {
            value,
            std_err,
            ci95: [value - half, value + half],
        }
    }

    /// The same estimate in other units (`value × factor`; the interval scales too).
    pub fn scaled(&self, factor: f64) -> Self {
        let (a, b) = (self.ci95[0] * factor, self.ci95[1] * factor);
        Self {
            value: self.value * factor,
            std_err: self.std_err * factor.abs(),
            ci95: [a.min(b), a.max(b)],
        }
    }

    /// True when `x` lies inside the 95 % interval.
    pub fn covers(&self, x: f64) -> bool {
        self.ci95[0] <= x && x <= self.ci95[1]
    }
}
