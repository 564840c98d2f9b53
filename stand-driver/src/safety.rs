//! Safety limits and the latched cutoff, as a sans-IO state machine.
//!
//! [`SafetyMonitor`] never reads the clock and never touches a link: the rig runtime
//! ([`crate::runtime`]) passes the time (seconds on any monotonic scale) into every call,
//! feeds it every reading with [`SafetyMonitor::observe`], trips it for the reasons only the
//! runtime can see ([`SafetyMonitor::trip`]: a lost link, a panic, a lapsed lease, a
//! non-finite command) and sends what [`SafetyMonitor::output`] says. It is the one latch
//! of the workspace.
//!
//! ```text
//!   Disarmed ──arm()──▶ Armed ──disarm()──▶ Disarmed
//!      │                  │
//!      └──── any limit, link silence, estop() ───▶ Cutoff (latched) ──clear()──▶ Disarmed
//! ```
//!
//! Commands are a [`Duty`] (duty for a VESC, `(µs − 1000)/1000` for a PWM rig): the monitor
//! only knows that `0` means "motor stopped". While not armed, or once cut off, every
//! command it outputs is zero. A cutoff is latched: it outlives the
//! condition that caused it and only an explicit [`SafetyMonitor::clear`] leaves it, into
//! `Disarmed`, so the motor never restarts by itself.

use serde::{Deserialize, Serialize};

use crate::command::{Duty, SlewLimit};

/// The limits a sweep or a live session runs under. All SI (°C for temperature).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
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
    /// Largest change of the demand per second (duty, or the normalised throttle), for
    /// every command path; a plan may lower it, only an identification sweep may ask to
    /// go without it.
    pub max_slew_per_s: f64,
}

impl Default for Limits {
    /// The limits of the `15x8` bench (AT4125 on 6S), the default preset.
    fn default() -> Self {
        Self::AT4125_15X8_6S
    }
}

impl Limits {
    /// The T-Motor AT4125 540KV with an APC 15×8 on 6S. Reasons, against the maker's own
    /// test table (`shared/data/tmotor-at4125-540kv-apc-15x8.csv`, highest point: 100 %
    /// throttle, 72.77 A battery current, 8879 r/min, 1.344 N·m, 5537 gf = 54.3 N):
    pub const AT4125_15X8_6S: Self = Self {
        // The maker ran the motor at 72.77 A in its own test (the bench model draws 73 A at
        // full duty): a full-throttle sweep must pass; 80 A is 10 % above it.
        max_current_a: 80.0,
        // 6S at 3.0 V per cell: below this a LiPo is being damaged.
        min_voltage_v: 18.0,
        // 6S at 4.35 V per cell (a high-voltage LiPo, full): more is the wrong pack or
        // regeneration into a full one.
        max_voltage_v: 26.1,
        // 8879 r/min at full throttle in the table; 18 % above it, far below the 12 000
        // r/min the motor would reach unloaded (propeller thrown).
        max_speed_rpm: 10_500.0,
        // 54.3 N at full throttle; 20 % above it.
        max_thrust_n: 65.0,
        // 1.344 N·m of propeller torque at full throttle, plus the J dω/dt of
        // acceleration the slew limit allows (J V s / K_e = 7.0e-4 · 22.2 · 0.5 / 0.0177
        // = 0.44 N·m): 1.78 N·m, under 2.0.
        max_torque_nm: 2.0,
        // Motor case: well below the 120–150 °C at which hobby-motor enamel and magnets
        // suffer.
        max_temperature_c: 90.0,
        // The bench model reads ≈ 12 m/s² RMS at 8600 r/min with a balanced propeller; five
        // times that is a loose or damaged propeller.
        max_vibration_m_s2: 60.0,
        // The rig board's throttle watchdog default (docs/rig-protocol.md).
        link_timeout_s: 0.5,
        // Full range in 2 s: the torque of acceleration stays under the torque limit
        // (above), and the inrush current of a step never happens.
        max_slew_per_s: 0.5,
    };

