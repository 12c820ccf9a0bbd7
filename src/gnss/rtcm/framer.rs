//! Finding RTCM 3 frames in a byte stream that arrives in arbitrary chunks (RTCM 10403.3 §4,
//! "Transport layer", Table 4-1: preamble 0xD3, 6 reserved bits, a 10-bit message length
//! of 0–1023 bytes, the message, then a 24-bit CRC-24Q over everything before it).
//!
//! A [`Framer`] holds at most one incomplete frame (≤ [`MAX_FRAME_LEN`] bytes) between
//! chunks; complete frames inside a chunk are checked and handed out without copying. After
//! a bad CRC it searches again from the byte after the false preamble, so a 0xD3 inside
//! garbage or inside a corrupted frame costs at most one frame, never the stream.

use std::collections::BTreeMap;

use super::crc::crc24q;
use crate::persist::persist_struct;

/// The frame preamble (RTCM 10403.3 Table 4-1).
pub const PREAMBLE: u8 = 0xD3;
/// The largest message a frame carries (10-bit length; RTCM 10403.3 Table 4-1).
pub const MAX_PAYLOAD_LEN: usize = 1023;
/// Preamble, reserved bits and length (3 bytes), the message, CRC (3 bytes).
pub const MAX_FRAME_LEN: usize = MAX_PAYLOAD_LEN + 6;

/// One intact frame (CRC checked), borrowed from the framer or the chunk.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Frame<'a> {
    bytes: &'a [u8],
}

impl<'a> Frame<'a> {
    /// The whole frame: preamble, length, message, CRC.
    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// The message (RTCM 10403.3 §4: the variable-length data message).
    pub fn payload(&self) -> &'a [u8] {
        &self.bytes[3..self.bytes.len() - 3]
    }

    /// The message number (DF002, the first 12 bits of every message; RTCM 10403.3 §3.4),
    /// `None` for a message shorter than 2 bytes.
    pub fn message_type(&self) -> Option<u16> {
        message_type(self.payload())
    }
}

/// DF002 of a message (its first 12 bits), if it has 2 bytes.
pub fn message_type(payload: &[u8]) -> Option<u16> {
    (payload.len() >= 2).then(|| (u16::from(payload[0]) << 4) | (u16::from(payload[1]) >> 4))
}

/// What a [`Framer`] has seen.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FramerStats {
    /// Bytes pushed.
    pub bytes_in: u64,
    /// Frames whose CRC-24Q matched.
    pub frames_ok: u64,
    /// Preambles whose frame failed the CRC (each cost one byte, then the search went on).
    pub crc_errors: u64,
    /// Bytes that were not part of an intact frame (garbage, false preambles, the unfinished
    /// frame discarded by [`Framer::finish`]).
    pub bytes_skipped: u64,
    /// Intact frames by message number (DF002); frames too short to carry one are under 0.
    pub frames_by_type: BTreeMap<u16, u64>,
}

/// Frames out of a stream of byte chunks (RTCM 10403.3 §4).
#[derive(Clone, Debug, Default)]
pub struct Framer {
    /// An incomplete frame candidate: empty, or starting with the preamble and shorter than
    /// the frame its length field announces (so never more than [`MAX_FRAME_LEN`] bytes).
    pending: Vec<u8>,
    stats: FramerStats,
}

/// The length of the frame starting at `bytes[0]` (a preamble), once its 3-byte header is there.
fn frame_len(bytes: &[u8]) -> Option<usize> {
    (bytes.len() >= 3).then(|| ((usize::from(bytes[1]) & 0x3) << 8 | usize::from(bytes[2])) + 6)
}

/// Count an intact frame.
fn accept(stats: &mut FramerStats, frame: &[u8]) {
    stats.frames_ok += 1;
    *stats.frames_by_type.entry(message_type(&frame[3..frame.len() - 3]).unwrap_or(0)).or_default() += 1;
}

/// Whether the complete candidate `frame` carries its own CRC.
fn intact(frame: &[u8]) -> bool {
    let n = frame.len();
    let crc = (u32::from(frame[n - 3]) << 16) | (u32::from(frame[n - 2]) << 8) | u32::from(frame[n - 1]);
    crc24q(&frame[..n - 3]) == crc
}

impl Framer {
    /// An empty framer.
    pub fn new() -> Self {
        Self { pending: Vec::with_capacity(MAX_FRAME_LEN), stats: FramerStats::default() }
    }

    /// The counters so far.
    pub fn stats(&self) -> &FramerStats {
        &self.stats
    }

    /// Bytes held for a frame not yet complete (≤ [`MAX_FRAME_LEN`] − 1).
    pub fn pending_len(&self) -> usize {
        self.pending.len()
    }

