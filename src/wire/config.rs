//! The session object ([`SessionConfig`]): which model, in which frame, tuned how, with which
//! diagnostics and outputs. Every field the contract leaves optional is an `Option` here, so the
//! session layer (`session::config`) decides and documents the defaults in one place.

use serde::{Deserialize, Serialize};

/// Which of the paper's models a session runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Model {
    /// Biased ranges ȳᵢ = |x − zᵢ| + b (paper §IV, "Biased range measurements").
    ClockBias,
    /// Bearings yᵢ = (x − zᵢ)/|x − zᵢ|, measured velocity unbiased (paper §III.A, §III.C).
    Direction,
    /// Bearings with a constant velocity bias estimated (paper §III.B, §III.C).
    DirectionVelocityBias,
    /// Ranges |x − zᵢ|, measured velocity unbiased (paper §IV.A, §IV.C.1).
    Range,
    /// Ranges with a constant velocity bias estimated (paper §IV.B, §IV.C.2).
    RangeVelocityBias,
}

/// The frame positions are expressed in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Frame {
    /// Decide at the first epoch: Earth-fixed when 3-D and every source is beyond 1e7 m of the
    /// origin (satellite orbits), local otherwise.
    #[default]
    Auto,
    /// Earth-centred, Earth-fixed (WGS-84): enables HDOP/VDOP and geodetic output.
    Ecef,
    /// Any local Cartesian frame.
    Local,
}

/// A matrix in the JSON contract: a scalar times identity, a diagonal list, or rows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum MatrixValue {
    /// `s · I`.
    Scalar(f64),
    /// Diagonal.
    Diagonal(Vec<f64>),
    /// Full matrix, rows.
    Full(Vec<Vec<f64>>),
}

/// The paper's raw tuning (`"tuning": {"paper": {...}}`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperTuning {
    /// Gain factor k ≥ 0.5 (default 1).
    #[serde(default = "one")]
    pub k: f64,
    /// P(0).
    pub p0: MatrixValue,
    /// Q (per output; l + 1 outputs for the clock-bias model).
    pub q: MatrixValue,
    /// V.
    pub v: MatrixValue,
    /// Output weights α (default uniform).
    #[serde(default)]
    pub alpha: Option<Vec<f64>>,
}

fn one() -> f64 {
    1.0
}

/// How measurements enter (physical tuning).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Form {
    /// The paper's continuous-time observer, data held over the interval ending at the epoch.
    Hold,
    /// Propagate between epochs, apply each epoch at its own time (default).
    #[default]
    ContinuousDiscrete,
}

/// Physical tuning; every field optional (defaults in `api/openapi.yaml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PhysicalTuning {
    /// Pseudorange standard deviation (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range_sigma_m: Option<f64>,
    /// Position random walk per axis (m²/s); 0 for a static receiver.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_random_walk_m2_per_s: Option<f64>,
    /// Clock-bias random walk (m²/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_random_walk_m2_per_s: Option<f64>,
    /// Initial position uncertainty per axis (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_position_sigma_m: Option<f64>,
    /// Initial clock-bias uncertainty (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_clock_sigma_m: Option<f64>,
    /// Continuous–discrete (default) or hold.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub form: Option<Form>,
    /// Errors-in-variables bias compensation of the first stage (default false).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bias_compensation: Option<bool>,
}

/// `"tuning"`: `{"paper": {...}}` or the physical fields. Decoded by hand ([`Tuning`]'s
/// `Deserialize`), not as an untagged enum: an untagged enum drops unknown fields of the variant
/// that matches (`{"paper": {…}, "form": "hold"}` would lose `form`) and loses the path of an
/// error inside a variant.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Tuning {
    /// The paper's raw parameterisation.
    Paper {
        /// The raw tuning.
        paper: PaperTuning,
    },
    /// Physical units.
    Physical(PhysicalTuning),
}

impl<'de> Deserialize<'de> for Tuning {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_map(TuningVisitor)
    }
}

