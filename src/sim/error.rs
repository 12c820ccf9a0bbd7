//! The simulator's one error type: every variant is a diagnosis of what the
//! caller asked for, never an internal failure (the simulator has none).

/// Why a scenario, configuration or layout could not be built.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// The scenario name is not one of [`crate::sim::scenario_names`].
    #[error("unknown scenario `{name}`; known scenarios: {}", .known.join(", "))]
    UnknownScenario { name: String, known: &'static [&'static str] },
    /// The scenario exists but lives in another dimension (e.g. `room-2d`
    /// asked of `generate_3d`).
    #[error("scenario `{name}` is {dimension}-dimensional; it was requested in {requested}D")]
    WrongDimension { name: &'static str, dimension: usize, requested: usize },
    /// A configuration value is out of its domain.
    #[error("invalid configuration: {field} = {value}: {reason}")]
    InvalidConfig { field: &'static str, value: f64, reason: &'static str },
    /// A layout parameter is out of its domain.
    #[error("invalid layout parameter: {parameter} = {value}: {reason}")]
    InvalidLayout { parameter: &'static str, value: f64, reason: &'static str },
}
