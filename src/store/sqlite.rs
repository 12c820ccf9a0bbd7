//! The default [`Store`]: SQLite (compiled in through `rusqlite`'s `bundled` feature), one file
//! `sessions.sqlite3` in the data directory.
//!
//! - **Durability.** WAL journal with `synchronous = FULL`: a commit returns after the WAL is
//!   fsync'd, so a `kill -9` or a power cut loses no acknowledged batch. The file is opened with
//!   `locking_mode = EXCLUSIVE`, so a second server on the same data directory fails at start
//!   instead of interleaving its writes.
//! - **Group commit.** One writer thread owns the connection. [`Store::commit`] hands it the
//!   writes and waits; the thread takes every job queued meanwhile (up to [`MAX_GROUP`]) into one
//!   transaction — one fsync for all of them — and answers each. If the group's transaction
//!   fails, each job is retried alone, so one bad job cannot fail the others.
//! - **Schema** (version [`SCHEMA_VERSION`] in `meta`): `sessions` (one row per session),
//!   `log` (batches, other inputs and resets by `(session, seq)`), `fixes` (the history by `(session, t)`),
//!   `snapshots` (one per session). Plain SQL types, so a Postgres store is the same tables.

use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::sync::{Mutex, PoisonError};
use std::thread::JoinHandle;

use rusqlite::{Connection, OptionalExtension, params};

use super::{Hash, Idempotency, LogEntry, SessionRecord, Snapshot, Store, StoreError, StoredFix, StoredSession, Write};

/// The file in the data directory.
pub const FILE_NAME: &str = "sessions.sqlite3";
/// The layout this code reads and writes; another one in `meta` refuses to start.
pub const SCHEMA_VERSION: i64 = 1;
/// Most commit calls grouped into one transaction: bounds the latency the first of them waits
/// for the others (each is at most one batch, ≲ 1000 epochs of JSON).
pub const MAX_GROUP: usize = 64;

