//! Honest residual diagnostics for a through-origin fit `y = k ω²`.
//!
//! * Wald–Wolfowitz **runs test** on the signs of the residuals ordered by speed. A good
//!   model leaves signs that alternate at random; a systematic misfit (C_T rising with
//!   speed) leaves long runs (all negative at low speed, positive at the top). The p-value
//!   is one-sided, for *too few* runs, from the exact distribution for up to 200 points and
//!   the normal approximation beyond.
//! * **Breusch–Pagan** (Koenker's studentised form, robust to non-normal errors):
//!   regress e² on (1, ω²); `LM = n R²` is χ²(1) under constant variance.
//! * An **alternative model** `y = a ω² + b ω³` (the coefficient linear in speed,
//!   `k(ω) = a + b ω`), compared by AIC and BIC with the Gaussian likelihood.

use serde::{Deserialize, Serialize};

use super::Estimate;
use super::linalg::least_squares;
use super::propeller_fit::OriginFit;
use crate::stats::{chi2_sf, ln_gamma, normal_cdf};
use crate::units::{per_rad_s2_to_per_rpm2, rad_s_to_rpm};

/// Significance level of the diagnostics.
pub const ALPHA: f64 = 0.05;

/// Wald–Wolfowitz runs test on residual signs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct RunsTest {
    /// Positive residuals.
    pub positive: usize,
    /// Negative residuals.
    pub negative: usize,
    /// Observed runs of equal sign.
    pub runs: usize,
    /// Expected runs under randomness, `2 n₊ n₋ / n + 1`.
    pub expected_runs: f64,
    /// One-sided p-value for as few runs or fewer.
    pub p_value: f64,
    /// `exact` or `normal approximation`.
    pub method: String,
}

/// Runs test on `residuals` (already in speed order). `None` when one sign is missing.
pub fn runs_test(residuals: &[f64]) -> Option<RunsTest> {
    let signs: Vec<bool> = residuals
        .iter()
        .filter(|e| **e != 0.0)
        .map(|e| *e > 0.0)
        .collect();
    let n1 = signs.iter().filter(|s| **s).count();
    let n2 = signs.len() - n1;
    if n1 == 0 || n2 == 0 {
        return None;
    }
    let runs = 1 + signs.windows(2).filter(|w| w[0] != w[1]).count();
    let n = (n1 + n2) as f64;
    let expected = 2.0 * n1 as f64 * n2 as f64 / n + 1.0;
    let (p_value, method) = if n1 + n2 <= 200 {
        let p: f64 = (2..=runs).map(|r| runs_pmf(n1, n2, r)).sum();
        (p.min(1.0), "exact")
    } else {
        let var = (expected - 1.0) * (expected - 2.0) / (n - 1.0);
        // Continuity correction of ½ run.
        let z = (runs as f64 + 0.5 - expected) / var.sqrt();
        (normal_cdf(z), "normal approximation")
    };
    Some(RunsTest {
        positive: n1,
        negative: n2,
        runs,
        expected_runs: expected,
        p_value,
        method: method.to_owned(),
    })
}

fn ln_choose(n: usize, k: usize) -> f64 {
    if k > n {
        return f64::NEG_INFINITY;
    }
    ln_gamma(n as f64 + 1.0) - ln_gamma(k as f64 + 1.0) - ln_gamma((n - k) as f64 + 1.0)
}

/// Exact probability of `r` runs with `n1` and `n2` elements of each kind.
fn runs_pmf(n1: usize, n2: usize, r: usize) -> f64 {
    let total = ln_choose(n1 + n2, n1);
    let c = ln_choose;
    if r < 2 {
        return 0.0;
    }
    if r.is_multiple_of(2) {
        let k = r / 2;
        (2f64.ln() + c(n1 - 1, k - 1) + c(n2 - 1, k - 1) - total).exp()
    } else {
        let k = (r - 1) / 2;
        (c(n1 - 1, k) + c(n2 - 1, k - 1) - total).exp()
            + (c(n1 - 1, k - 1) + c(n2 - 1, k) - total).exp()
    }
}

/// Breusch–Pagan (Koenker) test for variance changing with the regressor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Heteroscedasticity {
    /// `n R²` of the auxiliary regression of e² on (1, ω²).
    pub lm_statistic: f64,
    /// Degrees of freedom of the χ² reference (1).
    pub dof: usize,
    /// p-value.
    pub p_value: f64,
    /// Which test.
    pub method: String,
}

