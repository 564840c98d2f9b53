//! `/api/runs`: the stored runs, their files, their reports, deletion.

use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};

use crate::AppState;
use crate::api::jobs::{JobPath, storage_error, unreadable};
use crate::bounds::Bound;
use crate::error::{ApiError, ApiJson, ErrorBody, RequestError};
use crate::jobs::{Deleted, JobKind, JobResult};
use crate::storage::RunMeta;

/// A downloadable file of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Download {
    /// Its name in the run (`steps.csv`, `rig/raw.csv`).
    pub name: String,
    /// Where to get it.
    pub url: String,
}

/// A stored run: its metadata, its result and the URLs of its files.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct RunDetail {
    /// The metadata.
    #[serde(flatten)]
    pub meta: RunMeta,
    /// What the job produced (the report of its kind).
    pub result: JobResult,
    /// Its files.
    pub downloads: Vec<Download>,
}

/// The stored runs, newest first (a damaged run is left out and reported in the server's
/// log).
#[utoipa::path(get, path = "/runs", operation_id = "list_runs", tag = "runs",
    responses(
        (status = 200, description = "The runs", body = Vec<RunMeta>),
        (status = 500, description = "The data directory is unreadable", body = ErrorBody),
    ))]
pub async fn list(State(state): State<AppState>) -> Result<ApiJson<Vec<RunMeta>>, ApiError> {
    let runs = state
        .storage
        .list_runs()
        .map_err(|e| storage_error(&state, e))?;
    Ok(ApiJson(runs))
}

/// Run `id` with its result, typed by its kind.
pub fn run_detail(state: &AppState, id: &str) -> Result<RunDetail, ApiError> {
    let Some((meta, result)) = state
        .storage
        .load_run(id)
        .map_err(|e| storage_error(state, e))?
    else {
        return Err(ApiError::not_found(format!("no run with id `{id}`")));
    };
    let result = JobResult::from_json(meta.kind, result).map_err(|e| unreadable(id, &e))?;
    let downloads = meta
        .files
        .iter()
        .map(|f| Download {
            name: f.clone(),
            url: format!("/api/runs/{id}/files/{f}"),
        })
        .collect();
    Ok(RunDetail {
        meta,
        result,
        downloads,
    })
}

/// A stored run: metadata, result and the download URLs of its files (a sweep's rig
/// files are named `rig/raw.csv`, `rig/summary.csv` and `rig/run.json`).
#[utoipa::path(get, path = "/runs/{id}", operation_id = "get_run", tag = "runs", params(JobPath),
    responses(
        (status = 200, description = "The run", body = RunDetail),
        (status = 404, description = "No such run", body = ErrorBody),
        (status = 500, description = "Its run.json is damaged (`run_unreadable`, naming the run)", body = ErrorBody),
    ))]
pub async fn get(
    State(state): State<AppState>,
    Path(JobPath { id }): Path<JobPath>,
) -> Result<ApiJson<RunDetail>, ApiError> {
    run_detail(&state, &id).map(ApiJson)
}

/// The `{id}` and `{name}` of a run file's path.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Path)]
pub struct FilePath {
    /// The run's id.
    #[param(pattern = r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}$")]
    pub id: String,
    /// A file the run lists (`steps.csv`, `series.csv`, `run.json`, `rig/raw.csv`,
    /// `rig/summary.csv`, `rig/run.json`).
    pub name: String,
}

/// A download. Only a file the run lists is served, so no name (`..`, absolute,
/// backslashes, percent-encoded) leads out of the run's folder. (The route takes the rest
/// of the path: `rig/raw.csv` is one name.)
#[utoipa::path(get, path = "/runs/{id}/files/{name}", operation_id = "get_run_file", tag = "runs", params(FilePath),
    responses(
        (status = 200, description = "The file (CSV with units in the header, or JSON)",
            content((String = "text/csv"), (Object = "application/json")),
            headers(("content-disposition" = String, description = "attachment; filename=\"<id>-<name>\""))),
        (status = 404, description = "No such run or file", body = ErrorBody),
        (status = 500, description = "The run is damaged or unreadable", body = ErrorBody),
    ))]
