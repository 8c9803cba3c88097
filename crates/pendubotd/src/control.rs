//! The control socket's server (issue 21): a non-real-time thread that accepts `pendubot
//! ctl`'s connections on [`crate::socket`]'s listener (a thread per connection, at most
//! [`MAX_CLIENTS`] at once, requests served one at a time), one request per line, one JSON
//! reply per line, and hands the loop's commands to it through the wait-free mailbox
//! (`pendubot_runner::runtime::mailbox`); the loop answers within a period.
//!
//! # Protocol
//!
//! A request is a JSON object on one line: `{"command": "arm"}` (any of `arm`, `disarm`,
//! `swing-up`, `hold`, `excite`, `stop`, `reset`), `{"command": "status"}`, `{"command":
//! "get", "key": "planner.enabled"}`, `{"command": "set", "arg": "planner.enabled=false"}`.
//! The reply has `"ok"`; `"state"` (the daemon's state after it); `"message"` when applied, or
//! `"error"` (the reason) when refused; `status` adds the fields of [`status_json`], `get`
//! `"key"`, `"value"` and `"live"`.
//!
//! `status` and `get` are answered here from the loop's atomics and the values the loop
//! confirmed; `set` is validated here (`pendubot_config::live`) before the loop applies and
//! logs it; `live.state_rate_hz` is then applied to the live view.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use pendubot_config::Config;
use pendubot_config::live::{self, LiveError};
use pendubot_control::operate::{Command, Param};
use pendubot_runner::Shared;
use pendubot_runner::runtime::mailbox::{Post, Request};
use serde_json::{Value, json};

use crate::socket::ControlSocket;

/// How long a command waits for the loop's answer.
pub const REPLY_TIMEOUT: Duration = Duration::from_secs(2);

/// The longest request line, bytes.
const MAX_LINE: u64 = 64 * 1024;

/// The most connections served at once (more wait in the listen queue).
pub const MAX_CLIENTS: usize = 16;

/// What the server reads and where it sends.
pub(crate) struct ControlCtx {
    /// The configuration the daemon runs.
    pub cfg: Config,
    /// The loop's counters.
    pub shared: Arc<Shared>,
    /// The log's drop counter.
    pub drops: Arc<AtomicU64>,
    /// The log file started with.
    pub log_file: PathBuf,
    /// The live view's state rate (None without a live view).
    pub live_rate: Option<Arc<AtomicU64>>,
    /// The loop's mailbox; None when the run takes no commands (`--mode excite`): then only
    /// `stop`, `status` and `get` are served.
    pub post: Option<Post>,
}

/// The running server; [`Server::stop`] ends it.
pub(crate) struct Server {
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<()>,
}

impl Server {
    /// Ends the server thread and removes the socket.
    pub(crate) fn stop(self) {
        self.stop.store(true, Ordering::Relaxed);
        let _ = self.thread.join();
    }
}

/// The commands' one server state, shared by the control socket and the live view's
/// Foxglove services and parameters: requests are served one at a time, whoever sends them.
pub(crate) type Operations = Arc<Mutex<Served>>;

/// The shared server state of `ctx`.
pub(crate) fn operations(ctx: ControlCtx) -> Operations {
    Arc::new(Mutex::new(Served::new(ctx)))
}

/// Serves one request of `source` (`"ctl"`, `"foxglove"`) on `ops`.
pub(crate) fn serve(ops: &Operations, req: &Value, source: &'static str) -> Value {
    ops.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .request(req, source)
}

/// Starts serving `sock` on a thread of its own.
pub(crate) fn spawn(sock: ControlSocket, state: Operations) -> std::io::Result<Server> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let thread = std::thread::Builder::new()
        .name("pendubot-ctl".into())
        .spawn(move || {
            let clients = Arc::new(AtomicUsize::new(0));
            while !flag.load(Ordering::Relaxed) {
                if clients.load(Ordering::Acquire) >= MAX_CLIENTS {
                    std::thread::sleep(Duration::from_millis(20));
                    continue;
                }
                match sock.listener.accept() {
                    Ok((stream, _)) => {
                        let (state, flag, n) =
                            (Arc::clone(&state), Arc::clone(&flag), Arc::clone(&clients));
                        n.fetch_add(1, Ordering::AcqRel);
                        let spawned = std::thread::Builder::new()
                            .name("pendubot-ctl-client".into())
                            .spawn(move || {
                                connection(&state, stream, &flag);
                                n.fetch_sub(1, Ordering::AcqRel);
                            });
                        if let Err(e) = spawned {
                            clients.fetch_sub(1, Ordering::AcqRel);
                            tracing::warn!("control socket: cannot serve a client: {e}");
                        }
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                        std::thread::sleep(Duration::from_millis(20));
                    }
                    Err(e) => {
                        tracing::warn!("control socket {}: {e}", sock.path.display());
                        std::thread::sleep(Duration::from_millis(200));
                    }
                }
            }
            drop(sock);
        })?;
    Ok(Server { stop, thread })
}

