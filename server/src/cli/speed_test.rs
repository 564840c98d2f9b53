//! `thrustlab speed-test`: a closed-loop speed step on the rig (first-order ADRC or PID on
//! the host), on stand-driver's rig runtime like the browser's speed test, with the same
//! result.
//!
//! ```text
//! thrustlab speed-test --prop 15x8 --arm --json                      # in-process virtual rig
//! thrustlab speed-test --prop 21x10 --controller pid --from-rpm 1000 --to-rpm 2500 --arm
//! thrustlab speed-test --rig serial:/dev/ttyUSB1 --esc serial:/dev/ttyACM0:115200 \
//!     --prop 15x8 --params params.json --rate-hz 250 --out runs/step-1 --arm
//! ```
//!
//! The default step and the output bounds fit the bench (see
//! [`stand_driver::program::speed_test`]); b₀ defaults to the identified motor's
//! `K_t/(J R_a)` (`--params`) or the bench's. Exit codes as `thrustlab sweep`: 0 completed,
//! 2 cut off by a limit, 3 cancelled or stopped, 4 link lost.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use stand_driver::program::speed_test::record_csv;
use stand_driver::program::{SpeedTestProgram, SpeedTestResult};
use stand_driver::runfile::Outcome;
use stand_driver::safety::CutoffReason;
use thrustlab::speed_test::{
    AdrcGains, ControllerKind, PidGains, SpeedTestReport, SpeedTestRequest, StepRequest, default_b0,
};

use super::stand::{SESSION, StandArgs, interrupted, progress_bar};
use super::sweep::{EXIT_ABORTED, EXIT_CUTOFF, EXIT_LINK_LOST};

/// The controller.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Controller {
    /// First-order linear ADRC.
    Adrc,
    /// PID.
    Pid,
}

/// Arguments of `thrustlab speed-test`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The stand.
    #[command(flatten)]
    pub stand: StandArgs,
    /// The controller.
    #[arg(long, value_enum, default_value_t = Controller::Adrc)]
    pub controller: Controller,
    /// ADRC observer bandwidth ω_o, rad/s.
    #[arg(long, default_value_t = 150.0)]
    pub omega_o: f64,
    /// ADRC controller bandwidth ω_c, rad/s.
    #[arg(long, default_value_t = 30.0)]
    pub omega_c: f64,
    /// ADRC input gain b₀, (rad/s²)/V (default: from --params, else the bench's motor).
    #[arg(long)]
    pub b0: Option<f64>,
    /// PID proportional gain, V/(rad/s) (default: ω_c / b₀).
    #[arg(long)]
    pub kp: Option<f64>,
    /// PID integral gain, V/rad (default: k_p ω_c / 3).
    #[arg(long)]
    pub ki: Option<f64>,
    /// PID derivative gain, V/(rad/s²) (default 0).
    #[arg(long)]
    pub kd: Option<f64>,
    /// Speed before the step, r/min (default: 20 % of the bench's speed limit).
    #[arg(long)]
    pub from_rpm: Option<f64>,
    /// Speed after the step, r/min (default: 45 % of the bench's speed limit).
    #[arg(long)]
    pub to_rpm: Option<f64>,
    /// Time before the step, s.
    #[arg(long, default_value_t = 1.0)]
    pub pre_s: f64,
    /// Time after the step, s.
    #[arg(long, default_value_t = 2.0)]
    pub hold_s: f64,
    /// Loop rate, Hz (default: 500 on the in-process rig, 250 on hardware).
    #[arg(long)]
    pub rate_hz: Option<f64>,
    /// Identified parameters (`thrustlab identify --out`), for the default b₀.
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Print the result as JSON (the `result` of `GET /api/speed-tests/{id}`).
    #[arg(long)]
    pub json: bool,
    /// Write `series.csv` (every cycle) and `run.json` (the result) into this folder.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The flag of the request field a message starts with (`adrc.omega_o` → `--omega-o`).
fn flag_of(message: &str) -> String {
    let field = message.split([' ', ':']).next().unwrap_or_default();
    let name = field.rsplit('.').next().unwrap_or(field);
    format!("--{}", name.replace('_', "-"))
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    super::stand::runtime()?.block_on(run_async(args))
}

/// The files `--out` writes.
const FILES: [&str; 2] = ["series.csv", "run.json"];

async fn run_async(args: Args) -> anyhow::Result<ExitCode> {
    if let Some(out) = &args.out
        && let Some(f) = FILES.iter().find(|f| out.join(f).exists())
    {
        bail!(
            "--out {}: it already holds a test ({f}): choose another folder; nothing was written",
            out.display()
        );
    }
    let params = match &args.params {
        Some(p) => Some(
            identify::params::ParamFile::load(p)
                .with_context(|| format!("--params {}", p.display()))?,
        ),
        None => None,
    };
    let opened = args.stand.open(Ok).await?;
    let rig = opened.rig.clone();
    let result = test(&args, params.as_ref(), opened).await;
    rig.shutdown().await;
    result
}

