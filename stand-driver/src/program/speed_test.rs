//! The closed-loop speed test as a program of the rig runtime: a host-side
//! [`SpeedController`] (the server plugs in control's first-order ADRC or PID) runs at a
//! fixed rate; `u` is the armature voltage, so `duty = u / V_battery`. The test records the
//! response, the observer's disturbance estimate, the achieved loop rate and its jitter, the
//! age of the readings and the cycles that had no fresh one, and the step metrics (rise
//! time 10–90 %, 2 % settling time, overshoot, IAE).
//!
//! The controller's output is bounded so that the bench's own limits are not hit by
//! design ([`SpeedBounds`]): the voltage never exceeds `K_e ω + R_a I_max`, where `I_max`
//! respects the current limit and the torque limit (the torque cell reads the motor's
//! reaction torque `K_t I`, propeller torque plus `J dω/dt`), and it moves no faster than
//! the bench's slew limit, folded into the controller's limits so that its observer knows
//! the `u` that was really applied.

use std::time::Duration;

use identify::units::rpm_to_rad_s;
use serde::{Deserialize, Serialize};
use tokio::sync::oneshot;

use super::{Program, Step};
use crate::command::{Duty, SlewLimit};
use crate::runfile::Outcome;
use crate::safety::Limits;
use crate::stand::Sample;

/// Longest test (pre-step plus hold), s.
pub const MAX_DURATION_S: f64 = 30.0;
/// Most points per series in a result (the CSV keeps all).
const MAX_POINTS: usize = 3000;
/// Share of the current and torque limits the loop may use.
const LIMIT_MARGIN: f64 = 0.8;

/// A speed controller run once per cycle, in SI (`y` = ω in rad/s, `u` in V).
pub trait SpeedController: Send {
    /// Restarts at the measured speed `y` (rad/s), before the first cycle.
    fn reset(&mut self, y: f64);
    /// The next armature voltage for measurement `y` and reference `r` (rad/s).
    fn update(&mut self, y: f64, r: f64) -> f64;
    /// The estimated total disturbance `f̂` (rad/s², ADRC), or 0.
    fn disturbance(&self) -> f64;
    /// Changes the output limits, V (the supply sags, the current bound moves with speed,
    /// the slew limit moves with the last output). A range that is empty or NaN is an
    /// error and leaves the previous limits in place.
    fn set_limits(&mut self, u_min: f64, u_max: f64) -> Result<(), String>;
}

/// The reference: `from_rpm` for `pre_s` (the spin-up), then `to_rpm` for `hold_s`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = SpeedStep)]
pub struct StepSpec {
    /// Speed before the step, r/min.
    pub from_rpm: f64,
    /// Speed after the step, r/min.
    pub to_rpm: f64,
    /// Time after the step, s.
    pub hold_s: f64,
    /// Time before the step (spin-up to `from_rpm`), s.
    pub pre_s: f64,
}

impl StepSpec {
    /// The default step of a bench whose speed limit is `max_rpm`: from 20 % to 45 % of it
    /// (15×8: 2100 → 4725 r/min; 21×10: 1100 → 2475 r/min), 1 s of spin-up, 2 s held.
    pub fn default_for(max_rpm: f64) -> Self {
        let round = |x: f64| (x / 25.0).round() * 25.0;
        Self {
            from_rpm: round(0.2 * max_rpm),
            to_rpm: round(0.45 * max_rpm),
            hold_s: 2.0,
            pre_s: 1.0,
        }
    }

    /// Total duration, s.
    pub fn duration_s(&self) -> f64 {
        self.pre_s + self.hold_s
    }
}

/// The physical bound on the loop's output (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SpeedBounds {
    /// Back-EMF constant K_e, V·s/rad.
    pub k_e: f64,
    /// Armature resistance R_a, Ω.
    pub r_a: f64,
    /// Largest motor current the loop may cause, A.
    pub i_max_a: f64,
}

impl SpeedBounds {
    /// The bounds of a motor (`k_e` V·s/rad, `k_t` N·m/A, `r_a` Ω) on a bench with
    /// `limits`: `I_max` is 80 % of the lower of the current limit and the torque limit
    /// over `K_t` (the motor current is never below the battery current, so keeping it
    /// under the battery limit keeps the battery under it too).
    pub fn for_motor(k_e: f64, k_t: f64, r_a: f64, limits: &Limits) -> Self {
        let by_torque = limits.max_torque_nm / k_t;
        Self {
            k_e,
            r_a,
            i_max_a: LIMIT_MARGIN * limits.max_current_a.min(by_torque),
        }
    }

