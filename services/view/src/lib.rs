//! The live view's library: the Foxglove scene built from the srs messages ([`scene`]), the raw
//! channels' schemas (the recorder's: a ros2msg schema per payload, `cdr` message encoding), and
//! the handshake rewriting of the WebSocket subprotocol bridge ([`handshake`]). No IPC, no
//! sockets: the `srs-view` binary is in shell/.

pub mod handshake;
pub mod scene;

pub use scene::{Kind, Out, Scene};

use srs_msgs::Topic;
use srs_recorder::schema::{def_of, schema_name};
use srs_recorder::writer::CDR_HEADER;

/// The message encoding of a raw channel (as the recorder writes it).
pub const RAW_ENCODING: &str = "cdr";

/// The schema of a topic's raw channel: exactly the recorder's (`srs_msgs/msg/<Type>`, ros2msg).
pub fn raw_schema(topic: Topic) -> foxglove::Schema {
    foxglove::Schema::new(
        schema_name(topic),
        "ros2msg",
        def_of(topic).ros2msg().into_bytes(),
    )
}

/// A raw sample as a CDR message: the 4-byte little-endian encapsulation header, then the
/// payload's exact bytes (they are the CDR body: see `srs_recorder::schema`).
pub fn raw_message(bytes: &[u8], out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&CDR_HEADER);
    out.extend_from_slice(bytes);
}
