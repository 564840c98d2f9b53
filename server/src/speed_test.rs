//! The speed test as the command line and the API ask for it: the request (controller,
//! gains, step, rate) with its bounds, the default input gain `b₀`, the controller built
//! from control's ADRC or PID, and the report (stand-driver's [`SpeedTestResult`] with the
//! gains it ran with). The test itself is stand-driver's [`SpeedTestProgram`] on the rig
//! runtime.
//!
//! [`SpeedTestProgram`]: stand_driver::program::SpeedTestProgram

use identify::params::ParamFile;
use serde::{Deserialize, Serialize};
use stand_driver::program::speed_test::MAX_DURATION_S;
use stand_driver::program::{SpeedTestResult, StepSpec};

use crate::bounds::Bound;
use crate::error::RequestError;
use crate::speed_loop::{self, SpeedController};

/// Which controller.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = SpeedController)]
pub enum ControllerKind {
    /// First-order linear ADRC.
    #[default]
    Adrc,
    /// PID.
    Pid,
}

impl ControllerKind {
    /// Its name for people (`ADRC`, `PID`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Adrc => "ADRC",
            Self::Pid => "PID",
        }
    }
}

/// Where the default ADRC input gain came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
pub enum B0Source {
    /// The request's own `adrc.b0`.
    #[serde(rename = "request")]
    Request,
    /// The motor constants of the current identified parameters.
    #[serde(rename = "identified")]
    Identified,
    /// The rig's description ([`crate::RigInfo::b0`]: the virtual rig's truth or the
    /// hardware's motor preset).
    #[serde(rename = "rig preset")]
    RigPreset,
}

/// The default ADRC input gain `b0 = K_t / (J R_a)` and where it came from.
///
/// With `u` the armature voltage, `J ω̇ = K_t (u − K_e ω)/R_a − load`, so the input gain of
/// the first-order speed plant is `K_t/(J R_a)` in (rad/s²)/V (the loop divides `u` by the
/// measured supply to get the duty, so the supply is not part of `b0`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DefaultB0 {
    /// Input gain, (rad/s²)/V.
    pub b0: f64,
    /// Where it came from ([`B0Source::Identified`] or [`B0Source::RigPreset`]).
    pub source: B0Source,
    /// Id of the identified parameter set it came from.
    pub params_id: Option<String>,
    /// Why the identified parameters were not used, when there are some or none at all.
    pub note: Option<String>,
}

/// The default `b0` for the rig with propeller `prop`: from the motor of the identified
/// parameters `params` (the entry of `prop`) when they give K_t, R_a and J, else `rig_b0`,
/// with a note saying why.
pub fn default_b0(params: Option<&ParamFile>, prop: &str, rig_b0: f64) -> DefaultB0 {
    let preset = |note: String| DefaultB0 {
        b0: rig_b0,
        source: B0Source::RigPreset,
        params_id: None,
        note: Some(note),
    };
    let Some(p) = params else {
        return preset("no identified parameters yet (POST /api/identify)".into());
    };
    let id = &p.id;
    let Some(entry) = p.propellers.get(prop) else {
        return preset(format!(
            "identified parameters {id} have no propeller {prop}"
        ));
    };
    let Some(motor) = &entry.motor else {
        return preset(format!(
            "identified parameters {id} have no motor constants for {prop} (a sweep's steady \
             states give no dynamics: no inertia J)"
        ));
    };
    match motor.speed_loop_b0() {
        Ok(b0) => DefaultB0 {
            b0,
            source: B0Source::Identified,
            params_id: Some(id.clone()),
            note: None,
        },
        Err(why) => preset(format!("identified parameters {id} have {why}")),
    }
}

/// The bounds of a speed test's numbers, each once (the check and the API description).
pub mod limits {
    use crate::bounds::Bound;
    use stand_driver::program::speed_test::MAX_DURATION_S;

