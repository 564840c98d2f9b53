//! The owner task: the cycle, the commands, and the one stop path (see the module docs of
//! [`super`]).

use std::panic::AssertUnwindSafe;
use std::time::Duration;

use futures::FutureExt;
use futures::future::BoxFuture;
use tokio::sync::{broadcast, mpsc, watch};

use super::clock::{Clock, Ticker};
use super::lease::Lease;
use super::{
    Command, Refusal, RigHandle, RigStatus, RuntimeConfig, TELEMETRY_CAPACITY, TELEMETRY_PERIOD,
    Telemetry,
};
use crate::command::{Duty, SlewLimit};
use crate::program::{Program, Step, effective_slew};
use crate::runfile::Outcome;
use crate::safety::{CutoffReason, Limits, SafetyMonitor};
use crate::stand::{Sample, Stand};

/// Failed exchanges in a row that make a lost link (one lost reply is retried).
const MAX_LINK_FAILURES: u32 = 2;

/// Runs a call into the stand, catching a panic both while the call makes its future and
/// while the future runs; `None` if it panicked.
async fn guarded<'a, T>(make: impl FnOnce() -> BoxFuture<'a, T>) -> Option<T> {
    let fut = std::panic::catch_unwind(AssertUnwindSafe(make)).ok()?;
    AssertUnwindSafe(fut).catch_unwind().await.ok()
}

struct Running {
    job: String,
    program: Box<dyn Program>,
    slew: SlewLimit,
    started: bool,
}

pub(super) struct Owner<C: Clock> {
    clock: C,
    rx: mpsc::Receiver<Command>,
    stand: Box<dyn Stand>,
    monitor: SafetyMonitor,
    /// The bench's own limits: the loosest the monitor may be given.
    bench_limits: Limits,
    lease: Lease,
    /// The manual demand (no program running).
    manual: Duty,
    /// The demand commanded last.
    applied: Duty,
    last_cycle: Option<Duration>,
    /// Until when the demand is held at zero after arming (a hobby ESC's arming).
    hold_until: Duration,
    sample: Sample,
    link_ok: bool,
    link_failures: u32,
    program: Option<Running>,
    telemetry: broadcast::Sender<Telemetry>,
    status: watch::Sender<RigStatus>,
    seq: u64,
    last_published: Option<Duration>,
}

fn secs(d: Duration) -> f64 {
    d.as_secs_f64()
}

impl<C: Clock> Owner<C> {
    pub(super) fn new(stand: Box<dyn Stand>, cfg: RuntimeConfig, clock: C) -> (RigHandle, Self) {
        let (tx, rx) = mpsc::channel(256);
        let (telemetry, _) = broadcast::channel(TELEMETRY_CAPACITY);
        let monitor = SafetyMonitor::new(cfg.limits);
        let (status_tx, status) = watch::channel(RigStatus {
            armed: false,
            cutoff: None,
            controller: None,
            lease_remaining_s: None,
            duty: 0.0,
            sample: Sample::default(),
            job: None,
            link_ok: false,
            stand: stand.info(),
            limits: cfg.limits,
            bench_limits: cfg.limits,
        });
        let owner = Self {
            clock,
            rx,
            stand,
            monitor,
            bench_limits: cfg.limits,
            lease: Lease::new(cfg.lease),
            manual: Duty::ZERO,
            applied: Duty::ZERO,
            last_cycle: None,
            hold_until: Duration::ZERO,
            sample: Sample::default(),
            link_ok: false,
            link_failures: 0,
            program: None,
            telemetry: telemetry.clone(),
            status: status_tx,
            seq: 0,
            last_published: None,
        };
        let handle = RigHandle {
            tx,
            telemetry,
            status,
        };
        (handle, owner)
    }

    pub(super) async fn run(mut self) {
        let mut tick = Ticker::new(self.period(), self.clock.now());
        loop {
            let sleep = self.clock.sleep_until(tick.due());
            tokio::select! {
                biased;
                cmd = self.rx.recv() => match cmd {
                    Some(Command::Shutdown(reply)) => {
                        self.halt(Outcome::Stopped { why: "the rig runtime is stopping".into() }).await;
                        self.publish_status();
                        let _ = reply.send(());
                        break;
                    }
                    Some(cmd) => self.handle(cmd).await,
                    None => {
                        // Every handle is gone: nobody can drive the rig any more.
                        self.halt(Outcome::Stopped { why: "the rig runtime was dropped".into() }).await;
                        break;
                    }
                },
                () = sleep => {
                    tick.fired(self.clock.now());
                    self.cycle().await;
                }
            }
            if self.period() != tick.period() {
                tick = Ticker::new(self.period(), self.clock.now());
            }
        }
    }

