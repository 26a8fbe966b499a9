//! One camera frame's hop between two processes: iceoryx2 against a Unix
//! socket, measured in the same run.
//!
//! ```text
//! cargo run --release --example camera-hop [-- --frames N] [--json]
//! ```
//!
//! A 320 x 240 RGB24 frame (230 400 bytes) goes from this process (the
//! parent) to a child process (this binary again, started with the hidden
//! `--child VARIANT [INSTANCE]`). The time measured is one way, from "the
//! publisher starts writing the frame" to "the subscriber has read every
//! byte": the parent takes CLOCK_MONOTONIC (system-wide on Linux, so the two
//! processes read the same clock), puts it in the first 8 bytes of the
//! payload and writes a pattern that changes with every frame
//! (`(i + seq) as u8`) into the rest; the child sums the whole frame as
//! `u64` words (so both paths touch every byte), takes the clock again and
//! records the difference.
//!
//! - iceoryx2: the parent publishes on `Ports::camera_frames` with
//!   `SliceSender::send_with`, writing the frame straight into the loaned
//!   sample in shared memory (the timestamp is taken before the loan). The
//!   child sleeps in its WaitSet on the frames' `SliceReceiver`, clears the
//!   wake-ups and takes the samples.
//! - Unix socket: the parent writes the frame into a local buffer and sends
//!   it with `write_all` over a socket pair; the child sleeps in its
//!   WaitSet on the socket (`wake::Readable`), then `read_exact`s the frame
//!   into its buffer.
//!
//! The sender is paced: after each frame it waits for the child's one-byte
//! acknowledgement (on a socket pair for iceoryx2, back over the data
//! socket for the socket; not part of the measured time), so frames never
//! queue. Each variant first sends 100 warm-up frames, then N (default
//! 2000) measured ones in 4 blocks, the variants' blocks interleaved (ABBA)
//! so that noise of the machine hits both alike. Each child prints its
//! latencies and the sum of its checksums on stdout as one JSON line at the
//! end; the parent checks the checksums against what it sent and prints
//! p50, p90, p99 and max per variant and the ratios socket / iceoryx2 (or,
//! with `--json`, one JSON object).
//!
//! The iceoryx2 services live under a per-run instance name, so runs never
//! collide with a mission or with each other; its files vanish when the
//! last node is dropped.

use std::io::{self, Read, Write};
use std::net::Shutdown;
use std::os::fd::{AsFd, OwnedFd};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};
use tankerino_ipc_types::channel::SliceSender;
use tankerino_ipc_types::open::create_node;
use tankerino_ipc_types::wake::{wait, waitset, Readable};
use tankerino_ipc_types::{config_for_instance, frame_format, FrameHeader, Ports, MAX_FRAME_BYTES};

/// Frame width, pixels.
const WIDTH: u32 = 320;
/// Frame height, pixels.
const HEIGHT: u32 = 240;
/// Bytes of one RGB24 frame.
const FRAME_BYTES: usize = WIDTH as usize * HEIGHT as usize * 3;
const _: () = assert!(FRAME_BYTES <= MAX_FRAME_BYTES && FRAME_BYTES >= 8);
/// Frames each variant sends before the measured ones.
const WARMUP: usize = 100;
/// Measured frames per variant unless `--frames` says otherwise.
const DEFAULT_FRAMES: usize = 2000;
/// Blocks each variant's measured frames are split into, interleaved.
const BLOCKS: usize = 4;
/// How long the parent waits for a child's readiness or acknowledgement.
const REPLY_TIMEOUT: Duration = Duration::from_secs(30);
/// The byte a child sends once it is ready to receive.
const READY: u8 = b'R';
/// The byte a child sends for each frame it has read.
const ACK: u8 = b'A';

const USAGE: &str = "\
usage: camera-hop [--frames N] [--json]

Measures a 320 x 240 RGB24 camera frame's one-way hop between two
processes, iceoryx2 (zero-copy) against a Unix socket, in one run.

  --frames N   measured frames per variant (default 2000), after 100 warm-up
  --json       print one JSON object instead of the table";

/// The two ways a frame travels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Variant {
    /// iceoryx2 publish-subscribe with a zero-copy loan.
    Iceoryx2,
    /// A Unix stream socket (socket pair), `write_all` / `read_exact`.
    Socket,
}

