//! Where sessions outlive the process: the [`Store`] trait, what it keeps ([`StoredSession`]) and
//! how it is written ([`Write`]), with two implementations — [`sqlite::SqliteStore`] (the
//! default of `riccati-pnt serve`, one file in the data directory) and [`memory::MemoryStore`]
//! (`--ephemeral`, and tests that restart a server in-process).
//!
//! What is kept per session: its id, the SHA-256 of its token (never the token), its session
//! object as JSON, its creation and last-activity times, its **log** — every accepted batch as
//! the epochs' JSON (with its idempotency key and the batch's hash), every other input as its
//! bytes with its kind (a GNSS session's RTCM, RINEX and raw JSON), and the resets — and its fix
//! history as the exact JSON that was served. A restart rebuilds each session by replaying its
//! log through the same session code that took it live, which is deterministic: the rebuilt session is bit for bit the
//! one that stopped (`server::registry`). The trait also holds an opaque observer
//! [`Snapshot`] per session with the number of log entries it covers, so that replay can later
//! start from a snapshot instead of the session's creation without changing any store.
//!
//! The contract every backend keeps, and the server relies on:
//! - [`Store::commit`] returns only once its writes are durable (SQLite: the WAL is fsync'd),
//!   all of them or none, in the order given; calls from several threads may share one
//!   transaction (group commit), but each caller's writes stay atomic and ordered.
//! - A reader after a crash sees exactly the commits that returned `Ok` (and possibly the one in
//!   flight, whole or not at all).
//!
//! This module knows nothing of sessions, observers or HTTP: it stores strings and numbers the
//! server hands it. A networked database (Postgres, for several service processes) is one more
//! implementation of [`Store`]: the SQLite schema is plain SQL that maps table for table.

use std::fmt;

pub mod memory;
pub mod sqlite;

pub use memory::MemoryStore;
pub use sqlite::SqliteStore;

/// SHA-256 digest.
pub type Hash = [u8; 32];

/// Why a store could not load or commit.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StoreError {
    /// The database refused or failed (disk full, I/O error, corrupt file, locked by another
    /// process).
    #[error("store: {0}")]
    Backend(String),
    /// The store's writer is gone (the process is shutting down).
    #[error("store: the writer has stopped")]
    Closed,
    /// The data directory holds something this version cannot read.
    #[error("store: {0}")]
    Incompatible(String),
}

/// An accepted batch's idempotency key and the hash of its epochs, so a retry with the same
/// key can be told from a different batch under a reused key.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Idempotency {
    /// The client's key (1–255 visible ASCII characters).
    pub key: String,
    /// SHA-256 of the batch's epochs as stored.
    pub request_hash: Hash,
}

/// One entry of a session's log, in order.
#[derive(Clone, Debug, PartialEq)]
pub enum LogEntry {
    /// An accepted batch.
    Batch {
        /// Position in the session's log (0, 1, 2, … across resets too).
        seq: u64,
        /// The epochs, as the JSON array the server stored (floats round-trip exactly).
        epochs_json: String,
        /// The batch's idempotency key, if it had one.
        idempotency: Option<Idempotency>,
    },
    /// Any other input a session took, as the bytes it came as (a GNSS session's RTCM 3 chunk,
    /// RINEX observation or navigation file, raw JSON observations): replayed through the same
    /// code, in order, so decoders that keep state across inputs (a partial RTCM frame) come back
    /// exactly as they were.
    Input {
        /// Position in the session's log.
        seq: u64,
        /// What the bytes are, in the server's words (`observations/rtcm`, `navigation/rinex`, …);
        /// the store does not interpret it.
        kind: String,
        /// The input's bytes.
        body: Vec<u8>,
        /// The server's clock when it took the input (Unix seconds): a GNSS session dates an RTCM
        /// stream by it when nothing else can, so the replay must see the same time.
        now_unix_s: Option<f64>,
        /// The input's idempotency key, if it had one.
        idempotency: Option<Idempotency>,
    },
    /// `POST .../reset`: the observer restarted from the session object, keeping what follows.
    /// Everything logged before a reset is no longer needed and is deleted with it.
    Reset {
        /// Position in the session's log.
        seq: u64,
        /// The time the next epoch must be after (the last applied epoch's).
        t_floor: Option<f64>,
        /// Epochs applied before the reset (the counters carry on).
        epochs: u64,
        /// Batches applied before the reset.
        batches: u64,
        /// The last fix before the reset, as JSON (NMEA's speed is taken from it).
        last_fix_json: Option<String>,
    },
}

