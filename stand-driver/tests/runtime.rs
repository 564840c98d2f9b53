//! The rig runtime's specification, in virtual time: a fake stand (a first-order motor whose
//! reaction torque is `J dω/dt`) under a paused tokio clock, so that every bound here is
//! exact and independent of the machine's load.
#![allow(clippy::unwrap_used)]

use std::sync::{Arc, Mutex};
use std::time::Duration;

use futures::future::BoxFuture;
use stand_driver::command::{Duty, SlewLimit};
use stand_driver::program::{Program, Step};
use stand_driver::runfile::Outcome;
use stand_driver::runtime::{
    NETWORK_LEASE, Refusal, RigHandle, RuntimeConfig, SetLimitsError, TELEMETRY_PERIOD, TokioClock,
};
use stand_driver::safety::{CutoffReason, Limits};
use stand_driver::stand::{Sample, Stand, StandError, StandInfo};

const MS: Duration = Duration::from_millis(1);

/// What the fake stand saw and what it reads.
#[derive(Default)]
struct FakeState {
    /// Every command, in order.
    duties: Vec<f64>,
    /// Calls of `stop`.
    stops: usize,
    /// Calls of `arm`.
    arms: usize,
    /// Fails every exchange while set.
    broken: bool,
    /// Panics in `sample` while set.
    panic: bool,
    /// Battery current to read, A (to trip the current limit).
    battery_current_a: f64,
    /// The motor: speed ω follows `duty × ω_max` with time constant `tau`.
    omega: f64,
    /// When the motor was last advanced (tokio's clock: virtual in these tests).
    advanced: Option<tokio::time::Instant>,
    /// Reaction torque last read, N·m.
    torque_nm: f64,
}

#[derive(Clone, Default)]
struct Fake {
    state: Arc<Mutex<FakeState>>,
    hold: Duration,
}

/// The fake motor: full duty is 1000 rad/s, mechanical time constant 50 ms, J = 1e-3; a
/// zero duty releases it.
const OMEGA_MAX: f64 = 1000.0;
const TAU: f64 = 0.05;
const J: f64 = 1e-3;

impl Fake {
    fn with<T>(&self, f: impl FnOnce(&mut FakeState) -> T) -> T {
        // A panic test poisons the lock on purpose.
        f(&mut self.state.lock().unwrap_or_else(|e| e.into_inner()))
    }
    fn last_duty(&self) -> f64 {
        self.with(|s| s.duties.last().copied().unwrap_or(-1.0))
    }
}

impl Stand for Fake {
    fn sample(&mut self, _: Duration) -> BoxFuture<'_, Result<Sample, StandError>> {
        let panic = self.with(|s| s.panic);
        assert!(!panic, "a bug in the stand's code");
        let r = self.with(|s| {
            if s.broken {
                return Err(StandError::Link("cable pulled".into()));
            }
            Ok(Sample {
                thrust_n: Some(1e-4 * s.omega * s.omega),
                torque_nm: Some(s.torque_nm),
                esc_speed_rpm: Some(s.omega * 30.0 / std::f64::consts::PI),
                voltage_v: Some(22.0),
                battery_current_a: Some(s.battery_current_a),
                temperature_c: Some(25.0),
                fresh: true,
                ..Sample::default()
            })
        });
        Box::pin(async move { r })
    }

    fn command(&mut self, duty: Duty) -> BoxFuture<'_, Result<(), StandError>> {
        // The duty is recorded even on a broken link: what matters is what was sent. The
        // motor advances exactly (first order) over the time since the last command.
        let r = self.with(|s| {
            s.duties.push(duty.get());
            let now = tokio::time::Instant::now();
            let dt = s.advanced.map_or(0.0, |t| (now - t).as_secs_f64());
            s.advanced = Some(now);
            if dt > 0.0 && duty.is_zero() {
                // Zero releases the motor (as a VESC does below its minimum duty): it
                // coasts on the propeller's drag and the stator feels no torque.
                s.omega *= (-dt / 1.0).exp();
                s.torque_nm = 0.0;
            } else if dt > 0.0 {
                let target = duty.get() * OMEGA_MAX;
                let step = (target - s.omega) * (1.0 - (-dt / TAU).exp());
                s.omega += step;
                s.torque_nm = J * step / dt;
            }
            if s.broken {
                Err(StandError::Link("cable pulled".into()))
            } else {
                Ok(())
            }
        });
        Box::pin(async move { r })
    }

    fn stop(&mut self) -> BoxFuture<'_, Vec<StandError>> {
        self.with(|s| {
            s.stops += 1;
            s.duties.push(0.0);
        });
        Box::pin(async { Vec::new() })
    }

    fn arm(&mut self) -> BoxFuture<'_, Result<(), StandError>> {
        self.with(|s| s.arms += 1);
        Box::pin(async { Ok(()) })
    }

    fn arming_hold(&self) -> Duration {
        self.hold
    }

    fn tare(&mut self) -> BoxFuture<'_, Result<(), StandError>> {
        Box::pin(async { Ok(()) })
    }

    fn info(&self) -> StandInfo {
        StandInfo {
            label: "fake".into(),
            esc_kind: "vesc",
            ..StandInfo::default()
        }
    }
}

