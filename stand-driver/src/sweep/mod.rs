//! Automated sweeps: [`plan`] says what to command, [`sequencer`] turns it into a time line
//! (sans-IO), [`engine`] runs it on a [`crate::client::Stand`] under the safety monitor and
//! writes the run files.

pub mod engine;
pub mod plan;
pub mod sequencer;

pub use engine::{Arming, Outcome, Progress, SweepConfig, SweepError, SweepReport, run_sweep};
pub use plan::{CommandUnit, SweepPlan};
