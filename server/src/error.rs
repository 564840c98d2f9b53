//! The API's error type and its JSON shape, [`ErrorBody`]:
//! `{"error": {"code": "snake_case", "message": "...", "field": "plan.count"}}` (`field`, the
//! full path of the request field at fault, when there is one; `retry_after_s` on a 429).
//!
//! Every handler returns [`ApiError`] on failure, and [`ApiJson`] replaces axum's `Json`
//! extractor so that malformed bodies get the same shape with a message naming the field.
//! The statuses: 400 the request does not match its schema (a type, an unknown field, a
//! number outside its declared bounds); 422 it matches but its values do not fit together
//! or this bench ([`RequestError`]); 409 the rig's state refuses it; 429 too many jobs.

use axum::extract::rejection::JsonRejection;
use axum::extract::{FromRequest, Request};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// How long a request body may take to arrive, s: a client that sends its headers and then
/// trickles (or never sends) the body is answered 408 and disconnected.
pub const BODY_TIMEOUT_S: u64 = 10;

/// The JSON body of every 4xx and 5xx answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ErrorBody {
    /// What went wrong.
    pub error: ErrorDetail,
}

/// The error of an [`ErrorBody`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ErrorDetail {
    /// Stable machine-readable code, e.g. `rig_busy`, `invalid_request`, `too_many_jobs`.
    pub code: String,
    /// What was wrong and what to do, naming the field or the resource.
    pub message: String,
    /// The full path of the request field at fault (`plan.count`, `speed_loop.omega_o`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
    /// On a 429: seconds after which a retry may succeed (also the `Retry-After` header).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub retry_after_s: Option<u64>,
}

/// A request that the API refuses for its values, naming the field: either a number outside
/// the bounds its schema declares (400), or values that are each valid but do not fit
/// together or this bench (422). Display is the message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{message}")]
pub struct RequestError {
    /// The full path of the field (`adrc.omega_o`).
    pub field: String,
    /// What is wrong, with the bounds and the unit.
    pub message: String,
    /// Whether the schema says so (400) rather than the combination or the bench (422).
    pub schema: bool,
}

impl RequestError {
    /// `field` breaks its declared bounds.
    pub fn bounds(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            message: message.into(),
            schema: true,
        }
    }

    /// `field` is valid alone but not with the rest of the request or on this bench.
    pub fn combination(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            message: message.into(),
            schema: false,
        }
    }
}

impl From<RequestError> for ApiError {
    fn from(e: RequestError) -> Self {
        let (status, code) = if e.schema {
            (StatusCode::BAD_REQUEST, "invalid_request")
        } else {
            (StatusCode::UNPROCESSABLE_ENTITY, "invalid_values")
        };
        Self {
            field: Some(e.field),
            ..Self::new(status, code, e.message)
        }
    }
}

/// An API error: an HTTP status, a stable snake_case code and a human message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{code}: {message}")]
pub struct ApiError {
    /// HTTP status sent.
    pub status: StatusCode,
    /// Stable machine-readable code, e.g. `rig_busy`.
    pub code: &'static str,
    /// What was wrong, naming the field or the resource.
    pub message: String,
    /// The full path of the request field at fault (`plan.count`), when there is one.
    pub field: Option<String>,
    /// Seconds after which a retry may succeed (429).
    pub retry_after_s: Option<u64>,
}

/// The field a message names first (`plan.count: …`, `adrc.omega_o must …`), if it starts
/// with one.
fn leading_field(message: &str) -> Option<String> {
    let m = message.strip_prefix("request body: ").unwrap_or(message);
    let end = m.find([':', ' '])?;
    let token = &m[..end];
    let ok = !token.is_empty()
        && token.starts_with(|c: char| c.is_ascii_lowercase())
        && token
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || "_.[]".contains(c));
    ok.then(|| token.to_owned())
}

impl ApiError {
    /// An error with an explicit status and code.
    pub fn new(status: StatusCode, code: &'static str, message: impl Into<String>) -> Self {
        Self {
            status,
            code,
            message: message.into(),
            field: None,
            retry_after_s: None,
        }
    }