/// A program that drives `demand` (any number, NaN included) for `steps` cycles, or panics
/// on step `panic_at`, and reports how it ended.
struct Hold {
    demand: f64,
    steps: u32,
    panic_at: Option<u32>,
    slew: SlewLimit,
    n: u32,
    ended: Arc<Mutex<Option<Outcome>>>,
}

impl Hold {
    fn new(demand: f64) -> (Self, Arc<Mutex<Option<Outcome>>>) {
        let ended = Arc::new(Mutex::new(None));
        (
            Self {
                demand,
                steps: u32::MAX,
                panic_at: None,
                slew: SlewLimit::PerSecond(f64::MAX),
                n: 0,
                ended: ended.clone(),
            },
            ended,
        )
    }
}

impl Program for Hold {
    fn period(&self) -> Duration {
        4 * MS
    }
    fn slew(&self) -> SlewLimit {
        self.slew
    }
    fn start(&mut self, _: Duration, _: &Limits) {}
    fn step(&mut self, _: Duration, _: &Sample, _: Duty) -> Step {
        self.n += 1;
        if Some(self.n) == self.panic_at {
            panic!("a bug in a program");
        }
        if self.n > self.steps {
            Step::Done
        } else {
            Step::Drive(self.demand)
        }
    }
    fn end(&mut self, _: Duration, outcome: &Outcome) {
        *self.ended.lock().unwrap() = Some(outcome.clone());
    }
}

fn limits() -> Limits {
    Limits {
        max_torque_nm: 2.0,
        max_current_a: 70.0,
        min_voltage_v: 18.0,
        ..Limits::default()
    }
}

/// A runtime on the fake stand, on tokio's (paused) clock, its link up.
async fn runtime(fake: &Fake, lease: Option<Duration>) -> RigHandle {
    let cfg = RuntimeConfig {
        limits: limits(),
        lease,
    };
    let rig = RigHandle::spawn_with_clock(Box::new(fake.clone()), cfg, TokioClock::new());
    assert!(rig.wait_link(Duration::from_secs(1)).await);
    rig
}

fn ended(e: &Arc<Mutex<Option<Outcome>>>) -> Option<Outcome> {
    e.lock().unwrap().clone()
}

#[tokio::test(start_paused = true)]
async fn nothing_spins_before_an_explicit_arm() {
    let fake = Fake::default();
    let rig = runtime(&fake, None).await;
    assert_eq!(
        rig.set_duty("a", Duty::new(0.5).unwrap()).await,
        Err(Refusal::NotArmed)
    );
    let (p, _) = Hold::new(0.5);
    assert_eq!(
        rig.start("a", "j", Box::new(p)).await,
        Err(Refusal::NotArmed)
    );
    tokio::time::sleep(Duration::from_secs(1)).await;
    assert!(fake.with(|s| s.duties.iter().all(|d| *d == 0.0)));
}

