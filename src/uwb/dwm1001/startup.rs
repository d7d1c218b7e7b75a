//! The sans-IO start-up state machine that brings a module from any state (TLV mode, idle
//! shell, shell already streaming) to the wanted mode without ever sending the `lec` toggle
//! blindly.

use std::time::Duration;

use super::{ENTER_SHELL, LOC_GET_REQUEST, SHELL_LEC, SHELL_QUIT, ShellDecoder, TlvDecoder};
use crate::uwb::decode_all;

/// Mode the driver wants the module in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dwm1001Mode {
    /// Shell with the `lec` stream on.
    ShellStream,
    /// TLV (generic) mode, polled with [`LOC_GET_REQUEST`].
    TlvPolling,
}

/// Where the start-up routine is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StartupPhase {
    /// Listening without writing, to see whether CSV is already flowing.
    Listening,
    /// Sent `quit`, waiting for the module to switch to TLV mode.
    LeavingShell,
    /// Sent `loc_get`, waiting for a TLV reply.
    Probing,
    /// Sent a lone `\r` to clear a half-typed shell line (answered `40 01 01` in TLV mode).
    ClearingLine,
    /// Sent two Enters, waiting for the shell prompt.
    EnteringShell,
    /// Sent `lec`, waiting for `DIST` lines.
    StartingStream,
    /// The module is in the wanted mode.
    Ready,
    /// Gave up after [`StartupTimings::max_attempts`].
    Failed,
}

/// Start-up timing, from the module's documented behaviour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartupTimings {
    /// Initial silent listening window (≥ one update period at 1 Hz).
    pub listen: Duration,
    /// Wait for a TLV reply (host API: up to 1000 ms for the first byte).
    pub reply: Duration,
    /// Gap after a lone `\r` before anything else (> 1 s, so the module never sees a
    /// double Enter).
    pub lone_enter_gap: Duration,
    /// Wait after `quit` or for the prompt.
    pub settle: Duration,
    /// Wait for the first `DIST` line after `lec`.
    pub stream_wait: Duration,
    /// Attempts before [`StartupPhase::Failed`].
    pub max_attempts: u8,
}

impl Default for StartupTimings {
    fn default() -> Self {
        Self {
            listen: Duration::from_millis(1500),
            reply: Duration::from_millis(1000),
            lone_enter_gap: Duration::from_millis(1200),
            settle: Duration::from_millis(500),
            stream_wait: Duration::from_millis(2500),
            max_attempts: 4,
        }
    }
}

/// What has been seen since the last phase change.
#[derive(Debug, Clone, Copy, Default)]
struct Seen {
    shell_records: bool,
    prompt: bool,
    tlv: bool,
}

/// Sans-IO start-up routine. Feed received bytes with [`Self::on_bytes`]; call
/// [`Self::poll`] regularly (e.g. after every read timeout) and write what it returns as one
/// write. `now` is any monotonic time chosen by the caller.
///
/// TLV target: listen → (CSV seen: `quit`) → `loc_get` probe → on no reply, a lone `\r` (TLV
/// mode answers `40 01 01`), > 1 s gap, `quit`, probe again.
/// Shell target: listen → (CSV seen: ready) → `\r\r` → prompt → `lec` → `DIST` seen; if no
/// `DIST` arrives, `lec` is sent again, since the first one may have switched off a stream
/// too slow to be seen while listening.
#[derive(Debug, Clone)]
pub struct Dwm1001Startup {
    target: Dwm1001Mode,
    phase: StartupPhase,
    deadline: Duration,
    attempts: u8,
    timings: StartupTimings,
    seen: Seen,
    shell: ShellDecoder,
    tlv: TlvDecoder,
    prompt_tail: Vec<u8>,
    pending: Option<&'static [u8]>,
}

impl Dwm1001Startup {
    /// Starts listening at `now`.
    pub fn new(target: Dwm1001Mode, now: Duration, timings: StartupTimings) -> Self {
        Self {
            target,
            phase: StartupPhase::Listening,
            deadline: now.saturating_add(timings.listen),
            attempts: 0,
            timings,
            seen: Seen::default(),
            shell: ShellDecoder::new(),
            tlv: TlvDecoder::new(),
            prompt_tail: Vec::with_capacity(8),
            pending: None,
        }
    }

    /// Current phase.
    pub fn phase(&self) -> StartupPhase {
        self.phase
    }

