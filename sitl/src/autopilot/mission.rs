//! The MAVLink mission protocol, far enough for ground stations to connect: the mission, fence
//! and rally lists can be downloaded (MISSION_REQUEST_LIST → MISSION_COUNT, MISSION_REQUEST_INT
//! or MISSION_REQUEST → the item), uploaded (MISSION_COUNT → MISSION_REQUEST_INT per item →
//! MISSION_ACK) and cleared (MISSION_CLEAR_ALL → MISSION_ACK). Uploaded items are stored and
//! read back; no flight mode flies them.
//!
//! ArduPilot's mission always holds home as item 0, so an "empty" ArduPilot mission has one
//! item (ArduPilot libraries/AP_Mission: `num_commands()` counts home; `mavlink.md` §2). PX4's
//! empty mission has none.

use mavlink::dialects::common::{
    MISSION_ACK_DATA, MISSION_COUNT_DATA, MISSION_ITEM_DATA, MISSION_ITEM_INT_DATA,
    MISSION_REQUEST_INT_DATA, MavCmd, MavFrame, MavMessage, MavMissionResult, MavMissionType,
};

/// Most items one list accepts; larger uploads are refused with MAV_MISSION_NO_SPACE.
pub const CAPACITY: u16 = 500;
/// An upload waits this long for the next item before asking again (s).
const ITEM_TIMEOUT_S: f64 = 1.0;
/// Requests for one item before the upload is abandoned.
const ITEM_RETRIES: u32 = 5;

/// Who the autopilot answers: (system, component).
pub type Partner = (u8, u8);

#[derive(Debug, Clone)]
struct Upload {
    mission_type: MavMissionType,
    count: u16,
    items: Vec<MISSION_ITEM_INT_DATA>,
    partner: Partner,
    asked_at_s: f64,
    asks: u32,
}

/// The stored lists of one autopilot and an upload in progress.
#[derive(Debug, Clone, Default)]
pub struct MissionStore {
    mission: Vec<MISSION_ITEM_INT_DATA>,
    fence: Vec<MISSION_ITEM_INT_DATA>,
    rally: Vec<MISSION_ITEM_INT_DATA>,
    upload: Option<Upload>,
    /// ArduPilot: item 0 of the mission is home, as given by the personality.
    home_item: bool,
}

/// Home as mission item 0 (frame GLOBAL, altitude AMSL).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Home {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_amsl_m: f64,
}

fn ack(to: Partner, mission_type: MavMissionType, result: MavMissionResult) -> MavMessage {
    MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: to.0,
        target_component: to.1,
        mavtype: result,
        mission_type,
        opaque_id: 0,
    })
}

fn request(to: Partner, mission_type: MavMissionType, seq: u16) -> MavMessage {
    MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq,
        target_system: to.0,
        target_component: to.1,
        mission_type,
    })
}

/// Whether x/y of an item in `frame` are latitude/longitude (degrees·1e7 in MISSION_ITEM_INT)
/// rather than local metres (·1e4).
fn is_global(frame: MavFrame) -> bool {
    !matches!(
        frame,
        MavFrame::MAV_FRAME_LOCAL_NED | MavFrame::MAV_FRAME_LOCAL_ENU | MavFrame::MAV_FRAME_MISSION
    )
}

/// `$kind` with every field of the mission item `$item` but x and y, which are given: the two
/// wire forms of one item (MISSION_ITEM and MISSION_ITEM_INT) differ only in those.
macro_rules! item_with_xy {
    ($kind:ident, $item:expr, $x:expr, $y:expr) => {
        $kind {
            param1: $item.param1,
            param2: $item.param2,
            param3: $item.param3,
            param4: $item.param4,
            x: $x,
            y: $y,
            z: $item.z,
            seq: $item.seq,
            command: $item.command,
            target_system: $item.target_system,
            target_component: $item.target_component,
            frame: $item.frame,
            current: $item.current,
            autocontinue: $item.autocontinue,
            mission_type: $item.mission_type,
        }
    };
}

