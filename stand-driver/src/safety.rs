//! Safety limits and the latched cutoff, as a sans-IO state machine.
//!
//! [`SafetyMonitor`] never reads the clock and never touches a link: the driver passes the
//! time (seconds on any monotonic scale) into every call, feeds it every piece of
//! telemetry with [`SafetyMonitor::observe`], asks it for the command to transmit with
//! [`SafetyMonitor::poll_transmit`] and sleeps until [`SafetyMonitor::poll_timeout`].
//!
//! ```text
//!   Disarmed ──arm()──▶ Armed ──disarm()──▶ Disarmed
//!      │                  │
//!      └──── any limit, link silence, estop() ───▶ Cutoff (latched) ──clear()──▶ Disarmed
//! ```
//!
//! Commands are a normalised demand in `0..=1` (duty for a VESC, `(µs − 1000)/1000` for a
//! PWM rig): the monitor only knows that `0` means "motor stopped". While not armed, or
//! once cut off, every command it outputs is zero. A cutoff is latched: it outlives the
//! condition that caused it and only an explicit [`SafetyMonitor::clear`] leaves it, into
//! `Disarmed`, so the motor never restarts by itself.

use serde::{Deserialize, Serialize};

/// The limits a sweep or a live session runs under. All SI (°C for temperature).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Limits {
    /// Largest battery (input) current, A (absolute value). The motor-side current is
    /// limited by the ESC itself, which reports a fault when it is exceeded.
    pub max_current_a: f64,
    /// Lowest bus voltage while armed, V (a sagging battery).
    pub min_voltage_v: f64,
    /// Highest bus voltage, V (regeneration, wrong pack).
    pub max_voltage_v: f64,
    /// Highest shaft speed, r/min.
    pub max_speed_rpm: f64,
    /// Largest thrust, N (absolute value).
    pub max_thrust_n: f64,
    /// Largest torque, N·m (absolute value).
    pub max_torque_nm: f64,
    /// Highest motor or ESC temperature, °C.
    pub max_temperature_c: f64,
    /// Largest vibration, m/s².
    pub max_vibration_m_s2: f64,
    /// Longest silence of the telemetry while armed before the motor is cut, s.
    pub link_timeout_s: f64,
    /// Longest gap between two commands toward the ESC while armed, s (the ESC's own
    /// watchdog, 1 s on a VESC, must never see a silent host).
    pub heartbeat_period_s: f64,
}

impl Default for Limits {
    /// The limits of the `15x8` bench (AT4125 on 6S), the default preset.
    fn default() -> Self {
        Self {
            max_current_a: 70.0,
            min_voltage_v: 18.0,
            max_voltage_v: 26.0,
            max_speed_rpm: 10_500.0,
            max_thrust_n: 75.0,
            max_torque_nm: 2.0,
            max_temperature_c: 90.0,
            max_vibration_m_s2: 60.0,
            link_timeout_s: 0.5,
            heartbeat_period_s: 0.2,
        }
    }
}

impl Limits {
    /// Limits for a named propeller preset of the virtual and real benches:
    ///
    /// * `15x8`: AT4125 540 KV on 6S (22.2 V): full throttle is ≈ 8900 r/min, 55 N,
    ///   1.35 N·m, ≈ 60 A; cells 3.0–4.35 V.
    /// * `21x10`: U8 KV100 on 12S (44.4 V): ≈ 4300 r/min, 50 N, 1.7 N·m, ≈ 20 A.
    pub fn for_preset(name: &str) -> Option<Self> {
        match name {
            "15x8" => Some(Self::default()),
            "21x10" => Some(Self {
                max_current_a: 40.0,
                min_voltage_v: 36.0,
                max_voltage_v: 52.2,
                max_speed_rpm: 5_500.0,
                max_thrust_n: 90.0,
                max_torque_nm: 3.0,
                ..Self::default()
            }),
            _ => None,
        }
    }
}

