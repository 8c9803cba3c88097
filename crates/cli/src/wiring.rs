//! The wiring check behind `pendubot board wiring` (issue 22, commissioning's first step): with
//! the arm hanging at rest, are the zero offsets right, and does a small torque pulse move the
//! joints the way the motor and encoder signs say?
//!
//! # What it reads
//!
//! - **At rest** (amplifier off): φ1 must read π (hanging, A_r) and φ2 zero, each within
//!   [`WiringOptions::rest_tolerance_rad`]. Otherwise the zero offset is wrong, and the fix is the
//!   counts read now (what `board calibrate-zero` records).
//! - **The pulse** (amplifier on, a positive torque on joint 1 for a few periods): at A_r a
//!   positive torque accelerates φ1 positively and φ2 negatively (`N(0)⁻¹ e1 = [θ2, −(θ2 + θ3)] /
//!   det`, both entries non-zero for any pendubot). So:
//!
//!   | φ1 moved | φ2 moved | meaning |
//!   | --- | --- | --- |
//!   | + | − | wired as configured |
//!   | − | + | the motor's sign is reversed (or both encoders': indistinguishable) |
//!   | − | − | joint 1's encoder sign is reversed |
//!   | + | + | joint 2's encoder sign is reversed |
//!
//! # Safety
//!
//! The pulse is bounded ([`WiringOptions::pulse_nm`], at most a fifth of the configured limit, for
//! [`WiringOptions::pulse_s`]); every period the angles are checked against
//! [`WiringOptions::trip_rad`] around rest, and an excursion beyond it zeroes the torque at once
//! and ends the check. The amplifier is enabled only for the pulse and its settling, and the
//! board is safe-stopped on every way out.
//!
//! The pulse runs through the one control path and its runtime (`pendubot_runner::Runtime`),
//! with [`PulseLaw`] as the law: the board's activation, the trip before the write, and the
//! deactivation on every way out are the loop's own. The readings at rest only read, with the
//! amplifier off.

use nalgebra::Vector2;
use pendubot_control::{Law, Mode, Output, Plan};
use pendubot_daq::calibration::RawEncoders;
use pendubot_daq::{Board, DaqError};
use pendubot_log::NoLog;
use pendubot_model::{State, wrap_angle};
use pendubot_planner::NoPlans;
use pendubot_runner::sim::{period_ns, run_on_sim_clock};
use pendubot_runner::{ControlLoop, Fault, Runtime, Stop};
use std::f64::consts::PI;
use std::fmt;
use std::ops::ControlFlow;
use std::time::Duration;

/// Raw counter reads averaged for a zero offset's fix.
const RAW_READS: u32 = 50;

/// Settings of [`wiring_check`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WiringOptions {
    /// The control period: one read per period.
    pub period: Duration,
    /// Wait a period after each read (a real board). Off for a board whose plant steps on
    /// each read (the simulated board, the stand-ins).
    pub pace: bool,
    /// Periods read at rest.
    pub rest_periods: u32,
    /// Largest distance from A_r at rest, rad.
    pub rest_tolerance_rad: f64,
    /// The most a joint may move while "at rest", rad.
    pub still_rad: f64,
    /// The pulse's torque, N·m (capped at a fifth of the board's limit).
    pub pulse_nm: f64,
    /// The pulse's length, s.
    pub pulse_s: f64,
    /// The least motion that counts as a response, rad.
    pub response_rad: f64,
    /// Any joint farther than this from where it rested ends the check at zero torque, rad.
    pub trip_rad: f64,
}

impl Default for WiringOptions {
    fn default() -> Self {
        WiringOptions {
            period: Duration::from_micros(500),
            pace: true,
            rest_periods: 400,
            rest_tolerance_rad: 0.1,
            still_rad: 0.01,
            pulse_nm: 0.3,
            pulse_s: 0.05,
            response_rad: 0.004,
            trip_rad: 0.35,
        }
    }
}

/// Something the check found wrong, with the configuration key that fixes it.
#[derive(Debug, Clone, PartialEq)]
pub enum Finding {
    /// The arm moved while it should hang still.
    Moving { joint: u8, spread_rad: f64 },
    /// A joint reads away from A_r at rest: its zero offset is off.
    ZeroOffset {
        joint: u8,
        reads_rad: f64,
        expected_rad: f64,
        counts: i64,
    },
    /// The pulse moved neither joint.
    NoResponse { moved_rad: [f64; 2] },
    /// The motor turns the other way than configured.
    MotorSign { torque_to_volts: f64 },
    /// A joint's encoder counts the other way than configured.
    EncoderSign { joint: u8, sign: i32 },
    /// A joint left the trip band during the pulse: stopped at zero torque.
    Tripped {
        joint: u8,
        excursion_rad: f64,
        limit_rad: f64,
    },
}

