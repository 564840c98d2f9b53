//! The rig service: one owner task holds the stand and serialises every access to it.
//!
//! The owner runs a fixed-rate cycle (50 Hz idle, or the rate the running [`Program`] asks
//! for): each cycle reads one [`Sample`] from the [`Stand`], checks stand-driver's
//! [`Limits`] (through [`LimitCheck`]), lets the running program (a sweep or a speed test)
//! choose the next duty, commands it at once, and publishes [`Telemetry`] on a broadcast
//! channel at 50 Hz. The cycle is pipelined: the command carries the request for the next
//! sample, whose answer crosses the wire while the owner waits for the next tick, so that a
//! 115200-baud VESC UART (≈ 3.4 ms of bytes per cycle) sustains 250 Hz. Everything else (arming, estop, taring, starting and cancelling
//! programs) reaches it as a [`Command`] over an mpsc channel, answered on a oneshot.
//!
//! Safety: every way out (disarm, estop, a limit, the link failing, a program finishing or
//! panicking, the controlling tab closing, shutdown, the owner's channel closing) commands
//! zero duty first. A cutoff latches until cleared. One session at a time controls the rig.

pub mod limits;
pub mod stand_link;

use std::panic::AssertUnwindSafe;
use std::time::{Duration, Instant};

use futures::FutureExt;
use futures::future::BoxFuture;
use serde::Serialize;
use tokio::sync::{broadcast, mpsc, oneshot, watch};

pub use limits::{Cutoff, LimitCheck, Limits};

/// Idle cycle (and telemetry) period: 50 Hz.
pub const TELEMETRY_PERIOD: Duration = Duration::from_millis(20);
/// Failed exchanges in a row that make a lost link.
const MAX_LINK_FAILURES: u32 = 2;
/// Telemetry broadcast capacity: a slow SSE client that falls this far behind sees a gap.
const TELEMETRY_CAPACITY: usize = 1024;

/// One reading of the stand, SI units.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Sample {
    /// Load-cell thrust (tared), N.
    pub thrust_n: f64,
    /// Reaction torque, N·m.
    pub torque_nm: f64,
    /// Shaft speed, r/min.
    pub speed_rpm: f64,
    /// Shaft speed from the rig board's optical tachometer, r/min (0 without one).
    pub optical_speed_rpm: f64,
    /// Motor current, A.
    pub current_a: f64,
    /// Battery (input) current, A; negative while the motor brakes into the supply.
    pub input_current_a: f64,
    /// Supply voltage at the ESC, V.
    pub voltage_v: f64,
    /// Motor (or ESC) temperature, °C.
    pub temperature_c: f64,
    /// The ESC's fault code (firmware `mc_fault_code`; 0 = none, and for a stand without
    /// an ESC link).
    pub esc_fault_code: u8,
    /// How long before the cycle the readings were taken, s: a pipelined reply answers the
    /// request sent with the previous cycle's command (one period, or two when that reply
    /// was still on the wire), and the board's values are those of that same moment.
    pub age_s: f64,
}

/// Whether a reading `age_s` old is stale at cycle `period`: a cycle older than the one a
/// pipelined reply normally has (its successor was still on the wire, so the cycle reused
/// it).
pub fn is_stale(age_s: f64, period: Duration) -> bool {
    age_s > 1.5 * period.as_secs_f64()
}

/// A failure talking to the stand.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RigError {
    /// The link to the ESC or the rig board failed.
    #[error("link to the stand failed: {0} (check the cable and the power, then clear the cutoff)")]
    Link(String),
}

/// The stand as the rig owner sees it: read a sample, command a duty, tare the load cell.
///
/// The owner calls [`sample`](Stand::sample) then [`command`](Stand::command) once per
/// cycle. A pipelined stand (a VESC) sends the request for the next sample with the
/// command and answers `sample` from that request's reply, waiting for it only if it is
/// still on the wire.
pub trait Stand: Send {
    /// The newest sample (for a VESC: the GET_VALUES_SELECTIVE reply to the last command's
    /// request, waited for until `wait_until` at most, else the one before, with its age in
    /// [`Sample::age_s`]; a fresh request when none is in flight; plus the load cell).
    fn sample(&mut self, wait_until: Instant) -> BoxFuture<'_, Result<Sample, RigError>>;
    /// Commands `duty` (0..1) without waiting for an answer (for a VESC: SET_DUTY and the
    /// request for the next sample, in one write).
    fn command(&mut self, duty: f64) -> BoxFuture<'_, Result<(), RigError>>;
    /// Zeroes the load cell at the present reading.
    fn tare(&mut self) -> BoxFuture<'_, Result<(), RigError>>;
    /// `virtual` or the address of the hardware.
    fn label(&self) -> String;
}

