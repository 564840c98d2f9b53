//! Vertical wind: the paper's gust, a constant wind from a start time, and Dryden vertical
//! turbulence generated from a seed. Positive is upwards (along +Z).
//!
//! The wind reaches the vehicle through the drag on the relative air speed and through the
//! axial inflow of the rotors (see [`crate::plant`]); ADRC and PID see the same wind.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::error::{ControlError, non_negative, positive};

/// Time shape of a gust.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum GustShape {
    /// Full amplitude for the whole duration (the paper's "4 m/s gust for 20 s").
    #[default]
    Step,
    /// `A (1 − cos(2π t/T))/2`: rises smoothly to `A` at mid-gust and back to zero.
    OneMinusCos,
}

/// A gust: amplitude, start, duration, shape.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Gust {
    /// Peak vertical speed, m/s (positive upwards).
    pub amplitude_m_s: f64,
    /// Start, s.
    pub start_s: f64,
    /// Duration, s.
    pub duration_s: f64,
    /// Shape.
    #[serde(default)]
    pub shape: GustShape,
}

/// A constant vertical wind from a start time on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ConstantWind {
    /// Vertical speed, m/s (positive upwards).
    pub speed_m_s: f64,
    /// Start, s.
    pub start_s: f64,
}

/// Dryden vertical turbulence `H(s) = σ √(2τ/π) (1 + √3 τ s)/(1 + τ s)²`, `τ = L_w / V`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct DrydenSpec {
    /// Standard deviation of the vertical gust speed σ_w, m/s.
    pub sigma_m_s: f64,
    /// Turbulence length scale L_w, m (MIL-F-8785C at low altitude: L_w = h, a few metres).
    pub length_scale_m: f64,
    /// Speed at which the frozen turbulence is carried past the vehicle, m/s (the mean
    /// horizontal wind for a hovering vehicle).
    pub airspeed_m_s: f64,
    /// Seed of the noise.
    pub seed: u64,
}

/// Everything that makes up the vertical wind of a scenario.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, utoipa::ToSchema)]
pub struct WindSpec {
    /// Gusts (any number).
    #[serde(default)]
    pub gusts: Vec<Gust>,
    /// Constant winds (any number; they add up).
    #[serde(default)]
    pub constant: Vec<ConstantWind>,
    /// Dryden turbulence, if any.
    #[serde(default)]
    pub dryden: Option<DrydenSpec>,
}

/// Step of the turbulence generator, s. Fixed (not the simulation step) so that the wind is
/// the same whatever step the plant is integrated with.
const DRYDEN_DT: f64 = 0.01;

/// A realised wind field: deterministic given its [`WindSpec`] (and seed).
#[derive(Debug, Clone)]
pub struct Wind {
    spec: WindSpec,
    /// Dryden samples every [`DRYDEN_DT`], interpolated linearly.
    turbulence: Vec<f64>,
}

impl Gust {
    /// The gust's speed at time `t`, m/s.
    pub fn speed(&self, t: f64) -> f64 {
        let s = t - self.start_s;
        if !(0.0..self.duration_s).contains(&s) {
            return 0.0;
        }
        match self.shape {
            GustShape::Step => self.amplitude_m_s,
            GustShape::OneMinusCos => {
                0.5 * self.amplitude_m_s
                    * (1.0 - (2.0 * std::f64::consts::PI * s / self.duration_s).cos())
            }
        }
    }
}

impl Wind {
    /// Realises `spec` for a run of `duration_s` seconds.
    pub fn new(spec: &WindSpec, duration_s: f64) -> Result<Self, ControlError> {
        for g in &spec.gusts {
            non_negative("gust.duration_s", g.duration_s)?;
        }
        let turbulence = match &spec.dryden {
            None => Vec::new(),
            Some(d) => dryden_series(d, duration_s)?,
        };
        Ok(Self {
            spec: spec.clone(),
            turbulence,
        })
    }

    /// No wind at all.
    pub fn calm() -> Self {
        Self {
            spec: WindSpec::default(),
            turbulence: Vec::new(),
        }
    }

    /// Vertical wind speed at time `t`, m/s (positive upwards).
    pub fn speed(&self, t: f64) -> f64 {
        let mut w: f64 = self.spec.gusts.iter().map(|g| g.speed(t)).sum();
        for c in &self.spec.constant {
            if t >= c.start_s {
                w += c.speed_m_s;
            }
        }
        if self.turbulence.len() > 1 {
            let x = (t / DRYDEN_DT).max(0.0);
            let i = (x.floor() as usize).min(self.turbulence.len() - 2);
            let f = (x - i as f64).min(1.0);
            w += self.turbulence[i] * (1.0 - f) + self.turbulence[i + 1] * f;
        }
        w
    }

    /// The time from which the wind first differs from calm (for "max error after the
    /// disturbance"); `None` for a calm or purely turbulent field.
    pub fn first_disturbance_s(&self) -> Option<f64> {
        let g = self.spec.gusts.iter().map(|g| g.start_s);
        let c = self.spec.constant.iter().map(|c| c.start_s);
        g.chain(c).reduce(f64::min)
    }
}

