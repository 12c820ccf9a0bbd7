//! The command line: thin wrappers over the library, JSON in and out (one object per line
//! for streams). `anyhow` lives here and in `main.rs` only.

use std::io::{BufRead, BufWriter, IsTerminal, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use riccati_pnt::gnss::{self, output::FixWriter};
use riccati_pnt::server::{self, auth::Token, dashboard::ReportWriter, limits};
use riccati_pnt::session::{self, Session, SessionError};
use riccati_pnt::sim::{self, ScenarioConfig};
use riccati_pnt::store::{MemoryStore, SqliteStore, Store};
use riccati_pnt::wire::{self, CheckQuery, SessionConfig};

/// Position and clock bias from biased ranges with the Riccati observers of Hamel & Samson.
#[derive(Parser, Debug)]
#[command(name = "riccati-pnt", version, about, long_about = None)]
pub struct Cli {
    /// Log lines on stderr: text (coloured only on a terminal) or json (one object per line).
    #[arg(long, global = true, env = "RICCATI_PNT_LOG_FORMAT", default_value = "text")]
    pub log_format: LogFormat,
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// How log lines are written (`--log-format`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    /// Human-readable lines; ANSI colours only when stderr is a terminal.
    Text,
    /// One JSON object per line (for log collectors).
    Json,
}

/// Subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run the HTTP + WebSocket service (docs/service.md). The admin token for listing
    /// sessions, if wanted, comes from the environment variable RICCATI_PNT_ADMIN_TOKEN.
    Serve(ServeArgs),
    /// Run a session over epochs (JSON lines, file or stdin, or RINEX files) and print one
    /// fix per epoch, as each is made (a pipe sees every fix at once: a live filter).
    Solve {
        /// The session and its input.
        #[command(flatten)]
        run: RunArgs,
        /// Output: json (one fix per line), nmea (GGA, RMC, GSA per fix), csv, geojson.
        #[arg(long, default_value = "json")]
        format: gnss::output::Format,
    },
    /// Run a session like `solve` and write the dashboard's views of the whole run (track,
    /// clock, conditioning, uniqueness, DOPs, sky plot, residuals) as one self-contained HTML
    /// file.
    Report {
        /// The session and its input.
        #[command(flatten)]
        run: RunArgs,
        /// The HTML file to write (`-`: stdout).
        #[arg(long)]
        out: PathBuf,
        /// Title shown on the report (default: the input's name).
        #[arg(long)]
        title: Option<String>,
    },
    /// Reduce RINEX observation + navigation files to epochs (one JSON object per line): satellite
    /// positions at transmit time, pseudoranges corrected for satellite clock, group delay,
    /// ionosphere and troposphere.
    Rinex {
        /// RINEX observation file (2.10-4.xx, or Compact RINEX 1.0/3.0; gzipped or not).
        #[arg(long)]
        obs: PathBuf,
        /// RINEX navigation file (GPS; Galileo and BeiDou in RINEX 3/4; gzipped or not).
        #[arg(long)]
        nav: PathBuf,
        /// How the files are reduced.
        #[command(flatten)]
        reduction: ReductionArgs,
    },
    /// Generate a synthetic scenario: one epoch per line, each with a `truth` object.
    Simulate {
        /// Scenario name (see `--list`).
        #[arg(long, required_unless_present = "list")]
        scenario: Option<String>,
        /// List the scenarios and exit.
        #[arg(long)]
        list: bool,
        /// Seed of all random choices.
        #[arg(long)]
        seed: Option<u64>,
        /// Duration (s).
        #[arg(long)]
        duration_s: Option<f64>,
        /// Epoch rate (Hz).
        #[arg(long)]
        rate_hz: Option<f64>,
        /// Range noise σ (m).
        #[arg(long)]
        sigma_m: Option<f64>,
        /// Initial clock bias (m).
        #[arg(long)]
        clock_bias_m: Option<f64>,
        /// Clock drift (m/s).
        #[arg(long)]
        clock_drift_m_per_s: Option<f64>,
    },
    /// The static uniqueness test for a position and satellite positions (JSON query,
    /// file or stdin).
    Check {
        /// Query object; stdin if absent or `-`.
        query: Option<PathBuf>,
    },
    /// Ask a running service whether it is up (`GET /healthz`); exit status 0 if it is, 1 if
    /// not. For container health checks.
    Health {
        /// The service's address (as given to `serve`; 0.0.0.0 and [::] mean this machine).
        #[arg(long, env = "RICCATI_PNT_ADDR", default_value = "127.0.0.1:8080")]
        addr: String,
        /// How long to wait for the answer (seconds).
        #[arg(long, default_value_t = 3.0)]
        timeout_s: f64,
    },
    /// Run the paper's simulations (§V) through the engine and write their figures (SVG) and
    /// a summary.md table into a directory.
    Reproduce {
        /// Output directory (created if needed).
        #[arg(long)]
        out: PathBuf,
    },
}

