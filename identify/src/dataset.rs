//! The data every fit works on: steady-state operating points of one propeller on one
//! motor, optional raw time series of duty-step tests, and what is known about the set-up.
//!
//! All quantities are SI (rad/s, N, N·m, V, A); importers convert at the edge.

use serde::{Deserialize, Serialize};

use crate::units::air_density;

/// Sweep direction of a steady-state point (for hysteresis).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Speed rising.
    Up,
    /// Speed falling.
    Down,
    /// Not recorded.
    #[default]
    Unknown,
}

/// One steady-state operating point.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Point {
    /// Shaft (mechanical) speed, rad/s.
    pub speed_rad_s: f64,
    /// Thrust, N.
    pub thrust_n: Option<f64>,
    /// Shaft torque, N·m (positive: the torque the motor delivers to the propeller).
    pub torque_nm: Option<f64>,
    /// Battery (DC bus) voltage, V.
    pub battery_voltage_v: Option<f64>,
    /// Battery (DC bus) current, A.
    pub battery_current_a: Option<f64>,
    /// Motor-side (armature-equivalent) voltage, V, e.g. duty × V_in on a VESC.
    pub motor_voltage_v: Option<f64>,
    /// Motor-side current, A (VESC motor current).
    pub motor_current_a: Option<f64>,
    /// Duty cycle as a fraction 0–1.
    pub duty: Option<f64>,
    /// Throttle command normalised to 0–1: a PWM pulse over [`THROTTLE_RANGE_US`] (e.g.
    /// RCbenchmark's `ESC signal (µs)`) or a throttle percentage.
    #[serde(default)]
    pub throttle: Option<f64>,
    /// Index of the set-point step in the sweep.
    pub step: usize,
    /// Sweep direction.
    pub direction: Direction,
    /// Repeat index (0 for the first run).
    pub repeat: usize,
}

/// The standard servo range of a PWM throttle, µs: 1000 µs is stopped, 2000 µs full.
pub const THROTTLE_RANGE_US: (f64, f64) = (1000.0, 2000.0);

impl Point {
    /// The command normalised to 0–1: the duty, else the throttle. This is the "relative
    /// signal" of the flight stacks' throttle curves (PX4 `THR_MDL_FAC`, ArduPilot
    /// `MOT_THST_EXPO`).
    pub fn command(&self) -> Option<f64> {
        self.duty.or(self.throttle)
    }
}

/// A throttle pulse, µs, as a fraction of [`THROTTLE_RANGE_US`].
pub fn throttle_fraction(us: f64) -> f64 {
    let (lo, hi) = THROTTLE_RANGE_US;
    (us - lo) / (hi - lo)
}

/// A sampled duty-step test: armature voltage in, current and speed out.
///
/// The samples need not be equally spaced: a host's readings jitter, and a reading that did
/// not come leaves a longer interval. The fits simulate each interval with its own length.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, utoipa::ToSchema)]
pub struct TimeSeries {
    /// Sample times, s, increasing.
    pub t_s: Vec<f64>,
    /// Armature (motor-side) voltage, V, held from each sample to the next.
    pub voltage_v: Vec<f64>,
    /// Motor current, A.
    pub current_a: Vec<f64>,
    /// Shaft speed, rad/s.
    pub speed_rad_s: Vec<f64>,
}

impl TimeSeries {
    /// The typical (median) sample interval, s (NaN with fewer than two samples).
    pub fn sample_period(&self) -> f64 {
        median_interval(&self.t_s)
    }
}

/// The median interval between consecutive instants `t_s`, s (NaN with fewer than two).
pub fn median_interval(t_s: &[f64]) -> f64 {
    let mut dt: Vec<f64> = t_s.windows(2).map(|w| w[1] - w[0]).collect();
    dt.sort_by(f64::total_cmp);
    dt.get(dt.len() / 2).copied().unwrap_or(f64::NAN)
}

