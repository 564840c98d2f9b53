//! KISS / BLHeli_32 / AM32 ESC telemetry: the 10-byte frame sent on the one-wire
//! telemetry line (115200 baud 8N1).
//!
//! ```text
//! byte 0     temperature, °C            u8
//! bytes 1-2  voltage, × 0.01 V          u16 big-endian
//! bytes 3-4  current, × 0.01 A          u16
//! bytes 5-6  consumption, mAh           u16
//! bytes 7-8  electrical rpm / 100       u16
//! byte 9     CRC-8 (poly 0x07, init 0) over bytes 0-8
//! ```
//!
//! The frame has no start byte, so a byte stream is synchronised by the CRC alone. The
//! streaming [`KissDecoder`] therefore only locks on when two consecutive windows both check
//! (a random window passes with probability 1/256, two with 1/65536) and drops ONE byte on
//! any failure. When the transport knows the frame boundaries (one reply per DShot telemetry
//! request, separated by line idle), use [`decode_kiss_frame`] directly.

use crate::protocol::crc::crc8;

/// Length of a telemetry frame, bytes.
pub const FRAME_LEN: usize = 10;
/// Default bound on the bytes a [`KissDecoder`] buffers.
pub const DEFAULT_BUFFER_CAPACITY: usize = 4096;

/// One telemetry frame, in the units the ESC reports (named with their unit).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct KissTelemetry {
    /// ESC temperature, °C (resolution 1 °C, 0..255).
    pub temperature_c: f64,
    /// Input voltage, V (resolution 0.01 V, 0..655.35).
    pub voltage_v: f64,
    /// Current, A (resolution 0.01 A, 0..655.35).
    pub current_a: f64,
    /// Charge consumed since power-up, mAh (resolution 1 mAh, 0..65535).
    pub consumption_mah: f64,
    /// Electrical speed, ERPM (resolution 100, 0..6 553 500).
    pub erpm: f64,
}

/// Why 10 bytes are not a valid telemetry frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum KissError {
    /// Fewer than 10 bytes.
    #[error("KISS telemetry frame needs 10 bytes, got {0}")]
    Short(usize),
    /// The CRC byte does not match.
    #[error("KISS telemetry CRC mismatch: frame says 0x{expected:02X}, bytes give 0x{actual:02X}")]
    Crc {
        /// CRC carried by the frame.
        expected: u8,
        /// CRC computed over bytes 0-8.
        actual: u8,
    },
}

/// Decodes the frame in the first 10 bytes of `bytes` (extra bytes are ignored).
pub fn decode_kiss_frame(bytes: &[u8]) -> Result<KissTelemetry, KissError> {
    let Some(frame) = bytes.get(..FRAME_LEN) else {
        return Err(KissError::Short(bytes.len()));
    };
    let (Some(body), Some(&expected)) = (frame.get(..9), frame.get(9)) else {
        return Err(KissError::Short(bytes.len()));
    };
    let actual = crc8(body);
    if actual != expected {
        return Err(KissError::Crc { expected, actual });
    }
    let be = |i: usize| {
        f64::from(u16::from_be_bytes([
            body.get(i).copied().unwrap_or(0),
            body.get(i + 1).copied().unwrap_or(0),
        ]))
    };
    Ok(KissTelemetry {
        temperature_c: f64::from(body.first().copied().unwrap_or(0)),
        voltage_v: be(1) / 100.0,
        current_a: be(3) / 100.0,
        consumption_mah: be(5),
        erpm: be(7) * 100.0,
    })
}

/// Encodes a frame, rounding each value to the nearest step of its field and saturating to
/// the field's range (negative values and NaN become 0).
///
/// Rounding (not truncation) keeps values already on the wire grid exact: 0.57 A × 100 is
/// 56.999… in binary floating point and would otherwise go out as 0.56 A.
pub fn encode_kiss_frame(t: &KissTelemetry) -> [u8; FRAME_LEN] {
    let q = |v: f64| v.round() as u16;
    let [v0, v1] = q(t.voltage_v * 100.0).to_be_bytes();
    let [c0, c1] = q(t.current_a * 100.0).to_be_bytes();
    let [m0, m1] = q(t.consumption_mah).to_be_bytes();
    let [e0, e1] = q(t.erpm / 100.0).to_be_bytes();
    let mut frame = [
        t.temperature_c.round() as u8,
        v0,
        v1,
        c0,
        c1,
        m0,
        m1,
        e0,
        e1,
        0,
    ];
    frame[9] = crc8(&frame[..9]);
    frame
}

