//! The plant: the vehicle's altitude axis driven by its rotors.
//!
//! ```text
//! m z̈ = Σ F_i − m g + d₃,   d₃ = ½ ρ C_d A (w − ż)|w − ż|           (paper eq. 13 with g)
//! F_i = k_T ω_i² (1 − k_axial (ż − w)/V_pitch,i),  V_pitch,i = ω_i p / 2π  (axial inflow)
//! ```
//!
//! Attitude is level (cos φ cos θ = 1). Each rotor is the armature-voltage motor of
//! `identify::motor` loaded by its propeller's torque, advanced with the exact-ZOH
//! [`DiscreteMotor`]; the armature voltage is clamped to `[0, U_bus]`, the battery voltage
//! less the sag `R_bat Σ I`. The vehicle is advanced with the acceleration held over the
//! step (exact for that acceleration), and the ground (z = 0) stops a descent.

mod vehicle;

pub use vehicle::VehicleParams;

use identify::motor::{DiscreteMotor, MotorState};
use identify::units::G0;
use std::f64::consts::PI;

use crate::error::{ControlError, positive};

/// The most rotors a [`Plant`] holds (fixed storage, no allocation in the loop).
pub const MAX_ROTORS: usize = 8;

/// Full state and the last step's outputs.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlantState {
    /// Altitude, m.
    pub z: f64,
    /// Vertical speed, m/s.
    pub vz: f64,
    /// Motor states.
    pub motors: [MotorState; MAX_ROTORS],
}

/// The vehicle and its rotors, integrated at a fixed step.
#[derive(Debug, Clone)]
pub struct Plant {
    params: VehicleParams,
    motor: DiscreteMotor,
    dt: f64,
    state: PlantState,
    /// Thrust constant of each rotor's propeller, N/(rad/s)².
    k_t: [f64; MAX_ROTORS],
    /// Drag-torque constant of each rotor's propeller, N·m/(rad/s)².
    k_q: [f64; MAX_ROTORS],
    /// Armature voltage applied over the last step, per rotor, V.
    applied_v: [f64; MAX_ROTORS],
    /// Bus voltage over the last step, V.
    bus_v: f64,
    /// Every rotor has the same propeller and the same state: a step with one voltage for
    /// all advances one motor and copies it (bit-for-bit what stepping each would give).
    /// Cleared for good by the first step with unequal voltages.
    uniform: bool,
}

impl Plant {
    /// A plant integrated at step `dt` (s), at altitude `z0` (m), at rest, with every rotor
    /// spinning at hover speed (so a run can start in the air).
    pub fn new(params: VehicleParams, dt: f64, z0: f64) -> Result<Self, ControlError> {
        params.validate()?;
        positive("dt", dt)?;
        if params.rotors > MAX_ROTORS {
            return Err(ControlError::InvalidParameter {
                name: "rotors",
                value: params.rotors as f64,
                why: "at most 8",
            });
        }
        let motor = DiscreteMotor::new(params.motor.clone(), dt);
        let mut state = PlantState {
            z: z0,
            ..PlantState::default()
        };
        let mut k_t = [0.0; MAX_ROTORS];
        let mut k_q = [0.0; MAX_ROTORS];
        for i in 0..params.rotors {
            let [st, sq] = params.rotor_scale.get(i).copied().unwrap_or([1.0, 1.0]);
            positive("rotor_scale (k_t)", st)?;
            positive("rotor_scale (k_q)", sq)?;
            k_t[i] = params.propeller.k_t * st;
            k_q[i] = params.propeller.k_q * sq;
            // Each rotor at the speed that gives its share of the weight.
            let w = (params.hover_thrust_per_rotor_n() / k_t[i]).sqrt();
            let p = &params.motor;
            let current = (k_q[i] * w * w + p.b * w + p.friction(w)) / p.k_t;
            state.motors[i] = MotorState { current, omega: w };
        }
        let n = params.rotors;
        let uniform =
            k_t[..n].iter().all(|&k| k == k_t[0]) && k_q[..n].iter().all(|&k| k == k_q[0]);
        Ok(Self {
            uniform,
            k_t,
            k_q,
            bus_v: params.battery_v,
            params,
            motor,
            dt,
            state,
            applied_v: [0.0; MAX_ROTORS],
        })
    }

    /// The vehicle.
    pub fn params(&self) -> &VehicleParams {
        &self.params
    }

