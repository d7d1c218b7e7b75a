//! What a command came to, and the one mapping from that to the process's exit code (README
//! "Exit codes"). Commands return; only [`exit_code`] prints the final error line and decides
//! the code.

use std::process::ExitCode;

/// How a command that ran to its end came out.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// It did what it was asked (for `run`: docked and finished, or stopped by a signal).
    Done,
    /// The mission was aborted (geofence, timeouts, a failed engage, a disarm or landing
    /// mid-mission); the reason is printed.
    Aborted(rangedock::vocabulary::period::AbortReason),
    /// It ran, and what it printed is a failure: a replay that differs from the record, a demo
    /// that did not finish docked.
    Failed,
}

/// Why a command stopped early; the message is printed after `error: `.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Error {
    /// An invalid mission, input file or usage, reported before anything is flown.
    Invalid(String),
    /// A failure while running: I/O, the runtime, the simulation, the link or the tag.
    Runtime(String),
}

impl Error {
    /// [`Error::Invalid`] from anything printable.
    pub fn invalid(message: impl std::fmt::Display) -> Self {
        Self::Invalid(message.to_string())
    }

    /// [`Error::Runtime`] from anything printable.
    pub fn runtime(message: impl std::fmt::Display) -> Self {
        Self::Runtime(message.to_string())
    }
}

/// Success.
const EXIT_OK: u8 = 0;
/// A runtime failure.
const EXIT_RUNTIME: u8 = 1;
/// An invalid mission or usage (also clap's code for a usage error).
const EXIT_INVALID: u8 = 2;
/// The mission was aborted.
const EXIT_ABORTED: u8 = 3;

/// The exit code of what a command came to, after printing the final line on stderr.
pub fn exit_code(result: Result<Outcome, Error>) -> ExitCode {
    let code = match result {
        Ok(Outcome::Done) => EXIT_OK,
        Ok(Outcome::Aborted(why)) => {
            eprintln!("mission aborted: {why}");
            EXIT_ABORTED
        }
        Ok(Outcome::Failed) => EXIT_RUNTIME,
        Err(Error::Invalid(message)) => {
            eprintln!("error: {message}");
            EXIT_INVALID
        }
        Err(Error::Runtime(message)) => {
            eprintln!("error: {message}");
            EXIT_RUNTIME
        }
    };
    ExitCode::from(code)
}