    /// The highest armature voltage at speed `omega` (rad/s), V.
    pub fn v_max(&self, omega: f64) -> f64 {
        self.k_e * omega.max(0.0) + self.r_a * self.i_max_a
    }

    /// The lowest armature voltage at speed `omega` (rad/s), V: below it the motor brakes
    /// with more than `I_max` (a braking torque, and current pushed into the battery).
    pub fn v_min(&self, omega: f64) -> f64 {
        (self.k_e * omega.max(0.0) - self.r_a * self.i_max_a).max(0.0)
    }
}

/// The recorded test, one entry per cycle.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Record {
    /// Time since the start, s.
    pub t_s: Vec<f64>,
    /// Measured speed, r/min.
    pub speed_rpm: Vec<f64>,
    /// Reference, r/min.
    pub ref_rpm: Vec<f64>,
    /// Duty commanded.
    pub duty: Vec<f64>,
    /// Battery voltage, V.
    pub voltage_v: Vec<f64>,
    /// Disturbance estimate f̂, rad/s².
    pub disturbance: Vec<f64>,
    /// Age of the reading at each cycle, s ([`Sample::age_s`]).
    pub sample_age_s: Vec<f64>,
    /// Cycles whose reading was not fresh.
    pub stale_cycles: usize,
}

/// Step-response metrics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[schema(as = StepMetrics)]
pub struct Metrics {
    /// 10–90 % rise time, s (`null` if never reached).
    pub rise_time_s: Option<f64>,
    /// Time after the step until the speed stays within 2 % of the step size, s.
    pub settling_time_s: Option<f64>,
    /// Peak beyond the target, % of the step.
    pub overshoot_pct: f64,
    /// ∫|r − y| dt after the step, r/min·s.
    pub iae_rpm_s: f64,
}

/// Metrics of the response `y` (r/min at times `t`) to a step from `from` to `to` at
/// `t_step`.
pub fn metrics(t: &[f64], y: &[f64], from: f64, to: f64, t_step: f64) -> Metrics {
    let size = to - from;
    let pts: Vec<(f64, f64)> = t
        .iter()
        .zip(y)
        .filter(|(ti, _)| **ti >= t_step)
        .map(|(ti, yi)| (*ti - t_step, (yi - from) / size))
        .collect();
    let first = |level: f64| pts.iter().find(|(_, x)| *x >= level).map(|(ti, _)| *ti);
    let rise = match (first(0.1), first(0.9)) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    let settled = match pts.iter().rposition(|(_, x)| (x - 1.0).abs() > 0.02) {
        None => pts.first().map(|_| 0.0),
        Some(i) if i + 1 < pts.len() => Some(pts[i + 1].0),
        Some(_) => None,
    };
    let peak = pts
        .iter()
        .map(|(_, x)| *x)
        .fold(f64::NEG_INFINITY, f64::max);
    let overshoot = ((peak - 1.0) * 100.0).max(0.0);
    let iae = pts
        .windows(2)
        .map(|w| (w[1].0 - w[0].0) * (1.0 - w[0].1).abs() * size.abs())
        .sum();
    Metrics {
        rise_time_s: rise,
        settling_time_s: settled,
        overshoot_pct: if overshoot.is_finite() {
            overshoot
        } else {
            0.0
        },
        iae_rpm_s: iae,
    }
}

/// Achieved rate (Hz) and jitter (standard deviation of the period, ms) of cycle times.
pub fn rate_and_jitter(t: &[f64]) -> (f64, f64) {
    if t.len() < 3 {
        return (0.0, 0.0);
    }
    let d: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (d.len() - 1) as f64;
    (1.0 / mean, var.sqrt() * 1e3)
}

/// Share of cycles without a fresh reading above which the result says what to do.
const STALE_ADVICE_SHARE: f64 = 0.1;

