//! Streaming decoder: bytes in, frames out, whatever the line delivers.

use super::{ESCAPE, ESCAPE_XOR, Frame, MAX_FRAME_DATA, Mode, START, needs_escape};

/// Length field, frame data and checksum of the largest accepted frame.
const BUF: usize = MAX_FRAME_DATA + 3;

/// What the decoder saw, by kind. Counters saturate.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecoderStats {
    /// Frames of a known type with a good checksum, yielded.
    pub frames_ok: u64,
    /// Complete frames whose checksum did not match, dropped.
    pub bad_checksum: u64,
    /// Frames cut short by a new start delimiter (mode 2 only: in mode 1 a `0x7E` is data, and a
    /// cut frame shows up as a bad checksum), dropped.
    pub truncated: u64,
    /// Bytes discarded while looking for a start delimiter (noise between frames, and the rest
    /// of a frame after a bad escape).
    pub garbage_bytes: u64,
    /// Length fields above [`MAX_FRAME_DATA`], dropped.
    pub oversize: u64,
    /// Frames with a good checksum but a type this crate does not parse; yielded as
    /// [`Frame::Other`].
    pub unknown_type: u64,
    /// Mode 2 escapes that did not decode to one of the four escaped bytes, dropped.
    pub bad_escape: u64,
    /// Frames with a good checksum but too short (or, for 0x8B and 0x89, not exactly as long)
    /// for their type, or of length 0, dropped.
    pub malformed: u64,
}

impl DecoderStats {
    /// Frames dropped for any reason (garbage bytes are not frames and not included).
    pub fn dropped(&self) -> u64 {
        self.bad_checksum
            .saturating_add(self.truncated)
            .saturating_add(self.oversize)
            .saturating_add(self.bad_escape)
            .saturating_add(self.malformed)
    }
}

fn bump(c: &mut u64) {
    *c = c.saturating_add(1);
}

enum Step {
    Continue,
    /// A frame with a good checksum; its frame data is `buf[2..2 + len]`.
    Complete(usize),
}

/// Streaming XBee API frame decoder with a fixed buffer (about 260 bytes).
///
/// Feed it bytes as they come off the serial port with [`push`](Self::push),
/// [`feed`](Self::feed) or [`push_slice`](Self::push_slice). It yields every frame with a good
/// checksum and drops (and counts) everything else:
///
/// * Mode 2: a raw `0x7E` always starts a frame, so a cut-off frame is dropped the moment the
///   next one starts and that next one is decoded intact.
/// * Mode 1: a `0x7E` may be data, so a cut-off frame swallows bytes until its length is
///   reached; when its checksum then fails the decoder rescans the swallowed bytes from the first
///   `0x7E` among them, so the frame that followed is still found (late, not lost).
#[derive(Debug, Clone)]
pub struct Decoder {
    mode: Mode,
    stats: DecoderStats,
    /// Unescaped bytes after the start delimiter of the frame being received (length, frame
    /// data, checksum), at `buf[..n]`. In mode 1 these are the raw bytes, which is what makes a
    /// rejected frame rescannable.
    buf: [u8; BUF],
    n: usize,
    in_frame: bool,
    /// The previous byte was the mode 2 escape marker.
    escape: bool,
    /// Raw bytes still to process, `buf[q_start..q_end]`, queued by a mode 1 rescan. Always at
    /// or after `n`, so processing them in place never overwrites one not yet read.
    q_start: usize,
    q_end: usize,
}

impl Decoder {
    /// A decoder for a radio in API mode `mode`.
    pub const fn new(mode: Mode) -> Self {
        Self {
            mode,
            stats: DecoderStats {
                frames_ok: 0,
                bad_checksum: 0,
                truncated: 0,
                garbage_bytes: 0,
                oversize: 0,
                unknown_type: 0,
                bad_escape: 0,
                malformed: 0,
            },
            buf: [0; BUF],
            n: 0,
            in_frame: false,
            escape: false,
            q_start: 0,
            q_end: 0,
        }
    }

    /// The API mode this decoder expects.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Counters since creation (or [`reset_stats`](Self::reset_stats)).
    pub fn stats(&self) -> &DecoderStats {
        &self.stats
    }

    /// Zeroes the counters.
    pub fn reset_stats(&mut self) {
        self.stats = DecoderStats::default();
    }

    /// Forgets any partial frame and queued bytes (after reopening the port, say); keeps stats.
    pub fn reset(&mut self) {
        self.n = 0;
        self.in_frame = false;
        self.escape = false;
        self.q_start = 0;
        self.q_end = 0;
    }

    /// True while a frame has started but not completed, or rescanned bytes wait.
    pub fn is_busy(&self) -> bool {
        self.in_frame || self.q_start < self.q_end
    }