/// The connection's settings. WAL with `synchronous = FULL`: a commit is durable when it
/// returns. The WAL is checkpointed into the database every 16 384 pages (64 MiB) rather than
/// SQLite's 1000: a 1000-epoch batch writes ≈ 4.5 MB, so the default would checkpoint (and fsync
/// the database file) on nearly every commit.
const PRAGMAS: &str = "PRAGMA locking_mode = EXCLUSIVE; PRAGMA journal_mode = WAL; PRAGMA synchronous = FULL; \
                       PRAGMA wal_autocheckpoint = 16384; PRAGMA journal_size_limit = 67108864;";

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS sessions (
    id TEXT PRIMARY KEY,
    token_hash BLOB NOT NULL,
    config TEXT NOT NULL,
    created_unix_s REAL NOT NULL,
    last_active_unix_s REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS log (
    session TEXT NOT NULL,
    seq INTEGER NOT NULL,
    kind TEXT NOT NULL CHECK (kind IN ('batch', 'input', 'reset')),
    epochs TEXT,
    input_kind TEXT,
    body BLOB,
    now_unix_s REAL,
    idempotency_key TEXT,
    request_hash BLOB,
    t_floor REAL,
    epochs_before INTEGER,
    batches_before INTEGER,
    last_fix TEXT,
    PRIMARY KEY (session, seq)
);
CREATE TABLE IF NOT EXISTS fixes (
    session TEXT NOT NULL,
    t REAL NOT NULL,
    fix TEXT NOT NULL,
    PRIMARY KEY (session, t)
);
CREATE TABLE IF NOT EXISTS snapshots (
    session TEXT PRIMARY KEY,
    covers_seq INTEGER NOT NULL,
    epochs INTEGER NOT NULL,
    state BLOB NOT NULL
);
";

enum Job {
    Commit { writes: Vec<Write>, done: mpsc::SyncSender<Result<(), StoreError>> },
    Records { done: mpsc::SyncSender<Result<Vec<SessionRecord>, StoreError>> },
    Load { id: String, done: mpsc::SyncSender<Result<Option<StoredSession>, StoreError>> },
}

/// SQLite in a data directory, written by one thread with group commits.
#[derive(Debug)]
pub struct SqliteStore {
    path: PathBuf,
    jobs: Mutex<Option<mpsc::Sender<Job>>>,
    writer: Mutex<Option<JoinHandle<()>>>,
}

fn backend(e: rusqlite::Error) -> StoreError {
    StoreError::Backend(e.to_string())
}

impl SqliteStore {
    /// Open (creating if needed) the store in `dir`: the directory, the file, the schema, and
    /// the exclusive lock on it.
    pub fn open(dir: &Path) -> Result<Self, StoreError> {
        std::fs::create_dir_all(dir)
            .map_err(|e| StoreError::Backend(format!("cannot create the data directory {}: {e}", dir.display())))?;
        let path = dir.join(FILE_NAME);
        let mut connection = Connection::open(&path).map_err(backend)?;
        connection.execute_batch(PRAGMAS).map_err(backend)?;
        // The first write takes the exclusive lock (held until the connection closes).
        let tx = connection.transaction().map_err(|e| match e.sqlite_error_code() {
            Some(rusqlite::ErrorCode::DatabaseBusy | rusqlite::ErrorCode::DatabaseLocked) => StoreError::Backend(
                format!("{} is in use by another process (one server per data directory)", path.display()),
            ),
            _ => backend(e),
        })?;
        tx.execute_batch(SCHEMA).map_err(|e| match e.sqlite_error_code() {
            Some(rusqlite::ErrorCode::DatabaseBusy | rusqlite::ErrorCode::DatabaseLocked) => StoreError::Backend(
                format!("{} is in use by another process (one server per data directory)", path.display()),
            ),
            _ => backend(e),
        })?;
        let version: Option<String> = tx
            .query_row("SELECT value FROM meta WHERE key = 'schema_version'", [], |r| r.get(0))
            .optional()
            .map_err(backend)?;
        match version {
            None => {
                tx.execute("INSERT INTO meta (key, value) VALUES ('schema_version', ?1)", [SCHEMA_VERSION.to_string()])
                    .map_err(backend)?;
            }
            Some(v) if v == SCHEMA_VERSION.to_string() => {}
            Some(v) => {
                return Err(StoreError::Incompatible(format!(
                    "{} has schema version {v}; this build reads version {SCHEMA_VERSION}",
                    path.display()
                )));
            }
        }
        tx.commit().map_err(backend)?;
        let (sender, receiver) = mpsc::channel();
        let writer = std::thread::Builder::new()
            .name("store-writer".into())
            .spawn(move || run_writer(connection, &receiver))
            .map_err(|e| StoreError::Backend(format!("cannot start the store's writer thread: {e}")))?;
        Ok(Self { path, jobs: Mutex::new(Some(sender)), writer: Mutex::new(Some(writer)) })
    }

    /// The database file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn send(&self, job: Job) -> Result<(), StoreError> {
        let jobs = self.jobs.lock().unwrap_or_else(PoisonError::into_inner);
        jobs.as_ref().ok_or(StoreError::Closed)?.send(job).map_err(|_| StoreError::Closed)
    }

    /// Finish the queued commits, checkpoint the WAL into the database file and close it.
    /// Later calls fail with [`StoreError::Closed`]. Also done on drop.
    pub fn close(&self) {
        drop(self.jobs.lock().unwrap_or_else(PoisonError::into_inner).take());
        if let Some(writer) = self.writer.lock().unwrap_or_else(PoisonError::into_inner).take() {
            let _ = writer.join();
        }
    }
}

impl Drop for SqliteStore {
    fn drop(&mut self) {
        self.close();
    }
}

impl Store for SqliteStore {
    fn records(&self) -> Result<Vec<SessionRecord>, StoreError> {
        let (done, answer) = mpsc::sync_channel(1);
        self.send(Job::Records { done })?;
        answer.recv().map_err(|_| StoreError::Closed)?
    }

    fn load_session(&self, id: &str) -> Result<Option<StoredSession>, StoreError> {
        let (done, answer) = mpsc::sync_channel(1);
        self.send(Job::Load { id: id.to_string(), done })?;
        answer.recv().map_err(|_| StoreError::Closed)?
    }

    fn commit(&self, writes: Vec<Write>) -> Result<(), StoreError> {
        if writes.is_empty() {
            return Ok(());
        }
        let (done, answer) = mpsc::sync_channel(1);
        self.send(Job::Commit { writes, done })?;
        answer.recv().map_err(|_| StoreError::Closed)?
    }

    fn is_ephemeral(&self) -> bool {
        false
    }

