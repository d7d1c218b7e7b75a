//! Qorvo/Decawave DWM1001 (PANS R2) on its UART: shell-mode `lec` CSV lines (`lep` and `les`
//! output tolerated), the binary TLV `dwm_loc_get` response (PANS R2 and the LEAPS RTLS
//! variant), the polling request, and a sans-IO start-up state machine ([`Dwm1001Startup`])
//! that brings a module from any state (TLV mode, idle shell, shell already streaming) to the
//! wanted mode without ever sending the `lec` toggle blindly.
//!
//! TLV responses carry no checksum and no overall length, so a `loc_get` response is only
//! accepted when its complete TLV sequence (`40 01 00`, `41 0d …`, `49|48 L …`) is present and
//! every length agrees with its entry count.

use std::fmt::Write as _;
use std::time::Duration;

use super::sample::{PeerId, RawRange, RawRangeSample, SignalQuality};
use super::wire::{ByteBuffer, Cursor, Line, LineBuffer};
use super::{DecodeError, ErrorClass, FrameDecoder};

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

const TLV_RET: u8 = 0x40;
const TLV_POS: u8 = 0x41;
const TLV_ANCHOR_DIST: u8 = 0x48;
const TLV_TAG_DIST: u8 = 0x49;
/// Highest documented TLV error code (5 = operation not permitted).
const MAX_ERR_CODE: u8 = 5;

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

fn malformed(line: &str) -> DecodeError {
    Dwm1001Error::MalformedLine {
        line: line.chars().take(80).collect(),
    }
    .into()
}

// ------------------------------------------------------------------------------------------
// Shell mode
// ------------------------------------------------------------------------------------------

/// Position printed by the shell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShellPosition {
    /// x, y, z, metres.
    pub pos_m: [f64; 3],
    /// Quality factor, percent.
    pub qf_pct: u8,
}

/// One `AN<i>,<addr>,x,y,z,dist` entry of a `DIST` line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShellAnchor {
    /// Entry index in the line (not the anchor id).
    pub index: u8,
    /// Anchor 16-bit UWB short address.
    pub addr: u16,
    /// Anchor position as configured, metres.
    pub anchor_pos_m: [f64; 3],
    /// Measured distance, metres (1 cm resolution).
    pub distance_m: f64,
}

/// A `lec` line: `DIST,n,AN0,…[,POS,x,y,z,qf]`.
#[derive(Debug, Clone, PartialEq)]
pub struct DistLine {
    /// Entry count declared in the line.
    pub declared: u8,
    /// Entries that matched the strict per-entry pattern.
    pub anchors: Vec<ShellAnchor>,
    /// Tag position, when computed.
    pub position: Option<ShellPosition>,
    /// Tokens that belonged to no valid entry (corrupted, "convoluted" lines).
    pub corrupted_tokens: usize,
}

/// One `ADDR[x,y,z]=dist` entry of an `les` line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LesEntry {
    /// Anchor short address.
    pub addr: u16,
    /// Anchor position, metres.
    pub anchor_pos_m: [f64; 3],
    /// Distance, metres.
    pub distance_m: f64,
}

/// An `les` line.
#[derive(Debug, Clone, PartialEq)]
pub struct LesLine {
    /// Anchor entries.
    pub entries: Vec<LesEntry>,
    /// Location-engine time, µs.
    pub le_us: Option<u32>,
    /// Position estimate.
    pub estimate: Option<ShellPosition>,
    /// Tokens that matched nothing.
    pub corrupted_tokens: usize,
}

/// A listener/bridge `lep` line: `POS,<index>,<label>,x,y,z,qf,<extra>`.
#[derive(Debug, Clone, PartialEq)]
pub struct ListenerPos {
    /// Tag index on the listener.
    pub index: u32,
    /// Tag label.
    pub label: String,
    /// Tag position.
    pub position: ShellPosition,
    /// Trailing field, kept verbatim.
    pub extra: String,
}

/// A decoded shell line.
#[derive(Debug, Clone, PartialEq)]
pub enum ShellRecord {
    /// `lec` output.
    Dist(DistLine),
    /// `lep` output on a tag.
    Pos(ShellPosition),
    /// `lep` output on a listener.
    ListenerPos(ListenerPos),
    /// `les` output.
    Les(LesLine),
}

impl ShellRecord {
    /// Appends this record's ranges (before limits).
    pub fn raw_ranges(&self, out: &mut Vec<RawRangeSample>) {
        let sample = |addr: u16, distance_m: f64| RawRangeSample {
            peer: PeerId(u32::from(addr)),
            peer_role: None,
            range: RawRange::Metres(distance_m),
            module_time_ms: None,
            signal: None,
        };
        match self {
            Self::Dist(d) => out.extend(d.anchors.iter().map(|a| sample(a.addr, a.distance_m))),
            Self::Les(l) => out.extend(l.entries.iter().map(|e| sample(e.addr, e.distance_m))),
            Self::Pos(_) | Self::ListenerPos(_) => {}
        }
    }
}

/// Strict decimal: optional `-`, digits, optional `.digits` (no exponents, `inf`, `nan`).
fn decimal(s: &str) -> Option<f64> {
    let digits = s.strip_prefix('-').unwrap_or(s);
    let (int, frac) = digits.split_once('.').unwrap_or((digits, "0"));
    let ok = |p: &str| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit());
    if ok(int) && ok(frac) {
        s.parse().ok()
    } else {
        None
    }
}

fn hex16(s: &str) -> Option<u16> {
    if s.len() == 4 && s.bytes().all(|b| b.is_ascii_hexdigit()) {
        u16::from_str_radix(s, 16).ok()
    } else {
        None
    }
}

fn xyz(t: &[&str]) -> Option<[f64; 3]> {
    match t {
        [x, y, z] => Some([decimal(x)?, decimal(y)?, decimal(z)?]),
        _ => None,
    }
}

fn position(t: &[&str]) -> Option<ShellPosition> {
    match t {
        [x, y, z, qf] => Some(ShellPosition {
            pos_m: [decimal(x)?, decimal(y)?, decimal(z)?],
            qf_pct: qf.parse().ok()?,
        }),
        _ => None,
    }
}

fn anchor_entry(t: &[&str]) -> Option<ShellAnchor> {
    match t {
        [an, addr, x, y, z, d] => Some(ShellAnchor {
            index: an.strip_prefix("AN")?.parse().ok()?,
            addr: hex16(addr)?,
            anchor_pos_m: xyz(&[x, y, z])?,
            distance_m: decimal(d)?,
        }),
        _ => None,
    }
}

fn parse_dist(line: &str, tokens: &[&str]) -> Result<DistLine, DecodeError> {
    let declared: u8 = tokens
        .get(1)
        .and_then(|t| t.parse().ok())
        .ok_or_else(|| malformed(line))?;
    let mut d = DistLine {
        declared,
        anchors: Vec::new(),
        position: None,
        corrupted_tokens: 0,
    };
    let mut i = 2usize;
    // Walk entries by pattern, never by position, so one cut entry costs only itself.
    while let Some(tok) = tokens.get(i) {
        if tok.starts_with("AN")
            && let Some(a) = tokens.get(i..i.saturating_add(6)).and_then(anchor_entry)
        {
            d.anchors.push(a);
            i = i.saturating_add(6);
        } else if *tok == "POS"
            && d.position.is_none()
            && let Some(p) = tokens
                .get(i.saturating_add(1)..i.saturating_add(5))
                .and_then(position)
        {
            d.position = Some(p);
            i = i.saturating_add(5);
        } else {
            d.corrupted_tokens = d.corrupted_tokens.saturating_add(1);
            i = i.saturating_add(1);
        }
    }
    if d.anchors.is_empty() && d.position.is_none() && (declared > 0 || d.corrupted_tokens > 0) {
        return Err(malformed(line));
    }
    Ok(d)
}

