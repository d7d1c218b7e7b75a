//! The telemetry the controller asks for: what it reads at the rate it needs, and what it never
//! reads switched off, once per vehicle, on the link it flies on.
//!
//! PX4's onboard link streams about 190 messages a second (ATTITUDE at 100 Hz,
//! GLOBAL_POSITION_INT at 50 Hz, SYS_STATUS at 5 Hz, …); every one wakes the service. The
//! controller reads LOCAL_POSITION_NED, ATTITUDE for a heading it holds, EXTENDED_SYS_STATE,
//! HOME_POSITION, HEARTBEAT and COMMAND_ACK. Both stacks take SET_MESSAGE_INTERVAL per link
//! (MAVLink common: param2 is the interval in µs, −1 stops the stream), so a ground station on
//! another link keeps its own streams.
//!
//! Every SET_MESSAGE_INTERVAL is acknowledged under the same command number (511), so the
//! requests go one at a time: the next after the previous one's ACK, or after
//! [`ATTEMPTS_MAX`] sends without one. The ACK of another SET_MESSAGE_INTERVAL (the
//! controller asks for the position and the landed state while they are missing) can be taken
//! for the outstanding one's; that request has been sent, only its retry is lost.

use crate::vocabulary::period::LogLine;
use crate::vocabulary::vehicle::{AckResult, Severity, VehicleCommand};

/// The plan: message id and rate (Hz; `None`: off).
pub const PLAN: [(u32, Option<f64>); 4] = [
    // LOCAL_POSITION_NED: the law's input (PX4's onboard default, kept explicit).
    (32, Some(30.0)),
    // ATTITUDE: read only for the heading held while docking.
    (30, Some(10.0)),
    // GLOBAL_POSITION_INT and SYS_STATUS: never read.
    (33, None),
    (1, None),
];

/// A request not acknowledged within this long is sent again (s).
pub const ACK_WAIT_S: f64 = 1.0;
/// Sends of one request before it is given up (logged, the stream left as it is).
pub const ATTEMPTS_MAX: u32 = 3;

/// Where the plan stands.
#[derive(Debug, Clone, Default)]
pub struct StreamPlan {
    next: usize,
    sent_at_s: Option<f64>,
    attempts: u32,
}

impl StreamPlan {
    /// The request to send now, if one is due; a line for the operator when one is given up.
    pub fn poll(&mut self, now_s: f64) -> (Option<VehicleCommand>, Option<LogLine>) {
        let Some(&(message_id, rate_hz)) = PLAN.get(self.next) else {
            return (None, None);
        };
        if self.sent_at_s.is_some_and(|t| now_s - t < ACK_WAIT_S) {
            return (None, None);
        }
        let mut log = None;
        if self.attempts >= ATTEMPTS_MAX {
            log = Some(LogLine {
                level: Severity::Warning,
                text: format!(
                    "SET_MESSAGE_INTERVAL for message {message_id}: no COMMAND_ACK after \
                     {ATTEMPTS_MAX} sends; its stream is left as the vehicle sends it"
                ),
            });
            self.advance();
            let (command, _) = self.poll(now_s);
            return (command, log);
        }
        self.sent_at_s = Some(now_s);
        self.attempts += 1;
        (
            Some(VehicleCommand::MessageInterval {
                message_id,
                rate_hz: rate_hz.unwrap_or(0.0),
            }),
            log.take(),
        )
    }

    /// Takes a COMMAND_ACK for SET_MESSAGE_INTERVAL (command 511).
    pub fn on_ack(&mut self, result: AckResult) -> Option<LogLine> {
        let &(message_id, _) = PLAN.get(self.next)?;
        self.sent_at_s?;
        if result == AckResult::InProgress {
            return None;
        }
        self.advance();
        (result != AckResult::Accepted).then(|| LogLine {
            level: Severity::Info,
            text: format!(
                "the vehicle refused a rate for message {message_id} ({}); its stream is left as it is",
                result.name()
            ),
        })
    }

    fn advance(&mut self) {
        self.next += 1;
        self.sent_at_s = None;
        self.attempts = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn interval(command: Option<VehicleCommand>) -> Option<(u32, f64)> {
        match command {
            Some(VehicleCommand::MessageInterval {
                message_id,
                rate_hz,
            }) => Some((message_id, rate_hz)),
            _ => None,
        }
    }

    #[test]
    fn requests_go_one_at_a_time_each_after_the_previous_ack() {
        let mut plan = StreamPlan::default();
        let mut sent = Vec::new();
        let mut t = 0.0;
        while let (Some(command), log) = plan.poll(t) {
            assert!(log.is_none());
            sent.push(interval(Some(command)).expect("a SET_MESSAGE_INTERVAL"));
            // Nothing more until the ACK.
            assert!(plan.poll(t + 0.5).0.is_none());
            assert!(plan.on_ack(AckResult::Accepted).is_none());
            t += 0.1;
        }
        assert_eq!(sent, vec![(32, 30.0), (30, 10.0), (33, 0.0), (1, 0.0)]);
        assert!(plan.poll(t).0.is_none());
        // An ACK with nothing outstanding changes nothing.
        assert!(plan.on_ack(AckResult::Accepted).is_none());
    }

    #[test]
    fn an_unacknowledged_request_is_sent_three_times_then_given_up_with_a_log_line() {
        let mut plan = StreamPlan::default();
        let mut first = Vec::new();
        for k in 0..3 {
            first.push(interval(plan.poll(f64::from(k) * ACK_WAIT_S).0));
        }
        assert_eq!(first, vec![Some((32, 30.0)); 3]);
        let (command, log) = plan.poll(3.0 * ACK_WAIT_S);
        assert!(log.is_some_and(|l| l.text.contains("message 32")));
        assert_eq!(interval(command), Some((30, 10.0)));
    }

    #[test]
    fn a_refusal_moves_on_and_says_so() {
        let mut plan = StreamPlan::default();
        let _ = plan.poll(0.0);
        let log = plan.on_ack(AckResult::Unsupported);
        assert!(log.is_some_and(|l| l.text.contains("message 32")));
        assert_eq!(interval(plan.poll(0.1).0), Some((30, 10.0)));
    }
}