/// What to do when `stale` of `cycles` cycles had no fresh reading at `rate_hz`, if that
/// is more than [`STALE_ADVICE_SHARE`]: the link's round trip is longer than the period.
pub fn link_advice(stale: usize, cycles: usize, rate_hz: f64) -> Option<String> {
    let share = stale as f64 / cycles.max(1) as f64;
    (share > STALE_ADVICE_SHARE).then(|| {
        format!(
            "{:.0} % of the cycles had no fresh reading: the ESC's reply takes longer than a \
             cycle ({:.1} ms at {rate_hz:.0} Hz). Lower the loop rate, raise the UART's baud \
             rate in VESC Tool (App Settings → UART) and in the rig address, or, on a \
             USB-serial adapter, set its latency timer to 1 ms \
             (echo 1 > /sys/bus/usb-serial/devices/ttyUSB0/latency_timer).",
            share * 100.0,
            1e3 / rate_hz.max(1e-9)
        )
    })
}

/// What a finished test reports (the series decimated to at most 3000 points).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct SpeedTestResult {
    /// How the test ended.
    pub outcome: Outcome,
    /// Time since the start, s.
    pub t_s: Vec<f64>,
    /// Measured speed, r/min.
    pub speed_rpm: Vec<f64>,
    /// Reference, r/min.
    pub ref_rpm: Vec<f64>,
    /// Duty commanded, 0..1.
    pub duty: Vec<f64>,
    /// Battery voltage, V.
    pub voltage_v: Vec<f64>,
    /// Disturbance estimate f̂, in [`Self::disturbance_unit`].
    pub disturbance: Vec<f64>,
    /// `rad/s^2`.
    pub disturbance_unit: String,
    /// The step metrics.
    pub metrics: Metrics,
    /// Achieved loop rate, Hz.
    pub rate_hz: f64,
    /// Loop rate asked for, Hz.
    pub target_rate_hz: f64,
    /// Standard deviation of the cycle period, ms.
    pub jitter_ms: f64,
    /// Cycles run.
    pub cycles: usize,
    /// Mean age of the readings, ms.
    pub sample_age_mean_ms: f64,
    /// Cycles that reused the previous reading.
    pub stale_cycles: usize,
    /// What to do when too many cycles had no fresh reading.
    pub link_advice: Option<String>,
    /// The step.
    pub step: StepSpec,
    /// Last speed, r/min.
    pub final_speed_rpm: Option<f64>,
    /// Highest speed, r/min.
    pub peak_speed_rpm: f64,
}

fn decimate(v: &[f64], every: usize) -> Vec<f64> {
    v.iter().step_by(every.max(1)).copied().collect()
}

impl SpeedTestResult {
    /// The result of `rec`, a test of `step` at `target_hz` that ended with `outcome`.
    pub fn new(rec: &Record, step: &StepSpec, target_hz: f64, outcome: Outcome) -> Self {
        let m = metrics(
            &rec.t_s,
            &rec.speed_rpm,
            step.from_rpm,
            step.to_rpm,
            step.pre_s,
        );
        let (rate, jitter) = rate_and_jitter(&rec.t_s);
        let age_mean = rec.sample_age_s.iter().sum::<f64>() / rec.sample_age_s.len().max(1) as f64;
        let every = rec.t_s.len().div_ceil(MAX_POINTS);
        Self {
            outcome,
            t_s: decimate(&rec.t_s, every),
            speed_rpm: decimate(&rec.speed_rpm, every),
            ref_rpm: decimate(&rec.ref_rpm, every),
            duty: decimate(&rec.duty, every),
            voltage_v: decimate(&rec.voltage_v, every),
            disturbance: decimate(&rec.disturbance, every),
            disturbance_unit: "rad/s^2".into(),
            metrics: m,
            rate_hz: rate,
            target_rate_hz: target_hz,
            jitter_ms: jitter,
            cycles: rec.t_s.len(),
            sample_age_mean_ms: age_mean * 1e3,
            stale_cycles: rec.stale_cycles,
            link_advice: link_advice(rec.stale_cycles, rec.t_s.len(), target_hz),
            step: step.clone(),
            final_speed_rpm: rec.speed_rpm.last().copied(),
            peak_speed_rpm: rec.speed_rpm.iter().copied().fold(0.0, f64::max),
        }
    }
}

