//! A domain: one iceoryx2 node whose resources carry a per-domain prefix, so that parallel
//! runs (tests, several robots) on one host never see each other; the role lock that keeps two
//! runs out of one domain; the ports of the stack's services.
//!
//! # Signals
//!
//! iceoryx2 installs its own `SIGINT`/`SIGTERM` handlers the first time it touches its signal
//! machinery (creating shared memory does). [`Domain::open`] triggers that at once, so a binary
//! that registers its own handlers *after* opening the domain keeps them.

use core::time::Duration;

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use shared_types::service::{validate_domain, Service};

use crate::error::{LockError, OpenError, PortOpenError};
use crate::payload::{Payload, ServiceQos};
use crate::port::{Inbox, Outbox};
use crate::role::Role;

/// Maximum publishers per service: one live publisher plus one being replaced (a restarted
/// process whose predecessor is not cleaned up yet) plus a spare for tools.
const MAX_PUBLISHERS: usize = 4;
/// Maximum subscribers per service: the peer process plus monitors and recorders.
const MAX_SUBSCRIBERS: usize = 8;

/// The publish-subscribe and the event service of one [`Service`], with its full name.
type ServicePair<T> = (
    String,
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
);

/// One iceoryx2 node in a domain.
#[derive(Debug)]
pub struct Domain {
    name: String,
    node: Node<ipc::Service>,
    cleaned_dead_nodes: u64,
    /// Declared after `node`: dropped after it (see [`LastOneOut`]).
    _last_one_out: LastOneOut,
}

/// Removes the domain's iceoryx2 node counter when the domain's last node has gone.
///
/// iceoryx2 keeps a per-prefix "global management" segment (`…node.<version>.global_mgmt` in
/// `/dev/shm`: a persistent counter of the nodes ever created) and never removes it, so every
/// run would leave one file per domain behind. A domain here is used by one run at a time, so
/// when no node of the domain is left (alive or dead), nobody can be using the counter and the
/// file goes. Should another process of the domain start in that instant, it recreates it.
#[derive(Debug)]
struct LastOneOut {
    config: Config,
    prefix: String,
}

impl LastOneOut {
    /// Whether `file` is this domain's management segment: `<prefix><40 hex>_node.<ver>.global_mgmt`
    /// (the exact shape matters: domain `a` must not take domain `a_b`'s file).
    fn is_mgmt_segment(&self, file: &str) -> bool {
        let Some(rest) = file.strip_prefix(&self.prefix) else {
            return false;
        };
        let Some((hash, tail)) = rest.split_once('_') else {
            return false;
        };
        hash.len() == 40
            && hash.bytes().all(|b| b.is_ascii_hexdigit())
            && tail.starts_with("node.")
            && tail.ends_with(".global_mgmt")
    }
}