/// The fields of [`PhysicalTuning`], as `Tuning`'s decoding checks keys before the derived
/// decoding sees them (a unit test keeps the list equal to the struct).
const PHYSICAL_FIELDS: &[&str] = &[
    "range_sigma_m",
    "position_random_walk_m2_per_s",
    "clock_random_walk_m2_per_s",
    "initial_position_sigma_m",
    "initial_clock_sigma_m",
    "form",
    "bias_compensation",
];

struct TuningVisitor;

impl<'de> serde::de::Visitor<'de> for TuningVisitor {
    type Value = Tuning;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("an object: {\"paper\": {...}} or the physical tuning fields")
    }

    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Tuning, A::Error> {
        // Every key is read through `map` with a seed that refuses what does not belong, so an
        // error names its full path (`tuning.paper.k`, `tuning.form`, `tuning.colour`).
        let Some(first) = map.next_key_seed(Key { paper_allowed: true })? else {
            return Ok(Tuning::Physical(PhysicalTuning::default()));
        };
        if first == "paper" {
            let paper = map.next_value::<PaperTuning>()?;
            if map.next_key_seed(Key { paper_allowed: false })?.is_some() {
                return Err(refuse(&mut map, "the paper's tuning stands alone: no physical field next to \"paper\""));
            }
            return Ok(Tuning::Paper { paper });
        }
        let rest = Physical { first: Some(first), map };
        PhysicalTuning::deserialize(serde::de::value::MapAccessDeserializer::new(rest)).map(Tuning::Physical)
    }
}

/// The error of a value refused whatever it is, read through the map so its path names the key.
fn refuse<'de, A: serde::de::MapAccess<'de>>(map: &mut A, message: &'static str) -> A::Error {
    match map.next_value_seed(Refuse(message)) {
        Err(e) => e,
        Ok(never) => match never {},
    }
}

/// A key of `tuning`: `paper` (only first) or a physical field.
struct Key {
    paper_allowed: bool,
}

impl<'de> serde::de::DeserializeSeed<'de> for Key {
    type Value = String;

    fn deserialize<D: serde::Deserializer<'de>>(self, deserializer: D) -> Result<String, D::Error> {
        let key = String::deserialize(deserializer)?;
        if key == "paper" && !self.paper_allowed {
            return Err(serde::de::Error::custom(
                "\"paper\" stands alone: give either the paper's tuning or the physical fields",
            ));
        }
        if key != "paper" && !PHYSICAL_FIELDS.contains(&key.as_str()) {
            return Err(serde::de::Error::custom(format!(
                "unknown field `{key}`, expected `paper` or one of `{}`",
                PHYSICAL_FIELDS.join("`, `")
            )));
        }
        Ok(key)
    }
}

/// The physical fields: the first key (already read) and then the rest of the map.
struct Physical<A> {
    first: Option<String>,
    map: A,
}

impl<'de, A: serde::de::MapAccess<'de>> serde::de::MapAccess<'de> for Physical<A> {
    type Error = A::Error;

    fn next_key_seed<K: serde::de::DeserializeSeed<'de>>(&mut self, seed: K) -> Result<Option<K::Value>, A::Error> {
        let key = match self.first.take() {
            Some(first) => first,
            None => match self.map.next_key_seed(Key { paper_allowed: false })? {
                Some(key) => key,
                None => return Ok(None),
            },
        };
        seed.deserialize(serde::de::value::StringDeserializer::<A::Error>::new(key)).map(Some)
    }

    fn next_value_seed<V: serde::de::DeserializeSeed<'de>>(&mut self, seed: V) -> Result<V::Value, A::Error> {
        self.map.next_value_seed(seed)
    }
}

/// A value that is refused whatever it is, with this message.
struct Refuse(&'static str);

impl<'de> serde::de::DeserializeSeed<'de> for Refuse {
    type Value = std::convert::Infallible;

    fn deserialize<D: serde::Deserializer<'de>>(self, _deserializer: D) -> Result<Self::Value, D::Error> {
        Err(serde::de::Error::custom(self.0))
    }
}

