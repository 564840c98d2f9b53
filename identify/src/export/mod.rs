//! Exports: the identified constants in the files flight stacks and simulators read, each
//! number with a comment saying where it came from (which run, which fit, which unit
//! conversion). One module per target, each mapping the common [`Basis`] to its own names
//! and file format:
//!
//! * [`px4`]: a QGroundControl `.params` file (`THR_MDL_FAC`, `MPC_THR_HOVER`);
//! * [`ardupilot`]: a Mission Planner / MAVProxy `.param` file (`MOT_THST_EXPO`,
//!   `MOT_SPIN_MIN`, `MOT_SPIN_MAX`, `MOT_THST_HOVER`);
//! * [`gazebo`]: the elements of the Gazebo multicopter motor model plugin
//!   (`motorConstant`, `momentConstant`, `timeConstantUp/Down`, `maxRotVelocity`);
//! * [`rotorpy`]: a Python dict of RotorPy's rotor and motor parameters (`k_eta`, `k_m`,
//!   `tau_m`, rotor speed limits);
//! * [`pybullet`]: the `<properties>` attributes of a gym-pybullet-drones URDF (`kf`, `km`,
//!   `prop_radius`, `thrust2weight`).
//!
//! The conventions each target documents, and where, are in `docs/exports.md`.
//!
//! Inputs: the parameter file ([`Source::from_params`], the one place that reads it), the
//! run the throttle curve and the speed range come from (a [`Dataset`] of per-step means),
//! and the vehicle's mass and rotor count for the hover values. What cannot be computed
//! from them is listed in [`Export::missing`] with the reason, and said in the file.

pub mod ardupilot;
pub mod gazebo;
pub mod px4;
pub mod pybullet;
pub mod rotorpy;

use std::fmt::Write as _;
use std::path::Path;

use serde::Serialize;

use crate::dataset::Dataset;
use crate::fit::Estimate;
use crate::fit::motor_fit::{MotorFitOptions, fit_motor};
use crate::fit::propeller_fit::fit_propeller;
use crate::fit::throttle::{ThrottleCurve, command_series, fit_curve, spin_start};
use crate::motor::MotorParams;
use crate::params::PropellerParams;
use crate::propeller::Propeller;
use crate::units::{G0, rad_s_to_rpm};

/// A file format to export to. Serialised as its [`Target::name`], the word the command
/// line and the API take.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Target {
    /// PX4, as QGroundControl loads a parameter file.
    Px4,
    /// ArduPilot, as Mission Planner and MAVProxy load a parameter file.
    ArduPilot,
    /// The Gazebo multicopter motor model plugin (SDF elements).
    Gazebo,
    /// RotorPy's vehicle parameters (a Python dict).
    RotorPy,
    /// gym-pybullet-drones' URDF `<properties>`.
    PyBullet,
}

impl Target {
    /// Every target, in the order of the command line's help.
    pub const ALL: [Target; 5] = [
        Target::Px4,
        Target::ArduPilot,
        Target::Gazebo,
        Target::RotorPy,
        Target::PyBullet,
    ];

    /// The name on the command line and in the API: `px4`, `ardupilot`, `gazebo`,
    /// `rotorpy`, `pybullet`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Px4 => "px4",
            Self::ArduPilot => "ardupilot",
            Self::Gazebo => "gazebo",
            Self::RotorPy => "rotorpy",
            Self::PyBullet => "pybullet",
        }
    }

    /// The target's name as its users write it.
    pub fn title(self) -> &'static str {
        match self {
            Self::Px4 => "PX4",
            Self::ArduPilot => "ArduPilot",
            Self::Gazebo => "Gazebo motor model",
            Self::RotorPy => "RotorPy",
            Self::PyBullet => "gym-pybullet-drones",
        }
    }

    /// The file extension its tools expect.
    pub fn extension(self) -> &'static str {
        match self {
            Self::Px4 => "params",
            Self::ArduPilot => "param",
            Self::Gazebo => "sdf",
            Self::RotorPy => "py",
            Self::PyBullet => "urdf",
        }
    }
}

