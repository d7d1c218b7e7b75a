//! Generic text-line range sources: the DW1000 Arduino library's
//! `from: 1786<TAB> Range: 2.47 m<TAB> RX power: -80.50 dBm` lines (and the older address-less
//! `Range: … Sampling: … Hz` form), and Decawave TREK1000 `mc`/`mr`/`ma` lines, which many
//! DW1000 clones copy. Other lines of the same streams (`ranging init; …`, `blink; …`,
//! `delete inactive device: …`) are ignored and counted.

use std::fmt::Write as _;

use super::DecodeError;
use super::error::ErrorClass;
use super::sample::{PeerId, RawRange, RawRangeSample, SignalQuality};
use super::scan::{LineDecoder, LineFormat};
use super::wire::strict_decimal;

/// Longest line kept, bytes.
pub const LINE_CAPACITY: usize = 512;

/// Text line errors.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TextError {
    /// A range line that does not match its grammar (first 80 chars kept).
    #[error("malformed range line {line:?}")]
    MalformedLine {
        /// The offending line, truncated.
        line: String,
    },
    /// A line longer than [`LINE_CAPACITY`].
    #[error("line of {len} B exceeds {LINE_CAPACITY} B")]
    LineTooLong {
        /// Length of the dropped line, bytes.
        len: usize,
    },
    /// A line that is not UTF-8.
    #[error("line of {len} B is not UTF-8")]
    NotUtf8 {
        /// Line length, bytes.
        len: usize,
    },
}

impl TextError {
    /// Counter class.
    pub fn class(&self) -> ErrorClass {
        match self {
            Self::MalformedLine { .. } | Self::NotUtf8 { .. } => ErrorClass::Syntax,
            Self::LineTooLong { .. } => ErrorClass::Overflow,
        }
    }
}

/// A DW1000-Arduino range line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dw1000Range {
    /// Peer 16-bit short address (absent in the `RangingAnchor` example's output).
    pub from: Option<u16>,
    /// Range, metres (2 decimals; NaN when the firmware printed `nan`/`inf`/`ovf`).
    pub range_m: f64,
    /// Receive power, dBm.
    pub rx_power_dbm: Option<f64>,
    /// Ranging rate reported by the firmware, Hz.
    pub sampling_hz: Option<f64>,
}

/// TREK1000 line type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrekKind {
    /// `mc`: bias-corrected tag↔anchor ranges.
    Mc,
    /// `mr`: raw ranges.
    Mr,
    /// `ma`: anchor↔anchor ranges.
    Ma,
}

impl TrekKind {
    fn as_str(self) -> &'static str {
        match self {
            Self::Mc => "mc",
            Self::Mr => "mr",
            Self::Ma => "ma",
        }
    }
}

/// A TREK1000 `mc`/`mr`/`ma` line: the first six tokens parsed strictly, the rest kept.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TrekLine {
    /// Line type.
    pub kind: TrekKind,
    /// Validity mask: bit i set ⇒ range i valid.
    pub mask: u8,
    /// Ranges to anchors 0..3, mm.
    pub ranges_mm: [u32; 4],
    /// Remaining tokens verbatim (lcount, rseq, rtime, `t0:0`…; clones vary).
    pub tail: Vec<String>,
}

impl TrekLine {
    /// Running report counter (first tail token, 4 hex).
    pub fn lcount(&self) -> Option<u16> {
        self.tail
            .first()
            .and_then(|t| u16::from_str_radix(t, 16).ok())
    }

    /// Range sequence number (second tail token, 2 hex).
    pub fn rseq(&self) -> Option<u8> {
        self.tail
            .get(1)
            .and_then(|t| u8::from_str_radix(t, 16).ok())
    }
}

/// A decoded text line.
#[derive(Debug, Clone, PartialEq)]
pub enum TextFrame {
    /// DW1000-Arduino range.
    Dw1000(Dw1000Range),
    /// TREK1000 line.
    Trek(TrekLine),
}

