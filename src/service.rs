//! `tankerino service NAME`: runs one service of a mission.

use anyhow::Context;
use tankerino_config::MissionConfig;

use crate::cli::ServiceArgs;
use crate::UsageError;

/// Runs the named service with the mission configuration in its data directory.
pub fn run(args: ServiceArgs) -> anyhow::Result<()> {
    let cfg = MissionConfig::load(&args.data_dir).map_err(|e| UsageError(e.to_string()))?;
    match args.name.as_str() {
        "simulator" => tankerino_simulator::service::run(&cfg),
        "serial-gateway" => tankerino_serial_gateway::service::run(&cfg),
        "localizer" => tankerino_localizer::service::run(&cfg),
        "mapper" => tankerino_mapper::service::run(&cfg),
        "planner" => tankerino_planner::service::run(&cfg),
        "web-gateway" => {
            let listen = cfg
                .listen
                .parse()
                .map_err(|_| UsageError(format!("bad listen address `{}`", cfg.listen)))?;
            tankerino_web_gateway::run(tankerino_web_gateway::WebConfig {
                listen,
                data_dir: cfg.data_dir.clone(),
                iox_config: cfg.iox_config()?,
                mode: cfg.mode.clone(),
                map_name: cfg.map.clone(),
                schedule: cfg
                    .day
                    .as_ref()
                    .map(|d| tankerino_web_gateway::ScheduleSetting {
                        configured: d.schedule.clone(),
                        path: cfg.state_file(tankerino_config::day::SCHEDULE_FILE),
                    }),
            })
        }
        "mqtt-gateway" => tankerino_mqtt_gateway::run(&cfg),
        "camera" => tankerino_camera::service::run(&cfg),
        other => Err(UsageError(format!(
            "unknown service `{other}`; one of: {}",
            tankerino_ipc_types::SERVICE_NAMES.join(", ")
        ))
        .into()),
    }
    .with_context(|| format!("service {}", args.name))
}