pub async fn file(
    State(state): State<AppState>,
    Path(FilePath { id, name }): Path<FilePath>,
) -> Result<Response, ApiError> {
    let Some(bytes) = state
        .storage
        .run_file(&id, &name)
        .map_err(|e| storage_error(&state, e))?
    else {
        return Err(ApiError::not_found(format!(
            "run `{id}` has no file `{name}`"
        )));
    };
    let ctype = if name.ends_with(".csv") {
        "text/csv; charset=utf-8"
    } else {
        "application/json"
    };
    // `rig/raw.csv` → `<id>-rig-raw.csv` (a file name has no folders).
    let disposition = format!("attachment; filename=\"{id}-{}\"", name.replace('/', "-"));
    Ok((
        [
            (header::CONTENT_TYPE, ctype.to_owned()),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        bytes,
    )
        .into_response())
}

/// Take-off mass of the vehicle, kg.
pub const MASS: Bound = Bound::left_open(0.0, 10_000.0, "kg");
/// Rotors of the vehicle.
pub const ROTORS: Bound = Bound::count(1, 64);

pub(crate) fn mass_schema() -> utoipa::openapi::Object {
    MASS.nullable_schema("Take-off mass, kg (with `rotors`: the report's hover point)")
}
pub(crate) fn rotors_schema() -> utoipa::openapi::Object {
    ROTORS.nullable_schema("Number of rotors (with `mass_kg`)")
}

/// `GET /api/runs/{id}/report` query: the vehicle, for the exports' hover values.
#[derive(Debug, Default, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields, default)]
#[into_params(parameter_in = Query)]
pub struct ReportQuery {
    /// Take-off mass, kg (with `rotors`).
    #[param(schema_with = mass_schema)]
    pub mass_kg: Option<f64>,
    /// Number of rotors (with `mass_kg`).
    #[param(schema_with = rotors_schema)]
    pub rotors: Option<u32>,
}

impl ReportQuery {
    /// The vehicle it names, if any; the error names the field.
    pub fn vehicle(&self) -> Result<Option<identify::export::Vehicle>, RequestError> {
        vehicle(self.mass_kg, self.rotors)
    }
}

/// The vehicle a query's `mass_kg` and `rotors` name (both or neither); the error names the
/// field.
pub fn vehicle(
    mass_kg: Option<f64>,
    rotors: Option<u32>,
) -> Result<Option<identify::export::Vehicle>, RequestError> {
    MASS.check_opt("mass_kg", mass_kg)?;
    ROTORS.check_opt("rotors", rotors.map(f64::from))?;
    match (mass_kg, rotors) {
        (Some(mass_kg), Some(rotors)) => Ok(Some(identify::export::Vehicle { mass_kg, rotors })),
        (None, None) => Ok(None),
        (Some(_), None) => Err(RequestError::combination(
            "rotors",
            "rotors: mass_kg and rotors go together: give both or neither",
        )),
        (None, Some(_)) => Err(RequestError::combination(
            "mass_kg",
            "mass_kg: mass_kg and rotors go together: give both or neither",
        )),
    }
}

/// The sweep's self-contained HTML report (plots, tables, the fitted constants), from its
/// rig files.
#[utoipa::path(get, path = "/runs/{id}/report", operation_id = "get_run_report", tag = "runs", params(JobPath, ReportQuery),
    responses(
        (status = 200, description = "The report", content_type = "text/html", body = String),
        (status = 400, description = "A query value outside its bounds or of the wrong type", body = ErrorBody),
        (status = 404, description = "No such run", body = ErrorBody),
        (status = 409, description = "Not a sweep with rig files (`no_rig_files`)", body = ErrorBody),
        (status = 422, description = "mass_kg without rotors (or the reverse), or the run files do not make a report (`report_failed`)", body = ErrorBody),
        (status = 500, description = "The run is damaged or unreadable", body = ErrorBody),
    ))]
pub async fn report(
    State(state): State<AppState>,
    Path(JobPath { id }): Path<JobPath>,
    query: Result<Query<ReportQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Response, ApiError> {
    let Query(q) = query.map_err(|e| ApiError::bad_request(e.body_text()))?;
    let vehicle = q.vehicle()?;
    let Some((meta, _)) = state
        .storage
        .load_run(&id)
        .map_err(|e| storage_error(&state, e))?
    else {
        return Err(ApiError::not_found(format!("no run with id `{id}`")));
    };
    let rig = state.storage.root().join("runs").join(&id).join("rig");
    if meta.kind != JobKind::Sweep || !rig.join(identify::import::RUN_SUMMARY).is_file() {
        return Err(ApiError::conflict(
            "no_rig_files",
            format!("run `{id}` has no sweep run files (rig/summary.csv) to report on"),
        ));
    }
    let root = state.storage.root().display().to_string();
    let html = tokio::task::spawn_blocking(move || {
        crate::report::build_report(&[rig], &crate::report::ReportOptions { vehicle })
    })
    .await
    .map_err(|e| ApiError::internal(format!("the report stopped unexpectedly: {e}")))?
    .map_err(|e| {
        ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "report_failed",
            e.to_string().replace(&root, "<data>"),
        )
    })?;
    // The data directory is the server's business: `<data>` stands for it.
    let html = html.replace(&root, "&lt;data&gt;");
    let disposition = format!("inline; filename=\"{id}-report.html\"");
    Ok((
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8".to_owned()),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        html,
    )
        .into_response())
}

/// Deletes a run with all its files (a job of this process with this id is forgotten).
#[utoipa::path(delete, path = "/runs/{id}", operation_id = "delete_run", tag = "runs", params(JobPath),
    responses(
        (status = 200, description = "Deleted", body = Deleted),
        (status = 404, description = "No such run", body = ErrorBody),
        (status = 409, description = "Its job is still running: cancel or delete the job", body = ErrorBody),
        (status = 500, description = "The run could not be removed", body = ErrorBody),
    ))]
pub async fn delete(
    State(state): State<AppState>,
    Path(JobPath { id }): Path<JobPath>,
) -> Result<ApiJson<Deleted>, ApiError> {
    if state
        .jobs
        .get(&id)
        .is_some_and(|v| !v.event.status.is_final())
    {
        return Err(ApiError::conflict(
            "job_running",
            format!(
                "run `{id}` is still being made: cancel its job first (POST …/{id}/cancel) or DELETE the job"
            ),
        ));
    }
    if state
        .storage
        .delete_run(&id)
        .map_err(|e| storage_error(&state, e))?
    {
        state.jobs.forget(&id);
        Ok(ApiJson(Deleted { id, deleted: true }))
    } else {
        Err(ApiError::not_found(format!("no run with id `{id}`")))
    }
}