impl std::str::FromStr for Target {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|t| t.name().eq_ignore_ascii_case(s.trim()))
            .ok_or_else(|| {
                format!(
                    "unknown export format `{s}` (formats: {})",
                    Self::ALL.map(Target::name).join(", ")
                )
            })
    }
}

/// The vehicle the rotor is for: what the hover values need.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Vehicle {
    /// Take-off mass, kg.
    pub mass_kg: f64,
    /// Number of rotors (all alike).
    pub rotors: u32,
}

impl Vehicle {
    /// Hover thrust per rotor, N.
    pub fn hover_thrust_per_rotor_n(&self) -> f64 {
        self.mass_kg * G0 / f64::from(self.rotors)
    }
}

/// What the constants are: the propeller, the motor when identified, and where they came
/// from.
#[derive(Debug, Clone, PartialEq)]
pub struct Source {
    /// The propeller (SI constants).
    pub propeller: Propeller,
    /// The motor, when its model is complete (R_a, K_e and J identified).
    pub motor: Option<MotorParams>,
    /// Why the motor is missing, when the parameter file says.
    pub motor_missing: Option<String>,
    /// The data the constants were identified from.
    pub sources: Vec<String>,
    /// The parameter file, for the header.
    pub file: Option<String>,
}

impl Source {
    /// The constants of one propeller of a parameter file (`path` only names it in the
    /// headers).
    pub fn from_params(p: &PropellerParams, path: Option<&Path>) -> Self {
        let model = p
            .motor
            .as_ref()
            .map(|m| m.model())
            .unwrap_or_else(|| Err("the parameter file holds no motor constants".to_owned()));
        Self {
            propeller: p.propeller.clone(),
            motor_missing: model.as_ref().err().cloned(),
            motor: model.ok(),
            sources: p.sources.clone(),
            file: path.map(|p| p.display().to_string()),
        }
    }

    fn described(&self) -> String {
        let from = if self.sources.is_empty() {
            String::new()
        } else {
            format!(", identified from {}", self.sources.join(", "))
        };
        match &self.file {
            Some(f) => format!("{f}{from}"),
            None => format!("the identified parameters{from}"),
        }
    }
}

/// Why nothing could be exported.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ExportError {
    /// The vehicle makes no sense.
    #[error("{0}")]
    Vehicle(String),
    /// The target needs data that are not there.
    #[error("nothing to write for {target}: {why}")]
    Empty {
        /// The target's name.
        target: &'static str,
        /// What is missing, and how to get it.
        why: String,
    },
}

/// One number written to a file.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Value {
    /// Its name in the target, e.g. `THR_MDL_FAC`.
    pub key: String,
    /// The number, in the target's unit.
    pub value: f64,
    /// The target's unit (`1` for dimensionless).
    pub unit: String,
    /// Where it came from (run, fit, conversion), in words.
    pub origin: String,
}

/// A number a target has but this export could not give, and why.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Missing {
    /// Its name in the target.
    pub key: String,
    /// Why it is missing and what would give it.
    pub why: String,
}

/// An export: the file's text and what is in it.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Export {
    /// The target.
    pub target: Target,
    /// A file name for it, e.g. `15x8.params`.
    pub file_name: String,
    /// The file's content.
    pub text: String,
    /// The numbers written.
    pub values: Vec<Value>,
    /// The numbers the target has that could not be given.
    pub missing: Vec<Missing>,
    /// Things the user should know (a value clamped to the target's range, a vehicle that
    /// cannot hover).
    pub warnings: Vec<String>,
}

/// What an export is made of.
#[derive(Debug, Clone, Copy)]
pub struct ExportInput<'a> {
    /// The identified constants.
    pub source: &'a Source,
    /// The run (per-step means) for the throttle curve and the speed range.
    pub run: Option<&'a Dataset>,
    /// The vehicle, for the hover values.
    pub vehicle: Option<Vehicle>,
}

