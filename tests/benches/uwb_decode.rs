//! Decoder throughput per protocol, MB/s, through `RangeDecoder` (framing, checks, limits).
//! Run with `cargo bench --bench uwb_decode`.

use std::hint::black_box;
use std::time::{Duration, Instant};

use rangedock::uwb::dwm1001::{
    DistLine, LocGet, ShellAnchor, ShellPosition, TlvAnchorRange, TlvFrame, TlvPosition,
    TlvRanging, encode_dist_line, encode_tlv,
};
use rangedock::uwb::nlink::{Node2, NodeFrame2, Rssi, encode_node_frame2};
use rangedock::uwb::sample::NodeRole;
use rangedock::uwb::text::{Dw1000Range, encode_dw1000_line};
use rangedock::uwb::{Protocol, RangeDecoder, RangeLimits};

fn node_frame2() -> Vec<u8> {
    let nodes = (0..4)
        .map(|i| Node2 {
            role: NodeRole::ANCHOR,
            id: i,
            distance_mm: 3000 + i32::from(i) * 1000,
            fp_rssi: Rssi(0xb1),
            rx_rssi: Rssi(0x9f),
            system_time_ms: 1_926_822,
            reserved: [0; 2],
        })
        .collect();
    encode_node_frame2(&NodeFrame2 {
        role: NodeRole::TAG,
        id: 1,
        system_time_ms: 1_926_842,
        eop_cm: [6, 9, 255],
        pos_mm: [2782, -33, 1000],
        vel_100um_s: [-6, 26, 0],
        reserved_31: [0; 9],
        gyro_rad_s: [0.0; 3],
        accel_m_s2: [0.0, 0.0, 9.8],
        reserved_64: [0; 12],
        euler_cdeg: [0; 3],
        quaternion: [1.0, 0.0, 0.0, 0.0],
        reserved_98: [0; 4],
        local_time_ms: 9157,
        reserved_106: [0; 10],
        voltage_mv: 4973,
        nodes,
    })
}

fn stream(unit: &[u8]) -> Vec<u8> {
    unit.iter().copied().cycle().take(4 << 20).collect()
}

fn main() {
    let anchor = TlvAnchorRange {
        addr: 0x1151,
        distance_mm: 2345,
        dist_qf_pct: 100,
        anchor_pos: TlvPosition::default(),
    };
    let cases = [
        (Protocol::Nlink, stream(&node_frame2())),
        (
            Protocol::Dwm1001Shell,
            stream(
                encode_dist_line(&DistLine {
                    declared: 4,
                    anchors: (0..4)
                        .map(|i| ShellAnchor {
                            index: i,
                            addr: 0x022E + u16::from(i),
                            anchor_pos_m: [7.94, 8.03, 0.0],
                            distance_m: 3.44,
                        })
                        .collect(),
                    position: Some(ShellPosition {
                        pos_m: [6.95, 5.37, -1.97],
                        qf_pct: 52,
                    }),
                    corrupted_tokens: 0,
                })
                .as_bytes(),
            ),
        ),
        (
            Protocol::Dwm1001Tlv,
            stream(&encode_tlv(&TlvFrame::LocGet(LocGet {
                position: TlvPosition::default(),
                ranging: TlvRanging::Tag(vec![anchor; 4]),
            }))),
        ),
        (
            Protocol::Text,
            stream(
                encode_dw1000_line(&Dw1000Range {
                    from: Some(0x1786),
                    range_m: 2.47,
                    rx_power_dbm: Some(-80.5),
                    sampling_hz: None,
                })
                .as_bytes(),
            ),
        ),
    ];
    println!("decoder throughput (4 MiB stream, 4 KiB reads, best of 5):");
    for (protocol, bytes) in cases {
        let mut best = Duration::MAX;
        let mut samples = 0;
        for _ in 0..5 {
            let mut d = RangeDecoder::new(protocol, RangeLimits::default());
            let mut out = Vec::new();
            let start = Instant::now();
            for chunk in bytes.chunks(4096) {
                d.decode(black_box(chunk), Duration::ZERO, &mut out);
                samples = out.len();
                out.clear();
            }
            best = best.min(start.elapsed());
            black_box(d.counters());
        }
        let mb_s = bytes.len() as f64 / 1e6 / best.as_secs_f64();
        println!(
            "  {:<14} {:>8.1} MB/s  ({} samples in last read)",
            protocol.name(),
            mb_s,
            samples
        );
    }
}
