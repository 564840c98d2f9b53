//! [`Stand`]: a rig board (load cells, optical rpm) paired with the ESC that drives the
//! motor: a VESC by SET_DUTY (armature voltage = duty × input voltage), or the rig board's
//! own PWM output (throttle µs).

use std::time::Duration;

use super::{ClientError, RigClient, VescClient};
use crate::protocol::vesc::FwVersion;
use crate::sweep::plan::CommandUnit;
use crate::transport::Address;

/// Longest wait for each zero command while stopping.
const STOP_TIMEOUT: Duration = Duration::from_millis(250);

/// Default time at minimum throttle after arming a PWM rig: hobby ESCs arm after about
/// 1–2 s of minimum throttle.
pub const DEFAULT_PWM_ARMING: Duration = Duration::from_millis(2500);

/// How the stand drives its motor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EscKind {
    /// A VESC on its own link, by duty cycle.
    Vesc,
    /// The rig board's PWM output, by throttle pulse width.
    Pwm,
}

impl EscKind {
    /// In words, for errors.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Vesc => "through a VESC (duty 0..1)",
            Self::Pwm => "by PWM from the rig board (throttle 1000..2000 µs)",
        }
    }

    /// The link that carries the motor commands: `esc` or `rig`.
    pub fn link_name(self) -> &'static str {
        match self {
            Self::Vesc => "esc",
            Self::Pwm => "rig",
        }
    }

    /// The command unit sweeps must use.
    pub fn unit(self) -> CommandUnit {
        match self {
            Self::Vesc => CommandUnit::Duty,
            Self::Pwm => CommandUnit::ThrottleUs,
        }
    }
}

/// What the stand says about itself.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StandInfo {
    /// The VESC's FW_VERSION, if there is a VESC and it answered.
    pub esc_fw: Option<FwVersion>,
    /// The rig board's identification, if it answered.
    pub rig_id: Option<String>,
}

/// A rig board and an optional VESC.
#[derive(Debug)]
pub struct Stand {
    /// The rig board.
    pub rig: RigClient,
    /// The VESC, when the motor is driven through one.
    pub esc: Option<VescClient>,
    /// Time at minimum throttle after arming a PWM rig.
    pub pwm_arming: Duration,
}

impl Stand {
    /// A stand from two clients (`esc: None` = a PWM rig).
    pub fn new(rig: RigClient, esc: Option<VescClient>) -> Self {
        Self {
            rig,
            esc,
            pwm_arming: DEFAULT_PWM_ARMING,
        }
    }

    /// Opens the rig board at `rig` and the VESC at `esc` (`None` = a PWM rig). The
    /// `virtual` address is served in-process by [`crate::sim::VirtualRig`]: use
    /// [`Stand::new`] with its links instead.
    pub async fn open(rig: &Address, esc: Option<&Address>) -> Result<Self, ClientError> {
        let rig = RigClient::new(rig.open().await?);
        let esc = match esc {
            Some(a) => Some(VescClient::new(a.open().await?)),
            None => None,
        };
        Ok(Self::new(rig, esc))
    }

    /// How the motor is driven.
    pub fn kind(&self) -> EscKind {
        if self.esc.is_some() {
            EscKind::Vesc
        } else {
            EscKind::Pwm
        }
    }

    /// Asks both devices who they are (missing answers are `None`, not errors).
    pub async fn identify(&mut self) -> StandInfo {
        let esc_fw = match self.esc.as_mut() {
            Some(e) => e.fw_version().await.ok(),
            None => None,
        };
        let rig_id = self.rig.identify().await.ok();
        StandInfo { esc_fw, rig_id }
    }

    /// Sends one motor command in `unit` (duty for a VESC, µs for a PWM rig). Nothing
    /// here checks limits: the sweep engine's safety monitor gates every command.
    pub async fn command(&mut self, unit: CommandUnit, value: f64) -> Result<(), ClientError> {
        match (self.esc.as_mut(), unit) {
            (Some(e), CommandUnit::Duty) => e.set_duty(value).await,
            (None, CommandUnit::ThrottleUs) => self.rig.throttle(value).await,
            // A mismatched unit never drives the motor: it stops it.
            _ => self.command_zero().await,
        }
    }

    /// Commands zero once (SET_DUTY 0 on a VESC, 1000 µs on a PWM rig).
    pub async fn command_zero(&mut self) -> Result<(), ClientError> {
        match self.esc.as_mut() {
            Some(e) => e.set_duty(0.0).await,
            None => self.rig.throttle(CommandUnit::ThrottleUs.zero()).await,
        }
    }

    /// Makes sure the motor is stopped before anything else: SET_DUTY 0 on a VESC; on a
    /// PWM rig, DISARM (the board then outputs 1000 µs), acknowledged.
    pub async fn ensure_stopped(&mut self) -> Result<(), ClientError> {
        match self.esc.as_mut() {
            Some(e) => e.set_duty(0.0).await,
            None => self.rig.disarm().await,
        }
    }

    /// Arms the motor output: a PWM rig board refuses throttle until armed, and its
    /// hobby ESC needs [`Stand::pwm_arming`] at minimum throttle; a VESC needs nothing.
    pub async fn arm(&mut self) -> Result<(), ClientError> {
        match self.esc {
            Some(_) => Ok(()),
            None => {
                self.rig.arm().await?;
                self.rig.hold_min_throttle(self.pwm_arming).await
            }
        }
    }

    /// Stops the motor, every way available, each bounded in time: SET_DUTY 0 then
    /// SET_CURRENT 0 (released) on the VESC; throttle 1000 µs and disarm on the rig board
    /// (sent on a VESC stand too: harmless, and it covers a board that also drives PWM).
    /// Returns the errors; an empty list means every zero went out.
    pub async fn stop(&mut self) -> Vec<ClientError> {
        let mut errors = Vec::new();
        let timeout = |link: &str, what| ClientError::Timeout {
            link: link.to_owned(),
            what,
            timeout_ms: STOP_TIMEOUT.as_millis() as u64,
        };
        if let Some(e) = self.esc.as_mut() {
            let label = e.label().to_owned();
            for (what, zero) in [("SET_DUTY 0", true), ("SET_CURRENT 0", false)] {
                let fut = async {
                    if zero {
                        e.set_duty(0.0).await
                    } else {
                        e.set_current(0.0).await
                    }
                };
                match tokio::time::timeout(STOP_TIMEOUT, fut).await {
                    Ok(Ok(())) => {}
                    Ok(Err(err)) => errors.push(err),
                    Err(_) => errors.push(timeout(&label, what)),
                }
            }
        }
        let label = self.rig.label().to_owned();
        match tokio::time::timeout(STOP_TIMEOUT, self.rig.stop_motor()).await {
            Ok(Ok(())) => {}
            // A VESC stand's board may not drive PWM at all: only a PWM rig's error counts.
            Ok(Err(err)) if self.esc.is_none() => errors.push(err),
            Ok(Err(_)) => {}
            Err(_) => errors.push(timeout(&label, "throttle 1000 µs")),
        }
        errors
    }
}