/// Why the motor was cut.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CutoffReason {
    /// Current above [`Limits::max_current_a`].
    OverCurrent,
    /// Bus voltage below [`Limits::min_voltage_v`] while armed.
    UnderVoltage,
    /// Bus voltage above [`Limits::max_voltage_v`].
    OverVoltage,
    /// Speed above [`Limits::max_speed_rpm`].
    OverSpeed,
    /// Thrust above [`Limits::max_thrust_n`].
    OverThrust,
    /// Torque above [`Limits::max_torque_nm`].
    OverTorque,
    /// Temperature above [`Limits::max_temperature_c`].
    OverTemperature,
    /// Vibration above [`Limits::max_vibration_m_s2`].
    Vibration,
    /// No telemetry for [`Limits::link_timeout_s`] while armed.
    LinkSilent,
    /// The ESC reported a fault (the value is its fault code).
    EscFault,
    /// An operator pressed the emergency stop.
    EmergencyStop,
}

impl CutoffReason {
    /// The unit of [`Cutoff::value`] and [`Cutoff::limit`] for this reason.
    pub fn unit(self) -> &'static str {
        match self {
            Self::OverCurrent => "A",
            Self::UnderVoltage | Self::OverVoltage => "V",
            Self::OverSpeed => "r/min",
            Self::OverThrust => "N",
            Self::OverTorque => "N·m",
            Self::OverTemperature => "°C",
            Self::Vibration => "m/s²",
            Self::LinkSilent => "s",
            Self::EscFault | Self::EmergencyStop => "",
        }
    }
}

impl std::fmt::Display for CutoffReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::OverCurrent => "over current",
            Self::UnderVoltage => "under voltage",
            Self::OverVoltage => "over voltage",
            Self::OverSpeed => "over speed",
            Self::OverThrust => "over thrust",
            Self::OverTorque => "over torque",
            Self::OverTemperature => "over temperature",
            Self::Vibration => "vibration",
            Self::LinkSilent => "telemetry link silent",
            Self::EscFault => "ESC fault",
            Self::EmergencyStop => "emergency stop",
        })
    }
}

/// A latched cutoff: what tripped, the offending value, the limit, and when.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Cutoff {
    /// What tripped.
    pub reason: CutoffReason,
    /// The value that crossed the limit (unit: [`CutoffReason::unit`]).
    pub value: f64,
    /// The limit it crossed.
    pub limit: f64,
    /// Time of the trip, s, on the caller's clock.
    pub at_s: f64,
}

impl std::fmt::Display for Cutoff {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let unit = self.reason.unit();
        match self.reason {
            CutoffReason::EmergencyStop => write!(f, "emergency stop at t = {:.3} s", self.at_s),
            CutoffReason::EscFault => {
                write!(f, "ESC fault code {} at t = {:.3} s", self.value, self.at_s)
            }
            _ => write!(
                f,
                "{}: {:.3} {unit} against a limit of {:.3} {unit} at t = {:.3} s",
                self.reason, self.value, self.limit, self.at_s
            ),
        }
    }
}

/// The monitor's state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "state", rename_all = "snake_case")]
pub enum SafetyState {
    /// Motor stopped; commands are forced to zero. The initial state.
    Disarmed,
    /// Commands pass through.
    Armed,
    /// Latched cutoff; commands are forced to zero until [`SafetyMonitor::clear`].
    Cutoff(Cutoff),
}

/// One set of readings, from any source (rig board sample or ESC values). Absent channels
/// are not checked.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Telemetry {
    /// Current, A (battery or motor side).
    pub current_a: Option<f64>,
    /// Bus voltage, V.
    pub voltage_v: Option<f64>,
    /// Shaft speed, r/min.
    pub speed_rpm: Option<f64>,
    /// Thrust, N.
    pub thrust_n: Option<f64>,
    /// Torque, N·m.
    pub torque_nm: Option<f64>,
    /// Temperature, °C.
    pub temperature_c: Option<f64>,
    /// Vibration, m/s².
    pub vibration_m_s2: Option<f64>,
    /// ESC fault code, `0` = no fault.
    pub esc_fault: Option<u8>,
}

/// Why [`SafetyMonitor::arm`] refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ArmError {
    /// A cutoff is latched; clear it first.
    #[error("cannot arm: a cutoff is latched ({0}); clear it first")]
    CutoffLatched(Cutoff),
}

