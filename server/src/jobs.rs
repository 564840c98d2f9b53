//! The job manager: every sweep, speed test and simulation is a job with a status
//! (queued → running → done | failed | cancelled), a progress in 0..1 and a message.
//! Events go out on a broadcast channel (the SSE `job` event). Finished jobs are persisted
//! as runs by whoever ran them; [`Jobs`] keeps the live ones and the latest results of this
//! process ([`MAX_FINISHED`]; older ones are read back from storage).
//!
//! Work is bounded: a session may have [`PER_SESSION`] jobs queued or running and the
//! server [`GLOBAL`] in all ([`Jobs::create`] refuses beyond, with when to retry). Four per
//! session lets one page queue a sweep, a speed test and a simulation with one to spare;
//! 32 in all is eight such users, and with every job bounded in time (a sweep's plan, a
//! speed test's 30 s, a simulation's simulated-time budget) it is well under an hour of work.
//! A queued job that is cancelled or deleted frees its slot at once.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};

use serde::{Deserialize, Serialize};
use tokio::sync::broadcast;

use crate::simulation::SimulationReport;
use crate::speed_test::SpeedTestReport;
use crate::sweep::SweepReport;

/// Most jobs one session may have queued or running.
pub const PER_SESSION: usize = 4;
/// Most jobs queued or running on the server.
pub const GLOBAL: usize = 32;
/// Finished jobs kept in memory (their runs stay in storage).
pub const MAX_FINISHED: usize = 256;
/// The retry hint of a refused job, s: about the time a short job takes.
pub const RETRY_AFTER_S: u64 = 5;

/// What a job does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum JobKind {
    /// A propeller sweep on the rig.
    Sweep,
    /// A closed-loop speed step on the rig.
    SpeedTest,
    /// An altitude simulation.
    Simulation,
}

impl JobKind {
    /// The snake_case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Sweep => "sweep",
            Self::SpeedTest => "speed_test",
            Self::Simulation => "simulation",
        }
    }

    /// The collection of the API that holds jobs of this kind (`/api/sweeps`).
    pub fn collection(self) -> &'static str {
        match self {
            Self::Sweep => "/api/sweeps",
            Self::SpeedTest => "/api/speed-tests",
            Self::Simulation => "/api/simulations",
        }
    }
}

/// Where a job is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum JobStatus {
    /// Waiting (for the rig or a worker).
    Queued,
    /// Running.
    Running,
    /// Finished successfully.
    Done,
    /// Failed (cutoff, error).
    Failed,
    /// Cancelled on request.
    Cancelled,
}

impl JobStatus {
    /// Whether the job has ended.
    pub fn is_final(self) -> bool {
        matches!(self, Self::Done | Self::Failed | Self::Cancelled)
    }

    /// The snake_case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Queued => "queued",
            Self::Running => "running",
            Self::Done => "done",
            Self::Failed => "failed",
            Self::Cancelled => "cancelled",
        }
    }
}

/// A job's public state, also the SSE `job` event and the items of `GET /api/jobs`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct JobEvent {
    /// Job id (also the id of the run it produces).
    pub id: String,
    /// Kind.
    pub kind: JobKind,
    /// Status.
    pub status: JobStatus,
    /// 0..1.
    #[schema(minimum = 0, maximum = 1)]
    pub progress: f64,
    /// Latest human message.
    pub message: String,
}

/// What a job produced (also for failed and cancelled jobs, with their partial data): the
/// `result` of a job and of its stored run.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
#[serde(untagged)]
pub enum JobResult {
    /// A sweep's report.
    Sweep(Box<SweepReport>),
    /// A speed test's report.
    SpeedTest(Box<SpeedTestReport>),
    /// A simulation's report.
    Simulation(Box<SimulationReport>),
}

impl JobResult {
    /// The kind of job that makes this result.
    pub fn kind(&self) -> JobKind {
        match self {
            Self::Sweep(_) => JobKind::Sweep,
            Self::SpeedTest(_) => JobKind::SpeedTest,
            Self::Simulation(_) => JobKind::Simulation,
        }
    }

    /// The result of a `kind` job as stored in JSON; the error is serde's (with its path).
    pub fn from_json(kind: JobKind, v: serde_json::Value) -> Result<Self, serde_json::Error> {
        Ok(match kind {
            JobKind::Sweep => Self::Sweep(Box::new(serde_json::from_value(v)?)),
            JobKind::SpeedTest => Self::SpeedTest(Box::new(serde_json::from_value(v)?)),
            JobKind::Simulation => Self::Simulation(Box::new(serde_json::from_value(v)?)),
        })
    }
}

