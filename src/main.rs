//! The `rangedock` command line: parse the arguments, run the command, map what came of it to
//! an exit code. Everything else is in [`cli`].

mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    cli::exit_code(cli::run(cli::Cli::parse()))
}
