//! `riccati-pnt`: the binary. Parses the command line and hands over to the library.

mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    match cli::run(cli::Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("riccati-pnt: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}

/// `serve` arrives with the service (issue: HTTP + WebSocket service).
fn serve(_addr: &str) -> anyhow::Result<()> {
    anyhow::bail!("the `serve` command is not available yet")
}
