//! Integration tests of `pendubot identify`, `plot`, `log` and the Foxglove layout: they run
//! the built binary on logs that `pendubot sim` writes with the daemon's MCAP writer.

use crate::common::{Png, config, ok, pendubot, root};
use prost::Message as _;
use serde_json::Value;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// θ1..θ7 of config/pendubot.toml [plant] (the paper's).
const NOMINAL: [f64; 7] = [0.0266, 0.0092, 0.0074, 0.1803, 0.0634, 0.0130, 0.0042];

/// The true plant: the nominal θ changed by `percent`, as `--set sim.plant.thetaN=…`.
fn true_plant(percent: [f64; 7]) -> ([f64; 7], Vec<String>) {
    let mut theta = [0.0; 7];
    let mut sets = Vec::new();
    for i in 0..7 {
        theta[i] = NOMINAL[i] * (1.0 + percent[i] / 100.0);
        sets.push("--set".to_string());
        sets.push(format!("sim.plant.theta{}={}", i + 1, theta[i]));
    }
    (theta, sets)
}

fn excite(log: &Path, sets: &[String], seed: u64) {
    let mut args: Vec<String> = ["sim", "--config", &config(), "--mode", "excite"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    args.extend(["--duration", "15", "--seed"].map(String::from));
    args.push(seed.to_string());
    args.push("--log".into());
    args.push(log.display().to_string());
    args.extend(sets.iter().cloned());
    ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
}

fn identified(log: &Path) -> [f64; 7] {
    let v: Value = serde_json::from_str(&ok(&["identify", log.to_str().unwrap(), "--json"]))
        .expect("identify --json prints JSON");
    assert!(
        v["fit"]["relative_residual"].as_f64().unwrap() < 0.05,
        "{v}"
    );
    std::array::from_fn(|i| {
        v["theta"][format!("theta{}", i + 1)]
            .as_f64()
            .expect("theta1..theta7 in the JSON")
    })
}

#[test]
fn identification_recovers_theta_of_two_mismatched_plants_from_quantized_angles() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ([20.0, -20.0, 20.0, -20.0, 20.0, -20.0, 20.0], 3),
        ([-15.0, 10.0, -20.0, 20.0, -5.0, 20.0, -20.0], 11),
    ];
    for (k, (percent, seed)) in cases.iter().enumerate() {
        let (truth, sets) = true_plant(*percent);
        let log = dir.path().join(format!("excite{k}.mcap"));
        excite(&log, &sets, *seed);
        let theta = identified(&log);
        for i in 0..7 {
            let err = (theta[i] / truth[i] - 1.0).abs();
            let tol = if i < 5 { 0.02 } else { 0.10 };
            eprintln!("case {k}: theta{} error {:.3} %", i + 1, err * 100.0);
            assert!(
                err < tol,
                "case {k}: theta{} = {} but the plant has {} ({:.2} % off, allowed {} %)",
                i + 1,
                theta[i],
                truth[i],
                err * 100.0,
                tol * 100.0
            );
        }
    }
}

#[test]
fn identify_finds_coulomb_friction_and_the_loop_delay_of_a_hidden_rig() {
    // Issue 22's hidden rig: every θ 15 % off, Coulomb 0.05 / 0.03 N·m, a 4 ms delay (8
    // periods), through the simulated board's encoders and the excitation under the monitor.
    let dir = tempfile::tempdir().unwrap();
    let (truth, mut sets) = true_plant([15.0, -15.0, 15.0, -15.0, 15.0, -15.0, 15.0]);
    sets.extend(
        [
            "--set",
            "sim.coulomb_friction_nm=[0.05, 0.03]",
            "--set",
            "sim.delay_steps=8",
        ]
        .map(String::from),
    );
    let log = dir.path().join("rig.mcap");
    excite(&log, &sets, 4);
    let v: Value = serde_json::from_str(&ok(&["identify", log.to_str().unwrap(), "--json"]))
        .expect("identify --json prints JSON");
    for i in 0..7 {
        let got = v["theta"][format!("theta{}", i + 1)].as_f64().unwrap();
        let err = got / truth[i] - 1.0;
        assert!(
            err.abs() <= 0.03,
            "theta{} {:.2} % off: {v}",
            i + 1,
            100.0 * err
        );
        assert!(v["theta_ci95"][format!("theta{}", i + 1)].as_f64().unwrap() > 0.0);
    }
    for (j, c) in [0.05, 0.03].iter().enumerate() {
        let got = v["coulomb_nm"][j].as_f64().unwrap();
        assert!((got - c).abs() <= 0.01, "Coulomb {}: {got}: {v}", j + 1);
    }
    let delay = v["delay_s"].as_f64().unwrap();
    assert!((delay - 0.004).abs() <= 0.001, "delay {delay} s: {v}");
    assert!(v["delay_ci95_s"].as_f64().unwrap() >= 0.00025);
    // The text form says the same, with the intervals.
    let text = ok(&["identify", log.to_str().unwrap()]);
    assert!(text.contains("Coulomb friction: joint 1 0.0"), "{text}");
    assert!(
        text.contains("loop delay (command to measured motion): "),
        "{text}"
    );
    assert!(text.contains(" ± "), "{text}");
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dest = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &dest);
        } else {
            std::fs::copy(e.path(), dest).unwrap();
        }
    }
}

