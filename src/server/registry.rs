//! The sessions the server holds and the one path by which a batch reaches a session.
//!
//! Locking, and why it is shaped so:
//! - The registry is a std `RwLock<HashMap>` taken only to look up, insert or remove an
//!   `Arc<SessionEntry>` — never across an `.await` and never while a batch runs.
//! - Each session's state (observer, history, broadcast sender) sits in a std `Mutex` held only
//!   for short copy-out / commit sections, so readers (`GET`, new subscribers) never wait for a
//!   computation.
//! - Writers of one session queue on a per-session `tokio::sync::Mutex<()>` — the one lock held
//!   across an `.await`, deliberately: it is the session's FIFO of batches, not a data lock. Its
//!   guard moves into the blocking task and is released only after the commit, so a request
//!   cancelled mid-way (client gone) cannot let the next batch overtake it.
//! - The observer runs on the blocking pool (`spawn_blocking`), so a 10 000-epoch batch stalls
//!   neither the async workers nor other sessions; different sessions run in parallel on all
//!   cores. The session is held as an `Arc`: a batch takes a reference under the lock,
//!   [`Session::apply`] makes the one copy it runs on, and the commit swaps the copy in — one
//!   copy per batch, none for a refused one.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError, RwLock};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use axum::body::Bytes;
use axum::extract::ws::Utf8Bytes;
use tokio::sync::broadcast;
use tokio_util::sync::CancellationToken;

use super::auth::{self, Token};
use super::error::AppError;
use super::limits::Limits;
use super::metrics::Metrics;
use crate::session::Session;
use crate::wire::service::{CountersBody, SessionInfo, SessionSummary};
use crate::wire::{self, ErrorCode, SessionConfig};

/// A fix as it is stored and streamed: serialised once, shared by the history, every
/// subscriber and the HTTP reply (`Bytes` clones are reference counts).
#[derive(Clone, Debug)]
pub struct StreamedFix {
    /// The fix's time (s).
    pub t: f64,
    /// Which WebSocket posted the epoch (`None`: HTTP), so that socket can skip the copy it
    /// already got in its direct reply.
    pub origin: Option<u64>,
    /// `{"type":"fix","fix":{...}}`, ready to send.
    pub message: Utf8Bytes,
    /// The `{...}` fix object alone: a slice of `message`, no copy.
    pub fix: Bytes,
}

impl StreamedFix {
    fn new(fix: &wire::Fix, origin: Option<u64>) -> Result<Self, serde_json::Error> {
        const HEAD: &str = "{\"type\":\"fix\",\"fix\":";
        let mut text = String::with_capacity(2048);
        text.push_str(HEAD);
        text.push_str(&serde_json::to_string(fix)?);
        text.push('}');
        let message = Utf8Bytes::from(text);
        let all = Bytes::from(message.clone());
        let fix_json = all.slice(HEAD.len()..all.len() - 1);
        Ok(Self { t: fix.t, origin, message, fix: fix_json })
    }
}

/// A session's mutable state.
struct SessionState {
    session: Arc<Session>,
    /// Batches refused (each left the session unchanged).
    rejected_batches: u64,
    /// The last fixes, oldest first, `t` strictly increasing (the session refuses anything else).
    history: VecDeque<StreamedFix>,
    /// Created on the first subscription and dropped when a send finds no subscriber left, so an
    /// idle session costs no broadcast ring.
    stream: Option<broadcast::Sender<StreamedFix>>,
}

/// One session as the server holds it.
pub struct SessionEntry {
    id: String,
    token: Token,
    created_unix_s: f64,
    writer: Arc<tokio::sync::Mutex<()>>,
    state: Mutex<SessionState>,
    /// Cancelled when the session is deleted or the server shuts down: its sockets close.
    closed: CancellationToken,
}

impl std::fmt::Debug for SessionEntry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SessionEntry").field("id", &self.id).finish_non_exhaustive()
    }
}

impl SessionEntry {
    /// Session id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// Cancelled when the session's sockets must close.
    pub fn closed(&self) -> &CancellationToken {
        &self.closed
    }

    fn lock(&self) -> MutexGuard<'_, SessionState> {
        // A panic while committing cannot leave the state half-written (the commit is a few
        // assignments), so a poisoned lock is still a consistent session.
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Subscribe to the session's fixes; also returns the last `t` applied so far.
    pub fn subscribe(&self, capacity: usize) -> (broadcast::Receiver<StreamedFix>, Option<f64>) {
        let mut state = self.lock();
        let last_t = state.session.last_t();
        let receiver = match &state.stream {
            Some(sender) => sender.subscribe(),
            None => {
                let (sender, receiver) = broadcast::channel(capacity);
                state.stream = Some(sender);
                receiver
            }
        };
        (receiver, last_t)
    }

