//! Sweeps as rig programs: stand-driver's [`SweepPlan`] (the plan) and [`Sequencer`] (its
//! time line: settle, measure, cooldown, the slew limit and the ramp back to zero) run on
//! the rig owner's clock; each step's measuring window is averaged (mean and standard
//! deviation of thrust).

use std::time::{Duration, Instant};

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use stand_driver::runfile::{CHANNELS, RawRow, RunFileError, RunMeta, RunWriter, StepSummary};
pub use stand_driver::sweep::SweepPlan;
use stand_driver::sweep::plan::Shape;
use stand_driver::sweep::sequencer::{Phase, SeqEvent, Sequencer};
use tokio::sync::oneshot;

use crate::jobs::JobCtl;
use crate::rig::{Program, ProgramEnd, Sample};

/// Largest number of steps in one sweep (after `up_down` and `repeats`).
pub const MAX_STEPS: usize = 200;
/// Slew limit when the plan sets none, normalised demand (duty) per second: a step change of
/// duty makes an inrush current, and a drop to zero brakes the motor hard.
pub const DEFAULT_SLEW_PER_S: f64 = 0.5;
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
    pub plan: RequestPlan,
    /// Label for the run list.
    #[serde(default)]
    pub label: Option<String>,
}

/// A [`SweepPlan`] as the API takes it: `kind` defaults to `steps`, and a `steps` plan's
/// `from`, `to` and `count` default to those of [`SweepPlan::default`] (so `{}` is the
/// default plan); a field the plan does not have is refused, naming it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RequestPlan(pub SweepPlan);

impl<'de> Deserialize<'de> for RequestPlan {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut body = serde_json::Map::<String, serde_json::Value>::deserialize(d)?;
        let given: Vec<String> = body.keys().cloned().collect();
        let kind = body.entry("kind").or_insert_with(|| "steps".into()).clone();
        if kind == "steps"
            && let Ok(serde_json::Value::Object(defaults)) =
                serde_json::to_value(SweepPlan::default())
        {
            for key in ["from", "to", "count"] {
                if let Some(v) = defaults.get(key) {
                    body.entry(key).or_insert_with(|| v.clone());
                }
            }
        }
        if let Some(msg) = wrong_type(&body) {
            return Err(D::Error::custom(msg));
        }
        let plan: SweepPlan =
            serde_json::from_value(serde_json::Value::Object(body)).map_err(D::Error::custom)?;
        // The plan ignores fields it does not know; a typo must not silently become a default.
        let known = serde_json::to_value(&plan).map_err(D::Error::custom)?;
        if let Some(unknown) = given.iter().find(|k| known.get(k.as_str()).is_none()) {
            let names: Vec<&String> = known
                .as_object()
                .map(|o| o.keys().collect())
                .unwrap_or_default();
            return Err(D::Error::custom(format!(
                "unknown field `{unknown}` (this plan has {names:?})"
            )));
        }
        Ok(Self(plan))
    }
}

/// The first field of `body` whose JSON type is not the plan's, as a message naming it
/// (serde's own message does not say which field).
fn wrong_type(body: &serde_json::Map<String, serde_json::Value>) -> Option<String> {
    use serde_json::Value;
    let expected = |key: &str| match key {
        "kind" | "unit" => Some("a string"),
        "up_down" => Some("true or false"),
        "values" => Some("an array of numbers"),
        "from" | "to" | "count" | "duration_s" | "bins" | "settle_s" | "measure_s"
        | "cooldown_s" | "slew_per_s" | "repeats" => Some("a number"),
        _ => None,
    };
    body.iter().find_map(|(key, v)| {
        let want = expected(key)?;
        let ok = match want {
            "a string" => v.is_string(),
            "true or false" => v.is_boolean(),
            "an array of numbers" => v.as_array().is_some_and(|a| a.iter().all(Value::is_number)),
            _ => v.is_number(),
        };
        (!ok).then(|| format!("`{key}` must be {want}, got {v}"))
    })
}

impl Serialize for RequestPlan {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.0.serialize(s)
    }
}

