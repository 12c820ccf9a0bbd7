//! `GET /v1/sessions/{id}/stream`: one WebSocket task per subscriber. It forwards every new fix
//! of the session, applies batches the client sends on the same socket, and closes on session
//! deletion or server shutdown (axum 0.8's graceful shutdown does not wait for upgraded
//! connections, so each task hears the cancellation itself and the server waits on a
//! `TaskTracker`).
//!
//! Fan-out is bounded: all subscribers of a session share one `broadcast` ring of
//! `stream_capacity` fixes. A subscriber that falls further behind gets a `lagged` message with
//! how many fixes it missed and the `t` to resync from (`GET .../fixes?after=t`), then carries
//! on — it is never silently dropped, and it never makes the server buffer more (each send
//! waits for the socket, with a timeout). A GNSS session's socket (`"input": "gnss"`) also takes
//! RTCM 3 as binary messages (any chunk: frames may be split across messages) and raw JSON
//! observations as text ([`super::gnss`]). Messages: `api/websocket.md`.

use std::sync::Arc;

use axum::Extension;
use axum::extract::ws::{
    CloseFrame, Message, Utf8Bytes, WebSocket, WebSocketUpgrade, rejection::WebSocketUpgradeRejection,
};
use axum::extract::{RawQuery, State};
use axum::http::HeaderMap;
use axum::response::Response;
use tokio::sync::broadcast::{self, error::RecvError, error::TryRecvError};

use super::AppState;
use super::auth;
use super::body;
use super::conn::Slot;
use super::error::AppError;
use super::gnss;
use super::registry::{BatchRequest, Change, SessionEntry, StreamedFix};
use super::routes::{SessionId, check_batch, check_idempotency_key, json_list};
use crate::wire::service::ServerMessage;
use crate::wire::{Batch, Input, RawBatch};

/// Close code for a server going down (RFC 6455 §7.4.1 "going away").
const CLOSE_GOING_AWAY: u16 = 1001;
/// Close code after `DELETE` of the session (normal closure: the stream has ended).
const CLOSE_NORMAL: u16 = 1000;
/// Close code for a message over `max_body_bytes`.
const CLOSE_TOO_BIG: u16 = 1009;
/// How long to wait for the peer's answering Close frame: a well-behaved client answers at
/// once, and a silent one must not hold up shutdown.
const CLOSE_HANDSHAKE_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(2);