    /// Observer bandwidth ω_o, rad/s.
    pub const OMEGA_O: Bound = Bound::left_open(0.0, 5000.0, "rad/s");
    /// Controller bandwidth ω_c, rad/s.
    pub const OMEGA_C: Bound = Bound::left_open(0.0, 1000.0, "rad/s");
    /// Input gain b₀, (rad/s²)/V.
    pub const B0: Bound = Bound::left_open(0.0, 100_000.0, "(rad/s²)/V");
    /// Proportional gain, V/(rad/s).
    pub const KP: Bound = Bound::closed(0.0, 10.0, "V/(rad/s)");
    /// Integral gain, V/rad.
    pub const KI: Bound = Bound::closed(0.0, 1000.0, "V/rad");
    /// Derivative gain, V/(rad/s²).
    pub const KD: Bound = Bound::closed(0.0, 1.0, "V/(rad/s²)");
    /// A step's speeds, r/min (the bench's own range is narrower: 90 % of its speed limit).
    pub const SPEED: Bound = Bound::closed(0.0, 30_000.0, "r/min");
    /// Time after the step, s.
    pub const HOLD: Bound = Bound::left_open(0.0, MAX_DURATION_S, "s");
    /// Spin-up time before the step, s.
    pub const PRE: Bound = Bound::closed(0.0, MAX_DURATION_S, "s");
    /// Loop rate, Hz.
    pub const RATE: Bound = Bound::closed(50.0, 1000.0, "Hz");
}

mod schemas {
    use super::limits::*;
    use utoipa::openapi::Object;

    pub fn omega_o() -> Object {
        OMEGA_O.schema("Observer bandwidth ω_o, rad/s (150)")
    }
    pub fn omega_c() -> Object {
        OMEGA_C.schema("Controller bandwidth ω_c, rad/s (30)")
    }
    pub fn b0() -> Object {
        B0.nullable_schema(
            "Input gain b₀, (rad/s²)/V (K_t/(J R_a) of the identified motor, else the rig's: GET /api/speed-tests/defaults)",
        )
    }
    pub fn order() -> Object {
        utoipa::openapi::schema::ObjectBuilder::new()
            .schema_type(utoipa::openapi::schema::Type::Integer)
            .enum_values(Some([1]))
            .description(Some("Observer order (only 1)"))
            .build()
    }
    pub fn kp() -> Object {
        KP.nullable_schema("Proportional gain, V/(rad/s) (ω_c/b₀ when left out)")
    }
    pub fn ki() -> Object {
        KI.nullable_schema("Integral gain, V/rad (k_p ω_c/3 when left out)")
    }
    pub fn kd() -> Object {
        KD.nullable_schema("Derivative gain, V/(rad/s²) (0)")
    }
    pub fn from_rpm() -> Object {
        SPEED.nullable_schema("Speed before the step, r/min (20 % of the bench's speed limit); at most 90 % of the bench's speed limit (422 above)")
    }
    pub fn to_rpm() -> Object {
        SPEED.nullable_schema("Speed after the step, r/min (45 % of the bench's speed limit); at most 90 % of it, and not from_rpm (422)")
    }
    pub fn hold_s() -> Object {
        HOLD.nullable_schema("Time after the step, s (2); pre_s + hold_s at most 30 s (422)")
    }
    pub fn pre_s() -> Object {
        PRE.nullable_schema("Time before the step (spin-up to from_rpm), s (1)")
    }
    pub fn rate_hz() -> Object {
        RATE.nullable_schema("Loop rate, Hz (the rig's: 500 virtual, 250 over a VESC UART)")
    }
}

/// ADRC gains; `b0` defaults to `K_t / (J R_a)` (see [`default_b0`]).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct AdrcGains {
    /// Observer bandwidth ω_o, rad/s, in (0, 5000].
    #[schema(schema_with = schemas::omega_o)]
    pub omega_o: f64,
    /// Controller bandwidth ω_c, rad/s, in (0, 1000].
    #[schema(schema_with = schemas::omega_c)]
    pub omega_c: f64,
    /// Input gain b₀, (rad/s²)/V, in (0, 100 000].
    #[schema(schema_with = schemas::b0)]
    pub b0: Option<f64>,
    /// Order (only 1).
    #[schema(schema_with = schemas::order)]
    pub order: u8,
}

impl Default for AdrcGains {
    fn default() -> Self {
        Self {
            omega_o: 150.0,
            omega_c: 30.0,
            b0: None,
            order: 1,
        }
    }
}

/// PID gains in SI (error in rad/s, output in V). A gain left out takes the bench's default
/// ([`PidGains::resolved`]).
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct PidGains {
    /// Proportional gain, V/(rad/s), in [0, 10].
    #[schema(schema_with = schemas::kp)]
    pub kp: Option<f64>,
    /// Integral gain, V/rad, in [0, 1000].
    #[schema(schema_with = schemas::ki)]
    pub ki: Option<f64>,
    /// Derivative gain, V/(rad/s²), in [0, 1].
    #[schema(schema_with = schemas::kd)]
    pub kd: Option<f64>,
}

