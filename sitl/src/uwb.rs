//! UWB tag emulator: per vehicle, the frames a real tag would stream over its serial port,
//! with ranges from [`rangedock::plant::RangeModel`] (noise, NLOS outliers, dropouts, stuck).
//!
//! Byte formats (`uwb.md`): Nooploop NLink NodeFrame2 (§1.2, byte-exact with the vendor vector),
//! DWM1001 shell `lec` lines (§2.2) and the DW1000 Arduino text line (§4.1).
//! TODO(#4): switch the encoders to `rangedock::uwb` once the driver issue lands it.
//!
//! Node ids on the air: the anchor is role 1 (ANCHOR) id 0; the tag on vehicle k (0-based) is
//! role 2 (TAG) id k + 1, so every id is unique in the network.

use std::io::Write;
use std::path::{Path, PathBuf};

use rangedock::plant::{RangeModel, RangeModelParams};
use rangedock::sim::rng::SimRng;
use serialport::{ClearBuffer, SerialPort, TTYPort};

use crate::world::{Node, World};

/// Serial protocol the emulated tag speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum UwbProtocol {
    /// Nooploop LinkTrack NLink NodeFrame2 (`55 04`), binary.
    Nodeframe2,
    /// Qorvo DWM1001 PANS shell `lec` CSV lines (`DIST,…`), centimetre resolution.
    Lec,
    /// DW1000 Arduino library text: `from: <addr>\t Range: <m> m\t RX power: <dBm> dBm`.
    Text,
}

/// NLink role codes.
pub const ROLE_ANCHOR: u8 = 1;
pub const ROLE_TAG: u8 = 2;

/// (role, id) of a node on the air.
pub fn node_role_id(node: Node) -> (u8, u8) {
    match node {
        Node::Anchor => (ROLE_ANCHOR, 0),
        Node::Tag(k) => (ROLE_TAG, (k + 1).min(255) as u8),
    }
}

/// 16-bit short address used by the DWM1001 and DW1000 text formats.
pub fn short_address(node: Node) -> u16 {
    match node {
        Node::Anchor => 0x0A00,
        Node::Tag(k) => 0x0B00 + (k as u16 & 0xFF),
    }
}

/// One node block of a NodeFrame2 (13 bytes on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NodeFrame2Block {
    pub role: u8,
    pub id: u8,
    /// Distance (mm), i24 on the wire.
    pub distance_mm: i32,
    /// First-path RSSI, dBm = −value/2.
    pub fp_rssi: u8,
    /// Receive RSSI, dBm = −value/2.
    pub rx_rssi: u8,
    /// System time of this measurement (ms).
    pub system_time_ms: u32,
    pub reserved: [u8; 2],
}

/// NLink NodeFrame2 (`55 04`), length 120 + 13·N, sum-mod-256 checksum (`uwb.md` §1.2).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NodeFrame2 {
    pub role: u8,
    pub id: u8,
    /// Network system time (ms).
    pub system_time_ms: u32,
    /// Position precision x, y, z (×0.01 m; 0xFF = unavailable).
    pub eop: [u8; 3],
    /// Position (mm, ENU in the anchor frame), i24 each.
    pub position_mm: [i32; 3],
    /// Velocity (×1e-4 m/s), i24 each.
    pub velocity: [i32; 3],
    pub reserved_31: [u8; 9],
    /// Gyro (rad/s).
    pub gyro: [f32; 3],
    /// Accelerometer (m/s²).
    pub accel: [f32; 3],
    pub reserved_64: [u8; 12],
    /// Euler angles (×0.01 deg).
    pub euler_cdeg: [i16; 3],
    pub quaternion: [f32; 4],
    pub reserved_98: [u8; 4],
    /// Time since the module booted (ms).
    pub local_time_ms: u32,
    pub reserved_106: [u8; 10],
    /// Supply voltage (mV).
    pub voltage_mv: u16,
    pub nodes: Vec<NodeFrame2Block>,
}

