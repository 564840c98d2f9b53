//! Sweeps as rig programs: step the duty through a plan, let each step settle, then average
//! the samples of its measuring window (mean and standard deviation of thrust).

use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use tokio::sync::oneshot;

use crate::jobs::JobCtl;
use crate::rig::{Program, ProgramEnd, Sample};

/// Largest number of steps in one sweep.
pub const MAX_STEPS: usize = 200;
/// Sample period of a sweep.
const PERIOD: Duration = Duration::from_millis(20);

/// `POST /api/sweeps` body.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepRequest {
    /// Propeller mounted (`15x8`, `21x10`); the rig's own when omitted.
    #[serde(default)]
    pub prop: Option<String>,
    /// The plan.
    #[serde(default)]
    pub plan: Plan,
    /// Label for the run list.
    #[serde(default)]
    pub label: Option<String>,
}

/// The kinds of plan.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PlanKind {
    /// Evenly spaced duty steps.
    #[default]
    Steps,
}

/// A sweep plan: `count` duties evenly from `from` to `to`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Plan {
    /// Plan kind.
    pub kind: PlanKind,
    /// First duty, 0..1.
    pub from: f64,
    /// Last duty, 0..1.
    pub to: f64,
    /// Number of steps, 1..=200.
    pub count: usize,
    /// Settling time per step, s.
    pub settle_s: f64,
    /// Measuring window per step, s.
    pub measure_s: f64,
}

impl Default for Plan {
    fn default() -> Self {
        Self {
            kind: PlanKind::Steps,
            from: 0.1,
            to: 0.9,
            count: 9,
            settle_s: 1.5,
            measure_s: 1.0,
        }
    }
}

impl Plan {
    /// Checks the plan; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [("plan.from", self.from), ("plan.to", self.to)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("{name} must be a duty in 0..1, got {v}"));
            }
        }
        if self.count == 0 || self.count > MAX_STEPS {
            return Err(format!(
                "plan.count must be 1..={MAX_STEPS}, got {}",
                self.count
            ));
        }
        if !(0.0..=60.0).contains(&self.settle_s) {
            return Err(format!(
                "plan.settle_s must be 0..60 s, got {}",
                self.settle_s
            ));
        }
        if !(0.02..=60.0).contains(&self.measure_s) {
            return Err(format!(
                "plan.measure_s must be 0.02..60 s, got {}",
                self.measure_s
            ));
        }
        Ok(())
    }

    /// The duties of the steps.
    pub fn duties(&self) -> Vec<f64> {
        if self.count == 1 {
            return vec![self.from];
        }
        (0..self.count)
            .map(|i| self.from + (self.to - self.from) * i as f64 / (self.count - 1) as f64)
            .collect()
    }

    /// Total duration, s.
    pub fn duration_s(&self) -> f64 {
        self.count as f64 * (self.settle_s + self.measure_s)
    }
}

/// One measured step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepResult {
    /// Duty commanded.
    pub duty: f64,
    /// Mean thrust, N.
    pub thrust_n: f64,
    /// Standard deviation of the thrust samples, N.
    pub thrust_std_n: f64,
    /// Mean speed, r/min.
    pub speed_rpm: f64,
    /// Mean torque, N·m.
    pub torque_nm: f64,
    /// Mean current, A.
    pub current_a: f64,
    /// Mean voltage, V.
    pub voltage_v: f64,
}

