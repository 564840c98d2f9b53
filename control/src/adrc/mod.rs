//! Discrete linear ADRC (Gao's bandwidth parameterisation), first and second order.
//!
//! The plant is modelled as a chain of integrators driven by `b₀ u` plus a total
//! disturbance `f`: `ẏ = f + b₀ u` ([`Ladrc1`]) or `ÿ = f + b₀ u` ([`Ladrc2`]). An extended
//! state observer estimates `[y, (ẏ,) f]`; the control law cancels `f̂` and closes a
//! proportional (PD) loop on the estimates:
//!
//! ```text
//! order 1: u = (k_p (r − z₁) − z₂) / b₀,                   k_p = ω_c
//! order 2: u = (k_p (r − z₁) + k_d (ṙ − z₂) − z₃) / b₀,    k_p = ω_c², k_d = 2ω_c
//! ```
//!
//! The observer is the exact zero-order-hold discretisation of Miklosovic, Gao and Herbst
//! (as in pyadrc's `StateSpace`): every pole at `β = exp(−ω_o T)`, so it stays stable for
//! any `ω_o T` (a forward-Euler observer does not beyond `ω_o T ≈ 2`). The default is the
//! "current" estimator, which uses `y_k` in the estimate that computes `u_k`; the
//! predictive form ([`ObserverForm::Predictive`]) uses `ẑ_{k|k−1}`. The observer is always
//! fed the `u` that was really applied, after the rate and magnitude limits, so that
//! saturation does not wind it up.

mod eso;
mod reference;

pub use reference::ReferenceShaping;

use serde::{Deserialize, Serialize};

use crate::error::{ControlError, moved_output_limits, output_limits, positive};
use eso::Eso;
use reference::Shaper;

/// Bandwidth parameters and limits shared by [`Ladrc1`] and [`Ladrc2`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdrcParams {
    /// Observer bandwidth ω_o, rad/s (all observer poles at `exp(−ω_o dt)`).
    pub omega_o: f64,
    /// Controller bandwidth ω_c, rad/s.
    pub omega_c: f64,
    /// Input gain estimate b₀ (plant units of `y` per unit of `u` per sⁿ).
    pub b0: f64,
    /// Sample time, s.
    pub dt: f64,
    /// Lower limit of `u`.
    pub u_min: f64,
    /// Upper limit of `u`.
    pub u_max: f64,
    /// Largest |du/dt| (units of `u` per second), if limited.
    pub rate_limit: Option<f64>,
}

/// Where the observer's estimate comes from when `u_k` is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObserverForm {
    /// Current estimator: `ẑ_{k|k}`, corrected with `y_k` before the control law.
    #[default]
    Current,
    /// Predictive estimator: `ẑ_{k|k−1}`, corrected after the control law (one sample
    /// more delay, one less computation between sampling and actuation).
    Predictive,
}

/// Options beyond the bandwidth parameters.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct AdrcOptions {
    /// Observer form.
    #[serde(default)]
    pub form: ObserverForm,
    /// Reference prefilter or tracking differentiator.
    #[serde(default)]
    pub reference: ReferenceShaping,
}

impl AdrcParams {
    fn validate(&self) -> Result<(), ControlError> {
        positive("omega_o", self.omega_o)?;
        positive("omega_c", self.omega_c)?;
        positive("dt", self.dt)?;
        if !(self.b0.is_finite() && self.b0 != 0.0) {
            return Err(ControlError::InvalidParameter {
                name: "b0",
                value: self.b0,
                why: "must be finite and non-zero",
            });
        }
        output_limits(self.u_min, self.u_max)?;
        if let Some(r) = self.rate_limit {
            positive("rate_limit", r)?;
        }
        Ok(())
    }

    /// Applies the rate limit (relative to `u_prev`) and then the magnitude limits.
    fn limit(&self, u: f64, u_prev: f64) -> f64 {
        let u = match self.rate_limit {
            Some(rate) => {
                let step = rate * self.dt;
                u.clamp(u_prev - step, u_prev + step)
            }
            None => u,
        };
        u.clamp(self.u_min, self.u_max)
    }
}

/// State shared by both orders: observer, reference shaping, last applied `u`.
#[derive(Debug, Clone)]
struct Core<const N: usize> {
    params: AdrcParams,
    eso: Eso<N>,
    shaper: Shaper,
    /// Last applied (limited) total `u`.
    u_prev: f64,
    /// Feed-forward part of `u_prev` (the observer sees `u_prev − ff_prev`).
    ff_prev: f64,
}

impl<const N: usize> Core<N> {
    fn new(params: AdrcParams, options: AdrcOptions) -> Result<Self, ControlError> {
        params.validate()?;
        if let ReferenceShaping::Prefilter { omega } = options.reference {
            positive("reference.omega", omega)?;
        }
        if let ReferenceShaping::TrackingDifferentiator { r, h0 } = options.reference {
            positive("reference.r", r)?;
            positive("reference.h0", h0)?;
        }
        Ok(Self {
            eso: Eso::new(params.dt, params.omega_o, params.b0, options.form),
            shaper: Shaper::new(options.reference, params.dt),
            params,
            u_prev: 0.0,
            ff_prev: 0.0,
        })
    }

