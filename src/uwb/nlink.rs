//! Nooploop LinkTrack NLink protocol: NodeFrame2 (`55 04`), NodeFrame3 (`55 05`) and
//! TagFrame0 (`55 01`) are decoded; every other LinkTrack frame (AnchorFrame0, NodeFrame0/1/4/5/6,
//! AOA NodeFrame0, Setting Frame0) is validated and reported as [`NlinkFrame::Other`]; bytes of
//! other Nooploop products (TOFSense `0x57`, IoT `0x6A`) are skipped byte by byte.
//!
//! Integrity is an 8-bit sum that passes one random candidate in 256, and `0x55` is common in
//! payloads, so every length is checked against the frame's own grammar (block size and node
//! count byte) as soon as those bytes are in, and any rejection restarts the search at the
//! byte after the rejected header, never after the claimed length.

use super::error::ErrorClass;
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

impl Node2 {
    /// The role, id, distance and powers: the block a NodeFrame3 node has.
    pub fn range_block(&self) -> Node3 {
        Node3 {
            role: self.role,
            id: self.id,
            distance_mm: self.distance_mm,
            fp_rssi: self.fp_rssi,
            rx_rssi: self.rx_rssi,
        }
    }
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
            // Per-measurement time: ranges can be older than the frame.
            Self::NodeFrame2(f) => out.extend(
                f.nodes
                    .iter()
                    .map(|n| node_sample(&n.range_block(), n.system_time_ms)),
            ),
            Self::NodeFrame3(f) => {
                out.extend(f.nodes.iter().map(|n| node_sample(n, f.system_time_ms)))
            }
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

/// The range of one node block, timed `time_ms`.
fn node_sample(n: &Node3, time_ms: u32) -> RawRangeSample {
    RawRangeSample {
        peer: PeerId(u32::from(n.id)),
        peer_role: Some(n.role),
        range: distance(n.distance_mm),
        module_time_ms: Some(time_ms),
        signal: Some(SignalQuality {
            fp_rssi_dbm: Some(n.fp_rssi.dbm()),
            rx_rssi_dbm: Some(n.rx_rssi.dbm()),
            quality_pct: None,
        }),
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
    Some(NodeFrame2 {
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
        nodes: read_blocks(&mut c, read_node2)?,
    })
}

fn decode_node_frame3(frame: &[u8]) -> Option<NodeFrame3> {
    let mut c = Cursor::new(frame.get(4..)?);
    Some(NodeFrame3 {
        role: NodeRole(c.u8()?),
        id: c.u8()?,
        local_time_ms: c.u32()?,
        system_time_ms: c.u32()?,
        reserved_14: c.take()?,
        voltage_mv: c.u16()?,
        nodes: read_blocks(&mut c, read_node3)?,
    })
}

/// The node count byte, then that many blocks read by `read`.
fn read_blocks<N>(c: &mut Cursor<'_>, read: fn(&mut Cursor<'_>) -> Option<N>) -> Option<Vec<N>> {
    let n = c.u8()?;
    let mut nodes = Vec::with_capacity(usize::from(n));
    for _ in 0..n {
        nodes.push(read(c)?);
    }
    Some(nodes)
}

/// A NodeFrame3 block: role, id, i24 distance, the two powers (also how a NodeFrame2 block starts).
fn read_node3(c: &mut Cursor<'_>) -> Option<Node3> {
    Some(Node3 {
        role: NodeRole(c.u8()?),
        id: c.u8()?,
        distance_mm: c.i24()?,
        fp_rssi: Rssi(c.u8()?),
        rx_rssi: Rssi(c.u8()?),
    })
}

/// A NodeFrame2 block: a NodeFrame3 block, then the measurement time and 2 reserved bytes.
fn read_node2(c: &mut Cursor<'_>) -> Option<Node2> {
    let b = read_node3(c)?;
    Some(Node2 {
        role: b.role,
        id: b.id,
        distance_mm: b.distance_mm,
        fp_rssi: b.fp_rssi,
        rx_rssi: b.rx_rssi,
        system_time_ms: c.u32()?,
        reserved: c.take()?,
    })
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

fn put_i24s(out: &mut Vec<u8>, v: &[i32]) {
    v.iter().for_each(|x| put_i24(out, *x));
}

/// The node count byte (at most 255 nodes are passed in), then each block written by `put`.
fn put_blocks<N>(out: &mut Vec<u8>, nodes: &[N], put: impl Fn(&mut Vec<u8>, &N)) {
    out.push(u8::try_from(nodes.len()).unwrap_or(u8::MAX));
    for n in nodes {
        put(out, n);
    }
}

/// Role, id, i24 distance and the two powers: the start of every NodeFrame2 / 3 block.
fn put_range_block(out: &mut Vec<u8>, n: &Node3) {
    out.extend_from_slice(&[n.role.0, n.id]);
    put_i24(out, n.distance_mm);
    out.extend_from_slice(&[n.fp_rssi.0, n.rx_rssi.0]);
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
    put_i24s(&mut out, &f.pos_mm);
    put_i24s(&mut out, &f.vel_100um_s);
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
    put_blocks(&mut out, nodes, |out, n| {
        put_range_block(out, &n.range_block());
        out.extend_from_slice(&n.system_time_ms.to_le_bytes());
        out.extend_from_slice(&n.reserved);
    });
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
    put_blocks(&mut out, nodes, put_range_block);
    finish_variable(out)
}

/// Encodes a TagFrame0 (128 B) byte-exactly.
pub fn encode_tag_frame0(f: &TagFrame0) -> Vec<u8> {
    let mut out = Vec::with_capacity(TAG_FRAME0_LEN);
    out.extend_from_slice(&[HEADER, 0x01, f.id, f.role.0]);
    put_i24s(&mut out, &f.pos_mm);
    put_i24s(&mut out, &f.vel_100um_s);
    put_i24s(&mut out, &f.dis_mm);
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
#[path = "nlink_tests.rs"]
pub(crate) mod tests;
