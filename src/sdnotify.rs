//! The systemd notification protocol (sd_notify): `READY=1` when the
//! services are up, `WATCHDOG=1` while the supervisor loop runs, and
//! `STOPPING=1` on the way out. Without `NOTIFY_SOCKET` it does nothing.
//! `NOTIFY_SOCKET` is a socket file's path or, starting with `@`, the name
//! of a Linux abstract socket (the `@` stands for the leading NUL byte).

use std::ffi::OsStr;
use std::os::linux::net::SocketAddrExt;
use std::os::unix::ffi::OsStrExt;
use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::time::Duration;

/// A connection to systemd's notification socket, if there is one.
pub struct Notifier {
    socket: Option<(UnixDatagram, SocketAddr)>,
    watchdog: Option<Duration>,
}

/// The address `NOTIFY_SOCKET` names, if it is a usable one.
fn notify_addr(value: &OsStr) -> Option<SocketAddr> {
    let bytes = value.as_bytes();
    let addr = match bytes.strip_prefix(b"@") {
        Some([]) => return None,
        Some(name) => SocketAddr::from_abstract_name(name),
        None if bytes.is_empty() => return None,
        None => SocketAddr::from_pathname(value),
    };
    match addr {
        Ok(a) => Some(a),
        Err(e) => {
            tracing::warn!("NOTIFY_SOCKET {value:?} is not a socket address: {e}");
            None
        }
    }
}

impl Notifier {
    /// Reads `NOTIFY_SOCKET` and `WATCHDOG_USEC` from the environment.
    pub fn from_env() -> Self {
        Self::new(
            std::env::var_os("NOTIFY_SOCKET").as_deref(),
            std::env::var("WATCHDOG_USEC").ok().as_deref(),
        )
    }

    /// A notifier for these values of `NOTIFY_SOCKET` and `WATCHDOG_USEC`.
    fn new(notify_socket: Option<&OsStr>, watchdog_usec: Option<&str>) -> Self {
        let socket =
            notify_socket
                .and_then(notify_addr)
                .and_then(|addr| match UnixDatagram::unbound() {
                    Ok(s) => Some((s, addr)),
                    Err(e) => {
                        tracing::warn!("cannot open a socket to notify systemd: {e}");
                        None
                    }
                });
        let watchdog = watchdog_usec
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
        if let Some((s, addr)) = &self.socket {
            if let Err(e) = s.send_to_addr(state.as_bytes(), addr) {
                tracing::warn!("cannot notify systemd: {e}");
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn receive(socket: &UnixDatagram) -> String {
        socket
            .set_read_timeout(Some(Duration::from_secs(2)))
            .unwrap();
        let mut buf = [0u8; 64];
        let n = socket.recv(&mut buf).expect("a notification");
        String::from_utf8_lossy(&buf[..n]).into_owned()
    }

    #[test]
    fn notifies_an_abstract_socket() {
        let name = format!("tankerino-sdnotify-test-{}", std::process::id());
        let addr = SocketAddr::from_abstract_name(name.as_bytes()).unwrap();
        let systemd = UnixDatagram::bind_addr(&addr).unwrap();
        let n = Notifier::new(Some(OsStr::new(&format!("@{name}"))), None);
        n.notify("READY=1");
        assert_eq!(receive(&systemd), "READY=1");
    }

    #[test]
    fn notifies_a_socket_file() {
        let dir = std::env::temp_dir().join(format!("tk-sdnotify-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("notify");
        let systemd = UnixDatagram::bind(&path).unwrap();
        let n = Notifier::new(Some(path.as_os_str()), Some("4000000"));
        n.notify("STOPPING=1");
        let got = receive(&systemd);
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(got, "STOPPING=1");
        assert_eq!(n.watchdog_interval(), Some(Duration::from_secs(2)));
    }

    #[test]
    fn without_a_socket_nothing_is_sent() {
        let n = Notifier::new(None, Some("0"));
        assert!(n.socket.is_none() && n.watchdog_interval().is_none());
        n.notify("READY=1");
        assert!(Notifier::new(Some(OsStr::new("")), None).socket.is_none());
        assert!(Notifier::new(Some(OsStr::new("@")), None).socket.is_none());
    }
}
