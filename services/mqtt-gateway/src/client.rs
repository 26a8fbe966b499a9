//! The MQTT client: rumqttc on a thread of its own (a single-threaded
//! tokio runtime), connected with the broker's last will, subscribed to the
//! mower's command topics on every connection, reconnecting with backoff
//! when the broker goes away.
//!
//! The service loop hands it [`Publication`]s through [`MqttClient::send`]
//! and takes its [`ClientEvent`]s (connected, a message, disconnected)
//! with [`MqttClient::events`]; each event also wakes the loop's WaitSet
//! through a [`Waker`].

use std::path::Path;
use std::sync::mpsc as std_mpsc;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use rumqttc::{
    AsyncClient, ConnectionError, Event, LastWill, MqttOptions, Packet, QoS, TlsConfiguration,
    Transport,
};
use tankerino_ipc_types::wake::Waker;
use tokio::sync::mpsc;

use crate::settings::Settings;
use crate::Publication;

/// The MQTT keep-alive: the broker declares the gateway gone (and sends
/// its last will) after one and a half of these without a packet; a
/// process that dies closes its socket, which the broker notices at once.
pub const KEEP_ALIVE: Duration = Duration::from_secs(5);
/// The first wait before connecting again; it doubles up to [`MAX_BACKOFF`].
pub const FIRST_BACKOFF: Duration = Duration::from_millis(200);
/// The longest wait before connecting again.
pub const MAX_BACKOFF: Duration = Duration::from_secs(10);
/// Publications waiting for the client at most; more are dropped (the
/// state they carry is published again when it changes, and all of it on
/// the next connection).
pub const OUTBOX: usize = 512;
/// The largest message the gateway sends (the map image) or takes.
pub const MAX_OUTGOING: usize = 4 * 1024 * 1024;
/// See [`MAX_OUTGOING`]; commands are small.
pub const MAX_INCOMING: usize = 64 * 1024;

/// What the client reports to the service loop.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ClientEvent {
    /// The broker accepted the connection; the subscriptions are asked for.
    Connected,
    /// A message on a subscribed topic.
    Message {
        /// Its topic.
        topic: String,
        /// Its payload.
        payload: Vec<u8>,
        /// The MQTT DUP flag: the broker delivers it again.
        redelivered: bool,
        /// Its packet ID (0 at QoS 0).
        pkid: u16,
    },
    /// The connection is lost; the client connects again after its backoff.
    Disconnected(String),
}

/// Why the client could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The CA file could not be read or holds no certificate.
    #[error("CA file {path}: {reason}")]
    CaFile {
        /// The file.
        path: String,
        /// What was wrong.
        reason: String,
    },
    /// TLS could not be set up.
    #[error("TLS: {0}")]
    Tls(String),
    /// The thread could not be started.
    #[error("cannot start the MQTT thread: {0}")]
    Thread(std::io::Error),
}

/// What the service loop sends to the client's thread.
enum Outgoing {
    Publish(Publication),
    /// Publish this (the availability offline), disconnect, end.
    Shutdown(Publication),
}

/// The service loop's handle on the client's thread.
pub struct MqttClient {
    outbox: mpsc::Sender<Outgoing>,
    events: std_mpsc::Receiver<ClientEvent>,
    thread: Option<JoinHandle<()>>,
    /// Disconnected when the thread has ended: its sender is dropped then.
    finished: std_mpsc::Receiver<()>,
    dropped: u64,
}

