//! VESC packet framing: `start, length, payload, CRC-16/XMODEM, 0x03`.
//!
//! ```text
//! n ≤ 255:          0x02  n            payload  crc_hi crc_lo  0x03
//! 256 ≤ n ≤ 65535:  0x03  n_hi n_lo    payload  crc_hi crc_lo  0x03
//! ```
//!
//! Decoding follows the firmware's rules: a candidate frame is rejected if the start byte is
//! not 2/3, an 8-bit length is 0, a 16-bit length is below 256, the length exceeds the
//! maximum payload, the stop byte is not 3 or the CRC does not match. On any rejection exactly
//! ONE byte is dropped and the scan restarts, so a garbage byte that looks like a start byte
//! can never swallow the real frame behind it.

use crate::protocol::crc::crc16_xmodem;

/// Start byte of a frame with an 8-bit length.
pub const START_SHORT: u8 = 0x02;
/// Start byte of a frame with a 16-bit length.
pub const START_LONG: u8 = 0x03;
/// Stop byte closing every frame.
pub const STOP: u8 = 0x03;
/// The firmware's default maximum payload length, bytes.
pub const DEFAULT_MAX_PAYLOAD: usize = 512;
/// Largest payload the framing can carry at all (16-bit length).
pub const MAX_FRAME_PAYLOAD: usize = u16::MAX as usize;
/// Default bound on the bytes a [`FrameDecoder`] buffers before it drops the oldest ones.
pub const DEFAULT_BUFFER_CAPACITY: usize = 64 * 1024;

/// Why a candidate frame starting at the first byte of the buffer was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The first byte is neither 0x02 nor 0x03.
    #[error("byte 0x{0:02X} is not a frame start (0x02 or 0x03)")]
    BadStart(u8),
    /// An 8-bit length of zero.
    #[error("8-bit frame length is 0")]
    ZeroLength,
    /// A 16-bit length below 256 (the firmware would have used the short form).
    #[error("16-bit frame length {0} is below 256")]
    ShortLongLength(usize),
    /// The declared payload length exceeds the configured maximum.
    #[error("frame length {len} exceeds the maximum payload of {max} bytes")]
    TooLong {
        /// Declared payload length.
        len: usize,
        /// Configured maximum.
        max: usize,
    },
    /// The byte after the CRC is not 0x03.
    #[error("stop byte is 0x{0:02X}, expected 0x03")]
    BadStop(u8),
    /// The CRC in the frame does not match the payload.
    #[error("CRC mismatch: frame says 0x{expected:04X}, payload gives 0x{actual:04X}")]
    Crc {
        /// CRC carried by the frame.
        expected: u16,
        /// CRC computed over the payload.
        actual: u16,
    },
}

/// Outcome of [`decode_frame`] on the start of a buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decoded<'a> {
    /// A valid frame: its payload (borrowed from the buffer) and the whole frame length.
    Frame {
        /// The payload, `payload[0]` is the command id.
        payload: &'a [u8],
        /// Bytes of the buffer the frame occupies (header + payload + CRC + stop).
        consumed: usize,
    },
    /// The buffer is empty or a valid prefix of a frame: feed more bytes.
    Incomplete,
    /// The first byte cannot start a valid frame: drop ONE byte and try again.
    Rejected(FrameError),
}

impl<'a> Decoded<'a> {
    /// Bytes to drop from the buffer: the frame length, 1 on a rejection, 0 when incomplete.
    pub fn consumed(&self) -> usize {
        match self {
            Decoded::Frame { consumed, .. } => *consumed,
            Decoded::Incomplete => 0,
            Decoded::Rejected(_) => 1,
        }
    }

    /// The payload if a frame was decoded.
    pub fn payload(&self) -> Option<&'a [u8]> {
        match self {
            Decoded::Frame { payload, .. } => Some(payload),
            _ => None,
        }
    }
}

/// One-shot decode of the frame at the start of `buf`, with the default 512-byte maximum.
pub fn decode_frame(buf: &[u8]) -> Decoded<'_> {
    decode_frame_with_max(buf, DEFAULT_MAX_PAYLOAD)
}

