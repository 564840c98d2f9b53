//! Comparisons between fits: up- vs down-sweep (hysteresis), repeated runs (do they agree,
//! and the pooled constant), two propellers, and a fit against a reference value.

use serde::{Deserialize, Serialize};

use super::propeller_fit::{OriginFit, fit_origin};
use super::{Estimate, FitError};
use crate::dataset::{Dataset, Direction};
use crate::stats::{f_sf, t_two_sided_p};

/// The difference `first − second` of two independent estimates of the same constant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Difference {
    /// Label of the first fit.
    pub first_label: String,
    /// First estimate.
    pub first: Estimate,
    /// Label of the second fit.
    pub second_label: String,
    /// Second estimate.
    pub second: Estimate,
    /// `first − second`, with a Welch–Satterthwaite 95 % interval.
    pub difference: Estimate,
    /// `(first − second)/second`.
    pub relative: f64,
    /// Two-sided p-value of "no difference".
    pub p_value: f64,
    /// True when the interval of the difference excludes zero.
    pub significant: bool,
}

/// Welch comparison of two through-origin fits.
pub fn difference(
    first_label: &str,
    a: &OriginFit,
    second_label: &str,
    b: &OriginFit,
) -> Difference {
    let (va, vb) = (a.k.std_err.powi(2), b.k.std_err.powi(2));
    let (da, db) = (a.gof.dof as f64, b.gof.dof as f64);
    let se = (va + vb).sqrt();
    let dof = (va + vb).powi(2) / (va * va / da + vb * vb / db);
    let d = a.k.value - b.k.value;
    let est = Estimate::new(d, se, dof);
    Difference {
        first_label: first_label.to_owned(),
        first: a.k,
        second_label: second_label.to_owned(),
        second: b.k,
        relative: d / b.k.value,
        p_value: t_two_sided_p(d / se, dof),
        significant: !est.covers(0.0),
        difference: est,
    }
}

/// Do several runs share one constant? Extra-sum-of-squares F test of one common `k`
/// against one `k` per run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Agreement {
    /// Per-run estimates.
    pub per_group: Vec<Estimate>,
    /// The pooled estimate (one `k` for all points).
    pub pooled: Estimate,
    /// F statistic.
    pub f_statistic: f64,
    /// Degrees of freedom (groups − 1, n − groups).
    pub dof: [usize; 2],
    /// p-value of "all runs share one constant".
    pub p_value: f64,
    /// True when p ≥ 0.05.
    pub agree: bool,
}

/// Tests whether `groups` (speeds rad/s, observations) share one `k`.
pub fn agreement(groups: &[(Vec<f64>, Vec<f64>)]) -> Result<Agreement, FitError> {
    let mut per = Vec::new();
    let mut rss_sep = 0.0;
    let (mut all_w, mut all_y) = (Vec::new(), Vec::new());
    for (w, y) in groups {
        let f = fit_origin("run", w, y)?;
        rss_sep += f.residuals.iter().map(|e| e * e).sum::<f64>();
        per.push(f.k);
        all_w.extend_from_slice(w);
        all_y.extend_from_slice(y);
    }
    let pooled = fit_origin("pooled runs", &all_w, &all_y)?;
    let rss_pool: f64 = pooled.residuals.iter().map(|e| e * e).sum();
    let g = groups.len();
    let n = all_y.len();
    if g < 2 || n <= g {
        return Err(FitError::TooFewPoints {
            what: "agreement of repeated runs".to_owned(),
            got: n,
            need: g + 1,
        });
    }
    let d1 = g - 1;
    let d2 = n - g;
    let f = ((rss_pool - rss_sep).max(0.0) / d1 as f64) / (rss_sep / d2 as f64);
    let p = f_sf(f, d1 as f64, d2 as f64);
    Ok(Agreement {
        per_group: per,
        pooled: pooled.k,
        f_statistic: f,
        dof: [d1, d2],
        p_value: p,
        agree: p >= 0.05,
    })
}

/// Thrust points of `ds` split by `key`.
fn split_thrust<K: Ord + Copy>(
    ds: &Dataset,
    key: impl Fn(&crate::dataset::Point) -> K,
) -> Vec<(K, Vec<f64>, Vec<f64>)> {
    let mut map: std::collections::BTreeMap<K, (Vec<f64>, Vec<f64>)> = Default::default();
    for p in &ds.points {
        if let Some(f) = p.thrust_n {
            let e = map.entry(key(p)).or_default();
            e.0.push(p.speed_rad_s);
            e.1.push(f);
        }
    }
    map.into_iter().map(|(k, (w, y))| (k, w, y)).collect()
}

/// Up- vs down-sweep thrust constants, when the dataset has both with ≥ 2 points each.
pub fn hysteresis(ds: &Dataset) -> Option<Result<Difference, FitError>> {
    let up = ds
        .filtered(|p| p.direction == Direction::Up)
        .thrust_series();
    let down = ds
        .filtered(|p| p.direction == Direction::Down)
        .thrust_series();
    if up.0.len() < 2 || down.0.len() < 2 {
        return None;
    }
    Some((|| {
        let a = fit_origin("up-sweep thrust", &up.0, &up.1)?;
        let b = fit_origin("down-sweep thrust", &down.0, &down.1)?;
        Ok(difference("up", &a, "down", &b))
    })())
}

/// Agreement of repeated runs, when the dataset has more than one repeat.
pub fn repeats(ds: &Dataset) -> Option<Result<Agreement, FitError>> {
    let groups: Vec<(Vec<f64>, Vec<f64>)> = split_thrust(ds, |p| p.repeat)
        .into_iter()
        .map(|(_, w, y)| (w, y))
        .collect();
    if groups.len() < 2 {
        return None;
    }
    Some(agreement(&groups))
}

/// A fitted constant against a reference value (e.g. APC PER3, UIUC, a manufacturer).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ReferenceCheck {
    /// Name of the reference.
    pub reference: String,
    /// Reference value (same unit as the estimate).
    pub reference_value: f64,
    /// `(fit − reference)/reference`.
    pub relative_difference: f64,
    /// True when the reference lies inside the fit's 95 % interval.
    pub inside_ci95: bool,
}

/// Compares `estimate` with a reference value.
pub fn against_reference(name: &str, estimate: &Estimate, reference_value: f64) -> ReferenceCheck {
    ReferenceCheck {
        reference: name.to_owned(),
        reference_value,
        relative_difference: (estimate.value - reference_value) / reference_value,
        inside_ci95: estimate.covers(reference_value),
    }
}