fn push_i24(out: &mut Vec<u8>, value: i32) {
    let v = value.clamp(-(1 << 23), (1 << 23) - 1);
    out.extend_from_slice(&v.to_le_bytes()[..3]);
}

/// NLink checksum: sum of all bytes mod 256.
pub fn nlink_checksum(bytes: &[u8]) -> u8 {
    bytes.iter().fold(0u8, |acc, b| acc.wrapping_add(*b))
}

impl NodeFrame2 {
    /// Encodes the frame; at most 255 node blocks are written.
    pub fn encode(&self) -> Vec<u8> {
        let nodes = &self.nodes[..self.nodes.len().min(255)];
        let length = 120 + 13 * nodes.len();
        let mut out = Vec::with_capacity(length);
        out.extend_from_slice(&[0x55, 0x04]);
        out.extend_from_slice(&(length as u16).to_le_bytes());
        out.push(self.role);
        out.push(self.id);
        out.extend_from_slice(&self.system_time_ms.to_le_bytes());
        out.extend_from_slice(&self.eop);
        for v in self.position_mm {
            push_i24(&mut out, v);
        }
        for v in self.velocity {
            push_i24(&mut out, v);
        }
        out.extend_from_slice(&self.reserved_31);
        for v in self.gyro.iter().chain(&self.accel) {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&self.reserved_64);
        for v in self.euler_cdeg {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for v in self.quaternion {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&self.reserved_98);
        out.extend_from_slice(&self.local_time_ms.to_le_bytes());
        out.extend_from_slice(&self.reserved_106);
        out.extend_from_slice(&self.voltage_mv.to_le_bytes());
        out.push(nodes.len() as u8);
        for n in nodes {
            out.push(n.role);
            out.push(n.id);
            push_i24(&mut out, n.distance_mm);
            out.push(n.fp_rssi);
            out.push(n.rx_rssi);
            out.extend_from_slice(&n.system_time_ms.to_le_bytes());
            out.extend_from_slice(&n.reserved);
        }
        out.push(nlink_checksum(&out));
        debug_assert_eq!(out.len(), length);
        out
    }
}

/// One measured range in a tag report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasuredRange {
    pub peer: Node,
    /// Measured range (m).
    pub range_m: f64,
    /// When it was measured (simulation s).
    pub measured_at_s: f64,
}

/// DWM1001 `lec` line: `DIST,n,AN0,<addr>,x,y,z,<dist>,…` (anchor coordinates unconfigured,
/// 0.00; no `POS` block since a single anchor gives no position).
pub fn encode_lec(ranges: &[MeasuredRange]) -> Vec<u8> {
    let anchors: Vec<&MeasuredRange> = ranges.iter().filter(|r| r.peer == Node::Anchor).collect();
    let mut line = format!("DIST,{}", anchors.len());
    for (i, r) in anchors.iter().enumerate() {
        line.push_str(&format!(
            ",AN{i},{:04X},0.00,0.00,0.00,{:.2}",
            short_address(r.peer),
            r.range_m
        ));
    }
    line.push_str("\r\n");
    line.into_bytes()
}

/// DW1000 Arduino text: one line per range.
pub fn encode_text(ranges: &[MeasuredRange], rx_power_dbm: f64) -> Vec<u8> {
    let mut out = String::new();
    for r in ranges {
        out.push_str(&format!(
            "from: {:X}\t Range: {:.2} m\t RX power: {:.2} dBm\r\n",
            short_address(r.peer),
            r.range_m,
            rx_power_dbm
        ));
    }
    out.into_bytes()
}

/// RNG stream base for range models (one stream per (tag, peer) pair).
pub const RNG_STREAM_RANGE: u64 = 0x200;

/// The tag on one vehicle: range models to the anchor and to every other tag, and its frame
/// schedule. Pure: produces bytes from the world state.
#[derive(Debug, Clone)]
pub struct TagModel {
    vehicle: usize,
    protocol: UwbProtocol,
    interval_s: f64,
    next_frame_s: f64,
    pairs: Vec<(Node, RangeModel)>,
    boot_s: f64,
}

