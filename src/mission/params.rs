//! rangedock's parameters as a ground station sees them (the MAVLink parameter protocol on
//! component 191): the mission tunables an operator touches in the field, each under a name of
//! at most 16 characters with the prefix `RD_`, each backed by one mission key.
//!
//! A value set from the ground station becomes a `key=value` override of the mission, and the
//! whole mission is validated again by the loader ([`Mission::from_toml_with_overrides`], the
//! function `rangedock run` loads the file with): a value is accepted exactly when the same
//! value written in the file would be. Accepted values are kept in an overlay (one
//! `key = value` line each), which `rangedock run` reads back as overrides at its next start.
//!
//! Every parameter travels as MAV_PARAM_TYPE_REAL32: choices are whole numbers (listed in
//! `Kind::Choice`), so no ground station has to guess how an integer is packed into the float.

use super::{EndAction, Engage, Mission, MissionError};
use crate::docking::EstimatorParams;

/// How a parameter's float maps to its mission key's value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A number, written to the key as a TOML float.
    Real,
    /// A whole number, written as a TOML integer.
    Whole,
    /// A named choice: the value is the index into the names.
    Choice(&'static [&'static str]),
}

/// One parameter: its name, the mission key behind it, its unit, and how to read its value
/// from a validated mission (`None`: it does not apply to this mission's estimator).
#[derive(Debug, Clone, Copy)]
pub struct Param {
    pub name: &'static str,
    pub key: &'static str,
    pub unit: &'static str,
    pub kind: Kind,
    read: fn(&Mission) -> Option<f64>,
}

const ENGAGE: &[&str] = &["pilot", "auto", "gcs"];
const ON_DOCKED: &[&str] = &["hold", "land"];
const ON_ABORT: &[&str] = &["hold", "land", "rtl"];
const LANDING: &[&str] = &["precision", "plain"];

fn engage_index(e: Engage) -> f64 {
    match e {
        Engage::Pilot => 0.0,
        Engage::Auto => 1.0,
        Engage::Gcs => 2.0,
    }
}

fn action_index(a: EndAction) -> f64 {
    match a {
        EndAction::Hold => 0.0,
        EndAction::Land => 1.0,
        EndAction::ReturnToLaunch => 2.0,
    }
}

fn robust(m: &Mission) -> Option<&crate::docking::RobustParams> {
    match &m.estimator {
        EstimatorParams::Robust(p) => Some(p),
        _ => None,
    }
}

fn range_std(m: &Mission) -> Option<f64> {
    match &m.estimator {
        EstimatorParams::Robust(p) => Some(p.range_std_m),
        EstimatorParams::Survey(p) => Some(p.range_std_m),
        EstimatorParams::Paper => None,
    }
}

macro_rules! param {
    ($name:literal, $key:literal, $unit:literal, $kind:expr, $read:expr) => {
        Param {
            name: $name,
            key: $key,
            unit: $unit,
            kind: $kind,
            read: $read,
        }
    };
}

