//! Observability diagnostics: whether a geometry determines the position at
//! all, and how well. Pure math, no I/O, no clock, no serde.
//!
//! - [`uniqueness`](mod@uniqueness): the static uniqueness test of paper Lemma "proposition",
//!   item 1 (least squares on `G w = Δd` with faer), cross-checked by the
//!   static observability matrix `M` of the appendix (DESIGN.md §3).
//! - [`dop`](mod@dop): the classical GNSS dilutions of precision (DESIGN.md §4).
//! - [`excitation`]: the paper's persistent-excitation conditions per model as windowed live
//!   quantities, and the windowed Riccati observability Grammian.
//! - [`geodesy`]: WGS-84 ECEF ⇄ geodetic, ENU frames, elevation/azimuth.
//! - [`conditioning`]: spectrum and condition of the Riccati `P`, and the
//!   eq. (dV) rate bound (DESIGN.md §4).

pub mod conditioning;
pub mod dop;
pub mod excitation;
pub mod geodesy;
pub mod uniqueness;

pub use dop::{Dop, dop};
pub use geodesy::{
    GEOID_RECOMPUTE_DISTANCE_M, Geodetic, WGS84_A_M, WGS84_F, ecef_to_enu, ecef_to_geodetic, elevation_azimuth_deg,
    enu_rotation, geodetic_to_ecef, geoid_undulation_m,
};
pub use uniqueness::{UniquenessReport, UniquenessTolerance, Verdict, uniqueness};
