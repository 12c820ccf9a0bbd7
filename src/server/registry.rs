//! The sessions the server holds, the one path by which a batch reaches a session, and what
//! makes both durable: every accepted batch is committed to the [`Store`] before it is
//! acknowledged or broadcast, and [`Registry::restore`] rebuilds every session at start by
//! replaying its log.
//!
//! Locking, and why it is shaped so:
//! - The registry is a std `RwLock<HashMap>` taken only to look up, insert or remove an
//!   `Arc<SessionEntry>` — never across an `.await` and never while a batch runs.
//! - Each session's state (observer, history, broadcast sender) sits in a std `Mutex` held only
//!   for short copy-out / commit sections, so readers (`GET`, new subscribers) never wait for a
//!   computation or a disk.
//! - Writers of one session queue on a per-session `tokio::sync::Mutex<()>` — the one lock held
//!   across an `.await`, deliberately: it is the session's FIFO of batches, not a data lock. Its
//!   guard moves into the blocking task and is released only after the commit, so a request
//!   cancelled mid-way (client gone) cannot let the next batch overtake it.
//! - The observer and the store's commit run on the blocking pool (`spawn_blocking`), so a
//!   10 000-epoch batch or an fsync stalls neither the async workers nor other sessions (a
//!   small batch with the in-memory store runs on the async worker, [`runs_inline`]: a
//!   fraction of a millisecond of work, less than the hand-over costs);
//!   different sessions run in parallel, and their commits share one transaction when they
//!   meet at the store (group commit). The session is held as an `Arc`: a batch takes a
//!   reference under the lock, [`Session::apply`] makes the one copy it runs on, the store
//!   commits, and only then is the copy swapped in and the fixes stored and broadcast — a batch
//!   the store refused changes nothing.
//!
//! Durability, in order, for one batch: the observer runs on the copy; the batch's epochs (as
//! JSON, which round-trips every float exactly) and its fixes go to the store in one commit;
//! after it returns, the copy is swapped in, the fixes enter the history and the subscribers'
//! ring, and the client gets its reply. A crash before the commit returns loses a batch nobody
//! was told about; after it, the restart replays it.

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError, RwLock};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use axum::body::Bytes;
use axum::extract::ws::Utf8Bytes;
use subtle::ConstantTimeEq;
use tokio::sync::broadcast;
use tokio_util::sync::CancellationToken;

use super::auth::{self, Token};
use super::error::AppError;
use super::gnss::{self, GnssBody};
use super::limits::{APPLY_INLINE_MAX_EPOCHS, APPLY_INLINE_MAX_SATELLITES, IDEMPOTENCY_KEYS_PER_SESSION, Limits};
use super::metrics::Metrics;
use super::snapshot::ServiceSnapshot;
use crate::session::{ObservationOutcome, ResetState, Session, SessionError};
use crate::store::{self, Hash, Idempotency, LogEntry, SessionRecord, Store, StoredFix, StoredSession, Write};
use crate::wire::service::{CountersBody, SessionInfo, SessionSummary};
use crate::wire::{self, ErrorCode, SessionConfig, compact};

/// A fix as it is streamed: serialised once, shared by every subscriber and the HTTP reply
/// (`Bytes` clones are reference counts); the history keeps its compact form ([`HistoryFix`]).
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

const HEAD: &str = "{\"type\":\"fix\",\"fix\":";

/// A fix as the history holds it: its compact JSON (`wire::compact`: the JSON with each float
/// in 9 bytes and each key in 2, about half the text of a GNSS fix), rendered again when a client asks for old
/// fixes, so that a history fix costs less than its JSON (docs/service.md, "What it costs").
#[derive(Clone, Debug)]
pub(crate) struct HistoryFix {
    t: f64,
    /// Bytes of its JSON, what `--history-max-bytes` counts.
    json_len: usize,
    compact: Arc<[u8]>,
}

impl HistoryFix {
    /// A fix of the durable store (its JSON as `serde_json` wrote it).
    fn from_json(t: f64, json: &str) -> Self {
        Self { t, json_len: json.len(), compact: compact::from_json(json).into() }
    }
}

impl StreamedFix {
    /// A new fix, serialised once (`wire::compact::to_json_and_compact`): its JSON for the
    /// reply and the subscribers, its compact JSON for the history. `scratch` is a buffer for
    /// the compact form, reused from fix to fix (the history's copy is allocated at its size).
    fn new(fix: &wire::Fix, origin: Option<u64>, scratch: &mut Vec<u8>) -> Result<(Self, HistoryFix), AppError> {
        let mut text = Vec::with_capacity(HEAD.len() + 2 * scratch.len().max(1024) + 1);
        text.extend_from_slice(HEAD.as_bytes());
        compact::to_json_and_compact(fix, &mut text, scratch).map_err(AppError::internal)?;
        text.push(b'}');
        let streamed = Self::from_text(fix.t, String::from_utf8(text).map_err(AppError::internal)?, origin);
        let json_len = streamed.fix.len();
        Ok((streamed, HistoryFix { t: fix.t, json_len, compact: Arc::from(&scratch[..]) }))
    }

    /// `{"type":"fix","fix":…}` as it is sent.
    fn from_text(t: f64, text: String, origin: Option<u64>) -> Self {
        let message = Utf8Bytes::from(text);
        let all = Bytes::from(message.clone());
        let fix = all.slice(HEAD.len()..all.len() - 1);
        Self { t, origin, message, fix }
    }

    /// A fix of the history, rendered to JSON again.
    fn render(t: f64, compact: &[u8], origin: Option<u64>) -> Result<Self, AppError> {
        let mut text = String::with_capacity(HEAD.len() + 2 * compact.len() + 1);
        text.push_str(HEAD);
        compact::render_into(compact, &mut text).map_err(AppError::internal)?;
        text.push('}');
        Ok(Self::from_text(t, text, origin))
    }

    fn json(&self) -> String {
        String::from_utf8_lossy(&self.fix).into_owned()
    }
}