/// One-shot decode of the frame at the start of `buf` with a maximum payload length
/// (capped at 65535, the most the framing can express).
pub fn decode_frame_with_max(buf: &[u8], max_payload: usize) -> Decoded<'_> {
    let max = max_payload.min(MAX_FRAME_PAYLOAD);
    let (header, len) = match buf.first() {
        None => return Decoded::Incomplete,
        Some(&START_SHORT) => match buf.get(1) {
            None => return Decoded::Incomplete,
            Some(0) => return Decoded::Rejected(FrameError::ZeroLength),
            Some(&n) => (2usize, usize::from(n)),
        },
        Some(&START_LONG) => match (buf.get(1), buf.get(2)) {
            (Some(&hi), Some(&lo)) => {
                let n = usize::from(u16::from_be_bytes([hi, lo]));
                if n < 256 {
                    return Decoded::Rejected(FrameError::ShortLongLength(n));
                }
                (3usize, n)
            }
            _ => return Decoded::Incomplete,
        },
        Some(&b) => return Decoded::Rejected(FrameError::BadStart(b)),
    };
    if len > max {
        return Decoded::Rejected(FrameError::TooLong { len, max });
    }
    let total = header + len + 3;
    let Some(frame) = buf.get(..total) else {
        return Decoded::Incomplete;
    };
    let (Some(payload), Some(&[crc_hi, crc_lo, stop])) =
        (frame.get(header..header + len), frame.get(header + len..))
    else {
        // Unreachable given the length check above, but never panic.
        return Decoded::Incomplete;
    };
    if stop != STOP {
        return Decoded::Rejected(FrameError::BadStop(stop));
    }
    let expected = u16::from_be_bytes([crc_hi, crc_lo]);
    let actual = crc16_xmodem(payload);
    if expected != actual {
        return Decoded::Rejected(FrameError::Crc { expected, actual });
    }
    Decoded::Frame {
        payload,
        consumed: total,
    }
}

/// Appends a whole frame carrying `payload` to `out`.
///
/// Payloads up to 255 bytes use the short form, longer ones the 16-bit form. A payload
/// longer than 65535 bytes cannot be framed: it is truncated to 65535 bytes (no encoder in
/// this crate produces one).
pub fn encode_frame(payload: &[u8], out: &mut Vec<u8>) {
    let payload = payload.get(..MAX_FRAME_PAYLOAD).unwrap_or(payload);
    out.reserve(payload.len() + 6);
    if payload.len() <= 255 {
        out.push(START_SHORT);
        out.push(payload.len() as u8);
    } else {
        out.push(START_LONG);
        out.extend_from_slice(&(payload.len() as u16).to_be_bytes());
    }
    out.extend_from_slice(payload);
    out.extend_from_slice(&crc16_xmodem(payload).to_be_bytes());
    out.push(STOP);
}

/// Appends a frame to `out` whose payload is written in place by `write` (no temporary
/// buffer). `write` must only append to the vector it is given.
pub(crate) fn encode_frame_with(out: &mut Vec<u8>, write: impl FnOnce(&mut Vec<u8>)) {
    let start = out.len();
    out.push(START_SHORT);
    out.push(0);
    write(out);
    let mut len = out.len().saturating_sub(start + 2);
    if len > MAX_FRAME_PAYLOAD {
        out.truncate(start + 2 + MAX_FRAME_PAYLOAD);
        len = MAX_FRAME_PAYLOAD;
    }
    let payload_start = if len <= 255 {
        if let Some(b) = out.get_mut(start + 1) {
            *b = len as u8;
        }
        start + 2
    } else {
        let [hi, lo] = (len as u16).to_be_bytes();
        if let Some(b) = out.get_mut(start) {
            *b = START_LONG;
        }
        if let Some(b) = out.get_mut(start + 1) {
            *b = hi;
        }
        out.insert(start + 2, lo);
        start + 3
    };
    let crc = crc16_xmodem(out.get(payload_start..).unwrap_or(&[]));
    out.extend_from_slice(&crc.to_be_bytes());
    out.push(STOP);
}

