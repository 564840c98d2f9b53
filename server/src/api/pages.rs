//! The HTML pages (rendered by the `web` crate) and its static assets.

use axum::extract::{Path, State};
use axum::http::{StatusCode, header};
use axum::response::{Html, IntoResponse, Response};

use crate::AppState;
use crate::error::ApiError;

fn render(state: &AppState, name: &str) -> Response {
    let ctx = web::PageContext {
        version: state.version.to_owned(),
        rig_label: state.info().label.clone(),
    };
    match web::render_page(name, &ctx) {
        Some(Ok(html)) => Html(html).into_response(),
        Some(Err(e)) => ApiError::internal(e.to_string()).into_response(),
        None => ApiError::new(
            StatusCode::NOT_FOUND,
            "not_found",
            format!("no page `/{name}` (pages: {})", web::PAGES.join(", ")),
        )
        .into_response(),
    }
}

/// `GET /`.
pub async fn index(State(state): State<AppState>) -> Response {
    render(&state, "index")
}

/// `GET /{page}`.
pub async fn page(State(state): State<AppState>, Path(name): Path<String>) -> Response {
    if name == "index" {
        return render(&state, "__none__");
    }
    render(&state, &name)
}

/// `GET /static/{path}`.
pub async fn asset(Path(path): Path<String>) -> Response {
    match web::asset(&path) {
        Some((ctype, bytes)) => ([(header::CONTENT_TYPE, ctype)], bytes).into_response(),
        None => ApiError::not_found(format!("no asset `/static/{path}`")).into_response(),
    }
}
