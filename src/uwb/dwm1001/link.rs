//! The poll driver: start-up, then `loc_get` polls, and a new start-up after silence.

use std::time::Duration;

use super::{Dwm1001Mode, Dwm1001Startup, LOC_GET_REQUEST, StartupPhase, StartupTimings};

/// Sans-IO link driver for the reader: runs [`Dwm1001Startup`], then (TLV target) schedules
/// `loc_get` polls, and restarts the start-up when valid frames stop arriving.
#[derive(Debug, Clone)]
pub struct Dwm1001Link {
    target: Dwm1001Mode,
    timings: StartupTimings,
    startup: Option<Dwm1001Startup>,
    /// Poll period, TLV target.
    poll_period: Duration,
    /// Silence after which the start-up is run again.
    silence_restart: Duration,
    next_poll: Duration,
    last_valid: Duration,
    last_phase: Option<StartupPhase>,
}

impl Dwm1001Link {
    /// Default poll period: the PANS R2 maximum update rate, 10 Hz.
    pub const DEFAULT_POLL_PERIOD: Duration = Duration::from_millis(100);
    /// Default silence before re-running the start-up.
    pub const DEFAULT_SILENCE_RESTART: Duration = Duration::from_secs(5);

    /// New link driver, starting up at `now`.
    pub fn new(target: Dwm1001Mode, now: Duration) -> Self {
        let timings = StartupTimings::default();
        Self {
            target,
            timings,
            startup: Some(Dwm1001Startup::new(target, now, timings)),
            poll_period: Self::DEFAULT_POLL_PERIOD,
            silence_restart: Self::DEFAULT_SILENCE_RESTART,
            next_poll: now,
            last_valid: now,
            last_phase: None,
        }
    }

    /// True once the module is in the wanted mode; until then received bytes belong to the
    /// start-up routine (feed them with [`Self::on_bytes`]) and should not be decoded.
    pub fn is_ready(&self) -> bool {
        self.startup.is_none()
    }

    /// Feeds received bytes during start-up.
    pub fn on_bytes(&mut self, bytes: &[u8], now: Duration) {
        if let Some(s) = &mut self.startup {
            s.on_bytes(bytes, now);
            if s.phase() == StartupPhase::Ready {
                self.startup = None;
                self.last_valid = now;
                self.next_poll = now;
            }
        }
    }

    /// Reports that a valid frame was decoded (keeps the link from restarting).
    pub fn on_valid_frame(&mut self, now: Duration) {
        self.last_valid = now;
    }

    /// Phase change since the last call, for reporting (each change reported once).
    pub fn take_phase_change(&mut self) -> Option<StartupPhase> {
        let phase = self
            .startup
            .as_ref()
            .map_or(StartupPhase::Ready, Dwm1001Startup::phase);
        if self.last_phase == Some(phase) {
            return None;
        }
        self.last_phase = Some(phase);
        Some(phase)
    }

    /// Bytes to write now, if any.
    pub fn poll_transmit(&mut self, now: Duration) -> Option<&'static [u8]> {
        match &mut self.startup {
            Some(s) => {
                let out = s.poll(now);
                match s.phase() {
                    StartupPhase::Ready => {
                        self.startup = None;
                        self.last_valid = now;
                        self.next_poll = now;
                    }
                    StartupPhase::Failed => {
                        // Start over: the module may have been power-cycled meanwhile.
                        self.startup = Some(Dwm1001Startup::new(self.target, now, self.timings));
                    }
                    _ => {}
                }
                out
            }
            None => {
                if now.saturating_sub(self.last_valid) > self.silence_restart {
                    self.startup = Some(Dwm1001Startup::new(self.target, now, self.timings));
                    return None;
                }
                if self.target == Dwm1001Mode::TlvPolling && now >= self.next_poll {
                    self.next_poll = now.saturating_add(self.poll_period);
                    return Some(&LOC_GET_REQUEST);
                }
                None
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::uwb::dwm1001::fixtures::loc_get_example;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    #[test]
    fn link_polls_at_its_period_once_ready() {
        let mut l = Dwm1001Link::new(Dwm1001Mode::TlvPolling, ms(0));
        let mut polls = 0;
        for t in (0..3000).step_by(10) {
            if let Some(w) = l.poll_transmit(ms(t)) {
                if l.is_ready() {
                    polls += 1;
                    l.on_valid_frame(ms(t));
                } else {
                    l.on_bytes(&loc_get_example(), ms(t + 1));
                }
                assert_eq!(w, LOC_GET_REQUEST);
            }
        }
        // Ready at 1.5 s, then 10 Hz for 1.5 s.
        assert!((14..=16).contains(&polls), "{polls}");
    }
}
