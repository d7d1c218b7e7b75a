//! The formation-state payload that agents broadcast to each other over the shared MAVLink
//! network, sans-IO: a typed [`FormationState`] in, bytes out, and back. Every malformed input
//! is a typed [`WireError`]; nothing here panics (indexing and panics are denied below).
//!
//! **Carrier.** common.xml's `V2_EXTENSION` (id 248) with `message_type` =
//! [`MESSAGE_TYPE`] (0xD0C4 = 53444, in the range above 32767 that the spec leaves to local
//! experiments), `target_network` = 0, `target_system` = 0 and `target_component` = 0
//! (broadcast: every vehicle on the network may be an out-neighbour), sent by the companion
//! (component 191) with its own system id. Why not `TUNNEL` (385) with a private
//! `payload_type`: the generated common dialect types `payload_type` as the
//! `MAV_TUNNEL_PAYLOAD_TYPE` enum, so a receiver built on it rejects any value outside the
//! registered ones (an "invalid enum" parse error) — a private TUNNEL would be dropped by
//! every rangedock. `V2_EXTENSION.message_type` is a plain `uint16_t` with the same
//! "above 32767 is private" rule, and routers forward it like any other message. No custom
//! dialect is needed.
//!
//! **Layout** (version 1; all little-endian; 94 bytes, the rest of the 249-byte payload is
//! zero and ignored; MAVLink 2 trims trailing zeros on the wire, the receiver pads them back):
//!
//! | offset | type | field |
//! |---|---|---|
//! | 0 | u8 | layout version = 1 |
//! | 1 | u8 | flags: bit 0 = q̂ present, bit 1 = std present, bit 2 = the sender's mission ended; other bits must be 0 |
//! | 2 | u32 | sender agent id (1 … 2³²−1; 0 is the landmark and never sends) |
//! | 6 | f64 | sender timestamp t_k (s, on the sender's service clock) |
//! | 14 | 3 × f64 | s^j: position in the sender's odometry frame (m, NED) |
//! | 38 | 3 × f64 | ū^j: the velocity it commanded at t_k (m/s, NED) |
//! | 62 | 3 × f64 | q̂^j (m, NED); zero when bit 0 is clear |
//! | 86 | f64 | largest std of q̂^j (m); zero when bit 1 is clear |
//!
//! A receiver that sees a version other than 1 refuses the payload ([`WireError::Version`]);
//! a later layout bumps the version rather than reinterpreting bytes.

#![cfg_attr(not(test), deny(clippy::indexing_slicing, clippy::panic))]

/// `V2_EXTENSION.message_type` of a formation state.
pub const MESSAGE_TYPE: u16 = 0xD0C4;
/// The layout written by [`encode`] and the only one [`decode`] reads.
pub const VERSION: u8 = 1;
/// Bytes of a version-1 payload.
pub const LEN: usize = 94;
/// `V2_EXTENSION.payload` is this long.
pub const PAYLOAD_CAPACITY: usize = 249;

const FLAG_Q_HAT: u8 = 1 << 0;
const FLAG_STD: u8 = 1 << 1;
const FLAG_ENDED: u8 = 1 << 2;

pub use crate::vocabulary::vehicle::FormationState;

/// Why a payload was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    #[error("payload of {len} bytes is shorter than the {needed} of layout version 1")]
    TooShort { len: usize, needed: usize },
    #[error("unknown layout version {version} (this build reads version 1)")]
    Version { version: u8 },
    #[error("reserved flag bits set: {flags:#04x}")]
    ReservedFlags { flags: u8 },
    #[error("sender agent id 0 is the landmark, which never sends")]
    LandmarkSender,
    #[error("field {field} is not finite")]
    NotFinite { field: &'static str },
    #[error("std of q̂ is negative")]
    NegativeStd,
}

