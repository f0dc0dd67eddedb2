//! Reading a recording for replay (`srs replay`): every sample of the channels this build can
//! publish, in log-time order, validated against this build's layouts; the filters of the command
//! line; the pacing plan. Pure: the engine that publishes is in deploy/harness.
//!
//! What cannot be replayed is reported, never a panic: a channel whose type name or layout
//! version is not this build's (a file from a newer version) or whose message size is not the
//! payload's is skipped with a [`Problem`] naming the channel and the byte offset of the record
//! that declared it, and the others replay; a corrupt chunk is skipped the same way; a cut or
//! corrupt file is read up to the last complete record ([`crate::read::inspect`]'s prefix), and
//! `stopped` says where and why it stops.

use crate::read::{MAGIC_LEN, walk_records};
use crate::schema::def_of;
use crate::writer::CDR_HEADER;
use mcap::records::{Record, op};
use srs_msgs::{Topic, TopicName};
use std::collections::BTreeMap;
use std::fmt;

/// The largest uncompressed chunk read: mcap allocates what the chunk header claims, so a
/// corrupt header would abort the process (the recorder closes chunks at 256 KiB).
pub const MAX_CHUNK: u64 = 64 << 20;

/// A channel that replays: its MCAP id and the srs service.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Track {
    pub id: u16,
    pub name: TopicName,
    /// Messages of it in the file.
    pub messages: u64,
}

/// One recorded sample: the payload's exact bytes (the CDR header taken off).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Sample {
    pub name: TopicName,
    pub log_ns: u64,
    pub publish_ns: u64,
    pub bytes: Vec<u8>,
}

/// Something in the file that does not replay.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problem {
    /// The channel (id, MCAP topic), when it is about one.
    pub channel: Option<(u16, String)>,
    /// File offset of the record concerned (for what lies in a chunk: the chunk's).
    pub offset: u64,
    pub what: String,
    /// Messages skipped because of it.
    pub skipped: u64,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.channel {
            Some((id, topic)) => write!(f, "channel {id} ({topic}) at byte {}: ", self.offset)?,
            None => write!(f, "at byte {}: ", self.offset)?,
        }
        write!(f, "{}", self.what)?;
        if self.skipped > 0 {
            write!(f, " ({} messages skipped)", self.skipped)?;
        }
        Ok(())
    }
}

/// What replays of a file.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// The channels that replay, by MCAP id.
    pub tracks: BTreeMap<u16, Track>,
    /// Their samples in log-time order (file order among equal times).
    pub samples: Vec<Sample>,
    /// Channels and records skipped, in file order.
    pub problems: Vec<Problem>,
    /// The topics of derived channels (scene, health, log), left out.
    pub derived: Vec<String>,
    /// Where the file stops being readable before its end, and why.
    pub stopped: Option<(u64, String)>,
    /// First log time of any message of the file (the origin of `--start`/`--end`), ns.
    pub start_ns: u64,
}

/// A channel as declared, and whether it replays.
enum Declared {
    Ok(TopicName),
    /// Skipped: the index of its problem.
    Bad(usize),
    /// Left out without a problem: drawn from the srs channels (the live view's scene, health
    /// and log), so whatever watches the replay draws it again.
    Derived,
}

/// Checks a channel record against this build: an srs service, cdr, and the type name and
/// payload size this build has for its topic.
fn check_channel(c: &mcap::records::Channel) -> Result<TopicName, String> {
    let name = TopicName::parse(&c.topic, 0)
        .ok()
        .filter(|n| n.service_name() == c.topic)
        .ok_or_else(|| "not an srs service (srs/<snake>/<topic> or srs/heartbeat)".to_owned())?;
    if c.message_encoding != "cdr" {
        return Err(format!(
            "message encoding {:?}, expected \"cdr\"",
            c.message_encoding
        ));
    }
    let want = crate::type_name(name.topic);
    let got = c.metadata.get("type_name").map(String::as_str);
    let version = c.metadata.get("layout_version").map(String::as_str);
    if got != Some(want) || version != Some(crate::layout_version(want).as_str()) {
        return Err(format!(
            "type {} layout version {}: this build has {want} (layout version {}); a file of \
             another version of the station",
            got.unwrap_or("(none)"),
            version.unwrap_or("(none)"),
            crate::layout_version(want)
        ));
    }
    let size = def_of(name.topic).cdr_size();
    if let Some(s) = c.metadata.get("size")
        && s.parse::<usize>().ok() != Some(size)
    {
        return Err(format!("size {s}: this build's {want} has {size} bytes"));
    }
    Ok(name)
}