/// A report of one kind of job (the `R` of [`Job`]).
pub trait Report: Sized + Serialize + utoipa::ToSchema {
    /// The kind of job that makes it.
    const KIND: JobKind;
    /// It, if `r` is one.
    fn from_result(r: JobResult) -> Option<Self>;
}

impl Report for SweepReport {
    const KIND: JobKind = JobKind::Sweep;
    fn from_result(r: JobResult) -> Option<Self> {
        match r {
            JobResult::Sweep(x) => Some(*x),
            _ => None,
        }
    }
}

impl Report for SpeedTestReport {
    const KIND: JobKind = JobKind::SpeedTest;
    fn from_result(r: JobResult) -> Option<Self> {
        match r {
            JobResult::SpeedTest(x) => Some(*x),
            _ => None,
        }
    }
}

impl Report for SimulationReport {
    const KIND: JobKind = JobKind::Simulation;
    fn from_result(r: JobResult) -> Option<Self> {
        match r {
            JobResult::Simulation(x) => Some(*x),
            _ => None,
        }
    }
}

/// A job as `GET /api/{sweeps,speed-tests,simulations}/{id}` returns it.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Job<R> {
    /// Job id (also the run's).
    pub id: String,
    /// Kind.
    pub kind: JobKind,
    /// Status.
    pub status: JobStatus,
    /// 0..1.
    #[schema(minimum = 0, maximum = 1)]
    pub progress: f64,
    /// Latest human message (the run's label once stored).
    pub message: String,
    /// What it produced: absent until it has ended, and for a job that ended before it
    /// produced anything.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub result: Option<R>,
}

/// The answer to a job's creation (202).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct JobAccepted {
    /// Job id.
    pub id: String,
    /// Kind.
    pub kind: JobKind,
    /// Always `queued`.
    pub status: JobStatus,
    /// Where to poll it (`GET`), cancel it (`POST …/cancel`) or delete it (`DELETE`).
    pub url: String,
}

/// The answer to `POST …/{id}/cancel`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct CancelResponse {
    /// Job id.
    pub id: String,
    /// Whether the job was live and is now stopping (false: it had already ended).
    pub cancelled: bool,
    /// Its status now (`cancelled` at once for a queued job; a running one ends shortly,
    /// keeping what it measured).
    pub status: JobStatus,
}

/// The answer to a `DELETE` of a job or a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Deleted {
    /// The id.
    pub id: String,
    /// Always true: it is gone (a live job was cancelled first, the motor stopped).
    pub deleted: bool,
}

/// A job's state and result.
#[derive(Debug, Clone, PartialEq)]
pub struct JobView {
    /// State.
    pub event: JobEvent,
    /// The result once there is one (also for failed/cancelled jobs with partial data).
    pub result: Option<JobResult>,
}

impl JobView {
    /// As the API shows a job whose results are `R`s.
    pub fn typed<R: Report>(self) -> Job<R> {
        let e = self.event;
        Job {
            id: e.id,
            kind: e.kind,
            status: e.status,
            progress: e.progress,
            message: e.message,
            result: self.result.and_then(R::from_result),
        }
    }
}

struct Entry {
    view: JobView,
    cancel: Arc<AtomicBool>,
    deleted: Arc<AtomicBool>,
    session: String,
    /// Creation order, to forget the oldest finished jobs first.
    seq: u64,
}

impl Entry {
    fn is_live(&self) -> bool {
        !self.view.event.status.is_final()
    }
}

/// Why a job was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum QuotaError {
    /// The session has [`PER_SESSION`] jobs queued or running.
    #[error(
        "you have {active} jobs queued or running, the most one session may have is {limit}: wait for one to end, or cancel one (POST …/{{id}}/cancel)"
    )]
    Session {
        /// Its live jobs.
        active: usize,
        /// The limit.
        limit: usize,
    },
    /// The server has [`GLOBAL`] jobs queued or running.
    #[error(
        "the server has {active} jobs queued or running, the most it takes is {limit}: retry when some have ended"
    )]
    Global {
        /// Live jobs.
        active: usize,
        /// The limit.
        limit: usize,
    },
}

/// The limits [`Jobs::create`] applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Quota {
    /// Live jobs per session.
    pub per_session: usize,
    /// Live jobs in all.
    pub global: usize,
}

impl Default for Quota {
    fn default() -> Self {
        Self {
            per_session: PER_SESSION,
            global: GLOBAL,
        }
    }
}

