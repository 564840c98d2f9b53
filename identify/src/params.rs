//! The parameter file: what identification produced, as the rest of thrustlab reads it.
//!
//! One format for every producer and reader: `thrustlab identify --out`, `POST
//! /api/identify` (stored in the server's data directory), the speed test's default `b₀`,
//! `thrustlab sim --params` and the exports all use [`ParamFile`]. It holds every
//! propeller that was identified, each with its motor constants when the data gave them,
//! every constant with its standard error and 95 % interval.
//!
//! ```json
//! { "format": "thrustlab-params", "format_version": 2,
//!   "id": "params-20261217T151107Z-1a2b3c4d", "created": "2026-12-17T15:11:07Z",
//!   "source": "thrustlab identify",
//!   "propellers": {
//!     "15x8": {
//!       "propeller": { "name": "15x8", "diameter_m": 0.381, "pitch_m": 0.2032,
//!                      "k_t": 5.69e-5, "k_q": 1.28e-6 },
//!       "c_th_n_per_rpm2": { "value": 6.92e-7, "std_err": 2.6e-9, "ci95": [6.87e-7, 6.97e-7] },
//!       "c_q_nm_per_rpm2": { "value": 1.56e-8, "std_err": 1e-10, "ci95": [1.54e-8, 1.58e-8] },
//!       "motor": { "k_e_v_s_per_rad": { "value": 0.01768, ... }, "r_a_ohm": ..., "j_kg_m2": ...,
//!                  "pole_pairs": 7, "not_identifiable": [] },
//!       "sources": ["runs/15x8-a"] } } }
//! ```
//!
//! `propeller.k_t`/`k_q` are per (rad/s)² (SI, what the models use); the `c_*_per_rpm2`
//! estimates are the same constants per (r/min)², as the paper and the bench people write
//! them. Version 1 files (one propeller, no intervals, as `thrustlab identify --out` wrote
//! them before) are still read.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::fit::Estimate;
use crate::fit::motor_fit::{MotorFit, NotIdentifiable};
use crate::motor::MotorParams;
use crate::propeller::Propeller;
use crate::units::per_rad_s2_to_per_rpm2;

/// The `format` value of a parameter file.
pub const FORMAT: &str = "thrustlab-params";
/// The version this crate writes.
pub const FORMAT_VERSION: u32 = 2;

/// Errors reading or writing a parameter file, or choosing in one.
#[derive(Debug, thiserror::Error)]
pub enum ParamsError {
    /// I/O error.
    #[error("{}: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// Invalid content.
    #[error("{}: not a thrustlab parameter file: {message}", file.display())]
    Format {
        /// The file.
        file: PathBuf,
        /// What is wrong (with line and column for JSON errors).
        message: String,
    },
    /// Physically impossible values.
    #[error("{}: {message}", file.display())]
    Invalid {
        /// The file.
        file: PathBuf,
        /// What is wrong, naming the field.
        message: String,
    },
    /// The propeller asked for is not in the file.
    #[error(
        "no propeller `{wanted}` in the parameter file (it has {}); name one of those",
        available.join(", ")
    )]
    NoSuchPropeller {
        /// The name asked for.
        wanted: String,
        /// The names in the file.
        available: Vec<String>,
    },
    /// Several propellers and none chosen.
    #[error(
        "the parameter file holds {} propellers ({}); choose one (e.g. --prop {})",
        available.len(), available.join(", "), available.first().map_or("", String::as_str)
    )]
    Ambiguous {
        /// The names in the file.
        available: Vec<String>,
    },
}

/// A whole parameter file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ParamFile {
    /// Always [`FORMAT`].
    pub format: String,
    /// [`FORMAT_VERSION`] when written by this version.
    pub format_version: u32,
    /// Identifier (the server's `params-…` id; a file written by the CLI gets one too).
    pub id: String,
    /// When it was made, RFC 3339 UTC.
    pub created: String,
    /// What made it: `thrustlab identify`, or the rig the server identified on.
    pub source: String,
    /// The identified propellers, by name.
    pub propellers: BTreeMap<String, PropellerParams>,
}

