//! The MAVLink parameter protocol (PARAM_REQUEST_LIST, PARAM_REQUEST_READ, PARAM_SET →
//! PARAM_VALUE with index and count), shared by both personalities.
//!
//! Each personality declares its parameters with the names and types its firmware uses, and
//! reads the behaviour it models from this table, so a client's PARAM_SET changes what the
//! vehicle does. The two stacks put integer values into the float `param_value` field
//! differently, and clients choose the decoding by the autopilot they see:
//! - PX4 copies the integer's bytes into the field (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE);
//! - ArduPilot converts the integer to a float (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST).
//!
//! Both answer every request by sending PARAM_VALUE; a request for an unknown name or index is
//! not answered (clients time out), and a PARAM_SET of an unknown name changes nothing.

use mavlink::dialects::common::{
    MavMessage, MavParamType, MavProtocolCapability, PARAM_VALUE_DATA,
};

/// How integer values travel in the float field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// The integer's bytes, little-endian, in the field (PX4).
    Bytewise,
    /// The integer converted to a float (ArduPilot).
    CCast,
}

impl Encoding {
    /// The AUTOPILOT_VERSION capability bit that announces this encoding.
    pub fn capability(self) -> MavProtocolCapability {
        match self {
            Encoding::Bytewise => {
                MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            }
            Encoding::CCast => MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
        }
    }
}

/// The storage type of one parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Int8,
    Int16,
    Int32,
    Real32,
}

impl Kind {
    fn mav_type(self) -> MavParamType {
        match self {
            Kind::Int8 => MavParamType::MAV_PARAM_TYPE_INT8,
            Kind::Int16 => MavParamType::MAV_PARAM_TYPE_INT16,
            Kind::Int32 => MavParamType::MAV_PARAM_TYPE_INT32,
            Kind::Real32 => MavParamType::MAV_PARAM_TYPE_REAL32,
        }
    }

    /// `value` as this type stores it: integers rounded toward zero and saturated to their
    /// range, reals as f32.
    fn store(self, value: f64) -> f64 {
        match self {
            Kind::Int8 => f64::from(value as i8),
            Kind::Int16 => f64::from(value as i16),
            Kind::Int32 => f64::from(value as i32),
            Kind::Real32 => f64::from(value as f32),
        }
    }
}

/// One declared parameter: name, type and boot value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spec {
    pub name: &'static str,
    pub kind: Kind,
    pub default: f64,
}

/// Shorthand for a [`Spec`].
pub const fn spec(name: &'static str, kind: Kind, default: f64) -> Spec {
    Spec {
        name,
        kind,
        default,
    }
}

#[derive(Debug, Clone)]
struct Entry {
    name: String,
    kind: Kind,
    value: f64,
}

/// What a PARAM_SET changed, for the personality to act on at once.
#[derive(Debug, Clone, PartialEq)]
pub struct Changed {
    pub name: String,
    pub value: f64,
}

/// The parameters of one autopilot, in their listing order.
#[derive(Debug, Clone)]
pub struct ParamTable {
    encoding: Encoding,
    entries: Vec<Entry>,
    /// Other names accepted for a parameter by PARAM_REQUEST_READ and PARAM_SET (name, alias),
    /// e.g. the names a newer firmware release gives the same parameter.
    aliases: Vec<(String, String)>,
}

impl ParamTable {
    pub fn new(encoding: Encoding, specs: impl IntoIterator<Item = Spec>) -> Self {
        Self {
            encoding,
            entries: specs
                .into_iter()
                .map(|s| Entry {
                    name: s.name.to_owned(),
                    kind: s.kind,
                    value: s.kind.store(s.default),
                })
                .collect(),
            aliases: Vec::new(),
        }
    }

    /// Adds a parameter with a computed name (e.g. one per port).
    pub fn push(&mut self, name: String, kind: Kind, default: f64) {
        self.entries.push(Entry {
            name,
            kind,
            value: kind.store(default),
        });
    }

    /// Accepts `alias` as another name of parameter `name`.
    pub fn alias(&mut self, name: String, alias: String) {
        self.aliases.push((name, alias));
    }

    pub fn encoding(&self) -> Encoding {
        self.encoding
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    fn index_of(&self, name: &str) -> Option<usize> {
        let canonical = self
            .aliases
            .iter()
            .find(|(_, alias)| alias == name)
            .map_or(name, |(n, _)| n.as_str());
        self.entries.iter().position(|e| e.name == canonical)
    }

    /// Current value of `name`, if declared.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.index_of(name).map(|i| self.entries[i].value)
    }

