//! Typed transport errors that say what went wrong, where, and what to do about it.

use std::io;

/// Opening or using a link failed.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// The serial device does not exist.
    #[error("no such port {path}: is the stand plugged in? ports found: {found}")]
    PortMissing {
        /// The path that was asked for.
        path: String,
        /// Serial ports the system lists (comma separated), or `none`.
        found: String,
    },
    /// Someone else holds the port open exclusively.
    #[error(
        "port {path} is busy: another program (VESC Tool, a serial monitor, another thrustlab) has it open; close it and retry"
    )]
    PortBusy {
        /// The port.
        path: String,
    },
    /// The user may not open the device.
    #[error(
        "permission denied opening {path}: add your user to the `{group}` group (sudo usermod -aG {group} $USER), then log out and in again"
    )]
    PermissionDenied {
        /// The port.
        path: String,
        /// The group owning the device (usually `dialout`).
        group: String,
    },
    /// Any other failure while opening or configuring a serial device.
    #[error("cannot open {path}: {reason}")]
    Open {
        /// The port.
        path: String,
        /// The system's description of the failure.
        reason: String,
    },
    /// A TCP connection could not be made.
    #[error(
        "cannot connect to {addr}: {source} (is ser2net running there, and is the port right?)"
    )]
    Connect {
        /// `host:port`.
        addr: String,
        /// The socket error.
        source: io::Error,
    },
    /// The link ended (EOF) or failed with an I/O error while in use.
    #[error("link {link} lost: {reason}; check the cable, the adapter and the stand's power")]
    LinkLost {
        /// The link's label (its address).
        link: String,
        /// `end of stream` or the I/O error.
        reason: String,
    },
    /// `virtual` names the in-process rig, which only [`crate::sim::VirtualRig`] can serve.
    #[error(
        "the `virtual` address is served in-process: start a stand_driver::sim::VirtualRig and connect to it"
    )]
    VirtualNeedsRig,
}

impl TransportError {
    /// A [`TransportError::LinkLost`] for `link` from an I/O error.
    pub fn lost(link: &str, err: &io::Error) -> Self {
        TransportError::LinkLost {
            link: link.to_owned(),
            reason: err.to_string(),
        }
    }

    /// A [`TransportError::LinkLost`] for `link` at end of stream.
    pub fn eof(link: &str) -> Self {
        TransportError::LinkLost {
            link: link.to_owned(),
            reason: "end of stream (the other side closed the link)".to_owned(),
        }
    }
}
