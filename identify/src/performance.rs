//! Power and efficiency of a propulsion unit, with the meanings RCbenchmark gives them
//! (their software derives the same columns from the same measurements):
//!
//! * electrical power `P_e = V_bat · I_bat` (battery side: ESC and motor together), W;
//! * mechanical power `P_m = Q · ω` (shaft torque times mechanical speed), W;
//! * motor efficiency `P_m / P_e` (RCbenchmark's `Motor Efficiency (%)`: motor and ESC);
//! * propeller efficiency `F / P_m` (RCbenchmark's `Propeller Mech. Efficiency (gf/W)`);
//! * overall efficiency `F / P_e` (RCbenchmark's `Overall Efficiency (gf/W)`).
//!
//! Inside, efficiencies are fractions and N/W; gf/W and % appear only at the edges
//! ([`N_PER_GF`](crate::units::N_PER_GF)). This module is the one definition: the run-file
//! writer (`stand_driver::runfile`) and the report use it.

use serde::{Deserialize, Serialize};

use crate::dataset::{Dataset, Point};

/// Below this power (W) a ratio is noise: a stopped motor draws a few hundred mW of
/// electronics and its current reading is mostly offset.
pub const MIN_POWER_W: f64 = 0.5;

/// Electrical power, W, from voltage (V) and current (A).
pub fn electrical_power(voltage_v: f64, current_a: f64) -> f64 {
    voltage_v * current_a
}

/// Mechanical (shaft) power, W, from torque (N·m) and mechanical speed (rad/s).
pub fn mechanical_power(torque_nm: f64, speed_rad_s: f64) -> f64 {
    torque_nm * speed_rad_s
}

/// The three efficiencies of one operating point; `None` where the power they divide by
/// is unknown or below [`MIN_POWER_W`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Efficiencies {
    /// Motor (and ESC) efficiency `P_m / P_e`, fraction.
    pub motor: Option<f64>,
    /// Propeller efficiency `F / P_m`, N/W.
    pub propeller_n_per_w: Option<f64>,
    /// Overall efficiency `F / P_e`, N/W.
    pub overall_n_per_w: Option<f64>,
}

impl Efficiencies {
    /// From thrust (N), electrical power (W) and mechanical power (W), any of them absent.
    pub fn new(
        thrust_n: Option<f64>,
        electrical_w: Option<f64>,
        mechanical_w: Option<f64>,
    ) -> Self {
        let ratio = |num: Option<f64>, den: Option<f64>| match (num, den) {
            (Some(n), Some(d)) if d > MIN_POWER_W && n.is_finite() && d.is_finite() => Some(n / d),
            _ => None,
        };
        Self {
            motor: ratio(mechanical_w, electrical_w),
            propeller_n_per_w: ratio(thrust_n, mechanical_w),
            overall_n_per_w: ratio(thrust_n, electrical_w),
        }
    }
}

/// Thrust, power and efficiency of one steady-state point, for plots and tables.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Performance {
    /// Step index.
    pub step: usize,
    /// Command normalised to 0–1 ([`Point::command`]).
    pub command: Option<f64>,
    /// Mechanical speed, rad/s.
    pub speed_rad_s: f64,
    /// Thrust, N.
    pub thrust_n: Option<f64>,
    /// Torque, N·m.
    pub torque_nm: Option<f64>,
    /// Electrical (battery-side) power, W.
    pub electrical_power_w: Option<f64>,
    /// Mechanical power, W.
    pub mechanical_power_w: Option<f64>,
    /// The efficiencies.
    pub efficiency: Efficiencies,
}

impl Performance {
    /// The performance of `p`.
    pub fn of(p: &Point) -> Self {
        let electrical_power_w = match (p.battery_voltage_v, p.battery_current_a) {
            (Some(v), Some(i)) => Some(electrical_power(v, i)),
            _ => None,
        };
        let mechanical_power_w = p.torque_nm.map(|q| mechanical_power(q, p.speed_rad_s));
        Self {
            step: p.step,
            command: p.command(),
            speed_rad_s: p.speed_rad_s,
            thrust_n: p.thrust_n,
            torque_nm: p.torque_nm,
            electrical_power_w,
            mechanical_power_w,
            efficiency: Efficiencies::new(p.thrust_n, electrical_power_w, mechanical_power_w),
        }
    }
}

/// The performance of every point of `ds`, in its order.
pub fn of_dataset(ds: &Dataset) -> Vec<Performance> {
    ds.points.iter().map(Performance::of).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn efficiencies_follow_rcbenchmarks_definitions() {
        // The first row of the RCbenchmark 1520 log: 15.17 gf, `Electrical Power (W)` 5.539 W,
        // `Overall Efficiency (gf/W)` 2.7408 (their columns come from instants a few
        // milliseconds apart, so the ratio agrees to 0.1 %).
        let f = 15.171_654_199_725_802 * crate::units::N_PER_GF;
        let e = Efficiencies::new(Some(f), Some(5.538_871_806_110_033), None);
        let gf_per_w = e.overall_n_per_w.expect("overall") / crate::units::N_PER_GF;
        assert!(
            (gf_per_w / 2.740_760_401_962_828_7 - 1.0).abs() < 1e-3,
            "{gf_per_w}"
        );
        assert_eq!(e.motor, None);
        let e = Efficiencies::new(Some(10.0), Some(200.0), Some(150.0));
        assert_eq!(e.motor, Some(0.75));
        assert_eq!(e.propeller_n_per_w, Some(10.0 / 150.0));
    }

    #[test]
    fn no_ratio_of_noise() {
        let e = Efficiencies::new(Some(0.01), Some(0.2), Some(-0.1));
        assert_eq!(e, Efficiencies::default());
        let e = Efficiencies::new(Some(f64::NAN), Some(10.0), Some(f64::INFINITY));
        assert_eq!(e, Efficiencies::default());
    }
}