struct Registry {
    entries: HashMap<String, Entry>,
    next_seq: u64,
}

/// The registry of this process's jobs.
#[derive(Clone)]
pub struct Jobs {
    inner: Arc<Mutex<Registry>>,
    events: broadcast::Sender<JobEvent>,
    quota: Quota,
}

impl std::fmt::Debug for Jobs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Jobs").finish_non_exhaustive()
    }
}

impl Default for Jobs {
    fn default() -> Self {
        Self::new()
    }
}

/// A fresh id: a prefix (a job's kind, `params`), UTC time and 32 random bits, e.g.
/// `sweep-20261214T202243Z-1a2b3c4d`.
pub fn new_id(prefix: &str) -> String {
    let t = crate::storage::rfc3339_now().replace(['-', ':'], "");
    format!("{prefix}-{t}-{:08x}", rand::random::<u32>())
}

impl Jobs {
    /// An empty registry with the default [`Quota`].
    pub fn new() -> Self {
        Self::with_quota(Quota::default())
    }

    /// An empty registry with `quota`.
    pub fn with_quota(quota: Quota) -> Self {
        let (events, _) = broadcast::channel(256);
        Self {
            inner: Arc::new(Mutex::new(Registry {
                entries: HashMap::new(),
                next_seq: 0,
            })),
            events,
            quota,
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Registry> {
        // A panic while holding the lock leaves plain data behind; keep serving it.
        self.inner.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Registers a queued job of `session` and returns its control, unless the session or
    /// the server already has as many live jobs as its [`Quota`] allows.
    pub fn create(&self, kind: JobKind, session: &str) -> Result<JobCtl, QuotaError> {
        let id = new_id(kind.as_str());
        let cancel = Arc::new(AtomicBool::new(false));
        let deleted = Arc::new(AtomicBool::new(false));
        let event = JobEvent {
            id: id.clone(),
            kind,
            status: JobStatus::Queued,
            progress: 0.0,
            message: "queued".into(),
        };
        {
            let mut g = self.lock();
            let live = g.entries.values().filter(|e| e.is_live()).count();
            let mine = g
                .entries
                .values()
                .filter(|e| e.is_live() && e.session == session)
                .count();
            if mine >= self.quota.per_session {
                return Err(QuotaError::Session {
                    active: mine,
                    limit: self.quota.per_session,
                });
            }
            if live >= self.quota.global {
                return Err(QuotaError::Global {
                    active: live,
                    limit: self.quota.global,
                });
            }
            let seq = g.next_seq;
            g.next_seq += 1;
            g.entries.insert(
                id.clone(),
                Entry {
                    view: JobView {
                        event: event.clone(),
                        result: None,
                    },
                    cancel: cancel.clone(),
                    deleted: deleted.clone(),
                    session: session.to_owned(),
                    seq,
                },
            );
            forget_oldest(&mut g.entries);
        }
        let _ = self.events.send(event);
        Ok(JobCtl {
            id,
            jobs: self.clone(),
            cancel,
            deleted,
        })
    }

    /// A job of this process (not one deleted).
    pub fn get(&self, id: &str) -> Option<JobView> {
        self.lock()
            .entries
            .get(id)
            .filter(|e| !e.deleted.load(Ordering::SeqCst))
            .map(|e| e.view.clone())
    }

    /// All jobs of this process that have not ended, oldest first.
    pub fn active(&self) -> Vec<JobEvent> {
        let g = self.lock();
        let mut v: Vec<&Entry> = g
            .entries
            .values()
            .filter(|e| e.is_live() && !e.deleted.load(Ordering::SeqCst))
            .collect();
        v.sort_by_key(|e| e.seq);
        v.into_iter().map(|e| e.view.event.clone()).collect()
    }

    /// Cancels job `id`: a queued job ends `cancelled` at once (its slot is free), a
    /// running one is flagged and ends when its program has stopped. `None` if there is no
    /// such job, else whether it was live, and its status now.
    pub fn request_cancel(&self, id: &str) -> Option<(bool, JobStatus)> {
        let event = {
            let mut g = self.lock();
            let e = g
                .entries
                .get_mut(id)
                .filter(|e| !e.deleted.load(Ordering::SeqCst))?;
            if !e.is_live() {
                return Some((false, e.view.event.status));
            }
            e.cancel.store(true, Ordering::SeqCst);
            if e.view.event.status != JobStatus::Queued {
                return Some((true, e.view.event.status));
            }
            e.view.event.status = JobStatus::Cancelled;
            e.view.event.message = "cancelled while queued".into();
            e.view.event.clone()
        };
        let _ = self.events.send(event);
        Some((true, JobStatus::Cancelled))
    }

    /// Deletes job `id`: cancelled first if live (see [`Jobs::request_cancel`]), then gone
    /// from this registry at once for readers; its task sees [`JobCtl::is_deleted`] and
    /// stores nothing. Returns whether there was such a job, and whether it was live.
    pub fn delete(&self, id: &str) -> Option<bool> {
        let live = self.request_cancel(id).map(|(live, _)| live)?;
        let mut g = self.lock();
        if let Some(e) = g.entries.get(id) {
            e.deleted.store(true, Ordering::SeqCst);
            // An ended job has no task left to clean up after it.
            if !e.is_live() {
                g.entries.remove(id);
            }
        }
        Some(live)
    }

    /// Forgets job `id` from memory (its stored run was deleted).
    pub fn forget(&self, id: &str) {
        let mut g = self.lock();
        if let Some(e) = g.entries.get(id) {
            e.deleted.store(true, Ordering::SeqCst);
            if !e.is_live() {
                g.entries.remove(id);
            }
        }
    }

    /// Subscribes to job events.
    pub fn subscribe(&self) -> broadcast::Receiver<JobEvent> {
        self.events.subscribe()
    }

    fn update(&self, id: &str, f: impl FnOnce(&mut JobView) -> bool) {
        let event = {
            let mut g = self.lock();
            let Some(e) = g.entries.get_mut(id) else {
                return;
            };
            if !e.is_live() || !f(&mut e.view) {
                return;
            }
            let event = e.view.event.clone();
            if e.deleted.load(Ordering::SeqCst) && !e.is_live() {
                g.entries.remove(id);
            }
            event
        };
        let _ = self.events.send(event);
    }
}

/// Drops the oldest finished entries beyond [`MAX_FINISHED`].
fn forget_oldest(entries: &mut HashMap<String, Entry>) {
    let finished = entries.values().filter(|e| !e.is_live()).count();
    if finished <= MAX_FINISHED {
        return;
    }
    let mut old: Vec<(u64, String)> = entries
        .iter()
        .filter(|(_, e)| !e.is_live())
        .map(|(id, e)| (e.seq, id.clone()))
        .collect();
    old.sort();
    for (_, id) in old.into_iter().take(finished - MAX_FINISHED) {
        entries.remove(&id);
    }
}

/// The handle a running job uses to report.
#[derive(Clone)]
pub struct JobCtl {
    id: String,
    jobs: Jobs,
    cancel: Arc<AtomicBool>,
    deleted: Arc<AtomicBool>,
}

impl std::fmt::Debug for JobCtl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("JobCtl").field("id", &self.id).finish()
    }
}

impl JobCtl {
    /// The job id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// Whether cancellation was requested (also by a delete).
    pub fn is_cancelled(&self) -> bool {
        self.cancel.load(Ordering::SeqCst)
    }

