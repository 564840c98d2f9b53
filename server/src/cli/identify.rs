//! `thrustlab identify`.

use std::process::ExitCode;

/// Arguments of `thrustlab identify`.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`thrustlab identify` is not built yet")
}