impl TagModel {
    /// Tag on `vehicle` of a world with `vehicle_count` vehicles, streaming at `rate_hz`.
    pub fn new(
        vehicle: usize,
        vehicle_count: usize,
        protocol: UwbProtocol,
        rate_hz: f64,
        params: RangeModelParams,
        seed: u64,
    ) -> Self {
        let mut peers = vec![Node::Anchor];
        peers.extend((0..vehicle_count).filter(|k| *k != vehicle).map(Node::Tag));
        let pairs = peers
            .into_iter()
            .enumerate()
            .map(|(j, peer)| {
                let stream = RNG_STREAM_RANGE + (vehicle as u64) * 1024 + j as u64;
                let model = RangeModel::new(
                    RangeModelParams {
                        rate_hz: None,
                        ..params
                    },
                    SimRng::derive(seed, stream),
                );
                (peer, model)
            })
            .collect();
        Self {
            vehicle,
            protocol,
            interval_s: 1.0 / rate_hz.max(1e-3),
            next_frame_s: 0.0,
            pairs,
            boot_s: 0.0,
        }
    }

    pub fn vehicle(&self) -> usize {
        self.vehicle
    }

    /// Freezes every range of this tag at its current true value (`Some`) or releases it.
    pub fn set_stuck(&mut self, world: &World, stuck: bool) {
        let me = Node::Tag(self.vehicle);
        for (peer, model) in &mut self.pairs {
            let value = if stuck {
                world.range_truth_m(me, *peer)
            } else {
                None
            };
            model.set_stuck(value);
        }
    }

    /// Measures every pair now; dropped samples are left out.
    pub fn measure(&mut self, world: &World, now_s: f64) -> Vec<MeasuredRange> {
        let me = Node::Tag(self.vehicle);
        let mut out = Vec::new();
        for (peer, model) in &mut self.pairs {
            let Some(truth) = world.range_truth_m(me, *peer) else {
                continue;
            };
            if let Some(r) = model.measure(truth, now_s) {
                out.push(MeasuredRange {
                    peer: *peer,
                    range_m: r.range_m,
                    measured_at_s: r.measured_at_s,
                });
            }
        }
        out
    }

    /// The bytes of the frame due at `now_s`, if one is due; `silent` (a dropout window)
    /// suppresses the frame but keeps the schedule.
    pub fn poll(&mut self, world: &World, now_s: f64, silent: bool) -> Option<Vec<u8>> {
        if now_s + 1e-9 < self.next_frame_s {
            return None;
        }
        self.next_frame_s += self.interval_s;
        if self.next_frame_s < now_s {
            self.next_frame_s = now_s + self.interval_s;
        }
        if silent {
            return None;
        }
        let ranges = self.measure(world, now_s);
        Some(match self.protocol {
            UwbProtocol::Nodeframe2 => self.nodeframe2(&ranges, now_s).encode(),
            UwbProtocol::Lec => encode_lec(&ranges),
            UwbProtocol::Text => encode_text(&ranges, -80.5),
        })
    }

    fn nodeframe2(&self, ranges: &[MeasuredRange], now_s: f64) -> NodeFrame2 {
        let ms = |t: f64| ((t.max(0.0)) * 1000.0) as u64 as u32;
        let (role, id) = node_role_id(Node::Tag(self.vehicle));
        NodeFrame2 {
            role,
            id,
            system_time_ms: ms(now_s),
            // One anchor gives no position solution: precision unavailable, position 0.
            eop: [0xFF; 3],
            accel: [0.0, 0.0, crate::world::GRAVITY_M_S2 as f32],
            quaternion: [1.0, 0.0, 0.0, 0.0],
            local_time_ms: ms(now_s - self.boot_s),
            voltage_mv: 4950,
            nodes: ranges
                .iter()
                .map(|r| {
                    let (role, id) = node_role_id(r.peer);
                    NodeFrame2Block {
                        role,
                        id,
                        distance_mm: (r.range_m * 1000.0).round() as i32,
                        fp_rssi: 170,
                        rx_rssi: 161,
                        system_time_ms: ms(r.measured_at_s),
                        reserved: [0; 2],
                    }
                })
                .collect(),
            ..Default::default()
        }
    }
}

