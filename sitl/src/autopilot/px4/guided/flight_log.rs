//! PX4's flight logs as the log-download protocol serves them: one log per arming, written
//! from arming to disarming (`SDLOG_MODE` 0, the default), listed by LOG_REQUEST_LIST (one
//! LOG_ENTRY per log with id, size and count; with no log a single LOG_ENTRY with num_logs 0)
//! and read by LOG_REQUEST_DATA (LOG_DATA of at most 90 bytes from the requested offset)
//! (PX4-Autopilot src/modules/mavlink/mavlink_log_handler.cpp; mavlink.io/en/services/
//! log_download.html). Ids count from 0, in the order the logs were written; the log being
//! written is listed too, as PX4 lists every file of its log directory.
//!
//! The logs are ULog files (docs.px4.io dev_log/ulog_file_format.html): the 16-byte header,
//! the flag bits, one format and its subscription, an info message, and the vehicle's local
//! position estimate (`vehicle_local_position`: timestamp, x, y, z, vx, vy, vz) at 5 Hz.

use mavlink::dialects::common::{LOG_DATA_DATA, LOG_ENTRY_DATA, MavMessage};
use rangedock::geometry::Ned;

/// Samples per second of the position log.
const SAMPLE_HZ: f64 = 5.0;
/// LOG_DATA sent for one request at most (PX4 sends a request's data in bursts; the client
/// asks again from where it got to).
const MAX_PACKETS_PER_REQUEST: usize = 512;
const FORMAT: &str =
    "vehicle_local_position:uint64_t timestamp;float x;float y;float z;float vx;float vy;float vz;";
const MSG_ID: u16 = 0;

/// One ULog message: size, type, payload.
fn message(kind: u8, payload: &[u8]) -> Vec<u8> {
    let mut m = Vec::with_capacity(payload.len() + 3);
    m.extend_from_slice(
        &u16::try_from(payload.len())
            .unwrap_or(u16::MAX)
            .to_le_bytes(),
    );
    m.push(kind);
    m.extend_from_slice(payload);
    m
}

/// A new ULog file started at `timestamp_us`, up to its first data message.
fn start(timestamp_us: u64) -> Vec<u8> {
    let mut f = b"ULog\x01\x12\x35\x01".to_vec();
    f.extend_from_slice(&timestamp_us.to_le_bytes());
    f.extend(message(b'B', &[0u8; 40]));
    f.extend(message(b'F', FORMAT.as_bytes()));
    let key = b"char[14] sys_name";
    let mut info = vec![u8::try_from(key.len()).unwrap_or(0)];
    info.extend_from_slice(key);
    info.extend_from_slice(b"rangedock-sitl");
    f.extend(message(b'I', &info));
    let mut add = vec![0u8];
    add.extend_from_slice(&MSG_ID.to_le_bytes());
    add.extend_from_slice(b"vehicle_local_position");
    f.extend(message(b'A', &add));
    f
}

/// The logs written so far and the one being written.
#[derive(Debug, Clone, Default)]
pub(crate) struct FlightLogs {
    done: Vec<Vec<u8>>,
    writing: Option<(Vec<u8>, f64)>,
}

impl FlightLogs {
    /// Arming starts a log, disarming ends it.
    pub(crate) fn on_arming(&mut self, armed: bool, now_s: f64, boot_s: f64) {
        if armed {
            let us = ((now_s - boot_s).max(0.0) * 1e6) as u64;
            self.writing = Some((start(us), f64::NEG_INFINITY));
        } else if let Some((log, _)) = self.writing.take() {
            self.done.push(log);
        }
    }

    /// While a log is written: the position estimate, at [`SAMPLE_HZ`].
    pub(crate) fn sample(&mut self, now_s: f64, boot_s: f64, position: Option<Ned>, v: Ned) {
        let (Some((log, last_s)), Some(p)) = (self.writing.as_mut(), position) else {
            return;
        };
        if now_s - *last_s < 1.0 / SAMPLE_HZ - 1e-9 {
            return;
        }
        *last_s = now_s;
        let mut d = MSG_ID.to_le_bytes().to_vec();
        d.extend_from_slice(&(((now_s - boot_s).max(0.0) * 1e6) as u64).to_le_bytes());
        for x in [p.x, p.y, p.z, v.x, v.y, v.z] {
            d.extend_from_slice(&(x as f32).to_le_bytes());
        }
        log.extend(message(b'D', &d));
    }

