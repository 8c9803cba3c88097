//! A physical `[plant]` (issue 19): θ derived from it, the rig's file loads, and what is
//! refused at load, naming the file, the key and the line.

use super::*;
use crate::tests::Fixture;

const PHYSICAL: &str = "[plant.physical]
mass_kg = [0.5234602302310271, 0.6255677234174437]
length_m = [0.2, 0.3]
com_m = [0.2, 0.25569305436052964]
inertia_kgm2 = [0.031887199591513114, 0.05086984812807257]
motor_inertia_kgm2 = 0.0
gear_ratio = 6.0
viscous_friction_nms = [0.0, 0.0]
coulomb_friction_nm = [0.0, 0.0]
";

const THETAS: &str = "theta1 = 0.0266
theta2 = 0.0092
theta3 = 0.0074
theta4 = 0.1803
theta5 = 0.0634
theta6 = 0.0130
theta7 = 0.0042
";

/// The fixture with its θ table replaced by the DFKI pendubot's physical one.
fn physical() -> Fixture {
    let f = Fixture::new();
    f.edit("pendubot.toml", THETAS, "");
    f.edit("pendubot.toml", "[board]", &format!("{PHYSICAL}\n[board]"));
    f
}

#[test]
fn a_physical_plant_gives_theta_of_eq_1_to_the_controller_and_the_board() {
    let c = physical().load(&[]).unwrap();
    let p = pendubot_model::Physical::DFKI_C1;
    assert_eq!(c.physical, Some(p));
    assert_eq!(c.plant, p.model_theta());
    assert_eq!(c.sim.plant, p.theta());
    assert_eq!(c.sim_physical, Some(p));
    assert_eq!(c.sim.atan_friction_nm, [0.0, 0.0]);
    // A θ-only configuration is unchanged and has no physical description.
    let d = Fixture::new().load(&[]).unwrap();
    assert_eq!(d.plant, Theta::PAPER);
    assert_eq!((d.physical, d.sim_physical), (None, None));
}

#[test]
fn the_true_plant_takes_physical_overrides_with_negative_friction() {
    let f = physical();
    let c = f
        .load(&[
            "sim.plant.physical.viscous_friction_nms=[-0.1,0.0]",
            "sim.plant.physical.coulomb_friction_nm=[0.0,-0.2]",
            "sim.plant.physical.motor_inertia_kgm2=1e-4",
            "sim.plant.physical.com_m=[0.25,0.25569305436052964]",
        ])
        .unwrap();
    let t = c.sim.plant;
    assert_eq!(t.theta6, -0.1);
    assert_eq!(c.sim.atan_friction_nm, [0.0, -0.2]);
    for (got, want) in c.sim.motor_inertia.iter().zip([37e-4, -6e-4, 36e-4]) {
        assert!((got - want).abs() < 1e-15, "{:?}", c.sim.motor_inertia);
    }
    assert!((t.theta4 - (0.5234602302310271 * 0.25 + 0.6255677234174437 * 0.2)).abs() < 1e-12);
    // The controller's model is untouched.
    assert_eq!(c.plant, pendubot_model::Physical::DFKI_C1.model_theta());
    // A θ plant's viscous friction may be negative in the sim, never in [plant].
    assert_eq!(
        Fixture::new()
            .load(&["sim.plant.theta6=-0.05"])
            .unwrap()
            .sim
            .plant
            .theta6,
        -0.05
    );
    let e = Fixture::new().load(&["plant.theta6=-0.05"]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("plant.theta6"), "{e}");
}

#[test]
fn a_theta_table_beside_a_physical_one_is_refused_naming_file_key_and_line() {
    let f = physical();
    f.edit(
        "pendubot.toml",
        "gravity = 9.81",
        "gravity = 9.81\ntheta3 = 0.0074",
    );
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("plant.theta3"), "{e}");
    assert_eq!(e.line, Some(f.line_of("pendubot.toml", "theta3 =")));
    assert!(e.file.ends_with("pendubot.toml"), "{e}");
    assert!(e.to_string().contains("beside a physical"), "{e}");
    // In the sim table too.
    let e = physical()
        .load(&["sim.plant.theta1=0.05", "sim.plant.physical.gear_ratio=6.0"])
        .unwrap_err();
    assert_eq!(e.key.as_deref(), Some("sim.plant.theta1"), "{e}");
}

#[test]
fn a_physical_plant_missing_a_key_or_with_a_zero_mass_is_refused_at_its_line() {
    let f = physical();
    f.set_key("pendubot.toml", "mass_kg", "[0.5234602302310271, 0.0]");
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("plant.physical.mass_kg.1"), "{e}");
    assert_eq!(e.line, Some(f.line_of("pendubot.toml", "mass_kg =")));
    let f = physical();
    f.set_key("pendubot.toml", "length_m", "[-0.2, 0.3]");
    assert_eq!(
        f.load(&[]).unwrap_err().key.as_deref(),
        Some("plant.physical.length_m.0")
    );
    let f = physical();
    f.set_key(
        "pendubot.toml",
        "inertia_kgm2",
        "[0.01, 0.05086984812807257]",
    );
    let e = f.load(&[]).unwrap_err();
    assert_eq!(
        e.key.as_deref(),
        Some("plant.physical.inertia_kgm2.0"),
        "{e}"
    );
    assert!(e.to_string().contains("inconsistent"), "{e}");
    let f = physical();
    f.edit("pendubot.toml", "gear_ratio = 6.0\n", "");
    let e = f.load(&[]).unwrap_err();
    assert!(e.to_string().contains("gear_ratio"), "{e}");
    assert!(e.file.ends_with("pendubot.toml") && e.line.is_some(), "{e}");
    // θ incomplete without a physical table.
    let f = Fixture::new();
    f.edit("pendubot.toml", "theta5 = 0.0634\n", "");
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("plant.theta5"), "{e}");
    assert!(e.line.is_some(), "{e}");
}

#[test]
fn the_rig_configuration_of_the_benchmarks_pendubot_loads() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/rigs/dfki-c1/pendubot.toml");
    let c = load(&path, &[], ScheduleRequirement::Optional).unwrap();
    assert_eq!(c.physical, Some(pendubot_model::Physical::DFKI_C1));
    assert_eq!(c.sim.torque_limit_nm, 6.0);
    assert_eq!(c.sim.encoder_counts_per_rev, 0);
}