impl MqttClient {
    /// Starts the client's thread: it connects to the broker of `settings`
    /// with `will` as its last will, subscribes to `inbound` on every
    /// connection, and wakes `waker` with every event.
    pub fn start(
        settings: &Settings,
        will: Publication,
        inbound: Vec<String>,
        waker: Waker,
    ) -> Result<Self, ClientError> {
        let options = options(settings, will)?;
        let (outbox, outbox_rx) = mpsc::channel(OUTBOX);
        let (events_tx, events) = std_mpsc::channel();
        let (finished_tx, finished) = std_mpsc::channel::<()>();
        let thread = std::thread::Builder::new()
            .name("mqtt-client".into())
            .spawn(move || {
                // Dropped when the thread ends, however it ends.
                let _finished = finished_tx;
                let runtime = match tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                {
                    Ok(r) => r,
                    Err(e) => {
                        tracing::error!(error = %e, "cannot build the MQTT client's runtime");
                        return;
                    }
                };
                let events = Events {
                    tx: events_tx,
                    waker,
                };
                runtime.block_on(drive(options, inbound, outbox_rx, events));
            })
            .map_err(ClientError::Thread)?;
        Ok(Self {
            outbox,
            events,
            thread: Some(thread),
            finished,
            dropped: 0,
        })
    }

    /// Queues publications for the broker; drops them when too many wait.
    pub fn send(&mut self, publications: Vec<Publication>) {
        for p in publications {
            if self.outbox.try_send(Outgoing::Publish(p)).is_err() {
                self.dropped += 1;
                if self.dropped.is_power_of_two() {
                    tracing::warn!(
                        dropped = self.dropped,
                        "the MQTT client is behind; dropped publications"
                    );
                }
            }
        }
    }

    /// The events that came since the last call.
    pub fn events(&self) -> Vec<ClientEvent> {
        self.events.try_iter().collect()
    }

    /// Publishes `last` (the availability offline), disconnects and waits
    /// for the thread, at most `grace`.
    pub fn shutdown(mut self, last: Publication, grace: Duration) {
        let _ = self.outbox.try_send(Outgoing::Shutdown(last));
        let Some(thread) = self.thread.take() else {
            return;
        };
        // Sleeps until the thread ends (its sender goes) or the grace is up.
        match self.finished.recv_timeout(grace) {
            Err(std_mpsc::RecvTimeoutError::Timeout) => {
                tracing::warn!("the MQTT client did not stop in time");
            }
            Ok(()) | Err(std_mpsc::RecvTimeoutError::Disconnected) => {
                let _ = thread.join();
            }
        }
    }
}

/// The client thread's way back to the loop.
struct Events {
    tx: std_mpsc::Sender<ClientEvent>,
    waker: Waker,
}

impl Events {
    fn send(&self, event: ClientEvent) {
        if self.tx.send(event).is_ok() {
            self.waker.wake();
        }
    }
}

/// The connection's options: client ID, credentials, keep-alive, the last
/// will, packet sizes, TLS.
fn options(settings: &Settings, will: Publication) -> Result<MqttOptions, ClientError> {
    let mut o = MqttOptions::new(
        format!("tankerino-{}", settings.mower_id),
        settings.host.clone(),
        settings.port,
    );
    o.set_keep_alive(KEEP_ALIVE)
        .set_clean_session(true)
        .set_max_packet_size(MAX_INCOMING, MAX_OUTGOING)
        .set_request_channel_capacity(64)
        .set_last_will(LastWill::new(
            will.topic,
            will.payload,
            will.qos,
            will.retain,
        ));
    if let Some((user, password)) = &settings.credentials {
        o.set_credentials(user.clone(), password.clone());
    }
    if settings.tls {
        o.set_transport(Transport::tls_with_config(TlsConfiguration::Rustls(
            Arc::new(tls_config(settings.ca_file.as_deref())?),
        )));
    }
    Ok(o)
}

