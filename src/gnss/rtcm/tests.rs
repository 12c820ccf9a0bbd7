//! Tests of the RTCM 3 decoder: every bit field through the independent test encoder
//! ([`super::encoder`]), epoch assembly, time and week handling, robustness, and the real
//! recordings of `fixtures/rtcm/` against RTKLIB's `convbin` RINEX of the same streams.

use std::collections::{BTreeMap, BTreeSet};
use std::io::Read;

use super::encoder::{self, RawCell, RawMsm, RawSat};
use super::*;
use crate::gnss::nav::{Ephemeris, GalileoClock, Navigation};
use crate::gnss::obs::Observations;
use crate::gnss::time::GpsTime;

const GMSD7: &[u8] = include_bytes!("../../../fixtures/rtcm/GMSD7_20121014.rtcm3");
const GMSD7_RINEX_GZ: &[u8] = include_bytes!("../../../fixtures/rtcm/GMSD7_20121014_bdt.obs.gz");
const GMSD7_NAV: &str = include_str!("../../../fixtures/rtcm/GMSD7_20121014.nav");
const TESTGLO: &[u8] = include_bytes!("../../../fixtures/rtcm/testglo.rtcm3");
const TESTGLO_RINEX_GZ: &[u8] = include_bytes!("../../../fixtures/rtcm/testglo.obs.gz");

/// xorshift64*: deterministic test values.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Unsigned value of `n` bits.
    fn u(&mut self, n: u32) -> i64 {
        (self.next() >> (64 - n)) as i64
    }
    /// Signed value of `n` bits.
    fn s(&mut self, n: u32) -> i64 {
        self.u(n) - (1 << (n - 1))
    }
}

fn gunzip(bytes: &[u8]) -> String {
    let mut text = String::new();
    flate2::read::GzDecoder::new(bytes).read_to_string(&mut text).unwrap();
    text
}

fn decode_all(bytes: &[u8], options: DecoderOptions, chunk: usize) -> (Vec<Event>, DecoderStats) {
    let mut d = StreamDecoder::new(options);
    let mut events = Vec::new();
    for c in bytes.chunks(chunk.max(1)) {
        events.extend(d.push(c));
    }
    events.extend(d.finish());
    (events, d.stats())
}

fn epochs(events: &[Event]) -> Vec<&RtcmEpoch> {
    events.iter().filter_map(|e| if let Event::Epoch(e) = e { Some(&**e) } else { None }).collect()
}

// ---------------------------------------------------------------------------------------
// MSM bit fields.

/// A random MSM of `message_type` with `nsat` satellites and some signals, with invalid
/// markers in some cells.
fn random_msm(rng: &mut Rng, message_type: u16, nsat: usize, sigs: &[u8]) -> RawMsm {
    let kind = message_type % 10;
    let mut ids = BTreeSet::new();
    while ids.len() < nsat {
        ids.insert((rng.u(6) + 1) as u8);
    }
    let sats: Vec<RawSat> = ids
        .iter()
        .map(|&id| RawSat {
            id,
            rough_ms: if id % 7 == 0 { 255 } else { 64 + rng.u(5) },
            ext: rng.u(4),
            rough_mod: rng.u(10),
            rate: if id % 5 == 0 { -8192 } else { rng.s(14) },
        })
        .collect();
    let extended = kind >= 6;
    let mut cells = Vec::new();
    for s in &sats {
        for (k, &sig) in sigs.iter().enumerate() {
            if (s.id as usize + k) % 4 == 3 {
                continue; // not every satellite has every signal
            }
            let invalid = (s.id as usize * 3 + k).is_multiple_of(6);
            let (pr, cp, lock, cnr) = if extended { (20, 24, 10, 10) } else { (15, 22, 4, 6) };
            cells.push(RawCell {
                sat: s.id,
                sig,
                fine_pr: if invalid { -(1 << (pr - 1)) } else { rng.s(pr) },
                fine_cp: if invalid { -(1 << (cp - 1)) } else { rng.s(cp) },
                lock: if extended { rng.u(10) % 705 } else { rng.u(lock) },
                half: rng.u(1),
                cnr: if invalid { 0 } else { rng.u(cnr) },
                fine_rate: if invalid { -16384 } else { rng.s(15) },
            });
        }
    }
    RawMsm {
        message_type,
        station: rng.u(12),
        epoch: rng.u(30) % 604_800_000,
        multiple: rng.u(1) == 1,
        iods: rng.u(3),
        clock_steering: rng.u(2),
        external_clock: rng.u(2),
        smoothing: rng.u(1),
        interval: rng.u(3),
        sats,
        sigs: sigs.to_vec(),
        cells,
    }
}

#[test]
fn every_msm_field_round_trips_through_the_independent_encoder() {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let systems: [(u16, Constellation, &[u8]); 4] = [
        (1070, Constellation::Gps, &[2, 3, 15, 22, 31]),
        (1090, Constellation::Galileo, &[2, 14, 22, 18]),
        (1110, Constellation::Qzss, &[2, 6, 16, 24, 30]),
        (1120, Constellation::BeiDou, &[2, 8, 14, 22, 25]),
    ];
    let c_ms = 299_792.458;
    for (base, constellation, sigs) in systems {
        for kind in 4..=7u16 {
            for nsat in [1, 7, 12] {
                let raw = random_msm(&mut rng, base + kind, nsat, sigs);
                let payload = encoder::msm(&raw);
                let Ok(Message::Msm(m)) = decode_message(&payload) else { panic!("{} did not decode", base + kind) };
                let h = &m.header;
                assert_eq!(m.constellation, constellation);
                assert_eq!(
                    (h.message_type, h.station_id, h.epoch_time_ms),
                    (base + kind, raw.station as u16, raw.epoch as u32)
                );
                assert_eq!(
                    (h.multiple_message, h.iods, h.clock_steering, h.external_clock),
                    (raw.multiple, raw.iods as u8, raw.clock_steering as u8, raw.external_clock as u8)
                );
                assert_eq!((h.smoothing, h.smoothing_interval), (raw.smoothing == 1, raw.interval as u8));
                assert_eq!(h.satellites(), raw.sats.iter().map(|s| s.id).collect::<Vec<_>>());
                let mut sigs_sorted = sigs.to_vec();
                sigs_sorted.sort_unstable();
                assert_eq!(h.signals(), sigs_sorted);
                let rates = kind == 5 || kind == 7;
                for (s, r) in m.satellites.iter().zip(&raw.sats) {
                    assert_eq!(s.id, r.id);
                    assert_eq!(s.rough_range_ms, (r.rough_ms != 255).then_some(r.rough_ms as u8));
                    assert_eq!(s.rough_range_mod_ms, r.rough_mod as f64 / 1024.0);
                    assert_eq!(s.extended_info, rates.then_some(r.ext as u8));
                    assert_eq!(s.rough_rate_m_per_s, (rates && r.rate != -8192).then_some(r.rate as i16));
                }
                let mut cells = raw.cells.clone();
                cells.sort_by_key(|c| (c.sat, c.sig));
                assert_eq!(m.signals.len(), cells.len());
                let (pr_lsb, cp_lsb, cnr_lsb, pr_invalid, cp_invalid) = if kind >= 6 {
                    (2f64.powi(-29), 2f64.powi(-31), 1.0 / 16.0, -(1 << 19), -(1 << 23))
                } else {
                    (2f64.powi(-24), 2f64.powi(-29), 1.0, -(1 << 14), -(1 << 21))
                };
                let observations = m.observations();
                for ((s, c), o) in m.signals.iter().zip(&cells).zip(&observations) {
                    assert_eq!((s.satellite_id, s.signal_id), (c.sat, c.sig));
                    assert_eq!(s.fine_pseudorange_ms, (c.fine_pr != pr_invalid).then_some(c.fine_pr as f64 * pr_lsb));
                    assert_eq!(s.fine_phase_range_ms, (c.fine_cp != cp_invalid).then_some(c.fine_cp as f64 * cp_lsb));
                    assert_eq!(s.lock_time_indicator, c.lock as u16);
                    assert_eq!(s.half_cycle_ambiguity, c.half == 1);
                    assert_eq!(s.cnr_dbhz, (c.cnr != 0).then_some(c.cnr as f64 * cnr_lsb));
                    assert_eq!(
                        s.fine_rate_m_per_s,
                        (rates && c.fine_rate != -16384).then_some(c.fine_rate as f64 * 1e-4)
                    );
                    // The physical values: c · 1 ms · (rough + mod/1024 + fine).
                    let sat = raw.sats.iter().find(|x| x.id == c.sat).unwrap();
                    let rough = (sat.rough_ms != 255).then_some(sat.rough_ms as f64 + sat.rough_mod as f64 / 1024.0);
                    let expect_pr = rough.zip(s.fine_pseudorange_ms).map(|(r, f)| c_ms * (r + f));
                    assert_eq!(o.pseudorange_m, expect_pr);
                    let expect_rate = (rates && sat.rate != -8192 && c.fine_rate != -16384)
                        .then_some(sat.rate as f64 + c.fine_rate as f64 * 1e-4);
                    assert_eq!(o.doppler_m_per_s, expect_rate);
                    assert_eq!(o.sat, RtcmSat { constellation, prn: c.sat });
                    assert_eq!(o.code, msm::rinex_code(constellation, c.sig));
                }
                // Two bytes short of its fields (padding is < 8 bits): a named error.
                let short = &payload[..payload.len() - 2];
                assert!(matches!(decode_message(short), Err(RtcmError::Truncated { .. })), "short {}", base + kind);
            }
        }
    }
}

