//! Observability diagnostics: whether a geometry determines the position at
//! all, and how well. Pure math, no I/O, no clock, no serde.
//!
//! - [`uniqueness`](mod@uniqueness): the static uniqueness test of paper Lemma "proposition",
//!   item 1 (least squares on `G w = Δd` with faer), cross-checked by the
//!   static observability matrix `M` of the appendix (docs/design.md §3).
//! - [`dop`](mod@dop): the classical GNSS dilutions of precision (docs/design.md §4).
//! - [`excitation`]: the paper's persistent-excitation conditions per model as windowed live
//!   quantities, and the windowed Riccati observability Grammian.
//! - [`conditioning`]: spectrum and condition of the Riccati `P`, and the
//!   eq. (dV) rate bound (docs/design.md §4).

pub mod conditioning;
pub mod dop;
pub mod excitation;
pub mod uniqueness;

pub use dop::{Dop, dop, dop_with_clocks};
pub use uniqueness::{UniquenessReport, UniquenessTolerance, Verdict, uniqueness, uniqueness_with_clocks};
