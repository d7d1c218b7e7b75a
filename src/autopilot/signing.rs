//! MAVLink 2 message signing on the autopilot link
//! (<https://mavlink.io/en/guide/message_signing.html>, "the spec" below).
//!
//! - [`SigningKey`]: the 32-byte shared secret, read from a file that only its owner may read
//!   ([`load_key`]); it never appears in logs or Debug output.
//! - [`Signer`]: the pure part, no clock and no I/O (the caller passes "now" as a MAVLink
//!   timestamp): signs outgoing frames with a strictly increasing timestamp, and checks incoming
//!   ones against the key and the replay rules per (link id, system id, component id) stream.
//! - [`TimestampFile`]: the persisted timestamp, so that ours never goes backwards across a
//!   restart even on a companion whose clock starts in 1970 ([`initial_timestamp`]).
//!
//! rust-mavlink (`mav2-message-signing`) supplies the framing and the SHA-256 signature itself
//! ([`MAVLinkV2MessageRaw::calculate_signature`], the signature fields of the raw frame); its
//! connection-level `SigningData` is not used, because (in 0.21) it starts its timestamp at
//! the wall clock with no way to seed it from a persisted value, keeps its stream table
//! unbounded, and drops rejected frames inside the reader without telling why, so they could
//! be neither counted nor reported.

use std::collections::HashMap;
use std::io::Write;
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::time::Duration;

use mavlink::dialects::common::MavMessage;
use mavlink::{MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavHeader, Message};

/// Length of the secret key (the spec, "Signature").
pub const KEY_LEN: usize = 32;

/// 2015-01-01 00:00:00 UTC, the origin of signing timestamps, in Unix seconds.
pub const MAVLINK_EPOCH_UNIX_S: u64 = 1_420_070_400;

/// Timestamps are 48 bits wide.
const TIMESTAMP_MASK: u64 = (1 << 48) - 1;

/// The spec: a message on a stream not seen before is accepted only when its timestamp is at
/// most one minute (6,000,000 × 10 µs) behind ours.
pub const NEW_STREAM_WINDOW: u64 = 6_000_000;

/// The timestamp is written to its file this often while the link runs (the spec asks for at
/// least once a minute), and at exit.
pub const PERSIST_EVERY: Duration = Duration::from_secs(10);

/// After a restart the timestamp starts at least this far (10 µs units) past the persisted
/// value: it covers what the timestamp may have advanced after the last write (at most
/// [`PERSIST_EVERY`] of wall time, plus one tick per message sent) when the process was killed
/// before it could write again. Twice the write period, so 20 s.
pub const RESTART_MARGIN: u64 = 2 * PERSIST_EVERY.as_secs() * 100_000;

/// At most this many incoming streams are tracked; a validly signed message on a further new
/// stream is refused (like the C library's fixed-size stream table).
pub const MAX_STREAMS: usize = 64;

/// The shared secret. Debug prints no byte of it.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey([u8; KEY_LEN]);

impl SigningKey {
    pub fn from_bytes(bytes: [u8; KEY_LEN]) -> Self {
        Self(bytes)
    }

    fn bytes(&self) -> &[u8; KEY_LEN] {
        &self.0
    }
}

impl std::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SigningKey(<redacted>)")
    }
}

/// Why a key file was refused. No variant carries key material.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    #[error("{path}: cannot read the signing key: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error(
        "{path}: the signing key file has mode {mode:04o}, readable or writable by group or others; run `chmod 600 {path}`"
    )]
    Permissions { path: String, mode: u32 },
    #[error("{path}: {reason}")]
    Format { path: String, reason: String },
}

