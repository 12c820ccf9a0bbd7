//! The command line: thin wrappers over the library, JSON in and out (one object per line
//! for streams). `anyhow` lives here and in `main.rs` only.

use std::io::{BufRead, BufWriter, Read, Write};
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};

use riccati_pnt::gnss::{self, output::FixWriter};
use riccati_pnt::server::{self, auth::Token, limits};
use riccati_pnt::session::{self, Session, SessionError};
use riccati_pnt::sim::{self, ScenarioConfig};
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
        /// Epochs, one JSON object per line; stdin if absent (and no --rinex-obs or --rtcm).
        #[arg(conflicts_with_all = ["rinex_obs", "rtcm"])]
        epochs: Option<PathBuf>,
        /// A RINEX observation file (2.10-4.xx, or Compact RINEX 1.0/3.0; gzipped or not) instead
        /// of epochs; needs --rinex-nav.
        #[arg(long, requires = "rinex_nav")]
        rinex_obs: Option<PathBuf>,
        /// The RINEX navigation file (broadcast ephemerides; gzipped or not) for --rinex-obs.
        #[arg(long, requires = "rinex_obs")]
        rinex_nav: Option<PathBuf>,
        /// An RTCM 3 stream (MSM4-7, 1002/1004, ephemerides 1019/1042/1044/1045/1046) from a file,
        /// or `-` for stdin (`str2str -in ... | riccati-pnt solve --rtcm -`), reduced as the
        /// service reduces it: the session's `gnss` options if it has `"input": "gnss"`, else
        /// --systems and --mask-deg. Fixes are written as they come.
        #[arg(long, conflicts_with = "rinex_obs")]
        rtcm: Option<PathBuf>,
        /// A RINEX navigation file (gzipped or not) to seed the ephemerides of --rtcm (a stream
        /// may carry none, or start without them); it also dates the stream.
        #[arg(long, requires = "rtcm")]
        rtcm_nav: Option<PathBuf>,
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
    // An epoch left with no satellite (none with an ephemeris, all below the mask) gives no
    // fix; the service drops it too (`no_ephemeris`, `no_satellites`).
    let (epochs, empty): (Vec<_>, Vec<_>) = reduced.epochs.into_iter().partition(|e| !e.epoch.satellites.is_empty());
    for e in &empty {
        tracing::warn!("{}: line {}: epoch dropped: no satellite left after the reduction", obs.display(), e.line);
    }
    Ok(epochs)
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
}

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
        };
        let admin_token = std::env::var(server::ADMIN_TOKEN_ENV).ok().filter(|t| !t.is_empty()).map(Token::from_secret);
        Ok(server::Config { addr: self.addr.clone(), limits, admin_token })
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
        Command::Solve {
            session,
            epochs,
            rinex_obs,
            rinex_nav,
            rtcm,
            rtcm_nav,
            reduction,
            format,
            reference_position,
        } => {
            let input = match (rinex_obs, rinex_nav, rtcm) {
                (Some(obs), Some(nav), _) => SolveInput::Rinex { obs, nav, reduction },
                (_, _, Some(stream)) => SolveInput::Rtcm { stream, nav: rtcm_nav, reduction },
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
    /// An RTCM 3 stream (a file or `-`), with optional RINEX navigation data.
    Rtcm { stream: PathBuf, nav: Option<PathBuf>, reduction: ReductionArgs },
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
    if let SolveInput::Rtcm { reduction, .. } = &input
        && config.input == wire::Input::Epochs
    {
        // The service's GNSS input, with the reduction flags as its options.
        let options = reduction.options()?;
        config.input = wire::Input::Gnss;
        config.gnss = Some(wire::GnssInputConfig {
            systems: Some(options.systems.iter().map(|s| s.letter().to_string()).collect()),
            elevation_mask_deg: Some(options.elevation_mask_deg),
            ..Default::default()
        });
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
        SolveInput::Rtcm { stream, nav, .. } => solve_rtcm(&mut session, &stream, nav.as_ref(), &mut writer, &mut out)?,
    }
    out.write_all(writer.finish().as_bytes())?;
    out.flush()?;
    Ok(())
}

/// `solve --rtcm`: the stream through the session's GNSS input chunk by chunk, as it arrives;
/// every fix written (and flushed, unless stdout is a file) as soon as its epoch is complete.
fn solve_rtcm(
    session: &mut Session,
    stream: &PathBuf,
    nav: Option<&PathBuf>,
    writer: &mut FixWriter,
    out: &mut impl Write,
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
    let flush_each = !stdout_is_a_file();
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
        for fix in outcome.reply.fixes {
            out.write_all(writer.push(fix).as_bytes())?;
            if flush_each {
                out.flush()?;
            }
        }
        if n == 0 {
            return Ok(());
        }
    }
}

/// Whether stdout is a regular file (then fixes are buffered; a pipe or a terminal gets each
/// fix at once).
fn stdout_is_a_file() -> bool {
    #[cfg(unix)]
    {
        use std::os::fd::AsFd;
        std::io::stdout()
            .as_fd()
            .try_clone_to_owned()
            .ok()
            .and_then(|fd| std::fs::File::from(fd).metadata().ok())
            .is_some_and(|m| m.is_file())
    }
    #[cfg(not(unix))]
    {
        false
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