    /// The T-Motor U8 KV100 with a 21×10 on 12S. Reasons, against the U8 KV100
    /// dynamometer grids (`shared/data/u8-kv100-dyno`: current set-points to 50 A, torque
    /// to 3.17 N·m at 24 V and 3.38 N·m at 36 V) and the bench model (full throttle on
    /// 44.4 V: ≈ 4300 r/min, 52 N, 1.7 N·m, ≈ 20 A from the battery):
    pub const U8_21X10_12S: Self = Self {
        // The dyno drove the motor to 50 A of phase current; the battery current is lower
        // than the motor current at part throttle, and twice the full-throttle draw.
        max_current_a: 40.0,
        // 12S at 3.0 V per cell.
        min_voltage_v: 36.0,
        // 12S at 4.35 V per cell.
        max_voltage_v: 52.2,
        // The no-load speed at a full high-voltage pack (52.2 V × 100 r/min/V) plus 5 %.
        max_speed_rpm: 5_500.0,
        // 52 N at full throttle (C_th 2.84e-6 N/(r/min)² at 4300 r/min); a third above it.
        max_thrust_n: 70.0,
        // Below the 3.17 N·m the dyno applied at 24 V; 1.7 N·m of propeller torque at full
        // throttle plus J V s / K_e = 3.0e-3 · 44.4 · 0.5 / 0.0955 = 0.70 N·m of
        // acceleration at the slew limit: 2.4 N·m.
        max_torque_nm: 3.0,
        // As for the 15×8.
        max_temperature_c: 90.0,
        // As for the 15×8.
        max_vibration_m_s2: 60.0,
        // The rig board's throttle watchdog default.
        link_timeout_s: 0.5,
        // Full range in 2 s (the torque budget above).
        max_slew_per_s: 0.5,
    };

    /// Limits for a named propeller preset of the virtual and real benches (`15x8`:
    /// [`Limits::AT4125_15X8_6S`], `21x10`: [`Limits::U8_21X10_12S`]).
    pub fn for_preset(name: &str) -> Option<Self> {
        match name {
            "15x8" => Some(Self::AT4125_15X8_6S),
            "21x10" => Some(Self::U8_21X10_12S),
            _ => None,
        }
    }

    /// The slew limit in force.
    pub fn slew(&self) -> SlewLimit {
        SlewLimit::per_second(self.max_slew_per_s).unwrap_or(SlewLimit::PerSecond(0.5))
    }

    /// Every limit: its field, its name in words, its unit and which way is tighter.
    pub const FIELDS: [LimitField; 10] = [
        LimitField::upper("max_current_a", "Battery current", "A"),
        LimitField::lower("min_voltage_v", "Battery voltage, lowest", "V"),
        LimitField::upper("max_voltage_v", "Battery voltage, highest", "V"),
        LimitField::upper("max_speed_rpm", "Speed", "r/min"),
        LimitField::upper("max_thrust_n", "Thrust", "N"),
        LimitField::upper("max_torque_nm", "Torque", "N·m"),
        LimitField::upper("max_temperature_c", "Temperature", "°C"),
        LimitField::upper("max_vibration_m_s2", "Vibration", "m/s²"),
        LimitField::upper("link_timeout_s", "Telemetry silence", "s"),
        LimitField::upper(
            "max_slew_per_s",
            "Command slew (fraction of full range)",
            "1/s",
        ),
    ];

    /// The value of the limit `field` (one of [`Limits::FIELDS`]).
    pub fn get(&self, field: &str) -> Option<f64> {
        Some(match field {
            "max_current_a" => self.max_current_a,
            "min_voltage_v" => self.min_voltage_v,
            "max_voltage_v" => self.max_voltage_v,
            "max_speed_rpm" => self.max_speed_rpm,
            "max_thrust_n" => self.max_thrust_n,
            "max_torque_nm" => self.max_torque_nm,
            "max_temperature_c" => self.max_temperature_c,
            "max_vibration_m_s2" => self.max_vibration_m_s2,
            "link_timeout_s" => self.link_timeout_s,
            "max_slew_per_s" => self.max_slew_per_s,
            _ => return None,
        })
    }

    /// Checks that these limits may replace the `bench`'s: every value finite and above
    /// zero, and each at least as tight as the bench's (a maximum no higher, the lowest
    /// voltage no lower, and still below the highest). A user may tighten a bench's
    /// limits, never loosen them.
    pub fn within(&self, bench: &Limits) -> Result<(), LimitError> {
        for f in Self::FIELDS {
            let (v, b) = (
                self.get(f.field).unwrap_or(f64::NAN),
                bench.get(f.field).unwrap_or(f64::NAN),
            );
            let err = |message: String| LimitError {
                field: f.field,
                message,
            };
            if !(v.is_finite() && v > 0.0) {
                return Err(err(format!(
                    "{} must be a number above 0 {}, got {v}",
                    f.name, f.unit
                )));
            }
            if f.lower_bound && v < b {
                return Err(err(format!(
                    "{} {v} {u} is below this bench's {b} {u}: a limit may only be tightened (raise it to {b} {u} or more)",
                    f.name,
                    u = f.unit
                )));
            }
            if !f.lower_bound && v > b {
                return Err(err(format!(
                    "{} {v} {u} is above this bench's {b} {u}: a limit may only be tightened (lower it to {b} {u} or less)",
                    f.name,
                    u = f.unit
                )));
            }
        }
        if self.min_voltage_v >= self.max_voltage_v {
            return Err(LimitError {
                field: "min_voltage_v",
                message: format!(
                    "the lowest battery voltage {} V must stay below the highest, {} V",
                    self.min_voltage_v, self.max_voltage_v
                ),
            });
        }
        Ok(())
    }
}

