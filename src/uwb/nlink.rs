//! Nooploop LinkTrack NLink protocol: NodeFrame2 (`55 04`), NodeFrame3 (`55 05`) and
//! TagFrame0 (`55 01`) are decoded; every other LinkTrack frame (AnchorFrame0, NodeFrame0/1/4/5/6,
//! AOA NodeFrame0, Setting Frame0) is validated and reported as [`NlinkFrame::Other`]; bytes of
//! other Nooploop products (TOFSense `0x57`, IoT `0x6A`) are skipped byte by byte.
//!
//! Integrity is an 8-bit sum that passes one random candidate in 256, and `0x55` is common in
//! payloads, so every length is checked against the frame's own grammar (block size and node
//! count byte) as soon as those bytes are in, and any rejection restarts the search at the
//! byte after the rejected header, never after the claimed length.

use super::ErrorClass;
use super::sample::{NodeRole, PeerId, RawRange, RawRangeSample, SignalQuality};
use super::scan::{BinaryDecoder, BinaryFormat, Candidate};
use super::wire::{Cursor, put_i24, sum8};

/// First byte of every LinkTrack frame except Setting Frame0.
pub const HEADER: u8 = 0x55;
/// First byte of Setting Frame0 (`54 00`).
pub const SETTING_HEADER: u8 = 0x54;
/// Longest frame accepted, bytes (also ArduPilot's sanity limit).
pub const MAX_FRAME_LEN: usize = 4096;
/// Decoder buffer bound, bytes: two maximal frames, so a 4 KiB read always fits beside a
/// pending partial frame.
pub const BUFFER_CAPACITY: usize = 2 * MAX_FRAME_LEN;
/// TagFrame0 and Setting Frame0 size, bytes.
pub const TAG_FRAME0_LEN: usize = 128;
/// AnchorFrame0 size, bytes.
pub const ANCHOR_FRAME0_LEN: usize = 896;
/// AnchorFrame0 tail byte (its only integrity check).
pub const ANCHOR_FRAME0_TAIL: u8 = 0xEE;
/// Distance value meaning "unavailable" (ArduPilot's `NOOPLOOP_INVALID_VAL`), mm.
pub const INVALID_MARKER_MM: i32 = -8_388_000;

/// NodeFrame2 bytes before the node blocks.
const NF2_HEAD: usize = 119;
const NF2_BLOCK: usize = 13;
const NF3_HEAD: usize = 21;
const NF3_BLOCK: usize = 7;

/// Frame type, from the function mark (and header byte for Setting Frame0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NlinkFrameKind {
    /// `55 00`, fixed 896 B, tail `0xEE`.
    AnchorFrame0,
    /// `55 01`, fixed 128 B.
    TagFrame0,
    /// `55 02`, data transmission, `u8` ids.
    NodeFrame0,
    /// `55 03`, node positions.
    NodeFrame1,
    /// `55 04`, own state plus per-node ranges with timestamps.
    NodeFrame2,
    /// `55 05`, compact per-node ranges.
    NodeFrame3,
    /// `55 06`, anchor view of tags.
    NodeFrame4,
    /// `55 07`, LinkTrack AOA ranges plus angle.
    AoaNodeFrame0,
    /// `55 08`, like NodeFrame3 with `u32` ids.
    NodeFrame5,
    /// `55 09`, like NodeFrame0 with `u32` ids.
    NodeFrame6,
    /// `54 00`, fixed 128 B settings frame.
    SettingFrame0,
}

impl NlinkFrameKind {
    /// Kind for a header byte and function mark, if it is a LinkTrack frame.
    pub fn from_header(header: u8, mark: u8) -> Option<Self> {
        use NlinkFrameKind::*;
        match (header, mark) {
            (HEADER, 0x00) => Some(AnchorFrame0),
            (HEADER, 0x01) => Some(TagFrame0),
            (HEADER, 0x02) => Some(NodeFrame0),
            (HEADER, 0x03) => Some(NodeFrame1),
            (HEADER, 0x04) => Some(NodeFrame2),
            (HEADER, 0x05) => Some(NodeFrame3),
            (HEADER, 0x06) => Some(NodeFrame4),
            (HEADER, 0x07) => Some(AoaNodeFrame0),
            (HEADER, 0x08) => Some(NodeFrame5),
            (HEADER, 0x09) => Some(NodeFrame6),
            (SETTING_HEADER, 0x00) => Some(SettingFrame0),
            _ => None,
        }
    }

    /// Function mark byte.
    pub fn mark(self) -> u8 {
        use NlinkFrameKind::*;
        match self {
            AnchorFrame0 | SettingFrame0 => 0x00,
            TagFrame0 => 0x01,
            NodeFrame0 => 0x02,
            NodeFrame1 => 0x03,
            NodeFrame2 => 0x04,
            NodeFrame3 => 0x05,
            NodeFrame4 => 0x06,
            AoaNodeFrame0 => 0x07,
            NodeFrame5 => 0x08,
            NodeFrame6 => 0x09,
        }
    }

    fn framing(self) -> Framing {
        use NlinkFrameKind::*;
        let counted = |head: usize, block: usize, count_at: usize| Framing::Counted {
            head,
            block,
            count_at,
        };
        match self {
            AnchorFrame0 => Framing::Fixed(ANCHOR_FRAME0_LEN),
            TagFrame0 | SettingFrame0 => Framing::Fixed(TAG_FRAME0_LEN),
            NodeFrame2 => counted(NF2_HEAD, NF2_BLOCK, 118),
            NodeFrame3 => counted(NF3_HEAD, NF3_BLOCK, 20),
            AoaNodeFrame0 => counted(21, 11, 20),
            NodeFrame5 => counted(24, 10, 23),
            NodeFrame1 => counted(27, 14, 26),
            NodeFrame4 => Framing::Walked,
            // Data payloads: role, id, u16 data length, data — only the length bounds apply.
            NodeFrame0 | NodeFrame6 => Framing::Payload,
        }
    }
}

/// How a frame's length is determined and validated.
enum Framing {
    /// Fixed size, no length field.
    Fixed(usize),
    /// Length field, then `head` bytes, `N` blocks of `block` bytes, checksum; `N` at `count_at`.
    Counted {
        head: usize,
        block: usize,
        count_at: usize,
    },
    /// NodeFrame4: variable-stride tag blocks, checked by walking them.
    Walked,
    /// Length field only.
    Payload,
}

