//! The sweep's time line, sans-IO: which step and phase, and which command, at time `t`.

use super::plan::{StepSpec, slew};

/// Phase of the current step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Moving to the step's command, then holding it while the bench settles.
    Settle,
    /// Measuring (the command follows the step's `start → end` line).
    Measure,
    /// At zero after a step.
    Cooldown,
    /// After the last step: moving back to zero.
    Stop,
    /// Zero reached: the sweep is over.
    Done,
}

impl Phase {
    /// The name written in the raw file.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Settle => "settle",
            Self::Measure => "measure",
            Self::Cooldown => "cooldown",
            Self::Stop | Self::Done => "stop",
        }
    }
}

/// What happened at an update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SeqEvent {
    /// The measure window of this step began.
    MeasureStarted(usize),
    /// The measure window of this step ended.
    MeasureEnded(usize),
    /// The command is back at zero after the last step.
    Finished,
}

/// Steps through a plan's [`StepSpec`]s on the caller's clock, with the slew-rate limit.
#[derive(Debug, Clone)]
pub struct Sequencer {
    steps: Vec<StepSpec>,
    index: usize,
    phase: Phase,
    phase_start: f64,
    /// Whether the settle timer runs (it starts once the slewed command reaches the step).
    settling: bool,
    command: f64,
    zero: f64,
    slew_per_s: Option<f64>,
    last_t: Option<f64>,
}

/// Commands closer than this count as equal (duty 1e-9, or 1e-6 µs).
const REACHED: f64 = 1e-9;

impl Sequencer {
    /// A sequencer for `steps` whose "motor stopped" command is `zero`.
    pub fn new(steps: Vec<StepSpec>, zero: f64, slew_per_s: Option<f64>) -> Self {
        let phase = if steps.is_empty() {
            Phase::Stop
        } else {
            Phase::Settle
        };
        Self {
            steps,
            index: 0,
            phase,
            phase_start: 0.0,
            settling: false,
            command: zero,
            zero,
            slew_per_s,
            last_t: None,
        }
    }

    /// Current step index (the last one once stopping).
    pub fn index(&self) -> usize {
        self.index.min(self.steps.len().saturating_sub(1))
    }

    /// All the steps.
    pub fn steps(&self) -> &[StepSpec] {
        &self.steps
    }

    /// Current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The current step.
    pub fn step(&self) -> Option<&StepSpec> {
        self.steps.get(self.index)
    }

    /// The current (slewed) command, plan unit.
    pub fn command(&self) -> f64 {
        self.command
    }

    /// Fraction of the plan done, `0..=1` (by step, interpolated within a step).
    pub fn fraction(&self, t: f64) -> f64 {
        let n = self.steps.len().max(1) as f64;
        let within = match (self.phase, self.step()) {
            (Phase::Settle, Some(s)) if self.settling && s.settle_s > 0.0 => {
                let total = s.settle_s + s.measure_s;
                ((t - self.phase_start) / total).clamp(0.0, 1.0) * s.settle_s / total
            }
            (Phase::Measure, Some(s)) => {
                let total = s.settle_s + s.measure_s;
                (s.settle_s + (t - self.phase_start).clamp(0.0, s.measure_s)) / total
            }
            (Phase::Cooldown, _) => 1.0,
            (Phase::Stop | Phase::Done, _) => return 1.0,
            _ => 0.0,
        };
        ((self.index as f64 + within) / n).clamp(0.0, 1.0)
    }

    /// Advances to time `t` (s, monotonic): updates the phase and the slewed command, and
    /// returns the events that happened (at most a few per call).
    pub fn update(&mut self, t: f64) -> Vec<SeqEvent> {
        let dt = self.last_t.map_or(0.0, |last| (t - last).max(0.0));
        self.last_t = Some(t);
        let mut events = Vec::new();
        // A few transitions may fall in one update (zero-length phases).
        for _ in 0..8 {
            if !self.transition(t, &mut events) {
                break;
            }
        }
        let target = self.target(t);
        self.command = slew(self.command, target, self.slew_per_s, dt);
        if self.phase == Phase::Settle && !self.settling && (self.command - target).abs() < REACHED
        {
            self.settling = true;
            self.phase_start = t;
        }
        if self.phase == Phase::Stop && (self.command - self.zero).abs() < REACHED {
            self.phase = Phase::Done;
            events.push(SeqEvent::Finished);
        }
        events
    }

