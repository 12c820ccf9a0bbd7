//! The in-memory [`Store`]: `--ephemeral` (nothing survives the process, commits cost nothing)
//! and tests that restart a server in-process on the same store to check what a restart
//! rebuilds. It keeps exactly what the SQLite store keeps, by the same rules.

use std::collections::BTreeMap;
use std::sync::{Mutex, PoisonError};

use super::{LogEntry, SessionRecord, Store, StoreError, StoredSession, Write};

/// Sessions in a map; a commit is a few map operations under one lock.
#[derive(Debug, Default)]
pub struct MemoryStore {
    sessions: Mutex<BTreeMap<String, StoredSession>>,
    /// `--ephemeral`: the server's own memory is the only copy, so [`Store::load`] is never
    /// needed and nothing is kept at all.
    discard: bool,
}

impl MemoryStore {
    /// A store that keeps everything in memory, for as long as it lives (tests).
    pub fn new() -> Self {
        Self::default()
    }

    /// `--ephemeral`: commits are accepted and dropped (the registry is the only copy).
    pub fn discarding() -> Self {
        Self { sessions: Mutex::default(), discard: true }
    }
}

impl Store for MemoryStore {
    fn records(&self) -> Result<Vec<SessionRecord>, StoreError> {
        let sessions = self.sessions.lock().unwrap_or_else(PoisonError::into_inner);
        let mut records: Vec<SessionRecord> = sessions.values().map(|s| s.record.clone()).collect();
        records.sort_by(|a, b| a.created_unix_s.total_cmp(&b.created_unix_s).then_with(|| a.id.cmp(&b.id)));
        Ok(records)
    }

    fn load_session(&self, id: &str) -> Result<Option<StoredSession>, StoreError> {
        Ok(self.sessions.lock().unwrap_or_else(PoisonError::into_inner).get(id).cloned())
    }

    fn commit(&self, writes: Vec<Write>) -> Result<(), StoreError> {
        if self.discard {
            return Ok(());
        }
        let mut sessions = self.sessions.lock().unwrap_or_else(PoisonError::into_inner);
        for write in writes {
            apply(&mut sessions, write);
        }
        Ok(())
    }

    fn is_ephemeral(&self) -> bool {
        self.discard
    }

    fn describe(&self) -> String {
        if self.discard { "memory (ephemeral)".into() } else { "memory".into() }
    }
}

