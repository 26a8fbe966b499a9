//! Child processes: spawned in their own process group with a parent-death
//! signal, so none outlives the supervisor; reaped without blocking; and
//! the stale iceoryx2 resources of dead nodes removed.

use std::os::unix::process::CommandExt;
use std::process::{Child, Command};

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;

/// Spawns `cmd` as a child that gets SIGKILL when the supervisor dies and
/// sits in its own process group (a terminal's Ctrl-C reaches only the
/// supervisor, which then stops the children in order).
#[allow(unsafe_code)]
pub fn spawn_child(mut cmd: Command) -> std::io::Result<Child> {
    let parent = std::process::id();
    // SAFETY: the closure runs in the forked child before exec and only
    // calls async-signal-safe functions (prctl, getppid, _exit).
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // The parent may have died before prctl took effect.
            if libc::getppid() as u32 != parent {
                libc::_exit(1);
            }
            Ok(())
        });
    }
    cmd.process_group(0);
    cmd.spawn()
}

/// Waits until one of the processes `pids` (children of this process)
/// has exited, at most `timeout`; returns at once when one already has.
/// Sleeps on the processes' pidfds, so it wakes the moment one ends.
#[allow(unsafe_code)]
pub fn wait_for_exit(pids: &[u32], timeout: std::time::Duration) {
    use std::os::fd::{AsFd, FromRawFd, OwnedFd};
    let fds: Vec<OwnedFd> = pids
        .iter()
        .filter_map(|&pid| {
            // SAFETY: pidfd_open takes a pid and flags and returns a new
            // descriptor (or -1), which is owned from here on.
            let fd = unsafe { libc::syscall(libc::SYS_pidfd_open, pid as libc::pid_t, 0) };
            (fd >= 0).then(|| unsafe { OwnedFd::from_raw_fd(fd as i32) })
        })
        .collect();
    if fds.len() < pids.len() {
        return; // one is gone already (or pidfds are not supported)
    }
    let mut polled: Vec<nix::poll::PollFd> = fds
        .iter()
        .map(|fd| nix::poll::PollFd::new(fd.as_fd(), nix::poll::PollFlags::POLLIN))
        .collect();
    let ms = timeout.as_millis().min(i32::MAX as u128) as i32;
    let _ = nix::poll::poll(
        &mut polled,
        nix::poll::PollTimeout::try_from(ms).unwrap_or(nix::poll::PollTimeout::MAX),
    );
}

/// Sends `signal` to the process `pid`.
pub fn signal(pid: u32, signal: Signal) -> nix::Result<()> {
    kill(Pid::from_raw(pid as i32), signal)
}

/// A human-readable account of how a child ended.
pub fn describe_exit(status: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    if let Some(code) = status.code() {
        format!("exited with code {code}")
    } else if let Some(sig) = status.signal() {
        let name =
            Signal::try_from(sig).map_or("an unknown signal", nix::sys::signal::Signal::as_str);
        format!("killed by {name}")
    } else {
        "ended".into()
    }
}

/// Removes the stale resources of every dead iceoryx2 node under `config`
/// and returns how many nodes were cleaned up.
pub fn remove_dead_nodes(config: &Config) -> usize {
    let mut dead = Vec::new();
    let listed = Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        tracing::warn!("cannot list iceoryx2 nodes: {e:?}");
        return 0;
    }
    let mut removed = 0;
    for view in dead {
        let name = view
            .details()
            .as_ref()
            .map(|d| d.name().as_str().to_string())
            .unwrap_or_default();
        match view.try_remove_stale_resources() {
            Ok(()) => {
                removed += 1;
                tracing::debug!(node = %name, "removed stale iceoryx2 resources");
            }
            Err(e) => tracing::warn!(node = %name, "cannot remove stale iceoryx2 resources: {e:?}"),
        }
    }
    removed
}

/// Removes the files an instance-prefixed iceoryx2 configuration leaves in
/// `/dev/shm` once none of its nodes is alive (iceoryx2 keeps a small
/// management segment per prefix on purpose): the dead nodes' resources
/// first, then every file of the prefix, also those of a node whose
/// process died while it was still being created. Returns how many files
/// were removed; nothing is touched while any node of the prefix lives.
pub fn remove_instance_files(config: &Config) -> usize {
    remove_dead_nodes(config);
    let mut nodes = 0;
    if Node::<ipc::Service>::list(config, |state| {
        if matches!(state, NodeState::Alive(_)) {
            nodes += 1;
        }
        CallbackProgression::Continue
    })
    .is_err()
        || nodes > 0
    {
        return 0;
    }
    let prefix = String::from_utf8_lossy(config.global.prefix.as_bytes()).into_owned();
    let Ok(entries) = std::fs::read_dir("/dev/shm") else {
        return 0;
    };
    let mut removed = 0;
    for e in entries.flatten() {
        if e.file_name().to_string_lossy().starts_with(&prefix)
            && std::fs::remove_file(e.path()).is_ok()
        {
            removed += 1;
        }
    }
    removed
}