/// The full-rate CSV of a test, units in the header.
pub fn record_csv(rec: &Record) -> Vec<u8> {
    let mut s = String::from(
        "Time (s),Speed (r/min),Reference (r/min),Duty (0..1),Voltage (V),Disturbance (rad/s²),Reading age (s)\n",
    );
    for i in 0..rec.t_s.len() {
        s.push_str(&format!(
            "{},{},{},{},{},{},{}\n",
            rec.t_s[i],
            rec.speed_rpm[i],
            rec.ref_rpm[i],
            rec.duty[i],
            rec.voltage_v[i],
            rec.disturbance[i],
            rec.sample_age_s[i]
        ));
    }
    s.into_bytes()
}

/// A speed test running on the rig runtime.
pub struct SpeedTestProgram {
    step: StepSpec,
    period: Duration,
    ctl: Box<dyn SpeedController>,
    bounds: Option<SpeedBounds>,
    slew: SlewLimit,
    start: Option<Duration>,
    rec: Record,
    progress: Box<dyn FnMut(f64) + Send>,
    done: Option<oneshot::Sender<(Record, Outcome)>>,
}

impl std::fmt::Debug for SpeedTestProgram {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpeedTestProgram")
            .field("step", &self.step)
            .finish_non_exhaustive()
    }
}

impl SpeedTestProgram {
    /// A test of `step` with controller `ctl` at `rate_hz`, its output bounded by `bounds`
    /// when the motor is known; `progress` sees the fraction done. The record and the
    /// outcome arrive on the receiver.
    pub fn new(
        step: StepSpec,
        ctl: Box<dyn SpeedController>,
        rate_hz: f64,
        bounds: Option<SpeedBounds>,
        progress: Box<dyn FnMut(f64) + Send>,
    ) -> (Self, oneshot::Receiver<(Record, Outcome)>) {
        let (tx, rx) = oneshot::channel();
        (
            Self {
                step,
                period: Duration::from_secs_f64(1.0 / rate_hz.clamp(1.0, 10_000.0)),
                ctl,
                bounds,
                slew: SlewLimit::Unslewed,
                start: None,
                rec: Record::default(),
                progress,
                done: Some(tx),
            },
            rx,
        )
    }
}

impl Program for SpeedTestProgram {
    fn period(&self) -> Duration {
        self.period
    }

    fn slew(&self) -> SlewLimit {
        // The bench's limit applies (folded into the controller's limits below).
        SlewLimit::PerSecond(f64::MAX)
    }

    fn start(&mut self, now: Duration, limits: &Limits) {
        self.start = Some(now);
        self.slew = limits.slew();
    }

    fn step(&mut self, now: Duration, s: &Sample, applied: Duty) -> Step {
        let (Some(speed), Some(v)) = (s.speed_rpm(), s.voltage_v) else {
            return Step::Abort("the stand gives no speed or battery voltage reading".into());
        };
        let omega = rpm_to_rad_s(speed);
        let start = *self.start.get_or_insert(now);
        if self.rec.t_s.is_empty() {
            // The observer starts at the speed the rig is at, not at rest.
            self.ctl.reset(omega);
        }
        let t = now.saturating_sub(start).as_secs_f64();
        let total = self.step.duration_s();
        if t >= total {
            return Step::Done;
        }
        if v < 1.0 {
            return Step::Abort(format!("the battery reads {v:.2} V: no supply"));
        }
        let r_rpm = if t < self.step.pre_s {
            self.step.from_rpm
        } else {
            self.step.to_rpm
        };
        let mut hi = v;
        let mut lo: f64 = 0.0;
        if let Some(b) = self.bounds {
            hi = hi.min(b.v_max(omega));
            lo = lo.max(b.v_min(omega));
        }
        if let Some(rate) = self.slew.rate() {
            let du = rate * v * self.period.as_secs_f64();
            let u_prev = applied.get() * v;
            hi = hi.min(u_prev + du);
            lo = lo.max(u_prev - du);
        }
        let hi = hi.max(0.0);
        // A range the controller refuses keeps its last limits, which is safe.
        let _ = self.ctl.set_limits(lo.min(hi), hi);
        let u = self.ctl.update(omega, rpm_to_rad_s(r_rpm));
        let f = self.ctl.disturbance();
        if !(u.is_finite() && f.is_finite()) {
            // Never recorded, never sent: the runtime cuts off (non-finite command).
            return Step::Drive(f64::NAN);
        }
        let duty = (u / v).clamp(0.0, 1.0);
        let r = &mut self.rec;
        r.t_s.push(t);
        r.speed_rpm.push(speed);
        r.ref_rpm.push(r_rpm);
        r.duty.push(duty);
        r.voltage_v.push(v);
        r.disturbance.push(f);
        r.sample_age_s.push(s.age_s);
        if !s.fresh {
            r.stale_cycles += 1;
        }
        (self.progress)(t / total);
        Step::Drive(duty)
    }

