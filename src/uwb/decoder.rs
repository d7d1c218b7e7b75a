//! From bytes of any supported protocol to [`RangeSample`]s, with counters.

use std::time::Duration;

use super::dwm1001::{ShellDecoder, ShellRecord, TlvDecoder, TlvFrame};
use super::error::ErrorClass;
use super::limits::{LimitCounters, RangeLimits};
use super::nlink::NlinkDecoder;
use super::sample::{Protocol, RangeSample, RawRangeSample};
use super::text::TextDecoder;
use super::{DecodeError, FrameDecoder};

/// Health counters of one decoder (monotonic; saturating).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct UwbCounters {
    /// Bytes fed in.
    pub bytes_in: u64,
    /// Bytes skipped while searching for a frame start (binary protocols).
    pub bytes_skipped: u64,
    /// Frames or lines that decoded.
    pub frames_ok: u64,
    /// Valid frames without ranges (other NLink types, positions, TLV refusals) and ignored
    /// text lines.
    pub frames_without_ranges: u64,
    /// Checksum / tail byte failures.
    pub checksum_errors: u64,
    /// Length or count contradictions.
    pub length_errors: u64,
    /// Text grammar failures and unexpected TLVs.
    pub syntax_errors: u64,
    /// Lines longer than the buffer.
    pub overflow_errors: u64,
    /// Corrupted entries inside otherwise usable shell lines.
    pub corrupted_entries: u64,
    /// TLV requests the module refused (`40 01 <code≠0>`).
    pub device_errors: u64,
    /// Samples delivered.
    pub samples_ok: u64,
    /// Ranges rejected by the limits, per reason.
    pub limits: LimitCounters,
}

impl UwbCounters {
    /// Sum of all decode error counters.
    pub fn decode_errors(&self) -> u64 {
        [
            self.checksum_errors,
            self.length_errors,
            self.syntax_errors,
            self.overflow_errors,
        ]
        .iter()
        .fold(0u64, |a, b| a.saturating_add(*b))
    }
}

fn bump(c: &mut u64) {
    *c = c.saturating_add(1);
}

/// Runs one decoder over `bytes`, counting frames and errors; `extract` appends a frame's
/// ranges. Returns the decoder's skipped-byte total.
fn feed<D: FrameDecoder>(
    d: &mut D,
    bytes: &[u8],
    counters: &mut UwbCounters,
    last_error: &mut Option<DecodeError>,
    raw: &mut Vec<RawRangeSample>,
    mut extract: impl FnMut(&D::Frame, &mut Vec<RawRangeSample>, &mut UwbCounters),
) -> u64 {
    super::decode_all(d, bytes, |r| match r {
        Ok(f) => {
            let n = raw.len();
            extract(&f, raw, counters);
            bump(&mut counters.frames_ok);
            if raw.len() == n {
                bump(&mut counters.frames_without_ranges);
            }
        }
        Err(e) => {
            bump(match e.class() {
                ErrorClass::Checksum => &mut counters.checksum_errors,
                ErrorClass::Length => &mut counters.length_errors,
                ErrorClass::Syntax => &mut counters.syntax_errors,
                ErrorClass::Overflow => &mut counters.overflow_errors,
            });
            *last_error = Some(e);
        }
    });
    d.bytes_skipped()
}

#[derive(Debug, Clone)]
enum Inner {
    Nlink(NlinkDecoder),
    Shell(ShellDecoder),
    Tlv(TlvDecoder),
    Text(TextDecoder),
}

/// Protocol decoder plus limits: bytes in, [`RangeSample`]s out.
#[derive(Debug, Clone)]
pub struct RangeDecoder {
    protocol: Protocol,
    inner: Inner,
    limits: RangeLimits,
    counters: UwbCounters,
    last_error: Option<DecodeError>,
    raw: Vec<RawRangeSample>,
    /// Skipped bytes of decoders replaced by [`Self::reset_stream`].
    skipped_before_reset: u64,
}

