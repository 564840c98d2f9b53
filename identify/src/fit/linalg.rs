//! Linear least squares `y ≈ X β` by Householder QR (faer), with the covariance
//! `σ² (XᵀX)⁻¹ = σ² R⁻¹ R⁻ᵀ` from the triangular factor (never forming XᵀX, which squares
//! the condition number: the columns here are ω² and ω³ with ω up to ~1000 rad/s).

use faer::prelude::SolveLstsq;
use faer::{Mat, MatRef};

use super::FitError;

/// Result of a linear least-squares fit.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearFit {
    /// Coefficients β.
    pub coef: Vec<f64>,
    /// Covariance of β, row-major p×p (σ² (XᵀX)⁻¹ with σ² = RSS/(n − p)).
    pub cov: Vec<Vec<f64>>,
    /// Residuals y − Xβ.
    pub residuals: Vec<f64>,
    /// Residual sum of squares.
    pub rss: f64,
    /// Number of observations.
    pub n: usize,
    /// Residual degrees of freedom n − p.
    pub dof: usize,
}

impl LinearFit {
    /// Standard error of coefficient `j`.
    pub fn std_err(&self, j: usize) -> f64 {
        self.cov[j][j].sqrt()
    }

    /// Residual variance estimate σ² = RSS/(n − p).
    pub fn sigma2(&self) -> f64 {
        self.rss / self.dof as f64
    }

    /// Correlation matrix of the coefficients.
    pub fn correlation(&self) -> Vec<Vec<f64>> {
        correlation(&self.cov)
    }
}

/// Correlation matrix from a covariance matrix.
pub fn correlation(cov: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let p = cov.len();
    (0..p)
        .map(|i| {
            (0..p)
                .map(|j| cov[i][j] / (cov[i][i] * cov[j][j]).sqrt())
                .collect()
        })
        .collect()
}

/// Least squares with the regressors given as columns (`columns[j][i]` = X_ij).
pub fn least_squares(what: &str, columns: &[&[f64]], y: &[f64]) -> Result<LinearFit, FitError> {
    let n = y.len();
    let p = columns.len();
    if n <= p {
        return Err(FitError::TooFewPoints {
            what: what.to_owned(),
            got: n,
            need: p + 1,
        });
    }
    for (i, v) in y.iter().enumerate() {
        if !v.is_finite() || columns.iter().any(|c| !c[i].is_finite()) {
            return Err(FitError::NonFinite {
                what: what.to_owned(),
                index: i,
            });
        }
    }
    // The factorisation copies X into its own storage, so one column is read in place.
    let qr = match columns {
        [only] => MatRef::from_column_major_slice(&only[..n], n, 1).qr(),
        _ => Mat::from_fn(n, p, |i, j| columns[j][i]).qr(),
    };
    let r = qr.thin_R();
    let max_diag = (0..p).map(|j| r[(j, j)].abs()).fold(0.0, f64::max);
    if (0..p).any(|j| r[(j, j)].abs() <= 1e-12 * max_diag) || max_diag == 0.0 {
        return Err(FitError::RankDeficient {
            what: what.to_owned(),
        });
    }
    // Solved in place in the one copy of y (`solve_lstsq` would copy it again).
    let mut sol = Mat::from_fn(n, 1, |i, _| y[i]);
    qr.solve_lstsq_in_place(&mut sol);
    let coef: Vec<f64> = (0..p).map(|j| sol[(j, 0)]).collect();
    let residuals: Vec<f64> = (0..n)
        .map(|i| y[i] - (0..p).map(|j| columns[j][i] * coef[j]).sum::<f64>())
        .collect();
    let rss: f64 = residuals.iter().map(|e| e * e).sum();
    let dof = n - p;
    let sigma2 = rss / dof as f64;
    // R⁻¹ by back substitution (upper triangular).
    let mut rinv = vec![vec![0.0; p]; p];
    for j in 0..p {
        rinv[j][j] = 1.0 / r[(j, j)];
        for i in (0..j).rev() {
            let s: f64 = (i + 1..=j).map(|k| r[(i, k)] * rinv[k][j]).sum();
            rinv[i][j] = -s / r[(i, i)];
        }
    }
    let cov = (0..p)
        .map(|i| {
            (0..p)
                .map(|j| sigma2 * (0..p).map(|k| rinv[i][k] * rinv[j][k]).sum::<f64>())
                .collect()
        })
        .collect();
    Ok(LinearFit {
        coef,
        cov,
        residuals,
        rss,
        n,
        dof,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_line_matches_the_textbook_formulas() {
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        let y = [2.1, 3.9, 6.2, 7.8, 10.1];
        let ones = [1.0; 5];
        let fit = least_squares("line", &[&x, &ones], &y).expect("fit");
        // Closed form: slope = Sxy/Sxx, intercept = ȳ − slope x̄.
        let (xm, ym) = (3.0, 6.02);
        let sxx: f64 = x.iter().map(|v| (v - xm) * (v - xm)).sum();
        let sxy: f64 = x.iter().zip(&y).map(|(a, b)| (a - xm) * (b - ym)).sum();
        let slope = sxy / sxx;
        assert!((fit.coef[0] - slope).abs() < 1e-12);
        assert!((fit.coef[1] - (ym - slope * xm)).abs() < 1e-12);
        let s2 = fit.rss / 3.0;
        assert!((fit.std_err(0) - (s2 / sxx).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn refuses_dependent_columns_and_too_few_points() {
        let x = [1.0, 2.0, 3.0];
        let x2 = [2.0, 4.0, 6.0];
        let y = [1.0, 2.0, 3.0];
        assert!(matches!(
            least_squares("dup", &[&x, &x2], &y),
            Err(FitError::RankDeficient { .. })
        ));
        assert!(matches!(
            least_squares("few", &[&x[..1]], &y[..1]),
            Err(FitError::TooFewPoints { .. })
        ));
    }
}