fn apply(sessions: &mut BTreeMap<String, StoredSession>, write: Write) {
    match write {
        Write::CreateSession(record) => {
            let id = record.id.clone();
            sessions.insert(id, StoredSession { record, log: Vec::new(), fixes: Vec::new(), snapshot: None });
        }
        Write::DeleteSession { id } => {
            sessions.remove(&id);
        }
        Write::Append { session, entry, last_active_unix_s } => {
            if let Some(s) = sessions.get_mut(&session) {
                if matches!(entry, LogEntry::Reset { .. }) {
                    s.log.clear();
                    s.snapshot = None;
                }
                s.log.push(entry);
                s.record.last_active_unix_s = last_active_unix_s;
            }
        }
        Write::AddFixes { session, fixes } => {
            if let Some(s) = sessions.get_mut(&session) {
                s.fixes.extend(fixes);
            }
        }
        Write::TrimFixes { session, before_t } => {
            if let Some(s) = sessions.get_mut(&session) {
                s.fixes.retain(|f| f.t >= before_t);
            }
        }
        Write::Touch { session, last_active_unix_s } => {
            if let Some(s) = sessions.get_mut(&session) {
                s.record.last_active_unix_s = last_active_unix_s;
            }
        }
        Write::PutSnapshot { session, snapshot } => {
            if let Some(s) = sessions.get_mut(&session) {
                s.snapshot = Some(snapshot);
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::store::{Idempotency, Snapshot, StoredFix};

    /// The same sequence of writes for every backend; returns what `load` must then give.
    pub(crate) fn exercise(store: &dyn Store) -> Vec<StoredSession> {
        let record = |id: &str| SessionRecord {
            id: id.into(),
            token_hash: [7; 32],
            config_json: "{\"model\":\"clock_bias\",\"dimension\":3}".into(),
            created_unix_s: 1.5,
            last_active_unix_s: 1.5,
        };
        let batch = |seq: u64, key: Option<&str>| LogEntry::Batch {
            seq,
            epochs_json: format!("[{{\"t\":{seq}.0,\"satellites\":[]}}]"),
            idempotency: key.map(|k| Idempotency { key: k.into(), request_hash: [seq as u8; 32] }),
        };
        let input = |seq: u64| LogEntry::Input {
            seq,
            kind: "observations/rtcm".into(),
            body: vec![0xd3, 0x00, 0xff, seq as u8],
            now_unix_s: Some(1.35e9 + 0.25),
            idempotency: Some(Idempotency { key: format!("in{seq}"), request_hash: [9; 32] }),
        };
        let fix = |t: f64| StoredFix { t, json: format!("{{\"t\":{t}}}") };
        store.commit(vec![Write::CreateSession(record("a")), Write::CreateSession(record("b"))]).unwrap();
        store
            .commit(vec![
                Write::Append { session: "a".into(), entry: batch(0, Some("k0")), last_active_unix_s: 2.0 },
                Write::AddFixes { session: "a".into(), fixes: vec![fix(0.0), fix(0.5)] },
            ])
            .unwrap();
        store
            .commit(vec![
                Write::Append { session: "a".into(), entry: batch(1, None), last_active_unix_s: 3.0 },
                Write::AddFixes { session: "a".into(), fixes: vec![fix(1.0)] },
                Write::TrimFixes { session: "a".into(), before_t: 0.5 },
                Write::PutSnapshot {
                    session: "a".into(),
                    snapshot: Snapshot { covers_seq: 1, epochs: 3, state: vec![1, 2, 3] },
                },
            ])
            .unwrap();
        // b: a batch, then a reset that drops it, then one more batch.
        store
            .commit(vec![
                Write::Append { session: "b".into(), entry: batch(0, None), last_active_unix_s: 2.0 },
                Write::Append {
                    session: "b".into(),
                    entry: LogEntry::Reset {
                        seq: 1,
                        t_floor: Some(0.0),
                        epochs: 1,
                        batches: 1,
                        last_fix_json: Some("{\"t\":0.0}".into()),
                    },
                    last_active_unix_s: 4.0,
                },
                Write::Append { session: "b".into(), entry: batch(2, Some("k2")), last_active_unix_s: 5.0 },
                Write::Append { session: "b".into(), entry: input(3), last_active_unix_s: 5.5 },
                Write::Touch { session: "b".into(), last_active_unix_s: 6.0 },
            ])
            .unwrap();
        store.commit(vec![Write::CreateSession(record("c")), Write::DeleteSession { id: "c".into() }]).unwrap();
        let mut a = StoredSession {
            record: record("a"),
            log: vec![batch(0, Some("k0")), batch(1, None)],
            fixes: vec![fix(0.5), fix(1.0)],
            snapshot: Some(Snapshot { covers_seq: 1, epochs: 3, state: vec![1, 2, 3] }),
        };
        a.record.last_active_unix_s = 3.0;
        let mut b = StoredSession {
            record: record("b"),
            log: vec![
                LogEntry::Reset {
                    seq: 1,
                    t_floor: Some(0.0),
                    epochs: 1,
                    batches: 1,
                    last_fix_json: Some("{\"t\":0.0}".into()),
                },
                batch(2, Some("k2")),
                input(3),
            ],
            fixes: vec![],
            snapshot: None,
        };
        b.record.last_active_unix_s = 6.0;
        vec![a, b]
    }

    #[test]
    fn memory_store_keeps_what_it_is_given() {
        let store = MemoryStore::new();
        let expected = exercise(&store);
        assert_eq!(store.load().unwrap(), expected);
        let ephemeral = MemoryStore::discarding();
        exercise(&ephemeral);
        assert!(ephemeral.load().unwrap().is_empty());
    }
}