/// Checks `plan` for the server: stand-driver's rules, at most [`MAX_STEPS`] steps, and
/// durations of at most 60 s per phase; the error names the field.
pub fn validate(plan: &SweepPlan) -> Result<(), String> {
    let (lo, hi) = plan.unit.range();
    let ends = match &plan.shape {
        Shape::Steps { from, to, .. } | Shape::Ramp { from, to, .. } => {
            vec![("plan.from", *from), ("plan.to", *to)]
        }
        Shape::List { values } => values.iter().map(|v| ("plan.values", *v)).collect(),
    };
    for (name, v) in ends {
        if !(lo..=hi).contains(&v) {
            return Err(format!(
                "{name} must be in {lo}..={hi} ({:?}), got {v}",
                plan.unit
            ));
        }
    }
    for (name, v, min) in [
        ("plan.settle_s", plan.settle_s, 0.0),
        ("plan.measure_s", plan.measure_s, 0.02),
        ("plan.cooldown_s", plan.cooldown_s, 0.0),
    ] {
        if !(min..=60.0).contains(&v) {
            return Err(format!("{name} must be {min}..60 s, got {v}"));
        }
    }
    if let Shape::Ramp { duration_s, .. } = plan.shape
        && !(duration_s > 0.0 && duration_s <= 600.0)
    {
        return Err(format!(
            "plan.duration_s must be in (0, 600] s, got {duration_s}"
        ));
    }
    let steps = plan.steps().map_err(|e| e.to_string())?;
    if steps.len() > MAX_STEPS {
        return Err(format!(
            "plan.count: the plan has {} steps, at most {MAX_STEPS} are allowed",
            steps.len()
        ));
    }
    Ok(())
}

/// One measured step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepResult {
    /// Duty commanded (the normalised demand 0..1 for a `throttle_us` plan).
    pub duty: f64,
    /// Mean thrust, N.
    pub thrust_n: f64,
    /// Standard deviation of the thrust samples, N.
    pub thrust_std_n: f64,
    /// Mean speed, r/min.
    pub speed_rpm: f64,
    /// Mean torque, N·m.
    pub torque_nm: f64,
    /// Mean motor current, A.
    pub current_a: f64,
    /// Mean supply voltage, V.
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

/// What a sweep recorded: its steps for the API, and every sample and step summary in the
/// form of stand-driver's run files (`raw.csv`, `summary.csv`).
#[derive(Debug, Clone, Default)]
pub struct SweepRecord {
    /// The measured steps.
    pub steps: Vec<StepResult>,
    /// One row per cycle.
    pub raw: Vec<RawRow>,
    /// One summary per measured step.
    pub summaries: Vec<StepSummary>,
}

impl SweepRecord {
    /// Writes `raw.csv`, `summary.csv` and `run.json` (from `meta`, with its sample and step
    /// counts filled in) into `dir`: a run directory `thrustlab identify DIR` imports.
    pub fn write_run_files(
        &self,
        dir: &std::path::Path,
        meta: &RunMeta,
    ) -> Result<(), RunFileError> {
        let meta = RunMeta {
            steps_completed: self.summaries.len(),
            samples: self.raw.len() as u64,
            ..meta.clone()
        };
        let mut w = RunWriter::create(dir, meta.plan.unit, &meta)?;
        for row in &self.raw {
            w.raw(row)?;
        }
        for s in &self.summaries {
            w.summary(s)?;
        }
        w.flush()
    }
}

/// The recording and how the program ended.
pub type SweepOutcome = (SweepRecord, ProgramEnd);

/// The run-file channels ([`CHANNELS`] order) of sample `s` at demand (duty) `demand`.
fn channels(s: &Sample, demand: f64) -> [Option<f64>; 12] {
    let omega = identify::units::rpm_to_rad_s(s.optical_speed_rpm);
    [
        Some(s.thrust_n),
        Some(s.torque_nm),
        Some(s.voltage_v),
        Some(s.input_current_a),
        // The owner reads the mechanical speed; the pole pairs are not known here.
        None,
        Some(s.optical_speed_rpm),
        Some(s.voltage_v * s.input_current_a),
        Some(s.torque_nm * omega),
        Some(s.temperature_c),
        None,
        Some(s.current_a),
        Some(demand * s.voltage_v),
    ]
}