/// The safety state machine (see the module docs).
#[derive(Debug, Clone)]
pub struct SafetyMonitor {
    limits: Limits,
    state: SafetyState,
    demand: f64,
    last_telemetry_s: Option<f64>,
    armed_at_s: f64,
    last_sent: Option<(f64, f64)>,
}

impl SafetyMonitor {
    /// A disarmed monitor with these limits.
    pub fn new(limits: Limits) -> Self {
        Self {
            limits,
            state: SafetyState::Disarmed,
            demand: 0.0,
            last_telemetry_s: None,
            armed_at_s: 0.0,
            last_sent: None,
        }
    }

    /// The limits in force.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// The current state.
    pub fn state(&self) -> SafetyState {
        self.state
    }

    /// Whether commands pass through.
    pub fn is_armed(&self) -> bool {
        self.state == SafetyState::Armed
    }

    /// The latched cutoff, if any.
    pub fn cutoff(&self) -> Option<Cutoff> {
        match self.state {
            SafetyState::Cutoff(c) => Some(c),
            _ => None,
        }
    }

    /// Arms: from now on commands pass through. Refused while a cutoff is latched. The
    /// link-silence clock starts at `now_s`. The demand starts at zero.
    pub fn arm(&mut self, now_s: f64) -> Result<(), ArmError> {
        match self.state {
            SafetyState::Cutoff(c) => Err(ArmError::CutoffLatched(c)),
            SafetyState::Armed => Ok(()),
            SafetyState::Disarmed => {
                self.state = SafetyState::Armed;
                self.armed_at_s = now_s;
                self.demand = 0.0;
                Ok(())
            }
        }
    }

    /// Disarms (the output becomes zero). A latched cutoff stays latched.
    pub fn disarm(&mut self) {
        if self.state == SafetyState::Armed {
            self.state = SafetyState::Disarmed;
        }
        self.demand = 0.0;
    }

    /// Clears a latched cutoff into `Disarmed` (never straight back to spinning).
    pub fn clear(&mut self) {
        if let SafetyState::Cutoff(_) = self.state {
            self.state = SafetyState::Disarmed;
        }
        self.demand = 0.0;
    }

    /// Latches a cutoff for an outside reason (emergency stop, a lost ESC link...). The
    /// first cutoff wins: a second trip does not overwrite it.
    pub fn trip(&mut self, now_s: f64, reason: CutoffReason, value: f64, limit: f64) {
        if self.cutoff().is_none() {
            self.state = SafetyState::Cutoff(Cutoff {
                reason,
                value,
                limit,
                at_s: now_s,
            });
        }
        self.demand = 0.0;
    }

    /// The operator's emergency stop: latches [`CutoffReason::EmergencyStop`].
    pub fn estop(&mut self, now_s: f64) {
        self.trip(now_s, CutoffReason::EmergencyStop, 0.0, 0.0);
    }

    /// Sets the requested demand (`0..=1`, clamped; NaN counts as zero). It only reaches the
    /// output while armed.
    pub fn set_demand(&mut self, demand: f64) {
        self.demand = if demand.is_nan() {
            0.0
        } else {
            demand.clamp(0.0, 1.0)
        };
    }

    /// The command to apply now: the demand while armed, zero otherwise.
    pub fn output(&self) -> f64 {
        if self.is_armed() { self.demand } else { 0.0 }
    }

    /// Checks one set of readings against the limits; it also counts as a sign of life of
    /// the telemetry link. Returns the cutoff if this observation tripped one.
    pub fn observe(&mut self, now_s: f64, t: &Telemetry) -> Option<Cutoff> {
        self.last_telemetry_s = Some(now_s);
        self.check(now_s, t)
    }