impl RangeDecoder {
    /// Decoder for `protocol` applying `limits`.
    pub fn new(protocol: Protocol, limits: RangeLimits) -> Self {
        let inner = match protocol {
            Protocol::Nlink => Inner::Nlink(NlinkDecoder::new()),
            Protocol::Dwm1001Shell => Inner::Shell(ShellDecoder::new()),
            Protocol::Dwm1001Tlv => Inner::Tlv(TlvDecoder::new()),
            Protocol::Text => Inner::Text(TextDecoder::new()),
        };
        Self {
            protocol,
            inner,
            limits,
            counters: UwbCounters::default(),
            last_error: None,
            raw: Vec::new(),
            skipped_before_reset: 0,
        }
    }

    /// Drops any partial frame (e.g. after a reconnect, so bytes of two connections are never
    /// joined), keeping the counters.
    pub fn reset_stream(&mut self) {
        let fresh = Self::new(self.protocol, self.limits);
        self.skipped_before_reset = self.counters.bytes_skipped;
        self.inner = fresh.inner;
    }

    /// The protocol decoded.
    pub fn protocol(&self) -> Protocol {
        self.protocol
    }

    /// Counters so far.
    pub fn counters(&self) -> &UwbCounters {
        &self.counters
    }

    /// Most recent decode error, for diagnostics.
    pub fn last_error(&self) -> Option<&DecodeError> {
        self.last_error.as_ref()
    }

    /// Bytes buffered inside the protocol decoder.
    pub fn buffered_len(&self) -> usize {
        match &self.inner {
            Inner::Nlink(d) => d.buffered_len(),
            Inner::Shell(d) => d.buffered_len(),
            Inner::Tlv(d) => d.buffered_len(),
            Inner::Text(d) => d.buffered_len(),
        }
    }