/// Breusch–Pagan test of `residuals` against `regressor` (ω²).
pub fn breusch_pagan(regressor: &[f64], residuals: &[f64]) -> Option<Heteroscedasticity> {
    let e2: Vec<f64> = residuals.iter().map(|e| e * e).collect();
    let ones = vec![1.0; e2.len()];
    let aux = least_squares(
        "Breusch–Pagan auxiliary regression",
        &[&ones, regressor],
        &e2,
    )
    .ok()?;
    let mean = e2.iter().sum::<f64>() / e2.len() as f64;
    let sst: f64 = e2.iter().map(|v| (v - mean) * (v - mean)).sum();
    if sst <= 0.0 {
        return None;
    }
    let r2 = 1.0 - aux.rss / sst;
    let lm = e2.len() as f64 * r2;
    Some(Heteroscedasticity {
        lm_statistic: lm,
        dof: 1,
        p_value: chi2_sf(lm, 1.0),
        method: "Breusch–Pagan, Koenker's studentised form, e² on (1, ω²)".to_owned(),
    })
}

/// The quadratic model against `y = a ω² + b ω³`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ModelComparison {
    /// Description of the alternative.
    pub model: String,
    /// `a`, (unit of y)/(rad/s)².
    pub a: Estimate,
    /// `b`, (unit of y)/(rad/s)³.
    pub b: Estimate,
    /// AIC of `k ω²`.
    pub aic_quadratic: f64,
    /// AIC of the alternative.
    pub aic_alternative: f64,
    /// BIC of `k ω²`.
    pub bic_quadratic: f64,
    /// BIC of the alternative.
    pub bic_alternative: f64,
    /// True when both criteria prefer the alternative (ΔBIC < −2) and `b` is significant.
    pub prefers_alternative: bool,
    /// Lowest speed of the data, rad/s.
    pub speed_min_rad_s: f64,
    /// Highest speed, rad/s.
    pub speed_max_rad_s: f64,
    /// Coefficient `a + b ω` at the lowest speed, per (rad/s)².
    pub k_at_min: f64,
    /// Coefficient at the highest speed, per (rad/s)².
    pub k_at_max: f64,
}

/// Gaussian AIC/BIC from RSS: `n ln(RSS/n) + penalty`.
fn information_criteria(rss: f64, n: usize, params: usize) -> (f64, f64) {
    let n_f = n as f64;
    let ll = n_f * (rss / n_f).ln();
    // Count σ² as a parameter as well: k = params + 1.
    let k = (params + 1) as f64;
    (ll + 2.0 * k, ll + k * n_f.ln())
}

/// Fits `y = a ω² + b ω³` to the data of `fit` and compares it with `k ω²`.
pub fn compare_cubic(fit: &OriginFit) -> Option<ModelComparison> {
    let n = fit.observed.len();
    if n < 4 {
        return None;
    }
    let w = &fit.speeds_rad_s;
    let w2: Vec<f64> = w.iter().map(|v| v * v).collect();
    let w3: Vec<f64> = w.iter().map(|v| v * v * v).collect();
    let alt = least_squares("y = a ω² + b ω³", &[&w2, &w3], &fit.observed).ok()?;
    let rss_q: f64 = fit.residuals.iter().map(|e| e * e).sum();
    let (aic_q, bic_q) = information_criteria(rss_q, n, 1);
    let (aic_a, bic_a) = information_criteria(alt.rss, n, 2);
    let a = Estimate::new(alt.coef[0], alt.std_err(0), alt.dof as f64);
    let b = Estimate::new(alt.coef[1], alt.std_err(1), alt.dof as f64);
    let b_significant = !b.covers(0.0);
    let (lo, hi) = (w[0], w[n - 1]);
    Some(ModelComparison {
        model: "y = a ω² + b ω³ (coefficient linear in speed)".to_owned(),
        aic_quadratic: aic_q,
        aic_alternative: aic_a,
        bic_quadratic: bic_q,
        bic_alternative: bic_a,
        prefers_alternative: b_significant && aic_a < aic_q && bic_a < bic_q - 2.0,
        speed_min_rad_s: lo,
        speed_max_rad_s: hi,
        k_at_min: a.value + b.value * lo,
        k_at_max: a.value + b.value * hi,
        a,
        b,
    })
}

/// All diagnostics of one fit, with a verdict in plain words.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Diagnostics {
    /// Runs test (absent when all residuals share a sign).
    pub runs_test: Option<RunsTest>,
    /// Breusch–Pagan test.
    pub heteroscedasticity: Option<Heteroscedasticity>,
    /// Alternative model comparison.
    pub alternative: Option<ModelComparison>,
    /// True when the residuals show systematic structure.
    pub patterned: bool,
    /// True when the residual variance changes with speed.
    pub heteroscedastic: bool,
    /// Plain-words summary.
    pub verdict: String,
}

