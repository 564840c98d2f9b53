//! The altitude simulation as the API asks for it: the request (scenario, controllers,
//! inner speed-loop gains, Monte Carlo study) with its bounds, the computation (control's
//! double-loop simulation and Monte Carlo on the server's identified parameters) and the
//! typed report that `GET /api/simulations/{id}` returns and the run stores.

use std::collections::BTreeMap;
use std::ops::ControlFlow;

use control::altitude::{ControllerKind, LoopConfig};
use control::monte_carlo::{MonteCarloError, MonteCarloSpec, Spread, run_monte_carlo_until};
use control::plant::VehicleParams;
use control::scenario::{Metrics, RunResult, RunSetup, Scenario, simulate};
use identify::params::ParamFile;
use serde::{Deserialize, Serialize};
use utoipa::openapi::Object;

use crate::bounds::{self, Bound};
use crate::error::RequestError;
use crate::jobs::JobCtl;

/// Most Monte Carlo runs per job.
pub const MAX_MONTE_CARLO_RUNS: u32 = 2000;
/// Most simulated time of one Monte Carlo job, s (runs × scenario duration × controllers):
/// about a minute of both cores here (a simulated second costs ≈ 50 µs of one core).
pub const MONTE_CARLO_BUDGET_S: f64 = 1_000_000.0;
/// Most points per series in the result.
const MAX_POINTS: usize = 2000;

/// Observer bandwidth of the inner loop, rad/s.
pub const OMEGA_O: Bound = Bound::left_open(0.0, 5000.0, "rad/s");
/// Controller bandwidth of the inner loop, rad/s.
pub const OMEGA_C: Bound = Bound::left_open(0.0, 1000.0, "rad/s");
/// Input gain of the inner loop, (rad/s²)/V.
pub const B0: Bound = Bound::left_open(0.0, 100_000.0, "(rad/s²)/V");
/// Monte Carlo runs.
pub const RUNS: Bound = Bound::count(1, MAX_MONTE_CARLO_RUNS);

/// The built-in scenarios.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
pub enum ScenarioName {
    /// The paper's case 1 (20 s, gust).
    #[default]
    #[serde(rename = "case1")]
    Case1,
    /// The paper's case 2 (200 s, turbulence).
    #[serde(rename = "case2")]
    Case2,
    /// The paper's flight test (500 s).
    #[serde(rename = "flight-test")]
    FlightTest,
}

impl ScenarioName {
    /// The preset's name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Case1 => "case1",
            Self::Case2 => "case2",
            Self::FlightTest => "flight-test",
        }
    }
}

/// Which controllers to run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Which {
    /// ADRC and PID.
    #[default]
    Both,
    /// ADRC only.
    Adrc,
    /// PID only.
    Pid,
}

fn omega_o_schema() -> Object {
    OMEGA_O.schema("Observer bandwidth ω_o, rad/s")
}
fn omega_c_schema() -> Object {
    OMEGA_C.schema("Controller bandwidth ω_c, rad/s")
}
fn b0_schema() -> Object {
    B0.nullable_schema("Input gain b₀, (rad/s²)/V (the scenario's K_t/(J R_a) when left out)")
}
fn runs_schema() -> Object {
    RUNS.schema("Number of runs (runs × scenario duration × controllers at most 1 000 000 s)")
}
/// A Monte Carlo study's master seed: a whole number that JavaScript holds exactly.
pub const SEED: Bound = Bound {
    integer: true,
    ..Bound::closed(0.0, 9_007_199_254_740_991.0, "")
};

fn seed_schema() -> Object {
    SEED.schema("Master seed (a whole number up to 2^53 − 1, exact in JavaScript)")
}

/// Speed-loop (inner ADRC) gains to use instead of the scenario's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SpeedLoop {
    /// Observer bandwidth, rad/s.
    #[schema(schema_with = omega_o_schema)]
    pub omega_o: f64,
    /// Controller bandwidth, rad/s.
    #[schema(schema_with = omega_c_schema)]
    pub omega_c: f64,
    /// Input gain, (rad/s²)/V; the scenario's when left out.
    #[serde(default)]
    #[schema(schema_with = b0_schema)]
    pub b0: Option<f64>,
}