/// A derived number with its origin, or why it could not be derived.
pub type Derived = Result<(f64, String), String>;

/// Everything the targets share, computed once from an [`ExportInput`].
#[derive(Debug, Clone)]
pub struct Basis {
    /// The propeller.
    pub propeller: Propeller,
    /// Where the constants came from, in words.
    pub constants_from: String,
    /// Where the run is, when there is one.
    pub run: Option<String>,
    /// The PX4 curve (over the whole command range).
    pub px4_curve: Result<ThrottleCurve, String>,
    /// ArduPilot's `MOT_SPIN_MIN` and `MOT_SPIN_MAX`, with their origins.
    pub spin: Result<SpinRange, String>,
    /// The ArduPilot curve (between spin min and max).
    pub ardupilot_curve: Result<ThrottleCurve, String>,
    /// The vehicle.
    pub vehicle: Option<Vehicle>,
    /// Top rotor speed, rad/s.
    pub max_speed_rad_s: Derived,
    /// Mechanical time constant of the rotor speed at the operating point, s (driven and
    /// braked: a duty-driven ESC brakes as hard as it drives).
    pub time_constant_s: Derived,
    /// The same when the ESC lets the rotor coast down (no active braking), s.
    pub coast_time_constant_s: Option<f64>,
    /// Remarks on how the run compares with the parameter file.
    pub notes: Vec<String>,
}

/// ArduPilot's `MOT_SPIN_MIN` and `MOT_SPIN_MAX`, each with its origin.
pub type SpinRange = ((f64, String), (f64, String));

/// ArduPilot's default `MOT_SPIN_MAX`: where thrust saturates, in the output range.
pub const ARDUPILOT_SPIN_MAX: f64 = 0.95;

fn estimate(e: &Estimate, digits: usize) -> String {
    format!(
        "{v:.d$} ± {s:.d$} (95 % CI {lo:.d$} … {hi:.d$})",
        v = e.value,
        s = e.std_err,
        lo = e.ci95[0],
        hi = e.ci95[1],
        d = digits
    )
}

fn curve_origin(c: &ThrottleCurve, run: &str, model: &str) -> String {
    format!(
        "least squares of {model} on the {} steps of {run} with a command in {:.2}…{:.2}: f = {}, T at the top = {:.2} N, RMSE {:.3} N",
        c.n,
        c.range[0],
        c.range[1],
        estimate(&c.factor, 3),
        c.thrust_at_top_n.value,
        c.rmse_n
    )
}

