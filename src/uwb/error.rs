//! The errors at the bottom of the UWB drivers: the counter class of a decode error and the
//! configuration / transport errors at the module boundary. A leaf: it imports nothing of ours.

/// Coarse class of a decode error, for counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorClass {
    /// Integrity check (sum/tail byte) failed.
    Checksum,
    /// Length or count field contradicts the frame structure.
    Length,
    /// Text that does not match the expected grammar.
    Syntax,
    /// Input that did not fit the bounded buffer.
    Overflow,
}

/// Errors at the module boundary: configuration and transport.
#[derive(Debug, thiserror::Error)]
pub enum UwbError {
    /// `--protocol` / `[uwb] protocol` value not recognised.
    #[error("unknown UWB protocol {name:?} (expected one of {expected})")]
    UnknownProtocol {
        /// The rejected name.
        name: String,
        /// Accepted names.
        expected: &'static str,
    },
    /// Range limits that cannot hold any range.
    #[error("invalid range limits: min {min_m} m, max {max_m} m (need 0 <= min < max, finite)")]
    InvalidLimits {
        /// Requested minimum, metres.
        min_m: f64,
        /// Requested maximum, metres.
        max_m: f64,
    },
    /// `--calibrate-at-m` ended without enough samples from the calibrated peer.
    #[error("calibration: {samples} samples from peer {peer} (need at least {needed})")]
    CalibrationStarved {
        /// The calibrated peer.
        peer: u32,
        /// Samples received from it.
        samples: usize,
        /// Samples needed.
        needed: usize,
    },
    /// Baud rate of zero.
    #[error("invalid baud rate {baud}")]
    InvalidBaud {
        /// The rejected baud rate, bit/s.
        baud: u32,
    },
    /// The serial port could not be opened.
    #[error("cannot open {port}: {source}")]
    Open {
        /// Device path.
        port: String,
        /// Underlying error.
        source: std::io::Error,
    },
    /// Writing to the monitor output failed.
    #[error("output: {0}")]
    Output(#[from] std::io::Error),
    /// The reader thread could not be spawned or panicked.
    #[error("reader thread: {0}")]
    Thread(String),
}
