//! NAT_REQUEST commands of the server: the NatNet SDK's `Bitstream` and `Bitstream,X.Y`.

use super::NatNetServer;
use crate::codec;

/// NAT_RESPONSE status of a command: done, refused.
const COMMAND_OK: i32 = 0;
const COMMAND_FAILED: i32 = 1;

impl NatNetServer {
    /// A NAT_REQUEST command from the client at `peer` (an index into the unicast clients).
    pub(super) fn on_command(&mut self, bytes: &[u8], peer: Option<usize>) -> Vec<u8> {
        let status = |code: i32| codec::datagram(natnet::NAT_RESPONSE, &code.to_le_bytes());
        let current = match (self.setup.multicast, peer) {
            (Some(_), _) => Some(self.setup.version),
            (None, Some(i)) => Some(self.peers[i].version),
            (None, None) => None,
        };
        let text = codec::command_text(bytes);
        match text.split_once(',') {
            None if text.trim() == "Bitstream" => match current {
                Some(v) => {
                    let text = format!("Bitstream,{}.{}\0", v.major, v.minor);
                    codec::datagram(natnet::NAT_RESPONSE, text.as_bytes())
                }
                None => status(COMMAND_FAILED),
            },
            Some((name, arg)) if name.trim() == "Bitstream" => {
                let Ok(want) = codec::parse_version(arg) else {
                    return status(COMMAND_FAILED);
                };
                match (self.setup.multicast, peer) {
                    // The shared stream stays as announced to everyone.
                    (Some(_), _) => status(if want == self.setup.version {
                        COMMAND_OK
                    } else {
                        COMMAND_FAILED
                    }),
                    (None, Some(i)) => {
                        self.peers[i].version = want;
                        status(COMMAND_OK)
                    }
                    // Not connected: there is no stream to switch.
                    (None, None) => status(COMMAND_FAILED),
                }
            }
            _ => codec::datagram(natnet::NAT_UNRECOGNIZED_REQUEST, &[]),
        }
    }
}