/// Identify → design → run, on a plant the shipped gains and throws do not swing up
/// (checked first). The throw search takes about a minute in release, much longer in a debug
/// build, so this runs with `cargo test --release` only.
#[test]
fn identify_then_design_then_run_ends_upright_on_a_mismatched_plant() {
    if cfg!(debug_assertions) {
        eprintln!("skipped in a debug build: run `cargo test --workspace --release`");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("config");
    copy_dir(&root().join("config"), &copy);
    let main = copy.join("pendubot.toml");
    let main_s = main.to_str().unwrap();
    // Every θ off at once, θ5 by 30 %: outside the ±20 % box the nominal closed-loop throws
    // are designed for (docs/results.md), so the nominal design misses this plant.
    let (truth, sets) = true_plant([10.0, -10.0, 15.0, -8.0, 30.0, 20.0, -15.0]);
    let with_sets = |args: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = args.iter().map(|s| s.to_string()).collect();
        v.extend(sets.iter().cloned());
        v
    };
    let run = |args: Vec<String>| -> String {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        ok(&a)
    };
    let upright = |summary: &str| -> bool {
        let v: Value = serde_json::from_str(summary).expect("summary JSON");
        v["upright"].as_bool().expect("upright in the summary")
    };
    let sim = [
        "sim",
        "--config",
        main_s,
        "--duration",
        "20",
        "--summary",
        "-",
    ];
    assert!(
        !upright(&run(with_sets(&sim))),
        "the nominal design already swings this plant up: the test would prove nothing"
    );

    let log = dir.path().join("excite.mcap");
    excite(&log, &sets, 5);
    let before = std::fs::read_to_string(&main).unwrap();
    ok(&["identify", log.to_str().unwrap(), "--write", main_s]);
    let after = std::fs::read_to_string(&main).unwrap();
    let table: toml::Table = after.parse().unwrap();
    for (i, t) in truth.iter().enumerate() {
        let got = table["plant"][&format!("theta{}", i + 1)]
            .as_float()
            .unwrap();
        assert!((got / t - 1.0).abs() < 0.1, "theta{} = {got}", i + 1);
    }
    // Everything but [plant] is kept.
    let strip = |s: &str| -> Vec<String> {
        s.lines()
            .filter(|l| !l.trim_start().starts_with("theta"))
            .map(String::from)
            .collect()
    };
    assert_eq!(strip(&before), strip(&after));

    run(with_sets(&["design", "lqr", "--config", main_s, "--write"]));
    // α_r→u is the throw this plant needs (the two from the saddles cover it as designed).
    run(with_sets(&[
        "design", "throws", "--config", main_s, "--write", "--only", "r_to_u",
    ]));
    let summary = run(with_sets(&sim));
    assert!(
        upright(&summary),
        "not upright after the redesign: {summary}"
    );
}

/// The `value` / `topicPath` message paths and 3D topics a layout uses.
fn layout_paths(layout: &Value) -> Vec<String> {
    let mut out = Vec::new();
    for (id, cfg) in layout["configById"].as_object().unwrap() {
        if let Some(paths) = cfg.get("paths").and_then(Value::as_array) {
            for p in paths {
                out.push(p["value"].as_str().unwrap().to_string());
            }
        }
        if let Some(t) = cfg.get("topicPath").and_then(Value::as_str) {
            out.push(t.to_string());
        }
        if id.starts_with("3D!") {
            for t in cfg["topics"].as_object().unwrap().keys() {
                out.push(t.clone());
            }
        }
    }
    out
}

