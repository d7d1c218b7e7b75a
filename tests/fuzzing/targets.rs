//! Fuzz targets over everything that reads untrusted input, shared by the bounded CI run
//! (`tests/fuzz.rs`) and the full-length bench (`cargo bench --bench fuzz`). Each target runs
//! one case per call from a seeded generator, so a failing case is reproducible from its seed
//! and index. A case fails by panicking (which the harness reports with its seed) or by
//! breaking a stated property.
//!
//! - `mavlink_messages`: arbitrary decoded MAVLink messages (every common-dialect id with
//!   random payload bytes) → vehicle events → the mission controller, which must never send a
//!   setpoint that is not finite or exceeds the mission's speed bound.
//! - `mavlink_bytes`: valid frames cut, spliced, bit-flipped and mixed with garbage, through the
//!   real MAVLink framing, then translated.
//! - `step_log`: a recorded step log with mutated lines, through the replay parser and the
//!   controller.
//! - `mission_toml`: the shipped missions mutated (bytes, lines, extreme numbers), through the
//!   mission loader and, when they load, the controller's constructor.
//! - `uwb_bytes`: bytes biased to each UWB protocol's alphabet, through every decoder.

#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::io::Cursor;
use std::path::Path;
use std::time::Duration;

use mavlink::dialects::common::{
    EXTENDED_SYS_STATE_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, MavAutopilot, MavLandedState,
    MavMessage, MavModeFlag, MavState, MavType, MavVtolState,
};
use mavlink::{MavHeader, MavlinkVersion, Message};
use rangedock::autopilot::translate::translate;
use rangedock::mission::Mission;
use rangedock::service::Phase;
use rangedock::service::control::{MissionControl, Outgoing, RangeReading, TickInput, TimedEvent};
use rangedock::uwb::{Protocol, RangeDecoder, RangeLimits};

/// SplitMix64: small, fast and reproducible.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in 0..n (n > 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }

    pub fn chance(&mut self, p: f64) -> bool {
        ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64) < p
    }

    pub fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.next_u64() as u8).collect()
    }

    /// A float that is often hostile: NaN, ±∞, huge, tiny, negative zero or ordinary.
    pub fn nasty_f64(&mut self) -> f64 {
        match self.below(8) {
            0 => f64::NAN,
            1 => f64::INFINITY,
            2 => f64::NEG_INFINITY,
            3 => 1e300 * if self.chance(0.5) { 1.0 } else { -1.0 },
            4 => -0.0,
            5 => f64::from_bits(self.next_u64()),
            _ => (self.next_u64() % 20_000) as f64 / 100.0 - 100.0,
        }
    }
}

/// Every message id of the common dialect.
pub fn message_ids() -> Vec<u32> {
    (0..=u32::from(u16::MAX))
        .filter(|id| MavMessage::default_message_from_id(*id).is_some())
        .collect()
}

const MISSION: &str = include_str!("../../config/sitl-px4.toml");

/// A controller for fuzzing: the SITL PX4 mission (it engages by itself).
pub fn controller() -> (MissionControl, f64) {
    let mission = Mission::from_toml_str(MISSION).expect("the SITL mission loads");
    let bound = mission.docking.gains.max_speed_m_s;
    (MissionControl::new(&mission), bound)
}

/// The safety property every controller output must keep.
pub fn assert_setpoints_within(sends: &[Outgoing], max_speed_m_s: f64) {
    for s in sends {
        if let Outgoing::Setpoint {
            velocity_m_s,
            yaw_rad,
            ..
        } = s
        {
            let speed = velocity_m_s.iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!(
                velocity_m_s.iter().all(|v| v.is_finite()) && yaw_rad.is_finite(),
                "non-finite setpoint {s:?}"
            );
            assert!(
                speed <= max_speed_m_s + 1e-9,
                "setpoint {speed} m/s above the bound {max_speed_m_s}: {s:?}"
            );
        }
    }
}

/// State kept across the cases of [`mavlink_messages`]: one controller fed for many periods.
pub struct MessageFuzz {
    ids: Vec<u32>,
    control: MissionControl,
    max_speed_m_s: f64,
    t_s: f64,
    ticks: u64,
    /// Periods that ended in the docking phase: the fuzzing reached the docking law.
    pub docking_ticks: u64,
}

