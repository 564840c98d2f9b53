//! `POST /api/identify`: fits `F = C_th n²` and `Q = C_q n²` per propeller from stored sweep
//! runs (identify's through-origin least squares and residual diagnostics), identifies the
//! motor (paper eqs. 16–20) from the runs' stand-driver files in `<data>/runs/<id>/rig/`
//! where there are some, stores a parameter file and makes it the server's current
//! parameters.
//!
//! The motor part never fails the request: runs without rig files, files that cannot be
//! imported and constants the data cannot support are reported with the reason, and the
//! propeller fit (from the stored steps) stands on its own.

use std::collections::BTreeMap;
use std::path::{Path as FsPath, PathBuf};

use axum::extract::{Path, State};
use identify::fit::Estimate;
use identify::fit::diagnostics::{Diagnostics, diagnose};
use identify::fit::motor_fit::{MotorFitOptions, NotIdentifiable, fit_motor, symbol};
use identify::fit::propeller_fit::{OriginFit, fit_origin};
use identify::params::{MotorConstants, ParamFile, PropellerParams};
use identify::units::{per_rad_s2_to_per_rpm2, rad_s_to_rpm, rpm_to_rad_s};
use serde::{Deserialize, Serialize};

use crate::AppState;
use crate::api::jobs::storage_error;
use crate::error::{ApiError, ApiJson, ErrorBody};
use crate::storage::rfc3339_now;
use stand_driver::program::StepResult;

/// Points in a fitted curve.
const CURVE_POINTS: usize = 50;
/// Speeds below this are the motor at rest and carry no information, r/min.
const MIN_SPEED_RPM: f64 = 100.0;

/// `POST /api/identify` body.
#[derive(Debug, Default, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct IdentifyRequest {
    /// Sweep run ids; left out: the latest finished sweep of each propeller.
    #[schema(min_items = 1, max_items = 100)]
    pub runs: Option<Vec<String>>,
}

/// Most runs one identification pools.
pub const MAX_RUNS: usize = 100;

/// The thrust fit's goodness of fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct FitSummary {
    /// Uncentred R² of the thrust fit (through-origin convention).
    pub r2: f64,
    /// Centred R² of the thrust fit (`null` when the thrusts do not vary).
    pub r2_centred: Option<f64>,
    /// RMS error of the thrust fit, N.
    pub rmse_n: f64,
    /// Points fitted.
    pub n: usize,
    /// Uncentred R² of the torque fit.
    pub torque_r2: f64,
}

/// The residual diagnostics of both fits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct FitDiagnostics {
    /// Of the thrust fit.
    pub thrust: Diagnostics,
    /// Of the torque fit.
    pub torque: Diagnostics,
}

/// One measured step of the fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct FitPoint {
    /// Speed, r/min.
    pub speed_rpm: f64,
    /// Thrust, N.
    pub thrust_n: f64,
    /// Torque, N·m.
    pub torque_nm: f64,
}

/// One point of the fitted thrust curve with its 95 % band.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct CurvePoint {
    /// Speed, r/min.
    pub speed_rpm: f64,
    /// Thrust the fit predicts, N.
    pub thrust_n: f64,
    /// Lower end of the 95 % band, N (`null` when the fit has no residual freedom).
    pub lo: Option<f64>,
    /// Upper end, N.
    pub hi: Option<f64>,
}

/// How far the motor identification got.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum MotorStatus {
    /// K_t, K_e, R_a, I₀ and J all identified.
    Identified,
    /// Some of them.
    Partial,
    /// None.
    Failed,
    /// The runs have no rig files (made before sweeps wrote them).
    NoRigFiles,
}

/// What the step fit (J, B, T_f) ran on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct DynamicSummary {
    /// Sample period of the fitted responses, s.
    pub sample_period_s: f64,
    /// Mechanical time constant J R_a / (K_t K_e), s.
    pub mechanical_time_constant_s: f64,
    /// RMS speed error of the fit, rad/s.
    pub rmse_speed_rad_s: f64,
    /// Iterations of the fit.
    pub iterations: usize,
    /// Duty steps fitted.
    pub steps: usize,
}

