//! Tests of loading, validation and the error messages (each class names its key).

use super::*;

/// A schedule member as written: `u`, `x` rows, `k` rows.
type Member = (Vec<f64>, Vec<[f64; 4]>, Vec<[f64; 4]>);

/// A copy of the repository's `config/` folder in a temporary directory.
pub(crate) struct Fixture {
    dir: tempfile::TempDir,
}

impl Fixture {
    pub(crate) fn new() -> Fixture {
        let dir = tempfile::tempdir().unwrap();
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
        for name in ["pendubot.toml", "gains.toml", "sets.toml"] {
            std::fs::copy(src.join(name), dir.path().join(name)).unwrap();
        }
        std::fs::create_dir(dir.path().join("schedules")).unwrap();
        Fixture { dir }
    }

    pub(crate) fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    pub(crate) fn edit(&self, name: &str, from: &str, to: &str) {
        let p = self.path(name);
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.contains(from), "{name} does not contain {from:?}");
        std::fs::write(&p, text.replacen(from, to, 1)).unwrap();
    }

    /// Replaces the value of the first line that starts with `key =`.
    pub(crate) fn set_key(&self, name: &str, key: &str, value: &str) {
        let p = self.path(name);
        let text = std::fs::read_to_string(&p).unwrap();
        let prefix = format!("{key} =");
        let i = text
            .lines()
            .position(|l| l.starts_with(&prefix))
            .unwrap_or_else(|| panic!("{name} has no {key}"));
        let out: Vec<String> = text
            .lines()
            .enumerate()
            .map(|(j, l)| {
                if j == i {
                    format!("{key} = {value}")
                } else {
                    l.to_string()
                }
            })
            .collect();
        std::fs::write(&p, out.join("\n") + "\n").unwrap();
    }

    /// Rewrites the first number of row `row` of the matrix `p` under `[table]` with `f`.
    fn edit_matrix_entry(&self, name: &str, table: &str, row: usize, f: impl Fn(&str) -> String) {
        let p = self.path(name);
        let text = std::fs::read_to_string(&p).unwrap();
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        let t = lines
            .iter()
            .position(|l| l.trim() == format!("[{table}]"))
            .unwrap();
        let start = t + lines[t..]
            .iter()
            .position(|l| l.starts_with("p = ["))
            .unwrap();
        let line = &mut lines[start + 1 + row];
        let open = line.find('[').unwrap() + 1;
        let comma = open + line[open..].find(',').unwrap();
        let new = f(&line[open..comma]);
        line.replace_range(open..comma, &new);
        std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    }

    pub(crate) fn load(&self, overrides: &[&str]) -> Result<Config, ConfigError> {
        self.load_as(overrides, ScheduleRequirement::Optional)
    }

    fn load_as(&self, overrides: &[&str], req: ScheduleRequirement) -> Result<Config, ConfigError> {
        let o: Vec<Override> = overrides
            .iter()
            .map(|s| Override::parse(s).unwrap())
            .collect();
        load(&self.path("pendubot.toml"), &o, req)
    }

    pub(crate) fn write_schedule(&self, name: &str, period: f64, u: &[f64]) {
        let body = format!(
            "period_s = {period}\nu = [{}]\n",
            u.iter()
                .map(|v| format!("{v:?}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        std::fs::write(self.path(&format!("schedules/{name}.toml")), body).unwrap();
    }

    /// A schedule file of `[[member]]` tables, each `(u, x rows, k rows)`.
    fn write_family(&self, name: &str, members: &[Member]) {
        let mut body = String::from("period_s = 0.0005\n");
        for (u, x, k) in members {
            body.push_str(&format!("\n[[member]]\nu = {u:?}\nx = {x:?}\nk = {k:?}\n"));
        }
        std::fs::write(self.path(&format!("schedules/{name}.toml")), body).unwrap();
    }

    pub(crate) fn line_of(&self, name: &str, needle: &str) -> usize {
        let text = std::fs::read_to_string(self.path(name)).unwrap();
        text.lines().position(|l| l.contains(needle)).unwrap() + 1
    }
}

#[test]
fn the_default_configuration_loads_with_the_papers_numbers() {
    let f = Fixture::new();
    let c = f.load(&[]).unwrap();
    assert_eq!(c.plant, Theta::PAPER);
    assert_eq!(c.sim.plant, Theta::PAPER);
    assert_eq!(c.board, BoardSpec::Sim);
    assert_eq!(c.board.kind(), BoardKind::Sim);
    assert!((c.ts() - 0.0005).abs() < 1e-15);
    // ĉ_u is twice the paper's 15000 (Coulomb friction limit cycle, docs/deviations.md).
    assert_eq!(c.sets.c_hat_u, 30000.0);
    // The catch levels the design tools chose (docs/deviations.md) keep the hysteresis c < ĉ.
    assert!(c.sets.c_u < c.sets.c_hat_u && c.sets.c_r < c.sets.c_hat_r);
    assert_eq!(c.gains.kappa0.lambda, 0.2);
    assert!(c.gains.l[(3, 1)] > 0.0);
    assert!(c.schedules.is_none());
    // The resolved configuration carries the gains and sets files as tables.
    let resolved: toml::Table = c.resolved_toml.parse().unwrap();
    assert!(
        resolved["gains"]["upright"]["k"].is_array(),
        "{}",
        c.resolved_toml
    );
    assert!(resolved["sets"]["c_u"].is_float(), "{}", c.resolved_toml);
    assert!(c.log.dir.ends_with("../logs"));
}

#[test]
fn the_repository_configuration_loads_with_its_schedules() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/pendubot.toml");
    let c = load(&path, &[], ScheduleRequirement::Required).unwrap();
    let s = c.schedules.as_ref().unwrap();
    assert!(s.r_to_u[0].u.len() > 100);
    // The default tracking is TVLQR, and every member carries x* and K.
    assert_eq!(c.throw.tracking, pendubot_control::Tracking::Tvlqr);
    for family in [&s.r_to_u, &s.ur_to_r, &s.ru_to_r] {
        assert!(!family.is_empty());
        assert!(family.iter().all(|m| m.is_tracked()));
    }
    assert!(c.hybrid_params().is_ok());
    // Every log stores the resolved configuration: the schedules appear there by hash and
    // length, not sample by sample (the families are megabytes of TOML).
    let resolved: toml::Table = c.resolved_toml.parse().unwrap();
    let r = &resolved["schedules"]["r_to_u"];
    assert_eq!(r["sha256"].as_str().map(str::len), Some(64));
    let text = std::fs::read_to_string(&c.files.schedule_r_to_u).unwrap();
    assert!(text.len() > 100_000);
    assert!(
        c.resolved_toml.len() < 64 * 1024,
        "{} bytes",
        c.resolved_toml.len()
    );
    let members = r["member"].as_array().unwrap();
    assert_eq!(members.len(), s.r_to_u.len());
    assert_eq!(
        members[0]["samples"].as_integer(),
        Some(s.r_to_u[0].u.len() as i64)
    );
}

#[test]
fn unknown_key_names_key_and_line() {
    let f = Fixture::new();
    f.edit(
        "pendubot.toml",
        "theta4 = 0.1803",
        "theta4 = 0.1803\nthetaa = 1.0",
    );
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("plant.thetaa"), "{e}");
    assert_eq!(e.line, Some(f.line_of("pendubot.toml", "thetaa")), "{e}");
    assert!(e.to_string().contains("pendubot.toml:"), "{e}");
    assert!(e.message.contains("unknown field"), "{e}");
}

