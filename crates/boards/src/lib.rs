//! The one opener of the board `[board]` names, shared by the daemon and the CLI's `board`
//! tools: [`open`] builds the simulated board, a Quanser HIL card or a comedi device from the
//! validated [`BoardSpec`] and hands it to a [`WithBoard`] visitor.
//!
//! The loop uses boards through generics (no `dyn` in the loop), so the caller does not get a
//! boxed board back: it says what to do with whichever board was opened, once, generically, and
//! [`open`] calls that with the concrete type. Every backend's error is the one [`DaqError`].
//!
//! ```no_run
//! # use pendubot_boards::{self as boards, OpenedBoard, WithBoard};
//! # use pendubot_daq::{Angles, DaqError, config::BoardSpec, sim::SimSettings};
//! struct ReadOnce;
//! impl WithBoard for ReadOnce {
//!     type Output = Result<Angles, DaqError>;
//!     fn with<B: OpenedBoard>(self, mut board: B) -> Self::Output {
//!         board.read_angles()
//!     }
//! }
//! let x0 = pendubot_model::Equilibrium::Rest.state();
//! let spec = BoardSpec::Sim;
//! let angles = boards::open(&spec, &SimSettings::default(), 0.0005, x0, Vec::new(), ReadOnce);
//! ```

pub mod lock;

use pendubot_comedi::ComediBoard;
use pendubot_daq::calibration::RawEncoders;
use pendubot_daq::config::BoardSpec;
use pendubot_daq::sim::{Pulse, SimBoard, SimSettings};
use pendubot_daq::{Board, DaqError, Describe, ErrorKind};
use pendubot_model::State;
use pendubot_quanser::QuanserBoard;
use std::time::Duration;

/// What every board [`open`] can return offers: the loop's [`Board`] with the one error type,
/// the wiring description and raw counts of the `board` tools, and `Send` (the daemon moves it
/// to the loop thread).
pub trait OpenedBoard: Board<Error = DaqError> + Describe + RawEncoders + Send + 'static {}

impl<B> OpenedBoard for B where B: Board<Error = DaqError> + Describe + RawEncoders + Send + 'static {}

/// What to do with the opened board, whichever backend it is.
pub trait WithBoard {
    /// What the visit returns.
    type Output;

    /// Uses the board (it is dropped, safely stopped, when this returns unless kept).
    fn with<B: OpenedBoard>(self, board: B) -> Self::Output;
}

