//! The HTTP API (`/api/...`), the pages and the static assets, as one axum router. Every
//! API route is registered with its `#[utoipa::path]` description, so `/api/openapi.json`
//! is generated from the same handlers and types that serve the requests
//! ([`crate::openapi`]).

pub mod analysis;
pub mod exports;
pub mod identify;
pub mod jobs;
pub mod limits;
pub mod pages;
pub mod rig;
pub mod rig_jobs;
pub mod runs;
pub mod scenarios;
pub mod simulations;
pub mod stream;

use axum::Router;
use axum::extract::{DefaultBodyLimit, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use serde::{Deserialize, Serialize};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use crate::AppState;
use crate::error::{ApiError, ApiJson};

/// The API's routes (relative to `/api`), each with its description.
pub fn api_routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(health))
        .routes(routes!(openapi_json))
        .routes(routes!(rig::status))
        .routes(routes!(rig::arm))
        .routes(routes!(rig::disarm))
        .routes(routes!(rig::estop))
        .routes(routes!(rig::tare))
        .routes(routes!(rig::clear))
        .routes(routes!(rig::duty))
        .routes(routes!(rig::mount))
        .routes(routes!(rig::heartbeat))
        .routes(routes!(limits::get, limits::set))
        .routes(routes!(jobs::active))
        .routes(routes!(rig_jobs::create_sweep))
        .routes(routes!(rig_jobs::get_sweep, rig_jobs::delete_sweep))
        .routes(routes!(rig_jobs::cancel_sweep))
        .routes(routes!(rig_jobs::create_speed_test))
        .routes(routes!(rig_jobs::speed_test_defaults))
        .routes(routes!(
            rig_jobs::get_speed_test,
            rig_jobs::delete_speed_test
        ))
        .routes(routes!(rig_jobs::cancel_speed_test))
        .routes(routes!(scenarios::list))
        .routes(routes!(simulations::create))
        .routes(routes!(simulations::get, simulations::delete))
        .routes(routes!(simulations::cancel))
        .routes(routes!(runs::list))
        .routes(routes!(runs::get, runs::delete))
        .routes(routes!(runs::report))
        .routes(routes!(analysis::get))
        .routes(routes!(identify::identify))
        .routes(routes!(identify::latest))
        .routes(routes!(identify::params))
        .routes(routes!(exports::download))
        .routes(routes!(exports::list))
        // Described by hand in `crate::openapi` (a wildcard and a stream).
        .route("/runs/{id}/files/{*name}", get(runs::file))
        .route("/stream", get(stream::stream))
}

/// The router of the whole server.
pub fn app(state: AppState) -> Router {
    let (api, _) = api_routes().split_for_parts();
    let api = api.fallback(api_not_found);
    Router::new()
        .route("/", get(pages::index))
        .route("/{page}", get(pages::page))
        .route("/static/{*path}", get(pages::asset))
        .nest("/api", api)
        .layer(axum::middleware::map_response(json_method_not_allowed))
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
        format!("no API endpoint {} (see /api/openapi.json)", uri.path()),
    )
}

/// axum answers a known path with an unknown method with an empty 405: give it the error
/// body. (The `Allow` header is added by axum's method router after this layer has run,
/// so the message points to it rather than repeating it.)
async fn json_method_not_allowed(resp: Response) -> Response {
    if resp.status() != StatusCode::METHOD_NOT_ALLOWED
        || resp.headers().contains_key(header::CONTENT_TYPE)
    {
        return resp;
    }
    ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        "method_not_allowed",
        "this path does not take this method: the Allow header lists those it takes (see /api/openapi.json)",
    )
    .into_response()
}

/// `GET /api/health`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Health {
    /// Always `ok`.
    pub status: String,
    /// Server version.
    pub version: String,
    /// The rig's label (`virtual` or its addresses).
    pub rig: String,
}

/// Liveness, version and rig.
#[utoipa::path(get, path = "/health", tag = "server",
    responses((status = 200, description = "The server runs", body = Health)))]
pub async fn health(State(state): State<AppState>) -> ApiJson<Health> {
    ApiJson(Health {
        status: "ok".into(),
        version: state.version.to_owned(),
        rig: state.info().label.clone(),
    })
}

/// This description of the API (OpenAPI 3.1), generated from the handlers and their types.
#[utoipa::path(get, path = "/openapi.json", operation_id = "openapi", tag = "server",
    responses((status = 200, description = "The OpenAPI 3.1 document", body = Object)))]
pub async fn openapi_json() -> impl IntoResponse {
    ApiJson(crate::openapi::document())
}
