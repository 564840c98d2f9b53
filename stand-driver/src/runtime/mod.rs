//! The rig runtime: the one way thrustlab drives a stand, from the command line and from
//! the server alike.
//!
//! One owner task holds the [`Stand`] and serialises every access to it. It runs a
//! fixed-rate cycle (50 Hz idle, or the rate the running [`Program`] asks for): each cycle
//! reads one [`Sample`], lets the [`SafetyMonitor`] check it, lets the running program (a
//! sweep, a speed test) or the manual duty choose the next demand, passes it through the
//! bench's slew limit and commands it at once, and publishes [`Telemetry`] at 50 Hz. The
//! cycle is pipelined: the command carries the request for the next sample, whose answer
//! crosses the wire while the owner waits for its tick, so that a 115200-baud VESC UART
//! (≈ 3.4 ms of bytes per cycle) sustains 250 Hz. Everything else (arming, estop, taring,
//! starting and cancelling programs, lease renewals) reaches it over a channel through a
//! cloneable [`RigHandle`].
//!
//! Safety, in one place:
//! * the [`SafetyMonitor`] is the only latch: every limit, a lost link, an ESC fault, the
//!   estop, a lapsed lease, a non-finite command and a panic trip it, and it stays tripped
//!   until cleared;
//! * every way out (disarm, estop, a cutoff, shutdown, the handle dropped) goes through
//!   [`Stand::stop`];
//! * commands are [`Duty`]s (never NaN), slewed at the bench's limit (a program may ask
//!   for less, an identification sweep for none), and a zero demand is applied at once;
//! * control is a [`lease::Lease`]: a silent controller loses the rig.
//!
//! The runtime takes its clock as an argument ([`clock::Clock`]): on hardware it runs on a
//! thread of its own with the wall clock ([`RigHandle::spawn`]); tests run it on a paused
//! tokio runtime ([`RigHandle::spawn_with_clock`]) and drive time themselves.

pub mod clock;
pub mod lease;
mod owner;

use std::time::Duration;

use serde::Serialize;
use tokio::sync::{broadcast, mpsc, oneshot, watch};

pub use clock::{Clock, TokioClock, WallClock};

use crate::command::Duty;
use crate::program::Program;
use crate::safety::{Cutoff, LimitError, Limits};
use crate::stand::{Sample, Stand, StandInfo};

/// Idle cycle (and telemetry) period: 50 Hz.
pub const TELEMETRY_PERIOD: Duration = Duration::from_millis(20);
/// The lease of a controlling client that talks over the network (the server's): 2 s of
/// silence stop the motor.
pub const NETWORK_LEASE: Duration = Duration::from_secs(2);

/// How a runtime runs.
#[derive(Debug, Clone, PartialEq)]
pub struct RuntimeConfig {
    /// The limits of the bench (and its slew limit).
    pub limits: Limits,
    /// How long a controlling session may be silent (`None`: never lapses, for a runtime
    /// driven from its own process).
    pub lease: Option<Duration>,
}

impl RuntimeConfig {
    /// A runtime for a network client (the server): `limits`, [`NETWORK_LEASE`].
    pub fn networked(limits: Limits) -> Self {
        Self {
            limits,
            lease: Some(NETWORK_LEASE),
        }
    }

    /// A runtime driven from its own process (the command line): `limits`, no lease.
    pub fn local(limits: Limits) -> Self {
        Self {
            limits,
            lease: None,
        }
    }
}

/// One telemetry record as broadcast (and sent on the server's SSE stream).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Telemetry {
    /// Sequence number, +1 per record, from 0 (a gap means a slow reader skipped some).
    pub seq: u64,
    /// Seconds since the runtime started.
    pub t_s: f64,
    /// Thrust, N.
    pub thrust_n: Option<f64>,
    /// Torque, N·m.
    pub torque_nm: Option<f64>,
    /// Shaft speed (the ESC's, else optical), r/min.
    pub speed_rpm: Option<f64>,
    /// Motor current, A.
    pub motor_current_a: Option<f64>,
    /// Battery current, A.
    pub battery_current_a: Option<f64>,
    /// Battery voltage, V.
    pub voltage_v: Option<f64>,
    /// Temperature, °C.
    pub temperature_c: Option<f64>,
    /// Demand applied, 0..1.
    pub duty: f64,
    /// Whether the rig is armed.
    pub armed: bool,
    /// The latched cutoff, if any.
    pub cutoff: Option<Cutoff>,
}