impl Variant {
    /// The name on the command line and in the output.
    fn name(self) -> &'static str {
        match self {
            Variant::Iceoryx2 => "iceoryx2",
            Variant::Socket => "socket",
        }
    }

    /// The variant named `s`.
    fn parse(s: &str) -> Result<Self> {
        match s {
            "iceoryx2" => Ok(Variant::Iceoryx2),
            "socket" => Ok(Variant::Socket),
            other => bail!("unknown variant `{other}` (iceoryx2 or socket)"),
        }
    }
}

/// What the command line asks for.
#[derive(Debug, PartialEq, Eq)]
enum Mode {
    /// Print the usage.
    Help,
    /// Run the benchmark.
    Parent {
        /// Measured frames per variant.
        frames: usize,
        /// One JSON object instead of the table.
        json: bool,
    },
    /// Be the receiving process of one variant (started by the parent).
    Child {
        /// Which variant.
        variant: Variant,
        /// The iceoryx2 instance name (iceoryx2 only).
        instance: Option<String>,
    },
}

/// Reads the command line (without the program name).
fn parse_args(mut args: impl Iterator<Item = String>) -> Result<Mode> {
    let mut frames = DEFAULT_FRAMES;
    let mut json = false;
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "-h" | "--help" => return Ok(Mode::Help),
            "--json" => json = true,
            "--frames" => {
                let value = args.next().context("--frames needs a number")?;
                frames = value
                    .parse()
                    .ok()
                    .filter(|&n: &usize| n > 0)
                    .with_context(|| {
                        format!("--frames takes a positive whole number, not `{value}`")
                    })?;
            }
            "--child" => {
                let variant = Variant::parse(&args.next().context("--child needs a variant")?)?;
                let instance = args.next();
                if variant == Variant::Iceoryx2 && instance.is_none() {
                    bail!("--child iceoryx2 needs the iceoryx2 instance name");
                }
                if let Some(extra) = args.next() {
                    bail!("unexpected argument `{extra}` after --child");
                }
                return Ok(Mode::Child { variant, instance });
            }
            other => bail!("unknown argument `{other}`\n\n{USAGE}"),
        }
    }
    Ok(Mode::Parent { frames, json })
}