/// Diagnoses `fit`; `quantity` is `thrust` or `torque` (for the wording).
pub fn diagnose(fit: &OriginFit, quantity: &str) -> Diagnostics {
    let runs = runs_test(&fit.residuals);
    let w2: Vec<f64> = fit.speeds_rad_s.iter().map(|v| v * v).collect();
    let het = breusch_pagan(&w2, &fit.residuals);
    let alt = compare_cubic(fit);
    let runs_flag = runs.as_ref().is_some_and(|r| r.p_value < ALPHA);
    let alt_flag = alt.as_ref().is_some_and(|a| a.prefers_alternative);
    let patterned = runs_flag || alt_flag;
    let heteroscedastic = het.as_ref().is_some_and(|h| h.p_value < ALPHA);
    let symbol = if quantity == "torque" { "C_q" } else { "C_th" };
    let mut words = Vec::new();
    match &runs {
        Some(r) if runs_flag => words.push(format!(
            "{quantity} residuals are patterned: {} runs of equal sign in speed order where {:.1} are expected (runs test p = {:.3})",
            r.runs, r.expected_runs, r.p_value
        )),
        Some(r) => words.push(format!(
            "{quantity} residual signs look random ({} runs, {:.1} expected, p = {:.2})",
            r.runs, r.expected_runs, r.p_value
        )),
        None => words.push(format!("{quantity} residuals all have one sign")),
    }
    if let Some(a) = &alt {
        let dir = if a.b.value > 0.0 { "rises" } else { "falls" };
        let lo = per_rad_s2_to_per_rpm2(a.k_at_min);
        let hi = per_rad_s2_to_per_rpm2(a.k_at_max);
        let (nlo, nhi) = (
            rad_s_to_rpm(a.speed_min_rad_s),
            rad_s_to_rpm(a.speed_max_rad_s),
        );
        if a.prefers_alternative {
            words.push(format!(
                "the {quantity} coefficient {dir} with speed: {symbol} from {lo:.4e} at {nlo:.0} r/min to {hi:.4e} at {nhi:.0} r/min (a ω² + b ω³ preferred: ΔAIC = {:.1}, ΔBIC = {:.1})",
                a.aic_alternative - a.aic_quadratic,
                a.bic_alternative - a.bic_quadratic
            ));
        } else if patterned {
            words.push(format!(
                "a coefficient linear in speed does not explain it (ΔBIC = {:.1}; {symbol} would go from {lo:.4e} to {hi:.4e}): the shape is not a simple trend, the constant is an average over {nlo:.0}–{nhi:.0} r/min",
                a.bic_alternative - a.bic_quadratic
            ));
        } else {
            words.push(format!(
                "no evidence that {symbol} changes with speed (ΔBIC = {:.1} for a ω² + b ω³)",
                a.bic_alternative - a.bic_quadratic
            ));
        }
    }
    if let Some(h) = het.as_ref().filter(|_| heteroscedastic) {
        words.push(format!(
            "the residual spread changes with speed (Breusch–Pagan p = {:.3}): the standard errors assume constant variance and may be optimistic",
            h.p_value
        ));
    }
    Diagnostics {
        runs_test: runs,
        heteroscedasticity: het,
        alternative: alt,
        patterned,
        heteroscedastic,
        verdict: words.join("; "),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_runs_distribution_sums_to_one_and_matches_a_hand_count() {
        let total: f64 = (2..=9).map(|r| runs_pmf(4, 8, r)).sum();
        assert!((total - 1.0).abs() < 1e-12, "{total}");
        // 4 + and 8 −: 2 arrangements with 2 runs, 10 with 3 runs, of C(12,4) = 495.
        assert!((runs_pmf(4, 8, 2) - 2.0 / 495.0).abs() < 1e-12);
        assert!((runs_pmf(4, 8, 3) - 10.0 / 495.0).abs() < 1e-12);
    }

    #[test]
    fn alternating_signs_are_not_patterned_and_blocks_are() {
        let alt: Vec<f64> = (0..12)
            .map(|i| if i % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let r = runs_test(&alt).expect("both signs");
        assert_eq!(r.runs, 12);
        assert!(r.p_value > 0.5);
        let blocks = [
            -1.0, -1.0, -1.0, -1.0, -1.0, -1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0,
        ];
        let r = runs_test(&blocks).expect("both signs");
        assert_eq!(r.runs, 2);
        assert!(r.p_value < 0.01, "{}", r.p_value);
    }
}