/// Resolves `.a.b[2].c` against a JSON value.
fn resolve<'a>(mut v: &'a Value, path: &str) -> Option<&'a Value> {
    for part in path.split('.').filter(|p| !p.is_empty()) {
        let (name, index) = match part.find('[') {
            Some(i) => (&part[..i], Some(&part[i..])),
            None => (part, None),
        };
        if !name.is_empty() {
            v = v.get(name)?;
        }
        if let Some(mut idx) = index {
            while let Some(rest) = idx.strip_prefix('[') {
                let close = rest.find(']')?;
                v = v.get(rest[..close].parse::<usize>().ok()?)?;
                idx = &rest[close + 1..];
            }
        }
    }
    Some(v)
}

/// The leaves (panel ids) of a layout tree.
fn leaves(node: &Value, out: &mut Vec<String>) {
    match node {
        Value::String(s) => out.push(s.clone()),
        Value::Object(o) => {
            leaves(&o["first"], out);
            leaves(&o["second"], out);
        }
        _ => panic!("bad layout node {node}"),
    }
}

#[test]
fn every_topic_and_field_the_foxglove_layout_uses_is_in_a_log() {
    let layout: Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("docs/foxglove/pendubot.json")).unwrap(),
    )
    .unwrap();
    // The tree and the panel configurations name the same panels, of known types.
    let mut ids = leaves_of(&layout);
    ids.sort();
    let mut configured: Vec<String> = layout["configById"]
        .as_object()
        .unwrap()
        .keys()
        .cloned()
        .collect();
    configured.sort();
    assert_eq!(ids, configured);
    for id in &ids {
        let kind = id.split('!').next().unwrap();
        assert!(
            [
                "Plot",
                "StateTransitions",
                "3D",
                "RawMessages",
                "CallService",
                "Parameters"
            ]
            .contains(&kind),
            "{id}"
        );
    }

    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.mcap");
    let cfg = config();
    ok(&[
        "sim",
        "--config",
        &cfg,
        "--duration",
        "3",
        "--log",
        log.to_str().unwrap(),
    ]);
    let bytes = std::fs::read(&log).unwrap();
    let mut first: HashMap<String, (String, Value)> = HashMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        first.entry(m.channel.topic.clone()).or_insert_with(|| {
            let schema = m
                .channel
                .schema
                .as_ref()
                .map_or(String::new(), |s| s.name.clone());
            let s = m.channel.schema.as_ref().unwrap();
            assert_eq!(s.encoding, "protobuf", "{}", m.channel.topic);
            assert_eq!(m.channel.message_encoding, "protobuf");
            let fds = prost_types::FileDescriptorSet::decode(&s.data[..]).unwrap();
            (schema, pb_to_json(&fds, &s.name, &m.data))
        });
    }
    let paths = layout_paths(&layout);
    assert!(paths.len() >= 15, "{paths:?}");
    for p in &paths {
        let (topic, field) = match p.find('.') {
            Some(i) => (&p[..i], &p[i..]),
            None => (p.as_str(), ""),
        };
        let (_, msg) = first
            .get(topic)
            .unwrap_or_else(|| panic!("layout topic {topic} ({p}) has no message in the log"));
        let v = resolve(msg, field)
            .unwrap_or_else(|| panic!("layout path {p} does not resolve in {msg}"));
        if !field.is_empty() {
            assert!(v.is_number(), "{p} is not a number: {v}");
        }
    }
    // The 3D panel follows the frame the scene is drawn in, with Foxglove's schema.
    let three_d = &layout["configById"]["3D!arm"];
    let (schema, scene) = &first["/pendubot/scene"];
    assert_eq!(schema, "foxglove.SceneUpdate");
    assert_eq!(scene["entities"][0]["frame_id"], three_d["followTfFrame"]);
    assert_eq!(scene["entities"][0]["lines"].as_array().unwrap().len(), 2);
}

