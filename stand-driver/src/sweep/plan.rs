//! Sweep plans: what to command, for how long, in which order.
//!
//! A plan is plain data (serde: JSON or TOML files, the server's `POST /api/sweeps` body):
//!
//! ```json
//! {"kind": "steps", "from": 0.1, "to": 0.9, "count": 9, "settle_s": 1.5, "measure_s": 1.0}
//! ```
//!
//! `kind` is `steps` (evenly spaced `from..=to`), `list` (explicit `values`) or `ramp` (a
//! continuous ramp `from → to` over `duration_s`, summarised in `bins` windows). Common
//! fields, all optional: `unit` (`duty`, 0..1, for a VESC; `throttle_us`, 1000..2000, for
//! a PWM rig), `settle_s`, `measure_s`, `cooldown_s` (time at zero after each step),
//! `slew_per_s` (largest command change per second, in the plan's unit), `up_down` (go
//! back down the same steps after the top, for hysteresis) and `repeats`.
//!
//! [`SweepPlan::steps`] expands a plan into the [`StepSpec`]s the engine runs.

use serde::{Deserialize, Serialize};

/// Most steps one plan may expand to (after `up_down` and `repeats`): at the shortest
/// phases that is still a run of many minutes.
pub const MAX_STEPS: usize = 200;
/// Longest settle, measure or cooldown phase, s.
pub const MAX_PHASE_S: f64 = 60.0;
/// Longest ramp, s.
pub const MAX_RAMP_S: f64 = 600.0;
/// Shortest measure window, s (a few samples even at 250 Hz).
pub const MIN_MEASURE_S: f64 = 0.02;

/// What the command values of a plan mean.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum CommandUnit {
    /// VESC duty cycle, `0..=1` (armature voltage = duty × bus voltage).
    #[default]
    Duty,
    /// PWM throttle pulse width, µs, `1000..=2000`.
    ThrottleUs,
}

impl CommandUnit {
    /// The range of valid commands.
    pub fn range(self) -> (f64, f64) {
        match self {
            Self::Duty => (0.0, 1.0),
            Self::ThrottleUs => (1000.0, 2000.0),
        }
    }

    /// The "motor stopped" command.
    pub fn zero(self) -> f64 {
        self.range().0
    }

    /// A command in this unit → the normalised demand `0..=1` the safety monitor gates.
    pub fn to_demand(self, command: f64) -> f64 {
        let (lo, hi) = self.range();
        ((command - lo) / (hi - lo)).clamp(0.0, 1.0)
    }

    /// A normalised demand → a command in this unit.
    pub fn from_demand(self, demand: f64) -> f64 {
        let (lo, hi) = self.range();
        lo + demand.clamp(0.0, 1.0) * (hi - lo)
    }
}

/// The shape of a plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Shape {
    /// `count` evenly spaced commands from `from` to `to` inclusive.
    Steps {
        /// First command.
        from: f64,
        /// Last command.
        to: f64,
        /// Number of steps (1 means just `from`).
        count: usize,
    },
    /// An explicit list of commands.
    List {
        /// The commands, in order.
        values: Vec<f64>,
    },
    /// A continuous ramp, summarised in `bins` equal windows.
    Ramp {
        /// Start command.
        from: f64,
        /// End command.
        to: f64,
        /// Ramp duration, s.
        duration_s: f64,
        /// Number of summary windows.
        #[serde(default = "default_bins")]
        bins: usize,
    },
}

fn default_bins() -> usize {
    20
}
fn default_settle() -> f64 {
    1.5
}
fn default_measure() -> f64 {
    1.0
}
fn default_repeats() -> u32 {
    1
}