/// The reply to a change.
#[derive(Debug)]
pub struct Applied {
    /// The change's fixes, in order.
    pub fixes: Vec<StreamedFix>,
    /// The change had been applied before under the same idempotency key: these are the fixes
    /// and the reply it gave then (nothing was applied now, nothing broadcast).
    pub replayed: bool,
    /// The rest of the reply (a GNSS input's dropped epochs, counters, remarks).
    pub reply: Reply,
}

/// What a change answers besides its fixes.
#[derive(Clone, Debug)]
pub enum Reply {
    /// A batch of epochs: its fixes are all.
    Epochs,
    /// Raw observations: the dropped epochs, RTCM counters and remarks (`reply.fixes` empty:
    /// the fixes are [`Applied::fixes`]).
    Observations(Box<ObservationOutcome>),
    /// Navigation data.
    Navigation(Box<wire::NavigationReply>),
}

/// What a request brings to a session: applied by [`Change::apply`], logged as
/// [`Change::logged`], and rebuilt from the log by [`Change::from_log`] for the replay — the
/// same code both ways, so a restored session is the one that stopped.
#[derive(Debug)]
pub enum Change {
    /// Epochs (`POST .../measurements`, a WebSocket batch).
    Epochs(Vec<wire::Epoch>),
    /// A GNSS session's raw observations or navigation data.
    Gnss(GnssBody),
}

/// Whether a change runs on the async worker itself instead of the blocking pool: a batch of
/// at most [`APPLY_INLINE_MAX_EPOCHS`] epochs and [`APPLY_INLINE_MAX_SATELLITES`] satellites,
/// with no disk to wait for (`ephemeral` store) — a fraction of a millisecond, less than the
/// hand-over to a blocking thread and back costs.
fn runs_inline(change: &Change, ephemeral: bool) -> bool {
    ephemeral
        && matches!(change, Change::Epochs(epochs)
            if epochs.len() <= APPLY_INLINE_MAX_EPOCHS
                && epochs.iter().map(|e| e.satellites.len()).sum::<usize>() <= APPLY_INLINE_MAX_SATELLITES)
}

/// A change as the log keeps it.
enum Logged {
    /// A batch's epochs as JSON.
    Epochs(String),
    /// Another input: its kind and bytes.
    Input { kind: &'static str, body: Vec<u8> },
}

impl Logged {
    fn len(&self) -> usize {
        match self {
            Self::Epochs(json) => json.len(),
            Self::Input { body, .. } => body.len(),
        }
    }

    /// What an idempotency key is checked against: the input, and for bytes, their kind too.
    fn hash(&self) -> Hash {
        match self {
            Self::Epochs(json) => store::sha256(json.as_bytes()),
            Self::Input { kind, body } => {
                let mut all = Vec::with_capacity(kind.len() + 1 + body.len());
                all.extend_from_slice(kind.as_bytes());
                all.push(0);
                all.extend_from_slice(body);
                store::sha256(&all)
            }
        }
    }
}

impl Change {
    /// Run the change on a copy of `session`, within `limits` (`None`: a replay, where what
    /// was accepted once is accepted again whatever the limits are now). `now_unix_s`: the
    /// server's clock when the change was taken (logged with it, so the replay dates an RTCM
    /// stream the same way).
    pub fn apply(
        &self,
        session: &Session,
        limits: Option<&Limits>,
        now_unix_s: Option<f64>,
    ) -> Result<(Session, Vec<wire::Fix>, Reply), SessionError> {
        match self {
            Self::Epochs(epochs) => session.apply(epochs).map(|(next, fixes)| (next, fixes, Reply::Epochs)),
            Self::Gnss(body) => body.apply(session, &gnss::context(limits, now_unix_s)),
        }
    }

    fn logged(&self) -> Result<Logged, serde_json::Error> {
        Ok(match self {
            Self::Epochs(epochs) => Logged::Epochs(serde_json::to_string(epochs)?),
            Self::Gnss(body) => Logged::Input { kind: body.kind(), body: body.to_bytes()? },
        })
    }

    /// The change a log entry records (`None` for a reset).
    fn from_log(entry: &LogEntry) -> Option<Result<(Self, Option<f64>), String>> {
        match entry {
            LogEntry::Batch { epochs_json, .. } => Some(
                wire::decode::<Vec<wire::Epoch>>(epochs_json)
                    .map(|e| (Self::Epochs(e), None))
                    .map_err(|e| e.to_string()),
            ),
            LogEntry::Input { kind, body, now_unix_s, .. } => {
                Some(GnssBody::from_log(kind, body).map(|b| (Self::Gnss(b), *now_unix_s)))
            }
            LogEntry::Reset { .. } => None,
        }
    }