/// MISSION_ITEM (float x/y) from a stored MISSION_ITEM_INT: degrees for global frames.
fn float_item(item: &MISSION_ITEM_INT_DATA) -> MISSION_ITEM_DATA {
    let global = is_global(item.frame);
    let scale = if global { 1e-7 } else { 1e-4 };
    item_with_xy!(
        MISSION_ITEM_DATA,
        item,
        (f64::from(item.x) * scale) as f32,
        (f64::from(item.y) * scale) as f32
    )
}

/// MISSION_ITEM_INT from an uploaded MISSION_ITEM.
fn int_item(item: &MISSION_ITEM_DATA) -> MISSION_ITEM_INT_DATA {
    let global = is_global(item.frame);
    let scale = if global { 1e7 } else { 1e4 };
    item_with_xy!(
        MISSION_ITEM_INT_DATA,
        item,
        (f64::from(item.x) * scale).round() as i32,
        (f64::from(item.y) * scale).round() as i32
    )
}

impl MissionStore {
    /// A store whose mission starts with home (ArduPilot) or not (PX4).
    pub fn new(home_item: bool) -> Self {
        Self {
            home_item,
            ..Self::default()
        }
    }

    fn list(&self, t: MavMissionType) -> Option<&Vec<MISSION_ITEM_INT_DATA>> {
        match t {
            MavMissionType::MAV_MISSION_TYPE_MISSION => Some(&self.mission),
            MavMissionType::MAV_MISSION_TYPE_FENCE => Some(&self.fence),
            MavMissionType::MAV_MISSION_TYPE_RALLY => Some(&self.rally),
            _ => None,
        }
    }

    fn list_mut(&mut self, t: MavMissionType) -> Option<&mut Vec<MISSION_ITEM_INT_DATA>> {
        match t {
            MavMissionType::MAV_MISSION_TYPE_MISSION => Some(&mut self.mission),
            MavMissionType::MAV_MISSION_TYPE_FENCE => Some(&mut self.fence),
            MavMissionType::MAV_MISSION_TYPE_RALLY => Some(&mut self.rally),
            _ => None,
        }
    }

    /// Whether item 0 of list `t` is the home item.
    fn has_home(&self, t: MavMissionType) -> bool {
        self.home_item && t == MavMissionType::MAV_MISSION_TYPE_MISSION
    }

    /// Items of list `t` as downloaded (ArduPilot: home first, then the uploaded items 1..).
    pub fn count(&self, t: MavMissionType) -> Option<u16> {
        let stored = self.list(t)?.len();
        let n = if self.has_home(t) {
            stored.max(1)
        } else {
            stored
        };
        Some(u16::try_from(n).unwrap_or(u16::MAX))
    }

    fn item(&self, t: MavMissionType, seq: u16, home: &Home) -> Option<MISSION_ITEM_INT_DATA> {
        if self.has_home(t) && seq == 0 {
            return Some(MISSION_ITEM_INT_DATA {
                x: (home.lat_deg * 1e7).round() as i32,
                y: (home.lon_deg * 1e7).round() as i32,
                z: home.alt_amsl_m as f32,
                seq: 0,
                command: MavCmd::MAV_CMD_NAV_WAYPOINT,
                frame: MavFrame::MAV_FRAME_GLOBAL,
                autocontinue: 1,
                mission_type: t,
                ..Default::default()
            });
        }
        self.list(t)?.get(usize::from(seq)).cloned()
    }

    /// The uploaded mission items, in order (ArduPilot: item 0 is the uploader's home slot).
    pub fn mission_items(&self) -> &[MISSION_ITEM_INT_DATA] {
        &self.mission
    }

    /// Whether `msg` belongs to the mission protocol (whoever it is addressed to).
    pub fn is_protocol(msg: &MavMessage) -> bool {
        matches!(
            msg,
            MavMessage::MISSION_REQUEST_LIST(_)
                | MavMessage::MISSION_REQUEST_INT(_)
                | MavMessage::MISSION_REQUEST(_)
                | MavMessage::MISSION_COUNT(_)
                | MavMessage::MISSION_ITEM_INT(_)
                | MavMessage::MISSION_ITEM(_)
                | MavMessage::MISSION_CLEAR_ALL(_)
                | MavMessage::MISSION_ACK(_)
        )
    }