/// One field of [`Limits`], described for people.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, utoipa::ToSchema)]
pub struct LimitField {
    /// The field's name in [`Limits`] (and in JSON).
    pub field: &'static str,
    /// What it limits, in words.
    pub name: &'static str,
    /// Its unit.
    pub unit: &'static str,
    /// True for a lowest value (tighter is higher), false for a highest (tighter is lower).
    pub lower_bound: bool,
}

impl LimitField {
    const fn upper(field: &'static str, name: &'static str, unit: &'static str) -> Self {
        Self {
            field,
            name,
            unit,
            lower_bound: false,
        }
    }

    const fn lower(field: &'static str, name: &'static str, unit: &'static str) -> Self {
        Self {
            field,
            name,
            unit,
            lower_bound: true,
        }
    }
}

/// Why limits were refused: the field at fault and what is wrong with it, with units.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct LimitError {
    /// The field of [`Limits`] at fault.
    pub field: &'static str,
    /// What is wrong, in words with the unit.
    pub message: String,
}

/// Why the motor was cut.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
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
    /// The link failed, or no telemetry came for [`Limits::link_timeout_s`] while armed
    /// (the value is the silence, s).
    LinkLost,
    /// The ESC reported a fault (the value is its fault code).
    EscFault,
    /// An operator pressed the emergency stop.
    EmergencyStop,
    /// The controlling client went silent for longer than its lease (the value is the
    /// silence, s).
    LeaseLapsed,
    /// A program asked for a command that is not a finite number.
    NonFiniteCommand,
    /// A program or the stand's code panicked.
    Panic,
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
            Self::LinkLost | Self::LeaseLapsed => "s",
            Self::EscFault | Self::EmergencyStop | Self::NonFiniteCommand | Self::Panic => "",
        }
    }
}

impl CutoffReason {
    /// The quantity in words, capitalised, for messages ("Torque", "Battery current").
    pub fn quantity(self) -> &'static str {
        match self {
            Self::OverCurrent => "Battery current",
            Self::UnderVoltage | Self::OverVoltage => "Battery voltage",
            Self::OverSpeed => "Speed",
            Self::OverThrust => "Thrust",
            Self::OverTorque => "Torque",
            Self::OverTemperature => "Temperature",
            Self::Vibration => "Vibration",
            Self::LinkLost => "Link to the stand",
            Self::EscFault => "ESC",
            Self::EmergencyStop => "Emergency stop",
            Self::LeaseLapsed => "Control lease",
            Self::NonFiniteCommand => "Command",
            Self::Panic => "Software",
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
            Self::LinkLost => "link lost",
            Self::EscFault => "ESC fault",
            Self::EmergencyStop => "emergency stop",
            Self::LeaseLapsed => "lease lapsed",
            Self::NonFiniteCommand => "non-finite command",
            Self::Panic => "panic",
        })
    }
}

/// A latched cutoff: what tripped, the offending value, the limit, and when. Serialised
/// with its `unit` and its `message` in words as well (read back without them).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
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

/// The JSON of a [`Cutoff`] as [`Cutoff`]'s `Serialize` writes it: its schema in API
/// descriptions.
#[derive(utoipa::ToSchema)]
#[schema(as = Cutoff)]
#[allow(dead_code)]
struct CutoffJson {
    /// What tripped.
    reason: CutoffReason,
    /// The value that crossed the limit, in `unit`.
    value: f64,
    /// The limit it crossed, in `unit`.
    limit: f64,
    /// The unit of `value` and `limit` (empty for a count or a code).
    unit: String,
    /// Time of the trip, s, on the rig runtime's clock.
    at_s: f64,
    /// It in words, with the units and the limit.
    message: String,
}

impl utoipa::PartialSchema for Cutoff {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        <CutoffJson as utoipa::PartialSchema>::schema()
    }
}