/// NLink framing and integrity errors.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NlinkError {
    /// The length field contradicts the frame's grammar (or exceeds 4096 B).
    #[error("{kind:?} length field {len} B does not fit its structure")]
    BadLength {
        /// Frame type.
        kind: NlinkFrameKind,
        /// Claimed length, bytes.
        len: usize,
    },
    /// The node/tag count byte does not match the length.
    #[error("{kind:?} count byte {count} contradicts length {len} B")]
    CountMismatch {
        /// Frame type.
        kind: NlinkFrameKind,
        /// Claimed length, bytes.
        len: usize,
        /// Count byte value.
        count: u8,
    },
    /// Sum checksum mismatch.
    #[error("{kind:?} checksum {found:#04x}, computed {computed:#04x}")]
    Checksum {
        /// Frame type.
        kind: NlinkFrameKind,
        /// Last byte of the candidate.
        found: u8,
        /// Sum of the preceding bytes mod 256.
        computed: u8,
    },
    /// AnchorFrame0 tail byte is not `0xEE`.
    #[error("AnchorFrame0 tail {found:#04x}, expected 0xee")]
    BadTail {
        /// Byte found at offset 895.
        found: u8,
    },
}

impl NlinkError {
    /// Counter class.
    pub fn class(&self) -> ErrorClass {
        match self {
            Self::BadLength { .. } | Self::CountMismatch { .. } => ErrorClass::Length,
            Self::Checksum { .. } | Self::BadTail { .. } => ErrorClass::Checksum,
        }
    }
}

/// Received-signal byte: `dBm = −raw / 2`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rssi(pub u8);

impl Rssi {
    /// Power, dBm.
    pub fn dbm(self) -> f64 {
        -f64::from(self.0) / 2.0
    }
}

/// One node block of a NodeFrame2 (13 B).
#[derive(Debug, Clone, PartialEq)]
pub struct Node2 {
    /// Peer role.
    pub role: NodeRole,
    /// Peer id.
    pub id: u8,
    /// Distance, mm (signed; ≤ 0 or −8388000 = invalid).
    pub distance_mm: i32,
    /// First-path power.
    pub fp_rssi: Rssi,
    /// Receive power.
    pub rx_rssi: Rssi,
    /// Module system time of this measurement, ms.
    pub system_time_ms: u32,
    /// Reserved bytes, kept for byte-exact re-encoding.
    pub reserved: [u8; 2],
}

/// NodeFrame2 (`55 04`), length 120 + 13·N.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeFrame2 {
    /// Role of the reporting node.
    pub role: NodeRole,
    /// Id of the reporting node.
    pub id: u8,
    /// Module system time, ms.
    pub system_time_ms: u32,
    /// Position precision x, y, z, cm (`0xFF` = unavailable axis).
    pub eop_cm: [u8; 3],
    /// Position x, y, z, mm (ENU, anchor frame).
    pub pos_mm: [i32; 3],
    /// Velocity x, y, z, units of 1e-4 m/s (100 µm/s).
    pub vel_100um_s: [i32; 3],
    /// Reserved bytes 31..40.
    pub reserved_31: [u8; 9],
    /// Gyro x, y, z, rad/s.
    pub gyro_rad_s: [f32; 3],
    /// Accelerometer x, y, z, m/s².
    pub accel_m_s2: [f32; 3],
    /// Reserved bytes 64..76.
    pub reserved_64: [u8; 12],
    /// Euler angles, 0.01°.
    pub euler_cdeg: [i16; 3],
    /// Attitude quaternion (unitless).
    pub quaternion: [f32; 4],
    /// Reserved bytes 98..102.
    pub reserved_98: [u8; 4],
    /// Module local time, ms.
    pub local_time_ms: u32,
    /// Reserved bytes 106..116.
    pub reserved_106: [u8; 10],
    /// Supply voltage, mV.
    pub voltage_mv: u16,
    /// Node blocks (at most 255 are encoded).
    pub nodes: Vec<Node2>,
}

/// One node block of a NodeFrame3 (7 B).
#[derive(Debug, Clone, PartialEq)]
pub struct Node3 {
    /// Peer role.
    pub role: NodeRole,
    /// Peer id.
    pub id: u8,
    /// Distance, mm (signed; ≤ 0 or −8388000 = invalid).
    pub distance_mm: i32,
    /// First-path power.
    pub fp_rssi: Rssi,
    /// Receive power.
    pub rx_rssi: Rssi,
}

/// NodeFrame3 (`55 05`), length 22 + 7·N.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeFrame3 {
    /// Role of the reporting node.
    pub role: NodeRole,
    /// Id of the reporting node.
    pub id: u8,
    /// Module local time, ms.
    pub local_time_ms: u32,
    /// Module system time, ms.
    pub system_time_ms: u32,
    /// Reserved bytes 14..18.
    pub reserved_14: [u8; 4],
    /// Supply voltage, mV.
    pub voltage_mv: u16,
    /// Node blocks (at most 255 are encoded).
    pub nodes: Vec<Node3>,
}

/// TagFrame0 (`55 01`), fixed 128 B. Note id before role.
#[derive(Debug, Clone, PartialEq)]
pub struct TagFrame0 {
    /// Tag id.
    pub id: u8,
    /// Tag role.
    pub role: NodeRole,
    /// Position x, y, z, mm.
    pub pos_mm: [i32; 3],
    /// Velocity x, y, z, units of 1e-4 m/s.
    pub vel_100um_s: [i32; 3],
    /// Distance to anchors A0..A7, mm; 0 = not measured.
    pub dis_mm: [i32; 8],
    /// Gyro x, y, z, rad/s.
    pub gyro_rad_s: [f32; 3],
    /// Accelerometer x, y, z, m/s².
    pub accel_m_s2: [f32; 3],
    /// Reserved bytes 70..82.
    pub reserved_70: [u8; 12],
    /// Euler angles, 0.01°.
    pub euler_cdeg: [i16; 3],
    /// Attitude quaternion (unitless).
    pub quaternion: [f32; 4],
    /// Reserved bytes 104..108.
    pub reserved_104: [u8; 4],
    /// Module local time, ms.
    pub local_time_ms: u32,
    /// Module system time, ms.
    pub system_time_ms: u32,
    /// Reserved byte 116.
    pub reserved_116: u8,
    /// Position precision x, y, z, cm.
    pub eop_cm: [u8; 3],
    /// Supply voltage, mV.
    pub voltage_mv: u16,
    /// Reserved bytes 122..127.
    pub reserved_122: [u8; 5],
}

