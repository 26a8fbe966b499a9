//! `tankerino`: the one binary that holds every role of the robot's brain.
//!
//! - `tankerino sim`: a whole mission in simulation (supervisor, every
//!   service as its own process, the simulator behind a pty).
//! - `tankerino plan`: offline coverage planning on a known map.
//! - `tankerino service NAME`: one service; the supervisor starts these.
//! - `tankerino status`: the service table of a running mission.
//! - `tankerino run`: the mission on the real robot, under systemd.
//!
//! Exit codes: 0 success; 1 the job ran but failed; 2 bad usage or input.
//!
//! Logs go to stderr, filtered by `TANKERINO_LOG`, else `RUST_LOG` (the
//! `tracing_subscriber` directive syntax, e.g. `warn` or
//! `info,tankerino_mapper=debug`), else at level `info`.

mod cli;
mod history;
mod kill;
mod mower_day;
mod plan;
mod power_cut;
mod power_off;
mod report;
mod run;
mod sdnotify;
mod service;
mod sim;
mod status;
mod supervision;

use std::process::ExitCode;

use clap::Parser;

use cli::{Cli, Command};

/// An error that is the user's: a one-line message and exit code 2.
#[derive(Debug)]
pub struct UsageError(pub String);

impl std::fmt::Display for UsageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UsageError {}

/// The log filter from the values of `TANKERINO_LOG` and `RUST_LOG`: the
/// first of them that is set, not blank and valid, else `info`.
fn log_filter(
    tankerino_log: Option<&str>,
    rust_log: Option<&str>,
) -> tracing_subscriber::EnvFilter {
    [tankerino_log, rust_log]
        .into_iter()
        .flatten()
        .filter(|d| !d.trim().is_empty())
        .find_map(|d| tracing_subscriber::EnvFilter::try_new(d).ok())
        .unwrap_or_else(|| tracing_subscriber::EnvFilter::new("info"))
}

fn init_logging(role: &str) {
    let filter = log_filter(
        std::env::var("TANKERINO_LOG").ok().as_deref(),
        std::env::var("RUST_LOG").ok().as_deref(),
    );
    use std::io::IsTerminal;
    // iceoryx2 logs through its own logger; keep it to errors.
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .compact()
        .try_init();
    tracing::debug!(role, "logging started");
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    let role = match &cli.command {
        Command::Sim(_) => "supervisor".to_string(),
        Command::Plan(_) => "plan".to_string(),
        Command::Service(s) => s.name.clone(),
        Command::Status(_) => "status".to_string(),
        Command::Run(_) => "supervisor".to_string(),
    };
    init_logging(&role);
    let result = match cli.command {
        Command::Sim(args) => sim::run(*args),
        Command::Plan(args) => plan::run(args),
        Command::Service(args) => service::run(args).map(|()| ExitCode::SUCCESS),
        Command::Status(args) => status::run(args),
        Command::Run(args) => run::run(args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            if let Some(u) = e.downcast_ref::<UsageError>() {
                eprintln!("tankerino: {u}");
                ExitCode::from(2)
            } else {
                eprintln!("tankerino: {e:#}");
                ExitCode::from(1)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::log_filter;
    use tracing_subscriber::filter::LevelFilter;

    #[test]
    fn log_filter_honours_tankerino_log_then_rust_log_then_info() {
        let level = |t, r| log_filter(t, r).max_level_hint();
        assert_eq!(level(None, None), Some(LevelFilter::INFO));
        assert_eq!(level(None, Some("warn")), Some(LevelFilter::WARN));
        assert_eq!(level(None, Some("")), Some(LevelFilter::INFO));
        assert_eq!(level(Some("error"), Some("warn")), Some(LevelFilter::ERROR));
        assert_eq!(level(Some("debug"), None), Some(LevelFilter::DEBUG));
        assert_eq!(level(Some("=bad=;"), Some("warn")), Some(LevelFilter::WARN));
    }
}
