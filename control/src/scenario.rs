//! Scenarios (the paper's cases, the flight test, user files), the closed-loop simulation
//! and its metrics.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::altitude::{ControllerKind, DoubleLoop, DoubleLoopConfig, NominalModel, Tuning};
use crate::error::{ControlError, positive};
use crate::plant::{MAX_ROTORS, Plant, VehicleParams};
use crate::wind::{ConstantWind, DrydenSpec, Gust, GustShape, Wind, WindSpec};
use identify::units::rad_s_to_rpm;

/// Rates of the simulation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(default)]
pub struct Timing {
    /// Inner (speed) loop sample time, s.
    pub inner_dt_s: f64,
    /// Inner samples per outer (altitude) sample.
    pub outer_every: usize,
    /// Plant integration steps per inner sample (the plant step is `inner_dt_s / this`).
    pub plant_substeps: usize,
    /// Time between recorded samples, s (0: record nothing).
    pub record_every_s: f64,
}

impl Default for Timing {
    fn default() -> Self {
        Self {
            inner_dt_s: 1e-3,
            outer_every: 10,
            plant_substeps: 1,
            record_every_s: 0.1,
        }
    }
}

/// A simulation scenario: reference, initial altitude, vehicle, wind, evaluation windows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Scenario {
    /// Name.
    pub name: String,
    /// Length of the run, s.
    pub duration_s: f64,
    /// Altitude reference, m.
    pub reference_m: f64,
    /// Initial altitude, m (the vehicle starts at rest, rotors at hover).
    pub initial_altitude_m: f64,
    /// Vehicle preset name (ignored when `vehicle_params` is given).
    #[serde(default = "default_vehicle")]
    pub vehicle: String,
    /// A full vehicle instead of a preset.
    #[serde(default)]
    pub vehicle_params: Option<VehicleParams>,
    /// Vertical wind.
    #[serde(default)]
    pub wind: WindSpec,
    /// The stable stage `[start, end]`, s, for the mean and RMS error.
    pub stable_stage_s: [f64; 2],
    /// Half-width of the convergence band, m.
    pub band_m: f64,
    /// Largest stable-stage mean |error| that meets the spec, m (Monte Carlo pass mark).
    #[serde(default = "default_spec")]
    pub spec_mean_error_m: f64,
    /// Gains: derived (`default`) or the paper's (`paper`).
    #[serde(default)]
    pub tuning: Tuning,
    /// Rates.
    #[serde(default)]
    pub timing: Timing,
}

fn default_vehicle() -> String {
    "demonstrator".to_owned()
}

fn default_spec() -> f64 {
    1.0
}