/// Errors of the pty side of the tag emulator.
#[derive(Debug, thiserror::Error)]
pub enum TagPortError {
    #[error("cannot open a pseudo-terminal: {0}")]
    Open(#[from] serialport::Error),
    #[error("the pseudo-terminal has no device path")]
    NoPath,
    #[error("cannot create the symlink {link} → {target}: {source}")]
    Symlink {
        link: PathBuf,
        target: String,
        source: std::io::Error,
    },
}

/// Bytes queued towards the reader above which unread (stale) data is discarded, as a serial
/// line with nobody listening would lose it (bytes).
const STALE_BYTES: u32 = 2048;

/// The tag's serial device: a pty whose slave end clients open like a USB-serial adapter.
pub struct TagPort {
    master: TTYPort,
    /// Kept open so that writes never fail with EIO while no client has the device open; also
    /// used to discard bytes nobody read.
    slave: TTYPort,
    device_path: String,
    link: Option<PathBuf>,
}

impl std::fmt::Debug for TagPort {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TagPort")
            .field("device_path", &self.device_path)
            .field("link", &self.link)
            .finish()
    }
}

impl TagPort {
    /// Opens a pty; with `link`, (re)creates a symlink there pointing at the device.
    pub fn open(link: Option<&Path>) -> Result<Self, TagPortError> {
        let (master, slave) = TTYPort::pair()?;
        let device_path = slave.name().ok_or(TagPortError::NoPath)?;
        if let Some(link) = link {
            if std::fs::symlink_metadata(link).is_ok() {
                let _ = std::fs::remove_file(link);
            }
            std::os::unix::fs::symlink(&device_path, link).map_err(|source| {
                TagPortError::Symlink {
                    link: link.to_path_buf(),
                    target: device_path.clone(),
                    source,
                }
            })?;
        }
        Ok(Self {
            master,
            slave,
            device_path,
            link: link.map(Path::to_path_buf),
        })
    }

    /// Path of the device clients open (e.g. `/dev/pts/5`).
    pub fn device_path(&self) -> &str {
        &self.device_path
    }

    /// Writes one frame; drops stale unread bytes first. Errors are logged, never fatal.
    pub fn write_frame(&mut self, bytes: &[u8]) {
        if let Ok(pending) = self.slave.bytes_to_read()
            && pending > STALE_BYTES
        {
            let _ = self.slave.clear(ClearBuffer::Input);
        }
        if let Err(e) = self.master.write_all(bytes) {
            tracing::debug!(device = %self.device_path, "UWB write failed: {e}");
        }
    }
}

