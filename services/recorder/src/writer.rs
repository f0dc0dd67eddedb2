//! The MCAP writer: one channel per service, every sample's exact bytes as little-endian CDR.

use crate::schema::{def_of, schema_name};
use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions, Writer};
use srs_msgs::{Topic, TopicName};
use std::collections::BTreeMap;
use std::collections::HashMap;
use std::io::{Seek, Write};

/// The XCDR1 little-endian encapsulation header put before every sample's raw bytes.
pub const CDR_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// Name of the metadata record `finish` writes with the per-channel counts and gaps.
pub const RECORDER_METADATA: &str = "srs.recorder";
/// A chunk is closed once this much log time has passed since its first message, ns.
pub const DEFAULT_FLUSH_INTERVAL_NS: u64 = 1_000_000_000;
/// A chunk is closed once it holds this many uncompressed bytes.
pub const DEFAULT_CHUNK_SIZE: u64 = 256 * 1024;

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("service {0:?} is not an srs topic (srs/<snake>/<topic> or srs/heartbeat)")]
    UnknownService(String),
    #[error("service {service}: a sample of {got} bytes, but {type_name} has {expected}")]
    WrongSize {
        service: String,
        type_name: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("writing the MCAP file: {0}")]
    Mcap(#[from] mcap::McapError),
}

/// Counters of one channel, for the heartbeat, the summary and the metadata record.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ChannelStats {
    pub service: String,
    pub messages: u64,
    pub bytes: u64,
    /// Seq jumps forward by more than one.
    pub gaps: u64,
    /// Messages missing in those jumps.
    pub lost: u64,
    /// Seq going back or repeating: a restarted publisher numbering afresh (not a loss).
    pub resets: u64,
    /// The last seq per publisher key (see `publisher_key`).
    last_seq: Vec<(u64, u64)>,
}

impl ChannelStats {
    pub fn new(service: impl Into<String>) -> Self {
        Self {
            service: service.into(),
            ..Self::default()
        }
    }

    /// Counts one sequence number of the publisher `key`.
    pub fn account(&mut self, key: u64, seq: u64) {
        let Some(at) = self.last_seq.iter().position(|&(k, _)| k == key) else {
            self.last_seq.push((key, seq));
            return;
        };
        let last = self.last_seq[at].1;
        if seq > last + 1 {
            self.gaps += 1;
            self.lost += seq - last - 1;
        } else if seq <= last {
            self.resets += 1;
        }
        self.last_seq[at].1 = seq;
    }
}

struct Channel {
    id: u16,
    topic: Topic,
    size: usize,
    type_name: &'static str,
    stats: ChannelStats,
}

/// Tuning of the writer.
#[derive(Debug, Clone, Copy)]
pub struct RecorderOptions {
    pub chunk_size: u64,
    pub flush_interval_ns: u64,
    pub compression: Option<Compression>,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        Self {
            chunk_size: DEFAULT_CHUNK_SIZE,
            flush_interval_ns: DEFAULT_FLUSH_INTERVAL_NS,
            compression: Some(Compression::Zstd),
        }
    }
}

/// Writes samples of srs services to an MCAP file.
///
/// Loss on a kill is bounded: mcap closes a chunk past `chunk_size` bytes, and this writer closes
/// it (`Writer::flush`, which also flushes `W`) once `flush_interval_ns` of log time has passed
/// since the open chunk's first message, on `record` or on `tick` (the shell calls it when idle).
pub struct Recorder<W: Write + Seek> {
    writer: Writer<W>,
    opts: RecorderOptions,
    schemas: HashMap<Topic, u16>,
    channels: HashMap<String, Channel>,
    order: Vec<String>,
    open_since: Option<u64>,
    buf: Vec<u8>,
    /// Channels that are not srs services (see `add_extra_channel`): topic → (id, last seq).
    extras: HashMap<String, (u16, u32)>,
}