/// What a healthy PX4 in OFFBOARD, flying, says every period: heartbeat, position, landed
/// state. Mixed into the arbitrary messages so that the controller gets past waiting.
fn plausible_vehicle(rng: &mut Rng, t_s: f64, at: [f32; 2]) -> Vec<MavMessage> {
    let heartbeat = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 6 << 16,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let position = MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms: (t_s * 1000.0) as u32,
        x: at[0] + (rng.below(21) as f32 - 10.0) / 1000.0,
        y: at[1] + (rng.below(21) as f32 - 10.0) / 1000.0,
        z: -2.5 - rng.below(10) as f32 / 1000.0,
        vx: 0.0,
        vy: 0.0,
        vz: 0.0,
    });
    let landed = MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
        vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
        landed_state: MavLandedState::MAV_LANDED_STATE_IN_AIR,
    });
    vec![heartbeat, position, landed]
}

impl MessageFuzz {
    pub fn new() -> Self {
        let (control, max_speed_m_s) = controller();
        Self {
            ids: message_ids(),
            control,
            max_speed_m_s,
            t_s: 0.0,
            ticks: 0,
            docking_ticks: 0,
        }
    }

    /// One case: a handful of arbitrary messages (and sometimes a plausible position or
    /// heartbeat so that the controller gets past waiting), then one controller period.
    pub fn case(&mut self, rng: &mut Rng) {
        let mut events = Vec::new();
        if rng.chance(0.9) {
            // The vehicle drifts slowly; the garbage below may claim otherwise.
            let drift = (self.ticks % 600) as f32 / 100.0;
            for message in plausible_vehicle(rng, self.t_s, [drift, -drift / 2.0]) {
                if let Some(event) = translate(1, &message) {
                    events.push(TimedEvent {
                        at_s: self.t_s,
                        component_id: 1,
                        event,
                    });
                }
            }
        }
        for _ in 0..1 + rng.below(6) {
            let id = self.ids[rng.below(self.ids.len())];
            let n = rng.below(256);
            let payload = rng.bytes(n);
            let version = if rng.chance(0.5) {
                MavlinkVersion::V2
            } else {
                MavlinkVersion::V1
            };
            let Ok(message) = MavMessage::parse(version, id, &payload) else {
                continue;
            };
            let system_id = if rng.chance(0.8) {
                1
            } else {
                rng.below(256) as u32
            };
            let component_id = if rng.chance(0.8) {
                1
            } else {
                rng.next_u64() as u8
            };
            if let Some(event) = translate(system_id, &message) {
                let at_s = if rng.chance(0.9) {
                    self.t_s
                } else {
                    rng.nasty_f64()
                };
                events.push(TimedEvent {
                    at_s,
                    component_id,
                    event,
                });
            }
        }
        let range = rng.chance(0.7).then(|| RangeReading {
            range_m: if rng.chance(0.8) {
                1.0 + rng.below(2000) as f64 / 100.0
            } else {
                rng.nasty_f64()
            },
            rx_s: if rng.chance(0.9) {
                self.t_s
            } else {
                rng.nasty_f64()
            },
        });
        let t_s = if rng.chance(0.98) {
            self.t_s
        } else {
            // Time going backwards, or a jump.
            rng.nasty_f64()
        };
        let out = self.control.tick(TickInput {
            t_s,
            range,
            events,
            shutdown: rng.chance(0.001),
            counters: Default::default(),
            peer_ranges: Vec::new(),
        });
        assert_setpoints_within(&out.sends, self.max_speed_m_s);
        if self.control.phase() == Phase::Docking {
            self.docking_ticks += 1;
        }
        self.t_s += 0.1;
        self.ticks += 1;
        if self.control.phase() == Phase::Finishing && rng.chance(0.05) {
            // Ended (aborted, most likely): a fresh controller, so that every phase is fuzzed.
            self.control = controller().0;
            self.t_s = 0.0;
        }
    }
}

impl Default for MessageFuzz {
    fn default() -> Self {
        Self::new()
    }
}

