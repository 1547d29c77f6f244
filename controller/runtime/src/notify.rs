//! systemd's notification protocol (sd_notify(3)) for `dmpwalk run` under a `Type=notify` unit:
//!
//! - `READY=1` once the sim host (or robot) is connected and the robot stands;
//! - `WATCHDOG=1` every half of `WATCHDOG_USEC`, but only while the control loop's heartbeat
//!   (`LoopShared::ticks`) advances: a loop that is stuck stops the pings, and systemd restarts
//!   the service after `WatchdogSec`;
//! - `STATUS=` one line (state, link, ticks, rejected samples, pelvis);
//! - `STOPPING=1` when the shutdown begins.
//!
//! Without `NOTIFY_SOCKET` (not under systemd) every call is a no-op. Everything here runs on
//! the daemon's supervisor thread, never in the tick.
//!
//! ```no_run
//! let n = dmpwalk_runtime::notify::Notifier::from_env();
//! n.status("waiting for the sim host");
//! n.ready();
//! ```

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use dmpwalk_core::state::ControllerState;
use sd_notify::NotifyState;

/// The service manager's notification socket, if the process has one.
#[derive(Debug)]
pub struct Notifier {
    enabled: bool,
    watchdog: Option<Duration>,
    warned: AtomicBool,
}

impl Notifier {
    /// From the environment: `NOTIFY_SOCKET` and `WATCHDOG_USEC` (and `WATCHDOG_PID`, which
    /// must be this process if set).
    pub fn from_env() -> Self {
        Self {
            enabled: std::env::var_os("NOTIFY_SOCKET").is_some_and(|s| !s.is_empty()),
            watchdog: sd_notify::watchdog_enabled().filter(|d| !d.is_zero()),
            warned: AtomicBool::new(false),
        }
    }

    /// Whether there is a socket to notify.
    pub fn enabled(&self) -> bool {
        self.enabled
    }

    /// The watchdog timeout systemd asked for (`WATCHDOG_USEC`), if any.
    pub fn watchdog_timeout(&self) -> Option<Duration> {
        self.watchdog.filter(|_| self.enabled)
    }

    /// How often to ping: half the watchdog timeout (sd_watchdog_enabled(3)).
    pub fn watchdog_interval(&self) -> Option<Duration> {
        self.watchdog_timeout().map(|d| d / 2)
    }

    fn send(&self, states: &[NotifyState<'_>]) {
        if !self.enabled {
            return;
        }
        if let Err(e) = sd_notify::notify(states) {
            if !self.warned.swap(true, Ordering::Relaxed) {
                tracing::warn!("cannot notify the service manager (NOTIFY_SOCKET): {e}");
            }
        }
    }

    /// `READY=1`.
    pub fn ready(&self) {
        self.send(&[NotifyState::Ready]);
    }

    /// `WATCHDOG=1`.
    pub fn watchdog(&self) {
        self.send(&[NotifyState::Watchdog]);
    }

    /// `STOPPING=1`.
    pub fn stopping(&self) {
        self.send(&[NotifyState::Stopping]);
    }

    /// `STATUS=<line>` (a newline in `line` would end the message; it is replaced).
    pub fn status(&self, line: &str) {
        if line.contains('\n') {
            self.send(&[NotifyState::Status(&line.replace('\n', " "))]);
        } else {
            self.send(&[NotifyState::Status(line)]);
        }
    }
}

/// Whether the loop's heartbeat advanced between two looks: the watchdog's only input.
#[derive(Debug, Clone, Default)]
pub struct Heartbeat {
    last: Option<u64>,
}

impl Heartbeat {
    /// Looks at the tick counter; true if it moved since the previous look (the first look
    /// counts as a move only if the loop has ticked at all).
    pub fn advanced(&mut self, ticks: u64) -> bool {
        let moved = match self.last {
            Some(t) => ticks != t,
            None => ticks > 0,
        };
        self.last = Some(ticks);
        moved
    }
}

/// What a `STATUS=` line says.
#[derive(Debug, Clone, Copy)]
pub struct StatusView {
    /// Controller state.
    pub state: ControllerState,
    /// Whether fresh sensor samples arrive.
    pub linked: bool,
    /// Whether any sample ever arrived.
    pub ever_linked: bool,
    /// Ticks run.
    pub ticks: u64,
    /// Missed ticks (realtime), if known.
    pub missed: Option<u64>,
    /// Samples rejected.
    pub rejected: u64,
    /// Link losses.
    pub link_losses: u64,
    /// Sensor time (s).
    pub time: f64,
    /// Pelvis height (m) and tilt (rad), if known.
    pub pelvis: Option<(f64, f64)>,
    /// Whether the robot is known to be down.
    pub fallen: bool,
    /// Whether a shutdown is under way.
    pub stopping: bool,
}

/// The one-line status: e.g.
/// `walk | link up | t 12.345 s | 12345 ticks, 0 missed | 0 rejected, 0 link losses | pelvis 0.560 m, tilt 1.2°`.
pub fn status_line(v: &StatusView) -> String {
    // The controller's own state: a lost link is ridden through (the state stays `walk`) or
    // ends in `safe-stop`; the link has its own field.
    let state = v.state.name();
    let mut s = String::with_capacity(128);
    if v.stopping {
        s.push_str("stopping: ");
    }
    if v.fallen {
        s.push_str("FALLEN: ");
    }
    s.push_str(state);
    s.push_str(if v.linked {
        " | link up"
    } else if v.ever_linked {
        " | link LOST"
    } else {
        " | waiting for the sim host"
    });
    s.push_str(&format!(" | t {:.3} s | {} ticks", v.time, v.ticks));
    if let Some(m) = v.missed {
        s.push_str(&format!(", {m} missed"));
    }
    s.push_str(&format!(
        " | {} rejected, {} link losses",
        v.rejected, v.link_losses
    ));
    if let Some((h, tilt)) = v.pelvis {
        s.push_str(&format!(
            " | pelvis {h:.3} m, tilt {:.1} deg",
            tilt.to_degrees()
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heartbeat_needs_the_counter_to_move() {
        let mut h = Heartbeat::default();
        assert!(!h.advanced(0), "a loop that never ticked is not alive");
        assert!(h.advanced(5));
        assert!(h.advanced(6));
        assert!(!h.advanced(6), "stuck");
        assert!(!h.advanced(6));
        assert!(h.advanced(7));
    }

    #[test]
    fn status_line_is_one_line() {
        let v = StatusView {
            state: ControllerState::Walk,
            linked: true,
            ever_linked: true,
            ticks: 1234,
            missed: Some(0),
            time: 1.234,
            pelvis: Some((0.56, 0.02)),
            rejected: 0,
            link_losses: 0,
            fallen: false,
            stopping: false,
        };
        let s = status_line(&v);
        assert!(
            s.starts_with("walk | link up | t 1.234 s | 1234 ticks, 0 missed"),
            "{s}"
        );
        assert!(!s.contains('\n'));
        let lost = status_line(&StatusView { linked: false, ..v });
        assert!(lost.starts_with("walk | link LOST"), "{lost}");
        let waiting = status_line(&StatusView {
            linked: false,
            ever_linked: false,
            ..v
        });
        assert!(waiting.contains("waiting for the sim host"), "{waiting}");
    }

    #[test]
    fn without_a_socket_nothing_is_sent() {
        let n = Notifier {
            enabled: false,
            watchdog: Some(Duration::from_secs(2)),
            warned: AtomicBool::new(false),
        };
        assert_eq!(n.watchdog_interval(), None);
        n.ready();
        n.watchdog();
        n.status("x");
        n.stopping();
    }
}