/// The parameters, in the order PARAM_REQUEST_LIST sends them (their index is their place
/// among those that apply to the mission).
pub const PARAMS: &[Param] = &[
    param!(
        "RD_SPEED_MAX",
        "mission.max_speed_m_s",
        "m/s",
        Kind::Real,
        |m| Some(m.docking.gains.max_speed_m_s)
    ),
    param!("RD_GAMMA", "gains.gamma", "", Kind::Real, |m| Some(
        m.docking.gains.gamma
    )),
    param!("RD_BETA", "gains.beta", "1/s", Kind::Real, |m| Some(
        m.docking.gains.beta
    )),
    param!("RD_EXC_AMP", "gains.c", "1/s", Kind::Real, |m| Some(
        m.docking.gains.c
    )),
    param!(
        "RD_EXC_PERIOD",
        "excitation.period_steps",
        "steps",
        Kind::Whole,
        |m| Some(f64::from(m.docking.excitation.period_steps))
    ),
    param!(
        "RD_ENGAGE",
        "service.engage",
        "",
        Kind::Choice(ENGAGE),
        |m| Some(engage_index(m.service.engage))
    ),
    param!(
        "RD_ON_DOCKED",
        "service.on_docked",
        "",
        Kind::Choice(ON_DOCKED),
        |m| Some(action_index(m.service.on_docked))
    ),
    param!(
        "RD_LANDING",
        "service.landing",
        "",
        Kind::Choice(LANDING),
        |m| Some(match m.service.landing.landing {
            crate::mission::Landing::Precision => 0.0,
            crate::mission::Landing::Plain => 1.0,
        })
    ),
    param!(
        "RD_ON_ABORT",
        "service.on_abort",
        "",
        Kind::Choice(ON_ABORT),
        |m| Some(action_index(m.service.on_abort))
    ),
    param!(
        "RD_FENCE_M",
        "service.max_distance_m",
        "m",
        Kind::Real,
        |m| Some(m.service.max_distance_m)
    ),
    param!(
        "RD_DOCKED_M",
        "service.docked_threshold_m",
        "m",
        Kind::Real,
        |m| Some(m.service.docked_threshold_m)
    ),
    param!(
        "RD_MISSION_TMO",
        "service.mission_timeout_s",
        "s",
        Kind::Real,
        |m| Some(m.service.mission_timeout_s)
    ),
    param!(
        "RD_ENGAGE_TMO",
        "service.engage_timeout_s",
        "s",
        Kind::Real,
        |m| Some(m.service.engage_timeout_s)
    ),
    param!(
        "RD_UWB_TMO",
        "service.uwb_timeout_s",
        "s",
        Kind::Real,
        |m| Some(m.service.uwb_timeout_s)
    ),
    param!(
        "RD_POS_TMO",
        "service.position_timeout_s",
        "s",
        Kind::Real,
        |m| Some(m.service.position_timeout_s)
    ),
    param!(
        "RD_LINK_TMO",
        "service.link_timeout_s",
        "s",
        Kind::Real,
        |m| Some(m.service.link_timeout_s)
    ),
    param!(
        "RD_HOLD_LIMIT",
        "service.hold_limit_s",
        "s",
        Kind::Real,
        |m| Some(m.service.hold_limit_s)
    ),
    param!("RD_TLM_HZ", "service.telemetry_hz", "Hz", Kind::Real, |m| {
        Some(m.service.telemetry_hz)
    }),
    param!(
        "RD_RANGE_STD",
        "estimator.range_std_m",
        "m",
        Kind::Real,
        range_std
    ),
    param!(
        "RD_POS_STD",
        "estimator.position_std_m",
        "m",
        Kind::Real,
        |m| robust(m).map(|p| p.position_std_m)
    ),
    param!(
        "RD_GATE_SIGMA",
        "estimator.gate_sigma",
        "sigma",
        Kind::Real,
        |m| robust(m).map(|p| p.gate_sigma)
    ),
    param!(
        "RD_BIAS_STD",
        "estimator.range_bias_std_m",
        "m",
        Kind::Real,
        |m| robust(m).map(|p| p.range_bias_std_m)
    ),
    param!("RD_RANGE_BIAS", "uwb.range_bias_m", "m", Kind::Real, |m| {
        Some(m.range_bias_m)
    }),
];

impl Param {
    /// Its value in `mission`, as the ground station sees it.
    pub fn value(&self, mission: &Mission) -> Option<f32> {
        (self.read)(mission).map(|v| v as f32)
    }

    /// The override that sets its key to `value` (`None`: not a whole number, or no such
    /// choice; the caller says so).
    pub fn override_for(&self, value: f32) -> Option<String> {
        if !value.is_finite() {
            return Some(format!("{}=nan", self.key));
        }
        let literal = match self.kind {
            // f32's shortest decimal: 0.3 is set as 0.3, not 0.30000001192092896.
            Kind::Real => {
                let text = value.to_string();
                if text.contains('.') {
                    text
                } else {
                    format!("{text}.0")
                }
            }
            Kind::Whole if value.fract() == 0.0 => format!("{value:.0}"),
            Kind::Whole => return None,
            Kind::Choice(names) => {
                let index = (value.fract() == 0.0 && value >= 0.0).then_some(value as usize)?;
                format!("\"{}\"", names.get(index)?)
            }
        };
        Some(format!("{}={literal}", self.key))
    }

    /// The choices, for the README and refusals ("0 = pilot, 1 = auto, 2 = gcs").
    pub fn choices(&self) -> Option<String> {
        match self.kind {
            Kind::Choice(names) => Some(
                names
                    .iter()
                    .enumerate()
                    .map(|(i, n)| format!("{i} = {n}"))
                    .collect::<Vec<_>>()
                    .join(", "),
            ),
            _ => None,
        }
    }
}

/// The parameters that apply to `mission`, in list order.
pub fn applicable(mission: &Mission) -> Vec<&'static Param> {
    PARAMS
        .iter()
        .filter(|p| p.value(mission).is_some())
        .collect()
}

/// The parameter called `name` (exactly; names are upper case).
pub fn named(name: &str) -> Option<&'static Param> {
    PARAMS.iter().find(|p| p.name == name)
}

/// What the ground station's values are validated against: the mission's text, the overrides
/// it was started with (the command line's, then the overlay's), and the overlay as read.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ParamSource {
    pub mission_toml: String,
    pub overrides: Vec<String>,
    /// The overlay's lines (`key=value`), as read at start; the set ones replace theirs.
    pub overlay: Vec<String>,
}

/// The key of an override line (`service.max_distance_m=40.0` → `service.max_distance_m`).
fn key_of(line: &str) -> &str {
    line.split_once('=').map_or(line, |(k, _)| k).trim()
}

/// `lines` with the line for `line`'s key replaced (or added at the end).
pub fn replacing(lines: &[String], line: &str) -> Vec<String> {
    let key = key_of(line);
    let mut out: Vec<String> = lines.iter().filter(|l| key_of(l) != key).cloned().collect();
    out.push(line.to_owned());
    out
}

