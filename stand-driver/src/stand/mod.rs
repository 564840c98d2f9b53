//! The stand as the rig runtime drives it: the [`Stand`] trait, the [`Sample`] it reads
//! each cycle, and [`LinkedStand`], the one implementation over real links (a rig board and
//! optionally a VESC: hardware, or the in-process virtual rig, which speaks the same bytes).
//!
//! The runtime calls [`Stand::sample`] then [`Stand::command`] once per cycle. A pipelined
//! stand (a VESC) sends the request for the next sample with the command and answers
//! `sample` from that request's reply, waiting for it only if it is still on the wire.
//! Every way the motor stops goes through [`Stand::stop`].

mod linked;

use std::time::Duration;

use futures::future::BoxFuture;
use serde::Serialize;

pub use linked::{LinkedStand, TEMPERATURE_EVERY, VOLTAGE_EVERY};

use crate::client::{ClientError, EscKind};
use crate::command::Duty;
use crate::safety::Telemetry;

/// One reading of the stand, SI units (speeds in r/min). A channel the stand does not have
/// is `None`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Sample {
    /// Load-cell thrust (tared), N.
    pub thrust_n: Option<f64>,
    /// Reaction torque, N·m.
    pub torque_nm: Option<f64>,
    /// Mechanical shaft speed measured electrically (the ESC's eRPM / pole pairs), r/min.
    pub esc_speed_rpm: Option<f64>,
    /// The ESC's electrical speed, eRPM.
    pub erpm: Option<f64>,
    /// Shaft speed from the rig board's optical tachometer, r/min.
    pub optical_speed_rpm: Option<f64>,
    /// Motor (phase-side) current, from the ESC, A.
    pub motor_current_a: Option<f64>,
    /// Battery (input) current, A; negative while the motor brakes into the supply.
    pub battery_current_a: Option<f64>,
    /// Battery voltage at the ESC, V.
    pub voltage_v: Option<f64>,
    /// Motor or ESC temperature (the hotter), °C.
    pub temperature_c: Option<f64>,
    /// Vibration (RMS acceleration), m/s².
    pub vibration_m_s2: Option<f64>,
    /// The ESC's fault code (firmware `mc_fault_code`; 0 = none, and for a stand without
    /// an ESC link).
    pub esc_fault_code: u8,
    /// How long before the cycle the readings were taken, s: a pipelined reply answers the
    /// request sent with the previous cycle's command (one period, or two when that reply
    /// was still on the wire), and the board's values are those of that same moment.
    pub age_s: f64,
    /// Whether this sample holds a new reading (false: the previous one, reused because
    /// its successor was still on the wire).
    pub fresh: bool,
}

impl Sample {
    /// The shaft speed the loop controls: the ESC's, else the optical one, r/min.
    pub fn speed_rpm(&self) -> Option<f64> {
        self.esc_speed_rpm.or(self.optical_speed_rpm)
    }

    /// The readings as the safety monitor checks them. The current limit is on the battery
    /// side: the motor current is the ESC's business (its own limit, a fault when
    /// exceeded) and runs far above the battery current at low duty.
    pub fn telemetry(&self) -> Telemetry {
        Telemetry {
            current_a: self.battery_current_a,
            voltage_v: self.voltage_v,
            speed_rpm: self.speed_rpm(),
            thrust_n: self.thrust_n,
            torque_nm: self.torque_nm,
            temperature_c: self.temperature_c,
            vibration_m_s2: self.vibration_m_s2,
            esc_fault: Some(self.esc_fault_code),
        }
    }
}

/// A failure talking to the stand.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StandError {
    /// The link to the ESC or the rig board failed.
    #[error("link to the stand failed: {0} (check the cable and the power, then clear the cutoff)")]
    Link(String),
}

impl From<ClientError> for StandError {
    fn from(e: ClientError) -> Self {
        Self::Link(e.to_string())
    }
}

/// What a stand says about itself (for run metadata and the pages).
#[derive(Debug, Clone, Default, PartialEq, Serialize, utoipa::ToSchema)]
pub struct StandInfo {
    /// `virtual` or the addresses of the hardware.
    pub label: String,
    /// `vesc` or `pwm`.
    pub esc_kind: &'static str,
    /// The VESC's hardware name, when it answered.
    pub esc_hardware: Option<String>,
    /// The VESC's firmware `major.minor`, when it answered.
    pub esc_firmware: Option<String>,
    /// The rig board's identification line, when it answered.
    pub board: Option<String>,
    /// What the board's missing channels cost (from its `ID` line), one sentence each.
    pub missing: Vec<String>,
}

impl StandInfo {
    /// `vesc` or `pwm`, as run metadata writes it.
    pub fn kind_name(kind: EscKind) -> &'static str {
        match kind {
            EscKind::Vesc => "vesc",
            EscKind::Pwm => "pwm",
        }
    }
}

/// A stand the rig runtime can drive (see the module docs). Implemented by [`LinkedStand`]
/// and, in tests, by fakes.
pub trait Stand: Send {
    /// The newest sample (for a VESC: the reply to the last command's request, waited for
    /// `grace` at most, else the one before, marked not fresh; plus the board's values of
    /// the same moment).
    fn sample(&mut self, grace: Duration) -> BoxFuture<'_, Result<Sample, StandError>>;
    /// Commands `duty` without waiting for an answer (for a VESC: SET_DUTY and the request
    /// for the next sample in one write; for a PWM rig: the throttle pulse, which also feeds
    /// the board's watchdog; nothing while the board is disarmed).
    fn command(&mut self, duty: Duty) -> BoxFuture<'_, Result<(), StandError>>;
    /// Stops the motor every way the stand has, each bounded in time (SET_DUTY 0 and
    /// SET_CURRENT 0 on a VESC; throttle 1000 µs and DISARM on the board). Returns the
    /// errors; none means every zero went out.
    fn stop(&mut self) -> BoxFuture<'_, Vec<StandError>>;
    /// Prepares the motor output for driving (a PWM board's ARM; nothing on a VESC).
    fn arm(&mut self) -> BoxFuture<'_, Result<(), StandError>>;
    /// How long after arming the command must stay at zero (a hobby ESC arms after 1–2 s
    /// at minimum throttle; zero for a VESC).
    fn arming_hold(&self) -> Duration;
    /// Zeroes the load cells at the present reading (motor at rest).
    fn tare(&mut self) -> BoxFuture<'_, Result<(), StandError>>;
    /// What the stand is.
    fn info(&self) -> StandInfo;
}