    /// The integration step, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The state.
    pub fn state(&self) -> &PlantState {
        &self.state
    }

    /// The bus voltage over the last step, V (the limit of the armature voltages).
    pub fn bus_voltage(&self) -> f64 {
        self.bus_v
    }

    /// True while every rotor has the same propeller and the same state (so one speed
    /// measurement and one voltage command stand for all of them).
    pub fn rotors_identical(&self) -> bool {
        self.uniform
    }

    /// The armature voltages applied over the last step, V.
    pub fn applied_voltages(&self) -> &[f64] {
        &self.applied_v[..self.params.rotors]
    }

    /// Thrust of rotor `i` at speed `omega` with climb speed through the air `v_rel = ż − w`.
    pub fn rotor_thrust(&self, i: usize, omega: f64, v_rel: f64) -> f64 {
        let k_t = self.k_t[i];
        let w = omega.max(0.0);
        // k_T ω² (1 − k V/(ω p/2π)) = k_T ω² − k_T k ω V 2π/p; thrust stays ≥ 0.
        let drop = self.params.k_axial * k_t * w * v_rel * 2.0 * PI / self.params.propeller.pitch_m;
        (k_t * w * w - drop).max(0.0)
    }

    /// Total rotor thrust now, N, in wind `w` (m/s, upwards).
    pub fn total_thrust(&self, wind: f64) -> f64 {
        let v_rel = self.state.vz - wind;
        let n = self.params.rotors;
        if self.uniform {
            // The same additions as below, of one value.
            // The additions of the sum below, of one value (≥ 0, so the start at +0 or −0
            // makes no difference).
            let f = self.rotor_thrust(0, self.state.motors[0].omega, v_rel);
            let mut total = 0.0;
            for _ in 0..n {
                total += f;
            }
            return total;
        }
        self.state.motors[..n]
            .iter()
            .enumerate()
            .map(|(i, m)| self.rotor_thrust(i, m.omega, v_rel))
            .sum()
    }

    /// Vertical drag force d₃ now, N, in wind `w` (m/s, upwards).
    pub fn drag(&self, wind: f64) -> f64 {
        let rel = wind - self.state.vz;
        0.5 * self.params.rho_kg_m3 * self.params.drag_area_m2 * rel * rel.abs()
    }

    /// Vertical acceleration now, m/s², in wind `w`.
    pub fn acceleration(&self, wind: f64) -> f64 {
        (self.total_thrust(wind) + self.drag(wind)) / self.params.mass_kg - G0
    }

    /// Advances one step with armature voltage commands `u` (V, one per rotor; clamped to
    /// `[0, U_bus]`) and vertical wind `wind` (m/s) held over the step. Returns the
    /// electrical power drawn from the bus, W.
    pub fn step(&mut self, u: &[f64], wind: f64) -> f64 {
        let volts = |i: usize| u.get(i).copied().unwrap_or(0.0);
        let first = volts(0).to_bits();
        let same = (1..self.params.rotors).all(|i| volts(i).to_bits() == first);
        self.advance(volts, same, wind)
    }

    /// [`Plant::step`] with the same voltage command `u` (V) on every rotor.
    pub fn step_identical(&mut self, u: f64, wind: f64) -> f64 {
        self.advance(|_| u, true, wind)
    }

    /// One step with command `u(i)` on rotor `i`; `same`: every command is the same.
    fn advance(&mut self, u: impl Fn(usize) -> f64, same: bool, wind: f64) -> f64 {
        let n = self.params.rotors;
        let total_current: f64 = self.state.motors[..n].iter().map(|m| m.current).sum();
        self.bus_v =
            (self.params.battery_v - self.params.battery_r_ohm * total_current.max(0.0)).max(0.0);
        let acc = self.acceleration(wind);
        let mut power = 0.0;
        if self.uniform && same {
            // One motor stands for all: the same operations on the same numbers.
            let ua = u(0).clamp(0.0, self.bus_v);
            let before = self.state.motors[0].current;
            let k_q = self.k_q[0];
            self.motor
                .step(&mut self.state.motors[0], ua, |w| k_q * w * w.abs());
            let after = self.state.motors[0];
            let p = ua * 0.5 * (before + after.current);
            for i in 0..n {
                self.applied_v[i] = ua;
                self.state.motors[i] = after;
                power += p;
            }
        } else {
            self.uniform = false;
            for i in 0..n {
                let ua = u(i).clamp(0.0, self.bus_v);
                self.applied_v[i] = ua;
                let before = self.state.motors[i].current;
                let k_q = self.k_q[i];
                self.motor
                    .step(&mut self.state.motors[i], ua, |w| k_q * w * w.abs());
                power += ua * 0.5 * (before + self.state.motors[i].current);
            }
        }
        self.advance_vehicle(acc);
        power
    }