/// The ADRC's default controller bandwidth, rad/s (also the PID defaults' bandwidth).
const DEFAULT_OMEGA_C: f64 = 30.0;

impl PidGains {
    /// The gains, those left out from the plant gain `b0`: a proportional gain that gives
    /// the ADRC's default bandwidth (`k_p = ω_c / b₀`) and an integral corner at ω_c/3
    /// (`k_i = k_p ω_c / 3`), no derivative.
    pub fn resolved(&self, b0: f64) -> (f64, f64, f64) {
        let kp = self.kp.unwrap_or(DEFAULT_OMEGA_C / b0);
        let ki = self.ki.unwrap_or(kp * DEFAULT_OMEGA_C / 3.0);
        (kp, ki, self.kd.unwrap_or(0.0))
    }
}

/// `POST /api/speed-tests` body (and `thrustlab speed-test`'s flags); every field may be
/// left out.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SpeedTestRequest {
    /// `adrc` or `pid`.
    pub controller: ControllerKind,
    /// ADRC gains.
    pub adrc: AdrcGains,
    /// PID gains.
    pub pid: PidGains,
    /// The step; what it leaves out is the bench's default ([`crate::RigInfo::default_step`]).
    pub step: StepRequest,
    /// Loop rate, Hz (50..=1000; the rig's default when omitted).
    #[schema(schema_with = schemas::rate_hz)]
    pub rate_hz: Option<f64>,
    /// Label for the run list.
    #[schema(schema_with = crate::bounds::label_schema)]
    pub label: Option<String>,
}

/// The step as a request gives it: each field left out is the bench's.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields, default)]
pub struct StepRequest {
    /// Speed before the step, r/min.
    #[schema(schema_with = schemas::from_rpm)]
    pub from_rpm: Option<f64>,
    /// Speed after the step, r/min.
    #[schema(schema_with = schemas::to_rpm)]
    pub to_rpm: Option<f64>,
    /// Time after the step, s.
    #[schema(schema_with = schemas::hold_s)]
    pub hold_s: Option<f64>,
    /// Time before the step (spin-up to `from_rpm`), s.
    #[schema(schema_with = schemas::pre_s)]
    pub pre_s: Option<f64>,
}

impl StepRequest {
    /// A request for exactly `s`.
    pub fn exactly(s: &StepSpec) -> Self {
        Self {
            from_rpm: Some(s.from_rpm),
            to_rpm: Some(s.to_rpm),
            hold_s: Some(s.hold_s),
            pre_s: Some(s.pre_s),
        }
    }
}

impl SpeedTestRequest {
    /// The step that runs: the request's, its gaps filled from the bench's `default`.
    pub fn step_or(&self, default: &StepSpec) -> StepSpec {
        let s = &self.step;
        StepSpec {
            from_rpm: s.from_rpm.unwrap_or(default.from_rpm),
            to_rpm: s.to_rpm.unwrap_or(default.to_rpm),
            hold_s: s.hold_s.unwrap_or(default.hold_s),
            pre_s: s.pre_s.unwrap_or(default.pre_s),
        }
    }

    /// Checks the request against a bench whose speed tests may go to `max_rpm`; the error
    /// names the field (`adrc.omega_o`, `step.to_rpm`…): outside its declared bounds, or
    /// (422) beyond this bench or not fitting the rest.
    pub fn validate(&self, max_rpm: f64, default_step: &StepSpec) -> Result<(), RequestError> {
        use limits::*;
        crate::bounds::check_label(self.label.as_deref())?;
        let a = &self.adrc;
        if a.order != 1 {
            return Err(RequestError::bounds(
                "adrc.order",
                format!("adrc.order: only 1 is supported, got {}", a.order),
            ));
        }
        OMEGA_O.check("adrc.omega_o", a.omega_o)?;
        OMEGA_C.check("adrc.omega_c", a.omega_c)?;
        B0.check_opt("adrc.b0", a.b0)?;
        let p = &self.pid;
        KP.check_opt("pid.kp", p.kp)?;
        KI.check_opt("pid.ki", p.ki)?;
        KD.check_opt("pid.kd", p.kd)?;
        let r = &self.step;
        SPEED.check_opt("step.from_rpm", r.from_rpm)?;
        SPEED.check_opt("step.to_rpm", r.to_rpm)?;
        HOLD.check_opt("step.hold_s", r.hold_s)?;
        PRE.check_opt("step.pre_s", r.pre_s)?;
        RATE.check_opt("rate_hz", self.rate_hz)?;
        let s = self.step_or(default_step);
        let bench = Bound::closed(
            0.0,
            max_rpm.round(),
            "r/min (this bench's speed-test range)",
        );
        for (name, v) in [("step.from_rpm", s.from_rpm), ("step.to_rpm", s.to_rpm)] {
            bench
                .check(name, v)
                .map_err(|e| RequestError::combination(name, e.message))?;
        }
        if s.from_rpm == s.to_rpm {
            return Err(RequestError::combination(
                "step.to_rpm",
                "step.to_rpm must differ from step.from_rpm",
            ));
        }
        if s.duration_s() > MAX_DURATION_S {
            return Err(RequestError::combination(
                "step.hold_s",
                format!(
                    "step.hold_s: step.pre_s + step.hold_s must be at most {MAX_DURATION_S} s, got {} s",
                    s.duration_s()
                ),
            ));
        }
        Ok(())
    }

