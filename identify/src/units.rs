//! Unit conversions for the edges (files, plots, telemetry). Inside, everything is SI.

use std::f64::consts::PI;

/// Standard gravity, m/s² (also the definition of gram-force and kilogram-force).
pub const G0: f64 = 9.806_65;
/// Newtons in one gram-force.
pub const N_PER_GF: f64 = G0 * 1e-3;
/// Newtons in one kilogram-force.
pub const N_PER_KGF: f64 = G0;
/// Newtons in one pound-force.
pub const N_PER_LBF: f64 = 4.448_221_615_260_5;
/// Newton-metres in one inch-pound-force.
pub const NM_PER_INLBF: f64 = 0.112_984_829_027_616_7;
/// Metres in one inch.
pub const M_PER_INCH: f64 = 0.0254;
/// Watts in one mechanical horsepower.
pub const W_PER_HP: f64 = 745.699_871_582_270_2;
/// Sea-level standard air density, kg/m³.
pub const RHO_STD: f64 = 1.225;
/// Specific gas constant of dry air, J/(kg·K).
pub const R_AIR: f64 = 287.058;

/// r/min → rad/s.
pub fn rpm_to_rad_s(rpm: f64) -> f64 {
    rpm * PI / 30.0
}

/// rad/s → r/min.
pub fn rad_s_to_rpm(omega: f64) -> f64 {
    omega * 30.0 / PI
}

/// A coefficient per (r/min)² → per (rad/s)² (e.g. `C_th` → `k_T`).
pub fn per_rpm2_to_per_rad_s2(c: f64) -> f64 {
    c * (30.0 / PI).powi(2)
}

/// A coefficient per (rad/s)² → per (r/min)².
pub fn per_rad_s2_to_per_rpm2(k: f64) -> f64 {
    k * (PI / 30.0).powi(2)
}

/// Motor velocity constant Kv (r/min per volt) → back-EMF constant K_e (V·s/rad), with
/// the convention that the back-EMF is the same voltage the Kv was measured in
/// (`K_e = 60 / (2π Kv)`). For a sinusoidal (FOC) motor with Kv quoted against the
/// line-to-line peak and torque against phase-current amplitude, multiply by √3/2.
pub fn kv_to_ke(kv_rpm_per_v: f64) -> f64 {
    60.0 / (2.0 * PI * kv_rpm_per_v)
}

/// K_e (V·s/rad) → Kv (r/min per volt), inverse of [`kv_to_ke`].
pub fn ke_to_kv(ke: f64) -> f64 {
    60.0 / (2.0 * PI * ke)
}

/// Air density of dry air from pressure (Pa) and temperature (°C), ideal gas.
pub fn air_density(pressure_pa: f64, temperature_c: f64) -> f64 {
    pressure_pa / (R_AIR * (temperature_c + 273.15))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpm_round_trip() {
        assert!((rad_s_to_rpm(rpm_to_rad_s(1234.5)) - 1234.5).abs() < 1e-9);
        assert!((rpm_to_rad_s(30.0) - PI).abs() < 1e-12);
    }

    #[test]
    fn c_th_conversion_matches_reference_factor() {
        // reference-values.md: per (rad/s)² multiply by (30/π)² ≈ 91.19
        assert!((per_rpm2_to_per_rad_s2(1.0) - 91.189).abs() < 1e-3);
        let c = 6.9225e-7;
        assert!((per_rad_s2_to_per_rpm2(per_rpm2_to_per_rad_s2(c)) - c).abs() < 1e-20);
    }

    #[test]
    fn standard_atmosphere_density() {
        let rho = air_density(101_325.0, 15.0);
        assert!((rho - 1.225).abs() < 1e-3, "{rho}");
    }

    #[test]
    fn kv_ke_inverse() {
        assert!((ke_to_kv(kv_to_ke(540.0)) - 540.0).abs() < 1e-9);
        assert!((kv_to_ke(100.0) - 0.0955).abs() < 1e-4);
    }
}