#[test]
fn signal_ids_map_to_the_rinex_codes_of_the_10403_3_tables() {
    use msm::rinex_code;
    assert_eq!(rinex_code(Constellation::Gps, 2), Some("1C"));
    assert_eq!(rinex_code(Constellation::Gps, 4), Some("1W"));
    assert_eq!(rinex_code(Constellation::Gps, 16), Some("2L"));
    assert_eq!(rinex_code(Constellation::Gps, 24), Some("5X"));
    assert_eq!(rinex_code(Constellation::Galileo, 2), Some("1C"));
    assert_eq!(rinex_code(Constellation::Galileo, 5), Some("1X"));
    assert_eq!(rinex_code(Constellation::Galileo, 14), Some("7I"));
    assert_eq!(rinex_code(Constellation::BeiDou, 2), Some("2I"));
    assert_eq!(rinex_code(Constellation::BeiDou, 14), Some("7I"));
    assert_eq!(rinex_code(Constellation::BeiDou, 8), Some("6I"));
    assert_eq!(rinex_code(Constellation::Qzss, 2), Some("1C"));
    assert_eq!(rinex_code(Constellation::Qzss, 10), Some("6L"));
    assert_eq!(rinex_code(Constellation::Qzss, 6), None);
    assert_eq!(rinex_code(Constellation::Gps, 1), None);
    assert_eq!(rinex_code(Constellation::Gps, 0), None);
    assert_eq!(rinex_code(Constellation::Gps, 33), None);
    // Lock time indicators (Tables 3.5-74, 3.5-76).
    assert_eq!(msm::min_lock_time_ms(0, false), Some(0));
    assert_eq!(msm::min_lock_time_ms(1, false), Some(32));
    assert_eq!(msm::min_lock_time_ms(15, false), Some(524_288));
    assert_eq!(msm::min_lock_time_ms(63, true), Some(63));
    assert_eq!(msm::min_lock_time_ms(64, true), Some(64));
    assert_eq!(msm::min_lock_time_ms(65, true), Some(66));
    assert_eq!(msm::min_lock_time_ms(96, true), Some(128));
    assert_eq!(msm::min_lock_time_ms(703, true), Some(1_048_576 * 703 - 671_088_640));
    assert_eq!(msm::min_lock_time_ms(704, true), Some(67_108_864));
    assert_eq!(msm::min_lock_time_ms(705, true), None);
}

#[test]
fn too_many_cells_is_an_error() {
    // 9 satellites × 8 signals = 72 cells > 64.
    let mut w = encoder::BitWriter::default();
    w.put(12, 1077).put(12, 1).put(30, 0).put(1, 0).put(3, 0).put(7, 0).put(2, 0).put(2, 0).put(1, 0).put(3, 0);
    w.put(64, 0x1FF << 40).put(32, 0xFF << 8);
    w.put(64, -1).put(64, -1);
    assert!(matches!(decode_message(&w.finish()), Err(RtcmError::TooManyCells { satellites: 9, signals: 8, .. })));
}

// ---------------------------------------------------------------------------------------
// Epochs, times and weeks.

fn msm_at(message_type: u16, epoch_ms: i64, multiple: bool, sat: u8, rough_ms: i64) -> Vec<u8> {
    let kind = message_type % 10;
    encoder::frame(&encoder::msm(&RawMsm {
        message_type,
        station: 7,
        epoch: epoch_ms,
        multiple,
        iods: 0,
        clock_steering: 0,
        external_clock: 0,
        smoothing: 0,
        interval: 0,
        sats: vec![RawSat { id: sat, rough_ms, ext: 0, rough_mod: 512, rate: 100 }],
        sigs: vec![2],
        cells: vec![RawCell {
            sat,
            sig: 2,
            fine_pr: if kind >= 6 { 1 << 10 } else { 1 << 5 },
            fine_cp: 0,
            lock: 3,
            half: 0,
            cnr: 40,
            fine_rate: 5,
        }],
    }))
}

#[test]
fn messages_of_one_epoch_become_one_epoch_and_the_multiple_message_bit_closes_it() {
    let week = 2312;
    let reference = GpsTime::from_week_tow(week, 432_000.0);
    let tow = 432_030_000;
    let mut stream = Vec::new();
    stream.extend(msm_at(1077, tow, true, 5, 70));
    stream.extend(msm_at(1094, tow, true, 11, 80)); // Galileo: GST TOW = GPS TOW
    stream.extend(msm_at(1114, tow, true, 1, 120));
    stream.extend(msm_at(1125, tow - 14_000, false, 19, 75)); // BeiDou: BDT = GPS − 14 s
    stream.extend(msm_at(1074, tow + 1000, true, 5, 70)); // never closed: a later one closes it
    stream.extend(msm_at(1074, tow + 2000, true, 5, 70));
    stream.extend(msm_at(1077, tow + 1000, false, 6, 70)); // stale: its epoch was emitted
    stream.extend(msm_at(1084, 0, false, 3, 70)); // GLONASS header: unknown time, counted
    let (events, stats) =
        decode_all(&stream, DecoderOptions { reference_time: Some(reference), ..Default::default() }, 5);
    let e = epochs(&events);
    assert_eq!(e.len(), 4, "{e:#?}");
    let t0 = GpsTime::from_week_tow(week, 432_030.0);
    assert_eq!(e[0].time, t0);
    assert_eq!(e[0].completion, Completion::LastMessage);
    assert_eq!(e[0].message_types, [1077, 1094, 1114, 1125]);
    assert_eq!(e[0].signals.len(), 4);
    let ids: Vec<String> = e[0].obs.pseudoranges.iter().map(|p| p.sat.to_string()).collect();
    assert_eq!(ids, ["G05", "E11", "C19"], "QZSS is in the signals, not in the ObsEpoch");
    let g05 = e[0].obs.pseudoranges[0].range_m;
    assert_eq!(g05, 299_792.458 * (70.5 + 1024.0 * 2f64.powi(-29)));
    assert_eq!(e[1].time, t0.plus_seconds(1.0));
    assert_eq!(e[1].completion, Completion::LaterMessage);
    // The GLONASS MSM4 header with the bit clear closes the epoch of its own time: day 0,
    // time of day 0 → Sunday 00:00 Moscow = Saturday 21:00 UTC, not the epoch at +2 s.
    assert_eq!(e[2].time, t0.plus_seconds(2.0));
    assert_eq!(e[2].completion, Completion::LaterMessage);
    assert_eq!(e[3].message_types, [1084]);
    assert_eq!(e[3].obs.pseudoranges.len(), 0);
    assert_eq!(stats.stale_messages, 1);
    assert_eq!(stats.epochs, 4);
}