/// A session and what it runs over (`solve`, `report`).
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// Session object (JSON).
    #[arg(long)]
    pub session: PathBuf,
    /// Epochs, one JSON object per line; stdin if absent or `-` (and no --rinex-obs or --rtcm).
    #[arg(conflicts_with_all = ["rinex_obs", "rtcm"])]
    pub epochs: Option<PathBuf>,
    /// A RINEX observation file (2.10-4.xx, or Compact RINEX 1.0/3.0; gzipped or not) instead
    /// of epochs; needs --rinex-nav.
    #[arg(long, requires = "rinex_nav")]
    pub rinex_obs: Option<PathBuf>,
    /// The RINEX navigation file (broadcast ephemerides; gzipped or not) for --rinex-obs.
    #[arg(long, requires = "rinex_obs")]
    pub rinex_nav: Option<PathBuf>,
    /// An RTCM 3 stream (MSM4-7, 1002/1004, ephemerides 1019/1042/1044/1045/1046) from a file,
    /// or `-` for stdin (`str2str -in ... | riccati-pnt solve --rtcm -`), reduced as the
    /// service reduces it: the session's `gnss` options if it has `"input": "gnss"`, else
    /// --systems and --mask-deg. Fixes are written as they come.
    #[arg(long, conflicts_with = "rinex_obs")]
    pub rtcm: Option<PathBuf>,
    /// A RINEX navigation file (gzipped or not) to seed the ephemerides of --rtcm (a stream
    /// may carry none, or start without them); it also dates the stream.
    #[arg(long, requires = "rtcm")]
    pub rtcm_nav: Option<PathBuf>,
    /// How RINEX files are reduced to epochs.
    #[command(flatten)]
    pub reduction: ReductionArgs,
    /// A reference point X,Y,Z (ECEF metres): every fix then carries its east/north/up
    /// error (overrides the session's `output.reference_position`).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub reference_position: Option<Vec<f64>>,
}

/// How RINEX files become epochs (`rinex`, `solve --rinex-obs`).
#[derive(clap::Args, Debug)]
pub struct ReductionArgs {
    /// Elevation mask (degrees).
    #[arg(long, default_value_t = gnss::DEFAULT_ELEVATION_MASK_DEG)]
    pub mask_deg: f64,
    /// Satellite systems, e.g. G or G,E,C (G GPS, E Galileo, C BeiDou). One clock bias serves
    /// them all: mixing systems adds their inter-system biases to the error.
    #[arg(long, default_value = "G")]
    pub systems: String,
    /// Where delays and the mask are evaluated: snapshot (each epoch's least-squares fix) or
    /// header (APPROX POSITION XYZ).
    #[arg(long, default_value = "snapshot")]
    pub correction_position: String,
}

impl ReductionArgs {
    fn options(&self) -> Result<gnss::ReductionOptions> {
        if !(self.mask_deg.is_finite() && (-90.0..=90.0).contains(&self.mask_deg)) {
            bail!("--mask-deg must be an elevation in degrees (-90..90)");
        }
        let systems = gnss::parse_systems(&self.systems).map_err(|e| anyhow::anyhow!("--systems: {e}"))?;
        let correction_position = match self.correction_position.as_str() {
            "snapshot" => gnss::CorrectionPosition::Snapshot,
            "header" => gnss::CorrectionPosition::Header,
            other => bail!("--correction-position: {other:?} is neither snapshot nor header"),
        };
        Ok(gnss::ReductionOptions { elevation_mask_deg: self.mask_deg, systems, correction_position })
    }
}

/// Read and reduce RINEX files; dropped epochs and warnings go to the log (stderr), and so does
/// a requested system the navigation file has no ephemeris of (its satellites would all be
/// dropped without a word).
fn rinex_epochs(obs: &PathBuf, nav: &PathBuf, reduction: &ReductionArgs) -> Result<Vec<gnss::ReducedEpoch>> {
    let options = reduction.options()?;
    let spinner = spinner(&format!("reading {}", obs.display()));
    let observations = gnss::Observations::from_path(obs)?;
    let navigation = gnss::Navigation::from_path(nav)?;
    for system in &options.systems {
        if !navigation.ephemerides.iter().any(|e| e.sat.system == *system) {
            tracing::warn!(
                "{}: no {system:?} ephemeris ({}): --systems asks for it, but its satellites cannot be used",
                nav.display(),
                system.letter()
            );
        }
    }
    if let Some(s) = &spinner {
        s.set_message(format!("reducing {}", obs.display()));
    }
    let reduced = gnss::reduce(&observations, &navigation, &options);
    if let Some(s) = spinner {
        s.finish_and_clear();
    }
    for warning in &reduced.warnings {
        tracing::warn!("{}: {warning}", nav.display());
    }
    for d in &reduced.dropped {
        tracing::warn!("{}: line {}: epoch dropped: {}", obs.display(), d.line, d.reason);
    }
    // An epoch left with no satellite (none with an ephemeris, all below the mask) gives no
    // fix; the service drops it too (`no_ephemeris`, `no_satellites`).
    let (epochs, empty): (Vec<_>, Vec<_>) = reduced.epochs.into_iter().partition(|e| !e.epoch.satellites.is_empty());
    for e in &empty {
        tracing::warn!("{}: line {}: epoch dropped: no satellite left after the reduction", obs.display(), e.line);
    }
    Ok(epochs)
}

