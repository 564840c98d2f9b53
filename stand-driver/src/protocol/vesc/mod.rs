//! The VESC UART/USB protocol, sans-IO: framing, host commands and ESC replies.
//!
//! Both sides are here: the host encodes [`Command`]s and decodes [`Reply`]s; a device (the
//! virtual ESC) decodes commands and encodes replies. Values are SI on this side of the API;
//! the wire's scaled integers are truncated like a C cast when encoding.
//!
//! ```
//! use stand_driver::protocol::vesc::{Command, FrameDecoder, Reply, decode_reply, encode_command};
//!
//! let mut frame = Vec::new();
//! encode_command(&Command::SetDuty(0.1), &mut frame);
//! assert_eq!(frame, [0x02, 0x05, 0x05, 0x00, 0x00, 0x27, 0x10, 0xAE, 0x17, 0x03]);
//!
//! let mut decoder = FrameDecoder::new();
//! decoder.push(&[0x02, 0x0B, 0x32, 0x00, 0x00, 0x01, 0x80, 0x00, 0x00, 0x04, 0xD2, 0x01,
//!                0xB0, 0xE6, 0x31, 0x03]);
//! let payload = decoder.next_frame().expect("a whole frame");
//! let Ok(Reply::ValuesSelective { values, .. }) = decode_reply(payload) else { panic!() };
//! assert_eq!(values.erpm, 1234);
//! assert!((values.v_in_v - 43.2).abs() < 1e-9);
//! ```

mod command;
mod fault;
pub mod framing;
mod reply;
mod wire;

pub use command::{CURRENT_SCALE, Command, DUTY_SCALE, decode_command, encode_command, id};
pub use fault::FaultCode;
pub use framing::{
    DEFAULT_MAX_PAYLOAD, Decoded, FrameDecoder, FrameError, decode_frame, decode_frame_with_max,
    encode_frame,
};
pub use reply::{FwVersion, MAX_NAME_LEN, Reply, Values, decode_reply, encode_reply, fields};

/// Why a frame payload could not be parsed as a command or reply.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The payload has no bytes (not even a command id).
    #[error("empty VESC payload: no command id")]
    Empty,
    /// The command id is not one this crate handles (device side).
    #[error("unsupported VESC command id {id}")]
    UnknownCommand {
        /// The id found.
        id: u8,
    },
    /// The reply id is not one this crate handles (host side).
    #[error("unsupported VESC reply id {id}")]
    UnknownReply {
        /// The id found.
        id: u8,
    },
    /// The payload ends inside a field.
    #[error(
        "VESC payload too short: field `{field}` at byte {offset} runs past the end of the {len}-byte payload"
    )]
    Truncated {
        /// The field being read.
        field: &'static str,
        /// Its byte offset in the payload.
        offset: usize,
        /// The payload length.
        len: usize,
    },
    /// A string field has no NUL terminator.
    #[error("VESC payload: string `{field}` starting at byte {offset} has no NUL terminator")]
    UnterminatedString {
        /// The field being read.
        field: &'static str,
        /// Its byte offset in the payload.
        offset: usize,
    },
}
