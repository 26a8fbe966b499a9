//! Benchmark: how long a sample takes from one process's `Sender` to the
//! moment another process, asleep in its WaitSet, has it in hand. The
//! sender publishes a heartbeat whose `seq` carries the send time
//! (CLOCK_MONOTONIC, shared by the processes of one machine) once a
//! millisecond; the receiver is a child process of this one that waits as
//! every service does (`wake::wait` on its `Receiver`), and prints the
//! percentiles.
//!
//!   cargo run --release -p tankerino-ipc-types --example wake_latency [SAMPLES]

use std::process::Command;
use std::time::Duration;

use tankerino_ipc_types::open::{create_node, Ports};
use tankerino_ipc_types::wake::{wait, waitset};
use tankerino_ipc_types::{config_for_instance, Heartbeat};

#[allow(unsafe_code)]
fn now_ns() -> u64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the time into the timespec it is given.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &raw mut t) };
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

fn percentile(sorted: &[u64], p: f64) -> u64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn receive(instance: &str, samples: usize) -> Result<(), Box<dyn std::error::Error>> {
    let iox = config_for_instance(Some(instance))?;
    let node = create_node("latency-receiver", &iox)?;
    let rx = Ports::new(&node).heartbeats()?.receiver()?;
    let waits = waitset()?;
    let _ready = waits.attach_notification(&rx)?;
    println!("ready");
    let mut lat = Vec::with_capacity(samples);
    while lat.len() < samples {
        if !wait(&waits, Some(Duration::from_secs(10)), |_| {})? {
            break;
        }
        rx.clear_wakeups();
        while let Some(s) = rx.receive()? {
            lat.push(now_ns().saturating_sub(s.seq));
        }
    }
    lat.sort_unstable();
    println!(
        "publish to wake, {} samples: p50 {:.1} us, p99 {:.1} us, max {:.1} us",
        lat.len(),
        percentile(&lat, 0.5) as f64 / 1e3,
        percentile(&lat, 0.99) as f64 / 1e3,
        lat[lat.len() - 1] as f64 / 1e3
    );
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("--receive") {
        return receive(&args[2], args[3].parse()?);
    }
    let samples: usize = args.get(1).map_or(Ok(5_000), |s| s.parse())?;
    let instance = format!("lat{}", std::process::id());
    let iox = config_for_instance(Some(&instance))?;
    let node = create_node("latency-sender", &iox)?;
    let tx = Ports::new(&node).heartbeats()?.sender()?;
    let mut child = Command::new(std::env::current_exe()?)
        .args(["--receive", &instance, &samples.to_string()])
        .stdout(std::process::Stdio::piped())
        .spawn()?;
    let mut out = std::io::BufReader::new(child.stdout.take().expect("piped"));
    let mut line = String::new();
    std::io::BufRead::read_line(&mut out, &mut line)?;
    let waits = waitset()?;
    let tick = waits.attach_interval(Duration::from_millis(1))?;
    // A few more than asked: the receiver stops at its count.
    for _ in 0..samples + 100 {
        let mut due = false;
        wait(&waits, None, |id| due |= id.has_event_from(&tick))?;
        if due {
            tx.send_copy(Heartbeat {
                service: 0,
                pid: std::process::id(),
                seq: now_ns(),
            })?;
        }
        if child.try_wait()?.is_some() {
            break;
        }
    }
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut out, &mut rest)?;
    child.wait()?;
    print!("{rest}");
    Ok(())
}