impl Scenario {
    /// Names of the built-in scenarios.
    pub const PRESET_NAMES: [&'static str; 3] = ["case1", "case2", "flight-test"];

    /// A built-in scenario:
    ///
    /// * `case1`: r = 500 m from z(0) = 510 m, a 4 m/s (upward) gust from 100 s for 20 s,
    ///   200 s. Stable stage 140–200 s, band ±0.5 m.
    /// * `case2`: z(0) = 500 m, the same gust plus a constant 3 m/s wind along Z from
    ///   100 s. Stable stage 150–200 s.
    /// * `flight-test`: the small quad climbing from the ground to r = 6 m, 500 s of
    ///   Dryden turbulence (σ_w = 0.77 m/s: MIL-F-8785C low-altitude light turbulence,
    ///   σ_w = 0.1 W₂₀ with W₂₀ = 15 kt; L_w = h = 6 m; carried at 5 m/s). Stable stage
    ///   100–500 s, band ±0.1 m (the paper's error bound).
    pub fn preset(name: &str) -> Result<Self, ControlError> {
        let gust = Gust {
            amplitude_m_s: 4.0,
            start_s: 100.0,
            duration_s: 20.0,
            shape: GustShape::Step,
        };
        let base = Self {
            name: name.to_owned(),
            duration_s: 200.0,
            reference_m: 500.0,
            initial_altitude_m: 510.0,
            vehicle: default_vehicle(),
            vehicle_params: None,
            wind: WindSpec {
                gusts: vec![gust],
                ..WindSpec::default()
            },
            stable_stage_s: [140.0, 200.0],
            band_m: 0.5,
            spec_mean_error_m: 1.0,
            tuning: Tuning::Default,
            timing: Timing::default(),
        };
        match name {
            "case1" => Ok(base),
            "case2" => Ok(Self {
                initial_altitude_m: 500.0,
                wind: WindSpec {
                    gusts: vec![gust],
                    constant: vec![ConstantWind {
                        speed_m_s: 3.0,
                        start_s: 100.0,
                    }],
                    dryden: None,
                },
                stable_stage_s: [150.0, 200.0],
                ..base
            }),
            "flight-test" => Ok(Self {
                duration_s: 500.0,
                reference_m: 6.0,
                initial_altitude_m: 0.0,
                vehicle: "small-quad".to_owned(),
                wind: WindSpec {
                    dryden: Some(DrydenSpec {
                        sigma_m_s: 0.77,
                        length_scale_m: 6.0,
                        airspeed_m_s: 5.0,
                        seed: 2024,
                    }),
                    ..WindSpec::default()
                },
                stable_stage_s: [100.0, 500.0],
                band_m: 0.1,
                spec_mean_error_m: 0.1,
                ..base
            }),
            _ => Err(ControlError::Unknown {
                kind: "scenario",
                name: name.to_owned(),
                known: Self::PRESET_NAMES.join(", "),
            }),
        }
    }

    /// Reads a scenario from a TOML (`.toml`) or JSON (anything else) file.
    pub fn load(path: &Path) -> Result<Self, ControlError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ControlError::Io {
            path: shown.clone(),
            source,
        })?;
        let parsed: Result<Self, String> = if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("toml"))
        {
            toml::from_str(&text).map_err(|e| e.to_string())
        } else {
            serde_json::from_str(&text).map_err(|e| e.to_string())
        };
        let s = parsed.map_err(|message| ControlError::Parse {
            path: shown,
            message,
        })?;
        s.validate()?;
        Ok(s)
    }

    /// A preset name or a file path.
    pub fn from_name_or_file(spec: &str) -> Result<Self, ControlError> {
        if Self::PRESET_NAMES.contains(&spec) {
            Self::preset(spec)
        } else {
            Self::load(Path::new(spec))
        }
    }

    /// Checks durations, windows and rates.
    pub fn validate(&self) -> Result<(), ControlError> {
        positive("duration_s", self.duration_s)?;
        positive("band_m", self.band_m)?;
        positive("timing.inner_dt_s", self.timing.inner_dt_s)?;
        positive("timing.outer_every", self.timing.outer_every as f64)?;
        positive("timing.plant_substeps", self.timing.plant_substeps as f64)?;
        if self.stable_stage_s[0].partial_cmp(&self.stable_stage_s[1])
            != Some(std::cmp::Ordering::Less)
        {
            return Err(ControlError::InvalidParameter {
                name: "stable_stage_s",
                value: self.stable_stage_s[1],
                why: "end must be after start",
            });
        }
        Ok(())
    }

    /// The vehicle (preset or inline).
    pub fn vehicle(&self) -> Result<VehicleParams, ControlError> {
        match &self.vehicle_params {
            Some(v) => Ok(v.clone()),
            None => VehicleParams::preset(&self.vehicle),
        }
    }
}

/// One recorded sample (SI, except the speeds in r/min as the unit says).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Time, s.
    pub t_s: f64,
    /// Altitude, m.
    pub altitude_m: f64,
    /// Reference, m.
    pub reference_m: f64,
    /// Vertical speed, m/s.
    pub vz_m_s: f64,
    /// Total thrust demand of the outer loop, N.
    pub thrust_ref_n: f64,
    /// Total thrust produced, N.
    pub thrust_n: f64,
    /// Speed reference, r/min.
    pub speed_ref_rpm: f64,
    /// Mean rotor speed, r/min.
    pub speed_rpm: f64,
    /// Mean armature voltage, V.
    pub voltage_v: f64,
    /// Vertical wind, m/s.
    pub wind_m_s: f64,
    /// Observer altitude error ẑ − z, m (NaN for PID).
    pub observer_altitude_error_m: f64,
    /// Observed total disturbance f̂, m/s² (NaN for PID).
    pub disturbance_estimate_m_s2: f64,
    /// True total disturbance f, m/s² (NaN for PID).
    pub disturbance_true_m_s2: f64,
}

