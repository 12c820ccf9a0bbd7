//! The command line: thin wrappers over the library, JSON in and out (one object per line
//! for streams). `anyhow` lives here and in `main.rs` only.

use std::io::{BufRead, BufWriter, Read, Write};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};

use riccati_pnt::gnss::{self, output::FixWriter};
use riccati_pnt::server::{self, auth::Token, limits};
use riccati_pnt::session::{self, Session, SessionError};
use riccati_pnt::sim::{self, ScenarioConfig};
use riccati_pnt::store::{MemoryStore, SqliteStore, Store};
use riccati_pnt::wire::{self, CheckQuery, SessionConfig};

/// Position and clock bias from biased ranges with the Riccati observers of Hamel & Samson.
#[derive(Parser, Debug)]
#[command(name = "riccati-pnt", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run the HTTP + WebSocket service (docs/service.md). The admin token for listing
    /// sessions, if wanted, comes from the environment variable RICCATI_PNT_ADMIN_TOKEN.
    Serve(ServeArgs),
    /// Run a session over epochs (JSON lines, file or stdin, or RINEX files) and print one
    /// fix per epoch.
    Solve {
        /// Session object (JSON).
        #[arg(long)]
        session: PathBuf,
        /// Epochs, one JSON object per line; stdin if absent (and no --rinex-obs).
        #[arg(conflicts_with = "rinex_obs")]
        epochs: Option<PathBuf>,
        /// A RINEX observation file (2.10-4.xx, or Compact RINEX 1.0/3.0; gzipped or not) instead
        /// of epochs; needs --rinex-nav.
        #[arg(long, requires = "rinex_nav")]
        rinex_obs: Option<PathBuf>,
        /// The RINEX navigation file (broadcast ephemerides; gzipped or not) for --rinex-obs.
        #[arg(long, requires = "rinex_obs")]
        rinex_nav: Option<PathBuf>,
        /// How RINEX files are reduced to epochs.
        #[command(flatten)]
        reduction: ReductionArgs,
        /// Output: json (one fix per line), nmea (GGA, RMC, GSA per fix), csv, geojson.
        #[arg(long, default_value = "json")]
        format: gnss::output::Format,
        /// A reference point X,Y,Z (ECEF metres): every fix then carries its east/north/up
        /// error (overrides the session's `output.reference_position`).
        #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
        reference_position: Option<Vec<f64>>,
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
        /// Query object; stdin if absent.
        query: Option<PathBuf>,
    },
    /// Run the paper's simulations (§V) through the engine and write their figures (SVG) and
    /// a summary.md table into a directory.
    Reproduce {
        /// Output directory (created if needed).
        #[arg(long)]
        out: PathBuf,
    },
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

/// Read and reduce RINEX files; dropped epochs and warnings go to the log (stderr).
fn rinex_epochs(obs: &PathBuf, nav: &PathBuf, reduction: &ReductionArgs) -> Result<Vec<gnss::ReducedEpoch>> {
    let options = reduction.options()?;
    let observations = gnss::Observations::from_path(obs)?;
    let navigation = gnss::Navigation::from_path(nav)?;
    let reduced = gnss::reduce(&observations, &navigation, &options);
    for warning in &reduced.warnings {
        tracing::warn!("{}: {warning}", nav.display());
    }
    for d in &reduced.dropped {
        tracing::warn!("{}: line {}: epoch dropped: {}", obs.display(), d.line, d.reason);
    }
    Ok(reduced.epochs)
}

fn rinex(obs: &PathBuf, nav: &PathBuf, reduction: &ReductionArgs) -> Result<()> {
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    for epoch in rinex_epochs(obs, nav, reduction)? {
        serde_json::to_writer(&mut out, &session::convert::wire_epoch(&epoch.epoch, None))?;
        out.write_all(b"\n")?;
    }
    out.flush()?;
    Ok(())
}

