//! `/api/rig/limits`: the safety limits in force, beside the bench's own, and tightening
//! them. The rig runtime checks and applies the change ([`RigHandle::set_limits`]: the
//! controlling session or nobody, the motor at rest, each value finite, above zero and at
//! least as tight as the bench's); the next sweep's `run.json` records the limits it ran
//! under.
//!
//! [`RigHandle::set_limits`]: stand_driver::runtime::RigHandle::set_limits

use axum::Extension;
use axum::extract::State;
use serde::{Deserialize, Serialize};
use stand_driver::runtime::SetLimitsError;
use stand_driver::safety::{LimitField, Limits};

use crate::AppState;
use crate::api::rig::refusal;
use crate::error::{ApiError, ApiJson, ErrorBody};
use crate::security::Session;

/// One limit, described, with its value in force and the bench's.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct LimitRow {
    /// The field, its name in words, its unit and which way is tighter.
    #[serde(flatten)]
    pub field: LimitField,
    /// The value in force.
    pub value: f64,
    /// The bench's own value: the loosest allowed.
    pub bench: f64,
}

/// `GET /api/rig/limits` (and the answer of a change).
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct LimitsView {
    /// The limits in force.
    pub limits: Limits,
    /// The bench's own limits (its preset).
    pub bench_limits: Limits,
    /// Every limit for people, in a fixed order.
    pub fields: Vec<LimitRow>,
    /// Whether this session may change them now.
    pub editable: bool,
    /// Why not, when it may not.
    pub why_not: Option<String>,
}

fn view(state: &AppState, session: &str) -> LimitsView {
    let st = state.rig.status();
    let you = st.controller.as_deref().is_some_and(|c| {
        stand_driver::runtime::lease::constant_time_eq(c.as_bytes(), session.as_bytes())
    });
    let why_not = if st.controller.is_some() && !you {
        Some("another session controls the rig".to_owned())
    } else if let Some(job) = &st.job {
        Some(format!("a job is running ({job})"))
    } else if st.duty != 0.0 {
        Some("the motor is turning: set the duty to zero first".to_owned())
    } else {
        None
    };
    let fields = Limits::FIELDS
        .into_iter()
        .map(|f| LimitRow {
            field: f,
            value: st.limits.get(f.field).unwrap_or(f64::NAN),
            bench: st.bench_limits.get(f.field).unwrap_or(f64::NAN),
        })
        .collect();
    LimitsView {
        limits: st.limits,
        bench_limits: st.bench_limits,
        fields,
        editable: why_not.is_none(),
        why_not,
    }
}

/// The limits in force, the bench's, and whether this session may change them.
#[utoipa::path(get, path = "/rig/limits", operation_id = "get_limits", tag = "rig",
    responses((status = 200, description = "The limits", body = LimitsView)))]
pub async fn get(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
) -> ApiJson<LimitsView> {
    ApiJson(view(&state, &s.0))
}

/// `POST /api/rig/limits` body: the limits to change (SI, as in [`Limits`]); those left out
/// keep their value in force.
#[derive(Debug, Default, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsRequest {
    /// Largest battery current, A.
    #[schema(exclusive_minimum = 0.0, maximum = 1e6)]
    pub max_current_a: Option<f64>,
    /// Lowest battery voltage while armed, V.
    #[schema(exclusive_minimum = 0.0, maximum = 1e6)]
    pub min_voltage_v: Option<f64>,
    /// Highest battery voltage, V.
    #[schema(exclusive_minimum = 0.0, maximum = 1e6)]
    pub max_voltage_v: Option<f64>,
    /// Highest shaft speed, r/min.
    #[schema(exclusive_minimum = 0.0, maximum = 1e6)]
    pub max_speed_rpm: Option<f64>,
    /// Largest thrust, N.
    #[schema(exclusive_minimum = 0.0, maximum = 1e6)]
    pub max_thrust_n: Option<f64>,
    /// Largest torque, N·m.
    #[schema(exclusive_minimum = 0.0, maximum = 1e6)]
    pub max_torque_nm: Option<f64>,
    /// Highest temperature, °C.
    #[schema(exclusive_minimum = 0.0, maximum = 1e6)]
    pub max_temperature_c: Option<f64>,
    /// Largest vibration, m/s².
    #[schema(exclusive_minimum = 0.0, maximum = 1e6)]
    pub max_vibration_m_s2: Option<f64>,
    /// Longest telemetry silence while armed, s.
    #[schema(exclusive_minimum = 0.0, maximum = 1e6)]
    pub link_timeout_s: Option<f64>,
    /// Largest change of the command per second, 1/s.
    #[schema(exclusive_minimum = 0.0, maximum = 1e6)]
    pub max_slew_per_s: Option<f64>,
}

impl LimitsRequest {
    /// `base` with the values given replaced.
    fn applied_to(&self, base: Limits) -> Limits {
        let or = |v: Option<f64>, d: f64| v.unwrap_or(d);
        Limits {
            max_current_a: or(self.max_current_a, base.max_current_a),
            min_voltage_v: or(self.min_voltage_v, base.min_voltage_v),
            max_voltage_v: or(self.max_voltage_v, base.max_voltage_v),
            max_speed_rpm: or(self.max_speed_rpm, base.max_speed_rpm),
            max_thrust_n: or(self.max_thrust_n, base.max_thrust_n),
            max_torque_nm: or(self.max_torque_nm, base.max_torque_nm),
            max_temperature_c: or(self.max_temperature_c, base.max_temperature_c),
            max_vibration_m_s2: or(self.max_vibration_m_s2, base.max_vibration_m_s2),
            link_timeout_s: or(self.link_timeout_s, base.link_timeout_s),
            max_slew_per_s: or(self.max_slew_per_s, base.max_slew_per_s),
        }
    }
}

/// Tightens (or restores up to the bench's) the limits in force: the controlling session
/// or, with nobody in control, any session; the motor at rest.
#[utoipa::path(post, path = "/rig/limits", operation_id = "set_limits", tag = "rig",
    request_body(content = LimitsRequest),
    responses(
        (status = 200, description = "The limits now in force", body = LimitsView),
        (status = 400, description = "A value of the wrong type or an unknown field", body = ErrorBody),
        (status = 409, description = "Another session controls the rig (`rig_busy`), a job runs (`job_running`) or the motor turns (`motor_running`)", body = ErrorBody),
        (status = 422, description = "A value looser than the bench's, or the lowest voltage not below the highest (`field` names it)", body = ErrorBody),
        (status = 503, description = "The rig is gone", body = ErrorBody),
    ))]
pub async fn set(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
    ApiJson(req): ApiJson<LimitsRequest>,
) -> Result<ApiJson<LimitsView>, ApiError> {
    let limits = req.applied_to(state.rig.status().limits);
    state
        .rig
        .set_limits(&s.0, limits)
        .await
        .map_err(|e| match e {
            SetLimitsError::Refused(r) => refusal(r),
            SetLimitsError::Invalid(e) => {
                ApiError::unprocessable(Some(e.field.to_owned()), e.to_string())
            }
        })?;
    Ok(ApiJson(view(&state, &s.0)))
}