/// A snapshot of the runtime's state.
#[derive(Debug, Clone, PartialEq)]
pub struct RigStatus {
    /// Armed (the motor may be driven).
    pub armed: bool,
    /// The latched cutoff, if any.
    pub cutoff: Option<Cutoff>,
    /// The session holding the lease (a secret: never show it to anyone else).
    pub controller: Option<String>,
    /// Time left on the controller's lease, s (`None` without a controller or a timeout).
    pub lease_remaining_s: Option<f64>,
    /// Demand applied, 0..1.
    pub duty: f64,
    /// The newest sample.
    pub sample: Sample,
    /// Id of the job whose program is running.
    pub job: Option<String>,
    /// Whether the last exchange with the stand succeeded.
    pub link_ok: bool,
    /// The stand.
    pub stand: StandInfo,
    /// The limits in force.
    pub limits: Limits,
    /// The bench's own limits (its preset): the loosest [`RigHandle::set_limits`] accepts.
    pub bench_limits: Limits,
}

/// Why the runtime refused a command.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    /// Another session controls the rig.
    #[error("the rig is controlled by another session; wait until it disarms")]
    Busy,
    /// A cutoff is latched.
    #[error("a cutoff is latched ({0}); clear it first")]
    CutOff(String),
    /// The command needs the rig armed by this session.
    #[error("the rig is not armed; arm it first")]
    NotArmed,
    /// A program (sweep or speed test) is running.
    #[error("a job is running on the rig ({0}); cancel it or wait")]
    ProgramRunning(String),
    /// The motor must be at rest.
    #[error("the motor is turning; set the duty to zero first")]
    MotorRunning,
    /// The stand does not answer.
    #[error("{0}")]
    Link(String),
    /// The runtime has stopped.
    #[error("the rig runtime has stopped")]
    Gone,
}

/// Why [`RigHandle::set_limits`] did not change the limits.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetLimitsError {
    /// The rig refused now (another session controls it, a job runs, the motor turns).
    #[error(transparent)]
    Refused(#[from] Refusal),
    /// A value is not allowed on this bench (it would loosen a limit, or is not a number).
    #[error(transparent)]
    Invalid(#[from] LimitError),
}

type Reply = oneshot::Sender<Result<(), Refusal>>;

/// A request to the owner.
enum Command {
    Arm(String, Reply),
    Disarm(String, Reply),
    Estop(oneshot::Sender<()>),
    Tare(String, Reply),
    Clear(String, Reply),
    SetDuty(String, Duty, Reply),
    Start(String, String, Box<dyn Program>, Reply),
    Mount(String, Box<dyn Stand>, Limits, Reply),
    SetLimits(String, Limits, oneshot::Sender<Result<(), SetLimitsError>>),
    Cancel(String, String, oneshot::Sender<bool>),
    Renew(String),
    Shutdown(oneshot::Sender<()>),
}

/// Telemetry broadcast capacity: a slow reader that falls this far behind sees a gap.
const TELEMETRY_CAPACITY: usize = 1024;

/// A cloneable handle to the runtime. When the last handle is dropped, the motor stops
/// and the owner ends.
#[derive(Clone)]
pub struct RigHandle {
    tx: mpsc::Sender<Command>,
    telemetry: broadcast::Sender<Telemetry>,
    status: watch::Receiver<RigStatus>,
}

impl std::fmt::Debug for RigHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RigHandle").finish_non_exhaustive()
    }
}

impl RigHandle {
    /// Starts the runtime for `stand` on a thread of its own with the wall clock, so that
    /// the control loop's timing does not depend on how busy the caller's runtime is.
    pub fn spawn(stand: Box<dyn Stand>, cfg: RuntimeConfig) -> Self {
        let (handle, owner) = owner::Owner::new(stand, cfg, WallClock::new());
        let spawned = std::thread::Builder::new()
            .name("rig-runtime".into())
            .spawn(move || {
                match tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                {
                    Ok(rt) => rt.block_on(owner.run()),
                    Err(e) => eprintln!("thrustlab: cannot start the rig runtime: {e}"),
                }
            });
        // Without its owner the rig answers every command with `Refusal::Gone`.
        if let Err(e) = spawned {
            eprintln!("thrustlab: cannot start the rig runtime's thread: {e}");
        }
        handle
    }

    /// Starts the runtime as a task of the current tokio runtime, on `clock` (tests: a
    /// paused runtime with [`TokioClock`] runs it in virtual time).
    pub fn spawn_with_clock(stand: Box<dyn Stand>, cfg: RuntimeConfig, clock: impl Clock) -> Self {
        let (handle, owner) = owner::Owner::new(stand, cfg, clock);
        tokio::spawn(owner.run());
        handle
    }

    async fn ask(&self, make: impl FnOnce(Reply) -> Command) -> Result<(), Refusal> {
        let (reply, rx) = oneshot::channel();
        self.tx.send(make(reply)).await.map_err(|_| Refusal::Gone)?;
        rx.await.map_err(|_| Refusal::Gone)?
    }

