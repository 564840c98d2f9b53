//! `/api/sweeps` and `/api/speed-tests`: jobs that run on the rig, one at a time, in order.
//! A job needs the rig armed by the calling session when it is created; its results are
//! stored as a run (also the partial results of a cancelled or cut-off job). The programs
//! are stand-driver's, run by the rig runtime, as on the command line.

use axum::Extension;
use axum::extract::{Path, State};
use axum::http::{HeaderName, StatusCode};
use serde::Serialize;
use stand_driver::program::{
    SpeedTestProgram, SpeedTestResult, StepSpec, SweepProgram, SweepRecord, SweepUpdate,
};
use stand_driver::runfile::Outcome;
use stand_driver::runtime::Refusal;

use crate::AppState;
use crate::api::jobs::{self, JobPath};
use crate::api::rig::refusal;
use crate::error::{ApiError, ApiJson, ErrorBody};
use crate::jobs::{
    CancelResponse, Deleted, Job, JobAccepted, JobCtl, JobKind, JobResult, JobStatus,
};
use crate::security::Session;
use crate::speed_test::{
    B0Source, DefaultB0, Gains, SpeedTestReport, SpeedTestRequest, default_b0,
};
use crate::storage::{RunMeta, rfc3339_now};
use crate::sweep::{RIG_FILES, SweepReport, SweepRequest};

/// A 202 answer with its `Location`.
type Accepted = (StatusCode, [(HeaderName, String); 1], ApiJson<JobAccepted>);

/// Checks that `session` may start a rig job now.
fn may_start(state: &AppState, session: &str) -> Result<(), ApiError> {
    let st = state.rig.status();
    if let Some(c) = &st.cutoff {
        return Err(refusal(Refusal::CutOff(c.to_string())));
    }
    let you = st.controller.as_deref().is_some_and(|c| {
        stand_driver::runtime::lease::constant_time_eq(c.as_bytes(), session.as_bytes())
    });
    match st.controller {
        Some(_) if !you => Err(refusal(Refusal::Busy)),
        _ if !st.armed => Err(refusal(Refusal::NotArmed)),
        _ => Ok(()),
    }
}

/// The job status and message of a run that ended with `outcome`.
pub fn end_status(outcome: &Outcome) -> (JobStatus, String) {
    let status = match outcome {
        Outcome::Completed => JobStatus::Done,
        Outcome::Cancelled { .. } => JobStatus::Cancelled,
        _ => JobStatus::Failed,
    };
    (status, outcome.describe())
}

/// Waits for the rig queue, then starts the program. Returns false (job ended) if cancelled
/// while queued or refused by the rig.
async fn start_on_rig(
    state: &AppState,
    ctl: &JobCtl,
    session: &str,
    program: Box<dyn stand_driver::program::Program>,
) -> bool {
    if ctl.is_cancelled() {
        ctl.finish(JobStatus::Cancelled, "cancelled while queued", None);
        return false;
    }
    if let Err(r) = state.rig.start(session, ctl.id(), program).await {
        ctl.finish(JobStatus::Failed, &format!("could not start: {r}"), None);
        return false;
    }
    ctl.running("running");
    // A cancel that arrived between the queue and the start.
    if ctl.is_cancelled() {
        state
            .rig
            .cancel(ctl.id(), "cancelled by the operator")
            .await;
    }
    true
}

/// Starts a sweep on the rig (armed by the caller, who keeps control while it runs). The
/// motor goes through the plan's steps at the bench's slew limit and back to zero; the run
/// files are written as it goes.
#[utoipa::path(post, path = "/sweeps", tag = "sweeps",
    request_body(content = SweepRequest, description = "All fields optional: `{}` sweeps duty 0.1 → 0.9 in 9 steps on the mounted propeller."),
    responses(
        (status = 202, description = "Queued", body = JobAccepted,
            headers(("location" = String, description = "The job's URL"))),
        (status = 400, description = "The body does not match the schema (the field is named)", body = ErrorBody),
        (status = 409, description = "The rig refuses: not armed (`not_armed`), another session controls it (`rig_busy`), a cutoff is latched (`cutoff_latched`), a job or the motor runs during a mount", body = ErrorBody),
        (status = 422, description = "Valid values that do not fit: commands outside the unit's range, more than 200 steps in all, a propeller the virtual rig does not have", body = ErrorBody),
        (status = 429, description = "Too many jobs queued or running; retry after `retry_after_s`", body = ErrorBody),
        (status = 503, description = "The link to the stand is down", body = ErrorBody),
    ))]
