//! Discrete PID with an explicit sample time, the derivative taken on the filtered
//! measurement (no derivative kick on reference steps), and anti-windup by conditional
//! integration: the integrator only moves when the output is not saturated, or when the
//! error drives it back out of saturation, and it never leaves the output range.

use serde::{Deserialize, Serialize};

use crate::error::{ControlError, moved_output_limits, non_negative, output_limits, positive};

/// Gains, sample time, derivative filter and output limits of a [`Pid`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PidParams {
    /// Proportional gain (units of `u` per unit of error).
    pub kp: f64,
    /// Integral gain (per second).
    pub ki: f64,
    /// Derivative gain (seconds).
    pub kd: f64,
    /// Sample time, s.
    pub dt: f64,
    /// Time constant of the first-order filter on the derivative, s (0: unfiltered).
    pub derivative_filter_tau: f64,
    /// Lower output limit.
    pub u_min: f64,
    /// Upper output limit.
    pub u_max: f64,
}

/// A discrete PID controller (see the module documentation).
#[derive(Debug, Clone)]
pub struct Pid {
    p: PidParams,
    integral: f64,
    derivative: f64,
    y_prev: Option<f64>,
}

impl Pid {
    /// Checks the parameters and builds the controller at rest.
    pub fn new(p: PidParams) -> Result<Self, ControlError> {
        positive("dt", p.dt)?;
        non_negative("derivative_filter_tau", p.derivative_filter_tau)?;
        for (name, v) in [("kp", p.kp), ("ki", p.ki), ("kd", p.kd)] {
            if !v.is_finite() {
                return Err(ControlError::InvalidParameter {
                    name,
                    value: v,
                    why: "must be finite",
                });
            }
        }
        output_limits(p.u_min, p.u_max)?;
        Ok(Self {
            p,
            integral: 0.0,
            derivative: 0.0,
            y_prev: None,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &PidParams {
        &self.p
    }

    /// The integrator's contribution to `u`.
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// Back to rest at measurement `y` (integrator and derivative zero).
    pub fn reset(&mut self, y: f64) {
        self.integral = 0.0;
        self.derivative = 0.0;
        self.y_prev = Some(y);
    }

    /// Sets the integrator (e.g. to start in trim).
    pub fn set_integral(&mut self, integral: f64) {
        self.integral = integral.clamp(self.p.u_min, self.p.u_max);
    }

    /// Moves the output limits (e.g. when the supply sags). `u_min == u_max` is allowed
    /// and holds `u` there; NaN or `u_min > u_max` is rejected and the previous limits are
    /// kept. The integrator is brought back inside the new range.
    pub fn set_limits(&mut self, u_min: f64, u_max: f64) -> Result<(), ControlError> {
        moved_output_limits(u_min, u_max)?;
        self.p.u_min = u_min;
        self.p.u_max = u_max;
        self.integral = self.integral.clamp(u_min, u_max);
        Ok(())
    }

    /// One sample: measured `y`, reference `r`; returns the limited `u`.
    pub fn update(&mut self, y: f64, r: f64) -> f64 {
        self.update_with_feedforward(y, r, 0.0)
    }

    /// One sample with a feed-forward `u_ff` added before the limits.
    pub fn update_with_feedforward(&mut self, y: f64, r: f64, u_ff: f64) -> f64 {
        let p = &self.p;
        let e = r - y;
        // Derivative of −y through τ·ḋ + d = −k_d ẏ, discretised by backward Euler.
        let dy = self.y_prev.map_or(0.0, |yp| y - yp);
        self.y_prev = Some(y);
        self.derivative = (p.derivative_filter_tau * self.derivative - p.kd * dy)
            / (p.derivative_filter_tau + p.dt);
        let without_i = u_ff + p.kp * e + self.derivative;
        let candidate = self.integral + p.ki * e * p.dt;
        let u_new = without_i + candidate;
        let saturated_high = u_new > p.u_max && e * p.ki > 0.0;
        let saturated_low = u_new < p.u_min && e * p.ki < 0.0;
        if !(saturated_high || saturated_low) {
            self.integral = candidate.clamp(p.u_min - u_ff, p.u_max - u_ff);
        }
        (without_i + self.integral).clamp(p.u_min, p.u_max)
    }
}