/// How a program ended.
#[derive(Debug, Clone, PartialEq)]
pub enum ProgramEnd {
    /// It ran to its end.
    Completed,
    /// Cancelled on request.
    Cancelled,
    /// A cutoff (limit, estop, link loss, panic) stopped it.
    CutOff(Cutoff),
    /// The rig was disarmed, the controlling session left or the server is stopping.
    Stopped(String),
}

/// A duty program run by the rig owner at its own rate (a sweep, a speed test).
pub trait Program: Send {
    /// Cycle period wanted.
    fn period(&self) -> Duration;
    /// Called every cycle with the newest sample and the cycle's time (the sample was taken
    /// [`Sample::age_s`] earlier); returns the next duty, or `None` when finished.
    fn step(&mut self, at: Instant, sample: &Sample) -> Option<f64>;
    /// Called once when the program ends, with the motor already commanded to zero.
    fn end(&mut self, end: ProgramEnd);
}

/// One telemetry record as broadcast and sent on the SSE stream.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Telemetry {
    /// Sequence number, +1 per record, from 0.
    pub seq: u64,
    /// Seconds since the rig service started.
    pub t_s: f64,
    /// Thrust, N.
    pub thrust_n: f64,
    /// Torque, N·m.
    pub torque_nm: f64,
    /// Speed, r/min.
    pub speed_rpm: f64,
    /// Motor current, A.
    pub current_a: f64,
    /// Battery (input) current, A.
    pub input_current_a: f64,
    /// Supply voltage, V.
    pub voltage_v: f64,
    /// Temperature, °C.
    pub temperature_c: f64,
    /// Duty commanded, 0..1.
    pub duty: f64,
    /// Whether the rig is armed.
    pub armed: bool,
    /// Reason of the latched cutoff, if any.
    pub cutoff: Option<String>,
}

/// A snapshot of the rig service's state.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RigStatus {
    /// Armed (motor may be driven).
    pub armed: bool,
    /// The latched cutoff, if any.
    pub cutoff: Option<Cutoff>,
    /// Session id of the controlling session.
    pub controller: Option<String>,
    /// Duty commanded, 0..1.
    pub duty: f64,
    /// The newest sample.
    pub sample: Sample,
    /// Id of the job whose program is running.
    pub job: Option<String>,
    /// Whether the last exchange with the stand succeeded.
    pub link_ok: bool,
    /// `virtual` or the hardware address.
    pub label: String,
}

/// Why the rig service refused a command.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    /// Another session controls the rig.
    #[error("the rig is controlled by another session; wait until it disarms")]
    Busy,
    /// A cutoff is latched.
    #[error("a cutoff is latched ({0}); clear it first (POST /api/rig/clear)")]
    CutOff(String),
    /// The command needs the rig armed by this session.
    #[error("the rig is not armed; arm it first (POST /api/rig/arm with {{\"confirm\": true}})")]
    NotArmed,
    /// A program (sweep or speed test) is running.
    #[error("a job is running on the rig ({0}); cancel it or wait")]
    ProgramRunning(String),
    /// Taring needs the motor at rest.
    #[error("the motor is driven; set the duty to zero first")]
    MotorRunning,
    /// The stand does not answer.
    #[error("{0}")]
    Link(String),
    /// The rig service has stopped.
    #[error("the rig service has stopped")]
    Gone,
}

type Reply = oneshot::Sender<Result<(), Refusal>>;

/// A request to the rig owner.
enum Command {
    Arm(String, Reply),
    Disarm(String, Reply),
    Estop(oneshot::Sender<()>),
    Tare(String, Reply),
    Clear(String, Reply),
    SetDuty(String, f64, Reply),
    Start(String, String, Box<dyn Program>, Reply),
    Mount(String, Box<dyn Stand>, Limits, Reply),
    Cancel(String, oneshot::Sender<bool>),
    SessionGone(String),
    Shutdown(oneshot::Sender<()>),
}