    /// Decodes `bytes` received at `rx_time` (host time since an epoch of the caller's choice),
    /// appending accepted samples to `out`. Returns the number of frames decoded.
    pub fn decode(&mut self, bytes: &[u8], rx_time: Duration, out: &mut Vec<RangeSample>) -> usize {
        self.counters.bytes_in = self.counters.bytes_in.saturating_add(bytes.len() as u64);
        let before = self.counters.frames_ok;
        let mut raw = std::mem::take(&mut self.raw);
        raw.clear();
        let c = &mut self.counters;
        let e = &mut self.last_error;
        let skipped = match &mut self.inner {
            Inner::Nlink(d) => feed(d, bytes, c, e, &mut raw, |f, raw, _| f.raw_ranges(raw)),
            Inner::Shell(d) => feed(d, bytes, c, e, &mut raw, |f, raw, c| {
                f.raw_ranges(raw);
                let corrupt = match f {
                    ShellRecord::Dist(d) => d.corrupted_tokens,
                    ShellRecord::Les(l) => l.corrupted_tokens,
                    _ => 0,
                };
                c.corrupted_entries = c.corrupted_entries.saturating_add(corrupt as u64);
            }),
            Inner::Tlv(d) => feed(d, bytes, c, e, &mut raw, |f, raw, c| {
                if matches!(f, TlvFrame::Refused { .. }) {
                    bump(&mut c.device_errors);
                }
                f.raw_ranges(raw);
            }),
            Inner::Text(d) => feed(d, bytes, c, e, &mut raw, |f, raw, _| f.raw_ranges(raw)),
        };
        self.counters.bytes_skipped = self.skipped_before_reset.saturating_add(skipped);
        for r in &raw {
            match self.limits.check(r.range) {
                Ok(range_m) => {
                    bump(&mut self.counters.samples_ok);
                    out.push(RangeSample {
                        peer: r.peer,
                        peer_role: r.peer_role,
                        range_m,
                        module_time_ms: r.module_time_ms,
                        rx_time,
                        signal: r.signal,
                        protocol: self.protocol,
                    });
                }
                Err(v) => self.counters.limits.record(&v),
            }
        }
        self.raw = raw;
        usize::try_from(self.counters.frames_ok.saturating_sub(before)).unwrap_or(usize::MAX)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::uwb::error::UwbError;
    use crate::uwb::nlink::tests::{docking_node_frame3, vendor_node_frame2};
    use crate::uwb::sample::{NodeRole, PeerId};

    #[test]
    fn protocol_names_parse_and_print() {
        for p in Protocol::ALL {
            assert_eq!(p.name().parse::<Protocol>().unwrap(), p);
        }
        assert_eq!("NLink".parse::<Protocol>().unwrap(), Protocol::Nlink);
        assert_eq!(
            "dwm1001_tlv".parse::<Protocol>().unwrap(),
            Protocol::Dwm1001Tlv
        );
        assert!(matches!(
            "sr150".parse::<Protocol>(),
            Err(UwbError::UnknownProtocol { .. })
        ));
        assert_eq!(Protocol::Nlink.default_baud(), 921_600);
    }

    #[test]
    fn nlink_frames_become_samples_with_per_node_time() {
        let mut d = RangeDecoder::new(Protocol::Nlink, RangeLimits::default());
        let mut out = Vec::new();
        let rx = Duration::from_millis(42);
        assert_eq!(d.decode(&vendor_node_frame2(), rx, &mut out), 1);
        assert_eq!(out.len(), 4);
        assert_eq!(out[0].peer, PeerId(0));
        assert_eq!(out[0].peer_role, Some(NodeRole::ANCHOR));
        assert_eq!(out[0].range_m, 3.179);
        assert_eq!(out[0].module_time_ms, Some(1_926_822));
        assert_eq!(out[0].rx_time, rx);
        assert_eq!(out[0].signal.and_then(|s| s.fp_rssi_dbm), Some(-88.5));
        assert_eq!(d.counters().samples_ok, 4);
    }

    #[test]
    fn out_of_limit_ranges_are_counted_not_delivered() {
        let mut d = RangeDecoder::new(Protocol::Nlink, RangeLimits::new(0.1, 3.0).unwrap());
        let mut out = Vec::new();
        d.decode(&vendor_node_frame2(), Duration::ZERO, &mut out);
        assert!(out.is_empty());
        assert_eq!(d.counters().limits.above_max, 4);
    }

    #[test]
    fn decode_errors_are_counted_by_class() {
        let mut d = RangeDecoder::new(Protocol::Nlink, RangeLimits::default());
        let mut bad = docking_node_frame3();
        bad[24] ^= 1;
        let mut s = b"junk".to_vec();
        s.extend(bad);
        s.extend(docking_node_frame3());
        let mut out = Vec::new();
        d.decode(&s, Duration::ZERO, &mut out);
        assert_eq!(out.len(), 1);
        let c = d.counters();
        assert_eq!(c.checksum_errors, 1);
        assert_eq!(c.frames_ok, 1);
        assert_eq!(c.bytes_in, s.len() as u64);
        assert!(c.bytes_skipped >= 4);
        assert!(d.last_error().is_some());
    }

    #[test]
    fn every_protocol_decodes_its_example_into_samples() {
        let cases: [(Protocol, Vec<u8>, usize); 3] = [
            (
                Protocol::Dwm1001Shell,
                b"DIST,1,AN0,022E,7.94,8.03,0.00,3.44\r\n".to_vec(),
                1,
            ),
            (
                Protocol::Text,
                b"from: 1786\t Range: 2.47 m\t RX power: -80.50 dBm\r\nmc 0f 00000663 000005a3 00000512 000004cb 095f c1 00024c24 a0:0\r\n".to_vec(),
                5,
            ),
            (
                Protocol::Dwm1001Tlv,
                crate::uwb::test_support::hex(
                    "40 01 00 41 0d d2 04 00 00 29 09 00 00 37 02 00 00 55 49 15 01
                     51 11 29 09 00 00 64 00 00 00 00 00 00 00 00 d0 07 00 00 64",
                ),
                1,
            ),
        ];
        for (p, bytes, n) in cases {
            let mut d = RangeDecoder::new(p, RangeLimits::default());
            let mut out = Vec::new();
            d.decode(&bytes, Duration::ZERO, &mut out);
            assert_eq!(out.len(), n, "{p}: {:?}", d.counters());
        }
    }
}
