//! Monte Carlo over the plant's parameters: every run perturbs the true vehicle while the
//! controllers keep their nominal design, ADRC and PID fly the same perturbed vehicle and
//! the same wind (common random numbers), runs go in parallel on every core.
//!
//! Run `i` draws from its own stream: ChaCha20 seeded with the master seed, stream `i`,
//! so a run's numbers depend only on (master seed, run index), not on the thread count.
//!
//! A study can be stopped: [`run_monte_carlo_until`]'s callback returns
//! [`ControlFlow::Break`], no further run starts and the study ends with
//! [`MonteCarloError::Cancelled`] once the runs in flight (at most one per thread) are done.

use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha20Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::altitude::ControllerKind;
use crate::error::ControlError;
use crate::plant::VehicleParams;
use crate::scenario::{Metrics, RunSetup, Scenario, simulate};

/// Names of the vehicle parameters a [`Perturbation`] can vary.
/// `k_t_rotor`/`k_q_rotor` draw one factor per rotor (each propeller differs); the others
/// one factor per run.
pub const PARAMETER_NAMES: [&str; 12] = [
    "k_t",
    "k_q",
    "k_t_rotor",
    "k_q_rotor",
    "mass",
    "drag_area",
    "k_axial",
    "battery_v",
    "r_a",
    "l_a",
    "k_e",
    "j",
];

/// How one parameter is varied: multiplied by a random factor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Perturbation {
    /// Parameter name, one of [`PARAMETER_NAMES`] (`k_t`/`k_q` are the propeller's).
    pub param: String,
    /// Distribution of the factor.
    pub dist: FactorDist,
}

/// Distribution of a multiplicative factor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum FactorDist {
    /// Uniform in `[1 − rel, 1 + rel]`.
    Uniform {
        /// Relative half-width (0.2 for ±20 %).
        rel: f64,
    },
    /// Normal with mean 1 and standard deviation `rel_sigma`, kept above 0.05.
    Normal {
        /// Relative standard deviation.
        rel_sigma: f64,
    },
}

/// A Monte Carlo study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MonteCarloSpec {
    /// Number of runs.
    pub runs: usize,
    /// Master seed.
    pub seed: u64,
    /// Parameters varied in every run.
    pub perturbations: Vec<Perturbation>,
    /// Grid step of the altitude envelope, s.
    pub envelope_dt_s: f64,
}

impl MonteCarloSpec {
    /// The paper's study: propeller aerodynamic coefficients (`k_t`, `k_q`) ±20 % uniform.
    pub fn paper(runs: usize, seed: u64) -> Self {
        let u = FactorDist::Uniform { rel: 0.2 };
        Self {
            runs,
            seed,
            perturbations: vec![
                Perturbation {
                    param: "k_t".into(),
                    dist: u,
                },
                Perturbation {
                    param: "k_q".into(),
                    dist: u,
                },
            ],
            envelope_dt_s: 1.0,
        }
    }
}

/// 5th, 50th and 95th percentiles and the worst value of one metric.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Spread {
    /// 5th percentile.
    pub p5: f64,
    /// Median.
    pub p50: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Worst (largest) value.
    pub worst: f64,
}

/// Summary of one controller over all runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ControllerSummary {
    /// Controller.
    pub controller: ControllerKind,
    /// Fraction of runs that converged into the band (0..1).
    pub converged_fraction: f64,
    /// Fraction of runs that converged with a stable-stage mean error within the spec.
    pub spec_fraction: f64,
    /// Stable-stage mean |error|, m.
    pub mean_abs_error_m: Spread,
    /// Stable-stage RMS error, m.
    pub rms_error_m: Spread,
    /// Max |error| after the disturbance, m.
    pub max_abs_error_m: Spread,
    /// Convergence time, s (runs that never converge count as the run length).
    pub converge_time_s: Spread,
    /// IAE, m·s.
    pub iae_m_s: Spread,
    /// Index of the worst run by max error.
    pub worst_run: usize,
    /// Altitude envelope: for each grid time, the 5th/50th/95th percentile, m.
    pub envelope: Vec<[f64; 4]>,
    /// Every run's metrics, by run index.
    pub runs: Vec<Metrics>,
}

/// Result of a Monte Carlo study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MonteCarloResult {
    /// Number of runs.
    pub runs: usize,
    /// Master seed.
    pub seed: u64,
    /// Each run's factors, by run index, in the order of the spec's perturbations (one per
    /// rotor for the per-rotor parameters).
    pub factors: Vec<Vec<f64>>,
    /// One summary per controller.
    pub controllers: Vec<ControllerSummary>,
}

