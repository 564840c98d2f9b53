//! The safety limits the rig owner checks on every sample, and the latched cutoff it
//! reports.
//!
//! The limits and their check are stand-driver's ([`Limits`], [`SafetyMonitor`]): one
//! definition for the command line and the server. The owner keeps its own latch, since it
//! also cuts off for reasons the monitor does not know (a panicking program, a lost link
//! counted in failed exchanges), and reports every cutoff as a [`Cutoff`] whose `reason` is
//! a short name (`input_current_a_limit`, `estop`...).

use serde::{Deserialize, Serialize};
pub use stand_driver::safety::Limits;
use stand_driver::safety::{self, CutoffReason, SafetyMonitor, Telemetry};

use super::Sample;

/// The limits of propeller preset `prop` on its matching motor (stand-driver's
/// [`Limits::for_preset`]), the `15x8` ones for a name it does not know.
pub fn for_prop(prop: &str) -> Limits {
    Limits::for_preset(prop).unwrap_or_default()
}

/// Checks samples against [`Limits`] with stand-driver's [`SafetyMonitor`]. The monitor
/// follows the owner's armed state (the low-voltage limit applies only while armed); the
/// latch is the owner's.
#[derive(Debug, Clone)]
pub struct LimitCheck {
    monitor: SafetyMonitor,
}

impl LimitCheck {
    /// A check against `limits`.
    pub fn new(limits: Limits) -> Self {
        Self {
            monitor: SafetyMonitor::new(limits),
        }
    }

    /// The limits in force.
    pub fn limits(&self) -> &Limits {
        self.monitor.limits()
    }

    /// The first limit `s` (read at `now_s`, any monotonic seconds) breaks, if any, with the
    /// rig `armed` or not.
    pub fn check(&mut self, now_s: f64, s: &Sample, armed: bool) -> Option<Cutoff> {
        // The owner latches; the monitor only needs the armed state for this check.
        self.monitor.clear();
        if armed {
            // Cannot fail: the monitor was just cleared.
            let _ = self.monitor.arm(now_s);
        } else {
            self.monitor.disarm();
        }
        self.monitor
            .check(now_s, &telemetry(s))
            .map(Cutoff::from_safety)
    }
}

/// The readings of `s` as the monitor takes them. The current limit is on the battery
/// (input) side: the motor current is the ESC's business, and it runs far above the input
/// current at low duty and when the motor brakes at the end of a run.
fn telemetry(s: &Sample) -> Telemetry {
    Telemetry {
        current_a: Some(s.input_current_a),
        voltage_v: Some(s.voltage_v),
        speed_rpm: Some(s.speed_rpm),
        thrust_n: Some(s.thrust_n),
        torque_nm: Some(s.torque_nm),
        temperature_c: Some(s.temperature_c),
        vibration_m_s2: None,
        esc_fault: Some(s.esc_fault_code),
    }
}

/// A latched cutoff: the motor was stopped and stays disarmed until cleared.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cutoff {
    /// Why: `estop`, `link_lost`, `panic`, `shutdown`, or `<quantity>_limit` for a limit
    /// (`input_current_a_limit`, `voltage_v_limit`, `speed_rpm_limit`, `thrust_n_limit`,
    /// `torque_nm_limit`, `temperature_c_limit`), or `esc_fault` with the firmware's fault
    /// code as the value.
    pub reason: String,
    /// The value that broke the limit (0 for an estop).
    pub value: f64,
    /// The limit (0 for an estop).
    pub limit: f64,
}

impl Cutoff {
    /// A cutoff without a measured value (estop, link loss...).
    pub fn event(reason: &str) -> Self {
        Self {
            reason: reason.to_owned(),
            value: 0.0,
            limit: 0.0,
        }
    }

