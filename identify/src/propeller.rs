//! The static propeller of paper eq. 21: `F = k_T ω²`, `Q = k_Q ω²`.
//!
//! Inside, the constants are per (rad/s)²: `k_t` in N/(rad/s)², `k_q` in N·m/(rad/s)².
//! The paper's `C_th` (N/(r/min)²) and the dimensionless `C_T`, `C_Q`, `C_P` are derived
//! at the edges.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use crate::units::{M_PER_INCH, per_rad_s2_to_per_rpm2, per_rpm2_to_per_rad_s2};

/// A fixed-pitch propeller with quadratic static thrust and drag torque.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Propeller {
    /// Name as sold, e.g. `15x8`.
    pub name: String,
    /// Diameter, m.
    pub diameter_m: f64,
    /// Geometric pitch, m.
    pub pitch_m: f64,
    /// Thrust constant `k_T`, N/(rad/s)².
    pub k_t: f64,
    /// Drag-torque constant `k_Q`, N·m/(rad/s)².
    pub k_q: f64,
}

impl Propeller {
    /// A propeller from the paper's constants: `c_th` in N/(r/min)², `c_q` in N·m/(r/min)².
    pub fn from_rpm_constants(
        name: &str,
        diameter_m: f64,
        pitch_m: f64,
        c_th_rpm: f64,
        c_q_rpm: f64,
    ) -> Self {
        Self {
            name: name.to_owned(),
            diameter_m,
            pitch_m,
            k_t: per_rpm2_to_per_rad_s2(c_th_rpm),
            k_q: per_rpm2_to_per_rad_s2(c_q_rpm),
        }
    }

    /// The built-in presets, grounded in `shared/data` (see [`Propeller::preset`]).
    pub const PRESET_NAMES: [&'static str; 2] = ["15x8", "21x10"];

    /// A named preset.
    ///
    /// * `15x8`: APC 15×8 measured on a T-Motor AT4125 (T-Motor's published table):
    ///   `C_th` = 6.9225e-7 N/(r/min)², `C_q` = 1.558e-8 N·m/(r/min)².
    /// * `21x10`: APC 21×10W, static rows ≤ 7000 r/min of APC's PER3 file (predicted, the
    ///   only public 21×10 data): `C_th` = 2.8418e-6 N/(r/min)², `C_q` = 9.262e-8 N·m/(r/min)².
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "15x8" => Some(Self::from_rpm_constants(
                "15x8",
                15.0 * M_PER_INCH,
                8.0 * M_PER_INCH,
                6.9225e-7,
                1.558e-8,
            )),
            "21x10" => Some(Self::from_rpm_constants(
                "21x10",
                21.0 * M_PER_INCH,
                10.0 * M_PER_INCH,
                2.8418e-6,
                9.262e-8,
            )),
            _ => None,
        }
    }

    /// Thrust, N, at shaft speed `omega` (rad/s). Odd in ω (reversing blows the other way).
    pub fn thrust(&self, omega: f64) -> f64 {
        self.k_t * omega * omega.abs()
    }

    /// Drag torque, N·m, opposing rotation at shaft speed `omega` (rad/s).
    pub fn torque(&self, omega: f64) -> f64 {
        self.k_q * omega * omega.abs()
    }

    /// Shaft speed (rad/s) that gives thrust `thrust_n` (≥ 0): `ω = sqrt(F / k_T)`.
    pub fn speed_for_thrust(&self, thrust_n: f64) -> f64 {
        (thrust_n.max(0.0) / self.k_t).sqrt()
    }

    /// Aerodynamic power, W, absorbed at `omega` (rad/s): `P = Q ω`.
    pub fn power(&self, omega: f64) -> f64 {
        self.torque(omega) * omega
    }

    /// The paper's `C_th`, N/(r/min)².
    pub fn c_th_rpm(&self) -> f64 {
        per_rad_s2_to_per_rpm2(self.k_t)
    }

    /// `C_q`, N·m/(r/min)².
    pub fn c_q_rpm(&self) -> f64 {
        per_rad_s2_to_per_rpm2(self.k_q)
    }

    /// Dimensionless thrust coefficient `C_T = F / (ρ n² D⁴)`, n in rev/s.
    pub fn ct(&self, rho: f64) -> f64 {
        // F = k_t ω² = k_t (2π n)²  →  C_T = k_t 4π² / (ρ D⁴)
        self.k_t * 4.0 * PI * PI / (rho * self.diameter_m.powi(4))
    }

    /// Dimensionless torque coefficient `C_Q = Q / (ρ n² D⁵)`, n in rev/s.
    pub fn cq(&self, rho: f64) -> f64 {
        self.k_q * 4.0 * PI * PI / (rho * self.diameter_m.powi(5))
    }

    /// Dimensionless power coefficient `C_P = 2π C_Q`.
    pub fn cp(&self, rho: f64) -> f64 {
        2.0 * PI * self.cq(rho)
    }

    /// Static figure of merit `FM = C_T^{3/2} / (√2 C_P)`: ideal (momentum-theory) hover
    /// power over the real power. Between 0 and 1; good propellers reach 0.6–0.8.
    pub fn figure_of_merit(&self, rho: f64) -> f64 {
        figure_of_merit(self.ct(rho), self.cp(rho))
    }
}

/// Static figure of merit from `C_T` and `C_P`: `C_T^{3/2} / (√2 C_P)`.
pub fn figure_of_merit(ct: f64, cp: f64) -> f64 {
    ct.max(0.0).powf(1.5) / (std::f64::consts::SQRT_2 * cp)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::units::{RHO_STD, rpm_to_rad_s};

    #[test]
    fn paper_constant_round_trips() {
        let p = Propeller::preset("15x8").expect("preset");
        assert!((p.c_th_rpm() - 6.9225e-7).abs() < 1e-18);
        // F = C_th n² with n in r/min is the same as k_t ω² with ω in rad/s.
        let n = 6000.0;
        let f = p.thrust(rpm_to_rad_s(n));
        assert!((f - 6.9225e-7 * n * n).abs() < 1e-9 * f);
    }

    #[test]
    fn static_ct_is_in_the_apc_range() {
        for name in Propeller::PRESET_NAMES {
            let p = Propeller::preset(name).expect("preset");
            let ct = p.ct(RHO_STD);
            assert!((0.08..=0.12).contains(&ct), "{name}: C_T = {ct}");
            let fm = p.figure_of_merit(RHO_STD);
            assert!((0.3..0.9).contains(&fm), "{name}: FM = {fm}");
        }
    }

    #[test]
    fn matches_apc_per3_ct_for_21x10() {
        // PER3_21x10W.dat static rows run from Ct = 0.0979 at 1000 r/min upwards (C_T rises
        // with Reynolds number); the fit through ≤ 7000 r/min is weighted to the top.
        let p = Propeller::preset("21x10").expect("preset");
        let ct = p.ct(RHO_STD);
        assert!((0.0979..0.11).contains(&ct), "{ct}");
    }

    #[test]
    fn speed_for_thrust_inverts_thrust() {
        let p = Propeller::preset("21x10").expect("preset");
        let w = p.speed_for_thrust(40.0);
        assert!((p.thrust(w) - 40.0).abs() < 1e-9);
        assert_eq!(p.speed_for_thrust(-1.0), 0.0);
    }
}