impl Basis {
    /// Derives what the targets need from `input`.
    pub fn new(input: &ExportInput<'_>) -> Self {
        let src = input.source;
        let p = &src.propeller;
        let run = input.run.map(|ds| ds.meta.source.clone());
        let no_run =
            || "needs the run's thrust against command: give the run (--run RUN_DIR)".to_owned();
        let mut notes = Vec::new();
        let series = input.run.map(command_series);
        let px4_curve = match &series {
            None => Err(no_run()),
            Some((u, t)) => fit_curve(u, t, (0.0, 1.0)).map_err(|e| {
                format!("the run has no usable thrust against command ({e}): it needs at least three steps with a duty or throttle command")
            }),
        };
        let spin = match input.run {
            None => Err(no_run()),
            Some(ds) => match spin_start(ds) {
                (Some(turned), stopped) => {
                    let why = match stopped {
                        Some(s) => format!(
                            "the lowest command of the run at which the motor turned (at {s:.3} it stood still)"
                        ),
                        None => format!(
                            "the lowest command of the run, at which the motor already turned: thrust starts lower; sweep from a lower command to find where ({})",
                            ds.meta.source
                        ),
                    };
                    Ok((
                        (turned, why),
                        (
                            ARDUPILOT_SPIN_MAX,
                            "ArduPilot's default: the range MOT_THST_EXPO was fitted over ends here (the ESC's duty saturates near 95 %)".to_owned(),
                        ),
                    ))
                }
                (None, _) => Err("the motor did not turn at any command of the run".to_owned()),
            },
        };
        let ardupilot_curve = match (&series, &spin) {
            (Some((u, t)), Ok(((lo, _), (hi, _)))) => fit_curve(u, t, (*lo, *hi)).map_err(|e| {
                format!("the run has too few steps between MOT_SPIN_MIN and MOT_SPIN_MAX ({e})")
            }),
            (_, Err(e)) => Err(e.clone()),
            (None, _) => Err(no_run()),
        };
        // The run's own fit, to say how well it agrees with the parameter file.
        if let Some(ds) = input.run
            && let Ok(f) = fit_propeller(ds, None)
        {
            let rel = f.thrust.k.value / p.k_t - 1.0;
            if rel.abs() > 0.05 {
                notes.push(format!(
                    "the run's own k_T differs by {:+.1} % from the parameter file's: is it the same propeller?",
                    100.0 * rel
                ));
            }
        }
        let max_speed_rad_s = max_speed(src, input.run);
        let (time_constant_s, coast_time_constant_s) =
            time_constants(src, input, max_speed_rad_s.as_ref().ok().map(|m| m.0));
        Self {
            propeller: p.clone(),
            constants_from: src.described(),
            run,
            px4_curve,
            spin,
            ardupilot_curve,
            vehicle: input.vehicle,
            max_speed_rad_s,
            time_constant_s,
            coast_time_constant_s,
            notes,
        }
    }

    /// The rotor radius, half the diameter.
    pub fn radius(&self) -> Derived {
        Ok((
            self.propeller.diameter_m / 2.0,
            "half the propeller's diameter".to_owned(),
        ))
    }

    /// The origin of the thrust constant.
    pub fn k_t_origin(&self) -> String {
        format!(
            "k_T = C_th·(30/π)² with C_th = {:.5e} N/(r/min)² from {}",
            self.propeller.c_th_rpm(),
            self.constants_from
        )
    }

    /// The origin of the torque constant.
    pub fn k_q_origin(&self) -> String {
        format!(
            "k_Q = C_q·(30/π)² with C_q = {:.5e} N·m/(r/min)² from {}",
            self.propeller.c_q_rpm(),
            self.constants_from
        )
    }

    /// The hover thrust per rotor over the thrust of `curve` at its top, with its origin.
    pub fn hover_fraction(&self, curve: &Result<ThrottleCurve, String>, top: &str) -> Derived {
        let v = self.vehicle.ok_or(
            "needs the vehicle: give its take-off mass and rotor count (--mass-kg, --rotors)",
        )?;
        let c = curve.as_ref().map_err(Clone::clone)?;
        let t_h = v.hover_thrust_per_rotor_n();
        let top_n = c.thrust_at_top_n.value;
        let frac = t_h / top_n;
        if !(frac > 0.0 && frac < 1.0) {
            return Err(format!(
                "the vehicle cannot hover: {:.2} kg on {} rotors needs {t_h:.2} N per rotor, the rotor gives {top_n:.2} N at {top}",
                v.mass_kg, v.rotors
            ));
        }
        Ok((
            frac,
            format!(
                "hover thrust per rotor m·g/N = {:.3} kg × {G0} m/s² / {} = {t_h:.3} N over the curve's {top_n:.3} N at {top}",
                v.mass_kg, v.rotors
            ),
        ))
    }
}