    /// Whether the change counts as a batch in `/metrics` (navigation data does not).
    fn is_batch(&self) -> bool {
        !matches!(self, Self::Gnss(body) if body.is_navigation())
    }
}

impl Reply {
    /// About how many bytes the reply holds, to bound what idempotency keys keep.
    fn weight(&self) -> usize {
        let text = |v: &[String]| v.iter().map(|w| w.len() + 24).sum::<usize>();
        match self {
            Self::Epochs => 0,
            Self::Observations(o) => {
                let dropped = o.reply.dropped.iter().map(|d| d.message.len() + 96).sum::<usize>();
                dropped + text(&o.reply.warnings) + 256
            }
            Self::Navigation(n) => text(&n.warnings) + 256,
        }
    }
}

/// Most bytes of GNSS replies a session keeps for its idempotency keys (the oldest keys are
/// forgotten first; a batch of epochs keeps no reply beyond its fixes, which the history holds).
const REMEMBERED_REPLY_BYTES: usize = 1 << 20;

/// A change as it reaches a session.
#[derive(Debug)]
pub struct BatchRequest {
    /// What it brings.
    pub change: Change,
    /// Its idempotency key (header or field), already checked for size.
    pub idempotency_key: Option<String>,
    /// The WebSocket that sent it (`None`: HTTP).
    pub origin: Option<u64>,
}

/// An accepted change remembered under its idempotency key.
#[derive(Clone, Debug)]
pub(super) struct Remembered {
    pub key: String,
    pub hash: Hash,
    /// `t` of the change's first fix (`None`: no fix) and how many it had.
    pub first_t: Option<f64>,
    pub count: usize,
    /// The rest of its reply.
    pub reply: Reply,
}

/// A session's mutable state.
struct SessionState {
    session: Arc<Session>,
    /// Batches refused (each left the session unchanged). Not kept across restarts.
    rejected_batches: u64,
    /// The last fixes, oldest first, `t` strictly increasing (the session refuses anything else).
    history: VecDeque<HistoryFix>,
    /// Bytes of fix JSON in `history` (as rendered; held compact).
    history_bytes: usize,
    /// Created on the first subscription and dropped when a send finds no subscriber left, so an
    /// idle session costs no broadcast ring.
    stream: Option<broadcast::Sender<StreamedFix>>,
    /// The next log entry's position.
    next_seq: u64,
    /// Bytes of input logged since the last reset (epochs as JSON, GNSS inputs as sent).
    log_bytes: usize,
    /// Epochs applied since the last snapshot (or the last reset, or the restore).
    epochs_since_snapshot: u64,
    /// The newest idempotency keys, oldest first.
    remembered: VecDeque<Remembered>,
    /// About how many bytes their replies hold ([`Reply::weight`]).
    remembered_bytes: usize,
    /// Last activity (Unix seconds).
    last_active_unix_s: f64,
}

impl SessionState {
    /// A session as created or restored: no history, stream or log yet.
    fn new(session: Session, last_active_unix_s: f64) -> Self {
        Self {
            session: Arc::new(session),
            rejected_batches: 0,
            history: VecDeque::new(),
            history_bytes: 0,
            stream: None,
            next_seq: 0,
            log_bytes: 0,
            epochs_since_snapshot: 0,
            remembered: VecDeque::new(),
            remembered_bytes: 0,
            last_active_unix_s,
        }
    }

    /// Push fixes into the history and drop the oldest beyond the limits; returns the `t` of the
    /// oldest kept when some were dropped.
    fn push_history(&mut self, fixes: Vec<HistoryFix>, limits: &Limits) -> Option<f64> {
        let mut dropped = false;
        for fix in fixes {
            self.history_bytes += fix.json_len;
            self.history.push_back(fix);
        }
        while self.history.len() > limits.history_len
            || (self.history_bytes > limits.history_max_bytes && self.history.len() > 1)
        {
            if let Some(old) = self.history.pop_front() {
                self.history_bytes -= old.json_len;
                dropped = true;
            }
        }
        dropped.then(|| self.history.front().map_or(f64::INFINITY, |f| f.t))
    }

    /// The fixes of a remembered batch, if the history still holds all of them.
    fn replay(&self, remembered: &Remembered) -> Option<Vec<HistoryFix>> {
        let Some(first_t) = remembered.first_t else { return Some(Vec::new()) };
        let start = self.history.partition_point(|f| f.t < first_t);
        let kept: Vec<HistoryFix> = self.history.iter().skip(start).take(remembered.count).cloned().collect();
        (kept.len() == remembered.count && kept.first().is_some_and(|f| f.t == first_t)).then_some(kept)
    }

    fn remember(&mut self, remembered: Remembered) {
        self.remembered_bytes += remembered.reply.weight();
        self.remembered.push_back(remembered);
        while self.remembered.len() > IDEMPOTENCY_KEYS_PER_SESSION
            || (self.remembered_bytes > REMEMBERED_REPLY_BYTES && self.remembered.len() > 1)
        {
            if let Some(old) = self.remembered.pop_front() {
                self.remembered_bytes -= old.reply.weight();
            }
        }
    }

    fn forget_all(&mut self) {
        self.remembered.clear();
        self.remembered_bytes = 0;
    }
}

/// One session as the server holds it.
pub struct SessionEntry {
    id: String,
    /// SHA-256 of the token: the token itself is never kept, in memory or on disk.
    token_hash: Hash,
    created_unix_s: f64,
    writer: Arc<tokio::sync::Mutex<()>>,
    state: Mutex<SessionState>,
    /// Cancelled when the session is deleted or the server closes its sockets.
    closed: CancellationToken,
    store: Arc<dyn Store>,
    /// The server's shutdown state (shared by every entry).
    drain: Arc<Drain>,
}

impl std::fmt::Debug for SessionEntry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SessionEntry").field("id", &self.id).finish_non_exhaustive()
    }
}

/// Shutdown as the batches see it: once draining, a batch that gets its turn after the
/// deadline is refused (`503 shutting_down`), so every queued batch is answered in time.
#[derive(Debug, Default)]
pub struct Drain {
    draining: AtomicBool,
    deadline: Mutex<Option<Instant>>,
    /// Changes holding their session's turn (applying, committing, broadcasting).
    in_flight: AtomicUsize,
}

/// A change that holds its session's turn, counted while it runs: shutdown waits for every one
/// to broadcast its fixes before it closes the WebSockets (a change whose request connection
/// was dropped still commits and broadcasts).
pub struct InFlight(Arc<Drain>);

impl Drop for InFlight {
    fn drop(&mut self) {
        self.0.in_flight.fetch_sub(1, Ordering::AcqRel);
    }
}

impl Drain {
    /// Count a change that got its turn until the returned guard is dropped.
    fn enter(self: &Arc<Self>) -> InFlight {
        self.in_flight.fetch_add(1, Ordering::AcqRel);
        InFlight(Arc::clone(self))
    }

    /// Changes that got their turn and have not finished.
    pub fn in_flight(&self) -> usize {
        self.in_flight.load(Ordering::Acquire)
    }

    /// Start draining: batches not yet queued are refused at once, queued ones until `deadline`.
    pub fn start(&self, deadline: Instant) {
        *self.deadline.lock().unwrap_or_else(PoisonError::into_inner) = Some(deadline);
        self.draining.store(true, Ordering::Release);
    }

    /// Whether the server is shutting down.
    pub fn is_draining(&self) -> bool {
        self.draining.load(Ordering::Acquire)
    }

    fn past_deadline(&self) -> bool {
        self.is_draining()
            && self.deadline.lock().unwrap_or_else(PoisonError::into_inner).is_some_and(|d| Instant::now() >= d)
    }
}