fn parse_pos(line: &str, tokens: &[&str]) -> Result<ShellRecord, DecodeError> {
    match tokens {
        [_, rest @ ..] if rest.len() == 4 => position(rest).map(ShellRecord::Pos),
        [_, index, label, x, y, z, qf, extra] => (|| {
            Some(ShellRecord::ListenerPos(ListenerPos {
                index: index.parse().ok()?,
                label: (*label).to_owned(),
                position: position(&[x, y, z, qf])?,
                extra: (*extra).to_owned(),
            }))
        })(),
        _ => None,
    }
    .ok_or_else(|| malformed(line))
}

/// `ADDR[x,y,z]=d`, `le_us=N`, `est[x,y,z,qf]`.
fn parse_les(line: &str) -> Result<LesLine, DecodeError> {
    let mut l = LesLine {
        entries: Vec::new(),
        le_us: None,
        estimate: None,
        corrupted_tokens: 0,
    };
    for tok in line.split_whitespace() {
        if let Some(v) = tok.strip_prefix("le_us=") {
            l.le_us = v.parse().ok();
            if l.le_us.is_none() {
                l.corrupted_tokens = l.corrupted_tokens.saturating_add(1);
            }
            continue;
        }
        if let Some(inner) = tok.strip_prefix("est[").and_then(|t| t.strip_suffix(']')) {
            let parts: Vec<&str> = inner.split(',').collect();
            l.estimate = position(&parts);
            if l.estimate.is_none() {
                l.corrupted_tokens = l.corrupted_tokens.saturating_add(1);
            }
            continue;
        }
        let entry = (|| {
            let (addr, rest) = tok.split_once('[')?;
            let (pos, dist) = rest.split_once("]=")?;
            let parts: Vec<&str> = pos.split(',').collect();
            Some(LesEntry {
                addr: hex16(addr)?,
                anchor_pos_m: xyz(&parts)?,
                distance_m: decimal(dist)?,
            })
        })();
        match entry {
            Some(e) => l.entries.push(e),
            None => l.corrupted_tokens = l.corrupted_tokens.saturating_add(1),
        }
    }
    if l.entries.is_empty() && l.estimate.is_none() {
        return Err(malformed(line));
    }
    Ok(l)
}

/// `None` for lines that are not location output (prompt, echo, `si` output…).
fn parse_shell_line(bytes: &[u8]) -> Option<Result<ShellRecord, DecodeError>> {
    let Ok(line) = std::str::from_utf8(bytes) else {
        return Some(Err(Dwm1001Error::NotUtf8 { len: bytes.len() }.into()));
    };
    let mut line = line.trim();
    // The prompt is not newline-terminated, so it prefixes the next line.
    while let Some(rest) = line.strip_prefix("dwm>") {
        line = rest.trim_start();
    }
    let tokens: Vec<&str> = line.split(',').map(str::trim).collect();
    match tokens.first() {
        Some(&"DIST") => Some(parse_dist(line, &tokens).map(ShellRecord::Dist)),
        Some(&"POS") => Some(parse_pos(line, &tokens)),
        _ if line.contains("le_us=") || line.contains("]=") => {
            Some(parse_les(line).map(ShellRecord::Les))
        }
        _ => None,
    }
}

/// Streaming decoder for shell output.
#[derive(Debug, Clone)]
pub struct ShellDecoder {
    lines: LineBuffer,
    ignored_lines: u64,
}

impl Default for ShellDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl ShellDecoder {
    /// Decoder with a [`LINE_CAPACITY`] line bound.
    pub fn new() -> Self {
        Self {
            lines: LineBuffer::new(LINE_CAPACITY),
            ignored_lines: 0,
        }
    }

    /// Lines that were not location output (echo, prompt, other commands).
    pub fn ignored_lines(&self) -> u64 {
        self.ignored_lines
    }
}

impl FrameDecoder for ShellDecoder {
    type Frame = ShellRecord;

    fn push(&mut self, bytes: &[u8]) -> usize {
        self.lines.push(bytes)
    }

    fn next_frame(&mut self) -> Option<Result<ShellRecord, DecodeError>> {
        loop {
            match self.lines.next_line(parse_shell_line)? {
                Line::Parsed(Some(r)) => return Some(r),
                Line::Parsed(None) => self.ignored_lines = self.ignored_lines.saturating_add(1),
                Line::TooLong { len } => {
                    return Some(Err(Dwm1001Error::LineTooLong { len }.into()));
                }
            }
        }
    }

    fn buffered_len(&self) -> usize {
        self.lines.len()
    }

    fn buffer_capacity(&self) -> usize {
        self.lines.cap()
    }

    fn bytes_skipped(&self) -> u64 {
        0
    }
}

fn put_xyz(s: &mut String, p: &[f64; 3]) {
    let _ = write!(s, "{:.2},{:.2},{:.2}", p[0], p[1], p[2]);
}

/// Encodes a `lec` line as the firmware prints it (2 decimals, uppercase hex, CRLF).
pub fn encode_dist_line(d: &DistLine) -> String {
    let mut s = format!("DIST,{}", d.declared);
    for a in &d.anchors {
        let _ = write!(s, ",AN{},{:04X},", a.index, a.addr);
        put_xyz(&mut s, &a.anchor_pos_m);
        let _ = write!(s, ",{:.2}", a.distance_m);
    }
    if let Some(p) = &d.position {
        s.push_str(",POS,");
        put_xyz(&mut s, &p.pos_m);
        let _ = write!(s, ",{}", p.qf_pct);
    }
    s.push_str("\r\n");
    s
}

/// Encodes a tag `lep` line.
pub fn encode_lep_line(p: &ShellPosition) -> String {
    let mut s = String::from("POS,");
    put_xyz(&mut s, &p.pos_m);
    let _ = write!(s, ",{}\r\n", p.qf_pct);
    s
}

/// Encodes an `les` line.
pub fn encode_les_line(l: &LesLine) -> String {
    let mut parts: Vec<String> = l
        .entries
        .iter()
        .map(|e| {
            let mut s = format!("{:04X}[", e.addr);
            put_xyz(&mut s, &e.anchor_pos_m);
            let _ = write!(s, "]={:.2}", e.distance_m);
            s
        })
        .collect();
    if let Some(us) = l.le_us {
        parts.push(format!("le_us={us}"));
    }
    if let Some(p) = &l.estimate {
        let mut s = String::from("est[");
        put_xyz(&mut s, &p.pos_m);
        let _ = write!(s, ",{}]", p.qf_pct);
        parts.push(s);
    }
    let mut s = parts.join(" ");
    s.push_str("\r\n");
    s
}

// ------------------------------------------------------------------------------------------
// TLV mode
// ------------------------------------------------------------------------------------------

/// Position TLV value (13 B).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TlvPosition {
    /// x, mm.
    pub x_mm: i32,
    /// y, mm.
    pub y_mm: i32,
    /// z, mm.
    pub z_mm: i32,
    /// Quality factor, percent (0 = no fix).
    pub qf_pct: u8,
}

/// One anchor entry of a tag's `0x49` TLV.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TlvAnchorRange {
    /// Anchor short address.
    pub addr: u16,
    /// Distance, mm.
    pub distance_mm: u32,
    /// Distance quality factor, percent.
    pub dist_qf_pct: u8,
    /// Anchor position.
    pub anchor_pos: TlvPosition,
}

