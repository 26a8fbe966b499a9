//! What a service sleeps on besides its topics: a file descriptor of its
//! own (the serial port, a child's exit), a wake-up from another thread of
//! the same process, and one call that waits on the lot.
//!
//! Every service loop has the same shape: attach the [`Receiver`]s of its
//! inputs, its interval timers and these to one iceoryx2 WaitSet, then
//! [`wait`] until something fires or the next deadline of its cores has
//! come, and take what is waiting. No loop wakes on a fixed period to look
//! for work. Work that is due some time after something happened (changed
//! tiles to publish, a changed estimate to save) waits on a [`OneShot`],
//! which wakes nobody while there is nothing to do.
//!
//! [`Receiver`]: crate::channel::Receiver

use std::io::{self, Read, Write};
use std::os::fd::AsRawFd;
use std::os::unix::net::UnixStream;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;

use crate::open::IpcError;

/// A WaitSet of this project's services.
pub type Waits = WaitSet<ipc::Service>;
/// Which attachment of a [`Waits`] fired.
pub type AttachmentId = WaitSetAttachmentId<ipc::Service>;
/// An attachment to a [`Waits`]: it borrows the WaitSet (`'w`) and what is
/// attached (`'a`; `'static` for an interval), and detaches when dropped.
pub type Guard<'w, 'a> = WaitSetGuard<'w, 'a, ipc::Service>;

/// Creates the WaitSet of a service loop. SIGINT and SIGTERM end its waits
/// (see [`wait`]).
pub fn waitset() -> Result<Waits, IpcError> {
    WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| IpcError::Wait(format!("{e:?}")))
}

/// Waits until an attachment of `waits` fires, at most `timeout` (`None`:
/// until something fires), and calls `fired` for each one that did.
/// Returns `false` when SIGINT or SIGTERM asked the process to end.
///
/// Any other signal that interrupts the wait (SIGCHLD when a child stops
/// or exits, say) only ends this wait early: the caller goes on, and the
/// next wait notices a termination request that came meanwhile.
pub fn wait(
    waits: &Waits,
    timeout: Option<Duration>,
    mut fired: impl FnMut(AttachmentId),
) -> Result<bool, IpcError> {
    let result = waits
        .wait_and_process_once_with_timeout(
            |id| {
                fired(id);
                CallbackProgression::Continue
            },
            timeout.unwrap_or(Duration::MAX),
        )
        .map_err(|e| IpcError::Wait(format!("{e:?}")))?;
    Ok(!matches!(result, WaitSetRunResult::TerminationRequest))
}

/// A file descriptor that the caller owns (a serial port, a pidfd, a
/// socket), borrowed to be attached to a WaitSet: the WaitSet wakes when
/// it is readable. The attachment does not close it.
#[derive(Debug)]
pub struct Readable(FileDescriptor);

impl Readable {
    /// Borrows the descriptor of `source`, which must outlive the
    /// attachment.
    pub fn of(source: &impl AsRawFd) -> Result<Self, IpcError> {
        FileDescriptor::non_owning_new(source.as_raw_fd())
            .map(Self)
            .ok_or_else(|| IpcError::Wait("not a valid file descriptor".into()))
    }
}

impl Readable {
    /// Borrows the descriptor behind `source` (a [`Receiver`]'s listener,
    /// say), so that the WaitSet's guard does not borrow `source` itself:
    /// its owner can go on using it mutably. `source` must outlive the
    /// attachment.
    ///
    /// [`Receiver`]: crate::channel::Receiver
    #[allow(unsafe_code)]
    pub fn behind(source: &impl FileDescriptorBased) -> Self {
        // SAFETY: the number is only wrapped in a non-owning descriptor,
        // which never closes it; the caller keeps `source` (and so the
        // descriptor) open for as long as the attachment lives.
        let raw = unsafe { source.file_descriptor().native_handle() };
        Self(
            FileDescriptor::non_owning_new(raw)
                .expect("an open descriptor of a live port is valid"),
        )
    }
}

impl FileDescriptorBased for Readable {
    fn file_descriptor(&self) -> &FileDescriptor {
        &self.0
    }
}

impl SynchronousMultiplexing for Readable {}

/// Wakes a WaitSet from another thread of the same process (a worker that
/// finished, the async side of a bridge). Cheap to clone.
#[derive(Debug)]
pub struct Waker(UnixStream);

impl Waker {
    /// Wakes the [`WakeUp`]'s WaitSet. Wake-ups that come before it has
    /// woken fold into one.
    pub fn wake(&self) {
        // A full socket already holds a wake-up; any other error means the
        // receiving side is gone, and nobody is left to wake.
        let _ = (&self.0).write(&[1]);
    }
}

impl Clone for Waker {
    fn clone(&self) -> Self {
        Self(
            self.0
                .try_clone()
                .expect("a socket of this process can be duplicated"),
        )
    }
}

/// The receiving end of a [`Waker`]: attach it to a WaitSet. Keep a
/// [`Waker`] alive as long as it is attached: once every waker is dropped
/// the socket reads as closed, which the WaitSet sees as always ready.
#[derive(Debug)]
pub struct WakeUp {
    stream: UnixStream,
    fd: FileDescriptor,
}

