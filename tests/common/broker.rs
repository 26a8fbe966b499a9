//! A real MQTT broker for tests and the MQTT benchmark: Debian's mosquitto
//! on a free loopback port, with a password file and an ACL of its own in
//! a temporary folder (anonymous clients refused; a mower user may write
//! only its own topics), and a client that records what it hears.

#![allow(dead_code)]

use std::collections::HashMap;
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use rumqttc::{Client, Event, MqttOptions, Packet, QoS};

/// The Home Assistant side's user, which may read and write everything.
pub const HA_USER: &str = "homeassistant";
/// Its password.
pub const HA_PASSWORD: &str = "ha-secret";

/// A running mosquitto; killed and its folder removed on drop.
pub struct Broker {
    /// The loopback port it listens on.
    pub port: u16,
    /// With TLS, the port of its TLS listener (a certificate for
    /// `localhost` signed by the CA in [`Broker::ca_file`]).
    pub tls_port: Option<u16>,
    dir: tempfile::TempDir,
    child: Option<Child>,
}

impl Broker {
    /// Starts mosquitto with a user for each of `mowers` (the password is
    /// the user's name followed by `-pw`) and [`HA_USER`].
    pub fn start(mowers: &[&str]) -> Self {
        Self::start_with(mowers, false)
    }

    /// As [`Broker::start`], with a second listener, TLS, whose
    /// certificate a CA of the test's own signs (made by `openssl`).
    pub fn start_with_tls(mowers: &[&str]) -> Self {
        Self::start_with(mowers, true)
    }

    fn start_with(mowers: &[&str], tls: bool) -> Self {
        let dir = tempfile::Builder::new()
            .prefix("tankerino-mosquitto")
            .tempdir()
            .expect("a temporary folder");
        let path = |f: &str| dir.path().join(f);
        let passwd = path("passwd");
        let users = mowers
            .iter()
            .map(|m| (m.to_string(), password(m)))
            .chain([(HA_USER.to_string(), HA_PASSWORD.to_string())]);
        for (i, (user, pw)) in users.enumerate() {
            let mut c = Command::new("mosquitto_passwd");
            if i == 0 {
                c.arg("-c");
            }
            let out = c
                .arg("-b")
                .arg(&passwd)
                .arg(&user)
                .arg(&pw)
                .output()
                .expect("mosquitto_passwd runs (Debian package mosquitto)");
            assert!(out.status.success(), "mosquitto_passwd: {out:?}");
        }
        // Home Assistant reads and writes everything; a mower its own
        // topics and its own discovery configs only.
        std::fs::write(
            path("acl"),
            format!(
                "user {HA_USER}\ntopic readwrite #\n\n\
                 pattern readwrite tankerino/%u/#\n\
                 pattern write homeassistant/+/%u/#\n"
            ),
        )
        .unwrap();
        let port = free_port();
        let mut conf = format!(
            "per_listener_settings false\nallow_anonymous false\npassword_file {}\nacl_file {}\npersistence false\nlistener {port} 127.0.0.1\n",
            passwd.display(),
            path("acl").display()
        );
        let tls_port = tls.then(|| {
            make_certificates(dir.path());
            let tls_port = free_port();
            conf.push_str(&format!(
                "listener {tls_port} 127.0.0.1\ncafile {}\ncertfile {}\nkeyfile {}\n",
                path("ca.pem").display(),
                path("server.pem").display(),
                path("server.key").display()
            ));
            tls_port
        });
        std::fs::write(path("mosquitto.conf"), conf).unwrap();
        readable_by_mosquitto(dir.path());
        let mut broker = Self {
            port,
            tls_port,
            dir,
            child: None,
        };
        broker.launch();
        broker
    }

    /// The URL a mower connects with.
    pub fn url(&self, mower: &str) -> String {
        format!("mqtt://{mower}:{}@127.0.0.1:{}", password(mower), self.port)
    }

    /// The TLS URL a mower connects with (the broker started with TLS).
    pub fn tls_url(&self, mower: &str) -> String {
        let port = self.tls_port.expect("the broker was started with TLS");
        format!("mqtts://{mower}:{}@localhost:{port}", password(mower))
    }

    /// The CA that signed the TLS listener's certificate.
    pub fn ca_file(&self) -> PathBuf {
        self.dir.path().join("ca.pem")
    }

    /// Kills the broker (SIGKILL) and starts it again on the same port;
    /// without persistence it comes back empty: no retained message.
    pub fn restart(&mut self) {
        self.kill();
        self.launch();
    }

