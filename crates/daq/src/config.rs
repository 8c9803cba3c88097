//! The `[board.*]` configuration of the hardware backends: serde types (parsed with
//! `deny_unknown_fields`) and their validation, whose errors name the dotted key and quote the
//! value. [`BoardConfig::spec`] turns the raw table into the typed, validated [`BoardSpec`]
//! (`Sim`, `QuanserHil`, `Comedi`), which the configuration's `load()` produces (adding file and
//! line to the errors) and the one opener (`pendubot_boards::open`) opens.
//!
//! ```toml
//! [board]
//! kind = "quanser-hil"
//! [board.quanser_hil]   # library, card_type, card_id, watchdog_periods, analog_channel,
//!                       # enable_line = { channel, active_high }, zero_encoders_at_open
//! [board.comedi]        # library, device, encoder_subdevice, dac_subdevice, dac_channel,
//!                       # dac_range_index, aref, dio_subdevice, enable_line
//! [board.joint1]        # encoder_channel, counts_per_rev, sign, zero_offset_counts,
//! [board.joint2]        # counter_bits, counter_encoding
//! [board.motor]         # torque_to_volts, dac_range_v, torque_limit_nm
//! ```
//!
//! The angle convention these calibrations map onto is the model's (see `pendubot-model`); the
//! mapping itself is in [`crate::calibration`] and `docs/hardware.md`.

use crate::error::ConfigError;
use serde::Deserialize;

/// Which backend `[board]` selects.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BoardKind {
    /// The simulated board (`[sim]`).
    Sim,
    /// A Quanser card through the HIL API (`[board.quanser_hil]`).
    QuanserHil,
    /// A comedi device, e.g. a MultiQ-3 (`[board.comedi]`).
    Comedi,
}

/// The whole `[board]` table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoardConfig {
    /// `board.kind`.
    pub kind: BoardKind,
    /// `[board.quanser_hil]`, required when `kind = "quanser-hil"`.
    pub quanser_hil: Option<QuanserHilConfig>,
    /// `[board.comedi]`, required when `kind = "comedi"`.
    pub comedi: Option<ComediConfig>,
    /// `[board.joint1]`, required for the hardware kinds.
    pub joint1: Option<JointCalibration>,
    /// `[board.joint2]`, required for the hardware kinds.
    pub joint2: Option<JointCalibration>,
    /// `[board.motor]`, required for the hardware kinds.
    pub motor: Option<MotorConfig>,
}

impl BoardConfig {
    /// The typed, validated [`BoardSpec`]: the table for `kind` must be there, every value in it
    /// usable, and for the hardware kinds the joint and motor tables too.
    pub fn spec(&self) -> Result<BoardSpec, ConfigError> {
        match self.kind {
            BoardKind::Sim => Ok(BoardSpec::Sim),
            BoardKind::QuanserHil => {
                let hil = self
                    .quanser_hil
                    .clone()
                    .ok_or_else(|| missing("board.quanser_hil", "quanser-hil"))?;
                let rig = self.rig()?;
                hil.validate_with(&rig)?;
                Ok(BoardSpec::QuanserHil { hil, rig })
            }
            BoardKind::Comedi => {
                let comedi = self
                    .comedi
                    .clone()
                    .ok_or_else(|| missing("board.comedi", "comedi"))?;
                let rig = self.rig()?;
                comedi.validate_with(&rig)?;
                Ok(BoardSpec::Comedi { comedi, rig })
            }
        }
    }

    /// The joint and motor calibration, validated.
    fn rig(&self) -> Result<RigCalibration, ConfigError> {
        let kind = self.kind.name();
        let rig = RigCalibration {
            joint1: self
                .joint1
                .clone()
                .ok_or_else(|| missing("board.joint1", kind))?,
            joint2: self
                .joint2
                .clone()
                .ok_or_else(|| missing("board.joint2", kind))?,
            motor: self
                .motor
                .clone()
                .ok_or_else(|| missing("board.motor", kind))?,
        };
        rig.validate()?;
        Ok(rig)
    }
}

