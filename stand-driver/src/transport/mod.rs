//! Transports: where the bytes to and from a stand go.
//!
//! A stand is reached through one address string, parsed into an [`Address`]:
//!
//! | address | link |
//! | --- | --- |
//! | `serial:/dev/ttyUSB0:115200`, `serial:/dev/ttyUSB0` ([`DEFAULT_BAUD`]) | a serial port (tokio-serial, 8N1 raw) |
//! | `tcp:host:port`, `tcp:[::1]:4001` | a rig behind ser2net |
//! | `pty:/dev/pts/N` | a pseudo-terminal slave opened like a serial port (no baud) |
//! | `virtual` | the in-process virtual rig, [`crate::sim::VirtualRig`] |
//!
//! Public API:
//!
//! * `"serial:/dev/ttyACM0".parse::<Address>()` → `Result<Address, AddressError>`;
//!   `Address` implements `Display` (parses back to itself).
//! * [`Address::open`]`(&self).await -> Result<Link, TransportError>`.
//! * [`Link`]: `AsyncRead + AsyncWrite + Send + Unpin`, plus `read_some(&mut [u8])`,
//!   `send(&[u8])` and `label()`; `Link::new(label, io)` wraps any byte stream (the virtual
//!   rig hands out `tokio::io::duplex` ends this way).
//! * [`TransportError`]: `PortMissing` (lists the ports found), `PortBusy`,
//!   `PermissionDenied` (names the group, usually `dialout`), `Open`, `Connect`, `LinkLost`
//!   (EOF or I/O error while running), `VirtualNeedsRig`.

mod address;
mod error;
mod link;
mod open;

pub use address::{Address, AddressError, DEFAULT_BAUD};
pub use error::TransportError;
pub use link::{Link, LinkIo};
pub use open::ports_found;
