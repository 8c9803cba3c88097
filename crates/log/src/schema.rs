//! Topics, schema names, the JSON schemas stored in the file, and the JSON shape of the
//! messages the writer derives (Foxglove scene and log).
//!
//! `pendubot.*` schemas describe our records as serialised by serde (field names as in
//! [`crate::records`], except `ModeChange.from_q/to_q` → `from`/`to`). `foxglove.SceneUpdate`
//! and `foxglove.Log` follow Foxglove's well-known JSON schemas (time as `{sec, nsec}`, log level
//! as the `foxglove.LogLevel` integer), so Foxglove's 3D and Log panels read them directly.

use serde_json::{Value, json};

/// Topic of [`crate::StateSample`]s.
pub const TOPIC_STATE: &str = "/pendubot/state";
/// Topic of [`crate::ModeChange`]s.
pub const TOPIC_MODE: &str = "/pendubot/mode";
/// Topic of [`crate::TimingSnapshot`]s.
pub const TOPIC_TIMING: &str = "/pendubot/timing";
/// Topic of the derived `foxglove.SceneUpdate`s.
pub const TOPIC_SCENE: &str = "/pendubot/scene";
/// Topic of `foxglove.Log` lines.
pub const TOPIC_LOG: &str = "/log";
/// All topics a pendubot log has, in channel order.
pub const TOPICS: [&str; 5] = [
    TOPIC_STATE,
    TOPIC_MODE,
    TOPIC_TIMING,
    TOPIC_SCENE,
    TOPIC_LOG,
];

/// Name of the attachment holding the resolved configuration.
pub const CONFIG_ATTACHMENT: &str = "config.toml";
/// Name of the metadata record describing the run (also holds `config.toml`).
pub const RUN_METADATA: &str = "pendubot";
/// The frame the scene is drawn in.
pub const SCENE_FRAME: &str = "pendubot";

/// Schema name of a topic.
pub fn schema_name(topic: &str) -> &'static str {
    match topic {
        TOPIC_STATE => "pendubot.State",
        TOPIC_MODE => "pendubot.ModeChange",
        TOPIC_TIMING => "pendubot.Timing",
        TOPIC_SCENE => "foxglove.SceneUpdate",
        _ => "foxglove.Log",
    }
}

