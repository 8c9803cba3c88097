//! Library functions behind `pendubot board check` and `pendubot board calibrate-zero`: a live
//! view of the encoders with the amplifier disabled, and recording the zero offsets with the
//! arm hanging at rest. They take any board the opener (`pendubot_boards`) opens.
//!
//! Neither runs in the control loop; they sleep and allocate freely. Both keep the hardware
//! watchdog alive by calling [`Board::heartbeat`] every millisecond.

use pendubot_daq::calibration::RawEncoders;
use pendubot_daq::{Angles, Board, DaqError, Describe};
use std::io::{self, Write};
use std::time::{Duration, Instant};

/// How often the checks touch the board (and reload the watchdog).
const POLL: Duration = Duration::from_millis(1);
/// How often `board_check` prints a line.
const PRINT_EVERY: Duration = Duration::from_millis(100);

/// What [`board_check`] found.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CheckReport {
    /// Disabling the amplifier worked.
    pub amplifier_disabled: bool,
    /// Writing zero torque worked.
    pub zero_written: bool,
    /// Successful encoder reads.
    pub reads: u64,
    /// Failed encoder reads, and the first failure's message.
    pub read_errors: u64,
    /// Failed heartbeats (watchdog reloads).
    pub heartbeat_errors: u64,
    /// The first error of any step.
    pub first_error: Option<String>,
    /// Smallest and largest φ1 seen, rad.
    pub phi1_range: Option<(f64, f64)>,
    /// Smallest and largest φ2 seen, rad.
    pub phi2_range: Option<(f64, f64)>,
}

impl CheckReport {
    /// Whether every step worked.
    pub fn ok(&self) -> bool {
        self.amplifier_disabled
            && self.zero_written
            && self.reads > 0
            && self.read_errors == 0
            && self.heartbeat_errors == 0
    }
}

fn widen(r: &mut Option<(f64, f64)>, v: f64) {
    *r = Some(match *r {
        None => (v, v),
        Some((lo, hi)) => (lo.min(v), hi.max(v)),
    });
}

fn deg(rad: f64) -> f64 {
    rad.to_degrees()
}

/// Disables the amplifier, writes zero torque, then for `duration` reads the encoders and prints
/// the angles (10 lines a second) to `out`, and ends with a summary of what works and what
/// fails. Move the arm by hand meanwhile: φ1 should read 180° hanging down and grow
/// counter-clockwise, φ2 should read 0° with link 2 hanging in line with link 1.
///
/// Returns `Err` only if writing to `out` fails; board failures are in the report.
pub fn board_check<B: Board + Describe>(
    board: &mut B,
    duration: Duration,
    out: &mut impl Write,
) -> io::Result<CheckReport> {
    let mut rep = CheckReport::default();
    writeln!(out, "{}", board.describe())?;
    let note = |rep: &mut CheckReport, e: String| {
        if rep.first_error.is_none() {
            rep.first_error = Some(e);
        }
    };
    match board.set_amplifier(false) {
        Ok(()) => rep.amplifier_disabled = true,
        Err(e) => note(&mut rep, format!("disable amplifier: {e}")),
    }
    writeln!(
        out,
        "amplifier disable: {}",
        if rep.amplifier_disabled {
            "ok"
        } else {
            "FAILED"
        }
    )?;
    match board.zero() {
        Ok(()) => rep.zero_written = true,
        Err(e) => note(&mut rep, format!("zero output: {e}")),
    }
    writeln!(
        out,
        "zero output: {}",
        if rep.zero_written { "ok" } else { "FAILED" }
    )?;
    let start = Instant::now();
    let mut next_print = start;
    let mut last: Option<Angles> = None;
    while start.elapsed() < duration {
        match board.read_angles() {
            Ok(a) => {
                rep.reads += 1;
                widen(&mut rep.phi1_range, a.phi1);
                widen(&mut rep.phi2_range, a.phi2);
                last = Some(a);
            }
            Err(e) => {
                rep.read_errors += 1;
                note(&mut rep, format!("read encoders: {e}"));
            }
        }
        if let Err(e) = board.heartbeat() {
            rep.heartbeat_errors += 1;
            note(&mut rep, format!("heartbeat: {e}"));
        }
        if Instant::now() >= next_print {
            let t = start.elapsed().as_secs_f64();
            match last {
                Some(a) => writeln!(
                    out,
                    "t={t:6.2} s  phi1={:9.4} rad ({:8.2} deg)  phi2={:9.4} rad ({:8.2} deg)",
                    a.phi1,
                    deg(a.phi1),
                    a.phi2,
                    deg(a.phi2)
                )?,
                None => writeln!(out, "t={t:6.2} s  no reading")?,
            }
            next_print += PRINT_EVERY;
        }
        std::thread::sleep(POLL);
    }
    let _ = board.safe_stop();
    writeln!(
        out,
        "encoder reads: {} ok, {} failed",
        rep.reads, rep.read_errors
    )?;
    if let (Some(r1), Some(r2)) = (rep.phi1_range, rep.phi2_range) {
        writeln!(
            out,
            "phi1 seen in [{:.2}, {:.2}] deg, phi2 in [{:.2}, {:.2}] deg{}",
            deg(r1.0),
            deg(r1.1),
            deg(r2.0),
            deg(r2.1),
            if r1.1 - r1.0 < 1e-9 && r2.1 - r2.0 < 1e-9 {
                " (no motion seen: was the arm moved? are the encoders wired?)"
            } else {
                ""
            }
        )?;
    }
    writeln!(out, "watchdog heartbeats: {} failed", rep.heartbeat_errors)?;
    match &rep.first_error {
        Some(e) => writeln!(out, "FAILED: {e}")?,
        None => writeln!(out, "all checks passed")?,
    }
    Ok(rep)
}

