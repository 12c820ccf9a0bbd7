//! The stateless uniqueness query (`POST /v1/uniqueness`, `riccati-pnt check`): the static
//! uniqueness test of paper Lemma "proposition", item 1 (`observability::uniqueness`), for a
//! position and satellite positions given in JSON. Beside the sessions because the server and
//! the CLI both call it, with the same checks and the same report.

use super::convert::{check_id, vector};
use super::fix::uniqueness_to_wire;
use crate::observability::{UniquenessTolerance, uniqueness};
use crate::observer::epoch::{MAX_COORDINATE_M, MAX_RANGE_M};
use crate::wire::{CheckQuery, ErrorCode, FieldError, Uniqueness};

/// Run the uniqueness test of a check query; a bad query names its field.
pub fn check(query: &CheckQuery) -> Result<Uniqueness, FieldError> {
    fn run<const D: usize>(query: &CheckQuery) -> Result<Uniqueness, FieldError> {
        let x = vector::<D>(&query.position, || "position".to_string())?;
        if !x.iter().all(|v| v.is_finite()) {
            return Err(FieldError::new("position", "not finite"));
        }
        if x.amax() > MAX_COORDINATE_M {
            return Err(FieldError::new("position", "absurd (beyond 4e9 m)"));
        }
        let sats = query
            .satellites
            .iter()
            .enumerate()
            .map(|(i, s)| {
                if let Some(id) = &s.id {
                    check_id(id, || format!("satellites[{i}].id"))?;
                }
                let at = format!("satellites[{i}].position");
                let z = vector::<D>(&s.position, || at.clone())?;
                if !z.iter().all(|v| v.is_finite()) {
                    return Err(FieldError::new(at, "not finite"));
                }
                if z.amax() > MAX_COORDINATE_M {
                    return Err(FieldError::new(at, "absurd (beyond 4e9 m)"));
                }
                Ok(z)
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut tolerance = UniquenessTolerance::DEFAULT;
        if let Some(t) = query.tolerance {
            if !(t.is_finite() && t > 0.0 && t < 1.0) {
                return Err(FieldError::new("tolerance", "must be a number in (0, 1)"));
            }
            tolerance.relative = t;
        }
        let b = query.clock_bias.unwrap_or(0.0);
        if !b.is_finite() || b.abs() > MAX_RANGE_M {
            return Err(FieldError::new("clock_bias", "not finite, or absurd (beyond 4e9 m)"));
        }
        let report = uniqueness_to_wire(&uniqueness(&x, &sats, b, tolerance));
        if let Some(at) = super::finite::first_null(&report) {
            return Err(FieldError::with_code(
                ErrorCode::NumericalFailure,
                "satellites",
                format!("the test of this geometry gives a non-finite number ({at}): no report"),
            ));
        }
        Ok(report)
    }
    match query.position.len() {
        2 => run::<2>(query),
        3 => run::<3>(query),
        n => Err(FieldError::with_code(
            ErrorCode::WrongDimension,
            "position",
            format!("dimension must be 2 or 3, got {n}"),
        )),
    }
}
