//! A bound on what a viewer may send after the handshake.
//!
//! The view is read-only: a client only sends small JSON (subscribe, unsubscribe) and pings. The
//! inner server would accept WebSocket messages of many megabytes and hold each in memory, so the
//! bridge watches the client's frames as they pass ([`FrameGuard::feed`], any split of the
//! stream into chunks) and closes a connection whose message (all fragments together) exceeds
//! [`MAX_CLIENT_MESSAGE`], whose control frame is malformed, or whose frame is not masked (RFC
//! 6455 §5.1: every client frame is masked). The bytes themselves pass unchanged.

/// The largest message a viewer may send, bytes (a subscribe of every channel is far less).
pub const MAX_CLIENT_MESSAGE: u64 = 64 * 1024;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("a client message of more than {MAX_CLIENT_MESSAGE} bytes")]
    TooLarge,
    #[error("an unmasked client frame")]
    Unmasked,
    #[error("a control frame longer than 125 bytes or fragmented")]
    BadControl,
}

/// Follows the frame boundaries of a client's byte stream.
#[derive(Debug, Default, Clone)]
pub struct FrameGuard {
    header: [u8; 14],
    have: usize,
    payload_left: u64,
    message: u64,
}

impl FrameGuard {
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes the next bytes of the stream; an error means the connection must be closed.
    pub fn feed(&mut self, mut data: &[u8]) -> Result<(), FrameError> {
        while !data.is_empty() {
            if self.payload_left > 0 {
                let n = (data.len() as u64).min(self.payload_left);
                self.payload_left -= n;
                data = &data[n as usize..];
                continue;
            }
            self.header[self.have] = data[0];
            self.have += 1;
            data = &data[1..];
            self.frame_header()?;
        }
        Ok(())
    }

    /// Once the header in `self.header[..self.have]` is complete: checks it, starts its payload.
    fn frame_header(&mut self) -> Result<(), FrameError> {
        if self.have < 2 {
            return Ok(());
        }
        let (b0, b1) = (self.header[0], self.header[1]);
        let masked = b1 & 0x80 != 0;
        if !masked {
            return Err(FrameError::Unmasked);
        }
        let len7 = b1 & 0x7f;
        let ext = match len7 {
            126 => 2,
            127 => 8,
            _ => 0,
        };
        let total = 2 + ext + 4;
        if self.have < total {
            return Ok(());
        }
        let len = match ext {
            0 => u64::from(len7),
            2 => u64::from(u16::from_be_bytes([self.header[2], self.header[3]])),
            _ => u64::from_be_bytes(self.header[2..10].try_into().expect("8 bytes")),
        };
        let (fin, opcode) = (b0 & 0x80 != 0, b0 & 0x0f);
        if opcode >= 8 {
            if len > 125 || !fin {
                return Err(FrameError::BadControl);
            }
        } else {
            self.message = self.message.saturating_add(len);
            if self.message > MAX_CLIENT_MESSAGE {
                return Err(FrameError::TooLarge);
            }
            if fin {
                self.message = 0;
            }
        }
        self.payload_left = len;
        self.have = 0;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A masked client frame (the mask is zero: the bytes are the payload).
    fn frame(fin: bool, opcode: u8, len: usize) -> Vec<u8> {
        let mut f = vec![(if fin { 0x80 } else { 0 }) | opcode];
        match len {
            0..=125 => f.push(0x80 | len as u8),
            126..=65535 => {
                f.push(0x80 | 126);
                f.extend_from_slice(&(len as u16).to_be_bytes());
            }
            _ => {
                f.push(0x80 | 127);
                f.extend_from_slice(&(len as u64).to_be_bytes());
            }
        }
        f.extend_from_slice(&[0; 4]);
        f.extend(std::iter::repeat_n(b'x', len));
        f
    }

    #[test]
    fn small_messages_pings_and_fragments_pass_in_any_split() {
        let mut stream = frame(true, 1, 60);
        stream.extend(frame(true, 9, 4));
        stream.extend(frame(false, 1, 30_000));
        stream.extend(frame(true, 9, 0));
        stream.extend(frame(true, 0, 30_000));
        stream.extend(frame(true, 2, 65_536));
        stream.extend(frame(true, 8, 2));
        for chunk in [1, 3, 7, 1000, stream.len()] {
            let mut g = FrameGuard::new();
            for c in stream.chunks(chunk) {
                g.feed(c).unwrap();
            }
            assert_eq!((g.have, g.payload_left, g.message), (0, 0, 0));
        }
    }

    #[test]
    fn large_unmasked_and_bad_control_frames_are_refused() {
        let mut g = FrameGuard::new();
        assert_eq!(
            g.feed(&frame(true, 2, 65_537)[..14]),
            Err(FrameError::TooLarge)
        );
        let mut g = FrameGuard::new();
        let mut s = frame(false, 1, 40_000);
        s.extend(frame(true, 0, 40_000));
        assert_eq!(g.feed(&s), Err(FrameError::TooLarge), "fragments add up");
        let mut g = FrameGuard::new();
        let mut huge = vec![0x82, 0xff];
        huge.extend_from_slice(&u64::MAX.to_be_bytes());
        huge.extend_from_slice(&[0; 4]);
        assert_eq!(g.feed(&huge), Err(FrameError::TooLarge));
        let mut g = FrameGuard::new();
        assert_eq!(g.feed(&[0x81, 0x05]), Err(FrameError::Unmasked));
        let mut g = FrameGuard::new();
        assert_eq!(g.feed(&frame(true, 9, 126)), Err(FrameError::BadControl));
        let mut g = FrameGuard::new();
        assert_eq!(g.feed(&frame(false, 9, 1)), Err(FrameError::BadControl));
    }

    proptest! {
        #[test]
        fn arbitrary_bytes_never_panic(
            bytes in proptest::collection::vec(any::<u8>(), 0..4096),
            split in 1usize..64,
        ) {
            let mut g = FrameGuard::new();
            for c in bytes.chunks(split) {
                if g.feed(c).is_err() {
                    break;
                }
            }
        }
    }
}
