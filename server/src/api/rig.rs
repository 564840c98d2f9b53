//! `/api/rig`: state, arm, disarm, estop, tare, clear, manual duty.

use axum::Extension;
use axum::extract::State;
use axum::http::StatusCode;
use serde::Deserialize;
use serde_json::{Value, json};

use crate::AppState;
use crate::error::{ApiError, ApiJson};
use crate::rig::Refusal;
use crate::security::Session;

/// A rig refusal as an HTTP error.
pub fn refusal(r: Refusal) -> ApiError {
    let msg = r.to_string();
    match r {
        Refusal::Busy => ApiError::conflict("rig_busy", msg),
        Refusal::CutOff(_) => ApiError::conflict("cutoff_latched", msg),
        Refusal::NotArmed => ApiError::conflict("not_armed", msg),
        Refusal::ProgramRunning(_) => ApiError::conflict("job_running", msg),
        Refusal::MotorRunning => ApiError::conflict("motor_running", msg),
        Refusal::Link(_) => ApiError::new(StatusCode::SERVICE_UNAVAILABLE, "link_down", msg),
        Refusal::Gone => ApiError::unavailable(msg),
    }
}

/// The rig state as JSON for `session`.
pub fn status_json(state: &AppState, session: &str) -> Value {
    let st = state.rig.status();
    json!({
        "armed": st.armed,
        "cutoff": st.cutoff,
        "controller": st.controller,
        "you_control": st.controller.as_deref() == Some(session),
        "duty": st.duty,
        "speed_rpm": st.sample.speed_rpm,
        "thrust_n": st.sample.thrust_n,
        "torque_nm": st.sample.torque_nm,
        "current_a": st.sample.current_a,
        "input_current_a": st.sample.input_current_a,
        "voltage_v": st.sample.voltage_v,
        "temperature_c": st.sample.temperature_c,
        "job": st.job,
        "link_ok": st.link_ok,
        "rig": st.label,
        "prop": state.info().prop,
        "virtual": state.info().is_virtual,
        "session": session,
    })
}

/// `GET /api/rig`.
pub async fn status(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
) -> ApiJson<Value> {
    ApiJson(status_json(&state, &s.0))
}

/// `POST /api/rig/arm` body.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmRequest {
    /// Must be `true`: the user confirmed the propeller area is clear.
    #[serde(default)]
    pub confirm: Option<bool>,
}

/// `POST /api/rig/arm`.
pub async fn arm(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
    ApiJson(req): ApiJson<ArmRequest>,
) -> Result<ApiJson<Value>, ApiError> {
    if req.confirm != Some(true) {
        return Err(ApiError::bad_request(
            "confirm: arming needs {\"confirm\": true} (propeller area clear, stand secured)",
        ));
    }
    state.rig.arm(&s.0).await.map_err(refusal)?;
    Ok(ApiJson(status_json(&state, &s.0)))
}

/// `POST /api/rig/disarm`.
pub async fn disarm(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
) -> Result<ApiJson<Value>, ApiError> {
    state.rig.disarm(&s.0).await.map_err(refusal)?;
    Ok(ApiJson(status_json(&state, &s.0)))
}

/// `POST /api/rig/estop`: always allowed.
pub async fn estop(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
) -> Result<ApiJson<Value>, ApiError> {
    state.rig.estop().await.map_err(refusal)?;
    Ok(ApiJson(status_json(&state, &s.0)))
}

/// `POST /api/rig/tare`.
pub async fn tare(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
) -> Result<ApiJson<Value>, ApiError> {
    state.rig.tare(&s.0).await.map_err(refusal)?;
    Ok(ApiJson(status_json(&state, &s.0)))
}

/// `POST /api/rig/clear`.
pub async fn clear(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
) -> Result<ApiJson<Value>, ApiError> {
    state.rig.clear(&s.0).await.map_err(refusal)?;
    Ok(ApiJson(status_json(&state, &s.0)))
}

/// `POST /api/rig/duty` body.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DutyRequest {
    /// Duty 0..1.
    pub duty: f64,
}

/// `POST /api/rig/duty`: a manual duty while armed and idle.
pub async fn duty(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
    ApiJson(req): ApiJson<DutyRequest>,
) -> Result<ApiJson<Value>, ApiError> {
    if !(0.0..=1.0).contains(&req.duty) {
        return Err(ApiError::bad_request(format!(
            "duty must be in 0..1, got {}",
            req.duty
        )));
    }
    state.rig.set_duty(&s.0, req.duty).await.map_err(refusal)?;
    Ok(ApiJson(status_json(&state, &s.0)))
}

/// `POST /api/rig/mount` body.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountRequest {
    /// Propeller preset (`15x8`, `21x10`), mounted with its motor on the virtual rig.
    pub prop: String,
}

/// A mount failure as an HTTP error.
pub fn mount_error(e: crate::MountError) -> ApiError {
    match e {
        crate::MountError::Hardware => ApiError::conflict("hardware_rig", e.to_string()),
        crate::MountError::UnknownProp(_) => ApiError::bad_request(e.to_string()),
        crate::MountError::Rig(_) => ApiError::unavailable(e.to_string()),
        crate::MountError::Refused(r) => refusal(r),
    }
}

/// `POST /api/rig/mount`: swaps the virtual rig's bench for another preset (idle motor, no
/// job running, this session in control or nobody).
pub async fn mount(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
    ApiJson(req): ApiJson<MountRequest>,
) -> Result<ApiJson<Value>, ApiError> {
    state
        .mount_virtual(&s.0, &req.prop)
        .await
        .map_err(mount_error)?;
    Ok(ApiJson(status_json(&state, &s.0)))
}
