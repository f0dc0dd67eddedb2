//! Type-erased publishers of recorded samples (`srs replay`): a publisher on the service of a
//! `TopicName` that sends a payload's exact bytes, its header (snake, seq, stamp, origin) as
//! recorded, and wakes the topic's event service so that roles in `--wait event` see it, as
//! [`crate::Pub`] does. Normal roles keep sending through `Pub`, which stamps the header itself.

use crate::error::{OpenError, SendError};
use crate::ports::{open_event, open_pubsub};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use srs_msgs::{Message, TopicName};

/// A recorded sample could not be published.
#[derive(Debug, thiserror::Error)]
pub enum RawSendError {
    #[error("{service}: a sample of {got} bytes, but its payload has {expected}")]
    WrongSize {
        service: String,
        expected: usize,
        got: usize,
    },
    #[error(transparent)]
    Send(#[from] SendError),
}

/// A publisher of exact payload bytes on one service, its payload type erased.
pub trait RawPub {
    fn name(&self) -> TopicName;
    /// Publishes `bytes` (exactly the payload's size) as they are, then notifies the event
    /// service of the topic.
    fn send(&mut self, bytes: &[u8]) -> Result<(), RawSendError> {
        self.send_quiet(bytes)?;
        self.notify()
    }
    /// Publishes without waking anyone: a subscriber in `--wait event` sees the sample on its
    /// next wake-up. Several samples sent so, then notified, reach it together (as the samples of
    /// one tick of a source do).
    fn send_quiet(&mut self, bytes: &[u8]) -> Result<(), RawSendError>;
    /// Wakes the topic's event subscribers.
    fn notify(&mut self) -> Result<(), RawSendError>;
    /// Subscribers connected to the service now (this publisher's own view).
    fn subscribers(&self) -> usize;
}

struct Typed<M: Message> {
    publisher: Publisher<ipc::Service, M, ()>,
    notifier: Notifier<ipc::Service>,
    service: PubSubFactory<ipc::Service, M, ()>,
    name: TopicName,
}

impl<M: Message> RawPub for Typed<M> {
    fn name(&self) -> TopicName {
        self.name
    }

    fn send_quiet(&mut self, bytes: &[u8]) -> Result<(), RawSendError> {
        if bytes.len() != size_of::<M>() {
            return Err(RawSendError::WrongSize {
                service: self.name.service_name(),
                expected: size_of::<M>(),
                got: bytes.len(),
            });
        }
        let topic = M::TOPIC;
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|cause| SendError::Loan { topic, cause })?;
        let mut sample = sample.write_payload(M::zeroed());
        // SAFETY: `bytes` is exactly `size_of::<M>()` long and the sample holds one `M`; every
        // payload is `#[repr(C)]` of integers and floats only (enums and flags are stored as u8
        // codes; the recorder's schema tests pin each field's offset and primitive type and that
        // they cover the whole size), so any bytes are a valid `M`.
        unsafe {
            core::ptr::copy_nonoverlapping(
                bytes.as_ptr(),
                (sample.payload_mut() as *mut M).cast::<u8>(),
                bytes.len(),
            );
        }
        sample
            .send()
            .map_err(|cause| SendError::Send { topic, cause })?;
        Ok(())
    }

    fn notify(&mut self) -> Result<(), RawSendError> {
        let topic = M::TOPIC;
        self.notifier
            .notify()
            .map_err(|cause| SendError::Notify { topic, cause })?;
        Ok(())
    }

    fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }
}

/// A raw publisher on the service `name` of the node's prefix.
pub fn open_raw_pub(
    node: &Node<ipc::Service>,
    name: TopicName,
) -> Result<Box<dyn RawPub>, OpenError> {
    fn open<M: Message>(
        node: &Node<ipc::Service>,
        name: TopicName,
    ) -> Result<Box<dyn RawPub>, OpenError> {
        let service = open_pubsub::<M>(node, name.snake)?;
        let publisher = service.publisher_builder().create().map_err(|e| {
            OpenError::iceoryx(
                format!("creating a publisher on {}", name.service_name()),
                e,
            )
        })?;
        let ev = open_event(node, M::TOPIC, name.snake)?;
        let notifier = ev.notifier_builder().create().map_err(|e| {
            OpenError::iceoryx(
                format!("creating a notifier on {}", M::TOPIC.event_name(name.snake)),
                e,
            )
        })?;
        Ok(Box::new(Typed::<M> {
            publisher,
            notifier,
            service,
            name,
        }))
    }
    srs_msgs::with_payload!(name.topic, M => open::<M>(node, name))
}

/// How many publishers the service `name` has in the node's prefix now (0 when it does not
/// exist yet: opening it creates it, with the QoS every port shares). A caller that asks before
/// making its own publisher learns whether someone else already produces the topic.
pub fn live_publishers(node: &Node<ipc::Service>, name: TopicName) -> Result<usize, OpenError> {
    fn count<M: Message>(node: &Node<ipc::Service>, snake: u16) -> Result<usize, OpenError> {
        Ok(open_pubsub::<M>(node, snake)?
            .dynamic_config()
            .number_of_publishers())
    }
    srs_msgs::with_payload!(name.topic, M => count::<M>(node, name.snake))
}