/// Serves one connection: a request per line until the client closes it (or stays silent
/// for 60 s).
fn connection(state: &Operations, stream: UnixStream, stop: &AtomicBool) {
    let _ = stream.set_nonblocking(false);
    let _ = stream.set_read_timeout(Some(Duration::from_secs(60)));
    let _ = stream.set_write_timeout(Some(Duration::from_secs(5)));
    let Ok(mut out) = stream.try_clone() else {
        return;
    };
    let mut reader = BufReader::new(stream);
    while !stop.load(Ordering::Relaxed) {
        let mut line = String::new();
        match (&mut reader).take(MAX_LINE).read_line(&mut line) {
            Ok(0) | Err(_) => return,
            Ok(_) => {}
        }
        let req = serde_json::from_str(line.trim()).unwrap_or(Value::Null);
        let reply = serve(state, &req, "ctl");
        if writeln!(out, "{reply}").is_err() {
            return;
        }
    }
}

/// The server's state: the context, the next request id, the live values confirmed.
pub(crate) struct Served {
    ctx: ControlCtx,
    next_id: u64,
    values: BTreeMap<&'static str, String>,
    started: Instant,
}

impl Served {
    fn new(ctx: ControlCtx) -> Served {
        let mut values = BTreeMap::new();
        values.insert("planner.enabled", ctx.cfg.planner.is_some().to_string());
        values.insert(
            "throw.family_retries",
            ctx.cfg.throw.family_retries.to_string(),
        );
        values.insert("live.state_rate_hz", ctx.cfg.live.state_rate_hz.to_string());
        if let Some(p) = ctx.cfg.planner {
            values.insert("planner.max_misses", p.rules.max_misses.to_string());
            values.insert("planner.backoff_s", p.rules.backoff_s.to_string());
        }
        Served {
            ctx,
            next_id: 1,
            values,
            started: Instant::now(),
        }
    }

    /// The reply to one request (see the module docs) from `source`.
    pub(crate) fn request(&mut self, req: &Value, source: &'static str) -> Value {
        if !req.is_object() {
            return self.usage("the request is not a JSON object on one line".into());
        }
        let Some(cmd) = req.get("command").and_then(Value::as_str) else {
            return self.usage("the request has no \"command\"".into());
        };
        let text = |k: &str| req.get(k).and_then(Value::as_str).map(str::to_string);
        match cmd {
            "status" => {
                let mut s = status_json(&self.ctx, self.started.elapsed(), &self.values);
                s["ok"] = json!(true);
                s
            }
            "get" => match text("key") {
                None => self.usage("get needs a \"key\"".into()),
                Some(key) => self.get(&key),
            },
            "set" => match text("arg") {
                None => self.usage("set needs an \"arg\" KEY=VALUE".into()),
                Some(arg) => self.set(&arg, source),
            },
            name => match Command::from_name(name) {
                Some(c) => self.command(c, source),
                None => self.usage(format!(
                    "unknown command \"{name}\"; the commands are status, {}, get KEY, set KEY=VALUE",
                    Command::NAMED.map(|(n, _)| n).join(", ")
                )),
            },
        }
    }

