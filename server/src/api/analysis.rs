//! `GET /api/runs/{id}/analysis`: what identify makes of one sweep's run files (its
//! `rig/` folder), for the pages' tables and plots: identify's report entry as
//! `thrustlab identify --json` gives it (constants with intervals, fit, diagnostics, the
//! per-step power and efficiency with RCbenchmark's meanings, the throttle curve), the
//! steps it was made from, and the fitted models sampled for plotting. All SI.

use axum::extract::{Path, State};
use identify::dataset::Point;
use identify::import::{ImportOptions, RUN_SUMMARY, load};
use identify::report::{PropellerReport, analyse, entry};
use serde::Serialize;

use crate::AppState;
use crate::api::jobs::JobPath;
use crate::error::{ApiError, ApiJson, ErrorBody};
use crate::jobs::JobKind;

/// Points in each sampled model curve.
const CURVE_POINTS: usize = 60;

/// One point of the thrust model `F = k_T ω²` with its 95 % band.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct SpeedModelPoint {
    /// Mechanical speed, rad/s.
    pub speed_rad_s: f64,
    /// Model thrust, N.
    pub thrust_n: f64,
    /// Lower end of the 95 % band, N.
    pub lo_n: f64,
    /// Upper end of the 95 % band, N.
    pub hi_n: f64,
}

/// One point of the throttle curve (thrust against the normalised command).
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct CommandModelPoint {
    /// Command, 0–1.
    pub command: f64,
    /// Model thrust, N.
    pub thrust_n: f64,
}

/// `GET /api/runs/{id}/analysis`.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct RunAnalysis {
    /// The run.
    pub run_id: String,
    /// identify's report of the run (`performance[i]` is of `points[i]`).
    pub report: PropellerReport,
    /// The per-step means identify read from `rig/summary.csv`.
    pub points: Vec<Point>,
    /// The thrust model against speed, 0 to the fastest step.
    pub speed_model: Vec<SpeedModelPoint>,
    /// The throttle curve against the command, 0–1 (empty without commands).
    pub command_model: Vec<CommandModelPoint>,
}

/// What identify makes of a sweep's run files: constants with intervals, fit,
/// diagnostics, per-step power and efficiency, the throttle curve, and the models sampled
/// for plotting.
#[utoipa::path(get, path = "/runs/{id}/analysis", operation_id = "get_run_analysis", tag = "runs", params(JobPath),
    responses(
        (status = 200, description = "The analysis", body = RunAnalysis),
        (status = 404, description = "No such run", body = ErrorBody),
        (status = 409, description = "Not a sweep with rig files (`no_rig_files`)", body = ErrorBody),
        (status = 422, description = "The run files do not make a fit (`analysis_failed`)", body = ErrorBody),
        (status = 500, description = "The run is damaged or unreadable (`run_unreadable`)", body = ErrorBody),
    ))]
pub async fn get(
    State(state): State<AppState>,
    Path(JobPath { id }): Path<JobPath>,
) -> Result<ApiJson<RunAnalysis>, ApiError> {
    let Some((meta, _)) = state
        .storage
        .load_run(&id)
        .map_err(|e| crate::api::jobs::storage_error(&state, e))?
    else {
        return Err(ApiError::not_found(format!("no run with id `{id}`")));
    };
    let rig = state.storage.root().join("runs").join(&id).join("rig");
    if meta.kind != JobKind::Sweep || !rig.join(RUN_SUMMARY).is_file() {
        return Err(ApiError::conflict(
            "no_rig_files",
            format!("run `{id}` has no sweep run files (rig/summary.csv) to analyse"),
        ));
    }
    let root = state.storage.root().display().to_string();
    let failed = |m: String| {
        ApiError::new(
            axum::http::StatusCode::UNPROCESSABLE_ENTITY,
            "analysis_failed",
            m.replace(&root, "<data>"),
        )
    };
    let run_id = id.clone();
    let analysed = tokio::task::spawn_blocking(move || {
        let ds = load(&rig, &ImportOptions::default()).map_err(|e| e.to_string())?;
        let points = ds.points.clone();
        let a = analyse(ds, None).map_err(|e| e.to_string())?;
        let report = entry(&a, None).ok_or_else(|| {
            "the run has fewer than two steps with thrust: nothing to fit".to_owned()
        })?;
        let speed_model = match &a.propeller {
            Some(f) => {
                let w_max = f.thrust.speeds_rad_s.iter().copied().fold(0.0, f64::max);
                (0..=CURVE_POINTS)
                    .map(|i| {
                        let w = w_max * i as f64 / CURVE_POINTS as f64;
                        let (lo_n, hi_n) = f.thrust.band95(w);
                        SpeedModelPoint {
                            speed_rad_s: w,
                            thrust_n: f.thrust.predict(w),
                            lo_n,
                            hi_n,
                        }
                    })
                    .collect()
            }
            None => Vec::new(),
        };
        let command_model = report
            .throttle_curve
            .as_ref()
            .map(|c| {
                (0..=CURVE_POINTS)
                    .map(|i| {
                        let u = i as f64 / CURVE_POINTS as f64;
                        CommandModelPoint {
                            command: u,
                            thrust_n: c.thrust(u),
                        }
                    })
                    .collect()
            })
            .unwrap_or_default();
        Ok::<_, String>(RunAnalysis {
            run_id,
            report,
            points,
            speed_model,
            command_model,
        })
    })
    .await
    .map_err(|e| ApiError::internal(format!("the analysis stopped unexpectedly: {e}")))?
    .map_err(failed)?;
    let mut analysed = analysed;
    analysed.report.source = analysed.report.source.replace(&root, "<data>");
    analysed.report.notes = analysed
        .report
        .notes
        .iter()
        .map(|n| n.replace(&root, "<data>"))
        .collect();
    Ok(ApiJson(analysed))
}