fn rinex(obs: &PathBuf, nav: &PathBuf, reduction: &ReductionArgs) -> Result<()> {
    let mut out = Output::stdout();
    for epoch in rinex_epochs(obs, nav, reduction)? {
        let mut line = serde_json::to_vec(&session::convert::wire_epoch(&epoch.epoch, None))?;
        line.push(b'\n');
        out.record(&line)?;
    }
    out.finish()
}

/// Stdout, buffered, flushed after every record unless it is a regular file: a pipe or a
/// terminal sees each line as soon as it is made (`solve` as a live filter), a file gets
/// large writes.
struct Output {
    out: BufWriter<std::io::StdoutLock<'static>>,
    flush_each: bool,
}

impl Output {
    fn stdout() -> Self {
        Self { out: BufWriter::new(std::io::stdout().lock()), flush_each: !stdout_is_a_file() }
    }

    fn record(&mut self, bytes: &[u8]) -> Result<()> {
        self.out.write_all(bytes)?;
        if self.flush_each {
            self.out.flush()?;
        }
        Ok(())
    }

    fn finish(mut self) -> Result<()> {
        self.out.flush()?;
        Ok(())
    }
}

#[cfg(unix)]
fn stdout_is_a_file() -> bool {
    use std::os::fd::AsFd;
    let Ok(fd) = std::io::stdout().as_fd().try_clone_to_owned() else { return false };
    std::fs::File::from(fd).metadata().is_ok_and(|m| m.file_type().is_file())
}

#[cfg(not(unix))]
fn stdout_is_a_file() -> bool {
    false
}

/// A progress bar on stderr over `len` units, only when stderr is a terminal (never in logs
/// or pipes).
fn progress_bar(len: u64, unit: &str) -> Option<ProgressBar> {
    if !std::io::stderr().is_terminal() {
        return None;
    }
    let template = format!("{{msg}} {{wide_bar}} {{percent:>3}}% {{pos}}/{{len}} {unit} · eta {{eta}}");
    let style = ProgressStyle::with_template(&template).unwrap_or_else(|_| ProgressStyle::default_bar());
    let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr()).with_style(style);
    Some(bar)
}

/// A spinner with the elapsed time, for steps whose length is unknown (terminal only).
fn spinner(message: &str) -> Option<ProgressBar> {
    if !std::io::stderr().is_terminal() {
        return None;
    }
    let style = ProgressStyle::with_template("{spinner} {msg} ({elapsed})")
        .unwrap_or_else(|_| ProgressStyle::default_spinner());
    let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr()).with_style(style);
    bar.set_message(message.to_string());
    bar.enable_steady_tick(Duration::from_millis(120));
    Some(bar)
}

