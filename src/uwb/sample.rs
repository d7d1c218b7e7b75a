//! The one range record every protocol is normalised to, and the [`Protocol`] it came from.
//!
//! A leaf: every decoder, the reader and the monitor speak these types, and this file imports
//! nothing of ours but the boundary error in `error.rs`.

use std::fmt;
use std::str::FromStr;
use std::time::Duration;

use super::error::UwbError;

/// A supported tag protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Protocol {
    /// Nooploop LinkTrack NLink (`nlink`).
    Nlink,
    /// DWM1001 shell `lec` stream (`dwm1001-shell`).
    Dwm1001Shell,
    /// DWM1001 TLV `loc_get` polling (`dwm1001-tlv`).
    Dwm1001Tlv,
    /// DW1000-Arduino / TREK1000 text lines (`text`).
    Text,
}

impl Protocol {
    /// All protocols.
    pub const ALL: [Self; 4] = [
        Self::Nlink,
        Self::Dwm1001Shell,
        Self::Dwm1001Tlv,
        Self::Text,
    ];
    const NAMES: &'static str = "nlink, dwm1001-shell, dwm1001-tlv, text";

    /// Canonical name, as accepted by `FromStr`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Nlink => "nlink",
            Self::Dwm1001Shell => "dwm1001-shell",
            Self::Dwm1001Tlv => "dwm1001-tlv",
            Self::Text => "text",
        }
    }

    /// The module's default baud rate, bit/s.
    pub fn default_baud(self) -> u32 {
        match self {
            Self::Nlink => 921_600,
            Self::Dwm1001Shell | Self::Dwm1001Tlv | Self::Text => 115_200,
        }
    }
}

impl fmt::Display for Protocol {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Protocol {
    type Err = UwbError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().replace('_', "-").as_str() {
            "nlink" | "linktrack" | "nooploop" => Ok(Self::Nlink),
            "dwm1001-shell" | "dwm1001" | "lec" => Ok(Self::Dwm1001Shell),
            "dwm1001-tlv" | "tlv" => Ok(Self::Dwm1001Tlv),
            "text" | "dw1000" | "trek1000" => Ok(Self::Text),
            _ => Err(UwbError::UnknownProtocol {
                name: s.to_owned(),
                expected: Self::NAMES,
            }),
        }
    }
}

/// Identifier of the peer a range was measured to: the landmark's anchor id or a neighbour's
/// tag id, as the module reports it (NLink node id, DWM1001 16-bit short address, DW1000
/// short address, TREK1000 anchor index, NLink TagFrame0 anchor slot 0..7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PeerId(pub u32);

impl fmt::Display for PeerId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl std::str::FromStr for PeerId {
    type Err = std::num::ParseIntError;

    /// Decimal, or hexadecimal with a `0x` prefix (DWM1001 / DW1000 addresses).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim();
        match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
            Some(hex) => u32::from_str_radix(hex, 16).map(Self),
            None => s.parse().map(Self),
        }
    }
}

/// NLink role code of the peer (the only protocol that reports one). Peers should be keyed by
/// (role, id) where roles matter; the driver never filters on role.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct NodeRole(pub u8);

impl NodeRole {
    /// Distributed-ranging node.
    pub const NODE: Self = Self(0);
    /// Anchor.
    pub const ANCHOR: Self = Self(1);
    /// Tag.
    pub const TAG: Self = Self(2);
    /// Console.
    pub const CONSOLE: Self = Self(3);
}

/// Link quality reported with a range, when the protocol has any.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SignalQuality {
    /// First-path signal power, dBm.
    pub fp_rssi_dbm: Option<f64>,
    /// Total received power, dBm.
    pub rx_rssi_dbm: Option<f64>,
    /// Module quality factor, percent (0–100).
    pub quality_pct: Option<u8>,
}

/// One validated range measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeSample {
    /// Peer the range was measured to.
    pub peer: PeerId,
    /// Peer role, when the protocol reports one (NLink only).
    pub peer_role: Option<NodeRole>,
    /// Measured range, metres; already checked against [`super::RangeLimits`].
    pub range_m: f64,
    /// Module clock at measurement, milliseconds (wraps at 2^32), when the protocol has one.
    pub module_time_ms: Option<u32>,
    /// Host receive time of the bytes that completed the frame, as passed in by the caller
    /// (duration since an epoch of the caller's choosing).
    pub rx_time: Duration,
    /// Signal quality, when reported.
    pub signal: Option<SignalQuality>,
    /// Protocol the sample was decoded from.
    pub protocol: Protocol,
}

/// A range as decoded, before sanity limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RawRange {
    /// Integer millimetres (may be zero or negative).
    Mm(i64),
    /// Metres as printed by a text protocol.
    Metres(f64),
    /// The protocol's "unavailable" marker (NLink −8388000).
    Marker,
    /// The protocol says this slot has no measurement (e.g. TREK1000 mask bit clear).
    NotMeasured,
}

/// A decoded range with everything but the limit check and host time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawRangeSample {
    /// Peer id.
    pub peer: PeerId,
    /// Peer role, NLink only.
    pub peer_role: Option<NodeRole>,
    /// Range before limits.
    pub range: RawRange,
    /// Module clock, milliseconds.
    pub module_time_ms: Option<u32>,
    /// Signal quality.
    pub signal: Option<SignalQuality>,
}
