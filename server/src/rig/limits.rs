//! Safety limits checked on every sample by the rig owner, and the latched cutoff they raise.

use serde::{Deserialize, Serialize};

use super::Sample;

/// Limits beyond which the rig owner cuts the motor and latches a cutoff.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Limits {
    /// Largest thrust magnitude, N.
    pub max_thrust_n: f64,
    /// Largest speed, r/min.
    pub max_speed_rpm: f64,
    /// Largest motor current, A.
    pub max_current_a: f64,
    /// Largest motor or ESC temperature, °C.
    pub max_temperature_c: f64,
    /// Lowest supply voltage while the motor is driven, V.
    pub min_voltage_v: f64,
}

impl Limits {
    /// Limits suited to the given propeller preset on its matching motor (about 1.5× the
    /// full-throttle figures of the preset, so a sweep to 100 % duty stays inside).
    pub fn for_prop(prop: &str) -> Self {
        match prop {
            "21x10" => Self {
                max_thrust_n: 200.0,
                max_speed_rpm: 6500.0,
                max_current_a: 80.0,
                max_temperature_c: 80.0,
                min_voltage_v: 36.0,
            },
            _ => Self {
                max_thrust_n: 90.0,
                max_speed_rpm: 13000.0,
                max_current_a: 120.0,
                max_temperature_c: 80.0,
                min_voltage_v: 18.0,
            },
        }
    }

    /// The first limit `s` breaks, if any. The voltage limit applies only while driven
    /// (`duty > 0`), since an idle supply reading is not a brown-out.
    pub fn check(&self, s: &Sample, duty: f64) -> Option<Cutoff> {
        let checks = [
            ("thrust_n", s.thrust_n.abs(), self.max_thrust_n, true),
            ("speed_rpm", s.speed_rpm.abs(), self.max_speed_rpm, true),
            ("current_a", s.current_a.abs(), self.max_current_a, true),
            (
                "temperature_c",
                s.temperature_c,
                self.max_temperature_c,
                true,
            ),
            ("voltage_v", s.voltage_v, self.min_voltage_v, false),
        ];
        for (name, value, limit, is_max) in checks {
            let broken = if is_max {
                value > limit
            } else {
                duty > 0.0 && value < limit
            };
            if broken || !value.is_finite() {
                return Some(Cutoff {
                    reason: format!("{name}_limit"),
                    value,
                    limit,
                });
            }
        }
        None
    }
}

/// A latched cutoff: the motor was stopped and stays disarmed until cleared.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cutoff {
    /// Why: `estop`, `link_lost`, `<quantity>_limit`, `panic`, `shutdown`.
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
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Sample {
        Sample {
            thrust_n: 10.0,
            torque_nm: 0.2,
            speed_rpm: 4000.0,
            current_a: 10.0,
            voltage_v: 22.0,
            temperature_c: 30.0,
        }
    }

    #[test]
    fn inside_the_limits_nothing_trips() {
        assert_eq!(Limits::for_prop("15x8").check(&sample(), 0.5), None);
    }

    #[test]
    fn over_current_trips_with_value_and_limit() {
        let s = Sample {
            current_a: 150.0,
            ..sample()
        };
        let c = Limits::for_prop("15x8").check(&s, 0.5).expect("cutoff");
        assert_eq!(c.reason, "current_a_limit");
        assert_eq!(c.value, 150.0);
        assert_eq!(c.limit, 120.0);
    }

    #[test]
    fn low_voltage_only_counts_while_driven() {
        let s = Sample {
            voltage_v: 5.0,
            ..sample()
        };
        let l = Limits::for_prop("15x8");
        assert_eq!(l.check(&s, 0.0), None);
        assert_eq!(
            l.check(&s, 0.1).map(|c| c.reason),
            Some("voltage_v_limit".into())
        );
    }

    #[test]
    fn a_nan_reading_trips() {
        let s = Sample {
            thrust_n: f64::NAN,
            ..sample()
        };
        assert!(Limits::for_prop("15x8").check(&s, 0.0).is_some());
    }
}
