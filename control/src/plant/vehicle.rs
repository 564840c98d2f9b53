//! Vehicle presets: mass, rotors, battery and drag, with where their numbers come from.

use identify::motor::MotorParams;
use identify::propeller::Propeller;
use identify::units::RHO_STD;
use serde::{Deserialize, Serialize};

use crate::error::{ControlError, non_negative, positive};

/// The vehicle on its altitude axis (attitude level): mass, rotors, battery, drag.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct VehicleParams {
    /// Name of the preset or of the user's vehicle.
    pub name: String,
    /// Take-off mass, kg.
    pub mass_kg: f64,
    /// Number of rotors (each a motor and a propeller).
    pub rotors: usize,
    /// Motor constants (one motor; all rotors alike).
    pub motor: MotorParams,
    /// Propeller constants.
    pub propeller: Propeller,
    /// Battery open-circuit voltage, V: the limit of every armature voltage.
    pub battery_v: f64,
    /// Battery internal resistance, Ω (the bus sags by `R Σ I`).
    #[serde(default)]
    pub battery_r_ohm: f64,
    /// Vertical drag area `C_d A`, m².
    pub drag_area_m2: f64,
    /// Air density, kg/m³.
    #[serde(default = "default_rho")]
    pub rho_kg_m3: f64,
    /// Axial-inflow factor: thrust falls as `k_T ω² (1 − k_axial V/V_pitch)` with the climb
    /// speed through the air `V = ż − w` and the pitch speed `V_pitch = ω p/(2π)`. 1 means
    /// thrust vanishes at the geometric pitch speed; 0 disables the effect.
    #[serde(default = "default_k_axial")]
    pub k_axial: f64,
    /// Per-rotor factors `[k_T, k_Q]` on the propeller's constants (manufacturing spread);
    /// missing rotors are nominal.
    #[serde(default)]
    pub rotor_scale: Vec<[f64; 2]>,
}

fn default_rho() -> f64 {
    RHO_STD
}

fn default_k_axial() -> f64 {
    0.7
}

impl VehicleParams {
    /// Names of the presets.
    pub const PRESET_NAMES: [&'static str; 2] = ["demonstrator", "small-quad"];

    /// A named preset. The paper gives no vehicle numbers; these are ours:
    ///
    /// * `demonstrator`: a scaled flying-car demonstrator with four T-Motor U8 KV100 and
    ///   APC 21×10 on 12S (44.4 V). With the `identify` presets one rotor gives at most
    ///   48.2 N at 44.4 V, 193 N for four; 11.5 kg hovers at 58 % of that (a usual
    ///   margin for a multirotor). A 25–30 kg vehicle cannot hover on this motor and
    ///   propeller. Drag area 0.30 m²: ≈ 0.3 m² of frame, arms and body seen from above
    ///   with C_d ≈ 1 (flat plate).
    /// * `small-quad`: a 4 kg quad with four T-Motor AT4125 KV540 and APC 15×8 on 6S
    ///   (22.2 V): 56 N at most per rotor, so it hovers at 17.5 % of its maximum thrust
    ///   (heavily over-powered, as the AT4125 is rated for ~3 kg per rotor). Drag area
    ///   0.06 m².
    pub fn preset(name: &str) -> Result<Self, ControlError> {
        let unknown = || ControlError::Unknown {
            kind: "vehicle preset",
            name: name.to_owned(),
            known: Self::PRESET_NAMES.join(", "),
        };
        let (mass, motor, prop, battery, drag) = match name {
            "demonstrator" => (11.5, "u8-kv100", "21x10", 44.4, 0.30),
            "small-quad" => (4.0, "at4125-540kv", "15x8", 22.2, 0.06),
            _ => return Err(unknown()),
        };
        Ok(Self {
            name: name.to_owned(),
            mass_kg: mass,
            rotors: 4,
            motor: MotorParams::preset(motor).ok_or_else(unknown)?,
            propeller: Propeller::preset(prop).ok_or_else(unknown)?,
            battery_v: battery,
            battery_r_ohm: 0.0,
            drag_area_m2: drag,
            rho_kg_m3: RHO_STD,
            k_axial: default_k_axial(),
            rotor_scale: Vec::new(),
        })
    }

    /// The same vehicle with an identified propeller of a parameter file, and its motor when
    /// the file has a complete motor model (else the vehicle keeps its own motor; the
    /// reason is [`identify::params::MotorConstants::model`]'s error).
    pub fn with_identified(
        mut self,
        p: &identify::params::PropellerParams,
    ) -> Result<Self, ControlError> {
        self.propeller = p.propeller.clone();
        if let Some(Ok(m)) = p.motor.as_ref().map(|m| m.model()) {
            self.motor = m;
        }
        self.validate()?;
        Ok(self)
    }

    /// Checks that every number is physical.
    pub fn validate(&self) -> Result<(), ControlError> {
        positive("mass_kg", self.mass_kg)?;
        positive("rotors", self.rotors as f64)?;
        positive("battery_v", self.battery_v)?;
        non_negative("battery_r_ohm", self.battery_r_ohm)?;
        non_negative("drag_area_m2", self.drag_area_m2)?;
        positive("rho_kg_m3", self.rho_kg_m3)?;
        non_negative("k_axial", self.k_axial)?;
        positive("propeller.k_t", self.propeller.k_t)?;
        non_negative("propeller.k_q", self.propeller.k_q)?;
        positive("propeller.pitch_m", self.propeller.pitch_m)?;
        let m = &self.motor;
        positive("motor.r_a", m.r_a)?;
        positive("motor.l_a", m.l_a)?;
        positive("motor.k_e", m.k_e)?;
        positive("motor.k_t", m.k_t)?;
        positive("motor.j", m.j)?;
        non_negative("motor.b", m.b)?;
        non_negative("motor.t_f", m.t_f)?;
        Ok(())
    }

    /// Hover thrust per rotor, N.
    pub fn hover_thrust_per_rotor_n(&self) -> f64 {
        self.mass_kg * identify::units::G0 / self.rotors as f64
    }

    /// Static thrust per rotor at full battery voltage, N.
    pub fn max_thrust_per_rotor_n(&self) -> f64 {
        let (w, _) = self.motor.steady_state(self.battery_v, self.propeller.k_q);
        self.propeller.thrust(w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_hover_where_documented() {
        let d = VehicleParams::preset("demonstrator").expect("preset");
        let f = d.hover_thrust_per_rotor_n() / d.max_thrust_per_rotor_n();
        assert!((0.55..0.62).contains(&f), "demonstrator hovers at {f}");
        let s = VehicleParams::preset("small-quad").expect("preset");
        let f = s.hover_thrust_per_rotor_n() / s.max_thrust_per_rotor_n();
        assert!((0.15..0.2).contains(&f), "small quad hovers at {f}");
        assert!(VehicleParams::preset("nope").is_err());
    }
}