pub async fn create_sweep(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
    ApiJson(req): ApiJson<SweepRequest>,
) -> Result<Accepted, ApiError> {
    req.check_bounds()?;
    req.plan
        .0
        .validate()
        .map_err(|e| ApiError::unprocessable(e.field(), e.to_string()))?;
    let prop = req
        .prop
        .clone()
        .unwrap_or_else(|| state.info().prop.clone());
    if state.info().is_virtual {
        // The virtual rig mounts the preset asked for (refused while a job runs).
        state
            .mount_virtual(&s.0, &prop)
            .await
            .map_err(super::rig::mount_error)?;
    }
    may_start(&state, &s.0)?;
    let ctl = jobs::create(&state, JobKind::Sweep, &s.0)?;
    let resp = jobs::accepted(&ctl, JobKind::Sweep);
    let st = state.clone();
    tokio::spawn(async move {
        let _turn = st.rig_queue.clone().lock_owned().await;
        let plan = req.plan.0.clone();
        let progress = ctl.clone();
        let update = Box::new(move |u: SweepUpdate| {
            if let SweepUpdate::Progress {
                fraction,
                step,
                total,
                stopping,
                ..
            } = u
            {
                let msg = if stopping {
                    "back to zero".to_owned()
                } else {
                    format!("step {} of {total}", step + 1)
                };
                progress.progress(fraction, &msg);
            }
        });
        let pole_pairs = Some(st.info().motor.pole_pairs);
        let (mut program, done) = match SweepProgram::new(plan.clone(), req.unslewed, update) {
            Ok((p, done)) => (p.with_pole_pairs(pole_pairs), done),
            Err(e) => {
                ctl.finish(JobStatus::Failed, &format!("could not start: {e}"), None);
                return;
            }
        };
        // stand-driver's run files, in a folder of their own beside the server's `run.json`
        // (`thrustlab identify <data>/runs/<id>/rig` imports them), written as the sweep
        // goes by a thread fed through a channel: the runtime's loop never waits on the
        // disk, and a crash leaves what was measured.
        let run_dir = st.storage.root().join("runs").join(ctl.id());
        let rig_files = rig_run_meta(&st, &prop, &plan).map(|meta| {
            let meta = stand_driver::runfile::RunMeta {
                unslewed: req.unslewed,
                ..meta
            };
            let writer = stand_driver::runfile::spawn_writer(run_dir.join("rig"), meta.clone())
                .map(|(tx, done)| {
                    program.stream_run_files(tx);
                    done
                });
            (writer, meta)
        });
        // A program that does not start is dropped with its sender: the writer then ends
        // without having created anything.
        if !start_on_rig(&st, &ctl, &s.0, Box::new(program)).await {
            return;
        }
        let (record, outcome) = done.await.unwrap_or((
            SweepRecord::default(),
            Outcome::Stopped {
                why: "the rig runtime stopped".into(),
            },
        ));
        let (status, mut message) = end_status(&outcome);
        let mut files = vec!["steps.csv".to_owned(), "run.json".to_owned()];
        if let Some((writer, meta)) = rig_files {
            let (written, error) = finish_rig_files(run_dir, writer, meta, &outcome).await;
            files.extend(written);
            if let Some(e) = error {
                message.push_str(&format!("; the run files could not be written: {e}"));
            }
        }
        let steps = record.steps;
        let report = SweepReport {
            run_id: ctl.id().to_owned(),
            prop: prop.clone(),
            plan: req.plan.0.clone(),
            unslewed: req.unslewed,
            steps,
            outcome,
        };
        let meta = RunMeta {
            id: ctl.id().to_owned(),
            kind: JobKind::Sweep,
            created: rfc3339_now(),
            label: req
                .label
                .clone()
                .unwrap_or_else(|| format!("{prop} sweep, {} steps", report.steps.len())),
            prop: Some(prop),
            status,
            files,
        };
        let csv = stand_driver::program::sweep::steps_csv(&report.steps);
        jobs::persist(
            &st,
            &ctl,
            meta,
            JobResult::Sweep(Box::new(report)),
            vec![("steps.csv".to_owned(), csv)],
            &message,
        );
    });
    Ok(resp)
}

