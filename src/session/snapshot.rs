//! A session's snapshot: its whole state as bytes ([`Session::snapshot`]), and the session
//! rebuilt from them ([`Session::restored`]) bit for bit, so that the fixes after a restart from a
//! snapshot are the fixes of a session that never stopped (`crate::persist`; the server writes
//! one every `--snapshot-every` epochs, `docs/service.md`).
//!
//! The bytes start with a magic and the layout fingerprint of the session's types (its model's,
//! at its dimension and state size, and every part around it): bytes written by another layout
//! — another version of the estimator, another model — are refused, never misread.

use crate::persist::{Layout, Persist, PersistError, Reader, Writer, persist_struct};
use crate::wire;

use super::{Counters, Session};

/// The first bytes of a snapshot (the last one is the encoding's version).
const MAGIC: &[u8; 8] = b"rpnt-ss1";

/// `Persist` for a type of the JSON contract, by its JSON (exact for `f64`: `serde_json`'s
/// `float_roundtrip`), used for the fixes a session keeps. JSON that does not serialise (it
/// cannot happen for these types) is written empty, which does not load.
macro_rules! persist_json {
    ($ty:ty) => {
        impl $crate::persist::Persist for $ty {
            fn save(&self, w: &mut $crate::persist::Writer) {
                $crate::persist::Persist::save(&serde_json::to_string(self).unwrap_or_default(), w);
            }

            fn load(r: &mut $crate::persist::Reader<'_>) -> Result<Self, $crate::persist::PersistError> {
                let text = <String as $crate::persist::Persist>::load(r)?;
                serde_json::from_str(&text).map_err(|e| r.error(format!("{}: {e}", stringify!($ty))))
            }

            fn layout(l: &mut $crate::persist::Layout) {
                l.name(concat!("json ", stringify!($ty)));
            }
        }
    };
}
pub(crate) use persist_json;

persist_json!(wire::Fix);
persist_struct!([] Counters { epochs, batches });

/// What the model behind `Box<dyn ModelSession>` adds to a snapshot: every model type that is
/// `Persist` has it.
pub(crate) trait ModelState {
    /// Append the model's state.
    fn save_state(&self, w: &mut Writer);
    /// Replace the model's state by the one in `r` (the model type is the session object's).
    fn restore_state(&mut self, r: &mut Reader<'_>) -> Result<(), PersistError>;
    /// The layout of the model's type.
    fn state_layout(&self, l: &mut Layout);
}

impl<T: Persist> ModelState for T {
    fn save_state(&self, w: &mut Writer) {
        self.save(w);
    }

    fn restore_state(&mut self, r: &mut Reader<'_>) -> Result<(), PersistError> {
        *self = T::load(r)?;
        Ok(())
    }

    fn state_layout(&self, l: &mut Layout) {
        T::layout(l);
    }
}

impl Session {
    /// The fingerprint of this session's state layout.
    fn layout(&self) -> u64 {
        let mut l = Layout::default();
        l.name("Session");
        self.model.state_layout(&mut l);
        <super::fix::FixOutputs as Persist>::layout(&mut l);
        Counters::layout(&mut l);
        Option::<wire::Fix>::layout(&mut l);
        Option::<f64>::layout(&mut l);
        Option::<Box<super::gnss_input::GnssInput>>::layout(&mut l);
        l.value()
    }

    /// Everything the session holds besides its session object, as bytes that
    /// [`Self::restored`] turns back into this session.
    pub fn snapshot(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.raw(MAGIC);
        self.layout().save(&mut w);
        let Self { config: _, model, outputs, counters, last_fix, t_floor, gnss } = self;
        model.save_state(&mut w);
        outputs.save(&mut w);
        counters.save(&mut w);
        last_fix.save(&mut w);
        t_floor.save(&mut w);
        gnss.save(&mut w);
        w.into_bytes()
    }