/// The motor part of a propeller's identification: the parameter file's motor constants
/// and what the page shows about the fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct MotorIdentification {
    /// The constants (those the data could not give are `null`, with the reason in
    /// `not_identifiable`).
    #[serde(flatten)]
    pub constants: MotorConstants,
    /// How far it got.
    pub status: MotorStatus,
    /// Why nothing was identified, when nothing was.
    pub error: Option<String>,
    /// The runs whose rig files were used.
    pub runs: Vec<String>,
    /// The runs without rig files.
    pub runs_without_rig_files: Vec<String>,
    /// Kv, r/min/V.
    pub kv_rpm_per_v: Option<Estimate>,
    /// The step fit, when there were steps.
    pub dynamic: Option<DynamicSummary>,
    /// Remarks of the import and the fit.
    pub notes: Vec<String>,
}

/// One propeller's identification.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct PropellerIdentification {
    /// Propeller.
    pub prop: String,
    /// The runs pooled.
    pub runs: Vec<String>,
    /// C_th, N/(r/min)² (the paper's constant).
    pub c_th: Estimate,
    /// Its unit, `N/(r/min)^2`.
    pub c_th_unit: String,
    /// C_q, N·m/(r/min)².
    pub c_q: Estimate,
    /// Its unit, `N*m/(r/min)^2`.
    pub c_q_unit: String,
    /// k_T, N/(rad/s)² (SI).
    pub k_t_n_per_rad_s2: f64,
    /// k_Q, N·m/(rad/s)² (SI).
    pub k_q_nm_per_rad_s2: f64,
    /// Goodness of fit.
    pub fit: FitSummary,
    /// Residual diagnostics.
    pub diagnostics: FitDiagnostics,
    /// The measured steps.
    pub points: Vec<FitPoint>,
    /// The fitted curve with its band.
    pub curve: Vec<CurvePoint>,
    /// The motor.
    pub motor: MotorIdentification,
}

/// The answer of `POST /api/identify`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct IdentifyReport {
    /// By propeller.
    pub propellers: BTreeMap<String, PropellerIdentification>,
    /// The parameter file stored (now the server's current parameters).
    pub params_id: String,
    /// Where to get it.
    pub params_url: String,
}

/// The stand-driver folders of runs (`<data>/runs/<id>/rig`), by run id; `None` for runs
/// made before sweeps wrote them.
type RigDirs = Vec<(String, Option<PathBuf>)>;

struct Group {
    runs: Vec<String>,
    steps: Vec<StepResult>,
    /// The runs' stand-driver folders.
    rig_dirs: RigDirs,
}

impl Group {
    /// The stand-driver `run.json` of the group's first run that has one.
    fn rig_meta(&self) -> Option<stand_driver::runfile::RunMeta> {
        self.rig_dirs.iter().find_map(|(_, d)| {
            let text =
                std::fs::read_to_string(d.as_ref()?.join(stand_driver::runfile::RUN_FILE)).ok()?;
            serde_json::from_str(&text).ok()
        })
    }
}