async fn test(
    args: &Args,
    params: Option<&identify::params::ParamFile>,
    opened: super::stand::Opened,
) -> anyhow::Result<ExitCode> {
    let (rig, info) = (opened.rig, opened.info);
    let default_step = info.default_step();
    let req = SpeedTestRequest {
        controller: match args.controller {
            Controller::Adrc => ControllerKind::Adrc,
            Controller::Pid => ControllerKind::Pid,
        },
        adrc: AdrcGains {
            omega_o: args.omega_o,
            omega_c: args.omega_c,
            b0: args.b0,
            order: 1,
        },
        pid: PidGains {
            kp: args.kp,
            ki: args.ki,
            kd: args.kd,
        },
        step: StepRequest {
            from_rpm: args.from_rpm,
            to_rpm: args.to_rpm,
            pre_s: Some(args.pre_s),
            hold_s: Some(args.hold_s),
        },
        rate_hz: args.rate_hz,
        label: None,
    };
    req.validate(info.max_rpm(), &default_step)
        .map_err(|e| anyhow::anyhow!("{}: {}", flag_of(&e.field), e.message))?;
    let b0 = default_b0(params, &info.prop, info.b0());
    let rate = req.rate_hz.unwrap_or(info.loop_rate_hz);
    let controller = req
        .controller(rate, b0.b0, info.supply_v)
        .map_err(anyhow::Error::msg)?;
    let step = req.step_or(&default_step);
    args.stand.confirm_arming(&format!(
        "the {} propeller to {:.0} r/min",
        info.prop,
        step.from_rpm.max(step.to_rpm)
    ))?;
    rig.arm(SESSION).await.context("arming")?;
    let bar = progress_bar();
    let shown = bar.clone();
    let label = format!(
        "{:?} {:.0} → {:.0} r/min at {rate:.0} Hz",
        args.controller, step.from_rpm, step.to_rpm
    );
    shown.set_message(label);
    let (program, done) = SpeedTestProgram::new(
        step.clone(),
        controller,
        rate,
        Some(info.speed_bounds()),
        Box::new(move |f| shown.set_position((f * 1000.0) as u64)),
    );
    rig.start(SESSION, "speed-test", Box::new(program))
        .await
        .context("starting the speed test")?;
    let mut done = std::pin::pin!(done);
    let (rec, outcome) = tokio::select! {
        r = &mut done => r,
        () = interrupted() => {
            rig.cancel("speed-test", "interrupted (Ctrl-C)").await;
            done.await
        }
    }
    .unwrap_or((
        Default::default(),
        Outcome::Stopped {
            why: "the rig runtime stopped".into(),
        },
    ));
    bar.finish_and_clear();
    let result = SpeedTestResult::new(&rec, &step, rate, outcome.clone());
    let report = SpeedTestReport::new("speed-test", &req, result, &b0);
    if let Some(out) = &args.out {
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
        let series = out.join(FILES[0]);
        std::fs::write(&series, record_csv(&rec))
            .with_context(|| format!("writing {}", series.display()))?;
        let json = out.join(FILES[1]);
        std::fs::write(&json, serde_json::to_string_pretty(&report)? + "\n")
            .with_context(|| format!("writing {}", json.display()))?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        let m = &report.result.metrics;
        let s = |x: Option<f64>| x.map_or("—".to_owned(), |v| format!("{v:.3} s"));
        println!(
            "speed test {}: rise {}, settling {}, overshoot {:.1} %, IAE {:.0} r/min·s, {:.1} Hz (jitter {:.2} ms), b0 {:.1} (rad/s²)/V from {:?}",
            outcome.describe(),
            s(m.rise_time_s),
            s(m.settling_time_s),
            m.overshoot_pct,
            m.iae_rpm_s,
            report.result.rate_hz,
            report.result.jitter_ms,
            b0.b0,
            report.b0_source,
        );
        if let Some(a) = &report.result.link_advice {
            eprintln!("note: {a}");
        }
    }
    Ok(match &outcome {
        Outcome::Completed => ExitCode::SUCCESS,
        Outcome::CutOff { cutoff, .. } if cutoff.reason == CutoffReason::LinkLost => {
            ExitCode::from(EXIT_LINK_LOST)
        }
        Outcome::CutOff { .. } => ExitCode::from(EXIT_CUTOFF),
        _ => ExitCode::from(EXIT_ABORTED),
    })
}
