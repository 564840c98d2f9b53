//! The HTTP API (`/api/...`), the pages and the static assets, as one axum router.

pub mod analysis;
pub mod exports;
pub mod identify;
pub mod limits;
pub mod pages;
pub mod rig;
pub mod rig_jobs;
pub mod runs;
pub mod scenarios;
pub mod simulations;
pub mod stream;

use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::http::StatusCode;
use axum::routing::{get, post};
use serde_json::{Value, json};

use crate::AppState;
use crate::error::{ApiError, ApiJson};

/// The router of the whole server.
pub fn app(state: AppState) -> Router {
    let api = Router::new()
        .route("/health", get(health))
        .route("/openapi.json", get(openapi))
        .route("/rig", get(rig::status))
        .route("/rig/arm", post(rig::arm))
        .route("/rig/disarm", post(rig::disarm))
        .route("/rig/estop", post(rig::estop))
        .route("/rig/tare", post(rig::tare))
        .route("/rig/clear", post(rig::clear))
        .route("/rig/duty", post(rig::duty))
        .route("/rig/mount", post(rig::mount))
        .route("/rig/heartbeat", post(rig::heartbeat))
        .route("/rig/limits", get(limits::get).post(limits::set))
        .route("/stream", get(stream::stream))
        .route("/jobs", get(rig_jobs::active))
        .route("/sweeps", post(rig_jobs::create_sweep))
        .route(
            "/sweeps/{id}",
            get(rig_jobs::get_sweep).delete(rig_jobs::cancel_sweep),
        )
        .route("/speed-tests", post(rig_jobs::create_speed_test))
        .route("/speed-tests/defaults", get(rig_jobs::speed_test_defaults))
        .route(
            "/speed-tests/{id}",
            get(rig_jobs::get_speed_test).delete(rig_jobs::cancel_speed_test),
        )
        .route("/scenarios", get(scenarios::list))
        .route("/simulations", post(simulations::create))
        .route(
            "/simulations/{id}",
            get(simulations::get).delete(simulations::cancel),
        )
        .route("/runs", get(runs::list))
        .route("/runs/{id}", get(runs::get).delete(runs::delete))
        // `{*name}`: the rig files of a sweep are in a folder (`rig/raw.csv`).
        .route("/runs/{id}/files/{*name}", get(runs::file))
        .route("/runs/{id}/report", get(runs::report))
        .route("/runs/{id}/analysis", get(analysis::get))
        .route("/identify", post(identify::identify))
        .route("/params/latest", get(identify::latest))
        .route("/params/{id}", get(identify::params))
        .route("/params/{id}/export", get(exports::download))
        .route("/params/{id}/exports", get(exports::list))
        .fallback(api_not_found);
    Router::new()
        .route("/", get(pages::index))
        .route("/{page}", get(pages::page))
        .route("/static/{*path}", get(pages::asset))
        .nest("/api", api)
        .layer(DefaultBodyLimit::max(crate::BODY_LIMIT_BYTES))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            crate::security::guard,
        ))
        .with_state(state)
}

async fn api_not_found(uri: axum::http::Uri) -> ApiError {
    ApiError::new(
        StatusCode::NOT_FOUND,
        "not_found",
        format!("no API endpoint {}", uri.path()),
    )
}

async fn health(state: axum::extract::State<AppState>) -> ApiJson<Value> {
    ApiJson(json!({"status": "ok", "version": state.version, "rig": state.info().label}))
}

async fn openapi() -> ApiJson<Value> {
    ApiJson(crate::openapi::document())
}
