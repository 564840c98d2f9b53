//! End-to-end tests across the thrustlab crates live in `tests/tests/`; this library holds
//! the helpers they share.
