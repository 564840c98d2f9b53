//! Sweeps as the API asks for them: the request (propeller, plan, label, `unslewed`), the
//! plan as the API reads it ([`RequestPlan`]: defaults, and unknown fields refused by name),
//! and the sweep's report. The sweep itself is stand-driver's
//! [`stand_driver::program::SweepProgram`] on the rig runtime, the same as the command
//! line's.

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use stand_driver::program::StepResult;
use stand_driver::runfile::{Outcome, RunMeta};
pub use stand_driver::sweep::SweepPlan;
use stand_driver::sweep::plan::{MAX_PHASE_S, MAX_RAMP_S, MAX_STEPS, MIN_MEASURE_S, Shape};
use utoipa::openapi::schema::{
    AdditionalProperties, ArrayBuilder, ObjectBuilder, OneOfBuilder, SchemaType, Type,
};
use utoipa::openapi::{Object, RefOr, Schema};

use crate::bounds::{self, Bound};
use crate::error::RequestError;

/// Longest propeller name, characters.
pub const MAX_PROP_CHARS: usize = 40;

fn prop_schema() -> Object {
    bounds::string_schema(
        1,
        MAX_PROP_CHARS,
        "Propeller mounted: on the virtual rig a preset (`15x8`, `21x10`, mounted for the sweep), on hardware its name; the rig's own when left out",
    )
}

/// `POST /api/sweeps` body.
#[derive(Debug, Clone, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct SweepRequest {
    /// Propeller mounted (`15x8`, `21x10`); the rig's own when omitted.
    #[serde(default)]
    #[schema(schema_with = prop_schema)]
    pub prop: Option<String>,
    /// The plan (`{}` or left out: duty 0.1 → 0.9 in 9 steps).
    #[serde(default)]
    pub plan: RequestPlan,
    /// Label for the run list.
    #[serde(default)]
    #[schema(schema_with = bounds::label_schema)]
    pub label: Option<String>,
    /// Duty steps without the bench's slew limit, so that the step responses identify the
    /// inertia J (each step then draws an inrush current, limited by the ESC). A plan's own
    /// `slew_per_s` applies either way.
    #[serde(default)]
    pub unslewed: bool,
}

impl SweepRequest {
    /// The bounds its schema declares (400, naming the field); what is left to refuse
    /// ([`SweepPlan::validate`]) is a combination (422).
    pub fn check_bounds(&self) -> Result<(), RequestError> {
        bounds::check_label(self.label.as_deref())?;
        if let Some(p) = &self.prop
            && (p.is_empty() || p.chars().count() > MAX_PROP_CHARS)
        {
            return Err(RequestError::bounds(
                "prop",
                format!(
                    "prop: `{p}` is not a propeller name (1 to {MAX_PROP_CHARS} characters, e.g. 15x8)"
                ),
            ));
        }
        self.plan.check_bounds()
    }
}

/// A [`SweepPlan`] as the API takes it: `kind` defaults to `steps`, and a `steps` plan's
/// `from`, `to` and `count` default to those of [`SweepPlan::default`] (so `{}` is the
/// default plan); a field the plan does not have is refused, naming it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RequestPlan(pub SweepPlan);

/// The bounds of a plan's fields (each alone; the unit's range of the commands and the
/// total number of steps are checked by [`SweepPlan::validate`]).
pub mod plan_bounds {
    use super::*;

    /// `settle_s`, s.
    pub const SETTLE: Bound = Bound::closed(0.0, MAX_PHASE_S, "s");
    /// `measure_s`, s.
    pub const MEASURE: Bound = Bound::closed(MIN_MEASURE_S, MAX_PHASE_S, "s");
    /// `cooldown_s`, s.
    pub const COOLDOWN: Bound = Bound::closed(0.0, MAX_PHASE_S, "s");
    /// A ramp's `duration_s`, s.
    pub const DURATION: Bound = Bound::left_open(0.0, MAX_RAMP_S, "s");
    /// A command (`from`, `to`, `values`): duty 0..1 or throttle 1000..2000 µs, per `unit`.
    pub const COMMAND: Bound = Bound::closed(0.0, 2000.0, "(duty 0..1, or throttle_us 1000..2000)");
    /// `slew_per_s`, plan unit per second.
    pub const SLEW: Bound = Bound::left_open(0.0, f64::MAX, "per s");
    /// `count`, `bins`, `repeats`, and the length of `values`.
    pub const STEPS: Bound = Bound::count(1, MAX_STEPS as u32);
}

