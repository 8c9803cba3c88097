//! Issue 20: one loop. Every run that steps a board — the daemon, `pendubot sim` (virtual and
//! `--realtime`), the excitation run, the design trials, every bench — goes through
//! `pendubot_runner::Runtime`; the control period itself is `ControlLoop::period_elapsed`.
//! This test reads the workspace's production sources and counts the places that step a
//! board: calls of the control period outside the runtime, and code outside the boards and
//! the control path that both reads the angles and writes a torque.

use std::path::{Path, PathBuf};

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The production sources of every crate (`crates/*/src`), without their `#[cfg(test)]`
/// modules.
fn production() -> Vec<(String, String)> {
    let crates = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut files = Vec::new();
    for c in std::fs::read_dir(&crates).unwrap() {
        let src = c.unwrap().path().join("src");
        if src.is_dir() {
            sources(&src, &mut files);
        }
    }
    files
        .into_iter()
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap();
            let text = match text.find("#[cfg(test)]") {
                Some(i) => text[..i].to_string(),
                None => text,
            };
            let name = p.strip_prefix(&crates).unwrap().display().to_string();
            (name, text)
        })
        .collect()
}

#[test]
fn the_control_period_is_stepped_in_one_place_the_runtime() {
    let files = production();
    assert!(files.len() > 50, "found only {} source files", files.len());
    let mut calls = Vec::new();
    for (name, text) in &files {
        for pat in [".period_elapsed(", ".period()", ".period_with_plan("] {
            for (line, l) in text.lines().enumerate() {
                // `ControlLoop::period`, the control path's own test entry, is the one wrapper.
                let wrapper =
                    name == "runner/src/lib.rs" && l.contains("self.period_elapsed(1, None)");
                if l.contains(pat) && !l.trim_start().starts_with("//") && !wrapper {
                    calls.push(format!("{name}:{}: {}", line + 1, l.trim()));
                }
            }
        }
    }
    assert_eq!(
        calls.len(),
        1,
        "the control period is stepped in: {calls:#?}"
    );
    assert!(
        calls[0].starts_with("runner/src/runtime/mod.rs:"),
        "{calls:?}"
    );
}

#[test]
fn no_code_outside_the_boards_and_the_control_path_reads_and_writes_a_board() {
    // The boards themselves and the control path's one period may; nothing else.
    let allowed = [
        "daq/src/lib.rs",
        "daq/src/sim.rs",
        "daq/src/testing.rs",
        "quanser/src/lib.rs",
        "comedi/src/lib.rs",
        "runner/src/lib.rs",
    ];
    let steppers: Vec<&str> = production()
        .iter()
        .filter(|(_, t)| t.contains("read_angles(") && t.contains("write_torque("))
        .map(|(n, _)| n.as_str())
        .filter(|n| !allowed.contains(n))
        .map(|n| Box::leak(n.to_string().into_boxed_str()) as &str)
        .collect();
    assert!(steppers.is_empty(), "loops of their own: {steppers:?}");
}