    /// Checks readings against the limits without counting them as a sign of life of the
    /// telemetry link (e.g. the ESC's values, when the rig board is the watched link).
    pub fn check(&mut self, now_s: f64, t: &Telemetry) -> Option<Cutoff> {
        if self.cutoff().is_some() {
            return None;
        }
        let l = self.limits;
        let armed = self.is_armed();
        let mut checks: Vec<(CutoffReason, Option<f64>, f64, bool)> = vec![
            (
                CutoffReason::OverCurrent,
                t.current_a.map(f64::abs),
                l.max_current_a,
                true,
            ),
            (
                CutoffReason::OverVoltage,
                t.voltage_v,
                l.max_voltage_v,
                true,
            ),
            (
                CutoffReason::OverSpeed,
                t.speed_rpm.map(f64::abs),
                l.max_speed_rpm,
                true,
            ),
            (
                CutoffReason::OverThrust,
                t.thrust_n.map(f64::abs),
                l.max_thrust_n,
                true,
            ),
            (
                CutoffReason::OverTorque,
                t.torque_nm.map(f64::abs),
                l.max_torque_nm,
                true,
            ),
            (
                CutoffReason::OverTemperature,
                t.temperature_c,
                l.max_temperature_c,
                true,
            ),
            (
                CutoffReason::Vibration,
                t.vibration_m_s2.map(f64::abs),
                l.max_vibration_m_s2,
                true,
            ),
        ];
        // A low bus voltage only matters while the motor may draw from it (a disarmed
        // bench with its pack unplugged reads 0 V).
        if armed {
            checks.push((
                CutoffReason::UnderVoltage,
                t.voltage_v,
                l.min_voltage_v,
                false,
            ));
        }
        for (reason, value, limit, upper) in checks {
            let Some(v) = value else { continue };
            // NaN never passes a limit check: a sensor that reads NaN is broken.
            let ok = if upper { v <= limit } else { v >= limit };
            if !ok {
                self.trip(now_s, reason, v, limit);
                return self.cutoff();
            }
        }
        if let Some(code) = t.esc_fault
            && code != 0
        {
            self.trip(now_s, CutoffReason::EscFault, f64::from(code), 0.0);
            return self.cutoff();
        }
        None
    }

    /// Advances the timers: trips on link silence while armed. Returns the cutoff if it
    /// tripped now.
    pub fn poll(&mut self, now_s: f64) -> Option<Cutoff> {
        if !self.is_armed() {
            return None;
        }
        let since = self
            .last_telemetry_s
            .map_or(self.armed_at_s, |t| t.max(self.armed_at_s));
        let silent = now_s - since;
        if silent > self.limits.link_timeout_s {
            self.trip(
                now_s,
                CutoffReason::LinkSilent,
                silent,
                self.limits.link_timeout_s,
            );
            return self.cutoff();
        }
        None
    }

    /// The command to transmit now, if one is due: when the output changed since the last
    /// transmission, when nothing was sent yet, or when the heartbeat period has elapsed
    /// (in every state: repeating zero keeps the ESC's watchdog quiet too). Runs
    /// [`SafetyMonitor::poll`] first, so a link-silence trip yields a zero at once. The
    /// returned value is recorded as sent at `now_s`.
    pub fn poll_transmit(&mut self, now_s: f64) -> Option<f64> {
        self.poll(now_s);
        let out = self.output();
        let due = match self.last_sent {
            None => true,
            Some((at, value)) => value != out || now_s - at >= self.limits.heartbeat_period_s,
        };
        if due {
            self.last_sent = Some((now_s, out));
            Some(out)
        } else {
            None
        }
    }

    /// Records a command transmitted outside [`SafetyMonitor::poll_transmit`] (e.g. an
    /// `ALIVE`), which also resets the heartbeat timer.
    pub fn note_transmit(&mut self, now_s: f64, value: f64) {
        self.last_sent = Some((now_s, value));
    }

    /// The latest time by which the driver must call [`SafetyMonitor::poll_transmit`]
    /// again: the next heartbeat, or the link-silence deadline while armed.
    pub fn poll_timeout(&self) -> Option<f64> {
        let heartbeat = self
            .last_sent
            .map(|(at, _)| at + self.limits.heartbeat_period_s);
        let silence = if self.is_armed() {
            let since = self
                .last_telemetry_s
                .map_or(self.armed_at_s, |t| t.max(self.armed_at_s));
            Some(since + self.limits.link_timeout_s)
        } else {
            None
        };
        match (heartbeat, silence) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }
}
