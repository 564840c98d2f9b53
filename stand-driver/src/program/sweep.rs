//! The sweep as a program of the rig runtime: a [`SweepPlan`] through its [`Sequencer`]
//! (settle, measure, cooldown, the ramp back to zero), one raw row per fresh reading, one
//! summary per measured step, streamed to the run files as they are taken.

use std::sync::mpsc;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use tokio::sync::oneshot;

use super::{Program, Step};
use crate::command::{Duty, SlewLimit};
use crate::runfile::derived::ch;
use crate::runfile::{
    EscSpeed, Measured, N_CHANNELS, Outcome, RawRow, RunEvent, StepSummary, Welford,
};
use crate::safety::Limits;
use crate::stand::Sample;
use crate::sweep::plan::{CommandUnit, PlanError, SweepPlan};
use crate::sweep::sequencer::{Phase, SeqEvent, Sequencer};

/// Cycle period of a sweep: 250 Hz, what a 115200-baud VESC UART carries, so that the step
/// responses of an unslewed sweep resolve the mechanical time constant (tens of ms) and
/// identify J.
pub const PERIOD: Duration = Duration::from_millis(4);

/// One measured step, as the API and the step tables show it (a compact view of its
/// [`StepSummary`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct StepResult {
    /// Demand commanded, 0..1 (duty, or the normalised throttle of a `throttle_us` plan).
    pub duty: f64,
    /// Mean thrust, N.
    pub thrust_n: f64,
    /// Standard deviation of the thrust readings, N.
    pub thrust_std_n: f64,
    /// Mean shaft speed (measured electrically, else optically), r/min.
    pub speed_rpm: f64,
    /// Mean torque, N·m.
    pub torque_nm: f64,
    /// Mean motor current (the battery current without an ESC link), A.
    pub current_a: f64,
    /// Mean battery voltage, V.
    pub voltage_v: f64,
}

impl StepResult {
    /// The step of `s` (a plan in `unit`), `None` without thrust or speed.
    pub fn from_summary(s: &StepSummary, unit: CommandUnit) -> Option<Self> {
        let m = &s.mean;
        Some(Self {
            duty: unit.to_demand(s.command),
            thrust_n: m[ch::THRUST]?,
            thrust_std_n: s.std[ch::THRUST].unwrap_or(0.0),
            speed_rpm: m[ch::ELECTRICAL_SPEED].or(m[ch::OPTICAL_SPEED])?,
            torque_nm: m[ch::TORQUE].unwrap_or(0.0),
            current_a: m[ch::MOTOR_CURRENT].or(m[ch::CURRENT]).unwrap_or(0.0),
            voltage_v: m[ch::VOLTAGE].unwrap_or(0.0),
        })
    }
}

/// The CSV of a sweep's steps, units in the header.
pub fn steps_csv(steps: &[StepResult]) -> Vec<u8> {
    let mut s =
        String::from("duty,thrust_n,thrust_std_n,speed_rpm,torque_nm,current_a,voltage_v\n");
    for r in steps {
        s.push_str(&format!(
            "{},{},{},{},{},{},{}\n",
            r.duty, r.thrust_n, r.thrust_std_n, r.speed_rpm, r.torque_nm, r.current_a, r.voltage_v
        ));
    }
    s.into_bytes()
}

/// What a sweep recorded.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SweepRecord {
    /// The measured steps.
    pub steps: Vec<StepResult>,
    /// One summary per measured step.
    pub summaries: Vec<StepSummary>,
    /// Raw rows taken (one per fresh reading).
    pub samples: u64,
}

/// What a running sweep reports as it goes.
#[derive(Debug, Clone, PartialEq)]
pub enum SweepUpdate {
    /// Where it is (every cycle).
    Progress {
        /// Fraction of the plan done, 0..1.
        fraction: f64,
        /// Step index.
        step: usize,
        /// Steps in the plan.
        total: usize,
        /// Moving back to zero after the last step.
        stopping: bool,
        /// The sample of the cycle.
        sample: Box<Sample>,
        /// The command in force, plan unit.
        command: f64,
    },
    /// A step was measured.
    Step(Box<StepSummary>),
}

