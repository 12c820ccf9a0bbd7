//! `riccati-pnt`: the binary. Parses the command line and hands over to the library.

mod cli;

use std::io::IsTerminal;

use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = cli::Cli::parse();
    init_logging(cli.log_format);
    match cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        // The reader went away (`solve … | head -1`): what it wanted was written; stop quietly,
        // as Unix filters do.
        Err(e) if broken_pipe(&e) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("riccati-pnt: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}

/// Logs on stderr, `RUST_LOG` filtering (default `info`): text, coloured only on a terminal,
/// or one JSON object per line.
fn init_logging(format: cli::LogFormat) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr);
    match format {
        cli::LogFormat::Text => builder.with_ansi(std::io::stderr().is_terminal()).init(),
        cli::LogFormat::Json => builder.json().with_ansi(false).with_current_span(false).init(),
    }
}

/// Whether writing to a reader that has gone is what failed (also inside a JSON writer's error).
fn broken_pipe(e: &anyhow::Error) -> bool {
    use std::io::ErrorKind::BrokenPipe;
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == BrokenPipe)
            || c.downcast_ref::<serde_json::Error>().is_some_and(|j| j.io_error_kind() == Some(BrokenPipe))
    })
}

/// `riccati-pnt serve`: run the service until SIGINT/SIGTERM.
fn serve(args: cli::ServeArgs) -> anyhow::Result<()> {
    riccati_pnt::server::serve_until_signal(args.config()?)?;
    Ok(())
}