impl RequestPlan {
    /// The bounds its schema declares, naming the field (`plan.count`).
    pub fn check_bounds(&self) -> Result<(), RequestError> {
        use plan_bounds::*;
        let p = &self.0;
        SETTLE.check("plan.settle_s", p.settle_s)?;
        MEASURE.check("plan.measure_s", p.measure_s)?;
        COOLDOWN.check("plan.cooldown_s", p.cooldown_s)?;
        SLEW.check_opt("plan.slew_per_s", p.slew_per_s)?;
        STEPS.check("plan.repeats", f64::from(p.repeats))?;
        match &p.shape {
            Shape::Steps { from, to, count } => {
                COMMAND.check("plan.from", *from)?;
                COMMAND.check("plan.to", *to)?;
                STEPS.check("plan.count", *count as f64)?;
            }
            Shape::List { values } => {
                STEPS
                    .check("plan.values", values.len() as f64)
                    .map_err(|_| {
                        RequestError::bounds(
                            "plan.values",
                            format!(
                                "plan.values must hold 1 to {MAX_STEPS} commands, got {}",
                                values.len()
                            ),
                        )
                    })?;
                for (i, v) in values.iter().enumerate() {
                    COMMAND.check(&format!("plan.values[{i}]"), *v)?;
                }
            }
            Shape::Ramp {
                from,
                to,
                duration_s,
                bins,
            } => {
                COMMAND.check("plan.from", *from)?;
                COMMAND.check("plan.to", *to)?;
                DURATION.check("plan.duration_s", *duration_s)?;
                STEPS.check("plan.bins", *bins as f64)?;
            }
        }
        Ok(())
    }
}

/// The schema of one plan kind: `kind` (required unless `kind_optional`), its own fields
/// and the common ones, nothing else.
fn plan_kind_schema(kind: &str, kind_optional: bool, own: Vec<(&str, Object, bool)>) -> Object {
    use plan_bounds::*;
    let kind_schema = ObjectBuilder::new()
        .schema_type(SchemaType::new(Type::String))
        .enum_values(Some([kind]))
        .description(Some(if kind_optional {
            "Plan kind (the default)"
        } else {
            "Plan kind"
        }))
        .build();
    let unit = ObjectBuilder::new()
        .schema_type(SchemaType::new(Type::String))
        .enum_values(Some(["duty", "throttle_us"]))
        .description(Some(
            "What the commands mean: `duty` 0..1 (default) or `throttle_us` 1000..2000 µs",
        ))
        .build();
    let boolean = |d: &str| {
        ObjectBuilder::new()
            .schema_type(SchemaType::new(Type::Boolean))
            .description(Some(d))
            .build()
    };
    let mut b = ObjectBuilder::new()
        .schema_type(SchemaType::new(Type::Object))
        .title(Some(kind))
        .additional_properties(Some(AdditionalProperties::<Schema>::FreeForm(false)))
        .property("kind", kind_schema);
    if !kind_optional {
        b = b.required("kind");
    }
    for (name, schema, required) in own {
        b = b.property(name, schema);
        if required {
            b = b.required(name);
        }
    }
    b.property("unit", unit)
        .property("settle_s", SETTLE.schema("Settling time at each step before measuring, s (1.5)"))
        .property("measure_s", MEASURE.schema("Measurement window per step, s (1.0)"))
        .property("cooldown_s", COOLDOWN.schema("Time at zero after each step, s (0)"))
        .property(
            "slew_per_s",
            SLEW.schema("Largest command change per second, plan unit per s (the bench's 0.5 duty/s when left out)"),
        )
        .property("up_down", boolean("Back down the same steps after the top (false)"))
        .property("repeats", STEPS.schema("Passes (1); count × passes × repeats at most 200"))
        .build()
}

impl utoipa::PartialSchema for RequestPlan {
    fn schema() -> RefOr<Schema> {
        use plan_bounds::*;
        let command = |d: &str| COMMAND.schema(d);
        let steps = plan_kind_schema(
            "steps",
            true,
            vec![
                ("from", command("First command (0.1)"), false),
                ("to", command("Last command (0.9)"), false),
                ("count", STEPS.schema("Number of steps (9)"), false),
            ],
        );
        let values = ArrayBuilder::new()
            .items(command("A command"))
            .min_items(Some(1))
            .max_items(Some(MAX_STEPS))
            .description(Some("The commands, in order"))
            .build();
        let list = plan_kind_schema("list", false, vec![("values", Object::default(), true)]);
        // The list's `values` is an array: put it in place of the placeholder.
        let list = {
            let mut o = list;
            o.properties
                .insert("values".into(), RefOr::T(Schema::Array(values)));
            o
        };
        let ramp = plan_kind_schema(
            "ramp",
            false,
            vec![
                ("from", command("Start command"), true),
                ("to", command("End command"), true),
                ("duration_s", DURATION.schema("Ramp duration, s"), true),
                ("bins", STEPS.schema("Summary windows (20)"), false),
            ],
        );
        RefOr::T(Schema::OneOf(
            OneOfBuilder::new()
                .item(bounds::inline(steps))
                .item(bounds::inline(list))
                .item(bounds::inline(ramp))
                .description(Some(
                    "A sweep plan: `steps` (the default kind, evenly spaced `from..=to`), `list` (explicit `values`) or `ramp` (`from → to` over `duration_s`). The commands' range is the unit's (422 outside it).",
                ))
                .build(),
        ))
    }
}