/// Parses a key file's content. Two forms, told apart by length alone:
/// - exactly 32 bytes: the raw key (`head -c 32 /dev/urandom > key`);
/// - exactly 64 hexadecimal digits, optionally followed by one newline (`\n` or `\r\n`):
///   the key in hex (`openssl rand -hex 32 > key`; MAVProxy's `signing setup PASSPHRASE` uses
///   the SHA-256 of the passphrase, i.e. `printf %s PASSPHRASE | sha256sum | cut -c1-64`).
///
/// Anything else is refused with the reason (never with the content).
pub fn parse_key(content: &[u8]) -> Result<SigningKey, String> {
    if content.len() == KEY_LEN {
        let mut key = [0u8; KEY_LEN];
        key.copy_from_slice(content);
        return Ok(SigningKey(key));
    }
    let hex = content
        .strip_suffix(b"\r\n")
        .or_else(|| content.strip_suffix(b"\n"))
        .unwrap_or(content);
    if hex.len() != 2 * KEY_LEN {
        return Err(format!(
            "the signing key file holds {} bytes: it must hold exactly 32 raw bytes, or 64 hex digits and at most one newline",
            content.len()
        ));
    }
    let digit = |c: u8| char::from(c).to_digit(16);
    let mut key = [0u8; KEY_LEN];
    for (i, pair) in hex.chunks_exact(2).enumerate() {
        match (digit(pair[0]), digit(pair[1])) {
            (Some(hi), Some(lo)) => key[i] = (hi * 16 + lo) as u8,
            _ => {
                return Err(format!(
                    "the signing key file has 64 characters but character {} is not a hex digit",
                    2 * i + usize::from(digit(pair[0]).is_some()) + 1
                ));
            }
        }
    }
    Ok(SigningKey(key))
}

/// Reads the key file at `path`: refused when group or others may read or write it (mode
/// `& 0o077 != 0`), or when its content is not one of the two forms of [`parse_key`].
pub fn load_key(path: &Path) -> Result<SigningKey, KeyError> {
    let label = path.display().to_string();
    let io = |source| KeyError::Io {
        path: label.clone(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(KeyError::Format {
            path: label,
            reason: "the signing key file is not a regular file".to_owned(),
        });
    }
    let mode = meta.permissions().mode() & 0o7777;
    if mode & 0o077 != 0 {
        return Err(KeyError::Permissions { path: label, mode });
    }
    // Bounded read: a huge file is refused by its length, never held.
    if meta.len() > 4 * KEY_LEN as u64 {
        return Err(KeyError::Format {
            path: label,
            reason: format!(
                "the signing key file holds {} bytes: it must hold exactly 32 raw bytes, or 64 hex digits and at most one newline",
                meta.len()
            ),
        });
    }
    let content = std::fs::read(path).map_err(io)?;
    parse_key(&content).map_err(|reason| KeyError::Format {
        path: label,
        reason,
    })
}

/// The MAVLink timestamp (10 µs units since 2015-01-01 UTC) of a time given as the duration
/// since the Unix epoch; 0 before 2015 (a companion whose clock was not set).
pub fn timestamp_from_unix(since_unix_epoch: Duration) -> u64 {
    let micros = since_unix_epoch
        .as_micros()
        .saturating_sub(u128::from(MAVLINK_EPOCH_UNIX_S) * 1_000_000);
    (u64::try_from(micros / 10).unwrap_or(u64::MAX)).min(TIMESTAMP_MASK)
}

/// The first timestamp after a start: the later of the clock and the persisted value plus
/// [`RESTART_MARGIN`] (the spec, "Timestamp handling": start at the larger of the clock and the
/// stored timestamp).
pub fn initial_timestamp(now: u64, persisted: Option<u64>) -> u64 {
    persisted
        .map_or(now, |p| now.max(p.saturating_add(RESTART_MARGIN)))
        .min(TIMESTAMP_MASK)
}

/// Why an incoming frame was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Rejection {
    /// MAVLink 1, or MAVLink 2 without the signed flag.
    Unsigned,
    /// The signature does not match our key (a wrong key, or a tampered frame).
    BadSignature,
    /// Not newer than the last accepted message of its stream: a replay.
    Replayed,
    /// The first message of a stream, more than a minute behind our timestamp.
    StaleStream,
    /// A new stream while [`MAX_STREAMS`] are tracked.
    TooManyStreams,
}

impl Rejection {
    pub fn describe(self) -> &'static str {
        match self {
            Self::Unsigned => "unsigned",
            Self::BadSignature => "bad signature (wrong key?)",
            Self::Replayed => "replayed (timestamp not newer than its stream's last)",
            Self::StaleStream => "stale (a new stream more than 1 min behind our timestamp)",
            Self::TooManyStreams => "too many streams",
        }
    }
}