    fn describe(&self) -> String {
        format!("sqlite:{}", self.path.display())
    }

    fn close(&self) {
        SqliteStore::close(self);
    }
}

/// The writer thread: group what is queued, commit once, answer everyone.
fn run_writer(mut connection: Connection, jobs: &mpsc::Receiver<Job>) {
    while let Ok(first) = jobs.recv() {
        let mut group = Vec::new();
        let mut next = Some(first);
        while let Some(job) = next.take() {
            match job {
                // Reads come at start-up; commit what came before them, then read.
                Job::Records { done } => {
                    commit_group(&mut connection, std::mem::take(&mut group));
                    let _ = done.send(records(&connection));
                }
                Job::Load { id, done } => {
                    commit_group(&mut connection, std::mem::take(&mut group));
                    let _ = done.send(load_session(&connection, &id));
                }
                Job::Commit { writes, done } => group.push((writes, done)),
            }
            if group.len() < MAX_GROUP {
                next = jobs.try_recv().ok();
            }
        }
        commit_group(&mut connection, group);
    }
    let _ = connection.execute_batch("PRAGMA wal_checkpoint(TRUNCATE);");
}

type Pending = (Vec<Write>, mpsc::SyncSender<Result<(), StoreError>>);

fn commit_group(connection: &mut Connection, group: Vec<Pending>) {
    if group.is_empty() {
        return;
    }
    let all = || group.iter().flat_map(|(writes, _)| writes.iter());
    match transaction(connection, all()) {
        Ok(()) => {
            for (_, done) in group {
                let _ = done.send(Ok(()));
            }
        }
        Err(e) if group.len() == 1 => {
            let _ = group.into_iter().next().map(|(_, done)| done.send(Err(e)));
        }
        Err(_) => {
            for (writes, done) in group {
                let _ = done.send(transaction(connection, writes.iter()));
            }
        }
    }
}

fn transaction<'a>(connection: &mut Connection, writes: impl Iterator<Item = &'a Write>) -> Result<(), StoreError> {
    let tx = connection.transaction().map_err(backend)?;
    for write in writes {
        apply(&tx, write).map_err(backend)?;
    }
    tx.commit().map_err(backend)
}