/// A cloneable handle to the rig owner task.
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
    /// Starts the owner task for `stand` on a thread of its own.
    pub fn spawn(stand: Box<dyn Stand>, limits: Limits) -> Self {
        let (tx, rx) = mpsc::channel(64);
        let (telemetry, _) = broadcast::channel(TELEMETRY_CAPACITY);
        let label = stand.label();
        let (status_tx, status) = watch::channel(RigStatus {
            armed: false,
            cutoff: None,
            controller: None,
            duty: 0.0,
            sample: Sample::default(),
            job: None,
            link_ok: false,
            label,
        });
        let owner = Owner {
            stand,
            safety: LimitCheck::new(limits),
            armed: false,
            cutoff: None,
            controller: None,
            duty: 0.0,
            sample: Sample::default(),
            link_ok: false,
            program: None,
            telemetry: telemetry.clone(),
            status: status_tx,
            seq: 0,
            last_published: None,
            link_failures: 0,
            started: Instant::now(),
        };
        // The owner gets a thread and a runtime of its own, so that the control loop's timing
        // does not depend on how busy the HTTP side is.
        let spawned = std::thread::Builder::new()
            .name("rig-owner".into())
            .spawn(move || {
                match tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                {
                    Ok(rt) => rt.block_on(owner.run(rx)),
                    Err(e) => log(&format!("cannot start the rig owner's runtime: {e}")),
                }
            });
        // Without its owner the rig answers every command with `Refusal::Gone`.
        if let Err(e) = spawned {
            log(&format!("cannot start the rig owner's thread: {e}"));
        }
        Self {
            tx,
            telemetry,
            status,
        }
    }

    async fn ask(&self, make: impl FnOnce(Reply) -> Command) -> Result<(), Refusal> {
        let (reply, rx) = oneshot::channel();
        self.tx.send(make(reply)).await.map_err(|_| Refusal::Gone)?;
        rx.await.map_err(|_| Refusal::Gone)?
    }

    /// Arms the rig for `session`, which becomes its controller.
    pub async fn arm(&self, session: &str) -> Result<(), Refusal> {
        self.ask(|r| Command::Arm(session.to_owned(), r)).await
    }

    /// Stops any program, commands zero and disarms; releases control.
    pub async fn disarm(&self, session: &str) -> Result<(), Refusal> {
        self.ask(|r| Command::Disarm(session.to_owned(), r)).await
    }

    /// Emergency stop from anyone: zero, disarm, latch an `estop` cutoff.
    pub async fn estop(&self) -> Result<(), Refusal> {
        let (reply, rx) = oneshot::channel();
        self.tx
            .send(Command::Estop(reply))
            .await
            .map_err(|_| Refusal::Gone)?;
        rx.await.map_err(|_| Refusal::Gone)
    }

    /// Tares the load cell (motor at rest).
    pub async fn tare(&self, session: &str) -> Result<(), Refusal> {
        self.ask(|r| Command::Tare(session.to_owned(), r)).await
    }

    /// Clears a latched cutoff; the rig stays disarmed.
    pub async fn clear(&self, session: &str) -> Result<(), Refusal> {
        self.ask(|r| Command::Clear(session.to_owned(), r)).await
    }

    /// Sets a manual duty (0..1) while armed by `session` and no program runs.
    pub async fn set_duty(&self, session: &str, duty: f64) -> Result<(), Refusal> {
        self.ask(|r| Command::SetDuty(session.to_owned(), duty, r))
            .await
    }

    /// Replaces the stand and its limits (the virtual rig's bench swapped for another
    /// preset), for `session`, with the motor at rest and no program running. The arm state
    /// is kept: the new stand starts at rest and is driven only by this session's commands.
    pub async fn mount(
        &self,
        session: &str,
        stand: Box<dyn Stand>,
        limits: Limits,
    ) -> Result<(), Refusal> {
        let s = session.to_owned();
        self.ask(|r| Command::Mount(s, stand, limits, r)).await
    }

    /// Starts `program` for job `job`; needs the rig armed by `session` and idle.
    pub async fn start(
        &self,
        session: &str,
        job: &str,
        program: Box<dyn Program>,
    ) -> Result<(), Refusal> {
        self.ask(|r| Command::Start(session.to_owned(), job.to_owned(), program, r))
            .await
    }

    /// Cancels the program of `job` if it is the one running; true if it was.
    pub async fn cancel(&self, job: &str) -> bool {
        let (reply, rx) = oneshot::channel();
        if self
            .tx
            .send(Command::Cancel(job.to_owned(), reply))
            .await
            .is_err()
        {
            return false;
        }
        rx.await.unwrap_or(false)
    }

    /// Tells the owner that every stream of `session` has gone: if it controls the rig,
    /// the motor stops and the rig disarms.
    pub async fn session_gone(&self, session: &str) {
        // If the owner is gone the motor is already stopped.
        let _ = self.tx.send(Command::SessionGone(session.to_owned())).await;
    }

    /// Commands zero, disarms and stops the owner task.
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
}

struct Running {
    job: String,
    program: Box<dyn Program>,
}