    fn target(&self, t: f64) -> f64 {
        match (self.phase, self.step()) {
            (Phase::Settle, Some(s)) => s.start,
            (Phase::Measure, Some(s)) => s.command_at(t - self.phase_start),
            _ => self.zero,
        }
    }

    /// One phase transition if due; whether one happened.
    fn transition(&mut self, t: f64, events: &mut Vec<SeqEvent>) -> bool {
        let Some(s) = self.steps.get(self.index).copied() else {
            return false;
        };
        let elapsed = t - self.phase_start;
        match self.phase {
            Phase::Settle if self.settling && elapsed >= s.settle_s => {
                self.phase = Phase::Measure;
                self.phase_start = t;
                events.push(SeqEvent::MeasureStarted(self.index));
                true
            }
            Phase::Measure if elapsed >= s.measure_s => {
                events.push(SeqEvent::MeasureEnded(self.index));
                self.phase_start = t;
                if s.cooldown_s > 0.0 {
                    self.phase = Phase::Cooldown;
                } else {
                    self.next_step(t);
                }
                true
            }
            Phase::Cooldown if elapsed >= s.cooldown_s => {
                self.next_step(t);
                true
            }
            _ => false,
        }
    }

    fn next_step(&mut self, t: f64) {
        self.phase_start = t;
        self.settling = false;
        if self.index + 1 < self.steps.len() {
            self.index += 1;
            self.phase = Phase::Settle;
        } else {
            self.phase = Phase::Stop;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::plan::{Shape, SweepPlan};

    fn run(plan: &SweepPlan, dt: f64, until: f64) -> Vec<(f64, Phase, f64, Vec<SeqEvent>)> {
        let steps = plan.steps().expect("valid");
        let mut s = Sequencer::new(steps, plan.unit.zero(), plan.slew_per_s);
        let mut out = Vec::new();
        let mut t = 0.0;
        while t <= until {
            let ev = s.update(t);
            out.push((t, s.phase(), s.command(), ev));
            t += dt;
        }
        out
    }

    #[test]
    fn steps_settle_then_measure_then_stop() {
        let plan = SweepPlan {
            shape: Shape::List {
                values: vec![0.2, 0.4],
            },
            settle_s: 0.5,
            measure_s: 0.25,
            ..SweepPlan::default()
        };
        let trace = run(&plan, 0.01, 2.0);
        let events: Vec<(f64, SeqEvent)> = trace
            .iter()
            .flat_map(|(t, _, _, e)| e.iter().map(move |e| (*t, *e)))
            .collect();
        let kinds: Vec<SeqEvent> = events.iter().map(|e| e.1).collect();
        assert_eq!(
            kinds,
            vec![
                SeqEvent::MeasureStarted(0),
                SeqEvent::MeasureEnded(0),
                SeqEvent::MeasureStarted(1),
                SeqEvent::MeasureEnded(1),
                SeqEvent::Finished
            ]
        );
        assert!((events[0].0 - 0.5).abs() < 0.011);
        assert!((events[1].0 - 0.75).abs() < 0.011);
        assert!((events[3].0 - 1.5).abs() < 0.021);
        for (_, phase, cmd, _) in &trace {
            if *phase == Phase::Measure {
                assert!(*cmd == 0.2 || *cmd == 0.4);
            }
        }
        assert_eq!(trace.last().map(|x| x.2), Some(0.0));
    }

    #[test]
    fn slew_delays_settling_and_limits_the_rate() {
        let plan = SweepPlan {
            shape: Shape::List { values: vec![0.5] },
            settle_s: 0.5,
            measure_s: 0.5,
            slew_per_s: Some(1.0),
            ..SweepPlan::default()
        };
        let trace = run(&plan, 0.01, 3.0);
        for w in trace.windows(2) {
            assert!((w[1].2 - w[0].2).abs() <= 0.01 + 1e-12, "slew respected");
        }
        // 0.5 s to reach 0.5, then 0.5 s settle: measure starts at ≈ 1.0 s.
        let start = trace
            .iter()
            .find(|x| x.3.contains(&SeqEvent::MeasureStarted(0)))
            .map(|x| x.0)
            .expect("measures");
        assert!((start - 1.0).abs() < 0.03, "{start}");
        // And it ramps back down to zero before finishing.
        let fin = trace
            .iter()
            .find(|x| x.3.contains(&SeqEvent::Finished))
            .map(|x| x.0)
            .expect("finishes");
        assert!((fin - 2.0).abs() < 0.03, "{fin}");
    }
}