/// Decodes a protobuf message to JSON with nothing but the schema stored in the file (as
/// Foxglove does): every field by its name; repeated fields as arrays, embedded messages as
/// objects, numbers as numbers, strings as strings, absent proto3 fields as their defaults.
fn pb_to_json(fds: &prost_types::FileDescriptorSet, type_name: &str, mut buf: &[u8]) -> Value {
    use prost::encoding::{WireType, decode_key, decode_varint};
    use prost_types::field_descriptor_proto::{Label, Type};
    let find = |name: &str| {
        let name = name.trim_start_matches('.');
        fds.file
            .iter()
            .flat_map(|f| {
                f.message_type
                    .iter()
                    .map(move |m| (format!("{}.{}", f.package(), m.name()), m))
            })
            .find(|(n, _)| n == name)
            .map(|(_, m)| m.clone())
            .unwrap_or_else(|| panic!("{name} is not in the stored schema"))
    };
    let desc = find(type_name);
    let mut out = serde_json::Map::new();
    while !buf.is_empty() {
        let (tag, wire) = decode_key(&mut buf).unwrap();
        let Some(f) = desc.field.iter().find(|f| f.number() == tag as i32) else {
            panic!("field {tag} of {type_name} is not in the stored schema");
        };
        let mut vals: Vec<Value> = Vec::new();
        match wire {
            WireType::SixtyFourBit => {
                let b: [u8; 8] = buf[..8].try_into().unwrap();
                buf = &buf[8..];
                vals.push(match f.r#type() {
                    Type::Double => Value::from(f64::from_le_bytes(b)),
                    _ => Value::from(u64::from_le_bytes(b)),
                });
            }
            WireType::ThirtyTwoBit => {
                let b: [u8; 4] = buf[..4].try_into().unwrap();
                buf = &buf[4..];
                vals.push(match f.r#type() {
                    Type::Float => Value::from(f64::from(f32::from_le_bytes(b))),
                    _ => Value::from(u32::from_le_bytes(b)),
                });
            }
            WireType::Varint => {
                let v = decode_varint(&mut buf).unwrap();
                vals.push(match f.r#type() {
                    Type::Sint32 | Type::Sint64 => Value::from((v >> 1) as i64 ^ -((v & 1) as i64)),
                    Type::Bool => Value::from(v != 0),
                    _ => Value::from(v),
                });
            }
            WireType::LengthDelimited => {
                let len = decode_varint(&mut buf).unwrap() as usize;
                let (body, tail) = buf.split_at(len);
                buf = tail;
                match f.r#type() {
                    Type::Message => vals.push(pb_to_json(fds, f.type_name(), body)),
                    Type::String => {
                        vals.push(Value::from(String::from_utf8(body.to_vec()).unwrap()))
                    }
                    Type::Float => vals.extend(body.chunks_exact(4).map(|c| {
                        Value::from(f64::from(f32::from_le_bytes(c.try_into().unwrap())))
                    })),
                    Type::Double => vals.extend(
                        body.chunks_exact(8)
                            .map(|c| Value::from(f64::from_le_bytes(c.try_into().unwrap()))),
                    ),
                    t => panic!("packed {t:?} not handled"),
                }
            }
            w => panic!("wire type {w:?}"),
        }
        if f.label() == Label::Repeated {
            let e = out
                .entry(f.name().to_string())
                .or_insert_with(|| Value::Array(Vec::new()));
            e.as_array_mut().unwrap().extend(vals);
        } else {
            out.insert(f.name().to_string(), vals.pop().unwrap());
        }
    }
    // proto3 leaves zero values out of the wire; a decoder shows them as defaults.
    for f in &desc.field {
        if out.contains_key(f.name()) {
            continue;
        }
        let default = match (f.label(), f.r#type()) {
            (Label::Repeated, _) => Value::Array(Vec::new()),
            (_, Type::Message) => continue,
            (_, Type::String) => Value::from(""),
            (_, Type::Bool) => Value::from(false),
            _ => Value::from(0),
        };
        out.insert(f.name().to_string(), default);
    }
    Value::Object(out)
}

fn leaves_of(layout: &Value) -> Vec<String> {
    let mut ids = Vec::new();
    leaves(&layout["layout"], &mut ids);
    ids
}

/// Experiment 1 of the paper: a random start far from the equilibria, three small pulses
/// on joint 1 that κ_u rejects, one large one that forces a recovery.
/// The paper's experiment 1, on the paper's controller (the planner off).
const EXPERIMENT_1: [&str; 16] = [
    "--set",
    "planner.enabled=false",
    "--start",
    "random",
    "--seed",
    "6",
    "--duration",
    "30",
    "--disturb",
    "11:1:1.0:0.05",
    "--disturb",
    "13:1:-1.0:0.05",
    "--disturb",
    "15:1:1.0:0.05",
    "--disturb",
    "18:1:2.0:0.2",
];