fn main() -> ExitCode {
    // iceoryx2 logs through its own logger; keep it to errors.
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let result = parse_args(std::env::args().skip(1)).and_then(|mode| match mode {
        Mode::Help => {
            println!("{USAGE}");
            Ok(())
        }
        Mode::Parent { frames, json } => run_parent(frames, json),
        Mode::Child { variant, instance } => run_child(variant, instance.as_deref())
            .with_context(|| format!("child process ({})", variant.name())),
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("camera-hop: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// CLOCK_MONOTONIC in nanoseconds: one clock for every process of the
/// machine, so a time taken in one process can be compared in another.
#[allow(unsafe_code)]
fn monotonic_ns() -> Result<u64> {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable `timespec` for the whole call, and
    // clock_gettime writes nothing else.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &raw mut ts) };
    if rc != 0 {
        return Err(io::Error::last_os_error()).context("reading CLOCK_MONOTONIC");
    }
    let secs = u64::try_from(ts.tv_sec).context("negative CLOCK_MONOTONIC")?;
    let nanos = u64::try_from(ts.tv_nsec).context("negative CLOCK_MONOTONIC")?;
    Ok(secs * 1_000_000_000 + nanos)
}

/// Bytes of the pattern a frame is copied from, in pieces of
/// [`PIECE`]: the pattern repeats every 256 bytes, so a frame is written
/// at the speed of a copy (as a camera's capture or a renderer would),
/// not of a loop over its bytes.
const PIECE: usize = 8192;

/// `k as u8` for every `k`: a piece of the pattern starts anywhere in its
/// first 256 bytes.
static TEMPLATE: [u8; PIECE + 256] = template();

/// The bytes of [`TEMPLATE`].
const fn template() -> [u8; PIECE + 256] {
    let mut t = [0u8; PIECE + 256];
    let mut k = 0;
    while k < t.len() {
        t[k] = k as u8;
        k += 1;
    }
    t
}

/// Writes frame `seq`: the send time `t_send` in the first 8 bytes, then
/// the pattern `(i + seq) as u8` for byte `i`.
fn fill_frame(buf: &mut [u8], seq: u64, t_send: u64) {
    let (time, pixels) = buf.split_at_mut(8);
    time.copy_from_slice(&t_send.to_ne_bytes());
    // Each piece starts at a multiple of PIECE (itself one of 256) past
    // byte 8, where the pattern is `(8 + seq) as u8`.
    let start = (8 + seq % 256) as usize % 256;
    for piece in pixels.chunks_mut(PIECE) {
        piece.copy_from_slice(&TEMPLATE[start..start + piece.len()]);
    }
}

/// The frame's checksum: the wrapping sum of its native-endian `u64` words
/// (and of the bytes of a tail shorter than a word).
fn checksum(buf: &[u8]) -> u64 {
    let mut words = buf.chunks_exact(8);
    let mut sum = 0u64;
    for w in &mut words {
        let mut word = [0u8; 8];
        word.copy_from_slice(w);
        sum = sum.wrapping_add(u64::from_ne_bytes(word));
    }
    for &b in words.remainder() {
        sum = sum.wrapping_add(u64::from(b));
    }
    sum
}

/// The send time a frame carries in its first 8 bytes.
fn send_time(frame: &[u8]) -> u64 {
    let mut word = [0u8; 8];
    word.copy_from_slice(&frame[..8]);
    u64::from_ne_bytes(word)
}

/// The checksums of the frames' patterns without their time word, by
/// `seq % 256` (the pattern repeats): a frame's checksum is its send time
/// plus the entry of its `seq`, so the parent checks the child's sums
/// without touching the frames again.
fn pattern_sums() -> Vec<u64> {
    let mut buf = vec![0u8; FRAME_BYTES];
    (0..256)
        .map(|seq| {
            fill_frame(&mut buf, seq, 0);
            checksum(&buf)
        })
        .collect()
}

/// What a child reports at the end, as one JSON line on its stdout.
#[derive(Debug, Serialize, Deserialize)]
struct ChildReport {
    /// The variant's name.
    variant: String,
    /// Wrapping sum of the checksums of every frame it read.
    checksum: u64,
    /// One-way latency of each frame in the order they came, nanoseconds
    /// (the warm-up frames first).
    latency_ns: Vec<u64>,
}

// ---------------------------------------------------------------- child --

/// The socket the parent passed as this process's stdin.
fn stdin_socket() -> Result<UnixStream> {
    let fd: OwnedFd = io::stdin()
        .as_fd()
        .try_clone_to_owned()
        .context("duplicating stdin")?;
    let stream = UnixStream::from(fd);
    stream
        .local_addr()
        .context("stdin is not a socket: --child is only for camera-hop's own children")?;
    Ok(stream)
}

/// What a child has read so far.
struct Record {
    /// The variant's name.
    variant: Variant,
    /// Sum of the frames' checksums.
    checksum: u64,
    /// Latency of each frame, nanoseconds.
    latency_ns: Vec<u64>,
}

impl Record {
    /// An empty record of `variant`.
    fn new(variant: Variant) -> Self {
        Self {
            variant,
            checksum: 0,
            latency_ns: Vec::with_capacity(WARMUP + DEFAULT_FRAMES),
        }
    }

    /// Sums `frame`, then takes the time: the frame is read.
    fn read(&mut self, frame: &[u8]) -> Result<()> {
        ensure!(
            frame.len() == FRAME_BYTES,
            "frame of {} bytes, expected {FRAME_BYTES}",
            frame.len()
        );
        let sum = checksum(frame);
        let now = monotonic_ns()?;
        let sent = send_time(frame);
        ensure!(
            now >= sent,
            "frame sent at {sent} ns came at {now} ns, before"
        );
        self.checksum = self.checksum.wrapping_add(sum);
        self.latency_ns.push(now - sent);
        Ok(())
    }

    /// Prints the report on stdout as one JSON line.
    fn report(self) -> Result<()> {
        let report = ChildReport {
            variant: self.variant.name().into(),
            checksum: self.checksum,
            latency_ns: self.latency_ns,
        };
        let line = serde_json::to_string(&report).context("encoding the report")?;
        let mut out = io::stdout().lock();
        writeln!(out, "{line}")
            .and_then(|()| out.flush())
            .context("writing the report")
    }
}

/// The receiving process of `variant`.
fn run_child(variant: Variant, instance: Option<&str>) -> Result<()> {
    let socket = stdin_socket()?;
    match variant {
        Variant::Iceoryx2 => {
            let instance = instance.context("no iceoryx2 instance name")?;
            child_iceoryx2(socket, instance)
        }
        Variant::Socket => child_socket(socket),
    }
}

/// Receives frames on the iceoryx2 topic, acknowledging each on `ctl`,
/// until the parent closes `ctl`.
fn child_iceoryx2(mut ctl: UnixStream, instance: &str) -> Result<()> {
    let config = config_for_instance(Some(instance))?;
    let node = create_node("camera-hop-child", &config)?;
    let ports = Ports::new(&node);
    let frames = ports.camera_frames()?.receiver()?;
    let waits = waitset()?;
    let _frames_attached = waits
        .attach_notification(&frames)
        .context("attaching the frames to the WaitSet")?;
    let ctl_fd = Readable::of(&ctl)?;
    let ctl_attached = waits
        .attach_notification(&ctl_fd)
        .context("attaching the control socket to the WaitSet")?;
    let mut record = Record::new(Variant::Iceoryx2);
    let mut seq = 0u64;
    ctl.write_all(&[READY])
        .context("telling the parent it is ready")?;
    loop {
        let mut from_parent = false;
        let go_on = wait(&waits, None, |id| {
            from_parent |= id.has_event_from(&ctl_attached);
        })?;
        ensure!(go_on, "interrupted");
        frames.clear_wakeups();
        while let Some(sample) = frames.receive().context("receiving a frame")? {
            let header = sample.user_header();
            ensure!(
                header.seq == seq,
                "frame {} came, expected frame {seq}",
                header.seq
            );
            ensure!(
                header.width == WIDTH
                    && header.height == HEIGHT
                    && header.format == frame_format::RGB24,
                "frame {seq} is not {WIDTH} x {HEIGHT} RGB24: {header:?}"
            );
            record.read(sample.payload())?;
            drop(sample);
            seq += 1;
            ctl.write_all(&[ACK])
                .with_context(|| format!("acknowledging frame {}", seq - 1))?;
        }
        if from_parent {
            // The parent only ever closes its end: the run is over.
            let mut byte = [0u8; 1];
            let n = ctl.read(&mut byte).context("reading the control socket")?;
            ensure!(n == 0, "unexpected byte {} from the parent", byte[0]);
            break;
        }
    }
    record.report()
}

/// Receives frames on `stream`, acknowledging each on it, until the
/// parent closes its end.
fn child_socket(mut stream: UnixStream) -> Result<()> {
    let waits = waitset()?;
    let readable = Readable::of(&stream)?;
    let _attached = waits
        .attach_notification(&readable)
        .context("attaching the socket to the WaitSet")?;
    let mut record = Record::new(Variant::Socket);
    let mut buf = vec![0u8; FRAME_BYTES];
    let mut seq = 0u64;
    stream
        .write_all(&[READY])
        .context("telling the parent it is ready")?;
    loop {
        ensure!(wait(&waits, None, |_| {})?, "interrupted");
        // The socket is readable: the frame's first bytes, or the end.
        let n = loop {
            match stream.read(&mut buf) {
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                other => break other.context("reading a frame")?,
            }
        };
        if n == 0 {
            break;
        }
        stream
            .read_exact(&mut buf[n..])
            .with_context(|| format!("reading the rest of frame {seq}"))?;
        record.read(&buf)?;
        stream
            .write_all(&[ACK])
            .with_context(|| format!("acknowledging frame {seq}"))?;
        seq += 1;
    }
    record.report()
}

// --------------------------------------------------------------- parent --

/// A child process of the parent; killed (it is ours) if it is dropped
/// before it ended by itself.
struct ChildProc {
    /// Which variant it receives.
    variant: Variant,
    /// The process, until it was waited for.
    child: Option<Child>,
}

impl ChildProc {
    /// Starts `exe --child VARIANT [INSTANCE]` with `socket` as its stdin
    /// and its stdout piped for the report, and waits until it is ready
    /// (it says so on `ours`, the other end of `socket`).
    fn spawn(
        exe: &Path,
        variant: Variant,
        instance: Option<&str>,
        socket: UnixStream,
        ours: &mut UnixStream,
    ) -> Result<Self> {
        let mut cmd = Command::new(exe);
        cmd.arg("--child").arg(variant.name());
        if let Some(instance) = instance {
            cmd.arg(instance);
        }
        let child = cmd
            .stdin(Stdio::from(OwnedFd::from(socket)))
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .with_context(|| format!("starting {} --child {}", exe.display(), variant.name()))?;
        // `cmd` goes now, and with it this process's copy of the child's
        // end: if the child dies, our end reads as closed.
        drop(cmd);
        let me = Self {
            variant,
            child: Some(child),
        };
        let byte = me.reply(ours, "readiness")?;
        ensure!(
            byte == READY,
            "the {} child sent {byte} instead of being ready",
            variant.name()
        );
        Ok(me)
    }

    /// Reads the child's next byte from `ours`, `what` it answers.
    fn reply(&self, ours: &mut UnixStream, what: &str) -> Result<u8> {
        let name = self.variant.name();
        let mut byte = [0u8; 1];
        match ours.read_exact(&mut byte) {
            Ok(()) => Ok(byte[0]),
            Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => {
                bail!("the {name} child ended before its {what} (see its message above)")
            }
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) =>
            {
                bail!("the {name} child sent no {what} within {REPLY_TIMEOUT:?}")
            }
            Err(e) => Err(e).with_context(|| format!("waiting for the {name} child's {what}")),
        }
    }

    /// Waits until the child has ended (the parent has closed its
    /// sockets) and reads its report.
    fn finish(mut self) -> Result<ChildReport> {
        let name = self.variant.name();
        let child = self.child.take().context("child already finished")?;
        let out = child
            .wait_with_output()
            .with_context(|| format!("waiting for the {name} child"))?;
        ensure!(
            out.status.success(),
            "the {name} child failed ({}; see its message above)",
            out.status
        );
        let text = String::from_utf8(out.stdout)
            .with_context(|| format!("the {name} child's report is not text"))?;
        let line = text
            .lines()
            .last()
            .with_context(|| format!("the {name} child printed no report"))?;
        let report: ChildReport = serde_json::from_str(line)
            .with_context(|| format!("reading the {name} child's report"))?;
        ensure!(
            report.variant == name,
            "the {name} child reported as `{}`",
            report.variant
        );
        Ok(report)
    }
}

impl Drop for ChildProc {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// A connected socket pair: the parent's end, with the reply timeout set,
/// and the child's.
fn socket_pair(what: &str) -> Result<(UnixStream, UnixStream)> {
    let (ours, theirs) = UnixStream::pair().with_context(|| format!("creating the {what}"))?;
    ours.set_read_timeout(Some(REPLY_TIMEOUT))
        .with_context(|| format!("setting the {what}'s timeout"))?;
    Ok((ours, theirs))
}

/// What the sending side of one variant keeps: its child, what it sent,
/// and its own timings.
struct Hop {
    /// The receiving process.
    child: ChildProc,
    /// The socket to the child: acknowledgements (and, for the socket
    /// variant, the frames).
    stream: UnixStream,
    /// The iceoryx2 publisher (iceoryx2 only).
    sender: Option<SliceSender<u8, FrameHeader>>,
    /// The frame buffer (socket only).
    buf: Vec<u8>,
    /// The next frame's number.
    seq: u64,
    /// The sum of the checksums of the frames sent.
    checksum: u64,
    /// Time to write the frame's pattern, nanoseconds, per frame.
    fill_ns: Vec<u64>,
    /// Time from the send time until the fill started (the iceoryx2 loan,
    /// which `send_with` fills with zeros first), nanoseconds, per frame.
    loan_ns: Vec<u64>,
}

impl Hop {
    /// Starts the child of the iceoryx2 variant, which publishes with
    /// `sender` under `instance`.
    fn iceoryx2(exe: &Path, instance: &str, sender: SliceSender<u8, FrameHeader>) -> Result<Self> {
        let (mut stream, theirs) = socket_pair("iceoryx2 variant's control socket")?;
        let child = ChildProc::spawn(exe, Variant::Iceoryx2, Some(instance), theirs, &mut stream)?;
        Ok(Self::new(child, stream, Some(sender)))
    }

    /// Starts the child of the socket variant.
    fn socket(exe: &Path) -> Result<Self> {
        let (mut stream, theirs) = socket_pair("socket variant's socket")?;
        let child = ChildProc::spawn(exe, Variant::Socket, None, theirs, &mut stream)?;
        Ok(Self::new(child, stream, None))
    }

    /// A hop to the ready `child`.
    fn new(
        child: ChildProc,
        stream: UnixStream,
        sender: Option<SliceSender<u8, FrameHeader>>,
    ) -> Self {
        Self {
            child,
            stream,
            buf: if sender.is_some() {
                Vec::new()
            } else {
                vec![0u8; FRAME_BYTES]
            },
            sender,
            seq: 0,
            checksum: 0,
            fill_ns: Vec::with_capacity(WARMUP + DEFAULT_FRAMES),
            loan_ns: Vec::with_capacity(WARMUP + DEFAULT_FRAMES),
        }
    }

    /// Sends `count` frames, each once the child acknowledged the one
    /// before.
    fn send(&mut self, count: usize, pattern: &[u64]) -> Result<()> {
        for _ in 0..count {
            self.send_one(pattern)?;
        }
        Ok(())
    }

    /// Sends the next frame and waits for its acknowledgement.
    fn send_one(&mut self, pattern: &[u64]) -> Result<()> {
        let seq = self.seq;
        let t_send = monotonic_ns()?;
        let started = Instant::now();
        if let Some(sender) = &self.sender {
            let header = FrameHeader {
                seq,
                device_time_ms: 0,
                epoch: 0,
                width: WIDTH,
                height: HEIGHT,
                format: frame_format::RGB24,
            };
            let mut loaned = Duration::ZERO;
            let mut filled = Duration::ZERO;
            sender
                .send_with(header, FRAME_BYTES, |buf| {
                    loaned = started.elapsed();
                    fill_frame(buf, seq, t_send);
                    filled = started.elapsed() - loaned;
                })
                .with_context(|| format!("publishing frame {seq}"))?;
            self.loan_ns.push(nanos(loaned));
            self.fill_ns.push(nanos(filled));
        } else {
            fill_frame(&mut self.buf, seq, t_send);
            self.fill_ns.push(nanos(started.elapsed()));
            self.stream.write_all(&self.buf).with_context(|| {
                format!("writing frame {seq} to the socket (did the socket child end? see above)")
            })?;
        }
        let byte = self.child.reply(&mut self.stream, "acknowledgement")?;
        ensure!(
            byte == ACK,
            "the {} child sent {byte} instead of an acknowledgement",
            self.child.variant.name()
        );
        self.checksum = self
            .checksum
            .wrapping_add(t_send.wrapping_add(pattern[(seq % 256) as usize]));
        self.seq += 1;
        Ok(())
    }

    /// Ends the child (closing our end of its socket), reads its report,
    /// checks it against what was sent, and returns the measured frames'
    /// latencies (without the warm-up), with the parent's own timings.
    fn finish(self) -> Result<Measured> {
        let Hop {
            child,
            stream,
            sender,
            seq,
            checksum,
            fill_ns,
            loan_ns,
            ..
        } = self;
        let variant = child.variant;
        let name = variant.name();
        stream
            .shutdown(Shutdown::Write)
            .with_context(|| format!("closing the {name} child's socket"))?;
        let report = child.finish()?;
        drop((stream, sender));
        let sent = usize::try_from(seq).context("frame count")?;
        ensure!(
            report.latency_ns.len() == sent,
            "the {name} child read {} frames of {sent} sent",
            report.latency_ns.len()
        );
        ensure!(
            report.checksum == checksum,
            "the {name} child's checksum {:#x} is not the {checksum:#x} of the frames sent",
            report.checksum
        );
        Ok(Measured {
            variant,
            latency_ns: report.latency_ns[WARMUP..].to_vec(),
            fill_ns: fill_ns[WARMUP..].to_vec(),
            loan_ns: loan_ns.get(WARMUP..).unwrap_or_default().to_vec(),
        })
    }
}

/// A duration in whole nanoseconds.
fn nanos(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

/// The measured frames of one variant.
struct Measured {
    /// Which variant.
    variant: Variant,
    /// One-way latency of each frame, nanoseconds (the child's).
    latency_ns: Vec<u64>,
    /// Time the parent spent writing each frame's pattern, nanoseconds.
    fill_ns: Vec<u64>,
    /// Time of each iceoryx2 loan, nanoseconds (empty for the socket).
    loan_ns: Vec<u64>,
}

/// Percentiles of a set of durations, microseconds.
#[derive(Debug, Clone, Copy, Serialize)]
struct Stats {
    /// How many.
    frames: usize,
    /// Median.
    p50_us: f64,
    /// 90th percentile.
    p90_us: f64,
    /// 99th percentile.
    p99_us: f64,
    /// Largest.
    max_us: f64,
    /// Mean.
    mean_us: f64,
}

impl Stats {
    /// The statistics of `ns` (nearest-rank percentiles); `None` if empty.
    fn of(ns: &[u64]) -> Option<Self> {
        let mut sorted = ns.to_vec();
        sorted.sort_unstable();
        let n = sorted.len();
        let max = *sorted.last()?;
        let rank = |p: f64| {
            let i = (p * n as f64).ceil() as usize;
            sorted[i.clamp(1, n) - 1] as f64 / 1e3
        };
        let total: u128 = sorted.iter().map(|&x| u128::from(x)).sum();
        Some(Self {
            frames: n,
            p50_us: rank(0.50),
            p90_us: rank(0.90),
            p99_us: rank(0.99),
            max_us: max as f64 / 1e3,
            mean_us: total as f64 / n as f64 / 1e3,
        })
    }
}

/// How many of `frames` block `block` of [`BLOCKS`] sends.
fn block_len(frames: usize, block: usize) -> usize {
    frames / BLOCKS + usize::from(block < frames % BLOCKS)
}

/// Runs both variants against their children and prints the results.
fn run_parent(frames: usize, json: bool) -> Result<()> {
    let exe = std::env::current_exe().context("finding this program to start its children")?;
    let instance = format!("camhop{}", std::process::id());
    let config = config_for_instance(Some(&instance))?;
    let node = create_node("camera-hop", &config)?;
    let ports = Ports::new(&node);
    let sender = ports.camera_frames()?.sender(FRAME_BYTES)?;
    let pattern = pattern_sums();

    let mut iox = Hop::iceoryx2(&exe, &instance, sender)?;
    let mut sock = Hop::socket(&exe)?;
    iox.send(WARMUP, &pattern).context("iceoryx2 warm-up")?;
    sock.send(WARMUP, &pattern).context("socket warm-up")?;
    for block in 0..BLOCKS {
        let count = block_len(frames, block);
        // ABBA: each variant goes first in half of the blocks.
        let order: [&mut Hop; 2] = if block % 2 == 0 {
            [&mut iox, &mut sock]
        } else {
            [&mut sock, &mut iox]
        };
        for hop in order {
            let name = hop.child.variant.name();
            hop.send(count, &pattern)
                .with_context(|| format!("{name}, block {}", block + 1))?;
        }
    }
    let iox = iox.finish()?;
    let sock = sock.finish()?;
    drop(node);
    print_results(frames, json, &iox, &sock)
}

/// Prints the table, or with `json` one JSON object.
fn print_results(frames: usize, json: bool, iox: &Measured, sock: &Measured) -> Result<()> {
    let stats =
        |ns: &[u64], what: &str| Stats::of(ns).with_context(|| format!("no {what} measured"));
    let iox_lat = stats(&iox.latency_ns, "iceoryx2 latencies")?;
    let sock_lat = stats(&sock.latency_ns, "socket latencies")?;
    let iox_fill = stats(&iox.fill_ns, "iceoryx2 fills")?;
    let sock_fill = stats(&sock.fill_ns, "socket fills")?;
    let iox_loan = stats(&iox.loan_ns, "iceoryx2 loans")?;
    let ratio_p50 = sock_lat.p50_us / iox_lat.p50_us;
    let ratio_p99 = sock_lat.p99_us / iox_lat.p99_us;
    if json {
        let value = serde_json::json!({
            "width": WIDTH,
            "height": HEIGHT,
            "frame_bytes": FRAME_BYTES,
            "frames": frames,
            "warmup": WARMUP,
            "blocks": BLOCKS,
            "iceoryx2": iox_lat,
            "socket": sock_lat,
            "ratio_p50": ratio_p50,
            "ratio_p99": ratio_p99,
            "parent": {
                "iceoryx2_loan": iox_loan,
                "iceoryx2_fill": iox_fill,
                "socket_fill": sock_fill,
            },
        });
        println!("{value}");
        return Ok(());
    }
    println!(
        "camera frame hop, {WIDTH} x {HEIGHT} RGB24 ({FRAME_BYTES} bytes), one way between two \
         processes\n{frames} frames per variant after {WARMUP} warm-up, in {BLOCKS} interleaved blocks"
    );
    println!();
    println!(
        "{:<10} {:>7} {:>9} {:>9} {:>9} {:>9}",
        "variant", "frames", "p50 µs", "p90 µs", "p99 µs", "max µs"
    );
    for (m, s) in [(iox, iox_lat), (sock, sock_lat)] {
        println!(
            "{:<10} {:>7} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
            m.variant.name(),
            s.frames,
            s.p50_us,
            s.p90_us,
            s.p99_us,
            s.max_us
        );
    }
    println!();
    println!("socket / iceoryx2: p50 {ratio_p50:.2}x, p99 {ratio_p99:.2}x");
    println!(
        "in the parent (p50): writing the pattern {:.1} µs (iceoryx2, into the loan) / {:.1} µs \
         (socket, into its buffer); the iceoryx2 loan before it {:.1} µs",
        iox_fill.p50_us, sock_fill.p50_us, iox_loan.p50_us
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frames_checksum_is_its_time_plus_its_patterns_sum() {
        let pattern = pattern_sums();
        let mut buf = vec![0u8; FRAME_BYTES];
        for seq in [0u64, 1, 255, 256, 1000] {
            fill_frame(&mut buf, seq, 123_456_789);
            assert_eq!(send_time(&buf), 123_456_789);
            assert_eq!(
                checksum(&buf),
                123_456_789u64.wrapping_add(pattern[(seq % 256) as usize])
            );
        }
    }

    #[test]
    fn a_frame_holds_its_time_then_the_pattern_of_its_number() {
        let mut buf = vec![0u8; FRAME_BYTES];
        for seq in [0u64, 1, 7, 255, 256, 100_001] {
            fill_frame(&mut buf, seq, 42);
            assert_eq!(send_time(&buf), 42);
            for (i, &b) in buf.iter().enumerate().skip(8) {
                assert_eq!(
                    b,
                    (i as u64).wrapping_add(seq) as u8,
                    "byte {i} of frame {seq}"
                );
            }
        }
    }

    #[test]
    fn arguments() {
        let parse = |s: &str| parse_args(s.split_whitespace().map(String::from));
        assert_eq!(
            parse("").unwrap(),
            Mode::Parent {
                frames: DEFAULT_FRAMES,
                json: false
            }
        );
        assert_eq!(
            parse("--frames 8 --json").unwrap(),
            Mode::Parent {
                frames: 8,
                json: true
            }
        );
        assert!(parse("--frames 0").is_err());
        assert!(parse("--frames x").is_err());
        assert!(parse("--frames").is_err());
        assert!(parse("--bogus").is_err());
        assert!(parse("--child iceoryx2").is_err());
        assert!(parse("--child tcp x").is_err());
        assert_eq!(
            parse("--child socket").unwrap(),
            Mode::Child {
                variant: Variant::Socket,
                instance: None
            }
        );
    }

    #[test]
    fn blocks_share_the_frames() {
        for frames in [1, 3, 4, 2000, 2003] {
            let total: usize = (0..BLOCKS).map(|b| block_len(frames, b)).sum();
            assert_eq!(total, frames);
        }
    }
}