/// A Monte Carlo study (the paper's ±20 % on k_t and k_q).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MonteCarlo {
    /// Number of runs.
    #[schema(schema_with = runs_schema)]
    pub runs: u32,
    /// Master seed.
    #[serde(default)]
    #[schema(schema_with = seed_schema)]
    pub seed: u64,
}

/// `POST /api/simulations` body; every field may be left out (`{}` is case 1 with both
/// controllers).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationRequest {
    /// The scenario.
    pub scenario: ScenarioName,
    /// `both`, `adrc` or `pid`.
    pub controller: Which,
    /// Inner-loop gains (ADRC only), e.g. from the speed page.
    pub speed_loop: Option<SpeedLoop>,
    /// Monte Carlo study.
    pub monte_carlo: Option<MonteCarlo>,
    /// Label for the run list.
    #[schema(schema_with = bounds::label_schema)]
    pub label: Option<String>,
}

impl SimulationRequest {
    /// The controllers it runs.
    pub fn kinds(&self) -> Vec<ControllerKind> {
        match self.controller {
            Which::Both => vec![ControllerKind::Adrc, ControllerKind::Pid],
            Which::Adrc => vec![ControllerKind::Adrc],
            Which::Pid => vec![ControllerKind::Pid],
        }
    }

    /// Checks the request (bounds, then the Monte Carlo budget) and returns its scenario.
    pub fn validate(&self) -> Result<Scenario, RequestError> {
        bounds::check_label(self.label.as_deref())?;
        if let Some(s) = &self.speed_loop {
            OMEGA_O.check("speed_loop.omega_o", s.omega_o)?;
            OMEGA_C.check("speed_loop.omega_c", s.omega_c)?;
            B0.check_opt("speed_loop.b0", s.b0)?;
        }
        if let Some(mc) = &self.monte_carlo {
            RUNS.check("monte_carlo.runs", f64::from(mc.runs))?;
            SEED.check("monte_carlo.seed", mc.seed as f64)?;
        }
        let scenario = Scenario::preset(self.scenario.as_str()).map_err(|e| {
            RequestError::bounds("scenario", format!("scenario: not a preset ({e})"))
        })?;
        if let Some(mc) = &self.monte_carlo {
            let n = self.kinds().len() as f64;
            let cost = f64::from(mc.runs) * scenario.duration_s * n;
            if cost > MONTE_CARLO_BUDGET_S {
                let most = (MONTE_CARLO_BUDGET_S / (scenario.duration_s * n)).floor();
                return Err(RequestError::combination(
                    "monte_carlo.runs",
                    format!(
                        "monte_carlo.runs: {} runs of {} ({} s) with {} controller(s) is {cost} s of simulated time, more than the {MONTE_CARLO_BUDGET_S} s a job may take: ask for at most {most} runs",
                        mc.runs,
                        self.scenario.as_str(),
                        scenario.duration_s,
                        n
                    ),
                ));
            }
        }
        Ok(scenario)
    }

    /// The label of its run.
    pub fn run_label(&self) -> String {
        self.label.clone().unwrap_or_else(|| {
            format!(
                "{} ({:?}{})",
                self.scenario.as_str(),
                self.controller,
                self.monte_carlo
                    .map_or(String::new(), |m| format!(", Monte Carlo ×{}", m.runs))
            )
        })
    }
}

/// Time series of one controller's run, decimated to at most 2000 points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct SimulationSeries {
    /// Time, s.
    pub t_s: Vec<f64>,
    /// Altitude z, m.
    pub z_m: Vec<f64>,
    /// Reference altitude r, m.
    pub ref_m: Vec<f64>,
    /// Total thrust, N.
    pub thrust_n: Vec<f64>,
    /// Rotor speed, r/min.
    pub speed_rpm: Vec<f64>,
    /// Observer altitude error ẑ − z, m (`null` for PID, which has no observer).
    pub observer_error_m: Vec<Option<f64>>,
}

