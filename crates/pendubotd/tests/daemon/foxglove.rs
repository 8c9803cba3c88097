//! The live view's control surface (issue 21, `live.control`), driven by a scripted client
//! speaking the Foxglove WebSocket protocol v1 as the app does: service calls (binary
//! `serviceCallRequest`, JSON requests) and `getParameters` / `setParameters`. With
//! `live.control = false` the same calls are refused by the server. Waits have generous
//! timeouts that only guard against a hang.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use pendubot_log::read_log;
use serde_json::{Value, json};
use tungstenite::Message;

use super::Fixture;
use super::ctl::cmd;
use super::live::{Ws, connect, rest, start};
use super::process::turn;

/// What the client has heard from the server.
#[derive(Default)]
struct Heard {
    capabilities: Vec<String>,
    /// Service name → id.
    services: HashMap<String, u64>,
    /// Text messages not yet taken.
    texts: Vec<Value>,
}

/// Reads one message into `heard`; binary ones are returned.
fn read_one(ws: &mut Ws, heard: &mut Heard) -> Option<Vec<u8>> {
    match ws.read().expect("the server stays connected") {
        Message::Text(t) => {
            let v: Value = serde_json::from_str(&t).unwrap();
            match v["op"].as_str() {
                Some("serverInfo") => {
                    heard.capabilities = v["capabilities"]
                        .as_array()
                        .into_iter()
                        .flatten()
                        .map(|c| c.as_str().unwrap().to_string())
                        .collect();
                }
                Some("advertiseServices") => {
                    for s in v["services"].as_array().unwrap() {
                        heard.services.insert(
                            s["name"].as_str().unwrap().into(),
                            s["id"].as_u64().unwrap(),
                        );
                    }
                }
                _ => heard.texts.push(v),
            }
            None
        }
        Message::Binary(b) => Some(b.to_vec()),
        _ => None,
    }
}

/// Reads until a text message with op `op` (and `pred`) arrives; it is taken.
fn wait_text(ws: &mut Ws, heard: &mut Heard, op: &str, pred: impl Fn(&Value) -> bool) -> Value {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        if let Some(i) = heard.texts.iter().position(|v| v["op"] == op && pred(v)) {
            return heard.texts.remove(i);
        }
        assert!(Instant::now() < deadline, "no {op}: {:?}", heard.texts);
        read_one(ws, heard);
    }
}

/// Calls service `id` with `{}`: Ok(the JSON response) or Err(the failure's message).
fn call_service(ws: &mut Ws, heard: &mut Heard, id: u32, call: u32) -> Result<Value, String> {
    let mut b = vec![2u8];
    b.extend_from_slice(&id.to_le_bytes());
    b.extend_from_slice(&call.to_le_bytes());
    b.extend_from_slice(&4u32.to_le_bytes());
    b.extend_from_slice(b"json{}");
    ws.send(Message::Binary(b.into())).unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        assert!(Instant::now() < deadline, "no answer to call {call}");
        if let Some(i) = heard
            .texts
            .iter()
            .position(|v| v["op"] == "serviceCallFailure" && v["callId"] == call)
        {
            let v = heard.texts.remove(i);
            return Err(v["message"].as_str().unwrap().to_string());
        }
        if let Some(b) = read_one(ws, heard)
            && b[0] == 3
            && u32::from_le_bytes(b[5..9].try_into().unwrap()) == call
        {
            let n = u32::from_le_bytes(b[9..13].try_into().unwrap()) as usize;
            assert_eq!(&b[13..13 + n], b"json");
            return Ok(serde_json::from_slice(&b[13 + n..]).unwrap());
        }
    }
}

fn send_json(ws: &mut Ws, v: &Value) {
    ws.send(Message::Text(v.to_string().into())).unwrap();
}

