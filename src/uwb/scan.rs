//! The two scanning skeletons every tag decoder is built on, written once:
//!
//! - [`BinaryDecoder`]: a bounded byte buffer searched for a frame-start byte; bytes before a
//!   start are skipped (and counted), a rejected candidate is reported and the search restarts
//!   one byte after its start, so a false sync never swallows a real frame.
//! - [`LineDecoder`]: a bounded line buffer; each complete line is parsed, lines that are not
//!   location output are counted, an over-long line is reported once and dropped.
//!
//! A protocol supplies only its grammar, as [`BinaryFormat`] or [`LineFormat`] on its frame type.

use std::marker::PhantomData;

use super::wire::{ByteBuffer, Line, LineBuffer};
use super::{DecodeError, FrameDecoder};

/// What a binary format makes of the buffer from a frame-start byte on.
#[derive(Debug)]
pub enum Candidate<F> {
    /// The start byte begins no frame after all: it is skipped.
    NotCandidate,
    /// More bytes are needed to decide.
    NeedMore,
    /// The candidate is invalid: the error is reported and the search resumes one byte later.
    Reject(DecodeError),
    /// A frame of this many bytes.
    Complete(F, usize),
}

/// A binary tag protocol, as the scanner needs it.
pub trait BinaryFormat: Sized {
    /// Buffer bound, bytes (at least two of the longest frames).
    const BUFFER_CAPACITY: usize;

    /// Whether `byte` may start a frame.
    fn is_start(byte: u8) -> bool;

    /// Decides on the candidate at the start of `data` (`data[0]` is a start byte).
    fn inspect(data: &[u8]) -> Candidate<Self>;
}

/// Streaming decoder of a binary protocol `F`.
#[derive(Debug, Clone)]
pub struct BinaryDecoder<F> {
    buf: ByteBuffer,
    skipped: u64,
    format: PhantomData<fn() -> F>,
}

impl<F: BinaryFormat> BinaryDecoder<F> {
    /// Decoder with an [`BinaryFormat::BUFFER_CAPACITY`] buffer.
    pub fn new() -> Self {
        Self {
            buf: ByteBuffer::new(F::BUFFER_CAPACITY),
            skipped: 0,
            format: PhantomData,
        }
    }

    fn skip(&mut self, n: usize) {
        self.buf.consume(n);
        self.skipped = self.skipped.saturating_add(n as u64);
    }
}

impl<F: BinaryFormat> Default for BinaryDecoder<F> {
    fn default() -> Self {
        Self::new()
    }
}

impl<F: BinaryFormat> FrameDecoder for BinaryDecoder<F> {
    type Frame = F;

    fn push(&mut self, bytes: &[u8]) -> usize {
        self.buf.push(bytes)
    }

    fn next_frame(&mut self) -> Option<Result<F, DecodeError>> {
        loop {
            let data = self.buf.data();
            match data.iter().position(|b| F::is_start(*b)) {
                None => {
                    let n = data.len();
                    self.skip(n);
                    return None;
                }
                Some(0) => {}
                Some(n) => {
                    self.skip(n);
                    continue;
                }
            }
            match F::inspect(data) {
                Candidate::NotCandidate => self.skip(1),
                Candidate::NeedMore => return None,
                Candidate::Reject(e) => {
                    self.buf.consume(1);
                    return Some(Err(e));
                }
                Candidate::Complete(frame, len) => {
                    self.buf.consume(len);
                    return Some(Ok(frame));
                }
            }
        }
    }

    fn buffered_len(&self) -> usize {
        self.buf.len()
    }

    fn buffer_capacity(&self) -> usize {
        self.buf.cap()
    }

    fn bytes_skipped(&self) -> u64 {
        self.skipped
    }
}

/// A line-oriented tag protocol, as the scanner needs it.
pub trait LineFormat: Sized {
    /// Longest line kept, bytes.
    const LINE_CAPACITY: usize;

    /// Parses one line (terminator removed); `None` for a line that carries no location
    /// output (prompt, echo, status text).
    fn parse(line: &[u8]) -> Option<Result<Self, DecodeError>>;

    /// The error for a dropped line of `len` bytes.
    fn too_long(len: usize) -> DecodeError;
}

/// Streaming decoder of a line protocol `F`.
#[derive(Debug, Clone)]
pub struct LineDecoder<F> {
    lines: LineBuffer,
    ignored_lines: u64,
    format: PhantomData<fn() -> F>,
}

impl<F: LineFormat> LineDecoder<F> {
    /// Decoder with a [`LineFormat::LINE_CAPACITY`] line bound.
    pub fn new() -> Self {
        Self {
            lines: LineBuffer::new(F::LINE_CAPACITY),
            ignored_lines: 0,
            format: PhantomData,
        }
    }

    /// Lines that carried no location output (echo, prompt, status, blank lines).
    pub fn ignored_lines(&self) -> u64 {
        self.ignored_lines
    }
}

impl<F: LineFormat> Default for LineDecoder<F> {
    fn default() -> Self {
        Self::new()
    }
}

impl<F: LineFormat> FrameDecoder for LineDecoder<F> {
    type Frame = F;

    fn push(&mut self, bytes: &[u8]) -> usize {
        self.lines.push(bytes)
    }

    fn next_frame(&mut self) -> Option<Result<F, DecodeError>> {
        loop {
            match self.lines.next_line(F::parse)? {
                Line::Parsed(Some(r)) => return Some(r),
                Line::Parsed(None) => self.ignored_lines = self.ignored_lines.saturating_add(1),
                Line::TooLong { len } => return Some(Err(F::too_long(len))),
            }
        }
    }

    fn buffered_len(&self) -> usize {
        self.lines.len()
    }

    fn buffer_capacity(&self) -> usize {
        self.lines.cap()
    }

    fn bytes_skipped(&self) -> u64 {
        0
    }
}