    fn launch(&mut self) {
        let log = std::fs::File::create(self.dir.path().join("mosquitto.log")).unwrap();
        // Debian installs it in /usr/sbin, which a user's PATH may lack.
        let exe = ["/usr/sbin/mosquitto", "/usr/bin/mosquitto"]
            .into_iter()
            .find(|p| Path::new(p).exists())
            .unwrap_or("mosquitto");
        let child = Command::new(exe)
            .arg("-c")
            .arg(self.dir.path().join("mosquitto.conf"))
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .expect("mosquitto starts (Debian package mosquitto)");
        self.child = Some(child);
        let deadline = Instant::now() + Duration::from_secs(20);
        for port in [Some(self.port), self.tls_port].into_iter().flatten() {
            while TcpStream::connect(("127.0.0.1", port)).is_err() {
                assert!(
                    Instant::now() < deadline,
                    "mosquitto did not listen: {}",
                    self.log()
                );
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    }

    fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// What mosquitto logged.
    pub fn log(&self) -> String {
        std::fs::read_to_string(self.dir.path().join("mosquitto.log")).unwrap_or_default()
    }

    /// A client of `user` (`password` given) subscribed to `topics`.
    pub fn client(&self, user: &str, password: &str, topics: &[&str]) -> Listener {
        Listener::connect(self.port, Some((user, password)), topics)
    }
}

impl Drop for Broker {
    fn drop(&mut self) {
        self.kill();
    }
}

/// A mower user's password.
pub fn password(mower: &str) -> String {
    format!("{mower}-pw")
}

/// A port nobody listens on now.
pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// A CA and a server certificate for `localhost` and 127.0.0.1 that it
/// signs, in `dir` (`ca.pem`, `server.pem`, `server.key`), by `openssl`.
fn make_certificates(dir: &Path) {
    let run = |args: &[&str]| {
        let out = Command::new("openssl")
            .args(args)
            .current_dir(dir)
            .output()
            .expect("openssl runs (Debian package openssl)");
        assert!(out.status.success(), "openssl {args:?}: {out:?}");
    };
    let ec = [
        "-newkey",
        "ec",
        "-pkeyopt",
        "ec_paramgen_curve:prime256v1",
        "-nodes",
    ];
    let ca = [
        "-keyout",
        "ca.key",
        "-out",
        "ca.pem",
        "-days",
        "2",
        "-subj",
        "/CN=Tankerino test CA",
        "-addext",
        "basicConstraints=critical,CA:TRUE",
        "-addext",
        "keyUsage=critical,keyCertSign,cRLSign",
    ];
    run(&[&["req", "-x509"][..], &ec, &ca].concat());
    let csr = [
        "-keyout",
        "server.key",
        "-out",
        "server.csr",
        "-subj",
        "/CN=localhost",
    ];
    run(&[&["req"][..], &ec, &csr].concat());
    std::fs::write(
        dir.join("server.ext"),
        "subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\nkeyUsage=digitalSignature,keyEncipherment\nextendedKeyUsage=serverAuth\n",
    )
    .unwrap();
    run(&[
        "x509",
        "-req",
        "-in",
        "server.csr",
        "-CA",
        "ca.pem",
        "-CAkey",
        "ca.key",
        "-CAcreateserial",
        "-out",
        "server.pem",
        "-days",
        "2",
        "-extfile",
        "server.ext",
    ]);
}

/// Started as root, mosquitto drops to its own user, which must reach the
/// folder and read the password file, the ACL and the TLS files.
fn readable_by_mosquitto(dir: &Path) {
    use std::os::unix::fs::PermissionsExt;
    let _ = std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o755));
    for f in [
        "passwd",
        "acl",
        "mosquitto.conf",
        "ca.pem",
        "server.pem",
        "server.key",
    ] {
        let _ = std::fs::set_permissions(dir.join(f), std::fs::Permissions::from_mode(0o644));
    }
}

/// A message heard, and when.
#[derive(Debug, Clone)]
pub struct Heard {
    /// Its topic.
    pub topic: String,
    /// Its payload.
    pub payload: Vec<u8>,
    /// Whether the broker delivered it as retained.
    pub retain: bool,
    /// When it arrived.
    pub at: Instant,
}

#[derive(Default)]
struct Log {
    heard: Vec<Heard>,
    latest: HashMap<String, Vec<u8>>,
    refused: Option<String>,
    connected: bool,
}

/// A test's MQTT client: records every message of its subscriptions.
pub struct Listener {
    client: Client,
    log: Arc<(Mutex<Log>, Condvar)>,
    _thread: std::thread::JoinHandle<()>,
}