    /// Target mode.
    pub fn target(&self) -> Dwm1001Mode {
        self.target
    }

    /// Feeds received bytes.
    pub fn on_bytes(&mut self, bytes: &[u8], now: Duration) {
        for &b in bytes {
            // Keep the last few bytes so a prompt split across reads is still found.
            if self.prompt_tail.len() >= 4 {
                self.prompt_tail.remove(0);
            }
            self.prompt_tail.push(b);
            if self.prompt_tail.as_slice() == b"dwm>" {
                self.seen.prompt = true;
            }
        }
        let seen = &mut self.seen;
        decode_all(&mut self.shell, bytes, |r| {
            if r.is_ok() {
                seen.shell_records = true;
            }
        });
        decode_all(&mut self.tlv, bytes, |r| {
            if r.is_ok() {
                seen.tlv = true;
            }
        });
        self.advance(now);
    }

    /// Advances on time; returns bytes to write now, if any.
    pub fn poll(&mut self, now: Duration) -> Option<&'static [u8]> {
        self.advance(now);
        self.pending.take()
    }

    fn go(
        &mut self,
        phase: StartupPhase,
        now: Duration,
        wait: Duration,
        write: Option<&'static [u8]>,
    ) {
        self.phase = phase;
        self.deadline = now.saturating_add(wait);
        self.seen = Seen::default();
        if write.is_some() {
            self.pending = write;
        }
    }

    fn retry_or_fail(&mut self) -> bool {
        self.attempts = self.attempts.saturating_add(1);
        if self.attempts >= self.timings.max_attempts {
            self.phase = StartupPhase::Failed;
            self.pending = None;
            return false;
        }
        true
    }

    fn advance(&mut self, now: Duration) {
        use StartupPhase::*;
        let t = self.timings;
        let expired = now >= self.deadline;
        let probe: &'static [u8] = &LOC_GET_REQUEST;
        match (self.target, self.phase) {
            (_, Ready | Failed) => {}
            (Dwm1001Mode::TlvPolling, _) if self.seen.tlv && self.phase != Listening => {
                self.phase = Ready;
            }
            (Dwm1001Mode::TlvPolling, Listening) if expired => {
                if self.seen.shell_records || self.seen.prompt {
                    self.go(LeavingShell, now, t.settle, Some(SHELL_QUIT));
                } else {
                    self.go(Probing, now, t.reply, Some(probe));
                }
            }
            (Dwm1001Mode::TlvPolling, LeavingShell) if expired => {
                self.go(Probing, now, t.reply, Some(probe));
            }
            (Dwm1001Mode::TlvPolling, Probing) if expired && self.retry_or_fail() => {
                self.go(ClearingLine, now, t.lone_enter_gap, Some(b"\r"));
            }
            (Dwm1001Mode::TlvPolling, ClearingLine) if expired => {
                self.go(LeavingShell, now, t.settle, Some(SHELL_QUIT));
            }
            (Dwm1001Mode::ShellStream, _) if self.seen.shell_records => {
                self.phase = Ready;
            }
            (Dwm1001Mode::ShellStream, Listening) if expired => {
                self.go(
                    EnteringShell,
                    now,
                    t.settle.saturating_add(t.reply),
                    Some(ENTER_SHELL),
                );
            }
            (Dwm1001Mode::ShellStream, EnteringShell) if self.seen.prompt => {
                self.go(StartingStream, now, t.stream_wait, Some(SHELL_LEC));
            }
            (Dwm1001Mode::ShellStream, EnteringShell) if expired && self.retry_or_fail() => {
                self.go(
                    EnteringShell,
                    now,
                    t.settle.saturating_add(t.reply),
                    Some(ENTER_SHELL),
                );
            }
            (Dwm1001Mode::ShellStream, StartingStream) if expired && self.retry_or_fail() => {
                self.go(StartingStream, now, t.stream_wait, Some(SHELL_LEC));
            }
            _ => {}
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::uwb::dwm1001::fixtures::{LEC, loc_get_example};

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    /// Drives a start-up against a scripted module; returns the writes and the final phase.
    fn run_startup(
        target: Dwm1001Mode,
        mut module: impl FnMut(&[u8]) -> Vec<u8>,
        initial: &[u8],
    ) -> (Vec<Vec<u8>>, StartupPhase) {
        let mut s = Dwm1001Startup::new(target, ms(0), StartupTimings::default());
        let mut writes = Vec::new();
        s.on_bytes(initial, ms(10));
        for t in (0..20_000).step_by(50) {
            if let Some(w) = s.poll(ms(t)) {
                writes.push(w.to_vec());
                let reply = module(w);
                s.on_bytes(&reply, ms(t + 5));
            }
            if matches!(s.phase(), StartupPhase::Ready | StartupPhase::Failed) {
                break;
            }
        }
        (writes, s.phase())
    }

    /// A module in its shell: it answers `prompt` to every write until the shell's `quit`,
    /// which it answers with `quit_reply`; from then on it answers TLV requests.
    fn module_in_shell(
        quit_reply: &'static [u8],
        prompt: &'static [u8],
    ) -> impl FnMut(&[u8]) -> Vec<u8> {
        let mut in_shell = true;
        move |w: &[u8]| {
            if w == SHELL_QUIT {
                in_shell = false;
                return quit_reply.to_vec();
            }
            if in_shell {
                prompt.to_vec()
            } else {
                loc_get_example()
            }
        }
    }

    #[test]
    fn tlv_startup_in_tlv_mode_needs_one_probe() {
        let (w, phase) = run_startup(Dwm1001Mode::TlvPolling, |_| loc_get_example(), b"");
        assert_eq!(phase, StartupPhase::Ready);
        assert_eq!(w, vec![LOC_GET_REQUEST.to_vec()]);
    }

    #[test]
    fn tlv_startup_leaves_a_streaming_shell_with_quit() {
        let module = module_in_shell(b"quit\r\n", b"dwm> ");
        let (w, phase) = run_startup(
            Dwm1001Mode::TlvPolling,
            module,
            format!("{LEC}\r\n").as_bytes(),
        );
        assert_eq!(phase, StartupPhase::Ready);
        assert_eq!(w, vec![SHELL_QUIT.to_vec(), LOC_GET_REQUEST.to_vec()]);
    }

    #[test]
    fn tlv_startup_recovers_an_idle_shell_without_double_enter() {
        let module = module_in_shell(b"", b"\r\ndwm> ");
        let (w, phase) = run_startup(Dwm1001Mode::TlvPolling, module, b"");
        assert_eq!(phase, StartupPhase::Ready);
        assert_eq!(
            w,
            vec![
                LOC_GET_REQUEST.to_vec(),
                b"\r".to_vec(),
                SHELL_QUIT.to_vec(),
                LOC_GET_REQUEST.to_vec()
            ]
        );
        assert!(w.iter().all(|w| w.as_slice() != ENTER_SHELL));
    }

    #[test]
    fn tlv_startup_gives_up_on_a_silent_port() {
        let (w, phase) = run_startup(Dwm1001Mode::TlvPolling, |_| Vec::new(), b"");
        assert_eq!(phase, StartupPhase::Failed);
        // The first probe, then per retry (max_attempts − 1 = 3) a lone Enter to clear the
        // line, `quit` in case it was a shell, and a probe again; never `\r\r` nor `lec`.
        let probe = LOC_GET_REQUEST.to_vec();
        let retry = [b"\r".to_vec(), SHELL_QUIT.to_vec(), probe.clone()];
        let mut want = vec![probe];
        for _ in 0..StartupTimings::default().max_attempts - 1 {
            want.extend(retry.iter().cloned());
        }
        assert_eq!(w, want);
    }

    #[test]
    fn shell_startup_accepts_a_stream_already_running_without_writing() {
        let (w, phase) = run_startup(
            Dwm1001Mode::ShellStream,
            |_| Vec::new(),
            format!("{LEC}\n").as_bytes(),
        );
        assert_eq!(phase, StartupPhase::Ready);
        assert!(w.is_empty());
    }

    #[test]
    fn shell_startup_from_tlv_mode_enters_shell_then_starts_lec() {
        let module = |w: &[u8]| match w {
            ENTER_SHELL => b"\r\n\r\ndwm> ".to_vec(),
            SHELL_LEC => format!("lec\r\n{LEC}\r\n").into_bytes(),
            _ => Vec::new(),
        };
        let (w, phase) = run_startup(Dwm1001Mode::ShellStream, module, b"");
        assert_eq!(phase, StartupPhase::Ready);
        assert_eq!(w, vec![ENTER_SHELL.to_vec(), SHELL_LEC.to_vec()]);
    }
}