    /// Whether the job was deleted: store nothing, remove what it wrote.
    pub fn is_deleted(&self) -> bool {
        self.deleted.load(Ordering::SeqCst)
    }

    /// The answer to its creation.
    pub fn accepted(&self, kind: JobKind) -> JobAccepted {
        JobAccepted {
            id: self.id.clone(),
            kind,
            status: JobStatus::Queued,
            url: format!("{}/{}", kind.collection(), self.id),
        }
    }

    /// Marks the job running.
    pub fn running(&self, message: &str) {
        self.jobs.update(&self.id, |v| {
            v.event.status = JobStatus::Running;
            v.event.message = message.to_owned();
            true
        });
    }

    /// Reports progress (0..1); events are sent at most once per percent.
    pub fn progress(&self, progress: f64, message: &str) {
        let p = if progress.is_finite() {
            progress.clamp(0.0, 1.0)
        } else {
            0.0
        };
        self.jobs.update(&self.id, |v| {
            let changed = (p - v.event.progress).abs() >= 0.01 || v.event.message != message;
            if changed {
                v.event.progress = p;
                v.event.message = message.to_owned();
            }
            changed
        });
    }

    /// Ends the job.
    pub fn finish(&self, status: JobStatus, message: &str, result: Option<JobResult>) {
        self.jobs.update(&self.id, |v| {
            v.event.status = status;
            if status == JobStatus::Done {
                v.event.progress = 1.0;
            }
            v.event.message = message.to_owned();
            v.result = result;
            true
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sim_result() -> JobResult {
        JobResult::Simulation(Box::new(SimulationReport::empty_for_tests()))
    }

    #[test]
    fn a_job_goes_through_its_states_and_emits_events() {
        let jobs = Jobs::new();
        let mut rx = jobs.subscribe();
        let ctl = jobs.create(JobKind::Simulation, "s").expect("room");
        assert!(ctl.id().starts_with("simulation-"));
        ctl.running("step 1");
        ctl.progress(0.5, "step 5");
        ctl.progress(0.501, "step 5"); // below a percent: no event
        ctl.finish(JobStatus::Done, "done", Some(sim_result()));
        ctl.progress(0.2, "late"); // after the end: ignored
        let statuses: Vec<_> = std::iter::from_fn(|| rx.try_recv().ok())
            .map(|e| (e.status, e.progress))
            .collect();
        assert_eq!(
            statuses,
            vec![
                (JobStatus::Queued, 0.0),
                (JobStatus::Running, 0.0),
                (JobStatus::Running, 0.5),
                (JobStatus::Done, 1.0)
            ]
        );
        let v = jobs.get(ctl.id()).expect("job");
        assert_eq!(v.result, Some(sim_result()));
        assert!(jobs.active().is_empty());
        assert_eq!(
            jobs.request_cancel(ctl.id()),
            Some((false, JobStatus::Done)),
            "an ended job cannot be cancelled"
        );
    }

    #[test]
    fn cancel_ends_a_queued_job_at_once_and_flags_a_running_one() {
        let jobs = Jobs::new();
        let queued = jobs.create(JobKind::Simulation, "s").expect("room");
        assert_eq!(
            jobs.request_cancel(queued.id()),
            Some((true, JobStatus::Cancelled))
        );
        assert!(queued.is_cancelled());
        assert!(jobs.active().is_empty(), "its slot is free");
        let running = jobs.create(JobKind::Simulation, "s").expect("room");
        running.running("simulating");
        assert_eq!(
            jobs.request_cancel(running.id()),
            Some((true, JobStatus::Running))
        );
        assert!(running.is_cancelled());
        assert_eq!(jobs.active().len(), 1, "running until its program stops");
        assert_eq!(jobs.request_cancel("nope"), None);
    }

    #[test]
    fn sessions_and_the_server_are_bounded_and_a_deleted_queued_job_frees_its_slot() {
        let jobs = Jobs::with_quota(Quota {
            per_session: 2,
            global: 3,
        });
        let a1 = jobs.create(JobKind::Simulation, "a").expect("room");
        let _a2 = jobs.create(JobKind::Simulation, "a").expect("room");
        assert!(matches!(
            jobs.create(JobKind::Simulation, "a"),
            Err(QuotaError::Session {
                active: 2,
                limit: 2
            })
        ));
        let _b1 = jobs.create(JobKind::Simulation, "b").expect("room");
        assert!(matches!(
            jobs.create(JobKind::Simulation, "c"),
            Err(QuotaError::Global {
                active: 3,
                limit: 3
            })
        ));
        assert_eq!(jobs.delete(a1.id()), Some(true));
        assert!(jobs.get(a1.id()).is_none(), "gone for readers at once");
        assert!(a1.is_deleted() && a1.is_cancelled());
        jobs.create(JobKind::Simulation, "c")
            .expect("the deleted job's slot is free");
    }

    #[test]
    fn a_deleted_running_job_leaves_the_registry_when_it_ends() {
        let jobs = Jobs::new();
        let ctl = jobs.create(JobKind::Simulation, "s").expect("room");
        ctl.running("simulating");
        assert_eq!(jobs.delete(ctl.id()), Some(true));
        assert!(jobs.get(ctl.id()).is_none());
        assert!(jobs.active().is_empty(), "not shown");
        ctl.finish(JobStatus::Cancelled, "cancelled", None);
        assert!(jobs.lock().entries.is_empty());
    }

    #[test]
    fn only_the_newest_finished_jobs_stay_in_memory() {
        let jobs = Jobs::new();
        let first = jobs.create(JobKind::Simulation, "s").expect("room");
        first.finish(JobStatus::Done, "done", None);
        for _ in 0..MAX_FINISHED {
            let c = jobs.create(JobKind::Simulation, "s").expect("room");
            c.finish(JobStatus::Done, "done", None);
        }
        jobs.create(JobKind::Simulation, "s").expect("room");
        assert!(jobs.get(first.id()).is_none());
        assert_eq!(jobs.lock().entries.len(), MAX_FINISHED + 1);
    }
}