impl TextFrame {
    /// Appends this line's ranges (before limits). Only `mc` lines yield TREK ranges: `mr` is
    /// not bias-corrected and `ma` ranges are between anchors. An address-less DW1000 line is
    /// reported as peer 0.
    pub fn raw_ranges(&self, out: &mut Vec<RawRangeSample>) {
        match self {
            Self::Dw1000(r) => out.push(RawRangeSample {
                peer: PeerId(u32::from(r.from.unwrap_or(0))),
                peer_role: None,
                range: RawRange::Metres(r.range_m),
                module_time_ms: None,
                signal: r.rx_power_dbm.map(|dbm| SignalQuality {
                    rx_rssi_dbm: Some(dbm),
                    ..SignalQuality::default()
                }),
            }),
            Self::Trek(t) if t.kind == TrekKind::Mc => {
                out.extend(
                    t.ranges_mm
                        .iter()
                        .zip(0u32..)
                        .map(|(mm, i)| RawRangeSample {
                            peer: PeerId(i),
                            peer_role: None,
                            range: if t.mask & (1 << i) != 0 {
                                RawRange::Mm(i64::from(*mm))
                            } else {
                                RawRange::NotMeasured
                            },
                            module_time_ms: None,
                            signal: None,
                        }),
                );
            }
            Self::Trek(_) => {}
        }
    }
}

fn malformed(line: &str) -> DecodeError {
    TextError::MalformedLine {
        line: line.chars().take(80).collect(),
    }
    .into()
}

/// Decimal as printed by Arduino `Serial.print(float)`; `nan`/`inf`/`ovf` become NaN so the
/// limits count them as non-finite.
fn arduino_float(s: &str) -> Option<f64> {
    if matches!(s, "nan" | "inf" | "-inf" | "ovf") {
        return Some(f64::NAN);
    }
    strict_decimal(s)
}

fn parse_dw1000(line: &str) -> Option<Dw1000Range> {
    let tokens: Vec<&str> = line.split_whitespace().collect();
    let mut r = Dw1000Range {
        from: None,
        range_m: f64::NAN,
        rx_power_dbm: None,
        sampling_hz: None,
    };
    let mut have_range = false;
    let mut i = 0usize;
    // Each field is "<label>: <value> <unit>"; units are checked so a garbled line is an error.
    while let Some(tok) = tokens.get(i) {
        let value = tokens.get(i.saturating_add(1)).copied();
        let unit = tokens.get(i.saturating_add(2)).copied();
        match *tok {
            "from:" => {
                let v = value?;
                if v.is_empty() || v.len() > 4 || !v.bytes().all(|b| b.is_ascii_hexdigit()) {
                    return None;
                }
                r.from = Some(u16::from_str_radix(v, 16).ok()?);
                i = i.saturating_add(2);
            }
            "Range:" if unit == Some("m") => {
                r.range_m = arduino_float(value?)?;
                have_range = true;
                i = i.saturating_add(3);
            }
            "power:" if unit == Some("dBm") => {
                r.rx_power_dbm = Some(arduino_float(value?)?);
                i = i.saturating_add(3);
            }
            "Sampling:" if unit == Some("Hz") => {
                r.sampling_hz = Some(arduino_float(value?)?);
                i = i.saturating_add(3);
            }
            "RX" => i = i.saturating_add(1),
            _ => return None,
        }
    }
    have_range.then_some(r)
}

fn parse_trek(tokens: &[&str]) -> Option<TrekLine> {
    let kind = match *tokens.first()? {
        "mc" => TrekKind::Mc,
        "mr" => TrekKind::Mr,
        "ma" => TrekKind::Ma,
        _ => return None,
    };
    let hex = |t: &str, width: usize| {
        (t.len() == width && t.bytes().all(|b| b.is_ascii_hexdigit()))
            .then(|| u32::from_str_radix(t, 16).ok())
            .flatten()
    };
    let mask = u8::try_from(hex(tokens.get(1)?, 2)?).ok()?;
    let mut ranges_mm = [0u32; 4];
    for (i, r) in ranges_mm.iter_mut().enumerate() {
        *r = hex(tokens.get(i.saturating_add(2))?, 8)?;
    }
    Some(TrekLine {
        kind,
        mask,
        ranges_mm,
        tail: tokens
            .get(6..)
            .unwrap_or(&[])
            .iter()
            .map(|t| (*t).to_owned())
            .collect(),
    })
}

impl LineFormat for TextFrame {
    const LINE_CAPACITY: usize = LINE_CAPACITY;

    fn parse(bytes: &[u8]) -> Option<Result<Self, DecodeError>> {
        let Ok(line) = std::str::from_utf8(bytes) else {
            return Some(Err(TextError::NotUtf8 { len: bytes.len() }.into()));
        };
        let line = line.trim();
        let tokens: Vec<&str> = line.split_whitespace().collect();
        if matches!(tokens.first(), Some(&("mc" | "mr" | "ma"))) {
            return Some(
                parse_trek(&tokens)
                    .map(TextFrame::Trek)
                    .ok_or_else(|| malformed(line)),
            );
        }
        if tokens.contains(&"Range:") {
            return Some(
                parse_dw1000(line)
                    .map(TextFrame::Dw1000)
                    .ok_or_else(|| malformed(line)),
            );
        }
        None
    }

