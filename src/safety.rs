//! The pure safety gate of the control loop: from the ages of the inputs, the vehicle's mode and
//! the mission limits, decide whether this period may fly the docking law. No clock inside: the
//! caller passes ages in seconds.

/// Why the law is not flying this period; recorded by its [`Failsafe::name`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Failsafe {
    /// No HEARTBEAT within the link timeout.
    LinkLost,
    /// The pilot (or the autopilot) left OFFBOARD/GUIDED or disarmed.
    PilotOverride,
    /// Farther than `max_distance_m` from the engage point.
    Geofence,
    /// Not docked within `mission_timeout_s`.
    MissionTimeout,
    /// A NaN or infinity in the inputs.
    NonFinite,
    /// No local position within `position_timeout_s`.
    PositionStale,
    /// No range within `uwb_timeout_s`.
    RangeStale,
    /// Fresh range samples that all carry the same value while the vehicle moves: a tag
    /// repeating its last measurement.
    RangeStuck,
}

impl Failsafe {
    pub const ALL: [Failsafe; 8] = [
        Failsafe::LinkLost,
        Failsafe::PilotOverride,
        Failsafe::Geofence,
        Failsafe::MissionTimeout,
        Failsafe::NonFinite,
        Failsafe::PositionStale,
        Failsafe::RangeStale,
        Failsafe::RangeStuck,
    ];

    /// The failsafe named `name` (as [`Self::name`] gives it).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }

    pub fn name(self) -> &'static str {
        match self {
            Failsafe::LinkLost => "link_lost",
            Failsafe::PilotOverride => "pilot_override",
            Failsafe::Geofence => "geofence",
            Failsafe::MissionTimeout => "mission_timeout",
            Failsafe::NonFinite => "non_finite",
            Failsafe::PositionStale => "position_stale",
            Failsafe::RangeStale => "range_stale",
            Failsafe::RangeStuck => "range_stuck",
        }
    }
}

/// The gate's decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Step the law and send its setpoint.
    Fly,
    /// Send zero velocity; do not step the law; resume when the cause clears.
    Stop(Failsafe),
    /// Stop commanding at all: the pilot has the vehicle. Resume only on re-engage.
    Release(Failsafe),
    /// End the mission with `on_abort`.
    Abort(Failsafe),
}

/// What the gate looks at (ages in seconds; `None` = never received).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GateInputs {
    pub heartbeat_age_s: Option<f64>,
    pub position_age_s: Option<f64>,
    pub range_age_s: Option<f64>,
    /// Mode is OFFBOARD/GUIDED and the vehicle is armed.
    pub is_engaged: bool,
    pub distance_from_engage_m: f64,
    pub seconds_since_engage: f64,
    pub inputs_are_finite: bool,
    /// The range is stuck (see [`Failsafe::RangeStuck`]).
    pub range_is_stuck: bool,
}

/// The limits, from `[service]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GateLimits {
    pub link_timeout_s: f64,
    pub position_timeout_s: f64,
    pub uwb_timeout_s: f64,
    pub max_distance_m: f64,
    pub mission_timeout_s: f64,
}

fn is_stale(age: Option<f64>, limit: f64) -> bool {
    age.is_none_or(|a| a.is_nan() || a > limit)
}

