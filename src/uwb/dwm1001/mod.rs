//! Qorvo/Decawave DWM1001 (PANS R2) on its UART: shell-mode `lec` CSV lines (`lep` and `les`
//! output tolerated), the binary TLV `dwm_loc_get` response (PANS R2 and the LEAPS RTLS
//! variant), the polling request, and a sans-IO start-up state machine ([`Dwm1001Startup`])
//! that brings a module from any state (TLV mode, idle shell, shell already streaming) to the
//! wanted mode without ever sending the `lec` toggle blindly.
//!
//! TLV responses carry no checksum and no overall length, so a `loc_get` response is only
//! accepted when its complete TLV sequence (`40 01 00`, `41 0d …`, `49|48 L …`) is present and
//! every length agrees with its entry count.
//!
//! One file per concern:
//! - `shell.rs`: `lec`/`lep`/`les` records, [`ShellDecoder`], the line encoders;
//! - `tlv.rs`: `loc_get` responses, [`TlvDecoder`], [`encode_tlv`];
//! - `startup.rs`: [`Dwm1001Startup`], the mode-finding start-up routine;
//! - `link.rs`: [`Dwm1001Link`], start-up plus `loc_get` polling for the reader.
//!
//! The request bytes, buffer bounds and [`Dwm1001Error`] live here, shared by all four.

mod link;
mod shell;
mod startup;
mod tlv;

pub use link::Dwm1001Link;
pub use shell::{
    DistLine, LesEntry, LesLine, ListenerPos, ShellAnchor, ShellDecoder, ShellPosition,
    ShellRecord, encode_dist_line, encode_lep_line, encode_les_line,
};
pub use startup::{Dwm1001Mode, Dwm1001Startup, StartupPhase, StartupTimings};
pub use tlv::{
    LocGet, TagAddrWidth, TlvAnchorRange, TlvDecoder, TlvFrame, TlvPosition, TlvRanging,
    TlvTagRange, encode_tlv,
};

use super::DecodeError;
use super::error::ErrorClass;

/// UART baud rate, bit/s (8N1).
pub const BAUD: u32 = 115_200;
/// Longest shell line kept, bytes.
pub const LINE_CAPACITY: usize = 512;
/// TLV decoder buffer bound, bytes (largest `loc_get` response is 20 + 255 = 275 B).
pub const TLV_BUFFER_CAPACITY: usize = 512;
/// `dwm_loc_get` request; send as one write (the module ends a request after ~763 µs idle).
pub const LOC_GET_REQUEST: [u8; 2] = [0x0C, 0x00];
/// Two Enters in one write: TLV mode → shell (must arrive within 1 s).
pub const ENTER_SHELL: &[u8] = b"\r\r";
/// Shell → TLV mode.
pub const SHELL_QUIT: &[u8] = b"quit\r";
/// Toggles the `lec` CSV stream.
pub const SHELL_LEC: &[u8] = b"lec\r";
/// The shell prompt.
pub const SHELL_PROMPT: &[u8] = b"dwm> ";

/// DWM1001 shell and TLV errors.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Dwm1001Error {
    /// A `DIST`/`POS`/`les` line that does not match its grammar (first 80 chars kept).
    #[error("malformed shell line {line:?}")]
    MalformedLine {
        /// The offending line, truncated.
        line: String,
    },
    /// A shell line longer than [`LINE_CAPACITY`].
    #[error("shell line of {len} B exceeds {LINE_CAPACITY} B")]
    LineTooLong {
        /// Length of the dropped line, bytes.
        len: usize,
    },
    /// A shell line that is not UTF-8.
    #[error("shell line of {len} B is not UTF-8")]
    NotUtf8 {
        /// Line length, bytes.
        len: usize,
    },
    /// A TLV of an unexpected type inside a `loc_get` response.
    #[error("expected TLV type {expected:#04x}, found {found:#04x}")]
    UnexpectedTlv {
        /// Type expected at this position.
        expected: u8,
        /// Type byte found.
        found: u8,
    },
    /// A TLV length that fits no known layout.
    #[error("TLV {tlv_type:#04x} has impossible length {len}")]
    BadTlvLength {
        /// TLV type.
        tlv_type: u8,
        /// Length byte.
        len: u8,
    },
    /// Entry count byte disagrees with the TLV length.
    #[error("TLV {tlv_type:#04x} length {len} contradicts count {count}")]
    CountMismatch {
        /// TLV type.
        tlv_type: u8,
        /// Length byte.
        len: u8,
        /// Count byte.
        count: u8,
    },
}

impl Dwm1001Error {
    /// Counter class.
    pub fn class(&self) -> ErrorClass {
        match self {
            Self::MalformedLine { .. } | Self::NotUtf8 { .. } | Self::UnexpectedTlv { .. } => {
                ErrorClass::Syntax
            }
            Self::LineTooLong { .. } => ErrorClass::Overflow,
            Self::BadTlvLength { .. } | Self::CountMismatch { .. } => ErrorClass::Length,
        }
    }
}

pub(super) fn malformed(line: &str) -> DecodeError {
    Dwm1001Error::MalformedLine {
        line: line.chars().take(80).collect(),
    }
    .into()
}

#[cfg(test)]
pub(super) mod fixtures {
    use crate::uwb::test_support::hex;

    /// §2.2 `lec` example line (without its line end).
    pub(crate) const LEC: &str = "DIST,4,AN0,022E,7.94,8.03,0.00,3.44,AN1,9280,7.95,0.00,0.00,5.68,AN2,DCAE,0.00,8.03,0.00,7.76,AN3,5431,0.00,0.00,0.00,8.73,POS,6.95,5.37,-1.97,52";

    /// §2.3 constructed `loc_get` response: tag with two anchors, 61 B.
    pub(crate) fn loc_get_example() -> Vec<u8> {
        hex(
            "40 01 00 | 41 0d d2 04 00 00 29 09 00 00 37 02 00 00 55 | 49 29 02
             51 11 29 09 00 00 64 00 00 00 00 00 00 00 00 d0 07 00 00 64
             a8 0c ac 0f 00 00 61 88 13 00 00 00 00 00 00 d0 07 00 00 64",
        )
    }
}