struct Owner {
    stand: Box<dyn Stand>,
    safety: LimitCheck,
    armed: bool,
    cutoff: Option<Cutoff>,
    controller: Option<String>,
    duty: f64,
    sample: Sample,
    link_ok: bool,
    program: Option<Running>,
    telemetry: broadcast::Sender<Telemetry>,
    status: watch::Sender<RigStatus>,
    seq: u64,
    last_published: Option<Instant>,
    link_failures: u32,
    started: Instant,
}

/// The owner's clock: cycles on a fixed grid of times, slept to within a few tens of µs.
/// tokio's timer rounds to whole milliseconds (up to 1 ms of jitter on a 4 ms cycle, which
/// also makes the samples of a sweep unequally spaced), so the last stretch is a thread
/// sleep: the owner has its thread to itself.
#[derive(Debug)]
struct Ticker {
    period: Duration,
    next: Instant,
}

/// How late (in periods) a tick may be and still be caught up.
const CATCH_UP_PERIODS: u32 = 2;
/// Below this, the owner sleeps its thread rather than tokio's timer.
const FINE_SLEEP: Duration = Duration::from_micros(1500);

impl Ticker {
    /// A grid of `period` whose first tick is now.
    fn new(period: Duration) -> Self {
        Self {
            period,
            next: Instant::now(),
        }
    }

    /// Waits for the next tick. Cancel-safe (the grid advances only when a tick fires). A
    /// tick late by less than [`CATCH_UP_PERIODS`] periods fires at once and keeps the grid
    /// (the loop catches up, so that its mean rate holds); a later one drops the missed
    /// ticks instead of bursting through them.
    async fn tick(&mut self) {
        if let Some(coarse) = self.next.checked_sub(FINE_SLEEP)
            && coarse > Instant::now()
        {
            tokio::time::sleep_until(coarse.into()).await;
        }
        let now = Instant::now();
        if self.next > now {
            std::thread::sleep(self.next - now);
        }
        let now = Instant::now();
        self.next += self.period;
        if self.next + self.period * (CATCH_UP_PERIODS - 1) <= now {
            let behind = now - self.next;
            let period_ns = self.period.as_nanos().max(1);
            let skipped = behind.as_nanos() / period_ns + 1;
            self.next += self.period * u32::try_from(skipped).unwrap_or(u32::MAX);
        }
    }
}

impl Owner {
    async fn run(mut self, mut rx: mpsc::Receiver<Command>) {
        let mut period = self.period();
        let mut tick = Ticker::new(period);
        loop {
            tokio::select! {
                biased;
                cmd = rx.recv() => match cmd {
                    Some(Command::Shutdown(reply)) => {
                        self.stop_program(ProgramEnd::Stopped("the server is stopping".into())).await;
                        self.disarm().await;
                        self.publish_status();
                        let _ = reply.send(());
                        break;
                    }
                    Some(cmd) => self.handle(cmd).await,
                    None => {
                        self.stop_program(ProgramEnd::Stopped("the rig service stopped".into())).await;
                        self.zero().await;
                        break;
                    }
                },
                _ = tick.tick() => self.cycle().await,
            }
            if self.period() != period {
                period = self.period();
                tick = Ticker::new(period);
            }
        }
    }

    fn period(&self) -> Duration {
        self.program
            .as_ref()
            .map_or(TELEMETRY_PERIOD, |p| p.program.period())
    }

    fn control(&self, session: &str) -> Result<(), Refusal> {
        match &self.controller {
            Some(c) if c != session => Err(Refusal::Busy),
            _ => Ok(()),
        }
    }

    fn armed_by(&self, session: &str) -> Result<(), Refusal> {
        self.control(session)?;
        if let Some(c) = &self.cutoff {
            return Err(Refusal::CutOff(c.reason.clone()));
        }
        if !self.armed {
            return Err(Refusal::NotArmed);
        }
        Ok(())
    }