struct Reader {
    rec: Recording,
    declared: BTreeMap<u16, Declared>,
    /// Per channel with bad messages: the index of its problem.
    bad_size: BTreeMap<u16, usize>,
    first: bool,
}

impl Reader {
    fn problem(&mut self, channel: Option<(u16, String)>, offset: usize, what: String) -> usize {
        self.rec.problems.push(Problem {
            channel,
            offset: offset as u64,
            what,
            skipped: 0,
        });
        self.rec.problems.len() - 1
    }

    fn record(&mut self, offset: usize, r: Record<'_>) {
        match r {
            Record::Channel(c) => {
                if self.declared.contains_key(&c.id) {
                    return; // repeated (in a later chunk, or the summary)
                }
                let d = if c.metadata.contains_key(crate::DERIVED_KEY) {
                    self.rec.derived.push(c.topic.clone());
                    Declared::Derived
                } else {
                    match check_channel(&c) {
                        Ok(name) => {
                            self.rec.tracks.insert(
                                c.id,
                                Track {
                                    id: c.id,
                                    name,
                                    messages: 0,
                                },
                            );
                            Declared::Ok(name)
                        }
                        Err(why) => Declared::Bad(self.problem(Some((c.id, c.topic)), offset, why)),
                    }
                };
                self.declared.insert(c.id, d);
            }
            Record::Message { header, data } => {
                if self.first {
                    self.rec.start_ns = header.log_time;
                    self.first = false;
                }
                self.rec.start_ns = self.rec.start_ns.min(header.log_time);
                let id = header.channel_id;
                let name = match self.declared.get(&id) {
                    Some(Declared::Ok(n)) => *n,
                    Some(Declared::Bad(p)) => {
                        self.rec.problems[*p].skipped += 1;
                        return;
                    }
                    Some(Declared::Derived) => return,
                    None => {
                        let p = self.problem(
                            Some((id, "?".into())),
                            offset,
                            "messages of a channel never declared".into(),
                        );
                        self.declared.insert(id, Declared::Bad(p));
                        self.rec.problems[p].skipped += 1;
                        return;
                    }
                };
                let size = def_of(name.topic).cdr_size();
                let body = data.strip_prefix(&CDR_HEADER[..]);
                match body {
                    Some(b) if b.len() == size => {
                        if let Some(t) = self.rec.tracks.get_mut(&id) {
                            t.messages += 1;
                        }
                        self.rec.samples.push(Sample {
                            name,
                            log_ns: header.log_time,
                            publish_ns: header.publish_time,
                            bytes: b.to_vec(),
                        });
                    }
                    _ => {
                        let p = match self.bad_size.get(&id) {
                            Some(&p) => p,
                            None => {
                                let what = format!(
                                    "a message of {} bytes, expected the CDR header and {size} \
                                     bytes of {}",
                                    data.len(),
                                    crate::type_name(name.topic)
                                );
                                let p = self.problem(Some((id, name.service_name())), offset, what);
                                self.bad_size.insert(id, p);
                                p
                            }
                        };
                        self.rec.problems[p].skipped += 1;
                    }
                }
            }
            _ => {}
        }
    }
}