/// `503 shutting_down`: the batch was not applied.
pub fn shutting_down() -> AppError {
    AppError::of(
        ErrorCode::ShuttingDown,
        "the server is shutting down: the batch was not applied; retry it (with the same Idempotency-Key) once it is back",
    )
    .with("retry_after_s", 5)
}

fn unix_now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

fn storage_error(e: &store::StoreError) -> AppError {
    tracing::error!(error = %e, "store commit failed");
    AppError::of(ErrorCode::StorageUnavailable, "the store could not make the batch durable: it was not applied; retry")
        .with("retry_after_s", 1)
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

    fn subscribers(state: &SessionState) -> usize {
        state.stream.as_ref().map_or(0, broadcast::Sender::receiver_count)
    }

    /// The summary for `GET /v1/sessions/{id}`.
    pub fn info(&self, limits: &Limits) -> SessionInfo {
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
            subscribers: Self::subscribers(&state),
            created_unix_s: self.created_unix_s,
            last_active_unix_s: state.last_active_unix_s,
            expires_unix_s: (!limits.session_idle_expiry.is_zero())
                .then(|| state.last_active_unix_s + limits.session_idle_expiry.as_secs_f64()),
            log_bytes: state.log_bytes,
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
            subscribers: Self::subscribers(&state),
        }
    }

    /// Up to `limit` stored fixes with `t > after`, oldest first, as compact JSON
    /// (`wire::compact`; `routes::get_fixes` renders the page); whether more follow; the oldest
    /// `t` held.
    pub fn history_after(&self, after: f64, limit: usize) -> (Vec<Arc<[u8]>>, bool, Option<f64>) {
        let state = self.lock();
        let start = state.history.partition_point(|f| f.t <= after);
        let fixes: Vec<Arc<[u8]>> =
            state.history.iter().skip(start).take(limit).map(|f| Arc::clone(&f.compact)).collect();
        let more = state.history.len() - start > fixes.len();
        (fixes, more, state.history.front().map(|f| f.t))
    }

    /// What the session takes (its config never changes).
    pub fn input(&self) -> wire::Input {
        self.lock().session.input()
    }

    /// Apply a batch without an idempotency key (see [`Self::apply_batch`]).
    pub async fn apply(
        self: &Arc<Self>,
        epochs: Vec<wire::Epoch>,
        origin: Option<u64>,
        limits: &Limits,
        metrics: &Arc<Metrics>,
    ) -> Result<Vec<StreamedFix>, AppError> {
        let request = BatchRequest { change: Change::Epochs(epochs), idempotency_key: None, origin };
        Ok(self.apply_batch(request, limits, metrics).await?.fixes)
    }

    /// The one path by which a request changes a session (epochs, raw observations, navigation
    /// data): queue behind this session's earlier requests, run the change on the blocking pool
    /// ([`runs_inline`]: a small batch on the in-memory store on this async worker) against the
    /// current session, make it durable (log it), then commit (swap the new session
    /// in), store and broadcast its fixes. All or nothing, like [`Session::apply`]. A change whose
    /// idempotency key was used before for the same input returns its original reply
    /// ([`Applied::replayed`]).
    pub async fn apply_batch(
        self: &Arc<Self>,
        request: BatchRequest,
        limits: &Limits,
        metrics: &Arc<Metrics>,
    ) -> Result<Applied, AppError> {
        if self.drain.is_draining() && self.writer.try_lock().is_err() {
            // Not queued yet while the server drains: refused now rather than made to wait.
            return Err(shutting_down());
        }
        let turn = self.writer.clone().lock_owned().await;
        let in_flight = self.drain.enter();
        let entry = Arc::clone(self);
        let metrics = Arc::clone(metrics);
        let limits = limits.clone();
        let inline = runs_inline(&request.change, self.store.is_ephemeral());
        let job = move || {
            let (_turn, _in_flight) = (turn, in_flight);
            entry.apply_now(request, &limits, &metrics)
        };
        if inline {
            // Still never cancelled mid-way (the job is synchronous, done within this poll),
            // and a panic is an internal error, as the blocking pool's join makes it — not an
            // unwinding WebSocket task.
            return std::panic::catch_unwind(std::panic::AssertUnwindSafe(job))
                .unwrap_or_else(|_| Err(AppError::internal("the batch's computation panicked")));
        }
        tokio::task::spawn_blocking(job).await.map_err(AppError::internal)?
    }

    /// The change, with the session's turn held.
    fn apply_now(&self, request: BatchRequest, limits: &Limits, metrics: &Metrics) -> Result<Applied, AppError> {
        if self.drain.past_deadline() {
            return Err(shutting_down());
        }
        let BatchRequest { change, idempotency_key, origin } = request;
        let now = unix_now();
        // The log's copy of the change, and what an idempotency key is checked against.
        let durable = !self.store.is_ephemeral();
        let logged = if durable || idempotency_key.is_some() {
            Some(change.logged().map_err(AppError::internal)?)
        } else {
            None
        };
        let request_hash = logged.as_ref().map_or([0; 32], Logged::hash);
        let logged_len = logged.as_ref().map_or(0, Logged::len);
        // Only this task writes the session (it holds the turn), so what is read here is still
        // current at the commit.
        let (current, seq, log_bytes) = {
            let state = self.lock();
            if let Some(key) = &idempotency_key
                && let Some(seen) = state.remembered.iter().rev().find(|r| &r.key == key)
            {
                if seen.hash != request_hash {
                    return Err(AppError::of(
                        ErrorCode::IdempotencyConflict,
                        "this Idempotency-Key was used for a different request; use a new key for a new one",
                    )
                    .with("reason", "different_batch"));
                }
                return match state.replay(seen) {
                    Some(kept) => {
                        let reply = seen.reply.clone();
                        // Rendered once the session's state is free again.
                        drop(state);
                        let fixes = kept.into_iter().map(|f| StreamedFix::render(f.t, &f.compact, None));
                        Ok(Applied { fixes: fixes.collect::<Result<_, _>>()?, replayed: true, reply })
                    }
                    None => Err(AppError::of(
                        ErrorCode::IdempotencyConflict,
                        "this request was applied under this Idempotency-Key, but its fixes have left the history",
                    )
                    .with("reason", "reply_expired")),
                };
            }
            (Arc::clone(&state.session), state.next_seq, state.log_bytes)
        };
        if durable && log_bytes + logged_len > limits.max_session_log_bytes {
            self.lock().rejected_batches += 1;
            return Err(AppError::of(
                ErrorCode::QuotaExceeded,
                format!(
                    "the session's log holds {log_bytes} bytes of input and this request would take it past {}: \
                     POST /v1/sessions/{{id}}/reset starts a new log (the history stays), or create a new session",
                    limits.max_session_log_bytes
                ),
            )
            .with("limit", limits.max_session_log_bytes)
            .with("got", log_bytes + logged_len));
        }
        let started = Instant::now();
        let (next, fixes, reply) = change.apply(&current, Some(limits), Some(now)).map_err(|e| {
            self.lock().rejected_batches += 1;
            AppError::from_session(&e)
        })?;
        let elapsed = started.elapsed();
        // Serialise before taking the lock again: it is the slow part of the commit.
        let mut scratch = Vec::with_capacity(4096);
        let (streamed, history): (Vec<StreamedFix>, Vec<HistoryFix>) = fixes
            .iter()
            .map(|f| StreamedFix::new(f, origin, &mut scratch))
            .collect::<Result<Vec<_>, _>>()?
            .into_iter()
            .unzip();
        let idempotency = idempotency_key.clone().map(|key| Idempotency { key, request_hash });
        if durable && let Some(logged) = logged {
            // The fixes the history will keep, and the oldest one kept after them.
            let (kept, before_t) = self.history_after_push(&history, limits);
            let entry = match logged {
                Logged::Epochs(epochs_json) => LogEntry::Batch { seq, epochs_json, idempotency },
                Logged::Input { kind, body } => {
                    LogEntry::Input { seq, kind: kind.to_string(), body, now_unix_s: Some(now), idempotency }
                }
            };
            let mut writes = vec![Write::Append { session: self.id.clone(), entry, last_active_unix_s: now }];
            if kept > 0 {
                writes.push(Write::AddFixes {
                    session: self.id.clone(),
                    fixes: streamed[streamed.len() - kept..]
                        .iter()
                        .map(|f| StoredFix { t: f.t, json: f.json() })
                        .collect(),
                });
            }
            if let Some(before_t) = before_t {
                writes.push(Write::TrimFixes { session: self.id.clone(), before_t });
            }
            let committed = Instant::now();
            self.store.commit(writes).map_err(|e| storage_error(&e))?;
            metrics.store_committed(committed.elapsed());
        }
        let mut state = self.lock();
        state.session = Arc::new(next);
        state.next_seq = seq + 1;
        state.log_bytes += logged_len;
        state.epochs_since_snapshot += streamed.len() as u64;
        state.last_active_unix_s = now;
        if change.is_batch() {
            metrics.batch_applied(streamed.len(), elapsed);
        }
        state.push_history(history, limits);
        if let Some(key) = idempotency_key {
            let first_t = streamed.first().map(|f| f.t);
            state.remember(Remembered {
                key,
                hash: request_hash,
                first_t,
                count: streamed.len(),
                reply: reply.clone(),
            });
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
        let due =
            durable && limits.snapshot_every_epochs > 0 && state.epochs_since_snapshot >= limits.snapshot_every_epochs;
        drop(state);
        if due {
            self.write_snapshot(metrics);
        }
        Ok(Applied { fixes: streamed, replayed: false, reply })
    }

    /// Write the session's snapshot (its state after the last log entry, the quota's count and
    /// the idempotency keys), so that a restart replays only what comes after. Called with the
    /// session's turn held, after the batch that made it due was committed and answered for: a
    /// snapshot that fails to be written costs only replay time (the log has everything), so the
    /// failure is logged and counted, and the next batch tries again.
    fn write_snapshot(&self, metrics: &Metrics) {
        let (service, covers_seq, epochs) = {
            let state = self.lock();
            let service = ServiceSnapshot {
                log_bytes: state.log_bytes,
                remembered: state.remembered.iter().cloned().collect(),
                session: state.session.snapshot(),
            };
            (service, state.next_seq.saturating_sub(1), state.session.counters().epochs)
        };
        let snapshot = store::Snapshot { covers_seq, epochs, state: service.to_bytes() };
        let bytes = snapshot.state.len();
        match self.store.commit(vec![Write::PutSnapshot { session: self.id.clone(), snapshot }]) {
            Ok(()) => {
                self.lock().epochs_since_snapshot = 0;
                metrics.snapshot_written(bytes);
            }
            Err(e) => {
                metrics.snapshot_failed();
                tracing::warn!(session = %self.id, error = %e, "snapshot not written; the next batch tries again");
            }
        }
    }

    /// How many of `fixes` the history will keep after taking them, and the `t` before which
    /// the stored history must be trimmed (`None`: nothing dropped).
    fn history_after_push(&self, fixes: &[HistoryFix], limits: &Limits) -> (usize, Option<f64>) {
        let state = self.lock();
        let mut len = state.history.len() + fixes.len();
        let mut bytes = state.history_bytes + fixes.iter().map(|f| f.json_len).sum::<usize>();
        let mut dropped = 0;
        let total = len;
        let at = |i: usize| -> &HistoryFix {
            if i < state.history.len() { &state.history[i] } else { &fixes[i - state.history.len()] }
        };
        while len > limits.history_len || (bytes > limits.history_max_bytes && len > 1) {
            bytes -= at(dropped).json_len;
            dropped += 1;
            len -= 1;
        }
        let kept_new = fixes.len().min(total - dropped);
        let before_t = (dropped > 0).then(|| at(dropped).t);
        (kept_new, before_t)
    }

    /// `POST .../reset`: the observer restarted from the session object (history, counters and
    /// the time floor kept), durable like a batch.
    pub async fn reset(self: &Arc<Self>, limits: &Limits) -> Result<SessionInfo, AppError> {
        if self.drain.is_draining() {
            return Err(shutting_down());
        }
        let turn = self.writer.clone().lock_owned().await;
        let in_flight = self.drain.enter();
        let entry = Arc::clone(self);
        let limits = limits.clone();
        let job = move || {
            let (_turn, _in_flight) = (turn, in_flight);
            let (current, seq) = {
                let state = entry.lock();
                (Arc::clone(&state.session), state.next_seq)
            };
            let ResetState { t_floor, counters, last_fix } = current.reset_state();
            let next = current.reset().map_err(|e| AppError::from_session(&e))?;
            let now = unix_now();
            let last_fix_json = last_fix.as_ref().map(serde_json::to_string).transpose().map_err(AppError::internal)?;
            let entry_log =
                LogEntry::Reset { seq, t_floor, epochs: counters.epochs, batches: counters.batches, last_fix_json };
            entry
                .store
                .commit(vec![Write::Append { session: entry.id.clone(), entry: entry_log, last_active_unix_s: now }])
                .map_err(|e| storage_error(&e))?;
            {
                let mut state = entry.lock();
                state.session = Arc::new(next);
                state.next_seq = seq + 1;
                state.log_bytes = 0;
                state.epochs_since_snapshot = 0;
                state.forget_all();
                state.last_active_unix_s = now;
            }
            Ok(entry.info(&limits))
        };
        tokio::task::spawn_blocking(job).await.map_err(AppError::internal)?
    }
}

