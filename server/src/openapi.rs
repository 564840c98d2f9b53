//! The OpenAPI 3.1 description served at `/api/openapi.json`, generated with `utoipa`
//! from the handlers' `#[utoipa::path]` attributes and the request and response types
//! (their serde attributes give the required fields, `additionalProperties: false` and the
//! enums; [`crate::bounds`] the numeric bounds). What this module adds by hand: the title
//! and tags, the routes axum registers as wildcards or streams, the answers every route
//! can give (401/403 of the guard, 408/413/415 of a body), the security schemes and the
//! links from a creation to its resource.
//!
//! utoipa was chosen for being generated from the Rust types at compile time (no schema
//! drifting from the code), maintained, and integrated with axum (`utoipa-axum` registers
//! each route with its description, so an undocumented route is a visible exception).

use std::sync::OnceLock;

use utoipa::OpenApi;
use utoipa::openapi::path::{Operation, PathItem};
use utoipa::openapi::response::{Response, ResponseBuilder};
use utoipa::openapi::security::{ApiKey, ApiKeyValue, HttpAuthScheme, HttpBuilder, SecurityScheme};
use utoipa::openapi::{Content, Ref, RefOr};

use crate::api::api_routes;
use crate::error::ErrorBody;

/// The parts of the description that are not a route's.
#[derive(OpenApi)]
#[openapi(
    info(
        title = "thrustlab",
        description = "The thrust bench's HTTP API: the rig (arm, manual duty, emergency stop), sweeps and speed tests on it, altitude simulations, stored runs and identification. Numbers are SI unless a field's name says otherwise (`_rpm`, `_pct`). Errors are `{\"error\": {\"code\", \"message\", \"field\"?}}`: 400 the request does not match this description, 422 it does but its values do not fit together or this bench, 409 the rig's state refuses it, 429 too many jobs. See docs/api.md.",
        license(name = "MIT OR Apache-2.0"),
    ),
    paths(crate::api::runs::file),
    components(schemas(ErrorBody)),
    tags(
        (name = "server", description = "Health and this description"),
        (name = "rig", description = "The rig: state, arming, manual duty, emergency stop. Control is a 2 s lease renewed by each request of the controlling session"),
        (name = "jobs", description = "Jobs queued or running"),
        (name = "sweeps", description = "Propeller sweeps on the rig"),
        (name = "speed tests", description = "Closed-loop speed steps (ADRC, PID) on the rig"),
        (name = "simulations", description = "Double-loop altitude simulations and Monte Carlo studies"),
        (name = "runs", description = "Stored runs and their files"),
        (name = "identify", description = "Propeller and motor constants from stored sweeps"),
    )
)]
struct ApiDoc;

/// The description as JSON (built once).
pub fn document() -> &'static serde_json::Value {
    static DOC: OnceLock<serde_json::Value> = OnceLock::new();
    DOC.get_or_init(|| {
        let mut v = serde_json::to_value(build()).unwrap_or_default();
        finish_json(&mut v);
        v
    })
}

/// What utoipa's model cannot say: a request body that may be left out (every field of
/// it is optional: an empty body is `{}`), and links (utoipa 5.5 writes a link's
/// `operationId` as `operation_id`).
fn finish_json(doc: &mut serde_json::Value) {
    use serde_json::Value;
    let schemas = doc["components"]["schemas"].clone();
    open_all_of(doc, &schemas);
    let Some(paths) = doc.get_mut("paths").and_then(Value::as_object_mut) else {
        return;
    };
    for item in paths.values_mut() {
        let Some(item) = item.as_object_mut() else {
            continue;
        };
        for op in item.values_mut() {
            if let Some(body) = op.get_mut("requestBody") {
                let schema = &body["content"]["application/json"]["schema"];
                let target = schema["$ref"]
                    .as_str()
                    .and_then(|r| r.rsplit('/').next())
                    .map(|name| &schemas[name]);
                let optional =
                    target.is_some_and(|t| t["required"].as_array().is_none_or(|r| r.is_empty()));
                body["required"] = Value::Bool(!optional);
            }
            let Some(responses) = op.get_mut("responses").and_then(Value::as_object_mut) else {
                continue;
            };
            for resp in responses.values_mut() {
                let Some(links) = resp.get_mut("links").and_then(Value::as_object_mut) else {
                    continue;
                };
                for link in links.values_mut() {
                    if let Some(o) = link.as_object_mut()
                        && let Some(id) = o.remove("operation_id")
                    {
                        o.insert("operationId".into(), id);
                    }
                }
            }
        }
    }
}