/// A sweep plan (see the module docs for the format).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct SweepPlan {
    /// The commands.
    #[serde(flatten)]
    pub shape: Shape,
    /// What the commands mean.
    #[serde(default)]
    pub unit: CommandUnit,
    /// Time to settle at each step before measuring, s.
    #[serde(default = "default_settle")]
    pub settle_s: f64,
    /// Measurement window per step, s.
    #[serde(default = "default_measure")]
    pub measure_s: f64,
    /// Time at zero after each step, s.
    #[serde(default)]
    pub cooldown_s: f64,
    /// Largest command change per second (plan unit per s); `None` = step changes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slew_per_s: Option<f64>,
    /// After the last step, run the steps again downwards (hysteresis).
    #[serde(default)]
    pub up_down: bool,
    /// How many times to run the whole sequence.
    #[serde(default = "default_repeats")]
    pub repeats: u32,
}

impl Default for SweepPlan {
    /// Duty 0.1..0.9 in 9 steps, 1.5 s settle, 1 s measure, no cooldown, once.
    fn default() -> Self {
        Self {
            shape: Shape::Steps {
                from: 0.1,
                to: 0.9,
                count: 9,
            },
            unit: CommandUnit::Duty,
            settle_s: default_settle(),
            measure_s: default_measure(),
            cooldown_s: 0.0,
            slew_per_s: None,
            up_down: false,
            repeats: 1,
        }
    }
}

/// Direction of a step within its sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// On the way up (or the only direction).
    Up,
    /// On the way back down of an `up_down` plan.
    Down,
}

impl Direction {
    /// `up` / `down`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Up => "up",
            Self::Down => "down",
        }
    }
}

/// One step as the engine runs it: hold `start` for `settle_s`, then move linearly from
/// `start` to `end` over `measure_s` while measuring (`start == end` for a held step),
/// then `cooldown_s` at zero.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepSpec {
    /// 0-based index in the whole run.
    pub index: usize,
    /// Command at the start of the measure window (plan unit).
    pub start: f64,
    /// Command at the end of the measure window (plan unit).
    pub end: f64,
    /// Settle time, s.
    pub settle_s: f64,
    /// Measure window, s.
    pub measure_s: f64,
    /// Time at zero afterwards, s.
    pub cooldown_s: f64,
    /// Up or down.
    pub direction: Direction,
    /// 0-based repeat number.
    pub repeat: u32,
}

impl StepSpec {
    /// The command at `t` seconds into the measure window.
    pub fn command_at(&self, t: f64) -> f64 {
        if self.measure_s <= 0.0 {
            return self.end;
        }
        let f = (t / self.measure_s).clamp(0.0, 1.0);
        self.start + (self.end - self.start) * f
    }

    /// The representative command of the step (the mean over the window).
    pub fn command(&self) -> f64 {
        0.5 * (self.start + self.end)
    }
}

/// What is wrong with a plan.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// A command is outside the unit's range.
    #[error("plan.{field}: command {value} is outside {lo}..={hi} for unit {unit:?}")]
    OutOfRange {
        /// Field name (`from`, `to`, `values`).
        field: &'static str,
        /// The command.
        value: f64,
        /// Lowest valid.
        lo: f64,
        /// Highest valid.
        hi: f64,
        /// The unit.
        unit: CommandUnit,
    },
    /// A duration is negative, not finite, or a required one is zero.
    #[error("plan.{field}: must be a number of seconds {rule}, got {value}")]
    BadDuration {
        /// Field name.
        field: &'static str,
        /// The rule it breaks.
        rule: &'static str,
        /// The value.
        value: f64,
    },
    /// The plan has no steps, or too many.
    #[error("plan.{field}: the plan has {count} steps, it must have 1..={MAX_STEPS}")]
    StepCount {
        /// The field that sets the count (`count`, `values`, `bins`).
        field: &'static str,
        /// Steps after `up_down` and `repeats`.
        count: usize,
    },
    /// The slew rate is not a positive finite number.
    #[error("plan.slew_per_s: must be a positive number, got {0}")]
    BadSlew(f64),
    /// A plan file could not be read or parsed.
    #[error("plan file {path}: {message}")]
    File {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
}

impl PlanError {
    /// The plan field at fault, as the API's error body names it (`plan.count`).
    pub fn field(&self) -> Option<String> {
        match self {
            Self::OutOfRange { field, .. }
            | Self::BadDuration { field, .. }
            | Self::StepCount { field, .. } => Some(format!("plan.{field}")),
            Self::BadSlew(_) => Some("plan.slew_per_s".into()),
            Self::File { .. } => None,
        }
    }
}

