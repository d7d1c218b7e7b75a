//! The value types of the settings that parse from text: time windows, N,E,D triples and
//! pairs of UWB nodes.

use rangedock::geometry::Ned;
use serde::Deserialize;

/// `TryFrom<String>` through the command line's parser, for the config file's text values.
macro_rules! parsed_from_text {
    ($type:ty, $parse:ident) => {
        impl TryFrom<String> for $type {
            type Error = String;
            fn try_from(s: String) -> Result<Self, String> {
                $parse(&s)
            }
        }
    };
}

/// A time window in simulation seconds, `START:END`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(try_from = "String")]
pub struct Window {
    pub start_s: f64,
    pub end_s: f64,
}

impl Window {
    pub fn contains(&self, t_s: f64) -> bool {
        t_s >= self.start_s && t_s < self.end_s
    }
}

parsed_from_text!(Window, parse_window);

pub(super) fn parse_window(s: &str) -> Result<Window, String> {
    let (a, b) = s
        .split_once(':')
        .ok_or_else(|| format!("expected START:END in seconds, got {s:?}"))?;
    let start_s: f64 = a.trim().parse().map_err(|e| format!("{a:?}: {e}"))?;
    let end_s: f64 = if b.trim().is_empty() {
        f64::INFINITY
    } else {
        b.trim().parse().map_err(|e| format!("{b:?}: {e}"))?
    };
    if !(start_s >= 0.0 && end_s > start_s) {
        return Err(format!("window {s:?} must satisfy 0 <= START < END"));
    }
    Ok(Window { start_s, end_s })
}

/// Three comma-separated numbers.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(try_from = "Triple")]
pub struct Vec3(pub [f64; 3]);

#[derive(Deserialize)]
#[serde(untagged)]
enum Triple {
    Text(String),
    List([f64; 3]),
}

impl TryFrom<Triple> for Vec3 {
    type Error = String;
    fn try_from(t: Triple) -> Result<Self, String> {
        match t {
            Triple::Text(s) => parse_vec3(&s),
            Triple::List(v) => Ok(Vec3(v)),
        }
    }
}

pub(super) fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [a, b, c] = parts.as_slice() else {
        return Err(format!("expected three comma-separated numbers, got {s:?}"));
    };
    let num = |x: &str| x.parse::<f64>().map_err(|e| format!("{x:?}: {e}"));
    let v = [num(a)?, num(b)?, num(c)?];
    if v.iter().any(|x| !x.is_finite()) {
        return Err(format!("{s:?} is not finite"));
    }
    Ok(Vec3(v))
}

impl Vec3 {
    pub fn ned(self) -> Ned {
        Ned::new(self.0[0], self.0[1], self.0[2])
    }
}

/// Two node numbers on the UWB network, `A-B` (0 = the anchor, k = vehicle k's tag).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(try_from = "String")]
pub struct Pair(pub usize, pub usize);

parsed_from_text!(Pair, parse_pair);

pub(super) fn parse_pair(s: &str) -> Result<Pair, String> {
    let (a, b) = s
        .split_once('-')
        .ok_or_else(|| format!("expected A-B (0 = anchor, k = vehicle k), got {s:?}"))?;
    let num = |x: &str| x.trim().parse::<usize>().map_err(|e| format!("{x:?}: {e}"));
    let (a, b) = (num(a)?, num(b)?);
    if a == b {
        return Err(format!("{s:?} pairs a node with itself"));
    }
    Ok(Pair(a, b))
}

/// `--param NAME=VALUE` entries: a name of 1–16 characters and a finite number.
pub fn parse_param_presets(entries: &[String]) -> Result<Vec<(String, f64)>, super::SettingsError> {
    entries
        .iter()
        .map(|entry| {
            let invalid = |reason| super::SettingsError::Invalid {
                key: "param",
                value: entry.clone(),
                reason,
            };
            let (name, value) = entry.split_once('=').ok_or(invalid("must be NAME=VALUE"))?;
            let name = name.trim();
            if name.is_empty() || name.len() > 16 {
                return Err(invalid("the name must have 1 to 16 characters"));
            }
            let value: f64 = value
                .trim()
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or(invalid("the value must be a finite number"))?;
            Ok((name.to_owned(), value))
        })
        .collect()
}
