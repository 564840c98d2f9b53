//! Distribution functions needed for confidence intervals and tests: Student t, F, χ²
//! and the normal distribution, built on the regularised incomplete beta and gamma
//! functions.
//!
//! Accuracy is ~1e-10 relative over the ranges used here (degrees of freedom 1 to 10⁷);
//! the unit tests compare with tabulated values.

/// ln Γ(x) for x > 0 (Lanczos approximation, g = 7, 9 terms; ~1e-15 relative).
pub fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection keeps the series in its accurate range.
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularised incomplete beta function I_x(a, b).
pub fn inc_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    // The continued fraction converges fast for x < (a+1)/(a+b+2); use symmetry otherwise.
    if x < (a + 1.0) / (a + b + 2.0) {
        ln_front.exp() * beta_cf(a, b, x) / a
    } else {
        1.0 - ln_front.exp() * beta_cf(b, a, 1.0 - x) / b
    }
}

/// Continued fraction for the incomplete beta function (modified Lentz).
fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let mut c = 1.0;
    let mut d = 1.0 - (a + b) * x / (a + 1.0);
    if d.abs() < TINY {
        d = TINY;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..10_000 {
        let m = m as f64;
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((a + m2 - 1.0) * (a + m2));
        for coef in [aa, -(a + m) * (a + b + m) * x / ((a + m2) * (a + m2 + 1.0))] {
            d = 1.0 + coef * d;
            if d.abs() < TINY {
                d = TINY;
            }
            c = 1.0 + coef / c;
            if c.abs() < TINY {
                c = TINY;
            }
            d = 1.0 / d;
            h *= d * c;
        }
        // The last factor of the pair decides convergence.
        if (d * c - 1.0).abs() < 1e-15 {
            break;
        }
    }
    h
}

/// Regularised lower incomplete gamma function P(a, x).
pub fn inc_gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x < a + 1.0 {
        // Series.
        let mut sum = 1.0 / a;
        let mut term = sum;
        let mut ap = a;
        for _ in 0..100_000 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (sum.ln() - x + a * x.ln() - ln_gamma(a)).exp()
    } else {
        1.0 - inc_gamma_q_cf(a, x)
    }
}

/// Regularised upper incomplete gamma function Q(a, x) = 1 − P(a, x).
pub fn inc_gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    if x < a + 1.0 {
        1.0 - inc_gamma_p(a, x)
    } else {
        inc_gamma_q_cf(a, x)
    }
}

/// Continued fraction for Q(a, x), valid for x ≥ a + 1 (modified Lentz).
fn inc_gamma_q_cf(a: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let mut b = x + 1.0 - a;
    let mut c = 1.0 / TINY;
    let mut d = 1.0 / b;
    let mut h = d;
    for i in 1..100_000 {
        let an = -(i as f64) * (i as f64 - a);
        b += 2.0;
        d = an * d + b;
        if d.abs() < TINY {
            d = TINY;
        }
        c = b + an / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-16 {
            break;
        }
    }
    (-x + a * x.ln() - ln_gamma(a)).exp() * h
}

/// Standard normal cumulative distribution Φ(z).
pub fn normal_cdf(z: f64) -> f64 {
    let p = inc_gamma_p(0.5, 0.5 * z * z);
    if z >= 0.0 {
        0.5 + 0.5 * p
    } else {
        0.5 - 0.5 * p
    }
}

/// Upper tail of the χ² distribution with `dof` degrees of freedom: P(X > x).
pub fn chi2_sf(x: f64, dof: f64) -> f64 {
    inc_gamma_q(0.5 * dof, 0.5 * x)
}

/// Student t cumulative distribution P(T ≤ t) with `dof` degrees of freedom.
pub fn t_cdf(t: f64, dof: f64) -> f64 {
    let tail = 0.5 * inc_beta(0.5 * dof, 0.5, dof / (dof + t * t));
    if t >= 0.0 { 1.0 - tail } else { tail }
}