/// Address width of `0x48` (anchor-side) entries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TagAddrWidth {
    /// 2-byte short address (7-byte entries).
    Short,
    /// 8-byte address, as in Decawave's host API (13-byte entries).
    Long,
}

/// One tag entry of an anchor's `0x48` TLV.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TlvTagRange {
    /// Tag address (2 or 8 bytes on the wire).
    pub addr: u64,
    /// Distance, mm.
    pub distance_mm: u32,
    /// Quality factor, percent.
    pub qf_pct: u8,
}

/// The ranging TLV of a `loc_get` response.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TlvRanging {
    /// PANS R2 tag: `49`, L = 1 + 20·n.
    Tag(Vec<TlvAnchorRange>),
    /// LEAPS RTLS tag: `49`, L = 6 + 20·n, entries {anchor position, addr, distance, qf}.
    Leaps {
        /// Module timestamp (ms or µs: the vendor documentation contradicts itself).
        timestamp: u32,
        /// Flags, bit 0 = is moving.
        flags: u8,
        /// Anchor entries.
        anchors: Vec<TlvAnchorRange>,
    },
    /// Anchor: `48`, L = 1 + 13·n or 1 + 7·n.
    Anchor {
        /// Entry address width.
        width: TagAddrWidth,
        /// Tag entries.
        tags: Vec<TlvTagRange>,
    },
}

/// A complete `dwm_loc_get` response.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LocGet {
    /// Module's own position.
    pub position: TlvPosition,
    /// Ranges.
    pub ranging: TlvRanging,
}

/// A TLV-mode response.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TlvFrame {
    /// `loc_get` response.
    LocGet(LocGet),
    /// `40 01 <code>` with a non-zero code: the module refused a request (1 = unknown command,
    /// e.g. text sent in TLV mode; 2 internal; 3 invalid parameter; 4 busy; 5 not permitted).
    Refused {
        /// Error code.
        code: u8,
    },
}

impl TlvFrame {
    /// Appends this frame's ranges (before limits).
    pub fn raw_ranges(&self, out: &mut Vec<RawRangeSample>) {
        let sample = |peer: u32, distance_mm: u32, qf: u8| RawRangeSample {
            peer: PeerId(peer),
            peer_role: None,
            range: RawRange::Mm(i64::from(distance_mm)),
            module_time_ms: None,
            signal: Some(SignalQuality {
                quality_pct: Some(qf),
                ..SignalQuality::default()
            }),
        };
        let Self::LocGet(l) = self else { return };
        match &l.ranging {
            TlvRanging::Tag(a) | TlvRanging::Leaps { anchors: a, .. } => out.extend(
                a.iter()
                    .map(|a| sample(u32::from(a.addr), a.distance_mm, a.dist_qf_pct)),
            ),
            // PeerId keeps the low 32 bits of a long address.
            TlvRanging::Anchor { tags, .. } => out.extend(
                tags.iter()
                    .map(|t| sample(t.addr as u32, t.distance_mm, t.qf_pct)),
            ),
        }
    }
}

enum TlvCandidate {
    NotCandidate,
    NeedMore,
    Reject(Dwm1001Error),
    Complete(TlvFrame, usize),
}

fn tlv_position(c: &mut Cursor<'_>) -> Option<TlvPosition> {
    Some(TlvPosition {
        x_mm: c.i32()?,
        y_mm: c.i32()?,
        z_mm: c.i32()?,
        qf_pct: c.u8()?,
    })
}

/// Layout of the ranging TLV, decided from its length and count byte.
enum RangingLayout {
    Tag,
    Leaps,
    Anchor(TagAddrWidth),
}

fn ranging_layout(
    t: u8,
    len: u8,
    value: &[u8],
) -> Result<Option<(RangingLayout, u8)>, Dwm1001Error> {
    let l = usize::from(len);
    let bad = Dwm1001Error::BadTlvLength { tlv_type: t, len };
    let mismatch = |count| Dwm1001Error::CountMismatch {
        tlv_type: t,
        len,
        count,
    };
    if t == TLV_TAG_DIST {
        if l >= 1 && (l - 1) % 20 == 0 {
            let Some(&n) = value.first() else {
                return Ok(None);
            };
            return if usize::from(n) == (l - 1) / 20 {
                Ok(Some((RangingLayout::Tag, n)))
            } else {
                Err(mismatch(n))
            };
        }
        if l >= 6 && (l - 6) % 20 == 0 {
            let Some(&n) = value.get(5) else {
                return Ok(None);
            };
            return if usize::from(n) == (l - 6) / 20 {
                Ok(Some((RangingLayout::Leaps, n)))
            } else {
                Err(mismatch(n))
            };
        }
        return Err(bad);
    }
    // 0x48: per-entry size from (L − 1) / n, accepting 13 (8-byte address) or 7 (2-byte).
    if l == 0 {
        return Err(bad);
    }
    let Some(&n) = value.first() else {
        return Ok(None);
    };
    if n == 0 {
        return if l == 1 {
            Ok(Some((RangingLayout::Anchor(TagAddrWidth::Short), 0)))
        } else {
            Err(mismatch(0))
        };
    }
    let body = l - 1;
    let n_us = usize::from(n);
    if body % n_us != 0 {
        return Err(mismatch(n));
    }
    match body / n_us {
        13 => Ok(Some((RangingLayout::Anchor(TagAddrWidth::Long), n))),
        7 => Ok(Some((RangingLayout::Anchor(TagAddrWidth::Short), n))),
        _ => Err(mismatch(n)),
    }
}

fn anchor_range_r2(c: &mut Cursor<'_>) -> Option<TlvAnchorRange> {
    Some(TlvAnchorRange {
        addr: c.u16()?,
        distance_mm: c.u32()?,
        dist_qf_pct: c.u8()?,
        anchor_pos: tlv_position(c)?,
    })
}

fn anchor_range_leaps(c: &mut Cursor<'_>) -> Option<TlvAnchorRange> {
    let anchor_pos = tlv_position(c)?;
    Some(TlvAnchorRange {
        addr: c.u16()?,
        distance_mm: c.u32()?,
        dist_qf_pct: c.u8()?,
        anchor_pos,
    })
}

fn decode_ranging(layout: &RangingLayout, n: u8, value: &[u8]) -> Option<TlvRanging> {
    let mut c = Cursor::new(value);
    Some(match layout {
        RangingLayout::Tag => {
            c.u8()?;
            TlvRanging::Tag(
                (0..n)
                    .map(|_| anchor_range_r2(&mut c))
                    .collect::<Option<_>>()?,
            )
        }
        RangingLayout::Leaps => {
            let timestamp = c.u32()?;
            let flags = c.u8()?;
            c.u8()?;
            let anchors = (0..n)
                .map(|_| anchor_range_leaps(&mut c))
                .collect::<Option<_>>()?;
            TlvRanging::Leaps {
                timestamp,
                flags,
                anchors,
            }
        }
        RangingLayout::Anchor(width) => {
            c.u8()?;
            let tags = (0..n)
                .map(|_| {
                    Some(TlvTagRange {
                        addr: match width {
                            TagAddrWidth::Long => c.u64()?,
                            TagAddrWidth::Short => u64::from(c.u16()?),
                        },
                        distance_mm: c.u32()?,
                        qf_pct: c.u8()?,
                    })
                })
                .collect::<Option<_>>()?;
            TlvRanging::Anchor {
                width: *width,
                tags,
            }
        }
    })
}

