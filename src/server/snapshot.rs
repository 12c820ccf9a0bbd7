//! What the service keeps in a session's snapshot besides the session's own state
//! (`session::Session::snapshot`): the bytes of input logged since the last reset (the quota)
//! and the idempotency keys with their replies, so that a restart from a snapshot answers a
//! retried request as the server that took it would. Written every `--snapshot-every-epochs`
//! epochs by the registry after the batch that reached it; read by the registry's restore,
//! which then replays only the log after it (`docs/service.md`).

use crate::persist::{Layout, Persist, PersistError, Reader, Writer, persist_struct};
use crate::session::{ObservationOutcome, Session};
use crate::wire;

use super::registry::{Remembered, Reply};

/// The first bytes of the service's part (the last one is the encoding's version).
const MAGIC: &[u8; 8] = b"rpnt-sv1";

/// A session's snapshot as the service writes it.
pub(super) struct ServiceSnapshot {
    /// Bytes of input logged since the last reset, up to the snapshot.
    pub log_bytes: usize,
    /// The idempotency keys remembered, oldest first.
    pub remembered: Vec<Remembered>,
    /// `Session::snapshot`.
    pub session: Vec<u8>,
}

persist_struct!([] ServiceSnapshot { log_bytes, remembered, session });
persist_struct!([] Remembered { key, hash, first_t, count, reply });

crate::persist::persist_enum!([] Reply {
    0 => Epochs,
    1 => Observations(outcome: Box<ObservationOutcome>),
    2 => Navigation(reply: Box<wire::NavigationReply>),
});

impl ServiceSnapshot {
    /// The bytes the store keeps.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.raw(MAGIC);
        Layout::of::<Self>().save(&mut w);
        self.save(&mut w);
        w.into_bytes()
    }

    /// The snapshot in `bytes`, and the session it holds rebuilt on `fresh` (the session as its
    /// session object builds it).
    pub fn from_bytes(bytes: &[u8], fresh: &Session) -> Result<(Self, Session), PersistError> {
        let mut r = Reader::new(bytes);
        if r.raw(MAGIC.len())? != MAGIC {
            return Err(PersistError { at: 0, what: "not a service snapshot of this version".into() });
        }
        if u64::load(&mut r)? != Layout::of::<Self>() {
            return Err(r.error("written by another layout of the service's snapshot"));
        }
        let snapshot = Self::load(&mut r)?;
        r.finish()?;
        let session = fresh.restored(&snapshot.session)?;
        Ok((snapshot, session))
    }
}