    fn too_long(len: usize) -> DecodeError {
        TextError::LineTooLong { len }.into()
    }
}

/// Streaming decoder for text range lines, with a [`LINE_CAPACITY`] line bound; lines that
/// carry no range (status messages, blank lines) are counted as ignored.
pub type TextDecoder = LineDecoder<TextFrame>;

/// Encodes a DW1000-Arduino line as the library examples print it (CRLF).
pub fn encode_dw1000_line(r: &Dw1000Range) -> String {
    let mut s = String::new();
    let mut fields = Vec::new();
    if let Some(from) = r.from {
        fields.push(format!("from: {from:X}"));
    }
    fields.push(format!("Range: {:.2} m", r.range_m));
    if let Some(p) = r.rx_power_dbm {
        fields.push(format!("RX power: {p:.2} dBm"));
    }
    if let Some(hz) = r.sampling_hz {
        fields.push(format!("Sampling: {hz:.2} Hz"));
    }
    s.push_str(&fields.join("\t "));
    s.push_str("\r\n");
    s
}

/// Encodes a TREK1000 line (lowercase hex, CRLF).
pub fn encode_trek_line(t: &TrekLine) -> String {
    let mut s = format!("{} {:02x}", t.kind.as_str(), t.mask);
    for r in t.ranges_mm {
        // Cannot fail: a String sink.
        let _ = write!(s, " {r:08x}");
    }
    for tok in &t.tail {
        // Cannot fail: a String sink.
        let _ = write!(s, " {tok}");
    }
    s.push_str("\r\n");
    s
}