/// One controller's run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ControllerRun {
    /// Figures of merit.
    pub metrics: Metrics,
    /// Time series.
    pub series: SimulationSeries,
}

/// Where the controller's design model came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Design {
    /// `scenario vehicle` or `identified parameters`.
    pub source: String,
    /// The parameter file, when identified.
    #[serde(default)]
    pub params_id: Option<String>,
    /// The design's thrust constant, N/(rad/s)², when identified.
    #[serde(default)]
    pub k_t_n_per_rad_s2: Option<f64>,
    /// The design's torque constant, N·m/(rad/s)², when identified.
    #[serde(default)]
    pub k_q_nm_per_rad_s2: Option<f64>,
}

/// The altitude envelope of a Monte Carlo study over time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Envelope {
    /// Time, s.
    pub t_s: Vec<f64>,
    /// 5th percentile of the altitude, m.
    pub p5_m: Vec<f64>,
    /// Median altitude, m.
    pub p50_m: Vec<f64>,
    /// 95th percentile of the altitude, m.
    pub p95_m: Vec<f64>,
}

/// Percentiles of the figures of merit over the runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Percentiles {
    /// Mean |z − r|, m.
    pub mean_abs_error_m: Spread,
    /// RMS of z − r, m.
    pub rms_error_m: Spread,
    /// Largest |z − r|, m.
    pub max_abs_error_m: Spread,
    /// Convergence time, s.
    pub converge_time_s: Spread,
    /// ∫|e| dt, m·s.
    pub iae_m_s: Spread,
}

/// One controller over a Monte Carlo study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct MonteCarloSummary {
    /// Share of runs that converged, 0..1.
    pub converged_fraction: f64,
    /// Share of runs within the paper's specification, 0..1.
    pub spec_fraction: f64,
    /// The altitude envelope.
    pub envelope: Envelope,
    /// Percentiles of the figures of merit.
    pub percentiles: Percentiles,
    /// Index of the worst run.
    pub worst_run: usize,
}

/// A Monte Carlo study's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct MonteCarloReport {
    /// Runs made.
    pub runs: usize,
    /// Master seed.
    pub seed: u64,
    /// By controller (`adrc`, `pid`).
    pub controllers: BTreeMap<String, MonteCarloSummary>,
}

/// A simulation's report: the `result` of `GET /api/simulations/{id}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct SimulationReport {
    /// The scenario.
    pub scenario: ScenarioName,
    /// Its duration, s.
    pub duration_s: f64,
    /// Its reference altitude, m.
    pub reference_m: f64,
    /// The inner-loop gains asked for, if any.
    pub speed_loop: Option<SpeedLoop>,
    /// The design model.
    pub design: Design,
    /// Each controller's run (`adrc`, `pid`).
    pub controllers: BTreeMap<String, ControllerRun>,
    /// The Monte Carlo study, if one was asked for.
    pub monte_carlo: Option<MonteCarloReport>,
}

impl SimulationReport {
    /// An empty report (unit tests of the job registry).
    #[cfg(test)]
    pub fn empty_for_tests() -> Self {
        Self {
            scenario: ScenarioName::Case1,
            duration_s: 20.0,
            reference_m: 1.0,
            speed_loop: None,
            design: Design {
                source: "scenario vehicle".into(),
                params_id: None,
                k_t_n_per_rad_s2: None,
                k_q_nm_per_rad_s2: None,
            },
            controllers: BTreeMap::new(),
            monte_carlo: None,
        }
    }
}

fn decimate<T>(v: &[T]) -> impl Iterator<Item = &T> {
    v.iter().step_by(v.len().div_ceil(MAX_POINTS).max(1))
}