fn load_groups(
    state: &AppState,
    req: &IdentifyRequest,
) -> Result<BTreeMap<String, Group>, ApiError> {
    let mut groups: BTreeMap<String, Group> = BTreeMap::new();
    let ids: Vec<String> = match &req.runs {
        Some(ids) if ids.is_empty() || ids.len() > MAX_RUNS => {
            return Err(ApiError::bad_request(format!(
                "runs: give 1 to {MAX_RUNS} sweep run ids, got {}",
                ids.len()
            )));
        }
        Some(ids) => ids.clone(),
        None => {
            let mut latest: BTreeMap<String, String> = BTreeMap::new();
            let runs = state
                .storage
                .list_runs()
                .map_err(|e| storage_error(state, e))?;
            for m in runs
                .into_iter()
                .filter(|m| m.kind == crate::jobs::JobKind::Sweep)
            {
                // Newest first: keep the first of each propeller.
                if let Some(p) = m.prop.clone() {
                    latest.entry(p).or_insert(m.id);
                }
            }
            if latest.is_empty() {
                return Err(ApiError::conflict(
                    "no_sweeps",
                    "no sweep runs stored yet: run a sweep first (POST /api/sweeps)",
                ));
            }
            latest.into_values().collect()
        }
    };
    for (i, id) in ids.iter().enumerate() {
        let field = Some(format!("runs[{i}]"));
        let (meta, result) = state
            .storage
            .load_run(id)
            .map_err(|e| storage_error(state, e))?
            .ok_or_else(|| {
                ApiError::unprocessable(field.clone(), format!("runs[{i}]: no run with id `{id}`"))
            })?;
        if meta.kind != crate::jobs::JobKind::Sweep {
            return Err(ApiError::unprocessable(
                field,
                format!("runs[{i}]: `{id}` is a {}, not a sweep", meta.kind.as_str()),
            ));
        }
        let report = match crate::jobs::JobResult::from_json(meta.kind, result) {
            Ok(crate::jobs::JobResult::Sweep(r)) => *r,
            Ok(_) => unreachable_kind(id)?,
            Err(e) => return Err(crate::api::jobs::unreadable(id, &e)),
        };
        let steps: Vec<StepResult> = report.steps;
        let g = groups
            .entry(meta.prop.unwrap_or_else(|| "unknown".into()))
            .or_insert_with(|| Group {
                runs: Vec::new(),
                steps: Vec::new(),
                rig_dirs: Vec::new(),
            });
        let rig = state.storage.root().join("runs").join(id).join("rig");
        let rig = rig
            .join(identify::import::RUN_SUMMARY)
            .is_file()
            .then_some(rig);
        g.runs.push(id.clone());
        g.steps.extend(steps);
        g.rig_dirs.push((id.clone(), rig));
    }
    Ok(groups)
}

/// A stored result that is not its kind's (cannot happen: `from_json` parses by kind).
fn unreachable_kind<T>(id: &str) -> Result<T, ApiError> {
    Err(ApiError::internal(format!(
        "run `{id}`: not a sweep's result"
    )))
}

fn estimate_rpm(f: &OriginFit) -> Estimate {
    f.k.scaled(per_rad_s2_to_per_rpm2(1.0))
}

