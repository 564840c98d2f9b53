//! The firmware's `mc_fault_code`.

use std::fmt;

macro_rules! fault_codes {
    ($($(#[$doc:meta])* $name:ident = $code:literal, $text:literal;)*) => {
        /// Fault code reported in GET_VALUES (firmware `mc_fault_code`).
        ///
        /// Codes this crate does not name are kept as [`FaultCode::Other`]; decoding never
        /// produces `Other` for a named code.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize)]
        pub enum FaultCode {
            /// No fault (0).
            #[default]
            None,
            $($(#[$doc])* $name,)*
            /// A code without a name here.
            Other(u8),
        }

        impl FaultCode {
            /// The code from its wire value.
            pub fn from_u8(code: u8) -> Self {
                match code {
                    0 => FaultCode::None,
                    $($code => FaultCode::$name,)*
                    other => FaultCode::Other(other),
                }
            }

            /// The wire value.
            pub fn to_u8(self) -> u8 {
                match self {
                    FaultCode::None => 0,
                    $(FaultCode::$name => $code,)*
                    FaultCode::Other(c) => c,
                }
            }

            /// A short human description.
            pub fn description(self) -> &'static str {
                match self {
                    FaultCode::None => "no fault",
                    $(FaultCode::$name => $text,)*
                    FaultCode::Other(_) => "unknown fault code",
                }
            }
        }
    };
}

fault_codes! {
    /// Input voltage above the configured maximum (1).
    OverVoltage = 1, "over voltage";
    /// Input voltage below the configured minimum (2).
    UnderVoltage = 2, "under voltage";
    /// Gate driver (DRV) fault (3).
    Drv = 3, "gate driver (DRV) fault";
    /// Phase current above the absolute maximum (4).
    AbsOverCurrent = 4, "absolute over current";
    /// MOSFET over temperature (5).
    OverTempFet = 5, "MOSFET over temperature";
    /// Motor over temperature (6).
    OverTempMotor = 6, "motor over temperature";
    /// Gate driver supply over voltage (7).
    GateDriverOverVoltage = 7, "gate driver over voltage";
    /// Gate driver supply under voltage (8).
    GateDriverUnderVoltage = 8, "gate driver under voltage";
    /// MCU supply under voltage (9).
    McuUnderVoltage = 9, "MCU under voltage";
    /// Booted after a watchdog reset (10).
    BootingFromWatchdogReset = 10, "booting from watchdog reset";
    /// SPI encoder fault (11).
    EncoderSpi = 11, "SPI encoder fault";
    /// Sin/cos encoder amplitude too low (12).
    EncoderSincosBelowMinAmplitude = 12, "sin/cos encoder below minimum amplitude";
    /// Sin/cos encoder amplitude too high (13).
    EncoderSincosAboveMaxAmplitude = 13, "sin/cos encoder above maximum amplitude";
    /// Flash corruption (14).
    FlashCorruption = 14, "flash corruption";
    /// Current sensor 1 offset too high (15).
    HighOffsetCurrentSensor1 = 15, "high offset on current sensor 1";
    /// Current sensor 2 offset too high (16).
    HighOffsetCurrentSensor2 = 16, "high offset on current sensor 2";
    /// Current sensor 3 offset too high (17).
    HighOffsetCurrentSensor3 = 17, "high offset on current sensor 3";
    /// Unbalanced phase currents (18).
    UnbalancedCurrents = 18, "unbalanced currents";
    /// Hardware brake input fault (19).
    Brk = 19, "BRK fault";
    /// Resolver loss of tracking (20).
    ResolverLot = 20, "resolver loss of tracking";
    /// Resolver degradation of signal (21).
    ResolverDos = 21, "resolver degradation of signal";
    /// Resolver loss of signal (22).
    ResolverLos = 22, "resolver loss of signal";
    /// App configuration flash corruption (23).
    FlashCorruptionAppCfg = 23, "app configuration flash corruption";
    /// Motor configuration flash corruption (24).
    FlashCorruptionMcCfg = 24, "motor configuration flash corruption";
    /// Encoder sees no magnet (25).
    EncoderNoMagnet = 25, "encoder: no magnet";
    /// Encoder magnet too strong (26).
    EncoderMagnetTooStrong = 26, "encoder: magnet too strong";
    /// Phase filter fault (27).
    PhaseFilter = 27, "phase filter fault";
    /// Generic encoder fault (28).
    EncoderFault = 28, "encoder fault";
    /// Low-voltage output fault (29).
    LvOutputFault = 29, "low-voltage output fault";
    /// Over speed (31).
    Overspeed = 31, "over speed";
    /// Absolute over speed (33).
    AbsOverspeed = 33, "absolute over speed";
}

impl fmt::Display for FaultCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} (fault code {})", self.description(), self.to_u8())
    }
}

impl From<u8> for FaultCode {
    fn from(code: u8) -> Self {
        FaultCode::from_u8(code)
    }
}

impl From<FaultCode> for u8 {
    fn from(code: FaultCode) -> u8 {
        code.to_u8()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_round_trips_and_named_codes_are_never_other() {
        for code in 0..=255u8 {
            let f = FaultCode::from_u8(code);
            assert_eq!(f.to_u8(), code);
            if code <= 29 || code == 31 || code == 33 {
                assert!(!matches!(f, FaultCode::Other(_)), "{code}");
            } else {
                assert_eq!(f, FaultCode::Other(code));
            }
        }
        assert_eq!(FaultCode::from_u8(5), FaultCode::OverTempFet);
        assert_eq!(
            FaultCode::from_u8(6).to_string(),
            "motor over temperature (fault code 6)"
        );
    }
}