#[test]
fn wrong_type_names_key_and_line() {
    let f = Fixture::new();
    f.edit("pendubot.toml", "period_us = 500", "period_us = \"fast\"");
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("rt.period_us"), "{e}");
    assert_eq!(e.line, Some(f.line_of("pendubot.toml", "period_us")), "{e}");
}

#[test]
fn non_finite_number_names_key_and_line() {
    let f = Fixture::new();
    f.set_key("gains.toml", "lambda", "nan");
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("bootstrap.lambda"), "{e}");
    assert!(e.file.ends_with("gains.toml"), "{e}");
    assert_eq!(e.line, Some(f.line_of("gains.toml", "lambda = nan")), "{e}");
    assert!(e.message.contains("finite"), "{e}");
    let f = Fixture::new();
    f.set_key("pendubot.toml", "theta2", "inf");
    assert_eq!(
        f.load(&[]).unwrap_err().key.as_deref(),
        Some("plant.theta2")
    );
}

#[test]
fn non_positive_definite_p_names_key() {
    let f = Fixture::new();
    f.edit_matrix_entry("gains.toml", "upright", 0, |v| format!("-{v}"));
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("upright.p"), "{e}");
    assert!(e.message.contains("positive definite"), "{e}");
    assert_eq!(e.line, Some(f.line_of("gains.toml", "p = [")), "{e}");
    let f = Fixture::new();
    f.edit_matrix_entry("gains.toml", "rest", 1, |_| "-700.0".into());
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("rest.p"), "{e}");
    assert!(e.message.contains("symmetric"), "{e}");
}

#[test]
fn schedule_whose_step_is_not_ts_names_key() {
    let f = Fixture::new();
    for n in ["r_to_u", "ur_to_r", "ru_to_r"] {
        f.write_schedule(n, 0.0005, &[0.5, 1.0]);
    }
    assert!(f.load(&[OPEN_LOOP]).unwrap().schedules.is_some());
    f.write_schedule("ur_to_r", 0.001, &[0.5, 1.0]);
    let e = f.load(&[OPEN_LOOP]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("period_s"), "{e}");
    assert!(e.file.ends_with("ur_to_r.toml"), "{e}");
    assert_eq!(e.line, Some(1));
    // And with the period changed instead, all three are wrong.
    f.write_schedule("ur_to_r", 0.0005, &[0.5, 1.0]);
    let e = f.load(&["rt.period_us=1000", OPEN_LOOP]).unwrap_err();
    assert!(e.message.contains("not the control period"), "{e}");
}

/// The override that accepts open-loop recordings.
const OPEN_LOOP: &str = "throw.tracking=\"open-loop\"";

fn tracked(n: usize) -> Member {
    (
        vec![0.5; n],
        vec![[3.1, 0.0, 0.0, 0.0]; n],
        vec![[-6.0, 2.0, -9.0, -1.0]; n],
    )
}

#[test]
fn tracked_throw_families_load_with_their_trajectories_and_gains() {
    let f = Fixture::new();
    for n in ["ur_to_r", "ru_to_r"] {
        f.write_family(n, &[tracked(3)]);
    }
    f.write_family("r_to_u", &[tracked(3), tracked(5)]);
    let c = f.load(&[]).unwrap();
    assert_eq!(c.throw.tracking, Tracking::Tvlqr);
    let s = c.schedules.unwrap();
    assert_eq!(s.r_to_u.len(), 2);
    assert_eq!(s.r_to_u[1].u.len(), 5);
    assert!(s.r_to_u.iter().all(|m| m.is_tracked()));
    assert_eq!(s.ur_to_r[0].k[2][2], -9.0);
    assert_eq!(s.ur_to_r[0].x[0][0], 3.1);
}

#[test]
fn an_open_loop_recording_cannot_be_tracked() {
    let f = Fixture::new();
    for n in ["r_to_u", "ur_to_r", "ru_to_r"] {
        f.write_schedule(n, 0.0005, &[0.5, 1.0]);
    }
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("x"), "{e}");
    assert!(e.message.contains("open-loop"), "{e}");
    assert!(f.load(&[OPEN_LOOP]).is_ok());
    let e = f.load(&["throw.tracking=\"pid\""]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("throw.tracking"), "{e}");
}

#[test]
fn tracked_schedule_shapes_are_checked_and_named() {
    let f = Fixture::new();
    for n in ["r_to_u", "ur_to_r", "ru_to_r"] {
        f.write_family(n, &[tracked(3)]);
    }
    // K one row short in the second member.
    let (u, x, mut k) = tracked(4);
    k.pop();
    f.write_family("ru_to_r", &[tracked(3), (u, x, k)]);
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("member.1.k"), "{e}");
    assert!(
        e.message.contains("3 rows") && e.message.contains("4 samples"),
        "{e}"
    );
    assert!(e.file.ends_with("ru_to_r.toml"), "{e}");
    // A row that is not four numbers is a type error naming the member.
    std::fs::write(
        f.path("schedules/ru_to_r.toml"),
        "period_s = 0.0005\n[[member]]\nu = [0.5]\nx = [[1.0, 2.0]]\nk = [[1.0, 2.0, 3.0, 4.0]]\n",
    )
    .unwrap();
    let e = f.load(&[]).unwrap_err();
    assert!(e.to_string().contains("member"), "{e}");
    // x without k.
    std::fs::write(
        f.path("schedules/ru_to_r.toml"),
        "period_s = 0.0005\n[[member]]\nu = [0.5]\nx = [[1.0, 2.0, 3.0, 4.0]]\n",
    )
    .unwrap();
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("member.0.k"), "{e}");
    // u* above the torque limit in a member.
    f.write_family(
        "ru_to_r",
        &[(vec![0.5, 11.0], vec![[0.0; 4]; 2], vec![[0.0; 4]; 2])],
    );
    let e = f.load_as(&[], ScheduleRequirement::Required).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("member.0.u.1"), "{e}");
    // A non-finite gain.
    std::fs::write(
        f.path("schedules/ru_to_r.toml"),
        "period_s = 0.0005\n[[member]]\nu = [0.5]\nx = [[1.0, 2.0, 3.0, 4.0]]\nk = [[1.0, nan, 3.0, 4.0]]\n",
    )
    .unwrap();
    assert!(f.load(&[]).is_err());
}