/// Stream key of the spec: (link id, system id, component id).
type StreamKey = (u8, u32, u8);

/// Signing state of one link. Pure: every method that needs the time takes `now` (a MAVLink
/// timestamp, see [`timestamp_from_unix`]).
#[derive(Debug)]
pub struct Signer {
    key: SigningKey,
    link_id: u8,
    /// The last timestamp used or accepted (the spec's "local timestamp").
    timestamp: u64,
    streams: HashMap<StreamKey, u64>,
}

impl Signer {
    /// `initial` from [`initial_timestamp`].
    pub fn new(key: SigningKey, link_id: u8, initial: u64) -> Self {
        Self {
            key,
            link_id,
            timestamp: initial,
            streams: HashMap::new(),
        }
    }

    /// The local timestamp, to persist.
    pub fn timestamp(&self) -> u64 {
        self.timestamp
    }

    /// The next outgoing timestamp: later than every one used so far, and not behind the clock.
    fn next_timestamp(&mut self, now: u64) -> u64 {
        self.timestamp = self
            .timestamp
            .saturating_add(1)
            .max(now)
            .min(TIMESTAMP_MASK);
        self.timestamp
    }

    /// A signed MAVLink 2 frame of `message` (incompatibility flag, link id, timestamp and
    /// signature set).
    pub fn encode(
        &mut self,
        header: MavHeader,
        message: &MavMessage,
        now: u64,
    ) -> MAVLinkV2MessageRaw {
        let mut frame = MAVLinkV2MessageRaw::new();
        frame.serialize_message_for_signing(header, message);
        self.sign(&mut frame, now);
        frame
    }

    /// Signs a frame whose signed flag is set (serialised for signing).
    pub fn sign(&mut self, frame: &mut MAVLinkV2MessageRaw, now: u64) {
        let timestamp = self.next_timestamp(now);
        *frame.signature_link_id_mut() = self.link_id;
        frame
            .signature_timestamp_bytes_mut()
            .copy_from_slice(&timestamp.to_le_bytes()[..6]);
        let mut signature = [0u8; 6];
        frame.calculate_signature(self.key.bytes(), &mut signature);
        frame.signature_value_mut().copy_from_slice(&signature);
    }

    /// Checks an incoming frame (the spec, "Accepting signed packets"): signed, signature
    /// valid with our key, newer than its stream's last message, and for a new stream not more
    /// than a minute behind our timestamp. An accepted frame's timestamp becomes its stream's,
    /// and ours when it is later.
    pub fn verify(&mut self, frame: &MAVLinkMessageRaw, now: u64) -> Result<(), Rejection> {
        let MAVLinkMessageRaw::V2(frame) = frame else {
            return Err(Rejection::Unsigned);
        };
        if frame.incompatibility_flags() & mavlink::consts::v2::IFLAG_SIGNED == 0 {
            return Err(Rejection::Unsigned);
        }
        self.timestamp = self.timestamp.max(now.min(TIMESTAMP_MASK));
        let mut expected = [0u8; 6];
        frame.calculate_signature(self.key.bytes(), &mut expected);
        // The signature first: a frame without the key tells us nothing about streams.
        if expected != frame.signature_value() {
            return Err(Rejection::BadSignature);
        }
        let stamp = frame.signature_timestamp();
        let stream = (
            frame.signature_link_id(),
            frame.system_id(),
            frame.component_id(),
        );
        match self.streams.get(&stream) {
            Some(&last) if stamp <= last => return Err(Rejection::Replayed),
            Some(_) => {}
            None if stamp.saturating_add(NEW_STREAM_WINDOW) < self.timestamp => {
                return Err(Rejection::StaleStream);
            }
            None if self.streams.len() >= MAX_STREAMS => return Err(Rejection::TooManyStreams),
            None => {}
        }
        self.streams.insert(stream, stamp);
        self.timestamp = self.timestamp.max(stamp);
        Ok(())
    }
}