impl BoardKind {
    /// The value of `board.kind` that selects it.
    pub fn name(self) -> &'static str {
        match self {
            BoardKind::Sim => "sim",
            BoardKind::QuanserHil => "quanser-hil",
            BoardKind::Comedi => "comedi",
        }
    }
}

/// The board `[board]` selects, with everything its backend needs, validated: what the
/// configuration's `load()` produces and the one opener (`pendubot_boards::open`)
/// opens.
#[derive(Debug, Clone, PartialEq)]
pub enum BoardSpec {
    /// `kind = "sim"`: the simulated board (its settings are `[sim]`).
    Sim,
    /// `kind = "quanser-hil"`: `[board.quanser_hil]` and the rig calibration.
    QuanserHil {
        /// `[board.quanser_hil]`.
        hil: QuanserHilConfig,
        /// `[board.joint1]`, `[board.joint2]`, `[board.motor]`.
        rig: RigCalibration,
    },
    /// `kind = "comedi"`: `[board.comedi]` and the rig calibration.
    Comedi {
        /// `[board.comedi]`.
        comedi: ComediConfig,
        /// `[board.joint1]`, `[board.joint2]`, `[board.motor]`.
        rig: RigCalibration,
    },
}

impl BoardSpec {
    /// Which backend.
    pub fn kind(&self) -> BoardKind {
        match self {
            BoardSpec::Sim => BoardKind::Sim,
            BoardSpec::QuanserHil { .. } => BoardKind::QuanserHil,
            BoardSpec::Comedi { .. } => BoardKind::Comedi,
        }
    }

    /// The joint and motor calibration of a hardware board; `None` on the simulated board.
    pub fn rig(&self) -> Option<&RigCalibration> {
        match self {
            BoardSpec::Sim => None,
            BoardSpec::QuanserHil { rig, .. } | BoardSpec::Comedi { rig, .. } => Some(rig),
        }
    }
}

fn missing(key: &str, kind: &str) -> ConfigError {
    ConfigError::at_key(
        key,
        format!("the table is required when board.kind = \"{kind}\""),
    )
}

/// A digital output that enables the motor amplifier.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnableLine {
    /// The digital line (HIL) or the channel on `dio_subdevice` (comedi).
    pub channel: u32,
    /// `true` if the amplifier is enabled by a high level.
    pub active_high: bool,
}

/// `[board.quanser_hil]`: a Quanser card through the HIL C API (`hil.h`).
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuanserHilConfig {
    /// Path or file name of the HIL library; default: `libhil.so` in the usual places.
    #[serde(default)]
    pub library: Option<String>,
    /// Path or file name of the library with `msg_get_error_messageA` if the HIL library does not
    /// export it; default `libquanser_common.so`.
    #[serde(default)]
    pub message_library: Option<String>,
    /// The HIL card type, e.g. `"q8_usb"`, `"qpid_e"`, `"q2_usb"`.
    pub card_type: String,
    /// The card identifier, `"0"` for the first card of that type.
    #[serde(default = "default_card_id")]
    pub card_id: String,
    /// The hardware watchdog timeout in control periods.
    #[serde(default = "default_watchdog_periods")]
    pub watchdog_periods: u32,
    /// The analog output wired to the amplifier's command input.
    pub analog_channel: u32,
    /// The digital output that enables the amplifier, if it has one.
    #[serde(default)]
    pub enable_line: Option<EnableLine>,
    /// Set both encoder counters to their `zero_offset_counts` at open: only right if the arm
    /// hangs at rest whenever the daemon starts.
    #[serde(default)]
    pub zero_encoders_at_open: bool,
}

fn default_card_id() -> String {
    "0".to_string()
}

fn default_watchdog_periods() -> u32 {
    10
}