/// Decides one period. Order matters: what the pilot does beats everything, then the limits
/// that end the mission, then the conditions that only pause it.
pub fn assess(inputs: &GateInputs, limits: &GateLimits) -> Verdict {
    if is_stale(inputs.heartbeat_age_s, limits.link_timeout_s) {
        return Verdict::Stop(Failsafe::LinkLost);
    }
    if !inputs.is_engaged {
        return Verdict::Release(Failsafe::PilotOverride);
    }
    if !inputs.distance_from_engage_m.is_finite() || !inputs.inputs_are_finite {
        return Verdict::Stop(Failsafe::NonFinite);
    }
    if inputs.distance_from_engage_m > limits.max_distance_m {
        return Verdict::Abort(Failsafe::Geofence);
    }
    if inputs.seconds_since_engage > limits.mission_timeout_s {
        return Verdict::Abort(Failsafe::MissionTimeout);
    }
    if is_stale(inputs.position_age_s, limits.position_timeout_s) {
        return Verdict::Stop(Failsafe::PositionStale);
    }
    if is_stale(inputs.range_age_s, limits.uwb_timeout_s) {
        return Verdict::Stop(Failsafe::RangeStale);
    }
    if inputs.range_is_stuck {
        return Verdict::Stop(Failsafe::RangeStuck);
    }
    Verdict::Fly
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: GateLimits = GateLimits {
        link_timeout_s: 3.0,
        position_timeout_s: 0.5,
        uwb_timeout_s: 0.5,
        max_distance_m: 50.0,
        mission_timeout_s: 600.0,
    };

    fn healthy() -> GateInputs {
        GateInputs {
            heartbeat_age_s: Some(0.2),
            position_age_s: Some(0.03),
            range_age_s: Some(0.05),
            is_engaged: true,
            distance_from_engage_m: 3.0,
            seconds_since_engage: 20.0,
            inputs_are_finite: true,
            range_is_stuck: false,
        }
    }

    /// The verdict on healthy inputs with `change` made to them.
    fn verdict_with(change: impl FnOnce(&mut GateInputs)) -> Verdict {
        let mut inputs = healthy();
        change(&mut inputs);
        assess(&inputs, &LIMITS)
    }

    #[test]
    fn holds_when_the_range_is_stuck() {
        let verdict = verdict_with(|i| i.range_is_stuck = true);
        assert_eq!(verdict, Verdict::Stop(Failsafe::RangeStuck));
    }

    #[test]
    fn flies_when_everything_is_fresh() {
        assert_eq!(verdict_with(|_| ()), Verdict::Fly);
    }

    #[test]
    fn holds_when_range_is_stale_or_missing() {
        let stale = Verdict::Stop(Failsafe::RangeStale);
        assert_eq!(verdict_with(|i| i.range_age_s = Some(0.6)), stale);
        assert_eq!(verdict_with(|i| i.range_age_s = None), stale);
    }

    #[test]
    fn holds_when_position_is_stale() {
        let verdict = verdict_with(|i| i.position_age_s = Some(2.0));
        assert_eq!(verdict, Verdict::Stop(Failsafe::PositionStale));
    }

    #[test]
    fn releases_when_the_pilot_takes_over_even_if_inputs_are_stale() {
        let verdict = verdict_with(|i| {
            i.is_engaged = false;
            i.range_age_s = None;
        });
        assert_eq!(verdict, Verdict::Release(Failsafe::PilotOverride));
    }

    #[test]
    fn stops_when_the_link_is_lost() {
        let verdict = verdict_with(|i| i.heartbeat_age_s = Some(3.5));
        assert_eq!(verdict, Verdict::Stop(Failsafe::LinkLost));
    }

    #[test]
    fn aborts_outside_the_geofence_and_after_the_timeout() {
        let outside = verdict_with(|i| i.distance_from_engage_m = 51.0);
        assert_eq!(outside, Verdict::Abort(Failsafe::Geofence));
        let late = verdict_with(|i| i.seconds_since_engage = 601.0);
        assert_eq!(late, Verdict::Abort(Failsafe::MissionTimeout));
    }

    #[test]
    fn holds_on_non_finite_inputs() {
        let non_finite = Verdict::Stop(Failsafe::NonFinite);
        assert_eq!(verdict_with(|i| i.inputs_are_finite = false), non_finite);
        assert_eq!(
            verdict_with(|i| i.distance_from_engage_m = f64::NAN),
            non_finite
        );
        let nan_age = verdict_with(|i| i.range_age_s = Some(f64::NAN));
        assert_eq!(nan_age, Verdict::Stop(Failsafe::RangeStale));
    }
}
