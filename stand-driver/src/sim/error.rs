//! Errors of the virtual rig.

use std::io;

/// Starting or using the virtual rig failed.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// No preset of that name.
    #[error("unknown rig preset `{name}`: expected one of 15x8, 21x10")]
    UnknownPreset {
        /// The name asked for.
        name: String,
    },
    /// A pseudo-terminal could not be set up.
    #[error("cannot set up a pseudo-terminal ({what}): {source}; is /dev/ptmx available?")]
    Pty {
        /// The step that failed.
        what: &'static str,
        /// The system error.
        source: io::Error,
    },
    /// The service threads or their runtime could not start.
    #[error("cannot start the virtual rig's service thread: {0}")]
    Runtime(io::Error),
    /// The rig has been shut down.
    #[error("the virtual rig has stopped")]
    Stopped,
}
