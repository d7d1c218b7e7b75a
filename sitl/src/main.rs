//! `rangedock-sitl`: not implemented yet (see the SITL issue); exits with an error saying so.

use std::process::ExitCode;

fn main() -> ExitCode {
    eprintln!("rangedock-sitl: the SITL stub autopilot is not implemented yet");
    ExitCode::from(1)
}
