//! `POST /api/identify`: fits `F = C_th n²` and `Q = C_q n²` per propeller from stored sweep
//! runs (identify's through-origin least squares and residual diagnostics), stores a
//! parameter file and makes it the server's current parameters.

use std::collections::BTreeMap;

use axum::extract::{Path, State};
use identify::fit::diagnostics::diagnose;
use identify::fit::propeller_fit::{OriginFit, fit_origin};
use identify::units::{per_rad_s2_to_per_rpm2, rad_s_to_rpm, rpm_to_rad_s};
use serde::Deserialize;
use serde_json::{Value, json};

use crate::AppState;
use crate::error::{ApiError, ApiJson};
use crate::storage::rfc3339_now;
use crate::sweep::StepResult;

/// Points in a fitted curve.
const CURVE_POINTS: usize = 50;
/// Speeds below this are the motor at rest and carry no information, r/min.
const MIN_SPEED_RPM: f64 = 100.0;

/// `POST /api/identify` body.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IdentifyRequest {
    /// Sweep run ids; omitted = the latest finished sweep of each propeller.
    pub runs: Option<Vec<String>>,
}

struct Group {
    runs: Vec<String>,
    steps: Vec<StepResult>,
}

fn load_groups(
    state: &AppState,
    req: &IdentifyRequest,
) -> Result<BTreeMap<String, Group>, ApiError> {
    let mut groups: BTreeMap<String, Group> = BTreeMap::new();
    let ids: Vec<String> = match &req.runs {
        Some(ids) if ids.is_empty() => {
            return Err(ApiError::bad_request(
                "runs: give at least one sweep run id",
            ));
        }
        Some(ids) => ids.clone(),
        None => {
            let mut latest: BTreeMap<String, String> = BTreeMap::new();
            let runs = state
                .storage
                .list_runs()
                .map_err(|e| ApiError::internal(e.to_string()))?;
            for m in runs.into_iter().filter(|m| m.kind == "sweep") {
                // Newest first: keep the first of each propeller.
                if let Some(p) = m.prop.clone() {
                    latest.entry(p).or_insert(m.id);
                }
            }
            if latest.is_empty() {
                return Err(ApiError::conflict(
                    "no_sweeps",
                    "no sweep runs stored yet: run a sweep first (POST /api/sweeps)",
                ));
            }
            latest.into_values().collect()
        }
    };
    for (i, id) in ids.iter().enumerate() {
        let (meta, result) = state
            .storage
            .load_run(id)
            .map_err(|e| ApiError::internal(e.to_string()))?
            .ok_or_else(|| ApiError::bad_request(format!("runs[{i}]: no run with id `{id}`")))?;
        if meta.kind != "sweep" {
            return Err(ApiError::bad_request(format!(
                "runs[{i}]: `{id}` is a {}, not a sweep",
                meta.kind
            )));
        }
        let steps: Vec<StepResult> = serde_json::from_value(result["steps"].clone())
            .map_err(|e| ApiError::internal(format!("run `{id}`: stored steps unreadable: {e}")))?;
        let g = groups
            .entry(meta.prop.unwrap_or_else(|| "unknown".into()))
            .or_insert_with(|| Group {
                runs: Vec::new(),
                steps: Vec::new(),
            });
        g.runs.push(id.clone());
        g.steps.extend(steps);
    }
    Ok(groups)
}

fn estimate_rpm(f: &OriginFit) -> Value {
    let k = f.k.scaled(per_rad_s2_to_per_rpm2(1.0));
    json!({"value": k.value, "std_err": k.std_err, "ci95": k.ci95})
}

