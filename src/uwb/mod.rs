//! UWB tag drivers: byte-exact decoders and encoders for the serial protocols of real UWB
//! modules, range sanity limits, a reconnecting serial reader and the `rangedock uwb` monitor.
//!
//! Data flow:
//!
//! ```text
//! serial bytes ─► reader (thread, read timeout = no data, reopen with backoff)
//!                   │  RangeDecoder::decode(bytes, rx_time)
//!                   │    ├─ protocol decoder (nlink / dwm1001 / text): push bytes, pull frames
//!                   │    └─ RangeLimits: zero / marker / out-of-range values counted and dropped
//!                   ▼
//!               RangeSample ─► bounded SyncSender (full ⇒ sample dropped and counted)
//! ```
//!
//! Module map:
//! - [`nlink`]: Nooploop LinkTrack NodeFrame2 / NodeFrame3 / TagFrame0 (others skipped).
//! - [`dwm1001`]: Qorvo DWM1001 shell `lec`/`lep`/`les` lines, TLV `dwm_loc_get`, start-up.
//! - [`text`]: DW1000-Arduino `from: … Range: … m` lines and TREK1000 `mc` lines.
//! - [`scan`]: the binary and line scanning skeletons the decoders share.
//! - [`sample`]: the protocol-independent [`RangeSample`] and the [`Protocol`] names (a leaf).
//! - `error`: [`ErrorClass`] and [`UwbError`], the boundary errors (a leaf, below `sample`).
//! - [`limits`]: [`RangeLimits`] and their counters.
//! - [`decoder`]: [`RangeDecoder`] and [`UwbCounters`].
//! - [`reader`]: [`reader::spawn_reader`] and the hardware-free core loop.
//! - [`monitor`]: [`monitor::run_monitor`], the body of `rangedock uwb`.
//! - [`calibrate`]: the range-bias estimate of `rangedock uwb --calibrate-at-m`.
//!
//! Every decoder is sans-IO: [`FrameDecoder::push`] takes bytes (at most the free buffer space,
//! so memory is bounded), [`FrameDecoder::next_frame`] yields `Ok(frame)`, `Err(typed error)`
//! or `None` when more bytes are needed. After a rejected candidate a decoder restarts its
//! search one byte after the candidate's first byte, so a false sync never swallows a real frame.

// Indexing that could panic is banned outside tests; use `get` and the `wire` helpers.
#![cfg_attr(not(test), deny(clippy::indexing_slicing, clippy::panic))]

pub mod calibrate;
pub mod decoder;
pub mod dwm1001;
mod error;
pub mod limits;
pub mod monitor;
pub mod nlink;
pub mod reader;
pub mod sample;
pub mod scan;
#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod test_support;
pub mod text;
mod wire;

pub use decoder::{RangeDecoder, UwbCounters};
pub use error::{ErrorClass, UwbError};
pub use limits::{LimitCounters, LimitViolation, RangeLimits};
pub use sample::{NodeRole, PeerId, Protocol, RangeSample, SignalQuality};

/// A streaming, sans-IO frame decoder.
pub trait FrameDecoder {
    /// The decoded frame type.
    type Frame;

    /// Appends bytes to the internal buffer and returns how many were taken. Fewer than
    /// `bytes.len()` are taken only when the buffer is full; drain [`Self::next_frame`] and push
    /// the rest. A full buffer always holds a decidable candidate, so draining makes room.
    #[must_use = "bytes beyond the returned count were not taken"]
    fn push(&mut self, bytes: &[u8]) -> usize;

    /// Next frame or error; `None` means "need more bytes" (incomplete is not an error).
    fn next_frame(&mut self) -> Option<Result<Self::Frame, DecodeError>>;

    /// Bytes currently buffered.
    fn buffered_len(&self) -> usize;

    /// Upper bound of [`Self::buffered_len`], in bytes.
    fn buffer_capacity(&self) -> usize;

    /// Total bytes discarded while searching for a frame start (not counted as errors).
    fn bytes_skipped(&self) -> u64;
}

/// Feeds all of `bytes` to `decoder`, handing every frame or error to `sink`.
pub fn decode_all<D: FrameDecoder>(
    decoder: &mut D,
    mut bytes: &[u8],
    mut sink: impl FnMut(Result<D::Frame, DecodeError>),
) {
    loop {
        let taken = decoder.push(bytes);
        bytes = bytes.get(taken..).unwrap_or(&[]);
        while let Some(item) = decoder.next_frame() {
            sink(item);
        }
        if bytes.is_empty() {
            break;
        }
    }
}

/// Any malformed input seen by a decoder. Content problems only; transport failures are
/// [`UwbError`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// NLink framing or checksum error.
    #[error("nlink: {0}")]
    Nlink(#[from] nlink::NlinkError),
    /// DWM1001 shell or TLV error.
    #[error("dwm1001: {0}")]
    Dwm1001(#[from] dwm1001::Dwm1001Error),
    /// Generic text line error.
    #[error("text: {0}")]
    Text(#[from] text::TextError),
}

impl DecodeError {
    /// Counter class of this error.
    pub fn class(&self) -> ErrorClass {
        match self {
            Self::Nlink(e) => e.class(),
            Self::Dwm1001(e) => e.class(),
            Self::Text(e) => e.class(),
        }
    }
}