fn controller_run(r: &RunResult) -> ControllerRun {
    let s = &r.series;
    let col = |f: fn(&control::scenario::Sample) -> f64| decimate(s).map(f).collect();
    ControllerRun {
        metrics: r.metrics,
        series: SimulationSeries {
            t_s: col(|p| p.t_s),
            z_m: col(|p| p.altitude_m),
            ref_m: col(|p| p.reference_m),
            thrust_n: col(|p| p.thrust_n),
            speed_rpm: col(|p| p.speed_rpm),
            observer_error_m: decimate(s)
                .map(|p| Some(p.observer_altitude_error_m).filter(|x| x.is_finite()))
                .collect(),
        },
    }
}

/// The full-rate CSV of the runs, units in the header.
pub fn series_csv(runs: &[(ControllerKind, RunResult)]) -> Vec<u8> {
    let mut out = String::from("controller,t_s,z_m,ref_m,thrust_n,speed_rpm,observer_error_m\n");
    for (k, r) in runs {
        for p in &r.series {
            out.push_str(&format!(
                "{},{},{},{},{},{},{}\n",
                k.name(),
                p.t_s,
                p.altitude_m,
                p.reference_m,
                p.thrust_n,
                p.speed_rpm,
                p.observer_altitude_error_m
            ));
        }
    }
    out.into_bytes()
}

/// The design model from the server's identified parameters, when they cover the vehicle's
/// propeller: the controller is then designed on measured constants, flown on the truth.
fn design_from(
    params: Option<&ParamFile>,
    vehicle: &VehicleParams,
) -> Option<(VehicleParams, String)> {
    let p = params?;
    let prop = &p.propellers.get(&vehicle.propeller.name)?.propeller;
    let mut d = vehicle.clone();
    d.propeller.k_t = prop.k_t;
    d.propeller.k_q = prop.k_q;
    Some((d, p.id.clone()))
}

fn monte_carlo_summary(c: &control::monte_carlo::ControllerSummary) -> MonteCarloSummary {
    let env = |i: usize| c.envelope.iter().map(|e| e[i]).collect::<Vec<_>>();
    MonteCarloSummary {
        converged_fraction: c.converged_fraction,
        spec_fraction: c.spec_fraction,
        envelope: Envelope {
            t_s: env(0),
            p5_m: env(1),
            p50_m: env(2),
            p95_m: env(3),
        },
        percentiles: Percentiles {
            mean_abs_error_m: c.mean_abs_error_m,
            rms_error_m: c.rms_error_m,
            max_abs_error_m: c.max_abs_error_m,
            converge_time_s: c.converge_time_s,
            iae_m_s: c.iae_m_s,
        },
        worst_run: c.worst_run,
    }
}

