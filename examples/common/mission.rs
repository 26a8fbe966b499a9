//! What the examples that measure a whole mission share: the `tankerino`
//! binary beside them, a `tankerino sim` of their own (an iceoryx2
//! instance and a data directory named by the tag and the process), a
//! service's pid, and a clean stop.

#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};

/// A running `tankerino sim --speed 1 --until-done` of an example.
pub struct Mission {
    /// Its iceoryx2 instance.
    pub instance: String,
    /// Its data directory, removed by [`Mission::stop`].
    pub data: PathBuf,
    child: Child,
}

impl Mission {
    /// Starts a mission on the built-in garden at `--speed 1`, with `extra`
    /// arguments, its output discarded.
    pub fn start(tag: &str, extra: &[&str]) -> Result<Self, Box<dyn std::error::Error>> {
        let exe = std::env::current_exe()?;
        let bin = exe
            .parent()
            .and_then(|examples| examples.parent())
            .map(|dir| dir.join("tankerino"))
            .ok_or("cannot find the tankerino binary beside the example")?;
        let instance = format!("{tag}{}", std::process::id());
        let data = std::env::temp_dir().join(format!("tankerino-{instance}"));
        let child = Command::new(&bin)
            .args([
                "sim",
                "--speed",
                "1",
                "--until-done",
                "--listen",
                "127.0.0.1:0",
            ])
            .args(["--instance", &instance, "--data-dir"])
            .arg(&data)
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()?;
        Ok(Self {
            instance,
            data,
            child,
        })
    }

    /// The pid of the mission's service `name`, while it runs.
    pub fn service_pid(&self, name: &str) -> Option<i32> {
        let needle = format!("service {name} --data-dir {}", self.data.display());
        std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
            let cmd = std::fs::read(e.path().join("cmdline")).ok()?;
            let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
            if cmd.contains(&needle) {
                e.file_name().to_string_lossy().parse().ok()
            } else {
                None
            }
        })
    }

    /// Stops the mission with SIGTERM, waits for it and removes its data.
    pub fn stop(mut self) -> std::io::Result<()> {
        let _ = nix::sys::signal::kill(
            nix::unistd::Pid::from_raw(self.child.id() as i32),
            nix::sys::signal::Signal::SIGTERM,
        );
        self.child.wait()?;
        let _ = std::fs::remove_dir_all(&self.data);
        Ok(())
    }
}