#[test]
fn schedule_above_the_torque_limit_names_the_sample() {
    let f = Fixture::new();
    for n in ["r_to_u", "ur_to_r", "ru_to_r"] {
        f.write_schedule(n, 0.0005, &[0.5, 1.0]);
    }
    f.write_schedule("r_to_u", 0.0005, &[0.5, 12.0]);
    let e = f
        .load_as(&[OPEN_LOOP], ScheduleRequirement::Required)
        .unwrap_err();
    assert_eq!(e.key.as_deref(), Some("u.1"), "{e}");
    assert!(
        e.message
            .contains("12 N·m exceeds the torque limit sim.torque_limit_nm = 10 N·m")
            && e.message.contains("pendubot design throws --write"),
        "{e}"
    );
    // The excitation (Optional) plays no throw: it loads, and the controller is refused.
    let c = f.load(&[OPEN_LOOP]).unwrap();
    assert!(c.schedules.is_none());
    assert_eq!(c.hybrid_params().unwrap_err(), e);
}

#[test]
fn missing_key_and_missing_file_are_named() {
    let f = Fixture::new();
    f.set_key("sets.toml", "c_r_to_u", "0.0001");
    f.edit("sets.toml", "c_r_to_u = 0.0001", "");
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("c_r_to_u"), "{e}");
    assert!(e.message.contains("missing field"), "{e}");
    let f = Fixture::new();
    std::fs::remove_file(f.path("gains.toml")).unwrap();
    let e = f.load(&[]).unwrap_err();
    // The key that names the file is named too (issue 13, row 15).
    assert!(
        e.message.contains("gains.toml") && e.message.contains("cannot read"),
        "{e}"
    );
    assert_eq!(e.key.as_deref(), Some("files.gains"), "{e}");
}

#[test]
fn syntax_error_gives_the_line() {
    let f = Fixture::new();
    f.set_key("sets.toml", "rho_ur", "= 0.3");
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.line, Some(f.line_of("sets.toml", "rho_ur")), "{e}");
    assert!(e.message.contains("invalid TOML"), "{e}");
}

#[test]
fn live_and_on_failure_default_to_loopback_and_continue() {
    let f = Fixture::new();
    let c = f
        .load(&["live.bind=\"0.0.0.0:9000\"", "log.on_failure=\"stop\""])
        .unwrap();
    assert_eq!(c.live.bind.to_string(), "0.0.0.0:9000");
    assert_eq!(c.log.on_failure, crate::OnLogFailure::Stop);
    let c = f.load(&[]).unwrap();
    assert!(c.live.enabled && c.live.bind.ip().is_loopback());
    assert_eq!(c.live.bind.port(), 8765);
    assert_eq!(c.live.state_rate_hz, 100.0);
    assert_eq!(c.log.on_failure, crate::OnLogFailure::Continue);
}

#[test]
fn the_daemon_starts_disarmed_and_remote_control_must_be_asked_for() {
    let f = Fixture::new();
    let c = f.load(&[]).unwrap();
    assert_eq!(c.daemon.start, StartState::Disarmed);
    assert!(!c.live.control && !c.live.allow_remote_control);
    let c = f
        .load(&["daemon.start=\"armed\"", "daemon.socket=\"run/ctl.sock\""])
        .unwrap();
    assert_eq!(c.daemon.start, StartState::Armed);
    assert_eq!(c.daemon.socket, Some(f.path("run/ctl.sock")));
    let e = f.load(&["daemon.start=\"launch\""]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("daemon.start"), "{e}");
    assert!(e.message.contains("\"disarmed\" or \"armed\""), "{e}");
    // Disarmed with no socket: nothing could arm it.
    let e = f.load(&["daemon.socket=\"\""]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("daemon.socket"), "{e}");
    // Control on a loopback address, yes; on another only when asked for, naming the key.
    assert!(f.load(&["live.control=true"]).unwrap().live.control);
    let remote = ["live.control=true", "live.bind=\"0.0.0.0:8765\""];
    let e = f.load(&remote).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("live.control"), "{e}");
    assert!(e.message.contains("SSH tunnel"), "{e}");
    let mut asked = remote.to_vec();
    asked.push("live.allow_remote_control=true");
    assert!(f.load(&asked).unwrap().live.allow_remote_control);
    // The key's line is named when it is in the file.
    f.edit("pendubot.toml", "control = false", "control = true");
    let e = f.load(&["live.bind=\"10.0.0.2:8765\""]).unwrap_err();
    assert_eq!(
        e.line,
        Some(f.line_of("pendubot.toml", "control = true")),
        "{e}"
    );
}

#[test]
fn out_of_range_values_name_their_key() {
    let cases: [(&str, &str, &str, &str); 9] = [
        ("pendubot.toml", "kind", "\"usb\"", "board.kind"),
        ("pendubot.toml", "on_failure", "\"retry\"", "log.on_failure"),
        ("pendubot.toml", "bind", "\"localhost\"", "live.bind"),
        ("pendubot.toml", "state_rate_hz", "0", "live.state_rate_hz"),
        ("pendubot.toml", "priority", "120", "rt.priority"),
        (
            "pendubot.toml",
            "flush_interval_ms",
            "5000",
            "log.flush_interval_ms",
        ),
        ("pendubot.toml", "theta5", "-0.0634", "plant.theta5"),
        ("sets.toml", "c_u", "31000.0", "c_u"),
        ("gains.toml", "r", "0.0", "lqr.r"),
    ];
    for (file, key, value, full) in cases {
        let f = Fixture::new();
        f.set_key(file, key, value);
        let e = f.load(&[]).unwrap_err();
        assert_eq!(e.key.as_deref(), Some(full), "{e}");
        assert_eq!(
            e.line,
            Some(f.line_of(file, &format!("{key} = {value}"))),
            "{e}"
        );
    }
}

