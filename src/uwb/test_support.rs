//! Test helpers shared by the protocol modules.

use std::fmt::Debug;

use super::{DecodeError, FrameDecoder};

/// Bytes from whitespace-separated hex pairs (`|` separators allowed).
pub(crate) fn hex(s: &str) -> Vec<u8> {
    s.split(|c: char| c.is_whitespace() || c == '|')
        .filter(|t| !t.is_empty())
        .map(|t| u8::from_str_radix(t, 16).unwrap())
        .collect()
}

/// Decodes `bytes` in one push loop, checking the buffer bound after every step.
pub(crate) fn decode_bytes<D: FrameDecoder>(
    d: &mut D,
    bytes: &[u8],
) -> Vec<Result<D::Frame, DecodeError>> {
    decode_chunked(d, bytes, bytes.len().max(1))
}

pub(crate) fn decode_chunked<D: FrameDecoder>(
    d: &mut D,
    bytes: &[u8],
    chunk: usize,
) -> Vec<Result<D::Frame, DecodeError>> {
    let mut out = Vec::new();
    for mut piece in bytes.chunks(chunk) {
        loop {
            let n = d.push(piece);
            assert!(d.buffered_len() <= d.buffer_capacity());
            piece = &piece[n..];
            while let Some(r) = d.next_frame() {
                assert!(d.buffered_len() <= d.buffer_capacity());
                out.push(r);
            }
            if piece.is_empty() {
                break;
            }
        }
    }
    out
}

/// Asserts that feeding `bytes` in chunks of every size 1..=len gives the same output.
pub(crate) fn assert_same_at_every_chunk_size<D>(mk: impl Fn() -> D, bytes: &[u8])
where
    D: FrameDecoder,
    D::Frame: PartialEq + Debug,
{
    let whole = decode_bytes(&mut mk(), bytes);
    for chunk in 1..=bytes.len() {
        let got = decode_chunked(&mut mk(), bytes, chunk);
        assert_eq!(got, whole, "chunk size {chunk}");
    }
}

/// One random edit of a byte string.
#[derive(Debug, Clone)]
pub(crate) enum Mutation {
    Flip { pos: usize, mask: u8 },
    Insert { pos: usize, byte: u8 },
    Delete { pos: usize },
    Truncate { pos: usize },
}

/// Applies the mutations in order (positions taken modulo the current length).
pub(crate) fn mutate(base: &[u8], muts: &[Mutation]) -> Vec<u8> {
    let mut v = base.to_vec();
    for m in muts {
        let len = v.len();
        match *m {
            Mutation::Flip { pos, mask } if len > 0 => v[pos % len] ^= mask,
            Mutation::Insert { pos, byte } => v.insert(pos % (len + 1), byte),
            Mutation::Delete { pos } if len > 0 => {
                v.remove(pos % len);
            }
            Mutation::Truncate { pos } if len > 0 => v.truncate(pos % len),
            _ => {}
        }
    }
    v
}

/// Small deterministic PRNG (xorshift64*), so a proptest case costs one `u64` to generate
/// (debug-mode strategy trees for long byte vectors are too slow for 1e5 cases) and a failing
/// seed reproduces exactly.
pub(crate) struct Rng(u64);

impl Rng {
    pub(crate) fn new(seed: u64) -> Self {
        Self(seed ^ 0x9E37_79B9_7F4A_7C15 | 1)
    }

    pub(crate) fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    pub(crate) fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }

    /// Random bytes, a quarter of them drawn from `favoured` (header bytes, separators).
    pub(crate) fn bytes(&mut self, max_len: usize, favoured: &[u8]) -> Vec<u8> {
        let len = self.below(max_len + 1);
        (0..len)
            .map(|_| {
                if !favoured.is_empty() && self.below(4) == 0 {
                    favoured[self.below(favoured.len())]
                } else {
                    self.next() as u8
                }
            })
            .collect()
    }

    /// 1..=max random mutations.
    pub(crate) fn mutations(&mut self, max: usize) -> Vec<Mutation> {
        let n = 1 + self.below(max);
        (0..n)
            .map(|_| {
                let pos = self.next() as usize;
                match self.below(9) {
                    0..=3 => Mutation::Flip {
                        pos,
                        mask: (self.below(255) + 1) as u8,
                    },
                    4 | 5 => Mutation::Insert {
                        pos,
                        byte: self.next() as u8,
                    },
                    6 | 7 => Mutation::Delete { pos },
                    _ => Mutation::Truncate { pos },
                }
            })
            .collect()
    }
}

/// Feeds a fresh decoder random bytes (favouring `favoured`, at most `max_len`), then a copy of
/// `good` with random mutations, all drawn from `seed`; returns whether the buffer stayed
/// within its bound. A panic fails the calling test.
pub(crate) fn random_then_mutated_stays_bounded<D: FrameDecoder>(
    mut d: D,
    seed: u64,
    max_len: usize,
    favoured: &[u8],
    good: &[u8],
) -> bool {
    let mut rng = Rng::new(seed);
    let random = rng.bytes(max_len, favoured);
    let muts = rng.mutations(6);
    let _ = decode_bytes(&mut d, &random);
    let _ = decode_bytes(&mut d, &mutate(good, &muts));
    d.buffered_len() <= d.buffer_capacity()
}

/// A property test named `$name`: `$cases` seeds of random bytes (at most `$max_len`, favouring
/// `$favoured`), then mutated copies of `$good`, into a fresh `$decoder`; the decoder must not
/// panic and its buffer must stay within its bound.
macro_rules! fuzz_decoder {
    ($name:ident, $cases:expr, $max_len:expr, $decoder:expr, $good:expr, $favoured:expr) => {
        proptest::proptest! {
            #![proptest_config(proptest::prelude::ProptestConfig {
                cases: $cases,
                max_shrink_iters: 200,
                ..proptest::prelude::ProptestConfig::default()
            })]

            #[test]
            fn $name(seed in proptest::prelude::any::<u64>()) {
                let good = $good;
                proptest::prop_assert!($crate::uwb::test_support::random_then_mutated_stays_bounded(
                    $decoder, seed, $max_len, $favoured, good.as_ref()
                ));
            }
        }
    };
}
pub(crate) use fuzz_decoder;