impl<W: Write + Seek> Recorder<W> {
    pub fn new(w: W) -> Result<Self, RecordError> {
        Self::with_options(w, RecorderOptions::default())
    }

    pub fn with_options(w: W, opts: RecorderOptions) -> Result<Self, RecordError> {
        let writer = WriteOptions::new()
            .profile("ros2")
            .library(concat!("srs-recorder ", env!("CARGO_PKG_VERSION")))
            .compression(opts.compression)
            .compression_threads(0)
            .chunk_size(Some(opts.chunk_size))
            .create(w)?;
        Ok(Self {
            writer,
            opts,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            order: Vec::new(),
            open_since: None,
            buf: Vec::new(),
            extras: HashMap::new(),
        })
    }

    /// Adds the channel of a service (done by `record` on its first sample); returns its id.
    pub fn add_service(&mut self, service: &str) -> Result<u16, RecordError> {
        if let Some(c) = self.channels.get(service) {
            return Ok(c.id);
        }
        let name = TopicName::parse(service, 0)
            .ok()
            .filter(|n| n.service_name() == service)
            .ok_or_else(|| RecordError::UnknownService(service.to_owned()))?;
        let topic = name.topic;
        let def = def_of(topic);
        let schema = match self.schemas.get(&topic) {
            Some(&id) => id,
            None => {
                let id = self.writer.add_schema(
                    &schema_name(topic),
                    "ros2msg",
                    def.ros2msg().as_bytes(),
                )?;
                self.schemas.insert(topic, id);
                id
            }
        };
        let type_name = crate::type_name(topic);
        let mut meta = BTreeMap::new();
        meta.insert("type_name".to_owned(), type_name.to_owned());
        meta.insert(
            "layout_version".to_owned(),
            crate::layout_version(type_name),
        );
        meta.insert("size".to_owned(), def.cdr_size().to_string());
        meta.insert("topic".to_owned(), topic.as_str().to_owned());
        if !topic.is_global() {
            meta.insert("snake".to_owned(), name.snake.to_string());
        }
        let id = self.writer.add_channel(schema, service, "cdr", &meta)?;
        self.channels.insert(
            service.to_owned(),
            Channel {
                id,
                topic,
                size: def.cdr_size(),
                type_name,
                stats: ChannelStats::new(service.to_owned()),
            },
        );
        self.order.push(service.to_owned());
        Ok(id)
    }

    /// Writes one sample: `bytes` is the payload's exact fixed layout; `log_time` the receive
    /// time, `publish_time` the header's stamp, `seq` the header's seq (ns, ns, count).
    pub fn record(
        &mut self,
        service: &str,
        bytes: &[u8],
        log_time: u64,
        publish_time: u64,
        seq: u64,
    ) -> Result<(), RecordError> {
        let id = self.add_service(service)?;
        let ch = self.channels.get_mut(service).expect("added above");
        if bytes.len() != ch.size {
            return Err(RecordError::WrongSize {
                service: service.to_owned(),
                type_name: ch.type_name,
                expected: ch.size,
                got: bytes.len(),
            });
        }
        ch.stats.account(crate::publisher_key(ch.topic, bytes), seq);
        ch.stats.messages += 1;
        ch.stats.bytes += bytes.len() as u64;
        self.buf.clear();
        self.buf.extend_from_slice(&CDR_HEADER);
        self.buf.extend_from_slice(bytes);
        let header = MessageHeader {
            channel_id: id,
            sequence: seq as u32,
            log_time,
            publish_time,
        };
        self.tick(log_time)?;
        self.writer.write_to_known_channel(&header, &self.buf)?;
        self.open_since.get_or_insert(log_time);
        Ok(())
    }