/// The top rotor speed: the identified motor's steady state at the run's battery voltage
/// and full command when both are known, else the fastest step of the run.
fn max_speed(src: &Source, run: Option<&Dataset>) -> Derived {
    let ds =
        run.ok_or("needs the run: the speed range comes from it (--run RUN_DIR)".to_owned())?;
    let top = ds
        .points
        .iter()
        .max_by(|a, b| a.speed_rad_s.total_cmp(&b.speed_rad_s))
        .ok_or("the run has no steps")?;
    let measured = top.speed_rad_s;
    let at = top
        .command()
        .map_or_else(String::new, |u| format!(" at command {u:.2}"));
    if let (Some(m), Some(v), Some(u)) = (&src.motor, top.battery_voltage_v, top.command())
        && u < 0.999
    {
        let (w, _) = m.steady_state(v, src.propeller.k_q);
        if w > measured {
            return Ok((
                w,
                format!(
                    "steady state of the identified motor (R_a = {:.4} Ω, K_e = {:.5} V·s/rad) at full command and the run's {v:.2} V, with k_Q of the propeller; the fastest step of the run reached {:.0} r/min{at}",
                    m.r_a,
                    m.k_e,
                    rad_s_to_rpm(measured)
                ),
            ));
        }
    }
    Ok((
        measured,
        format!(
            "the fastest step of {} ({:.0} r/min{at}); at full command the rotor may turn faster",
            ds.meta.source,
            rad_s_to_rpm(measured)
        ),
    ))
}

/// The small-signal time constant of the rotor speed at the operating point ω₀ (hover when
/// the vehicle is known, else half the top speed): `τ = J / (K_t K_e/R_a + B + 2 k_Q ω₀)`
/// with the ESC holding the duty (it drives and brakes through the winding), and
/// `J / (B + 2 k_Q ω₀)` when it lets the rotor coast.
fn time_constants(
    src: &Source,
    input: &ExportInput<'_>,
    max_speed: Option<f64>,
) -> (Derived, Option<f64>) {
    let Some(m) = &src.motor else {
        let mut why = format!(
            "needs the rotor's inertia J and the motor's R_a and K_e: {}",
            src.motor_missing
                .as_deref()
                .unwrap_or("the parameter file does not hold them")
        );
        if let Some(ds) = input.run {
            let fit = fit_motor(ds, &MotorFitOptions::for_dataset(ds));
            let reasons: Vec<String> = fit
                .not_identifiable
                .iter()
                .filter(|n| ["j", "r_a", "k_e"].contains(&n.parameter.as_str()))
                .map(|n| {
                    format!(
                        "{}: {}",
                        crate::fit::motor_fit::symbol(&n.parameter),
                        n.reason
                    )
                })
                .collect();
            if !reasons.is_empty() {
                why.push_str(&format!("; from the run: {}", reasons.join("; ")));
            }
        } else {
            why.push_str("; give the run to see why (--run RUN_DIR)");
        }
        return (Err(why), None);
    };
    let k_q = src.propeller.k_q;
    let (omega, at) = match (input.vehicle, max_speed) {
        (Some(v), _) => {
            let w = src.propeller.speed_for_thrust(v.hover_thrust_per_rotor_n());
            (w, format!("hover ({:.0} r/min)", rad_s_to_rpm(w)))
        }
        (None, Some(top)) => (
            0.5 * top,
            format!(
                "half the top speed ({:.0} r/min; give the vehicle for hover)",
                rad_s_to_rpm(0.5 * top)
            ),
        ),
        (None, None) => {
            return (
                Err(
                    "needs an operating speed: give the vehicle (--mass-kg, --rotors) or the run"
                        .to_owned(),
                ),
                None,
            );
        }
    };
    let electrical = m.k_t * m.k_e / m.r_a;
    let drag = m.b + 2.0 * k_q * omega;
    let tau = m.j / (electrical + drag);
    (
        Ok((
            tau,
            format!(
                "τ = J/(K_t·K_e/R_a + B + 2·k_Q·ω₀) at {at} with J = {:.3e} kg·m², K_t = K_e = {:.5} V·s/rad, R_a = {:.4} Ω, B = {:.2e} N·m·s/rad from {}",
                m.j,
                m.k_e,
                m.r_a,
                m.b,
                src.described()
            ),
        )),
        Some(m.j / drag),
    )
}