/// Flags of `serve`: the address, the allowed browser origins and every limit (defaults and
/// reasons: docs/service.md). Each also comes from the environment variable named in its help
/// (`RICCATI_PNT_ADDR`, …); a flag given on the command line wins.
#[derive(clap::Args, Debug)]
pub struct ServeArgs {
    /// Address to listen on (port 0 picks a free one).
    #[arg(long, env = "RICCATI_PNT_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: String,
    /// Browser origins besides the service's own page that may call the API
    /// (scheme://host[:port]; repeat or separate with commas; `*` for any).
    #[arg(long, env = "RICCATI_PNT_CORS_ORIGIN", value_delimiter = ',')]
    pub cors_origin: Vec<String>,
    /// Largest request body or WebSocket message (bytes).
    #[arg(long, env = "RICCATI_PNT_MAX_BODY_BYTES", default_value_t = limits::DEFAULT_MAX_BODY_BYTES)]
    pub max_body_bytes: usize,
    /// Most epochs in one batch.
    #[arg(long, env = "RICCATI_PNT_MAX_EPOCHS_PER_BATCH", default_value_t = limits::DEFAULT_MAX_EPOCHS_PER_BATCH)]
    pub max_epochs_per_batch: usize,
    /// Most satellites in one epoch (and in one uniqueness query).
    #[arg(long, env = "RICCATI_PNT_MAX_SATELLITES_PER_EPOCH", default_value_t = limits::DEFAULT_MAX_SATELLITES_PER_EPOCH)]
    pub max_satellites_per_epoch: usize,
    /// Fixes kept per session for GET .../fixes.
    #[arg(long, env = "RICCATI_PNT_HISTORY_LEN", default_value_t = limits::DEFAULT_HISTORY_LEN)]
    pub history_len: usize,
    /// Fixes queued per session for WebSocket subscribers before a slow one lags.
    #[arg(long, env = "RICCATI_PNT_STREAM_CAPACITY", default_value_t = limits::DEFAULT_STREAM_CAPACITY)]
    pub stream_capacity: usize,
    /// Sessions held at once.
    #[arg(long, env = "RICCATI_PNT_MAX_SESSIONS", default_value_t = limits::DEFAULT_MAX_SESSIONS)]
    pub max_sessions: usize,
    /// Most fixes one GET .../fixes returns.
    #[arg(long, env = "RICCATI_PNT_MAX_FIXES_PER_PAGE", default_value_t = limits::DEFAULT_MAX_FIXES_PER_PAGE)]
    pub max_fixes_per_page: usize,
    /// A WebSocket send blocked this long closes the socket (seconds).
    #[arg(long, env = "RICCATI_PNT_WS_SEND_TIMEOUT_S", default_value_t = limits::DEFAULT_WS_SEND_TIMEOUT.as_secs_f64())]
    pub ws_send_timeout_s: f64,
    /// How long shutdown waits for connections and WebSockets to close (seconds).
    #[arg(long, env = "RICCATI_PNT_SHUTDOWN_GRACE_S", default_value_t = limits::DEFAULT_SHUTDOWN_GRACE.as_secs_f64())]
    pub shutdown_grace_s: f64,
    /// Kernel send buffer per connection (bytes); absent: the kernel's autotuning.
    #[arg(long, env = "RICCATI_PNT_TCP_SEND_BUFFER_BYTES")]
    pub tcp_send_buffer_bytes: Option<usize>,
    /// Where sessions are kept across restarts (a SQLite file inside); default: the environment
    /// variable RICCATI_PNT_DATA_DIR, else ./riccati-pnt-data.
    #[arg(long, conflicts_with = "ephemeral")]
    pub data_dir: Option<PathBuf>,
    /// Keep sessions in memory only: nothing survives the process.
    #[arg(long)]
    pub ephemeral: bool,
    /// Time a client has to send a request's headers (seconds).
    #[arg(long, env = "RICCATI_PNT_HEADER_READ_TIMEOUT_S", default_value_t = limits::DEFAULT_HEADER_READ_TIMEOUT.as_secs_f64())]
    pub header_read_timeout_s: f64,
    /// Time a request body may take to arrive (seconds).
    #[arg(long, env = "RICCATI_PNT_BODY_READ_TIMEOUT_S", default_value_t = limits::DEFAULT_BODY_READ_TIMEOUT.as_secs_f64())]
    pub body_read_timeout_s: f64,
    /// A keep-alive connection with no request for this long is closed (seconds).
    #[arg(long, env = "RICCATI_PNT_IDLE_TIMEOUT_S", default_value_t = limits::DEFAULT_IDLE_TIMEOUT.as_secs_f64())]
    pub idle_timeout_s: f64,
    /// A write the peer takes nothing of for this long closes the connection (seconds).
    #[arg(long, env = "RICCATI_PNT_WRITE_TIMEOUT_S", default_value_t = limits::DEFAULT_WRITE_TIMEOUT.as_secs_f64())]
    pub write_timeout_s: f64,
    /// Connections held at once (lowered to stay below the open-file limit).
    #[arg(long, env = "RICCATI_PNT_MAX_CONNECTIONS", default_value_t = limits::DEFAULT_MAX_CONNECTIONS)]
    pub max_connections: usize,
    /// Longest request line (URI) accepted (bytes).
    #[arg(long, env = "RICCATI_PNT_MAX_URI_BYTES", default_value_t = limits::DEFAULT_MAX_URI_BYTES)]
    pub max_uri_bytes: usize,
    /// Bytes of fix JSON kept per session for GET .../fixes.
    #[arg(long, env = "RICCATI_PNT_HISTORY_MAX_BYTES", default_value_t = limits::DEFAULT_HISTORY_MAX_BYTES)]
    pub history_max_bytes: usize,
    /// Bytes of epochs a session's log may hold (what a restart replays).
    #[arg(long, env = "RICCATI_PNT_MAX_SESSION_LOG_BYTES", default_value_t = limits::DEFAULT_MAX_SESSION_LOG_BYTES)]
    pub max_session_log_bytes: usize,
    /// A session idle (no batch, no subscriber) this long is deleted (seconds; 0: never).
    #[arg(long, env = "RICCATI_PNT_SESSION_IDLE_EXPIRY_S", default_value_t = limits::DEFAULT_SESSION_IDLE_EXPIRY.as_secs_f64())]
    pub session_idle_expiry_s: f64,
    /// Sessions one client address may create at once (0: no rate limit). With
    /// RICCATI_PNT_CREATE_TOKEN set, creating needs that token instead.
    #[arg(long, env = "RICCATI_PNT_CREATE_BURST", default_value_t = limits::DEFAULT_CREATE_BURST)]
    pub create_burst: u32,
    /// Sessions one client address may create per minute after the burst.
    #[arg(long, env = "RICCATI_PNT_CREATE_PER_MINUTE", default_value_t = limits::DEFAULT_CREATE_PER_MINUTE)]
    pub create_per_minute: u32,
    /// GET /metrics needs the admin token (RICCATI_PNT_ADMIN_TOKEN).
    #[arg(long, env = "RICCATI_PNT_METRICS_ADMIN_ONLY")]
    pub metrics_admin_only: bool,
    /// A session's state is snapshotted every this many epochs, so a restart replays at most
    /// about as many per session (0: never; restarts replay every log since its last reset).
    #[arg(long, env = "RICCATI_PNT_SNAPSHOT_EVERY_EPOCHS", default_value_t = limits::DEFAULT_SNAPSHOT_EVERY_EPOCHS)]
    pub snapshot_every_epochs: u64,
}