fn apply(tx: &rusqlite::Transaction<'_>, write: &Write) -> rusqlite::Result<()> {
    match write {
        Write::CreateSession(r) => {
            tx.prepare_cached(
                "INSERT INTO sessions (id, token_hash, config, created_unix_s, last_active_unix_s) VALUES (?1, ?2, ?3, ?4, ?5)",
            )?
            .execute(params![r.id, &r.token_hash[..], r.config_json, r.created_unix_s, r.last_active_unix_s])?;
        }
        Write::DeleteSession { id } => {
            for table in ["log", "fixes", "snapshots"] {
                tx.prepare_cached(&format!("DELETE FROM {table} WHERE session = ?1"))?.execute([id])?;
            }
            tx.prepare_cached("DELETE FROM sessions WHERE id = ?1")?.execute([id])?;
        }
        Write::Append { session, entry, last_active_unix_s } => {
            match entry {
                LogEntry::Batch { seq, epochs_json, idempotency } => {
                    tx.prepare_cached(
                        "INSERT INTO log (session, seq, kind, epochs, idempotency_key, request_hash) \
                         VALUES (?1, ?2, 'batch', ?3, ?4, ?5)",
                    )?
                    .execute(params![
                        session,
                        i64::try_from(*seq).unwrap_or(i64::MAX),
                        epochs_json,
                        idempotency.as_ref().map(|i| i.key.as_str()),
                        idempotency.as_ref().map(|i| &i.request_hash[..]),
                    ])?;
                }
                LogEntry::Input { seq, kind, body, now_unix_s, idempotency } => {
                    tx.prepare_cached(
                        "INSERT INTO log (session, seq, kind, input_kind, body, now_unix_s, idempotency_key, request_hash) \
                         VALUES (?1, ?2, 'input', ?3, ?4, ?5, ?6, ?7)",
                    )?
                    .execute(params![
                        session,
                        i64::try_from(*seq).unwrap_or(i64::MAX),
                        kind,
                        body,
                        now_unix_s,
                        idempotency.as_ref().map(|i| i.key.as_str()),
                        idempotency.as_ref().map(|i| &i.request_hash[..]),
                    ])?;
                }
                LogEntry::Reset { seq, t_floor, epochs, batches, last_fix_json } => {
                    let seq = i64::try_from(*seq).unwrap_or(i64::MAX);
                    tx.prepare_cached("DELETE FROM log WHERE session = ?1 AND seq < ?2")?
                        .execute(params![session, seq])?;
                    tx.prepare_cached("DELETE FROM snapshots WHERE session = ?1")?.execute([session])?;
                    tx.prepare_cached(
                        "INSERT INTO log (session, seq, kind, t_floor, epochs_before, batches_before, last_fix) \
                         VALUES (?1, ?2, 'reset', ?3, ?4, ?5, ?6)",
                    )?
                    .execute(params![
                        session,
                        seq,
                        t_floor,
                        i64::try_from(*epochs).unwrap_or(i64::MAX),
                        i64::try_from(*batches).unwrap_or(i64::MAX),
                        last_fix_json,
                    ])?;
                }
            }
            tx.prepare_cached("UPDATE sessions SET last_active_unix_s = ?2 WHERE id = ?1")?
                .execute(params![session, last_active_unix_s])?;
        }
        Write::AddFixes { session, fixes } => {
            let mut insert = tx.prepare_cached("INSERT OR REPLACE INTO fixes (session, t, fix) VALUES (?1, ?2, ?3)")?;
            for fix in fixes {
                insert.execute(params![session, fix.t, fix.json])?;
            }
        }
        Write::TrimFixes { session, before_t } => {
            tx.prepare_cached("DELETE FROM fixes WHERE session = ?1 AND t < ?2")?
                .execute(params![session, before_t])?;
        }
        Write::Touch { session, last_active_unix_s } => {
            tx.prepare_cached("UPDATE sessions SET last_active_unix_s = ?2 WHERE id = ?1")?
                .execute(params![session, last_active_unix_s])?;
        }
        Write::PutSnapshot { session, snapshot } => {
            tx.prepare_cached(
                "INSERT OR REPLACE INTO snapshots (session, covers_seq, epochs, state) VALUES (?1, ?2, ?3, ?4)",
            )?
            .execute(params![
                session,
                i64::try_from(snapshot.covers_seq).unwrap_or(i64::MAX),
                i64::try_from(snapshot.epochs).unwrap_or(i64::MAX),
                snapshot.state,
            ])?;
        }
    }
    Ok(())
}

fn hash_of(bytes: Vec<u8>) -> rusqlite::Result<Hash> {
    Hash::try_from(bytes.as_slice()).map_err(|_| {
        rusqlite::Error::FromSqlConversionFailure(0, rusqlite::types::Type::Blob, "a hash is 32 bytes".into())
    })
}

/// The columns of `SELECT id, token_hash, config, created_unix_s, last_active_unix_s`.
fn record_of(r: &rusqlite::Row<'_>) -> rusqlite::Result<SessionRecord> {
    Ok(SessionRecord {
        id: r.get(0)?,
        token_hash: hash_of(r.get(1)?)?,
        config_json: r.get(2)?,
        created_unix_s: r.get(3)?,
        last_active_unix_s: r.get(4)?,
    })
}

fn records(connection: &Connection) -> Result<Vec<SessionRecord>, StoreError> {
    let read = || -> rusqlite::Result<Vec<SessionRecord>> {
        let mut rows = connection.prepare_cached(
            "SELECT id, token_hash, config, created_unix_s, last_active_unix_s FROM sessions ORDER BY created_unix_s, id",
        )?;
        rows.query_map([], record_of)?.collect()
    };
    read().map_err(backend)
}