    /// Sets `name` (stored as its type stores it); `None` when it is not declared or `value`
    /// is not a number.
    pub fn set(&mut self, name: &str, value: f64) -> Option<Changed> {
        let i = self.index_of(name)?;
        if !value.is_finite() {
            return None;
        }
        let entry = &mut self.entries[i];
        entry.value = entry.kind.store(value);
        Some(Changed {
            name: entry.name.clone(),
            value: entry.value,
        })
    }

    /// The float field carrying `value` of type `kind` in this encoding.
    pub fn encode(&self, kind: Kind, value: f64) -> f32 {
        match (self.encoding, kind) {
            (_, Kind::Real32) | (Encoding::CCast, _) => value as f32,
            (Encoding::Bytewise, Kind::Int8) => f32::from_bits(u32::from((value as i8) as u8)),
            (Encoding::Bytewise, Kind::Int16) => f32::from_bits(u32::from((value as i16) as u16)),
            (Encoding::Bytewise, Kind::Int32) => f32::from_bits((value as i32) as u32),
        }
    }

    /// The value a float field of type `kind` carries in this encoding.
    pub fn decode(&self, kind: Kind, field: f32) -> f64 {
        match (self.encoding, kind) {
            (_, Kind::Real32) | (Encoding::CCast, _) => f64::from(field),
            (Encoding::Bytewise, Kind::Int8) => f64::from(field.to_bits() as u8 as i8),
            (Encoding::Bytewise, Kind::Int16) => f64::from(field.to_bits() as u16 as i16),
            (Encoding::Bytewise, Kind::Int32) => f64::from(field.to_bits() as i32),
        }
    }

