//! One error enum per operation: opening a domain, taking a domain's role, opening a port,
//! sending, receiving.
//!
//! The errors of the per-cycle operations ([`SendError`], [`ReceiveError`]) hold only `Copy`
//! values, so that reporting them allocates nothing. The iceoryx2 error is each variant's
//! source, not repeated in its message.

use iceoryx2::node::{NodeCreationFailure, NodeListFailure};
use iceoryx2::port::listener::{ListenerCreateError, ListenerWaitError};
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::update_connections::ConnectionFailure;
use iceoryx2::port::{LoanError, ReceiveError as IoxReceiveError, SendError as IoxSendError};
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use shared_types::service::{DomainError, Service};

use crate::role::Role;

/// Why [`crate::Domain::open`] failed.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    #[error(transparent)]
    Domain(#[from] DomainError),
    #[error("iceoryx2 rejects the resource prefix {prefix:?} of domain {domain:?}")]
    Prefix { domain: String, prefix: String },
    #[error("iceoryx2 rejects the node name {0:?}")]
    NodeName(String),
    #[error("cannot create the iceoryx2 node of domain {domain:?}")]
    Node {
        domain: String,
        #[source]
        source: NodeCreationFailure,
    },
}

/// Why [`crate::Domain::open_as`] failed.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    #[error(transparent)]
    Open(#[from] OpenError),
    #[error(
        "domain {domain:?} is in use: its {role} is {program} (pid {pid}); stop it or choose \
         another --domain"
    )]
    InUse {
        domain: String,
        role: Role,
        program: String,
        pid: i64,
    },
    #[error("cannot list the iceoryx2 nodes of domain {domain:?}")]
    ListNodes {
        domain: String,
        #[source]
        source: NodeListFailure,
    },
}

/// Why a port ([`crate::Outbox`], [`crate::Inbox`]) could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum PortOpenError {
    #[error("iceoryx2 rejects the service name {0:?}")]
    Name(String),
    #[error(
        "cannot open publish-subscribe service {service:?} (a peer built from another protocol \
         version or with other settings?)"
    )]
    OpenPubSub {
        service: String,
        #[source]
        source: PublishSubscribeOpenOrCreateError,
    },
    #[error("cannot open event service {service:?}")]
    OpenEvent {
        service: String,
        #[source]
        source: EventOpenOrCreateError,
    },
    #[error("cannot create a publisher on {service:?}")]
    Publisher {
        service: String,
        #[source]
        source: PublisherCreateError,
    },
    #[error("cannot create a subscriber on {service:?}")]
    Subscriber {
        service: String,
        #[source]
        source: SubscriberCreateError,
    },
    #[error("cannot create a notifier on {service:?}")]
    Notifier {
        service: String,
        #[source]
        source: NotifierCreateError,
    },
    #[error("cannot create a listener on {service:?}")]
    Listener {
        service: String,
        #[source]
        source: ListenerCreateError,
    },
}

/// Why [`crate::Outbox::send`] (or a reconnection) failed.
#[derive(Debug, Clone, Copy, thiserror::Error)]
pub enum SendError {
    #[error("{service:?}: cannot loan a sample")]
    Loan {
        service: Service,
        #[source]
        source: LoanError,
    },
    #[error("{service:?}: cannot send a sample")]
    Send {
        service: Service,
        #[source]
        source: IoxSendError,
    },
    #[error("{service:?}: cannot notify the receivers")]
    Notify {
        service: Service,
        #[source]
        source: NotifierNotifyError,
    },
    #[error("{service:?}: cannot update the connections")]
    Connections {
        service: Service,
        #[source]
        source: ConnectionFailure,
    },
}

/// Why receiving on an [`crate::Inbox`] failed.
#[derive(Debug, Clone, Copy, thiserror::Error)]
pub enum ReceiveError {
    #[error("{service:?}: cannot receive a sample")]
    Receive {
        service: Service,
        #[source]
        source: IoxReceiveError,
    },
    #[error("{service:?}: waiting for an event failed")]
    Wait {
        service: Service,
        #[source]
        source: ListenerWaitError,
    },
}
