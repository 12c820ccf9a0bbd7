//! One epoch of measurements in core types: what the observer models consume.
//!
//! The wire layer (`crate::wire`) builds these from JSON after validation; the
//! simulator (`crate::sim`) builds them directly. Nothing here knows JSON.

use nalgebra::SVector;

/// One source (satellite, anchor, beacon) seen at an epoch.
#[derive(Clone, Debug, PartialEq)]
pub struct Satellite<const D: usize> {
    /// Stable identifier of the source, e.g. `"G05"` or `"A3"`.
    pub id: String,
    /// Source position zᵢ in the session frame (metres).
    pub position: SVector<f64, D>,
    /// Source velocity żᵢ (m/s), when known.
    pub velocity: Option<SVector<f64, D>>,
    /// Biased range ȳᵢ = |x − zᵢ| + b (metres).
    pub range_m: f64,
}

/// The measurements of one epoch.
#[derive(Clone, Debug, PartialEq)]
pub struct Epoch<const D: usize> {
    /// Epoch time (seconds, any fixed origin; strictly increasing within a session).
    pub t_s: f64,
    /// Measured body velocity u (m/s), defined as the mean velocity over the
    /// interval that ends at this epoch. `None` means a static body (u = 0).
    pub velocity: Option<SVector<f64, D>>,
    /// The sources seen at this epoch (ids unique within the epoch).
    pub satellites: Vec<Satellite<D>>,
}