/// The `V2_EXTENSION.payload` bytes of `state` (layout version 1). Non-finite values are
/// written as they are; the receiver refuses them.
pub fn encode(state: &FormationState) -> [u8; PAYLOAD_CAPACITY] {
    let mut out = [0u8; PAYLOAD_CAPACITY];
    let mut flags = 0u8;
    if state.q_hat_m.is_some() {
        flags |= FLAG_Q_HAT;
    }
    if state.q_std_m.is_some() {
        flags |= FLAG_STD;
    }
    if state.ended {
        flags |= FLAG_ENDED;
    }
    let mut w = Writer {
        buf: &mut out,
        at: 0,
    };
    w.bytes(&[VERSION, flags]);
    w.bytes(&state.agent_id.to_le_bytes());
    w.f64(state.time_s);
    for v in state.position_m {
        w.f64(v);
    }
    for v in state.velocity_m_s {
        w.f64(v);
    }
    for v in state.q_hat_m.unwrap_or([0.0; 3]) {
        w.f64(v);
    }
    w.f64(state.q_std_m.unwrap_or(0.0));
    debug_assert_eq!(w.at, LEN);
    out
}

/// Reads a payload written by [`encode`] (bytes past [`LEN`] are ignored).
pub fn decode(payload: &[u8]) -> Result<FormationState, WireError> {
    let mut r = Reader {
        buf: payload,
        at: 0,
    };
    let version = r.u8()?;
    if version != VERSION {
        return Err(WireError::Version { version });
    }
    if payload.len() < LEN {
        return Err(WireError::TooShort {
            len: payload.len(),
            needed: LEN,
        });
    }
    let flags = r.u8()?;
    if flags & !(FLAG_Q_HAT | FLAG_STD | FLAG_ENDED) != 0 {
        return Err(WireError::ReservedFlags { flags });
    }
    let agent_id = r.u32()?;
    if agent_id == 0 {
        return Err(WireError::LandmarkSender);
    }
    let time_s = r.finite("time_s")?;
    let position_m = r.vector("position_m")?;
    let velocity_m_s = r.vector("velocity_m_s")?;
    let q_hat = r.vector("q_hat_m")?;
    let q_std = r.finite("q_std_m")?;
    if q_std < 0.0 {
        return Err(WireError::NegativeStd);
    }
    Ok(FormationState {
        agent_id,
        time_s,
        position_m,
        velocity_m_s,
        q_hat_m: (flags & FLAG_Q_HAT != 0).then_some(q_hat),
        q_std_m: (flags & FLAG_STD != 0).then_some(q_std),
        ended: flags & FLAG_ENDED != 0,
    })
}

struct Writer<'a> {
    buf: &'a mut [u8; PAYLOAD_CAPACITY],
    at: usize,
}

impl Writer<'_> {
    fn bytes(&mut self, bytes: &[u8]) {
        for (slot, b) in self.buf.iter_mut().skip(self.at).zip(bytes) {
            *slot = *b;
        }
        self.at += bytes.len();
    }

    fn f64(&mut self, v: f64) {
        self.bytes(&v.to_le_bytes());
    }
}

struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N], WireError> {
        let short = WireError::TooShort {
            len: self.buf.len(),
            needed: LEN,
        };
        let end = self.at.checked_add(N).ok_or(short)?;
        let bytes = self.buf.get(self.at..end).ok_or(short)?;
        let array = <[u8; N]>::try_from(bytes).map_err(|_| short)?;
        self.at = end;
        Ok(array)
    }

    fn u8(&mut self) -> Result<u8, WireError> {
        self.take::<1>().map(|[b]| b)
    }

    fn u32(&mut self) -> Result<u32, WireError> {
        self.take::<4>().map(u32::from_le_bytes)
    }

    fn finite(&mut self, field: &'static str) -> Result<f64, WireError> {
        let v = f64::from_le_bytes(self.take::<8>()?);
        if v.is_finite() {
            Ok(v)
        } else {
            Err(WireError::NotFinite { field })
        }
    }

    fn vector(&mut self, field: &'static str) -> Result<[f64; 3], WireError> {
        Ok([
            self.finite(field)?,
            self.finite(field)?,
            self.finite(field)?,
        ])
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn sample() -> FormationState {
        FormationState {
            agent_id: 3,
            time_s: 12.5,
            position_m: [1.0, -2.0, -2.5],
            velocity_m_s: [0.25, 0.0, -0.125],
            q_hat_m: Some([4.0, 5.0, 0.0]),
            q_std_m: Some(0.0625),
            ended: false,
        }
    }

    #[test]
    fn version_one_layout_is_byte_exact() {
        let bytes = encode(&sample());
        // version 1, flags q̂ | std
        assert_eq!(bytes[0..2], [0x01, 0x03]);
        // agent id 3, u32 LE
        assert_eq!(bytes[2..6], [3, 0, 0, 0]);
        // t = 12.5 s: 0x4029_0000_0000_0000 LE
        assert_eq!(bytes[6..14], [0, 0, 0, 0, 0, 0, 0x29, 0x40]);
        // position x = 1.0: 0x3FF0…
        assert_eq!(bytes[14..22], [0, 0, 0, 0, 0, 0, 0xF0, 0x3F]);
        // std = 0.0625 = 2^-4: 0x3FB0…
        assert_eq!(bytes[86..94], [0, 0, 0, 0, 0, 0, 0xB0, 0x3F]);
        assert!(bytes[LEN..].iter().all(|b| *b == 0));
    }

    #[test]
    fn round_trips_with_and_without_estimate() {
        assert_eq!(decode(&encode(&sample())), Ok(sample()));
        let acquiring = FormationState {
            q_hat_m: None,
            q_std_m: None,
            ..sample()
        };
        let bytes = encode(&acquiring);
        assert_eq!(bytes[1], 0);
        assert_eq!(decode(&bytes), Ok(acquiring));
        // The last state of a mission that ended: bit 2.
        let ended = FormationState {
            ended: true,
            ..sample()
        };
        let bytes = encode(&ended);
        assert_eq!(bytes[1], 0x07);
        assert_eq!(decode(&bytes), Ok(ended));
    }

    #[test]
    fn trimmed_trailing_zeros_are_short_not_misread() {
        // MAVLink 2 trims trailing zero bytes; a receiver that did not pad them back must get
        // a typed error, not a shifted value.
        let bytes = encode(&FormationState {
            q_std_m: None,
            ..sample()
        });
        assert_eq!(
            decode(&bytes[..80]),
            Err(WireError::TooShort {
                len: 80,
                needed: LEN
            })
        );
    }

    #[test]
    fn refuses_other_versions_reserved_flags_landmark_and_non_finite() {
        let mut b = encode(&sample());
        b[0] = 2;
        assert_eq!(decode(&b), Err(WireError::Version { version: 2 }));
        let mut b = encode(&sample());
        b[1] = 0x0B;
        assert_eq!(decode(&b), Err(WireError::ReservedFlags { flags: 0x0B }));
        let b = encode(&FormationState {
            agent_id: 0,
            ..sample()
        });
        assert_eq!(decode(&b), Err(WireError::LandmarkSender));
        let b = encode(&FormationState {
            velocity_m_s: [0.0, f64::NAN, 0.0],
            ..sample()
        });
        assert_eq!(
            decode(&b),
            Err(WireError::NotFinite {
                field: "velocity_m_s"
            })
        );
        let b = encode(&FormationState {
            q_std_m: Some(-1.0),
            ..sample()
        });
        assert_eq!(decode(&b), Err(WireError::NegativeStd));
        assert_eq!(
            decode(&[]),
            Err(WireError::TooShort {
                len: 0,
                needed: LEN
            })
        );
    }

    proptest! {
        #[test]
        fn arbitrary_bytes_decode_or_give_a_typed_error(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
            // Never a panic; a payload shorter than the layout is always refused …
            let decoded = decode(&bytes);
            if bytes.len() < LEN {
                prop_assert!(decoded.is_err());
            }
            // … and whatever decodes re-encodes canonically (absent fields zeroed) to itself.
            if let Ok(state) = decoded {
                prop_assert_eq!(decode(&encode(&state)), Ok(state));
            }
        }

        #[test]
        fn any_finite_state_round_trips(
            id in 1u32..,
            t in -1e9f64..1e9,
            p in proptest::array::uniform3(-1e6f64..1e6),
            v in proptest::array::uniform3(-100f64..100.0),
            q in proptest::option::of(proptest::array::uniform3(-1e6f64..1e6)),
            s in proptest::option::of(0f64..1e3),
        ) {
            let state = FormationState { agent_id: id, time_s: t, position_m: p, velocity_m_s: v, q_hat_m: q, q_std_m: s, ended: false };
            prop_assert_eq!(decode(&encode(&state)), Ok(state));
        }
    }
}
