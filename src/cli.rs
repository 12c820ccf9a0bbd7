//! The command line: thin wrappers over the library, JSON in and out (one object per line
//! for streams). `anyhow` lives here and in `main.rs` only.

use std::io::{BufRead, BufWriter, Read, Write};
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};

use riccati_pnt::session::Session;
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
    /// Run the HTTP + WebSocket service.
    Serve {
        /// Address to listen on.
        #[arg(long, default_value = "127.0.0.1:8080")]
        addr: String,
    },
    /// Run a session over epochs (JSON lines, file or stdin) and print one fix per epoch.
    Solve {
        /// Session object (JSON).
        #[arg(long)]
        session: PathBuf,
        /// Epochs, one JSON object per line; stdin if absent.
        epochs: Option<PathBuf>,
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
        Command::Serve { addr } => crate::serve(&addr),
        Command::Solve { session, epochs } => solve(&session, epochs.as_ref()),
        Command::Simulate { scenario, list, seed, duration_s, rate_hz, sigma_m, clock_bias_m, clock_drift_m_per_s } => {
            if list {
                for name in sim::scenario_names() {
                    println!("{name}");
                }
                return Ok(());
            }
            let name = scenario.unwrap_or_default();
            let mut cfg = ScenarioConfig::default_for(&name)?;
            cfg.seed = seed.unwrap_or(cfg.seed);
            cfg.duration_s = duration_s.unwrap_or(cfg.duration_s);
            cfg.rate_hz = rate_hz.unwrap_or(cfg.rate_hz);
            cfg.range_sigma_m = sigma_m.unwrap_or(cfg.range_sigma_m);
            cfg.clock_bias_m = clock_bias_m.unwrap_or(cfg.clock_bias_m);
            cfg.clock_drift_m_per_s = clock_drift_m_per_s.unwrap_or(cfg.clock_drift_m_per_s);
            simulate(&name, &cfg)
        }
        Command::Check { query } => {
            let text = read_all(query.as_ref())?;
            let query: CheckQuery = wire::decode(&text).map_err(|e| anyhow::anyhow!("invalid query: {e}"))?;
            let report = wire::check(&query).map_err(|e| anyhow::anyhow!("invalid query: {e}"))?;
            println!("{}", serde_json::to_string_pretty(&report)?);
            Ok(())
        }
    }
}

fn solve(session_path: &PathBuf, epochs: Option<&PathBuf>) -> Result<()> {
    let text =
        std::fs::read_to_string(session_path).with_context(|| format!("cannot read {}", session_path.display()))?;
    let config: SessionConfig =
        wire::decode(&text).map_err(|e| anyhow::anyhow!("invalid session {}: {e}", session_path.display()))?;
    let mut session = Session::new(config).map_err(|e| anyhow::anyhow!("invalid session: {}", e.field()))?;
    let input = open_input(epochs)?;
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    for (line_number, line) in input.lines().enumerate() {
        let line = line.context("cannot read epochs")?;
        if line.trim().is_empty() {
            continue;
        }
        let epoch: wire::Epoch = wire::decode(&line).map_err(|e| anyhow::anyhow!("line {}: {}", line_number + 1, e))?;
        let fixes = match session.process_batch(std::slice::from_ref(&epoch)) {
            Ok(f) => f,
            Err(e) => {
                let mut field = e.field().clone();
                field.path = field.path.replacen("epochs[0]", "", 1).trim_start_matches('.').to_string();
                bail!("line {}: {} ({})", line_number + 1, field, e.code());
            }
        };
        for fix in fixes {
            serde_json::to_writer(&mut out, &fix)?;
            out.write_all(b"\n")?;
        }
    }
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
                emit(wire::Epoch::from_core(&e.epoch, Some(truth(&e.truth))))?;
            }
        }
        _ => {
            for e in sim::simulate_3d(name, cfg)? {
                emit(wire::Epoch::from_core(&e.epoch, Some(truth(&e.truth))))?;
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
    }
}
