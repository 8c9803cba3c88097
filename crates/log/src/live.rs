//! The live view: a Foxglove WebSocket server (the official SDK's, `foxglove.websocket.v1`)
//! carrying the MCAP file's topics while the rig runs.
//!
//! Data path: RT loop → queue → writer thread, which after writing each record offers it to a
//! [`Tap`] (state decimated to `state_rate_hz`, default 100 Hz; never blocking, a full tap
//! queue drops and counts) → the `pendubot-live` thread here, which encodes the records with
//! the file's encoder (`crate::encode`: the same topics, schemas, log times and scene
//! throttle, `/pendubot/scene` at `scene_rate_hz`, default 30 Hz) and logs them into the SDK's
//! channels → the SDK's per-client outboxes (bounded, oldest dropped when
//! a client falls behind) → WebSocket. Nothing here runs on the real-time thread, and nothing
//! the loop does waits for it: a slow, stalled or vanished client costs the loop nothing.
//!
//! Started with [`LiveServer::start`], the server advertises no capabilities: clients can
//! subscribe, and nothing else, and nothing a client sends can reach the controller. With
//! [`LiveServer::start_with`] and a [`LiveControl`] (the daemon's `live.control = true`, issue
//! 21) it also advertises the services and the parameters that control holds, with JSON as
//! the request encoding; what they do is the caller's.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::SystemTime;

use crossbeam_channel::{Receiver, Sender, select};
use foxglove::websocket::ParameterHandler;
use foxglove::websocket::service::Service;
use foxglove::{
    Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle,
};

use crate::encode::{Encoder, Out};
use crate::records::Record;
use crate::schema::Topic;
use crate::writer::{SceneOptions, Tap};

/// Options of [`LiveServer::start`].
#[derive(Debug, Clone)]
pub struct LiveOptions {
    /// Where to listen (`127.0.0.1:8765` by default; port 0 picks a free one).
    pub bind: SocketAddr,
    /// State messages per second of sample time (the tap decimates to this).
    pub state_rate_hz: f64,
    /// Scene updates per second of sample time.
    pub scene_rate_hz: f64,
    /// The arm's drawing (its `rate_hz` is ignored: `scene_rate_hz` applies).
    pub scene: SceneOptions,
    /// The run's start: `log_time = start_time + t`, as in the file.
    pub start_time: SystemTime,
    /// Records the tap queue holds.
    pub queue_capacity: usize,
    /// Messages each client's outbox holds before the oldest are dropped.
    pub client_backlog: usize,
}

impl Default for LiveOptions {
    fn default() -> Self {
        Self {
            bind: SocketAddr::from(([127, 0, 0, 1], 8765)),
            state_rate_hz: 100.0,
            scene_rate_hz: 30.0,
            scene: SceneOptions::default(),
            start_time: SystemTime::now(),
            queue_capacity: 4096,
            client_backlog: 1024,
        }
    }
}

/// A failure to start the live server.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LiveError {
    /// The SDK refused a channel.
    #[error("cannot create the live channel {topic}: {message}")]
    Channel {
        /// The topic.
        topic: &'static str,
        /// Why.
        message: String,
    },
    /// The server could not listen.
    #[error(
        "cannot start the Foxglove live server on live.bind = \"{bind}\": {message} \
         (another server on that port? set another live.bind, or live.enabled = false)"
    )]
    Bind {
        /// Where.
        bind: SocketAddr,
        /// Why.
        message: String,
    },
    /// The publisher thread could not be started.
    #[error("cannot start the live view thread: {0}")]
    Spawn(std::io::Error),
}

/// What a client may operate through the live server ([`LiveServer::start_with`]): services
/// (called with JSON requests) and parameters.
pub struct LiveControl {
    /// The services advertised.
    pub services: Vec<Service>,
    /// Gets and sets the parameters.
    pub parameters: Arc<dyn ParameterHandler>,
}

/// What the live view sent and lost.
#[derive(Debug, Default)]
pub struct LiveCounters {
    /// Messages handed to the SDK (all topics).
    pub published: AtomicU64,
    /// Records the tap queue could not take (the publisher thread was behind).
    pub tap_drops: Arc<AtomicU64>,
}

/// The running live server; dropping it stops it.
pub struct LiveServer {
    _ctx: Arc<Context>,
    server: Option<WebSocketServerHandle>,
    thread: Option<JoinHandle<()>>,
    stop_tx: Option<Sender<()>>,
    counters: Arc<LiveCounters>,
    addr: SocketAddr,
}

impl std::fmt::Debug for LiveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveServer")
            .field("addr", &self.addr)
            .finish_non_exhaustive()
    }
}