fn inspect_tlv(d: &[u8]) -> TlvCandidate {
    use TlvCandidate::*;
    let at = |i: usize| d.get(i).copied();
    match (at(0), at(1), at(2)) {
        (Some(TLV_RET), None, _) | (Some(TLV_RET), Some(1), None) => return NeedMore,
        (Some(TLV_RET), Some(1), Some(code)) if code <= MAX_ERR_CODE => {
            if code != 0 {
                return Complete(TlvFrame::Refused { code }, 3);
            }
        }
        _ => return NotCandidate,
    }
    let expect = |i: usize, expected: u8| match at(i) {
        None => Some(NeedMore),
        Some(found) if found != expected => {
            Some(Reject(Dwm1001Error::UnexpectedTlv { expected, found }))
        }
        Some(_) => None,
    };
    if let Some(r) = expect(3, TLV_POS) {
        return r;
    }
    match at(4) {
        None => return NeedMore,
        Some(13) => {}
        Some(len) => {
            return Reject(Dwm1001Error::BadTlvLength {
                tlv_type: TLV_POS,
                len,
            });
        }
    }
    let (t, len) = match (at(18), at(19)) {
        (None, _) => return NeedMore,
        (Some(t), _) if t != TLV_TAG_DIST && t != TLV_ANCHOR_DIST => {
            return Reject(Dwm1001Error::UnexpectedTlv {
                expected: TLV_TAG_DIST,
                found: t,
            });
        }
        (Some(_), None) => return NeedMore,
        (Some(t), Some(len)) => (t, len),
    };
    let value_end = 20usize.saturating_add(usize::from(len));
    let value_so_far = d.get(20..value_end.min(d.len())).unwrap_or(&[]);
    let (layout, n) = match ranging_layout(t, len, value_so_far) {
        Err(e) => return Reject(e),
        Ok(None) => return NeedMore,
        Ok(Some(x)) => x,
    };
    let Some(value) = d.get(20..value_end) else {
        return NeedMore;
    };
    let position = d.get(5..18).and_then(|p| tlv_position(&mut Cursor::new(p)));
    match (position, decode_ranging(&layout, n, value)) {
        (Some(position), Some(ranging)) => {
            Complete(TlvFrame::LocGet(LocGet { position, ranging }), value_end)
        }
        _ => Reject(Dwm1001Error::BadTlvLength { tlv_type: t, len }),
    }
}

/// Streaming decoder for TLV-mode responses.
#[derive(Debug, Clone)]
pub struct TlvDecoder {
    buf: ByteBuffer,
    skipped: u64,
}

impl Default for TlvDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl TlvDecoder {
    /// Decoder with a [`TLV_BUFFER_CAPACITY`] buffer.
    pub fn new() -> Self {
        Self {
            buf: ByteBuffer::new(TLV_BUFFER_CAPACITY),
            skipped: 0,
        }
    }

    fn skip(&mut self, n: usize) {
        self.buf.consume(n);
        self.skipped = self.skipped.saturating_add(n as u64);
    }
}

impl FrameDecoder for TlvDecoder {
    type Frame = TlvFrame;

    fn push(&mut self, bytes: &[u8]) -> usize {
        self.buf.push(bytes)
    }

    fn next_frame(&mut self) -> Option<Result<TlvFrame, DecodeError>> {
        loop {
            let data = self.buf.data();
            match data.iter().position(|b| *b == TLV_RET) {
                None => {
                    let n = data.len();
                    self.skip(n);
                    return None;
                }
                Some(0) => {}
                Some(n) => {
                    self.skip(n);
                    continue;
                }
            }
            match inspect_tlv(data) {
                TlvCandidate::NotCandidate => self.skip(1),
                TlvCandidate::NeedMore => return None,
                TlvCandidate::Reject(e) => {
                    self.buf.consume(1);
                    return Some(Err(e.into()));
                }
                TlvCandidate::Complete(frame, len) => {
                    self.buf.consume(len);
                    return Some(Ok(frame));
                }
            }
        }
    }

    fn buffered_len(&self) -> usize {
        self.buf.len()
    }

    fn buffer_capacity(&self) -> usize {
        self.buf.cap()
    }

    fn bytes_skipped(&self) -> u64 {
        self.skipped
    }
}

fn put_tlv_position(out: &mut Vec<u8>, p: &TlvPosition) {
    for v in [p.x_mm, p.y_mm, p.z_mm] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.push(p.qf_pct);
}

/// Encodes a TLV response byte-exactly. Entry lists longer than fit a 255-byte TLV are cut.
pub fn encode_tlv(frame: &TlvFrame) -> Vec<u8> {
    let l = match frame {
        TlvFrame::Refused { code } => return vec![TLV_RET, 1, *code],
        TlvFrame::LocGet(l) => l,
    };
    let mut out = vec![TLV_RET, 1, 0, TLV_POS, 13];
    put_tlv_position(&mut out, &l.position);
    let mut value = Vec::new();
    let t = match &l.ranging {
        TlvRanging::Tag(a) => {
            let a = a.get(..a.len().min(12)).unwrap_or(&[]);
            value.push(a.len() as u8);
            for e in a {
                value.extend_from_slice(&e.addr.to_le_bytes());
                value.extend_from_slice(&e.distance_mm.to_le_bytes());
                value.push(e.dist_qf_pct);
                put_tlv_position(&mut value, &e.anchor_pos);
            }
            TLV_TAG_DIST
        }
        TlvRanging::Leaps {
            timestamp,
            flags,
            anchors,
        } => {
            let a = anchors.get(..anchors.len().min(12)).unwrap_or(&[]);
            value.extend_from_slice(&timestamp.to_le_bytes());
            value.push(*flags);
            value.push(a.len() as u8);
            for e in a {
                put_tlv_position(&mut value, &e.anchor_pos);
                value.extend_from_slice(&e.addr.to_le_bytes());
                value.extend_from_slice(&e.distance_mm.to_le_bytes());
                value.push(e.dist_qf_pct);
            }
            TLV_TAG_DIST
        }
        TlvRanging::Anchor { width, tags } => {
            let max = match width {
                TagAddrWidth::Long => 19,
                TagAddrWidth::Short => 36,
            };
            let tags = tags.get(..tags.len().min(max)).unwrap_or(&[]);
            value.push(tags.len() as u8);
            for e in tags {
                match width {
                    TagAddrWidth::Long => value.extend_from_slice(&e.addr.to_le_bytes()),
                    TagAddrWidth::Short => value.extend_from_slice(&(e.addr as u16).to_le_bytes()),
                }
                value.extend_from_slice(&e.distance_mm.to_le_bytes());
                value.push(e.qf_pct);
            }
            TLV_ANCHOR_DIST
        }
    };
    out.push(t);
    out.push(u8::try_from(value.len()).unwrap_or(u8::MAX));
    out.extend(value);
    out
}

// ------------------------------------------------------------------------------------------
// Start-up
// ------------------------------------------------------------------------------------------

/// Mode the driver wants the module in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dwm1001Mode {
    /// Shell with the `lec` stream on.
    ShellStream,
    /// TLV (generic) mode, polled with [`LOC_GET_REQUEST`].
    TlvPolling,
}

/// Where the start-up routine is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StartupPhase {
    /// Listening without writing, to see whether CSV is already flowing.
    Listening,
    /// Sent `quit`, waiting for the module to switch to TLV mode.
    LeavingShell,
    /// Sent `loc_get`, waiting for a TLV reply.
    Probing,
    /// Sent a lone `\r` to clear a half-typed shell line (answered `40 01 01` in TLV mode).
    ClearingLine,
    /// Sent two Enters, waiting for the shell prompt.
    EnteringShell,
    /// Sent `lec`, waiting for `DIST` lines.
    StartingStream,
    /// The module is in the wanted mode.
    Ready,
    /// Gave up after [`StartupTimings::max_attempts`].
    Failed,
}

