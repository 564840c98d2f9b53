//! The double-loop altitude controller of the paper.
//!
//! Outer loop (altitude, every `outer_every` inner samples): a second-order LADRC (or a
//! PID) from the altitude error to the total thrust demand `F_ref`. Thrust → speed through
//! the identified propeller: `ω_ref = sqrt(F_ref / (N k_T))` (`n_ref = sqrt(F_ref/(N C_th))`
//! in the paper's r/min). Inner loop (speed, per rotor, at the inner rate): a first-order
//! LADRC (or a PID) from the speed error to the armature voltage, limited to the battery
//! voltage.

use identify::units::G0;
use serde::{Deserialize, Serialize};

use crate::adrc::{AdrcOptions, AdrcParams, Ladrc1, Ladrc2};
use crate::error::{ControlError, positive};
use crate::pid::{Pid, PidParams};
use crate::plant::{MAX_ROTORS, VehicleParams};

/// Which controller runs both loops.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// Double-loop linear ADRC.
    Adrc,
    /// Double-loop PID.
    Pid,
}

impl ControllerKind {
    /// Lower-case name (`adrc`, `pid`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Adrc => "adrc",
            Self::Pid => "pid",
        }
    }
}

/// Where the gains come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Tuning {
    /// Derived from the nominal (identified) vehicle, inner loop 20× faster than the outer.
    #[default]
    Default,
    /// The printed gains of the paper's Sec. 4.2 (slips corrected: `k_p = ω_c²`,
    /// `k_d = 2ω_c`, `l₂ = 3ω_o²`), run as printed in SI units, with no feed-forward.
    Paper,
}

/// The model the controller is designed from (the identified constants, not the truth).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NominalModel {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Number of rotors.
    pub rotors: usize,
    /// Identified propeller thrust constant `k_T`, N/(rad/s)².
    pub k_t_prop: f64,
    /// Speed-loop input gain `K_t/(J R_a)`, rad/s² per V.
    pub speed_b0: f64,
    /// Largest total thrust, N (the outer loop's upper limit).
    pub max_total_thrust_n: f64,
    /// Battery voltage, V (the inner loop's upper limit).
    pub battery_v: f64,
    /// Hover speed, rad/s (to start the loops trimmed).
    pub hover_omega: f64,
    /// Hover armature voltage, V.
    pub hover_voltage: f64,
}

impl NominalModel {
    /// The nominal model of a vehicle.
    pub fn of(v: &VehicleParams) -> Self {
        let m = &v.motor;
        let w = v.propeller.speed_for_thrust(v.hover_thrust_per_rotor_n());
        let current = (v.propeller.torque(w) + m.b * w + m.friction(w)) / m.k_t;
        Self {
            mass_kg: v.mass_kg,
            rotors: v.rotors,
            k_t_prop: v.propeller.k_t,
            speed_b0: m.k_t / (m.j * m.r_a),
            max_total_thrust_n: v.rotors as f64 * v.max_thrust_per_rotor_n(),
            battery_v: v.battery_v,
            hover_omega: w,
            hover_voltage: m.r_a * current + m.k_e * w,
        }
    }
}

/// One loop's controller and its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum LoopConfig {
    /// Linear ADRC (order 2 in the outer loop, 1 in the inner).
    Adrc {
        /// Bandwidths, gain and limits.
        params: AdrcParams,
        /// Observer form and reference shaping.
        #[serde(default)]
        options: AdrcOptions,
    },
    /// PID.
    Pid {
        /// Gains and limits.
        params: PidParams,
    },
}

/// Both loops, the rates and the feed-forward.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DoubleLoopConfig {
    /// Which controller this is.
    pub kind: ControllerKind,
    /// Altitude → total thrust (N).
    pub outer: LoopConfig,
    /// Speed (rad/s) → armature voltage (V).
    pub inner: LoopConfig,
    /// Add the nominal weight `m g` to the thrust demand (the known part of `f`).
    pub gravity_feedforward: bool,
    /// Inner-loop sample time, s.
    pub inner_dt_s: f64,
    /// Inner samples per outer sample.
    pub outer_every: usize,
    /// The design model.
    pub nominal: NominalModel,
}