/// Waits for the run-file writer of a sweep that ended with `outcome`, rewrites its
/// `run.json` with the outcome, end time and counts, and returns the [`RIG_FILES`] in
/// `run_dir` (also after an error, which comes second).
async fn finish_rig_files(
    run_dir: std::path::PathBuf,
    writer: std::io::Result<std::thread::JoinHandle<stand_driver::runfile::WriterResult>>,
    meta: stand_driver::runfile::RunMeta,
    outcome: &Outcome,
) -> (Vec<String>, Option<String>) {
    let meta = stand_driver::runfile::RunMeta {
        finished: Some(stand_driver::runfile::rfc3339_utc(
            std::time::SystemTime::now(),
        )),
        outcome: outcome.clone(),
        ..meta
    };
    tokio::task::spawn_blocking(move || {
        let streamed = match writer {
            Ok(handle) => handle
                .join()
                .map_err(|_| "the run-file writer stopped".to_owned()),
            Err(e) => Err(format!("the run-file writer did not start: {e}")),
        };
        let error = match streamed {
            Ok(Ok(Some(run))) => run.finish(&meta).err().map(|e| e.to_string()),
            Ok(Ok(None)) => None,
            Ok(Err(e)) => Some(e.to_string()),
            Err(e) => Some(e),
        };
        let files = RIG_FILES
            .iter()
            .filter(|f| run_dir.join(f).is_file())
            .map(|f| (*f).to_owned())
            .collect();
        (files, error)
    })
    .await
    .unwrap_or_else(|e| (Vec::new(), Some(e.to_string())))
}

/// stand-driver's `run.json` of a sweep of `prop` (a preset: its dimensions and motor are
/// known) as it starts (outcome `running`), or `None` for a propeller that is not a preset.
fn rig_run_meta(
    st: &AppState,
    prop: &str,
    plan: &stand_driver::sweep::SweepPlan,
) -> Option<stand_driver::runfile::RunMeta> {
    use stand_driver::runfile::{EscMeta, MotorMeta, PropellerMeta, RunMeta};
    let propeller = PropellerMeta::preset(prop)?;
    let motor = MotorMeta::named(stand_driver::sim::bench::preset_motor(prop)?);
    let rig = st.rig.status();
    let stand = rig.stand;
    Some(RunMeta {
        software_version: st.version.to_owned(),
        rig: stand.label.clone(),
        esc: stand.label.clone(),
        esc_info: EscMeta {
            kind: stand.esc_kind.into(),
            hw_name: stand.esc_hardware.clone(),
            firmware: stand.esc_firmware.clone(),
            rig_board: stand.board.clone(),
        },
        seed: None,
        // The limits in force: the bench's, or tighter ones set on the Rig page.
        ..RunMeta::starting(propeller, motor, plan.clone(), rig.limits)
    })
}

/// A sweep: its state, and its report (the measured steps so far once it has ended).
#[utoipa::path(get, path = "/sweeps/{id}", tag = "sweeps", params(JobPath),
    responses(
        (status = 200, description = "The job", body = Job<SweepReport>),
        (status = 404, description = "No such sweep", body = ErrorBody),
        (status = 500, description = "Its stored run is unreadable (`run_unreadable`)", body = ErrorBody),
    ))]
pub async fn get_sweep(
    State(state): State<AppState>,
    Path(JobPath { id }): Path<JobPath>,
) -> Result<ApiJson<Job<SweepReport>>, ApiError> {
    jobs::job::<SweepReport>(&state, &id).map(ApiJson)
}

/// Cancels a sweep: the motor goes to zero; the steps measured so far are stored.
#[utoipa::path(post, path = "/sweeps/{id}/cancel", tag = "sweeps", params(JobPath),
    responses(
        (status = 200, description = "Cancelled, or had already ended", body = CancelResponse),
        (status = 404, description = "No such sweep", body = ErrorBody),
        (status = 500, description = "Its stored run is unreadable (`run_unreadable`)", body = ErrorBody),
    ))]
pub async fn cancel_sweep(
    State(state): State<AppState>,
    Path(JobPath { id }): Path<JobPath>,
) -> Result<ApiJson<CancelResponse>, ApiError> {
    jobs::cancel(&state, &id, JobKind::Sweep).await.map(ApiJson)
}

