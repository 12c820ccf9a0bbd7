openapi: 3.1.0
info:
  title: riccati-pnt service
  version: 0.1.0
  summary: Position and clock bias from biased ranges with the Riccati observers of Hamel & Samson.
  description: |
    `riccati-pnt serve` holds many observer sessions, takes measurement batches over HTTP
    (JSON or NDJSON) or a WebSocket, and streams every fix with its diagnostics to the
    session's subscribers. The JSON objects (epoch, session, fix, check query) are the same as
    the command line's. WebSocket messages: `api/websocket.md`. User guide: `docs/service.md`.

    **Authentication.** `POST /v1/sessions` answers a random 256-bit `token`. Every request on
    that session carries it as `Authorization: Bearer <token>`; the stream also accepts it as a
    `Sec-WebSocket-Protocol` entry `bearer.<token>` (offered together with `riccati-pnt.v1`) or a
    `token` query parameter. An unknown session, a missing token and a wrong token all get the
    same `404 session_not_found`, so a reply never tells whether a session exists. Listing all
    sessions needs the admin token (`RICCATI_PNT_ADMIN_TOKEN`).

    **GNSS receivers.** A session created with `"input": "gnss"` takes a receiver's raw
    observations instead of epochs — RTCM 3 (MSM4–7 of GPS, Galileo, BeiDou, QZSS; 1002/1004),
    a RINEX observation file (plain or Compact, gzip allowed) or raw JSON pseudoranges — on
    `POST .../observations` and its WebSocket (RTCM 3 as binary messages, raw JSON as text), and
    broadcast ephemerides (a RINEX navigation file, RTCM 3 1019/1042/1044/1045/1046) on `POST
    .../navigation` or inside the RTCM stream, at any time. Each complete epoch is reduced by the
    same code as `riccati-pnt solve --rinex-obs` (satellite orbits and clocks, group delay,
    Klobuchar, Saastamoinen, Sagnac, elevation mask) and gives a fix like any other; an epoch
    without a usable ephemeris is reported in `dropped` with its reason, not held back.

    **Errors.** Every refusal is `{"error": {"code", "message", "details"}}`; `details.path`
    names the place (`epochs[17].satellites[3].range`), `details.line` the 1-based line of an
    NDJSON body. Codes and statuses are listed under `components.schemas.ErrorCode`. A refused
    batch changes nothing in the session.

    **Durability.** Sessions outlive the process (`--data-dir`, SQLite; `--ephemeral`: memory
    only). A change is answered `200` only once it is committed to disk: a batch of epochs,
    a GNSS session's raw observations (RTCM 3 bytes in any chunks, RINEX, raw JSON) and
    navigation data (RINEX, RTCM 3), a reset. The log keeps each as it came (epochs as JSON,
    GNSS inputs as their bytes with their kind and the server's clock at the time), and a
    restart replays it through the same code — an RTCM frame split across two posts is
    reassembled as it was. After a crash and restart every acknowledged change, fix and
    token is there, and the next request's fixes are bit for bit those of a server that never
    stopped. A retry that carries the same `Idempotency-Key` (header on `.../measurements`,
    `.../observations` and `.../navigation`, or `idempotency_key` in a JSON or WebSocket
    batch of epochs) gets the original reply (`Idempotent-Replayed: true`) instead of being
    applied twice or refused as non-monotonic; a key is remembered per session for its 256
    newest changes, since the last reset (the WebSocket's binary RTCM messages and raw JSON
    messages carry no key). On SIGTERM every queued change is applied and answered (or
    refused with `503 shutting_down` past `--shutdown-grace-s`), every committed fix is
    streamed to the subscribers, and only then are their sockets closed.

    **Numbers.** Every number in and out is finite: a fix with a non-finite number anywhere
    (position, velocity and its sigma, inter-system biases, innovations, diagnostics) is
    never committed (the batch is refused, `422 numerical_failure` at the epoch, the session
    unchanged; a GNSS stream drops that epoch as `refused` and its estimator stays as it was
    before it; `POST .../reset` restarts an observer that keeps failing). Inputs: `t` within
    ±1e10 s; coordinates within ±4e9 m; ranges in [0, 4e9] m (negative pseudoranges are
    refused, for every model); `sigma` positive, at most 4e9 m; `range_rate` and
    `range_rate_sigma` within 1e5 m/s; `system` one letter; speeds (the body's and the
    satellites') at most 1e5 m/s; ids at most 64 bytes. Session objects: each number within
    the range its schema states (`minimum`/`maximum`), else `422` at its path.

    **Browsers (CORS).** The dashboard at `/` is same-origin and needs nothing. Pages of other
    origins may call the API only when allowed with `--cors-origin <origin>` (repeatable, or
    `RICCATI_PNT_CORS_ORIGIN` comma-separated; `*` allows any): their preflights (`OPTIONS`)
    are answered with `Access-Control-Allow-Origin`, `-Methods`, `-Headers: authorization,
    content-type`; a request from an origin not allowed (preflight, plain or WebSocket
    upgrade) gets `403 origin_not_allowed`. Requests without `Origin` (curl, servers) are not
    affected.
    **Limits** (flags of `riccati-pnt serve`, defaults in brackets): `--max-body-bytes`
    [16777216], `--max-epochs-per-batch` [1000], `--max-satellites-per-epoch` [256],
    `--history-len` [2048], `--stream-capacity` [1024], `--max-sessions` [1000],
    `--max-fixes-per-page` [1000], `--ws-send-timeout-s` [10], `--shutdown-grace-s` [5],
    `--tcp-send-buffer-bytes` [kernel default], `--header-read-timeout-s` [10],
    `--body-read-timeout-s` [60], `--idle-timeout-s` [60], `--write-timeout-s` [30],
    `--max-connections` [4096] (lowered to stay below the open-file limit),
    `--max-uri-bytes` [8192], `--history-max-bytes` [8388608], `--max-session-log-bytes`
    [268435456], `--session-idle-expiry-s` [86400], `--create-burst` [10],
    `--create-per-minute` [10], `--metrics-admin-only` [off]. Creating a session needs the
    creation token when `RICCATI_PNT_CREATE_TOKEN` is set, and is rate-limited per client
    address otherwise.
  license:
    name: MIT OR Apache-2.0
servers:
  - url: http://127.0.0.1:8080
tags:
  - name: dashboard
  - name: sessions
  - name: measurements
  - name: stateless
  - name: operations
security: []

paths:
  /:
    get:
      tags: [dashboard]
      operationId: dashboard
      summary: The dashboard page (also at /dashboard)
      description: |
        One self-contained HTML page (no external resource): open a session by id and token
        (typed in, or in the URL fragment `#id=<id>&token=<token>`, which never reaches the
        server) and watch its track, clock, conditioning, uniqueness, DOPs, innovations, sky
        plot and residuals live over the stream. `riccati-pnt report` writes the same page for
        a whole run as one file.
      responses:
        '200':
          description: The page.
          content:
            text/html:
              schema: {type: string}
  /dashboard:
    get:
      tags: [dashboard]
      operationId: dashboardPage
      summary: The dashboard page (same as /)
      responses:
        '200':
          description: The page.
          content:
            text/html:
              schema: {type: string}

  /v1/sessions:
    post:
      tags: [sessions]
      operationId: createSession
      summary: Create a session
      description: Validates the session object and builds its observer. The token is shown once.
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/SessionConfig'}
            examples:
              gnss: {$ref: '#/components/examples/SessionGnss'}
              gnss_outputs: {$ref: '#/components/examples/SessionGnssOutputs'}
              gnss_input: {$ref: '#/components/examples/SessionGnssInput'}
              room: {$ref: '#/components/examples/SessionRoom2d'}
              paper: {$ref: '#/components/examples/SessionPaper'}
      responses:
        '201':
          description: Created.
          headers:
            Location:
              description: '`/v1/sessions/{id}`'
              schema: {type: string}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/SessionCreated'}
              examples:
                created: {$ref: '#/components/examples/SessionCreated'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '413': {$ref: '#/components/responses/TooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '422': {$ref: '#/components/responses/Unprocessable'}
        '429': {$ref: '#/components/responses/RateLimited'}
        '503': {$ref: '#/components/responses/Unavailable'}
    get:
      tags: [sessions]
      operationId: listSessions
      summary: List all sessions (admin token)
      security: [{admin: []}]
      responses:
        '200':
          description: Every session, in no particular order.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/SessionList'}
              examples:
                list: {$ref: '#/components/examples/SessionList'}
        '401': {$ref: '#/components/responses/Unauthorized'}

  /v1/sessions/{id}:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    get:
      tags: [sessions]
      operationId: getSession
      summary: A session's configuration, latest fix and counters
      security: [{session: []}]
      responses:
        '200':
          description: The session.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/SessionInfo'}
              examples:
                info: {$ref: '#/components/examples/SessionInfo'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '404': {$ref: '#/components/responses/SessionNotFound'}
        '414': {$ref: '#/components/responses/UriTooLong'}
    delete:
      tags: [sessions]
      operationId: deleteSession
      summary: Delete a session and close its WebSockets (close code 1000)
      security: [{session: []}]
      responses:
        '204':
          description: Deleted.
        '404': {$ref: '#/components/responses/SessionNotFound'}

  /v1/sessions/{id}/measurements:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    post:
      tags: [measurements]
      operationId: postMeasurements
      summary: Apply a batch of epochs; one fix per epoch, in order
      description: |
        Batches of one session are applied strictly in order (concurrent posts queue); a batch is
        atomic: if any epoch is refused, none is applied. Every fix is also pushed to the
        session's WebSocket subscribers. With `Content-Type: application/x-ndjson` (also
        `application/jsonl`) the body is one epoch object per line, blank lines ignored;
        `epochs[i]` in an error is then the i-th epoch line and `details.line` its line number.
        No `Content-Type` is read as JSON.
      security: [{session: []}]
      parameters:
        - name: Idempotency-Key
          in: header
          required: false
          description: >-
            1 to 255 visible ASCII characters, unique per batch. A batch posted again with the same
            key and the same epochs (a retry after a lost reply) gets the original reply, with the
            header `Idempotent-Replayed: true`, and is not applied again; the same key with other
            epochs is `409 idempotency_conflict`. The body's `idempotency_key` does the same (both
            given: they must agree).
          schema: {type: string, minLength: 1, maxLength: 255}
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/Batch'}
            examples:
              batch: {$ref: '#/components/examples/Batch'}
          application/x-ndjson:
            schema:
              type: string
              description: One `Epoch` object per line.
      responses:
        '200':
          description: The fixes, committed to the store before this reply.
          headers:
            Idempotent-Replayed:
              description: '`true` when this is the original reply of a batch applied before under the same key.'
              schema: {type: string}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/FixesReply'}
              examples:
                fixes: {$ref: '#/components/examples/FixesReply'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '404': {$ref: '#/components/responses/SessionNotFound'}
        '408': {$ref: '#/components/responses/RequestTimeout'}
        '409': {$ref: '#/components/responses/Conflict'}
        '413': {$ref: '#/components/responses/TooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '422': {$ref: '#/components/responses/Unprocessable'}
        '503': {$ref: '#/components/responses/Unavailable'}
        '507': {$ref: '#/components/responses/QuotaExceeded'}

  /v1/sessions/{id}/reset:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    post:
      tags: [sessions]
      operationId: resetSession
      summary: Restart the session's observer from its session object
      description: |
        Recovery for a session whose batches keep failing (`numerical_failure`) or whose log is
        full (`quota_exceeded`): the observer is rebuilt from the session object as at creation;
        the fix history, the counters and the token stay, and the next epoch must still come
        after the last one applied. A GNSS session starts over entirely: its navigation data
        and RTCM decoders are dropped too (post the navigation data again). The session's log starts anew (a restart replays from here)
        and the idempotency keys seen before are forgotten. Durable like a batch. No body.
      security: [{session: []}]
      responses:
        '200':
          description: The session after the reset.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/SessionInfo'}
              examples:
                info: {$ref: '#/components/examples/SessionInfo'}
        '404': {$ref: '#/components/responses/SessionNotFound'}
        '503': {$ref: '#/components/responses/Unavailable'}

  /v1/sessions/{id}/observations:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    post:
      tags: [measurements]
      operationId: postObservations
      summary: A GNSS receiver's raw observations (RTCM 3, RINEX or raw JSON); a fix per epoch
      description: |
        For sessions created with `"input": "gnss"` (others: `409 wrong_input`). By `Content-Type`:

        - `application/rtcm3` (or NTRIP's `gnss/data`): the next bytes of the session's RTCM 3
          stream, in chunks of any size — a frame split across requests is completed by the next
          one. MSM4–7 of GPS, Galileo, BeiDou and QZSS (QZSS is decoded, not used), 1002/1004, the
          ephemerides 1019/1042/1044/1045/1046 (taken into the session's navigation data as they
          come), 1005/1006. Frames with a bad CRC, unknown message types and garbage are counted
          (`rtcm`, `/metrics`) and skipped; an epoch spread over several MSMs (multiple-message
          bit) is complete when its last message arrives. A stream is never refused for its
          content: an epoch the estimator refuses is reported in `dropped` (`refused`, with its
          code). RTCM 3 carries only a time of week: give the session `gnss.reference_time`
          for a recording, or post navigation data first (else the server's clock dates it).
        - `text/x-rinex`: a RINEX observation file (2.10–4.xx or Compact RINEX 1.0/3.0; gzip
          recognised by its first bytes). Atomic: a file that does not parse (`400
          invalid_rinex`, `details.line`), or with an epoch the estimator refuses (its code,
          `details.line`), changes nothing.
        - `application/json`: raw pseudoranges (`RawBatch`), atomic like the measurements.

        Epochs the navigation data do not cover yet are `dropped` (`no_ephemeris`); fixes start
        with the first epoch they cover. Every fix is also pushed to the session's subscribers.
        At most `max_epochs_per_batch` epochs per request (`413 batch_too_large`). Durable:
        the body is logged as sent before the reply, and a restart replays it.
      security: [{session: []}]
      parameters:
        - name: Idempotency-Key
          in: header
          required: false
          description: >-
            As for `.../measurements`: the same key with the same body (and `Content-Type`) gets
            the original reply, `Idempotent-Replayed: true`, and is not applied again — an RTCM
            chunk retried after a lost reply is not fed to the decoder twice; the same key with
            another body is `409 idempotency_conflict`.
          schema: {type: string, minLength: 1, maxLength: 255}
      requestBody:
        required: true
        content:
          application/rtcm3:
            schema: {type: string, format: binary, description: 'RTCM 3 frames (any chunk of the stream).'}
          text/x-rinex:
            schema: {type: string, format: binary, description: 'A RINEX or Compact RINEX observation file, gzipped or not.'}
          application/json:
            schema: {$ref: '#/components/schemas/RawBatch'}
            examples:
              raw: {$ref: '#/components/examples/RawBatch'}
      responses:
        '200':
          description: The fixes, the epochs that gave none, what the RTCM decoder saw.
          headers:
            Idempotent-Replayed:
              description: '`true` when this is the original reply of a request applied before under the same key.'
              schema: {type: string}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/ObservationsReply'}
              examples:
                reply: {$ref: '#/components/examples/ObservationsReply'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '404': {$ref: '#/components/responses/SessionNotFound'}
        '408': {$ref: '#/components/responses/RequestTimeout'}
        '409': {$ref: '#/components/responses/Conflict'}
        '413': {$ref: '#/components/responses/TooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '422': {$ref: '#/components/responses/Unprocessable'}
        '503': {$ref: '#/components/responses/Unavailable'}
        '507': {$ref: '#/components/responses/QuotaExceeded'}

  /v1/sessions/{id}/navigation:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    post:
      tags: [measurements]
      operationId: postNavigation
      summary: Broadcast ephemerides for a GNSS session (RINEX navigation file or RTCM 3)
      description: |
        For sessions created with `"input": "gnss"` (others: `409 wrong_input`). `text/x-rinex`:
        a RINEX 2/3/4 navigation file (gzip recognised), with its Klobuchar coefficients;
        `application/rtcm3` (or `gnss/data`): the next bytes of the session's RTCM 3 navigation
        stream (1019, 1042, 1044, 1045, 1046; partial frames kept for the next request;
        observation messages there are ignored). New ephemerides may come at any time; an
        ephemeris of the same satellite, t_oe and issue of data as one held replaces it, and each
        epoch is reduced with the ephemeris of t_oe nearest its transmit time. Durable like the
        observations (logged as sent, replayed at a restart).
      security: [{session: []}]
      parameters:
        - name: Idempotency-Key
          in: header
          required: false
          description: >-
            As for `.../measurements`: the same key with the same body (and `Content-Type`) gets
            the original reply, `Idempotent-Replayed: true`, and is not applied again — an RTCM
            chunk retried after a lost reply is not fed to the decoder twice; the same key with
            another body is `409 idempotency_conflict`.
          schema: {type: string, minLength: 1, maxLength: 255}
      requestBody:
        required: true
        content:
          text/x-rinex:
            schema: {type: string, format: binary, description: 'A RINEX navigation file, gzipped or not.'}
          application/rtcm3:
            schema: {type: string, format: binary, description: 'RTCM 3 ephemeris frames.'}
      responses:
        '200':
          description: What was taken, and what the session now holds.
          headers:
            Idempotent-Replayed:
              description: '`true` when this is the original reply of a request applied before under the same key.'
              schema: {type: string}
          content:
            application/json:
              schema: {$ref: '#/components/schemas/NavigationReply'}
              examples:
                reply: {$ref: '#/components/examples/NavigationReply'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '404': {$ref: '#/components/responses/SessionNotFound'}
        '408': {$ref: '#/components/responses/RequestTimeout'}
        '409': {$ref: '#/components/responses/Conflict'}
        '413': {$ref: '#/components/responses/TooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '503': {$ref: '#/components/responses/Unavailable'}
        '507': {$ref: '#/components/responses/QuotaExceeded'}

  /v1/sessions/{id}/fixes:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    get:
      tags: [measurements]
      operationId: getFixes
      summary: Recent fixes from the session's bounded history
      description: |
        Fixes with `t > after`, oldest first, at most `limit`. The history holds the last
        `history_len` fixes; `oldest_t` tells whether fixes after `after` were already dropped.
        Page with `after` = the last `t` received while `more` is true.
      security: [{session: []}]
      parameters:
        - name: after
          in: query
          required: false
          description: 'Only fixes with `t` strictly greater (default: from the oldest held).'
          schema: {type: number}
        - name: limit
          in: query
          required: false
          description: At most this many (default and cap `max_fixes_per_page`, larger values are capped).
          schema: {type: integer, minimum: 1}
      responses:
        '200':
          description: A page of fixes.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/FixPage'}
              examples:
                page: {$ref: '#/components/examples/FixPage'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '404': {$ref: '#/components/responses/SessionNotFound'}

  /v1/sessions/{id}/stream:
    parameters:
      - $ref: '#/components/parameters/SessionId'
    get:
      tags: [measurements]
      operationId: streamFixes
      summary: WebSocket of the session's fixes (messages in api/websocket.md)
      description: |
        Upgrade to a WebSocket (subprotocol `riccati-pnt.v1` when offered). The server pushes a
        `fix` message for every new fix, whichever client posted the epochs; the client may send
        `Batch` messages and gets a `fixes` reply — to a GNSS session (`"input": "gnss"`), RTCM 3
        bytes as binary messages and `RawBatch` text messages instead, each answered by an
        `observations` message. A subscriber more than `stream_capacity` fixes
        behind gets a `lagged` message. Authentication: the `Authorization` header, a
        `Sec-WebSocket-Protocol` entry `bearer.<token>` next to `riccati-pnt.v1`, or `?token=`.
        Refusals happen before the upgrade, as plain HTTP errors.
      security: [{session: []}, {sessionQuery: []}]
      parameters:
        - name: token
          in: query
          required: false
          description: The session token, for clients that cannot set headers (it may end up in proxy logs; prefer the subprotocol).
          schema: {type: string}
        - name: Sec-WebSocket-Protocol
          in: header
          required: false
          description: '`riccati-pnt.v1, bearer.<token>`'
          schema: {type: string}
      responses:
        '101':
          description: Switching to the WebSocket protocol.
        '400': {$ref: '#/components/responses/BadRequest'}
        '404': {$ref: '#/components/responses/SessionNotFound'}

  /v1/uniqueness:
    post:
      tags: [stateless]
      operationId: checkUniqueness
      summary: The static uniqueness test of a position and satellite positions
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/CheckQuery'}
            examples:
              query: {$ref: '#/components/examples/CheckQuery'}
      responses:
        '200':
          description: The report.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Uniqueness'}
              examples:
                report: {$ref: '#/components/examples/Uniqueness'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '413': {$ref: '#/components/responses/TooLarge'}
        '415': {$ref: '#/components/responses/UnsupportedMediaType'}
        '422': {$ref: '#/components/responses/Unprocessable'}

  /healthz:
    get:
      tags: [operations]
      operationId: health
      summary: Liveness
      responses:
        '200':
          description: The server answers.
          content:
            application/json:
              schema: {$ref: '#/components/schemas/Health'}
              examples:
                ok: {$ref: '#/components/examples/Health'}

  /metrics:
    get:
      tags: [operations]
      operationId: metrics
      summary: Prometheus metrics (text format 0.0.4, or OpenMetrics 1.0.0 on request)
      description: |
        Open, or behind the admin token with `--metrics-admin-only` (else `401`).
        `riccati_pnt_sessions` (gauge), `riccati_pnt_connections_open` (gauge),
        `riccati_pnt_connections_refused_total`, `riccati_pnt_snapshots_written_total`,
        `riccati_pnt_snapshot_bytes_written_total`, `riccati_pnt_snapshot_failures_total`,
        `riccati_pnt_session_creations_total`,
        `riccati_pnt_session_deletions_total`, `riccati_pnt_session_expiries_total`,
        `riccati_pnt_batches_processed_total`,
        `riccati_pnt_epochs_processed_total`, `riccati_pnt_fixes_streamed_total`,
        `riccati_pnt_websockets_open` (gauge), `riccati_pnt_websockets_total`,
        `riccati_pnt_websocket_lagged_total`, `riccati_pnt_websocket_missed_fixes_total`,
        `riccati_pnt_websocket_send_timeouts_total`,
        `riccati_pnt_rejected_requests_total{reason="<error code>"}`, the histograms
        `riccati_pnt_epoch_processing_seconds` and `riccati_pnt_store_commit_seconds`, and for
        GNSS sessions
        `riccati_pnt_rtcm_bytes_total`, `riccati_pnt_rtcm_frames_total`,
        `riccati_pnt_rtcm_crc_errors_total`, `riccati_pnt_rtcm_bytes_skipped_total`,
        `riccati_pnt_rtcm_unknown_messages_total`, `riccati_pnt_rtcm_rejected_messages_total`,
        `riccati_pnt_rtcm_undated_messages_total`, `riccati_pnt_rtcm_stale_messages_total`,
        `riccati_pnt_gnss_epochs_reduced_total`,
        `riccati_pnt_gnss_epochs_dropped_total{reason="<drop reason>"}`,
        `riccati_pnt_ephemerides_accepted_total`, `riccati_pnt_ephemerides_rejected_total`. With `Accept: application/openmetrics-text` the
        reply is OpenMetrics 1.0.0 (counter families named without `_total`, `# UNIT`, `# EOF`).
      responses:
        '200':
          description: The metrics.
          content:
            text/plain:
              schema: {type: string}
            application/openmetrics-text:
              schema: {type: string}
        '401': {$ref: '#/components/responses/Unauthorized'}

components:
  securitySchemes:
    session:
      type: http
      scheme: bearer
      description: The `token` of `POST /v1/sessions`.
    sessionQuery:
      type: apiKey
      in: query
      name: token
      description: WebSocket route only.
    admin:
      type: http
      scheme: bearer
      description: The admin token (environment variable `RICCATI_PNT_ADMIN_TOKEN`).

  parameters:
    SessionId:
      name: id
      in: path
      required: true
      description: Session id (16 hex digits).
      schema: {type: string}

  responses:
    BadRequest:
      description: '`invalid_json`, `invalid_field`, `invalid_query`, `invalid_rinex`, `websocket_required`, `invalid_path` (a session id that is not UTF-8, at `details.path` `id`).'
      content:
        application/json:
          schema: {$ref: '#/components/schemas/ErrorBody'}
          examples:
            invalid_field: {$ref: '#/components/examples/ErrorInvalidField'}
            invalid_json: {$ref: '#/components/examples/ErrorInvalidJson'}
    Unauthorized:
      description: '`unauthorized`: listing sessions (and, with `--metrics-admin-only`, the metrics) needs the admin token; creating a session needs the creation token when one is set.'
      content:
        application/json:
          schema: {$ref: '#/components/schemas/ErrorBody'}
    SessionNotFound:
      description: '`session_not_found`: unknown session, missing token or wrong token — indistinguishable.'
      content:
        application/json:
          schema: {$ref: '#/components/schemas/ErrorBody'}
          examples:
            not_found: {$ref: '#/components/examples/ErrorSessionNotFound'}
    TooLarge:
      description: '`body_too_large`, `batch_too_large` (`details.limit`, `details.got`).'
      content:
        application/json:
          schema: {$ref: '#/components/schemas/ErrorBody'}
          examples:
            batch: {$ref: '#/components/examples/ErrorBatchTooLarge'}
    UnsupportedMediaType:
      description: '`unsupported_media_type`.'
      content:
        application/json:
          schema: {$ref: '#/components/schemas/ErrorBody'}
    Unprocessable:
      description: |
        `invalid_value`, `wrong_dimension`, `unknown_model`, `invalid_tuning`,
        `duplicate_satellite`, `non_monotonic_time`, `too_few_satellites`, `numerical_failure`.
      content:
        application/json:
          schema: {$ref: '#/components/schemas/ErrorBody'}
          examples:
            invalid_value: {$ref: '#/components/examples/ErrorInvalidValue'}
            non_monotonic_time: {$ref: '#/components/examples/ErrorNonMonotonic'}
    Unavailable:
      description: >-
        `too_many_sessions` (`details.limit`), `shutting_down` (the batch was not applied: retry it
        with the same `Idempotency-Key` once the server is back), `storage_unavailable` (the store
        could not commit: not applied), `too_many_connections` (every connection busy; written
        before any request is read). `Retry-After` says when to retry.
      content:
        application/json:
          schema: {$ref: '#/components/schemas/ErrorBody'}
    RateLimited:
      description: '`rate_limited`: too many sessions created from this address; `Retry-After` (and `details.retry_after_s`) says when one is available.'
      content:
        application/json:
          schema: {$ref: '#/components/schemas/ErrorBody'}
    RequestTimeout:
      description: '`request_timeout`: the body did not arrive within `--body-read-timeout-s` (the connection is closed).'
      content:
        application/json:
          schema: {$ref: '#/components/schemas/ErrorBody'}
    IdempotencyConflict:
      description: '`idempotency_conflict`: the key was used for another request (`details.reason` `different_batch`), or its request was applied but its fixes have left the history (`reply_expired`).'
      content:
        application/json:
          schema: {$ref: '#/components/schemas/ErrorBody'}
    Conflict:
      description: '`idempotency_conflict`: the key was used for another request (`details.reason` `different_batch`), or its request was applied but its fixes have left the history (`reply_expired`); `wrong_input`: raw observations or navigation data to a session of epochs, or epochs to a GNSS session (`details.path`: `input`).'
      content:
        application/json:
          schema: {$ref: '#/components/schemas/ErrorBody'}
          examples:
            wrong_input: {$ref: '#/components/examples/ErrorWrongInput'}
    QuotaExceeded:
      description: '`quota_exceeded`: the session''s log would exceed `--max-session-log-bytes` (`details.limit`, `details.got`); `POST .../reset` starts a new log.'
      content:
        application/json:
          schema: {$ref: '#/components/schemas/ErrorBody'}
    UriTooLong:
      description: '`uri_too_long` at `details.path` `uri`: the request line exceeds `--max-uri-bytes`.'
      content:
        application/json:
          schema: {$ref: '#/components/schemas/ErrorBody'}

  schemas:
    # ------------------------------------------------------------------ errors
    ErrorCode:
      description: Every error code, with its HTTP status.
      type: string
      x-status:
        invalid_json: 400
        invalid_field: 400
        invalid_query: 400
        invalid_rinex: 400
        websocket_required: 400
        unauthorized: 401
        origin_not_allowed: 403
        session_not_found: 404
        not_found: 404
        method_not_allowed: 405
        wrong_input: 409
        body_too_large: 413
        batch_too_large: 413
        unsupported_media_type: 415
        invalid_value: 422
        wrong_dimension: 422
        unknown_model: 422
        invalid_tuning: 422
        duplicate_satellite: 422
        non_monotonic_time: 422
        too_few_satellites: 422
        numerical_failure: 422
        internal: 500
        too_many_sessions: 503
        invalid_path: 400
        uri_too_long: 414
        request_timeout: 408
        rate_limited: 429
        idempotency_conflict: 409
        quota_exceeded: 507
        shutting_down: 503
        storage_unavailable: 503
        too_many_connections: 503
      enum: [invalid_json, invalid_field, invalid_query, invalid_rinex, websocket_required, unauthorized,
             origin_not_allowed, session_not_found, not_found, method_not_allowed, wrong_input, body_too_large, batch_too_large,
             unsupported_media_type, invalid_value, wrong_dimension, unknown_model, invalid_tuning,
             duplicate_satellite, non_monotonic_time, too_few_satellites, numerical_failure,
             internal, too_many_sessions, invalid_path, uri_too_long, request_timeout,
             rate_limited, idempotency_conflict, quota_exceeded, shutting_down,
             storage_unavailable, too_many_connections]
    ErrorBody:
      type: object
      required: [error]
      properties:
        error: {$ref: '#/components/schemas/ErrorDetail'}
    ErrorDetail:
      type: object
      required: [code, message, details]
      properties:
        code: {$ref: '#/components/schemas/ErrorCode'}
        message: {type: string}
        details:
          type: object
          description: '`path` (JSON path of the problem; `id` for the session id, `uri` for the request line), `line` (NDJSON line, RINEX line), `column`, `line_in_object`, `limit`, `got`, `parameter`, `reason`, `retry_after_s`, `limit_s`.'
          additionalProperties: true

    # ------------------------------------------------------------------ epochs
    Vector:
      description: A position or velocity; its length is the session's dimension (2 or 3).
      type: array
      items: {type: number}
    Satellite:
      type: object
      additionalProperties: false
      required: [id, position]
      properties:
        id: {type: string, maxLength: 64, description: 'Stable id, unique within an epoch (e.g. `G05`); at most 64 bytes.'}
        position: {$ref: '#/components/schemas/Vector', description: 'Each coordinate within ±4e9 m.'}
        velocity: {$ref: '#/components/schemas/Vector', description: 'At most 1e5 m/s.'}
        range: {type: number, minimum: 0, maximum: 4.0e9, description: 'Range (m), ≥ 0: biased for `clock_bias` (a negative pseudorange is refused: offset every range by a constant, the clock bias absorbs it), geometric for the `range` models; required by them.'}
        direction: {$ref: '#/components/schemas/Vector', description: 'Unit vector from the source to the body; required by the direction models.'}
        sigma: {type: number, exclusiveMinimum: 0, description: '1-σ of `range` (m); absent: the session''s `range_sigma_m`. Both stages weigh the range with it; residuals are standardised with it.'}
        range_rate: {type: number, description: 'Pseudorange rate (m/s) as receivers report it (Doppler), `d/dt` of `range`, the receiver clock drift included. Used with the source''s `velocity`.'}
        range_rate_sigma: {type: number, exclusiveMinimum: 0, description: '1-σ of `range_rate` (m/s); absent: 0.1 m/s.'}
        system: {type: string, enum: [G, R, E, C, J, I, S], description: 'Satellite system: which receiver clock the range is biased by (`clock_groups`). Absent: the letter of a GNSS id (`G05`).'}
    Truth:
      description: Simulation truth; ignored by the observer.
      type: object
      additionalProperties: false
      required: [position, velocity, clock_bias, clock_drift]
      properties:
        position: {$ref: '#/components/schemas/Vector'}
        velocity: {$ref: '#/components/schemas/Vector'}
        clock_bias: {type: number}
        clock_drift: {type: number}
        velocity_bias: {$ref: '#/components/schemas/Vector', description: 'True velocity bias (paper scenarios).'}
    Epoch:
      type: object
      additionalProperties: false
      required: [t, satellites]
      properties:
        t: {type: number, minimum: -1.0e10, maximum: 1.0e10, description: 'Time (s), within ±1e10 s; strictly increasing within a session.'}
        velocity: {$ref: '#/components/schemas/Vector', description: 'Mean body velocity over the interval ending here (m/s), at most 1e5 m/s; absent = static.'}
        satellites:
          type: array
          minItems: 1
          items: {$ref: '#/components/schemas/Satellite'}
        truth: {$ref: '#/components/schemas/Truth'}
    Batch:
      type: object
      additionalProperties: false
      required: [epochs]
      properties:
        epochs:
          type: array
          items: {$ref: '#/components/schemas/Epoch'}
        idempotency_key: {type: string, minLength: 1, maxLength: 255, description: 'As the `Idempotency-Key` header (the WebSocket''s way to give one).'}

    # ------------------------------------------------------------------ sessions
    MatrixValue:
      description: A scalar times identity, the diagonal, or the rows.
      anyOf:
        - type: number
        - type: array
          items: {type: number}
        - type: array
          items:
            type: array
            items: {type: number}
    PaperTuning:
      type: object
      additionalProperties: false
      required: [p0, q, v]
      properties:
        k: {type: number, minimum: 0.5, maximum: 1000, default: 1}
        p0: {$ref: '#/components/schemas/MatrixValue', description: 'Symmetric positive definite; every entry within ±1e12.'}
        q: {$ref: '#/components/schemas/MatrixValue', description: 'Symmetric positive definite; every entry within ±1e12.'}
        v: {$ref: '#/components/schemas/MatrixValue', description: 'Symmetric positive semi-definite; every entry within ±1e12.'}
        alpha:
          type: [array, 'null']
          items: {type: number, minimum: 0, maximum: 1}
    PhysicalTuning:
      description: 'Every number within its range, else `422 invalid_tuning` at its path. `paper` and these fields never mix.'
      type: object
      additionalProperties: false
      properties:
        range_sigma_m: {type: number, minimum: 1.0e-6, maximum: 1.0e6}
        position_random_walk_m2_per_s: {type: number, minimum: 0, maximum: 1.0e10}
        clock_random_walk_m2_per_s: {type: number, minimum: 0, maximum: 1.0e14}
        initial_position_sigma_m: {type: number, minimum: 1.0e-6, maximum: 1.0e8}
        initial_clock_sigma_m: {type: number, minimum: 1.0e-6, maximum: 1.0e9}
        form: {type: string, enum: [hold, continuous_discrete]}
        bias_compensation: {type: boolean, default: false, description: 'Errors-in-variables bias compensation of the first stage.'}
    Tuning:
      anyOf:
        - type: object
          additionalProperties: false
          required: [paper]
          properties:
            paper: {$ref: '#/components/schemas/PaperTuning'}
        - $ref: '#/components/schemas/PhysicalTuning'
    Initial:
      type: object
      additionalProperties: false
      properties:
        position: {$ref: '#/components/schemas/Vector', description: 'Each coordinate within ±4e9 m.'}
        clock_bias: {type: number, minimum: -4.0e9, maximum: 4.0e9}
        velocity_bias: {$ref: '#/components/schemas/Vector', description: 'Initial velocity-bias estimate (m/s) for the *_velocity_bias models, each component within ±1e5; default 0.'}
    DiagnosticsConfig:
      type: object
      additionalProperties: false
      properties:
        uniqueness_every: {type: integer, minimum: 0, description: 'Every this many epochs (default 1; 0 = never).'}
        uniqueness_tolerance: {type: number}
        excitation_window_s: {type: number, minimum: 1.0e-6, maximum: 864000, description: 'Window of the persistent-excitation diagnostics (s; default 10).'}
    Refinement:
      description: The second stage (default on with physical tuning, off with the paper's).
      type: object
      additionalProperties: false
      properties:
        enabled: {type: boolean}
        clock_random_walk_m2_per_s: {type: number, minimum: 0, maximum: 1.0e14}
        drift_random_walk_m2_per_s3: {type: number, minimum: 0, maximum: 1.0e10}
        initial_drift_sigma_m_per_s: {type: number, minimum: 1.0e-6, maximum: 1.0e6}
        gate_sigmas: {type: number, minimum: 1, maximum: 1000}
        disagreement_floor_m: {type: number, minimum: 1.0e-6, maximum: 1.0e8}
    Output:
      description: >-
        What fixes carry besides the estimate. Both settings need an Earth-fixed frame (model
        clock_bias, dimension 3, frame ecef or auto; a session asking for them otherwise is a 422
        naming the field); under frame auto, an epoch whose sources make the frame local (within
        10 000 km of the origin) is refused with a 422 at epochs[i].satellites.
      type: object
      additionalProperties: false
      properties:
        reference_position: {$ref: '#/components/schemas/Vector', description: 'A reference point, ECEF metres (3 components, 6000 to 50 000 km from the centre): every fix then carries enu_error.'}
        nmea: {type: boolean, default: false, description: 'Attach NMEA 0183 GGA, RMC and GSA sentences to every fix (Fix.nmea).'}
    SessionConfig:
      type: object
      additionalProperties: false
      required: [model, dimension]
      properties:
        model: {type: string, enum: [clock_bias, direction, direction_velocity_bias, range, range_velocity_bias]}
        dimension: {type: integer, enum: [2, 3]}
        frame: {type: string, enum: [auto, ecef, local], default: auto}
        initial: {$ref: '#/components/schemas/Initial'}
        tuning: {$ref: '#/components/schemas/Tuning'}
        diagnostics: {$ref: '#/components/schemas/DiagnosticsConfig'}
        refinement: {$ref: '#/components/schemas/Refinement'}
        output: {$ref: '#/components/schemas/Output'}
        dynamics:
          type: string
          enum: [auto, static, pedestrian, vehicle, airborne]
          default: auto
          description: >-
            How the receiver may move (clock_bias): the second stage's motion model. `static`:
            it does not; `pedestrian` / `vehicle` / `airborne`: constant velocity with white
            acceleration of 0.5 / 4 / 25 m²/s³ per axis; `auto`: static and vehicle at once (an
            interacting multiple model), so a static receiver is averaged as one and a moving
            one followed.
        clock_groups:
          type: string
          enum: [auto, single, by_system]
          default: auto
          description: >-
            Which receiver clocks the ranges are biased by (clock_bias). `by_system`: one clock
            per satellite system (GPS with QZSS and SBAS; GLONASS; Galileo; BeiDou; NavIC), from
            `system` or the id's letter; fixes then report `inter_system_biases`. `single`: one
            clock. `auto`: by system for GNSS ids, one clock otherwise. The paper's tuning has one
            clock.
        input:
          type: string
          enum: [epochs, gnss]
          default: epochs
          description: '`epochs`: epochs with satellite positions and corrected ranges (`.../measurements`). `gnss`: a receiver''s raw observations and broadcast ephemerides (`.../observations`, `.../navigation`), reduced by the service; needs `model` `clock_bias`, `dimension` 3, `frame` `ecef` or `auto`.'
        gnss: {$ref: '#/components/schemas/GnssInputConfig'}
    GnssInputConfig:
      description: How a GNSS session's raw observations are decoded and reduced (`input` `gnss` only).
      type: object
      additionalProperties: false
      properties:
        systems:
          type: array
          items: {type: string, enum: [G, E, C]}
          description: 'Systems used (GPS, Galileo, BeiDou; default `["G"]`). One clock bias serves them all: mixing systems adds their inter-system biases.'
        elevation_mask_deg: {type: number, default: 10}
        reference_time:
          $ref: '#/components/schemas/WeekTow'
          description: 'A time within half a week of the data: dates RTCM 3 times of week and 10-bit GPS/QZSS ephemeris weeks. Default: the navigation data held, else the server''s clock. A recording needs it (or its navigation data first).'
        beidou_msm_time:
          type: string
          enum: [bdt, gps]
          default: bdt
          description: 'Time scale of BeiDou MSM epoch times: BDT as RTCM 10403.3 defines it, or GPS time as some early firmware wrote it.'
    WeekTow:
      type: object
      additionalProperties: false
      required: [week, tow_s]
      properties:
        week: {type: integer, description: 'GPS week, continuous (no 1024-week roll-over).'}
        tow_s: {type: number, description: 'Seconds of the week, 0 to 604800.'}
    SessionCreated:
      type: object
      required: [id, token, config]
      properties:
        id: {type: string}
        token: {type: string, description: '64 hex digits (256 random bits); shown once.'}
        config:
          $ref: '#/components/schemas/SessionConfig'
          description: The session object with every default it applies written in (tuning, second stage, initial estimate, diagnostics); sending it back builds the same session.
    Counters:
      type: object
      required: [epochs, batches, rejected_batches]
      properties:
        epochs: {type: integer}
        batches: {type: integer}
        rejected_batches: {type: integer}
    SessionInfo:
      type: object
      required: [id, config, counters, last_t, last_fix, history_len, history_oldest_t, subscribers, created_unix_s, last_active_unix_s, expires_unix_s, log_bytes]
      properties:
        id: {type: string}
        config: {$ref: '#/components/schemas/SessionConfig'}
        counters: {$ref: '#/components/schemas/Counters'}
        last_t: {type: [number, 'null']}
        last_fix:
          anyOf:
            - $ref: '#/components/schemas/Fix'
            - type: 'null'
        history_len: {type: integer}
        history_oldest_t: {type: [number, 'null']}
        subscribers: {type: integer}
        created_unix_s: {type: number}
        last_active_unix_s: {type: number, description: 'Last change, reset, or subscriber seen (Unix s).'}
        expires_unix_s: {type: [number, 'null'], description: 'When the session is deleted if it stays idle (no change, no subscriber) until then; `null`: never (`--session-idle-expiry-s 0`).'}
        log_bytes: {type: integer, description: 'Bytes of input in the session''s log since its last reset (epochs as JSON, GNSS inputs as sent; `--max-session-log-bytes`).'}
        gnss: {$ref: '#/components/schemas/GnssInputInfo'}
    GnssInputInfo:
      description: A GNSS session's navigation data and RTCM stream (`input` `gnss` only).
      type: object
      required: [epochs_reduced, epochs_dropped, ephemerides, satellites, klobuchar, reference_time, rtcm]
      properties:
        epochs_reduced: {type: integer}
        epochs_dropped: {type: integer}
        ephemerides: {type: integer, description: 'Ephemerides held.'}
        satellites: {type: integer, description: 'Satellites with at least one.'}
        klobuchar: {type: boolean, description: 'Whether Klobuchar coefficients are held (RINEX navigation headers; RTCM 3 has none: no ionospheric delay removed).'}
        reference_time:
          anyOf:
            - $ref: '#/components/schemas/WeekTow'
            - type: 'null'
        rtcm: {$ref: '#/components/schemas/RtcmCounts'}
    SessionSummary:
      type: object
      required: [id, model, dimension, epochs, last_t, subscribers]
      properties:
        id: {type: string}
        model: {type: string, enum: [clock_bias, direction, direction_velocity_bias, range, range_velocity_bias]}
        dimension: {type: integer}
        epochs: {type: integer}
        last_t: {type: [number, 'null']}
        subscribers: {type: integer}
    SessionList:
      type: object
      required: [sessions]
      properties:
        sessions:
          type: array
          items: {$ref: '#/components/schemas/SessionSummary'}

    # ------------------------------------------------------------------ GNSS receivers
    RawObservation:
      description: One satellite's first-frequency code observation (GPS L1 C/A, Galileo E1, BeiDou B1I) as the receiver measured it.
      type: object
      additionalProperties: false
      required: [pseudorange_m]
      properties:
        pseudorange_m: {type: number, description: 'Code pseudorange (m), receiver clock included.'}
        doppler_hz: {type: number, description: 'Doppler of the same signal (Hz, positive for an approaching satellite).'}
        cn0_dbhz: {type: number, description: 'C/N0 of the same signal (dB-Hz).'}
    RawEpoch:
      description: 'One epoch of raw observations; its receive time (receiver clock, GPS time) as `time` or `gps_time_s`, exactly one.'
      type: object
      additionalProperties: false
      required: [observations]
      properties:
        time: {$ref: '#/components/schemas/WeekTow'}
        gps_time_s: {type: number, description: 'GPS seconds since 1980-01-06 (the `t` of the fixes).'}
        observations:
          type: object
          description: 'Per satellite id (`G05`, `E11`, `C19`); ids of other systems are accepted and ignored.'
          additionalProperties: {$ref: '#/components/schemas/RawObservation'}
    RawBatch:
      type: object
      additionalProperties: false
      required: [epochs]
      properties:
        epochs: {type: array, items: {$ref: '#/components/schemas/RawEpoch'}}
    DroppedEpoch:
      description: An epoch that gave no fix, and why.
      type: object
      required: [t, reason, message]
      properties:
        t: {type: number}
        reason:
          type: string
          enum: [no_ephemeris, no_position, no_satellites, refused]
          description: '`no_ephemeris`: no satellite observed has an ephemeris within 4 h yet; `no_position`: no snapshot solution and no approximate position for the corrections; `no_satellites`: none of the selected systems observed, or all below the mask; `refused`: the estimator refused the epoch (RTCM streams; `code`).'
        message: {type: string}
        code: {$ref: '#/components/schemas/ErrorCode'}
        line: {type: integer, description: 'RINEX: the line of the epoch record.'}
        path: {type: string, description: 'JSON: `epochs[i]`.'}
    RtcmCounts:
      description: What RTCM 3 bytes brought (a reply's body, or the whole stream in `GnssInputInfo`).
      type: object
      required: [bytes, frames, crc_errors, bytes_skipped, unknown_messages, rejected_messages, undated_messages, stale_messages, epochs, ephemerides, repeated_ephemerides, pending_bytes]
      properties:
        bytes: {type: integer}
        frames: {type: integer, description: 'Frames with a good CRC-24Q.'}
        crc_errors: {type: integer, description: 'Frames that failed the CRC (skipped).'}
        bytes_skipped: {type: integer, description: 'Bytes outside intact frames.'}
        unknown_messages: {type: integer, description: 'Intact frames of message types not decoded.'}
        rejected_messages: {type: integer, description: 'Intact frames that could not be decoded or used.'}
        undated_messages: {type: integer, description: 'Observation messages with no week reference to date them.'}
        stale_messages: {type: integer, description: 'Observation messages after their epoch was complete.'}
        epochs: {type: integer}
        ephemerides: {type: integer, description: 'New ephemerides.'}
        repeated_ephemerides: {type: integer}
        pending_bytes: {type: integer, description: 'Bytes of an unfinished frame kept for the next request.'}
    ObservationsReply:
      type: object
      required: [fixes, dropped, warnings]
      properties:
        fixes: {type: array, items: {$ref: '#/components/schemas/Fix'}}
        dropped: {type: array, items: {$ref: '#/components/schemas/DroppedEpoch'}}
        rtcm: {$ref: '#/components/schemas/RtcmCounts'}
        warnings: {type: array, items: {type: string}}
    NavigationReply:
      type: object
      required: [accepted, replaced, repeated, rejected, ephemerides, satellites, klobuchar, warnings]
      properties:
        accepted: {type: integer, description: 'New ephemerides taken.'}
        replaced: {type: integer, description: 'Ephemerides that replaced a different broadcast of the same satellite, t_oe and issue of data.'}
        repeated: {type: integer}
        rejected: {type: integer, description: 'RTCM ephemeris messages that could not be used.'}
        ephemerides: {type: integer, description: 'Ephemerides the session holds.'}
        satellites: {type: integer}
        klobuchar: {type: boolean}
        rtcm: {$ref: '#/components/schemas/RtcmCounts'}
        warnings: {type: array, items: {type: string}}

    # ------------------------------------------------------------------ fixes
    Residual:
      type: object
      required: [id, innovation, residual]
      properties:
        id: {type: string}
        innovation: {type: number, description: 'Range minus prediction before the epoch (m).'}
        residual: {type: number, description: 'Range minus prediction after (m).'}
        standardised: {type: number, description: '`residual` over the range''s σ (its `sigma`, or the session''s).'}
        range_rate_residual: {type: number, description: 'Post-fit range-rate residual (m/s), for a satellite with a `range_rate`.'}
        azimuth_deg: {type: number, description: 'Azimuth of the satellite seen from the fix (deg clockwise from north, [0, 360), to 0.001°); Earth-fixed frame only.'}
        elevation_deg: {type: number, description: 'Elevation of the satellite above the fix''s horizon (deg, WGS-84 normal, to 0.001°); Earth-fixed frame only.'}
    Sigma:
      type: object
      required: [position, clock_bias]
      properties:
        position: {$ref: '#/components/schemas/Vector'}
        clock_bias: {type: number}
        clock_drift: {type: number}
        velocity: {$ref: '#/components/schemas/Vector', description: '1-σ of the velocity per axis (m/s), second stage.'}
    InterSystemBias:
      type: object
      required: [bias, sigma]
      properties:
        bias: {type: number, description: 'This system''s clock minus the reference system''s (m).'}
        sigma: {type: number, description: '1-σ (m).'}
    Geodetic:
      type: object
      required: [latitude_deg, longitude_deg, height_m]
      properties:
        latitude_deg: {type: number}
        longitude_deg: {type: number}
        height_m: {type: number, description: 'Height above the WGS-84 ellipsoid (m).'}
        geoid_undulation_m: {type: number, description: 'EGM96 geoid undulation N at the fix (m of the geoid above the ellipsoid).'}
        height_msl_m: {type: number, description: 'Height above mean sea level (EGM96), height_m − geoid_undulation_m (m).'}
    EnuError:
      description: Offset of the fix from output.reference_position, in the east-north-up frame at the reference point (WGS-84 normal), metres.
      type: object
      required: [east, north, up, horizontal, distance]
      properties:
        east: {type: number}
        north: {type: number}
        up: {type: number}
        horizontal: {type: number, description: 'sqrt(east² + north²).'}
        distance: {type: number, description: 'Straight-line distance to the reference point.'}
    Dop:
      type: object
      required: [gdop, pdop, tdop]
      properties:
        gdop: {type: number}
        pdop: {type: number}
        tdop: {type: number}
        hdop: {type: number}
        vdop: {type: number}
    Uniqueness:
      type: object
      required: [verdict, margin, rank, singular_values, minimiser, observability_sigma_min, criteria_agree, tolerance, satellites]
      properties:
        verdict: {type: string, enum: [insufficient, coplanar, ambiguous, unique]}
        margin: {type: number, description: '‖G w* − Δd‖ (m).'}
        rank: {type: integer}
        singular_values: {type: array, items: {type: number}}
        minimiser: {type: array, items: {type: number}}
        observability_sigma_min: {type: number}
        criteria_agree: {type: boolean}
        tolerance: {type: number}
        satellites: {type: integer}
        clock_groups: {type: integer, description: 'Receiver clocks (systems) the test used: those seen by two satellites or more.'}
        unused_satellites: {type: integer, description: 'Satellites alone in their system: their range fixes only their clock, not the position (absent when none).'}
        computed_t: {type: number, description: 'In a fix: the t of the epoch whose geometry the test ran on. The test is redone when a satellite offset from the position has moved by more than 0.5% of its length, when the satellites or their clocks change, or when the clock bias has moved by 0.5% of the farthest range; otherwise a fix repeats the last report (about once in 35 epochs at 1 Hz for GNSS). Absent from POST /v1/uniqueness.'}
    RefinementDiagnostics:
      type: object
      required: [engaged, applied, resets, clock_reacquisitions, exclusions, riccati_position, riccati_clock_bias]
      properties:
        engaged: {type: boolean}
        nis: {type: number}
        nis_gate: {type: number}
        applied: {type: boolean}
        disagreement_m: {type: number}
        resets: {type: integer}
        clock_reacquisitions: {type: integer}
        exclusions: {type: integer, description: 'Satellite-epochs excluded as faulty so far.'}
        riccati_position: {$ref: '#/components/schemas/Vector'}
        riccati_clock_bias: {type: number}
        riccati_clock_steps: {type: integer, description: 'Receiver clock steps the first stage took out so far.'}
        static_probability: {type: number, description: 'Probability of the static motion mode (dynamics auto).'}
    Diagnostics:
      type: object
      required: [p_eigen_min, p_eigen_max, p_condition, rate_bound, innovation_rms, scale]
      properties:
        p_eigen_min: {type: number}
        p_eigen_max: {type: number}
        p_condition: {type: number, description: 'p_eigen_max / p_eigen_min; the largest double (1.7976931348623157e308) when P is numerically singular (p_eigen_min ≤ 0: a direction the data do not observe).'}
        rate_bound: {type: number}
        innovation_rms: {type: number}
        scale: {type: number}
        dop: {$ref: '#/components/schemas/Dop'}
        uniqueness: {$ref: '#/components/schemas/Uniqueness'}
        refinement: {$ref: '#/components/schemas/RefinementDiagnostics'}
        excitation: {$ref: '#/components/schemas/Excitation'}
    Excitation:
      description: The paper's persistent-excitation condition of the model and the windowed Riccati observability Grammian (paper §III–§IV lemmas).
      type: object
      required: [condition, window_s, window_complete, pe_lambda_min, pe_lambda_max, grammian_lambda_min, grammian_lambda_max, uniformly_observable]
      properties:
        condition: {type: string, enum: [directions, velocity, acceleration, c1_c2]}
        window_s: {type: number}
        window_complete: {type: boolean}
        pe_lambda_min: {type: number}
        pe_lambda_max: {type: number}
        range_rate_max: {type: number, description: 'C2: largest |dȳ/dt| over the window (m/s; clock bias only).'}
        grammian_lambda_min: {type: number}
        grammian_lambda_max: {type: number}
        uniformly_observable: {type: boolean, description: 'False: the run is not uniformly observable over the window.'}
    Fix:
      type: object
      required: [t, position, clock_bias, stage, quality, applied, satellites_used, residuals, sigma, diagnostics]
      properties:
        t: {type: number}
        position: {$ref: '#/components/schemas/Vector'}
        clock_bias: {type: number, description: 'Clock bias of the reference system (GPS when seen) (m).'}
        clock_drift: {type: number}
        velocity: {$ref: '#/components/schemas/Vector', description: 'Velocity (m/s): the second stage''s estimate, or the first stage''s measured/Doppler velocity.'}
        inter_system_biases:
          type: object
          description: Each other system's clock against the reference system's, by system letter (absent with one clock).
          additionalProperties: {$ref: '#/components/schemas/InterSystemBias'}
        quality:
          type: string
          enum: [refined, coasting, predicted, riccati]
          description: >-
            `refined`: the second stage applied the epoch; `coasting`: it applied it with fewer
            pseudoranges than a snapshot needs (the position leans on the motion model, σ says
            how much); `predicted`: the epoch was not applied (refused by the χ² gate) and the fix
            is the prediction, its σ grown; `riccati`: the Riccati observer's fix. NMEA marks
            coasting and predicted fixes as estimates.
        applied: {type: boolean, description: 'Whether the epoch''s measurements were applied (false: a prediction).'}
        velocity_bias: {$ref: '#/components/schemas/Vector', description: 'Velocity-bias estimate (m/s), *_velocity_bias models.'}
        stage: {type: string, enum: [riccati, refined]}
        covariance:
          type: array
          items: {type: array, items: {type: number}}
        satellites_used: {type: array, items: {type: string}}
        satellites_excluded: {type: array, items: {type: string}, description: 'Satellites excluded as faulty at this epoch (absent when none).'}
        residuals: {type: array, items: {$ref: '#/components/schemas/Residual'}}
        sigma: {$ref: '#/components/schemas/Sigma'}
        geodetic: {$ref: '#/components/schemas/Geodetic'}
        enu_error: {$ref: '#/components/schemas/EnuError'}
        nmea:
          description: >-
            NMEA 0183 4.10 sentences of this fix (output.nmea): GGA, RMC, then GSA, one per system
            and per 12 satellites (with the system id; NMEA satellite numbers), each `$…*hh`
            without its CR LF. Talker GP/GL/GA/GB when every satellite used is of one system, GN
            otherwise; HDOP/PDOP/VDOP are the fix's own; GGA's altitude is above mean sea level
            with the EGM96 geoid separation (geodetic.height_msl_m, geoid_undulation_m); a fix on
            fewer than 4 satellites, coasting or predicted, is flagged as an estimate (GGA quality
            6, RMC status V mode E, GSA mode 1); time is UTC, a leap second as second 60; RMC's
            speed and course come from the fix's velocity, else from the previous fix (empty on
            the first).
          type: array
          items: {type: string, pattern: '^\$[A-Z]{5},[^*]*\*[0-9A-F]{2}$'}
        diagnostics: {$ref: '#/components/schemas/Diagnostics'}
    FixesReply:
      type: object
      required: [fixes]
      properties:
        fixes: {type: array, items: {$ref: '#/components/schemas/Fix'}}
    FixPage:
      type: object
      required: [fixes, more, oldest_t]
      properties:
        fixes: {type: array, items: {$ref: '#/components/schemas/Fix'}}
        more: {type: boolean, description: 'More fixes after the last one are held.'}
        oldest_t: {type: [number, 'null'], description: 'Time of the oldest fix held.'}

    # ------------------------------------------------------------------ stateless
    CheckSatellite:
      type: object
      additionalProperties: false
      required: [position]
      properties:
        position: {$ref: '#/components/schemas/Vector', description: 'Each coordinate within ±4e9 m.'}
        id: {type: string, maxLength: 64}
    CheckQuery:
      type: object
      additionalProperties: false
      required: [position, satellites]
      properties:
        position: {$ref: '#/components/schemas/Vector', description: 'Each coordinate within ±4e9 m.'}
        satellites: {type: array, items: {$ref: '#/components/schemas/CheckSatellite'}}
        tolerance: {type: number}
        clock_bias: {type: number, minimum: -4.0e9, maximum: 4.0e9}
    Health:
      type: object
      required: [status, sessions]
      properties:
        status: {type: string, const: ok}
        sessions: {type: integer}

    # ------------------------------------------------------------------ WebSocket (api/websocket.md)
    ServerMessage:
      description: What the server sends on `/v1/sessions/{id}/stream`, tagged by `type`.
      oneOf:
        - type: object
          required: [type, session, last_t]
          properties:
            type: {const: subscribed}
            session: {type: string}
            last_t: {type: [number, 'null']}
        - type: object
          required: [type, fix]
          properties:
            type: {const: fix}
            fix: {$ref: '#/components/schemas/Fix'}
        - type: object
          required: [type, fixes]
          properties:
            type: {const: fixes}
            fixes: {type: array, items: {$ref: '#/components/schemas/Fix'}}
        - type: object
          required: [type, fixes, dropped, warnings]
          properties:
            type: {const: observations}
            fixes: {type: array, items: {$ref: '#/components/schemas/Fix'}}
            dropped: {type: array, items: {$ref: '#/components/schemas/DroppedEpoch'}}
            rtcm: {$ref: '#/components/schemas/RtcmCounts'}
            warnings: {type: array, items: {type: string}}
        - type: object
          required: [type, missed, resync_from_t]
          properties:
            type: {const: lagged}
            missed: {type: integer}
            resync_from_t: {type: [number, 'null']}
        - type: object
          required: [type, error]
          properties:
            type: {const: error}
            error: {$ref: '#/components/schemas/ErrorDetail'}
    ClientMessage:
      description: 'What a client may send on the stream: a `Batch` text frame; to a GNSS session a `RawBatch` text frame, or RTCM 3 bytes as a binary frame.'
      anyOf:
        - $ref: '#/components/schemas/Batch'
        - $ref: '#/components/schemas/RawBatch'

  examples:
    SessionGnss:
      summary: GNSS receiver known to be static, Earth-fixed frame
      x-type: SessionConfig
      value: {"model": "clock_bias", "dimension": 3, "frame": "ecef", "tuning": {"range_sigma_m": 1.0, "position_random_walk_m2_per_s": 0.0}, "diagnostics": {"uniqueness_every": 10}}
    SessionGnssInput:
      summary: A GNSS receiver's raw observations (RTCM 3, RINEX or JSON); the RTKLIB GMSD7 recording's settings
      x-type: SessionConfig
      value: {"model": "clock_bias", "dimension": 3, "input": "gnss", "gnss": {"systems": ["G"], "elevation_mask_deg": 10.0, "reference_time": {"week": 1710, "tow_s": 0.0}, "beidou_msm_time": "gps"}}
    SessionRoom2d:
      summary: Six anchors on the walls of a room, 2-D
      x-type: SessionConfig
      value: {"model": "clock_bias", "dimension": 2, "frame": "local", "initial": {"position": [5.0, 4.0]}, "tuning": {"range_sigma_m": 0.05, "initial_position_sigma_m": 100.0, "initial_clock_sigma_m": 10.0}, "refinement": {"enabled": true}}
    SessionGnssOutputs:
      summary: A GNSS receiver with the error to a surveyed point and NMEA on every fix
      x-type: SessionConfig
      value: {"model": "clock_bias", "dimension": 3, "output": {"reference_position": [1202434.1303, 252632.2212, 6237772.4351], "nmea": true}}
    SessionPaper:
      summary: The paper's raw tuning
      x-type: SessionConfig
      value: {"model": "clock_bias", "dimension": 3, "frame": "local", "tuning": {"paper": {"k": 1.0, "p0": 1.0, "q": 1.0, "v": 0.01}}}
    SessionCreated:
      x-type: SessionCreated
      value: {"id": "8a2e87b3e9d8e6f6", "token": "3cc058999ac6cb1225474bbcea5c7a6bc40ff6587494a58b133f952ea1f274f7", "config": {"model": "clock_bias", "dimension": 2, "frame": "local", "initial": {"position": [0.0, 0.0], "clock_bias": 0.0}, "tuning": {"range_sigma_m": 0.05, "position_random_walk_m2_per_s": 0.01, "clock_random_walk_m2_per_s": 1000000.0, "initial_position_sigma_m": 10000000.0, "initial_clock_sigma_m": 1000000.0, "form": "continuous_discrete", "bias_compensation": false}, "diagnostics": {"uniqueness_every": 1, "uniqueness_tolerance": 1e-09}, "refinement": {"enabled": true, "clock_random_walk_m2_per_s": 10.0, "drift_random_walk_m2_per_s3": 1.0, "initial_drift_sigma_m_per_s": 1000.0, "gate_sigmas": 6.0, "disagreement_floor_m": 100.0}}}
    SessionList:
      x-type: SessionList
      value: {"sessions": [{"id": "8a2e87b3e9d8e6f6", "model": "clock_bias", "dimension": 2, "epochs": 2, "last_t": 0.1, "subscribers": 1}]}
    SessionInfo:
      x-type: SessionInfo
      value: {"id": "8a2e87b3e9d8e6f6", "config": {"model": "clock_bias", "dimension": 2, "frame": "local", "initial": {}, "diagnostics": {}}, "counters": {"epochs": 0, "batches": 0, "rejected_batches": 0}, "last_t": null, "last_fix": null, "history_len": 0, "history_oldest_t": null, "subscribers": 0, "created_unix_s": 1765620000.5, "last_active_unix_s": 1765620000.5, "expires_unix_s": 1765706400.5, "log_bytes": 0}
    Batch:
      summary: One epoch of a 2-D room (a `truth` object may follow the satellites)
      x-type: Batch
      value: {"epochs": [{"t": 0.0, "satellites": [{"id": "A1", "position": [0.0, 1.5], "range": 7.8786}, {"id": "A2", "position": [0.0, 6.2], "range": 6.9765}, {"id": "A3", "position": [4.7, 8.0], "range": 6.5354}, {"id": "A4", "position": [10.0, 6.6], "range": 9.6394}, {"id": "A5", "position": [10.0, 2.1], "range": 9.8254}, {"id": "A6", "position": [3.9, 0.0], "velocity": [0.0, 0.0], "range": 7.5755}]}]}
    RawBatch:
      summary: The last two epochs of GMSD7 (2012-10-14 00:03:59 and 00:04:00 GPS), by week and time of week and by GPS seconds (C01 is ignored by a GPS-only session)
      x-type: RawBatch
      value: {"epochs": [{"time": {"week": 1710, "tow_s": 239.0}, "observations": {"G03": {"pseudorange_m": 20087600.773, "doppler_hz": -832.176, "cn0_dbhz": 52.688}, "G06": {"pseudorange_m": 20984499.609, "doppler_hz": -1951.504, "cn0_dbhz": 49.313}, "G07": {"pseudorange_m": 23048743.57, "doppler_hz": 3205.898, "cn0_dbhz": 42.813}, "G30": {"pseudorange_m": 22631083.336, "doppler_hz": -2033.336, "cn0_dbhz": 45.0}, "C01": {"pseudorange_m": 36660087.234}}}, {"gps_time_s": 1034208240.0, "observations": {"G03": {"pseudorange_m": 20087759.133}, "G06": {"pseudorange_m": 20984871.234}, "G07": {"pseudorange_m": 23048132.859}, "G30": {"pseudorange_m": 22631469.602}}}]}
    ObservationsReply:
      summary: 'A reply with a fix and a dropped epoch, put together for the shape: the last fix of the GMSD7 recording, and its first epoch as a session without navigation data drops it'
      x-type: ObservationsReply
      value: {"fixes": [{"t": 1034208240.0, "position": [-3607664.3497, 4147859.5413, 3223733.4913], "clock_bias": 14.9862, "clock_drift": -0.0644, "stage": "refined", "quality": "refined", "applied": true, "satellites_used": ["G03", "G06", "G07", "G30"], "residuals": [{"id": "G03", "innovation": 14557.19, "residual": 0.2496}, {"id": "G06", "innovation": 13863.22, "residual": 0.277}, {"id": "G07", "innovation": 12691.33, "residual": -0.3088}, {"id": "G30", "innovation": 13012.03, "residual": -0.2925}], "sigma": {"position": [0.5375, 1.0584, 1.1383], "clock_bias": 1.2066, "clock_drift": 1.8039}, "geodetic": {"latitude_deg": 30.556604921, "longitude_deg": 131.015614536, "height_m": 144.649, "geoid_undulation_m": 28.0775, "height_msl_m": 116.5715}, "diagnostics": {"p_eigen_min": 2.446e-16, "p_eigen_max": 9.386e-10, "p_condition": 3837245.3, "rate_bound": 1.5055e-12, "innovation_rms": 13550.68, "scale": 26601266.26, "dop": {"gdop": 6.8792, "pdop": 6.3327, "tdop": 2.687, "hdop": 5.7854, "vdop": 2.5752}}}], "dropped": [{"t": 1034207984.0, "reason": "no_ephemeris", "message": "no healthy ephemeris within 4 h for any of the 12 satellites observed (G01, G03, G06, G07, G11, G13, …; 0 ephemerides held): post navigation data to .../navigation, or wait for the stream's ephemeris messages"}], "rtcm": {"bytes": 2048, "frames": 4, "crc_errors": 0, "bytes_skipped": 0, "unknown_messages": 0, "rejected_messages": 0, "undated_messages": 0, "stale_messages": 0, "epochs": 1, "ephemerides": 0, "repeated_ephemerides": 0, "pending_bytes": 302}, "warnings": ["no Klobuchar coefficients (RTCM 3 does not carry them): no ionospheric delay removed; post a RINEX navigation file with them to .../navigation"]}
    NavigationReply:
      summary: RTKLIB convbin's navigation file of GMSD7 (15 GPS ephemerides; its GLONASS records are not used)
      x-type: NavigationReply
      value: {"accepted": 15, "replaced": 0, "repeated": 0, "rejected": 0, "ephemerides": 15, "satellites": 15, "klobuchar": false, "warnings": []}
    FixesReply:
      x-type: FixesReply
      value: {"fixes": [{"t": 0.0, "position": [3.6747, 4.6183], "clock_bias": 3.0027, "clock_drift": 0.0, "stage": "refined", "quality": "refined", "applied": true, "covariance": [[0.00078, -0.000097], [-0.000097, 0.00094]], "satellites_used": ["A1", "A2", "A3", "A4", "A5", "A6"], "residuals": [{"id": "A1", "innovation": 6.3786, "residual": 0.0564}, {"id": "A2", "innovation": 0.7765, "residual": -0.0269}, {"id": "A3", "innovation": -2.743, "residual": -0.001}, {"id": "A4", "innovation": -2.3423, "residual": 0.0081}, {"id": "A5", "innovation": -0.3928, "residual": 0.0144}, {"id": "A6", "innovation": 3.6755, "residual": -0.0511}], "sigma": {"position": [0.028, 0.0307], "clock_bias": 0.0207, "clock_drift": 1000.0}, "diagnostics": {"p_eigen_min": 7.34e-07, "p_eigen_max": 0.000558, "p_condition": 759.7, "rate_bound": 1.25e-05, "innovation_rms": 3.366, "scale": 11.98, "dop": {"gdop": 0.9275, "pdop": 0.8302, "tdop": 0.4136}, "uniqueness": {"verdict": "unique", "margin": 1.786, "rank": 2, "singular_values": [16.557, 7.491], "minimiser": [0.1963, -0.1886], "observability_sigma_min": 0.087, "criteria_agree": true, "tolerance": 1e-09, "satellites": 6}, "refinement": {"engaged": true, "applied": true, "disagreement_m": 0.0233, "resets": 0, "clock_reacquisitions": 0, "exclusions": 0, "riccati_position": [3.6934, 4.6045], "riccati_clock_bias": 3.0905}}}]}
    FixPage:
      summary: NYA1's second fix, session with output.reference_position (the station) and output.nmea
      x-type: FixPage
      value: {"fixes": [{"t": 1398729630.0, "position": [1202433.8762, 252631.9436, 6237772.1821], "clock_bias": -0.970248, "clock_drift": 0.000795881, "stage": "refined", "quality": "refined", "applied": true, "covariance": [[0.626897, 0.123285, 0.593129], [0.123285, 0.715433, 0.3244], [0.593129, 0.3244, 4.46476]], "satellites_used": ["G05", "G07", "G08", "G13", "G14", "G15", "G16", "G18", "G20", "G27", "G30"], "residuals": [{"id": "G05", "innovation": -11.6211, "residual": 0.59578, "azimuth_deg": 223.644, "elevation_deg": 41.805}, {"id": "G07", "innovation": -12.5526, "residual": -0.294316, "azimuth_deg": 105.314, "elevation_deg": 47.297}, {"id": "G08", "innovation": -10.6583, "residual": 0.758283, "azimuth_deg": 70.199, "elevation_deg": 23.74}, {"id": "G13", "innovation": -12.9999, "residual": -0.592168, "azimuth_deg": 242.421, "elevation_deg": 46.549}, {"id": "G14", "innovation": -11.4678, "residual": -0.641697, "azimuth_deg": 159.088, "elevation_deg": 11.214}, {"id": "G15", "innovation": -12.2204, "residual": -0.497979, "azimuth_deg": 274.519, "elevation_deg": 25.439}, {"id": "G16", "innovation": -11.133, "residual": -0.0398018, "azimuth_deg": 16.804, "elevation_deg": 12.706}, {"id": "G18", "innovation": -11.7283, "residual": 0.42009, "azimuth_deg": 311.514, "elevation_deg": 36.324}, {"id": "G20", "innovation": -10.6969, "residual": 0.555289, "azimuth_deg": 200.497, "elevation_deg": 18.59}, {"id": "G27", "innovation": -12.4328, "residual": -0.531145, "azimuth_deg": 31.394, "elevation_deg": 33.32}, {"id": "G30", "innovation": -12.2089, "residual": 0.267664, "azimuth_deg": 159.801, "elevation_deg": 53.923}], "sigma": {"position": [0.791768, 0.845833, 2.113], "clock_bias": 1.24774, "clock_drift": 3.21469}, "geodetic": {"latitude_deg": 78.929554421, "longitude_deg": 11.86529334, "height_m": 83.8287, "geoid_undulation_m": 36.6235, "height_msl_m": 47.2052}, "enu_error": {"east": -0.219392, "north": 0.251414, "up": -0.307036, "horizontal": 0.33368, "distance": 0.453446}, "nmea": ["$GPGGA,000012.00,7855.77327,N,01151.91760,E,1,11,0.74,47.205,M,36.623,M,,*6E", "$GPRMC,000012.00,A,7855.77327,N,01151.91760,E,0.004,,030524,,,A,V*09", "$GPGSA,A,3,05,07,08,13,14,15,16,18,20,27,30,,1.67,0.74,1.50,1*1B"], "diagnostics": {"p_eigen_min": 1.62721e-16, "p_eigen_max": 9.26041e-12, "p_condition": 56909.6, "rate_bound": 1.4924e-10, "innovation_rms": 11.8153, "scale": 26899382.2321, "dop": {"gdop": 1.86522, "pdop": 1.67372, "tdop": 0.823219, "hdop": 0.743883, "vdop": 1.49933}, "uniqueness": {"verdict": "unique", "margin": 572704.572, "rank": 3, "singular_values": [69836103.8468, 40968136.9963, 14541165.4502], "minimiser": [-0.047381, 8.50187e-05, -0.26227], "observability_sigma_min": 0.0082786, "criteria_agree": true, "tolerance": 1e-09, "satellites": 11}, "refinement": {"engaged": true, "nis": 0.721777, "nis_gate": 37.7517, "applied": true, "disagreement_m": 2.06, "resets": 0, "clock_reacquisitions": 0, "exclusions": 0, "riccati_position": [1202433.5183, 252631.9407, 6237770.1534], "riccati_clock_bias": 6.8641}}}], "more": false, "oldest_t": 1398729600.0}
    CheckQuery:
      x-type: CheckQuery
      value: {"position": [1.0, 2.0, 1.5], "clock_bias": 0.3, "satellites": [{"position": [0.0, 0.0, 3.0]}, {"position": [8.0, 0.0, 2.5]}, {"position": [8.0, 6.0, 0.2]}, {"position": [0.0, 6.0, 2.8]}, {"position": [4.0, 3.0, 3.0], "id": "A5"}, {"position": [0.5, 5.0, 0.1]}]}
    Uniqueness:
      x-type: Uniqueness
      value: {"verdict": "unique", "margin": 1.2, "rank": 3, "singular_values": [11.3, 7.5, 3.9], "minimiser": [0.11, -0.05, 0.21], "observability_sigma_min": 0.04, "criteria_agree": true, "tolerance": 1e-09, "satellites": 6}
    Health:
      x-type: Health
      value: {"status": "ok", "sessions": 3}
    ErrorInvalidField:
      x-type: ErrorBody
      value: {"error": {"code": "invalid_field", "message": "invalid type: string \"oops\", expected f64", "details": {"path": "epochs[17].satellites[3].range"}}}
    ErrorInvalidJson:
      x-type: ErrorBody
      value: {"error": {"code": "invalid_json", "message": "EOF while parsing a list", "details": {"path": "epochs", "line_in_object": 1, "column": 12}}}
    ErrorSessionNotFound:
      x-type: ErrorBody
      value: {"error": {"code": "session_not_found", "message": "no such session, or a missing or wrong session token", "details": {}}}
    ErrorWrongInput:
      x-type: ErrorBody
      value: {"error": {"code": "wrong_input", "message": "this session takes epochs: raw observations need a session created with \"input\": \"gnss\" (post epochs to .../measurements)", "details": {"path": "input"}}}
    ErrorBatchTooLarge:
      x-type: ErrorBody
      value: {"error": {"code": "batch_too_large", "message": "too many items at epochs: 1001, limit 1000", "details": {"path": "epochs", "limit": 1000, "got": 1001}}}
    ErrorInvalidValue:
      x-type: ErrorBody
      value: {"error": {"code": "invalid_value", "message": "invalid epoch: satellite 3 range: absurd (beyond 4e9 m)", "details": {"path": "epochs[17].satellites[3].range", "line": 18}}}
    ErrorNonMonotonic:
      x-type: ErrorBody
      value: {"error": {"code": "non_monotonic_time", "message": "epoch time 10 s is not after the previous epoch (12 s)", "details": {"path": "epochs[0].t"}}}