    /// One sample: `law(z, r, ṙ)` is the unlimited feedback part of `u`.
    fn update(&mut self, y: f64, r: f64, ff: f64, law: impl Fn(&[f64; N], f64, f64) -> f64) -> f64 {
        self.eso.before_control(y, self.u_prev - self.ff_prev);
        let (rs, rd) = self.shaper.next(r);
        let u = self
            .params
            .limit(ff + law(&self.eso.z, rs, rd), self.u_prev);
        self.eso.after_control(y, u - ff);
        self.u_prev = u;
        self.ff_prev = ff;
        u
    }

    fn reset(&mut self, y: f64) {
        self.eso.z = [0.0; N];
        self.eso.z[0] = y;
        self.u_prev = 0.0;
        self.ff_prev = 0.0;
    }
}

/// The methods [`Ladrc1`] and [`Ladrc2`] share word for word (each has `core` and `options`).
macro_rules! ladrc_common {
    () => {
        /// Builds the controller with the default options (current observer, raw reference).
        pub fn new(params: AdrcParams) -> Result<Self, ControlError> {
            Self::with_options(params, AdrcOptions::default())
        }

        /// Builds the controller with an observer form and reference shaping.
        pub fn with_options(
            params: AdrcParams,
            options: AdrcOptions,
        ) -> Result<Self, ControlError> {
            Ok(Self {
                core: Core::new(params, options)?,
                options,
            })
        }

        /// The parameters it was built with.
        pub fn params(&self) -> &AdrcParams {
            &self.core.params
        }

        /// The observer state `z` (`[ŷ, f̂]` for order 1, `[ŷ, ẏ̂, f̂]` for order 2).
        pub fn observer(&self) -> &[f64] {
            &self.core.eso.z
        }

        /// The observer gains of the current form, `L`.
        pub fn observer_gains(&self) -> &[f64] {
            self.core.eso.gains()
        }

        /// The last applied (limited) `u`.
        pub fn last_u(&self) -> f64 {
            self.core.u_prev
        }

        /// Moves the magnitude limits of `u` (e.g. when the supply sags). `u_min == u_max`
        /// is allowed and holds `u` there; NaN or `u_min > u_max` is rejected and the
        /// previous limits are kept.
        pub fn set_limits(&mut self, u_min: f64, u_max: f64) -> Result<(), ControlError> {
            moved_output_limits(u_min, u_max)?;
            self.core.params.u_min = u_min;
            self.core.params.u_max = u_max;
            Ok(())
        }

        /// Restarts at output `y`: estimates `[y, 0, …]`, last `u` zero, shaped reference
        /// at `y` (so a reference step after a reset is shaped; a controller never reset
        /// starts its shaped reference at the first reference).
        pub fn reset(&mut self, y: f64) {
            let shaping = self.options.reference;
            self.core.reset(y);
            self.core.shaper = Shaper::new(shaping, self.core.params.dt);
            self.core.shaper.reset(y);
        }

        /// Sets the whole observer state and the last `u` the observer saw (without any
        /// feed-forward), e.g. to start in trim. Extra entries of `z` are ignored, missing
        /// ones are left unchanged.
        pub fn set_state(&mut self, z: &[f64], u_prev: f64) {
            for (dst, src) in self.core.eso.z.iter_mut().zip(z) {
                *dst = *src;
            }
            self.core.u_prev = u_prev;
            self.core.ff_prev = 0.0;
        }

        /// One sample without feed-forward: measured `y`, reference `r`; returns the limited
        /// `u` to apply until the next sample.
        pub fn update(&mut self, y: f64, r: f64) -> f64 {
            self.update_with_feedforward(y, r, 0.0)
        }
    };
}

/// First-order linear ADRC: plant `ẏ = f + b₀ u`, observer `z = [ŷ, f̂]`.
#[derive(Debug, Clone)]
pub struct Ladrc1 {
    core: Core<2>,
    options: AdrcOptions,
}

impl Ladrc1 {
    ladrc_common!();

    /// One sample with a known feed-forward `u_ff` added to the control law (the part of
    /// `f` that is known, divided by `−b₀`). The observer sees only `u − u_ff`.
    pub fn update_with_feedforward(&mut self, y: f64, r: f64, u_ff: f64) -> f64 {
        let p = self.core.params;
        self.core
            .update(y, r, u_ff, |z, r, _| (p.omega_c * (r - z[0]) - z[1]) / p.b0)
    }
}

/// Second-order linear ADRC: plant `ÿ = f + b₀ u`, observer `z = [ŷ, ẏ̂, f̂]`.
#[derive(Debug, Clone)]
pub struct Ladrc2 {
    core: Core<3>,
    options: AdrcOptions,
}

impl Ladrc2 {
    ladrc_common!();

    /// One sample with a known feed-forward `u_ff` added to the control law (the part of
    /// `f` that is known, divided by `−b₀`). The observer sees only `u − u_ff`.
    pub fn update_with_feedforward(&mut self, y: f64, r: f64, u_ff: f64) -> f64 {
        let p = self.core.params;
        let (kp, kd) = (p.omega_c * p.omega_c, 2.0 * p.omega_c);
        self.core.update(y, r, u_ff, |z, r, rd| {
            (kp * (r - z[0]) + kd * (rd - z[1]) - z[2]) / p.b0
        })
    }
}