/// Deletes a sweep: cancelled if live (the motor to zero), its run and files removed.
#[utoipa::path(delete, path = "/sweeps/{id}", tag = "sweeps", params(JobPath),
    responses(
        (status = 200, description = "Deleted", body = Deleted),
        (status = 404, description = "No such sweep", body = ErrorBody),
        (status = 500, description = "The run could not be removed", body = ErrorBody),
    ))]
pub async fn delete_sweep(
    State(state): State<AppState>,
    Path(JobPath { id }): Path<JobPath>,
) -> Result<ApiJson<Deleted>, ApiError> {
    jobs::delete(&state, &id, JobKind::Sweep).await.map(ApiJson)
}

/// Starts a closed-loop speed step on the rig (armed by the caller): ADRC or PID holds
/// `from_rpm`, then steps to `to_rpm`; the series and the step metrics are stored.
#[utoipa::path(post, path = "/speed-tests", tag = "speed tests",
    request_body(content = SpeedTestRequest, description = "All fields optional: `{}` is the bench's default ADRC step (GET /api/speed-tests/defaults)."),
    responses(
        (status = 202, description = "Queued", body = JobAccepted,
            headers(("location" = String, description = "The job's URL"))),
        (status = 400, description = "The body does not match the schema: a gain or a time outside its bounds (the field is named)", body = ErrorBody),
        (status = 409, description = "The rig refuses: not armed, another session controls it, a cutoff is latched", body = ErrorBody),
        (status = 422, description = "Valid values that do not fit: a speed beyond this bench's range, from_rpm = to_rpm, pre_s + hold_s over 30 s, a controller that cannot be built", body = ErrorBody),
        (status = 429, description = "Too many jobs queued or running; retry after `retry_after_s`", body = ErrorBody),
        (status = 503, description = "The link to the stand is down", body = ErrorBody),
    ))]
pub async fn create_speed_test(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
    ApiJson(req): ApiJson<SpeedTestRequest>,
) -> Result<Accepted, ApiError> {
    let info = state.info();
    let default_step = info.default_step();
    req.validate(info.max_rpm(), &default_step)?;
    may_start(&state, &s.0)?;
    let rate = req.rate_hz.unwrap_or(info.loop_rate_hz);
    let b0 = speed_test_b0(&state);
    let controller = req
        .controller(rate, b0.b0, info.supply_v)
        .map_err(|e| ApiError::unprocessable(None, e))?;
    let step = req.step_or(&default_step);
    let ctl = jobs::create(&state, JobKind::SpeedTest, &s.0)?;
    let resp = jobs::accepted(&ctl, JobKind::SpeedTest);
    let st = state.clone();
    tokio::spawn(async move {
        let _turn = st.rig_queue.clone().lock_owned().await;
        let progress = ctl.clone();
        let (program, done) = SpeedTestProgram::new(
            step.clone(),
            controller,
            rate,
            Some(info.speed_bounds()),
            Box::new(move |f| progress.progress(f, "running")),
        );
        if !start_on_rig(&st, &ctl, &s.0, Box::new(program)).await {
            return;
        }
        let (rec, outcome) = done.await.unwrap_or((
            Default::default(),
            Outcome::Stopped {
                why: "the rig runtime stopped".into(),
            },
        ));
        let (status, message) = end_status(&outcome);
        let result = SpeedTestResult::new(&rec, &step, rate, outcome);
        let report = SpeedTestReport::new(ctl.id(), &req, result, &b0);
        let meta = RunMeta {
            id: ctl.id().to_owned(),
            kind: JobKind::SpeedTest,
            created: rfc3339_now(),
            label: req.label.clone().unwrap_or_else(|| {
                format!(
                    "{} step {}→{} r/min",
                    req.controller.name(),
                    step.from_rpm,
                    step.to_rpm
                )
            }),
            prop: Some(info.prop.clone()),
            status,
            files: vec!["series.csv".into(), "run.json".into()],
        };
        let files = vec![(
            "series.csv".to_owned(),
            stand_driver::program::speed_test::record_csv(&rec),
        )];
        jobs::persist(
            &st,
            &ctl,
            meta,
            JobResult::SpeedTest(Box::new(report)),
            files,
            &message,
        );
    });
    Ok(resp)
}

/// The default ADRC `b0` now: from the current identified parameters when they have the
/// motor's K_t, R_a and J, else the rig's.
fn speed_test_b0(state: &AppState) -> DefaultB0 {
    let info = state.info();
    default_b0(state.current_params().as_ref(), &info.prop, info.b0())
}

