//! Test-only RTCM 3 encoder, written from the RTCM 10403.3 tables and independent of the
//! decoder's code: a bit writer and, per message, the list of (width, raw integer) in the
//! order the standard's tables give. The tests encode raw integers with it, decode them with
//! the decoder, and compare each decoded value with the raw integer times its scale factor.

use super::crc::crc24q;

/// MSB-first bit packing (RTCM 10403.3 §3.3).
#[derive(Default)]
pub(super) struct BitWriter {
    bytes: Vec<u8>,
    bits: usize,
}

impl BitWriter {
    /// Append the low `n` bits of `value` (two's complement for negative values).
    pub(super) fn put(&mut self, n: usize, value: i64) -> &mut Self {
        for k in (0..n).rev() {
            if self.bits.is_multiple_of(8) {
                self.bytes.push(0);
            }
            let bit = ((value as u64) >> k) & 1;
            let last = self.bytes.len() - 1;
            self.bytes[last] |= (bit as u8) << (7 - self.bits % 8);
            self.bits += 1;
        }
        self
    }

    /// The message, zero-padded to whole bytes.
    pub(super) fn finish(&self) -> Vec<u8> {
        self.bytes.clone()
    }
}

/// A transport frame around a message (RTCM 10403.3 Table 4-1).
pub(super) fn frame(payload: &[u8]) -> Vec<u8> {
    let mut f = vec![0xD3, ((payload.len() >> 8) & 0x3) as u8, payload.len() as u8];
    f.extend_from_slice(payload);
    let crc = crc24q(&f);
    f.extend_from_slice(&[(crc >> 16) as u8, (crc >> 8) as u8, crc as u8]);
    f
}

/// Raw satellite data of an MSM (DF397, extended info, DF398, DF399).
#[derive(Clone, Copy, Debug)]
pub(super) struct RawSat {
    pub id: u8,
    pub rough_ms: i64,
    pub ext: i64,
    pub rough_mod: i64,
    pub rate: i64,
}

/// Raw signal data of an MSM cell (DF400/405, DF401/406, DF402/407, DF420, DF403/408, DF404).
#[derive(Clone, Copy, Debug)]
pub(super) struct RawCell {
    pub sat: u8,
    pub sig: u8,
    pub fine_pr: i64,
    pub fine_cp: i64,
    pub lock: i64,
    pub half: i64,
    pub cnr: i64,
    pub fine_rate: i64,
}

/// A raw MSM: header fields of Table 3.5-78 and the data blocks.
#[derive(Clone, Debug)]
pub(super) struct RawMsm {
    pub message_type: u16,
    pub station: i64,
    /// 30-bit epoch time (for GLONASS: 3-bit day of week << 27 | 27-bit time of day).
    pub epoch: i64,
    pub multiple: bool,
    pub iods: i64,
    pub clock_steering: i64,
    pub external_clock: i64,
    pub smoothing: i64,
    pub interval: i64,
    pub sats: Vec<RawSat>,
    pub sigs: Vec<u8>,
    pub cells: Vec<RawCell>,
}

