//! UWB tag emulator: per vehicle, the frames a real tag would stream over its serial port,
//! with ranges from [`rangedock::plant::RangeModel`] (noise, NLOS outliers, dropouts, stuck).
//!
//! Byte formats (`uwb.md`): Nooploop NLink NodeFrame2 (§1.2), DWM1001 shell `lec` lines (§2.2)
//! and the DW1000 Arduino text line (§4.1), all produced by the encoders of `rangedock::uwb`, the
//! same module whose decoders the service reads them with (and whose tests hold them byte-exact
//! against the vendor vectors).
//!
//! Node ids on the air: the anchor is role 1 (ANCHOR) id 0; the tag on vehicle k (0-based) is
//! role 2 (TAG) id k + 1, so every id is unique in the network.

use std::io::Write;
use std::path::{Path, PathBuf};

use rangedock::plant::{RangeModel, RangeModelParams};
use rangedock::sim::rng::SimRng;
use rangedock::uwb::NodeRole;
use rangedock::uwb::dwm1001::{DistLine, ShellAnchor, encode_dist_line};
use rangedock::uwb::nlink::{Node2, NodeFrame2, Rssi, encode_node_frame2};
use rangedock::uwb::text::{Dw1000Range, encode_dw1000_line};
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
    let anchors: Vec<ShellAnchor> = ranges
        .iter()
        .filter(|r| r.peer == Node::Anchor)
        .enumerate()
        .map(|(i, r)| ShellAnchor {
            index: i.min(255) as u8,
            addr: short_address(r.peer),
            anchor_pos_m: [0.0; 3],
            distance_m: r.range_m,
        })
        .collect();
    encode_dist_line(&DistLine {
        declared: anchors.len().min(255) as u8,
        anchors,
        position: None,
        corrupted_tokens: 0,
    })
    .into_bytes()
}

/// DW1000 Arduino text: one line per range.
pub fn encode_text(ranges: &[MeasuredRange], rx_power_dbm: f64) -> Vec<u8> {
    ranges
        .iter()
        .flat_map(|r| {
            encode_dw1000_line(&Dw1000Range {
                from: Some(short_address(r.peer)),
                range_m: r.range_m,
                rx_power_dbm: Some(rx_power_dbm),
                sampling_hz: None,
            })
            .into_bytes()
        })
        .collect()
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

    /// Never reports `peer` (out of its UWB range: walls, distance, antenna pattern).
    pub fn hide_peer(&mut self, peer: Node) {
        self.pairs.retain(|(p, _)| *p != peer);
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
            UwbProtocol::Nodeframe2 => encode_node_frame2(&self.nodeframe2(&ranges, now_s)),
            UwbProtocol::Lec => encode_lec(&ranges),
            UwbProtocol::Text => encode_text(&ranges, -80.5),
        })
    }

    fn nodeframe2(&self, ranges: &[MeasuredRange], now_s: f64) -> NodeFrame2 {
        let ms = |t: f64| ((t.max(0.0)) * 1000.0) as u64 as u32;
        let (role, id) = node_role_id(Node::Tag(self.vehicle));
        NodeFrame2 {
            role: NodeRole(role),
            id,
            system_time_ms: ms(now_s),
            // One anchor gives no position solution: precision unavailable, position 0.
            eop_cm: [0xFF; 3],
            pos_mm: [0; 3],
            vel_100um_s: [0; 3],
            reserved_31: [0; 9],
            gyro_rad_s: [0.0; 3],
            accel_m_s2: [0.0, 0.0, crate::world::GRAVITY_M_S2 as f32],
            reserved_64: [0; 12],
            euler_cdeg: [0; 3],
            quaternion: [1.0, 0.0, 0.0, 0.0],
            reserved_98: [0; 4],
            local_time_ms: ms(now_s - self.boot_s),
            reserved_106: [0; 10],
            voltage_mv: 4950,
            nodes: ranges
                .iter()
                .map(|r| {
                    let (role, id) = node_role_id(r.peer);
                    Node2 {
                        role: NodeRole(role),
                        id,
                        // i24 on the wire: saturate rather than wrap.
                        distance_mm: (r.range_m * 1000.0)
                            .round()
                            .clamp(-8_388_607.0, 8_388_607.0)
                            as i32,
                        fp_rssi: Rssi(170),
                        rx_rssi: Rssi(161),
                        system_time_ms: ms(r.measured_at_s),
                        reserved: [0; 2],
                    }
                })
                .collect(),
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
                // What keeps it from going makes the symlink below fail, with that error.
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
            // A failed discard only leaves the stale bytes; the next frame tries again.
            let _ = self.slave.clear(ClearBuffer::Input);
        }
        if let Err(e) = self.master.write_all(bytes) {
            tracing::debug!(device = %self.device_path, "UWB write failed: {e}");
        }
    }
}

impl Drop for TagPort {
    fn drop(&mut self) {
        if let Some(link) = &self.link
            && let Err(e) = std::fs::remove_file(link)
            && e.kind() != std::io::ErrorKind::NotFound
        {
            tracing::warn!(link = %link.display(), "cannot remove the UWB tag's symlink: {e}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nodeframe2_frames_decode_to_the_measured_ranges() {
        use rangedock::uwb::{Protocol, RangeDecoder, RangeLimits};
        let model = TagModel::new(
            0,
            1,
            UwbProtocol::Nodeframe2,
            25.0,
            RangeModelParams::default(),
            1,
        );
        let frame = encode_node_frame2(&model.nodeframe2(
            &[MeasuredRange {
                peer: Node::Anchor,
                range_m: 7.0711,
                measured_at_s: 1.0,
            }],
            1.02,
        ));
        let mut decoder = RangeDecoder::new(Protocol::Nlink, RangeLimits::default());
        let mut samples = Vec::new();
        decoder.decode(&frame, std::time::Duration::ZERO, &mut samples);
        assert_eq!(samples.len(), 1, "{:?}", decoder.counters());
        assert!((samples[0].range_m - 7.071).abs() < 1e-9);
        assert_eq!(samples[0].peer.0, 0);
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
