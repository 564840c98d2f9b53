//! `thrustlab serve`: the dashboard and JSON API on a rig (the built-in virtual rig unless
//! `--rig`/`--esc` name hardware). Ctrl-C or SIGTERM stops the motor, then exits.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use identify::motor::MotorParams;
use stand_driver::runtime::{RigHandle, RuntimeConfig};
use stand_driver::stand::{LinkedStand, Stand};
use stand_driver::transport::Address;
use thrustlab::security::SecurityConfig;
use thrustlab::storage::Storage;
use thrustlab::{AppState, RigInfo};

/// Arguments of `thrustlab serve`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Rig board address (`serial:/dev/ttyUSB0[:baud]`, `tcp:host:port`, `pty:/dev/pts/N`,
    /// `virtual`).
    #[arg(long, default_value = "virtual")]
    pub rig: String,
    /// ESC (VESC) address, when the motor is driven through a VESC on its own link.
    #[arg(long)]
    pub esc: Option<String>,
    /// Address to listen on. Anything but loopback needs --token.
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub bind: SocketAddr,
    /// Data directory (default: $XDG_DATA_HOME/thrustlab or ~/.local/share/thrustlab).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Access token required on every request (needed for a non-loopback bind).
    #[arg(long, env = "THRUSTLAB_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Propeller mounted: the preset of the virtual rig (`15x8`, `21x10`), or the label of
    /// the propeller on a hardware stand (it picks the safety limits).
    #[arg(long, default_value = "15x8")]
    pub prop: String,
    /// Hardware only: motor preset (`at4125-540kv`, `u8-kv100`) for the speed loop's default
    /// b0 = K_t/(J R_a) and its current limit.
    #[arg(long, default_value = "at4125-540kv")]
    pub motor: String,
    /// Hardware only: magnet pole pairs (VESC eRPM / pole pairs = r/min).
    #[arg(long, default_value_t = 7)]
    pub pole_pairs: u32,
    /// Hardware only: nominal supply voltage, V (the speed loop's output limit).
    #[arg(long, default_value_t = 22.2)]
    pub supply_v: f64,
}

/// The default data directory.
fn default_data_dir() -> anyhow::Result<PathBuf> {
    if let Some(x) = std::env::var_os("XDG_DATA_HOME").filter(|x| !x.is_empty()) {
        return Ok(PathBuf::from(x).join("thrustlab"));
    }
    let home = std::env::var_os("HOME")
        .filter(|h| !h.is_empty())
        .context("neither XDG_DATA_HOME nor HOME is set: pass --data DIR")?;
    Ok(PathBuf::from(home).join(".local/share/thrustlab"))
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if !args.bind.ip().is_loopback() && args.token.as_deref().is_none_or(str::is_empty) {
        bail!(
            "--bind {}: listening beyond loopback needs an access token (--token T or THRUSTLAB_TOKEN)",
            args.bind
        );
    }
    let data = match args.data.clone() {
        Some(d) => d,
        None => default_data_dir()?,
    };
    let rt = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    rt.block_on(serve(args, data))?;
    Ok(ExitCode::SUCCESS)
}

/// The hardware stand of `args` (rig board and optional VESC) and what the server knows of it.
async fn hardware(args: &Args) -> anyhow::Result<(LinkedStand, RigInfo)> {
    let rig: Address = args
        .rig
        .parse()
        .with_context(|| format!("--rig {}", args.rig))?;
    let esc: Option<Address> = match &args.esc {
        Some(e) => Some(e.parse().with_context(|| format!("--esc {e}"))?),
        None => None,
    };
    let motor = MotorParams::preset(&args.motor).with_context(|| {
        format!(
            "--motor {}: not one of {}",
            args.motor,
            MotorParams::PRESET_NAMES.join(", ")
        )
    })?;
    if !(args.supply_v > 0.0 && args.supply_v < 100.0) {
        bail!(
            "--supply-v {}: must be a voltage in 0..100 V",
            args.supply_v
        );
    }
    let stand = LinkedStand::open(&rig, esc.as_ref(), args.pole_pairs)
        .await
        .with_context(|| {
            format!("opening the stand at --rig {rig}: check the cable and the port")
        })?;
    let info = RigInfo::for_hardware(stand.info().label, &args.prop, motor, args.supply_v);
    Ok((stand, info))
}

async fn serve(args: Args, data: PathBuf) -> anyhow::Result<()> {
    let listener = tokio::net::TcpListener::bind(args.bind)
        .await
        .with_context(|| format!("--bind {}: cannot listen (port in use?)", args.bind))?;
    let bound = listener.local_addr().context("reading the bound address")?;
    let security = SecurityConfig {
        bind: bound,
        token: args.token.clone().filter(|t| !t.is_empty()),
    };
    let setup = || format!("setting up (data directory {})", data.display());
    let state = if args.rig == "virtual" && args.esc.is_none() {
        AppState::with_virtual_rig(&args.prop, &data, security.clone()).with_context(setup)?
    } else {
        let (stand, info) = hardware(&args).await?;
        let storage = Storage::open(&data).with_context(setup)?;
        let rig = RigHandle::spawn(Box::new(stand), RuntimeConfig::networked(info.limits));
        AppState::new(rig, info, storage, security.clone())
    };
    let rig = state.rig.clone();
    let label = state.info().label.clone();
    let app = thrustlab::app(state);
    match &security.token {
        Some(t) => println!("thrustlab: serving on http://{bound}/?token={t}"),
        None => println!("thrustlab: serving on http://{bound}/"),
    }
    println!(
        "thrustlab: rig {label} ({}), data in {}",
        args.prop,
        data.display()
    );
    // Not a graceful shutdown: open SSE streams never end by themselves.
    let stopping = async {
        shutdown_signal().await;
        eprintln!("thrustlab: stopping: motor to zero");
    };
    let served = thrustlab::serve::serve(
        listener,
        app,
        thrustlab::serve::ServeOptions::default(),
        stopping,
    )
    .await
    .context("serving");
    // Whatever ended the server, the motor goes to zero.
    rig.shutdown().await;
    served
}

async fn shutdown_signal() {
    let ctrl_c = async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await;
        }
    };
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    tokio::select! {
        () = ctrl_c => {}
        () = term => {}
    }
}
