//! Duty-step transients from a thrustlab run's `raw.csv` (the rig board's samples).
//!
//! Every step of a sweep without a slew limit is a duty step: the command jumps between
//! two samples and the propeller spins up (or down) to the next operating point. Each
//! transient becomes one [`TimeSeries`] from the last sample at the old duty to the last
//! sample before the next change, with
//!
//! * the samples' own times: a row's `Time (s)` is when its request went out with the
//!   command, so the intervals are as unequal as the host made them (jitter, late cycles,
//!   readings whose reply was still on the wire make no row); the fit simulates each
//!   interval with its own length, and only a stall (an interval over five typical ones)
//!   cuts a transient;
//! * armature voltage `U_a = duty × V_bus`, the duty and the bus voltage of each sample
//!   held until the next sample (how the ESC's modulator applies a duty command);
//! * shaft speed from the optical tachometer (`Motor Optical Speed (RPM)`);
//! * **no** motor current (`current_a` left empty): the board logs the battery current,
//!   and the power balance `I_motor ≈ I_bat / duty` ignores the ESC's losses. On the
//!   virtual rig it matches the ESC's motor current within 0.5 % at steady state (15×8
//!   sweep: 2.983 A / 0.3 = 9.94 A against 9.95 A), but a real ESC's switching and
//!   conduction losses are not in it, and the board's current noise is divided by the duty
//!   (0.05 A becomes 0.5 A at 10 %); the ESC's own motor current is a 50 Hz
//!   sample-and-hold. So the fit uses ω alone, with R_a and K_e fixed
//!   from the steady-state fit ([`crate::fit::motor_fit::fit_mechanical`]).
//!
//! Transients the data cannot resolve are refused with the reason: slew-limited plans
//! (the duty ramps instead of stepping), speed readings that change too rarely during the
//! rise (sample rate too low, or a sample-and-hold channel), and speed quantised coarsely
//! compared with the size of the step.

use std::path::Path;

use crate::dataset::{TimeSeries, median_interval};
use crate::units::rpm_to_rad_s;

/// Distinct speed readings needed within the first 63 % of a rise. A channel held between
/// updates lags by half its update period; at τ/20 per update that lag is τ/40, which
/// biases J by about 2.5 %.
pub const MIN_READINGS_PER_TAU: usize = 20;
/// Speed quanta a step must span.
pub const MIN_QUANTA_PER_STEP: f64 = 50.0;
/// Duties below this release the ESC (no voltage is applied), fraction.
const MIN_DUTY: f64 = 0.02;

/// What a run's raw samples yield for the dynamic fit.
#[derive(Debug, Clone, PartialEq)]
pub enum Transients {
    /// Usable duty steps (speed only: `current_a` is empty), plus remarks on steps skipped.
    Steps {
        /// The transients.
        series: Vec<TimeSeries>,
        /// Why some steps were left out.
        notes: Vec<String>,
    },
    /// No step can be used, and why (with what would make them usable).
    Refused(String),
}

/// What to do to identify J, in the words of both front ends.
const IDENTIFY: &str = "to identify J, run an identification sweep that steps the duty (`thrustlab sweep --unslewed`, or “duty steps, no slew limit” on the Sweep page)";

/// One sample of the columns the transients need.
#[derive(Debug, Clone, Copy)]
struct Row {
    /// Line in the file (1 is the header).
    line: usize,
    t: f64,
    duty: f64,
    v_bus: f64,
    speed: Option<f64>,
}

fn column(headers: &csv::StringRecord, name: &str) -> Option<usize> {
    headers.iter().position(|h| h.trim() == name)
}

fn parse_cell(rec: &csv::StringRecord, col: usize) -> Option<f64> {
    rec.get(col)
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .and_then(|s| s.parse::<f64>().ok())
        .filter(|x| x.is_finite())
}