/// The per-channel accumulators of a measure window.
#[derive(Debug, Clone, Default)]
struct Window {
    channels: [Welford; N_CHANNELS],
    time: Welford,
    samples: usize,
}

impl Window {
    fn push(&mut self, row: &RawRow) {
        self.samples += 1;
        self.time.push(row.t_s);
        for (w, v) in self.channels.iter_mut().zip(row.channels) {
            if let Some(v) = v {
                w.push(v);
            }
        }
    }
}

/// What sample `s`, taken while `demand` was applied, measured, for the run files (which
/// derive the rest: [`crate::runfile::derived`]).
fn measured(s: &Sample, demand: Duty) -> Measured {
    Measured {
        thrust_n: s.thrust_n,
        torque_nm: s.torque_nm,
        voltage_v: s.voltage_v,
        current_a: s.battery_current_a,
        // The stand converted eRPM with its own pole pairs; the run files add the eRPM
        // column from those given to the program.
        esc_speed: s
            .esc_speed_rpm
            .map(EscSpeed::MechanicalRpm)
            .or(s.erpm.map(EscSpeed::Erpm)),
        optical_speed_rpm: s.optical_speed_rpm,
        temperature_c: s.temperature_c,
        vibration_m_s2: s.vibration_m_s2,
        motor_current_a: s.motor_current_a,
        // The armature voltage of a VESC (duty × battery); a hobby ESC's throttle is not a
        // duty, so a PWM rig has none.
        motor_voltage_v: s.erpm.and(s.voltage_v).map(|v| v * demand.get()),
    }
}

/// A sweep running on the rig runtime.
pub struct SweepProgram {
    plan: SweepPlan,
    unslewed: bool,
    seq: Sequencer,
    total: usize,
    start: Option<Duration>,
    window: Option<Window>,
    record: SweepRecord,
    update: Box<dyn FnMut(SweepUpdate) + Send>,
    done: Option<oneshot::Sender<(SweepRecord, Outcome)>>,
    /// The run-file writer's end; sending never blocks (the channel is unbounded).
    run_files: Option<mpsc::Sender<RunEvent>>,
    /// The motor's pole pairs, for the run files' speed pair (mechanical r/min and eRPM).
    pole_pairs: Option<u32>,
}

impl std::fmt::Debug for SweepProgram {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SweepProgram")
            .field("plan", &self.plan)
            .finish_non_exhaustive()
    }
}

impl SweepProgram {
    /// A sweep of `plan`, reporting to `update` as it goes; the record and the outcome
    /// arrive on the receiver when it ends. The demand slews at the plan's `slew_per_s` or
    /// the bench's limit, whichever is lower; `unslewed` (identification sweeps, to see the
    /// step responses that give J) drops the bench's limit and keeps only the plan's.
    /// Fails on a plan [`SweepPlan::steps`] refuses.
    pub fn new(
        plan: SweepPlan,
        unslewed: bool,
        update: Box<dyn FnMut(SweepUpdate) + Send>,
    ) -> Result<(Self, oneshot::Receiver<(SweepRecord, Outcome)>), PlanError> {
        let steps = plan.steps()?;
        let total = steps.len();
        let seq = Sequencer::new(steps, plan.unit.zero(), plan.slew_per_s);
        let (tx, rx) = oneshot::channel();
        Ok((
            Self {
                plan,
                unslewed,
                seq,
                total,
                start: None,
                window: None,
                record: SweepRecord::default(),
                update,
                done: Some(tx),
                run_files: None,
                pole_pairs: None,
            },
            rx,
        ))
    }

    /// Names the motor's pole pairs, so that the run files hold both mechanical r/min
    /// measured electrically and eRPM.
    pub fn with_pole_pairs(mut self, pole_pairs: Option<u32>) -> Self {
        self.pole_pairs = pole_pairs;
        self
    }

    /// Sends every raw row and step summary to `tx` as they are taken (to a
    /// [`crate::runfile::spawn_writer`] thread); `tx` is dropped when the program ends.
    pub fn stream_run_files(&mut self, tx: mpsc::Sender<RunEvent>) {
        self.run_files = Some(tx);
    }

