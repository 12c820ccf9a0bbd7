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

/// `riccati-pnt serve`: run the service until SIGINT/SIGTERM.
fn serve(args: cli::ServeArgs) -> anyhow::Result<()> {
    riccati_pnt::server::serve_until_signal(args.config()?)?;
    Ok(())
}