/// Reads `raw` (a run's `raw.csv`) and the plan in `run_json` (when given) and cuts the
/// duty-step transients. `Err` is a file that cannot be read or parsed (with file, line
/// and column); a run whose steps cannot resolve the dynamics is `Ok(Refused)`.
pub fn read_transients(
    raw: &Path,
    run_json: Option<&Path>,
) -> Result<Transients, super::ImportError> {
    if let Some(json) = run_json {
        let text = std::fs::read_to_string(json).map_err(super::io_err(json))?;
        let meta = serde_json::from_str::<serde_json::Value>(&text).unwrap_or_default();
        let plan = &meta["plan"];
        if plan["kind"].as_str() == Some("ramp") {
            return Ok(Transients::Refused(format!(
                "the plan is a continuous ramp: there are no duty steps; {IDENTIFY}"
            )));
        }
        if let Some(s) = plan["slew_per_s"].as_f64()
            && s > 0.0
        {
            return Ok(Transients::Refused(format!(
                "the plan limits the command slew to {s} per second: the steps are ramps, not duty steps, so the response mixes the ramp with the inertia; {IDENTIFY}"
            )));
        }
        // Format 2: a sweep ran at the bench's slew limit unless it was an identification
        // sweep.
        if meta["format_version"].as_u64() >= Some(2) && meta["unslewed"].as_bool() != Some(true) {
            let s = meta["limits"]["max_slew_per_s"].as_f64().unwrap_or(0.5);
            return Ok(Transients::Refused(format!(
                "the sweep ran at the bench's slew limit ({:.0} % of the command per second): its steps are ramps, not duty steps; {IDENTIFY}",
                100.0 * s
            )));
        }
    }
    let mut rd = csv::ReaderBuilder::new()
        .flexible(true)
        .from_path(raw)
        .map_err(|e| super::ImportError::Structure {
            file: raw.to_owned(),
            line: 0,
            message: format!("cannot read as CSV: {e}"),
        })?;
    let headers = rd
        .headers()
        .map_err(|e| super::ImportError::Structure {
            file: raw.to_owned(),
            line: 1,
            message: format!("bad header: {e}"),
        })?
        .clone();
    let need = |name: &str| {
        column(&headers, name).ok_or_else(|| super::ImportError::MissingColumn {
            file: raw.to_owned(),
            expected: format!("`{name}`"),
            found: headers.iter().collect::<Vec<_>>().join(", "),
        })
    };
    let (c_t, c_duty, c_v) = (
        need("Time (s)")?,
        need("ESC duty (%)")?,
        need("Voltage (V)")?,
    );
    let Some(c_w) = column(&headers, "Motor Optical Speed (RPM)") else {
        return Ok(Transients::Refused(
            "raw.csv has no `Motor Optical Speed (RPM)` column: the ESC's electrical speed is a 50 Hz sample-and-hold, too slow for the spin-up; fit an optical tachometer".to_owned(),
        ));
    };
    let mut rows = Vec::new();
    for (k, rec) in rd.records().enumerate() {
        let line = k + 2;
        let rec = rec.map_err(|e| super::ImportError::Structure {
            file: raw.to_owned(),
            line,
            message: format!("bad CSV record: {e}"),
        })?;
        let cell = |col: usize, what: &str| {
            parse_cell(&rec, col).ok_or_else(|| super::ImportError::Cell {
                file: raw.to_owned(),
                line,
                column: col + 1,
                header: headers.get(col).unwrap_or("").to_owned(),
                expected: what.to_owned(),
                found: rec.get(col).unwrap_or("").to_owned(),
            })
        };
        rows.push(Row {
            line,
            t: cell(c_t, "a time in s")?,
            duty: cell(c_duty, "a duty in %")? / 100.0,
            v_bus: cell(c_v, "a voltage in V")?,
            speed: parse_cell(&rec, c_w).map(rpm_to_rad_s),
        });
    }
    Ok(cut(&rows))
}

