//! The systemd notification protocol (sd_notify): `READY=1` when the
//! services are up, `WATCHDOG=1` while the supervisor loop runs, and
//! `STOPPING=1` on the way out. Without `NOTIFY_SOCKET` it does nothing.

use std::os::unix::net::UnixDatagram;
use std::time::Duration;

/// A connection to systemd's notification socket, if there is one.
pub struct Notifier {
    socket: Option<(UnixDatagram, std::path::PathBuf)>,
    watchdog: Option<Duration>,
}

impl Notifier {
    /// Reads `NOTIFY_SOCKET` and `WATCHDOG_USEC` from the environment.
    pub fn from_env() -> Self {
        let socket = std::env::var_os("NOTIFY_SOCKET")
            .filter(|p| !p.is_empty() && !p.to_string_lossy().starts_with('@'))
            .and_then(|p| {
                UnixDatagram::unbound()
                    .ok()
                    .map(|s| (s, std::path::PathBuf::from(p)))
            });
        let watchdog = std::env::var("WATCHDOG_USEC")
            .ok()
            .and_then(|v| v.parse::<u64>().ok())
            .filter(|&us| us > 0)
            .map(Duration::from_micros);
        Self { socket, watchdog }
    }

    /// How often to send `WATCHDOG=1`: half the watchdog period, or never.
    pub fn watchdog_interval(&self) -> Option<Duration> {
        self.watchdog.map(|d| d / 2)
    }

    /// Sends `state` (e.g. `READY=1`); errors are logged, not fatal.
    pub fn notify(&self, state: &str) {
        if let Some((s, path)) = &self.socket {
            if let Err(e) = s.send_to(state.as_bytes(), path) {
                tracing::warn!("cannot notify systemd: {e}");
            }
        }
    }
}