/// Streaming frame decoder: push received bytes, pull validated payloads.
///
/// Sans-IO: it never reads a port itself. Rejected candidate frames cost one byte each
/// (counted in [`FrameDecoder::rejected_bytes`]). The buffer is bounded: if more than
/// `capacity` bytes are pending (the caller pushes without draining), the oldest are dropped
/// and counted in [`FrameDecoder::overflowed_bytes`]. Drain with [`FrameDecoder::next_frame`]
/// or [`FrameDecoder::next_payload`] after every push.
#[derive(Debug, Clone)]
pub struct FrameDecoder {
    buf: Vec<u8>,
    rpos: usize,
    max_payload: usize,
    capacity: usize,
    rejected: u64,
    overflowed: u64,
    frames: u64,
    last_error: Option<FrameError>,
}

impl Default for FrameDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameDecoder {
    /// A decoder with the firmware's default 512-byte maximum payload.
    pub fn new() -> Self {
        Self::with_max_payload(DEFAULT_MAX_PAYLOAD)
    }

    /// A decoder accepting payloads up to `max_payload` bytes (at most 65535).
    pub fn with_max_payload(max_payload: usize) -> Self {
        let max_payload = max_payload.min(MAX_FRAME_PAYLOAD);
        Self {
            buf: Vec::new(),
            rpos: 0,
            max_payload,
            // Always room for at least two whole frames.
            capacity: DEFAULT_BUFFER_CAPACITY.max(2 * (max_payload + 6)),
            rejected: 0,
            overflowed: 0,
            frames: 0,
            last_error: None,
        }
    }

    /// Sets the bound on pending bytes (raised to two maximum-size frames if smaller).
    pub fn with_capacity(mut self, capacity: usize) -> Self {
        self.capacity = capacity.max(2 * (self.max_payload + 6));
        self
    }

    /// The configured maximum payload length.
    pub fn max_payload(&self) -> usize {
        self.max_payload
    }

    /// Appends received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        if self.rpos > 0 {
            self.buf.drain(..self.rpos);
            self.rpos = 0;
        }
        // Keep only the newest `capacity` bytes in total.
        let bytes = if bytes.len() > self.capacity {
            let skip = bytes.len() - self.capacity;
            self.overflowed += (skip + self.buf.len()) as u64;
            self.buf.clear();
            bytes.get(skip..).unwrap_or(&[])
        } else {
            bytes
        };
        let excess = (self.buf.len() + bytes.len()).saturating_sub(self.capacity);
        if excess > 0 {
            self.buf.drain(..excess.min(self.buf.len()));
            self.overflowed += excess as u64;
        }
        self.buf.extend_from_slice(bytes);
    }

    /// The next valid frame's payload, borrowed from the internal buffer (valid until the
    /// next call on the decoder). `None` means more bytes are needed.
    pub fn next_frame(&mut self) -> Option<&[u8]> {
        loop {
            let pending = self.buf.get(self.rpos..)?;
            match decode_frame_with_max(pending, self.max_payload) {
                Decoded::Frame { payload, consumed } => {
                    let start = self.rpos + (consumed - payload.len() - 3);
                    let end = start + payload.len();
                    self.rpos += consumed;
                    self.frames += 1;
                    return self.buf.get(start..end);
                }
                Decoded::Incomplete => return None,
                Decoded::Rejected(e) => {
                    self.rpos += 1;
                    self.rejected += 1;
                    self.last_error = Some(e);
                }
            }
        }
    }

    /// The next valid frame's payload as an owned vector.
    pub fn next_payload(&mut self) -> Option<Vec<u8>> {
        self.next_frame().map(<[u8]>::to_vec)
    }

    /// Bytes dropped one at a time because no valid frame started there (garbage, corrupted
    /// frames, noise).
    pub fn rejected_bytes(&self) -> u64 {
        self.rejected
    }

    /// Bytes dropped because the caller pushed more than the buffer bound without draining.
    pub fn overflowed_bytes(&self) -> u64 {
        self.overflowed
    }

    /// Valid frames returned so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The most recent rejection reason, for diagnostics.
    pub fn last_error(&self) -> Option<FrameError> {
        self.last_error
    }

    /// Bytes received but not yet consumed (a partial frame or undecided garbage).
    pub fn pending(&self) -> usize {
        self.buf.len().saturating_sub(self.rpos)
    }

    /// Forgets all pending bytes (e.g. after reopening the port); counters are kept.
    pub fn clear(&mut self) {
        self.buf.clear();
        self.rpos = 0;
    }
}