#[test]
fn kappa_us_friction_compensation_loads_off_by_default_and_names_a_bad_key() {
    let f = Fixture::new();
    let c = f.load(&[]).unwrap();
    assert_eq!(c.gains.kappa_u.friction, FrictionCompensation::OFF);
    assert_eq!(c.gains.lqr_coulomb_nm, [0.0, 0.0]);
    let c = f
        .load(&[
            "gains.upright.friction_nm=[0.43, 4.3]",
            "gains.upright.friction_epsilon_rad_s=0.1",
            "gains.lqr.coulomb_nm=[0.05, 0.03]",
        ])
        .unwrap();
    assert_eq!(c.gains.kappa_u.friction.amplitude_nm, [0.43, 4.3]);
    assert_eq!(c.gains.kappa_u.friction.epsilon_rad_s, 0.1);
    assert_eq!(c.gains.lqr_coulomb_nm, [0.05, 0.03]);
    let e = f
        .load(&["gains.upright.friction_epsilon_rad_s=0"])
        .unwrap_err();
    assert_eq!(
        e.key.as_deref(),
        Some("upright.friction_epsilon_rad_s"),
        "{e}"
    );
    // κ_r has no such key: a typo'd table is refused, not ignored.
    let e = f.load(&["gains.rest.friction_nm=[0.1, 0.1]"]).unwrap_err();
    assert!(e.to_string().contains("friction_nm"), "{e}");
}

#[test]
fn sim_rig_effects_load_and_out_of_range_ones_name_key_and_line() {
    let f = Fixture::new();
    let c = f.load(&[]).unwrap();
    assert_eq!(c.sim.coulomb_friction_nm, [0.0, 0.0]);
    assert_eq!(c.sim.torque_noise_nm, 0.0);
    assert_eq!(c.sim.motor_response, 1.0);
    let c = f
        .load(&[
            "sim.coulomb_friction_nm=[0.05, 0.02]",
            "sim.torque_noise_nm=0.3",
            "sim.motor_response=2.0",
            "sim.delay_steps=80",
        ])
        .unwrap();
    assert_eq!(c.sim.coulomb_friction_nm, [0.05, 0.02]);
    assert_eq!(c.sim.torque_noise_nm, 0.3);
    assert_eq!(c.sim.motor_response, 2.0);
    assert_eq!(c.sim.delay_steps, 80);
    let cases = [
        ("coulomb_friction_nm", "[0.1, -0.2]", "-0.2"),
        ("torque_noise_nm", "-0.1", "-0.1"),
        ("motor_response", "2.5", "2.5"),
        ("motor_response", "0.0", "0"),
        ("delay_steps", "201", "201"),
    ];
    for (k, value, quoted) in cases {
        let f = Fixture::new();
        f.set_key("pendubot.toml", k, value);
        let e = f.load(&[]).unwrap_err();
        // An array's element is named by its index (`sim.coulomb_friction_nm.1`).
        assert!(
            e.key
                .as_deref()
                .is_some_and(|ek| ek.starts_with(&format!("sim.{k}"))),
            "{e}"
        );
        assert_eq!(
            e.line,
            Some(f.line_of("pendubot.toml", &format!("{k} = {value}"))),
            "{e}"
        );
        assert!(e.message.contains(quoted), "{e}");
    }
    let e = f.load(&["sim.coulomb_friction_nm=[0.1]"]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("sim.coulomb_friction_nm"), "{e}");
}

#[test]
fn overrides_apply_to_every_file_and_bad_ones_say_so() {
    let f = Fixture::new();
    let c = f
        .load(&[
            "sim.plant.theta4=0.19",
            "sets.c_hat_u=16000",
            "gains.bootstrap.lambda=0.3",
            "board.kind=sim",
        ])
        .unwrap();
    assert_eq!(c.sim.plant.theta4, 0.19);
    assert_eq!(
        c.plant.theta4, 0.1803,
        "the controller's model is unchanged"
    );
    assert_eq!(c.sets.c_hat_u, 16000.0);
    assert_eq!(c.gains.kappa0.lambda, 0.3);
    let e = f.load(&["sim.plant.theta4=-1"]).unwrap_err();
    assert!(e.file.contains("--set sim.plant.theta4=-1"), "{e}");
    assert_eq!(e.key.as_deref(), Some("sim.plant.theta4"));
    let e = f.load(&["rt.no_such_key=1"]).unwrap_err();
    assert!(e.file.contains("--set"), "{e}");
    assert_eq!(e.key.as_deref(), Some("rt.no_such_key"));
    assert!(Override::parse("novalue").is_err());
    assert!(Override::parse("a..b=1").is_err());
}

#[test]
fn update_file_keeps_everything_else() {
    let f = Fixture::new();
    let before = std::fs::read_to_string(f.path("gains.toml")).unwrap();
    update_file(
        &f.path("gains.toml"),
        &[("upright.k", float_array(&[-1.0, -2.0, -3.0, -4.0]))],
    )
    .unwrap();
    let after = std::fs::read_to_string(f.path("gains.toml")).unwrap();
    assert_ne!(before, after);
    // Every comment line is still there, and the other tables are byte-identical.
    for l in before.lines().filter(|l| l.trim_start().starts_with('#')) {
        assert!(after.contains(l), "lost comment {l:?}");
    }
    let tail = |s: &str| s[s.find("\n[rest]").unwrap()..].to_string();
    assert_eq!(tail(&before), tail(&after));
    let c = f.load(&[]).unwrap();
    assert_eq!(c.gains.kappa_u.k[2], -3.0);
}

#[test]
fn safety_and_excite_tables_are_optional_with_the_papers_excitation_by_default() {
    let f = Fixture::new();
    let c = f.load(&[]).unwrap();
    assert_eq!(c.safety, None);
    assert_eq!(
        c.excite,
        ExciteConfig {
            u_min: -1.0,
            u_max: 1.0,
            hold_s: 0.1,
            duration_s: 15.0,
            seed: 0
        }
    );
    let c = f
        .load(&[
            "safety.max_joint_speed_rad_s=60.0",
            "safety.speed_limit_rad_s=40.0",
            "excite.u_max=0.5",
            "excite.seed=3",
        ])
        .unwrap();
    let s = c.safety.unwrap();
    assert_eq!(s.speed_limit_rad_s, 40.0);
    assert_eq!(c.excite.u_max, 0.5);
    assert_eq!(c.excite.seed, 3);
}

#[test]
fn bad_safety_and_excite_values_name_their_keys() {
    let f = Fixture::new();
    f.edit(
        "pendubot.toml",
        "[sim.plant]",
        "[safety]\nmax_joint_speed_rad_s = 60.0\nspeed_limit_rad_s = 80.0\n\n[sim.plant]",
    );
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("safety.speed_limit_rad_s"), "{e}");
    assert_eq!(
        e.line,
        Some(f.line_of("pendubot.toml", "speed_limit_rad_s = 80")),
        "{e}"
    );
    let f = Fixture::new();
    // Blamed on the `--set` (issue 23, row 13), naming the default it collides with.
    let e = f.load(&["excite.u_min=2.0"]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("excite.u_min"), "{e}");
    assert!(e.message.contains("excite.u_max = 1 (the default)"), "{e}");
    let e = f.load(&["excite.bogus=1"]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("excite.bogus"), "{e}");
}

