//! # thrustlab (server)
//!
//! The axum dashboard server: `app(state) -> Router`, jobs, storage. The command line
//! lives in the binary (`src/main.rs`, `src/cli/`).
