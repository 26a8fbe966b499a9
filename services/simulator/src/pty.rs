//! The pseudo-terminal that stands in for the Arduino's USB serial port.

use std::io;
use std::os::fd::{AsFd, AsRawFd, OwnedFd};
use std::path::{Path, PathBuf};

use nix::fcntl::{fcntl, FcntlArg, OFlag};
use nix::sys::termios::{cfmakeraw, tcgetattr, tcsetattr, SetArg};

/// The device side of a pseudo-terminal, in raw mode and non-blocking,
/// with a symbolic link to its terminal at a stable path.
pub struct Pty {
    master: OwnedFd,
    link: PathBuf,
    terminal: PathBuf,
}

impl Pty {
    /// Opens a pseudo-terminal and links `link` to its terminal, replacing
    /// an old link left by an earlier run.
    pub fn open(link: &Path) -> io::Result<Pty> {
        let pair = nix::pty::openpty(None, None).map_err(io::Error::from)?;
        let mut t = tcgetattr(pair.slave.as_fd()).map_err(io::Error::from)?;
        cfmakeraw(&mut t);
        tcsetattr(pair.slave.as_fd(), SetArg::TCSANOW, &t).map_err(io::Error::from)?;
        let terminal = nix::unistd::ttyname(pair.slave.as_fd()).map_err(io::Error::from)?;
        let flags = fcntl(pair.master.as_fd(), FcntlArg::F_GETFL).map_err(io::Error::from)?;
        fcntl(
            pair.master.as_fd(),
            FcntlArg::F_SETFL(OFlag::from_bits_truncate(flags) | OFlag::O_NONBLOCK),
        )
        .map_err(io::Error::from)?;
        // The terminal's settings stay with the pty while the master is
        // open; the gateway opens the terminal itself.
        drop(pair.slave);
        match std::fs::remove_file(link) {
            Err(e) if e.kind() != io::ErrorKind::NotFound => return Err(e),
            _ => {}
        }
        std::os::unix::fs::symlink(&terminal, link)?;
        Ok(Pty {
            master: pair.master,
            link: link.to_path_buf(),
            terminal,
        })
    }

    /// The terminal's own path, e.g. `/dev/pts/3`.
    pub fn terminal(&self) -> &Path {
        &self.terminal
    }

    /// Reads what the host wrote; empty when nothing is waiting or no host
    /// has the terminal open.
    pub fn read_available(&self, buf: &mut [u8]) -> usize {
        nix::unistd::read(self.master.as_fd(), buf).unwrap_or_default()
    }

    /// Writes a frame to the host; returns false when it was dropped
    /// because nobody reads (the line's buffer is full).
    pub fn write_frame(&self, frame: &[u8]) -> bool {
        let mut off = 0;
        while off < frame.len() {
            match nix::unistd::write(self.master.as_fd(), &frame[off..]) {
                Ok(n) => off += n,
                Err(nix::errno::Errno::EAGAIN) if off > 0 => {
                    // Never leave half a frame on the line if it can be
                    // helped: wait (briefly) until the host has read some.
                    let mut fd = [nix::poll::PollFd::new(
                        self.master.as_fd(),
                        nix::poll::PollFlags::POLLOUT,
                    )];
                    match nix::poll::poll(&mut fd, HALF_FRAME_WAIT_MS) {
                        Ok(n) if n > 0 => {}
                        _ => return false,
                    }
                }
                Err(_) => return false,
            }
        }
        true
    }

    /// The master's raw descriptor (for polling).
    pub fn raw_fd(&self) -> i32 {
        self.master.as_raw_fd()
    }
}

/// How long the rest of a frame half written waits for room on the line.
const HALF_FRAME_WAIT_MS: u16 = 20;

impl Drop for Pty {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.link);
    }
}