    /// Log `id` as written so far.
    fn log(&self, id: u16) -> Option<&Vec<u8>> {
        let id = usize::from(id);
        self.done.get(id).or_else(|| {
            self.writing
                .as_ref()
                .filter(|_| id == self.done.len())
                .map(|w| &w.0)
        })
    }

    /// The answer to LOG_REQUEST_LIST.
    pub(crate) fn entries(&self) -> Vec<MavMessage> {
        let count = self.done.len() + usize::from(self.writing.is_some());
        let count = u16::try_from(count).unwrap_or(u16::MAX);
        if count == 0 {
            return vec![MavMessage::LOG_ENTRY(LOG_ENTRY_DATA::default())];
        }
        (0..count)
            .map(|id| {
                MavMessage::LOG_ENTRY(LOG_ENTRY_DATA {
                    time_utc: 0,
                    size: self
                        .log(id)
                        .map_or(0, |l| u32::try_from(l.len()).unwrap_or(u32::MAX)),
                    id,
                    num_logs: count,
                    last_log_num: count - 1,
                })
            })
            .collect()
    }

    /// The answer to LOG_REQUEST_DATA of `count` bytes of log `id` from `ofs`; nothing for an
    /// unknown log.
    pub(crate) fn data(&self, id: u16, ofs: u32, count: u32) -> Vec<MavMessage> {
        let Some(log) = self.log(id) else {
            return Vec::new();
        };
        let start = (ofs as usize).min(log.len());
        let end = start.saturating_add(count as usize).min(log.len());
        let mut out: Vec<MavMessage> = log[start..end]
            .chunks(90)
            .take(MAX_PACKETS_PER_REQUEST)
            .enumerate()
            .map(|(k, chunk)| {
                let mut data = [0u8; 90];
                data[..chunk.len()].copy_from_slice(chunk);
                MavMessage::LOG_DATA(LOG_DATA_DATA {
                    ofs: u32::try_from(start + 90 * k).unwrap_or(u32::MAX),
                    id,
                    count: u8::try_from(chunk.len()).unwrap_or(90),
                    data,
                })
            })
            .collect();
        if out.is_empty() {
            // At or past the end: one empty LOG_DATA says so.
            out.push(MavMessage::LOG_DATA(LOG_DATA_DATA {
                ofs,
                id,
                count: 0,
                data: [0; 90],
            }));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_log_per_arming_listed_and_read_back_byte_for_byte() {
        let mut logs = FlightLogs::default();
        assert!(matches!(logs.entries().as_slice(), [MavMessage::LOG_ENTRY(e)] if e.num_logs == 0));
        logs.on_arming(true, 1.0, 0.0);
        for k in 0..50 {
            let t = 1.0 + f64::from(k) * 0.1;
            logs.sample(t, 0.0, Some(Ned::new(t, 0.0, -2.0)), Ned::zeros());
        }
        logs.on_arming(false, 6.0, 0.0);
        let entries = logs.entries();
        let [MavMessage::LOG_ENTRY(e)] = entries.as_slice() else {
            panic!("{entries:?}")
        };
        assert_eq!((e.id, e.num_logs, e.last_log_num), (0, 1, 0));
        let mut bytes = Vec::new();
        for m in logs.data(0, 0, u32::MAX) {
            if let MavMessage::LOG_DATA(d) = m {
                assert_eq!(d.ofs as usize, bytes.len());
                bytes.extend_from_slice(&d.data[..usize::from(d.count)]);
            }
        }
        assert_eq!(bytes.len(), e.size as usize);
        assert_eq!(&bytes[..7], b"ULog\x01\x12\x35");
        // 25 samples at 5 Hz: header 16, then messages; each data message 2 + 8 + 24 bytes.
        let data_messages = bytes.windows(3).filter(|w| w == &[34, 0, b'D']).count();
        assert_eq!(data_messages, 25);
        assert!(logs.data(1, 0, 90).is_empty(), "no log 1");
        // The next arming's log is listed while it is written.
        logs.on_arming(true, 7.0, 0.0);
        assert!(
            matches!(logs.entries().as_slice(), [_, MavMessage::LOG_ENTRY(e)] if e.id == 1 && e.num_logs == 2)
        );
        assert!(!logs.data(1, 0, 90).is_empty());
    }
}