impl WakeUp {
    /// Consumes the wake-ups that came so far.
    pub fn clear(&self) {
        let mut buf = [0u8; 64];
        while let Ok(n) = (&self.stream).read(&mut buf) {
            if n < buf.len() {
                break;
            }
        }
    }
}

impl FileDescriptorBased for WakeUp {
    fn file_descriptor(&self) -> &FileDescriptor {
        &self.fd
    }
}

impl SynchronousMultiplexing for WakeUp {}

/// A connected [`Waker`] and [`WakeUp`].
pub fn wake_pair() -> io::Result<(Waker, WakeUp)> {
    let (tx, rx) = UnixStream::pair()?;
    tx.set_nonblocking(true)?;
    rx.set_nonblocking(true)?;
    let fd = FileDescriptor::non_owning_new(rx.as_raw_fd())
        .ok_or_else(|| io::Error::other("invalid socket descriptor"))?;
    Ok((Waker(tx), WakeUp { stream: rx, fd }))
}

/// A timer a loop keeps itself, for work that is due a while after
/// something happened: armed when the work appears, fired once when its
/// time has come, silent while disarmed. The loop passes
/// [`OneShot::timeout`] to [`wait`] (with [`soonest`] of the others); the
/// time is a value, so the rule is tested without sleeping.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct OneShot {
    due: Option<Instant>,
}

impl OneShot {
    /// Makes the timer due `after` from `now`, unless it is armed already:
    /// work that keeps coming is done at the first due time, not put off.
    pub fn arm(&mut self, now: Instant, after: Duration) {
        self.due.get_or_insert(now + after);
    }

    /// Whether the timer is due at `now`; if so it is disarmed.
    pub fn fire(&mut self, now: Instant) -> bool {
        let fired = self.due.is_some_and(|due| now >= due);
        if fired {
            self.due = None;
        }
        fired
    }

    /// How long from `now` until the timer is due; `None` when disarmed.
    pub fn timeout(&self, now: Instant) -> Option<Duration> {
        self.due.map(|due| due.saturating_duration_since(now))
    }
}

/// The sooner of two optional timeouts (`None`: no timeout).
pub fn soonest(a: Option<Duration>, b: Option<Duration>) -> Option<Duration> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_one_shot_fires_once_at_its_time_and_work_that_keeps_coming_does_not_put_it_off() {
        let t0 = Instant::now();
        let ms = Duration::from_millis;
        let mut timer = OneShot::default();
        assert_eq!(timer.timeout(t0), None, "disarmed: no timeout");
        assert!(!timer.fire(t0 + ms(1_000)));
        timer.arm(t0, ms(100));
        timer.arm(t0 + ms(50), ms(100));
        assert_eq!(timer.timeout(t0 + ms(50)), Some(ms(50)));
        assert!(!timer.fire(t0 + ms(99)));
        assert!(timer.fire(t0 + ms(100)));
        assert!(!timer.fire(t0 + ms(200)), "fired once");
        assert_eq!(timer.timeout(t0 + ms(200)), None);
        // Late: due at once.
        timer.arm(t0, ms(10));
        assert_eq!(timer.timeout(t0 + ms(20)), Some(Duration::ZERO));
        assert_eq!(soonest(Some(ms(5)), None), Some(ms(5)));
        assert_eq!(soonest(Some(ms(5)), Some(ms(3))), Some(ms(3)));
        assert_eq!(soonest(None, None), None);
    }

    #[test]
    fn a_waker_on_another_thread_ends_the_wait_and_a_cleared_wakeup_does_not_fire_again() {
        let waits = waitset().unwrap();
        let (waker, wakeup) = wake_pair().unwrap();
        // A clone stays here: with every waker gone the socket reads as
        // closed, which a WaitSet sees as always readable.
        let _kept = waker.clone();
        let guard = waits.attach_notification(&wakeup).unwrap();
        let t = std::thread::spawn(move || {
            waker.wake();
            waker.wake();
        });
        let mut woke = false;
        assert!(wait(&waits, Some(Duration::from_secs(30)), |id| woke |=
            id.has_event_from(&guard))
        .unwrap());
        assert!(woke, "the wake-up fired");
        t.join().unwrap();
        wakeup.clear();
        // Nothing is pending any more: a short wait ends by its timeout.
        let mut fired = false;
        assert!(wait(&waits, Some(Duration::from_millis(50)), |_| fired = true).unwrap());
        assert!(!fired, "no wake-up after clear");
    }

    #[test]
    fn a_readable_descriptor_wakes_the_waitset() {
        let waits = waitset().unwrap();
        let (mut a, b) = UnixStream::pair().unwrap();
        let readable = Readable::of(&b).unwrap();
        let guard = waits.attach_notification(&readable).unwrap();
        a.write_all(b"x").unwrap();
        let mut woke = false;
        assert!(wait(&waits, Some(Duration::from_secs(30)), |id| woke |=
            id.has_event_from(&guard))
        .unwrap());
        assert!(woke);
    }
}
