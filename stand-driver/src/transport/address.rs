//! Link addresses: one string names where the stand is.

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

/// Baud rate used when a `serial:` address names none (the VESC UART default).
pub const DEFAULT_BAUD: u32 = 115_200;

/// Where a link goes, parsed from one string (see [`Address::from_str`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Address {
    /// A serial port at a baud rate: `serial:/dev/ttyUSB0:115200` or `serial:/dev/ttyUSB0`.
    Serial {
        /// Device path.
        path: PathBuf,
        /// Baud rate, bits per second.
        baud: u32,
    },
    /// A TCP connection (a rig behind ser2net): `tcp:host:port`, `tcp:[::1]:4000`.
    Tcp {
        /// Host name or IP address (without brackets).
        host: String,
        /// TCP port.
        port: u16,
    },
    /// A pseudo-terminal slave opened like a serial port, no baud: `pty:/dev/pts/N`.
    Pty {
        /// Slave path.
        path: PathBuf,
    },
    /// The in-process virtual rig: `virtual` (served by [`crate::sim::VirtualRig`]).
    Virtual,
}

/// Why an address string could not be parsed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AddressError {
    /// The string was empty.
    #[error("empty link address: expected {EXPECTED}")]
    Empty,
    /// The scheme before the first `:` is not one we know.
    #[error("unknown link address `{input}`: expected {EXPECTED}")]
    UnknownScheme {
        /// The whole address as given.
        input: String,
    },
    /// `serial:` or `pty:` without a device path.
    #[error("link address `{input}` names no device path: expected e.g. {example}")]
    MissingPath {
        /// The whole address as given.
        input: String,
        /// An example of the expected form.
        example: &'static str,
    },
    /// The baud rate of a `serial:` address is not a positive integer.
    #[error(
        "bad baud rate `{value}` in link address `{input}`: expected a positive integer such as 115200"
    )]
    BadBaud {
        /// The whole address as given.
        input: String,
        /// The offending part.
        value: String,
    },
    /// `tcp:` without `host:port`, or a port that is not 1..=65535.
    #[error(
        "bad TCP address `{input}`: {reason}; expected tcp:HOST:PORT, e.g. tcp:192.168.1.20:4001"
    )]
    BadTcp {
        /// The whole address as given.
        input: String,
        /// What was wrong.
        reason: String,
    },
}

const EXPECTED: &str = "serial:/dev/ttyUSB0[:BAUD], tcp:HOST:PORT, pty:/dev/pts/N or virtual";

impl FromStr for Address {
    type Err = AddressError;

    /// Parses `serial:PATH[:BAUD]`, `tcp:HOST:PORT`, `pty:PATH` or `virtual`.
    ///
    /// A serial path may itself contain colons (`/dev/serial/by-id/usb-…-if00-port0`): only a
    /// final all-digit segment is taken as the baud rate.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let input = s.trim();
        if input.is_empty() {
            return Err(AddressError::Empty);
        }
        if input == "virtual" {
            return Ok(Address::Virtual);
        }
        let Some((scheme, rest)) = input.split_once(':') else {
            return Err(AddressError::UnknownScheme {
                input: input.to_owned(),
            });
        };
        match scheme {
            "serial" => parse_serial(input, rest),
            "tcp" => parse_tcp(input, rest),
            "pty" => {
                if rest.is_empty() {
                    return Err(AddressError::MissingPath {
                        input: input.to_owned(),
                        example: "pty:/dev/pts/3",
                    });
                }
                Ok(Address::Pty {
                    path: PathBuf::from(rest),
                })
            }
            _ => Err(AddressError::UnknownScheme {
                input: input.to_owned(),
            }),
        }
    }
}

fn parse_serial(input: &str, rest: &str) -> Result<Address, AddressError> {
    let missing = || AddressError::MissingPath {
        input: input.to_owned(),
        example: "serial:/dev/ttyUSB0:115200",
    };
    if rest.is_empty() {
        return Err(missing());
    }
    let (path, baud) = match rest.rsplit_once(':') {
        Some((path, tail)) if !tail.is_empty() && tail.bytes().all(|b| b.is_ascii_digit()) => {
            let baud = tail.parse::<u32>().ok().filter(|b| *b > 0).ok_or_else(|| {
                AddressError::BadBaud {
                    input: input.to_owned(),
                    value: tail.to_owned(),
                }
            })?;
            (path, baud)
        }
        // `serial:/dev/ttyUSB0:` or `serial:/dev/ttyUSB0:115k`: a baud rate was meant. Other
        // tails (`…-if00-port0`, `…:1.0-port0`) are part of a by-id/by-path device name.
        Some((_, tail))
            if tail.is_empty()
                || (tail.starts_with(|c: char| c.is_ascii_digit())
                    && tail.chars().all(|c| c.is_ascii_alphanumeric())) =>
        {
            return Err(AddressError::BadBaud {
                input: input.to_owned(),
                value: tail.to_owned(),
            });
        }
        _ => (rest, DEFAULT_BAUD),
    };
    if path.is_empty() {
        return Err(missing());
    }
    Ok(Address::Serial {
        path: PathBuf::from(path),
        baud,
    })
}

fn parse_tcp(input: &str, rest: &str) -> Result<Address, AddressError> {
    let bad = |reason: &str| AddressError::BadTcp {
        input: input.to_owned(),
        reason: reason.to_owned(),
    };
    let (host, port) = if let Some(bracketed) = rest.strip_prefix('[') {
        let (host, after) = bracketed
            .split_once(']')
            .ok_or_else(|| bad("unclosed `[` around an IPv6 host"))?;
        let port = after
            .strip_prefix(':')
            .ok_or_else(|| bad("missing `:PORT` after the host"))?;
        (host, port)
    } else {
        rest.rsplit_once(':')
            .ok_or_else(|| bad("missing `:PORT` after the host"))?
    };
    if host.is_empty() {
        return Err(bad("missing host"));
    }
    if host.contains(':') && !rest.starts_with('[') {
        return Err(bad(
            "an IPv6 host must be written in brackets, e.g. tcp:[::1]:4001",
        ));
    }
    let port = port
        .parse::<u16>()
        .ok()
        .filter(|p| *p > 0)
        .ok_or_else(|| bad(&format!("port `{port}` is not a number in 1..=65535")))?;
    Ok(Address::Tcp {
        host: host.to_owned(),
        port,
    })
}

impl fmt::Display for Address {
    /// The canonical string form, which parses back to the same address.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Address::Serial { path, baud } => write!(f, "serial:{}:{baud}", path.display()),
            Address::Tcp { host, port } if host.contains(':') => write!(f, "tcp:[{host}]:{port}"),
            Address::Tcp { host, port } => write!(f, "tcp:{host}:{port}"),
            Address::Pty { path } => write!(f, "pty:{}", path.display()),
            Address::Virtual => f.write_str("virtual"),
        }
    }
}