    /// The gains this request runs with on a plant of default gain `b0`.
    pub fn gains(&self, b0: f64) -> Gains {
        match self.controller {
            ControllerKind::Adrc => Gains::Adrc {
                omega_o: self.adrc.omega_o,
                omega_c: self.adrc.omega_c,
                b0: self.adrc.b0.unwrap_or(b0),
                order: 1,
            },
            ControllerKind::Pid => {
                let (kp, ki, kd) = self.pid.resolved(b0);
                Gains::Pid { kp, ki, kd }
            }
        }
    }

    /// The controller of this request at `rate_hz`, with input gain `b0` when the request
    /// has none and output `0..=v_max` V; the error says which setting it refused.
    pub fn controller(
        &self,
        rate_hz: f64,
        b0: f64,
        v_max: f64,
    ) -> Result<Box<dyn SpeedController>, String> {
        let t = 1.0 / rate_hz;
        let built: Result<Box<dyn SpeedController>, _> = match self.gains(b0) {
            Gains::Adrc {
                omega_o,
                omega_c,
                b0,
                ..
            } => speed_loop::adrc(omega_o, omega_c, b0, t, v_max)
                .map(|c| Box::new(c) as Box<dyn SpeedController>),
            Gains::Pid { kp, ki, kd } => speed_loop::pid(kp, ki, kd, t, v_max)
                .map(|c| Box::new(c) as Box<dyn SpeedController>),
        };
        built.map_err(|e| format!("cannot build the speed controller: {e}"))
    }
}

/// The gains a test ran with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(tag = "controller", rename_all = "snake_case")]
pub enum Gains {
    /// First-order linear ADRC.
    Adrc {
        /// Observer bandwidth, rad/s.
        omega_o: f64,
        /// Controller bandwidth, rad/s.
        omega_c: f64,
        /// Input gain, (rad/s²)/V.
        b0: f64,
        /// Order.
        order: u8,
    },
    /// PID.
    Pid {
        /// V/(rad/s).
        kp: f64,
        /// V/rad.
        ki: f64,
        /// V/(rad/s²).
        kd: f64,
    },
}

/// A speed test's report: what `GET /api/speed-tests/{id}` returns as its `result` and
/// `thrustlab speed-test --json` prints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct SpeedTestReport {
    /// The run's id.
    pub run_id: String,
    /// The test.
    #[serde(flatten)]
    pub result: SpeedTestResult,
    /// The gains it ran with.
    pub gains: Gains,
    /// The default b₀ it was started with, (rad/s²)/V.
    pub b0_default: f64,
    /// Where that default came from.
    pub b0_default_source: B0Source,
    /// Where the b₀ it ran with came from (the request's, or the default's source).
    pub b0_source: B0Source,
    /// The parameter file of an identified default.
    pub b0_params_id: Option<String>,
    /// Why the identified parameters were not used, if they were not.
    pub b0_note: Option<String>,
}