impl utoipa::ToSchema for Cutoff {
    fn name() -> std::borrow::Cow<'static, str> {
        <CutoffJson as utoipa::ToSchema>::name()
    }

    fn schemas(
        schemas: &mut Vec<(
            String,
            utoipa::openapi::RefOr<utoipa::openapi::schema::Schema>,
        )>,
    ) {
        <CutoffJson as utoipa::ToSchema>::schemas(schemas);
    }
}

impl Serialize for Cutoff {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let mut st = s.serialize_struct("Cutoff", 6)?;
        st.serialize_field("reason", &self.reason)?;
        st.serialize_field("value", &self.value)?;
        st.serialize_field("limit", &self.limit)?;
        st.serialize_field("unit", self.reason.unit())?;
        st.serialize_field("at_s", &self.at_s)?;
        st.serialize_field("message", &self.to_string())?;
        st.end()
    }
}

impl std::fmt::Display for Cutoff {
    /// In words for people, with units and the limit: "Torque 5.68 N·m exceeded the
    /// 3.00 N·m limit of this bench".
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let unit = self.reason.unit();
        let q = self.reason.quantity();
        let (v, l) = (self.value, self.limit);
        match self.reason {
            CutoffReason::EmergencyStop => write!(f, "Emergency stop pressed"),
            CutoffReason::EscFault => write!(
                f,
                "The ESC reported fault {} ({})",
                v,
                crate::protocol::vesc::FaultCode::from_u8(v as u8).description()
            ),
            CutoffReason::LinkLost => write!(
                f,
                "The link to the stand was lost (no reading for {v:.2} s; the limit is {l:.2} s): check the cable and the power"
            ),
            CutoffReason::LeaseLapsed => write!(
                f,
                "The controlling client was silent for {v:.1} s (its lease is {l:.1} s): the motor was stopped"
            ),
            CutoffReason::NonFiniteCommand => write!(
                f,
                "The controller asked for a command that is not a number: check its gains"
            ),
            CutoffReason::Panic => write!(
                f,
                "An internal error stopped the motor (a bug: please report it)"
            ),
            CutoffReason::UnderVoltage => write!(
                f,
                "{q} {v:.2} {unit} fell below the {l:.2} {unit} limit of this bench"
            ),
            _ => write!(
                f,
                "{q} {v:.2} {unit} exceeded the {l:.2} {unit} limit of this bench"
            ),
        }
    }
}

/// The monitor's state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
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
    demand: Duty,
    last_telemetry_s: Option<f64>,
    armed_at_s: f64,
}

impl SafetyMonitor {
    /// A disarmed monitor with these limits.
    pub fn new(limits: Limits) -> Self {
        Self {
            limits,
            state: SafetyState::Disarmed,
            demand: Duty::ZERO,
            last_telemetry_s: None,
            armed_at_s: 0.0,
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
                self.demand = Duty::ZERO;
                Ok(())
            }
        }
    }

    /// Disarms (the output becomes zero). A latched cutoff stays latched.
    pub fn disarm(&mut self) {
        if self.state == SafetyState::Armed {
            self.state = SafetyState::Disarmed;
        }
        self.demand = Duty::ZERO;
    }

    /// Clears a latched cutoff into `Disarmed` (never straight back to spinning).
    pub fn clear(&mut self) {
        if let SafetyState::Cutoff(_) = self.state {
            self.state = SafetyState::Disarmed;
        }
        self.demand = Duty::ZERO;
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
        self.demand = Duty::ZERO;
    }

    /// The operator's emergency stop: latches [`CutoffReason::EmergencyStop`].
    pub fn estop(&mut self, now_s: f64) {
        self.trip(now_s, CutoffReason::EmergencyStop, 0.0, 0.0);
    }

    /// Sets the requested demand. It only reaches the output while armed.
    pub fn set_demand(&mut self, demand: Duty) {
        self.demand = demand;
    }

    /// The command to apply now: the demand while armed, zero otherwise.
    pub fn output(&self) -> Duty {
        if self.is_armed() {
            self.demand
        } else {
            Duty::ZERO
        }
    }

    /// Replaces the limits (another bench was mounted, or the user tightened them: the
    /// runtime checks [`Limits::within`] first); the state is kept.
    pub fn set_limits(&mut self, limits: Limits) {
        self.limits = limits;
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

    /// How long the telemetry has been silent at `now_s` (since arming when nothing came).
    pub fn silent_for(&self, now_s: f64) -> f64 {
        now_s - self.last_telemetry_s.unwrap_or(self.armed_at_s)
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
                CutoffReason::LinkLost,
                silent,
                self.limits.link_timeout_s,
            );
            return self.cutoff();
        }
        None
    }
}