/// Two-sided p-value of a Student t statistic.
pub fn t_two_sided_p(t: f64, dof: f64) -> f64 {
    inc_beta(0.5 * dof, 0.5, dof / (dof + t * t))
}

/// Quantile of the Student t distribution: the `t` with P(T ≤ t) = `p`, 0 < p < 1.
///
/// Solved by bisection on the tail probability (monotone, robust for every dof ≥ 1 and
/// p down to 1e-12), then polished with two Newton steps.
pub fn t_quantile(p: f64, dof: f64) -> f64 {
    if !(p > 0.0 && p < 1.0) || dof <= 0.0 {
        return f64::NAN;
    }
    if p < 0.5 {
        return -t_quantile(1.0 - p, dof);
    }
    if p == 0.5 {
        return 0.0;
    }
    let target = 1.0 - p; // upper tail
    let tail = |t: f64| 0.5 * inc_beta(0.5 * dof, 0.5, dof / (dof + t * t));
    let (mut lo, mut hi) = (0.0, 1.0);
    while tail(hi) > target {
        hi *= 2.0;
        if hi > 1e300 {
            return f64::INFINITY;
        }
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if tail(mid) > target {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-15 * hi {
            break;
        }
    }
    let mut t = 0.5 * (lo + hi);
    // Newton on the density polishes the last bits.
    let ln_norm =
        ln_gamma(0.5 * (dof + 1.0)) - ln_gamma(0.5 * dof) - 0.5 * (dof * std::f64::consts::PI).ln();
    for _ in 0..2 {
        let pdf = (ln_norm - 0.5 * (dof + 1.0) * (1.0 + t * t / dof).ln()).exp();
        if pdf > 0.0 {
            t -= (target - tail(t)) / pdf;
        }
    }
    t
}

/// Upper tail of the F distribution with (`d1`, `d2`) degrees of freedom: P(X > f).
pub fn f_sf(f: f64, d1: f64, d2: f64) -> f64 {
    if f <= 0.0 {
        return 1.0;
    }
    inc_beta(0.5 * d2, 0.5 * d1, d2 / (d2 + d1 * f))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs()
    }

    #[test]
    fn t_quantiles_match_the_tables() {
        // Two-sided 95 % critical values (t_{0.975, ν}) from standard tables.
        for (dof, t) in [
            (1.0, 12.706_204_736),
            (2.0, 4.302_652_730),
            (5.0, 2.570_581_836),
            (10.0, 2.228_138_852),
            (11.0, 2.200_985_160),
            (30.0, 2.042_272_456),
            (100.0, 1.983_971_519),
            (1e6, 1.959_966_0),
        ] {
            let q = t_quantile(0.975, dof);
            assert!(close(q, t, 1e-6), "dof {dof}: {q} vs {t}");
        }
        // 99.5 % with 3 dof: 5.840909.
        assert!(close(t_quantile(0.995, 3.0), 5.840_909_309, 1e-7));
        assert!(close(t_quantile(0.025, 10.0), -2.228_138_852, 1e-7));
    }

    #[test]
    fn cdfs_match_known_values() {
        assert!(close(normal_cdf(1.959_963_985), 0.975, 1e-9));
        assert!(close(normal_cdf(-1.0), 0.158_655_253_9, 1e-8));
        // χ²(1) at 3.841459 → 0.05; χ²(10) at 18.307 → 0.05.
        assert!(close(chi2_sf(3.841_458_821, 1.0), 0.05, 1e-7));
        assert!(close(chi2_sf(18.307_038_05, 10.0), 0.05, 1e-7));
        // F(2, 10) at 4.102821 → 0.05.
        assert!(close(f_sf(4.102_821_015, 2.0, 10.0), 0.05, 1e-7));
        assert!(close(t_cdf(2.228_138_852, 10.0), 0.975, 1e-8));
        assert!(close(ln_gamma(10.0), 362_880f64.ln(), 1e-14));
        assert!(close(
            ln_gamma(0.5),
            std::f64::consts::PI.sqrt().ln(),
            1e-13
        ));
    }
}