    async fn handle(&mut self, cmd: Command) {
        match cmd {
            Command::Arm(session, reply) => {
                let r = self.control(&session).and_then(|()| match &self.cutoff {
                    Some(c) => Err(Refusal::CutOff(c.reason.clone())),
                    None if !self.link_ok => {
                        Err(Refusal::Link("the stand does not answer yet".into()))
                    }
                    None => Ok(()),
                });
                if r.is_ok() {
                    self.armed = true;
                    self.controller = Some(session);
                }
                self.publish_status(); // before the answer: the caller then sees its effect
                let _ = reply.send(r);
            }
            Command::Disarm(session, reply) => {
                let r = self.control(&session);
                if r.is_ok() {
                    self.stop_program(ProgramEnd::Stopped("the rig was disarmed".into()))
                        .await;
                    self.disarm().await;
                }
                self.publish_status(); // before the answer: the caller then sees its effect
                let _ = reply.send(r);
            }
            Command::Estop(reply) => {
                self.latch(Cutoff::event("estop")).await;
                self.publish_status(); // before the answer: the caller then sees its effect
                let _ = reply.send(());
            }
            Command::Tare(session, reply) => {
                let mut r = self.control(&session);
                if r.is_ok() && (self.duty > 0.0 || self.program.is_some()) {
                    r = Err(Refusal::MotorRunning);
                }
                if r.is_ok() {
                    r = self
                        .stand
                        .tare()
                        .await
                        .map_err(|e| Refusal::Link(e.to_string()));
                }
                self.publish_status(); // before the answer: the caller then sees its effect
                let _ = reply.send(r);
            }
            Command::Clear(session, reply) => {
                let mut r = self.control(&session);
                if r.is_ok() && !self.link_ok {
                    r = Err(Refusal::Link(
                        "the stand does not answer; fix the link before clearing".into(),
                    ));
                }
                if r.is_ok() {
                    self.cutoff = None;
                    self.disarm().await;
                }
                self.publish_status(); // before the answer: the caller then sees its effect
                let _ = reply.send(r);
            }
            Command::SetDuty(session, duty, reply) => {
                let mut r = self.armed_by(&session);
                if let (Ok(()), Some(p)) = (&r, &self.program) {
                    r = Err(Refusal::ProgramRunning(p.job.clone()));
                }
                if r.is_ok() {
                    self.duty = duty.clamp(0.0, 1.0);
                }
                self.publish_status(); // before the answer: the caller then sees its effect
                let _ = reply.send(r);
            }
            Command::Start(session, job, program, reply) => {
                let mut r = self.armed_by(&session);
                if let (Ok(()), Some(p)) = (&r, &self.program) {
                    r = Err(Refusal::ProgramRunning(p.job.clone()));
                }
                if r.is_ok() {
                    self.duty = 0.0;
                    self.program = Some(Running { job, program });
                }
                self.publish_status(); // before the answer: the caller then sees its effect
                let _ = reply.send(r);
            }
            Command::Mount(session, stand, limits, reply) => {
                let mut r = self.control(&session);
                if let (Ok(()), Some(p)) = (&r, &self.program) {
                    r = Err(Refusal::ProgramRunning(p.job.clone()));
                }
                if r.is_ok() && self.duty > 0.0 {
                    r = Err(Refusal::MotorRunning);
                }
                if r.is_ok() {
                    // Zero to the old stand first; dropping it stops it (a virtual rig's
                    // threads end).
                    self.zero().await;
                    self.stand = stand;
                    self.safety = LimitCheck::new(limits);
                    self.sample = Sample::default();
                    self.link_failures = 0;
                }
                self.publish_status(); // before the answer: the caller then sees its effect
                let _ = reply.send(r);
            }
            Command::Cancel(job, reply) => {
                let running = self.program.as_ref().is_some_and(|p| p.job == job);
                if running {
                    self.stop_program(ProgramEnd::Cancelled).await;
                }
                self.publish_status(); // before the answer: the caller then sees its effect
                let _ = reply.send(running);
            }
            Command::SessionGone(session) => {
                if self.controller.as_deref() == Some(session.as_str()) {
                    self.stop_program(ProgramEnd::Stopped(
                        "the controlling browser tab closed".into(),
                    ))
                    .await;
                    self.disarm().await;
                }
            }
            Command::Shutdown(reply) => {
                // Handled in `run`; kept exhaustive.
                self.publish_status(); // before the answer: the caller then sees its effect
                let _ = reply.send(());
            }
        }
        self.publish_status();
    }

    /// Commands zero now (not at the next tick).
    async fn zero(&mut self) {
        self.duty = 0.0;
        // A failure shows in the next cycle's sample; nothing more can be done here.
        let _ = self.send(0.0).await;
    }

    /// Commands `duty` to the stand; false if the link failed (or the stand panicked).
    async fn send(&mut self, duty: f64) -> bool {
        let r = AssertUnwindSafe(self.stand.command(duty))
            .catch_unwind()
            .await;
        // A broken link also fails the next sample, which counts and reports it.
        matches!(r, Ok(Ok(())))
    }

    async fn disarm(&mut self) {
        self.zero().await;
        self.armed = false;
        self.controller = None;
    }