// ---- Regression tests of issue 13 ("Hardening"), each named after what broke. ----

#[test]
fn a_huge_queue_capacity_or_substeps_is_refused_naming_the_key() {
    // Row 3: `log.queue_capacity=1000000000` aborted allocating 128 GB. Row 4:
    // `sim.substeps=4294967295` hung the simulator and the daemon.
    let f = Fixture::new();
    for (set, key) in [
        ("log.queue_capacity=1000000000", "log.queue_capacity"),
        ("sim.substeps=4294967295", "sim.substeps"),
        (
            "sim.encoder_counts_per_rev=4294967295",
            "sim.encoder_counts_per_rev",
        ),
        ("sim.torque_limit_nm=1e308", "sim.torque_limit_nm"),
        ("plant.theta4=1e308", "plant.theta4"),
        ("rt.period_us=4000000000", "rt.period_us"),
        ("rt.max_gap_ms=0", "rt.max_gap_ms"),
        ("rt.max_gap_ms=1", "rt.max_gap_ms"),
        ("log.rotate_s=0", "log.rotate_s"),
        ("log.rotate_s=3601", "log.rotate_s"),
        ("log.rotate_mb=-1", "log.rotate_mb"),
        ("log.rotate_mb=100001", "log.rotate_mb"),
        ("log.keep_mb=-1", "log.keep_mb"),
        ("rt.cpu_dma_latency_us=-2", "rt.cpu_dma_latency_us"),
        ("rt.cpu_dma_latency_us=2000001", "rt.cpu_dma_latency_us"),
    ] {
        let e = f.load(&[set]).unwrap_err();
        assert_eq!(e.key.as_deref(), Some(key), "{set}: {e}");
    }
    assert_eq!(f.load(&[]).unwrap().rt.max_gap_ms, 20);
    assert_eq!(f.load(&[]).unwrap().rt.cpu_dma_latency_us, Some(0));
    let dma = |v: &str| f.load(&[v]).unwrap().rt.cpu_dma_latency_us;
    assert_eq!(dma("rt.cpu_dma_latency_us=-1"), None);
    assert_eq!(dma("rt.cpu_dma_latency_us=20"), Some(20));
    let log = f.load(&[]).unwrap().log;
    assert_eq!(
        (log.rotate_s, log.rotate_mb, log.keep_mb),
        (600, 100, 10_000)
    );
    assert_eq!(log.rotate_bytes(), Some(100_000_000));
    let log = f.load(&["log.rotate_mb=0", "log.keep_mb=0"]).unwrap().log;
    assert_eq!((log.rotate_bytes(), log.keep_bytes()), (None, None));
}

#[test]
fn log_keep_mb_below_two_files_names_both_keys_and_rotate_minutes_names_its_successor() {
    let f = Fixture::new();
    let e = f
        .load(&["log.rotate_mb=50", "log.keep_mb=99"])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("log.keep_mb = 99") && e.contains("log.rotate_mb = 50"),
        "{e}"
    );
    f.load(&["log.rotate_mb=50", "log.keep_mb=100"]).unwrap();
    let e = f.load(&["log.rotate_minutes=10"]).unwrap_err().to_string();
    assert!(
        e.contains("log.rotate_minutes") && e.contains("replaced by log.rotate_s"),
        "{e}"
    );
}

#[test]
fn set_of_a_whole_table_or_of_a_table_with_a_scalar_is_refused() {
    // Row 8: `--set sets=5`, `--set gains=5`, `--set 'sets={c_u=1e9}'` were dropped silently.
    let f = Fixture::new();
    for set in [
        "sets=5",
        "gains=5",
        "sets={c_u=1e9}",
        "sim=5",
        "sim.plant=3",
        "rt={}",
    ] {
        let e = f.load(&[set]).unwrap_err();
        assert_eq!(e.file, "--set", "{set}: {e}");
        assert!(e.message.contains("one by one"), "{set}: {e}");
    }
}

#[test]
fn two_sets_of_one_key_blame_the_last() {
    // Row 15: two `--set` of one key blamed the first.
    let f = Fixture::new();
    let e = f
        .load(&["sim.substeps=3", "sim.substeps=0"])
        .unwrap_err()
        .to_string();
    assert!(e.contains("--set sim.substeps=0"), "{e}");
    assert!(!e.contains("--set sim.substeps=3"), "{e}");
}

#[test]
fn invalid_utf8_names_its_line_and_an_empty_file_name_names_its_key() {
    // Row 15: invalid UTF-8 gave no line; `files.sets = ""` named no key.
    let f = Fixture::new();
    let p = f.path("sets.toml");
    let mut bytes = std::fs::read(&p).unwrap();
    let third_line = bytes
        .iter()
        .enumerate()
        .filter(|(_, b)| **b == b'\n')
        .nth(1)
        .map(|(i, _)| i + 1)
        .unwrap();
    bytes.insert(third_line, 0xff);
    std::fs::write(&p, bytes).unwrap();
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.line, Some(3), "{e}");
    assert!(e.message.contains("UTF-8"), "{e}");

    let f = Fixture::new();
    f.set_key("pendubot.toml", "sets", "\"\"");
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("files.sets"), "{e}");
}

#[test]
fn a_fifo_or_a_device_as_an_included_file_is_refused_not_read() {
    // Row 5: `files.sets = "/dev/urandom"` read without bound; a FIFO blocked for ever.
    let f = Fixture::new();
    f.set_key("pendubot.toml", "sets", "\"/dev/urandom\"");
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("files.sets"), "{e}");
    assert!(e.message.contains("not a regular file"), "{e}");

    let f = Fixture::new();
    let fifo = f.path("fifo.toml");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo with a valid NUL-terminated path.
    assert_eq!(unsafe { libc_mkfifo(c.as_ptr(), 0o600) }, 0);
    f.set_key("pendubot.toml", "gains", "\"fifo.toml\"");
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("files.gains"), "{e}");
    assert!(e.message.contains("FIFO"), "{e}");
    // `--write` into a device is refused the same way.
    assert!(update_file(Path::new("/dev/full"), &[]).is_err());
}

unsafe extern "C" {
    #[link_name = "mkfifo"]
    fn libc_mkfifo(path: *const std::ffi::c_char, mode: u32) -> i32;
}

#[test]
fn a_schedule_longer_than_60_s_is_refused() {
    let f = Fixture::new();
    f.write_schedule("r_to_u", 0.0005, &vec![0.1; 120_001]);
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("u"), "{e}");
    assert!(e.message.contains("longer than the 60 s"), "{e}");
}

mod properties {
    //! Random values for every key of the main file: no panic, and a rejected value gets an
    //! error naming that key (or the `--set` that carried it).
    use super::*;
    use proptest::prelude::*;