    /// Altitude and vertical speed under acceleration `acc` held over the step; the ground
    /// stops a descent.
    fn advance_vehicle(&mut self, acc: f64) {
        let s = &mut self.state;
        s.z += s.vz * self.dt + 0.5 * acc * self.dt * self.dt;
        s.vz += acc * self.dt;
        if s.z <= 0.0 {
            s.z = 0.0;
            s.vz = s.vz.max(0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_in_hover_equilibrium() {
        let v = VehicleParams::preset("demonstrator").expect("preset");
        let p = Plant::new(v, 1e-3, 100.0).expect("valid");
        assert!(p.acceleration(0.0).abs() < 1e-9, "{}", p.acceleration(0.0));
    }

    #[test]
    fn an_updraft_lifts_through_drag_and_inflow() {
        let v = VehicleParams::preset("demonstrator").expect("preset");
        let p = Plant::new(v.clone(), 1e-3, 100.0).expect("valid");
        assert!(p.drag(3.0) > 0.0 && p.drag(-3.0) < 0.0);
        assert!(p.total_thrust(3.0) > p.total_thrust(0.0));
        // Without inflow effect only drag remains: ½ρC_dA w².
        let mut calm = v;
        calm.k_axial = 0.0;
        let q = Plant::new(calm, 1e-3, 100.0).expect("valid");
        let want = 0.5 * 1.225 * 0.30 * 9.0 / 11.5;
        assert!((q.acceleration(3.0) - want).abs() < 1e-9);
    }

    #[test]
    fn identical_rotors_step_as_one_bit_for_bit() {
        let v = VehicleParams::preset("demonstrator").expect("preset");
        let mut shared = Plant::new(v.clone(), 1e-3, 100.0).expect("valid");
        let mut each = Plant::new(v.clone(), 1e-3, 100.0).expect("valid");
        assert!(shared.rotors_identical());
        // The per-rotor path, on the same rotors.
        each.uniform = false;
        for k in 0..3000 {
            let u = 30.0 + 20.0 * (k as f64 * 1e-2).sin(); // into the battery limit too
            let wind = if k > 1000 { 4.0 } else { 0.0 };
            let p_shared = shared.step_identical(u, wind);
            let p_each = each.step(&[u; 4], wind);
            assert_eq!(p_shared.to_bits(), p_each.to_bits(), "power at step {k}");
            assert_eq!(shared.state(), each.state(), "state at step {k}");
            assert_eq!(shared.applied_voltages(), each.applied_voltages());
            assert_eq!(
                shared.acceleration(wind).to_bits(),
                each.acceleration(wind).to_bits()
            );
        }
        assert!(shared.rotors_identical());
        // Unequal commands end the sharing for good, and the rotors part.
        shared.step(&[30.0, 31.0, 30.0, 30.0], 0.0);
        shared.step(&[30.0; 4], 0.0);
        assert!(!shared.rotors_identical());
        assert_ne!(shared.state().motors[0], shared.state().motors[1]);
        // Rotors with different propellers never share.
        let mut spread = v;
        spread.rotor_scale = vec![[1.0, 1.0], [1.02, 1.0]];
        let p = Plant::new(spread, 1e-3, 100.0).expect("valid");
        assert!(!p.rotors_identical());
    }

    #[test]
    fn armature_voltage_is_limited_by_the_battery_and_the_ground_holds() {
        let v = VehicleParams::preset("small-quad").expect("preset");
        let mut p = Plant::new(v, 1e-3, 0.0).expect("valid");
        p.step(&[100.0, 100.0, -5.0, 10.0], 0.0);
        assert_eq!(p.applied_voltages(), &[22.2, 22.2, 0.0, 10.0]);
        let mut p = Plant::new(
            VehicleParams::preset("small-quad").expect("preset"),
            1e-3,
            0.0,
        )
        .expect("valid");
        for _ in 0..100 {
            p.step(&[0.0; 4], 0.0);
        }
        assert_eq!(p.state().z, 0.0);
        assert!(p.state().vz >= 0.0);
    }
}
