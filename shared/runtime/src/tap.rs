//! Type-erased taps on the srs services of a prefix: tools that watch every topic as it appears
//! (the recorder, the live view) subscribe to a service whose payload type they know only at run
//! time, and read each sample as its exact fixed-layout bytes.
//!
//! A tap is a plain subscriber: safe overflow, so a slow tap loses its own oldest samples and the
//! publishers never wait.

use crate::error::{OpenError, ReceiveError};
use crate::ports::{Sub, SubStats};
use iceoryx2::prelude::*;
use iceoryx2::service::static_config::messaging_pattern::MessagingPattern;
use srs_msgs::{Header, Message, TopicName};
use std::collections::BTreeSet;
use std::sync::mpsc::{Receiver, TrySendError, sync_channel};
use std::time::{Duration, Instant};

/// Listing the services of a prefix failed.
#[derive(Debug, thiserror::Error)]
#[error("listing the services of the prefix: {0:?}")]
pub struct ListError(pub iceoryx2::service::ServiceListError);

/// The srs publish-subscribe services that exist in the prefix of `cfg` (from `iox_config`);
/// services of other programs in the same prefix are left out.
pub fn discover(cfg: &Config) -> Result<BTreeSet<TopicName>, ListError> {
    let mut names = Vec::new();
    ipc::Service::list(cfg, |d| {
        if matches!(
            d.static_details.messaging_pattern(),
            MessagingPattern::PublishSubscribe(_)
        ) {
            names.push(d.static_details.name().as_str().to_owned());
        }
        CallbackProgression::Continue
    })
    .map_err(ListError)?;
    Ok(names
        .iter()
        .filter_map(|s| {
            TopicName::parse(s, 0)
                .ok()
                .filter(|n| n.service_name() == *s)
        })
        .collect())
}

/// One listing of the discovery thread: the services found, or why listing failed.
pub type Listing = Result<BTreeSet<TopicName>, String>;

/// Lists the prefix's services on a thread of its own, every `period` or 4 times as long as a
/// listing took (at most a fifth of a core), and sends each listing; the thread ends when the
/// receiver is dropped. A listing of many services takes milliseconds (over 100 ms for 64 snakes
/// in a debug build): on a tool's polling loop it would hold every sample back that long and
/// overflow the taps. A listing the loop has not taken yet is not queued behind: the next one
/// says the same and more.
pub fn spawn_discovery(cfg: Config, period: Duration) -> std::io::Result<Receiver<Listing>> {
    let (tx, rx) = sync_channel(1);
    std::thread::Builder::new()
        .name("discovery".into())
        .spawn(move || {
            loop {
                let t0 = Instant::now();
                let found = discover(&cfg).map_err(|e| e.to_string());
                if let Err(TrySendError::Disconnected(_)) = tx.try_send(found) {
                    return;
                }
                std::thread::sleep(period.max(4 * t0.elapsed()));
            }
        })?;
    Ok(rx)
}

/// The bytes of a payload: every payload is `#[repr(C)]` plain data whose padding is explicit
/// fields, so all of them are initialised and they are the whole wire form.
pub fn payload_bytes<M: Message>(m: &M) -> &[u8] {
    // SAFETY: see above; the slice borrows `m` and covers exactly its size.
    unsafe { core::slice::from_raw_parts((m as *const M).cast::<u8>(), size_of::<M>()) }
}

/// One subscribed service, its payload type erased.
pub trait Tap {
    fn name(&self) -> TopicName;
    /// Calls `f` with the bytes and header of every waiting sample, read in place; returns how
    /// many there were.
    fn drain(&mut self, f: &mut dyn FnMut(&[u8], &Header)) -> Result<u64, ReceiveError>;
    /// What this subscriber received and missed (per iceoryx2 publisher).
    fn stats(&self) -> SubStats;
}

struct Typed<M: Message> {
    sub: Sub<M>,
    name: TopicName,
}

impl<M: Message> Tap for Typed<M> {
    fn name(&self) -> TopicName {
        self.name
    }

    fn drain(&mut self, f: &mut dyn FnMut(&[u8], &Header)) -> Result<u64, ReceiveError> {
        let mut n = 0;
        while let Some(s) = self.sub.recv_ref()? {
            let m: &M = &s;
            f(payload_bytes(m), m.header());
            n += 1;
        }
        Ok(n)
    }

    fn stats(&self) -> SubStats {
        self.sub.stats()
    }
}

/// A tap on the service `name` of the node's prefix.
pub fn open_tap(node: &Node<ipc::Service>, name: TopicName) -> Result<Box<dyn Tap>, OpenError> {
    fn open<M: Message>(
        node: &Node<ipc::Service>,
        name: TopicName,
    ) -> Result<Box<dyn Tap>, OpenError> {
        Ok(Box::new(Typed::<M> {
            sub: Sub::open_tap(node, name.snake)?,
            name,
        }))
    }
    srs_msgs::with_payload!(name.topic, M => open::<M>(node, name))
}
