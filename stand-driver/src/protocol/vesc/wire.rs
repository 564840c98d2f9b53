//! Big-endian, bounds-checked readers and writers for VESC payloads.
//!
//! Scaled values follow the firmware: encoding multiplies by the scale and truncates toward
//! zero like a C cast (Rust's `as` additionally saturates out-of-range values and maps NaN
//! to 0 instead of being undefined); decoding divides by the scale.

use super::DecodeError;

/// A cursor over a payload that never reads past its end.
pub(crate) struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    pub(crate) fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    pub(crate) fn remaining(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }

    pub(crate) fn array<const N: usize>(
        &mut self,
        field: &'static str,
    ) -> Result<[u8; N], DecodeError> {
        let bytes = self
            .buf
            .get(self.pos..)
            .and_then(|rest| rest.get(..N))
            .and_then(|s| <[u8; N]>::try_from(s).ok())
            .ok_or(DecodeError::Truncated {
                field,
                offset: self.pos,
                len: self.buf.len(),
            })?;
        self.pos += N;
        Ok(bytes)
    }

    pub(crate) fn u8(&mut self, field: &'static str) -> Result<u8, DecodeError> {
        self.array::<1>(field).map(|[b]| b)
    }

    pub(crate) fn u16(&mut self, field: &'static str) -> Result<u16, DecodeError> {
        self.array(field).map(u16::from_be_bytes)
    }

    pub(crate) fn u32(&mut self, field: &'static str) -> Result<u32, DecodeError> {
        self.array(field).map(u32::from_be_bytes)
    }

    pub(crate) fn i32(&mut self, field: &'static str) -> Result<i32, DecodeError> {
        self.array(field).map(i32::from_be_bytes)
    }

    /// An i16 divided by `scale`.
    pub(crate) fn f16(&mut self, field: &'static str, scale: f64) -> Result<f64, DecodeError> {
        self.array(field)
            .map(|b| f64::from(i16::from_be_bytes(b)) / scale)
    }

    /// An i32 divided by `scale`.
    pub(crate) fn f32(&mut self, field: &'static str, scale: f64) -> Result<f64, DecodeError> {
        self.i32(field).map(|v| f64::from(v) / scale)
    }

    /// A NUL-terminated string (decoded lossily as UTF-8); the NUL is consumed.
    pub(crate) fn c_string(&mut self, field: &'static str) -> Result<String, DecodeError> {
        let rest = self.buf.get(self.pos..).unwrap_or(&[]);
        let Some(nul) = rest.iter().position(|&b| b == 0) else {
            return Err(DecodeError::UnterminatedString {
                field,
                offset: self.pos,
            });
        };
        let s = String::from_utf8_lossy(rest.get(..nul).unwrap_or(&[])).into_owned();
        self.pos += nul + 1;
        Ok(s)
    }
}

/// Appends `v × scale` truncated to an i16.
pub(crate) fn put_f16(out: &mut Vec<u8>, v: f64, scale: f64) {
    out.extend_from_slice(&((v * scale) as i16).to_be_bytes());
}

/// Appends `v × scale` truncated to an i32.
pub(crate) fn put_f32(out: &mut Vec<u8>, v: f64, scale: f64) {
    out.extend_from_slice(&((v * scale) as i32).to_be_bytes());
}

/// Appends a string (interior NULs removed, at most `max` bytes) and its NUL terminator.
pub(crate) fn put_c_string(out: &mut Vec<u8>, s: &str, max: usize) {
    out.extend(s.bytes().filter(|&b| b != 0).take(max));
    out.push(0);
}
