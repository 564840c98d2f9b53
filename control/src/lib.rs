//! # control
//!
//! Discrete linear ADRC and PID, the double-loop altitude controller of the paper, the
//! vehicle and wind models, scenarios and Monte Carlo.