/// `x`, or `None` when it is not finite.
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// The propeller part of a report (its motor filled in later) and the parameters.
fn fit_group(
    prop: &str,
    g: &Group,
) -> Result<(PropellerIdentification, PropellerParams), ApiError> {
    let pts: Vec<&StepResult> = g
        .steps
        .iter()
        .filter(|s| s.speed_rpm > MIN_SPEED_RPM)
        .collect();
    if pts.len() < 2 {
        return Err(ApiError::unprocessable(
            Some("runs".into()),
            format!(
                "runs: propeller {prop} has {} spinning steps; a fit needs at least 2",
                pts.len()
            ),
        ));
    }
    let w: Vec<f64> = pts.iter().map(|s| rpm_to_rad_s(s.speed_rpm)).collect();
    let f: Vec<f64> = pts.iter().map(|s| s.thrust_n).collect();
    let q: Vec<f64> = pts.iter().map(|s| s.torque_nm).collect();
    let bad = |e: identify::fit::FitError| {
        ApiError::new(
            axum::http::StatusCode::UNPROCESSABLE_ENTITY,
            "fit_failed",
            format!("propeller {prop}: {e}"),
        )
    };
    let thrust = fit_origin("thrust", &w, &f).map_err(bad)?;
    let torque = fit_origin("torque", &w, &q).map_err(bad)?;
    let w_max = w.iter().copied().fold(0.0, f64::max);
    let curve = (0..=CURVE_POINTS)
        .map(|i| {
            let om = w_max * i as f64 / CURVE_POINTS as f64;
            let (lo, hi) = thrust.band95(om);
            CurvePoint {
                speed_rpm: rad_s_to_rpm(om),
                thrust_n: thrust.predict(om),
                lo: finite(lo),
                hi: finite(hi),
            }
        })
        .collect();
    let points = pts
        .iter()
        .map(|s| FitPoint {
            speed_rpm: s.speed_rpm,
            thrust_n: s.thrust_n,
            torque_nm: s.torque_nm,
        })
        .collect();
    let report = PropellerIdentification {
        prop: prop.to_owned(),
        runs: g.runs.clone(),
        c_th: estimate_rpm(&thrust),
        c_th_unit: "N/(r/min)^2".into(),
        c_q: estimate_rpm(&torque),
        c_q_unit: "N*m/(r/min)^2".into(),
        k_t_n_per_rad_s2: thrust.k.value,
        k_q_nm_per_rad_s2: torque.k.value,
        fit: FitSummary {
            r2: thrust.gof.r2,
            r2_centred: finite(thrust.gof.r2_centred),
            rmse_n: thrust.gof.rmse,
            n: thrust.gof.n,
            torque_r2: torque.gof.r2,
        },
        diagnostics: FitDiagnostics {
            thrust: diagnose(&thrust, "thrust"),
            torque: diagnose(&torque, "torque"),
        },
        points,
        curve,
        motor: MotorIdentification::failed(
            MotorStatus::Failed,
            String::new(),
            Vec::new(),
            Vec::new(),
        ),
    };
    // The dimensions from the runs' own metadata, else the preset's; 0 = not known (a
    // hardware propeller named in the request only).
    let meta = g.rig_meta();
    let preset = identify::propeller::Propeller::preset(prop);
    let (diameter_m, pitch_m) = meta
        .as_ref()
        .map(|m| (m.propeller.diameter_m, m.propeller.pitch_m))
        .or(preset.map(|p| (p.diameter_m, p.pitch_m)))
        .unwrap_or((0.0, 0.0));
    let params = PropellerParams::new(
        identify::propeller::Propeller {
            name: prop.to_owned(),
            diameter_m,
            pitch_m,
            k_t: thrust.k.value,
            k_q: torque.k.value,
        },
        thrust.k,
        Some(torque.k),
        None,
        g.runs.clone(),
    );
    Ok((report, params))
}

/// The constants the motor needs in full (b0 = K_t/(J R_a) and the model of eqs. 16–20).
const MOTOR_REQUIRED: [&str; 5] = ["K_t", "K_e", "R_a", "I₀", "J"];

impl MotorIdentification {
    /// Nothing identified, and why.
    fn failed(status: MotorStatus, error: String, runs: Vec<String>, without: Vec<String>) -> Self {
        Self {
            constants: MotorConstants::default(),
            status,
            error: Some(error),
            runs,
            runs_without_rig_files: without,
            kv_rpm_per_v: None,
            dynamic: None,
            notes: Vec::new(),
        }
    }

    /// The motor of the parameter file, when anything was identified.
    fn parameters(&self) -> Option<MotorConstants> {
        (!self.constants.is_empty()).then(|| self.constants.clone())
    }
}