#[test]
fn the_week_comes_from_the_reference_and_rolls_over() {
    let header = |message_type: u16, tow_ms: u32| MsmHeader {
        message_type,
        constellation: msm::MsmKind::of(message_type).map(|(c, _)| c),
        station_id: 0,
        epoch_time_ms: tow_ms,
        glonass_day_of_week: None,
        multiple_message: false,
        iods: 0,
        clock_steering: 0,
        external_clock: 0,
        smoothing: false,
        smoothing_interval: 0,
        satellite_mask: 0,
        signal_mask: 0,
        cell_mask: 0,
    };
    let late = GpsTime::from_week_tow(2312, 604_790.0);
    let bdt = BeiDouMsmTime::Bdt;
    // A GPS TOW just past the week's end is in the next week.
    assert_eq!(decoder::msm_epoch_time(&header(1077, 5_000), late, bdt), GpsTime::from_week_tow(2313, 5.0));
    // BDT 604 795 s of week 2312 is GPS 604 809 s: second 9 of week 2313.
    assert_eq!(decoder::msm_epoch_time(&header(1127, 604_795_000), late, bdt), GpsTime::from_week_tow(2313, 9.0));
    let early = GpsTime::from_week_tow(2313, 3.0);
    assert_eq!(
        decoder::msm_epoch_time(&header(1097, 604_799_000), early, bdt),
        GpsTime::from_week_tow(2312, 604_799.0)
    );
    // GLONASS: day 6 (Saturday) 02:59:28 Moscow = 23:59:28 UTC Friday; + 16 s in 2012.
    let mut glo = header(1087, 10_768_000);
    glo.glonass_day_of_week = Some(6);
    let t = GpsTime::from_calendar(2012, 10, 12, 23, 59, 44.0);
    assert_eq!(decoder::msm_epoch_time(&glo, t.plus_seconds(3600.0), bdt), t);
    // Without any reference, nothing is dated: counted, not guessed.
    let (events, stats) = decode_all(&msm_at(1077, 1000, false, 3, 70), DecoderOptions::default(), 1000);
    assert!(epochs(&events).is_empty());
    assert_eq!(stats.undated_messages, 1);
}

// ---------------------------------------------------------------------------------------
// Legacy 1002/1004 and station 1005/1006.

#[test]
fn legacy_1004_fields_round_trip() {
    let mut rng = Rng(42);
    let sats: Vec<[i64; 12]> = (0..5)
        .map(|k| {
            [
                [3, 5, 17, 40, 31][k],
                rng.u(1),
                rng.u(24),
                if k == 2 { -(1 << 19) } else { rng.s(20) },
                rng.u(7),
                rng.u(8),
                rng.u(8),
                rng.u(2),
                if k == 3 { -(1 << 13) } else { rng.s(14) },
                rng.s(20),
                rng.u(7),
                rng.u(8),
            ]
        })
        .collect();
    let mut fields = vec![(12, 99), (30, 345_600_000), (1, 1), (5, sats.len() as i64), (1, 0), (3, 2)];
    for s in &sats {
        for (n, v) in [6, 1, 24, 20, 7, 8, 8, 2, 14, 20, 7, 8].iter().zip(s) {
            fields.push((*n, *v));
        }
    }
    let Ok(Message::Legacy(l)) = decode_message(&encoder::fields(1004, &fields)) else { panic!() };
    assert_eq!((l.station_id, l.tow_ms, l.synchronous, l.smoothing_interval), (99, 345_600_000, true, 2));
    for (d, r) in l.satellites.iter().zip(&sats) {
        assert_eq!(d.id as i64, r[0]);
        assert_eq!(d.l1_code as i64, r[1]);
        assert_eq!(d.l1_pseudorange_m, r[2] as f64 * 0.02);
        assert_eq!(d.l1_phase_minus_pseudorange_m, (r[3] != -(1 << 19)).then_some(r[3] as f64 * 0.0005));
        assert_eq!((d.l1_lock_time_indicator as i64, d.ambiguity_ms as i64), (r[4], r[5]));
        assert_eq!(d.l1_cnr_dbhz, (r[6] != 0).then_some(r[6] as f64 * 0.25));
        let l2 = d.l2.unwrap();
        assert_eq!(l2.code as i64, r[7]);
        assert_eq!(l2.pseudorange_minus_l1_m, (r[8] != -(1 << 13)).then_some(r[8] as f64 * 0.02));
        assert_eq!(l2.phase_minus_l1_pseudorange_m, Some(r[9] as f64 * 0.0005));
        assert_eq!((l2.lock_time_indicator as i64, l2.cnr_dbhz), (r[10], (r[11] != 0).then_some(r[11] as f64 * 0.25)));
    }
    // Satellite 40 is SBAS: not a GPS observation.
    let obs = l.observations();
    assert!(obs.iter().all(|o| o.sat.prn != 40));
    let g3 = obs.iter().find(|o| o.sat.prn == 3 && o.code.is_some_and(|c| c.starts_with('1'))).unwrap();
    assert_eq!(g3.pseudorange_m, Some(sats[0][2] as f64 * 0.02 + sats[0][5] as f64 * 299_792.458));
}

#[test]
fn station_1005_example_of_the_standard_and_1006() {
    // The 1005 frame of RTCM 10403.3 §4 (station 2003).
    let frame = [
        0xD3, 0x00, 0x13, 0x3E, 0xD7, 0xD3, 0x02, 0x02, 0x98, 0x0E, 0xDE, 0xEF, 0x34, 0xB4, 0xBD, 0x62, 0xAC, 0x09,
        0x41, 0x98, 0x6F, 0x33, 0x36, 0x0B, 0x98,
    ];
    let (events, stats) = decode_all(&frame, DecoderOptions::default(), 3);
    assert_eq!(stats.framer.frames_ok, 1);
    let Some(Event::Station(s)) = events.first() else { panic!("{events:?}") };
    assert_eq!((s.message_type, s.station_id), (1005, 2003));
    assert!((s.arp_ecef_m[0] - 1_114_104.599_9).abs() < 1e-9, "{s:?}");
    assert!((s.arp_ecef_m[1] + 4_850_729.710_8).abs() < 1e-9, "{s:?}");
    assert!((s.arp_ecef_m[2] - 3_975_521.464_3).abs() < 1e-9, "{s:?}");
    assert_eq!(s.systems, [true, false, false]);
    let payload = encoder::fields(
        1006,
        &[
            (12, 4095),
            (6, 20),
            (1, 1),
            (1, 1),
            (1, 1),
            (1, 0),
            (38, -12_345_678_901),
            (1, 1),
            (1, 0),
            (38, 98_765_432_109),
        ]
        .into_iter()
        .chain([(2, 3), (38, -1), (16, 15_432)])
        .collect::<Vec<_>>(),
    );
    let Ok(Message::Station(s)) = decode_message(&payload) else { panic!() };
    assert_eq!((s.station_id, s.itrf_year, s.quarter_cycle, s.single_oscillator), (4095, 20, 3, true));
    assert_eq!(s.arp_ecef_m, [-12_345_678_901.0 * 1e-4, 98_765_432_109.0 * 1e-4, -1e-4]);
    assert_eq!(s.antenna_height_m, Some(15_432.0 * 1e-4));
}

// ---------------------------------------------------------------------------------------
// Ephemerides.