/// One case of `mavlink_bytes`: a stream of valid frames damaged and mixed with garbage,
/// through the real framing; every decoded message is translated. Returns the messages
/// decoded.
pub fn mavlink_bytes(rng: &mut Rng, ids: &[u32]) -> usize {
    let mut stream = Vec::new();
    for _ in 0..1 + rng.below(5) {
        match rng.below(3) {
            0 => {
                let n = rng.below(64);
                stream.extend(rng.bytes(n));
            }
            _ => {
                let id = ids[rng.below(ids.len())];
                let Ok(message) = MavMessage::parse(MavlinkVersion::V2, id, &rng.bytes(255)) else {
                    continue;
                };
                let header = MavHeader {
                    system_id: u32::from(rng.next_u64() as u8),
                    component_id: rng.next_u64() as u8,
                    sequence: rng.next_u64() as u8,
                };
                let version = if rng.chance(0.7) {
                    MavlinkVersion::V2
                } else {
                    MavlinkVersion::V1
                };
                let mut frame = Vec::new();
                let _ = mavlink::write_versioned_msg(&mut frame, version, header, &message);
                if rng.chance(0.3) && !frame.is_empty() {
                    let i = rng.below(frame.len());
                    frame[i] ^= 1 << rng.below(8);
                }
                if rng.chance(0.2) {
                    frame.truncate(rng.below(frame.len() + 1));
                }
                stream.extend(frame);
            }
        }
    }
    let mut reader = mavlink::MavlinkReader::new(Cursor::new(stream));
    let mut decoded = 0;
    loop {
        match reader.read_any_message::<MavMessage>() {
            Ok((header, message)) => {
                decoded += 1;
                let _ = translate(header.system_id, &message);
                let _ = message.message_id();
            }
            Err(mavlink::error::MessageReadError::Io(_)) => break,
            Err(_) => {}
        }
    }
    decoded
}

/// The lines of a real step log: the recorded PX4 SITL flight, header first.
pub fn step_log_lines() -> Vec<String> {
    include_str!("../golden/sitl-px4-dock.steps.jsonl")
        .lines()
        .map(str::to_owned)
        .collect()
}

fn mutate_text(rng: &mut Rng, text: &mut Vec<u8>) {
    if text.is_empty() {
        let n = 1 + rng.below(8);
        text.extend(rng.bytes(n));
        return;
    }
    match rng.below(6) {
        0 => {
            let i = rng.below(text.len());
            text[i] = rng.next_u64() as u8;
        }
        1 => {
            let i = rng.below(text.len());
            let n = rng.below(16).min(text.len() - i);
            text.drain(i..i + n);
        }
        2 => {
            let i = rng.below(text.len() + 1);
            let n = rng.below(8);
            let junk = rng.bytes(n);
            text.splice(i..i, junk);
        }
        3 => {
            let i = rng.below(text.len());
            text.truncate(i);
        }
        4 => {
            // A number swapped for a hostile one.
            let hostile = [
                "NaN",
                "1e309",
                "-1e309",
                "-0",
                "1e-320",
                "99999999999999999999",
                "-5",
                "0",
                "null",
                "\"x\"",
                "[]",
                "{}",
            ];
            let i = rng.below(text.len());
            if let Some(start) = (i..text.len()).find(|&j| text[j].is_ascii_digit()) {
                let end = (start..text.len())
                    .find(|&j| !(text[j].is_ascii_digit() || b".eE-+".contains(&text[j])))
                    .unwrap_or(text.len());
                let with = hostile[rng.below(hostile.len())].as_bytes().to_vec();
                text.splice(start..end, with);
            }
        }
        _ => {
            let i = rng.below(text.len());
            text[i] ^= 1 << rng.below(8);
        }
    }
}