impl DoubleLoopConfig {
    /// Gains for `kind` from `tuning`, designed on `nominal`, inner loop at `inner_dt_s`,
    /// outer loop every `outer_every` inner samples.
    pub fn new(
        kind: ControllerKind,
        tuning: Tuning,
        nominal: NominalModel,
        inner_dt_s: f64,
        outer_every: usize,
    ) -> Self {
        let outer_dt = inner_dt_s * outer_every as f64;
        let m = nominal.mass_kg;
        let f_max = nominal.max_total_thrust_n;
        let v_max = nominal.battery_v;
        let adrc = |omega_o, omega_c, b0, dt, u_max| LoopConfig::Adrc {
            params: AdrcParams {
                omega_o,
                omega_c,
                b0,
                dt,
                u_min: 0.0,
                u_max,
                rate_limit: None,
            },
            options: AdrcOptions::default(),
        };
        let pid = |kp, ki, kd, dt, tau, u_max| LoopConfig::Pid {
            params: PidParams {
                kp,
                ki,
                kd,
                dt,
                derivative_filter_tau: tau,
                u_min: 0.0,
                u_max,
            },
        };
        let (outer, inner, ff) = match (kind, tuning) {
            // Outer: closed loop (s + 1)², observer 10× faster (the top of Gao's 3–10×).
            // Inner: 20 rad/s, observer 4× faster.
            (ControllerKind::Adrc, Tuning::Default) => (
                adrc(10.0, 1.0, 1.0 / m, outer_dt, f_max),
                adrc(80.0, 20.0, nominal.speed_b0, inner_dt_s, v_max),
                true,
            ),
            // Same bandwidths by pole placement: outer (s + 1)³ on m z̈ = F, inner a PI with
            // both poles at −20 rad/s on ω̇ = b₀ U.
            (ControllerKind::Pid, Tuning::Default) => {
                let w: f64 = 1.0;
                let wi: f64 = 20.0;
                (
                    pid(
                        3.0 * w * w * m,
                        w.powi(3) * m,
                        3.0 * w * m,
                        outer_dt,
                        0.05,
                        f_max,
                    ),
                    pid(
                        2.0 * wi / nominal.speed_b0,
                        wi * wi / nominal.speed_b0,
                        0.0,
                        inner_dt_s,
                        0.0,
                        v_max,
                    ),
                    true,
                )
            }
            (ControllerKind::Adrc, Tuning::Paper) => (
                adrc(0.7, 0.25, 0.17, outer_dt, f_max),
                adrc(1.2, 0.14, 0.14, inner_dt_s, v_max),
                false,
            ),
            (ControllerKind::Pid, Tuning::Paper) => (
                pid(0.6, 0.1, 0.8, outer_dt, 5.0 * outer_dt, f_max),
                pid(0.4, 0.1, 0.4, inner_dt_s, 10.0 * inner_dt_s, v_max),
                false,
            ),
        };
        Self {
            kind,
            outer,
            inner,
            gravity_feedforward: ff,
            inner_dt_s,
            outer_every,
            nominal,
        }
    }
}

// Unboxed on purpose: one outer controller per run, read every sample.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
enum Outer {
    Adrc(Ladrc2),
    Pid(Pid),
}

#[derive(Debug, Clone)]
enum Inner {
    Adrc(Ladrc1),
    Pid(Pid),
}

/// A running double-loop controller.
#[derive(Debug, Clone)]
pub struct DoubleLoop {
    config: DoubleLoopConfig,
    outer: Outer,
    inner: [Inner; MAX_ROTORS],
    /// Only `inner[0]` is current: the others have had the same inputs and are brought up
    /// to date (copied from it) before they are next used.
    inner_shared: bool,
    omega_ref: f64,
    thrust_ref: f64,
    feedforward: f64,
}

