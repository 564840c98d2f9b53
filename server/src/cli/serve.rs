//! `thrustlab serve`.

use std::process::ExitCode;

/// Arguments of `thrustlab serve`.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`thrustlab serve` is not built yet")
}
