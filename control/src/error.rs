//! The crate's error type.

use thiserror::Error;

/// Everything that can go wrong when configuring or running a controller or a simulation.
#[derive(Debug, Error)]
pub enum ControlError {
    /// A parameter is outside the range where the controller or model makes sense.
    #[error("invalid parameter `{name}` = {value}: {why}")]
    InvalidParameter {
        /// The parameter's name as it appears in the API or the scenario file.
        name: &'static str,
        /// The offending value.
        value: f64,
        /// What the value must satisfy.
        why: &'static str,
    },
    /// A named preset, scenario or parameter does not exist.
    #[error("unknown {kind} `{name}` (known: {known})")]
    Unknown {
        /// What was looked up (e.g. "vehicle preset").
        kind: &'static str,
        /// The name given.
        name: String,
        /// The names that exist, comma separated.
        known: String,
    },
    /// A scenario or parameter file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A scenario or parameter file could not be parsed.
    #[error("cannot parse {path}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// The parser's message (with line and column where the parser gives them).
        message: String,
    },
    /// Writing a plot failed.
    #[error("cannot draw {path}: {message}")]
    Plot {
        /// The output file.
        path: String,
        /// The backend's message.
        message: String,
    },
}

/// Checks that `value` is finite and strictly positive.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<f64, ControlError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ControlError::InvalidParameter {
            name,
            value,
            why: "must be finite and > 0",
        })
    }
}

/// Checks that `value` is finite and ≥ 0.
pub(crate) fn non_negative(name: &'static str, value: f64) -> Result<f64, ControlError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(ControlError::InvalidParameter {
            name,
            value,
            why: "must be finite and >= 0",
        })
    }
}

/// Checks output limits when a controller is built: `u_min < u_max`, neither NaN. The
/// error names `u_max`.
pub(crate) fn output_limits(u_min: f64, u_max: f64) -> Result<(), ControlError> {
    if u_min.is_nan() || u_max.is_nan() || u_min >= u_max {
        return Err(ControlError::InvalidParameter {
            name: "u_max",
            value: u_max,
            why: "must be greater than u_min",
        });
    }
    Ok(())
}

/// Checks output limits moved on a running controller: `u_min <= u_max` (equal limits hold
/// `u` at that value), neither NaN. The error names `u_max`.
pub(crate) fn moved_output_limits(u_min: f64, u_max: f64) -> Result<(), ControlError> {
    if u_min.is_nan() || u_max.is_nan() || u_min > u_max {
        return Err(ControlError::InvalidParameter {
            name: "u_max",
            value: u_max,
            why: "must be at least u_min",
        });
    }
    Ok(())
}
