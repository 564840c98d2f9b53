//! What the three job collections (`/api/sweeps`, `/api/speed-tests`, `/api/simulations`)
//! share: creation under the quota (429), the 202 answer, reading a job from memory or
//! from its stored run, cancel (keeps partial data), delete (gone afterwards), storing the
//! result, and `GET /api/jobs`.

use axum::extract::State;
use axum::http::{HeaderName, StatusCode, header};
use serde::Deserialize;

use crate::AppState;
use crate::error::{ApiError, ApiJson};
use crate::jobs::{
    CancelResponse, Deleted, Job, JobAccepted, JobCtl, JobEvent, JobKind, JobResult, JobStatus,
    QuotaError, RETRY_AFTER_S, Report,
};
use crate::storage::RunMeta;

/// The `{id}` of a job's path.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Path)]
pub struct JobPath {
    /// The job's id (as `POST` returned it; also its run's id).
    #[param(pattern = r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}$")]
    pub id: String,
}

/// The jobs of this process that have not ended, oldest first.
#[utoipa::path(get, path = "/jobs", operation_id = "list_jobs", tag = "jobs",
    responses((status = 200, description = "Queued and running jobs", body = Vec<JobEvent>)))]
pub async fn active(State(state): State<AppState>) -> ApiJson<Vec<JobEvent>> {
    ApiJson(state.jobs.active())
}

/// A new queued job of `kind` for `session`, or 429 naming the limit.
pub fn create(state: &AppState, kind: JobKind, session: &str) -> Result<JobCtl, ApiError> {
    state.jobs.create(kind, session).map_err(|e| {
        let hint = match e {
            QuotaError::Session { .. } | QuotaError::Global { .. } => RETRY_AFTER_S,
        };
        ApiError::too_many(e.to_string(), hint)
    })
}

/// The 202 answer to a job's creation, with its `Location`.
pub fn accepted(
    ctl: &JobCtl,
    kind: JobKind,
) -> (StatusCode, [(HeaderName, String); 1], ApiJson<JobAccepted>) {
    let a = ctl.accepted(kind);
    (
        StatusCode::ACCEPTED,
        [(header::LOCATION, a.url.clone())],
        ApiJson(a),
    )
}

/// Storage errors as the API shows them: a damaged run file is `run_unreadable` naming the
/// run; no answer shows a path of the server (the data directory is `<data>`).
pub fn storage_error(state: &AppState, e: crate::storage::StorageError) -> ApiError {
    let root = state.storage.root().display().to_string();
    let text = e.to_string().replace(&root, "<data>");
    match e {
        crate::storage::StorageError::Json { .. } => {
            ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "run_unreadable", text)
        }
        _ => ApiError::internal(text),
    }
}

/// The 500 of a stored run `id` whose result is not what its kind makes.
pub fn unreadable(id: &str, e: &serde_json::Error) -> ApiError {
    ApiError::new(
        StatusCode::INTERNAL_SERVER_ERROR,
        "run_unreadable",
        format!(
            "run `{id}`: its run.json is damaged or from an incompatible version ({e}); download it (GET /api/runs/{id}/files/run.json) or delete it"
        ),
    )
}

/// Job `id` whose results are `R`s: from memory, else from its stored run (jobs of an
/// earlier process).
pub fn job<R: Report>(state: &AppState, id: &str) -> Result<Job<R>, ApiError> {
    if let Some(v) = state.jobs.get(id)
        && v.event.kind == R::KIND
    {
        return Ok(v.typed());
    }
    let missing = || ApiError::not_found(format!("no {} with id `{id}`", R::KIND.as_str()));
    match state
        .storage
        .load_run(id)
        .map_err(|e| storage_error(state, e))?
    {
        Some((meta, result)) if meta.kind == R::KIND => {
            let result = JobResult::from_json(R::KIND, result).map_err(|e| unreadable(id, &e))?;
            Ok(Job {
                id: id.to_owned(),
                kind: R::KIND,
                status: meta.status,
                progress: 1.0,
                message: meta.label,
                result: R::from_result(result),
            })
        }
        _ => Err(missing()),
    }
}

/// `POST …/{id}/cancel`: a queued job ends at once; a running rig job stops its motor and
/// stores what it measured.
pub async fn cancel(state: &AppState, id: &str, kind: JobKind) -> Result<CancelResponse, ApiError> {
    let missing = || {
        ApiError::not_found(format!(
            "no {} with id `{id}` in this process",
            kind.as_str()
        ))
    };
    match state.jobs.get(id) {
        Some(v) if v.event.kind == kind => {
            let (cancelled, status) = state.jobs.request_cancel(id).ok_or_else(missing)?;
            if cancelled && kind != JobKind::Simulation {
                state.rig.cancel(id, "cancelled by the operator").await;
            }
            Ok(CancelResponse {
                id: id.to_owned(),
                cancelled,
                status,
            })
        }
        // A stored run of an earlier process has ended.
        _ => match state
            .storage
            .load_run(id)
            .map_err(|e| storage_error(state, e))?
        {
            Some((meta, _)) if meta.kind == kind => Ok(CancelResponse {
                id: id.to_owned(),
                cancelled: false,
                status: meta.status,
            }),
            _ => Err(missing()),
        },
    }
}

/// `DELETE …/{id}`: cancels a live job (the motor to zero), forgets it and deletes its run;
/// afterwards the job is 404.
pub async fn delete(state: &AppState, id: &str, kind: JobKind) -> Result<Deleted, ApiError> {
    let in_memory = state.jobs.get(id).is_some_and(|v| v.event.kind == kind);
    let stored = match state.storage.load_run(id) {
        Ok(Some((meta, _))) => meta.kind == kind,
        Ok(None) => false,
        // A damaged run of this id can still be deleted.
        Err(_) => state.storage.run_exists(id),
    };
    if !in_memory && !stored {
        return Err(ApiError::not_found(format!(
            "no {} with id `{id}`",
            kind.as_str()
        )));
    }
    if in_memory && state.jobs.delete(id) == Some(true) && kind != JobKind::Simulation {
        state.rig.cancel(id, "deleted by the operator").await;
    }
    if stored {
        state
            .storage
            .delete_run(id)
            .map_err(|e| storage_error(state, e))?;
    }
    Ok(Deleted {
        id: id.to_owned(),
        deleted: true,
    })
}

/// Stores the run of a job that ended `status` with `message`, and ends the job; a job
/// deleted meanwhile stores nothing and leaves no files.
pub fn persist(
    state: &AppState,
    ctl: &JobCtl,
    meta: RunMeta,
    result: JobResult,
    files: Vec<(String, Vec<u8>)>,
    message: &str,
) {
    let status = meta.status;
    if ctl.is_deleted() {
        let _ = state.storage.remove_run_dir(ctl.id());
        ctl.finish(JobStatus::Cancelled, "deleted", None);
        return;
    }
    let stored = serde_json::to_value(&result)
        .map_err(|e| e.to_string())
        .and_then(|v| {
            state
                .storage
                .save_run(&meta, &v, &files)
                .map_err(|e| e.to_string())
        });
    match stored {
        Ok(()) => ctl.finish(status, message, Some(result)),
        Err(e) => ctl.finish(
            JobStatus::Failed,
            &format!("{message}; but storing the run failed: {e}"),
            Some(result),
        ),
    }
    // Deleted while it was being stored.
    if ctl.is_deleted() {
        let _ = state.storage.remove_run_dir(ctl.id());
    }
}
