//! CRC-24Q, the parity of every RTCM 3 frame (RTCM 10403.3 §4, "Transport layer": 24 bits
//! of "QualComm" CRC over the preamble, reserved bits, length and message; generator
//! polynomial `x²⁴ + x²³ + x¹⁸ + x¹⁷ + x¹⁴ + x¹¹ + x¹⁰ + x⁷ + x⁶ + x⁵ + x⁴ + x³ + x + 1`,
//! i.e. 0x1864CFB; initial value 0, no reflection, no final XOR).

/// The generator polynomial without its x²⁴ term (RTCM 10403.3 §4).
pub const CRC24Q_POLYNOMIAL: u32 = 0x86_4CFB;

/// The byte-at-a-time table of the CRC-24Q polynomial.
const TABLE: [u32; 256] = {
    let mut table = [0u32; 256];
    let mut byte = 0;
    while byte < 256 {
        let mut crc = (byte as u32) << 16;
        let mut bit = 0;
        while bit < 8 {
            crc <<= 1;
            if crc & 0x100_0000 != 0 {
                crc ^= 0x100_0000 | CRC24Q_POLYNOMIAL;
            }
            bit += 1;
        }
        table[byte] = crc & 0xFF_FFFF;
        byte += 1;
    }
    table
};

/// The CRC-24Q of `data` (RTCM 10403.3 §4): a frame is intact when the CRC of its first
/// `length + 3` bytes equals its last three bytes, big-endian.
pub fn crc24q(data: &[u8]) -> u32 {
    data.iter().fold(0u32, |crc, &b| ((crc << 8) & 0xFF_FFFF) ^ TABLE[(((crc >> 16) as u8) ^ b) as usize])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bit-at-a-time CRC straight from the polynomial, to check the table.
    fn slow(data: &[u8]) -> u32 {
        let mut crc: u32 = 0;
        for &b in data {
            crc ^= u32::from(b) << 16;
            for _ in 0..8 {
                crc <<= 1;
                if crc & 0x100_0000 != 0 {
                    crc ^= 0x186_4CFB;
                }
            }
        }
        crc & 0xFF_FFFF
    }

    #[test]
    fn published_check_values() {
        // The CRC catalogue's check value of CRC-24/LTE-A (= CRC-24Q): "123456789" → 0xCDE703.
        assert_eq!(crc24q(b"123456789"), 0xCD_E703);
        assert_eq!(crc24q(b""), 0);
        // The message 1005 example frame of RTCM 10403.3 §4 (station 2003): its last three
        // bytes are the CRC of the rest.
        let frame = [
            0xD3, 0x00, 0x13, 0x3E, 0xD7, 0xD3, 0x02, 0x02, 0x98, 0x0E, 0xDE, 0xEF, 0x34, 0xB4, 0xBD, 0x62, 0xAC, 0x09,
            0x41, 0x98, 0x6F, 0x33, 0x36, 0x0B, 0x98,
        ];
        assert_eq!(crc24q(&frame[..22]), 0x36_0B98);
        // A frame followed by its own CRC has remainder zero.
        assert_eq!(crc24q(&frame), 0);
    }

    #[test]
    fn table_matches_the_polynomial() {
        let data: Vec<u8> = (0..=255u8).chain((0..=255u8).rev()).collect();
        for end in [0, 1, 2, 3, 17, 256, 512] {
            assert_eq!(crc24q(&data[..end]), slow(&data[..end]));
        }
    }
}
