//! TLV (generic) mode: the binary `dwm_loc_get` response (PANS R2 and the LEAPS RTLS variant),
//! its decoder and its encoder.
//!
//! TLV responses carry no checksum and no overall length, so a `loc_get` response is only
//! accepted when its complete TLV sequence (`40 01 00`, `41 0d …`, `49|48 L …`) is present and
//! every length agrees with its entry count.

use super::{Dwm1001Error, TLV_BUFFER_CAPACITY};
use crate::uwb::sample::{PeerId, RawRange, RawRangeSample, SignalQuality};
use crate::uwb::scan::{BinaryDecoder, BinaryFormat, Candidate};
use crate::uwb::wire::Cursor;

const TLV_RET: u8 = 0x40;
const TLV_POS: u8 = 0x41;
const TLV_ANCHOR_DIST: u8 = 0x48;
const TLV_TAG_DIST: u8 = 0x49;
/// Highest documented TLV error code (5 = operation not permitted).
const MAX_ERR_CODE: u8 = 5;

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

/// Decides on the candidate response at the start of `d` (`d[0]` is `0x40`).
fn inspect_tlv(d: &[u8]) -> Candidate<TlvFrame> {
    use Candidate::*;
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
        Some(found) if found != expected => Some(Reject(
            Dwm1001Error::UnexpectedTlv { expected, found }.into(),
        )),
        Some(_) => None,
    };
    if let Some(r) = expect(3, TLV_POS) {
        return r;
    }
    match at(4) {
        None => return NeedMore,
        Some(13) => {}
        Some(len) => {
            return Reject(
                Dwm1001Error::BadTlvLength {
                    tlv_type: TLV_POS,
                    len,
                }
                .into(),
            );
        }
    }
    let (t, len) = match (at(18), at(19)) {
        (None, _) => return NeedMore,
        (Some(t), _) if t != TLV_TAG_DIST && t != TLV_ANCHOR_DIST => {
            return Reject(
                Dwm1001Error::UnexpectedTlv {
                    expected: TLV_TAG_DIST,
                    found: t,
                }
                .into(),
            );
        }
        (Some(_), None) => return NeedMore,
        (Some(t), Some(len)) => (t, len),
    };
    let value_end = 20usize.saturating_add(usize::from(len));
    let value_so_far = d.get(20..value_end.min(d.len())).unwrap_or(&[]);
    let (layout, n) = match ranging_layout(t, len, value_so_far) {
        Err(e) => return Reject(e.into()),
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
        _ => Reject(Dwm1001Error::BadTlvLength { tlv_type: t, len }.into()),
    }
}

impl BinaryFormat for TlvFrame {
    const BUFFER_CAPACITY: usize = TLV_BUFFER_CAPACITY;

    fn is_start(byte: u8) -> bool {
        byte == TLV_RET
    }

    fn inspect(data: &[u8]) -> Candidate<Self> {
        inspect_tlv(data)
    }
}