/// One case of `step_log`: the header and a run of records, a few of them mutated, replayed.
/// Returns whether the replay accepted the log.
pub fn step_log(rng: &mut Rng, lines: &[String]) -> bool {
    let start = 1 + rng.below(lines.len().saturating_sub(40).max(1));
    let mut log: Vec<Vec<u8>> = std::iter::once(&lines[0])
        .chain(lines.iter().skip(start).take(1 + rng.below(30)))
        .map(|l| l.as_bytes().to_vec())
        .collect();
    for _ in 0..1 + rng.below(3) {
        let i = if rng.chance(0.1) {
            0
        } else {
            rng.below(log.len())
        };
        mutate_text(rng, &mut log[i]);
    }
    let text = log.join(&b'\n');
    rangedock::service::replay::replay_from(Cursor::new(text), Path::new("fuzz.steps.jsonl"))
        .is_ok()
}

/// The shipped missions.
pub fn missions() -> Vec<String> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("config");
    let mut texts: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect();
    texts.sort();
    texts
}

/// One case of `mission_toml`: a shipped mission with a few mutations, loaded; a mission that
/// loads also builds a controller. Returns whether it loaded.
pub fn mission_toml(rng: &mut Rng, texts: &[String]) -> bool {
    let mut text = texts[rng.below(texts.len())].clone().into_bytes();
    for _ in 0..1 + rng.below(4) {
        if rng.chance(0.2) {
            // Drop or duplicate a whole line.
            let lines: Vec<&[u8]> = text.split(|b| *b == b'\n').collect();
            let i = rng.below(lines.len());
            let mut out: Vec<&[u8]> = lines.clone();
            if rng.chance(0.5) {
                out.remove(i);
            } else {
                out.insert(i, lines[i]);
            }
            text = out.join(&b'\n');
        } else {
            mutate_text(rng, &mut text);
        }
    }
    let Ok(text) = String::from_utf8(text) else {
        return false;
    };
    match Mission::from_toml_str(&text) {
        Ok(mission) => {
            let _ = MissionControl::new(&mission);
            true
        }
        Err(e) => {
            assert!(!e.to_string().is_empty());
            false
        }
    }
}

/// Bytes that each protocol's frames are made of, to get past the frame-start search.
fn alphabet(protocol: Protocol) -> &'static [u8] {
    match protocol {
        Protocol::Nlink => &[0x55, 0x04, 0x00, 0x01, 0x02, 0xFF, 0x10, 0x80],
        Protocol::Dwm1001Shell => b"POS,DIST,AN0,0x1234,.-1234567890\r\n ",
        Protocol::Dwm1001Tlv => &[0x40, 0x01, 0x00, 0x41, 0x49, 0x48, 0x0D, 0x02, 0x14, 0xFF],
        Protocol::Text => b"range: 0x1234 1.234 m rx -80.5 dBm mc ma\r\n,. -0123456789",
    }
}

/// Well-formed frames of each protocol (from `uwb.md`'s layouts), mutated by the cases.
fn seed_frames(protocol: Protocol) -> Vec<Vec<u8>> {
    match protocol {
        Protocol::Nlink => Vec::new(),
        Protocol::Dwm1001Shell => vec![
            b"DIST,2,AN0,022E,7.94,8.03,0.00,3.44,AN1,9280,7.95,0.00,0.00,5.68\n".to_vec(),
            b"POS,7.10,5.24,-2.03,53\n".to_vec(),
        ],
        Protocol::Dwm1001Tlv => {
            // loc_get answer: status 0x40, position 0x41, distances 0x49 with one anchor.
            let mut f = vec![0x40, 0x01, 0x00, 0x41, 0x0D];
            f.extend([0u8; 13]);
            f.extend([0x49, 21, 0x01, 0x2E, 0x02]);
            f.extend(2470u32.to_le_bytes());
            f.push(100);
            f.extend([0u8; 13]);
            vec![f]
        }
        Protocol::Text => vec![
            b"from: 1786\t Range: 2.47 m\t RX power: -80.50 dBm\n".to_vec(),
            b"from: 0001 Range: 10.02 m\n".to_vec(),
        ],
    }
}

