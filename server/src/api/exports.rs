//! `/api/params/{id}/export` and `/api/params/{id}/exports`: the identified constants of a
//! stored parameter file in the files flight stacks and simulators read (identify's
//! `export`, as `thrustlab export` writes them), with the throttle curve and the speed range
//! from the sweep the parameters came from (its `rig/` folder in the data directory).
//! `{id}` is a parameter file's id, or `latest` for the current parameters.

use std::path::{Path as FsPath, PathBuf};

use axum::extract::rejection::QueryRejection;
use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use identify::dataset::Dataset;
use identify::export::{Export, ExportError, ExportInput, Source, Target, Vehicle, export};
use identify::import::{ImportOptions, RUN_SUMMARY, load};
use identify::params::{ParamFile, ParamsError, PropellerParams};
use serde::{Deserialize, Serialize};

use crate::AppState;
use crate::api::identify::ParamsPath;
use crate::api::runs::{mass_schema, rotors_schema};
use crate::bounds::string_schema;
use crate::error::{ApiError, ApiJson, ErrorBody};

/// The query of `/export`: the format, and which propeller and vehicle.
#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct ExportQuery {
    /// The target's file format: `px4`, `ardupilot`, `gazebo`, `rotorpy` or `pybullet`.
    #[param(inline)]
    pub format: Target,
    /// Which propeller of the file (default: the only one).
    #[serde(default)]
    #[param(schema_with = prop_schema)]
    pub prop: Option<String>,
    /// The vehicle's take-off mass, kg, for the hover values (with `rotors`).
    #[serde(default)]
    #[param(schema_with = mass_schema)]
    pub mass_kg: Option<f64>,
    /// The vehicle's number of rotors (with `mass_kg`).
    #[serde(default)]
    #[param(schema_with = rotors_schema)]
    pub rotors: Option<u32>,
}

/// The query of `/exports`: which propeller and vehicle.
#[derive(Debug, Default, Deserialize, utoipa::IntoParams)]
#[serde(deny_unknown_fields, default)]
#[into_params(parameter_in = Query)]
pub struct ExportsQuery {
    /// Which propeller of the file (default: the only one).
    #[param(schema_with = prop_schema)]
    pub prop: Option<String>,
    /// The vehicle's take-off mass, kg, for the hover values (with `rotors`).
    #[param(schema_with = mass_schema)]
    pub mass_kg: Option<f64>,
    /// The vehicle's number of rotors (with `mass_kg`).
    #[param(schema_with = rotors_schema)]
    pub rotors: Option<u32>,
}

impl From<ExportQuery> for ExportsQuery {
    fn from(q: ExportQuery) -> Self {
        Self {
            prop: q.prop,
            mass_kg: q.mass_kg,
            rotors: q.rotors,
        }
    }
}

fn prop_schema() -> utoipa::openapi::Object {
    string_schema(
        1,
        64,
        "The propeller's key in the parameter file (e.g. `15x8`)",
    )
}

/// One target of `GET /api/params/{id}/exports`.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct ExportSummary {
    /// `px4`, `ardupilot`, …
    pub format: Target,
    /// The target as its users name it.
    pub title: String,
    /// The download (`/api/params/{id}/export?format=…`, with the same propeller and
    /// vehicle).
    pub url: String,
    /// The export: file name, values with their origins, what is missing and why,
    /// warnings; `None` when nothing could be written.
    pub export: Option<Export>,
    /// Why nothing could be written.
    pub error: Option<String>,
}

/// `GET /api/params/{id}/exports`.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct ExportList {
    /// The parameter file.
    pub params_id: String,
    /// The propeller exported.
    pub prop: String,
    /// The run the throttle curve and speed range came from (`None`: none of the
    /// parameters' runs has its rig files any more).
    pub run: Option<String>,
    /// The vehicle the hover values are for.
    pub vehicle: Option<Vehicle>,
    /// One entry per target, in the command line's order.
    pub exports: Vec<ExportSummary>,
}

/// What both endpoints work from.
struct Prepared {
    /// The parameter file's id.
    id: String,
    /// The propeller's key in the file.
    prop: String,
    params: PropellerParams,
    run: Option<(String, Dataset)>,
    vehicle: Option<Vehicle>,
}