/// File format a dataset came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Format {
    /// A thrustlab run (summary CSV + `run.json`).
    ThrustlabRun,
    /// An RCbenchmark / Tyto Robotics log.
    RcBenchmark,
    /// A tidy CSV table with named columns and units.
    #[default]
    TidyCsv,
    /// APC Propellers' PER3 performance file (static rows).
    ApcPer3,
    /// UIUC propeller database static file (RPM, CT, CP).
    UiucStatic,
    /// A dynamometer grid (speed × current set-points).
    DynoGrid,
    /// Built in memory (simulation, tests).
    Synthetic,
}

/// What is known about the set-up.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Metadata {
    /// Propeller name, e.g. `15x8`.
    pub propeller: Option<String>,
    /// Propeller diameter, m.
    pub diameter_m: Option<f64>,
    /// Propeller pitch, m.
    pub pitch_m: Option<f64>,
    /// Air density, kg/m³, when given directly.
    pub air_density_kg_m3: Option<f64>,
    /// Air temperature, °C (with the pressure, gives the density).
    pub temperature_c: Option<f64>,
    /// Air pressure, Pa.
    pub pressure_pa: Option<f64>,
    /// Motor name.
    pub motor: Option<String>,
    /// File the data came from.
    pub source: String,
    /// Its format.
    pub format: Format,
    /// True when the data are a manufacturer's prediction rather than a measurement.
    pub predicted: bool,
    /// Importer remarks (rows skipped and why, sign conventions applied, …).
    pub notes: Vec<String>,
    /// Numbers that look physically wrong (a unit or pole count mistaken), in plain words.
    #[serde(default)]
    pub warnings: Vec<String>,
    /// Motor magnet pole pairs, when the file or its `run.json` says.
    #[serde(default)]
    pub pole_pairs: Option<u32>,
    /// The pole pairs the importer divided an electrical speed (eRPM) by, if it did.
    #[serde(default)]
    pub speed_divided_by: Option<u32>,
}

impl Metadata {
    /// Air density, kg/m³: given directly, or from temperature and pressure.
    pub fn rho(&self) -> Option<f64> {
        self.air_density_kg_m3
            .or(match (self.temperature_c, self.pressure_pa) {
                (Some(t), Some(p)) => Some(air_density(p, t)),
                _ => None,
            })
    }
}

/// Steady-state points plus optional step tests of one propeller on one motor.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Dataset {
    /// Set-up.
    pub meta: Metadata,
    /// Steady-state points.
    pub points: Vec<Point>,
    /// Duty-step tests.
    pub steps: Vec<TimeSeries>,
}

impl Dataset {
    /// Speeds and thrusts of the points that have a thrust.
    pub fn thrust_series(&self) -> (Vec<f64>, Vec<f64>) {
        self.points
            .iter()
            .filter_map(|p| p.thrust_n.map(|f| (p.speed_rad_s, f)))
            .unzip()
    }

    /// Speeds and torques of the points that have a torque.
    pub fn torque_series(&self) -> (Vec<f64>, Vec<f64>) {
        self.points
            .iter()
            .filter_map(|p| p.torque_nm.map(|q| (p.speed_rad_s, q)))
            .unzip()
    }

    /// A copy keeping only the points for which `keep` is true.
    pub fn filtered(&self, keep: impl Fn(&Point) -> bool) -> Dataset {
        Dataset {
            meta: self.meta.clone(),
            points: self.points.iter().filter(|p| keep(p)).cloned().collect(),
            steps: self.steps.clone(),
        }
    }

    /// A copy without points above `max_rad_s`.
    pub fn with_max_speed(&self, max_rad_s: f64) -> Dataset {
        self.filtered(|p| p.speed_rad_s <= max_rad_s)
    }

    /// Display name: the propeller name, else the source file's name.
    pub fn name(&self) -> String {
        self.meta.propeller.clone().unwrap_or_else(|| {
            std::path::Path::new(&self.meta.source)
                .file_stem()
                .map_or_else(
                    || self.meta.source.clone(),
                    |s| s.to_string_lossy().into_owned(),
                )
        })
    }
}