/// Streaming decoder for TLV-mode responses, with a [`TLV_BUFFER_CAPACITY`] buffer.
pub type TlvDecoder = BinaryDecoder<TlvFrame>;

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

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::uwb::DecodeError;
    use crate::uwb::dwm1001::fixtures::loc_get_example;
    use crate::uwb::test_support::{
        Rng, assert_same_at_every_chunk_size, decode_bytes, fuzz_decoder, hex, mutate,
    };
    use proptest::prelude::*;

    fuzz_decoder!(
        tlv_random_and_mutated_input_never_panics,
        50_000,
        300,
        TlvDecoder::new(),
        loc_get_example(),
        &[0x40, 0x01, 0x00, 0x41, 0x0d, 0x49, 0x48, 0x15]
    );

    fn tlv(b: &[u8]) -> Vec<Result<TlvFrame, DecodeError>> {
        decode_bytes(&mut TlvDecoder::new(), b)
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

    /// §2.3 vendor `pos_get` response bytes (LEAPS docs): ok, (2.635, 1.055, 3.740) m, qf 100.
    const VENDOR_POS_GET: &str = "40 01 00 41 0D 4B 0A 00 00 1F 04 00 00 9C 0E 00 00 64";

    fn pos(x_mm: i32, y_mm: i32, z_mm: i32, qf_pct: u8) -> TlvPosition {
        TlvPosition {
            x_mm,
            y_mm,
            z_mm,
            qf_pct,
        }
    }

    /// Decodes `bytes` as exactly one `loc_get` response.
    fn only_loc_get(bytes: &[u8]) -> LocGet {
        let out = tlv(bytes);
        let [Ok(TlvFrame::LocGet(l))] = out.as_slice() else {
            panic!("{out:?}")
        };
        l.clone()
    }

    #[test]
    fn vendor_position_bytes_decode_to_the_documented_position() {
        // The vendor's position TLV, followed by an empty tag ranging TLV (n = 0).
        let mut bytes = hex(VENDOR_POS_GET);
        bytes.extend(hex("49 01 00"));
        let l = only_loc_get(&bytes);
        assert_eq!(l.position, pos(2635, 1055, 3740, 100));
        assert_eq!(l.ranging, TlvRanging::Tag(vec![]));
    }

    #[test]
    fn leaps_response_written_from_the_layout_decodes_to_its_fields() {
        // LEAPS RTLS `0x49`: timestamp u32, flags u8, count u8, then per anchor {position 13 B,
        // addr u16, distance u32 mm, pqf u8}; four anchors give L = 6 + 80 = 0x56 (as in the
        // LEAPS example `49 56`).
        let bytes = hex(&format!(
            "{VENDOR_POS_GET} | 49 56 | 10 27 00 00 | 01 | 04
             00 00 00 00 00 00 00 00 d0 07 00 00 64 | 51 11 | 29 09 00 00 | 64
             88 13 00 00 00 00 00 00 d0 07 00 00 64 | a8 0c | ac 0f 00 00 | 61
             88 13 00 00 88 13 00 00 d0 07 00 00 64 | 01 20 | e8 03 00 00 | 50
             00 00 00 00 88 13 00 00 00 00 00 00 5a | ff 7f | 00 00 01 00 | 0a"
        ));
        assert_eq!(bytes.len(), 3 + 15 + 2 + 86);
        let l = only_loc_get(&bytes);
        assert_eq!(l.position, pos(2635, 1055, 3740, 100));
        let TlvRanging::Leaps {
            timestamp,
            flags,
            anchors,
        } = &l.ranging
        else {
            panic!("{l:?}")
        };
        assert_eq!((*timestamp, *flags), (10_000, 1));
        let got: Vec<_> = anchors
            .iter()
            .map(|a| (a.addr, a.distance_mm, a.dist_qf_pct, a.anchor_pos))
            .collect();
        assert_eq!(
            got,
            [
                (0x1151, 2345, 100, pos(0, 0, 2000, 100)),
                (0x0CA8, 4012, 97, pos(5000, 0, 2000, 100)),
                (0x2001, 1000, 80, pos(5000, 5000, 2000, 100)),
                (0x7FFF, 65_536, 10, pos(0, 5000, 0, 90)),
            ]
        );
        assert_eq!(encode_tlv(&TlvFrame::LocGet(l)), bytes);
    }

    #[test]
    fn anchor_side_responses_written_from_the_layout_decode_with_either_address_width() {
        // `0x48` on an anchor at (5, 0, 2) m: n × {tag address, distance u32 mm, qf u8}, the
        // address 8 B (Decawave host API, L = 1 + 13n) or 2 B (some parsers, L = 1 + 7n).
        let anchor = "40 01 00 | 41 0d 88 13 00 00 00 00 00 00 d0 07 00 00 64";
        let long = hex(&format!(
            "{anchor} | 48 1b 02
             08 07 06 05 04 03 02 01 | dc 05 00 00 | 5f
             34 12 00 00 00 00 ca de | 2c 01 00 00 | 32"
        ));
        let short = hex(&format!(
            "{anchor} | 48 16 03
             34 12 | dc 05 00 00 | 5f
             78 56 | 2c 01 00 00 | 32
             bc 9a | 10 27 00 00 | 00"
        ));
        let tag = |addr, distance_mm, qf_pct| TlvTagRange {
            addr,
            distance_mm,
            qf_pct,
        };
        for (bytes, width, tags) in [
            (
                &long,
                TagAddrWidth::Long,
                vec![
                    tag(0x0102_0304_0506_0708, 1500, 95),
                    tag(0xDECA_0000_0000_1234, 300, 50),
                ],
            ),
            (
                &short,
                TagAddrWidth::Short,
                vec![
                    tag(0x1234, 1500, 95),
                    tag(0x5678, 300, 50),
                    tag(0x9ABC, 10_000, 0),
                ],
            ),
        ] {
            let l = only_loc_get(bytes);
            assert_eq!(l.position, pos(5000, 0, 2000, 100));
            assert_eq!(l.ranging, TlvRanging::Anchor { width, tags });
            assert_eq!(&encode_tlv(&TlvFrame::LocGet(l)), bytes);
        }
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

    proptest! {
        #![proptest_config(ProptestConfig { cases: 50_000, max_shrink_iters: 200, ..ProptestConfig::default() })]

        #[test]
        fn mutated_tlv_is_followed_by_a_recovered_response(seed in any::<u64>()) {
            let muts = Rng::new(seed).mutations(6);
            let good = loc_get_example();
            // No checksum: a mutated response may decode to anything, and a candidate in it may
            // claim up to the longest response (20 + 255 B). Past that many bytes of padding it
            // can no longer reach the good response, which must then come out once, and last.
            let mut junk = mutate(&good, &muts);
            junk.extend([0u8; 20 + 255]);
            let mut s = junk.clone();
            s.extend(&good);
            s.extend([0u8; TLV_BUFFER_CAPACITY]);
            let mut want = tlv(&junk);
            want.push(Ok(tlv(&good).remove(0).unwrap()));
            prop_assert_eq!(tlv(&s), want);
        }
    }
}