/// Decodes an accepted raw frame into its header and message.
pub fn decode(
    frame: &MAVLinkMessageRaw,
) -> Result<(MavHeader, MavMessage), mavlink::error::ParserError> {
    let header = MavHeader {
        system_id: frame.system_id(),
        component_id: frame.component_id(),
        sequence: frame.sequence(),
    };
    MavMessage::parse(frame.version(), frame.message_id(), frame.payload()).map(|m| (header, m))
}

/// The persisted timestamp: one file holding the decimal timestamp and a newline, replaced
/// atomically (written beside it, synced, renamed over it).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TimestampFile {
    path: PathBuf,
}

impl TimestampFile {
    pub fn new(path: impl Into<PathBuf>) -> Self {
        Self { path: path.into() }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The stored timestamp; `None` when the file does not exist yet. A file that exists but
    /// does not hold a timestamp is an error: silently starting from the clock could reuse
    /// timestamps the peer has already seen.
    pub fn load(&self) -> std::io::Result<Option<u64>> {
        match std::fs::read_to_string(&self.path) {
            Ok(text) => text.trim().parse::<u64>().map(Some).map_err(|_| {
                std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    format!(
                        "{} does not hold a signing timestamp (a decimal number); check it, or remove it to start from the clock",
                        self.path.display()
                    ),
                )
            }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e),
        }
    }

    /// Replaces the stored timestamp.
    pub fn store(&self, timestamp: u64) -> std::io::Result<()> {
        let mut tmp = self.path.clone().into_os_string();
        tmp.push(".tmp");
        let tmp = PathBuf::from(tmp);
        {
            let mut file = std::fs::OpenOptions::new()
                .write(true)
                .create(true)
                .truncate(true)
                .mode(0o600)
                .open(&tmp)?;
            writeln!(file, "{timestamp}")?;
            file.sync_all()?;
        }
        std::fs::rename(&tmp, &self.path)
    }
}