/// Dryden samples at [`DRYDEN_DT`] for `duration_s`, scaled to exactly σ_w in steady state.
fn dryden_series(d: &DrydenSpec, duration_s: f64) -> Result<Vec<f64>, ControlError> {
    non_negative("dryden.sigma_m_s", d.sigma_m_s)?;
    positive("dryden.length_scale_m", d.length_scale_m)?;
    positive("dryden.airspeed_m_s", d.airspeed_m_s)?;
    let tau = d.length_scale_m / d.airspeed_m_s;
    // Two lags in series with white noise n held over each step (exact ZOH):
    // v' = (n − v)/τ, x' = (v − x)/τ; output (1 + √3 τ s) x = x + √3 (v − x).
    let a = (-DRYDEN_DT / tau).exp();
    let h = DRYDEN_DT / tau;
    let phi = [[a, h * a], [0.0, a]]; // on (x, v)
    let gam = [1.0 - a - h * a, 1.0 - a];
    let c = [1.0 - 3f64.sqrt(), 3f64.sqrt()];
    // Stationary covariance P = Φ P Φᵀ + Γ Γᵀ by fixed-point iteration (Φ is stable).
    let mut p = [[0.0; 2]; 2];
    for _ in 0..200_000 {
        let mut n = [[0.0; 2]; 2];
        for i in 0..2 {
            for j in 0..2 {
                let mut s = gam[i] * gam[j];
                for k in 0..2 {
                    for l in 0..2 {
                        s += phi[i][k] * p[k][l] * phi[j][l];
                    }
                }
                n[i][j] = s;
            }
        }
        let change = (n[0][0] - p[0][0]).abs() + (n[1][1] - p[1][1]).abs();
        p = n;
        if change < 1e-16 * p[0][0].max(1e-300) {
            break;
        }
    }
    let var: f64 = (0..2)
        .map(|i| (0..2).map(|j| c[i] * p[i][j] * c[j]).sum::<f64>())
        .sum();
    let scale = if var > 0.0 {
        d.sigma_m_s / var.sqrt()
    } else {
        0.0
    };
    let mut rng = ChaCha8Rng::seed_from_u64(d.seed);
    // Start in the stationary distribution: draw the state from P (Cholesky).
    let l00 = p[0][0].sqrt();
    let l10 = if l00 > 0.0 { p[1][0] / l00 } else { 0.0 };
    let l11 = (p[1][1] - l10 * l10).max(0.0).sqrt();
    let (g0, g1): (f64, f64) = (
        StandardNormal.sample(&mut rng),
        StandardNormal.sample(&mut rng),
    );
    let (mut x, mut v) = (l00 * g0, l10 * g0 + l11 * g1);
    let n = (duration_s.max(0.0) / DRYDEN_DT).ceil() as usize + 2;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        out.push(scale * (c[0] * x + c[1] * v));
        let e: f64 = StandardNormal.sample(&mut rng);
        let nx = phi[0][0] * x + phi[0][1] * v + gam[0] * e;
        let nv = phi[1][1] * v + gam[1] * e;
        x = nx;
        v = nv;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_gust_and_the_constant_wind() {
        let spec = WindSpec {
            gusts: vec![Gust {
                amplitude_m_s: 4.0,
                start_s: 100.0,
                duration_s: 20.0,
                shape: GustShape::Step,
            }],
            constant: vec![ConstantWind {
                speed_m_s: 3.0,
                start_s: 100.0,
            }],
            dryden: None,
        };
        let w = Wind::new(&spec, 200.0).expect("valid");
        assert_eq!(w.speed(99.9), 0.0);
        assert_eq!(w.speed(110.0), 7.0);
        assert_eq!(w.speed(150.0), 3.0);
        assert_eq!(w.first_disturbance_s(), Some(100.0));
    }

    #[test]
    fn one_minus_cos_peaks_mid_gust() {
        let g = Gust {
            amplitude_m_s: 4.0,
            start_s: 10.0,
            duration_s: 20.0,
            shape: GustShape::OneMinusCos,
        };
        assert!(g.speed(10.0).abs() < 1e-12);
        assert!((g.speed(20.0) - 4.0).abs() < 1e-12);
        assert_eq!(g.speed(31.0), 0.0);
    }

    #[test]
    fn dryden_has_the_requested_sigma_and_is_reproducible() {
        let d = DrydenSpec {
            sigma_m_s: 0.8,
            length_scale_m: 10.0,
            airspeed_m_s: 5.0,
            seed: 7,
        };
        let spec = WindSpec {
            dryden: Some(d),
            ..WindSpec::default()
        };
        let a = Wind::new(&spec, 20_000.0).expect("valid");
        let b = Wind::new(&spec, 20_000.0).expect("valid");
        assert_eq!(a.turbulence, b.turbulence);
        let n = a.turbulence.len() as f64;
        let mean = a.turbulence.iter().sum::<f64>() / n;
        let sd = (a.turbulence.iter().map(|w| (w - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!(mean.abs() < 0.05, "mean {mean}");
        assert!((sd - 0.8).abs() < 0.04, "sd {sd}");
        let other = Wind::new(
            &WindSpec {
                dryden: Some(DrydenSpec { seed: 8, ..d }),
                ..WindSpec::default()
            },
            100.0,
        )
        .expect("valid");
        assert_ne!(other.turbulence[10], a.turbulence[10]);
    }
}