    /// Every numeric or boolean key of the main file and the sets file, as `--set` keys.
    const KEYS: &[&str] = &[
        "plant.theta1",
        "plant.theta2",
        "plant.theta3",
        "plant.theta4",
        "plant.theta5",
        "plant.theta6",
        "plant.theta7",
        "plant.gravity",
        "sim.encoder_counts_per_rev",
        "sim.angle_noise_rad",
        "sim.torque_limit_nm",
        "sim.dac_bits",
        "sim.delay_steps",
        "sim.substeps",
        "sim.seed",
        "sim.plant.theta4",
        "rt.period_us",
        "rt.cpu",
        "rt.priority",
        "rt.require_realtime",
        "rt.max_consecutive_overruns",
        "rt.lock_memory",
        "rt.max_gap_ms",
        "rt.cpu_dma_latency_us",
        "log.flush_interval_ms",
        "log.queue_capacity",
        "log.rotate_s",
        "log.rotate_mb",
        "log.keep_mb",
        "excite.u_min",
        "excite.u_max",
        "excite.hold_s",
        "excite.duration_s",
        "excite.seed",
        "sets.c_u",
        "sets.c_hat_u",
        "sets.c_r",
        "sets.rho_ur",
        "sets.tau_r_to_u",
        "gains.lqr.r",
        "gains.bootstrap.lambda",
    ];

    fn value() -> impl Strategy<Value = String> {
        prop_oneof![
            any::<i64>().prop_map(|v| v.to_string()),
            (-1e6f64..1e6).prop_map(|v| format!("{v:?}")),
            any::<f64>().prop_map(|v| format!("{v:?}")),
            Just("nan".to_string()),
            Just("inf".to_string()),
            Just("-0.0".to_string()),
            Just("true".to_string()),
            Just("\"text\"".to_string()),
            Just("[1, 2]".to_string()),
            Just("4294967295".to_string()),
            Just("18446744073709551616".to_string()),
        ]
    }

    proptest! {
        // Bounded for CI: each case loads the configuration once (about a millisecond).
        #![proptest_config(ProptestConfig::with_cases(256))]

        #[test]
        fn a_random_value_for_any_key_loads_or_names_the_key(
            key in prop::sample::select(KEYS),
            v in value(),
        ) {
            let f = Fixture::new();
            let arg = format!("{key}={v}");
            let o = Override::parse(&arg).unwrap();
            match load(&f.path("pendubot.toml"), &[o], ScheduleRequirement::Optional) {
                Ok(_) => {}
                Err(e) => {
                    let text = e.to_string();
                    let last = key.rsplit('.').next().unwrap();
                    // A cross-key rule may name its partner (c_u vs c_hat_u, u_max vs u_min,
                    // theta3 for a singular inertia matrix); the `--set` is always named.
                    prop_assert!(
                        text.contains(&arg) || (e.key.is_some() && text.contains(last)),
                        "{arg}: {text}"
                    );
                }
            }
        }
    }
}

#[test]
fn the_planner_table_loads_with_defaults_and_names_a_bad_key_with_its_line() {
    let f = Fixture::new();
    // The repository's file turns the planner on; its settings are the defaults, and the
    // tracking weights are κ_u's LQR weights.
    let c = f.load(&[]).unwrap();
    let p = c
        .planner
        .expect("planner on in the repository's configuration");
    assert_eq!(p.rules, PlanRules::default());
    assert_eq!(p.settings.horizon_s, PlannerSettings::default().horizon_s);
    assert_eq!(p.settings.objective, pendubot_control::Objective::Effort);
    assert_eq!(p.settings.q_track, c.gains.lqr_q);
    // Off: the paper's controller.
    let off = f.load(&["planner.enabled=false"]).unwrap();
    assert_eq!(off.planner, None);
    // A bad value in the file: file, key and line.
    f.edit(
        "pendubot.toml",
        "[planner]\nenabled = true",
        "[planner]\nenabled = true\nhorizon_s = -1.0",
    );
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("planner.horizon_s"), "{e}");
    assert!(e.line.is_some(), "{e}");
    assert!(e.to_string().contains("pendubot.toml"), "{e}");
    // Cross-checks and unknown keys.
    let e = f
        .load(&["planner.horizon_s=0.6", "planner.max_horizon_s=0.5"])
        .unwrap_err();
    assert_eq!(e.key.as_deref(), Some("planner.horizon_s"), "{e}");
    let e = f
        .load(&["planner.horizon_s=0.6", "planner.speed=1"])
        .unwrap_err();
    assert!(e.to_string().contains("speed"), "{e}");
}

#[test]
fn the_planners_objective_is_time_or_effort_and_a_bad_one_names_its_key_and_line() {
    use pendubot_control::Objective;
    let f = Fixture::new();
    let effort = f.load(&["planner.objective=\"effort\""]).unwrap();
    assert_eq!(
        effort.planner.unwrap().settings.objective,
        Objective::Effort
    );
    let time = f.load(&["planner.objective=\"time\""]).unwrap();
    assert_eq!(time.planner.unwrap().settings.objective, Objective::Time);
    let e = f.load(&["planner.wait_s=-0.1"]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("planner.wait_s"), "{e}");
    f.edit(
        "pendubot.toml",
        "objective = \"effort\"",
        "objective = \"fast\"",
    );
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("planner.objective"), "{e}");
    assert!(e.line.is_some(), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("\"fast\"") && msg.contains("\"time\""),
        "{msg}"
    );
}