    /// The summary for `GET /v1/sessions/{id}`.
    pub fn info(&self) -> SessionInfo {
        let state = self.lock();
        let c = state.session.counters();
        SessionInfo {
            id: self.id.clone(),
            config: state.session.config().clone(),
            counters: CountersBody { epochs: c.epochs, batches: c.batches, rejected_batches: state.rejected_batches },
            last_t: state.session.last_t(),
            last_fix: state.session.last_fix().cloned(),
            history_len: state.history.len(),
            history_oldest_t: state.history.front().map(|f| f.t),
            subscribers: state.stream.as_ref().map_or(0, broadcast::Sender::receiver_count),
            created_unix_s: self.created_unix_s,
            gnss: state.session.gnss_info(),
        }
    }

    fn summary(&self) -> SessionSummary {
        let state = self.lock();
        SessionSummary {
            id: self.id.clone(),
            model: state.session.config().model,
            dimension: state.session.config().dimension,
            epochs: state.session.counters().epochs,
            last_t: state.session.last_t(),
            subscribers: state.stream.as_ref().map_or(0, broadcast::Sender::receiver_count),
        }
    }

    /// Up to `limit` stored fixes with `t > after`, oldest first; whether more follow; the
    /// oldest `t` held.
    pub fn history_after(&self, after: f64, limit: usize) -> (Vec<Bytes>, bool, Option<f64>) {
        let state = self.lock();
        let start = state.history.partition_point(|f| f.t <= after);
        let fixes: Vec<Bytes> = state.history.iter().skip(start).take(limit).map(|f| f.fix.clone()).collect();
        let more = state.history.len() - start > fixes.len();
        (fixes, more, state.history.front().map(|f| f.t))
    }

    /// What the session takes (its config never changes).
    pub fn input(&self) -> wire::Input {
        self.lock().session.input()
    }

    /// Apply a batch: queue behind this session's earlier batches, run the observer on the
    /// blocking pool, commit, store and broadcast. All or nothing, like [`Session::apply`].
    pub async fn apply(
        self: &Arc<Self>,
        epochs: Vec<wire::Epoch>,
        origin: Option<u64>,
        limits: &Limits,
        metrics: &Arc<Metrics>,
    ) -> Result<Vec<StreamedFix>, AppError> {
        let change = move |session: &Session| {
            let (next, fixes) = session.apply(&epochs).map_err(|e| AppError::from_session(&e))?;
            Ok((next, fixes, ()))
        };
        Ok(self.apply_with(origin, limits, metrics, true, change).await?.0)
    }

    /// The one path by which a request changes a session: queue behind this session's earlier
    /// requests, run `change` on the blocking pool against the current session, then commit the
    /// session it returns (swap it in), store and broadcast its fixes, and hand back the fixes
    /// and `change`'s own result. A refusal leaves the session as it was. `batch`: count it in
    /// the batch and epoch metrics (measurements, observations; not navigation data).
    pub async fn apply_with<T: Send + 'static>(
        self: &Arc<Self>,
        origin: Option<u64>,
        limits: &Limits,
        metrics: &Arc<Metrics>,
        batch: bool,
        change: impl FnOnce(&Session) -> Result<(Session, Vec<wire::Fix>, T), AppError> + Send + 'static,
    ) -> Result<(Vec<StreamedFix>, T), AppError> {
        let turn = self.writer.clone().lock_owned().await;
        let entry = Arc::clone(self);
        let metrics = Arc::clone(metrics);
        let history_len = limits.history_len;
        let job = move || {
            let _turn = turn;
            // Only this task writes the session (it holds the turn), so the reference taken here
            // is still the current session at the commit.
            let current = Arc::clone(&entry.lock().session);
            let started = Instant::now();
            let outcome = change(&current);
            let elapsed = started.elapsed();
            let (next, fixes, extra) = match outcome {
                Ok(applied) => applied,
                Err(e) => {
                    entry.lock().rejected_batches += 1;
                    return Err(e);
                }
            };
            // Serialise before taking the lock again: it is the slow part of the commit.
            let streamed = fixes
                .iter()
                .map(|f| StreamedFix::new(f, origin))
                .collect::<Result<Vec<_>, _>>()
                .map_err(AppError::internal)?;
            let mut state = entry.lock();
            state.session = Arc::new(next);
            if batch {
                metrics.batch_applied(streamed.len(), elapsed);
            }
            for fix in &streamed {
                if state.history.len() == history_len {
                    state.history.pop_front();
                }
                state.history.push_back(fix.clone());
            }
            // Broadcast under the state lock, so every subscriber sees fixes in commit order and
            // a new subscriber's `last_t` is exactly where its stream starts.
            if let Some(sender) = &state.stream {
                for fix in &streamed {
                    if sender.send(fix.clone()).is_err() {
                        state.stream = None;
                        break;
                    }
                }
            }
            Ok((streamed, extra))
        };
        tokio::task::spawn_blocking(job).await.map_err(AppError::internal)?
    }
}

