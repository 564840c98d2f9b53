//! Opening links: serial ports and pseudo-terminals through tokio-serial, TCP through tokio.

use std::io;
use std::os::unix::fs::MetadataExt;
use std::path::Path;

use tokio::net::TcpStream;
use tokio_serial::SerialPortBuilderExt;

use super::{Address, DEFAULT_BAUD, Link, TransportError};

impl Address {
    /// Opens the link this address names.
    ///
    /// `serial:` and `pty:` open the device with tokio-serial (raw 8N1; a pty ignores the
    /// baud and is opened non-exclusively so that a client may reopen it), `tcp:` connects
    /// with `TCP_NODELAY`. `virtual` cannot be opened on its own and gives
    /// [`TransportError::VirtualNeedsRig`]: use [`crate::sim::VirtualRig`]'s `connect_*`.
    pub async fn open(&self) -> Result<Link, TransportError> {
        let label = self.to_string();
        match self {
            Address::Serial { path, baud } => open_serial(path, *baud, true, label),
            Address::Pty { path } => open_serial(path, DEFAULT_BAUD, false, label),
            Address::Tcp { host, port } => {
                let addr = format!("{host}:{port}");
                let stream =
                    TcpStream::connect((host.as_str(), *port))
                        .await
                        .map_err(|source| TransportError::Connect {
                            addr: addr.clone(),
                            source,
                        })?;
                // Small command frames must not wait for Nagle's algorithm.
                stream
                    .set_nodelay(true)
                    .map_err(|source| TransportError::Connect { addr, source })?;
                Ok(Link::new(label, stream))
            }
            Address::Virtual => Err(TransportError::VirtualNeedsRig),
        }
    }
}

fn open_serial(
    path: &Path,
    baud: u32,
    exclusive: bool,
    label: String,
) -> Result<Link, TransportError> {
    let shown = path.display().to_string();
    if !path.exists() {
        return Err(TransportError::PortMissing {
            path: shown,
            found: ports_found(),
        });
    }
    let builder = tokio_serial::new(shown.clone(), baud)
        .exclusive(exclusive)
        .timeout(std::time::Duration::from_millis(100));
    match builder.open_native_async() {
        Ok(stream) => Ok(Link::new(label, stream)),
        Err(e) => Err(classify(path, e)),
    }
}

fn classify(path: &Path, e: tokio_serial::Error) -> TransportError {
    let shown = path.display().to_string();
    match e.kind {
        // serialport reports EBUSY from TIOCEXCL and a held flock as NoDevice.
        tokio_serial::ErrorKind::NoDevice => TransportError::PortBusy { path: shown },
        tokio_serial::ErrorKind::Io(io::ErrorKind::PermissionDenied) => {
            TransportError::PermissionDenied {
                group: owning_group(path).unwrap_or_else(|| "dialout".to_owned()),
                path: shown,
            }
        }
        tokio_serial::ErrorKind::Io(io::ErrorKind::NotFound) => TransportError::PortMissing {
            path: shown,
            found: ports_found(),
        },
        _ => TransportError::Open {
            path: shown,
            reason: e.description,
        },
    }
}

/// The serial ports the system lists (sysfs scan, no libudev), comma separated, or `none`.
pub fn ports_found() -> String {
    let names: Vec<String> = serialport::available_ports()
        .map(|ports| ports.into_iter().map(|p| p.port_name).collect())
        .unwrap_or_default();
    if names.is_empty() {
        "none".to_owned()
    } else {
        names.join(", ")
    }
}

/// Name of the group owning `path`, from `/etc/group`.
fn owning_group(path: &Path) -> Option<String> {
    let gid = std::fs::metadata(path).ok()?.gid();
    let groups = std::fs::read_to_string("/etc/group").ok()?;
    groups.lines().find_map(|line| {
        let mut fields = line.split(':');
        let name = fields.next()?;
        let _password = fields.next()?;
        let id: u32 = fields.next()?.parse().ok()?;
        (id == gid).then(|| name.to_owned())
    })
}