/// A validated NLink frame.
#[derive(Debug, Clone, PartialEq)]
pub enum NlinkFrame {
    /// Decoded NodeFrame2.
    NodeFrame2(NodeFrame2),
    /// Decoded NodeFrame3.
    NodeFrame3(NodeFrame3),
    /// Decoded TagFrame0.
    TagFrame0(TagFrame0),
    /// A valid LinkTrack frame of a type this driver does not decode.
    Other {
        /// Frame type.
        kind: NlinkFrameKind,
        /// Frame length, bytes.
        len: usize,
    },
}

fn distance(mm: i32) -> RawRange {
    if mm == INVALID_MARKER_MM {
        RawRange::Marker
    } else {
        RawRange::Mm(i64::from(mm))
    }
}

impl NlinkFrame {
    /// Appends this frame's ranges (before limits).
    pub fn raw_ranges(&self, out: &mut Vec<RawRangeSample>) {
        match self {
            Self::NodeFrame2(f) => out.extend(f.nodes.iter().map(|n| RawRangeSample {
                peer: PeerId(u32::from(n.id)),
                peer_role: Some(n.role),
                range: distance(n.distance_mm),
                // Per-measurement time: ranges can be older than the frame.
                module_time_ms: Some(n.system_time_ms),
                signal: Some(rssi_signal(n.fp_rssi, n.rx_rssi)),
            })),
            Self::NodeFrame3(f) => out.extend(f.nodes.iter().map(|n| RawRangeSample {
                peer: PeerId(u32::from(n.id)),
                peer_role: Some(n.role),
                range: distance(n.distance_mm),
                module_time_ms: Some(f.system_time_ms),
                signal: Some(rssi_signal(n.fp_rssi, n.rx_rssi)),
            })),
            Self::TagFrame0(f) => {
                out.extend(
                    f.dis_mm
                        .iter()
                        .zip(0u32..)
                        .map(|(mm, slot)| RawRangeSample {
                            peer: PeerId(slot),
                            peer_role: Some(NodeRole::ANCHOR),
                            range: distance(*mm),
                            module_time_ms: Some(f.system_time_ms),
                            signal: None,
                        }),
                );
            }
            Self::Other { .. } => {}
        }
    }
}

fn rssi_signal(fp: Rssi, rx: Rssi) -> SignalQuality {
    SignalQuality {
        fp_rssi_dbm: Some(fp.dbm()),
        rx_rssi_dbm: Some(rx.dbm()),
        quality_pct: None,
    }
}

/// Decides on the candidate frame at the start of `data`.
fn inspect(data: &[u8]) -> Candidate<NlinkFrame> {
    let (Some(&header), Some(&mark)) = (data.first(), data.get(1)) else {
        return match data.first() {
            Some(&HEADER | &SETTING_HEADER) => Candidate::NeedMore,
            _ => Candidate::NotCandidate,
        };
    };
    let Some(kind) = NlinkFrameKind::from_header(header, mark) else {
        return Candidate::NotCandidate;
    };
    let len = match kind.framing() {
        Framing::Fixed(len) => len,
        framing => {
            let Some(len) = data.get(2..4).and_then(|b| b.try_into().ok()) else {
                return Candidate::NeedMore;
            };
            let len = usize::from(u16::from_le_bytes(len));
            if let Err(e) = check_length(kind, &framing, len, data) {
                return Candidate::Reject(e.into());
            }
            len
        }
    };
    let Some(frame) = data.get(..len) else {
        return Candidate::NeedMore;
    };
    if kind == NlinkFrameKind::AnchorFrame0 {
        let found = frame.last().copied().unwrap_or(0);
        if found != ANCHOR_FRAME0_TAIL {
            return Candidate::Reject(NlinkError::BadTail { found }.into());
        }
        return complete(kind, frame);
    }
    if kind == NlinkFrameKind::NodeFrame4 && !walk_node_frame4(frame) {
        return Candidate::Reject(NlinkError::BadLength { kind, len }.into());
    }
    let (body, found) = match frame.split_last() {
        Some((found, body)) => (body, *found),
        None => return Candidate::Reject(NlinkError::BadLength { kind, len }.into()),
    };
    let computed = sum8(body);
    if computed != found {
        return Candidate::Reject(
            NlinkError::Checksum {
                kind,
                found,
                computed,
            }
            .into(),
        );
    }
    complete(kind, frame)
}

/// A frame that passed every check, decoded.
fn complete(kind: NlinkFrameKind, frame: &[u8]) -> Candidate<NlinkFrame> {
    match decode_frame(kind, frame) {
        Some(decoded) => Candidate::Complete(decoded, frame.len()),
        // Unreachable after `inspect`'s checks, but never trust that with a panic.
        None => Candidate::Reject(
            NlinkError::BadLength {
                kind,
                len: frame.len(),
            }
            .into(),
        ),
    }
}

/// Length checks that can be made before the whole frame is in (so a false header claiming
/// 4 KiB is rejected after a few bytes instead of stalling the stream).
fn check_length(
    kind: NlinkFrameKind,
    framing: &Framing,
    len: usize,
    data: &[u8],
) -> Result<(), NlinkError> {
    let bad = NlinkError::BadLength { kind, len };
    if len > MAX_FRAME_LEN {
        return Err(bad);
    }
    match *framing {
        Framing::Counted {
            head,
            block,
            count_at,
        } => {
            let body = len.checked_sub(head.saturating_add(1)).ok_or(bad.clone())?;
            if body % block != 0 {
                return Err(bad);
            }
            if let Some(&count) = data.get(count_at)
                && usize::from(count) != body / block
            {
                return Err(NlinkError::CountMismatch { kind, len, count });
            }
        }
        // Header (21 B) + checksum, tags walked once complete.
        Framing::Walked if len < 22 => return Err(bad),
        // Header, mark, length, role, id, data length, checksum.
        Framing::Payload if len < 9 => return Err(bad),
        _ => {}
    }
    Ok(())
}

