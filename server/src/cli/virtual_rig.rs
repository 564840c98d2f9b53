//! `thrustlab virtual-rig`.

use std::process::ExitCode;

/// Arguments of `thrustlab virtual-rig`.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`thrustlab virtual-rig` is not built yet")
}