/// What a HIL card type offers, as far as this crate checks it before opening the card.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CardInfo {
    /// The HIL card type string.
    pub card_type: &'static str,
    /// Number of encoder inputs.
    pub encoders: u32,
    /// Number of analog outputs.
    pub analog_outputs: u32,
    /// Number of digital lines usable as outputs.
    pub digital_lines: u32,
    /// Width of the encoder counters, bits.
    pub counter_bits: u32,
}

/// The HIL card types this crate knows (from the vendors' data sheets).
#[rustfmt::skip]
pub const HIL_CARDS: &[CardInfo] = &[
    CardInfo { card_type: "q8_usb", encoders: 8, analog_outputs: 8, digital_lines: 8, counter_bits: 32 },
    CardInfo { card_type: "q8", encoders: 8, analog_outputs: 8, digital_lines: 32, counter_bits: 32 },
    CardInfo { card_type: "q4", encoders: 4, analog_outputs: 4, digital_lines: 16, counter_bits: 32 },
    CardInfo { card_type: "qpid", encoders: 8, analog_outputs: 8, digital_lines: 56, counter_bits: 32 },
    CardInfo { card_type: "qpid_e", encoders: 8, analog_outputs: 8, digital_lines: 56, counter_bits: 32 },
    CardInfo { card_type: "q2_usb", encoders: 2, analog_outputs: 2, digital_lines: 8, counter_bits: 32 },
];

/// The [`CardInfo`] of a HIL card type, if known.
pub fn hil_card(card_type: &str) -> Option<&'static CardInfo> {
    HIL_CARDS.iter().find(|c| c.card_type == card_type)
}