/// Initial estimate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Initial {
    /// Initial position (m); default the origin (the Earth's centre in ECEF: a cold start).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<Vec<f64>>,
    /// Initial clock bias (m); default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_bias: Option<f64>,
    /// Initial velocity-bias estimate â(0) (m/s) for the `*_velocity_bias` models; default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_bias: Option<Vec<f64>>,
}

/// Diagnostics settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct DiagnosticsConfig {
    /// Run the uniqueness test every this many epochs (default 1 = every epoch; 0 = never).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uniqueness_every: Option<u32>,
    /// Relative tolerance of the uniqueness test.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uniqueness_tolerance: Option<f64>,
    /// Window δ of the persistent-excitation diagnostics (s; default 10). The position models
    /// always report `diagnostics.excitation`; the clock-bias model reports it (C1, C2) when
    /// this is given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub excitation_window_s: Option<f64>,
}

/// The second stage (`"refinement"` of a session): a locally optimal filter on `(x, b, d)`
/// supervised by the Riccati observer (`docs/refinement.md`). Every field optional.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Refinement {
    /// On (default with physical tuning) or off (default with the paper's tuning: the pure
    /// observer).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub enabled: Option<bool>,
    /// Clock-bias random walk of the second stage, white frequency noise (m²/s; default 10).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_random_walk_m2_per_s: Option<f64>,
    /// Clock-drift random walk (m²/s³; default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drift_random_walk_m2_per_s3: Option<f64>,
    /// Prior σ of the drift when the stage engages (m/s; default 1000).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_drift_sigma_m_per_s: Option<f64>,
    /// Disagreement gate between the stages in combined 1-σ (default 6).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gate_sigmas: Option<f64>,
    /// Disagreement never counted below this distance (m; default max(100, 50 σ_ρ)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disagreement_floor_m: Option<f64>,
}

/// What a fix carries besides the estimate (`"output"` of a session). Both settings need an
/// Earth-fixed frame: the clock-bias model in 3-D with `frame` `ecef` or `auto` (under `auto`
/// an epoch whose sources make the frame local is refused, at `epochs[i].satellites`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// A reference point, ECEF (m): every fix then carries `enu_error`, its east/north/up
    /// offset from this point in the local frame at the point.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_position: Option<Vec<f64>>,
    /// Attach NMEA 0183 GGA, RMC and GSA sentences to every fix (`nmea`; default false).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nmea: Option<bool>,
}

/// How the receiver may move (`"dynamics"`): the second stage's motion model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Dynamics {
    /// Static and moving at once (an interacting multiple model): the default.
    #[default]
    Auto,
    /// It does not move.
    Static,
    /// Walking (white acceleration 0.5 m²/s³).
    Pedestrian,
    /// Cars, trains, ships (4 m²/s³).
    Vehicle,
    /// Aircraft (25 m²/s³).
    Airborne,
}

/// Which receiver clocks the ranges are biased by (`"clock_groups"`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ClockGroups {
    /// One clock per satellite system when the ids (or `system` fields) are GNSS ones, one
    /// clock otherwise: the default.
    #[default]
    Auto,
    /// One clock for every range.
    Single,
    /// One clock per satellite system (GPS with QZSS and SBAS; GLONASS; Galileo; BeiDou;
    /// NavIC); a source with no system shares the first clock.
    BySystem,
}

