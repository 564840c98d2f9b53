//! `run.json`: the metadata sidecar of a run.

use serde::{Deserialize, Serialize};

use crate::safety::{Cutoff, Limits};
use crate::sweep::plan::SweepPlan;

/// The propeller under test.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PropellerMeta {
    /// Name, e.g. `15x8`.
    pub name: String,
    /// Diameter, m.
    pub diameter_m: f64,
    /// Pitch, m.
    pub pitch_m: f64,
}

/// The motor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MotorMeta {
    /// Name, e.g. `at4125-540kv`.
    pub name: String,
    /// Magnet pole pairs (mechanical r/min = ERPM / pole pairs).
    pub pole_pairs: Option<u32>,
}

impl PropellerMeta {
    /// Propeller preset `name` (identify's: `15x8`, `21x10`), `None` for another name.
    pub fn preset(name: &str) -> Option<Self> {
        identify::propeller::Propeller::preset(name).map(|p| Self {
            name: name.to_owned(),
            diameter_m: p.diameter_m,
            pitch_m: p.pitch_m,
        })
    }
}

impl MotorMeta {
    /// Motor `name`, with its pole pairs when it is one of identify's presets.
    pub fn named(name: &str) -> Self {
        Self {
            name: name.to_owned(),
            pole_pairs: identify::motor::MotorParams::preset(name).map(|m| m.pole_pairs),
        }
    }
}

/// The ESC, as it identified itself.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EscMeta {
    /// `vesc`, `pwm` or `none`.
    pub kind: String,
    /// Hardware name from FW_VERSION.
    pub hw_name: Option<String>,
    /// Firmware `major.minor`.
    pub firmware: Option<String>,
    /// Rig board identification line (protocol, board, firmware).
    pub rig_board: Option<String>,
}

/// The air during the run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AirMeta {
    /// Air temperature, °C.
    pub temperature_c: f64,
    /// Air pressure, Pa.
    pub pressure_pa: f64,
    /// Density from the two (dry air, ideal gas), kg/m³.
    pub density_kg_m3: f64,
}

impl AirMeta {
    /// Air at this temperature and pressure, density from `identify::units::air_density`.
    pub fn new(temperature_c: f64, pressure_pa: f64) -> Self {
        Self {
            temperature_c,
            pressure_pa,
            density_kg_m3: identify::units::air_density(pressure_pa, temperature_c),
        }
    }
}

impl Default for AirMeta {
    /// 15 °C at 101 325 Pa (the standard atmosphere).
    fn default() -> Self {
        Self::new(15.0, 101_325.0)
    }
}

/// How a run (a sweep, a speed test) ended: the one outcome type of the rig runtime, as
/// `run.json` stores it and the API reports it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Outcome {
    /// Still running (or killed before it could say otherwise).
    Running,
    /// It ran to its end.
    Completed,
    /// Cancelled by the operator (a DELETE, Ctrl-C).
    Cancelled {
        /// By whom or how.
        why: String,
    },
    /// A cutoff stopped it: a limit, the emergency stop, a lost link, a lapsed lease, a
    /// non-finite command, a panic.
    CutOff {
        /// The cutoff.
        cutoff: Cutoff,
        /// It in words.
        message: String,
    },
    /// The rig stopped under it: disarmed, another bench mounted, the server stopping.
    Stopped {
        /// Why.
        why: String,
    },
    /// Format 1 only (read, never written): stopped by the operator or an error.
    Aborted {
        /// Why.
        why: String,
    },
    /// Format 1 only (read, never written): a link was lost.
    LinkLost {
        /// Which link and what happened.
        message: String,
    },
}

impl Outcome {
    /// The outcome of `cutoff`, with its words.
    pub fn cut_off(cutoff: Cutoff) -> Self {
        Self::CutOff {
            message: cutoff.to_string(),
            cutoff,
        }
    }

    /// Whether the run went to its end.
    pub fn is_completed(&self) -> bool {
        matches!(self, Self::Completed)
    }

    /// One sentence for people.
    pub fn describe(&self) -> String {
        match self {
            Self::Running => "running".to_owned(),
            Self::Completed => "completed".to_owned(),
            Self::Cancelled { why } => format!("cancelled ({why})"),
            Self::CutOff { message, .. } => format!("cut off: {message}"),
            Self::Stopped { why } | Self::Aborted { why } => format!("stopped: {why}"),
            Self::LinkLost { message } => format!("link lost: {message}"),
        }
    }
}

/// The whole `run.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunMeta {
    /// Run-file format version ([`super::FORMAT_VERSION`]).
    pub format_version: u32,
    /// `thrustlab` (stand-driver) version that wrote the run.
    pub software_version: String,
    /// Start time, RFC 3339 UTC.
    pub started: String,
    /// End time, RFC 3339 UTC, once finished.
    pub finished: Option<String>,
    /// Rig address as given (`virtual`, `pty:/dev/pts/3`...).
    pub rig: String,
    /// ESC address as given.
    pub esc: String,
    /// Propeller.
    pub propeller: PropellerMeta,
    /// Motor.
    pub motor: MotorMeta,
    /// ESC and rig-board identification.
    pub esc_info: EscMeta,
    /// Air.
    pub air: AirMeta,
    /// The plan.
    pub plan: SweepPlan,
    /// The limits (their `max_slew_per_s` was applied unless `unslewed`).
    pub limits: Limits,
    /// An identification sweep: the duty stepped without the bench's slew limit.
    #[serde(default)]
    pub unslewed: bool,
    /// Seed of the virtual rig, if one was used.
    pub seed: Option<u64>,
    /// Steps completed.
    pub steps_completed: usize,
    /// Raw samples written.
    pub samples: u64,
    /// How the run ended.
    pub outcome: Outcome,
}