    /// 400 `invalid_request` naming what was wrong; the field is the one the message starts
    /// with.
    pub fn bad_request(message: impl Into<String>) -> Self {
        let message = message.into();
        let field = leading_field(&message);
        Self {
            field,
            ..Self::new(StatusCode::BAD_REQUEST, "invalid_request", message)
        }
    }

    /// 400 `invalid_request` for `field`.
    pub fn bad_field(field: Option<String>, message: impl Into<String>) -> Self {
        Self {
            field,
            ..Self::new(StatusCode::BAD_REQUEST, "invalid_request", message)
        }
    }

    /// 404 `not_found`.
    pub fn not_found(message: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_FOUND, "not_found", message)
    }

    /// 409 with the given code.
    pub fn conflict(code: &'static str, message: impl Into<String>) -> Self {
        Self::new(StatusCode::CONFLICT, code, message)
    }

    /// 500 `internal` (storage failures and the like).
    pub fn internal(message: impl Into<String>) -> Self {
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", message)
    }

    /// 422 `invalid_values` for `field`: valid alone, not with the rest or on this bench.
    pub fn unprocessable(field: Option<String>, message: impl Into<String>) -> Self {
        Self {
            field,
            ..Self::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid_values", message)
        }
    }

    /// 429 `too_many_jobs`: retry after `retry_after_s`.
    pub fn too_many(message: impl Into<String>, retry_after_s: u64) -> Self {
        Self {
            retry_after_s: Some(retry_after_s),
            ..Self::new(StatusCode::TOO_MANY_REQUESTS, "too_many_jobs", message)
        }
    }

    /// The JSON body.
    pub fn body(&self) -> ErrorBody {
        ErrorBody {
            error: ErrorDetail {
                code: self.code.to_owned(),
                message: self.message.clone(),
                field: self.field.clone(),
                retry_after_s: self.retry_after_s,
            },
        }
    }

    /// 503 `unavailable`: the rig or a component is not there.
    pub fn unavailable(message: impl Into<String>) -> Self {
        Self::new(StatusCode::SERVICE_UNAVAILABLE, "unavailable", message)
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut resp = (self.status, axum::Json(self.body())).into_response();
        if let Some(s) = self.retry_after_s {
            resp.headers_mut()
                .insert(axum::http::header::RETRY_AFTER, s.into());
        }
        // What is left of a body that timed out is not read: the connection cannot go on.
        if self.status == StatusCode::REQUEST_TIMEOUT {
            resp.headers_mut().insert(
                axum::http::header::CONNECTION,
                axum::http::HeaderValue::from_static("close"),
            );
        }
        resp
    }
}

impl From<JsonRejection> for ApiError {
    fn from(r: JsonRejection) -> Self {
        match r {
            JsonRejection::JsonDataError(e) => {
                let text = data_error_text(&e.body_text());
                Self {
                    field: leading_field(&text),
                    ..Self::new(
                        StatusCode::BAD_REQUEST,
                        "invalid_body",
                        format!("request body: {text}"),
                    )
                }
            }
            JsonRejection::JsonSyntaxError(e) => Self::new(
                StatusCode::BAD_REQUEST,
                "invalid_json",
                format!("request body is not valid JSON: {}", e.body_text()),
            ),
            JsonRejection::MissingJsonContentType(_) => Self::new(
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "unsupported_media_type",
                "request body must be JSON with `Content-Type: application/json`",
            ),
            JsonRejection::BytesRejection(e) if e.status() == StatusCode::PAYLOAD_TOO_LARGE => {
                too_large()
            }
            other => Self::new(other.status(), "invalid_body", other.body_text()),
        }
    }
}

/// Keeps serde's path-carrying part of axum's message ("Failed to deserialize the JSON body
/// into the target type: plan.count: invalid type ..."), which names the field.
fn data_error_text(text: &str) -> String {
    text.strip_prefix("Failed to deserialize the JSON body into the target type: ")
        .unwrap_or(text)
        .to_owned()
}