/// The zero offsets recorded by [`calibrate_zero`]: the counts of each encoder with the arm
/// hanging at rest, in the counters' signed frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ZeroOffsets {
    /// `board.joint1.zero_offset_counts`.
    pub joint1: i64,
    /// `board.joint2.zero_offset_counts`.
    pub joint2: i64,
}

impl ZeroOffsets {
    /// The TOML lines to paste into the configuration.
    pub fn to_toml(&self) -> String {
        format!(
            "[board.joint1]\nzero_offset_counts = {}\n\n[board.joint2]\nzero_offset_counts = {}\n",
            self.joint1, self.joint2
        )
    }
}

/// Why [`calibrate_zero`] failed.
#[derive(Debug)]
pub enum CalibrateError {
    /// The board failed.
    Board(DaqError),
    /// The arm moved by more than `tolerance_counts` while the offsets were sampled.
    Moving {
        /// 1 or 2.
        joint: u8,
        /// The spread of the counts seen.
        spread_counts: i64,
    },
}

impl std::fmt::Display for CalibrateError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CalibrateError::Board(e) => write!(f, "board error while calibrating: {e}"),
            CalibrateError::Moving {
                joint,
                spread_counts,
            } => write!(
                f,
                "joint {joint} moved by {spread_counts} counts while sampling: let the arm hang still and retry"
            ),
        }
    }
}

impl std::error::Error for CalibrateError {}

/// Samples both encoders for half a second with the amplifier disabled and the arm hanging at
/// rest, and returns their counts as the zero offsets. Fails if either count spreads by more
/// than 2 counts (the arm was still swinging).
pub fn calibrate_zero<B>(board: &mut B) -> Result<ZeroOffsets, CalibrateError>
where
    B: Board<Error = DaqError> + RawEncoders,
{
    const SAMPLES: usize = 500;
    const TOLERANCE: i64 = 2;
    board.set_amplifier(false).map_err(CalibrateError::Board)?;
    board.zero().map_err(CalibrateError::Board)?;
    let mut lo = [i64::MAX; 2];
    let mut hi = [i64::MIN; 2];
    let mut sum = [0i128; 2];
    for _ in 0..SAMPLES {
        let c = board.read_raw_counts().map_err(CalibrateError::Board)?;
        for i in 0..2 {
            lo[i] = lo[i].min(c[i]);
            hi[i] = hi[i].max(c[i]);
            sum[i] += i128::from(c[i]);
        }
        board.heartbeat().map_err(CalibrateError::Board)?;
        std::thread::sleep(POLL);
    }
    for i in 0..2 {
        let spread = hi[i] - lo[i];
        if spread > TOLERANCE {
            return Err(CalibrateError::Moving {
                joint: i as u8 + 1,
                spread_counts: spread,
            });
        }
    }
    let mean = |i: usize| (sum[i] as f64 / SAMPLES as f64).round() as i64;
    Ok(ZeroOffsets {
        joint1: mean(0),
        joint2: mean(1),
    })
}
