//! Throttle curves: static thrust against the normalised command, in the form the flight
//! stacks linearise it with.
//!
//! ```text
//! T(u) = T₁ · [(1 − f)·x + f·x²],   x = (u − u₀)/(u₁ − u₀)
//! ```
//!
//! * PX4 `THR_MDL_FAC` is `f` over the whole output range (u₀ = 0, u₁ = 1):
//!   "rel_thrust = factor · rel_signal² + (1 − factor) · rel_signal".
//! * ArduPilot `MOT_THST_EXPO` is `f` between `MOT_SPIN_MIN` (u₀) and `MOT_SPIN_MAX` (u₁),
//!   where ArduPilot's thrust starts and saturates.
//!
//! Both are linear least squares in `a = T₁(1 − f)` and `b = T₁ f` (no intercept: no
//! thrust at u₀), so `f = b/(a + b)` and `T₁ = a + b`, with standard errors by the delta
//! method from the covariance of `(a, b)` and Student-t intervals on n − 2 degrees of
//! freedom. The command `u` is the duty, or the throttle pulse over 1000–2000 µs
//! ([`crate::dataset::Point::command`]).

use serde::{Deserialize, Serialize};

use super::linalg::least_squares;
use super::{Estimate, FitError};
use crate::dataset::Dataset;

/// Below this speed, rad/s, the motor is taken to be stopped (≈ 50 r/min).
pub const STOPPED_RAD_S: f64 = 5.0;

/// A fitted throttle curve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ThrottleCurve {
    /// The curve factor `f` (0 linear, 1 quadratic).
    pub factor: Estimate,
    /// Thrust at the top of the range (x = 1), N.
    pub thrust_at_top_n: Estimate,
    /// The command range `[u₀, u₁]` that x = 0…1 spans.
    pub range: [f64; 2],
    /// Points used (commands inside the range).
    pub n: usize,
    /// Root-mean-square thrust residual, N.
    pub rmse_n: f64,
    /// The commands used, normalised 0–1.
    pub commands: Vec<f64>,
    /// Their thrusts, N.
    pub thrusts_n: Vec<f64>,
}

impl ThrottleCurve {
    /// `x` of command `u`.
    fn x(&self, u: f64) -> f64 {
        (u - self.range[0]) / (self.range[1] - self.range[0])
    }

    /// Thrust, N, the curve gives at command `u` (0–1).
    pub fn thrust(&self, u: f64) -> f64 {
        let x = self.x(u);
        let f = self.factor.value;
        self.thrust_at_top_n.value * ((1.0 - f) * x + f * x * x)
    }

    /// The command (0–1) at which the curve gives `thrust_n`, if it does within the range.
    pub fn command_for(&self, thrust_n: f64) -> Option<f64> {
        let r = thrust_n / self.thrust_at_top_n.value;
        if !(0.0..=1.0).contains(&r) {
            return None;
        }
        let f = self.factor.value;
        // f x² + (1 − f) x − r = 0, the root in [0, 1].
        let x = if f.abs() < 1e-9 {
            r
        } else {
            (-(1.0 - f) + ((1.0 - f).powi(2) + 4.0 * f * r).sqrt()) / (2.0 * f)
        };
        Some(self.range[0] + x * (self.range[1] - self.range[0]))
    }
}

/// Fits the curve over commands `range = (u₀, u₁)` to (command, thrust) pairs; pairs with
/// a command outside the range (or a non-finite value) are left out.
pub fn fit_curve(
    commands: &[f64],
    thrusts_n: &[f64],
    range: (f64, f64),
) -> Result<ThrottleCurve, FitError> {
    let what = "throttle curve (thrust against command)";
    let (lo, hi) = range;
    if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
        return Err(FitError::RankDeficient {
            what: format!("{what}: empty command range {lo}…{hi}"),
        });
    }
    let (u, t): (Vec<f64>, Vec<f64>) = commands
        .iter()
        .zip(thrusts_n)
        .filter(|(u, t)| u.is_finite() && t.is_finite() && (lo..=hi).contains(*u))
        .map(|(u, t)| (*u, *t))
        .unzip();
    if u.len() < 3 {
        return Err(FitError::TooFewPoints {
            what: what.to_owned(),
            got: u.len(),
            need: 3,
        });
    }
    let x: Vec<f64> = u.iter().map(|u| (u - lo) / (hi - lo)).collect();
    let x2: Vec<f64> = x.iter().map(|x| x * x).collect();
    let lf = least_squares(what, &[&x, &x2], &t)?;
    let (a, b) = (lf.coef[0], lf.coef[1]);
    let (caa, cab, cbb) = (lf.cov[0][0], lf.cov[0][1], lf.cov[1][1]);
    let top = a + b;
    let dof = lf.dof as f64;
    let (ga, gb) = (-b / (top * top), a / (top * top));
    let var_f = ga * ga * caa + 2.0 * ga * gb * cab + gb * gb * cbb;
    let var_top = caa + cbb + 2.0 * cab;
    Ok(ThrottleCurve {
        factor: Estimate::new(b / top, var_f.max(0.0).sqrt(), dof),
        thrust_at_top_n: Estimate::new(top, var_top.max(0.0).sqrt(), dof),
        range: [lo, hi],
        n: lf.n,
        rmse_n: (lf.rss / lf.n as f64).sqrt(),
        commands: u,
        thrusts_n: t,
    })
}

