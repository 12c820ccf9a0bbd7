//! Observability diagnostics: whether a geometry determines the position at
//! all, and how well. Pure math, no I/O, no clock, no serde.
//!
//! - [`uniqueness`]: the static uniqueness test of paper Lemma "proposition",
//!   item 1 (least squares on `G w = Δd` with faer), cross-checked by the
//!   static observability matrix `M` of the appendix (DESIGN.md §3).
//! - [`dop`]: the classical GNSS dilutions of precision (DESIGN.md §4).
//! - [`geodesy`]: WGS-84 ECEF ⇄ geodetic, ENU frames, elevation/azimuth.

pub mod conditioning;
pub mod dop;
pub mod geodesy;
pub mod uniqueness;

pub use dop::{Dop, dop};
pub use geodesy::{
    Geodetic, WGS84_A_M, WGS84_F, ecef_to_enu, ecef_to_geodetic, elevation_azimuth_deg, enu_rotation, geodetic_to_ecef,
};
pub use uniqueness::{UniquenessReport, UniquenessTolerance, Verdict, uniqueness};
