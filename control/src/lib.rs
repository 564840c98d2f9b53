//! # control
//!
//! Discrete linear ADRC and PID, the double-loop altitude controller of the paper, the
//! vehicle and wind models, scenarios and Monte Carlo.
//!
//! * [`adrc`]: first- and second-order linear ADRC with the exact-ZOH discrete observer.
//! * [`pid`]: PID with a filtered derivative on the measurement and anti-windup.
//! * [`plant`]: the vehicle's altitude axis with its rotors (identify's motor and
//!   propeller models) and the battery limit.
//! * [`wind`]: gusts, constant wind and Dryden turbulence.
//! * [`altitude`]: the double loop (altitude → thrust → speed → voltage).
//! * [`monte_carlo`]: parameter studies on common random numbers, in parallel.
//! * [`plot`]: SVG plots.
//! * [`scenario`]: the paper's cases, the flight test, user files; the simulation and its
//!   metrics.

pub mod adrc;
pub mod altitude;
mod error;
pub mod monte_carlo;
pub mod pid;
pub mod plant;
pub mod plot;
pub mod scenario;
pub mod wind;

pub use error::ControlError;