    fn period(&self) -> Duration {
        self.program
            .as_ref()
            .map_or(TELEMETRY_PERIOD, |p| p.program.period())
    }

    fn control(&self, session: &str) -> Result<(), Refusal> {
        if self.lease.is_free_for(session) {
            Ok(())
        } else {
            Err(Refusal::Busy)
        }
    }

    fn armed_by(&self, session: &str) -> Result<(), Refusal> {
        self.control(session)?;
        if let Some(c) = self.monitor.cutoff() {
            return Err(Refusal::CutOff(c.to_string()));
        }
        if !self.monitor.is_armed() {
            return Err(Refusal::NotArmed);
        }
        Ok(())
    }

    fn idle(&self) -> Result<(), Refusal> {
        match &self.program {
            Some(p) => Err(Refusal::ProgramRunning(p.job.clone())),
            None => Ok(()),
        }
    }

    /// Refuses while the motor is driven or asked to be.
    fn at_rest(&self) -> Result<(), Refusal> {
        if self.applied.is_zero() && self.manual.is_zero() {
            Ok(())
        } else {
            Err(Refusal::MotorRunning)
        }
    }

    async fn handle(&mut self, cmd: Command) {
        let now = self.clock.now();
        let reply = |r: Reply, result: Result<(), Refusal>| {
            let _ = r.send(result);
        };
        type Reply = super::Reply;
        match cmd {
            Command::Renew(session) => {
                self.lease.renew(&session, now);
            }
            Command::Arm(session, r) => {
                let mut result =
                    self.control(&session)
                        .and_then(|()| match self.monitor.cutoff() {
                            Some(c) => Err(Refusal::CutOff(c.to_string())),
                            None if !self.link_ok => {
                                Err(Refusal::Link("the stand does not answer yet".into()))
                            }
                            None => Ok(()),
                        });
                if result.is_ok() && !self.monitor.is_armed() {
                    result = match guarded(|| self.stand.arm()).await {
                        Some(Ok(())) => Ok(()),
                        Some(Err(e)) => Err(Refusal::Link(e.to_string())),
                        None => Err(Refusal::Link("the stand failed while arming".into())),
                    };
                    if result.is_ok() {
                        self.hold_until = now + self.stand.arming_hold();
                    }
                }
                if result.is_ok() {
                    result = self
                        .monitor
                        .arm(secs(now))
                        .map_err(|e| Refusal::CutOff(e.to_string()));
                }
                if result.is_ok() {
                    self.lease.grant(&session, now);
                    self.manual = Duty::ZERO;
                }
                // The state goes out before the answer: the caller then sees its effect.
                self.publish_status();
                reply(r, result);
            }
            Command::Disarm(session, r) => {
                let result = self.control(&session);
                if result.is_ok() {
                    self.halt(Outcome::Stopped {
                        why: "the rig was disarmed".into(),
                    })
                    .await;
                }
                self.publish_status();
                reply(r, result);
            }
            Command::Estop(r) => {
                self.monitor.estop(secs(now));
                self.after_trip().await;
                self.publish_status();
                let _ = r.send(());
            }
            Command::Tare(session, r) => {
                let mut result = self
                    .control(&session)
                    .and_then(|()| self.idle())
                    .and_then(|()| self.at_rest());
                if result.is_ok() {
                    self.lease.renew(&session, now);
                    result = match guarded(|| self.stand.tare()).await {
                        Some(r) => r.map_err(|e| Refusal::Link(e.to_string())),
                        None => Err(Refusal::Link("the stand failed while taring".into())),
                    };
                }
                self.publish_status();
                reply(r, result);
            }
            Command::Clear(session, r) => {
                let mut result = self.control(&session);
                if result.is_ok() && !self.link_ok {
                    result = Err(Refusal::Link(
                        "the stand does not answer; fix the link before clearing".into(),
                    ));
                }
                if result.is_ok() {
                    // Clearing lands disarmed: never straight back to spinning.
                    self.monitor.clear();
                    self.lease.release();
                    self.manual = Duty::ZERO;
                }
                self.publish_status();
                reply(r, result);
            }
            Command::SetDuty(session, duty, r) => {
                let result = self.armed_by(&session).and_then(|()| self.idle());
                if result.is_ok() {
                    self.lease.renew(&session, now);
                    self.manual = duty;
                }
                self.publish_status();
                reply(r, result);
            }
            Command::Start(session, job, program, r) => {
                let result = self.armed_by(&session).and_then(|()| self.idle());
                if result.is_ok() {
                    self.lease.renew(&session, now);
                    self.manual = Duty::ZERO;
                    let slew = effective_slew(program.as_ref(), self.monitor.limits());
                    self.program = Some(Running {
                        job,
                        program,
                        slew,
                        started: false,
                    });
                }
                self.publish_status();
                reply(r, result);
            }
            Command::Mount(session, stand, limits, r) => {
                let result = self
                    .control(&session)
                    .and_then(|()| self.idle())
                    .and_then(|()| self.at_rest());
                if result.is_ok() {
                    self.lease.renew(&session, now);
                    // The old stand stops before it goes.
                    let _ = guarded(|| self.stand.stop()).await;
                    self.stand = stand;
                    self.monitor.set_limits(limits);
                    self.bench_limits = limits;
                    self.sample = Sample::default();
                    self.link_ok = false;
                    self.link_failures = 0;
                    if self.monitor.is_armed() {
                        // The new stand is armed as the old one was.
                        if let Some(Ok(())) = guarded(|| self.stand.arm()).await {
                            self.hold_until = now + self.stand.arming_hold();
                        } else {
                            self.monitor.disarm();
                            self.lease.release();
                        }
                    }
                }
                self.publish_status();
                reply(r, result);
            }
            Command::SetLimits(session, limits, r) => {
                let result = self
                    .control(&session)
                    .and_then(|()| self.idle())
                    .and_then(|()| self.at_rest())
                    .map_err(super::SetLimitsError::from)
                    .and_then(|()| Ok(limits.within(&self.bench_limits)?));
                if result.is_ok() {
                    self.lease.renew(&session, now);
                    self.monitor.set_limits(limits);
                }
                self.publish_status();
                let _ = r.send(result);
            }
            Command::Cancel(job, why, r) => {
                let running = self.program.as_ref().is_some_and(|p| p.job == job);
                if running {
                    self.finish_program(Outcome::Cancelled { why }).await;
                }
                self.publish_status();
                let _ = r.send(running);
            }
            Command::Shutdown(r) => {
                // Handled by `run`.
                let _ = r.send(());
            }
        }
    }