/// Environment variable of the data directory (`--data-dir` wins).
pub const DATA_DIR_ENV: &str = "RICCATI_PNT_DATA_DIR";
/// The data directory when neither `--data-dir` nor the environment names one.
pub const DEFAULT_DATA_DIR: &str = "riccati-pnt-data";

impl ServeArgs {
    /// The server configuration these flags (and the environment's admin token) describe.
    pub fn config(&self) -> Result<server::Config> {
        let seconds = |name: &str, s: f64| {
            Duration::try_from_secs_f64(s)
                .map_err(|_| anyhow::anyhow!("--{name} must be a non-negative number of seconds"))
        };
        let limits = server::Limits {
            max_body_bytes: self.max_body_bytes,
            max_epochs_per_batch: self.max_epochs_per_batch,
            max_satellites_per_epoch: self.max_satellites_per_epoch,
            history_len: self.history_len,
            stream_capacity: self.stream_capacity,
            max_sessions: self.max_sessions,
            max_fixes_per_page: self.max_fixes_per_page,
            ws_send_timeout: seconds("ws-send-timeout-s", self.ws_send_timeout_s)?,
            shutdown_grace: seconds("shutdown-grace-s", self.shutdown_grace_s)?,
            tcp_send_buffer_bytes: self.tcp_send_buffer_bytes,
            header_read_timeout: seconds("header-read-timeout-s", self.header_read_timeout_s)?,
            body_read_timeout: seconds("body-read-timeout-s", self.body_read_timeout_s)?,
            idle_timeout: seconds("idle-timeout-s", self.idle_timeout_s)?,
            write_timeout: seconds("write-timeout-s", self.write_timeout_s)?,
            max_connections: self.max_connections,
            max_uri_bytes: self.max_uri_bytes,
            history_max_bytes: self.history_max_bytes,
            max_session_log_bytes: self.max_session_log_bytes,
            session_idle_expiry: seconds("session-idle-expiry-s", self.session_idle_expiry_s)?,
            create_burst: self.create_burst,
            create_per_minute: self.create_per_minute,
            metrics_admin_only: self.metrics_admin_only,
            snapshot_every_epochs: self.snapshot_every_epochs,
        };
        let secret = |name: &str| std::env::var(name).ok().filter(|t| !t.is_empty()).map(Token::from_secret);
        let store: Arc<dyn Store> = if self.ephemeral {
            Arc::new(MemoryStore::discarding())
        } else {
            let dir = self
                .data_dir
                .clone()
                .or_else(|| std::env::var_os(DATA_DIR_ENV).filter(|d| !d.is_empty()).map(PathBuf::from))
                .unwrap_or_else(|| PathBuf::from(DEFAULT_DATA_DIR));
            Arc::new(SqliteStore::open(&dir).with_context(|| format!("data directory {}", dir.display()))?)
        };
        let cors = server::Cors::parse(&self.cors_origin).map_err(anyhow::Error::msg)?;
        Ok(server::Config {
            addr: self.addr.clone(),
            limits,
            admin_token: secret(server::ADMIN_TOKEN_ENV),
            create_token: secret(server::CREATE_TOKEN_ENV),
            store,
            cors,
        })
    }
}

/// The input named `path`: stdin when absent or `-`; a file gets a progress bar over its
/// bytes when stderr is a terminal.
fn open_input(path: Option<&PathBuf>) -> Result<(Box<dyn BufRead>, Option<ProgressBar>)> {
    match path.filter(|p| p.as_os_str() != "-") {
        Some(p) => {
            let file = std::fs::File::open(p).with_context(|| format!("cannot open {}", p.display()))?;
            let bar = file.metadata().ok().and_then(|m| progress_bar(m.len(), "bytes"));
            Ok(match bar {
                Some(bar) => (Box::new(std::io::BufReader::new(bar.wrap_read(file))), Some(bar)),
                None => (Box::new(std::io::BufReader::new(file)), None),
            })
        }
        None => Ok((Box::new(std::io::BufReader::new(std::io::stdin())), None)),
    }
}