/// Appends an encoded frame to `out`.
pub fn encode_kiss(t: &KissTelemetry, out: &mut Vec<u8>) {
    out.extend_from_slice(&encode_kiss_frame(t));
}

/// Streaming telemetry decoder with CRC-based synchronisation.
///
/// Unlocked, it accepts a window only if the next 10 bytes also form a valid frame (or, with
/// [`KissDecoder::without_confirmation`], any valid non-zero window). Locked, each 10-byte
/// frame is checked by its CRC alone; a failure drops the lock and ONE byte.
#[derive(Debug, Clone)]
pub struct KissDecoder {
    buf: Vec<u8>,
    rpos: usize,
    locked: bool,
    confirm: bool,
    capacity: usize,
    rejected: u64,
    overflowed: u64,
    frames: u64,
}

impl Default for KissDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl KissDecoder {
    /// A decoder that locks on after two consecutive valid frames.
    pub fn new() -> Self {
        Self {
            buf: Vec::new(),
            rpos: 0,
            locked: false,
            confirm: true,
            capacity: DEFAULT_BUFFER_CAPACITY,
            rejected: 0,
            overflowed: 0,
            frames: 0,
        }
    }

    /// A decoder that trusts the first valid window (for short or sparse streams, e.g. one
    /// frame per request). All-zero windows are still refused while unlocked.
    pub fn without_confirmation() -> Self {
        Self {
            confirm: false,
            ..Self::new()
        }
    }

    /// Appends received bytes (keeping at most the newest 4096 pending bytes).
    pub fn push(&mut self, bytes: &[u8]) {
        if self.rpos > 0 {
            self.buf.drain(..self.rpos);
            self.rpos = 0;
        }
        self.buf.extend_from_slice(bytes);
        let excess = self.buf.len().saturating_sub(self.capacity);
        if excess > 0 {
            self.buf.drain(..excess);
            self.overflowed += excess as u64;
            self.locked = false;
        }
    }

    /// The next telemetry frame, or `None` if more bytes are needed.
    pub fn next_telemetry(&mut self) -> Option<KissTelemetry> {
        loop {
            let pending = self.buf.get(self.rpos..)?;
            if pending.len() < FRAME_LEN {
                return None;
            }
            let first = decode_kiss_frame(pending);
            let accept = match first {
                Err(_) => false,
                Ok(_) if self.locked => true,
                Ok(_)
                    if pending
                        .get(..FRAME_LEN)
                        .is_some_and(|f| f.iter().all(|&b| b == 0)) =>
                {
                    false
                }
                Ok(_) if !self.confirm => true,
                Ok(_) => match pending.get(FRAME_LEN..) {
                    Some(next) if next.len() >= FRAME_LEN => decode_kiss_frame(next).is_ok(),
                    // Wait for the confirming frame.
                    _ => return None,
                },
            };
            match first {
                Ok(t) if accept => {
                    self.rpos += FRAME_LEN;
                    self.locked = true;
                    self.frames += 1;
                    return Some(t);
                }
                _ => {
                    self.rpos += 1;
                    self.rejected += 1;
                    self.locked = false;
                }
            }
        }
    }

    /// Whether the decoder is currently synchronised to the frame boundaries.
    pub fn is_locked(&self) -> bool {
        self.locked
    }

    /// Bytes dropped while searching for frame boundaries.
    pub fn rejected_bytes(&self) -> u64 {
        self.rejected
    }

    /// Bytes dropped because more than the buffer bound was pushed without draining.
    pub fn overflowed_bytes(&self) -> u64 {
        self.overflowed
    }

    /// Frames returned so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }
}

impl Iterator for KissDecoder {
    type Item = KissTelemetry;

    fn next(&mut self) -> Option<KissTelemetry> {
        self.next_telemetry()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encoder_rounds_and_saturates() {
        let f = encode_kiss_frame(&KissTelemetry {
            temperature_c: 300.0,
            voltage_v: -1.0,
            current_a: 1.239,
            consumption_mah: 70_000.0,
            erpm: 12_399.0,
        });
        let t = decode_kiss_frame(&f).expect("own frame");
        assert_eq!(t.temperature_c, 255.0);
        assert_eq!(t.voltage_v, 0.0);
        assert_eq!(t.current_a, 1.24);
        assert_eq!(t.consumption_mah, 65_535.0);
        assert_eq!(t.erpm, 12_400.0);
    }

    #[test]
    fn short_input_is_an_error() {
        assert_eq!(decode_kiss_frame(&[1, 2, 3]), Err(KissError::Short(3)));
    }
}