/// Builds `target`'s export of `input`.
pub fn export(target: Target, input: &ExportInput<'_>) -> Result<Export, ExportError> {
    if let Some(v) = input.vehicle
        && !(v.mass_kg > 0.0 && v.mass_kg.is_finite() && v.rotors > 0)
    {
        return Err(ExportError::Vehicle(format!(
            "the vehicle needs a positive mass and at least one rotor (got {} kg, {} rotors)",
            v.mass_kg, v.rotors
        )));
    }
    let b = Basis::new(input);
    let (values, missing, warnings) = match target {
        Target::Px4 => px4::values(&b),
        Target::ArduPilot => ardupilot::values(&b),
        Target::Gazebo => gazebo::values(&b),
        Target::RotorPy => rotorpy::values(&b),
        Target::PyBullet => pybullet::values(&b),
    };
    if values.is_empty() {
        return Err(ExportError::Empty {
            target: target.title(),
            why: missing
                .iter()
                .map(|m| format!("{}: {}", m.key, m.why))
                .collect::<Vec<_>>()
                .join("; "),
        });
    }
    let header = header(target, &b, &values, &missing, &warnings);
    let text = match target {
        Target::Px4 => px4::render(&header, &values),
        Target::ArduPilot => ardupilot::render(&header, &values),
        Target::Gazebo => gazebo::render(&header, &values),
        Target::RotorPy => rotorpy::render(&header, &values),
        Target::PyBullet => pybullet::render(&header, &values),
    };
    Ok(Export {
        target,
        file_name: format!("{}.{}", file_stem(&b.propeller.name), target.extension()),
        text,
        values,
        missing,
        warnings,
    })
}

/// Every target's export of `input` that has something to write.
pub fn export_all(input: &ExportInput<'_>) -> Vec<Result<Export, ExportError>> {
    Target::ALL.iter().map(|t| export(*t, input)).collect()
}

/// A propeller name as a file stem (letters, digits, `.`, `-`, `_`).
fn file_stem(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_alphanumeric() || matches!(c, '.' | '-' | '_') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() {
        "thrustlab".to_owned()
    } else {
        s
    }
}

/// The comment lines every file starts with (without comment markers): what, from what,
/// each value's origin, what is missing and why.
fn header(
    target: Target,
    b: &Basis,
    values: &[Value],
    missing: &[Missing],
    warnings: &[String],
) -> Vec<String> {
    let p = &b.propeller;
    let mut h = vec![
        format!(
            "thrustlab {} export for {}: propeller {} (D = {:.4} m, pitch {:.4} m)",
            env!("CARGO_PKG_VERSION"),
            target.title(),
            p.name,
            p.diameter_m,
            p.pitch_m
        ),
        format!("constants from {}", b.constants_from),
    ];
    if let Some(r) = &b.run {
        h.push(format!("run (per-step means) {r}"));
    }
    if let Some(v) = b.vehicle {
        h.push(format!(
            "vehicle {:.3} kg on {} rotors",
            v.mass_kg, v.rotors
        ));
    }
    h.push(String::new());
    for v in values {
        let unit = if v.unit == "1" {
            String::new()
        } else {
            format!(" {}", v.unit)
        };
        let mut line = String::new();
        let _ = write!(line, "{} = {}{unit}: {}", v.key, number(v.value), v.origin);
        h.push(line);
    }
    for m in missing {
        h.push(format!("{} not written: {}", m.key, m.why));
    }
    for w in warnings.iter().chain(&b.notes) {
        h.push(format!("warning: {w}"));
    }
    h
}

/// A number with seven significant digits, in the shortest plain form.
pub(crate) fn number(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e6).contains(&a) {
        format!("{v:.6e}")
    } else {
        let s = format!("{v:.7}");
        let s = s.trim_end_matches('0');
        s.trim_end_matches('.').to_owned()
    }
}