    /// Ends the running program (the motor at zero at once, the rig stays armed).
    async fn finish_program(&mut self, outcome: Outcome) {
        self.applied = Duty::ZERO;
        self.manual = Duty::ZERO;
        if let Some(mut p) = self.program.take() {
            self.send(Duty::ZERO).await;
            // Whoever waits for the program's end sees the state it left.
            self.publish_status();
            let now = self.clock.now();
            let _ = std::panic::catch_unwind(AssertUnwindSafe(|| p.program.end(now, &outcome)));
        }
    }

    /// The one stop path: [`Stand::stop`] first, then the monitor disarmed (a cutoff stays
    /// latched), control released, and the program ended with `outcome`.
    async fn halt(&mut self, outcome: Outcome) {
        self.applied = Duty::ZERO;
        self.manual = Duty::ZERO;
        self.monitor.set_demand(Duty::ZERO);
        self.monitor.disarm();
        match guarded(|| self.stand.stop()).await {
            Some(errors) => {
                for e in errors {
                    log(&format!("while stopping the motor: {e}"));
                }
            }
            None => log("the stand panicked while stopping the motor"),
        }
        self.lease.release();
        let program = self.program.take();
        self.publish_status();
        if let Some(mut p) = program {
            let now = self.clock.now();
            let _ = std::panic::catch_unwind(AssertUnwindSafe(|| p.program.end(now, &outcome)));
        }
    }

    /// Stops everything after the monitor tripped.
    async fn after_trip(&mut self) {
        if let Some(c) = self.monitor.cutoff() {
            self.halt(Outcome::cut_off(c)).await;
        }
    }

    /// Commands `duty` to the stand; a failure (or a panic) shows as a failed sample on the
    /// next cycle.
    async fn send(&mut self, duty: Duty) {
        if !matches!(guarded(|| self.stand.command(duty)).await, Some(Ok(()))) {
            self.link_ok = false;
        }
    }