impl SpeedTestReport {
    /// The report of `result`, a test of `req` started with default `b0`.
    pub fn new(
        run_id: &str,
        req: &SpeedTestRequest,
        result: SpeedTestResult,
        b0: &DefaultB0,
    ) -> Self {
        Self {
            run_id: run_id.to_owned(),
            result,
            gains: req.gains(b0.b0),
            b0_default: b0.b0,
            b0_default_source: b0.source,
            b0_source: if req.adrc.b0.is_some() && req.controller == ControllerKind::Adrc {
                B0Source::Request
            } else {
                b0.source
            },
            b0_params_id: b0.params_id.clone(),
            b0_note: b0.note.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_b0_takes_the_identified_motor_or_says_why_not() {
        use identify::fit::Estimate;
        use identify::params::{MotorConstants, PropellerParams};
        let rig = 1000.0;
        let none = default_b0(None, "15x8", rig);
        assert_eq!((none.b0, none.source), (rig, B0Source::RigPreset));
        let est = |v: f64| Estimate::new(v, v * 0.01, 10.0);
        let file = |motor: MotorConstants| {
            let prop = identify::propeller::Propeller::preset("15x8").expect("preset");
            let mut f = ParamFile::new("p1".into(), String::new(), "test".into());
            let k = est(prop.k_t);
            f.insert(PropellerParams::new(prop, k, None, Some(motor), Vec::new()));
            f
        };
        // R_a missing.
        let p = file(MotorConstants {
            k_t_nm_per_a: Some(est(0.02)),
            j_kg_m2: Some(est(1e-4)),
            ..MotorConstants::default()
        });
        let d = default_b0(Some(&p), "15x8", rig);
        assert_eq!(d.source, B0Source::RigPreset);
        assert!(
            d.note.as_deref().is_some_and(|n| n.contains("R_a")),
            "{d:?}"
        );
        let p = file(MotorConstants {
            k_t_nm_per_a: Some(est(0.02)),
            r_a_ohm: Some(est(0.1)),
            j_kg_m2: Some(est(1e-4)),
            ..MotorConstants::default()
        });
        let d = default_b0(Some(&p), "15x8", rig);
        assert_eq!(d.source, B0Source::Identified);
        assert_eq!(d.params_id.as_deref(), Some("p1"));
        assert!((d.b0 - 0.02 / (1e-4 * 0.1)).abs() < 1e-9, "{d:?}");
        // Another propeller's parameters are not used.
        assert_eq!(
            default_b0(Some(&p), "21x10", rig).source,
            B0Source::RigPreset
        );
    }

    #[test]
    fn requests_are_bounded_and_name_the_field() {
        let step = StepSpec::default_for(10_500.0);
        let err = |r: SpeedTestRequest| r.validate(9450.0, &step).expect_err("refused").message;
        assert!(SpeedTestRequest::default().validate(9450.0, &step).is_ok());
        let long = SpeedTestRequest {
            step: StepRequest {
                hold_s: Some(40.0),
                ..StepRequest::default()
            },
            ..SpeedTestRequest::default()
        };
        assert!(err(long).contains("step.hold_s"));
        let fast = SpeedTestRequest {
            rate_hz: Some(5000.0),
            ..SpeedTestRequest::default()
        };
        assert!(err(fast).contains("rate_hz"));
        for (pid, field) in [
            (
                PidGains {
                    ki: Some(1e308),
                    ..PidGains::default()
                },
                "pid.ki",
            ),
            (
                PidGains {
                    kd: Some(f64::INFINITY),
                    ..PidGains::default()
                },
                "pid.kd",
            ),
            (
                PidGains {
                    kp: Some(-1.0),
                    ..PidGains::default()
                },
                "pid.kp",
            ),
        ] {
            let r = SpeedTestRequest {
                controller: ControllerKind::Pid,
                pid,
                ..SpeedTestRequest::default()
            };
            assert!(err(r).starts_with(field));
        }
        let huge = SpeedTestRequest {
            adrc: AdrcGains {
                omega_o: 1e12,
                ..AdrcGains::default()
            },
            ..SpeedTestRequest::default()
        };
        assert!(err(huge).starts_with("adrc.omega_o"));
    }

    #[test]
    fn pid_defaults_follow_the_plant_gain() {
        let (kp, ki, kd) = PidGains::default().resolved(336.8);
        assert!((kp - 30.0 / 336.8).abs() < 1e-12);
        assert!((ki - kp * 10.0).abs() < 1e-12);
        assert_eq!(kd, 0.0);
        let (kp2, ..) = PidGains::default().resolved(167.0);
        assert!(
            kp2 > 2.0 * kp * 0.95,
            "a plant half as fast gets twice the gain"
        );
        let given = PidGains {
            kp: Some(0.5),
            ..PidGains::default()
        };
        assert_eq!(given.resolved(336.8).0, 0.5);
    }
}