/// A real GPS record (G05, 2024-05-03, as in the crate's navigation tests), and real Galileo
/// F/NAV (E01) and BeiDou GEO (C05) and MEO (C21) records of 2021-01-01 from a Trimble NetR9
/// (station AMEL00NLD, EUREF; as stored in georust/rinex test_resources/NAV/V3/
/// AMEL00NLD_R_20210010000_01D_MN.rnx). Broadcast values, so each is a whole number of LSBs.
const RINEX_NAV: &str = "     3.05           N: GNSS NAV DATA    M: MIXED            RINEX VERSION / TYPE
                                                            END OF HEADER
G05 2024 05 03 02 00 00-1.713121309876E-04-1.364242052659E-12 0.000000000000E+00
     4.200000000000E+01-9.562500000000E+00 4.543403536708E-09 1.651359513615E+00
    -5.774199962616E-07 1.256587530952E-02 7.808208465576E-06 5.153678092957E+03
     4.392000000000E+05-2.402812242508E-07 1.466243505647E+00 4.656612873077E-08
     9.623062617470E-01 2.312500000000E+02 7.882833055638E-01-8.204627469952E-09
    -3.828730910582E-10 1.000000000000E+00 2.312000000000E+03 0.000000000000E+00
     2.000000000000E+00 0.000000000000E+00 1.862645149231E-09 4.200000000000E+01
     4.320180000000E+05 4.000000000000E+00
C05 2021 01 01 00 00 00 -.426337239332e-03 -.752518047875e-10  .000000000000e+00
      .100000000000e+01  .118906250000e+02  .105325815814e-08 -.255139531119e+01
      .169500708580e-06  .401772442274e-03  .292365439236e-04  .649346986580e+04
      .432000000000e+06  .105705112219e-06 -.277512444499e+01 -.211410224438e-06
      .607169709798e-01 -.897671875000e+03  .154887266488e+00 -.871464871438e-10
     -.940753471872e-09  .000000000000e+00  .782000000000e+03  .000000000000e+00
      .200000000000e+01  .000000000000e+00 -.599999994133e-09 -.900000000000e-08
      .432000000000e+06  .000000000000e+00 0.000000000000e+00 0.000000000000e+00
C21 2021 01 01 05 00 00 -.775156309828e-03 -.144968481663e-10  .000000000000e+00
      .100000000000e+01 -.793437500000e+02  .334835375809e-08  .206213212749e+01
     -.399025157094e-05  .438480870798e-03  .123861245811e-04  .528263330460e+04
      .450000000000e+06 -.726431608200e-07  .589233728498e+00  .260770320892e-07
      .964491154768e+00  .110531250000e+03 -.809339364896e+00 -.638240871008e-08
      .362515100209e-09  .000000000000e+00  .782000000000e+03  .000000000000e+00
      .200000000000e+01  .000000000000e+00  .143000002950e-07  .143000000000e-07
      .450000000000e+06  .100000000000e+01 0.000000000000e+00 0.000000000000e+00
E01 2021 01 01 10 10 00 -.101553811692e-02 -.804334376880e-11  .000000000000e+00
      .130000000000e+02  .435937500000e+02  .261510892978e-08 -.142304064404e+00
      .201165676117e-05  .226471573114e-03  .109840184450e-04  .544061822701e+04
      .468600000000e+06  .111758708954e-07 -.313008275208e+01  .409781932831e-07
      .980287270202e+00  .113593750000e+03 -.276495796017e+00 -.518200156545e-08
     -.595381942905e-09  .258000000000e+03  .213800000000e+04 0.000000000000e+00
      .312000000000e+01  .000000000000e+00  .232830643654e-09  .000000000000e+00
      .469330000000e+06 0.000000000000e+00 0.000000000000e+00 0.000000000000e+00
";

/// `value / lsb` as the integer the satellite broadcast: the RINEX value must be a whole
/// number of LSBs (to its 12 printed digits), which is what shows the scale factor right.
fn quantize(name: &str, value: f64, lsb: f64) -> i64 {
    let q = value / lsb;
    assert!((q - q.round()).abs() < 0.02, "{name}: {value} is {q} LSBs of {lsb}, not a whole number");
    q.round() as i64
}

fn assert_close(name: &str, a: f64, b: f64) {
    assert!((a - b).abs() <= 1e-11 * b.abs().max(1e-300) + 1e-22, "{name}: {a} vs {b}");
}

fn assert_same_ephemeris(got: &Ephemeris, want: &Ephemeris) {
    assert_eq!((got.sat, got.toc, got.toe, got.toe_s), (want.sat, want.toc, want.toe, want.toe_s));
    for (name, a, b) in [
        ("af0", got.af0, want.af0),
        ("af1", got.af1, want.af1),
        ("af2", got.af2, want.af2),
        ("iode", got.iode, want.iode),
        ("crs", got.crs, want.crs),
        ("delta_n", got.delta_n, want.delta_n),
        ("m0", got.m0, want.m0),
        ("cuc", got.cuc, want.cuc),
        ("e", got.e, want.e),
        ("cus", got.cus, want.cus),
        ("sqrt_a", got.sqrt_a, want.sqrt_a),
        ("cic", got.cic, want.cic),
        ("omega0", got.omega0, want.omega0),
        ("cis", got.cis, want.cis),
        ("i0", got.i0, want.i0),
        ("crc", got.crc, want.crc),
        ("omega", got.omega, want.omega),
        ("omega_dot", got.omega_dot, want.omega_dot),
        ("idot", got.idot, want.idot),
        ("accuracy_m", got.accuracy_m, want.accuracy_m),
    ] {
        assert_close(&format!("{} {name}", got.sat), a, b);
    }
    // The NetR9's RINEX writer printed T_GD through single precision (-0.599999994e-9 for
    // -6 × 0.1 ns): to single precision, 1e-7 relative (a thousandth of the 0.1 ns LSB).
    assert!(
        (got.group_delay_s - want.group_delay_s).abs() <= 1e-7 * want.group_delay_s.abs() + 1e-20,
        "{}: {} {}",
        got.sat,
        got.group_delay_s,
        want.group_delay_s
    );
    assert_eq!((got.health, got.galileo_clock), (want.health, want.galileo_clock));
}

/// Semicircles of a RINEX angle (rad), with the ICDs' π.
fn sc(rad: f64) -> f64 {
    rad / ephemeris::GPS_PI
}