    /// Pushes one byte; returns a frame when one completes.
    ///
    /// In mode 1 a rescan can find more than one frame at once; the others come out of the
    /// following calls (or of [`poll`](Self::poll)).
    pub fn push(&mut self, byte: u8) -> Option<Frame<'_>> {
        if self.q_start < self.q_end {
            // Queued bytes came first on the line: put the new one behind them.
            self.enqueue(byte);
            return self.poll();
        }
        let one = [byte];
        let mut input = &one[..];
        self.feed(&mut input)
    }

    /// Yields a frame still queued from a mode 1 rescan, without new input.
    pub fn poll(&mut self) -> Option<Frame<'_>> {
        self.feed(&mut &[][..])
    }

    /// Consumes bytes from the front of `input` until a frame completes, and returns it; `input`
    /// is left at the first unconsumed byte. `None` means all of `input` was consumed.
    ///
    /// ```
    /// # use srs_wire::{Decoder, Mode};
    /// let mut dec = Decoder::new(Mode::Escaped);
    /// let mut input = &[0x7E, 0x00, 0x02, 0x23, 0x7D, 0x31, 0xCB][..];
    /// while let Some(frame) = dec.feed(&mut input) {
    ///     assert_eq!(frame.frame_type(), 0x23);
    /// }
    /// assert!(input.is_empty());
    /// ```
    pub fn feed(&mut self, input: &mut &[u8]) -> Option<Frame<'_>> {
        loop {
            let b = if self.q_start < self.q_end {
                let b = self.buf[self.q_start];
                self.q_start += 1;
                b
            } else {
                self.q_start = 0;
                self.q_end = 0;
                let (&b, rest) = input.split_first()?;
                *input = rest;
                b
            };
            if let Step::Complete(len) = self.step(b)
                && self.accept(len)
            {
                // `accept` parsed this already; parsing again keeps the borrow of `buf` off the
                // loop's path, and cannot fail.
                return Frame::parse(&self.buf[2..2 + len]).ok();
            }
        }
    }

    /// Pushes all of `bytes`, calling `on_frame` for every frame that completes.
    pub fn push_slice(&mut self, mut bytes: &[u8], mut on_frame: impl FnMut(Frame<'_>)) {
        while let Some(frame) = self.feed(&mut bytes) {
            on_frame(frame);
        }
    }

    fn step(&mut self, raw: u8) -> Step {
        if !self.in_frame {
            if raw == START {
                self.in_frame = true;
                self.n = 0;
                self.escape = false;
            } else {
                bump(&mut self.stats.garbage_bytes);
            }
            return Step::Continue;
        }
        let mut b = raw;
        if self.mode == Mode::Escaped {
            if b == START {
                // A raw 0x7E is never inside a mode 2 frame: the previous one was cut off.
                bump(&mut self.stats.truncated);
                self.n = 0;
                self.escape = false;
                return Step::Continue;
            }
            if self.escape {
                self.escape = false;
                b ^= ESCAPE_XOR;
                if !needs_escape(b) {
                    bump(&mut self.stats.bad_escape);
                    self.reject();
                    return Step::Continue;
                }
            } else if b == ESCAPE {
                self.escape = true;
                return Step::Continue;
            }
        }
        // The length check below ends every frame by n == BUF; this only keeps it panic free.
        let Some(slot) = self.buf.get_mut(self.n) else {
            bump(&mut self.stats.oversize);
            self.reject();
            return Step::Continue;
        };
        *slot = b;
        self.n += 1;
        if self.n < 2 {
            return Step::Continue;
        }
        let len = usize::from(u16::from_be_bytes([self.buf[0], self.buf[1]]));
        if len > MAX_FRAME_DATA {
            bump(&mut self.stats.oversize);
            self.reject();
            return Step::Continue;
        }
        if self.n == len + 3 {
            let sum = self.buf[2..self.n]
                .iter()
                .fold(0u8, |s, &x| s.wrapping_add(x));
            if sum == 0xFF {
                self.in_frame = false;
                self.n = 0;
                return Step::Complete(len);
            }
            bump(&mut self.stats.bad_checksum);
            self.reject();
        }
        Step::Continue
    }

    /// Counts a checksummed frame; false when it is to be dropped.
    fn accept(&mut self, len: usize) -> bool {
        match Frame::parse(&self.buf[2..2 + len]) {
            Ok(Frame::Other { .. }) => bump(&mut self.stats.unknown_type),
            Ok(_) => bump(&mut self.stats.frames_ok),
            Err(_) => {
                bump(&mut self.stats.malformed);
                return false;
            }
        }
        true
    }

    /// Drops the frame being received. In mode 1 its bytes may hold the start of the next
    /// frame, so they are queued again from the first `0x7E` among them.
    fn reject(&mut self) {
        let n = core::mem::take(&mut self.n);
        self.in_frame = false;
        self.escape = false;
        if self.mode != Mode::Unescaped {
            return;
        }
        if let Some(k) = self.buf[..n].iter().position(|&b| b == START) {
            // Queue = buf[k..n] followed by what was still queued; n <= q_start keeps it in
            // bounds. The dropped start delimiter makes every rescan shorter: no endless loop.
            let pending = self.q_end - self.q_start;
            self.buf.copy_within(self.q_start..self.q_end, n);
            self.q_start = k;
            self.q_end = n + pending;
        }
    }

    fn enqueue(&mut self, byte: u8) {
        if self.q_end == BUF {
            let pending = self.q_end - self.q_start;
            self.buf.copy_within(self.q_start..self.q_end, self.n);
            self.q_start = self.n;
            self.q_end = self.n + pending;
        }
        if self.q_end == BUF {
            // Unreachable: a non-empty queue survives a call only after a frame of at least
            // four stored bytes left it. Dropping the oldest byte keeps release builds panic
            // free; tests and fuzzing (debug assertions) would flag the broken invariant.
            debug_assert!(false, "decoder queue overflow");
            self.q_start += 1;
            bump(&mut self.stats.garbage_bytes);
            let pending = self.q_end - self.q_start;
            self.buf.copy_within(self.q_start..self.q_end, self.n);
            self.q_start = self.n;
            self.q_end = self.n + pending;
        }
        self.buf[self.q_end] = byte;
        self.q_end += 1;
    }
}