impl RunMeta {
    /// A run of `plan` under `limits` starting now: this format and version, on the
    /// `virtual` rig and ESC, outcome `running`, nothing recorded yet. Callers replace what
    /// they know better (addresses, ESC identification, air, seed).
    pub fn starting(
        propeller: PropellerMeta,
        motor: MotorMeta,
        plan: SweepPlan,
        limits: Limits,
    ) -> Self {
        Self {
            format_version: super::FORMAT_VERSION,
            software_version: env!("CARGO_PKG_VERSION").to_owned(),
            started: rfc3339_utc(std::time::SystemTime::now()),
            finished: None,
            rig: "virtual".to_owned(),
            esc: "virtual".to_owned(),
            propeller,
            motor,
            esc_info: EscMeta::default(),
            air: AirMeta::default(),
            plan,
            limits,
            unslewed: false,
            seed: None,
            steps_completed: 0,
            samples: 0,
            outcome: Outcome::Running,
        }
    }
}

/// `t` (since the Unix epoch) as RFC 3339 UTC with millisecond precision,
/// e.g. `2026-12-14T20:22:43.123Z`.
pub fn rfc3339_utc(t: std::time::SystemTime) -> String {
    let d = since_epoch(t);
    format!("{}.{:03}Z", date_time(d.as_secs()), d.subsec_millis())
}

/// `t` (since the Unix epoch) as RFC 3339 UTC to the whole second (truncated),
/// e.g. `2026-12-14T20:22:43Z`.
pub fn rfc3339_utc_seconds(t: std::time::SystemTime) -> String {
    format!("{}Z", date_time(since_epoch(t).as_secs()))
}

/// Time since the Unix epoch; an instant before it counts as the epoch.
fn since_epoch(t: std::time::SystemTime) -> std::time::Duration {
    t.duration_since(std::time::UNIX_EPOCH).unwrap_or_default()
}

/// `YYYY-MM-DDTHH:MM:SS` (UTC) of `secs` since the Unix epoch.
fn date_time(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let (y, m, day) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{day:02}T{:02}:{:02}:{:02}",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

/// Days since 1970-01-01 → proleptic Gregorian (year, month, day), by 400-year eras
/// (146 097 days each) counted from 0000-03-01 so that leap days fall at the end.
fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let day_of_era = z.rem_euclid(146_097);
    let year_of_era =
        (day_of_era - day_of_era / 1460 + day_of_era / 36_524 - day_of_era / 146_096) / 365;
    let day_of_year = day_of_era - (365 * year_of_era + year_of_era / 4 - year_of_era / 100);
    let mp = (5 * day_of_year + 2) / 153;
    let day = (day_of_year - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let year = year_of_era + era * 400 + i64::from(month <= 2);
    (year, month, day)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, UNIX_EPOCH};

    #[test]
    fn rfc3339_known_instants() {
        assert_eq!(rfc3339_utc(UNIX_EPOCH), "1970-01-01T00:00:00.000Z");
        // 2000-02-29 (a leap day of a century leap year) 12:34:56.789 = 951827696.789
        let t = UNIX_EPOCH + Duration::from_millis(951_827_696_789);
        assert_eq!(rfc3339_utc(t), "2000-02-29T12:34:56.789Z");
        // 2026-12-14T20:22:43Z = 1797279763
        let t = UNIX_EPOCH + Duration::from_secs(1_797_279_763);
        assert_eq!(rfc3339_utc(t), "2026-12-14T20:22:43.000Z");
    }

    #[test]
    fn rfc3339_seconds_truncates_the_fraction() {
        assert_eq!(rfc3339_utc_seconds(UNIX_EPOCH), "1970-01-01T00:00:00Z");
        let t = UNIX_EPOCH + Duration::from_millis(951_827_696_789);
        assert_eq!(rfc3339_utc_seconds(t), "2000-02-29T12:34:56Z");
        let t = UNIX_EPOCH + Duration::from_millis(1_797_279_763_999);
        assert_eq!(rfc3339_utc_seconds(t), "2026-12-14T20:22:43Z");
        // Before the epoch reads as the epoch rather than failing.
        let t = UNIX_EPOCH - Duration::from_secs(1);
        assert_eq!(rfc3339_utc_seconds(t), "1970-01-01T00:00:00Z");
    }

    #[test]
    fn air_density_from_temperature_and_pressure() {
        let a = AirMeta::default();
        assert!((a.density_kg_m3 - 1.225).abs() < 1e-3);
    }
}
