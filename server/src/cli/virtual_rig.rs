//! `thrustlab virtual-rig`: the simulated bench on two pseudo-terminals, for any serial
//! client (thrustlab itself, VESC Tool, pyvesc, a terminal).
//!
//! Prints `rig: <path>` and `esc: <path>` (or, with `--json`, one JSON object with both
//! paths and the true parameters under `truth`), then serves until SIGINT or SIGTERM, and
//! exits 0.

use std::io::Write;
use std::process::ExitCode;

use anyhow::Context;
use stand_driver::sim::{BenchConfig, Pacing, VirtualRig, VirtualRigConfig};

/// Arguments of `thrustlab virtual-rig`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Bench preset: `15x8` (AT4125 540KV, 6S) or `21x10` (U8 KV100, 12S).
    #[arg(long, default_value = "15x8", value_parser = clap::builder::PossibleValuesParser::new(BenchConfig::PRESET_NAMES))]
    pub prop: String,
    /// Seed of the sensor noise (same seed, same noise).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Pace both links at their baud rate (bytes no faster than baud/10 per second).
    #[arg(long)]
    pub pace: bool,
    /// ESC link baud rate used by --pace.
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
    /// Rig-board link baud rate used by --pace.
    #[arg(long, default_value_t = 921_600)]
    pub rig_baud: u32,
    /// Print one JSON object `{"rig": path, "esc": path, "truth": {...}}` instead of the
    /// two `rig:`/`esc:` lines.
    #[arg(long)]
    pub json: bool,
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if args.baud == 0 || args.rig_baud == 0 {
        anyhow::bail!("--baud and --rig-baud must be positive");
    }
    let mut cfg = VirtualRigConfig::preset(&args.prop, args.seed)?;
    if args.pace {
        cfg.pacing = Some(Pacing {
            esc_baud: args.baud,
            board_baud: args.rig_baud,
        });
    }
    let rig = VirtualRig::spawn(cfg).context("starting the virtual rig")?;
    let board = rig.serve_board_pty()?;
    let esc = rig.serve_esc_pty()?;
    let mut stdout = std::io::stdout().lock();
    if args.json {
        let doc = serde_json::json!({
            "rig": board.display().to_string(),
            "esc": esc.display().to_string(),
            "truth": rig.truth(),
        });
        writeln!(stdout, "{doc}")?;
    } else {
        writeln!(stdout, "rig: {}", board.display())?;
        writeln!(stdout, "esc: {}", esc.display())?;
    }
    stdout.flush()?;
    drop(stdout);
    eprintln!(
        "virtual rig `{}` (seed {}{}) running; Ctrl-C or SIGTERM stops it",
        args.prop,
        args.seed,
        if args.pace { ", paced" } else { "" }
    );
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the signal handler")?;
    runtime.block_on(async {
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
            .context("installing the SIGTERM handler")?;
        tokio::select! {
            r = tokio::signal::ctrl_c() => r.context("waiting for Ctrl-C")?,
            _ = term.recv() => {}
        }
        anyhow::Ok(())
    })?;
    rig.shutdown();
    Ok(ExitCode::SUCCESS)
}