    /// Adds a channel that is not an srs service, with its own message encoding and schema (the
    /// live view's scene, health and log channels: protobuf or JSON), once per topic; write to it
    /// with `record_extra`. Not in `stats` nor the `srs.recorder` record; its metadata marks it
    /// [`crate::DERIVED_KEY`], so replay leaves it out.
    pub fn add_extra_channel(
        &mut self,
        topic: &str,
        message_encoding: &str,
        schema_name: &str,
        schema_encoding: &str,
        schema: &[u8],
    ) -> Result<(), RecordError> {
        if self.extras.contains_key(topic) || self.channels.contains_key(topic) {
            return Ok(());
        }
        let schema = self
            .writer
            .add_schema(schema_name, schema_encoding, schema)?;
        let id = self.writer.add_channel(
            schema,
            topic,
            message_encoding,
            &BTreeMap::from([(crate::DERIVED_KEY.to_owned(), "true".to_owned())]),
        )?;
        self.extras.insert(topic.to_owned(), (id, 0));
        Ok(())
    }

    /// Writes one message of a channel `add_extra_channel` added (log and publish time `log_time`,
    /// sequence 1, 2, … per channel).
    pub fn record_extra(
        &mut self,
        topic: &str,
        data: &[u8],
        log_time: u64,
    ) -> Result<(), RecordError> {
        let (id, seq) = self
            .extras
            .get_mut(topic)
            .ok_or_else(|| RecordError::UnknownService(topic.to_owned()))?;
        *seq = seq.wrapping_add(1);
        let header = MessageHeader {
            channel_id: *id,
            sequence: *seq,
            log_time,
            publish_time: log_time,
        };
        self.tick(log_time)?;
        self.writer.write_to_known_channel(&header, data)?;
        self.open_since.get_or_insert(log_time);
        Ok(())
    }

    /// Closes the open chunk if its first message is `flush_interval_ns` old at `now` (log time).
    pub fn tick(&mut self, now: u64) -> Result<(), RecordError> {
        if let Some(since) = self.open_since
            && now.saturating_sub(since) >= self.opts.flush_interval_ns
        {
            self.flush()?;
        }
        Ok(())
    }

    /// Closes the open chunk and flushes the file: everything so far survives a kill.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.writer.flush()?;
        self.open_since = None;
        Ok(())
    }

    /// Per channel, in the order they appeared.
    pub fn stats(&self) -> Vec<ChannelStats> {
        self.order
            .iter()
            .map(|s| self.channels[s].stats.clone())
            .collect()
    }

    /// Writes a metadata record (e.g. the run's provenance).
    pub fn metadata(
        &mut self,
        name: &str,
        map: BTreeMap<String, String>,
    ) -> Result<(), RecordError> {
        self.writer.write_metadata(&Metadata {
            name: name.to_owned(),
            metadata: map,
        })?;
        Ok(())
    }

    /// Gives the file up after a failed write (a full disk): nothing more is written, no summary
    /// (mcap's writer refuses every write after a failure), and `W` is handed back as it is, so
    /// the file ends after its last good chunk (and perhaps part of the one that failed, where
    /// a reader stops).
    pub fn abandon(self) -> W {
        self.writer.into_inner()
    }

    /// Writes the `srs.recorder` metadata record (per channel `<service>.messages`, `.gaps`,
    /// `.lost`, `.resets`), then the summary section; returns the counters and the writer.
    pub fn finish(mut self) -> Result<(Vec<ChannelStats>, W), RecordError> {
        let stats = self.stats();
        let mut map = BTreeMap::new();
        map.insert("channels".to_owned(), stats.len().to_string());
        for s in &stats {
            map.insert(format!("{}.messages", s.service), s.messages.to_string());
            map.insert(format!("{}.gaps", s.service), s.gaps.to_string());
            map.insert(format!("{}.lost", s.service), s.lost.to_string());
            map.insert(format!("{}.resets", s.service), s.resets.to_string());
        }
        self.metadata(RECORDER_METADATA, map)?;
        self.writer.finish()?;
        Ok((stats, self.writer.into_inner()))
    }
}