/// Figures of merit of one run.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Metrics {
    /// Mean |z − r| over the stable stage, m.
    pub mean_abs_error_m: f64,
    /// Mean (signed) z − r over the stable stage, m.
    pub mean_error_m: f64,
    /// RMS of z − r over the stable stage, m.
    pub rms_error_m: f64,
    /// Largest |z − r| from the first gust or constant wind on (from the start of the
    /// stable stage if there is none), m.
    pub max_abs_error_m: f64,
    /// Time after which |z − r| stays within the band, s (`None`: not at the end).
    pub converge_time_s: Option<f64>,
    /// Time from the first disturbance (or the stable stage) until |z − r| stays within
    /// the band, s.
    pub recovery_time_s: Option<f64>,
    /// ∫|e| dt, m·s.
    pub iae_m_s: f64,
    /// ∫t |e| dt, m·s².
    pub itae_m_s2: f64,
    /// ∫|F_ref| dt, N·s.
    pub control_effort_n_s: f64,
    /// Σ |ΔF_ref| (total variation of the thrust demand), N.
    pub total_variation_n: f64,
    /// Electrical energy drawn, J.
    pub energy_j: f64,
    /// Time with any armature voltage at the battery limit or at zero, s.
    pub saturation_time_s: f64,
    /// RMS of ẑ − z over the stable stage, m (ADRC only).
    pub observer_altitude_rms_m: Option<f64>,
    /// RMS of f̂ − f over the stable stage, m/s² (ADRC only).
    pub observer_disturbance_rms_m_s2: Option<f64>,
    /// |f̂ − f| at the end, m/s² (ADRC only).
    pub observer_disturbance_final_m_s2: Option<f64>,
    /// The run blew up (non-finite state or error above 10 km) and was stopped.
    pub diverged: bool,
}

/// One run: its controller, metrics and (if recorded) its time series.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunResult {
    /// Controller.
    pub controller: ControllerKind,
    /// Metrics.
    pub metrics: Metrics,
    /// Time series.
    pub series: Vec<Sample>,
}

/// Everything a run needs besides the scenario.
#[derive(Debug, Clone)]
pub struct RunSetup {
    /// The true plant.
    pub vehicle: VehicleParams,
    /// The controller.
    pub controller: DoubleLoopConfig,
    /// The wind field.
    pub wind: Wind,
}

impl RunSetup {
    /// The scenario's own set-up for `kind`: the controller designed on the same vehicle it
    /// flies (`design` overrides the design model, e.g. with identified constants).
    pub fn new(
        scenario: &Scenario,
        kind: ControllerKind,
        vehicle: VehicleParams,
        design: Option<&VehicleParams>,
    ) -> Result<Self, ControlError> {
        let nominal = NominalModel::of(design.unwrap_or(&vehicle));
        let t = scenario.timing;
        Ok(Self {
            controller: DoubleLoopConfig::new(
                kind,
                scenario.tuning,
                nominal,
                t.inner_dt_s,
                t.outer_every,
            ),
            wind: Wind::new(&scenario.wind, scenario.duration_s)?,
            vehicle,
        })
    }
}

/// Accumulates the metrics at the outer rate, without allocating.
struct Accumulator {
    stage: [f64; 2],
    band: f64,
    disturbance_start: Option<f64>,
    n_stage: usize,
    sum_abs: f64,
    sum: f64,
    sum_sq: f64,
    obs_n: usize,
    obs_z_sq: f64,
    obs_f_sq: f64,
    obs_f_last: Option<f64>,
    m: Metrics,
    last_out_of_band: Option<f64>,
    last_thrust: Option<f64>,
}

