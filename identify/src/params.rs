//! The parameter file the rest of thrustlab reads: the identified propeller (and motor,
//! when its constants are known), as JSON.
//!
//! ```json
//! { "propeller": { "name": "15x8", "diameter_m": 0.381, "pitch_m": 0.2032,
//!                  "k_t": 5.69e-5, "k_q": 1.28e-6 },
//!   "c_th_n_per_rpm2": 6.92e-7, "c_q_n_m_per_rpm2": 1.56e-8,
//!   "motor": null, "sources": ["tmotor.csv"] }
//! ```
//!
//! `k_t`/`k_q` are per (rad/s)² (SI); the `c_*_per_rpm2` copies are for people reading it.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::motor::MotorParams;
use crate::propeller::Propeller;

/// Errors reading or writing a parameter file.
#[derive(Debug, thiserror::Error)]
pub enum ParamsError {
    /// I/O error.
    #[error("{}: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// Invalid content.
    #[error("{}: not a thrustlab parameter file: {source}", file.display())]
    Json {
        /// The file.
        file: PathBuf,
        /// The error (with line and column).
        source: serde_json::Error,
    },
    /// Physically impossible values.
    #[error("{}: {message}", file.display())]
    Invalid {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// Identified constants, as stored in `params.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Params {
    /// The propeller (SI constants).
    pub propeller: Propeller,
    /// `C_th`, N/(r/min)² (the same constant as `propeller.k_t`, for readers).
    pub c_th_n_per_rpm2: f64,
    /// `C_q`, N·m/(r/min)².
    pub c_q_n_m_per_rpm2: f64,
    /// The motor, when all its constants were identified.
    #[serde(default)]
    pub motor: Option<MotorParams>,
    /// Files the constants came from.
    #[serde(default)]
    pub sources: Vec<String>,
}

impl Params {
    /// Parameters for `propeller` (and optionally a motor).
    pub fn new(propeller: Propeller, motor: Option<MotorParams>, sources: Vec<String>) -> Self {
        Self {
            c_th_n_per_rpm2: propeller.c_th_rpm(),
            c_q_n_m_per_rpm2: propeller.c_q_rpm(),
            propeller,
            motor,
            sources,
        }
    }

    /// Reads and checks a parameter file.
    pub fn load(path: &Path) -> Result<Self, ParamsError> {
        let text = std::fs::read_to_string(path).map_err(|source| ParamsError::Io {
            file: path.to_owned(),
            source,
        })?;
        let p: Params = serde_json::from_str(&text).map_err(|source| ParamsError::Json {
            file: path.to_owned(),
            source,
        })?;
        let pr = &p.propeller;
        if !(pr.k_t > 0.0 && pr.k_t.is_finite() && pr.k_q >= 0.0 && pr.diameter_m > 0.0) {
            return Err(ParamsError::Invalid {
                file: path.to_owned(),
                message: format!(
                    "propeller constants must be positive (k_t = {}, k_q = {}, diameter_m = {})",
                    pr.k_t, pr.k_q, pr.diameter_m
                ),
            });
        }
        Ok(p)
    }

    /// Writes the file (pretty JSON).
    pub fn save(&self, path: &Path) -> Result<(), ParamsError> {
        let text = serde_json::to_string_pretty(self).map_err(|source| ParamsError::Json {
            file: path.to_owned(),
            source,
        })?;
        std::fs::write(path, text + "\n").map_err(|source| ParamsError::Io {
            file: path.to_owned(),
            source,
        })
    }
}