#[test]
fn ephemerides_carry_the_scale_factors_of_the_broadcast_and_land_as_rinex_gives_them() {
    let nav = Navigation::parse(RINEX_NAV).unwrap();
    let g = &nav.ephemerides[0];
    let p = |x: i32| 2f64.powi(x);
    let reference = Some(GpsTime::from_calendar(2024, 5, 3, 0, 0, 0.0));

    // 1019 from G05 (URA index 0 = 2.0 m, fit interval 4 h = flag 0).
    let raw_g = [
        5,
        2312 % 1024,
        0,
        1,
        quantize("IDOT", sc(g.idot), p(-43)),
        42,
        quantize("toc", 439_200.0, 16.0),
        quantize("af2", g.af2, p(-55)),
        quantize("af1", g.af1, p(-43)),
        quantize("af0", g.af0, p(-31)),
        42,
        quantize("Crs", g.crs, p(-5)),
        quantize("dn", sc(g.delta_n), p(-43)),
        quantize("M0", sc(g.m0), p(-31)),
        quantize("Cuc", g.cuc, p(-29)),
        quantize("e", g.e, p(-33)),
        quantize("Cus", g.cus, p(-29)),
        quantize("sqrtA", g.sqrt_a, p(-19)),
        quantize("toe", g.toe_s, 16.0),
        quantize("Cic", g.cic, p(-29)),
        quantize("Omega0", sc(g.omega0), p(-31)),
        quantize("Cis", g.cis, p(-29)),
        quantize("i0", sc(g.i0), p(-31)),
        quantize("Crc", g.crc, p(-5)),
        quantize("omega", sc(g.omega), p(-31)),
        quantize("Omega dot", sc(g.omega_dot), p(-43)),
        quantize("TGD", g.group_delay_s, p(-31)),
        0,
        0,
        0,
    ];
    let Ok(Message::Ephemeris(b)) = decode_message(&encoder::ephemeris(1019, &encoder::MSG1019, &raw_g)) else {
        panic!()
    };
    assert_eq!((b.week, b.iode, b.iodc, b.code_on_l2), (264, 42, 42, 1));
    assert_same_ephemeris(&b.to_ephemeris(reference).unwrap(), g);
    assert!(matches!(b.to_ephemeris(None), Err(RtcmError::NoWeekReference { message_type: 1019 })));
    // A reference 19.7 years later puts the same 10-bit week in the next era.
    let later = Some(GpsTime::from_week_tow(2312 + 1024, 432_000.0));
    assert_eq!(b.to_ephemeris(later).unwrap().toe.week(), 2312 + 1024);

    // 1045 from E01 (F/NAV, data sources 258; SISA 3.12 m = index 107; GAL week 2138 = GST 1114).
    let gal = |e: &Ephemeris, bgd_e5b: Option<i64>| -> Vec<i64> {
        let mut raw = vec![
            i64::from(e.sat.prn),
            2138 - 1024,
            e.iode as i64,
            107,
            quantize("IDOT", sc(e.idot), p(-43)),
            quantize("toc", e.toc.tow(), 60.0),
            quantize("af2", e.af2, p(-59)),
            quantize("af1", e.af1, p(-46)),
            quantize("af0", e.af0, p(-34)),
            quantize("Crs", e.crs, p(-5)),
            quantize("dn", sc(e.delta_n), p(-43)),
            quantize("M0", sc(e.m0), p(-31)),
            quantize("Cuc", e.cuc, p(-29)),
            quantize("e", e.e, p(-33)),
            quantize("Cus", e.cus, p(-29)),
            quantize("sqrtA", e.sqrt_a, p(-19)),
            quantize("toe", e.toe_s, 60.0),
            quantize("Cic", e.cic, p(-29)),
            quantize("Omega0", sc(e.omega0), p(-31)),
            quantize("Cis", e.cis, p(-29)),
            quantize("i0", sc(e.i0), p(-31)),
            quantize("Crc", e.crc, p(-5)),
            quantize("omega", sc(e.omega), p(-31)),
            quantize("Omega dot", sc(e.omega_dot), p(-43)),
            quantize("BGD E5a", e.group_delay_s, p(-32)),
        ];
        match bgd_e5b {
            None => raw.extend([0, 0, 0]),
            Some(b) => raw.extend([b, 0, 0, 0, 0, 0]),
        }
        raw
    };
    let e = nav.ephemerides.iter().find(|x| x.sat.to_string() == "E01").unwrap();
    assert_eq!(e.galileo_clock, Some(GalileoClock::E1E5a));
    let Ok(Message::Ephemeris(f)) = decode_message(&encoder::ephemeris(1045, &encoder::MSG1045, &gal(e, None))) else {
        panic!()
    };
    assert_same_ephemeris(&f.to_ephemeris(None).unwrap(), e);
    // E5a health bits (DF314 HS = 2, DF315 DVS = 1) land in RINEX bits 4-5 and 3.
    let mut sick = gal(e, None);
    sick[25] = 2;
    sick[26] = 1;
    let Ok(Message::Ephemeris(f)) = decode_message(&encoder::ephemeris(1045, &encoder::MSG1045, &sick)) else {
        panic!()
    };
    let fnav = f.to_ephemeris(None).unwrap();
    assert_eq!(fnav.health, (2 << 4) | (1 << 3));
    assert!(!fnav.healthy());
    // The same orbit as I/NAV (1046): clock for (E1, E5b), so BGD(E1, E5b) is the group delay.
    let Ok(Message::Ephemeris(i)) = decode_message(&encoder::ephemeris(1046, &encoder::MSG1046, &gal(e, Some(-3))))
    else {
        panic!()
    };
    let mut want = e.clone();
    want.galileo_clock = Some(GalileoClock::E1E5b);
    want.group_delay_s = -3.0 * p(-32);
    assert_same_ephemeris(&i.to_ephemeris(None).unwrap(), &want);

    // 1042 from C05 (GEO) and C21 (MEO): URA 2.0 m = index 0, T_GD in 0.1 ns, BDT week 782.
    for name in ["C05", "C21"] {
        let c = nav.ephemerides.iter().find(|x| x.sat.to_string() == name).unwrap();
        let tgd2 = if name == "C05" { -9.0e-9 } else { 1.43e-8 };
        let raw_c = [
            i64::from(c.sat.prn),
            782,
            0,
            quantize("IDOT", sc(c.idot), p(-43)),
            c.iode as i64,
            quantize("toc", c.toc.plus_seconds(-14.0).tow(), 8.0),
            quantize("a2", c.af2, p(-66)),
            quantize("a1", c.af1, p(-50)),
            quantize("a0", c.af0, p(-33)),
            0,
            quantize("Crs", c.crs, p(-6)),
            quantize("dn", sc(c.delta_n), p(-43)),
            quantize("M0", sc(c.m0), p(-31)),
            quantize("Cuc", c.cuc, p(-31)),
            quantize("e", c.e, p(-33)),
            quantize("Cus", c.cus, p(-31)),
            quantize("sqrtA", c.sqrt_a, p(-19)),
            quantize("toe", c.toe_s, 8.0),
            quantize("Cic", c.cic, p(-31)),
            quantize("Omega0", sc(c.omega0), p(-31)),
            quantize("Cis", c.cis, p(-31)),
            quantize("i0", sc(c.i0), p(-31)),
            quantize("Crc", c.crc, p(-6)),
            quantize("omega", sc(c.omega), p(-31)),
            quantize("Omega dot", sc(c.omega_dot), p(-43)),
            quantize("TGD1", c.group_delay_s, 1e-10),
            quantize("TGD2", tgd2, 1e-10),
            0,
        ];
        let Ok(Message::Ephemeris(b)) = decode_message(&encoder::ephemeris(1042, &encoder::MSG1042, &raw_c)) else {
            panic!()
        };
        assert_eq!(b.group_delay2_s, Some((tgd2 * 1e10_f64).round() * 1e-10));
        let got = b.to_ephemeris(None).unwrap();
        assert_same_ephemeris(&got, c);
        // And the orbit is where the RINEX record puts the satellite, to the millimetre (the
        // RINEX prints 12 digits: ~1e-12 of a 42 000 km orbit, amplified by the GEO rotation).
        let t = c.toe.plus_seconds(900.0);
        let (a, _) = crate::gnss::ephemeris::position_and_clock(&got, t);
        let (b, _) = crate::gnss::ephemeris::position_and_clock(c, t);
        assert!((a - b).norm() < 1e-3, "{name}: {}", (a - b).norm());
    }

    // 1044: QZSS is decoded (every field) but the crate has no QZSS system to convert to.
    let mut rng = Rng(7);
    let raw_j: Vec<i64> = encoder::MSG1044
        .iter()
        .enumerate()
        .map(|(k, &(_, n))| match k {
            0 => 3,
            12 => 2_700_000_000, // √A ≈ 5149 √m
            10 => 300_000,       // e ≈ 3.5e-5
            _ => rng.u(n as u32),
        })
        .collect();
    let Ok(Message::Ephemeris(j)) = decode_message(&encoder::ephemeris(1044, &encoder::MSG1044, &raw_j)) else {
        panic!()
    };
    assert_eq!(j.sat.to_string(), "J03");
    assert_eq!(j.toc_s, raw_j[1] as f64 * 16.0);
    assert_eq!(j.af0_s, ((raw_j[4] << 42) >> 42) as f64 * p(-31));
    assert_eq!(j.sqrt_a_sqrt_m, 2_700_000_000.0 * p(-19));
    assert_eq!(j.idot_semicircles_per_s, ((raw_j[21] << 50) >> 50) as f64 * p(-43));
    assert_eq!((j.code_on_l2, j.week, j.accuracy_index), (raw_j[22] as u8, raw_j[23] as u16, raw_j[24] as u8));
    assert_eq!((j.health, j.iodc, j.fit_interval_flag), (raw_j[25] as u16, raw_j[27] as u16, raw_j[28] == 1));
    assert!(matches!(j.to_ephemeris(reference), Err(RtcmError::Unsupported { message_type: 1044 })));

    // An implausible orbit is a named error.
    let mut bad = raw_g;
    bad[17] = 100; // √A
    let Ok(Message::Ephemeris(b)) = decode_message(&encoder::ephemeris(1019, &encoder::MSG1019, &bad)) else {
        panic!()
    };
    assert!(matches!(b.to_ephemeris(reference), Err(RtcmError::ImplausibleEphemeris { field: "sqrt(A)", .. })));
}

