//! `rangedock-sitl`: parse flags, set up logging, run the simulator.

use std::process::ExitCode;

use clap::Parser;
use rangedock_sitl::settings::{Cli, Settings};

fn main() -> ExitCode {
    let cli = Cli::parse();
    let filter = std::env::var("RUST_LOG").unwrap_or_else(|_| "info".to_owned());
    let level = match filter.to_ascii_lowercase().as_str() {
        "trace" => tracing::Level::TRACE,
        "debug" => tracing::Level::DEBUG,
        "warn" => tracing::Level::WARN,
        "error" => tracing::Level::ERROR,
        _ => tracing::Level::INFO,
    };
    tracing_subscriber::fmt()
        .with_max_level(level)
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .init();
    let settings = match Settings::from_cli(cli) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("rangedock-sitl: {e}");
            return ExitCode::from(2);
        }
    };
    match rangedock_sitl::run::run(&settings) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e}");
            eprintln!("rangedock-sitl: {e}");
            ExitCode::from(1)
        }
    }
}