#[tokio::test(start_paused = true)]
async fn manual_duty_goes_through_the_benchs_slew_limit_and_to_zero_at_once() {
    let fake = Fake::default();
    let rig = runtime(&fake, None).await;
    rig.arm("a").await.unwrap();
    rig.set_duty("a", Duty::new(0.4).unwrap()).await.unwrap();
    tokio::time::sleep(Duration::from_secs(2)).await;
    let duties = fake.with(|s| s.duties.clone());
    // 20 ms idle cycles at 0.5/s: at most 0.01 per cycle, reaching 0.4 after 0.8 s.
    let steepest = duties.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    assert!(
        steepest <= 0.5 * 0.020 + 1e-9,
        "a rise of {steepest} in one cycle"
    );
    assert!((fake.last_duty() - 0.4).abs() < 1e-9);
    // The reaction torque of the ramp stays far under the limit (a step would not).
    let peak = fake.with(|s| s.torque_nm);
    assert!(peak.abs() < limits().max_torque_nm);
    assert_eq!(rig.status().cutoff, None);
    rig.set_duty("a", Duty::ZERO).await.unwrap();
    tokio::time::sleep(TELEMETRY_PERIOD * 2).await;
    assert_eq!(fake.last_duty(), 0.0, "zero is not slewed");
}

#[tokio::test(start_paused = true)]
async fn an_unslewed_step_trips_the_torque_limit_a_slewed_one_does_not() {
    // The fake motor's reaction torque for a step of 0.8: J × 800 rad/s / 50 ms = 16 N·m.
    let fake = Fake::default();
    let rig = runtime(&fake, None).await;
    rig.arm("a").await.unwrap();
    let (mut p, ended_unslewed) = Hold::new(0.8);
    p.slew = SlewLimit::Unslewed;
    p.steps = 200;
    rig.start("a", "j1", Box::new(p)).await.unwrap();
    tokio::time::sleep(Duration::from_secs(1)).await;
    let c = rig.status().cutoff.expect("the step tripped");
    assert_eq!(c.reason, CutoffReason::OverTorque);
    assert!(matches!(
        ended(&ended_unslewed),
        Some(Outcome::CutOff { .. })
    ));
    assert_eq!(fake.last_duty(), 0.0);
    assert!(fake.with(|s| s.stops) >= 1, "the one stop path ran");

    let fake = Fake::default();
    let rig = runtime(&fake, None).await;
    rig.arm("a").await.unwrap();
    let (mut p, ended_slewed) = Hold::new(0.8);
    p.steps = 600;
    rig.start("a", "j2", Box::new(p)).await.unwrap();
    tokio::time::sleep(Duration::from_secs(3)).await;
    assert_eq!(rig.status().cutoff, None);
    assert_eq!(ended(&ended_slewed), Some(Outcome::Completed));
}

#[tokio::test(start_paused = true)]
async fn a_non_finite_command_is_a_cutoff_never_a_command() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let fake = Fake::default();
        let rig = runtime(&fake, None).await;
        rig.arm("a").await.unwrap();
        let (p, end) = Hold::new(bad);
        rig.start("a", "j", Box::new(p)).await.unwrap();
        tokio::time::sleep(Duration::from_millis(100)).await;
        let c = rig.status().cutoff.expect("cut off");
        assert_eq!(c.reason, CutoffReason::NonFiniteCommand);
        assert!(!rig.status().armed);
        assert!(matches!(ended(&end), Some(Outcome::CutOff { .. })));
        assert!(
            fake.with(|s| s.duties.iter().all(|d| d.is_finite() && *d == 0.0)),
            "{bad}: only zeros went out"
        );
    }
}

#[tokio::test(start_paused = true)]
async fn a_program_runs_at_its_rate_and_cancel_zeroes_at_once() {
    let fake = Fake::default();
    let rig = runtime(&fake, None).await;
    rig.arm("a").await.unwrap();
    let (p, end) = Hold::new(0.5);
    rig.start("a", "job1", Box::new(p)).await.unwrap();
    let before = fake.with(|s| s.duties.len());
    tokio::time::sleep(Duration::from_secs(2)).await;
    let cycles = fake.with(|s| s.duties.len()) - before;
    assert!(
        (495..=505).contains(&cycles),
        "{cycles} cycles in 2 s at 4 ms"
    );
    assert!((fake.last_duty() - 0.5).abs() < 1e-9);
    assert!(!rig.cancel("other-job", "x").await);
    assert!(rig.cancel("job1", "by the test").await);
    assert_eq!(fake.last_duty(), 0.0, "zero is sent at once");
    assert_eq!(
        ended(&end),
        Some(Outcome::Cancelled {
            why: "by the test".into()
        })
    );
    assert!(rig.status().armed, "a cancelled job leaves the rig armed");
}