// ---------------------------------------------------------------------------------------
// Robustness.

#[test]
fn no_input_panics() {
    let mut rng = Rng(1);
    // Every supported message number with random payloads of every length up to 80 bytes.
    for t in
        [1002u16, 1004, 1005, 1006, 1019, 1042, 1044, 1045, 1046, 1074, 1077, 1085, 1097, 1116, 1124, 1127, 1087, 1071]
    {
        for len in 0..80 {
            let mut p: Vec<u8> = (0..len).map(|_| rng.next() as u8).collect();
            if len >= 2 {
                p[0] = (t >> 4) as u8;
                p[1] = ((t & 0xF) << 4) as u8 | (p[1] & 0xF);
            }
            let _ = decode_message(&p);
        }
    }
    // Random bytes, and every real frame truncated and bit-flipped (re-framed so the CRC
    // passes), through the whole decoder.
    let garbage: Vec<u8> =
        (0..20_000).map(|_| if rng.next().is_multiple_of(9) { 0xD3 } else { rng.next() as u8 }).collect();
    let options =
        DecoderOptions { reference_time: Some(GpsTime::from_calendar(2012, 10, 14, 0, 0, 0.0)), ..Default::default() };
    let _ = decode_all(&garbage, options, 997);
    let mut framer = Framer::new();
    let mut payloads = Vec::new();
    framer.push(&GMSD7[..40_000], |f| payloads.push(f.payload().to_vec()));
    let mut mutated = Vec::new();
    for p in &payloads {
        for cut in [0, 1, 2, 5, 20, p.len() / 2, p.len().saturating_sub(1)] {
            mutated.extend(encoder::frame(&p[..cut.min(p.len())]));
        }
        let mut q = p.clone();
        let bit = rng.next() as usize % (q.len() * 8);
        q[bit / 8] ^= 1 << (bit % 8);
        mutated.extend(encoder::frame(&q));
    }
    let (_, stats) = decode_all(&mutated, options, 4096);
    assert!(stats.framer.frames_ok > 1000);
}

// ---------------------------------------------------------------------------------------
// Real recordings against RTKLIB's convbin.

/// Every code observation of a RINEX 3 observation file: (time, "G05", "1C") → value.
fn rinex_observations(text: &str) -> BTreeMap<(i64, String, String), f64> {
    let mut types: BTreeMap<char, Vec<String>> = BTreeMap::new();
    let mut lines = text.lines();
    let mut last_system = ' ';
    for line in lines.by_ref() {
        let label = line.get(60..).unwrap_or("").trim();
        if label == "SYS / # / OBS TYPES" {
            let system = line.chars().next().unwrap();
            if system != ' ' {
                last_system = system;
            }
            let list = types.entry(last_system).or_default();
            list.extend(line[7..60].split_whitespace().map(str::to_string));
        }
        if label == "END OF HEADER" {
            break;
        }
    }
    let mut out = BTreeMap::new();
    let mut time = 0i64;
    for line in lines {
        if let Some(rest) = line.strip_prefix("> ") {
            let f: Vec<&str> = rest.split_whitespace().collect();
            let n = |i: usize| f[i].parse::<f64>().unwrap();
            let t = GpsTime::from_calendar(n(0) as i32, n(1) as u32, n(2) as u32, n(3) as u32, n(4) as u32, n(5));
            time = epoch::time_ms(t);
            continue;
        }
        let sat = &line[..3];
        let Some(list) = types.get(&sat.chars().next().unwrap()) else { continue };
        for (k, t) in list.iter().enumerate() {
            let field = line.get(3 + 16 * k..3 + 16 * k + 14).unwrap_or("").trim();
            if let Ok(v) = field.parse::<f64>() {
                out.insert((time, sat.to_string(), t.clone()), v);
            }
        }
    }
    out
}

/// Our observations in the same keys (pseudorange `C`, phase `L`, Doppler `D`, C/N0 `S`).
fn our_observations(epochs: &[&RtcmEpoch]) -> BTreeMap<(i64, String, String), f64> {
    let mut out = BTreeMap::new();
    for e in epochs {
        let t = epoch::time_ms(e.time);
        for s in &e.signals {
            let Some(code) = s.code else { continue };
            let mut put = |kind: char, v: Option<f64>| {
                if let Some(v) = v {
                    out.insert((t, s.sat.to_string(), format!("{kind}{code}")), v);
                }
            };
            put('C', s.pseudorange_m);
            put('L', s.phase_cycles());
            put('D', s.doppler_hz());
            put('S', s.cnr_dbhz);
        }
    }
    out
}

fn gmsd7_options(beidou: BeiDouMsmTime) -> DecoderOptions {
    DecoderOptions { reference_time: Some(GpsTime::from_calendar(2012, 10, 14, 0, 0, 0.0)), beidou_msm_time: beidou }
}

#[test]
fn gmsd7_frames_epochs_and_counters() {
    let (events, stats) = decode_all(GMSD7, gmsd7_options(BeiDouMsmTime::Gps), GMSD7.len());
    let f = &stats.framer;
    let by_type: Vec<(u16, u64)> = f.frames_by_type.iter().map(|(k, v)| (*k, *v)).collect();
    assert_eq!(
        by_type,
        [
            (1007, 28),
            (1008, 28),
            (1019, 15),
            (1020, 16),
            (1033, 28),
            (1077, 257),
            (1087, 257),
            (1117, 257),
            (1127, 257)
        ]
    );
    assert_eq!(f.crc_errors, 0);
    // The file is cut at 256 KiB, inside a 1077 of 362 bytes: 302 bytes of it are there.
    assert_eq!(f.bytes_skipped, 302);
    let unsupported: Vec<u16> = stats.unsupported_by_type.keys().copied().collect();
    assert_eq!(unsupported, [1007, 1008, 1020, 1033]);
    assert!(stats.rejected_by_type.is_empty(), "{:?}", stats.rejected_by_type);
    assert_eq!((stats.epochs, stats.stale_messages, stats.undated_messages), (257, 0, 0));
    let e = epochs(&events);
    assert!(e.windows(2).all(|w| w[1].time.seconds_since(w[0].time) == 1.0));
    assert!(e.iter().all(|x| x.message_types == [1077, 1087, 1117, 1127] && x.completion == Completion::LastMessage));
    assert_eq!(e[0].time, GpsTime::from_calendar(2012, 10, 13, 23, 59, 44.0));
    assert_eq!(e[0].station_id, 611);
    // Per epoch 12 GPS satellites and 8 BeiDou ones in the ObsEpoch; QZSS J01 among the signals.
    assert_eq!(e[0].obs.pseudoranges.len(), 20);
    assert!(e[0].signals.iter().any(|s| s.sat.to_string() == "J01"));
    // 15 ephemerides of 1019, all new (the stream is 4 minutes long), dated in GPS week 1709/1710.
    assert_eq!((stats.ephemerides, stats.repeated_ephemerides), (15, 0));

    // Byte by byte and in odd chunks: the very same events and counters.
    for chunk in [1, 2, 3, 7, 100, 1029, 1030, 4096] {
        let (ev, st) = decode_all(GMSD7, gmsd7_options(BeiDouMsmTime::Gps), chunk);
        assert_eq!(ev, events, "chunk {chunk}");
        assert_eq!(st, stats, "chunk {chunk}");
    }
}

