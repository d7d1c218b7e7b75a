//! Unit tests of `nlink.rs`.

use super::*;
use crate::uwb::test_support::{Rng, assert_same_at_every_chunk_size, decode_bytes, hex, mutate};
use crate::uwb::{DecodeError, FrameDecoder};
use proptest::prelude::*;

/// §1.6 (a): vendor NodeFrame2 test vector, tag 1 with four anchors, 172 B.
pub(crate) fn vendor_node_frame2() -> Vec<u8> {
    hex(include_str!("../../tests/vectors/nlink-nodeframe2.hex"))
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