impl Accumulator {
    fn sample(&mut self, t: f64, dt: f64, e: f64, thrust_ref: f64, obs: Option<(f64, f64)>) {
        let a = e.abs();
        self.m.iae_m_s += a * dt;
        self.m.itae_m_s2 += t * a * dt;
        self.m.control_effort_n_s += thrust_ref.abs() * dt;
        if let Some(prev) = self.last_thrust {
            self.m.total_variation_n += (thrust_ref - prev).abs();
        }
        self.last_thrust = Some(thrust_ref);
        if self.disturbance_start.is_none_or(|s| t >= s) {
            self.m.max_abs_error_m = self.m.max_abs_error_m.max(a);
        }
        if a > self.band {
            self.last_out_of_band = Some(t);
        }
        let in_stage = t >= self.stage[0] && t <= self.stage[1];
        if in_stage {
            self.n_stage += 1;
            self.sum_abs += a;
            self.sum += e;
            self.sum_sq += e * e;
        }
        if let Some((ez, ef)) = obs {
            if in_stage {
                self.obs_n += 1;
                self.obs_z_sq += ez * ez;
                self.obs_f_sq += ef * ef;
            }
            self.obs_f_last = Some(ef.abs());
        }
    }

    fn finish(mut self, t_end: f64, outer_dt: f64, final_error: f64) -> Metrics {
        let n = self.n_stage.max(1) as f64;
        self.m.mean_abs_error_m = self.sum_abs / n;
        self.m.mean_error_m = self.sum / n;
        self.m.rms_error_m = (self.sum_sq / n).sqrt();
        let settled = !self.m.diverged && final_error.abs() <= self.band;
        self.m.converge_time_s = match (settled, self.last_out_of_band) {
            (false, _) => None,
            (true, None) => Some(0.0),
            (true, Some(t)) => Some((t + outer_dt).min(t_end)),
        };
        self.m.recovery_time_s = match (self.disturbance_start, self.m.converge_time_s) {
            (Some(s), Some(c)) => Some((c - s).max(0.0)),
            _ => None,
        };
        if self.obs_n > 0 {
            let k = self.obs_n as f64;
            self.m.observer_altitude_rms_m = Some((self.obs_z_sq / k).sqrt());
            self.m.observer_disturbance_rms_m_s2 = Some((self.obs_f_sq / k).sqrt());
        }
        self.m.observer_disturbance_final_m_s2 = self.obs_f_last;
        self.m
    }
}