    fn state(&self) -> &'static str {
        self.ctx.shared.daemon_state().as_str()
    }

    /// A refusal or failure (`"kind": "refused"`).
    fn error(&self, e: String) -> Value {
        json!({"ok": false, "kind": "refused", "state": self.state(), "error": e})
    }

    /// A bad request: unknown command or key, a read-only key, a bad value (`"kind":
    /// "usage"`).
    fn usage(&self, e: String) -> Value {
        usage(self.state(), e)
    }

    /// The live keys and their values in force (as TOML text), in [`live::LIVE_KEYS`] order.
    pub(crate) fn live_values(&self) -> Vec<(&'static str, String)> {
        live::LIVE_KEYS
            .iter()
            .filter_map(|k| self.values.get(k).map(|v| (*k, v.clone())))
            .collect()
    }

    fn get(&self, key: &str) -> Value {
        if let Some(v) = self.values.get(key) {
            return json!({"ok": true, "state": self.state(), "key": key, "value": v, "live": true});
        }
        match live::resolved_value(&self.ctx.cfg, key) {
            Ok(v) => {
                json!({"ok": true, "state": self.state(), "key": key, "value": v, "live": live::is_live(key)})
            }
            Err(e) => self.usage(e.to_string()),
        }
    }

    fn set(&mut self, arg: &str, source: &'static str) -> Value {
        let param = match live::parse_set(&self.ctx.cfg, arg) {
            Ok(p) => p,
            Err(e @ LiveError::Syntax(_)) => return self.usage(format!("set {arg}: {e}")),
            Err(e) => return self.usage(e.to_string()),
        };
        if let Param::LiveStateRateHz(_) = param
            && self.ctx.live_rate.is_none()
        {
            return self.error(
                "live.state_rate_hz: the live view is not running (live.enabled = false, or it could not start)".into(),
            );
        }
        let reply = self.command(Command::Set(param), source);
        if reply["ok"] == json!(true) {
            let shown = match param {
                Param::PlannerEnabled(b) => b.to_string(),
                p => p.value().to_string(),
            };
            self.values.insert(param.key(), shown);
            if let (Param::LiveStateRateHz(hz), Some(rate)) = (param, &self.ctx.live_rate) {
                rate.store(hz.to_bits(), Ordering::Relaxed);
            }
        }
        reply
    }

    /// Hands `c` from `source` to the loop and waits for its answer.
    fn command(&mut self, c: Command, source: &'static str) -> Value {
        let shared = Arc::clone(&self.ctx.shared);
        let Some(post) = self.ctx.post.as_mut() else {
            if c == Command::Stop {
                shared.stop.store(true, Ordering::Relaxed);
                return json!({"ok": true, "state": "stopping", "message": "the safe stop, then exit"});
            }
            return self.error(format!(
                "{}: this run takes no commands (pendubotd --mode excite); `stop` ends it",
                c.name()
            ));
        };
        if shared.finished.load(Ordering::Acquire) {
            return self.error("the loop has stopped".into());
        }
        let id = self.next_id;
        self.next_id += 1;
        let rq = Request {
            id,
            source,
            command: c,
        };
        if post.send(rq).is_err() {
            return self.error("the loop's mailbox is full; try again".into());
        }
        let deadline = Instant::now() + REPLY_TIMEOUT;
        loop {
            while let Some(r) = post.reply() {
                if r.id != id {
                    continue;
                }
                let state = r.state.as_str();
                return match r.result {
                    Ok(note) => json!({"ok": true, "state": state, "message": note, "t": r.t}),
                    Err(why) => {
                        json!({"ok": false, "kind": "refused", "state": state, "error": format!("{} refused: {why}", name_of(c)), "t": r.t})
                    }
                };
            }
            if Instant::now() >= deadline || shared.finished.load(Ordering::Acquire) {
                return self.error(format!(
                    "{}: no answer from the loop within {} s",
                    name_of(c),
                    REPLY_TIMEOUT.as_secs()
                ));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

/// A bad request in `state` (`"kind": "usage"`).
fn usage(state: &str, e: String) -> Value {
    json!({"ok": false, "kind": "usage", "state": state, "error": e})
}

fn name_of(c: Command) -> String {
    match c {
        Command::Set(p) => format!("set {}", p.key()),
        c => c.name().to_string(),
    }
}

/// The `status` reply's fields: the state and goal, the mode q/p, the uptime, the loop's
/// counters, the latency p99, the planner's health and the log file.
pub(crate) fn status_json(
    ctx: &ControlCtx,
    uptime: Duration,
    values: &BTreeMap<&'static str, String>,
) -> Value {
    let s = &ctx.shared;
    let (q, p) = s.mode();
    let deaths = s.planner_deaths.load(Ordering::Relaxed);
    let planner_on = values.get("planner.enabled").is_some_and(|v| v == "true");
    let planner = match (ctx.cfg.planner.is_some(), planner_on, deaths) {
        (false, _, _) => "not started (planner.enabled = false at the start)".to_string(),
        (true, _, d) if d > 0 => format!("died ({d}x): the paper's path only"),
        (true, false, _) => "off (planner.enabled = false)".to_string(),
        (true, true, _) => "running".to_string(),
    };
    json!({
        "state": s.daemon_state().as_str(),
        "goal": s.goal().map(|g| g.as_str()),
        "mode": {"q": q, "p": p, "name": pendubot_control::Mode::name_of(q, p)},
        "uptime_s": uptime.as_secs_f64(),
        "periods": s.heartbeat.load(Ordering::Relaxed),
        "overruns": s.overruns.load(Ordering::Relaxed),
        "skipped": s.skipped.load(Ordering::Relaxed),
        "drops": ctx.drops.load(Ordering::Relaxed),
        "latency_p99_us": s.latency_p99_ns.load(Ordering::Relaxed) as f64 * 1e-3,
        "planner": planner,
        "log_file": ctx.log_file.display().to_string(),
    })
}