/// Encode an MSM1–7 (MSM4–7 data blocks; MSM1–3 with the header only).
pub(super) fn msm(raw: &RawMsm) -> Vec<u8> {
    let kind = raw.message_type % 10;
    let mut w = BitWriter::default();
    w.put(12, i64::from(raw.message_type)).put(12, raw.station).put(30, raw.epoch).put(1, i64::from(raw.multiple));
    w.put(3, raw.iods).put(7, 0).put(2, raw.clock_steering).put(2, raw.external_clock);
    w.put(1, raw.smoothing).put(3, raw.interval);
    let mut sat_ids: Vec<u8> = raw.sats.iter().map(|s| s.id).collect();
    sat_ids.sort_unstable();
    let mut sig_ids = raw.sigs.clone();
    sig_ids.sort_unstable();
    for id in 1..=64u8 {
        w.put(1, i64::from(sat_ids.contains(&id)));
    }
    for id in 1..=32u8 {
        w.put(1, i64::from(sig_ids.contains(&id)));
    }
    for sat in &sat_ids {
        for sig in &sig_ids {
            w.put(1, i64::from(raw.cells.iter().any(|c| c.sat == *sat && c.sig == *sig)));
        }
    }
    if kind < 4 {
        return w.finish();
    }
    let rates = kind == 5 || kind == 7;
    let extended = kind >= 6;
    let mut sats: Vec<RawSat> = raw.sats.clone();
    sats.sort_by_key(|s| s.id);
    for s in &sats {
        w.put(8, s.rough_ms);
    }
    if rates {
        for s in &sats {
            w.put(4, s.ext);
        }
    }
    for s in &sats {
        w.put(10, s.rough_mod);
    }
    if rates {
        for s in &sats {
            w.put(14, s.rate);
        }
    }
    let mut cells = raw.cells.clone();
    cells.sort_by_key(|c| (c.sat, c.sig));
    let (pr, cp, lock, cnr) = if extended { (20, 24, 10, 10) } else { (15, 22, 4, 6) };
    for c in &cells {
        w.put(pr, c.fine_pr);
    }
    for c in &cells {
        w.put(cp, c.fine_cp);
    }
    for c in &cells {
        w.put(lock, c.lock);
    }
    for c in &cells {
        w.put(1, c.half);
    }
    for c in &cells {
        w.put(cnr, c.cnr);
    }
    if rates {
        for c in &cells {
            w.put(15, c.fine_rate);
        }
    }
    w.finish()
}

/// A message from a list of (width, raw value) after DF002.
pub(super) fn fields(message_type: u16, fields: &[(usize, i64)]) -> Vec<u8> {
    let mut w = BitWriter::default();
    w.put(12, i64::from(message_type));
    for &(n, v) in fields {
        w.put(n, v);
    }
    w.finish()
}

/// The widths of 1019 after DF002 (Table 3.5-21): DF009 … DF137.
pub(super) const MSG1019: [(&str, usize); 30] = [
    ("DF009 sat", 6),
    ("DF076 week", 10),
    ("DF077 URA", 4),
    ("DF078 code on L2", 2),
    ("DF079 IDOT", 14),
    ("DF071 IODE", 8),
    ("DF081 toc", 16),
    ("DF082 af2", 8),
    ("DF083 af1", 16),
    ("DF084 af0", 22),
    ("DF085 IODC", 10),
    ("DF086 Crs", 16),
    ("DF087 delta n", 16),
    ("DF088 M0", 32),
    ("DF089 Cuc", 16),
    ("DF090 e", 32),
    ("DF091 Cus", 16),
    ("DF092 sqrt A", 32),
    ("DF093 toe", 16),
    ("DF094 Cic", 16),
    ("DF095 Omega0", 32),
    ("DF096 Cis", 16),
    ("DF097 i0", 32),
    ("DF098 Crc", 16),
    ("DF099 omega", 32),
    ("DF100 Omega dot", 24),
    ("DF101 tGD", 8),
    ("DF102 health", 6),
    ("DF103 L2 P flag", 1),
    ("DF137 fit interval", 1),
];

/// 1044 (QZSS) after DF002: DF429 … DF457.
pub(super) const MSG1044: [(&str, usize); 29] = [
    ("DF429 sat", 4),
    ("DF430 toc", 16),
    ("DF431 af2", 8),
    ("DF432 af1", 16),
    ("DF433 af0", 22),
    ("DF434 IODE", 8),
    ("DF435 Crs", 16),
    ("DF436 delta n", 16),
    ("DF437 M0", 32),
    ("DF438 Cuc", 16),
    ("DF439 e", 32),
    ("DF440 Cus", 16),
    ("DF441 sqrt A", 32),
    ("DF442 toe", 16),
    ("DF443 Cic", 16),
    ("DF444 Omega0", 32),
    ("DF445 Cis", 16),
    ("DF446 i0", 32),
    ("DF447 Crc", 16),
    ("DF448 omega", 32),
    ("DF449 Omega dot", 24),
    ("DF450 IDOT", 14),
    ("DF451 code on L2", 2),
    ("DF452 week", 10),
    ("DF453 URA", 4),
    ("DF454 health", 6),
    ("DF455 TGD", 8),
    ("DF456 IODC", 10),
    ("DF457 fit interval", 1),
];

