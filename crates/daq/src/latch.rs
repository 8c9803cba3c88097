//! The fault latch the hardware backends share: once a board has faulted it writes 0 V on every
//! torque command and refuses to enable the amplifier until the daemon is restarted; a failed
//! write trips the latch; a non-finite command writes 0 V and is reported without latching.
//! Each backend supplies its raw output and its latch; the rules live here, once.

use crate::ErrorKind;
use crate::calibration::MotorScale;
use crate::error::DaqError;

/// A hardware backend with a fault latch.
pub trait Latched {
    /// The latch: the first fault, once there is one.
    fn latch(&mut self) -> &mut Option<DaqError>;
    /// The first fault, if the board has faulted.
    fn latched(&self) -> Option<&DaqError>;
    /// Writes `v` volts to the motor's analog output.
    fn write_volts(&mut self, v: f64) -> Result<(), DaqError>;
    /// Sets the amplifier-enable line.
    fn write_enable(&mut self, enabled: bool) -> Result<(), DaqError>;
    /// The torque-to-volts conversion with its saturation.
    fn motor_scale(&self) -> &MotorScale;

    /// The latched fault, as an error to return, if the board has faulted.
    fn faulted_error(&self) -> Option<DaqError> {
        self.latched().map(|f| {
            DaqError::new(
                ErrorKind::Fault,
                format!("the board is stopped after a fault ({f}); restart to clear it"),
            )
        })
    }

    /// Drives the output to 0 V and disables the amplifier, latches `e` if it is the first
    /// fault, and returns it.
    fn trip(&mut self, e: DaqError) -> DaqError {
        let _ = self.write_volts(0.0);
        let _ = self.write_enable(false);
        let latch = self.latch();
        if latch.is_none() {
            *latch = Some(e.clone());
        }
        e
    }

    /// `Board::write_torque` for a latched backend.
    fn latched_write_torque(&mut self, tau_nm: f64) -> Result<(), DaqError> {
        if let Some(e) = self.faulted_error() {
            let _ = self.write_volts(0.0);
            return Err(e);
        }
        let v = self.motor_scale().volts(tau_nm);
        if let Err(e) = self.write_volts(v) {
            return Err(self.trip(e));
        }
        if !tau_nm.is_finite() {
            return Err(DaqError::new(
                ErrorKind::OutOfRange,
                format!("torque command {tau_nm} is not finite; wrote 0 V"),
            ));
        }
        Ok(())
    }

    /// `Board::set_amplifier` for a latched backend.
    fn latched_set_amplifier(&mut self, enabled: bool) -> Result<(), DaqError> {
        if enabled && let Some(e) = self.faulted_error() {
            return Err(e);
        }
        match self.write_enable(enabled) {
            Ok(()) => Ok(()),
            Err(e) => Err(self.trip(e)),
        }
    }
}