fn num() -> Value {
    json!({"type": "number"})
}
fn int() -> Value {
    json!({"type": "integer"})
}
fn num_array(n: usize) -> Value {
    json!({"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n})
}
fn time() -> Value {
    json!({"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0},
           "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}})
}
fn stats() -> Value {
    json!({"type": "object", "description": "ns",
           "properties": {"min": int(), "p50": int(), "p99": int(), "max": int()}})
}

/// The jsonschema of a topic, as stored in the file.
pub fn schema_json(topic: &str) -> Value {
    match topic {
        TOPIC_STATE => json!({
            "title": "pendubot.State",
            "description": "One control period. x = [phi1, dphi1, phi2, dphi2] (rad, rad/s), phi1 from upright, phi2 relative to link 1; t in s since the run start; torques in N m.",
            "type": "object",
            "properties": {
                "t": num(), "x_hat": num_array(4), "phi_meas": num_array(2), "u": num(),
                "q": int(), "p": int(), "tau": num(), "v_u": num(), "v_r": num(), "w_r": num()
            }
        }),
        TOPIC_MODE => json!({
            "title": "pendubot.ModeChange",
            "description": "A jump of the hybrid supervisor.",
            "type": "object",
            "properties": {"t": num(), "from": int(), "to": int(), "p": int(),
                           "reason": {"type": "string"}}
        }),
        TOPIC_TIMING => json!({
            "title": "pendubot.Timing",
            "description": "Loop timing over about one second; drops counts log records lost since the start.",
            "type": "object",
            "properties": {"t": num(), "cycles": int(), "overruns": int(), "skipped": int(),
                           "drops": int(), "latency_ns": stats(), "compute_ns": stats()}
        }),
        TOPIC_SCENE => scene_update_schema(),
        _ => log_schema(),
    }
}

fn vector3() -> Value {
    json!({"type": "object", "properties": {"x": num(), "y": num(), "z": num()}})
}
fn quaternion() -> Value {
    json!({"type": "object", "properties": {"x": num(), "y": num(), "z": num(), "w": num()}})
}
fn color() -> Value {
    json!({"type": "object", "properties": {"r": num(), "g": num(), "b": num(), "a": num()}})
}

fn scene_update_schema() -> Value {
    let pose = json!({"type": "object", "properties": {"position": vector3(), "orientation": quaternion()}});
    let line = json!({
        "title": "foxglove.LinePrimitive",
        "type": "object",
        "properties": {
            "type": {"title": "foxglove.LineType", "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST",
                     "oneOf": [{"title": "LINE_STRIP", "const": 0}, {"title": "LINE_LOOP", "const": 1},
                               {"title": "LINE_LIST", "const": 2}]},
            "pose": pose,
            "thickness": num(),
            "scale_invariant": {"type": "boolean"},
            "points": {"type": "array", "items": vector3()},
            "color": color(),
            "colors": {"type": "array", "items": color()},
            "indices": {"type": "array", "items": int()}
        }
    });
    let any_array = json!({"type": "array", "items": {"type": "object"}});
    json!({
        "title": "foxglove.SceneUpdate",
        "description": "An update to the entities displayed in a 3D scene",
        "type": "object",
        "properties": {
            "deletions": any_array,
            "entities": {"type": "array", "items": {
                "title": "foxglove.SceneEntity",
                "type": "object",
                "properties": {
                    "timestamp": time(), "frame_id": {"type": "string"}, "id": {"type": "string"},
                    "lifetime": time(), "frame_locked": {"type": "boolean"},
                    "metadata": any_array, "arrows": any_array, "cubes": any_array,
                    "spheres": any_array, "cylinders": any_array,
                    "lines": {"type": "array", "items": line},
                    "triangles": any_array, "texts": any_array, "models": any_array
                }
            }}
        }
    })
}

fn log_schema() -> Value {
    json!({
        "title": "foxglove.Log",
        "description": "A log message",
        "type": "object",
        "properties": {
            "timestamp": time(),
            "level": {"title": "foxglove.LogLevel",
                      "oneOf": [{"title": "UNKNOWN", "const": 0}, {"title": "DEBUG", "const": 1},
                                {"title": "INFO", "const": 2}, {"title": "WARNING", "const": 3},
                                {"title": "ERROR", "const": 4}, {"title": "FATAL", "const": 5}]},
            "message": {"type": "string"},
            "name": {"type": "string"},
            "file": {"type": "string"},
            "line": {"type": "integer", "minimum": 0}
        }
    })
}

/// A Foxglove time from ns.
pub fn foxglove_time(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// Elbow and tip positions in the scene frame for link lengths `l1`, `l2` and angles φ1 (from
/// upright) and φ2 (relative to link 1), m.
///
/// The arm swings in the x–z plane with z up, seen from −y (x to the right): a positive
/// (counter-clockwise) angle turns a link from +z towards −x.
pub fn link_points(l1: f64, l2: f64, phi1: f64, phi2: f64) -> ([f64; 3], [f64; 3]) {
    let elbow = [-l1 * phi1.sin(), 0.0, l1 * phi1.cos()];
    let a = phi1 + phi2;
    let tip = [elbow[0] - l2 * a.sin(), 0.0, elbow[2] + l2 * a.cos()];
    (elbow, tip)
}

fn point(p: [f64; 3]) -> Value {
    json!({"x": p[0], "y": p[1], "z": p[2]})
}

fn link(from: [f64; 3], to: [f64; 3], rgba: [f64; 4]) -> Value {
    json!({
        "type": 0,
        "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                 "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
        "thickness": 0.02,
        "scale_invariant": false,
        "points": [point(from), point(to)],
        "color": {"r": rgba[0], "g": rgba[1], "b": rgba[2], "a": rgba[3]},
        "colors": [],
        "indices": []
    })
}

/// The `foxglove.SceneUpdate` showing both links at log time `ns`.
pub fn scene_update(ns: u64, l1: f64, l2: f64, phi1: f64, phi2: f64) -> Value {
    let (elbow, tip) = link_points(l1, l2, phi1, phi2);
    json!({
        "deletions": [],
        "entities": [{
            "timestamp": foxglove_time(ns),
            "frame_id": SCENE_FRAME,
            "id": "pendubot",
            "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": false,
            "metadata": [],
            "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
            "lines": [
                link([0.0, 0.0, 0.0], elbow, [0.2, 0.4, 0.9, 1.0]),
                link(elbow, tip, [0.9, 0.4, 0.2, 1.0])
            ],
            "triangles": [], "texts": [], "models": []
        }]
    })
}

/// A `foxglove.Log` message.
pub fn log_message(ns: u64, level: u8, message: &str, name: &str) -> Value {
    json!({"timestamp": foxglove_time(ns), "level": level, "message": message,
           "name": name, "file": "", "line": 0})
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upright_arm_points_straight_up_and_a_quarter_turn_points_left() {
        let (e, t) = link_points(0.2, 0.3, 0.0, 0.0);
        assert_eq!(e, [0.0, 0.0, 0.2]);
        assert!((t[2] - 0.5).abs() < 1e-12 && t[0].abs() < 1e-12);
        let (e, t) = link_points(
            0.2,
            0.3,
            std::f64::consts::FRAC_PI_2,
            -std::f64::consts::FRAC_PI_2,
        );
        assert!((e[0] + 0.2).abs() < 1e-12 && e[2].abs() < 1e-12);
        // Link 2 relative to link 1 undoes the turn: it points up from the elbow.
        assert!((t[0] + 0.2).abs() < 1e-12 && (t[2] - 0.3).abs() < 1e-12);
    }

    #[test]
    fn scene_update_has_two_lines_from_the_origin_through_the_elbow() {
        let v = scene_update(1_500_000_000, 0.2, 0.3, 0.0, 0.0);
        let ent = &v["entities"][0];
        assert_eq!(ent["timestamp"]["sec"], 1);
        assert_eq!(ent["timestamp"]["nsec"], 500_000_000);
        assert_eq!(ent["frame_id"], SCENE_FRAME);
        let lines = ent["lines"].as_array().unwrap();
        assert_eq!(lines.len(), 2);
        assert_eq!(lines[0]["points"][0]["z"], 0.0);
        assert_eq!(lines[0]["points"][1], lines[1]["points"][0]);
    }
}