impl fmt::Display for Finding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Finding::Moving { joint, spread_rad } => write!(
                f,
                "joint {joint} moved by {:.2}° while it should hang still: let the arm settle and run again",
                spread_rad.to_degrees()
            ),
            Finding::ZeroOffset {
                joint,
                reads_rad,
                expected_rad,
                counts,
            } => write!(
                f,
                "joint {joint} reads {:.1}° hanging at rest, expected {:.0}°: set board.joint{joint}.zero_offset_counts = {counts}",
                reads_rad.to_degrees(),
                expected_rad.to_degrees()
            ),
            Finding::NoResponse { moved_rad } => write!(
                f,
                "the torque pulse did not move both joints clearly (φ1 {:+.3}°, φ2 {:+.3}°): is the amplifier enabled and the motor connected? check board.motor.torque_to_volts and the enable line",
                moved_rad[0].to_degrees(),
                moved_rad[1].to_degrees()
            ),
            Finding::MotorSign { torque_to_volts } => write!(
                f,
                "a positive torque turned link 1 clockwise: the motor's direction is reversed (or both encoders'): set board.motor.torque_to_volts = {torque_to_volts}"
            ),
            Finding::EncoderSign { joint, sign } => write!(
                f,
                "joint {joint}'s encoder counts the wrong way: set board.joint{joint}.sign = {sign}"
            ),
            Finding::Tripped {
                joint,
                excursion_rad,
                limit_rad,
            } => write!(
                f,
                "joint {joint} moved {:.1}° from rest during the pulse, beyond the check's {:.0}° limit: stopped at zero torque (is the pulse too strong for this arm? a sign or gain far off?)",
                excursion_rad.to_degrees(),
                limit_rad.to_degrees()
            ),
        }
    }
}

/// What [`wiring_check`] saw and found.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct WiringReport {
    /// φ1, φ2 at rest (mean), rad.
    pub rest_rad: [f64; 2],
    /// How far each joint moved by the end of the pulse, rad (None if no pulse ran).
    pub moved_rad: Option<[f64; 2]>,
    /// The largest distance of a joint from rest during the pulse and its settling, rad.
    pub max_excursion_rad: f64,
    /// The pulse's torque, N·m.
    pub pulse_nm: f64,
    /// What is wrong; empty when the wiring is as configured.
    pub findings: Vec<Finding>,
}

impl WiringReport {
    /// Whether the wiring is as configured.
    pub fn ok(&self) -> bool {
        self.findings.is_empty()
    }
}

/// The calibration the findings are phrased against: the configured signs and motor gain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wired {
    pub joint_sign: [i32; 2],
    pub torque_to_volts: f64,
}

/// Runs the check (see the module documentation). Board errors end it, after a safe stop.
pub fn wiring_check<B>(
    board: &mut B,
    wired: Wired,
    opts: &WiringOptions,
) -> Result<WiringReport, DaqError>
where
    B: Board<Error = DaqError> + RawEncoders,
{
    let r = run(board, wired, opts);
    let stop = board.safe_stop();
    let rep = r?;
    stop?;
    Ok(rep)
}

fn read(
    board: &mut impl Board<Error = DaqError>,
    opts: &WiringOptions,
) -> Result<[f64; 2], DaqError> {
    let a = board.read_angles()?;
    board.heartbeat()?;
    if opts.pace {
        std::thread::sleep(opts.period);
    }
    Ok([a.phi1, a.phi2])
}