impl StepResult {
    fn from_samples(duty: f64, s: &[Sample]) -> Option<Self> {
        if s.is_empty() {
            return None;
        }
        let n = s.len() as f64;
        let mean = |f: fn(&Sample) -> f64| s.iter().map(f).sum::<f64>() / n;
        let thrust = mean(|x| x.thrust_n);
        let var = s.iter().map(|x| (x.thrust_n - thrust).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
        Some(Self {
            duty,
            thrust_n: thrust,
            thrust_std_n: var.sqrt(),
            speed_rpm: mean(|x| x.speed_rpm),
            torque_nm: mean(|x| x.torque_nm),
            current_a: mean(|x| x.current_a),
            voltage_v: mean(|x| x.voltage_v),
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

/// The steps measured and how the program ended.
pub type SweepOutcome = (Vec<StepResult>, ProgramEnd);

/// A sweep running on the rig owner.
pub struct SweepProgram {
    plan: Plan,
    duties: Vec<f64>,
    index: usize,
    step_start: Option<Instant>,
    window: Vec<Sample>,
    steps: Vec<StepResult>,
    ctl: JobCtl,
    done: Option<oneshot::Sender<SweepOutcome>>,
}

impl SweepProgram {
    /// A sweep of `plan` reporting to `ctl`; the outcome arrives on the receiver.
    pub fn new(plan: Plan, ctl: JobCtl) -> (Self, oneshot::Receiver<SweepOutcome>) {
        let (tx, rx) = oneshot::channel();
        let duties = plan.duties();
        (
            Self {
                plan,
                duties,
                index: 0,
                step_start: None,
                window: Vec::new(),
                steps: Vec::new(),
                ctl,
                done: Some(tx),
            },
            rx,
        )
    }
}

impl Program for SweepProgram {
    fn period(&self) -> Duration {
        PERIOD
    }

    fn step(&mut self, at: Instant, sample: &Sample) -> Option<f64> {
        let duty = *self.duties.get(self.index)?;
        let start = *self.step_start.get_or_insert(at);
        let t = at.duration_since(start).as_secs_f64();
        if t >= self.plan.settle_s {
            self.window.push(*sample);
        }
        if t >= self.plan.settle_s + self.plan.measure_s {
            if let Some(r) = StepResult::from_samples(duty, &self.window) {
                self.steps.push(r);
            }
            self.window.clear();
            self.index += 1;
            self.step_start = Some(at);
            let &next = self.duties.get(self.index)?;
            self.report(0.0);
            return Some(next);
        }
        self.report(t);
        Some(duty)
    }

    fn end(&mut self, end: ProgramEnd) {
        if let Some(tx) = self.done.take() {
            let _ = tx.send((std::mem::take(&mut self.steps), end));
        }
    }
}

impl SweepProgram {
    fn report(&self, t_in_step: f64) {
        let per = self.plan.settle_s + self.plan.measure_s;
        let total = self.plan.duration_s().max(1e-9);
        let done = self.index as f64 * per + t_in_step.min(per);
        self.ctl.progress(
            done / total,
            &format!("step {} of {}", self.index + 1, self.duties.len()),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::jobs::{JobKind, Jobs};

    #[test]
    fn default_plan_matches_the_contract() {
        let p: Plan = serde_json::from_str("{}").expect("plan");
        assert_eq!(p.duties().len(), 9);
        assert!((p.duties()[8] - 0.9).abs() < 1e-12);
        assert!(p.validate().is_ok());
    }

    #[test]
    fn bad_plans_name_the_field() {
        let p = Plan {
            count: 500,
            ..Plan::default()
        };
        assert!(p.validate().expect_err("too many").contains("plan.count"));
        let p = Plan {
            to: 1.5,
            ..Plan::default()
        };
        assert!(p.validate().expect_err("duty").contains("plan.to"));
    }

    #[test]
    fn steps_through_the_plan_and_averages_each_window() {
        let plan = Plan {
            kind: PlanKind::Steps,
            from: 0.2,
            to: 0.4,
            count: 2,
            settle_s: 0.1,
            measure_s: 0.1,
        };
        let jobs = Jobs::new();
        let (mut p, mut rx) = SweepProgram::new(plan, jobs.create(JobKind::Sweep));
        let t0 = Instant::now();
        let mut duties = Vec::new();
        let mut k = 0u64;
        loop {
            let at = t0 + Duration::from_millis(10 * k);
            let s = Sample {
                thrust_n: if k.is_multiple_of(2) { 9.0 } else { 11.0 },
                ..Sample::default()
            };
            match p.step(at, &s) {
                Some(d) => duties.push(d),
                None => break,
            }
            k += 1;
            assert!(k < 1000, "never ends");
        }
        p.end(ProgramEnd::Completed);
        let (steps, end) = rx.try_recv().expect("outcome");
        assert_eq!(end, ProgramEnd::Completed);
        assert_eq!(steps.len(), 2);
        assert_eq!(steps[0].duty, 0.2);
        assert_eq!(steps[1].duty, 0.4);
        assert!((steps[0].thrust_n - 10.0).abs() < 0.2, "{:?}", steps[0]);
        assert!((steps[0].thrust_std_n - 1.0).abs() < 0.2, "{:?}", steps[0]);
        assert!(duties.contains(&0.2) && duties.contains(&0.4));
    }
}