    /// Drop the first byte of `pending` (a false preamble or a frame that cannot finish),
    /// and everything up to the next preamble.
    fn resync_pending(&mut self) {
        let next = self.pending[1..].iter().position(|&b| b == PREAMBLE).map_or(self.pending.len(), |i| i + 1);
        self.stats.bytes_skipped += next as u64;
        self.pending.drain(..next);
    }

    /// Resolve `pending` as far as it goes without more bytes: hand out the frames it holds,
    /// skip what is not a frame. With `at_end`, a candidate that cannot complete is dropped
    /// too. Returns when `pending` is empty or holds one incomplete candidate.
    fn settle_pending(&mut self, at_end: bool, sink: &mut impl FnMut(Frame<'_>)) {
        while !self.pending.is_empty() {
            let Some(need) = frame_len(&self.pending).filter(|n| *n <= self.pending.len()) else {
                if at_end {
                    self.resync_pending();
                    continue;
                }
                return;
            };
            if intact(&self.pending[..need]) {
                accept(&mut self.stats, &self.pending[..need]);
                sink(Frame { bytes: &self.pending[..need] });
                self.pending.drain(..need);
                let next = self.pending.iter().position(|&b| b == PREAMBLE).unwrap_or(self.pending.len());
                self.stats.bytes_skipped += next as u64;
                self.pending.drain(..next);
            } else {
                self.stats.crc_errors += 1;
                self.resync_pending();
            }
        }
    }

    /// Take the next chunk of the stream and hand every intact frame it completes to `sink`,
    /// in stream order. A frame may be split across any number of chunks; a chunk may hold
    /// any number of frames and garbage.
    pub fn push(&mut self, chunk: &[u8], mut sink: impl FnMut(Frame<'_>)) {
        self.stats.bytes_in += chunk.len() as u64;
        let mut rest = chunk;
        loop {
            if !self.pending.is_empty() {
                // Complete the pending candidate's header, then its body, from this chunk.
                let need = frame_len(&self.pending).unwrap_or(3);
                let take = need.saturating_sub(self.pending.len()).min(rest.len());
                self.pending.extend_from_slice(&rest[..take]);
                rest = &rest[take..];
                if frame_len(&self.pending).is_none_or(|n| n > self.pending.len()) {
                    if rest.is_empty() {
                        return;
                    }
                    continue;
                }
                self.settle_pending(false, &mut sink);
                continue;
            }
            // Nothing pending: frames wholly inside the chunk are checked in place.
            let Some(start) = rest.iter().position(|&b| b == PREAMBLE) else {
                self.stats.bytes_skipped += rest.len() as u64;
                return;
            };
            self.stats.bytes_skipped += start as u64;
            rest = &rest[start..];
            match frame_len(rest) {
                Some(n) if n <= rest.len() => {
                    if intact(&rest[..n]) {
                        accept(&mut self.stats, &rest[..n]);
                        sink(Frame { bytes: &rest[..n] });
                        rest = &rest[n..];
                    } else {
                        self.stats.crc_errors += 1;
                        self.stats.bytes_skipped += 1;
                        rest = &rest[1..];
                    }
                }
                _ => {
                    // An incomplete frame at the end of the chunk: shorter than its frame.
                    self.pending.extend_from_slice(rest);
                    return;
                }
            }
        }
    }

    /// The stream has ended: the unfinished frame, if any, is dropped (counted in
    /// `bytes_skipped`) — after searching it for complete frames, as a bad CRC would.
    pub fn finish(&mut self, sink: impl FnMut(Frame<'_>)) {
        let mut sink = sink;
        self.settle_pending(true, &mut sink);
    }
}

// Snapshots (`crate::persist`): the partial frame kept across chunks, and the counters.
persist_struct!([] FramerStats { bytes_in, frames_ok, crc_errors, bytes_skipped, frames_by_type });
persist_struct!([] Framer { pending, stats });

#[cfg(test)]
mod tests {
    use super::*;

    /// A frame around `payload` (the encoder side of RTCM 10403.3 Table 4-1).
    pub(crate) fn frame(payload: &[u8]) -> Vec<u8> {
        let mut f = vec![PREAMBLE, (payload.len() >> 8) as u8 & 0x3, payload.len() as u8];
        f.extend_from_slice(payload);
        let crc = crc24q(&f);
        f.extend_from_slice(&[(crc >> 16) as u8, (crc >> 8) as u8, crc as u8]);
        f
    }

    fn collect(framer: &mut Framer, chunks: &[&[u8]]) -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        for chunk in chunks {
            framer.push(chunk, |f| out.push(f.bytes().to_vec()));
        }
        framer.finish(|f| out.push(f.bytes().to_vec()));
        out
    }

    fn stream() -> (Vec<u8>, Vec<Vec<u8>>) {
        // Frames of message numbers 1005, 1077 (with a 0xD3 inside), 4095, an empty message.
        let frames = vec![
            frame(&[0x3E, 0xD7, 0xD3, 0x02, 0x02, 0x98, 0x0E, 0xDE, 0xEF, 0x34]),
            frame(&[0x43, 0x50, 0xD3, 0xD3, 0x00, 0x01]),
            frame(&(0..300).map(|i| (i * 7) as u8 | 0xF0).collect::<Vec<u8>>()),
            frame(&[]),
        ];
        let mut bytes = b"\r\n<OK\r\n".to_vec();
        bytes.extend_from_slice(&frames[0]);
        bytes.extend_from_slice(&frames[1]);
        bytes.extend_from_slice(&[0xD3, 0x00]); // a false preamble whose length reads 0x000 + next bytes
        bytes.extend_from_slice(&frames[2]);
        bytes.extend_from_slice(&frames[3]);
        (bytes, frames)
    }

    #[test]
    fn every_split_point_gives_the_same_frames() {
        let (bytes, frames) = stream();
        let mut whole = Framer::new();
        assert_eq!(collect(&mut whole, &[&bytes]), frames);
        let reference = whole.stats().clone();
        assert_eq!((reference.frames_ok, reference.bytes_in), (4, bytes.len() as u64));
        for split in 0..=bytes.len() {
            let mut f = Framer::new();
            assert_eq!(collect(&mut f, &[&bytes[..split], &bytes[split..]]), frames, "split at {split}");
            assert_eq!(f.stats(), &reference, "split at {split}");
        }
        let mut f = Framer::new();
        let singles: Vec<&[u8]> = bytes.chunks(1).collect();
        assert_eq!(collect(&mut f, &singles), frames);
        assert_eq!(f.stats(), &reference);
        assert!(f.pending_len() == 0);
    }

    #[test]
    fn garbage_and_corrupt_frames_are_counted_and_skipped() {
        let (_, frames) = stream();
        let mut corrupt = frames[1].clone();
        corrupt[5] ^= 0x10;
        let mut bytes = vec![0x00, 0xD3, 0xD3, 0xFF];
        bytes.extend_from_slice(&corrupt);
        bytes.extend_from_slice(&frames[0]);
        bytes.extend_from_slice(&frames[2][..100]); // cut off: the stream ends inside it
        let mut f = Framer::new();
        let got = collect(&mut f, &[&bytes]);
        assert_eq!(got, vec![frames[0].clone()]);
        let s = f.stats();
        // The corrupt frame's own preamble fails; so do the two 0xD3 of the garbage and the
        // 0xD3 inside the corrupt frame, and the unfinished frame at the end.
        assert!(s.crc_errors >= 2, "{s:?}");
        assert_eq!(s.bytes_skipped + frames[0].len() as u64, bytes.len() as u64, "{s:?}");
        assert_eq!(s.frames_by_type.get(&1005), Some(&1));
        // Byte by byte: the same.
        let mut g = Framer::new();
        let singles: Vec<&[u8]> = bytes.chunks(1).collect();
        assert_eq!(collect(&mut g, &singles), got);
        assert_eq!(g.stats(), s);
    }

    #[test]
    fn a_frame_hidden_behind_a_false_preamble_is_found() {
        // 0xD3 0x00 0x0A announces a 16-byte frame that covers the start of a real frame; its
        // CRC fails and the search resumes one byte later, inside the bytes already buffered.
        let real = frame(&[0x3E, 0xD0, 0x01]);
        let mut bytes = vec![0xD3, 0x00, 0x0A];
        bytes.extend_from_slice(&real);
        bytes.extend_from_slice(&[0u8; 10]);
        for split in 0..=bytes.len() {
            let mut f = Framer::new();
            assert_eq!(collect(&mut f, &[&bytes[..split], &bytes[split..]]), vec![real.clone()], "split {split}");
            assert_eq!(f.stats().crc_errors, 1);
        }
    }

    #[test]
    fn memory_stays_within_one_frame() {
        let mut f = Framer::new();
        // An endless run of preambles: each announces a 985-byte frame that never checks out.
        for _ in 0..20 {
            f.push(&[0xD3; 997], |_| panic!("no frame in preambles"));
            assert!(f.pending_len() < MAX_FRAME_LEN);
        }
        assert!(f.stats().crc_errors > 0);
    }
}
