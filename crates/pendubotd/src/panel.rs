//! The live view's control surface (issue 21, `live.control = true`): the commands of the
//! control socket as Foxglove services, and its live keys as Foxglove parameters, so that the
//! app's service-call and parameter panels operate the rig. Both go through the same server
//! state as `pendubot ctl` ([`crate::control`]): the same validation, the same mailbox, the
//! same events in the log, with `foxglove` as their source.
//!
//! # Services
//!
//! `/pendubot/status`, `/pendubot/arm`, `/pendubot/disarm`, `/pendubot/swing-up`,
//! `/pendubot/hold`, `/pendubot/excite`, `/pendubot/stop`, `/pendubot/reset`: any JSON request
//! (`{}`); the response is the JSON reply the socket gives, and a refusal is a service-call
//! failure carrying the reason.
//!
//! # Parameters
//!
//! The live keys (`pendubot_config::live::LIVE_KEYS`) with the values in force. A set is
//! validated as `pendubot ctl set` is; a refused one is an error status to the client naming
//! the key and the reason, and the reply carries the values in force.
//!
//! The SDK's callbacks must not block: each request is served on a thread of its own (the
//! server state answers one request at a time, and a command waits for the loop's period).
//! Nothing here runs on the real-time thread.

use std::sync::{Arc, OnceLock};

use foxglove::Schema;
use foxglove::websocket::service::{Service, ServiceSchema};
use foxglove::websocket::{
    AnyClient, GetParametersResponder, Parameter, ParameterHandler, ParameterType, ParameterValue,
    SetParametersResponder,
};
use pendubot_control::operate::Command;
use pendubot_log::live::LiveControl;
use serde_json::{Value, json};

use crate::control::{Operations, serve};

/// Where the Foxglove requests go: the server state, once it is built (the live server starts
/// before the log's sink exists, and the state needs the sink's counters).
#[derive(Clone, Default)]
pub(crate) struct Panel {
    ops: Arc<OnceLock<Operations>>,
}

/// The request's source in the log's events.
const SOURCE: &str = "foxglove";

impl Panel {
    /// From now on, requests are served on `ops`.
    pub(crate) fn serve(&self, ops: &Operations) {
        let _ = self.ops.set(Arc::clone(ops));
    }

    /// The services and parameters to advertise.
    pub(crate) fn control(&self) -> LiveControl {
        let names = std::iter::once("status").chain(Command::NAMED.map(|(n, _)| n));
        let services = names
            .map(|name| {
                let panel = self.clone();
                let schema = ServiceSchema::new(format!("pendubot.{name}"))
                    .with_request("json", json_schema("pendubot.Request"))
                    .with_response("json", json_schema("pendubot.Reply"));
                Service::builder(format!("/pendubot/{name}"), schema).blocking_handler_fn(
                    move |_request| {
                        let r = panel.request(&json!({ "command": name }));
                        if r["ok"] == json!(true) {
                            Ok(r.to_string().into_bytes())
                        } else {
                            Err(r["error"].as_str().unwrap_or("refused").to_string())
                        }
                    },
                )
            })
            .collect();
        LiveControl {
            services,
            parameters: Arc::new(self.clone()),
        }
    }

    /// The reply to `req` (a request of the control socket's protocol).
    fn request(&self, req: &Value) -> Value {
        match self.ops.get() {
            Some(ops) => serve(ops, req, SOURCE),
            None => {
                json!({"ok": false, "kind": "refused", "error": "the daemon is starting; try again"})
            }
        }
    }

    /// The live keys in force among `names` (all of them when empty).
    fn values(&self, names: &[String]) -> Vec<Parameter> {
        let Some(ops) = self.ops.get() else {
            return Vec::new();
        };
        let values = ops
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .live_values();
        values
            .into_iter()
            .filter(|(k, _)| names.is_empty() || names.iter().any(|n| n == k))
            .map(|(k, v)| parameter(k, &v))
            .collect()
    }
}

/// A JSON object's schema named `name` (requests take no fields: `{}`).
fn json_schema(name: &str) -> Schema {
    Schema::new(name, "jsonschema", &br#"{"type": "object"}"#[..])
}

/// A live key's value (its TOML text) as a Foxglove parameter: booleans and whole numbers as
/// such, the rest as floats.
fn parameter(key: &str, text: &str) -> Parameter {
    let (r#type, value) = match (text.parse::<bool>(), text.parse::<i64>()) {
        (Ok(b), _) => (None, ParameterValue::Bool(b)),
        (_, Ok(i)) if !is_float(key) => (None, ParameterValue::Integer(i)),
        _ => (
            Some(ParameterType::Float64),
            ParameterValue::Float64(text.parse().unwrap_or(f64::NAN)),
        ),
    };
    Parameter {
        name: key.to_string(),
        r#type,
        value: Some(value),
    }
}

/// Whether the live key is a float in its TOML form.
fn is_float(key: &str) -> bool {
    matches!(key, "planner.backoff_s" | "live.state_rate_hz")
}

/// A parameter's value as the TOML text `pendubot ctl set` takes; None for a value no live
/// key has (an array, a map, none).
fn toml_text(v: Option<&ParameterValue>) -> Option<String> {
    match v? {
        ParameterValue::Bool(b) => Some(b.to_string()),
        ParameterValue::Integer(i) => Some(i.to_string()),
        ParameterValue::Float64(f) => Some(format!("{f:?}")),
        ParameterValue::String(s) => Some(s.clone()),
        ParameterValue::Array(_) | ParameterValue::Dict(_) => None,
    }
}

impl ParameterHandler for Panel {
    fn get(
        &self,
        _client: AnyClient,
        names: Vec<String>,
        _request_id: Option<String>,
        responder: GetParametersResponder,
    ) {
        let panel = self.clone();
        std::thread::spawn(move || responder.respond(panel.values(&names)));
    }

    fn set(
        &self,
        client: AnyClient,
        parameters: Vec<Parameter>,
        _request_id: Option<String>,
        responder: SetParametersResponder,
    ) {
        let panel = self.clone();
        std::thread::spawn(move || {
            let mut names = Vec::new();
            for p in parameters {
                let Some(text) = toml_text(p.value.as_ref()) else {
                    client.send_error(format!("{}: not a value a live key takes", p.name));
                    continue;
                };
                let r =
                    panel.request(&json!({"command": "set", "arg": format!("{}={text}", p.name)}));
                if r["ok"] != json!(true) {
                    client.send_error(r["error"].as_str().unwrap_or("refused").to_string());
                }
                names.push(p.name);
            }
            responder.respond(panel.values(&names));
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_convert_both_ways() {
        let p = parameter("planner.enabled", "false");
        assert_eq!(p.value, Some(ParameterValue::Bool(false)));
        let p = parameter("throw.family_retries", "2");
        assert_eq!(p.value, Some(ParameterValue::Integer(2)));
        let p = parameter("planner.backoff_s", "2");
        assert_eq!(
            (p.r#type, p.value),
            (
                Some(ParameterType::Float64),
                Some(ParameterValue::Float64(2.0))
            )
        );
        assert_eq!(
            toml_text(Some(&ParameterValue::Float64(2.0))).as_deref(),
            Some("2.0")
        );
        assert_eq!(
            toml_text(Some(&ParameterValue::Bool(true))).as_deref(),
            Some("true")
        );
        assert_eq!(toml_text(Some(&ParameterValue::Array(vec![]))), None);
        assert_eq!(toml_text(None), None);
    }
}