fn read_all(path: Option<&PathBuf>) -> Result<String> {
    let mut text = String::new();
    open_input(path)?.0.read_to_string(&mut text).context("cannot read input")?;
    Ok(text)
}

/// `line` and a newline on stdout (an error, not a panic, when the reader has gone).
fn print_line(line: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(line.as_bytes())?;
    out.write_all(b"\n")?;
    Ok(())
}

/// Run the CLI.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Serve(args) => crate::serve(args),
        Command::Solve { run, format } => solve(&run, format),
        Command::Report { run, out, title } => report(&run, &out, title),
        Command::Health { addr, timeout_s } => health(&addr, timeout_s),
        Command::Rinex { obs, nav, reduction } => rinex(&obs, &nav, &reduction),
        Command::Simulate { scenario, list, seed, duration_s, rate_hz, sigma_m, clock_bias_m, clock_drift_m_per_s } => {
            if list {
                for name in sim::scenario_names() {
                    print_line(name)?;
                }
                for name in sim::paper::paper_scenario_names() {
                    print_line(&name)?;
                }
                return Ok(());
            }
            let name = scenario.unwrap_or_default();
            if name.starts_with("paper-") {
                return simulate_paper(&name, seed, duration_s, rate_hz);
            }
            let mut cfg = ScenarioConfig::default_for(&name)?;
            cfg.seed = seed.unwrap_or(cfg.seed);
            cfg.duration_s = duration_s.unwrap_or(cfg.duration_s);
            cfg.rate_hz = rate_hz.unwrap_or(cfg.rate_hz);
            cfg.range_sigma_m = sigma_m.unwrap_or(cfg.range_sigma_m);
            cfg.clock_bias_m = clock_bias_m.unwrap_or(cfg.clock_bias_m);
            cfg.clock_drift_m_per_s = clock_drift_m_per_s.unwrap_or(cfg.clock_drift_m_per_s);
            simulate(&name, &cfg)
        }
        Command::Reproduce { out } => {
            let spinner = spinner("running the paper's simulations and drawing their figures");
            let files = riccati_pnt::reproduce::write_all(&out, &sim::paper::PaperRunConfig::PAPER)
                .map_err(|e| anyhow::anyhow!("reproduce: {e}"));
            if let Some(s) = spinner {
                s.finish_and_clear();
            }
            for file in files? {
                print_line(&file.display().to_string())?;
            }
            Ok(())
        }
        Command::Check { query } => {
            let text = read_all(query.as_ref())?;
            let query: CheckQuery = wire::decode(&text).map_err(|e| anyhow::anyhow!("invalid query: {e}"))?;
            let report = session::check(&query).map_err(|e| anyhow::anyhow!("invalid query: {e}"))?;
            print_line(&serde_json::to_string_pretty(&report)?)
        }
    }
}

/// The session object of `run`, with `--reference-position` applied, and its session.
fn open_session(run: &RunArgs) -> Result<(SessionConfig, Session)> {
    let path = &run.session;
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut config: SessionConfig =
        wire::decode(&text).map_err(|e| anyhow::anyhow!("invalid session {}: {e}", path.display()))?;
    if run.reference_position.is_some() {
        config.output.get_or_insert_with(Default::default).reference_position = run.reference_position.clone();
    }
    if run.rtcm.is_some() && config.input == wire::Input::Epochs {
        // The service's GNSS input, with the reduction flags as its options.
        let options = run.reduction.options()?;
        config.input = wire::Input::Gnss;
        config.gnss = Some(wire::GnssInputConfig {
            systems: Some(options.systems.iter().map(|s| s.letter().to_string()).collect()),
            elevation_mask_deg: Some(options.elevation_mask_deg),
            ..Default::default()
        });
    }
    let session = Session::new(config.clone()).map_err(|e| anyhow::anyhow!("invalid session: {}", e.field()))?;
    Ok((config, session))
}