/// Mean and sample standard deviation of each channel over `rows`.
fn channel_stats(rows: &[RawRow]) -> ([Option<f64>; 12], [Option<f64>; 12]) {
    let mut mean = [None; 12];
    let mut std = [None; 12];
    for c in 0..CHANNELS.len() {
        let v: Vec<f64> = rows.iter().filter_map(|r| r.channels[c]).collect();
        if v.is_empty() {
            continue;
        }
        let n = v.len() as f64;
        let m = v.iter().sum::<f64>() / n;
        mean[c] = Some(m);
        std[c] = Some((v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt());
    }
    (mean, std)
}

/// A sweep running on the rig owner.
pub struct SweepProgram {
    plan: SweepPlan,
    seq: Sequencer,
    start: Option<Instant>,
    window: Vec<Sample>,
    /// Index into `record.raw` where the current measure window began.
    window_start: usize,
    /// The demand sent last cycle (in force while this cycle's sample was taken).
    last_demand: f64,
    record: SweepRecord,
    ctl: JobCtl,
    done: Option<oneshot::Sender<SweepOutcome>>,
}

impl SweepProgram {
    /// A sweep of `plan` reporting to `ctl`; the outcome arrives on the receiver. Without a
    /// slew limit in the plan it slews at [`DEFAULT_SLEW_PER_S`]. Fails on a plan
    /// [`SweepPlan::steps`] refuses.
    pub fn new(
        plan: SweepPlan,
        ctl: JobCtl,
    ) -> Result<(Self, oneshot::Receiver<SweepOutcome>), String> {
        let steps = plan.steps().map_err(|e| e.to_string())?;
        let (lo, hi) = plan.unit.range();
        let slew = plan.slew_per_s.unwrap_or(DEFAULT_SLEW_PER_S * (hi - lo));
        let seq = Sequencer::new(steps, plan.unit.zero(), Some(slew));
        let (tx, rx) = oneshot::channel();
        Ok((
            Self {
                plan,
                seq,
                start: None,
                window: Vec::new(),
                window_start: 0,
                last_demand: 0.0,
                record: SweepRecord::default(),
                ctl,
                done: Some(tx),
            },
            rx,
        ))
    }
}

impl Program for SweepProgram {
    fn period(&self) -> Duration {
        PERIOD
    }

    fn step(&mut self, at: Instant, sample: &Sample) -> Option<f64> {
        let start = *self.start.get_or_insert(at);
        let t = at.duration_since(start).as_secs_f64();
        for event in self.seq.update(t) {
            match event {
                SeqEvent::MeasureStarted(_) => {
                    self.window.clear();
                    self.window_start = self.record.raw.len();
                }
                SeqEvent::MeasureEnded(i) => {
                    let spec = self.seq.steps().get(i).copied();
                    let duty = spec.map_or(0.0, |s| self.plan.unit.to_demand(s.command()));
                    if let Some(r) = StepResult::from_samples(duty, &self.window) {
                        self.record.steps.push(r);
                    }
                    let rows = &self.record.raw[self.window_start.min(self.record.raw.len())..];
                    if let (Some(spec), Some(first), Some(last)) = (spec, rows.first(), rows.last())
                    {
                        let (mean, std) = channel_stats(rows);
                        self.record.summaries.push(StepSummary {
                            step: i,
                            direction: spec.direction,
                            repeat: spec.repeat,
                            command: spec.command(),
                            samples: rows.len(),
                            t_s: 0.5 * (first.t_s + last.t_s),
                            mean,
                            std,
                        });
                    }
                    self.window.clear();
                }
                SeqEvent::Finished => return None,
            }
        }
        match self.seq.phase() {
            Phase::Done => return None,
            Phase::Measure => self.window.push(*sample),
            _ => {}
        }
        // The row pairs the sample with the command in force while it was taken.
        let applied = self.last_demand;
        let command = self.plan.unit.from_demand(applied);
        self.record.raw.push(RawRow {
            t_s: t,
            step: self.seq.index(),
            phase: self.seq.phase().as_str(),
            command,
            channels: channels(sample, applied),
        });
        let n = self.seq.steps().len();
        self.ctl.progress(
            self.seq.fraction(t),
            &if self.seq.phase() == Phase::Stop {
                "back to zero".to_owned()
            } else {
                format!("step {} of {n}", self.seq.index() + 1)
            },
        );
        self.last_demand = self.plan.unit.to_demand(self.seq.command());
        Some(self.last_demand)
    }

    fn end(&mut self, end: ProgramEnd) {
        if let Some(tx) = self.done.take() {
            let _ = tx.send((std::mem::take(&mut self.record), end));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::jobs::{JobKind, Jobs};

    fn parse(body: &str) -> Result<SweepPlan, String> {
        serde_json::from_str::<RequestPlan>(body)
            .map(|p| p.0)
            .map_err(|e| e.to_string())
    }

    #[test]
    fn an_empty_plan_is_stand_drivers_default_and_the_web_body_parses() {
        assert_eq!(parse("{}").expect("plan"), SweepPlan::default());
        let web = parse(
            r#"{"kind": "steps", "from": 0.2, "to": 0.8, "count": 4, "settle_s": 1.0,
                "measure_s": 0.5}"#,
        )
        .expect("plan");
        let steps = web.steps().expect("steps");
        assert_eq!(steps.len(), 4);
        assert!((steps[3].command() - 0.8).abs() < 1e-12);
        assert!(validate(&web).is_ok());
        // Only the missing fields default.
        let p = parse(r#"{"count": 3}"#).expect("plan");
        assert_eq!(p.steps().expect("steps").len(), 3);
    }

    #[test]
    fn bad_plans_name_the_field() {
        assert!(
            validate(&parse(r#"{"count": 500}"#).expect("parses"))
                .expect_err("too many")
                .contains("plan.count")
        );
        assert!(
            validate(&parse(r#"{"to": 1.5}"#).expect("parses"))
                .expect_err("duty")
                .contains("plan.to")
        );
        assert!(
            validate(&parse(r#"{"measure_s": 0.0}"#).expect("parses"))
                .expect_err("window")
                .contains("plan.measure_s")
        );
        assert!(
            parse(r#"{"setle_s": 1.0}"#)
                .expect_err("typo")
                .contains("setle_s")
        );
        assert!(
            parse(r#"{"kind": "spiral"}"#)
                .expect_err("kind")
                .contains("spiral")
        );
    }

    /// Runs `plan` against a constant-thrust-per-duty stand (thrust = 100 N × duty, with
    /// ±1 N of alternating noise) at 10 ms per sample; returns the steps and the duties.
    fn run(plan: SweepPlan) -> (Vec<StepResult>, Vec<f64>) {
        let jobs = Jobs::new();
        let (mut p, mut rx) = SweepProgram::new(plan, jobs.create(JobKind::Sweep)).expect("plan");
        let t0 = Instant::now();
        let mut duties = Vec::new();
        let mut duty = 0.0;
        for k in 0u64.. {
            let at = t0 + Duration::from_millis(10 * k);
            let noise = if k.is_multiple_of(2) { -1.0 } else { 1.0 };
            let s = Sample {
                thrust_n: 100.0 * duty + noise,
                ..Sample::default()
            };
            match p.step(at, &s) {
                Some(d) => {
                    duty = d;
                    duties.push(d);
                }
                None => break,
            }
            assert!(k < 10_000, "never ends");
        }
        p.end(ProgramEnd::Completed);
        let (record, end) = rx.try_recv().expect("outcome");
        assert_eq!(end, ProgramEnd::Completed);
        assert_eq!(record.raw.len(), duties.len(), "one raw row per cycle");
        assert_eq!(record.summaries.len(), record.steps.len());
        for (sum, step) in record.summaries.iter().zip(&record.steps) {
            assert!((sum.thrust_n().expect("thrust") - step.thrust_n).abs() < 1e-9);
        }
        (record.steps, duties)
    }

    #[test]
    fn steps_through_the_plan_and_averages_each_window() {
        let plan = parse(
            r#"{"kind": "steps", "from": 0.2, "to": 0.4, "count": 2, "settle_s": 0.1,
                "measure_s": 0.1}"#,
        )
        .expect("plan");
        let (steps, duties) = run(plan);
        assert_eq!(steps.len(), 2);
        assert!((steps[0].duty - 0.2).abs() < 1e-12);
        assert!((steps[1].duty - 0.4).abs() < 1e-12);
        assert!((steps[0].thrust_n - 20.0).abs() < 0.2, "{:?}", steps[0]);
        assert!((steps[1].thrust_n - 40.0).abs() < 0.2, "{:?}", steps[1]);
        assert!((steps[0].thrust_std_n - 1.0).abs() < 0.2, "{:?}", steps[0]);
        assert!(duties.iter().any(|d| (d - 0.4).abs() < 1e-9));
    }

    #[test]
    fn without_a_slew_in_the_plan_the_duty_ramps_up_and_back_down_to_zero() {
        let plan = parse(
            r#"{"kind": "steps", "from": 0.8, "to": 0.8, "count": 1, "settle_s": 0.1,
                "measure_s": 0.1}"#,
        )
        .expect("plan");
        let (steps, duties) = run(plan);
        assert_eq!(steps.len(), 1);
        let biggest_change = duties
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(duties[0], f64::max);
        assert!(
            biggest_change <= DEFAULT_SLEW_PER_S * 0.01 + 1e-9,
            "a change of {biggest_change} in 10 ms"
        );
        // 0.8 at 0.5/s takes 1.6 s each way; the program ends only at zero.
        assert!(duties.len() >= 2 * 160 + 20, "{} cycles", duties.len());
        assert!(duties.last().copied().expect("ran") < 0.01);
    }

    #[test]
    fn a_plan_with_its_own_slew_keeps_it() {
        let plan = parse(
            r#"{"kind": "steps", "from": 0.5, "to": 0.5, "count": 1, "settle_s": 0.0,
                "measure_s": 0.05, "slew_per_s": 100.0}"#,
        )
        .expect("plan");
        let (_, duties) = run(plan);
        assert!(duties.len() < 30, "{} cycles", duties.len());
    }
}
