//! `GET /api/scenarios`: the built-in altitude scenarios as control defines them (reference,
//! wind, and the windows the metrics are taken over: the stable stage of the mean and RMS
//! errors, the band of the convergence time), so that the pages can name them next to the
//! numbers.

use control::scenario::Scenario;

use crate::error::{ApiError, ApiJson, ErrorBody};

/// Every built-in altitude scenario, in the order of `POST /api/simulations`' choices.
#[utoipa::path(get, path = "/scenarios", operation_id = "list_scenarios", tag = "simulations",
    responses(
        (status = 200, description = "The scenarios", body = Vec<Scenario>),
        (status = 500, description = "A preset failed to build", body = ErrorBody),
    ))]
pub async fn list() -> Result<ApiJson<Vec<Scenario>>, ApiError> {
    Scenario::PRESET_NAMES
        .iter()
        .map(|n| Scenario::preset(n).map_err(|e| ApiError::internal(e.to_string())))
        .collect::<Result<Vec<_>, _>>()
        .map(ApiJson)
}
