//! Epochs between the JSON contract and the core: [`clock_epoch`] / [`source_epoch`] check every
//! vector's length against the session's dimension (a wrong one is
//! [`ErrorCode::WrongDimension`](crate::wire::ErrorCode::WrongDimension) at its path) and a
//! measurement the model needs; [`wire_epoch`] / [`wire_source_epoch`] write simulated or
//! reduced epochs out (`riccati-pnt simulate`, `riccati-pnt rinex`).

use nalgebra::SVector;

use crate::observer::{self, Source, SourceEpoch};
use crate::wire::{self, FieldError};

/// Longest source id accepted (bytes of UTF-8). Real ids are a few characters (`G05`, `A3`);
/// every fix repeats each id several times, so an unbounded one multiplies into the reply, the
/// history and every subscriber's stream.
pub const MAX_ID_BYTES: usize = 64;

/// A source id within [`MAX_ID_BYTES`]. The path is built only for an error (an epoch has a
/// dozen satellites, each checked at every epoch).
pub fn check_id(id: &str, path: impl FnOnce() -> String) -> Result<(), FieldError> {
    if id.len() > MAX_ID_BYTES {
        return Err(FieldError::new(path(), format!("an id has at most {MAX_ID_BYTES} bytes, got {}", id.len())));
    }
    Ok(())
}

/// A vector of exactly `D` components (the path, as for [`check_id`], built only for an error).
pub fn vector<const D: usize>(values: &[f64], path: impl FnOnce() -> String) -> Result<SVector<f64, D>, FieldError> {
    if values.len() != D {
        return Err(FieldError::wrong_length(path(), D, values.len()));
    }
    Ok(SVector::<f64, D>::from_column_slice(values))
}

/// The clock-bias model's epoch of dimension `D`: every satellite needs a `range`.
pub fn clock_epoch<const D: usize>(epoch: &wire::Epoch) -> Result<observer::Epoch<D>, FieldError> {
    let velocity = epoch.velocity.as_deref().map(|v| vector::<D>(v, || "velocity".to_string())).transpose()?;
    // Sized up front (collecting `Result`s grows the vector from nothing, twice at 12 satellites).
    let mut satellites = Vec::with_capacity(epoch.satellites.len());
    for (i, s) in epoch.satellites.iter().enumerate() {
        let at = |field: &str| format!("satellites[{i}].{field}");
        check_id(&s.id, || at("id"))?;
        satellites.push(observer::Satellite {
            id: s.id.clone(),
            position: vector::<D>(&s.position, || at("position"))?,
            velocity: s.velocity.as_deref().map(|v| vector::<D>(v, || at("velocity"))).transpose()?,
            range_m: s.range.ok_or_else(|| {
                FieldError::new(at("range"), "missing: the clock_bias model needs a range per satellite")
            })?,
            range_sigma_m: s.sigma,
            range_rate_m_per_s: s.range_rate,
            range_rate_sigma_m_per_s: s.range_rate_sigma,
            clock: 0,
        });
    }
    Ok(observer::Epoch { t_s: epoch.t, velocity, satellites })
}

/// The position models' epoch of dimension `D` (sources with whichever of `range` and
/// `direction` they carry; the model says which one it needs).
pub fn source_epoch<const D: usize>(epoch: &wire::Epoch) -> Result<SourceEpoch<D>, FieldError> {
    let velocity = epoch.velocity.as_deref().map(|v| vector::<D>(v, || "velocity".to_string())).transpose()?;
    let mut sources = Vec::with_capacity(epoch.satellites.len());
    for (i, s) in epoch.satellites.iter().enumerate() {
        let at = |field: &str| format!("satellites[{i}].{field}");
        check_id(&s.id, || at("id"))?;
        sources.push(Source {
            id: s.id.clone(),
            position: vector::<D>(&s.position, || at("position"))?,
            range_m: s.range,
            direction: s.direction.as_deref().map(|v| vector::<D>(v, || at("direction"))).transpose()?,
        });
    }
    Ok(SourceEpoch { t_s: epoch.t, velocity, sources })
}

/// A core epoch (simulation output, a reduced RINEX epoch) in the contract's terms, with
/// optional truth.
pub fn wire_epoch<const D: usize>(epoch: &observer::Epoch<D>, truth: Option<wire::Truth>) -> wire::Epoch {
    let satellites = epoch.satellites.iter().map(|s| wire::Satellite {
        id: s.id.clone(),
        position: s.position.as_slice().into(),
        velocity: list(s.velocity),
        range: Some(s.range_m),
        direction: None,
        sigma: s.range_sigma_m,
        range_rate: s.range_rate_m_per_s,
        range_rate_sigma: s.range_rate_sigma_m_per_s,
        system: None,
    });
    wire::Epoch { t: epoch.t_s, velocity: list(epoch.velocity), satellites: satellites.collect(), truth }
}

fn list<const D: usize>(v: Option<SVector<f64, D>>) -> Option<wire::Components> {
    v.map(|v| v.as_slice().into())
}

/// A position models' epoch (paper simulations) in the contract's terms, with optional truth.
pub fn wire_source_epoch<const D: usize>(epoch: &SourceEpoch<D>, truth: Option<wire::Truth>) -> wire::Epoch {
    let satellites = epoch.sources.iter().map(|s| wire::Satellite {
        id: s.id.clone(),
        position: s.position.as_slice().into(),
        velocity: None,
        range: s.range_m,
        direction: list(s.direction),
        sigma: None,
        range_rate: None,
        range_rate_sigma: None,
        system: None,
    });
    wire::Epoch { t: epoch.t_s, velocity: list(epoch.velocity), satellites: satellites.collect(), truth }
}