/// Splits the samples at the duty changes and keeps the transients that resolve J.
fn cut(rows: &[Row]) -> Transients {
    let changes: Vec<usize> = (1..rows.len())
        .filter(|&k| (rows[k].duty - rows[k - 1].duty).abs() > 1e-9)
        .collect();
    if changes.is_empty() {
        return Transients::Refused("the duty never changes in raw.csv".to_owned());
    }
    // A slew-limited command changes on consecutive samples.
    let ramps = changes.windows(2).filter(|w| w[1] == w[0] + 1).count();
    if ramps * 2 > changes.len() {
        return Transients::Refused(format!(
            "the duty changes on {ramps} consecutive sample pairs: the command is ramped (slew-limited), not stepped; {IDENTIFY}"
        ));
    }
    let mut series = Vec::new();
    let mut notes = Vec::new();
    let mut reasons = Vec::new();
    for (n, &k) in changes.iter().enumerate() {
        let end = changes.get(n + 1).copied().unwrap_or(rows.len());
        let seg = &rows[k - 1..end];
        let at = rows[k].t;
        match transient(seg) {
            Ok(s) => series.push(s),
            Err(why) => {
                notes.push(format!("duty step at t = {at:.3} s left out: {why}"));
                reasons.push(why);
            }
        }
    }
    if series.is_empty() {
        let why = reasons
            .iter()
            .find(|r| !r.contains("starts from rest") && !r.contains("releases"))
            .or(reasons.first())
            .cloned()
            .unwrap_or_default();
        return Transients::Refused(format!("no usable duty step in raw.csv ({why})"));
    }
    Transients::Steps { series, notes }
}

/// An interval longer than this many typical (median) ones is a stall: the transient is cut
/// there. Shorter unequal intervals (jitter, late cycles, readings that never came) are
/// simulated as they are, the command held: the ESC holds the last duty until the next
/// command. Four readings in a row missing (20 ms at 250 Hz) is no longer a loaded host but
/// a stalled one, and the longer the silence the likelier that the ESC or the runtime acted
/// on its own (a command timeout, a cutoff). Not 3: with one reading in ten missing (a
/// loaded host), two in a row, jittered, reach 3 intervals several times per transient.
const STALL: f64 = 5.0;

/// An interval before the duty change longer than this many typical ones may hide a reading
/// that never came, whose request carried either duty: the transient then starts at the
/// first sample of the new duty instead of the last of the old.
const MISSED: f64 = 1.5;

/// The part of `seg` before its first stall (an interval over [`STALL`] typical ones), and
/// that interval, s, with the typical one, if there is a stall.
fn until_stall(seg: &[Row]) -> (&[Row], Option<(f64, f64)>) {
    let t: Vec<f64> = seg.iter().map(|r| r.t).collect();
    let typical = median_interval(&t);
    match t.windows(2).position(|w| w[1] - w[0] > STALL * typical) {
        Some(k) => (&seg[..=k], Some((t[k + 1] - t[k], typical))),
        None => (seg, None),
    }
}