/// Start-up timing, from the module's documented behaviour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartupTimings {
    /// Initial silent listening window (≥ one update period at 1 Hz).
    pub listen: Duration,
    /// Wait for a TLV reply (host API: up to 1000 ms for the first byte).
    pub reply: Duration,
    /// Gap after a lone `\r` before anything else (> 1 s, so the module never sees a
    /// double Enter).
    pub lone_enter_gap: Duration,
    /// Wait after `quit` or for the prompt.
    pub settle: Duration,
    /// Wait for the first `DIST` line after `lec`.
    pub stream_wait: Duration,
    /// Attempts before [`StartupPhase::Failed`].
    pub max_attempts: u8,
}

impl Default for StartupTimings {
    fn default() -> Self {
        Self {
            listen: Duration::from_millis(1500),
            reply: Duration::from_millis(1000),
            lone_enter_gap: Duration::from_millis(1200),
            settle: Duration::from_millis(500),
            stream_wait: Duration::from_millis(2500),
            max_attempts: 4,
        }
    }
}

/// What has been seen since the last phase change.
#[derive(Debug, Clone, Copy, Default)]
struct Seen {
    shell_records: bool,
    prompt: bool,
    tlv: bool,
}

/// Sans-IO start-up routine. Feed received bytes with [`Self::on_bytes`]; call
/// [`Self::poll`] regularly (e.g. after every read timeout) and write what it returns as one
/// write. `now` is any monotonic time chosen by the caller.
///
/// TLV target: listen → (CSV seen: `quit`) → `loc_get` probe → on no reply, a lone `\r` (TLV
/// mode answers `40 01 01`), > 1 s gap, `quit`, probe again.
/// Shell target: listen → (CSV seen: ready) → `\r\r` → prompt → `lec` → `DIST` seen; if no
/// `DIST` arrives, `lec` is sent again, since the first one may have switched off a stream
/// too slow to be seen while listening.
#[derive(Debug, Clone)]
pub struct Dwm1001Startup {
    target: Dwm1001Mode,
    phase: StartupPhase,
    deadline: Duration,
    attempts: u8,
    timings: StartupTimings,
    seen: Seen,
    shell: ShellDecoder,
    tlv: TlvDecoder,
    prompt_tail: Vec<u8>,
    pending: Option<&'static [u8]>,
}

impl Dwm1001Startup {
    /// Starts listening at `now`.
    pub fn new(target: Dwm1001Mode, now: Duration, timings: StartupTimings) -> Self {
        Self {
            target,
            phase: StartupPhase::Listening,
            deadline: now.saturating_add(timings.listen),
            attempts: 0,
            timings,
            seen: Seen::default(),
            shell: ShellDecoder::new(),
            tlv: TlvDecoder::new(),
            prompt_tail: Vec::with_capacity(8),
            pending: None,
        }
    }

    /// Current phase.
    pub fn phase(&self) -> StartupPhase {
        self.phase
    }

    /// Target mode.
    pub fn target(&self) -> Dwm1001Mode {
        self.target
    }

    /// Feeds received bytes.
    pub fn on_bytes(&mut self, bytes: &[u8], now: Duration) {
        for &b in bytes {
            // Keep the last few bytes so a prompt split across reads is still found.
            if self.prompt_tail.len() >= 4 {
                self.prompt_tail.remove(0);
            }
            self.prompt_tail.push(b);
            if self.prompt_tail.as_slice() == b"dwm>" {
                self.seen.prompt = true;
            }
        }
        let seen = &mut self.seen;
        super::decode_all(&mut self.shell, bytes, |r| {
            if r.is_ok() {
                seen.shell_records = true;
            }
        });
        super::decode_all(&mut self.tlv, bytes, |r| {
            if r.is_ok() {
                seen.tlv = true;
            }
        });
        self.advance(now);
    }

    /// Advances on time; returns bytes to write now, if any.
    pub fn poll(&mut self, now: Duration) -> Option<&'static [u8]> {
        self.advance(now);
        self.pending.take()
    }

    fn go(
        &mut self,
        phase: StartupPhase,
        now: Duration,
        wait: Duration,
        write: Option<&'static [u8]>,
    ) {
        self.phase = phase;
        self.deadline = now.saturating_add(wait);
        self.seen = Seen::default();
        if write.is_some() {
            self.pending = write;
        }
    }

    fn retry_or_fail(&mut self) -> bool {
        self.attempts = self.attempts.saturating_add(1);
        if self.attempts >= self.timings.max_attempts {
            self.phase = StartupPhase::Failed;
            self.pending = None;
            return false;
        }
        true
    }

    fn advance(&mut self, now: Duration) {
        use StartupPhase::*;
        let t = self.timings;
        let expired = now >= self.deadline;
        let probe: &'static [u8] = &LOC_GET_REQUEST;
        match (self.target, self.phase) {
            (_, Ready | Failed) => {}
            (Dwm1001Mode::TlvPolling, _) if self.seen.tlv && self.phase != Listening => {
                self.phase = Ready;
            }
            (Dwm1001Mode::TlvPolling, Listening) if expired => {
                if self.seen.shell_records || self.seen.prompt {
                    self.go(LeavingShell, now, t.settle, Some(SHELL_QUIT));
                } else {
                    self.go(Probing, now, t.reply, Some(probe));
                }
            }
            (Dwm1001Mode::TlvPolling, LeavingShell) if expired => {
                self.go(Probing, now, t.reply, Some(probe));
            }
            (Dwm1001Mode::TlvPolling, Probing) if expired && self.retry_or_fail() => {
                self.go(ClearingLine, now, t.lone_enter_gap, Some(b"\r"));
            }
            (Dwm1001Mode::TlvPolling, ClearingLine) if expired => {
                self.go(LeavingShell, now, t.settle, Some(SHELL_QUIT));
            }
            (Dwm1001Mode::ShellStream, _) if self.seen.shell_records => {
                self.phase = Ready;
            }
            (Dwm1001Mode::ShellStream, Listening) if expired => {
                self.go(
                    EnteringShell,
                    now,
                    t.settle.saturating_add(t.reply),
                    Some(ENTER_SHELL),
                );
            }
            (Dwm1001Mode::ShellStream, EnteringShell) if self.seen.prompt => {
                self.go(StartingStream, now, t.stream_wait, Some(SHELL_LEC));
            }
            (Dwm1001Mode::ShellStream, EnteringShell) if expired && self.retry_or_fail() => {
                self.go(
                    EnteringShell,
                    now,
                    t.settle.saturating_add(t.reply),
                    Some(ENTER_SHELL),
                );
            }
            (Dwm1001Mode::ShellStream, StartingStream) if expired && self.retry_or_fail() => {
                self.go(StartingStream, now, t.stream_wait, Some(SHELL_LEC));
            }
            _ => {}
        }
    }
}

/// Sans-IO link driver for the reader: runs [`Dwm1001Startup`], then (TLV target) schedules
/// `loc_get` polls, and restarts the start-up when valid frames stop arriving.
#[derive(Debug, Clone)]
pub struct Dwm1001Link {
    target: Dwm1001Mode,
    timings: StartupTimings,
    startup: Option<Dwm1001Startup>,
    /// Poll period, TLV target.
    poll_period: Duration,
    /// Silence after which the start-up is run again.
    silence_restart: Duration,
    next_poll: Duration,
    last_valid: Duration,
    last_phase: Option<StartupPhase>,
}