/// Opens the board of `spec` and gives it to `visitor`.
///
/// * `BoardSpec::Sim`: a [`SimBoard`] with `sim`, stepped by `ts` per read, its true plant
///   starting at `x0`, with the torque `pulses` (the only board that takes them);
/// * `BoardSpec::QuanserHil`: a [`QuanserBoard`] whose watchdog counts control periods of `ts`;
/// * `BoardSpec::Comedi`: a [`ComediBoard`].
///
/// Errors say which board could not be opened and why ("cannot open the Quanser board: cannot
/// load the Quanser HIL library; tried: …"); their kind is the backend's.
pub fn open<V: WithBoard>(
    spec: &BoardSpec,
    sim: &SimSettings,
    ts: f64,
    x0: State,
    pulses: Vec<Pulse>,
    visitor: V,
) -> Result<V::Output, DaqError> {
    if !(ts.is_finite() && ts > 0.0) {
        return Err(DaqError::new(
            ErrorKind::Config,
            format!("the control period must be positive, got {ts} s"),
        ));
    }
    if !pulses.is_empty() && !matches!(spec, BoardSpec::Sim) {
        return Err(DaqError::new(
            ErrorKind::Config,
            format!(
                "torque pulses need the simulated board, not board.kind = \"{}\"",
                spec.kind().name()
            ),
        ));
    }
    match spec {
        BoardSpec::Sim => {
            let board = SimBoard::new(sim.clone(), ts, x0, pulses)
                .map_err(|e| e.context("cannot set up the simulated board"))?;
            Ok(visitor.with(board))
        }
        BoardSpec::QuanserHil { hil, rig } => {
            // The period to whole nanoseconds (a configured period is whole microseconds).
            let period = Duration::from_nanos((ts * 1e9).round() as u64);
            let board = QuanserBoard::open(hil, rig, period)
                .map_err(|e| e.context("cannot open the Quanser board"))?;
            Ok(visitor.with(board))
        }
        BoardSpec::Comedi { comedi, rig } => {
            let board = ComediBoard::open(comedi, rig)
                .map_err(|e| e.context("cannot open the comedi board"))?;
            Ok(visitor.with(board))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pendubot_daq::BoardError;
    use pendubot_daq::config::{
        ComediConfig, CounterEncoding, JointCalibration, MotorConfig, QuanserHilConfig,
        RigCalibration,
    };
    use pendubot_model::Equilibrium;
    use std::f64::consts::PI;

    /// Reads the angles once and says how the board describes itself.
    struct Probe;

    impl WithBoard for Probe {
        type Output = (Result<[f64; 2], DaqError>, String, f64);
        fn with<B: OpenedBoard>(self, mut board: B) -> Self::Output {
            let a = board.read_angles().map(<[f64; 2]>::from);
            (a, board.describe(), board.torque_limit_nm())
        }
    }

    fn rig() -> RigCalibration {
        let joint = |ch| JointCalibration {
            encoder_channel: ch,
            counts_per_rev: 4096,
            sign: 1,
            zero_offset_counts: 0,
            counter_bits: 32,
            counter_encoding: CounterEncoding::TwosComplement,
        };
        RigCalibration {
            joint1: joint(0),
            joint2: joint(1),
            motor: MotorConfig {
                torque_to_volts: 2.0,
                dac_range_v: 10.0,
                torque_limit_nm: 1.5,
            },
        }
    }

    fn quanser(library: &str) -> BoardSpec {
        BoardSpec::QuanserHil {
            hil: QuanserHilConfig {
                library: Some(library.into()),
                message_library: None,
                card_type: "q8_usb".into(),
                card_id: "0".into(),
                watchdog_periods: 10,
                analog_channel: 0,
                enable_line: None,
                zero_encoders_at_open: false,
            },
            rig: rig(),
        }
    }

    fn open_probe(
        spec: &BoardSpec,
        pulses: Vec<Pulse>,
    ) -> Result<<Probe as WithBoard>::Output, DaqError> {
        let sim = SimSettings {
            angle_noise_rad: 0.0,
            ..SimSettings::default()
        };
        open(spec, &sim, 0.0005, Equilibrium::Rest.state(), pulses, Probe)
    }

    #[test]
    fn the_sim_spec_opens_the_simulated_board_at_x0() {
        let (angles, description, limit) = open_probe(&BoardSpec::Sim, Vec::new()).unwrap();
        let [phi1, phi2] = angles.unwrap();
        assert!(
            (phi1 - PI).abs() < 1e-2 && phi2.abs() < 1e-2,
            "{phi1} {phi2}"
        );
        assert_eq!(description, "no wiring description for this board");
        assert_eq!(limit, SimSettings::default().torque_limit_nm);
    }

    #[test]
    fn a_hardware_board_whose_library_is_missing_is_refused_with_what_and_where() {
        let e = open_probe(&quanser("/nonexistent/libhil.so"), Vec::new())
            .err()
            .unwrap();
        assert_eq!(e.kind(), ErrorKind::Config);
        let m = e.to_string();
        assert!(
            m.starts_with("cannot open the Quanser board: cannot load the")
                && m.contains("/nonexistent/libhil.so"),
            "{m}"
        );

        let comedi = BoardSpec::Comedi {
            comedi: ComediConfig {
                library: Some("/nonexistent/libcomedi.so.0".into()),
                device: "/dev/comedi0".into(),
                encoder_subdevice: 4,
                dac_subdevice: 1,
                dac_channel: 0,
                dac_range_index: 0,
                aref: 0,
                dio_subdevice: None,
                enable_line: None,
            },
            rig: rig(),
        };
        let m = open_probe(&comedi, Vec::new()).err().unwrap().to_string();
        assert!(
            m.starts_with("cannot open the comedi board: cannot load the comedi library")
                && m.contains("/nonexistent/libcomedi.so.0"),
            "{m}"
        );
    }

    #[test]
    fn pulses_and_bad_sim_settings_are_refused_before_anything_opens() {
        let pulse = Pulse {
            t_start_s: 1.0,
            joint: 1,
            torque_nm: 0.5,
            duration_s: 0.1,
        };
        let m = open_probe(&quanser("/nonexistent/libhil.so"), vec![pulse])
            .err()
            .unwrap()
            .to_string();
        assert!(
            m.contains("torque pulses need the simulated board") && m.contains("quanser-hil"),
            "{m}"
        );
        let bad = SimSettings {
            delay_steps: pendubot_daq::sim::MAX_DELAY_STEPS + 1,
            ..SimSettings::default()
        };
        let e = open(
            &BoardSpec::Sim,
            &bad,
            0.0005,
            Equilibrium::Rest.state(),
            Vec::new(),
            Probe,
        )
        .err()
        .unwrap();
        assert_eq!(e.kind(), ErrorKind::Config);
        assert!(
            e.to_string()
                .starts_with("cannot set up the simulated board: simulated board: delay_steps"),
            "{e}"
        );
    }
}