impl LogEntry {
    /// The entry's position in its session's log.
    pub fn seq(&self) -> u64 {
        match self {
            Self::Batch { seq, .. } | Self::Input { seq, .. } | Self::Reset { seq, .. } => *seq,
        }
    }
}

/// A fix as served: its time and its exact JSON.
#[derive(Clone, Debug, PartialEq)]
pub struct StoredFix {
    /// The fix's `t` (strictly increasing within a session).
    pub t: f64,
    /// The fix object's JSON text.
    pub json: String,
}

/// An opaque observer state that replaces replaying the first `covers_seq + 1` log entries.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    /// The last log entry the snapshot includes.
    pub covers_seq: u64,
    /// Epochs applied up to it.
    pub epochs: u64,
    /// The state, in whatever encoding its producer chose.
    pub state: Vec<u8>,
}

/// A session's row.
#[derive(Clone, Debug, PartialEq)]
pub struct SessionRecord {
    /// The session id.
    pub id: String,
    /// SHA-256 of the token.
    pub token_hash: Hash,
    /// The session object as accepted, JSON.
    pub config_json: String,
    /// Creation time (Unix seconds).
    pub created_unix_s: f64,
    /// Last activity (Unix seconds): a batch, a reset, or a subscriber seen by the reaper.
    pub last_active_unix_s: f64,
}

/// Everything a store keeps of one session.
#[derive(Clone, Debug, PartialEq)]
pub struct StoredSession {
    /// The session's row.
    pub record: SessionRecord,
    /// The log since the last reset (or creation), oldest first.
    pub log: Vec<LogEntry>,
    /// The fix history, oldest first.
    pub fixes: Vec<StoredFix>,
    /// The latest snapshot, if any was written.
    pub snapshot: Option<Snapshot>,
}

/// One durable change. A [`Store::commit`] applies a list of them atomically, in order.
#[derive(Clone, Debug, PartialEq)]
pub enum Write {
    /// A new session.
    CreateSession(SessionRecord),
    /// Remove a session and everything it kept.
    DeleteSession {
        /// Its id.
        id: String,
    },
    /// Append to a session's log; a [`LogEntry::Reset`] also deletes the entries before it.
    Append {
        /// The session.
        session: String,
        /// The entry (its `seq` follows the last one).
        entry: LogEntry,
        /// The session's last activity, now.
        last_active_unix_s: f64,
    },
    /// Add fixes to a session's history.
    AddFixes {
        /// The session.
        session: String,
        /// The fixes, oldest first, each later than every fix already kept.
        fixes: Vec<StoredFix>,
    },
    /// Drop a session's fixes with `t` below `before_t` (the history's oldest kept).
    TrimFixes {
        /// The session.
        session: String,
        /// The oldest `t` that stays.
        before_t: f64,
    },
    /// Record activity without a batch (a session kept alive by its subscribers).
    Touch {
        /// The session.
        session: String,
        /// Last activity (Unix seconds).
        last_active_unix_s: f64,
    },
    /// Replace a session's snapshot.
    PutSnapshot {
        /// The session.
        session: String,
        /// The snapshot.
        snapshot: Snapshot,
    },
}

/// A place where sessions outlive the process. Calls block (the server makes them from its
/// blocking pool); every method may be called from many threads at once.
pub trait Store: Send + Sync + fmt::Debug {
    /// The row of every session kept, oldest first.
    fn records(&self) -> Result<Vec<SessionRecord>, StoreError>;

    /// Everything kept of one session (`None`: no such session). A restart loads sessions one
    /// at a time, so it never holds more than a few of them at once.
    fn load_session(&self, id: &str) -> Result<Option<StoredSession>, StoreError>;

    /// Every session kept.
    fn load(&self) -> Result<Vec<StoredSession>, StoreError> {
        let mut all = Vec::new();
        for record in self.records()? {
            all.extend(self.load_session(&record.id)?);
        }
        Ok(all)
    }

    /// Make `writes` durable, atomically and in order; returns once they are. Concurrent calls
    /// may be grouped into one transaction (one fsync for all of them).
    fn commit(&self, writes: Vec<Write>) -> Result<(), StoreError>;

    /// Whether nothing outlives the process (`--ephemeral`).
    fn is_ephemeral(&self) -> bool;

    /// What and where, for the log line at start (`sqlite:/path/to/sessions.sqlite3`).
    fn describe(&self) -> String;

    /// Finish what is queued and release the store (at shutdown); later commits fail.
    fn close(&self) {}
}

/// SHA-256 of `bytes`.
pub fn sha256(bytes: &[u8]) -> Hash {
    use sha2::Digest;
    sha2::Sha256::digest(bytes).into()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sha256_of_the_empty_string() {
        let hex: String = sha256(b"").iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(hex, "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
    }
}