/// All sessions, and the store behind them.
#[derive(Debug)]
pub struct Registry {
    sessions: RwLock<HashMap<String, Arc<SessionEntry>>>,
    store: Arc<dyn Store>,
    drain: Arc<Drain>,
}

impl Default for Registry {
    fn default() -> Self {
        Self::new(Arc::new(store::MemoryStore::discarding()))
    }
}

/// Compared against when a session is unknown, so an unknown id costs the same time as a
/// wrong token and the two cannot be told apart.
const DUMMY_HASH: Hash = [0; 32];

/// What [`Registry::restore`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Restored {
    /// Sessions rebuilt.
    pub sessions: usize,
    /// Epochs replayed.
    pub epochs: u64,
    /// Sessions whose log stopped replaying (the rest of their log is kept, not applied).
    pub failed: usize,
    /// Sessions whose rebuilt last fix differs from the stored one (another estimator version).
    pub diverged: usize,
    /// Sessions rebuilt from a snapshot (only the log after it replayed).
    pub from_snapshots: usize,
    /// How long it took.
    pub elapsed: Duration,
}

/// How one stored session was rebuilt.
struct Replayed {
    /// Epochs replayed (after the snapshot, if one was used).
    epochs: u64,
    /// The replay stopped early.
    failed: bool,
    /// The rebuilt last fix differs from the stored one.
    diverged: bool,
    /// A snapshot was used.
    from_snapshot: bool,
}