/// Flags of `serve`: the address and every limit (defaults and reasons: docs/service.md).
#[derive(clap::Args, Debug)]
pub struct ServeArgs {
    /// Address to listen on (port 0 picks a free one).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub addr: String,
    /// Largest request body or WebSocket message (bytes).
    #[arg(long, default_value_t = limits::DEFAULT_MAX_BODY_BYTES)]
    pub max_body_bytes: usize,
    /// Most epochs in one batch.
    #[arg(long, default_value_t = limits::DEFAULT_MAX_EPOCHS_PER_BATCH)]
    pub max_epochs_per_batch: usize,
    /// Most satellites in one epoch (and in one uniqueness query).
    #[arg(long, default_value_t = limits::DEFAULT_MAX_SATELLITES_PER_EPOCH)]
    pub max_satellites_per_epoch: usize,
    /// Fixes kept per session for GET .../fixes.
    #[arg(long, default_value_t = limits::DEFAULT_HISTORY_LEN)]
    pub history_len: usize,
    /// Fixes queued per session for WebSocket subscribers before a slow one lags.
    #[arg(long, default_value_t = limits::DEFAULT_STREAM_CAPACITY)]
    pub stream_capacity: usize,
    /// Sessions held at once.
    #[arg(long, default_value_t = limits::DEFAULT_MAX_SESSIONS)]
    pub max_sessions: usize,
    /// Most fixes one GET .../fixes returns.
    #[arg(long, default_value_t = limits::DEFAULT_MAX_FIXES_PER_PAGE)]
    pub max_fixes_per_page: usize,
    /// A WebSocket send blocked this long closes the socket (seconds).
    #[arg(long, default_value_t = limits::DEFAULT_WS_SEND_TIMEOUT.as_secs_f64())]
    pub ws_send_timeout_s: f64,
    /// How long shutdown waits for connections and WebSockets to close (seconds).
    #[arg(long, default_value_t = limits::DEFAULT_SHUTDOWN_GRACE.as_secs_f64())]
    pub shutdown_grace_s: f64,
    /// Kernel send buffer per connection (bytes); absent: the kernel's autotuning.
    #[arg(long)]
    pub tcp_send_buffer_bytes: Option<usize>,
    /// Where sessions are kept across restarts (a SQLite file inside); default: the environment
    /// variable RICCATI_PNT_DATA_DIR, else ./riccati-pnt-data.
    #[arg(long, conflicts_with = "ephemeral")]
    pub data_dir: Option<PathBuf>,
    /// Keep sessions in memory only: nothing survives the process.
    #[arg(long)]
    pub ephemeral: bool,
    /// Time a client has to send a request's headers (seconds).
    #[arg(long, default_value_t = limits::DEFAULT_HEADER_READ_TIMEOUT.as_secs_f64())]
    pub header_read_timeout_s: f64,
    /// Time a request body may take to arrive (seconds).
    #[arg(long, default_value_t = limits::DEFAULT_BODY_READ_TIMEOUT.as_secs_f64())]
    pub body_read_timeout_s: f64,
    /// A keep-alive connection with no request for this long is closed (seconds).
    #[arg(long, default_value_t = limits::DEFAULT_IDLE_TIMEOUT.as_secs_f64())]
    pub idle_timeout_s: f64,
    /// A write the peer takes nothing of for this long closes the connection (seconds).
    #[arg(long, default_value_t = limits::DEFAULT_WRITE_TIMEOUT.as_secs_f64())]
    pub write_timeout_s: f64,
    /// Connections held at once (lowered to stay below the open-file limit).
    #[arg(long, default_value_t = limits::DEFAULT_MAX_CONNECTIONS)]
    pub max_connections: usize,
    /// Longest request line (URI) accepted (bytes).
    #[arg(long, default_value_t = limits::DEFAULT_MAX_URI_BYTES)]
    pub max_uri_bytes: usize,
    /// Bytes of fix JSON kept per session for GET .../fixes.
    #[arg(long, default_value_t = limits::DEFAULT_HISTORY_MAX_BYTES)]
    pub history_max_bytes: usize,
    /// Bytes of epochs a session's log may hold (what a restart replays).
    #[arg(long, default_value_t = limits::DEFAULT_MAX_SESSION_LOG_BYTES)]
    pub max_session_log_bytes: usize,
    /// A session idle (no batch, no subscriber) this long is deleted (seconds; 0: never).
    #[arg(long, default_value_t = limits::DEFAULT_SESSION_IDLE_EXPIRY.as_secs_f64())]
    pub session_idle_expiry_s: f64,
    /// Sessions one client address may create at once (0: no rate limit). With
    /// RICCATI_PNT_CREATE_TOKEN set, creating needs that token instead.
    #[arg(long, default_value_t = limits::DEFAULT_CREATE_BURST)]
    pub create_burst: u32,
    /// Sessions one client address may create per minute after the burst.
    #[arg(long, default_value_t = limits::DEFAULT_CREATE_PER_MINUTE)]
    pub create_per_minute: u32,
    /// GET /metrics needs the admin token (RICCATI_PNT_ADMIN_TOKEN).
    #[arg(long)]
    pub metrics_admin_only: bool,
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
        Ok(server::Config {
            addr: self.addr.clone(),
            limits,
            admin_token: secret(server::ADMIN_TOKEN_ENV),
            create_token: secret(server::CREATE_TOKEN_ENV),
            store,
        })
    }
}