impl Iterator for FrameDecoder {
    type Item = Vec<u8>;

    fn next(&mut self) -> Option<Vec<u8>> {
        self.next_payload()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_frame_round_trips() {
        let mut out = Vec::new();
        encode_frame(&[4], &mut out);
        assert_eq!(out, [0x02, 0x01, 0x04, 0x40, 0x84, 0x03]);
        assert_eq!(
            decode_frame(&out),
            Decoded::Frame {
                payload: &[4],
                consumed: 6
            }
        );
    }

    #[test]
    fn long_frame_uses_16_bit_length() {
        let payload: Vec<u8> = (0..300u32).map(|i| i as u8).collect();
        let mut out = Vec::new();
        encode_frame(&payload, &mut out);
        assert_eq!(&out[..3], &[0x03, 0x01, 0x2C]);
        assert_eq!(out.len(), 300 + 6);
        assert_eq!(decode_frame(&out).payload(), Some(&payload[..]));
        let mut inplace = Vec::new();
        encode_frame_with(&mut inplace, |o| o.extend_from_slice(&payload));
        assert_eq!(inplace, out);
    }

    #[test]
    fn rejections_follow_the_firmware_rules() {
        assert_eq!(
            decode_frame(&[0x05]),
            Decoded::Rejected(FrameError::BadStart(5))
        );
        assert_eq!(
            decode_frame(&[0x02, 0x00]),
            Decoded::Rejected(FrameError::ZeroLength)
        );
        assert_eq!(
            decode_frame(&[0x03, 0x00, 0xFF]),
            Decoded::Rejected(FrameError::ShortLongLength(255))
        );
        assert_eq!(
            decode_frame(&[0x03, 0x02, 0x01]),
            Decoded::Rejected(FrameError::TooLong { len: 513, max: 512 })
        );
        assert_eq!(
            decode_frame(&[0x02, 0x01, 0x04, 0x40, 0x84, 0x04]),
            Decoded::Rejected(FrameError::BadStop(4))
        );
        assert_eq!(
            decode_frame(&[0x02, 0x01, 0x04, 0x40, 0x85, 0x03]),
            Decoded::Rejected(FrameError::Crc {
                expected: 0x4085,
                actual: 0x4084
            })
        );
        assert_eq!(decode_frame(&[0x02, 0x01, 0x04, 0x40]), Decoded::Incomplete);
        assert_eq!(decode_frame(&[]), Decoded::Incomplete);
    }

    #[test]
    fn configured_maximum_is_enforced() {
        let mut out = Vec::new();
        encode_frame(&[7; 100], &mut out);
        assert!(matches!(
            decode_frame_with_max(&out, 99),
            Decoded::Rejected(FrameError::TooLong { len: 100, max: 99 })
        ));
        assert!(decode_frame_with_max(&out, 100).payload().is_some());
    }

    #[test]
    fn decoder_buffer_is_bounded() {
        let mut dec = FrameDecoder::new().with_capacity(0);
        let cap = 2 * (DEFAULT_MAX_PAYLOAD + 6);
        dec.push(&vec![0x02; cap + 10]);
        assert_eq!(dec.pending(), cap);
        assert_eq!(dec.overflowed_bytes(), 10);
        dec.push(&[0x02; 5]);
        assert_eq!(dec.pending(), cap);
        assert_eq!(dec.overflowed_bytes(), 15);
        // A good frame pushed after the junk still comes out.
        let mut frame = Vec::new();
        encode_frame(&[30], &mut frame);
        dec.push(&frame);
        let mut got = None;
        while let Some(p) = dec.next_payload() {
            got = Some(p);
        }
        assert_eq!(got, Some(vec![30]));
    }
}