impl QuanserHilConfig {
    /// Checks the table together with the joint calibration it will be used with (channels
    /// against what the card type offers).
    pub fn validate_with(&self, rig: &RigCalibration) -> Result<(), ConfigError> {
        let k = |f: &str| format!("board.quanser_hil.{f}");
        let card = hil_card(&self.card_type).ok_or_else(|| {
            let known: Vec<_> = HIL_CARDS.iter().map(|c| c.card_type).collect();
            ConfigError::at_key(
                k("card_type"),
                format!(
                    "unknown card type \"{}\"; known: {}",
                    self.card_type,
                    known.join(", ")
                ),
            )
        })?;
        if self.card_id.is_empty() {
            return Err(ConfigError::at_key(k("card_id"), "must not be empty"));
        }
        if !(2..=100_000).contains(&self.watchdog_periods) {
            return Err(ConfigError::at_key(
                k("watchdog_periods"),
                format!("must be in 2..=100000, got {}", self.watchdog_periods),
            ));
        }
        if self.analog_channel >= card.analog_outputs {
            return Err(ConfigError::at_key(
                k("analog_channel"),
                format!(
                    "channel {} is out of range: a {} has analog outputs 0..{}",
                    self.analog_channel,
                    card.card_type,
                    card.analog_outputs - 1
                ),
            ));
        }
        if let Some(line) = self.enable_line
            && line.channel >= card.digital_lines
        {
            return Err(ConfigError::at_key(
                k("enable_line.channel"),
                format!(
                    "line {} is out of range: a {} has digital lines 0..{}",
                    line.channel,
                    card.card_type,
                    card.digital_lines - 1
                ),
            ));
        }
        for (name, j) in [("joint1", &rig.joint1), ("joint2", &rig.joint2)] {
            if j.encoder_channel >= card.encoders {
                return Err(ConfigError::at_key(
                    format!("board.{name}.encoder_channel"),
                    format!(
                        "channel {} is out of range: a {} has encoders 0..{}",
                        j.encoder_channel,
                        card.card_type,
                        card.encoders - 1
                    ),
                ));
            }
            if j.counter_bits > card.counter_bits {
                return Err(ConfigError::at_key(
                    format!("board.{name}.counter_bits"),
                    format!(
                        "{} bits is more than the {}-bit counters of a {}",
                        j.counter_bits, card.counter_bits, card.card_type
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// `[board.comedi]`: a comedi device through comedilib (`comedilib.h`), e.g. a MultiQ-3.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComediConfig {
    /// Path or file name of comedilib; default `libcomedi.so.0` / `libcomedi.so`.
    #[serde(default)]
    pub library: Option<String>,
    /// The device file.
    #[serde(default = "default_device")]
    pub device: String,
    /// The counter subdevice with the encoders (4 on a MultiQ-3).
    pub encoder_subdevice: u32,
    /// The analog output subdevice (1 on a MultiQ-3).
    pub dac_subdevice: u32,
    /// The analog output wired to the amplifier's command input.
    pub dac_channel: u32,
    /// The comedi range index of the DAC channel.
    #[serde(default)]
    pub dac_range_index: u32,
    /// The analog reference (0 = `AREF_GROUND`).
    #[serde(default)]
    pub aref: u32,
    /// The digital output (or DIO) subdevice with the amplifier enable line (3 on a MultiQ-3).
    #[serde(default)]
    pub dio_subdevice: Option<u32>,
    /// The enable line on `dio_subdevice`, if the amplifier has one.
    #[serde(default)]
    pub enable_line: Option<EnableLine>,
}

fn default_device() -> String {
    "/dev/comedi0".to_string()
}

impl ComediConfig {
    /// Checks what can be checked without the device (the channels are checked against the
    /// device when it is opened).
    pub fn validate_with(&self, _rig: &RigCalibration) -> Result<(), ConfigError> {
        if self.device.is_empty() {
            return Err(ConfigError::at_key(
                "board.comedi.device",
                "must not be empty",
            ));
        }
        if self.enable_line.is_some() && self.dio_subdevice.is_none() {
            return Err(ConfigError::at_key(
                "board.comedi.dio_subdevice",
                "is required when board.comedi.enable_line is set",
            ));
        }
        Ok(())
    }
}

/// How a counter encodes its value in `counter_bits` bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CounterEncoding {
    /// Two's complement: 0 is 0 (Quanser cards).
    #[default]
    TwosComplement,
    /// Offset binary: 2^(bits−1) is 0 (MultiQ-3 under comedi).
    OffsetBinary,
}

/// `[board.joint1]` / `[board.joint2]`: how a joint's encoder maps onto its model angle.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointCalibration {
    /// The encoder channel.
    pub encoder_channel: u32,
    /// Counts per revolution after quadrature decoding (4 × lines).
    pub counts_per_rev: u32,
    /// +1 if counts grow with the model's positive (counter-clockwise) direction, else −1.
    pub sign: i32,
    /// The count with the arm hanging at rest (`pendubot calibrate`), in the counter's signed
    /// frame.
    #[serde(default)]
    pub zero_offset_counts: i64,
    /// Width of the hardware counter (24 on a MultiQ-3, 32 on a Q8).
    #[serde(default = "default_counter_bits")]
    pub counter_bits: u32,
    /// How the counter encodes its value.
    #[serde(default)]
    pub counter_encoding: CounterEncoding,
}

/// The fewest encoder counts per revolution a joint may have: a 16-line encoder read in
/// quadrature (one count is 0.1 rad); fewer cannot estimate a velocity to balance on.
pub const MIN_COUNTS_PER_REV: u32 = 64;

fn default_counter_bits() -> u32 {
    32
}

impl JointCalibration {
    /// Checks one joint; `name` is `joint1` or `joint2`.
    pub fn validate(&self, name: &str) -> Result<(), ConfigError> {
        let k = |f: &str| format!("board.{name}.{f}");
        if !(8..=32).contains(&self.counter_bits) {
            return Err(ConfigError::at_key(
                k("counter_bits"),
                format!("must be in 8..=32, got {}", self.counter_bits),
            ));
        }
        let half = 1i64 << (self.counter_bits - 1);
        if self.counts_per_rev < MIN_COUNTS_PER_REV || i64::from(self.counts_per_rev) >= half {
            return Err(ConfigError::at_key(
                k("counts_per_rev"),
                format!(
                    "must be in {MIN_COUNTS_PER_REV}..{half} (a 16-line encoder in quadrature at \
                     least, below half the {}-bit counter), got {}",
                    self.counter_bits, self.counts_per_rev
                ),
            ));
        }
        if self.sign != 1 && self.sign != -1 {
            return Err(ConfigError::at_key(
                k("sign"),
                format!("must be 1 or -1, got {}", self.sign),
            ));
        }
        if !(-half..half).contains(&self.zero_offset_counts) {
            return Err(ConfigError::at_key(
                k("zero_offset_counts"),
                format!(
                    "must be in {}..{half} for a {}-bit counter, got {}",
                    -half, self.counter_bits, self.zero_offset_counts
                ),
            ));
        }
        Ok(())
    }
}

/// `[board.motor]`: torque to DAC volts.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotorConfig {
    /// Amplifier command per motor torque, V per N·m (negative flips the direction).
    pub torque_to_volts: f64,
    /// The DAC output is clamped to ±`dac_range_v`, V.
    pub dac_range_v: f64,
    /// Torque commands saturate at ±`torque_limit_nm` before conversion, N·m.
    pub torque_limit_nm: f64,
}

impl MotorConfig {
    /// Checks the motor table.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !self.torque_to_volts.is_finite() || self.torque_to_volts == 0.0 {
            return Err(ConfigError::at_key(
                "board.motor.torque_to_volts",
                format!("must be finite and non-zero, got {}", self.torque_to_volts),
            ));
        }
        for (key, v) in [
            ("board.motor.dac_range_v", self.dac_range_v),
            ("board.motor.torque_limit_nm", self.torque_limit_nm),
        ] {
            if !v.is_finite() || v <= 0.0 {
                return Err(ConfigError::at_key(
                    key,
                    format!("must be finite and positive, got {v}"),
                ));
            }
        }
        Ok(())
    }
}

/// Both joints and the motor: what every hardware backend needs besides its own table.
#[derive(Debug, Clone, PartialEq)]
pub struct RigCalibration {
    /// `[board.joint1]`: link 1, φ1.
    pub joint1: JointCalibration,
    /// `[board.joint2]`: link 2 relative to link 1, φ2.
    pub joint2: JointCalibration,
    /// `[board.motor]`.
    pub motor: MotorConfig,
}

impl RigCalibration {
    /// Checks both joints and the motor, and that the joints use different encoders.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.joint1.validate("joint1")?;
        self.joint2.validate("joint2")?;
        self.motor.validate()?;
        if self.joint1.encoder_channel == self.joint2.encoder_channel {
            return Err(ConfigError::at_key(
                "board.joint2.encoder_channel",
                format!(
                    "is {}, the same encoder as board.joint1.encoder_channel",
                    self.joint2.encoder_channel
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const Q8: &str = r#"
        kind = "quanser-hil"
        [quanser_hil]
        card_type = "q8_usb"
        analog_channel = 0
        enable_line = { channel = 0, active_high = true }
        [joint1]
        encoder_channel = 0
        counts_per_rev = 4096
        sign = 1
        zero_offset_counts = 12
        [joint2]
        encoder_channel = 1
        counts_per_rev = 4096
        sign = -1
        [motor]
        torque_to_volts = 2.0
        dac_range_v = 10.0
        torque_limit_nm = 1.5
    "#;

    fn q8() -> BoardConfig {
        toml::from_str(Q8).unwrap()
    }

    #[test]
    fn a_q8_usb_table_parses_with_defaults_and_validates() {
        let BoardSpec::QuanserHil { hil, rig } = q8().spec().unwrap() else {
            panic!("not a quanser-hil spec");
        };
        assert_eq!(hil.card_id, "0");
        assert_eq!(hil.watchdog_periods, 10);
        assert_eq!(rig.joint2.counter_bits, 32);
        assert_eq!(rig.joint1.zero_offset_counts, 12);
        assert_eq!(q8().spec().unwrap().kind(), BoardKind::QuanserHil);
    }

    #[test]
    fn unknown_keys_are_rejected() {
        let bad = Q8.replace("sign = 1\n", "sign = 1\n        sing = 2\n");
        let e = toml::from_str::<BoardConfig>(&bad).unwrap_err().to_string();
        assert!(e.contains("sing"), "{e}");
    }

    #[test]
    fn errors_name_the_key_and_the_value() {
        let mut b = q8();
        b.quanser_hil.as_mut().unwrap().card_type = "q9".into();
        let e = b.spec().unwrap_err();
        assert_eq!(e.key.as_deref(), Some("board.quanser_hil.card_type"));
        assert!(
            e.message.contains("\"q9\"") && e.message.contains("q8_usb"),
            "{e}"
        );

        let mut b = q8();
        b.quanser_hil.as_mut().unwrap().analog_channel = 8;
        assert_eq!(
            b.spec().unwrap_err().key.as_deref(),
            Some("board.quanser_hil.analog_channel")
        );

        let mut b = q8();
        b.joint2.as_mut().unwrap().encoder_channel = 9;
        let e = b.spec().unwrap_err();
        assert_eq!(e.key.as_deref(), Some("board.joint2.encoder_channel"));
        assert!(e.to_string().contains("channel 9"), "{e}");

        let mut b = q8();
        b.joint1.as_mut().unwrap().sign = 0;
        assert_eq!(
            b.spec().unwrap_err().key.as_deref(),
            Some("board.joint1.sign")
        );

        let mut b = q8();
        b.motor.as_mut().unwrap().torque_limit_nm = f64::NAN;
        assert_eq!(
            b.spec().unwrap_err().key.as_deref(),
            Some("board.motor.torque_limit_nm")
        );

        let mut b = q8();
        b.joint2.as_mut().unwrap().encoder_channel = 0;
        assert_eq!(
            b.spec().unwrap_err().key.as_deref(),
            Some("board.joint2.encoder_channel")
        );

        let mut b = q8();
        b.quanser_hil.as_mut().unwrap().watchdog_periods = 1;
        assert_eq!(
            b.spec().unwrap_err().key.as_deref(),
            Some("board.quanser_hil.watchdog_periods")
        );
    }

    #[test]
    fn a_revolution_must_fit_in_half_the_counter() {
        let mut j = q8().joint1.unwrap();
        j.counter_bits = 12;
        j.counts_per_rev = 2048;
        assert_eq!(
            j.validate("joint1").unwrap_err().key.as_deref(),
            Some("board.joint1.counts_per_rev")
        );
        j.counts_per_rev = 2047;
        j.zero_offset_counts = 0;
        j.validate("joint1").unwrap();
        // Regression (issue 23, row 8): a 1-count encoder was accepted.
        j.counts_per_rev = MIN_COUNTS_PER_REV - 1;
        assert_eq!(
            j.validate("joint1").unwrap_err().key.as_deref(),
            Some("board.joint1.counts_per_rev")
        );
        j.counts_per_rev = MIN_COUNTS_PER_REV;
        j.validate("joint1").unwrap();
    }

    #[test]
    fn a_missing_table_for_the_kind_is_named() {
        let mut b = q8();
        b.motor = None;
        assert_eq!(b.spec().unwrap_err().key.as_deref(), Some("board.motor"));
        b.kind = BoardKind::Comedi;
        assert_eq!(b.spec().unwrap_err().key.as_deref(), Some("board.comedi"));
        b.kind = BoardKind::Sim;
        assert_eq!(b.spec().unwrap(), BoardSpec::Sim);
        assert!(b.spec().unwrap().rig().is_none());
    }
}
