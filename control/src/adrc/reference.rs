//! Shaping of the reference before the control law: none, a critically damped prefilter, or
//! Han's tracking differentiator. Each gives the shaped reference and its derivative.

use serde::{Deserialize, Serialize};

/// How the reference is shaped before it reaches the control law.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ReferenceShaping {
    /// The raw reference, derivative zero.
    #[default]
    None,
    /// Critically damped second-order low-pass `ω²/(s + ω)²`, discretised exactly.
    Prefilter {
        /// Bandwidth ω, rad/s.
        omega: f64,
    },
    /// Han's discrete tracking differentiator (`fhan`), acceleration bounded by `r`.
    TrackingDifferentiator {
        /// Speed factor: the largest second derivative of the shaped reference.
        r: f64,
        /// Filter factor `h₀`, s (at least the sample time).
        h0: f64,
    },
}

/// The running state of a [`ReferenceShaping`].
#[derive(Debug, Clone)]
pub(crate) struct Shaper {
    shaping: ReferenceShaping,
    dt: f64,
    v: [f64; 2],
    started: bool,
}

impl Shaper {
    pub(crate) fn new(shaping: ReferenceShaping, dt: f64) -> Self {
        Self {
            shaping,
            dt,
            v: [0.0; 2],
            started: false,
        }
    }

    /// Starts the shaped reference at `r` with zero derivative.
    pub(crate) fn reset(&mut self, r: f64) {
        self.v = [r, 0.0];
        self.started = true;
    }

    /// Advances one sample; returns the shaped reference and its derivative.
    pub(crate) fn next(&mut self, r: f64) -> (f64, f64) {
        if !self.started {
            // Start where the reference is, so a constant reference is passed through.
            self.reset(r);
        }
        match self.shaping {
            ReferenceShaping::None => (r, 0.0),
            ReferenceShaping::Prefilter { omega } => {
                // e^{At} of [[0,1],[−ω²,−2ω]]: e^{−ωt}[[1+ωt, t],[−ω²t, 1−ωt]], on x − r.
                let t = self.dt;
                let e = (-omega * t).exp();
                let (x, xd) = (self.v[0] - r, self.v[1]);
                let nx = e * ((1.0 + omega * t) * x + t * xd);
                let nxd = e * (-omega * omega * t * x + (1.0 - omega * t) * xd);
                self.v = [nx + r, nxd];
                (self.v[0], self.v[1])
            }
            ReferenceShaping::TrackingDifferentiator { r: speed, h0 } => {
                let fh = fhan(self.v[0] - r, self.v[1], speed, h0.max(self.dt));
                self.v[0] += self.dt * self.v[1];
                self.v[1] += self.dt * fh;
                (self.v[0], self.v[1])
            }
        }
    }
}

/// Han's time-optimal synthesis function for a discrete double integrator.
fn fhan(x1: f64, x2: f64, r: f64, h: f64) -> f64 {
    let d = r * h;
    let d0 = h * d;
    let y = x1 + h * x2;
    let a0 = (d * d + 8.0 * r * y.abs()).sqrt();
    let a = if y.abs() > d0 {
        x2 + 0.5 * (a0 - d) * y.signum()
    } else {
        x2 + y / h
    };
    if a.abs() > d {
        -r * a.signum()
    } else {
        -r * a / d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefilter_reaches_the_step_without_overshoot() {
        let mut s = Shaper::new(ReferenceShaping::Prefilter { omega: 2.0 }, 0.01);
        s.reset(0.0);
        let mut max: f64 = 0.0;
        let mut last = (0.0, 0.0);
        for _ in 0..1000 {
            last = s.next(1.0);
            max = max.max(last.0);
        }
        assert!(max <= 1.0 + 1e-12);
        assert!((last.0 - 1.0).abs() < 1e-5);
        // 1 − e^{−ωt}(1 + ωt) at t = 1 s, ω = 2: the exact discretisation matches it.
        let mut s = Shaper::new(ReferenceShaping::Prefilter { omega: 2.0 }, 0.01);
        s.reset(0.0);
        let mut y = 0.0;
        for _ in 0..100 {
            y = s.next(1.0).0;
        }
        let exact = 1.0 - (-2.0f64).exp() * 3.0;
        assert!((y - exact).abs() < 1e-12, "{y} vs {exact}");
    }

    #[test]
    fn tracking_differentiator_bounds_acceleration_and_settles() {
        let dt = 0.001;
        let mut s = Shaper::new(
            ReferenceShaping::TrackingDifferentiator { r: 10.0, h0: dt },
            dt,
        );
        s.reset(0.0);
        let mut prev = 0.0;
        let mut last = (0.0, 0.0);
        for _ in 0..3000 {
            last = s.next(1.0);
            assert!(((last.1 - prev) / dt).abs() <= 10.0 + 1e-9);
            prev = last.1;
        }
        assert!((last.0 - 1.0).abs() < 1e-3, "{last:?}");
        assert!(last.1.abs() < 1e-2);
    }
}