#[test]
fn plot_of_experiment_1_marks_every_mode_change() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("exp1.mcap");
    let png = dir.path().join("exp1.png");
    let cfg = config();
    let mut args = vec!["sim", "--config", &cfg, "--log", log.to_str().unwrap()];
    args.extend(EXPERIMENT_1);
    args.extend(["--summary", "-"]);
    let summary: Value = serde_json::from_str(&ok(&args)).unwrap();
    let q: Vec<i64> = summary["transitions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["q"].as_i64().unwrap())
        .collect();
    // Catch at rest, throw, catch upright; the small pulses are rejected; the large one
    // forces recovery, then the same sequence again.
    assert_eq!(q, [0, -2, 2, -3, 0, -2, 2, -3], "{summary}");
    assert_eq!(summary["upright"], true);

    ok(&["plot", log.to_str().unwrap(), "-o", png.to_str().unwrap()]);
    let img = Png::open(&png);
    assert_eq!(img.dimensions(), (1200, 900));
    // The φ1 curve is red, the φ2 curve blue.
    let count = |f: &dyn Fn([u8; 3]) -> bool| img.pixels().filter(|p| f(*p)).count();
    assert!(count(&|[r, g, b]| r > 180 && g < 60 && b < 60) > 1000);
    assert!(count(&|[r, g, b]| b > 180 && r < 60 && g < 80) > 1000);
    // One vertical mark per jump (7, the start is not a jump): columns with a tall run of
    // the mark colour, grouped into clusters of adjacent columns.
    let (w, h) = img.dimensions();
    let marked: Vec<bool> = (0..w)
        .map(|x| {
            (0..h)
                .filter(|&y| img.pixel(x, y) == [150, 150, 150])
                .count()
                > 300
        })
        .collect();
    let clusters = marked.windows(2).filter(|p| p[1] && !p[0]).count() + usize::from(marked[0]);
    assert_eq!(clusters, 7);

    // The dashboard (a still of the Foxglove layout) at a chosen size.
    let dash = dir.path().join("dash.png");
    ok(&[
        "plot",
        log.to_str().unwrap(),
        "-o",
        dash.to_str().unwrap(),
        "--dashboard",
        "--width",
        "1600",
        "--height",
        "1000",
    ]);
    let img = Png::open(&dash);
    assert_eq!(img.dimensions(), (1600, 1000));
    // W_r's green is only in the dashboard.
    assert!(img.pixels().any(|p| p == [30, 140, 30]));
}

#[test]
fn log_info_and_export_describe_the_log() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("exp1.mcap");
    let csv = dir.path().join("exp1.csv");
    let cfg = config();
    let mut args = vec!["sim", "--config", &cfg, "--log", log.to_str().unwrap()];
    args.extend(EXPERIMENT_1);
    let d = args.iter().position(|a| *a == "--duration").unwrap();
    args[d + 1] = "10";
    ok(&args);
    let info = ok(&["log", "info", log.to_str().unwrap()]);
    assert!(info.contains("/pendubot/state    20000"), "{info}");
    assert!(info.contains("(0.000 s .. 9.99"), "{info}");
    assert!(info.contains("mode changes: 4"), "{info}");
    assert!(info.contains("q  0 -> -2"), "{info}");
    assert!(info.contains("theta4 = 0.1803"), "{info}");
    ok(&[
        "log",
        "export",
        log.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t,phi1_hat,dphi1_hat,phi2_hat,dphi2_hat,phi1,phi2,u,q,p,tau,v_u,v_r,w_r"
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 20000);
    let last: Vec<f64> = rows[19999].split(',').map(|x| x.parse().unwrap()).collect();
    assert!((last[0] - 9.9995).abs() < 1e-9, "{}", rows[19999]);
}