/// Runs the job on the calling (blocking) thread: the report and the CSV, `None` when
/// cancelled, or the error in words.
pub fn compute(
    req: &SimulationRequest,
    scenario: &Scenario,
    params: Option<&ParamFile>,
    ctl: &JobCtl,
) -> Result<Option<(SimulationReport, Vec<u8>)>, String> {
    let kinds = req.kinds();
    let steps = kinds.len() as f64 + if req.monte_carlo.is_some() { 4.0 } else { 0.0 };
    let mut runs = Vec::new();
    let vehicle = scenario.vehicle().map_err(|e| e.to_string())?;
    let design = design_from(params, &vehicle);
    for (i, &kind) in kinds.iter().enumerate() {
        if ctl.is_cancelled() {
            return Ok(None);
        }
        ctl.progress(i as f64 / steps, &format!("simulating {}", kind.name()));
        let mut setup = RunSetup::new(
            scenario,
            kind,
            vehicle.clone(),
            design.as_ref().map(|d| &d.0),
        )
        .map_err(|e| e.to_string())?;
        if let (Some(g), LoopConfig::Adrc { params, .. }) =
            (&req.speed_loop, &mut setup.controller.inner)
        {
            params.omega_o = g.omega_o;
            params.omega_c = g.omega_c;
            if let Some(b0) = g.b0 {
                params.b0 = b0;
            }
        }
        let r = simulate(scenario, &setup, true).map_err(|e| e.to_string())?;
        runs.push((kind, r));
    }
    let controllers = runs
        .iter()
        .map(|(k, r)| (k.name().to_owned(), controller_run(r)))
        .collect();
    let monte_carlo = match &req.monte_carlo {
        None => None,
        Some(m) => {
            let base = kinds.len() as f64;
            // Checked after every simulation: a cancel stops the study within one
            // simulation per core (≈ 30 ms for case1, under a second for flight-test).
            let progress = |done: usize, total: usize| {
                if ctl.is_cancelled() {
                    return ControlFlow::Break(());
                }
                let f = done as f64 / total.max(1) as f64;
                ctl.progress(
                    (base + 4.0 * f) / steps,
                    &format!("Monte Carlo {done}/{total}"),
                );
                ControlFlow::Continue(())
            };
            let spec = MonteCarloSpec::paper(m.runs as usize, m.seed);
            let res = match run_monte_carlo_until(
                scenario,
                &spec,
                &kinds,
                design.as_ref().map(|d| &d.0),
                &progress,
            ) {
                Ok(r) => r,
                Err(MonteCarloError::Cancelled { .. }) => return Ok(None),
                Err(e) => return Err(e.to_string()),
            };
            if ctl.is_cancelled() {
                return Ok(None);
            }
            Some(MonteCarloReport {
                runs: res.runs,
                seed: res.seed,
                controllers: res
                    .controllers
                    .iter()
                    .map(|c| (c.controller.name().to_owned(), monte_carlo_summary(c)))
                    .collect(),
            })
        }
    };
    let report = SimulationReport {
        scenario: req.scenario,
        duration_s: scenario.duration_s,
        reference_m: scenario.reference_m,
        speed_loop: req.speed_loop,
        design: match &design {
            None => Design {
                source: "scenario vehicle".into(),
                params_id: None,
                k_t_n_per_rad_s2: None,
                k_q_nm_per_rad_s2: None,
            },
            Some((d, id)) => Design {
                source: "identified parameters".into(),
                params_id: Some(id.clone()),
                k_t_n_per_rad_s2: Some(d.propeller.k_t),
                k_q_nm_per_rad_s2: Some(d.propeller.k_q),
            },
        },
        controllers,
        monte_carlo,
    };
    Ok(Some((report, series_csv(&runs))))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(body: &str) -> (String, bool) {
        let r: SimulationRequest = serde_json::from_str(body).expect("parses");
        let e = r.validate().expect_err("refused");
        (e.field, e.schema)
    }

    #[test]
    fn gains_and_monte_carlo_sizes_are_bounded_naming_the_field() {
        assert_eq!(
            field(r#"{"speed_loop":{"omega_o":1e12,"omega_c":30,"b0":300}}"#),
            ("speed_loop.omega_o".into(), true)
        );
        assert_eq!(
            field(r#"{"speed_loop":{"omega_o":100,"omega_c":0}}"#),
            ("speed_loop.omega_c".into(), true)
        );
        assert_eq!(
            field(r#"{"monte_carlo":{"runs":5000}}"#),
            ("monte_carlo.runs".into(), true)
        );
        // 2000 runs of the 500 s flight test with both controllers: 2e6 s of work.
        assert_eq!(
            field(r#"{"scenario":"flight-test","monte_carlo":{"runs":2000}}"#),
            ("monte_carlo.runs".into(), false)
        );
        let ok: SimulationRequest = serde_json::from_str(
            r#"{"scenario":"flight-test","controller":"adrc","monte_carlo":{"runs":2000}}"#,
        )
        .expect("parses");
        assert!(ok.validate().is_ok(), "1e6 s is the budget");
        assert!(
            serde_json::from_str::<SimulationRequest>(r#"{"scenario":"case3"}"#).is_err(),
            "not a preset"
        );
    }
}