/// Calls `f` with every record inside the chunk record `chunk` (opcode and length included),
/// none longer than `limit` (mcap's reader would allocate whatever a corrupt length claims).
fn each_in_chunk(
    chunk: &[u8],
    limit: usize,
    f: &mut dyn FnMut(Record<'_>),
) -> Result<(), mcap::McapError> {
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut rd = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(limit),
    );
    let mut src = chunk;
    while let Some(ev) = rd.next_event() {
        match ev? {
            LinearReadEvent::ReadRequest(need) => {
                let k = need.min(src.len());
                rd.insert(k).copy_from_slice(&src[..k]);
                rd.notify_read(k);
                src = &src[k..];
            }
            LinearReadEvent::Record { data, opcode } => f(mcap::parse_record(opcode, data)?),
        }
    }
    Ok(())
}

/// Calls `f` with every record of the data section of `buf` (an MCAP file, whole or cut), the
/// records inside chunks included, each with the file offset of the top-level record holding
/// it, and `bad` with the offset and reason of a record or chunk that cannot be read (skipped).
/// Returns where the complete records end and, if before the end of `buf`, why. No length in
/// the file is trusted beyond what `buf` holds ([`MAX_CHUNK`] for a chunk's records): mcap's
/// own message stream allocates what a corrupt chunk claims, and aborts.
pub fn each_record(
    buf: &[u8],
    f: &mut dyn FnMut(usize, Record<'_>),
    bad: &mut dyn FnMut(usize, String),
) -> (usize, Option<String>) {
    if buf.len() < MAGIC_LEN || &buf[..MAGIC_LEN] != mcap::MAGIC {
        return (0, Some("no MCAP magic".into()));
    }
    let mut top = Vec::new();
    let (end, why) = walk_records(buf, &mut |at, op, body| top.push((at, op, body)));
    for (at, op, body) in top {
        if op == op::DATA_END || op == op::FOOTER {
            break; // the summary repeats what the data section said
        }
        match mcap::parse_record(op, body) {
            Ok(Record::Chunk { header, .. }) if header.uncompressed_size > MAX_CHUNK => bad(
                at,
                format!(
                    "a chunk claims {} bytes uncompressed (more than {MAX_CHUNK}), skipped",
                    header.uncompressed_size
                ),
            ),
            Ok(Record::Chunk { header, .. }) => {
                let limit = header.uncompressed_size as usize;
                let mut n = 0usize;
                let whole = &buf[at..at + 9 + body.len()];
                let res = each_in_chunk(whole, limit, &mut |x| {
                    f(at, x);
                    n += 1;
                });
                if let Err(e) = res {
                    bad(
                        at,
                        format!("a corrupt chunk, skipped after {n} records: {e}"),
                    );
                }
            }
            Ok(x) => f(at, x),
            Err(e) => bad(at, format!("a corrupt record (op 0x{op:02x}): {e}")),
        }
    }
    (end, why)
}

/// Reads what replays of `buf` (a whole or cut MCAP file); an error only when it is no MCAP
/// file at all (no magic).
pub fn open(buf: &[u8]) -> Result<Recording, mcap::McapError> {
    if buf.len() < MAGIC_LEN || &buf[..MAGIC_LEN] != mcap::MAGIC {
        return Err(mcap::McapError::BadMagic);
    }
    let mut r = Reader {
        rec: Recording::default(),
        declared: BTreeMap::new(),
        bad_size: BTreeMap::new(),
        first: true,
    };
    let mut bad = Vec::new();
    let (end, why) = each_record(buf, &mut |at, x| r.record(at, x), &mut |at, why| {
        bad.push((at, why))
    });
    for (at, why) in bad {
        r.problem(None, at, why);
    }
    r.rec.problems.sort_by_key(|p| p.offset);
    if let Some(why) = why {
        r.rec.stopped = Some((end as u64, why));
    }
    // Stable: file order among equal log times.
    r.rec.samples.sort_by_key(|s| s.log_ns);
    Ok(r.rec)
}

/// What of a recording to replay (`--start`, `--end`, `--topics`, `--snakes`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Filter {
    /// Seconds from the file's first log time.
    pub start_s: Option<f64>,
    pub end_s: Option<f64>,
    /// Empty: every topic but the heartbeat (recorded heartbeats name processes that are gone:
    /// a supervisor or `srs ps` would take them for live roles); ask for it by name.
    pub topics: Vec<Topic>,
    /// Empty: every snake (the global topics always).
    pub snakes: Vec<u16>,
}