/// NodeFrame4: 21-byte header with tag count T at 20; per tag id, 2 reserved, voltage, anchor
/// count M, then M × (anchor id, i24 distance). Valid if the walk ends at the checksum byte.
fn walk_node_frame4(frame: &[u8]) -> bool {
    let Some(&tags) = frame.get(20) else {
        return false;
    };
    let end = frame.len().saturating_sub(1);
    let mut at = 21usize;
    for _ in 0..tags {
        let Some(&anchors) = frame.get(at.saturating_add(4)) else {
            return false;
        };
        at = at
            .saturating_add(5)
            .saturating_add(usize::from(anchors).saturating_mul(4));
        if at > end {
            return false;
        }
    }
    at == end
}

fn decode_frame(kind: NlinkFrameKind, frame: &[u8]) -> Option<NlinkFrame> {
    match kind {
        NlinkFrameKind::NodeFrame2 => decode_node_frame2(frame).map(NlinkFrame::NodeFrame2),
        NlinkFrameKind::NodeFrame3 => decode_node_frame3(frame).map(NlinkFrame::NodeFrame3),
        NlinkFrameKind::TagFrame0 => decode_tag_frame0(frame).map(NlinkFrame::TagFrame0),
        kind => Some(NlinkFrame::Other {
            kind,
            len: frame.len(),
        }),
    }
}

fn decode_node_frame2(frame: &[u8]) -> Option<NodeFrame2> {
    let mut c = Cursor::new(frame.get(4..)?);
    let mut f = NodeFrame2 {
        role: NodeRole(c.u8()?),
        id: c.u8()?,
        system_time_ms: c.u32()?,
        eop_cm: c.take()?,
        pos_mm: c.i24x3()?,
        vel_100um_s: c.i24x3()?,
        reserved_31: c.take()?,
        gyro_rad_s: c.f32x3()?,
        accel_m_s2: c.f32x3()?,
        reserved_64: c.take()?,
        euler_cdeg: [c.i16()?, c.i16()?, c.i16()?],
        quaternion: [c.f32()?, c.f32()?, c.f32()?, c.f32()?],
        reserved_98: c.take()?,
        local_time_ms: c.u32()?,
        reserved_106: c.take()?,
        voltage_mv: c.u16()?,
        nodes: Vec::new(),
    };
    let n = c.u8()?;
    f.nodes.reserve(usize::from(n));
    for _ in 0..n {
        f.nodes.push(Node2 {
            role: NodeRole(c.u8()?),
            id: c.u8()?,
            distance_mm: c.i24()?,
            fp_rssi: Rssi(c.u8()?),
            rx_rssi: Rssi(c.u8()?),
            system_time_ms: c.u32()?,
            reserved: c.take()?,
        });
    }
    Some(f)
}

fn decode_node_frame3(frame: &[u8]) -> Option<NodeFrame3> {
    let mut c = Cursor::new(frame.get(4..)?);
    let mut f = NodeFrame3 {
        role: NodeRole(c.u8()?),
        id: c.u8()?,
        local_time_ms: c.u32()?,
        system_time_ms: c.u32()?,
        reserved_14: c.take()?,
        voltage_mv: c.u16()?,
        nodes: Vec::new(),
    };
    let n = c.u8()?;
    f.nodes.reserve(usize::from(n));
    for _ in 0..n {
        f.nodes.push(Node3 {
            role: NodeRole(c.u8()?),
            id: c.u8()?,
            distance_mm: c.i24()?,
            fp_rssi: Rssi(c.u8()?),
            rx_rssi: Rssi(c.u8()?),
        });
    }
    Some(f)
}

fn decode_tag_frame0(frame: &[u8]) -> Option<TagFrame0> {
    let mut c = Cursor::new(frame.get(2..)?);
    Some(TagFrame0 {
        id: c.u8()?,
        role: NodeRole(c.u8()?),
        pos_mm: c.i24x3()?,
        vel_100um_s: c.i24x3()?,
        dis_mm: {
            let mut d = [0i32; 8];
            for v in &mut d {
                *v = c.i24()?;
            }
            d
        },
        gyro_rad_s: c.f32x3()?,
        accel_m_s2: c.f32x3()?,
        reserved_70: c.take()?,
        euler_cdeg: [c.i16()?, c.i16()?, c.i16()?],
        quaternion: [c.f32()?, c.f32()?, c.f32()?, c.f32()?],
        reserved_104: c.take()?,
        local_time_ms: c.u32()?,
        system_time_ms: c.u32()?,
        reserved_116: c.u8()?,
        eop_cm: c.take()?,
        voltage_mv: c.u16()?,
        reserved_122: c.take()?,
    })
}

impl BinaryFormat for NlinkFrame {
    const BUFFER_CAPACITY: usize = BUFFER_CAPACITY;

    fn is_start(byte: u8) -> bool {
        byte == HEADER || byte == SETTING_HEADER
    }

    fn inspect(data: &[u8]) -> Candidate<Self> {
        inspect(data)
    }
}

/// Streaming NLink decoder with a [`BUFFER_CAPACITY`] buffer.
pub type NlinkDecoder = BinaryDecoder<NlinkFrame>;

