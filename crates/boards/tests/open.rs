//! The shared opener against the stand-in vendor libraries: a Quanser HIL card and a comedi
//! MultiQ-3, opened from their `BoardSpec` exactly as the daemon and `pendubot board` open them.

use pendubot_boards::{self as boards, OpenedBoard, WithBoard};
use pendubot_daq::DaqError;
use pendubot_daq::config::BoardSpec;
use pendubot_daq::sim::SimSettings;
use pendubot_model::Equilibrium;
use pendubot_standin_probe::{Card, Dev, hil_cfg, multiq3_cfg, multiq3_rig, rig};
use std::f64::consts::PI;

/// Reads the angles and the raw counts, and keeps the description.
struct Probe;

impl WithBoard for Probe {
    type Output = Result<([f64; 2], [i64; 2], String), DaqError>;
    fn with<B: OpenedBoard>(self, mut board: B) -> Self::Output {
        let a = board.read_angles()?;
        let raw = board.read_raw_counts()?;
        Ok((a.into(), raw, board.describe()))
    }
}

fn open(spec: &BoardSpec) -> <Probe as WithBoard>::Output {
    boards::open(
        spec,
        &SimSettings::default(),
        0.0005,
        Equilibrium::Rest.state(),
        Vec::new(),
        Probe,
    )
    .unwrap()
}

#[test]
fn the_opener_opens_a_quanser_card_and_a_comedi_device_from_their_specs() {
    let card = Card::new("opener");
    card.set_encoders(100, -20);
    let spec = BoardSpec::QuanserHil {
        hil: hil_cfg("opener"),
        rig: rig(100, -20),
    };
    let (angles, raw, text) = open(&spec).unwrap();
    assert_eq!(angles, [PI, 0.0], "at rest: A_r");
    assert_eq!(raw, [100, -20]);
    assert!(text.contains("quanser hil card q8_usb"), "{text}");
    assert_eq!(
        card.opened(),
        (1, false),
        "opened once, closed when the visit ended"
    );

    let d = Dev::new("/dev/standin-opener");
    d.set_encoders(7, 9);
    let spec = BoardSpec::Comedi {
        comedi: multiq3_cfg("/dev/standin-opener"),
        rig: multiq3_rig(7, 9),
    };
    let (angles, raw, _) = open(&spec).unwrap();
    assert_eq!(angles, [PI, 0.0]);
    assert_eq!(raw, [7, 9]);
    assert!(!d.opened().1, "closed when the visit ended");
}
