//! # stand-driver
//!
//! Everything that talks to a thrust stand: sans-IO wire codecs, transports, the virtual
//! rig, safety limits, sweeps and run files.