/// The upgrade handler: authorise (before upgrading, so a refusal is a plain HTTP `401`),
/// subscribe (before the `101`, so nothing committed after the handshake is missed), upgrade.
pub async fn stream(
    State(state): State<AppState>,
    SessionId(id): SessionId,
    RawQuery(query): RawQuery,
    headers: HeaderMap,
    slot: Option<Extension<Arc<Slot>>>,
    upgrade: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Result<Response, AppError> {
    let token = auth::websocket_token(&headers, query.as_deref());
    let entry = state.registry().authorize(&id, token.as_deref())?;
    let upgrade =
        upgrade.map_err(|r| AppError::new(r.status(), crate::wire::ErrorCode::WebsocketRequired, r.body_text()))?;
    let limits = state.limits();
    let (receiver, last_t) = entry.subscribe(limits.stream_capacity);
    let connection = state.next_connection_id();
    // Held by the socket task until it ends: shutdown waits for every such token.
    let tracked = state.tracker().token();
    let upgrade = upgrade
        .protocols([auth::WS_PROTOCOL])
        .max_message_size(limits.max_body_bytes)
        .max_frame_size(limits.max_body_bytes)
        .on_failed_upgrade(|error| tracing::debug!(%error, "websocket upgrade failed"));
    Ok(upgrade.on_upgrade(move |socket| async move {
        let _tracked = tracked;
        // The connection's place under the cap stays taken while the socket lives.
        let _slot = slot.map(|Extension(slot)| {
            slot.upgraded();
            slot
        });
        let input = entry.input();
        let subscriber = Subscriber { state, entry, input, connection, last_sent_t: last_t, receiver };
        subscriber.run(socket, last_t).await;
    }))
}

/// Why the socket loop stopped.
enum Stop {
    /// The peer closed or the connection broke.
    Gone,
    /// Session deleted or server shutting down: send a Close frame.
    Closing,
}

struct Subscriber {
    state: AppState,
    entry: Arc<SessionEntry>,
    /// What the session takes: epochs (text batches) or raw observations (RTCM 3 binary, raw
    /// JSON text).
    input: Input,
    connection: u64,
    /// `t` of the last fix this socket delivered: where a lagging client resyncs from.
    last_sent_t: Option<f64>,
    receiver: broadcast::Receiver<StreamedFix>,
}

impl Subscriber {
    async fn run(mut self, mut socket: WebSocket, last_t: Option<f64>) {
        let metrics = Arc::clone(self.state.metrics());
        metrics.ws_opened();
        tracing::debug!(session = self.entry.id(), connection = self.connection, "subscriber connected");
        let hello = ServerMessage::Subscribed { session: self.entry.id().to_string(), last_t };
        let mut outcome = self.send_json(&mut socket, &hello).await;
        while outcome.is_ok() {
            outcome = self.step(&mut socket).await;
        }
        if let Err(Stop::Closing) = outcome {
            let (code, reason) = if self.state.shutdown().is_cancelled() {
                (CLOSE_GOING_AWAY, "server shutting down")
            } else {
                (CLOSE_NORMAL, "session deleted")
            };
            self.close(&mut socket, code, reason).await;
        }
        metrics.ws_closed();
        tracing::debug!(session = self.entry.id(), connection = self.connection, "subscriber disconnected");
    }

    /// Wait for the next thing to do and do it.
    async fn step(&mut self, socket: &mut WebSocket) -> Result<(), Stop> {
        tokio::select! {
            // Closing first: a busy stream must not delay shutdown.
            biased;
            () = self.entry.closed().cancelled() => {
                self.flush(socket).await;
                Err(Stop::Closing)
            }
            incoming = socket.recv() => match incoming {
                None => Err(Stop::Gone),
                Some(Err(error)) => {
                    if is_capacity_error(error) {
                        self.close(socket, CLOSE_TOO_BIG, "message exceeds max_body_bytes").await;
                    }
                    Err(Stop::Gone)
                }
                Some(Ok(Message::Text(text))) => match self.input {
                    Input::Epochs => self.client_batch(socket, text).await,
                    Input::Gnss => self.client_raw(socket, text).await,
                },
                Some(Ok(Message::Binary(bytes))) => match self.input {
                    Input::Gnss => self.client_observations(socket, gnss::GnssBody::RtcmObservations(bytes)).await,
                    Input::Epochs => {
                        let error = AppError::of(
                            crate::wire::ErrorCode::InvalidJson,
                            "send batches as text frames (binary frames are RTCM 3, for sessions with \"input\": \"gnss\")",
                        );
                        self.send_error(socket, error).await
                    }
                },
                Some(Ok(Message::Close(_))) => Err(Stop::Gone),
                // tungstenite answers pings itself.
                Some(Ok(Message::Ping(_) | Message::Pong(_))) => Ok(()),
            },
            received = self.receiver.recv() => match received {
                Ok(fix) => self.forward(socket, fix).await,
                Err(RecvError::Lagged(missed)) => self.lagged(socket, missed).await,
                // The sender lives as long as a receiver does; it cannot close under us.
                Err(RecvError::Closed) => Err(Stop::Gone),
            },
        }
    }

    /// Before a Close: send every fix committed so far that this socket has not had (at most a
    /// ring's worth; each send bounded by the send timeout). Shutdown closes the sockets only
    /// once no batch can commit any more, so a subscriber gets every fix any client was told of.
    async fn flush(&mut self, socket: &mut WebSocket) {
        let timeout = self.state.limits().ws_send_timeout;
        for _ in 0..=self.state.limits().stream_capacity {
            let sent = match self.receiver.try_recv() {
                Ok(fix) if fix.origin == Some(self.connection) => continue,
                Ok(fix) => {
                    let t = fix.t;
                    let sent = tokio::time::timeout(timeout, socket.send(Message::Text(fix.message))).await;
                    if matches!(sent, Ok(Ok(()))) {
                        self.last_sent_t = Some(t);
                        self.state.metrics().fix_streamed(1);
                    }
                    sent
                }
                Err(TryRecvError::Lagged(missed)) => {
                    self.state.metrics().ws_lagged(missed);
                    let message = ServerMessage::Lagged { missed, resync_from_t: self.last_sent_t };
                    let Ok(text) = serde_json::to_string(&message) else { return };
                    tokio::time::timeout(timeout, socket.send(Message::Text(text.into()))).await
                }
                Err(TryRecvError::Empty | TryRecvError::Closed) => return,
            };
            if !matches!(sent, Ok(Ok(()))) {
                return;
            }
        }
    }

    async fn forward(&mut self, socket: &mut WebSocket, fix: StreamedFix) -> Result<(), Stop> {
        if fix.origin == Some(self.connection) {
            // Already delivered in this socket's `fixes` reply.
            return Ok(());
        }
        self.send(socket, Message::Text(fix.message)).await?;
        self.last_sent_t = Some(fix.t);
        self.state.metrics().fix_streamed(1);
        Ok(())
    }

    async fn lagged(&mut self, socket: &mut WebSocket, missed: u64) -> Result<(), Stop> {
        self.state.metrics().ws_lagged(missed);
        tracing::debug!(session = self.entry.id(), connection = self.connection, missed, "subscriber lagged");
        let message = ServerMessage::Lagged { missed, resync_from_t: self.last_sent_t };
        self.send_json(socket, &message).await
    }

    /// A batch sent on the socket: same checks and path as `POST .../measurements`; the reply
    /// is one `fixes` message (or an `error`), placed after every fix committed before it.
    async fn client_batch(&mut self, socket: &mut WebSocket, text: Utf8Bytes) -> Result<(), Stop> {
        let state = self.state.clone();
        let decoded = body::decode::<Batch>(text.into()).await;
        let checked = decoded.and_then(|b| {
            check_batch(&b.epochs, state.limits())?;
            if let Some(key) = &b.idempotency_key {
                check_idempotency_key(key, "idempotency_key")?;
            }
            Ok(b)
        });
        let batch = match checked {
            Ok(batch) => batch,
            Err(error) => return self.send_error(socket, error).await,
        };
        let request = BatchRequest {
            change: Change::Epochs(batch.epochs),
            idempotency_key: batch.idempotency_key,
            origin: Some(self.connection),
        };
        let applied = self.entry.apply_batch(request, state.limits(), state.metrics()).await;
        let fixes = match applied {
            Ok(applied) => applied.fixes,
            Err(error) => return self.send_error(socket, error).await,
        };
        let reply = json_list("{\"type\":\"fixes\",\"fixes\":[", fixes.iter().map(|f| &f.fix), "]}");
        self.reply(socket, &fixes, reply).await
    }

    /// Raw JSON observations sent to a GNSS session's socket: as `POST .../observations`.
    async fn client_raw(&mut self, socket: &mut WebSocket, text: Utf8Bytes) -> Result<(), Stop> {
        let state = self.state.clone();
        let decoded = body::decode::<RawBatch>(text.into()).await;
        match decoded.and_then(|b| gnss::check_raw(&b, &state).map(|()| b)) {
            Ok(batch) => self.client_observations(socket, gnss::GnssBody::JsonObservations(batch)).await,
            Err(error) => self.send_error(socket, error).await,
        }
    }

    /// Raw observations (RTCM 3 bytes, raw JSON) on a GNSS session's socket; the reply is one
    /// `observations` message.
    async fn client_observations(&mut self, socket: &mut WebSocket, input: gnss::GnssBody) -> Result<(), Stop> {
        let state = self.state.clone();
        let applied = gnss::apply_observations(&state, &self.entry, input, None, Some(self.connection)).await;
        let reply = applied.and_then(|(fixes, outcome, _)| {
            let r = outcome.reply;
            let message = ServerMessage::Observations {
                fixes: Vec::new(),
                dropped: r.dropped,
                rtcm: r.rtcm,
                warnings: r.warnings,
            };
            Ok((gnss::reply_json(&fixes, &message)?, fixes))
        });
        match reply {
            Ok((reply, fixes)) => self.reply(socket, &fixes, reply).await,
            Err(error) => self.send_error(socket, error).await,
        }
    }

    /// Send the direct reply to this client's batch, after the fixes others committed before it.
    async fn reply(&mut self, socket: &mut WebSocket, fixes: &[StreamedFix], reply: Vec<u8>) -> Result<(), Stop> {
        // Keep the stream in commit order: forward what others committed before this batch,
        // stopping at this batch's first fix (at most one ring's worth).
        for _ in 0..self.state.limits().stream_capacity {
            match self.receiver.try_recv() {
                Ok(fix) if fix.origin == Some(self.connection) => break,
                Ok(fix) => self.forward(socket, fix).await?,
                Err(TryRecvError::Lagged(missed)) => self.lagged(socket, missed).await?,
                Err(TryRecvError::Empty | TryRecvError::Closed) => break,
            }
        }
        let text = Utf8Bytes::try_from(reply).map_err(|_| Stop::Gone)?;
        self.send(socket, Message::Text(text)).await?;
        if let Some(last) = fixes.last() {
            self.last_sent_t = Some(last.t);
        }
        self.state.metrics().fix_streamed(fixes.len() as u64);
        Ok(())
    }

    async fn send_error(&mut self, socket: &mut WebSocket, error: AppError) -> Result<(), Stop> {
        self.state.metrics().rejected(error.code);
        tracing::debug!(code = error.code.as_str(), message = %error.message, "websocket batch refused");
        self.send_json(socket, &ServerMessage::Error { error: error.detail() }).await
    }

    async fn send_json(&mut self, socket: &mut WebSocket, message: &ServerMessage) -> Result<(), Stop> {
        let text = serde_json::to_string(message).map_err(|_| Stop::Gone)?;
        self.send(socket, Message::Text(text.into())).await
    }

    /// Send one message; waits for the socket (that is the back-pressure), up to the timeout.
    async fn send(&mut self, socket: &mut WebSocket, message: Message) -> Result<(), Stop> {
        // Not interrupted when the session closes: the message (often a fix already taken from
        // the ring) would be lost, and a subscriber must get every committed fix before the
        // Close. The send timeout bounds it; the next step sees the close.
        let timeout = self.state.limits().ws_send_timeout;
        match tokio::time::timeout(timeout, socket.send(message)).await {
            Ok(Ok(())) => Ok(()),
            Ok(Err(_)) => Err(Stop::Gone),
            Err(_) => {
                self.state.metrics().ws_send_timeout();
                tracing::info!(
                    session = self.entry.id(),
                    connection = self.connection,
                    "websocket send timed out; closing"
                );
                Err(Stop::Gone)
            }
        }
    }

    /// Best effort: send a Close frame and wait (bounded) for the peer's, as RFC 6455 asks.
    async fn close(&self, socket: &mut WebSocket, code: u16, reason: &'static str) {
        let frame = Message::Close(Some(CloseFrame { code, reason: Utf8Bytes::from_static(reason) }));
        let handshake = async {
            socket.send(frame).await.ok()?;
            while let Some(Ok(message)) = socket.recv().await {
                if matches!(message, Message::Close(_)) {
                    break;
                }
            }
            Some(())
        };
        let _ = tokio::time::timeout(CLOSE_HANDSHAKE_TIMEOUT, handshake).await;
    }
}

fn is_capacity_error(error: axum::Error) -> bool {
    use tokio_tungstenite::tungstenite::Error;
    matches!(error.into_inner().downcast_ref::<Error>(), Some(Error::Capacity(_)))
}
