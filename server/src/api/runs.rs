//! `/api/runs`: the stored runs, their files, deletion.

use axum::extract::{Path, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use serde_json::{Value, json};

use crate::AppState;
use crate::error::{ApiError, ApiJson};

fn storage_error(e: crate::storage::StorageError) -> ApiError {
    ApiError::internal(e.to_string())
}

/// `GET /api/runs`: newest first.
pub async fn list(State(state): State<AppState>) -> Result<ApiJson<Value>, ApiError> {
    let runs = state.storage.list_runs().map_err(storage_error)?;
    Ok(ApiJson(json!(runs)))
}

/// `GET /api/runs/{id}`: metadata, result and the download URLs of its files (a sweep's
/// rig files are named `rig/raw.csv`, `rig/summary.csv` and `rig/run.json`).
pub async fn get(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<ApiJson<Value>, ApiError> {
    match state.storage.load_run(&id).map_err(storage_error)? {
        Some((meta, result)) => {
            let mut v = json!(meta);
            if let Some(o) = v.as_object_mut() {
                o.insert("result".into(), result);
                let files: Vec<Value> = meta
                    .files
                    .iter()
                    .map(|f| json!({"name": f, "url": format!("/api/runs/{id}/files/{f}")}))
                    .collect();
                o.insert("downloads".into(), json!(files));
            }
            Ok(ApiJson(v))
        }
        None => Err(ApiError::not_found(format!("no run with id `{id}`"))),
    }
}

/// `GET /api/runs/{id}/files/{*name}`: a download. Only a file the run lists is served, so
/// no name (`..`, absolute, backslashes, percent-encoded) leads out of the run's folder.
pub async fn file(
    State(state): State<AppState>,
    Path((id, name)): Path<(String, String)>,
) -> Result<Response, ApiError> {
    let Some(bytes) = state.storage.run_file(&id, &name).map_err(storage_error)? else {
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

/// `DELETE /api/runs/{id}`.
pub async fn delete(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<ApiJson<Value>, ApiError> {
    if state.storage.delete_run(&id).map_err(storage_error)? {
        Ok(ApiJson(json!({"id": id, "deleted": true})))
    } else {
        Err(ApiError::not_found(format!("no run with id `{id}`")))
    }
}