impl Dwm1001Link {
    /// Default poll period: the PANS R2 maximum update rate, 10 Hz.
    pub const DEFAULT_POLL_PERIOD: Duration = Duration::from_millis(100);
    /// Default silence before re-running the start-up.
    pub const DEFAULT_SILENCE_RESTART: Duration = Duration::from_secs(5);

    /// New link driver, starting up at `now`.
    pub fn new(target: Dwm1001Mode, now: Duration) -> Self {
        let timings = StartupTimings::default();
        Self {
            target,
            timings,
            startup: Some(Dwm1001Startup::new(target, now, timings)),
            poll_period: Self::DEFAULT_POLL_PERIOD,
            silence_restart: Self::DEFAULT_SILENCE_RESTART,
            next_poll: now,
            last_valid: now,
            last_phase: None,
        }
    }

    /// True once the module is in the wanted mode; until then received bytes belong to the
    /// start-up routine (feed them with [`Self::on_bytes`]) and should not be decoded.
    pub fn is_ready(&self) -> bool {
        self.startup.is_none()
    }

    /// Feeds received bytes during start-up.
    pub fn on_bytes(&mut self, bytes: &[u8], now: Duration) {
        if let Some(s) = &mut self.startup {
            s.on_bytes(bytes, now);
            if s.phase() == StartupPhase::Ready {
                self.startup = None;
                self.last_valid = now;
                self.next_poll = now;
            }
        }
    }

    /// Reports that a valid frame was decoded (keeps the link from restarting).
    pub fn on_valid_frame(&mut self, now: Duration) {
        self.last_valid = now;
    }

    /// Phase change since the last call, for reporting (each change reported once).
    pub fn take_phase_change(&mut self) -> Option<StartupPhase> {
        let phase = self
            .startup
            .as_ref()
            .map_or(StartupPhase::Ready, Dwm1001Startup::phase);
        if self.last_phase == Some(phase) {
            return None;
        }
        self.last_phase = Some(phase);
        Some(phase)
    }