/// rustls with the ring provider, trusting the CA file or the system's roots.
fn tls_config(ca_file: Option<&Path>) -> Result<rustls::ClientConfig, ClientError> {
    let mut roots = rustls::RootCertStore::empty();
    match ca_file {
        Some(path) => {
            let ca_error = |reason: String| ClientError::CaFile {
                path: path.display().to_string(),
                reason,
            };
            let pem = std::fs::read(path).map_err(|e| ca_error(e.to_string()))?;
            let certs = rustls_pemfile::certs(&mut pem.as_slice())
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| ca_error(e.to_string()))?;
            if certs.is_empty() {
                return Err(ca_error("no PEM certificate in it".into()));
            }
            for cert in certs {
                roots.add(cert).map_err(|e| ca_error(e.to_string()))?;
            }
        }
        None => {
            let found = rustls_native_certs::load_native_certs();
            for cert in found.certs {
                let _ = roots.add(cert);
            }
            if roots.is_empty() {
                return Err(ClientError::Tls("the system has no trusted roots".into()));
            }
        }
    }
    // ring, not aws-lc-rs: it builds with cc alone, on the Pi as here. It
    // lacks only the post-quantum key exchange, which brokers do not offer.
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    Ok(rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(|e| ClientError::Tls(e.to_string()))?
        .with_root_certificates(roots)
        .with_no_client_auth())
}

/// The client's life: polls the connection, forwards the loop's
/// publications, reconnects after errors with backoff, until shut down.
async fn drive(
    options: MqttOptions,
    inbound: Vec<String>,
    mut outbox: mpsc::Receiver<Outgoing>,
    events: Events,
) {
    let (client, mut connection) = AsyncClient::new(options, 64);
    let publisher = client.clone();
    let (done_tx, mut done) = tokio::sync::oneshot::channel::<()>();
    // Publications go out on their own task: a full request channel while
    // the broker is away holds them, not the connection's polling.
    tokio::spawn(async move {
        while let Some(out) = outbox.recv().await {
            match out {
                Outgoing::Publish(p) => {
                    if let Err(e) = publisher.publish(p.topic, p.qos, p.retain, p.payload).await {
                        tracing::warn!(error = %e, "cannot queue an MQTT publication");
                    }
                }
                Outgoing::Shutdown(p) => {
                    let _ = publisher.publish(p.topic, p.qos, p.retain, p.payload).await;
                    let _ = publisher.disconnect().await;
                    break;
                }
            }
        }
        let _ = done_tx.send(());
    });
    let mut backoff = FIRST_BACKOFF;
    let mut stopping = false;
    loop {
        let polled = tokio::select! {
            polled = connection.poll() => polled,
            _ = &mut done, if !stopping => {
                stopping = true;
                continue;
            }
        };
        match polled {
            Ok(Event::Incoming(Packet::ConnAck(_))) => {
                backoff = FIRST_BACKOFF;
                for topic in &inbound {
                    if let Err(e) = client.try_subscribe(topic.clone(), QoS::AtLeastOnce) {
                        tracing::warn!(error = %e, topic, "cannot subscribe");
                    }
                }
                tracing::info!("connected to the MQTT broker");
                events.send(ClientEvent::Connected);
            }
            Ok(Event::Incoming(Packet::Publish(p))) => events.send(ClientEvent::Message {
                topic: p.topic,
                payload: p.payload.to_vec(),
                redelivered: p.dup,
                pkid: p.pkid,
            }),
            Ok(Event::Outgoing(rumqttc::Outgoing::Disconnect)) if stopping => {
                // Let the DISCONNECT reach the broker before the socket closes.
                let _ = tokio::time::timeout(Duration::from_millis(200), connection.poll()).await;
                return;
            }
            Ok(_) => {}
            Err(e) => {
                if stopping {
                    return;
                }
                let reason = describe(&e);
                tracing::warn!(error = %reason, retry_in_ms = backoff.as_millis() as u64, "MQTT connection lost");
                events.send(ClientEvent::Disconnected(reason));
                tokio::select! {
                    () = tokio::time::sleep(backoff) => {}
                    _ = &mut done, if !stopping => return,
                }
                backoff = (backoff * 2).min(MAX_BACKOFF);
            }
        }
    }
}

/// A connection error as one line; a refused login says so.
fn describe(e: &ConnectionError) -> String {
    match e {
        ConnectionError::ConnectionRefused(code) => {
            format!("the broker refused the connection: {code:?}")
        }
        other => other.to_string(),
    }
}
