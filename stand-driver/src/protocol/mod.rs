//! Sans-IO wire codecs for everything a thrust stand talks to.
//!
//! - [`vesc`]: the VESC ESC's UART/USB packet protocol (framing, commands, replies).
//! - [`kiss`]: KISS / BLHeli_32 / AM32 one-wire ESC telemetry frames.
//! - [`rig`]: the load-cell board's line protocol (specified in `docs/rig-protocol.md`).
//!
//! Nothing here does I/O, touches a clock or panics on any input: transports push received
//! bytes into the decoders and write the encoders' bytes out.

pub mod crc;
pub mod kiss;
pub mod rig;
pub mod vesc;
