//! The fault latch the hardware backends share: once a board has faulted it writes 0 V on every
//! torque command and refuses to enable the amplifier until the daemon is restarted; a failed
//! write trips the latch; a non-finite command writes 0 V and is reported without latching.
//! Each backend supplies its raw output and its latch; the rules live here, once.

use crate::ErrorKind;
use crate::calibration::MotorScale;
use crate::error::DaqError;

/// A hardware backend with a fault latch.
pub(crate) trait Latched {
    /// The latched fault, as an error to return, if the board has faulted.
    fn latched_fault(&self) -> Option<DaqError>;
    /// Writes `volts` to the motor's analog output.
    fn output_volts(&mut self, volts: f64) -> Result<(), DaqError>;
    /// Sets the amplifier-enable line.
    fn output_enable(&mut self, enabled: bool) -> Result<(), DaqError>;
    /// Latches `e` (writing 0 V and disabling the amplifier) and returns it.
    fn trip_latch(&mut self, e: DaqError) -> DaqError;
    /// The torque-to-volts conversion with its saturation.
    fn motor_scale(&self) -> &MotorScale;

    /// `Board::write_torque` for a latched backend.
    fn latched_write_torque(&mut self, tau_nm: f64) -> Result<(), DaqError> {
        if let Some(e) = self.latched_fault() {
            let _ = self.output_volts(0.0);
            return Err(e);
        }
        let v = self.motor_scale().volts(tau_nm);
        if let Err(e) = self.output_volts(v) {
            return Err(self.trip_latch(e));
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
        if enabled && let Some(e) = self.latched_fault() {
            return Err(e);
        }
        match self.output_enable(enabled) {
            Ok(()) => Ok(()),
            Err(e) => Err(self.trip_latch(e)),
        }
    }
}