fn put_f32s(out: &mut Vec<u8>, v: &[f32]) {
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

fn put_i16s(out: &mut Vec<u8>, v: &[i16]) {
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

/// Writes the length field (bytes 2–3) and appends the sum checksum.
fn finish_variable(mut out: Vec<u8>) -> Vec<u8> {
    let len = out.len().saturating_add(1);
    let len_bytes = u16::try_from(len).unwrap_or(u16::MAX).to_le_bytes();
    if let Some(field) = out.get_mut(2..4) {
        field.copy_from_slice(&len_bytes);
    }
    let sum = sum8(&out);
    out.push(sum);
    out
}

/// Encodes a NodeFrame2 byte-exactly (the first 255 nodes; distances saturate to `i24`).
pub fn encode_node_frame2(f: &NodeFrame2) -> Vec<u8> {
    let nodes = f.nodes.get(..f.nodes.len().min(255)).unwrap_or(&[]);
    let mut out = Vec::with_capacity(120 + NF2_BLOCK * nodes.len());
    out.extend_from_slice(&[HEADER, 0x04, 0, 0, f.role.0, f.id]);
    out.extend_from_slice(&f.system_time_ms.to_le_bytes());
    out.extend_from_slice(&f.eop_cm);
    f.pos_mm.iter().for_each(|v| put_i24(&mut out, *v));
    f.vel_100um_s.iter().for_each(|v| put_i24(&mut out, *v));
    out.extend_from_slice(&f.reserved_31);
    put_f32s(&mut out, &f.gyro_rad_s);
    put_f32s(&mut out, &f.accel_m_s2);
    out.extend_from_slice(&f.reserved_64);
    put_i16s(&mut out, &f.euler_cdeg);
    put_f32s(&mut out, &f.quaternion);
    out.extend_from_slice(&f.reserved_98);
    out.extend_from_slice(&f.local_time_ms.to_le_bytes());
    out.extend_from_slice(&f.reserved_106);
    out.extend_from_slice(&f.voltage_mv.to_le_bytes());
    out.push(u8::try_from(nodes.len()).unwrap_or(u8::MAX));
    for n in nodes {
        out.extend_from_slice(&[n.role.0, n.id]);
        put_i24(&mut out, n.distance_mm);
        out.extend_from_slice(&[n.fp_rssi.0, n.rx_rssi.0]);
        out.extend_from_slice(&n.system_time_ms.to_le_bytes());
        out.extend_from_slice(&n.reserved);
    }
    finish_variable(out)
}

/// Encodes a NodeFrame3 byte-exactly (the first 255 nodes; distances saturate to `i24`).
pub fn encode_node_frame3(f: &NodeFrame3) -> Vec<u8> {
    let nodes = f.nodes.get(..f.nodes.len().min(255)).unwrap_or(&[]);
    let mut out = Vec::with_capacity(22 + NF3_BLOCK * nodes.len());
    out.extend_from_slice(&[HEADER, 0x05, 0, 0, f.role.0, f.id]);
    out.extend_from_slice(&f.local_time_ms.to_le_bytes());
    out.extend_from_slice(&f.system_time_ms.to_le_bytes());
    out.extend_from_slice(&f.reserved_14);
    out.extend_from_slice(&f.voltage_mv.to_le_bytes());
    out.push(u8::try_from(nodes.len()).unwrap_or(u8::MAX));
    for n in nodes {
        out.extend_from_slice(&[n.role.0, n.id]);
        put_i24(&mut out, n.distance_mm);
        out.extend_from_slice(&[n.fp_rssi.0, n.rx_rssi.0]);
    }
    finish_variable(out)
}

/// Encodes a TagFrame0 (128 B) byte-exactly.
pub fn encode_tag_frame0(f: &TagFrame0) -> Vec<u8> {
    let mut out = Vec::with_capacity(TAG_FRAME0_LEN);
    out.extend_from_slice(&[HEADER, 0x01, f.id, f.role.0]);
    f.pos_mm.iter().for_each(|v| put_i24(&mut out, *v));
    f.vel_100um_s.iter().for_each(|v| put_i24(&mut out, *v));
    f.dis_mm.iter().for_each(|v| put_i24(&mut out, *v));
    put_f32s(&mut out, &f.gyro_rad_s);
    put_f32s(&mut out, &f.accel_m_s2);
    out.extend_from_slice(&f.reserved_70);
    put_i16s(&mut out, &f.euler_cdeg);
    put_f32s(&mut out, &f.quaternion);
    out.extend_from_slice(&f.reserved_104);
    out.extend_from_slice(&f.local_time_ms.to_le_bytes());
    out.extend_from_slice(&f.system_time_ms.to_le_bytes());
    out.push(f.reserved_116);
    out.extend_from_slice(&f.eop_cm);
    out.extend_from_slice(&f.voltage_mv.to_le_bytes());
    out.extend_from_slice(&f.reserved_122);
    let sum = sum8(&out);
    out.push(sum);
    out
}

/// Encodes any decoded frame (`Other` frames have no payload to encode and yield nothing).
pub fn encode(frame: &NlinkFrame) -> Vec<u8> {
    match frame {
        NlinkFrame::NodeFrame2(f) => encode_node_frame2(f),
        NlinkFrame::NodeFrame3(f) => encode_node_frame3(f),
        NlinkFrame::TagFrame0(f) => encode_tag_frame0(f),
        NlinkFrame::Other { .. } => Vec::new(),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
pub(crate) mod tests {
    use super::*;
    use crate::uwb::test_support::{
        Rng, assert_same_at_every_chunk_size, decode_bytes, hex, mutate,
    };
    use crate::uwb::{DecodeError, FrameDecoder};
    use proptest::prelude::*;

    /// §1.6 (a): vendor NodeFrame2 test vector, tag 1 with four anchors, 172 B.
    pub(crate) fn vendor_node_frame2() -> Vec<u8> {
        hex(
            "55 04 ac 00 02 01 ba 66 1d 00 06 09 ff de 0a 00 df ff ff e8 03 00 fa ff ff 1a 00 00
             00 00 00 c0 12 00 00 00 00 00 00 00 27 ac e2 3c 56 ed 1c 3c d2 70 3b bd 32 57 66 3e
             3b cb 1b 41 93 70 61 bd 25 b2 6b 41 a1 22 6c 41 da da 6b 41 6d 23 e9 23 70 dd db f7
             30 3f 5f d6 31 3f ba 81 1e 3e 47 69 e2 bd 91 9b 40 40 c5 23 00 00 40 40 5c d5 1c 00
             00 00 1d 00 6d 13 04 01 00 6b 0c 00 b1 9f a6 66 1d 00 16 45 01 01 ac 15 00 b4 a1 a6
             66 1d 00 d3 01 01 02 48 1a 00 ca 9f a6 66 1d 00 38 ba 01 03 2b 12 00 c6 a0 a6 66 1d
             00 64 40 25",
        )
    }

    /// §1.6 (b): vendor NodeFrame3 test vector, tag 1 with four anchors, 50 B.
    pub(crate) fn vendor_node_frame3() -> Vec<u8> {
        hex(
            "55 05 32 00 02 01 f8 11 07 00 6f d0 6e 00 00 00 01 02 5a 13 04
             01 00 22 0b 00 b5 9f  01 01 a3 17 00 b6 a0  01 02 88 1c 00 aa 9f
             01 03 e6 14 00 b8 a0  9a",
        )
    }

    /// §1.6 (c): tag 0 ranging anchor 0 at 2.500 m, 29 B.
    pub(crate) fn docking_node_frame3() -> Vec<u8> {
        hex(
            "55 05 1d 00 02 00 e8 03 00 00 40 e2 01 00 00 00 00 00 56 13 01
             01 00 c4 09 00 aa a1  0a",
        )
    }

    /// §1.6 (d): DR-mode node 3 ranging peers 1 and 7, 36 B.
    fn dr_node_frame3() -> Vec<u8> {
        hex(
            "55 05 24 00 00 03 88 13 00 00 f1 fb 09 00 00 00 00 00 3c 0f 02
             00 01 d2 04 00 a4 9c  00 07 a0 3a 00 bf b4  c9",
        )
    }

    /// A TagFrame0 built field by field (uwb.md has no example vector for it).
    pub(crate) fn sample_tag_frame0() -> TagFrame0 {
        TagFrame0 {
            id: 3,
            role: NodeRole::TAG,
            pos_mm: [1000, -2000, 1500],
            vel_100um_s: [10, -20, 0],
            dis_mm: [2500, 0, 4012, INVALID_MARKER_MM, 0, 0, 0, 7777],
            gyro_rad_s: [0.01, 0.02, 0.03],
            accel_m_s2: [0.0, 0.0, 9.81],
            reserved_70: [0x55; 12],
            euler_cdeg: [100, -200, 9000],
            quaternion: [1.0, 0.0, 0.0, 0.0],
            reserved_104: [0; 4],
            local_time_ms: 1000,
            system_time_ms: 123_456,
            reserved_116: 0,
            eop_cm: [5, 6, 255],
            voltage_mv: 4950,
            reserved_122: [0; 5],
        }
    }

    fn frames(bytes: &[u8]) -> Vec<Result<NlinkFrame, DecodeError>> {
        decode_bytes(&mut NlinkDecoder::new(), bytes)
    }

    fn only_frame(bytes: &[u8]) -> NlinkFrame {
        let mut out = frames(bytes);
        assert_eq!(out.len(), 1, "{out:?}");
        out.remove(0).unwrap()
    }

    #[test]
    fn vendor_node_frame2_decodes_to_documented_values() {
        let NlinkFrame::NodeFrame2(f) = only_frame(&vendor_node_frame2()) else {
            panic!("not a NodeFrame2");
        };
        assert_eq!((f.role, f.id), (NodeRole::TAG, 1));
        assert_eq!(f.system_time_ms, 1_926_842);
        assert_eq!(f.eop_cm, [6, 9, 255]);
        assert_eq!(f.pos_mm, [2782, -33, 1000]);
        assert_eq!(f.vel_100um_s, [-6, 26, 0]);
        assert_eq!(f.local_time_ms, 9157);
        assert_eq!(f.voltage_mv, 4973);
        assert!((f.accel_m_s2[1] - 9.737).abs() < 1e-3);
        let got: Vec<_> = f
            .nodes
            .iter()
            .map(|n| {
                (
                    n.role.0,
                    n.id,
                    n.distance_mm,
                    n.fp_rssi.dbm(),
                    n.rx_rssi.dbm(),
                    n.system_time_ms,
                )
            })
            .collect();
        assert_eq!(
            got,
            vec![
                (1, 0, 3179, -88.5, -79.5, 1_926_822),
                (1, 1, 5548, -90.0, -80.5, 1_926_822),
                (1, 2, 6728, -101.0, -79.5, 1_926_822),
                (1, 3, 4651, -99.0, -80.0, 1_926_822),
            ]
        );
    }

    #[test]
    fn vendor_node_frame3_decodes_to_documented_values() {
        let NlinkFrame::NodeFrame3(f) = only_frame(&vendor_node_frame3()) else {
            panic!("not a NodeFrame3");
        };
        assert_eq!((f.role, f.id), (NodeRole::TAG, 1));
        assert_eq!(f.local_time_ms, 463_352);
        assert_eq!(f.system_time_ms, 7_262_319);
        assert_eq!(f.voltage_mv, 4954);
        let d: Vec<_> = f.nodes.iter().map(|n| (n.id, n.distance_mm)).collect();
        assert_eq!(d, vec![(0, 2850), (1, 6051), (2, 7304), (3, 5350)]);
        let fp: Vec<_> = f.nodes.iter().map(|n| n.fp_rssi.dbm()).collect();
        assert_eq!(fp, vec![-90.5, -91.0, -85.0, -92.0]);
        let rx: Vec<_> = f.nodes.iter().map(|n| n.rx_rssi.dbm()).collect();
        assert_eq!(rx, vec![-79.5, -80.0, -79.5, -80.0]);
    }

    #[test]
    fn docking_node_frame3_decodes_to_documented_values() {
        let NlinkFrame::NodeFrame3(f) = only_frame(&docking_node_frame3()) else {
            panic!("not a NodeFrame3");
        };
        assert_eq!(
            (f.role, f.id, f.local_time_ms, f.system_time_ms),
            (NodeRole::TAG, 0, 1000, 123_456)
        );
        assert_eq!(f.voltage_mv, 4950);
        assert_eq!(
            f.nodes,
            vec![Node3 {
                role: NodeRole::ANCHOR,
                id: 0,
                distance_mm: 2500,
                fp_rssi: Rssi(170),
                rx_rssi: Rssi(161),
            }]
        );
        assert_eq!(f.nodes[0].fp_rssi.dbm(), -85.0);
        assert_eq!(f.nodes[0].rx_rssi.dbm(), -80.5);
    }

    #[test]
    fn dr_mode_node_frame3_reports_node_peers() {
        let NlinkFrame::NodeFrame3(f) = only_frame(&dr_node_frame3()) else {
            panic!("not a NodeFrame3");
        };
        assert_eq!((f.role, f.id, f.voltage_mv), (NodeRole::NODE, 3, 3900));
        let d: Vec<_> = f
            .nodes
            .iter()
            .map(|n| (n.role, n.id, n.distance_mm))
            .collect();
        assert_eq!(
            d,
            vec![(NodeRole::NODE, 1, 1234), (NodeRole::NODE, 7, 15_008)]
        );
    }

    #[test]
    fn examples_re_encode_byte_identically() {
        for bytes in [
            vendor_node_frame2(),
            vendor_node_frame3(),
            docking_node_frame3(),
            dr_node_frame3(),
        ] {
            assert_eq!(encode(&only_frame(&bytes)), bytes);
        }
    }

    #[test]
    fn tag_frame0_round_trips_and_keeps_per_anchor_slots() {
        let f = sample_tag_frame0();
        let bytes = encode_tag_frame0(&f);
        assert_eq!(bytes.len(), TAG_FRAME0_LEN);
        assert_eq!(only_frame(&bytes), NlinkFrame::TagFrame0(f.clone()));
        let mut raw = Vec::new();
        NlinkFrame::TagFrame0(f).raw_ranges(&mut raw);
        assert_eq!(raw.len(), 8);
        assert_eq!(raw[0].range, RawRange::Mm(2500));
        assert_eq!(raw[3].range, RawRange::Marker);
        assert_eq!(raw[7].peer, PeerId(7));
    }

    fn stream() -> Vec<u8> {
        let mut s = vendor_node_frame2();
        s.extend(vendor_node_frame3());
        s.extend(encode_tag_frame0(&sample_tag_frame0()));
        s.extend(docking_node_frame3());
        s.extend(dr_node_frame3());
        s
    }

    #[test]
    fn stream_decodes_identically_at_every_chunk_size() {
        let s = stream();
        let whole = frames(&s);
        assert_eq!(whole.len(), 5);
        assert!(whole.iter().all(Result::is_ok));
        assert_same_at_every_chunk_size(NlinkDecoder::new, &s);
    }

    #[test]
    fn garbage_and_truncated_frames_do_not_lose_the_next_frame() {
        let good = docking_node_frame3();
        let mut s = b"\x00\x55\x55\x01garbage\x54\x00\x55\x57\x6a".to_vec();
        s.extend(&vendor_node_frame3()[..30]); // truncated frame
        s.extend(&good);
        s.extend(&vendor_node_frame2()[..100]);
        s.extend(&good);
        let ok: Vec<_> = frames(&s).into_iter().filter_map(Result::ok).collect();
        let want = only_frame(&good);
        assert_eq!(ok, vec![want.clone(), want]);
    }

    #[test]
    fn flipped_byte_fails_checksum_and_next_frame_survives() {
        let mut bad = vendor_node_frame3();
        bad[30] ^= 0x10;
        let mut s = bad;
        s.extend(docking_node_frame3());
        let out = frames(&s);
        assert!(
            out.iter()
                .any(|r| matches!(r, Err(DecodeError::Nlink(NlinkError::Checksum { .. }))))
        );
        assert_eq!(
            out.last().cloned().unwrap().unwrap(),
            only_frame(&docking_node_frame3())
        );
    }

    #[test]
    fn header_claiming_huge_length_is_rejected_before_it_arrives() {
        // 55 05 with a 4000-byte length: (4000-22) % 7 == 2, rejected at byte 4.
        let mut s = hex("55 05 a0 0f");
        s.extend(docking_node_frame3());
        let out = frames(&s);
        assert!(matches!(
            out[0],
            Err(DecodeError::Nlink(NlinkError::BadLength { .. }))
        ));
        assert_eq!(
            out.last().cloned().unwrap().unwrap(),
            only_frame(&docking_node_frame3())
        );
    }

    #[test]
    fn node_count_contradicting_length_is_rejected() {
        let mut f = docking_node_frame3();
        f[20] = 2; // claims two nodes in a one-node frame
        let out = frames(&f);
        assert!(matches!(
            out[0],
            Err(DecodeError::Nlink(NlinkError::CountMismatch {
                count: 2,
                ..
            }))
        ));
    }

    #[test]
    fn embedded_header_inside_a_frame_is_not_a_false_sync() {
        // A NodeFrame3 whose payload is full of 0x55 bytes, then the docking frame.
        let f = NodeFrame3 {
            role: NodeRole(0x55),
            id: 0x55,
            local_time_ms: 0x5555_5555,
            system_time_ms: 0x5505_1d00,
            reserved_14: [0x55, 0x05, 0x1d, 0x00],
            voltage_mv: 0x5555,
            nodes: vec![Node3 {
                role: NodeRole(0x55),
                id: 0x55,
                distance_mm: 0x55_5555,
                fp_rssi: Rssi(0x55),
                rx_rssi: Rssi(0x55),
            }],
        };
        let mut s = encode_node_frame3(&f);
        s.extend(docking_node_frame3());
        let out: Vec<_> = frames(&s).into_iter().map(Result::unwrap).collect();
        assert_eq!(
            out,
            vec![
                NlinkFrame::NodeFrame3(f),
                only_frame(&docking_node_frame3())
            ]
        );
    }

    fn variable_frame(mark: u8, body: &[u8]) -> Vec<u8> {
        let mut out = vec![HEADER, mark, 0, 0];
        out.extend_from_slice(body);
        finish_variable(out)
    }

    #[test]
    fn other_linktrack_frames_are_validated_and_skipped() {
        // NodeFrame1 with one node: 27-byte header incl. N=1 at 26, 14-byte block.
        let mut nf1 = vec![0u8; 23];
        nf1[22] = 1;
        nf1.extend([0u8; 14]);
        let nf1 = variable_frame(0x03, &nf1);
        assert_eq!(nf1.len(), 42);
        // NodeFrame4: header with T=1 at 20, tag with M=2 anchors.
        let mut nf4 = vec![0u8; 17];
        nf4[16] = 1;
        nf4.extend([9, 0, 0, 80, 2, 0, 1, 2, 3, 1, 4, 5, 6]);
        let nf4 = variable_frame(0x06, &nf4);
        // AnchorFrame0: fixed, tail 0xEE.
        let mut af0 = vec![0u8; ANCHOR_FRAME0_LEN];
        af0[0] = HEADER;
        af0[ANCHOR_FRAME0_LEN - 1] = ANCHOR_FRAME0_TAIL;
        // Setting Frame0 request as ArduPilot sends it.
        let mut set = vec![0u8; TAG_FRAME0_LEN];
        set[0] = SETTING_HEADER;
        set[2] = 0x01;
        set[127] = 0x55;
        let mut s = Vec::new();
        for f in [&nf1, &nf4, &af0, &set] {
            s.extend(f);
        }
        s.extend(docking_node_frame3());
        let kinds: Vec<_> = frames(&s)
            .into_iter()
            .map(|r| match r.unwrap() {
                NlinkFrame::Other { kind, .. } => Some(kind),
                _ => None,
            })
            .collect();
        use NlinkFrameKind::*;
        assert_eq!(
            kinds,
            vec![
                Some(NodeFrame1),
                Some(NodeFrame4),
                Some(AnchorFrame0),
                Some(SettingFrame0),
                None
            ]
        );
    }

    #[test]
    fn other_nooploop_products_are_skipped_without_errors() {
        let mut s = hex("57 00 ff 00 11 22 33 44 6a 01 02 03");
        s.extend(docking_node_frame3());
        let mut d = NlinkDecoder::new();
        let out = decode_bytes(&mut d, &s);
        assert_eq!(out.len(), 1);
        assert!(out[0].is_ok());
        assert_eq!(d.bytes_skipped(), 12);
    }

    #[test]
    fn marker_distance_is_reported_as_marker() {
        let mut raw = Vec::new();
        let mut f = match only_frame(&docking_node_frame3()) {
            NlinkFrame::NodeFrame3(f) => f,
            _ => unreachable!(),
        };
        f.nodes[0].distance_mm = INVALID_MARKER_MM;
        let bytes = encode_node_frame3(&f);
        assert_eq!(&bytes[23..26], &[0x60, 0x02, 0x80]);
        only_frame(&bytes).raw_ranges(&mut raw);
        assert_eq!(raw[0].range, RawRange::Marker);
    }

    fn arb_node3() -> impl Strategy<Value = Node3> {
        (
            any::<u8>(),
            any::<u8>(),
            -8_388_608i32..8_388_608,
            any::<u8>(),
            any::<u8>(),
        )
            .prop_map(|(role, id, distance_mm, fp, rx)| Node3 {
                role: NodeRole(role),
                id,
                distance_mm,
                fp_rssi: Rssi(fp),
                rx_rssi: Rssi(rx),
            })
    }

    fn arb_node_frame3() -> impl Strategy<Value = NodeFrame3> {
        (
            any::<(u8, u8, u32, u32, [u8; 4], u16)>(),
            prop::collection::vec(arb_node3(), 0..12),
        )
            .prop_map(|((role, id, local, sys, res, mv), nodes)| NodeFrame3 {
                role: NodeRole(role),
                id,
                local_time_ms: local,
                system_time_ms: sys,
                reserved_14: res,
                voltage_mv: mv,
                nodes,
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 2_000, ..ProptestConfig::default() })]

        #[test]
        fn node_frame3_round_trips(f in arb_node_frame3()) {
            let bytes = encode_node_frame3(&f);
            prop_assert_eq!(frames(&bytes), vec![Ok(NlinkFrame::NodeFrame3(f))]);
        }

        #[test]
        fn node_frame2_round_trips_byte_exactly(
            head in prop::collection::vec(any::<u8>(), 114),
            nodes in prop::collection::vec(prop::collection::vec(any::<u8>(), 13), 0..8),
        ) {
            // Any header bytes and node blocks form a valid frame once framed.
            let mut body = head;
            body.push(u8::try_from(nodes.len()).unwrap());
            body.extend(nodes.concat());
            let bytes = variable_frame(0x04, &body);
            let f = only_frame(&bytes);
            prop_assert_eq!(encode(&f), bytes);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 34_000, max_shrink_iters: 200, ..ProptestConfig::default() })]

        #[test]
        fn random_bytes_never_panic_or_overflow(seed in any::<u64>()) {
            let bytes = Rng::new(seed).bytes(400, &[HEADER, SETTING_HEADER, 0x04, 0x05, 0x01]);
            let mut d = NlinkDecoder::new();
            let _ = decode_bytes(&mut d, &bytes);
            prop_assert!(d.buffered_len() <= d.buffer_capacity());
        }

        #[test]
        fn mutated_frames_never_panic_or_overflow(seed in any::<u64>()) {
            let mut rng = Rng::new(seed);
            let which = rng.below(4);
            let muts = rng.mutations(6);
            let base = match which {
                0 => vendor_node_frame2(),
                1 => vendor_node_frame3(),
                2 => encode_tag_frame0(&sample_tag_frame0()),
                _ => docking_node_frame3(),
            };
            let mut d = NlinkDecoder::new();
            let _ = decode_bytes(&mut d, &mutate(&base, &muts));
            prop_assert!(d.buffered_len() <= d.buffer_capacity());
        }

        #[test]
        fn mutated_stream_is_followed_by_a_recovered_frame(seed in any::<u64>()) {
            let mut rng = Rng::new(seed);
            let muts = rng.mutations(6);
            let garbage: Vec<u8> = rng.bytes(40, &[]).into_iter().filter(|b| *b != HEADER && *b != SETTING_HEADER).collect();
            // Whatever happens to the first frame, garbage without header bytes followed by a
            // good frame must still yield that good frame last.
            let mut s = mutate(&vendor_node_frame3(), &muts);
            s.extend(&garbage);
            s.extend(docking_node_frame3());
            // Filler resolves any candidate still waiting for bytes at the end of the input.
            s.extend([0u8; MAX_FRAME_LEN + 8]);
            let out = frames(&s);
            let good = only_frame(&docking_node_frame3());
            let original = only_frame(&vendor_node_frame3());
            // The 8-bit sum lets ~1/256 of grammar-valid false candidates through; only such a
            // false accept may hide the good frame.
            let false_accept = out.iter().any(|r| matches!(r, Ok(f) if *f != good && *f != original));
            prop_assert!(false_accept || out.last() == Some(&Ok(good)), "{:?}", out);
        }

    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 2_000, max_shrink_iters: 200, ..ProptestConfig::default() })]

        #[test]
        fn long_random_streams_stay_bounded(
            seed in any::<u64>(),
        ) {
            // Header-rich, so many candidates wait for long claimed lengths.
            let bytes = Rng::new(seed).bytes(6000, &[HEADER, 0x04, 0x05, 0x00, 0x10]);
            let mut d = NlinkDecoder::new();
            let _ = decode_bytes(&mut d, &bytes);
            prop_assert!(d.buffered_len() <= d.buffer_capacity());
        }
    }
}