/// One identified propeller (and its motor).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PropellerParams {
    /// The propeller with its SI constants (`k_t` N/(rad/s)², `k_q` N·m/(rad/s)²); a
    /// diameter or pitch of 0 means "not known" (a hardware propeller named only).
    pub propeller: Propeller,
    /// `C_th`, N/(r/min)², with its interval.
    pub c_th_n_per_rpm2: Estimate,
    /// `C_q`, N·m/(r/min)², when torque was measured.
    pub c_q_nm_per_rpm2: Option<Estimate>,
    /// The motor's constants, when any were identified.
    pub motor: Option<MotorConstants>,
    /// Files or run ids the constants came from.
    pub sources: Vec<String>,
}

/// The motor constants identification gave, each with its interval, and those it could
/// not give, with the reason.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MotorConstants {
    /// Torque constant K_t, N·m/A.
    pub k_t_nm_per_a: Option<Estimate>,
    /// Where K_t came from (a torque fit, or K_e by paper eq. 19).
    #[serde(default)]
    pub k_t_source: Option<String>,
    /// Back-EMF constant K_e, V·s/rad.
    pub k_e_v_s_per_rad: Option<Estimate>,
    /// Armature resistance R_a, Ω.
    pub r_a_ohm: Option<Estimate>,
    /// No-load current I₀, A.
    pub i0_a: Option<Estimate>,
    /// Rotor plus propeller inertia J, kg·m².
    pub j_kg_m2: Option<Estimate>,
    /// Viscous friction B, N·m·s/rad.
    pub b_nm_s_per_rad: Option<Estimate>,
    /// Coulomb friction T_f, N·m.
    pub t_f_nm: Option<Estimate>,
    /// Armature inductance L_a, H.
    pub l_a_h: Option<Estimate>,
    /// Magnet pole pairs, when known (they convert eRPM; no fit sees them).
    #[serde(default)]
    pub pole_pairs: Option<u32>,
    /// Constants the data could not give, and why.
    #[serde(default)]
    pub not_identifiable: Vec<NotIdentifiable>,
}

/// An estimate with no known uncertainty (a value given, not fitted).
pub fn exact(value: f64) -> Estimate {
    Estimate {
        value,
        std_err: f64::NAN,
        ci95: [f64::NAN, f64::NAN],
    }
}

impl MotorConstants {
    /// The motor part of a fit: steady-state constants, else those of the step fit. Without
    /// a torque fit, K_t is taken equal to K_e (paper eq. 19), and `k_t_source` says so.
    pub fn from_fit(fit: &MotorFit, pole_pairs: Option<u32>) -> Self {
        let get = |name: &str| {
            let steady = match name {
                "k_t" => fit.k_t,
                "k_e" => fit.k_e,
                "r_a" => fit.r_a,
                "i_0" => fit.i_0,
                _ => None,
            };
            steady.or_else(|| fit.dynamic.as_ref()?.get(name))
        };
        let k_e = get("k_e");
        let (k_t, k_t_source) = match (get("k_t"), k_e) {
            (Some(k), _) => (Some(k), Some("torque fit: Q = K_t (I − I₀)".to_owned())),
            (None, Some(k)) => (
                Some(k),
                Some(
                    "K_e (paper eq. 19): no torque with motor current to fit Q = K_t (I − I₀)"
                        .to_owned(),
                ),
            ),
            (None, None) => (None, None),
        };
        Self {
            k_t_nm_per_a: k_t,
            k_t_source,
            k_e_v_s_per_rad: k_e,
            r_a_ohm: get("r_a"),
            i0_a: get("i_0"),
            j_kg_m2: get("j"),
            b_nm_s_per_rad: get("b"),
            t_f_nm: get("t_f"),
            l_a_h: get("l_a"),
            pole_pairs,
            not_identifiable: fit.not_identifiable.clone(),
        }
    }