/// The channels of the five topics, in [`Topic::ALL`] order.
fn channels(ctx: &Arc<Context>) -> Result<Vec<Arc<RawChannel>>, LiveError> {
    Topic::ALL
        .iter()
        .map(|&topic| {
            let (schema_encoding, data, message_encoding) = topic.channel_schema();
            ctx.channel_builder(topic.name())
                .schema(Schema::new(topic.schema_name(), schema_encoding, data))
                .message_encoding(message_encoding)
                .build_raw()
                .map_err(|e| LiveError::Channel {
                    topic: topic.name(),
                    message: e.to_string(),
                })
        })
        .collect()
}

impl LiveServer {
    /// Starts the server on `opts.bind` and its publisher thread; returns it and the [`Tap`]
    /// to put into [`crate::WriterOptions::tap`].
    pub fn start(opts: LiveOptions) -> Result<(Self, Tap), LiveError> {
        Self::start_with(opts, None)
    }

    /// [`LiveServer::start`], with `control`'s services and parameters advertised when given.
    pub fn start_with(
        opts: LiveOptions,
        control: Option<LiveControl>,
    ) -> Result<(Self, Tap), LiveError> {
        let ctx = Context::new();
        let chans = channels(&ctx)?;
        let mut server = WebSocketServer::new()
            .name("pendubot")
            .context(&ctx)
            .bind(opts.bind.ip().to_string(), opts.bind.port())
            .message_backlog_size(opts.client_backlog.max(1));
        if let Some(c) = control {
            // `services` and `parameter_handler` add their capabilities.
            server = server
                .supported_encodings(["json"])
                .services(c.services)
                .parameter_handler(c.parameters);
        }
        let server = server.start_blocking().map_err(|e| LiveError::Bind {
            bind: opts.bind,
            message: e.to_string(),
        })?;
        let addr = SocketAddr::new(opts.bind.ip(), server.port());
        let (tap, rx) = Tap::new(opts.queue_capacity, opts.state_rate_hz);
        let counters = Arc::new(LiveCounters {
            published: AtomicU64::new(0),
            tap_drops: tap.drops(),
        });
        let (stop_tx, stop_rx) = crossbeam_channel::bounded(1);
        let thread = {
            let counters = Arc::clone(&counters);
            let publisher = Publisher::new(chans, &opts, counters);
            std::thread::Builder::new()
                .name("pendubot-live".into())
                .spawn(move || publisher.run(&rx, &stop_rx))
                .map_err(LiveError::Spawn)?
        };
        Ok((
            Self {
                _ctx: ctx,
                server: Some(server),
                thread: Some(thread),
                stop_tx: Some(stop_tx),
                counters,
                addr,
            },
            tap,
        ))
    }

    /// The address the server listens on (with the port it got).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Clients connected now.
    pub fn client_count(&self) -> usize {
        self.server.as_ref().map_or(0, |s| s.client_count())
    }

    /// Messages handed to the SDK so far.
    pub fn published(&self) -> u64 {
        self.counters.published.load(Ordering::Relaxed)
    }

    /// Records the tap queue dropped so far.
    pub fn tap_drops(&self) -> u64 {
        self.counters.tap_drops.load(Ordering::Relaxed)
    }

    /// Stops the publisher thread and the server (closing every connection).
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        if let Some(tx) = self.stop_tx.take() {
            let _ = tx.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        if let Some(s) = self.server.take() {
            s.stop().wait_blocking();
        }
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// The SDK's channels: where the encoder's messages go.
struct LiveOut {
    chans: Vec<Arc<RawChannel>>,
    counters: Arc<LiveCounters>,
}

impl Out for LiveOut {
    type Error = std::convert::Infallible;

    fn wants(&self, topic: Topic) -> bool {
        // No client subscribed: nothing to encode.
        self.chans[topic.index()].has_sinks()
    }

    fn put(&mut self, topic: Topic, log_time: u64, data: &[u8]) -> Result<(), Self::Error> {
        self.chans[topic.index()].log_with_meta(
            data,
            PartialMetadata {
                log_time: Some(log_time),
            },
        );
        self.counters.published.fetch_add(1, Ordering::Relaxed);
        Ok(())
    }
}

struct Publisher {
    enc: Encoder,
    out: LiveOut,
}

impl Publisher {
    fn new(chans: Vec<Arc<RawChannel>>, opts: &LiveOptions, counters: Arc<LiveCounters>) -> Self {
        let scene = SceneOptions {
            rate_hz: opts.scene_rate_hz,
            ..opts.scene
        };
        Self {
            enc: Encoder::new(opts.start_time, scene, "pendubot"),
            out: LiveOut { chans, counters },
        }
    }

    fn run(mut self, rx: &Receiver<Record>, stop_rx: &Receiver<()>) {
        loop {
            select! {
                recv(rx) -> r => match r {
                    // An encoding failure loses that message only; the view goes on.
                    Ok(r) => {
                        let _ = self.enc.record(&r, &mut self.out);
                    }
                    Err(_) => return,
                },
                recv(stop_rx) -> _ => return,
            }
        }
    }
}