    /// The plan's own slew limit, demand per second.
    fn own_slew(&self) -> SlewLimit {
        let (lo, hi) = self.plan.unit.range();
        match self.plan.slew_per_s {
            Some(s) => SlewLimit::per_second(s / (hi - lo)).unwrap_or(SlewLimit::PerSecond(0.5)),
            None if self.unslewed => SlewLimit::Unslewed,
            // No limit of its own: the bench's applies.
            None => SlewLimit::PerSecond(f64::MAX),
        }
    }

    fn emit(&mut self, event: RunEvent) {
        // A writer that failed has dropped its end; its error is reported at the end.
        if let Some(tx) = &self.run_files
            && tx.send(event).is_err()
        {
            self.run_files = None;
        }
    }

    /// Closes the measure window of step `i`.
    fn close_window(&mut self, i: usize) {
        let (Some(w), Some(spec)) = (self.window.take(), self.seq.steps().get(i).copied()) else {
            return;
        };
        if w.samples == 0 {
            return;
        }
        let summary = StepSummary::new(
            i,
            spec.direction,
            spec.repeat,
            spec.command(),
            w.samples,
            w.time.mean().unwrap_or(0.0),
            std::array::from_fn(|k| w.channels[k].mean()),
            std::array::from_fn(|k| w.channels[k].std()),
        );
        if let Some(r) = StepResult::from_summary(&summary, self.plan.unit) {
            self.record.steps.push(r);
        }
        self.emit(RunEvent::Summary(summary.clone()));
        self.record.summaries.push(summary.clone());
        (self.update)(SweepUpdate::Step(Box::new(summary)));
    }
}

impl Program for SweepProgram {
    fn period(&self) -> Duration {
        PERIOD
    }

    fn slew(&self) -> SlewLimit {
        self.own_slew()
    }

    fn start(&mut self, now: Duration, limits: &Limits) {
        self.start = Some(now);
        // The sequencer slews itself at the limit the runtime applies, so that the settle
        // time counts from when the command has really arrived.
        let slew = match self.own_slew() {
            SlewLimit::Unslewed => SlewLimit::Unslewed,
            own => own.min(limits.slew()),
        };
        let (lo, hi) = self.plan.unit.range();
        let steps = self.seq.steps().to_vec();
        self.seq = Sequencer::new(
            steps,
            self.plan.unit.zero(),
            slew.rate().map(|r| r * (hi - lo)),
        );
    }

    fn step(&mut self, now: Duration, sample: &Sample, applied: Duty) -> Step {
        let start = *self.start.get_or_insert(now);
        let t = now.saturating_sub(start).as_secs_f64();
        for event in self.seq.update(t) {
            match event {
                SeqEvent::MeasureStarted(_) => self.window = Some(Window::default()),
                SeqEvent::MeasureEnded(i) => self.close_window(i),
                SeqEvent::Finished => return Step::Done,
            }
        }
        // A reading a cycle late (its successor still on the wire) repeats the last one: it
        // makes no row and joins no window, so that the rows stay one per reading.
        if sample.fresh {
            let row = RawRow::new(
                (t - sample.age_s).max(0.0),
                self.seq.index(),
                self.seq.phase().as_str(),
                self.plan.unit.from_demand(applied.get()),
                &measured(sample, applied),
                self.pole_pairs,
            );
            if self.seq.phase() == Phase::Measure
                && let Some(w) = self.window.as_mut()
            {
                w.push(&row);
            }
            self.record.samples += 1;
            self.emit(RunEvent::Raw(row));
        }
        if self.seq.phase() == Phase::Done {
            return Step::Done;
        }
        (self.update)(SweepUpdate::Progress {
            fraction: self.seq.fraction(t),
            step: self.seq.index(),
            total: self.total,
            stopping: self.seq.phase() == Phase::Stop,
            sample: Box::new(*sample),
            command: self.seq.command(),
        });
        Step::Drive(self.plan.unit.to_demand(self.seq.command()))
    }

