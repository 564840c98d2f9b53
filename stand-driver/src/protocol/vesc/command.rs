//! Host → ESC commands: the subset a thrust stand needs.

use super::DecodeError;
use super::framing::encode_frame_with;
use super::wire::{Reader, put_f32};

/// Command ids (payload byte 0), as in the firmware's `COMM_PACKET_ID`.
pub mod id {
    /// COMM_FW_VERSION.
    pub const FW_VERSION: u8 = 0;
    /// COMM_GET_VALUES.
    pub const GET_VALUES: u8 = 4;
    /// COMM_SET_DUTY.
    pub const SET_DUTY: u8 = 5;
    /// COMM_SET_CURRENT.
    pub const SET_CURRENT: u8 = 6;
    /// COMM_SET_CURRENT_BRAKE.
    pub const SET_CURRENT_BRAKE: u8 = 7;
    /// COMM_SET_RPM.
    pub const SET_RPM: u8 = 8;
    /// COMM_ALIVE.
    pub const ALIVE: u8 = 30;
    /// COMM_GET_VALUES_SELECTIVE.
    pub const GET_VALUES_SELECTIVE: u8 = 50;
    /// COMM_MOTOR_ESTOP.
    pub const MOTOR_ESTOP: u8 = 159;
}

/// Scale of SET_DUTY on the wire (duty × 1e5).
pub const DUTY_SCALE: f64 = 1e5;
/// Scale of SET_CURRENT / SET_CURRENT_BRAKE on the wire (A × 1e3).
pub const CURRENT_SCALE: f64 = 1e3;

/// A command sent by the host to the ESC.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// Ask for the firmware version (replied with [`super::Reply::FwVersion`]).
    FwVersion,
    /// Ask for all realtime values (replied with [`super::Reply::Values`]). Does NOT feed the
    /// ESC's timeout.
    GetValues,
    /// Ask for the realtime values whose bits are set in `mask` (see [`super::fields`]).
    GetValuesSelective {
        /// Field mask, bit numbering of [`super::fields`].
        mask: u32,
    },
    /// Duty cycle, −1..1 (sent as ×1e5, truncated).
    SetDuty(f64),
    /// Motor current, A (sent as mA, truncated).
    SetCurrent(f64),
    /// Brake current, A (sent as mA, truncated).
    SetCurrentBrake(f64),
    /// Electrical speed set-point, ERPM (the ESC's own speed PID).
    SetRpm(i32),
    /// Keep-alive: feeds the ESC's timeout without changing the set-point.
    Alive,
    /// Emergency stop: the motor is released and input ignored for `ms` milliseconds.
    MotorEstop {
        /// How long input is ignored, ms.
        ms: u16,
    },
}

impl Command {
    /// The command id (payload byte 0).
    pub fn id(&self) -> u8 {
        match self {
            Command::FwVersion => id::FW_VERSION,
            Command::GetValues => id::GET_VALUES,
            Command::GetValuesSelective { .. } => id::GET_VALUES_SELECTIVE,
            Command::SetDuty(_) => id::SET_DUTY,
            Command::SetCurrent(_) => id::SET_CURRENT,
            Command::SetCurrentBrake(_) => id::SET_CURRENT_BRAKE,
            Command::SetRpm(_) => id::SET_RPM,
            Command::Alive => id::ALIVE,
            Command::MotorEstop { .. } => id::MOTOR_ESTOP,
        }
    }

    /// Whether the firmware resets its timeout on this command (the SET_* commands and ALIVE).
    pub fn feeds_timeout(&self) -> bool {
        matches!(
            self,
            Command::SetDuty(_)
                | Command::SetCurrent(_)
                | Command::SetCurrentBrake(_)
                | Command::SetRpm(_)
                | Command::Alive
        )
    }

    /// Whether the ESC answers this command.
    pub fn expects_reply(&self) -> bool {
        matches!(
            self,
            Command::FwVersion | Command::GetValues | Command::GetValuesSelective { .. }
        )
    }

    /// Appends the payload (id first, no framing) to `out`.
    pub fn encode_payload(&self, out: &mut Vec<u8>) {
        out.push(self.id());
        match *self {
            Command::FwVersion | Command::GetValues | Command::Alive => {}
            Command::GetValuesSelective { mask } => out.extend_from_slice(&mask.to_be_bytes()),
            Command::SetDuty(d) => put_f32(out, d, DUTY_SCALE),
            Command::SetCurrent(a) | Command::SetCurrentBrake(a) => put_f32(out, a, CURRENT_SCALE),
            Command::SetRpm(erpm) => out.extend_from_slice(&erpm.to_be_bytes()),
            Command::MotorEstop { ms } => out.extend_from_slice(&ms.to_be_bytes()),
        }
    }
}

/// Host side: appends the whole frame for `cmd` to `out` (`out` is not cleared).
pub fn encode_command(cmd: &Command, out: &mut Vec<u8>) {
    encode_frame_with(out, |o| cmd.encode_payload(o));
}

/// Device side: parses a frame payload sent by the host.
///
/// Bytes after the command's arguments are ignored, as the firmware does.
pub fn decode_command(payload: &[u8]) -> Result<Command, DecodeError> {
    let mut r = Reader::new(payload);
    let id = r.u8("command id").map_err(|_| DecodeError::Empty)?;
    Ok(match id {
        id::FW_VERSION => Command::FwVersion,
        id::GET_VALUES => Command::GetValues,
        id::ALIVE => Command::Alive,
        id::GET_VALUES_SELECTIVE => Command::GetValuesSelective {
            mask: r.u32("GET_VALUES_SELECTIVE mask")?,
        },
        id::SET_DUTY => Command::SetDuty(r.f32("SET_DUTY duty", DUTY_SCALE)?),
        id::SET_CURRENT => Command::SetCurrent(r.f32("SET_CURRENT current", CURRENT_SCALE)?),
        id::SET_CURRENT_BRAKE => {
            Command::SetCurrentBrake(r.f32("SET_CURRENT_BRAKE current", CURRENT_SCALE)?)
        }
        id::SET_RPM => Command::SetRpm(r.i32("SET_RPM erpm")?),
        id::MOTOR_ESTOP => Command::MotorEstop {
            ms: r.u16("MOTOR_ESTOP time")?,
        },
        other => return Err(DecodeError::UnknownCommand { id: other }),
    })
}