    async fn cycle(&mut self) {
        let now = self.clock.now();
        let now_s = secs(now);
        let period = self.period();
        let dt = self
            .last_cycle
            .map_or(period, |t| now.saturating_sub(t))
            .min(2 * period);
        self.last_cycle = Some(now);
        let was_cut = self.monitor.cutoff().is_some();

        // 1. The reading, checked.
        // A reply still on the wire is waited for a quarter of a cycle at most.
        match guarded(|| self.stand.sample(period / 4)).await {
            Some(Ok(s)) => {
                self.sample = s;
                self.link_ok = true;
                self.link_failures = 0;
                // Only a new reading is a sign of life of the link; a reused one is checked
                // all the same.
                if s.fresh {
                    self.monitor.observe(now_s, &s.telemetry());
                } else {
                    self.monitor.check(now_s, &s.telemetry());
                }
            }
            Some(Err(e)) => {
                self.link_ok = false;
                self.link_failures += 1;
                if self.link_failures <= MAX_LINK_FAILURES {
                    log(&e.to_string());
                }
                if self.link_failures >= MAX_LINK_FAILURES {
                    let silent = self.monitor.silent_for(now_s);
                    let limit = self.monitor.limits().link_timeout_s;
                    self.monitor
                        .trip(now_s, CutoffReason::LinkLost, silent, limit);
                }
            }
            None => {
                self.link_ok = false;
                self.monitor.trip(now_s, CutoffReason::Panic, 0.0, 0.0);
            }
        }
        self.monitor.poll(now_s);
        if self.monitor.is_armed()
            && let Some(silent) = self.lease.lapsed(now)
        {
            let timeout = self.lease.timeout().unwrap_or_default();
            self.monitor.trip(
                now_s,
                CutoffReason::LeaseLapsed,
                secs(silent),
                secs(timeout),
            );
        }

        // 2. The demand: the program's, or the manual one.
        let mut target = Duty::ZERO;
        let mut slew = self.monitor.limits().slew();
        if self.monitor.is_armed() && now >= self.hold_until {
            target = self.manual;
            if let Some(run) = self.program.as_mut() {
                slew = run.slew;
                let limits = *self.monitor.limits();
                let sample = self.sample;
                let applied = self.applied;
                let step = std::panic::catch_unwind(AssertUnwindSafe(|| {
                    if !run.started {
                        run.started = true;
                        run.program.start(now, &limits);
                    }
                    run.program.step(now, &sample, applied)
                }));
                match step {
                    Ok(Step::Drive(x)) => match Duty::new(x) {
                        Ok(d) => target = d,
                        Err(_) => {
                            self.monitor
                                .trip(now_s, CutoffReason::NonFiniteCommand, 0.0, 0.0);
                        }
                    },
                    Ok(Step::Done) => {
                        self.finish_program(Outcome::Completed).await;
                        target = Duty::ZERO;
                    }
                    Ok(Step::Abort(why)) => {
                        self.finish_program(Outcome::Stopped { why }).await;
                        target = Duty::ZERO;
                    }
                    Err(_) => self.monitor.trip(now_s, CutoffReason::Panic, 0.0, 0.0),
                }
            }
        }
        if !was_cut && self.monitor.cutoff().is_some() {
            self.after_trip().await;
        }

        // 3. Slewed (zero at once), gated by the monitor, sent with the next request.
        self.applied = if target.is_zero() || !self.monitor.is_armed() {
            Duty::ZERO
        } else {
            slew.step(self.applied, target, dt)
        };
        self.monitor.set_demand(self.applied);
        let out = self.monitor.output();
        self.send(out).await;

        // 50 Hz by the clock, whatever the cycle rate (a late cycle publishes at once).
        let due = self
            .last_published
            .is_none_or(|t| now.saturating_sub(t) + period / 2 >= TELEMETRY_PERIOD);
        if due {
            self.last_published = Some(now);
            self.publish_telemetry(now);
        }
        self.publish_status();
    }

    fn publish_telemetry(&mut self, now: Duration) {
        let s = &self.sample;
        let t = Telemetry {
            seq: self.seq,
            t_s: secs(now),
            thrust_n: s.thrust_n,
            torque_nm: s.torque_nm,
            speed_rpm: s.speed_rpm(),
            motor_current_a: s.motor_current_a,
            battery_current_a: s.battery_current_a,
            voltage_v: s.voltage_v,
            temperature_c: s.temperature_c,
            duty: self.monitor.output().get(),
            armed: self.monitor.is_armed(),
            cutoff: self.monitor.cutoff(),
        };
        self.seq += 1;
        // No subscribers is fine.
        let _ = self.telemetry.send(t);
    }

    fn publish_status(&self) {
        let now = self.clock.now();
        let st = RigStatus {
            armed: self.monitor.is_armed(),
            cutoff: self.monitor.cutoff(),
            controller: self.lease.holder().map(str::to_owned),
            // Rounded to 0.1 s so that the status does not change every cycle.
            lease_remaining_s: self
                .lease
                .remaining(now)
                .map(|d| (secs(d) * 10.0).round() / 10.0),
            duty: self.monitor.output().get(),
            sample: self.sample,
            job: self.program.as_ref().map(|p| p.job.clone()),
            link_ok: self.link_ok,
            stand: self.stand.info(),
            limits: *self.monitor.limits(),
            bench_limits: self.bench_limits,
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

/// The runtime has no logging framework; link failures go to stderr.
fn log(msg: &str) {
    eprintln!("thrustlab: rig: {msg}");
}