/// Encodes any text frame.
pub fn encode(frame: &TextFrame) -> String {
    match frame {
        TextFrame::Dw1000(r) => encode_dw1000_line(r),
        TextFrame::Trek(t) => encode_trek_line(t),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::uwb::DecodeError;
    use crate::uwb::test_support::{
        Rng, assert_same_at_every_chunk_size, decode_bytes, fuzz_decoder, mutate,
    };
    use proptest::prelude::*;

    const FROM: &str = "from: 1786\t Range: 2.47 m\t RX power: -80.50 dBm";

    fuzz_decoder!(
        random_and_mutated_lines_never_panic,
        50_000,
        700,
        TextDecoder::new(),
        format!("{FROM}\n{MC}\n"),
        b"\n\r :mcfromRange0f.-"
    );
    const OLD: &str = "Range: 2.47 m\t RX power: -80.50 dBm\t Sampling: 9.87 Hz";
    const MC: &str = "mc 0f 00000663 000005a3 00000512 000004cb 095f c1 00024c24 a0:0";

    fn lines(s: &str) -> Vec<Result<TextFrame, DecodeError>> {
        decode_bytes(&mut TextDecoder::new(), s.as_bytes())
    }

    #[test]
    fn dw1000_example_decodes_to_documented_values() {
        let out = lines(&format!("{FROM}\r\n{OLD}\r\n"));
        assert_eq!(
            out,
            vec![
                Ok(TextFrame::Dw1000(Dw1000Range {
                    from: Some(0x1786),
                    range_m: 2.47,
                    rx_power_dbm: Some(-80.5),
                    sampling_hz: None
                })),
                Ok(TextFrame::Dw1000(Dw1000Range {
                    from: None,
                    range_m: 2.47,
                    rx_power_dbm: Some(-80.5),
                    sampling_hz: Some(9.87)
                })),
            ]
        );
        for (frame, line) in out.iter().zip([FROM, OLD]) {
            assert_eq!(encode(frame.as_ref().unwrap()), format!("{line}\r\n"));
        }
    }

    #[test]
    fn trek_mc_example_decodes_to_documented_values() {
        let out = lines(&format!("{MC}\r\n"));
        let [Ok(TextFrame::Trek(t))] = out.as_slice() else {
            panic!("{out:?}")
        };
        assert_eq!((t.kind, t.mask), (TrekKind::Mc, 0x0f));
        assert_eq!(t.ranges_mm, [1635, 1443, 1298, 1227]);
        assert_eq!((t.lcount(), t.rseq()), (Some(0x095f), Some(0xc1)));
        assert_eq!(encode_trek_line(t), format!("{MC}\r\n"));
        let mut raw = Vec::new();
        out[0].as_ref().unwrap().raw_ranges(&mut raw);
        assert_eq!(
            raw.iter().map(|r| r.range).collect::<Vec<_>>(),
            [1635, 1443, 1298, 1227].map(RawRange::Mm)
        );
    }

    #[test]
    fn masked_trek_ranges_are_not_measured() {
        let out = lines("mc 05 00000663 000005a3 00000512 000004cb\n");
        let mut raw = Vec::new();
        out[0].as_ref().unwrap().raw_ranges(&mut raw);
        assert_eq!(raw[1].range, RawRange::NotMeasured);
        assert_eq!(raw[2].range, RawRange::Mm(1298));
    }

    #[test]
    fn status_lines_are_ignored() {
        let mut d = TextDecoder::new();
        let s = "ranging init; 1 device added ! ->  short:1786\nblink; 1 device added ! ->  short:1786\ndelete inactive device: 1786\n\n";
        assert!(decode_bytes(&mut d, s.as_bytes()).is_empty());
        assert_eq!(d.ignored_lines(), 4);
    }

    #[test]
    fn garbled_lines_are_errors_and_the_next_line_survives() {
        let s = format!(
            "from: 17zz\t Range: 2.47 m\nmc 0f 0663\nfrom: 1786 Range: x m\n\u{ff}\u{fe}\n{FROM}\n"
        );
        let mut bytes = s.into_bytes();
        bytes.extend(b"\xff\xfe\n");
        bytes.extend(FROM.as_bytes());
        bytes.push(b'\n');
        let out = decode_bytes(&mut TextDecoder::new(), &bytes);
        let errs = out.iter().filter(|r| r.is_err()).count();
        assert_eq!(errs, 4, "{out:?}");
        assert!(matches!(out.last(), Some(Ok(TextFrame::Dw1000(_)))));
    }

    #[test]
    fn negative_and_nan_ranges_decode_for_the_limits_to_reject() {
        let out = lines("from: 1 Range: -3.20 m\nfrom: 1 Range: nan m\n");
        let ranges: Vec<_> = out
            .iter()
            .map(|r| match r {
                Ok(TextFrame::Dw1000(d)) => d.range_m,
                _ => panic!("{r:?}"),
            })
            .collect();
        assert_eq!(ranges[0], -3.2);
        assert!(ranges[1].is_nan());
    }

    #[test]
    fn drops_line_longer_than_buffer() {
        let s = format!("{}\n{FROM}\n", "x".repeat(2000));
        let out = lines(&s);
        assert!(matches!(
            out[0],
            Err(DecodeError::Text(TextError::LineTooLong { len: 2000 }))
        ));
        assert!(matches!(out[1], Ok(TextFrame::Dw1000(_))));
    }

    #[test]
    fn text_stream_decodes_identically_at_every_chunk_size() {
        let s = format!("{FROM}\r\nblink; x\r\n{MC}\r\n{OLD}\r\nmc zz\r\n{FROM}\n");
        assert_same_at_every_chunk_size(TextDecoder::new, s.as_bytes());
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 50_000, max_shrink_iters: 200, ..ProptestConfig::default() })]

        #[test]
        fn mutated_line_is_followed_by_a_recovered_line(seed in any::<u64>()) {
            let muts = Rng::new(seed).mutations(6);
            let mut s = mutate(MC.as_bytes(), &muts);
            s.extend(format!("\n{FROM}\n").as_bytes());
            let out = lines(std::str::from_utf8(&s).unwrap_or(""));
            if std::str::from_utf8(&s).is_ok() {
                prop_assert!(matches!(out.last(), Some(Ok(TextFrame::Dw1000(_)))));
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 2_000, ..ProptestConfig::default() })]

        #[test]
        fn lines_round_trip(from in proptest::option::of(any::<u16>()), cm in -99_999i32..99_999, dbm in proptest::option::of(-12_000i32..0), mask in any::<u8>(), r in any::<[u32; 4]>()) {
            let d = TextFrame::Dw1000(Dw1000Range { from, range_m: f64::from(cm) / 100.0, rx_power_dbm: dbm.map(|v| f64::from(v) / 100.0), sampling_hz: None });
            let t = TextFrame::Trek(TrekLine { kind: TrekKind::Mc, mask, ranges_mm: r, tail: vec!["095f".into(), "c1".into()] });
            for f in [d, t] {
                let text = encode(&f);
                let out = lines(&text);
                prop_assert_eq!(out.len(), 1);
                prop_assert_eq!(encode(out[0].as_ref().unwrap()), text);
            }
        }
    }
}