impl Listener {
    /// Connects to the broker on `port`, as `credentials` or anonymously.
    pub fn connect(port: u16, credentials: Option<(&str, &str)>, topics: &[&str]) -> Self {
        static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        let mut o = MqttOptions::new(
            format!("test-{}-{n}", std::process::id()),
            "127.0.0.1",
            port,
        );
        o.set_keep_alive(Duration::from_secs(5))
            .set_max_packet_size(4 << 20, 64 << 10);
        if let Some((u, p)) = credentials {
            o.set_credentials(u, p);
        }
        let (client, mut connection) = Client::new(o, 64);
        let topics: Vec<String> = topics.iter().map(ToString::to_string).collect();
        let log = Arc::new((Mutex::new(Log::default()), Condvar::new()));
        let shared = Arc::clone(&log);
        let subscriber = client.clone();
        let thread = std::thread::spawn(move || {
            for event in connection.iter() {
                let (lock, cv) = &*shared;
                let mut log = lock.lock().unwrap();
                match event {
                    Ok(Event::Incoming(Packet::ConnAck(_))) => {
                        log.connected = true;
                        for t in &topics {
                            let _ = subscriber.try_subscribe(t.clone(), QoS::AtLeastOnce);
                        }
                    }
                    Ok(Event::Incoming(Packet::Publish(p))) => {
                        log.latest.insert(p.topic.clone(), p.payload.to_vec());
                        log.heard.push(Heard {
                            topic: p.topic,
                            payload: p.payload.to_vec(),
                            retain: p.retain,
                            at: Instant::now(),
                        });
                    }
                    Ok(_) => continue,
                    Err(rumqttc::ConnectionError::ConnectionRefused(code)) => {
                        log.refused = Some(format!("{code:?}"));
                        cv.notify_all();
                        return;
                    }
                    Err(_) => {
                        log.connected = false;
                        drop(log);
                        std::thread::sleep(Duration::from_millis(100));
                        continue;
                    }
                }
                cv.notify_all();
            }
        });
        Self {
            client,
            log,
            _thread: thread,
        }
    }

    /// Waits (at most `timeout`) until `f` over what was heard holds;
    /// returns its value, or panics naming `what`.
    fn wait_log<T>(
        &self,
        what: &str,
        timeout: Duration,
        mut f: impl FnMut(&Log) -> Option<T>,
    ) -> T {
        let (lock, cv) = &*self.log;
        let deadline = Instant::now() + timeout;
        let mut log = lock.lock().unwrap();
        loop {
            if let Some(v) = f(&log) {
                return v;
            }
            let now = Instant::now();
            assert!(
                now < deadline,
                "timed out waiting for {what}; latest: {:?}",
                summary(&log.latest)
            );
            log = cv.wait_timeout(log, deadline - now).unwrap().0;
        }
    }

    /// Waits (at most `timeout`) until `f` over the latest payload of every
    /// topic holds; returns its value, or panics naming `what`.
    pub fn wait_for<T>(
        &self,
        what: &str,
        timeout: Duration,
        mut f: impl FnMut(&HashMap<String, Vec<u8>>) -> Option<T>,
    ) -> T {
        self.wait_log(what, timeout, |log| f(&log.latest))
    }

    /// Waits until a message on `topic` arrives after `after`.
    pub fn wait_heard_after(&self, topic: &str, after: Instant, timeout: Duration) {
        self.wait_log(&format!("{topic} again"), timeout, |log| {
            log.heard
                .iter()
                .any(|h| h.topic == topic && h.at > after)
                .then_some(())
        });
    }

    /// Waits until the latest payload on `topic` is `payload`; returns when
    /// it was seen.
    pub fn wait_payload(&self, topic: &str, payload: &str, timeout: Duration) -> Instant {
        self.wait_for(&format!("{topic} = {payload}"), timeout, |latest| {
            (text(latest, topic).as_deref() == Some(payload)).then(Instant::now)
        })
    }

    /// Every message heard so far.
    pub fn heard(&self) -> Vec<Heard> {
        self.log.0.lock().unwrap().heard.clone()
    }

    /// Waits until the connection is refused; returns the broker's reason.
    pub fn wait_refused(&self, timeout: Duration) -> String {
        self.wait_log("the broker to refuse the connection", timeout, |log| {
            log.refused.clone()
        })
    }

    /// Publishes `payload` on `topic` at QoS 1.
    pub fn publish(&self, topic: &str, payload: &str) {
        self.client
            .publish(topic, QoS::AtLeastOnce, false, payload.as_bytes().to_vec())
            .expect("queued");
    }
}

/// The latest payloads, shortened, for a failure message.
fn summary(latest: &HashMap<String, Vec<u8>>) -> Vec<(String, String)> {
    let mut v: Vec<_> = latest
        .iter()
        .filter(|(t, _)| !t.ends_with("/map"))
        .map(|(t, p)| {
            (
                t.clone(),
                String::from_utf8_lossy(&p[..p.len().min(200)]).into_owned(),
            )
        })
        .collect();
    v.sort();
    v
}

/// The latest payload of `topic` as text.
pub fn text(latest: &HashMap<String, Vec<u8>>, topic: &str) -> Option<String> {
    latest
        .get(topic)
        .map(|p| String::from_utf8_lossy(p).into_owned())
}

/// The latest payload of `topic` as JSON.
pub fn json(latest: &HashMap<String, Vec<u8>>, topic: &str) -> Option<serde_json::Value> {
    latest
        .get(topic)
        .and_then(|p| serde_json::from_slice(p).ok())
}