/// Why a Monte Carlo study ended without a result.
#[derive(Debug, thiserror::Error)]
pub enum MonteCarloError {
    /// A run could not be set up or simulated.
    #[error(transparent)]
    Control(#[from] ControlError),
    /// The progress callback asked to stop.
    #[error("Monte Carlo cancelled after {done} of {total} simulations")]
    Cancelled {
        /// Simulations (runs × controllers) that had finished.
        done: usize,
        /// Simulations the study would have run.
        total: usize,
    },
}

/// Applies `factor` to the parameter `name` of `v`.
pub fn scale_parameter(v: &mut VehicleParams, name: &str, factor: f64) -> Result<(), ControlError> {
    match name {
        "k_t" => v.propeller.k_t *= factor,
        "k_q" => v.propeller.k_q *= factor,
        "mass" => v.mass_kg *= factor,
        "drag_area" => v.drag_area_m2 *= factor,
        "k_axial" => v.k_axial *= factor,
        "battery_v" => v.battery_v *= factor,
        "r_a" => v.motor.r_a *= factor,
        "l_a" => v.motor.l_a *= factor,
        // K_t = K_e in SI: both move together.
        "k_e" => {
            v.motor.k_e *= factor;
            v.motor.k_t *= factor;
        }
        "j" => v.motor.j *= factor,
        _ => {
            return Err(ControlError::Unknown {
                kind: "Monte Carlo parameter",
                name: name.to_owned(),
                known: PARAMETER_NAMES.join(", "),
            });
        }
    }
    Ok(())
}

fn draw(dist: FactorDist, rng: &mut ChaCha20Rng) -> Result<f64, ControlError> {
    Ok(match dist {
        FactorDist::Uniform { rel } => {
            if !(0.0..1.0).contains(&rel) {
                return Err(ControlError::InvalidParameter {
                    name: "dist.rel",
                    value: rel,
                    why: "must be in [0, 1)",
                });
            }
            1.0 + rel * (2.0 * rng.random::<f64>() - 1.0)
        }
        FactorDist::Normal { rel_sigma } => {
            let n = Normal::new(1.0, rel_sigma).map_err(|_| ControlError::InvalidParameter {
                name: "dist.rel_sigma",
                value: rel_sigma,
                why: "must be finite and >= 0",
            })?;
            n.sample(rng).max(0.05)
        }
    })
}

/// The perturbed vehicle and the wind seed of run `index`.
fn run_inputs(
    spec: &MonteCarloSpec,
    nominal: &VehicleParams,
    index: usize,
) -> Result<(VehicleParams, Vec<f64>, u64), ControlError> {
    let mut rng = ChaCha20Rng::seed_from_u64(spec.seed);
    rng.set_stream(index as u64);
    let mut v = nominal.clone();
    let mut factors = Vec::with_capacity(spec.perturbations.len());
    for p in &spec.perturbations {
        let slot = match p.param.as_str() {
            "k_t_rotor" => Some(0),
            "k_q_rotor" => Some(1),
            _ => None,
        };
        match slot {
            Some(j) => {
                v.rotor_scale.resize(v.rotors, [1.0, 1.0]);
                for r in 0..v.rotors {
                    let f = draw(p.dist, &mut rng)?;
                    v.rotor_scale[r][j] *= f;
                    factors.push(f);
                }
            }
            None => {
                let f = draw(p.dist, &mut rng)?;
                scale_parameter(&mut v, &p.param, f)?;
                factors.push(f);
            }
        }
    }
    Ok((v, factors, rng.random()))
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let x = q * (sorted.len() - 1) as f64;
    let i = x.floor() as usize;
    let j = (i + 1).min(sorted.len() - 1);
    sorted[i] + (sorted[j] - sorted[i]) * (x - i as f64)
}

fn spread(mut v: Vec<f64>) -> Spread {
    v.sort_by(f64::total_cmp);
    Spread {
        p5: percentile(&v, 0.05),
        p50: percentile(&v, 0.5),
        p95: percentile(&v, 0.95),
        worst: v.last().copied().unwrap_or(f64::NAN),
    }
}

/// Runs the study for each of `controllers`; `progress(done, total)` is called after each
/// finished run (from the worker threads).
pub fn run_monte_carlo(
    scenario: &Scenario,
    spec: &MonteCarloSpec,
    controllers: &[ControllerKind],
    design: Option<&VehicleParams>,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<MonteCarloResult, ControlError> {
    let go_on = |done, total| {
        progress(done, total);
        ControlFlow::Continue(())
    };
    match run_monte_carlo_until(scenario, spec, controllers, design, &go_on) {
        Ok(r) => Ok(r),
        Err(MonteCarloError::Control(e)) => Err(e),
        Err(MonteCarloError::Cancelled { .. }) => {
            unreachable!("the callback never breaks")
        }
    }
}

/// [`run_monte_carlo`] that can be stopped: `progress(done, total)` is called after each
/// finished simulation (from the worker threads) and returns [`ControlFlow::Break`] to
/// cancel. No run starts after that, the runs in flight stop before their next controller,
/// no further `progress` call is made, and the study returns
/// [`MonteCarloError::Cancelled`].
pub fn run_monte_carlo_until(
    scenario: &Scenario,
    spec: &MonteCarloSpec,
    controllers: &[ControllerKind],
    design: Option<&VehicleParams>,
    progress: &(dyn Fn(usize, usize) -> ControlFlow<()> + Sync),
) -> Result<MonteCarloResult, MonteCarloError> {
    let nominal = scenario.vehicle()?;
    let design = design.cloned().unwrap_or_else(|| nominal.clone());
    let total = spec.runs * controllers.len();
    let done = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let cancelled = || MonteCarloError::Cancelled {
        done: done.load(Ordering::SeqCst),
        total,
    };
    let grid_every = spec.envelope_dt_s.max(scenario.timing.inner_dt_s);
    let mut rec = scenario.clone();
    rec.timing.record_every_s = grid_every;
    // Per run: factors, then per controller its metrics and altitude on the grid.
    type RunOut = (Vec<f64>, Vec<(Metrics, Vec<f64>)>);
    let per_run: Result<Vec<RunOut>, MonteCarloError> = (0..spec.runs)
        .into_par_iter()
        .map(|i| {
            // An error ends rayon's collect early too, but only after every run already
            // handed to a thread has started; checking here keeps the others from starting.
            if stop.load(Ordering::SeqCst) {
                return Err(cancelled());
            }
            let (vehicle, factors, wind_seed) = run_inputs(spec, &nominal, i)?;
            let mut s = rec.clone();
            if let Some(d) = s.wind.dryden.as_mut() {
                d.seed = wind_seed;
            }
            let mut outs = Vec::with_capacity(controllers.len());
            for &kind in controllers {
                if stop.load(Ordering::SeqCst) {
                    return Err(cancelled());
                }
                let setup = RunSetup::new(&s, kind, vehicle.clone(), Some(&design))?;
                let r = simulate(&s, &setup, true)?;
                let z = r.series.iter().map(|p| p.altitude_m).collect();
                outs.push((r.metrics, z));
                let n = done.fetch_add(1, Ordering::SeqCst) + 1;
                // Once stopped, the runs still finishing report nothing.
                if stop.load(Ordering::SeqCst) || progress(n, total).is_break() {
                    stop.store(true, Ordering::SeqCst);
                    return Err(cancelled());
                }
            }
            Ok((factors, outs))
        })
        .collect();
    let per_run = per_run?;
    let mut summaries = Vec::with_capacity(controllers.len());
    for (c, &kind) in controllers.iter().enumerate() {
        let runs: Vec<Metrics> = per_run.iter().map(|r| r.1[c].0).collect();
        let n = runs.len().max(1) as f64;
        let converged = runs.iter().filter(|m| m.converge_time_s.is_some()).count();
        let meets = runs
            .iter()
            .filter(|m| {
                m.converge_time_s.is_some() && m.mean_abs_error_m <= scenario.spec_mean_error_m
            })
            .count();
        let col = |f: &dyn Fn(&Metrics) -> f64| spread(runs.iter().map(f).collect());
        let worst_run = runs
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.max_abs_error_m.total_cmp(&b.1.max_abs_error_m))
            .map_or(0, |(i, _)| i);
        let len = per_run.iter().map(|r| r.1[c].1.len()).min().unwrap_or(0);
        let envelope = (0..len)
            .map(|k| {
                let mut v: Vec<f64> = per_run.iter().map(|r| r.1[c].1[k]).collect();
                v.sort_by(f64::total_cmp);
                [
                    k as f64 * grid_every,
                    percentile(&v, 0.05),
                    percentile(&v, 0.5),
                    percentile(&v, 0.95),
                ]
            })
            .collect();
        summaries.push(ControllerSummary {
            controller: kind,
            converged_fraction: converged as f64 / n,
            spec_fraction: meets as f64 / n,
            mean_abs_error_m: col(&|m| m.mean_abs_error_m),
            rms_error_m: col(&|m| m.rms_error_m),
            max_abs_error_m: col(&|m| m.max_abs_error_m),
            converge_time_s: col(&|m| m.converge_time_s.unwrap_or(scenario.duration_s)),
            iae_m_s: col(&|m| m.iae_m_s),
            worst_run,
            envelope,
            runs,
        });
    }
    Ok(MonteCarloResult {
        runs: spec.runs,
        seed: spec.seed,
        factors: per_run.into_iter().map(|r| r.0).collect(),
        controllers: summaries,
    })
}
