//! `thrustlab serve`: the dashboard and JSON API on a rig (the built-in virtual rig unless
//! `--rig`/`--esc` name hardware). Ctrl-C or SIGTERM stops the motor, then exits.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use thrustlab::AppState;
use thrustlab::security::SecurityConfig;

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
    /// Propeller preset of the virtual rig (`15x8`, `21x10`).
    #[arg(long, default_value = "15x8")]
    pub prop: String,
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
    if args.rig != "virtual" || args.esc.is_some() {
        bail!(
            "--rig {} / --esc: this build of `thrustlab serve` drives only the built-in virtual rig; \
             hardware stands are reached with `thrustlab sweep` for now",
            args.rig
        );
    }
    let data = match args.data {
        Some(d) => d,
        None => default_data_dir()?,
    };
    let rt = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    rt.block_on(serve(args.bind, data, args.token, args.prop))?;
    Ok(ExitCode::SUCCESS)
}

async fn serve(
    bind: SocketAddr,
    data: PathBuf,
    token: Option<String>,
    prop: String,
) -> anyhow::Result<()> {
    let listener = tokio::net::TcpListener::bind(bind)
        .await
        .with_context(|| format!("--bind {bind}: cannot listen (port in use?)"))?;
    let bound = listener.local_addr().context("reading the bound address")?;
    let security = SecurityConfig {
        bind: bound,
        token: token.filter(|t| !t.is_empty()),
    };
    let state = AppState::with_virtual_rig(&prop, &data, security.clone())
        .with_context(|| format!("setting up (data directory {})", data.display()))?;
    let rig = state.rig.clone();
    let app = thrustlab::app(state);
    match &security.token {
        Some(t) => println!("thrustlab: serving on http://{bound}/?token={t}"),
        None => println!("thrustlab: serving on http://{bound}/"),
    }
    println!(
        "thrustlab: rig virtual ({prop}), data in {}",
        data.display()
    );
    // Not a graceful shutdown: open SSE streams never end by themselves.
    let served = tokio::select! {
        r = axum::serve(listener, app).into_future() => r.context("serving"),
        () = shutdown_signal() => {
            eprintln!("thrustlab: stopping: motor to zero");
            Ok(())
        }
    };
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
