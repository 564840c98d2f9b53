//! # stand-driver
//!
//! Everything that talks to a thrust stand: sans-IO wire codecs, transports, the virtual
//! rig, safety limits, sweeps and run files.
pub mod client;
pub mod protocol;
pub mod runfile;
pub mod safety;
pub mod sim;
pub mod sweep;
pub mod transport;
