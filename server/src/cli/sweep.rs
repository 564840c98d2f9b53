//! `thrustlab sweep`.

use std::process::ExitCode;

/// Arguments of `thrustlab sweep`.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`thrustlab sweep` is not built yet")
}