fn fit_group(prop: &str, g: &Group) -> Result<(Value, Value), ApiError> {
    let pts: Vec<&StepResult> = g
        .steps
        .iter()
        .filter(|s| s.speed_rpm > MIN_SPEED_RPM)
        .collect();
    if pts.len() < 2 {
        return Err(ApiError::bad_request(format!(
            "runs: propeller {prop} has {} spinning steps; a fit needs at least 2",
            pts.len()
        )));
    }
    let w: Vec<f64> = pts.iter().map(|s| rpm_to_rad_s(s.speed_rpm)).collect();
    let f: Vec<f64> = pts.iter().map(|s| s.thrust_n).collect();
    let q: Vec<f64> = pts.iter().map(|s| s.torque_nm).collect();
    let bad = |e: identify::fit::FitError| {
        ApiError::new(
            axum::http::StatusCode::UNPROCESSABLE_ENTITY,
            "fit_failed",
            format!("propeller {prop}: {e}"),
        )
    };
    let thrust = fit_origin("thrust", &w, &f).map_err(bad)?;
    let torque = fit_origin("torque", &w, &q).map_err(bad)?;
    let w_max = w.iter().copied().fold(0.0, f64::max);
    let curve: Vec<Value> = (0..=CURVE_POINTS)
        .map(|i| {
            let om = w_max * i as f64 / CURVE_POINTS as f64;
            let (lo, hi) = thrust.band95(om);
            json!({"speed_rpm": rad_s_to_rpm(om), "thrust_n": thrust.predict(om), "lo": lo, "hi": hi})
        })
        .collect();
    let points: Vec<Value> = pts
        .iter()
        .map(
            |s| json!({"speed_rpm": s.speed_rpm, "thrust_n": s.thrust_n, "torque_nm": s.torque_nm}),
        )
        .collect();
    let c_th = estimate_rpm(&thrust);
    let c_q = estimate_rpm(&torque);
    let report = json!({
        "prop": prop,
        "runs": g.runs,
        "c_th": c_th,
        "c_th_unit": "N/(r/min)^2",
        "c_q": c_q,
        "c_q_unit": "N*m/(r/min)^2",
        "k_t_n_per_rad_s2": thrust.k.value,
        "k_q_nm_per_rad_s2": torque.k.value,
        "fit": {"r2": thrust.gof.r2, "r2_centred": thrust.gof.r2_centred,
                "rmse_n": thrust.gof.rmse, "n": thrust.gof.n,
                "torque_r2": torque.gof.r2},
        "diagnostics": {"thrust": diagnose(&thrust, "thrust"), "torque": diagnose(&torque, "torque")},
        "points": points,
        "curve": curve,
    });
    let params = json!({
        "c_th_n_per_rpm2": c_th["value"],
        "c_th_std_err_n_per_rpm2": c_th["std_err"],
        "c_q_nm_per_rpm2": c_q["value"],
        "c_q_std_err_nm_per_rpm2": c_q["std_err"],
        "k_t_n_per_rad_s2": thrust.k.value,
        "k_q_nm_per_rad_s2": torque.k.value,
        "runs": g.runs,
    });
    Ok((report, params))
}

/// `POST /api/identify`.
pub async fn identify(
    State(state): State<AppState>,
    ApiJson(req): ApiJson<IdentifyRequest>,
) -> Result<ApiJson<Value>, ApiError> {
    let groups = load_groups(&state, &req)?;
    let mut props = serde_json::Map::new();
    let mut params = serde_json::Map::new();
    for (prop, g) in &groups {
        let (report, p) = fit_group(prop, g)?;
        props.insert(prop.clone(), report);
        params.insert(prop.clone(), p);
    }
    let id = crate::jobs::new_id(crate::jobs::JobKind::Sweep).replacen("sweep", "params", 1);
    let file = json!({"id": id, "created": rfc3339_now(), "propellers": params,
        "rig": state.info.label});
    state
        .storage
        .save_params(&id, &file)
        .map_err(|e| ApiError::internal(e.to_string()))?;
    *state
        .params
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner) = Some(file);
    Ok(ApiJson(json!({
        "propellers": props,
        "params_id": id,
        "params_url": format!("/api/params/{id}"),
    })))
}

/// `GET /api/params/{id}`: the parameter file.
pub async fn params(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<ApiJson<Value>, ApiError> {
    state
        .storage
        .load_params(&id)
        .map_err(|e| ApiError::internal(e.to_string()))?
        .map(ApiJson)
        .ok_or_else(|| ApiError::not_found(format!("no parameter file `{id}`")))
}