/// `v` clamped to `range`, with a warning naming `key` when it had to be.
pub(crate) fn clamp(key: &str, v: f64, range: (f64, f64), warnings: &mut Vec<String>) -> f64 {
    let c = v.clamp(range.0, range.1);
    if c != v {
        warnings.push(format!(
            "{key}: the fit gives {v:.4}, outside the {}…{} the target accepts; {c} written",
            range.0, range.1
        ));
    }
    c
}

/// Pushes `key` as a value or a missing entry.
pub(crate) fn push(
    key: &str,
    unit: &str,
    d: Derived,
    values: &mut Vec<Value>,
    missing: &mut Vec<Missing>,
) {
    match d {
        Ok((value, origin)) => values.push(Value {
            key: key.to_owned(),
            value,
            unit: unit.to_owned(),
            origin,
        }),
        Err(why) => missing.push(Missing {
            key: key.to_owned(),
            why,
        }),
    }
}

/// What [`px4::values`] and the other targets return: values, missing, warnings.
pub(crate) type Mapped = (Vec<Value>, Vec<Missing>, Vec<String>);

/// `header` as `#` comment lines (an empty line as a lone `#`).
pub(crate) fn hash_comments(header: &[String]) -> String {
    header
        .iter()
        .map(|l| {
            if l.is_empty() {
                "#\n".to_owned()
            } else {
                format!("# {l}\n")
            }
        })
        .collect()
}

/// `header`, then `closing` lines, as one XML comment (indented two spaces; `--` made safe).
pub(crate) fn xml_comment(header: &[String], closing: &[&str]) -> String {
    let mut s = String::from("<!--\n");
    for line in header
        .iter()
        .map(String::as_str)
        .chain([""])
        .chain(closing.iter().copied())
    {
        if line.is_empty() {
            s.push('\n');
        } else {
            s.push_str(&format!("  {}\n", xml_comment_text(line)));
        }
    }
    s.push_str("-->\n");
    s
}

