//! Host-side async clients over a [`Link`](crate::transport::Link).
//!
//! * [`VescClient`]: the ESC (SET_DUTY, ALIVE, GET_VALUES(_SELECTIVE), FW_VERSION), with
//!   timeouts; frames that are malformed or not the awaited reply are skipped and counted.
//! * [`RigClient`]: the load-cell board (identify, tare, rate, streaming, arm/throttle for
//!   PWM rigs), samples as an async stream.
//! * [`Stand`]: a rig board paired with an optional VESC, opened from two addresses (or the
//!   in-process virtual rig).
//!
//! Every reading method is cancel-safe: bytes already read stay in the client's decoder,
//! so a `select!` that drops a pending read loses nothing.

mod error;
mod rig;
mod stand;
mod vesc;

pub use error::ClientError;
pub use rig::RigClient;
pub use stand::{DEFAULT_PWM_ARMING, EscKind, Stand, StandInfo};
pub use vesc::{VescClient, VescStats};
