//! Reading a recording back, whole or cut short (`srs info`).

use crate::writer::{CDR_HEADER, ChannelStats, RECORDER_METADATA};
use mcap::read::Options;
use mcap::records::Record;
use std::collections::{BTreeMap, HashMap};

pub(crate) const MAGIC_LEN: usize = 8;

/// One channel as read from a file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ChannelInfo {
    pub topic: String,
    pub type_name: String,
    pub layout_version: String,
    /// Messages read, bytes of their payloads (the CDR header not counted), seq gaps among them.
    pub stats: ChannelStats,
    pub first_log_ns: u64,
    pub last_log_ns: u64,
}

/// What a file holds, as far as it could be read.
#[derive(Debug, Clone, Default)]
pub struct FileInfo {
    /// By topic (service) name.
    pub channels: BTreeMap<String, ChannelInfo>,
    /// Every metadata record by name (the `srs.recorder` one among them after a clean stop).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    pub start_ns: u64,
    pub end_ns: u64,
    /// Where reading stopped before the end of the file, and why (a cut or corrupt file).
    pub stopped: Option<(u64, String)>,
    /// The data section ended and the file carries a summary (a clean stop).
    pub complete: bool,
}

impl FileInfo {
    pub fn duration_s(&self) -> f64 {
        self.end_ns.saturating_sub(self.start_ns) as f64 * 1e-9
    }
    /// The recorder's own counters (`srs.recorder`), if the file was finished.
    pub fn recorder(&self) -> Option<&BTreeMap<String, String>> {
        self.metadata.get(RECORDER_METADATA)
    }
}

/// The length of the prefix of `buf` made of complete top-level records, and, if shorter than
/// `buf`, why the next one is not.
fn complete_prefix(buf: &[u8]) -> (usize, Option<String>) {
    walk_records(buf, &mut |_, _, _| {})
}

/// Walks the complete top-level records after the leading magic, calling `f(offset, op, body)`
/// for each (the footer included); returns what [`complete_prefix`] does. `buf` must start
/// with the magic.
pub(crate) fn walk_records<'a>(
    buf: &'a [u8],
    f: &mut dyn FnMut(usize, u8, &'a [u8]),
) -> (usize, Option<String>) {
    let mut at = MAGIC_LEN;
    loop {
        let rest = &buf[at.min(buf.len())..];
        if rest == mcap::MAGIC {
            return (buf.len(), None);
        }
        if rest.is_empty() {
            return (at, Some("the file ends before the footer".into()));
        }
        if rest.len() < 9 {
            return (at, Some("a record header is cut".into()));
        }
        let op = rest[0];
        let len = u64::from_le_bytes(rest[1..9].try_into().expect("8 bytes"));
        if len > (rest.len() - 9) as u64 {
            return (
                at,
                Some(format!(
                    "record op 0x{op:02x} claims {len} bytes, {} remain (an unclosed chunk?)",
                    rest.len() - 9
                )),
            );
        }
        f(at, op, &rest[9..9 + len as usize]);
        at += 9 + len as usize;
        if op == mcap::records::op::FOOTER {
            let tail = &buf[at..];
            return if tail == mcap::MAGIC {
                (buf.len(), None)
            } else if mcap::MAGIC.starts_with(tail) {
                (at, Some("the closing magic is cut".into()))
            } else {
                (at, Some("bytes after the footer".into()))
            };
        }
    }
}

/// Reads a file: every message of the complete records (for a cut file, of its closed chunks),
/// the channels and the metadata records.
pub fn inspect(buf: &[u8]) -> Result<FileInfo, mcap::McapError> {
    if buf.len() < MAGIC_LEN || &buf[..MAGIC_LEN] != mcap::MAGIC {
        return Err(mcap::McapError::BadMagic);
    }
    let mut info = FileInfo::default();
    let (end, why) = complete_prefix(buf);
    let prefix = &buf[..end];
    if let Some(why) = why {
        info.stopped = Some((end as u64, why));
    }
    for rec in mcap::read::LinearReader::new_with_options(prefix, Options::IgnoreEndMagic.into())? {
        match rec {
            Ok(Record::Metadata(m)) => {
                info.metadata.insert(m.name, m.metadata);
            }
            Ok(Record::Footer(_)) => info.complete = true,
            Ok(_) => {}
            Err(e) => {
                info.stopped.get_or_insert((end as u64, e.to_string()));
                break;
            }
        }
    }
    let mut first = true;
    // Not mcap's MessageStream: it allocates what a corrupt chunk claims, and aborts.
    let mut declared: HashMap<u16, mcap::records::Channel> = HashMap::new();
    let mut bad = None;
    let mut on_record = |_at: usize, r: Record<'_>| {
        let (header, data) = match r {
            Record::Channel(c) => {
                declared.entry(c.id).or_insert(c);
                return;
            }
            Record::Message { header, data } => (header, data),
            _ => return,
        };
        let Some(channel) = declared.get(&header.channel_id) else {
            return;
        };
        let ch = info
            .channels
            .entry(channel.topic.clone())
            .or_insert_with(|| {
                let meta = &channel.metadata;
                ChannelInfo {
                    topic: channel.topic.clone(),
                    type_name: meta.get("type_name").cloned().unwrap_or_default(),
                    layout_version: meta.get("layout_version").cloned().unwrap_or_default(),
                    stats: ChannelStats::new(channel.topic.clone()),
                    first_log_ns: header.log_time,
                    last_log_ns: header.log_time,
                }
            });
        let key = srs_msgs::TopicName::parse(&channel.topic, 0).map_or(0, |n| {
            crate::publisher_key(n.topic, data.get(CDR_HEADER.len()..).unwrap_or_default())
        });
        ch.stats.account(key, u64::from(header.sequence));
        ch.stats.messages += 1;
        ch.stats.bytes += data.len().saturating_sub(CDR_HEADER.len()) as u64;
        ch.first_log_ns = ch.first_log_ns.min(header.log_time);
        ch.last_log_ns = ch.last_log_ns.max(header.log_time);
        if first {
            info.start_ns = header.log_time;
            info.end_ns = header.log_time;
            first = false;
        }
        info.start_ns = info.start_ns.min(header.log_time);
        info.end_ns = info.end_ns.max(header.log_time);
    };
    crate::replay::each_record(prefix, &mut on_record, &mut |at, why| {
        bad.get_or_insert((at as u64, why));
    });
    if let Some((at, why)) = bad {
        info.stopped.get_or_insert((at, why));
    }
    Ok(info)
}

#[cfg(test)]
pub(crate) mod tests;
