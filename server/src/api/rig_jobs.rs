//! `/api/sweeps` and `/api/speed-tests`: jobs that run on the rig, one at a time, in order.
//! A job needs the rig armed by the calling session when it is created; its results are
//! stored as a run (also the partial results of a cancelled or cut-off job). The programs
//! are stand-driver's, run by the rig runtime, as on the command line.

use axum::Extension;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::response::IntoResponse;
use serde_json::{Value, json};
use stand_driver::program::{
    SpeedTestProgram, SpeedTestResult, SweepProgram, SweepRecord, SweepUpdate,
};
use stand_driver::runfile::Outcome;
use stand_driver::runtime::Refusal;

use crate::AppState;
use crate::api::rig::refusal;
use crate::error::{ApiError, ApiJson};
use crate::jobs::{JobCtl, JobKind, JobStatus};
use crate::security::Session;
use crate::speed_test::{DefaultB0, SpeedTestReport, SpeedTestRequest, default_b0};
use crate::storage::{RunMeta, rfc3339_now};
use crate::sweep::{RIG_FILES, SweepReport, SweepRequest};

/// `GET /api/jobs`: the jobs of this process that have not ended.
pub async fn active(State(state): State<AppState>) -> ApiJson<Value> {
    ApiJson(json!(state.jobs.active()))
}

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