/// Text safe inside an XML comment (no `--`).
pub(crate) fn xml_comment_text(s: &str) -> String {
    let mut out = s.replace("--", "- -");
    while out.contains("--") {
        out = out.replace("--", "- -");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::{Metadata, Point};

    #[test]
    fn a_target_serialises_as_the_name_the_command_line_takes() {
        for t in Target::ALL {
            let v = serde_json::to_value(t).expect("a target serialises");
            assert_eq!(v, serde_json::json!(t.name()));
        }
    }

    /// A run of the 15×8 preset: thrust T(u) = 40 N·(0.3u + 0.7u²) at duties 0.2…0.9, the
    /// speed from the propeller, battery 22 V.
    fn run() -> Dataset {
        let p = Propeller::preset("15x8").expect("preset");
        let points = (2..=9)
            .map(|k| {
                let u = f64::from(k) / 10.0;
                let t = 40.0 * (0.3 * u + 0.7 * u * u);
                Point {
                    speed_rad_s: p.speed_for_thrust(t),
                    thrust_n: Some(t),
                    torque_nm: Some(p.torque(p.speed_for_thrust(t))),
                    battery_voltage_v: Some(22.0),
                    duty: Some(u),
                    step: k as usize,
                    ..Default::default()
                }
            })
            .collect();
        Dataset {
            meta: Metadata {
                source: "run/summary.csv".into(),
                ..Default::default()
            },
            points,
            steps: Vec::new(),
        }
    }

    fn source(motor: bool) -> Source {
        Source {
            propeller: Propeller::preset("15x8").expect("preset"),
            motor: motor.then(|| MotorParams::preset("at4125-540kv").expect("preset")),
            motor_missing: (!motor).then(|| "no motor".to_owned()),
            sources: vec!["run/summary.csv".into()],
            file: Some("params.json".into()),
        }
    }

    fn value(e: &Export, key: &str) -> f64 {
        e.values
            .iter()
            .find(|v| v.key == key)
            .map(|v| v.value)
            .unwrap_or_else(|| panic!("no {key}: {e:?}"))
    }

    #[test]
    fn px4_takes_the_curve_factor_and_the_hover_thrust() {
        let (src, ds) = (source(true), run());
        let input = ExportInput {
            source: &src,
            run: Some(&ds),
            vehicle: Some(Vehicle {
                mass_kg: 2.0,
                rotors: 4,
            }),
        };
        let e = export(Target::Px4, &input).expect("export");
        assert!((value(&e, "THR_MDL_FAC") - 0.7).abs() < 1e-9);
        assert!((value(&e, "MPC_THR_HOVER") - 2.0 * G0 / 4.0 / 40.0).abs() < 1e-9);
        assert!(
            e.text.contains("1\t1\tTHR_MDL_FAC\t0.7000000000"),
            "{}",
            e.text
        );
        assert_eq!(e.file_name, "15x8.params");
    }

    #[test]
    fn without_a_run_px4_has_nothing_and_says_why() {
        let src = source(true);
        let input = ExportInput {
            source: &src,
            run: None,
            vehicle: None,
        };
        let err = export(Target::Px4, &input).expect_err("nothing to write");
        assert!(err.to_string().contains("--run RUN_DIR"), "{err}");
        // Gazebo still has the propeller's constants, and says what it lacks.
        let e = export(Target::Gazebo, &input).expect("export");
        assert!((value(&e, "motorConstant") - src.propeller.k_t).abs() < 1e-15);
        assert!(
            e.missing.iter().any(|m| m.key == "maxRotVelocity"),
            "{:?}",
            e.missing
        );
        assert!(
            e.text.contains("maxRotVelocity not written: needs the run"),
            "{}",
            e.text
        );
    }

    #[test]
    fn without_a_motor_the_time_constants_are_missing_with_the_reason() {
        let (src, ds) = (source(false), run());
        let input = ExportInput {
            source: &src,
            run: Some(&ds),
            vehicle: None,
        };
        let e = export(Target::RotorPy, &input).expect("export");
        let why = &e
            .missing
            .iter()
            .find(|m| m.key == "tau_m")
            .expect("tau_m missing")
            .why;
        assert!(
            why.contains("inertia J") && why.contains("; J: no duty-step time series"),
            "{why}"
        );
        assert!((value(&e, "k_eta") - src.propeller.k_t).abs() < 1e-15);
    }

    #[test]
    fn an_impossible_hover_is_not_written() {
        let (src, ds) = (source(true), run());
        let input = ExportInput {
            source: &src,
            run: Some(&ds),
            vehicle: Some(Vehicle {
                mass_kg: 30.0,
                rotors: 4,
            }),
        };
        let e = export(Target::ArduPilot, &input).expect("export");
        let why = &e
            .missing
            .iter()
            .find(|m| m.key == "MOT_THST_HOVER")
            .expect("missing")
            .why;
        assert!(why.starts_with("the vehicle cannot hover"), "{why}");
        let bad = ExportInput {
            vehicle: Some(Vehicle {
                mass_kg: -1.0,
                rotors: 4,
            }),
            ..input
        };
        assert!(matches!(
            export(Target::ArduPilot, &bad),
            Err(ExportError::Vehicle(_))
        ));
    }

    #[test]
    fn target_names_round_trip() {
        for t in Target::ALL {
            assert_eq!(t.name().parse::<Target>(), Ok(t));
        }
        assert!(
            "mavlink"
                .parse::<Target>()
                .expect_err("not a target")
                .contains("px4, ardupilot")
        );
    }

    #[test]
    fn numbers_are_short_and_exact_enough() {
        assert_eq!(number(0.8123456789), "0.8123457");
        assert_eq!(number(1.0), "1");
        assert_eq!(number(6.312805e-5), "6.312805e-5");
        assert_eq!(number(919.5), "919.5");
        assert_eq!(xml_comment_text("a -- b --- c"), "a - - b - - - c");
    }
}
