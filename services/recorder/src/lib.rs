//! The recorder role's library: ros2msg schemas of the payloads, the MCAP writer (raw fixed-layout
//! bytes as little-endian CDR, one channel per service, per-topic seq gaps, chunks closed by size
//! and at least once a second) and the reader `srs info` uses, which also reads a file cut short.
//! No IPC: the `srs-recorder` binary is in shell/.

pub mod diff;
pub mod provenance;
pub mod read;
pub mod replay;
pub mod schema;
pub mod writer;

pub use writer::{ChannelStats, RecordError, Recorder, RecorderOptions};

use srs_msgs::{Heartbeat, Topic, type_name_of};

/// Channel metadata key of a channel drawn from the srs ones (the live view's scene, health and
/// log): not a service, so replay leaves it out instead of reporting it.
pub const DERIVED_KEY: &str = "derived";

/// The iceoryx2 type name of a topic's payload, e.g. `srs::Telemetry/v1-5d0a9f356bc347ba`.
pub fn type_name(topic: Topic) -> &'static str {
    srs_msgs::with_payload!(topic, M => type_name_of::<M>())
}

/// The layout version of a type name (`srs::Telemetry/v1-<fingerprint>` → `1`).
pub fn layout_version(type_name: &str) -> String {
    type_name
        .rsplit_once("/v")
        .map(|(_, v)| v.split('-').next().unwrap_or_default().to_owned())
        .unwrap_or_default()
}

/// Which publisher of a service a sample came from, as far as its bytes tell: every process
/// publishes into the one heartbeat service, each shell numbering its own seq, so there it is
/// the pid and the role (one process can run two shells: `srs navigate` runs the supervisor's
/// and its own watcher's); elsewhere 0 (one publisher per topic and snake; during a swap two
/// interleave, and their seqs count as resets and gaps).
pub fn publisher_key(topic: Topic, bytes: &[u8]) -> u64 {
    const PID: usize = core::mem::offset_of!(Heartbeat, pid);
    const ROLE: usize = core::mem::offset_of!(Heartbeat, role);
    const ROLE_LEN: usize = core::mem::size_of::<srs_msgs::FixedStr<30>>();
    match (topic, bytes.get(PID..PID + 4)) {
        (Topic::Heartbeat, Some(b)) => {
            let pid = u64::from(u32::from_le_bytes(b.try_into().expect("4")));
            // FNV-1a of the role's bytes, in the upper half.
            let role = bytes.get(ROLE..ROLE + ROLE_LEN).unwrap_or_default();
            let h = role.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, &b| {
                (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
            });
            (h << 32) ^ pid
        }
        _ => 0,
    }
}