/// 1042 (BeiDou) after DF002: DF488 … DF515.
pub(super) const MSG1042: [(&str, usize); 28] = [
    ("DF488 sat", 6),
    ("DF489 week", 13),
    ("DF490 URAI", 4),
    ("DF491 IDOT", 14),
    ("DF492 AODE", 5),
    ("DF493 toc", 17),
    ("DF494 a2", 11),
    ("DF495 a1", 22),
    ("DF496 a0", 24),
    ("DF497 AODC", 5),
    ("DF498 Crs", 18),
    ("DF499 delta n", 16),
    ("DF500 M0", 32),
    ("DF501 Cuc", 18),
    ("DF502 e", 32),
    ("DF503 Cus", 18),
    ("DF504 sqrt A", 32),
    ("DF505 toe", 17),
    ("DF506 Cic", 18),
    ("DF507 Omega0", 32),
    ("DF508 Cis", 18),
    ("DF509 i0", 32),
    ("DF510 Crc", 18),
    ("DF511 omega", 32),
    ("DF512 Omega dot", 24),
    ("DF513 TGD1", 10),
    ("DF514 TGD2", 10),
    ("DF515 SatH1", 1),
];

/// 1045 (Galileo F/NAV) after DF002: DF252 … reserved.
pub(super) const MSG1045: [(&str, usize); 28] = [
    ("DF252 sat", 6),
    ("DF289 week", 12),
    ("DF290 IODnav", 10),
    ("DF291 SISA", 8),
    ("DF292 IDOT", 14),
    ("DF293 toc", 14),
    ("DF294 af2", 6),
    ("DF295 af1", 21),
    ("DF296 af0", 31),
    ("DF297 Crs", 16),
    ("DF298 delta n", 16),
    ("DF299 M0", 32),
    ("DF300 Cuc", 16),
    ("DF301 e", 32),
    ("DF302 Cus", 16),
    ("DF303 sqrt A", 32),
    ("DF304 toe", 14),
    ("DF305 Cic", 16),
    ("DF306 Omega0", 32),
    ("DF307 Cis", 16),
    ("DF308 i0", 32),
    ("DF309 Crc", 16),
    ("DF310 omega", 32),
    ("DF311 Omega dot", 24),
    ("DF312 BGD E5a/E1", 10),
    ("DF314 E5a SHS", 2),
    ("DF315 E5a DVS", 1),
    ("DF001 reserved", 7),
];

/// 1046 (Galileo I/NAV) after DF002: DF252 … reserved.
pub(super) const MSG1046: [(&str, usize); 31] = [
    ("DF252 sat", 6),
    ("DF289 week", 12),
    ("DF290 IODnav", 10),
    ("DF286 SISA", 8),
    ("DF292 IDOT", 14),
    ("DF293 toc", 14),
    ("DF294 af2", 6),
    ("DF295 af1", 21),
    ("DF296 af0", 31),
    ("DF297 Crs", 16),
    ("DF298 delta n", 16),
    ("DF299 M0", 32),
    ("DF300 Cuc", 16),
    ("DF301 e", 32),
    ("DF302 Cus", 16),
    ("DF303 sqrt A", 32),
    ("DF304 toe", 14),
    ("DF305 Cic", 16),
    ("DF306 Omega0", 32),
    ("DF307 Cis", 16),
    ("DF308 i0", 32),
    ("DF309 Crc", 16),
    ("DF310 omega", 32),
    ("DF311 Omega dot", 24),
    ("DF312 BGD E5a/E1", 10),
    ("DF313 BGD E5b/E1", 10),
    ("DF316 E5b SHS", 2),
    ("DF317 E5b DVS", 1),
    ("DF287 E1-B SHS", 2),
    ("DF288 E1-B DVS", 1),
    ("DF001 reserved", 2),
];

/// Encode an ephemeris from a table and one raw value per field (same order).
pub(super) fn ephemeris(message_type: u16, table: &[(&str, usize)], raw: &[i64]) -> Vec<u8> {
    assert_eq!(table.len(), raw.len());
    let list: Vec<(usize, i64)> = table.iter().zip(raw).map(|(&(_, n), &v)| (n, v)).collect();
    fields(message_type, &list)
}