#[test]
fn gmsd7_beidou_time_tags_as_the_standard_reads_them() {
    // Read as 10403.3 defines DF427 (BDT), the 2012 receiver's BeiDou messages are 14 s in
    // the future of the GPS ones they close: each closes a BeiDou-only epoch, and the GPS
    // messages that follow are older than it: stale.
    let (events, stats) = decode_all(GMSD7, gmsd7_options(BeiDouMsmTime::Bdt), 65536);
    let e = epochs(&events);
    assert_eq!(e[0].time, GpsTime::from_calendar(2012, 10, 13, 23, 59, 44.0));
    assert_eq!(e[1].time, GpsTime::from_calendar(2012, 10, 13, 23, 59, 58.0));
    assert!(e[1..].iter().all(|x| x.message_types == [1127]));
    assert!(stats.stale_messages > 700, "{}", stats.stale_messages);
    // The same stream with its DF427 rewritten to BDT (as fixtures/rtcm/bdt_time_tags.py
    // does) decodes under the standard's reading exactly as the original under the quirk's.
    let mut fixed = Vec::new();
    let mut framer = Framer::new();
    framer.push(GMSD7, |f| {
        let mut p = f.payload().to_vec();
        if f.message_type() == Some(1127) {
            let mut b = bits::Bits::new(&p, 1127);
            b.skip(24).unwrap();
            let tow = b.u(30).unwrap() as i64;
            let new = (tow - 14_000).rem_euclid(604_800_000);
            for k in 0..30 {
                let (i, s) = ((24 + k) / 8, 7 - (24 + k) % 8);
                p[i] = (p[i] & !(1 << s)) | ((((new >> (29 - k)) & 1) as u8) << s);
            }
        }
        fixed.extend(encoder::frame(&p));
    });
    let (a, _) = decode_all(&fixed, gmsd7_options(BeiDouMsmTime::Bdt), 65536);
    let (b, _) = decode_all(GMSD7, gmsd7_options(BeiDouMsmTime::Gps), 65536);
    assert_eq!(epochs(&a), epochs(&b));
}

#[test]
fn gmsd7_observations_equal_rtklib_convbin_rinex() {
    let (events, _) = decode_all(GMSD7, gmsd7_options(BeiDouMsmTime::Gps), 65536);
    let e = epochs(&events);
    let ours = our_observations(&e);
    let rinex_text = gunzip(GMSD7_RINEX_GZ);
    let theirs = rinex_observations(&rinex_text);
    // RINEX resolution: 1 mm, 0.001 cycle, 0.001 Hz (RTKLIB computes Doppler in single
    // precision: ~4e-4 Hz), 0.001 dB-Hz.
    let mut compared: BTreeMap<char, usize> = BTreeMap::new();
    // GLONASS (1087) is not decoded.
    let theirs: BTreeMap<_, _> = theirs.into_iter().filter(|(k, _)| !k.1.starts_with('R')).collect();
    for (key, want) in &theirs {
        let kind = key.2.chars().next().unwrap();
        let got = ours.get(key).unwrap_or_else(|| panic!("{key:?} = {want} is in the RINEX, not decoded"));
        let tolerance = match kind {
            'D' => 2e-3,
            _ => 5.01e-4,
        };
        assert!((got - want).abs() <= tolerance, "{key:?}: ours {got}, RINEX {want}");
        *compared.entry(kind).or_default() += 1;
    }
    // What we decode and RTKLIB does not write: the first epoch's GPS and QZSS (RTKLIB's
    // buffer starts empty of them) and nothing else — except the codes convbin's header
    // leaves out (only the first frequency gets a D column).
    let first = epoch::time_ms(e[0].time);
    let written: BTreeSet<(char, String)> =
        theirs.keys().map(|(_, sat, code)| (sat.chars().next().unwrap(), code.clone())).collect();
    for key in ours.keys() {
        if !theirs.contains_key(key) {
            let listed = written.contains(&(key.1.chars().next().unwrap(), key.2.clone()));
            assert!(!listed || (key.0 == first && !key.1.starts_with('C')), "{key:?} decoded, not in the RINEX");
        }
    }
    assert!(compared[&'C'] > 10_000 && compared[&'L'] > 10_000 && compared[&'S'] > 10_000, "{compared:?}");
    assert!(compared[&'D'] > 3_000, "{compared:?}");

    // The ObsEpochs are what the crate's RINEX reader makes of the same RINEX file.
    let rinex = Observations::parse(&rinex_text).unwrap();
    assert_eq!(rinex.epochs.len(), e.len());
    for (r, o) in rinex.epochs.iter().zip(&e).skip(1) {
        assert_eq!(r.time, o.obs.time);
        let ids = |x: &crate::gnss::ObsEpoch| x.pseudoranges.iter().map(|p| p.sat).collect::<Vec<_>>();
        assert_eq!(ids(r), ids(&o.obs));
        for (a, b) in r.pseudoranges.iter().zip(&o.obs.pseudoranges) {
            assert!((a.range_m - b.range_m).abs() <= 5.01e-4);
            // The Doppler and C/N0 of the same signal, as the RINEX reader reads D1C / S1C.
            let close = |x: Option<f64>, y: Option<f64>, tolerance: f64| match (x, y) {
                (Some(x), Some(y)) => (x - y).abs() <= tolerance,
                (None, None) => true,
                _ => false,
            };
            assert!(close(a.doppler_hz, b.doppler_hz, 2e-3), "{}: {:?} {:?}", a.sat, a.doppler_hz, b.doppler_hz);
            assert!(close(a.cn0_dbhz, b.cn0_dbhz, 5.01e-4), "{}: {:?} {:?}", a.sat, a.cn0_dbhz, b.cn0_dbhz);
            assert!(b.doppler_hz.is_some() && b.cn0_dbhz.is_some(), "{}", b.sat);
        }
    }
}

#[test]
fn gmsd7_gps_ephemerides_equal_rtklib_convbin_rinex() {
    let (events, _) = decode_all(GMSD7, gmsd7_options(BeiDouMsmTime::Gps), 65536);
    let ours: Vec<&Ephemeris> =
        events.iter().filter_map(|e| if let Event::Ephemeris(e) = e { Some(&**e) } else { None }).collect();
    let rinex = Navigation::parse(GMSD7_NAV).unwrap();
    assert_eq!(ours.len(), 15);
    assert_eq!(rinex.ephemerides.len(), 15);
    for eph in &ours {
        let want = rinex.of(eph.sat).iter().find(|w| w.toe == eph.toe).unwrap_or_else(|| panic!("{}", eph.sat));
        assert_same_ephemeris(eph, want);
    }
}