/// One transient (`seg` from the last sample at the old duty), or why it cannot resolve the
/// dynamics. Each sample's voltage is held until the next sample, whatever the interval.
fn transient(seg: &[Row]) -> Result<TimeSeries, String> {
    if seg.len() < 2 || seg[1].duty < MIN_DUTY || seg[0].duty < MIN_DUTY {
        return Err("the step releases or starts the ESC (no defined armature voltage)".to_owned());
    }
    if let Some(w) = seg.windows(2).find(|w| w[1].t <= w[0].t) {
        return Err(format!(
            "the time does not increase on line {} of raw.csv ({:.6} s after {:.6} s)",
            w[1].line, w[1].t, w[0].t
        ));
    }
    let (seg, stall) = until_stall(seg);
    let typical = median_interval(&seg.iter().map(|r| r.t).collect::<Vec<_>>());
    let seg = if seg.len() > 2 && seg[1].t - seg[0].t > MISSED * typical {
        &seg[1..]
    } else {
        seg
    };
    if seg.len() < 20 {
        return Err(match stall {
            Some((gap, typical)) => format!(
                "only {} samples before a stall of {:.1} ms ({:.1} times the usual interval)",
                seg.len(),
                gap * 1e3,
                gap / typical
            ),
            None => format!("only {} samples", seg.len()),
        });
    }
    let speed: Option<Vec<f64>> = seg.iter().map(|r| r.speed).collect();
    let Some(speed) = speed else {
        return Err("the optical speed is missing on some samples".to_owned());
    };
    if speed[0] <= 0.0 {
        return Err("the step starts from rest, below the tachometer's range".to_owned());
    }
    let tail = &speed[speed.len() * 9 / 10..];
    let w_end = tail.iter().sum::<f64>() / tail.len() as f64;
    let dw = w_end - speed[0];
    // Speed resolution: the smallest change between samples.
    let quantum = speed
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .filter(|d| *d > 1e-12)
        .fold(f64::INFINITY, f64::min);
    if !quantum.is_finite() || dw.abs() < MIN_QUANTA_PER_STEP * quantum {
        return Err(format!(
            "the speed is quantised too coarsely: steps of {:.2} r/min against a speed change of {:.1} r/min (need ≥ {MIN_QUANTA_PER_STEP:.0} quanta)",
            crate::units::rad_s_to_rpm(quantum),
            crate::units::rad_s_to_rpm(dw.abs())
        ));
    }
    // Readings within the first 63 % of the change: a held or slow channel has few (counted
    // by the changes of the reading, so missing rows do not count as held ones).
    let k63 = speed
        .iter()
        .position(|w| (w - speed[0]) / dw >= 0.632)
        .unwrap_or(speed.len() - 1);
    let readings = 1 + speed[..=k63]
        .windows(2)
        .filter(|w| (w[1] - w[0]).abs() > 1e-12)
        .count();
    if readings < MIN_READINGS_PER_TAU {
        return Err(format!(
            "the speed changes only {readings} times within the first time constant ({:.1} ms at a {:.3} ms sample period): the sample rate is too low, or the speed is held between updates; need ≥ {MIN_READINGS_PER_TAU} readings",
            (seg[k63].t - seg[0].t) * 1e3,
            typical * 1e3
        ));
    }
    Ok(TimeSeries {
        t_s: seg.iter().map(|r| r.t - seg[0].t).collect(),
        voltage_v: seg.iter().map(|r| r.duty * r.v_bus).collect(),
        current_a: Vec::new(),
        speed_rad_s: speed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(duty: impl Fn(usize) -> f64, speed: impl Fn(usize) -> f64, n: usize) -> Vec<Row> {
        (0..n)
            .map(|k| Row {
                line: k + 2,
                t: k as f64 * 1e-3,
                duty: duty(k),
                v_bus: 22.0,
                speed: Some(speed(k)),
            })
            .collect()
    }

    /// First-order spin-up from 100 to 200 rad/s with τ = 0.1 s after a step at sample 500.
    fn spin_up(k: usize) -> f64 {
        let t = (k as f64 - 500.0).max(0.0) * 1e-3;
        200.0 - 100.0 * (-t / 0.1).exp()
    }

    #[test]
    fn a_step_becomes_one_series_with_the_voltage_held() {
        let r = rows(|k| if k < 500 { 0.3 } else { 0.4 }, spin_up, 1500);
        let Transients::Steps { series, .. } = cut(&r) else {
            panic!("refused")
        };
        assert_eq!(series.len(), 1);
        let s = &series[0];
        assert_eq!(s.t_s.len(), 1001);
        assert!((s.voltage_v[0] - 6.6).abs() < 1e-9 && (s.voltage_v[1] - 8.8).abs() < 1e-9);
        assert!(s.current_a.is_empty());
    }

    #[test]
    fn a_stall_cuts_the_transient_there() {
        let mut r = rows(|k| if k < 500 { 0.3 } else { 0.4 }, spin_up, 1500);
        // The host stopped for 10 ms once, 300 samples into the step.
        for row in &mut r[800..] {
            row.t += 10e-3;
        }
        let Transients::Steps { series, .. } = cut(&r) else {
            panic!("refused")
        };
        assert_eq!(series[0].t_s.len(), 301, "the step up to the stall");
        // Too early in the step to leave a usable response: refused, saying why.
        for row in &mut r[505..] {
            row.t += 10e-3;
        }
        let Transients::Refused(why) = cut(&r) else {
            panic!("accepted")
        };
        assert!(why.contains("before a stall of 11.0 ms"), "{why}");
    }

    #[test]
    fn late_and_missing_readings_keep_their_own_times() {
        let mut r = rows(|k| if k < 500 { 0.3 } else { 0.4 }, spin_up, 1500);
        // Late cycles (up to 0.4 ms) and readings that never came, three of them in a row
        // once (a 4 ms interval): nothing is filled in, nothing cut.
        for (k, row) in r.iter_mut().enumerate() {
            row.t += 0.4e-3 * ((k * 7) % 5) as f64 / 4.0;
        }
        for k in [1100, 900, 602, 601, 600] {
            r.remove(k);
        }
        let Transients::Steps { series, .. } = cut(&r) else {
            panic!("refused")
        };
        let s = &series[0];
        assert_eq!(s.t_s.len(), 1001 - 5, "every reading, none made up");
        // From row 499, the last at the old duty: its time and the rows' own times after it.
        let kept: Vec<&Row> = r.iter().filter(|row| row.t >= r[499].t).collect();
        for (t, row) in s.t_s.iter().zip(&kept) {
            assert!((t - (row.t - r[499].t)).abs() < 1e-12);
        }
        assert!(
            (s.t_s[101] - s.t_s[100] - 4e-3).abs() < 0.5e-3,
            "the gap is kept"
        );
        assert!((s.voltage_v[0] - 6.6).abs() < 1e-9 && (s.voltage_v[1] - 8.8).abs() < 1e-9);
    }

    #[test]
    fn a_reading_missing_at_the_change_starts_the_series_at_the_new_duty() {
        let mut r = rows(|k| if k < 500 { 0.3 } else { 0.4 }, spin_up, 1500);
        // The request after row 498 carried 0.3 or 0.4: which, the rows cannot tell.
        r.remove(499);
        let Transients::Steps { series, .. } = cut(&r) else {
            panic!("refused")
        };
        let s = &series[0];
        assert_eq!(s.t_s.len(), 1000, "from row 500 on");
        assert!((s.voltage_v[0] - 8.8).abs() < 1e-9);
        assert!((s.speed_rad_s[0] - spin_up(500)).abs() < 1e-12);
    }

    #[test]
    fn a_time_that_goes_back_is_named_by_its_line() {
        let mut r = rows(|k| if k < 500 { 0.3 } else { 0.4 }, spin_up, 1500);
        r[700].t = r[699].t;
        let Transients::Refused(why) = cut(&r) else {
            panic!("accepted")
        };
        assert!(why.contains("line 702"), "{why}");
    }

    #[test]
    fn ramped_commands_are_refused() {
        let r = rows(
            |k| 0.3 + 0.1 * ((k as f64 - 500.0) / 100.0).clamp(0.0, 1.0),
            spin_up,
            1500,
        );
        let Transients::Refused(why) = cut(&r) else {
            panic!("accepted a ramp")
        };
        assert!(why.contains("slew"), "{why}");
    }

    #[test]
    fn held_and_coarse_speeds_are_refused() {
        // 50 Hz sample-and-hold.
        let held = rows(
            |k| if k < 500 { 0.3 } else { 0.4 },
            |k| spin_up(k / 20 * 20),
            1500,
        );
        let Transients::Refused(why) = cut(&held) else {
            panic!("accepted a held speed")
        };
        assert!(why.contains("sample rate"), "{why}");
        // 5 rad/s quanta on a 100 rad/s step.
        let coarse = rows(
            |k| if k < 500 { 0.3 } else { 0.4 },
            |k| (spin_up(k) / 5.0).round() * 5.0,
            1500,
        );
        let Transients::Refused(why) = cut(&coarse) else {
            panic!("accepted a coarse speed")
        };
        assert!(why.contains("quantised"), "{why}");
    }
}