/// `Json<T>` whose rejection is an [`ApiError`]. An empty body counts as `{}` so that every
/// POST can be sent without a body (and without a content type) and use its defaults.
#[derive(Debug, Clone, Copy, Default)]
pub struct ApiJson<T>(pub T);

impl<S, T> FromRequest<S> for ApiJson<T>
where
    T: DeserializeOwned,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        let json_type = req
            .headers()
            .get(axum::http::header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .map(|v| {
                let mime = v
                    .split(';')
                    .next()
                    .unwrap_or("")
                    .trim()
                    .to_ascii_lowercase();
                mime == "application/json" || mime.ends_with("+json")
            });
        let read = axum::body::Bytes::from_request(req, state);
        let bytes = tokio::time::timeout(std::time::Duration::from_secs(BODY_TIMEOUT_S), read)
            .await
            .map_err(|_| {
                ApiError::new(
                    StatusCode::REQUEST_TIMEOUT,
                    "request_timeout",
                    format!("the request body did not arrive within {BODY_TIMEOUT_S} s"),
                )
            })?
            .map_err(|e| {
                if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
                    too_large()
                } else {
                    ApiError::new(e.status(), "invalid_body", e.body_text())
                }
            })?;
        if bytes.iter().all(u8::is_ascii_whitespace) {
            return serde_json::from_str("{}")
                .map(ApiJson)
                .map_err(|e| ApiError::bad_request(format!("request body: {e}")));
        }
        if json_type != Some(true) {
            return Err(ApiError::new(
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "unsupported_media_type",
                "request body must be JSON with `Content-Type: application/json`",
            ));
        }
        let bytes = match serde_json::from_slice::<serde_json::Value>(&bytes) {
            Ok(serde_json::Value::Object(mut body)) => {
                whole_numbers(&mut body);
                serde_json::to_vec(&body).map_or(bytes, axum::body::Bytes::from)
            }
            Ok(other) => {
                return Err(ApiError::bad_request(format!(
                    "request body must be a JSON object, got {}",
                    json_kind(&other)
                )));
            }
            // Not JSON: axum's rejection below says where.
            Err(_) => bytes,
        };
        let axum::Json(v) = axum::Json::<T>::from_bytes(&bytes)?;
        Ok(ApiJson(v))
    }
}

/// Writes every whole number of `body` (`741.0`) as an integer (`741`): JSON Schema's
/// `integer` is any number without a fraction, serde's `u32` only one written without a
/// point. Numbers beyond 2⁵³ are left alone (a float there is not exact).
fn whole_numbers(body: &mut serde_json::Map<String, serde_json::Value>) {
    fn visit(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Number(n) if n.is_f64() => {
                if let Some(x) = n.as_f64()
                    && x.fract() == 0.0
                    && x.abs() <= 9_007_199_254_740_991.0
                {
                    // Exact: |x| ≤ 2⁵³ − 1 and whole.
                    #[allow(clippy::cast_possible_truncation)]
                    let i = x as i64;
                    *v = serde_json::Value::from(i);
                }
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(visit),
            serde_json::Value::Object(o) => o.values_mut().for_each(visit),
            _ => {}
        }
    }
    body.values_mut().for_each(visit);
}

/// A JSON value's kind in words.
fn json_kind(v: &serde_json::Value) -> &'static str {
    match v {
        serde_json::Value::Null => "null",
        serde_json::Value::Bool(_) => "a boolean",
        serde_json::Value::Number(_) => "a number",
        serde_json::Value::String(_) => "a string",
        serde_json::Value::Array(_) => "an array",
        serde_json::Value::Object(_) => "an object",
    }
}

fn too_large() -> ApiError {
    ApiError::new(
        StatusCode::PAYLOAD_TOO_LARGE,
        "payload_too_large",
        format!("request body larger than {} bytes", crate::BODY_LIMIT_BYTES),
    )
}

/// Serialises `T` as the JSON response body.
impl<T: serde::Serialize> IntoResponse for ApiJson<T> {
    fn into_response(self) -> Response {
        axum::Json(self.0).into_response()
    }
}