/// Run the session over the input of `run`, handing each fix to `emit` as it is made; the
/// first refused or unreadable epoch ends the run with an error naming its line.
fn drive(run: &RunArgs, session: &mut Session, emit: &mut dyn FnMut(&wire::Fix) -> Result<()>) -> Result<()> {
    // One epoch's refusal, named by `place` (its line) and its path within the epoch.
    let refused = |place: &str, e: SessionError| anyhow::anyhow!("{place}: {} ({})", e.field(), e.code());
    if let Some(stream) = &run.rtcm {
        return solve_rtcm(session, stream, run.rtcm_nav.as_ref(), emit);
    }
    match (&run.rinex_obs, &run.rinex_nav) {
        (Some(obs), Some(nav)) => {
            // Straight from the reduction to the observer: no round trip through JSON types.
            let epochs = rinex_epochs(obs, nav, &run.reduction)?;
            let bar = progress_bar(epochs.len() as u64, "epochs");
            for epoch in &epochs {
                let fix = session
                    .process_earth_epoch(&epoch.epoch)
                    .map_err(|e| refused(&format!("{} line {}", obs.display(), epoch.line), e))?;
                emit(fix)?;
                if let Some(bar) = &bar {
                    bar.inc(1);
                }
            }
            if let Some(bar) = bar {
                bar.finish_and_clear();
            }
        }
        _ => {
            let (input, bar) = open_input(run.epochs.as_ref())?;
            for (line_number, line) in input.lines().enumerate() {
                let line = line.context("cannot read epochs")?;
                if line.trim().is_empty() {
                    continue;
                }
                let epoch: wire::Epoch =
                    wire::decode(&line).map_err(|e| anyhow::anyhow!("line {}: {}", line_number + 1, e))?;
                let fix =
                    session.process_epoch(&epoch).map_err(|e| refused(&format!("line {}", line_number + 1), e))?;
                emit(fix)?;
            }
            if let Some(bar) = bar {
                bar.finish_and_clear();
            }
        }
    }
    Ok(())
}

/// What the input of `run` is called (a report's source).
fn source_name(run: &RunArgs) -> String {
    match (&run.rinex_obs, &run.epochs) {
        _ if run.rtcm.as_ref().is_some_and(|p| p.as_os_str() != "-") => {
            run.rtcm.as_ref().map(|p| p.display().to_string()).unwrap_or_default()
        }
        (Some(obs), _) => obs.display().to_string(),
        (None, Some(p)) if p.as_os_str() != "-" => p.display().to_string(),
        _ => "stdin".to_string(),
    }
}

fn solve(run: &RunArgs, format: gnss::output::Format) -> Result<()> {
    let (_, mut session) = open_session(run)?;
    let mut out = Output::stdout();
    let mut writer = FixWriter::new(format);
    out.record(writer.start().as_bytes())?;
    drive(run, &mut session, &mut |fix| out.record(writer.push(fix).as_bytes()))?;
    out.record(writer.finish().as_bytes())?;
    out.finish()
}

/// `report`: the run's fixes into the dashboard page, written to `out` (a temporary file
/// renamed into place, so a failed run never leaves half a report). A refused epoch ends the
/// run like `solve`, but the report of the fixes before it is still written, saying why it
/// stopped.
fn report(run: &RunArgs, out: &Path, title: Option<String>) -> Result<()> {
    let (_, mut session) = open_session(run)?;
    // The session object with the defaults it applies, as the service echoes it.
    let config = session.config().clone();
    let source = source_name(run);
    let title = title.unwrap_or_else(|| source.clone());
    let to_stdout = out.as_os_str() == "-";
    let temporary = out.with_extension("html.partial");
    let sink: Box<dyn Write> = if to_stdout {
        Box::new(std::io::stdout().lock())
    } else {
        let file =
            std::fs::File::create(&temporary).with_context(|| format!("cannot write {}", temporary.display()))?;
        Box::new(file)
    };
    let mut writer = ReportWriter::start(BufWriter::new(sink), &title, &source, &config)?;
    let outcome = drive(run, &mut session, &mut |fix| Ok(writer.push(fix)?));
    let refusal = outcome.as_ref().err().map(|e| format!("{e:#}"));
    let fixes = writer.fixes();
    writer.finish(refusal.as_deref()).context("cannot write the report")?;
    if !to_stdout {
        std::fs::rename(&temporary, out).with_context(|| format!("cannot write {}", out.display()))?;
        tracing::info!("{}: {fixes} fixes", out.display());
    }
    outcome
}

/// `health`: `GET /healthz` on `addr`, plain HTTP/1.1 over a socket (no client library for one
/// request); success when the answer is `200`.
fn health(addr: &str, timeout_s: f64) -> Result<()> {
    use std::net::{TcpStream, ToSocketAddrs};
    let timeout = Duration::try_from_secs_f64(timeout_s).context("--timeout-s must be a positive number")?;
    // The address `serve` listens on; a wildcard means this machine.
    let target = addr.replace("0.0.0.0", "127.0.0.1").replace("[::]", "[::1]");
    let resolved = target.to_socket_addrs().with_context(|| format!("cannot resolve {target}"))?.next();
    let resolved = resolved.with_context(|| format!("{target} resolves to nothing"))?;
    let mut stream =
        TcpStream::connect_timeout(&resolved, timeout).with_context(|| format!("cannot connect to {target}"))?;
    stream.set_read_timeout(Some(timeout))?;
    stream.set_write_timeout(Some(timeout))?;
    write!(stream, "GET /healthz HTTP/1.1\r\nHost: {target}\r\nConnection: close\r\n\r\n")?;
    let mut reply = String::new();
    std::io::BufReader::new(stream).take(64 * 1024).read_to_string(&mut reply).context("no answer")?;
    let status = reply.lines().next().unwrap_or_default();
    if status.split_whitespace().nth(1) != Some("200") {
        bail!("{target}: {status}");
    }
    let body = reply.split_once("\r\n\r\n").map_or("", |(_, b)| b);
    print_line(body.trim())
}