/// A type that flattens a closed one (`#[serde(flatten)]` of a type that refuses unknown
/// fields) is an `allOf` whose closed part refuses the other part's fields: JSON Schema
/// checks `additionalProperties` of each part alone. Such parts are inlined open (the
/// whole is what the server reads or writes; it is not closed by the part).
fn open_all_of(v: &mut serde_json::Value, schemas: &serde_json::Value) {
    use serde_json::Value;
    match v {
        Value::Object(o) => {
            if let Some(Value::Array(parts)) = o.get_mut("allOf") {
                for part in parts.iter_mut() {
                    let target = part["$ref"]
                        .as_str()
                        .and_then(|r| r.strip_prefix("#/components/schemas/"))
                        .map(|name| schemas[name].clone());
                    if let Some(t) = target
                        && t["additionalProperties"] == Value::Bool(false)
                    {
                        *part = t;
                    }
                    if let Some(p) = part.as_object_mut()
                        && p.get("additionalProperties") == Some(&Value::Bool(false))
                    {
                        p.remove("additionalProperties");
                    }
                }
            }
            o.values_mut().for_each(|x| open_all_of(x, schemas));
        }
        Value::Array(a) => a.iter_mut().for_each(|x| open_all_of(x, schemas)),
        _ => {}
    }
}

fn error_response(description: &str) -> RefOr<Response> {
    RefOr::T(
        ResponseBuilder::new()
            .description(description)
            .content(
                "application/json",
                Content::new(Some(RefOr::Ref(Ref::from_schema_name("ErrorBody")))),
            )
            .build(),
    )
}

/// Adds `status` to `op` unless it has its own.
fn add(op: &mut Operation, status: &str, description: &str) {
    op.responses
        .responses
        .entry(status.to_owned())
        .or_insert_with(|| error_response(description));
}

fn operations(item: &mut PathItem) -> Vec<&mut Operation> {
    [
        &mut item.get,
        &mut item.post,
        &mut item.put,
        &mut item.patch,
        &mut item.delete,
    ]
    .into_iter()
    .filter_map(|o| o.as_mut())
    .collect()
}

fn build() -> utoipa::openapi::OpenApi {
    let mut doc = ApiDoc::openapi();
    // The file route's description is written for `/runs/{id}/files/{name}`.
    let files = std::mem::take(&mut doc.paths.paths);
    let mut routes = utoipa_axum::router::OpenApiRouter::<crate::AppState>::with_openapi(doc)
        .nest("/api", api_routes())
        .into_openapi();
    for (path, item) in files {
        routes.paths.paths.insert(format!("/api{path}"), item);
    }
    let mut doc = routes;
    doc.info.version = env!("CARGO_PKG_VERSION").to_owned();
    for item in doc.paths.paths.values_mut() {
        for op in operations(item) {
            add(
                op,
                "401",
                "The server needs its access token (`token_required`)",
            );
            add(
                op,
                "403",
                "A Host or Origin that is not this server's (`forbidden_host`, `forbidden_origin`)",
            );
            if op.request_body.is_some() {
                add(
                    op,
                    "408",
                    "The body did not arrive in time (`request_timeout`)",
                );
                add(
                    op,
                    "413",
                    "The body is larger than 64 KiB (`payload_too_large`)",
                );
                add(
                    op,
                    "415",
                    "The body is not `application/json` (`unsupported_media_type`)",
                );
            }
        }
    }
    let components = doc.components.get_or_insert_with(Default::default);
    components.add_security_scheme(
        "token",
        SecurityScheme::Http(
            HttpBuilder::new()
                .scheme(HttpAuthScheme::Bearer)
                .description(Some(
                    "The access token (`--token`), required when the server listens beyond loopback",
                ))
                .build(),
        ),
    );
    components.add_security_scheme(
        "session",
        SecurityScheme::ApiKey(ApiKey::Header(ApiKeyValue::with_description(
            crate::security::SESSION_HEADER,
            "A session id this server issued (the `X-Thrustlab-Session` header of any answer to a request without one); it identifies who controls the rig",
        ))),
    );
    components.add_security_scheme(
        "session_cookie",
        SecurityScheme::ApiKey(ApiKey::Cookie(ApiKeyValue::with_description(
            crate::security::SESSION_COOKIE,
            "The browser's session cookie (HttpOnly, SameSite=Strict)",
        ))),
    );
    doc.security = Some(vec![
        utoipa::openapi::security::SecurityRequirement::default(),
        utoipa::openapi::security::SecurityRequirement::new("session", Vec::<String>::new()),
        utoipa::openapi::security::SecurityRequirement::new("token", Vec::<String>::new()),
    ]);
    add_stream(&mut doc);
    add_links(&mut doc);
    doc
}

