//! The live view: a Foxglove WebSocket server (the official SDK's, `foxglove.websocket.v1`)
//! carrying the MCAP file's topics while the rig runs.
//!
//! Data path: RT loop → queue → writer thread, which after writing each record offers it to a
//! [`Tap`] (state decimated to `state_rate_hz`, default 100 Hz; never blocking, a full tap
//! queue drops and counts) → the `pendubot-live` thread here, which encodes the records with
//! the file's schemas, derives `/pendubot/scene` at `scene_rate_hz` (default 30 Hz) and logs
//! them into the SDK's channels → the SDK's per-client outboxes (bounded, oldest dropped when
//! a client falls behind) → WebSocket. Nothing here runs on the real-time thread, and nothing
//! the loop does waits for it: a slow, stalled or vanished client costs the loop nothing.
//!
//! The server advertises no capabilities: clients can subscribe, and nothing else. Nothing a
//! client sends can reach the controller.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::SystemTime;

use crossbeam_channel::{Receiver, Sender, select};
use foxglove::{
    Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle,
};
use prost::Message;

use crate::proto::{ModeChangePb, StatePb, TimingPb};
use crate::records::Record;
use crate::schema::{self, TOPICS};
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
    #[error("cannot start the Foxglove live server on {bind}: {message}")]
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

/// The channels of the five topics, in [`TOPICS`] order.
fn channels(ctx: &Arc<Context>) -> Result<Vec<Arc<RawChannel>>, LiveError> {
    TOPICS
        .iter()
        .map(|&topic| {
            let (schema_encoding, data, message_encoding) = schema::channel_schema(topic);
            ctx.channel_builder(topic)
                .schema(Schema::new(
                    schema::schema_name(topic),
                    schema_encoding,
                    data,
                ))
                .message_encoding(message_encoding)
                .build_raw()
                .map_err(|e| LiveError::Channel {
                    topic,
                    message: e.to_string(),
                })
        })
        .collect()
}

impl LiveServer {
    /// Starts the server on `opts.bind` and its publisher thread; returns it and the [`Tap`]
    /// to put into [`crate::WriterOptions::tap`].
    pub fn start(opts: LiveOptions) -> Result<(Self, Tap), LiveError> {
        let ctx = Context::new();
        let chans = channels(&ctx)?;
        let server = WebSocketServer::new()
            .name("pendubot")
            .context(&ctx)
            .bind(opts.bind.ip().to_string(), opts.bind.port())
            .message_backlog_size(opts.client_backlog.max(1))
            .start_blocking()
            .map_err(|e| LiveError::Bind {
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

struct Publisher {
    chans: Vec<Arc<RawChannel>>,
    start_ns: u64,
    scene: SceneOptions,
    scene_period: f64,
    next_scene_t: f64,
    counters: Arc<LiveCounters>,
    buf: Vec<u8>,
    state_pb: StatePb,
}

impl Publisher {
    fn new(chans: Vec<Arc<RawChannel>>, opts: &LiveOptions, counters: Arc<LiveCounters>) -> Self {
        Self {
            chans,
            start_ns: crate::writer::unix_ns(opts.start_time),
            scene: opts.scene,
            scene_period: if opts.scene_rate_hz > 0.0 {
                1.0 / opts.scene_rate_hz
            } else {
                f64::INFINITY
            },
            next_scene_t: f64::NEG_INFINITY,
            counters,
            buf: Vec::with_capacity(1024),
            state_pb: StatePb::default(),
        }
    }

    fn run(mut self, rx: &Receiver<Record>, stop_rx: &Receiver<()>) {
        loop {
            select! {
                recv(rx) -> r => match r {
                    Ok(r) => self.publish(&r),
                    Err(_) => return,
                },
                recv(stop_rx) -> _ => return,
            }
        }
    }

    fn send(&mut self, idx: usize, log_time: u64, msg: &impl Message) {
        if !self.chans[idx].has_sinks() {
            // No client subscribed: nothing to encode.
            return;
        }
        self.buf.clear();
        if msg.encode(&mut self.buf).is_ok() {
            self.chans[idx].log_with_meta(
                &self.buf,
                PartialMetadata {
                    log_time: Some(log_time),
                },
            );
            self.counters.published.fetch_add(1, Ordering::Relaxed);
        }
    }

    fn publish(&mut self, r: &Record) {
        let t = r.t();
        let ns = self
            .start_ns
            .saturating_add((t.max(0.0) * 1e9).round().min(u64::MAX as f64) as u64);
        match r {
            Record::State(s) => {
                let mut pb = std::mem::take(&mut self.state_pb);
                pb.fill(s);
                self.send(0, ns, &pb);
                self.state_pb = pb;
                if t >= self.next_scene_t {
                    // Keep the phase, so 30 Hz out of 100 Hz states is 30 Hz on average.
                    self.next_scene_t = if t - self.next_scene_t < self.scene_period {
                        self.next_scene_t + self.scene_period
                    } else {
                        t + self.scene_period
                    };
                    let v = schema::scene_update(
                        ns,
                        self.scene.link1_m,
                        self.scene.link2_m,
                        s.x_hat[0],
                        s.x_hat[2],
                    );
                    self.send(3, ns, &v);
                }
            }
            Record::Mode(m) => self.send(1, ns, &ModeChangePb::from_record(m)),
            Record::Timing(ts) => self.send(2, ns, &TimingPb::from_record(ts)),
            Record::Log(l) => {
                let msg = if l.value.is_nan() {
                    l.message.to_string()
                } else {
                    format!("{} {}", l.message, l.value)
                };
                let v = schema::log_message(ns, l.level.foxglove(), &msg, "pendubot");
                self.send(4, ns, &v);
            }
        }
    }
}
