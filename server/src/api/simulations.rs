//! `/api/simulations`: the double-loop altitude simulation of the `control` crate
//! ([`crate::simulation`]). No rig control is needed, but a simulation counts against the
//! job quota; it runs on a blocking worker, one simulation job at a time, and is stored as
//! a run.

use axum::Extension;
use axum::extract::{Path, State};
use axum::http::StatusCode;

use crate::AppState;
use crate::api::jobs::{self, JobPath};
use crate::error::{ApiError, ApiJson, ErrorBody};
use crate::jobs::{CancelResponse, Deleted, Job, JobAccepted, JobKind, JobResult, JobStatus};
use crate::security::Session;
use crate::simulation::{SimulationReport, SimulationRequest, compute};
use crate::storage::{RunMeta, rfc3339_now};

/// Starts a simulation (ADRC and/or PID on a scenario, optionally a Monte Carlo study).
#[utoipa::path(post, path = "/simulations", operation_id = "create_simulation", tag = "simulations",
    request_body(content = SimulationRequest, description = "All fields optional: `{}` is case 1 with both controllers."),
    responses(
        (status = 202, description = "Queued", body = JobAccepted,
            headers(("location" = String, description = "The job's URL"))),
        (status = 400, description = "The body does not match the schema (the field is named)", body = ErrorBody),
        (status = 422, description = "Valid values that do not fit together: a Monte Carlo study over the simulated-time budget", body = ErrorBody),
        (status = 429, description = "Too many jobs queued or running (yours or the server's); retry after `retry_after_s`", body = ErrorBody),
    ))]
pub async fn create(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
    ApiJson(req): ApiJson<SimulationRequest>,
) -> Result<
    (
        StatusCode,
        [(axum::http::HeaderName, String); 1],
        ApiJson<JobAccepted>,
    ),
    ApiError,
> {
    let scenario = req.validate()?;
    let ctl = jobs::create(&state, JobKind::Simulation, &s.0)?;
    let resp = jobs::accepted(&ctl, JobKind::Simulation);
    let st = state.clone();
    tokio::spawn(async move {
        let Ok(_slot) = st.sim_queue.clone().acquire_owned().await else {
            ctl.finish(JobStatus::Failed, "the simulation queue closed", None);
            return;
        };
        if ctl.is_cancelled() {
            ctl.finish(JobStatus::Cancelled, "cancelled while queued", None);
            return;
        }
        ctl.running("simulating");
        let job = ctl.clone();
        let r = req.clone();
        let params = st.current_params();
        let out =
            tokio::task::spawn_blocking(move || compute(&r, &scenario, params.as_ref(), &job))
                .await;
        let (report, csv) = match out {
            Ok(Ok(Some(x))) => x,
            Ok(Ok(None)) => {
                ctl.finish(JobStatus::Cancelled, "cancelled", None);
                return;
            }
            Ok(Err(e)) => {
                ctl.finish(JobStatus::Failed, &format!("simulation failed: {e}"), None);
                return;
            }
            Err(e) => {
                ctl.finish(JobStatus::Failed, &format!("simulation crashed: {e}"), None);
                return;
            }
        };
        let meta = RunMeta {
            id: ctl.id().to_owned(),
            kind: JobKind::Simulation,
            created: rfc3339_now(),
            label: req.run_label(),
            prop: None,
            status: JobStatus::Done,
            files: vec!["series.csv".into(), "run.json".into()],
        };
        jobs::persist(
            &st,
            &ctl,
            meta,
            JobResult::Simulation(Box::new(report)),
            vec![("series.csv".into(), csv)],
            "done",
        );
    });
    Ok(resp)
}

/// A simulation: its state, and its report once done.
#[utoipa::path(get, path = "/simulations/{id}", operation_id = "get_simulation", tag = "simulations", params(JobPath),
    responses(
        (status = 200, description = "The job", body = Job<SimulationReport>),
        (status = 404, description = "No such simulation", body = ErrorBody),
        (status = 500, description = "Its stored run is unreadable (`run_unreadable`)", body = ErrorBody),
    ))]
pub async fn get(
    State(state): State<AppState>,
    Path(JobPath { id }): Path<JobPath>,
) -> Result<ApiJson<Job<SimulationReport>>, ApiError> {
    jobs::job::<SimulationReport>(&state, &id).map(ApiJson)
}

/// Cancels a simulation (a queued one ends at once; a running Monte Carlo study stops
/// within one simulation per core). Nothing is stored.
#[utoipa::path(post, path = "/simulations/{id}/cancel", operation_id = "cancel_simulation", tag = "simulations", params(JobPath),
    responses(
        (status = 200, description = "Cancelled, or had already ended", body = CancelResponse),
        (status = 404, description = "No such simulation in this process", body = ErrorBody),
    ))]
pub async fn cancel(
    State(state): State<AppState>,
    Path(JobPath { id }): Path<JobPath>,
) -> Result<ApiJson<CancelResponse>, ApiError> {
    jobs::cancel(&state, &id, JobKind::Simulation)
        .await
        .map(ApiJson)
}

/// Deletes a simulation: cancelled if live, its run removed; it is gone (404) afterwards.
#[utoipa::path(delete, path = "/simulations/{id}", operation_id = "delete_simulation", tag = "simulations", params(JobPath),
    responses(
        (status = 200, description = "Deleted", body = Deleted),
        (status = 404, description = "No such simulation", body = ErrorBody),
    ))]
pub async fn delete(
    State(state): State<AppState>,
    Path(JobPath { id }): Path<JobPath>,
) -> Result<ApiJson<Deleted>, ApiError> {
    jobs::delete(&state, &id, JobKind::Simulation)
        .await
        .map(ApiJson)
}