impl Drop for LastOneOut {
    fn drop(&mut self) {
        let mut nodes = 0usize;
        let listed = Node::<ipc::Service>::list(&self.config, |_| {
            nodes += 1;
            CallbackProgression::Stop
        });
        if listed.is_err() || nodes > 0 {
            return;
        }
        let dir = std::path::Path::new("/dev/shm");
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            if e.file_name()
                .to_str()
                .is_some_and(|f| self.is_mgmt_segment(f))
            {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

/// What cleaning up after dead processes achieved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CleanupReport {
    /// Dead nodes whose resources were removed.
    pub cleaned: u64,
    /// Dead nodes that could not be removed (for example, owned by another user).
    pub failed: u64,
}

/// Quiets iceoryx2's own console logging: warnings and errors only, unless `IOX2_LOG_LEVEL`
/// says otherwise. We ship no iceoryx2 config file (every setting is in code), so its info
/// messages at start-up are noise.
fn quiet_iceoryx_logging() {
    set_log_level_from_env_or(LogLevel::Warn);
}

impl Domain {
    /// Opens `domain` (see [`validate_domain`]) with a node named `node_name` (shown by iceoryx2
    /// tools; any short ASCII name).
    ///
    /// The iceoryx2 configuration is the built-in default with the global prefix
    /// `iox2_<domain>_`: every file of the domain in `/dev/shm` and the iceoryx2 root directory
    /// carries it, so domains are isolated even if a service name collided. A user's iceoryx2
    /// config file is deliberately not read: two processes of one run must agree on every
    /// setting, and the code is the one place where they are written.
    ///
    /// Resources left by processes of this domain that died without cleaning up (SIGKILL,
    /// crash) are removed before anything is opened.
    pub fn open(domain: &str, node_name: &str) -> Result<Self, OpenError> {
        validate_domain(domain)?;
        quiet_iceoryx_logging();
        let mut config = Config::default();
        let prefix = format!("iox2_{domain}_");
        config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|_| OpenError::Prefix {
            domain: domain.to_owned(),
            prefix: prefix.clone(),
        })?;
        let name =
            NodeName::new(node_name).map_err(|_| OpenError::NodeName(node_name.to_owned()))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(&config)
            .create::<ipc::Service>()
            .map_err(|source| OpenError::Node {
                domain: domain.to_owned(),
                source,
            })?;
        let cleanup = node.try_cleanup_dead_nodes();
        // A zero-length wait makes iceoryx2 install its signal handlers now (see the module
        // docs); it cannot fail for a zero duration except when a termination signal was
        // already received, which the caller's own handler sees anyway.
        let _ = node.wait(Duration::ZERO);
        Ok(Self {
            name: domain.to_owned(),
            node,
            cleaned_dead_nodes: cleanup.cleanups,
            _last_one_out: LastOneOut { config, prefix },
        })
    }

    /// Opens `domain` as its one process of `role`: refused with [`LockError::InUse`]
    /// (naming the program and pid) while another live process holds the role there. Dead
    /// processes' resources are cleaned first, so a domain left behind by killed processes is
    /// reused.
    pub fn open_as(domain: &str, role: Role) -> Result<Self, LockError> {
        let d = Self::open(domain, role.node_name())?;
        let own = *d.node.id();
        let mut holder = None;
        Node::<ipc::Service>::list(d.node.config(), |state| {
            if let NodeState::Alive(view) = state {
                if let (true, Some(details)) = (*view.id() != own, view.details()) {
                    if details.name().as_str() == role.node_name() {
                        holder = Some((
                            details.executable().to_string(),
                            i64::from(details.process_id().value()),
                        ));
                        return CallbackProgression::Stop;
                    }
                }
            }
            CallbackProgression::Continue
        })
        .map_err(|source| LockError::ListNodes {
            domain: domain.to_owned(),
            source,
        })?;
        match holder {
            Some((program, pid)) => Err(LockError::InUse {
                domain: domain.to_owned(),
                role,
                program,
                pid,
            }),
            None => Ok(d),
        }
    }

    /// The domain's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Dead nodes cleaned up when the domain was opened.
    pub fn cleaned_at_open(&self) -> u64 {
        self.cleaned_dead_nodes
    }

    /// Removes what dead processes of this domain left behind (a launcher calls it after it
    /// reaped a killed child).
    pub fn cleanup_dead_nodes(&self) -> CleanupReport {
        let s = self.node.try_cleanup_dead_nodes();
        CleanupReport {
            cleaned: s.cleanups,
            failed: s.failed_cleanups,
        }
    }

    fn service_name(&self, service: Service) -> Result<(String, ServiceName), PortOpenError> {
        let full = service.name(&self.name);
        let name = ServiceName::new(&full).map_err(|_| PortOpenError::Name(full.clone()))?;
        Ok((full, name))
    }

    fn pubsub<T: Payload>(&self) -> Result<ServicePair<T>, PortOpenError> {
        let (full, name) = self.service_name(T::SERVICE)?;
        let qos = ServiceQos::of(T::SERVICE);
        let ps = self
            .node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(qos.recorder_buffer.max(qos.subscriber_buffer))
            .history_size(qos.history)
            .enable_safe_overflow(qos.safe_overflow)
            // We copy every sample out and drop it at once: one borrow at a time suffices.
            .subscriber_max_borrowed_samples(1)
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .open_or_create()
            .map_err(|source| PortOpenError::OpenPubSub {
                service: full.clone(),
                source,
            })?;
        let ev = self
            .node
            .service_builder(&name)
            .event()
            .open_or_create()
            .map_err(|source| PortOpenError::OpenEvent {
                service: full.clone(),
                source,
            })?;
        Ok((full, ps, ev))
    }

    /// The sending end of `T`'s service.
    pub fn outbox<T: Payload>(&self) -> Result<Outbox<T>, PortOpenError> {
        let (full, ps, ev) = self.pubsub::<T>()?;
        let publisher = ps
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|source| PortOpenError::Publisher {
                service: full.clone(),
                source,
            })?;
        let notifier =
            ev.notifier_builder()
                .create()
                .map_err(|source| PortOpenError::Notifier {
                    service: full,
                    source,
                })?;
        Ok(Outbox::new(publisher, notifier))
    }

    /// The receiving end of `T`'s service.
    pub fn inbox<T: Payload>(&self) -> Result<Inbox<T>, PortOpenError> {
        self.inbox_with_buffer(ServiceQos::of(T::SERVICE).subscriber_buffer)
    }

    /// A receiving end for a recorder: the service's largest buffer, so that draining it a few
    /// times per millisecond loses nothing (see [`ServiceQos::recorder_buffer`]).
    pub fn recorder<T: Payload>(&self) -> Result<Inbox<T>, PortOpenError> {
        self.inbox_with_buffer(ServiceQos::of(T::SERVICE).recorder_buffer)
    }

    fn inbox_with_buffer<T: Payload>(&self, buffer: usize) -> Result<Inbox<T>, PortOpenError> {
        let (full, ps, ev) = self.pubsub::<T>()?;
        let subscriber = ps
            .subscriber_builder()
            .buffer_size(buffer)
            .create()
            .map_err(|source| PortOpenError::Subscriber {
                service: full.clone(),
                source,
            })?;
        let listener =
            ev.listener_builder()
                .create()
                .map_err(|source| PortOpenError::Listener {
                    service: full,
                    source,
                })?;
        Ok(Inbox::new(subscriber, listener))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::service::DomainError;

    #[test]
    fn a_bad_domain_is_rejected_before_touching_iceoryx() {
        assert!(matches!(
            Domain::open("a/b", "t"),
            Err(OpenError::Domain(DomainError::BadCharacter(_)))
        ));
    }
}