/// Where the timestamp of a key file lives unless the mission says otherwise: beside the key,
/// `KEYFILE.timestamp`.
pub fn default_timestamp_path(key_file: &Path) -> PathBuf {
    let mut path = key_file.as_os_str().to_owned();
    path.push(".timestamp");
    PathBuf::from(path)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use mavlink::dialects::common::HEARTBEAT_DATA;

    fn key(b: u8) -> SigningKey {
        SigningKey([b; KEY_LEN])
    }

    fn header(system_id: u32) -> MavHeader {
        MavHeader {
            system_id,
            component_id: 1,
            sequence: 0,
        }
    }

    fn heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())
    }

    const NOW: u64 = 300_000_000_000; // about 2024

    #[test]
    fn debug_never_shows_the_key() {
        let k = SigningKey([0xAB; KEY_LEN]);
        let text = format!("{k:?} {:?}", Signer::new(k.clone(), 0, 0));
        assert!(
            !text.contains("171") && !text.to_lowercase().contains("ab, "),
            "{text}"
        );
        assert!(text.contains("redacted"));
    }

    #[test]
    fn key_files_are_32_raw_bytes_or_64_hex_digits() {
        assert_eq!(parse_key(&[7u8; 32]).unwrap(), key(7));
        let hex = "07".repeat(32);
        assert_eq!(parse_key(hex.as_bytes()).unwrap(), key(7));
        assert_eq!(parse_key(format!("{hex}\n").as_bytes()).unwrap(), key(7));
        assert_eq!(parse_key(format!("{hex}\r\n").as_bytes()).unwrap(), key(7));
        assert_eq!(
            parse_key("aB".repeat(32).as_bytes()).unwrap(),
            key(0xAB),
            "either case"
        );
        for bad in [
            &b""[..],
            &[1u8; 31][..],
            &[1u8; 33][..],
            "07".repeat(31).as_bytes(),
            format!("{hex}\n\n").as_bytes(),
            format!("{}zz", "07".repeat(31)).as_bytes(),
        ] {
            let e = parse_key(bad).unwrap_err();
            assert!(!e.contains("07070707"), "{e}");
        }
    }

    #[test]
    fn signed_frames_verify_with_the_same_key_only() {
        let mut tx = Signer::new(key(1), 3, NOW);
        let frame = tx.encode(header(1), &heartbeat(), NOW);
        let mut rx = Signer::new(key(1), 0, NOW);
        assert_eq!(rx.verify(&MAVLinkMessageRaw::V2(frame), NOW), Ok(()));
        let mut wrong = Signer::new(key(2), 0, NOW);
        assert_eq!(
            wrong.verify(&MAVLinkMessageRaw::V2(frame), NOW),
            Err(Rejection::BadSignature)
        );
        // A flipped payload bit breaks the signature.
        let mut tampered = tx.encode(header(1), &heartbeat(), NOW);
        let at = tampered.payload().len(); // last payload byte, inside the signed span
        tampered.as_mut_slice()[9 + at] ^= 1;
        assert_eq!(
            rx.verify(&MAVLinkMessageRaw::V2(tampered), NOW),
            Err(Rejection::BadSignature)
        );
        let (_, decoded) = decode(&MAVLinkMessageRaw::V2(frame)).unwrap();
        assert_eq!(decoded, heartbeat());
    }

    #[test]
    fn unsigned_frames_are_refused() {
        let mut unsigned = MAVLinkV2MessageRaw::new();
        unsigned.serialize_message(header(1), &heartbeat());
        let mut rx = Signer::new(key(1), 0, NOW);
        assert_eq!(
            rx.verify(&MAVLinkMessageRaw::V2(unsigned), NOW),
            Err(Rejection::Unsigned)
        );
        let mut v1 = mavlink::MAVLinkV1MessageRaw::new();
        v1.serialize_message(header(1), &heartbeat());
        assert_eq!(
            rx.verify(&MAVLinkMessageRaw::V1(v1), NOW),
            Err(Rejection::Unsigned)
        );
    }

    #[test]
    fn replays_and_stale_new_streams_are_refused() {
        let mut tx = Signer::new(key(1), 0, NOW);
        let first = tx.encode(header(1), &heartbeat(), NOW);
        let second = tx.encode(header(1), &heartbeat(), NOW);
        let mut rx = Signer::new(key(1), 0, NOW);
        assert_eq!(rx.verify(&MAVLinkMessageRaw::V2(second), NOW), Ok(()));
        assert_eq!(
            rx.verify(&MAVLinkMessageRaw::V2(second), NOW),
            Err(Rejection::Replayed),
            "the same frame again"
        );
        assert_eq!(
            rx.verify(&MAVLinkMessageRaw::V2(first), NOW),
            Err(Rejection::Replayed),
            "an older frame of the same stream"
        );
        // Another stream (system 2), two minutes old: refused; one 30 s old: accepted.
        let mut old = Signer::new(key(1), 0, 0);
        let stale = old.encode(header(2), &heartbeat(), NOW - 2 * NEW_STREAM_WINDOW);
        assert_eq!(
            rx.verify(&MAVLinkMessageRaw::V2(stale), NOW),
            Err(Rejection::StaleStream)
        );
        let mut recent = Signer::new(key(1), 0, 0);
        let ok = recent.encode(header(3), &heartbeat(), NOW - NEW_STREAM_WINDOW / 2);
        assert_eq!(rx.verify(&MAVLinkMessageRaw::V2(ok), NOW), Ok(()));
    }

    #[test]
    fn an_accepted_later_timestamp_moves_ours_forward() {
        let mut tx = Signer::new(key(1), 0, NOW + 1_000_000);
        let frame = tx.encode(header(1), &heartbeat(), NOW);
        let mut rx = Signer::new(key(1), 0, NOW);
        rx.verify(&MAVLinkMessageRaw::V2(frame), NOW).unwrap();
        assert!(rx.timestamp() > NOW + 1_000_000);
        let reply = rx.encode(header(1), &heartbeat(), NOW);
        assert!(reply.signature_timestamp() > frame.signature_timestamp());
    }

    #[test]
    fn outgoing_timestamps_strictly_increase_even_when_the_clock_goes_back() {
        let mut tx = Signer::new(key(1), 0, NOW);
        let mut last = 0;
        for now in [NOW, NOW, NOW - 5_000_000, 0, NOW + 10] {
            let t = tx
                .encode(header(1), &heartbeat(), now)
                .signature_timestamp();
            assert!(t > last, "{t} after {last}");
            last = t;
        }
    }

    #[test]
    fn the_clock_to_timestamp_conversion_uses_the_2015_epoch_and_10_us_units() {
        assert_eq!(
            timestamp_from_unix(Duration::from_secs(MAVLINK_EPOCH_UNIX_S)),
            0
        );
        assert_eq!(
            timestamp_from_unix(Duration::from_secs(MAVLINK_EPOCH_UNIX_S + 1)),
            100_000
        );
        assert_eq!(
            timestamp_from_unix(Duration::from_micros(MAVLINK_EPOCH_UNIX_S * 1_000_000 + 25)),
            2
        );
        assert_eq!(timestamp_from_unix(Duration::from_secs(1_000)), 0, "1970");
    }

    #[test]
    fn a_restart_starts_past_the_persisted_timestamp() {
        assert_eq!(initial_timestamp(NOW, None), NOW);
        assert_eq!(initial_timestamp(NOW, Some(NOW - 10 * RESTART_MARGIN)), NOW);
        // The clock went back (or was never set): the persisted value wins, with the margin.
        assert_eq!(initial_timestamp(0, Some(NOW)), NOW + RESTART_MARGIN);
        assert_eq!(initial_timestamp(NOW - 1, Some(NOW)), NOW + RESTART_MARGIN);
        assert!(RESTART_MARGIN >= 100_000 * PERSIST_EVERY.as_secs());
    }

    /// The whole path across a restart, with the file: run, persist, "restart" with a clock an
    /// hour behind, and the first timestamp after the restart is later than every one before.
    #[test]
    fn the_timestamp_never_goes_backwards_across_a_restart_through_the_file() {
        let dir = std::env::temp_dir().join(format!("rangedock-signing-ts-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = TimestampFile::new(dir.join("signing.timestamp"));
        let _ = std::fs::remove_file(file.path());
        assert_eq!(file.load().unwrap(), None);
        let mut before = Signer::new(key(1), 0, initial_timestamp(NOW, file.load().unwrap()));
        let mut last = 0;
        for i in 0..100 {
            last = before
                .encode(header(1), &heartbeat(), NOW + i)
                .signature_timestamp();
        }
        file.store(before.timestamp()).unwrap();
        // Killed after the write: a few more messages that the file never saw.
        for i in 0..100 {
            last = before
                .encode(header(1), &heartbeat(), NOW + 100 + i)
                .signature_timestamp();
        }
        let text = std::fs::read_to_string(file.path()).unwrap();
        assert!(
            text.ends_with('\n') && text.trim().parse::<u64>().is_ok(),
            "{text:?}"
        );
        let mode = std::fs::metadata(file.path()).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        let clock_an_hour_behind = NOW - 360_000_000;
        let mut after = Signer::new(
            key(1),
            0,
            initial_timestamp(clock_an_hour_behind, file.load().unwrap()),
        );
        let first = after
            .encode(header(1), &heartbeat(), clock_an_hour_behind)
            .signature_timestamp();
        assert!(first > last, "after the restart {first}, before {last}");
        std::fs::write(file.path(), "garbage\n").unwrap();
        assert!(
            file.load().is_err(),
            "a damaged file is an error, not a fresh start"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn key_files_readable_by_others_are_refused() {
        let dir =
            std::env::temp_dir().join(format!("rangedock-signing-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("key");
        std::fs::write(&path, [9u8; 32]).unwrap();
        for (mode, ok) in [
            (0o600, true),
            (0o400, true),
            (0o640, false),
            (0o604, false),
            (0o620, false),
        ] {
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(mode)).unwrap();
            match load_key(&path) {
                Ok(k) => assert!(ok && k == key(9), "{mode:o}"),
                Err(e) => {
                    assert!(!ok, "{mode:o}: {e}");
                    let text = e.to_string();
                    assert!(
                        text.contains(&format!("{mode:04o}")) && text.contains("chmod 600"),
                        "{text}"
                    );
                }
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