/// The (command, thrust) pairs of `ds` that have both, and (command, speed) of all with a
/// command.
pub fn command_series(ds: &Dataset) -> (Vec<f64>, Vec<f64>) {
    ds.points
        .iter()
        .filter_map(|p| Some((p.command()?, p.thrust_n?)))
        .unzip()
}

/// The lowest command of `ds` at which the motor turned (above [`STOPPED_RAD_S`]), and the
/// highest command at which it did not, if any: the start of thrust lies between the two.
pub fn spin_start(ds: &Dataset) -> (Option<f64>, Option<f64>) {
    let mut turned: Option<f64> = None;
    let mut stopped: Option<f64> = None;
    for p in &ds.points {
        let Some(u) = p.command() else { continue };
        if p.speed_rad_s > STOPPED_RAD_S {
            turned = Some(turned.map_or(u, |t| t.min(u)));
        } else {
            stopped = Some(stopped.map_or(u, |s| s.max(u)));
        }
    }
    (turned, stopped.filter(|s| turned.is_none_or(|t| *s < t)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_known_curve_and_inverts_it() {
        let u: Vec<f64> = (1..=9).map(|k| f64::from(k) / 10.0).collect();
        let t: Vec<f64> = u.iter().map(|u| 40.0 * (0.3 * u + 0.7 * u * u)).collect();
        let c = fit_curve(&u, &t, (0.0, 1.0)).expect("fit");
        assert!((c.factor.value - 0.7).abs() < 1e-12, "{:?}", c.factor);
        assert!((c.thrust_at_top_n.value - 40.0).abs() < 1e-10);
        assert!((c.thrust(0.5) - 40.0 * (0.15 + 0.175)).abs() < 1e-10);
        let back = c.command_for(c.thrust(0.37)).expect("inside");
        assert!((back - 0.37).abs() < 1e-12);
        assert_eq!(c.command_for(41.0), None);
    }

    #[test]
    fn the_interval_covers_the_truth_under_noise() {
        let u: Vec<f64> = (1..=12).map(|k| f64::from(k) / 13.0).collect();
        let noise = [
            0.1, -0.2, 0.05, 0.15, -0.1, 0.0, -0.05, 0.2, -0.15, 0.1, -0.1, 0.05,
        ];
        let t: Vec<f64> = u
            .iter()
            .zip(noise)
            .map(|(u, e)| 30.0 * (0.4 * u + 0.6 * u * u) + e)
            .collect();
        let c = fit_curve(&u, &t, (0.0, 1.0)).expect("fit");
        assert!(c.factor.covers(0.6), "{:?}", c.factor);
        assert!(c.factor.std_err > 0.0 && c.factor.std_err < 0.05);
    }

    #[test]
    fn a_sub_range_rescales_the_command() {
        // ArduPilot: the same thrust over spin_min..spin_max.
        let u: Vec<f64> = (2..=9).map(|k| f64::from(k) / 10.0).collect();
        let x = |u: f64| (u - 0.15) / (0.95 - 0.15);
        let t: Vec<f64> = u
            .iter()
            .map(|&u| 20.0 * (0.5 * x(u) + 0.5 * x(u).powi(2)))
            .collect();
        let c = fit_curve(&u, &t, (0.15, 0.95)).expect("fit");
        assert!((c.factor.value - 0.5).abs() < 1e-10);
        assert!(fit_curve(&u[..2], &t[..2], (0.0, 1.0)).is_err());
    }
}