    /// This session (as built from its session object, which gives the model its type) with the
    /// state of `bytes`, written by [`Self::snapshot`] of a session of the same session object.
    pub fn restored(&self, bytes: &[u8]) -> Result<Self, PersistError> {
        let mut r = Reader::new(bytes);
        if r.raw(MAGIC.len())? != MAGIC {
            return Err(PersistError { at: 0, what: "not a session snapshot of this version".into() });
        }
        let layout = u64::load(&mut r)?;
        if layout != self.layout() {
            return Err(r.error(format!(
                "written by another state layout ({layout:#018x}, this build's is {:#018x}): another version \
                 of the estimator, or another session object",
                self.layout()
            )));
        }
        let mut next = self.clone();
        next.model.restore_state(&mut r)?;
        next.outputs = Persist::load(&mut r)?;
        next.counters = Persist::load(&mut r)?;
        next.last_fix = Persist::load(&mut r)?;
        next.t_floor = Persist::load(&mut r)?;
        next.gnss = Persist::load(&mut r)?;
        r.finish()?;
        Ok(next)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::gnss_input::{InputContext, NavigationInput, ObservationInput};

    const GMSD7: &[u8] = include_bytes!("../../fixtures/rtcm/GMSD7_20121014.rtcm3");
    const GMSD7_NAV: &[u8] = include_bytes!("../../fixtures/rtcm/GMSD7_20121014.nav");

    fn session(json: &str) -> Session {
        Session::new(wire::decode(json).unwrap()).unwrap()
    }

    fn restarted(config: &str, s: &Session) -> Session {
        let restored = session(config).restored(&s.snapshot()).unwrap();
        assert_eq!(format!("{restored:?}"), format!("{s:?}"), "every field comes back");
        restored
    }

    /// A GNSS session fed an RTCM 3 stream in chunks that end mid-frame and mid-epoch, restored
    /// from its snapshot after every chunk, answers exactly as one that never stopped: the
    /// decoders' partial frames, the epoch being assembled and the navigation data come back.
    #[test]
    fn a_gnss_session_restored_between_any_two_chunks_gives_the_same_replies() {
        let config = r#"{"model": "clock_bias", "dimension": 3, "input": "gnss",
            "gnss": {"reference_time": {"week": 1710, "tow_s": 0}, "beidou_msm_time": "gps"}}"#;
        let context = InputContext::default();
        let mut continuous = session(config);
        let mut restarting = session(config);
        for s in [&mut continuous, &mut restarting] {
            s.process_navigation(NavigationInput::Rinex(GMSD7_NAV), &context).unwrap();
        }
        let mut fixes = 0;
        for chunk in GMSD7.chunks(7_919) {
            let a = continuous.process_observations(ObservationInput::Rtcm(chunk), &context).unwrap().reply;
            restarting = restarted(config, &restarting);
            let b = restarting.process_observations(ObservationInput::Rtcm(chunk), &context).unwrap().reply;
            assert_eq!(serde_json::to_string(&a).unwrap(), serde_json::to_string(&b).unwrap());
            fixes += a.fixes.len();
        }
        assert!(fixes > 200, "{fixes} fixes");
        let a = continuous.process_observations(ObservationInput::RtcmEnd, &context).unwrap().reply;
        let b = restarted(config, &restarting).process_observations(ObservationInput::RtcmEnd, &context).unwrap().reply;
        assert_eq!(serde_json::to_string(&a).unwrap(), serde_json::to_string(&b).unwrap());
    }

    /// Bytes of another session object's layout, or cut, or changed, are refused: never a
    /// panic, never a session built from garbage.
    #[test]
    fn snapshots_of_another_layout_or_damaged_ones_are_refused() {
        let config = r#"{"model": "clock_bias", "dimension": 3}"#;
        let mut s = session(config);
        let epochs: Vec<wire::Epoch> =
            crate::sim::generate_3d("gps-static", &crate::sim::ScenarioConfig::default_for("gps-static").unwrap())
                .unwrap()
                .iter()
                .take(20)
                .map(|e| super::super::convert::wire_epoch(&e.epoch, None))
                .collect();
        s.process_batch(&epochs).unwrap();
        let bytes = s.snapshot();
        for other in [
            r#"{"model": "clock_bias", "dimension": 3, "clock_groups": "single"}"#,
            r#"{"model": "clock_bias", "dimension": 2}"#,
            r#"{"model": "range", "dimension": 3, "tuning": {"paper": {"k": 1, "p0": 1, "q": 1, "v": 0.1}}}"#,
        ] {
            let e = session(other).restored(&bytes).unwrap_err();
            assert!(e.what.contains("another state layout"), "{other}: {e}");
        }
        for cut in (0..bytes.len()).step_by(61) {
            assert!(session(config).restored(&bytes[..cut]).is_err(), "cut at {cut}");
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(session(config).restored(&longer).is_err());
        let mut flipped = bytes.clone();
        flipped[3] ^= 1;
        assert!(session(config).restored(&flipped).is_err());
        // Every byte changed in turn: an error or a session, never a panic.
        for i in (16..bytes.len()).step_by(13) {
            let mut changed = bytes.clone();
            changed[i] = changed[i].wrapping_add(0x5a);
            let _ = session(config).restored(&changed);
        }
        assert!(session(config).restored(&bytes).is_ok());
    }
}