impl DoubleLoop {
    /// Builds the loops, trimmed at hover at altitude `z0` (observers and integrators
    /// start where hover puts them, as after a take-off).
    pub fn new(config: DoubleLoopConfig, z0: f64) -> Result<Self, ControlError> {
        positive("inner_dt_s", config.inner_dt_s)?;
        positive("outer_every", config.outer_every as f64)?;
        positive("nominal.k_t_prop", config.nominal.k_t_prop)?;
        if config.nominal.rotors == 0 || config.nominal.rotors > MAX_ROTORS {
            return Err(ControlError::InvalidParameter {
                name: "nominal.rotors",
                value: config.nominal.rotors as f64,
                why: "between 1 and 8",
            });
        }
        let n = &config.nominal;
        let weight = n.mass_kg * G0;
        let feedforward = if config.gravity_feedforward {
            weight
        } else {
            0.0
        };
        let outer = match config.outer {
            LoopConfig::Adrc { params, options } => {
                let mut c = Ladrc2::with_options(params, options)?;
                // ÿ = f + b₀ (F − F_ff): at hover f = −b₀ (m g − F_ff).
                c.set_state(
                    &[z0, 0.0, -params.b0 * (weight - feedforward)],
                    weight - feedforward,
                );
                Outer::Adrc(c)
            }
            LoopConfig::Pid { params } => {
                let mut c = Pid::new(params)?;
                c.reset(z0);
                c.set_integral(weight - feedforward);
                Outer::Pid(c)
            }
        };
        let inner_one = || -> Result<Inner, ControlError> {
            Ok(match config.inner {
                LoopConfig::Adrc { params, options } => {
                    let mut c = Ladrc1::with_options(params, options)?;
                    c.set_state(
                        &[n.hover_omega, -params.b0 * n.hover_voltage],
                        n.hover_voltage,
                    );
                    Inner::Adrc(c)
                }
                LoopConfig::Pid { params } => {
                    let mut c = Pid::new(params)?;
                    c.reset(n.hover_omega);
                    c.set_integral(n.hover_voltage);
                    Inner::Pid(c)
                }
            })
        };
        let first = inner_one()?;
        let inner = std::array::from_fn(|_| first.clone());
        Ok(Self {
            omega_ref: n.hover_omega,
            thrust_ref: weight,
            feedforward,
            config,
            outer,
            inner,
            inner_shared: false,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &DoubleLoopConfig {
        &self.config
    }

    /// One outer sample: measured altitude `z`, reference `r` (m). Returns the total
    /// thrust demand, N, and sets the speed reference of every rotor.
    pub fn outer_update(&mut self, z: f64, r: f64) -> f64 {
        let ff = self.feedforward;
        let f = match &mut self.outer {
            Outer::Adrc(c) => c.update_with_feedforward(z, r, ff),
            Outer::Pid(c) => c.update_with_feedforward(z, r, ff),
        };
        self.thrust_ref = f;
        let n = &self.config.nominal;
        self.omega_ref = (f.max(0.0) / (n.rotors as f64 * n.k_t_prop)).sqrt();
        f
    }

    /// One inner sample: measured rotor speeds `omega` (rad/s) in, armature voltage
    /// commands (V) out.
    pub fn inner_update(&mut self, omega: &[f64], volts: &mut [f64]) {
        if self.inner_shared {
            let first = self.inner[0].clone();
            for c in &mut self.inner[1..] {
                c.clone_from(&first);
            }
            self.inner_shared = false;
        }
        let r = self.omega_ref;
        for ((c, w), u) in self.inner.iter_mut().zip(omega).zip(volts.iter_mut()) {
            *u = match c {
                Inner::Adrc(c) => c.update(*w, r),
                Inner::Pid(c) => c.update(*w, r),
            };
        }
    }

    /// One inner sample when every rotor measures the same speed `omega` (rad/s) and every
    /// speed controller has had the same history: runs one controller and returns the
    /// voltage command (V) for all, exactly what [`DoubleLoop::inner_update`] would give
    /// each rotor.
    pub fn inner_update_identical(&mut self, omega: f64) -> f64 {
        let r = self.omega_ref;
        self.inner_shared = true;
        match &mut self.inner[0] {
            Inner::Adrc(c) => c.update(omega, r),
            Inner::Pid(c) => c.update(omega, r),
        }
    }

    /// The current speed reference, rad/s.
    pub fn speed_reference(&self) -> f64 {
        self.omega_ref
    }

    /// The last total thrust demand, N.
    pub fn thrust_reference(&self) -> f64 {
        self.thrust_ref
    }

    /// The outer observer's state `[ẑ, ż̂, f̂]` (ADRC only).
    pub fn outer_observer(&self) -> Option<&[f64]> {
        match &self.outer {
            Outer::Adrc(c) => Some(c.observer()),
            Outer::Pid(_) => None,
        }
    }

    /// The outer ADRC's `b₀` and the part of its last `u` the observer saw, for the
    /// true-disturbance comparison (ADRC only).
    pub fn outer_observer_input(&self) -> Option<(f64, f64)> {
        match &self.outer {
            Outer::Adrc(c) => Some((c.params().b0, c.last_u() - self.feedforward)),
            Outer::Pid(_) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pair(kind: ControllerKind) -> (DoubleLoop, DoubleLoop) {
        let v = VehicleParams::preset("demonstrator").expect("preset");
        let cfg = DoubleLoopConfig::new(kind, Tuning::Default, NominalModel::of(&v), 1e-3, 10);
        let a = DoubleLoop::new(cfg.clone(), 505.0).expect("valid");
        let b = DoubleLoop::new(cfg, 505.0).expect("valid");
        (a, b)
    }

    #[test]
    fn one_shared_speed_loop_gives_every_rotor_the_same_bits() {
        for kind in [ControllerKind::Adrc, ControllerKind::Pid] {
            let (mut shared, mut each) = pair(kind);
            let hover = shared.config().nominal.hover_omega;
            let mut volts = [0.0; 4];
            for k in 0..30 {
                if k % 10 == 0 {
                    let z = 500.0 + 0.2 * (k as f64 * 1e-3).cos();
                    let fa = shared.outer_update(z, 500.0);
                    assert_eq!(fa.to_bits(), each.outer_update(z, 500.0).to_bits());
                }
                let w = hover * (1.0 + 1e-4 * (k as f64 * 0.3).sin());
                let u = shared.inner_update_identical(w);
                each.inner_update(&[w; 4], &mut volts);
                for v in volts {
                    assert_eq!(v.to_bits(), u.to_bits(), "{kind:?} at sample {k}");
                }
            }
            // Back to one loop per rotor (the rotors part): each picks up the shared history.
            let mut shared_volts = [0.0; 4];
            shared.outer_update(500.0, 500.0);
            each.outer_update(500.0, 500.0);
            let w = shared.speed_reference();
            let omega = [w, w + 0.01, w - 0.02, w + 0.03];
            for _ in 0..10 {
                shared.inner_update(&omega, &mut shared_volts);
                each.inner_update(&omega, &mut volts);
                assert_eq!(shared_volts.map(f64::to_bits), volts.map(f64::to_bits));
            }
            assert!(
                volts[3] != volts[0] && volts[0] != volts[2],
                "{kind:?} {volts:?}"
            );
        }
    }
}