impl Filter {
    /// Whether a sample passes, given the file's first log time.
    pub fn accepts(&self, s: &Sample, start_ns: u64) -> bool {
        let t = s.log_ns.saturating_sub(start_ns) as f64 * 1e-9;
        let topic_ok = if self.topics.is_empty() {
            s.name.topic != Topic::Heartbeat
        } else {
            self.topics.contains(&s.name.topic)
        };
        topic_ok
            && (s.name.topic.is_global()
                || self.snakes.is_empty()
                || self.snakes.contains(&s.name.snake))
            && self.start_s.is_none_or(|a| t >= a)
            && self.end_s.is_none_or(|b| t <= b)
    }

    /// The samples of `rec` that pass, in order.
    pub fn select<'a>(&self, rec: &'a Recording) -> Vec<&'a Sample> {
        rec.samples
            .iter()
            .filter(|s| self.accepts(s, rec.start_ns))
            .collect()
    }
}

/// When sample at `log_ns` is due, in ns after the first selected one (at `first_log_ns`), at
/// `speed` times real time; `None` at speed 0 (as fast as the subscribers take them) or for a
/// speed that is not a positive finite number.
pub fn due_after_ns(first_log_ns: u64, log_ns: u64, speed: f64) -> Option<u64> {
    if !(speed.is_finite() && speed > 0.0) {
        return None;
    }
    let d = log_ns.saturating_sub(first_log_ns) as f64 / speed;
    Some(if d >= u64::MAX as f64 {
        u64::MAX
    } else {
        d as u64
    })
}

/// The byte offset of a header field (`header.seq`) in a topic's payload.
fn header_offset(topic: Topic, field: &str) -> Option<usize> {
    def_of(topic)
        .leaves()
        .into_iter()
        .find(|(p, _, _)| p == field)
        .map(|(_, o, _)| o)
}

/// The byte offset of `header.seq` in every payload (the header comes first).
pub fn seq_offset(topic: Topic) -> Option<usize> {
    header_offset(topic, "header.seq")
}

fn header_u64(topic: Topic, field: &str, bytes: &[u8]) -> u64 {
    header_offset(topic, field)
        .and_then(|o| bytes.get(o..o + 8))
        .map_or(0, |b| u64::from_le_bytes(b.try_into().unwrap_or_default()))
}

/// The header seq of a payload's bytes (0 if they are too short).
pub fn seq_of(topic: Topic, bytes: &[u8]) -> u64 {
    header_u64(topic, "header.seq", bytes)
}

/// The header stamp of a payload's bytes, ns (0 if they are too short).
pub fn stamp_of(topic: Topic, bytes: &[u8]) -> u64 {
    header_u64(topic, "header.stamp_ns", bytes)
}

/// Adds `add` to the header seq in `bytes` (for `--loop`: each pass numbers on upward, so a
/// subscriber counts no gap and no reset).
pub fn add_to_seq(topic: Topic, bytes: &mut [u8], add: u64) {
    if let Some(o) = seq_offset(topic)
        && let Some(b) = bytes.get_mut(o..o + 8)
    {
        let seq = u64::from_le_bytes((&*b).try_into().unwrap_or_default());
        b.copy_from_slice(&seq.wrapping_add(add).to_le_bytes());
    }
}

mod order;
pub use order::{CAUSAL_WINDOW_NS, PASS_GAP_NS, causal_order};

#[cfg(test)]
mod tests;
