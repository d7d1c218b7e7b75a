//! Shell mode: `lec` CSV lines (`lep` and `les` output tolerated), their decoder and encoders.

use std::fmt::Write as _;

use super::{Dwm1001Error, LINE_CAPACITY, malformed};
use crate::uwb::DecodeError;
use crate::uwb::sample::{PeerId, RawRange, RawRangeSample};
use crate::uwb::scan::{LineDecoder, LineFormat};
use crate::uwb::wire::strict_decimal as decimal;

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

impl LineFormat for ShellRecord {
    const LINE_CAPACITY: usize = LINE_CAPACITY;

    /// `None` for lines that are not location output (prompt, echo, `si` output…).
    fn parse(bytes: &[u8]) -> Option<Result<Self, DecodeError>> {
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

    fn too_long(len: usize) -> DecodeError {
        Dwm1001Error::LineTooLong { len }.into()
    }
}

/// Streaming decoder for shell output, with a [`LINE_CAPACITY`] line bound; lines that are not
/// location output (echo, prompt, other commands) are counted as ignored.
pub type ShellDecoder = LineDecoder<ShellRecord>;

fn put_xyz(s: &mut String, p: &[f64; 3]) {
    // Cannot fail: a String sink.
    let _ = write!(s, "{:.2},{:.2},{:.2}", p[0], p[1], p[2]);
}

/// Encodes a `lec` line as the firmware prints it (2 decimals, uppercase hex, CRLF).
pub fn encode_dist_line(d: &DistLine) -> String {
    let mut s = format!("DIST,{}", d.declared);
    for a in &d.anchors {
        // Cannot fail: a String sink.
        let _ = write!(s, ",AN{},{:04X},", a.index, a.addr);
        put_xyz(&mut s, &a.anchor_pos_m);
        // Cannot fail: a String sink.
        let _ = write!(s, ",{:.2}", a.distance_m);
    }
    if let Some(p) = &d.position {
        s.push_str(",POS,");
        put_xyz(&mut s, &p.pos_m);
        // Cannot fail: a String sink.
        let _ = write!(s, ",{}", p.qf_pct);
    }
    s.push_str("\r\n");
    s
}

/// Encodes a tag `lep` line.
pub fn encode_lep_line(p: &ShellPosition) -> String {
    let mut s = String::from("POS,");
    put_xyz(&mut s, &p.pos_m);
    // Cannot fail: a String sink.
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
            // Cannot fail: a String sink.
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
        // Cannot fail: a String sink.
        let _ = write!(s, ",{}]", p.qf_pct);
        parts.push(s);
    }
    let mut s = parts.join(" ");
    s.push_str("\r\n");
    s
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::uwb::DecodeError;
    use crate::uwb::dwm1001::fixtures::LEC;
    use crate::uwb::test_support::{assert_same_at_every_chunk_size, decode_bytes, fuzz_decoder};
    use proptest::prelude::*;

    fuzz_decoder!(
        shell_random_and_mutated_input_never_panics,
        100_000,
        700,
        ShellDecoder::new(),
        format!("{LEC}\r\n{LES}\n"),
        b"\n\r,DIST[]=AN.-0"
    );

    const LES: &str =
        "022E[7.94,8.03,0.00]=3.38 9280[7.95,0.00,0.00]=5.49 le_us=3082 est[6.97,5.17,-1.77,53]";

    fn shell(s: &str) -> Vec<Result<ShellRecord, DecodeError>> {
        decode_bytes(&mut ShellDecoder::new(), s.as_bytes())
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