/// All sessions.
#[derive(Debug, Default)]
pub struct Registry {
    sessions: RwLock<HashMap<String, Arc<SessionEntry>>>,
}

/// Compared against when a session is unknown, so an unknown id costs the same time as a
/// wrong token and the two cannot be told apart.
const DUMMY_TOKEN: &str = "0000000000000000000000000000000000000000000000000000000000000000";

impl Registry {
    fn read(&self) -> std::sync::RwLockReadGuard<'_, HashMap<String, Arc<SessionEntry>>> {
        self.sessions.read().unwrap_or_else(PoisonError::into_inner)
    }

    fn write(&self) -> std::sync::RwLockWriteGuard<'_, HashMap<String, Arc<SessionEntry>>> {
        self.sessions.write().unwrap_or_else(PoisonError::into_inner)
    }

    /// Sessions held.
    pub fn len(&self) -> usize {
        self.read().len()
    }

    /// Whether no session is held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Validate `config`, build the session and register it; returns the entry and its token.
    pub fn create(
        &self,
        config: SessionConfig,
        limits: &Limits,
        shutdown: &CancellationToken,
    ) -> Result<(Arc<SessionEntry>, Token), AppError> {
        let session = Session::new(config).map_err(|e| AppError::from_session(&e))?;
        let token = Token::generate().map_err(AppError::internal)?;
        let created_unix_s = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64());
        let mut sessions = self.write();
        if sessions.len() >= limits.max_sessions {
            return Err(AppError::of(
                ErrorCode::TooManySessions,
                format!("the server holds its maximum of {} sessions; delete one first", limits.max_sessions),
            )
            .with("limit", limits.max_sessions));
        }
        let id = loop {
            let id = auth::generate_id().map_err(AppError::internal)?;
            if !sessions.contains_key(&id) {
                break id;
            }
        };
        let entry = Arc::new(SessionEntry {
            id: id.clone(),
            token: token.clone(),
            created_unix_s,
            writer: Arc::default(),
            state: Mutex::new(SessionState {
                session: Arc::new(session),
                rejected_batches: 0,
                history: VecDeque::new(),
                stream: None,
            }),
            closed: shutdown.child_token(),
        });
        sessions.insert(id, Arc::clone(&entry));
        Ok((entry, token))
    }

    /// The session `id` if `presented` is its token; otherwise `404 session_not_found`,
    /// identical (in body and, up to the map look-up, in time) whether the session exists, the
    /// token is missing or the token is wrong.
    pub fn authorize(&self, id: &str, presented: Option<&str>) -> Result<Arc<SessionEntry>, AppError> {
        let entry = self.read().get(id).cloned();
        let presented = presented.unwrap_or("");
        match entry {
            Some(entry) if entry.token.matches(presented) => Ok(entry),
            Some(_) => Err(AppError::session_not_found()),
            None => {
                let _ = Token::from_secret(DUMMY_TOKEN.to_string()).matches(presented);
                Err(AppError::session_not_found())
            }
        }
    }

    /// Remove a session (after [`Self::authorize`]) and close its sockets.
    pub fn remove(&self, id: &str) -> Option<Arc<SessionEntry>> {
        let entry = self.write().remove(id)?;
        entry.closed.cancel();
        Some(entry)
    }

    /// Summaries of every session.
    pub fn summaries(&self) -> Vec<SessionSummary> {
        // Copy the Arcs out first: summarising takes each session's lock, not under the map's.
        let entries: Vec<Arc<SessionEntry>> = self.read().values().cloned().collect();
        entries.iter().map(|e| e.summary()).collect()
    }
}