fn accepted(ctl: &JobCtl) -> (StatusCode, ApiJson<Value>) {
    (
        StatusCode::ACCEPTED,
        ApiJson(json!({"id": ctl.id(), "status": "queued"})),
    )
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

fn persist(
    state: &AppState,
    ctl: &JobCtl,
    meta: RunMeta,
    result: Value,
    files: Vec<(String, Vec<u8>)>,
    status: JobStatus,
    message: &str,
) {
    match state.storage.save_run(&meta, &result, &files) {
        Ok(()) => ctl.finish(status, message, Some(result)),
        Err(e) => ctl.finish(
            JobStatus::Failed,
            &format!("{message}; but storing the run failed: {e}"),
            Some(result),
        ),
    }
}

/// `POST /api/sweeps`.
pub async fn create_sweep(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
    ApiJson(req): ApiJson<SweepRequest>,
) -> Result<impl IntoResponse, ApiError> {
    req.plan
        .0
        .validate()
        .map_err(|e| ApiError::bad_field(e.field(), e.to_string()))?;
    let prop = req
        .prop
        .clone()
        .unwrap_or_else(|| state.info().prop.clone());
    if !identify::propeller::Propeller::PRESET_NAMES.contains(&prop.as_str())
        && (prop.is_empty() || prop.len() > 40)
    {
        return Err(ApiError::bad_field(
            Some("prop".into()),
            format!("prop: `{prop}` is not a propeller name (e.g. 15x8)"),
        ));
    }
    if state.info().is_virtual {
        // The virtual rig mounts the preset asked for (refused while a job runs).
        state
            .mount_virtual(&s.0, &prop)
            .await
            .map_err(super::rig::mount_error)?;
    }
    may_start(&state, &s.0)?;
    let ctl = state.jobs.create(JobKind::Sweep);
    let resp = accepted(&ctl);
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
            kind: "sweep".into(),
            created: rfc3339_now(),
            label: req
                .label
                .clone()
                .unwrap_or_else(|| format!("{prop} sweep, {} steps", report.steps.len())),
            prop: Some(prop),
            status: status.as_str().into(),
            files,
        };
        let csv = stand_driver::program::sweep::steps_csv(&report.steps);
        let result = serde_json::to_value(&report).unwrap_or(Value::Null);
        persist(
            &st,
            &ctl,
            meta,
            result,
            vec![("steps.csv".to_owned(), csv)],
            status,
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

/// A job's JSON from memory, else from storage (jobs of an earlier process).
pub(crate) fn job_json(state: &AppState, id: &str, kind: JobKind) -> Result<Value, ApiError> {
    if let Some(v) = state.jobs.get(id)
        && v.event.kind == kind
    {
        return Ok(json!({"id": id, "kind": kind, "status": v.event.status,
            "progress": v.event.progress, "message": v.event.message, "result": v.result}));
    }
    match state.storage.load_run(id) {
        Ok(Some((meta, result))) if meta.kind == kind.as_str() => Ok(json!({"id": id,
            "kind": kind, "status": meta.status, "progress": 1.0, "message": meta.label,
            "result": result})),
        Ok(_) => Err(ApiError::not_found(format!(
            "no {} with id `{id}`",
            kind.as_str()
        ))),
        Err(e) => Err(ApiError::internal(e.to_string())),
    }
}

async fn cancel(state: &AppState, id: &str, kind: JobKind) -> Result<ApiJson<Value>, ApiError> {
    match state.jobs.get(id) {
        Some(v) if v.event.kind == kind => {
            state.jobs.request_cancel(id);
            state.rig.cancel(id, "cancelled by the operator").await;
            Ok(ApiJson(
                json!({"id": id, "cancelled": !v.event.status.is_final()}),
            ))
        }
        _ => Err(ApiError::not_found(format!(
            "no running {} with id `{id}`",
            kind.as_str()
        ))),
    }
}

/// `GET /api/sweeps/{id}`.
pub async fn get_sweep(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<ApiJson<Value>, ApiError> {
    job_json(&state, &id, JobKind::Sweep).map(ApiJson)
}

/// `DELETE /api/sweeps/{id}`: cancels (the motor goes to zero).
pub async fn cancel_sweep(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<ApiJson<Value>, ApiError> {
    cancel(&state, &id, JobKind::Sweep).await
}

/// `POST /api/speed-tests`.
pub async fn create_speed_test(
    State(state): State<AppState>,
    Extension(s): Extension<Session>,
    ApiJson(req): ApiJson<SpeedTestRequest>,
) -> Result<impl IntoResponse, ApiError> {
    let info = state.info();
    let default_step = info.default_step();
    req.validate(info.max_rpm(), &default_step)
        .map_err(ApiError::bad_request)?;
    may_start(&state, &s.0)?;
    let rate = req.rate_hz.unwrap_or(info.loop_rate_hz);
    let b0 = speed_test_b0(&state);
    let controller = req
        .controller(rate, b0.b0, info.supply_v)
        .map_err(ApiError::bad_request)?;
    let step = req.step_or(&default_step);
    let ctl = state.jobs.create(JobKind::SpeedTest);
    let resp = accepted(&ctl);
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
            kind: "speed_test".into(),
            created: rfc3339_now(),
            label: req.label.clone().unwrap_or_else(|| {
                format!(
                    "{:?} step {}→{} r/min",
                    req.controller, step.from_rpm, step.to_rpm
                )
            }),
            prop: Some(info.prop.clone()),
            status: status.as_str().into(),
            files: vec!["series.csv".into(), "run.json".into()],
        };
        let files = vec![(
            "series.csv".to_owned(),
            stand_driver::program::speed_test::record_csv(&rec),
        )];
        let result = serde_json::to_value(&report).unwrap_or(Value::Null);
        persist(&st, &ctl, meta, result, files, status, &message);
    });
    Ok(resp)
}

/// The default ADRC `b0` now: from the current identified parameters when they have the
/// motor's K_t, R_a and J, else the rig's.
fn speed_test_b0(state: &AppState) -> DefaultB0 {
    let info = state.info();
    default_b0(state.current_params().as_ref(), &info.prop, info.b0())
}

/// `GET /api/speed-tests/defaults`: what a speed test uses for what the request leaves out.
pub async fn speed_test_defaults(State(state): State<AppState>) -> ApiJson<Value> {
    let b0 = speed_test_b0(&state);
    let info = state.info();
    let req = SpeedTestRequest::default();
    ApiJson(
        json!({"b0": b0.b0, "b0_source": b0.source, "b0_params_id": b0.params_id,
        "b0_note": b0.note, "rate_hz": info.loop_rate_hz,
        "supply_v": info.supply_v, "max_rpm": info.max_rpm(), "step": info.default_step(),
        "adrc": req.gains(b0.b0), "pid": SpeedTestRequest {
            controller: crate::speed_test::ControllerKind::Pid, ..req }.gains(b0.b0),
        "current_limit_a": info.speed_bounds().i_max_a,
        "max_slew_per_s": info.limits.max_slew_per_s}),
    )
}

/// `GET /api/speed-tests/{id}`.
pub async fn get_speed_test(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<ApiJson<Value>, ApiError> {
    job_json(&state, &id, JobKind::SpeedTest).map(ApiJson)
}

/// `DELETE /api/speed-tests/{id}`: cancels (the motor goes to zero).
pub async fn cancel_speed_test(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<ApiJson<Value>, ApiError> {
    cancel(&state, &id, JobKind::SpeedTest).await
}
