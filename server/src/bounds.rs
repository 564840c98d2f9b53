//! The numeric bounds of the API's requests, each defined once: [`Bound::check`] refuses a
//! value outside it (400, naming the field) and [`Bound::schema`] describes it in
//! `/api/openapi.json` (`minimum`, `maximum`, `exclusiveMinimum`), so the two cannot drift.

use utoipa::openapi::schema::{ObjectBuilder, SchemaType, Type};
use utoipa::openapi::{Object, RefOr, Schema};

use crate::error::RequestError;

/// A closed (or left-open) interval of a request number, with its unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bound {
    /// Lowest value (excluded when `lo_open`).
    pub lo: f64,
    /// Highest value (included).
    pub hi: f64,
    /// Whether `lo` itself is refused (a bandwidth must be positive).
    pub lo_open: bool,
    /// Whether the value is a whole number.
    pub integer: bool,
    /// The unit, for messages (`rad/s`).
    pub unit: &'static str,
}

impl Bound {
    /// `[lo, hi]` in `unit`.
    pub const fn closed(lo: f64, hi: f64, unit: &'static str) -> Self {
        Self {
            lo,
            hi,
            lo_open: false,
            integer: false,
            unit,
        }
    }

    /// `(lo, hi]` in `unit`.
    pub const fn left_open(lo: f64, hi: f64, unit: &'static str) -> Self {
        Self {
            lo_open: true,
            ..Self::closed(lo, hi, unit)
        }
    }

    /// Whole numbers in `[lo, hi]`.
    pub const fn count(lo: u32, hi: u32) -> Self {
        Self {
            integer: true,
            ..Self::closed(lo as f64, hi as f64, "")
        }
    }

    /// Whether `x` is inside.
    pub fn contains(&self, x: f64) -> bool {
        let low = if self.lo_open {
            x > self.lo
        } else {
            x >= self.lo
        };
        x.is_finite() && low && x <= self.hi && (!self.integer || x.fract() == 0.0)
    }

    /// `Ok` if `x` is inside, else the error naming `field`, the bounds and the unit.
    pub fn check(&self, field: &str, x: f64) -> Result<(), RequestError> {
        if self.contains(x) {
            return Ok(());
        }
        let open = if self.lo_open { "(" } else { "[" };
        let unit = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        Err(RequestError::bounds(
            field,
            format!(
                "{field} must be in {open}{}, {}]{unit}, got {x}",
                self.lo, self.hi
            ),
        ))
    }

    /// [`Bound::check`] of a value that may be absent.
    pub fn check_opt(&self, field: &str, x: Option<f64>) -> Result<(), RequestError> {
        x.map_or(Ok(()), |v| self.check(field, v))
    }

    fn builder(&self, nullable: bool, description: &str) -> ObjectBuilder {
        let t = if self.integer {
            Type::Integer
        } else {
            Type::Number
        };
        let ty = if nullable {
            SchemaType::from_iter([t, Type::Null])
        } else {
            SchemaType::new(t)
        };
        let b = ObjectBuilder::new()
            .schema_type(ty)
            .maximum(Some(self.hi))
            .description(Some(description));
        if self.lo_open {
            b.exclusive_minimum(Some(self.lo))
        } else {
            b.minimum(Some(self.lo))
        }
    }

    /// The schema of a required number in these bounds.
    pub fn schema(&self, description: &str) -> Object {
        self.builder(false, description).build()
    }

    /// The schema of a number in these bounds that may be `null` or left out.
    pub fn nullable_schema(&self, description: &str) -> Object {
        self.builder(true, description).build()
    }
}

/// A string of at most `max` characters (`min` at least).
pub fn string_schema(min: usize, max: usize, description: &str) -> Object {
    ObjectBuilder::new()
        .schema_type(SchemaType::from_iter([Type::String, Type::Null]))
        .min_length(Some(min))
        .max_length(Some(max))
        .description(Some(description))
        .build()
}

/// Longest label of a run, characters.
pub const MAX_LABEL_CHARS: usize = 200;

/// The schema of an optional run label.
pub fn label_schema() -> Object {
    string_schema(0, MAX_LABEL_CHARS, "Label for the run list")
}

/// Refuses a label longer than [`MAX_LABEL_CHARS`].
pub fn check_label(label: Option<&str>) -> Result<(), RequestError> {
    match label {
        Some(l) if l.chars().count() > MAX_LABEL_CHARS => Err(RequestError::bounds(
            "label",
            format!(
                "label must be at most {MAX_LABEL_CHARS} characters, got {}",
                l.chars().count()
            ),
        )),
        _ => Ok(()),
    }
}

/// A schema as a `RefOr` (for hand-made object schemas).
pub fn inline(o: Object) -> RefOr<Schema> {
    RefOr::T(Schema::Object(o))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bound_checks_what_it_describes() {
        let b = Bound::left_open(0.0, 5000.0, "rad/s");
        assert!(b.check("adrc.omega_o", 5000.0).is_ok());
        let e = b.check("adrc.omega_o", 0.0).expect_err("open at 0");
        assert_eq!(e.field, "adrc.omega_o");
        assert!(e.message.contains("(0, 5000] rad/s"), "{}", e.message);
        assert!(b.check("x", f64::NAN).is_err());
        assert!(b.check("x", 1e12).is_err());
        let v = serde_json::to_value(b.schema("ω_o")).expect("json");
        assert_eq!(v["exclusiveMinimum"], 0.0);
        assert_eq!(v["maximum"], 5000.0);
        let c = Bound::count(1, 200);
        assert!(c.check("plan.count", 2.5).is_err());
        assert_eq!(
            serde_json::to_value(c.schema("n")).expect("json")["type"],
            "integer"
        );
    }
}