    /// Stops the running program (zero first), telling it why.
    async fn stop_program(&mut self, end: ProgramEnd) {
        if let Some(mut p) = self.program.take() {
            self.zero().await;
            let _ = std::panic::catch_unwind(AssertUnwindSafe(|| p.program.end(end)));
        }
    }

    /// Zero, disarm, release control, end the program, latch the cutoff.
    async fn latch(&mut self, c: Cutoff) {
        self.zero().await;
        self.stop_program(ProgramEnd::CutOff(c.clone())).await;
        self.armed = false;
        self.controller = None;
        if self.cutoff.is_none() {
            self.cutoff = Some(c);
        }
        self.publish_status();
    }

    async fn cycle(&mut self) {
        // A reply still on the wire is waited for a quarter of a cycle at most.
        let wait_until = Instant::now() + self.period() / 4;
        let r = AssertUnwindSafe(self.stand.sample(wait_until))
            .catch_unwind()
            .await;
        let now = Instant::now();
        match r {
            Ok(Ok(s)) => {
                self.sample = s;
                self.link_ok = true;
                self.link_failures = 0;
                let now_s = now.duration_since(self.started).as_secs_f64();
                let armed = self.armed && self.cutoff.is_none();
                if let Some(c) = self.safety.check(now_s, &s, armed) {
                    self.latch(c).await;
                } else if let Some(p) = self.program.as_mut() {
                    let step =
                        std::panic::catch_unwind(AssertUnwindSafe(|| p.program.step(now, &s)));
                    match step {
                        Ok(Some(d)) if self.armed => self.duty = d.clamp(0.0, 1.0),
                        Ok(Some(_)) => {}
                        Ok(None) => self.stop_program(ProgramEnd::Completed).await,
                        Err(_) => self.latch(Cutoff::event("panic")).await,
                    }
                }
            }
            Ok(Err(e)) => {
                self.link_ok = false;
                self.link_failures += 1;
                // One lost reply (a dropped frame, a scheduling hiccup) is retried on the next
                // cycle; the second in a row is a lost link.
                if self.link_failures == MAX_LINK_FAILURES {
                    self.latch(Cutoff::event("link_lost")).await;
                }
                if self.link_failures <= MAX_LINK_FAILURES {
                    log(&e.to_string());
                }
            }
            Err(_) => {
                self.link_ok = false;
                self.latch(Cutoff::event("panic")).await;
            }
        }
        // The duty just chosen goes out now, with the request for the next sample (zero
        // once anything has cut off; `latch` has already sent its own zero).
        let duty = if self.armed && self.cutoff.is_none() {
            self.duty
        } else {
            0.0
        };
        if !self.send(duty).await {
            self.link_ok = false;
        }
        // 50 Hz by the clock, whatever the cycle rate (a late cycle publishes at once).
        let due = self
            .last_published
            .is_none_or(|t| now.duration_since(t) + self.period() / 2 >= TELEMETRY_PERIOD);
        if due {
            self.last_published = Some(now);
            self.publish_telemetry(now);
        }
        self.publish_status();
    }

    fn publish_telemetry(&mut self, now: Instant) {
        let s = &self.sample;
        let t = Telemetry {
            seq: self.seq,
            t_s: now.duration_since(self.started).as_secs_f64(),
            thrust_n: s.thrust_n,
            torque_nm: s.torque_nm,
            speed_rpm: s.speed_rpm,
            current_a: s.current_a,
            input_current_a: s.input_current_a,
            voltage_v: s.voltage_v,
            temperature_c: s.temperature_c,
            duty: if self.armed { self.duty } else { 0.0 },
            armed: self.armed,
            cutoff: self.cutoff.as_ref().map(|c| c.reason.clone()),
        };
        self.seq += 1;
        // No subscribers is fine.
        let _ = self.telemetry.send(t);
    }

    fn publish_status(&self) {
        let st = RigStatus {
            armed: self.armed,
            cutoff: self.cutoff.clone(),
            controller: self.controller.clone(),
            duty: if self.armed { self.duty } else { 0.0 },
            sample: self.sample,
            job: self.program.as_ref().map(|p| p.job.clone()),
            link_ok: self.link_ok,
            label: self.stand.label(),
        };
        self.status.send_if_modified(|old| {
            if *old == st {
                false
            } else {
                *old = st;
                true
            }
        });
    }
}