/// Runs `scenario` with `setup`; records the time series when `record` is true.
pub fn simulate(
    scenario: &Scenario,
    setup: &RunSetup,
    record: bool,
) -> Result<RunResult, ControlError> {
    scenario.validate()?;
    let t = scenario.timing;
    let plant_dt = t.inner_dt_s / t.plant_substeps as f64;
    let mut plant = Plant::new(setup.vehicle.clone(), plant_dt, scenario.initial_altitude_m)?;
    let mut ctrl = DoubleLoop::new(setup.controller.clone(), scenario.initial_altitude_m)?;
    let rotors = setup.vehicle.rotors;
    let outer_dt = t.inner_dt_s * t.outer_every as f64;
    let steps = (scenario.duration_s / t.inner_dt_s).round() as usize;
    let record_every = if record && t.record_every_s > 0.0 {
        ((t.record_every_s / outer_dt).round() as usize).max(1)
    } else {
        usize::MAX
    };
    let mut series = Vec::with_capacity(if record_every == usize::MAX {
        0
    } else {
        steps / t.outer_every / record_every + 2
    });
    let mut acc = Accumulator {
        stage: scenario.stable_stage_s,
        band: scenario.band_m,
        disturbance_start: Some(
            setup
                .wind
                .first_disturbance_s()
                .unwrap_or(scenario.stable_stage_s[0]),
        ),
        n_stage: 0,
        sum_abs: 0.0,
        sum: 0.0,
        sum_sq: 0.0,
        obs_n: 0,
        obs_z_sq: 0.0,
        obs_f_sq: 0.0,
        obs_f_last: None,
        m: Metrics::default(),
        last_out_of_band: None,
        last_thrust: None,
    };
    let r = scenario.reference_m;
    let mut omega = [0.0; MAX_ROTORS];
    let mut volts = [0.0; MAX_ROTORS];
    let mut energy = 0.0;
    let mut saturated = 0usize;
    let mut outer_k = 0usize;
    // Inner samples to the next outer sample (a count-down instead of a division per step).
    let mut to_outer = 0usize;
    for k in 0..steps {
        let time = k as f64 * t.inner_dt_s;
        if to_outer == 0 {
            to_outer = t.outer_every;
            let z = plant.state().z;
            let e = z - r;
            if !z.is_finite() || e.abs() > 1e4 {
                acc.m.diverged = true;
                break;
            }
            let wind_now = setup.wind.speed(time);
            // True f = z̈ − b₀ u_seen, with the u the observer saw over the last sample.
            let obs = match (ctrl.outer_observer(), ctrl.outer_observer_input()) {
                (Some(zhat), Some((b0, u_seen))) => {
                    let f_true = plant.acceleration(wind_now) - b0 * u_seen;
                    Some((zhat[0] - z, zhat[2] - f_true, zhat[2], f_true))
                }
                _ => None,
            };
            let f_ref = ctrl.outer_update(z, r);
            acc.sample(time, outer_dt, e, f_ref, obs.map(|o| (o.0, o.1)));
            if outer_k.is_multiple_of(record_every) {
                let s = plant.state();
                let mean =
                    |f: &dyn Fn(usize) -> f64| (0..rotors).map(f).sum::<f64>() / rotors as f64;
                let volts_applied = plant.applied_voltages();
                series.push(Sample {
                    t_s: time,
                    altitude_m: z,
                    reference_m: r,
                    vz_m_s: s.vz,
                    thrust_ref_n: f_ref,
                    thrust_n: plant.total_thrust(wind_now),
                    speed_ref_rpm: rad_s_to_rpm(ctrl.speed_reference()),
                    speed_rpm: rad_s_to_rpm(mean(&|i| s.motors[i].omega)),
                    voltage_v: mean(&|i| volts_applied[i]),
                    wind_m_s: wind_now,
                    observer_altitude_error_m: obs.map_or(f64::NAN, |o| o.0),
                    disturbance_estimate_m_s2: obs.map_or(f64::NAN, |o| o.2),
                    disturbance_true_m_s2: obs.map_or(f64::NAN, |o| o.3),
                });
            }
            outer_k += 1;
        }
        to_outer -= 1;
        if plant.rotors_identical() {
            // Identical rotors with identical histories: one speed loop and one motor stand
            // for all, with the same numbers as the general branch.
            let u = ctrl.inner_update_identical(plant.state().motors[0].omega);
            let bus = plant.bus_voltage();
            if u >= bus || u <= 0.0 {
                saturated += 1;
            }
            for s in 0..t.plant_substeps {
                let w = setup.wind.speed(time + s as f64 * plant_dt);
                energy += plant.step_identical(u, w) * plant_dt;
            }
            continue;
        }
        for (w, m) in omega.iter_mut().zip(&plant.state().motors).take(rotors) {
            *w = m.omega;
        }
        ctrl.inner_update(&omega[..rotors], &mut volts[..rotors]);
        let bus = plant.bus_voltage();
        if volts[..rotors].iter().any(|&u| u >= bus || u <= 0.0) {
            saturated += 1;
        }
        for s in 0..t.plant_substeps {
            let w = setup.wind.speed(time + s as f64 * plant_dt);
            energy += plant.step(&volts[..rotors], w) * plant_dt;
        }
    }
    let final_error = plant.state().z - r;
    let mut m = acc.finish(scenario.duration_s, outer_dt, final_error);
    m.energy_j = energy;
    m.saturation_time_s = saturated as f64 * t.inner_dt_s;
    Ok(RunResult {
        controller: setup.controller.kind,
        metrics: m,
        series,
    })
}

/// Runs `scenario` with its own vehicle (or `design` as the design model) for `kind`.
pub fn run_scenario(
    scenario: &Scenario,
    kind: ControllerKind,
    design: Option<&VehicleParams>,
    record: bool,
) -> Result<RunResult, ControlError> {
    let setup = RunSetup::new(scenario, kind, scenario.vehicle()?, design)?;
    simulate(scenario, &setup, record)
}