/// `GET /api/stream`: Server-Sent Events.
fn add_stream(doc: &mut utoipa::openapi::OpenApi) {
    let op = utoipa::openapi::path::OperationBuilder::new()
        .summary(Some("Live telemetry (50 Hz) and job events"))
        .description(Some(
            "Server-Sent Events: `telemetry` (the rig's readings, a `seq` that counts every record: a gap is what a slow reader skipped) and `job` (a JobEvent). Open jobs are announced first. A stream does not renew the control lease.",
        ))
        .tag("rig")
        .operation_id(Some("stream"))
        .response(
            "200",
            ResponseBuilder::new()
                .description("The event stream")
                .content(
                    "text/event-stream",
                    Content::new(Some(RefOr::T(utoipa::openapi::Schema::Object(
                        utoipa::openapi::ObjectBuilder::new()
                            .schema_type(utoipa::openapi::schema::Type::String)
                            .build(),
                    )))),
                )
                .build(),
        )
        .response("401", error_response("The server needs its access token"))
        .response("403", error_response("A Host that is not this server's"))
        .build();
    doc.paths.paths.insert(
        "/api/stream".into(),
        PathItem::new(utoipa::openapi::HttpMethod::Get, op),
    );
}

/// The links from each `POST` that creates a job to reading, cancelling and deleting it
/// (stateful clients and fuzzers follow them).
fn add_links(doc: &mut utoipa::openapi::OpenApi) {
    use utoipa::openapi::link::LinkBuilder;
    for (collection, tag) in [
        ("sweeps", "Sweep"),
        ("speed-tests", "SpeedTest"),
        ("simulations", "Simulation"),
    ] {
        let Some(post) = doc
            .paths
            .paths
            .get_mut(&format!("/api/{collection}"))
            .and_then(|i| i.post.as_mut())
        else {
            continue;
        };
        let Some(RefOr::T(accepted)) = post.responses.responses.get_mut("202") else {
            continue;
        };
        for (name, op) in [
            (format!("Get{tag}"), "get"),
            (format!("Cancel{tag}"), "cancel"),
            (format!("Delete{tag}"), "delete"),
        ] {
            let operation_id = match op {
                "get" => get_operation_id(collection),
                "cancel" => cancel_operation_id(collection),
                _ => delete_operation_id(collection),
            };
            accepted.links.insert(
                name,
                RefOr::T(
                    LinkBuilder::new()
                        .operation_id(operation_id)
                        .parameter("id", "$response.body#/id")
                        .description("The job this request created")
                        .build(),
                ),
            );
        }
    }
    // A run is a finished job: its id reads the run.
    if let Some(RefOr::T(ok)) = doc
        .paths
        .paths
        .get_mut("/api/simulations/{id}")
        .and_then(|i| i.get.as_mut())
        .and_then(|o| o.responses.responses.get_mut("200"))
    {
        ok.links.insert(
            "GetRun".into(),
            RefOr::T(
                LinkBuilder::new()
                    .operation_id("get_run")
                    .parameter("id", "$response.body#/id")
                    .description("The stored run of this job (once it has ended)")
                    .build(),
            ),
        );
    }
}

fn get_operation_id(collection: &str) -> &'static str {
    match collection {
        "sweeps" => "get_sweep",
        "speed-tests" => "get_speed_test",
        _ => "get_simulation",
    }
}

fn cancel_operation_id(collection: &str) -> &'static str {
    match collection {
        "sweeps" => "cancel_sweep",
        "speed-tests" => "cancel_speed_test",
        _ => "cancel_simulation",
    }
}

fn delete_operation_id(collection: &str) -> &'static str {
    match collection {
        "sweeps" => "delete_sweep",
        "speed-tests" => "delete_speed_test",
        _ => "delete_simulation",
    }
}
