//! Reading the bit fields of an RTCM 3 message (RTCM 10403.3 §3.3: fields are packed
//! most significant bit first with no padding; `uint`/`bit(n)` unsigned, `int(n)` two's
//! complement). Every read is bounds-checked: a field past the end of the payload is
//! [`RtcmError::Truncated`], never a panic.

use super::RtcmError;

/// A cursor over the bits of one message payload.
pub(crate) struct Bits<'a> {
    data: &'a [u8],
    pos: usize,
    message_type: u16,
}

impl<'a> Bits<'a> {
    /// A reader at bit 0 of `data`; `message_type` names the message in errors.
    pub(crate) fn new(data: &'a [u8], message_type: u16) -> Self {
        Self { data, pos: 0, message_type }
    }

    /// Bits read so far.
    #[cfg(test)]
    pub(crate) fn position(&self) -> usize {
        self.pos
    }

    /// Bits of the payload left.
    pub(crate) fn remaining(&self) -> usize {
        self.data.len() * 8 - self.pos
    }

    /// Fail unless `bits` more bits are there (to check a whole block before reading it).
    pub(crate) fn require(&self, bits: usize) -> Result<(), RtcmError> {
        if bits > self.remaining() {
            return Err(RtcmError::Truncated {
                message_type: self.message_type,
                bits_needed: self.pos + bits,
                bits_available: self.data.len() * 8,
            });
        }
        Ok(())
    }

    /// An unsigned field of `n` ≤ 64 bits (`uint`, `bit(n)`).
    pub(crate) fn u(&mut self, n: usize) -> Result<u64, RtcmError> {
        debug_assert!(n <= 64);
        self.require(n)?;
        let mut value: u64 = 0;
        let mut left = n;
        while left > 0 {
            let byte = self.data[self.pos / 8];
            let available = 8 - self.pos % 8;
            let take = available.min(left);
            let bits = (u32::from(byte) >> (available - take)) & ((1u32 << take) - 1);
            value = (value << take) | u64::from(bits);
            left -= take;
            self.pos += take;
        }
        Ok(value)
    }

    /// A two's-complement signed field of `n` ≤ 64 bits (`int(n)`).
    pub(crate) fn s(&mut self, n: usize) -> Result<i64, RtcmError> {
        let raw = self.u(n)?;
        if n == 0 || n == 64 {
            return Ok(raw as i64);
        }
        let sign = 1u64 << (n - 1);
        Ok(if raw & sign != 0 { (raw as i64) - (1i64 << n) } else { raw as i64 })
    }

    /// An unsigned field that fits 8 bits.
    pub(crate) fn u8(&mut self, n: usize) -> Result<u8, RtcmError> {
        Ok(self.u(n.min(8))? as u8)
    }

    /// An unsigned field that fits 16 bits.
    pub(crate) fn u16(&mut self, n: usize) -> Result<u16, RtcmError> {
        Ok(self.u(n.min(16))? as u16)
    }

    /// A one-bit flag.
    pub(crate) fn flag(&mut self) -> Result<bool, RtcmError> {
        Ok(self.u(1)? == 1)
    }

    /// Skip `n` bits (reserved fields).
    pub(crate) fn skip(&mut self, n: usize) -> Result<(), RtcmError> {
        self.require(n)?;
        self.pos += n;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_across_byte_boundaries_and_signs() {
        let data = [0b1010_1100, 0b0101_0011, 0xFF, 0x00, 0x80];
        let mut b = Bits::new(&data, 0);
        assert_eq!(b.u(3).unwrap(), 0b101);
        assert_eq!(b.u(7).unwrap(), 0b011_0001);
        assert_eq!(b.s(6).unwrap(), 0b01_0011);
        assert_eq!(b.s(4).unwrap(), -1);
        assert_eq!(b.u(4).unwrap(), 0xF);
        assert_eq!(b.position(), 24);
        assert_eq!(b.s(9).unwrap(), 1); // 0000 0000 1
        assert_eq!(b.remaining(), 7);
        assert!(matches!(b.u(8), Err(RtcmError::Truncated { bits_needed: 41, bits_available: 40, .. })));
        let full = [0xFFu8; 8];
        assert_eq!(Bits::new(&full, 0).u(64).unwrap(), u64::MAX);
        assert_eq!(Bits::new(&full, 0).s(64).unwrap(), -1);
        assert_eq!(Bits::new(&[0x80, 0, 0, 0], 0).s(30).unwrap(), -(1 << 29));
    }
}