impl Drop for TagPort {
    fn drop(&mut self) {
        if let Some(link) = &self.link {
            let _ = std::fs::remove_file(link);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const VENDOR_NODEFRAME2: &str = "55 04 ac 00 02 01 ba 66 1d 00 06 09 ff de 0a 00 df ff ff \
        e8 03 00 fa ff ff 1a 00 00 00 00 00 c0 12 00 00 00 00 00 00 00 27 ac e2 3c 56 ed 1c 3c \
        d2 70 3b bd 32 57 66 3e 3b cb 1b 41 93 70 61 bd 25 b2 6b 41 a1 22 6c 41 da da 6b 41 6d \
        23 e9 23 70 dd db f7 30 3f 5f d6 31 3f ba 81 1e 3e 47 69 e2 bd 91 9b 40 40 c5 23 00 00 \
        40 40 5c d5 1c 00 00 00 1d 00 6d 13 04 01 00 6b 0c 00 b1 9f a6 66 1d 00 16 45 01 01 ac \
        15 00 b4 a1 a6 66 1d 00 d3 01 01 02 48 1a 00 ca 9f a6 66 1d 00 38 ba 01 03 2b 12 00 c6 \
        a0 a6 66 1d 00 64 40 25";

    fn hex(s: &str) -> Vec<u8> {
        s.split_whitespace()
            .map(|b| u8::from_str_radix(b, 16).unwrap())
            .collect()
    }

    fn f32s<const N: usize>(b: &[u8]) -> [f32; N] {
        std::array::from_fn(|i| f32::from_le_bytes(b[4 * i..4 * i + 4].try_into().unwrap()))
    }

    #[test]
    fn nodeframe2_encoder_reproduces_the_vendor_vector_byte_for_byte() {
        let v = hex(VENDOR_NODEFRAME2);
        let node = |role, id, distance_mm, fp_rssi, rx_rssi, reserved| NodeFrame2Block {
            role,
            id,
            distance_mm,
            fp_rssi,
            rx_rssi,
            system_time_ms: 1_926_822,
            reserved,
        };
        let frame = NodeFrame2 {
            role: 2,
            id: 1,
            system_time_ms: 1_926_842,
            eop: [6, 9, 0xFF],
            position_mm: [2782, -33, 1000],
            velocity: [-6, 26, 0],
            reserved_31: v[31..40].try_into().unwrap(),
            gyro: f32s(&v[40..52]),
            accel: f32s(&v[52..64]),
            reserved_64: v[64..76].try_into().unwrap(),
            euler_cdeg: [
                i16::from_le_bytes([v[76], v[77]]),
                i16::from_le_bytes([v[78], v[79]]),
                i16::from_le_bytes([v[80], v[81]]),
            ],
            quaternion: f32s(&v[82..98]),
            reserved_98: v[98..102].try_into().unwrap(),
            local_time_ms: 9157,
            reserved_106: v[106..116].try_into().unwrap(),
            voltage_mv: 4973,
            nodes: vec![
                node(1, 0, 3179, 0xb1, 0x9f, [0x16, 0x45]),
                node(1, 1, 5548, 0xb4, 0xa1, [0xd3, 0x01]),
                node(1, 2, 6728, 0xca, 0x9f, [0x38, 0xba]),
                node(1, 3, 4651, 0xc6, 0xa0, [0x64, 0x40]),
            ],
        };
        assert_eq!(frame.encode(), v);
    }

    #[test]
    fn nodeframe2_length_and_checksum_follow_the_node_count() {
        let frame = NodeFrame2 {
            nodes: vec![NodeFrame2Block::default(); 3],
            ..Default::default()
        };
        let bytes = frame.encode();
        assert_eq!(bytes.len(), 120 + 13 * 3);
        assert_eq!(
            u16::from_le_bytes([bytes[2], bytes[3]]) as usize,
            bytes.len()
        );
        assert_eq!(bytes[118], 3);
        assert_eq!(
            *bytes.last().unwrap(),
            nlink_checksum(&bytes[..bytes.len() - 1])
        );
    }

    #[test]
    fn int24_fields_saturate_and_encode_negative_values() {
        let mut out = Vec::new();
        push_i24(&mut out, -33);
        push_i24(&mut out, -8_388_000);
        push_i24(&mut out, 1 << 30);
        assert_eq!(out, hex("df ff ff 60 02 80 ff ff 7f"));
    }

    #[test]
    fn lec_line_lists_the_anchor_with_centimetre_range() {
        let line = encode_lec(&[
            MeasuredRange {
                peer: Node::Anchor,
                range_m: 3.444,
                measured_at_s: 0.0,
            },
            MeasuredRange {
                peer: Node::Tag(1),
                range_m: 2.0,
                measured_at_s: 0.0,
            },
        ]);
        assert_eq!(line, b"DIST,1,AN0,0A00,0.00,0.00,0.00,3.44\r\n");
    }

    #[test]
    fn text_lines_carry_address_range_and_power() {
        let text = encode_text(
            &[MeasuredRange {
                peer: Node::Anchor,
                range_m: 2.466,
                measured_at_s: 0.0,
            }],
            -80.5,
        );
        assert_eq!(
            text,
            b"from: A00\t Range: 2.47 m\t RX power: -80.50 dBm\r\n"
        );
    }
}
