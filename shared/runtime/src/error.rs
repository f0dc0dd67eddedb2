//! Typed errors of the ports: what was being opened, sent or received, and iceoryx2's own error,
//! so that a caller can tell a file limit from a type mismatch (`docs/architecture.md`, "Errors
//! of the runtime").
//!
//! Each message names the service or topic and ends with iceoryx2's error (its `Display` names
//! the type and the case, e.g. `PublishSubscribeOpenOrCreateError::OpenError(IncompatibleTypes)`),
//! so printing the error alone tells the whole story; the iceoryx2 error is a field to match on
//! rather than a `source()`, which would print it twice in a chain.

use crate::prefix::PrefixError;
use core::fmt;
use iceoryx2::node::NodeCreationFailure;
use iceoryx2::port::listener::ListenerCreateError;
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::{LoanError, ReceiveError as IoxReceiveError, SendError as IoxSendError};
use iceoryx2::prelude::SemanticStringError;
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::service_name::ServiceNameError;
use srs_msgs::Topic;

/// iceoryx2's error from creating a node, opening a service or creating a port on it.
#[derive(Debug, thiserror::Error)]
pub enum IoxOpenError {
    #[error(transparent)]
    Node(#[from] NodeCreationFailure),
    #[error(transparent)]
    PubSub(#[from] PublishSubscribeOpenOrCreateError),
    #[error(transparent)]
    Event(#[from] EventOpenOrCreateError),
    #[error(transparent)]
    Publisher(#[from] PublisherCreateError),
    #[error(transparent)]
    Subscriber(#[from] SubscriberCreateError),
    #[error(transparent)]
    Notifier(#[from] NotifierCreateError),
    #[error(transparent)]
    Listener(#[from] ListenerCreateError),
}

/// How many files this process has open, against its limit (`RLIMIT_NOFILE`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FileUse {
    /// Descriptors open; `None` when even listing them failed for want of one.
    pub open: Option<u64>,
    /// The soft limit (`ulimit -n`).
    pub limit: u64,
    /// The hard limit.
    pub hard_limit: u64,
}

impl fmt::Display for FileUse {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.open {
            Some(n) => write!(
                f,
                "this process has {n} files open of its limit of {} (`ulimit -n`, hard limit {})",
                self.limit, self.hard_limit
            ),
            None => write!(
                f,
                "this process has used all {} files it may open (`ulimit -n`, hard limit {})",
                self.limit, self.hard_limit
            ),
        }
    }
}

/// A prefix, node, service or port could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// The prefix breaks one of the runtime's own rules.
    #[error(transparent)]
    Prefix(#[from] PrefixError),
    /// iceoryx2 refuses the prefix as a file name.
    #[error("prefix {prefix:?} is not allowed: iceoryx2 refuses it ({cause:?})")]
    PrefixName {
        prefix: String,
        cause: SemanticStringError,
    },
    /// iceoryx2 refuses the name of a node.
    #[error("bad node name {name:?}: {cause:?}")]
    NodeName {
        name: String,
        cause: SemanticStringError,
    },
    /// iceoryx2 refuses the name of a service.
    #[error("bad service name {name:?}: {cause:?}")]
    ServiceName {
        name: String,
        cause: ServiceNameError,
    },
    /// iceoryx2 refused to create the node, open the service or create the port, e.g. for a
    /// type or QoS mismatch with the ports already there, or too many ports.
    #[error("{action}: {cause}")]
    Iceoryx {
        /// What was being done: `creating iceoryx2 node …`, `opening service srs/0/state as
        /// srs::SnakeState/v1 (… bytes)`, `creating a publisher on srs/0/state`, …
        action: String,
        cause: IoxOpenError,
    },
    /// The service exists with settings other than the station's (another program created it
    /// first, or a build with other payloads): what falls short and who holds it, then
    /// iceoryx2's error.
    #[error("{action}: {found}: {cause}")]
    Incompatible {
        action: String,
        found: Box<crate::services::Incompatible>,
        cause: IoxOpenError,
    },
    /// The details of an existing service could not be read.
    #[error("reading the details of service {service}: {cause}")]
    Details {
        service: String,
        cause: iceoryx2::service::ServiceDetailsError,
    },
    /// The same, while this process is at (or next to) its limit of open files, the likely
    /// reason when iceoryx2 says only `InternalFailure`: every service and port holds
    /// descriptors (a relay for a thousand snakes holds about twenty thousand).
    #[error("{action}; {usage}: {cause}")]
    FileLimit {
        action: String,
        usage: FileUse,
        cause: IoxOpenError,
    },
}

impl OpenError {
    /// An iceoryx2 failure while doing `action`: [`OpenError::FileLimit`] when the process is
    /// at its limit of open files, else [`OpenError::Iceoryx`].
    pub(crate) fn iceoryx(action: String, cause: impl Into<IoxOpenError>) -> Self {
        let cause = cause.into();
        match file_use() {
            Some(usage) => OpenError::FileLimit {
                action,
                usage,
                cause,
            },
            None => OpenError::Iceoryx { action, cause },
        }
    }

    /// iceoryx2 refused to open an existing service: [`OpenError::Incompatible`] when its
    /// settings explain why (`found`), else as [`OpenError::iceoryx`].
    pub(crate) fn refused(
        action: String,
        found: Option<crate::services::Incompatible>,
        cause: impl Into<IoxOpenError>,
    ) -> Self {
        match found {
            Some(found) => OpenError::Incompatible {
                action,
                found: Box::new(found),
                cause: cause.into(),
            },
            None => OpenError::iceoryx(action, cause),
        }
    }

    /// iceoryx2's error, if iceoryx2 refused.
    pub fn iceoryx_error(&self) -> Option<&IoxOpenError> {
        match self {
            OpenError::Iceoryx { cause, .. }
            | OpenError::FileLimit { cause, .. }
            | OpenError::Incompatible { cause, .. } => Some(cause),
            _ => None,
        }
    }
}

/// The file use of this process when it is within 64 descriptors of its limit, else `None`
/// (also when the limit cannot be read).
fn file_use() -> Option<FileUse> {
    // At the limit, listing the descriptors needs one more and fails with EMFILE itself.
    let open = match std::fs::read_dir("/proc/self/fd") {
        Ok(d) => Some(d.count() as u64),
        Err(e) if e.raw_os_error() == Some(libc::EMFILE) => None,
        Err(_) => return None,
    };
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes into the struct we own.
    if unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) } != 0 {
        return None;
    }
    match open {
        Some(n) if n + 64 < lim.rlim_cur => None,
        _ => Some(FileUse {
            open,
            limit: lim.rlim_cur,
            hard_limit: lim.rlim_max,
        }),
    }
}

/// A message could not be published.
#[derive(Debug, thiserror::Error)]
pub enum SendError {
    /// No sample to write into: every sample of the publisher is held by slow subscribers, or
    /// the segment is exhausted.
    #[error("loaning a sample on {topic}: {cause:?}")]
    Loan { topic: Topic, cause: LoanError },
    #[error("sending on {topic}: {cause:?}")]
    Send { topic: Topic, cause: IoxSendError },
    /// Sent, but the event that wakes subscribers in event mode failed.
    #[error("notifying {topic}: {cause:?}")]
    Notify {
        topic: Topic,
        cause: NotifierNotifyError,
    },
}

/// A sample could not be received.
#[derive(Debug, thiserror::Error)]
#[error("receiving on {topic}: {cause:?}")]
pub struct ReceiveError {
    pub topic: Topic,
    pub cause: IoxReceiveError,
}
