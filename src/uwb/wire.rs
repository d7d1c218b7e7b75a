//! Byte-level helpers shared by the protocol modules: bounds-checked little-endian reads, a
//! write helper, the 8-bit sum, and the two bounded buffers (binary and line) the decoders use.
//!
//! Every read returns `Option` so a short slice becomes a typed decode error upstream rather
//! than a panic.

/// Bounds-checked little-endian reader over a byte slice.
pub(crate) struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
}

/// `Cursor::u16()` and the like: the next `size_of::<T>()` bytes as a little-endian `T`.
macro_rules! le_reads {
    ($($t:ident),*) => {
        $(
            pub(crate) fn $t(&mut self) -> Option<$t> {
                self.take().map($t::from_le_bytes)
            }
        )*
    };
}

impl<'a> Cursor<'a> {
    pub(crate) fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, pos: 0 }
    }

    pub(crate) fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        let end = self.pos.checked_add(N)?;
        let out: [u8; N] = self.bytes.get(self.pos..end)?.try_into().ok()?;
        self.pos = end;
        Some(out)
    }

    pub(crate) fn u8(&mut self) -> Option<u8> {
        self.take::<1>().map(|[b]| b)
    }

    le_reads!(u16, i16, u32, i32, u64, f32);

    /// 3-byte two's-complement integer, sign-extended from bit 23.
    pub(crate) fn i24(&mut self) -> Option<i32> {
        self.take::<3>().map(i24_from_le)
    }

    pub(crate) fn i24x3(&mut self) -> Option<[i32; 3]> {
        Some([self.i24()?, self.i24()?, self.i24()?])
    }

    pub(crate) fn f32x3(&mut self) -> Option<[f32; 3]> {
        Some([self.f32()?, self.f32()?, self.f32()?])
    }
}

pub(crate) fn i24_from_le([b0, b1, b2]: [u8; 3]) -> i32 {
    // Place the 24 bits in the top of an i32, then arithmetic-shift back to sign-extend.
    i32::from_le_bytes([0, b0, b1, b2]) >> 8
}

/// Smallest and largest values an `i24` field can hold.
pub(crate) const I24_MIN: i32 = -(1 << 23);
pub(crate) const I24_MAX: i32 = (1 << 23) - 1;

/// Appends `v` as a little-endian `i24`, saturating values outside the 24-bit range.
pub(crate) fn put_i24(out: &mut Vec<u8>, v: i32) {
    let [b0, b1, b2, _] = v.clamp(I24_MIN, I24_MAX).to_le_bytes();
    out.extend_from_slice(&[b0, b1, b2]);
}

/// 8-bit sum of all bytes, modulo 256 (the NLink checksum).
pub(crate) fn sum8(bytes: &[u8]) -> u8 {
    bytes.iter().fold(0u8, |acc, b| acc.wrapping_add(*b))
}

/// A bounded byte buffer with a read cursor. `push` accepts at most the free space and reports
/// how much it took, so a caller can never grow it past `cap`.
#[derive(Debug, Clone)]
pub(crate) struct ByteBuffer {
    buf: Vec<u8>,
    start: usize,
    cap: usize,
}

impl ByteBuffer {
    pub(crate) fn new(cap: usize) -> Self {
        Self {
            buf: Vec::with_capacity(cap),
            start: 0,
            cap,
        }
    }

    /// Appends as many bytes as fit; returns how many were taken.
    pub(crate) fn push(&mut self, bytes: &[u8]) -> usize {
        if self.start > 0 {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        let free = self.cap.saturating_sub(self.buf.len());
        let n = free.min(bytes.len());
        if let Some(head) = bytes.get(..n) {
            self.buf.extend_from_slice(head);
        }
        n
    }

    /// Unconsumed bytes.
    pub(crate) fn data(&self) -> &[u8] {
        self.buf.get(self.start..).unwrap_or(&[])
    }

    pub(crate) fn len(&self) -> usize {
        self.buf.len().saturating_sub(self.start)
    }

    pub(crate) fn is_full(&self) -> bool {
        self.buf.len() >= self.cap && self.start == 0
    }

    pub(crate) fn cap(&self) -> usize {
        self.cap
    }

    /// Marks `n` bytes as consumed (clamped to what is buffered).
    pub(crate) fn consume(&mut self, n: usize) {
        self.start = self.start.saturating_add(n).min(self.buf.len());
        if self.start == self.buf.len() {
            self.buf.clear();
            self.start = 0;
        }
    }
}

/// Outcome of asking a [`LineBuffer`] for the next line.
pub(crate) enum Line<R> {
    /// A complete line (terminator and trailing `\r` removed) was handed to the parser.
    Parsed(R),
    /// A line did not fit into the buffer; it is discarded up to its newline.
    TooLong { len: usize },
}

/// Splits a byte stream into `\n`-terminated lines with a hard length bound.
///
/// Overflow policy: a line longer than the capacity is reported once as `TooLong` and its bytes
/// are dropped up to and including the next `\n`, so the following line is decoded normally.
#[derive(Debug, Clone)]
pub(crate) struct LineBuffer {
    buf: ByteBuffer,
    /// Bytes at the front already known to contain no `\n`.
    scanned: usize,
    /// True while dropping the tail of an over-long line.
    discarding: bool,
    /// Length of the over-long line dropped so far, in bytes.
    discarded: usize,
}

impl LineBuffer {
    pub(crate) fn new(cap: usize) -> Self {
        Self {
            buf: ByteBuffer::new(cap),
            scanned: 0,
            discarding: false,
            discarded: 0,
        }
    }