impl ParamSource {
    /// The mission with `line` applied on top of everything so far, validated by the loader;
    /// the error names the key and the rule, as a load error would.
    pub fn validate(&self, changes: &[String], line: &str) -> Result<Mission, MissionError> {
        let mut overrides = self.overrides.clone();
        for change in replacing(changes, line) {
            overrides.push(change);
        }
        Mission::from_toml_with_overrides(&self.mission_toml, &overrides)
    }

    /// The overlay file's text after `changes`: one `key = value` line each, TOML with dotted
    /// keys (readable, and what [`overlay_overrides`] reads back).
    pub fn overlay_text(&self, changes: &[String]) -> String {
        let mut lines = self.overlay.clone();
        for change in changes {
            lines = replacing(&lines, change);
        }
        let mut text = String::from(
            "# Parameters set from the ground station; rangedock writes this file, the mission\n\
             # file is never rewritten. Delete a line to go back to the mission's value.\n",
        );
        for line in lines {
            if let Some((key, value)) = line.split_once('=') {
                text.push_str(&format!("{} = {}\n", key.trim(), value.trim()));
            }
        }
        text
    }
}

/// The overrides an overlay file holds (comments and blank lines skipped); an error names
/// the line that is not `key = value`.
pub fn overlay_overrides(text: &str) -> Result<Vec<String>, String> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        match line.split_once('=') {
            Some((key, value)) if !key.trim().is_empty() => {
                out.push(format!("{}={}", key.trim(), value.trim()));
            }
            _ => return Err(format!("line {}: expected KEY = VALUE", n + 1)),
        }
    }
    Ok(out)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    const MISSION: &str = "[mission]\ndimension = 2\noffset_m = [6.0, -3.0]\nperiod_s = 0.1\n\
        max_speed_m_s = 0.75\n[gains]\ngamma = 10.0\nbeta = 2.0\nc = 1.0\n[excitation]\n\
        period_steps = 36\n[service]\n";

    #[test]
    fn names_fit_the_sixteen_bytes_and_are_unique() {
        for p in PARAMS {
            assert!(
                p.name.len() <= 16 && p.name.starts_with("RD_"),
                "{}",
                p.name
            );
            assert_eq!(PARAMS.iter().filter(|q| q.name == p.name).count(), 1);
        }
    }

    #[test]
    fn values_become_overrides_the_loader_reads() {
        let speed = named("RD_SPEED_MAX").unwrap();
        assert_eq!(
            speed.override_for(0.3).unwrap(),
            "mission.max_speed_m_s=0.3"
        );
        assert_eq!(
            speed.override_for(1.0).unwrap(),
            "mission.max_speed_m_s=1.0"
        );
        let period = named("RD_EXC_PERIOD").unwrap();
        assert_eq!(
            period.override_for(40.0).unwrap(),
            "excitation.period_steps=40"
        );
        assert_eq!(period.override_for(40.5), None);
        let engage = named("RD_ENGAGE").unwrap();
        assert_eq!(engage.override_for(2.0).unwrap(), "service.engage=\"gcs\"");
        assert_eq!(engage.override_for(3.0), None);
        assert_eq!(engage.override_for(-1.0), None);
        let source = ParamSource {
            mission_toml: MISSION.to_owned(),
            ..ParamSource::default()
        };
        let m = source.validate(&[], "service.engage=\"gcs\"").unwrap();
        assert_eq!(m.service.engage, Engage::Gcs);
        assert_eq!(engage.value(&m), Some(2.0));
        let e = source
            .validate(&[], "service.telemetry_hz=-1.0")
            .unwrap_err();
        assert!(e.to_string().contains("service.telemetry_hz"), "{e}");
        // A later set of the same key replaces the earlier one.
        let changes = replacing(&["mission.max_speed_m_s=0.3".to_owned()], "gains.c=0.5");
        let m = source
            .validate(&changes, "mission.max_speed_m_s=0.5")
            .unwrap();
        assert_eq!(m.docking.gains.max_speed_m_s, 0.5);
        assert_eq!(m.docking.gains.c, 0.5);
    }

    #[test]
    fn the_overlay_round_trips_and_a_bad_line_is_named() {
        let source = ParamSource {
            overlay: vec![
                "gains.c=0.8".to_owned(),
                "service.max_distance_m=40.0".to_owned(),
            ],
            ..ParamSource::default()
        };
        let text = source.overlay_text(&["gains.c=0.5".to_owned()]);
        assert_eq!(
            overlay_overrides(&text).unwrap(),
            vec!["service.max_distance_m=40.0", "gains.c=0.5"]
        );
        assert!(text.contains("gains.c = 0.5\n"));
        let e = overlay_overrides("# ok\n\nnot a line\n").unwrap_err();
        assert!(e.contains("line 3"), "{e}");
    }
}