    /// Handles a mission-protocol message ([`Self::is_protocol`]) from `from`; one not
    /// addressed by `is_for_me` is ignored. The answers go to `out`.
    pub fn handle(
        &mut self,
        msg: &MavMessage,
        from: Partner,
        is_for_me: impl Fn(u8, u8) -> bool,
        home: &Home,
        now_s: f64,
        out: &mut Vec<MavMessage>,
    ) {
        match msg {
            MavMessage::MISSION_REQUEST_LIST(r)
                if is_for_me(r.target_system, r.target_component) =>
            {
                match self.count(r.mission_type) {
                    Some(count) => out.push(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                        count,
                        target_system: from.0,
                        target_component: from.1,
                        mission_type: r.mission_type,
                        opaque_id: 0,
                    })),
                    None => out.push(ack(
                        from,
                        r.mission_type,
                        MavMissionResult::MAV_MISSION_UNSUPPORTED,
                    )),
                }
            }
            MavMessage::MISSION_REQUEST_INT(r)
                if is_for_me(r.target_system, r.target_component) =>
            {
                self.download(r.mission_type, r.seq, from, home, out, false);
            }
            MavMessage::MISSION_REQUEST(r) if is_for_me(r.target_system, r.target_component) => {
                self.download(r.mission_type, r.seq, from, home, out, true);
            }
            MavMessage::MISSION_COUNT(c) if is_for_me(c.target_system, c.target_component) => {
                self.start_upload(c.mission_type, c.count, from, now_s, out);
            }
            MavMessage::MISSION_ITEM_INT(item)
                if is_for_me(item.target_system, item.target_component) =>
            {
                self.receive(item.clone(), from, now_s, out);
            }
            MavMessage::MISSION_ITEM(item)
                if is_for_me(item.target_system, item.target_component) =>
            {
                self.receive(int_item(item), from, now_s, out);
            }
            MavMessage::MISSION_CLEAR_ALL(c) if is_for_me(c.target_system, c.target_component) => {
                let result = match self.list_mut(c.mission_type) {
                    Some(list) => {
                        list.clear();
                        MavMissionResult::MAV_MISSION_ACCEPTED
                    }
                    None if c.mission_type == MavMissionType::MAV_MISSION_TYPE_ALL => {
                        self.mission.clear();
                        self.fence.clear();
                        self.rally.clear();
                        MavMissionResult::MAV_MISSION_ACCEPTED
                    }
                    None => MavMissionResult::MAV_MISSION_UNSUPPORTED,
                };
                out.push(ack(from, c.mission_type, result));
            }
            // The GCS's ACK that ends a download, or a message for someone else: no answer.
            _ => {}
        }
    }

    fn download(
        &self,
        t: MavMissionType,
        seq: u16,
        to: Partner,
        home: &Home,
        out: &mut Vec<MavMessage>,
        float: bool,
    ) {
        match self.item(t, seq, home) {
            Some(mut item) => {
                item.target_system = to.0;
                item.target_component = to.1;
                out.push(if float {
                    MavMessage::MISSION_ITEM(float_item(&item))
                } else {
                    MavMessage::MISSION_ITEM_INT(item)
                });
            }
            None => out.push(ack(to, t, MavMissionResult::MAV_MISSION_INVALID_SEQUENCE)),
        }
    }

    fn start_upload(
        &mut self,
        t: MavMissionType,
        count: u16,
        from: Partner,
        now_s: f64,
        out: &mut Vec<MavMessage>,
    ) {
        let Some(list) = self.list_mut(t) else {
            out.push(ack(from, t, MavMissionResult::MAV_MISSION_UNSUPPORTED));
            return;
        };
        if count > CAPACITY {
            out.push(ack(from, t, MavMissionResult::MAV_MISSION_NO_SPACE));
            return;
        }
        if count == 0 {
            list.clear();
            self.upload = None;
            out.push(ack(from, t, MavMissionResult::MAV_MISSION_ACCEPTED));
            return;
        }
        self.upload = Some(Upload {
            mission_type: t,
            count,
            items: Vec::with_capacity(usize::from(count)),
            partner: from,
            asked_at_s: now_s,
            asks: 1,
        });
        out.push(request(from, t, 0));
    }

    fn receive(
        &mut self,
        item: MISSION_ITEM_INT_DATA,
        from: Partner,
        now_s: f64,
        out: &mut Vec<MavMessage>,
    ) {
        let Some(up) = self.upload.as_mut().filter(|u| u.partner == from) else {
            // No upload from this sender: nothing was asked for.
            out.push(ack(
                from,
                item.mission_type,
                MavMissionResult::MAV_MISSION_DENIED,
            ));
            return;
        };
        let expected = u16::try_from(up.items.len()).unwrap_or(u16::MAX);
        if item.mission_type != up.mission_type || item.seq != expected {
            // Out of order or a repeat: ask for the one still missing.
            out.push(request(from, up.mission_type, expected));
            return;
        }
        up.items.push(item);
        if up.items.len() < usize::from(up.count) {
            up.asked_at_s = now_s;
            up.asks = 1;
            out.push(request(from, up.mission_type, expected + 1));
            return;
        }
        let (t, items) = (up.mission_type, std::mem::take(&mut up.items));
        self.upload = None;
        if let Some(list) = self.list_mut(t) {
            *list = items;
        }
        out.push(ack(from, t, MavMissionResult::MAV_MISSION_ACCEPTED));
    }

    /// An upload whose next item does not come is asked for again, then abandoned with
    /// MAV_MISSION_OPERATION_CANCELLED; the stored list is left as it was.
    pub fn tick(&mut self, now_s: f64, out: &mut Vec<MavMessage>) {
        let Some(up) = self.upload.as_mut() else {
            return;
        };
        if now_s - up.asked_at_s < ITEM_TIMEOUT_S {
            return;
        }
        if up.asks >= ITEM_RETRIES {
            out.push(ack(
                up.partner,
                up.mission_type,
                MavMissionResult::MAV_MISSION_OPERATION_CANCELLED,
            ));
            self.upload = None;
            return;
        }
        up.asks += 1;
        up.asked_at_s = now_s;
        let seq = u16::try_from(up.items.len()).unwrap_or(u16::MAX);
        out.push(request(up.partner, up.mission_type, seq));
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{MISSION_CLEAR_ALL_DATA, MISSION_REQUEST_LIST_DATA};

    const GCS: Partner = (255, 190);
    const HOME: Home = Home {
        lat_deg: 47.0,
        lon_deg: 8.0,
        alt_amsl_m: 488.0,
    };

    fn me(s: u8, c: u8) -> bool {
        s == 1 && (c == 1 || c == 0)
    }

    fn list_request(t: MavMissionType) -> MavMessage {
        MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: t,
        })
    }

    fn item(seq: u16) -> MavMessage {
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            x: 470_000_000 + i32::from(seq),
            y: 80_000_000,
            z: 10.0,
            seq,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            ..Default::default()
        })
    }

    fn count_msg(count: u16) -> MavMessage {
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        })
    }

    fn send(store: &mut MissionStore, msg: &MavMessage, now_s: f64) -> Vec<MavMessage> {
        let mut out = Vec::new();
        assert!(MissionStore::is_protocol(msg));
        store.handle(msg, GCS, me, &HOME, now_s, &mut out);
        out
    }

    /// What `pick` reads from each message of `out` it recognises.
    fn picked<T>(out: &[MavMessage], pick: impl Fn(&MavMessage) -> Option<T>) -> Vec<T> {
        out.iter().filter_map(pick).collect()
    }

    fn counts(out: &[MavMessage]) -> Vec<u16> {
        picked(out, |m| match m {
            MavMessage::MISSION_COUNT(c) => Some(c.count),
            _ => None,
        })
    }

    fn acks(out: &[MavMessage]) -> Vec<MavMissionResult> {
        picked(out, |m| match m {
            MavMessage::MISSION_ACK(a) => Some(a.mavtype),
            _ => None,
        })
    }

    fn requested(out: &[MavMessage]) -> Vec<u16> {
        picked(out, |m| match m {
            MavMessage::MISSION_REQUEST_INT(r) => Some(r.seq),
            _ => None,
        })
    }

    #[test]
    fn empty_lists_are_answered_px4_without_and_ardupilot_with_home() {
        let mut px4 = MissionStore::new(false);
        let mut ap = MissionStore::new(true);
        for t in [
            MavMissionType::MAV_MISSION_TYPE_MISSION,
            MavMissionType::MAV_MISSION_TYPE_FENCE,
            MavMissionType::MAV_MISSION_TYPE_RALLY,
        ] {
            assert_eq!(counts(&send(&mut px4, &list_request(t), 0.0)), vec![0]);
        }
        assert_eq!(
            counts(&send(
                &mut ap,
                &list_request(MavMissionType::MAV_MISSION_TYPE_MISSION),
                0.0
            )),
            vec![1]
        );
        let out = send(
            &mut ap,
            &MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq: 0,
                target_system: 1,
                target_component: 1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            }),
            0.0,
        );
        let [MavMessage::MISSION_ITEM_INT(home)] = out.as_slice() else {
            panic!("{out:?}")
        };
        assert_eq!(
            (home.x, home.y, home.target_system),
            (470_000_000, 80_000_000, 255)
        );
    }

    #[test]
    fn an_upload_asks_for_each_item_in_turn_then_acks_and_reads_back() {
        let mut s = MissionStore::new(false);
        assert_eq!(requested(&send(&mut s, &count_msg(3), 0.0)), vec![0]);
        assert_eq!(requested(&send(&mut s, &item(0), 0.1)), vec![1]);
        // A repeat of item 0: item 1 is asked for again.
        assert_eq!(requested(&send(&mut s, &item(0), 0.2)), vec![1]);
        assert_eq!(requested(&send(&mut s, &item(1), 0.3)), vec![2]);
        let out = send(&mut s, &item(2), 0.4);
        assert_eq!(acks(&out), vec![MavMissionResult::MAV_MISSION_ACCEPTED]);
        let list = list_request(MavMissionType::MAV_MISSION_TYPE_MISSION);
        assert_eq!(counts(&send(&mut s, &list, 0.5)), vec![3]);
        // Cleared: empty again.
        let clear = MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        });
        assert_eq!(
            acks(&send(&mut s, &clear, 0.6)),
            vec![MavMissionResult::MAV_MISSION_ACCEPTED]
        );
        assert_eq!(counts(&send(&mut s, &list, 0.7)), vec![0]);
    }

    #[test]
    fn too_large_uploads_and_unsolicited_items_are_refused_and_stalled_ones_cancelled() {
        let mut s = MissionStore::new(false);
        assert_eq!(
            acks(&send(&mut s, &count_msg(CAPACITY + 1), 0.0)),
            vec![MavMissionResult::MAV_MISSION_NO_SPACE]
        );
        assert_eq!(
            acks(&send(&mut s, &item(0), 0.0)),
            vec![MavMissionResult::MAV_MISSION_DENIED]
        );
        send(&mut s, &count_msg(2), 0.0);
        let mut out = Vec::new();
        let mut t = 0.0;
        while t < 10.0 {
            t += 0.1;
            s.tick(t, &mut out);
        }
        assert_eq!(
            requested(&out),
            vec![0, 0, 0, 0],
            "asked again, 5 times in all"
        );
        assert_eq!(
            acks(&out),
            vec![MavMissionResult::MAV_MISSION_OPERATION_CANCELLED]
        );
        let list = list_request(MavMissionType::MAV_MISSION_TYPE_MISSION);
        assert_eq!(counts(&send(&mut s, &list, 10.0)), vec![0]);
    }
}
