//! `thrustlab sim`.

use std::process::ExitCode;

/// Arguments of `thrustlab sim`.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`thrustlab sim` is not built yet")
}