#[test]
fn a_bad_rig_table_fails_the_load_with_its_key_and_line() {
    let f = Fixture::new();
    let comedi = r#"[board]
kind = "comedi"

[board.comedi]
device = "/dev/comedi0"
encoder_subdevice = 4
dac_subdevice = 1
dac_channel = 0
dac_range_index = 0
aref = 0
dio_subdevice = 3
enable_line = { channel = 0, active_high = true }

[board.joint1]
encoder_channel = 0
counts_per_rev = 4096
sign = 1
zero_offset_counts = 0
counter_bits = 24
counter_encoding = "offset_binary"

[board.joint2]
encoder_channel = 1
counts_per_rev = 4096
sign = 1
zero_offset_counts = 0
counter_bits = 24
counter_encoding = "offset_binary"

[board.motor]
torque_to_volts = 2.0
dac_range_v = 5.0
torque_limit_nm = 1.5
"#;
    let main = f.path("pendubot.toml");
    let text = std::fs::read_to_string(&main).unwrap();
    let start = text.find("[board]").unwrap();
    let end = start + text[start..].find("\n[sim]").unwrap();
    std::fs::write(&main, format!("{}{comedi}{}", &text[..start], &text[end..])).unwrap();
    let c = f.load(&[]).unwrap();
    assert_eq!(c.board.kind(), BoardKind::Comedi);
    let BoardSpec::Comedi { comedi, rig } = &c.board else {
        panic!("expected a comedi spec, got {:?}", c.board);
    };
    assert_eq!(
        (comedi.encoder_subdevice, comedi.dio_subdevice),
        (4, Some(3))
    );
    assert_eq!(rig.joint1.counter_bits, 24);
    assert_eq!(rig.motor.torque_limit_nm, 1.5);
    assert_eq!(c.torque_limit_nm(), 1.5);
    // A misspelt key in [board.joint1], written in the file: refused at load with file, the
    // full key and its line.
    f.edit(
        "pendubot.toml",
        "counter_bits = 24\n",
        "counter_bits = 24\nsing = -1\n",
    );
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("board.joint1.sing"), "{e}");
    assert_eq!(e.line, Some(f.line_of("pendubot.toml", "sing = -1")), "{e}");
    assert!(
        e.file.ends_with("pendubot.toml") && e.message.contains("sing"),
        "{e}"
    );
    f.edit("pendubot.toml", "sing = -1\n", "");
    // A value out of range in [board.joint2]: its key and line.
    let j2 = "encoder_channel = 1\ncounts_per_rev = 4096\nsign = ";
    f.edit("pendubot.toml", &format!("{j2}1\n"), &format!("{j2}2\n"));
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("board.joint2.sign"), "{e}");
    assert_eq!(e.line, Some(f.line_of("pendubot.toml", "sign = 2")), "{e}");
    f.edit("pendubot.toml", &format!("{j2}2\n"), &format!("{j2}1\n"));
    assert!(f.load(&[]).is_ok());
    // Both joints on one encoder: refused at load, naming the key and its line.
    f.edit(
        "pendubot.toml",
        "encoder_channel = 1\n",
        "encoder_channel = 0\n",
    );
    let e = f.load(&[]).unwrap_err();
    assert!(
        e.key
            .as_deref()
            .is_some_and(|k| k.starts_with("board.joint")),
        "{e}"
    );
    assert!(e.line.is_some(), "{e}");
    // An unknown key in a rig table.
    let e = f
        .load(&[
            "board.joint1.encoder_channel=0",
            "board.joint2.encoder_channel=1",
            "board.motor.volts=1",
        ])
        .unwrap_err();
    assert!(e.to_string().contains("volts"), "{e}");
    // The simulated board has no rig.
    let sim = Fixture::new().load(&[]).unwrap();
    assert!(sim.board.rig().is_none());
    // The kind's own table missing: named, at load.
    let e = Fixture::new()
        .load(&["board.kind=\"quanser-hil\""])
        .unwrap_err();
    assert_eq!(e.key.as_deref(), Some("board.quanser_hil"), "{e}");
}

#[test]
fn the_configurations_in_docs_hardware_md_parse_and_validate() {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Top {
        board: pendubot_daq::config::BoardConfig,
        safety: Option<pendubot_control::safety::SafetyConfig>,
    }
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/hardware.md");
    let doc = std::fs::read_to_string(path).unwrap();
    let blocks: Vec<&str> = doc
        .split("```toml")
        .skip(1)
        .map(|b| b.split("```").next().unwrap())
        .collect();
    assert_eq!(blocks.len(), 2, "a Q8-USB and a MultiQ-3 example");
    let mut kinds = Vec::new();
    for b in blocks {
        let t: Top = toml::from_str(b).unwrap_or_else(|e| panic!("{e}\n{b}"));
        let spec = t.board.spec().unwrap_or_else(|e| panic!("{e}\n{b}"));
        assert!(spec.rig().is_some(), "{b}");
        if let Some(s) = t.safety {
            s.validate().unwrap();
        }
        kinds.push(spec.kind());
    }
    assert_eq!(kinds, [BoardKind::QuanserHil, BoardKind::Comedi]);
}

/// The `toml` block that follows `heading` in docs/hardware.md.
fn hardware_example(heading: &str) -> String {
    let doc = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/hardware.md"),
    )
    .unwrap();
    let at = doc
        .find(heading)
        .unwrap_or_else(|| panic!("no {heading:?}"));
    let start = at + doc[at..].find("```toml\n").unwrap() + "```toml\n".len();
    let end = start + doc[start..].find("```").unwrap();
    doc[start..end].to_string()
}

impl Fixture {
    /// The repository's schedules too (designed for the simulator's 10 N·m).
    fn with_schedules(self) -> Fixture {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/schedules");
        for name in ["r_to_u", "ur_to_r", "ru_to_r"] {
            let file = format!("{name}.toml");
            std::fs::copy(src.join(&file), self.path("schedules").join(&file)).unwrap();
        }
        self
    }

    /// The main file's `[board]` table replaced by `board` (which may bring more tables).
    fn with_board(self, board: &str) -> Fixture {
        let main = self.path("pendubot.toml");
        let text = std::fs::read_to_string(&main).unwrap();
        let start = text.find("[board]").unwrap();
        let end = start + text[start..].find("\n[sim]").unwrap();
        std::fs::write(&main, format!("{}{board}{}", &text[..start], &text[end..])).unwrap();
        self
    }
}

#[test]
fn the_hardware_examples_are_refused_against_throws_designed_for_more_torque() {
    for heading in ["### Quanser Q8-USB", "### MultiQ-3 under comedi"] {
        let f = Fixture::new()
            .with_schedules()
            .with_board(&hardware_example(heading));
        let e = f
            .load_as(&[], ScheduleRequirement::Required)
            .expect_err(heading);
        let text = e.to_string();
        assert!(e.file.ends_with("r_to_u.toml"), "{heading}: {text}");
        assert_eq!(e.key.as_deref(), Some("design.torque_limit_nm"), "{text}");
        assert_eq!(
            e.line,
            Some(f.line_of("schedules/r_to_u.toml", "torque_limit_nm = 10.0")),
            "{text}"
        );
        for part in [
            "designed for a torque limit of 10 N·m",
            "board.motor.torque_limit_nm = 1.5 N·m",
            "pendubot design throws --write --config",
            "pendubot.toml",
        ] {
            assert!(
                text.contains(part),
                "{heading}: {part:?} missing from {text}"
            );
        }
        // The excitation (identify's first step on a new rig) still loads; the hybrid
        // controller is refused with the same error.
        let c = f.load_as(&[], ScheduleRequirement::Optional).unwrap();
        assert!(c.schedules.is_none());
        assert_eq!(c.torque_limit_nm(), 1.5);
        assert_eq!(c.hybrid_params().unwrap_err(), e);
        // A design tool that rewrites the schedules does not read them.
        f.load_as(&[], ScheduleRequirement::Ignored).unwrap();
        // A motor that gives the designed 10 N·m loads.
        let c = f
            .load_as(
                &[
                    "board.motor.torque_limit_nm=10.0",
                    "board.motor.torque_to_volts=0.5",
                ],
                ScheduleRequirement::Required,
            )
            .unwrap();
        assert!(c.hybrid_params().is_ok());
    }
}