fn load_session(connection: &Connection, id: &str) -> Result<Option<StoredSession>, StoreError> {
    let read = || -> rusqlite::Result<Option<StoredSession>> {
        let record = connection
            .prepare_cached(
                "SELECT id, token_hash, config, created_unix_s, last_active_unix_s FROM sessions WHERE id = ?1",
            )?
            .query_row([id], record_of)
            .optional()?;
        let Some(record) = record else { return Ok(None) };
        let log = connection
            .prepare_cached(
                "SELECT seq, kind, epochs, idempotency_key, request_hash, t_floor, epochs_before, batches_before, last_fix, \
                 input_kind, body, now_unix_s FROM log WHERE session = ?1 ORDER BY seq",
            )?
            .query_map([id], |r| {
                let seq = u64::try_from(r.get::<_, i64>(0)?).unwrap_or(0);
                let kind: String = r.get(1)?;
                Ok(if kind == "reset" {
                    LogEntry::Reset {
                        seq,
                        t_floor: r.get(5)?,
                        epochs: u64::try_from(r.get::<_, Option<i64>>(6)?.unwrap_or(0)).unwrap_or(0),
                        batches: u64::try_from(r.get::<_, Option<i64>>(7)?.unwrap_or(0)).unwrap_or(0),
                        last_fix_json: r.get(8)?,
                    }
                } else {
                    let key: Option<String> = r.get(3)?;
                    let hash: Option<Vec<u8>> = r.get(4)?;
                    let idempotency = match (key, hash) {
                        (Some(key), Some(hash)) => Some(Idempotency { key, request_hash: hash_of(hash)? }),
                        _ => None,
                    };
                    if kind == "input" {
                        LogEntry::Input {
                            seq,
                            kind: r.get::<_, Option<String>>(9)?.unwrap_or_default(),
                            body: r.get::<_, Option<Vec<u8>>>(10)?.unwrap_or_default(),
                            now_unix_s: r.get(11)?,
                            idempotency,
                        }
                    } else {
                        let epochs_json = r.get::<_, Option<String>>(2)?.unwrap_or_default();
                        LogEntry::Batch { seq, epochs_json, idempotency }
                    }
                })
            })?
            .collect::<rusqlite::Result<Vec<_>>>()?;
        let fixes = connection
            .prepare_cached("SELECT t, fix FROM fixes WHERE session = ?1 ORDER BY t")?
            .query_map([id], |r| Ok(StoredFix { t: r.get(0)?, json: r.get(1)? }))?
            .collect::<rusqlite::Result<Vec<_>>>()?;
        let snapshot = connection
            .prepare_cached("SELECT covers_seq, epochs, state FROM snapshots WHERE session = ?1")?
            .query_row([id], |r| {
                Ok(Snapshot {
                    covers_seq: u64::try_from(r.get::<_, i64>(0)?).unwrap_or(0),
                    epochs: u64::try_from(r.get::<_, i64>(1)?).unwrap_or(0),
                    state: r.get(2)?,
                })
            })
            .optional()?;
        Ok(Some(StoredSession { record, log, fixes, snapshot }))
    };
    read().map_err(backend)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("riccati-pnt-store-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn sqlite_store_keeps_what_memory_keeps_across_reopening() {
        let dir = temp_dir("roundtrip");
        let expected = {
            let store = SqliteStore::open(&dir).unwrap();
            let expected = crate::store::memory::tests::exercise(&store);
            assert_eq!(store.load().unwrap(), expected);
            expected
        };
        let store = SqliteStore::open(&dir).unwrap();
        assert_eq!(store.load().unwrap(), expected, "the same after closing and reopening");
        drop(store);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn concurrent_commits_are_grouped_and_each_stays_atomic() {
        let dir = temp_dir("group");
        let store = std::sync::Arc::new(SqliteStore::open(&dir).unwrap());
        let record = |id: String| SessionRecord {
            id,
            token_hash: [0; 32],
            config_json: "{}".into(),
            created_unix_s: 0.0,
            last_active_unix_s: 0.0,
        };
        let threads: Vec<_> = (0..8)
            .map(|i| {
                let store = store.clone();
                std::thread::spawn(move || {
                    for j in 0..10 {
                        store.commit(vec![Write::CreateSession(record(format!("{i}-{j}")))]).unwrap();
                    }
                    // A duplicate id fails alone, not the others in its group.
                    assert!(store.commit(vec![Write::CreateSession(record(format!("{i}-0")))]).is_err());
                })
            })
            .collect();
        for t in threads {
            t.join().unwrap();
        }
        assert_eq!(store.load().unwrap().len(), 80);
        drop(store);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_second_server_on_the_same_directory_is_refused() {
        let dir = temp_dir("lock");
        let first = SqliteStore::open(&dir).unwrap();
        let second = SqliteStore::open(&dir);
        assert!(second.is_err(), "{second:?}");
        drop(first);
        assert!(SqliteStore::open(&dir).is_ok(), "free again once the first has closed");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