    /// Bytes to write now, if any.
    pub fn poll_transmit(&mut self, now: Duration) -> Option<&'static [u8]> {
        match &mut self.startup {
            Some(s) => {
                let out = s.poll(now);
                match s.phase() {
                    StartupPhase::Ready => {
                        self.startup = None;
                        self.last_valid = now;
                        self.next_poll = now;
                    }
                    StartupPhase::Failed => {
                        // Start over: the module may have been power-cycled meanwhile.
                        self.startup = Some(Dwm1001Startup::new(self.target, now, self.timings));
                    }
                    _ => {}
                }
                out
            }
            None => {
                if now.saturating_sub(self.last_valid) > self.silence_restart {
                    self.startup = Some(Dwm1001Startup::new(self.target, now, self.timings));
                    return None;
                }
                if self.target == Dwm1001Mode::TlvPolling && now >= self.next_poll {
                    self.next_poll = now.saturating_add(self.poll_period);
                    return Some(&LOC_GET_REQUEST);
                }
                None
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::uwb::test_support::{
        Rng, assert_same_at_every_chunk_size, decode_bytes, hex, mutate,
    };
    use proptest::prelude::*;

    const LEC: &str = "DIST,4,AN0,022E,7.94,8.03,0.00,3.44,AN1,9280,7.95,0.00,0.00,5.68,AN2,DCAE,0.00,8.03,0.00,7.76,AN3,5431,0.00,0.00,0.00,8.73,POS,6.95,5.37,-1.97,52";
    const LES: &str =
        "022E[7.94,8.03,0.00]=3.38 9280[7.95,0.00,0.00]=5.49 le_us=3082 est[6.97,5.17,-1.77,53]";

    /// §2.3 constructed `loc_get` response: tag with two anchors, 61 B.
    fn loc_get_example() -> Vec<u8> {
        hex(
            "40 01 00 | 41 0d d2 04 00 00 29 09 00 00 37 02 00 00 55 | 49 29 02
             51 11 29 09 00 00 64 00 00 00 00 00 00 00 00 d0 07 00 00 64
             a8 0c ac 0f 00 00 61 88 13 00 00 00 00 00 00 d0 07 00 00 64",
        )
    }

    fn shell(s: &str) -> Vec<Result<ShellRecord, DecodeError>> {
        decode_bytes(&mut ShellDecoder::new(), s.as_bytes())
    }

    fn tlv(b: &[u8]) -> Vec<Result<TlvFrame, DecodeError>> {
        decode_bytes(&mut TlvDecoder::new(), b)
    }

    #[test]
    fn lec_example_decodes_to_documented_values() {
        let out = shell(&format!("{LEC}\r\n"));
        let [Ok(ShellRecord::Dist(d))] = out.as_slice() else {
            panic!("{out:?}");
        };
        assert_eq!(d.declared, 4);
        let got: Vec<_> = d
            .anchors
            .iter()
            .map(|a| (a.index, a.addr, a.distance_m))
            .collect();
        assert_eq!(
            got,
            vec![
                (0, 0x022E, 3.44),
                (1, 0x9280, 5.68),
                (2, 0xDCAE, 7.76),
                (3, 0x5431, 8.73)
            ]
        );
        assert_eq!(d.anchors[0].anchor_pos_m, [7.94, 8.03, 0.00]);
        assert_eq!(
            d.position,
            Some(ShellPosition {
                pos_m: [6.95, 5.37, -1.97],
                qf_pct: 52
            })
        );
        assert_eq!(d.corrupted_tokens, 0);
        assert_eq!(encode_dist_line(d), format!("{LEC}\r\n"));
    }

    #[test]
    fn lep_and_les_lines_are_tolerated() {
        let out = shell(&format!(
            "POS,7.10,5.24,-2.03,53\nPOS,1,TEST1,1.23,4.56,7.89,20,86\n{LES}\n"
        ));
        assert_eq!(
            out[0],
            Ok(ShellRecord::Pos(ShellPosition {
                pos_m: [7.10, 5.24, -2.03],
                qf_pct: 53
            }))
        );
        let Ok(ShellRecord::ListenerPos(l)) = &out[1] else {
            panic!("{out:?}")
        };
        assert_eq!(
            (
                l.index,
                l.label.as_str(),
                l.position.qf_pct,
                l.extra.as_str()
            ),
            (1, "TEST1", 20, "86")
        );
        let Ok(ShellRecord::Les(les)) = &out[2] else {
            panic!("{out:?}")
        };
        assert_eq!(les.entries.len(), 2);
        assert_eq!(
            (les.entries[1].addr, les.entries[1].distance_m),
            (0x9280, 5.49)
        );
        assert_eq!(les.le_us, Some(3082));
        assert_eq!(les.estimate.map(|e| e.qf_pct), Some(53));
        assert_eq!(encode_les_line(les), format!("{LES}\r\n"));
    }

    #[test]
    fn corrupted_lec_line_keeps_its_good_entries() {
        // Entry AN1 cut and restarted, as seen at high update rates.
        let line = "DIST,2,AN0,022E,7.94,8.03,0.00,3.44,AN1,92,AN1,9280,7.95,0.00,0.00,5.68\n";
        let out = shell(line);
        let [Ok(ShellRecord::Dist(d))] = out.as_slice() else {
            panic!("{out:?}")
        };
        assert_eq!(d.anchors.len(), 2);
        assert_eq!(d.anchors[1].distance_m, 5.68);
        assert_eq!(d.corrupted_tokens, 2);
    }

    #[test]
    fn prompt_echo_and_other_output_are_ignored() {
        let mut d = ShellDecoder::new();
        let text = format!("dwm> lec\r\ndwm> {LEC}\r\nupd_rate_norm=1\r\n\r\n");
        let out = decode_bytes(&mut d, text.as_bytes());
        assert_eq!(out.len(), 1);
        assert!(matches!(out[0], Ok(ShellRecord::Dist(_))));
        assert_eq!(d.ignored_lines(), 3);
    }

    #[test]
    fn malformed_dist_line_is_an_error_and_next_line_decodes() {
        let out = shell(&format!("DIST,4,AN0,zz\nDIST,x\n{LEC}\n"));
        assert!(matches!(
            out[0],
            Err(DecodeError::Dwm1001(Dwm1001Error::MalformedLine { .. }))
        ));
        assert!(matches!(
            out[1],
            Err(DecodeError::Dwm1001(Dwm1001Error::MalformedLine { .. }))
        ));
        assert!(matches!(out[2], Ok(ShellRecord::Dist(_))));
    }

    #[test]
    fn drops_line_longer_than_buffer() {
        let long = "DIST,".repeat(200);
        let out = shell(&format!("{long}\n{LEC}\n"));
        assert!(matches!(
            out[0],
            Err(DecodeError::Dwm1001(Dwm1001Error::LineTooLong {
                len: 1000
            }))
        ));
        assert!(matches!(out[1], Ok(ShellRecord::Dist(_))));
        assert_eq!(out.len(), 2);
    }

    #[test]
    fn shell_stream_decodes_identically_at_every_chunk_size() {
        let s = format!("{LEC}\r\ngarbage\r\nPOS,7.10,5.24,-2.03,53\r\n{LES}\r\n{LEC}\n");
        assert_eq!(shell(&s).len(), 4);
        assert_same_at_every_chunk_size(ShellDecoder::new, s.as_bytes());
    }

    #[test]
    fn loc_get_example_decodes_to_documented_values() {
        let out = tlv(&loc_get_example());
        let [Ok(TlvFrame::LocGet(l))] = out.as_slice() else {
            panic!("{out:?}")
        };
        assert_eq!(
            l.position,
            TlvPosition {
                x_mm: 1234,
                y_mm: 2345,
                z_mm: 567,
                qf_pct: 85
            }
        );
        let TlvRanging::Tag(a) = &l.ranging else {
            panic!("{l:?}")
        };
        assert_eq!(
            a,
            &vec![
                TlvAnchorRange {
                    addr: 0x1151,
                    distance_mm: 2345,
                    dist_qf_pct: 100,
                    anchor_pos: TlvPosition {
                        x_mm: 0,
                        y_mm: 0,
                        z_mm: 2000,
                        qf_pct: 100
                    },
                },
                TlvAnchorRange {
                    addr: 0x0CA8,
                    distance_mm: 4012,
                    dist_qf_pct: 97,
                    anchor_pos: TlvPosition {
                        x_mm: 5000,
                        y_mm: 0,
                        z_mm: 2000,
                        qf_pct: 100
                    },
                },
            ]
        );
        assert_eq!(encode_tlv(&TlvFrame::LocGet(l.clone())), loc_get_example());
    }

    #[test]
    fn four_anchor_response_is_101_bytes() {
        let a = TlvAnchorRange {
            addr: 1,
            distance_mm: 1000,
            dist_qf_pct: 90,
            anchor_pos: TlvPosition::default(),
        };
        let f = TlvFrame::LocGet(LocGet {
            position: TlvPosition::default(),
            ranging: TlvRanging::Tag(vec![a; 4]),
        });
        assert_eq!(encode_tlv(&f).len(), 101);
    }

    #[test]
    fn text_answered_in_tlv_mode_is_a_refusal() {
        let out = tlv(&hex("40 01 01"));
        assert_eq!(out, vec![Ok(TlvFrame::Refused { code: 1 })]);
    }

    #[test]
    fn leaps_and_anchor_side_layouts_round_trip() {
        let a = TlvAnchorRange {
            addr: 0xBEEF,
            distance_mm: 7_000,
            dist_qf_pct: 80,
            anchor_pos: TlvPosition {
                x_mm: 1,
                y_mm: -2,
                z_mm: 3,
                qf_pct: 4,
            },
        };
        let frames = vec![
            TlvFrame::LocGet(LocGet {
                position: TlvPosition::default(),
                ranging: TlvRanging::Leaps {
                    timestamp: 99,
                    flags: 1,
                    anchors: vec![a; 4],
                },
            }),
            TlvFrame::LocGet(LocGet {
                position: TlvPosition::default(),
                ranging: TlvRanging::Anchor {
                    width: TagAddrWidth::Long,
                    tags: vec![
                        TlvTagRange {
                            addr: 0x0102_0304_0506_0708,
                            distance_mm: 5,
                            qf_pct: 6
                        };
                        3
                    ],
                },
            }),
            TlvFrame::LocGet(LocGet {
                position: TlvPosition::default(),
                ranging: TlvRanging::Anchor {
                    width: TagAddrWidth::Short,
                    tags: vec![
                        TlvTagRange {
                            addr: 0x0708,
                            distance_mm: 5,
                            qf_pct: 6
                        };
                        2
                    ],
                },
            }),
            TlvFrame::LocGet(LocGet {
                position: TlvPosition::default(),
                ranging: TlvRanging::Tag(vec![]),
            }),
        ];
        let bytes: Vec<u8> = frames.iter().flat_map(encode_tlv).collect();
        assert_eq!(bytes[18..20], [0x49, 0x56]); // LEAPS example: 4 anchors → L = 0x56
        let out: Vec<_> = tlv(&bytes).into_iter().map(Result::unwrap).collect();
        assert_eq!(out, frames);
    }

    #[test]
    fn tlv_garbage_truncation_and_bad_lengths_recover() {
        let good = loc_get_example();
        let mut s = hex("40 40 01 07 00 ff 40 01 00 41 0c 40 01 00 41 0d 00");
        s.extend(&good[..40]); // truncated response
        s.extend(&good);
        let mut bad_count = good.clone();
        bad_count[20] = 3; // count says 3, length says 2
        s.extend(&bad_count);
        s.extend(&good);
        let out = tlv(&s);
        let oks: Vec<_> = out.iter().filter(|r| r.is_ok()).collect();
        assert_eq!(oks.len(), 2, "{out:?}");
        assert!(out.iter().any(|r| matches!(
            r,
            Err(DecodeError::Dwm1001(Dwm1001Error::CountMismatch { .. }))
        )));
        assert!(out.iter().any(|r| matches!(
            r,
            Err(DecodeError::Dwm1001(Dwm1001Error::BadTlvLength {
                tlv_type: 0x41,
                len: 12
            }))
        )));
    }

    #[test]
    fn tlv_stream_decodes_identically_at_every_chunk_size() {
        let mut s = loc_get_example();
        s.extend(hex("40 01 01 00 ff"));
        s.extend(loc_get_example());
        assert_same_at_every_chunk_size(TlvDecoder::new, &s);
    }

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    /// Drives a start-up against a scripted module; returns the writes and the final phase.
    fn run_startup(
        target: Dwm1001Mode,
        mut module: impl FnMut(&[u8]) -> Vec<u8>,
        initial: &[u8],
    ) -> (Vec<Vec<u8>>, StartupPhase) {
        let mut s = Dwm1001Startup::new(target, ms(0), StartupTimings::default());
        let mut writes = Vec::new();
        s.on_bytes(initial, ms(10));
        for t in (0..20_000).step_by(50) {
            if let Some(w) = s.poll(ms(t)) {
                writes.push(w.to_vec());
                let reply = module(w);
                s.on_bytes(&reply, ms(t + 5));
            }
            if matches!(s.phase(), StartupPhase::Ready | StartupPhase::Failed) {
                break;
            }
        }
        (writes, s.phase())
    }

    #[test]
    fn tlv_startup_in_tlv_mode_needs_one_probe() {
        let (w, phase) = run_startup(Dwm1001Mode::TlvPolling, |_| loc_get_example(), b"");
        assert_eq!(phase, StartupPhase::Ready);
        assert_eq!(w, vec![LOC_GET_REQUEST.to_vec()]);
    }

    #[test]
    fn tlv_startup_leaves_a_streaming_shell_with_quit() {
        let mut in_shell = true;
        let module = |w: &[u8]| {
            if w == SHELL_QUIT {
                in_shell = false;
                return b"quit\r\n".to_vec();
            }
            if in_shell {
                b"dwm> ".to_vec()
            } else {
                loc_get_example()
            }
        };
        let (w, phase) = run_startup(
            Dwm1001Mode::TlvPolling,
            module,
            format!("{LEC}\r\n").as_bytes(),
        );
        assert_eq!(phase, StartupPhase::Ready);
        assert_eq!(w, vec![SHELL_QUIT.to_vec(), LOC_GET_REQUEST.to_vec()]);
    }

    #[test]
    fn tlv_startup_recovers_an_idle_shell_without_double_enter() {
        let mut in_shell = true;
        let module = |w: &[u8]| {
            if w == SHELL_QUIT {
                in_shell = false;
                return Vec::new();
            }
            if in_shell {
                b"\r\ndwm> ".to_vec()
            } else {
                loc_get_example()
            }
        };
        let (w, phase) = run_startup(Dwm1001Mode::TlvPolling, module, b"");
        assert_eq!(phase, StartupPhase::Ready);
        assert_eq!(
            w,
            vec![
                LOC_GET_REQUEST.to_vec(),
                b"\r".to_vec(),
                SHELL_QUIT.to_vec(),
                LOC_GET_REQUEST.to_vec()
            ]
        );
        assert!(w.iter().all(|w| w.as_slice() != ENTER_SHELL));
    }

    #[test]
    fn tlv_startup_gives_up_on_a_silent_port() {
        let (w, phase) = run_startup(Dwm1001Mode::TlvPolling, |_| Vec::new(), b"");
        assert_eq!(phase, StartupPhase::Failed);
        assert!(w.len() <= 4 * 3);
    }

    #[test]
    fn shell_startup_accepts_a_stream_already_running_without_writing() {
        let (w, phase) = run_startup(
            Dwm1001Mode::ShellStream,
            |_| Vec::new(),
            format!("{LEC}\n").as_bytes(),
        );
        assert_eq!(phase, StartupPhase::Ready);
        assert!(w.is_empty());
    }

    #[test]
    fn shell_startup_from_tlv_mode_enters_shell_then_starts_lec() {
        let module = |w: &[u8]| match w {
            ENTER_SHELL => b"\r\n\r\ndwm> ".to_vec(),
            SHELL_LEC => format!("lec\r\n{LEC}\r\n").into_bytes(),
            _ => Vec::new(),
        };
        let (w, phase) = run_startup(Dwm1001Mode::ShellStream, module, b"");
        assert_eq!(phase, StartupPhase::Ready);
        assert_eq!(w, vec![ENTER_SHELL.to_vec(), SHELL_LEC.to_vec()]);
    }

    #[test]
    fn link_polls_at_its_period_once_ready() {
        let mut l = Dwm1001Link::new(Dwm1001Mode::TlvPolling, ms(0));
        let mut polls = 0;
        for t in (0..3000).step_by(10) {
            if let Some(w) = l.poll_transmit(ms(t)) {
                if l.is_ready() {
                    polls += 1;
                    l.on_valid_frame(ms(t));
                } else {
                    l.on_bytes(&loc_get_example(), ms(t + 1));
                }
                assert_eq!(w, LOC_GET_REQUEST);
            }
        }
        // Ready at 1.5 s, then 10 Hz for 1.5 s.
        assert!((14..=16).contains(&polls), "{polls}");
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 100_000, max_shrink_iters: 200, ..ProptestConfig::default() })]