/// A session: which observer, on which data, tuned how.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SessionConfig {
    /// The model (`"clock_bias"`).
    pub model: Model,
    /// 2 or 3.
    pub dimension: usize,
    /// Frame of positions (default auto).
    #[serde(default)]
    pub frame: Frame,
    /// Initial estimate (default: origin, zero clock bias).
    #[serde(default)]
    pub initial: Initial,
    /// Tuning (default: physical defaults).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tuning: Option<Tuning>,
    /// Diagnostics settings.
    #[serde(default)]
    pub diagnostics: DiagnosticsConfig,
    /// The second stage (default: on with physical tuning, off with the paper's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refinement: Option<Refinement>,
    /// What fixes carry besides the estimate: error to a reference point, NMEA sentences.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output: Option<Output>,
    /// How the receiver may move (default `auto`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dynamics: Option<Dynamics>,
    /// Which receiver clocks the ranges are biased by (default `auto`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock_groups: Option<ClockGroups>,
    /// What the session takes: epochs (default) or a GNSS receiver's raw observations.
    #[serde(default)]
    pub input: super::Input,
    /// With `input: gnss`: how the raw observations are decoded and reduced.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gnss: Option<super::GnssInputConfig>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_physical_field_list_is_the_struct() {
        let all = PhysicalTuning {
            range_sigma_m: Some(1.0),
            position_random_walk_m2_per_s: Some(1.0),
            clock_random_walk_m2_per_s: Some(1.0),
            initial_position_sigma_m: Some(1.0),
            initial_clock_sigma_m: Some(1.0),
            form: Some(Form::Hold),
            bias_compensation: Some(true),
        };
        let value = serde_json::to_value(&all).unwrap();
        let keys: Vec<&str> = value.as_object().unwrap().keys().map(String::as_str).collect();
        let mut listed = PHYSICAL_FIELDS.to_vec();
        listed.sort_unstable();
        let mut keys = keys.clone();
        keys.sort_unstable();
        assert_eq!(keys, listed);
    }

    fn error_of(text: &str) -> crate::wire::FieldError {
        crate::wire::decode::<SessionConfig>(text).unwrap_err()
    }

    #[test]
    fn tuning_refuses_unknown_and_mixed_fields_naming_them() {
        let base = |tuning: &str| format!("{{\"model\": \"clock_bias\", \"dimension\": 3, \"tuning\": {tuning}}}");
        for (tuning, path) in [
            ("{\"paper\": {\"p0\": 1, \"q\": 1, \"v\": 0.01}, \"form\": \"hold\"}", "tuning.form"),
            ("{\"form\": \"hold\", \"paper\": {\"p0\": 1, \"q\": 1, \"v\": 0.01}}", "tuning.paper"),
            ("{\"colour\": 1}", "tuning.colour"),
            ("{\"range_sigma_m\": 1, \"colour\": 1}", "tuning.colour"),
            ("{\"paper\": {\"p0\": 1, \"q\": 1, \"v\": 0.01, \"w\": 1}}", "tuning.paper.w"),
            ("{\"paper\": {\"p0\": 1, \"q\": 1, \"v\": 0.01, \"k\": \"1\"}}", "tuning.paper.k"),
            ("{\"range_sigma_m\": \"2\"}", "tuning.range_sigma_m"),
            ("{\"paper\": {\"q\": 1, \"v\": 0.01}}", "tuning.paper.p0"),
            ("[1]", "tuning"),
        ] {
            let e = error_of(&base(tuning));
            assert_eq!((e.code, e.path.as_str()), (crate::wire::ErrorCode::InvalidField, path), "{tuning}: {e}");
        }
        let ok: SessionConfig = crate::wire::decode(&base("{\"range_sigma_m\": 1, \"form\": \"hold\"}")).unwrap();
        assert_eq!(
            ok.tuning,
            Some(Tuning::Physical(PhysicalTuning {
                range_sigma_m: Some(1.0),
                form: Some(Form::Hold),
                ..Default::default()
            }))
        );
        let paper: SessionConfig =
            crate::wire::decode(&base("{\"paper\": {\"p0\": 1, \"q\": 1, \"v\": 0.01}}")).unwrap();
        assert!(matches!(paper.tuning, Some(Tuning::Paper { .. })));
        let empty: SessionConfig = crate::wire::decode(&base("{}")).unwrap();
        assert_eq!(empty.tuning, Some(Tuning::Physical(PhysicalTuning::default())));
        // What is decoded serialises back to what was given.
        assert_eq!(serde_json::to_value(&paper.tuning).unwrap()["paper"]["k"], 1.0);
    }
}