impl Registry {
    /// An empty registry over `store`.
    pub fn new(store: Arc<dyn Store>) -> Self {
        Self { sessions: RwLock::default(), store, drain: Arc::default() }
    }

    fn read(&self) -> std::sync::RwLockReadGuard<'_, HashMap<String, Arc<SessionEntry>>> {
        self.sessions.read().unwrap_or_else(PoisonError::into_inner)
    }

    fn write(&self) -> std::sync::RwLockWriteGuard<'_, HashMap<String, Arc<SessionEntry>>> {
        self.sessions.write().unwrap_or_else(PoisonError::into_inner)
    }

    /// The store.
    pub fn store(&self) -> &Arc<dyn Store> {
        &self.store
    }

    /// The shutdown state the batches see.
    pub fn drain(&self) -> &Arc<Drain> {
        &self.drain
    }

    /// Sessions held.
    pub fn len(&self) -> usize {
        self.read().len()
    }

    /// Whether no session is held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn entry(&self, record: &SessionRecord, session: Session, sockets: &CancellationToken) -> SessionEntry {
        SessionEntry {
            id: record.id.clone(),
            token_hash: record.token_hash,
            created_unix_s: record.created_unix_s,
            writer: Arc::default(),
            state: Mutex::new(SessionState::new(session, record.last_active_unix_s)),
            closed: sockets.child_token(),
            store: Arc::clone(&self.store),
            drain: Arc::clone(&self.drain),
        }
    }

    /// Validate `config`, build the session, make it durable and register it; returns the entry
    /// and its token (the only time the token exists: the server keeps its hash). Blocks on the
    /// store: call from the blocking pool.
    pub fn create(
        &self,
        config: SessionConfig,
        limits: &Limits,
        sockets: &CancellationToken,
    ) -> Result<(Arc<SessionEntry>, Token), AppError> {
        let config_json = serde_json::to_string(&config).map_err(AppError::internal)?;
        let session = Session::new(config).map_err(|e| AppError::from_session(&e))?;
        let token = Token::generate().map_err(AppError::internal)?;
        let now = unix_now();
        let too_many = || {
            AppError::of(
                ErrorCode::TooManySessions,
                format!("the server holds its maximum of {} sessions; delete one first", limits.max_sessions),
            )
            .with("limit", limits.max_sessions)
        };
        // The id is reserved under the map's lock; the commit happens outside it.
        let id = {
            let sessions = self.read();
            if sessions.len() >= limits.max_sessions {
                return Err(too_many());
            }
            loop {
                let id = auth::generate_id().map_err(AppError::internal)?;
                if !sessions.contains_key(&id) {
                    break id;
                }
            }
        };
        let record = SessionRecord {
            id: id.clone(),
            token_hash: store::sha256(token.reveal().as_bytes()),
            config_json,
            created_unix_s: now,
            last_active_unix_s: now,
        };
        let entry = Arc::new(self.entry(&record, session, sockets));
        {
            let mut sessions = self.write();
            if sessions.len() >= limits.max_sessions || sessions.contains_key(&id) {
                return Err(too_many());
            }
            sessions.insert(id.clone(), Arc::clone(&entry));
        }
        if let Err(e) = self.store.commit(vec![Write::CreateSession(record)]) {
            self.write().remove(&id);
            tracing::error!(error = %e, "store commit failed");
            return Err(AppError::of(ErrorCode::StorageUnavailable, "the store could not keep the session; retry")
                .with("retry_after_s", 1));
        }
        Ok((entry, token))
    }

    /// The session `id` if `presented` is its token; otherwise `404 session_not_found`,
    /// identical (in body and, up to the map look-up, in time) whether the session exists, the
    /// token is missing or the token is wrong.
    pub fn authorize(&self, id: &str, presented: Option<&str>) -> Result<Arc<SessionEntry>, AppError> {
        let entry = self.read().get(id).cloned();
        let presented = store::sha256(presented.unwrap_or("").as_bytes());
        match entry {
            Some(entry) if bool::from(entry.token_hash.ct_eq(&presented)) => Ok(entry),
            Some(_) => Err(AppError::session_not_found()),
            None => {
                let _ = DUMMY_HASH.ct_eq(&presented);
                Err(AppError::session_not_found())
            }
        }
    }

    /// [`Self::authorize`] for a request that changes the session: refused with
    /// `503 shutting_down` once the server drains (a batch queued now could not be committed
    /// and streamed before the exit).
    pub fn authorize_change(&self, id: &str, presented: Option<&str>) -> Result<Arc<SessionEntry>, AppError> {
        let entry = self.authorize(id, presented)?;
        if self.drain().is_draining() {
            return Err(shutting_down());
        }
        Ok(entry)
    }

    /// Remove a session (after [`Self::authorize`]), close its sockets, and — once its batch in
    /// flight, if any, is done — delete it from the store.
    pub async fn remove(&self, id: &str) -> Result<Option<Arc<SessionEntry>>, AppError> {
        let Some(entry) = self.write().remove(id) else { return Ok(None) };
        entry.closed.cancel();
        let turn = entry.writer.clone().lock_owned().await;
        let store = Arc::clone(&self.store);
        let id = id.to_string();
        let deleted = tokio::task::spawn_blocking(move || {
            let _turn = turn;
            store.commit(vec![Write::DeleteSession { id }])
        })
        .await
        .map_err(AppError::internal)?;
        deleted.map_err(|e| storage_error(&e))?;
        Ok(Some(entry))
    }

    /// Summaries of every session.
    pub fn summaries(&self) -> Vec<SessionSummary> {
        // Copy the Arcs out first: summarising takes each session's lock, not under the map's.
        let entries: Vec<Arc<SessionEntry>> = self.read().values().cloned().collect();
        entries.iter().map(|e| e.summary()).collect()
    }

    /// Every entry (for shutdown and the reaper).
    pub fn entries(&self) -> Vec<Arc<SessionEntry>> {
        self.read().values().cloned().collect()
    }

    /// One pass of the reaper: sessions idle (no batch, no subscriber) for longer than the
    /// expiry are deleted; sessions with subscribers are recorded as active. Returns the ids
    /// removed.
    pub async fn expire(&self, expiry: Duration) -> Vec<String> {
        if expiry.is_zero() {
            return Vec::new();
        }
        let now = unix_now();
        let mut touched = Vec::new();
        let mut expired = Vec::new();
        for entry in self.entries() {
            let mut state = entry.lock();
            if SessionEntry::subscribers(&state) > 0 {
                state.last_active_unix_s = now;
                touched.push(Write::Touch { session: entry.id.clone(), last_active_unix_s: now });
            } else if now - state.last_active_unix_s > expiry.as_secs_f64() && entry.writer.try_lock().is_ok() {
                expired.push(entry.id.clone());
            }
        }
        if !touched.is_empty() {
            let store = Arc::clone(&self.store);
            let _ = tokio::task::spawn_blocking(move || store.commit(touched)).await;
        }
        let mut removed = Vec::new();
        for id in expired {
            if let Ok(Some(_)) = self.remove(&id).await {
                tracing::info!(session = %id, "session expired");
                removed.push(id);
            }
        }
        removed
    }

    /// Rebuild every session the store keeps: each session's log replayed through
    /// [`Session::apply`] (deterministic: the result is the session that stopped, bit for bit),
    /// its history from the stored fixes. Sessions replay in parallel on every core. Blocks.
    pub fn restore(&self, limits: &Limits, sockets: &CancellationToken) -> Result<Restored, store::StoreError> {
        let started = Instant::now();
        let records = self.store.records()?;
        let threads = std::thread::available_parallelism().map_or(1, std::num::NonZero::get).min(records.len().max(1));
        let next = std::sync::atomic::AtomicUsize::new(0);
        let results: Mutex<Vec<(SessionEntry, Replayed)>> = Mutex::default();
        let failure: Mutex<Option<store::StoreError>> = Mutex::default();
        // One session at a time per thread: only a few sessions' logs are in memory at once.
        std::thread::scope(|scope| {
            for _ in 0..threads {
                scope.spawn(|| {
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(record) = records.get(i) else { break };
                        let stored = match self.store.load_session(&record.id) {
                            Ok(Some(stored)) => stored,
                            Ok(None) => continue,
                            Err(e) => {
                                *failure.lock().unwrap_or_else(PoisonError::into_inner) = Some(e);
                                break;
                            }
                        };
                        if let Some(rebuilt) = self.rebuild(&stored, limits, sockets) {
                            results.lock().unwrap_or_else(PoisonError::into_inner).push(rebuilt);
                        }
                    }
                });
            }
        });
        if let Some(e) = failure.into_inner().unwrap_or_else(PoisonError::into_inner) {
            return Err(e);
        }
        let mut restored = Restored::default();
        let mut sessions = self.write();
        for (entry, replayed) in results.into_inner().unwrap_or_else(PoisonError::into_inner) {
            restored.sessions += 1;
            restored.epochs += replayed.epochs;
            restored.failed += usize::from(replayed.failed);
            restored.diverged += usize::from(replayed.diverged);
            restored.from_snapshots += usize::from(replayed.from_snapshot);
            sessions.insert(entry.id.clone(), Arc::new(entry));
        }
        restored.elapsed = started.elapsed();
        Ok(restored)
    }

    /// One stored session rebuilt: (entry, epochs replayed, whether the replay stopped early,
    /// whether its last fix differs from the stored one); `None` when its session object no
    /// longer builds (logged; kept in the store).
    fn rebuild(
        &self,
        stored: &StoredSession,
        limits: &Limits,
        sockets: &CancellationToken,
    ) -> Option<(SessionEntry, Replayed)> {
        let id = &stored.record.id;
        let config = match wire::decode::<SessionConfig>(&stored.record.config_json) {
            Ok(config) => config,
            Err(e) => {
                tracing::error!(session = %id, error = %e, "stored session object no longer decodes; session not loaded");
                return None;
            }
        };
        let session = match Session::new(config.clone()) {
            Ok(s) => s,
            Err(e) => {
                tracing::error!(session = %id, error = %e, "stored session object is refused now; session not loaded");
                return None;
            }
        };
        let mut state = SessionState::new(session, stored.record.last_active_unix_s);
        let mut session = (*state.session).clone();
        // The snapshot, when this build can read it, stands for the log up to `covers_seq`.
        let mut covered = None;
        if let Some(snapshot) = &stored.snapshot {
            match ServiceSnapshot::from_bytes(&snapshot.state, &session) {
                Ok((service, restored)) => {
                    session = restored;
                    state.log_bytes = service.log_bytes;
                    for remembered in service.remembered {
                        state.remember(remembered);
                    }
                    covered = Some(snapshot.covers_seq);
                }
                Err(e) => {
                    tracing::warn!(session = %id, error = %e, "snapshot not usable: the whole log is replayed");
                }
            }
        }
        let mut epochs_replayed = 0;
        let mut failed = false;
        for entry in &stored.log {
            state.next_seq = entry.seq() + 1;
            if failed || covered.is_some_and(|c| entry.seq() <= c) {
                continue;
            }
            let (logged_len, idempotency) = match entry {
                LogEntry::Reset { t_floor, epochs, batches, last_fix_json, .. } => {
                    let last_fix = last_fix_json.as_deref().and_then(|j| wire::decode::<wire::Fix>(j).ok());
                    let counters = crate::session::Counters { epochs: *epochs, batches: *batches };
                    let reset = ResetState { t_floor: *t_floor, counters, last_fix };
                    match Session::after_reset(config.clone(), reset) {
                        Ok(s) => session = s,
                        Err(e) => {
                            tracing::error!(session = %id, error = %e, "reset does not replay");
                            failed = true;
                        }
                    }
                    state.log_bytes = 0;
                    state.forget_all();
                    continue;
                }
                LogEntry::Batch { epochs_json, idempotency, .. } => (epochs_json.len(), idempotency),
                LogEntry::Input { body, idempotency, .. } => (body.len(), idempotency),
            };
            // The same code as the request took, without the limits of now.
            let applied = match Change::from_log(entry) {
                Some(Ok((change, now_unix_s))) => change.apply(&session, None, now_unix_s).map_err(|e| e.to_string()),
                Some(Err(e)) => Err(e),
                None => continue,
            };
            match applied {
                Ok((next, fixes, reply)) => {
                    session = next;
                    epochs_replayed += fixes.len() as u64;
                    state.log_bytes += logged_len;
                    if let Some(Idempotency { key, request_hash }) = idempotency {
                        state.remember(Remembered {
                            key: key.clone(),
                            hash: *request_hash,
                            first_t: fixes.first().map(|f| f.t),
                            count: fixes.len(),
                            reply,
                        });
                    }
                }
                Err(e) => {
                    tracing::error!(session = %id, seq = entry.seq(), error = %e,
                        "a logged change no longer applies; the session is restored up to the one before");
                    failed = true;
                }
            }
        }
        state.session = Arc::new(session);
        let fixes: Vec<HistoryFix> = stored.fixes.iter().map(|f| HistoryFix::from_json(f.t, &f.json)).collect();
        state.push_history(fixes, limits);
        let diverged = match (state.session.last_fix(), stored.fixes.last()) {
            (Some(fix), Some(kept)) if fix.t == kept.t => {
                serde_json::to_string(fix).map_or(true, |json| json != kept.json)
            }
            _ => false,
        };
        if diverged {
            tracing::warn!(session = %id, "the rebuilt session's last fix differs from the stored one (another estimator version?)");
        }
        let entry = SessionEntry {
            id: id.clone(),
            token_hash: stored.record.token_hash,
            created_unix_s: stored.record.created_unix_s,
            writer: Arc::default(),
            state: Mutex::new(state),
            closed: sockets.child_token(),
            store: Arc::clone(&self.store),
            drain: Arc::clone(&self.drain),
        };
        Some((entry, Replayed { epochs: epochs_replayed, failed, diverged, from_snapshot: covered.is_some() }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `epochs` epochs of `satellites` satellites each.
    fn batch(epochs: usize, satellites: usize) -> Change {
        let satellite = serde_json::json!({"id": "G01", "position": [2.0e7, 0.0, 0.0], "range": 2.0e7});
        let epochs = (0..epochs)
            .map(|k| {
                serde_json::from_value(
                    serde_json::json!({"t": k as f64, "satellites": vec![satellite.clone(); satellites]}),
                )
                .expect("an epoch")
            })
            .collect();
        Change::Epochs(epochs)
    }

    /// Which batches run on the async worker: small ones of the in-memory store, bounded by
    /// epochs (an epoch costs mostly per epoch) and by satellites; never a durable store's,
    /// never raw GNSS input.
    #[test]
    fn only_small_in_memory_epoch_batches_run_inline() {
        assert!(runs_inline(&batch(1, 12), true));
        assert!(runs_inline(&batch(APPLY_INLINE_MAX_EPOCHS, 12), true));
        assert!(runs_inline(&batch(1, APPLY_INLINE_MAX_SATELLITES), true));
        assert!(runs_inline(&batch(APPLY_INLINE_MAX_EPOCHS, 0), true));
        assert!(!runs_inline(&batch(APPLY_INLINE_MAX_EPOCHS + 1, 1), true));
        assert!(!runs_inline(&batch(127, 1), true));
        assert!(!runs_inline(&batch(1, APPLY_INLINE_MAX_SATELLITES + 1), true));
        assert!(!runs_inline(&batch(10, 13), true));
        assert!(!runs_inline(&batch(1, 4), false));
        let gnss = GnssBody::from_log("observations/rtcm", &[0xD3]).map(Change::Gnss).expect("a GNSS change");
        assert!(!runs_inline(&gnss, true));
    }
}