/// `solve --rtcm`: the stream through the session's GNSS input chunk by chunk, as it arrives;
/// every fix written (and flushed, unless stdout is a file) as soon as its epoch is complete.
fn solve_rtcm(
    session: &mut Session,
    stream: &PathBuf,
    nav: Option<&PathBuf>,
    emit: &mut dyn FnMut(&wire::Fix) -> Result<()>,
) -> Result<()> {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .ok()
        .map(|d| gnss::GpsTime::from_unix_utc(d.as_secs_f64()));
    let context = session::InputContext { now, ..Default::default() };
    let refused = |e: SessionError| anyhow::anyhow!("{} ({})", e, e.code());
    if let Some(nav) = nav {
        let bytes = std::fs::read(nav).with_context(|| format!("cannot read {}", nav.display()))?;
        let reply = session
            .process_navigation(session::NavigationInput::Rinex(&bytes), &context)
            .map_err(|e| anyhow::anyhow!("{}: {}", nav.display(), refused(e)))?;
        tracing::info!("{}: {} ephemerides of {} satellites", nav.display(), reply.ephemerides, reply.satellites);
    }
    let mut input: Box<dyn Read> = if stream.as_os_str() == "-" {
        Box::new(std::io::stdin())
    } else {
        Box::new(std::fs::File::open(stream).with_context(|| format!("cannot open {}", stream.display()))?)
    };
    let mut warned = std::collections::BTreeSet::new();
    let mut buffer = vec![0u8; 64 * 1024];
    loop {
        let n = match input.read(&mut buffer) {
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e).with_context(|| format!("cannot read {}", stream.display())),
        };
        let chunk =
            if n == 0 { session::ObservationInput::RtcmEnd } else { session::ObservationInput::Rtcm(&buffer[..n]) };
        let outcome = session.process_observations(chunk, &context).map_err(refused)?;
        for d in &outcome.reply.dropped {
            tracing::warn!("epoch {} dropped ({}): {}", d.t, d.reason.as_str(), d.message);
        }
        for w in outcome.reply.warnings {
            if warned.insert(w.clone()) {
                tracing::warn!("{w}");
            }
        }
        for fix in &outcome.reply.fixes {
            emit(fix)?;
        }
        if n == 0 {
            return Ok(());
        }
    }
}

fn simulate(name: &str, cfg: &ScenarioConfig) -> Result<()> {
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    let mut emit = |epoch: wire::Epoch| -> Result<()> {
        serde_json::to_writer(&mut out, &epoch)?;
        out.write_all(b"\n")?;
        Ok(())
    };
    match sim::dimension_of(name) {
        Some(2) => {
            for e in sim::simulate_2d(name, cfg)? {
                emit(session::convert::wire_epoch(&e.epoch, Some(truth(&e.truth))))?;
            }
        }
        _ => {
            for e in sim::simulate_3d(name, cfg)? {
                emit(session::convert::wire_epoch(&e.epoch, Some(truth(&e.truth))))?;
            }
        }
    }
    out.flush()?;
    Ok(())
}

fn truth<const D: usize>(t: &sim::Truth<D>) -> wire::Truth {
    wire::Truth {
        position: t.position.as_slice().to_vec(),
        velocity: t.velocity.as_slice().to_vec(),
        clock_bias: t.clock_bias_m,
        clock_drift: t.clock_drift_m_per_s,
        velocity_bias: None,
    }
}

/// A paper scenario (§V): epochs with `direction` or `range` per source, the measured (biased)
/// velocity, and the truth with its velocity bias.
fn simulate_paper(name: &str, seed: Option<u64>, duration_s: Option<f64>, rate_hz: Option<f64>) -> Result<()> {
    use sim::paper::{PaperRunConfig, PaperScenario, generate_paper};
    let scenario = PaperScenario::from_name(name)?;
    let d = PaperRunConfig::PAPER;
    let cfg = PaperRunConfig {
        seed: seed.unwrap_or(d.seed),
        duration_s: duration_s.unwrap_or(d.duration_s),
        rate_hz: rate_hz.unwrap_or(d.rate_hz),
    };
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    for e in generate_paper(&scenario, &cfg)? {
        let truth = wire::Truth {
            position: e.truth.position.as_slice().to_vec(),
            velocity: e.truth.velocity.as_slice().to_vec(),
            clock_bias: 0.0,
            clock_drift: 0.0,
            velocity_bias: Some(e.truth.velocity_bias.as_slice().to_vec()),
        };
        serde_json::to_writer(&mut out, &session::convert::wire_source_epoch(&e.epoch, Some(truth)))?;
        out.write_all(b"\n")?;
    }
    out.flush()?;
    Ok(())
}