    pub(crate) fn push(&mut self, bytes: &[u8]) -> usize {
        self.buf.push(bytes)
    }

    pub(crate) fn len(&self) -> usize {
        self.buf.len()
    }

    pub(crate) fn cap(&self) -> usize {
        self.buf.cap()
    }

    /// Runs `parse` on the next complete line, if any.
    pub(crate) fn next_line<R>(&mut self, mut parse: impl FnMut(&[u8]) -> R) -> Option<Line<R>> {
        loop {
            let data = self.buf.data();
            let from = self.scanned.min(data.len());
            let newline = data
                .get(from..)
                .and_then(|rest| rest.iter().position(|b| *b == b'\n'))
                .map(|i| i.saturating_add(from));
            match newline {
                Some(nl) => {
                    let line = data.get(..nl).unwrap_or(&[]);
                    let line = line.strip_suffix(b"\r").unwrap_or(line);
                    self.scanned = 0;
                    if self.discarding {
                        let len = self.discarded.saturating_add(nl);
                        self.discarding = false;
                        self.discarded = 0;
                        self.buf.consume(nl.saturating_add(1));
                        return Some(Line::TooLong { len });
                    }
                    let out = parse(line);
                    self.buf.consume(nl.saturating_add(1));
                    return Some(Line::Parsed(out));
                }
                None => {
                    if self.buf.is_full() {
                        // Nothing more can arrive for this line: drop what we have and keep
                        // dropping until its end, so memory stays bounded.
                        self.discarded = self.discarded.saturating_add(data.len());
                        self.discarding = true;
                        let n = data.len();
                        self.buf.consume(n);
                        self.scanned = 0;
                        continue;
                    }
                    if self.discarding {
                        self.discarded = self.discarded.saturating_add(data.len());
                        let n = data.len();
                        self.buf.consume(n);
                        self.scanned = 0;
                    } else {
                        self.scanned = data.len();
                    }
                    return None;
                }
            }
        }
    }
}

/// Strict decimal as the line protocols print it: optional `-`, digits, optional `.digits`
/// (no exponents, `inf` or `nan`, which `str::parse` would take).
pub(crate) fn strict_decimal(s: &str) -> Option<f64> {
    let digits = s.strip_prefix('-').unwrap_or(s);
    let (int, frac) = digits.split_once('.').unwrap_or((digits, "0"));
    let ok = |p: &str| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit());
    if ok(int) && ok(frac) {
        s.parse().ok()
    } else {
        None
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn i24_sign_extends_the_documented_table() {
        assert_eq!(i24_from_le([0xc4, 0x09, 0x00]), 2500);
        assert_eq!(i24_from_le([0xff, 0xff, 0xff]), -1);
        assert_eq!(i24_from_le([0xdf, 0xff, 0xff]), -33);
        assert_eq!(i24_from_le([0x60, 0x02, 0x80]), -8_388_000);
        assert_eq!(i24_from_le([0x00, 0x00, 0x80]), -8_388_608);
        assert_eq!(i24_from_le([0xff, 0xff, 0x7f]), 8_388_607);
        let mut v = Vec::new();
        put_i24(&mut v, -8_388_000);
        assert_eq!(v, [0x60, 0x02, 0x80]);
    }

    #[test]
    fn byte_buffer_never_grows_past_capacity() {
        let mut b = ByteBuffer::new(4);
        assert_eq!(b.push(b"abcdef"), 4);
        assert_eq!(b.push(b"x"), 0);
        b.consume(2);
        assert_eq!(b.push(b"xyz"), 2);
        assert_eq!(b.data(), b"cdxy");
    }

    #[test]
    fn drops_line_longer_than_buffer() {
        let mut lb = LineBuffer::new(8);
        let mut rest: &[u8] = b"0123456789abcdef\nok\r\n";
        let mut lines = Vec::new();
        while !rest.is_empty() {
            let n = lb.push(rest);
            rest = &rest[n..];
            while let Some(l) = lb.next_line(|l| l.to_vec()) {
                match l {
                    Line::Parsed(l) => lines.push(Ok(l)),
                    Line::TooLong { len } => lines.push(Err(len)),
                }
            }
        }
        assert_eq!(lines, vec![Err(16), Ok(b"ok".to_vec())]);
    }
}
