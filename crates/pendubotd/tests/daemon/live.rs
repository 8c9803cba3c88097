//! The Foxglove live view of a running `pendubotd` (sim board, real time), seen by a real
//! client speaking Foxglove's WebSocket protocol v1 (`foxglove.sdk.v1`): it reads the server's `advertise`, subscribes,
//! and decodes the binary messages with the protobuf schemas the server advertised (a
//! descriptor-driven decoder, so nothing of the daemon's own types is used to read them).

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use base64::Engine;
use prost::Message as _;
use prost::encoding::{WireType, decode_key, decode_varint};
use prost_types::field_descriptor_proto::Type;
use prost_types::{DescriptorProto, FileDescriptorSet};
use serde_json::{Value, json};
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

use super::Fixture;
use super::process::{Daemon, turn};

pub(super) type Ws = WebSocket<MaybeTlsStream<TcpStream>>;

/// The Foxglove WebSocket protocol v1 with inline schemas, as the SDK 0.30 names it (the
/// successor name of `foxglove.websocket.v1`; the messages are the same).
const SUBPROTOCOL: &str = "foxglove.sdk.v1";

/// Starts the daemon and waits for the live view's address in its log (a hang guard of 30 s).
/// Returns the daemon, the address and a receiver of the rest of its stderr lines. (Like every
/// daemon test, it allows a 1 s gap between periods: `Daemon::start_in`.)
pub(super) fn start(f: &Fixture, extra: &[&str]) -> (Daemon, String, mpsc::Receiver<String>) {
    let mut d = Daemon::start(f, extra);
    let stderr = d.child.stderr.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let line = rx
            .recv_timeout(left)
            .expect("the daemon logs where the live view listens");
        if let Some(rest) = line.split("Foxglove live view on ws://").nth(1) {
            let addr = rest.split_whitespace().next().unwrap().to_string();
            return (d, addr, rx);
        }
    }
}

/// The rest of the daemon's stderr after it exited.
pub(super) fn rest(rx: &mpsc::Receiver<String>) -> String {
    let mut s = String::new();
    while let Ok(l) = rx.recv_timeout(Duration::from_secs(5)) {
        s.push_str(&l);
        s.push('\n');
    }
    s
}

pub(super) fn connect(addr: &str) -> Ws {
    let mut req = format!("ws://{addr}").into_client_request().unwrap();
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", SUBPROTOCOL.parse().unwrap());
    let (ws, resp) = tungstenite::connect(req).expect("the live view accepts a client");
    assert_eq!(
        resp.headers()
            .get("Sec-WebSocket-Protocol")
            .map(|v| v.to_str().unwrap()),
        Some(SUBPROTOCOL)
    );
    if let MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    }
    ws
}

/// A channel as advertised: id, topic, schema name and its message descriptors.
struct Channel {
    id: u64,
    schema_name: String,
    messages: HashMap<String, DescriptorProto>,
}

/// Reads text messages until `advertise` has named every topic in `topics`.
fn advertised(ws: &mut Ws, topics: &[&str]) -> HashMap<String, Channel> {
    let mut out = HashMap::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    while topics.iter().any(|t| !out.contains_key(*t)) {
        assert!(Instant::now() < deadline, "no advertise for {topics:?}");
        let Message::Text(text) = ws.read().unwrap() else {
            continue;
        };
        let v: Value = serde_json::from_str(&text).unwrap();
        if v["op"] == "serverInfo" {
            // No capabilities: a client can subscribe and nothing else.
            let caps = v["capabilities"].as_array().cloned().unwrap_or_default();
            assert!(caps.is_empty(), "the server offers {caps:?}");
        }
        if v["op"] != "advertise" {
            continue;
        }
        for c in v["channels"].as_array().unwrap() {
            assert_eq!(c["encoding"], "protobuf", "{c}");
            assert_eq!(c["schemaEncoding"], "protobuf", "{c}");
            let bytes = base64::engine::general_purpose::STANDARD
                .decode(c["schema"].as_str().unwrap())
                .unwrap();
            let fds = FileDescriptorSet::decode(bytes.as_slice()).unwrap();
            let mut messages = HashMap::new();
            for file in &fds.file {
                for m in &file.message_type {
                    messages.insert(format!("{}.{}", file.package(), m.name()), m.clone());
                }
            }
            out.insert(
                c["topic"].as_str().unwrap().to_string(),
                Channel {
                    id: c["id"].as_u64().unwrap(),
                    schema_name: c["schemaName"].as_str().unwrap().to_string(),
                    messages,
                },
            );
        }
    }
    out
}