    fn end(&mut self, _now: Duration, outcome: &Outcome) {
        if let Some(tx) = self.done.take() {
            let _ = tx.send((std::mem::take(&mut self.rec), outcome.clone()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_of_a_first_order_step() {
        // y = 1000 + 1000 (1 − e^{−t/τ}), τ = 0.1 s, step at 1 s.
        let tau = 0.1;
        let t: Vec<f64> = (0..3000).map(|i| f64::from(i) * 1e-3).collect();
        let y: Vec<f64> = t
            .iter()
            .map(|&ti| {
                let s = (ti - 1.0).max(0.0);
                1000.0 + 1000.0 * (1.0 - (-s / tau).exp())
            })
            .collect();
        let m = metrics(&t, &y, 1000.0, 2000.0, 1.0);
        // Rise 10→90 %: τ ln 9; settling 2 %: τ ln 50; IAE = 1000 τ.
        assert!((m.rise_time_s.expect("rise") - tau * 9f64.ln()).abs() < 2e-3);
        assert!((m.settling_time_s.expect("settle") - tau * 50f64.ln()).abs() < 2e-3);
        assert_eq!(m.overshoot_pct, 0.0);
        assert!((m.iae_rpm_s - 100.0).abs() < 1.0, "{}", m.iae_rpm_s);
    }

    #[test]
    fn overshoot_and_a_downward_step() {
        let t = [0.0, 0.1, 0.2, 0.3, 0.4];
        let y = [2000.0, 1500.0, 900.0, 1000.0, 1000.0];
        let m = metrics(&t, &y, 2000.0, 1000.0, 0.0);
        assert!((m.overshoot_pct - 10.0).abs() < 1e-9);
        assert_eq!(m.settling_time_s, Some(0.3));
    }

    #[test]
    fn never_settling_gives_none() {
        let m = metrics(&[0.0, 1.0, 2.0], &[0.0, 10.0, 20.0], 0.0, 1000.0, 0.0);
        assert_eq!(m.rise_time_s, None);
        assert_eq!(m.settling_time_s, None);
    }

    #[test]
    fn too_many_stale_cycles_get_advice() {
        assert_eq!(link_advice(1, 20, 250.0), None);
        let advice = link_advice(1, 4, 250.0).expect("25 % stale");
        assert!(advice.starts_with("25 % of the cycles"), "{advice}");
        assert!(advice.contains("4.0 ms at 250 Hz") && advice.contains("latency_timer"));
    }

    #[test]
    fn rate_and_jitter_of_regular_and_irregular_ticks() {
        let t: Vec<f64> = (0..101).map(|i| f64::from(i) * 0.002).collect();
        let (r, j) = rate_and_jitter(&t);
        assert!((r - 500.0).abs() < 1e-6 && j < 1e-9);
        let (_, j2) = rate_and_jitter(&[0.0, 0.002, 0.005, 0.006, 0.008]);
        assert!(j2 > 0.5, "{j2}");
    }

    #[test]
    fn default_steps_fit_each_bench() {
        for limits in [Limits::AT4125_15X8_6S, Limits::U8_21X10_12S] {
            let s = StepSpec::default_for(limits.max_speed_rpm);
            assert!(s.from_rpm > 0.0 && s.to_rpm > s.from_rpm);
            assert!(s.to_rpm < 0.5 * limits.max_speed_rpm, "{s:?}");
        }
    }

    #[test]
    fn the_bounds_respect_the_current_and_the_torque_limits() {
        // The U8 on 12S: K_t 0.0955 N·m/A, torque limit 3 N·m → 31.4 A, below its 40 A.
        let b = SpeedBounds::for_motor(0.0955, 0.0955, 0.19, &Limits::U8_21X10_12S);
        assert!((b.i_max_a - 0.8 * 3.0 / 0.0955).abs() < 1e-9);
        // At rest the loop may not put more than R_a I_max across the winding.
        assert!((b.v_max(0.0) - 0.19 * b.i_max_a).abs() < 1e-12);
        assert!((b.v_max(100.0) - (9.55 + 0.19 * b.i_max_a)).abs() < 1e-9);
        // Nor brake harder than I_max: at 100 rad/s u stays above K_e ω − R_a I_max.
        assert!((b.v_min(100.0) - (9.55 - 0.19 * b.i_max_a)).abs() < 1e-9);
        assert_eq!(b.v_min(10.0), 0.0);
    }

    /// A controller that asks for a fixed voltage and records the limits it was given.
    struct Fixed {
        u: f64,
        limits: Given,
        lo: f64,
        hi: f64,
    }

    impl SpeedController for Fixed {
        fn reset(&mut self, _: f64) {}
        fn update(&mut self, _: f64, _: f64) -> f64 {
            self.u.clamp(self.lo, self.hi)
        }
        fn disturbance(&self) -> f64 {
            0.0
        }
        fn set_limits(&mut self, lo: f64, hi: f64) -> Result<(), String> {
            self.limits
                .lock()
                .map_err(|e| e.to_string())?
                .push((lo, hi));
            self.lo = lo;
            self.hi = hi;
            Ok(())
        }
    }

    /// The limits a [`Fixed`] controller was given, in order.
    type Given = std::sync::Arc<std::sync::Mutex<Vec<(f64, f64)>>>;

    fn program(u: f64) -> (SpeedTestProgram, Given) {
        let limits = Given::default();
        let ctl = Fixed {
            u,
            limits: limits.clone(),
            lo: 0.0,
            hi: 1e9,
        };
        let bounds = SpeedBounds::for_motor(0.0177, 0.0177, 0.075, &Limits::AT4125_15X8_6S);
        let step = StepSpec::default_for(10_000.0);
        let (mut p, _rx) =
            SpeedTestProgram::new(step, Box::new(ctl), 250.0, Some(bounds), Box::new(|_| {}));
        p.start(Duration::ZERO, &Limits::AT4125_15X8_6S);
        (p, limits)
    }

    fn sample(rpm: f64) -> Sample {
        Sample {
            esc_speed_rpm: Some(rpm),
            voltage_v: Some(22.0),
            fresh: true,
            ..Sample::default()
        }
    }

    #[test]
    fn the_output_is_slewed_and_bounded_by_current_and_torque() {
        let (mut p, _) = program(1000.0);
        // From rest the duty rises by at most the slew limit per cycle.
        let Step::Drive(d) = p.step(Duration::ZERO, &sample(0.0), Duty::ZERO) else {
            panic!("drives");
        };
        assert!((d - 0.5 * 0.004).abs() < 1e-9, "{d}");
        // Long after, at 2000 r/min, the current bound holds: u ≤ K_e ω + R_a I_max.
        let mut applied = Duty::new(d).expect("finite");
        for k in 1..500 {
            let now = Duration::from_millis(4 * k);
            let Step::Drive(d) = p.step(now, &sample(2000.0), applied) else {
                panic!("drives");
            };
            applied = Duty::new(d).expect("finite");
        }
        let b = SpeedBounds::for_motor(0.0177, 0.0177, 0.075, &Limits::AT4125_15X8_6S);
        let cap = b.v_max(rpm_to_rad_s(2000.0)) / 22.0;
        assert!(
            (applied.get() - cap).abs() < 1e-6,
            "{} vs {cap}",
            applied.get()
        );
    }

    #[test]
    fn a_non_finite_output_is_not_recorded_and_asks_for_a_cutoff() {
        let (mut p, _) = program(f64::NAN);
        match p.step(Duration::ZERO, &sample(0.0), Duty::ZERO) {
            Step::Drive(d) => assert!(d.is_nan()),
            other => panic!("{other:?}"),
        }
        assert!(p.rec.t_s.is_empty());
        // No speed reading at all: the test stops and says why.
        let mut no_speed = sample(0.0);
        no_speed.esc_speed_rpm = None;
        assert!(matches!(
            p.step(Duration::ZERO, &no_speed, Duty::ZERO),
            Step::Abort(_)
        ));
    }
}
