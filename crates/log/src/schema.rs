//! Topics, schema names and the schemas stored in the file, and the Foxglove messages the
//! writer derives (scene and log).
//!
//! `pendubot.*` are protobuf messages described in [`crate::proto`] (field names as in
//! [`crate::records`], except `ModeChange.from_q/to_q` → `from`/`to`). `/pendubot/scene` and
//! `/log` are Foxglove's well-known `foxglove.SceneUpdate` and `foxglove.Log` in protobuf, with
//! the SDK's schemas, so Foxglove's 3D and Log panels read them directly. Logs written before
//! the protobuf encoding hold the same shapes in JSON; [`crate::reader`] reads both.

use foxglove::messages::{
    Color, LinePrimitive, Log, Point3, Pose, Quaternion, SceneEntity, SceneUpdate, Timestamp,
    Vector3, line_primitive,
};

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
/// Topic of the daemon's [`crate::DaemonEvent`]s (issue 21; logs written before have none).
pub const TOPIC_EVENT: &str = "/pendubot/event";
/// The topics every pendubot log has, in channel order (and [`TOPIC_EVENT`] after them in
/// logs written since issue 21).
pub const TOPICS: [&str; 5] = [
    TOPIC_STATE,
    TOPIC_MODE,
    TOPIC_TIMING,
    TOPIC_SCENE,
    TOPIC_LOG,
];

/// A topic of the log, in channel order: the one list the writer's and the live view's
/// channels are made from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// [`TOPIC_STATE`].
    State,
    /// [`TOPIC_MODE`].
    Mode,
    /// [`TOPIC_TIMING`].
    Timing,
    /// [`TOPIC_SCENE`].
    Scene,
    /// [`TOPIC_LOG`].
    Log,
    /// [`TOPIC_EVENT`].
    Event,
}

impl Topic {
    /// All topics, in channel order (that of [`TOPICS`], then [`TOPIC_EVENT`]).
    pub const ALL: [Topic; 6] = [
        Topic::State,
        Topic::Mode,
        Topic::Timing,
        Topic::Scene,
        Topic::Log,
        Topic::Event,
    ];

    /// The topic's position in [`Topic::ALL`] and [`TOPICS`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The topic's name, e.g. `"/pendubot/state"`.
    pub const fn name(self) -> &'static str {
        match self {
            Topic::Event => TOPIC_EVENT,
            _ => TOPICS[self.index()],
        }
    }

    /// The schema name of the topic ([`schema_name`]).
    pub fn schema_name(self) -> &'static str {
        schema_name(self.name())
    }

    /// Schema encoding, schema data and message encoding ([`channel_schema`]).
    pub fn channel_schema(self) -> (&'static str, Vec<u8>, &'static str) {
        channel_schema(self.name())
    }
}

/// Name of the attachment holding the resolved configuration.
pub const CONFIG_ATTACHMENT: &str = "config.toml";
/// Name of the metadata record describing the run (also holds `config.toml`).
pub const RUN_METADATA: &str = "pendubot";
/// Name of the metadata record a file gets when it is finished: its state samples (`states`)
/// and the `t` of the first and last (`first_t`, `last_t`, s), so a directory of rotated files
/// is listed from the summaries alone ([`crate::parts`]).
pub const PART_METADATA: &str = "pendubot.part";
/// The frame the scene is drawn in.
pub const SCENE_FRAME: &str = "pendubot";

/// Schema name of a topic.
pub fn schema_name(topic: &str) -> &'static str {
    match topic {
        TOPIC_STATE => "pendubot.State",
        TOPIC_MODE => "pendubot.ModeChange",
        TOPIC_TIMING => "pendubot.Timing",
        TOPIC_SCENE => "foxglove.SceneUpdate",
        TOPIC_EVENT => "pendubot.Event",
        _ => "foxglove.Log",
    }
}

/// Schema encoding, schema data and message encoding of a topic, as the writer stores them.
pub fn channel_schema(topic: &str) -> (&'static str, Vec<u8>, &'static str) {
    use foxglove::Encode;
    let wk = |s: Option<foxglove::Schema>| s.map(|s| s.data.into_owned()).unwrap_or_default();
    let data = match topic {
        TOPIC_SCENE => wk(SceneUpdate::get_schema()),
        TOPIC_LOG => wk(Log::get_schema()),
        _ => crate::proto::pendubot_descriptor_set(),
    };
    ("protobuf", data, "protobuf")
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

fn timestamp(ns: u64) -> Timestamp {
    let sec = u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX);
    Timestamp::new(sec, (ns % 1_000_000_000) as u32)
}

fn link(from: [f64; 3], to: [f64; 3], rgba: [f64; 4]) -> LinePrimitive {
    let p = |p: [f64; 3]| Point3 {
        x: p[0],
        y: p[1],
        z: p[2],
    };
    LinePrimitive {
        r#type: line_primitive::Type::LineStrip as i32,
        pose: Some(Pose {
            position: Some(Vector3 {
                x: 0.0,
                y: 0.0,
                z: 0.0,
            }),
            orientation: Some(Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            }),
        }),
        thickness: 0.02,
        scale_invariant: false,
        points: vec![p(from), p(to)],
        color: Some(Color {
            r: rgba[0],
            g: rgba[1],
            b: rgba[2],
            a: rgba[3],
        }),
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

/// The `foxglove.SceneUpdate` showing both links at log time `ns`.
pub fn scene_update(ns: u64, l1: f64, l2: f64, phi1: f64, phi2: f64) -> SceneUpdate {
    let (elbow, tip) = link_points(l1, l2, phi1, phi2);
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp: Some(timestamp(ns)),
            frame_id: SCENE_FRAME.to_string(),
            id: "pendubot".to_string(),
            lifetime: None,
            frame_locked: false,
            metadata: Vec::new(),
            arrows: Vec::new(),
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines: vec![
                link([0.0, 0.0, 0.0], elbow, [0.2, 0.4, 0.9, 1.0]),
                link(elbow, tip, [0.9, 0.4, 0.2, 1.0]),
            ],
            triangles: Vec::new(),
            texts: Vec::new(),
            models: Vec::new(),
        }],
    }
}

/// A `foxglove.Log` message (`level` is the `foxglove.LogLevel` value).
pub fn log_message(ns: u64, level: u8, message: &str, name: &str) -> Log {
    Log {
        timestamp: Some(timestamp(ns)),
        level: i32::from(level),
        message: message.to_string(),
        name: name.to_string(),
        file: String::new(),
        line: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_are_in_channel_order() {
        for (i, t) in Topic::ALL.iter().enumerate() {
            assert_eq!(t.index(), i);
            assert_eq!(t.name(), TOPICS.get(i).copied().unwrap_or(TOPIC_EVENT));
        }
        assert_eq!(Topic::Scene.schema_name(), "foxglove.SceneUpdate");
    }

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
        let ent = &v.entities[0];
        let ts = ent.timestamp.unwrap();
        assert_eq!((ts.sec(), ts.nsec()), (1, 500_000_000));
        assert_eq!(ent.frame_id, SCENE_FRAME);
        assert_eq!(ent.lines.len(), 2);
        assert_eq!(ent.lines[0].points[0].z, 0.0);
        assert!((ent.lines[1].points[1].z - 0.5).abs() < 1e-12);
        assert_eq!(ent.lines[0].points[1], ent.lines[1].points[0]);
    }
}
