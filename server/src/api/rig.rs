//! `/api/rig`: state, arm, disarm, estop, tare, clear, manual duty, heartbeat, mount.

use axum::Extension;
use axum::extract::State;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use stand_driver::command::Duty;
use stand_driver::runtime::Refusal;
use stand_driver::safety::{Cutoff, Limits};
use stand_driver::stand::StandInfo;
use utoipa::openapi::Object;
use utoipa::openapi::schema::{ObjectBuilder, SchemaType, Type};

use crate::AppState;
use crate::error::{ApiError, ApiJson, ErrorBody};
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

/// The rig's state for one session. It says whether *you* control the rig and whether
/// *someone else* does, never who: a session id is a secret. A channel the stand does not
/// have is `null`.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct RigState {
    /// Armed: the motor may be driven.
    pub armed: bool,
    /// The latched cutoff (clear it with POST /api/rig/clear), if any.
    pub cutoff: Option<Cutoff>,
    /// Whether the calling session controls the rig (it armed it and its lease runs).
    pub you_control: bool,
    /// Whether another session controls it.
    pub controlled_by_other: bool,
    /// Time left on your lease, s (`null` unless you control the rig): every request of
    /// yours renews it; a silent controller loses the rig and the motor stops.
    pub lease_remaining_s: Option<f64>,
    /// Demand applied, 0..1.
    #[schema(minimum = 0, maximum = 1)]
    pub duty: f64,
    /// Shaft speed, r/min.
    pub speed_rpm: Option<f64>,
    /// Thrust, N.
    pub thrust_n: Option<f64>,
    /// Torque, N·m.
    pub torque_nm: Option<f64>,
    /// Motor (phase) current, A.
    pub motor_current_a: Option<f64>,
    /// Battery current, A.
    pub battery_current_a: Option<f64>,
    /// Battery voltage, V.
    pub voltage_v: Option<f64>,
    /// Motor or ESC temperature, °C.
    pub temperature_c: Option<f64>,
    /// Id of the job whose program runs on the rig.
    pub job: Option<String>,
    /// Whether the last exchange with the stand succeeded.
    pub link_ok: bool,
    /// The stand's label (`virtual` or its addresses).
    pub rig: String,
    /// What the stand says about itself.
    pub stand: StandInfo,
    /// The limits in force (every one trips a latched cutoff).
    pub limits: Limits,
    /// Propeller mounted.
    pub prop: String,
    /// Whether it is the built-in virtual rig.
    #[serde(rename = "virtual")]
    pub is_virtual: bool,
}

/// The rig state for `session`.
pub fn rig_state(state: &AppState, session: &str) -> RigState {
    let st = state.rig.status();
    let you = st.controller.as_deref().is_some_and(|c| {
        stand_driver::runtime::lease::constant_time_eq(c.as_bytes(), session.as_bytes())
    });
    let sample = &st.sample;
    let info = state.info();
    RigState {
        armed: st.armed,
        cutoff: st.cutoff,
        you_control: you,
        controlled_by_other: st.controller.is_some() && !you,
        lease_remaining_s: if you { st.lease_remaining_s } else { None },
        duty: st.duty,
        speed_rpm: sample.speed_rpm(),
        thrust_n: sample.thrust_n,
        torque_nm: sample.torque_nm,
        motor_current_a: sample.motor_current_a,
        battery_current_a: sample.battery_current_a,
        voltage_v: sample.voltage_v,
        temperature_c: sample.temperature_c,
        job: st.job,
        link_ok: st.link_ok,
        rig: st.stand.label.clone(),
        stand: st.stand,
        limits: st.limits,
        prop: info.prop.clone(),
        is_virtual: info.is_virtual,
    }
}

/// The rig state: armed, cutoff, whether you or someone else controls it, the latest
/// reading, the stand and its limits.
#[utoipa::path(get, path = "/rig", operation_id = "get_rig", tag = "rig",
    responses((status = 200, description = "The rig state", body = RigState)))]
pub async fn status(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
) -> ApiJson<RigState> {
    ApiJson(rig_state(&state, &s.0))
}