impl utoipa::ToSchema for RequestPlan {
    fn name() -> std::borrow::Cow<'static, str> {
        "SweepRequestPlan".into()
    }
}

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

/// A sweep's report: the `result` of `GET /api/sweeps/{id}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct SweepReport {
    /// The run's id.
    pub run_id: String,
    /// Propeller.
    pub prop: String,
    /// The plan as it ran.
    pub plan: SweepPlan,
    /// Whether it ran without the bench's slew limit.
    #[serde(default)]
    pub unslewed: bool,
    /// The measured steps.
    pub steps: Vec<StepResult>,
    /// How it ended.
    pub outcome: Outcome,
}

/// The rig run files of a sweep, as named in its run (relative to the run's folder).
pub const RIG_FILES: [&str; 3] = ["rig/raw.csv", "rig/summary.csv", "rig/run.json"];

/// The server's record (metadata and report) of sweep `id` whose process stopped while it
/// ran, from what it left in `rig` (`<data>/runs/<id>/rig`): status `failed`, the steps
/// summarised in `summary.csv` (like a cancelled sweep's, so identify can use them), their
/// `steps.csv` (the third item, to store) and the [`RIG_FILES`] there are. The error says
/// which file is unreadable, relative to the data directory.
pub fn interrupted_run(
    id: &str,
    rig: &std::path::Path,
) -> Result<(crate::storage::RunMeta, SweepReport, Vec<u8>), String> {
    let shown = |name: &str| format!("runs/{id}/rig/{name}");
    let read = |name: &str| {
        std::fs::read_to_string(rig.join(name)).map_err(|e| format!("{}: {e}", shown(name)))
    };
    let meta: RunMeta = serde_json::from_str(&read(stand_driver::runfile::RUN_FILE)?)
        .map_err(|e| format!("{}: {e}", shown(stand_driver::runfile::RUN_FILE)))?;
    let unit = meta.plan.unit;
    let steps: Vec<StepResult> = stand_driver::runfile::read_summary(
        &read(stand_driver::runfile::SUMMARY_FILE).unwrap_or_default(),
        unit,
    )
    .iter()
    .filter_map(|s| StepResult::from_summary(s, unit))
    .collect();
    let prop = meta.propeller.name.clone();
    let mut files = vec!["steps.csv".to_owned(), "run.json".to_owned()];
    files.extend(
        RIG_FILES
            .iter()
            .filter(|f| {
                f.strip_prefix("rig/")
                    .is_some_and(|n| rig.join(n).is_file())
            })
            .map(|f| (*f).to_owned()),
    );
    // `2026-12-14T20:22:43.123Z` → `2026-12-14T20:22:43Z`, as the server writes it.
    let created = match meta.started.split_once('.') {
        Some((secs, _)) => format!("{secs}Z"),
        None => meta.started.clone(),
    };
    let report = SweepReport {
        run_id: id.to_owned(),
        prop: prop.clone(),
        plan: meta.plan.clone(),
        unslewed: false,
        steps,
        outcome: Outcome::Stopped {
            why: "the server stopped during the sweep".into(),
        },
    };
    let run = crate::storage::RunMeta {
        id: id.to_owned(),
        kind: crate::jobs::JobKind::Sweep,
        created,
        label: format!("{prop} sweep, {} steps (interrupted)", report.steps.len()),
        prop: Some(prop),
        status: crate::jobs::JobStatus::Failed,
        files,
    };
    let csv = stand_driver::program::sweep::steps_csv(&report.steps);
    Ok((run, report, csv))
}

#[cfg(test)]
mod tests {
    use super::*;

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
        assert!(web.validate().is_ok());
        // Only the missing fields default.
        let p = parse(r#"{"count": 3}"#).expect("plan");
        assert_eq!(p.steps().expect("steps").len(), 3);
    }

    #[test]
    fn bad_plans_name_the_field() {
        let field = |body: &str| {
            parse(body)
                .expect("parses")
                .validate()
                .expect_err("refused")
                .field()
        };
        assert_eq!(field(r#"{"count": 500}"#).as_deref(), Some("plan.count"));
        assert_eq!(field(r#"{"to": 1.5}"#).as_deref(), Some("plan.to"));
        assert_eq!(
            field(r#"{"measure_s": 0.0}"#).as_deref(),
            Some("plan.measure_s")
        );
        assert_eq!(
            field(r#"{"settle_s": 61}"#).as_deref(),
            Some("plan.settle_s")
        );
        assert_eq!(
            field(r#"{"count": 50, "repeats": 5}"#).as_deref(),
            Some("plan.repeats")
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
}