/// The server has no logging framework; link failures go to stderr.
fn log(msg: &str) {
    eprintln!("thrustlab: rig: {msg}");
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::{Arc, Mutex};

    use super::*;

    /// A stand that records every duty and answers with a settable sample, or fails.
    #[derive(Clone, Default)]
    struct Fake {
        duties: Arc<Mutex<Vec<f64>>>,
        sample: Arc<Mutex<Sample>>,
        broken: Arc<AtomicBool>,
    }

    impl Stand for Fake {
        fn sample(&mut self, _: Instant) -> BoxFuture<'_, Result<Sample, RigError>> {
            let r = if self.broken.load(Ordering::SeqCst) {
                Err(RigError::Link("cable pulled".into()))
            } else {
                Ok(*self.sample.lock().expect("lock"))
            };
            Box::pin(async move { r })
        }
        fn command(&mut self, duty: f64) -> BoxFuture<'_, Result<(), RigError>> {
            // The duty is recorded even on a broken link: what matters is what was sent.
            self.duties.lock().expect("lock").push(duty);
            let r = if self.broken.load(Ordering::SeqCst) {
                Err(RigError::Link("cable pulled".into()))
            } else {
                Ok(())
            };
            Box::pin(async move { r })
        }
        fn tare(&mut self) -> BoxFuture<'_, Result<(), RigError>> {
            Box::pin(async { Ok(()) })
        }
        fn label(&self) -> String {
            "fake".into()
        }
    }

    impl Fake {
        fn last_duty(&self) -> f64 {
            self.duties
                .lock()
                .expect("lock")
                .last()
                .copied()
                .unwrap_or(-1.0)
        }
    }

    /// Drives a constant duty forever, or panics on its third step.
    struct Hold {
        duty: f64,
        panic_at: Option<u32>,
        steps: u32,
        ended: Arc<Mutex<Option<ProgramEnd>>>,
    }

    impl Program for Hold {
        fn period(&self) -> Duration {
            Duration::from_millis(2)
        }
        fn step(&mut self, _: Instant, _: &Sample) -> Option<f64> {
            self.steps += 1;
            if Some(self.steps) == self.panic_at {
                panic!("a bug in a program");
            }
            Some(self.duty)
        }
        fn end(&mut self, end: ProgramEnd) {
            *self.ended.lock().expect("lock") = Some(end);
        }
    }

    /// Waits up to 2 s for `cond` (the owner runs on its own thread).
    async fn eventually(what: &str, cond: impl Fn() -> bool) {
        let t0 = Instant::now();
        while !cond() {
            assert!(t0.elapsed() < Duration::from_secs(2), "never: {what}");
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    }

    fn healthy() -> Sample {
        Sample {
            voltage_v: 22.0,
            temperature_c: 25.0,
            ..Sample::default()
        }
    }

    async fn armed_with_program(
        panic_at: Option<u32>,
    ) -> (Fake, RigHandle, Arc<Mutex<Option<ProgramEnd>>>) {
        let fake = Fake::default();
        *fake.sample.lock().expect("lock") = healthy();
        let rig = RigHandle::spawn(Box::new(fake.clone()), limits::for_prop("15x8"));
        while !rig.status().link_ok {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        rig.arm("s1").await.expect("arm");
        let ended = Arc::new(Mutex::new(None));
        let p = Hold {
            duty: 0.5,
            panic_at,
            steps: 0,
            ended: ended.clone(),
        };
        rig.start("s1", "job1", Box::new(p)).await.expect("start");
        (fake, rig, ended)
    }

    #[tokio::test]
    async fn the_ticker_keeps_its_grid_catches_up_a_little_and_drops_a_long_stall() {
        let period = Duration::from_millis(5);
        let mut t = Ticker::new(period);
        let t0 = Instant::now();
        for _ in 0..11 {
            t.tick().await;
        }
        // Ticks at 0, 5, ..., 50 ms on the grid.
        let ten = t0.elapsed();
        assert!(ten >= Duration::from_millis(50), "{ten:?}");
        // 1.5 periods late: the due tick fires at once and the next keeps the grid.
        std::thread::sleep(Duration::from_micros(12_500));
        let a = Instant::now();
        t.tick().await;
        t.tick().await;
        assert!(
            a.elapsed() < Duration::from_micros(4_500),
            "{:?}",
            a.elapsed()
        );
        // Six periods late: one tick at once, then the next grid point, not a burst.
        std::thread::sleep(Duration::from_millis(30));
        t.tick().await;
        let b = Instant::now();
        t.tick().await;
        assert!(
            b.elapsed() >= Duration::from_micros(500),
            "{:?}",
            b.elapsed()
        );
    }

    #[tokio::test]
    async fn a_program_drives_at_its_rate_and_cancel_zeroes() {
        let (fake, rig, ended) = armed_with_program(None).await;
        tokio::time::sleep(Duration::from_millis(200)).await;
        assert_eq!(fake.last_duty(), 0.5);
        let n = fake.duties.lock().expect("lock").len();
        assert!(n > 50, "only {n} cycles in 200 ms at 2 ms");
        assert!(!rig.cancel("other-job").await);
        assert!(rig.cancel("job1").await);
        assert_eq!(fake.last_duty(), 0.0, "zero is sent at once");
        assert_eq!(*ended.lock().expect("lock"), Some(ProgramEnd::Cancelled));
        assert!(rig.status().armed);
    }

    #[tokio::test]
    async fn a_lost_link_latches_a_cutoff_and_ends_the_program() {
        let (fake, rig, ended) = armed_with_program(None).await;
        tokio::time::sleep(Duration::from_millis(20)).await;
        fake.broken.store(true, Ordering::SeqCst);
        eventually("cut off", || rig.status().cutoff.is_some()).await;
        let st = rig.status();
        assert_eq!(st.cutoff.map(|c| c.reason), Some("link_lost".into()));
        assert!(!st.armed && st.controller.is_none());
        assert!(matches!(
            *ended.lock().expect("lock"),
            Some(ProgramEnd::CutOff(_))
        ));
        assert_eq!(fake.last_duty(), 0.0);
        // Clearing needs the link back.
        assert!(matches!(rig.clear("s1").await, Err(Refusal::Link(_))));
        fake.broken.store(false, Ordering::SeqCst);
        eventually("link back", || rig.status().link_ok).await;
        rig.clear("s1").await.expect("clear");
        assert_eq!(rig.status().cutoff, None);
    }

    #[tokio::test]
    async fn a_panicking_program_is_caught_and_the_motor_zeroed() {
        let (fake, rig, ended) = armed_with_program(Some(3)).await;
        eventually("cut off", || rig.status().cutoff.is_some()).await;
        assert_eq!(rig.status().cutoff.map(|c| c.reason), Some("panic".into()));
        assert_eq!(fake.last_duty(), 0.0);
        assert!(matches!(
            *ended.lock().expect("lock"),
            Some(ProgramEnd::CutOff(_))
        ));
        // The owner survives the panic and still answers.
        assert_eq!(rig.arm("s1").await, Err(Refusal::CutOff("panic".into())));
    }

    #[tokio::test]
    async fn a_limit_trips_with_its_value_and_a_session_leaving_disarms() {
        let (fake, rig, _) = armed_with_program(None).await;
        fake.sample.lock().expect("lock").input_current_a = 150.0;
        eventually("cut off", || rig.status().cutoff.is_some()).await;
        let c = rig.status().cutoff.expect("cutoff");
        assert_eq!(
            (c.reason.as_str(), c.value, c.limit),
            ("input_current_a_limit", 150.0, 70.0)
        );
        assert_eq!(fake.last_duty(), 0.0);
        *fake.sample.lock().expect("lock") = healthy();
        rig.clear("anyone").await.expect("clear");
        rig.arm("s2").await.expect("arm");
        rig.set_duty("s2", 0.2).await.expect("duty");
        rig.session_gone("someone-else").await;
        tokio::time::sleep(Duration::from_millis(30)).await;
        assert!(rig.status().armed, "only the controller's leaving counts");
        rig.session_gone("s2").await;
        eventually("disarmed", || !rig.status().armed).await;
        assert_eq!(fake.last_duty(), 0.0);
    }

    #[tokio::test]
    async fn telemetry_is_50_hz_with_consecutive_numbers_while_a_fast_program_runs() {
        let (_fake, rig, _) = armed_with_program(None).await;
        let mut rx = rig.subscribe();
        let t0 = Instant::now();
        let mut seqs = Vec::new();
        while t0.elapsed() < Duration::from_millis(1000) {
            if let Ok(Ok(t)) = tokio::time::timeout(Duration::from_millis(100), rx.recv()).await {
                assert_eq!(t.duty, 0.5);
                seqs.push(t.seq);
            }
        }
        assert!(
            (45..=52).contains(&seqs.len()),
            "{} records in 1 s",
            seqs.len()
        );
        assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "{seqs:?}");
    }

    #[tokio::test]
    async fn shutdown_commands_zero() {
        let (fake, rig, ended) = armed_with_program(None).await;
        tokio::time::sleep(Duration::from_millis(20)).await;
        rig.shutdown().await;
        assert_eq!(fake.last_duty(), 0.0);
        assert!(matches!(
            *ended.lock().expect("lock"),
            Some(ProgramEnd::Stopped(_))
        ));
        assert_eq!(rig.arm("s1").await, Err(Refusal::Gone));
    }
}