    /// The cutoff of a trip of stand-driver's monitor.
    pub fn from_safety(c: safety::Cutoff) -> Self {
        let reason = match c.reason {
            CutoffReason::OverCurrent => "input_current_a_limit",
            CutoffReason::UnderVoltage | CutoffReason::OverVoltage => "voltage_v_limit",
            CutoffReason::OverSpeed => "speed_rpm_limit",
            CutoffReason::OverThrust => "thrust_n_limit",
            CutoffReason::OverTorque => "torque_nm_limit",
            CutoffReason::OverTemperature => "temperature_c_limit",
            CutoffReason::Vibration => "vibration_m_s2_limit",
            CutoffReason::LinkSilent => "link_lost",
            CutoffReason::EscFault => "esc_fault",
            CutoffReason::EmergencyStop => "estop",
        };
        Self {
            reason: reason.to_owned(),
            value: c.value,
            limit: c.limit,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Sample {
        Sample {
            thrust_n: 10.0,
            torque_nm: 0.2,
            speed_rpm: 4000.0,
            optical_speed_rpm: 4000.0,
            current_a: 10.0,
            input_current_a: 5.0,
            voltage_v: 22.0,
            temperature_c: 30.0,
            esc_fault_code: 0,
            age_s: 0.0,
        }
    }

    fn check(s: &Sample, armed: bool) -> Option<Cutoff> {
        LimitCheck::new(for_prop("15x8")).check(1.0, s, armed)
    }

    #[test]
    fn the_limits_are_stand_drivers_presets() {
        assert_eq!(for_prop("15x8"), Limits::default());
        assert_eq!(
            for_prop("21x10"),
            Limits::for_preset("21x10").expect("preset")
        );
        assert_eq!(for_prop("no-such-prop"), Limits::default());
        assert_eq!(
            LimitCheck::new(for_prop("21x10")).limits().max_speed_rpm,
            5500.0
        );
    }

    #[test]
    fn inside_the_limits_nothing_trips() {
        assert_eq!(check(&sample(), true), None);
    }

    #[test]
    fn the_current_limit_is_on_the_input_side_with_value_and_limit() {
        // A braking motor: a large motor current, a modest battery current.
        let braking = Sample {
            current_a: -150.0,
            input_current_a: -30.0,
            ..sample()
        };
        assert_eq!(check(&braking, true), None);
        let s = Sample {
            input_current_a: 90.0,
            ..sample()
        };
        let c = check(&s, true).expect("cutoff");
        assert_eq!(c.reason, "input_current_a_limit");
        assert_eq!((c.value, c.limit), (90.0, 70.0));
    }

    #[test]
    fn low_voltage_only_counts_while_armed() {
        let s = Sample {
            voltage_v: 5.0,
            ..sample()
        };
        let mut l = LimitCheck::new(for_prop("15x8"));
        assert_eq!(l.check(0.0, &s, false), None);
        assert_eq!(
            l.check(0.1, &s, true).map(|c| c.reason),
            Some("voltage_v_limit".into())
        );
        // The owner latches, not the check: it answers afresh every time.
        assert_eq!(l.check(0.2, &s, false), None);
        assert!(l.check(0.3, &s, true).is_some());
    }

    #[test]
    fn an_esc_fault_trips_with_its_code() {
        let s = Sample {
            esc_fault_code: 2, // FAULT_CODE_UNDER_VOLTAGE
            ..sample()
        };
        let c = check(&s, false).expect("cutoff");
        assert_eq!((c.reason.as_str(), c.value), ("esc_fault", 2.0));
        assert_eq!(check(&sample(), true), None);
    }

    #[test]
    fn a_nan_reading_trips() {
        let s = Sample {
            thrust_n: f64::NAN,
            ..sample()
        };
        let c = check(&s, false).expect("cutoff");
        assert_eq!(c.reason, "thrust_n_limit");
    }

    #[test]
    fn a_cutoff_serialises_as_reason_value_limit() {
        let c = Cutoff::from_safety(safety::Cutoff {
            reason: CutoffReason::OverSpeed,
            value: 11_000.0,
            limit: 10_500.0,
            at_s: 3.0,
        });
        assert_eq!(
            serde_json::to_value(&c).expect("json"),
            serde_json::json!({"reason": "speed_rpm_limit", "value": 11_000.0, "limit": 10_500.0})
        );
    }
}
