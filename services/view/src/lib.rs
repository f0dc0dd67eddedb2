//! The live view's library: the Foxglove scene built from the srs messages ([`scene`]), the raw
//! channels' schemas (the recorder's: a ros2msg schema per payload, `cdr` message encoding), and
//! the handshake rewriting of the WebSocket subprotocol bridge ([`handshake`]). No IPC, no
//! sockets: the `srs-view` binary is in shell/.

pub mod frames;
pub mod handshake;
pub mod scene;

pub use scene::{Kind, Out, Scene};

use srs_msgs::{Topic, TopicName};
use srs_recorder::schema::{def_of, schema_name};
use srs_recorder::writer::CDR_HEADER;
use srs_recorder::{RecordError, Recorder};
use std::collections::HashSet;
use std::io::{Seek, Write};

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

/// The scene channels of a recording, so that a recorded file looks like the live view: the
/// recorder hands it every sample and writes what it gives (each channel added on first use with
/// its schema, through `Recorder::add_extra_channel`).
#[derive(Default)]
pub struct SceneRecording {
    scene: Scene,
    added: HashSet<String>,
    outs: Vec<Out>,
}

impl SceneRecording {
    pub fn new() -> Self {
        Self::default()
    }

    /// One sample of the service `name` (its exact payload bytes), received at `now` (ns).
    pub fn sample(&mut self, name: TopicName, bytes: &[u8], now: u64) {
        let outs = self.scene.ingest(name, bytes, now);
        self.outs.extend(outs);
    }

    /// Writes what is due at `now` (ns, the log time of every message written).
    pub fn write<W: Write + Seek>(
        &mut self,
        rec: &mut Recorder<W>,
        now: u64,
    ) -> Result<(), RecordError> {
        let due = self.scene.tick(now);
        self.outs.extend(due);
        for o in self.outs.drain(..) {
            if self.added.insert(o.topic.clone()) {
                let schema = o.kind.schema();
                rec.add_extra_channel(
                    &o.topic,
                    o.kind.message_encoding(),
                    &schema.name,
                    &schema.encoding,
                    &schema.data,
                )?;
            }
            rec.record_extra(&o.topic, &o.data, now)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