        #[test]
        fn shell_random_and_mutated_input_never_panics(seed in any::<u64>()) {
            let mut rng = Rng::new(seed);
            let random = rng.bytes(700, b"\n\r,DIST[]=AN.-0");
            let muts = rng.mutations(6);
            let mut d = ShellDecoder::new();
            let _ = decode_bytes(&mut d, &random);
            let line = format!("{LEC}\r\n{LES}\n");
            let _ = decode_bytes(&mut d, &mutate(line.as_bytes(), &muts));
            prop_assert!(d.buffered_len() <= d.buffer_capacity());
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 50_000, max_shrink_iters: 200, ..ProptestConfig::default() })]

        #[test]
        fn tlv_random_and_mutated_input_never_panics(seed in any::<u64>()) {
            let mut rng = Rng::new(seed);
            let random = rng.bytes(300, &[0x40, 0x01, 0x00, 0x41, 0x0d, 0x49, 0x48, 0x15]);
            let muts = rng.mutations(6);
            let mut d = TlvDecoder::new();
            let _ = decode_bytes(&mut d, &random);
            let _ = decode_bytes(&mut d, &mutate(&loc_get_example(), &muts));
            prop_assert!(d.buffered_len() <= d.buffer_capacity());
        }

        #[test]
        fn mutated_tlv_is_followed_by_a_recovered_response(seed in any::<u64>()) {
            let muts = Rng::new(seed).mutations(6);
            let good = loc_get_example();
            let mut s = mutate(&good, &muts);
            s.extend(&good);
            s.extend([0u8; TLV_BUFFER_CAPACITY]);
            let out = tlv(&s);
            let want = tlv(&good).remove(0).unwrap();
            // No checksum: a mutated prefix may be accepted as a different response, and may
            // then overlap the good one; otherwise the good response must come out last.
            let other_accepted = out.iter().any(|r| matches!(r, Ok(f) if *f != want));
            prop_assert!(other_accepted || out.last() == Some(&Ok(want)), "{:?}", out);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 2_000, ..ProptestConfig::default() })]

        #[test]
        fn dist_lines_round_trip(
            anchors in prop::collection::vec((any::<u16>(), -99_999i32..99_999, 0i32..99_999), 0..5),
            pos in proptest::option::of((-9_999i32..9_999, 0u8..=100)),
        ) {
            let d = DistLine {
                declared: anchors.len() as u8,
                anchors: anchors.iter().enumerate().map(|(i, (addr, p_cm, d_cm))| ShellAnchor {
                    index: i as u8,
                    addr: *addr,
                    anchor_pos_m: [f64::from(*p_cm) / 100.0, 0.0, 1.5],
                    distance_m: f64::from(*d_cm) / 100.0,
                }).collect(),
                position: pos.map(|(p, qf)| ShellPosition { pos_m: [f64::from(p) / 100.0, 1.0, -1.0], qf_pct: qf }),
                corrupted_tokens: 0,
            };
            let text = encode_dist_line(&d);
            let out = shell(&text);
            if d.anchors.is_empty() && d.position.is_none() {
                prop_assert_eq!(out, vec![Ok(ShellRecord::Dist(d))]);
            } else {
                let [Ok(ShellRecord::Dist(got))] = out.as_slice() else { panic!("{out:?}") };
                prop_assert_eq!(encode_dist_line(got), text);
            }
        }
    }
}