    /// Constants of a known motor (a preset or a model), without intervals.
    pub fn from_model(m: &MotorParams) -> Self {
        Self {
            k_t_nm_per_a: Some(exact(m.k_t)),
            k_t_source: None,
            k_e_v_s_per_rad: Some(exact(m.k_e)),
            r_a_ohm: Some(exact(m.r_a)),
            i0_a: None,
            j_kg_m2: Some(exact(m.j)),
            b_nm_s_per_rad: Some(exact(m.b)),
            t_f_nm: Some(exact(m.t_f)),
            l_a_h: Some(exact(m.l_a)),
            pole_pairs: Some(m.pole_pairs),
            not_identifiable: Vec::new(),
        }
    }

    /// Whether anything was identified.
    pub fn is_empty(&self) -> bool {
        self.estimates().iter().all(|(_, e)| e.is_none())
    }

    /// Every constant by its symbol, in a fixed order.
    pub fn estimates(&self) -> [(&'static str, Option<Estimate>); 8] {
        [
            ("K_t", self.k_t_nm_per_a),
            ("K_e", self.k_e_v_s_per_rad),
            ("R_a", self.r_a_ohm),
            ("I₀", self.i0_a),
            ("J", self.j_kg_m2),
            ("B", self.b_nm_s_per_rad),
            ("T_f", self.t_f_nm),
            ("L_a", self.l_a_h),
        ]
    }

    /// Why `parameter` (identify's name: `j`, `r_a`…) was not identified, if it says.
    pub fn why_not(&self, parameter: &str) -> Option<&str> {
        self.not_identifiable
            .iter()
            .find(|n| n.parameter == parameter)
            .map(|n| n.reason.as_str())
    }

    /// The input gain `b₀ = K_t / (J R_a)` of the first-order speed plant with the
    /// armature voltage as input, (rad/s²)/V; the error says which constant is missing and
    /// why.
    pub fn speed_loop_b0(&self) -> Result<f64, String> {
        let positive =
            |e: Option<Estimate>| e.map(|e| e.value).filter(|v| v.is_finite() && *v > 0.0);
        let k_t = positive(self.k_t_nm_per_a);
        let r_a = positive(self.r_a_ohm);
        let j = positive(self.j_kg_m2);
        match (k_t, r_a, j) {
            (Some(k_t), Some(r_a), Some(j)) => Ok(k_t / (j * r_a)),
            (_, _, None) => Err(match self.why_not("j") {
                Some(why) => format!("no motor inertia J: {why}"),
                None => "no motor inertia J (a sweep's steady states give no dynamics: run an unslewed sweep)".to_owned(),
            }),
            _ => {
                let missing: Vec<&str> = [("K_t", k_t), ("R_a", r_a)]
                    .into_iter()
                    .filter(|(_, v)| v.is_none())
                    .map(|(n, _)| n)
                    .collect();
                Err(format!("no motor {}", missing.join(" and ")))
            }
        }
    }

    /// The motor as a model for simulation, when R_a, K_e and J are known (K_t defaults to
    /// K_e, B and T_f to zero, L_a to a tenth of the mechanical scale: it barely matters
    /// for speed); the error names what is missing.
    pub fn model(&self) -> Result<MotorParams, String> {
        let v = |e: Option<Estimate>| e.map(|e| e.value);
        let (Some(r_a), Some(k_e), Some(j)) =
            (v(self.r_a_ohm), v(self.k_e_v_s_per_rad), v(self.j_kg_m2))
        else {
            let missing: Vec<&str> = [
                ("R_a", self.r_a_ohm),
                ("K_e", self.k_e_v_s_per_rad),
                ("J", self.j_kg_m2),
            ]
            .into_iter()
            .filter(|(_, e)| e.is_none())
            .map(|(n, _)| n)
            .collect();
            return Err(format!(
                "the motor model needs R_a, K_e and J; missing {}",
                missing.join(", ")
            ));
        };
        let k_t = v(self.k_t_nm_per_a).unwrap_or(k_e);
        Ok(MotorParams {
            r_a,
            l_a: v(self.l_a_h).unwrap_or(1e-3 * r_a * j / (k_e * k_t)),
            k_e,
            k_t,
            j,
            b: v(self.b_nm_s_per_rad).unwrap_or(0.0),
            t_f: v(self.t_f_nm).unwrap_or(0.0),
            pole_pairs: self.pole_pairs.unwrap_or(7),
        })
    }
}

impl PropellerParams {
    /// An entry for `propeller` (SI constants) with the thrust and torque estimates per
    /// (rad/s)² of its fit.
    pub fn new(
        propeller: Propeller,
        thrust: Estimate,
        torque: Option<Estimate>,
        motor: Option<MotorConstants>,
        sources: Vec<String>,
    ) -> Self {
        let per_rpm2 = per_rad_s2_to_per_rpm2(1.0);
        Self {
            propeller,
            c_th_n_per_rpm2: thrust.scaled(per_rpm2),
            c_q_nm_per_rpm2: torque.map(|t| t.scaled(per_rpm2)),
            motor: motor.filter(|m| !m.is_empty() || !m.not_identifiable.is_empty()),
            sources,
        }
    }