/// What a speed test uses for what its request leaves out, on the mounted bench.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct SpeedTestDefaults {
    /// Default ADRC input gain b₀, (rad/s²)/V.
    pub b0: f64,
    /// Where it comes from.
    pub b0_source: B0Source,
    /// The parameter file it comes from, when identified.
    pub b0_params_id: Option<String>,
    /// Why the identified parameters are not used, when they are not.
    pub b0_note: Option<String>,
    /// Default loop rate, Hz.
    pub rate_hz: f64,
    /// Nominal supply voltage, V (the loop's output limit).
    pub supply_v: f64,
    /// Highest speed a step may ask for, r/min (90 % of the speed limit).
    pub max_rpm: f64,
    /// The default step.
    pub step: StepSpec,
    /// The ADRC gains of an empty request.
    pub adrc: Gains,
    /// The PID gains of an empty request with `controller: pid`.
    pub pid: Gains,
    /// Motor current the loop's output is bounded to, A.
    pub current_limit_a: f64,
    /// Largest duty change per second on this bench, 1/s.
    pub max_slew_per_s: f64,
}

/// The defaults of a speed test on the mounted bench.
#[utoipa::path(get, path = "/speed-tests/defaults", tag = "speed tests",
    responses((status = 200, description = "The defaults", body = SpeedTestDefaults)))]
pub async fn speed_test_defaults(State(state): State<AppState>) -> ApiJson<SpeedTestDefaults> {
    let b0 = speed_test_b0(&state);
    let info = state.info();
    let req = SpeedTestRequest::default();
    let pid = SpeedTestRequest {
        controller: crate::speed_test::ControllerKind::Pid,
        ..req.clone()
    };
    ApiJson(SpeedTestDefaults {
        b0: b0.b0,
        b0_source: b0.source,
        b0_params_id: b0.params_id,
        b0_note: b0.note,
        rate_hz: info.loop_rate_hz,
        supply_v: info.supply_v,
        max_rpm: info.max_rpm(),
        step: info.default_step(),
        adrc: req.gains(b0.b0),
        pid: pid.gains(b0.b0),
        current_limit_a: info.speed_bounds().i_max_a,
        max_slew_per_s: info.limits.max_slew_per_s,
    })
}

/// A speed test: its state, and its report (series, metrics, gains) once it has ended.
#[utoipa::path(get, path = "/speed-tests/{id}", tag = "speed tests", params(JobPath),
    responses(
        (status = 200, description = "The job", body = Job<SpeedTestReport>),
        (status = 404, description = "No such speed test", body = ErrorBody),
        (status = 500, description = "Its stored run is unreadable (`run_unreadable`)", body = ErrorBody),
    ))]
pub async fn get_speed_test(
    State(state): State<AppState>,
    Path(JobPath { id }): Path<JobPath>,
) -> Result<ApiJson<Job<SpeedTestReport>>, ApiError> {
    jobs::job::<SpeedTestReport>(&state, &id).map(ApiJson)
}

/// Cancels a speed test: the motor goes to zero; the series so far is stored.
#[utoipa::path(post, path = "/speed-tests/{id}/cancel", tag = "speed tests", params(JobPath),
    responses(
        (status = 200, description = "Cancelled, or had already ended", body = CancelResponse),
        (status = 404, description = "No such speed test", body = ErrorBody),
        (status = 500, description = "Its stored run is unreadable (`run_unreadable`)", body = ErrorBody),
    ))]
pub async fn cancel_speed_test(
    State(state): State<AppState>,
    Path(JobPath { id }): Path<JobPath>,
) -> Result<ApiJson<CancelResponse>, ApiError> {
    jobs::cancel(&state, &id, JobKind::SpeedTest)
        .await
        .map(ApiJson)
}

/// Deletes a speed test: cancelled if live (the motor to zero), its run removed.
#[utoipa::path(delete, path = "/speed-tests/{id}", tag = "speed tests", params(JobPath),
    responses(
        (status = 200, description = "Deleted", body = Deleted),
        (status = 404, description = "No such speed test", body = ErrorBody),
        (status = 500, description = "The run could not be removed", body = ErrorBody),
    ))]
pub async fn delete_speed_test(
    State(state): State<AppState>,
    Path(JobPath { id }): Path<JobPath>,
) -> Result<ApiJson<Deleted>, ApiError> {
    jobs::delete(&state, &id, JobKind::SpeedTest)
        .await
        .map(ApiJson)
}