/// Decodes the top-level fields of a protobuf message with its descriptor: numbers as f64
/// (repeated ones in order), and the count of each embedded message field.
fn decode(desc: &DescriptorProto, mut buf: &[u8]) -> HashMap<String, Vec<f64>> {
    let fields: HashMap<i32, (&str, Type)> = desc
        .field
        .iter()
        .map(|f| (f.number(), (f.name(), f.r#type())))
        .collect();
    let mut out: HashMap<String, Vec<f64>> = HashMap::new();
    while !buf.is_empty() {
        let (tag, wire) = decode_key(&mut buf).unwrap();
        let (name, ty) = *fields
            .get(&(tag as i32))
            .unwrap_or_else(|| panic!("field {tag} is not in the advertised schema"));
        let vals = out.entry(name.to_string()).or_default();
        match wire {
            WireType::SixtyFourBit => {
                assert_eq!(ty, Type::Double, "{name}");
                vals.push(f64::from_le_bytes(buf[..8].try_into().unwrap()));
                buf = &buf[8..];
            }
            WireType::ThirtyTwoBit => {
                assert_eq!(ty, Type::Float, "{name}");
                vals.push(f64::from(f32::from_le_bytes(buf[..4].try_into().unwrap())));
                buf = &buf[4..];
            }
            WireType::Varint => {
                let v = decode_varint(&mut buf).unwrap();
                vals.push(match ty {
                    Type::Sint32 | Type::Sint64 => ((v >> 1) as i64 ^ -((v & 1) as i64)) as f64,
                    _ => v as f64,
                });
            }
            WireType::LengthDelimited => {
                let len = decode_varint(&mut buf).unwrap() as usize;
                let (body, tail) = buf.split_at(len);
                match ty {
                    // A packed repeated float.
                    Type::Float => vals.extend(
                        body.chunks_exact(4)
                            .map(|c| f64::from(f32::from_le_bytes(c.try_into().unwrap()))),
                    ),
                    // Strings and embedded messages: counted.
                    _ => vals.push(len as f64),
                }
                buf = tail;
            }
            w => panic!("unexpected wire type {w:?}"),
        }
    }
    out
}

fn subscribe(ws: &mut Ws, channels: &HashMap<String, Channel>, topics: &[&str]) {
    let subs: Vec<Value> = topics
        .iter()
        .enumerate()
        .map(|(i, t)| json!({"id": i, "channelId": channels[*t].id}))
        .collect();
    ws.send(Message::Text(
        json!({"op": "subscribe", "subscriptions": subs})
            .to_string()
            .into(),
    ))
    .unwrap();
}

/// One binary `messageData`: subscription id, log time (ns) and payload.
fn message_data(m: &Message) -> Option<(u32, u64, &[u8])> {
    let Message::Binary(b) = m else { return None };
    if b.first() != Some(&1) || b.len() < 13 {
        return None;
    }
    let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
    let t = u64::from_le_bytes(b[5..13].try_into().unwrap());
    Some((sub, t, &b[13..]))
}

/// `key=value` of the daemon's "loop stopped" line.
fn stopped_field(stderr: &str, key: &str) -> u64 {
    let line = stderr
        .lines()
        .find(|l| l.contains("loop stopped"))
        .unwrap_or_else(|| panic!("no 'loop stopped' line in:\n{stderr}"));
    let v = line
        .split_whitespace()
        .find_map(|w| w.strip_prefix(&format!("{key}=")))
        .unwrap_or_else(|| panic!("no {key}= in {line}"));
    v.parse().unwrap()
}

#[test]
fn a_foxglove_client_sees_state_at_100_hz_and_scene_at_30_hz_while_the_arm_swings_up() {
    let _turn = turn();
    let f = Fixture::new();
    let (mut d, addr, rx) = start(&f, &["--duration", "4"]);
    let mut ws = connect(&addr);
    let topics = ["/pendubot/state", "/pendubot/scene"];
    let channels = advertised(
        &mut ws,
        &[
            "/pendubot/state",
            "/pendubot/mode",
            "/pendubot/timing",
            "/pendubot/scene",
            "/log",
        ],
    );
    assert_eq!(channels["/pendubot/state"].schema_name, "pendubot.State");
    assert_eq!(
        channels["/pendubot/scene"].schema_name,
        "foxglove.SceneUpdate"
    );
    subscribe(&mut ws, &channels, &topics);
    let state_desc = &channels["/pendubot/state"].messages["pendubot.State"];
    let scene_desc = &channels["/pendubot/scene"].messages["foxglove.SceneUpdate"];
    let mut states: Vec<(u64, HashMap<String, Vec<f64>>)> = Vec::new();
    let mut scenes: Vec<(u64, HashMap<String, Vec<f64>>)> = Vec::new();
    // Until the daemon closes the connection at its end (read errors), or 20 s.
    let give_up = Instant::now() + Duration::from_secs(20);
    while Instant::now() < give_up {
        let Ok(m) = ws.read() else { break };
        if let Some((sub, t, payload)) = message_data(&m) {
            match sub {
                0 => states.push((t, decode(state_desc, payload))),
                1 => scenes.push((t, decode(scene_desc, payload))),
                s => panic!("message for subscription {s}"),
            }
        }
    }
    let (code, _) = d.wait();
    let stderr = rest(&rx);
    assert_eq!(code, Some(0), "{stderr}");
    let rate = |v: &[(u64, HashMap<String, Vec<f64>>)]| {
        let span = (v.last().unwrap().0 - v[0].0) as f64 * 1e-9;
        (v.len() - 1) as f64 / span
    };
    assert!(states.len() > 200, "{} state messages", states.len());
    assert!(scenes.len() > 60, "{} scene messages", scenes.len());
    let (rs, rc) = (rate(&states), rate(&scenes));
    eprintln!(
        "live: {} states at {rs:.1} Hz, {} scenes at {rc:.1} Hz",
        states.len(),
        scenes.len()
    );
    assert!((95.0..=105.0).contains(&rs), "state at {rs} Hz");
    assert!((28.0..=32.0).contains(&rc), "scene at {rc} Hz");
    // Every scene update holds one entity (the arm).
    assert!(scenes.iter().all(|(_, s)| s["entities"].len() == 1));
    // x̂ moves: φ̂1 starts hanging (|φ1| ≈ π from upright) and ends balanced near 0.
    let phi1: Vec<f64> = states.iter().map(|(_, s)| s["x_hat"][0]).collect();
    let q: Vec<f64> = states
        .iter()
        .map(|(_, s)| s.get("q").map_or(0.0, |v| v[0]))
        .collect();
    assert!(phi1[0].abs() > 2.5, "first φ̂1 = {}", phi1[0]);
    assert!(
        phi1.last().unwrap().abs() < 0.2,
        "last φ̂1 = {}",
        phi1.last().unwrap()
    );
    assert_eq!(*q.last().unwrap(), -3.0, "ends in catch mode at A_u");
    let moved = phi1.windows(2).filter(|w| w[0] != w[1]).count();
    assert!(
        moved > states.len() / 4,
        "φ̂1 changed in only {moved} messages"
    );
}

#[test]
fn a_stalled_and_a_vanished_client_leave_the_loop_and_the_file_unchanged() {
    let _turn = turn();
    let f = Fixture::new();
    let run = |clients: bool| -> (u64, u64, u64, u64) {
        let logs = f.dir.path().join(if clients {
            "logs-clients"
        } else {
            "logs-alone"
        });
        std::fs::create_dir_all(&logs).unwrap();
        let mut d0 = Daemon::start_in(&f, &logs, &["--duration", "4"]);
        let stderr = d0.child.stderr.take().unwrap();
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        let addr = loop {
            let l = rx
                .recv_timeout(Duration::from_secs(30))
                .expect("live view address");
            if let Some(r) = l.split("Foxglove live view on ws://").nth(1) {
                break r.split_whitespace().next().unwrap().to_string();
            }
        };
        let mut held = Vec::new();
        if clients {
            let all = [
                "/pendubot/state",
                "/pendubot/mode",
                "/pendubot/timing",
                "/pendubot/scene",
                "/log",
            ];
            // A stalled client: subscribes to everything, then never reads again.
            let mut stalled = connect(&addr);
            let ch = advertised(&mut stalled, &all);
            subscribe(&mut stalled, &ch, &all);
            held.push(stalled);
            // A client that vanishes mid-stream: reads a little, then its socket is dropped
            // without a close frame.
            let mut gone = connect(&addr);
            let ch = advertised(&mut gone, &all);
            subscribe(&mut gone, &ch, &all);
            let mut n = 0;
            while n < 50 {
                if message_data(&gone.read().unwrap()).is_some() {
                    n += 1;
                }
            }
            drop(gone);
        }
        let (code, _) = d0.wait();
        let mut stderr = String::new();
        while let Ok(l) = rx.recv_timeout(Duration::from_secs(5)) {
            stderr.push_str(&l);
            stderr.push('\n');
        }
        drop(held);
        assert_eq!(code, Some(0), "{stderr}");
        let file = std::fs::read_dir(&logs)
            .unwrap()
            .map(|e| e.unwrap().path())
            // The directory also holds the instance lock file.
            .find(|p| p.extension().is_some_and(|e| e == "mcap"))
            .unwrap();
        let log = pendubot_log::read_log(&file).unwrap();
        (
            stopped_field(&stderr, "periods"),
            stopped_field(&stderr, "overruns"),
            stopped_field(&stderr, "drops"),
            log.states.len() as u64,
        )
    };
    let (p0, o0, d0, s0) = run(false);
    let (p1, o1, d1, s1) = run(true);
    eprintln!(
        "alone: periods {p0} overruns {o0} drops {d0} states {s0}; with clients: periods {p1} overruns {o1} drops {d1} states {s1}"
    );
    // Every period is in the file, with clients as without.
    assert_eq!(s0, p0);
    assert_eq!(s1, p1);
    assert_eq!(
        (d0, d1),
        (0, 0),
        "no record was dropped between loop and logger"
    );
    // Overruns on a shared 2-core VM vary from run to run: 0 to 23 in 4 s between identical
    // runs without clients (ten runs, 2026-12-15, with another build running). A loop that
    // waited for a stalled client would miss thousands; the clients may not add more than
    // that noise.
    assert!(
        o1 <= 2 * o0 + 20,
        "overruns {o1} with clients, {o0} without"
    );
}

#[test]
fn bare_connections_are_counted_in_a_few_warn_lines_not_an_error_each() {
    // Issue 23, row 14: each bare TCP connection to the live port (a port scan, a health
    // check) logged an unthrottled ERROR line: 300 connects, 301 lines.
    let _turn = turn();
    let f = Fixture::new();
    let (mut d, addr, rx) = start(&f, &[]);
    const N: u64 = 300;
    for _ in 0..N {
        drop(TcpStream::connect(&addr).unwrap());
    }
    // Time for the server to see each handshake fail (a hang guard, not a measurement).
    std::thread::sleep(Duration::from_secs(1));
    d.signal(nix::sys::signal::Signal::SIGTERM);
    let (code, _) = d.wait();
    let stderr = rest(&rx);
    assert_eq!(code, Some(0), "{stderr}");
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("live view: "))
        .collect();
    assert!(
        !stderr
            .lines()
            .any(|l| l.contains("ERROR") && l.contains("Dropping client")),
        "{stderr}"
    );
    assert!(
        (2..=6).contains(&lines.len()) && lines.iter().all(|l| l.contains("WARN")),
        "{lines:#?}"
    );
    // Every connection is accounted for: each interval's first message, plus its count.
    let firsts = lines
        .iter()
        .filter(|l| l.contains("Dropping client") && l.contains("are counted"))
        .count() as u64;
    let more: u64 = lines
        .iter()
        .filter_map(|l| {
            l.split("live view: ")
                .nth(1)?
                .split(" more messages")
                .next()
        })
        .filter_map(|n| n.parse::<u64>().ok())
        .sum();
    assert_eq!(firsts + more, N, "{lines:#?}");
    eprintln!(
        "{N} bare connections: {} lines\n{}",
        lines.len(),
        lines.join("\n")
    );
}

#[test]
fn a_busy_live_port_is_a_warning_naming_live_bind_and_the_rig_runs_on() {
    // Issue 21, item 8: the message named the address, not the key to change.
    let _turn = turn();
    let f = Fixture::new();
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap();
    let set = format!("live.bind=\"{addr}\"");
    let mut d = Daemon::start(&f, &["--duration", "1", "--set", &set]);
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(0), "{stderr}");
    let line = stderr
        .lines()
        .find(|l| l.contains("no live view"))
        .unwrap_or_else(|| panic!("{stderr}"));
    assert!(
        line.contains("WARN") && line.contains(&format!("live.bind = \"{addr}\"")),
        "{line}"
    );
    drop(taken);
}