#[tokio::test(start_paused = true)]
async fn a_lost_link_latches_and_clearing_needs_it_back() {
    let fake = Fake::default();
    let rig = runtime(&fake, None).await;
    rig.arm("a").await.unwrap();
    let (p, end) = Hold::new(0.3);
    rig.start("a", "j", Box::new(p)).await.unwrap();
    tokio::time::sleep(Duration::from_millis(100)).await;
    fake.with(|s| s.broken = true);
    tokio::time::sleep(Duration::from_millis(20)).await;
    let st = rig.status();
    let c = st.cutoff.expect("cut off");
    assert_eq!(c.reason, CutoffReason::LinkLost);
    assert!(!st.armed && st.controller.is_none());
    assert!(matches!(ended(&end), Some(Outcome::CutOff { .. })));
    assert_eq!(fake.last_duty(), 0.0);
    assert!(matches!(rig.clear("a").await, Err(Refusal::Link(_))));
    fake.with(|s| s.broken = false);
    tokio::time::sleep(Duration::from_millis(50)).await;
    rig.clear("a").await.unwrap();
    assert_eq!(rig.status().cutoff, None);
    assert!(!rig.status().armed, "clearing lands disarmed");
}

#[tokio::test(start_paused = true)]
async fn panics_in_a_program_or_the_stand_are_caught_and_stop_the_motor() {
    let fake = Fake::default();
    let rig = runtime(&fake, None).await;
    rig.arm("a").await.unwrap();
    let (mut p, end) = Hold::new(0.5);
    p.panic_at = Some(3);
    rig.start("a", "j", Box::new(p)).await.unwrap();
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert_eq!(
        rig.status().cutoff.map(|c| c.reason),
        Some(CutoffReason::Panic)
    );
    assert!(matches!(ended(&end), Some(Outcome::CutOff { .. })));
    assert_eq!(fake.last_duty(), 0.0);
    // The runtime survives and still answers.
    assert!(matches!(rig.arm("a").await, Err(Refusal::CutOff(_))));

    let fake = Fake::default();
    let rig = runtime(&fake, None).await;
    rig.arm("a").await.unwrap();
    rig.set_duty("a", Duty::new(0.2).unwrap()).await.unwrap();
    fake.with(|s| s.panic = true);
    tokio::time::sleep(Duration::from_millis(100)).await;
    assert_eq!(
        rig.status().cutoff.map(|c| c.reason),
        Some(CutoffReason::Panic)
    );
    assert_eq!(fake.last_duty(), 0.0);
}

#[tokio::test(start_paused = true)]
async fn a_limit_trips_with_its_value_and_words() {
    let fake = Fake::default();
    let rig = runtime(&fake, None).await;
    rig.arm("a").await.unwrap();
    fake.with(|s| s.battery_current_a = 150.0);
    tokio::time::sleep(Duration::from_millis(50)).await;
    let c = rig.status().cutoff.expect("cut off");
    assert_eq!(
        (c.reason, c.value, c.limit),
        (CutoffReason::OverCurrent, 150.0, 70.0)
    );
    assert_eq!(
        c.to_string(),
        "Battery current 150.00 A exceeded the 70.00 A limit of this bench"
    );
    assert_eq!(fake.last_duty(), 0.0);
}