fn open_input(path: Option<&PathBuf>) -> Result<Box<dyn BufRead>> {
    Ok(match path {
        Some(p) => Box::new(std::io::BufReader::new(
            std::fs::File::open(p).with_context(|| format!("cannot open {}", p.display()))?,
        )),
        None => Box::new(std::io::BufReader::new(std::io::stdin())),
    })
}

fn read_all(path: Option<&PathBuf>) -> Result<String> {
    let mut text = String::new();
    open_input(path)?.read_to_string(&mut text).context("cannot read input")?;
    Ok(text)
}

/// Run the CLI.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Serve(args) => crate::serve(args),
        Command::Solve { session, epochs, rinex_obs, rinex_nav, reduction, format, reference_position } => {
            let input = match (rinex_obs, rinex_nav) {
                (Some(obs), Some(nav)) => SolveInput::Rinex { obs, nav, reduction },
                _ => SolveInput::Lines(epochs),
            };
            solve(&session, input, format, reference_position)
        }
        Command::Rinex { obs, nav, reduction } => rinex(&obs, &nav, &reduction),
        Command::Simulate { scenario, list, seed, duration_s, rate_hz, sigma_m, clock_bias_m, clock_drift_m_per_s } => {
            if list {
                for name in sim::scenario_names() {
                    println!("{name}");
                }
                for name in sim::paper::paper_scenario_names() {
                    println!("{name}");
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
            for file in riccati_pnt::reproduce::write_all(&out, &sim::paper::PaperRunConfig::PAPER)
                .map_err(|e| anyhow::anyhow!("reproduce: {e}"))?
            {
                println!("{}", file.display());
            }
            Ok(())
        }
        Command::Check { query } => {
            let text = read_all(query.as_ref())?;
            let query: CheckQuery = wire::decode(&text).map_err(|e| anyhow::anyhow!("invalid query: {e}"))?;
            let report = session::check(&query).map_err(|e| anyhow::anyhow!("invalid query: {e}"))?;
            println!("{}", serde_json::to_string_pretty(&report)?);
            Ok(())
        }
    }
}

/// Where `solve` reads epochs from.
enum SolveInput {
    /// JSON lines, from a file or stdin.
    Lines(Option<PathBuf>),
    /// RINEX files, reduced.
    Rinex { obs: PathBuf, nav: PathBuf, reduction: ReductionArgs },
}

fn solve(
    session_path: &PathBuf,
    input: SolveInput,
    format: gnss::output::Format,
    reference_position: Option<Vec<f64>>,
) -> Result<()> {
    let text =
        std::fs::read_to_string(session_path).with_context(|| format!("cannot read {}", session_path.display()))?;
    let mut config: SessionConfig =
        wire::decode(&text).map_err(|e| anyhow::anyhow!("invalid session {}: {e}", session_path.display()))?;
    if reference_position.is_some() {
        config.output.get_or_insert_with(Default::default).reference_position = reference_position;
    }
    let mut session = Session::new(config).map_err(|e| anyhow::anyhow!("invalid session: {}", e.field()))?;
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    let mut writer = FixWriter::new(format);
    out.write_all(writer.start().as_bytes())?;
    // One epoch's refusal, named by `place` (its line) and its path within the epoch.
    let refused = |place: &str, e: SessionError| anyhow::anyhow!("{place}: {} ({})", e.field(), e.code());
    match input {
        SolveInput::Lines(epochs) => {
            for (line_number, line) in open_input(epochs.as_ref())?.lines().enumerate() {
                let line = line.context("cannot read epochs")?;
                if line.trim().is_empty() {
                    continue;
                }
                let epoch: wire::Epoch =
                    wire::decode(&line).map_err(|e| anyhow::anyhow!("line {}: {}", line_number + 1, e))?;
                let fix =
                    session.process_epoch(&epoch).map_err(|e| refused(&format!("line {}", line_number + 1), e))?;
                out.write_all(writer.push(fix).as_bytes())?;
            }
        }
        SolveInput::Rinex { obs, nav, reduction } => {
            // Straight from the reduction to the observer: no round trip through JSON types.
            for epoch in rinex_epochs(&obs, &nav, &reduction)? {
                let fix = session
                    .process_earth_epoch(&epoch.epoch)
                    .map_err(|e| refused(&format!("{} line {}", obs.display(), epoch.line), e))?;
                out.write_all(writer.push(fix).as_bytes())?;
            }
        }
    }
    out.write_all(writer.finish().as_bytes())?;
    out.flush()?;
    Ok(())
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