    fn end(&mut self, _now: Duration, outcome: &Outcome) {
        // The writer ends once it has what was sent.
        self.run_files = None;
        if let Some(tx) = self.done.take() {
            let _ = tx.send((std::mem::take(&mut self.record), outcome.clone()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::plan::Shape;

    fn plan(from: f64, to: f64, count: usize) -> SweepPlan {
        SweepPlan {
            shape: Shape::Steps { from, to, count },
            settle_s: 0.1,
            measure_s: 0.1,
            ..SweepPlan::default()
        }
    }

    /// Runs `program` against a stand whose thrust is 100 N × duty, with ±1 N of
    /// alternating noise, a fresh reading every 10 ms; returns the record and the demands.
    fn run(
        mut p: SweepProgram,
        rx: oneshot::Receiver<(SweepRecord, Outcome)>,
    ) -> (SweepRecord, Vec<f64>) {
        let limits = Limits::default();
        let mut applied = Duty::ZERO;
        let mut duties = Vec::new();
        p.start(Duration::ZERO, &limits);
        let slew = super::super::effective_slew(&p, &limits);
        for k in 0u64.. {
            let now = Duration::from_millis(10 * k);
            let noise = if k.is_multiple_of(2) { -1.0 } else { 1.0 };
            let s = Sample {
                thrust_n: Some(100.0 * applied.get() + noise),
                esc_speed_rpm: Some(5000.0 * applied.get()),
                fresh: true,
                ..Sample::default()
            };
            match p.step(now, &s, applied) {
                Step::Drive(d) => {
                    let target = Duty::new(d).expect("finite");
                    applied = if target.is_zero() {
                        target
                    } else {
                        slew.step(applied, target, Duration::from_millis(10))
                    };
                    duties.push(applied.get());
                }
                Step::Done => break,
                Step::Abort(why) => panic!("aborted: {why}"),
            }
            assert!(k < 100_000, "never ends");
        }
        p.end(Duration::ZERO, &Outcome::Completed);
        let mut rx = rx;
        let (record, outcome) = rx.try_recv().expect("outcome");
        assert_eq!(outcome, Outcome::Completed);
        (record, duties)
    }

    #[test]
    fn steps_through_the_plan_and_averages_each_window() {
        let (p, rx) = SweepProgram::new(plan(0.2, 0.4, 2), false, Box::new(|_| {})).expect("plan");
        let (rec, duties) = run(p, rx);
        assert_eq!(rec.steps.len(), 2);
        assert!((rec.steps[0].duty - 0.2).abs() < 1e-12);
        assert!((rec.steps[1].duty - 0.4).abs() < 1e-12);
        assert!(
            (rec.steps[0].thrust_n - 20.0).abs() < 0.3,
            "{:?}",
            rec.steps[0]
        );
        assert!(
            (rec.steps[1].thrust_n - 40.0).abs() < 0.3,
            "{:?}",
            rec.steps[1]
        );
        assert!(
            (rec.steps[0].thrust_std_n - 1.0).abs() < 0.2,
            "{:?}",
            rec.steps[0]
        );
        assert_eq!(rec.summaries.len(), 2);
        assert_eq!(rec.samples as usize, duties.len());
    }

    #[test]
    fn without_a_slew_of_its_own_the_bench_limit_ramps_the_duty() {
        let (p, rx) = SweepProgram::new(plan(0.8, 0.8, 1), false, Box::new(|_| {})).expect("plan");
        let (rec, duties) = run(p, rx);
        assert_eq!(rec.steps.len(), 1);
        let biggest = duties
            .windows(2)
            .map(|w| w[1] - w[0])
            .fold(duties[0], f64::max);
        let bench = Limits::default().max_slew_per_s;
        assert!(
            biggest <= bench * 0.01 + 1e-9,
            "a rise of {biggest} in 10 ms"
        );
        // 0.8 at 0.5/s takes 1.6 s up; the settle time counts from the top.
        assert!(
            (rec.steps[0].thrust_n - 80.0).abs() < 0.5,
            "{:?}",
            rec.steps[0]
        );
        assert!(duties.len() >= 160 + 20, "{} cycles", duties.len());
    }

    #[test]
    fn an_unslewed_sweep_steps_the_duty_and_a_plan_may_lower_the_limit() {
        let (mut p, _rx) =
            SweepProgram::new(plan(0.8, 0.8, 1), true, Box::new(|_| {})).expect("plan");
        assert_eq!(p.slew(), SlewLimit::Unslewed);
        p.start(Duration::ZERO, &Limits::default());
        let s = Sample {
            fresh: true,
            ..Sample::default()
        };
        assert_eq!(p.step(Duration::ZERO, &s, Duty::ZERO), Step::Drive(0.8));
        let slow = SweepPlan {
            slew_per_s: Some(0.1),
            ..plan(0.8, 0.8, 1)
        };
        let (p, _rx) = SweepProgram::new(slow, false, Box::new(|_| {})).expect("plan");
        assert_eq!(
            super::super::effective_slew(&p, &Limits::default()),
            SlewLimit::PerSecond(0.1)
        );
        let fast = SweepPlan {
            slew_per_s: Some(100.0),
            ..plan(0.8, 0.8, 1)
        };
        let (p, _rx) = SweepProgram::new(fast, false, Box::new(|_| {})).expect("plan");
        assert_eq!(
            super::super::effective_slew(&p, &Limits::default()),
            SlewLimit::PerSecond(0.5),
            "a plan cannot raise the bench's limit"
        );
    }

    #[test]
    fn every_row_and_summary_is_streamed_and_stale_readings_make_no_row() {
        let (mut p, rx) =
            SweepProgram::new(plan(0.2, 0.4, 2), false, Box::new(|_| {})).expect("plan");
        let (tx, files) = mpsc::channel();
        p.stream_run_files(tx);
        let (rec, _) = run(p, rx);
        let events: Vec<RunEvent> = files.iter().collect();
        let rows = events
            .iter()
            .filter(|e| matches!(e, RunEvent::Raw(_)))
            .count();
        assert_eq!(rows as u64, rec.samples);
        let mut seen = 0;
        for (k, e) in events.iter().enumerate() {
            let RunEvent::Summary(s) = e else { continue };
            let window: Vec<&RawRow> = events[..k]
                .iter()
                .filter_map(|e| match e {
                    RunEvent::Raw(r) if r.step == s.step && r.phase == "measure" => Some(r),
                    _ => None,
                })
                .collect();
            assert_eq!(window.len(), s.samples, "step {}", s.step);
            seen += 1;
        }
        assert_eq!(seen, 2);

        // A stale reading (not fresh) makes no row.
        let (mut p, _rx) =
            SweepProgram::new(plan(0.2, 0.4, 2), false, Box::new(|_| {})).expect("plan");
        let (tx, files) = mpsc::channel();
        p.stream_run_files(tx);
        p.start(Duration::ZERO, &Limits::default());
        let stale = Sample::default();
        p.step(Duration::ZERO, &stale, Duty::ZERO);
        p.end(Duration::ZERO, &Outcome::Completed);
        assert_eq!(files.iter().count(), 0);
    }

    #[test]
    fn a_summary_gives_the_step_result_with_the_electrical_speed_first() {
        let mut mean = [None; N_CHANNELS];
        mean[ch::THRUST] = Some(12.0);
        mean[ch::VOLTAGE] = Some(24.0);
        mean[ch::ELECTRICAL_SPEED] = Some(6100.0);
        mean[ch::OPTICAL_SPEED] = Some(6000.0);
        mean[ch::MOTOR_CURRENT] = Some(8.0);
        let mut std = [None; N_CHANNELS];
        std[ch::THRUST] = Some(0.5);
        let s = StepSummary {
            step: 0,
            direction: crate::sweep::plan::Direction::Up,
            repeat: 0,
            command: 1500.0,
            samples: 25,
            t_s: 1.2,
            mean,
            std,
        };
        let r = StepResult::from_summary(&s, CommandUnit::ThrottleUs).expect("step");
        assert_eq!(
            r,
            StepResult {
                duty: 0.5,
                thrust_n: 12.0,
                thrust_std_n: 0.5,
                speed_rpm: 6100.0,
                torque_nm: 0.0,
                current_a: 8.0,
                voltage_v: 24.0,
            }
        );
        mean[ch::ELECTRICAL_SPEED] = None;
        let s = StepSummary { mean, ..s };
        assert_eq!(
            StepResult::from_summary(&s, CommandUnit::ThrottleUs).map(|r| r.speed_rpm),
            Some(6000.0)
        );
    }
}