#[test]
fn testglo_legacy_1004_station_1005_and_leading_garbage() {
    let options =
        DecoderOptions { reference_time: Some(GpsTime::from_calendar(2009, 5, 29, 23, 0, 0.0)), ..Default::default() };
    let (events, stats) = decode_all(TESTGLO, options, 1);
    let f = &stats.framer;
    let by_type: Vec<(u16, u64)> = f.frames_by_type.iter().map(|(k, v)| (*k, *v)).collect();
    assert_eq!(by_type, [(1004, 186), (1005, 19), (1012, 186), (1019, 19), (1020, 19)]);
    // The recording starts with 58 bytes of modem chatter ("[USB1]\r\n<OK\r\n...").
    assert_eq!(f.crc_errors, 0);
    assert_eq!(f.bytes_skipped, 58);
    assert_eq!(f.bytes_in, TESTGLO.len() as u64);
    assert_eq!(stats.epochs, 186);
    // The ARP of 1005 is the RINEX header's APPROX POSITION XYZ.
    let Some(Event::Station(s)) = events.iter().find(|e| matches!(e, Event::Station(_))) else { panic!() };
    for (a, b) in s.arp_ecef_m.iter().zip([-3_869_297.513_8, 3_436_571.334_5, 3_717_369.375_7]) {
        assert!((a - b).abs() < 1e-6, "{a} {b}");
    }
    let e = epochs(&events);
    let ours = our_observations(&e);
    let theirs = rinex_observations(&gunzip(TESTGLO_RINEX_GZ));
    let mut compared = 0;
    for (key, want) in theirs.iter().filter(|(k, _)| k.1.starts_with('G') && !k.2.starts_with('L')) {
        let got = ours.get(key).unwrap_or_else(|| panic!("{key:?} = {want} is in the RINEX, not decoded"));
        assert!((got - want).abs() <= 5.01e-4, "{key:?}: ours {got}, RINEX {want}");
        compared += 1;
    }
    assert!(compared > 5_000, "{compared}");
}

/// The MSM7 fields of an rtcm-rs message against ours (same field names for 1077/1117/1127).
macro_rules! same_msm7 {
    ($theirs:expr, $time:ident, $ours:expr) => {{
        let (t, m) = ($theirs, $ours);
        assert_eq!(t.reference_station_id, m.header.station_id);
        assert_eq!(t.$time, m.header.epoch_time_ms);
        assert_eq!(t.msm_multiple_message_flag == 1, m.header.multiple_message);
        assert_eq!(t.data_segment.satellite_data.len(), m.satellites.len());
        for (a, b) in t.data_segment.satellite_data.iter().zip(&m.satellites) {
            assert_eq!(a.satellite_id, b.id);
            assert_eq!(a.gnss_satellite_rough_range_integer_ms, b.rough_range_ms);
            assert_eq!(a.gnss_satellite_rough_range_mod1ms_ms, b.rough_range_mod_ms);
            assert_eq!(a.gnss_satellite_rough_phaserange_rates_m_s, b.rough_rate_m_per_s);
        }
        assert_eq!(t.data_segment.signal_data.len(), m.signals.len());
        for (a, b) in t.data_segment.signal_data.iter().zip(&m.signals) {
            assert_eq!(
                (a.satellite_id, a.signal_id.band()),
                (b.satellite_id, {
                    let code = msm::rinex_code(m.constellation, b.signal_id);
                    code.map_or(a.signal_id.band(), |c| c.as_bytes()[0] - b'0')
                })
            );
            assert_eq!(a.gnss_signal_fine_pseudorange_ext_ms, b.fine_pseudorange_ms);
            assert_eq!(a.gnss_signal_fine_phaserange_ext_ms, b.fine_phase_range_ms);
            assert_eq!(a.gnss_phaserange_lock_time_ext_ind, b.lock_time_indicator);
            assert_eq!(a.half_cycle_ambiguity_ind == 1, b.half_cycle_ambiguity);
            assert_eq!(a.gnss_signal_cnr_ext_dbhz, b.cnr_dbhz);
            assert_eq!(a.gnss_signal_fine_phaserange_rate_m_s, b.fine_rate_m_per_s);
        }
    }};
}

#[test]
fn rtcm_rs_decodes_the_real_recordings_as_we_do() {
    use rtcm_rs::{Message as R, MessageFrame};
    let mut checked: BTreeMap<u16, usize> = BTreeMap::new();
    for bytes in [GMSD7, TESTGLO] {
        let mut framer = Framer::new();
        framer.push(bytes, |f| {
            let theirs = MessageFrame::new(f.bytes()).expect("rtcm-rs accepts the frame").get_message();
            let ours = decode_message(f.payload());
            let kind = f.message_type().unwrap();
            match (theirs, ours) {
                (R::Msg1077(t), Ok(Message::Msm(m))) => same_msm7!(t, gps_epoch_time_ms, m),
                (R::Msg1117(t), Ok(Message::Msm(m))) => same_msm7!(t, qzss_epoch_time_ms, m),
                // rtcm-rs rejects the whole 1117: its signal id 6 is reserved in the 10403.3
                // QZSS table. We keep the five known signals and give id 6 no code.
                (R::Corrupt, Ok(Message::Msm(m))) if kind == 1117 => {
                    assert!(m.observations().iter().any(|o| o.signal_id == 6 && o.code.is_none()));
                }
                (R::Msg1127(t), Ok(Message::Msm(m))) => same_msm7!(t, bds_epoch_time_ms, m),
                (R::Msg1019(t), Ok(Message::Ephemeris(e))) => {
                    assert_eq!((t.gps_satellite_id, t.gps_week_number, t.iode), (e.sat.prn, e.week, e.iode as u8));
                    assert_eq!((t.toc_s as f64, t.toe_s as f64), (e.toc_s, e.toe_s));
                    // rtcm-rs keeps the 16-bit fields in f32: exact for them.
                    let pairs: [(f64, f64); 19] = [
                        (t.af0_s, e.af0_s),
                        (t.af1_s_s.into(), e.af1_s_per_s),
                        (t.af2_s_s2.into(), e.af2_s_per_s2),
                        (t.m0_sc, e.m0_semicircles),
                        (t.delta_n_sc_s.into(), e.delta_n_semicircles_per_s),
                        (t.eccentricity, e.e),
                        (t.sqrt_a_sqrt_m, e.sqrt_a_sqrt_m),
                        (t.omega0_sc, e.omega0_semicircles),
                        (t.i0_sc, e.i0_semicircles),
                        (t.omega_sc, e.omega_semicircles),
                        (t.omegadot_sc_s, e.omega_dot_semicircles_per_s),
                        (t.idot_sc_s, e.idot_semicircles_per_s),
                        (t.crs_m.into(), e.crs_m),
                        (t.crc_m.into(), e.crc_m),
                        (t.cuc_rad.into(), e.cuc_rad),
                        (t.cus_rad.into(), e.cus_rad),
                        (t.cic_rad.into(), e.cic_rad),
                        (t.cis_rad.into(), e.cis_rad),
                        (t.tgd_s.into(), e.group_delay_s),
                    ];
                    for (a, b) in pairs {
                        assert_eq!(a, b, "{}", e.sat);
                    }
                }
                (R::Msg1004(t), Ok(Message::Legacy(l))) => {
                    assert_eq!((t.gps_epoch_time_ms, t.satellites.len()), (l.tow_ms, l.satellites.len()));
                    for (a, b) in t.satellites.iter().zip(&l.satellites) {
                        assert_eq!(a.gps_satellite_id, b.id);
                        assert_eq!(a.l1_pseudorange_m, Some(b.l1_pseudorange_m));
                        assert_eq!(a.l1_pseudorange_amb_m, f64::from(b.ambiguity_ms) * 299_792.458);
                    }
                }
                (R::Msg1005(t), Ok(Message::Station(s))) => {
                    assert_eq!(t.reference_station_id, s.station_id);
                    assert!((t.antenna_ref_point_ecef_x_m - s.arp_ecef_m[0]).abs() < 1e-9);
                }
                (theirs, ours) => {
                    // Other message numbers (not enabled in rtcm-rs here, or not decoded by us).
                    let compared = [1004, 1005, 1019, 1077, 1117, 1127];
                    assert!(!compared.contains(&kind), "{kind}: rtcm-rs {theirs:?}, ours {ours:?}");
                    return;
                }
            }
            *checked.entry(kind).or_default() += 1;
        });
    }
    let counts: Vec<(u16, usize)> = checked.into_iter().collect();
    assert_eq!(counts, [(1004, 186), (1005, 19), (1019, 34), (1077, 257), (1117, 257), (1127, 257)]);
}