/// One case of `uwb_bytes`: biased bytes in random chunks through the protocol's decoder.
/// Returns the samples decoded.
pub fn uwb_bytes(rng: &mut Rng, protocol: Protocol) -> usize {
    let limits = RangeLimits::default();
    let mut decoder = RangeDecoder::new(protocol, limits);
    let symbols = alphabet(protocol);
    let seeds = seed_frames(protocol);
    let mut bytes = Vec::new();
    for _ in 0..1 + rng.below(8) {
        if !seeds.is_empty() && rng.chance(0.6) {
            let mut frame = seeds[rng.below(seeds.len())].clone();
            if rng.chance(0.5) {
                mutate_text(rng, &mut frame);
            }
            bytes.extend(frame);
        } else {
            for _ in 0..rng.below(80) {
                let b = if rng.chance(0.7) {
                    symbols[rng.below(symbols.len())]
                } else {
                    rng.next_u64() as u8
                };
                bytes.push(b);
            }
        }
    }
    let len = bytes.len();
    let mut out = Vec::new();
    let mut rest = &bytes[..];
    while !rest.is_empty() {
        let n = 1 + rng.below(rest.len().min(64));
        let (chunk, tail) = rest.split_at(n);
        // The decoder takes every byte (it bounds its own buffer) and returns the frames.
        decoder.decode(chunk, Duration::from_millis(1), &mut out);
        rest = tail;
    }
    assert!(
        decoder.buffered_len() <= 4096,
        "buffer grew to {}",
        decoder.buffered_len()
    );
    assert_eq!(
        decoder.counters().bytes_in,
        len as u64,
        "every byte was taken"
    );
    for s in &out {
        assert!(s.range_m.is_finite(), "{s:?}");
    }
    out.len()
}

/// One target's run: its name, the cases run, what they did, and the wall time.
pub struct Row {
    pub target: String,
    pub cases: u64,
    pub detail: String,
    pub seconds: f64,
}

/// Runs `cases` cases of `one` from `seed`. A panic names the target, the seed and the case.
fn run_target(name: &str, cases: u64, seed: u64, mut one: impl FnMut(&mut Rng)) -> f64 {
    let mut rng = Rng::new(seed ^ fnv1a(name));
    let started = std::time::Instant::now();
    for i in 0..cases {
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| one(&mut rng)));
        if let Err(e) = outcome {
            let what = e
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default();
            panic!("fuzz target {name} failed at case {i} (seed {seed}): {what}");
        }
    }
    started.elapsed().as_secs_f64()
}

/// Runs `cases` cases of every target from `seed`.
pub fn run_all(cases: u64, seed: u64) -> Vec<Row> {
    let mut rows = Vec::new();
    let mut row = |target: &str, seconds: f64, detail: String| {
        rows.push(Row {
            target: target.to_owned(),
            cases,
            detail,
            seconds,
        })
    };
    let mut fuzz = MessageFuzz::new();
    let s = run_target("mavlink_messages", cases, seed, |rng| fuzz.case(rng));
    row(
        "mavlink_messages",
        s,
        format!(
            "{} controller periods, {} of them docking",
            fuzz.ticks, fuzz.docking_ticks
        ),
    );
    let ids = message_ids();
    let mut decoded = 0u64;
    let s = run_target("mavlink_bytes", cases, seed, |rng| {
        decoded += mavlink_bytes(rng, &ids) as u64
    });
    row("mavlink_bytes", s, format!("{decoded} messages decoded"));
    let lines = step_log_lines();
    let mut accepted = 0u64;
    let s = run_target("step_log", cases, seed, |rng| {
        accepted += u64::from(step_log(rng, &lines))
    });
    row(
        "step_log",
        s,
        format!("{accepted} replayed, the rest refused"),
    );
    let texts = missions();
    let mut loaded = 0u64;
    let s = run_target("mission_toml", cases, seed, |rng| {
        loaded += u64::from(mission_toml(rng, &texts))
    });
    row(
        "mission_toml",
        s,
        format!("{loaded} loaded, the rest refused"),
    );
    for protocol in Protocol::ALL {
        let name = format!("uwb_bytes/{}", protocol.name());
        let mut samples = 0u64;
        let s = run_target(&name, cases, seed, |rng| {
            samples += uwb_bytes(rng, protocol) as u64
        });
        row(&name, s, format!("{samples} samples decoded"));
    }
    rows
}

/// FNV-1a of a target's name, to give each target its own stream from one seed.
fn fnv1a(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    })
}