fn confirm_schema() -> Object {
    ObjectBuilder::new()
        .schema_type(SchemaType::new(Type::Boolean))
        .enum_values(Some([true]))
        .description(Some(
            "Must be true: you confirm the propeller area is clear and the stand secured",
        ))
        .build()
}

/// `POST /api/rig/arm` body.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ArmRequest {
    /// Must be `true`: the user confirmed the propeller area is clear.
    #[schema(schema_with = confirm_schema)]
    pub confirm: bool,
}

/// Arms the rig: the caller becomes its controller and keeps it while its requests come
/// (a lease of 2 s, renewed by each of them; POST /api/rig/heartbeat when idle).
#[utoipa::path(post, path = "/rig/arm", tag = "rig",
    request_body(content = ArmRequest),
    responses(
        (status = 200, description = "Armed; you control the rig", body = RigState),
        (status = 400, description = "`confirm` is not true, or the body does not match", body = ErrorBody),
        (status = 409, description = "Another session controls the rig (`rig_busy`), or a cutoff is latched (`cutoff_latched`)", body = ErrorBody),
        (status = 503, description = "The link to the stand is down (`link_down`)", body = ErrorBody),
    ))]
pub async fn arm(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
    ApiJson(req): ApiJson<ArmRequest>,
) -> Result<ApiJson<RigState>, ApiError> {
    if !req.confirm {
        return Err(ApiError::bad_request(
            "confirm: arming needs {\"confirm\": true} (propeller area clear, stand secured)",
        ));
    }
    state.rig.arm(&s.0).await.map_err(refusal)?;
    Ok(ApiJson(rig_state(&state, &s.0)))
}

/// Disarms the rig: the motor to zero, control released.
#[utoipa::path(post, path = "/rig/disarm", tag = "rig",
    responses(
        (status = 200, description = "Done", body = RigState),
        (status = 409, description = "Another session controls the rig (`rig_busy`)", body = ErrorBody),
        (status = 503, description = "The link to the stand is down (`link_down`)", body = ErrorBody),
    ))]
pub async fn disarm(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
) -> Result<ApiJson<RigState>, ApiError> {
    state.rig.disarm(&s.0).await.map_err(refusal)?;
    Ok(ApiJson(rig_state(&state, &s.0)))
}

/// Emergency stop: the motor to zero and a latched cutoff, from any session at any time.
#[utoipa::path(post, path = "/rig/estop", tag = "rig",
    responses(
        (status = 200, description = "Done", body = RigState),
        (status = 503, description = "The link to the stand is down (`link_down`)", body = ErrorBody),
    ))]
pub async fn estop(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
) -> Result<ApiJson<RigState>, ApiError> {
    state.rig.estop().await.map_err(refusal)?;
    Ok(ApiJson(rig_state(&state, &s.0)))
}

/// Tares the load cells (motor stopped).
#[utoipa::path(post, path = "/rig/tare", tag = "rig",
    responses(
        (status = 200, description = "Done", body = RigState),
        (status = 409, description = "The motor turns, a job runs, or another session controls the rig", body = ErrorBody),
        (status = 503, description = "The link to the stand is down (`link_down`)", body = ErrorBody),
    ))]
pub async fn tare(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
) -> Result<ApiJson<RigState>, ApiError> {
    state.rig.tare(&s.0).await.map_err(refusal)?;
    Ok(ApiJson(rig_state(&state, &s.0)))
}

/// Clears a latched cutoff (motor stopped; you or nobody in control).
#[utoipa::path(post, path = "/rig/clear", tag = "rig",
    responses(
        (status = 200, description = "Done", body = RigState),
        (status = 409, description = "Another session controls the rig, or the motor turns", body = ErrorBody),
        (status = 503, description = "The link to the stand is down (`link_down`)", body = ErrorBody),
    ))]
pub async fn clear(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
) -> Result<ApiJson<RigState>, ApiError> {
    state.rig.clear(&s.0).await.map_err(refusal)?;
    Ok(ApiJson(rig_state(&state, &s.0)))
}

/// `POST /api/rig/duty` body.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct DutyRequest {
    /// Duty 0..1; the motor goes there at the bench's slew limit (to 0 at once).
    #[schema(minimum = 0, maximum = 1)]
    pub duty: f64,
}