    /// Arms the rig for `session`, which takes the lease.
    pub async fn arm(&self, session: &str) -> Result<(), Refusal> {
        self.ask(|r| Command::Arm(session.to_owned(), r)).await
    }

    /// Stops any program and the motor and disarms; releases control.
    pub async fn disarm(&self, session: &str) -> Result<(), Refusal> {
        self.ask(|r| Command::Disarm(session.to_owned(), r)).await
    }

    /// Emergency stop, from anyone: stop, disarm, latch an `emergency_stop` cutoff.
    pub async fn estop(&self) -> Result<(), Refusal> {
        let (reply, rx) = oneshot::channel();
        self.tx
            .send(Command::Estop(reply))
            .await
            .map_err(|_| Refusal::Gone)?;
        rx.await.map_err(|_| Refusal::Gone)
    }

    /// Tares the load cells (motor at rest).
    pub async fn tare(&self, session: &str) -> Result<(), Refusal> {
        self.ask(|r| Command::Tare(session.to_owned(), r)).await
    }

    /// Clears a latched cutoff; the rig stays disarmed.
    pub async fn clear(&self, session: &str) -> Result<(), Refusal> {
        self.ask(|r| Command::Clear(session.to_owned(), r)).await
    }

    /// Sets the manual demand while armed by `session` and no program runs; the motor goes
    /// there at the bench's slew limit (to zero at once).
    pub async fn set_duty(&self, session: &str, duty: Duty) -> Result<(), Refusal> {
        self.ask(|r| Command::SetDuty(session.to_owned(), duty, r))
            .await
    }

    /// Replaces the stand and its limits (the virtual rig's bench swapped for another
    /// preset), for `session`, with the motor at rest and no program running. The arm
    /// state is kept.
    pub async fn mount(
        &self,
        session: &str,
        stand: Box<dyn Stand>,
        limits: Limits,
    ) -> Result<(), Refusal> {
        let s = session.to_owned();
        self.ask(|r| Command::Mount(s, stand, limits, r)).await
    }

    /// Replaces the limits in force with `limits`, for `session` (the controlling session,
    /// or anyone while nobody controls the rig), with the motor at rest and no program
    /// running. Each value must be finite, above zero and at least as tight as the bench's
    /// own ([`Limits::within`]): limits can be tightened, never loosened. The next program
    /// runs under them (its run file records them); mounting another bench resets them to
    /// its own.
    pub async fn set_limits(&self, session: &str, limits: Limits) -> Result<(), SetLimitsError> {
        let (reply, rx) = oneshot::channel();
        self.tx
            .send(Command::SetLimits(session.to_owned(), limits, reply))
            .await
            .map_err(|_| Refusal::Gone)?;
        rx.await.map_err(|_| Refusal::Gone)?
    }

    /// Starts `program` as job `job`; needs the rig armed by `session` and idle.
    pub async fn start(
        &self,
        session: &str,
        job: &str,
        program: Box<dyn Program>,
    ) -> Result<(), Refusal> {
        self.ask(|r| Command::Start(session.to_owned(), job.to_owned(), program, r))
            .await
    }

    /// Cancels the program of `job` (saying `why`) if it is the one running; true if it
    /// was. The rig stays armed, the motor at zero.
    pub async fn cancel(&self, job: &str, why: &str) -> bool {
        let (reply, rx) = oneshot::channel();
        if self
            .tx
            .send(Command::Cancel(job.to_owned(), why.to_owned(), reply))
            .await
            .is_err()
        {
            return false;
        }
        rx.await.unwrap_or(false)
    }

    /// Renews `session`'s lease, if it holds it. Never waits (a full queue drops the
    /// renewal; the owner is then busy with the session's own commands, which renew too).
    pub fn renew(&self, session: &str) {
        let _ = self.tx.try_send(Command::Renew(session.to_owned()));
    }

    /// Stops the motor, disarms and ends the runtime.
    pub async fn shutdown(&self) {
        let (reply, rx) = oneshot::channel();
        if self.tx.send(Command::Shutdown(reply)).await.is_ok() {
            let _ = rx.await;
        }
    }

    /// Subscribes to the telemetry broadcast.
    pub fn subscribe(&self) -> broadcast::Receiver<Telemetry> {
        self.telemetry.subscribe()
    }

    /// The present state.
    pub fn status(&self) -> RigStatus {
        self.status.borrow().clone()
    }

    /// A receiver of state changes.
    pub fn watch(&self) -> watch::Receiver<RigStatus> {
        self.status.clone()
    }

    /// Waits until the stand has answered (its first sample arrived), up to `timeout`;
    /// false if it did not.
    pub async fn wait_link(&self, timeout: Duration) -> bool {
        let mut w = self.watch();
        tokio::time::timeout(timeout, w.wait_for(|s| s.link_ok))
            .await
            .is_ok_and(|r| r.is_ok())
    }
}