impl SweepPlan {
    /// Checks ranges and durations (the one set of bounds of the command line and the
    /// server); the error names the field.
    pub fn validate(&self) -> Result<(), PlanError> {
        let dur = |field: &'static str, v: f64, lo: f64, hi: f64| {
            let ok = v.is_finite() && if lo > 0.0 { v >= lo } else { v >= 0.0 } && v <= hi;
            if ok {
                Ok(())
            } else {
                Err(PlanError::BadDuration {
                    field,
                    rule: match (lo, hi) {
                        (0.0, MAX_PHASE_S) => "in 0..=60",
                        (0.0, _) => "in 0..=600",
                        _ => "in 0.02..=60",
                    },
                    value: v,
                })
            }
        };
        dur("settle_s", self.settle_s, 0.0, MAX_PHASE_S)?;
        dur("measure_s", self.measure_s, MIN_MEASURE_S, MAX_PHASE_S)?;
        dur("cooldown_s", self.cooldown_s, 0.0, MAX_PHASE_S)?;
        if let Shape::Ramp { duration_s, .. } = self.shape {
            if duration_s.is_nan() || duration_s <= 0.0 {
                return Err(PlanError::BadDuration {
                    field: "duration_s",
                    rule: "in (0, 600]",
                    value: duration_s,
                });
            }
            dur("duration_s", duration_s, 0.0, MAX_RAMP_S)?;
        }
        if let Some(s) = self.slew_per_s
            && !(s.is_finite() && s > 0.0)
        {
            return Err(PlanError::BadSlew(s));
        }
        let (lo, hi) = self.unit.range();
        let values: Vec<(&'static str, f64)> = match &self.shape {
            Shape::Steps { from, to, .. } | Shape::Ramp { from, to, .. } => {
                vec![("from", *from), ("to", *to)]
            }
            Shape::List { values } => values.iter().map(|v| ("values", *v)).collect(),
        };
        for (field, value) in values {
            if !(value >= lo && value <= hi) {
                return Err(PlanError::OutOfRange {
                    field,
                    value,
                    lo,
                    hi,
                    unit: self.unit,
                });
            }
        }
        let (field, per_pass) = match &self.shape {
            Shape::Steps { count, .. } => ("count", *count),
            Shape::List { values } => ("values", values.len()),
            Shape::Ramp { bins, .. } => ("bins", *bins),
        };
        let passes = if self.up_down { 2 } else { 1 };
        let total = per_pass
            .saturating_mul(passes)
            .saturating_mul(self.repeats as usize);
        if total == 0 || total > MAX_STEPS {
            // Name what made it so: the shape's count, or the repeats.
            let one_pass = per_pass.saturating_mul(passes);
            let field = if one_pass == 0 || one_pass > MAX_STEPS {
                field
            } else {
                "repeats"
            };
            return Err(PlanError::StepCount {
                field,
                count: total,
            });
        }
        Ok(())
    }

    /// Expands the plan into the steps the engine runs, in order.
    pub fn steps(&self) -> Result<Vec<StepSpec>, PlanError> {
        self.validate()?;
        // One pass upwards as (start, end, settle) triples.
        let up: Vec<(f64, f64, f64)> = match &self.shape {
            Shape::Steps { from, to, count } => (0..*count)
                .map(|i| {
                    let v = if *count == 1 {
                        *from
                    } else {
                        from + (to - from) * i as f64 / (*count - 1) as f64
                    };
                    (v, v, self.settle_s)
                })
                .collect(),
            Shape::List { values } => values.iter().map(|&v| (v, v, self.settle_s)).collect(),
            Shape::Ramp { from, to, bins, .. } => (0..*bins)
                .map(|i| {
                    let a = from + (to - from) * i as f64 / *bins as f64;
                    let b = from + (to - from) * (i + 1) as f64 / *bins as f64;
                    // Only the first bin settles: the ramp itself is continuous.
                    (a, b, if i == 0 { self.settle_s } else { 0.0 })
                })
                .collect(),
        };
        let measure = match self.shape {
            Shape::Ramp {
                duration_s, bins, ..
            } => duration_s / bins as f64,
            _ => self.measure_s,
        };
        let is_ramp = matches!(self.shape, Shape::Ramp { .. });
        let mut out = Vec::new();
        for repeat in 0..self.repeats {
            let mut pass: Vec<(f64, f64, f64, Direction)> = up
                .iter()
                .map(|&(a, b, s)| (a, b, s, Direction::Up))
                .collect();
            if self.up_down {
                if is_ramp {
                    // The way down is the same ramp reversed, continuous from the top.
                    pass.extend(
                        up.iter()
                            .rev()
                            .map(|&(a, b, _)| (b, a, 0.0, Direction::Down)),
                    );
                } else {
                    // The top step is not repeated.
                    pass.extend(
                        up.iter()
                            .rev()
                            .skip(1)
                            .map(|&(a, b, s)| (a, b, s, Direction::Down)),
                    );
                }
            }
            for (start, end, settle_s, direction) in pass {
                out.push(StepSpec {
                    index: out.len(),
                    start,
                    end,
                    settle_s,
                    measure_s: measure,
                    cooldown_s: if is_ramp { 0.0 } else { self.cooldown_s },
                    direction,
                    repeat,
                });
            }
        }
        if out.is_empty() {
            return Err(PlanError::StepCount {
                field: "count",
                count: 0,
            });
        }
        Ok(out)
    }

    /// Reads a plan from a `.json` or `.toml` file (by extension; anything else is tried
    /// as JSON, then TOML). The plan is validated.
    pub fn from_file(path: &std::path::Path) -> Result<Self, PlanError> {
        let file_err = |message: String| PlanError::File {
            path: path.display().to_string(),
            message,
        };
        let text = std::fs::read_to_string(path).map_err(|e| file_err(e.to_string()))?;
        let is_toml = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("toml"));
        let plan = if is_toml {
            Self::from_toml(&text).map_err(file_err)?
        } else {
            match Self::from_json(&text) {
                Ok(p) => p,
                Err(json_err) => Self::from_toml(&text).map_err(|_| file_err(json_err))?,
            }
        };
        plan.validate()?;
        Ok(plan)
    }

    /// Parses a JSON plan (not validated).
    pub fn from_json(text: &str) -> Result<Self, String> {
        serde_json::from_str(text).map_err(|e| e.to_string())
    }

    /// Parses a TOML plan (not validated).
    pub fn from_toml(text: &str) -> Result<Self, String> {
        toml::from_str(text).map_err(|e| e.to_string())
    }

    /// Estimated duration, s, without slew limits.
    pub fn duration_s(&self) -> f64 {
        self.steps()
            .map(|s| {
                s.iter()
                    .map(|s| s.settle_s + s.measure_s + s.cooldown_s)
                    .sum()
            })
            .unwrap_or(0.0)
    }
}

/// Moves `current` toward `target` by at most `rate × dt` (no limit when `rate` is `None`).
pub fn slew(current: f64, target: f64, rate: Option<f64>, dt: f64) -> f64 {
    match rate {
        None => target,
        Some(r) => {
            let max = r * dt.max(0.0);
            current + (target - current).clamp(-max, max)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_plan_is_nine_duty_steps() {
        let steps = SweepPlan::default().steps().expect("valid");
        assert_eq!(steps.len(), 9);
        assert!((steps[0].start - 0.1).abs() < 1e-12);
        assert!((steps[8].end - 0.9).abs() < 1e-12);
        assert!((steps[4].command() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn slew_limits_the_change_per_second() {
        assert!((slew(0.0, 1.0, Some(0.5), 0.1) - 0.05).abs() < 1e-12);
        assert!((slew(1.0, 0.0, Some(0.5), 0.1) - 0.95).abs() < 1e-12);
        assert_eq!(slew(0.2, 0.3, Some(10.0), 0.1), 0.3);
        assert_eq!(slew(0.2, 0.3, None, 0.0), 0.3);
    }
}