fn query<T>(q: Result<Query<T>, QueryRejection>) -> Result<T, ApiError> {
    let Query(q) = q.map_err(|e| {
        let text = e.body_text();
        let text = text
            .strip_prefix("Failed to deserialize query string: ")
            .unwrap_or(&text)
            .to_owned();
        if text.contains("missing field `format`") || text.contains("unknown variant") {
            return ApiError::bad_field(
                Some("format".into()),
                format!(
                    "format: say which file to make, one of {} ({text})",
                    Target::ALL.map(Target::name).join(", ")
                ),
            );
        }
        let field = ["mass_kg", "rotors", "format", "prop"]
            .into_iter()
            .find(|f| text.contains(f))
            .map(str::to_owned);
        ApiError::bad_field(field, format!("query: {text}"))
    })?;
    Ok(q)
}

fn vehicle(q: &ExportsQuery) -> Result<Option<Vehicle>, ApiError> {
    Ok(crate::api::runs::vehicle(q.mass_kg, q.rotors)?)
}

/// The parameter file `id` (`latest`: the current one).
fn params_file(state: &AppState, id: &str) -> Result<ParamFile, ApiError> {
    if id == "latest" {
        return state.current_params().ok_or_else(|| {
            ApiError::not_found(
                "no identified parameters yet: run a sweep, then identify (POST /api/identify)",
            )
        });
    }
    state
        .storage
        .load_params(id)
        .map_err(|e| ApiError::internal(e.to_string()))?
        .ok_or_else(|| ApiError::not_found(format!("no parameter file `{id}`")))
}

/// The first of `sources` that is a stored run with its rig files, imported; blocking.
fn source_run(root: &FsPath, sources: &[String]) -> Option<(String, Dataset)> {
    sources.iter().find_map(|id| {
        if !crate::storage::valid_id(id) {
            return None;
        }
        let rig: PathBuf = root.join("runs").join(id).join("rig");
        if !rig.join(RUN_SUMMARY).is_file() {
            return None;
        }
        load(&rig, &ImportOptions::default())
            .ok()
            .map(|ds| (id.clone(), ds))
    })
}

async fn prepare(state: &AppState, id: &str, q: &ExportsQuery) -> Result<Prepared, ApiError> {
    let vehicle = vehicle(q)?;
    let file = params_file(state, id)?;
    let params = match file.propeller(q.prop.as_deref()) {
        Ok(p) => p.clone(),
        Err(e @ (ParamsError::NoSuchPropeller { .. } | ParamsError::Ambiguous { .. })) => {
            return Err(ApiError::unprocessable(
                Some("prop".into()),
                format!("prop: {e}"),
            ));
        }
        Err(e) => return Err(ApiError::internal(e.to_string())),
    };
    let prop = file
        .propellers
        .iter()
        .find(|(_, p)| **p == params)
        .map_or_else(|| params.propeller.name.clone(), |(k, _)| k.clone());
    let sources = params.sources.clone();
    let root = state.storage.root().to_owned();
    let run = tokio::task::spawn_blocking(move || source_run(&root, &sources))
        .await
        .map_err(|e| ApiError::internal(format!("reading the run stopped unexpectedly: {e}")))?;
    Ok(Prepared {
        id: file.id,
        prop,
        params,
        run,
        vehicle,
    })
}

impl Prepared {
    /// The export to `target`, its text with the data directory shown as `<data>`.
    fn export(&self, target: Target, root: &str) -> Result<Export, ExportError> {
        let named = format!("parameter file {}", self.id);
        let source = Source::from_params(&self.params, Some(FsPath::new(&named)));
        let input = ExportInput {
            source: &source,
            run: self.run.as_ref().map(|(_, ds)| ds),
            vehicle: self.vehicle,
        };
        let mut e = export(target, &input)?;
        let scrub = |s: &str| s.replace(root, "<data>");
        e.text = scrub(&e.text);
        for v in &mut e.values {
            v.origin = scrub(&v.origin);
        }
        for m in &mut e.missing {
            m.why = scrub(&m.why);
        }
        e.warnings = e.warnings.iter().map(|w| scrub(w)).collect();
        Ok(e)
    }

    fn url(&self, target: Target) -> String {
        let mut url = format!(
            "/api/params/{}/export?format={}&prop={}",
            self.id,
            target.name(),
            encode(&self.prop)
        );
        if let Some(v) = self.vehicle {
            url.push_str(&format!("&mass_kg={}&rotors={}", v.mass_kg, v.rotors));
        }
        url
    }
}