#[test]
fn the_simulator_s_limit_below_the_design_is_refused_and_names_its_key() {
    let f = Fixture::new().with_schedules();
    let e = f
        .load_as(&["sim.torque_limit_nm=5"], ScheduleRequirement::Required)
        .unwrap_err();
    assert!(
        e.message.contains("sim.torque_limit_nm = 5 N·m") && e.message.contains("10 N·m"),
        "{e}"
    );
    // Above the design's limit is fine: the throws fit.
    f.load_as(&["sim.torque_limit_nm=20"], ScheduleRequirement::Required)
        .unwrap();
}

#[test]
fn compression_and_rt_cpu_are_typed_at_load_and_bad_ones_name_key_and_line() {
    let f = Fixture::new();
    let c = f.load(&[]).unwrap();
    assert_eq!(c.log.compression, Compression::Zstd);
    assert_eq!(c.rt.cpu, CpuPin::Core(1));
    let c = f.load(&["log.compression=none", "rt.cpu=none"]).unwrap();
    assert_eq!(c.log.compression, Compression::None);
    assert_eq!(c.rt.cpu, CpuPin::Unpinned);
    assert_eq!(f.load(&["rt.cpu=3"]).unwrap().rt.cpu, CpuPin::Core(3));
    for (k, value, quoted) in [
        ("cpu", "\"all\"", "\"all\""),
        ("cpu", "-1", "-1"),
        ("cpu", "8192", "8192"),
        ("cpu", "1.5", "1.5"),
    ] {
        let f = Fixture::new();
        f.set_key("pendubot.toml", k, value);
        let e = f.load(&[]).unwrap_err();
        assert_eq!(e.key.as_deref(), Some("rt.cpu"), "{e}");
        assert_eq!(
            e.line,
            Some(f.line_of("pendubot.toml", &format!("{k} = {value}"))),
            "{e}"
        );
        assert!(
            e.message.contains(quoted) && e.message.contains("\"none\""),
            "{e}"
        );
    }
    let f = Fixture::new();
    f.set_key("pendubot.toml", "compression", "\"lz4\"");
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("log.compression"), "{e}");
    assert_eq!(
        e.line,
        Some(f.line_of("pendubot.toml", "compression = \"lz4\"")),
        "{e}"
    );
    assert!(e.message.contains("\"lz4\""), "{e}");
}

#[test]
fn the_observer_gains_are_typed_matrices_in_the_file_s_row_order() {
    let f = Fixture::new();
    let c = f
        .load(&["gains.observer.l_throw=[[1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [7.0, 8.0]]"])
        .unwrap();
    let lt = c.gains.l_throw.unwrap();
    assert_eq!((lt[(0, 1)], lt[(2, 0)], lt[(3, 1)]), (2.0, 5.0, 8.0));
    assert_eq!(
        pendubot_control::observer::gain_rows(&lt),
        [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [7.0, 8.0]]
    );
    let e = f
        .load(&["gains.observer.l=[[1.0, 2.0], [3.0, 4.0]]"])
        .unwrap_err();
    assert!(e.to_string().contains("observer.l"), "{e}");
}

#[test]
fn the_observer_bank_s_delays_are_whole_periods_and_a_bank_too_large_is_refused() {
    let f = Fixture::new();
    // The repository's keys (0: off): the paper's single observer, no velocity filter.
    let c = f.load(&[]).unwrap();
    assert_eq!(
        (c.gains.delays_periods(c.ts()), c.gains.velocity_filter_ms),
        (vec![0], 0.0)
    );
    let c = f
        .load(&[
            "gains.observer.delay_max_ms=10",
            "gains.observer.delay_step_ms=2.5",
            "gains.observer.velocity_filter_ms=20",
        ])
        .unwrap();
    let ts = c.ts();
    let want: Vec<u32> = (0..5)
        .map(|i| (f64::from(i) * 2.5e-3 / ts).round() as u32)
        .collect();
    assert!(want[4] > 0);
    assert_eq!(c.gains.delays_periods(ts), want);
    assert!((c.gains.velocity_filter_ms - 20.0).abs() < 1e-12);
    let e = f
        .load(&[
            "gains.observer.delay_max_ms=40",
            "gains.observer.delay_step_ms=1",
        ])
        .unwrap_err();
    assert_eq!(e.key.as_deref(), Some("observer.delay_step_ms"), "{e}");
    assert!(e.message.contains("41 members; at most 16"), "{e}");
}

#[test]
fn the_safety_monitor_is_built_once_from_the_configuration() {
    let f = Fixture::new();
    assert!(f.load(&[]).unwrap().safety_monitor().unwrap().is_none());
    let c = f
        .load(&[
            "safety.max_joint_speed_rad_s=60.0",
            "safety.speed_limit_rad_s=40.0",
        ])
        .unwrap();
    assert!(c.safety_monitor().unwrap().is_some());
}

#[test]
fn a_plant_that_moved_from_the_throws_design_model_is_a_warning_naming_the_redesign() {
    // Issue 22: after `identify --write` the gains, sets and throws were still for the old θ,
    // and nothing said so.
    let f = Fixture::new();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/schedules");
    for name in ["r_to_u", "ur_to_r", "ru_to_r"] {
        let file = format!("{name}.toml");
        std::fs::copy(src.join(&file), f.path(&format!("schedules/{file}"))).unwrap();
    }
    let c = f.load(&[]).unwrap();
    assert!(c.warnings.is_empty(), "{:?}", c.warnings);
    // 1 % is within the tolerance; 5 % on θ4 is not.
    let theta4 = c.plant.theta4;
    let c = f
        .load(&[&format!("plant.theta4={}", theta4 * 1.01)])
        .unwrap();
    assert!(c.warnings.is_empty(), "{:?}", c.warnings);
    let c = f
        .load(&[&format!("plant.theta4={}", theta4 * 1.05)])
        .unwrap();
    assert_eq!(c.warnings.len(), 1, "{:?}", c.warnings);
    let w = &c.warnings[0];
    for needle in [
        "differs by up to 5.0 % (theta4)",
        "r_to_u.toml",
        "ru_to_r.toml",
        "pendubot design lqr --write`, `design observer --write`, `design basins --write`, \
         `design throws --write`",
    ] {
        assert!(w.contains(needle), "{needle:?} not in {w}");
    }
}