    /// PARAM_VALUE for entry `index`, under `name` (the name the client asked for).
    fn value_message(&self, index: usize, name: &str) -> MavMessage {
        let e = &self.entries[index];
        MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: self.encode(e.kind, e.value),
            param_count: u16::try_from(self.entries.len()).unwrap_or(u16::MAX),
            param_index: u16::try_from(index).unwrap_or(u16::MAX),
            param_id: name.into(),
            param_type: e.kind.mav_type(),
        })
    }

    /// Handles a parameter-protocol message addressed by `is_for_me(target_system,
    /// target_component)`: its answers go to `out`, and a successful PARAM_SET is returned.
    /// `None` also for messages of other protocols.
    pub fn handle(
        &mut self,
        msg: &MavMessage,
        is_for_me: impl Fn(u8, u8) -> bool,
        out: &mut Vec<MavMessage>,
    ) -> Option<Changed> {
        match msg {
            MavMessage::PARAM_REQUEST_LIST(r) if is_for_me(r.target_system, r.target_component) => {
                for (i, e) in self.entries.iter().enumerate() {
                    out.push(self.value_message(i, &e.name));
                }
                None
            }
            MavMessage::PARAM_REQUEST_READ(r) if is_for_me(r.target_system, r.target_component) => {
                let asked = r.param_id.to_str().unwrap_or("");
                // param_index −1: by name; otherwise the index wins (the protocol's rule).
                let found = match usize::try_from(r.param_index) {
                    Ok(i) if i < self.entries.len() => Some((i, self.entries[i].name.as_str())),
                    Ok(_) => None,
                    Err(_) => self.index_of(asked).map(|i| (i, asked)),
                };
                if let Some((i, name)) = found {
                    out.push(self.value_message(i, name));
                }
                None
            }
            MavMessage::PARAM_SET(s) if is_for_me(s.target_system, s.target_component) => {
                let asked = s.param_id.to_str().unwrap_or("").to_owned();
                let i = self.index_of(&asked)?;
                let kind = self.entries[i].kind;
                let changed = self.set(&asked, self.decode(kind, s.param_value));
                // Answered with the current value whether or not it changed.
                out.push(self.value_message(i, &asked));
                changed
            }
            _ => None,
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::autopilot::common::test_support::param_set as set;
    use mavlink::dialects::common::{PARAM_REQUEST_LIST_DATA, PARAM_REQUEST_READ_DATA};

    fn table(encoding: Encoding) -> ParamTable {
        let mut t = ParamTable::new(
            encoding,
            [
                spec("MIS_TAKEOFF_ALT", Kind::Real32, 2.5),
                spec("NAV_DLL_ACT", Kind::Int32, 0.0),
                spec("FS_GCS_ENABLE", Kind::Int8, 0.0),
            ],
        );
        t.push("SR0_POSITION".into(), Kind::Int16, 0.0);
        t.alias("SR0_POSITION".into(), "MAV1_POSITION".into());
        t
    }

    fn values(out: &[MavMessage]) -> Vec<(String, f32, u16, u16)> {
        out.iter()
            .filter_map(|m| match m {
                MavMessage::PARAM_VALUE(v) => Some((
                    v.param_id.to_str().unwrap().to_owned(),
                    v.param_value,
                    v.param_index,
                    v.param_count,
                )),
                _ => None,
            })
            .collect()
    }

    fn me(s: u8, c: u8) -> bool {
        s == 1 && (c == 1 || c == 0)
    }

    #[test]
    fn a_list_request_sends_every_parameter_with_index_and_count() {
        let mut t = table(Encoding::CCast);
        let mut out = Vec::new();
        let list = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
        });
        assert_eq!(t.handle(&list, me, &mut out), None);
        let got = values(&out);
        assert_eq!(got.len(), 4);
        assert_eq!(got[0], ("MIS_TAKEOFF_ALT".into(), 2.5, 0, 4));
        assert_eq!(got[3].0, "SR0_POSITION");
        assert!(
            got.iter()
                .enumerate()
                .all(|(i, v)| v.2 as usize == i && v.3 == 4)
        );
        // For another system: silence.
        out.clear();
        let other = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: 2,
            target_component: 1,
        });
        t.handle(&other, me, &mut out);
        assert!(out.is_empty());
    }

    #[test]
    fn px4_integers_travel_bytewise_and_ardupilot_integers_as_floats() {
        let px4 = table(Encoding::Bytewise);
        assert_eq!(px4.encode(Kind::Int32, 3.0).to_bits(), 3);
        assert_eq!(px4.decode(Kind::Int32, f32::from_bits(3)), 3.0);
        assert_eq!(px4.decode(Kind::Int32, f32::from_bits(u32::MAX)), -1.0);
        assert_eq!(px4.encode(Kind::Real32, 2.5), 2.5);
        let ap = table(Encoding::CCast);
        assert_eq!(ap.encode(Kind::Int16, 10.0), 10.0);
        assert_eq!(ap.decode(Kind::Int8, 1.0), 1.0);
    }

    #[test]
    fn a_set_changes_the_value_and_is_echoed_and_unknown_names_change_nothing() {
        let mut t = table(Encoding::Bytewise);
        let mut out = Vec::new();
        let changed = t.handle(
            &set(
                "NAV_DLL_ACT",
                f32::from_bits(2),
                MavParamType::MAV_PARAM_TYPE_INT32,
            ),
            me,
            &mut out,
        );
        assert_eq!(
            changed,
            Some(Changed {
                name: "NAV_DLL_ACT".into(),
                value: 2.0
            })
        );
        assert_eq!(t.get("NAV_DLL_ACT"), Some(2.0));
        assert_eq!(values(&out)[0].1.to_bits(), 2);
        out.clear();
        let unknown = set("NO_SUCH_PARAM", 1.0, MavParamType::MAV_PARAM_TYPE_REAL32);
        assert_eq!(t.handle(&unknown, me, &mut out), None);
        assert!(out.is_empty());
        // Not a number: answered with the value it keeps.
        let nan = set(
            "MIS_TAKEOFF_ALT",
            f32::NAN,
            MavParamType::MAV_PARAM_TYPE_REAL32,
        );
        assert_eq!(t.handle(&nan, me, &mut out), None);
        assert_eq!(values(&out)[0].1, 2.5);
    }

    #[test]
    fn integers_are_stored_in_their_range_and_aliases_reach_the_same_parameter() {
        let mut t = table(Encoding::CCast);
        t.set("FS_GCS_ENABLE", 300.0);
        assert_eq!(t.get("FS_GCS_ENABLE"), Some(127.0));
        t.set("MAV1_POSITION", 10.7);
        assert_eq!(t.get("SR0_POSITION"), Some(10.0));
        let mut out = Vec::new();
        let read = |name: &str, index: i16| {
            MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                param_index: index,
                target_system: 1,
                target_component: 1,
                param_id: name.into(),
            })
        };
        t.handle(&read("MAV1_POSITION", -1), me, &mut out);
        t.handle(&read("", 1), me, &mut out);
        t.handle(&read("", 9), me, &mut out);
        t.handle(&read("NOPE", -1), me, &mut out);
        let got = values(&out);
        assert_eq!(got.len(), 2, "{got:?}");
        assert_eq!(got[0], ("MAV1_POSITION".into(), 10.0, 3, 4));
        assert_eq!(got[1].0, "NAV_DLL_ACT");
    }
}