/// The parameters of a `parameterValues` reply, by name.
fn values(reply: &Value) -> HashMap<String, Value> {
    reply["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p["name"].as_str().unwrap().to_string(), p["value"].clone()))
        .collect()
}

/// The service names of the shipped layout's CallService panels.
fn layout_services() -> Vec<String> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let text = std::fs::read_to_string(root.join("docs/foxglove/pendubot.json")).unwrap();
    let layout: Value = serde_json::from_str(&text).unwrap();
    layout["configById"]
        .as_object()
        .unwrap()
        .iter()
        .filter(|(id, _)| id.starts_with("CallService!"))
        .map(|(_, c)| c["serviceName"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn foxglove_services_and_parameters_operate_the_rig_and_the_log_shows_it() {
    let _turn = turn();
    let f = Fixture::new();
    let sock = f.socket();
    let (mut d, addr, rx) = start(
        &f,
        &[
            "--set",
            "daemon.start=\"disarmed\"",
            "--set",
            "live.control=true",
        ],
    );
    d.wait_note("READY=1");
    let mut ws = connect(&addr);
    let mut heard = Heard::default();
    let deadline = Instant::now() + Duration::from_secs(30);
    while heard.services.len() < 8 {
        assert!(Instant::now() < deadline, "services: {:?}", heard.services);
        read_one(&mut ws, &mut heard);
    }
    for cap in ["services", "parameters"] {
        assert!(
            heard.capabilities.iter().any(|c| c == cap),
            "{:?}",
            heard.capabilities
        );
    }
    let services = layout_services();
    assert!(services.len() >= 5, "{services:?}");
    for s in &services {
        assert!(
            heard.services.contains_key(s),
            "the layout's {s} is not offered"
        );
    }
    let id = |heard: &Heard, name: &str| heard.services[&format!("/pendubot/{name}")] as u32;

    // The live keys as parameters.
    send_json(
        &mut ws,
        &json!({"op": "getParameters", "parameterNames": [], "id": "g1"}),
    );
    let got = values(&wait_text(&mut ws, &mut heard, "parameterValues", |v| {
        v["id"] == "g1"
    }));
    assert_eq!(got["planner.enabled"], json!(true), "{got:?}");
    assert_eq!(got["throw.family_retries"], json!(1), "{got:?}");

    // swing-up: armed.
    let r = {
        let i = id(&heard, "swing-up");
        call_service(&mut ws, &mut heard, i, 1)
    }
    .unwrap();
    assert_eq!(
        (r["ok"].clone(), r["state"].clone()),
        (json!(true), json!("armed")),
        "{r}"
    );
    // A refusal is a failure with the reason.
    let e = {
        let i = id(&heard, "arm");
        call_service(&mut ws, &mut heard, i, 2)
    }
    .unwrap_err();
    assert!(e.contains("already armed"), "{e}");

    // planner.enabled = false, then read back.
    send_json(
        &mut ws,
        &json!({"op": "setParameters", "parameters": [{"name": "planner.enabled", "value": false}], "id": "s1"}),
    );
    let set = values(&wait_text(&mut ws, &mut heard, "parameterValues", |v| {
        v["id"] == "s1"
    }));
    assert_eq!(set["planner.enabled"], json!(false), "{set:?}");
    send_json(
        &mut ws,
        &json!({"op": "getParameters", "parameterNames": ["planner.enabled"], "id": "g2"}),
    );
    let got = values(&wait_text(&mut ws, &mut heard, "parameterValues", |v| {
        v["id"] == "g2"
    }));
    assert_eq!(got["planner.enabled"], json!(false));
    // The socket agrees: one server state.
    let s = super::ctl::call(&sock, &json!({"command": "get", "key": "planner.enabled"}));
    assert_eq!(s["value"], "false", "{s}");

    // A read-only key and an out-of-range value: an error status naming the key.
    send_json(
        &mut ws,
        &json!({"op": "setParameters", "parameters": [{"name": "rt.period_us", "value": 1000}], "id": "s2"}),
    );
    let e = wait_text(&mut ws, &mut heard, "status", |v| v["level"] == 2);
    assert!(
        e["message"]
            .as_str()
            .unwrap()
            .contains("rt.period_us is read-only"),
        "{e}"
    );
    send_json(
        &mut ws,
        &json!({"op": "setParameters", "parameters": [{"name": "throw.family_retries", "value": 99}], "id": "s3"}),
    );
    let e = wait_text(&mut ws, &mut heard, "status", |v| v["level"] == 2);
    assert!(
        e["message"]
            .as_str()
            .unwrap()
            .contains("throw.family_retries"),
        "{e}"
    );
    let kept = values(&wait_text(&mut ws, &mut heard, "parameterValues", |v| {
        v["id"] == "s3"
    }));
    assert_eq!(kept["throw.family_retries"], json!(1), "{kept:?}");

    let r = {
        let i = id(&heard, "stop");
        call_service(&mut ws, &mut heard, i, 3)
    }
    .unwrap();
    assert_eq!(r["state"], "stopping", "{r}");
    let (code, _) = d.wait();
    let stderr = rest(&rx);
    assert_eq!(code, Some(0), "stderr:\n{stderr}");

    let log = read_log(&f.log_files()[0]).unwrap();
    assert!(log.summary_present);
    let ours: Vec<(&str, &str, f64)> = log
        .events
        .iter()
        .filter(|e| e.source == "foxglove")
        .map(|e| (e.kind.as_str(), e.command.as_str(), e.value))
        .filter(|(k, _, _)| *k != "refused")
        .map(|(k, c, v)| (k, c, if v.is_nan() { -1.0 } else { v }))
        .collect();
    assert_eq!(
        ours,
        [
            ("state", "swing-up", -1.0),
            ("parameter", "planner.enabled", 0.0),
            ("state", "stop", -1.0),
        ]
    );
    assert!(
        log.logs
            .iter()
            .any(|l| l.message == "daemon: planner.enabled set to 0 (from foxglove)"),
        "{:?}",
        log.logs
    );
}

#[test]
fn with_live_control_off_the_same_calls_are_refused() {
    let _turn = turn();
    let f = Fixture::new();
    let sock = f.socket();
    let (mut d, addr, rx) = start(&f, &["--set", "daemon.start=\"disarmed\""]);
    d.wait_note("READY=1");
    let mut ws = connect(&addr);
    let mut heard = Heard::default();
    send_json(
        &mut ws,
        &json!({"op": "getParameters", "parameterNames": [], "id": "g1"}),
    );
    let e = wait_text(&mut ws, &mut heard, "status", |v| v["level"] == 2);
    assert!(e["message"].as_str().unwrap().contains("parameters"), "{e}");
    assert!(heard.capabilities.is_empty(), "{:?}", heard.capabilities);
    assert!(heard.services.is_empty(), "{:?}", heard.services);
    send_json(
        &mut ws,
        &json!({"op": "setParameters", "parameters": [{"name": "planner.enabled", "value": false}], "id": "s1"}),
    );
    let e = wait_text(&mut ws, &mut heard, "status", |v| v["level"] == 2);
    assert!(e["message"].as_str().unwrap().contains("parameters"), "{e}");
    // Whatever service id the client tries.
    for call in 1..=8 {
        let e = call_service(&mut ws, &mut heard, call, call).unwrap_err();
        assert!(e.contains("does not support services"), "{e}");
    }
    // Nothing moved: still disarmed, the planner as it was.
    let s = cmd(&sock, "status");
    assert_eq!(s["state"], "disarmed", "{s}");
    let g = super::ctl::call(&sock, &json!({"command": "get", "key": "planner.enabled"}));
    assert_eq!(g["value"], "true", "{g}");
    assert_eq!(cmd(&sock, "stop")["ok"], json!(true));
    let (code, _) = d.wait();
    let stderr = rest(&rx);
    assert_eq!(code, Some(0), "stderr:\n{stderr}");
    let log = read_log(&f.log_files()[0]).unwrap();
    assert!(log.events.iter().all(|e| e.source != "foxglove"));
    assert!(log.states.iter().all(|s| s.u == 0.0));
}