#[tokio::test(start_paused = true)]
async fn a_silent_controller_loses_the_rig_within_its_lease() {
    let fake = Fake::default();
    let rig = runtime(&fake, Some(NETWORK_LEASE)).await;
    rig.arm("a").await.unwrap();
    rig.set_duty("a", Duty::new(0.3).unwrap()).await.unwrap();
    let (p, end) = Hold::new(0.3);
    rig.disarm("a").await.unwrap();
    rig.arm("a").await.unwrap();
    rig.start("a", "j", Box::new(p)).await.unwrap();
    // Silence from here on: no request of the controlling session.
    let t0 = tokio::time::Instant::now();
    let mut w = rig.watch();
    w.wait_for(|s| s.cutoff.is_some()).await.unwrap();
    let after = t0.elapsed();
    let st = rig.status();
    let c = st.cutoff.unwrap();
    assert_eq!(c.reason, CutoffReason::LeaseLapsed);
    assert!(
        after > NETWORK_LEASE && after <= NETWORK_LEASE + 5 * MS,
        "{after:?}"
    );
    assert!((c.value - 2.0).abs() < 0.01 && c.limit == 2.0, "{c:?}");
    assert!(!st.armed && st.controller.is_none());
    assert!(matches!(ended(&end), Some(Outcome::CutOff { .. })));
    assert_eq!(fake.last_duty(), 0.0);
}

#[tokio::test(start_paused = true)]
async fn renewals_keep_the_lease_a_background_tabs_1_hz_included() {
    let fake = Fake::default();
    let rig = runtime(&fake, Some(NETWORK_LEASE)).await;
    rig.arm("a").await.unwrap();
    rig.set_duty("a", Duty::new(0.3).unwrap()).await.unwrap();
    // A background tab's timers fire about once a second: enough for a 2 s lease.
    for _ in 0..30 {
        tokio::time::sleep(Duration::from_millis(1000)).await;
        rig.renew("a");
        // Another session's requests do not count.
        rig.renew("b");
    }
    let st = rig.status();
    assert!(st.armed && st.cutoff.is_none(), "{st:?}");
    assert!(st.lease_remaining_s.unwrap() > 0.9);
    // Renewals slower than the lease (a tab throttled to once a minute) lose it.
    tokio::time::sleep(Duration::from_millis(2100)).await;
    rig.renew("a");
    assert_eq!(
        rig.status().cutoff.map(|c| c.reason),
        Some(CutoffReason::LeaseLapsed)
    );
}

#[tokio::test(start_paused = true)]
async fn another_session_cannot_drive_and_only_the_controller_disarms() {
    let fake = Fake::default();
    let rig = runtime(&fake, Some(NETWORK_LEASE)).await;
    rig.arm("a").await.unwrap();
    assert_eq!(rig.arm("b").await, Err(Refusal::Busy));
    assert_eq!(
        rig.set_duty("b", Duty::new(0.9).unwrap()).await,
        Err(Refusal::Busy)
    );
    assert_eq!(rig.disarm("b").await, Err(Refusal::Busy));
    // Anyone may press the emergency stop.
    rig.estop().await.unwrap();
    assert_eq!(
        rig.status().cutoff.map(|c| c.reason),
        Some(CutoffReason::EmergencyStop)
    );
    assert!(rig.status().controller.is_none());
}

#[tokio::test(start_paused = true)]
async fn a_hobby_esc_gets_its_arming_hold_at_zero_before_the_program_starts() {
    let fake = Fake {
        hold: Duration::from_millis(2500),
        ..Fake::default()
    };
    let rig = runtime(&fake, None).await;
    rig.arm("a").await.unwrap();
    assert_eq!(fake.with(|s| s.arms), 1);
    let (p, _) = Hold::new(0.3);
    rig.start("a", "j", Box::new(p)).await.unwrap();
    tokio::time::sleep(Duration::from_millis(2400)).await;
    assert!(
        fake.with(|s| s.duties.iter().all(|d| *d == 0.0)),
        "held at zero"
    );
    tokio::time::sleep(Duration::from_millis(800)).await;
    assert!(fake.last_duty() > 0.0);
}

#[tokio::test(start_paused = true)]
async fn telemetry_is_50_hz_with_consecutive_numbers_while_a_fast_program_runs() {
    let fake = Fake::default();
    let rig = runtime(&fake, None).await;
    rig.arm("a").await.unwrap();
    let (p, _) = Hold::new(0.5);
    rig.start("a", "j", Box::new(p)).await.unwrap();
    let mut rx = rig.subscribe();
    let t0 = tokio::time::Instant::now();
    let mut seqs = Vec::new();
    while t0.elapsed() < Duration::from_secs(1) {
        if let Ok(t) = rx.recv().await {
            seqs.push(t.seq);
        }
    }
    assert!(
        (49..=51).contains(&seqs.len()),
        "{} records in 1 s",
        seqs.len()
    );
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "{seqs:?}");
}