    /// Checks that the constants are physical; the message names the field.
    fn validate(&self, key: &str) -> Result<(), String> {
        let p = &self.propeller;
        let field = |f: &str| format!("propellers.{key}.{f}");
        if !(p.k_t.is_finite() && p.k_t > 0.0) {
            return Err(format!(
                "{} must be positive, got {}",
                field("propeller.k_t"),
                p.k_t
            ));
        }
        if !(p.k_q.is_finite() && p.k_q >= 0.0) {
            return Err(format!(
                "{} must be ≥ 0, got {}",
                field("propeller.k_q"),
                p.k_q
            ));
        }
        for (name, v) in [
            ("propeller.diameter_m", p.diameter_m),
            ("propeller.pitch_m", p.pitch_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!(
                    "{} must be ≥ 0 (0: not known), got {v}",
                    field(name)
                ));
            }
        }
        let c = self.c_th_n_per_rpm2.value;
        let expected = per_rad_s2_to_per_rpm2(p.k_t);
        let close = (c - expected).abs() <= 1e-6 * expected;
        if !close {
            return Err(format!(
                "{} = {c} does not match propeller.k_t = {} (expected {expected})",
                field("c_th_n_per_rpm2.value"),
                p.k_t
            ));
        }
        if let Some(m) = &self.motor {
            for (name, e) in [
                ("k_t_nm_per_a", m.k_t_nm_per_a),
                ("k_e_v_s_per_rad", m.k_e_v_s_per_rad),
                ("r_a_ohm", m.r_a_ohm),
                ("j_kg_m2", m.j_kg_m2),
                ("l_a_h", m.l_a_h),
            ] {
                if let Some(e) = e
                    && !(e.value.is_finite() && e.value > 0.0)
                {
                    return Err(format!(
                        "{} must be positive, got {}",
                        field(&format!("motor.{name}.value")),
                        e.value
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The version-1 file (one propeller), read for compatibility.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct V1 {
    propeller: Propeller,
    // Copies of `propeller.k_t`/`k_q` per (r/min)², for readers.
    #[serde(rename = "c_th_n_per_rpm2")]
    _c_th: serde::de::IgnoredAny,
    #[serde(rename = "c_q_n_m_per_rpm2")]
    _c_q: serde::de::IgnoredAny,
    #[serde(default)]
    motor: Option<MotorParams>,
    #[serde(default)]
    sources: Vec<String>,
}

impl ParamFile {
    /// A file with `propellers`, made now by `source`, with id `id`.
    pub fn new(id: String, created: String, source: String) -> Self {
        Self {
            format: FORMAT.to_owned(),
            format_version: FORMAT_VERSION,
            id,
            created,
            source,
            propellers: BTreeMap::new(),
        }
    }

    /// Adds `entry` under its propeller's name; a second propeller of the same name gets
    /// `name#2`, `name#3`…. Returns the key used.
    pub fn insert(&mut self, entry: PropellerParams) -> String {
        let base = entry.propeller.name.clone();
        let mut key = base.clone();
        let mut n = 1;
        while self.propellers.contains_key(&key) {
            n += 1;
            key = format!("{base}#{n}");
        }
        self.propellers.insert(key.clone(), entry);
        key
    }

    /// The entry of propeller `name`, or the only one when `name` is `None`.
    pub fn propeller(&self, name: Option<&str>) -> Result<&PropellerParams, ParamsError> {
        let available = || self.propellers.keys().cloned().collect::<Vec<_>>();
        match name {
            Some(n) => self
                .propellers
                .get(n)
                .ok_or_else(|| ParamsError::NoSuchPropeller {
                    wanted: n.to_owned(),
                    available: available(),
                }),
            None => {
                let mut it = self.propellers.values();
                match (it.next(), it.next()) {
                    (Some(p), None) => Ok(p),
                    _ => Err(ParamsError::Ambiguous {
                        available: available(),
                    }),
                }
            }
        }
    }

    /// Parses and checks the text of a file named `file` (for the messages).
    pub fn from_json(text: &str, file: &Path) -> Result<Self, ParamsError> {
        let format = |message: String| ParamsError::Format {
            file: file.to_owned(),
            message,
        };
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| format(e.to_string()))?;
        let parsed = match value
            .get("format_version")
            .and_then(serde_json::Value::as_u64)
        {
            Some(2) => {
                serde_json::from_value::<ParamFile>(value).map_err(|e| format(e.to_string()))?
            }
            Some(v) => {
                return Err(format(format!(
                    "format_version {v} is not one this version reads (1 or {FORMAT_VERSION}); \
                     upgrade thrustlab"
                )));
            }
            None if value.get("propeller").is_some() => {
                let v1: V1 = serde_json::from_value(value).map_err(|e| format(e.to_string()))?;
                Self::from_v1(v1)
            }
            None => {
                return Err(format(
                    "no `format_version` (expected a file written by `thrustlab identify --out` \
                     or the server's /api/params)"
                        .to_owned(),
                ));
            }
        };
        if parsed.format != FORMAT {
            return Err(format(format!(
                "`format` is `{}`, expected `{FORMAT}`",
                parsed.format
            )));
        }
        if parsed.propellers.is_empty() {
            return Err(ParamsError::Invalid {
                file: file.to_owned(),
                message: "propellers: the file holds no propeller".to_owned(),
            });
        }
        for (key, p) in &parsed.propellers {
            p.validate(key).map_err(|message| ParamsError::Invalid {
                file: file.to_owned(),
                message,
            })?;
        }
        Ok(parsed)
    }

    fn from_v1(v1: V1) -> Self {
        let mut f = Self::new(
            format!("params-v1-{}", v1.propeller.name),
            String::new(),
            "thrustlab identify (format 1)".to_owned(),
        );
        f.insert(PropellerParams::new(
            v1.propeller.clone(),
            exact(v1.propeller.k_t),
            Some(exact(v1.propeller.k_q)),
            v1.motor.as_ref().map(MotorConstants::from_model),
            v1.sources,
        ));
        f
    }

    /// Reads and checks a parameter file.
    pub fn load(path: &Path) -> Result<Self, ParamsError> {
        let text = std::fs::read_to_string(path).map_err(|source| ParamsError::Io {
            file: path.to_owned(),
            source,
        })?;
        Self::from_json(&text, path)
    }

    /// The file as pretty JSON (non-finite uncertainties as `null`).
    pub fn to_json(&self) -> String {
        // Cannot fail: every map key is a string and every number is serialisable.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Writes the file (pretty JSON), replacing it atomically so that a crash leaves the old
    /// file or the new one, never half of one.
    pub fn save(&self, path: &Path) -> Result<(), ParamsError> {
        let io = |source| ParamsError::Io {
            file: path.to_owned(),
            source,
        };
        let tmp = path.with_extension("json.tmp");
        std::fs::write(&tmp, self.to_json() + "\n").map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry() -> PropellerParams {
        let prop = Propeller::preset("15x8").expect("preset");
        let thrust = Estimate::new(prop.k_t, prop.k_t * 0.01, 10.0);
        let motor =
            MotorConstants::from_model(&MotorParams::preset("at4125-540kv").expect("preset"));
        PropellerParams::new(prop, thrust, None, Some(motor), vec!["run-a".into()])
    }

    #[test]
    fn a_file_round_trips_and_names_its_propellers() {
        let mut f = ParamFile::new("p1".into(), "2026-12-17T15:11:07Z".into(), "test".into());
        assert_eq!(f.insert(entry()), "15x8");
        assert_eq!(f.insert(entry()), "15x8#2");
        let back = ParamFile::from_json(&f.to_json(), Path::new("p.json")).expect("reads");
        assert_eq!(back.propellers.len(), 2);
        // Uncertainties that are not known are written as null and read back as NaN.
        let m = back.propellers["15x8"].motor.clone().expect("motor");
        assert!(m.r_a_ohm.expect("r_a").std_err.is_nan());
        assert!(matches!(
            back.propeller(None),
            Err(ParamsError::Ambiguous { .. })
        ));
        assert!(back.propeller(Some("15x8#2")).is_ok());
        let e = back.propeller(Some("21x10")).expect_err("absent");
        assert!(e.to_string().contains("15x8, 15x8#2"), "{e}");
    }

    #[test]
    fn the_speed_loop_gain_comes_from_k_t_j_and_r_a_or_says_what_is_missing() {
        let m = entry().motor.expect("motor");
        let b0 = m.speed_loop_b0().expect("b0");
        let p = MotorParams::preset("at4125-540kv").expect("preset");
        assert!((b0 - p.k_t / (p.j * p.r_a)).abs() < 1e-9);
        let no_j = MotorConstants {
            j_kg_m2: None,
            not_identifiable: vec![NotIdentifiable {
                parameter: "j".into(),
                symbol: "J".into(),
                reason: "the sweep was slewed".into(),
            }],
            ..m.clone()
        };
        assert_eq!(
            no_j.speed_loop_b0().expect_err("no J"),
            "no motor inertia J: the sweep was slewed"
        );
        assert!(no_j.model().expect_err("no J").contains("missing J"));
        let no_r = MotorConstants { r_a_ohm: None, ..m };
        assert_eq!(no_r.speed_loop_b0().expect_err("no R_a"), "no motor R_a");
    }

    #[test]
    fn bad_files_say_what_and_where() {
        let p = Path::new("params.json");
        let msg = |text: &str| ParamFile::from_json(text, p).expect_err("bad").to_string();
        assert!(msg("{").contains("params.json: not a thrustlab parameter file"));
        assert!(msg(r#"{"format_version": 9}"#).contains("format_version 9"));
        assert!(msg(r#"{"x": 1}"#).contains("no `format_version`"));
        let mut f = ParamFile::new("p".into(), String::new(), "t".into());
        let mut e = entry();
        e.propeller.k_t = -1.0;
        f.propellers.insert("15x8".into(), e);
        assert!(msg(&f.to_json()).contains("propellers.15x8.propeller.k_t must be positive"));
    }

    #[test]
    fn version_1_files_are_read() {
        let prop = Propeller::preset("15x8").expect("preset");
        let v1 = serde_json::json!({
            "propeller": prop, "c_th_n_per_rpm2": prop.c_th_rpm(),
            "c_q_n_m_per_rpm2": prop.c_q_rpm(), "motor": null, "sources": ["a.csv"]
        });
        let f = ParamFile::from_json(&v1.to_string(), Path::new("old.json")).expect("v1");
        let e = f.propeller(None).expect("one");
        assert_eq!(e.propeller, prop);
        assert!((e.c_th_n_per_rpm2.value - prop.c_th_rpm()).abs() < 1e-15);
        assert_eq!(e.sources, vec!["a.csv".to_owned()]);
    }
}