/// Every log command on `path` fails with exit code 1 and an error message, no panic.
fn assert_clear_error(path: &Path, what: &str, expect: &str) {
    let p = path.to_str().unwrap();
    let png = path.with_extension("png");
    let csv = path.with_extension("csv");
    for args in [
        vec!["identify", p],
        vec!["identify", p, "--json"],
        vec!["plot", p, "-o", png.to_str().unwrap()],
        vec!["log", "info", p],
        vec!["log", "export", p, "--csv", csv.to_str().unwrap()],
    ] {
        if what == "too short" && args[0] != "identify" {
            continue; // a short log is fine to plot and inspect
        }
        let out = pendubot(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{what}: {args:?}: {err}");
        assert!(!err.contains("panicked"), "{what}: {args:?}: {err}");
        assert!(
            err.lines().any(|l| l.starts_with("error: ")),
            "{what}: {args:?}: {err}"
        );
        assert!(
            err.to_lowercase().contains(expect),
            "{what}: {args:?}: `{err}` does not say `{expect}`"
        );
    }
}

#[test]
fn bad_logs_give_a_clear_error_and_exit_code_1() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config();

    let not_mcap = dir.path().join("notes.mcap");
    std::fs::write(&not_mcap, "just some text\n").unwrap();
    assert_clear_error(&not_mcap, "not an MCAP", "not an mcap file");

    let missing = dir.path().join("missing.mcap");
    assert_clear_error(&missing, "missing", "cannot read");

    let good = dir.path().join("good.mcap");
    ok(&[
        "sim",
        "--config",
        &cfg,
        "--mode",
        "excite",
        "--duration",
        "15",
        "--log",
        good.to_str().unwrap(),
    ]);
    let bytes = std::fs::read(&good).unwrap();
    let truncated = dir.path().join("truncated.mcap");
    // Cut inside the last chunk: the file starts with the stored configuration (megabytes of
    // throw schedules), and 15 s of protobuf samples fill a few 1 MiB chunks after it.
    std::fs::write(&truncated, &bytes[..bytes.len() - 150_000]).unwrap();
    assert_clear_error(&truncated, "truncated", "truncated");
    // --tolerant reads what precedes the damage.
    let info = ok(&["log", "info", truncated.to_str().unwrap(), "--tolerant"]);
    assert!(info.contains("damaged"), "{info}");

    let short = dir.path().join("short.mcap");
    ok(&[
        "sim",
        "--config",
        &cfg,
        "--mode",
        "excite",
        "--duration",
        "0.3",
        "--log",
        short.to_str().unwrap(),
    ]);
    assert_clear_error(&short, "too short", "too short");

    // A valid MCAP file with other topics.
    let other = dir.path().join("other.mcap");
    {
        let f = std::io::BufWriter::new(std::fs::File::create(&other).unwrap());
        let mut w = mcap::Writer::new(f).unwrap();
        let ch = w
            .add_channel(0, "/camera/image", "json", &Default::default())
            .unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: 0,
                log_time: 1,
                publish_time: 1,
            },
            b"{}",
        )
        .unwrap();
        w.finish().unwrap();
    }
    assert_clear_error(&other, "wrong topics", "no /pendubot/state");
}

/// The golden logs of `pendubot-log`: a 3 s excitation (true θ4 = 0.19, seed 3) written by the
/// JSON writer of before wave 2, and the same run written with protobuf messages.
fn golden(name: &str) -> PathBuf {
    root().join("crates/log/tests/data").join(name)
}

#[test]
fn identify_plot_and_log_read_old_json_logs_and_protobuf_logs_alike() {
    let dir = tempfile::tempdir().unwrap();
    let mut thetas = Vec::new();
    for (name, encoding) in [
        ("excite-json-v1.mcap", "json"),
        ("excite-protobuf-v2.mcap", "protobuf"),
    ] {
        let p = golden(name);
        let p = p.to_str().unwrap();
        let v: Value = serde_json::from_str(&ok(&["identify", p, "--json"])).unwrap();
        let theta4 = v["theta"]["theta4"].as_f64().unwrap();
        assert!(
            (theta4 / 0.19 - 1.0).abs() < 0.01,
            "{name}: theta4 = {theta4}"
        );
        thetas.push(theta4);
        let png = dir.path().join(format!("{name}.png"));
        ok(&["plot", p, "-o", png.to_str().unwrap()]);
        assert!(Png::open(&png).width > 100);
        let info = ok(&["log", "info", p]);
        assert!(info.contains("/pendubot/state    6000"), "{info}");
        assert!(info.contains(&format!("messages in {encoding}")), "{info}");
        assert!(info.contains("bytes per state sample"), "{info}");
        let csv = dir.path().join(format!("{name}.csv"));
        ok(&["log", "export", p, "--csv", csv.to_str().unwrap()]);
        assert_eq!(std::fs::read_to_string(&csv).unwrap().lines().count(), 6001);
    }
    // The same run, read from either encoding, identifies the same plant.
    assert!((thetas[0] / thetas[1] - 1.0).abs() < 1e-3, "{thetas:?}");
}