/// A manual duty while armed and no job runs; the motor moves there at the bench's slew
/// limit (to zero at once).
#[utoipa::path(post, path = "/rig/duty", tag = "rig",
    request_body(content = DutyRequest),
    responses(
        (status = 200, description = "Commanded", body = RigState),
        (status = 400, description = "`duty` is not a number in 0..1", body = ErrorBody),
        (status = 409, description = "Not armed (`not_armed`), another session controls the rig (`rig_busy`), a job runs (`job_running`) or a cutoff is latched", body = ErrorBody),
        (status = 503, description = "The link to the stand is down (`link_down`)", body = ErrorBody),
    ))]
pub async fn duty(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
    ApiJson(req): ApiJson<DutyRequest>,
) -> Result<ApiJson<RigState>, ApiError> {
    let duty = Duty::new(req.duty)
        .ok()
        .filter(|_| (0.0..=1.0).contains(&req.duty))
        .ok_or_else(|| ApiError::bad_request(format!("duty must be in 0..1, got {}", req.duty)))?;
    state.rig.set_duty(&s.0, duty).await.map_err(refusal)?;
    Ok(ApiJson(rig_state(&state, &s.0)))
}

/// Renews the controlling session's lease (any request of that session does; a script
/// that has nothing else to ask calls this at least every second).
#[utoipa::path(post, path = "/rig/heartbeat", tag = "rig",
    responses((status = 200, description = "The rig state, with your lease's time left", body = RigState)))]
pub async fn heartbeat(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
) -> ApiJson<RigState> {
    // The guard has renewed it already; the answer says how long it has.
    ApiJson(rig_state(&state, &s.0))
}

fn preset_schema() -> Object {
    ObjectBuilder::new()
        .schema_type(SchemaType::new(Type::String))
        .enum_values(Some(identify::propeller::Propeller::PRESET_NAMES.to_vec()))
        .description(Some(
            "Propeller preset, mounted with its motor and ESC on the virtual rig",
        ))
        .build()
}

/// `POST /api/rig/mount` body.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MountRequest {
    /// Propeller preset (`15x8`, `21x10`), mounted with its motor on the virtual rig.
    #[schema(schema_with = preset_schema)]
    pub prop: String,
}

/// A mount failure as an HTTP error.
pub fn mount_error(e: crate::MountError) -> ApiError {
    match e {
        crate::MountError::Hardware => ApiError::conflict("hardware_rig", e.to_string()),
        // Only a sweep's free-form `prop` gets here (the mount body is an enum).
        crate::MountError::UnknownProp(_) => {
            ApiError::unprocessable(Some("prop".into()), e.to_string())
        }
        crate::MountError::Rig(_) => ApiError::unavailable(e.to_string()),
        crate::MountError::Refused(r) => refusal(r),
    }
}

/// Swaps the virtual rig's bench for another preset (idle motor, no job running, you in
/// control or nobody).
#[utoipa::path(post, path = "/rig/mount", tag = "rig",
    request_body(content = MountRequest),
    responses(
        (status = 200, description = "Mounted (or already mounted)", body = RigState),
        (status = 400, description = "Not a preset", body = ErrorBody),
        (status = 409, description = "A hardware rig (`hardware_rig`: mount by hand), a job or the motor runs, another session controls it", body = ErrorBody),
        (status = 503, description = "The new virtual bench did not start", body = ErrorBody),
    ))]
pub async fn mount(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
    ApiJson(req): ApiJson<MountRequest>,
) -> Result<ApiJson<RigState>, ApiError> {
    if !identify::propeller::Propeller::PRESET_NAMES.contains(&req.prop.as_str()) {
        return Err(ApiError::bad_request(format!(
            "prop: `{}` is not a preset ({})",
            req.prop,
            identify::propeller::Propeller::PRESET_NAMES.join(", ")
        )));
    }
    state
        .mount_virtual(&s.0, &req.prop)
        .await
        .map_err(mount_error)?;
    Ok(ApiJson(rig_state(&state, &s.0)))
}
