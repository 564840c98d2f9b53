//! Table-driven CRCs used by the wire protocols.
//!
//! - CRC-16/XMODEM (poly 0x1021, init 0, no reflection, no xor-out) for VESC frames.
//! - CRC-8 (poly 0x07, init 0, MSB first, no xor-out; a.k.a. CRC-8/SMBUS) for KISS
//!   telemetry and the rig board's line checksum.
//!
//! Tables are built at compile time so decoding stays a single lookup per byte.

const fn crc16_table(poly: u16) -> [u16; 256] {
    let mut table = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u16) << 8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ poly
            } else {
                crc << 1
            };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
}

/// A CRC-8 register is the top byte of a CRC-16 register that runs the polynomial shifted
/// up by 8 (its low byte stays zero), so the CRC-8 table is the CRC-16 loop's top bytes.
const fn crc8_table(poly: u8) -> [u8; 256] {
    let wide = crc16_table((poly as u16) << 8);
    let mut table = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        table[i] = (wide[i] >> 8) as u8;
        i += 1;
    }
    table
}

/// `SLICED[k][x]`: the CRC-8 register after byte `x` followed by `k` zero bytes, so eight
/// input bytes combine with independent lookups instead of a chain of eight dependent ones.
const fn crc8_sliced(poly: u8) -> [[u8; 256]; 8] {
    let base = crc8_table(poly);
    let mut sliced = [[0u8; 256]; 8];
    sliced[0] = base;
    let mut k = 1;
    while k < 8 {
        let mut i = 0;
        while i < 256 {
            sliced[k][i] = base[sliced[k - 1][i] as usize];
            i += 1;
        }
        k += 1;
    }
    sliced
}

static CRC16_XMODEM: [u16; 256] = crc16_table(0x1021);
static CRC8_07: [[u8; 256]; 8] = crc8_sliced(0x07);

/// CRC-16/XMODEM of `data` (the VESC frame checksum).
pub fn crc16_xmodem(data: &[u8]) -> u16 {
    data.iter().fold(0u16, |crc, &b| {
        (crc << 8) ^ CRC16_XMODEM[usize::from((crc >> 8) as u8 ^ b)]
    })
}

/// CRC-8 with polynomial 0x07, init 0, MSB first (the KISS/BLHeli_32 telemetry checksum).
pub fn crc8(data: &[u8]) -> u8 {
    let [t0, t1, t2, t3, t4, t5, t6, t7] = &CRC8_07;
    let mut chunks = data.chunks_exact(8);
    let mut crc = 0u8;
    for c in &mut chunks {
        let &[b0, b1, b2, b3, b4, b5, b6, b7] = c else {
            continue;
        };
        crc = t7[usize::from(crc ^ b0)]
            ^ t6[usize::from(b1)]
            ^ t5[usize::from(b2)]
            ^ t4[usize::from(b3)]
            ^ t3[usize::from(b4)]
            ^ t2[usize::from(b5)]
            ^ t1[usize::from(b6)]
            ^ t0[usize::from(b7)];
    }
    chunks
        .remainder()
        .iter()
        .fold(crc, |crc, &b| t0[usize::from(crc ^ b)])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc16_xmodem_check_value() {
        assert_eq!(crc16_xmodem(b"123456789"), 0x31C3);
        assert_eq!(crc16_xmodem(&[]), 0);
    }

    #[test]
    fn crc8_check_value() {
        assert_eq!(crc8(b"123456789"), 0xF4);
    }

    /// The tables agree with the bitwise definition on every single byte and on a mixed run.
    #[test]
    fn tables_match_bitwise_definition() {
        fn bitwise16(data: &[u8]) -> u16 {
            let mut crc = 0u16;
            for &b in data {
                crc ^= u16::from(b) << 8;
                for _ in 0..8 {
                    crc = if crc & 0x8000 != 0 {
                        (crc << 1) ^ 0x1021
                    } else {
                        crc << 1
                    };
                }
            }
            crc
        }
        fn bitwise8(data: &[u8]) -> u8 {
            let mut crc = 0u8;
            for &b in data {
                crc ^= b;
                for _ in 0..8 {
                    crc = if crc & 0x80 != 0 {
                        (crc << 1) ^ 0x07
                    } else {
                        crc << 1
                    };
                }
            }
            crc
        }
        let run: Vec<u8> = (0..=255u8).rev().chain(0..=255).collect();
        assert_eq!(crc16_xmodem(&run), bitwise16(&run));
        for len in 0..run.len() {
            assert_eq!(crc8(&run[..len]), bitwise8(&run[..len]), "length {len}");
        }
        for b in 0..=255u8 {
            assert_eq!(crc16_xmodem(&[b]), bitwise16(&[b]));
            assert_eq!(crc8(&[b]), bitwise8(&[b]));
        }
    }
}