/// Identifies the motor from the rig folders of one propeller's runs (all of them pooled
/// into one data set). Blocking (file reads and the step fit). `root` (the data
/// directory) is shown as `<data>` in the messages.
fn identify_motor(dirs: &RigDirs, pole_pairs: Option<u32>, root: &FsPath) -> MotorIdentification {
    let root = root.display().to_string();
    let scrub = |s: &str| s.replace(&root, "<data>");
    let without: Vec<String> = dirs
        .iter()
        .filter(|(_, d)| d.is_none())
        .map(|(id, _)| id.clone())
        .collect();
    let mut runs = Vec::new();
    let mut errors = Vec::new();
    let mut pooled: Option<identify::dataset::Dataset> = None;
    for (id, dir) in dirs {
        let Some(dir) = dir else { continue };
        match identify::import::load(dir, &identify::import::ImportOptions::default()) {
            Ok(ds) => {
                runs.push(id.clone());
                match pooled.as_mut() {
                    None => pooled = Some(ds),
                    Some(p) => {
                        p.points.extend(ds.points);
                        p.steps.extend(ds.steps);
                        p.meta.notes.extend(ds.meta.notes);
                    }
                }
            }
            Err(e) => errors.push(format!("run {id}: {}", scrub(&e.to_string()))),
        }
    }
    let Some(ds) = pooled else {
        let error = if errors.is_empty() {
            format!(
                "no rig files: the runs ({}) were made before sweeps wrote stand-driver's run files (rig/raw.csv, rig/summary.csv); the motor needs the motor voltage and current they hold: run a new sweep",
                without.join(", ")
            )
        } else {
            format!("the rig files could not be imported: {}", errors.join("; "))
        };
        let status = if errors.is_empty() {
            MotorStatus::NoRigFiles
        } else {
            MotorStatus::Failed
        };
        return MotorIdentification::failed(status, error, runs, without);
    };
    let fit = fit_motor(&ds, &MotorFitOptions::for_dataset(&ds));
    // The importer says why a run's raw samples gave no duty steps; that, not "no time
    // series", is why J, B and T_f are missing.
    let transient_whys: Vec<String> = ds
        .meta
        .notes
        .iter()
        .filter_map(|n| {
            n.split_once(" not identifiable from the sweep: ")
                .map(|(_, why)| why.to_owned())
                .or_else(|| {
                    n.contains("duty-step transients not read")
                        .then(|| n.clone())
                })
        })
        .collect();
    let not_identifiable: Vec<NotIdentifiable> = fit
        .not_identifiable
        .iter()
        .map(|n| {
            let mut n = n.clone();
            if ds.steps.is_empty()
                && !transient_whys.is_empty()
                && ["j", "b", "t_f"].contains(&n.parameter.as_str())
            {
                n.reason = transient_whys.join("; ");
            }
            n.reason = scrub(&n.reason);
            n
        })
        .collect();
    let mut notes: Vec<String> = ds
        .meta
        .notes
        .iter()
        .chain(&fit.notes)
        .chain(&errors)
        .map(|n| scrub(n))
        .collect();
    let mut constants = MotorConstants::from_fit(&fit, pole_pairs);
    constants.not_identifiable = not_identifiable;
    if constants
        .k_t_source
        .as_deref()
        .is_some_and(|s| s.starts_with("K_e"))
    {
        notes.push("K_t taken equal to K_e (paper eq. 19): no torque with motor current to fit Q = K_t (I − I₀)".to_owned());
    }
    let estimates = constants.estimates();
    let identified = estimates
        .iter()
        .filter(|(sym, e)| MOTOR_REQUIRED.contains(sym) && e.is_some())
        .count();
    let (status, error) = match identified {
        n if n == MOTOR_REQUIRED.len() => (MotorStatus::Identified, None),
        0 => (
            MotorStatus::Failed,
            Some(format!(
                "no motor constant could be identified: {}",
                constants
                    .not_identifiable
                    .iter()
                    .map(|n| format!("{}: {}", symbol(&n.parameter), n.reason))
                    .collect::<Vec<_>>()
                    .join("; ")
            )),
        ),
        _ => (MotorStatus::Partial, None),
    };
    MotorIdentification {
        constants,
        status,
        error,
        runs,
        runs_without_rig_files: without,
        kv_rpm_per_v: fit.kv_rpm_per_v,
        dynamic: fit.dynamic.as_ref().map(|d| DynamicSummary {
            sample_period_s: d.sample_period_s,
            mechanical_time_constant_s: d.mechanical_time_constant_s,
            rmse_speed_rad_s: d.rmse_speed_rad_s,
            iterations: d.iterations,
            steps: ds.steps.len(),
        }),
        notes,
    }
}

/// Fits C_th and C_q per propeller from stored sweeps (through-origin least squares with
/// residual diagnostics) and the motor (paper eqs. 16–20) from their rig files; stores the
/// parameter file and makes it the server's current parameters.
#[utoipa::path(post, path = "/identify", tag = "identify",
    request_body(content = IdentifyRequest, description = "`{}`: the latest finished sweep of each propeller."),
    responses(
        (status = 200, description = "The fits", body = IdentifyReport),
        (status = 400, description = "The body does not match the schema", body = ErrorBody),
        (status = 409, description = "No sweep runs stored yet (`no_sweeps`)", body = ErrorBody),
        (status = 422, description = "A run that is not a sweep or does not exist (`runs[i]`), too few spinning steps, or a fit that fails (`fit_failed`)", body = ErrorBody),
        (status = 500, description = "A stored run is damaged (`run_unreadable`) or the parameters could not be stored", body = ErrorBody),
    ))]