fn run<B>(board: &mut B, wired: Wired, opts: &WiringOptions) -> Result<WiringReport, DaqError>
where
    B: Board<Error = DaqError> + RawEncoders,
{
    let mut rep = WiringReport::default();
    board.safe_stop()?;
    // At rest: the mean angle of each joint, how much it moved, and the raw counts.
    let expected = [PI, 0.0];
    let first = read(board, opts)?;
    let mut sum = [0.0; 2];
    let mut spread = [0.0f64; 2];
    for _ in 0..opts.rest_periods.max(1) {
        let a = read(board, opts)?;
        for j in 0..2 {
            let d = wrap_angle(a[j] - first[j]);
            sum[j] += d;
            spread[j] = spread[j].max(d.abs());
        }
    }
    let n = f64::from(opts.rest_periods.max(1));
    for j in 0..2 {
        rep.rest_rad[j] = wrap_angle(first[j] + sum[j] / n);
        if spread[j] > opts.still_rad {
            rep.findings.push(Finding::Moving {
                joint: j as u8 + 1,
                spread_rad: spread[j],
            });
        }
    }
    if !rep.findings.is_empty() {
        return Ok(rep);
    }
    for (j, &want) in expected.iter().enumerate() {
        let reads = rep.rest_rad[j];
        if wrap_angle(reads - want).abs() > opts.rest_tolerance_rad {
            // The fix is the counts at rest (read only now: a board without counters, the
            // simulated one, never has a zero offset to fix).
            let mut raw_sum = 0i128;
            for _ in 0..RAW_READS {
                raw_sum += i128::from(board.read_raw_counts()?[j]);
            }
            rep.findings.push(Finding::ZeroOffset {
                joint: j as u8 + 1,
                reads_rad: reads,
                expected_rad: want,
                counts: (raw_sum / i128::from(RAW_READS)) as i64,
            });
        }
    }
    if !rep.findings.is_empty() {
        // The pulse's reading assumes the arm hangs at A_r.
        return Ok(rep);
    }

    // The pulse, then as long again at zero torque to see the arm settle.
    rep.pulse_nm = opts.pulse_nm.min(0.2 * board.torque_limit_nm());
    let ts = opts.period.as_secs_f64().max(1e-6);
    let pulse = (opts.pulse_s / ts).round().clamp(1.0, 1e5) as u32;
    let law = PulseLaw {
        torque_nm: rep.pulse_nm,
        pulse_periods: pulse,
        start: rep.rest_rad,
        trip_rad: opts.trip_rad,
        k: 0,
        tripped: None,
    };
    let mut rt = Runtime::new(
        ControlLoop::new(&mut *board, law),
        NoPlans,
        NoLog,
        period_ns(ts),
    )
    .with_duration(Some(f64::from(2 * pulse) * ts));
    let start = rep.rest_rad;
    let mut moved = None;
    let mut max_excursion: f64 = 0.0;
    let result = run_on_sim_clock(&mut rt, opts.pace, |p, _| {
        let away = [
            wrap_angle(p.y.phi1 - start[0]),
            wrap_angle(p.y.phi2 - start[1]),
        ];
        max_excursion = max_excursion.max(away[0].abs()).max(away[1].abs());
        if p.k == u64::from(pulse) {
            moved = Some(away);
        }
        ControlFlow::Continue(())
    });
    rep.max_excursion_rad = max_excursion;
    rep.moved_rad = moved;
    match result.stop {
        Stop::Duration => {}
        Stop::Fault(Fault::Period(pendubot_runner::LoopFault::Board(e))) => return Err(e),
        other => {
            return Err(DaqError::new(
                pendubot_daq::ErrorKind::Other,
                format!("the pulse's loop stopped early: {other:?}"),
            ));
        }
    }
    if let Some((joint, excursion_rad)) = rt.ctrl.law.tripped {
        rep.max_excursion_rad = rep.max_excursion_rad.max(excursion_rad);
        rep.findings.push(Finding::Tripped {
            joint,
            excursion_rad,
            limit_rad: opts.trip_rad,
        });
        return Ok(rep);
    }
    let moved = rep.moved_rad.unwrap_or_default();
    let dir = moved.map(|m| {
        if m.abs() < opts.response_rad {
            0
        } else {
            m.signum() as i32
        }
    });
    match dir {
        [1, -1] => {}
        [-1, 1] => rep.findings.push(Finding::MotorSign {
            torque_to_volts: -wired.torque_to_volts,
        }),
        [-1, -1] => rep.findings.push(Finding::EncoderSign {
            joint: 1,
            sign: -wired.joint_sign[0],
        }),
        [1, 1] => rep.findings.push(Finding::EncoderSign {
            joint: 2,
            sign: -wired.joint_sign[1],
        }),
        _ => rep.findings.push(Finding::NoResponse { moved_rad: moved }),
    }
    Ok(rep)
}

/// The wiring check's law: `torque_nm` for `pulse_periods` periods, then zero; zero from the
/// first period any joint reads farther than `trip_rad` from `start` (the trip is decided on the
/// period's reading, before its command is written). An open-loop test input: it logs as the
/// excitation's mode, with the measured angles as x̂.
#[derive(Debug, Clone)]
pub struct PulseLaw {
    torque_nm: f64,
    pulse_periods: u32,
    start: [f64; 2],
    trip_rad: f64,
    k: u32,
    /// The joint (1, 2) that left the band and how far, once it has.
    tripped: Option<(u8, f64)>,
}

impl Law for PulseLaw {
    fn step(&mut self, y: Vector2<f64>, periods: u32, _plan: Option<&Plan>) -> Output {
        if self.tripped.is_none() {
            for j in 0..2 {
                let d = wrap_angle(y[j] - self.start[j]).abs();
                if d > self.trip_rad {
                    self.tripped = Some((j as u8 + 1, d));
                    break;
                }
            }
        }
        let u = if self.tripped.is_none() && self.k < self.pulse_periods {
            self.torque_nm
        } else {
            0.0
        };
        self.k = self.k.saturating_add(periods.max(1));
        let x_hat = State::new(y[0], 0.0, y[1], 0.0);
        Output {
            u,
            x_hat,
            mode: Mode::EXCITE,
            tau: 0.0,
            jump: None,
            v_u: f64::NAN,
            v_r: f64::NAN,
            w_r: f64::NAN,
            fault: !x_hat.iter().all(|v| v.is_finite()),
        }
    }

    fn mode(&self) -> Mode {
        Mode::EXCITE
    }
}