/// Percent-encodes a query value (propeller names are short: letters, digits, `x`, `.`).
fn encode(s: &str) -> String {
    s.bytes()
        .map(|b| {
            if b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.') {
                (b as char).to_string()
            } else {
                format!("%{b:02X}")
            }
        })
        .collect()
}

fn export_error(e: ExportError) -> ApiError {
    match e {
        ExportError::Vehicle(m) => ApiError::unprocessable(Some("mass_kg".into()), m),
        e @ ExportError::Empty { .. } => ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "nothing_to_export",
            e.to_string(),
        ),
    }
}

/// The content type a target's file is served with.
fn content_type(target: Target) -> &'static str {
    match target {
        Target::Gazebo | Target::PyBullet => "application/xml; charset=utf-8",
        Target::Px4 | Target::ArduPilot | Target::RotorPy => "text/plain; charset=utf-8",
    }
}

/// `GET /api/params/{id}/export?format=&prop=&mass_kg=&rotors=`: the target's file, as a
/// download named as its tools expect (`15x8.params`).
#[utoipa::path(get, path = "/params/{id}/export", operation_id = "download_export", tag = "identify", params(ParamsPath, ExportQuery),
    responses(
        (status = 200, description = "The target's file, as a download",
            content((String = "text/plain"), (String = "application/xml")),
            headers(("content-disposition" = String, description = "attachment; filename=\"<prop>.<ext>\""))),
        (status = 400, description = "No or an unknown `format`, an unknown query field, or a value of the wrong type or out of bounds", body = ErrorBody),
        (status = 404, description = "No such parameter file (`latest`: none identified yet)", body = ErrorBody),
        (status = 422, description = "`mass_kg` without `rotors` (or the reverse), an unknown or ambiguous `prop`, or nothing to export (`nothing_to_export`)", body = ErrorBody),
        (status = 500, description = "The stored file is damaged", body = ErrorBody),
    ))]
pub async fn download(
    State(state): State<AppState>,
    Path(ParamsPath { id }): Path<ParamsPath>,
    q: Result<Query<ExportQuery>, QueryRejection>,
) -> Result<Response, ApiError> {
    let q = query(q)?;
    let target = q.format;
    let p = prepare(&state, &id, &q.into()).await?;
    let root = state.storage.root().display().to_string();
    let e = p.export(target, &root).map_err(export_error)?;
    let disposition = format!("attachment; filename=\"{}\"", e.file_name);
    Ok((
        [
            (header::CONTENT_TYPE, content_type(target).to_owned()),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        e.text,
    )
        .into_response())
}

/// `GET /api/params/{id}/exports?prop=&mass_kg=&rotors=`: every target's values, their
/// origins and what is missing, with the download of each.
#[utoipa::path(get, path = "/params/{id}/exports", operation_id = "list_exports", tag = "identify", params(ParamsPath, ExportsQuery),
    responses(
        (status = 200, description = "Every target's export", body = ExportList),
        (status = 400, description = "An unknown query field (`format` belongs to /export), or a value of the wrong type or out of bounds", body = ErrorBody),
        (status = 404, description = "No such parameter file (`latest`: none identified yet)", body = ErrorBody),
        (status = 422, description = "`mass_kg` without `rotors` (or the reverse), or an unknown or ambiguous `prop`", body = ErrorBody),
        (status = 500, description = "The stored file is damaged", body = ErrorBody),
    ))]
pub async fn list(
    State(state): State<AppState>,
    Path(ParamsPath { id }): Path<ParamsPath>,
    q: Result<Query<ExportsQuery>, QueryRejection>,
) -> Result<ApiJson<ExportList>, ApiError> {
    let q = query(q)?;
    let p = prepare(&state, &id, &q).await?;
    let root = state.storage.root().display().to_string();
    let exports = Target::ALL
        .into_iter()
        .map(|t| {
            let (export, error) = match p.export(t, &root) {
                Ok(e) => (Some(e), None),
                Err(e) => (None, Some(e.to_string())),
            };
            ExportSummary {
                format: t,
                title: t.title().to_owned(),
                url: p.url(t),
                export,
                error,
            }
        })
        .collect();
    Ok(ApiJson(ExportList {
        params_id: p.id.clone(),
        prop: p.prop.clone(),
        run: p.run.as_ref().map(|(id, _)| id.clone()),
        vehicle: p.vehicle,
        exports,
    }))
}