pub async fn identify(
    State(state): State<AppState>,
    ApiJson(req): ApiJson<IdentifyRequest>,
) -> Result<ApiJson<IdentifyReport>, ApiError> {
    let groups = load_groups(&state, &req)?;
    let mut fits = Vec::with_capacity(groups.len());
    for (prop, g) in &groups {
        fits.push(fit_group(prop, g)?);
    }
    // File reads and the step fit block: off the runtime's threads.
    let dirs: Vec<(RigDirs, Option<u32>)> = groups
        .values()
        .map(|g| {
            let pole_pairs = g.rig_meta().and_then(|m| m.motor.pole_pairs);
            (g.rig_dirs.clone(), pole_pairs)
        })
        .collect();
    let root = state.storage.root().to_owned();
    let motors = tokio::task::spawn_blocking(move || {
        dirs.iter()
            .map(|(d, pole_pairs)| identify_motor(d, *pole_pairs, &root))
            .collect::<Vec<_>>()
    })
    .await
    .unwrap_or_else(|e| {
        // A fit that panicked is a failed motor fit, not a failed request.
        let error = format!("the motor fit stopped unexpectedly: {e}");
        groups
            .values()
            .map(|_| {
                MotorIdentification::failed(
                    MotorStatus::Failed,
                    error.clone(),
                    Vec::new(),
                    Vec::new(),
                )
            })
            .collect()
    });
    let mut props = BTreeMap::new();
    let mut file = ParamFile::new(
        crate::jobs::new_id("params"),
        rfc3339_now(),
        state.info().label.clone(),
    );
    for ((prop, (mut report, mut p)), motor) in groups.keys().zip(fits).zip(motors) {
        p.motor = motor.parameters();
        report.motor = motor;
        props.insert(prop.clone(), report);
        file.propellers.insert(prop.clone(), p);
    }
    state
        .storage
        .save_params(&file)
        .map_err(|e| storage_error(&state, e))?;
    let id = file.id.clone();
    *state
        .params
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner) = Some(file);
    Ok(ApiJson(IdentifyReport {
        propellers: props,
        params_url: format!("/api/params/{id}"),
        params_id: id,
    }))
}

/// The current parameters (the last identified, kept across restarts).
#[utoipa::path(get, path = "/params/latest", operation_id = "get_latest_params", tag = "identify",
    responses(
        (status = 200, description = "The parameter file", body = ParamFile),
        (status = 404, description = "Nothing identified yet", body = ErrorBody),
    ))]
pub async fn latest(State(state): State<AppState>) -> Result<ApiJson<ParamFile>, ApiError> {
    state.current_params().map(ApiJson).ok_or_else(|| {
        ApiError::not_found(
            "no identified parameters yet: run a sweep, then identify (POST /api/identify)",
        )
    })
}

/// The `{id}` of a parameter file's path.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Path)]
pub struct ParamsPath {
    /// The parameter file's id (`params-…`).
    #[param(pattern = r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}$")]
    pub id: String,
}

/// A stored parameter file (identify's format 2: `thrustlab sim --params`, the exports).
#[utoipa::path(get, path = "/params/{id}", operation_id = "get_params", tag = "identify", params(ParamsPath),
    responses(
        (status = 200, description = "The parameter file", body = ParamFile),
        (status = 404, description = "No such parameter file", body = ErrorBody),
        (status = 500, description = "The stored file is damaged", body = ErrorBody),
    ))]
pub async fn params(
    State(state): State<AppState>,
    Path(ParamsPath { id }): Path<ParamsPath>,
) -> Result<ApiJson<ParamFile>, ApiError> {
    state
        .storage
        .load_params(&id)
        .map_err(|e| storage_error(&state, e))?
        .map(ApiJson)
        .ok_or_else(|| ApiError::not_found(format!("no parameter file `{id}`")))
}