#[tokio::test(start_paused = true)]
async fn shutdown_and_dropping_every_handle_stop_the_motor() {
    let fake = Fake::default();
    let rig = runtime(&fake, None).await;
    rig.arm("a").await.unwrap();
    let (p, end) = Hold::new(0.5);
    rig.start("a", "j", Box::new(p)).await.unwrap();
    tokio::time::sleep(Duration::from_millis(50)).await;
    rig.shutdown().await;
    assert_eq!(fake.last_duty(), 0.0);
    assert!(matches!(ended(&end), Some(Outcome::Stopped { .. })));
    assert_eq!(rig.arm("a").await, Err(Refusal::Gone));

    let fake = Fake::default();
    let rig = runtime(&fake, None).await;
    rig.arm("a").await.unwrap();
    rig.set_duty("a", Duty::new(0.2).unwrap()).await.unwrap();
    tokio::time::sleep(Duration::from_millis(500)).await;
    drop(rig);
    tokio::time::sleep(Duration::from_millis(50)).await;
    assert_eq!(fake.last_duty(), 0.0);
    assert_eq!(fake.with(|s| s.stops), 1);
}

#[tokio::test(start_paused = true)]
async fn limits_can_be_tightened_at_rest_by_the_controller_never_loosened() {
    let fake = Fake::default();
    let rig = runtime(&fake, Some(NETWORK_LEASE)).await;
    let bench = limits();
    assert_eq!(rig.status().bench_limits, bench);
    let tight = Limits {
        max_current_a: 30.0,
        ..bench
    };

    // Nobody controls the rig: anyone may tighten.
    rig.set_limits("b", tight).await.unwrap();
    assert_eq!(rig.status().limits, tight);
    assert_eq!(rig.status().bench_limits, bench, "the bench's own stay");

    // Loosening past the bench, a lower under-voltage cut, zero and NaN are refused with
    // the field named; the limits in force do not change.
    for (bad, field) in [
        (
            Limits {
                max_current_a: bench.max_current_a + 1.0,
                ..bench
            },
            "max_current_a",
        ),
        (
            Limits {
                min_voltage_v: bench.min_voltage_v - 1.0,
                ..bench
            },
            "min_voltage_v",
        ),
        (
            Limits {
                max_thrust_n: 0.0,
                ..bench
            },
            "max_thrust_n",
        ),
        (
            Limits {
                max_slew_per_s: f64::NAN,
                ..bench
            },
            "max_slew_per_s",
        ),
        (
            Limits {
                min_voltage_v: bench.max_voltage_v,
                ..bench
            },
            "min_voltage_v",
        ),
    ] {
        match rig.set_limits("b", bad).await {
            Err(SetLimitsError::Invalid(e)) => assert_eq!(e.field, field, "{e}"),
            other => panic!("{field}: {other:?}"),
        }
        assert_eq!(rig.status().limits, tight);
    }

    // The controller holds the rig: only it may change them, and only at rest.
    rig.arm("a").await.unwrap();
    assert_eq!(
        rig.set_limits("b", bench).await,
        Err(SetLimitsError::Refused(Refusal::Busy))
    );
    rig.set_duty("a", Duty::new(0.2).unwrap()).await.unwrap();
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(
        rig.set_limits("a", bench).await,
        Err(SetLimitsError::Refused(Refusal::MotorRunning))
    );
    rig.set_duty("a", Duty::ZERO).await.unwrap();
    tokio::time::sleep(TELEMETRY_PERIOD * 2).await;

    // The tightened limit is the one that trips: 40 A is under the bench's 70 A, over 30 A.
    fake.with(|s| s.battery_current_a = 40.0);
    tokio::time::sleep(Duration::from_millis(50)).await;
    let c = rig.status().cutoff.expect("the tightened limit tripped");
    assert_eq!(
        (c.reason, c.value, c.limit),
        (CutoffReason::OverCurrent, 40.0, 30.0)
    );
    assert_eq!(fake.last_duty(), 0.0);

    // Back to the bench's own (tighter or equal is all that is asked).
    rig.set_limits("a", bench).await.unwrap();
    assert_eq!(rig.status().limits, bench);
}
